"""Spot joint states from the robot-state stream (``RobotStateStreamingClient``), polling otherwise.

``RobotStateStreamingService.GetRobotStateStream`` sends ``RobotStateStreamResponse`` messages
whose ``joint_states`` (a ``CombinedJointStates``) hold bare arrays ``position`` [rad] and
``load`` [Nm] with one ``acquisition_timestamp`` (robot clock), and no joint names. The order
is the robot's joint list: this source takes it from the names the robot itself reports
(``GetRobotState`` ``kinematic_state.joint_states``), checks that every stream message has that
many values, and, on the first message, that the streamed positions match the named positions
of that state (a robot at rest: a different order would put hip angles where knees are). A
mismatch is refused, not guessed around. What this cannot see: two legs swapped left for right,
whose angles at rest are near mirror images.

The stream is a licensed, beta service of the Joint Control API: `open_spot_source` uses it
where the robot's directory lists it and the first message arrives, and falls back to polling
(`SpotSource`) otherwise, saying why.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from ..errors import SourceError
from ..robots.model import RobotModel
from ..types import JointFrame
from . import spot as _spot
from .base import Source
from .spot import SpotSource, bosdyn_error_line, disconnect

log = logging.getLogger("unitac.sources.spot_stream")

STREAM_SERVICE = "robot-state-streaming"
#: how far [rad] a streamed position may be from the named polled one on the first message
ORDER_TOL_RAD = 0.05
STREAM_MODES = ("auto", "on", "off")


def _stamp(ts: Any) -> float | None:
    return ts.seconds + ts.nanos * 1e-9 if (ts.seconds or ts.nanos) else None


class SpotStreamSource(Source):
    """Spot joint states from the state stream, decimated to `rate_hz` [Hz] (robot clock).

    stream: a started ``GetRobotStateStream`` call (an iterator of RobotStateStreamResponse,
    with ``cancel()``); reported_names: the robot's joint names in its own order (from a
    RobotState); check_state: that RobotState, to check the order on the first message
    (None: skip the check). robot_handle: the logged-in ``bosdyn.client.Robot``, disconnected
    on `close`.
    """

    def __init__(
        self,
        robot: RobotModel | Sequence[str],
        *,
        stream: Any,
        reported_names: Sequence[str],
        check_state: Any = None,
        rate_hz: float = 60.0,
        hostname: str | None = None,
        clock: Callable[[], float] | None = None,
        robot_handle: Any = None,
    ) -> None:
        names = robot.joint_names if isinstance(robot, RobotModel) else tuple(robot)
        self.joint_names = tuple(names)
        self.reported = tuple(reported_names)
        missing = [n for n in self.joint_names if n not in self.reported]
        if missing:
            raise SourceError(
                f"Spot reports no joints {missing}; it reports: [{', '.join(self.reported)}]"
            )
        self.index = np.array([self.reported.index(n) for n in self.joint_names])
        self.rate_hz = float(rate_hz)
        self.hostname = hostname
        self._stream = stream
        self._check = check_state
        self._closed = False
        self._clock = clock
        self._robot = robot_handle
        self.messages = 0  # stream messages read (before decimation)

    def _arrays(self, msg: Any) -> tuple[np.ndarray, np.ndarray]:
        js = msg.joint_states
        n = len(self.reported)
        if len(js.position) != n or len(js.load) != n:
            raise SourceError(
                f"Spot state stream sends {len(js.position)} positions and {len(js.load)} loads; "
                f"the robot reports {n} joints [{', '.join(self.reported)}]: the order is unknown"
            )
        return np.asarray(js.position, dtype=np.float64), np.asarray(js.load, dtype=np.float64)

    def _check_order(self, q_stream: np.ndarray) -> None:
        by_name = {j.name: j.position.value for j in self._check.kinematic_state.joint_states}
        q_named = np.array([by_name[n] for n in self.reported])
        off = np.abs(q_stream - q_named)
        if float(off.max()) > ORDER_TOL_RAD:
            worst = [self.reported[i] for i in np.argsort(-off)[:3]]
            raise SourceError(
                "Spot state stream order does not match the robot's named joints: streamed "
                f"positions differ by up to {float(off.max()):.2f} rad (at {worst}); "
                "keep the robot still while connecting, or use polling (--spot-stream off)"
            )
        self._check = None

    def frames(self) -> Iterator[JointFrame]:
        period = 1.0 / self.rate_hz
        t_last = -np.inf
        try:
            for msg in self._stream:
                if self._closed:
                    return
                self.messages += 1
                q_all, tau_all = self._arrays(msg)
                if self._check is not None:
                    self._check_order(q_all)
                t = _stamp(msg.joint_states.acquisition_timestamp)
                if t is None:
                    t = self._clock() if self._clock is not None else float(self.messages) * 1e-3
                if t - t_last < 0.99 * period:
                    continue  # the robot streams faster than asked: keep one per period
                t_last = t
                yield JointFrame(t=float(t), q=q_all[self.index], tau=tau_all[self.index])
        except SourceError:
            raise
        except Exception as e:  # grpc.RpcError from the stream
            if self._closed:
                return
            raise SourceError(bosdyn_error_line("Spot state stream failed", e)) from e

    def close(self) -> None:
        self._closed = True
        cancel = getattr(self._stream, "cancel", None)
        if callable(cancel):
            cancel()
        disconnect(self._robot)
        self._robot = None

    def metadata(self) -> dict[str, Any]:
        return {
            "kind": "spot",
            "hostname": self.hostname,
            "rate_hz": self.rate_hz,
            "mode": "stream",
            "api": "bosdyn RobotStateStreamingClient.get_robot_state_stream joint_states",
            "joint_order": list(self.reported),
            "tau": "CombinedJointStates.load (motor-current torque estimate) [Nm]",
        }


def open_spot_source(
    robot: RobotModel,
    hostname: str,
    *,
    rate_hz: float = 60.0,
    stream: str = "auto",
    echo: Callable[[str], None] | None = None,
) -> Source:
    """Log in to Spot and return a joint-state source: the stream where the robot offers it
    (stream ``auto``/``on``), polling otherwise (``off``, or ``auto`` when the stream is not
    there). ``on`` refuses to fall back."""
    if stream not in STREAM_MODES:
        raise SourceError(f"unknown stream mode {stream!r}; valid: {', '.join(STREAM_MODES)}")
    bot, state_client = _spot.connect_state_client(hostname)  # module lookup: tests replace it
    try:
        return _open(robot, hostname, bot, state_client, rate_hz=rate_hz, stream=stream, echo=echo)
    except BaseException:
        disconnect(bot)
        raise


def _polling(robot: RobotModel, hostname: str, bot: Any, client: Any, rate_hz: float) -> Source:
    src = SpotSource(robot, hostname=hostname, rate_hz=rate_hz, client=client)
    src._robot = bot  # disconnected on close
    return src


def _open(
    robot: RobotModel,
    hostname: str,
    bot: Any,
    state_client: Any,
    *,
    rate_hz: float,
    stream: str,
    echo: Callable[[str], None] | None,
) -> Source:
    if stream == "off":
        return _polling(robot, hostname, bot, state_client, rate_hz)
    why = _try_stream(bot)
    if isinstance(why, str):
        if stream == "on":
            raise SourceError(f"Spot at {hostname!r} has no joint-state stream: {why}")
        note = f"Spot state stream unavailable ({why}): polling at {rate_hz:g} Hz"
        log.info("%s", note)
        if echo is not None:
            echo(note)
        return _polling(robot, hostname, bot, state_client, rate_hz)
    try:
        state = state_client.get_robot_state()
    except Exception as e:
        why.cancel()
        raise SourceError(bosdyn_error_line("Spot robot state read failed", e)) from e
    names = [j.name for j in state.kinematic_state.joint_states]
    return SpotStreamSource(
        robot,
        stream=why,
        reported_names=names,
        check_state=state,
        rate_hz=rate_hz,
        hostname=hostname,
        robot_handle=bot,
    )


def _try_stream(bot: Any) -> Any:
    """A started stream call, or a string saying why there is none."""
    try:
        services = {s.name for s in bot.list_services()}
    except Exception as e:
        return bosdyn_error_line("directory", e)
    if STREAM_SERVICE not in services:
        return f"the directory lists no {STREAM_SERVICE!r} service"
    try:
        # RobotStateStreamingClient is registered by connect_state_client
        return _Peeked(bot.ensure_client(STREAM_SERVICE).get_robot_state_stream())
    except Exception as e:  # grpc.RpcError: UNIMPLEMENTED, PERMISSION_DENIED (licence), ...
        return bosdyn_error_line("stream", e)


class _Peeked:
    """A stream call whose first message was read (so a refused stream shows up here, not in
    the middle of a recording); iterating yields it first."""

    def __init__(self, call: Any) -> None:
        self._call = call
        self._first = next(iter(call))

    def __iter__(self) -> Iterator[Any]:
        yield self._first
        yield from self._call

    def cancel(self) -> None:
        self._call.cancel()
