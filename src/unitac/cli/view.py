"""``unitac view``: the robot and its markers in a web browser, or an evaluation report on it.

    unitac view --robot spot_arm                       # browse: joint sliders, paper markers
    unitac view --robot fr3 --markers markers.json     # your marker file
    unitac view --robot fr3 --eval runs/demo/fr3/report/report.json   # accuracy curve, error heat
    unitac view --robot spot_arm --screenshot view.png # headless Chromium picture, then exit

Listens on 127.0.0.1:8080 by default (``--host 0.0.0.0 --allow-remote`` to reach it from another
machine: there is no authentication, so it warns) and
prints the URL; runs until Ctrl-C or ``--seconds``.
"""

from __future__ import annotations

import argparse
import sys
import time
import zlib
from pathlib import Path
from typing import Any

from ..data.outputs import check_output_file, replace_output_file
from ..errors import ConfigError
from ..robots.markers import MarkerSet
from ..robots.model import RobotModel
from ._common import (
    add_robot_args,
    check_bind_host,
    load_markers,
    robot_for_bundle,
    robot_for_data,
    robot_from_args,
    robot_given,
)

LAYOUT_CHOICES = ("paper", "random", "none")


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "view",
        help="show the robot and its markers (or an evaluation report) in a web browser",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_robot_args(p)
    p.add_argument("--bundle", metavar="DIR", help="show the robot (and markers) of this bundle")
    p.add_argument("--data", metavar="DIR", help="show the robot (and markers) of this dataset")
    p.add_argument("--markers", metavar="FILE", help="marker file from `unitac markers`")
    p.add_argument(
        "--layout",
        choices=LAYOUT_CHOICES,
        help="marker layout when no --markers: paper (default where the robot has one), "
        "random (--n points) or none",
    )
    p.add_argument("--n", type=int, default=40, help="number of markers of --layout random")
    p.add_argument(
        "--eval", metavar="REPORT", help="evaluation report JSON (`unitac eval`): eval view"
    )
    p.add_argument("--split", help="with --eval: which split of the report (default: the first)")
    p.add_argument("--method", help="with --eval: whose per-region errors colour the markers")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument(
        "--allow-remote",
        action="store_true",
        help="allow a --host other machines can reach (no authentication: prints a warning)",
    )
    p.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 = any free port)")
    p.add_argument("--seconds", type=float, help="stop after this many seconds (default: Ctrl-C)")
    p.add_argument(
        "--screenshot",
        metavar="PNG",
        help="open the view in headless Chromium, save a picture and exit",
    )
    p.add_argument("--size", default="1280x800", metavar="WxH", help="screenshot size in pixels")
    p.set_defaults(func=run)


def view_robot(args: argparse.Namespace) -> RobotModel:
    """The robot to show: named on the command line, else the bundle's, the dataset's, or
    (with --eval) the bundle the report names."""
    if not (args.bundle or args.data or args.eval):
        return robot_from_args(args)
    # with --robot too, these check that the bundle / dataset is of that robot
    if args.bundle:
        return robot_for_bundle(args, args.bundle)
    if args.data:
        return robot_for_data(args, [args.data])
    if robot_given(args):
        return robot_from_args(args)
    bundle = _report_bundle(args.eval)
    if bundle is None:
        raise ConfigError(
            "the report names no bundle folder that exists here; give --bundle DIR or --robot "
            "NAME / --description PATH",
            path=args.eval,
        )
    return robot_for_bundle(args, bundle)


def markers_for(args: argparse.Namespace, robot: RobotModel) -> MarkerSet | None:
    """The marker set to draw: --markers FILE, else --layout (default: the bundle's or dataset's
    markers, else the paper layout if the robot has one)."""
    if args.markers is None and args.layout is None:
        carried = _carried_markers(args)
        if carried is not None and carried.robot in ("", robot.name):
            return carried
    if args.markers:
        if args.layout not in (None, "none"):
            raise ConfigError("give either --markers FILE or --layout, not both")
        return load_markers(args.markers, robot)
    from ..robots.layouts import make_layout, paper_layout

    if args.layout == "none":
        return None
    if args.layout == "random":
        return make_layout(robot, "random", n=args.n)
    if args.layout == "paper":
        return paper_layout(robot)
    try:
        return paper_layout(robot)
    except ConfigError:
        return None  # no paper layout for this description: show the robot alone


def _report_bundle(report: str) -> str | None:
    """The bundle folder an eval report names (``meta.bundle``), if it exists here."""
    import json

    try:
        meta = json.loads(Path(report).read_text()).get("meta", {})
    except (OSError, ValueError, AttributeError):
        return None
    bundle = meta.get("bundle") if isinstance(meta, dict) else None
    return bundle if isinstance(bundle, str) and Path(bundle).is_dir() else None


def _carried_markers(args: argparse.Namespace) -> MarkerSet | None:
    bundle = getattr(args, "bundle", None)
    if not bundle and getattr(args, "eval", None) and not getattr(args, "data", None):
        bundle = _report_bundle(args.eval)
    if bundle:
        from ..models.bundle import Bundle

        return Bundle.load(bundle).markers
    if getattr(args, "data", None):
        from ..data.loader import read_dataset_json

        doc = read_dataset_json(Path(args.data)).get("markers")
        if doc is not None:
            return MarkerSet.from_json(doc, source=f"{args.data}/dataset.json markers")
    return None


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--size {text!r} must look like WIDTHxHEIGHT, e.g. 1280x800") from None
    if not (200 <= w <= 4000 and 200 <= h <= 4000):
        raise ConfigError(f"--size {text!r}: width and height must be 200..4000 pixels")
    return w, h


_PNG = b"\x89PNG\r\n\x1a\n"
#: the tEXt chunk that marks a screenshot as written by unitac (so it may be replaced)
_PNG_MARK = b"Software\x00unitac view"


def _mark_png(path: Path) -> None:
    """Insert the unitac tEXt chunk after the IHDR chunk of the PNG at `path`."""
    data = path.read_bytes()
    if not data.startswith(_PNG):
        return
    end_ihdr = 8 + 8 + int.from_bytes(data[8:12], "big") + 4
    crc = zlib.crc32(b"tEXt" + _PNG_MARK)
    chunk = len(_PNG_MARK).to_bytes(4, "big") + b"tEXt" + _PNG_MARK + crc.to_bytes(4, "big")
    path.write_bytes(data[:end_ihdr] + chunk + data[end_ihdr:])


def _is_our_png(path: Path) -> bool:
    """Whether `path` is a PNG that `_mark_png` marked."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    return head.startswith(_PNG) and b"tEXt" + _PNG_MARK in head


def run(args: argparse.Namespace) -> int:
    from ..viewer import Viewer, load_eval_report, screenshot

    warning = check_bind_host(args.host, allow_remote=args.allow_remote, command="view")
    if args.screenshot:  # refuse a user's file before starting anything
        check_output_file(args.screenshot, kind="a unitac screenshot", is_ours=_is_our_png)
    if args.seconds is not None and not args.seconds >= 0:  # 0: start, draw, stop
        raise ConfigError(f"must be >= 0 s, got {args.seconds}", field="--seconds")
    robot = view_robot(args)
    size = _size(args.size)
    if (args.split or args.method) and not args.eval:
        raise ConfigError("--split/--method only apply with --eval REPORT")
    view = load_eval_report(args.eval, split=args.split, method=args.method) if args.eval else None
    markers = markers_for(args, robot)
    mode = "eval" if view is not None else "browse"
    t0 = time.monotonic()
    if warning is not None:
        print(warning, file=sys.stderr, flush=True)
    viewer = Viewer(robot, markers=markers, mode=mode, host=args.host, port=args.port)
    try:
        if view is not None:
            viewer.show_eval(view)
        n_markers = len(markers) if markers is not None else 0
        print(
            f"unitac view: {robot.name} ({robot.n} joints, {n_markers} markers, {mode} view) "
            f"at {viewer.url}  [started in {time.monotonic() - t0:.1f} s]",
            flush=True,
        )
        if args.screenshot:
            viewer.wait_until_drawn(frames=2)
            host = "127.0.0.1" if args.host in ("0.0.0.0", "::") else args.host
            url = f"http://{host}:{viewer.port}/"
            out = replace_output_file(
                args.screenshot,
                kind="a unitac screenshot",
                is_ours=_is_our_png,
                write=lambda tmp: _mark_png(screenshot(url, tmp, width=size[0], height=size[1])),
            )
            print(f"unitac view: wrote {out}")
            return 0
        print("press Ctrl-C to stop", flush=True)
        end = None if args.seconds is None else time.monotonic() + args.seconds
        while end is None or time.monotonic() < end:
            time.sleep(0.2 if end is None else max(0.0, min(0.2, end - time.monotonic())))
        return 0
    finally:
        viewer.close()
