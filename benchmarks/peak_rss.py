"""Run a command and report the peak summed RSS of its whole process tree (the demo's worker
processes and their collection workers included), sampled from /proc every 0.2 s (Linux).

    python benchmarks/peak_rss.py unitac demo --jobs 2

``/usr/bin/time -v`` reports the largest single process only; this adds up the tree.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time


def tree_rss(root: int) -> int:
    """Resident memory [bytes] of `root` and all its descendants now."""
    kids: dict[int, list[int]] = {}
    rss: dict[int, int] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                parts = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        kids.setdefault(int(parts[1]), []).append(int(d))
        rss[int(d)] = int(parts[21])
    total, todo = 0, [root]
    while todo:
        p = todo.pop()
        total += rss.get(p, 0)
        todo += kids.get(p, [])
    return total * os.sysconf("SC_PAGE_SIZE")


def main() -> int:
    t0 = time.perf_counter()
    proc = subprocess.Popen(sys.argv[1:])
    peak = 0
    while proc.poll() is None:
        peak = max(peak, tree_rss(proc.pid))
        time.sleep(0.2)
    print(
        f"peak_rss: exit {proc.returncode}, wall {time.perf_counter() - t0:.1f} s, "
        f"peak tree RSS {peak / 1e9:.2f} GB",
        file=sys.stderr,
    )
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
