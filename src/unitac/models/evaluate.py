"""Metrics of the paper and more: L2 [cm] and accuracy within ε on contact frames, contact
detection precision/recall, the accuracy-vs-ε curve, and a per-region table."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..robots.markers import MarkerSet
from ..robots.model import RobotModel
from ..types import FloatArray, SurfacePoint
from .bundle import Bundle, Prediction
from .frames import LabeledFrames, rest_postures, rest_torques

DEFAULT_EPS_M = 0.12
#: ε grid of the accuracy curve [m]
CURVE_EPS_M: tuple[float, ...] = tuple(float(e) for e in np.round(np.arange(0.0, 0.405, 0.01), 3))


@dataclass(frozen=True)
class Metrics:
    """Scores on one test set. l2_* in cm over contact frames; acc in % within eps_cm;
    precision/recall/f1 of contact detection (p_contact > 0.5) over all test frames, in %;
    curve: accuracy [%] at CURVE_EPS_M; per_region: region -> {frames, l2_cm, acc};
    l2_late_cm / recall_late / precision_late: L2 [cm] and contact recall [%] on contact frames
    0.2 s or more after their press started (``LATE_S``), precision [%] over those frames and
    every no-contact frame (NaN when the frames carry no times); force_err_median: median of
    |f̂ − f| / |f| [%] over contact frames with a known force of at least 1 N (NaN without a
    force estimate); force_frames: how many."""

    n_frames: int
    n_contact: int
    eps_cm: float
    l2_cm: float
    l2_median_cm: float
    acc: float
    precision: float
    recall: float
    f1: float
    curve_eps_cm: list[float]
    curve_acc: list[float]
    per_region: dict[str, dict[str, float]] = field(default_factory=dict)
    l2_late_cm: float = float("nan")
    recall_late: float = float("nan")
    precision_late: float = float("nan")
    force_err_median: float = float("nan")
    force_frames: int = 0

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def score(
    pred: Prediction,
    frames: LabeledFrames,
    *,
    eps_m: float = DEFAULT_EPS_M,
    regions: NDArray[np.str_] | None = None,
) -> Metrics:
    """Metrics of predictions on `frames` (same order); regions: (N,) label per frame."""
    if eps_m <= 0:
        raise ConfigError(f"eps must be > 0 [m], got {eps_m}", field="eps")
    c = frames.contact
    err = np.linalg.norm(pred.p_base[c] - frames.p_base[c], axis=1)
    det = pred.p_contact > 0.5
    tp = float(np.sum(det & c))
    fp = float(np.sum(det & ~c))
    fn = float(np.sum(~det & c))
    precision = 100.0 * tp / (tp + fp) if tp + fp > 0 else float("nan")
    recall = 100.0 * tp / (tp + fn) if tp + fn > 0 else float("nan")
    f1 = 2 * precision * recall / (precision + recall) if tp > 0 else 0.0
    curve = [100.0 * float(np.mean(err <= e)) if err.size else float("nan") for e in CURVE_EPS_M]
    per_region: dict[str, dict[str, float]] = {}
    if regions is not None and err.size:
        reg_c = regions[c]
        for r in sorted(set(reg_c.tolist())):
            sel = reg_c == r
            per_region[str(r)] = {
                "frames": int(sel.sum()),
                "l2_cm": 100.0 * float(err[sel].mean()),
                "acc": 100.0 * float(np.mean(err[sel] <= eps_m)),
            }
    late = late_contact(frames)
    err_all = np.linalg.norm(pred.p_base - frames.p_base, axis=1)
    det_late = det[late]
    tp_l = float(np.sum(det_late))
    fp_l = float(np.sum(det & ~c))
    extra: dict[str, Any] = {}
    if np.any(late):
        extra["l2_late_cm"] = 100.0 * float(err_all[late].mean())
        extra["recall_late"] = 100.0 * tp_l / late.sum()
        extra["precision_late"] = 100.0 * tp_l / (tp_l + fp_l) if tp_l + fp_l > 0 else float("nan")
    if pred.force is not None:
        f = np.asarray(frames.f_base)
        fn_ = np.linalg.norm(f, axis=1)
        ok = c & np.isfinite(fn_) & (fn_ >= 1.0)
        if np.any(ok):
            rel = np.linalg.norm(pred.force[ok] - f[ok], axis=1) / fn_[ok]
            extra["force_err_median"] = 100.0 * float(np.median(rel))
            extra["force_frames"] = int(ok.sum())
    return Metrics(
        **extra,
        n_frames=len(frames),
        n_contact=int(c.sum()),
        eps_cm=100.0 * eps_m,
        l2_cm=100.0 * float(err.mean()) if err.size else float("nan"),
        l2_median_cm=100.0 * float(np.median(err)) if err.size else float("nan"),
        acc=100.0 * float(np.mean(err <= eps_m)) if err.size else float("nan"),
        precision=precision,
        recall=recall,
        f1=f1,
        curve_eps_cm=[100.0 * e for e in CURVE_EPS_M],
        curve_acc=curve,
        per_region=per_region,
    )


#: "late" frames: 0.2 s or more after their press started [s] (the issue's recall target)
LATE_S = 0.2


def late_contact(frames: LabeledFrames, *, after_s: float = LATE_S) -> NDArray[np.bool_]:
    """Contact frames at least `after_s` [s] after the first contact frame of their episode."""
    out = np.zeros(len(frames), dtype=bool)
    c = frames.contact
    if not np.any(c):
        return out
    idx = np.nonzero(c)[0]
    ep = frames.episode[idx]
    first_t: dict[int, float] = {}
    for i, e in zip(idx, ep, strict=True):
        first_t.setdefault(int(e), float(frames.t[i]))
    t0 = np.array([first_t[int(e)] for e in ep])
    out[idx] = frames.t[idx] - t0 >= after_s - 1e-9
    return out


def frame_regions(
    frames: LabeledFrames,
    *,
    markers: MarkerSet | None,
    robot: RobotModel | None,
    n_surface: int = 1500,
    surface: list[SurfacePoint] | None = None,
) -> NDArray[np.str_]:
    """Region of every contact frame ("" without contact): the episode target's region where
    the dataset records it, else the marker's region, else the region of the nearest sampled
    surface point at the frame's posture."""
    out = np.full(len(frames), "", dtype=object)
    by_id = {m.id: m.region for m in markers} if markers is not None else {}
    todo = []
    for i in np.nonzero(frames.contact)[0]:
        r = frames.region[i] or by_id.get(int(frames.marker[i]))
        if r is None:
            todo.append(i)
        else:
            out[i] = r
    if todo and robot is not None:
        from .model_based import CandidateSet
        from .projection import SurfaceProjector

        pts = surface or robot.sample_surface(n_surface, rng=np.random.default_rng(4242))
        labels = np.array([p.region for p in pts], dtype=object)  # CandidateSet keeps this order
        proj = SurfaceProjector(robot, CandidateSet.from_points(pts))
        idx = np.array(todo)
        # one projection per episode: the touched point moves little within it
        eps = frames.episode[idx]
        for ep in np.unique(eps):
            rows = idx[eps == ep]
            mid = rows[len(rows) // 2]
            _, k = proj.project(frames.q[mid : mid + 1], frames.p_base[mid : mid + 1])
            out[rows] = labels[int(k[0])]
    elif todo:
        out[np.array(todo)] = frames.link[np.array(todo)]
    return out.astype(str)


def evaluate_bundle(
    bundle: Bundle,
    frames: LabeledFrames,
    *,
    tare: FloatArray | None = None,
    eps_m: float = DEFAULT_EPS_M,
    regions: NDArray[np.str_] | None = None,
    q_rest: FloatArray | None = None,
) -> tuple[Metrics, Prediction]:
    """Run the bundle on `frames` and score it. tare: (N, n) rest torques (default: from the
    frames' no-contact episodes, see `rest_torques`); q_rest: (N, n) the tare's postures
    (default `rest_postures` of the frames; used by ``leg_wrench`` features)."""
    if tare is None and bundle.needs_tare:
        tare = rest_torques(frames)
    if q_rest is None and (
        any(s["kind"] == "leg_wrench" for s in bundle.features) or "refine" in bundle.config
    ):
        q_rest = rest_postures(frames)
    pred = bundle.predict(
        frames.q, frames.tau, tare=tare, t=frames.t, episode=frames.episode, q_rest=q_rest
    )
    return score(pred, frames, eps_m=eps_m, regions=regions), pred
