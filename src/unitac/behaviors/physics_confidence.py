"""Region probabilities from the physics of this touch: the refiner's posterior per region.

`unitac.models.refine.select` scores, per contact frame, every surface candidate within its
radius of the network's estimate p̂: cost_i = r_i²/(1 + γ²‖τ‖²) + ‖p_i − p̂‖²/s², r_i² the
whitened residual of the candidate's cone NNLS fit to this frame's torques. So
exp(−cost_i/2T), normalised over the candidates, is a posterior over the contact point given
this frame's torques and the network's estimate (`unitac.models.refine.Posterior`), sharp
where the torques pin the contact down (FR3's hand: 7 torques at 0.005 Nm noise) and wide
where they do not (links near the base, lines of action). `PhysicsConfidence`:

1. takes the posterior of the frame being decided from the live sensor
   (`TouchSensor.posterior`, the same frame's estimate);
2. classifies each candidate by the region map at the posture, with its face label (the
   robot's ``region_of`` of the bundle's surface sample);
3. a region's probability is its candidates' weight, mixed with the residual-transfer
   confidence (`RegionConfidence`): p = w p_phys + (1 − w) p_res;
4. where the refiner fell back (small torque, ambiguous physics, no candidate in the radius)
   it is the residual-transfer confidence alone;
5. optionally (``scope: whole``) the physics term is the posterior over *every* surface
   candidate instead (`unitac.models.refine.WholePosterior`: uniform prior, no network
   prior), and (``veto``) a region that posterior makes implausible (< `veto` at
   `veto_temperature`) gets probability 0 whatever the mixture says: a touch whose torques no
   push on the arm could give is never acted on as the arm, wherever the network put it;
6. optionally (``pool: log``, session 18) where the refiner chose a point the two are
   combined as independent evidence instead of mixed: p(R) ∝ p_res(R)^a · p_phys(R)^b over
   the map's regions and "no region", each member floored at ε (`log_pool`), so that two
   members that agree give a surer p than either, which a linear pool never can.

The temperature T, the weight w and the veto's temperature are fitted on held-out touches
(`fit_physics`, `fit_veto`: the calibration-only recordings, never the scenarios that measure
the behaviours) and stored in the bundle (config ``physics_confidence``). A bundle without
that section, or a sensor without a refiner, decides with `RegionConfidence` as before
(`bundle_confidence`); a section without ``scope`` and ``veto`` (older bundles) reads as the
radius posterior without a veto, one without ``pool`` as the linear mixture.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..errors import BundleError, ConfigError
from ..runtime.confidence import Calibration, HeldOutPairs, auto_k, certainty_of
from ..types import FloatArray
from .confidence import RegionConfidence, press_decisions, true_regions
from .decision_map import DEFAULT_Z, MIN_PRESSES, DecisionMap, fit_decision_map
from .regions import RegionClassifier

#: the bundle config key of `PhysicsConfig`
CONFIG_KEY = "physics_confidence"


class Posterior(Protocol):
    """The refiner's posterior of one frame (`unitac.models.refine.Posterior`, or the
    `unitac.models.refine.WholePosterior` over every candidate attached to it as ``whole``;
    behaviours know nothing of models): index (M,) candidates, p_base (M, 3) [m], cost (M,),
    used."""

    @property
    def index(self) -> NDArray[np.int64]: ...
    @property
    def p_base(self) -> FloatArray: ...
    @property
    def cost(self) -> FloatArray: ...
    @property
    def used(self) -> bool: ...
    def weights(self, temperature: float = 1.0) -> FloatArray: ...


#: the temperatures `fit_veto` tries for the veto's whole posterior (1: the refiner's cost)
VETO_TEMPERATURES = (1.0, 2.0, 4.0, 8.0, 16.0)
#: the largest share of held-out frames whose true region `fit_veto` lets the veto remove
MAX_FALSE_VETO = 0.01
#: the veto `fit_on_frames` fits by default (`unitac calibrate --calib-only`, `unitac demo`):
#: none. Asked for (`unitac calibrate --veto 0.01`), a region the whole posterior gives less
#: than that is not acted on. Measured (docs/behaviors.md, session 15): at 0.01 it lowers the
#: log loss on the calibration-only touches (FR3 0.3919 -> 0.3902, Spot 0.8601 -> 0.8236) and
#: vetoes at most 0.6 % of true regions on robot instance 1, but it changed no decision on the
#: tuning seeds or on instance 1, worsened Spot's reliability there (ECE 0.119 -> 0.175) and
#: made the demo's fit ~50 s of CPU and ~6 GB of memory dearer, so it is off by default
DEFAULT_VETO = 0.0


def whole_of(post: Posterior | None) -> Posterior | None:
    """The posterior over every candidate attached to a frame's posterior (None: none)."""
    return None if post is None else getattr(post, "whole", None)


def vetoed(probs: Mapping[str, float], whole: Mapping[str, float], veto: float) -> dict[str, float]:
    """`probs` less the regions the whole posterior's region probabilities `whole` give less
    than `veto` (their probability becomes 0: never acted on)."""
    return {k: v for k, v in probs.items() if whole.get(k, 0.0) >= veto}


#: the posterior of the frame whose estimate is the given point (3,) [m], or None
#: (`unitac.runtime.estimator.TouchSensor.posterior`)
PosteriorSource = Callable[[FloatArray], Posterior | None]


#: the physics posteriors `PhysicsConfig.scope` chooses among: the refiner's candidates in its
#: radius of the network's estimate (with its prior), or every surface candidate
SCOPES = ("radius", "whole")

#: what a decided frame uses where the refiner fell back (its disc ambiguous, or missing the
#: physics: `unitac.models.refine_floating.OUTSIDE_MARGIN`): ``residual`` the residual transfer
#: alone (bundles fitted before session 16), ``whole`` the whole posterior mixed with it
FALLBACKS = ("residual", "whole")
#: what `fit_physics` records: on the tuning seeds 3-5 it turned Spot's one wrong action (a
#: gripper touch decided `arm` from the residual transfer alone, where the physics over every
#: candidate said gripper) into a miss and changed no other touch (docs/results.md, session 16 H3)
DEFAULT_FALLBACK = "whole"


#: how `PhysicsConfidence` combines the physics with the residual transfer where the refiner
#: chose a point: ``linear`` w p_phys + (1 − w) p_res (bundles before session 18), ``log`` the
#: log-linear pool p ∝ p_res^a p_phys^b (`log_pool`, fitted by `fit_log_pool`)
POOLS = ("linear", "log")


@dataclass(frozen=True)
class PhysicsConfig:
    """temperature: T of exp(−cost/2T) (> 0; 1: the refiner's own cost); weight: w of the
    physics in [0, 1] (0: the residual transfer alone); min_weight: candidates lighter than
    this share of the posterior are not classified (their weight stays "no region").

    scope: the physics posterior mixed in (`SCOPES`): ``radius`` the refiner's, over the
    candidates within its radius of the network's estimate, used only where the refiner
    chose a point; ``whole`` the `unitac.models.refine.WholePosterior` over every surface
    candidate (uniform prior), used wherever the torque is large enough to refine.
    veto: act on a region only if the whole posterior at `veto_temperature` (1: the
    refiner's model-error whitening) gives it at least this probability (0: no veto): a
    region the torques make implausible (a touch with no arm-joint torque on the arm) gets
    probability 0 (`fit_veto` chooses the temperature on held-out touches).
    fallback: where the refiner fell back (`FALLBACKS`), the residual transfer alone or mixed
    with the whole posterior (at `temperature`, weight `weight`).
    tight_weight, tight_certainty: the physics weight by the frame's certainty
    (`unitac.runtime.confidence.certainty_of` of its posterior: log of the spread [m]): a
    frame whose certainty is <= `tight_certainty` (a tight posterior the refiner used) mixes
    the physics at `tight_weight` instead of `weight` (`fit_certainty_weight`); None: `weight`
    everywhere (bundles before session 17 H4: as before).
    pool: `POOLS`; with ``log``, where the primary physics posterior (`scope`) is used, the
    region probabilities are `log_pool` of the physics at `pool_temperature` and the residual
    transfer with exponents `pool_residual` (a) and `pool_physics` (b) and floor `pool_floor`
    (ε); `pool_physics` 0: the residual transfer alone. Elsewhere (the refiner fell back)
    everything is as with ``linear``: the residual transfer alone, or with ``fallback:
    whole`` mixed linearly at `temperature`, `weight`. Not with `tight_weight`."""

    temperature: float = 1.0
    weight: float = 1.0
    min_weight: float = 1e-4
    scope: str = "radius"
    veto: float = 0.0
    veto_temperature: float = 1.0
    fallback: str = "residual"
    tight_weight: float | None = None
    tight_certainty: float = 0.0
    pool: str = "linear"
    pool_residual: float = 1.0
    pool_physics: float = 1.0
    pool_temperature: float = 1.0
    pool_floor: float = 0.01
    version: int = 1

    def __post_init__(self) -> None:
        if not self.temperature > 0:
            raise ConfigError(f"must be > 0, got {self.temperature}", field="temperature")
        if self.scope not in SCOPES:
            raise ConfigError(f"unknown scope {self.scope!r}; valid: {list(SCOPES)}", field="scope")
        if self.fallback not in FALLBACKS:
            raise ConfigError(
                f"unknown fallback {self.fallback!r}; valid: {list(FALLBACKS)}", field="fallback"
            )
        if not 0.0 <= self.veto < 1.0:
            raise ConfigError(f"must be in [0, 1), got {self.veto}", field="veto")
        if not self.veto_temperature > 0:
            raise ConfigError(f"must be > 0, got {self.veto_temperature}", field="veto_temperature")
        if not 0.0 <= self.weight <= 1.0:
            raise ConfigError(f"must be in [0, 1], got {self.weight}", field="weight")
        if self.tight_weight is not None and not 0.0 <= self.tight_weight <= 1.0:
            raise ConfigError(f"must be in [0, 1], got {self.tight_weight}", field="tight_weight")
        if not 0.0 <= self.min_weight < 1.0:
            raise ConfigError(f"must be in [0, 1), got {self.min_weight}", field="min_weight")
        self._check_pool()
        if self.version != 1:
            raise ConfigError(f"unknown version {self.version}; valid: 1", field="version")

    def _check_pool(self) -> None:
        if self.pool not in POOLS:
            raise ConfigError(f"unknown pool {self.pool!r}; valid: {list(POOLS)}", field="pool")
        for name in ("pool_residual", "pool_physics"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0.0):
                raise ConfigError(f"must be a finite number >= 0, got {v}", field=name)
        if not self.pool_temperature > 0:
            raise ConfigError(f"must be > 0, got {self.pool_temperature}", field="pool_temperature")
        if not 0.0 < self.pool_floor < 1.0:
            raise ConfigError(f"must be in (0, 1), got {self.pool_floor}", field="pool_floor")
        if self.pool == "log" and self.tight_weight is not None:
            raise ConfigError(
                "the log pool has no weight by certainty (tight_weight must be null)",
                field="pool",
            )

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @property
    def by_certainty(self) -> bool:
        """Whether the physics weight depends on the frame's certainty."""
        return self.tight_weight is not None

    def weight_for(self, certainty: float | None) -> float:
        """The physics weight of a frame of this certainty (log spread; None: unknown, or
        the weight does not depend on it): `tight_weight` where <= `tight_certainty`."""
        if self.tight_weight is None or certainty is None or certainty > self.tight_certainty:
            return self.weight
        return self.tight_weight

    @staticmethod
    def from_json(doc: Any, *, source: str = CONFIG_KEY) -> PhysicsConfig:
        """Read `to_json`'s object (extra keys of a fit report are allowed under ``fit``); a
        one-line `BundleError` naming the key otherwise."""
        if not isinstance(doc, dict):
            raise BundleError(f"{source}: must be an object, got {type(doc).__name__}")
        valid = set(PhysicsConfig.__dataclass_fields__)
        unknown = sorted(set(doc) - valid - {"fit"})
        if unknown:
            raise BundleError(f"{source}: unknown key {unknown[0]!r}; valid keys: {sorted(valid)}")
        try:
            return PhysicsConfig(**{k: v for k, v in doc.items() if k in valid})
        except (ConfigError, TypeError) as e:
            raise BundleError(f"{source}: {e}") from None


def candidate_labels(bundle: Any) -> NDArray[np.object_]:
    """The face label (the robot's ``region_of``) of each of a bundle's surface samples, the
    refiner's candidates, (M,)."""
    robot = bundle.robot_model()
    cs = bundle._surface()
    return np.array(
        [
            robot.region_of(cs.links[int(li)], p, n)
            for li, p, n in zip(cs.link_index, cs.p_link, cs.n_link, strict=True)
        ],
        dtype=object,
    )


def physics_probs(
    classifier: RegionClassifier,
    posterior: Posterior,
    q: FloatArray,
    labels: NDArray[np.object_],
    *,
    temperature: float = 1.0,
    min_weight: float = 1e-4,
) -> dict[str, float]:
    """Region -> probability of the posterior's candidates at temperature T (sum <= 1): each
    candidate classified by the map at posture q (n,) [rad] with its label (labels: per
    candidate index). Candidates below `min_weight` are left out (their weight: no region)."""
    w = posterior.weights(temperature)
    keep = np.flatnonzero(w >= min_weight)
    if keep.size == 0:
        return {}
    found = classifier.classify_many(
        posterior.p_base[keep], q, [str(x) for x in labels[posterior.index[keep]]]
    )
    out: dict[str, float] = {}
    for r, wi in zip(found, w[keep], strict=True):
        if r is not None:
            out[r.name] = out.get(r.name, 0.0) + float(wi)
    return out


def mix(phys: Mapping[str, float], res: Mapping[str, float], weight: float) -> dict[str, float]:
    """w phys + (1 − w) res, region by region (each sums to <= 1, so does the mixture)."""
    out = {k: weight * v for k, v in phys.items()}
    for k, v in res.items():
        out[k] = out.get(k, 0.0) + (1.0 - weight) * v
    return out


def log_pool(
    phys: Mapping[str, float],
    res: Mapping[str, float],
    names: Sequence[str],
    *,
    a: float,
    b: float,
    floor: float,
) -> dict[str, float]:
    """The log-linear pool of two region distributions: p(R) ∝ max(p_res(R), ε)^a ·
    max(p_phys(R), ε)^b over the regions `names` (and any other key of either) and "no
    region" (each member's 1 − Σ, clipped at 0), normalised over those classes; returned
    without "no region" (sum < 1, the rest is "no region"). The floor ε keeps a member's zero
    from vetoing a class alone, and caps the largest p at 1 / (1 + K ε^(a+b)) over K other
    classes. a = 1, b = 0: the residual transfer up to its floor."""
    keys = list(dict.fromkeys([*names, *res, *phys]))
    pr = np.array([res.get(k, 0.0) for k in keys] + [1.0 - sum(res.values())])
    pp = np.array([phys.get(k, 0.0) for k in keys] + [1.0 - sum(phys.values())])
    lg = a * np.log(np.maximum(pr, floor)) + b * np.log(np.maximum(pp, floor))
    v = np.exp(lg - np.max(lg))
    v /= np.sum(v)
    return {k: float(x) for k, x in zip(keys, v[:-1], strict=True)}


class PhysicsConfidence:
    """Region probabilities from the refiner's posterior of the frame being decided, mixed
    with the residual transfer `fallback` (see the module docstring).

    classifier: the region map bound to the robot; fallback: the residual-transfer
    confidence (also used alone where the refiner fell back); labels: the face label of each
    refiner candidate (`candidate_labels`); source: the posterior of the frame whose estimate
    is the given point (`TouchSensor.posterior`)."""

    def __init__(
        self,
        classifier: RegionClassifier,
        fallback: RegionConfidence,
        *,
        labels: NDArray[np.object_],
        source: PosteriorSource,
        config: PhysicsConfig | None = None,
    ) -> None:
        self.classifier = classifier
        self.fallback = fallback
        self.labels = labels
        self.source = source
        self.config = PhysicsConfig() if config is None else config
        #: decided frames that used the physics / fell back to the residual transfer
        self.used = 0
        self.fell_back = 0
        #: decided frames that the veto checked
        self.vetoes = 0

    def region_probs(
        self, point: FloatArray, q: FloatArray, label: str | None = None
    ) -> Mapping[str, float]:
        """point: estimate (3,) [m] base frame; q: (n,) [rad]; label: the sensor's label
        (unused). Returns region -> probability (sum <= 1)."""
        post = self.source(np.asarray(point, dtype=np.float64))
        return self.probs_of(post, point, q)

    def probs_of(
        self, post: Posterior | None, point: FloatArray, q: FloatArray
    ) -> Mapping[str, float]:
        """`region_probs` of an estimate (3,) [m] given its frame's posterior (None: none)."""
        cfg = self.config
        qv = np.asarray(q, dtype=np.float64)
        whole = whole_of(post)
        primary = whole if cfg.scope == "whole" else post
        phys_post = primary
        if (phys_post is None or not phys_post.used) and cfg.fallback == "whole":
            phys_post = whole  # the refiner fell back: the physics over every candidate
        # the residual transfer's neighbours by this frame's certainty too, where fitted
        need = self.fallback.calibration.uses_certainty or cfg.by_certainty
        c_frame = certainty_of(post) if need else None
        cert = c_frame if self.fallback.calibration.uses_certainty else None
        # the weight by certainty only where the refiner chose a point from a tight posterior
        w = cfg.weight_for(c_frame if post is not None and post.used else None)
        pooled = cfg.pool == "log" and phys_post is primary
        if pooled:
            w = 1.0 if cfg.pool_physics > 0.0 else 0.0  # b = 0: the residual transfer alone
        if phys_post is None or not phys_post.used or w == 0.0:
            self.fell_back += 1
            out: Mapping[str, float] = self.fallback.region_probs(point, qv, certainty=cert)
        elif pooled:
            self.used += 1
            out = log_pool(
                self._probs(phys_post, qv, cfg.pool_temperature),
                self.fallback.region_probs(point, qv, certainty=cert),
                [r.name for r in self.classifier.map.regions],
                a=cfg.pool_residual,
                b=cfg.pool_physics,
                floor=cfg.pool_floor,
            )
        else:
            self.used += 1
            phys = self._probs(phys_post, qv, cfg.temperature)
            out = (
                phys
                if w >= 1.0
                else mix(phys, self.fallback.region_probs(point, qv, certainty=cert), w)
            )
        if cfg.veto > 0.0 and whole is not None:
            self.vetoes += 1
            out = vetoed(out, self._probs(whole, qv, cfg.veto_temperature), cfg.veto)
        return out

    def _probs(self, post: Posterior, q: FloatArray, temperature: float) -> dict[str, float]:
        return physics_probs(
            self.classifier,
            post,
            q,
            self.labels,
            temperature=temperature,
            min_weight=self.config.min_weight,
        )


def bundle_confidence(
    bundle: Any, classifier: RegionClassifier, fallback: RegionConfidence, sensor: Any
) -> RegionConfidence | PhysicsConfidence:
    """The region confidence a bundle's sensor decides with: `PhysicsConfidence` when the
    bundle records one (config ``physics_confidence``) and the sensor refines (its refiner
    is then asked for posteriors), else `fallback` (old bundles: as before)."""
    doc = bundle.config.get(CONFIG_KEY)
    refiner = getattr(sensor, "refiner", None)
    if doc is None or refiner is None or not hasattr(refiner, "posterior"):
        return fallback
    cfg = PhysicsConfig.from_json(doc, source=f"bundle config {CONFIG_KEY!r}")
    refiner.posterior = True
    refiner.whole = cfg.scope == "whole" or cfg.veto > 0.0 or cfg.fallback == "whole"
    return PhysicsConfidence(
        classifier, fallback, labels=candidate_labels(bundle), source=sensor.posterior, config=cfg
    )


@dataclass(frozen=True)
class PhysicsFrames:
    """Held-out decision frames for fitting: per frame the posterior (None: the refiner gave
    none), the estimate (3,) [m], the posture (n,) [rad], the residual-transfer probabilities
    and the true region (None: no region); press (M,) the press of each frame; age (M,) [s]
    the time since the sensor's onset of the press (None: unknown; then the fit cannot replay
    the dispatcher)."""

    posterior: Sequence[Posterior | None]
    p_est: FloatArray
    q: FloatArray
    residual: Sequence[Mapping[str, float]]
    truth: Sequence[str | None]
    press: NDArray[np.int64]
    age: FloatArray | None = None


#: the temperatures and weights `fit_physics` tries. The weight stops at 0.5: then a region
#: reaches the dispatcher's 0.9 only where the physics and the held-out errors both give it
#: >= 0.8 (neither alone makes a touch sure). Measured (docs/behaviors.md, session 14): the
#: log loss alone took 0.75 for Spot, which acted wrongly on 3 of 246 tuning touches (1.2 %)
TEMPERATURES = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0)
WEIGHTS = (0.0, 0.25, 0.5)

#: thresholds at which `fit_physics` may replay the dispatcher (off by default: on 6 frames
#: per press the replay's wrong counts move by 1-3 presses between neighbouring configs, and
#: requiring no more than the residual transfer's took FR3's gain away; docs/behaviors.md)
GATES = (0.85, 0.9, 0.95)


#: one frame's candidates classified (`classify_candidates`): the map's region names and per
#: candidate the index of its region among them (-1: none)
Classified = tuple[tuple[str, ...], NDArray[np.int64]]


def classify_frames(
    classifier: RegionClassifier,
    frames: PhysicsFrames,
    labels: NDArray[np.object_],
    *,
    max_temperature: float | None,
    min_weight: float = 1e-4,
) -> list[tuple[Classified | None, Classified | None]]:
    """Per frame, its radius posterior's and its whole posterior's candidates classified
    (None: no such posterior, or a radius one the refiner did not use). Of a whole posterior
    only the candidates that can weigh `min_weight` at some temperature <= `max_temperature`
    (cost − min cost <= 2 T ln(1/min_weight)) are classified, the others are -1 (None: whole
    posteriors are not classified)."""
    out: list[tuple[Classified | None, Classified | None]] = []
    for post, q in zip(frames.posterior, frames.q, strict=True):
        rad = (
            None
            if post is None or not post.used
            else classify_candidates(classifier, post, q, labels)
        )
        whole = whole_of(post)
        wcl = None
        if whole is not None and max_temperature is not None:
            cost = whole.cost
            keep = np.flatnonzero(
                cost - np.min(cost) <= 2.0 * max_temperature * np.log(1 / min_weight)
            )
            names = tuple(r.name for r in classifier.map.regions)
            idx = np.full(cost.size, -1, dtype=np.int64)
            found = classifier.classify_many(
                whole.p_base[keep], q, [str(x) for x in labels[whole.index[keep]]]
            )
            idx[keep] = [-1 if r is None else names.index(r.name) for r in found]
            wcl = (names, idx)
        out.append((rad, wcl))
    return out


def _whole_temperature(
    scope: str,
    temperatures: Sequence[float],
    veto: float,
    veto_temperatures: Sequence[float],
    fallback: str = "residual",
) -> float | None:
    """The largest temperature the whole posteriors are read at (None: not read)."""
    mixed = scope == "whole" or fallback == "whole"
    ts = [*(temperatures if mixed else ()), *(veto_temperatures if veto > 0 else ())]
    return max(ts) if ts else None


def _sums(
    post: Posterior, c: Classified, temperature: float, min_weight: float
) -> dict[str, float]:
    """Region -> weight of a classified posterior at temperature T."""
    w = post.weights(temperature)
    w = np.where(w >= min_weight, w, 0.0)
    hit = c[1] >= 0
    sums = np.bincount(c[1][hit], weights=w[hit], minlength=len(c[0]))
    return {n: float(v) for n, v in zip(c[0], sums, strict=True) if v > 0.0}


def frame_probs(
    classifier: RegionClassifier,
    frames: PhysicsFrames,
    labels: NDArray[np.object_],
    config: PhysicsConfig,
    *,
    classified: Sequence[tuple[Classified | None, Classified | None]] | None = None,
    certainties: Sequence[float] | None = None,
) -> list[Mapping[str, float]]:
    """`PhysicsConfidence.probs_of` of every frame, from its stored residual probabilities
    (the same numbers, up to the candidates `classify_frames` leaves out). classified:
    `classify_frames` of the frames, to try many configs without classifying again;
    certainties: `frame_certainties` of the frames (computed where the weight needs them)."""
    cfg = config
    if certainties is None and cfg.by_certainty:
        certainties = frame_certainties(frames)
    if classified is None:
        t_max = _whole_temperature(
            cfg.scope, [cfg.temperature], cfg.veto, [cfg.veto_temperature], cfg.fallback
        )
        classified = classify_frames(
            classifier, frames, labels, max_temperature=t_max, min_weight=cfg.min_weight
        )
    out: list[Mapping[str, float]] = []
    for i, (post, res, (c_rad, c_whole)) in enumerate(
        zip(frames.posterior, frames.residual, classified, strict=True)
    ):
        tight = certainties is not None and post is not None and post.used
        w = cfg.weight_for(certainties[i] if tight and certainties is not None else None)
        whole = whole_of(post)
        phys_post, c = (whole, c_whole) if cfg.scope == "whole" else (post, c_rad)
        primary = phys_post
        if (phys_post is None or not phys_post.used) and cfg.fallback == "whole":
            phys_post, c = whole, c_whole
        pooled = cfg.pool == "log" and phys_post is primary
        if pooled:
            w = 1.0 if cfg.pool_physics > 0.0 else 0.0
        p: Mapping[str, float] = res
        if phys_post is not None and phys_post.used and c is not None and w > 0.0 and pooled:
            phys = _sums(phys_post, c, cfg.pool_temperature, cfg.min_weight)
            p = log_pool(
                phys, res, c[0], a=cfg.pool_residual, b=cfg.pool_physics, floor=cfg.pool_floor
            )
        elif phys_post is not None and phys_post.used and c is not None and w > 0.0:
            phys = _sums(phys_post, c, cfg.temperature, cfg.min_weight)
            p = mix(phys, res, w) if w < 1.0 else phys
        if cfg.veto > 0.0 and whole is not None and c_whole is not None:
            p = vetoed(p, _sums(whole, c_whole, cfg.veto_temperature, cfg.min_weight), cfg.veto)
        out.append(p)
    return out


def frame_certainties(frames: PhysicsFrames) -> list[float]:
    """`certainty_of` each frame's posterior (log spread [m]; no posterior: the largest)."""
    return [certainty_of(p) for p in frames.posterior]


def classify_candidates(
    classifier: RegionClassifier,
    posterior: Posterior,
    q: FloatArray,
    labels: NDArray[np.object_],
) -> Classified:
    """Every candidate of a posterior classified at posture q: (the map's region names, per
    candidate the index of its region among them, -1: none)."""
    names = tuple(r.name for r in classifier.map.regions)
    found = classifier.classify_many(posterior.p_base, q, [str(x) for x in labels[posterior.index]])
    idx = np.array([-1 if r is None else names.index(r.name) for r in found], dtype=np.int64)
    return names, idx


def log_loss(probs: Sequence[Mapping[str, float]], truth: Sequence[str | None]) -> float:
    """Mean −log p(true outcome) (a true "no region": 1 − Σ p), p clipped at 1e-3."""
    tot = 0.0
    for pr, tr in zip(probs, truth, strict=True):
        p = max(0.0, 1.0 - sum(pr.values())) if tr is None else pr.get(tr, 0.0)
        tot -= float(np.log(max(p, 1e-3)))
    return tot / max(1, len(truth))


def fit_veto(
    frames: PhysicsFrames,
    classified: Sequence[tuple[Classified | None, Classified | None]],
    *,
    veto: float,
    temperatures: Sequence[float] = VETO_TEMPERATURES,
    max_false: float = MAX_FALSE_VETO,
    min_weight: float = 1e-4,
) -> tuple[float | None, list[tuple[float, float]]]:
    """The least veto temperature (of `temperatures`) at which the veto removes the true
    region of at most `max_false` of the held-out frames that have a true region and a whole
    posterior (`classify_frames`' classification), and per temperature tried that share.
    None: no temperature is safe enough, or no frame to tell (the veto must stay off)."""
    rows: list[tuple[Posterior, Classified, str]] = []
    for post, truth, (_, c) in zip(frames.posterior, frames.truth, classified, strict=True):
        whole = whole_of(post)
        if truth is not None and c is not None and whole is not None:
            rows.append((whole, c, truth))
    shares: list[tuple[float, float]] = []
    best: float | None = None
    if not rows:  # nothing to check the veto on: it stays off
        return None, shares
    for tv in sorted(temperatures):
        false = sum(_sums(w, c, tv, min_weight).get(t, 0.0) < veto for w, c, t in rows)
        share = false / len(rows)
        shares.append((float(tv), round(share, 4)))
        if best is None and share <= max_false:
            best = float(tv)
    return best, shares


def fit_physics(
    classifier: RegionClassifier,
    frames: PhysicsFrames,
    labels: NDArray[np.object_],
    *,
    temperatures: Sequence[float] = TEMPERATURES,
    weights: Sequence[float] = WEIGHTS,
    gates: Sequence[float] = (),
    sustain_s: float = 0.25,
    scope: str = "radius",
    veto: float = 0.0,
    fallback: str = DEFAULT_FALLBACK,
    probs_out: list[Mapping[str, float]] | None = None,
) -> tuple[PhysicsConfig, dict[str, Any]]:
    """The (T, w) of least `log_loss` on held-out frames (probs_out: filled with that
    config's region probabilities of every frame, when given); with `gates` (e.g. `GATES`) and
    ``frames.age``, only among those that act wrongly no more often than the residual
    transfer alone (w = 0) when the dispatcher is replayed on the held-out presses
    (`press_decisions` at every threshold of `gates`). Returns it and a report: per pair
    tried (``grid``) T, w, log loss and the wrong presses per gate ([] without gates); the
    frames that had a posterior the refiner used (``used``), a whole posterior (``whole``).
    scope, veto: those of every `PhysicsConfig` tried (``whole`` and a veto need the frames'
    whole posteriors); the veto's temperature is `fit_veto`'s on the same frames (its shares
    of true regions vetoed per temperature: ``veto_false``; none safe: the veto is off)."""
    grid: list[tuple[float, float, float, list[int]]] = []
    best: tuple[float, PhysicsConfig] | None = None
    best_probs: list[Mapping[str, float]] = [] if probs_out is None else probs_out
    base_wrong: list[int] | None = None
    t_max = _whole_temperature(scope, temperatures, veto, VETO_TEMPERATURES, fallback)
    classified = classify_frames(classifier, frames, labels, max_temperature=t_max)
    veto_t, veto_false = 1.0, list[tuple[float, float]]()
    if veto > 0.0:
        found, veto_false = fit_veto(frames, classified, veto=veto)
        if found is None:
            veto = 0.0  # no temperature vetoes few enough true regions: no veto
        else:
            veto_t = found
    for t in temperatures:
        for w in weights:
            if w == 0.0 and t != temperatures[0]:
                continue  # the residual transfer alone: T does not matter
            cfg = PhysicsConfig(
                temperature=float(t),
                weight=float(w),
                scope=scope,
                veto=veto,
                veto_temperature=veto_t,
                fallback=fallback,
            )
            probs = frame_probs(classifier, frames, labels, cfg, classified=classified)
            loss = log_loss(probs, frames.truth)
            wrong = _wrong(probs, frames, gates, sustain_s)
            grid.append((float(t), float(w), round(loss, 4), wrong))
            if w == 0.0:
                base_wrong = wrong
            safe = base_wrong is None or all(a <= b for a, b in zip(wrong, base_wrong, strict=True))
            if safe and (best is None or loss < best[0] - 1e-12):
                best = (loss, cfg)
                best_probs[:] = probs
    if best is None:
        raise ConfigError("no temperature and weight to try", field="temperatures")
    used = sum(1 for p in frames.posterior if p is not None and p.used)
    rep: dict[str, Any] = {"frames": len(frames.truth), "used": used, "log_loss": round(best[0], 4)}
    rep["whole"] = sum(1 for p in frames.posterior if whole_of(p) is not None)
    rep["veto_false"] = veto_false
    rep["gates"] = list(gates)
    rep["wrong_residual"] = base_wrong
    rep["grid"] = grid
    return best[1], rep


def _wrong(
    probs: list[Mapping[str, float]], frames: PhysicsFrames, gates: Sequence[float], sustain: float
) -> list[int]:
    """Wrong presses of the dispatcher replayed on the frames at each gate ([] without ages)."""
    if frames.age is None or not gates:
        return []
    return _presses(probs, frames, gates, sustain)[1]


def crossfit_residual(
    classifier: RegionClassifier,
    calibration: Calibration,
    pairs: HeldOutPairs,
    fold: NDArray[np.int64],
    *,
    tol_rad: float = 0.05,
    certainty_scale: float | None = None,
    k_factor: float = 1.0,
) -> list[Mapping[str, float]]:
    """The residual-transfer probabilities of held-out `pairs` that are themselves in the
    `calibration`, each from the calibration pairs of the *other* folds only (fold (M,): per
    pair, e.g. its configuration's parity): a calibration pair is left out of fold f's
    confidence when its posture is within `tol_rad` (max over joints) of a posture of fold f.
    Without this, a pair's own residual and its press's are among its neighbours, and the
    residual transfer looks better than it is. k: `auto_k` of the pairs kept.
    certainty_scale: the calibration's (None) or another (`fit_certainty_scale`); with a
    scale > 0 and certainties in the calibration, each pair's certainty is that of its
    posterior (`pairs.posterior`; None there: unknown, the neighbours by the point alone).
    k_factor: k is this share of `auto_k` of the pairs kept (at least 2)."""
    if calibration.q is None:
        raise ConfigError("the calibration has no postures to cross-fit by", field="calibration")
    scale = calibration.certainty_scale if certainty_scale is None else float(certainty_scale)
    out: list[Mapping[str, float]] = [{} for _ in range(pairs.p_est.shape[0])]
    for f in np.unique(fold):
        rows = np.flatnonzero(fold == f)
        qf = np.unique(np.round(pairs.q[rows], 2), axis=0)
        near = np.zeros(calibration.q.shape[0], dtype=bool)
        for q in qf:
            near |= np.max(np.abs(calibration.q - q), axis=1) <= tol_rad
        keep = np.flatnonzero(~near)
        if keep.size < 2:
            raise ConfigError(
                f"fold {int(f)}: fewer than 2 calibration pairs away from its postures",
                field="calibration",
            )
        cert = calibration.certainty
        sub = Calibration(
            calibration.p_est[keep],
            calibration.p_true[keep],
            calibration.episode[keep],
            k=max(2, round(k_factor * auto_k(int(keep.size)))),
            q=calibration.q[keep],
            certainty=None if cert is None else cert[keep],
            certainty_scale=scale if cert is not None else 0.0,
        )
        conf = RegionConfidence(classifier, sub)
        for i in rows:
            c = None
            if sub.uses_certainty and pairs.posterior is not None:
                c = certainty_of(pairs.posterior[int(i)])
            out[int(i)] = conf.region_probs(pairs.p_est[i], pairs.q[i], certainty=c)
    return out


#: the certainty scales [m per unit of log spread] `fit_certainty_scale` tries (0: the
#: neighbours by the point alone, as before)
CERTAINTY_SCALES = (0.0, 0.005, 0.01, 0.02, 0.04)
#: the gates at which `fit_certainty_scale` replays the dispatcher on the held-out presses: a
#: scale that acts wrongly on more of them than scale 0 at any of these is not taken
CERTAINTY_GATES = (0.8, 0.85, 0.9, 0.95)


def fit_certainty_scale(
    classifier: RegionClassifier,
    calibration: Calibration,
    pairs: HeldOutPairs,
    fold: NDArray[np.int64],
    truth: Sequence[str | None],
    *,
    scales: Sequence[float] = CERTAINTY_SCALES,
    gates: Sequence[float] = CERTAINTY_GATES,
    sustain_s: float = 0.25,
) -> tuple[float, dict[str, Any], list[Mapping[str, float]]]:
    """The certainty scale of least `log_loss` of the residual transfer cross-fitted
    (`crossfit_residual`) on held-out `pairs` (with posteriors, e.g. the calibration-only
    touches) among those whose replayed dispatcher (`press_decisions`, every gate of `gates`)
    acts wrongly on no more presses than scale 0 (the neighbours by the point alone).
    Returns it, a report (per scale: log loss, wrong and right presses per gate) and its
    cross-fitted probabilities. A calibration without certainties: 0."""
    if calibration.certainty is None or pairs.posterior is None:
        res = crossfit_residual(classifier, calibration, pairs, fold, certainty_scale=0.0)
        return 0.0, {"scales": [], "why": "no per-pair certainty"}, res
    rows: list[dict[str, Any]] = []
    best: tuple[float, float, list[Mapping[str, float]]] | None = None
    base_wrong: list[int] | None = None
    for sc in sorted(set(float(x) for x in scales) | {0.0}):
        probs = crossfit_residual(classifier, calibration, pairs, fold, certainty_scale=sc)
        loss = log_loss(probs, truth)
        dec = press_decisions(
            probs,
            list(truth),
            pairs.episode,
            pairs.age,
            sustain_s=sustain_s,
            thresholds=tuple(gates),
        )
        wrong = [dec[f"{g:g}"]["wrong"] for g in gates]
        right = [dec[f"{g:g}"]["right"] for g in gates]
        rows.append({"scale": sc, "log_loss": round(loss, 4), "wrong": wrong, "right": right})
        if sc == 0.0:
            base_wrong = wrong
        safe = base_wrong is not None and all(
            a <= b for a, b in zip(wrong, base_wrong, strict=True)
        )
        if safe and (best is None or loss < best[1] - 1e-12):
            best = (sc, loss, probs)
    assert best is not None  # scale 0 is always safe
    return best[0], {"scales": rows, "gates": list(gates)}, best[2]


#: the physics weights of a tight posterior `fit_certainty_weight` tries (above the fixed one)
TIGHT_WEIGHTS = (0.5, 0.75, 0.9, 1.0)
#: the quantiles of the refined frames' certainties it tries as the cut of "tight"
TIGHT_QUANTILES = (0.25, 0.5, 0.75)


def fit_certainty_weight(
    classifier: RegionClassifier,
    frames: PhysicsFrames,
    labels: NDArray[np.object_],
    config: PhysicsConfig,
    *,
    weights: Sequence[float] = TIGHT_WEIGHTS,
    quantiles: Sequence[float] = TIGHT_QUANTILES,
    gates: Sequence[float] = CERTAINTY_GATES,
    sustain_s: float = 0.25,
    probs_out: list[Mapping[str, float]] | None = None,
) -> tuple[PhysicsConfig, dict[str, Any]]:
    """`config` with the physics weight by certainty (`PhysicsConfig.tight_weight`: a
    two-bin step on the frames whose posterior the refiner used) of least `log_loss` on
    held-out `frames` (their residual transfer cross-fitted). Tried: each weight of `weights`
    above ``config.weight`` for the frames whose certainty is under each quantile of
    `quantiles` of the refined frames' certainties; kept only where the replayed dispatcher
    (`press_decisions` at every gate of `gates`) acts wrongly on no more presses than with
    `config` (the fixed weight) and the log loss is lower; else `config`. Returns it and a
    report (per step tried: cut, weight, log loss, wrong and right presses per gate);
    probs_out: filled with the chosen config's probabilities of every frame."""
    cert = frame_certainties(frames)
    used = [c for c, p in zip(cert, frames.posterior, strict=True) if p is not None and p.used]
    t_max = _whole_temperature(
        config.scope, [config.temperature], config.veto, [config.veto_temperature], config.fallback
    )
    classified = classify_frames(classifier, frames, labels, max_temperature=t_max)

    def score(cfg: PhysicsConfig) -> tuple[float, list[int], list[int], list[Mapping[str, float]]]:
        probs = frame_probs(
            classifier, frames, labels, cfg, classified=classified, certainties=cert
        )
        right, wrong = _presses(probs, frames, gates, sustain_s)
        return log_loss(probs, frames.truth), wrong, right, probs

    base = score(replace(config, tight_weight=None))
    best = (base[0], replace(config, tight_weight=None), base[3])
    rows: list[dict[str, Any]] = []
    cuts = [float(np.quantile(used, q)) for q in quantiles] if used else []
    for cut in cuts:
        for w in (float(x) for x in weights if x > config.weight):
            cfg = replace(config, tight_weight=w, tight_certainty=round(cut, 4))
            loss, wrong, right, probs = score(cfg)
            rows.append(
                {
                    "cut": cfg.tight_certainty,
                    "weight": w,
                    "log_loss": round(loss, 4),
                    "wrong": wrong,
                    "right": right,
                }
            )
            safe = all(a <= b for a, b in zip(wrong, base[1], strict=True))
            if safe and loss < best[0] - 1e-12:
                best = (loss, cfg, probs)
    if probs_out is not None:
        probs_out[:] = best[2]
    rep = {
        "gates": list(gates),
        "fixed": {"log_loss": round(base[0], 4), "wrong": base[1], "right": base[2]},
        "steps": rows,
        "tight_weight": best[1].tight_weight,
        "tight_certainty": best[1].tight_certainty,
    }
    return best[1], rep


#: the log pool's residual exponents a, physics exponents b, physics temperatures and floors ε
#: `fit_log_pool` tries (every combination)
POOL_RESIDUAL = (0.5, 0.75, 1.0)
POOL_PHYSICS = (0.25, 0.5, 0.75, 1.0)
POOL_FLOORS = (0.001, 0.01, 0.05)
#: the most pools (least log loss first) `fit_log_pool` replays the dispatcher for
POOL_CHECKS = 40


def _matrix(probs: Sequence[Mapping[str, float]], names: Sequence[str]) -> FloatArray:
    """(N, K + 1) region probabilities in the order of `names`, the last column "no region"
    (1 − Σ, clipped at 0)."""
    m = np.array([[p.get(k, 0.0) for k in names] for p in probs], dtype=np.float64)
    m = m.reshape(len(probs), len(names))
    return np.hstack([m, np.maximum(0.0, 1.0 - m.sum(axis=1, keepdims=True))])


def _pool_rows(
    frames: PhysicsFrames,
    classified: Sequence[tuple[Classified | None, Classified | None]],
    scope: str,
) -> list[tuple[int, Posterior, Classified]]:
    """The frames a log pool combines: those whose primary physics posterior (`scope`) is
    used and classified, with it."""
    out: list[tuple[int, Posterior, Classified]] = []
    for i, (post, (c_rad, c_whole)) in enumerate(zip(frames.posterior, classified, strict=True)):
        pp, c = (whole_of(post), c_whole) if scope == "whole" else (post, c_rad)
        if pp is not None and pp.used and c is not None:
            out.append((i, pp, c))
    return out


#: one log pool scored by `log_pool_grid`: its log loss, config, (N, K + 1) probabilities
ScoredPool = tuple[float, PhysicsConfig, FloatArray]


def log_pool_grid(
    classifier: RegionClassifier,
    frames: PhysicsFrames,
    labels: NDArray[np.object_],
    config: PhysicsConfig,
    *,
    residual_exponents: Sequence[float] = POOL_RESIDUAL,
    physics_exponents: Sequence[float] = POOL_PHYSICS,
    temperatures: Sequence[float] = TEMPERATURES,
    floors: Sequence[float] = POOL_FLOORS,
) -> tuple[list[Mapping[str, float]], float, tuple[str, ...], list[ScoredPool]]:
    """Every log pool of the grids on held-out `frames`, `config` elsewhere (the frames whose
    primary posterior the refiner did not use): `config`'s probabilities and `log_loss`, the
    map's region names (the matrices' column order, "no region" last) and the pools sorted
    by log loss (least first)."""
    t_max = _whole_temperature(
        config.scope, [config.temperature], config.veto, [config.veto_temperature], config.fallback
    )
    classified = classify_frames(classifier, frames, labels, max_temperature=t_max)
    base = frame_probs(classifier, frames, labels, config, classified=classified)
    base_loss = log_loss(base, frames.truth)
    names = tuple(r.name for r in classifier.map.regions)
    col = {n: j for j, n in enumerate(names)}
    truth = np.array([len(names) if t is None else col[t] for t in frames.truth], dtype=np.int64)
    rows = _pool_rows(frames, classified, config.scope)
    idx = np.array([i for i, _, _ in rows], dtype=np.int64)
    b_mat = _matrix(base, names)
    r_mat = _matrix([frames.residual[i] for i in idx], names)
    scored: list[tuple[float, PhysicsConfig, FloatArray]] = []
    for t in temperatures:
        p_mat = _matrix([_sums(p, c, float(t), config.min_weight) for _, p, c in rows], names)
        for a, b, eps in itertools.product(residual_exponents, physics_exponents, floors):
            m = b_mat.copy()
            m[idx] = log_pool_matrix(r_mat, p_mat, float(a), float(b), float(eps))
            pt = m[np.arange(truth.size), truth]
            loss = float(-np.mean(np.log(np.maximum(pt, 1e-3)))) if truth.size else 0.0
            cfg = replace(
                config,
                pool="log",
                pool_residual=float(a),
                pool_physics=float(b),
                pool_temperature=float(t),
                pool_floor=float(eps),
            )
            scored.append((loss, cfg, m))
    scored.sort(key=lambda x: x[0])
    return base, base_loss, names, scored


def pool_probs(m: FloatArray, names: Sequence[str]) -> list[Mapping[str, float]]:
    """(N, K + 1) probabilities ("no region" last) as region -> probability per frame."""
    return [{n: float(x) for n, x in zip(names, row[:-1], strict=True)} for row in m]


def fit_log_pool(
    classifier: RegionClassifier,
    frames: PhysicsFrames,
    labels: NDArray[np.object_],
    config: PhysicsConfig,
    *,
    residual_exponents: Sequence[float] = POOL_RESIDUAL,
    physics_exponents: Sequence[float] = POOL_PHYSICS,
    temperatures: Sequence[float] = TEMPERATURES,
    floors: Sequence[float] = POOL_FLOORS,
    gates: Sequence[float] = CERTAINTY_GATES,
    sustain_s: float = 0.25,
    max_checks: int = POOL_CHECKS,
    probs_out: list[Mapping[str, float]] | None = None,
) -> tuple[PhysicsConfig, dict[str, Any]]:
    """`config` (the fitted linear pool) with the log pool (``pool: log``, `log_pool`) of
    least `log_loss` on held-out `frames` (their residual transfer cross-fitted) among every
    (a, b, T, ε) of the grids whose replayed dispatcher (`press_decisions` at every gate of
    `gates`) acts wrongly on no more presses than `config` does; tried in order of log loss,
    at most `max_checks` of those with less loss than `config`. None safe: `config` as it is.
    Returns it and a report (the linear pool's loss, wrong and right presses per gate; the
    pools replayed; the one chosen); probs_out: the chosen config's probabilities."""
    if config.veto > 0.0 or config.by_certainty:
        raise ConfigError(
            "the log pool is fitted without a veto or a weight by certainty", field="pool"
        )
    base, base_loss, names, scored = log_pool_grid(
        classifier,
        frames,
        labels,
        config,
        residual_exponents=residual_exponents,
        physics_exponents=physics_exponents,
        temperatures=temperatures,
        floors=floors,
    )
    base_right, base_wrong = _presses(base, frames, gates, sustain_s)
    best: tuple[PhysicsConfig, list[Mapping[str, float]]] = (config, base)
    tried: list[dict[str, Any]] = []
    for loss, cfg, m in [x for x in scored if x[0] < base_loss - 1e-12][:max_checks]:
        probs = pool_probs(m, names)
        right, wrong = _presses(probs, frames, gates, sustain_s)
        safe = all(x <= y for x, y in zip(wrong, base_wrong, strict=True))
        tried.append({**_pool_key(cfg), "log_loss": round(loss, 4), "wrong": wrong, "right": right})
        if safe:
            best = (cfg, probs)
            break
    if probs_out is not None:
        probs_out[:] = best[1]
    rep = {
        "gates": list(gates),
        "linear": {"log_loss": round(base_loss, 4), "wrong": base_wrong, "right": base_right},
        "pools": len(scored),
        "replayed": tried,
        "chosen": _pool_key(best[0]) if best[0].pool == "log" else None,
    }
    return best[0], rep


def log_pool_matrix(
    res: FloatArray, phys: FloatArray, a: float, b: float, floor: float
) -> FloatArray:
    """`log_pool` of (N, K + 1) class probabilities (last column "no region"), row by row."""
    lg = a * np.log(np.maximum(res, floor)) + b * np.log(np.maximum(phys, floor))
    v = np.exp(lg - lg.max(axis=1, keepdims=True))
    out: FloatArray = v / v.sum(axis=1, keepdims=True)
    return out


def _pool_key(cfg: PhysicsConfig) -> dict[str, float]:
    return {
        "a": cfg.pool_residual,
        "b": cfg.pool_physics,
        "temperature": cfg.pool_temperature,
        "floor": cfg.pool_floor,
    }


def _presses(
    probs: list[Mapping[str, float]], frames: PhysicsFrames, gates: Sequence[float], sustain: float
) -> tuple[list[int], list[int]]:
    """Right and wrong presses of the dispatcher replayed on the frames at each gate."""
    if frames.age is None:
        raise ConfigError("replaying the dispatcher needs the frames' ages", field="age")
    dec = press_decisions(
        probs,
        list(frames.truth),
        frames.press,
        frames.age,
        sustain_s=sustain,
        thresholds=tuple(gates),
    )
    keys = [f"{g:g}" for g in gates]
    return [dec[k]["right"] for k in keys], [dec[k]["wrong"] for k in keys]


def fit_bundle(
    bundle: Any,
    classifier: RegionClassifier,
    pairs: HeldOutPairs,
    fold: NDArray[np.int64],
    **fit: Any,
) -> tuple[PhysicsConfig, dict[str, Any]]:
    """The `PhysicsConfig` of a calibrated bundle that refines, fitted (`fit_physics`, with
    its options `fit`) on held-out `pairs` with their posteriors
    (`stream_pairs(posterior=True)`), the residual transfer cross-fitted over `fold`
    (`crossfit_residual`). Returns it and the fit report."""
    frames = physics_frames(bundle, classifier, pairs, fold)
    return fit_physics(classifier, frames, candidate_labels(bundle), **fit)


def physics_frames(
    bundle: Any,
    classifier: RegionClassifier,
    pairs: HeldOutPairs,
    fold: NDArray[np.int64],
    *,
    residual: Sequence[Mapping[str, float]] | None = None,
) -> PhysicsFrames:
    """`PhysicsFrames` of held-out `pairs` with their posteriors, the residual transfer
    cross-fitted over `fold` (`crossfit_residual`; `residual`: already computed so), the
    true regions by the map."""
    cal = Calibration.from_bundle(bundle)
    if cal is None or pairs.posterior is None:
        raise ConfigError(
            "fitting the physics confidence needs a calibrated bundle and pairs with "
            "posteriors (stream_pairs(posterior=True))",
            field="calibration",
        )
    fallback = RegionConfidence(classifier, cal)
    truth = true_regions(fallback, pairs.p_true, pairs.q, pairs.label)
    res = crossfit_residual(classifier, cal, pairs, fold) if residual is None else residual
    return PhysicsFrames(
        pairs.posterior, pairs.p_est, pairs.q, res, truth, pairs.episode, pairs.age
    )


def fit_on_frames(
    bundle: Any, classifier: RegionClassifier, frames: Any, **fit: Any
) -> tuple[PhysicsConfig, dict[str, Any]]:
    """`fit_bundle` on held-out recordings `frames` (`unitac.models.frames.LabeledFrames`,
    e.g. the demo's calibration-only touches): streamed through the bundle's live sensor
    (`stream_pairs`, posteriors kept), cross-fitted over the parity of each recording's
    configuration. fit: `fit_physics`'s options (scope, veto, temperatures, weights; veto
    `DEFAULT_VETO` unless given: its temperature fitted, or off where none is safe)."""
    out = fit_confidence(bundle, classifier, frames, **fit)
    return out.physics, out.report


@dataclass(frozen=True)
class ConfidenceFit:
    """What `fit_confidence` fits: the physics confidence, its report, and the press-level
    `DecisionMap` of the dispatcher on the same frames (None: not asked for)."""

    physics: PhysicsConfig
    report: dict[str, Any]
    decision: DecisionMap | None = None


def fit_confidence(
    bundle: Any,
    classifier: RegionClassifier,
    frames: Any,
    *,
    decision: bool = False,
    decision_z: float = DEFAULT_Z,
    decision_cap: bool = True,
    decision_min_presses: int = MIN_PRESSES,
    certainty: bool = False,
    weight_by_certainty: bool = False,
    log_pool: bool = False,
    **fit: Any,
) -> ConfidenceFit:
    """`fit_on_frames`, and with `decision` the press-level calibration of the dispatcher's
    decision (`fit_decision_map`, Wilson bound `decision_z`, read as min(p, g(p)) with
    `decision_cap`, knots of at least `decision_min_presses` presses) on the same held-out frames'
    region probabilities with the fitted physics (the residual transfer cross-fitted: no
    press sees its own pairs): one stream of the recordings for both. Too few presses for the
    map: none (``report["decision_map"]`` says why; the gate then reads the raw p).
    certainty: first fit the calibration's certainty scale on the same frames
    (`fit_certainty_scale`; the residual transfer's neighbours chosen by how certain the
    estimate is too) and store it in the bundle's calibration (``report["certainty"]``);
    the physics is then fitted on top of it. Off: the scale stays as stored (0: as before).
    weight_by_certainty: then the physics weight by the frame's certainty
    (`fit_certainty_weight`, ``report["weight_by_certainty"]``); off: one weight (as before).
    log_pool: then the log-linear pool on top of the fitted linear one (`fit_log_pool`,
    ``report["log_pool"]``; not with `weight_by_certainty`); off: the linear pool (as before)."""
    from ..runtime.confidence import stream_pairs

    fit.setdefault("veto", DEFAULT_VETO)
    whole = fit.get("scope", "radius") == "whole" or fit["veto"] > 0.0
    pairs = stream_pairs(bundle, frames, posterior=True, whole=whole)
    conf_of = {int(e): int(c) for e, c in zip(frames.episode, frames.configuration, strict=True)}
    fold = np.array([conf_of[int(e)] % 2 for e in pairs.episode], dtype=np.int64)
    if np.unique(fold).size < 2:
        raise ConfigError(
            "fitting the physics confidence needs held-out touches in at least two configurations",
            field="calibration",
        )
    residual: list[Mapping[str, float]] | None = None
    cert_rep: dict[str, Any] | None = None
    if certainty:
        residual, cert_rep = _fit_certainty(bundle, classifier, pairs, fold)
    pf = physics_frames(bundle, classifier, pairs, fold, residual=residual)
    probs: list[Mapping[str, float]] = []
    cfg, rep = fit_physics(classifier, pf, candidate_labels(bundle), probs_out=probs, **fit)
    if cert_rep is not None:
        rep["certainty"] = cert_rep
    if weight_by_certainty:
        cfg, rep["weight_by_certainty"] = fit_certainty_weight(
            classifier, pf, candidate_labels(bundle), cfg, probs_out=probs
        )
    if log_pool:
        cfg, rep["log_pool"] = fit_log_pool(
            classifier, pf, candidate_labels(bundle), cfg, probs_out=probs
        )
    if not decision:
        return ConfidenceFit(cfg, rep)
    try:
        dmap = fit_decision_map(
            probs,
            list(pf.truth),
            pairs.episode,
            pairs.age,
            classifier.map,
            z=decision_z,
            cap=decision_cap,
            min_presses=decision_min_presses,
        )
    except ConfigError as e:  # too few presses: the gate reads the raw p
        rep["decision_map"] = str(e)
        return ConfidenceFit(cfg, rep)
    return ConfidenceFit(cfg, rep, dmap)


def _fit_certainty(
    bundle: Any, classifier: RegionClassifier, pairs: HeldOutPairs, fold: NDArray[np.int64]
) -> tuple[list[Mapping[str, float]], dict[str, Any]]:
    """`fit_certainty_scale` on held-out pairs with posteriors; the scale stored in the
    bundle's calibration (its other fields as they were). Returns the cross-fitted residual
    probabilities at that scale and the report (``scale``: the one chosen)."""

    from ..runtime.confidence import CALIBRATION_KEY

    cal = Calibration.from_bundle(bundle)
    if cal is None:
        raise ConfigError(
            "fitting the certainty scale needs a calibrated bundle", field="calibration"
        )
    truth = true_regions(RegionConfidence(classifier, cal), pairs.p_true, pairs.q, pairs.label)
    scale, rep, probs = fit_certainty_scale(classifier, cal, pairs, fold, truth)
    if cal.certainty is not None:
        old = bundle.config.get(CALIBRATION_KEY, {}).get("report")
        replace(cal, certainty_scale=scale).store(bundle, report=old)
    rep["scale"] = scale
    return probs, rep


def store(bundle: Any, config: PhysicsConfig, report: Mapping[str, Any]) -> None:
    """Record `config` in the bundle's config (``physics_confidence``), with the fit report
    less its grid under ``fit``; `unitac react` and the live sensor then decide with it."""
    bundle.config[CONFIG_KEY] = {
        **config.to_json(),
        "fit": {k: v for k, v in report.items() if k != "grid"},
    }
