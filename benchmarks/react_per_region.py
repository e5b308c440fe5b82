"""Right / missed / wrong per expected region of `benchmarks/react_outcomes.py` JSON files.

    .venv/bin/python benchmarks/react_per_region.py OUT.json [OUT2.json ...]

Prints one markdown table per file: the touches grouped by the region they were meant for
("(none)": a touch where no action is expected).
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", type=Path, nargs="+")
    for f in ap.parse_args().files:
        runs = json.loads(f.read_text())["runs"]
        by: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
        for r in runs:
            for t in r["touches"]:
                by[t["expect"] or "(none)"][t["outcome"]] += 1
        print(f"{f}\n\n| region | right | missed | wrong |\n|---|---:|---:|---:|")
        for k in sorted(by):
            c = by[k]
            print(f"| {k} | {c['right']} | {c['missed']} | {c['wrong']} |")
        print()


if __name__ == "__main__":
    main()
