"""Spot Choreography sequences and the executor, against the SDK's own message types."""

from __future__ import annotations

import itertools
import logging
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

pytest.importorskip("bosdyn.api.spot.choreography_sequence_pb2", reason="needs the spot extra")

from bosdyn.api import estop_pb2, header_pb2, lease_pb2
from bosdyn.api.spot import choreography_params_pb2 as cp
from bosdyn.api.spot import choreography_sequence_pb2 as cs
from bosdyn.client.lease import Lease, LeaseWallet

from unitac.behaviors.actions import SPOT_ACTIONS, ActionSpec
from unitac.behaviors.spot import (
    SpotActionError,
    SpotChoreographyExecutor,
    build_sequence,
    describe_sequence,
    sequence_duration_s,
)
from unitac.errors import ConfigError

TRACK = {
    "step": "legs",
    "pace_2step": "legs",
    "turn_2step": "legs",
    "sit": "legs",
    "stand_up": "legs",
    "body_hold": "body",
    "sway": "body",
    "gripper": "gripper",
}


@pytest.mark.parametrize("name", SPOT_ACTIONS.names)
def test_every_action_builds_a_valid_sequence(name: str) -> None:
    seq = build_sequence(ActionSpec(name))
    assert isinstance(seq, cs.ChoreographySequence)
    assert seq.name == f"unitac_{name}" and seq.slices_per_minute == 400
    # the message survives the wire format
    again = cs.ChoreographySequence.FromString(seq.SerializeToString())
    assert again == seq
    assert seq.moves, name
    # moves on one track never overlap (the robot rejects or reorders overlapping moves)
    by_track: dict[str, list[tuple[int, int]]] = {}
    for m in seq.moves:
        assert m.requested_slices > 0
        by_track.setdefault(TRACK[m.type], []).append(
            (m.start_slice, m.start_slice + m.requested_slices)
        )
    for spans in by_track.values():
        spans.sort()
        for (_, e0), (s1, _) in itertools.pairwise(spans):
            assert s1 >= e0
    assert sequence_duration_s(seq) == pytest.approx(
        max(m.start_slice + m.requested_slices for m in seq.moves) * 60 / 400
    )
    assert describe_sequence(seq).startswith(f"sequence 'unitac_{name}' at 400 slices/min")


def test_parameters_reach_the_messages() -> None:
    right = build_sequence(ActionSpec("turn_on_forehand", {"direction": "right", "yaw": 0.5}))
    (turn,) = right.moves
    # turn_2step, the move that turns with a yaw; it takes TurnParams (MoveParams.turn_params)
    assert turn.type == "turn_2step" and turn.WhichOneof("params") == "turn_params"
    assert turn.requested_slices == 8  # "requires 2 beats (8 slices)"
    p = turn.turn_params
    assert p.yaw.value == pytest.approx(-0.5)  # to the right
    assert not p.yaw_is_absolute.value and not p.motion_is_absolute.value
    # about the shoulders: the front end stays where it was (body frame, 0.3 m ahead)
    front = np.array([0.3, 0.0])
    c, s_ = np.cos(-0.5), np.sin(-0.5)
    moved = np.array([p.motion.x.value, p.motion.y.value]) + np.array([[c, -s_], [s_, c]]) @ front
    np.testing.assert_allclose(moved, front, atol=1e-12)
    hind = build_sequence(ActionSpec("turn_on_haunches", {"direction": "left"})).moves[0]
    assert hind.turn_params.yaw.value == pytest.approx(0.35)
    back_pt = np.array([-0.3, 0.0])
    c, s_ = np.cos(0.35), np.sin(0.35)
    hp = hind.turn_params.motion
    moved = np.array([hp.x.value, hp.y.value]) + np.array([[c, -s_], [s_, c]]) @ back_pt
    np.testing.assert_allclose(moved, back_pt, atol=1e-12)
    back = build_sequence(ActionSpec("shift_on_haunches", {"distance": 0.1})).moves[0]
    assert back.type == "body_hold" and back.body_hold_params.translation.x.value == pytest.approx(
        -0.1
    )
    fwd = build_sequence(ActionSpec("shift_on_forehand")).moves[0]
    assert fwd.body_hold_params.translation.x.value == pytest.approx(0.08)
    side = build_sequence(ActionSpec("sidepass", {"direction": "right"})).moves[0]
    assert side.type == "pace_2step" and side.pace_2step_params.motion.y.value == pytest.approx(
        -0.2
    )
    lift = build_sequence(ActionSpec("lift_leg", {"leg": "hr", "height": 0.1}))
    step = next(m for m in lift.moves if m.type == "step")
    assert (
        step.step_params.foot == cp.LEG_HIND_RIGHT and step.step_params.second_foot == cp.LEG_NO_LEG
    )
    assert step.step_params.swing_waypoint.z.value == pytest.approx(0.1)
    lean = next(m for m in lift.moves if m.type == "body_hold").body_hold_params.translation
    assert lean.x.value > 0 and lean.y.value > 0  # away from the hind-right leg
    sit = build_sequence(ActionSpec("sit")).moves[0].body_hold_params
    assert sit.rotation.pitch.value < 0 and sit.translation.z.value < 0  # nose up, hips down
    bow = build_sequence(ActionSpec("play_bow"))
    assert bow.moves[0].body_hold_params.rotation.pitch.value > 0  # nose down
    assert [m.gripper_params.angle.value for m in bow.moves if m.type == "gripper"] == [-1.0, 0.0]
    assert [m.type for m in build_sequence(ActionSpec("lie_down")).moves] == ["sit", "stand_up"]
    assert build_sequence(ActionSpec("wiggle", {"cycles": 3})).moves[0].requested_slices == 24


def test_bad_actions_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"unknown action 'moonwalk' for spot; valid actions"):
        build_sequence(ActionSpec("moonwalk"))
    with pytest.raises(ConfigError, match=r"leg='x' is not valid for action 'lift_leg'"):
        build_sequence(ActionSpec("lift_leg", {"leg": "x"}))


# -- the executor, with a robot and client built from the SDK's message types ----------------
class FakeSpot:
    """The few `bosdyn.client.Robot` calls the executor makes; a real `LeaseWallet`."""

    def __init__(
        self, *, estopped: bool = False, powered: bool = True, leased: bool = True
    ) -> None:
        self.estopped = estopped
        self.powered = powered
        self.time_sync = SimpleNamespace(has_established_time_sync=True)
        self.lease_wallet = LeaseWallet()
        if leased:
            self.lease_wallet.add(Lease(lease_pb2.Lease(resource="body", epoch="e1", sequence=[1])))

    def is_estopped(self) -> bool:
        return self.estopped

    def is_powered_on(self) -> bool:
        return self.powered


class FakeChoreographyClient:
    """Records requests; answers with real response messages."""

    def __init__(self, status: int = cs.ExecuteChoreographyResponse.STATUS_OK) -> None:
        self.status = status
        self.uploaded: list[cs.ChoreographySequence] = []
        self.executed: list[tuple[str, float, int]] = []

    def upload_choreography(
        self, seq: cs.ChoreographySequence, non_strict_parsing: bool = True
    ) -> cs.UploadChoreographyResponse:
        assert non_strict_parsing
        self.uploaded.append(seq)
        return cs.UploadChoreographyResponse(warnings=["clamped swing_height"])

    def execute_choreography(
        self, name: str, client_start_time: float, choreography_starting_slice: int
    ) -> cs.ExecuteChoreographyResponse:
        self.executed.append((name, client_start_time, choreography_starting_slice))
        resp = cs.ExecuteChoreographyResponse(status=self.status)
        resp.header.error.code = header_pb2.CommonError.CODE_OK
        resp.lease_use_result.status = lease_pb2.LeaseUseResult.STATUS_OK
        # the real client's own mapping of a response to the error it raises
        from bosdyn.choreography.client.choreography import _execute_choreography_errors

        err = _execute_choreography_errors(resp)
        if err is not None:
            raise err
        return resp


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_executor_uploads_then_executes(caplog: pytest.LogCaptureFixture) -> None:
    clock = Clock()
    client = FakeChoreographyClient()
    ex = SpotChoreographyExecutor(FakeSpot(), client, clock=clock, start_delay_s=0.5)
    with caplog.at_level(logging.WARNING, logger="unitac.behaviors.spot"):
        duration = ex.start(ActionSpec("sit"), t=3.0)
    assert [s.name for s in client.uploaded] == ["unitac_sit"]
    assert client.executed == [("unitac_sit", 100.5, 0)]
    assert duration == pytest.approx(0.5 + 3.0)
    assert "clamped swing_height" in caplog.text
    assert ex.busy(0.0)
    clock.now = 103.4
    assert ex.busy(0.0)
    clock.now = 103.6
    assert not ex.busy(0.0)


@pytest.mark.parametrize(
    ("robot", "message"),
    [
        (FakeSpot(estopped=True), r"Spot is e-stopped: release the e-stop"),
        (FakeSpot(powered=False), r"Spot's motors are off: power on"),
        (
            FakeSpot(leased=False),
            r"this client holds no body lease: acquire it .*No lease for resource \"body\"",
        ),
    ],
)
def test_executor_checks_estop_power_and_lease(robot: FakeSpot, message: str) -> None:
    client = FakeChoreographyClient()
    ex = SpotChoreographyExecutor(robot, client)
    with pytest.raises(SpotActionError, match=message):
        ex.start(ActionSpec("wiggle"), t=0.0)
    assert not client.uploaded and not client.executed


def test_executor_reports_a_refused_sequence() -> None:
    client = FakeChoreographyClient(status=cs.ExecuteChoreographyResponse.STATUS_LEASE_ERROR)
    ex = SpotChoreographyExecutor(FakeSpot(), client)
    with pytest.raises(SpotActionError) as ei:
        ex.start(ActionSpec("wiggle"), t=0.0)
    msg = str(ei.value)
    assert msg.startswith("Spot did not run 'unitac_wiggle': LeaseError: ") and "\n" not in msg
    assert "take the body lease" in msg


def test_dry_run_logs_and_needs_no_robot() -> None:
    clock = Clock()
    lines: list[str] = []
    ex = SpotChoreographyExecutor(dry_run=True, clock=clock, echo=lines.append)
    d = ex.start(ActionSpec("lift_leg", {"leg": "hl"}), t=0.0)
    assert d == pytest.approx(2.4)
    assert (
        len(lines) == 1
        and "[dry-run] sequence 'unitac_lift_leg'" in lines[0]
        and "step" in lines[0]
    )
    assert [s.name for s in ex.sent] == ["unitac_lift_leg"]
    with pytest.raises(
        SpotActionError,
        match=r"a Spot robot and its ChoreographyClient are needed \(or use --dry-run\)",
    ):
        SpotChoreographyExecutor()


class FakeLeaseClient:
    """The `LeaseClient` calls `LeaseKeepAlive` makes, on a real `LeaseWallet`."""

    def __init__(self, *, claimed: bool = False) -> None:
        self.lease_wallet = LeaseWallet()
        self.claimed = claimed
        self.returned: list[str] = []

    def acquire(self, resource: str = "body") -> Lease:
        if self.claimed:
            raise RuntimeError("ResourceAlreadyClaimedError: the tablet holds the body lease")
        lease = Lease(lease_pb2.Lease(resource=resource, epoch="e2", sequence=[1]))
        self.lease_wallet.add(lease)
        return lease

    def retain_lease(self, lease: Lease, **kwargs: object) -> None:
        return None

    def return_lease(self, lease: Lease, **kwargs: object) -> None:
        self.returned.append(lease.lease_proto.resource)


class FakeSpotRobot(FakeSpot):
    def __init__(self, lease_client: FakeLeaseClient, *, estopped: bool = False) -> None:
        super().__init__(estopped=estopped, leased=False)
        self.lease_client = lease_client
        self.lease_wallet = lease_client.lease_wallet

    def ensure_client(self, name: str) -> Any:
        if name == "estop":  # EstopClient.get_status, with the real status message
            level = estop_pb2.ESTOP_LEVEL_CUT if self.estopped else estop_pb2.ESTOP_LEVEL_NONE
            status = estop_pb2.EstopSystemStatus(stop_level=level)
            return SimpleNamespace(get_status=lambda: status)
        assert name == "lease"
        return self.lease_client


def test_spot_session_takes_and_returns_the_lease(monkeypatch: pytest.MonkeyPatch) -> None:
    import unitac.behaviors.spot as spot_mod

    leases = FakeLeaseClient()
    robot = FakeSpotRobot(leases)
    client = FakeChoreographyClient()
    monkeypatch.setattr(spot_mod, "connect_choreography", lambda host: (robot, client))
    with spot_mod.SpotSession("spot.local") as (r, c):
        ex = SpotChoreographyExecutor(r, c)
        ex.check_ready()  # the session's lease is in the wallet
        ex.start(ActionSpec("sit"), t=0.0)
    assert [s.name for s in client.uploaded] == ["unitac_sit"]
    assert leases.returned == ["body"]
    monkeypatch.setattr(
        spot_mod,
        "connect_choreography",
        lambda host: (FakeSpotRobot(FakeLeaseClient(), estopped=True), client),
    )
    with (
        pytest.raises(
            SpotActionError, match=r"Spot at 'spot.local' is e-stopped \(ESTOP_LEVEL_CUT"
        ),
        spot_mod.SpotSession("spot.local"),
    ):
        pass
    monkeypatch.setattr(
        spot_mod,
        "connect_choreography",
        lambda host: (FakeSpotRobot(FakeLeaseClient(claimed=True)), client),
    )
    with (
        pytest.raises(SpotActionError, match=r"cannot take Spot's body lease: .*tablet holds"),
        spot_mod.SpotSession("spot.local"),
    ):
        pass


def test_connect_needs_credentials(monkeypatch: pytest.MonkeyPatch) -> None:
    from unitac.behaviors.spot import connect_choreography

    monkeypatch.delenv("BOSDYN_CLIENT_USERNAME", raising=False)
    monkeypatch.delenv("BOSDYN_CLIENT_PASSWORD", raising=False)
    with pytest.raises(
        SpotActionError, match=r"set BOSDYN_CLIENT_USERNAME and BOSDYN_CLIENT_PASSWORD"
    ):
        connect_choreography("spot.local")
