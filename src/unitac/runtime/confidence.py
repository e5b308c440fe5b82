"""How far off a touch sensor is, measured on held-out touches: the bundle's ``calibration``.

A behaviour needs the *region* of a touch, and how sure the sensor is of it. The point estimate
alone does not say; its error distribution does. `measure_calibration` streams held-out
recordings (touches the bundle never trained on) through the live `TouchSensor`, exactly as a
robot would, and keeps pairs (estimated point, true point) of the frames a dispatcher decides
on: at least ``skip_s`` (the map's ``confirm_s``) after the *sensor's* onset of a press, up to
its release, a few per press. They are stored in the bundle (config
``calibration`` + tensors ``calibration.p_est`` / ``calibration.p_true``, (M, 3) [m], base
frame). The region map is not involved: the same calibration serves any region map, which turns
it into region probabilities at run time (`unitac.behaviors.confidence.RegionConfidence`).

Why pairs and not one error radius: the errors are neither isotropic nor the same everywhere
(Spot's front-side touches are pulled towards the middle of the side), so the local residuals
around an estimate say where the true touch likely was.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BundleError, ConfigError
from ..types import FloatArray, JointFrame

if TYPE_CHECKING:
    from ..models.bundle import Bundle
    from ..models.frames import LabeledFrames
    from ..robots.model import RobotModel

CALIBRATION_KIND = "residuals"
CALIBRATION_VERSION = 1
#: config key and tensor names of the calibration in a bundle
CALIBRATION_KEY = "calibration"
T_EST = "calibration.p_est"
T_TRUE = "calibration.p_true"
T_Q = "calibration.q"
#: which recordings `calibrate_bundle` measures on
SELECTS = ("held-out", "all")
#: `auto_k`: neighbours per estimate = K_PER_ROOT * sqrt(pairs), at least K_MIN
K_PER_ROOT = 1.25
K_MIN = 16
#: per-pair certainty of the estimate (`Calibration.certainty`) and its kind
T_CERTAINTY = "calibration.certainty"
CERTAINTY_KIND = "log_posterior_spread"
#: the refiner's posterior spread [m] is read clipped to [SPREAD_MIN_M, SPREAD_MAX_M]; a frame
#: without a posterior (the torque below the refiner's SNR, no candidate in its radius) reads
#: as SPREAD_MAX_M: the least certain
SPREAD_MIN_M = 0.002
SPREAD_MAX_M = 0.2


def certainty_of(posterior: Any) -> float:
    """How certain one frame's estimate is, from the refiner's posterior of that frame
    (`unitac.models.refine.Posterior`: candidates ``p_base`` (M, 3) [m] and ``weights(T)``):
    log of its spread sqrt(sum_i w_i |p_i - mean|^2) [m] at T = 1, clipped to [SPREAD_MIN_M,
    SPREAD_MAX_M]; None (no posterior: the torque too small to refine, or no candidate) ->
    log SPREAD_MAX_M. Smaller: more certain. Unitless (log of metres)."""
    if posterior is None:
        return float(np.log(SPREAD_MAX_M))
    w = np.asarray(posterior.weights(1.0), dtype=np.float64)
    pts = np.asarray(posterior.p_base, dtype=np.float64)
    if w.size == 0:
        return float(np.log(SPREAD_MAX_M))
    mean = w @ pts
    spread = float(np.sqrt(w @ np.sum((pts - mean) ** 2, axis=1)))
    return float(np.log(np.clip(spread, SPREAD_MIN_M, SPREAD_MAX_M)))


def auto_k(pairs: int) -> int:
    """Neighbours per estimate for a calibration of `pairs` held-out pairs: k grows as the
    square root of the pairs (the usual k-nearest-neighbour rate: each neighbourhood holds more
    presses *and* covers less of the surface as the calibration grows). 48 for the ~1450 pairs
    of 16 whole-surface touches per configuration, ~100 for the ~6800 of 96: measured on FR3's
    held-out instance-1 presses, a fixed k = 48 with 96 touches or k = 96 with 16 gained
    nothing, k ~ 1.25 sqrt(pairs) with 96 did (docs/behaviors.md, "session 13")."""
    if pairs < 1:
        raise ConfigError(f"pairs={pairs} must be >= 1", field="calibration.k")
    return max(K_MIN, round(K_PER_ROOT * float(np.sqrt(pairs))))


@dataclass(frozen=True)
class Calibration:
    """Held-out (estimated, true) contact points of one sensor.

    p_est, p_true: (M, 3) [m], robot base frame; episode: (M,) recording index of each pair
    (pairs of one recording are alike: neighbour searches count recordings, not frames);
    k: neighbours used per estimate at run time; source: where the pairs came from;
    q: (M, n) joint positions of each pair [rad] (None: unknown; then neighbours are searched
    in the base frame only).
    certainty: (M,) how certain each pair's estimate was (`certainty_of`: log of the refiner's
    posterior spread) or None (unknown: older calibrations, bundles that do not refine);
    certainty_scale: [m per unit of certainty] how far apart two estimates of different
    certainty count when the neighbours are chosen (`unitac.behaviors.confidence`): the
    neighbours are the k nearest in (point [m], certainty_scale * certainty); 0: by the point
    alone, as calibrations without certainty.
    """

    p_est: FloatArray
    p_true: FloatArray
    episode: NDArray[np.int64]
    k: int = 48
    source: str = ""
    q: FloatArray | None = None
    certainty: FloatArray | None = None
    certainty_scale: float = 0.0

    def __post_init__(self) -> None:
        m = self.p_est.shape[0]
        if self.p_est.shape != (m, 3) or self.p_true.shape != (m, 3) or m == 0:
            raise ConfigError(
                f"calibration needs (M, 3) p_est and p_true with M > 0, got "
                f"{self.p_est.shape} and {self.p_true.shape}",
                field="calibration",
            )
        if self.episode.shape != (m,):
            raise ConfigError("calibration episode must be (M,)", field="calibration")
        if self.q is not None and (self.q.ndim != 2 or self.q.shape[0] != m):
            raise ConfigError("calibration q must be (M, n)", field="calibration")
        if self.k < 1:
            raise ConfigError(f"calibration k={self.k} must be >= 1", field="calibration.k")
        if self.certainty is not None and (
            self.certainty.shape != (m,) or not np.all(np.isfinite(self.certainty))
        ):
            raise ConfigError("calibration certainty must be (M,) finite", field="calibration")
        if not (self.certainty_scale >= 0.0 and np.isfinite(self.certainty_scale)):
            raise ConfigError(
                f"calibration certainty_scale={self.certainty_scale} must be >= 0",
                field="calibration.certainty_scale",
            )
        if self.certainty_scale > 0.0 and self.certainty is None:
            raise ConfigError(
                "calibration certainty_scale > 0 needs a per-pair certainty",
                field="calibration.certainty_scale",
            )

    @property
    def uses_certainty(self) -> bool:
        """Whether neighbours are chosen by certainty too (a certainty and a scale > 0)."""
        return self.certainty is not None and self.certainty_scale > 0.0

    @property
    def residuals(self) -> FloatArray:
        """True minus estimated point, (M, 3) [m]."""
        out: FloatArray = self.p_true - self.p_est
        return out

    @property
    def errors_m(self) -> FloatArray:
        """|true - estimated|, (M,) [m]."""
        out: FloatArray = np.linalg.norm(self.residuals, axis=1)
        return out

    def merged(self, other: Calibration) -> Calibration:
        """Both sets of pairs (postures, certainties kept only if both have them); k, the
        certainty scale and source joined."""
        q = (
            np.concatenate([self.q, other.q])
            if self.q is not None and other.q is not None
            else None
        )
        cert = (
            np.concatenate([self.certainty, other.certainty])
            if self.certainty is not None and other.certainty is not None
            else None
        )
        return Calibration(
            np.concatenate([self.p_est, other.p_est]),
            np.concatenate([self.p_true, other.p_true]),
            # the other's recordings are other recordings: their indices follow these
            np.concatenate(
                [
                    self.episode,
                    other.episode + (int(self.episode.max()) + 1 if self.episode.size else 0),
                ]
            ),
            k=self.k,
            source=f"{self.source}; {other.source}",
            q=q,
            certainty=cert,
            certainty_scale=self.certainty_scale if cert is not None else 0.0,
        )

    @staticmethod
    def exact() -> Calibration:
        """A sensor without error (the simulator's ground truth): one zero residual."""
        z = np.zeros((1, 3))
        return Calibration(z, z.copy(), np.zeros(1, dtype=np.int64), k=1, source="exact")

    # -- in a bundle ------------------------------------------------------------------------
    @staticmethod
    def from_bundle(bundle: Bundle) -> Calibration | None:
        """The bundle's calibration, or None when it has none."""
        cfg = bundle.config.get(CALIBRATION_KEY)
        if cfg is None:
            return None
        if not isinstance(cfg, dict) or cfg.get("kind") != CALIBRATION_KIND:
            raise BundleError(
                f"config 'calibration' must be an object with kind {CALIBRATION_KIND!r}, "
                f"got {cfg!r:.80}"
            )
        if cfg.get("version") != CALIBRATION_VERSION:
            raise BundleError(
                f"calibration version {cfg.get('version')!r} not supported "
                f"(valid: {CALIBRATION_VERSION})"
            )
        p_est = np.asarray(bundle.tensor(T_EST), dtype=np.float64)
        p_true = np.asarray(bundle.tensor(T_TRUE), dtype=np.float64)
        ep = np.asarray(bundle.tensor("calibration.episode"), dtype=np.int64)
        q = np.asarray(bundle.tensors[T_Q], dtype=np.float64) if T_Q in bundle.tensors else None
        cert = None
        if T_CERTAINTY in bundle.tensors:
            if cfg.get("certainty") != CERTAINTY_KIND:
                raise BundleError(
                    f"config 'calibration.certainty' must be {CERTAINTY_KIND!r} with tensor "
                    f"{T_CERTAINTY}, got {cfg.get('certainty')!r:.80}"
                )
            cert = np.asarray(bundle.tensors[T_CERTAINTY], dtype=np.float64)
        scale = cfg.get("certainty_scale", 0.0)
        if not isinstance(scale, int | float) or isinstance(scale, bool):
            raise BundleError(
                f"config 'calibration.certainty_scale' must be a number >= 0, got {scale!r:.40}"
            )
        try:
            return Calibration(
                p_est,
                p_true,
                ep,
                k=int(cfg.get("k", 48)),
                source=str(cfg["source"]),
                q=q,
                certainty=cert,
                certainty_scale=float(scale),
            )
        except ConfigError as e:
            raise BundleError(f"bundle calibration: {e}") from None

    def store(self, bundle: Bundle, *, report: dict[str, Any] | None = None) -> None:
        """Write this calibration into `bundle` (config + tensors; saved with the bundle)."""
        bundle.config[CALIBRATION_KEY] = {
            "kind": CALIBRATION_KIND,
            "version": CALIBRATION_VERSION,
            "k": self.k,
            "pairs": int(self.p_est.shape[0]),
            "recordings": int(np.unique(self.episode).size),
            "median_error_m": round(float(np.median(self.errors_m)), 4),
            "source": self.source,
            **({"report": report} if report else {}),
        }
        bundle.tensors.pop(T_CERTAINTY, None)
        if self.certainty is not None:
            bundle.config[CALIBRATION_KEY]["certainty"] = CERTAINTY_KIND
            bundle.config[CALIBRATION_KEY]["certainty_scale"] = float(self.certainty_scale)
            bundle.tensors[T_CERTAINTY] = self.certainty.astype(np.float32)
        bundle.tensors[T_EST] = self.p_est.astype(np.float32)
        bundle.tensors[T_TRUE] = self.p_true.astype(np.float32)
        bundle.tensors["calibration.episode"] = self.episode.astype(np.int64)
        if self.q is not None:
            bundle.tensors[T_Q] = self.q.astype(np.float32)


@dataclass(frozen=True)
class HeldOutPairs:
    """What `stream_pairs` keeps: p_est, p_true (M, 3) [m] base frame; q (M, n) [rad];
    episode (M,); label (M,) the episode target's region label ("" when unknown); age (M,)
    time since the sensor's onset of the press [s] (in order within a recording); contact
    (M,): the sensor's contact probability; force_n (M,): |estimated force| [N] (NaN where the
    sensor gives none). contact and force_n are None where unknown. posterior: per pair the
    refiner's `unitac.models.refine.Posterior` of that frame (None where it gave none), when
    asked for (`stream_pairs(posterior=True)`), else None. row: (M,) each pair's row in the
    streamed frames (None: unknown)."""

    p_est: FloatArray
    p_true: FloatArray
    q: FloatArray
    episode: NDArray[np.int64]
    label: NDArray[np.str_]
    age: FloatArray
    contact: FloatArray | None = None
    force_n: FloatArray | None = None
    posterior: tuple[Any, ...] | None = None
    row: NDArray[np.int64] | None = None


def stream_pairs(
    bundle: Bundle,
    frames: LabeledFrames,
    *,
    robot: RobotModel | None = None,
    skip_s: float = 0.25,
    per_recording: int = 6,
    release_drop: float = 0.25,
    defer_refine: bool = True,
    posterior: bool = False,
    whole: bool = False,
) -> HeldOutPairs:
    """Stream every recording of `frames` with a touch through the bundle's live sensor and
    keep (estimate, truth) pairs of the frames the dispatcher decides on.

    Each recording is played from its start with the tare of its posture (the mean of the
    posture's no-contact recording, `rest_torques`), the sensor reset in between. The press
    starts where the *sensor* first reports contact (probability >= 0.5, as its touch event
    does), not where the truth does: the dispatcher times its decision from there. Kept:
    frames at least `skip_s` [s] after that onset (the map's ``confirm_s``: nothing is decided
    earlier) that are in contact and that the sensor reports in contact, until the release
    (the contact probability `release_drop` below the press's peak, where the dispatcher
    stops deciding, `unitac.behaviors.dispatch`), at most `per_recording` of them, evenly
    spread over that span: one press weighs the same however long it lasts.

    defer_refine: where the bundle refines its estimate with the robot model, refine only the
    frames kept, after the stream (`_DeferredRefinement`: the same pairs, ~20x less
    refinement); False refines every contact frame as it streams (the reference).
    posterior: also keep each pair's refiner posterior (`HeldOutPairs.posterior`; the
    bundle must refine); whole: with it, each posterior also carries the frame's lazy
    posterior over every candidate (`unitac.models.refine.WholePosterior`).
    """
    from ..models.frames import rest_torques
    from .estimator import TouchSensor

    if per_recording < 1:
        raise ConfigError(f"per_recording={per_recording} must be >= 1", field="per_recording")
    tare = rest_torques(frames)
    sensor = TouchSensor.from_bundle(bundle, robot=robot, tare=tare[0], tare_steady=None)
    if posterior:
        if sensor.refiner is None:
            raise ConfigError(
                "posterior=True needs a bundle that refines (config 'refine')", field="posterior"
            )
        sensor.refiner.posterior = True
        sensor.refiner.whole = whole
    deferred = _DeferredRefinement.install(sensor) if defer_refine else None
    rows_kept: list[int] = []
    est_all: list[FloatArray] = []
    age_all: list[float] = []
    feat_all: list[tuple[float, float]] = []
    post_all: list[Any] = []
    t_off = 0.0
    for ep in np.unique(frames.episode[frames.contact]):
        rows = np.flatnonzero(frames.episode == ep)
        sensor.reset()
        sensor.set_tare(tare[rows[0]])
        keep = _decision_frames(sensor, frames, rows, t_off, skip_s, release_drop, deferred)
        t_off += float(frames.t[rows[-1]]) + 1.0
        if not keep:
            continue
        pick = np.unique(np.linspace(0, len(keep) - 1, min(per_recording, len(keep))).round())
        for j in pick.astype(int):
            row, est, age, feat, inputs = keep[j]
            post = inputs[-1] if deferred is None and inputs is not None else None
            if deferred is not None and inputs is not None:
                est, feat, post = deferred.apply_posterior(inputs, est, feat)
            post_all.append(post)
            rows_kept.append(row)
            est_all.append(est)
            age_all.append(age)
            feat_all.append(feat)
    if not est_all:
        raise ConfigError(
            "no held-out frame in contact that the sensor detected: cannot calibrate "
            "(give recordings with touches the bundle did not train on)",
            field="calibration",
        )
    r = np.array(rows_kept, dtype=np.int64)
    feat = np.array(feat_all, dtype=np.float64).reshape(-1, 2)
    return HeldOutPairs(
        np.array(est_all),
        frames.p_base[r].copy(),
        frames.q[r].copy(),
        frames.episode[r].astype(np.int64),
        frames.region[r].astype(str),
        np.array(age_all),
        contact=feat[:, 0].copy(),
        force_n=feat[:, 1].copy(),
        posterior=tuple(post_all) if posterior else None,
        row=r.copy(),
    )


def _decision_frames(
    sensor: Any,
    frames: LabeledFrames,
    rows: NDArray[np.int64],
    t_off: float,
    skip_s: float,
    release_drop: float,
    deferred: _DeferredRefinement | None = None,
) -> list[tuple[int, FloatArray, float, tuple[float, float], Any]]:
    """(row, estimate (3,) [m], age [s], (contact probability, |force| [N] or NaN), the
    frame's deferred refinement inputs (`_RefineInputs`), or, refining while streaming,
    (the sensor's posterior of the frame,)) of one recording's frames that a dispatcher
    would decide on (see `stream_pairs`); `sensor` is reset and tared for this recording."""
    onset: float | None = None
    peak = 0.0
    # the sensor's refiner posterior of a frame (a sensor without one: none)
    posterior_of = getattr(sensor, "posterior", lambda p: None)
    keep: list[tuple[int, FloatArray, float, tuple[float, float], Any]] = []
    for i in rows:
        t = float(frames.t[i]) + t_off
        if deferred is not None:
            deferred.inputs = None
        est = sensor.update(JointFrame(t, frames.q[i], frames.tau[i]))
        if est is None:
            continue
        c = float(est.in_contact)
        if onset is None:
            if c < 0.5:
                continue
            onset = t
        peak = max(peak, c)
        if c < peak - release_drop:
            break  # released: the dispatcher decides this press no more
        if frames.contact[i] and c >= 0.5 and t - onset >= skip_s:
            f_n = float("nan") if est.force is None else float(np.linalg.norm(est.force))
            p = np.asarray(est.p_contact, dtype=np.float64)
            inputs: Any = deferred.inputs if deferred is not None else (posterior_of(p),)
            keep.append((int(i), p, t - onset, (c, f_n), inputs))
    return keep


#: one contact frame's refinement inputs: q, the press torque, the tare, the tare's posture,
#: the network's point, the frame's torque, the network's force
#: (`unitac.models.refine.LiveRefiner.step`)
_RefineInputs = tuple[
    FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray | None, FloatArray | None
]


@dataclass(frozen=True)
class _Unrefined:
    """What a refiner's step returns where it keeps the network's estimate (index -1)."""

    index: NDArray[np.int64]


_UNREFINED = _Unrefined(np.array([-1], dtype=np.int64))


class _DeferredRefinement:
    """Stands in for a sensor's refiner while held-out recordings are streamed: each contact
    frame's refinement inputs are kept (`inputs`, copies: the sensor's buffers change every
    frame) and the estimate left as the network's; `apply` refines a kept frame afterwards
    with the real refiner. The refinement is a per-frame post-process: the contact
    probability, the press state and the filter all come from the network, so nothing the
    sensor does next depends on it, and the pairs are those of refining while streaming (up
    to the refiner's posture cache, `cache_tol`), for the <= `per_recording` frames kept
    instead of every contact frame."""

    def __init__(self, live: Any) -> None:
        self.live = live
        self.refiner = live.refiner
        self.inputs: _RefineInputs | None = None

    @staticmethod
    def install(sensor: Any) -> _DeferredRefinement | None:
        """Put a deferral in place of `sensor`'s refiner (None: the sensor refines nothing)."""
        live = sensor.refiner
        if live is None:
            return None
        deferred = _DeferredRefinement(live)
        sensor.set_refiner(deferred)
        return deferred

    def step(
        self,
        q: FloatArray,
        tau_in: FloatArray,
        tare: FloatArray,
        q_rest: FloatArray,
        p_learned: FloatArray,
        *,
        tau_frame: FloatArray | None = None,
        force_prior: FloatArray | None = None,
    ) -> _Unrefined:
        """Keep this frame's inputs; the estimate stays the network's."""
        frame = None if tau_frame is None else np.array(tau_frame, dtype=np.float64)
        prior = None if force_prior is None else np.array(force_prior, dtype=np.float64)
        self.inputs = (
            np.array(q, dtype=np.float64),
            np.array(tau_in, dtype=np.float64),
            np.array(tare, dtype=np.float64),
            np.array(q_rest, dtype=np.float64),
            np.array(p_learned, dtype=np.float64),
            frame,
            prior,
        )
        return _UNREFINED

    def apply(
        self, inputs: _RefineInputs, est: FloatArray, feat: tuple[float, float]
    ) -> tuple[FloatArray, tuple[float, float]]:
        """A kept frame's estimate (3,) [m] and (contact probability, |force| [N]) as the
        sensor refining it would have given them."""
        est, feat, _ = self.apply_posterior(inputs, est, feat)
        return est, feat

    def apply_posterior(
        self, inputs: _RefineInputs, est: FloatArray, feat: tuple[float, float]
    ) -> tuple[FloatArray, tuple[float, float], Any]:
        """`apply`, and the refiner's `Posterior` of the frame (None: none, or not asked for:
        the live refiner's ``posterior``)."""
        q, tau_in, tare, q_rest, p_learned, frame, prior = inputs
        out = self.live.step(q, tau_in, tare, q_rest, p_learned, tau_frame=frame, force_prior=prior)
        post = getattr(out, "posterior", None)
        post = None if post is None else post[0]
        if int(out.index[0]) < 0:
            return est, feat, post
        f_n = feat[1]
        if self.refiner.config.force:
            f_n = float(np.linalg.norm(out.force[0]))
        return np.array(out.p_base[0], dtype=np.float64), (feat[0], f_n), post


def measure_calibration(
    bundle: Bundle,
    frames: LabeledFrames,
    *,
    robot: RobotModel | None = None,
    skip_s: float = 0.25,
    per_recording: int = 6,
    k: int | None = None,
    source: str = "",
) -> Calibration:
    """The bundle's `Calibration` from held-out recordings (`stream_pairs`); k None: `auto_k`.
    Where the bundle refines, each pair also keeps its `certainty_of` (the refiner's posterior
    of the frame), at scale 0: stored, but the neighbours are chosen as before until a scale is
    fitted (`unitac.behaviors.physics_confidence.fit_certainty_scale`)."""
    refines = bundle.config.get("refine") is not None
    pairs = stream_pairs(
        bundle,
        frames,
        robot=robot,
        skip_s=skip_s,
        per_recording=per_recording,
        posterior=refines,
    )
    kk = auto_k(pairs.p_est.shape[0]) if k is None else k
    cert = None
    if pairs.posterior is not None:
        cert = np.array([certainty_of(p) for p in pairs.posterior], dtype=np.float64)
    return Calibration(
        pairs.p_est, pairs.p_true, pairs.episode, k=kk, source=source, q=pairs.q, certainty=cert
    )


def calibrate_bundle(
    bundle_dir: str | Path,
    data: Sequence[str | Path],
    *,
    out: str | Path | None = None,
    select: str = "held-out",
    k: int | None = None,
    extra: Calibration | None = None,
    calib_only: Sequence[str | Path] = (),
) -> tuple[Path, Calibration]:
    """Measure a bundle's calibration on recordings and save the bundle with it.

    data: dataset folders; select: ``held-out`` keeps what the demo's bundle never trains on
    (instance 0's ``point`` recordings, touches at non-marker points; other instances are left
    for measuring), ``all`` keeps every recording (give only recordings the bundle did not
    train on). out: where to write the calibrated bundle (default: in place; the original
    bundle folder is then rewritten atomically). extra: more held-out pairs to store with them
    (e.g. a cross-validation sibling's errors on held-out configurations). calib_only:
    dataset folders of calibration-only touches, every recording kept whatever `select` says
    (the demo's ``data_instance0_calib``: random points of the whole surface, never trained
    on). k: neighbours per estimate (None: `auto_k` of all the pairs stored)."""
    from ..models.bundle import Bundle
    from ..models.frames import load_training_data

    if select not in SELECTS:
        raise ConfigError(f"select={select!r}; valid: {', '.join(SELECTS)}", field="select")
    b = Bundle.load(bundle_dir)
    td = load_training_data(list(data))
    fr = td.frames
    if select == "held-out":
        keep = (fr.instance == 0) & ((fr.kind == "point") | (fr.kind == "no_contact"))
        fr = fr.subset(np.flatnonzero(keep))
    src = f"{select} recordings of {', '.join(str(d) for d in data)}"
    cal = measure_calibration(b, fr, k=k, source=src)
    if calib_only:
        whole = load_training_data(list(calib_only)).frames
        src_w = f"all recordings of {', '.join(str(d) for d in calib_only)}"
        cal = cal.merged(measure_calibration(b, whole, k=k, source=src_w))
    if extra is not None:
        cal = cal.merged(extra)
    cal = replace(cal, k=auto_k(cal.p_est.shape[0]) if k is None else k)
    cal.store(b)
    dest = Path(out) if out is not None else Path(bundle_dir)
    if dest.exists() and not (dest / "config.json").is_file():
        raise ConfigError(
            f"{dest} exists and is not a bundle folder: not overwriting it", field="out"
        )
    return b.save(dest), cal
