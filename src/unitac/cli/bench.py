"""``unitac bench``: run the benchmarks of a source checkout (``benchmarks/bench_*.py``).

    unitac bench                 # every benchmark, default options (minutes)
    unitac bench live            # benchmarks/bench_live.py only
    unitac bench --list
    unitac bench live -- --frames 50000 --docs docs/benchmarks.md

Figures are printed; each benchmark says its machine, command and baseline. The benchmarks are
not part of the installed package: this command finds them beside ``src/`` (a clone, installed
with ``pip install -e``) or in ``--dir``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path
from typing import Any

from ..errors import ConfigError


def benchmarks_dir(explicit: str | None = None) -> Path:
    """The checkout's benchmarks folder (or `explicit`); ConfigError when there is none."""
    if explicit:  # never fall back from a folder the user named: it would run other code
        p = Path(explicit)
        if not (p / "__main__.py").is_file():
            what = "is a file" if p.is_file() else "is not a benchmarks folder"
            raise ConfigError(
                f"{what} (a benchmarks folder holds __main__.py and bench_*.py)",
                path=str(p),
                field="--dir",
            )
        return p
    cands = [Path(__file__).resolve().parents[3] / "benchmarks", Path.cwd() / "benchmarks"]
    for c in cands:
        if (c / "__main__.py").is_file():
            return c
    raise ConfigError(
        f"no benchmarks folder found (looked in {', '.join(str(c) for c in cands)}); "
        "run from a source checkout or pass --dir"
    )


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "bench",
        help="run the benchmarks (source checkout)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("names", nargs="*", metavar="NAME", help="benchmarks to run (default: all)")
    p.add_argument("--list", action="store_true", help="list the benchmarks")
    p.add_argument("--dir", help="the benchmarks folder (default: the checkout's)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    folder = benchmarks_dir(args.dir)
    names = list(args.names)
    extra: list[str] = []
    if "--" in sys.argv:
        extra = sys.argv[sys.argv.index("--") + 1 :]
        names = [n for n in names if n not in extra]
    cmd = [sys.executable, "-m", folder.name, *(["--list"] if args.list else names)]
    if extra:
        cmd += ["--", *extra]
    return subprocess.call(cmd, cwd=folder.parent)
