"""Live estimator speed: one stream frame by frame on one core, and batch inference on two.

Spot-sized network (19 joints, inputs [tau, q] = 38, MLP 64-128-256-128, point + contact
heads), the paper's EMA filter, projection onto 1,500 sampled Spot surface points + markers,
touch events: ``TouchSensor.update`` end to end. Baseline in the same run: PyTorch eager
single-frame inference of the same network (normalise + forward only, no filter, projection or
events). Batch: `BatchEstimator` over a recorded-sized set of frames, against this machine's
matrix-multiply ceiling at the network's shapes (numpy/OpenBLAS float32 GEMM, same threads).
Also the filters' lag (90 % rise at touch onset) and steady-state jitter.

    .venv/bin/python benchmarks/bench_live.py [--frames 200000] [--batch-frames 400000]
        [--bundle DIR] [--json OUT.json] [--docs docs/benchmarks.md]

Each part runs in a subprocess with its thread count fixed before numpy/torch load:
single stream OMP_NUM_THREADS=OPENBLAS_NUM_THREADS=1 (and torch.set_num_threads(1)), batch 2.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
SECTION = "## Live estimator (issue 6)"


def _machine() -> dict[str, Any]:
    model = "unknown"
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                model = line.split(":", 1)[1].strip()
    except OSError:
        pass
    return {"cpu": model, "cores": os.cpu_count(), "loadavg": os.getloadavg()}


# -- parts (run in subprocesses) --------------------------------------------------------------
def _spot_sensor(frames_n: int, bundle: str | None, seed: int = 0) -> tuple[Any, list[Any], Any]:
    import numpy as np

    from unitac.robots import load_robot
    from unitac.runtime.estimator import TouchSensor
    from unitac.runtime.filters import EmaWindow
    from unitac.runtime.network import random_spec
    from unitac.runtime.projection import SurfaceTable
    from unitac.types import JointFrame

    robot = load_robot("spot_arm")
    rng = np.random.default_rng(seed)
    if bundle:
        sensor = TouchSensor.from_bundle(bundle, robot=robot, filter=EmaWindow(), tare=None)
        spec = sensor.spec
    else:
        spec = random_spec(robot.n, rng=rng)
        table = SurfaceTable.from_points(robot.sample_surface(1500, rng=np.random.default_rng(1)))
        sensor = TouchSensor(
            spec, joint_names=robot.joint_names, robot=robot, surface=table, filter=EmaWindow()
        )
    if spec.needs_tare:
        sensor.set_tare(robot.gravity_torques(robot.home))
    # a held posture: joint noise ~1e-4 rad (encoders), torques with noise and slow touches
    t = np.arange(frames_n) * 1e-3
    q = robot.home + rng.normal(0.0, 1e-4, (frames_n, robot.n))
    tau = robot.gravity_torques(robot.home) + rng.normal(0.0, 0.3, (frames_n, robot.n))
    tau += 5.0 * np.sin(2 * np.pi * 0.5 * t)[:, None] * rng.uniform(-1, 1, robot.n)
    frames = [JointFrame(float(t[i]), q[i], tau[i]) for i in range(frames_n)]
    return sensor, frames, spec


def _later(frames: list[Any], dt: float) -> list[Any]:
    """The same frames `dt` seconds later (a sensor drops frames whose time does not advance)."""
    from unitac.types import JointFrame

    return [JointFrame(f.t + dt, f.q, f.tau) for f in frames]


def part_single(args: argparse.Namespace) -> dict[str, Any]:
    import gc

    import numpy as np
    import torch

    torch.set_num_threads(1)
    sensor, frames, spec = _spot_sensor(args.frames, args.bundle)
    upd = sensor.update
    span = frames[-1].t + 1.0
    for f in frames[:2000]:  # warm up (kernel build, posture cache)
        upd(f)
    # throughput: the plain loop
    frames = _later(frames, span)
    gc.disable()
    t0 = time.perf_counter()
    c0 = time.thread_time()
    for f in frames:
        upd(f)
    wall = time.perf_counter() - t0
    cpu = time.thread_time() - c0
    gc.enable()
    # latency: each call timed
    frames = _later(frames, span)
    lat = np.empty(len(frames), dtype=np.int64)
    pc = time.perf_counter_ns
    gc.disable()
    for i, f in enumerate(frames):
        a = pc()
        upd(f)
        lat[i] = pc() - a
    gc.enable()
    if sensor.stats.dropped:
        raise SystemExit(f"bench_live: frames were dropped: {sensor.stats}")
    timer = min(-(pc() - pc()) for _ in range(1000))  # two reads: the later minus the earlier
    out = {
        "backend": sensor.backend,
        "frames": len(frames),
        "inputs": spec.in_dim,
        "features": list(spec.features),
        "heads": list(spec.head_kinds) + (["tare-norm detector"] if spec.detector else []),
        "hidden": [int(w.shape[0]) for w, _ in spec.trunk],
        "surface_points": len(sensor.surface) if sensor.surface is not None else 0,
        "refreshes": sensor.stats.refreshes,
        "fps": len(frames) / wall,
        "cpu_us": cpu / len(frames) * 1e6,
        "cpu_share": cpu / wall,
        "p50_us": float(np.percentile(lat, 50)) / 1e3,
        "p99_us": float(np.percentile(lat, 99)) / 1e3,
        "p999_us": float(np.percentile(lat, 99.9)) / 1e3,
        "timer_overhead_ns": timer,
    }
    # the kernel alone (normalise -> network -> filter -> projection, in C)
    step = sensor._kernel.step
    n_k = 20000
    t0 = time.perf_counter()
    for _ in range(n_k):
        step()
    out["kernel_us"] = (time.perf_counter() - t0) / n_k * 1e6
    # numpy twin of the kernel (what runs without a C compiler)
    from unitac.runtime.estimator import TouchSensor

    ns = TouchSensor(
        spec,
        joint_names=sensor.joint_names,
        robot=sensor.robot,
        surface=sensor.surface,
        backend="numpy",
    )
    if spec.needs_tare:
        ns.set_tare(sensor._buf.tare)
    m = 5000
    t0 = time.perf_counter()
    for f in frames[:m]:
        ns.update(f)
    out["numpy_fps"] = m / (time.perf_counter() - t0)
    # baseline: PyTorch eager, one frame at a time, on the same raw inputs as the sensor's
    net = _torch_net(spec)
    scale = torch.from_numpy(spec.in_scale.astype(np.float32))
    off = torch.from_numpy(spec.in_offset.astype(np.float32))
    m = min(len(frames), 20000)
    blat = np.empty(m, dtype=np.int64)
    n = spec.n_joints
    raw = _raw_inputs(spec, ns)
    with torch.inference_mode():
        for f in frames[:200]:
            x = torch.from_numpy(raw(f).astype(np.float32))[None]
            net(x * scale + off)
        t0 = time.perf_counter()
        for i, f in enumerate(frames[:m]):
            a = pc()
            x = torch.from_numpy(raw(f).astype(np.float32))[None]
            net(x * scale + off)
            blat[i] = pc() - a
        bwall = time.perf_counter() - t0
    assert n == len(f.q)
    out["torch"] = {
        "frames": m,
        "fps": m / bwall,
        "p50_us": float(np.percentile(blat, 50)) / 1e3,
        "p99_us": float(np.percentile(blat, 99)) / 1e3,
        "version": torch.__version__,
    }
    return out


def _raw_inputs(spec: Any, twin: Any) -> Any:
    """frame -> the network's raw inputs (in_dim,): [tau, q] concatenated for the plain
    features; otherwise the numpy twin's own input columns (its tare and leg-wrench maps, e.g.
    a floating base's ``leg_wrench`` feature), so that the baseline computes what the sensor
    does."""
    import numpy as np

    if tuple(spec.features) == ("tau", "q"):
        return lambda f: np.concatenate([f.tau, f.q])
    kernel = twin._kernel
    return lambda f: kernel._inputs(
        np.asarray(f.q, dtype=np.float64), np.asarray(f.tau, dtype=np.float64)
    )


def _torch_net(spec: Any) -> Any:
    import torch

    layers: list[Any] = []
    for w, b in spec.trunk:
        lin = torch.nn.Linear(w.shape[1], w.shape[0])
        with torch.no_grad():
            lin.weight.copy_(torch.from_numpy(w))
            lin.bias.copy_(torch.from_numpy(b))
        layers += [lin, torch.nn.ReLU()]
    w_last, b_last, _ = spec.last_layer()
    head = torch.nn.Linear(w_last.shape[1], w_last.shape[0])
    with torch.no_grad():
        head.weight.copy_(torch.from_numpy(w_last))
        head.bias.copy_(torch.from_numpy(b_last))
    layers.append(head)
    return torch.nn.Sequential(*layers).eval()


def part_batch(args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np

    from unitac.runtime.estimator import BatchEstimator
    from unitac.runtime.network import random_spec

    rng = np.random.default_rng(0)
    n = 19
    spec = random_spec(n, rng=rng)
    nf = args.batch_frames
    q = rng.normal(0.0, 1.0, (nf, n))
    tau = rng.normal(0.0, 5.0, (nf, n))
    w_last, _, _ = spec.last_layer()
    shapes = [(w.shape[1], w.shape[0]) for w, _ in spec.trunk] + [
        (w_last.shape[1], w_last.shape[0])
    ]
    flops = sum(2 * a * b for a, b in shapes)

    def best_of(fn: Any, reps: int) -> float:
        best = float("inf")
        for _ in range(reps):
            t0 = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t0)
        return best

    out: dict[str, Any] = {"frames": nf, "flops_per_frame": flops, "chunks": {}}
    for chunk in (2048, 8192, 32768):
        # ceiling: only the GEMMs of the network, at this chunk, into preallocated outputs
        xs = [np.asarray(rng.normal(size=(chunk, a)), dtype=np.float32) for a, _ in shapes]
        ws = [np.asarray(rng.normal(size=(a, b)), dtype=np.float32) for a, b in shapes]
        ys = [np.empty((chunk, b), dtype=np.float32) for _, b in shapes]

        def gemms(xs: list[Any] = xs, ws: list[Any] = ws, ys: list[Any] = ys) -> None:
            for x, w, y in zip(xs, ws, ys, strict=True):
                np.matmul(x, w, out=y)

        reps = max(3, nf // chunk)
        be = BatchEstimator(spec, chunk=chunk)
        be.run(q[: 4 * chunk], tau[: 4 * chunk])
        # interleaved, best of 5 each: the load of a shared machine hits both alike
        t_gemm = t_run = float("inf")
        for _ in range(5):
            t_gemm = min(t_gemm, best_of(lambda r=reps: [gemms() for _ in range(r)], 1) / reps)
            t_run = min(t_run, best_of(lambda be=be: be.run(q, tau), 1))
        ceiling = chunk / t_gemm
        out["chunks"][str(chunk)] = {
            "ceiling_fps": ceiling,
            "ceiling_gflops": ceiling * flops / 1e9,
            "batch_fps": nf / t_run,
            "fraction": (nf / t_run) / ceiling,
        }
    best_ceiling = max(c["ceiling_fps"] for c in out["chunks"].values())
    best_batch = max(c["batch_fps"] for c in out["chunks"].values())
    out["ceiling_fps"] = best_ceiling
    out["batch_fps"] = best_batch
    out["fraction"] = best_batch / best_ceiling
    return out


def part_filters(args: argparse.Namespace) -> dict[str, Any]:
    from unitac.runtime.filters import EmaReset, EmaWindow, NoFilter, OneEuro, measure_step

    rows = []
    for rate in (1000.0, 60.0):
        for flt in (NoFilter(), EmaWindow(), EmaReset(), OneEuro()):
            m = measure_step(flt, rate_hz=rate, seed=0)
            rows.append(
                {
                    "rate_hz": rate,
                    "filter": flt.name,
                    "lag_frames": m.lag_frames,
                    "lag_ms": m.lag_s * 1e3,
                    "prob_lag_ms": m.prob_lag_s * 1e3,
                    "jitter_mm": m.jitter * 1e3,
                    "raw_jitter_mm": m.raw_jitter * 1e3,
                }
            )
    return {"rows": rows}


PARTS = {"single": (part_single, 1), "batch": (part_batch, 2), "filters": (part_filters, 1)}


def _run_part(name: str, args: argparse.Namespace) -> dict[str, Any]:
    threads = PARTS[name][1]
    env = dict(os.environ)
    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[k] = str(threads)
    cmd = [sys.executable, str(Path(__file__)), "--part", name, "--frames", str(args.frames)]
    cmd += ["--batch-frames", str(args.batch_frames)]
    if args.bundle:
        cmd += ["--bundle", args.bundle]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        raise SystemExit(f"part {name} failed:\n{res.stderr}")
    return dict(json.loads(res.stdout.strip().splitlines()[-1]))


def report(r: dict[str, Any], cmd: str) -> str:
    s, b, f = r["single"], r["batch"], r["filters"]
    t = s["torch"]
    m0, m1 = r["machine_before"], r["machine_after"]
    checks = [
        ("single stream >= 100,000 frames/s", s["fps"] >= 100_000, f"{s['fps']:,.0f}"),
        ("p50 <= 10 us", s["p50_us"] <= 10.0, f"{s['p50_us']:.2f} us"),
        ("p99 <= 30 us", s["p99_us"] <= 30.0, f"{s['p99_us']:.2f} us"),
        ("batch >= 80 % of the GEMM ceiling", b["fraction"] >= 0.8, f"{100 * b['fraction']:.0f} %"),
    ]
    lines = [
        "Regenerate: `make bench` (all benchmarks) or `python benchmarks/bench_live.py --docs "
        "docs/benchmarks.md` (this section). The per-frame path is one call of a small C kernel "
        "(`src/unitac/runtime/_kernel.c`, built with the system compiler on first use; a numpy "
        "twin runs without one): inputs -> float32 MLP with weights packed in 64-wide panels "
        "(zero ReLU units skipped) -> heads -> filter -> 8-wide nearest-point search; events "
        "and the `ContactEstimate` are Python.",
        "",
        "Targets: "
        + "; ".join(f"{name}: {'met' if ok else 'MISSED'} ({val})" for name, ok, val in checks)
        + ".",
        "",
        f"Machine: {m0['cpu']}, {m0['cores']} cores; load average (1/5/15 min) "
        f"{m0['loadavg'][0]:.2f}/{m0['loadavg'][1]:.2f}/{m0['loadavg'][2]:.2f} before, "
        f"{m1['loadavg'][0]:.2f}/{m1['loadavg'][1]:.2f}/{m1['loadavg'][2]:.2f} after "
        "(other processes share the cores: figures are noisy).",
        f"Command: `{cmd}` ({r['seconds']:.0f} s).",
        "",
        f"**Single stream, one core, end to end** (`TouchSensor.update`: {s['inputs']} inputs "
        f"[{', '.join(s['features'])}] -> {'-'.join(str(h) for h in s['hidden'])} MLP -> "
        f"{' + '.join(s['heads'])} -> paper EMA -> nearest of "
        f"{s['surface_points']} Spot surface points -> touch events; kernel `{s['backend']}`; "
        f"{s['frames']:,} frames of a held posture, {s['refreshes']} posture-cache refreshes):",
        "",
        "| | frames/s | p50 [us] | p99 [us] | target |",
        "|---|---:|---:|---:|---|",
        f"| UniTac `TouchSensor.update` | {s['fps']:,.0f} | {s['p50_us']:.2f} | {s['p99_us']:.2f} "
        "| >= 100,000 /s, p50 <= 10, p99 <= 30 |",
        f"| PyTorch {t['version']} eager, 1 thread (network only) | {t['fps']:,.0f} | "
        f"{t['p50_us']:.2f} | {t['p99_us']:.2f} | baseline |",
        "",
        f"Ratio: {s['fps'] / t['fps']:.1f}x the baseline's frames/s (p50 "
        f"{t['p50_us'] / s['p50_us']:.1f}x lower). The compiled kernel alone (normalise -> network "
        f"-> filter -> projection) takes {s['kernel_us']:.2f} us a frame; the rest is Python "
        f"(frame checks, ContactEstimate, events). Without a C compiler (numpy twin): "
        f"{s['numpy_fps']:,.0f} frames/s. p99.9: {s['p999_us']:.1f} us. Timer overhead "
        f"{s['timer_overhead_ns']} ns per timed call. CPU time of this thread: "
        f"{s['cpu_us']:.2f} us a frame ({1e6 / s['cpu_us']:,.0f} frames per CPU-second); the "
        f"thread got {100 * s['cpu_share']:.0f} % of a core during the run.",
        "",
        f"**Batch** (`BatchEstimator.run`, {b['frames']:,} frames, 2 threads, float32; ceiling = "
        f"the network's GEMMs alone at the same chunk, {b['flops_per_frame']:,} FLOP/frame):",
        "",
        "| chunk | GEMM ceiling [frames/s] | [GFLOP/s] | batch [frames/s] | of ceiling |",
        "|---:|---:|---:|---:|---:|",
    ]
    for chunk, c in b["chunks"].items():
        lines.append(
            f"| {int(chunk):,} | {c['ceiling_fps']:,.0f} | {c['ceiling_gflops']:.1f} | "
            f"{c['batch_fps']:,.0f} | {100 * c['fraction']:.0f} % |"
        )
    lines += [
        "",
        f"Best batch {b['batch_fps']:,.0f} frames/s = {100 * b['fraction']:.0f} % of the best "
        f"ceiling {b['ceiling_fps']:,.0f} frames/s (target: >= 80 %).",
        "",
        "**Filters** at touch onset (`measure_step`: point steps 0.3 m, noise 2 cm, probability "
        "0.05 -> 0.95, noise 0.05; lag = first frame at 90 % of the step; jitter = std at steady "
        "state):",
        "",
        "| rate [Hz] | filter | lag [frames] | lag [ms] | probability lag [ms] | jitter [mm] "
        "| raw jitter [mm] |",
        "|---:|---|---:|---:|---:|---:|---:|",
    ]
    for row in f["rows"]:
        lines.append(
            f"| {row['rate_hz']:.0f} | {row['filter']} | {row['lag_frames']} | {row['lag_ms']:.1f} "
            f"| {row['prob_lag_ms']:.1f} | {row['jitter_mm']:.2f} | {row['raw_jitter_mm']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def write_docs(path: Path, body: str) -> None:
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    start = text.find(SECTION)
    new = f"{SECTION}\n\n{body}"
    if start < 0:
        text = text.rstrip() + "\n\n" + new
    else:
        nxt = text.find("\n## ", start + len(SECTION))
        text = text[:start] + new + ("" if nxt < 0 else "\n" + text[nxt + 1 :])
    path.write_text(text)


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--part", choices=sorted(PARTS), help=argparse.SUPPRESS)
    ap.add_argument("--frames", type=int, default=200_000, help="single-stream frames")
    ap.add_argument("--batch-frames", type=int, default=400_000, help="batch frames")
    ap.add_argument("--bundle", help="a Spot bundle instead of a random Spot-sized network")
    ap.add_argument("--json", metavar="OUT", help="also write the figures as JSON")
    ap.add_argument(
        "--docs", metavar="MD", help="replace the 'Live estimator' section of this file"
    )
    args = ap.parse_args()
    if args.part:
        print(json.dumps(PARTS[args.part][0](args)))
        return 0
    t0 = time.perf_counter()
    res: dict[str, Any] = {"machine_before": _machine()}
    for name in ("filters", "single", "batch"):
        print(f"bench_live: {name} ...", flush=True)
        res[name] = _run_part(name, args)
    res["machine_after"] = _machine()
    res["seconds"] = time.perf_counter() - t0
    cmd = (
        f"python benchmarks/bench_live.py --frames {args.frames} --batch-frames {args.batch_frames}"
    )
    if args.bundle:
        cmd += f" --bundle {args.bundle}"
    text = report(res, cmd)
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    if args.docs:
        write_docs(Path(args.docs), text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
