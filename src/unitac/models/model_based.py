"""A model-based contact localiser for fixed-base arms, in the spirit of the contact particle
filter (Manuelli & Tedrake 2016), without learning the mapping.

Per frame: the external torque τ_ext = τ − g(q) − b (g from the robot model, b the mean
residual at rest in the calibration data), then over candidate surface points i (dense samples
of the touchable surface) the force in the point's friction cone that best explains it:

    min_{λ ≥ 0} ‖ −J_i(q)ᵀ D_i λ − τ_ext ‖²,   f = D_i λ,

D_i (3, K): the edges of a K-sided friction pyramid around the inward normal (force pushes into
the surface). The cone NNLS is solved exactly by enumerating active sets (K = 4: 15 sets) for
every candidate and frame at once. The estimate is the candidate with the smallest residual;
contact is declared when ‖τ_ext‖ exceeds a threshold calibrated on no-contact frames.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..robots.model import RobotModel
from ..types import FloatArray, SurfacePoint


@dataclass(frozen=True)
class CandidateSet:
    """Candidate contact points: link index (M,) into `links`; point and normal, link frame."""

    links: tuple[str, ...]
    link_index: NDArray[np.int64]
    p_link: FloatArray
    n_link: FloatArray

    @staticmethod
    def from_points(points: Sequence[SurfacePoint]) -> CandidateSet:
        links = tuple(sorted({p.link for p in points}))
        return CandidateSet(
            links,
            np.array([links.index(p.link) for p in points], dtype=np.int64),
            np.array([p.p_link for p in points], dtype=np.float64).reshape(-1, 3),
            np.array([p.normal_link for p in points], dtype=np.float64).reshape(-1, 3),
        )

    def __len__(self) -> int:
        return int(self.link_index.shape[0])


def cone_edges(n_link: FloatArray, *, mu: float, k: int) -> FloatArray:
    """Unit edges of a k-sided friction pyramid around the inward normals −n, (M, k, 3)."""
    n = np.asarray(n_link, dtype=np.float64)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    helper = np.where(
        np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]])
    )
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    ang = 2 * np.pi * np.arange(k) / k
    d = -n[:, None, :] + mu * (
        np.cos(ang)[None, :, None] * t1[:, None, :] + np.sin(ang)[None, :, None] * t2[:, None, :]
    )
    out: FloatArray = d / np.linalg.norm(d, axis=2, keepdims=True)
    return out


def spd_solve(a: FloatArray, b: FloatArray) -> FloatArray:
    """Solve a x = b for many small symmetric positive-definite systems at once.

    a: (..., s, s), b: (..., s) -> x (..., s). Gaussian elimination without pivoting (fine for
    SPD), written as elementwise array operations: far faster than ``np.linalg.solve`` on
    millions of 1x1..4x4 systems.
    """
    s = a.shape[-1]
    m = [[a[..., i, j].copy() for j in range(s)] for i in range(s)]
    r = [b[..., i].copy() for i in range(s)]
    for k in range(s):
        piv = m[k][k]
        for i in range(k + 1, s):
            f = m[i][k] / piv
            for j in range(k, s):
                m[i][j] -= f * m[k][j]
            r[i] -= f * r[k]
    x: list[FloatArray] = [np.empty_like(r[0])] * s
    for i in range(s - 1, -1, -1):
        acc = r[i].copy()
        for j in range(i + 1, s):
            acc -= m[i][j] * x[j]
        x[i] = acc / m[i][i]
    return np.stack(x, axis=-1)


@dataclass(frozen=True)
class CandidateGeometry:
    """The candidates at B postures: a (B, M, K, n) the joint torques of a unit force along
    each cone edge (−J_iᵀ d_k); p_base (B, M, 3) [m] the points, base frame; e_base
    (B, M, K, 3) the cone edges in the base frame."""

    a: FloatArray
    p_base: FloatArray
    e_base: FloatArray

    def take(self, idx: NDArray[np.int64]) -> CandidateGeometry:
        """The candidates `idx` (k,) only (their fits do not depend on the others')."""
        return CandidateGeometry(self.a[:, idx], self.p_base[:, idx], self.e_base[:, idx])


@dataclass(frozen=True)
class CandidateFits:
    """The best cone force at every candidate for B frames: p_base (B, M, 3) [m] the
    candidates in the base frame; f_base (B, M, 3) [N] their NNLS force on the robot, base
    frame; res2 (B, M) the squared residual ‖τ_ext + J_iᵀ f_i‖² ([Nm²], or noise units² when
    whitened); norm2 (B,) ‖τ_ext‖² (same units)."""

    p_base: FloatArray
    f_base: FloatArray
    res2: FloatArray
    norm2: FloatArray


class ModelBasedLocalizer:
    """Localise one contact per frame from τ_ext with the robot model (fixed base only)."""

    def __init__(
        self,
        robot: RobotModel,
        candidates: CandidateSet,
        *,
        mu: float = 0.5,
        n_edges: int = 4,
        bias: FloatArray | None = None,
        threshold: float = 0.0,
    ) -> None:
        if robot.floating_base:
            raise ConfigError(
                f"the model-based localiser needs a fixed-base arm; robot {robot.name!r} has a "
                "floating base (its touches load the legs through ground contact)",
                field="method",
            )
        if len(candidates) == 0:
            raise ConfigError("need at least one candidate surface point", field="candidates")
        self.robot = robot
        self.candidates = candidates
        self.mu = float(mu)
        self.n_edges = int(n_edges)
        self.bias = np.zeros(robot.n) if bias is None else np.asarray(bias, dtype=np.float64)
        self.threshold = float(threshold)
        self._edges = cone_edges(
            candidates.n_link, mu=self.mu, k=self.n_edges
        )  # (M, K, 3) link frame
        self._body = np.array([robot.body_id(link) for link in candidates.links], dtype=np.int64)
        self._base = robot.body_id(robot.base_link)
        self._data = mujoco.MjData(robot.model)
        # candidates sorted by link, so each link's rows are one contiguous block
        self._order = np.argsort(candidates.link_index, kind="stable")
        sorted_links = candidates.link_index[self._order]
        edges = self._edges[self._order]  # (M, K, 3)
        p_sorted = candidates.p_link[self._order]
        lever = np.concatenate([edges, np.cross(p_sorted[:, None, :], edges)], axis=2)  # (M, K, 6)
        self._lever = lever.reshape(-1, 6)
        self._link_rows = [
            (
                int(np.searchsorted(sorted_links, j)) * self.n_edges,
                int(np.searchsorted(sorted_links, j, side="right")) * self.n_edges,
            )
            for j in range(len(candidates.links))
        ]
        self.subsets = [
            list(s)
            for r in range(1, min(self.n_edges, robot.n) + 1)
            for s in itertools.combinations(range(self.n_edges), r)
        ]

    def external_torque(self, q: FloatArray, tau: FloatArray) -> FloatArray:
        """τ − g(q) − bias for rows of q, tau (N, n) [Nm]."""
        from .features import gravity_batch

        out: FloatArray = (
            np.asarray(tau, dtype=np.float64)
            - gravity_batch(self.robot, np.asarray(q, dtype=np.float64))
            - self.bias
        )
        return out

    def _kinematics(
        self, q: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Per frame and candidate link: R (B,L,3,3), o (B,L,3), Jv, Jw (B,L,3,n); base R, o."""
        m, d, rb = self.robot.model, self._data, self.robot
        b, n_links, n = q.shape[0], len(self._body), rb.n
        rot = np.empty((b, n_links, 3, 3))
        org = np.empty((b, n_links, 3))
        jv = np.empty((b, n_links, 3, n))
        jw = np.empty((b, n_links, 3, n))
        rbase = np.empty((b, 3, 3))
        obase = np.empty((b, 3))
        jacp = np.zeros((3, m.nv))
        jacr = np.zeros((3, m.nv))
        for i in range(b):
            d.qpos[:] = rb.qpos(q[i])
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            rbase[i] = d.xmat[self._base].reshape(3, 3)
            obase[i] = d.xpos[self._base]
            for j, bid in enumerate(self._body):
                mujoco.mj_jacBody(m, d, jacp, jacr, int(bid))
                rot[i, j] = d.xmat[bid].reshape(3, 3)
                org[i, j] = d.xpos[bid]
                jv[i, j] = jacp[:, rb.dof_adr]
                jw[i, j] = jacr[:, rb.dof_adr]
        return rot, org, jv, jw, rbase, obase

    def geometry(self, q: FloatArray) -> CandidateGeometry:
        """The candidates' cone Jacobians, points and edges at B postures q (B, n) [rad]
        (B small: memory is B × M × K × n); reusable while the posture is unchanged."""
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        rot, org, jv, jw, rbase, obase = self._kinematics(q)
        b, m, k, n = q.shape[0], len(self.candidates), self.n_edges, self.robot.n
        # Jacobians in each link's frame: W = [Rᵀ J_v; Rᵀ J_ω] (B, L, 6, n); then for a
        # candidate with edge d and lever p (link frame): J_pᵀ d = W ᵀ [d; p × d].
        rt = np.swapaxes(rot, 2, 3)
        w = np.concatenate([rt @ jv, rt @ jw], axis=2)
        flat = np.empty((b, m * k, n))
        for link, (lo, hi) in enumerate(self._link_rows):
            flat[:, lo:hi] = self._lever[lo:hi] @ w[:, link]
        inv = np.argsort(self._order)  # rows sorted by link -> the candidates' order
        a = -flat.reshape(b, m, k, n)[:, inv]  # τ_ext = −J_pᵀ f
        li = self.candidates.link_index
        rb = np.einsum("bji,bmjk->bmik", rbase, rot[:, li])  # link -> base rotation
        p_w = np.einsum("bmij,mj->bmi", rot[:, li], self.candidates.p_link) + org[:, li]
        p_base = np.einsum("bji,bmj->bmi", rbase, p_w - obase[:, None, :])
        e_base = np.einsum("bmij,mkj->bmki", rb, self._edges)
        return CandidateGeometry(a, p_base, e_base)

    def candidate_fits(
        self,
        q: FloatArray | None,
        tau_ext: FloatArray,
        *,
        weights: FloatArray | None = None,
        geometry: CandidateGeometry | None = None,
    ) -> CandidateFits:
        """The cone NNLS at every candidate for B frames (B small).

        q, tau_ext: (B, n) [rad], [Nm]; weights: (n,) [1/Nm] per-joint whitening of the
        residual (e.g. 1/σ of the torque noise; None: 1), so that it is in noise units;
        geometry: `geometry(q)` when already computed (one posture for all B frames, or B; q
        is then not read)."""
        if geometry is not None:
            geo = geometry
        elif q is not None:
            geo = self.geometry(q)
        else:
            raise ConfigError("candidate_fits needs q or geometry", field="q")
        ts = np.atleast_2d(np.asarray(tau_ext, dtype=np.float64))
        a = geo.a
        if weights is not None:
            wt = np.asarray(weights, dtype=np.float64)
            a = a * wt
            ts = ts * wt
        b, m, k = ts.shape[0], a.shape[1], self.n_edges
        g = a @ np.swapaxes(a, 2, 3)  # (B', M, K, K)
        bvec = np.einsum("bmkn,bn->bmk", a, ts)  # (B, M, K)
        g = np.broadcast_to(g, (b, *g.shape[1:]))
        best = np.zeros((b, m))
        lam = np.zeros((b, m, k))
        for sub in self.subsets:
            gs = g[:, :, sub][:, :, :, sub]
            indep = _independent(gs)  # dependent sets are skipped: see PreparedCones
            ls = spd_solve(gs + 1e-9 * np.eye(len(sub)), bvec[:, :, sub])
            val = np.sum(ls * bvec[:, :, sub], axis=2)  # ‖τ‖² − ‖r‖² at this active set
            ok = np.all(ls >= 0.0, axis=2) & (val > best) & indep
            best = np.where(ok, val, best)
            full = np.zeros((b, m, k))
            full[:, :, sub] = ls
            lam = np.where(ok[..., None], full, lam)
        norm2 = np.einsum("bn,bn->b", ts, ts)
        f_base = np.einsum("bmkx,bmk->bmx", np.broadcast_to(geo.e_base, (b, m, k, 3)), lam)
        p_base = np.broadcast_to(geo.p_base, (b, m, 3))
        return CandidateFits(p_base, f_base, np.maximum(norm2[:, None] - best, 0.0), norm2)

    def localize(
        self, q: FloatArray, tau_ext: FloatArray, *, chunk: int = 64
    ) -> tuple[FloatArray, FloatArray, NDArray[np.int64], FloatArray]:
        """Best candidate per frame.

        q, tau_ext: (N, n); returns p_base (N, 3) [m], f_base (N, 3) force on the robot [N],
        candidate index (N,), relative residual ‖r‖/‖τ_ext‖ (N,).
        """
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        tau_ext = np.atleast_2d(np.asarray(tau_ext, dtype=np.float64))
        n_frames = q.shape[0]
        p_out = np.zeros((n_frames, 3))
        f_out = np.zeros((n_frames, 3))
        idx_out = np.zeros(n_frames, dtype=np.int64)
        res_out = np.ones(n_frames)
        for s in range(0, n_frames, chunk):
            fits = self.candidate_fits(q[s : s + chunk], tau_ext[s : s + chunk])
            rows = np.arange(fits.res2.shape[0])
            k = np.argmin(fits.res2, axis=1)
            p_out[s : s + chunk] = fits.p_base[rows, k]
            f_out[s : s + chunk] = fits.f_base[rows, k]
            idx_out[s : s + chunk] = k
            res_out[s : s + chunk] = np.sqrt(fits.res2[rows, k] / np.maximum(fits.norm2, 1e-12))
        return p_out, f_out, idx_out, res_out

    def predict(self, q: FloatArray, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        """p_base (N, 3) [m] and contact (N,) in {0, 1} for measured q, tau (N, n)."""
        ext = self.external_torque(q, tau)
        p, _, _, _ = self.localize(q, ext)
        contact = (np.linalg.norm(ext, axis=1) > self.threshold).astype(np.float64)
        return p, contact


def _independent(gram: FloatArray) -> NDArray[np.bool_]:
    """Whether each Gram matrix (..., s, s) of an active set's edge torques is far from
    singular: det(G) / Π diag(G) (1 for orthogonal edges, 0 for dependent ones) > 1e-10."""
    diag = np.prod(np.diagonal(gram, axis1=-2, axis2=-1), axis=-1)
    out: NDArray[np.bool_] = np.linalg.det(gram) > 1e-10 * np.maximum(diag, 1e-300)
    return out


class PreparedCones:
    """The cone NNLS of `ModelBasedLocalizer.candidate_fits` at one posture, with the Gram
    matrix of every active set inverted once, so that a frame costs a few small products
    (live: while the posture is unchanged). geometry: of one posture; weights: (n,) [1/Nm]
    or None; subsets: the localiser's active sets."""

    def __init__(
        self,
        geometry: CandidateGeometry,
        weights: FloatArray | None,
        subsets: Sequence[list[int]],
    ) -> None:
        a = geometry.a[0]
        self.weights = None if weights is None else np.asarray(weights, dtype=np.float64)
        self.aw = a if self.weights is None else a * self.weights  # (M, K, n)
        self.geometry = geometry
        g = self.aw @ np.swapaxes(self.aw, 1, 2)  # (M, K, K)
        m, k = g.shape[0], g.shape[1]
        self.subsets = [list(s) for s in subsets]
        # every active set's inverse, zero-padded to K x K: (M, S, K, K); mask (S, K)
        self.mask = np.zeros((len(self.subsets), k))
        self.inv = np.zeros((m, len(self.subsets), k, k))
        # An active set whose edge torques are (numerically) dependent has a singular Gram
        # matrix: more edges than the candidate's torques have rank (at most 3, a force; fewer
        # on a link near the base that fewer joints move). It is skipped (zero inverse: never
        # chosen): the NNLS optimum always has a support of independent edges, which a smaller
        # set enumerates. A regularised inverse (+1e-9 I) amplified rounding in the null space
        # by ~1e9 and made the explained part exceed ‖τ‖² by up to ~1e3 noise units² on FR3
        # (residuals far too small).
        for j, sub in enumerate(self.subsets):
            self.mask[j, sub] = 1.0
            gs = g[:, sub][:, :, sub]
            ok = _independent(gs)
            inv = np.zeros_like(gs)
            inv[ok] = np.linalg.inv(gs[ok])
            self.inv[:, j][:, np.ix_(sub, sub)[0], np.ix_(sub, sub)[1]] = inv

    def fits(self, tau_ext: FloatArray, idx: NDArray[np.int64]) -> CandidateFits:
        """`CandidateFits` (B = 1) of the candidates `idx` (k,) for tau_ext (n,) [Nm]."""
        ts = np.asarray(tau_ext, dtype=np.float64).reshape(-1)
        if self.weights is not None:
            ts = ts * self.weights
        bvec = self.aw[idx] @ ts  # (k, K)
        bs = bvec[:, None, :] * self.mask  # (k, S, K): each active set's right-hand side
        ls = np.einsum("msij,msj->msi", self.inv[idx], bs)  # zero outside the set
        val = np.sum(ls * bs, axis=2)  # ‖τ‖² − ‖r‖² per active set
        val = np.where(np.all(ls >= 0.0, axis=2) & (val > 0.0), val, 0.0)
        j = np.argmax(val, axis=1)  # the first best, as the enumeration keeps it
        rows = np.arange(idx.shape[0])
        best = val[rows, j]
        lam = np.where((best > 0.0)[:, None], ls[rows, j], 0.0)
        norm2 = float(ts @ ts)
        geo = self.geometry
        f_base = np.einsum("mkx,mk->mx", geo.e_base[0, idx], lam)
        return CandidateFits(
            geo.p_base[:, idx], f_base[None], np.maximum(norm2 - best, 0.0)[None], np.array([norm2])
        )
