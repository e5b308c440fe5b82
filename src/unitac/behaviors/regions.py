"""Region maps: named patches of the robot surface, each bound to an action.

A region map is a YAML file::

    format: unitac.regions          # optional
    version: 1
    robot: spot_arm
    dispatch: {cooldown_s: 1.0, debounce_s: 0.3, settle_s: 0.8, confirm_s: 0.25}  # optional
    regions:                        # first match wins: put small regions before large ones
      - name: gripper
        label: gripper              # the sensor's region label must be one of these (optional)
        action: play_bow
      - name: left_upper_front
        link: body                  # shapes are tested in this link's frame (default: base)
        box: {min: [0.15, 0.05, 0.0], max: [1.0, 1.0, 1.0]}          # [m]
        action: {name: turn_on_forehand, direction: right}
      - name: top_middle
        link: body
        halfspace: [{normal: [0, 0, 1], offset: 0.03}, {normal: [1, 0, 0], offset: -0.15}]
        action: lie_down            # n·p_link >= offset for every half-space
      - name: green_button
        link: fr3_link2
        sphere: {center: [0, -0.07, 0.05], radius: 0.07}
        action: {name: pick_block, colour: green}
      - name: patch
        markers: {ids: [3, 4, 5], radius: 0.05}   # within 5 cm of one of these markers
        action: wiggle

A region has at most one shape (box, halfspace, sphere, markers) and may add a ``label``
condition; a region with neither matches every touch (a catch-all, put it last).
"""

from __future__ import annotations

import importlib.resources
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import yaml

from .._parse import read_text, vec3
from ..errors import ConfigError, UnknownNameError, check_format_header
from ..robots.markers import MarkerSet
from ..robots.model import RobotModel
from ..types import FloatArray
from .actions import ActionCatalog, ActionSpec, ParamValue, catalog_for

REGIONS_FORMAT = "unitac.regions"
REGIONS_VERSION = 1

_TOP_KEYS = ("format", "version", "robot", "dispatch", "regions", "doc")
_REGION_KEYS = ("name", "action", "link", "box", "halfspace", "sphere", "markers", "label", "doc")
_SHAPE_KEYS = ("box", "halfspace", "sphere", "markers")
_DISPATCH_KEYS = (
    "debounce_s",
    "cooldown_s",
    "settle_s",
    "confirm_s",
    "min_confidence",
    "sustain_s",
)


# -- shapes (all in the region's link frame, metres) -----------------------------------------
@dataclass(frozen=True)
class Box:
    """Axis-aligned box in the link frame: lo <= p_link <= hi, (3,) each [m]."""

    lo: FloatArray
    hi: FloatArray

    def contains(self, p_link: FloatArray) -> bool:
        return bool(np.all(p_link >= self.lo) and np.all(p_link <= self.hi))


@dataclass(frozen=True)
class HalfSpaces:
    """Intersection of half-spaces n_k · p_link >= d_k; normals (k, 3), offsets (k,) [m]."""

    normals: FloatArray
    offsets: FloatArray

    def contains(self, p_link: FloatArray) -> bool:
        return bool(np.all(self.normals @ p_link >= self.offsets))


@dataclass(frozen=True)
class Sphere:
    """Ball in the link frame: |p_link - center| <= radius [m]."""

    center: FloatArray
    radius: float

    def contains(self, p_link: FloatArray) -> bool:
        return bool(np.linalg.norm(p_link - self.center) <= self.radius)


@dataclass(frozen=True)
class MarkerBall:
    """Within `radius` [m] of one of the markers `ids` (positions at the current q)."""

    ids: tuple[int, ...]
    radius: float


Shape = Box | HalfSpaces | Sphere | MarkerBall


@dataclass(frozen=True)
class Region:
    """A named patch of the surface bound to an action.

    link: frame the shape is tested in (None: the robot base frame); shape: None matches any
    point; labels: the sensor's region label must be one of these (empty: any label).
    """

    name: str
    action: ActionSpec
    link: str | None = None
    shape: Shape | None = None
    labels: tuple[str, ...] = ()
    doc: str = ""


@dataclass(frozen=True)
class DispatchSettings:
    """Dispatch timing from a map's ``dispatch:`` block (see `Dispatcher`), seconds.

    debounce_s: a touch starting this soon after the previous one ended is the same touch;
    cooldown_s: least time between two actions; settle_s: gating after an action ends;
    confirm_s: decide on the estimate this long after the touch started (0: at once);
    min_confidence: least probability of a region, averaged over the last ``sustain_s`` of
    the press, for its action to fire (else the touch is ``unsure`` and fires nothing; a
    sensor without an error model gives 1 or 0, see `PointRegions`)."""

    debounce_s: float = 0.3
    cooldown_s: float = 1.0
    settle_s: float = 0.8
    confirm_s: float = 0.0
    min_confidence: float = 0.9
    sustain_s: float = 0.25


@dataclass(frozen=True)
class RegionMap:
    """Regions of one robot, in match order (first match wins)."""

    robot: str
    regions: tuple[Region, ...]
    source: str = "<regions>"
    dispatch: DispatchSettings = field(default_factory=DispatchSettings)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(r.name for r in self.regions)

    def region(self, name: str) -> Region:
        for r in self.regions:
            if r.name == name:
                return r
        raise UnknownNameError("region", name, self.names)

    def action_groups(self) -> dict[str, str]:
        """Region name -> the first region (in match order) whose action is the same (name
        and parameters): regions that would run the same action decide together (both lower
        fronts of Spot shift it onto the haunches). A region whose action no earlier region
        has maps to itself."""
        first: dict[str, str] = {}
        out: dict[str, str] = {}
        for r in self.regions:
            out[r.name] = first.setdefault(str(r.action), r.name)
        return out

    def bind(self, model: RobotModel, *, markers: MarkerSet | None = None) -> RegionClassifier:
        """A classifier for this robot; checks that every link and marker id exists."""
        return RegionClassifier(self, model, markers=markers)


class RegionClassifier:
    """Says which region of a `RegionMap` a touch is in, for one robot model.

    Not thread-safe (uses the model's scratch data).
    """

    def __init__(
        self, region_map: RegionMap, model: RobotModel, *, markers: MarkerSet | None = None
    ) -> None:
        self.map = region_map
        self.model = model
        self.markers = markers
        for k, r in enumerate(region_map.regions):
            _check_link(region_map, k, model)
            _check_labels(region_map, k, model)
            if isinstance(r.shape, MarkerBall):
                if markers is None:
                    raise ConfigError(
                        f"region {r.name!r} is defined by markers, but no marker set was given",
                        path=region_map.source,
                        field=f"regions[{k}].markers",
                    )
                for mid in r.shape.ids:
                    if mid not in markers.ids:
                        raise ConfigError(
                            f"region {r.name!r}: marker id {mid} is not in the marker set "
                            f"(ids {min(markers.ids)}..{max(markers.ids)})",
                            path=region_map.source,
                            field=f"regions[{k}].markers.ids",
                        )

    def classify(
        self, point_base: FloatArray, q: FloatArray, *, label: str | None = None
    ) -> Region | None:
        """The first region containing the touch, or None (unmapped).

        point_base: estimated contact point in the robot base frame, (3,) [m];
        q: joint positions, (n,) [rad] (to place link frames and markers); label: the sensor's
        region label of the touch, if any.
        """
        p = np.asarray(point_base, dtype=np.float64)
        for r in self.map.regions:
            if r.labels and label not in r.labels:
                continue
            if r.shape is None:
                return r
            if isinstance(r.shape, MarkerBall):
                if self._near_markers(r.shape, p, q):
                    return r
                continue
            p_link = self._to_link(r.link, p, q)
            if r.shape.contains(p_link):
                return r
        return None

    def classify_many(
        self, points_base: FloatArray, q: FloatArray, labels: Sequence[str | None]
    ) -> list[Region | None]:
        """`classify` for many points at one posture: points_base (k, 3) [m], labels (k,)."""
        pts = np.asarray(points_base, dtype=np.float64).reshape(-1, 3)
        if len(labels) != pts.shape[0]:
            raise ConfigError(f"{len(labels)} labels for {pts.shape[0]} points")
        out: list[Region | None] = [None] * pts.shape[0]
        open_ = np.ones(pts.shape[0], dtype=bool)
        lab = np.array([x if x is not None else "" for x in labels], dtype=object)
        for r in self.map.regions:
            hit = open_.copy()
            if r.labels:
                hit &= np.isin(lab, np.array(r.labels, dtype=object))
            if r.shape is not None and hit.any():
                idx = np.flatnonzero(hit)
                if isinstance(r.shape, MarkerBall):
                    ok = [self._near_markers(r.shape, pts[i], q) for i in idx]
                else:
                    if r.link is None or r.link == self.model.base_link:
                        p_link = pts[idx]
                    else:
                        rot, pos = self.model.link_pose(r.link, q)
                        p_link = (pts[idx] - pos) @ rot
                    ok = [r.shape.contains(p) for p in p_link]
                hit[idx] = np.asarray(ok, dtype=bool)
            for i in np.flatnonzero(hit):
                out[i] = r
            open_ &= ~hit
        return out

    def _to_link(self, link: str | None, p_base: FloatArray, q: FloatArray) -> FloatArray:
        if link is None or link == self.model.base_link:
            return p_base
        rot, pos = self.model.link_pose(link, q)
        out: FloatArray = rot.T @ (p_base - pos)
        return out

    def _near_markers(self, shape: MarkerBall, p_base: FloatArray, q: FloatArray) -> bool:
        ms = self.markers
        if ms is None:  # refused in __init__
            return False
        for mid in shape.ids:
            mk = ms.by_id(mid)
            pm = self.model.point_base(mk.link, mk.point.p_link, q)
            if float(np.linalg.norm(pm - p_base)) <= shape.radius:
                return True
        return False


def _check_link(region_map: RegionMap, k: int, model: RobotModel) -> None:
    """Raise `ConfigError` unless region `k`'s ``link`` is a link of `model` (or its base)."""
    r = region_map.regions[k]
    if r.link is None:
        return
    bodies = sorted(set(model.links) | {model.base_link})
    try:
        model.body_id(r.link)
    except UnknownNameError as e:
        hint = ""
        if r.link in ("base", "world", "base_link"):
            hint = f" (its base frame is {model.base_link!r}: give that, or leave 'link' out)"
        raise ConfigError(
            f"region {r.name!r}: link {r.link!r} is not in robot {model.name!r}{hint}; "
            f"touchable links: [{', '.join(bodies)}]",
            path=region_map.source,
            field=f"regions[{k}].link",
        ) from e


def _check_labels(region_map: RegionMap, k: int, model: RobotModel) -> None:
    """Raise `ConfigError` unless every ``label`` of region `k` is one the sensor can give
    (`RobotModel.regions`): an unknown label would make the region match nothing."""
    r = region_map.regions[k]
    valid = set(model.regions)
    for lab in r.labels:
        if lab not in valid:
            raise ConfigError(
                f"region {r.name!r}: label {lab!r} is not a region label of robot "
                f"{model.name!r}, so the region could never match; valid labels: "
                f"[{', '.join(sorted(valid))}]",
                path=region_map.source,
                field=f"regions[{k}].label",
            )


# -- loading ---------------------------------------------------------------------------------
def builtin_map_names() -> tuple[str, ...]:
    """Robots with a built-in region map (``unitac/behaviors/maps/<robot>.yaml``)."""
    root = importlib.resources.files("unitac.behaviors") / "maps"
    return tuple(
        sorted(p.name[: -len(".yaml")] for p in root.iterdir() if p.name.endswith(".yaml"))
    )


def builtin_region_map(robot: str) -> RegionMap:
    """The paper's region map of a built-in robot (``spot_arm``, ``fr3``)."""
    names = builtin_map_names()
    if robot not in names:
        raise UnknownNameError("built-in region map", robot, names)
    res = importlib.resources.files("unitac.behaviors") / "maps" / f"{robot}.yaml"
    return parse_region_map(res.read_text(), source=f"<built-in {robot}.yaml>")


def load_region_map(path: str | Path, *, catalog: ActionCatalog | None = None) -> RegionMap:
    """Read and validate a region map file (see the module docstring for the format)."""
    path = Path(path)
    text = read_text(path, missing="region map file not found")
    return parse_region_map(text, source=str(path), catalog=catalog)


def parse_region_map(
    text: str, *, source: str = "<regions>", catalog: ActionCatalog | None = None
) -> RegionMap:
    """Parse YAML text; actions are checked against `catalog` (default: the robot's)."""
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ConfigError(
            f"not valid YAML{where}: {getattr(e, 'problem', e)}", path=source
        ) from None
    return region_map_from_dict(doc, source=source, catalog=catalog)


def region_map_from_dict(
    doc: Any, *, source: str = "<regions>", catalog: ActionCatalog | None = None
) -> RegionMap:
    if not isinstance(doc, dict):
        raise ConfigError("expected a mapping with 'robot' and 'regions'", path=source)
    _check_keys(doc, _TOP_KEYS, source, "")
    check_format_header(doc, fmt=REGIONS_FORMAT, version=REGIONS_VERSION, source=source)
    robot = doc.get("robot")
    if not isinstance(robot, str) or not robot:
        raise ConfigError(
            "'robot' must name the robot (e.g. spot_arm, fr3)", path=source, field="robot"
        )
    cat = catalog if catalog is not None else catalog_for(robot)
    raw = doc.get("regions")
    if not isinstance(raw, list) or not raw:
        raise ConfigError("'regions' must be a non-empty list", path=source, field="regions")
    regions: list[Region] = []
    seen: set[str] = set()
    for k, item in enumerate(raw):
        r = _region(item, source, f"regions[{k}]", cat)
        if r.name in seen:
            raise ConfigError(
                f"region name {r.name!r} is used twice", path=source, field=f"regions[{k}].name"
            )
        seen.add(r.name)
        regions.append(r)
    return RegionMap(robot, tuple(regions), source, _dispatch(doc.get("dispatch"), source))


def pool_actions(probs: Mapping[str, float], groups: Mapping[str, str]) -> dict[str, float]:
    """Region probabilities summed over the regions that run the same action: group key (the
    group's first region, `RegionMap.action_groups`; a name not in `groups` is its own
    group) -> probability. The sum over the groups is the sum of `probs`."""
    out: dict[str, float] = {}
    for k, v in probs.items():
        g = groups.get(k, k)
        out[g] = out.get(g, 0.0) + float(v)
    return out


def _dispatch(raw: Any, source: str) -> DispatchSettings:
    if raw is None:
        return DispatchSettings()
    if not isinstance(raw, dict):
        raise ConfigError(
            f"must be a mapping with keys {list(_DISPATCH_KEYS)}", path=source, field="dispatch"
        )
    _check_keys(raw, _DISPATCH_KEYS, source, "dispatch")
    vals: dict[str, float] = {}
    for key in _DISPATCH_KEYS:
        if key in raw:
            v = raw[key]
            if isinstance(v, bool) or not isinstance(v, int | float) or v < 0 or not np.isfinite(v):
                raise ConfigError(
                    f"must be a number >= 0, got {v!r}", path=source, field=f"dispatch.{key}"
                )
            if key == "min_confidence" and not 0.0 < v <= 1.0:
                raise ConfigError(
                    f"must be a probability in (0, 1], got {v!r}",
                    path=source,
                    field=f"dispatch.{key}",
                )
            vals[key] = float(v)
    return DispatchSettings(**vals)


def _check_keys(d: Mapping[str, Any], valid: Sequence[str], source: str, where: str) -> None:
    for key in d:
        if key not in valid:
            raise ConfigError(
                f"unknown key {key!r}; valid keys: [{', '.join(valid)}]",
                path=source,
                field=where or None,
            )


def _region(item: Any, source: str, where: str, cat: ActionCatalog) -> Region:
    if not isinstance(item, dict):
        raise ConfigError(
            "must be a mapping with at least 'name' and 'action'", path=source, field=where
        )
    _check_keys(item, _REGION_KEYS, source, where)
    name = item.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError("'name' must be a non-empty string", path=source, field=f"{where}.name")
    if "action" not in item:
        raise ConfigError(f"region {name!r} has no 'action'", path=source, field=f"{where}.action")
    action = cat.validate(
        _action(item["action"], source, f"{where}.action"), path=source, field=f"{where}.action"
    )
    link = item.get("link")
    if link is not None and (not isinstance(link, str) or not link):
        raise ConfigError("'link' must be a link name", path=source, field=f"{where}.link")
    shapes = [k for k in _SHAPE_KEYS if k in item]
    if len(shapes) > 1:
        raise ConfigError(
            f"region {name!r} has several shapes {shapes}; "
            f"give at most one of [{', '.join(_SHAPE_KEYS)}]",
            path=source,
            field=where,
        )
    shape: Shape | None = None
    if shapes:
        key = shapes[0]
        shape = _shape(key, item[key], source, f"{where}.{key}")
    if isinstance(shape, MarkerBall) and link is not None:
        raise ConfigError(
            "a markers region takes no 'link' (markers carry their own)",
            path=source,
            field=f"{where}.link",
        )
    labels_raw = item.get("label", [])
    if isinstance(labels_raw, str):
        labels_raw = [labels_raw]
    if not isinstance(labels_raw, list) or not all(isinstance(x, str) and x for x in labels_raw):
        raise ConfigError(
            "'label' must be a region label or a list of them", path=source, field=f"{where}.label"
        )
    doc = item.get("doc", "")
    return Region(name, action, link, shape, tuple(labels_raw), str(doc))


def _action(raw: Any, source: str, where: str) -> ActionSpec:
    if isinstance(raw, str) and raw:
        return ActionSpec(raw)
    if isinstance(raw, dict) and isinstance(raw.get("name"), str):
        params: dict[str, ParamValue] = {}
        for k, v in raw.items():
            if k == "name":
                continue
            if not isinstance(v, str | int | float) or isinstance(v, bool):
                raise ConfigError(
                    f"parameter {k!r} must be a string or a number, got {v!r}",
                    path=source,
                    field=f"{where}.{k}",
                )
            params[str(k)] = v if isinstance(v, str) else float(v)
        return ActionSpec(str(raw["name"]), MappingProxyType(params))
    raise ConfigError(
        f"must be an action name or a mapping {{name: ..., <param>: ...}}, got {raw!r}",
        path=source,
        field=where,
    )


def _positive(v: Any, source: str, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) or v <= 0:
        raise ConfigError(f"must be a number > 0 [m], got {v!r}", path=source, field=where)
    return float(v)


def _shape(key: str, raw: Any, source: str, where: str) -> Shape:
    if key == "box":
        if not isinstance(raw, dict) or set(raw) != {"min", "max"}:
            raise ConfigError(
                "must be {min: [x, y, z], max: [x, y, z]} in the link frame [m]",
                path=source,
                field=where,
            )
        lo, hi = (
            vec3(raw["min"], source=source, field=f"{where}.min"),
            vec3(raw["max"], source=source, field=f"{where}.max"),
        )
        if np.any(lo > hi):
            raise ConfigError(
                f"min {lo.tolist()} must be <= max {hi.tolist()} on every axis",
                path=source,
                field=where,
            )
        return Box(lo, hi)
    if key == "halfspace":
        items = raw if isinstance(raw, list) else [raw]
        if not items:
            raise ConfigError("must give at least one {normal, offset}", path=source, field=where)
        normals, offsets = [], []
        for j, h in enumerate(items):
            w = f"{where}[{j}]" if isinstance(raw, list) else where
            if not isinstance(h, dict) or set(h) != {"normal", "offset"}:
                raise ConfigError(
                    "must be {normal: [x, y, z], offset: d} (n·p >= d)", path=source, field=w
                )
            n = vec3(h["normal"], source=source, field=f"{w}.normal")
            norm = float(np.linalg.norm(n))
            if norm < 1e-9:
                raise ConfigError("normal must not be zero", path=source, field=f"{w}.normal")
            d = h["offset"]
            if isinstance(d, bool) or not isinstance(d, int | float) or not np.isfinite(d):
                raise ConfigError(
                    f"offset must be a number [m], got {d!r}", path=source, field=f"{w}.offset"
                )
            normals.append(n / norm)
            offsets.append(float(d) / norm)
        return HalfSpaces(np.array(normals), np.array(offsets))
    if key == "sphere":
        if not isinstance(raw, dict) or set(raw) != {"center", "radius"}:
            raise ConfigError(
                "must be {center: [x, y, z], radius: r} in the link frame [m]",
                path=source,
                field=where,
            )
        return Sphere(
            vec3(raw["center"], source=source, field=f"{where}.center"),
            _positive(raw["radius"], source, f"{where}.radius"),
        )
    # markers
    if not isinstance(raw, dict) or "ids" not in raw or not set(raw) <= {"ids", "radius"}:
        raise ConfigError("must be {ids: [marker ids], radius: r [m]}", path=source, field=where)
    ids = raw["ids"]
    if (
        not isinstance(ids, list)
        or not ids
        or not all(isinstance(i, int) and not isinstance(i, bool) for i in ids)
    ):
        raise ConfigError(
            f"ids must be a non-empty list of integers, got {ids!r}",
            path=source,
            field=f"{where}.ids",
        )
    radius = _positive(raw.get("radius", 0.05), source, f"{where}.radius")
    return MarkerBall(tuple(ids), radius)
