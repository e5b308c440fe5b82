"""The session manifest (resume bookkeeping), and the train/test splits of loaded datasets."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from datasynth import make_dataset

from unitac.data import Manifest, load_dataset, load_datasets
from unitac.errors import ConfigError, DatasetError
from unitac.models.frames import LabeledFrames
from unitac.models.splits import SPLITS, make_split


def test_manifest_roundtrip_and_forget(tmp_path: Path) -> None:
    fp = {"robot": "toy", "seed": 3, "joints": ("a", "b")}
    m = Manifest.open(tmp_path, fp)
    assert m.done == {}
    m.mark_done("c0000_none", n_frames=10)
    m.mark_done("c0000_m000", n_frames=12)
    again = Manifest.open(tmp_path, fp)
    assert again.is_done("c0000_none") and again.done["c0000_m000"] == 12
    assert again.forget(["c0000_m000", "c9999_none"]) == ["c0000_m000"]
    assert not Manifest.open(tmp_path, fp).is_done("c0000_m000")


def test_manifest_other_parameters_refused(tmp_path: Path) -> None:
    Manifest.open(tmp_path, {"robot": "toy", "seed": 3})
    with pytest.raises(ConfigError, match="seed: was 3, now 4") as e:
        Manifest.open(tmp_path, {"robot": "toy", "seed": 4})
    assert "manifest.json" in str(e.value) and "--out" in str(e.value)


def test_manifest_bad_files(tmp_path: Path) -> None:
    p = tmp_path / "manifest.json"
    p.write_text("{")
    with pytest.raises(DatasetError, match="not valid JSON"):
        Manifest.load(p)
    p.write_text(json.dumps({"format": "x"}))
    with pytest.raises(DatasetError, match="not a unitac manifest"):
        Manifest.load(p)
    p.write_text(json.dumps({"format": "unitac.manifest", "version": 7}))
    with pytest.raises(DatasetError, match="manifest version 7 is not supported"):
        Manifest.load(p)


@pytest.fixture
def two_instances(tmp_path: Path):  # type: ignore[no-untyped-def]
    make_dataset(tmp_path / "a", instance=0, seed=1, configurations=5)
    make_dataset(tmp_path / "b", instance=1, seed=2, configurations=2)
    return load_datasets([tmp_path / "a", tmp_path / "b"])


def test_splits_of_loaded_datasets(two_instances, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Datasets loaded from disk split as unitac.models.splits says (its own tests cover each
    split in detail): held-out configurations share no posture with training, instance 1 is
    only tested on, point episodes only tested on; a dataset without them names the fix."""
    f = two_instances
    assert isinstance(f, LabeledFrames)  # the loader gives the models' frame type
    for name in SPLITS:
        s = make_split(f, name, seed=1)
        assert s.test.size and s.train.size and not np.intersect1d(s.train, s.test).size
        assert (f.instance[s.train] == 0).all() and (f.kind[s.train] != "point").all()
    s = make_split(f, "configuration", seed=0)
    assert set(f.configuration[s.test]).isdisjoint(f.configuration[s.train])
    assert (f.instance[make_split(f, "instance").test] == 1).all()
    s = make_split(f, "points")
    assert (f.kind[s.test] == "point").all() and (f.marker[s.test] == -1).all()
    make_dataset(tmp_path / "nop", points=0)
    one = load_dataset(tmp_path / "nop").arrays()
    with pytest.raises(DatasetError, match="needs 'point' episodes of instance 0"):
        make_split(one, "points")
    with pytest.raises(DatasetError, match="needs frames of robot instance 1"):
        make_split(one, "instance")
