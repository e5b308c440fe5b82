"""Two `react_outcomes.py` JSONs compared touch by touch.

    .venv/bin/python benchmarks/react_compare.py A.json B.json

Prints each file's right / missed / wrong counts, how many touches are identical in outcome,
region, action, confidence and the sensor's label, the outcome transitions A -> B, and each
touch whose outcome changed (with its confidence in A and B).
"""

from __future__ import annotations

import collections
import json
import sys
from typing import Any

FIELDS = ("outcome", "region", "action", "confidence", "label")


def load(path: str) -> dict[tuple[Any, ...], dict[str, Any]]:
    """(robot, scenario, seed, instance, touch index) -> the touch's record."""
    with open(path) as f:
        doc = json.load(f)
    out: dict[tuple[Any, ...], dict[str, Any]] = {}
    for r in doc["runs"]:
        for i, t in enumerate(r["touches"]):
            out[(r["robot"], r["scenario"], r["seed"], r["instance"], i)] = t
    return out


def main() -> None:
    a, b = load(sys.argv[1]), load(sys.argv[2])
    if a.keys() != b.keys():
        sys.exit(f"the files hold different touches ({len(a)} and {len(b)})")
    for name, x in (("A", a), ("B", b)):
        print(name, dict(collections.Counter(t["outcome"] for t in x.values())), "of", len(x))
    same = sum(all(a[k].get(f) == b[k].get(f) for f in FIELDS) for k in a)
    print(f"identical touches ({', '.join(FIELDS)}): {same} of {len(a)}")
    print("A->B", dict(collections.Counter((a[k]["outcome"], b[k]["outcome"]) for k in a)))
    for k in a:
        if a[k]["outcome"] != b[k]["outcome"]:
            ca, cb = a[k].get("confidence") or 0.0, b[k].get("confidence") or 0.0
            print(" ", k[1:], a[k]["expect"], a[k]["outcome"], "->", b[k]["outcome"],
                  f"confidence {ca:.2f} -> {cb:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
