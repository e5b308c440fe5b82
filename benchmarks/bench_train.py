"""Training speed at the paper's Spot scale: UniTac-Net regression, 30 epochs, batch 256, CPU.

Paper-scale Spot data: 50 configurations x (104 markers + 1 no-contact) recordings x 1.7 s at
60 Hz = 535,500 frames of 19 joints (inputs [tau, q]: 38 features). The frames here are
synthetic (a planted smooth map from inputs to a contact point): training time does not depend
on what the numbers mean, and the simulator would need minutes to make them.

Timed in the same run, same data, same network, same seed, through `unitac.models.train`:

- ``fast``: as shipped: `unitac.models._fast_step.FlatStep` (preallocated buffers, one fused
  Adam call; at 2 threads its helper thread gathers the next batch, draws its dropout bits and
  computes weight gradients, whichever of these measures fastest as it runs);
- ``fast1``: the previous hand-written step (`FastStep` + torch's fused ``Adam.step()``), at
  each thread count as torch intra-op threads; it gives the same weights to the bit, and the
  run checks that (``same_weights_as_fast1``);
- ``slice``: autograd, torch Adam, batches as index slices of a seeded permutation (run for
  ``--slice-epochs`` and extrapolated; 0 skips it);
- ``dataloader``: the naive loop, torch ``DataLoader(TensorDataset, shuffle=True)``, run for
  ``--baseline-epochs`` and extrapolated (0 skips it).

Runs of fewer than ``--epochs`` epochs are extrapolated linearly (per-epoch time x epochs) and
say so. Each time is wall-clock and process CPU time; the 1-minute load average is printed
before and after each run (others' jobs on the cores distort wall time most). With
``--offload-epochs N`` the step alone (`fit_epochs`, no bundle) is also timed at each fixed
offload of its helper thread (none / batch / all). The ceiling is the FLOPs of the run
(forward 2 per multiply-add, backward 4, the first layer's input gradient skipped) at the GEMM
rate measured here on the network's own shapes (``gemm_gflops``).

The full measurement (quiet machine, ~15 min):

    .venv/bin/python benchmarks/bench_train.py --baseline-epochs 1 --slice-epochs 1

A short one (fast and fast1 at 1 and 2 threads, 2 epochs each, extrapolated):

    .venv/bin/python benchmarks/bench_train.py --fast-epochs 2 --baseline-epochs 0 \
        --slice-epochs 0
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import time
from collections.abc import Callable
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
    ap.add_argument("--epochs", type=int, default=30, help="the epochs the totals are for")
    ap.add_argument("--fast-epochs", type=int, help="epochs of fast/fast1 runs (default --epochs)")
    ap.add_argument("--baseline-epochs", type=int, default=1, help="dataloader epochs (0: skip)")
    ap.add_argument("--slice-epochs", type=int, default=1, help="slice epochs (0: skip)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="thread counts")
    ap.add_argument(
        "--fast1-threads",
        type=int,
        nargs="*",
        help="thread counts of the fast1 baseline (default: --threads; its 2 intra-op threads "
        "take ~100 ms/step on a busy machine)",
    )
    ap.add_argument("--offload-epochs", type=int, default=0, help="time fixed offloads (0: no)")
    ap.add_argument(
        "--profile-steps",
        type=int,
        default=0,
        help="only profile this many steps of fast1 and fast (one thread) and exit",
    )
    ap.add_argument(
        "--data",
        metavar="DIR",
        help="train on this dataset (e.g. a paper-protocol Spot collection) instead",
    )
    args = ap.parse_args()
    import torch

    if args.data:
        from unitac.models.frames import load_training_data

        t_load = time.perf_counter()
        fr = load_training_data([args.data]).frames
        frames: object = fr.subset(fr.kind != "point")
        source = f"{args.data} (loaded in {time.perf_counter() - t_load:.1f} s)"
    else:
        frames = synthetic_frames(args.frames)
        source = "synthetic"
    n = len(frames)  # type: ignore[arg-type]
    if args.profile_steps:
        print(json.dumps(profile_steps(frames, args.profile_steps), indent=1))
        return
    out: dict[str, Any] = {
        "data": source,
        "frames": n,
        "epochs": args.epochs,
        "batch": 256,
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "torch": torch.__version__,
        "load_avg_1min_before": round(os.getloadavg()[0], 2),
    }
    fast_epochs = args.fast_epochs or args.epochs
    runs = [("dataloader", args.baseline_epochs, 1), ("slice", args.slice_epochs, 1)]
    base_threads = args.threads if args.fast1_threads is None else args.fast1_threads
    for t in args.threads:  # the baseline next to the new step at each thread count
        runs += [("fast1", fast_epochs, t)] if t in base_threads else []
        runs += [("fast", fast_epochs, t)]
    bundles: dict[str, Any] = {}
    for loop, epochs, threads in runs:
        if epochs > 0:
            key = f"{loop}_{threads}t"
            out[key], bundles[key] = _timed(frames, loop, epochs, threads, args.epochs, n)
            print(key, json.dumps(out[key]), flush=True)
    ref = next((k for k in bundles if k.startswith("fast1_")), None)
    for t in args.threads:  # the step changed the speed, not the weights
        if ref is None:
            break
        a, b = bundles[f"fast_{t}t"], bundles[ref]
        out[f"fast_{t}t"]["same_weights_as_fast1"] = all(
            np.array_equal(a.tensors[k], b.tensors[k]) for k in b.tensors
        )
    if args.offload_epochs:
        out["step_alone_2t"] = offload_times(frames, args.offload_epochs)
        print("step_alone_2t", json.dumps(out["step_alone_2t"]), flush=True)
    _summary(out, args.threads, args.epochs, n)
    print(json.dumps(out, indent=1))


def _timed(
    frames: object, loop: str, epochs: int, threads: int, target_epochs: int, n: int
) -> tuple[dict[str, Any], Any]:
    """One `train` run of ``loop``: its times (and ``target_epochs`` extrapolated), the bundle."""
    from unitac.models.train import TrainOptions, train

    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    b = train(
        "paper-regression",
        frames,  # type: ignore[arg-type]
        options=TrainOptions(epochs=epochs, threads=threads, loop=loop),
    )
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    steps = epochs * -(-n // 256)
    res = {
        "epochs_run": epochs,
        "wall_s": round(wall, 1),
        "cpu_s": round(cpu, 1),
        f"wall_s_{target_epochs}_epochs": round(wall / epochs * target_epochs, 1),
        "extrapolated": epochs != target_epochs,
        "ms_per_step_wall": round(wall / steps * 1e3, 3),
        "ms_per_step_cpu": round(cpu / steps * 1e3, 3),
        "final_loss": round(float(b.config["network"]["final_loss"]), 5),
        "load_avg_1min_before": round(load0, 2),
        "load_avg_1min_after": round(os.getloadavg()[0], 2),
    }
    return res, b


def _summary(out: dict[str, Any], threads: list[int], epochs: int, n: int) -> None:
    """Ceiling, speed-ups and the target into ``out``."""
    key = f"wall_s_{epochs}_epochs"
    flops = train_flops(38, PAPER_HIDDEN, 3) * n * epochs
    out["flops_total"] = flops
    for t in threads:
        rate = gemm_gflops(t)
        out[f"gemm_gflops_{t}t"] = round(rate, 1)
        out[f"ceiling_s_{t}t"] = round(flops / (rate * 1e9), 1)
        out[f"fast_{t}t_fraction_of_ceiling"] = round(
            out[f"ceiling_s_{t}t"] / out[f"fast_{t}t"][key], 2
        )
        if f"fast1_{t}t" in out:
            out[f"speedup_fast_vs_fast1_{t}t"] = round(
                out[f"fast1_{t}t"][key] / out[f"fast_{t}t"][key], 2
            )
    if 1 in threads and os.cpu_count():  # two one-thread GEMM streams, as the helper runs
        cores = min(max(threads), os.cpu_count() or 1)
        out[f"ceiling_s_{cores}_cores_at_1t_rate"] = round(
            flops / (cores * out["gemm_gflops_1t"] * 1e9), 1
        )
    if len(threads) > 1:
        out[f"speedup_fast_{threads[-1]}t_vs_1t"] = round(
            out[f"fast_{threads[0]}t"][key] / out[f"fast_{threads[-1]}t"][key], 2
        )
    best = min(out[f"fast_{t}t"][key] for t in threads)
    if "slice_1t" in out:
        out["speedup_fast_vs_slice"] = round(out["slice_1t"][key] / best, 2)
    out["target_s"] = 120
    out["meets_target"] = best < 120


def offload_times(frames: object, epochs: int) -> dict[str, float]:
    """ms per step of the step alone (`fit_epochs`, the paper net on these frames' [tau, q],
    one torch thread + the helper thread) at each fixed offload and at ``auto``."""
    import torch

    from unitac.models._fast_step import OFFLOADS, HeadLoss, fit_epochs
    from unitac.models.mlp import UniTacNet
    from unitac.models.train import _batches_slice

    fr: Any = frames
    x = torch.as_tensor(np.concatenate([fr.tau, fr.q], axis=1), dtype=torch.float32)
    y = torch.as_tensor(np.nan_to_num(fr.p_base), dtype=torch.float32)
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    res: dict[str, float] = {}
    for offload in (*OFFLOADS, "auto"):
        torch.manual_seed(0)
        net = UniTacNet(x.shape[1], heads=["point"])
        t0 = time.perf_counter()
        fit_epochs(
            net,
            x,
            {"point": HeadLoss("point", y)},
            epochs=epochs,
            batch=256,
            lr=2.5e-3,
            weight_decay=0.0,
            seed=0,
            batches=_batches_slice,
            gen=torch.Generator().manual_seed(0),
            helper=True,
            offload=offload,
        )
        res[f"{offload}_ms_per_step"] = round(
            (time.perf_counter() - t0) / (epochs * -(-len(x) // 256)) * 1e3, 3
        )
        res[f"{offload}_load_avg_after"] = round(os.getloadavg()[0], 2)
    torch.set_num_threads(prev)
    return res


def profile_steps(frames: object, steps: int) -> dict[str, Any]:
    """Where one step's time goes, for the previous step (`FastStep` + ``Adam.step()``) and
    `FlatStep` (no helper), one thread: torch profiler self CPU time per step [ms] by op (the
    top 12), the numpy dropout bits timed apart (the profiler does not see them), the Adam
    update, and the step's wall time without the profiler, all on the paper net and these
    frames (after 50 warm-up steps)."""
    import torch

    fr: Any = frames
    x = torch.as_tensor(np.concatenate([fr.tau, fr.q], axis=1), dtype=torch.float32)
    y = torch.as_tensor(np.nan_to_num(fr.p_base), dtype=torch.float32)
    if len(x) < 256 * (steps + 51):
        raise SystemExit(f"--profile-steps {steps} needs >= {256 * (steps + 51)} frames")
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    perm = torch.randperm(len(x), generator=torch.Generator().manual_seed(0))
    idx = [perm[s : s + 256] for s in range(0, 256 * (steps + 51), 256)]
    res: dict[str, Any] = {"load_avg_1min_before": round(os.getloadavg()[0], 2)}
    for name in ("fast1", "fast"):
        res[name] = _profile_one(name, x, y, idx, steps)
    res["load_avg_1min_after"] = round(os.getloadavg()[0], 2)
    torch.set_num_threads(prev)
    return res


def _profile_one(name: str, x: Any, y: Any, idx: list[Any], steps: int) -> dict[str, Any]:
    """`profile_steps` for one step kind (``fast1`` or ``fast``)."""
    import torch
    from torch.profiler import ProfilerActivity, profile

    from unitac.models._fast_step import FastStep, FlatStep, HeadLoss, adam
    from unitac.models.mlp import UniTacNet

    torch.manual_seed(0)
    net = UniTacNet(x.shape[1], heads=["point"])
    loss = {"point": HeadLoss("point", y)}
    run: Callable[[int], object]
    bits: Callable[[], object]
    upd: Callable[[], object]
    if name == "fast1":
        opt = adam(net.parameters(), lr=2.5e-3, weight_decay=0.0)
        plain = FastStep(net, x, loss, opt, noise="pcg64")
        run = lambda k: plain(idx[k])  # noqa: E731
        bits = lambda: plain._numpy_noise(256)  # noqa: E731
        upd = opt.step
    else:
        flat = FlatStep(net, x, loss, lr=2.5e-3, weight_decay=0.0, helper=False)
        flat.prepare(idx[0])
        run = lambda k: flat.step(idx[k + 1])  # noqa: E731
        bits = lambda: flat._gather(0, idx[0])  # noqa: E731
        upd = flat._adam
    for k in range(50):
        run(k)
    t0 = time.perf_counter()
    for k in range(50, 50 + steps):
        run(k)
    wall = (time.perf_counter() - t0) / steps * 1e3
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for k in range(steps):
            run(k)
    ops = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)[:12]
    times = {}
    for part, fn in (("bits" if name == "fast1" else "gather_and_bits", bits), ("adam", upd)):
        t0 = time.perf_counter()
        for _ in range(steps):
            fn()
        times[f"{part}_ms"] = round((time.perf_counter() - t0) / steps * 1e3, 3)
    return {
        "ms_per_step_wall": round(wall, 3),
        "profiled_self_cpu_ms_per_step": {
            e.key: round(e.self_cpu_time_total / steps / 1e3, 3) for e in ops
        },
        "calls_per_step": {e.key: round(e.count / steps, 1) for e in ops},
        **times,
    }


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
