"""Simulated collection: 1 worker against N (and Ray), the whole collector, in the same run.

    .venv/bin/python benchmarks/bench_collect.py                      # Spot, 4 configurations
    .venv/bin/python benchmarks/bench_collect.py --ray                # + a local Ray instance
    .venv/bin/python benchmarks/bench_collect.py --robot fr3 --configurations 8 --workers 2

Each run is `CollectionSession.run` into a fresh folder with the paper protocol's recording
length and rate and the paper marker layout (Spot: 104 markers + no contact = 105 recordings a
configuration): simulation, Parquet writes with fsync, manifest, final validation. The runs
alternate (1, N, 1, N, ...) so that a change in the machine's load hits both. Reported: wall
time, CPU time of this process and its workers, recordings per second, the load average
before and after, and whether the N-worker dataset is byte-identical to the 1-worker one
(``SOURCE_DATE_EPOCH`` fixed).

The cost model for a large augmentation job (``--instances``, default 100 robot instances of
the paper protocol) is *extrapolated* from the measured CPU seconds per configuration: it
assumes the cost per configuration stays what it was here (instances differ in masses and
sensor gains, not in size) and that the writer keeps up.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from unitac.collect import CollectionConfig, CollectionSession, SimRecorder
from unitac.collect.episode import SOURCE_DATE_EPOCH
from unitac.collect.parallel import ParallelOptions, default_workers
from unitac.collect.protocol import PAPER_PROTOCOLS
from unitac.robots import load_robot
from unitac.robots.layouts import paper_layout
from unitac.sources.sim import SimSource


def _cpu_s() -> float:
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _digest(out: Path) -> str:
    h = hashlib.sha256()
    for p in sorted((out / "episodes").iterdir()):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def collect_once(
    robot_name: str, configurations: int, out: Path, parallel: ParallelOptions | None
) -> dict[str, Any]:
    """One whole collection; its timings."""
    from dataclasses import replace

    robot = load_robot(robot_name)
    spec = replace(PAPER_PROTOCOLS[robot_name], configurations=configurations)
    markers = paper_layout(robot)
    rec = SimRecorder(SimSource(robot, rate_hz=spec.rate_hz, seed=0, instance=0))
    cfg = CollectionConfig(out=out, spec=spec, markers=markers, seed=0, source="sim")
    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), _cpu_s()
    summary = CollectionSession(robot, rec, cfg).run(parallel=parallel)
    wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
    size = sum(p.stat().st_size for p in (out / "episodes").iterdir())
    return {
        "workers": ("ray" if parallel.ray else parallel.workers) if parallel is not None else 1,
        "recordings": summary.recorded,
        "frames": summary.frames,
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "rec_per_s": round(summary.recorded / wall, 1),
        "episode_bytes": size,
        "load_before": round(load0, 2),
        "load_after": round(os.getloadavg()[0], 2),
        "digest": _digest(out),
    }


def extrapolate(rows: list[dict[str, Any]], *, robot: str, instances: int) -> dict[str, Any]:
    """A job of `instances` robot instances x the paper protocol, from the measured rows."""
    spec = PAPER_PROTOCOLS[robot]
    one = [r for r in rows if r["workers"] == 1]
    configs_measured = float(rows[0]["_configs"])
    cpu_per_config = min(r["cpu_s"] for r in one) / configs_measured
    bytes_per_config = rows[0]["episode_bytes"] / configs_measured
    configs = instances * spec.configurations
    core_h = cpu_per_config * configs / 3600.0
    recordings = configs * rows[0]["recordings"] / configs_measured
    ray = [r for r in rows if r["workers"] == "ray"]
    driver: dict[str, Any] = {}
    if ray:
        # on Ray this process writes every episode and the manifest: its CPU per recording
        per_rec = min(r["cpu_s"] for r in ray) / ray[0]["recordings"]
        driver = {
            "driver_cpu_ms_per_recording": round(1e3 * per_rec, 2),
            "one_driver_h": round(per_rec * recordings / 3600.0, 2),
            "per_instance_driver_s": round(per_rec * recordings / instances, 1),
        }
    return {
        "job": f"{instances} instances x {spec.configurations} configurations of {robot}",
        "configurations": configs,
        "recordings": int(recordings),
        "cpu_s_per_configuration": round(cpu_per_config, 2),
        "core_hours": round(core_h, 2),
        "wall_h_on_64_cores": round(core_h / 64.0, 3),
        "episode_gb": round(bytes_per_config * configs / 1e9, 2),
        **driver,
        "extrapolated": True,
    }


def manifest_cost(entries: int, *, saves: int = 50) -> dict[str, Any]:
    """Wall and CPU ms of one `Manifest.mark_done` (JSON rewrite + fsync) once the manifest
    lists `entries` recordings: the parent does one per episode, whatever the workers."""
    from unitac.data.manifest import Manifest

    with tempfile.TemporaryDirectory() as tmp:
        m = Manifest.open(tmp, {"bench": True})
        for i in range(entries):
            m.done[f"c{i // 105:04d}_m{i % 105:03d}"] = 102
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(saves):
            m.mark_done(f"extra{i}", n_frames=1)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        size = m.path.stat().st_size
    return {
        "manifest_entries": entries,
        "mark_done_wall_ms": round(1e3 * wall / saves, 2),
        "mark_done_cpu_ms": round(1e3 * cpu / saves, 2),
        "manifest_bytes": size,
        "load": round(os.getloadavg()[0], 2),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot", default="spot_arm", choices=sorted(PAPER_PROTOCOLS))
    ap.add_argument("--configurations", type=int, default=4)
    ap.add_argument("--workers", type=int, default=default_workers())
    ap.add_argument("--repeat", type=int, default=1, help="pairs of (1, N) runs")
    ap.add_argument("--ray", action="store_true", help="also run on a local Ray instance")
    ap.add_argument("--instances", type=int, default=100, help="size of the extrapolated job")
    ap.add_argument(
        "--manifest-only", action="store_true", help="only the parent's manifest cost per episode"
    )
    args = ap.parse_args()
    if args.manifest_only:
        for entries in (100, 1000, 5250):
            print(json.dumps(manifest_cost(entries)))
        return
    os.environ[SOURCE_DATE_EPOCH] = "1700000000"
    root = Path(tempfile.mkdtemp(prefix="bench_collect_"))
    rows: list[dict[str, Any]] = []
    try:
        plan: list[ParallelOptions | None] = []
        for _ in range(args.repeat):
            plan += [None, ParallelOptions(workers=args.workers)]
        if args.ray:
            plan.append(ParallelOptions(ray="auto"))
        for i, par in enumerate(plan):
            if par is not None and par.ray:
                import ray

                t0 = time.perf_counter()
                ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
                ray_init = time.perf_counter() - t0
            out = root / f"run{i}"
            row = collect_once(args.robot, args.configurations, out, par)
            if par is not None and par.ray:
                row["ray_init_s"] = round(ray_init, 2)
                ray.shutdown()
            row["_configs"] = args.configurations
            rows.append(row)
            shutil.rmtree(out)
            print(json.dumps({k: v for k, v in row.items() if not k.startswith("_")}), flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    same = len({r["digest"] for r in rows}) == 1
    base = min(r["wall_s"] for r in rows if r["workers"] == 1)
    print()
    print(
        f"{args.robot}, {args.configurations} configurations x "
        f"{rows[0]['recordings'] // args.configurations} recordings, {os.cpu_count()} CPUs; "
        f"datasets byte-identical: {same}"
    )
    print("| workers | wall [s] | CPU [s] | recordings/s | speed-up | load before/after |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        extra = f" (+ {r['ray_init_s']} s ray.init)" if "ray_init_s" in r else ""
        print(
            f"| {r['workers']} | {r['wall_s']}{extra} | {r['cpu_s']} | {r['rec_per_s']} | "
            f"{base / r['wall_s']:.2f}x | {r['load_before']} / {r['load_after']} |"
        )
    est = extrapolate(rows, robot=args.robot, instances=args.instances)
    print()
    print("extrapolated (not measured):", json.dumps(est))


if __name__ == "__main__":
    main()
