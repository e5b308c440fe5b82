"""``unitac regions check``: which regions of a region map the joint torques can decide at all.

For every region, touches at surface samples in it (a press along the inward normal) go
through the decision bound (`unitac.models.identifiability`): the exact quasi-static torques,
the robot's sensor noise averaged over a 0.5 s press, the posterior over the whole surface
(uniform prior) and the region probabilities. A region whose touches reach p >= 0.9 in less
than half the cases gets a warning: no estimator that sees only the joint torques can act on
it surely (e.g. a button on FR3's link 2, which loads only joints 1 and 2).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConfigError
from ._common import add_robot_args, robot_from_args

if TYPE_CHECKING:
    from ..models.identifiability import DecisionBound

#: the press the torques are averaged over [s] and the share of a region's touches below
#: which it is reported as undecidable
PRESS_S = 0.5
WARN_BELOW = 0.5


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "regions",
        help="check a region map: which regions the joint torques can decide",
        description="check: for every region of the map (default: the robot's own), the share "
        "of touches in it that any torque-only estimator could act on at p >= 0.9 (exact "
        "model, the robot's sensor noise over a 0.5 s press, posterior over the whole "
        "surface); warns where it is below 50 %.",
    )
    p.add_argument("what", choices=["check"], help="what to do with the map")
    p.add_argument("--map", metavar="YAML", help="region map (default: the robot's own)")
    add_robot_args(p)
    p.add_argument("--touches", type=int, default=12, help="touches per region (default 12)")
    p.add_argument("--force-n", type=float, default=10.0, help="press force [N] (default 10)")
    p.add_argument(
        "--samples", type=int, default=6000, help="surface samples of the posterior (6000)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the samples and the noise")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..models.identifiability import UNMAPPED, BoundOptions, DecisionBound
    from ..sources.sim.sensors import SensorModel
    from ..sources.sim.source import SimSource
    from .react import _region_map

    if args.touches < 1 or not args.force_n > 0 or args.samples < 10:
        raise ConfigError(
            f"need --touches >= 1 (got {args.touches}), --force-n > 0 (got {args.force_n}), "
            f"--samples >= 10 (got {args.samples})",
            field="--touches",
        )
    robot = robot_from_args(args)
    rmap = _region_map(args, robot)
    print(f"unitac regions check: {rmap.source} on {robot.name} ({len(rmap.regions)} regions)")
    sim = SimSource(robot, seed=args.seed, noise=False)  # the posture it stands or rests in
    frame = sim.step(1)
    sim.close()
    rate = float(robot.profile.rate_hz)
    db = DecisionBound(
        rmap.bind(robot),
        frame.q,
        sensor=SensorModel.for_profile(robot.profile),
        rate_hz=rate,
        n_frames=max(1, round(PRESS_S * rate)),
        tau_rest=frame.tau,
        options=BoundOptions(samples=args.samples, seed=args.seed),
    )
    rng = np.random.default_rng([args.seed, 7717])
    warned = 0
    for r, name in enumerate(db.names):
        idx = np.flatnonzero(db.region == r)
        if idx.size == 0:
            if name != UNMAPPED:
                print(f"  warning: region {name!r}: no surface point lies in it at this posture")
                warned += 1
            continue
        pick = rng.choice(idx, size=min(args.touches, idx.size), replace=False)
        res = [_touch(db, int(k), args.force_n, rng) for k in pick]
        right = float(np.mean([a for a, _ in res]))
        p_med = float(np.median([p for _, p in res]))
        if name == UNMAPPED:
            print(
                f"  {name:24s} {len(res):3d} touches: {100 * right:3.0f} % where no region "
                "reaches p >= 0.9 (nothing fires)"
            )
        else:
            print(
                f"  {name:24s} {len(res):3d} touches: {100 * right:3.0f} % decidable at "
                f"p >= 0.9 (median p of the true region {p_med:.2f})"
            )
        if right < WARN_BELOW:
            warned += 1
            print("  warning: " + _warning(name, right, unmapped=name == UNMAPPED))
    print(f"unitac regions check: {warned} warning(s)")
    return 0


def _warning(name: str, right: float, *, unmapped: bool) -> str:
    """The warning line of a region the torques cannot decide (right: its decidable share)."""
    if unmapped:
        return (
            f"touches off every region: for {100 * (1 - right):.0f} % of them a region of the "
            "map looks as likely (p >= 0.9) from the joint torques; keep regions apart from "
            "the unmapped surface of their link"
        )
    return (
        f"region {name!r}: the joint torques decide only {100 * right:.0f} % of its touches at "
        "p >= 0.9; no estimator can act on it surely (merge it with the neighbours it is "
        "confused with, or move it where more joints see a touch, further out a chain)"
    )


def _touch(
    db: DecisionBound, k: int, force_n: float, rng: np.random.Generator
) -> tuple[float, float]:
    """One press of force_n [N] at sample k: (its decidable share over 4 noise draws, the
    true region's mean probability)."""
    from ..models.identifiability import normal_force

    sp = db.points[k]
    b = db.bound(sp, normal_force(sp, force_n), draws=4, rng=rng)
    return b.right, float(np.mean(b.p_true))
