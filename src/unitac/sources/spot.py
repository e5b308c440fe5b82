"""Boston Dynamics Spot joint states through bosdyn-client (``pip install 'unitac[spot]'``).

Polls `RobotStateClient.get_robot_state()` at the configured rate and reads
``robot_state.kinematic_state.joint_states``: each `JointState` has ``name``, ``position``
(rad, a DoubleValue) and ``load`` (Nm, a DoubleValue; the motor-current torque estimate). Joints
are mapped by name onto the model's order (SDK names: ``fl.hx`` ... ``arm0.f1x``). Time is the
state's ``kinematic_state.acquisition_timestamp`` (robot clock) when set.

Authentication: the usual bosdyn environment variables ``BOSDYN_CLIENT_USERNAME`` and
``BOSDYN_CLIENT_PASSWORD``.

Address: ``host`` (the robot's TLS port 443) or ``host:port``. The robot's certificate is checked
against the Boston Dynamics root bundled with bosdyn-client, or against the PEM file(s) that
``UNITAC_SPOT_ROOT_CERT`` names (a glob): that is how the tests point the real bosdyn-client at
the local fake robot (tests/sources/spot_server), whose test CA signs a certificate for the
authorities bosdyn-client asks for (``*.spot.robot``).

`open_spot_source` prefers the joint-state stream (`unitac.sources.spot_stream`) where the robot
offers it and falls back to polling (this module's `SpotSource`).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import DependencyError, SourceError
from ..robots.model import RobotModel
from ..types import JointFrame
from ._polling import Clock, PolledSource, RateLimiter, SystemClock

log = logging.getLogger("unitac.sources.spot")

ENV_USER = "BOSDYN_CLIENT_USERNAME"
ENV_PASSWORD = "BOSDYN_CLIENT_PASSWORD"
ENV_ROOT_CERT = "UNITAC_SPOT_ROOT_CERT"


def bosdyn_error_line(what: str, e: BaseException) -> str:
    """One line for a bosdyn error: what was being done, the error's kind, its message, and
    for the kinds a user can fix, how (licence, lease, connection, login)."""
    text = " ".join(str(e).split()) or type(e).__name__
    kind = type(e).__name__
    hint = ""
    if kind in ("UnauthenticatedError", "LicenseError"):
        hint = " (is the robot licensed for this? unitac checks LicenseClient first)"
    elif kind in ("LeaseUseError", "LeaseError", "NoSuchLease", "ResourceAlreadyClaimedError"):
        hint = " (take the body lease: release it on the tablet first)"
    elif kind in ("UnableToConnectToRobotError", "TimedOutError", "RetryableUnavailableError"):
        hint = " (check the network to the robot and the address)"
    elif kind == "InvalidLoginError":
        hint = f" (check {ENV_USER} / {ENV_PASSWORD})"
    return f"{what}: {kind}: {text}{hint}"


def split_address(address: str) -> tuple[str, int | None]:
    """``host`` -> (host, None); ``host:port`` -> (host, port). Raises `SourceError`."""
    host, sep, port = address.rpartition(":")
    if not sep or not host or "]" in port:
        return address, None
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise SourceError(f"Spot address {address!r}: port {port!r} is not a number in 1..65535")
    return host, int(port)


def login(address: str, *, client_name: str = "unitac", clients: Sequence[Any] = ()) -> Any:
    """Log in to Spot at `address` (``host`` or ``host:port``) with the environment
    credentials and establish time sync; returns the ``bosdyn.client.Robot``.

    clients: extra service client classes to register (e.g. ChoreographyClient). Every
    bosdyn error becomes a one-line `SourceError`."""
    try:
        import bosdyn.client
    except ImportError:
        raise DependencyError("bosdyn.client", "spot") from None
    user, password = os.environ.get(ENV_USER), os.environ.get(ENV_PASSWORD)
    if not user or not password:
        raise SourceError(f"set {ENV_USER} and {ENV_PASSWORD} to log in to Spot at {address!r}")
    host, port = split_address(address)
    cert = os.environ.get(ENV_ROOT_CERT) or None
    try:
        sdk = bosdyn.client.create_standard_sdk(client_name, cert_resource_glob=cert)
    except OSError as e:
        raise SourceError(f"{ENV_ROOT_CERT}={cert!r}: {e}") from None
    for cls in clients:  # not through create_standard_sdk, which appends to the SDK's own list
        sdk.register_service_client(cls)
    robot = None
    try:
        robot = sdk.create_robot(host)
        if port is not None:
            robot.update_secure_channel_port(port)
        robot.authenticate(user, password, timeout=10)
        robot.time_sync.wait_for_sync(timeout_sec=10)
    except Exception as e:  # bosdyn raises many error types; report them as one line
        # a login that got half way has started the token and time-sync threads: stop them,
        # or they call into gRPC while the interpreter shuts down
        disconnect(robot)
        raise SourceError(bosdyn_error_line(f"cannot log in to Spot at {address!r}", e)) from e
    return robot


def joint_frame_from_state(
    state: Any, joint_names: Sequence[str], *, t_fallback: float = 0.0
) -> JointFrame:
    """A `JointFrame` from a `bosdyn.api.robot_state_pb2.RobotState`, joints in `joint_names`
    order. Raises `SourceError` naming a joint the robot did not report (and those it did)."""
    js = state.kinematic_state.joint_states
    by_name = {j.name: j for j in js}
    missing = [n for n in joint_names if n not in by_name]
    if missing:
        raise SourceError(
            f"Spot robot state lacks joints {missing}; it reports: [{', '.join(sorted(by_name))}]"
        )
    q = np.array([by_name[n].position.value for n in joint_names], dtype=np.float64)
    tau = np.array([by_name[n].load.value for n in joint_names], dtype=np.float64)
    ts = state.kinematic_state.acquisition_timestamp
    t = ts.seconds + ts.nanos * 1e-9 if (ts.seconds or ts.nanos) else t_fallback
    return JointFrame(t=float(t), q=q, tau=tau)


def disconnect(robot: Any) -> None:
    """Stop a logged-in robot's background threads (time sync, token refresh) and close its
    channels. Safe to call twice; never raises (it runs on the way out)."""
    if robot is None:
        return
    try:
        robot.__exit__(None, None, None)
        robot.shutdown()
    except Exception as e:  # a connection already gone
        log.debug("Spot disconnect: %s", e)


def connect_state_client(hostname: str, *, client_name: str = "unitac") -> tuple[Any, Any]:
    """Log in to Spot at `hostname` with the environment credentials; returns
    (robot, RobotStateClient)."""
    from bosdyn.client.robot_state import RobotStateClient, RobotStateStreamingClient

    robot = login(hostname, client_name=client_name, clients=[RobotStateStreamingClient])

    try:
        client = robot.ensure_client(RobotStateClient.default_service_name)
    except Exception as e:
        raise SourceError(bosdyn_error_line(f"no robot-state service at {hostname!r}", e)) from e
    return robot, client


class SpotSource(PolledSource):
    """Spot joint states at `rate_hz` [Hz] (the paper records at 60 Hz).

    client: anything with ``get_robot_state()`` returning a RobotState (tests pass a fake built
    on the SDK's messages); default: log in to `hostname`. clock: injected for tests.
    """

    def __init__(
        self,
        robot: RobotModel | Sequence[str],
        *,
        hostname: str | None = None,
        rate_hz: float = 60.0,
        client: Any | None = None,
        clock: Clock | None = None,
    ) -> None:
        names = robot.joint_names if isinstance(robot, RobotModel) else tuple(robot)
        self.joint_names = tuple(names)
        self.rate_hz = float(rate_hz)
        self.hostname = hostname
        self.clock: Clock = clock or SystemClock()
        self.limiter = RateLimiter(self.rate_hz, clock=self.clock, name="spot state poll")
        self._robot: Any = None
        if client is None:
            if not hostname:
                raise SourceError("SpotSource needs a hostname (or a state client)")
            self._robot, client = connect_state_client(hostname)
        self.client = client
        self._closed = False

    def read(self) -> JointFrame:
        """One poll of the robot state."""
        try:
            state = self.client.get_robot_state()
        except Exception as e:  # bosdyn RpcError and subclasses
            raise SourceError(bosdyn_error_line("Spot robot state poll failed", e)) from e
        return joint_frame_from_state(state, self.joint_names, t_fallback=self.clock.now())

    def close(self) -> None:
        super().close()
        disconnect(self._robot)
        self._robot = None

    def metadata(self) -> dict[str, Any]:
        return {
            "kind": "spot",
            "hostname": self.hostname,
            "rate_hz": self.rate_hz,
            "api": "bosdyn RobotStateClient.get_robot_state kinematic_state.joint_states",
            "mode": "polling",
            "tau": "JointState.load (motor-current torque estimate) [Nm]",
        }
