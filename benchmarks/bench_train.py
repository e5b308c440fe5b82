"""Training speed at the paper's Spot scale: UniTac-Net regression, 30 epochs, batch 256, CPU.

Paper-scale Spot data: 50 configurations x (104 markers + 1 no-contact) recordings x 1.7 s at
60 Hz = 535,500 frames of 19 joints (inputs [tau, q]: 38 features). The frames here are
synthetic (a planted smooth map from inputs to a contact point): training time does not depend
on what the numbers mean, and the simulator would need minutes to make them.

Timed in the same run, same data, same network, same seed:

- ``fast``: `unitac.models.train` as shipped: the hand-written step of
  `unitac.models._fast_step` (forward, loss gradient and backward as GEMMs, no autograd; fused
  Adam; dropout bits from a seeded PCG64), at ``--threads`` and, with ``--threads-also``, at
  more threads;
- ``slice``: the previous loop: autograd, torch Adam, batches as index slices of a seeded
  permutation of one tensor (run for ``--slice-epochs``, default 3, and extrapolated);
- ``dataloader``: the naive loop, torch ``DataLoader(TensorDataset, shuffle=True)`` (one Python
  ``__getitem__`` per sample, then collation), run for ``--baseline-epochs`` (default 1) and
  extrapolated linearly (per-epoch time x epochs), said so in the output.

Each time is wall-clock and process CPU time (CPU time is what a loaded machine distorts least
for a one-thread run); the 1-minute load average is printed before and after. The ceiling is the
FLOPs of the run (forward 2 per multiply-add, backward 4, the first layer's input gradient
skipped) at the GEMM rate measured here on the network's own shapes (``gemm_gflops``).

    .venv/bin/python benchmarks/bench_train.py [--frames 535500] [--epochs 30] [--threads 1]
        [--threads-also 2] [--also-epochs N]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import time
from dataclasses import replace
from typing import Any

import numpy as np

from unitac.models.paper import PAPER_HIDDEN


def synthetic_frames(n: int, seed: int = 0) -> object:
    from unitac.models.frames import LabeledFrames

    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.0, 1.0, size=(n, 19))
    tau = rng.normal(size=(n, 19))
    contact = rng.uniform(size=n) < 0.9
    w = rng.normal(size=(38, 3)) * 0.1
    p = np.tanh(np.concatenate([tau, q], axis=1) @ w)
    p[~contact] = np.nan
    configuration = rng.integers(0, 50, size=n)
    return LabeledFrames(
        q=q,
        tau=tau,
        contact=contact,
        p_base=p,
        marker=np.where(contact, rng.integers(0, 104, size=n), -1),
        configuration=configuration,
        episode=configuration,
        instance=np.zeros(n, dtype=np.int64),
        kind=np.where(contact, "marker", "no_contact"),
        t=np.zeros(n),
        link=np.where(contact, "body", ""),
        region=np.where(contact, "top", ""),
    )


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--frames", type=int, default=535_500)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--baseline-epochs", type=int, default=1)
    ap.add_argument("--slice-epochs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    ap.add_argument(
        "--threads-also", type=int, nargs="*", default=[2], help="also time fast at these"
    )
    ap.add_argument(
        "--also-epochs", type=int, help="epochs of the --threads-also runs (default: --epochs)"
    )
    ap.add_argument(
        "--data",
        metavar="DIR",
        help="train on this dataset (e.g. a paper-protocol Spot collection) instead",
    )
    args = ap.parse_args()
    import torch

    from unitac.models.train import TrainOptions, train

    if args.data:
        from unitac.models.frames import load_training_data

        t_load = time.perf_counter()
        fr = load_training_data([args.data]).frames
        frames: object = fr.subset(fr.kind != "point")
        source = f"{args.data} (loaded in {time.perf_counter() - t_load:.1f} s)"
    else:
        frames = synthetic_frames(args.frames)
        source = "synthetic"
    out: dict[str, Any] = {
        "data": source,
        "frames": len(frames),  # type: ignore[arg-type]
        "epochs": args.epochs,
        "batch": 256,
        "threads": args.threads,
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "torch": torch.__version__,
        "load_avg_1min_before": round(os.getloadavg()[0], 2),
    }
    steps = -(-len(frames) // 256)  # type: ignore[arg-type]
    opts = TrainOptions(threads=args.threads)
    runs = [
        ("dataloader", args.baseline_epochs, args.threads),
        ("slice", args.slice_epochs, args.threads),
        ("fast", args.epochs, args.threads),
    ]
    runs += [("fast", args.also_epochs or args.epochs, t) for t in args.threads_also]
    for loop, epochs, threads in runs:  # baselines first: any warm-up cost falls on them
        t0, c0 = time.perf_counter(), time.process_time()
        b = train(
            "paper-regression",
            frames,  # type: ignore[arg-type]
            options=replace(opts, epochs=epochs, threads=threads, loop=loop),
        )
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        key = f"{loop}_{threads}t"
        out[key] = {
            "epochs_run": epochs,
            "wall_s": round(wall, 1),
            "cpu_s": round(cpu, 1),
            f"wall_s_{args.epochs}_epochs": round(wall / epochs * args.epochs, 1),
            "extrapolated": epochs != args.epochs,
            "ms_per_step_wall": round(wall / (epochs * steps) * 1e3, 2),
            "final_loss": round(float(b.config["network"]["final_loss"]), 5),
            "load_avg_1min_after": round(os.getloadavg()[0], 2),
        }
        print(key, json.dumps(out[key]), flush=True)
    flops = train_flops(38, PAPER_HIDDEN, 3) * len(frames) * args.epochs  # type: ignore[arg-type]
    out["flops_total"] = flops
    for threads in [args.threads, *args.threads_also]:
        rate = gemm_gflops(threads)
        out[f"gemm_gflops_{threads}t"] = round(rate, 1)
        out[f"ceiling_s_{threads}t"] = round(flops / (rate * 1e9), 1)
        fast = out[f"fast_{threads}t"]
        out[f"fast_{threads}t_fraction_of_ceiling"] = round(
            out[f"ceiling_s_{threads}t"] / fast[f"wall_s_{args.epochs}_epochs"], 2
        )
    base = out[f"slice_{args.threads}t"][f"wall_s_{args.epochs}_epochs"]
    key30 = f"wall_s_{args.epochs}_epochs"
    best = min(out[f"fast_{t}t"][key30] for t in [args.threads, *args.threads_also])
    out["speedup_fast_vs_slice"] = round(base / best, 2)
    out["target_s"] = 120
    out["meets_target"] = best < 120
    print(json.dumps(out, indent=1))


def train_flops(d_in: int, hidden: tuple[int, ...], d_out: int) -> int:
    """FLOPs of one training sample: forward 2 per multiply-add, backward 4 (input and weight
    gradients), except the first layer, which needs no input gradient (2)."""
    widths = [d_in, *hidden, d_out]
    macs = [a * b for a, b in itertools.pairwise(widths)]
    return 2 * sum(macs) + 4 * sum(macs) - 2 * macs[0]


def gemm_gflops(threads: int, batch: int = 256) -> float:
    """GEMM rate [GFLOP/s] on the network's forward and backward shapes at ``threads``."""
    import torch

    prev = torch.get_num_threads()
    torch.set_num_threads(threads)
    widths = [38, *PAPER_HIDDEN, 3]
    shapes = []
    for a, b in itertools.pairwise(widths):
        shapes += [(batch, a, b), (b, batch, a), (batch, b, a)]  # forward, dW, d input
    mats = [(torch.randn(m, k), torch.randn(k, n)) for m, k, n in shapes]
    flops = sum(2 * m * k * n for m, k, n in shapes)
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(50):
            for lhs, rhs in mats:
                torch.mm(lhs, rhs)
        best = min(best, (time.perf_counter() - t0) / 50)
    torch.set_num_threads(prev)
    return flops / best / 1e9


if __name__ == "__main__":
    main()
