"""``unitac react``: touches make the robot act (region map -> action dispatch -> robot).

Simulator (default): ``--script touches.yaml`` plays scripted touches on the simulated robot; the
live touch sensor (a trained bundle) estimates each touch; the dispatcher maps it to a region
and its action, which the simulated robot then performs. One line per touch, then a summary.

Real robots: ``--source spot`` / ``--source franka`` read the robot's joint stream and dispatch
actions; Spot actions run as Choreography sequences (``--spot-host``, credentials in the
environment), or are logged with ``--dry-run``; FR3 picks run through franky with the block
poses of ``--blocks YAML`` (``unitac blocks`` records them), or are logged (``--dry-run``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..data.outputs import check_output_file, json_has_keys, write_output_text
from ..errors import ConfigError
from ._common import (
    add_robot_args,
    add_sensor_arg,
    load_markers,
    print_sensor,
    robot_for_bundle,
    robot_from_args,
    robot_given,
)
from ._hardware import add_hardware_args, open_spot, realtime_of


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "react",
        help="touch-driven behaviours: touches on mapped regions trigger actions",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_robot_args(p)
    add_sensor_arg(p)
    p.add_argument(
        "--source",
        choices=("sim", "spot", "franka"),
        default="sim",
        help="joint data source (default sim)",
    )
    p.add_argument(
        "--script",
        metavar="YAML",
        help="touch script to play in the simulator (see docs/behaviors.md)",
    )
    p.add_argument(
        "--generate",
        type=int,
        metavar="N",
        help="play N generated touches instead of a script (seeded by --scenario-seed): any "
        "region, away from centres and near boundaries, 5-25 N, 0.4-2 s, some slides",
    )
    p.add_argument("--scenario-seed", type=int, help="seed of --generate (default: --seed)")
    p.add_argument("--write-script", metavar="YAML", help="save the generated touches here")
    p.add_argument("--map", metavar="YAML", help="region map (default: the robot's built-in map)")
    p.add_argument("--markers", metavar="JSON", help="marker file, for regions defined by markers")
    p.add_argument(
        "--bundle",
        metavar="DIR",
        help="trained bundle for the touch sensor (default runs/demo/<robot>/bundle)",
    )
    p.add_argument(
        "--oracle",
        action="store_true",
        help="sense touches from the simulator's ground truth instead of a bundle "
        "(checks dispatch, not sensing)",
    )
    p.add_argument(
        "--dry-run", action="store_true", help="log the actions instead of moving the robot"
    )
    p.add_argument("--seed", type=int, default=0, help="simulator seed (default 0)")
    p.add_argument("--instance", type=int, default=0, help="simulated robot instance (default 0)")
    p.add_argument("--no-noise", action="store_true", help="ideal simulated sensors")
    p.add_argument(
        "--view", action="store_true", help="show the robot, estimates and events in the web viewer"
    )
    p.add_argument("--port", type=int, default=8080, help="viewer port (default 8080)")
    p.add_argument("--json", metavar="PATH", help="write the per-touch results as JSON")
    p.add_argument(
        "--min-confidence",
        type=float,
        metavar="P",
        help="least region probability for an action (default: the map's dispatch block)",
    )
    p.add_argument(
        "--no-confidence",
        action="store_true",
        help="act on the point estimate's region, without the bundle's calibration "
        "(the behaviour before confidence gating; not recommended)",
    )
    p.add_argument(
        "--spot-host", metavar="HOST", help="Spot to run Choreography on (--source spot)"
    )
    p.add_argument("--host", metavar="HOST", help="robot address for --source spot/franka")
    p.add_argument(
        "--power-on", action="store_true", help="Spot: power the motors on and stand before acting"
    )
    p.add_argument(
        "--duration", type=float, default=60.0, help="real robots: how long to listen [s]"
    )
    p.add_argument("--blocks", metavar="YAML", help="FR3: block poses (unitac blocks writes them)")
    p.add_argument(
        "--tare-refresh",
        type=float,
        metavar="S",
        help="take the tare again from every still, untouched window of S seconds (e.g. 0.5; "
        "default off: it may follow touches the detector misses, docs/behaviors.md)",
    )
    add_hardware_args(p)
    p.set_defaults(func=run)


def _default_bundle(robot: str) -> Path:
    return Path("runs") / "demo" / robot / "bundle"


def _sensor(args: argparse.Namespace, robot: Any, sim: Any, source: Any = None) -> tuple[Any, str]:
    from ..behaviors.scenario import OracleSensor

    if args.oracle:
        if sim is None:
            raise ConfigError(
                "--oracle needs the simulator (--source sim): a real robot has no ground truth"
            )
        return OracleSensor(sim, robot), "oracle (simulator ground truth)"
    path = Path(args.bundle) if args.bundle else _default_bundle(robot.name)
    if not path.exists():
        make = (
            f"make one with `unitac demo` (writes runs/demo/{robot.name}/bundle)"
            if robot.profile.demo_sizes is not None
            else f"train one with `unitac train --data DATASET --out {path}` (the dataset from "
            "`unitac collect`)"
        )
        raise ConfigError(
            f"no trained bundle at {path}: {make}, give --bundle DIR, or use --oracle to check "
            "dispatch from the simulator's ground truth"
        )
    from ..behaviors.scenario import calibrated_sensor

    frames = iter(sim.step, None) if sim is not None else iter(source.frames())
    from ..runtime.sensor_options import SensorOptions

    try:
        opts = SensorOptions(tare_refresh_s=args.tare_refresh)
    except ConfigError as e:
        raise ConfigError(f"--tare-refresh: {e}") from None
    sensor, ev, rest = calibrated_sensor(path, robot, frames, quiet_s=1.0, options=opts)
    return sensor, (
        f"bundle {path} (at rest p95 contact probability {rest:.2f}: "
        f"touch events on {ev.on:.2f} / off {ev.off:.2f})"
    )


def _confidence(
    args: argparse.Namespace, classifier: Any, seed: int, sensor: Any = None
) -> tuple[Any, str, Any]:
    """The region probabilities the dispatcher decides on, a line saying which (with a
    bundle that records a physics confidence and a sensor that refines, the refiner's
    posterior mixed with the residual transfer, `unitac.behaviors.physics_confidence`), and
    the bundle's press-level `DecisionMap` for this region map (None: none, or fitted for
    another map: the gate reads the raw p, and the line says so)."""
    from ..behaviors.confidence import RegionConfidence
    from ..runtime.confidence import Calibration

    if args.oracle:
        from ..behaviors.dispatch import PointRegions

        return PointRegions(classifier), "exact (oracle: the true point's region, p = 1)", None
    if args.no_confidence:
        return None, "none (--no-confidence: the point estimate's region)", None
    from ..models.bundle import Bundle

    path = Path(args.bundle) if args.bundle else _default_bundle(classifier.model.name)
    bundle = Bundle.load(path)
    cal = Calibration.from_bundle(bundle)
    if cal is None:
        raise ConfigError(
            f"bundle {path} has no calibration (its errors on held-out touches), so the robot "
            f"cannot know how sure a touch is: run `unitac calibrate {path} --data DATASET...` "
            "with recordings it did not train on, or pass --no-confidence"
        )
    from ..behaviors.physics_confidence import PhysicsConfidence, bundle_confidence

    line = (
        f"calibrated on {cal.p_est.shape[0]} held-out estimates "
        f"(median error {100 * float(np.median(cal.errors_m)):.1f} cm)"
    )
    conf = bundle_confidence(
        bundle, classifier, RegionConfidence(classifier, cal, seed=seed), sensor
    )
    if isinstance(conf, PhysicsConfidence):
        c = conf.config
        line += f", with the refiner's posterior (T {c.temperature:g}, weight {c.weight:g})"
        if c.pool == "log":  # where the refiner chose a point: p ∝ p_res^a p_phys^b
            line += (
                f", log pool a {c.pool_residual:g}, b {c.pool_physics:g}, T {c.pool_temperature:g}"
            )
        if c.fallback == "whole":
            line += "; where it fell back, the posterior over the whole surface"
    from ..cells_fit import with_cells

    conf, cells_line = with_cells(bundle, classifier, conf, sensor)
    line += cells_line
    from ..behaviors.decision_map import DecisionMap

    dmap = DecisionMap.from_bundle(bundle)
    decision = None if dmap is None else dmap.for_map(classifier.map)
    if decision is not None:
        t = decision.threshold(float(_settings(args, classifier.map).min_confidence))
        where = "never" if t is None else f"at sustained p >= {t:.2f}"
        line += f"; the gate reads the press-level calibration (acts {where})"
    elif dmap is not None:
        line += (
            f"; its press-level calibration was fitted for another region map "
            f"({dmap.map_name}): deciding on the raw p"
        )
    return conf, line, decision


def _generated(args: argparse.Namespace, classifier: Any, q: Any) -> Any:
    from ..behaviors.generate import GenerateOptions, generate_script, script_yaml

    if args.generate < 1:
        raise ConfigError(f"--generate must be >= 1, got {args.generate}", field="generate")
    if args.write_script:  # before the work: replace only a script this command wrote
        check_output_file(
            args.write_script, kind="a generated touch script", is_ours=_is_ours_script
        )
    seed = args.seed if args.scenario_seed is None else args.scenario_seed
    script = generate_script(classifier, q, seed=seed, options=GenerateOptions(n=args.generate))
    print(f"  touches: {args.generate} generated (scenario seed {seed})", flush=True)
    if args.write_script:
        head = (
            f"Generated by `unitac react --robot {classifier.model.name} --generate "
            f"{args.generate} --scenario-seed {seed}` (region map {classifier.map.source})."
        )
        write_output_text(
            args.write_script,
            script_yaml(script, header=head),
            kind="a generated touch script",
            is_ours=_is_ours_script,
        )
    return script


def _is_ours_script(path: Path) -> bool:
    """Whether `path` is a touch script `react --write-script` wrote (its header says so)."""
    try:
        with open(path, encoding="utf-8") as fh:
            return "Generated by `unitac react" in fh.read(400)
    except (OSError, UnicodeDecodeError):
        return False


def _settings(args: argparse.Namespace, rmap: Any) -> Any:
    from dataclasses import replace

    s = rmap.dispatch
    if args.min_confidence is not None:
        if not 0.0 < args.min_confidence <= 1.0:
            raise ConfigError(
                f"--min-confidence must be in (0, 1], got {args.min_confidence}",
                field="min_confidence",
            )
        s = replace(s, min_confidence=float(args.min_confidence))
    return s


def _check_script_links(script: Any, robot: Any) -> None:
    """Explicit touches only on links a joint can sense (one-line error naming the step)."""
    for k, step in enumerate(script.steps):
        link = step.point.link if step.point is not None else None
        if link is None or link in robot.links:
            continue
        why = robot.unsensed_links.get(link)
        reason = f"no joint can sense it ({why})" if why else "not a touch link"
        raise ConfigError(
            f"link {link!r}: {reason}; touch one of: {', '.join(robot.links)}",
            path=script.source,
            field=f"touches[{k}].link",
        )


#: what a `--json` result file holds (so that an earlier one may be replaced)
_is_result = json_has_keys("robot", "touches", "unprompted", "measured")


def run(args: argparse.Namespace) -> int:
    if args.bundle and not robot_given(args):
        robot = robot_for_bundle(args, args.bundle)  # the bundle carries its robot
    else:
        robot = robot_from_args(args)
    rmap = _region_map(args, robot)
    markers = load_markers(args.markers, robot) if args.markers else None
    if args.json:  # refuse a path that is not ours before the run, not after it
        check_output_file(args.json, kind="a react result file", is_ours=_is_result)
    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"must be > 0 s, got {args.duration}", field="--duration")
    if args.source != "sim":
        return _run_real(args, robot, rmap, markers)
    return _run_sim(args, robot, rmap, markers)


def _region_map(args: argparse.Namespace, robot: Any) -> Any:
    """The region map: --map, else the robot's profile's; it must be for this robot."""
    from ..behaviors.regions import builtin_map_names, builtin_region_map, load_region_map

    default_map = robot.profile.region_map
    if args.map:
        rmap = load_region_map(args.map)
    elif default_map and default_map in builtin_map_names():
        rmap = builtin_region_map(default_map)
    elif default_map:
        rmap = load_region_map(default_map)
    else:
        raise ConfigError(
            f"robot {robot.name!r} has no region map; give --map YAML (a list of regions with "
            "the links or marker ids they cover and an action each; see "
            "docs/your_own_robot.md), or set region_map in its profile"
        )
    if rmap.robot not in (robot.name, robot.profile.family):
        raise ConfigError(
            f"region map is for robot {rmap.robot!r}, not {robot.name!r}",
            path=rmap.source,
            field="robot",
        )
    return rmap


def _sim_script(args: argparse.Namespace, robot: Any) -> Any:
    """The --script touch script (None with --generate), checked against the robot."""
    from ..behaviors.script import load_touch_script

    if not args.script and args.generate is None:
        raise ConfigError(
            "--source sim needs --script YAML or --generate N (the touches to play); "
            "see examples/touches_spot.yaml"
        )
    if args.script and args.generate is not None:
        raise ConfigError("give --script YAML or --generate N, not both")
    script = load_touch_script(args.script) if args.script else None
    if script is not None and script.robot not in (robot.name, robot.profile.family):
        raise ConfigError(
            f"touch script is for robot {script.robot!r}, not {robot.name!r}",
            path=script.source,
            field="robot",
        )
    if script is not None:
        _check_script_links(script, robot)
    return script


def _sim_executor(
    args: argparse.Namespace, robot: Any, sim_robot: Any, sim: Any, scene: Any, echo: Any
) -> Any:
    """The simulated robot's action executor: FR3 picks, Spot postures, or logged actions."""
    from ..behaviors.scenario import SimActionExecutor, franka_executor, spot_executor

    if scene is not None:
        return franka_executor(sim, scene, robot.home, dry_run=args.dry_run, echo=echo)
    if robot.profile.executor == "spot":
        return spot_executor(sim, sim_robot, dry_run=args.dry_run, echo=echo)
    return SimActionExecutor(sim, None, echo=echo)  # no simulated actions: log them


def _viewer(args: argparse.Namespace, sim_robot: Any, markers: Any) -> tuple[Any, Any]:
    """With --view: the web viewer and the per-frame observer that feeds it (else None, None)."""
    if not args.view:
        return None, None
    from ..viewer import Viewer

    viewer = Viewer(sim_robot, mode="live", port=args.port, markers=markers)
    print(f"  viewer: {viewer.url}", flush=True)

    def observer(frame: Any, est: Any, ev: Any) -> None:
        viewer.update_frame(frame)
        viewer.update_estimate(est)
        if ev is not None:
            viewer.add_event(ev)

    return viewer, observer


def _run_sim(args: argparse.Namespace, robot: Any, rmap: Any, markers: Any) -> int:
    """The simulator: play the touches, dispatch, act, report."""
    from ..behaviors.dispatch import Dispatcher
    from ..behaviors.franka import build_pick_scene
    from ..behaviors.scenario import run_scenario
    from ..behaviors.script import check_touch_script, region_touch_points
    from ..sources.sim.source import SimSource

    script = _sim_script(args, robot)
    scene = None
    sim_robot = robot
    if robot.profile.executor == "franka_pick":
        scene = build_pick_scene(robot)
        sim_robot = scene.robot
    print(
        f"unitac react: {robot.name} in the simulator (seed {args.seed}, instance {args.instance})",
        flush=True,
    )
    print_sensor(robot)
    sim = SimSource(sim_robot, seed=args.seed, instance=args.instance, noise=not args.no_noise)
    classifier = rmap.bind(sim_robot, markers=markers)
    if script is None:
        script = _generated(args, classifier, sim.config.q_target)
    sensor, sensor_name = _sensor(args, robot, sim)
    echo = lambda line: print("  " + line, flush=True)  # noqa: E731
    executor = _sim_executor(args, robot, sim_robot, sim, scene, echo)
    confidence, conf_name, decision = _confidence(args, classifier, args.seed, sensor)
    settings = _settings(args, rmap)
    dispatcher = Dispatcher(
        classifier, executor, settings=settings, confidence=confidence, decision=decision
    )
    t0 = time.perf_counter()
    points = region_touch_points(classifier, sim.config.q_target, seed=args.seed)
    check_touch_script(script, classifier, points)  # before the run, not halfway through it
    print(
        f"  sensor: {sensor_name}; region map: {rmap.source} ({len(rmap.regions)} regions)",
        flush=True,
    )
    print(
        f"  confidence: {conf_name}; acts at p >= {settings.min_confidence:.2f} "
        f"over {settings.sustain_s:.2f} s",
        flush=True,
    )
    viewer, observer = _viewer(args, sim_robot, markers)
    try:
        res = run_scenario(
            sim,
            sensor,
            dispatcher,
            executor,
            script,
            points,
            echo=echo,
            observer=observer,
            clock=time.monotonic if args.view else None,
            sleep=time.sleep if args.view else None,
        )
    finally:
        if viewer is not None:
            viewer.close()
    wall = time.perf_counter() - t0
    head = {"sensor": sensor_name, "confidence": conf_name, "settings": settings}
    return _report(args, robot, res, executor.measured, head, wall)


def _report(
    args: argparse.Namespace,
    robot: Any,
    res: Any,
    measured: list[tuple[str, float]],
    head: dict[str, Any],
    wall: float,
) -> int:
    """The summary lines and the --json file; exit status 0 when every touch went right."""
    for note in res.notes:
        print(f"  note: {note}")
    for name, value in measured:
        print(f"  measured: {name} = {value:.3f}")
    c = res.counts
    print(
        f"unitac react: {c['touches']} touches: {c['right']} right, {c['missed']} missed, "
        f"{c['wrong']} wrong ({c['unprompted']} of them unprompted); "
        f"{len(res.dispatched)} actions dispatched; "
        f"{res.sim_time_s:.1f} s simulated in {wall:.1f} s"
    )
    if args.json:
        out = {
            "robot": robot.name,
            "sensor": head["sensor"],
            "seed": args.seed,
            "instance": args.instance,
            "script": str(args.script) if args.script else f"generated {args.generate}",
            "confidence": head["confidence"],
            "min_confidence": head["settings"].min_confidence,
            "counts": c,
            "touches": [_touch_json(o) for o in res.outcomes],
            "unprompted": [str(d) for d in res.unprompted],
            "notes": list(res.notes),
            "measured": {k: v for k, v in measured},
        }
        write_output_text(
            args.json, json.dumps(out, indent=1), kind="a react result file", is_ours=_is_result
        )
    return 0 if c["right"] == c["touches"] and not res.unprompted else 1


def _touch_json(o: Any) -> dict[str, Any]:
    """One touch's outcome in the --json file."""
    return {
        "target": o.target,
        "expect": o.expect,
        "label": o.label,
        "region": o.region,
        "action": str(o.action) if o.action else None,
        "reason": o.reason,
        "error_m": o.error_m,
        "ok": o.ok,
        "outcome": o.outcome,
        "expect_action": o.expect_action,
        "confidence": o.confidence,
        "during_action": o.during_action,
        "robot_moving": o.moving,
    }


def _open_robot(args: argparse.Namespace, robot: Any, host: str) -> tuple[Any, Any, Any]:
    """The robot's joint stream, its action executor (logging with --dry-run) and the Spot
    session holding the lease (None: none)."""
    executor: Any
    session: Any = None
    if args.source == "spot":
        from ..behaviors.spot import SpotChoreographyExecutor, SpotSession

        source: Any = open_spot(args, robot, host, None)
        if args.dry_run:
            executor = SpotChoreographyExecutor(dry_run=True, echo=print)
        else:
            session = SpotSession(args.spot_host or host, power_on=args.power_on)
            spot_robot, client = session.__enter__()
            executor = SpotChoreographyExecutor(spot_robot, client)
            try:
                executor.check_ready()
            except BaseException:
                session.__exit__(None, None, None)  # hand the lease back
                raise
    else:
        from ..behaviors.franka import FrankaPickExecutor, build_pick_scene
        from ..sources.franka import FrankaSource

        if args.dry_run:
            source = FrankaSource(robot, hostname=host, realtime=realtime_of(args, moving=False))
            executor = FrankaPickExecutor(
                build_pick_scene(robot), robot.home, dry_run=True, echo=print
            )
        else:
            from ..behaviors.franka_robot import open_franka_pick

            if not args.blocks:
                raise ConfigError(
                    "FR3 picks on a real arm need --blocks YAML (the block poses); record them "
                    "with `unitac blocks --host ADDRESS --out blocks.yaml`"
                )
            source, executor = open_franka_pick(
                host, robot, args.blocks, realtime=realtime_of(args, moving=True), echo=print
            )
    return source, executor, session


def _run_real(args: argparse.Namespace, robot: Any, rmap: Any, markers: Any) -> int:
    """Real robot: stream frames through the sensor and dispatch actions."""
    from ..behaviors.dispatch import Dispatcher
    from ..behaviors.scenario import live_loop

    if args.script:
        raise ConfigError(
            "--script plays touches in the simulator; with a real robot, touch it yourself"
        )
    if args.oracle:
        raise ConfigError(
            "--oracle needs the simulator (--source sim): a real robot has no ground truth"
        )
    host = args.host
    if not host:
        raise ConfigError(f"--source {args.source} needs --host ADDRESS")
    classifier = rmap.bind(robot, markers=markers)
    source, executor, session = _open_robot(args, robot, host)
    print(f"unitac react: {robot.name} at {host}: keep the robot untouched (tare)", flush=True)
    sensor, sensor_name = _sensor(args, robot, None, source)
    confidence, conf_name, decision = _confidence(args, classifier, 0, sensor)
    dispatcher = Dispatcher(
        classifier,
        executor,
        settings=_settings(args, rmap),
        confidence=confidence,
        decision=decision,
    )
    print(f"unitac react: confidence {conf_name}", flush=True)
    print(f"unitac react: sensor {sensor_name}; Ctrl-C to stop", flush=True)
    try:
        # the one per-frame loop, as in `unitac live`: a stalled stream is stale, a clock jump
        # is noticed (the source is read on a thread)
        live_loop(
            source,
            sensor,
            dispatcher,
            duration_s=float(args.duration),
            echo=lambda line: print("  " + line, flush=True),
        )
    finally:
        close = getattr(executor, "close", None)
        if close is not None:
            close()  # a real arm stops any motion still running
        source.close()
        if session is not None:
            session.__exit__(None, None, None)
    print(f"unitac react: {len(dispatcher.dispatched)} actions dispatched")
    return 0
