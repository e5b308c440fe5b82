"""The demo's live bundle (``unitac`` on instance 0's marker and no-contact recordings), trained
with this checkout's code on an existing demo's data, then calibrated as ``unitac demo`` does
(instance 0's point recordings): for measuring behaviours without rerunning the whole demo.

    .venv/bin/python benchmarks/train_live_bundle.py ROBOT DEMO_DIR OUT_DIR
    # e.g. spot_arm runs/demo /tmp/C  ->  /tmp/C/spot_arm (a calibrated bundle)
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from unitac.demo import demo_markers
from unitac.models.frames import load_training_data
from unitac.models.train import TrainOptions, train
from unitac.robots import load_robot
from unitac.runtime.confidence import calibrate_bundle


def main(argv: list[str] | None = None) -> int:
    name, data_root, out = (argv or sys.argv[1:])[:3]
    robot = load_robot(name)
    markers = demo_markers(robot, seed=0)
    dirs = [Path(data_root) / name / "data_instance0", Path(data_root) / name / "data_instance1"]
    frames = load_training_data(dirs).frames
    surface = robot.sample_surface(1500, rng=np.random.default_rng([0, 7919]))
    keep = (frames.instance == 0) & (frames.kind != "point")
    t0 = time.perf_counter()
    b = train(
        "unitac",
        frames.subset(np.flatnonzero(keep)),
        robot=robot,
        markers=markers,
        options=TrainOptions(epochs=30, seed=0, device="cpu"),
        surface=surface,
        info={"data": [str(d) for d in dirs], "frames_used": "instance 0, marker + no_contact"},
    )
    path = b.save(Path(out) / name)
    print(f"{name}: trained in {time.perf_counter() - t0:.0f} s -> {path}", flush=True)
    _, cal = calibrate_bundle(path, [dirs[0]])
    med = 100 * float(np.median(cal.errors_m))
    print(f"{name}: calibrated on {cal.p_est.shape[0]} held-out pairs, median error {med:.1f} cm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
