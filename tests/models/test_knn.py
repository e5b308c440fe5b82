"""KNN baselines are exact on a toy set."""

from __future__ import annotations

import numpy as np
import pytest

from unitac.errors import ConfigError
from unitac.models.knn import KNN


def test_knn_exact_neighbours_regression_and_vote(rng: np.random.Generator) -> None:
    x = rng.normal(size=(300, 4))
    xq = rng.normal(size=(20, 4))
    knn = KNN(x, k=3)
    d, i = knn.neighbours(xq)
    brute = np.linalg.norm(xq[:, None, :] - x[None, :, :], axis=2)
    np.testing.assert_array_equal(i, np.argsort(brute, axis=1)[:, :3])
    np.testing.assert_allclose(d, np.sort(brute, axis=1)[:, :3])
    y = rng.normal(size=(300, 3))
    np.testing.assert_allclose(knn.regress(xq, y), y[i].mean(axis=1))
    labels = rng.integers(0, 4, size=300)
    cls, frac = knn.classify(xq, labels, 4)
    for r in range(20):
        counts = np.bincount(labels[i[r]], minlength=4)
        best = np.flatnonzero(counts == counts.max())
        # ties go to the class of the nearest tied neighbour
        expect = next(labels[j] for j in i[r] if labels[j] in best)
        assert cls[r] == expect
        np.testing.assert_allclose(frac[r], counts / 3)


def test_knn_errors() -> None:
    with pytest.raises(
        ConfigError, match="k = 5 must be between 1 and the number of training rows"
    ):
        KNN(np.zeros((3, 2)), k=5)
    knn = KNN(np.zeros((3, 2)), k=1)
    with pytest.raises(ConfigError, match="query has 3 dimensions"):
        knn.neighbours(np.zeros((1, 3)))


def _reference(x: np.ndarray, xq: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Direct distances to every row, ordered by (distance, index): the documented tie rule."""
    d = np.sqrt(((xq[:, None, :] - x[None, :, :]) ** 2).sum(axis=2))
    order = np.lexsort((np.broadcast_to(np.arange(len(x)), d.shape), d), axis=1)[:, :k]
    return np.take_along_axis(d, order, axis=1), order


def test_knn_matches_kd_tree_in_38_dimensions(rng: np.random.Generator) -> None:
    from scipy.spatial import cKDTree

    x = rng.uniform(-1.0, 1.0, size=(3000, 38))
    xq = np.concatenate([rng.uniform(-1.0, 1.0, size=(400, 38)), x[:50] + 1e-9])
    d, i = KNN(x, k=3).neighbours(xq)
    d_tree, i_tree = cKDTree(x).query(xq, k=3)
    np.testing.assert_array_equal(i, i_tree)
    np.testing.assert_allclose(d, d_tree, rtol=1e-12, atol=1e-15)
    assert np.all(np.diff(d, axis=1) >= 0)


@pytest.mark.parametrize("backend", ["torch", "numpy"])
def test_knn_ties_and_duplicates_are_exact(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch, backend: str
) -> None:
    import sys

    import unitac.models.knn as knn_mod

    if backend == "numpy":  # as without torch installed: `import torch` raises ImportError
        monkeypatch.setitem(sys.modules, "torch", None)
    full = []
    rerank = knn_mod.KNN._rerank

    def counting(self: KNN, xq: np.ndarray, cand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        full.append(cand.shape[1] == len(x))
        return rerank(self, xq, cand)

    monkeypatch.setattr(knn_mod.KNN, "_rerank", counting)
    # a few distinct rows, each repeated many times: 40 rows at exactly the same distance,
    # more than the GEMM candidates, so the exact fallback decides; and points on a grid
    base = rng.integers(-3, 4, size=(30, 5)).astype(np.float64) / 4.0
    x = np.concatenate([np.repeat(base, 40, axis=0), rng.normal(size=(200, 5))])
    perm = rng.permutation(len(x))
    x = x[perm]
    xq = np.concatenate([base[:10], rng.normal(size=(30, 5)), base[:5] + 0.125])
    monkeypatch.setattr(knn_mod, "_CHUNK_ELEMENTS", 7 * len(x))  # several chunks
    for k in (1, 3, 7):
        d, i = KNN(x, k=k).neighbours(xq)
        d_ref, i_ref = _reference(x, xq, k)
        np.testing.assert_array_equal(i, i_ref)
        np.testing.assert_allclose(d, d_ref, rtol=0, atol=1e-12)
    assert any(full) and not all(full)  # the exact fallback ran, and not for every row


def test_knn_with_fewer_rows_than_candidates(rng: np.random.Generator) -> None:
    x = rng.normal(size=(6, 3))
    xq = rng.normal(size=(9, 3))
    d, i = KNN(x, k=6).neighbours(xq)
    d_ref, i_ref = _reference(x, xq, 6)
    np.testing.assert_array_equal(i, i_ref)
    np.testing.assert_allclose(d, d_ref, atol=1e-12)
