"""The bundle config is a typed schema; weights are checked against it (issue 13, item 5):
missing keys, wrong types, unknown keys, NaN/inf weights, a KNN table of the wrong shape, and
a full disk while saving each give one line naming the file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from safetensors.numpy import load_file, save_file

from unitac.errors import BundleError
from unitac.models.bundle import Bundle
from unitac.models.frames import LabeledFrames
from unitac.models.schema import BUNDLE_KEYS, check_config
from unitac.models.train import TrainOptions, train
from unitac.robots.model import RobotModel

FAST = TrainOptions(epochs=2, augment=0, surface_points=50)


@pytest.fixture(scope="module")
def bundles(
    arm: RobotModel, arm_frames: LabeledFrames, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Path]:
    sub = arm_frames.subset(np.arange(0, len(arm_frames), 4))
    root = tmp_path_factory.mktemp("bundles")
    return {
        m: train(m, sub, robot=arm, options=FAST).save(root / m)
        for m in ("knn-regressor", "knn-classifier", "paper-regression", "unitac", "model-based")
    }


def _copy(src: Path, dst: Path, *, config: Any = None, tensors: Any = None) -> Path:
    dst.mkdir()
    cfg = json.loads((src / "config.json").read_text())
    (dst / "config.json").write_text(json.dumps(config(cfg) if config else cfg))
    t = dict(load_file(str(src / "model.safetensors")))
    save_file(tensors(t) if tensors else t, str(dst / "model.safetensors"))
    return dst


def test_every_method_loads(bundles: dict[str, Path]) -> None:
    for method, path in bundles.items():
        assert Bundle.load(path).method == method


@pytest.mark.parametrize("key", ["joint_names", "features", "robot", "output"])
def test_missing_key(bundles: dict[str, Path], tmp_path: Path, key: str) -> None:
    p = _copy(
        bundles["unitac"], tmp_path / "b", config=lambda c: {k: v for k, v in c.items() if k != key}
    )
    with pytest.raises(BundleError, match=rf"config.json: missing key '{key}'"):
        Bundle.load(p)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("joint_names", "fr3_joint1", r"'joint_names': has type str; valid: list"),
        ("joint_names", ["a", "a", "b", "c"], "distinct names"),
        ("features", [{"kind": "torque"}], "unknown feature kind 'torque'"),
        ("robot", 3, "'robot': has type int"),
        ("contact_radius", float("nan"), "finite number > 0"),
        ("colour", {}, r"unknown key 'colour'; valid keys: \["),
    ],
)
def test_wrong_values(
    bundles: dict[str, Path], tmp_path: Path, key: str, value: Any, message: str
) -> None:
    p = _copy(bundles["knn-regressor"], tmp_path / "b", config=lambda c: {**c, key: value})
    with pytest.raises(BundleError, match=message) as e:
        Bundle.load(p)
    assert "config.json" in str(e.value) and "\n" not in str(e.value)


def test_robot_entry_may_be_a_name_or_an_object(bundles: dict[str, Path], tmp_path: Path) -> None:
    obj = {"name": "toy_arm", "profile": {"base": "fixed"}, "model_file": "robot.xml"}
    p = _copy(bundles["knn-regressor"], tmp_path / "b", config=lambda c: {**c, "robot": obj})
    assert Bundle.load(p).config["robot"] == obj
    with pytest.raises(BundleError, match="needs a string 'name'"):
        check_config({**Bundle.load(p).config, "robot": {"profile": {}}}, source="c")


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_or_inf_weights_are_refused(
    bundles: dict[str, Path], tmp_path: Path, bad: float
) -> None:
    def poison(t: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        w = t["trunk.0.weight"].copy()
        w[0, 0] = bad
        return {**t, "trunk.0.weight": w}

    p = _copy(bundles["paper-regression"], tmp_path / "b", tensors=poison)
    with pytest.raises(
        BundleError, match=r"model.safetensors: tensor 'trunk.0.weight' holds 1 NaN"
    ):
        Bundle.load(p)


def test_knn_table_of_the_wrong_shape(bundles: dict[str, Path], tmp_path: Path) -> None:
    src = bundles["knn-regressor"]
    p = _copy(src, tmp_path / "a", tensors=lambda t: {**t, "knn.x": t["knn.x"][:, :-1].copy()})
    with pytest.raises(BundleError, match=r"tensor 'knn.x' has shape \(\d+, \d+\), expected"):
        Bundle.load(p)
    p = _copy(src, tmp_path / "b", tensors=lambda t: {**t, "knn.y": t["knn.y"][:-1].copy()})
    with pytest.raises(BundleError, match=r"tensor 'knn.y' has shape"):
        Bundle.load(p)
    p = _copy(src, tmp_path / "c", tensors=lambda t: {k: v for k, v in t.items() if k != "knn.y"})
    with pytest.raises(BundleError, match=r"names tensor 'knn.y', which model.safetensors"):
        Bundle.load(p)
    p = _copy(
        bundles["knn-classifier"],
        tmp_path / "d",
        tensors=lambda t: {**t, "knn.labels": t["knn.labels"] + 100},
    )
    with pytest.raises(BundleError, match="labels outside"):
        Bundle.load(p)


def test_schema_lists_every_key_the_trainer_writes(bundles: dict[str, Path]) -> None:
    names = {k.name for k in BUNDLE_KEYS}
    for path in bundles.values():
        assert set(json.loads((path / "config.json").read_text())) <= names


def test_full_disk_while_saving_is_one_line(
    bundles: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import safetensors.numpy
    from safetensors import SafetensorError

    b = Bundle.load(bundles["knn-regressor"])
    path = b.save(tmp_path / "b")
    before = (path / "model.safetensors").read_bytes()

    def full(*a: Any, **k: Any) -> None:
        raise SafetensorError("Error while serializing: No space left on device (os error 28)")

    monkeypatch.setattr(safetensors.numpy, "save_file", full)
    with pytest.raises(BundleError, match=r"b: cannot write model.safetensors \(.*No space left"):
        b.save(path)
    assert (path / "model.safetensors").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]


def test_detector_projection_shape_is_checked(bundles: dict[str, Path], tmp_path: Path) -> None:
    src = bundles["unitac"]
    n = len(json.loads((src / "config.json").read_text())["joint_names"])

    def with_proj(cfg: Any) -> Any:
        cfg["detector"] = {**cfg["detector"], "proj": "detector.proj", "rank": 2}
        return cfg

    rng = np.random.default_rng(0)
    good = rng.normal(size=(2, n)).astype(np.float32)
    p = _copy(src, tmp_path / "a", config=with_proj, tensors=lambda t: {**t, "detector.proj": good})
    b = Bundle.load(p)
    np.testing.assert_allclose(b.tensor("detector.proj"), good)
    bad = good[:, :-1].copy()
    p = _copy(src, tmp_path / "b", config=with_proj, tensors=lambda t: {**t, "detector.proj": bad})
    with pytest.raises(BundleError, match=r"tensor 'detector.proj' has shape \(2, \d+\), expected"):
        Bundle.load(p)


@pytest.mark.parametrize(
    ("method", "dtype", "pattern"),
    [
        ("unitac", np.float16, r"is float16; weights must be float32 or float64"),
        ("unitac", np.int32, r"is int32; weights must be float32 or float64"),
        ("knn-regressor", np.int64, r"'knn\.x' is int64; weights must be float32 or float64"),
    ],
)
def test_weights_of_another_dtype_are_refused_not_cast(
    bundles: dict[str, Path], tmp_path: Path, method: str, dtype: Any, pattern: str
) -> None:
    def recast(t: dict[str, Any]) -> dict[str, Any]:
        name = "knn.x" if method.startswith("knn") else next(k for k in t if k.startswith("trunk"))
        t[name] = t[name].astype(dtype)
        return t

    p = _copy(bundles[method], tmp_path / "b", tensors=recast)
    with pytest.raises(BundleError, match=pattern) as e:
        Bundle.load(p)
    assert "model.safetensors" in str(e.value)


def test_index_tensors_must_be_integers(bundles: dict[str, Path], tmp_path: Path) -> None:
    def recast(t: dict[str, Any]) -> dict[str, Any]:
        t["knn.labels"] = t["knn.labels"].astype(np.float32)
        return t

    p = _copy(bundles["knn-classifier"], tmp_path / "b", tensors=recast)
    with pytest.raises(BundleError, match=r"'knn\.labels' is float32; index tensors are integers"):
        Bundle.load(p)
