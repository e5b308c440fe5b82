"""What the evaluation view draws: accuracy-vs-ε curves and per-marker / per-region errors.

`EvalView` is a plain value; `load_eval_report` reads it from an evaluation report JSON file
(`unitac eval --out REPORT.json`). The reader accepts the fields documented in
``docs/viewer.md``; anything else in the file is ignored.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._parse import read_json
from ..errors import ConfigError
from ..types import FloatArray


@dataclass(frozen=True)
class EvalView:
    """Evaluation results to draw.

    eps_m: thresholds ε, (E,) [m], increasing; curves: label (method / split) -> accuracy at
    each ε, (E,) in [0, 1] (fraction of test frames whose localisation error is below ε);
    marker_error_m: marker id -> mean localisation error of touches at that marker [m];
    region_error_m: region -> mean localisation error [m] (markers without their own error are
    coloured by their region's); title: shown above the curve.
    """

    eps_m: FloatArray
    curves: Mapping[str, FloatArray]
    marker_error_m: Mapping[int, float] = field(default_factory=dict)
    region_error_m: Mapping[str, float] = field(default_factory=dict)
    title: str = ""

    def __post_init__(self) -> None:
        eps = np.asarray(self.eps_m, dtype=np.float64)
        if eps.ndim != 1 or eps.size < 2 or not np.all(np.diff(eps) > 0):
            raise ConfigError(
                "eps_m must be an increasing list of at least 2 thresholds [m]", field="eps_m"
            )
        for label, acc in self.curves.items():
            a = np.asarray(acc, dtype=np.float64)
            if a.shape != eps.shape:
                raise ConfigError(
                    f"curve {label!r} has {a.size} values but there are {eps.size} thresholds",
                    field="curves",
                )
            if np.any((a < 0) | (a > 1)):
                raise ConfigError(f"curve {label!r}: accuracy must lie in [0, 1]", field="curves")


def _floats(v: Any, path: str, name: str) -> FloatArray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError("must be a list of numbers", path=path, field=name) from None
    if a.ndim != 1:
        raise ConfigError("must be a flat list of numbers", path=path, field=name)
    return a


def eval_view_from_json(
    doc: Any, *, source: str = "<report>", split: str | None = None, method: str | None = None
) -> EvalView:
    """Build an `EvalView` from a parsed report.

    Two layouts are read:

    * ``unitac eval``'s ``report.json``: ``{"robot", "splits": {split: {method: metrics}}}``
      where metrics has ``curve_eps_cm``, ``curve_acc`` [%] and ``per_region``
      ``{region: {"l2_cm", ...}}``. `split` picks the split (default: the first); every method
      of it is a curve; the region errors of `method` (default ``unitac`` if present, else the
      first method) colour the markers.
    * a plain one: ``eps_m`` [m] (or ``eps_cm``); ``curves`` (label -> accuracy in [0, 1]) or
      ``accuracy``; ``per_marker`` (list of {id, error_m}, or {id: error_m});
      ``per_region`` (region -> error_m); ``title``.
    """
    if not isinstance(doc, dict):
        raise ConfigError("expected a JSON object (an evaluation report)", path=source)
    if "splits" in doc:
        return _from_unitac_report(doc, source=source, split=split, method=method)
    if "eps_m" in doc:
        eps = _floats(doc["eps_m"], source, "eps_m")
    elif "eps_cm" in doc:
        eps = _floats(doc["eps_cm"], source, "eps_cm") / 100.0
    else:
        raise ConfigError(
            "missing 'eps_m' (thresholds in metres; valid: splits, eps_m, eps_cm)", path=source
        )
    curves: dict[str, FloatArray] = {}
    raw_curves = doc.get("curves")
    if isinstance(raw_curves, dict):
        for label, acc in raw_curves.items():
            curves[str(label)] = _floats(acc, source, f"curves.{label}")
    elif "accuracy" in doc:
        curves[str(doc.get("method", "accuracy"))] = _floats(doc["accuracy"], source, "accuracy")
    else:
        raise ConfigError("missing 'curves' (label -> accuracy list) or 'accuracy'", path=source)
    per_marker: dict[int, float] = {}
    raw_pm = doc.get("per_marker", {})
    try:
        if isinstance(raw_pm, dict):
            per_marker = {int(k): float(v) for k, v in raw_pm.items()}
        elif isinstance(raw_pm, list):
            per_marker = {int(it["id"]): float(it["error_m"]) for it in raw_pm}
        else:
            raise TypeError
    except (TypeError, ValueError, KeyError):
        raise ConfigError(
            "must be a list of {id, error_m} objects or an {id: error_m} object",
            path=source,
            field="per_marker",
        ) from None
    per_region: dict[str, float] = {}
    raw_pr = doc.get("per_region", {})
    if not isinstance(raw_pr, dict):
        raise ConfigError("must be an object region -> error_m", path=source, field="per_region")
    for reg, val in raw_pr.items():
        v = val.get("error_m") if isinstance(val, dict) else val
        try:
            per_region[str(reg)] = float(v)  # type: ignore[arg-type]  # checked by the except
        except (TypeError, ValueError):
            raise ConfigError(
                f"region {reg!r}: error must be a number [m]", path=source, field="per_region"
            ) from None
    return _make(eps, curves, per_marker, per_region, str(doc.get("title", "")), source)


def _make(
    eps: FloatArray,
    curves: dict[str, FloatArray],
    per_marker: dict[int, float],
    per_region: dict[str, float],
    title: str,
    source: str,
) -> EvalView:
    try:
        return EvalView(eps, curves, per_marker, per_region, title)
    except ConfigError as e:
        raise ConfigError(str(e), path=source) from None


def _nan(v: Any) -> float:
    return float("nan") if v is None else float(v)


def _from_unitac_report(
    doc: dict[str, Any], *, source: str, split: str | None, method: str | None
) -> EvalView:
    splits = doc["splits"]
    if not isinstance(splits, dict) or not splits:
        raise ConfigError(
            "'splits' must be a non-empty object split -> method -> metrics",
            path=source,
            field="splits",
        )
    if split is None:
        split = next(iter(splits))
    if split not in splits:
        raise ConfigError(
            f"no split {split!r}; splits in the report: {', '.join(splits)}",
            path=source,
            field="splits",
        )
    by_method = splits[split]
    if not isinstance(by_method, dict) or not by_method:
        raise ConfigError(
            "must be a non-empty object method -> metrics", path=source, field=f"splits.{split}"
        )
    if method is None:
        method = "unitac" if "unitac" in by_method else next(iter(by_method))
    if method not in by_method:
        raise ConfigError(
            f"no method {method!r} in split {split!r}; methods: {', '.join(by_method)}",
            path=source,
            field="method",
        )
    eps: FloatArray | None = None
    curves: dict[str, FloatArray] = {}
    for name, met in by_method.items():
        where = f"splits.{split}.{name}"
        if not isinstance(met, dict) or "curve_eps_cm" not in met or "curve_acc" not in met:
            raise ConfigError("needs 'curve_eps_cm' and 'curve_acc'", path=source, field=where)
        e = np.array([_nan(v) for v in met["curve_eps_cm"]]) / 100.0
        if eps is None:
            eps = e
        elif e.shape != eps.shape or not np.allclose(e, eps):
            raise ConfigError(
                "curve_eps_cm differs between methods of one split", path=source, field=where
            )
        curves[str(name)] = np.array([_nan(v) for v in met["curve_acc"]]) / 100.0
    per_region: dict[str, float] = {}
    for reg, val in (by_method[method].get("per_region") or {}).items():
        if isinstance(val, dict) and "l2_cm" in val:
            per_region[str(reg)] = _nan(val["l2_cm"]) / 100.0
    per_marker: dict[int, float] = {}
    for k, v in (by_method[method].get("per_marker") or {}).items():
        per_marker[int(k)] = _nan(v.get("l2_cm") if isinstance(v, dict) else v) / 100.0
    title = f"{doc.get('robot', '')} · split {split} · heat: {method}".strip(" ·")
    return _make(
        eps if eps is not None else np.zeros(0), curves, per_marker, per_region, title, source
    )


def load_eval_report(
    path: str | Path, *, split: str | None = None, method: str | None = None
) -> EvalView:
    """Read an evaluation report JSON file into an `EvalView` (see `eval_view_from_json`)."""
    doc = read_json(path, missing="evaluation report not found")
    return eval_view_from_json(doc, source=str(Path(path)), split=split, method=method)
