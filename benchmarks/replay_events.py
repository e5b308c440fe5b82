"""Touch events of recorded presses replayed through the live sensor (`TouchSensor`).

    .venv/bin/python benchmarks/replay_events.py DATA_DIR BUNDLE [BUNDLE ...] [--every 2]

DATA_DIR holds ``data_instance0`` and ``data_instance1``; every ``--every``-th marker recording of
instance 1 is streamed frame by frame with the tare set to its posture's rest mean. Prints per
bundle how many presses gave 0, 1, 2, ... ``start`` events and the share of contact frames with
contact probability > 0.5.
"""

from __future__ import annotations

import argparse
import collections
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("bundles", nargs="+")
    ap.add_argument("--every", type=int, default=2)
    args = ap.parse_args()
    from unitac.models.frames import load_training_data, rest_torques
    from unitac.runtime.estimator import TouchSensor
    from unitac.types import JointFrame

    data = load_training_data([args.dir / "data_instance0", args.dir / "data_instance1"])
    fr = data.frames
    tare = rest_torques(fr)
    sel = np.nonzero((fr.instance == 1) & (fr.kind == "marker"))[0]
    episodes = np.unique(fr.episode[sel])[:: args.every]
    for name in args.bundles:
        sensor = TouchSensor.from_bundle(name, tare=tare[sel[0]], project=False)
        starts: list[int] = []
        seen = contact = 0
        for ep in episodes:
            idx = np.nonzero(fr.episode == ep)[0]
            sensor.set_tare(tare[idx[0]], q=fr.q[idx[0]])
            sensor.reset()
            k = 0
            for i in idx:  # a strictly increasing clock over the recordings
                est = sensor.update(JointFrame(1000.0 * float(ep) + fr.t[i], fr.q[i], fr.tau[i]))
                if sensor.event is not None and sensor.event.kind == "start":
                    k += 1
                if est is not None and fr.contact[i]:
                    contact += 1
                    seen += int(est.in_contact > 0.5)
            starts.append(k)
        hist = sorted(collections.Counter(starts).items())
        print(f"{name}: {len(episodes)} presses; start events per press {hist}; "
              f"contact frames seen {100 * seen / max(contact, 1):.1f} %")  # fmt: skip


if __name__ == "__main__":
    main()
