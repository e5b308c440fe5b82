"""``unitac train``: train a touch-localisation model into a bundle folder.

    unitac train --data data/fr3_i0 --method unitac --out runs/fr3/bundle
    unitac train --data data/spot_i0 --method paper-regression --split configuration --out b/

Methods: paper-regression, paper-classification (the paper's UniTac-Net heads), knn-classifier,
knn-regressor (k = 3), model-based (fixed-base arms), unitac (our default). With --split the
model trains on that split's training part only, so that `unitac eval --split` is held out.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from ..errors import ConfigError
from ..models.methods import method_names
from ..models.splits import SPLITS
from ._common import add_robot_args, robot_for_data


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "train",
        help="train a model (UniTac-Net, baselines, or the default) into a bundle",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--data",
        action="append",
        required=True,
        metavar="DIR",
        help="dataset folder; repeatable (merged)",
    )
    p.add_argument(
        "--method",
        choices=method_names(),
        default="unitac",
        help="what to train, a registered method (unitac.models.methods; default: unitac)",
    )
    p.add_argument("--out", required=True, metavar="BUNDLE", help="bundle folder to write")
    p.add_argument("--split", choices=SPLITS, help="train only on this split's training part")
    p.add_argument("--split-seed", type=int, default=0, help="seed of the split (default 0)")
    add_training_args(p)
    add_robot_args(p)  # optional: the dataset records its robot
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def add_training_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--epochs", type=int, default=30, help="epochs (paper: 30)")
    p.add_argument("--lr", type=float, default=2.5e-3, help="Adam learning rate (paper: 2.5e-3)")
    p.add_argument("--batch-size", type=int, default=256, help="batch size (paper: 256)")
    p.add_argument("--seed", type=int, default=0, help="training seed")
    p.add_argument("--device", default="cpu", help="torch device: cpu or cuda[:k]")
    p.add_argument(
        "--features",
        metavar="KINDS",
        help="override the features, comma-separated (e.g. tau_minus_tare,q)",
    )
    p.add_argument(
        "--projection",
        choices=("default", "on", "off"),
        default="default",
        help="snap estimates onto the surface",
    )
    p.add_argument("--threads", type=int, metavar="N", help="torch CPU threads")
    p.add_argument(
        "--augment",
        type=int,
        metavar="N",
        help="unitac on fixed-base arms: N model-based training frames (default 20000; 0: off)",
    )


def _check_training_args(args: argparse.Namespace) -> None:
    """One line per bad training option (before torch sees it and raises its own error)."""
    import math
    import re

    if not (math.isfinite(args.lr) and args.lr > 0):
        raise ConfigError(f"must be a finite number > 0, got {args.lr}", field="--lr")
    if args.threads is not None and args.threads < 1:
        raise ConfigError(f"must be >= 1, got {args.threads}", field="--threads")
    if getattr(args, "augment", None) is not None and args.augment < 0:
        raise ConfigError(f"must be >= 0 (0: off), got {args.augment}", field="--augment")
    if not re.fullmatch(r"cpu|cuda(:\d+)?|mps", str(args.device)):
        raise ConfigError(
            f"unknown torch device {args.device!r}; valid: cpu, cuda, cuda:K, mps",
            field="--device",
        )


def options_from_args(args: argparse.Namespace) -> Any:
    from ..models.train import TrainOptions

    proj = {"default": None, "on": True, "off": False}[args.projection]
    feats = (
        tuple(f.strip() for f in args.features.split(",") if f.strip()) if args.features else None
    )
    _check_training_args(args)
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    extra: dict[str, Any] = {}
    if getattr(args, "augment", None) is not None:
        extra["augment"] = args.augment
    if args.threads:  # the training's threads too (TrainOptions.threads, default 1)
        extra["threads"] = args.threads
    return TrainOptions(
        **extra,
        epochs=args.epochs,
        lr=args.lr,
        batch_size=args.batch_size,
        seed=args.seed,
        device=args.device,
        features=feats,
        projection=proj,
        progress=not getattr(args, "quiet", False),
    )


def run(args: argparse.Namespace) -> int:
    from ..data.outputs import check_output_dir
    from ..models.frames import load_training_data
    from ..models.splits import make_split
    from ..models.train import train

    t0 = time.perf_counter()
    check_output_dir(args.out, kind="bundle")  # refuse before training, not after
    data = load_training_data(args.data)
    robot = robot_for_data(args, data.paths)
    if tuple(robot.joint_names) != data.joint_names:
        raise ConfigError(
            f"robot {robot.name!r} joints {list(robot.joint_names)} differ from the data's "
            f"{list(data.joint_names)}; give the robot the data was recorded from (or no "
            "--robot/--description: the dataset records it)"
        )
    frames = data.frames
    info: dict[str, Any] = {"data": list(data.paths)}
    if args.split:
        split = make_split(frames, args.split, seed=args.split_seed)
        frames = frames.subset(split.train)
        info.update(split=args.split, split_seed=args.split_seed)
    else:
        frames = frames.subset(frames.kind != "point")
    opts = options_from_args(args)
    print(
        f"unitac train: {args.method} on {len(frames)} frames ({int(frames.contact.sum())} in "
        f"contact) of {robot.name}"
    )
    bundle = train(args.method, frames, robot=robot, markers=data.markers, options=opts, info=info)
    path = bundle.save(args.out)
    print(f"unitac train: wrote {path} in {time.perf_counter() - t0:.1f} s")
    return 0
