"""The ``unitac`` command line. Each subcommand lives in its own module of this package and
exposes ``register(subparsers)``; the command's function returns an exit code.

Errors derived from `UniTacError` print one line (``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from ..errors import UniTacError

#: subcommand modules, in the order ``--help`` lists them
COMMAND_MODULES: tuple[str, ...] = (
    "robots",
    "markers",
    "simulate",
    "collect",
    "train",
    "eval",
    "calibrate",
    "export",
    "demo",
    "live",
    "react",
    "view",
    "bench",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="unitac",
        description="Whole-body touch sensing from joint positions and torques.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod_name in COMMAND_MODULES:
        mod = importlib.import_module(f"{__name__}.{mod_name}")
        mod.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
        return int(code or 0)
    except UniTacError as e:
        if args.debug:
            raise
        print(f"unitac {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"unitac {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
