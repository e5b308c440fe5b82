"""Two collectors on one folder, a dead collector's lock and files, episodes lost from disk,
and `collect --out` into a folder that is not a dataset (issue 13, items 1-3)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from fake_sim import FakeSim

from unitac.collect import (
    CollectionConfig,
    CollectionObserver,
    CollectionSession,
    ProtocolSpec,
    SimRecorder,
)
from unitac.data import load_dataset
from unitac.data.lock import LOCK_FILE, DatasetLock, read_holder, verify_lock
from unitac.data.writer import host_name, remove_stale_temporaries, temp_prefix
from unitac.errors import DatasetError, DatasetLockedError, OutputFolderError
from unitac.robots import MarkerSet, RobotModel

REPO = Path(__file__).resolve().parents[2]
SPEC = ProtocolSpec("test", configurations=2, rate_hz=30.0, duration_s=0.3, points=0)


class Messages(CollectionObserver):
    def __init__(self) -> None:
        self.lines: list[str] = []

    def on_message(self, text: str) -> None:
        self.lines.append(text)


def _session(
    fr3: RobotModel, markers: MarkerSet, out: Path, *, seed: int = 0, **kw: Any
) -> CollectionSession:
    rec = SimRecorder(FakeSim(fr3, rate_hz=SPEC.rate_hz, seed=seed))
    cfg = CollectionConfig(out=out, spec=SPEC, markers=markers, seed=seed, source="sim")
    return CollectionSession(fr3, rec, cfg, **kw)


def _holder_process(folder: Path) -> subprocess.Popen[str]:
    """Another process that takes the folder's lock, writes a temporary, and waits."""
    code = (
        "import sys, time, pathlib; from unitac.data.lock import DatasetLock; "
        "from unitac.data.writer import temp_prefix; d = pathlib.Path(sys.argv[1]); "
        "lk = DatasetLock(d, command='unitac collect --out other'); lk.acquire(); "
        "(d / 'episodes').mkdir(parents=True, exist_ok=True); "
        "(d / 'episodes' / (temp_prefix('c0000_m000.parquet') + 'x')).write_bytes(b'half'); "
        "print('locked', flush=True); time.sleep(60)"
    )
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(folder)], stdout=subprocess.PIPE, text=True, env=env
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
    return proc


def test_second_collector_is_refused_then_takes_over_a_dead_lock(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    out = tmp_path / "d"
    proc = _holder_process(out)
    try:
        tmp_live = next((out / "episodes").glob(".tmp*"))
        with pytest.raises(DatasetLockedError) as err:
            _session(fr3, fr3_markers, out).run()
        msg = str(err.value)
        assert (
            f"pid {proc.pid} on host {host_name()}" in msg and "unitac collect --out other" in msg
        )
        assert "\n" not in msg
        # the refused collector touched nothing: the live writer's temporary is still there
        assert tmp_live.exists() and not (out / "manifest.json").exists()
        assert remove_stale_temporaries(out / "episodes") == 0  # its writer runs
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    # the holder died (SIGKILL): its lock is taken over with a message, its temporary cleaned
    obs = Messages()
    summary = _session(fr3, fr3_markers, out, observer=obs).run()
    assert summary.recorded == 2 * (1 + len(fr3_markers))
    assert any(f"took over the lock left by pid {proc.pid}" in m for m in obs.lines), obs.lines
    assert not tmp_live.exists()
    # released at the end: the file stays (never unlinked) but names nobody
    assert (out / LOCK_FILE).exists() and read_holder(out) is None


def test_lock_in_one_process_and_worker_token(tmp_path: Path) -> None:
    a = DatasetLock(tmp_path / "d", command="first")
    assert a.acquire() == []
    with pytest.raises(DatasetLockedError, match=r"pid \d+ on host .*first"):
        DatasetLock(tmp_path / "d").acquire()
    # a worker of the holder checks the token; a stranger's token is refused
    verify_lock(tmp_path / "d", a.token)
    with pytest.raises(DatasetLockedError, match="no longer holds the dataset lock"):
        verify_lock(tmp_path / "d", "0" * 16)
    a.release()
    with pytest.raises(DatasetLockedError):
        verify_lock(tmp_path / "d", a.token)
    b = DatasetLock(tmp_path / "d")
    assert b.acquire() == []  # a clean release leaves nothing to take over
    b.release()


def test_temporaries_of_live_and_other_hosts_are_kept(tmp_path: Path) -> None:
    mine = tmp_path / (temp_prefix("a.parquet") + "x")  # this process: alive
    other_host = tmp_path / ".tmp~1~some-other-host~a.parquet.x"
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    gone = tmp_path / f".tmp~{int(dead.stdout)}~{host_name()}~a.parquet.x"
    for p in (mine, other_host, gone):
        p.write_bytes(b"x")
    assert remove_stale_temporaries(tmp_path) == 1
    assert mine.exists() and other_host.exists() and not gone.exists()


def test_missing_episode_is_an_error_on_load_and_recorded_on_resume(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    out = tmp_path / "d"
    _session(fr3, fr3_markers, out).run()
    victim = out / "episodes" / "c0001_m001.parquet"
    victim.unlink()
    for cache in (True, False):
        with pytest.raises(DatasetError, match=r"manifest.json.*episodes/c0001_m001.parquet"):
            load_dataset(out, cache=cache)
    obs = Messages()
    summary = _session(fr3, fr3_markers, out, observer=obs).run()
    assert summary.recorded == 1 and victim.is_file()
    assert any("c0001_m001" in m and "recording them again" in m for m in obs.lines)
    assert len(load_dataset(out).episodes) == 2 * (1 + len(fr3_markers))


def test_collect_refuses_a_folder_that_is_not_a_dataset(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    out = tmp_path / "home"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    with pytest.raises(OutputFolderError, match=r"not unitac output.*thesis.tex"):
        _session(fr3, fr3_markers, out).run()
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]
    # and a bundle folder is not a dataset either
    b = tmp_path / "bundle"
    b.mkdir()
    (b / "config.json").write_text('{"format": "unitac.bundle"}')
    with pytest.raises(OutputFolderError, match="holds a unitac bundle"):
        _session(fr3, fr3_markers, b).run()


def test_collect_never_records_over_another_tools_episodes(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    out = tmp_path / "d"
    _session(fr3, fr3_markers, out).run()
    (out / "manifest.json").unlink()  # now it looks like a folder another tool wrote
    before = {p.name: p.stat().st_mtime_ns for p in (out / "episodes").iterdir()}
    with pytest.raises(OutputFolderError, match=r"holds episodes but no manifest\.json"):
        _session(fr3, fr3_markers, out).run()
    assert {p.name: p.stat().st_mtime_ns for p in (out / "episodes").iterdir()} == before
    assert len(load_dataset(out).episodes) == len(before)  # and it still loads
