"""SimSource on small inline robots (any RobotModel), sensor and toucher maths, the CLI command."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from inline_robot import inline_robot
from unitac.errors import ConfigError, SourceError
from unitac.robots import RobotModel
from unitac.sources.sim import SensorModel, SimSource, TouchSpec, default_gains
from unitac.sources.sim.sensors import SensorInstance, SensorState
from unitac.sources.sim.toucher import ToucherModel, random_plan, script_plan
from unitac.types import SurfacePoint

ARM_XML = """
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="base">
      <body name="l1" pos="0 0 0.1">
        <joint name="j1" axis="0 0 1" range="-3 3"/>
        <inertial pos="0 0 0.1" mass="1.5" diaginertia="0.01 0.01 0.004"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.04"/>
        <body name="l2" pos="0 0 0.2">
          <joint name="j2" axis="0 1 0" range="-2 2" frictionloss="0.1" armature="0.05"/>
          <inertial pos="0.15 0 0" mass="1.0" diaginertia="0.002 0.008 0.008"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.035"/>
          <body name="l3" pos="0.3 0 0">
            <joint name="j3" axis="0 1 0" range="-2 2"/>
            <inertial pos="0.1 0 0" mass="0.5" diaginertia="0.001 0.003 0.003"/>
            <geom type="box" pos="0.1 0 0" size="0.1 0.03 0.03"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

LEG = """
      <body name="{n}_up" pos="{x} {y} 0">
        <joint name="{n}.hx" axis="1 0 0" range="-0.8 0.8"/>
        <joint name="{n}.hy" axis="0 1 0" range="-1.5 2.5"/>
        <inertial pos="0 0 -0.1" mass="1.0" diaginertia="0.005 0.005 0.001"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.03"/>
        <body name="{n}_low" pos="0 0 -0.2">
          <joint name="{n}.kn" axis="0 1 0" range="-2.6 -0.2"/>
          <inertial pos="0 0 -0.1" mass="0.4" diaginertia="0.002 0.002 0.0005"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02"/>
          <geom name="{n}_foot" type="sphere" pos="0 0 -0.2" size="0.03" friction="1 0.02 0.001"/>
        </body>
      </body>"""

QUAD_XML = f"""
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05"/>
    <body name="trunk" pos="0 0 0.4">
      <freejoint/>
      <inertial pos="0 0 0" mass="12" diaginertia="0.1 0.3 0.3"/>
      <geom type="box" size="0.3 0.12 0.06"/>
      {
    "".join(
        LEG.format(n=n, x=x, y=y)
        for n, x, y in (
            ("fl", 0.25, 0.15),
            ("fr", 0.25, -0.15),
            ("hl", -0.25, 0.15),
            ("hr", -0.25, -0.15),
        )
    )
}
    </body>
  </worldbody>
</mujoco>
"""


def _quad(xml: str, name: str) -> RobotModel:
    """A quadruped of QUAD_XML's joints (fl, fr, hl, hr x hx, hy, kn), standing at home."""
    joints = tuple(f"{n}.{j}" for n in ("fl", "fr", "hl", "hr") for j in ("hx", "hy", "kn"))
    return inline_robot(
        xml, name=name, joints=joints, home=(0.0, 0.7, -1.4) * 4, links=("trunk",), base="trunk"
    )


@pytest.fixture(scope="module")
def arm() -> RobotModel:
    return inline_robot(
        ARM_XML,
        name="test_arm",
        joints=("j1", "j2", "j3"),
        home=(0.2, 0.6, -0.9),
        links=("l1", "l2", "l3"),
    )


@pytest.fixture(scope="module")
def quad() -> RobotModel:
    return _quad(QUAD_XML, "test_quad")


def test_generic_arm_static_torque(arm: RobotModel) -> None:
    gains = default_gains(arm)
    assert gains.source.startswith("generic") and np.all(gains.kp > 0)
    sim = SimSource(arm, noise=False, instance=2)
    pt = SurfacePoint("l3", np.array([0.15, 0.0, 0.03]), np.array([0.0, 0.0, 1.0]), "l3")
    f = np.array([1.0, 2.0, -6.0])
    sim.apply_force(pt, f)
    fr = sim.step(150)
    ir = sim.instance_robot
    pred = ir.gravity_torques(fr.q) - ir.point_jacobian("l3", pt.p_link, fr.q).T @ f
    assert np.linalg.norm(fr.tau - pred) / np.linalg.norm(pred) < 1e-3
    # the link-side torque excludes joint friction: with frictionloss on j2 the check still holds
    assert sim.model.dof_frictionloss[arm.dof_adr[1]] > 0


def test_generic_quadruped_stands_on_its_sphere_feet(quad: RobotModel) -> None:
    sim = SimSource(quad, noise=False)
    assert sim.legs is not None and len(sim.legs.links) == 4
    assert sim.rate_hz == 30.0
    fr = sim.step(60)
    weight = sim.instance_robot.total_mass * 9.81
    np.testing.assert_allclose(sim.contact_forces_world(), [0.0, 0.0, weight], atol=0.3)
    _, x0 = sim.base_pose_world()
    ep = sim.record(10.0, target=None, episode_seed=0)
    _, x1 = sim.base_pose_world()
    assert np.linalg.norm(x1 - x0) < 0.005
    assert np.abs(ep.tau - fr.tau).max() < 0.5
    knees = [quad.joint_index(f"{n}.kn") for n in ("fl", "fr", "hl", "hr")]
    assert np.all(np.abs(ep.tau[-1, knees]) > 1.0)  # the knees carry the trunk


def test_floating_robot_without_floor_is_refused() -> None:
    xml = QUAD_XML.replace('<geom name="floor" type="plane" size="0 0 0.05"/>', "")
    with pytest.raises(SourceError, match="no ground plane"):
        SimSource(_quad(xml, "floorless"))


def test_drift_path_is_the_ou_recursion() -> None:
    sm = SensorModel.spot()
    st = SensorState(
        sm,
        SensorInstance.draw(sm, 2, np.random.default_rng(0)),
        session_rng=np.random.default_rng(1),
    )
    t = np.arange(400) / 60.0
    d0 = np.array([0.1, -0.2])
    got = st.drift_path(d0, t, np.random.default_rng(3))
    a = math.exp(-(1 / 60) / sm.tau_drift_time)
    s = sm.tau_drift * math.sqrt(1 - a * a)
    w = np.random.default_rng(3).normal(size=(400, 2))
    cur, ref = d0.copy(), np.empty((400, 2))
    for k in range(400):
        cur = (a if k else 1.0) * cur + (s if k else 0.0) * w[k]
        ref[k] = cur
    np.testing.assert_allclose(got, ref, atol=1e-12)
    # stationary: a long path keeps the standard deviation tau_drift
    long_t = np.arange(0, 200 * sm.tau_drift_time, 5.0)
    path = st.drift_path(np.zeros(2), long_t, np.random.default_rng(4))
    assert abs(path.std() / sm.tau_drift - 1.0) < 0.15


def test_sensor_instance_draws_are_bounded() -> None:
    sm = SensorModel.franka()
    inst = SensorInstance.draw(sm, 2000, np.random.default_rng(0))
    assert np.abs(inst.tau_offset).max() <= 2 * sm.tau_offset_instance + 1e-12
    assert abs(inst.tau_offset.std() / sm.tau_offset_instance - 0.966) < 0.05  # clipped at 2 sigma
    assert np.abs(inst.tau_gain - 1).max() <= 2 * sm.tau_gain_instance + 1e-12
    ideal = sm.ideal()
    assert ideal.noise_level(10.0) == 0.0 and ideal.latency_s == sm.latency_s
    assert sm.noise_level(0.0) > sm.tau_noise


def test_random_plan_ranges() -> None:
    pt = SurfacePoint("l3", np.zeros(3), np.array([0.0, 0.0, 1.0]), "l3")
    tm = ToucherModel()
    for seed in range(20):
        plan = random_plan(pt, 6.0, np.random.default_rng(seed), tm)
        assert plan.strokes and plan.strokes[0].t0 >= tm.start_s[0]
        for a, b in zip(plan.strokes, plan.strokes[1:], strict=False):
            assert b.t0 >= a.t1 + tm.pause_s[0] - 1e-12
        for st in plan.strokes:
            assert tm.force_n[0] <= st.f_peak <= tm.force_n[1]
            assert st.cone_theta <= math.radians(tm.cone_deg) + 1e-12
            assert np.linalg.norm(st.slip_link) <= tm.slip_m + 1e-12
            assert abs(float(np.dot(st.slip_link, pt.normal_link))) < 1e-12  # along the surface
            mid = st.sample(0.5 * (st.t0 + st.t1))
            assert mid is not None and float(mid.force @ pt.normal_link) < 0  # pushes inwards
            assert st.sample(st.t0) is None and st.envelope(st.t0 + 1e-3) < 0.01


def test_script_plan_timeline() -> None:
    a = SurfacePoint("l2", np.array([0.1, 0, 0.035]), np.array([0.0, 0.0, 1.0]), "l2")
    b = SurfacePoint("l2", np.array([0.2, 0, 0.035]), np.array([0.0, 0.0, 1.0]), "l2")
    plan = script_plan(
        [TouchSpec("none", 1.0), TouchSpec("slide", 2.0, path=(a, b), force_n=8.0)], t_start=5.0
    )
    assert plan.sample(5.5) is None
    s0, s1 = plan.sample(6.3), plan.sample(7.7)
    assert s0 is not None and s1 is not None
    assert s0.p_link[0] < 0.13 and s1.p_link[0] > 0.17  # moves along the path
    np.testing.assert_allclose(
        np.linalg.norm(plan.sample(7.0).force), 8.0 * (1 + 0.1 * math.sin(2 * math.pi)), rtol=0.11
    )  # type: ignore[union-attr]


def _cli(argv: list[str]) -> int:
    from unitac.cli import simulate

    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command")
    simulate.register(sub)
    args = p.parse_args(["simulate", *argv])
    return int(args.func(args))


def test_cli_simulate_writes_npz_and_parquet(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "touch.npz"
    assert _cli(["--robot", "fr3", "--duration", "1", "--marker", "3", "--out", str(out)]) == 0
    z = np.load(out)
    assert z["q"].shape == (30, 7) and z["contact"].any()
    meta = json.loads(str(z["metadata"]))
    assert meta["marker_id"] == 3 and meta["kind"] == "sim"
    assert "contact in" in capsys.readouterr().out
    pq_out = tmp_path / "still.parquet"
    assert (
        _cli(["--robot", "fr3", "--duration", "0.5", "--marker", "none", "--out", str(pq_out)]) == 0
    )
    import pyarrow.parquet as pq

    table = pq.read_table(pq_out)
    assert table.num_rows == 15 and "tau.fr3_joint4" in table.column_names
    assert not any(table.column("contact").to_pylist())


def test_cli_simulate_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"must end in \.npz or \.parquet"):
        _cli(["--robot", "fr3", "--out", str(tmp_path / "x.csv")])
    with pytest.raises(ConfigError, match="--marker must be an integer id or 'none'"):
        _cli(["--robot", "fr3", "--marker", "elbow"])


def test_one_kilohertz_stream(arm: RobotModel) -> None:
    sim = SimSource(arm, noise=False, rate_hz=1000.0)
    assert sim.n_sub == 1 and abs(sim.dt - 0.001) < 1e-12
    pt = SurfacePoint("l2", np.array([0.2, 0.0, 0.035]), np.array([0.0, 0.0, 1.0]), "l2")
    ep = sim.record(0.5, target=pt, episode_seed=1)
    assert len(ep) == 500 and np.allclose(np.diff(ep.t), 0.001)
    sim.apply_force(pt, np.array([0.0, 0.0, -5.0]))
    fr = sim.step(1500)
    ir = sim.instance_robot
    pred = ir.gravity_torques(fr.q) - ir.point_jacobian("l2", pt.p_link, fr.q).T @ np.array(
        [0.0, 0.0, -5.0]
    )
    assert np.linalg.norm(fr.tau - pred) / np.linalg.norm(pred) < 1e-3


@pytest.mark.parametrize("name", ["fr3", "spot_arm"])
def test_random_postures_do_not_self_penetrate(name: str) -> None:
    """The simulator switches robot-robot contacts off, so the postures must avoid them."""
    from unitac.robots import load_robot

    robot = load_robot(name)
    m = robot.model
    d = mujoco.MjData(m)
    sim = SimSource(robot, seed=2)
    for k in range(20):
        q, _ = sim.posture(k)
        d.qpos[:] = robot.qpos(q)
        mujoco.mj_forward(m, d)
        depth = min((float(d.contact[i].dist) for i in range(d.ncon)), default=0.0)
        assert depth > -0.005, (k, depth)


def test_quadruped_with_box_feet_stands_on_the_lowest_points() -> None:
    """No sphere feet (meshes or boxes, as many public URDFs have): the feet are the lowest
    points of the childless links' collision geometry, and the robot stands on them."""
    from unitac.sources.sim.postures import MESH_FOOT_RADIUS, detect_legs, feet_base

    xml = QUAD_XML.replace(
        'type="sphere" pos="0 0 -0.2" size="0.03"',
        'type="box" pos="0 0 -0.2" size="0.03 0.03 0.03"',
    )
    robot = _quad(xml, "box_feet")
    m = robot.model
    legs = detect_legs(robot)
    assert len(legs.links) == 4 and legs.radius == MESH_FOOT_RADIUS
    # each foot ball rests on its box's lowest face: centre one radius above the box bottom
    d = mujoco.MjData(m)
    d.qpos[:] = robot.qpos(robot.home)
    mujoco.mj_kinematics(m, d)
    for link, p in zip(legs.links, legs.points, strict=True):
        g = next(
            g
            for g in range(m.ngeom)
            if m.geom_bodyid[g] == robot.body_id(link)
            and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
        )
        corners = (
            d.geom_xpos[g]
            + (
                np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
                * m.geom_size[g]
            )
            @ d.geom_xmat[g].reshape(3, 3).T
        )
        centre_world = d.xmat[robot.body_id(link)].reshape(3, 3) @ p + d.xpos[robot.body_id(link)]
        assert centre_world[2] == pytest.approx(corners[:, 2].min() + MESH_FOOT_RADIUS, abs=1e-9)
    assert feet_base(robot, legs, robot.home).shape == (4, 3)
    sim = SimSource(robot, noise=False)
    sim.step(60)
    weight = sim.instance_robot.total_mass * 9.81
    np.testing.assert_allclose(sim.contact_forces_world()[2], weight, rtol=0.02)
