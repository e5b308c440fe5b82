"""Model-based refinement of a learned contact estimate for a robot standing on its feet.

The fixed-base refinement (`unitac.models.refine`) fits −J_pᵀ f over a chain fixed to the
ground. A standing robot's touch is carried by the feet, and how they share it depends on the
stance; what its joints give exactly (quasi-static) is, per frame, the measurement

    z = [the legs' touch wrench (6: force, moment about the body origin; per leg
         pinv(J_kᵀ) Δτ_k, the weight's tilt from the feet plane taken out,
         `unitac.models.leg_wrench.wrench_map` at the tare posture);
         the torques of the joints off the legs (an arm's)]

of the tared torque Δτ = τ − τ_rest (the press torque the network sees; no gravity term) and
the posture change. A force f at candidate point p predicts z = [f; p × f; 0] + M (−J_pᵀ f)
(J_p with the base held: zero on the body, the arm's chain on the arm or gripper, the touched
leg's own chain on a leg; M the same map of a torque change), whatever the feet's share. Per
candidate and friction-cone edge that is one column of a (`CandidateGeometry`), so the cone
NNLS, the prior on the distance to the learned estimate and the fallbacks are the fixed-base
refiner's (`select`). The whitening is each component's rest noise plus its model error per
newton at a typical force (`fit_scale`, from the training frames: the legs'
horizontal force is ~0.3 off per newton, the yaw moment, which the feet's friction carries,
~0.1 m). The fits are prepared once per tare posture (a live stream has one).

The kind ``statics`` measures the same z with the legs' second-order statics
(`leg_wrench.StandingStatics`: the feet's forces at the deflected posture, their lever, the
limbs' gravity and the tilt, the feet sinking into the floor), linearised around the tare
(q_rest and τ_rest: it needs the rest torques); exact on settled pushes, it did not win on the
demo's recordings (the feet's friction carries the yaw moment while a touch moves), so
``wrench`` is still the default (docs/results.md, issue 11, session 14).

The kind ``dynamics`` (session 16) adds the whole body's rate of momentum to the statics: the
touch is f = m a_c − Σ f_k − W while the body still moves. Its input is the press's mean
posture and mean acceleration since the onset from the joints alone (`press_motion`: the base's
pose from the planted feet, one causal derivative, Δv / Δt), for the press torque that is a
mean since the onset too; `Bundle.predict` and the live sensor do not pass it yet, so bundles
cannot carry it (`BUNDLE_KINDS`).

The alternative kind ``stance`` predicts every joint torque through the stance response of
`unitac.models.augment` (needs Kp): on the demo's Spot data it lost (its foot sharing is ~0.25
off), so ``wrench`` is what bundles use (docs/results.md, issue 11).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError, UnknownNameError
from ..robots.model import RobotModel
from ..types import FloatArray
from .augment import _feet_on_ground, stance_response
from .frames import LabeledFrames
from .leg_wrench import StandingStatics, find_feet, wrench_map
from .model_based import CandidateFits, CandidateGeometry, CandidateSet, PreparedCones, cone_edges
from .refine import (
    Posterior,
    RefineConfig,
    Refined,
    WholePosterior,
    posteriors,
    report_points,
    reports,
    select_cost,
    with_whole,
)

#: the refinement's defaults for a floating base: prior 10 cm and model error 0.05 written
#: before any measurement (Spot's learned estimate is ~12 cm off, FR3's ~7; the model error at
#: a typical force is in the whitening, `fit_scale`, γ only lets it grow with
#: the force); radius 30 cm (over 20) and the network's force (the physics' is worse) chosen
#: on held-out touches outside the demo's splits (instance 0's calibration touches,
#: `benchmarks/refine_floating_compare.py --splits whole`; docs/results.md, issue 11)
FLOATING_DEFAULT = RefineConfig(radius_m=0.3, prior_m=0.1, model_error=0.05, force=False)

#: the spread gates of the bundles `unitac train` writes for a floating base (session 19 H2):
#: the point is refined where the physics' own posterior spread in the radius is at most
#: `POINT_SPREAD_M` (`RefineConfig.max_spread_m`; 15 cm: Spot's held-out L2 configuration
#: 10.31 -> 9.80, instance 9.84 -> 9.71, points 14.76 -> 14.59 cm), while the physics
#: confidence reads the posterior only where it is at most `CONFIDENCE_SPREAD_M` (10 cm, the
#: gate before: the wider one read there acted wrongly on 1-6 more of 246 tuning touches;
#: this pair acted as before). Bundles without the keys keep 10 cm for both
#: (docs/results.md, "Session 19 (H2)")
POINT_SPREAD_M = 0.15
CONFIDENCE_SPREAD_M = 0.1

#: a frame falls back when a candidate outside the radius of the learned estimate explains
#: its torques better than every candidate inside, by more than this (the physics term of
#: `unitac.models.refine.select_cost`, r² / (1 + γ²‖τ‖²); 0: never checked). The window
#: follows the network's estimate; when that is far off, the window can hold only candidates
#: that cannot give the measured torques (a gripper touch whose estimate drifted towards the
#: body: the forearm's points load no wrist joint), and its posterior, normalised over the
#: window, is then sure of the wrong link. 4 is a posterior ratio of e^-4 at the temperature
#: 0.5 that Spot's physics confidence fits. Measured on Spot's tuning scenes (docs/results.md,
#: session 16 H3): such frames' windows fit 6-12 worse than the gripper outside; 4 and 6 give
#: main's bundle the same outcome on all 246 touches, 4 removes one more wrong action of the
#: subspace bundle than 6
OUTSIDE_MARGIN = 4.0

#: what the refiner's spread gate (`RefineConfig.max_spread_m`) reads: ``physics`` the
#: physics' own posterior over the candidates in the radius (`select_cost`'s spread; what
#: bundles without the key get); ``posterior`` the posterior with the learned estimate's prior,
#: the one the physics confidence reads (`posterior_spread`)
SPREADS: tuple[str, ...] = ("physics", "posterior")

#: the cell size [m] frames are grouped by (their learned estimates) before they are fitted
#: in chunks
VOXEL_M = 0.1

#: how many tare postures a `FloatingRefiner` keeps prepared (a dataset has one per
#: configuration and instance, a live stream one)
MAX_POSTURES = 64


#: measurement models: ``statics`` (the legs' wrench + the torques off the legs, linearised
#: around the tare with its second-order statics, `leg_wrench.StandingStatics`; needs the rest
#: torques), ``wrench`` (the same, first order at the tare posture, `leg_wrench.wrench_map`:
#: session 13's bundles), ``stance`` (every joint torque through the stance response),
#: ``dynamics`` (``statics`` + the whole body's rate of momentum, linear in the press's mean
#: acceleration since its onset from the joints alone, `press_motion`; session 16)
KINDS: tuple[str, ...] = ("statics", "wrench", "stance", "dynamics")

#: the kinds measured with `leg_wrench.StandingStatics` (they need the rest torques)
STATICS_KINDS = ("statics", "dynamics")

#: the kinds a bundle may carry: ``dynamics`` needs each frame's press motion
#: (`press_motion`), which neither `Bundle.predict` nor the live sensor passes yet
BUNDLE_KINDS = ("statics", "wrench", "stance")

#: the kind `fit_floating` writes. ``statics`` is the exact quasi-static measurement (on
#: settled simulated pushes its model error per newton is a quarter to a tenth of the
#: first-order map's) but on the demo's Spot recordings, whose touches are never still, the
#: refinement with it did not win (docs/results.md, issue 11, session 14): ``wrench`` stays
DEFAULT_KIND = "wrench"


#: `FloatingRefiner._refine_rows`' result for B frames: point (B, 3) [m], force (B, 3) [N]
#: (NaN: unused), used (B,), candidate index (B,) (-1: fell back), spread (B,) [m],
#: posteriors, the reported point (B, 3) [m] (`unitac.models.refine.report_points`)
_Rows = tuple[
    FloatArray,
    FloatArray,
    NDArray[np.bool_],
    NDArray[np.int64],
    FloatArray,
    tuple[Posterior | None, ...],
    FloatArray,
]


#: the gates of `FloatingRefiner.refine`, in the order `Gates.reason` names the first failed
GATES: tuple[str, ...] = ("snr", "no_candidate", "spread", "max_fit", "outside", "body")


@dataclass(frozen=True)
class Gates:
    """Per frame (N,), why `FloatingRefiner.refine` used the physics or fell back: snr
    ‖z / noise‖ (the `RefineConfig.min_snr` gate); inside: candidates within the radius of
    the learned estimate (0: no candidate); spread [m]: the physics' own posterior spread over
    them (the `max_spread_m` gate; NaN: none inside); spread_post [m]: the spread of the
    posterior with the learned estimate's prior (`Posterior`, what the physics confidence
    reads, at T 1); fit: the chosen candidate's physics term r²/(1 + γ²‖τ‖²) (the `max_fit`
    gate); outside: a candidate outside the radius fits better by more than the outside
    margin; body: the chosen candidate is on the body and the refiner keeps the network's
    point there; used: `refine` chose the point. min_snr, max_spread_m, max_fit: the gates'
    values; spread_of: which spread the refiner gates (`SPREADS`)."""

    snr: FloatArray
    inside: NDArray[np.int64]
    spread: FloatArray
    spread_post: FloatArray
    fit: FloatArray
    outside: NDArray[np.bool_]
    body: NDArray[np.bool_]
    used: NDArray[np.bool_]
    min_snr: float
    max_spread_m: float
    max_fit: float
    spread_of: str = "physics"

    def failed(self) -> dict[str, NDArray[np.bool_]]:
        """Each gate of `GATES` -> the frames (N,) it alone would make fall back."""
        with np.errstate(invalid="ignore"):
            return {
                "snr": self.snr < self.min_snr,
                "no_candidate": self.inside == 0,
                "spread": (self.spread if self.spread_of == "physics" else self.spread_post)
                > self.max_spread_m,
                "max_fit": (self.max_fit > 0) & (self.fit > self.max_fit),
                "outside": self.outside,
                "body": self.body,
            }

    def reason(self) -> NDArray[np.str_]:
        """The first gate of `GATES` each frame fails (N,), ``used`` where none (the refiner
        evaluates them in this order)."""
        out = np.full(self.snr.shape[0], "used", dtype="<U12")
        for name, bad in reversed(list(self.failed().items())):
            out[bad] = name
        out[self.used] = "used"
        return out


def posterior_spread(cost: FloatArray, p_c: FloatArray) -> FloatArray:
    """The spread sqrt(Σ w_i ‖p_i − p̄‖²) [m] (B,) of the posterior w ∝ exp(−cost/2) over
    candidates of cost (B, M) (inf: outside the radius) at points p_c (B, M, 3) or (1, M, 3)
    [m]; NaN for a row with no finite cost. The refiner's `Posterior` at T 1, the learned
    estimate's prior included (`unitac.models.refine.select_cost`'s spread has the physics
    term alone)."""
    c0 = np.min(cost, axis=1, keepdims=True)
    fin = np.isfinite(c0[:, 0])
    wgt = np.exp(-0.5 * (cost - np.where(np.isfinite(c0), c0, 0.0)))
    wgt = np.where(np.isfinite(cost), wgt, 0.0)
    wgt /= np.maximum(wgt.sum(axis=1, keepdims=True), 1e-300)
    pc = np.broadcast_to(p_c, (cost.shape[0], *p_c.shape[1:]))
    mean = np.einsum("bm,bmx->bx", wgt, pc)
    var = np.einsum("bm,bm->b", wgt, np.sum((pc - mean[:, None]) ** 2, axis=2))
    out: FloatArray = np.where(fin, np.sqrt(var), np.nan)
    return out


def window_fits(fits: CandidateFits, config: RefineConfig) -> FloatArray:
    """The physics term of every fitted candidate of every frame, r² / (1 + γ²‖τ‖²) (B, M),
    dimensionless, as in `unitac.models.refine.select_cost` (without the radius and the
    learned estimate's prior)."""
    out: FloatArray = fits.res2 / (1.0 + config.model_error**2 * fits.norm2)[:, None]
    return out


@dataclass(frozen=True)
class _Posture:
    """At one tare posture: the prepared cone fits of every candidate (in measurement space)
    and the measurement maps z = L Δτ + B Δq (`FloatingRefiner.measure`)."""

    cones: PreparedCones
    lmap: FloatArray
    bmap: FloatArray


class FloatingRefiner:
    """Refine learned estimates of a standing robot's contacts with its quasi-static model.

    kind: the measurement (`KINDS`): ``statics``: z = [the legs' touch wrench (6; f [N], m
    [Nm] about the body origin); the torques of the joints off the legs less gravity [Nm]],
    z = L Δτ + B Δq linearised around the tare (q_rest, tau_rest) with the second-order
    statics (`leg_wrench.StandingStatics.maps`: geometric stiffness, lever, gravity, tilt),
    predicted for force f at p as [f; p × f; 0] + L (−J_pᵀ f) (J_p base held: zero for a body
    point, the arm's or a touched leg's chain otherwise); ``wrench``: the same, first order
    (L at the tare posture, B the weight's tilt only, `leg_wrench.wrench_map`; needs no rest
    torques); ``dynamics``: ``statics`` + D ā, ā (6 + n) the press's mean acceleration since
    its onset [a, α of the base; q̈] (`press_motion`, passed to `refine`/`measure`), D its
    linear map (`motion_map`: the rate of momentum, the legs' inertial torques); ``stance``:
    z = Δτ (n,), predicted by the
    stance response (`unitac.models.augment.stance_response`, needs kp (n,) [Nm/rad]).
    scale: the σ of each measurement (nz,) (noise and model error at a typical force,
    `fit_scale`): the whitening of the fit; calibration: (nz, nz) a linear correction of the
    measured z towards the model's (`fit_calibration`; None: none); noise: the rest noise of
    each (nz,) (None: scale): ‖z / noise‖ is the SNR that `RefineConfig.min_snr` gates.
    body: the physics may choose a point on the body (the base link); False: where it chooses
    the body the network's point is kept (the legs' wrench locates a body touch only coarsely;
    a chain's own torques, an arm's or a leg's, locate a touch on it well).
    candidates: surface samples; config: `RefineConfig` (default `FLOATING_DEFAULT`).
    outside_margin: a frame falls back where a candidate outside the radius of the learned
    estimate fits the torques better than every one inside by more than this
    (`OUTSIDE_MARGIN`; 0: never checked). spread: what the spread gate reads (`SPREADS`).
    confidence_spread_m: where set [m], a refined frame's `Posterior` is marked ``used`` (the
    physics confidence reads it) only where the physics' own spread is at most this, so the
    point may be refined on more frames (`RefineConfig.max_spread_m`) than the physics is
    read as a region probability (None: wherever the point is refined)."""

    def __init__(
        self,
        robot: RobotModel,
        candidates: CandidateSet,
        *,
        kind: str,
        scale: FloatArray,
        noise: FloatArray | None = None,
        kp: FloatArray | None = None,
        calibration: FloatArray | None = None,
        body: bool = True,
        config: RefineConfig | None = None,
        ground_stiffness: float | None = None,
        outside_margin: float = OUTSIDE_MARGIN,
        spread: str = "physics",
        confidence_spread_m: float | None = None,
    ) -> None:
        if not robot.floating_base:
            raise ConfigError(
                f"robot {robot.name!r} has a fixed base: use unitac.models.refine.Refiner",
                field="robot",
            )
        if kind not in KINDS:
            raise UnknownNameError("kind", kind, KINDS)
        if spread not in SPREADS:
            raise UnknownNameError("spread", spread, SPREADS)
        self.spread = spread
        if confidence_spread_m is not None and not confidence_spread_m > 0:
            raise ConfigError(
                f"must be > 0 [m] or None, got {confidence_spread_m}", field="confidence_spread_m"
            )
        self.confidence_spread_m = (
            None if confidence_spread_m is None else float(confidence_spread_m)
        )
        if len(candidates) == 0:
            raise ConfigError("need at least one candidate surface point", field="candidates")
        self.robot, self.kind, self.candidates = robot, kind, candidates
        self.config = FLOATING_DEFAULT if config is None else config
        self.feet = find_feet(robot)
        self.statics = (
            StandingStatics(robot, self.feet, ground_stiffness=ground_stiffness)
            if kind in STATICS_KINDS
            else None
        )
        self.legs = np.array(sorted({j for leg in self.feet.joints for j in leg}), np.int64)
        self.off_legs = np.setdiff1d(np.arange(robot.n), self.legs)
        nz = robot.n if kind == "stance" else 6 + self.off_legs.size
        sc = np.asarray(scale, dtype=np.float64).reshape(-1)
        if sc.shape != (nz,) or not np.all(sc > 0):
            raise ConfigError(f"scale must be ({nz},) positive, got {sc.shape}", field="scale")
        self.weights = 1.0 / sc
        nv = sc if noise is None else np.asarray(noise, dtype=np.float64).reshape(-1)
        if nv.shape != (nz,) or not np.all(nv > 0):
            raise ConfigError(f"noise must be ({nz},) positive, got {nv.shape}", field="noise")
        self.noise_weights = 1.0 / nv
        self.body = bool(body)
        if not outside_margin >= 0:
            raise ConfigError(f"must be >= 0, got {outside_margin}", field="outside_margin")
        self.outside_margin = float(outside_margin)
        on_body = [i for i, lk in enumerate(candidates.links) if lk == robot.base_link]
        self._on_body = np.isin(candidates.link_index, on_body)
        self.calibration = None
        if calibration is not None:
            cal = np.asarray(calibration, dtype=np.float64)
            if cal.shape != (nz, nz) or not np.all(np.isfinite(cal)):
                raise ConfigError(
                    f"calibration must be ({nz}, {nz}) finite, got {cal.shape}", field="calibration"
                )
            self.calibration = cal
        self.kp = None if kp is None else np.asarray(kp, dtype=np.float64).reshape(-1)
        if kind == "stance" and (self.kp is None or self.kp.shape != (robot.n,)):
            raise ConfigError(f"kind 'stance' needs kp ({robot.n},) [Nm/rad]", field="kp")
        k = self.config.n_edges
        self._edges = cone_edges(candidates.n_link, mu=self.config.mu, k=k)  # (M, K, 3) link
        self.subsets = [
            list(s) for r in range(1, k + 1) for s in itertools.combinations(range(k), r)
        ]
        self._data = mujoco.MjData(robot.model)
        self._postures: dict[bytes, _Posture] = {}
        self._maps: dict[bytes, tuple[FloatArray, FloatArray]] = {}
        self._motion_maps: dict[bytes, FloatArray] = {}

    def maps(
        self, q_rest: FloatArray, tau_rest: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """The measurement z = L Δτ + B Δq at the tare q_rest (n,) [rad], tau_rest (n,) [Nm]
        (the ``statics`` kind's B needs it): L, B (nz, n)."""
        n = self.robot.n
        if self.kind == "stance":
            return np.eye(n), np.zeros((n, n))
        if self.statics is not None:
            return self.statics.maps(np.asarray(q_rest, np.float64), self._tau_rest(tau_rest))
        lw, bw = wrench_map(self.robot, self.feet, np.asarray(q_rest, dtype=np.float64))
        sel = np.zeros((self.off_legs.size, n))
        sel[np.arange(self.off_legs.size), self.off_legs] = 1.0
        return np.vstack([lw, sel]), np.vstack([bw, np.zeros_like(sel)])

    def _tau_rest(self, tau_rest: FloatArray | None) -> FloatArray:
        if tau_rest is None:
            raise ConfigError(
                f"the {self.kind!r} measurement needs the rest torques tau_rest (n,) [Nm]",
                field="tau_rest",
            )
        out: FloatArray = np.asarray(tau_rest, dtype=np.float64)
        if out.shape != (self.robot.n,):
            raise ConfigError(
                f"tau_rest must be ({self.robot.n},) [Nm], got {out.shape}", field="tau_rest"
            )
        return out

    def motion_map(self, q_rest: FloatArray, tau_rest: FloatArray | None = None) -> FloatArray:
        """D (nz, 6 + n) at the tare (`leg_wrench.StandingStatics.motion_map`: z's part linear
        in the motion [a; α; q̈]), cached per tare; the ``dynamics`` kind only."""
        if self.kind != "dynamics" or self.statics is None:
            raise ConfigError(f"kind {self.kind!r} has no motion term", field="kind")
        key = self._key(q_rest, tau_rest)
        hit = self._motion_maps.get(key)
        if hit is None:
            if len(self._motion_maps) >= MAX_POSTURES:
                self._motion_maps.pop(next(iter(self._motion_maps)))
            hit = self.statics.motion_map(
                np.asarray(q_rest, dtype=np.float64), self._tau_rest(tau_rest)
            )
            self._motion_maps[key] = hit
        return hit

    def measure(
        self,
        dtau: FloatArray,
        dq: FloatArray,
        q_rest: FloatArray,
        tau_rest: FloatArray | None = None,
        motion: FloatArray | None = None,
    ) -> FloatArray:
        """z (N, nz) of tared torques dtau (N, n) [Nm] and posture changes dq = q − q_rest
        (N, n) [rad] at one tare q_rest (n,) [rad], tau_rest (n,) [Nm] (the ``statics`` and
        ``dynamics`` kinds need it); motion (N, 6 + n): the ``dynamics`` kind's accelerations
        [a; α; q̈] (`press_motion`; None: none); with a `calibration` C (nz, nz), C z."""
        lmap, bmap = self.cached_maps(q_rest, tau_rest)
        out: FloatArray = np.atleast_2d(dtau) @ lmap.T + np.atleast_2d(dq) @ bmap.T
        if motion is not None and self.kind == "dynamics":
            out = out + np.atleast_2d(motion) @ self.motion_map(q_rest, tau_rest).T
        if self.calibration is not None:
            out = out @ self.calibration.T
        return out

    def geometry(self, q_rest: FloatArray, lmap: FloatArray | None = None) -> CandidateGeometry:
        """The candidates at tare posture q_rest (n,) [rad] (B = 1): a (1, M, K, nz) the
        measurement per unit force along each cone edge; p_base (1, M, 3) [m] and e_base
        (1, M, K, 3) in the body frame. lmap: the measurement's L (nz, n) at this tare
        (None: `maps` at q_rest; the ``statics`` kind's L at q_rest, rigid ground)."""
        q = np.asarray(q_rest, dtype=np.float64)
        if self.kind == "stance":
            return self._stance_geometry(q)
        robot, cand, k = self.robot, self.candidates, self.config.n_edges
        if lmap is None:
            lmap = self.statics.torque_map(q) if self.statics is not None else self.maps(q)[0]
        p_b = np.empty((len(cand), 3))
        e_b = np.empty((len(cand), k, 3))
        a = np.empty((len(cand), k, lmap.shape[0]))
        for j, link in enumerate(cand.links):
            on = np.nonzero(cand.link_index == j)[0]
            r_bl, o_bl = robot.link_pose(link, q)
            p_b[on] = cand.p_link[on] @ r_bl.T + o_bl
            e_b[on] = self._edges[on] @ r_bl.T
            # J_p (3, n), base held, is affine in the point's link coordinates: J(0) plus
            # Σ_c p_c (J(e_c) − J(0)); four Jacobians per link instead of one per point
            j0 = robot.point_jacobian(link, np.zeros(3), q)
            dj = np.stack([robot.point_jacobian(link, e, q) - j0 for e in np.eye(3)])
            jac = j0[None] + np.einsum("mc,cxn->mxn", cand.p_link[on], dj)  # (m, 3, n)
            a[on] = -np.einsum("mkx,mxn->mkn", e_b[on], jac) @ lmap.T
            a[on, :, :6] += np.concatenate(
                [e_b[on], np.cross(p_b[on][:, None, :], e_b[on])], axis=2
            )
        return CandidateGeometry(a[None], p_b[None], e_b[None])

    def _stance_geometry(self, q: FloatArray) -> CandidateGeometry:
        robot, cand, data = self.robot, self.candidates, self._data
        assert self.kp is not None
        resp = stance_response(robot, q, self.kp, feet=_feet_on_ground(robot, self.feet, q))
        resp.kinematics(robot, data)
        base = robot.body_id(robot.base_link)
        r_b, x_b = data.xmat[base].reshape(3, 3), data.xpos[base]
        m, k = len(cand), self.config.n_edges
        p_w = np.empty((m, 3))
        e_b = np.empty((m, k, 3))
        for j, link in enumerate(cand.links):
            on = cand.link_index == j
            bid = robot.body_id(link)
            r_l = data.xmat[bid].reshape(3, 3)
            p_w[on] = cand.p_link[on] @ r_l.T + data.xpos[bid]
            e_b[on] = self._edges[on] @ (r_b.T @ r_l).T
        links = np.repeat(np.array(cand.links)[cand.link_index], k)
        dtau, _ = resp.touches(
            robot, links, np.repeat(p_w, k, axis=0), e_b.reshape(-1, 3), data=data
        )
        a = dtau.reshape(1, m, k, robot.n)
        return CandidateGeometry(a, ((p_w - x_b) @ r_b)[None], e_b[None])

    def _key(self, q_rest: FloatArray, tau_rest: FloatArray | None) -> bytes:
        key = np.ascontiguousarray(q_rest, dtype=np.float64).tobytes()
        if self.statics is not None:
            key += np.ascontiguousarray(self._tau_rest(tau_rest)).tobytes()
        return key

    def cached_maps(
        self, q_rest: FloatArray, tau_rest: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """`maps` at the tare, cached per tare (without the candidates' fits)."""
        key = self._key(q_rest, tau_rest)
        hit = self._maps.get(key)
        if hit is None:
            if len(self._maps) >= MAX_POSTURES:
                self._maps.pop(next(iter(self._maps)))
            hit = self.maps(np.ascontiguousarray(q_rest, dtype=np.float64), tau_rest)
            self._maps[key] = hit
        return hit

    def posture(self, q_rest: FloatArray, tau_rest: FloatArray | None = None) -> _Posture:
        """The prepared fits and maps at the tare q_rest (n,) [rad] (and, for the ``statics``
        kind, tau_rest (n,) [Nm]), cached per tare."""
        q = np.ascontiguousarray(q_rest, dtype=np.float64)
        key = self._key(q, tau_rest)
        hit = self._postures.get(key)
        if hit is None:
            if len(self._postures) >= MAX_POSTURES:
                self._postures.pop(next(iter(self._postures)))
            lmap, bmap = self.cached_maps(q, tau_rest)
            geo = self.geometry(q, lmap)
            hit = _Posture(PreparedCones(geo, self.weights, self.subsets), lmap, bmap)
            self._postures[key] = hit
        return hit

    def cones(self, q_rest: FloatArray, tau_rest: FloatArray | None = None) -> PreparedCones:
        """The prepared cone fits at the tare q_rest (n,) [rad], tau_rest (`posture`)."""
        return self.posture(q_rest, tau_rest).cones

    def refine(
        self,
        dtau: FloatArray,
        q: FloatArray,
        q_rest: FloatArray,
        p_learned: FloatArray,
        *,
        dtau_force: FloatArray | None = None,
        tau_rest: FloatArray | None = None,
        force_prior: FloatArray | None = None,
        chunk: int = 32,
        posterior: bool = False,
        whole: bool = False,
        motion: FloatArray | None = None,
    ) -> Refined:
        """Refined points of N frames: dtau (N, n) [Nm] the tared torque τ − τ_rest; q (N, n)
        [rad] the posture; q_rest (N, n) or (n,) [rad] the tare's; p_learned (N, 3) [m] body
        frame; dtau_force (N, n) [Nm] the tared torque the chosen candidate's force is fitted
        to (None: dtau); tau_rest (N, n) or (n,) [Nm] the tare (the ``statics`` kind needs
        it). snr: ‖z / noise‖. posterior: also each frame's `Posterior`; whole: with it, each
        frame's `WholePosterior` over every candidate (lazy) attached. force_prior: (N, 3) [N]
        the network's force, the fitted force's prior where `RefineConfig.force_prior` > 0
        (`unitac.models.force`; None: none). motion: (N, 6 + n) the ``dynamics`` kind's
        accelerations (`press_motion`; None: none)."""
        ts = np.atleast_2d(np.asarray(dtau, dtype=np.float64))
        pl = np.atleast_2d(np.asarray(p_learned, dtype=np.float64))
        n = ts.shape[0]
        qq = np.broadcast_to(np.asarray(q, dtype=np.float64), ts.shape)
        qr = np.broadcast_to(np.asarray(q_rest, dtype=np.float64), ts.shape)
        tf = None if dtau_force is None else np.atleast_2d(np.asarray(dtau_force, np.float64))
        mo = None if motion is None else np.atleast_2d(np.asarray(motion, np.float64))
        fp = None
        if force_prior is not None and self.config.force and self.config.force_prior > 0:
            fp = np.asarray(force_prior, dtype=np.float64).reshape(n, 3)
        p_out, f_out = pl.copy(), np.full((n, 3), np.nan)
        p_rep = pl.copy() if reports(self.config) else None  # `RefineConfig.report`
        used = np.zeros(n, dtype=bool)
        index = np.full(n, -1, dtype=np.int64)
        spread, snr = np.full(n, np.nan), np.zeros(n)
        post: list[Posterior | None] = [None] * n
        nq = qr.shape[1]
        tares = qr
        if self.statics is not None:
            tr = np.broadcast_to(np.asarray(self._tau_rest_rows(tau_rest), np.float64), ts.shape)
            tares = np.concatenate([qr, tr], axis=1)
        postures, which = np.unique(tares, axis=0, return_inverse=True)
        which = which.reshape(-1)
        for c, tare_c in enumerate(postures):
            q_ref, t_ref = tare_c[:nq], (tare_c[nq:] if self.statics is not None else None)
            rows_c = np.nonzero(which == c)[0]
            mo_c = None if mo is None else mo[rows_c]
            z = self.measure(ts[rows_c], qq[rows_c] - q_ref, q_ref, t_ref, mo_c)
            zf = None if tf is None else self.measure(tf[rows_c], qq[rows_c] - q_ref, q_ref, t_ref)
            snr[rows_c] = np.linalg.norm(z * self.noise_weights, axis=1)
            todo = np.nonzero(snr[rows_c] >= self.config.min_snr)[0]
            # chunks of nearby estimates fit fewer candidates (the union of their discs);
            # each frame's result is its own, whatever the order
            cell = np.floor(pl[rows_c[todo]] / VOXEL_M).astype(np.int64)
            todo = todo[np.lexsort(cell.T[::-1])]
            cones = self.cones(q_ref, t_ref) if todo.size else None
            for s in range(0, todo.size, chunk):
                sub = todo[s : s + chunk]
                rows = rows_c[sub]
                assert cones is not None
                zs = None if zf is None else zf[sub]
                out = self._refine_rows(
                    cones, z[sub], zs, pl[rows], prior=None if fp is None else fp[rows]
                )
                p_out[rows], f_out[rows], used[rows], index[rows], spread[rows] = out[:5]
                if p_rep is not None:
                    p_rep[rows] = out[6]
                if posterior:
                    for i, (r, po) in enumerate(zip(rows, out[5], strict=True)):
                        wp = self._whole(cones, z[sub[i]]) if whole else None
                        got = with_whole((po,), wp)
                        post[int(r)] = None if got is None else got[0]
        posts = tuple(post) if posterior else None
        return Refined(p_out, f_out, used, index, snr, spread, posts, p_rep)

    def gates(
        self,
        dtau: FloatArray,
        q: FloatArray,
        q_rest: FloatArray,
        p_learned: FloatArray,
        *,
        tau_rest: FloatArray | None = None,
        chunk: int = 16,
    ) -> Gates:
        """Why each of N frames is refined or falls back (`Gates`), with the arguments of
        `refine` (dtau (N, n) [Nm], q (N, n) [rad], q_rest (N, n) or (n,) [rad], p_learned
        (N, 3) [m], tau_rest): every gate evaluated on every frame, whatever the one before
        said (every candidate fitted: a diagnosis, not the hot path); ``used`` is `refine`'s."""
        ts = np.atleast_2d(np.asarray(dtau, dtype=np.float64))
        pl = np.atleast_2d(np.asarray(p_learned, dtype=np.float64))
        n, cfg = ts.shape[0], self.config
        qq = np.broadcast_to(np.asarray(q, dtype=np.float64), ts.shape)
        qr = np.broadcast_to(np.asarray(q_rest, dtype=np.float64), ts.shape)
        cols = np.full((7, n), np.nan)  # snr, inside, spread, spread_post, fit, outside, body
        tares = qr
        if self.statics is not None:
            tr = np.broadcast_to(np.asarray(self._tau_rest_rows(tau_rest), np.float64), ts.shape)
            tares = np.concatenate([qr, tr], axis=1)
        postures, which = np.unique(tares, axis=0, return_inverse=True)
        nq = qr.shape[1]
        for c, tare_c in enumerate(postures):
            q_ref, t_ref = tare_c[:nq], (tare_c[nq:] if self.statics is not None else None)
            rows_c = np.nonzero(which.reshape(-1) == c)[0]
            z = self.measure(ts[rows_c], qq[rows_c] - q_ref, q_ref, t_ref)
            cones = self.cones(q_ref, t_ref)
            for s in range(0, rows_c.size, chunk):
                sub = slice(s, s + chunk)
                cols[:, rows_c[sub]] = self._gate_chunk(cones, z[sub], pl[rows_c[sub]])
        used = self.refine(ts, qq, qr, pl, tau_rest=tau_rest).used
        return Gates(
            snr=cols[0],
            inside=cols[1].astype(np.int64),
            spread=cols[2],
            spread_post=cols[3],
            fit=cols[4],
            outside=cols[5] > 0,
            body=cols[6] > 0,
            used=used,
            min_snr=cfg.min_snr,
            max_spread_m=cfg.max_spread_m,
            max_fit=cfg.max_fit,
            spread_of=self.spread,
        )

    def _gate_chunk(self, cones: PreparedCones, z: FloatArray, pl: FloatArray) -> FloatArray:
        """`gates`' columns (7, B) of B frames at one posture: snr, candidates inside, spread,
        spread_post, fit, outside, body."""
        cfg = self.config
        every = np.arange(cones.geometry.p_base.shape[1], dtype=np.int64)
        fits = batch_fits(cones, z, every)
        _, _, k, _, sp, cost = select_cost(fits, pl, cfg)
        fin = np.isfinite(cost)
        allfit = window_fits(fits, cfg)
        phys = np.where(fin, allfit, np.inf)
        inner = np.min(phys, axis=1)
        outside = (self.outside_margin > 0) & (inner > self.outside_margin)
        outside &= inner - np.min(allfit, axis=1) > self.outside_margin
        return np.stack(
            [
                np.linalg.norm(z * self.noise_weights, axis=1),
                fin.sum(axis=1),
                np.where(fin.any(axis=1), sp, np.nan),
                posterior_spread(cost, fits.p_base),
                np.where(fin.any(axis=1), phys[np.arange(z.shape[0]), k], np.nan),
                outside,
                self._on_body[k] & fin.any(axis=1) & (not self.body),
            ]
        ).astype(np.float64)

    def _whole(self, cones: PreparedCones, z: FloatArray) -> WholePosterior:
        """The lazy `WholePosterior` of one frame's measurement z (nz,) at a posture's cones."""
        every = np.arange(cones.geometry.p_base.shape[1], dtype=np.int64)
        zz = np.array(z, dtype=np.float64)[None]
        return WholePosterior(
            lambda: batch_fits(cones, zz, every),
            p_base=cones.geometry.p_base[0],
            model_error=self.config.model_error,
        )

    def _tau_rest_rows(self, tau_rest: FloatArray | None) -> FloatArray:
        if tau_rest is None:
            return self._tau_rest(None)
        out: FloatArray = np.asarray(tau_rest, dtype=np.float64)
        return out

    def _refine_rows(
        self,
        cones: PreparedCones,
        z: FloatArray,
        zf: FloatArray | None,
        pl: FloatArray,
        *,
        prior: FloatArray | None = None,
    ) -> _Rows:
        """`refine` of B frames at one posture (fitting only candidates within the radius of
        some frame): point, force (NaN unused), used, index, spread, posteriors; prior (B, 3)
        [N]: the network's force as the force's prior (`unitac.models.force.fuse_force`).
        A frame whose window misses the physics (`_missed`) falls back."""
        config = self.config
        b = z.shape[0]
        d2 = np.sum((cones.geometry.p_base[0][None] - pl[:, None]) ** 2, axis=2)
        near = np.nonzero(np.any(d2 <= config.radius_m**2, axis=0))[0]
        if near.size == 0:
            nan = np.full(b, np.nan)
            nf = np.full((b, 3), np.nan)
            return pl, nf, np.zeros(b, bool), np.full(b, -1), nan, (None,) * b, pl
        fits = batch_fits(cones, z, near)
        p, f, k, ok, sp, cost = select_cost(fits, pl, config)
        phys_sp = sp
        if self.spread == "posterior":
            ok, sp = self._posterior_gate(fits, cost, k)
        gate = np.ones(b, dtype=bool)  # this refiner's own checks (the report passes them too)
        if self.outside_margin > 0:
            gate &= ~self._missed(cones, z, fits, np.isfinite(cost), config)
        if not self.body:
            gate &= ~self._on_body[near[k]]
        ok = ok & gate
        conf_ok = ok
        if self.confidence_spread_m is not None:
            with np.errstate(invalid="ignore"):
                conf_ok = ok & (phys_sp <= self.confidence_spread_m)
        post = posteriors(cost, fits.p_base, near, conf_ok)
        if zf is not None:
            f = batch_fits(cones, zf, near).f_base[np.arange(b), k]
        if prior is not None:
            from .force import edge_map, fuse_force

            geo, kk = cones.geometry, near[k]
            fused = fuse_force(
                edge_map(geo.a[0, kk], geo.e_base[0, kk]),
                z if zf is None else zf,
                prior,
                weights=self.weights,
                prior_rel=self.config.force_prior,
                model_error=self.config.model_error,
            )
            f = np.where(np.isfinite(fused), fused, f)
        p = np.where(ok[:, None], p, pl)
        f = np.where(ok[:, None], f, np.nan)
        # the report's own SNR gate is not applied here: every frame passed min_snr
        rep = report_points(fits, pl, p, np.full(b, np.inf), config, gate=gate)
        return p, f, ok, np.where(ok, near[k], -1), sp, post, rep

    def _posterior_gate(
        self, fits: CandidateFits, cost: FloatArray, k: NDArray[np.int64]
    ) -> tuple[NDArray[np.bool_], FloatArray]:
        """`select_cost`'s refined? (B,) with the spread gate read on the posterior with the
        learned estimate's prior (`posterior_spread` of cost (B, M)), and that spread (B,)
        [m]; k (B,): the chosen candidates (the `max_fit` gate)."""
        cfg = self.config
        sp = posterior_spread(cost, fits.p_base)
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(cost).any(axis=1) & (sp <= cfg.max_spread_m)
        if cfg.max_fit > 0:
            phys = window_fits(fits, cfg)[np.arange(k.size), k]
            ok &= phys <= cfg.max_fit
        return ok, sp

    def with_spread(self, spread: str) -> FloatingRefiner:
        """This refiner (sharing its prepared postures) with another spread gate (`SPREADS`)."""
        if spread not in SPREADS:
            raise UnknownNameError("spread", spread, SPREADS)
        out = object.__new__(FloatingRefiner)
        out.__dict__.update(self.__dict__)
        out.spread = spread
        return out

    def _missed(
        self,
        cones: PreparedCones,
        z: FloatArray,
        fits: CandidateFits,
        inside: NDArray[np.bool_],
        config: RefineConfig,
    ) -> NDArray[np.bool_]:
        """Per frame (B,): its window (the candidates `inside` (B, M') its radius, of the
        fitted `fits`) misses the physics: some candidate outside explains the measurement z
        (B, nz) better than every one inside, by more than `outside_margin` (`window_fits`).
        Only frames whose window fits worse than the margin are fitted over every candidate
        (a window that fits within it cannot be beaten by more)."""
        out = np.zeros(z.shape[0], dtype=bool)
        inner = np.min(np.where(inside, window_fits(fits, config), np.inf), axis=1)
        rows = np.nonzero(inner > self.outside_margin)[0]
        if rows.size:
            every = np.arange(cones.geometry.p_base.shape[1], dtype=np.int64)
            best = np.min(window_fits(batch_fits(cones, z[rows], every), config), axis=1)
            out[rows] = inner[rows] - best > self.outside_margin
        return out

    def truth(
        self,
        q: FloatArray,
        link: str,
        p_base: FloatArray,
        f_base: FloatArray,
        q_rest: FloatArray,
        tau_rest: FloatArray | None = None,
    ) -> FloatArray:
        """The model's measurement z (nz,) of force f_base (3,) [N] at p_base (3,) [m] on
        `link` (body frame, at posture q (n,)) against the tare q_rest (n,) [rad], tau_rest
        (n,) [Nm] (the ``statics`` kind needs it)."""
        robot = self.robot
        r_bl, o_bl = robot.link_pose(link, q)
        p_link = r_bl.T @ (np.asarray(p_base, dtype=np.float64) - o_bl)
        if self.kind == "stance":
            raise ConfigError("truth: the wrench kind only", field="kind")
        lmap, _ = self.cached_maps(q_rest, tau_rest)
        jac = robot.point_jacobian(link, p_link, q)
        f = np.asarray(f_base, dtype=np.float64)
        out: FloatArray = lmap @ (-jac.T @ f)
        out[:6] += np.concatenate([f, np.cross(p_base, f)])
        return out

    def with_calibration(self, calibration: FloatArray | None) -> FloatingRefiner:
        """This refiner (sharing its prepared postures) with another `calibration`."""
        out = object.__new__(FloatingRefiner)
        out.__dict__.update(self.__dict__)
        out.calibration = None if calibration is None else np.asarray(calibration, np.float64)
        return out

    def with_scale(self, scale: FloatArray, noise: FloatArray) -> FloatingRefiner:
        """This refiner with another whitening (its postures prepared again, lazily)."""
        out = object.__new__(FloatingRefiner)
        out.__dict__.update(self.__dict__)
        out.weights = 1.0 / np.asarray(scale, dtype=np.float64)
        out.noise_weights = 1.0 / np.asarray(noise, dtype=np.float64)
        out._postures = {}
        return out

    def with_config(self, config: RefineConfig) -> FloatingRefiner:
        """A refiner sharing this one's prepared postures, with another selection config
        (radius, prior, model error, fallbacks; the cone itself must be the same)."""
        if (config.mu, config.n_edges) != (self.config.mu, self.config.n_edges):
            raise ConfigError("with_config keeps the friction cone (mu, n_edges)", field="mu")
        out = object.__new__(FloatingRefiner)
        out.__dict__.update(self.__dict__)
        out.config = replace(config)
        return out


def touch_pairs(
    ref: FloatingRefiner,
    frames: LabeledFrames,
    tare: FloatArray,
    q_rest: FloatArray,
    *,
    tau: FloatArray | None = None,
    max_frames: int = 3000,
    seed: int = 0,
    min_force_n: float = 3.0,
    q: FloatArray | None = None,
    motion: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Measured (`measure`) and modelled (`truth`) z of up to max_frames contact frames of
    `frames` with a known force of at least min_force_n [N]: (k, nz), (k, nz) and |f|
    (k,) [N]. tau: (N, n) [Nm] the torques to measure (e.g. the press torques; None: the
    frames'); q: (N, n) [rad] the postures to measure (e.g. the press's mean, `press_motion`;
    None: the frames'); motion: (N, 6 + n) the ``dynamics`` kind's accelerations."""
    tau = frames.tau if tau is None else np.asarray(tau, dtype=np.float64)
    qm = frames.q if q is None else np.asarray(q, dtype=np.float64)
    fmag = np.linalg.norm(frames.f_base, axis=1)
    ok = np.nonzero(frames.contact & np.isfinite(fmag) & (fmag >= min_force_n))[0]
    if ok.size == 0:
        raise ConfigError("needs contact frames with a known force", field="frames")
    rng = np.random.default_rng(seed)
    ok = np.sort(rng.choice(ok, size=min(max_frames, ok.size), replace=False))
    z = np.empty((ok.size, ref.weights.size))
    zt = np.empty_like(z)
    for r, i in enumerate(ok):
        mo = None if motion is None else motion[i]
        z[r] = ref.measure(tau[i] - tare[i], qm[i] - q_rest[i], q_rest[i], tare[i], mo)[0]
        link = str(frames.link[i])
        zt[r] = ref.truth(frames.q[i], link, frames.p_base[i], frames.f_base[i], q_rest[i], tare[i])
    return z, zt, fmag[ok]


def fit_calibration(
    ref: FloatingRefiner, frames: LabeledFrames, tare: FloatArray, q_rest: FloatArray, **kw: Any
) -> FloatArray:
    """C (nz, nz): the least-squares map of the measured z to the model's over a dataset's
    (training) touches (`touch_pairs`, keywords passed on), each weighted by 1/|f|; with no
    offset, so that a frame at rest stays at zero. Measured with `ref`'s own calibration
    off."""
    z, zt, f = touch_pairs(ref.with_calibration(None), frames, tare, q_rest, **kw)
    sol = np.linalg.lstsq(z / f[:, None], zt / f[:, None], rcond=None)[0]
    cal: FloatArray = np.ascontiguousarray(sol.T, dtype=np.float64)
    return cal


def fit_scale(
    ref: FloatingRefiner, frames: LabeledFrames, tare: FloatArray, q_rest: FloatArray, **kw: Any
) -> tuple[FloatArray, FloatArray, float]:
    """From a dataset's (training) frames: the rest noise (nz,) of z (its no-contact
    frames), the model error per unit force (nz,) (RMS of z − `truth` per |f| over
    `touch_pairs`, keywords passed on, noise taken out) and the median force F0 [N] of those
    touches. The whitening `scale` is then sqrt(noise² + (error F0)²)."""
    noise = fit_noise(ref, frames, tare, q_rest)
    z, zt, f = touch_pairs(ref, frames, tare, q_rest, **kw)
    f0 = float(np.median(f))
    err2 = np.mean(((z - zt) ** 2 - noise**2) / f[:, None] ** 2, axis=0)
    error = np.sqrt(np.maximum(err2, (1e-3 * noise / f0) ** 2))
    return noise, error, f0


def fit_noise(
    ref: FloatingRefiner, frames: LabeledFrames, tare: FloatArray, q_rest: FloatArray
) -> FloatArray:
    """The rest noise (nz,) of z: its σ over the no-contact frames of `frames` (tare
    (N, n) [Nm] and its posture q_rest (N, n) [rad] per frame)."""
    tare = np.asarray(tare, dtype=np.float64)
    q_rest = np.asarray(q_rest, dtype=np.float64)
    rest = frames.kind == "no_contact"
    if not np.any(rest):
        rest = ~frames.contact
    zs = []
    n = q_rest.shape[1]
    for both in np.unique(np.concatenate([q_rest[rest], tare[rest]], axis=1), axis=0):
        q_ref, t_ref = both[:n], both[n:]
        on = rest & np.all(q_rest == q_ref, axis=1) & np.all(tare == t_ref, axis=1)
        zs.append(ref.measure(frames.tau[on] - tare[on], frames.q[on] - q_ref, q_ref, t_ref))
    out: FloatArray = np.maximum(np.concatenate(zs).std(axis=0), 1e-6)
    return out


def batch_fits(cones: PreparedCones, tau_ext: FloatArray, idx: NDArray[np.int64]) -> CandidateFits:
    """`PreparedCones.fits` of B frames at once: tau_ext (B, n) [Nm] (unwhitened), candidates
    idx (k,) -> `CandidateFits` with B rows."""
    ts = np.atleast_2d(np.asarray(tau_ext, dtype=np.float64))
    if cones.weights is not None:
        ts = ts * cones.weights
    bvec = np.einsum("mkn,bn->bmk", cones.aw[idx], ts)  # (B, k, K)
    bs = bvec[:, :, None, :] * cones.mask  # (B, k, S, K)
    ls = np.einsum("msij,bmsj->bmsi", cones.inv[idx], bs)
    val = np.sum(ls * bs, axis=3)  # (B, k, S)
    val = np.where(np.all(ls >= 0.0, axis=3) & (val > 0.0), val, 0.0)
    j = np.argmax(val, axis=2)  # (B, k): the first best, as the enumeration keeps it
    best = np.take_along_axis(val, j[..., None], axis=2)[..., 0]
    lam = np.take_along_axis(ls, j[..., None, None], axis=2)[:, :, 0]  # (B, k, K)
    lam = np.where((best > 0.0)[..., None], lam, 0.0)
    norm2 = np.einsum("bn,bn->b", ts, ts)
    geo = cones.geometry
    f_base = np.einsum("mkx,bmk->bmx", geo.e_base[0, idx], lam)
    p_base = np.broadcast_to(geo.p_base[:, idx], (ts.shape[0], idx.size, 3))
    return CandidateFits(p_base, f_base, np.maximum(norm2[:, None] - best, 0.0), norm2)


#: the model error per unit force (z units per N) of a ``wrench`` measurement where a dataset
#: carries no forces to fit it (`fit_scale`): the legs' horizontal force ~0.3, vertical 0.15;
#: the roll/pitch moment 0.04 m, the yaw moment 0.1 m (foot friction carries part of it, unseen
#: by the joints); the off-leg joints 0.01 m (an arm's statics: −J_pᵀ f is exact). Measured on
#: the demo's Spot training frames (docs/results.md, issue 11); F0: a typical touch [N].
DEFAULT_ERROR_WRENCH = (0.3, 0.3, 0.15, 0.04, 0.04, 0.1)
#: the same for the ``statics`` kind (measured on the same frames, session 14: 0.18, 0.25,
#: 0.10, 0.02, 0.05, 0.10)
DEFAULT_ERROR_STATICS = (0.2, 0.25, 0.1, 0.03, 0.05, 0.1)
DEFAULT_ERROR = {"statics": DEFAULT_ERROR_STATICS, "wrench": DEFAULT_ERROR_WRENCH}
DEFAULT_ERROR_OFF_LEGS = 0.01
DEFAULT_F0_N = 10.0

#: the ground stiffnesses [N/m] per foot (None: rigid) that `fit_floating` chooses among for
#: the ``statics`` kind (the feet sink into a soft floor, or their rubber gives, in proportion
#: to their load, which tilts the feet plane; `leg_wrench.StandingStatics`); where a dataset
#: carries no forces, `DEFAULT_GROUND_N_PER_M`
GROUND_GRID_N_PER_M: tuple[float | None, ...] = (None, 1e5, 5e4, 3e4, 2e4)
DEFAULT_GROUND_N_PER_M: float | None = None


def fit_floating(
    robot: RobotModel,
    frames: LabeledFrames,
    candidates: CandidateSet,
    *,
    calibrate: bool = False,
    seed: int = 0,
    kind: str = DEFAULT_KIND,
) -> tuple[dict[str, Any], dict[str, FloatArray]]:
    """The bundle's ``refine_floating`` section and ``refine.*`` tensors for a standing robot
    (kind ``statics`` or ``wrench``), fitted on its training frames: the measurement's rest
    noise, its model error per unit force (from the touches with a known force;
    `DEFAULT_ERROR` where there are none) and, with `calibrate`, the linear calibration
    (`fit_calibration`); the physics confidence's spread gate `CONFIDENCE_SPREAD_M`."""
    from .frames import rest_postures, rest_torques

    if kind not in DEFAULT_ERROR:
        raise UnknownNameError("kind", kind, tuple(DEFAULT_ERROR))
    tare, q_rest = rest_torques(frames), rest_postures(frames)
    tensors: dict[str, FloatArray] = {}
    fmag = np.linalg.norm(frames.f_base, axis=1)
    forces = bool(np.any(frames.contact & np.isfinite(fmag) & (fmag >= 3.0)))
    ground = DEFAULT_GROUND_N_PER_M
    if kind == "statics" and forces:
        ground = fit_ground(robot, frames, candidates, tare, q_rest, seed=seed)
    probe = FloatingRefiner(
        robot, candidates, kind=kind, scale=np.ones(_nz(robot)), ground_stiffness=ground
    )
    if calibrate and forces:
        cal = fit_calibration(probe, frames, tare, q_rest, seed=seed)
        probe = probe.with_calibration(cal)
        tensors["refine.calibration"] = cal
    if forces:
        noise, error, f0 = fit_scale(probe, frames, tare, q_rest, seed=seed)
    else:
        noise = fit_noise(probe, frames, tare, q_rest)
        error = np.r_[DEFAULT_ERROR[kind], np.full(_nz(robot) - 6, DEFAULT_ERROR_OFF_LEGS)]
        f0 = DEFAULT_F0_N
    tensors["refine.noise"] = noise
    tensors["refine.scale"] = np.sqrt(noise**2 + (error * f0) ** 2)
    section: dict[str, Any] = {
        "kind": kind,
        "f0_n": f0,
        "model_error_fitted": forces,
        "calibrated": "refine.calibration" in tensors,
        "confidence_spread_m": CONFIDENCE_SPREAD_M,
    }
    if kind == "statics":
        section["ground_stiffness_n_per_m"] = ground
    return section, tensors


def fit_ground(
    robot: RobotModel,
    frames: LabeledFrames,
    candidates: CandidateSet,
    tare: FloatArray,
    q_rest: FloatArray,
    *,
    seed: int = 0,
    grid: tuple[float | None, ...] = GROUND_GRID_N_PER_M,
) -> float | None:
    """The ground stiffness [N/m] (None: rigid) of `grid` under which the ``statics``
    measurement of `frames`' touches (with known forces) is most likely: the smallest
    Σ log σ_c over the wrench's six components, σ_c = the whitening `fit_scale` gives (rest
    noise and model error at the median force)."""
    best, best_cost = None, np.inf
    for k in grid:
        ref = FloatingRefiner(
            robot, candidates, kind="statics", scale=np.ones(_nz(robot)), ground_stiffness=k
        )
        noise, error, f0 = fit_scale(ref, frames, tare, q_rest, seed=seed)
        cost = float(np.sum(np.log(noise[:6] ** 2 + (error[:6] * f0) ** 2)))
        if cost < best_cost:
            best, best_cost = k, cost
    return best


def _nz(robot: RobotModel) -> int:
    legs = {j for leg in find_feet(robot).joints for j in leg}
    return 6 + robot.n - len(legs)


def floating_refiner(
    robot: RobotModel,
    candidates: CandidateSet,
    section: Any,
    tensors: dict[str, Any],
    config: RefineConfig,
) -> FloatingRefiner:
    """The `FloatingRefiner` of a bundle's ``refine_floating`` section and tensors; a one-line
    `BundleError` naming what is missing otherwise."""
    from ..errors import BundleError

    if not isinstance(section, dict) or section.get("kind") not in BUNDLE_KINDS:
        raise BundleError(
            "bundle config 'refine_floating': must be an object with 'kind' in "
            f"{list(BUNDLE_KINDS)}"
        )
    need = ["refine.scale", "refine.noise"] + (["refine.kp"] if section["kind"] == "stance" else [])
    missing = [k for k in need if k not in tensors]
    if missing:
        raise BundleError(f"bundle config 'refine_floating' needs tensor {missing[0]!r}")
    ground = section.get("ground_stiffness_n_per_m")
    if ground is not None and not isinstance(ground, int | float):
        raise BundleError(
            "bundle config 'refine_floating': 'ground_stiffness_n_per_m' must be a number "
            f"[N/m] or null, got {ground!r}"
        )
    spread = section.get("spread", "physics")
    if spread not in SPREADS:
        raise BundleError(
            f"bundle config 'refine_floating': 'spread' must be one of {list(SPREADS)}, "
            f"got {spread!r}"
        )
    conf_sp = section.get("confidence_spread_m")
    if conf_sp is not None and not (isinstance(conf_sp, int | float) and conf_sp > 0):
        raise BundleError(
            "bundle config 'refine_floating': 'confidence_spread_m' must be a number > 0 [m] "
            f"or null, got {conf_sp!r}"
        )
    try:
        return FloatingRefiner(
            robot,
            candidates,
            kind=str(section["kind"]),
            spread=str(spread),
            confidence_spread_m=None if conf_sp is None else float(conf_sp),
            ground_stiffness=None if ground is None else float(ground),
            scale=np.asarray(tensors["refine.scale"], np.float64),
            noise=np.asarray(tensors["refine.noise"], np.float64),
            kp=None if "refine.kp" not in tensors else np.asarray(tensors["refine.kp"]),
            calibration=tensors.get("refine.calibration"),
            config=config,
        )
    except ConfigError as e:
        raise BundleError(f"bundle config 'refine_floating': {e}") from None


#: the ``dynamics`` kind's velocity window [s] (`press_motion`: a causal Savitzky-Golay
#: end-point fit of the base's pose and the joints), also the shortest time its velocity
#: change is divided by: 0.3 s chosen among 0.15-0.6 on the tuning split's training frames
#: (the demo's Spot data at 30 Hz; docs/results.md, session 16)
MOTION_WINDOW_S = 0.3


def press_counts(
    press: FloatArray,
    tau: FloatArray,
    tare: FloatArray,
    *,
    starts: NDArray[np.bool_],
    max_frames: int = 0,
    rtol: float = 1e-6,
) -> NDArray[np.int64]:
    """The frames in each frame's press mean (N,) (0: not in a press), recovered from the press
    torques press (N, n) [Nm] (`unitac.runtime.press`: τ_rest + the mean of τ − τ_rest since
    the onset), the frames' torques tau (N, n) [Nm] and the tare (N, n) or (n,) [Nm]; starts
    (N,): a recording starts at the frame; max_frames: the press's cap (0: none). With
    m = press − tare and e = τ − tare, a press goes on where m_t = (c m_{t−1} + e_t) / (c + 1)
    and (re)starts where m_t = e_t (to rtol). Causal: a frame's count depends on it and the
    frames before only."""
    m = np.atleast_2d(np.asarray(press, np.float64)) - tare
    e = np.atleast_2d(np.asarray(tau, np.float64)) - tare
    out = np.zeros(m.shape[0], dtype=np.int64)
    c = 0
    for i in range(m.shape[0]):
        if starts[i]:
            c = 0
        tol = rtol * (float(np.abs(m[i]).max()) + float(np.abs(e[i]).max()) + 1e-9)
        if c > 0:
            cp = min(c, max_frames - 1) if max_frames > 0 else c
            if float(np.abs(m[i] - (cp * m[i - 1] + e[i]) / (cp + 1)).max()) <= tol:
                c = cp + 1
                out[i] = c
                continue
        c = 1 if float(np.abs(m[i] - e[i]).max()) <= tol else 0
        out[i] = c
    return out


def sg_velocity_weights(w: int, rate_hz: float) -> FloatArray:
    """The causal Savitzky-Golay end-point velocity filter (w,) [1/s] of a quadratic over w
    equally spaced samples at rate_hz [Hz] (the last sample is the current one): v = Σ w_i x_i
    (`leg_wrench.endpoint_derivatives`)."""
    t = (np.arange(w) - (w - 1)) / float(rate_hz)
    basis = np.stack([np.ones(w), t, t * t], axis=1)
    out: FloatArray = np.linalg.pinv(basis)[1]
    return out


def press_motion(
    robot: RobotModel,
    q: FloatArray,
    t: FloatArray,
    counts: NDArray[np.int64],
    *,
    starts: NDArray[np.bool_],
    window_s: float = MOTION_WINDOW_S,
) -> tuple[FloatArray, FloatArray]:
    """The press so far, per frame (causal): the mean posture q̄ (N, n) [rad] over the frames
    of the press mean (counts (N,), `press_counts`; the frame's own q outside a press) and
    the mean acceleration since the onset ā (N, 6 + n): [a [m/s²], α [rad/s²] of the base,
    body frame; q̈ [rad/s²]] = (v_t − v_{t−c}) / max(t_t − t_{t−c}, window_s), v the base's
    velocity from the planted feet (`leg_wrench.base_track`) and the joints', by a causal
    Savitzky-Golay end-point fit over window_s (`sg_velocity_weights`); zero outside a press
    or where the recording has fewer than 3 frames yet. q (N, n) [rad], t (N,) [s], starts
    (N,): a recording starts at the frame (frames in time order per recording)."""
    from .leg_wrench import base_track

    qq = np.atleast_2d(np.asarray(q, dtype=np.float64))
    tt = np.asarray(t, dtype=np.float64)
    n_rows, n = qq.shape
    q_mean, acc = qq.copy(), np.zeros((n_rows, 6 + n))
    feet = find_feet(robot)
    edges = [*np.flatnonzero(starts), n_rows]
    if not edges or edges[0] != 0:
        edges = [0, *edges]
    for s0, s1 in itertools.pairwise(edges):
        if s1 <= s0:
            continue
        seg = slice(s0, s1)
        pose, rots = base_track(robot, feet, qq[seg], qq[s0])
        x = np.concatenate([pose, qq[seg]], axis=1)
        dt = np.diff(tt[seg])
        rate = 1.0 / float(np.median(dt)) if dt.size else 1.0
        w = max(3, round(window_s * rate))
        vel = np.zeros_like(x)
        for i in range(2, x.shape[0]):
            k = min(w, i + 1)
            vel[i] = sg_velocity_weights(k, rate) @ x[i - k + 1 : i + 1]
        csum = np.concatenate([np.zeros((1, n)), np.cumsum(qq[seg], axis=0)])
        for i in range(x.shape[0]):
            c = int(counts[s0 + i])
            if c <= 0:
                continue
            c = min(c, i + 1)
            q_mean[s0 + i] = (csum[i + 1] - csum[i + 1 - c]) / c
            j = i - c
            if j < 0:
                continue
            span = max(float(tt[s0 + i] - tt[s0 + j]), window_s)
            a = (vel[i] - vel[j]) / span
            rt = rots[i].T
            acc[s0 + i] = np.concatenate([rt @ a[:3], rt @ a[3:6], a[6:]])
    return q_mean, acc


class LiveFloatingRefiner:
    """`FloatingRefiner` for a live stream, one contact frame at a time (the same computation
    as offline: the tare posture's prepared fits are cached by the refiner), with the step
    signature of `unitac.models.refine.LiveRefiner`."""

    def __init__(self, refiner: FloatingRefiner, *, posterior: bool = False) -> None:
        self.refiner = refiner
        #: also return each frame's `Posterior` (`Refined.posterior`)
        self.posterior = posterior
        #: with ``posterior``, also attach each frame's `WholePosterior` (lazy: fitted on read)
        self.whole = False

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
    ) -> Refined:
        """One frame: q (n,) [rad], tau_in (n,) [Nm] (the press torque), tare (n,) [Nm], q_rest
        (n,) [rad] the tare's posture (NaN: q), p_learned (3,) [m]; tau_frame (n,) [Nm] the
        measured torque (None: tau_in); force_prior (3,) [N]: the network's force, the fitted
        force's prior (`FloatingRefiner.refine`)."""
        q = np.asarray(q, dtype=np.float64)
        qr = np.where(np.isfinite(q_rest), q_rest, q)
        ref = self.refiner
        df = None
        if ref.config.force and ref.config.force_torque == "frame" and tau_frame is not None:
            df = (np.asarray(tau_frame, np.float64) - tare)[None]
        return ref.refine(
            (np.asarray(tau_in, np.float64) - tare)[None],
            q[None],
            qr,
            np.reshape(p_learned, (1, 3)),
            dtau_force=df,
            tau_rest=tare,
            force_prior=None if force_prior is None else np.reshape(force_prior, (1, 3)),
            posterior=self.posterior,
            whole=self.whole,
        )
