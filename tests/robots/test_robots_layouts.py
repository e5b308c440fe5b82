# ruff: noqa: E501  (message patterns read best unbroken)
"""Marker layouts: the paper's counts, spread, reachability, determinism; random layouts; errors."""

from __future__ import annotations

import numpy as np
import pytest

from unitac.errors import ConfigError, UnknownNameError
from unitac.robots import MarkerSet, load_robot
from unitac.robots.layouts import (
    FR3_PAPER_LINKS,
    SPOT_PAPER_COUNTS,
    make_layout,
    paper_layout,
    random_layout,
)
from unitac.robots.surface import geom_in_body, signed_distance


@pytest.fixture(scope="module")
def spot_paper() -> MarkerSet:
    return paper_layout(load_robot("spot_arm"))


def _on_surface(robot_name: str, ms: MarkerSet) -> None:
    r = load_robot(robot_name)
    for mk in ms:
        d = []
        for g in r.surface_geoms(mk.link):
            rot, pos = geom_in_body(r.model, g)
            d.append(abs(signed_distance(r.model, g, rot.T @ (mk.point.p_link - pos))))
        assert min(d) < 1e-9


def test_spot_paper_layout_counts(spot_paper: MarkerSet) -> None:
    assert len(spot_paper) == 104
    assert spot_paper.region_counts() == SPOT_PAPER_COUNTS
    assert spot_paper.ids == tuple(range(104))
    links = {mk.link for mk in spot_paper}
    assert not any("leg" in lk for lk in links)  # legs excluded
    assert all(mk.link == "body" for mk in spot_paper if mk.region != "arm")
    _on_surface("spot_arm", spot_paper)


#: where the markers of each body face lie in Spot's body frame: (axis, sign, bound [m]), i.e.
#: sign * p_link[axis] > bound (left: y > 5 cm, rear: x < -25 cm, ...)
FACE_RULES = {
    "left": (1, 1.0, 0.05),
    "right": (1, -1.0, 0.05),
    "front": (0, 1.0, 0.3),
    "rear": (0, -1.0, 0.25),
    "top": (2, 1.0, 0.05),
}


def test_spot_paper_layout_faces_match_positions(spot_paper: MarkerSet) -> None:
    """Left markers lie on the +y side, front ones ahead of the centre, top ones high, etc.;
    every marker is on a known face or on the arm, and every face has markers."""
    seen: set[str] = set()
    for mk in spot_paper:
        seen.add(mk.region)
        if mk.region == "arm":
            assert mk.link.startswith("arm"), (mk.id, mk.link)
            continue
        assert mk.region in FACE_RULES, f"marker {mk.id}: unknown region {mk.region!r}"
        axis, sign, bound = FACE_RULES[mk.region]
        assert mk.link == "body" and sign * mk.point.p_link[axis] > bound, (
            mk.id,
            mk.region,
            mk.point.p_link,
        )
    assert seen == {*FACE_RULES, "arm"}


def test_spot_paper_layout_is_spread_and_reachable(spot_paper: MarkerSet) -> None:
    r = load_robot("spot_arm")
    for region in ("left", "right", "top"):
        p = np.array([mk.point.p_link for mk in spot_paper if mk.region == region])
        d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(len(p))
        nearest = d.min(axis=1)
        assert nearest.min() > 0.02  # no two markers nearly on top of each other
        assert np.ptp(p[:, 0]) > 0.6  # they cover the body's length (0.89 m)
    # top markers are not under the stowed arm: 5 cm along the normal is free of robot geometry
    m = r.model
    import mujoco

    d = mujoco.MjData(m)
    d.qpos[:] = r.qpos(r.home)
    mujoco.mj_kinematics(m, d)
    geoms = [g for g in range(m.ngeom) if m.geom_contype[g]]
    for mk in spot_paper:
        probe = r.point_base(mk.link, mk.point.p_link + 0.04 * mk.point.normal_link, r.home)
        world = d.xmat[r.body_id("body")].reshape(3, 3) @ probe + d.xpos[r.body_id("body")]
        for g in geoms:
            local = d.geom_xmat[g].reshape(3, 3).T @ (world - d.geom_xpos[g])
            assert signed_distance(m, g, local) >= 0.0


def test_paper_layout_is_deterministic(spot_paper: MarkerSet) -> None:
    again = paper_layout(load_robot("spot_arm"))
    assert again.to_json() == spot_paper.to_json()
    other = paper_layout(load_robot("spot_arm"), seed=1)
    assert other.to_json() != spot_paper.to_json()


def test_fr3_paper_layout_covers_every_link() -> None:
    ms = paper_layout(load_robot("fr3"))
    assert len(ms) == 10
    counts = ms.region_counts()
    assert set(counts) == set(FR3_PAPER_LINKS)
    assert all(c >= 1 for c in counts.values())
    _on_surface("fr3", ms)


def test_random_layout_area_uniform_on_regions(rng: np.random.Generator) -> None:
    r = load_robot("spot_arm")
    ms = random_layout(r, 300, regions=["left", "right"], seed=4)
    counts = ms.region_counts()
    assert set(counts) == {"left", "right"}
    # the two sides have equal area: a binomial(300, 0.5) count stays within 5 sigma
    assert abs(counts["left"] - 150) < 5 * np.sqrt(75)
    assert random_layout(r, 5, links=["arm_link_el0"], seed=1).region_counts() == {"arm": 5}


def test_make_layout_and_errors() -> None:
    r = load_robot("fr3")
    assert len(make_layout(r, "random", n=7, links=["fr3_link2"], seed=2)) == 7
    with pytest.raises(ConfigError, match=r"unknown layout 'grid'; valid layouts: paper, random"):
        make_layout(r, "grid")
    with pytest.raises(ConfigError, match=r"random layout needs a number of markers \(--n N\)"):
        make_layout(r, "random")
    with pytest.raises(ConfigError, match=r"paper layout is fixed"):
        make_layout(r, "paper", n=3)
    with pytest.raises(ConfigError, match=r"at least 1, got 0"):
        random_layout(r, 0)
    with pytest.raises(UnknownNameError, match=r"unknown link 'fr3_link9'"):
        random_layout(r, 3, links=["fr3_link9"])


def test_no_paper_layout_for_other_robots(tmp_path: object) -> None:
    import mujoco

    from unitac.robots.model import RobotModel, RobotSpec

    m = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="b"><joint name="j"/><geom size=".1" mass="1"/></body>'
        "</worldbody></mujoco>"
    )
    r = RobotModel(m, RobotSpec("toy", ("j",), ("j",), "b", ("b",), ("b",), (0.0,)))
    with pytest.raises(
        ConfigError,
        match=r"robot 'toy' has no paper layout.*make random markers: unitac markers --description FILE --layout random --n 20 --out markers\.json",
    ):
        paper_layout(r)


def test_unitac_layout_adds_arm_and_gripper_markers(spot_paper: MarkerSet) -> None:
    from collections import Counter

    from unitac.robots.layouts import SPOT_UNITAC_EXTRA, unitac_layout

    spot = load_robot("spot_arm")
    ours = unitac_layout(spot)
    assert len(ours) == len(spot_paper) + sum(SPOT_UNITAC_EXTRA.values())
    # the paper's markers keep their ids and points; ours follow
    for a, b in zip(spot_paper, ours, strict=False):
        assert a.id == b.id and np.array_equal(a.point.p_link, b.point.p_link)
    extra = Counter(m.region for m in list(ours)[len(spot_paper) :])
    assert extra == Counter(SPOT_UNITAC_EXTRA)
    fr3 = load_robot("fr3")
    assert [m.point.link for m in unitac_layout(fr3)] == [m.point.link for m in paper_layout(fr3)]
