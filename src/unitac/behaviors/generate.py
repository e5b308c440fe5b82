"""Seeded touch scenarios for any robot and region map: touches as a new user would make them.

`generate_script` draws touches from area-uniform surface samples of the robot at a posture:
each touch first picks a region of the map uniformly (small regions count as much as large
ones) or, with probability ``unmapped_share``, the surface outside every region (nothing must
fire); then a point of that region, anywhere in it or, with probability ``boundary_share``,
within ``boundary_m`` of another region (or of the unmapped surface). Forces, durations and
pauses are uniform in their ranges; ``slide_share`` of the touches slide to a second point of
the same region and link, ``during_share`` start while the previous action may still run.

The truth of every touch is the region its true point lies in (the map applied to the surface
sample with the robot's own face label), so the script needs no hand labels. `script_yaml`
writes it in the touch-script format (`unitac.behaviors.script`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ..errors import ConfigError
from ..types import FloatArray, SurfacePoint
from .regions import RegionClassifier
from .script import TOUCHES_FORMAT, TouchScript, TouchStep


@dataclass(frozen=True)
class GenerateOptions:
    """Ranges of the generated touches: force_n [N], duration_s [s] (ramps included), pause_s
    [s]; shares in [0, 1]; boundary_m: "near a boundary" [m]; slide_m: slide length range [m]."""

    n: int = 20
    force_n: tuple[float, float] = (5.0, 25.0)
    duration_s: tuple[float, float] = (0.4, 2.0)
    pause_s: tuple[float, float] = (0.3, 1.2)
    unmapped_share: float = 0.15
    boundary_share: float = 0.4
    boundary_m: float = 0.04
    slide_share: float = 0.2
    slide_m: tuple[float, float] = (0.03, 0.08)
    during_share: float = 0.05
    samples: int = 4000

    def __post_init__(self) -> None:
        if self.n < 1:
            raise ConfigError(f"n={self.n} must be >= 1", field="n")
        for name in ("unmapped_share", "boundary_share", "slide_share", "during_share"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"{name}={v} must be in [0, 1]", field=name)
        for name in ("force_n", "duration_s", "pause_s", "slide_m"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi:
                raise ConfigError(f"{name}=({lo}, {hi}) must satisfy 0 <= lo <= hi", field=name)


@dataclass(frozen=True)
class _Surface:
    pts: list[SurfacePoint]
    p_base: FloatArray
    region: list[str | None]


def _surface(classifier: RegionClassifier, q: FloatArray, samples: int, seed: int) -> _Surface:
    model = classifier.model
    pts = model.sample_surface(samples, rng=np.random.default_rng([seed, 8111]))
    p_base = np.array([model.point_base(sp.link, sp.p_link, q) for sp in pts])
    labels = [model.region_of(sp.link, sp.p_link, sp.normal_link) for sp in pts]
    found = classifier.classify_many(p_base, q, labels)
    return _Surface(pts, p_base, [None if r is None else r.name for r in found])


def generate_script(
    classifier: RegionClassifier,
    q: FloatArray,
    *,
    seed: int,
    options: GenerateOptions | None = None,
    start_s: float = 1.0,
) -> TouchScript:
    """A seeded scenario of `options.n` touches for the classifier's robot and map at posture
    q (n,) [rad] (the robot's posture when it is touched: its stand or home)."""
    o = options or GenerateOptions()
    rng = np.random.default_rng([seed, 6007])
    surf = _surface(classifier, np.asarray(q, dtype=np.float64), o.samples, seed)
    names = [r for r in classifier.map.names if r in set(surf.region)]
    if not names:
        raise ConfigError(
            f"no surface point of robot {classifier.model.name!r} lies in a region of the map",
            path=classifier.map.source,
        )
    keys: list[str | None] = sorted(set(surf.region), key=lambda x: (x is None, x or ""))
    idx = {k: np.flatnonzero(np.array([r == k for r in surf.region])) for k in keys}
    # distance of every sample to the nearest sample of another region (or unmapped)
    d_other = np.full(len(surf.pts), np.inf)
    for k in keys:
        others = np.flatnonzero(np.array([r != k for r in surf.region]))
        if others.size and idx[k].size:
            d, _ = cKDTree(surf.p_base[others]).query(surf.p_base[idx[k]], k=1)
            d_other[idx[k]] = d
    steps: list[TouchStep] = []
    for _ in range(o.n):
        target: str | None
        if None in idx and rng.uniform() < o.unmapped_share:
            target = None
        else:
            target = names[int(rng.integers(len(names)))]
        pool = idx[target]
        near = pool[(d_other[pool] <= o.boundary_m) & (d_other[pool] >= 0.01)]
        if near.size and rng.uniform() < o.boundary_share:
            pool = near
        i = int(pool[int(rng.integers(pool.size))])
        slide = _slide_end(surf, i, pool, rng, o) if rng.uniform() < o.slide_share else None
        steps.append(
            TouchStep(
                region=None,
                point=surf.pts[i],
                force_n=round(float(rng.uniform(*o.force_n)), 1),
                duration_s=round(float(rng.uniform(*o.duration_s)), 2),
                pause_s=round(float(rng.uniform(*o.pause_s)), 2),
                during_action=bool(steps) and bool(rng.uniform() < o.during_share),
                expect=target,
                slide_to=slide,
            )
        )
    return TouchScript(
        classifier.model.name, tuple(steps), start_s, f"<generated seed {seed}, {o.n} touches>"
    )


def _slide_end(
    surf: _Surface,
    i: int,
    pool: Sequence[int] | NDArray[np.int64],
    rng: np.random.Generator,
    o: GenerateOptions,
) -> SurfacePoint | None:
    """A second sample of the same region, link and face, slide_m away (None: none there)."""
    a = surf.pts[i]
    lo, hi = o.slide_m
    cand = [
        j
        for j in (int(x) for x in pool)
        if surf.pts[j].link == a.link
        and surf.region[j] == surf.region[i]
        and lo <= float(np.linalg.norm(surf.p_base[j] - surf.p_base[i])) <= hi
        and float(np.dot(surf.pts[j].normal_link, a.normal_link)) > 0.9
    ]
    if not cand:
        return None
    return surf.pts[int(cand[int(rng.integers(len(cand)))])]


def script_yaml(script: TouchScript, *, header: str = "") -> str:
    """The script in the YAML touch-script format (explicit points, link frame [m])."""

    def vec(v: FloatArray) -> list[float]:
        return [round(float(x), 5) for x in v]

    touches: list[dict[str, Any]] = []
    for st in script.steps:
        if st.point is None:
            raise ConfigError("script_yaml writes explicit touches only", field="touches")
        t: dict[str, Any] = {
            "link": st.point.link,
            "point": vec(st.point.p_link),
            "normal": vec(st.point.normal_link),
            "expect": st.expect if st.expect is not None else "none",
            "force_n": st.force_n,
            "duration_s": st.duration_s,
            "pause_s": st.pause_s,
        }
        if st.slide_to is not None:
            t["slide_to"] = {
                "point": vec(st.slide_to.p_link),
                "normal": vec(st.slide_to.normal_link),
            }
        if st.during_action:
            t["during_action"] = True
        touches.append(t)
    doc = {
        "format": TOUCHES_FORMAT,
        "version": 1,
        "robot": script.robot,
        "start_s": script.start_s,
        "touches": touches,
    }
    body = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)
    lines = "".join(f"# {x}\n" for x in header.splitlines()) if header else ""
    return lines + body
