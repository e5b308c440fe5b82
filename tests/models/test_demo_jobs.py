"""``unitac demo --jobs``: both robots at once in worker processes give the same files as one
after the other; a worker's error is one line; the per-stage times of each robot."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from unitac.cli import main
from unitac.demo import DemoOptions, RemoteTraceback, StageClock, run_demo, worker_failure
from unitac.errors import UniTacError

#: JSON keys that hold durations [s] or clock stamps (differ from run to run): the reports'
#: times, the bundle's training ``seconds``, a manifest's ``started``, a folder marker's ``time``
TIMING_KEYS = {
    "collect_s",
    "robot_s",
    "train_s",
    "stages",
    "timing_s",
    "extra_collect_s",
    "seconds",
    "started",
    "time",
}
#: the frames cache's validity hash: of the episode files' mtimes and inodes (loader._fingerprint)
FINGERPRINT = re.compile(rb'"fingerprint": "[0-9a-f]{64}"')


def _strip(doc: Any) -> Any:
    """`doc` without its timing keys (recursively) and without the demo's ``jobs`` option."""
    if isinstance(doc, dict):
        return {k: _strip(v) for k, v in doc.items() if k not in TIMING_KEYS | {"jobs"}}
    if isinstance(doc, list):
        return [_strip(v) for v in doc]
    return doc


def _files(root: Path) -> dict[str, Path]:
    return {p.relative_to(root).as_posix(): p for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The tiny demo of both robots with --jobs 1 and --jobs 2 (fixed episode time stamps)."""
    import torch

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("jobs")
    base = DemoOptions(
        robots=("fr3", "spot_arm"),
        configurations=2,
        duration_s=0.6,
        points=1,
        epochs=1,
        methods=("paper-regression", "unitac"),
        splits=("configuration",),
        progress=False,
        augment=200,
    )
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SOURCE_DATE_EPOCH", "1700000000")  # the workers inherit it
        logs: dict[int, list[str]] = {1: [], 2: []}
        for jobs in (1, 2):
            run_demo(replace(base, out=root / f"jobs{jobs}", jobs=jobs), log=logs[jobs].append)
        yield {"root": root, "logs": logs}


@pytest.mark.slow
def test_jobs_2_writes_the_same_files_as_jobs_1(runs: dict[str, Any]) -> None:
    one, two = runs["root"] / "jobs1", runs["root"] / "jobs2"
    f1, f2 = _files(one), _files(two)
    assert set(f1) == set(f2)
    assert {"fr3/bundle/model.safetensors", "spot_arm/bundle/model.safetensors"} <= set(f1)
    differ = []
    for rel, p1 in f1.items():
        b1, b2 = p1.read_bytes(), f2[rel].read_bytes()
        if rel.endswith(".json"):  # paths name the output folder; times differ
            t1 = b1.decode().replace(str(one), "OUT")
            t2 = b2.decode().replace(str(two), "OUT")
            same = _strip(json.loads(t1, parse_constant=str)) == _strip(
                json.loads(t2, parse_constant=str)
            )
        elif rel == "results.md":  # the total and per-robot times in its text
            t1, t2 = (re.sub(r"[\d.]+ s\b", "T s", b.decode()) for b in (b1, b2))
            same = t1 == t2
        elif rel.endswith("cache/frames.arrow"):  # the same frames; the hash of file stats
            same = FINGERPRINT.sub(b"", b1) == FINGERPRINT.sub(b"", b2)
        else:  # episodes, tensors, reports, curves: byte for byte
            same = b1 == b2
        if not same:
            differ.append(rel)
    assert differ == []


@pytest.mark.slow
def test_jobs_2_log_lines_are_whole_and_prefixed(runs: dict[str, Any]) -> None:
    lines = [ln for text in runs["logs"][2] for ln in text.split("\n")]
    rest = [ln for ln in lines if not re.match(r"\[(fr3|spot_arm)\]( |$)", ln)]
    assert rest[0].startswith("unitac demo: fr3, spot_arm at once (2 worker processes)")
    assert all(ln.startswith("unitac demo:") or ln.startswith("   stage ") for ln in rest)
    for robot in ("fr3", "spot_arm"):
        ours = [ln for ln in lines if ln.startswith(f"[{robot}]")]
        assert any(f"== {robot}:" in ln for ln in ours)
        assert any("stage (wall / CPU s)" in ln for ln in ours)
        assert any("dataset " in ln for ln in ours)  # the collector's own lines, prefixed


@pytest.mark.slow
def test_report_keeps_each_stage_time(runs: dict[str, Any]) -> None:
    doc = json.loads((runs["root"] / "jobs2" / "results.json").read_text())
    for robot in ("fr3", "spot_arm"):
        stages = doc["robots"][robot]["meta"]["stages"]
        names = [st["stage"] for st in stages]
        assert names[:2] == ["collect instance 0", "collect instance 1"]
        for want in (
            "configuration/unitac train",
            "configuration/unitac eval",
            "live bundle train",
            "calibration: whole-surface pairs",
            "report + plots",
        ):
            assert want in names
        assert all(st["wall_s"] >= 0 and st["cpu_s"] >= 0 for st in stages)
    rep = json.loads((runs["root"] / "jobs2" / "fr3" / "report.json").read_text())
    assert "report + plots" not in [st["stage"] for st in rep["meta"]["stages"]]  # after it


def test_a_worker_error_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["demo", "--configurations", "1", "--jobs", "2", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the demo needs at least 2 configurations" in err[0]
    assert re.search(r"error: (fr3|spot_arm): ", err[0]), err[0]
    with pytest.raises(UniTacError) as info:  # --debug: the worker's traceback as the cause
        main(["--debug", *args, "--out", str(tmp_path / "b")])
    assert isinstance(info.value.__cause__, RemoteTraceback)
    assert "Traceback" in str(info.value.__cause__) and "_sizes" in str(info.value.__cause__)


def test_a_worker_bug_is_one_line_with_its_traceback_behind() -> None:
    err = worker_failure("fr3", "KeyError: 'x'", False, "Traceback (most recent call last):\n")
    assert isinstance(err, RuntimeError) and not isinstance(err, UniTacError)
    assert str(err) == "fr3 demo worker failed: KeyError: 'x'"
    assert "Traceback" in str(err.__cause__)
    ours = worker_failure("spot_arm", "bad field", True, "tb")
    assert isinstance(ours, UniTacError) and str(ours) == "spot_arm: bad field"


def test_jobs_option_refuses_zero(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--jobs", "0", "--out", str(tmp_path / "x")]) == 2
    assert "--jobs" in capsys.readouterr().err and not (tmp_path / "x").exists()


def test_stage_clock_records_each_stage_and_sums_the_short_ones() -> None:
    clock = StageClock()
    with clock.stage("a"):
        sum(i * i for i in range(20000))
    with pytest.raises(ValueError), clock.stage("b"):
        raise ValueError("recorded anyway")
    assert [st["stage"] for st in clock.stages] == ["a", "b"]
    assert all(st["wall_s"] >= 0 and st["cpu_s"] >= 0 for st in clock.stages)
    clock.stages[:] = [
        {"stage": "big", "wall_s": 12.5, "cpu_s": 10.25},
        {"stage": "s1", "wall_s": 0.25, "cpu_s": 0.5},
        {"stage": "s2", "wall_s": 0.5, "cpu_s": 0.25},
    ]
    lines = clock.lines(min_wall_s=1.0)
    assert len(lines) == 3 and lines[1].split()[1:] == ["big", "12.5", "/", "10.2"]
    assert lines[2].split()[-3:] == ["0.8", "/", "0.8"] and "2 stages under 1 s" in lines[2]


def test_a_dead_worker_stops_the_demo_with_one_line() -> None:
    from unitac.demo import _check_alive

    class Proc:  # what `_check_alive` reads of a multiprocessing.Process
        def __init__(self, pid: int, exitcode: int | None) -> None:
            self.pid, self.exitcode = pid, exitcode

    _check_alive({"fr3": Proc(11, None)})  # still running: nothing to say
    with pytest.raises(UniTacError) as info:
        _check_alive({"fr3": Proc(11, None), "spot_arm": Proc(12, -9)})
    text = str(info.value)
    assert "\n" not in text and text.startswith("spot_arm: the demo worker (pid 12) died")
    assert "signal SIGKILL" in text and "run the same command again to resume" in text


@pytest.mark.slow
def test_the_cell_classifier_is_fitted_where_the_bundle_has_generated_frames(
    runs: dict[str, Any],
) -> None:
    """FR3's live bundle trains on generated frames: the demo fits its surface-cell classifier
    (`unitac.cells_fit`); Spot's has none (its markers do not cover the surface): no cells."""
    root = runs["root"] / "jobs1"
    fr3 = json.loads((root / "fr3/bundle/config.json").read_text())
    spot = json.loads((root / "spot_arm/bundle/config.json").read_text())
    assert fr3["augment"]["frames"] > 0 and "cells" in fr3
    assert spot["augment"]["frames"] == 0 and "cells" not in spot
    assert any("[fr3]" in ln and "surface-cell classifier" in ln for ln in runs["logs"][2])
    assert not any("[spot_arm]" in ln and "surface-cell" in ln for ln in runs["logs"][2])
