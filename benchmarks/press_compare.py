"""Whole-press estimation vs per-frame on a demo's datasets (our method, `unitac`).

    .venv/bin/python benchmarks/press_compare.py runs/demo/spot_arm --splits configuration

Trains `unitac` per split with the press estimate (default) and without it (per-frame
features, instantaneous detector: the previous default) and prints L2 [cm] on all contact
frames and on frames 0.2 s or more after the press started, contact precision/recall (the
late recall too) and the force error (median |f̂ − f| / |f| [%]). Offline numbers are computed
causally per recording, as the live sensor does (`unitac.runtime.press`).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

VARIANTS = {
    "per-frame": {"press": False, "leg_wrench": False},
    "press no-legs": {"leg_wrench": False},
    "press no-force": {"force": False},
    "press joint-force": {"force_head": "joint"},
    "press": {},
    "press no-aug": {"augment": 0},
    "press aug": {"augment_floating": True},
    "press aug4k": {"augment": 4000, "augment_floating": True},
    "press aug1k": {"augment": 1000, "augment_floating": True},
    "press subspace": {"detector_subspace": True},
    "press k0": {"press_reset_k": 0.0},
    "press smooth0": {"press_smooth_s": 0.0},
    "press q": {"features": ("tau_minus_tare_unit", "tau_minus_tare_norm", "q")},
    "press smooth0 q": {
        "press_smooth_s": 0.0,
        "features": ("tau_minus_tare_unit", "tau_minus_tare_norm", "q"),
    },
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--splits", default="configuration,instance,points")
    ap.add_argument("--variants", default="per-frame,press")
    ap.add_argument("--epochs", type=int, default=30)
    args = ap.parse_args()
    from unitac.models.evaluate import evaluate_bundle
    from unitac.models.frames import load_training_data, rest_torques
    from unitac.models.splits import make_split
    from unitac.models.train import TrainOptions, train
    from unitac.robots import load_robot

    data = load_training_data([args.dir / "data_instance0", args.dir / "data_instance1"])
    fr = data.frames
    robot = load_robot(data.robot)
    tare = rest_torques(fr)
    print(f"{data.robot}: {len(fr)} frames")
    print("split | variant | L2 | L2 late | acc | prec | rec | rec late | prec late | force err")
    for split_name in args.splits.split(","):
        sp = make_split(fr, split_name, seed=0)
        tr, te = fr.subset(sp.train), fr.subset(sp.test)
        for name in args.variants.split(","):
            t0 = time.perf_counter()
            opts = TrainOptions(epochs=args.epochs, seed=0, **VARIANTS[name])  # type: ignore[arg-type]
            b = train("unitac", tr, robot=robot, markers=data.markers, options=opts)
            m, _ = evaluate_bundle(b, te, tare=tare[sp.test])
            print(
                f"| {split_name} | {name} | {m.l2_cm:.1f} | {m.l2_late_cm:.1f} | {m.acc:.1f} | "
                f"{m.precision:.1f} | {m.recall:.1f} | {m.recall_late:.1f} | "
                f"{m.precision_late:.1f} | {m.force_err_median:.0f} |"
                f"  ({time.perf_counter() - t0:.0f} s)",
                flush=True,
            )


if __name__ == "__main__":
    main()
