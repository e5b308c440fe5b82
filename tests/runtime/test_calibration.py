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
    tmp_path: Path, fr3: RobotModel, monkeypatch: pytest.MonkeyPatch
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
    # the refinement deferred to the kept frames gives the pairs of refining every frame as
    # it streams (exactly, with the refiner's posture cache off: it is the only difference)
    assert b.config.get("refine") is not None  # FR3 refines its estimate by default
    monkeypatch.setattr("unitac.models.refine.LIVE_CACHE_TOL", 0.0)
    fast = stream_pairs(b, held, robot=fr3, skip_s=0.0, per_recording=4)
    ref = stream_pairs(b, held, robot=fr3, skip_s=0.0, per_recording=4, defer_refine=False)
    np.testing.assert_array_equal(fast.p_est, ref.p_est)
    np.testing.assert_array_equal(fast.force_n, ref.force_n)  # type: ignore[arg-type]
    np.testing.assert_array_equal(fast.age, ref.age)
    section = b.config.pop("refine")  # the network alone: the refinement did move the pairs
    plain = stream_pairs(b, held, robot=fr3, skip_s=0.0, per_recording=4)
    b.config["refine"] = section
    assert np.array_equal(plain.age, ref.age) and not np.allclose(plain.p_est, ref.p_est)
    # every kept pair is a frame in contact; its truth is that frame's contact point
    assert pairs.p_est.shape == pairs.p_true.shape and pairs.p_est.shape[1] == 3
    n_rec = np.unique(held.episode[held.contact]).size
    assert 0 < pairs.p_est.shape[0] <= 4 * n_rec
    for p in pairs.p_true:
        assert np.min(np.linalg.norm(held.p_base[held.contact] - p, axis=1)) < 1e-12
    # what the sensor knew of each estimate: its contact probability (>= 0.5 where decided)
    assert pairs.contact is not None and pairs.force_n is not None
    assert pairs.contact.shape == pairs.force_n.shape == (pairs.p_est.shape[0],)
    assert np.all((pairs.contact >= 0.5) & (pairs.contact <= 1.0))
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
    # the contact probability of each kept frame, and no force (the sensor gives none: NaN)
    assert [k[3][0] for k in keep] == [1.0, 0.95, 0.9]
    assert all(np.isnan(k[3][1]) for k in keep)


def test_auto_k_grows_as_the_root_of_the_pairs() -> None:
    from unitac.runtime.confidence import K_MIN, auto_k

    assert auto_k(1) == K_MIN and auto_k(100) == K_MIN  # small calibrations: the floor
    assert auto_k(1450) == 48  # 16 whole-surface touches per configuration (FR3's demo)
    assert auto_k(4 * 1450) == pytest.approx(2 * 48, abs=1)  # 4x the pairs: 2x the neighbours
    assert all(auto_k(m) <= auto_k(m + 1) for m in range(1, 5000, 37))
    with pytest.raises(ConfigError, match="pairs=0"):
        auto_k(0)


def test_calibration_only_datasets_are_kept_whole(tmp_path: Path) -> None:
    """`calibrate_bundle(calib_only=...)`: every recording of a calibration-only dataset is
    measured (its touches are marker touches, which ``held-out`` alone would drop), merged
    with the held-out point touches, and k is `auto_k` of all the pairs."""
    pytest.importorskip("torch", reason="training needs the train extra")
    from unitac import cli
    from unitac.runtime.confidence import auto_k, calibrate_bundle

    def ok(*argv: str) -> None:
        assert cli.main(list(argv)) == 0, argv

    m, c, d, cd, b = (str(tmp_path / x) for x in ("m.json", "c.json", "d", "cd", "b"))
    ok("markers", "--robot", "fr3", "--layout", "random", "--n", "4", "--seed", "1", "--out", m)
    ok("markers", "--robot", "fr3", "--layout", "random", "--n", "3", "--seed", "2", "--out", c)
    common = ("--robot", "fr3", "--configurations", "2", "--duration", "1.5", "--seed", "3")
    quiet = ("--no-progress", "--quiet")
    ok("collect", *common, "--points", "2", "--markers", m, "--out", d, *quiet)
    ok("collect", *common, "--points", "0", "--markers", c, "--out", cd, *quiet)
    ok("train", "--data", d, "--method", "paper-regression", "--epochs", "1", "--out", b, "--quiet")
    _, held = calibrate_bundle(b, [d], out=tmp_path / "held")
    _, both = calibrate_bundle(b, [d], calib_only=[cd], out=tmp_path / "both")
    assert np.unique(both.episode).size > np.unique(held.episode).size
    np.testing.assert_allclose(both.p_est[: held.p_est.shape[0]], held.p_est)
    assert cd in both.source and both.k == auto_k(both.p_est.shape[0])
    _, fixed = calibrate_bundle(b, [d], calib_only=[cd], k=7, out=tmp_path / "fixed")
    assert fixed.k == 7
    back = Calibration.from_bundle(Bundle.load(tmp_path / "both"))
    assert back is not None and back.k == both.k and back.p_est.shape == both.p_est.shape
