"""Surface-cell classifier vs the bundle's region confidence, press by press (issue 11, s19 H1).

    .venv/bin/python benchmarks/cells.py --robot fr3 [--bundle B] [--cells 64] \
        [--data DIR] [--calib-only DIR] [--check DIR] [--out results.json]

B: a calibrated bundle (default /work/runs_s19/R/bundle, the demo's). Trains the cell
classifier (`unitac.models.cells`) on the bundle's own training frames (instance 0's marker and
no-contact recordings of --data, Spot also the extra markers' recordings; FR3 also the robot
model's generated frames), then streams the calibration-only touches (--calib-only, six
decision frames per press, the residual transfer cross-fitted over the configurations' parity
as `unitac calibrate` fits) and the held-out recordings --check (robot instance 1, every
decision frame) through the live sensor, and replays the dispatcher (`press_decisions`,
right / missed / wrong at 0.8 / 0.85 / 0.9 / 0.95) for:

- ``current``: the bundle's confidence (residual transfer mixed or pooled with the physics);
- ``cells``: the cell classifier alone at its fitted temperature;
- ``mix``: w cells + (1 - w) current; ``pool``: cells^a current^b (floor 0.01);
- ``pool_fit``: the pool as `unitac calibrate --cells` fits it (its grid, no more wrong and
  no fewer right presses at every gate; none: the current confidence);
- ``cells_x_phys``: cells x the physics posterior's region sums where the refiner chose a
  point (floor 0.01), the cells alone elsewhere.

Calibration-only rows are cross-fitted: the temperature and each variant's parameter fitted on
the configurations of one parity (least log loss among those acting wrongly on no more presses
there than ``current`` at any gate; none: least log loss), replayed on the other. --check rows
use the fits on all calibration-only touches.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from unitac.behaviors import physics_confidence as pc
from unitac.behaviors.cells import CellRegions
from unitac.behaviors.confidence import RegionConfidence, press_decisions, true_regions
from unitac.behaviors.regions import builtin_region_map
from unitac.cells_fit import POOL_GRID, no_worse
from unitac.data.frames import LabeledFrames
from unitac.models import cells as C
from unitac.models.bundle import Bundle
from unitac.models.frames import load_training_data
from unitac.runtime.confidence import Calibration, stream_pairs

GATES = (0.8, 0.85, 0.9, 0.95)
FLOOR = 0.01
Params = dict[str, float]


def _train_frames(data: str, extra: str | None) -> LabeledFrames:
    fr = load_training_data([data]).frames
    tf = fr.subset((fr.instance == 0) & (fr.kind != "point"))
    if extra:
        ex = load_training_data([extra]).frames
        tf = LabeledFrames.concat([tf, ex.subset(ex.kind == "marker")])
    return tf


class Held:
    """One held-out stream: frames, truth, the current confidence's probabilities (N, R + 1),
    the physics' (N, R + 1) and where used (N,), the cells' inputs, true classes, folds."""

    def __init__(self, b: Bundle, cls: Any, folder: str, *, calib: bool, cm: C.CellModel) -> None:
        frames = load_training_data([folder]).frames
        kw: dict[str, Any] = {} if calib else {"per_recording": 1_000_000}
        pairs = stream_pairs(b, frames, posterior=True, **kw)
        assert pairs.posterior is not None and pairs.row is not None
        conf_of = {
            int(e): int(c) for e, c in zip(frames.episode, frames.configuration, strict=True)
        }
        self.fold = np.array([conf_of[int(e)] % 2 for e in pairs.episode], dtype=np.int64)
        if calib:
            fr = pc.physics_frames(b, cls, pairs, self.fold)
        else:
            cal = Calibration.from_bundle(b)
            assert cal is not None
            conf = RegionConfidence(cls, cal)
            res = [conf.region_probs(p, q) for p, q in zip(pairs.p_est, pairs.q, strict=True)]
            truth = true_regions(conf, pairs.p_true, pairs.q, pairs.label)
            fr = pc.PhysicsFrames(
                pairs.posterior, pairs.p_est, pairs.q, res, truth, pairs.episode, pairs.age
            )
        self.fr = fr
        self.names = tuple(r.name for r in cls.map.regions)
        labels = pc.candidate_labels(b)
        lin = pc.PhysicsConfig.from_json(b.config[pc.CONFIG_KEY])
        cl = pc.classify_frames(cls, fr, labels, max_temperature=None)
        self.current = pc._matrix(pc.frame_probs(cls, fr, labels, lin, classified=cl), self.names)
        phys_cfg = replace(lin, weight=1.0, pool="linear")
        self.phys = pc._matrix(pc.frame_probs(cls, fr, labels, phys_cfg, classified=cl), self.names)
        self.used = np.array([p is not None and p.used for p in fr.posterior])
        x_n, _ = C.press_inputs(b, frames)
        self.x_n = x_n[pairs.row]
        surf = C.Surface.of_bundle(b)
        robot = b.robot_model()
        self.y = cm.sample_cell[C.nearest_samples(robot, surf, pairs.p_true, pairs.q)] + 1
        self.logits = cm.logits(self.x_n)
        self.regions = CellRegions(cls, cm, surf, labels)
        self.sustain = cls.map.dispatch.sustain_s
        self.truth = list(fr.truth)
        self.t_idx = np.array(
            [len(self.names) if t is None else self.names.index(t) for t in self.truth]
        )

    def cells(self, t: float, rows: Any = slice(None)) -> Any:
        """Cells' region matrix (n, R + 1) at temperature t."""
        pcl = C.softmax(self.logits[rows] / t)
        m = np.array(
            [
                [d.get(k, 0.0) for k in self.names]
                for d in self.regions.probs_many(pcl, self.fr.q[rows])
            ]
        ).reshape(-1, len(self.names))
        return np.hstack([m, np.maximum(0.0, 1.0 - m.sum(axis=1, keepdims=True))])

    def decide(self, m: Any, rows: Any) -> dict[str, dict[str, int]]:
        probs = [{k: float(v) for k, v in zip(self.names, r[:-1], strict=True) if v > 0} for r in m]
        return press_decisions(
            probs,
            [self.truth[i] for i in rows],
            self.fr.press[rows],
            np.asarray(self.fr.age)[rows],
            sustain_s=self.sustain,
            thresholds=GATES,
        )

    def loss(self, m: Any, rows: Any) -> float:
        p = m[np.arange(m.shape[0]), self.t_idx[rows]]
        return float(-np.mean(np.log(np.maximum(p, 1e-3))))


def _norm(m: Any) -> Any:
    return m / np.maximum(m.sum(axis=1, keepdims=True), 1e-12)


def _variants(h: Held, rows: Any, t: float) -> dict[str, Callable[[Params], Any]]:
    """Each variant's region matrix on `rows` as a function of its parameters."""
    cells = h.cells(t, rows)
    cur, phys, used = h.current[rows], h.phys[rows], h.used[rows]

    def pool(p: Params) -> Any:
        if p["a"] == 0.0:  # no pool: the current confidence itself (not floored)
            return cur
        return _norm(np.maximum(cells, FLOOR) ** p["a"] * np.maximum(cur, FLOOR) ** p["b"])

    def prod(p: Params) -> Any:
        pr = _norm(np.maximum(cells, FLOOR) * np.maximum(phys, FLOOR) ** p["b"])
        return np.where(used[:, None], pr, cells)

    return {
        "current": lambda p: cur,
        "cells": lambda p: cells,
        "mix": lambda p: p["w"] * cells + (1 - p["w"]) * cur,
        "pool": pool,
        "pool_fit": pool,
        "cells_x_phys": prod,
    }


GRIDS: dict[str, list[Params]] = {
    "current": [{}],
    "cells": [{}],
    "mix": [{"w": w} for w in (0.25, 0.5, 0.75)],
    "pool": [{"a": a, "b": b} for a in (0.5, 1.0) for b in (0.5, 1.0)],
    "cells_x_phys": [{"b": b} for b in (0.25, 0.5, 1.0)],
    # `unitac calibrate --cells`' own grid and rule (`no_worse`); none passes: a 0, the
    # current confidence alone
    "pool_fit": [{"a": a, "b": b} for a, b in POOL_GRID],
}


def _wrong(dec: Mapping[str, Mapping[str, int]]) -> list[int]:
    return [dec[f"{g:g}"]["wrong"] for g in GATES]


def _right(dec: Mapping[str, Mapping[str, int]]) -> list[int]:
    return [dec[f"{g:g}"]["right"] for g in GATES]


def _fit(h: Held, rows: Any) -> tuple[float, dict[str, Params]]:
    """Temperature (least cell log loss) and each variant's parameters on `rows`."""
    cm = h.regions.model
    t = C.fit_temperature(cm, h.x_n[rows], h.y[rows])[0].temperature
    var = _variants(h, rows, t)
    dec0 = h.decide(var["current"]({}), rows)
    base, base_right = _wrong(dec0), _right(dec0)
    chosen: dict[str, Params] = {}
    for name, fn in var.items():
        scored = []
        for p in GRIDS[name]:
            m = fn(p)
            dec = h.decide(m, rows)
            if name == "pool_fit":
                safe = no_worse(_right(dec), _wrong(dec), base_right, base)
            else:
                safe = all(x <= y for x, y in zip(_wrong(dec), base, strict=True))
            scored.append((not safe, h.loss(m, rows), p))
        scored.sort(key=lambda s: (s[0], s[1]))
        chosen[name] = scored[0][2]
        if name == "pool_fit" and scored[0][0]:
            chosen[name] = {"a": 0.0, "b": 1.0}
    return t, chosen


def _apply(h: Held, rows: Any, t: float, params: dict[str, Params]) -> dict[str, Any]:
    var = _variants(h, rows, t)
    out = {}
    for name, fn in var.items():
        m = fn(params[name])
        out[name] = {
            "params": params[name],
            "loss": round(h.loss(m, rows), 4),
            "decisions": h.decide(m, rows),
        }
    return out


def _merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """Two folds' replays summed per variant and gate."""
    out = {}
    for name in a:
        dec = {
            g: {
                k: a[name]["decisions"][g][k] + b[name]["decisions"][g][k]
                for k in a[name]["decisions"][g]
            }
            for g in a[name]["decisions"]
        }
        out[name] = {"params": [a[name]["params"], b[name]["params"]], "decisions": dec}
    return out


def _table(title: str, rows: dict[str, Any]) -> None:
    print(f"\n{title}")
    print("| variant | params | " + " | ".join(f"{g:g} r/m/w" for g in GATES) + " |")
    for name, r in rows.items():
        d = r["decisions"]
        cells = " | ".join(
            f"{d[f'{g:g}']['right']}/{d[f'{g:g}']['missed']}/{d[f'{g:g}']['wrong']}" for g in GATES
        )
        print(f"| {name} | {r['params']} | {cells} |")


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot", required=True)
    ap.add_argument("--bundle")
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--hidden", type=int, nargs="+", default=[128, 128])
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--data")
    ap.add_argument("--extra", help="Spot: the extra markers' recordings (default: runs_s19's)")
    ap.add_argument("--calib-only")
    ap.add_argument("--check")
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    root = f"/work/runs_s19/{args.robot}"
    extra = args.extra or (f"{root}/data_instance0_extra" if args.robot == "spot_arm" else None)
    t0 = time.perf_counter()
    b = Bundle.load(args.bundle or f"{root}/bundle")
    robot = b.robot_model()
    cls = builtin_region_map(robot.name).bind(robot)
    surf = C.Surface.of_bundle(b)
    cell = C.partition_cells(surf.link_index, surf.p_link, cells=args.cells, seed=0)
    ts = C.training_set(b, _train_frames(args.data or f"{root}/data_instance0", extra), robot, cell)
    cm = C.train_cells(ts, cell, hidden=tuple(args.hidden), epochs=args.epochs)
    t_train = time.perf_counter() - t0
    print(
        f"cells {cm.cells}, training frames {ts.y.size} ({int(ts.generated.sum())} generated), "
        f"{t_train:.0f} s"
    )
    rec, gen = ts.y[~ts.generated], ts.y[ts.generated]
    print(
        f"cells with a recorded touch: {np.unique(rec[rec > 0]).size}, with a generated one: "
        f"{np.unique(gen[gen > 0]).size}"
    )
    cal = Held(b, cls, args.calib_only or f"{root}/data_instance0_calib", calib=True, cm=cm)
    print(
        f"calibration-only: {len(cal.truth)} frames, {np.unique(cal.fr.press).size} presses "
        f"({time.perf_counter() - t0:.0f} s)"
    )
    folds = [np.flatnonzero(cal.fold == f) for f in (0, 1)]
    fits = [_fit(cal, folds[f]) for f in (0, 1)]
    cross = _merge(_apply(cal, folds[1], *fits[0]), _apply(cal, folds[0], *fits[1]))
    _table("calibration-only presses, cross-fitted (fit on one parity, replay on the other)", cross)
    allrows = np.arange(len(cal.truth))
    t_all, p_all = _fit(cal, allrows)
    chk = Held(b, cls, args.check or f"{root}/data_instance1", calib=False, cm=cm)
    held = _apply(chk, np.arange(len(chk.truth)), t_all, p_all)
    _table(
        f"held-out {args.check or 'data_instance1'}: {np.unique(chk.fr.press).size} presses, "
        f"T {t_all}",
        held,
    )
    out = {
        "bundle": args.bundle or f"{root}/bundle",
        "cells": cm.cells,
        "train_s": round(t_train, 1),
        "temperatures": [f[0] for f in fits] + [t_all],
        "calibration_crossfit": cross,
        "check": held,
        "seconds": round(time.perf_counter() - t0, 1),
    }
    print(f"\ntotal {out['seconds']} s")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
