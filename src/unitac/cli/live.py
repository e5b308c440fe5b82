"""``unitac live``: live touch sensing with a trained bundle, on the simulator or a real robot.

    unitac live --robot fr3 --source sim                  # the demo's bundle, scripted session
    unitac live --robot spot_arm --source sim --filter ema-reset
    unitac live --robot spot_arm --source spot --hostname 192.168.80.3 --seconds 60
    unitac live --robot fr3 --source franka --ip 172.16.0.2
    unitac live --robot fr3 --source replay --data runs/demo/fr3/data_instance1

On the simulator a scripted session runs: no contact (the tare is taken there), a touch sliding
along one link, then taps on a few regions. Each touch event prints one line (with the
simulator's ground truth); the summary gives the loop rate, the estimator's per-frame latency,
the events and the mean error against the ground truth. On a real robot the same loop runs for
``--seconds`` (do not touch the robot during the first ``--tare`` seconds).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import BundleError, ConfigError, joint_mismatch
from ..types import ContactEstimate, FloatArray, SurfacePoint, TouchEvent
from ._common import (
    add_robot_args,
    add_sensor_arg,
    check_same_robot,
    dataset_robot,
    print_sensor,
    robot_for_bundle,
    robot_from_args,
    robot_given,
)
from ._hardware import add_hardware_args, open_spot, realtime_of

SOURCES = ("sim", "replay", "spot", "franka")
DEFAULT_DEMO_OUT = Path("runs/demo")


def default_bundle(robot_name: str, *, out: Path = DEFAULT_DEMO_OUT) -> Path:
    """Where ``unitac demo`` leaves the bundle of a robot: OUT/<robot>/bundle."""
    return out / robot_name / "bundle"


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "live",
        help="live touch sensing with a trained bundle (simulator or robot)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_robot_args(p)  # optional: the bundle carries its robot
    add_sensor_arg(p)
    p.add_argument("--source", default="sim", choices=SOURCES, help="where frames come from")
    p.add_argument(
        "--bundle",
        metavar="DIR",
        help="bundle folder (default with --robot NAME: runs/demo/<robot>/bundle)",
    )
    p.add_argument(
        "--filter",
        default="ema-reset",
        help="ema-reset (default: the paper's EMA restarted at touch edges), ema (the paper's: "
        "0.1 over 40 frames, 1.3 s at 30 Hz), one-euro, none",
    )
    p.add_argument(
        "--rate", type=float, metavar="HZ", help="frame rate (sim default 1000; robots: the SDK's)"
    )
    p.add_argument("--seed", type=int, default=0, help="simulator seed")
    p.add_argument("--instance", type=int, default=0, help="simulated robot instance")
    p.add_argument(
        "--configuration",
        type=int,
        default=0,
        help="simulated posture: configuration index (0: the demo's first; -1: home)",
    )
    p.add_argument("--data", metavar="DIR", help="recorded dataset to play (--source replay)")
    p.add_argument(
        "--realtime", action="store_true", help="replay at the recording's rate (default: fast)"
    )
    p.add_argument("--hostname", help="robot address (spot, franka)")
    add_hardware_args(p)
    p.add_argument("--ip", help="FR3 address (same as --hostname)")
    p.add_argument("--seconds", type=float, default=60.0, help="how long to run on a robot [s]")
    p.add_argument("--tare", type=float, default=0.5, help="rest period for the tare [s]")
    p.add_argument("--quiet", action="store_true", help="no per-event lines")
    p.add_argument(
        "--view",
        action="store_true",
        help="show the robot, the estimate, the events and the torque traces in the web viewer "
        "(the simulator then runs in real time)",
    )
    p.add_argument("--view-port", type=int, metavar="PORT", help="viewer port (default 8080)")
    p.set_defaults(func=run)


def _open_viewer(args: argparse.Namespace, robot: Any, markers: Any) -> Any:
    """The live web viewer (``--view``), or None."""
    if not getattr(args, "view", False):
        return None
    from ..viewer import Viewer

    kw = {"port": args.view_port} if args.view_port is not None else {}
    viewer = Viewer(robot, markers=markers, mode="live", **kw)
    print(f"viewer: {viewer.url}", flush=True)
    return viewer


def _close_viewer(viewer: Any) -> None:
    if viewer is None:
        return
    try:
        print("viewer still open at " + viewer.url + "; Ctrl-C to close it", flush=True)
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()


@dataclass(frozen=True)
class Step:
    """One step of the scripted session: kind, [t0, t1) in stream time, aimed region/link."""

    kind: str
    t0: float
    t1: float
    region: str | None
    link: str | None


def _check_numbers(args: argparse.Namespace) -> None:
    """--seconds and --rate must be > 0, --tare >= 0: one line each, before anything runs."""
    if not 0 < args.seconds < float("inf"):
        raise ConfigError(f"must be a finite number > 0 s, got {args.seconds}", field="--seconds")
    if args.rate is not None and not 0 < args.rate < float("inf"):
        raise ConfigError(f"must be a finite number > 0 Hz, got {args.rate}", field="--rate")
    if not 0 <= args.tare < float("inf"):
        raise ConfigError(f"must be a finite number >= 0 s, got {args.tare}", field="--tare")


def run(args: argparse.Namespace) -> int:
    from ..runtime.estimator import TouchSensor
    from ..runtime.filters import parse_filter
    from ..runtime.loop import TouchLoop

    flt = parse_filter(args.filter)
    _check_numbers(args)
    if args.bundle:
        path = Path(args.bundle)
        if not path.exists():
            raise BundleError(
                f"bundle {path} not found: run `unitac demo` first or pass --bundle DIR (a "
                "folder `unitac train` wrote)"
            )
        robot = robot_for_bundle(args, path)
    elif robot_given(args):
        robot = robot_from_args(args)
        path = default_bundle(robot.name)
        if not path.exists():
            raise BundleError(
                f"bundle {path} not found: run `unitac demo` first or pass --bundle DIR"
            )
    else:
        raise ConfigError("give --bundle DIR (the bundle carries its robot), or --robot NAME")
    if getattr(args, "data", None):
        name, joints = dataset_robot(args.data)
        check_same_robot(
            robot.name, robot.joint_names, name, joints, what="bundle", other=f"dataset {args.data}"
        )
    if args.source == "sim":
        print_sensor(robot)
    # a recording changes posture between configurations: tare again on each (its no-contact
    # episode comes first)
    retare = 0.05 if args.source == "replay" else None
    sensor = TouchSensor.from_bundle(
        path, robot=robot, filter=flt, tare_s=args.tare, retare_move=retare
    )
    print(
        f"unitac live: {robot.name}, bundle {path} ({sensor.spec.head_kinds}), filter "
        f"{flt.name}, kernel {sensor.backend}, source {args.source}"
    )
    if args.source == "sim":
        return _run_sim(args, robot, sensor, TouchLoop)
    if args.source == "replay":
        return _run_replay(args, robot, sensor, TouchLoop)
    return _run_robot(args, robot, sensor, TouchLoop)


# -- a recording ---------------------------------------------------------------------------------
def _run_replay(args: argparse.Namespace, robot: Any, sensor: Any, loop_cls: Any) -> int:
    from ..sources.replay import ReplaySource

    if not args.data:
        raise ConfigError("--source replay needs --data DIR (a dataset recorded by unitac collect)")
    src = ReplaySource(args.data, realtime=args.realtime)
    if tuple(src.joint_names) != tuple(robot.joint_names):
        raise ConfigError(
            f"dataset {args.data}'s joints are not robot {robot.name!r}'s "
            f"({joint_mismatch(src.joint_names, robot.joint_names)})",
            field="data",
        )
    print(
        f"replay: {args.data}, {len(src.episodes)} episodes at {src.rate_hz:.0f} Hz; the tare is "
        f"taken again ({args.tare:.1f} s) after each posture change"
    )
    errs: list[float] = []
    detect = [0, 0]
    events: list[TouchEvent] = []

    def on_estimate(est: ContactEstimate) -> None:
        p_true = src.last_truth.p_base
        detect[0] += int((est.in_contact > 0.5) == (p_true is not None))
        detect[1] += 1
        if p_true is not None:
            errs.append(float(np.linalg.norm(est.p_contact - p_true)))

    def on_event(ev: TouchEvent) -> None:
        events.append(ev)
        if not args.quiet:
            truth = src.last_truth
            mk = (
                ""
                if truth.marker_id is None
                else f"   [episode {src.last_episode}, marker {truth.marker_id}]"
            )
            print(
                f"{ev.t:9.3f} s  {ev.kind:<5}  region={ev.region}  {_fmt(ev.point)}{mk}", flush=True
            )

    loop = loop_cls(sensor, on_estimate=on_estimate, on_event=on_event, stale_after=1.0)
    try:
        stats = loop.run(src, threaded=False)
    finally:
        src.close()
    print("summary:", stats.summary())
    if errs:
        print(
            f"error against the recorded labels over {len(errs)} contact frames: mean "
            f"{100 * np.mean(errs):.1f} cm, median {100 * np.median(errs):.1f} cm; contact decided "
            f"right on {100 * detect[0] / max(detect[1], 1):.1f} % of {detect[1]} frames"
        )
    n_start = sum(e.kind == "start" for e in events)
    print(f"events: starts {n_start}, ends {sum(e.kind == 'end' for e in events)}")
    return 0


# -- simulator -----------------------------------------------------------------------------------
def _session(robot: Any, markers: list[SurfacePoint], rng: np.random.Generator) -> list[Any]:
    """The scripted touches: rest, a slide along one link, taps on distinct regions."""
    from ..sources.sim.toucher import TouchSpec

    # the slide: the two points of one face (similar normals) furthest apart within 5-20 cm
    cand = robot.sample_surface(300, rng=rng)
    best: tuple[SurfacePoint, SurfacePoint] | None = None
    best_d = 0.0
    groups: dict[tuple[str, str], list[SurfacePoint]] = {}
    for c in cand:
        groups.setdefault((c.link, c.region), []).append(c)
    for pts in groups.values():
        p = np.array([c.p_link for c in pts])
        nrm = np.array([c.normal_link for c in pts])
        d = np.linalg.norm(p[:, None] - p[None], axis=2)
        ok = (d >= 0.05) & (d <= 0.2) & (nrm @ nrm.T > 0.95)
        if np.any(ok):
            i, j = np.unravel_index(np.argmax(np.where(ok, d, 0.0)), d.shape)
            if d[i, j] > best_d:
                best, best_d = (pts[int(i)], pts[int(j)]), float(d[i, j])
    script = [TouchSpec("none", 1.5)]
    if best is not None:
        script += [TouchSpec("slide", 3.0, path=best, force_n=15.0), TouchSpec("none", 1.0)]
    seen: set[str] = set()
    taps = [mk for mk in markers if not (mk.region in seen or seen.add(mk.region))]  # type: ignore[func-returns-value]
    for mk in taps[:4]:
        script += [TouchSpec("press", 0.8, target=mk, force_n=12.0), TouchSpec("none", 0.8)]
    return script


def _run_sim(args: argparse.Namespace, robot: Any, sensor: Any, loop_cls: Any) -> int:
    from ..models.bundle import Bundle
    from ..sources.sim import SimSource

    bundle = Bundle.load(Path(args.bundle) if args.bundle else default_bundle(robot.name))
    ms = bundle.markers
    markers = [mk.point for mk in ms] if ms is not None else []
    if not markers:
        markers = robot.sample_surface(8, rng=np.random.default_rng(args.seed))
    rate = args.rate if args.rate else 1000.0
    src = SimSource(robot, rate_hz=rate, seed=args.seed, instance=args.instance)
    src.set_configuration(args.configuration)
    script = _session(robot, markers, np.random.default_rng(args.seed + 1))
    t0 = float(src.data.time) + 1.0 / rate  # the script starts at the next frame
    steps = _script_steps(script, t0)
    src.set_script(script)
    total = sum(sp.duration_s for sp in script)
    n_frames = round(total * rate)
    print(
        f"scripted session (configuration {args.configuration}, seed {args.seed}, instance "
        f"{args.instance}): {len(script)} steps, {total:.1f} s at {rate:.0f} Hz "
        f"({n_frames} frames): "
        + ", ".join(f"{s.kind}{'@' + s.region if s.region else ''}" for s in steps)
    )
    tally = _SimTally(src, sensor, steps, t0, quiet=args.quiet)
    on_estimate: Any = tally.on_estimate
    on_event: Any = tally.on_event
    viewer = _open_viewer(args, robot, ms)
    run_src: Any = src
    if viewer is not None:
        from ..viewer import ViewedSource, live_callbacks

        on_estimate, on_event = live_callbacks(viewer, on_estimate=on_estimate, on_event=on_event)
        run_src = ViewedSource(src, viewer, realtime=True)
    loop = loop_cls(sensor, on_estimate=on_estimate, on_event=on_event, stale_after=1.0)
    try:
        stats = loop.run(run_src, max_frames=n_frames, threaded=False)
    finally:
        src.close()
    print("summary:", stats.summary())
    tally.print_summary()
    _close_viewer(viewer)
    return 0


def _script_steps(script: list[Any], t0: float) -> list[Step]:
    """The session's steps in stream time from t0 [s], with their aimed region and link."""
    steps: list[Step] = []
    t = t0
    for sp in script:
        target = sp.target if sp.kind == "press" else (sp.path[0] if sp.path else None)
        steps.append(
            Step(
                sp.kind,
                t,
                t + sp.duration_s,
                target.region if target else None,
                target.link if target else None,
            )
        )
        t += sp.duration_s
    return steps


class _SimTally:
    """The scripted session's errors against the simulator's ground truth, and its events
    (one line each unless quiet); `TouchLoop` callbacks."""

    def __init__(self, src: Any, sensor: Any, steps: list[Step], t0: float, *, quiet: bool):
        self.src, self.sensor, self.steps, self.t0, self.quiet = src, sensor, steps, t0, quiet
        self.errs: list[float] = []
        self.errs_raw: list[float] = []
        self.by_kind: dict[str, list[float]] = {}  # errors by script step kind (slide, press)
        self.detect = [0, 0]  # frames where the contact decision (prob > 0.5) was right, all
        self.truth: Any = None
        self.events: list[TouchEvent] = []

    def _step(self, t: float) -> Step | None:
        return next((s for s in self.steps if s.t0 <= t < s.t1), None)

    def on_estimate(self, est: ContactEstimate) -> None:
        truth = self.src.last_truth
        self.truth = truth
        p_true = truth.p_base
        self.detect[0] += int((est.in_contact > 0.5) == (p_true is not None))
        self.detect[1] += 1
        if p_true is not None:
            e = float(np.linalg.norm(est.p_contact - p_true))
            self.errs.append(e)
            p_raw, _ = self.sensor.raw
            self.errs_raw.append(float(np.linalg.norm(p_raw - p_true)))
            step = self._step(est.t)
            self.by_kind.setdefault(step.kind if step else "?", []).append(e)

    def on_event(self, ev: TouchEvent) -> None:
        self.events.append(ev)
        if self.quiet:
            return
        step = self._step(ev.t)
        truth = self.truth
        line = f"{ev.t - self.t0:7.3f} s  {ev.kind:<5}  region={ev.region}"
        if ev.point is not None:
            line += "  p=(" + ", ".join(f"{v:+.3f}" for v in ev.point) + ") m"
        if step is not None:
            line += f"   [script: {step.kind}"
            if step.region:
                line += f" on {step.region}"
            if truth is not None and truth.p_base is not None and ev.point is not None:
                line += f", error {100 * np.linalg.norm(ev.point - truth.p_base):.1f} cm"
            line += "]"
        print(line, flush=True)

    def print_summary(self) -> None:
        events, steps, errs = self.events, self.steps, self.errs
        n_touch = sum(1 for s in steps if s.kind != "none")
        starts = [e for e in events if e.kind == "start"]
        region_hits = 0
        for ev in starts:
            step = next((s for s in steps if s.t0 <= ev.t < s.t1 and s.kind != "none"), None)
            region_hits += int(step is not None and step.region == ev.region)
        if errs:
            print(
                f"error against the simulator's ground truth over {len(errs)} contact frames: "
                f"mean {100 * np.mean(errs):.1f} cm, median {100 * np.median(errs):.1f} cm "
                f"(unfiltered network: mean {100 * np.mean(self.errs_raw):.1f} cm); contact "
                f"decided right on {100 * self.detect[0] / max(self.detect[1], 1):.1f} % of "
                f"{self.detect[1]} frames"
            )
            print(
                "   by step: "
                + ", ".join(
                    f"{k} {100 * np.mean(v):.1f} cm over {len(v)} frames"
                    for k, v in sorted(self.by_kind.items())
                )
            )
        print(
            f"touches scripted {n_touch}, starts {len(starts)}, ends "
            f"{sum(e.kind == 'end' for e in events)}, moves "
            f"{sum(e.kind == 'move' for e in events)}; start region as scripted: "
            f"{region_hits}/{len(starts)}"
        )


# -- robots ------------------------------------------------------------------------------------
def _run_robot(args: argparse.Namespace, robot: Any, sensor: Any, loop_cls: Any) -> int:
    host = args.hostname or args.ip
    if not host:
        raise ConfigError(f"--source {args.source} needs --hostname (or --ip): the robot's address")
    src: Any
    if args.source == "spot":
        src = open_spot(args, robot, host, args.rate)
    else:
        from ..sources.franka import FrankaSource

        src = FrankaSource(
            robot,
            hostname=host,
            realtime=realtime_of(args, moving=False),
            **({"rate_hz": args.rate} if args.rate else {}),
        )

    def on_event(ev: TouchEvent) -> None:
        if not args.quiet:
            p = _fmt(ev.point)
            print(f"{ev.t:12.3f} s  {ev.kind:<5}  region={ev.region}  {p}", flush=True)

    print(
        f"do not touch the robot for the first {args.tare:.1f} s (tare); "
        f"running {args.seconds:.0f} s"
    )
    markers = None
    if getattr(args, "view", False):  # the bundle's markers, drawn on the robot
        from ..models.bundle import Bundle

        bundle_dir = Path(args.bundle) if args.bundle else default_bundle(robot.name)
        markers = Bundle.load(bundle_dir).markers
    viewer = _open_viewer(args, robot, markers)
    on_estimate: Any = None
    run_src: Any = src
    if viewer is not None:
        from ..viewer import ViewedSource, live_callbacks

        on_estimate, on_event = live_callbacks(viewer, on_event=on_event)  # type: ignore[assignment]
        run_src = ViewedSource(src, viewer)
    loop = loop_cls(sensor, on_estimate=on_estimate, on_event=on_event, stale_after=0.5)
    try:
        stats = loop.run(run_src, duration_s=args.seconds)
    finally:
        src.close()
        if viewer is not None:
            viewer.close()
    print("summary:", stats.summary())
    return 0


def _fmt(p: FloatArray | None) -> str:
    if p is None:
        return ""
    return "p=(" + ", ".join(f"{v:+.3f}" for v in p) + ") m"
