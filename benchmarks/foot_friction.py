"""The feet's torsional friction against what the legs' wrench sees, on simulated Spot pushes.

    .venv/bin/python benchmarks/foot_friction.py [--torsion 0.02 0.005 0.002] [--configs 2]
        [--pushes 10] [--ground 3e4] [--actions] [--out X.json]

For each torsional coefficient of the feet (MuJoCo's ``friction[1]`` of the foot geoms, a
length [m]: the largest moment about the contact normal is that times the normal force), the
simulator (`unitac.sources.sim.SimSource`, ideal sensors, nominal masses) stands the robot in
home + `--configs` random configurations, tares (mean q, τ of 0.5 s at rest) and holds a
constant force of 5-25 N at random surface points of the sides, top, front and rear (a 30° cone
around the inward normal) for 1.25 s, then releases it for 1 s. The same points and forces for
every coefficient (one seed). Per push the legs' wrench (`StandingStatics.measure`, the floor
`--ground` N/m, exact form) is taken as the mean of two windows, early (0.20-0.25 s into the
push) and late (1.00-1.25 s), against the true [f; p × f].

Printed per coefficient and window:
- the share of the true yaw moment the legs see: the least-squares slope of measured on true
  mz over the pushes (all, and the side pushes only), and the range of measured / true over
  the side pushes;
- the model error per newton, RMS over pushes of (z − z_true) / |f| (fx .. mz; force rows N/N,
  moment rows m), as in docs/results.md;
- the feet's contact torque about the vertical per newton of push (what no joint sees), RMS;
- the stance: the largest horizontal slip of a foot centre [mm] and body yaw change [mrad]
  from before a push to 1 s after its release.
``--actions``: also the stance over the simulated sidepass and turns (from home, feet planted):
foot slip and body yaw change from before the action to 1 s after its end. ``--trace``: the
time course of the first side push (fy and mz error per newton per 0.25 s, body velocities).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

REGIONS = ("left", "right", "top", "front", "rear")
NAMES = ("fx", "fy", "fz", "mx", "my", "mz")
#: the windows the wrench is averaged over [s from the push's start]: early, late, and the
#: press so far at 1 s (the mean since the onset, what the refinement is given)
WINDOWS = {"early": (0.20, 0.25), "late": (1.00, 1.25), "press 0-1 s": (0.0, 1.0)}
ACTIONS = (
    {"name": "sidepass", "direction": "left"},
    {"name": "sidepass", "direction": "right"},
    {"name": "turn_on_forehand", "direction": "left"},
    {"name": "turn_on_haunches", "direction": "right"},
)


@dataclass(frozen=True)
class Push:
    """One push: region, the measured wrench (6,) [N, Nm] of each window (`WINDOWS`), the true
    one, |f| [N], the feet's vertical contact torque change (early, late) [Nm], foot slip [m],
    body yaw change [rad]."""

    region: str
    z: dict[str, Any]
    z_true: Any
    fmag: float
    tz: tuple[float, float]
    slip: float
    yaw: float


def set_torsion(src: Any, feet_links: tuple[str, ...], value: float) -> None:
    """Set the torsional friction [m] of the feet's spheres (the foot links' sphere geoms; the
    lower legs' capsules are left) in the simulator's model (the feet have priority over the
    floor: theirs is what MuJoCo uses)."""
    m = src.model
    ids = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, lk) for lk in feet_links}
    for g in range(m.ngeom):
        if int(m.geom_bodyid[g]) in ids and int(m.geom_type[g]) == mujoco.mjtGeom.mjGEOM_SPHERE:
            m.geom_friction[g, 1] = value


def feet_world(src: Any, feet: Any) -> Any:
    """Foot-centre positions in the world (k, 3) [m]."""
    m, d = src.model, src.data
    out = []
    for lk, p in zip(feet.links, feet.points, strict=True):
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, lk)
        out.append(d.xpos[b] + d.xmat[b].reshape(3, 3) @ p)
    return np.array(out)


def body_yaw(src: Any) -> float:
    """The body's yaw in the world [rad]."""
    r = src.base_pose_world()[0]
    return math.atan2(float(r[1, 0]), float(r[0, 0]))


def vertical_contact_torque(src: Any) -> float:
    """The ground's contact torques on the robot about the world vertical, summed [Nm]."""
    m, d = src.model, src.data
    f6 = np.zeros(6)
    total = 0.0
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, f6)
        t_w = np.asarray(c.frame).reshape(3, 3).T @ f6[3:]
        total += float(-t_w[2] if int(m.geom_bodyid[c.geom2]) == 0 else t_w[2])
    return total


def _run(src: Any, frames: int) -> tuple[Any, Any, float]:
    """Step `frames` frames; per-frame q, τ and the summed vertical contact torque."""
    qs, ts, tz = [], [], []
    for _ in range(frames):
        fr = src.step(1)
        qs.append(fr.q)
        ts.append(fr.tau)
        tz.append(vertical_contact_torque(src))
    return np.array(qs), np.array(ts), float(np.mean(tz[-max(1, frames // 5) :]))


def _window(arr: Any, rate: float, win: tuple[float, float]) -> Any:
    return arr[round(win[0] * rate) : round(win[1] * rate)].mean(axis=0)


def pushes(src: Any, st: Any, feet: Any, plan: list[tuple[int, Any, Any]]) -> list[Push]:
    """Run the planned pushes (configuration, surface point, f_base) on `src`."""
    rate = src.rate_hz
    out: list[Push] = []
    cfg_now = None
    for cfg, sp, f_b in plan:
        if cfg != cfg_now:
            src.set_configuration(cfg)
            src.apply_force(None)
            cfg_now = cfg
        q0s, t0s, _ = _run(src, round(1.0 * rate))
        q0, t0 = q0s[-round(0.5 * rate) :].mean(axis=0), t0s[-round(0.5 * rate) :].mean(axis=0)
        feet0, yaw0 = feet_world(src, feet), body_yaw(src)
        tz0 = vertical_contact_torque(src)
        s0 = st.measure(q0, t0)
        src.apply_force(sp, f_b)
        n_e = round(WINDOWS["early"][1] * rate)
        qa, ta, tz_e = _run(src, n_e)
        truth = src.last_truth
        qb, tb, tz_l = _run(src, round(WINDOWS["late"][1] * rate) - n_e)
        q_all, t_all = np.vstack([qa, qb]), np.vstack([ta, tb])
        src.apply_force(None)
        _run(src, round(1.0 * rate))
        slip = float(np.max(np.linalg.norm((feet_world(src, feet) - feet0)[:, :2], axis=1)))
        z_true = np.concatenate([truth.f_base, np.cross(truth.p_base, truth.f_base)])
        zs = {
            k: (st.measure(_window(q_all, rate, w), _window(t_all, rate, w)) - s0)[:6]
            for k, w in WINDOWS.items()
        }
        out.append(
            Push(
                sp.region,
                zs,
                z_true,
                float(np.linalg.norm(truth.f_base)),
                (tz_e - tz0, tz_l - tz0),
                slip,
                body_yaw(src) - yaw0,
            )
        )
    return out


def actions(src: Any, feet: Any) -> list[dict[str, Any]]:
    """Foot slip [mm] and body yaw change [mrad] over each simulated stepping action."""
    from unitac.behaviors.actions import ActionSpec
    from unitac.behaviors.spot_sim import spot_trajectory

    rate = src.rate_hz
    rows = []
    for spec in ACTIONS:
        src.set_configuration(-1)
        src.apply_force(None)
        _run(src, round(0.5 * rate))
        feet0, yaw0 = feet_world(src, feet), body_yaw(src)
        act = ActionSpec(spec["name"], {"direction": spec["direction"]})
        traj = spot_trajectory(src.robot, act, src.targets)
        t0 = float(src.data.time)
        while float(src.data.time) - t0 < traj.duration_s:
            src.set_targets(q_target=traj.at(float(src.data.time) - t0), duration_s=0.0)
            src.step(1)
        _run(src, round(1.0 * rate))
        slip = np.linalg.norm((feet_world(src, feet) - feet0)[:, :2], axis=1)
        rows.append(
            {
                "action": f"{spec['name']} {spec['direction']}",
                "foot_slip_mm": float(slip.max() * 1e3),
                "yaw_change_mrad": float((body_yaw(src) - yaw0) * 1e3),
                "fallen": bool(src.fallen()),
            }
        )
    return rows


def trace(src: Any, st: Any, push: tuple[int, Any, Any], *, bins: int = 12) -> list[str]:
    """The time course of one push: per 0.25 s bin the error per newton of fy and mz (the mean
    q, τ of the bin), and at the bin's end the body's lateral velocity [mm/s] and yaw rate
    [mrad/s] (body frame: the free joint's velocities)."""
    cfg, sp, f_b = push
    rate = src.rate_hz
    src.set_configuration(cfg)
    src.apply_force(None)
    qs, ts, _ = _run(src, round(1.0 * rate))
    s0 = st.measure(qs[-round(0.5 * rate) :].mean(axis=0), ts[-round(0.5 * rate) :].mean(axis=0))
    src.apply_force(sp, f_b)
    n = round(0.25 * rate)
    lines = [f"  one {sp.region} push of {np.linalg.norm(f_b):.1f} N:"]
    for k in range(bins):
        qs, ts, _ = _run(src, n)
        tr = src.last_truth
        z = st.measure(qs.mean(axis=0), ts.mean(axis=0)) - s0
        fm = float(np.linalg.norm(tr.f_base))
        e_fy = (z[1] - tr.f_base[1]) / fm
        e_mz = (z[5] - np.cross(tr.p_base, tr.f_base)[2]) / fm
        v = src.data.qvel
        lines.append(
            f"    {0.25 * k:.2f}-{0.25 * (k + 1):.2f} s: error/N fy {e_fy:+.3f}, mz {e_mz:+.3f} m;"
            f" vy {v[1] * 1e3:+.1f} mm/s, yaw rate {v[5] * 1e3:+.1f} mrad/s"
        )
    src.apply_force(None)
    return lines


def summary(rows: list[Push]) -> dict[str, Any]:
    """Yaw share, error per newton and stance of a coefficient's pushes."""
    zt = np.array([r.z_true for r in rows])
    fm = np.array([r.fmag for r in rows])
    side = np.array([r.region in ("left", "right") for r in rows])
    out: dict[str, Any] = {"pushes": len(rows), "side_pushes": int(side.sum())}
    for name in WINDOWS:
        z = np.array([r.z[name] for r in rows])
        err = (z - zt) / fm[:, None]
        out[name] = {
            "yaw_share": float(z[:, 5] @ zt[:, 5] / (zt[:, 5] @ zt[:, 5])),
            "yaw_share_side": float(z[side, 5] @ zt[side, 5] / (zt[side, 5] @ zt[side, 5])),
            "yaw_share_side_range": [
                float(np.min(z[side, 5] / zt[side, 5])),
                float(np.max(z[side, 5] / zt[side, 5])),
            ],
            "error_per_newton": dict(
                zip(NAMES, np.sqrt(np.mean(err**2, axis=0)).tolist(), strict=True)
            ),
        }
    tz = np.array([r.tz for r in rows]) / fm[:, None]
    out["feet_vertical_torque_per_newton_m"] = np.sqrt(np.mean(tz**2, axis=0)).tolist()
    out["max_foot_slip_mm"] = float(max(r.slip for r in rows) * 1e3)
    out["max_abs_yaw_change_mrad"] = float(max(abs(r.yaw) for r in rows) * 1e3)
    return out


def _plan(robot: Any, configs: int, n: int, seed: int) -> list[tuple[int, Any, Any]]:
    rng = np.random.default_rng([seed, 18])
    pts = robot.sample_surface(4000, rng=rng, regions=REGIONS)
    plan = []
    home = robot.home
    for cfg in range(-1, configs):
        for _ in range(n):
            sp = pts[int(rng.integers(len(pts)))]
            n_b = robot.normal_base(sp.link, sp.normal_link, home)
            v = rng.normal(size=3)
            v -= (v @ n_b) * n_b
            d = -n_b + math.tan(math.radians(30)) * rng.uniform(0, 1) * v / np.linalg.norm(v)
            plan.append((cfg, sp, rng.uniform(5.0, 25.0) * d / np.linalg.norm(d)))
    return plan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--torsion", type=float, nargs="+", default=[0.02, 0.005, 0.002])
    ap.add_argument("--configs", type=int, default=2, help="random configurations (+ home)")
    ap.add_argument("--pushes", type=int, default=10, help="pushes per configuration")
    ap.add_argument("--ground", type=float, default=3e4, help="floor stiffness [N/m]")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--actions", action="store_true", help="also the sidepass and turns")
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    ap.add_argument(
        "--trace", action="store_true", help="also the time course of the first side push"
    )
    args = ap.parse_args()
    from unitac.models.leg_wrench import StandingStatics, find_feet
    from unitac.robots import load_robot
    from unitac.sources.sim import SimSource
    from unitac.sources.sim.instances import InstanceModel

    robot = load_robot("spot_arm")
    feet = find_feet(robot)
    st = StandingStatics(robot, feet, ground_stiffness=args.ground)
    plan = _plan(robot, args.configs, args.pushes, args.seed)
    results: dict[str, Any] = {}
    for mu_t in args.torsion:
        inst = InstanceModel(mass_rel=0.0, com_shift_m=0.0)
        src = SimSource(robot, noise=False, seed=args.seed, instance=0, instance_model=inst)
        set_torsion(src, feet.links, mu_t)
        res = summary(pushes(src, st, feet, plan))
        if args.actions:
            res["actions"] = actions(src, feet)
        if args.trace:
            side = next(p for p in plan if p[1].region in ("left", "right"))
            res["trace"] = trace(src, st, side)
        results[f"{mu_t:g}"] = res
        _print(mu_t, res)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(results, fh, indent=1)


def _print(mu_t: float, res: dict[str, Any]) -> None:
    print(
        f"## torsional coefficient {mu_t:g} m ({res['pushes']} pushes, {res['side_pushes']} side)"
    )
    head = "| window | yaw share (all) | yaw share (sides) | per side push | "
    print(head + " | ".join(NAMES) + " |")
    print("|---|---:|---:|---:|" + "---:|" * len(NAMES))
    for w in WINDOWS:
        r = res[w]
        e = " | ".join(f"{r['error_per_newton'][k]:.3f}" for k in NAMES)
        lo, hi = r["yaw_share_side_range"]
        print(
            f"| {w} | {r['yaw_share']:.2f} | {r['yaw_share_side']:.2f} | {lo:.2f}-{hi:.2f} | {e} |"
        )
    tz = res["feet_vertical_torque_per_newton_m"]
    print(
        f"feet's vertical contact torque per newton (RMS): early {tz[0]:.4f} m, late "
        f"{tz[1]:.4f} m; largest foot slip {res['max_foot_slip_mm']:.2f} mm, body yaw change "
        f"{res['max_abs_yaw_change_mrad']:.2f} mrad"
    )
    for line in res.get("trace", []):
        print(line)
    for a in res.get("actions", []):
        print(
            f"  {a['action']}: foot slip {a['foot_slip_mm']:.2f} mm, yaw change "
            f"{a['yaw_change_mrad']:.2f} mrad, fallen {a['fallen']}"
        )


if __name__ == "__main__":
    main()
