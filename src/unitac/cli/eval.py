"""``unitac eval``: score a bundle on a dataset (L2, accuracy within ε, detection, per region).

    unitac eval --bundle runs/fr3/bundle --data data/fr3_i0 --split configuration --out runs/eval

With --split the bundle is scored on that split's test part (train it with the same --split
and --split-seed so the test frames are held out); --split all scores every frame.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from ..models.splits import SPLITS
from ._common import check_same_robot


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "eval",
        help="evaluate a bundle on a dataset split (markdown + JSON report, curves)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--bundle", required=True, metavar="DIR", help="bundle folder from `unitac train`"
    )
    p.add_argument(
        "--data", action="append", required=True, metavar="DIR", help="dataset folder; repeatable"
    )
    p.add_argument(
        "--split",
        choices=(*SPLITS, "all"),
        default="all",
        help="test part to score (default: all frames)",
    )
    p.add_argument("--split-seed", type=int, default=0, help="seed of the split (default 0)")
    p.add_argument("--eps", type=float, default=0.12, help="accuracy threshold [m] (default 0.12)")
    p.add_argument(
        "--out", metavar="DIR", help="write report.md, report.json and the curve PNG here"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .._progress import progress_bar
    from ..data.outputs import check_output_dir
    from ..models.bundle import Bundle
    from ..models.evaluate import evaluate_bundle, frame_regions
    from ..models.frames import load_training_data, rest_torques
    from ..models.report import table_markdown, write_report
    from ..models.splits import make_split

    if args.out:
        check_output_dir(args.out, kind="report", accept=("demo",))  # before, not after, the work
    bundle = Bundle.load(args.bundle)
    data = load_training_data(args.data)
    check_same_robot(
        bundle.robot_name,
        bundle.joint_names,
        data.robot,
        data.joint_names,
        what="bundle",
        other=f"dataset {data.paths[0]}",
        path=args.bundle,
    )
    frames = data.frames
    tare_all = rest_torques(frames) if bundle.needs_tare else None
    if args.split != "all":
        idx = make_split(frames, args.split, seed=args.split_seed).test
    else:
        import numpy as np

        idx = np.arange(len(frames))
    test = frames.subset(idx)
    tare = tare_all[idx] if tare_all is not None else None
    with progress_bar(1, desc="eval", unit="step", enabled=len(test) >= 5000) as bar:
        regions = frame_regions(test, markers=bundle.markers, robot=bundle.robot_model())
        metrics, _ = evaluate_bundle(bundle, test, tare=tare, eps_m=args.eps, regions=regions)
        bar.update(1)
    results = {args.split: {bundle.method: metrics}}
    print(table_markdown(bundle.robot_name, results))
    if args.out:
        md, js, _ = write_report(
            args.out, bundle.robot_name, results, meta={"bundle": args.bundle, "data": args.data}
        )
        print(f"unitac eval: wrote {md} and {js}")
    else:
        print(
            json.dumps(
                {k: v for k, v in metrics.to_json().items() if not k.startswith("curve")}, indent=1
            )
        )
    return 0
