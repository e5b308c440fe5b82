"""Calibrated region probabilities: where the touch likely was, given the sensor's estimate.

`RegionConfidence` turns one estimated contact point into a probability per region of a region
map, from the sensor's held-out errors (`unitac.runtime.confidence.Calibration`, stored in the
bundle):

1. the ``k`` held-out estimates nearest to this one give their residuals (true - estimated
   point): where the true touch was when the sensor said "here". Both are compared in the
   frame of the link the estimate is on (nearest surface sample), so that a touch on a
   moving arm link finds the held-out touches on that link in any posture; the base frame
   when the calibration has no postures or the link too few pairs;
2. each residual added to this estimate is a candidate true contact point;
3. each candidate takes the face label of the nearest surface sample (the robot's own
   ``region_of``) and is classified by the region map at the current posture;
4. a region's probability is the share of candidates in it; the rest is "no region".

Heteroscedastic (a calibration with a per-pair certainty and a scale > 0,
`unitac.runtime.confidence.Calibration.certainty`): the neighbours of step 1 are the k
nearest in (point, scale * certainty), so a sure estimate (the refiner's posterior tight: a
firm press on a link whose torques pin the contact down) draws the residuals of other sure
estimates, and an unsure one those of unsure ones; an estimate whose certainty is not given
(`region_probs` without it) draws by the point alone, as a calibration without certainty.

Works for any robot, any region map (shapes, labels, markers) and any method's bundle: the map
enters only at step 3. Surface samples are posed once per posture (the robot is still while
a touch is decided); the cost is one small KD query and one `classify_many` per call, paid
only while a touch is being decided, never on the per-frame path of idle frames.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ..runtime.confidence import Calibration, HeldOutPairs
from ..types import ContactEstimate, FloatArray
from .decision_map import replay
from .regions import RegionClassifier


class RegionConfidence:
    """Region probabilities of estimates from a `Calibration` (see the module docstring).

    classifier: the region map bound to the robot; calibration: the sensor's held-out pairs;
    samples: surface samples for the face labels (seeded, area-uniform); q_tol: posture change
    [rad] after which the samples are posed again.
    """

    def __init__(
        self,
        classifier: RegionClassifier,
        calibration: Calibration,
        *,
        samples: int = 3000,
        seed: int = 0,
        q_tol: float = 0.01,
    ) -> None:
        self.classifier = classifier
        self.calibration = calibration
        self.q_tol = q_tol
        model = classifier.model
        pts = model.sample_surface(samples, rng=np.random.default_rng([seed, 4177]))
        self._links = sorted({p.link for p in pts})
        self._link_of = np.array([self._links.index(p.link) for p in pts], dtype=np.int64)
        self._p_link = np.array([p.p_link for p in pts])
        self._labels = np.array(
            [model.region_of(p.link, p.p_link, p.normal_link) for p in pts], dtype=object
        )
        self._res = calibration.residuals
        self._k = int(min(calibration.k, calibration.p_est.shape[0]))
        #: the certainty axis: scale * certainty per pair (None: the neighbours by point only)
        self._cert: FloatArray | None = None
        if calibration.uses_certainty:
            assert calibration.certainty is not None
            self._cert = calibration.certainty_scale * calibration.certainty
        self._est_tree = cKDTree(calibration.p_est)
        self._est_tree_c = (
            None if self._cert is None else cKDTree(np.c_[calibration.p_est, self._cert])
        )
        self._q: FloatArray | None = None
        self._tree: cKDTree | None = None
        self._p_base = np.empty_like(self._p_link)
        #: per link index: (KD tree of held-out estimates in the link frame, residuals there,
        #: KD tree of (estimate, scaled certainty) or None)
        self._by_link: dict[int, tuple[cKDTree, FloatArray, cKDTree | None]] = {}
        if calibration.q is not None and self._k > 1:
            self._link_frame_pairs(calibration)

    def _link_frame_pairs(self, cal: Calibration) -> None:
        assert cal.q is not None
        model = self.classifier.model
        link_i = np.empty(cal.p_est.shape[0], dtype=np.int64)
        e_link = np.empty_like(cal.p_est)
        t_link = np.empty_like(cal.p_est)
        keys = np.round(cal.q, 3)
        _, group = np.unique(keys, axis=0, return_inverse=True)
        for g in np.unique(group):
            rows = np.flatnonzero(group == g)
            q = cal.q[rows[0]]
            tree = self._pose(q)
            _, near = tree.query(cal.p_est[rows], k=1)
            li = self._link_of[np.asarray(near, dtype=np.int64)]
            link_i[rows] = li
            for lk in np.unique(li):  # one pose per link and posture (rows alike to 1e-3 rad)
                sel = rows[li == lk]
                rot, pos = model.link_pose(self._links[int(lk)], q)
                e_link[sel] = (cal.p_est[sel] - pos) @ rot
                t_link[sel] = (cal.p_true[sel] - pos) @ rot
        for lk in np.unique(link_i):
            sel = link_i == lk
            if int(sel.sum()) >= max(2, self._k // 2):
                tree_c = (
                    None if self._cert is None else cKDTree(np.c_[e_link[sel], self._cert[sel]])
                )
                self._by_link[int(lk)] = (cKDTree(e_link[sel]), t_link[sel] - e_link[sel], tree_c)
        self._q = None  # pose again for the live posture
        self._tree = None

    def _pose(self, q: FloatArray) -> cKDTree:
        if (
            self._tree is not None
            and self._q is not None
            and float(np.max(np.abs(q - self._q))) <= self.q_tol
        ):
            return self._tree
        model = self.classifier.model
        p_base = self._p_base
        for i, link in enumerate(self._links):
            rot, pos = model.link_pose(link, q)
            sel = self._link_of == i
            p_base[sel] = self._p_link[sel] @ rot.T + pos
        self._q = np.array(q, dtype=np.float64)
        self._tree = cKDTree(p_base)
        return self._tree

    def candidates(
        self, point: FloatArray, q: FloatArray | None = None, certainty: float | None = None
    ) -> FloatArray:
        """Candidate true contact points for an estimate (3,) [m] at posture q (n,) [rad]
        whose certainty is `certainty` (`unitac.runtime.confidence.certainty_of`; None:
        unknown, the neighbours by the point alone): (k, 3) [m] base frame."""
        p = np.asarray(point, dtype=np.float64).reshape(3)
        c = None
        if certainty is not None and self._cert is not None:
            c = self.calibration.certainty_scale * float(certainty)
        if q is not None and self._by_link:
            tree = self._pose(np.asarray(q, dtype=np.float64))
            _, j = tree.query(p, k=1)
            lk = int(self._link_of[int(j)])
            hit = self._by_link.get(lk)
            if hit is not None:
                est_tree, res, tree_c = hit
                rot, pos = self.classifier.model.link_pose(self._links[lk], q)
                p_l = rot.T @ (p - pos)
                kk = min(self._k, res.shape[0])
                if c is not None and tree_c is not None:
                    _, idx = tree_c.query(np.r_[p_l, c], k=kk)
                else:
                    _, idx = est_tree.query(p_l, k=kk)
                c_l = p_l + res[np.atleast_1d(np.asarray(idx, dtype=np.int64))]
                out_l: FloatArray = c_l @ rot.T + pos
                return out_l
        tree0, x = self._est_tree, p
        if c is not None and self._est_tree_c is not None:
            tree0, x = self._est_tree_c, np.r_[p, c]
        _, idx = tree0.query(x, k=self._k)
        idx_a: NDArray[np.int64] = np.atleast_1d(np.asarray(idx, dtype=np.int64))
        out: FloatArray = p + self._res[idx_a]
        return out

    def region_probs(
        self,
        point: FloatArray,
        q: FloatArray,
        label: str | None = None,
        *,
        certainty: float | None = None,
    ) -> Mapping[str, float]:
        """point: estimate (3,) [m] base frame; q: (n,) [rad]; label: the sensor's own label
        (unused: the candidates carry their own); certainty: the estimate's
        (`unitac.runtime.confidence.certainty_of`; None: unknown). Returns region ->
        probability (sum <= 1)."""
        del label
        qv = np.asarray(q, dtype=np.float64)
        tree = self._pose(qv)
        cand = self.candidates(point, qv, certainty)
        _, near = tree.query(cand, k=1)
        labels = [str(x) for x in self._labels[np.asarray(near, dtype=np.int64)]]
        found = self.classifier.classify_many(cand, qv, labels)
        w = 1.0 / len(found)
        out: dict[str, float] = {}
        for r in found:
            if r is not None:
                out[r.name] = out.get(r.name, 0.0) + w
        return out

    def annotate(self, est: ContactEstimate, q: FloatArray) -> ContactEstimate:
        """The estimate with its `region_probs` filled in."""
        from dataclasses import replace

        return replace(est, region_probs=self.region_probs(est.p_contact, q, est.region))


def true_regions(
    conf: RegionConfidence, p_true: FloatArray, q: FloatArray, labels: NDArray[np.str_]
) -> list[str | None]:
    """The map region of each true contact point (M, 3) [m] at its posture (M, n) [rad], with
    its face label (labels (M,); "" -> the label of the nearest surface sample)."""
    out: list[str | None] = []
    for p, qi, lab in zip(p_true, q, labels, strict=True):
        lab_s = str(lab)
        if not lab_s:
            tree = conf._pose(np.asarray(qi, dtype=np.float64))
            _, j = tree.query(p, k=1)
            lab_s = str(conf._labels[int(j)])
        r = conf.classifier.classify(p, qi, label=lab_s)
        out.append(None if r is None else r.name)
    return out


def reliability(
    probs: list[Mapping[str, float]], truth: list[str | None], *, bins: int = 5
) -> dict[str, object]:
    """How well the most probable region's probability predicts being right, on held-out pairs.

    probs: region probabilities per pair; truth: the true region (None: no region; a pair whose
    most probable outcome is "no region" counts as right when the truth is None).
    Returns ``bins`` (lo, hi, n, mean predicted, observed accuracy), ``ece`` (expected
    calibration error: n-weighted |predicted - observed|), ``n``, and for each threshold in
    (0.5, 0.6, 0.7, 0.8, 0.9, 0.95) the share of pairs above it (``acted``) and their accuracy."""
    top_p: list[float] = []
    right: list[bool] = []
    for pr, tr in zip(probs, truth, strict=True):
        p_none = max(0.0, 1.0 - sum(pr.values()))
        best = max(pr, key=lambda k: pr[k]) if pr else None
        if best is None or p_none > pr[best]:
            top_p.append(p_none)
            right.append(tr is None)
        else:
            top_p.append(pr[best])
            right.append(tr == best)
    p_a = np.asarray(top_p)
    r_a = np.asarray(right, dtype=np.float64)
    edges = np.linspace(0.0, 1.0, bins + 1)
    rows = []
    ece = 0.0
    for lo, hi in itertools.pairwise(edges):
        sel = (p_a >= lo) & ((p_a < hi) | (hi >= 1.0))
        n = int(sel.sum())
        if n:
            mp, acc = float(p_a[sel].mean()), float(r_a[sel].mean())
            ece += n * abs(mp - acc)
            rows.append((float(lo), float(hi), n, round(mp, 3), round(acc, 3)))
    gates = {}
    for thr in (0.5, 0.6, 0.7, 0.8, 0.9, 0.95):
        sel = p_a >= thr
        gates[f"{thr:g}"] = {
            "acted": round(float(sel.mean()), 3) if p_a.size else 0.0,
            "accuracy": round(float(r_a[sel].mean()), 3) if sel.any() else None,
        }
    return {
        "n": int(p_a.size),
        "ece": round(ece / max(1, p_a.size), 4),
        "bins": rows,
        "gates": gates,
    }


#: thresholds at which `press_decisions` replays the dispatcher
PRESS_THRESHOLDS = (0.6, 0.7, 0.8, 0.85, 0.9, 0.95)


def press_decisions(
    probs: list[Mapping[str, float]],
    truth: list[str | None],
    episode: NDArray[np.int64],
    age: FloatArray,
    *,
    sustain_s: float = 0.25,
    thresholds: tuple[float, ...] = PRESS_THRESHOLDS,
    groups: Mapping[str, str] | None = None,
) -> dict[str, dict[str, int]]:
    """The dispatcher's rule replayed on held-out presses: right / missed / wrong per threshold.

    probs, truth: region probabilities and true region (None: no region) of each decision frame
    (`unitac.runtime.confidence.stream_pairs` with every frame kept); episode (M,): its press;
    age (M,) [s]: time since the sensor's onset (frames of a press in order). A press fires the
    first region whose probability averaged over the last `sustain_s` [s] reaches the
    threshold (`unitac.behaviors.dispatch`, ``confirm_s`` > 0). Outcomes as `unitac react`
    counts them: right (its region fired; no region and nothing fired), wrong (another region
    fired; a region fired where there is none), missed (a region's press fired nothing).
    groups: `unitac.behaviors.regions.RegionMap.action_groups` (regions of one action decide
    together, as the dispatcher does them; None: per region).
    Returns threshold -> {"right", "missed", "wrong", "presses"}."""
    rep = replay(probs, truth, episode, age, sustain_s=sustain_s, gates=thresholds, groups=groups)
    keys = ("right", "missed", "wrong", "presses")
    return {f"{thr:g}": {k: rep[f"{thr:g}"][k] for k in keys} for thr in thresholds}


def check_pairs(
    conf: RegionConfidence,
    pairs: HeldOutPairs,
    *,
    sustain_s: float = 0.25,
    probs: list[Mapping[str, float]] | None = None,
) -> dict[str, Any]:
    """How well `conf` does on held-out decision frames `pairs` (`stream_pairs` with every
    frame kept): `reliability` on at most 6 frames per press (one press weighs the same however
    long it lasts), plus ``presses``, ``frames`` and ``decisions`` (`press_decisions`).
    probs: the region probabilities of the pairs when computed otherwise (e.g. with the
    physics, `unitac.behaviors.physics_confidence`); None: `conf`'s. The press replay decides
    per action, as the dispatcher does."""
    if probs is None:
        probs = [conf.region_probs(p, q) for p, q in zip(pairs.p_est, pairs.q, strict=True)]
    truth = true_regions(conf, pairs.p_true, pairs.q, pairs.label)
    six = _per_press(pairs.episode, 6)
    rep: dict[str, Any] = reliability([probs[i] for i in six], [truth[i] for i in six])
    rep["presses"] = int(np.unique(pairs.episode).size)
    rep["frames"] = len(probs)
    rep["decisions"] = press_decisions(
        probs,
        truth,
        pairs.episode,
        pairs.age,
        sustain_s=sustain_s,
        groups=conf.classifier.map.action_groups(),
    )
    return rep


def _per_press(episode: NDArray[np.int64], n: int) -> list[int]:
    """Indices of at most n rows per press, evenly spread (rows of a press are in order)."""
    out: list[int] = []
    for ep in np.unique(episode):
        rows = np.flatnonzero(episode == ep)
        pick = np.unique(np.linspace(0, rows.size - 1, min(n, rows.size)).round()).astype(int)
        out.extend(int(rows[j]) for j in pick)
    return out
