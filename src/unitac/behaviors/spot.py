"""Spot actions as Choreography sequences, for the real robot (bosdyn-choreography-client).

`build_sequence` turns an `ActionSpec` of `SPOT_ACTIONS` into a
``bosdyn.api.spot.choreography_sequence_pb2.ChoreographySequence``; `SpotChoreographyExecutor`
uploads and executes it (``ChoreographyClient.upload_choreography`` then
``execute_choreography``) after checking that the robot is not e-stopped, is powered on and that
this client holds the body lease; with ``dry_run=True`` it only logs what it would send.

Moves used (Choreographer move names; time in slices, 400 slices per minute = 0.15 s a slice):

============================  ====================================================================
turn_on_forehand              ``turn_2step`` (``turn_params``): yaw, with the body moved so the
                              front end stays put (a turn about the shoulders)
turn_on_haunches              ``turn_2step`` likewise about the hips (the hind end stays put)
shift_on_forehand / _haunches ``body_hold`` translated forward / back, held, returned
sidepass                      ``pace_2step`` with a lateral motion (body kept aligned)
lift_leg                      ``body_hold`` leaning away from the leg + ``step`` of that leg
                              through a raised swing waypoint
lie_down                      ``sit`` (Spot's sit lowers the whole body) then ``stand_up``
sit                           ``body_hold`` pitched nose-up with the hindquarters lowered
wiggle                        ``sway`` (horizontal + roll), two beats a cycle
play_bow                      ``body_hold`` pitched nose-down, ``sway``; ``gripper`` open/close
============================  ====================================================================

The step offsets are relative to the nominal stance (Choreographer's convention); stepping moves
are less robust than body moves: try each sequence on a robot with plenty of space first.

The executor checks the robot is licensed for Choreography (``LicenseClient.
get_feature_enabled``), schedules each dance `START_DELAY_S` ahead (the SDK's
upload_choreographed_sequence example: local time + 5 s, converted to the robot's clock by the
client through time sync, which must be established), and turns every bosdyn error into a
one-line `SpotActionError`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

from ..errors import DependencyError, UniTacError
from ..sources.spot import bosdyn_error_line
from .actions import SPOT_ACTIONS, ActionSpec

log = logging.getLogger("unitac.behaviors.spot")

#: Choreographer's default tempo: 100 beats per minute, 4 slices a beat
SLICES_PER_MINUTE = 400.0
#: how far ahead a dance is scheduled [s]: the SDK example's margin (upload_choreographed_
#: sequence: ``client_start_time = time.time() + 5.0``), room for the upload to settle and for
#: the robot to walk to the dance's start pose
START_DELAY_S = 5.0
#: half the distance between Spot's shoulder and hip axes [m] (the turn pivot's offset)
HALF_BODY_M = 0.3


class SpotActionError(UniTacError):
    """Spot cannot run an action: e-stop, power, lease, or the robot refused the sequence."""


def _pb() -> tuple[Any, Any]:
    try:
        from bosdyn.api.spot import choreography_params_pb2, choreography_sequence_pb2
    except ImportError as e:  # pragma: no cover - the spot extra is installed in CI
        raise DependencyError("bosdyn.api.spot", "spot") from e
    return choreography_sequence_pb2, choreography_params_pb2


class _Timeline:
    """Moves on Choreography tracks (legs, body, arm, gripper): one move at a time per track."""

    def __init__(self, seq_pb: Any) -> None:
        self.pb = seq_pb
        self.moves: list[Any] = []
        self.end: dict[str, int] = {}

    def add(self, track: str, move_type: str, slices: int, *, start: int | None = None) -> Any:
        s = self.end.get(track, 0) if start is None else start
        if s < self.end.get(track, 0):
            raise UniTacError(f"internal: move {move_type!r} overlaps the {track} track")
        mv = self.pb.MoveParams(type=move_type, start_slice=s, requested_slices=slices)
        self.moves.append(mv)
        self.end[track] = s + slices
        return mv

    @property
    def length(self) -> int:
        return max(self.end.values(), default=0)


def _leg_enum(cp: Any, leg: str) -> int:
    return int(
        {
            "fl": cp.LEG_FRONT_LEFT,
            "fr": cp.LEG_FRONT_RIGHT,
            "hl": cp.LEG_HIND_LEFT,
            "hr": cp.LEG_HIND_RIGHT,
            "none": cp.LEG_NO_LEG,
        }[leg]
    )


def turn_motion(yaw: float, *, about_front: bool) -> tuple[float, float]:
    """Body-frame displacement (x, y) [m] of the body centre for a turn by `yaw` [rad] (> 0 to
    the left) about a point `HALF_BODY_M` ahead of (about_front) or behind the centre."""
    d = HALF_BODY_M if about_front else -HALF_BODY_M
    return d * (1.0 - math.cos(yaw)), -d * math.sin(yaw)


def _turn(tl: _Timeline, yaw: float, *, about_front: bool) -> None:
    # turn_2step: "take two steps to turn in place", 2 beats (8 slices); it takes TurnParams
    # (the MoveParams field turn_params), yaw and motion relative to where the move starts.
    mv = tl.add("legs", "turn_2step", 8)
    p = mv.turn_params
    dx, dy = turn_motion(yaw, about_front=about_front)
    p.yaw.value = yaw
    p.yaw_is_absolute.value = False
    p.motion.x.value, p.motion.y.value = dx, dy
    p.motion_is_absolute.value = False
    p.absolute.value = False


def _body_hold(
    tl: _Timeline,
    *,
    slices: int,
    x: float = 0.0,
    y: float = 0.0,
    z: float = 0.0,
    roll: float = 0.0,
    pitch: float = 0.0,
    yaw: float = 0.0,
    entry: float = 4.0,
    exit_: float = 4.0,
    start: int | None = None,
) -> Any:
    mv = tl.add("body", "body_hold", slices, start=start)
    p = mv.body_hold_params
    p.translation.x.value, p.translation.y.value, p.translation.z.value = x, y, z
    p.rotation.roll.value, p.rotation.pitch.value, p.rotation.yaw.value = roll, pitch, yaw
    p.entry_slices.value = entry
    p.exit_slices.value = exit_
    return mv


def build_sequence(
    action: ActionSpec, *, name: str | None = None, slices_per_minute: float = SLICES_PER_MINUTE
) -> Any:
    """The Choreography sequence of a Spot action (``ChoreographySequence`` message).

    action: an action of `SPOT_ACTIONS` (parameters are validated, defaults filled in);
    name: sequence name on the robot (default ``unitac_<action>``).
    Body frame conventions: x forward, y left, z up [m]; pitch > 0 is nose down [rad].
    """
    cs, cp = _pb()
    spec = SPOT_ACTIONS.validate(action)
    if not 60.0 <= slices_per_minute <= 1200.0:
        raise UniTacError(f"slices_per_minute={slices_per_minute} is outside [60, 1200]")
    tl = _Timeline(cs)
    a = spec.name
    sign = 1.0 if spec.get_str("direction", "left") == "left" else -1.0
    if a in ("turn_on_forehand", "turn_on_haunches"):
        _turn(tl, spec.get_float("yaw", 0.35) * sign, about_front=a == "turn_on_forehand")
    elif a in ("shift_on_forehand", "shift_on_haunches"):
        dx = spec.get_float("distance", 0.08) * (1.0 if a == "shift_on_forehand" else -1.0)
        _body_hold(tl, slices=16, x=dx)
    elif a == "sidepass":
        mv = tl.add("legs", "pace_2step", 8)
        p = mv.pace_2step_params
        p.motion_is_absolute.value = False
        p.motion.x.value = 0.0
        p.motion.y.value = spec.get_float("distance", 0.2) * sign
        p.yaw.value = 0.0
    elif a == "lift_leg":
        leg = spec.get_str("leg", "fl")
        h = spec.get_float("height", 0.12)
        # Lean away from the leg first so the other three carry the weight.
        lean_x = -0.05 if leg[0] == "f" else 0.05
        lean_y = -0.04 if leg[1] == "l" else 0.04
        _body_hold(tl, slices=16, x=lean_x, y=lean_y, entry=4.0, exit_=4.0)
        mv = tl.add("legs", "step", 8, start=4)
        p = mv.step_params
        p.foot = _leg_enum(cp, leg)
        p.second_foot = _leg_enum(cp, "none")
        p.swing_height.value = h
        p.swing_waypoint.x.value = 0.0
        p.swing_waypoint.y.value = 0.0
        p.swing_waypoint.z.value = h
        p.waypoint_dwell.value = 0.6
    elif a == "lie_down":
        tl.add("legs", "sit", 20)  # >= 3 s at 400 slices/min
        tl.add("legs", "stand_up", 14)  # >= 2 s
    elif a == "sit":
        _body_hold(tl, slices=20, x=-0.05, z=-0.1, pitch=-0.3, entry=6.0, exit_=6.0)
    elif a == "wiggle":
        cycles = round(spec.get_float("cycles", 2.0))
        mv = tl.add("body", "sway", 8 * cycles)
        p = mv.sway_params
        p.horizontal.value = 0.08
        p.vertical.value = 0.0
        p.roll.value = 0.1
        p.pivot = cp.PIVOT_CENTER
        p.style = cp.SwayParams.SWAY_STYLE_STANDARD
    elif a == "play_bow":
        _body_hold(tl, slices=12, x=-0.03, z=-0.06, pitch=0.3, entry=4.0, exit_=0.0)
        mv = tl.add("body", "sway", 8)
        p = mv.sway_params
        p.horizontal.value = 0.05
        p.roll.value = 0.08
        p.pivot = cp.PIVOT_FRONT
        p.style = cp.SwayParams.SWAY_STYLE_STANDARD
        tl.add("body", "body_hold", 4)  # back to the nominal pose (all zero, 4 slices)
        g_open = tl.add("gripper", "gripper", 8, start=4)
        g_open.gripper_params.angle.value = -1.0  # f1x opens towards -1.57 rad
        g_open.gripper_params.speed.value = 2.0
        g_close = tl.add("gripper", "gripper", 8)
        g_close.gripper_params.angle.value = 0.0
        g_close.gripper_params.speed.value = 2.0
    else:  # pragma: no cover - validate() refuses unknown names
        raise UniTacError(f"no sequence for action {a!r}")
    seq = cs.ChoreographySequence(name=name or f"unitac_{a}", slices_per_minute=slices_per_minute)
    seq.moves.extend(tl.moves)
    return seq


def sequence_duration_s(seq: Any) -> float:
    """Length of a sequence [s]: its last slice, at its tempo."""
    end = max((m.start_slice + m.requested_slices for m in seq.moves), default=0)
    return float(end) * 60.0 / float(seq.slices_per_minute)


def describe_sequence(seq: Any) -> str:
    """One line per move: ``start+slices type key=value ...`` (for logs and --dry-run)."""
    lines = [
        f"sequence {seq.name!r} at {seq.slices_per_minute:g} slices/min, "
        f"{sequence_duration_s(seq):.2f} s"
    ]
    for m in seq.moves:
        fields = [
            f"{fd.name}={_short(v)}" for fd, v in m.ListFields() if fd.name.endswith("_params")
        ]
        lines.append(
            f"  slice {m.start_slice:3d}+{m.requested_slices:<3d} {m.type:<11} {' '.join(fields)}"
        )
    return "\n".join(lines)


def _short(v: Any) -> str:
    desc = getattr(v, "DESCRIPTOR", None)
    if desc is not None and desc.full_name.startswith("google.protobuf.") and hasattr(v, "value"):
        return _short(v.value)  # DoubleValue / BoolValue / Int32Value wrappers
    if hasattr(v, "ListFields"):
        return "{" + ",".join(f"{fd.name}:{_short(x)}" for fd, x in v.ListFields()) + "}"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


class SpotChoreographyExecutor:
    """Runs Spot actions on a real robot through the Choreography service.

    robot: a connected, authenticated ``bosdyn.client.Robot`` with time sync established;
    client: its ``ChoreographyClient`` (``robot.ensure_client(ChoreographyClient.
    default_service_name)``); the body lease must be held in ``robot.lease_wallet`` (e.g. inside
    ``LeaseKeepAlive(lease_client, must_acquire=True)``). dry_run: log the sequences instead of
    sending them (robot and client may then be None). start_delay_s: how far ahead of now (local
    clock) the dance is scheduled [s]; the client converts it to the robot's clock through time
    sync. clock: local wall clock [s] (``time.time``, injected for tests).
    """

    def __init__(
        self,
        robot: Any = None,
        client: Any = None,
        *,
        dry_run: bool = False,
        start_delay_s: float = START_DELAY_S,
        clock: Callable[[], float] = time.time,
        echo: Callable[[str], None] | None = None,
    ) -> None:
        if not dry_run and (robot is None or client is None):
            raise SpotActionError(
                "a Spot robot and its ChoreographyClient are needed (or use --dry-run)"
            )
        self.robot = robot
        self.client = client
        self.dry_run = dry_run
        self.start_delay_s = start_delay_s
        self.clock = clock
        self.echo = echo
        self._busy_until = -float("inf")
        self.sent: list[Any] = []

    def check_ready(self) -> None:
        """Raise `SpotActionError` unless the robot can move: not e-stopped, powered, leased,
        time sync established."""
        r = self.robot
        try:
            estopped, powered = r.is_estopped(), r.is_powered_on()
        except Exception as e:  # bosdyn RpcError / ResponseError
            raise SpotActionError(bosdyn_error_line("cannot read Spot's state", e)) from e
        if estopped:
            raise SpotActionError(
                "Spot is e-stopped: release the e-stop (tablet or estop client) "
                "before running actions"
            )
        if not powered:
            raise SpotActionError(
                "Spot's motors are off: power on and stand the robot first (robot.power_on())"
            )
        wallet = getattr(r, "lease_wallet", None)
        try:
            if wallet is None:
                raise LookupError("no lease wallet")
            wallet.get_lease("body")
        except Exception as e:  # bosdyn.client.lease.NoSuchLease, or no wallet at all
            raise SpotActionError(
                "this client holds no body lease: acquire it (LeaseClient.acquire / LeaseKeepAlive"
                f"(lease_client, must_acquire=True)) or take it from the tablet ({e})"
            ) from None
        ts = getattr(r, "time_sync", None)
        if ts is None or not ts.has_established_time_sync:
            raise SpotActionError(
                "no time sync with Spot: the dance start time must be on the robot's clock "
                "(robot.time_sync.wait_for_sync())"
            )

    def start(self, action: ActionSpec, t: float) -> float:
        """Upload and execute the action's sequence; returns the time until it ends [s] (the
        start delay plus its duration). t: event time (unused: the robot keeps the time)."""
        del t
        seq = build_sequence(action)
        duration = sequence_duration_s(seq)
        text = describe_sequence(seq)
        if self.dry_run:
            log.info("dry run: would upload and execute\n%s", text)
            if self.echo is not None:
                self.echo(f"[dry-run] {text}")
            self.sent.append(seq)
            self._busy_until = self.clock() + duration
            return duration
        self.check_ready()
        try:
            up = self.client.upload_choreography(seq, non_strict_parsing=True)
        except Exception as e:  # bosdyn.client.exceptions.Error and its many subclasses
            raise SpotActionError(
                bosdyn_error_line(f"Spot refused sequence {seq.name!r}", e)
            ) from e
        warnings = list(getattr(up, "warnings", []))
        if warnings:
            log.warning("Spot fixed sequence %r on upload: %s", seq.name, "; ".join(warnings))
        start_time = self.clock() + self.start_delay_s
        try:
            # raises on any status but STATUS_OK (the client's error_from_response)
            self.client.execute_choreography(seq.name, start_time, 0)
        except Exception as e:
            raise SpotActionError(bosdyn_error_line(f"Spot did not run {seq.name!r}", e)) from e
        self.sent.append(seq)
        self._busy_until = start_time + duration
        log.info("Spot runs %s in %.1f s for %.2f s", seq.name, self.start_delay_s, duration)
        return self.start_delay_s + duration

    def busy(self, t: float) -> bool:
        """Whether the last sequence is still pending or running (local clock; t is ignored)."""
        del t
        return self.clock() < self._busy_until


def check_choreography_license(robot: Any) -> None:
    """Raise `SpotActionError` unless the robot's licence enables Choreography
    (``LicenseClient.get_feature_enabled``, as the SDK's choreography example checks)."""
    from bosdyn.choreography.client.choreography import ChoreographyClient
    from bosdyn.client.license import LicenseClient

    name = ChoreographyClient.license_name
    try:
        enabled = robot.ensure_client(LicenseClient.default_service_name).get_feature_enabled(
            [name]
        )
    except Exception as e:
        raise SpotActionError(bosdyn_error_line("cannot read Spot's licence", e)) from e
    if not enabled.get(name, False):
        raise SpotActionError(
            f"this Spot is not licensed for Choreography (feature {name!r}); the actions need it: "
            "ask Boston Dynamics support for a licence, or use --dry-run"
        )


def used_moves() -> frozenset[str]:
    """The Choreography move names the Spot actions use."""
    return frozenset(
        m.type for a in SPOT_ACTIONS.names for m in build_sequence(ActionSpec(a)).moves
    )


def check_moves(client: Any) -> None:
    """Raise `SpotActionError` unless the robot's Choreography service knows every move the
    actions use (``ChoreographyClient.list_all_moves``): an older robot software may not."""
    try:
        resp = client.list_all_moves()
    except Exception as e:
        raise SpotActionError(bosdyn_error_line("cannot list Spot's Choreography moves", e)) from e
    known = {m.name for m in resp.moves}
    missing = sorted(used_moves() - known)
    if missing:
        raise SpotActionError(
            f"Spot's Choreography service does not know the moves {missing} that the actions "
            f"use (it lists {len(known)} moves): update the robot's software"
        )


def check_estop(robot: Any, hostname: str) -> None:
    """Raise `SpotActionError` unless the e-stop system is released (``EstopClient.get_status``
    stop level ``ESTOP_LEVEL_NONE``): no endpoint registered, or one that is stopping, both
    keep the motors off."""
    from bosdyn.api import estop_pb2
    from bosdyn.client.estop import EstopClient

    try:
        status = robot.ensure_client(EstopClient.default_service_name).get_status()
    except Exception as e:
        raise SpotActionError(bosdyn_error_line("cannot read Spot's e-stop status", e)) from e
    if status.stop_level != estop_pb2.ESTOP_LEVEL_NONE:
        level = estop_pb2.EstopStopLevel.Name(status.stop_level)
        raise SpotActionError(
            f"Spot at {hostname!r} is e-stopped ({level}): register and release an e-stop "
            "(the tablet, or the SDK's estop client) before running actions"
        )


def connect_choreography(hostname: str, *, client_name: str = "unitac-react") -> tuple[Any, Any]:
    """Log in to Spot at `hostname` (``host`` or ``host:port``; credentials from
    BOSDYN_CLIENT_USERNAME / BOSDYN_CLIENT_PASSWORD), establish time sync, check the
    Choreography licence, and return (robot, ChoreographyClient).

    The caller still needs the body lease (``LeaseKeepAlive(robot.ensure_client(
    LeaseClient.default_service_name), must_acquire=True)``) and a powered, standing robot;
    `SpotChoreographyExecutor.check_ready` says which is missing. Tested against the local
    gRPC fake (tests/sources/spot_server), not a robot.
    """
    try:
        from bosdyn.choreography.client.choreography import ChoreographyClient
    except ImportError as e:  # pragma: no cover - the spot extra is installed in CI
        raise DependencyError("bosdyn.choreography.client", "spot") from e
    from ..errors import SourceError
    from ..sources.spot import login

    try:
        robot = login(hostname, client_name=client_name, clients=[ChoreographyClient])
    except SourceError as e:
        raise SpotActionError(str(e)) from e
    try:
        check_choreography_license(robot)
        try:
            client = robot.ensure_client(ChoreographyClient.default_service_name)
        except Exception as e:  # bosdyn raises many RpcError subclasses
            raise SpotActionError(
                bosdyn_error_line(
                    f"cannot reach the Choreography service of Spot at {hostname!r}", e
                )
            ) from e
        check_moves(client)
    except BaseException:
        # refused after login: stop the client's token and time-sync threads before raising
        # (left running, they call into gRPC while the interpreter shuts down)
        from ..sources.spot import disconnect

        disconnect(robot)
        raise
    return robot, client


class SpotSession:
    """A connection to a real Spot for `SpotChoreographyExecutor`: logs in, takes the body lease
    (kept alive, returned on exit) and, with ``power_on``, powers the motors and stands.

    Use as ``with SpotSession(host) as (robot, client): ...``. Refuses an e-stopped robot (the
    e-stop service's stop level) with a message that says so. Tested against the local gRPC
    fake, not a robot.
    """

    def __init__(self, hostname: str, *, power_on: bool = False) -> None:
        self.hostname = hostname
        self.power_on = power_on
        self._keepalive: Any = None
        self._robot: Any = None

    def __enter__(self) -> tuple[Any, Any]:
        robot, client = connect_choreography(self.hostname)
        self._robot = robot
        try:
            return self._enter(robot, client)
        except BaseException:
            self.__exit__(None, None, None)
            raise

    def _enter(self, robot: Any, client: Any) -> tuple[Any, Any]:
        check_estop(robot, self.hostname)
        from bosdyn.client.lease import LeaseClient, LeaseKeepAlive

        try:
            lease_client = robot.ensure_client(LeaseClient.default_service_name)
            self._keepalive = LeaseKeepAlive(lease_client, must_acquire=True, return_at_exit=True)
        except Exception as e:  # ResourceAlreadyClaimedError and other lease errors
            raise SpotActionError(
                bosdyn_error_line("cannot take Spot's body lease", e)
                + ": release it on the tablet or take it there and hand it over"
            ) from e
        if self.power_on:
            from bosdyn.client.robot_command import RobotCommandClient, blocking_stand

            try:
                robot.power_on(timeout_sec=20)
                blocking_stand(
                    robot.ensure_client(RobotCommandClient.default_service_name), timeout_sec=10
                )
            except Exception as e:
                self.__exit__(None, None, None)
                raise SpotActionError(
                    bosdyn_error_line("Spot did not power on and stand", e)
                ) from e
        return robot, client

    def __exit__(self, *exc: object) -> None:
        if self._keepalive is not None:
            self._keepalive.shutdown()
            self._keepalive = None
        if self._robot is not None:
            from ..sources.spot import disconnect

            disconnect(self._robot)
            self._robot = None
