"""Training every method into a `Bundle`.

``train(method, frames, robot=..., markers=..., options=TrainOptions(...))``:

- ``paper-regression`` / ``paper-classification``: the paper's UniTac-Net (inputs [τ, q]
  min-max normalised to [-1, 1]; MLP 64-128-256-128, ReLU, dropout 0.3; regression head with
  no-contact = (0, 0, 0) and MSE, or a classification head over markers + no-contact with
  cross-entropy; Adam lr 2.5e-3, 30 epochs, batch 256);
- ``knn-classifier`` / ``knn-regressor``: k = 3 nearest neighbours on the same inputs;
- ``model-based``: the friction-cone localiser (fixed-base arms), calibrated on the frames;
- ``unitac``: our default (chosen by the held-out numbers in docs/results.md): features of the
  tared external torque τ − τ_rest only — its direction (τ − τ_rest)/‖τ − τ_rest‖ and its norm —
  (no q: with tens of postures the network generalises to new postures better without it);
  contact from a threshold on the tared torque in noise units (``detector="tare_norm"``); the
  point head (same MLP trunk, targets standardised) trained on the contact frames the detector
  sees (ramp-in frames carry no signal); 20,000 extra point-head frames from the robot model
  at random surface points near the training postures (fixed-base arms τ_ext = −J_p(q)ᵀ f,
  floating bases the stance's quasi-static response, `unitac.models.augment`): what lets it
  localise touches away from the markers. Options: the contact-
  probability head (BCE), q or raw τ features, no augmentation, projection onto the surface;
  the ablations are in docs/results.md (``benchmarks/ablate_unitac.py``).

Each method is one class of `unitac.models.methods` (its fit, typed config, prediction and live
form); `train` writes the bundle header (`unitac.models.schema.new_config`), asks the method to
fit, and records how. The fitting primitives the methods call (`_fit_mlp`, `_fit_detector`,
`_augment`, `_knn`, `_surface`, `_train_model_based`, `_class_table`, `_press_torque`) are here.

Determinism: the same seed gives the same weights (seeded torch generator for init, dropout and
shuffling; deterministic algorithms), on CPU or CUDA (``device``).
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError, UnknownNameError
from ..robots.markers import MarkerSet
from ..robots.model import RobotModel
from ..robots.record import robot_entry
from ..types import FloatArray, SurfacePoint
from .bundle import Bundle
from .detector import complement, per_joint_projection, subspace_projection, whitener
from .detector import detector_score as detector_score
from .features import compute_features
from .frames import LabeledFrames, rest_torques
from .methods import FitContext, get_method, method_names
from .methods._common import PAPER_FEATURES as PAPER_FEATURES
from .methods.unitac import DETECTORS as DETECTORS
from .methods.unitac import UNITAC_FEATURES as UNITAC_FEATURES
from .normalize import MinMaxNormalizer
from .paper import PAPER_DROPOUT, PAPER_HIDDEN
from .schema import new_config

LOOPS: tuple[str, ...] = ("fast", "fast1", "slice", "dataloader")


@dataclass(frozen=True)
class TrainOptions:
    """Options of `train`. Defaults are the paper's where the paper says.

    features: override the method's feature kinds; loop: ``fast`` (the hand-written step of
    `unitac.models._fast_step`, `FlatStep` on CPU: preallocated buffers, one fused-Adam call,
    dropout bits from a seeded PCG64), ``fast1`` (its previous version, `FastStep`: the same
    weights to the bit, kept as the benchmark's baseline), ``slice`` (autograd on a shuffled
    index tensor and tensor slicing) or ``dataloader`` (torch DataLoader, the naive baseline);
    projection: snap estimates onto the surface (default off: it did not pay on the held-out
    splits); threads: CPU threads while training (None: torch's setting). The ``fast`` loop
    runs torch on one thread and, at 2 or more, adds a helper thread (the next batch and its
    dropout bits, weight gradients), given work only while that measures faster
    (`_fast_step._Tuner`): the same weights at any setting. Default 1: on the quiet machine the
    helper thread measured slower (paper-scale Spot, 30 epochs: 118.6 s at 1, 128.7 s at 2,
    `benchmarks/bench_train.py`). The other loops use it as torch's
    intra-op threads (2 measured 17x slower than 1 on a busy machine: OpenMP threads wait for a
    busy core); detector (``unitac``): ``head``
    (a contact-probability head, BCE) or ``tare_norm`` (a threshold on the tared torque norm,
    see `_fit_detector`); point_frames: ``contact`` (train the point head on every contact frame)
    or ``detected`` (only on contact frames the detector sees: ramp-in frames carry no signal);
    augment (``unitac``; 0 turns it off): this many extra point-head training frames from the
    robot model at postures near the training ones (± augment_spread_rad) and random surface
    points, with forces in the friction cone: fixed-base arms τ_ext = −J_p(q)ᵀ f (`_augment`),
    floating bases the stance's quasi-static response (`unitac.models.augment`) when
    augment_floating (off by default: on Spot they cost L2 on the held-out splits, see
    docs/results.md);
    surface_points: samples of the surface for projection; candidates: surface samples the
    model-based localiser searches; press (``unitac`` with the tare-norm detector): features of
    the press torque (the tared torque averaged since the detected onset, restarted on a slide;
    `unitac.runtime.press`) and the detector on the tared torque smoothed over press_smooth_s
    [s] (or unsmoothed, when that fits the detector better on the training frames: best F1 at
    the precision floor); press_reset_k, press_max_frames: its restart threshold (noise units)
    and frame cap (0: none); press_release: a press goes on while the detector score exceeds this
    share of the threshold (hysteresis, in (0, 1]; None: fitted from PRESS_RELEASES by training F1
    at the precision floor; 1, the default: none, since in `unitac react` it merged touches with the
    stance's rebound, docs/results.md); press_drop, press_ring, press_ring_s: a press ends when the
    smoothed tared torque along the press mean falls below press_drop of it, and a new one starts
    only above press_ring × the ended press's peak score, decaying with press_ring_s [s] (the
    standing robot's rebound after a release reads as a touch otherwise; 0: off;
    `unitac.runtime.press.PressSpec`), used when press_rebound is True (None, the default: on
    floating bases only; on FR3 they cost late recall, 88.2 -> 83.5 %); press_settle_s [s]: the
    press mean weighs a frame s after its start by 1 − exp(−s / press_settle_s), towards the
    settled part of the press (0, the default: the plain mean; `PressSpec.settle_s`); force
    (``unitac``): a force head trained on the frames' true force (f_base, where the dataset has
    it; simulated datasets do) and on the augmentation's forces,
    trained with the point head (``force_head="joint"``, the default, its loss weighted by
    force_weight) or fitted after it on its trained trunk (``"probe"``, ridge); leg_wrench
    (``unitac``, floating bases, default features): add the touch wrench the legs carry
    (`unitac.models.leg_wrench`) as a feature; detector_subspace (tare-norm detector): also try
    the whitened signal-subspace scores of ranks DETECTOR_RANKS and keep the best on the training
    frames (`_fit_detector`, `unitac.models.detector`); None (the default): on fixed-base arms
    only. Offline it meets issue 11's recall target on both robots; on FR3 it also keeps `unitac
    react`'s right and wrong actions (session 15, tuning seeds: 67 / 89 / 0 against 64 / 92 /
    0), on Spot it does not (29 / 213 / 4 against 32 / 213 / 1; docs/results.md "Session 15
    (H1)"). detector_stance (subspace scores, robots
    standing on feet): fit them without the torques of the stance's internal foot forces
    (`unitac.models.detector.stance_internal_torques`; None: on for floating bases).
    refine (``unitac``): refine contact estimates with the robot model's friction-cone fit
    (`unitac.models.refine`; on a floating base `unitac.models.refine_floating`, the legs'
    wrench and the off-leg torques; None: on where it can run, the tare-norm detector).
    """

    epochs: int = 30
    lr: float = 2.5e-3
    batch_size: int = 256
    seed: int = 0
    device: str = "cpu"
    hidden: tuple[int, ...] = PAPER_HIDDEN
    dropout: float = PAPER_DROPOUT
    weight_decay: float = 0.0
    features: tuple[str, ...] | None = None
    k: int = 3
    loop: str = "fast"
    projection: bool | None = None
    surface_points: int = 1500
    candidates: int = 800
    mu: float = 0.5
    n_edges: int = 4
    progress: bool = False
    threads: int | None = 1
    detector: str = "tare_norm"
    point_frames: str = "detected"
    augment: int = 20000
    augment_spread_rad: float = 0.15
    augment_force_n: tuple[float, float] = (3.0, 30.0)
    augment_floating: bool = False
    press: bool = True
    press_smooth_s: float = 0.1
    press_reset_k: float = 4.0
    press_max_frames: int = 0
    press_release: float | None = 1.0
    press_drop: float = 0.3
    press_ring: float = 0.8
    press_ring_s: float = 1.0
    press_rebound: bool | None = None
    press_settle_s: float = 0.0
    force: bool = True
    force_head: str = "joint"
    force_weight: float = 1.0
    leg_wrench: bool = True
    detector_subspace: bool | None = None
    detector_stance: bool | None = None
    refine: bool | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def validate(self) -> None:
        """Refuse bad values (`ConfigError`, `UnknownNameError`, naming the option): the loop
        here, the rest by every method's typed config (`unitac.models.methods`), whose fields
        are these options'."""
        if self.loop not in LOOPS:
            raise UnknownNameError("training loop", self.loop, LOOPS)
        for name in method_names():
            get_method(name).config(self)


def class_labels(frames: LabeledFrames, marker_ids: Sequence[int]) -> NDArray[np.int64]:
    """Class per frame: 0 no contact, 1 + index of the marker in `marker_ids`; -1 for contact
    frames at a non-marker point (no class)."""
    lookup = {int(m): i + 1 for i, m in enumerate(marker_ids)}
    out = np.zeros(len(frames), dtype=np.int64)
    for i in np.nonzero(frames.contact)[0]:
        out[i] = lookup.get(int(frames.marker[i]), -1)
    return out


def _marker_ids(frames: LabeledFrames, markers: MarkerSet | None) -> list[int]:
    if markers is not None:
        return [int(m) for m in markers.ids]
    return sorted(int(m) for m in np.unique(frames.marker[frames.contact & (frames.marker >= 0)]))


def _contact_radius(frames: LabeledFrames) -> float:
    """‖p̂‖ above which the (0,0,0)-trick methods call a frame a contact [m]."""
    if not np.any(frames.contact):
        raise ConfigError("the training frames hold no contact", field="contact")
    norms = np.linalg.norm(frames.p_base[frames.contact], axis=1)
    return float(0.5 * np.quantile(norms, 0.01))


def train(
    method: str,
    frames: LabeledFrames,
    *,
    robot: RobotModel | None = None,
    markers: MarkerSet | None = None,
    options: TrainOptions | None = None,
    info: dict[str, Any] | None = None,
    surface: list[SurfacePoint] | None = None,
) -> Bundle:
    """Train `method` (a registered one: `unitac.models.methods`) on `frames` and return the
    bundle (not yet saved).

    surface: sampled surface points to project onto / search (default: sampled here, seeded,
    ``options.surface_points`` / ``options.candidates`` of them); pass them to train many
    models of one robot without sampling again."""
    opts = options or TrainOptions()
    opts.validate()
    impl = get_method(method)
    cfg = impl.config(opts)
    if len(frames) == 0:
        raise ConfigError("no training frames", field="frames")
    t0 = time.perf_counter()
    joint_names = (
        list(robot.joint_names) if robot is not None else [f"j{i}" for i in range(frames.n_joints)]
    )
    if robot is not None and robot.n != frames.n_joints:
        raise ConfigError(
            f"frames have {frames.n_joints} joints, robot {robot.name!r} {robot.n}", field="q"
        )
    config = new_config(
        method,
        robot=robot_entry(robot) if robot is not None else "",
        joint_names=joint_names,
        markers=markers.to_json() if markers is not None else None,
        config=cfg,
    )
    ctx = FitContext(robot=robot, markers=markers, options=opts, surface=surface)
    parts = impl.fit(frames, cfg, ctx=ctx)
    config.update(parts.sections)
    config["training"] = {
        "options": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(opts).items()},
        "frames": len(frames),
        "contact_frames": int(frames.contact.sum()),
        "seconds": round(time.perf_counter() - t0, 3),
        **(info or {}),
    }
    bundle = Bundle(config, parts.tensors)
    if robot is not None:
        bundle.attach_robot(robot)
    return bundle


def _augment_any(
    robot: RobotModel,
    frames: LabeledFrames,
    specs: list[dict[str, str]],
    opts: TrainOptions,
    surface: list[SurfacePoint] | None,
    press: bool,
) -> tuple[FloatArray, FloatArray, FloatArray, dict[str, Any]] | None:
    """Model-generated point-head frames (features, points [m], forces [N]) and their summary:
    a fixed base by −J_pᵀ f (`_augment`), a floating base by its stance response
    (`unitac.models.augment.floating_augment`); None where the features cannot be generated."""
    t0 = time.perf_counter()
    if robot.floating_base:
        if not opts.augment_floating:
            return None
        from .augment import floating_augment

        fl = floating_augment(
            robot,
            frames,
            specs,
            n=opts.augment,
            seed=opts.seed + 104729,
            spread_rad=opts.augment_spread_rad,
            force_n=opts.augment_force_n,
            points=surface,
            press=press,
        )
        if fl is None:
            return None
        summary = {**fl.summary, "seconds": round(time.perf_counter() - t0, 3)}
        return fl.x, fl.p_base, fl.f_base, summary
    x, p, f = _augment(robot, frames, specs, opts, points=surface, press=press)
    summary = {
        "frames": len(p),
        "spread_rad": opts.augment_spread_rad,
        "seconds": round(time.perf_counter() - t0, 3),
    }
    return x, p, f, summary


def augment_rng(opts: Any) -> np.random.Generator:
    """The generator of `_augment`'s draws (seeded by the training seed)."""
    return np.random.default_rng(opts.seed + 104729)


def augment_postures(
    robot: RobotModel, frames: LabeledFrames, opts: Any, rng: np.random.Generator
) -> FloatArray:
    """`_augment`'s postures (augment, n) [rad]: training postures drawn with `rng` plus
    uniform noise of ± augment_spread_rad, clipped to the joint limits (±π where a joint has
    none); its first two draws of `rng`, so that `unitac.models.cells` replays them."""
    lim = robot.joint_limits
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
    q0 = frames.q[rng.integers(0, len(frames), size=opts.augment)]
    spread = opts.augment_spread_rad
    out: FloatArray = np.clip(q0 + rng.uniform(-spread, spread, size=q0.shape), lo, hi)
    return out


def _augment(
    robot: RobotModel,
    frames: LabeledFrames,
    specs: list[dict[str, str]],
    opts: TrainOptions,
    *,
    points: list[SurfacePoint] | None = None,
    press: bool = False,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Model-based training frames: features (A, d), contact points (A, 3) [m] and forces on the
    robot (A, 3) [N], base frame.

    Postures: training postures plus uniform noise of ± augment_spread_rad; points: random
    surface points; forces: magnitude uniform in augment_force_n [N], direction uniform in a
    cone of half-angle atan(0.5) around the inward normal; τ_ext = −J_p(q)ᵀ f plus noise of
    the size of the rest-torque noise (press: divided by √c, c uniform in 1..30, as a mean over
    c frames of a press). The robot model is the nominal one (what a user has).
    """
    from .features import gravity_batch

    rng = augment_rng(opts)
    n = opts.augment
    q = augment_postures(robot, frames, opts, rng)
    pts = points or robot.sample_surface(min(n, 1500), rng=rng)
    pick = rng.integers(0, len(pts), size=n)
    rest = ~frames.contact
    tare = rest_torques(frames)
    noise = (
        np.maximum((frames.tau[rest] - tare[rest]).std(axis=0), 1e-3)
        if np.any(rest)
        else np.full(robot.n, 0.02)
    )
    ext = np.empty((n, robot.n))
    p = np.empty((n, 3))
    forces = np.empty((n, 3))
    shrink = 1.0 / np.sqrt(rng.integers(1, 31, size=n)) if press else np.ones(n)
    for i in range(n):
        sp = pts[pick[i]]
        jac = robot.point_jacobian(sp.link, sp.p_link, q[i])
        p[i] = robot.point_base(sp.link, sp.p_link, q[i])
        inward = -robot.normal_base(sp.link, sp.normal_link, q[i])
        t1 = np.cross(inward, [1.0, 0.0, 0.0] if abs(inward[0]) < 0.9 else [0.0, 1.0, 0.0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(inward, t1)
        r, th = 0.5 * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
        d = inward + r * (np.cos(th) * t1 + np.sin(th) * t2)
        f = rng.uniform(*opts.augment_force_n) * d / np.linalg.norm(d)
        ext[i] = -jac.T @ f + rng.normal(0.0, noise) * shrink[i]
        forces[i] = f
    g = gravity_batch(robot, q)
    x = compute_features(specs, q, g + ext, tare=g, gravity=g)
    return x, p, forces


DETECTOR_SLOPE = 6.0
"""Steepness of the detector's p(z) (see `_fit_detector`)."""
DETECTOR_REST_QUANTILE = 0.995
"""Quantile of z at rest the threshold floor is fitted on."""
DETECTOR_MIN_PRECISION = 0.98
"""Contact precision on the training frames the threshold must keep (issue 11's target)."""
DETECTOR_REST_ODDS = 4.0
"""(1 - p) / p at that quantile: 4 gives p = 0.2 there, under the events' off (0.4)."""
DETECTOR_REST_SETTLE = 0.0
"""With > 0, the quantile skips each rest recording's first DETECTOR_REST_SETTLE × the press
smoothing's time constant: a smoothed stream starts from its first, unsmoothed frame, which
recordings show once each and a live stream once (Spot's demo data: the rest score's 99.5th
percentile is 0.88 over every frame, 0.47 after the first 0.3 s). 0 (the default): every rest
frame. At 3 Spot's late recall rises offline (80.7 -> 87.8 % at 98.0 % on `configuration`) but
in `unitac react` the lower threshold reads the stance's drifting internal forces as touch
(no touch event 7 -> 11, right 32 -> 29 on the tuning seeds): docs/results.md, session 18
(H3)."""


def _press_spec(opts: Any) -> Any:
    """The `unitac.runtime.press.PressSpec` of the options (press_smooth_s [s], press_reset_k
    (noise units), press_max_frames, press_drop, press_ring, press_ring_s [s], press_settle_s
    [s]; the release is set by the fit)."""
    from ..runtime.press import PressSpec

    return PressSpec(
        smooth_s=opts.press_smooth_s,
        reset_k=opts.press_reset_k,
        max_frames=opts.press_max_frames,
        drop=opts.press_drop,
        ring=opts.press_ring,
        ring_s=opts.press_ring_s,
        settle_s=opts.press_settle_s,
    )


PRESS_RELEASES: tuple[float, ...] = (1.0, 0.8, 0.6)
"""Releases (hysteresis, `unitac.runtime.press.PressSpec.release`) the fit tries when
``press_release`` is None."""

DETECTOR_RANKS: tuple[int, ...] = (2, 3, 4, 6)
"""Ranks of the signal-subspace scores `_fit_detector` tries beside the per-joint one."""


def _press_torque(
    frames: LabeledFrames,
    tare: FloatArray,
    config: dict[str, Any],
    tensors: dict[str, NDArray[Any]],
    press: Any,
) -> FloatArray:
    """The press torque of every frame (N, n) [Nm], causal per recording, with the fitted
    detector's onset (what the live sensor computes)."""
    from ..runtime.press import press_batch

    teff, _ = press_batch(
        frames.tau,
        tare,
        frames.t,
        sigma=tensors["detector.sigma"],
        threshold=float(config["detector"]["threshold"]),
        spec=press,
        episode=frames.episode,
        proj=tensors.get("detector.proj"),
    )
    return teff


def _press_scores(
    frames: LabeledFrames, tare: FloatArray, tensors: dict[str, Any], det: dict[str, Any], spec: Any
) -> FloatArray:
    """Detector scores z (N,) of the training frames through the press `spec` (causal per
    recording) with the fitted detector section `det` and its tensors."""
    from ..runtime.press import press_batch

    _, z = press_batch(
        frames.tau,
        tare,
        frames.t,
        sigma=tensors["detector.sigma"],
        threshold=float(det["threshold"]),
        spec=spec,
        episode=frames.episode,
        proj=tensors.get("detector.proj"),
    )
    return z


def _pick_threshold(
    z: FloatArray, frames: LabeledFrames, *, settle_s: float = 0.0
) -> tuple[float, float, float, float]:
    """(threshold, train F1 (-1: none reaches the precision), rest z quantile, floor) of scores
    z (N,) on the training frames (see `_fit_detector`); settle_s [s]: the rest quantile leaves
    out each recording's frames before t = settle_s (where that leaves some)."""
    quiet = frames.kind == "no_contact"
    if not np.any(quiet):
        quiet = ~frames.contact
    if settle_s > 0.0:
        settled = quiet & (frames.t >= settle_s)
        if np.any(settled):
            quiet = settled
    rest_q = float(np.quantile(z[quiet], DETECTOR_REST_QUANTILE))
    floor = rest_q * DETECTOR_REST_ODDS ** (1.0 / DETECTOR_SLOPE)
    cands = np.unique(np.quantile(z, np.linspace(0.01, 0.99, 197)))
    cands = cands[cands >= floor]
    if cands.size == 0:
        cands = np.array([floor])
    best, thr = -1.0, float(cands[0])
    best_prec, thr_prec = -1.0, float(cands[-1])
    c = frames.contact
    for t in cands:
        det = z > t
        tp = float(np.sum(det & c))
        fp = float(np.sum(det & ~c))
        prec = tp / (tp + fp) if tp + fp > 0 else 0.0
        if prec > best_prec:
            best_prec, thr_prec = prec, float(t)
        if prec < DETECTOR_MIN_PRECISION:
            continue  # a wrong "touch" is worse than a missed one
        f1 = 2 * tp / (2 * tp + fp + float(np.sum(~det & c)))
        if f1 > best:
            best, thr = f1, float(t)
    if best < 0.0:  # no threshold reaches the precision: the most precise one
        thr = thr_prec
    return thr, best, rest_q, floor


def _subspace_projections(
    frames: LabeledFrames,
    tare: FloatArray,
    ranks: Sequence[int],
    *,
    ignore: FloatArray | None = None,
) -> dict[int, FloatArray]:
    """Projection (k, n) [1/Nm] of each rank k (`unitac.models.detector`): rest noise whitened
    over the no-touch frames, directions from the touch frames 0.2 s or more after their press
    started (all touch frames when there are none): ramp-in frames carry little signal.
    ignore: (n, m) orthonormal torque directions the score must not see (a standing robot's
    internal foot forces, `stance_internal_torques`; None: none): everything is fitted on the
    torques' part orthogonal to them, so P ignore = 0."""
    from .evaluate import late_contact

    keep = complement(ignore) if ignore is not None else np.eye(frames.tau.shape[1])
    e = (frames.tau - tare) @ keep
    n = e.shape[1]
    touch = late_contact(frames)
    if not np.any(touch):
        touch = frames.contact
    w = whitener(e[~frames.contact])
    return {
        k: np.ascontiguousarray(subspace_projection(w, e[touch], k) @ keep.T)
        for k in ranks
        if k < n and int(touch.sum()) >= k
    }


def _train_scores(
    frames: LabeledFrames,
    tare: FloatArray,
    sigma: FloatArray,
    proj: FloatArray | None,
    press: Any,
) -> FloatArray:
    """Detector scores z (N,) of the training frames: of the smoothed tared torque, causal per
    recording, when `press` is given (what the live sensor computes), else per frame."""
    if press is None:
        return detector_score(frames.tau, tare, sigma, proj)
    from ..runtime.press import press_batch

    _, z = press_batch(
        frames.tau,
        tare,
        frames.t,
        sigma=sigma,
        threshold=np.inf,
        spec=press,
        episode=frames.episode,
        proj=proj,
    )
    return z


def _fit_detector(
    frames: LabeledFrames,
    tare: FloatArray,
    config: dict[str, Any],
    tensors: dict[str, NDArray[Any]],
    *,
    press: Any = None,
    ranks: Sequence[int] = (),
    ignore: FloatArray | None = None,
    blind_per_joint: bool = False,
) -> FloatArray:
    """Contact iff z > threshold; p = sigmoid(slope · ln(z / threshold)). The score is the
    per-joint one (σ the per-joint std of τ − τ_rest at rest) or a whitened signal-subspace one
    of a rank in `ranks` (`unitac.models.detector`), whichever has the best training F1; the
    threshold is the one of best F1 on the training frames among those of training precision >=
    DETECTOR_MIN_PRECISION (the most precise one when none is), at or above a floor that puts
    the still robot well below contact; ignore: (n, m) torque directions the subspace scores
    leave out (`_subspace_projections`); blind_per_joint: with `ignore`, the per-joint score is
    of the torque without those directions too (`unitac.models.detector.per_joint_projection`,
    stored as ``detector.proj`` at rank 0). Returns the chosen score of every frame (N,).

    The floor: the 99.5th percentile of z over the no-contact episodes (the still robot, what a
    live tare sees; all no-contact frames if there is none; with ``DETECTOR_REST_SETTLE`` > 0
    after each recording's first that many smoothing time constants, the smoothed score's
    start, which a live stream does not repeat), times ``4^(1/slope)``, so that
    those rest frames get p <= 0.2, under the touch events' ``off`` (0.4). Without it, F1 on
    recordings that are mostly contact frames (88 % on the Spot demo, ramp-in frames with no
    signal among them) is best for a threshold below the rest noise (z = 0.66 against a rest
    median of 0.8): the still robot then sits at p ~ 0.5-0.75, inside the events' hysteresis
    band, and a touch never ends."""
    rest = ~frames.contact
    if not np.any(rest) or not np.any(frames.contact):
        raise ConfigError(
            "the detector needs contact and no-contact training frames", field="contact"
        )
    sigma = np.maximum((frames.tau[rest] - tare[rest]).std(axis=0), 1e-3)
    settle_s = DETECTOR_REST_SETTLE * press.smooth_s if press is not None else 0.0
    projs: dict[int, FloatArray | None] = {0: None}
    if blind_per_joint and ignore is not None and ignore.shape[1]:
        projs[0] = per_joint_projection(sigma, ignore)
    projs.update(_subspace_projections(frames, tare, ranks, ignore=ignore) if ranks else {})
    choice: dict[str, float] = {}
    z: FloatArray = sigma
    rank, thr, f1, rest_q, floor = -1, 0.0, -np.inf, 0.0, 0.0
    for k, proj in projs.items():
        zk = _train_scores(frames, tare, sigma, proj, press)
        fit = _pick_threshold(zk, frames, settle_s=settle_s)
        choice[f"train_f1_rank{k}" if k else "train_f1_per_joint"] = fit[1]
        if fit[1] > f1:
            rank, z, (thr, f1, rest_q, floor) = k, zk, fit
    tensors["detector.sigma"] = sigma
    config["detector"] = {
        "kind": "tare_norm",
        "sigma": "detector.sigma",
        "threshold": thr,
        "slope": DETECTOR_SLOPE,
        "rest_z_q995": rest_q,
        "rest_settle_s": settle_s,
        "threshold_floor": floor,
        "score": "z = sqrt(mean_j(((tau_j - tare_j) / sigma_j)^2)); "
        "p = 1 / (1 + (threshold / z)^slope)",
        "train_f1": f1,
        "smoothed": press is not None and press.smooth_s > 0,
        "rank": rank,
        "rank_choice": choice,
    }
    if projs[0] is not None and not rank:
        config["detector"]["per_joint_blind"] = int(ignore.shape[1]) if ignore is not None else 0
    if projs[rank] is not None:
        tensors["detector.proj"] = np.asarray(projs[rank])
        config["detector"]["proj"] = "detector.proj"
        config["detector"]["score"] = (
            "z = sqrt(mean_r((P (tau - tare))_r^2)), P = detector.proj (k, n) [1/Nm]; "
            "p = 1 / (1 + (threshold / z)^slope)"
        )
    return z


def _class_table(
    frames: LabeledFrames,
    labels: NDArray[np.int64],
    ids: list[int],
    markers: MarkerSet | None,
    robot: RobotModel | None,
    config: dict[str, Any],
    tensors: dict[str, NDArray[Any]],
) -> None:
    table = np.zeros((len(ids) + 1, 3))
    for c in range(1, len(ids) + 1):
        sel = labels == c
        if np.any(sel):
            table[c] = frames.p_base[sel].mean(axis=0)
    tensors["classes.positions"] = table
    fk = markers is not None and robot is not None
    config["classes"] = {"marker_ids": ids, "no_contact": 0, "points": "fk" if fk else "table"}


def _knn(
    x_n: FloatArray,
    opts: TrainOptions,
    config: dict[str, Any],
    tensors: dict[str, NDArray[Any]],
    *,
    labels: NDArray[np.int64] | None = None,
    target: FloatArray | None = None,
) -> None:
    from .knn import KNN

    KNN(x_n, k=opts.k)  # validates k against the data
    config["knn"] = {"k": opts.k, "metric": "euclidean on normalised features"}
    tensors["knn.x"] = x_n.astype(np.float32)
    if labels is not None:
        tensors["knn.labels"] = labels.astype(np.int64)
        config["output"] = "knn_classes"
    else:
        y = target if target is not None else np.zeros((x_n.shape[0], 3))
        tensors["knn.y"] = y.astype(np.float64)
        config["output"] = "knn_point"


def _surface(
    robot: RobotModel,
    opts: TrainOptions,
    config: dict[str, Any],
    tensors: dict[str, NDArray[Any]],
    *,
    n: int | None = None,
    points: list[SurfacePoint] | None = None,
) -> None:
    from .model_based import CandidateSet

    count = opts.surface_points if n is None else n
    if points is not None:
        pts = points[:count]
    else:
        pts = robot.sample_surface(count, rng=np.random.default_rng(opts.seed + 7919))
    cand = CandidateSet.from_points(pts)
    config["surface_links"] = list(cand.links)
    tensors["surface.link_index"] = cand.link_index
    tensors["surface.p_link"] = cand.p_link
    tensors["surface.n_link"] = cand.n_link


def _train_model_based(
    frames: LabeledFrames,
    robot: RobotModel | None,
    opts: TrainOptions,
    config: dict[str, Any],
    tensors: dict[str, NDArray[Any]],
    *,
    surface: list[SurfacePoint] | None = None,
) -> None:
    from .model_based import ModelBasedLocalizer

    if robot is None:
        raise ConfigError("the model-based localiser needs the robot model", field="robot")
    _surface(robot, opts, config, tensors, n=opts.candidates, points=surface)
    loc = ModelBasedLocalizer(
        robot, Bundle(config, tensors)._surface(), mu=opts.mu, n_edges=opts.n_edges
    )
    rest = ~frames.contact
    if not np.any(rest):
        raise ConfigError(
            "the model-based localiser calibrates on no-contact frames; there are none",
            field="contact",
        )
    ext = loc.external_torque(frames.q[rest], frames.tau[rest])
    bias = ext.mean(axis=0)
    norms = np.linalg.norm(ext - bias, axis=1)
    threshold = float(np.quantile(norms, 0.99))
    tensors["mb.bias"] = bias
    config["features"] = [{"kind": "tau_minus_gravity"}]
    config["needs"] = {"tare": False, "robot_model": True}
    config["model_based"] = {
        "mu": opts.mu,
        "n_edges": opts.n_edges,
        "threshold": threshold,
        "bias": "mb.bias",
    }
    config["output"] = "model_based"


# -- the MLP ---------------------------------------------------------------------------------


@contextlib.contextmanager
def _deterministic(seed: int, device: str, threads: int | None) -> Iterator[None]:
    """Seeded, deterministic torch inside; the caller's RNG state, flags and threads after."""
    import torch

    devices = [torch.device(device).index or 0] if device.startswith("cuda") else []
    if devices:  # deterministic cuBLAS needs this before its first use
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    prev_threads = torch.get_num_threads()
    with torch.random.fork_rng(devices=devices):
        torch.manual_seed(seed)
        # CPU kernels of this MLP are deterministic already; the global switch is only needed
        # on CUDA (and its first call imports torch's compiler stack: seconds)
        prev = torch.are_deterministic_algorithms_enabled() if devices else False
        if devices:
            torch.use_deterministic_algorithms(True, warn_only=True)
        if threads:
            torch.set_num_threads(threads)
        try:
            yield
        finally:
            if devices:
                torch.use_deterministic_algorithms(prev)
            torch.set_num_threads(prev_threads)


def _fit_mlp(
    x: FloatArray,
    targets: dict[str, Any],
    opts: TrainOptions,
    config: dict[str, Any],
    tensors: dict[str, NDArray[Any]],
    *,
    n_classes: int = 0,
    point_mask: NDArray[np.bool_] | None = None,
    force_mask: NDArray[np.bool_] | None = None,
) -> None:
    """Train the MLP on features `x` (N, D) for `targets` (head name -> (N, ...) values), seeded
    and deterministic; its tensors into `tensors`, its layout into ``config["network"]``."""
    import torch

    device = torch.device(opts.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(
            "device 'cuda' asked for but torch sees no CUDA device; use --device cpu",
            field="device",
        )
    heads = list(targets)
    # the fast loop's torch ops run on one thread (its helper thread is the second, `_fit_fast`)
    threads = 1 if opts.loop == "fast" and opts.threads else opts.threads
    with _deterministic(opts.seed, opts.device, threads):
        net = _new_net(
            x, targets, opts, n_classes=n_classes, point_mask=point_mask, force_mask=force_mask
        )
        net.to(device)
        xt = torch.as_tensor(x, dtype=torch.float32, device=device)
        yt: dict[str, torch.Tensor] = {}
        for k, v in targets.items():
            dtype = torch.int64 if k == "classes" else torch.float32
            yt[k] = torch.as_tensor(np.asarray(v), dtype=dtype, device=device)
        mask_t = torch.as_tensor(point_mask, device=device) if point_mask is not None else None
        fmask_t = torch.as_tensor(force_mask, device=device) if force_mask is not None else None
        # "probe": the force head is fitted afterwards on the trained trunk (ridge), costing the
        # point head nothing; "joint" (default): trained with it, loss weighted (at weight 1 it
        # cost FR3 0.6 cm on `configuration`; the probe's force error was 78 % against 43 %)
        probe = opts.force_head == "probe"
        f_scale = net.force_scale if "force" in targets else None
        gen = torch.Generator(device="cpu").manual_seed(opts.seed)
        loss_fn = _mlp_loss(
            yt, mask_t, fmask_t, net.point_scale, f_scale, opts, device=device, probe=probe
        )
        last = _train_net(
            net, xt, yt, mask_t, fmask_t, loss_fn, opts, gen, device=device, probe=probe
        )
        net.eval()
        if "force" in targets and probe:
            _fit_force_probe(net, xt, yt["force"], force_mask, opts.seed)
    state = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in net.state_dict().items()}
    tensors.update(state)
    config["network"] = _network_config(net, int(x.shape[1]), heads, opts, last)


def _new_net(
    x: FloatArray,
    targets: dict[str, Any],
    opts: TrainOptions,
    *,
    n_classes: int,
    point_mask: NDArray[np.bool_] | None,
    force_mask: NDArray[np.bool_] | None,
) -> Any:
    """A fresh `UniTacNet` (seeded by the caller), its input min-max scaling fitted on `x` and
    its point / force output scaling on the targets of `point_mask` / `force_mask`."""
    import torch

    from .mlp import UniTacNet

    net = UniTacNet(
        x.shape[1],
        heads=list(targets),
        n_classes=n_classes,
        hidden=opts.hidden,
        dropout=opts.dropout,
    )
    norm = MinMaxNormalizer.fit(x)
    net.in_scale.copy_(torch.as_tensor(norm.scale, dtype=torch.float32))
    net.in_offset.copy_(torch.as_tensor(norm.offset, dtype=torch.float32))
    if point_mask is not None and "point" in targets:
        pts = np.asarray(targets["point"])[point_mask]
        net.point_offset.copy_(torch.as_tensor(pts.mean(axis=0), dtype=torch.float32))
        net.point_scale.copy_(
            torch.as_tensor(np.maximum(pts.std(axis=0), 1e-3), dtype=torch.float32)
        )
    if "force" in targets:
        fm = force_mask if force_mask is not None else np.ones(len(x), dtype=bool)
        fts = np.asarray(targets["force"])[fm]
        net.force_offset.copy_(torch.as_tensor(fts.mean(axis=0), dtype=torch.float32))
        net.force_scale.copy_(
            torch.as_tensor(np.maximum(fts.std(axis=0), 1e-3), dtype=torch.float32)
        )
    return net


def _mlp_loss(
    yt: dict[str, Any],
    mask_t: Any,
    fmask_t: Any,
    p_scale: Any,
    f_scale: Any,
    opts: TrainOptions,
    *,
    device: Any,
    probe: bool,
) -> Callable[[dict[str, Any], Any], Any]:
    """The autograd loss of a batch ``idx`` of the network's outputs ``out``: cross-entropy
    (classes), standardised squared error (point, `mask_t` frames; force, `fmask_t` frames,
    weighted, unless `probe`) and BCE (contact)."""
    import torch
    from torch.nn import functional

    def loss_fn(out: dict[str, torch.Tensor], idx: torch.Tensor) -> torch.Tensor:
        loss = torch.zeros((), device=device)
        if "classes" in out:
            loss = loss + functional.cross_entropy(out["classes"], yt["classes"][idx])
        if "point" in out:
            err = (out["point"] - yt["point"][idx]) / p_scale
            if mask_t is not None:
                m = mask_t[idx].float()
                loss = loss + (err.pow(2).sum(1) * m).sum() / (3.0 * m.sum().clamp(min=1.0))
            else:
                loss = loss + err.pow(2).mean()
        if "force" in out and f_scale is not None and not probe:
            ferr = (out["force"] - yt["force"][idx]) / f_scale
            fm = fmask_t[idx].float() if fmask_t is not None else torch.ones_like(ferr[:, 0])
            loss = loss + opts.force_weight * (ferr.pow(2).sum(1) * fm).sum() / (
                3.0 * fm.sum().clamp(min=1.0)
            )
        if "contact" in out:
            loss = loss + functional.binary_cross_entropy_with_logits(
                out["contact"], yt["contact"][idx]
            )
        return loss

    return loss_fn


def _train_net(
    net: Any,
    xt: Any,
    yt: dict[str, Any],
    mask_t: Any,
    fmask_t: Any,
    loss_fn: Callable[[dict[str, Any], Any], Any],
    opts: TrainOptions,
    gen: Any,
    *,
    device: Any,
    probe: bool,
) -> float:
    """`opts.epochs` epochs of `opts.loop` (a progress bar per epoch); the last batch's loss."""
    import torch

    from .._progress import progress_bar

    n = xt.shape[0]
    # a bar on a terminal, one line at the end in a log
    bar = progress_bar(opts.epochs, desc="train", unit="epoch", enabled=opts.progress, leave=False)
    net.train()
    batches = _batches_dataloader if opts.loop == "dataloader" else _batches_slice
    last = float("nan")
    if opts.loop in ("fast", "fast1"):  # the same losses by hand, no autograd (`_fast_step`)
        last = _fit_fast(net, xt, yt, mask_t, fmask_t, opts, gen, bar, probe=probe)
    else:
        opt = torch.optim.Adam(net.parameters(), lr=opts.lr, weight_decay=opts.weight_decay)
        for _ in range(opts.epochs):
            for idx in batches(n, opts.batch_size, gen, device):
                out = net(xt[idx])
                loss = loss_fn(out, idx)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
            last = float(loss.detach())
            bar.update(1)
            bar.set_postfix(loss=f"{last:.4f}")
    bar.close()
    return last


def _network_config(
    net: Any, in_dim: int, heads: list[str], opts: TrainOptions, last: float
) -> dict[str, Any]:
    """The ``network`` section of the bundle's config: layers, heads' tensor names, last loss."""
    head_cfg: dict[str, Any] = {}
    for h in heads:
        hd: dict[str, Any] = {"weight": f"heads.{h}.weight", "bias": f"heads.{h}.bias"}
        if h == "point":
            hd.update(scale="point_scale", offset="point_offset")
        elif h == "force":
            hd.update(scale="force_scale", offset="force_offset")
        head_cfg[h] = hd
    return {
        "in_dim": in_dim,
        "hidden": list(opts.hidden),
        "dropout": opts.dropout,
        "layers": net.layer_config(),
        "heads": head_cfg,
        "input": "raw features; in_scale/in_offset applied first",
        "final_loss": last,
    }


def _fit_force_probe(
    net: Any, xt: Any, ft: Any, force_mask: NDArray[np.bool_] | None, seed: int
) -> None:
    """Ridge regression of the standardised force on the trained trunk's last features (at most
    60,000 frames of `force_mask`, seeded), into the force head."""
    import torch

    rows = np.nonzero(force_mask if force_mask is not None else np.ones(len(xt), dtype=bool))[0]
    if rows.size > 60000:
        rows = np.sort(np.random.default_rng(seed + 31).choice(rows, 60000, replace=False))
    idx = torch.as_tensor(rows, device=xt.device)
    with torch.no_grad():
        h = net.trunk(xt[idx] * net.in_scale + net.in_offset).double()
        y = ((ft[idx] - net.force_offset) / net.force_scale).double()
        a = torch.cat([h, torch.ones_like(h[:, :1])], dim=1)
        reg = 1e-3 * float(a.shape[0]) * torch.eye(a.shape[1], dtype=a.dtype, device=a.device)
        reg[-1, -1] = 0.0
        w = torch.linalg.solve(a.T @ a + reg, a.T @ y)  # (d + 1, 3)
        head = net.heads["force"]
        head.weight.copy_(w[:-1].T.float())
        head.bias.copy_(w[-1].float())


def _fit_fast(
    net: Any,
    xt: Any,
    yt: dict[str, Any],
    mask_t: Any,
    fmask_t: Any,
    opts: TrainOptions,
    gen: Any,
    bar: Any,
    *,
    probe: bool,
) -> float:
    """The ``fast`` (`_fast_step.FlatStep` on CPU) and ``fast1`` (`_fast_step.FastStep`) loops:
    the same losses as `_mlp_loss`, by hand."""
    from ._fast_step import HeadLoss, fit_epochs

    losses: dict[str, HeadLoss] = {}
    for name in net.head_names:
        if name == "point":
            losses[name] = HeadLoss(name, yt[name], mask_t)
        elif name == "force" and not probe:
            losses[name] = HeadLoss(name, yt[name], fmask_t, weight=opts.force_weight)
        elif name in ("classes", "contact"):
            losses[name] = HeadLoss(name, yt[name])

    def on_epoch(loss: float) -> None:
        bar.update(1)
        bar.set_postfix(loss=f"{loss:.4f}")

    import torch

    if opts.loop == "fast1":  # the previous step: its torch threads as asked
        step, helper = "plain", False
    else:  # one torch thread; a second CPU thread as the step's helper thread
        step, helper = "flat", (opts.threads or torch.get_num_threads()) >= 2
        torch.set_num_threads(1)  # `_deterministic` restores the caller's
    return fit_epochs(
        net,
        xt,
        losses,
        epochs=opts.epochs,
        batch=opts.batch_size,
        lr=opts.lr,
        weight_decay=opts.weight_decay,
        seed=opts.seed,
        batches=_batches_slice,
        gen=gen,
        on_epoch=on_epoch,
        step=step,
        helper=helper,
    )


def _batches_slice(n: int, batch: int, gen: Any, device: Any) -> Iterator[Any]:
    import torch

    perm = torch.randperm(n, generator=gen).to(device)
    for s in range(0, n, batch):
        yield perm[s : s + batch]


def _batches_dataloader(n: int, batch: int, gen: Any, device: Any) -> Iterator[Any]:
    import torch
    from torch.utils.data import DataLoader, TensorDataset

    loader = DataLoader(
        TensorDataset(torch.arange(n)), batch_size=batch, shuffle=True, generator=gen
    )
    for (idx,) in loader:
        yield idx.to(device)
