"""Shared fixtures. Tests are offline and seeded."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from unitac.robots import RobotModel, load_robot

os.environ.setdefault("MUJOCO_GL", "disable")

REPO = Path(__file__).resolve().parents[1]
SHARED_ROBOTS = REPO.parent / "shared" / "robots"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def fr3() -> RobotModel:
    """The built-in Franka FR3, loaded once per run (RobotModel's state is only scratch: every
    call sets the joint positions it reads, and the simulator works on copies of its model)."""
    return load_robot("fr3")


@pytest.fixture(scope="session")
def spot() -> RobotModel:
    """The built-in Spot with arm, loaded once per run."""
    return load_robot("spot_arm")


@pytest.fixture(scope="session")
def shared_robots() -> Path:
    """The official FR3/Spot descriptions beside the checkout; skip when absent."""
    if not SHARED_ROBOTS.is_dir():
        pytest.skip(f"official robot descriptions not found at {SHARED_ROBOTS}")
    return SHARED_ROBOTS


# --- Interpreter teardown --------------------------------------------------------------------
# About one full run in five, the interpreter segfaulted *after* pytest had finished and printed
# its summary (no Python frame on the stack; extensions loaded include torch, grpc from
# bosdyn-client, pyarrow, MuJoCo and the runtime's ctypes kernel).
# Found (session 12): three Spot tests left bosdyn-client's token-refresh and time-sync threads
# running, and one an open gRPC state stream, into interpreter shutdown (a thread list at
# pytest_unconfigure showed them; the open stream's call object was destroyed after grpc's
# module globals: "Exception ignored in _Rendezvous.__del__ ... 'NoneType' object has no
# attribute 'StatusCode'"). Background threads and calls that outlive their channel at shutdown
# are a known way to crash grpc. Fixed: a Spot login or session refused after login now stops
# those threads (sources/spot.py `login`, behaviors/spot.py `connect_choreography`;
# tests/sources/test_spot_client_threads.py), and the stream test closes its source. A full
# run then still ended with three viewers' region-sampling threads (daemons doing about a
# second of MuJoCo work each) alive; they are no longer daemons, so the interpreter waits for
# them instead of finalizing under them (the viewer tests alone now leave no thread at
# unconfigure; the one full run, before this change, exited 0 with UNITAC_TEST_NORMAL_EXIT=1
# and left only those three). That this was *the*
# crash is not proven (it was seen 1 run in 5; no full run was repeated to show it gone), so
# the guard stays: the process leaves with pytest's own exit status once everything else has run
# (UNITAC_TEST_NORMAL_EXIT=1 turns it off, to look for the crash).
_EXIT_STATUS: list[int] = []


@pytest.hookimpl(trylast=True)
def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    _EXIT_STATUS.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config: pytest.Config) -> None:
    if _EXIT_STATUS and os.environ.get("UNITAC_TEST_NORMAL_EXIT") != "1":
        import sys

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS[-1])
