"""The documentation pictures of the four views, made with the real pieces (no staged values).

    python -m unitac.viewer.screenshots --out docs --demo runs/demo --robot spot_arm

- browse: the robot with its paper markers;
- collect: a real `CollectionSession` on the simulator (`SimRecorder`), driven by the viewer's
  Record button (`unitac.collect.viewer_link`), photographed while it waits on a marker;
- live: the simulator's scripted press on a marker through the demo's bundle (`TouchSensor`
  in a `TouchLoop`), photographed during the press;
- eval: the demo's ``report.json`` (accuracy-vs-ε curves, per-region error heat on the markers);
- live_force: a press on the top through the demo's bundle, its estimated force drawn
  as an arrow at the estimated contact (``ContactEstimate.force``); a bundle that estimates no
  force gets the simulator's applied force instead, and the panel says so.

live and eval need ``unitac demo`` to have run (its ``OUT/<robot>/bundle`` and ``report.json``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path

from ..errors import ConfigError
from ..robots.markers import MarkerSet
from ..robots.model import RobotModel
from ._browser import screenshot
from .stream import ViewedSource, live_callbacks
from .viewer import Viewer

SIZE = (1280, 760)
VIEWS = ("browse", "collect", "live", "eval", "live_force")


def _shoot(viewer: Viewer, out: Path) -> Path:
    viewer.wait_until_drawn(frames=3)
    path = screenshot(viewer.url, out, width=SIZE[0], height=SIZE[1], settle_s=4.0)
    print(f"wrote {path}", flush=True)
    return path


def browse(robot: RobotModel, markers: MarkerSet, out: Path) -> Path:
    with Viewer(robot, markers=markers, mode="browse", port=0) as v:
        return _shoot(v, out)


def collect(robot: RobotModel, markers: MarkerSet, out: Path, *, seed: int = 0) -> Path:
    """Record the no-contact recording and two markers, then photograph the third target."""
    from ..collect.protocol import ProtocolSpec
    from ..collect.session import CollectionConfig, CollectionSession, SimRecorder
    from ..collect.viewer_link import ViewerObserver, ViewerOperator
    from ..sources.sim import SimSource

    # two markers on the flank the camera sees, then one on top (the target when photographed)
    right = [mk.id for mk in markers if mk.region == "right"] or list(markers.ids)
    top = [mk.id for mk in markers if mk.region == "top"] or list(markers.ids)
    chosen = (right[len(right) // 3], right[2 * len(right) // 3], top[len(top) // 2])
    with (
        tempfile.TemporaryDirectory(prefix="unitac-shot-") as tmp,
        Viewer(robot, markers=markers, mode="collect", port=0) as v,
    ):
        spec = ProtocolSpec("shot", configurations=1, rate_hz=60.0, duration_s=1.0)
        cfg = CollectionConfig(
            out=Path(tmp), spec=spec, markers=markers, seed=seed, marker_ids=chosen
        )
        rec = SimRecorder(SimSource(robot, rate_hz=60.0, seed=seed))
        op = ViewerOperator(v, real=False, wait_in_sim=True, timeout_s=120.0)
        session = CollectionSession(robot, rec, cfg, observer=ViewerObserver(v), operator=op)
        th = threading.Thread(target=session.run, daemon=True)
        th.start()
        last = markers.by_id(chosen[-1])
        for _ in range(4):  # configuration ready, no contact, first two markers
            v.press("record")
        end = time.monotonic() + 120.0
        while time.monotonic() < end:
            st = v._target.peek()
            if st is not None and st.point is last.point and v.commands.empty():
                break
            time.sleep(0.1)
        time.sleep(0.5)
        path = _shoot(v, out)
        v.press("quit")
        th.join(timeout=30.0)
        rec.close()
        return path


def live(robot: RobotModel, markers: MarkerSet, bundle: Path, out: Path, *, seed: int = 0) -> Path:
    """A rest, then a press on a marker: photographed 0.6 s into the press."""
    from ..runtime.estimator import TouchSensor
    from ..runtime.loop import TouchLoop
    from ..sources.sim import SimSource
    from ..sources.sim.toucher import TouchSpec

    if not bundle.exists():
        raise ConfigError(f"bundle {bundle} not found: run `unitac demo` first", path=str(bundle))
    rate = 500.0
    sensor = TouchSensor.from_bundle(bundle, robot=robot)
    src = SimSource(robot, rate_hz=rate, seed=seed)
    src.set_configuration(-1)
    # touches the camera sees: the top of the body, then the right flank
    first = max(markers, key=lambda mk: mk.point.normal_link[2] if mk.region == "top" else -1.0)
    right = [mk for mk in markers if mk.region == "right"] or list(markers)
    second = right[len(right) // 2]
    src.set_script(
        [
            TouchSpec("none", 1.0),
            TouchSpec("press", 0.6, target=first.point, force_n=15.0),
            TouchSpec("none", 0.5),
            TouchSpec("press", 1.2, target=second.point, force_n=15.0),
        ]
    )
    with Viewer(robot, markers=markers, mode="live", port=0, torque_window_s=4.0) as v:
        on_estimate, on_event = live_callbacks(v)
        loop = TouchLoop(sensor, stale_after=1.0, on_estimate=on_estimate, on_event=on_event)
        loop.run(ViewedSource(src, v), max_frames=int(rate * 2.7), threaded=False)
        path = _shoot(v, out)
        src.close()
        return path


def live_force(
    robot: RobotModel, markers: MarkerSet, bundle: Path, out: Path, *, seed: int = 0
) -> Path:
    """A rest, then a 15 N press on the top: photographed 0.7 s into the press, with
    the force arrow (the estimate's force, else the simulator's, marked as such)."""
    from dataclasses import replace

    from ..runtime.estimator import TouchSensor
    from ..sources.sim import SimSource
    from ..sources.sim.toucher import TouchSpec

    if not bundle.exists():
        raise ConfigError(f"bundle {bundle} not found: run `unitac demo` first", path=str(bundle))
    rate = 200.0
    sensor = TouchSensor.from_bundle(bundle, robot=robot)
    src = SimSource(robot, rate_hz=rate, seed=seed)
    src.set_configuration(-1)
    # a press on the top, where the camera sees the arrow from the side
    top = [mk for mk in markers if mk.region == "top"] or list(markers)
    target = top[len(top) // 2]
    src.set_script(
        [TouchSpec("none", 1.0), TouchSpec("press", 1.4, target=target.point, force_n=15.0)]
    )
    with Viewer(
        robot, markers=markers, mode="live", port=0, torque_window_s=4.0, force_m_per_n=0.02
    ) as v:
        frames = src.frames()
        for _ in range(int(rate * 1.7)):
            frame = next(frames)
            v.update_frame(frame)
            est = sensor.update(frame)
            if est is None:
                continue
            truth = src.last_truth
            if est.force is None and truth.f_base is not None:
                est = replace(est, force=truth.f_base.copy())
                v.force_label = "simulator's applied force (the bundle estimates none)"
            v.update_estimate(est)
            if sensor.event is not None:
                v.add_event(sensor.event)
        path = _shoot(v, out)
        src.close()
        return path


def eval_view(
    robot: RobotModel, markers: MarkerSet, report: Path, out: Path, *, split: str | None
) -> Path:
    from .eval_view import load_eval_report

    view = load_eval_report(report, split=split)
    with Viewer(robot, markers=markers, mode="eval", port=0) as v:
        v.show_eval(view)
        return _shoot(v, out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m unitac.viewer.screenshots", description=__doc__)
    p.add_argument("--out", default="docs", help="folder for viewer_<view>.png")
    p.add_argument("--demo", default="runs/demo", help="`unitac demo` output folder")
    from ..robots.builtin import SHOWCASE_ROBOT

    p.add_argument("--robot", default=SHOWCASE_ROBOT)
    p.add_argument("--views", default="browse,collect,live,eval,live_force")
    p.add_argument("--split", help="report split for the eval view (default: the first)")
    args = p.parse_args(argv)
    views = args.views.split(",")
    for view in views:
        if view not in VIEWS:
            raise ConfigError(f"unknown view {view!r}; valid: {', '.join(VIEWS)}")
    from ..robots import load_robot
    from ..robots.layouts import paper_layout

    robot = load_robot(args.robot)
    markers = paper_layout(robot)
    out = Path(args.out)
    demo = Path(args.demo) / robot.name
    for view in views:
        target = out / f"viewer_{view}.png"
        if view == "browse":
            browse(robot, markers, target)
        elif view == "collect":
            collect(robot, markers, target)
        elif view == "live":
            live(robot, markers, demo / "bundle", target)
        elif view == "eval":
            eval_view(robot, markers, demo / "report.json", target, split=args.split)
        elif view == "live_force":
            live_force(robot, markers, demo / "bundle", target)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
