"""`unitac calibrate --cells`: train the surface-cell classifier of a calibrated bundle, fit its
temperature and its pool with the bundle's confidence on the calibration-only touches, and
store it (`unitac.models.cells`, `unitac.behaviors.cells`). Wiring only: it joins the model
training (models) and the region maths (behaviors), which know nothing of each other."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError
from .types import FloatArray

#: the pools (a, b) `fit_cells` tries: p ∝ cells^a · current^b
POOL_GRID: tuple[tuple[float, float], ...] = tuple(
    (a, b) for a in (0.25, 0.5, 1.0) for b in (0.5, 1.0)
)
#: the gates at which a pool must act wrongly on no more presses than the bundle's confidence
GATES = (0.8, 0.85, 0.9, 0.95)
#: cells per robot when not given (issue 11 session 19: 64 on FR3, docs/behaviors.md)
DEFAULT_CELLS = 64


def fit_cells(
    bundle_path: str | Path,
    *,
    data: Sequence[str],
    calib_only: Sequence[str],
    rmap: Any,
    cells: int = DEFAULT_CELLS,
    seed: int = 0,
) -> dict[str, Any]:
    """Train, fit and store the cell classifier of the calibrated bundle at `bundle_path`
    (with its ``physics_confidence``): trained on the non-``point`` recordings of `data` (the
    bundle's training recordings), the temperature (least log loss of the true cell) and the
    pool (least log loss of the region among the `POOL_GRID` pools whose replayed dispatcher
    acts wrongly on no more calibration-only presses, and rightly on no fewer, than the
    bundle's confidence at every one of `GATES`; none: no pool, decisions as before) on
    `calib_only`, whose residual transfer is cross-fitted over the configurations' parity.
    rmap: the region map. Returns the report."""
    from .behaviors import physics_confidence as pc
    from .behaviors.cells import CellRegions, cell_pool
    from .models import cells as C
    from .models.bundle import Bundle
    from .models.frames import load_training_data
    from .runtime.confidence import stream_pairs

    t0 = time.perf_counter()
    b = Bundle.load(bundle_path)
    if b.config.get(pc.CONFIG_KEY) is None:
        raise ConfigError(
            "--cells needs the physics confidence fitted first (--calib-only, not --no-physics)",
            field="--cells",
        )
    robot = b.robot_model()
    cls = rmap.bind(robot)
    surf = C.Surface.of_bundle(b)
    cell = C.partition_cells(surf.link_index, surf.p_link, cells=cells, seed=seed)
    train = load_training_data(list(data)).frames
    train = train.subset(train.kind != "point")
    model = C.train_cells(C.training_set(b, train, robot, cell, seed=seed), cell, seed=seed)
    frames = load_training_data(list(calib_only)).frames
    pairs = stream_pairs(b, frames, posterior=True)
    conf_of = {int(e): int(c) for e, c in zip(frames.episode, frames.configuration, strict=True)}
    fold = np.array([conf_of[int(e)] % 2 for e in pairs.episode], dtype=np.int64)
    fr = pc.physics_frames(b, cls, pairs, fold)
    labels = pc.candidate_labels(b)
    names = tuple(r.name for r in cls.map.regions)
    cfg = pc.PhysicsConfig.from_json(b.config[pc.CONFIG_KEY])
    current = pc._matrix(pc.frame_probs(cls, fr, labels, cfg), names)
    assert pairs.row is not None
    x_n = C.press_inputs(b, frames)[0][pairs.row]
    y = cell[C.nearest_samples(robot, surf, pairs.p_true, pairs.q)] + 1
    model, t_rep = C.fit_temperature(model, x_n, y)
    regions = CellRegions(cls, model, surf, labels)
    cm = pc._matrix(regions.probs_many(model.probs(x_n), pairs.q), names)
    truth = np.array([len(names) if t is None else names.index(t) for t in fr.truth])
    right0, wrong0 = _replay(current, fr, names, cls)
    rows: list[dict[str, Any]] = []
    for a, bb in POOL_GRID:
        m = cell_pool(cm, current, a=a, b=bb)
        right, wrong = _replay(m, fr, names, cls)
        loss = float(-np.mean(np.log(np.maximum(m[np.arange(truth.size), truth], 1e-3))))
        safe = no_worse(right, wrong, right0, wrong0)
        rows.append(
            {
                "a": a,
                "b": bb,
                "log_loss": round(loss, 4),
                "right": right,
                "wrong": wrong,
                "safe": safe,
            }
        )
    safe_rows = sorted((r for r in rows if r["safe"]), key=lambda r: r["log_loss"])
    pool = None if not safe_rows else {"a": safe_rows[0]["a"], "b": safe_rows[0]["b"]}
    rep = {
        **t_rep,
        "cells": model.cells,
        "training_frames": int(train.contact.sum()),
        "pool": pool,
        "pool_floor": 0.01,
        "pool_grid": rows,
        "right_current": right0,
        "wrong_current": wrong0,
        "seconds": round(time.perf_counter() - t0, 1),
    }
    from dataclasses import replace

    replace(model, report=rep).store(b)
    b.save(bundle_path)
    return rep


def no_worse(
    right: Sequence[int], wrong: Sequence[int], right0: Sequence[int], wrong0: Sequence[int]
) -> bool:
    """Whether a pool's replayed presses (right, wrong per gate) act wrongly on no more and
    rightly on no fewer than the bundle's confidence (right0, wrong0) at every gate: a
    pool that removes wrong actions by acting less is refused too (Spot's, docs/behaviors.md
    session 19)."""
    return all(w <= w0 for w, w0 in zip(wrong, wrong0, strict=True)) and all(
        r >= r0 for r, r0 in zip(right, right0, strict=True)
    )


def _replay(
    m: FloatArray, fr: Any, names: tuple[str, ...], cls: Any
) -> tuple[list[int], list[int]]:
    """Right and wrong presses of the dispatcher replayed on region matrix m (N, R + 1) at
    `GATES`."""
    from .behaviors.physics_confidence import _presses

    probs: list[Mapping[str, float]] = [
        {k: float(v) for k, v in zip(names, r[:-1], strict=True) if v > 0} for r in m
    ]
    return _presses(probs, fr, GATES, cls.map.dispatch.sustain_s)


def pooled_probs(
    bundle: Any, cls: Any, pairs: Any, frames: Any, probs: list[Any]
) -> tuple[list[Any], dict[str, Any] | None]:
    """The region probabilities `probs` of streamed held-out `pairs` (of `frames`) pooled with
    the bundle's cell classifier where it has one with a pool (as `unitac react` decides),
    and the cells' config section (None: none, `probs` unchanged)."""
    from .behaviors import physics_confidence as pc
    from .behaviors.cells import CellRegions, as_matrix, cell_pool
    from .models import cells as C

    model = C.CellModel.from_bundle(bundle)
    if model is None or pairs.row is None or not (model.report or {}).get("pool"):
        return probs, None
    pool = (model.report or {})["pool"]
    surf = C.Surface.of_bundle(bundle)
    regions = CellRegions(cls, model, surf, pc.candidate_labels(bundle))
    x_n = C.press_inputs(bundle, frames)[0][pairs.row]
    cm = regions.probs_many(model.probs(x_n), pairs.q)
    names = regions.names
    out = []
    for c, p in zip(cm, probs, strict=True):
        m = cell_pool(as_matrix(c, names), as_matrix(p, names), a=pool["a"], b=pool["b"])[0]
        out.append({n: float(v) for n, v in zip(names, m[:-1], strict=True)})
    return out, dict(bundle.config["cells"])


def with_cells(bundle: Any, cls: Any, conf: Any, sensor: Any) -> tuple[Any, str]:
    """The confidence `unitac react` decides with: `conf` pooled with the bundle's cell
    classifier (`unitac.behaviors.cells.CellPool`, the sensor's refiner recording each frame's
    inputs) where the bundle has one with a pool and the sensor refines; else `conf` as it is
    (older bundles decide as before). Returns it and a line for the summary ("" if unchanged)."""
    from .behaviors import physics_confidence as pc
    from .behaviors.cells import CellPool, CellRegions, InputRecorder
    from .models import cells as C

    model = C.CellModel.from_bundle(bundle)
    pool = None if model is None else (model.report or {}).get("pool")
    refiner = getattr(sensor, "refiner", None)
    if model is None or not pool or refiner is None:
        return conf, ""
    recorder = InputRecorder(refiner)
    sensor.set_refiner(recorder)
    regions = CellRegions(cls, model, C.Surface.of_bundle(bundle), pc.candidate_labels(bundle))
    line = f", pooled with {model.cells} surface cells (a {pool['a']:g}, b {pool['b']:g})"
    return CellPool(conf, regions, recorder, bundle, a=pool["a"], b=pool["b"]), line
