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
