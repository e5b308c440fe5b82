"""A fake Spot over the wire: a local gRPC server (127.0.0.1, a free port, TLS) implementing,
from bosdyn-api's own service definitions (the ``*_service_pb2_grpc`` Servicer classes), the
services UniTac calls: directory, auth, time sync, robot state (+ the state stream), lease,
power, e-stop status, license, and Choreography upload / execute / list.

Joint states come from the project's MuJoCo simulation of Spot (`SimSource`), one simulator
frame per state request or stream message, with optional scripted touches. The real
bosdyn-client connects to it unchanged: the client's address is ``127.0.0.1:<port>``, and
``UNITAC_SPOT_ROOT_CERT`` names the test CA (certs/ca.pem) that signed a certificate for the
authorities bosdyn-client asks for (``*.spot.robot``; certs/make_certs.sh).

Robot clock = local clock + `clock_skew_s`, reported through time sync as the real robot
does, so a test can check that a dance's start time was converted to the robot's clock.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from concurrent import futures
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import grpc
from bosdyn.api import (
    auth_pb2,
    auth_service_pb2_grpc,
    directory_pb2,
    directory_service_pb2_grpc,
    estop_pb2,
    estop_service_pb2_grpc,
    header_pb2,
    lease_pb2,
    lease_service_pb2_grpc,
    license_pb2,
    license_service_pb2_grpc,
    power_pb2,
    power_service_pb2_grpc,
    robot_state_pb2,
    robot_state_service_pb2_grpc,
    time_sync_pb2,
    time_sync_service_pb2_grpc,
)
from bosdyn.api.spot import choreography_sequence_pb2 as cs
from bosdyn.api.spot import choreography_service_pb2_grpc as cs_grpc

CERTS = Path(__file__).resolve().parent / "certs"
USER, PASSWORD, TOKEN = "unitac", "fake-password", "fake-token"
#: moves the fake knows, with the MoveParams oneof field each one takes (None: no parameters)
MOVES: Mapping[str, str | None] = {
    "turn_2step": "turn_params",
    "pace_2step": "pace_2step_params",
    "step": "step_params",
    "body_hold": "body_hold_params",
    "sway": "sway_params",
    "gripper": "gripper_params",
    "sit": None,
    "stand_up": None,
}
SERVICES = (
    ("auth", "bosdyn.api.AuthService", "auth.spot.robot"),
    ("directory", "bosdyn.api.DirectoryService", "api.spot.robot"),
    ("time-sync", "bosdyn.api.TimeSyncService", "api.spot.robot"),
    ("robot-state", "bosdyn.api.RobotStateService", "state.spot.robot"),
    ("robot-state-streaming", "bosdyn.api.RobotStateStreamingService", "state.spot.robot"),
    ("lease", "bosdyn.api.LeaseService", "api.spot.robot"),
    ("power", "bosdyn.api.PowerService", "power.spot.robot"),
    ("estop", "bosdyn.api.EstopService", "estop.spot.robot"),
    ("license", "bosdyn.api.LicenseService", "api.spot.robot"),
    ("choreography", "bosdyn.api.spot.ChoreographyService", "choreography.spot.robot"),
)


@dataclass
class Record:
    """What the clients did, for tests to check."""

    uploaded: list[cs.ChoreographySequence] = field(default_factory=list)
    executed: list[cs.ExecuteChoreographyRequest] = field(default_factory=list)
    leases: list[str] = field(default_factory=list)  # acquire / retain / return
    power: list[int] = field(default_factory=list)
    feature_queries: list[list[str]] = field(default_factory=list)
    state_reads: int = 0
    stream_messages: int = 0
    calls: list[str] = field(default_factory=list)


class FakeSpot:
    """The robot's state and knobs (what a test sets), shared by every servicer.

    sim: a `SimSource` of ``spot_arm`` (or anything with ``step()`` -> JointFrame and
    ``joint_names``). licensed: feature code -> enabled. stream: offer the state stream.
    stream_order: joint names in the order the stream sends them (default: the reported order;
    a different order is a robot bug the client must catch). refuse_execute: an
    ExecuteChoreographyResponse status to answer with instead of STATUS_OK.
    """

    def __init__(
        self,
        sim: Any,
        *,
        licensed: Mapping[str, bool] | None = None,
        stream: bool = True,
        stream_order: Sequence[str] | None = None,
        estopped: bool = False,
        powered: bool = True,
        clock_skew_s: float = 1000.0,
        refuse_execute: int | None = None,
        stream_rate_hz: float = 300.0,
    ) -> None:
        self.sim = sim
        self.names = tuple(sim.joint_names)
        self.licensed = dict(licensed if licensed is not None else {"choreography": True})
        self.stream = stream
        self.stream_order = tuple(stream_order) if stream_order else self.names
        self.estopped = estopped
        self.powered = powered
        self.clock_skew_s = clock_skew_s
        self.refuse_execute = refuse_execute
        self.stream_rate_hz = stream_rate_hz
        self.lock = threading.Lock()
        self.record = Record()
        self.lease: lease_pb2.Lease | None = None
        self.sequences: dict[str, cs.ChoreographySequence] = {}
        self.t0 = time.time()
        self.closed = threading.Event()

    # -- clocks and frames -------------------------------------------------------------------
    def robot_now(self) -> float:
        return time.time() + self.clock_skew_s

    def stamp(self, ts: Any, t: float | None = None) -> None:
        t = self.robot_now() if t is None else t
        ts.seconds = int(t)
        ts.nanos = int((t - int(t)) * 1e9)

    def frame(self) -> Any:
        with self.lock:
            return self.sim.step()

    def robot_t(self, sim_t: float) -> float:
        """Robot-clock time of a simulator time: the simulation started at t0."""
        return self.t0 + self.clock_skew_s + sim_t

    def header(self, resp: Any, req: Any, code: int = header_pb2.CommonError.CODE_OK) -> None:
        resp.header.request_header.CopyFrom(req.header)
        self.stamp(resp.header.request_received_timestamp)
        self.stamp(resp.header.response_timestamp)
        resp.header.error.code = code

    def robot_state(self) -> robot_state_pb2.RobotState:
        fr = self.frame()
        st = robot_state_pb2.RobotState()
        st.power_state.motor_power_state = (
            robot_state_pb2.PowerState.STATE_ON
            if self.powered
            else robot_state_pb2.PowerState.STATE_OFF
        )
        es = st.estop_states.add(
            name="hardware_estop", type=robot_state_pb2.EStopState.TYPE_HARDWARE
        )
        es.state = (
            robot_state_pb2.EStopState.STATE_ESTOPPED
            if self.estopped
            else robot_state_pb2.EStopState.STATE_NOT_ESTOPPED
        )
        ks = st.kinematic_state
        self.stamp(ks.acquisition_timestamp, self.robot_t(fr.t))
        for i, n in enumerate(self.names):
            js = ks.joint_states.add(name=n)
            js.position.value = float(fr.q[i])
            js.load.value = float(fr.tau[i])
        return st


# -- servicers (bosdyn-api's service definitions) ------------------------------------------------
class Auth(auth_service_pb2_grpc.AuthServiceServicer):
    def __init__(self, spot: FakeSpot) -> None:
        self.s = spot

    def GetAuthToken(self, request: Any, context: Any) -> Any:
        self.s.record.calls.append("auth")
        resp = auth_pb2.GetAuthTokenResponse()
        self.s.header(resp, request)
        ok = request.username == USER and request.password == PASSWORD
        resp.status = (
            auth_pb2.GetAuthTokenResponse.STATUS_OK
            if ok
            else auth_pb2.GetAuthTokenResponse.STATUS_INVALID_LOGIN
        )
        if ok:
            resp.token = TOKEN
        return resp


def _authorized(context: Any) -> bool:
    md = dict(context.invocation_metadata())
    return md.get("authorization") == f"Bearer {TOKEN}"


def _require_token(context: Any) -> None:
    if not _authorized(context):
        context.abort(grpc.StatusCode.UNAUTHENTICATED, "no valid user token")


class Directory(directory_service_pb2_grpc.DirectoryServiceServicer):
    def __init__(self, spot: FakeSpot) -> None:
        self.s = spot

    def _entries(self) -> list[directory_pb2.ServiceEntry]:
        return [
            directory_pb2.ServiceEntry(name=n, type=t, authority=a, user_token_required=True)
            for n, t, a in SERVICES
            if n != "robot-state-streaming" or self.s.stream
        ]

    def ListServiceEntries(self, request: Any, context: Any) -> Any:
        _require_token(context)
        resp = directory_pb2.ListServiceEntriesResponse(service_entries=self._entries())
        self.s.header(resp, request)
        return resp

    def GetServiceEntry(self, request: Any, context: Any) -> Any:
        _require_token(context)
        resp = directory_pb2.GetServiceEntryResponse()
        self.s.header(resp, request)
        hit = [e for e in self._entries() if e.name == request.service_name]
        if hit:
            resp.status = directory_pb2.GetServiceEntryResponse.STATUS_OK
            resp.service_entry.CopyFrom(hit[0])
        else:
            resp.status = directory_pb2.GetServiceEntryResponse.STATUS_NONEXISTENT_SERVICE
        return resp


class TimeSync(time_sync_service_pb2_grpc.TimeSyncServiceServicer):
    def __init__(self, spot: FakeSpot) -> None:
        self.s = spot

    def TimeSyncUpdate(self, request: Any, context: Any) -> Any:
        resp = time_sync_pb2.TimeSyncUpdateResponse(clock_identifier="fake-spot-clock")
        self.s.header(resp, request)
        st = resp.state
        st.status = time_sync_pb2.TimeSyncState.STATUS_OK
        skew = self.s.clock_skew_s
        st.best_estimate.clock_skew.seconds = int(skew)
        st.best_estimate.clock_skew.nanos = int((skew - int(skew)) * 1e9)
        st.best_estimate.round_trip_time.nanos = 1_000_000
        self.s.stamp(st.measurement_time)
        return resp


class RobotState(robot_state_service_pb2_grpc.RobotStateServiceServicer):
    def __init__(self, spot: FakeSpot) -> None:
        self.s = spot

    def GetRobotState(self, request: Any, context: Any) -> Any:
        _require_token(context)
        self.s.record.state_reads += 1
        resp = robot_state_pb2.RobotStateResponse(robot_state=self.s.robot_state())
        self.s.header(resp, request)
        return resp


class RobotStateStream(robot_state_service_pb2_grpc.RobotStateStreamingServiceServicer):
    def __init__(self, spot: FakeSpot) -> None:
        self.s = spot

    def GetRobotStateStream(self, request: Any, context: Any) -> Iterator[Any]:
        _require_token(context)
        if not self.s.licensed.get("robot-state-streaming", True):
            context.abort(grpc.StatusCode.PERMISSION_DENIED, "not licensed for joint control")
        order = [self.s.names.index(n) for n in self.s.stream_order]
        period = 1.0 / self.s.stream_rate_hz
        while context.is_active() and not self.s.closed.is_set():
            fr = self.s.frame()
            msg = robot_state_pb2.RobotStateStreamResponse()
            js = msg.joint_states
            self.s.stamp(js.acquisition_timestamp, self.s.robot_t(fr.t))
            js.position.extend(float(fr.q[i]) for i in order)
            js.load.extend(float(fr.tau[i]) for i in order)
            self.s.record.stream_messages += 1
            yield msg
            time.sleep(period)


class Lease(lease_service_pb2_grpc.LeaseServiceServicer):
    def __init__(self, spot: FakeSpot) -> None:
        self.s = spot

    def _result(self, resp: Any, lease: Any) -> None:
        resp.lease_use_result.status = lease_pb2.LeaseUseResult.STATUS_OK
        resp.lease_use_result.attempted_lease.CopyFrom(lease)

    def AcquireLease(self, request: Any, context: Any) -> Any:
        _require_token(context)
        self.s.record.leases.append("acquire")
        resp = lease_pb2.AcquireLeaseResponse()
        self.s.header(resp, request)
        if self.s.lease is not None:
            resp.status = lease_pb2.AcquireLeaseResponse.STATUS_RESOURCE_ALREADY_CLAIMED
            return resp
        self.s.lease = lease_pb2.Lease(resource=request.resource, epoch="fake-epoch", sequence=[1])
        resp.status = lease_pb2.AcquireLeaseResponse.STATUS_OK
        resp.lease.CopyFrom(self.s.lease)
        resp.lease_owner.client_name = "unitac"
        return resp

    TakeLease = AcquireLease

    def RetainLease(self, request: Any, context: Any) -> Any:
        _require_token(context)
        self.s.record.leases.append("retain")
        resp = lease_pb2.RetainLeaseResponse()
        self.s.header(resp, request)
        self._result(resp, request.lease)
        return resp

    def ReturnLease(self, request: Any, context: Any) -> Any:
        _require_token(context)
        self.s.record.leases.append("return")
        resp = lease_pb2.ReturnLeaseResponse()
        self.s.header(resp, request)
        self.s.lease = None
        resp.status = lease_pb2.ReturnLeaseResponse.STATUS_OK
        return resp

    def ListLeases(self, request: Any, context: Any) -> Any:
        _require_token(context)
        resp = lease_pb2.ListLeasesResponse()
        self.s.header(resp, request)
        return resp


class Power(power_service_pb2_grpc.PowerServiceServicer):
    def __init__(self, spot: FakeSpot) -> None:
        self.s = spot

    def PowerCommand(self, request: Any, context: Any) -> Any:
        _require_token(context)
        self.s.record.power.append(int(request.request))
        resp = power_pb2.PowerCommandResponse(power_command_id=1)
        self.s.header(resp, request)
        self._result(resp, request.lease)
        if self.s.estopped:
            resp.status = power_pb2.STATUS_ESTOPPED
            return resp
        self.s.powered = request.request == power_pb2.PowerCommandRequest.REQUEST_ON_MOTORS
        resp.status = power_pb2.STATUS_SUCCESS
        return resp

    def _result(self, resp: Any, lease: Any) -> None:
        resp.lease_use_result.status = lease_pb2.LeaseUseResult.STATUS_OK
        resp.lease_use_result.attempted_lease.CopyFrom(lease)

    def PowerCommandFeedback(self, request: Any, context: Any) -> Any:
        _require_token(context)
        resp = power_pb2.PowerCommandFeedbackResponse(status=power_pb2.STATUS_SUCCESS)
        self.s.header(resp, request)
        return resp


class Estop(estop_service_pb2_grpc.EstopServiceServicer):
    def __init__(self, spot: FakeSpot) -> None:
        self.s = spot

    def GetEstopSystemStatus(self, request: Any, context: Any) -> Any:
        _require_token(context)
        resp = estop_pb2.GetEstopSystemStatusResponse()
        self.s.header(resp, request)
        resp.status.stop_level = (
            estop_pb2.ESTOP_LEVEL_CUT if self.s.estopped else estop_pb2.ESTOP_LEVEL_NONE
        )
        return resp


class License(license_service_pb2_grpc.LicenseServiceServicer):
    def __init__(self, spot: FakeSpot) -> None:
        self.s = spot

    def GetLicenseInfo(self, request: Any, context: Any) -> Any:
        _require_token(context)
        resp = license_pb2.GetLicenseInfoResponse()
        self.s.header(resp, request)
        resp.license.status = license_pb2.LicenseInfo.STATUS_VALID
        resp.license.licensed_features.extend(k for k, v in self.s.licensed.items() if v)
        return resp

    def GetFeatureEnabled(self, request: Any, context: Any) -> Any:
        _require_token(context)
        codes = list(request.feature_codes)
        self.s.record.feature_queries.append(codes)
        resp = license_pb2.GetFeatureEnabledResponse()
        self.s.header(resp, request)
        for c in codes:
            resp.feature_enabled[c] = bool(self.s.licensed.get(c, False))
        return resp


class Choreography(cs_grpc.ChoreographyServiceServicer):
    def __init__(self, spot: FakeSpot) -> None:
        self.s = spot

    def _licensed(self, context: Any) -> None:
        _require_token(context)
        if not self.s.licensed.get("choreography", False):
            # the robot refuses an unlicensed client this way (the SDK example's
            # UnauthenticatedError branch)
            context.abort(grpc.StatusCode.UNAUTHENTICATED, "robot not licensed for choreography")

    def ListAllMoves(self, request: Any, context: Any) -> Any:
        self._licensed(context)
        resp = cs.ListAllMovesResponse(moves=[cs.MoveInfo(name=n) for n in MOVES])
        self.s.header(resp, request)
        return resp

    def ListAllSequences(self, request: Any, context: Any) -> Any:
        self._licensed(context)
        resp = cs.ListAllSequencesResponse(known_sequences=sorted(self.s.sequences))
        self.s.header(resp, request)
        return resp

    def UploadChoreography(self, request: Any, context: Any) -> Any:
        self._licensed(context)
        seq = request.choreography_sequence
        resp = cs.UploadChoreographyResponse()
        self.s.header(resp, request)
        problems = []
        for m in seq.moves:
            if m.type not in MOVES:
                problems.append(f"unknown move {m.type!r}")
                continue
            want, got = MOVES[m.type], m.WhichOneof("params")
            if want is not None and got != want:
                problems.append(f"move {m.type!r} takes {want}, got {got}")
        resp.warnings.extend(problems)
        if problems and not request.non_strict_parsing:
            resp.header.error.code = header_pb2.CommonError.CODE_INVALID_REQUEST
            return resp
        self.s.record.uploaded.append(seq)
        self.s.sequences[seq.name] = seq
        return resp

    def ExecuteChoreography(self, request: Any, context: Any) -> Any:
        self._licensed(context)
        self.s.record.executed.append(request)
        resp = cs.ExecuteChoreographyResponse(execution_id=len(self.s.record.executed))
        self.s.header(resp, request)
        resp.lease_use_result.status = lease_pb2.LeaseUseResult.STATUS_OK
        resp.lease_use_result.attempted_lease.CopyFrom(request.lease)
        if self.s.refuse_execute is not None:
            resp.status = self.s.refuse_execute
        elif request.choreography_sequence_name not in self.s.sequences:
            resp.status = cs.ExecuteChoreographyResponse.STATUS_INVALID_UPLOADED_CHOREOGRAPHY
        else:
            resp.status = cs.ExecuteChoreographyResponse.STATUS_OK
        return resp


class FakeSpotServer:
    """The gRPC server on 127.0.0.1 (a free port, TLS with the test certificate).

    ``with FakeSpotServer(spot) as srv:`` then connect bosdyn-client to ``srv.address`` with
    ``srv.env`` in the environment (credentials and the test root certificate)."""

    def __init__(self, spot: FakeSpot) -> None:
        self.spot = spot
        self.server = grpc.server(futures.ThreadPoolExecutor(max_workers=16))
        s = spot
        auth_service_pb2_grpc.add_AuthServiceServicer_to_server(Auth(s), self.server)
        directory_service_pb2_grpc.add_DirectoryServiceServicer_to_server(Directory(s), self.server)
        time_sync_service_pb2_grpc.add_TimeSyncServiceServicer_to_server(TimeSync(s), self.server)
        robot_state_service_pb2_grpc.add_RobotStateServiceServicer_to_server(
            RobotState(s), self.server
        )
        robot_state_service_pb2_grpc.add_RobotStateStreamingServiceServicer_to_server(
            RobotStateStream(s), self.server
        )
        lease_service_pb2_grpc.add_LeaseServiceServicer_to_server(Lease(s), self.server)
        power_service_pb2_grpc.add_PowerServiceServicer_to_server(Power(s), self.server)
        estop_service_pb2_grpc.add_EstopServiceServicer_to_server(Estop(s), self.server)
        license_service_pb2_grpc.add_LicenseServiceServicer_to_server(License(s), self.server)
        cs_grpc.add_ChoreographyServiceServicer_to_server(Choreography(s), self.server)
        creds = grpc.ssl_server_credentials(
            [((CERTS / "server.key").read_bytes(), (CERTS / "server.pem").read_bytes())]
        )
        self.port = self.server.add_secure_port("127.0.0.1:0", creds)

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    @property
    def env(self) -> dict[str, str]:
        return {
            "BOSDYN_CLIENT_USERNAME": USER,
            "BOSDYN_CLIENT_PASSWORD": PASSWORD,
            "UNITAC_SPOT_ROOT_CERT": str(CERTS / "ca.pem"),
        }

    def __enter__(self) -> FakeSpotServer:
        self.server.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.spot.closed.set()
        self.server.stop(grace=None)
