"""The legs' touch wrench while the body moves: statics against the whole body's momentum rate.

    .venv/bin/python benchmarks/leg_wrench_dynamics.py [--profile hold|press] [--configs 2]
        [--pushes 8] [--ground 2e4] [--noise] [--window 0.15]

The simulator (`unitac.sources.sim.SimSource`, nominal masses) stands the robot in a
configuration (home + random ones) and tares (0.5 s at rest). Then, per push at a random
surface point of the body (sides, top, front, rear; 5-25 N in a 30° cone around the inward
normal):

- ``--profile hold``: a constant force, frames 0.25-0.3 s into it (the body still moves;
  `leg_wrench_statics.py --hold 0.3 0.05`);
- ``--profile press``: the simulator's own press (`TouchSpec` ``press``: ramp-in, a hold with
  the magnitude's wobble, release; 1.5 s), every frame 0.2 s or more after its onset with
  |f| ≥ half its peak (the demo's touches are never still).

Per frame the measured z = [f; m] (body frame, moment about the body origin) against the true
[f; p × f], as the model error per newton (RMS over frames of (z − z_true) / |f|), of

- ``statics``: `StandingStatics.measure` s(τ, q) − s(τ_rest, q_rest) (the sim's true state);
- ``statics, true tilt``: the same with the true up instead of the feet plane;
- oracles from the simulator's TRUE motion (`leg_wrench.BodyMotion`: MuJoCo's qvel, qacc):
  ``dynamics, base only`` (the joints' accelerations left out) and ``dynamics`` (all of it:
  the rate of momentum f = m a_c − Σ f_k − W, its moment, the legs' inertial torques), and
  ``dynamics, contact torques known`` (the feet's torsional friction too);
- from the measured joints only (`leg_wrench.motion_from_joints`: the base's pose from the
  planted feet, a causal Savitzky-Golay end-point fit over ``--window`` s): ``dynamics, from
  joints``; these use the measured stream (``--noise``: Spot's sensor model).
"""

from __future__ import annotations

import argparse
from typing import Any

import mujoco
import numpy as np

from leg_wrench_statics import REGIONS, _contact_moments, _perp

NAMES = ("fx", "fy", "fz", "mx", "my", "mz")


def _true_state(src: Any) -> tuple[Any, Any, Any, Any]:
    """The sim's state now: q (n,), τ (n,) (its torque sensor's true reading), the true up in
    the body frame and the true `BodyMotion`."""
    from unitac.models.leg_wrench import BodyMotion

    m, d = src.model, src.data
    mujoco.mj_forward(m, d)
    dofs = src._dofs
    r_wb, _ = src.base_pose_world()
    q = d.qpos[src._qadr].copy()
    tau = src._read_torque()
    mo = BodyMotion(
        a=r_wb.T @ d.qacc[0:3],
        alpha=d.qacc[3:6].copy(),
        qdd=d.qacc[dofs].copy(),
        v=r_wb.T @ d.qvel[0:3],
        w=d.qvel[3:6].copy(),
        qd=d.qvel[dofs].copy(),
    )
    return q, tau, r_wb[2].copy(), mo


def _press_rows(
    st: Any, robot: Any, errs: Any, acc: Any, q: Any, fr: Any, dv: Any, dt: float, s0: Any
) -> None:
    """The press so far: the torque's mean since the onset against the true wrench's mean;
    statics, the oracle's mean acceleration, and Δv / Δt from the measured joints."""
    from unitac.models.leg_wrench import BodyMotion

    n = robot.n
    zt = np.mean(acc["z"], axis=0)
    fm = float(np.linalg.norm(zt[:3]))
    ta, tm = np.mean(acc["tau"], axis=0), np.mean(acc["tau_m"], axis=0)
    am = np.mean(acc["acc"], axis=0)
    mo = BodyMotion(a=am[:3], alpha=am[3:6], qdd=am[6:])
    a_j = dv / dt
    mj = BodyMotion(a=a_j[:3], alpha=a_j[3:6], qdd=a_j[6:])
    qa, qm = np.mean(acc["q"], axis=0), np.mean(acc["q_m"], axis=0)
    zs = {
        "press mean (q too): statics": st.measure(qa, ta) - s0[0],
        "press mean (q too): dynamics, true": st.measure(qa, ta, motion=mo) - s0[0],
        "press mean (q too): statics, measured": st.measure(qm, tm) - s0[1],
        "press mean (q too): dynamics, Δv/Δt, measured": st.measure(qm, tm, motion=mj) - s0[1],
        "press mean: statics": st.measure(q, ta) - s0[0],
        "press mean: dynamics, the true mean acceleration": st.measure(q, ta, motion=mo) - s0[0],
        "press mean: statics, measured": st.measure(fr.q, tm) - s0[1],
        "press mean: dynamics, Δv/Δt from the measured joints": st.measure(fr.q, tm, motion=mj)
        - s0[1],
        "press mean: dynamics, Δv/Δt, base only": st.measure(
            fr.q, tm, motion=BodyMotion(a=a_j[:3], alpha=a_j[3:6], qdd=np.zeros(n))
        )
        - s0[1],
    }
    for k, v in zs.items():
        errs.setdefault(k, []).append((v[:6] - zt) / fm)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--robot", default="spot_arm")
    ap.add_argument("--profile", choices=("hold", "press"), default="hold")
    ap.add_argument("--configs", type=int, default=2, help="random configurations (+ home)")
    ap.add_argument("--pushes", type=int, default=8, help="pushes per configuration")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ground", type=float, default=2e4, help="ground stiffness [N/m] (0: rigid)")
    ap.add_argument("--noise", action="store_true", help="Spot's sensor model (measured stream)")
    ap.add_argument(
        "--window",
        type=float,
        nargs="*",
        default=[0.15],
        help="velocity windows [s] (the first: the press rows' Δv / Δt)",
    )
    ap.add_argument("--rate", type=float, default=None, help="frame rate [Hz] (the robot's)")
    args = ap.parse_args()
    from dataclasses import replace

    from unitac.models.leg_wrench import (
        StandingStatics,
        base_track,
        endpoint_derivatives,
        find_feet,
        motion_from_joints,
    )
    from unitac.robots import load_robot
    from unitac.sources.sim import SimSource
    from unitac.sources.sim.instances import InstanceModel
    from unitac.sources.sim.toucher import TouchSpec

    robot = load_robot(args.robot)
    feet = find_feet(robot)
    st = StandingStatics(robot, feet, ground_stiffness=args.ground or None)
    inst = InstanceModel(mass_rel=0.0, com_shift_m=0.0)
    src = SimSource(
        robot,
        noise=args.noise,
        seed=args.seed,
        instance=0,
        instance_model=inst,
        rate_hz=args.rate,
    )
    rate = src.rate_hz
    rng = np.random.default_rng([args.seed, 5])
    pts = robot.sample_surface(4000, rng=rng, regions=REGIONS)
    errs: dict[str, list[Any]] = {}
    dg: list[Any] = []
    for cfg in range(-1, args.configs):
        src.set_configuration(cfg)
        src.apply_force(None)
        hist_q: list[Any] = []
        hist_t: list[Any] = []
        tr_q, tr_t, tr_up = [], [], []
        for _ in range(round(1.5 * rate)):
            fr = src.step(1)
            hist_q.append(fr.q)
            hist_t.append(fr.tau)
            q_t, tau_t, up_t, _ = _true_state(src)
            tr_q.append(q_t)
            tr_t.append(tau_t)
            tr_up.append(up_t)
        keep = round(0.5 * rate)
        q0, t0 = np.mean(tr_q[-keep:], axis=0), np.mean(tr_t[-keep:], axis=0)
        up0 = np.mean(tr_up[-keep:], axis=0)
        cm0 = _contact_moments(src)
        s0, s0_up = st.measure(q0, t0), st.measure(q0, t0, up=up0)
        qm0 = np.mean(hist_q[-keep:], axis=0)
        for _ in range(args.pushes):
            sp = pts[int(rng.integers(len(pts)))]
            n_b = robot.normal_base(sp.link, sp.normal_link, q0)
            d = -n_b + np.tan(np.radians(30)) * rng.uniform(0, 1) * _perp(n_b, rng)
            fmag = rng.uniform(5.0, 25.0)
            f_b = fmag * d / np.linalg.norm(d)
            if args.profile == "hold":
                src.apply_force(sp, f_b)
                frames = round(0.3 * rate)
            else:
                spec = TouchSpec("press", 1.5, target=replace(sp), force_n=float(fmag))
                src.set_script([spec])
                frames = round(1.6 * rate)
            onset = None
            qs = list(hist_q[-keep:])
            qt = list(tr_q[-keep:])
            track = [np.concatenate([base_track(robot, feet, x, qm0)[0][0], x]) for x in qs]
            acc: dict[str, list[Any]] = {}
            for i in range(frames):
                fr = src.step(1)
                qs.append(fr.q)
                track.append(np.concatenate([base_track(robot, feet, fr.q, qm0)[0][0], fr.q]))
                q, tau, up1, mo = _true_state(src)
                qt.append(q)
                n_w = max(3, round(args.window[0] * rate))
                vel = endpoint_derivatives(np.array(track[-n_w:]), rate_hz=rate)[0]
                truth = src.last_truth
                fm = 0.0 if truth.f_base is None else float(np.linalg.norm(truth.f_base))
                if onset is None and fm > 0:
                    onset, v_on = i, vel
                if onset is None or fm == 0.0:
                    continue
                z_t = np.concatenate([truth.f_base, np.cross(truth.p_base, truth.f_base)])
                for k, v in (
                    ("tau", tau),
                    ("tau_m", fr.tau),
                    ("z", z_t),
                    ("q", q),
                    ("q_m", fr.q),
                    ("acc", np.concatenate([mo.a, mo.alpha, mo.qdd])),
                ):
                    acc.setdefault(k, []).append(v)
                late = (i - onset) / rate
                if args.profile == "hold":
                    take = late >= 0.25 - 1e-9
                else:
                    take = late >= 0.2 and fm >= 0.5 * fmag
                if not take:
                    continue
                cm = _contact_moments(src)
                z_true = np.concatenate([truth.f_base, np.cross(truth.p_base, truth.f_base)])
                zs = {
                    "statics": st.measure(q, tau) - s0,
                    "statics, true tilt": st.measure(q, tau, up=up1) - s0_up,
                    "dynamics, base only": st.measure(
                        q, tau, motion=replace(mo, qdd=np.zeros(robot.n), qd=None)
                    )
                    - s0,
                    "dynamics": st.measure(q, tau, motion=mo) - s0,
                    "dynamics, true tilt": st.measure(q, tau, up=up1, motion=mo) - s0_up,
                }
                z = st.measure(q, tau + cm[0], motion=mo) - st.measure(q0, t0 + cm0[0])
                z[3:6] -= cm[1] - cm0[1]
                zs["dynamics, contact torques known"] = z
                if args.profile == "press":
                    _press_rows(
                        st,
                        robot,
                        errs,
                        acc,
                        q,
                        fr,
                        vel - v_on,
                        max((i - onset + 1) / rate, args.window[0]),
                        (s0, st.measure(qm0, np.mean(hist_t[-keep:], axis=0))),
                    )
                qa = np.array(qs)
                for w in args.window:
                    n_w = max(3, round(w * rate))
                    mj = motion_from_joints(robot, feet, qa[-n_w:], qm0, rate_hz=rate)
                    zs[f"dynamics, from joints ({w:.2f} s)"] = st.measure(q, tau, motion=mj) - s0
                    mt = motion_from_joints(robot, feet, np.array(qt[-n_w:]), q0, rate_hz=rate)
                    zs[f"dynamics, from true joints ({w:.2f} s)"] = (
                        st.measure(q, tau, motion=mt) - s0
                    )
                    dg.append((mo.a, mt.a, mj.a))
                for k, v in zs.items():
                    errs.setdefault(k, []).append((v[:6] - z_true) / fm)
            src.set_script([])
            src.apply_force(None)
            for _ in range(round(1.0 * rate)):
                src.step(1)
    dga = np.array(dg)
    rms = [np.sqrt(np.mean(x**2, axis=0)) for x in (dga[:, 0], dga[:, 1] - dga[:, 0])]
    print(
        f"the base's acceleration [m/s²], RMS: true {np.round(rms[0], 3)}; the error of the "
        f"joints-only estimate ({args.window[-1]:.2f} s): from the true joints "
        f"{np.round(rms[1], 3)}, from the measured ones "
        f"{np.round(np.sqrt(np.mean((dga[:, 2] - dga[:, 0]) ** 2, axis=0)), 3)}"
    )
    n = len(next(iter(errs.values())))
    print(f"{n} frames, profile {args.profile}, ground {args.ground:.0f} N/m, noise {args.noise}")
    print("model error per newton, RMS over frames (force rows: N/N, moment rows: m)")
    print("| measurement | " + " | ".join(NAMES) + " |")
    print("|---|" + "---:|" * len(NAMES))
    for k, v in errs.items():
        rms = np.sqrt(np.mean(np.array(v) ** 2, axis=0))
        print(f"| {k} | " + " | ".join(f"{c:.4f}" for c in rms) + " |")


if __name__ == "__main__":
    main()
