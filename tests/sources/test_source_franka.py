"""FrankaSource: mapping of the documented RobotState attributes; the binding is optional."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from unitac.errors import DependencyError, SourceError
from unitac.robots import load_robot
from unitac.sources._polling import FakeClock
from unitac.sources.franka import EXTRA, FrankaSource, frame_from_state, open_robot, state_time


@dataclass
class Duration:
    """pylibfranka's Duration exposes to_sec()."""

    s: float

    def to_sec(self) -> float:
        return self.s


@dataclass
class FakeState:
    """The attribute names libfranka documents for franka::RobotState."""

    q: list[float]
    tau_J: list[float]
    tau_ext_hat_filtered: list[float]
    time: Duration | None = None
    dq: list[float] = field(default_factory=lambda: [0.0] * 7)


class FakeRobot:
    """Like pylibfranka.Robot: read_once() returns the current RobotState."""

    def __init__(self) -> None:
        self.k = 0

    def read_once(self) -> FakeState:
        self.k += 1
        v = [0.1 * self.k + j for j in range(7)]
        return FakeState(
            q=v,
            tau_J=[-x for x in v],
            tau_ext_hat_filtered=[2 * x for x in v],
            time=Duration(self.k * 0.001),
        )


def test_frame_from_state() -> None:
    st = FakeRobot().read_once()
    fr, ext = frame_from_state(st, 7)
    np.testing.assert_allclose(fr.q, st.q)
    np.testing.assert_allclose(fr.tau, st.tau_J)
    np.testing.assert_allclose(ext, st.tau_ext_hat_filtered)
    assert fr.t == pytest.approx(0.001)
    with pytest.raises(SourceError, match="'q' has 7 values, expected 6"):
        frame_from_state(st, 6)

    class Partial:
        q = [0.0] * 7

    with pytest.raises(SourceError, match="has no attribute 'tau_J'"):
        frame_from_state(Partial(), 7)
    assert state_time(Partial()) is None


def test_source_with_handle_keeps_tau_ext_as_extra() -> None:
    robot = load_robot("fr3")
    clock = FakeClock()
    src = FrankaSource(robot, handle=FakeRobot(), rate_hz=30.0, clock=clock)
    it = src.frames()
    a, b = next(it), next(it)
    assert b.t > a.t
    np.testing.assert_allclose(src.last_extra[EXTRA], 2 * b.q)
    assert clock.slept == pytest.approx(1 / 30.0)
    assert src.metadata()["extra"] == {EXTRA: "RobotState.tau_ext_hat_filtered [Nm]"}


def test_franky_style_state_property() -> None:
    class Franky:
        @property
        def state(self) -> FakeState:
            return FakeState(q=[1.0] * 7, tau_J=[2.0] * 7, tau_ext_hat_filtered=[3.0] * 7)

    src = FrankaSource(("j",) * 7, handle=Franky(), clock=FakeClock(5.0))
    fr = src.read()
    assert fr.t == 5.0 and fr.tau[0] == 2.0


def test_missing_binding_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    import unitac.sources.franka as fmod

    def no_module(name: str) -> None:
        raise ImportError(name)

    monkeypatch.setattr(fmod.importlib, "import_module", no_module)  # neither binding installed
    with pytest.raises(DependencyError, match=r"pip install 'unitac\[franka\]'"):
        open_robot("192.0.2.1")
    with pytest.raises(
        SourceError, match="unknown Franka backend 'ros'; valid: auto, pylibfranka, franky"
    ):
        open_robot("192.0.2.1", backend="ros")
    with pytest.raises(SourceError, match="unknown --realtime 'soft'; valid: enforce, ignore"):
        open_robot("192.0.2.1", realtime="soft")


def test_pylibfranka_realtime_config_and_fix_it_message(monkeypatch: pytest.MonkeyPatch) -> None:
    """The real pylibfranka types: RealtimeConfig passed positionally as the constructor
    documents it; its RealtimeException becomes one line that says how to fix it."""
    mod = pytest.importorskip("pylibfranka", reason="pylibfranka is not installed")
    assert "realtime_config: pylibfranka._pylibfranka.RealtimeConfig" in (
        mod.Robot.__init__.__doc__ or ""
    )
    seen: list[object] = []

    def fake_robot(host: str, rt: object) -> str:
        seen.append(rt)
        if rt == mod.RealtimeConfig.kEnforce:
            raise mod.RealtimeException("libfranka: Running kernel does not have realtime")
        return "handle"

    monkeypatch.setattr(mod, "Robot", fake_robot)
    assert open_robot("172.16.0.2", "pylibfranka", realtime="ignore") == ("pylibfranka", "handle")
    with pytest.raises(SourceError) as ei:
        FrankaSource(("j",) * 7, hostname="172.16.0.2", backend="pylibfranka")
    msg = str(ei.value)
    assert "\n" not in msg and "PREEMPT_RT" in msg and "--realtime ignore" in msg
    assert seen == [mod.RealtimeConfig.kIgnore, mod.RealtimeConfig.kEnforce]


def test_pylibfranka_refuses_a_closed_port_with_one_line() -> None:
    """A real pylibfranka connection attempt to a port nothing listens on (127.0.0.1 only)."""
    pytest.importorskip("pylibfranka", reason="pylibfranka is not installed")
    with pytest.raises(SourceError, match=r"cannot connect to the Franka at '127.0.0.1'"):
        open_robot("127.0.0.1", "pylibfranka", realtime="ignore")


def test_real_binding_attribute_names() -> None:
    mod = pytest.importorskip(
        "pylibfranka", reason="pylibfranka is not installed (the 'franka' extra)"
    )
    assert hasattr(mod, "Robot") and hasattr(mod, "RobotState")
    for name in ("q", "tau_J", "tau_ext_hat_filtered"):
        assert hasattr(mod.RobotState, name)


def test_realtime_option_and_its_default_per_command() -> None:
    """``--realtime`` (``--franka-realtime`` in live, whose --realtime paces replays): ignore
    when the command only reads states, enforce when react moves the arm."""
    from unitac.cli import build_parser
    from unitac.cli._hardware import realtime_of

    p = build_parser()
    a = p.parse_args(["collect", "--source", "franka", "--realtime", "enforce"])
    assert realtime_of(a, moving=False) == "enforce"
    a = p.parse_args(["live", "--source", "franka", "--franka-realtime", "enforce", "--realtime"])
    assert realtime_of(a, moving=False) == "enforce" and a.realtime is True  # replay pacing kept
    a = p.parse_args(["react", "--source", "franka"])
    assert realtime_of(a, moving=False) == "ignore" and realtime_of(a, moving=True) == "enforce"
    a = p.parse_args(["blocks", "--host", "h", "--out", "b.yaml"])
    assert realtime_of(a, moving=False) == "ignore"
