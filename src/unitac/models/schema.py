"""The bundle's ``config.json`` as a typed schema, and the checks of its tensors.

`BUNDLE_KEYS` is the one list of the keys a bundle config may hold: its type, whether it is
required, and a check of its value. Adding a key to the format is one line here; a key that is
not listed is refused on load (it would be silently ignored otherwise). `OUTPUT_NEEDS` says
which keys each ``output`` needs, and each method (`unitac.models.methods`) which outputs it
writes.

The config is written and read here: `new_config` is the header every bundle starts from (the
method's sections come from its ``fit``), `read_config` validates a loaded one and brings an
older version up to this one (`BUNDLE_VERSION`):

- version 2 (this one) adds ``method_config``: the method's typed config (`MethodConfig.to_json`,
  e.g. `unitac.models.methods.unitac.UnitacConfig`), read back by `method_config`;
- version 1 bundles (before the method registry) load unchanged: their ``method_config`` is
  read from ``training.options`` (the same fields), and they predict as before.

`check_tensors` checks the weights against the config: every tensor the config names exists
and has the shape the config implies (the feature width, the layer chain, the KNN table, the
class table, the surface), and every floating tensor is finite (NaN/inf weights are refused:
they would evaluate without an error, to nonsense).

Every failure raises `BundleError` naming the file, the key or tensor, and what is valid.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BundleError, ConfigError, UniTacError
from .features import feature_dim, parse_features
from .methods import MethodConfig, get_method, method_names

BUNDLE_FORMAT = "unitac.bundle"
BUNDLE_VERSION = 2
#: versions `read_config` reads (an older one is brought up to `BUNDLE_VERSION`)
READABLE_VERSIONS: tuple[int, ...] = (1, 2)
#: the registered methods (`unitac.models.methods`), in the demo's table order
METHODS: tuple[str, ...] = method_names()
OUTPUTS: tuple[str, ...] = (
    "point_zero",
    "point_contact",
    "point_detector",
    "classes",
    "knn_point",
    "knn_classes",
    "model_based",
)

Check = Callable[[Any, str], None]  # (value, where) -> raises BundleError


def _fail(where: str, message: str) -> BundleError:
    return BundleError(f"{where}: {message}")


def _one_of(valid: Sequence[Any], what: str) -> Check:
    def check(v: Any, where: str) -> None:
        if v not in valid:
            raise _fail(where, f"{what} {v!r} not supported; valid: {list(valid)}")

    return check


def _names(v: Any, where: str) -> None:
    if not v or not all(isinstance(x, str) and x for x in v) or len(set(v)) != len(v):
        raise _fail(where, f"must be a non-empty list of distinct names, got {v!r}")


def _features(v: Any, where: str) -> None:
    try:
        parse_features(v, source=where)
    except ConfigError as e:
        raise BundleError(str(e)) from None


def _robot(v: Any, where: str) -> None:
    # old bundles: the robot's name; new ones: {"name": ..., "profile": {...}, "model_file": ...}
    if isinstance(v, dict):
        if not isinstance(v.get("name"), str):
            raise _fail(where, "an object robot entry needs a string 'name'")
    elif not isinstance(v, str):
        raise _fail(where, f"must be a robot name or an object, got {type(v).__name__}")


def _press(v: Any, where: str) -> None:
    from ..runtime.press import PressSpec

    try:
        PressSpec.from_json(v)
    except ConfigError as e:
        raise _fail(where, str(e)) from None


def _refine(v: Any, where: str) -> None:
    from .refine import RefineConfig

    RefineConfig.from_json(v, source=where)


def _refine_floating(v: Any, where: str) -> None:
    from .refine_floating import KINDS, SPREADS

    if v.get("kind") not in KINDS:
        raise _fail(where, f"'kind' must be one of {list(KINDS)}, got {v.get('kind')!r}")
    if v.get("spread", "physics") not in SPREADS:
        raise _fail(where, f"'spread' must be one of {list(SPREADS)}, got {v.get('spread')!r}")


def _version(v: Any, where: str) -> None:
    if v not in READABLE_VERSIONS:
        raise _fail(
            where,
            f"version {v!r} not supported (this unitac reads versions {list(READABLE_VERSIONS)}); "
            "retrain the bundle with `unitac train`, or use the unitac that wrote it",
        )


def _method_config(v: Any, where: str) -> None:
    if not isinstance(v.get("version"), int):
        raise _fail(where, "needs an integer 'version' (the method config's)")


def _positive(v: Any, where: str) -> None:
    if isinstance(v, bool) or not (np.isfinite(v) and v > 0):
        raise _fail(where, f"must be a finite number > 0, got {v!r}")


@dataclass(frozen=True)
class Key:
    """One config key: name, accepted JSON types, required on every bundle, value check."""

    name: str
    types: tuple[type, ...]
    required: bool = False
    check: Check | None = None


NONE = type(None)
#: every key a bundle config may hold (add a key here: one line)
BUNDLE_KEYS: tuple[Key, ...] = (
    Key("format", (str,), True, _one_of((BUNDLE_FORMAT,), "format")),
    Key("version", (int,), True, _version),
    Key("method", (str,), True, _one_of(METHODS, "unknown method")),
    Key("method_config", (dict,), False, _method_config),  # version 2
    Key("robot", (str, dict), True, _robot),
    Key("joint_names", (list,), True, _names),
    Key("markers", (dict, NONE)),
    Key("features", (list,), True, _features),
    Key("needs", (dict,)),
    Key("output", (str,), True, _one_of(OUTPUTS, "unknown output")),
    Key("normalization", (dict,)),
    Key("network", (dict,)),
    Key("contact_radius", (int, float), False, _positive),
    Key("detector", (dict, NONE)),
    Key("classes", (dict,)),
    Key("knn", (dict,)),
    Key("model_based", (dict,)),
    Key("surface_links", (list,), False, _names),
    Key("projection", (dict, NONE)),
    Key("augment", (dict,)),
    Key("press", (dict, NONE), False, _press),  # issue 11: whole-press estimate (runtime.press)
    Key("refine", (dict, NONE), False, _refine),  # issue 11: model-based refinement (models.refine)
    Key("refine_floating", (dict,), False, _refine_floating),  # its floating-base model
    Key("training", (dict,)),
    Key("calibration", (dict,)),  # issue 11: held-out errors (unitac.runtime.confidence)
    # issue 11 item 4: the refiner posterior's region confidence (behaviors.physics_confidence)
    Key("physics_confidence", (dict,)),
    # issue 11 item 4 (session 16): the press-level calibration of the dispatcher's decision
    # (behaviors.decision_map)
    Key("decision_map", (dict,)),
    # issue 11 item 4 (session 19): the surface-cell classifier (models.cells)
    Key("cells", (dict,)),
)
KEYS_BY_NAME: dict[str, Key] = {k.name: k for k in BUNDLE_KEYS}

#: keys each output needs besides the required ones
OUTPUT_NEEDS: dict[str, tuple[str, ...]] = {
    "point_zero": ("normalization", "network", "contact_radius"),
    "point_contact": ("normalization", "network"),
    "point_detector": ("normalization", "network", "detector"),
    "classes": ("normalization", "network", "classes"),
    "knn_point": ("normalization", "knn", "contact_radius"),
    "knn_classes": ("normalization", "knn", "classes"),
    "model_based": ("model_based", "surface_links"),
}


def check_config(config: Any, *, source: str) -> dict[str, Any]:
    """Validate a bundle config against `BUNDLE_KEYS` and `OUTPUT_NEEDS`; returns it."""
    if not isinstance(config, dict):
        raise _fail(source, f"must be a JSON object, got {type(config).__name__}")
    unknown = sorted(set(config) - set(KEYS_BY_NAME))
    if unknown:
        raise _fail(
            source,
            f"unknown key {unknown[0]!r}; valid keys: {sorted(KEYS_BY_NAME)}",
        )
    for key in BUNDLE_KEYS:
        where = f"{source}: {key.name!r}"
        if key.name not in config:
            if key.required:
                raise _fail(source, f"missing key {key.name!r} (every bundle has it)")
            continue
        v = config[key.name]
        if not isinstance(v, key.types) or (isinstance(v, bool) and bool not in key.types):
            names = ["null" if t is NONE else t.__name__ for t in key.types]
            raise _fail(where, f"has type {type(v).__name__}; valid: {', '.join(names)}")
        if key.check is not None and v is not None:
            key.check(v, where)
    outputs = get_method(config["method"]).outputs
    if config["output"] not in outputs:
        raise _fail(
            f"{source}: 'output'",
            f"{config['output']!r} is not an output of method {config['method']!r}; valid: "
            f"{list(outputs)}",
        )
    for need in OUTPUT_NEEDS.get(config["output"], ()):
        if config.get(need) is None:
            raise _fail(source, f"output {config['output']!r} needs the key {need!r}")
    if config.get("projection") and "surface_links" not in config:
        raise _fail(source, "a surface projection needs the key 'surface_links'")
    if config.get("refine") and "surface_links" not in config:
        raise _fail(source, "a model-based refinement ('refine') needs the key 'surface_links'")
    return config


def new_config(
    method: str, *, robot: Any, joint_names: Sequence[str], markers: Any, config: MethodConfig
) -> dict[str, Any]:
    """The header of a new bundle's config (version `BUNDLE_VERSION`): method, its typed
    `config`, robot entry (`unitac.robots.record.robot_entry`, or ""), joint names (the input
    order), markers (marker-set JSON or None); ``projection`` None until a fit sets it."""
    return {
        "format": BUNDLE_FORMAT,
        "version": BUNDLE_VERSION,
        "method": method,
        "method_config": config.to_json(),
        "robot": robot,
        "joint_names": list(joint_names),
        "markers": markers,
        "projection": None,
    }


def read_config(raw: Any, *, source: str) -> dict[str, Any]:
    """A loaded config, validated (`check_config`) and brought up to `BUNDLE_VERSION`: a
    version-1 config gets its ``method_config`` from ``training.options``. Its method config
    must read back (`method_config`); every failure is one `BundleError` line naming `source`."""
    config = dict(check_config(raw, source=source))
    if config["version"] < BUNDLE_VERSION:
        options = config.get("training", {}).get("options", {})
        try:
            cfg = get_method(config["method"]).config(options if isinstance(options, dict) else {})
        except (UniTacError, TypeError, ValueError) as e:
            where = f"{source}: 'training.options'"
            raise _fail(where, f"{e}; retrain with `unitac train`") from None
        config["method_config"] = cfg.to_json()
        config["version"] = BUNDLE_VERSION
    method_config(config, source=source)
    return config


def method_config(config: Mapping[str, Any], *, source: str = "bundle config") -> MethodConfig:
    """The typed config of the bundle's method (its defaults where the config has none, as in
    a hand-made bundle)."""
    method = get_method(config["method"])
    doc = config.get("method_config")
    if doc is None:
        return method.config({})
    return method.config_type.from_json(doc, source=f"{source}: 'method_config'")


def check_tensors(
    config: Mapping[str, Any], tensors: Mapping[str, NDArray[Any]], *, source: str
) -> None:
    """Check the weights against a validated config (names, dtypes, shapes, finite values).

    Index tensors (`INDEX_TENSORS`) must be integers; every other tensor float32 or float64:
    a float16 or integer weight is refused (naming it), not cast, since casting would hide a
    bundle that another tool wrote with a different precision."""
    for name, arr in tensors.items():
        a = np.asarray(arr)
        _check_dtype(name, a, source)
        if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
            bad = int(np.size(a) - np.count_nonzero(np.isfinite(a)))
            raise _fail(source, f"tensor {name!r} holds {bad} NaN or inf values")
    shapes = _Shapes(config, tensors, source)
    n = len(config["joint_names"])
    d = feature_dim(parse_features(config["features"]), n)
    out = config["output"]
    if "normalization" in config and out != "model_based":
        norm = config["normalization"]
        for k in ("scale", "offset"):
            shapes.need(norm.get(k), (d,), f"normalization.{k}")
    if "network" in config and out in ("point_zero", "point_contact", "point_detector", "classes"):
        _check_network(config, shapes, d)
    if out.startswith("knn_"):
        x = shapes.need("knn.x", (None, d), "knn")
        m = x.shape[0]
        if out == "knn_point":
            shapes.need("knn.y", (m, 3), "knn")
        else:
            labels = shapes.need("knn.labels", (m,), "knn")
            c = shapes.need("classes.positions", (None, 3), "classes").shape[0]
            if labels.size and (labels.min() < 0 or labels.max() >= c):
                raise _fail(source, f"tensor 'knn.labels' holds labels outside 0..{c - 1}")
        k = config["knn"].get("k")
        if not isinstance(k, int) or not 1 <= k <= m:
            raise _fail(source, f"knn.k={k!r} must be an integer in 1..{m} (the stored frames)")
    if out in ("classes", "knn_classes"):
        ids = config["classes"].get("marker_ids")
        if not isinstance(ids, list):
            raise _fail(source, "classes.marker_ids must be a list of marker ids")
        shapes.need("classes.positions", (len(ids) + 1, 3), "classes")
    if config.get("detector"):
        shapes.need(config["detector"].get("sigma"), (n,), "detector.sigma")
        if config["detector"].get("proj"):
            shapes.need(config["detector"]["proj"], (None, n), "detector.proj")
    if out == "model_based":
        shapes.need(config["model_based"].get("bias"), (n,), "model_based.bias")
    if "surface_links" in config:
        idx = shapes.need("surface.link_index", (None,), "surface_links")
        s = idx.shape[0]
        shapes.need("surface.p_link", (s, 3), "surface_links")
        shapes.need("surface.n_link", (s, 3), "surface_links")
        if idx.size and (idx.min() < 0 or idx.max() >= len(config["surface_links"])):
            raise _fail(source, "tensor 'surface.link_index' points outside 'surface_links'")


#: tensors that hold indices (integers); every other tensor holds float32/float64 values
INDEX_TENSORS = (
    "knn.labels",
    "surface.link_index",
    "calibration.episode",
    "cells.sample_cell",
)


def _check_dtype(name: str, a: NDArray[Any], source: str) -> None:
    if name in INDEX_TENSORS:
        if a.dtype.kind not in "iu":
            raise _fail(
                source,
                f"tensor {name!r} is {a.dtype}; index tensors are integers (int64)",
            )
        return
    if a.dtype not in (np.float32, np.float64):
        raise _fail(
            source,
            f"tensor {name!r} is {a.dtype}; weights must be float32 or float64 "
            "(re-save it as float32; nothing is cast on load)",
        )


def _check_network(config: Mapping[str, Any], shapes: _Shapes, d: int) -> None:
    net = config["network"]
    if net.get("in_dim") not in (None, d):
        raise _fail(shapes.source, f"network.in_dim {net.get('in_dim')} != feature width {d}")
    width = d
    for i, layer in enumerate(net.get("layers") or []):
        kind = layer.get("kind") if isinstance(layer, dict) else None
        if kind == "linear":
            w = shapes.need(layer.get("weight"), (None, width), f"network.layers[{i}]")
            width = w.shape[0]
            shapes.need(layer.get("bias"), (width,), f"network.layers[{i}]")
        elif kind not in ("relu", "dropout"):
            raise _fail(
                shapes.source, f"network.layers[{i}]: kind {kind!r}; valid: linear, relu, dropout"
            )
    heads = net.get("heads")
    if not isinstance(heads, dict) or not heads:
        raise _fail(shapes.source, "network.heads must name at least one head")
    rows = {"point": 3, "contact": 1, "classes": None, "force": 3}
    for h, hd in heads.items():
        if h not in rows or not isinstance(hd, dict):
            raise _fail(shapes.source, f"network.heads: unknown head {h!r}; valid: {list(rows)}")
        w = shapes.need(hd.get("weight"), (rows[h], width), f"network.heads.{h}")
        shapes.need(hd.get("bias"), (w.shape[0],), f"network.heads.{h}")
        for k in ("scale", "offset"):
            if k in hd:
                shapes.need(hd[k], (w.shape[0],), f"network.heads.{h}.{k}")


class _Shapes:
    def __init__(
        self, config: Mapping[str, Any], tensors: Mapping[str, NDArray[Any]], source: str
    ) -> None:
        self.tensors = tensors
        self.source = source

    def need(self, name: Any, shape: tuple[int | None, ...], key: str) -> NDArray[Any]:
        """The tensor `name` (named by config `key`), which must have `shape` (None: any)."""
        if not isinstance(name, str) or name not in self.tensors:
            raise _fail(
                self.source,
                f"{key} names tensor {name!r}, which model.safetensors does not hold",
            )
        a = np.asarray(self.tensors[name])
        ok = a.ndim == len(shape) and all(
            s is None or s == g for s, g in zip(shape, a.shape, strict=True)
        )
        if not ok:
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            raise _fail(self.source, f"tensor {name!r} has shape {tuple(a.shape)}, expected {want}")
        return a
