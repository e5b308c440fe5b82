"""The demo end to end at toy size, then `unitac train`, `eval` and `export` on its data."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Any

import pytest

from unitac.cli import main
from unitac.demo import DemoOptions, run_demo
from unitac.errors import UnknownNameError


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    import torch

    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("demo")
    opts = DemoOptions(
        out=out,
        robots=("fr3",),
        configurations=2,
        duration_s=0.8,
        points=1,
        epochs=2,
        methods=("paper-regression", "knn-regressor", "unitac"),
        docs=out / "docs",
        progress=True,
        augment=500,
    )
    err = io.StringIO()  # not a terminal: progress comes as lines
    with contextlib.redirect_stderr(err):
        summary = run_demo(opts, log=lambda s: None)
    summary["progress_log"] = err.getvalue()
    return out, summary


@pytest.mark.slow
def test_demo_progress_is_one_line_per_step_with_time_left(
    demo: tuple[Path, dict[str, Any]],
) -> None:
    log = demo[1]["progress_log"]
    assert "\r" not in log  # no bar frames in a log
    steps = [ln for ln in log.splitlines() if ln.startswith("demo: ")]
    # fr3: 2 collections + 4 splits x 3 methods + the bundle
    assert len(steps) == 15 and steps[-1].startswith("demo: 15/15 step (fr3 bundle); ")
    assert all("left" in ln for ln in steps) and steps[-1].endswith("about 0 s left")
    # one line per collection: the two instances and the live bundle's calibration touches
    assert sum(ln.startswith("collect: ") for ln in log.splitlines()) == 3


@pytest.mark.slow
def test_demo_writes_reports_and_bundle(demo: tuple[Path, dict[str, Any]]) -> None:
    out, summary = demo
    res = summary["robots"]["fr3"]["results"]
    assert set(res) == {"random", "configuration", "instance", "points"}
    for split in res.values():
        assert set(split) == {"paper-regression", "knn-regressor", "unitac"}
        for m in split.values():
            assert m.n_contact > 0 and 0.0 <= m.acc <= 100.0
    for name in ("report.md", "report.json", "accuracy_vs_eps_instance.png", "bundle/config.json"):
        assert (out / "fr3" / name).is_file(), name
    doc = json.loads((out / "results.json").read_text())
    assert doc["robots"]["fr3"]["meta"]["seed"] == 0
    # the bundle carries its held-out errors (region confidence of `unitac react`)
    cfg = json.loads((out / "fr3" / "bundle" / "config.json").read_text())
    assert cfg["calibration"]["kind"] == "residuals" and cfg["calibration"]["pairs"] > 0
    assert "held-out recordings" in cfg["calibration"]["source"]
    md = (out / "docs" / "results.md").read_text()
    assert "| Regression |" in md and "83.5" in md  # measured beside the published FR3 number
    assert (out / "docs" / "results" / "fr3_accuracy_vs_eps_points.png").is_file()


@pytest.mark.slow
def test_cli_train_eval_export(
    demo: tuple[Path, dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, _ = demo
    d0, d1 = str(out / "fr3" / "data_instance0"), str(out / "fr3" / "data_instance1")
    b = tmp_path / "b"
    assert (
        main(
            [
                "train",
                "--data",
                d0,
                "--data",
                d1,
                "--method",
                "unitac",
                "--split",
                "instance",
                "--epochs",
                "1",
                "--augment",
                "100",
                "--quiet",
                "--out",
                str(b),
            ]
        )
        == 0
    )
    assert (b / "model.safetensors").is_file()
    assert (
        main(
            [
                "eval",
                "--bundle",
                str(b),
                "--data",
                d0,
                "--data",
                d1,
                "--split",
                "instance",
                "--out",
                str(tmp_path / "ev"),
            ]
        )
        == 0
    )
    doc = json.loads((tmp_path / "ev" / "report.json").read_text())
    assert doc["splits"]["instance"]["unitac"]["n_contact"] > 0
    assert main(["export", "--bundle", str(b), "--onnx", str(tmp_path / "m.onnx")]) == 0
    assert (tmp_path / "m.onnx").stat().st_size > 1000
    assert main(["eval", "--bundle", str(tmp_path / "missing"), "--data", d0]) == 2
    assert "not a bundle folder" in capsys.readouterr().err


def test_demo_option_errors(tmp_path: Path) -> None:
    with pytest.raises(UnknownNameError, match="unknown demo robot 'ur5'"):
        run_demo(DemoOptions(out=tmp_path, robots=("ur5",)), log=lambda s: None)
    with pytest.raises(UnknownNameError, match="unknown method 'svm'"):
        run_demo(DemoOptions(out=tmp_path, methods=("svm",)), log=lambda s: None)
