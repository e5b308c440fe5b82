"""``unitac blocks``: record the FR3 pick's block poses by guiding the hand to each block.

    unitac blocks --host 172.16.0.2 --out blocks.yaml
    unitac react --robot fr3 --source franka --host 172.16.0.2 --blocks blocks.yaml ...

Put the arm in guiding mode (the pilot's guide button, or Desk's "programming" mode), move the
hand so its open fingers are around a block, pointing down, and press Enter; the joint
positions are averaged over half a second and the TCP pose is computed with the FR3 model (the
same model the pick plans with). Reads states only: ``--realtime`` defaults to ignore.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..data.outputs import check_output_file
from ..errors import ConfigError
from ._hardware import add_realtime_arg, realtime_of


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "blocks",
        help="FR3: record the pick's block poses by guiding the hand to each block",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--host", required=True, help="the FR3's FCI address")
    p.add_argument("--out", required=True, metavar="YAML", help="calibration file to write")
    p.add_argument(
        "--colours",
        default="green,red,yellow",
        help="blocks to record, comma-separated (default green,red,yellow)",
    )
    p.add_argument(
        "--backend", choices=("auto", "pylibfranka", "franky"), default="auto", help="binding"
    )
    add_realtime_arg(p)
    p.set_defaults(func=run)


def _is_calibration(path: Path) -> bool:
    """Whether `path` is a block calibration (``format: unitac-blocks``)."""
    import yaml

    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, ValueError, yaml.YAMLError):
        return False
    return isinstance(doc, dict) and doc.get("format") == "unitac-blocks"


def run(args: argparse.Namespace) -> int:
    from ..behaviors.franka import build_pick_scene
    from ..behaviors.franka_robot import mean_q, record_blocks, save_block_calibration
    from ..robots import load_robot
    from ..robots.profile import builtin_with_executor
    from ..sources.franka import FrankaSource

    colours = [c.strip() for c in str(args.colours).split(",") if c.strip()]
    if not colours:
        raise ConfigError("--colours: give at least one colour (green, red, yellow)")
    # refused before connecting and guiding: a calibration replaces only an earlier one
    check_output_file(args.out, kind="a block calibration", is_ours=_is_calibration)
    robot = load_robot(builtin_with_executor("franka_pick").name)
    scene = build_pick_scene(robot)
    src = FrankaSource(
        robot,
        hostname=args.host,
        backend=args.backend,
        realtime=realtime_of(args, moving=False),
    )
    try:
        frames = src.frames()
        cal = record_blocks(lambda: mean_q(frames, 15), scene, colours)
    finally:
        src.close()
    save_block_calibration(cal, args.out)
    for c, b in cal.blocks.items():
        p = ", ".join(f"{v:.3f}" for v in b.p_base)
        print(f"  {c}: TCP at [{p}] m (base frame), yaw {b.yaw:.2f} rad")
    print(f"unitac blocks: {len(cal.blocks)} block poses written to {args.out}")
    return 0
