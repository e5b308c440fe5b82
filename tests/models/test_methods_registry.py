"""Issue 15, item 1: the methods are one registry of classes with typed configs, and the bundle
config is one versioned schema. Version-1 bundles (written at 751d9d2, before the registry, by
data/bundles_v1/make_v1.py) load and predict exactly as they did; an unknown version gets one
line naming the file and what to do."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from unitac.errors import BundleError, ConfigError, UnknownNameError
from unitac.models.bundle import Bundle
from unitac.models.detector import Detector, detector_probability, detector_score
from unitac.models.frames import LabeledFrames
from unitac.models.methods import (
    FitContext,
    KnnRegressorConfig,
    Method,
    UnitacConfig,
    get_method,
    live_method_names,
    method_names,
    register,
)
from unitac.models.schema import BUNDLE_VERSION, READABLE_VERSIONS
from unitac.models.train import TrainOptions, train
from unitac.robots.model import RobotModel

V1 = Path(__file__).parent / "data" / "bundles_v1"
FAST = TrainOptions(epochs=1, hidden=(16, 16), augment=0, surface_points=50)


def test_the_registry_lists_every_method_in_table_order() -> None:
    assert method_names() == (
        "paper-regression",
        "paper-classification",
        "knn-classifier",
        "knn-regressor",
        "model-based",
        "unitac",
    )
    assert live_method_names() == ("paper-regression", "paper-classification", "unitac")
    for name in method_names():
        m = get_method(name)
        assert isinstance(m, Method) and m.name == name and m.outputs


def test_an_unknown_method_is_one_line_listing_the_valid_names() -> None:
    with pytest.raises(UnknownNameError, match="unknown method 'svm'") as e:
        get_method("svm")
    assert "\n" not in str(e.value)
    for name in method_names():
        assert name in str(e.value)


def test_a_name_registers_once() -> None:
    cls = type(get_method("unitac"))
    with pytest.raises(ValueError, match="'unitac' is registered twice"):
        register(cls)


def test_the_cli_reads_the_registry() -> None:
    import argparse

    from unitac.cli import train as cli_train

    p = argparse.ArgumentParser()
    cli_train.register(p.add_subparsers())
    base = ["train", "--data", "d", "--out", "o", "--method"]
    for name in method_names():
        assert p.parse_args([*base, name]).method == name
    with pytest.raises(SystemExit):
        p.parse_args([*base, "svm"])


@pytest.mark.parametrize("name", method_names())
def test_configs_round_trip_through_json(name: str) -> None:
    opts = TrainOptions(seed=7, k=5, mu=0.4, hidden=(8, 4), press_smooth_s=0.2, features=None)
    cfg = get_method(name).config(opts)
    doc = json.loads(json.dumps(cfg.to_json()))
    assert doc["version"] == 1
    assert type(cfg).from_json(doc, source="x") == cfg
    assert cfg.seed == 7  # every method's config has the seed


def test_config_values_are_the_options_fields() -> None:
    cfg = get_method("unitac").config(TrainOptions(detector="head", augment=7))
    assert isinstance(cfg, UnitacConfig)
    assert (cfg.detector, cfg.augment, cfg.hidden) == ("head", 7, (64, 128, 256, 128))
    knn = get_method("knn-regressor").config(TrainOptions(k=4))
    assert knn == KnnRegressorConfig(k=4)
    assert not hasattr(knn, "hidden")  # a KNN has no network options


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: UnitacConfig(detector="magic"), "unknown detector 'magic'"),
        (lambda: UnitacConfig(point_frames="all"), "unknown point_frames choice 'all'"),
        (lambda: UnitacConfig(augment=-1), "augment: must be >= 0"),
        (lambda: UnitacConfig(dropout=1.0), r"dropout 1.0 must be in \[0, 1\)"),
        (lambda: KnnRegressorConfig(k=0), "k: must be an integer >= 1"),
        (lambda: KnnRegressorConfig(features=("torque",)), "unknown feature kind 'torque'"),
    ],
)
def test_configs_refuse_bad_values(make: object, message: str) -> None:
    with pytest.raises((ConfigError, UnknownNameError), match=message) as e:
        make()  # type: ignore[operator]
    assert "\n" not in str(e.value)


def test_options_are_checked_by_the_method_configs() -> None:
    with pytest.raises(UnknownNameError, match="unknown detector 'x'"):
        TrainOptions(detector="x").validate()
    with pytest.raises(ConfigError, match="k: must be an integer >= 1"):
        TrainOptions(k=0).validate()


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"version": 2, "k": 3}, "KnnRegressorConfig version 2 not supported"),
        ({"version": 1, "colour": 3}, "unknown key 'colour'"),
        ({"version": 1, "k": -2}, "k: must be an integer >= 1"),
        ([1], "must be an object"),
    ],
)
def test_a_bad_method_config_is_one_line(doc: object, message: str) -> None:
    with pytest.raises(BundleError, match=message) as e:
        KnnRegressorConfig.from_json(doc, source="b/config.json: 'method_config'")
    assert str(e.value).startswith("b/config.json") and "\n" not in str(e.value)


def test_the_config_a_fit_is_given_is_the_one_it_trains_with(
    arm: RobotModel, arm_frames: LabeledFrames
) -> None:
    """The fit's own config wins over the run's options (k here)."""
    m = get_method("knn-regressor")
    parts = m.fit(arm_frames, KnnRegressorConfig(k=5), ctx=FitContext(arm, None, TrainOptions(k=3)))
    assert parts.sections["knn"]["k"] == 5 and parts.sections["output"] == "knn_point"


def test_a_new_bundle_is_version_2_with_its_method_config(
    arm: RobotModel, arm_frames: LabeledFrames, tmp_path: Path
) -> None:
    b = train("knn-regressor", arm_frames, robot=arm, options=TrainOptions(k=4))
    assert b.config["version"] == BUNDLE_VERSION == 2 and READABLE_VERSIONS == (1, 2)
    assert b.config["method_config"] == {**KnnRegressorConfig(k=4).to_json()}
    back = Bundle.load(b.save(tmp_path / "b"))
    assert back.method_config == KnnRegressorConfig(k=4)


@pytest.mark.parametrize("method", ["unitac", "paper-classification", "knn-regressor"])
def test_version_1_bundles_load_and_predict_as_before(method: str) -> None:
    exp = np.load(V1 / "expected.npz", allow_pickle=False)
    b = Bundle.load(V1 / method)
    assert json.loads((V1 / method / "config.json").read_text())["version"] == 1
    assert b.config["version"] == 2  # brought up to this version on load
    assert b.method_config == get_method(method).config(b.config["training"]["options"])
    pred = b.predict(exp["q"], exp["tau"], tare=exp["tare"], t=exp["t"], episode=exp["episode"])
    np.testing.assert_array_equal(pred.p_base, exp[f"{method}.p_base"])
    np.testing.assert_array_equal(pred.p_contact, exp[f"{method}.p_contact"])
    for key, got in (("cls", pred.cls), ("force", pred.force)):
        if f"{method}.{key}" in exp:
            np.testing.assert_array_equal(got, exp[f"{method}.{key}"])
        else:
            assert got is None


def test_a_version_1_bundle_runs_live_as_before() -> None:
    from unitac.runtime.estimator import BatchEstimator, spec_from_bundle

    exp = np.load(V1 / "expected.npz", allow_pickle=False)
    spec = spec_from_bundle(Bundle.load(V1 / "unitac"))
    assert spec.detector is not None and spec.press is not None
    p, prob = BatchEstimator(spec, backend="numpy").run(
        exp["q"], exp["tau"], tare=exp["tare"], t=exp["t"], episode=exp["episode"]
    )
    np.testing.assert_allclose(prob, exp["unitac.p_contact"], atol=1e-9)
    np.testing.assert_allclose(p, exp["unitac.p_base"], atol=1e-5)  # float32 network


@pytest.mark.parametrize("version", [0, 3])
def test_an_unknown_bundle_version_is_one_line_naming_the_file(
    tmp_path: Path, version: int
) -> None:
    dst = tmp_path / "b"
    shutil.copytree(V1 / "knn-regressor", dst)
    cfg = json.loads((dst / "config.json").read_text())
    (dst / "config.json").write_text(json.dumps({**cfg, "version": version}))
    with pytest.raises(BundleError, match=rf"version {version} not supported") as e:
        Bundle.load(dst)
    msg = str(e.value)
    assert str(dst / "config.json") in msg and "retrain" in msg and "\n" not in msg


def test_an_output_must_be_its_methods(tmp_path: Path) -> None:
    dst = tmp_path / "b"
    shutil.copytree(V1 / "knn-regressor", dst)
    cfg = json.loads((dst / "config.json").read_text())
    (dst / "config.json").write_text(json.dumps({**cfg, "output": "point_zero"}))
    with pytest.raises(BundleError, match="'point_zero' is not an output of method") as e:
        Bundle.load(dst)
    assert "valid: ['knn_point']" in str(e.value)


def test_the_detector_formula() -> None:
    """z is the RMS tared torque in noise units; p(z = threshold) = 1/2, p -> 1 above."""
    sigma = np.array([0.1, 0.2])
    tare = np.array([1.0, -1.0])
    tau = np.array([[1.0, -1.0], [1.1, -0.8], [2.0, 1.0]])
    z = detector_score(tau, tare, sigma)
    np.testing.assert_allclose(z, [0.0, 1.0, np.sqrt((10.0**2 + 10.0**2) / 2)])
    det = Detector(sigma, threshold=1.0, slope=6.0)
    p = det.probability(tau, tare)
    np.testing.assert_allclose(p[1], 0.5)
    assert p[0] < 1e-12 and p[2] > 1 - 1e-6
    np.testing.assert_array_equal(p, detector_probability(z, 1.0, 6.0))


def test_one_detector_and_one_feature_list() -> None:
    """The runtime uses the models' definitions (issue 15: they were written twice)."""
    import importlib

    from unitac.models import features
    from unitac.runtime import network

    train_mod = importlib.import_module("unitac.models.train")

    assert network.Detector is Detector
    assert train_mod.detector_score is detector_score
    assert network.FEATURE_KINDS is features.FEATURE_KINDS


def test_config_fields_are_options_with_the_same_defaults() -> None:
    """Every config field is a `TrainOptions` field with the same default (a default set in one
    place only would drift), and every option is some method's or a run option."""
    from dataclasses import MISSING, fields

    options = {f.name: f for f in fields(TrainOptions)}
    used: set[str] = set()
    for name in method_names():
        for f in fields(get_method(name).config_type):
            assert f.name in options, f"{name}: {f.name} is not an option"
            opt = options[f.name]
            default = opt.default if opt.default is not MISSING else opt.default_factory()  # type: ignore[misc]
            assert f.default == default, f"{name}: {f.name} default {f.default!r} != {default!r}"
            used.add(f.name)
    run_options = {"device", "loop", "progress", "threads", "extra"}
    assert set(options) - used == run_options
