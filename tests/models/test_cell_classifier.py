"""The surface-cell classifier: the partition, a bundle round trip, a planted two-link
separation and the temperature fit."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from unitac.errors import BundleError, ConfigError
from unitac.models import cells as C
from unitac.models.bundle import Bundle
from unitac.robots.model import RobotModel


def test_every_sample_is_in_one_cell_on_one_link() -> None:
    rng = np.random.default_rng(0)
    link_index = np.repeat([0, 1, 2], [300, 100, 4])
    p_link = rng.uniform(-0.2, 0.2, size=(link_index.size, 3))
    # a sample of link 1 placed exactly where samples of link 0 are: still its own link's cell
    p_link[300] = p_link[0]
    cell = C.partition_cells(link_index, p_link, cells=20, seed=0)
    assert cell.shape == link_index.shape and cell.min() == 0
    k = int(cell.max()) + 1
    assert set(np.unique(cell)) == set(range(k))  # no empty cell
    for c in range(k):
        assert np.unique(link_index[cell == c]).size == 1
    # cells in proportion to the samples: 15 / 5 / 1 of 20 requested
    per_link = [np.unique(cell[link_index == lk]).size for lk in range(3)]
    assert per_link[0] >= 12 and 3 <= per_link[1] <= 5 and per_link[2] == 1
    # seeded: the same partition again
    np.testing.assert_array_equal(cell, C.partition_cells(link_index, p_link, cells=20, seed=0))
    # compact cells: a cell's samples are nearer its own centre than a typical other sample
    c0 = cell == cell[0]
    spread = np.linalg.norm(p_link[c0] - p_link[c0].mean(axis=0), axis=1).max()
    assert spread < 0.2


def test_bad_partitions_are_refused() -> None:
    with pytest.raises(ConfigError, match="cells=0 must be >= 1"):
        C.partition_cells(np.zeros(3, dtype=np.int64), np.zeros((3, 3)), cells=0)
    with pytest.raises(ConfigError, match="same S >= 1 samples"):
        C.partition_cells(np.zeros(2, dtype=np.int64), np.zeros((3, 3)), cells=2)


def _model(k: int, d: int = 3, seed: int = 1) -> C.CellModel:
    rng = np.random.default_rng(seed)
    layers = (
        (rng.normal(size=(8, d)).astype(np.float32), rng.normal(size=8).astype(np.float32)),
        (rng.normal(size=(k + 1, 8)).astype(np.float32), rng.normal(size=k + 1).astype(np.float32)),
    )
    return C.CellModel(layers, np.repeat(np.arange(k), 3), 1.7, {"frames": 5})


def test_cell_model_round_trips_through_a_bundle(tmp_path: Path) -> None:
    m = _model(4)
    b = Bundle({"format": "x"}, {})
    assert C.CellModel.from_bundle(b) is None
    m.store(b)
    back = C.CellModel.from_bundle(b)
    assert back is not None and back.cells == 4 and back.temperature == pytest.approx(1.7)
    x = np.random.default_rng(2).normal(size=(6, 3))
    np.testing.assert_allclose(back.probs(x), m.probs(x), rtol=1e-6)
    np.testing.assert_allclose(m.probs(x).sum(axis=1), 1.0)
    assert b.config["cells"]["version"] == 1 and b.config["cells"]["hidden"] == [8]
    b.config["cells"]["version"] = 7
    with pytest.raises(BundleError, match="unknown version; valid: 1"):
        C.CellModel.from_bundle(b)


def test_a_cell_model_must_have_an_output_per_class() -> None:
    m = _model(4)
    with pytest.raises(BundleError, match="expected 6"):
        C.CellModel(m.layers, np.repeat(np.arange(5), 2))


def _planted_touches(
    arm: RobotModel, links: tuple[str, str], n: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised-like inputs [unit(tau_ext), |tau_ext| / 10] of touches tau_ext = -J^T f at
    random points of two links and random postures, and the touched link (0 or 1) + 1."""
    rng = np.random.default_rng(seed)
    x, y = [], []
    for j, link in enumerate(links):
        pts = arm.sample_surface(n, rng=rng, links=(link,))
        for sp in pts:
            q = np.asarray(arm.home) + rng.uniform(-0.4, 0.4, size=arm.n)
            f = -arm.normal_base(sp.link, sp.normal_link, q) * rng.uniform(5, 25)
            tau = -arm.point_jacobian(sp.link, sp.p_link, q).T @ f
            tau = tau + rng.normal(0.0, 0.02, size=arm.n)
            x.append(np.r_[tau / max(np.linalg.norm(tau), 0.01), np.linalg.norm(tau) / 10])
            y.append(j + 1)
    return np.array(x), np.array(y, dtype=np.int64)


def test_the_classifier_separates_two_links(arm: RobotModel) -> None:
    # l2 loads joints 1-2 only, l3 also joint 3: the torque direction tells them apart
    links = ("l2", "l3")
    x, y = _planted_touches(arm, links, 150, seed=0)
    data = C.TrainingSet(x, y, np.zeros(y.size, dtype=bool))
    model = C.train_cells(data, np.array([0, 1]), hidden=(32,), epochs=200, batch=32, lr=3e-3)
    xt, yt = _planted_touches(arm, links, 60, seed=1)
    pred = np.argmax(model.probs(xt), axis=1)
    assert float(np.mean(pred == yt)) >= 0.9
    # a classifier that never saw the torques cannot: chance
    blind = C.train_cells(
        C.TrainingSet(np.zeros_like(x), y, data.generated), np.array([0, 1]), hidden=(8,), epochs=5
    )
    assert float(np.mean(np.argmax(blind.probs(xt), axis=1) == yt)) <= 0.6
    # and a held-out temperature fit keeps the classifier's ranking, lowering the log loss
    fitted, rep = C.fit_temperature(model, xt, yt)
    assert rep["log_loss"] <= rep["log_loss_t1"] + 1e-9
    assert np.array_equal(np.argmax(fitted.probs(xt), axis=1), pred)


def test_nearest_samples_finds_the_sample_under_a_posed_point(arm: RobotModel) -> None:
    pts = arm.sample_surface(200, rng=np.random.default_rng(4))
    links = tuple(sorted({p.link for p in pts}))
    surf = C.Surface(
        links,
        np.array([links.index(p.link) for p in pts], dtype=np.int64),
        np.array([p.p_link for p in pts]),
    )
    rng = np.random.default_rng(5)
    pick = rng.integers(0, len(pts), size=30)
    q = np.asarray(arm.home) + rng.uniform(-0.5, 0.5, size=(30, arm.n))
    p_base = np.array(
        [arm.point_base(pts[i].link, pts[i].p_link, qi) for i, qi in zip(pick, q, strict=True)]
    )
    np.testing.assert_array_equal(C.nearest_samples(arm, surf, p_base, q), pick)


def test_a_bundle_with_cells_saves_and_loads(
    tmp_path: Path, arm: RobotModel, arm_markers: Any, arm_frames: Any
) -> None:
    """A real (small) bundle of our method: its training frames by cell, the generated ones
    among them, the classifier stored, saved to disk and loaded back (schema checked)."""
    from unitac.models.train import TrainOptions, train

    torch.set_num_threads(1)
    opts = TrainOptions(epochs=3, surface_points=300, augment=200)
    b = train("unitac", arm_frames, robot=arm, markers=arm_markers, options=opts)
    surf = C.Surface.of_bundle(b)
    cell = C.partition_cells(surf.link_index, surf.p_link, cells=8, seed=0)
    ts = C.training_set(b, arm_frames, arm, cell)
    assert int(ts.generated.sum()) == 200 and set(np.unique(ts.y)) <= set(range(cell.max() + 2))
    assert 0 in ts.y and int(np.sum(ts.y > 0)) > 200  # rest frames and touches of the recordings
    # the recordings' touches are at the markers: their cells are those under the markers
    m = C.train_cells(ts, cell, hidden=(16,), epochs=2)
    m.store(b)
    path = b.save(tmp_path / "b")
    back = C.CellModel.from_bundle(Bundle.load(path))
    assert back is not None
    np.testing.assert_allclose(back.probs(ts.x_n[:20]), m.probs(ts.x_n[:20]), rtol=1e-5)
    np.testing.assert_array_equal(back.sample_cell, cell)
