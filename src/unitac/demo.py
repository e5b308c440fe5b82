"""``unitac demo``: the paper's protocol in simulation, every method, every split, both robots.

For each robot (``fr3``, ``spot_arm``): collect instance 0 (markers + no-contact per
configuration, plus ``points`` touches at non-marker surface points) and instance 1 (markers +
no-contact) with the simulator through the collector; train every method on each split's
training part and score it on the test part; write ``report.md``/``report.json`` and
accuracy-vs-ε PNGs to ``OUT/<robot>/``; print the paper's Table 1 as measured here beside the
published numbers; train the default method on all of instance 0 into ``OUT/<robot>/bundle``
(the bundle ``unitac live`` uses). Where our protocol's ``unitac`` layout adds markers to the
paper's (Spot: 8 on the arm, 8 on the gripper), their recordings on instance 0 are collected too,
into ``OUT/<robot>/data_instance0_extra`` (same configurations and seed), and the live bundle is
trained on both; the paper's tables use the paper layout's data only. Collections are
resumable: a second run reuses them. `DemoOptions.jobs` robots run at once, each in its own
worker process (`run_robots`), with the same files as one after the other; each robot's
per-stage wall and CPU times (`StageClock`) end its log and are kept in its report.
"""

from __future__ import annotations

import contextlib
import io
import json
import multiprocessing
import os
import platform
import queue
import resource
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .collect.parallel import exit_text
from .errors import ConfigError, UniTacError, UnknownNameError
from .robots.markers import MarkerSet
from .robots.model import RobotModel
from .types import FloatArray, SurfacePoint

if TYPE_CHECKING:
    from .data.frames import LabeledFrames
    from .models.train import TrainOptions
    from .runtime.confidence import Calibration
from .robots.profile import registered_profiles

#: default demo sizes per robot (from the built-in profiles, ``RobotProfile.demo_sizes``):
#: configurations, recording length [s], rate [Hz], points per configuration (instance 0).
#: Paper: FR3 25 configurations at 30 Hz, Spot 50 at 60 Hz.
DEFAULT_SIZES: dict[str, dict[str, float]] = {
    p.name: dict(p.demo_sizes) for p in registered_profiles() if p.demo_sizes is not None
}
ROBOTS: tuple[str, ...] = tuple(DEFAULT_SIZES)
#: in docs/results.md, what follows this line is hand-written and kept when the demo rewrites it
NOTES_MARK = "<!-- notes: kept by unitac demo --docs -->"


@dataclass(frozen=True)
class DemoOptions:
    """What the demo runs. configurations / duration_s / rate_hz / points: per-robot overrides of
    DEFAULT_SIZES (None: default); methods / splits: subsets of all; augment: model-based
    frames for ``unitac`` on fixed-base arms (None: TrainOptions' default); jobs: robots run
    at once, one worker process each (1: one after the other in this process; None: one per
    robot, at most one per core; `run_robots`); collect_workers: processes of each
    collection (None: one per core, or shared out among the jobs)."""

    out: Path = Path("runs/demo")
    robots: tuple[str, ...] = ROBOTS
    configurations: int | None = None
    duration_s: float | None = None
    rate_hz: float | None = None
    points: int | None = None
    seed: int = 0
    epochs: int = 30
    device: str = "cpu"
    methods: tuple[str, ...] | None = None
    splits: tuple[str, ...] | None = None
    docs: Path | None = None
    progress: bool = True
    augment: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    jobs: int | None = 1
    collect_workers: int | None = None


def cpu_s() -> float:
    """CPU time [s] of this process (all its threads) plus that of its finished child
    processes (the collection workers): what a shared machine's load does not inflate."""
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + kids.ru_utime + kids.ru_stime


class StageClock:
    """Where one robot's demo spends its time: per stage, the wall time [s]
    (`time.perf_counter`) and the CPU time [s] (`cpu_s`). ``stages`` holds, in order,
    ``{"stage": name, "wall_s": s, "cpu_s": s}`` (the report's ``meta["stages"]``)."""

    def __init__(self) -> None:
        self.stages: list[dict[str, Any]] = []

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the block as stage `name` (recorded also when it raises)."""
        w0, c0 = time.perf_counter(), cpu_s()
        try:
            yield
        finally:
            self.stages.append(
                {
                    "stage": name,
                    "wall_s": round(time.perf_counter() - w0, 2),
                    "cpu_s": round(cpu_s() - c0, 2),
                }
            )

    def lines(self, *, min_wall_s: float = 1.0) -> list[str]:
        """The log's stage lines: one per stage of at least `min_wall_s` [s] wall, then one
        line for all shorter stages together."""
        big = [st for st in self.stages if st["wall_s"] >= min_wall_s]
        small = [st for st in self.stages if st["wall_s"] < min_wall_s]
        out = [f"   stage {'(wall / CPU s)':34s}"]
        out += [
            f"   stage {st['stage']:34s} {st['wall_s']:6.1f} / {st['cpu_s']:6.1f}" for st in big
        ]
        if small:
            w = sum(st["wall_s"] for st in small)
            c = sum(st["cpu_s"] for st in small)
            name = f"{len(small)} stages under {min_wall_s:g} s"
            out.append(f"   stage {name:34s} {w:6.1f} / {c:6.1f}")
        return out


def demo_markers(robot: RobotModel, *, seed: int = 0) -> MarkerSet:
    """The robot's paper marker layout (`unitac.robots.layouts.paper_layout`)."""
    from .robots.layouts import paper_layout

    return paper_layout(robot, seed=seed)


def live_markers(robot: RobotModel, paper: MarkerSet, *, seed: int = 0) -> MarkerSet:
    """The live bundle's markers: our protocol's layout (`unitac.robots.layouts.unitac_layout`:
    the paper's markers, same ids and points, plus those it adds; Spot: 8 arm + 8 gripper), or
    `paper` itself where the ``unitac`` layout adds none (FR3)."""
    from .robots.layouts import unitac_layout

    live = unitac_layout(robot, seed=seed)
    for mk in paper:
        same = live.by_id(mk.id)
        if same.link != mk.link or not np.allclose(same.point.p_link, mk.point.p_link):
            raise ConfigError(
                f"the unitac layout's marker {mk.id} is not the paper layout's", field="markers"
            )
    return paper if len(live) == len(paper) else live


def extra_marker_ids(paper: MarkerSet, live: MarkerSet) -> tuple[int, ...]:
    """Ids of the markers of `live` that the `paper` layout lacks (empty: the same layout)."""
    have = set(paper.ids)
    return tuple(i for i in live.ids if i not in have)


def collect(
    robot: RobotModel,
    markers: MarkerSet,
    out: Path,
    *,
    instance: int,
    configurations: int,
    duration_s: float,
    rate_hz: float,
    points: int,
    seed: int,
    progress: bool,
    workers: int | None = None,
    marker_ids: tuple[int, ...] | None = None,
) -> Path:
    """Collect (or resume) one simulated dataset with the collector, configurations spread
    over `workers` processes like ``unitac collect`` (None: one per core,
    `unitac.collect.parallel.default_workers`; 1: in this process). The dataset is the same
    whatever the number of workers (the collector seeds each recording from its key).
    marker_ids: record only these markers of `markers` (None: all; the no-contact recording of
    every configuration is always made)."""
    from .collect.parallel import ParallelOptions, default_workers
    from .collect.prompts import TerminalObserver
    from .collect.protocol import ProtocolSpec
    from .collect.session import CollectionConfig, CollectionSession, SimRecorder
    from .sources.sim import SimSource

    spec = ProtocolSpec(
        "demo", configurations=configurations, rate_hz=rate_hz, duration_s=duration_s, points=points
    )
    config = CollectionConfig(
        out=out,
        spec=spec,
        markers=markers,
        seed=seed,
        instance=instance,
        source="sim",
        marker_ids=marker_ids,
    )
    sim = SimSource(robot, rate_hz=rate_hz, seed=seed, instance=instance)
    recorder = SimRecorder(sim)
    try:
        session = CollectionSession(
            robot, recorder, config, observer=TerminalObserver(progress=progress, verbose=False)
        )
        n = default_workers() if workers is None else workers
        session.run(
            run_info={"command": "unitac demo"},
            parallel=ParallelOptions(workers=n) if n > 1 else None,
        )
    finally:
        recorder.close()
    return out


def demo_steps(robots: Sequence[str], methods: Sequence[str], splits: Sequence[str]) -> int:
    """Steps of the demo's overall progress: per robot two collections, one training per
    split and method (model-based: fixed-base arms only), the final bundle."""
    from .robots import load_robot

    n = 0
    for name in robots:
        floating = load_robot(name).floating_base
        per_split = sum(1 for m in methods if not (m == "model-based" and floating))
        n += 2 + len(splits) * per_split + 1
    return n


def run_demo(opts: DemoOptions, *, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run everything; returns {robot: {split: {method: Metrics}}} plus timings."""
    from ._progress import progress_bar
    from .data.outputs import claim_output_dir

    methods, splits = _choices(opts)
    # refuse a folder that holds anything but an earlier demo (never write over user files)
    claim_output_dir(opts.out, kind="demo")
    t_all = time.perf_counter()
    summary: dict[str, Any] = {"robots": {}, "timing_s": {}}
    # one overall bar with the time left (a line per step when stderr is a log)
    overall = progress_bar(
        demo_steps(opts.robots, methods, splits),
        desc="demo",
        unit="step",
        enabled=opts.progress,
        each=True,
    )
    jobs = default_jobs(len(opts.robots)) if opts.jobs is None else opts.jobs
    jobs = max(1, min(jobs, len(opts.robots)))
    try:
        if jobs == 1:
            for name in opts.robots:
                summary["robots"][name] = _run_robot(
                    name, opts, methods, splits, overall=overall, log=log
                )
        else:
            log(f"unitac demo: {', '.join(opts.robots)} at once ({jobs} worker processes)")
            summary["robots"] = run_robots(
                opts.robots, opts, methods, splits, jobs=jobs, overall=overall, log=log
            )
    finally:
        overall.close()
    summary["timing_s"]["jobs"] = jobs
    summary["timing_s"]["total"] = round(time.perf_counter() - t_all, 1)
    t0, c0 = time.perf_counter(), cpu_s()
    _write_summary(opts, summary)
    log(
        f"   stage {'results.md/json' + (' + docs' if opts.docs else ''):34s} "
        f"{time.perf_counter() - t0:6.1f} / {cpu_s() - c0:6.1f}"
    )
    log(f"unitac demo: done in {summary['timing_s']['total']:.0f} s; reports under {opts.out}/")
    return summary


def _choices(opts: DemoOptions) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The methods and splits to run (default: all), every name checked, robots too."""
    from .models.bundle import METHODS
    from .models.splits import SPLITS

    methods = tuple(opts.methods or METHODS)
    splits = tuple(opts.splits or SPLITS)
    for m in methods:
        if m not in METHODS:
            raise UnknownNameError("method", m, METHODS)
    for s in splits:
        if s not in SPLITS:
            raise UnknownNameError("split", s, SPLITS)
    for r in opts.robots:
        if r not in ROBOTS:
            raise UnknownNameError("demo robot", r, ROBOTS)
    return methods, splits


def _sizes(name: str, opts: DemoOptions) -> dict[str, float]:
    """The robot's demo sizes (DEFAULT_SIZES) with the options' overrides."""
    sizes = dict(DEFAULT_SIZES[name])
    for key in ("configurations", "duration_s", "points", "rate_hz"):
        value = getattr(opts, key)
        if value is not None:
            sizes[key] = value
    if int(sizes["configurations"]) < 2:
        raise ConfigError(
            "the demo needs at least 2 configurations (held-out split)", field="configurations"
        )
    return sizes


def _run_robot(
    name: str,
    opts: DemoOptions,
    methods: Sequence[str],
    splits: Sequence[str],
    *,
    overall: Any,
    log: Callable[[str], None],
) -> dict[str, Any]:
    """One robot: collect both instances, train and score every split and method, train and
    calibrate the final bundle, write ``OUT/<robot>/report.*``. Returns {"results", "meta"}."""
    from .data.outputs import claim_output_dir
    from .models.evaluate import frame_regions
    from .models.frames import load_training_data, rest_postures, rest_torques
    from .models.report import table_markdown, write_report
    from .models.train import TrainOptions
    from .robots import load_robot

    t_robot = time.perf_counter()
    clock = StageClock()
    robot = load_robot(name)
    sizes = _sizes(name, opts)
    markers = demo_markers(robot, seed=opts.seed)
    root = claim_output_dir(opts.out / name, kind="demo")
    log(
        f"== {name}: {len(markers)} markers, {int(sizes['configurations'])} configurations x "
        f"{sizes['duration_s']} s at {sizes['rate_hz']:.0f} Hz, {int(sizes['points'])} "
        "points/configuration"
    )
    dirs = _collect_instances(name, robot, markers, root, sizes, opts, overall=overall, clock=clock)
    t_collect = time.perf_counter() - t_robot
    with clock.stage("collect extra markers"):
        live = _collect_extra(robot, markers, root, sizes, opts, log=log)
    with clock.stage("collect calibration touches"):
        live = replace(live, calib=_collect_calibration(robot, root, sizes, opts, log=log))
    with clock.stage("load frames"):
        frames = load_training_data(dirs).frames
    t0 = time.perf_counter()
    with clock.stage("surface + regions"):
        surface = robot.sample_surface(1500, rng=np.random.default_rng([opts.seed, 7919]))
        regions = frame_regions(frames, markers=markers, robot=robot, surface=surface)
    log(f"   surface sampled and regions labelled in {time.perf_counter() - t0:.0f} s")
    log(
        f"   {len(frames)} frames ({int(frames.contact.sum())} in contact), collected in "
        f"{t_collect:.0f} s"
    )
    train_opts = TrainOptions(epochs=opts.epochs, seed=opts.seed, device=opts.device)
    if opts.augment is not None:
        train_opts = replace(train_opts, augment=opts.augment)
    with clock.stage("tares"):
        scored = _Scoring(
            robot, markers, surface, frames, rest_torques(frames), rest_postures(frames), regions
        )
    results, train_s = _score_methods(
        name,
        scored,
        methods,
        splits,
        train_opts,
        seed=opts.seed,
        overall=overall,
        log=log,
        clock=clock,
    )
    bundle_path = _final_bundle(scored, dirs, root, train_opts, live=live, log=log, clock=clock)
    overall.update(1, what=f"{name} bundle")
    t_robot = time.perf_counter() - t_robot
    meta = _robot_meta(opts, sizes, markers, frames, train_s, bundle_path)
    meta.update(collect_s=round(t_collect, 1), robot_s=round(t_robot, 1))
    meta["stages"] = clock.stages  # the report's own writing is added after it (results.json)
    meta["live_bundle"] = _live_meta(live, dirs)
    header = (
        f"Simulated with `unitac demo` (seed {opts.seed}); {len(markers)} markers "
        f"({markers.layout}), {int(sizes['configurations'])} configurations, "
        f"{sizes['duration_s']} s recordings at {sizes['rate_hz']:.0f} Hz, "
        f"{int(sizes['points'])} non-marker points per configuration; {len(frames)} frames."
    )
    with clock.stage("report + plots"):
        write_report(root, name, results, header=header, meta=meta)
    log("")
    log(table_markdown(name, results))
    log("\n".join(clock.lines()))
    log(f"   bundle for `unitac live`: {bundle_path}   ({t_robot:.0f} s for {name})")
    return {"results": results, "meta": meta}


def _live_meta(live: _LiveData, dirs: Sequence[Path]) -> dict[str, Any]:
    """The report's ``meta["live_bundle"]``: its markers and the data it was trained on."""
    return {
        "markers": len(live.markers),
        "marker_layout": live.markers.layout,
        "extra_marker_ids": list(live.extra_ids),
        "extra_regions": live.extra_regions,
        "data": [str(dirs[0])] + ([str(live.data)] if live.data is not None else []),
        "extra_collect_s": live.collect_s,
    }


def _collect_instances(
    name: str,
    robot: RobotModel,
    markers: MarkerSet,
    root: Path,
    sizes: dict[str, float],
    opts: DemoOptions,
    *,
    overall: Any,
    clock: StageClock,
) -> list[Path]:
    """Instance 0 (markers, no-contact and point touches) and instance 1 (markers and
    no-contact) of one robot, each in ``root/data_instance<k>``."""
    dirs = []
    for instance in (0, 1):
        with clock.stage(f"collect instance {instance}"):
            d = _collect_one(robot, markers, root, sizes, opts, instance=instance)
        dirs.append(d)
        overall.update(1, what=f"{name} instance {instance} collected")
    return dirs


def _collect_one(
    robot: RobotModel,
    markers: MarkerSet,
    root: Path,
    sizes: dict[str, float],
    opts: DemoOptions,
    *,
    instance: int,
) -> Path:
    """Instance `instance` of one robot in ``root/data_instance<k>`` (`_collect_instances`)."""
    return collect(
        robot,
        markers,
        root / f"data_instance{instance}",
        instance=instance,
        configurations=int(sizes["configurations"]),
        duration_s=float(sizes["duration_s"]),
        rate_hz=float(sizes["rate_hz"]),
        points=int(sizes["points"]) if instance == 0 else 0,
        seed=opts.seed + 1000 * instance,
        progress=opts.progress,
        workers=opts.collect_workers,
    )


@dataclass(frozen=True)
class _LiveData:
    """What the live bundle trains on beyond the paper layout's instance 0: its markers (the
    ``unitac`` layout, or the paper's where that adds none), the ids the paper layout lacks,
    the folder of their instance-0 recordings (None: no extra markers), its collection
    time [s] and the extra markers per region; calib: the folder of the calibration-only
    touches (`_collect_calibration`; None: none)."""

    markers: MarkerSet
    extra_ids: tuple[int, ...]
    data: Path | None
    collect_s: float
    extra_regions: dict[str, int] = field(default_factory=dict)
    calib: Path | None = None


def _collect_like_instance0(
    robot: RobotModel,
    markers: MarkerSet,
    out: Path,
    sizes: dict[str, float],
    opts: DemoOptions,
    *,
    marker_ids: tuple[int, ...] | None = None,
) -> Path:
    """Touches of `markers` (only `marker_ids`, if given) at instance 0's configurations (same
    seed and sizes: the same postures as ``data_instance0``), no point touches, into `out`."""
    return collect(
        robot,
        markers,
        out,
        instance=0,
        configurations=int(sizes["configurations"]),
        duration_s=float(sizes["duration_s"]),
        rate_hz=float(sizes["rate_hz"]),
        points=0,
        seed=opts.seed,
        progress=opts.progress,
        marker_ids=marker_ids,
        workers=opts.collect_workers,
    )


def _collect_extra(
    robot: RobotModel,
    paper: MarkerSet,
    root: Path,
    sizes: dict[str, float],
    opts: DemoOptions,
    *,
    log: Callable[[str], None],
) -> _LiveData:
    """The recordings of the markers our ``unitac`` layout adds to the paper's, on instance 0
    with instance 0's configurations and seed (no point touches), in
    ``root/data_instance0_extra`` (resumable like the others); nothing where it adds none."""
    t0 = time.perf_counter()
    live = live_markers(robot, paper, seed=opts.seed)
    extra = extra_marker_ids(paper, live)
    if not extra:
        log(f"   live bundle: the {len(paper)} markers of the {paper.layout} layout")
        return _LiveData(paper, (), None, 0.0)
    counts = MarkerSet(robot.name, live.layout, tuple(live.by_id(i) for i in extra))
    where = ", ".join(f"{k} {n}" for k, n in counts.region_counts().items())
    d = _collect_like_instance0(
        robot, live, root / "data_instance0_extra", sizes, opts, marker_ids=extra
    )
    dt = round(time.perf_counter() - t0, 1)
    log(
        f"   live bundle: {len(live)} markers ({live.layout} layout: the paper's {len(paper)} + "
        f"{len(extra)}, ids {extra[0]}-{extra[-1]}: {where}); their instance-0 recordings in "
        f"{d}, {dt:.0f} s"
    )
    return _LiveData(live, extra, d, dt, counts.region_counts())


@dataclass(frozen=True)
class _Scoring:
    """What every method of one robot is trained and scored with: the robot, its markers and
    sampled surface, all frames, and per frame the tare (N, n) [Nm], the tare posture (N, n)
    [rad] and the region label (N,)."""

    robot: RobotModel
    markers: MarkerSet
    surface: list[SurfacePoint]
    frames: LabeledFrames
    tare: FloatArray
    q_rest: FloatArray
    regions: NDArray[np.str_]


def _score_methods(
    name: str,
    s: _Scoring,
    methods: Sequence[str],
    splits: Sequence[str],
    train_opts: TrainOptions,
    *,
    seed: int,
    overall: Any,
    log: Callable[[str], None],
    clock: StageClock,
) -> tuple[dict[str, dict[str, Any]], dict[str, float]]:
    """Train every method on each split's training part and score it on the test part.
    Returns {split: {method: Metrics}} and the training times {"split/method": s}."""
    from .models.evaluate import evaluate_bundle
    from .models.splits import make_split
    from .models.train import train

    results: dict[str, dict[str, Any]] = {}
    train_s: dict[str, float] = {}
    for split_name in splits:
        with clock.stage(f"{split_name} split"):
            split = make_split(s.frames, split_name, seed=seed)
            tr, te = s.frames.subset(split.train), s.frames.subset(split.test)
        results[split_name] = {}
        for method in methods:
            if method == "model-based" and s.robot.floating_base:
                continue  # fixed-base arms only
            t0 = time.perf_counter()
            with clock.stage(f"{split_name}/{method} train"):
                bundle = train(
                    method,
                    tr,
                    robot=s.robot,
                    markers=s.markers,
                    options=train_opts,
                    surface=s.surface,
                )
            t1 = time.perf_counter()
            with clock.stage(f"{split_name}/{method} eval"):
                metrics, _ = evaluate_bundle(
                    bundle,
                    te,
                    tare=s.tare[split.test],
                    regions=s.regions[split.test],
                    q_rest=s.q_rest[split.test],
                )
            t2 = time.perf_counter()
            results[split_name][method] = metrics
            train_s[f"{split_name}/{method}"] = round(t1 - t0, 2)
            overall.update(1, what=f"{name} {split_name} {method}")
            log(
                f"   {split_name:13s} {method:21s} acc {metrics.acc:5.1f} %  L2 "
                f"{metrics.l2_cm:5.1f} cm  "
                f"P/R {metrics.precision:5.1f}/{metrics.recall:5.1f}  (train {t1 - t0:.1f} s, "
                f"eval {t2 - t1:.1f} s)"
            )
    return results, train_s


#: calibration-only touches per configuration of the demo, at random points of the whole surface
#: (96, not 16: with 6x the held-out pairs, and k growing as their square root, FR3's region
#: probabilities on held-out presses reach 0.9 on 93 of 110 presses instead of 77, 0 wrong;
#: docs/behaviors.md, "Issue 11, session 13: decisions")
CALIBRATION_TOUCHES = 96


def _collect_calibration(
    robot: RobotModel,
    root: Path,
    sizes: dict[str, float],
    opts: DemoOptions,
    *,
    log: Callable[[str], None],
) -> Path | None:
    """Touches that only calibrate the live bundle: `CALIBRATION_TOUCHES` area-uniform random
    points of the robot's *whole* touchable surface (legs and gripper included: the paper
    layout's markers and point touches never reach them), touched at instance 0's
    configurations, in ``root/data_instance0_calib`` (resumable like the others). Without them
    the confidence of `unitac react` knows nothing of how touches there are estimated, and is
    sure of a wrong region (Spot: leg touches read as a side, gripper touches as the arm)."""
    from .robots.layouts import random_layout

    if int(sizes["configurations"]) < 1:
        return None
    t0 = time.perf_counter()
    calib = random_layout(robot, CALIBRATION_TOUCHES, seed=opts.seed + 0xCA1)
    d = _collect_like_instance0(robot, calib, root / "data_instance0_calib", sizes, opts)
    where = ", ".join(f"{k} {n}" for k, n in calib.region_counts().items())
    log(
        f"   calibration touches: {len(calib)} random surface points ({where}) x "
        f"{int(sizes['configurations'])} configurations in {d}, "
        f"{time.perf_counter() - t0:.0f} s"
    )
    return d


def _final_bundle(
    s: _Scoring,
    dirs: Sequence[Path],
    root: Path,
    train_opts: TrainOptions,
    *,
    live: _LiveData,
    log: Callable[[str], None],
    clock: StageClock,
) -> Path:
    """The bundle `unitac live` uses: our default on all of instance 0 (no point episodes) with
    `live`'s markers (the extra markers' recordings too, without their no-contact recordings:
    the paper dataset's are the same postures' rest), calibrated on instance 0's point
    recordings (issue 11; unitac.runtime.confidence)."""
    from .data.frames import LabeledFrames
    from .models.frames import load_training_data
    from .models.train import train
    from .runtime.confidence import calibrate_bundle

    frames = s.frames
    train_frames = frames.subset((frames.instance == 0) & (frames.kind != "point"))
    data, used = [str(dirs[0])], f"instance 0, marker + no_contact ({s.markers.layout} layout)"
    if live.data is not None:
        extra = load_training_data([live.data]).frames
        train_frames = LabeledFrames.concat([train_frames, extra.subset(extra.kind == "marker")])
        data.append(str(live.data))
        used += f" + marker (ids {live.extra_ids[0]}-{live.extra_ids[-1]}, {live.markers.layout})"
    with clock.stage("live bundle train"):
        final = train(
            "unitac",
            train_frames,
            robot=s.robot,
            markers=live.markers,
            options=train_opts,
            surface=s.surface,
            info={"data": data, "frames_used": used},
        )
        bundle_path: Path = final.save(root / "bundle")
    # its errors on touches it never trained on, for the region confidence of `unitac react`
    try:
        with clock.stage("calibration: whole-surface pairs"):
            pairs = _whole_surface_pairs(bundle_path, live.calib, log=log)
        with clock.stage("calibration: point pairs + store"):
            _, cal = calibrate_bundle(bundle_path, [dirs[0]], extra=pairs)
        log(
            f"   bundle calibrated on {cal.p_est.shape[0]} held-out estimates (median error "
            f"{100 * float(np.median(cal.errors_m)):.1f} cm)"
        )
        if live.calib is not None and final.config.get("refine") is not None:
            with clock.stage("physics confidence fit"):
                _physics_confidence(bundle_path, live.calib, log=log)
            if int(final.config.get("augment", {}).get("frames", 0)) > 0:
                with clock.stage("cell classifier fit"):
                    _cells(bundle_path, data, live.calib, log=log)
    except ConfigError as e:  # e.g. --points 0: no held-out touch to measure errors on
        log(f"   bundle NOT calibrated ({e}); `unitac react` needs `unitac calibrate`")
    return bundle_path


def _physics_confidence(bundle_path: Path, calib: Path, *, log: Callable[[str], None]) -> None:
    """Fit the live bundle's physics region confidence on the calibration-only touches and
    store it (`unitac.behaviors.physics_confidence`, as `unitac calibrate --calib-only`). The
    press-level decision map (`unitac calibrate --decision-map`) is not fitted: on the demo's
    data it cost FR3 4 right actions and removed no wrong one (docs/behaviors.md)."""
    from .behaviors import physics_confidence as pc
    from .behaviors.regions import builtin_region_map
    from .models.bundle import Bundle
    from .models.frames import load_training_data

    b = Bundle.load(bundle_path)
    robot = b.robot_model()
    frames = load_training_data([calib]).frames
    try:
        fit = pc.fit_confidence(b, builtin_region_map(robot.name).bind(robot), frames)
    except ConfigError as e:  # e.g. touches in one configuration only
        log(f"   physics confidence not fitted ({e})")
        return
    cfg, rep = fit.physics, fit.report
    pc.store(b, cfg, rep)
    b.save(bundle_path)
    log(
        f"   physics confidence fitted on {rep['frames']} held-out estimates: temperature "
        f"{cfg.temperature:g}, weight {cfg.weight:g}"
    )


def _cells(
    bundle_path: Path, data: Sequence[str], calib: Path, *, log: Callable[[str], None]
) -> None:
    """Fit the live bundle's surface-cell classifier and its pool (`unitac.cells_fit`, as
    `unitac calibrate --cells`) where the bundle trained on generated frames: the classifier
    needs touches over the whole surface, which recorded markers alone do not give (Spot's 120
    markers lie in 61 of its 129 cells; docs/behaviors.md, issue 11 session 19). The pool is
    kept only if it acts no worse on the calibration-only presses (else decisions as before)."""
    from .behaviors.regions import builtin_region_map
    from .cells_fit import fit_cells
    from .models.bundle import Bundle

    name = Bundle.load(bundle_path).robot_model().name
    try:
        rep = fit_cells(
            bundle_path, data=data, calib_only=[str(calib)], rmap=builtin_region_map(name)
        )
    except ConfigError as e:
        log(f"   surface-cell classifier not fitted ({e})")
        return
    pool = rep["pool"]
    how = (
        "not pooled (no pool as safe)"
        if pool is None
        else f"pooled a {pool['a']:g}, b {pool['b']:g}"
    )
    log(
        f"   surface-cell classifier: {rep['cells']} cells, "
        f"temperature {rep['temperature']:g}, {how}"
    )


def _whole_surface_pairs(
    bundle_path: Path, calib: Path | None, *, log: Callable[[str], None]
) -> Calibration | None:
    """The live bundle's held-out pairs on the calibration-only touches (None: none, or none
    detected: then the bundle is calibrated on instance 0's point touches alone)."""
    if calib is None:
        return None
    from .models.bundle import Bundle
    from .models.frames import load_training_data
    from .runtime.confidence import measure_calibration

    try:
        return measure_calibration(
            Bundle.load(bundle_path),
            load_training_data([calib]).frames,
            source=f"all recordings of {calib}",
        )
    except ConfigError as e:
        log(f"   calibration touches not used ({e})")
        return None


def _robot_meta(
    opts: DemoOptions,
    sizes: dict[str, float],
    markers: MarkerSet,
    frames: LabeledFrames,
    train_s: dict[str, float],
    bundle_path: Path,
) -> dict[str, Any]:
    """The report's ``meta`` of one robot (the caller adds collect_s and robot_s)."""
    import torch

    return {
        "command": " ".join(["unitac", *sys.argv[1:]])
        if sys.argv and "unitac" in sys.argv[0]
        else "unitac demo",
        "seed": opts.seed,
        "sizes": sizes,
        "markers": len(markers),
        "marker_layout": markers.layout,
        "frames": len(frames),
        "contact_frames": int(frames.contact.sum()),
        "epochs": opts.epochs,
        "collect_s": None,
        "robot_s": None,
        "train_s": train_s,
        "bundle": str(bundle_path),
        "machine": f"{platform.machine()}, {torch.get_num_threads()} torch threads",
    }


def _live_bundle_line(meta: dict[str, Any]) -> str:
    """One sentence for results.md: the markers and data the live bundle was trained on."""
    live = meta["live_bundle"]
    data = " + ".join(f"`{Path(d).name}`" for d in live["data"])
    if not live["extra_marker_ids"]:
        return (
            f"Live bundle (`bundle`, for `unitac live`): trained on {data}, "
            f"the {live['markers']} markers of the {live['marker_layout']} layout."
        )
    ids = live["extra_marker_ids"]
    where = ", ".join(f"{n} {k}" for k, n in live["extra_regions"].items())
    return (
        f"Live bundle (`bundle`, for `unitac live`): trained on {data}, {live['markers']} "
        f"markers ({live['marker_layout']} layout: the paper's {meta['markers']} + {where}, "
        f"ids {ids[0]}-{ids[-1]}, collected in {live['extra_collect_s']} s); the tables above "
        "use the paper layout's data only."
    )


def _write_summary(opts: DemoOptions, summary: dict[str, Any]) -> None:
    from .models.report import region_markdown, sensing_markdown, table_markdown

    lines = ["# UniTac demo results", ""]
    lines.append(
        f"Made by `unitac demo` (seed {opts.seed}, {opts.epochs} epochs) in "
        f"{summary['timing_s']['total']:.0f} s. Published numbers: the paper's Table 1 (random "
        "80/20 frame split, real robots). Splits: see `unitac.models.splits`."
    )
    lines.append("")
    for name, doc in summary["robots"].items():
        meta = doc["meta"]
        lines.append(f"## {name}")
        lines.append("")
        lines.append(
            f"{meta['markers']} markers ({meta['marker_layout']}), sizes "
            f"{json.dumps(meta['sizes'])}, "
            f"{meta['frames']} frames ({meta['contact_frames']} in contact); collection "
            f"{meta['collect_s']} s, "
            f"all of {name} {meta['robot_s']} s."
        )
        lines.append("")
        lines.append(_live_bundle_line(meta))
        lines.append("")
        lines.append(table_markdown(name, doc["results"]))
        lines.append(sensing_markdown(name, doc["results"]))
        lines.append(region_markdown(name, doc["results"]))
        curves = sorted(p.name for p in (opts.out / name).glob("accuracy_vs_eps_*.png"))
        lines.append("Curves: " + ", ".join(f"[{c}]({name}/{c})" for c in curves))
        lines.append("")
    text = "\n".join(lines)
    from .data.writer import atomic_write_bytes

    atomic_write_bytes(opts.out / "results.md", text.encode())
    doc = {
        "options": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(opts).items()},
        "timing_s": summary["timing_s"],
        "robots": {
            n: {
                "meta": d["meta"],
                "splits": {
                    s: {m: x.to_json() for m, x in bm.items()} for s, bm in d["results"].items()
                },
            }
            for n, d in summary["robots"].items()
        },
    }
    atomic_write_bytes(
        opts.out / "results.json", json.dumps(doc, indent=1, default=lambda o: None).encode()
    )
    if opts.docs is not None:
        import shutil

        docs = Path(opts.docs)
        (docs / "results").mkdir(parents=True, exist_ok=True)
        for name in summary["robots"]:
            for png in (opts.out / name).glob("accuracy_vs_eps_*.png"):
                shutil.copy(png, docs / "results" / f"{name}_{png.name}")
        text_docs = text
        for name in summary["robots"]:
            text_docs = text_docs.replace(
                f"]({name}/accuracy_vs_eps_", f"](results/{name}_accuracy_vs_eps_"
            )
        target = docs / "results.md"
        if target.exists() and NOTES_MARK in target.read_text():
            # keep the hand-written notes below the mark
            text_docs += "\n" + NOTES_MARK + target.read_text().split(NOTES_MARK, 1)[1]
        target.write_text(text_docs)
        (docs / "results" / "results.json").write_text(
            json.dumps(doc, indent=1, default=lambda o: None)
        )


# --- the robots at once: ``unitac demo --jobs N`` ------------------------------------------
# The robots of ``unitac demo --jobs N``: one spawned worker process per robot, N at once.
#
# Each worker runs one robot's whole demo (`unitac.demo._run_robot`: collections, every method x
# split, the live bundle, its calibration, the report) exactly as the one-process demo does, with
# the same seeds: every file it writes is the same as a ``--jobs 1`` run's (the timings aside, and
# the torch thread count named in the report's ``meta["machine"]``). The parent keeps the overall
# progress and prints what the workers send, a whole message at a time, each line prefixed by its
# robot (``[fr3] ...``), so two robots' lines never mix within a line. The docs (results.md,
# results.json, the curves) are written once by the parent after all robots.
#
# A worker ignores Ctrl-C (the parent's to handle: it stops every worker, and a second run resumes
# the collections); on Linux it dies with its parent (``PR_SET_PDEATHSIG``). A worker's UniTacError
# reaches the user as one line naming the robot (its traceback only behind ``--debug``); a worker
# that dies (e.g. killed for memory) stops the demo with a one-line error too.

#: how long the parent waits for a worker's message before checking that all still run [s]
JOBS_POLL_S = 0.5


def default_jobs(n_robots: int) -> int:
    """Robots at once when ``--jobs`` is not given: one per robot, at most one per core."""
    from .collect.parallel import default_workers

    return max(1, min(n_robots, default_workers()))


class RemoteTraceback(Exception):
    """A worker's traceback, as the cause of the error it raised here (``--debug`` shows it)."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self.text = text

    def __str__(self) -> str:
        return self.text


class _RemoteSteps:
    """The overall progress bar's `update` inside a worker: each step goes to the parent."""

    def __init__(self, events: Any, name: str) -> None:
        self.events, self.name = events, name

    def update(self, n: int = 1, *, what: str | None = None) -> None:
        self.events.put(("step", self.name, (n, what)))


class _LineSender(io.TextIOBase):
    """A worker's sys.stdout / sys.stderr: complete lines go to the parent as one "log"
    message per write (what the collector prints), the rest when a newline or `close` comes."""

    def __init__(self, events: Any, name: str) -> None:
        super().__init__()
        self.events, self.name, self._buf = events, name, ""

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        self._buf += text
        if "\n" in self._buf:
            done, self._buf = self._buf.rsplit("\n", 1)
            self.events.put(("log", self.name, done))
        return len(text)

    def close(self) -> None:
        if self._buf:
            self.events.put(("log", self.name, self._buf))
            self._buf = ""
        super().close()


def _worker_main(
    name: str,
    opts: DemoOptions,
    methods: tuple[str, ...],
    splits: tuple[str, ...],
    threads: int,
    events: Any,
    parent_pid: int,
) -> None:
    """One robot's demo in this (spawned) process; messages to `events`: ("log", name, text),
    ("step", name, (n, what)), then ("done", name, {"results", "meta"}) or ("error", name,
    (text, ours, traceback))."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    from .collect.parallel import _die_with_parent

    _die_with_parent(parent_pid)
    import torch

    torch.set_num_threads(threads)

    def log(text: str) -> None:
        events.put(("log", name, text))

    out = _LineSender(events, name)
    sys.stdout = sys.stderr = out  # the collector's own lines: prefixed by the parent too
    try:
        doc = _run_robot(name, opts, methods, splits, overall=_RemoteSteps(events, name), log=log)
    except UniTacError as e:
        events.put(("error", name, (str(e), True, traceback.format_exc())))
    except Exception as e:  # a bug: one line here, the traceback behind --debug
        events.put(("error", name, (f"{type(e).__name__}: {e}", False, traceback.format_exc())))
    else:
        events.put(("done", name, doc))
    finally:
        out.close()
        sys.stdout, sys.stderr = sys.__stdout__, sys.__stderr__
        events.close()
        events.join_thread()  # every message is in the pipe before this process ends


def worker_failure(name: str, text: str, ours: bool, tb: str) -> Exception:
    """The error a failed robot raises in the parent: one line naming the robot (ours: a
    `UniTacError`; a bug: a RuntimeError), the worker's traceback as its cause."""
    err: Exception
    if ours:
        err = UniTacError(f"{name}: {text}")
    else:
        err = RuntimeError(f"{name} demo worker failed: {text}")
    err.__cause__ = RemoteTraceback(tb)
    return err


def run_robots(
    names: Sequence[str],
    opts: DemoOptions,
    methods: tuple[str, ...],
    splits: tuple[str, ...],
    *,
    jobs: int,
    overall: Any,
    log: Callable[[str], None],
) -> dict[str, dict[str, Any]]:
    """Run `names` on up to `jobs` worker processes at once; {robot: {"results", "meta"}} in
    the order of `names`. Each worker gets ``threads // jobs`` torch threads (at least 1) and
    its collections ``cores // jobs`` processes, unless `opts` sets them."""
    import torch

    from .collect.parallel import default_workers

    threads = max(1, torch.get_num_threads() // jobs)
    if opts.collect_workers is None:
        opts = replace(opts, collect_workers=max(1, default_workers() // jobs))
    opts = replace(opts, progress=False)  # the parent's overall bar only
    mp = multiprocessing.get_context("spawn")
    events: Any = mp.Queue()
    pending = list(names)
    running: dict[str, Any] = {}
    docs: dict[str, dict[str, Any]] = {}
    try:
        while pending or running:
            while pending and len(running) < jobs:
                name = pending.pop(0)
                args = (name, opts, methods, splits, threads, events, os.getpid())
                p = mp.Process(target=_worker_main, args=args, name=f"unitac-demo-{name}")
                p.start()
                running[name] = p
            try:
                kind, name, payload = events.get(timeout=JOBS_POLL_S)
            except queue.Empty:
                _check_alive(running)
                continue
            if kind == "log":
                for line in str(payload).split("\n"):
                    log(f"[{name}] {line}".rstrip())
            elif kind == "step":
                overall.update(payload[0], what=payload[1])
            elif kind == "done":
                docs[name] = payload
                running.pop(name).join()
            elif kind == "error":
                raise worker_failure(name, *payload)
    finally:
        _stop(list(running.values()))
        events.cancel_join_thread()
        events.close()
    return {n: docs[n] for n in names}


def _check_alive(running: dict[str, Any]) -> None:
    """Raise when a worker ended without its results (killed, or crashed outside Python)."""
    for name, p in running.items():
        if p.exitcode is not None:
            raise UniTacError(
                f"{name}: the demo worker (pid {p.pid}) died with {exit_text(p.exitcode)}; "
                "collected data is kept, run the same command again to resume"
            )


def _stop(procs: Sequence[Any]) -> None:
    """End the workers still running (their collection workers die with them)."""
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=10)


def parse_list(text: str | None, valid: Sequence[str], kind: str) -> tuple[str, ...] | None:
    if not text:
        return None
    items = tuple(t.strip() for t in text.split(",") if t.strip())
    for it in items:
        if it not in valid:
            raise UnknownNameError(kind, it, valid)
    return items
