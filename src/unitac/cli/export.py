"""``unitac export``: write a bundle's network as ONNX.

unitac export --bundle runs/demo/fr3/bundle --onnx fr3.onnx
"""

from __future__ import annotations

import argparse
from typing import Any


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "export",
        help="export a bundle's network to ONNX",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--bundle", required=True, metavar="DIR", help="bundle folder")
    p.add_argument("--onnx", required=True, metavar="FILE", help="ONNX file to write")
    p.add_argument(
        "--opset",
        type=int,
        default=17,
        help="ONNX opset (default 17; valid: 9 to the highest the installed torch exports)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..models.bundle import Bundle
    from ..models.export import export_onnx

    path = export_onnx(Bundle.load(args.bundle), args.onnx, opset=args.opset)
    print(
        f"unitac export: wrote {path} (input 'features' (N, d) float32; see the bundle's "
        "config.json)"
    )
    return 0
