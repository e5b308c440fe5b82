"""A failed write (full disk) names the file it was writing and leaves no temporary
(issue 13, item 5: the CLI prints it as one line naming the path)."""

from __future__ import annotations

import errno
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from datasynth import JOINTS, info_for, synth_episode

from unitac.data import writer
from unitac.data.writer import atomic_write_bytes, write_episode


def _full(*a: Any, **k: Any) -> None:
    raise OSError(errno.ENOSPC, "No space left on device")  # as write(2) gives: no file name


def test_atomic_write_on_a_full_disk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(writer.os, "fsync", _full)
    with pytest.raises(OSError) as e:
        atomic_write_bytes(tmp_path / "manifest.json", b"{}")
    assert e.value.errno == errno.ENOSPC and e.value.filename == str(tmp_path / "manifest.json")
    assert list(tmp_path.iterdir()) == []


def test_episode_write_on_a_full_disk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    arr = synth_episode(np.random.default_rng(0), 10, touched=True)
    monkeypatch.setattr(writer.pq, "write_table", _full)
    with pytest.raises(OSError) as e:
        write_episode(tmp_path, arr, info_for(0, "marker", 0, 10), JOINTS)
    assert e.value.filename == str(tmp_path / "episodes" / "c0000_m000.parquet")
    assert list((tmp_path / "episodes").iterdir()) == []
