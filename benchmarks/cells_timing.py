"""Cost of the cell pool per decided frame (issue 11, session 19 H1).

    .venv/bin/python benchmarks/cells_timing.py --bundle B

B: a bundle fitted with `unitac calibrate --cells`. Times `CellPool.region_probs` (the
network input of the frame, the classifier, the region sums, the pool) with the posture
unchanged (the robot is still while a touch is decided), and the cells' region shares after
a posture change (every surface sample classified by the map), on the built-in map at the
robot's home posture. The bundle's own confidence is left out (a constant stands in).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from unitac.behaviors import physics_confidence as pc
from unitac.behaviors.cells import CellPool, CellRegions, InputRecorder
from unitac.behaviors.regions import builtin_region_map
from unitac.models import cells as C
from unitac.models.bundle import Bundle


class _Inner:
    def region_probs(self, p: Any, q: Any, label: Any = None) -> dict[str, float]:
        return {}


class _Refiner:
    """Falls back on every frame: the estimate is the learned point."""

    def step(self, q: Any, tau_in: Any, tare: Any, q_rest: Any, p_learned: Any, **kw: Any) -> Any:
        out = argparse.Namespace(index=np.array([-1]), p_base=np.zeros((1, 3)))
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bundle", required=True)
    ap.add_argument("--n", type=int, default=200)
    args = ap.parse_args()
    b = Bundle.load(args.bundle)
    robot = b.robot_model()
    cls = builtin_region_map(robot.name).bind(robot)
    cm = C.CellModel.from_bundle(b)
    if cm is None:
        raise SystemExit(f"{args.bundle}: no cells section (unitac calibrate --cells)")
    regions = CellRegions(cls, cm, C.Surface.of_bundle(b), pc.candidate_labels(b))
    rec = InputRecorder(_Refiner())
    pool = CellPool(_Inner(), regions, rec, b, a=0.25, b=1.0)
    q = robot.home.copy()
    tau = np.random.default_rng(0).normal(0.0, 1.0, size=robot.n)
    rec.step(q, tau, np.zeros(robot.n), q, np.ones(3))
    pool.region_probs(np.ones(3), q)  # the shares posed once
    t0 = time.perf_counter()
    for _ in range(args.n):
        pool.region_probs(np.ones(3), q)
    per = 1e3 * (time.perf_counter() - t0) / args.n
    t0 = time.perf_counter()
    for _ in range(20):
        regions._q = None
        regions.shares(q)
    shares = 1e3 * (time.perf_counter() - t0) / 20
    print(
        f"cell pool per decided frame: {per:.3f} ms; shares after a posture change: {shares:.1f} ms"
    )


if __name__ == "__main__":
    main()
