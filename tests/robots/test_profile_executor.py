"""A robot profile whose simulated executor does not fit the robot is refused when the profile
loads (naming the file and the field), not when `unitac react` first acts."""

from __future__ import annotations

from pathlib import Path

import pytest

from unitac.errors import ConfigError
from unitac.robots.profile_file import load_profile_file


def _profile(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "my robot.yaml"
    p.write_text(body)
    return p


@pytest.mark.parametrize(
    ("body", "pattern"),
    [
        (
            "builtin: fr3\nname: a\nexecutor: spot\n",
            r"my robot\.yaml: executor: executor 'spot' simulates the built-in 'spot_arm'.*"
            r"built on 'fr3'.*valid here: \[log\]",
        ),
        (
            "builtin: spot_arm\nname: b\nexecutor: franka_pick\n",
            r"my robot\.yaml: executor: executor 'franka_pick' simulates the built-in 'fr3'",
        ),
        (
            "builtin: fr3\nname: c\nactions: spot\n",
            r"my robot\.yaml: actions: executor 'franka_pick' runs 'franka' actions, not 'spot'",
        ),
    ],
)
def test_executor_that_does_not_fit_the_robot_is_refused_at_load(
    tmp_path: Path, body: str, pattern: str
) -> None:
    with pytest.raises(ConfigError, match=pattern):
        load_profile_file(_profile(tmp_path, body))


def test_executors_that_fit_load(tmp_path: Path) -> None:
    fr3 = load_profile_file(_profile(tmp_path, "builtin: fr3\nname: d\n"))
    assert (fr3.profile.executor, fr3.profile.actions) == ("franka_pick", "franka")
    spot = load_profile_file(_profile(tmp_path, "builtin: spot_arm\nname: e\nexecutor: spot\n"))
    assert spot.profile.executor == "spot"
    logged = load_profile_file(_profile(tmp_path, "builtin: fr3\nname: f\nexecutor: log\n"))
    assert logged.profile.executor == "log"
