"""A trained bundle with only its tare-norm detector refitted (network, press section and
calibration kept), for measuring a detector change on ``unitac react`` without retraining.

    .venv/bin/python benchmarks/detect_swap_bundle.py BUNDLE OUT --data D1 [D2 ...]
        [--blind-per-joint]
    # e.g. /work/runs_s17/spot_arm/bundle /tmp/S/spot_arm --data
    #      /work/runs_s17/spot_arm/data_instance0 /work/runs_s17/spot_arm/data_instance0_extra

The detector is fitted as `unitac train` fits it (`unitac.models.train._fit_detector`, the
bundle's press spec) on the given recordings; ``--blind-per-joint``: the per-joint score of the
torque without the stance's internal foot forces (`per_joint_projection`, at the training
frames' mean posture).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bundle", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--data", type=Path, nargs="+", required=True)
    ap.add_argument("--blind-per-joint", action="store_true")
    args = ap.parse_args()
    from safetensors.numpy import load_file, save_file

    from unitac.models.detector import stance_internal_torques
    from unitac.models.frames import load_training_data, rest_torques
    from unitac.models.train import _fit_detector
    from unitac.robots import load_robot
    from unitac.runtime.press import PressSpec

    data = load_training_data(args.data)
    fr = data.frames
    robot = load_robot(data.robot)
    cfg = json.loads((args.bundle / "config.json").read_text())
    press = PressSpec.from_json(cfg["press"])
    basis = stance_internal_torques(robot, np.asarray(fr.q).mean(axis=0))
    sections: dict[str, object] = {}
    tensors: dict[str, np.ndarray] = {}  # type: ignore[type-arg]
    _fit_detector(
        fr,
        rest_torques(fr),
        sections,
        tensors,
        press=press,
        ignore=basis if basis.shape[1] else None,
        blind_per_joint=args.blind_per_joint,
    )
    args.out.mkdir(parents=True, exist_ok=False)
    for f in args.bundle.iterdir():
        if f.is_file():
            shutil.copy2(f, args.out / f.name)
    weights = load_file(str(args.bundle / "model.safetensors"))
    weights.pop("detector.proj", None)
    weights.update({k: np.asarray(v) for k, v in tensors.items()})
    save_file(weights, str(args.out / "model.safetensors"))
    det = dict(sections["detector"])  # type: ignore[call-overload]
    old = cfg["detector"]
    det["release_choice"] = old.get("release_choice", {})
    cfg["detector"] = det
    (args.out / "config.json").write_text(json.dumps(cfg, indent=1))
    print(f"{args.out}: threshold {det['threshold']:.3f} (was {float(old['threshold']):.3f})")


if __name__ == "__main__":
    main()
