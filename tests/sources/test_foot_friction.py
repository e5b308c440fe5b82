"""The built-in Spot's feet: a torsional friction a rubber ball foot has, and a yaw moment the
legs' wrench sees (session 18 H1; benchmarks/foot_friction.py measures it over many pushes)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from unitac.models.leg_wrench import StandingStatics, find_feet
from unitac.robots import RobotModel
from unitac.sources.sim import SimSource
from unitac.sources.sim.instances import InstanceModel
from unitac.types import SurfacePoint

#: from the session-18 measurement (benchmarks/foot_friction.py, 16 side pushes of 5-25 N, the
#: press mean over 1 s): 0.93-1.06 of the true yaw moment at 0.005 m, -0.06 to 1.94 at the old
#: 0.02 m; this test's three pushes: 0.92-0.96 and 0.35-1.23
YAW_TOLERANCE = 0.15


def _foot_geoms(m: mujoco.MjModel, robot: RobotModel) -> list[int]:
    """The feet's spheres (the foot links also carry the lower legs' capsules)."""
    feet = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, lk) for lk in find_feet(robot).links}
    sphere = int(mujoco.mjtGeom.mjGEOM_SPHERE)
    return [
        g for g in range(m.ngeom) if int(m.geom_bodyid[g]) in feet and int(m.geom_type[g]) == sphere
    ]


def hertz_torsion(load_n: float, radius_m: float, e_pa: float, *, poisson: float = 0.5) -> float:
    """Torsional friction coefficient [m] at μ 1 of an elastic ball (Young's modulus `e_pa`
    [Pa]) pressed on a rigid plane: (3π/16) a, a = (3 F R / (4 E*))^(1/3) the Hertz radius."""
    e_star = e_pa / (1.0 - poisson**2)
    a = float((3.0 * load_n * radius_m / (4.0 * e_star)) ** (1.0 / 3.0))
    return 3.0 * math.pi / 16.0 * a


def test_hertz_torsional_moment_is_three_pi_sixteenths() -> None:
    # the Hertz pressure p0 sqrt(1 - r²/a²) integrated: moment ∫ r p dA over load ∫ p dA
    a = 0.008
    r = np.linspace(0.0, a, 200_001)
    p = np.sqrt(np.clip(1.0 - (r / a) ** 2, 0.0, None))
    moment = np.trapezoid(r * p * 2 * np.pi * r, r)
    load = np.trapezoid(p * 2 * np.pi * r, r)
    assert moment / load == pytest.approx(3 * np.pi / 16 * a, rel=1e-4)


def test_feet_torsion_is_a_rubber_balls(spot: RobotModel) -> None:
    m = spot.model
    geoms = _foot_geoms(m, spot)
    assert len(geoms) == 4
    load = spot.total_mass * 9.81 / 4
    lo = hertz_torsion(load, float(m.geom_size[geoms[0], 0]), 10e6)
    hi = hertz_torsion(load, float(m.geom_size[geoms[0], 0]), 2e6)
    assert 0.0035 < lo < hi < 0.007  # rubber of 2-10 MPa under 138 N
    for g in geoms:
        assert int(m.geom_condim[g]) == 6 and int(m.geom_priority[g]) == 1
        assert lo <= float(m.geom_friction[g, 1]) <= hi
    assert not lo <= 0.02 <= hi  # the pre-session-18 value is not


def _side_pushes(spot: RobotModel) -> list[tuple[SurfacePoint, np.ndarray]]:
    """Three side pushes of 15 N into the body: left front, left rear, right front."""
    c = np.array(spot.spec.extra["body_box"]["center"])  # type: ignore[index]
    h = np.array(spot.spec.extra["body_box"]["half_extents"])  # type: ignore[index]
    out = []
    for x, side in ((0.25, 1.0), (-0.25, 1.0), (0.25, -1.0)):
        n = np.array([0.0, side, 0.0])
        p = c + np.array([x, side * h[1], 0.0])
        out.append((SurfacePoint("body", p, n, "left" if side > 0 else "right"), -15.0 * n))
    return out


def _yaw_shares(spot: RobotModel, torsion: float | None) -> list[float]:
    """Measured over true yaw moment of each planted side push, the legs' wrench from the press
    mean of q and τ over the 1 s the push is held (ideal sensors, nominal masses)."""
    sim = SimSource(
        spot,
        noise=False,
        seed=0,
        instance=0,
        instance_model=InstanceModel(mass_rel=0.0, com_shift_m=0.0),
    )
    if torsion is not None:
        sim.model.geom_friction[_foot_geoms(sim.model, spot), 1] = torsion
    st = StandingStatics(spot, find_feet(spot), ground_stiffness=3e4)
    rate = round(sim.rate_hz)
    sim.set_configuration(-1)
    out = []
    for sp, f in _side_pushes(spot):
        rest = [sim.step(1) for _ in range(rate)][-rate // 2 :]
        s0 = st.measure(np.mean([r.q for r in rest], 0), np.mean([r.tau for r in rest], 0))
        sim.apply_force(sp, f)
        press = [sim.step(1) for _ in range(rate)]
        truth = sim.last_truth
        assert truth.p_base is not None and truth.f_base is not None
        z = st.measure(np.mean([r.q for r in press], 0), np.mean([r.tau for r in press], 0)) - s0
        out.append(float(z[5] / np.cross(truth.p_base, truth.f_base)[2]))
        sim.apply_force(None)
    return out


def test_legs_see_the_yaw_moment_of_a_planted_side_push(spot: RobotModel) -> None:
    shares = _yaw_shares(spot, None)
    assert all(abs(s - 1.0) < YAW_TOLERANCE for s in shares), shares
    # the old feet (0.02 m) hid a history-dependent part of it
    old = _yaw_shares(spot, 0.02)
    assert max(abs(s - 1.0) for s in old) > YAW_TOLERANCE, old
