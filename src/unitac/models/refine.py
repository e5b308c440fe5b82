"""Model-based refinement of a learned contact estimate (fixed-base arms).

The learned estimate p̂ is rarely exact but never far off; the friction-cone fit of
`unitac.models.model_based` is exact where the contact is identifiable and far off where it is
not. Combined, per contact frame:

- τ_ext: the tared external torque (τ − τ_rest) − (g(q) − g(q_rest)), with τ the press torque
  where the bundle estimates from the press (what the network sees), whitened by the sensor's
  rest noise σ (n,) [Nm] so that residuals are in noise units;
- candidates: surface samples within `radius_m` of p̂; each gets its cone NNLS residual r_i²;
- cost_i = r_i² / (1 + (γ ‖τ_ext‖)²) + ‖p_i − p̂‖² / s²: the residual over its variance
  (sensor noise plus a model error γ relative to the torque: masses, gains and the Jacobian
  are never exact) plus the prior of the learned estimate's error (s = `prior_m`);
- the estimate: the candidate of least cost (a surface point), and its NNLS force (fitted to
  the per-frame torque by default: the press mean lags a ramp);
- fall back to p̂ (and the network's force) when the torque is small (‖τ_ext‖ < `min_snr`
  noise units) or the physics is ambiguous: its own posterior exp(−r_i²/2(1 + (γ‖τ_ext‖)²))
  over the candidates in the radius spreads over more than `max_spread_m` (a flat residual
  along a line of action, links near the base).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BundleError, ConfigError, UnknownNameError
from ..robots.model import RobotModel
from ..types import FloatArray
from .methods.base import Prediction
from .model_based import (
    CandidateFits,
    CandidateGeometry,
    CandidateSet,
    ModelBasedLocalizer,
    PreparedCones,
)

if TYPE_CHECKING:
    from .bundle import Bundle


#: the posture tolerance [rad] of `LiveRefiner`'s cache at most (a stale posture moves the
#: candidates: at 0.01 rad live and offline chose points up to 6.5 cm apart on FR3's frames)
LIVE_CACHE_TOL = 1e-3

#: which torque the refined force is fitted to
FORCE_TORQUES: tuple[str, ...] = ("frame", "press")

#: which point of the posterior in the radius the refiner reports: ``mode`` its least-cost
#: candidate (a surface sample); ``mean`` its mean (the least mean-squared error; may lie
#: inside the link); ``mean_surface`` the candidate nearest that mean
POINTS: tuple[str, ...] = ("mode", "mean", "mean_surface")

#: the reported point of new fixed-base bundles (`RefineConfig.report`, `report_min_snr`,
#: `report_sigma_scale`): the posterior mean, from an SNR of 3, the residual whitened by a
#: fifth of the rest σ, while the decisions read the mode as before (docs/results.md,
#: "Session 19 (H3)"); a floating base reports its mode (its mean is farther off on Spot)
REPORT_DEFAULT: dict[str, Any] = {
    "report": "mean",
    "report_min_snr": 3.0,
    "report_sigma_scale": 0.2,
}


@dataclass(frozen=True)
class RefineConfig:
    """radius_m: candidates within this of the learned estimate [m]; prior_m: σ of the learned
    estimate's error [m]; model_error: γ, the residual's σ relative to ‖τ_ext‖; min_snr: least
    ‖τ_ext‖ [noise units] to refine; max_spread_m: largest posterior spread [m] to refine;
    force: report the chosen candidate's NNLS force, fitted to the per-frame torque
    (force_torque ``frame``: the force now) or to the torque the point used (``press``: the
    press mean, which lags a ramp); mu, n_edges: the friction pyramid; max_fit: the largest
    residual of the chosen candidate over its variance to refine (no candidate in the disc
    explains the torques: a touch elsewhere; 0: no limit); force_prior: ρ, the network's force
    as the prior of the fitted force, with σ ρ·‖f_net‖ (`unitac.models.force`: the physics
    where the torques see the force, the network elsewhere; 0: the cone NNLS force alone, what
    bundles without the key get); point: which point of the posterior in the radius is the
    estimate (`POINTS`; ``mode`` what bundles without the key get): with ``mean`` or
    ``mean_surface`` the chosen candidate (its index, link, region and force) is the one
    nearest the posterior mean; sigma_scale: the torque noise the residual is whitened by, as
    a multiple of the detector's rest σ (1: σ, what bundles without the key get; a press mean
    over many frames is less noisy than one rest frame); report: the point reported as the
    estimate (`POINTS`, of the same posterior and gates; "": `point`, what bundles without the
    key get) while `point` stays the one the decisions read (the chosen candidate, link,
    region and force, and the region confidence's point): ``mean`` reports the least
    mean-squared-error point where the region confidence reads the mode it was calibrated
    on; report_min_snr, report_sigma_scale: the reported point's own `min_snr` and
    `sigma_scale` (None: the decision's; `report_config`): a frame under the decision's gate
    but over the report's is refined for the report alone, its decision the network's
    (fixed bases; the floating refiner fits nothing under `min_snr`)."""

    radius_m: float = 0.12
    prior_m: float = 0.05
    model_error: float = 0.05
    min_snr: float = 10.0
    max_spread_m: float = 0.1
    force: bool = True
    force_torque: str = "frame"
    mu: float = 0.5
    n_edges: int = 4
    max_fit: float = 0.0
    force_prior: float = 0.0
    point: str = "mode"
    sigma_scale: float = 1.0
    report: str = ""
    report_min_snr: float | None = None
    report_sigma_scale: float | None = None

    def __post_init__(self) -> None:
        for name in ("radius_m", "prior_m", "max_spread_m", "mu", "sigma_scale"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"must be > 0, got {getattr(self, name)}", field=name)
        if min(self.model_error, self.min_snr, self.max_fit, self.force_prior) < 0:
            raise ConfigError(
                f"model_error ({self.model_error}), min_snr ({self.min_snr}), max_fit "
                f"({self.max_fit}) and force_prior ({self.force_prior}) must be >= 0",
                field="refine",
            )
        if self.force_torque not in FORCE_TORQUES:
            raise UnknownNameError("force_torque", self.force_torque, FORCE_TORQUES)
        if self.point not in POINTS:
            raise UnknownNameError("point", self.point, POINTS)
        if self.report and self.report not in POINTS:
            raise UnknownNameError("report", self.report, ("", *POINTS))
        if self.report_min_snr is not None and not self.report_min_snr >= 0:
            raise ConfigError(f"must be >= 0, got {self.report_min_snr}", field="report_min_snr")
        if self.report_sigma_scale is not None and not self.report_sigma_scale > 0:
            raise ConfigError(
                f"must be > 0, got {self.report_sigma_scale}", field="report_sigma_scale"
            )

    @property
    def gate_snr(self) -> float:
        """The least SNR at which anything is fitted: the decision's or the report's gate."""
        rep = self.min_snr if self.report_min_snr is None else self.report_min_snr
        return min(self.min_snr, rep)
        if self.n_edges < 3:
            raise ConfigError(f"must be >= 3, got {self.n_edges}", field="n_edges")

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_json(doc: Any, *, source: str = "refine") -> RefineConfig:
        """Read `to_json`'s object; a one-line `BundleError` naming the key otherwise."""
        if not isinstance(doc, dict):
            raise BundleError(f"{source}: must be an object, got {type(doc).__name__}")
        valid = set(RefineConfig.__dataclass_fields__)
        unknown = sorted(set(doc) - valid)
        if unknown:
            raise BundleError(f"{source}: unknown key {unknown[0]!r}; valid keys: {sorted(valid)}")
        try:
            return RefineConfig(**doc)
        except (ConfigError, UnknownNameError, TypeError) as e:
            raise BundleError(f"{source}: {e}") from None


@dataclass(frozen=True)
class Posterior:
    """The refiner's posterior over the contact point of one frame: the candidates within the
    radius of the learned estimate, given this frame's torques and that estimate.

    index (M,): the candidates (surface samples of the refiner's `CandidateSet`); p_base
    (M, 3) [m] their points, base (body) frame, at the frame's posture; cost (M,): `select`'s
    cost r_i²/(1 + γ²‖τ‖²) + ‖p_i − p̂‖²/s² (dimensionless), so that the posterior at a
    temperature T is exp(−cost/2T) normalised (`weights`); used: the refiner chose the point
    (False: it fell back to the learned estimate: ambiguous physics or no candidate)."""

    index: NDArray[np.int64]
    p_base: FloatArray
    cost: FloatArray
    used: bool
    #: the posterior over every candidate (`WholePosterior`), when the live refiner was asked
    #: for it (``whole``), else None
    whole: WholePosterior | None = None

    def weights(self, temperature: float = 1.0) -> FloatArray:
        """The normalised posterior exp(−cost/2T) / Σ (M,), summing to 1 (empty: none)."""
        return _weights(self.cost, temperature)


def _weights(cost: FloatArray, temperature: float) -> FloatArray:
    """exp(−cost/2T) normalised (M,) (empty: empty)."""
    if cost.size == 0:
        return np.zeros(0)
    e = -0.5 * (cost - float(np.min(cost))) / float(temperature)
    w: FloatArray = np.exp(e)
    return w / float(w.sum())


class WholePosterior:
    """The physics' posterior over *every* surface candidate of one frame, not only those in
    the radius of the learned estimate: a uniform prior over the (area-uniform) candidates
    and the cone NNLS likelihood, cost_i = r_i² / (1 + γ²‖τ‖²) (the residual over its
    variance, as in `select_cost`, without the learned estimate's prior term). So it can say
    that a point far from the learned estimate explains the torques, or that a region does
    not (`unitac.behaviors.physics_confidence`'s veto).

    Lazy: the candidates are fitted on the first read of `cost` or `weights` (a live sensor
    decides a press a few times, not every frame); only the cost (M,) is kept. fit: returns
    the `CandidateFits` (B = 1) of all candidates; p_base (M, 3) [m] their points at the
    frame's posture, base (body) frame (held by reference: the prepared geometry's);
    model_error: γ."""

    used = True

    def __init__(
        self, fit: Callable[[], CandidateFits], *, p_base: FloatArray, model_error: float
    ) -> None:
        self._fit = fit
        self.p_base = p_base
        self.model_error = float(model_error)
        self._cost: FloatArray | None = None

    @property
    def index(self) -> NDArray[np.int64]:
        """Every candidate (M,), in the candidate set's order."""
        return np.arange(self.p_base.shape[0], dtype=np.int64)

    @property
    def cost(self) -> FloatArray:
        """r_i² / (1 + γ²‖τ‖²) (M,), dimensionless (fitted on the first read)."""
        if self._cost is None:
            fits = self._fit()
            var = 1.0 + self.model_error**2 * float(fits.norm2[0])
            self._cost = np.asarray(fits.res2[0], dtype=np.float64) / var
        return self._cost

    def weights(self, temperature: float = 1.0) -> FloatArray:
        """The normalised posterior exp(−cost/2T) (M,), summing to 1."""
        return _weights(self.cost, temperature)


def with_whole(
    post: tuple[Posterior | None, ...] | None, whole: WholePosterior | None
) -> tuple[Posterior | None, ...] | None:
    """One frame's posteriors (None: not asked for) with its `WholePosterior` attached (a
    frame without a posterior in the radius gets an empty one, ``used`` False)."""
    if post is None or whole is None:
        return post
    p0 = post[0]
    if p0 is None:
        empty = np.zeros(0, dtype=np.int64)
        return (Posterior(empty, np.zeros((0, 3)), np.zeros(0), False, whole),)
    return (replace(p0, whole=whole),)


@dataclass(frozen=True)
class Refined:
    """Per frame: p_base (N, 3) [m]; force (N, 3) [N] on the robot, base frame (NaN where the
    physics was not used); used (N,) the physics chose the point; index (N,) the chosen
    candidate (-1: not used); snr (N,) ‖τ_ext‖ [noise units]; spread (N,) [m] the physics'
    posterior spread over the candidates in the radius (NaN where not computed); posterior:
    per frame its `Posterior` (None where the torque was too small or no candidate was in the
    radius), only when asked for (``posterior=True``), else None; p_report (N, 3) [m] the
    reported point (`RefineConfig.report`) where it is not p_base (None: p_base everywhere)."""

    p_base: FloatArray
    force: FloatArray
    used: NDArray[np.bool_]
    index: NDArray[np.int64]
    snr: FloatArray
    spread: FloatArray
    posterior: tuple[Posterior | None, ...] | None = None
    p_report: FloatArray | None = None

    @property
    def reported(self) -> FloatArray:
        """The reported point (N, 3) [m]: p_report, or p_base where there is none."""
        return self.p_base if self.p_report is None else self.p_report


def tared_external_torque(
    robot: RobotModel, q: FloatArray, tau: FloatArray, tare: FloatArray, q_rest: FloatArray
) -> FloatArray:
    """(τ − τ_rest) − (g(q) − g(q_rest)), (N, n) [Nm]: the torque of the touch alone, −J_pᵀ f,
    once the posture's deflection under the push is taken out of the tare. q, tau (N, n);
    tare, q_rest (n,) or (N, n)."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    qr = np.broadcast_to(np.asarray(q_rest, dtype=np.float64), q.shape)
    out: FloatArray = (
        np.asarray(tau, dtype=np.float64)
        - np.asarray(tare, dtype=np.float64)
        - (robot.gravity_batch(q) - robot.gravity_batch(np.ascontiguousarray(qr)))
    )
    return out


class Refiner:
    """Refine learned estimates with the robot model (`refine`); fixed-base arms only."""

    def __init__(
        self,
        robot: RobotModel,
        candidates: CandidateSet,
        *,
        sigma: FloatArray,
        config: RefineConfig | None = None,
    ) -> None:
        self.config = RefineConfig() if config is None else config
        self.localizer = ModelBasedLocalizer(
            robot, candidates, mu=self.config.mu, n_edges=self.config.n_edges
        )
        sig = np.asarray(sigma, dtype=np.float64).reshape(-1)
        if sig.shape != (robot.n,) or not np.all(sig > 0):
            raise ConfigError(
                f"sigma must be ({robot.n},) positive torque noise [Nm], got {sig.shape}",
                field="sigma",
            )
        self.weights = 1.0 / (sig * self.config.sigma_scale)

    def snr(self, tau_ext: FloatArray) -> FloatArray:
        """‖τ_ext / σ‖ (N,) of tau_ext (N, n) [Nm] in the detector's rest σ (the `min_snr`
        gate's units, whatever the residual's `RefineConfig.sigma_scale`)."""
        out: FloatArray = np.linalg.norm(tau_ext * self.weights, axis=1) * self.config.sigma_scale
        return out

    def refine(
        self,
        q: FloatArray,
        tau_ext: FloatArray,
        p_learned: FloatArray,
        *,
        tau_force: FloatArray | None = None,
        force_prior: FloatArray | None = None,
        geometry: CandidateGeometry | None = None,
        chunk: int = 32,
        posterior: bool = False,
    ) -> Refined:
        """Refined points of N frames: q, tau_ext (N, n) [rad], [Nm] (`tared_external_torque`),
        p_learned (N, 3) [m] base frame. tau_force: (N, n) [Nm] the external torque the force
        at the chosen candidate is fitted to (e.g. the per-frame one, where tau_ext is the
        press mean; None: tau_ext). geometry: the candidates at q when all N frames share one
        posture. posterior: also return each frame's `Posterior` (`Refined.posterior`).
        force_prior: (N, 3) [N] the network's force, the fitted force's prior where
        `RefineConfig.force_prior` > 0 (None: no prior)."""
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        ts = np.atleast_2d(np.asarray(tau_ext, dtype=np.float64))
        tf = None if tau_force is None else np.atleast_2d(np.asarray(tau_force, np.float64))
        fp = self._prior(force_prior, q.shape[0])
        pl = np.atleast_2d(np.asarray(p_learned, dtype=np.float64))
        n = q.shape[0]
        p_out, f_out = pl.copy(), np.full((n, 3), np.nan)
        p_rep = pl.copy() if reports(self.config) else None
        used = np.zeros(n, dtype=bool)
        index = np.full(n, -1, dtype=np.int64)
        spread = np.full(n, np.nan)
        snr = self.snr(ts)
        todo = np.nonzero(snr >= self.config.gate_snr)[0]
        post: list[Posterior | None] = [None] * n
        for s in range(0, todo.size, chunk):
            rows = todo[s : s + chunk]
            geo = self.localizer.geometry(q[rows]) if geometry is None else geometry
            # fit only the candidates within the radius of some frame of the chunk (the
            # others cannot be chosen; each candidate's fit is its own): the same, faster
            d2 = np.sum((geo.p_base - pl[rows][:, None, :]) ** 2, axis=2)
            near = np.nonzero(np.any(d2 <= self.config.radius_m**2, axis=0))[0]
            if near.size == 0:
                continue
            geo = geo.take(near)
            fits = self.localizer.candidate_fits(None, ts[rows], weights=self.weights, geometry=geo)
            p, f, k, ok, sp, cost = select_cost(fits, pl[rows], self.config)
            decide = snr[rows] >= self.config.min_snr  # (all, unless the report's gate is lower)
            ok &= decide
            if posterior:
                for r, po, d in zip(
                    rows, posteriors(cost, fits.p_base, near, ok), decide, strict=True
                ):
                    post[int(r)] = po if d else None
            if tf is not None or fp is not None:
                f = self.force_at(
                    geo,
                    k,
                    (ts if tf is None else tf)[rows],
                    prior=None if fp is None else fp[rows],
                )
            p_out[rows] = np.where(ok[:, None], p, pl[rows])
            if p_rep is not None:
                p_rep[rows] = report_points(fits, pl[rows], p_out[rows], snr[rows], self.config)
            f_out[rows] = np.where(ok[:, None], f, np.nan)
            used[rows], spread[rows] = ok, sp
            index[rows] = np.where(ok, near[k], -1)
        posts = tuple(post) if posterior else None
        return Refined(p_out, f_out, used, index, snr, spread, posts, p_rep)

    def force_at(
        self,
        geometry: CandidateGeometry,
        k: NDArray[np.int64],
        tau_ext: FloatArray,
        *,
        prior: FloatArray | None = None,
    ) -> FloatArray:
        """The cone NNLS force (B, 3) [N] at candidate k[b] of each frame for tau_ext (B, n)
        [Nm]; geometry of the B frames (or of one posture shared by all). prior: (B, 3) [N]
        the network's force: with `RefineConfig.force_prior` > 0 the force is the physics'
        with this prior (`unitac.models.force.fuse_force`; the NNLS where it is not finite)."""
        b = k.shape[0]
        rb = np.arange(b) if geometry.a.shape[0] == b else np.zeros(b, dtype=np.int64)
        one = CandidateGeometry(
            geometry.a[rb, k][:, None],
            geometry.p_base[rb, k][:, None],
            geometry.e_base[rb, k][:, None],
        )
        fits = self.localizer.candidate_fits(None, tau_ext, weights=self.weights, geometry=one)
        out: FloatArray = fits.f_base[:, 0]
        return self.with_prior(one.a[:, 0], one.e_base[:, 0], tau_ext, out, prior)

    def _prior(self, force_prior: FloatArray | None, n: int) -> FloatArray | None:
        """The network's forces (n, 3) [N] as the fit's prior, or None (no prior given, no
        refined force, or `RefineConfig.force_prior` 0)."""
        if force_prior is None or not (self.config.force and self.config.force_prior > 0):
            return None
        fp = np.asarray(force_prior, dtype=np.float64).reshape(n, 3)
        return fp

    def with_prior(
        self,
        a: FloatArray,
        e_base: FloatArray,
        tau_ext: FloatArray,
        f_nnls: FloatArray,
        prior: FloatArray | None,
    ) -> FloatArray:
        """The force (B, 3) [N] of B frames at their chosen candidates, a (B, K, n) and
        e_base (B, K, 3) (`CandidateGeometry` rows), for tau_ext (B, n) [Nm]: f_nnls, the
        cone NNLS force, without a prior (None, or `RefineConfig.force_prior` 0) or where
        the prior (B, 3) [N] is not finite; else the physics with the prior
        (`unitac.models.force.fuse_force`)."""
        if prior is None or not self.config.force_prior > 0:
            return f_nnls
        from .force import edge_map, fuse_force

        fused = fuse_force(
            edge_map(a, e_base),
            tau_ext,
            prior,
            weights=self.weights,
            prior_rel=self.config.force_prior,
            model_error=self.config.model_error,
        )
        out: FloatArray = np.where(np.isfinite(fused), fused, f_nnls)
        return out

    def refine_one(
        self,
        tau_ext: FloatArray,
        p_learned: FloatArray,
        geometry: CandidateGeometry,
        *,
        tau_force: FloatArray | None = None,
        force_prior: FloatArray | None = None,
        posterior: bool = False,
    ) -> Refined:
        """`refine` of one frame at the posture of `geometry` (`ModelBasedLocalizer.geometry`
        of one q), fitting only the candidates within the radius (the same result, faster):
        tau_ext, tau_force (n,) [Nm], p_learned (3,) [m]; force_prior (3,) [N], posterior: as
        in `refine`."""
        ts = np.asarray(tau_ext, dtype=np.float64).reshape(1, -1)
        pl = np.asarray(p_learned, dtype=np.float64).reshape(1, 3)
        snr = self.snr(ts)
        d2 = np.sum((geometry.p_base[0] - pl) ** 2, axis=1)
        near = np.nonzero(d2 <= self.config.radius_m**2)[0]
        none_post = (None,) if posterior else None
        nan3 = np.full((1, 3), np.nan)
        none = Refined(
            pl, nan3, np.zeros(1, bool), np.full(1, -1), snr, np.full(1, np.nan), none_post
        )
        if snr[0] < self.config.gate_snr or near.size == 0:
            return none
        fits = self.localizer.candidate_fits(
            None, ts, weights=self.weights, geometry=geometry.take(near)
        )
        if snr[0] < self.config.min_snr:  # refined for the report alone (`report_min_snr`)
            return replace(none, p_report=report_points(fits, pl, pl, snr, self.config))
        p, f, k, ok, sp, cost = select_cost(fits, pl, self.config)
        post = posteriors(cost, fits.p_base, near, ok) if posterior else None
        p = np.where(ok[:, None], p, pl)
        rep = report_points(fits, pl, p, snr, self.config) if reports(self.config) else None
        if not ok[0]:
            return Refined(pl, np.full((1, 3), np.nan), ok, np.full(1, -1), snr, sp, post, rep)
        fp = self._prior(force_prior, 1)
        if tau_force is not None or fp is not None:
            tf = ts if tau_force is None else np.asarray(tau_force, np.float64).reshape(1, -1)
            f = self.force_at(geometry, near[k], tf, prior=fp)
        return Refined(p, f, ok, near[k], snr, sp, post, rep)


def select(
    fits: CandidateFits, p_hat: FloatArray, config: RefineConfig
) -> tuple[FloatArray, FloatArray, NDArray[np.int64], NDArray[np.bool_], FloatArray]:
    """The least-cost candidate within the radius of the learned estimates p_hat (B, 3) [m]
    per frame: point (B, 3) [m], its NNLS force (B, 3) [N], its index (B,), refined? (B,), and
    the physics' posterior spread (B,) [m] (see the module's docstring)."""
    p, f, k, ok, spread, _ = select_cost(fits, p_hat, config)
    return p, f, k, ok, spread


def select_cost(
    fits: CandidateFits, p_hat: FloatArray, config: RefineConfig
) -> tuple[FloatArray, FloatArray, NDArray[np.int64], NDArray[np.bool_], FloatArray, FloatArray]:
    """`select`, and the cost of every candidate (B, M) (inf outside the radius): the
    posterior over the candidates is exp(−cost/2) normalised (`posteriors`)."""
    cfg = config
    p_c, res2 = fits.p_base, fits.res2
    d2 = np.sum((p_c - p_hat[:, None, :]) ** 2, axis=2)  # (B, M)
    inside = d2 <= cfg.radius_m**2
    var = 1.0 + cfg.model_error**2 * fits.norm2  # (B,)
    phys = np.where(inside, res2 / var[:, None], np.inf)
    cost = phys + d2 / cfg.prior_m**2
    rows = np.arange(cost.shape[0])
    k = np.argmin(cost, axis=1)
    # ambiguity from the physics alone: how far its own posterior spreads in the radius
    p0 = np.min(phys, axis=1, keepdims=True)
    wgt = np.exp(-0.5 * (phys - np.where(np.isfinite(p0), p0, 0.0)))  # 0 outside the radius
    wgt /= np.maximum(wgt.sum(axis=1, keepdims=True), 1e-300)
    mean = np.einsum("bm,bmx->bx", wgt, p_c)
    spread = np.sqrt(np.einsum("bm,bm->b", wgt, np.sum((p_c - mean[:, None]) ** 2, axis=2)))
    ok = np.any(inside, axis=1) & (spread <= cfg.max_spread_m)
    if cfg.max_fit > 0:
        ok &= phys[rows, k] <= cfg.max_fit
    if cfg.point == "mode":
        return p_c[rows, k], fits.f_base[rows, k], k, ok, spread, cost
    p_mean, k = posterior_mean(cost, p_c)
    p = p_mean if cfg.point == "mean" else p_c[rows, k]
    return p, fits.f_base[rows, k], k, ok, spread, cost


def posterior_mean(cost: FloatArray, p_c: FloatArray) -> tuple[FloatArray, NDArray[np.int64]]:
    """The mean (B, 3) [m] of the posterior exp(−cost/2) over the candidates of cost (B, M)
    (inf: outside the radius) at points p_c (B, M, 3), and the candidate nearest it (B,)
    among those inside (a row with none inside: its mean and candidate are those of
    `np.argmin` over cost, the caller's fallback)."""
    c0 = np.min(cost, axis=1, keepdims=True)
    wgt = np.exp(-0.5 * (cost - np.where(np.isfinite(c0), c0, 0.0)))  # 0 outside the radius
    tot = wgt.sum(axis=1, keepdims=True)
    rows = np.arange(cost.shape[0])
    mean = np.where(
        tot > 0,
        np.einsum("bm,bmx->bx", wgt / np.maximum(tot, 1e-300), p_c),
        p_c[rows, np.argmin(cost, axis=1)],
    )
    d2 = np.where(np.isfinite(cost), np.sum((p_c - mean[:, None]) ** 2, axis=2), np.inf)
    k: NDArray[np.int64] = np.argmin(d2, axis=1)
    return mean, k


def report_config(config: RefineConfig) -> RefineConfig:
    """The selection config of the reported point: `RefineConfig.report`'s kind and the
    report's `min_snr` and `sigma_scale` (each None: the decision's), its other fields the
    decision's."""
    return replace(
        config,
        point=config.report or config.point,
        min_snr=config.min_snr if config.report_min_snr is None else config.report_min_snr,
        sigma_scale=config.report_sigma_scale or config.sigma_scale,
        report="",
        report_min_snr=None,
        report_sigma_scale=None,
    )


def reports(config: RefineConfig) -> bool:
    """The reported point can differ from the decision point (`report_config` selects
    differently from `config`)."""
    rc = report_config(config)
    return (rc.point, rc.min_snr, rc.sigma_scale) != (
        config.point,
        config.min_snr,
        config.sigma_scale,
    )


def report_points(
    fits: CandidateFits,
    p_hat: FloatArray,
    p_decision: FloatArray,
    snr: FloatArray,
    config: RefineConfig,
    *,
    gate: NDArray[np.bool_] | None = None,
) -> FloatArray:
    """The reported points (B, 3) [m] of B frames: `select_cost` under `report_config` over
    the candidates `fits` (fitted whitened by the decision's `sigma_scale`: the residual and
    torque norm are rescaled to the report's) around the learned estimates p_hat (B, 3) [m],
    where that selection uses the physics, the frame's snr (B,) [rest σ] passes the report's
    gate and `gate` (B,) (a caller's further checks; None: none); the decision point
    p_decision (B, 3) [m] elsewhere."""
    rc = report_config(config)
    r2 = (rc.sigma_scale / config.sigma_scale) ** 2
    if r2 != 1.0:
        fits = CandidateFits(fits.p_base, fits.f_base, fits.res2 / r2, fits.norm2 / r2)
    p, _, _, ok, _, _ = select_cost(fits, p_hat, rc)
    ok = ok & (np.asarray(snr) >= rc.min_snr)
    if gate is not None:
        ok &= gate
    out: FloatArray = np.where(ok[:, None], p, p_decision)
    return out


def posteriors(
    cost: FloatArray, p_c: FloatArray, near: NDArray[np.int64], ok: NDArray[np.bool_]
) -> tuple[Posterior | None, ...]:
    """Per frame b, the `Posterior` of `select_cost`'s cost (B, M) over the candidates
    near (M,) (their indices in the candidate set) at points p_c (B, M, 3) or (1, M, 3) [m]
    (None: no candidate in the radius); ok (B,): the refiner used the physics."""
    out: list[Posterior | None] = []
    for b in range(cost.shape[0]):
        cols = np.flatnonzero(np.isfinite(cost[b]))
        if cols.size == 0:
            out.append(None)
            continue
        pts = p_c[b if p_c.shape[0] == cost.shape[0] else 0, cols]
        out.append(Posterior(near[cols], np.array(pts), cost[b, cols].copy(), bool(ok[b])))
    return tuple(out)


def bundle_refiner(bundle: Bundle) -> Any:
    """The refiner of a bundle with a ``refine`` section (cached on the bundle): its surface
    samples as candidates; a `Refiner` (fixed base; whitened by its detector's rest noise σ)
    or, with a ``refine_floating`` section, a `unitac.models.refine_floating.FloatingRefiner`."""
    ref = bundle._cache.get("refiner")
    if ref is not None:
        return ref
    cfg = RefineConfig.from_json(bundle.config.get("refine"), source="bundle config 'refine'")
    det = bundle.config.get("detector", {})
    if "surface.p_link" not in bundle.tensors or not isinstance(det.get("sigma"), str):
        raise BundleError(
            "bundle config 'refine' needs the surface samples (surface.*) and the tare-norm "
            "detector's sigma; retrain the bundle with `unitac train`"
        )
    robot = bundle.robot_model()
    if "refine_floating" in bundle.config or robot.floating_base:
        from .refine_floating import floating_refiner

        ref = floating_refiner(
            robot, bundle._surface(), bundle.config.get("refine_floating"), bundle.tensors, cfg
        )
    else:
        ref = Refiner(
            robot,
            bundle._surface(),
            sigma=bundle.tensor(det["sigma"]).astype(np.float64),
            config=cfg,
        )
    bundle._cache["refiner"] = ref
    return ref


def live_refiner(bundle: Bundle, *, cache_tol: float, posterior: bool = False) -> Any:
    """The per-frame refiner of a bundle with a ``refine`` section: a `LiveRefiner` (fixed
    base; posture cache at most `LIVE_CACHE_TOL`) or a
    `unitac.models.refine_floating.LiveFloatingRefiner`; posterior: its steps also return
    the frame's `Posterior`."""
    ref = bundle_refiner(bundle)
    if isinstance(ref, Refiner):
        return LiveRefiner(ref, cache_tol=min(cache_tol, LIVE_CACHE_TOL), posterior=posterior)
    from .refine_floating import LiveFloatingRefiner

    return LiveFloatingRefiner(ref, posterior=posterior)


def refine_prediction(
    bundle: Bundle,
    q: FloatArray,
    tau_in: FloatArray,
    pred: Prediction,
    *,
    tare: FloatArray | None,
    q_rest: FloatArray | None,
    tau_frame: FloatArray | None = None,
) -> Prediction:
    """`pred` with its contact frames (p_contact > 0.5) refined: q (N, n) [rad]; tau_in (N, n)
    [Nm] the torques the network saw (the press torque); tare (n,) or (N, n) [Nm]; q_rest the
    tare's posture (n,) or (N, n) [rad] (None: taken as q, no deflection correction);
    tau_frame (N, n) [Nm] the measured torques (None: tau_in). The force becomes the refined
    one where the physics chose the point (`RefineConfig.force`)."""
    if tare is None:
        raise BundleError("this bundle's refinement needs tare= (rest torques, (n,) [Nm])")
    ref = bundle_refiner(bundle)
    rows = np.nonzero(pred.p_contact > 0.5)[0]
    if rows.size == 0:
        return pred
    shape = np.shape(q)
    ta = np.broadcast_to(np.asarray(tare, dtype=np.float64), shape)[rows]
    qr = np.broadcast_to(np.asarray(q if q_rest is None else q_rest, np.float64), shape)[rows]
    frame = ref.config.force_torque == "frame" and tau_frame is not None
    if not isinstance(ref, Refiner) and not ref.config.force:
        frame = False  # the network's force is kept: no second fit
    if not isinstance(ref, Refiner):  # a floating base: the tared torque, no gravity term
        dtau_f = np.asarray(tau_frame)[rows] - ta if frame else None
        out = ref.refine(
            tau_in[rows] - ta,
            q[rows],
            qr,
            pred.p_base[rows],
            dtau_force=dtau_f,
            tau_rest=ta,
            force_prior=None if pred.force is None else pred.force[rows],
        )
    else:
        robot = ref.localizer.robot
        ext = tared_external_torque(robot, q[rows], tau_in[rows], ta, qr)
        ext_f = None
        if frame:
            ext_f = tared_external_torque(robot, q[rows], np.asarray(tau_frame)[rows], ta, qr)
        fp = None if pred.force is None else pred.force[rows]
        out = ref.refine(q[rows], ext, pred.p_base[rows], tau_force=ext_f, force_prior=fp)
    p = pred.p_base.copy()
    p[rows] = out.reported  # the reported point (`RefineConfig.report`)
    force = pred.force
    if ref.config.force:
        force = np.full_like(p, np.nan) if force is None else force.copy()
        f_rows = force[rows]
        force[rows] = np.where(out.used[:, None], out.force, f_rows)
    return Prediction(p, pred.p_contact, pred.cls, force)


class LiveRefiner:
    """`Refiner` for a live stream, one contact frame at a time: the candidates' Jacobians and
    the inverses of their cone NNLS (`PreparedCones`) are computed again only when the posture
    moved more than `cache_tol` [rad] (max over joints) since they were, and only the
    candidates within the radius are fitted."""

    def __init__(self, refiner: Refiner, *, cache_tol: float, posterior: bool = False) -> None:
        self.refiner = refiner
        self.cache_tol = float(cache_tol)
        #: also return each frame's `Posterior` (`Refined.posterior`; for the region
        #: confidence of `unitac.behaviors.physics_confidence`)
        self.posterior = posterior
        #: with ``posterior``, also attach each frame's `WholePosterior` (lazy: fitted on read)
        self.whole = False
        self._q = np.full(refiner.localizer.robot.n, np.nan)
        self._cones: PreparedCones | None = None
        self.refreshes = 0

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
        measured torque (None: tau_in); force_prior (3,) [N] the network's force (the fitted
        force's prior, `Refiner.force_at`). The same as `Refiner.refine` of the frame at the
        cached posture."""
        q = np.asarray(q, dtype=np.float64)
        ref = self.refiner
        if self._cones is None or not np.max(np.abs(q - self._q)) <= self.cache_tol:
            geo = ref.localizer.geometry(q[None])
            self._cones = PreparedCones(geo, ref.weights, ref.localizer.subsets)
            self._q[:] = q
            self.refreshes += 1
        cones = self._cones
        qr = np.where(np.isfinite(q_rest), q_rest, q)
        robot = ref.localizer.robot
        ext = tared_external_torque(robot, q[None], tau_in[None], tare, qr)[0]
        pl = np.asarray(p_learned, dtype=np.float64).reshape(1, 3)
        snr = ref.snr(ext[None])
        d2 = np.sum((cones.geometry.p_base[0] - pl) ** 2, axis=1)
        near = np.nonzero(d2 <= ref.config.radius_m**2)[0]
        none = Refined(
            pl,
            np.full((1, 3), np.nan),
            np.zeros(1, bool),
            np.full(1, -1),
            snr,
            snr * np.nan,
            (None,) if self.posterior else None,
        )
        if snr[0] < ref.config.gate_snr:
            return none
        if snr[0] < ref.config.min_snr:  # refined for the report alone (`report_min_snr`)
            if near.size == 0:
                return none
            only = report_points(cones.fits(ext, near), pl, pl, snr, ref.config)
            return replace(none, p_report=only)
        whole = None
        if self.posterior and self.whole:
            every = np.arange(cones.geometry.p_base.shape[1], dtype=np.int64)
            whole = WholePosterior(
                lambda: cones.fits(ext, every),
                p_base=cones.geometry.p_base[0],
                model_error=ref.config.model_error,
            )
        if near.size == 0:
            return replace(none, posterior=with_whole(none.posterior, whole))
        fits = cones.fits(ext, near)
        p, f, k, ok, sp, cost = select_cost(fits, pl, ref.config)
        post = posteriors(cost, fits.p_base, near, ok) if self.posterior else None
        post = with_whole(post, whole)
        rep = None
        if reports(ref.config):
            rep = report_points(fits, pl, np.where(ok[:, None], p, pl), snr, ref.config)
        if not ok[0]:
            return replace(none, spread=sp, posterior=post, p_report=rep)
        ext_f = ext
        if ref.config.force_torque == "frame" and tau_frame is not None:
            ext_f = tared_external_torque(robot, q[None], tau_frame[None], tare, qr)[0]
            f = cones.fits(ext_f, near[k]).f_base[0]
        fp = ref._prior(force_prior, 1)
        if fp is not None:
            geo, kk = cones.geometry, near[k]
            f = ref.with_prior(geo.a[0, kk], geo.e_base[0, kk], ext_f[None], f, fp)
        return Refined(p, f, ok, near[k], snr, sp, post, rep)
