"""How close can any torque-only estimator place a touch? An L2 bound per link (issue 11 targets)

    .venv/bin/python benchmarks/l2_bound.py --robot fr3 [--touches 30] [--force-n 10]
        [--frames 15] [--samples 3000] [--seed 0] [--demo runs/demo]

The decision bound's model (`unitac.models.identifiability.DecisionBound`, the same as
`unitac regions check`): for touches at area-uniform surface samples of each link at the
simulator's resting posture, with a force of `--force-n` N along the inward normal, the exact
quasi-static torques (fixed base -J_p^T f; a standing robot the legs' wrench and the arm's
torques), plus one draw of the robot's sensor noise averaged over `--frames` frames and the tare
window, give the posterior over every surface sample (uniform prior, the force in the friction
cone profiled out). Per touch, two estimates:

- MMSE: the posterior mean in the base frame (the least mean-squared error any estimator with
  this prior can reach; it may lie inside the robot);
- MAP: the most probable sample (an estimate on the surface).

Printed per link: touches, the mean L2 [cm] of both, and (``--demo DIR``) the demo's own
per-link L2 of our method on the points split (touches at random points, the split whose
touches are area-uniform like these). The prior is the uniform surface: an estimator that
knows touches fall on a few markers (the configuration and instance splits) can do better
than this bound there, so it bounds the points split only.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from unitac.behaviors.regions import builtin_region_map
from unitac.models.identifiability import BoundOptions, DecisionBound, normal_force
from unitac.robots import load_robot
from unitac.sources.sim.sensors import SensorModel
from unitac.sources.sim.source import SimSource


def _bound(robot_name: str, *, frames: int, samples: int, seed: int) -> DecisionBound:
    robot = load_robot(robot_name)
    sim = SimSource(robot, seed=seed, noise=False)
    frame = sim.step(1)
    sim.close()
    return DecisionBound(
        builtin_region_map(robot_name).bind(robot),
        frame.q,
        sensor=SensorModel.for_profile(robot.profile),
        rate_hz=float(robot.profile.rate_hz),
        n_frames=frames,
        tau_rest=frame.tau,
        options=BoundOptions(samples=samples, seed=seed),
    )


def per_link(
    db: DecisionBound, *, touches: int, force_n: float, rng: np.random.Generator
) -> dict[str, dict[str, float]]:
    """Link -> {touches, mmse_cm, map_cm, area_share} over `touches` random samples per link."""
    c = db.candidates
    out: dict[str, dict[str, float]] = {}
    for li, link in enumerate(c.links):
        idx = np.flatnonzero(c.link_index == li)
        if idx.size == 0:
            continue
        pick = rng.choice(idx, size=min(touches, idx.size), replace=False)
        mmse, map_ = [], []
        for k in pick:
            z = db.truth(int(k), normal_force(db.points[int(k)], force_n))
            zs = z + db.chol @ rng.standard_normal(z.shape[0])
            post = db.posterior(zs[None])[0]
            mmse.append(float(np.linalg.norm(post @ db.p_base - db.p_base[k])))
            map_.append(float(np.linalg.norm(db.p_base[int(np.argmax(post))] - db.p_base[k])))
        out[link] = {
            "touches": float(pick.size),
            "mmse_cm": 100.0 * float(np.mean(mmse)),
            "map_cm": 100.0 * float(np.mean(map_)),
            "area_share": idx.size / len(c),
        }
    return out


def _demo_l2(demo: Path | None, robot: str) -> dict[str, float]:
    if demo is None:
        return {}
    rep = json.loads((demo / robot / "report.json").read_text())
    pr = rep["splits"]["points"]["unitac"]["per_region"]
    return {k: float(v["l2_cm"]) for k, v in pr.items() if isinstance(v, dict) and "l2_cm" in v}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot", default="fr3")
    ap.add_argument("--touches", type=int, default=30, help="touches per link")
    ap.add_argument("--force-n", type=float, default=10.0)
    ap.add_argument("--frames", type=int, default=15, help="frames the press is averaged over")
    ap.add_argument("--samples", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--demo", type=Path, help="a demo folder: print its points-split L2 per link")
    args = ap.parse_args()
    db = _bound(args.robot, frames=args.frames, samples=args.samples, seed=args.seed)
    rows = per_link(
        db, touches=args.touches, force_n=args.force_n, rng=np.random.default_rng(args.seed)
    )
    demo = _demo_l2(args.demo, args.robot)
    print(
        f"{args.robot}: {args.force_n:g} N inward, noise of a {args.frames}-frame press, "
        f"{args.samples} samples, uniform prior"
    )
    print("| link | area % | touches | bound MMSE [cm] | bound MAP [cm] | demo points [cm] |")
    print("|---|---:|---:|---:|---:|---:|")
    for link, r in rows.items():
        d = f"{demo[link]:.1f}" if link in demo else "-"
        print(
            f"| {link} | {100 * r['area_share']:.0f} | {r['touches']:.0f} | "
            f"{r['mmse_cm']:.1f} | {r['map_cm']:.1f} | {d} |"
        )
    w = np.array([r["area_share"] for r in rows.values()])
    w = w / w.sum()
    mm = float(w @ [r["mmse_cm"] for r in rows.values()])
    mp = float(w @ [r["map_cm"] for r in rows.values()])
    print(f"| area-weighted | 100 | | {mm:.1f} | {mp:.1f} | |")


if __name__ == "__main__":
    main()
