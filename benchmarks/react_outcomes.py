"""Right / missed / wrong actions of ``unitac react`` with trained bundles, over seeds,
robot instances, shipped and generated scenarios (the issue-11 behaviour targets).

    .venv/bin/python benchmarks/react_outcomes.py --bundles DIR [--seeds 0 1 2]
        [--instances 0 1] [--robots spot_arm fr3] [--generate 20] [--no-confidence]
        [--out results.json]

DIR holds ``<robot>/`` bundle folders (calibrated, unless --no-confidence). Every run is one
``unitac react`` subprocess with ``--json``; generated scenarios use ``--scenario-seed`` =
seed + 100 (other scenarios than the examples/ ones, seed 100). Prints one markdown table.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = {"spot_arm": "examples/touches_spot.yaml", "fr3": "examples/touches_fr3.yaml"}


def run_one(
    robot: str, bundle: Path, seed: int, instance: int, scenario: str, args: argparse.Namespace
) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "r.json"
        cmd = [
            sys.executable,
            "-m",
            "unitac.cli",
            "react",
            "--robot",
            robot,
            "--source",
            "sim",
            "--bundle",
            str(bundle),
            "--seed",
            str(seed),
            "--instance",
            str(instance),
            "--json",
            str(out),
        ]
        if scenario == "shipped":
            cmd += ["--script", str(ROOT / SHIPPED[robot])]
        else:
            cmd += ["--generate", str(args.generate), "--scenario-seed", str(seed + 100)]
        if args.no_confidence:
            cmd.append("--no-confidence")
        if args.min_confidence is not None:
            cmd += ["--min-confidence", str(args.min_confidence)]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        if not out.exists():
            raise SystemExit(f"failed: {' '.join(cmd)}\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}")
        res: dict[str, Any] = json.loads(out.read_text())
        res["wall_s"] = round(time.perf_counter() - t0, 1)
        res["scenario"] = scenario
        return res


def table(runs: list[dict[str, Any]]) -> str:
    rows = ["| robot | scenarios | runs | touches | right | missed | wrong (unprompted) |"]
    rows.append("|---|---|---:|---:|---:|---:|---:|")
    keys = sorted({(r["robot"], r["scenario"]) for r in runs})
    for robot in sorted({k[0] for k in keys}):
        for scen in ("shipped", "generated", "all"):
            sel = [r for r in runs if r["robot"] == robot and scen in ("all", r["scenario"])]
            if not sel:
                continue
            c = {k: sum(r["counts"][k] for r in sel) for k in sel[0]["counts"]}
            n = c["touches"]
            rows.append(
                f"| {robot} | {scen} | {len(sel)} | {n} "
                f"| {c['right']} ({100 * c['right'] / n:.0f} %)"
                f" | {c['missed']} ({100 * c['missed'] / n:.0f} %) | {c['wrong']} "
                f"({100 * c['wrong'] / n:.1f} %) ({c['unprompted']}) |"
            )
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundles", type=Path, required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--instances", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--robots", nargs="+", default=["spot_arm", "fr3"])
    ap.add_argument("--scenarios", nargs="+", default=["shipped", "generated"])
    ap.add_argument("--generate", type=int, default=20)
    ap.add_argument("--no-confidence", action="store_true")
    ap.add_argument("--min-confidence", type=float)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    runs = []
    for robot in args.robots:
        for scen in args.scenarios:
            for inst in args.instances:
                for seed in args.seeds:
                    r = run_one(robot, args.bundles / robot, seed, inst, scen, args)
                    c = r["counts"]
                    print(
                        f"{robot:8s} {scen:9s} inst {inst} seed {seed}: {c['right']}/{c['touches']}"
                        f" right, {c['missed']} missed, {c['wrong']} wrong ({r['wall_s']} s)",
                        flush=True,
                    )
                    runs.append(r)
    print(table(runs))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"args": sys.argv[1:], "runs": runs}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
