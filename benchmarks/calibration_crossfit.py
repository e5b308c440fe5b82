"""Reliability of a bundle's region probabilities on held-out presses, for two calibration sets,
cross-fitted over robot instance 1's postures (so that every number is on recordings the
calibration did not see).

    .venv/bin/python benchmarks/calibration_crossfit.py BUNDLE DATA_INSTANCE0 DATA_INSTANCE1
        [--out report.json]

BUNDLE: the demo's live bundle (trained on instance 0's marker and no-contact recordings).
Calibrations: ``held-out`` = instance 0's point recordings (`calibrate_bundle` default);
``unseen`` = those + instance 1's recordings of the *other* half of its postures. Both are
scored on each half of instance 1's postures (even / odd configuration index) and summed:
`unitac.behaviors.confidence.check_pairs` (reliability on the dispatcher's decision frames, the
dispatcher replayed per press). k: `unitac.runtime.confidence.auto_k` of each calibration's pairs
(as `unitac calibrate` chooses it since session 13; the H4 numbers in docs/behaviors.md had k 48).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from unitac.behaviors.confidence import RegionConfidence, check_pairs
from unitac.behaviors.regions import builtin_region_map
from unitac.models.bundle import Bundle
from unitac.models.frames import load_training_data
from unitac.runtime.confidence import auto_k, measure_calibration, stream_pairs


def _sum(reps: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts summed over folds; ECE n-weighted."""
    n = sum(r["n"] for r in reps)
    dec = {
        thr: {k: sum(r["decisions"][thr][k] for r in reps) for k in reps[0]["decisions"][thr]}
        for thr in reps[0]["decisions"]
    }
    return {
        "n": n,
        "presses": sum(r["presses"] for r in reps),
        "ece": round(sum(r["ece"] * r["n"] for r in reps) / max(1, n), 4),
        "bins": [r["bins"] for r in reps],
        "decisions": dec,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bundle", type=Path)
    ap.add_argument("data0", type=Path)
    ap.add_argument("data1", type=Path)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    b = Bundle.load(args.bundle)
    robot = b.robot_model()
    rmap = builtin_region_map(robot.name)
    cls = rmap.bind(robot)
    f0 = load_training_data([args.data0]).frames
    f1 = load_training_data([args.data1]).frames
    pts = f0.subset(np.flatnonzero((f0.kind == "point") | (f0.kind == "no_contact")))
    cal0 = measure_calibration(b, pts, robot=robot, source="held-out")
    rest1 = f1.kind == "no_contact"
    reps: dict[str, list[dict[str, Any]]] = {"held-out": [], "unseen": []}
    for fold in (0, 1):
        half = (f1.configuration % 2 == fold) & ~rest1
        test = f1.subset(np.flatnonzero(half | rest1))
        other = f1.subset(np.flatnonzero(~half))
        pairs = stream_pairs(b, test, robot=robot, per_recording=1_000_000)
        cal_u = cal0.merged(measure_calibration(b, other, robot=robot, source="inst1 half"))
        cal_u = replace(cal_u, k=auto_k(cal_u.p_est.shape[0]))  # as `calibrate_bundle` does
        for name, cal in (("held-out", cal0), ("unseen", cal_u)):
            rep = check_pairs(RegionConfidence(cls, cal), pairs, sustain_s=rmap.dispatch.sustain_s)
            reps[name].append(rep)
            print(
                f"fold {fold} {name:8s}: ECE {rep['ece']:.3f} on {rep['presses']} presses; "
                f"at 0.9 {rep['decisions']['0.9']}",
                flush=True,
            )
    out = {name: _sum(r) for name, r in reps.items()}
    print(
        "| calibration | presses | ECE | "
        + " | ".join(f"p >= {t}" for t in out["unseen"]["decisions"])
        + " |"
    )
    for name, r in out.items():
        cells = [f"{c['right']} / {c['missed']} / {c['wrong']}" for c in r["decisions"].values()]
        print(f"| {name} | {r['presses']} | {r['ece']:.3f} | " + " | ".join(cells) + " |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"args": argv, **out}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
