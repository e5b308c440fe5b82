"""The legs' touch wrench against the true one, on noise-free simulated pushes of a standing robot.

    .venv/bin/python benchmarks/leg_wrench_statics.py [--robot spot_arm] [--configs 4]
        [--pushes 12] [--instance 0] [--nominal] [--ground 3e4 5e4] [--noise]

The simulator (`unitac.sources.sim.SimSource`, ideal sensors: no noise, offsets, gain error or
drift) stands the robot in a configuration, tares (mean q, τ of 0.5 s at rest), then holds a
constant force of 5-25 N at a random surface point (the sides, the top, the front and rear; in
a 30° cone around the inward normal) for 1.5 s and takes the mean of its last 0.25 s (settled).
Per push, the measured z (the touch's force f [N], moment about the body origin m [Nm], body
frame, and the off-leg joints' torques) is compared with the true one, [f; p × f; 0] (body
touches: the arm's joints see nothing but gravity) by

- ``v1``: session 13's map, L Δτ + B Δq at the tare posture (`leg_wrench.wrench_map`);
- ``v2 linear``: the statics linearised around the tare (`StandingStatics.maps`, needs τ_rest);
- ``v2 exact``: s(τ, q) − s(τ_rest, q_rest) (`StandingStatics.measure`);
- ``v2 centres``: v2 exact with the foot centres as the contact points (radius 0);
- ``ground k``: v2 with the feet sinking into the floor by load / k (``--ground`` k [N/m]),
  exact and linearised;
- oracles: v2 exact with the ground's contact torques known (MuJoCo's torsional and rolling
  friction: no leg joint sees them apart), and with the true tilt instead of the feet plane.

``--hold 0.3 0.05``: measured while the body still moves (0.25-0.3 s into the push) instead of
settled. ``--noise``: the robot's own sensor model instead (noise, offsets, gains, drift).
Printed: the model error per newton of each component, RMS over pushes of (z − z_true) / |f|
(what `fit_floating` whitens with), per region; and the ground's contact torques per newton.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np

REGIONS = ("left", "right", "top", "front", "rear")
Row = tuple[str, dict[str, Any], Any, float]
NAMES = ("fx", "fy", "fz", "mx", "my", "mz", "off-leg")


def _settled(src: Any, frames: int, keep: int) -> tuple[Any, Any, Any]:
    """Step `frames` sensor frames; mean q, τ of the last `keep`, the last truth."""
    qs, ts = [], []
    for i in range(frames):
        fr = src.step(1)
        if i >= frames - keep:
            qs.append(fr.q)
            ts.append(fr.tau)
    return np.mean(qs, axis=0), np.mean(ts, axis=0), src.last_truth


def _contact_moments(src: Any) -> tuple[Any, Any]:
    """The ground's contact torques on the robot (MuJoCo's torsional and rolling friction):
    their joint torques Σ J_ωᵀ m (n,) [Nm] and their sum (3,) [Nm], body frame."""
    m, d, robot = src.model, src.data, src.robot
    f6 = np.zeros(6)
    jacr = np.zeros((3, m.nv))
    r_wb, _ = src.base_pose_world()
    dtau, total = np.zeros(robot.n), np.zeros(3)
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, f6)
        t_w = np.asarray(c.frame).reshape(3, 3).T @ f6[3:]
        body = int(m.geom_bodyid[c.geom1])
        if int(m.geom_bodyid[c.geom2]) == 0:  # the torque acts on geom2 from geom1
            t_w = -t_w
        else:
            body = int(m.geom_bodyid[c.geom2])
        mujoco.mj_jac(m, d, None, jacr, d.xpos[body], body)
        dtau += jacr[:, robot.dof_adr].T @ t_w
        total += r_wb.T @ t_w
    return dtau, total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--robot", default="spot_arm")
    ap.add_argument("--configs", type=int, default=4, help="random configurations (+ home)")
    ap.add_argument("--pushes", type=int, default=12, help="pushes per configuration")
    ap.add_argument("--instance", type=int, default=0)
    ap.add_argument("--nominal", action="store_true", help="the nominal masses (no instance)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", action="store_true", help="the robot's own sensor model")
    ap.add_argument(
        "--hold",
        type=float,
        nargs=2,
        default=(1.5, 0.25),
        metavar=("HOLD_S", "MEAN_S"),
        help="how long the force is held and the last part of it averaged [s] (default 1.5 "
        "0.25: settled; e.g. 0.3 0.05: still moving)",
    )
    ap.add_argument(
        "--ground", type=float, nargs="*", default=[], help="ground stiffnesses to try [N/m]"
    )
    args = ap.parse_args()
    from unitac.models.leg_wrench import StandingStatics, find_feet, wrench_map
    from unitac.robots import load_robot
    from unitac.sources.sim import SimSource
    from unitac.sources.sim.instances import InstanceModel

    robot = load_robot(args.robot)
    feet = find_feet(robot)
    st = StandingStatics(robot, feet)
    st_c = StandingStatics(robot, replace(feet, radius=0.0))
    st_k = {k: StandingStatics(robot, feet, ground_stiffness=k) for k in args.ground}
    inst = InstanceModel(mass_rel=0.0, com_shift_m=0.0) if args.nominal else None
    src = SimSource(
        robot, noise=args.noise, seed=args.seed, instance=args.instance, instance_model=inst
    )
    rate = src.rate_hz
    rng = np.random.default_rng([args.seed, 5])
    pts = robot.sample_surface(4000, rng=rng, regions=REGIONS)
    rows: list[Row] = []
    for cfg in range(-1, args.configs):
        src.set_configuration(cfg)
        src.apply_force(None)
        q0, t0, _ = _settled(src, round(1.5 * rate), round(0.5 * rate))
        cm0 = _contact_moments(src)
        r_wb0 = src.base_pose_world()[0]
        lw, bw = wrench_map(robot, feet, q0)
        l2, b2 = st.maps(q0, t0)
        maps_k = {k: stk.maps(q0, t0) for k, stk in st_k.items()}
        s0, s0c = st.measure(q0, t0), st_c.measure(q0, t0)
        for _ in range(args.pushes):
            sp = pts[int(rng.integers(len(pts)))]
            n_b = robot.normal_base(sp.link, sp.normal_link, q0)
            d = -n_b + np.tan(np.radians(30)) * rng.uniform(0, 1) * _perp(n_b, rng)
            f_b = rng.uniform(5.0, 25.0) * d / np.linalg.norm(d)
            src.apply_force(sp, f_b)
            hold, mean = args.hold
            q, tau, truth = _settled(src, round(hold * rate), max(1, round(mean * rate)))
            cm = _contact_moments(src)
            up1, up0 = src.base_pose_world()[0][2], r_wb0[2]  # the world's z in the body frame
            src.apply_force(None)
            _settled(src, round(1.0 * rate), 1)
            dq, dt = q - q0, tau - t0
            z_true = np.concatenate(
                [truth.f_base, np.cross(truth.p_base, truth.f_base), np.zeros(st.off_legs.size)]
            )
            z_v1 = np.concatenate([lw @ dt + bw @ dq, dt[st.off_legs]])
            zs = {
                "v1": z_v1,
                "v2 linear": l2 @ dt + b2 @ dq,
                "v2 exact": st.measure(q, tau) - s0,
                "v2 centres": st_c.measure(q, tau) - s0c,
            }
            # the same with the ground's contact torques known (what no joint sees apart)
            z = st.measure(q, tau + cm[0]) - st.measure(q0, t0 + cm0[0])
            z[3:6] -= cm[1] - cm0[1]
            zs["v2 exact, contact torques known"] = z
            for k_g, stk in st_k.items():
                name = f"ground {k_g / 1e3:.0f} N/mm"
                zs[f"v2 exact, {name}"] = stk.measure(q, tau) - stk.measure(q0, t0)
                lk, bk = maps_k[k_g]
                zs[f"v2 linear, {name}"] = lk @ dt + bk @ dq
            zs["v2 exact, true tilt"] = st.measure(q, tau, up=up1) - st.measure(q0, t0, up=up0)
            fmag = float(np.linalg.norm(truth.f_base))
            errs = {k: (v - z_true) / fmag for k, v in zs.items()}
            tor = float(np.linalg.norm((cm[1] - cm0[1])[:2])), float((cm[1] - cm0[1])[2])
            rows.append((sp.region, errs, np.array(tor) / fmag, float(np.abs(dq).max())))
    _report(rows)


def _perp(n: Any, rng: Any) -> Any:
    v = rng.normal(size=3)
    v -= (v @ n) * n
    return v / np.linalg.norm(v)


def _report(rows: list[Row]) -> None:
    kinds = list(rows[0][1])
    print(f"{len(rows)} pushes; largest joint deflection {max(r[3] for r in rows) * 1e3:.1f} mrad")
    print("model error per newton, RMS over pushes (force rows: N/N, moment rows: m)")
    print("| measurement | region | " + " | ".join(NAMES) + " |")
    print("|---|---|" + "---:|" * len(NAMES))
    for k in kinds:
        for reg in ("all", *REGIONS):
            sel = [r[1][k] for r in rows if reg in ("all", r[0])]
            if not sel:
                continue
            e = np.array(sel)
            rms = np.sqrt(np.mean(e**2, axis=0))
            cells = [*rms[:6], float(np.sqrt(np.mean(e[:, 6:] ** 2)))]
            print(f"| {k} | {reg} ({len(sel)}) | " + " | ".join(f"{c:.4f}" for c in cells) + " |")
    tor = np.sqrt(np.mean(np.array([r[2] for r in rows]) ** 2, axis=0))
    print(
        f"the ground's contact torques on the feet per newton, RMS: horizontal {tor[0]:.4f} m,"
        f" about the vertical {tor[1]:.4f} m"
    )


if __name__ == "__main__":
    main()
