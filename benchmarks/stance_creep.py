"""How the simulated Spot's stance settles after an action, untouched, and what a re-tare after
it is worth: main's (`TouchSensor.retare`: a 0.5 s window kept once its halves agree) against
the settled one (`TouchSensor.retare_settled`: a 1 s window, up to 8 s), both started 0.6 s
after the action as the scenario's `Retare` starts them.

    .venv/bin/python benchmarks/stance_creep.py [--actions sidepass play_bow ...]
        [--runs 3:0 4:1] [--hold 40]

Per action and run (seed:instance): the legs' torque offset from the rest 35-40 s after the
action (max |.| over the 12 leg joints [Nm]) at 1, 2, 3, 10 and 30 s after it, and the creep
between 2-3 s and 30-31 s split into the part a touch wrench could explain and the stance's
internal forces (`unitac.models.leg_wrench.wrench_map`, at the posture 2 s after: norm over
the leg joints [Nm]); then each re-tare's offset from the rest 5-6, 8-9 and 11-12 s after it
started, and when it was in [s]. The detector's noise is the demo bundle's, written out.
"""

from __future__ import annotations

import argparse

import numpy as np

from unitac.behaviors.actions import ActionSpec
from unitac.behaviors.scenario import spot_executor
from unitac.models.leg_wrench import find_feet, wrench_map
from unitac.robots import load_robot
from unitac.runtime.estimator import TouchSensor
from unitac.runtime.network import Detector, Head, NetworkSpec
from unitac.sources.sim.source import SimSource

#: the demo Spot bundle's rest noise per joint [Nm] (12 leg joints, 7 arm joints)
SIGMA = np.array(
    [0.36, 0.41, 0.46, 0.35, 0.40, 0.48, 0.28, 0.26, 0.45, 0.28, 0.26, 0.44] + [0.15] * 7
)


def _sensor(n: int) -> TouchSensor:
    spec = NetworkSpec(
        n_joints=n,
        features=("tau_minus_tare",),
        in_scale=np.ones(n),
        in_offset=np.zeros(n),
        trunk=(),
        heads=(Head("point", np.zeros((3, n), np.float32), np.zeros(3, np.float32)),),
        detector=Detector(sigma=SIGMA[:n], threshold=1.55, slope=6.0),
    )
    return TouchSensor(spec, joint_names=[f"j{i}" for i in range(n)])


def one(action: str, seed: int, instance: int, hold_s: float) -> str:
    robot = load_robot("spot_arm")
    sim = SimSource(robot, seed=seed, instance=instance)
    ex = spot_executor(sim, robot)
    main, settled = _sensor(robot.n), _sensor(robot.n)
    t_in: dict[str, float] = {}
    rows: list[tuple[float, np.ndarray, np.ndarray]] = []

    def run(seconds: float) -> None:
        t_end = sim.data.time + seconds
        while sim.data.time < t_end:
            ex.update(sim.data.time)
            f = sim.step()
            rows.append((f.t, f.tau, f.q))
            for name, s in (("main", main), ("settled", settled)):
                s.update(f)
                if name not in t_in and not s.taring:
                    t_in[name] = f.t

    run(3.0)
    ex.start(ActionSpec(action), sim.data.time)
    while ex.busy(sim.data.time):
        run(0.05)
    t_end = sim.data.time
    run(0.6)
    t_re = sim.data.time
    main.retare()
    settled.retare_settled()
    t_in.clear()
    run(hold_s)
    t = np.array([r[0] for r in rows])
    tau = np.array([r[1] for r in rows])
    q = np.array([r[2] for r in rows])

    def mean(a: np.ndarray, t0: float, t1: float) -> np.ndarray:
        return np.asarray(a[(t >= t0) & (t < t1)].mean(axis=0))

    rest = mean(tau, t_end + hold_s - 5.0, t_end + hold_s)
    off = [
        np.abs(mean(tau, t_end + x, t_end + x + 0.5) - rest)[:12].max() for x in (1, 2, 3, 10, 30)
    ]
    feet = find_feet(robot)
    legs = sorted({i for leg in feet.joints for i in leg})
    lmap, _ = wrench_map(robot, feet, mean(q, t_end + 2, t_end + 3))
    ll = lmap[:, legs]
    d = (mean(tau, t_end + 30, t_end + 31) - mean(tau, t_end + 2, t_end + 3))[legs]
    seen = np.linalg.pinv(ll) @ ll @ d
    re = []
    for name, s in (("main", main), ("settled", settled)):
        assert s.tare is not None
        e = [np.abs(s.tare - mean(tau, t_re + x, t_re + x + 1.0))[:12].max() for x in (5, 8, 11)]
        re.append(f"{name} in {t_in[name] - t_re:.1f} s: " + " / ".join(f"{v:.2f}" for v in e))
    return (
        f"| {action} | {seed}:{instance} | "
        + " / ".join(f"{v:.2f}" for v in off)
        + f" | {np.linalg.norm(d):.2f} = {np.linalg.norm(seen):.2f} wrench + "
        f"{np.linalg.norm(d - seen):.2f} internal | " + " | ".join(re) + " |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--actions",
        nargs="+",
        default=["sidepass", "turn_on_forehand", "lift_leg", "sit", "play_bow", "wiggle"],
    )
    ap.add_argument("--runs", nargs="+", default=["3:0", "4:1"], help="seed:instance")
    ap.add_argument("--hold", type=float, default=40.0, help="untouched after the action [s]")
    args = ap.parse_args()
    print(
        "| action | seed:inst | legs off the rest at 1/2/3/10/30 s [Nm] | creep 2 s -> 30 s, "
        "norm [Nm] | re-tare off the rest 5/8/11 s after [Nm] (main) | (settled) |"
    )
    print("|---|---|---|---|---|---|")
    for action in args.actions:
        for r in args.runs:
            seed, inst = (int(x) for x in r.split(":"))
            print(one(action, seed, inst, args.hold), flush=True)


if __name__ == "__main__":
    main()
