"""Runs franky_cases.py in its own interpreter: franky and pylibfranka cannot be imported in one
process (both register libfranka's pybind11 types; the second import raises ImportError)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


@pytest.mark.skipif(
    importlib.util.find_spec("franky") is None,
    reason="franky-control not installed (pip install 'unitac[franka]')",
)
def test_franky_cases_in_their_own_interpreter() -> None:
    env = dict(os.environ, PYTHONFAULTHANDLER="1")
    r = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "franky_cases.py"],
        cwd=HERE,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert " passed" in r.stdout and "failed" not in r.stdout
