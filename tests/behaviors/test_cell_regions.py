"""Region probabilities from the surface-cell classifier: the share maths on a planted map."""

from __future__ import annotations

import numpy as np
import pytest

from unitac.behaviors.cells import CellRegions, cell_shares, region_matrix
from unitac.behaviors.regions import parse_region_map
from unitac.errors import ConfigError
from unitac.models.cells import CellModel, Surface, partition_cells
from unitac.robots.model import RobotModel

MAP = """
robot: two_link
regions:
  - name: near
    link: l1
    box: {min: [0.0, -0.1, -0.1], max: [0.25, 0.1, 0.1]}
    action: wave
  - name: far
    link: l1
    box: {min: [0.25, -0.1, -0.1], max: [0.6, 0.1, 0.1]}
    action: beep
"""


def test_cell_shares_and_region_sums() -> None:
    cell = np.array([0, 0, 0, 1, 1, 2])
    region = np.array([0, 0, -1, 1, 1, -1])  # -1: no region
    share = cell_shares(cell, region, 2)
    np.testing.assert_allclose(share, [[2 / 3, 0.0], [0.0, 1.0], [0.0, 0.0]])
    # p(no contact) 0.1, cells 0.3 / 0.5 / 0.1
    p = region_matrix(np.array([[0.1, 0.3, 0.5, 0.1]]), share)
    np.testing.assert_allclose(p, [[0.2, 0.5]])
    # the rest is "no region": no contact 0.1 + cell 0's third 0.1 + cell 2's 0.1
    assert 1.0 - p.sum() == pytest.approx(0.3)
    with pytest.raises(ConfigError, match="differ"):
        cell_shares(cell, region[:3], 2)


def _surface(robot: RobotModel) -> tuple[Surface, np.ndarray]:
    pts = robot.sample_surface(400, rng=np.random.default_rng(0))
    links = tuple(sorted({p.link for p in pts}))
    surf = Surface(
        links,
        np.array([links.index(p.link) for p in pts], dtype=np.int64),
        np.array([p.p_link for p in pts]),
    )
    labels = np.array([robot.region_of(p.link, p.p_link, p.normal_link) for p in pts], dtype=object)
    return surf, labels


def _sure_of(cls: int, k: int, d: int = 2) -> CellModel:
    """A model that gives class `cls` (0 no contact, 1 + cell) probability ~1 for any input."""
    w = np.zeros((k + 1, d), dtype=np.float32)
    b = np.zeros(k + 1, dtype=np.float32)
    b[cls] = 30.0
    return CellModel(((w, b),), np.arange(k), 1.0)


def test_a_sure_cell_gives_its_regions_share(two_link: RobotModel) -> None:
    cls = parse_region_map(MAP).bind(two_link)
    surf, labels = _surface(two_link)
    cell = partition_cells(surf.link_index, surf.p_link, cells=12, seed=0)
    k = int(cell.max()) + 1
    q = np.array([0.7])
    # where each sample lies, by the map at q, one sample at a time (the box is in l1's
    # frame: a base sample inside it is "near" too)
    region = []
    for li, p, lab in zip(surf.link_index, surf.p_link, labels, strict=True):
        r = cls.classify(two_link.point_base(surf.links[int(li)], p, q), q, label=str(lab))
        region.append(None if r is None else r.name)
    reg = np.array(region, dtype=object)
    assert {"near", "far", None} <= set(region)
    for c in range(k):
        model = CellModel(_sure_of(c + 1, k).layers, cell, 1.0)
        probs = CellRegions(cls, model, surf, labels).region_probs(np.zeros(2), q)
        for name in ("near", "far"):
            assert probs.get(name, 0.0) == pytest.approx(float(np.mean(reg[cell == c] == name)))
        assert sum(probs.values()) == pytest.approx(float(np.mean(reg[cell == c] != None)))  # noqa: E711
    # sure of no contact: no region at all
    none = CellRegions(cls, CellModel(_sure_of(0, k).layers, cell, 1.0), surf, labels)
    assert sum(none.region_probs(np.zeros(2), q).values()) < 1e-6
    many = none.probs_many(np.tile(np.eye(k + 1)[1], (3, 1)), np.tile(q, (3, 1)))
    one = CellRegions(cls, CellModel(_sure_of(1, k).layers, cell, 1.0), surf, labels)
    sure = one.region_probs(np.zeros(2), q)
    assert len(many) == 3
    for name in ("near", "far"):
        assert many[2].get(name, 0.0) == pytest.approx(sure.get(name, 0.0), abs=1e-6)


def test_sample_cells_must_match_the_surface(two_link: RobotModel) -> None:
    cls = parse_region_map(MAP).bind(two_link)
    surf, labels = _surface(two_link)
    with pytest.raises(ConfigError, match="sample cells for"):
        CellRegions(cls, _sure_of(1, 3), surf, labels)


def test_the_pool_of_two_members_that_agree_is_surer_than_either() -> None:
    from unitac.behaviors.cells import as_matrix, cell_pool

    names = ("a", "b")
    cells = as_matrix({"a": 0.8, "b": 0.1}, names)
    cur = as_matrix({"a": 0.85, "b": 0.05}, names)
    m = cell_pool(cells, cur, a=1.0, b=1.0)
    np.testing.assert_allclose(m.sum(), 1.0)
    assert m[0, 0] > 0.85
    # exponent 0 on the cells: the current confidence alone
    np.testing.assert_allclose(cell_pool(cells, cur, a=0.0, b=1.0), cur / cur.sum(), atol=1e-12)
    # they disagree: less sure than the current member
    other = as_matrix({"b": 0.8}, names)
    assert cell_pool(other, cur, a=1.0, b=1.0)[0, 0] < 0.85


class _Out:
    def __init__(self, k: int, p: np.ndarray) -> None:
        self.index = np.array([k])
        self.p_base = p[None]


class _Refiner:
    """A live refiner that chooses (3, 3, 3) on odd calls and falls back on even ones."""

    marker = "the refiner's own attribute"

    def __init__(self) -> None:
        self.calls = 0

    def step(self, q, tau_in, tare, q_rest, p_learned, **kw):  # type: ignore[no-untyped-def]
        self.calls += 1
        return _Out(0 if self.calls % 2 else -1, np.full(3, 3.0))


def test_the_recorder_gives_the_inputs_of_the_frame_of_an_estimate() -> None:
    from unitac.behaviors.cells import InputRecorder

    rec = InputRecorder(_Refiner())
    assert rec.marker == "the refiner's own attribute"
    q, tau, tare, qr = np.ones(2), np.array([0.5, 1.0]), np.zeros(2), np.full(2, 0.1)
    rec.step(q, tau, tare, qr, np.zeros(3), tau_frame=tau)
    got = rec.inputs_for(np.full(3, 3.0))  # the refined point
    assert got is not None and np.array_equal(got[1], tau)
    assert rec.inputs_for(np.zeros(3)) is None  # another estimate
    rec.step(q, 2 * tau, tare, qr, np.ones(3))  # falls back: the learned point is the estimate
    got = rec.inputs_for(np.ones(3))
    assert got is not None and np.array_equal(got[1], 2 * tau)
    assert rec.inputs_for(np.full(3, 3.0)) is None


class _Inner:
    def region_probs(self, point, q, label=None):  # type: ignore[no-untyped-def]
        return {"near": 0.85, "far": 0.05}


class _FakeBundle:
    """input_features: the press torque itself; normalisation: identity."""

    def input_features(self, q, tau, *, tare=None, q_rest=None):  # type: ignore[no-untyped-def]
        return np.asarray(tau)

    def tensor(self, name: str) -> np.ndarray:
        return np.ones(1) if name == "in_scale" else np.zeros(1)


def test_the_cell_pool_applies_where_the_frames_inputs_are_known(two_link: RobotModel) -> None:
    from unitac.behaviors.cells import CellPool, InputRecorder

    cls = parse_region_map(MAP).bind(two_link)
    surf, labels = _surface(two_link)
    cell = partition_cells(surf.link_index, surf.p_link, cells=12, seed=0)
    k = int(cell.max()) + 1
    q = np.array([0.0])
    regions = CellRegions(cls, CellModel(_sure_of(0, k).layers, cell, 1.0), surf, labels)
    rec = InputRecorder(_Refiner())
    pool = CellPool(_Inner(), regions, rec, _FakeBundle(), a=1.0, b=1.0)
    # no refined frame yet: the inner confidence alone
    assert pool.region_probs(np.full(3, 3.0), q) == {"near": 0.85, "far": 0.05}
    rec.step(q, np.zeros(2), np.zeros(2), q, np.zeros(3))
    # the cells are sure of no contact: pooled, "near" falls far below the inner 0.85
    p = pool.region_probs(np.full(3, 3.0), q)
    assert p["near"] < 0.2 and pool.pooled == 1 and pool.alone == 1


def test_a_pool_must_act_no_worse_at_every_gate() -> None:
    from unitac.cells_fit import no_worse

    right0, wrong0 = [287, 263], [7, 3]
    assert no_worse([290, 263], [7, 1], right0, wrong0)
    # fewer wrong by acting less (Spot's pools): refused
    assert not no_worse([265, 221], [3, 0], right0, wrong0)
    # more right but one more wrong at a gate: refused
    assert not no_worse([300, 270], [8, 3], right0, wrong0)
