"""How many calibration-only touches, and how many neighbours: the dispatcher replayed on
held-out presses for calibrations of growing size (issue 11 item 4, session 13).

    .venv/bin/python benchmarks/calibration_size.py BUNDLE DATA_INSTANCE0 CALIB DATA_INSTANCE1
        [--touches 16 48 96] [--k auto 48 96] [--out report.json]

BUNDLE: the demo's live bundle; DATA_INSTANCE0: its instance-0 dataset (the held-out ``point``
recordings are always in the calibration); CALIB: a calibration-only dataset (the demo's
``data_instance0_calib``, `unitac.demo._collect_calibration`), of which the touches of the
first N markers per configuration are used for each N of ``--touches``; DATA_INSTANCE1:
recordings neither trained nor calibrated on (robot instance 1), scored with
`unitac.behaviors.confidence.check_pairs` (reliability on the dispatcher's decision frames,
the dispatcher replayed per press). ``--k``: ``auto`` (`unitac.runtime.confidence.auto_k` of
the calibration's pairs) or a fixed number of neighbours. Each dataset is streamed through the
live sensor once. Prints one markdown table: right / missed / wrong per threshold.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from unitac.behaviors.confidence import RegionConfidence, check_pairs
from unitac.behaviors.regions import builtin_region_map
from unitac.models.bundle import Bundle
from unitac.models.frames import load_training_data
from unitac.runtime.confidence import Calibration, HeldOutPairs, auto_k, stream_pairs

THRESHOLDS = ("0.85", "0.9", "0.95")


def _calibration(parts: list[HeldOutPairs], k: int) -> Calibration:
    cal: Calibration | None = None
    for p in parts:
        c = Calibration(p.p_est, p.p_true, p.episode, k=k, source="bench", q=p.q)
        cal = c if cal is None else cal.merged(c)
    assert cal is not None
    return cal


def _first_markers(pairs: HeldOutPairs, marker: np.ndarray, n: int) -> HeldOutPairs:
    sel = marker < n
    return HeldOutPairs(
        pairs.p_est[sel],
        pairs.p_true[sel],
        pairs.q[sel],
        pairs.episode[sel],
        pairs.label[sel],
        pairs.age[sel],
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bundle", type=Path)
    ap.add_argument("data0", type=Path)
    ap.add_argument("calib", type=Path)
    ap.add_argument("data1", type=Path)
    ap.add_argument("--touches", type=int, nargs="+", default=[16, 48, 96])
    ap.add_argument("--k", nargs="+", default=["auto", "48"])
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    b = Bundle.load(args.bundle)
    robot = b.robot_model()
    rmap = builtin_region_map(robot.name)
    cls = rmap.bind(robot)
    f0 = load_training_data([args.data0]).frames
    points = stream_pairs(
        b, f0.subset(np.flatnonzero((f0.kind == "point") | (f0.kind == "no_contact"))), robot=robot
    )
    fc = load_training_data([args.calib]).frames
    whole = stream_pairs(b, fc, robot=robot)
    marker = np.array([int(fc.marker[fc.episode == e][0]) for e in whole.episode])
    test = stream_pairs(
        b, load_training_data([args.data1]).frames, robot=robot, per_recording=10**6
    )
    rows: list[dict[str, Any]] = []
    for n in args.touches:
        parts = [points, _first_markers(whole, marker, n)]
        m = sum(p.p_est.shape[0] for p in parts)
        for k_arg in args.k:
            k = auto_k(m) if k_arg == "auto" else int(k_arg)
            conf = RegionConfidence(cls, _calibration(parts, k))
            rep = check_pairs(conf, test, sustain_s=rmap.dispatch.sustain_s)
            rows.append(
                {"touches": n, "k_arg": k_arg, "k": k, "pairs": m, "ece": rep["ece"],
                 "presses": rep["presses"], "decisions": rep["decisions"]}
            )  # fmt: skip
            print(f"{n} touches, k {k}: {rep['decisions']['0.9']}", flush=True)
    print(
        "| touches / configuration | pairs | k | ECE | "
        + " | ".join(f"p >= {t}" for t in THRESHOLDS)
    )
    print("|---:|---:|---:|---:|" + "---|" * len(THRESHOLDS))
    for r in rows:
        cells = ["{right} / {missed} / {wrong}".format(**r["decisions"][t]) for t in THRESHOLDS]
        print(
            f"| {r['touches']} | {r['pairs']} | {r['k']} ({r['k_arg']}) | {r['ece']:.3f} | "
            + " | ".join(cells)
            + " |"
        )
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"args": argv, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
