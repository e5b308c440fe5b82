"""The press-level decision map (`unitac.behaviors.decision_map`) fitted several ways on the
calibration-only touches and replayed on held-out presses (e.g. robot instance 1).

    .venv/bin/python benchmarks/react_decision_map.py BUNDLE --fit DIR --check DIR \
        [--z 0 1 2] [--fit-frames 6 12] [--cache X.json] [--out REPORT.json]

BUNDLE: calibrated, with its physics confidence (``unitac calibrate --calib-only``); the
region probabilities of every frame are those of its stored physics config, the fit frames'
residual transfer cross-fitted over the configurations' parity (as `fit_confidence` does).
--fit-frames: decision frames kept per press for the fit (the calibration keeps 6; more
replays the sustain window more faithfully and costs more refinement). --cache: keep the
streamed frames' probabilities (JSON) so another --z runs without streaming again. Prints,
per (frames, z, capped at p or not), where the gate 0.9 acts and the replayed right / missed
/ wrong on the check presses per gate, against the raw gate.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

GATES = (0.6, 0.7, 0.8, 0.85, 0.9, 0.95)


def _probs(b: Any, cls: Any, frames: Any, per: int, fit: bool) -> dict[str, Any]:
    from unitac.behaviors import physics_confidence as pc
    from unitac.behaviors.confidence import RegionConfidence, true_regions
    from unitac.runtime.confidence import Calibration, stream_pairs

    cfg = pc.PhysicsConfig.from_json(b.config[pc.CONFIG_KEY])
    cal = Calibration.from_bundle(b)
    assert cal is not None
    pairs = stream_pairs(b, frames, per_recording=per, posterior=True)
    conf = RegionConfidence(cls, cal)
    truth = true_regions(conf, pairs.p_true, pairs.q, pairs.label)
    labels = pc.candidate_labels(b)
    if fit:  # cross-fitted, as the decision map's fit sees them
        conf_of = {
            int(e): int(c) for e, c in zip(frames.episode, frames.configuration, strict=True)
        }
        fold = np.array([conf_of[int(e)] % 2 for e in pairs.episode], dtype=np.int64)
        pf = pc.physics_frames(b, cls, pairs, fold)
        probs = pc.frame_probs(cls, pf, labels, cfg)
    else:
        pconf = pc.PhysicsConfidence(cls, conf, labels=labels, source=lambda p: None, config=cfg)
        probs = [
            dict(pconf.probs_of(post, p, q))
            for post, p, q in zip(pairs.posterior or (), pairs.p_est, pairs.q, strict=True)
        ]
    return {
        "probs": [dict(p) for p in probs],
        "truth": truth,
        "press": pairs.episode.tolist(),
        "age": pairs.age.tolist(),
    }


def main() -> None:
    from unitac.behaviors.decision_map import fit_decision_map, replay
    from unitac.behaviors.regions import builtin_region_map
    from unitac.models.bundle import Bundle
    from unitac.models.frames import load_training_data

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bundle", type=Path)
    ap.add_argument("--fit", nargs="+", required=True)
    ap.add_argument("--check", nargs="+", required=True)
    ap.add_argument("--z", type=float, nargs="+", default=[1.0])
    ap.add_argument("--fit-frames", type=int, nargs="+", default=[6])
    ap.add_argument("--cache", type=Path)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    b = Bundle.load(args.bundle)
    robot = b.robot_model()
    rmap = builtin_region_map(robot.name)
    cls = rmap.bind(robot)
    cache: dict[str, Any] = (
        json.loads(args.cache.read_text()) if args.cache and args.cache.exists() else {}
    )
    t0 = time.perf_counter()
    if "check" not in cache:
        cache["check"] = _probs(b, cls, load_training_data(args.check).frames, 1_000_000, False)
    for n in args.fit_frames:
        if f"fit{n}" not in cache:
            t1 = time.perf_counter()
            cache[f"fit{n}"] = _probs(b, cls, load_training_data(args.fit).frames, n, True)
            cache[f"fit{n}_s"] = round(time.perf_counter() - t1, 1)
    if args.cache:
        args.cache.write_text(json.dumps(cache))
    print(f"streamed in {time.perf_counter() - t0:.0f} s")
    ck = cache["check"]
    cargs = (ck["probs"], ck["truth"], np.array(ck["press"]), np.array(ck["age"]))
    sus = rmap.dispatch.sustain_s
    raw = replay(*cargs, sustain_s=sus, gates=GATES)
    rows: list[dict[str, Any]] = [{"fit": "raw p", "check": raw}]
    for n in args.fit_frames:
        f = cache[f"fit{n}"]
        for z, cap in [(z, cap) for z in args.z for cap in (False, True)]:
            d = fit_decision_map(
                f["probs"], f["truth"], np.array(f["press"]), np.array(f["age"]), rmap, z=z, cap=cap
            )
            fit_rep = replay(
                f["probs"],
                f["truth"],
                np.array(f["press"]),
                np.array(f["age"]),
                sustain_s=sus,
                gates=GATES,
                decision=d,
            )
            rows.append(
                {
                    "fit": f"{n} frames/press, z {z:g}{', cap' if cap else ''}",
                    "acts_at": {f"{g:g}": d.threshold(g) for g in GATES},
                    "check": replay(*cargs, sustain_s=sus, gates=GATES, decision=d),
                    "on_fit": fit_rep,
                    "map": d.to_json(),
                }
            )
    print(f"{robot.name}: {len(set(ck['press']))} check presses; r/m/w per gate, ECE")
    for r in rows:
        c = r["check"]
        cells = "  ".join(
            f"{g:g}: {c[f'{g:g}']['right']}/{c[f'{g:g}']['missed']}/{c[f'{g:g}']['wrong']}"
            for g in GATES
        )
        at = r.get("acts_at", {}).get("0.9")
        print(f"  {r['fit']:<24} 0.9 at p>={at}  {cells}  ECE {c['ece']}")
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
