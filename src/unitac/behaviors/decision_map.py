"""Press-level calibration of the dispatcher's decision: what its sustained p is worth.

The region probabilities (`RegionConfidence`, `PhysicsConfidence`) are calibrated per
*frame*, but the dispatcher decides per *press*: it fires the first region whose probability,
averaged over the last ``sustain_s`` of the press, reaches ``min_confidence``
(`unitac.behaviors.dispatch`). Whether a press decided at sustained p is right is another
number than p, and depends on where people touch (docs/behaviors.md, "session 16": on the
demo's calibration presses FR3's raw 0.9 is right 89 % of the presses it fires, the wrong
ones touches just outside a button; Spot's 94 %; on robot instance 1 FR3's 100 %).

`DecisionMap` is a monotone map g from the sustained best-region probability to the observed
probability that the press it fires is right, fitted (`fit_decision_map`) by replaying the
dispatcher's rule on held-out presses (the calibration-only touches, never trained on):

1. per press and each raw gate t of a grid, the first decision frame whose sustained best
   region's probability reaches t fires that region (`_first_crossings`); one press weighs
   one at each t;
2. acc(t) = right / fired among the presses that fire at t (a press whose true region is
   None is wrong whatever fires);
3. g = the isotonic (non-decreasing) fit of acc over t, weighted by the presses fired,
   optionally lowered to its Wilson lower bound (``z`` > 0) per knot and made monotone again
   by a reverse running minimum: so g(t) >= c means that, of held-out presses gated at t, a
   share c (less the bound's margin) were right. Gating g(p) >= c thus fires at the first
   frame where p >= min{t: g(t) >= c}: "0.9" means right 9 times in 10 on the presses it was
   fitted on;
4. capped (``cap``, the default of `unitac calibrate` and the demo): the gate reads
   min(p, g(p)), never surer than the frame-level p, only ever more cautious (the uncapped
   map let Spot act at p 0.82 and act wrongly on 8 of 246 tuning touches, main 1).

The same is fitted for "no region" (``none``: the sustained probability of no region against
whether the press's true region is None), so a confidently unmapped touch stays unmapped.

Stored in the bundle config (``decision_map``), keyed to the region map it was fitted with
(`map_key`: a hash of the map's regions, robot and timing); with another map the dispatcher
decides on the raw p as before (`DecisionMap.for_map`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BundleError, ConfigError
from ..types import FloatArray
from .regions import RegionMap, pool_actions

#: bundle config key of `DecisionMap`
CONFIG_KEY = "decision_map"
VERSION = 1
#: the raw gates `fit_decision_map` replays the dispatcher at
GRID = tuple(round(float(x), 2) for x in np.arange(0.05, 1.0001, 0.01))
#: z of the Wilson lower bound on each knot's accuracy (0: none, the isotonic fit; 1: one
#: standard error). 0: measured (docs/behaviors.md, session 16), z 1 on FR3's ~150 presses
#: above p 0.9 moved its gate 0.9 to p 0.99 (instance 1: 96 -> 64 right, no wrong removed)
DEFAULT_Z = 0.0
#: least presses fired at a gate for it to be a knot of the map
MIN_PRESSES = 10


def map_key(region_map: RegionMap) -> str:
    """A hash of what a decision map depends on in a region map: the robot, every region
    (name, action, link, shape, labels, in match order) and the dispatch timing that the
    replay used (``confirm_s``, ``sustain_s``); not its file name nor its ``min_confidence``
    (the gate the map is read at). 16 hex digits."""

    def enc(x: Any) -> Any:
        if isinstance(x, np.ndarray):
            return [round(float(v), 6) for v in x.ravel()]
        if isinstance(x, float):
            return round(x, 6)
        if isinstance(x, tuple | list):
            return [enc(v) for v in x]
        if hasattr(x, "__dataclass_fields__"):
            return [type(x).__name__, *(enc(getattr(x, f)) for f in x.__dataclass_fields__)]
        return x if isinstance(x, int | str | bool) or x is None else str(x)

    doc = [
        region_map.robot,
        [[r.name, str(r.action), r.link, enc(r.shape), list(r.labels)] for r in region_map.regions],
        [region_map.dispatch.confirm_s, region_map.dispatch.sustain_s],
    ]
    text = json.dumps(doc, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _interp(knots: FloatArray, values: FloatArray, p: float) -> float:
    """Piecewise-constant, non-decreasing read of g: the value of the largest knot <= p
    (below the first knot: the first value scaled down to 0 at p = 0)."""
    if p < knots[0]:
        return float(values[0]) * max(0.0, p) / float(knots[0])
    i = int(np.searchsorted(knots, p + 1e-12, side="right")) - 1
    return float(values[i])


@dataclass(frozen=True)
class DecisionMap:
    """g (region) and g_none (no region) as knots: region_p / none_p (K,) raw sustained
    probabilities (increasing), region_g / none_g (K,) the probability that a press decided
    there is right (non-decreasing); key: `map_key` of the map fitted with; map_name: its
    source (for messages); fit: the fit's report (presses, per-knot counts)."""

    region_p: FloatArray
    region_g: FloatArray
    none_p: FloatArray
    none_g: FloatArray
    key: str
    map_name: str = ""
    fit: Mapping[str, Any] | None = None
    #: read g as min(p, g(p)): never surer than the frame-level p (only ever more cautious)
    cap: bool = False

    def __post_init__(self) -> None:
        for name, p, g in (
            ("region", self.region_p, self.region_g),
            ("none", self.none_p, self.none_g),
        ):
            if p.ndim != 1 or p.shape != g.shape or p.size == 0:
                raise ConfigError(f"{name}_p and {name}_g must be (K,), K > 0", field=name)
            if np.any(np.diff(p) <= 0) or np.any(np.diff(g) < -1e-12):
                raise ConfigError(
                    f"{name}: knots must increase and values must not decrease", field=name
                )
            if np.any((g < 0) | (g > 1)) or np.any((p <= 0) | (p > 1)):
                raise ConfigError(f"{name}: values must be in [0, 1], knots in (0, 1]", field=name)

    def region(self, p: float) -> float:
        """g(p): the probability that the press fired at sustained region probability p is
        right."""
        g = _interp(self.region_p, self.region_g, p)
        return min(p, g) if self.cap else g

    def none(self, p: float) -> float:
        """g_none(p): the probability that a press with sustained no-region probability p
        touched no region."""
        g = _interp(self.none_p, self.none_g, p)
        return min(p, g) if self.cap else g

    def threshold(self, gate: float) -> float | None:
        """The least raw p with g(p) >= gate (None: g never gets there)."""
        hit = np.flatnonzero(self.region_g >= gate)
        if hit.size == 0:
            return None
        t = float(self.region_p[int(hit[0])])
        return max(t, gate) if self.cap else t

    # -- in a bundle --------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        return {
            "version": VERSION,
            "map": {"key": self.key, "name": self.map_name},
            "cap": self.cap,
            "region": {
                "p": [round(float(x), 4) for x in self.region_p],
                "g": [round(float(x), 4) for x in self.region_g],
            },
            "none": {
                "p": [round(float(x), 4) for x in self.none_p],
                "g": [round(float(x), 4) for x in self.none_g],
            },
            **({"fit": dict(self.fit)} if self.fit else {}),
        }

    @staticmethod
    def from_json(doc: Any, *, source: str = CONFIG_KEY) -> DecisionMap:
        """Read `to_json`'s object; a one-line `BundleError` naming the key otherwise."""
        if not isinstance(doc, dict):
            raise BundleError(f"{source}: must be an object, got {type(doc).__name__}")
        valid = {"version", "map", "region", "none", "fit", "cap"}
        unknown = sorted(set(doc) - valid)
        if unknown:
            raise BundleError(f"{source}: unknown key {unknown[0]!r}; valid keys: {sorted(valid)}")
        if doc.get("version") != VERSION:
            raise BundleError(f"{source}: version {doc.get('version')!r}; valid: {VERSION}")
        try:
            m = doc["map"]
            return DecisionMap(
                np.asarray(doc["region"]["p"], dtype=np.float64),
                np.asarray(doc["region"]["g"], dtype=np.float64),
                np.asarray(doc["none"]["p"], dtype=np.float64),
                np.asarray(doc["none"]["g"], dtype=np.float64),
                key=str(m["key"]),
                map_name=str(m.get("name", "")),
                fit=doc.get("fit"),
                cap=_flag(doc.get("cap", False), f"{source}: cap"),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise BundleError(f"{source}: missing or bad field {e}") from None
        except ConfigError as e:
            raise BundleError(f"{source}: {e}") from None

    @staticmethod
    def from_bundle(bundle: Any) -> DecisionMap | None:
        """The bundle's decision map (None: it has none, e.g. an older bundle)."""
        doc = bundle.config.get(CONFIG_KEY)
        if doc is None:
            return None
        return DecisionMap.from_json(doc, source=f"bundle config {CONFIG_KEY!r}")

    def for_map(self, region_map: RegionMap) -> DecisionMap | None:
        """This map if it was fitted with `region_map` (same `map_key`), else None: the
        dispatcher then decides on the raw p."""
        return self if map_key(region_map) == self.key else None

    def store(self, bundle: Any) -> None:
        """Record this map in the bundle's config (saved with the bundle)."""
        bundle.config[CONFIG_KEY] = self.to_json()


def _flag(v: Any, where: str) -> bool:
    if not isinstance(v, bool):
        raise BundleError(f"{where}: must be true or false, got {v!r}")
    return v


def sustained_series(
    probs: Sequence[Mapping[str, float]],
    rows: NDArray[np.int64],
    age: FloatArray,
    sustain_s: float,
) -> list[tuple[str | None, float, float]]:
    """Per decision frame of one press (rows in time order): the dispatcher's sustained
    (best region, its probability, probability of no region), each averaged over the frames
    of the last `sustain_s` [s] (`Dispatcher._sustained`)."""
    out: list[tuple[str | None, float, float]] = []
    for j, r in enumerate(rows):
        window = [int(x) for x in rows[: j + 1] if age[x] >= age[r] - sustain_s - 1e-9]
        mean: dict[str, float] = {}
        for w in window:
            for k, v in probs[w].items():
                mean[k] = mean.get(k, 0.0) + float(v) / len(window)
        if not mean:
            out.append((None, 0.0, 1.0))
            continue
        best = max(mean, key=lambda k: mean[k])
        out.append((best, mean[best], max(0.0, 1.0 - sum(mean.values()))))
    return out


def _first_crossings(
    series: Sequence[Sequence[tuple[str | None, float, float]]],
    truth: Sequence[str | None],
    grid: Sequence[float],
    *,
    none: bool,
) -> tuple[FloatArray, FloatArray]:
    """(fired, right) (K,) at each raw gate of `grid`: presses whose first frame at or above
    the gate fires (region: the sustained best region; none: "no region"), and those of
    them that are right."""
    g = np.asarray(grid, dtype=np.float64)
    fired = np.zeros(g.size)
    right = np.zeros(g.size)
    for s, tr in zip(series, truth, strict=True):
        if not s:
            continue
        p = np.array([x[2] if none else x[1] for x in s])
        # running max: the first frame reaching gate t is the first where the max reaches t
        run = np.maximum.accumulate(p)
        first = np.searchsorted(run, g - 1e-12, side="left")  # run is non-decreasing
        for k in np.flatnonzero(first < p.size):
            fired[k] += 1
            j = int(first[k])
            right[k] += float(tr is None) if none else float(s[j][0] is not None and s[j][0] == tr)
    return fired, right


def isotonic(y: FloatArray, w: FloatArray) -> FloatArray:
    """Weighted non-decreasing least-squares fit of y (K,) (pool adjacent violators);
    zero weights take their neighbours' values."""
    vals: list[float] = []
    wts: list[float] = []
    cnt: list[int] = []
    for yi, wi in zip(y, w, strict=True):
        vals.append(float(yi))
        wts.append(float(wi))
        cnt.append(1)
        while len(vals) > 1 and vals[-2] > vals[-1] + 1e-15:
            wt = wts[-2] + wts[-1]
            v = (vals[-2] * wts[-2] + vals[-1] * wts[-1]) / wt if wt > 0 else vals[-2]
            c = cnt[-2] + cnt[-1]
            del vals[-1], wts[-1], cnt[-1]
            vals[-1], wts[-1], cnt[-1] = v, wt, c
    return np.repeat(np.array(vals), np.array(cnt))


def wilson_lower(p: FloatArray, n: FloatArray, z: float) -> FloatArray:
    """Wilson score lower bound of a proportion p observed on n trials (n = 0: 0)."""
    n = np.asarray(n, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = p + z * z / (2 * n)
        r = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
        lb = (c - r) / (1 + z * z / n)
    out: FloatArray = np.where(n > 0, np.clip(lb, 0.0, 1.0), 0.0)
    return out


def _curve(
    fired: FloatArray, right: FloatArray, grid: Sequence[float], z: float, min_presses: int
) -> tuple[FloatArray, FloatArray]:
    """Knots and values of g from the per-gate counts (gates with fewer than `min_presses`
    fired presses dropped: their accuracy is not known; none kept: one knot at the first gate
    with value 0)."""
    g = np.asarray(grid, dtype=np.float64)
    keep = fired >= max(1, min_presses)
    if not keep.any():
        return g[:1].copy(), np.zeros(1)
    acc = np.where(fired > 0, right / np.maximum(fired, 1), 0.0)
    iso = isotonic(acc[keep], fired[keep])
    lb = wilson_lower(iso, fired[keep], z) if z > 0 else iso
    mono = np.minimum.accumulate(lb[::-1])[::-1]  # non-decreasing, nowhere above the bound
    return g[keep], mono


def fit_decision_map(
    probs: Sequence[Mapping[str, float]],
    truth: Sequence[str | None],
    press: NDArray[np.int64],
    age: FloatArray,
    region_map: RegionMap,
    *,
    grid: Sequence[float] = GRID,
    z: float = DEFAULT_Z,
    min_presses: int = MIN_PRESSES,
    cap: bool = False,
) -> DecisionMap:
    """The `DecisionMap` of held-out decision frames (see the module docstring).

    probs: region probabilities per frame (as the dispatcher would get them; cross-fitted);
    truth: the true region of each frame's press (None: no region); press (M,): the press of
    each frame; age (M,) [s]: time since the sensor's onset (from ``confirm_s`` on); z: the
    Wilson lower bound's z per knot (0: the isotonic fit itself); min_presses: least presses
    fired at a gate for it to be a knot (none such: `ConfigError`); cap: read it as
    min(p, g(p)) (`DecisionMap.cap`)."""
    if not (len(probs) == len(truth) == press.shape[0] == age.shape[0]) or not len(probs):
        raise ConfigError("probs, truth, press and age must be non-empty, one per frame")
    if z < 0 or not np.isfinite(z):
        raise ConfigError(f"must be a finite number >= 0, got {z}", field="z")
    series, tr = _series_of(probs, truth, press, age, region_map.dispatch.sustain_s)
    f_r, r_r = _first_crossings(series, tr, grid, none=False)
    if not np.any(f_r >= max(1, min_presses)):
        raise ConfigError(
            f"{len(series)} held-out presses, fewer than {min_presses} of them fire at any gate: "
            "too few to calibrate the decision on (the gate reads the raw p)",
            field="decision_map",
        )
    f_n, r_n = _first_crossings(series, tr, grid, none=True)
    rp, rg = _curve(f_r, r_r, grid, z, min_presses)
    np_, ng = _curve(f_n, r_n, grid, z, min_presses)
    rep = {
        "presses": len(series),
        "no_region_presses": sum(t is None for t in tr),
        "z": z,
        "min_presses": min_presses,
        "fired": [int(x) for x in f_r],
        "right": [int(x) for x in r_r],
        "grid": [float(x) for x in grid],
    }
    return DecisionMap(
        rp, rg, np_, ng, key=map_key(region_map), map_name=region_map.source, fit=rep, cap=cap
    )


def _series_of(
    probs: Sequence[Mapping[str, float]],
    truth: Sequence[str | None],
    press: NDArray[np.int64],
    age: FloatArray,
    sustain_s: float,
) -> tuple[list[list[tuple[str | None, float, float]]], list[str | None]]:
    order = np.lexsort((age, press))
    series = []
    tr: list[str | None] = []
    for ep in np.unique(press):
        rows = order[press[order] == ep]
        series.append(sustained_series(probs, rows, age, sustain_s))
        tr.append(truth[int(rows[0])])
    return series, tr


def replay(
    probs: Sequence[Mapping[str, float]],
    truth: Sequence[str | None],
    press: NDArray[np.int64],
    age: FloatArray,
    *,
    sustain_s: float,
    gates: Sequence[float],
    decision: DecisionMap | None = None,
    groups: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The dispatcher's rule replayed on held-out presses at each gate, the gate read through
    `decision` (None: the raw p; `confidence.press_decisions` is that); groups: the map's
    `RegionMap.action_groups`, so that regions of one action decide together as the
    dispatcher does them (None: per region, stricter: the same action from a neighbouring
    region counts as wrong). Per gate: right /
    missed / wrong / presses (as `unitac react` counts them), fired, their accuracy and mean
    reported confidence (g(p), or p, at the frame that fired); ``ece``: over every gate,
    |mean confidence - accuracy| of the fired presses weighted by their number (the
    decision's own calibration error)."""
    if groups is not None:
        probs = [pool_actions(p, groups) for p in probs]
        truth = [None if t is None else groups.get(t, t) for t in truth]
    series, tr = _series_of(probs, truth, press, age, sustain_s)
    out: dict[str, Any] = {}
    err = n_all = 0.0
    for gate in gates:
        c = {"right": 0, "missed": 0, "wrong": 0, "presses": len(series), "fired": 0}
        conf: list[float] = []
        hits = 0
        for s, t in zip(series, tr, strict=True):
            fired = None
            for best, p, _ in s:
                g = p if decision is None else decision.region(p)
                if best is not None and g >= gate:
                    fired = best
                    conf.append(g)
                    break
            if fired is None:
                c["right" if t is None else "missed"] += 1
            elif fired == t:
                c["right"] += 1
                hits += 1
            else:
                c["wrong"] += 1
        n = len(conf)
        acc = hits / n if n else None
        c["fired"] = n
        row: dict[str, Any] = dict(c)
        row["accuracy"] = None if acc is None else round(acc, 3)
        row["confidence"] = round(float(np.mean(conf)), 3) if n else None
        if acc is not None:
            err += n * abs(float(np.mean(conf)) - acc)
            n_all += n
        out[f"{gate:g}"] = row
    out["ece"] = round(err / n_all, 4) if n_all else None
    return out
