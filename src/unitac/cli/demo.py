"""``unitac demo``: the paper's protocol simulated on FR3 and Spot, every method, every split.

    unitac demo                       # both robots at once, default sizes
    unitac demo --robots fr3 --configurations 4 --out runs/quick
    unitac demo --docs docs           # also write docs/results.md and the curves
    unitac demo --jobs 1              # the robots one after the other (default: at once)

Writes OUT/<robot>/report.md, report.json, accuracy_vs_eps_<split>.png, the datasets
(OUT/<robot>/data_instance0, data_instance1; on Spot also data_instance0_extra: the arm and
gripper markers our `unitac` layout adds, for the live bundle only) and the bundle `unitac live`
uses: OUT/<robot>/bundle. A second run reuses the collected data.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..errors import ConfigError


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "demo",
        help="simulate the paper's protocol, train and evaluate every method (the main job)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--out", default="runs/demo", metavar="DIR", help="output folder (default runs/demo)"
    )
    p.add_argument("--robots", default="fr3,spot_arm", help="comma-separated: fr3, spot_arm")
    p.add_argument(
        "--configurations",
        type=int,
        metavar="N",
        help="postures per robot (default: fr3 12, spot_arm 6)",
    )
    p.add_argument(
        "--duration", type=float, metavar="SECONDS", help="recording length (default: the paper's)"
    )
    p.add_argument(
        "--points",
        type=int,
        metavar="N",
        help="non-marker touches per configuration (default: fr3 6, spot_arm 12)",
    )
    p.add_argument(
        "--rate", type=float, metavar="HZ", help="sensor rate (default: fr3 30, spot_arm 30)"
    )
    p.add_argument("--methods", help="comma-separated subset of the methods (default: all)")
    p.add_argument(
        "--splits", help="comma-separated subset of random, configuration, instance, points"
    )
    p.add_argument("--epochs", type=int, default=30, help="training epochs (paper: 30)")
    p.add_argument(
        "--seed", type=int, default=0, help="the one seed (collection, splits, training)"
    )
    p.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    p.add_argument("--docs", metavar="DIR", help="also write DIR/results.md and DIR/results/*.png")
    p.add_argument("--threads", type=int, metavar="N", help="torch CPU threads")
    p.add_argument(
        "--jobs",
        type=int,
        metavar="N",
        help="robots run at once, one worker process each (1: one after the other; "
        "default: one per robot, at most one per core); the same files either way",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def check_docs_dir(docs: Path) -> None:
    """Refuse a --docs folder whose results.md or results/results.json is not an earlier demo's
    (before the demo runs: it would overwrite them). A file the demo wrote starts with its
    title; the results.json holds the demo's ``options``."""
    from ..data.outputs import check_output_file, json_has_keys

    def demo_text(p: Path) -> bool:
        try:
            with open(p, encoding="utf-8") as fh:
                return fh.read(64).startswith("# UniTac demo results")
        except (OSError, UnicodeDecodeError):
            return False

    if docs.exists() and not docs.is_dir():
        raise ConfigError("is a file; --docs needs a folder", path=str(docs))
    check_output_file(docs / "results.md", kind="a demo results page", is_ours=demo_text)
    check_output_file(
        docs / "results" / "results.json",
        kind="a demo results file",
        is_ours=json_has_keys("options"),
    )


def check_demo_numbers(args: argparse.Namespace) -> None:
    """Refuse zero, negative or non-finite sizes before the demo creates --out or collects
    anything (the collection and training would refuse them only later, or not at all)."""
    import math

    checks = (
        ("epochs", "--epochs", 1, ""),
        ("configurations", "--configurations", 1, ""),
        ("points", "--points", 0, ""),
    )
    for attr, opt, lo, unit in checks:
        v = getattr(args, attr, None)
        if v is not None and v < lo:
            raise ConfigError(f"must be >= {lo}{unit}, got {v}", field=opt)
    for attr, opt, unit in (("duration", "--duration", " s"), ("rate", "--rate", " Hz")):
        v = getattr(args, attr, None)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ConfigError(f"must be a finite number > 0{unit}, got {v}", field=opt)


def run(args: argparse.Namespace) -> int:
    from ..demo import ROBOTS, DemoOptions, parse_list, run_demo
    from ..models.bundle import METHODS
    from ..models.splits import SPLITS

    if args.threads is not None and args.threads < 1:
        raise ConfigError(f"must be >= 1, got {args.threads}", field="--threads")
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"must be >= 1, got {args.jobs}", field="--jobs")
    if args.docs:
        check_docs_dir(Path(args.docs))
    from .collect import check_sizes

    check_sizes(args)
    check_demo_numbers(args)
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    opts = DemoOptions(
        out=Path(args.out),
        robots=parse_list(args.robots, ROBOTS, "demo robot") or ROBOTS,
        configurations=args.configurations,
        duration_s=args.duration,
        rate_hz=args.rate,
        points=args.points,
        seed=args.seed,
        epochs=args.epochs,
        device=args.device,
        methods=parse_list(args.methods, METHODS, "method"),
        splits=parse_list(args.splits, SPLITS, "split"),
        docs=Path(args.docs) if args.docs else None,
        progress=not args.no_progress,
        jobs=args.jobs,
    )
    run_demo(opts)
    return 0
