"""Why a trained bundle's live estimates in ``unitac react`` differ from its held-out ones:
one simulated react run with every frame recorded, then a table per touch.

    .venv/bin/python benchmarks/react_diagnose.py --bundle DIR [--robot spot_arm | fr3]
        [--script examples/touches_spot.yaml | --generate 20] [--seed 0] [--instance 0]
        [--no-confidence] [--frames OUT.npz] [--trace TEXT]

Any robot ``unitac react`` simulates: Spot with its posture executor, FR3 in its pick scene
with the franka executor (the script defaults to examples/touches_{fr3,spot}.yaml).

Per touch: the true contact point (mean over the frames the simulator applies the force),
the point the dispatcher decided on and its error, the live estimate averaged over the press
(frames with contact probability >= 0.5), the same frames run offline through
``Bundle.predict`` with the live sensor's tare (identical to the live estimate when live ==
offline), and the tare offset: the sensor's tare minus the mean torque of the 0.3 s of rest
before the touch [Nm] (legs: max |.| over the 12 leg joints and |sum| of the knee joints; arm:
max |.|). A tare taken in another state than the rest before the touch is a constant torque
offset the network reads as a touch somewhere.

The dispatcher decides with the region confidence ``unitac react`` uses (the bundle's physics
confidence where it records one and the sensor refines). ``--trace TEXT``: for the touches
whose target or outcome contains TEXT (``gripper``, ``wrong``), one row per decided frame: the
network's point, the refined point, the refiner's candidate (-1: it fell back), SNR and
posterior spread, the link, the residual-transfer, physics (also where unused) and mixed
region probabilities, and the physics over every candidate (its best and the disc's choice's
cost): why a touch was decided as it was (docs/results.md, session 16 H3).

Then per touch, over the frames the dispatcher asked the confidence about (`press_probs`):
the estimate's error, and the p of the expected region in the mixture the dispatcher got, in
the residual transfer (with the frame's certainty where the calibration uses it) and in the
physics, median and at the first decided frame, the share of frames whose physics was used
and the refiner's SNR: which part holds p under the gate.

Then the detector's frame-level numbers inside the scene (`frame_stats`): recall over contact
frames and over the "late" ones (0.2 s or more after the simulator's touch began), precision
over the late and every no-contact frame (issue 11's target, as offline), and the share of
no-contact frames in the 1 s after a release that read as contact (the stance's rebound).

    .venv/bin/python benchmarks/react_diagnose.py --replay F.npz --bundle B [--bundle B2 ...]

replays the frames of a saved run (``--frames``: its torques and the live tare) through each
bundle's detector and press logic offline (`unitac.runtime.press.press_batch`, what the live
sensor computes) and prints the same numbers: detectors compared on one scene.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from unitac.behaviors.dispatch import Dispatcher
from unitac.behaviors.regions import builtin_region_map
from unitac.behaviors.scenario import (
    calibrated_sensor,
    franka_executor,
    run_scenario,
    spot_executor,
)
from unitac.behaviors.script import load_touch_script, region_touch_points
from unitac.errors import BundleError
from unitac.models.bundle import Bundle
from unitac.robots import load_robot
from unitac.runtime.sensor_options import SensorOptions
from unitac.sources.sim.source import SimSource
from unitac.types import ContactEstimate, JointFrame, TouchEvent

ROOT = Path(__file__).resolve().parent.parent


@dataclass
class Record:
    """Every frame of the run: t [s], q, tau (N, n), the sensor's tare (N, n) (NaN before the
    first), the live estimate (N, 3) and its contact probability (N,), the true point (N, 3)
    (NaN without contact)."""

    t: list[float] = field(default_factory=list)
    q: list[Any] = field(default_factory=list)
    tau: list[Any] = field(default_factory=list)
    tare: list[Any] = field(default_factory=list)
    p_est: list[Any] = field(default_factory=list)
    p_contact: list[float] = field(default_factory=list)
    p_true: list[Any] = field(default_factory=list)
    base_z: list[float] = field(default_factory=list)
    p_net: list[Any] = field(default_factory=list)
    link: list[Any] = field(default_factory=list)
    ref_k: list[int] = field(default_factory=list)
    ref_snr: list[float] = field(default_factory=list)
    ref_spread: list[float] = field(default_factory=list)

    def arrays(self) -> dict[str, Any]:
        return {
            k: np.asarray([x or "" for x in v], dtype=str)
            if k == "link"
            else np.asarray(v, np.float64)
            for k, v in self.__dict__.items()
        }


def _confidence(args: argparse.Namespace, classifier: Any, sensor: Any) -> Any:
    """The region confidence ``unitac react`` decides with (the physics mixed with the
    residual transfer where the bundle records one and the sensor refines), traced."""
    if args.no_confidence:
        return None
    from unitac.behaviors.confidence import RegionConfidence
    from unitac.behaviors.physics_confidence import bundle_confidence
    from unitac.runtime.confidence import Calibration

    b = Bundle.load(args.bundle)
    cal = Calibration.from_bundle(b)
    if cal is None:
        return None
    conf = bundle_confidence(
        b, classifier, RegionConfidence(classifier, cal, seed=args.seed), sensor
    )
    return TracedConfidence(conf)


class TracedConfidence:
    """A region confidence that records, per decided frame, t is set by the caller:
    the estimate, the residual-transfer probabilities, the physics' (None: fell back) and the
    mixture the dispatcher got (`trace`)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.t = float("nan")
        self.trace: list[dict[str, Any]] = []

    def region_probs(self, point: Any, q: Any, label: str | None = None) -> Any:
        from unitac.runtime.confidence import certainty_of

        out = self.inner.region_probs(point, q, label)
        inner = self.inner
        fb = getattr(inner, "fallback", inner)
        phys = whole = None
        source = getattr(inner, "source", None)
        post = None if source is None else source(np.asarray(point, dtype=np.float64))
        cert = certainty_of(post) if source is not None and fb.calibration.uses_certainty else None
        res = fb.region_probs(point, q, certainty=cert)  # the residual part the mixture used
        if post is not None:  # also where the physics was not used: what it would say
            phys = inner._probs(post, np.asarray(q, dtype=np.float64), inner.config.temperature)
            phys = {("" if post.used else "(unused) ") + k: v for k, v in phys.items()}
            if post.whole is not None:  # the physics over every candidate (no prior)
                wp = post.whole
                whole = inner._probs(wp, np.asarray(q, np.float64), inner.config.temperature)
                kmin = int(np.argmin(wp.cost))
                whole["best"] = float(wp.cost[kmin])
                if post.index.size:  # the physics cost of the window's choice
                    whole["chosen"] = float(wp.cost[post.index[np.argmin(post.cost)]])
        self.trace.append(
            {
                "t": self.t,
                "p": np.asarray(point).copy(),
                "res": dict(res),
                "phys": phys,
                "whole": whole,
                "out": dict(out),
            }
        )
        return out


def run(args: argparse.Namespace) -> tuple[Any, dict[str, Any], Any, Any]:
    """One react run as ``unitac react`` runs it (the simulator, the calibrated sensor, the
    dispatcher, the robot's simulated actions: Spot's postures, FR3's picks in the pick scene),
    recording every frame."""
    robot = load_robot(args.robot)
    rmap = builtin_region_map(str(robot.profile.region_map))
    scene = None
    sim_robot = robot
    if robot.profile.executor == "franka_pick":  # as `unitac react`: the arm in its pick scene
        from unitac.behaviors.franka import build_pick_scene

        scene = build_pick_scene(robot)
        sim_robot = scene.robot
    sim = SimSource(sim_robot, seed=args.seed, instance=args.instance, noise=not args.no_noise)
    classifier = rmap.bind(sim_robot)
    if args.generate:
        from unitac.behaviors.generate import GenerateOptions, generate_script

        seed = args.seed if args.scenario_seed is None else args.scenario_seed
        script = generate_script(
            classifier, sim.config.q_target, seed=seed, options=GenerateOptions(n=args.generate)
        )
    else:
        script = load_touch_script(args.script)
    if args.pause is not None or args.duration is not None:  # what-if: more rest, longer presses
        steps = tuple(
            replace(
                st,
                pause_s=st.pause_s if args.pause is None else args.pause,
                duration_s=st.duration_s if args.duration is None else args.duration,
            )
            for st in script.steps
        )
        script = replace(script, steps=steps)
    opts = SensorOptions(rest_track_s=args.rest_track_s or None, rest_quiet_s=args.rest_quiet_s)
    sensor, _, _ = calibrated_sensor(
        args.bundle, robot, iter(sim.step, None), quiet_s=1.0, options=opts
    )
    executor = (
        franka_executor(sim, scene, robot.home)
        if scene is not None
        else spot_executor(sim, sim_robot)
    )
    conf = _confidence(args, classifier, sensor)
    dispatcher = Dispatcher(classifier, executor, settings=rmap.dispatch, confidence=conf)
    rec = Record()
    refiner = sensor.refiner
    ref_out: list[int] = []
    ref_why: list[tuple[float, float]] = []  # per refined frame: SNR, posterior spread [m]
    if refiner is not None:  # the refiner's candidate index per refined frame (-1: fell back)
        step = refiner.step

        def traced_step(*a: Any, **k: Any) -> Any:
            out = step(*a, **k)
            ref_out.append(int(out.index[0]))
            ref_why.append((float(out.snr[0]), float(out.spread[0])))
            return out

        refiner.step = traced_step
        if args.trace and hasattr(refiner, "whole"):
            refiner.whole = True  # the trace's whole-surface physics (no decision uses it)
    nan3 = np.full(3, np.nan)

    def observe(frame: JointFrame, est: ContactEstimate | None, ev: TouchEvent | None) -> None:
        rec.t.append(frame.t)
        rec.q.append(frame.q)
        rec.tau.append(frame.tau)
        tare = sensor.tare
        rec.tare.append(tare if tare is not None else np.full(frame.q.shape, np.nan))
        rec.p_est.append(est.p_contact if est is not None else nan3)
        rec.p_contact.append(est.in_contact if est is not None else np.nan)
        rec.p_net.append(sensor._p_view.copy() if est is not None else nan3)
        rec.link.append(est.link if est is not None else None)
        new = len(ref_out) > ref_out_n[0]
        rec.ref_k.append(ref_out[-1] if new else -2)  # -2: not refined
        rec.ref_snr.append(ref_why[-1][0] if new else np.nan)
        rec.ref_spread.append(ref_why[-1][1] if new else np.nan)
        ref_out_n[0] = len(ref_out)
        if conf is not None:
            conf.t = frame.t
        p = sim.last_truth.p_base
        rec.p_true.append(p if p is not None else nan3)
        rec.base_z.append(float(sim.base_pose_world()[1][2]))

    ref_out_n = [0]
    points = region_touch_points(classifier, sim.config.q_target, seed=args.seed)
    res = run_scenario(sim, sensor, dispatcher, executor, script, points, observer=observe)
    print(f"tare updates by the rest tracker: {sensor.rest_updates} of {len(rec.t)} frames")
    return res, rec.arrays(), robot, conf


def report(res: Any, a: dict[str, Any], bundle: Bundle, *, legs: bool = True) -> None:
    """One line per touch (see the module doc); legs: the first 12 joints are legs (Spot;
    False: a fixed-base arm, every joint is the arm's)."""
    t = a["t"]
    n_leg = 12 if legs else 0
    knees = [2, 5, 8, 11]
    print(
        "| # | target | outcome | decided (label/region) | err dec [cm] | true point [m] | "
        "live press mean [m] | err mean [cm] | offline == live [cm] | tare off legs max / "
        "knee sum / arm max [Nm] |"
    )
    print("|---|---|---|---|---:|---|---|---:|---:|---|")
    rows: list[tuple[float | None, float, float, str]] = []
    ok = np.isfinite(a["tare"][:, 0])
    off_all = np.full_like(a["p_est"], np.nan)  # offline, the whole run at once (press state)
    try:
        off_all[ok] = bundle.predict(a["q"][ok], a["tau"][ok], tare=a["tare"][ok], t=t[ok]).p_base
    except BundleError as e:  # e.g. the leg-wrench feature needs the tare's posture
        print(f"offline == live not compared: {e}")
    for o in res.outcomes:
        w = (t >= o.t_start) & (t <= o.t_end)
        touch = w & np.isfinite(a["p_true"][:, 0])
        press = touch & (a["p_contact"] >= 0.5)
        pre = (t >= o.t_start - 0.3) & (t < o.t_start)
        p_true = a["p_true"][touch].mean(0) if touch.any() else np.full(3, np.nan)
        if press.any():
            live = a["p_est"][press].mean(0)
            off = off_all[press]
            diff = float(np.abs(off - a["p_est"][press]).max()) * 100
            err_mean = float(np.linalg.norm(live - p_true)) * 100
        else:
            live, diff, err_mean = np.full(3, np.nan), np.nan, np.nan
        if pre.any():
            d = a["tare"][pre].mean(0) - a["tau"][pre].mean(0)
            toff = (
                f"{np.abs(d[:n_leg]).max():.2f} / {abs(d[knees].sum()):.2f} / "
                f"{np.abs(d[n_leg:]).max():.2f}"
                if legs
                else f"- / - / {np.abs(d).max():.2f}"
            )
        else:
            toff = "-"
        err = f"{100 * o.error_m:.1f}" if o.error_m is not None else "-"
        fmt = lambda v: "[" + ", ".join(f"{x:+.2f}" for x in v) + "]"  # noqa: E731
        print(
            f"| {o.index + 1} | {o.target} | {o.outcome} | {o.label}/{o.region} | {err} "
            f"| {fmt(p_true)} | {fmt(live)} | {err_mean:.1f} | {diff:.2f} | {toff} |"
        )
        rows.append((o.error_m, err_mean / 100, diff / 100, toff))
    for d in res.dispatched:  # the body height after each action: a fallen robot senses nothing
        k = int(np.searchsorted(t, d.t + 6.0)) - 1
        print(f"t {d.t:6.2f} s: {d.action}; base height {a['base_z'][k]:.3f} m 6 s later")
    for note in res.notes:
        print(f"note: {note}")
    c = res.counts
    print(f"\n{c['right']} right, {c['missed']} missed, {c['wrong']} wrong of {c['touches']}")
    med = lambda v: 100 * float(np.nanmedian(np.asarray(v, dtype=float)))  # noqa: E731
    dec = [r[0] for r in rows if r[0] is not None]
    print(
        f"median [cm]: error at the decision {med(dec) if dec else float('nan'):.1f} "
        f"({len(dec)} touches), error of the press mean {med([r[1] for r in rows]):.1f}, "
        f"live - offline (max per press) {med([r[2] for r in rows]):.1f}"
    )


def _top(probs: dict[str, float] | None, n: int = 2) -> str:
    if probs is None:
        return "fell back"
    best = sorted(probs.items(), key=lambda kv: -kv[1])[:n]
    return " ".join(f"{k} {v:.2f}" for k, v in best)


def trace_touches(res: Any, a: dict[str, Any], trace: list[dict[str, Any]], which: str) -> None:
    """Per decided frame of the touches whose target or outcome contains `which` (e.g.
    ``gripper``, ``wrong``): the true point, the network's point and the refined one [m] (the
    refiner's candidate index, -1: it fell back, -2: not refined), the link, the
    residual-transfer and physics region probabilities and their mixture (the frame before
    the decision's time stamp: the trace is stamped by the observer)."""
    t = a["t"]
    fmt = lambda v: "[" + ", ".join(f"{x:+.3f}" for x in v) + "]"  # noqa: E731
    for o in res.outcomes:
        if which not in f"{o.target} {o.outcome}":
            continue
        touch = (t >= o.t_start) & (t <= o.t_end) & np.isfinite(a["p_true"][:, 0])
        p_true = a["p_true"][touch].mean(0) if touch.any() else np.full(3, np.nan)
        print(
            f"\n## touch {o.index + 1} {o.target} -> {o.outcome} {o.label}/{o.region} "
            f"p {o.confidence}; true point {fmt(p_true)}"
        )
        print(
            "| t [s] | net [m] | refined [m] | k | SNR | spread [m] | link | residual | "
            "physics | mixed | physics, whole surface |"
        )
        print("|---:|---|---|---:|---:|---:|---|---|---|---|---|")
        for e in trace:
            if not o.t_start - 0.05 <= e["t"] <= o.t_end + 0.5:
                continue
            i = min(int(np.searchsorted(t, e["t"])), len(t) - 1)
            print(
                f"| {e['t']:.2f} | {fmt(a['p_net'][i])} | {fmt(a['p_est'][i])} | "
                f"{int(a['ref_k'][i])} | {a['ref_snr'][i]:.1f} | {a['ref_spread'][i]:.3f} | "
                f"{a['link'][i]} | {_top(e['res'])} | "
                f"{_top(e['phys'])} | {_top(e['out'])} | {_top(e['whole'], 4)} |"
            )


def _p_of(probs: dict[str, float] | None, region: str | None) -> float:
    """The probability of `region` in a traced probability dict (None region: no region, 1 -
    the sum; physics entries that were not used carry an "(unused) " prefix)."""
    if probs is None:
        return float("nan")
    clean = {k.removeprefix("(unused) "): v for k, v in probs.items() if isinstance(v, float)}
    clean.pop("best", None)
    clean.pop("chosen", None)
    if region is None:
        return max(0.0, 1.0 - sum(clean.values()))
    return float(clean.get(region, 0.0))


def press_probs(res: Any, a: dict[str, Any], trace: list[dict[str, Any]]) -> None:
    """Per touch, over its decided frames (the dispatcher asked the confidence): how many,
    the estimate's error [cm] (median, and at the first decided frame), the p of the touch's
    expected region (None: no region) in the mixture the dispatcher got, in the residual
    transfer and in the physics (where the refiner used it; median over frames and the first
    decided frame 0.25 s into the press, where the confirm window closes), the share of frames
    whose physics was used, and the refiner's SNR (median): which part holds p down."""
    t = a["t"]
    print(
        "\n| # | expect | outcome | p | frames | err med / first [cm] | p mixed med / first | "
        "p residual med / first | p physics med / first | physics used | SNR |"
    )
    print("|---|---|---|---:|---:|---|---|---|---|---:|---:|")
    for o in res.outcomes:
        es = [e for e in trace if o.t_start - 0.05 <= e["t"] <= o.t_end + 0.5]
        if not es:
            continue
        touch = (t >= o.t_start) & (t <= o.t_end) & np.isfinite(a["p_true"][:, 0])
        p_true = a["p_true"][touch].mean(0) if touch.any() else np.full(3, np.nan)
        err = [100 * float(np.linalg.norm(e["p"] - p_true)) for e in es]
        cols = []
        for key in ("out", "res", "phys"):
            v = np.array([_p_of(e[key], o.expect) for e in es])
            cols.append(f"{np.nanmedian(v) if np.isfinite(v).any() else np.nan:.2f} / {v[0]:.2f}")
        used = np.mean(
            [
                e["phys"] is not None and not any(k.startswith("(unused)") for k in e["phys"])
                for e in es
            ]
        )
        idx = [min(int(np.searchsorted(t, e["t"])), len(t) - 1) for e in es]
        snr = float(np.nanmedian(a["ref_snr"][idx])) if idx else float("nan")
        conf = "-" if o.confidence is None else f"{o.confidence:.2f}"
        print(
            f"| {o.index + 1} | {o.expect} | {o.outcome} {o.reason} | {conf} | {len(es)} | "
            f"{np.median(err):.1f} / {err[0]:.1f} | {cols[0]} | {cols[1]} | {cols[2]} | "
            f"{used:.2f} | {snr:.1f} |"
        )


def frame_stats(a: dict[str, Any], hit: Any) -> dict[str, float]:
    """Frame-level detection in a recorded scene: recall [%] over contact frames (the
    simulator applies a force: ``p_true`` finite) and over late ones (>= 0.2 s after that
    touch began), precision [%] over the late and every no-contact frame, and the share [%]
    of no-contact frames within 1 s after a touch ended that read as contact; hit (N,) bool."""
    t = np.asarray(a["t"])
    c = np.isfinite(a["p_true"][:, 0])
    edge = np.diff(c.astype(np.int8), prepend=0)
    start = np.maximum.accumulate(np.where(edge == 1, t, -np.inf))
    end = np.maximum.accumulate(np.where(np.diff(c.astype(np.int8), append=0) == -1, t, -np.inf))
    late = c & (t - start >= 0.2)
    post = ~c & (t - end <= 1.0)
    tp_l, fp = float(np.sum(hit & late)), float(np.sum(hit & ~c))
    pct = lambda num, den: 100.0 * num / den if den > 0 else float("nan")  # noqa: E731
    return {
        "recall": pct(float(np.sum(hit & c)), float(c.sum())),
        "recall_late": pct(tp_l, float(late.sum())),
        "precision_late": pct(tp_l, tp_l + fp),
        "post_release_hit": pct(float(np.sum(hit & post)), float(post.sum())),
        "touches": float(np.sum(edge == 1)),
    }


def replay(bundle_dir: Path, a: dict[str, Any]) -> tuple[Any, Any]:
    """The bundle's detector over a saved run's frames (torques, the live tare, times):
    (hit (N,) bool, z (N,)); frames before the sensor's first tare are no hit."""
    from unitac.models.detector import Detector
    from unitac.runtime.press import PressSpec, press_batch

    b = Bundle.load(bundle_dir)
    det = Detector.from_config(b.config, b.tensors)
    if det is None:
        raise SystemExit(f"{bundle_dir}: no tare-norm detector")
    ok = np.isfinite(a["tare"][:, 0])
    _, z = press_batch(
        a["tau"][ok],
        a["tare"][ok],
        a["t"][ok],
        sigma=det.sigma,
        threshold=det.threshold,
        spec=PressSpec.from_json(b.config["press"]),
        proj=det.proj,
    )
    zz = np.zeros(ok.shape[0])
    zz[ok] = z
    return zz > det.threshold, zz


def print_stats(name: str, st: dict[str, float]) -> None:
    print(
        f"| {name} | {st['touches']:.0f} | {st['recall']:.1f} | {st['recall_late']:.1f} | "
        f"{st['precision_late']:.1f} | {st['post_release_hit']:.1f} |"
    )


STATS_HEAD = (
    "| detector | touches | recall | recall late | precision late | post-release read as "
    "contact |\n|---|---:|---:|---:|---:|---:|"
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundle", type=Path, required=True, action="append")
    ap.add_argument("--replay", type=Path, help="a saved run's frames (npz): replay only")
    ap.add_argument("--robot", default="spot_arm")
    ap.add_argument(
        "--script", type=Path, help="touch script (default: examples/touches_{fr3,spot}.yaml)"
    )
    ap.add_argument("--generate", type=int, default=0)
    ap.add_argument("--scenario-seed", type=int)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--instance", type=int, default=0)
    ap.add_argument("--no-confidence", action="store_true")
    ap.add_argument("--no-noise", action="store_true", help="ideal sensors (no noise, drift)")
    ap.add_argument("--pause", type=float, help="every touch's pause_s [s] (what-if)")
    ap.add_argument("--duration", type=float, help="every touch's duration_s [s] (what-if)")
    ap.add_argument(
        "--rest-track-s", type=float, default=0.0, help="follow the rest torques (0: off)"
    )
    ap.add_argument("--rest-quiet-s", type=float, default=SensorOptions().rest_quiet_s)
    ap.add_argument("--frames", type=Path, help="save every frame (npz)")
    ap.add_argument(
        "--trace", help="per decided frame of the touches whose target/outcome has this text"
    )
    args = ap.parse_args(argv)
    if args.replay:
        a = dict(np.load(args.replay))
        print(STATS_HEAD)
        print_stats("live (as recorded)", frame_stats(a, a["p_contact"] >= 0.5))
        for b in args.bundle:
            print_stats(str(b), frame_stats(a, replay(b, a)[0]))
        return 0
    args.bundle = args.bundle[0]
    if args.script is None:
        name = "fr3" if args.robot == "fr3" else "spot"
        args.script = ROOT / f"examples/touches_{name}.yaml"
    res, a, robot, conf = run(args)
    bundle = Bundle.load(args.bundle)
    bundle.attach_robot(robot)
    if args.frames:
        np.savez_compressed(args.frames, **a)
    report(res, a, bundle, legs=robot.profile.executor == "spot")
    if isinstance(conf, TracedConfidence):
        press_probs(res, a, conf.trace)
    if args.trace and isinstance(conf, TracedConfidence):
        trace_touches(res, a, conf.trace, args.trace)
    print(STATS_HEAD)
    print_stats("live", frame_stats(a, a["p_contact"] >= 0.5))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
