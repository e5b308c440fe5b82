"""How long a bundle's calibration streams its held-out recordings, refining every contact
frame as it streams (the baseline) or only the frames kept (`stream_pairs(defer_refine=True)`,
the default), in the same run, and how far apart the two sets of pairs are.

    python benchmarks/bench_calibration.py runs/demo/fr3/bundle runs/demo/fr3/data_instance0_calib
        [--recordings N]

The bundle must refine its estimate (FR3's and Spot's demo bundles do); the recordings are
the first N episodes of the dataset (calibration-only touches are what the demo streams).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from unitac.models.bundle import Bundle
from unitac.models.frames import load_training_data
from unitac.runtime.confidence import stream_pairs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bundle")
    ap.add_argument("data")
    ap.add_argument("--recordings", type=int, default=120, help="episodes streamed")
    args = ap.parse_args()
    b = Bundle.load(args.bundle)
    if b.config.get("refine") is None:
        raise SystemExit(f"{args.bundle}: this bundle refines nothing; nothing to compare")
    fr = load_training_data([args.data]).frames
    eps = np.unique(fr.episode)[: args.recordings]
    fr = fr.subset(np.flatnonzero(np.isin(fr.episode, eps)))
    runs = {}
    for defer in (False, True):
        t0 = time.perf_counter()
        runs[defer] = stream_pairs(b, fr, defer_refine=defer)
        wall = time.perf_counter() - t0
        name = "deferred (default)" if defer else "every frame (baseline)"
        print(f"{name:24s} {wall:6.2f} s  {runs[defer].p_est.shape[0]} pairs")
    a, r = runs[True], runs[False]
    d = np.linalg.norm(a.p_est - r.p_est, axis=1) * 1000.0
    q = np.percentile(d, [50, 90, 99, 100])
    print(
        f"same frames kept: {np.array_equal(a.age, r.age)}; point difference [mm] "
        f"median {q[0]:.3f}, p90 {q[1]:.3f}, p99 {q[2]:.3f}, max {q[3]:.3f}"
    )


if __name__ == "__main__":
    main()
