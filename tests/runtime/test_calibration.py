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


class _ScriptedSensor:
    """A sensor whose contact probability and estimate follow a script (one per frame)."""

    def __init__(self, contact: list[float]) -> None:
        self.contact = contact
        self.i = 0

    def update(self, frame: object) -> object:
        from unitac.types import ContactEstimate

        c = self.contact[self.i]
        self.i += 1
        return ContactEstimate(0.0, np.array([float(self.i), 0.0, 0.0]), c)


def test_pairs_are_the_frames_the_dispatcher_decides_on() -> None:
    """Timed from the sensor's onset (not the truth's), from skip_s on, up to the release."""
    from types import SimpleNamespace

    from unitac.runtime.confidence import _decision_frames

    n = 12
    contact = [0.0, 0.0, 0.2, 0.6, 0.9, 1.0, 1.0, 0.95, 0.9, 0.7, 1.0, 1.0]
    frames = SimpleNamespace(
        t=np.arange(n) * 0.1,
        q=np.zeros((n, 1)),
        tau=np.zeros((n, 1)),
        contact=np.array([False] + [True] * (n - 1)),  # the truth starts 0.2 s earlier
    )
    keep = _decision_frames(
        _ScriptedSensor(contact),
        frames,
        np.arange(n),
        0.0,
        0.25,
        0.25,  # type: ignore[arg-type]
    )
    # onset: frame 3 (first >= 0.5); kept from 0.3 s later (frame 6) until the release at
    # frame 9 (0.7 < peak 1.0 - 0.25): frames 10, 11 are not decided on though sure again
    assert [k[0] for k in keep] == [6, 7, 8]
    np.testing.assert_allclose(keep[0][1], [7.0, 0.0, 0.0])
