"""k-nearest-neighbour baselines (the paper's, k = 3) on normalised features.

Exact Euclidean neighbours by brute force: for a chunk of queries, all squared distances
|a|^2 + |b|^2 - 2 a.b by one float64 GEMM, the k + 16 smallest of each row (a partial sort), then
the exact distances sqrt(sum (a - b)^2) of those candidates, sorted. A KD-tree is slow in the
38 dimensions of Spot's [tau, q] (it visits most leaves); the GEMM runs at the machine's rate.

Exact: a row whose candidates might miss a neighbour (the GEMM's rounding bound, see
`_GEMM_EPS`, cannot rule out that a non-candidate is as near as the k-th) is recomputed from the
direct distances to every training row. Ties (equal distances): the lower training row index
first, so the result does not depend on the chunking or the thread count.
Classifier: majority vote of the neighbours' classes (ties: the nearest neighbour's class among
the tied ones). Regressor: mean of the neighbours' targets.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..types import FloatArray

_EXTRA = 16  # candidates beyond k taken from the GEMM distances, re-ranked exactly
_CHUNK_ELEMENTS = 1 << 23  # query chunk x training rows per GEMM block (64 MB of float64)
_CHUNK_ROWS = 2048  # and at most this many queries (the re-rank holds rows x (k + 16) x d)
# bound on the float64 rounding of |a|^2 + |b|^2 - 2 a.b, per unit of (|a|^2 + |b|^2) and
# dimension: d-term dot products, then two additions (Higham's gamma_n, with a factor 4 margin)
_GEMM_EPS = 4.0 * np.finfo(np.float64).eps


class KNN:
    """Neighbours of query rows among training rows x (N, d)."""

    def __init__(self, x: FloatArray, *, k: int = 3) -> None:
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] == 0:
            raise ConfigError(
                f"need a non-empty (N, d) training array, got shape {x.shape}", field="x"
            )
        if not 1 <= k <= x.shape[0]:
            raise ConfigError(
                f"k = {k} must be between 1 and the number of training rows ({x.shape[0]})",
                field="k",
            )
        self.k = int(k)
        self.x = x
        self._sq = np.einsum("ij,ij->i", x, x)  # |b|^2 of every training row, (N,)
        self._torch: tuple[Any, Any] | None = None  # the same as torch tensors, once needed

    def neighbours(self, xq: FloatArray) -> tuple[FloatArray, NDArray[np.int64]]:
        """Distances and indices of the k nearest training rows, both (M, k), nearest first
        (equal distances: lower index first)."""
        xq = np.atleast_2d(np.asarray(xq, dtype=np.float64))
        if xq.shape[1] != self.x.shape[1]:
            raise ConfigError(
                f"query has {xq.shape[1]} dimensions, training data {self.x.shape[1]}", field="x"
            )
        m = xq.shape[0]
        dist = np.empty((m, self.k))
        idx = np.empty((m, self.k), dtype=np.int64)
        step = max(1, min(_CHUNK_ROWS, _CHUNK_ELEMENTS // self.x.shape[0]))
        for s in range(0, m, step):
            dist[s : s + step], idx[s : s + step] = self._chunk(xq[s : s + step])
        return dist, idx

    def _chunk(self, xq: FloatArray) -> tuple[FloatArray, NDArray[np.int64]]:
        n = self.x.shape[0]
        n_cand = min(self.k + _EXTRA, n)
        if n_cand == n:
            return self._rerank(xq, np.broadcast_to(np.arange(n), (xq.shape[0], n)))
        q_sq = np.einsum("ij,ij->i", xq, xq)
        cand, far = self._candidates(xq, n_cand)
        dist, nb = self._rerank(xq, cand)
        # every non-candidate has GEMM d2 >= the largest candidate's (far); if far, less the
        # rounding bound, cannot tie the k-th exact d2, the candidates hold the neighbours
        eps = _GEMM_EPS * (self.x.shape[1] + 2) * (q_sq + self._sq.max())
        unsure = np.flatnonzero(far + q_sq - eps <= dist[:, -1] ** 2 * (1.0 + 64 * _GEMM_EPS))
        for r in unsure:  # rare (exact ties beyond the candidates): rank every training row
            d_all, i_all = self._rerank(xq[r : r + 1], np.arange(n)[None, :])
            dist[r], nb[r] = d_all[0], i_all[0]
        return dist, nb

    def _candidates(self, xq: FloatArray, n_cand: int) -> tuple[NDArray[np.int64], FloatArray]:
        """The n_cand training rows of smallest |b|^2 - 2 a.b (a query's |a|^2 does not change
        its order) per query, (M, n_cand), and the largest of those values, (M,). One float64
        GEMM; torch (MKL, and a partial sort) where installed, else numpy."""
        try:
            import torch
        except ImportError:  # numpy only: its BLAS and argpartition
            d2 = self._sq[None, :] - 2.0 * (xq @ self.x.T)
            cand = np.argpartition(d2, n_cand - 1, axis=1)[:, :n_cand]
            far: FloatArray = np.take_along_axis(d2, cand, axis=1).max(axis=1)
            return cand.astype(np.int64), far
        if self._torch is None:
            self._torch = (torch.from_numpy(self.x), torch.from_numpy(self._sq)[None, :])
        xt, sq = self._torch
        d2t = torch.addmm(sq, torch.from_numpy(xq), xt.T, alpha=-2.0)
        vals, idx = torch.topk(d2t, n_cand, dim=1, largest=False, sorted=False)
        return idx.numpy().astype(np.int64), vals.max(dim=1).values.numpy()

    def _rerank(
        self, xq: FloatArray, cand: NDArray[np.int64]
    ) -> tuple[FloatArray, NDArray[np.int64]]:
        """The k nearest of the candidate rows cand (M, C) by direct distances, (M, k) each."""
        diff = xq[:, None, :] - self.x[cand]
        d = np.sqrt(np.einsum("mcd,mcd->mc", diff, diff))
        order = np.lexsort((cand, d), axis=1)[:, : self.k]
        return np.take_along_axis(d, order, axis=1), np.take_along_axis(cand, order, axis=1)

    def regress(self, xq: FloatArray, y: FloatArray) -> FloatArray:
        """Mean of the neighbours' targets y (N, m) -> (M, m)."""
        _, idx = self.neighbours(xq)
        out: FloatArray = np.asarray(y, dtype=np.float64)[idx].mean(axis=1)
        return out

    def classify(
        self, xq: FloatArray, labels: NDArray[np.int64], n_classes: int
    ) -> tuple[NDArray[np.int64], FloatArray]:
        """Majority class of the neighbours and the vote fractions (M, n_classes)."""
        _, idx = self.neighbours(xq)
        lab = np.asarray(labels, dtype=np.int64)[idx]  # (M, k)
        votes = np.zeros((lab.shape[0], n_classes))
        rows = np.repeat(np.arange(lab.shape[0]), self.k)
        # nearer neighbours get a tiny extra weight so ties go to the nearest
        w = 1.0 + 1e-6 * (self.k - np.tile(np.arange(self.k), lab.shape[0]))
        np.add.at(votes, (rows, lab.ravel()), w)
        cls = votes.argmax(axis=1).astype(np.int64)
        frac: FloatArray = np.floor(votes) / self.k
        return cls, frac
