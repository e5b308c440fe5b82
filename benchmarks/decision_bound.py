"""What the joint torques can decide at all: the decision bound of the react scenarios' touches.

    .venv/bin/python benchmarks/decision_bound.py [--robots fr3 spot_arm] [--seeds 3 4 5]
        [--instances 0 1] [--generate 20] [--draws 16] [--samples 6000] [--out X.json]
        [--react OUTCOMES.json ...] [--rows EARLIER.json]

The touches of `benchmarks/react_outcomes.py`'s runs, built as ``unitac react`` builds them
(the shipped examples/touches_*.yaml with the region touch points of the run's seed, and
``--generate 20 --scenario-seed seed+100``), at the posture the simulated robot settles in
(instance and seed), each with its scripted force along the inward normal. Touches made
while an action runs (``during_action``) are left out: the dispatcher's gating decides them,
not sensing. Per touch, `unitac.models.identifiability.DecisionBound` (exact quasi-static
model, the robot's sensor noise, posterior over all surface samples, region probabilities
through the built-in region map), over `draws` noise draws, for the variants

- ``press``: the noise of a 0.5 s press (the frames averaged) and of the 0.5 s tare;
- ``frame``: a single frame's noise (and the tare's);
- ``press+prior``: the press, with the generated scenarios' own prior instead of a uniform
  one (each mapped region as likely as any other whatever its area, the unmapped surface
  15 %; `scenario_prior`): what an estimator that knew how the touches are drawn could do;
- ``press+model`` (standing robots): the press, plus the refiner's model error of the legs'
  wrench at a typical force (`refine_floating.DEFAULT_ERROR_WRENCH` x F0 = 10 N: foot
  friction carries part of a push unseen), which no averaging removes.

Per robot, variant and true region: the share of touches an ideal torque-only estimator
could act on rightly (the true region reaches p >= 0.9), the share where its most probable
region is wrong, and where a wrong region even reaches p >= 0.9. Prints markdown tables.

``--react``: `benchmarks/react_outcomes.py` result files of the same seeds and instances;
each touch's react outcome is set beside its bound (a touch is "decidable" when the true
region reaches p >= 0.9 in at least half the draws of the ``press`` variant): how many of
react's misses the torques could have decided at all. ``--rows``: the touches' bounds from
an earlier ``--out`` file instead of computing them.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from unitac.behaviors.franka import build_pick_scene
from unitac.behaviors.generate import GenerateOptions, generate_script
from unitac.behaviors.regions import RegionClassifier, builtin_region_map
from unitac.behaviors.script import TouchStep, load_touch_script, region_touch_points
from unitac.models.identifiability import DecisionBound, normal_force
from unitac.models.refine_floating import (
    DEFAULT_ERROR_OFF_LEGS,
    DEFAULT_ERROR_WRENCH,
    DEFAULT_F0_N,
)
from unitac.robots import load_robot
from unitac.robots.model import RobotModel
from unitac.sources.sim.sensors import SensorModel
from unitac.sources.sim.source import SimSource
from unitac.types import SurfacePoint

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = {"spot_arm": "examples/touches_spot.yaml", "fr3": "examples/touches_fr3.yaml"}
PRESS_S = 0.5
VARIANTS = ("press", "frame", "press+prior", "press+model")


def scenario_touches(
    robot: RobotModel, classifier: RegionClassifier, q: np.ndarray, seed: int, n_gen: int
) -> list[tuple[str, int, TouchStep, SurfacePoint, str | None]]:
    """(scenario, index, step, point, expected region) of every touch react plays for this
    seed, as `unitac react` builds them (shipped script, then the generated one)."""
    out = []
    shipped = load_touch_script(ROOT / SHIPPED[robot.name])
    points = region_touch_points(classifier, q, seed=seed)
    for k, st in enumerate(shipped.steps):
        pt = st.point if st.point is not None else points[str(st.region)]
        out.append(("shipped", k, st, pt, st.expect if st.expect is not None else st.region))
    gen = generate_script(classifier, q, seed=seed + 100, options=GenerateOptions(n=n_gen))
    for k, st in enumerate(gen.steps):
        assert st.point is not None
        out.append(("generated", k, st, st.point, st.expect))
    return out


def bounds_of_run(
    robot: RobotModel, seed: int, instance: int, args: argparse.Namespace
) -> list[dict[str, Any]]:
    """The bound of every touch of one (seed, instance) run, each variant."""
    sim_robot = build_pick_scene(robot).robot if robot.profile.executor == "franka_pick" else robot
    sim = SimSource(sim_robot, seed=seed, instance=instance)
    frame = sim.step(1)  # the settled posture and its rest torques
    q_script = sim.config.q_target
    sim.close()
    rmap = builtin_region_map(str(robot.profile.region_map))
    touches = scenario_touches(robot, rmap.bind(sim_robot), q_script, seed, args.generate)
    sensor = SensorModel.for_profile(robot.profile)
    rate = float(robot.profile.rate_hz)
    base = DecisionBound(
        rmap.bind(robot),
        frame.q,
        sensor=sensor,
        rate_hz=rate,
        tau_rest=frame.tau,
        options=None if args.samples is None else _options(args),
    )
    n_press = max(1, round(PRESS_S * rate))
    variants = {"press": base.with_noise(n_frames=n_press), "frame": base.with_noise(n_frames=1)}
    variants["press+prior"] = variants["press"].with_prior(scenario_prior(variants["press"]))
    if robot.floating_base:
        nz = base.frame_cov.shape[0]
        err = np.r_[DEFAULT_ERROR_WRENCH, np.full(nz - 6, DEFAULT_ERROR_OFF_LEGS)] * DEFAULT_F0_N
        variants["press+model"] = base.with_noise(n_frames=n_press, model_sigma=err)
    rng = np.random.default_rng([seed, instance, 4409])
    rows = []
    for scen, k, st, pt, expect in touches:
        if st.during_action:
            continue
        f = normal_force(pt, st.force_n)
        row: dict[str, Any] = {
            "robot": robot.name,
            "seed": seed,
            "instance": instance,
            "scenario": scen,
            "index": k,
            "link": pt.link,
            "expect": expect or "(none)",
            "force_n": st.force_n,
        }
        for name, db in variants.items():
            b = db.bound(pt, f, draws=args.draws, rng=rng)
            row["truth"], row["snap_m"] = b.truth, round(b.snap_m, 4)
            row[name] = {
                "right": b.right,
                "best_wrong": b.best_wrong,
                "sure_wrong": b.sure_wrong,
                "p_true": round(float(np.mean(b.p_true)), 4),
                "best": max(set(b.best), key=b.best.count),
            }
        rows.append(row)
    return rows


def scenario_prior(db: DecisionBound) -> np.ndarray:
    """The generated scenarios' own prior over the samples: every mapped region equally
    likely (whatever its area), the unmapped surface `GenerateOptions.unmapped_share`;
    area-uniform within each."""
    share = GenerateOptions().unmapped_share
    count = np.bincount(db.region, minlength=len(db.names)).astype(np.float64)
    unmapped = len(db.names) - 1
    mapped = int(np.count_nonzero(count[:unmapped]))
    per = np.where(np.arange(len(db.names)) == unmapped, share, (1.0 - share) / max(mapped, 1))
    out: np.ndarray = per[db.region] / count[db.region]
    return out


def _options(args: argparse.Namespace) -> Any:
    from unitac.models.identifiability import BoundOptions

    return BoundOptions(samples=args.samples)


def tables(rows: list[dict[str, Any]]) -> str:
    """Per robot and variant: share right / best wrong / sure wrong, per true region."""
    out = []
    for robot in sorted({r["robot"] for r in rows}):
        mine = [r for r in rows if r["robot"] == robot]
        variants = [v for v in VARIANTS if v in mine[0]]
        out.append(
            f"\n{robot}: {len(mine)} touches; per true region, % of touches "
            "(right = the true region reaches p >= 0.9 / most probable region wrong / "
            "a wrong region reaches p >= 0.9)\n"
        )
        out.append("| region | touches | " + " | ".join(variants) + " |")
        out.append("|---|---:|" + "---:|" * len(variants))
        by: dict[str, list[dict[str, Any]]] = defaultdict(list)
        for r in mine:
            by[r["truth"]].append(r)
        for region in [*sorted(by), "all"]:
            sel = mine if region == "all" else by[region]
            cells = []
            for v in variants:
                right = 100 * np.mean([r[v]["right"] for r in sel])
                bw = 100 * np.mean([r[v]["best_wrong"] for r in sel])
                sw = 100 * np.mean([r[v]["sure_wrong"] for r in sel])
                cells.append(f"{right:.0f} / {bw:.0f} / {sw:.1f}")
            name = f"**{region}**" if region == "all" else region
            out.append(f"| {name} | {len(sel)} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def join_react(rows: list[dict[str, Any]], paths: list[Path]) -> str:
    """React outcome x bound per robot (touches found in both): how many touches of each
    outcome are decidable (true region p >= 0.9 in half the draws or more) per variant."""
    outcome: dict[tuple[Any, ...], str] = {}
    for path in paths:
        for run in json.loads(path.read_text())["runs"]:
            for k, t in enumerate(run["touches"]):
                key = (run["robot"], run["seed"], run["instance"], run["scenario"], k)
                outcome[key] = str(t["outcome"])
    out = [
        "\nreact outcome x decidable touches (per variant)\n",
        "| robot | react outcome | touches | " + " | ".join(VARIANTS) + " |",
        "|---|---|---:|" + "---:|" * len(VARIANTS),
    ]
    for robot in sorted({r["robot"] for r in rows}):
        got: dict[str, list[dict[str, Any]]] = defaultdict(list)
        for r in rows:
            key = (r["robot"], r["seed"], r["instance"], r["scenario"], r["index"])
            if r["robot"] == robot and key in outcome:
                r["react"] = outcome[key]
                got[outcome[key]].append(r)
        for oc in sorted(got):
            sel = got[oc]
            cells = [
                str(sum(r[v]["right"] >= 0.5 for r in sel)) if v in sel[0] else "-"
                for v in VARIANTS
            ]
            out.append(f"| {robot} | {oc} | {len(sel)} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["fr3", "spot_arm"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5])
    ap.add_argument("--instances", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--generate", type=int, default=20)
    ap.add_argument("--draws", type=int, default=16)
    ap.add_argument("--samples", type=int, default=6000)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--react", type=Path, nargs="+", default=[])
    ap.add_argument("--rows", type=Path)
    args = ap.parse_args(argv)
    rows: list[dict[str, Any]] = []
    if args.rows:
        rows = json.loads(args.rows.read_text())["rows"]
    for name in [] if args.rows else args.robots:
        robot = load_robot(name)
        for inst in args.instances:
            for seed in args.seeds:
                t0 = time.perf_counter()
                got = bounds_of_run(robot, seed, inst, args)
                right = np.mean([r["press"]["right"] for r in got])
                print(
                    f"{name:8s} inst {inst} seed {seed}: {len(got)} touches, press bound "
                    f"{100 * right:.0f} % right ({time.perf_counter() - t0:.0f} s)",
                    flush=True,
                )
                rows.extend(got)
    text = tables(rows)
    if args.react:
        text += "\n" + join_react(rows, args.react)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        doc = {"args": sys.argv[1:], "rows": rows, "table": text}
        args.out.write_text(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
