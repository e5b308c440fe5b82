"""Where `unitac demo`'s time goes: the per-stage wall and CPU times that the demo keeps in
``OUT/results.json`` (``robots.<robot>.meta.stages``, `unitac.demo.StageClock`), as Markdown
tables: every stage of at least ``--min-cpu`` CPU seconds, then the stages grouped (collection,
each method over the splits, the live bundle, its calibration, the physics fit, the report).

    python benchmarks/demo_stages.py runs/demo/results.json [--min-cpu 2]

CPU time is this robot's process (all threads) plus its finished child processes: a loaded
machine stretches the wall times, hardly the CPU times.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path
from typing import Any


def group(stage: str) -> str:
    """The group of a stage name: ``collect``, ``<method> (4 splits)``, or the name itself."""
    if stage.startswith("collect"):
        return "collection (all datasets)"
    if "/" in stage:  # "<split>/<method> train|eval"
        method, part = stage.split("/", 1)[1].rsplit(" ", 1)
        return f"{method} {part} (all splits)"
    if stage.endswith(" split"):
        return "splits"
    return stage


def tables(doc: dict[str, Any], *, min_cpu: float) -> str:
    """The Markdown: per robot, the big stages, then the groups (largest CPU first)."""
    out: list[str] = []
    for robot, d in doc["robots"].items():
        stages = d["meta"].get("stages") or []
        wall = sum(st["wall_s"] for st in stages)
        cpu = sum(st["cpu_s"] for st in stages)
        out += [f"### {robot}: {wall:.0f} s wall, {cpu:.0f} s CPU in {len(stages)} stages", ""]
        out += ["| stage | wall [s] | CPU [s] |", "|---|---:|---:|"]
        out += [
            f"| {st['stage']} | {st['wall_s']:.1f} | {st['cpu_s']:.1f} |"
            for st in stages
            if st["cpu_s"] >= min_cpu
        ]
        groups: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0])
        for st in stages:
            g = groups[group(st["stage"])]
            g[0] += st["wall_s"]
            g[1] += st["cpu_s"]
        out += ["", "| group | wall [s] | CPU [s] | CPU share |", "|---|---:|---:|---:|"]
        for name, (w, c) in sorted(groups.items(), key=lambda kv: -kv[1][1]):
            out.append(f"| {name} | {w:.1f} | {c:.1f} | {100 * c / max(cpu, 1e-9):.0f} % |")
        out.append("")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", type=Path, help="the demo's results.json")
    ap.add_argument("--min-cpu", type=float, default=2.0, help="list stages of >= this CPU [s]")
    args = ap.parse_args()
    print(tables(json.loads(args.results.read_text()), min_cpu=args.min_cpu))


if __name__ == "__main__":
    main()
