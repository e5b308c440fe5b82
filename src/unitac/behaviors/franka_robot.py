"""The FR3 pick on a real arm: block calibration (YAML), franky motions, the Franka Hand.

Calibration file (``unitac blocks`` writes it by guiding the hand to each block)::

    format: unitac-blocks
    version: 1
    robot: fr3
    frame: fr3_link0            # the robot base frame
    blocks:
      green:  {p_base: [0.45, 0.20, 0.025], yaw: 0.0}   # TCP at the grasp [m]; hand yaw [rad]
      red:    {p_base: [0.45, 0.00, 0.025], yaw: 0.0}
    gripper: {open_width: 0.08, grasp_width: 0.05, speed: 0.05, force: 20.0, epsilon: 0.01}

Motions go through franky (``franky-control``): each part of the pick between two gripper
actions is one ``JointWaypointMotion`` started with ``Robot.move(motion, asynchronous=True)``,
so the same connection keeps reporting ``Robot.state`` (the touch source reads it) while the
arm moves; ``Robot.poll_motion()`` says when a part is done. The Franka Hand is franky's
``Gripper``: ``move_async(width, speed)`` to open, ``grasp_async(width, speed, force,
epsilon_inner, epsilon_outer)`` to grasp. A grasp that fails (nothing between the fingers)
opens the hand and returns home without lifting: a wrong action is worse than none. A motion
error (a reflex, a collision) raises `FrankaActionError` and stops the run.

Not tried on a robot: tested against fakes that record the franky calls and check each
against franky's own signatures (tests/behaviors/franky_cases.py).
"""

from __future__ import annotations

import importlib
import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import yaml

from ..errors import ConfigError, DependencyError, check_format_header
from ..types import FloatArray
from .actions import FRANKA_ACTIONS, ActionSpec
from .franka import BLOCKS, FrankaActionError, PickScene, pick_trajectory, tcp_pose
from .trajectory import JointTrajectory

log = logging.getLogger("unitac.behaviors.franka_robot")

FORMAT = "unitac-blocks"
VERSION = 1
#: FR3 reach from the base's shoulder axis (datasheet 855 mm), with a margin [m]
REACH_M = 0.85


@dataclass(frozen=True)
class GripperSettings:
    """Franka Hand commands. Widths [m] between the fingers, speed [m/s], force [N];
    epsilon: grasp tolerance either side of grasp_width [m] (libfranka epsilon_inner/outer)."""

    open_width: float = 0.08
    grasp_width: float = 0.05
    speed: float = 0.05
    force: float = 20.0
    epsilon: float = 0.01

    def __post_init__(self) -> None:
        limits = {
            "open_width": (0.0, 0.08),
            "grasp_width": (0.0, 0.08),
            "speed": (0.001, 0.2),
            "force": (1.0, 70.0),
            "epsilon": (0.0, 0.04),
        }
        for name, (lo, hi) in limits.items():
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise ConfigError(f"must be a number in [{lo}, {hi}], got {v!r}", field=name)
        if self.grasp_width >= self.open_width:
            raise ConfigError(
                f"grasp_width {self.grasp_width} must be below open_width {self.open_width}",
                field="gripper.grasp_width",
            )


@dataclass(frozen=True)
class BlockPose:
    """Where the TCP grasps a block: p_base (3,) [m] in the robot base frame; yaw [rad] of the
    hand about the vertical (hand pointing down)."""

    p_base: FloatArray
    yaw: float


@dataclass(frozen=True)
class BlockCalibration:
    """Block poses per colour and the gripper settings; source: the file (or ``<recorded>``)."""

    blocks: Mapping[str, BlockPose]
    gripper: GripperSettings = field(default_factory=GripperSettings)
    source: str = "<memory>"

    def pose(self, colour: str) -> BlockPose:
        if colour not in self.blocks:
            raise FrankaActionError(
                f"{self.source}: no calibrated pose for the {colour} block; "
                f"calibrated: [{', '.join(sorted(self.blocks))}] (record it: unitac blocks)"
            )
        return self.blocks[colour]

    def to_doc(self) -> dict[str, Any]:
        g = self.gripper
        return {
            "format": FORMAT,
            "version": VERSION,
            "robot": _pick_robot(),
            "frame": "fr3_link0",
            "blocks": {
                c: {"p_base": [round(float(x), 5) for x in b.p_base], "yaw": round(b.yaw, 5)}
                for c, b in self.blocks.items()
            },
            "gripper": {
                "open_width": g.open_width,
                "grasp_width": g.grasp_width,
                "speed": g.speed,
                "force": g.force,
                "epsilon": g.epsilon,
            },
        }


def _pick_robot() -> str:
    """The built-in robot the pick scene is for (its profile's executor is ``franka_pick``)."""
    from ..robots.profile import builtin_with_executor

    return builtin_with_executor("franka_pick").name


def _block(src: str, colour: str, doc: Any) -> BlockPose:
    fld = f"blocks.{colour}"
    if not isinstance(doc, dict) or "p_base" not in doc:
        raise ConfigError("must be a mapping with p_base: [x, y, z] [m]", path=src, field=fld)
    p = doc["p_base"]
    ok = isinstance(p, list) and len(p) == 3 and all(isinstance(v, int | float) for v in p)
    if not ok or not all(math.isfinite(float(v)) for v in p):
        raise ConfigError(f"p_base must be 3 numbers [m], got {p!r}", path=src, field=fld)
    arr = np.array(p, dtype=np.float64)
    if float(np.linalg.norm(arr - np.array([0.0, 0.0, 0.333]))) > REACH_M:
        raise ConfigError(
            f"p_base {p} is out of the FR3's reach ({REACH_M} m from the shoulder)",
            path=src,
            field=fld,
        )
    yaw = doc.get("yaw", 0.0)
    if not isinstance(yaw, int | float) or not math.isfinite(yaw):
        raise ConfigError(f"yaw must be a number [rad], got {yaw!r}", path=src, field=fld)
    return BlockPose(arr, float(yaw))


def load_block_calibration(path: str | Path) -> BlockCalibration:
    """Read and check a calibration file; errors name the file and field."""
    src = str(path)
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except OSError as e:
        raise ConfigError(f"cannot read the block calibration ({e.strerror})", path=src) from None
    except UnicodeDecodeError as e:
        raise ConfigError(
            f"not a text file (byte {e.start} is not UTF-8); expected a YAML block calibration",
            path=src,
        ) from None
    except yaml.YAMLError as e:
        raise ConfigError(f"not valid YAML ({e})", path=src) from None
    if not isinstance(doc, dict):
        raise ConfigError("must be a YAML mapping (format, blocks, gripper)", path=src)
    check_format_header(doc, fmt=FORMAT, version=VERSION, source=src)
    robot = _pick_robot()
    if doc.get("robot", robot) != robot:
        raise ConfigError(f"is for robot {doc['robot']!r}, not {robot!r}", path=src, field="robot")
    if doc.get("frame", "fr3_link0") != "fr3_link0":
        raise ConfigError(
            f"frame {doc['frame']!r}: block poses must be in fr3_link0", path=src, field="frame"
        )
    blocks = doc.get("blocks")
    if not isinstance(blocks, dict) or not blocks:
        raise ConfigError("needs at least one block pose", path=src, field="blocks")
    unknown = sorted(set(blocks) - set(BLOCKS))
    if unknown:
        raise ConfigError(
            f"unknown colours {unknown}; valid: [{', '.join(BLOCKS)}]", path=src, field="blocks"
        )
    g = doc.get("gripper", {}) or {}
    if not isinstance(g, dict):
        raise ConfigError("must be a mapping", path=src, field="gripper")
    bad = sorted(set(g) - set(GripperSettings.__dataclass_fields__))
    if bad:
        raise ConfigError(
            f"unknown keys {bad}; valid: [{', '.join(GripperSettings.__dataclass_fields__)}]",
            path=src,
            field="gripper",
        )
    try:
        grip = GripperSettings(**g)
    except ConfigError as e:
        raise ConfigError(str(e), path=src) from None
    poses = {c: _block(src, c, v) for c, v in blocks.items()}
    return BlockCalibration(MappingProxyType(poses), grip, src)


def save_block_calibration(cal: BlockCalibration, path: str | Path) -> None:
    """Write atomically; refuses to replace a file that is not a block calibration."""
    from ..data.writer import atomic_write_bytes

    p = Path(path)
    if p.exists():
        try:
            old = yaml.safe_load(p.read_text())
        except (OSError, yaml.YAMLError):
            old = None
        if not (isinstance(old, dict) and old.get("format") == FORMAT):
            raise ConfigError(
                "exists and is not a block calibration this tool wrote; choose another --out",
                path=str(p),
            )
    atomic_write_bytes(p, yaml.safe_dump(cal.to_doc(), sort_keys=False).encode())


def block_pose_at(scene: PickScene, q: FloatArray) -> BlockPose:
    """The block pose the hand at joint positions q (7,) [rad] grasps: TCP position and yaw
    of the hand's x axis about the vertical (from the model's forward kinematics)."""
    r, p = tcp_pose(scene, np.asarray(q, dtype=np.float64))
    return BlockPose(p, float(math.atan2(r[1, 0], r[0, 0])))


# -- executing on franky ------------------------------------------------------------------------
@dataclass(frozen=True)
class _Step:
    """One step of a pick: an arm motion through keyframe rows, or a gripper command."""

    kind: str  # "arm" | "open" | "grasp"
    rows: tuple[int, ...] = ()
    label: str = ""


def pick_steps(traj: JointTrajectory) -> list[_Step]:
    """Split a pick trajectory at its grasp/release events: open, arm to the grasp, grasp,
    arm (lift, set down), open, arm home. Rows repeated in place (holds) are dropped: the
    gripper command is the hold."""
    steps = [_Step("open", label="open the hand")]
    ev_rows = {int(np.searchsorted(traj.times, te)): name for te, name in traj.events}
    rows: list[int] = []
    for k in range(1, len(traj.times)):
        if not np.allclose(traj.q[k], traj.q[k - 1]):
            rows.append(k)
        name = ev_rows.get(k)
        if name is not None:
            if rows:
                steps.append(_Step("arm", tuple(rows), f"arm to {name}"))
            rows = []
            steps.append(_Step("grasp" if name.startswith("grasp") else "open", label=name))
    if rows:
        steps.append(_Step("arm", tuple(rows), "arm home"))
    return steps


class FrankyPickExecutor:
    """Runs pick-block actions on a real FR3 through franky, step by step without blocking.

    robot: a ``franky.Robot`` (the one the touch source reads ``state`` from); gripper:
    ``franky.Gripper(host)``; calibration: block poses; q_home (7,) [rad]: where each pick
    starts and ends; dynamics: franky relative dynamics factor (0, 1] for every motion (0.1 is
    slow and deliberate). franky: the module building motions (default ``import franky``).
    `busy` advances the pick (call it every frame: the dispatcher and the re-tare do) and is
    True until the arm is home again, so touches are gated while it moves.
    """

    def __init__(
        self,
        scene: PickScene,
        q_home: FloatArray,
        robot: Any,
        gripper: Any,
        calibration: BlockCalibration,
        *,
        dynamics: float = 0.1,
        franky: Any = None,
        echo: Callable[[str], None] | None = None,
    ) -> None:
        if not 0.0 < dynamics <= 1.0:
            raise ConfigError(f"must be in (0, 1], got {dynamics}", field="dynamics")
        if franky is None:
            try:
                franky = importlib.import_module("franky")
            except ImportError:
                raise DependencyError("franky", "franka") from None
        self.scene, self.robot, self.gripper, self.cal = scene, robot, gripper, calibration
        self.q_home = np.asarray(q_home, dtype=np.float64)
        self.dynamics, self.fk, self.echo = dynamics, franky, echo
        self._cache: dict[str, JointTrajectory] = {}
        self._steps: list[_Step] = []
        self._traj: JointTrajectory | None = None
        self._future: Any = None
        self._running = False
        self._current = _Step("open")
        self.log: list[str] = []  # what was done, step by step (and why a pick was cut short)

    def check_at_home(self, *, tol_rad: float = 0.05) -> None:
        """Raise `FrankaActionError` unless the arm stands at q_home (every joint within tol_rad
        [rad]): each pick is planned from and back to it, so starting elsewhere would end
        elsewhere than the arm was left."""
        q = np.asarray(self.robot.state.q, dtype=np.float64).reshape(-1)
        off = np.abs(q - self.q_home)
        if q.shape != self.q_home.shape or float(off.max()) > tol_rad:
            k = int(np.argmax(off)) if q.shape == self.q_home.shape else 0
            raise FrankaActionError(
                f"the FR3 is not at its home posture (joint {k + 1} is {float(off[k]):.2f} rad "
                f"off; home: {np.round(self.q_home, 3).tolist()} rad): move it there (Desk, or "
                "guiding) before starting"
            )

    def plan(self, action: ActionSpec) -> JointTrajectory:
        colour = FRANKA_ACTIONS.validate(action).get_str("colour", "green")
        if colour not in self._cache:
            pose = self.cal.pose(colour)
            self._cache[colour] = pick_trajectory(
                self.scene, colour, self.q_home, p_block=pose.p_base, yaw=pose.yaw
            )
        return self._cache[colour]

    def start(self, action: ActionSpec, t: float) -> float:
        """Start the pick; returns its planned duration [s] (gripper time not counted)."""
        del t
        if self._running:
            raise FrankaActionError("internal: a pick is already running")
        traj = self.plan(action)
        self._traj, self._steps, self._running = traj, pick_steps(traj), True
        self._say(f"FR3 {action}: {len(self._steps)} steps, {traj.duration_s:.1f} s of motion")
        self._next()
        return traj.duration_s

    def busy(self, t: float) -> bool:
        """Advance the pick; True while it runs. t [s] is ignored (the robot says when done)."""
        del t
        if not self._running:
            return False
        try:
            if self._future is not None:
                if not self._future.wait(0.0):
                    return True
                ok = bool(self._future.get())
                self._future = None
                if not ok and self._current.kind == "grasp":
                    self._abort_grasp()
            elif self.robot.poll_motion():
                return True
        except FrankaActionError:
            raise
        except Exception as e:  # franky's ControlException / CommandException / NetworkException
            self._running = False
            self._steps = []
            raise FrankaActionError(
                f"FR3 stopped during '{self._current.label}': {type(e).__name__}: {e} "
                "(clear the error in Desk or with franky's recover_from_errors, then restart)"
            ) from e
        self._next()
        return self._running

    def close(self) -> None:
        """Stop a pick in progress (``Robot.stop()``; the gripper keeps what it holds)."""
        if self._running:
            self._running = False
            self._steps = []
            self._say("stopping the FR3 mid-pick")
            self.robot.stop()

    def _abort_grasp(self) -> None:
        # nothing between the fingers: drop the lift, open, go home through the approach pose
        self._say(f"grasp failed at width {self._gripper_width()}: opening and going home")
        while self._steps and self._steps[0].kind != "open":
            self._steps.pop(0)

    def _gripper_width(self) -> str:
        w = getattr(self.gripper, "width", None)
        return f"{float(w):.3f} m" if isinstance(w, int | float) else "unknown"

    def _next(self) -> None:
        if not self._steps:
            self._running = False
            self._say("FR3 pick done")
            return
        self._current = step = self._steps.pop(0)
        g = self.cal.gripper
        self._say(step.label)
        if step.kind == "open":
            self._future = self.gripper.move_async(g.open_width, g.speed)
        elif step.kind == "grasp":
            self._future = self.gripper.grasp_async(
                g.grasp_width, g.speed, g.force, g.epsilon, g.epsilon
            )
        else:
            self.robot.move(self._motion(step.rows), asynchronous=True)

    def _motion(self, rows: tuple[int, ...]) -> Any:
        """A ``JointWaypointMotion`` through the trajectory rows; each waypoint takes at least
        its planned time (franky otherwise goes as fast as the dynamics factor allows)."""
        fk, traj = self.fk, self._traj
        assert traj is not None  # set by start()
        waypoints = []
        for k in rows:
            ms = round(1000.0 * float(traj.times[k] - traj.times[k - 1]))
            waypoints.append(
                fk.JointWaypoint(
                    fk.JointState(np.asarray(traj.q[k], dtype=np.float64)),
                    minimum_time=fk.Duration(ms),
                )
            )
        return fk.JointWaypointMotion(
            waypoints, relative_dynamics_factor=fk.RelativeDynamicsFactor(self.dynamics)
        )

    def _say(self, text: str) -> None:
        self.log.append(text)
        log.info("%s", text)
        if self.echo is not None:
            self.echo(text)


def open_franka_pick(
    hostname: str,
    robot: Any,
    blocks: str | Path,
    *,
    realtime: str = "enforce",
    dynamics: float = 0.1,
    echo: Callable[[str], None] | None = None,
) -> tuple[Any, FrankyPickExecutor]:
    """Connect to the FR3 at `hostname` with franky, once: returns (the touch source reading
    ``Robot.state``, the pick executor moving the same ``Robot``), after loading the block
    calibration `blocks` and connecting the Franka Hand (``franky.Gripper``)."""
    from ..sources.franka import FrankaSource
    from .franka import build_pick_scene

    cal = load_block_calibration(blocks)
    source = FrankaSource(robot, hostname=hostname, backend="franky", realtime=realtime)
    fk = importlib.import_module("franky")
    try:
        gripper = fk.Gripper(hostname)
    except Exception as e:  # franky.NetworkException / IncompatibleVersionException
        source.close()
        raise FrankaActionError(f"cannot connect to the Franka Hand at {hostname!r}: {e}") from e
    ex = FrankyPickExecutor(
        build_pick_scene(robot),
        robot.home,
        source.handle,
        gripper,
        cal,
        dynamics=dynamics,
        franky=fk,
        echo=echo,
    )
    try:
        ex.check_at_home()
    except FrankaActionError:
        source.close()
        raise
    return source, ex


def record_blocks(
    read_q: Callable[[], FloatArray],
    scene: PickScene,
    colours: list[str],
    *,
    ask: Callable[[str], str] | None = None,
    gripper: GripperSettings | None = None,
) -> BlockCalibration:
    """Guide-and-record: for each colour, ask the user to guide the hand onto the block (grasp
    pose, fingers around it), then read the joint positions (read_q: (7,) [rad]) and keep the
    TCP pose from the model's kinematics. ask: the prompt (default `input`). Returns the
    calibration (not yet saved)."""
    unknown = [c for c in colours if c not in BLOCKS]
    if unknown:
        raise ConfigError(f"unknown colours {unknown}; valid: [{', '.join(BLOCKS)}]")
    poses: dict[str, BlockPose] = {}
    prompt = ask if ask is not None else input
    for c in colours:
        prompt(
            f"guide the hand onto the {c} block (fingers around it, pointing down), "
            "let go, then press Enter "
        )
        poses[c] = block_pose_at(scene, read_q())
    return BlockCalibration(MappingProxyType(poses), gripper or GripperSettings(), "<recorded>")


def mean_q(frames: Any, n: int = 30) -> FloatArray:
    """Mean joint positions (7,) [rad] of the next n frames of a source's frame iterator."""
    qs = [next(frames).q for _ in range(n)]
    out: FloatArray = np.mean(np.array(qs), axis=0)
    return out
