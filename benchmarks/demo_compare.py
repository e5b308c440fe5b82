"""Whether two `unitac demo` output folders hold the same results, file by file.

    python benchmarks/demo_compare.py A B [--root-a runs/demo] [--root-b /tmp/x]

Episodes (Parquet): every column's values and the metadata, bar ``recorded_at``. JSON: equal
bar durations and clock stamps (TIMES), each folder's root path replaced (``--root-a/-b``: the
path as the files spell it, default the folder itself). The frames cache: its columns and
metadata bar the fingerprint (a hash of the episode files' stats) and ``recorded_at``.
Markdown: bar ``<number> s``. Everything else (tensors, curves): byte for byte. Prints the
files that differ and a count per kind; exit 1 when any differs.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

#: keys of durations [s], clock stamps and the command line (differ from run to run)
TIMES = {
    "collect_s",
    "robot_s",
    "train_s",
    "stages",
    "timing_s",
    "extra_collect_s",
    "seconds",
    "started",
    "time",
    "recorded_at",
    "command",
    "jobs",
}


def strip(doc: Any) -> Any:
    """`doc` without the TIMES keys, recursively."""
    if isinstance(doc, dict):
        return {k: strip(v) for k, v in doc.items() if k not in TIMES}
    if isinstance(doc, list):
        return [strip(v) for v in doc]
    return doc


def same_table(a: pa.Table, b: pa.Table, *, drop: tuple[bytes, ...] = ()) -> bool:
    """Same columns and values (NaN where NaN, floats exact) and metadata bar TIMES."""
    if a.column_names != b.column_names:
        return False
    if any(repr(a[c].to_pylist()) != repr(b[c].to_pylist()) for c in a.column_names):
        return False

    def meta(t: pa.Table) -> dict[bytes, Any]:
        m = t.schema.metadata or {}
        return {k: strip(json.loads(v)) for k, v in m.items() if k not in drop}

    if drop:  # the cache: its metadata document without the fingerprint
        return meta(a) == meta(b) and _cache_meta(a) == _cache_meta(b)
    return meta(a) == meta(b)


def _cache_meta(t: pa.Table) -> Any:
    doc = json.loads((t.schema.metadata or {})[b"unitac.cache"])
    doc.pop("fingerprint", None)
    return strip(doc)


def same_file(rel: str, x: Path, y: Path, ra: str, rb: str) -> tuple[str, bool]:
    """(kind, equal) of one file present in both folders."""
    if rel.endswith(".parquet"):
        return "episodes", same_table(pq.read_table(x), pq.read_table(y))
    if rel.endswith("cache/frames.arrow"):
        a, b = (pa.ipc.open_file(p).read_all() for p in (x, y))
        return "cache", same_table(a, b, drop=(b"unitac.cache",))
    if rel.endswith(".json"):
        a, b = (
            strip(json.loads(p.read_text().replace(r, "OUT"), parse_constant=str))
            for p, r in ((x, ra), (y, rb))
        )
        return "json", a == b
    if rel.endswith(".md"):
        a, b = (
            re.sub(r"[\d.]+ s\b", "T s", p.read_text().replace(r, "OUT"))
            for p, r in ((x, ra), (y, rb))
        )
        return "markdown", a == b
    return "bytes", x.read_bytes() == y.read_bytes()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--root-a", help="A's root as its files name it (default: A)")
    ap.add_argument("--root-b", help="B's root as its files name it (default: B)")
    args = ap.parse_args()
    ra, rb = args.root_a or str(args.a), args.root_b or str(args.b)
    files = [
        {p.relative_to(d).as_posix(): p for p in d.rglob("*") if p.is_file()}
        for d in (args.a, args.b)
    ]
    only = sorted(set(files[0]) ^ set(files[1]))
    counts: dict[str, list[int]] = {}
    for rel in sorted(set(files[0]) & set(files[1])):
        kind, ok = same_file(rel, files[0][rel], files[1][rel], ra, rb)
        counts.setdefault(kind, [0, 0])[0 if ok else 1] += 1
        if not ok:
            print(f"differs ({kind}): {rel}")
    for rel in only:
        print(f"in one folder only: {rel}")
    for kind, (same, diff) in counts.items():
        print(f"{kind}: {same} the same, {diff} differ")
    return 1 if only or any(d for _, d in counts.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
