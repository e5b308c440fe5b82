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
# About one full run in five, the interpreter segfaults *after* pytest has finished and printed
# its summary (no Python frame on the stack; extensions loaded include torch, grpc from
# bosdyn-client, pyarrow, MuJoCo and the runtime's ctypes kernel). The cause is not yet found.
# So that such a teardown crash cannot turn a passing run into exit 139 (or hide a failing one),
# the process leaves with pytest's own exit status once everything else has run.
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
