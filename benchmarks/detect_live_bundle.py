"""The demo's live bundle retrained with this checkout's code on an existing demo's data, as
``unitac demo`` trains and calibrates it (`unitac.demo._final_bundle`: instance 0's marker and
no-contact recordings + the ``unitac`` layout's extra markers, calibrated on instance 0's point
touches and the calibration-only touches), for measuring a detector change on ``unitac react``
without recollecting.

    .venv/bin/python benchmarks/detect_live_bundle.py ROBOT DEMO_DIR OUT_DIR [--epochs 30]
        [--subspace | --per-joint] [--with-stance]   (default: TrainOptions' choice)
    # e.g. spot_arm /work/runs_s13 /tmp/L  ->  /tmp/L/spot_arm/bundle (calibrated)

DEMO_DIR/<robot> must hold data_instance0, data_instance1 and (where the demo made them)
data_instance0_extra and data_instance0_calib; seed 0, as the demo's default.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robot")
    ap.add_argument("demo", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--subspace", action="store_true", help="TrainOptions(detector_subspace=True)")
    ap.add_argument(
        "--per-joint", action="store_true", help="TrainOptions(detector_subspace=False)"
    )
    ap.add_argument(
        "--with-stance",
        action="store_true",
        help="TrainOptions(detector_stance=False): the subspace keeps the stance's internal forces",
    )
    ap.add_argument(
        "--press-settle", type=float, default=0.0, help="TrainOptions(press_settle_s=) [s]"
    )
    args = ap.parse_args()
    subspace = True if args.subspace else False if args.per_joint else None
    from unitac.demo import (
        _final_bundle,
        _LiveData,
        _Scoring,
        demo_markers,
        extra_marker_ids,
        live_markers,
    )
    from unitac.models.frames import load_training_data
    from unitac.models.train import TrainOptions
    from unitac.robots import load_robot

    t0 = time.perf_counter()
    robot = load_robot(args.robot)
    markers = demo_markers(robot, seed=0)
    src = args.demo / args.robot
    dirs = [src / "data_instance0", src / "data_instance1"]
    frames = load_training_data(dirs).frames
    surface = robot.sample_surface(1500, rng=np.random.default_rng([0, 7919]))
    live_m = live_markers(robot, markers, seed=0)
    extra = tuple(extra_marker_ids(markers, live_m))
    extra_dir = src / "data_instance0_extra"
    calib = src / "data_instance0_calib"
    live = _LiveData(
        live_m if extra else markers,
        extra,
        extra_dir if extra and extra_dir.exists() else None,
        0.0,
        calib=calib if calib.exists() else None,
    )
    scored = _Scoring(robot, markers, surface, frames, None, None, None)  # type: ignore[arg-type]
    root = args.out / args.robot
    root.mkdir(parents=True, exist_ok=False)
    path = _final_bundle(
        scored,
        dirs,
        root,
        TrainOptions(
            epochs=args.epochs,
            seed=0,
            detector_subspace=subspace,
            detector_stance=False if args.with_stance else None,
            press_settle_s=args.press_settle,
        ),
        live=live,
        log=print,
    )
    print(f"{path} in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
