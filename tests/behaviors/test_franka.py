"""FR3 pick scene: MjSpec composition, TCP inverse kinematics, and a simulated pick."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from unitac.behaviors.actions import ActionSpec
from unitac.behaviors.franka import (
    BLOCK_HALF,
    BLOCKS,
    FrankaActionError,
    FrankaPickExecutor,
    PickScene,
    pick_trajectory,
    set_grasp,
    solve_tcp_ik,
    tcp_pose,
)
from unitac.errors import ConfigError
from unitac.robots.model import RobotModel

KP = np.array((600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0))
KD = np.array((50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0))


def test_scene_adds_table_blocks_and_inactive_welds(fr3: RobotModel, scene: PickScene) -> None:
    m = scene.model
    assert m.nq == fr3.model.nq + 3 * 7  # three blocks: 3 slides + a ball each
    assert not scene.robot.floating_base  # still a fixed-base robot for the simulator
    assert m.neq == 3 and not np.any(m.eq_active0)
    assert scene.robot.joint_names == fr3.joint_names
    for c in BLOCKS:
        assert np.allclose(m.body_ipos[scene.block_body[c]], 0.0)  # centre of mass at the centre
    # same kinematics as the robot alone
    q = fr3.home + 0.1
    r0, p0 = fr3.link_pose("fr3_hand", q)
    r1, p1 = scene.robot.link_pose("fr3_hand", q)
    assert np.allclose(p0, p1) and np.allclose(r0, r1)


def test_blocks_rest_on_the_table(scene: PickScene, fr3: RobotModel) -> None:
    d = mujoco.MjData(scene.model)
    d.qpos[scene.robot.qpos_adr] = fr3.home
    for _ in range(500):
        d.qpos[scene.robot.qpos_adr] = fr3.home
        d.qvel[scene.robot.dof_adr] = 0.0
        mujoco.mj_step(scene.model, d)
    for c in BLOCKS:
        assert np.allclose(d.xpos[scene.block_body[c]], scene.block_home(c), atol=2e-3)


def test_tcp_ik_reaches_the_target_pointing_down(scene: PickScene, fr3: RobotModel) -> None:
    r_home, _ = tcp_pose(scene, fr3.home)
    target = np.array([0.5, -0.1, 0.1])
    q = solve_tcp_ik(scene, target, r_home, fr3.home)
    r, p = tcp_pose(scene, q)
    assert np.linalg.norm(p - target) < 2e-4
    assert np.allclose(r, r_home, atol=2e-3)
    lim = fr3.joint_limits
    assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])
    with pytest.raises(
        FrankaActionError,
        match=r"no joint solution puts the TCP at \[2.0, 0.0, 0.5\] m \(still .* mm off\)",
    ):
        solve_tcp_ik(scene, np.array([2.0, 0.0, 0.5]), r_home, fr3.home, iters=50)


def _simulate(scene: PickScene, fr3: RobotModel, colour: str) -> tuple[float, np.ndarray, float]:
    """Play the pick with a joint impedance controller (libfranka example gains, gravity
    compensation of the target) and the grasp events; returns (highest block z, final block
    position, final joint error)."""
    m = scene.model
    d = mujoco.MjData(m)
    d.qpos[scene.robot.qpos_adr] = fr3.home
    mujoco.mj_forward(m, d)
    traj = pick_trajectory(scene, colour, fr3.home)
    events = list(traj.events)
    t, top = 0.0, 0.0
    b = scene.block_body[colour]
    while t < traj.duration_s + 0.5:
        qd = traj.at(t)
        q, v = d.qpos[scene.robot.qpos_adr], d.qvel[scene.robot.dof_adr]
        d.qfrc_applied[scene.robot.dof_adr] = (
            KP * (qd - q) - KD * v + scene.robot.gravity_torques(qd)
        )
        while events and t >= events[0][0]:
            kind, c = events.pop(0)[1].split(":")
            set_grasp(scene, m, d, c, kind == "grasp")
        mujoco.mj_step(m, d)
        t += m.opt.timestep
        top = max(top, float(d.xpos[b][2]))
    err = float(np.abs(d.qpos[scene.robot.qpos_adr] - fr3.home).max())
    for c in BLOCKS:
        set_grasp(scene, m, d, c, False)
    return top, d.xpos[b].copy(), err


@pytest.mark.parametrize("colour", ["green", "yellow"])
def test_the_arm_picks_lifts_and_sets_the_block_back(
    scene: PickScene, fr3: RobotModel, colour: str
) -> None:
    top, final, err = _simulate(scene, fr3, colour)
    assert top > BLOCK_HALF + 0.15  # lifted by more than 15 cm
    assert np.linalg.norm(final - scene.block_home(colour)) < 0.01  # back where it was
    assert err < 0.05  # and the arm is home again


def test_executor_dry_run_and_send(scene: PickScene, fr3: RobotModel) -> None:
    lines: list[str] = []
    ex = FrankaPickExecutor(scene, fr3.home, dry_run=True, echo=lines.append)
    d = ex.start(ActionSpec("pick_block", {"colour": "red"}), t=1.0)
    assert d == pytest.approx(8.4)
    assert ex.busy(5.0) and not ex.busy(9.5) and not ex.busy(0.5)
    assert lines[0].startswith("[dry-run] FR3 pick_block(colour=red): 10 keyframes over 8.4 s")
    assert "grasp:red" in lines[0] and "release:red" in lines[0]
    sent: list[tuple[float, float]] = []
    ex2 = FrankaPickExecutor(scene, fr3.home, send=lambda tr, t: sent.append((tr.duration_s, t)))
    ex2.start(ActionSpec("pick_block", {"colour": "green"}), t=2.0)
    assert sent == [(pytest.approx(8.4), 2.0)]
    with pytest.raises(
        FrankaActionError,
        match=r"no FR3 motion interface given: run in the simulator \(--source sim\) or use",
    ):
        FrankaPickExecutor(scene, fr3.home)
    with pytest.raises(ConfigError, match=r"colour='blue' is not valid for action 'pick_block'"):
        ex.start(ActionSpec("pick_block", {"colour": "blue"}), t=0.0)
