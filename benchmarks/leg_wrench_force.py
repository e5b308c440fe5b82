"""The legs as a force sensor on a demo's Spot data: touch force from the leg torques.

    .venv/bin/python benchmarks/leg_wrench_force.py runs/demo/spot_arm [--every 10]

Prints the median |f̂ − f| / |f| [%] and the median ratio of horizontal force magnitudes
|f̂_xy| / |f_xy| over contact frames (|f| >= 3 N, every k-th), without and with the body-tilt
correction from the plane of the feet (`unitac.models.leg_wrench`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--every", type=int, default=10)
    args = ap.parse_args()
    from unitac.models.frames import load_training_data, rest_torques
    from unitac.models.leg_wrench import find_feet, touch_wrench
    from unitac.robots import load_robot

    fr = load_training_data([args.dir / "data_instance0"]).frames
    robot = load_robot("spot_arm")
    feet = find_feet(robot)
    tare = rest_torques(fr)
    rest = fr.kind == "no_contact"
    q_rest = {
        int(c): fr.q[rest & (fr.configuration == c)].mean(axis=0)
        for c in np.unique(fr.configuration)
    }
    f = fr.f_base
    fn = np.linalg.norm(f, axis=1)
    idx = np.nonzero(fr.contact & (fn >= 3.0))[0][:: args.every]
    for tilt in (False, True):
        est = np.array(
            [
                touch_wrench(
                    robot,
                    feet,
                    fr.q[i],
                    fr.tau[i],
                    q_rest=q_rest[int(fr.configuration[i])],
                    tau_rest=tare[i],
                    tilt=tilt,
                ).force
                for i in idx
            ]
        )
        rel = np.linalg.norm(est - f[idx], axis=1) / fn[idx]
        hxy = np.linalg.norm(est[:, :2], axis=1) / np.maximum(
            np.linalg.norm(f[idx, :2], axis=1), 1e-6
        )
        big = np.linalg.norm(f[idx, :2], axis=1) > 3.0
        print(
            f"tilt={tilt}: frames {len(idx)}, median force error {100 * np.median(rel):.0f} %, "
            f"median |f_xy| ratio {np.median(hxy[big]):.2f}, median |f_z| error "
            f"{np.median(np.abs(est[:, 2] - f[idx, 2])):.1f} N"
        )


if __name__ == "__main__":
    main()
