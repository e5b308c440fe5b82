"""Region probabilities from the bundle's surface-cell classifier (`unitac.models.cells`).

p(region) = sum over cells c of p(c) x share(c, region), where share(c, region) is the share
of cell c's surface samples that the region map puts in the region at the current posture
(each sample with its face label, the robot's own ``region_of``). The rest, p(no contact) and
the cells' shares of no region, is "no region". Any map: the classifier is trained once, the
map enters only through the shares, which are recomputed when the posture moves by more than
`q_tol` (the robot is still while a touch is decided).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..types import FloatArray
from .regions import RegionClassifier


class CellModel(Protocol):
    """What a region map needs of a cell classifier (`unitac.models.cells.CellModel`)."""

    @property
    def sample_cell(self) -> NDArray[np.int64]:
        """(S,) the cell of each surface sample."""

    def probs(self, x_n: FloatArray) -> FloatArray:
        """p(class) (N, 1 + K) of normalised inputs (N, d); class 0 no contact."""


class Surface(Protocol):
    """The bundle's surface samples (`unitac.models.cells.Surface`)."""

    @property
    def links(self) -> tuple[str, ...]:
        """(L,) link names."""

    @property
    def link_index(self) -> NDArray[np.int64]:
        """(S,) each sample's link."""

    @property
    def p_link(self) -> FloatArray:
        """(S, 3) [m] each sample in its link's frame."""


def cell_shares(
    sample_cell: NDArray[np.int64], sample_region: NDArray[np.int64], regions: int
) -> FloatArray:
    """share (K, R): of each cell's samples, the share in each region. sample_cell (S,) in
    0..K-1; sample_region (S,) the region index of each sample, -1: none; regions: R."""
    cell = np.asarray(sample_cell, dtype=np.int64).reshape(-1)
    reg = np.asarray(sample_region, dtype=np.int64).reshape(-1)
    if cell.shape != reg.shape:
        raise ConfigError(
            f"sample_cell {cell.shape} and sample_region {reg.shape} differ", field="cells"
        )
    k = int(cell.max()) + 1
    counts = np.zeros((k, regions + 1))
    np.add.at(counts, (cell, np.where(reg < 0, regions, reg)), 1.0)
    out: FloatArray = counts[:, :regions] / np.maximum(counts.sum(axis=1, keepdims=True), 1.0)
    return out


def region_matrix(p_class: FloatArray, share: FloatArray) -> FloatArray:
    """p(region) (N, R) from the classes' probabilities p_class (N, 1 + K) (class 0 no
    contact) and the cells' shares (K, R)."""
    p = np.atleast_2d(np.asarray(p_class, dtype=np.float64))
    out: FloatArray = p[:, 1:] @ share
    return out


class CellRegions:
    """`CellModel` probabilities turned into region probabilities for one region map.

    classifier: the map bound to the robot; model: the bundle's cell classifier; surface: the
    bundle's surface samples (`Surface.of_bundle`), labels (S,) their face labels
    (`unitac.behaviors.physics_confidence.candidate_labels`); q_tol [rad]."""

    def __init__(
        self,
        classifier: RegionClassifier,
        model: CellModel,
        surface: Surface,
        labels: NDArray[np.object_],
        *,
        q_tol: float = 0.01,
    ) -> None:
        if model.sample_cell.shape[0] != surface.link_index.shape[0]:
            raise ConfigError(
                f"cells: {model.sample_cell.shape[0]} sample cells for "
                f"{surface.link_index.shape[0]} surface samples",
                field="cells",
            )
        self.classifier = classifier
        self.model = model
        self.surface = surface
        self.labels = [str(x) for x in labels]
        self.names = tuple(r.name for r in classifier.map.regions)
        self.q_tol = q_tol
        self._q: FloatArray | None = None
        self._share: FloatArray | None = None

    def shares(self, q: FloatArray) -> FloatArray:
        """(K, R) the cells' region shares at posture q (n,) [rad] (cached while q holds)."""
        qv = np.asarray(q, dtype=np.float64)
        if (
            self._share is not None
            and self._q is not None
            and float(np.max(np.abs(qv - self._q))) <= self.q_tol
        ):
            return self._share
        model = self.classifier.model
        rot, org = model.link_poses(self.surface.links, qv)
        li = self.surface.link_index
        p_base = np.einsum("sij,sj->si", rot[0, li], self.surface.p_link) + org[0, li]
        found = self.classifier.classify_many(p_base, qv, self.labels)
        reg = np.array([-1 if r is None else self.names.index(r.name) for r in found])
        self._share = cell_shares(self.model.sample_cell, reg, len(self.names))
        self._q = qv.copy()
        return self._share

    def region_probs(self, x_n: FloatArray, q: FloatArray) -> Mapping[str, float]:
        """Region -> probability (sum <= 1) of one frame's normalised network input x_n (d,)
        at posture q (n,) [rad]."""
        pr = region_matrix(self.model.probs(x_n), self.shares(q))[0]
        return {n: float(v) for n, v in zip(self.names, pr, strict=True) if v > 0.0}

    def probs_many(self, p_class: FloatArray, q: FloatArray) -> list[Mapping[str, float]]:
        """`region_probs` of N frames from their class probabilities (N, 1 + K) and postures
        (N, n) [rad]."""
        out: list[Mapping[str, float]] = []
        for pc, qi in zip(np.atleast_2d(p_class), np.atleast_2d(q), strict=True):
            pr = region_matrix(pc, self.shares(qi))[0]
            out.append({n: float(v) for n, v in zip(self.names, pr, strict=True) if v > 0.0})
        return out


#: the pool's floor: one member's zero does not veto a class alone
POOL_FLOOR = 0.01


def cell_pool(
    cells: FloatArray, current: FloatArray, *, a: float, b: float, floor: float = POOL_FLOOR
) -> FloatArray:
    """The log-linear pool p ∝ max(cells, ε)^a · max(current, ε)^b of two (N, R + 1) region
    matrices (the last column "no region"), normalised per row: independent evidence, the
    cells' from the torques' whole pattern, the current confidence's from where the estimate
    is and the physics (`physics_confidence.log_pool_matrix`, the same pool as the physics
    and the residual transfer's)."""
    from .physics_confidence import log_pool_matrix

    return log_pool_matrix(cells, current, a, b, floor)


def as_matrix(probs: Mapping[str, float], names: tuple[str, ...]) -> FloatArray:
    """(1, R + 1) of one frame's region probabilities, the last column "no region"."""
    m = np.array([[probs.get(n, 0.0) for n in names]])
    return np.hstack([m, np.maximum(0.0, 1.0 - m.sum(axis=1, keepdims=True))])


class InputRecorder:
    """Stands in for a sensor's live refiner (`unitac.models.refine.LiveRefiner`) and keeps
    the refinement inputs of the last frame it refined (posture, press torque, tare, tare's
    posture [rad, Nm]) with that frame's estimate (3,) [m], so that a decision on the estimate
    can compute the network's input of its frame (`input_for`). Everything else is the
    refiner's (attributes are read through)."""

    def __init__(self, live: object) -> None:
        self._live = live
        self._last: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray] | None = None

    def __getattr__(self, name: str) -> object:
        return getattr(self._live, name)

    def step(
        self,
        q: FloatArray,
        tau_in: FloatArray,
        tare: FloatArray,
        q_rest: FloatArray,
        p_learned: FloatArray,
        **kw: object,
    ) -> object:
        """The live refiner's step, its inputs kept."""
        out = self._live.step(q, tau_in, tare, q_rest, p_learned, **kw)  # type: ignore[attr-defined]
        k = int(out.index[0])
        p = out.p_base[0] if k >= 0 else p_learned
        self._last = tuple(np.array(v, dtype=np.float64) for v in (p, q, tau_in, tare, q_rest))  # type: ignore[assignment]
        return out

    def inputs_for(
        self, point: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None:
        """(q, press torque, tare, tare's posture) of the last refined frame when `point` is
        its estimate, else None."""
        if self._last is None or not np.array_equal(self._last[0], point):
            return None
        return self._last[1], self._last[2], self._last[3], self._last[4]


class CellPool:
    """Region probabilities: the bundle's confidence `inner` (residual transfer and physics)
    pooled with the cell classifier's (`cell_pool`, exponents a and b) on the frames whose
    network input is known (the sensor refined them: `InputRecorder`); `inner` alone
    elsewhere. bundle: the bundle (its ``input_features`` and normalisation)."""

    def __init__(
        self,
        inner: object,
        regions: CellRegions,
        recorder: InputRecorder,
        bundle: object,
        *,
        a: float,
        b: float,
        floor: float = POOL_FLOOR,
    ) -> None:
        self.inner = inner
        self.regions = regions
        self.recorder = recorder
        self.bundle = bundle
        self.a, self.b, self.floor = float(a), float(b), float(floor)
        #: decided frames pooled with the cells / decided by `inner` alone
        self.pooled = 0
        self.alone = 0

    def __getattr__(self, name: str) -> object:
        return getattr(self.inner, name)

    def region_probs(
        self, point: FloatArray, q: FloatArray, label: str | None = None
    ) -> Mapping[str, float]:
        """point: estimate (3,) [m] base frame; q: (n,) [rad]. Region -> probability."""
        cur: Mapping[str, float] = self.inner.region_probs(point, q, label)  # type: ignore[attr-defined]
        got = self.recorder.inputs_for(np.asarray(point, dtype=np.float64))
        if got is None:
            self.alone += 1
            return cur
        self.pooled += 1
        qf, tau_in, tare, q_rest = got
        b: object = self.bundle
        x = b.input_features(qf[None], tau_in[None], tare=tare[None], q_rest=q_rest[None])  # type: ignore[attr-defined]
        x_n = x * b.tensor("in_scale").ravel() + b.tensor("in_offset").ravel()  # type: ignore[attr-defined]
        names = self.regions.names
        cells = as_matrix(self.regions.region_probs(x_n[0], q), names)
        m = cell_pool(cells, as_matrix(cur, names), a=self.a, b=self.b, floor=self.floor)[0]
        return {n: float(v) for n, v in zip(names, m[:-1], strict=True)}
