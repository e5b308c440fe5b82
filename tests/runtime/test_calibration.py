"""A bundle's calibration measured by streaming held-out recordings through the live sensor."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from unitac.errors import ConfigError
from unitac.models import TrainOptions, train
from unitac.models.bundle import Bundle
from unitac.models.synthetic import synthetic_frames
from unitac.robots.markers import MarkerSet
from unitac.robots.model import RobotModel
from unitac.runtime.confidence import (
    Calibration,
    measure_calibration,
    stream_pairs,
)


def test_held_out_pairs_are_the_sensors_estimates_of_true_contacts(
    tmp_path: Path, fr3: RobotModel
) -> None:
    torch = pytest.importorskip("torch", reason="training needs the train extra")
    torch.set_num_threads(1)
    rng = np.random.default_rng(3)
    pts = [fr3.sample_surface(1, rng=rng, links=[lk])[0] for lk in fr3.links[:5]]
    others = [fr3.sample_surface(1, rng=rng, links=[lk])[0] for lk in fr3.links[1:4]]
    markers = MarkerSet.from_points("fr3", "test", pts)
    frames = synthetic_frames(
        fr3, pts, n_configurations=2, frames_per_episode=20, seed=3, points=others
    )
    opts = TrainOptions(epochs=2, seed=0, surface_points=150)
    keep = np.flatnonzero(frames.kind != "point")
    b = train("unitac", frames.subset(keep), robot=fr3, markers=markers, options=opts)
    held = frames.subset(np.flatnonzero(frames.kind != "marker"))
    pairs = stream_pairs(b, held, robot=fr3, skip_s=0.0, per_recording=4)
    # every kept pair is a frame in contact; its truth is that frame's contact point
    assert pairs.p_est.shape == pairs.p_true.shape and pairs.p_est.shape[1] == 3
    n_rec = np.unique(held.episode[held.contact]).size
    assert 0 < pairs.p_est.shape[0] <= 4 * n_rec
    for p in pairs.p_true:
        assert np.min(np.linalg.norm(held.p_base[held.contact] - p, axis=1)) < 1e-12
    cal = measure_calibration(b, held, robot=fr3, skip_s=0.0, per_recording=4, k=5)
    cal.store(b)
    saved = Bundle.load(b.save(tmp_path / "b"))
    back = Calibration.from_bundle(saved)
    assert back is not None and back.k == 5
    np.testing.assert_allclose(back.p_est, cal.p_est, atol=1e-6)
    assert saved.config["calibration"]["pairs"] == cal.p_est.shape[0]
    # recordings without any touch cannot calibrate anything
    rest = frames.subset(np.flatnonzero(frames.kind == "no_contact"))
    with pytest.raises(ConfigError, match="cannot calibrate"):
        measure_calibration(b, rest, robot=fr3)
