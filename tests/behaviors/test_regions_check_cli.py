"""``unitac regions check``: warns for the paper's green sticker, a 12 cm ball on FR3's link 2
(two torques cannot say where on the link a touch was), not for the red and yellow ones, nor
for the built-in map's green button (the whole of link 2); bad options give one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from unitac.cli import main

STICKERS = Path(__file__).resolve().parents[2] / "examples" / "maps" / "fr3_paper_stickers.yaml"
CHECK = ["regions", "check", "--robot", "fr3", "--samples", "1500", "--touches", "4"]


def test_check_warns_for_the_link2_ball(capsys: pytest.CaptureFixture[str]) -> None:
    code = main([*CHECK, "--map", str(STICKERS)])
    out = capsys.readouterr().out
    assert code == 0
    assert "warning: region 'green_button': the joint torques decide only" in out
    assert "warning: region 'yellow_button'" not in out
    assert "warning: region 'red_button'" not in out
    assert out.strip().splitlines()[-1].startswith("unitac regions check: ")


def test_builtin_map_has_no_undecidable_button(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(CHECK)
    out = capsys.readouterr().out
    assert code == 0
    assert "warning" not in out.replace("0 warning(s)", "")
    assert out.strip().splitlines()[-1] == "unitac regions check: 0 warning(s)"


def test_check_refuses_bad_options(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["regions", "check", "--robot", "fr3", "--touches", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "need --touches >= 1 (got 0)" in err[0]


def test_check_refuses_a_missing_map(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["regions", "check", "--robot", "fr3", "--map", "no_such_map.yaml"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "no_such_map.yaml" in err[0]
