"""Training learns planted contacts; bundles round-trip; numpy matches torch; determinism."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from unitac.errors import BundleError, ConfigError, UnknownNameError
from unitac.models.bundle import Bundle
from unitac.models.evaluate import evaluate_bundle
from unitac.models.frames import LabeledFrames, rest_torques
from unitac.models.mlp import UniTacNet
from unitac.models.splits import make_split
from unitac.models.train import TrainOptions, class_labels, train
from unitac.robots.markers import MarkerSet
from unitac.robots.model import RobotModel

FAST = TrainOptions(epochs=30, surface_points=300, augment=0, press=False)


@pytest.fixture(scope="module")
def split(arm_frames: LabeledFrames) -> tuple[LabeledFrames, LabeledFrames]:
    s = make_split(arm_frames, "random", seed=0)
    return arm_frames.subset(s.train), arm_frames.subset(s.test)


@pytest.fixture(scope="module")
def trained(
    arm: RobotModel, arm_markers: MarkerSet, split: tuple[LabeledFrames, LabeledFrames]
) -> dict[str, Bundle]:
    torch.set_num_threads(1)
    tr, _ = split
    out = {
        m: train(m, tr, robot=arm, markers=arm_markers, options=FAST)
        for m in ("paper-regression", "paper-classification")
    }
    # the postures of this toy arm spread widely: give our default q as well
    with_q = replace(FAST, features=("tau_minus_tare_unit", "tau_minus_tare_norm", "q"))
    out["unitac"] = train("unitac", tr, robot=arm, markers=arm_markers, options=with_q)
    return out


def test_head_shapes() -> None:
    net = UniTacNet(10, heads=("point", "contact", "classes"), n_classes=7)
    net.eval()
    out = net(torch.zeros(5, 10))
    assert out["point"].shape == (5, 3)
    assert out["contact"].shape == (5,)
    assert out["classes"].shape == (5, 7)
    kinds = [layer["kind"] for layer in net.layer_config()]
    assert kinds == ["linear", "relu", "dropout"] * 4
    assert [layer["out"] for layer in net.layer_config() if layer["kind"] == "linear"] == [
        64,
        128,
        256,
        128,
    ]


def test_training_learns_planted_contacts(
    trained: dict[str, Bundle],
    split: tuple[LabeledFrames, LabeledFrames],
    arm_frames: LabeledFrames,
) -> None:
    _, te = split
    # a predictor that knows only the mean contact point, for scale
    mean_p = np.nanmean(te.p_base[te.contact], axis=0)
    trivial = 100 * np.linalg.norm(te.p_base[te.contact] - mean_p, axis=1).mean()
    tare = rest_torques(arm_frames)[make_split(arm_frames, "random", seed=0).test]
    scores = {m: evaluate_bundle(b, te, tare=tare)[0] for m, b in trained.items()}
    assert trivial > 15.0
    assert scores["paper-regression"].l2_cm < 0.6 * trivial
    assert scores["unitac"].l2_cm < 0.4 * trivial
    assert scores["unitac"].recall > 95.0 and scores["unitac"].precision > 95.0
    assert scores["paper-classification"].acc > 90.0


def test_classification_labels(arm_frames: LabeledFrames) -> None:
    lab = class_labels(arm_frames, [0, 1, 2, 3, 4, 5, 6, 7])
    np.testing.assert_array_equal(lab[~arm_frames.contact], 0)
    c = arm_frames.contact
    np.testing.assert_array_equal(lab[c], arm_frames.marker[c] + 1)
    lab2 = class_labels(arm_frames, [3])
    assert set(np.unique(lab2[c]).tolist()) == {-1, 1}


def test_numpy_matches_torch(
    trained: dict[str, Bundle], split: tuple[LabeledFrames, LabeledFrames]
) -> None:
    _, te = split
    head = train(
        "unitac",
        split[0].subset(np.arange(0, len(split[0]), 4)),
        robot=trained["unitac"]._robot,
        options=TrainOptions(
            epochs=1, detector="head", features=("tau_minus_tare", "q"), augment=0
        ),
    )
    assert head.config["output"] == "point_contact"
    for b in (trained["paper-regression"], trained["unitac"], head):
        tare = te.tau[:1].repeat(len(te), axis=0) if b.needs_tare else None
        x = b.input_features(te.q, te.tau, tare=tare)
        with torch.no_grad():
            out = b.torch_module()(torch.as_tensor(x, dtype=torch.float32))
        cfg = dict(b.config, projection=None, refine=None)  # the network alone
        p, c = Bundle(cfg, b.tensors).forward_numpy(te.q, te.tau, tare=tare)
        np.testing.assert_allclose(p, out["point"].numpy(), atol=1e-5)
        if "contact" in out:
            np.testing.assert_allclose(c, torch.sigmoid(out["contact"]).numpy(), atol=1e-5)


def test_bundle_save_load_equal(
    tmp_path: Path,
    trained: dict[str, Bundle],
    arm: RobotModel,
    split: tuple[LabeledFrames, LabeledFrames],
) -> None:
    _, te = split
    for method, b in trained.items():
        path = b.save(tmp_path / method)
        assert sorted(p.name for p in path.iterdir()) == [
            ".unitac-output.json",
            "config.json",
            "model.safetensors",
        ]
        loaded = Bundle.load(path)
        loaded.attach_robot(arm)
        assert json.loads(json.dumps(b.config, default=list)) == json.loads(
            (path / "config.json").read_text()
        )
        assert set(loaded.tensors) == set(b.tensors)
        for k, v in b.tensors.items():
            np.testing.assert_array_equal(loaded.tensors[k], v)
        tare = te.tau[:1] if b.needs_tare else None
        np.testing.assert_array_equal(
            loaded.forward_numpy(te.q, te.tau, tare=tare)[0],
            b.forward_numpy(te.q, te.tau, tare=tare)[0],
        )
    b.save(tmp_path / "unitac")  # overwrite in place works


def test_determinism(
    arm: RobotModel, arm_markers: MarkerSet, split: tuple[LabeledFrames, LabeledFrames]
) -> None:
    tr, _ = split
    small = tr.subset(np.arange(0, len(tr), 3))
    opts = TrainOptions(epochs=2, seed=3)
    a = train("paper-regression", small, robot=arm, markers=arm_markers, options=opts)
    b = train("paper-regression", small, robot=arm, markers=arm_markers, options=opts)
    c = train(
        "paper-regression",
        small,
        robot=arm,
        markers=arm_markers,
        options=TrainOptions(epochs=2, seed=4),
    )
    for k in a.tensors:
        np.testing.assert_array_equal(a.tensors[k], b.tensors[k])
    assert not np.array_equal(a.tensors["heads.point.weight"], c.tensors["heads.point.weight"])
    d = train(
        "paper-regression",
        small,
        robot=arm,
        markers=arm_markers,
        options=TrainOptions(epochs=2, seed=3, loop="dataloader"),
    )
    assert d.tensors["heads.point.weight"].shape == a.tensors["heads.point.weight"].shape


def test_knn_and_model_based_bundles(
    tmp_path: Path,
    arm: RobotModel,
    arm_markers: MarkerSet,
    split: tuple[LabeledFrames, LabeledFrames],
) -> None:
    tr, te = split
    for method in ("knn-classifier", "knn-regressor", "model-based"):
        b = train(method, tr, robot=arm, markers=arm_markers, options=FAST)
        loaded = Bundle.load(b.save(tmp_path / method))
        loaded.attach_robot(arm)
        sub = te.subset(np.arange(0, len(te), 7))
        p1, c1 = b.forward_numpy(sub.q, sub.tau)
        p2, c2 = loaded.forward_numpy(sub.q, sub.tau)
        np.testing.assert_allclose(p1, p2)
        np.testing.assert_array_equal(c1, c2)
        assert p1.shape == (len(sub), 3) and c1.shape == (len(sub),)
        acc_det = np.mean((c1 > 0.5) == sub.contact)
        assert acc_det > 0.8, method


def test_train_errors(arm: RobotModel, split: tuple[LabeledFrames, LabeledFrames]) -> None:
    tr, _ = split
    with pytest.raises(
        UnknownNameError, match=r"unknown method 'svm'; available method names: \[knn-classifier"
    ):
        train("svm", tr, robot=arm)
    with pytest.raises(ConfigError, match="epochs"):
        train("paper-regression", tr, robot=arm, options=TrainOptions(epochs=0))
    with pytest.raises(UnknownNameError, match="training loop"):
        train("paper-regression", tr, robot=arm, options=TrainOptions(loop="turbo"))
    with pytest.raises(ConfigError, match="needs the robot model"):
        train("model-based", tr, robot=None)


def test_bundle_errors(tmp_path: Path, trained: dict[str, Bundle]) -> None:
    with pytest.raises(BundleError, match="not a bundle folder"):
        Bundle.load(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BundleError, match=r"config\.json: missing"):
        Bundle.load(tmp_path / "empty")
    path = trained["unitac"].save(tmp_path / "b")
    cfg = json.loads((path / "config.json").read_text())
    (path / "config.json").write_text(json.dumps({**cfg, "method": "svm"}))
    with pytest.raises(BundleError, match="unknown method 'svm'"):
        Bundle.load(path)
    (path / "config.json").write_text(json.dumps({**cfg, "version": 9}))
    with pytest.raises(BundleError, match="version 9 not supported"):
        Bundle.load(path)
    (path / "config.json").write_text("{")
    with pytest.raises(BundleError, match="not valid JSON"):
        Bundle.load(path)
    (path / "config.json").write_text(json.dumps(cfg))
    (path / "model.safetensors").write_bytes(b"garbage")
    with pytest.raises(BundleError, match="cannot read safetensors"):
        Bundle.load(path)
    b = trained["unitac"]
    with pytest.raises(BundleError, match="pass tare="):
        b.forward_numpy(np.zeros(4), np.zeros(4))
    with pytest.raises(BundleError, match=r"must be \(N, 4\)"):
        b.forward_numpy(np.zeros(3), np.zeros(3))
