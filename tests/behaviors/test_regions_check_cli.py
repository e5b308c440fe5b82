"""``unitac regions check``: warns for FR3's green button (link 2: two torques cannot say where
on the link a touch was), not for the red and yellow ones; bad options give one line."""

from __future__ import annotations

import pytest

from unitac.cli import main


def test_check_warns_for_the_link2_button(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["regions", "check", "--robot", "fr3", "--samples", "1500", "--touches", "4"])
    out = capsys.readouterr().out
    assert code == 0
    assert "warning: region 'green_button': the joint torques decide only" in out
    assert "warning: region 'yellow_button'" not in out
    assert "warning: region 'red_button'" not in out
    assert out.strip().splitlines()[-1].startswith("unitac regions check: ")


def test_check_refuses_bad_options(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["regions", "check", "--robot", "fr3", "--touches", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "need --touches >= 1 (got 0)" in err[0]


def test_check_refuses_a_missing_map(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["regions", "check", "--robot", "fr3", "--map", "no_such_map.yaml"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "no_such_map.yaml" in err[0]
