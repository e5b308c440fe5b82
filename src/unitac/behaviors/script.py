"""Touch scripts for ``unitac react``: which region to touch, how hard, how long.

File format (YAML)::

    format: unitac.touches        # optional
    version: 1
    robot: spot_arm
    start_s: 1.0                  # quiet time first (the sensor tares on it) [s]
    touches:
      - region: left_middle       # a region of the region map: its most central surface point
        force_n: 15               # peak force [N]
        duration_s: 0.8           # ramps included [s]
        pause_s: 1.0              # quiet time after the robot is still again [s]
      - link: front_left_upper_leg  # or an explicit surface point (link frame [m])
        point: [0.0, 0.06, -0.1]
        normal: [0.0, 1.0, 0.0]
        expect: none              # the region the touch should map to ('none': unmapped)
        slide_to:                 # optional: slide from `point` to here (same link) while held
          point: [0.05, 0.06, -0.1]
          normal: [0.0, 1.0, 0.0]
      - region: arm
        during_action: true       # start while the previous action still runs (must be ignored)

``expect`` defaults to the region named by ``region``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .._parse import read_text, vec3
from ..errors import ConfigError
from ..robots.model import RobotModel
from ..types import FloatArray, SurfacePoint
from .regions import RegionClassifier, Sphere

TOUCHES_FORMAT = "unitac.touches"
_TOP = ("format", "version", "robot", "start_s", "touches", "doc")
_STEP = (
    "region",
    "link",
    "point",
    "normal",
    "force_n",
    "duration_s",
    "pause_s",
    "during_action",
    "expect",
    "slide_to",
    "doc",
)


@dataclass(frozen=True)
class TouchStep:
    """One scripted touch: where (a region name or an explicit surface point), force [N],
    duration [s] (ramps included), pause after the robot is still [s], and what is expected;
    slide_to: where a slide ends (same link as `point`; None: a press)."""

    region: str | None
    point: SurfacePoint | None
    force_n: float = 12.0
    duration_s: float = 0.8
    pause_s: float = 1.0
    during_action: bool = False
    expect: str | None = None
    slide_to: SurfacePoint | None = None

    @property
    def target_name(self) -> str:
        if self.region is not None:
            return self.region
        assert self.point is not None
        return f"{self.point.link}:{self.expect or 'none'}"


@dataclass(frozen=True)
class TouchScript:
    robot: str
    steps: tuple[TouchStep, ...]
    start_s: float = 1.0
    source: str = "<touches>"


def load_touch_script(path: str | Path) -> TouchScript:
    path = Path(path)
    text = read_text(path, missing="touch script not found")
    return parse_touch_script(text, source=str(path))


def parse_touch_script(text: str, *, source: str = "<touches>") -> TouchScript:
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ConfigError(
            f"not valid YAML{where}: {getattr(e, 'problem', e)}", path=source
        ) from None
    if not isinstance(doc, dict):
        raise ConfigError("expected a mapping with 'robot' and 'touches'", path=source)
    for k in doc:
        if k not in _TOP:
            raise ConfigError(f"unknown key {k!r}; valid keys: [{', '.join(_TOP)}]", path=source)
    if doc.get("format", TOUCHES_FORMAT) != TOUCHES_FORMAT:
        raise ConfigError(
            f"format is {doc.get('format')!r}, expected {TOUCHES_FORMAT!r}",
            path=source,
            field="format",
        )
    if doc.get("version", 1) != 1:
        raise ConfigError(
            f"version {doc.get('version')!r} is not supported (valid: 1)",
            path=source,
            field="version",
        )
    robot = doc.get("robot")
    if not isinstance(robot, str) or not robot:
        raise ConfigError("'robot' must name the robot", path=source, field="robot")
    start = _num(doc.get("start_s", 1.0), source, "start_s", lo=0.0)
    raw = doc.get("touches")
    if not isinstance(raw, list) or not raw:
        raise ConfigError("'touches' must be a non-empty list", path=source, field="touches")
    steps = tuple(_step(item, source, f"touches[{k}]") for k, item in enumerate(raw))
    return TouchScript(robot, steps, start, source)


def _num(
    v: Any, source: str, field: str, *, lo: float, hi: float = float("inf"), strict: bool = False
) -> float:
    ok = isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v)
    if not ok or v < lo or v > hi or (strict and v <= lo):
        rng = f"({lo}, {hi}]" if strict else f"[{lo}, {hi}]"
        raise ConfigError(f"must be a number in {rng}, got {v!r}", path=source, field=field)
    return float(v)


def _step(item: Any, source: str, where: str) -> TouchStep:
    if not isinstance(item, dict):
        raise ConfigError(
            "must be a mapping with 'region' or 'link'/'point'/'normal'", path=source, field=where
        )
    for k in item:
        if k not in _STEP:
            raise ConfigError(
                f"unknown key {k!r}; valid keys: [{', '.join(_STEP)}]", path=source, field=where
            )
    region = item.get("region")
    has_point = "link" in item or "point" in item or "normal" in item
    if (region is None) == (not has_point):
        raise ConfigError(
            "give either 'region' or 'link' + 'point' + 'normal'", path=source, field=where
        )
    point: SurfacePoint | None = None
    if region is not None and (not isinstance(region, str) or not region):
        raise ConfigError("'region' must be a region name", path=source, field=f"{where}.region")
    if has_point:
        for k in ("link", "point", "normal"):
            if k not in item:
                raise ConfigError(
                    f"missing {k!r} (an explicit touch needs link, point, normal)",
                    path=source,
                    field=where,
                )
        n = vec3(item["normal"], source=source, field=f"{where}.normal")
        norm = float(np.linalg.norm(n))
        if norm < 1e-9:
            raise ConfigError("normal must not be zero", path=source, field=f"{where}.normal")
        link = item["link"]
        if not isinstance(link, str) or not link:
            raise ConfigError(
                f"'link' must be a link name, got {link!r}", path=source, field=f"{where}.link"
            )
        point = SurfacePoint(
            link, vec3(item["point"], source=source, field=f"{where}.point"), n / norm, link
        )
    expect = item.get("expect", region)
    if expect is not None and not isinstance(expect, str):
        raise ConfigError(
            "'expect' must be a region name or 'none'", path=source, field=f"{where}.expect"
        )
    slide_to: SurfacePoint | None = None
    if "slide_to" in item:
        raw = item["slide_to"]
        if point is None or not isinstance(raw, dict) or set(raw) != {"point", "normal"}:
            raise ConfigError(
                "'slide_to' needs an explicit touch (link, point, normal) and is "
                "{point: [x, y, z], normal: [x, y, z]} on the same link",
                path=source,
                field=f"{where}.slide_to",
            )
        n2 = vec3(raw["normal"], source=source, field=f"{where}.slide_to.normal")
        if float(np.linalg.norm(n2)) < 1e-9:
            raise ConfigError("normal must not be zero", path=source, field=f"{where}.slide_to")
        slide_to = SurfacePoint(
            point.link,
            vec3(raw["point"], source=source, field=f"{where}.slide_to.point"),
            n2 / float(np.linalg.norm(n2)),
            point.link,
        )
    during = item.get("during_action", False)
    if not isinstance(during, bool):
        raise ConfigError(
            "'during_action' must be true or false", path=source, field=f"{where}.during_action"
        )
    return TouchStep(
        region=region,
        point=point,
        force_n=_num(
            item.get("force_n", 12.0), source, f"{where}.force_n", lo=0.0, hi=200.0, strict=True
        ),
        duration_s=_num(
            item.get("duration_s", 0.8), source, f"{where}.duration_s", lo=0.0, hi=30.0, strict=True
        ),
        pause_s=_num(item.get("pause_s", 1.0), source, f"{where}.pause_s", lo=0.0, hi=60.0),
        during_action=during,
        expect=None if expect in (None, "none") else expect,
        slide_to=slide_to,
    )


def check_touch_script(
    script: TouchScript,
    classifier: RegionClassifier,
    points: dict[str, SurfacePoint] | None = None,
) -> None:
    """Raise `ConfigError` naming the script file and ``touches[k].<field>`` unless every touch
    can be played on this map and robot: its ``region`` and ``expect`` are regions of the map
    (or ``none``), an explicit ``link`` is a touch link, and (given `points`, from
    `region_touch_points`) a region touch has a surface point to aim at. Checked before the run,
    so that a bad touch does not stop it halfway."""
    names = classifier.map.names
    links = classifier.model.links
    for k, st in enumerate(script.steps):
        where = f"touches[{k}]"
        for fld, value in (("region", st.region), ("expect", st.expect)):
            if value is not None and value not in names:
                extra = ", none" if fld == "expect" else ""
                raise ConfigError(
                    f"{value!r} is not a region of the map {classifier.map.source}; "
                    f"valid: [{', '.join(names)}{extra}]",
                    path=script.source,
                    field=f"{where}.{fld}",
                )
        if st.point is not None and st.point.link not in links:
            raise ConfigError(
                f"link {st.point.link!r} is not a touch link of robot "
                f"{classifier.model.name!r}; valid: [{', '.join(links)}]",
                path=script.source,
                field=f"{where}.link",
            )
        if points is not None and st.region is not None and st.region not in points:
            raise ConfigError(
                f"region {st.region!r} holds no surface point at this posture, so it cannot be "
                f"touched; regions with one: [{', '.join(sorted(points))}]",
                path=script.source,
                field=f"{where}.region",
            )


#: touch points per (robot, map, posture, seed, samples): sampling the surface takes seconds
_POINTS_CACHE: dict[tuple[object, ...], dict[str, SurfacePoint]] = {}


def region_touch_points(
    classifier: RegionClassifier,
    q: FloatArray,
    *,
    seed: int = 0,
    samples: int = 3000,
) -> dict[str, SurfacePoint]:
    """For every region, the surface point a person would touch: of area-uniform samples of the
    outer surface (seeded) that fall in the region at posture q (n,) [rad], the one nearest
    the sphere's centre for a sphere region (a button), else the one nearest their centroid.
    Regions without a sample are left out."""
    model: RobotModel = classifier.model
    m = classifier.map
    key = (
        model.name,
        model.model.nbody,
        m.source,
        m.names,
        np.round(q, 6).tobytes(),
        seed,
        samples,
    )
    hit = _POINTS_CACHE.get(key)
    if hit is not None:
        return dict(hit)
    rng = np.random.default_rng([seed, 97])
    pts = model.sample_surface(samples, rng=rng)
    poses = {lk: model.link_pose(lk, q) for lk in {sp.link for sp in pts}}
    p_base = np.array([poses[sp.link][0] @ sp.p_link + poses[sp.link][1] for sp in pts])
    labels = [model.region_of(sp.link, sp.p_link, sp.normal_link) for sp in pts]
    found = classifier.classify_many(p_base, q, labels)
    out: dict[str, SurfacePoint] = {}
    for region in classifier.map.names:
        inside = [k for k, r in enumerate(found) if r is not None and r.name == region]
        if not inside:
            continue
        reg = classifier.map.region(region)
        if isinstance(reg.shape, Sphere):
            rot, pos = model.link_pose(reg.link, q) if reg.link else (np.eye(3), np.zeros(3))
            centre = rot @ reg.shape.center + pos
        else:
            centre = p_base[inside].mean(axis=0)
        best = min(inside, key=lambda k: float(np.linalg.norm(p_base[k] - centre)))
        out[region] = pts[best]
    if len(_POINTS_CACHE) > 16:
        _POINTS_CACHE.clear()
    _POINTS_CACHE[key] = dict(out)
    return out


def region_touch_point(
    classifier: RegionClassifier, region: str, q: FloatArray, *, seed: int = 0, samples: int = 3000
) -> SurfacePoint:
    """`region_touch_points` for one region; raises when the region holds no surface point."""
    classifier.map.region(region)  # raises UnknownNameError naming the regions
    pts = region_touch_points(classifier, q, seed=seed, samples=samples)
    if region not in pts:
        raise ConfigError(
            f"region {region!r} contains no surface point of robot {classifier.model.name!r} "
            "at this posture",
            path=classifier.map.source,
        )
    return pts[region]
