"""``unitac view --host`` beyond loopback needs ``--allow-remote`` and warns (issue 13, item 6):
the viewer has no authentication and serves controls."""

from __future__ import annotations

import pytest

from unitac.cli import main
from unitac.cli._common import is_loopback


def test_remote_host_is_refused_without_allow_remote(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["view", "--robot", "fr3", "--host", "0.0.0.0", "--port", "0", "--seconds", "0"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("unitac view: error: host: --host 0.0.0.0 would serve the viewer")
    assert "add --allow-remote" in err and err.count("\n") == 1


def test_allow_remote_serves_and_warns(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["view", "--robot", "fr3", "--host", "0.0.0.0", "--allow-remote"]
    assert main([*argv, "--port", "0", "--seconds", "0"]) == 0
    cap = capsys.readouterr()
    assert "unitac view: warning: listening on 0.0.0.0: anyone who can reach" in cap.err
    assert "browse view) at http://" in cap.out


@pytest.mark.parametrize(
    ("host", "local"),
    [
        ("127.0.0.1", True),
        ("127.0.1.1", True),
        ("::1", True),
        ("localhost", True),
        ("0.0.0.0", False),
        ("::", False),
        ("192.168.1.20", False),
        ("lab-pc", False),
    ],
)
def test_loopback(host: str, local: bool) -> None:
    assert is_loopback(host) is local
