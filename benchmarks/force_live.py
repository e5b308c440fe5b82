"""The live cost and the live == offline force of the refined force with the network's force
as its prior (`unitac.models.force`), against the cone NNLS force alone, in the same process.

    .venv/bin/python benchmarks/force_live.py runs/demo/fr3 --cache DIR [--frames 3000]
        [--split configuration]

Trains (or loads from --cache, as `benchmarks/force_compare.py` keeps them) `unitac` on the
split's training part, then streams the first --frames held-out frames through `TouchSensor`
(no filter, the default posture cache) with the refined force on and ``refine.force_prior``
0 (the cone NNLS force alone) and `FORCE_PRIOR`,
alternately twice each: the median time per contact frame [µs], and how many contact frames'
live force is within 0.01 N of `Bundle.predict`'s (the posture cache, 1 mrad, lets the live
refiner choose another candidate on a few frames; exact at cache 0:
tests/refine_live.py).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def stream(b: Any, te: Any, ta: Any, qr: Any, n: int) -> tuple[list[float], Any, Any]:
    """Per-contact-frame times [s], the live forces (n, 3) [N] and contact flags (n,)."""
    from refine_compare import replay
    from unitac.runtime.estimator import TouchSensor
    from unitac.runtime.filters import NoFilter

    sensor = TouchSensor.from_bundle(b, filter=NoFilter())
    dts: list[float] = []
    forces = np.full((n, 3), np.nan)
    contact = np.zeros(n, dtype=bool)
    for i, est, dt in replay(sensor, te, ta, qr, n):
        if est is None or est.force is None:
            continue
        forces[i] = est.force
        if est.in_contact > 0.5:
            contact[i] = True
            dts.append(dt)
    return dts, forces, contact


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--split", default="configuration")
    ap.add_argument("--frames", type=int, default=3000)
    args = ap.parse_args()
    from refine_compare import demo_context, train_cached
    from unitac.models.bundle import Bundle
    from unitac.models.force import FORCE_PRIOR
    from unitac.models.splits import make_split

    data, fr, _, _, tare, q_rest, ctx = demo_context(args.dir, epochs=30, seed=0)
    sp = make_split(fr, args.split, seed=0)
    te, ta, qr = fr.subset(sp.test), tare[sp.test], q_rest[sp.test]
    b = train_cached("unitac", args.split, fr.subset(sp.train), ctx, args.cache)
    rho = FORCE_PRIOR
    n = min(args.frames, len(te))
    sub = te.subset(np.arange(n))
    for r in (0.0, rho, 0.0, rho):
        cfg = dict(b.config, refine=dict(b.config["refine"], force=True, force_prior=r))
        br = Bundle(cfg, b.tensors)
        dts, forces, contact = stream(br, sub, ta[:n], qr[:n], n)
        off = br.predict(sub.q, sub.tau, tare=ta[:n], t=sub.t, episode=sub.episode, q_rest=qr[:n])
        assert off.force is not None
        both = contact & (off.p_contact > 0.5)
        diff = np.max(np.abs(forces[both] - off.force[both]), axis=1)
        print(
            f"{data.robot} {args.split} force_prior {r}: contact frame median "
            f"{1e6 * np.median(dts):.0f} µs ({len(dts)} frames); live force within 0.01 N of "
            f"offline on {100 * np.mean(diff < 0.01):.1f} % of {both.sum()} contact frames "
            f"(median |live - offline| {np.median(diff):.1e} N)",
            flush=True,
        )


if __name__ == "__main__":
    main()
