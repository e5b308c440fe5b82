"""What joint torques can decide at all: a decision bound per touch and region.

For a touch (posture q, true surface point, true force) the exact quasi-static model gives
the measurement z the robot's joints see: for a fixed base the tared torque z = Δτ = −J_pᵀ f
(n,); for a standing robot the legs' touch wrench and the torques of the joints off the legs
(`unitac.models.refine_floating.FloatingRefiner.truth`, kind ``wrench``). The sensor's noise
(`SensorModel`: white noise, its load-proportional part at the rest torques, quantisation as
uniform noise; offsets and drift cancel in the tare) is added, averaged over `n_frames` of a
press and over the tare window, and optionally a model error that no averaging removes.
Then the posterior over ALL area-uniform surface samples i,
with a uniform prior over the surface and over the forces in the friction cone, the force
profiled out (the cone NNLS of `unitac.models.model_based`):

    log p(i | z) = −½ min_{λ ≥ 0} ‖W (z − A_i λ)‖² + const,

W the whitening of the noise (Cholesky of its covariance, so the legs' wrench's correlated
noise counts right). The region probabilities follow through the region map
(`RegionClassifier`, each sample with its own face label; models take it as a
`RegionLookup`). The bound of a touch: the largest region probability and whether it is the
true region; the right outcome is possible when the true region reaches p >= 0.9 or, for a
touch off every region, when no region does (nothing fires, as ``unitac react`` counts it).
No estimator that sees only these torques, with this prior, can be surer of the right region
than this posterior (the model is exact, the noise the sensor's own): where it is flat over a
link, the torques do not say where on the link the touch was. Another prior (`with_prior`,
e.g. touches mostly on the regions) changes the bound.

The true point is snapped to the nearest sample on its link and face (`DecisionBound.snap`),
so that the discretisation of the surface does not penalise the truth; with an exact model
and the noise of an averaged press the posterior is far narrower than the samples' spacing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..robots.model import RobotModel
from ..types import FloatArray, SurfacePoint
from .model_based import CandidateGeometry, CandidateSet, ModelBasedLocalizer, PreparedCones
from .refine_floating import FLOATING_DEFAULT, FloatingRefiner

#: the name of "no region" (the unmapped surface: no action must fire)
UNMAPPED = "(none)"


class _Named(Protocol):
    @property
    def name(self) -> str: ...


class _Names(Protocol):
    @property
    def names(self) -> tuple[str, ...]: ...


class RegionLookup(Protocol):
    """What the bound needs of a region map bound to a robot (`unitac.behaviors.regions.
    RegionClassifier` has it; models do not import behaviors): the robot, the map's region
    names in match order and the region of many points at one posture."""

    @property
    def model(self) -> RobotModel: ...

    @property
    def map(self) -> _Names: ...

    def classify_many(
        self, points_base: FloatArray, q: FloatArray, labels: Sequence[str | None]
    ) -> Sequence[_Named | None]: ...


class SensorFigures(Protocol):
    """The joint-sensor figures the bound's noise is made of (`unitac.sources.sim.sensors.
    SensorModel` has them): white torque noise [Nm] RMS, its part relative to |τ|, the
    torque quantisation step [Nm], the encoder noise [rad] RMS."""

    @property
    def tau_noise(self) -> float: ...

    @property
    def tau_noise_rel(self) -> float: ...

    @property
    def tau_resolution(self) -> float: ...

    @property
    def q_noise(self) -> float: ...


@dataclass(frozen=True)
class BoundOptions:
    """samples: area-uniform surface samples the posterior is over; mu, n_edges: the friction
    pyramid of the forces (as the refiners'); p_min: the probability an action needs (the
    dispatcher's ``min_confidence``); tare_s: the tare window [s] (its noise is in every
    tared torque); seed: of the samples."""

    samples: int = 6000
    mu: float = 0.5
    n_edges: int = 4
    p_min: float = 0.9
    tare_s: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        if self.samples < 1 or self.n_edges < 3:
            raise ConfigError(
                f"samples ({self.samples}) must be >= 1 and n_edges ({self.n_edges}) >= 3",
                field="samples",
            )
        if not (self.mu > 0 and 0.0 < self.p_min <= 1.0 and self.tare_s >= 0.0):
            raise ConfigError(
                f"need mu > 0 ({self.mu}), p_min in (0, 1] ({self.p_min}), tare_s >= 0 "
                f"({self.tare_s})",
                field="mu",
            )


@dataclass(frozen=True)
class TouchBound:
    """The bound of one touch over D noise draws: truth the true region (`UNMAPPED`: none);
    names (R,) the regions the probabilities are over; probs (D, R) their posterior
    probabilities per draw; snap_m the distance the true point was moved to a sample [m];
    p_min: the probability an action needs."""

    truth: str
    names: tuple[str, ...]
    probs: FloatArray
    snap_m: float
    p_min: float

    @property
    def best(self) -> list[str]:
        """The most probable region per draw."""
        return [self.names[int(k)] for k in np.argmax(self.probs, axis=1)]

    @property
    def p_best(self) -> FloatArray:
        """The largest region probability per draw, (D,)."""
        out: FloatArray = np.max(self.probs, axis=1)
        return out

    @property
    def p_true(self) -> FloatArray:
        """The true region's probability per draw, (D,)."""
        out: FloatArray = self.probs[:, self.names.index(self.truth)]
        return out

    @property
    def p_mapped(self) -> FloatArray:
        """The largest probability of a region of the map (`UNMAPPED` left out), (D,)."""
        keep = [i for i, n in enumerate(self.names) if n != UNMAPPED]
        out: FloatArray = np.max(self.probs[:, keep], axis=1)
        return out

    @property
    def right(self) -> float:
        """Share of draws where the right outcome is possible: the true region reaches p_min
        (its action fires), or for a touch off every region, no region does (none fires)."""
        if self.truth == UNMAPPED:
            return float(np.mean(self.p_mapped < self.p_min))
        return float(np.mean(self.p_true >= self.p_min))

    @property
    def best_wrong(self) -> float:
        """Share of draws where the most probable region is not the true one."""
        return float(np.mean([b != self.truth for b in self.best]))

    @property
    def sure_wrong(self) -> float:
        """Share of draws where a wrong region of the map reaches p_min: a wrong action even
        for the ideal estimator (the torques of a touch there look like this one's). The
        unmapped surface reaching p_min fires nothing, so it is not counted."""
        others = [i for i, n in enumerate(self.names) if n not in (UNMAPPED, self.truth)]
        if not others:
            return 0.0
        return float(np.mean(np.max(self.probs[:, others], axis=1) >= self.p_min))


class DecisionBound:
    """The posterior over a robot's surface of a touch's exact torques plus sensor noise.

    classifier: the region map bound to the robot (`RegionLookup`); q: the posture (n,)
    [rad] (a standing robot's: its stance, which the legs' wrench map needs); sensor: the
    joint sensors (`SensorFigures`);
    tau_rest: the torques at rest (n,) [Nm] (sizes the load-proportional noise; None: 0);
    rate_hz: the sensor rate (the frames of the tare window); n_frames: the frames of a press
    the measurement is averaged over (its white noise falls as 1/n_frames); model_sigma: a
    model error (nz,) [z units] that averaging does not take away (None: the model is
    exact); options: `BoundOptions`."""

    def __init__(
        self,
        classifier: RegionLookup,
        q: FloatArray,
        *,
        sensor: SensorFigures,
        rate_hz: float,
        n_frames: int = 1,
        tau_rest: FloatArray | None = None,
        model_sigma: FloatArray | None = None,
        options: BoundOptions | None = None,
    ) -> None:
        self.classifier = classifier
        self.robot: RobotModel = classifier.model
        self.options = o = options or BoundOptions()
        self.q = np.asarray(q, dtype=np.float64).reshape(-1)
        if self.q.shape != (self.robot.n,) or rate_hz <= 0:
            raise ConfigError(
                f"q must be ({self.robot.n},), got {self.q.shape}; rate_hz > 0, got {rate_hz}",
                field="q",
            )
        self.rate_hz = float(rate_hz)
        robot = self.robot
        self.points = robot.sample_surface(o.samples, rng=np.random.default_rng([o.seed, 5113]))
        self.candidates = CandidateSet.from_points(self.points)
        self.names: tuple[str, ...] = (*classifier.map.names, UNMAPPED)
        self.p_base = np.array([robot.point_base(p.link, p.p_link, self.q) for p in self.points])
        self.region = self._regions(self.p_base, self.points)
        self._geo, lmap, bmap, self._subsets, self._refiner = self._measurement()
        rest = np.zeros(robot.n) if tau_rest is None else np.abs(np.asarray(tau_rest, np.float64))
        sig_tau = np.sqrt(
            sensor.tau_noise**2 + (sensor.tau_noise_rel * rest) ** 2 + sensor.tau_resolution**2 / 12
        )
        #: the white noise of one frame's measurement, (nz, nz) [z units²]
        self.frame_cov = (lmap * sig_tau**2) @ lmap.T + (bmap * sensor.q_noise**2) @ bmap.T
        #: log prior (M,) over the samples (uniform: area-uniform samples, a uniform surface)
        self.log_prior = np.zeros(len(self.candidates))
        self._set_noise(n_frames, model_sigma)

    def with_noise(self, *, n_frames: int, model_sigma: FloatArray | None = None) -> DecisionBound:
        """This bound (sharing its samples and geometry) for another press length or model
        error (see the class doc)."""
        out = object.__new__(DecisionBound)
        out.__dict__.update(self.__dict__)
        out._set_noise(n_frames, model_sigma)
        return out

    def _set_noise(self, n_frames: int, model_sigma: FloatArray | None) -> None:
        """The press's noise covariance, its whitening and the whitened cone fits."""
        if n_frames < 1:
            raise ConfigError(f"n_frames must be >= 1, got {n_frames}", field="n_frames")
        self.n_frames = int(n_frames)
        cov = self.frame_cov * self._frame_factor()
        if model_sigma is not None:
            ms = np.asarray(model_sigma, dtype=np.float64).reshape(-1)
            if ms.shape != (cov.shape[0],) or not np.all(ms >= 0):
                raise ConfigError(
                    f"model_sigma must be ({cov.shape[0]},) >= 0, got {ms.shape}",
                    field="model_sigma",
                )
            cov = cov + np.diag(ms**2)
        cov = cov + 1e-12 * np.trace(cov) * np.eye(cov.shape[0])
        #: the noise of the measurement of one press, (nz, nz) [z units²], and its Cholesky
        #: factor
        self.cov = cov
        self.chol = np.linalg.cholesky(cov)
        self._white = np.linalg.inv(self.chol)
        geo = self._geo
        aw = geo.a @ self._white.T  # (1, M, K, nz): whitened per unit force along each edge
        # the live refiner's cone NNLS (independent active sets, exact at a press's noise)
        self.cones = PreparedCones(
            CandidateGeometry(aw, geo.p_base, geo.e_base), None, self._subsets
        )
        self._all = np.arange(aw.shape[1])

    def _measurement(
        self,
    ) -> tuple[CandidateGeometry, FloatArray, FloatArray, list[list[int]], FloatingRefiner | None]:
        """The candidates' geometry in measurement space, the maps z = L Δτ + B Δq, the
        cone NNLS's active sets and (standing robot) the refiner whose model it is."""
        robot, o = self.robot, self.options
        if robot.floating_base:
            nz = 6 + robot.n - len({j for leg in _feet(robot) for j in leg})
            cfg = replace(FLOATING_DEFAULT, mu=o.mu, n_edges=o.n_edges)
            ref = FloatingRefiner(
                robot, self.candidates, kind="wrench", scale=np.ones(nz), config=cfg
            )
            lmap, bmap = ref.maps(self.q)
            return ref.geometry(self.q), lmap, bmap, ref.subsets, ref
        loc = ModelBasedLocalizer(robot, self.candidates, mu=o.mu, n_edges=o.n_edges)
        n = robot.n
        return loc.geometry(self.q[None]), np.eye(n), np.zeros((n, n)), loc.subsets, None

    def _regions(self, p_base: FloatArray, points: list[SurfacePoint]) -> NDArray[np.int64]:
        """The index into `names` of each point's region (its own face label)."""
        labels = [self.robot.region_of(p.link, p.p_link, p.normal_link) for p in points]
        found = self.classifier.classify_many(p_base, self.q, labels)
        return np.array(
            [len(self.names) - 1 if r is None else self.names.index(r.name) for r in found],
            dtype=np.int64,
        )

    def snap(self, point: SurfacePoint) -> tuple[int, float]:
        """The sample nearest `point` on its link, with a normal within 45° of its normal:
        index and distance [m]."""
        c = self.candidates
        if point.link not in c.links:
            raise ConfigError(
                f"link {point.link!r} has no surface sample; links: {', '.join(c.links)}",
                field="link",
            )
        n = np.asarray(point.normal_link, dtype=np.float64)
        n = n / max(float(np.linalg.norm(n)), 1e-12)
        nn = c.n_link / np.linalg.norm(c.n_link, axis=1, keepdims=True)
        ok = (c.link_index == c.links.index(point.link)) & (nn @ n > np.cos(np.pi / 4))
        if not np.any(ok):
            ok = c.link_index == c.links.index(point.link)
        idx = np.flatnonzero(ok)
        d = np.linalg.norm(c.p_link[idx] - np.asarray(point.p_link, np.float64), axis=1)
        k = int(np.argmin(d))
        return int(idx[k]), float(d[k])

    def truth(self, index: int, f_link: FloatArray) -> FloatArray:
        """The exact measurement z (nz,) of force f_link (3,) [N] on the robot (link frame) at
        sample `index`."""
        sp = self.points[index]
        r_bl, _ = self.robot.link_pose(sp.link, self.q)
        f_base = r_bl @ np.asarray(f_link, dtype=np.float64)
        if self._refiner is not None:
            return self._refiner.truth(self.q, sp.link, self.p_base[index], f_base, self.q)
        jac = self.robot.point_jacobian(sp.link, sp.p_link, self.q)
        out: FloatArray = -jac.T @ f_base
        return out

    def _frame_factor(self) -> float:
        """The variance factor of a tared torque averaged over n_frames, the tare window's
        noise included: 1/n_frames + 1/n_tare."""
        n_tare = max(1, round(self.options.tare_s * self.rate_hz))
        return 1.0 / self.n_frames + (1.0 / n_tare if self.options.tare_s > 0 else 0.0)

    def posterior(self, z: FloatArray) -> FloatArray:
        """p(sample | z) (B, M) for measurements z (B, nz) of one press each; every row sums
        to 1."""
        zw = np.atleast_2d(np.asarray(z, dtype=np.float64)) @ self._white.T
        res2 = np.stack([self.cones.fits(zb, self._all).res2[0] for zb in zw])
        logp = -0.5 * res2 + self.log_prior
        p = np.exp(logp - logp.max(axis=1, keepdims=True))
        out: FloatArray = p / p.sum(axis=1, keepdims=True)
        return out

    def with_prior(self, weights: FloatArray) -> DecisionBound:
        """This bound with a prior over the samples other than the uniform one: weights (M,)
        >= 0, relative (e.g. each region as likely as any other, whatever its area)."""
        w = np.asarray(weights, dtype=np.float64).reshape(-1)
        if w.shape != (len(self.candidates),) or not np.all(w >= 0) or not w.sum() > 0:
            raise ConfigError(
                f"prior weights must be ({len(self.candidates)},) >= 0 with a positive sum, "
                f"got shape {w.shape}",
                field="weights",
            )
        out = object.__new__(DecisionBound)
        out.__dict__.update(self.__dict__)
        with np.errstate(divide="ignore"):
            out.log_prior = np.log(w / w.sum())
        return out

    def region_probs(self, post: FloatArray) -> FloatArray:
        """The posterior's probability of every region of `names`, (B, R)."""
        post = np.atleast_2d(post)
        out = np.zeros((post.shape[0], len(self.names)))
        for r in range(len(self.names)):
            out[:, r] = post[:, self.region == r].sum(axis=1)
        return out

    def bound(
        self, point: SurfacePoint, f_link: FloatArray, *, draws: int, rng: np.random.Generator
    ) -> TouchBound:
        """The bound of a touch with force f_link (3,) [N] (on the robot, link frame) at
        `point` (snapped to a sample), over `draws` draws of the noise of a press."""
        k, dist = self.snap(point)
        z = self.truth(k, f_link)
        zs = z[None] + rng.standard_normal((draws, z.shape[0])) @ self.chol.T
        probs = self.region_probs(self.posterior(zs))
        return TouchBound(
            self.names[int(self.region[k])], self.names, probs, dist, self.options.p_min
        )


def normal_force(point: SurfacePoint, force_n: float) -> FloatArray:
    """A force of force_n [N] on the robot along the point's inward normal, link frame (3,)."""
    n = np.asarray(point.normal_link, dtype=np.float64)
    out: FloatArray = -force_n * n / max(float(np.linalg.norm(n)), 1e-12)
    return out


def _feet(robot: RobotModel) -> tuple[tuple[int, ...], ...]:
    from .leg_wrench import find_feet

    return tuple(tuple(int(j) for j in leg) for leg in find_feet(robot).joints)
