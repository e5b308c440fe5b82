"""A fake franky Robot and Gripper that record every call and check it against franky's REAL
signatures (the pybind11 signature lines of the installed ``franky`` module's docstrings).

Import only in a process where ``franky`` can load (not beside pylibfranka: both register
libfranka's types, so the second import fails); tests/behaviors/test_franky_pick.py runs
franky_cases.py in its own interpreter for that reason.
"""

from __future__ import annotations

import builtins
import re
from dataclasses import dataclass, field
from typing import Any

import franky
import numpy as np

_SIG = re.compile(r"^(\w+)\((.*)\)\s*->\s*(.+)$")


def _split_top(s: str) -> list[str]:
    """Split on commas outside brackets and quotes."""
    out, depth, cur, quote = [], 0, "", ""
    for ch in s:
        if quote:
            cur += ch
            if ch == quote:
                quote = ""
            continue
        if ch in "\"'":
            quote = ch
        elif ch in "[(":
            depth += 1
        elif ch in "])":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
            continue
        cur += ch
    if cur.strip():
        out.append(cur.strip())
    return out


@dataclass(frozen=True)
class Param:
    name: str
    type: str
    has_default: bool


def overloads(func: Any) -> list[list[Param]]:
    """The parameter lists (without self) of each overload in a pybind11 docstring."""
    sigs = []
    name = func.__name__
    for line in (func.__doc__ or "").splitlines():
        line = re.sub(r"^\d+\.\s*", "", line.strip())
        m = _SIG.match(line)
        if not m or m.group(1) != name:
            continue
        params = []
        for p in _split_top(m.group(2)):
            pname, _, rest = p.partition(":")
            ptype, eq, _ = rest.partition(" = ")
            if pname.strip() == "self":
                continue
            params.append(Param(pname.strip(), ptype.strip(), bool(eq)))
        sigs.append(params)
    if not sigs:
        raise AssertionError(f"no pybind11 signature in franky's {name} docstring")
    return sigs


def _type_ok(value: Any, type_str: str) -> bool:
    alts = [t.strip() for t in _split_top_bar(type_str)]
    for t in alts:
        if t == "None" and value is None:
            return True
        if t.startswith("franky._franky."):
            cls = getattr(franky, t.rsplit(".", 1)[1], None)
            if cls is not None and isinstance(value, cls):
                return True
        elif t in ("typing.SupportsFloat", "typing.SupportsIndex"):
            if isinstance(value, int | float | np.floating) and not isinstance(value, bool):
                return True
        elif t in ("bool", "str", "int", "float") and isinstance(value, getattr(builtins, t)):
            return True
    return False


def _split_top_bar(s: str) -> list[str]:
    out, depth, cur = [], 0, ""
    for ch in s:
        depth += ch in "[("
        depth -= ch in "])"
        if ch == "|" and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    return [*out, cur]


def check_call(func: Any, args: tuple[Any, ...], kwargs: dict[str, Any]) -> None:
    """Raise AssertionError unless (args, kwargs) bind to one overload of the real franky
    function `func`, with each value of the declared type."""
    problems = []
    for params in overloads(func):
        if len(args) > len(params):
            problems.append(f"{len(args)} positional args for {len(params)} params")
            continue
        bound = dict(zip([p.name for p in params], args, strict=False))
        extra = set(kwargs) - {p.name for p in params}
        dup = set(kwargs) & set(bound)
        if extra or dup:
            problems.append(f"unknown/duplicate keywords {sorted(extra | dup)}")
            continue
        bound.update(kwargs)
        missing = [p.name for p in params if not p.has_default and p.name not in bound]
        bad = [p.name for p in params if p.name in bound and not _type_ok(bound[p.name], p.type)]
        if missing or bad:
            problems.append(f"missing {missing}, wrong type {bad}")
            continue
        return
    raise AssertionError(f"franky {func.__name__}{args}{kwargs} matches no overload: {problems}")


@dataclass
class FakeState:
    """The RobotState attributes the touch source reads (franky's RobotState names)."""

    q: np.ndarray
    tau_J: np.ndarray
    tau_ext_hat_filtered: np.ndarray
    time: Any = None


@dataclass
class FakeFuture:
    """Like franky.BoolFuture: ready after `polls` calls of wait(0)."""

    result: bool
    polls: int = 2
    calls: list[str] = field(default_factory=list)

    def wait(self, *args: Any, **kwargs: Any) -> bool:
        check_call(franky.BoolFuture.wait, args, kwargs)
        self.polls -= 1
        return self.polls <= 0

    def get(self, *args: Any, **kwargs: Any) -> bool:
        check_call(franky.BoolFuture.get, args, kwargs)
        return self.result


class FakeRobot:
    """Records franky.Robot calls; each motion runs for `motion_polls` poll_motion() calls and
    moves the reported q to the motion's last waypoint (targets read back through franky's own
    JointWaypoint / JointState accessors)."""

    def __init__(self, q0: np.ndarray, *, motion_polls: int = 3, fail_on_motion: int = -1) -> None:
        self.q = np.asarray(q0, dtype=np.float64).copy()
        self.calls: list[tuple[str, tuple[Any, ...], dict[str, Any]]] = []
        self.motion_polls = motion_polls
        self.fail_on_motion = fail_on_motion
        self._left = 0
        self._target: np.ndarray | None = None
        self.motions: list[Any] = []

    @property
    def state(self) -> FakeState:
        return FakeState(self.q.copy(), np.zeros(7), np.zeros(7))

    def move(self, *args: Any, **kwargs: Any) -> None:
        check_call(franky.Robot.move, args, kwargs)
        self.calls.append(("move", args, kwargs))
        motion = args[0]
        self.motions.append(motion)
        self._left = self.motion_polls
        self._target = np.asarray(motion.waypoints[-1].target.position, dtype=np.float64)

    def poll_motion(self, *args: Any, **kwargs: Any) -> bool:
        check_call(franky.Robot.poll_motion, args, kwargs)
        self.calls.append(("poll_motion", args, kwargs))
        if self._left <= 0:
            return False
        self._left -= 1
        if self._left == 0:
            if len(self.motions) - 1 == self.fail_on_motion:
                raise franky.ControlException("libfranka: Move command aborted: cartesian_reflex")
            self.q = self._target if self._target is not None else self.q
        return self._left > 0

    def stop(self, *args: Any, **kwargs: Any) -> None:
        check_call(franky.Robot.stop, args, kwargs)
        self.calls.append(("stop", args, kwargs))
        self._left = 0


class FakeGripper:
    """Records franky.Gripper calls; grasp_async's result is `grasp_ok`."""

    def __init__(self, *, grasp_ok: bool = True) -> None:
        self.calls: list[tuple[str, tuple[Any, ...], dict[str, Any]]] = []
        self.grasp_ok = grasp_ok
        self.width = 0.08

    def move_async(self, *args: Any, **kwargs: Any) -> FakeFuture:
        check_call(franky.Gripper.move_async, args, kwargs)
        self.calls.append(("move_async", args, kwargs))
        self.width = float(args[0])
        return FakeFuture(True)

    def grasp_async(self, *args: Any, **kwargs: Any) -> FakeFuture:
        check_call(franky.Gripper.grasp_async, args, kwargs)
        self.calls.append(("grasp_async", args, kwargs))
        return FakeFuture(self.grasp_ok)
