"""Real bundles (trained by unitac.models on planted FR3 contacts): the live sensor matches the
bundle's PyTorch module within 1e-5, and ``unitac live`` runs a scripted simulator session."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import unitac.data as data
from unitac.errors import BundleError
from unitac.models import TrainOptions, train
from unitac.models.synthetic import synthetic_frames
from unitac.robots import MarkerSet, load_robot
from unitac.runtime.estimator import TouchSensor
from unitac.runtime.filters import NoFilter
from unitac.types import JointFrame


@pytest.fixture(scope="module")
def frames_and_markers(fr3: Any) -> tuple[Any, MarkerSet]:
    rng = np.random.default_rng(7)
    pts = [fr3.sample_surface(1, rng=rng, links=[lk])[0] for lk in fr3.links[:6]]
    markers = MarkerSet.from_points("fr3", "test", pts)
    frames = synthetic_frames(fr3, pts, n_configurations=3, frames_per_episode=15, seed=7)
    return frames, markers


@pytest.fixture(scope="module")
def bundles(
    fr3: Any, frames_and_markers: tuple[Any, MarkerSet], tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Path]:
    import torch

    torch.set_num_threads(1)
    frames, markers = frames_and_markers
    out: dict[str, Path] = {}
    root = tmp_path_factory.mktemp("bundles")
    # per-frame features (press=False): this file compares single frames with the torch module;
    # tests/runtime/test_press.py compares the press path, live against batch
    opts = TrainOptions(epochs=2, seed=0, surface_points=150, press=False)
    for method in ("unitac", "paper-regression", "paper-classification", "knn-regressor"):
        b = train(method, frames, robot=fr3, markers=markers, options=opts)
        out[method] = b.save(root / method)
    return out


@pytest.mark.parametrize("method", ["unitac", "paper-regression", "paper-classification"])
def test_live_sensor_matches_the_bundles_torch_module(
    method: str, fr3: Any, frames_and_markers: tuple[Any, MarkerSet], bundles: dict[str, Path]
) -> None:
    import torch

    from unitac.models.bundle import Bundle
    from unitac.models.frames import rest_torques

    frames, _ = frames_and_markers
    b = Bundle.load(bundles[method])
    b.attach_robot(fr3)
    net = b.torch_module()
    # a test set: every 7th frame of one configuration (one tare for all of them)
    sel = np.nonzero(frames.configuration == frames.configuration[-1])[0][::7]
    q, tau = frames.q[sel], frames.tau[sel]
    tare = rest_torques(frames)[sel][0] if b.needs_tare else None
    x = b.input_features(q, tau, tare=tare)
    with torch.inference_mode():
        ref = {
            k: v.numpy().astype(np.float64)
            for k, v in net(torch.from_numpy(x.astype(np.float32))).items()
        }
    sensor = TouchSensor.from_bundle(b, robot=fr3, filter=NoFilter(), tare=tare, project=False)
    pts, probs = [], []
    for i in range(q.shape[0]):
        est = sensor.update(JointFrame(0.01 * i, q[i], tau[i]))
        assert est is not None
        p_raw, prob = sensor.raw
        pts.append(p_raw)
        probs.append(prob)
    pts_a, probs_a = np.array(pts), np.array(probs)
    assert len(sel) >= 10
    if "point" in ref:
        assert np.max(np.abs(pts_a - ref["point"])) < 1e-5
    if "contact" in ref:
        assert (
            np.max(np.abs(probs_a - torch.sigmoid(torch.from_numpy(ref["contact"])).numpy())) < 1e-5
        )
    if "classes" in ref:
        z = ref["classes"] - ref["classes"].max(axis=1, keepdims=True)
        p0 = np.exp(z[:, 0]) / np.exp(z).sum(axis=1)
        assert np.max(np.abs(probs_a - (1.0 - p0))) < 1e-5
    # and the bundle's own numpy reference agrees on the (unprojected, unfiltered) outputs,
    # the contact probability included (its detector, when it has one)
    pred = b.predict(q, tau, tare=tare)
    assert np.max(np.abs(probs_a - pred.p_contact)) < 1e-5
    if method != "paper-classification":
        from unitac.models.methods._network import mlp_heads

        raw = mlp_heads(b, x * b.tensor("in_scale") + b.tensor("in_offset"), ("point",))
        assert np.max(np.abs(pts_a - raw["point"])) < 1e-5


def _live(argv: list[str]) -> int:
    from unitac.cli import live

    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command")
    live.register(sub)
    args = p.parse_args(["live", *argv])
    return int(args.func(args))


def test_live_without_a_bundle_says_run_the_demo(tmp_path: Path) -> None:
    with pytest.raises(
        BundleError, match=r"not found: run `unitac demo` first or pass --bundle DIR"
    ):
        _live(["--robot", "fr3", "--bundle", str(tmp_path / "missing")])


def test_live_runs_a_scripted_session(
    bundles: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    rc = _live(
        ["--robot", "fr3", "--bundle", str(bundles["unitac"]), "--rate", "100", "--tare", "0.3"]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert "scripted session" in out and "slide@" in out and "press@" in out
    assert "summary: 1190 frames" in out
    assert "error against the simulator's ground truth" in out
    assert "touches scripted 5" in out


def test_spec_survives_the_bundle_format(tmp_path: Path) -> None:
    from runtime_helpers import make_spec, save_bundle

    from unitac.models.bundle import Bundle
    from unitac.runtime.estimator import spec_from_bundle

    spec = make_spec(5, seed=4, hidden=(16, 32))
    path = save_bundle(spec, tmp_path / "b", robot="toy", joint_names=list("abcde"))
    back = spec_from_bundle(Bundle.load(path))
    assert back.features == spec.features and back.head_kinds == spec.head_kinds
    for (w0, b0), (w1, b1) in zip(spec.trunk, back.trunk, strict=True):
        assert np.array_equal(w0, w1) and np.array_equal(b0, b1)
    assert np.array_equal(back.point_scale, spec.point_scale)
    q = np.random.default_rng(0).normal(size=(20, 5))
    assert np.allclose(back.forward_batch(q, q)["point"], spec.forward_batch(q, q)["point"])


def test_live_on_spot_through_its_sdk_source(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--source spot`` end to end, the robot replaced by a state client returning bosdyn's own
    RobotState messages (no network)."""
    pytest.importorskip("bosdyn.api.robot_state_pb2", reason="needs the 'spot' extra")
    from bosdyn.api import robot_state_pb2
    from runtime_helpers import make_spec, save_bundle

    import unitac.sources.spot as spot_mod

    robot = load_robot("spot_arm")
    names = list(robot.joint_names)
    rng = np.random.default_rng(0)

    class Client:
        def get_robot_state(self) -> robot_state_pb2.RobotState:
            st = robot_state_pb2.RobotState()
            for name, qi, li in zip(
                names, robot.home + rng.normal(0, 1e-4, 19), rng.normal(0, 1, 19), strict=True
            ):
                js = st.kinematic_state.joint_states.add()
                js.name = name
                js.position.value = float(qi)
                js.load.value = float(li)
            return st

    monkeypatch.setattr(spot_mod, "connect_state_client", lambda host: (None, Client()))
    path = save_bundle(
        make_spec(19, seed=1), tmp_path / "spot", robot="spot_arm", joint_names=names
    )
    rc = _live(
        [
            "--robot",
            "spot_arm",
            "--source",
            "spot",
            "--hostname",
            "fake",
            "--bundle",
            str(path),
            "--seconds",
            "0.3",
            "--tare",
            "0.05",
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert "source spot" in out and "summary:" in out
    n = int(out.split("summary: ")[1].split(" frames")[0])
    assert n > 0


def test_a_bundle_without_network_is_refused_by_name(bundles: dict[str, Path]) -> None:
    with pytest.raises(
        BundleError,
        match=r"bundle method 'knn-regressor' has no network the live estimator can run; "
        r"valid methods: \['paper-regression'",
    ):
        TouchSensor.from_bundle(bundles["knn-regressor"])


def test_live_replay_needs_a_dataset(bundles: dict[str, Path]) -> None:
    from unitac.errors import ConfigError

    with pytest.raises(ConfigError, match=r"--source replay needs --data DIR"):
        _live(["--robot", "fr3", "--bundle", str(bundles["unitac"]), "--source", "replay"])


def test_live_replays_a_recording(
    fr3: Any,
    frames_and_markers: tuple[Any, MarkerSet],
    bundles: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``--source replay``: a recording of three postures plays through the sensor, which tares
    again on each posture's no-contact episode."""
    from unitac.types import EpisodeArrays

    frames, _ = frames_and_markers
    root = tmp_path / "rec"
    data.write_dataset_json(
        root,
        data.dataset_json(
            robot="fr3",
            joint_names=fr3.joint_names,
            rate_hz=30.0,
            instance=0,
            markers=None,
            source={"kind": "synthetic"},
            seeds={"collection": 0},
            collection={},
        ),
    )
    n_ep = 0
    for ep in np.unique(frames.episode):
        sel = frames.episode == ep
        n = int(sel.sum())
        kind = str(frames.kind[sel][0])
        mk = int(frames.marker[sel][0])
        arr = EpisodeArrays(
            t=np.arange(n) / 30.0,
            q=frames.q[sel],
            tau=frames.tau[sel],
            contact=frames.contact[sel],
            p_base=frames.p_base[sel],
            f_base=np.full((n, 3), np.nan),
        )
        key = data.episode_key(int(frames.configuration[sel][0]), kind, None if mk < 0 else mk)
        info = data.EpisodeInfo(
            file=f"episodes/{key}.parquet",
            key=key,
            session="s0",
            configuration=int(frames.configuration[sel][0]),
            kind=kind,  # type: ignore[arg-type]
            marker_id=None if mk < 0 else mk,
            point_index=None,
            instance=0,
            n_frames=n,
            rate_hz=30.0,
            episode_seed=0,
            target=None,
            extra={},
        )
        data.write_episode(root, arr, info, fr3.joint_names)
        n_ep += 1
    rc = _live(
        [
            "--robot",
            "fr3",
            "--bundle",
            str(bundles["unitac"]),
            "--source",
            "replay",
            "--data",
            str(root),
            "--tare",
            "0.09",
            "--quiet",
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert f"{n_ep} episodes at 30 Hz" in out
    total = len(frames)
    assert f"summary: {total} frames" in out
    # each of the three postures was tared: 4 frames (0.1 s >= 0.09 s) of its no-contact episode
    assert "error against the recorded labels" in out
    est = int(out.split(" frames in ")[1].split("estimates")[0].split(", ")[1])
    assert est == total - 3 * 4
