"""Franka FR3 joint states through pylibfranka (or franky) (``pip install 'unitac[franka]'``).

``Robot(hostname).read_once()`` gives a RobotState with ``q`` (rad), ``tau_J`` (measured joint
torque, Nm) and ``tau_ext_hat_filtered`` (libfranka's filtered external torque estimate, Nm),
which is kept as the extra per-frame signal ``tau_ext_hat_filtered``. With franky the state is
``Robot(hostname).state`` with the same attribute names. Neither is installed by default: both
are imported only when a source is opened (and only one of them per process: their compiled
modules both register libfranka's types, so importing the second raises ``ImportError``).

Realtime: both bindings default to *enforcing* realtime scheduling (libfranka's
``RealtimeConfig::kEnforce``), which fails on a kernel without PREEMPT_RT. ``realtime="ignore"``
passes ``RealtimeConfig.kIgnore`` (pylibfranka) / ``RealtimeConfig.Ignore`` (franky): fine for
reading states, which is all a source does; motions are then at the mercy of the scheduler
(libfranka aborts them with ``communication_constraints_violation`` when a 1 kHz cycle is late).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import DependencyError, SourceError
from ..robots.model import RobotModel
from ..types import FloatArray, JointFrame
from ._polling import Clock, PolledSource, RateLimiter, SystemClock

BACKENDS = ("auto", "pylibfranka", "franky")
REALTIME = ("enforce", "ignore")
EXTRA = "tau_ext_hat_filtered"
#: each binding's spelling of libfranka's RealtimeConfig values
_RT_NAMES = {
    "pylibfranka": {"enforce": "kEnforce", "ignore": "kIgnore"},
    "franky": {"enforce": "Enforce", "ignore": "Ignore"},
}


def realtime_fix(backend: str, hostname: str, err: BaseException) -> str:
    """The one-line message for a RealtimeException: what happened and the two ways out."""
    return (
        f"{backend} refused to connect to the Franka at {hostname!r} without a realtime kernel "
        f"({err}); boot a PREEMPT_RT kernel (docs/real_robots.md) or pass --realtime ignore "
        "(fine for reading states; motions may then stop with communication_constraints_violation)"
    )


def _vec(state: Any, name: str, n: int) -> FloatArray:
    try:
        v = np.asarray(getattr(state, name), dtype=np.float64).reshape(-1)
    except AttributeError:
        raise SourceError(f"Franka robot state has no attribute {name!r}") from None
    if v.shape != (n,):
        raise SourceError(f"Franka robot state {name!r} has {v.size} values, expected {n}")
    return v


def state_time(state: Any) -> float | None:
    """RobotState.time [s] (a libfranka Duration), or None if the binding lacks it."""
    t = getattr(state, "time", None)
    if t is None:
        return None
    for meth in ("to_sec", "toSec"):
        f = getattr(t, meth, None)
        if callable(f):
            return float(f())
    try:
        return float(t)
    except (TypeError, ValueError):
        return None


def frame_from_state(
    state: Any, n: int, *, t_fallback: float = 0.0
) -> tuple[JointFrame, FloatArray]:
    """(JointFrame from ``q`` and ``tau_J``, ``tau_ext_hat_filtered``) of one RobotState."""
    q = _vec(state, "q", n)
    tau = _vec(state, "tau_J", n)
    ext = _vec(state, EXTRA, n)
    t = state_time(state)
    return JointFrame(t=t if t is not None else t_fallback, q=q, tau=tau), ext


def open_robot(
    hostname: str, backend: str = "auto", *, realtime: str = "enforce"
) -> tuple[str, Any]:
    """Connect with pylibfranka or franky; returns (backend name, robot handle).

    realtime: ``enforce`` (the bindings' default: needs a PREEMPT_RT kernel) or ``ignore``.
    A RealtimeException becomes a one-line `SourceError` that says how to fix it.
    """
    if backend not in BACKENDS:
        raise SourceError(f"unknown Franka backend {backend!r}; valid: {', '.join(BACKENDS)}")
    if realtime not in REALTIME:
        raise SourceError(f"unknown --realtime {realtime!r}; valid: {', '.join(REALTIME)}")
    order = ("pylibfranka", "franky") if backend == "auto" else (backend,)
    for name in order:
        try:
            mod = importlib.import_module(name)
        except ImportError:
            continue
        rt = getattr(mod.RealtimeConfig, _RT_NAMES[name][realtime])
        rt_error: Any = getattr(mod, "RealtimeException", ())  # () catches nothing
        try:
            if name == "pylibfranka":
                return name, mod.Robot(hostname, rt)
            return name, mod.Robot(hostname, realtime_config=rt)
        except rt_error as e:
            raise SourceError(realtime_fix(name, hostname, e)) from e
        except Exception as e:  # the bindings raise their own network/FCI errors
            raise SourceError(
                f"cannot connect to the Franka at {hostname!r} with {name}: {e}"
            ) from e
    raise DependencyError(order[0], "franka")


class FrankaSource(PolledSource):
    """FR3 joint states at `rate_hz` [Hz] (the paper records at 30 Hz).

    handle: an object with ``read_once()`` (pylibfranka) or a ``state`` property (franky)
    returning a RobotState (tests pass a fake); default: connect to `hostname` with `backend`
    and `realtime` (see `open_robot`). A franky handle keeps reporting states while a motion
    runs asynchronously on it, so the pick executor and this source share one connection.
    ``last_extra`` holds ``{"tau_ext_hat_filtered": (7,)}`` of the last frame.
    """

    def __init__(
        self,
        robot: RobotModel | Sequence[str],
        *,
        hostname: str | None = None,
        rate_hz: float = 30.0,
        backend: str = "auto",
        realtime: str = "enforce",
        handle: Any | None = None,
        clock: Clock | None = None,
    ) -> None:
        names = robot.joint_names if isinstance(robot, RobotModel) else tuple(robot)
        self.joint_names = tuple(names)
        self.rate_hz = float(rate_hz)
        self.hostname = hostname
        self.clock: Clock = clock or SystemClock()
        self.limiter = RateLimiter(self.rate_hz, clock=self.clock, name="franka state poll")
        self.backend = "handle"
        if handle is None:
            if not hostname:
                raise SourceError("FrankaSource needs a hostname (or a robot handle)")
            self.backend, handle = open_robot(hostname, backend, realtime=realtime)
        self.handle = handle
        self.realtime = realtime
        self.last_extra: dict[str, FloatArray] = {}
        self._closed = False

    def _state(self) -> Any:
        read_once = getattr(self.handle, "read_once", None)
        if callable(read_once):
            return read_once()
        if hasattr(self.handle, "state"):
            return self.handle.state
        raise SourceError("Franka handle has neither read_once() nor a state property")

    def read(self) -> JointFrame:
        frame, ext = frame_from_state(
            self._state(), len(self.joint_names), t_fallback=self.clock.now()
        )
        self.last_extra = {EXTRA: ext}
        return frame

    def metadata(self) -> dict[str, Any]:
        return {
            "kind": "franka",
            "hostname": self.hostname,
            "backend": self.backend,
            "realtime": self.realtime,
            "rate_hz": self.rate_hz,
            "tau": "RobotState.tau_J [Nm]",
            "extra": {EXTRA: "RobotState.tau_ext_hat_filtered [Nm]"},
        }
