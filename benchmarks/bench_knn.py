"""KNN baseline speed (k = 3, exact Euclidean) on Spot's instance split: KD-tree vs GEMM.

The demo's slowest step was Spot's KNN on the ``instance`` split (train on robot instance 0,
test on instance 1), inputs [tau, q] min-max normalised: 38 dimensions, where a KD-tree visits
most of its leaves. Timed in the same run, same data:

- ``kdtree``: scipy ``cKDTree(x).query(xq, k=3, workers=-1)``, what `unitac.models.knn` used;
- ``gemm``: `unitac.models.knn.KNN` as shipped (float64 GEMM distances per query chunk, a
  partial sort, an exact re-rank, an exact fallback where rounding could matter).

Also printed: the rows whose neighbour sets differ and, of those, the rows where the two
differ only among neighbours at equal distance (a tie: the KD-tree's pick is arbitrary; ours
takes the lower training index).

    .venv/bin/python benchmarks/bench_knn.py --data /work/runs_base/spot_arm/data_instance0 \\
        --data /work/runs_base/spot_arm/data_instance1       (or no --data: synthetic frames)
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

import numpy as np


def instance_split(paths: list[str]) -> tuple[Any, Any]:
    """Normalised [tau, q] of the instance split's training and test frames."""
    from unitac.models.frames import load_training_data
    from unitac.models.normalize import MinMaxNormalizer
    from unitac.models.splits import make_split

    fr = load_training_data(paths).frames
    split = make_split(fr, "instance")
    x = np.concatenate([fr.tau, fr.q], axis=1)
    norm = MinMaxNormalizer.fit(x[split.train])
    return norm.transform(x[split.train]), norm.transform(x[split.test])


def synthetic(n: int, m: int, seed: int = 0) -> tuple[Any, Any]:
    """Recording-like rows: 500 random postures, each held with small noise, 38 dims."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1.0, 1.0, size=(500, 38))
    x = centres[rng.integers(0, 500, n)] + 0.02 * rng.normal(size=(n, 38))
    xq = centres[rng.integers(0, 500, m)] + 0.03 * rng.normal(size=(m, 38))
    return x, xq


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--data", action="append", metavar="DIR", help="dataset folder (repeat)")
    ap.add_argument("--train-rows", type=int, default=80_000, help="synthetic only")
    ap.add_argument("--test-rows", type=int, default=32_130, help="synthetic only")
    args = ap.parse_args()
    from scipy.spatial import cKDTree

    from unitac.models.knn import KNN

    if args.data:
        x, xq = instance_split(args.data)
        source = " + ".join(args.data) + " (instance split)"
    else:
        x, xq = synthetic(args.train_rows, args.test_rows)
        source = "synthetic"
    out: dict[str, Any] = {
        "data": source,
        "train_rows": int(x.shape[0]),
        "test_rows": int(xq.shape[0]),
        "dims": int(x.shape[1]),
        "cores": os.cpu_count(),
        "load_avg_1min_before": round(os.getloadavg()[0], 2),
    }
    t0 = time.perf_counter()
    d_tree, i_tree = cKDTree(x).query(xq, k=3, workers=-1)
    out["kdtree_s"] = round(time.perf_counter() - t0, 2)
    t0 = time.perf_counter()
    d_new, i_new = KNN(x, k=3).neighbours(xq)
    out["gemm_s"] = round(time.perf_counter() - t0, 2)
    out["speedup"] = round(out["kdtree_s"] / max(out["gemm_s"], 1e-9), 1)
    differ = np.flatnonzero(np.any(np.sort(i_tree, axis=1) != np.sort(i_new, axis=1), axis=1))
    ties = [r for r in differ if np.allclose(np.sort(d_tree[r]), d_new[r], rtol=1e-12)]
    out["rows_with_other_neighbours"] = int(differ.size)
    out["of_which_ties_at_equal_distance"] = len(ties)
    out["max_distance_difference"] = float(np.max(np.abs(np.sort(d_tree, axis=1) - d_new)))
    out["load_avg_1min_after"] = round(os.getloadavg()[0], 2)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
