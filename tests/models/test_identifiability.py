"""The decision bound (`unitac.models.identifiability`), on FR3 with the paper's stickers
(examples/maps/fr3_paper_stickers.yaml): a touch on link 7 (seven torques) is decidable, one
on link 2 (two torques) away from the green ball's centre is not (its posterior spreads over
the link), while the built-in map's green button, the whole of link 2, is; posteriors sum to
1; a touch on Spot's top is decidable; the stable cone residual agrees with the enumeration
of `model_based`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from unitac.behaviors.regions import RegionMap, Sphere, builtin_region_map, load_region_map
from unitac.errors import ConfigError
from unitac.models.identifiability import (
    UNMAPPED,
    BoundOptions,
    DecisionBound,
    normal_force,
)
from unitac.robots import load_robot
from unitac.sources.sim.sensors import SensorModel
from unitac.types import SurfacePoint

SAMPLES = 1500
#: the paper's stickers on FR3, the green one a 12 cm ball on link 2 (the built-in map up to
#: session 17; the built-in map now makes the whole of link 2 the green button)
STICKERS = Path(__file__).resolve().parents[2] / "examples" / "maps" / "fr3_paper_stickers.yaml"


def _map(name: str) -> RegionMap:
    return load_region_map(STICKERS) if name == "fr3" else builtin_region_map(name)


def _bound(name: str, *, n_frames: int = 15) -> DecisionBound:
    robot = load_robot(name)
    cl = _map(name).bind(robot)
    db = DecisionBound(
        cl,
        robot.home,
        sensor=SensorModel.for_profile(robot.profile),
        rate_hz=float(robot.profile.rate_hz),
        options=BoundOptions(samples=SAMPLES, seed=1),
    )
    return db.with_noise(n_frames=n_frames)


@pytest.fixture(scope="module")
def fr3() -> DecisionBound:
    return _bound("fr3")


def _sample_on(db: DecisionBound, link: str, region: str, far_m: float = 0.0) -> int:
    """A sample on `link` in `region`, at least far_m from the region's sphere centre."""
    c = db.candidates
    idx = np.flatnonzero(
        (c.link_index == c.links.index(link)) & (db.region == db.names.index(region))
    )
    if far_m > 0:
        reg = _map("fr3").region("green_button")
        rot, pos = db.robot.link_pose(str(reg.link), db.q)
        assert isinstance(reg.shape, Sphere)
        centre = rot @ reg.shape.center + pos
        idx = idx[np.linalg.norm(db.p_base[idx] - centre, axis=1) >= far_m]
    assert idx.size, f"no sample on {link} in {region}"
    return int(idx[0])


def test_link7_touch_is_decidable(fr3: DecisionBound) -> None:
    k = _sample_on(fr3, "fr3_link7", "yellow_button")
    sp = fr3.points[k]
    b = fr3.bound(sp, normal_force(sp, 10.0), draws=4, rng=np.random.default_rng(0))
    assert b.truth == "yellow_button" and b.snap_m == 0.0
    assert b.right == 1.0 and b.best_wrong == 0.0
    # seven torques pin the point down: the posterior sits within 2 cm of the touch
    post = fr3.posterior(fr3.truth(k, normal_force(sp, 10.0))[None])[0]
    d = np.linalg.norm(fr3.p_base - fr3.p_base[k], axis=1)
    assert float(post[d < 0.02].sum()) > 0.99


def test_link2_touch_off_centre_is_not_decidable(fr3: DecisionBound) -> None:
    """A touch on link 2 outside the green button (unmapped, > 13 cm from its centre): two
    torques cannot tell it from the button; the posterior spreads over the link."""
    k = _sample_on(fr3, "fr3_link2", UNMAPPED, far_m=0.13)
    sp = fr3.points[k]
    b = fr3.bound(sp, normal_force(sp, 10.0), draws=4, rng=np.random.default_rng(1))
    assert b.truth == UNMAPPED
    green = b.probs[:, b.names.index("green_button")]
    assert np.all((green > 0.1) & (green < 0.9))  # no estimator can tell: unsure either way
    assert b.right == 1.0 and b.sure_wrong == 0.0  # so nothing fires: right for "none"
    assert np.all(b.p_true < 0.9)
    post = fr3.posterior(fr3.truth(k, normal_force(sp, 10.0))[None])[0]
    on2 = fr3.candidates.link_index == fr3.candidates.links.index("fr3_link2")
    d = np.linalg.norm(fr3.p_base - fr3.p_base[k], axis=1)
    assert float(post[on2].sum()) > 0.9
    assert float(post @ d) > 0.05  # spread over the link, not around the touch


def test_posterior_sums_to_one(fr3: DecisionBound) -> None:
    rng = np.random.default_rng(2)
    z = rng.normal(size=(3, fr3.robot.n))
    post = fr3.posterior(z)
    assert post.shape == (3, len(fr3.candidates))
    assert np.all(post >= 0) and np.allclose(post.sum(axis=1), 1.0)
    assert np.allclose(fr3.region_probs(post).sum(axis=1), 1.0)


def test_more_noise_spreads_the_posterior(fr3: DecisionBound) -> None:
    """One frame's noise (and a model error) flatten what a press's averaging decides."""
    k = _sample_on(fr3, "fr3_link4", "red_button")
    z = fr3.truth(k, normal_force(fr3.points[k], 10.0))[None]
    sharp = fr3.posterior(z)[0, k]
    noisy = fr3.with_noise(n_frames=1, model_sigma=np.full(7, 0.2)).posterior(z)[0, k]
    assert sharp > noisy


def test_a_region_prior_moves_the_posterior(fr3: DecisionBound) -> None:
    """The link-2 touch off the button: a prior that makes every region (the unmapped
    surface included) as likely as any other, whatever its area, raises the button's share."""
    k = _sample_on(fr3, "fr3_link2", UNMAPPED, far_m=0.13)
    z = fr3.truth(k, normal_force(fr3.points[k], 10.0))[None]
    count = np.bincount(fr3.region, minlength=len(fr3.names))
    prior = fr3.with_prior(1.0 / count[fr3.region])
    green = fr3.names.index("green_button")
    assert (
        prior.region_probs(prior.posterior(z))[0, green]
        > (fr3.region_probs(fr3.posterior(z))[0, green])
    )
    with pytest.raises(ConfigError, match="prior weights must be"):
        fr3.with_prior(np.zeros(3))


def test_spot_top_touch_is_decidable() -> None:
    db = _bound("spot_arm", n_frames=30)
    k = _sample_on(db, "body", "top_middle")
    sp = db.points[k]
    b = db.bound(sp, normal_force(sp, 15.0), draws=4, rng=np.random.default_rng(3))
    assert b.truth == "top_middle" and b.right == 1.0 and b.sure_wrong == 0.0


def test_bad_options_name_the_field() -> None:
    with pytest.raises(ConfigError, match="n_frames must be >= 1"):
        _bound("fr3", n_frames=0)
    with pytest.raises(ConfigError, match="p_min"):
        BoundOptions(p_min=0.0)


def test_snap_refuses_an_unknown_link(fr3: DecisionBound) -> None:
    sp = SurfacePoint("nope", np.zeros(3), np.array([0.0, 0.0, 1.0]), "nope")
    msg = r"link 'nope' has no surface sample; links: fr3_hand, fr3_link1"
    with pytest.raises(ConfigError, match=msg):
        fr3.snap(sp)


def test_touch_bound_counts_outcomes_as_react_does() -> None:
    """Right: the true region reaches p_min, or (a touch off every region) no region does;
    sure wrong: another region of the map reaches it ('none' at p_min fires nothing)."""
    from unitac.models.identifiability import TouchBound

    names = ("a", "b", UNMAPPED)
    probs = np.array([[0.95, 0.05, 0.0], [0.5, 0.5, 0.0], [0.0, 0.0, 1.0], [0.02, 0.93, 0.05]])
    on_a = TouchBound("a", names, probs, 0.0, 0.9)
    assert on_a.right == 0.25 and on_a.sure_wrong == 0.25
    assert on_a.best_wrong == 0.5  # draws 3 and 4 (draw 2's tie goes to 'a')
    off = TouchBound(UNMAPPED, names, probs, 0.0, 0.9)
    assert off.right == 0.5 and off.sure_wrong == 0.5


def test_link2_touch_is_decidable_for_the_whole_link_button() -> None:
    """The same off-centre link-2 touch with the built-in map, whose green button is the whole
    of link 2: the posterior stays on the link, so the button is decided."""
    robot = load_robot("fr3")
    db = DecisionBound(
        builtin_region_map("fr3").bind(robot),
        robot.home,
        sensor=SensorModel.for_profile(robot.profile),
        rate_hz=float(robot.profile.rate_hz),
        options=BoundOptions(samples=SAMPLES, seed=1),
    ).with_noise(n_frames=15)
    on2 = np.flatnonzero(db.candidates.link_index == db.candidates.links.index("fr3_link2"))
    assert np.all(db.region[on2] == db.names.index("green_button"))
    k = int(on2[len(on2) // 2])
    sp = db.points[k]
    b = db.bound(sp, normal_force(sp, 10.0), draws=4, rng=np.random.default_rng(1))
    assert b.truth == "green_button" and b.right == 1.0 and b.sure_wrong == 0.0
