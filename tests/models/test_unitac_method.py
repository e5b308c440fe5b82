"""Our default's parts: the tare-norm detector, model-based augmentation, ONNX export."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from unitac.errors import BundleError, ConfigError
from unitac.models.bundle import Bundle
from unitac.models.frames import LabeledFrames, rest_torques
from unitac.models.train import TrainOptions, _augment, train
from unitac.robots.markers import MarkerSet
from unitac.robots.model import RobotModel

OPTS = TrainOptions(
    epochs=4,
    detector="tare_norm",
    point_frames="detected",
    features=("tau_minus_tare_unit", "tau_minus_tare_norm", "q"),
    projection=False,
    augment=0,
    press=False,
)


@pytest.fixture(scope="module")
def detector_bundle(arm: RobotModel, arm_markers: MarkerSet, arm_frames: LabeledFrames) -> Bundle:
    return train("unitac", arm_frames, robot=arm, markers=arm_markers, options=OPTS)


def test_tare_norm_detector(detector_bundle: Bundle, arm_frames: LabeledFrames) -> None:
    b = detector_bundle
    det = b.config["detector"]
    assert det["kind"] == "tare_norm" and det["threshold"] > 0
    assert b.config["output"] == "point_detector" and b.needs_tare
    tare = rest_torques(arm_frames)
    _, pc = b.forward_numpy(arm_frames.q, arm_frames.tau, tare=tare)
    assert np.all((pc >= 0) & (pc <= 1))
    assert np.mean((pc > 0.5) == arm_frames.contact) > 0.97
    # at rest (tau == tare) nothing is detected; a big push is
    rest = np.tile(arm_frames.tau[0], (2, 1))
    push = rest.copy()
    push[1, 1] += 5.0
    _, pc2 = b.forward_numpy(arm_frames.q[:2], push, tare=rest[0])
    assert pc2[0] < 0.01 and pc2[1] > 0.99
    with pytest.raises(BundleError, match="pass tare="):
        b.forward_numpy(arm_frames.q[:2], push)


def test_augmentation_is_planted_physics(arm: RobotModel, arm_frames: LabeledFrames) -> None:
    specs = [{"kind": "tau_minus_tare"}, {"kind": "q"}]
    opts = TrainOptions(augment=300, augment_force_n=(5.0, 10.0), seed=2)
    x, p, _ = _augment(arm, arm_frames, specs, opts)
    assert x.shape == (300, 2 * arm.n) and p.shape == (300, 3)
    x2, p2, _ = _augment(arm, arm_frames, specs, opts)
    np.testing.assert_array_equal(x, x2)
    np.testing.assert_array_equal(p, p2)
    q = x[:, arm.n :]
    lim = arm.joint_limits
    assert np.all((q >= lim[:, 0] - 1e-12) & (q <= lim[:, 1] + 1e-12))
    ext = x[:, : arm.n]
    # planted touches of 5-10 N stand far above the rest-torque noise
    tare = rest_torques(arm_frames)
    noise = (arm_frames.tau - tare)[~arm_frames.contact].std(axis=0).max()
    assert np.median(np.linalg.norm(ext, axis=1)) > 20 * noise
    b = train(
        "unitac",
        arm_frames,
        robot=arm,
        options=TrainOptions(epochs=1, augment=200, projection=False),
    )
    assert b.config["augment"]["frames"] == 200
    with pytest.raises(ConfigError, match="augmentation needs the robot model"):
        train("unitac", arm_frames, options=TrainOptions(epochs=1, augment=10, projection=False))


def _run_onnx(path: Path, x: np.ndarray) -> dict[str, np.ndarray]:
    import onnx
    from onnx import numpy_helper

    model = onnx.load(str(path))
    env: dict[str, Any] = {
        i.name: numpy_helper.to_array(i).astype(np.float64) for i in model.graph.initializer
    }
    env["features"] = x
    for node in model.graph.node:
        if not all(i in env for i in node.input if i):
            continue  # a branch this interpreter does not evaluate (contact logit squeeze)
        ins = [env[i] for i in node.input if i]
        attrs = {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}
        if node.op_type == "Mul":
            out = ins[0] * ins[1]
        elif node.op_type == "Add":
            out = ins[0] + ins[1]
        elif node.op_type == "Relu":
            out = np.maximum(ins[0], 0.0)
        elif node.op_type == "Gemm":
            a, w = ins[0], ins[1]
            if attrs.get("transA", 0):
                a = a.T
            if attrs.get("transB", 0):
                w = w.T
            out = attrs.get("alpha", 1.0) * a @ w + attrs.get("beta", 1.0) * (
                ins[2] if len(ins) > 2 else 0.0
            )
        else:
            continue
        env[node.output[0]] = out
    return {o.name: env[o.name] for o in model.graph.output if o.name in env}


def test_onnx_export_matches(
    tmp_path: Path, detector_bundle: Bundle, arm_frames: LabeledFrames
) -> None:
    from unitac.models.export import export_onnx

    path = export_onnx(detector_bundle, tmp_path / "m.onnx")
    tare = rest_torques(arm_frames)[:50]
    x = detector_bundle.input_features(arm_frames.q[:50], arm_frames.tau[:50], tare=tare)
    outs = _run_onnx(path, x)
    net = Bundle(dict(detector_bundle.config, refine=None), detector_bundle.tensors)  # network
    p, _ = net.forward_numpy(arm_frames.q[:50], arm_frames.tau[:50], tare=tare)
    np.testing.assert_allclose(outs["point"], p, atol=1e-5)
    knn = Bundle({**detector_bundle.config, "method": "knn-regressor"}, {})
    knn.config.pop("network")
    with pytest.raises(BundleError, match="has no network to export"):
        export_onnx(knn, tmp_path / "k.onnx")


@pytest.mark.parametrize("opset", [1, 8, 99, -3])
def test_onnx_export_refuses_an_opset_out_of_range(
    tmp_path: Path, detector_bundle: Bundle, opset: int
) -> None:
    from unitac.errors import ConfigError
    from unitac.models.export import export_onnx, opset_range

    lo, hi = opset_range()
    with pytest.raises(
        ConfigError, match=rf"opset: must be an integer in {lo}\.\.{hi}, got {opset}"
    ):
        export_onnx(detector_bundle, tmp_path / "m.onnx", opset=opset)
    assert not (tmp_path / "m.onnx").exists()
    assert export_onnx(detector_bundle, tmp_path / "m.onnx", opset=lo).exists()
