"""Linear vs log-linear pool of the physics and the residual transfer (issue 11, session 18).

    .venv/bin/python benchmarks/log_pool.py --bundle B --calib-only DIR --check DIR \
        [--out results.json]

B: a bundle calibrated the demo's way (`unitac calibrate B --data ... --calib-only DIR`, its
linear physics confidence fitted). Streams the calibration-only touches once through the
live sensor (the residual transfer cross-fitted over the configurations' parity, as `unitac
calibrate` fits), scores every log pool of the grids (`log_pool_grid`) and replays the
dispatcher on their presses at 0.8, 0.85, 0.9, 0.95 (right / wrong); then streams the held-out
recordings `--check` (another robot instance) and replays, for the linear pool, the pool
`fit_log_pool` keeps, the pool of least log loss and the safe pool (no more wrong
calibration presses than the linear one at any gate) with the most right presses at 0.9:
right / missed / wrong per gate and the ECE, as `unitac calibrate --check` reports them.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from typing import Any

import numpy as np

from unitac.behaviors import physics_confidence as pc
from unitac.behaviors.confidence import RegionConfidence, check_pairs, true_regions
from unitac.behaviors.regions import builtin_region_map
from unitac.models.bundle import Bundle
from unitac.models.frames import load_training_data
from unitac.runtime.confidence import Calibration, stream_pairs

GATES = (0.8, 0.85, 0.9, 0.95)


def _calib_frames(b: Bundle, cls: Any, folder: str) -> pc.PhysicsFrames:
    frames = load_training_data([folder]).frames
    pairs = stream_pairs(b, frames, posterior=True)
    conf_of = {int(e): int(c) for e, c in zip(frames.episode, frames.configuration, strict=True)}
    fold = np.array([conf_of[int(e)] % 2 for e in pairs.episode], dtype=np.int64)
    return pc.physics_frames(b, cls, pairs, fold)


def _check(b: Bundle, cls: Any, folder: str, cfgs: dict[str, pc.PhysicsConfig]) -> dict[str, Any]:
    """`unitac calibrate --check`'s press table and ECE for each config."""
    cal = Calibration.from_bundle(b)
    assert cal is not None
    conf = RegionConfidence(cls, cal)
    pairs = stream_pairs(
        b, load_training_data([folder]).frames, per_recording=1_000_000, posterior=True
    )
    assert pairs.posterior is not None
    res = [conf.region_probs(p, q) for p, q in zip(pairs.p_est, pairs.q, strict=True)]
    truth = true_regions(conf, pairs.p_true, pairs.q, pairs.label)
    fr = pc.PhysicsFrames(
        pairs.posterior, pairs.p_est, pairs.q, res, truth, pairs.episode, pairs.age
    )
    labels = pc.candidate_labels(b)
    out: dict[str, Any] = {}
    for name, cfg in cfgs.items():
        probs = list(pc.frame_probs(cls, fr, labels, cfg))
        rep = check_pairs(conf, pairs, sustain_s=cls.map.dispatch.sustain_s, probs=probs)
        out[name] = {"ece": round(float(rep["ece"]), 4), "decisions": rep["decisions"]}
    out["presses"] = int(np.unique(pairs.episode).size)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bundle", required=True)
    ap.add_argument("--calib-only", required=True)
    ap.add_argument("--check", required=True)
    ap.add_argument("--out")
    args = ap.parse_args()
    t0 = time.perf_counter()
    b = Bundle.load(args.bundle)
    robot = b.robot_model()
    cls = builtin_region_map(robot.name).bind(robot)
    lin = pc.PhysicsConfig.from_json(b.config[pc.CONFIG_KEY])
    fr = _calib_frames(b, cls, args.calib_only)
    labels = pc.candidate_labels(b)
    print(f"calibration-only frames streamed: {len(fr.truth)} ({time.perf_counter() - t0:.0f} s)")
    base, base_loss, names, scored = pc.log_pool_grid(cls, fr, labels, lin)
    right0, wrong0 = pc._presses(base, fr, GATES, cls.map.dispatch.sustain_s)
    rows: list[dict[str, Any]] = []
    for loss, cfg, m in scored:
        right, wrong = pc._presses(pc.pool_probs(m, names), fr, GATES, cls.map.dispatch.sustain_s)
        safe = all(x <= y for x, y in zip(wrong, wrong0, strict=True))
        rows.append(
            {
                **pc._pool_key(cfg),
                "log_loss": round(loss, 4),
                "wrong": wrong,
                "right": right,
                "safe": safe,
            }
        )
    print(f"linear: log loss {base_loss:.4f}, wrong {wrong0}, right {right0} at {GATES}")
    for r in rows[:8]:
        print("  least loss:", r)
    safe = [r for r in rows if r["safe"]]
    safe.sort(key=lambda r: (-r["right"][2], r["log_loss"]))
    for r in safe[:8]:
        print("  safe, most right at 0.9:", r)
    fitted, fit_rep = pc.fit_log_pool(cls, fr, labels, lin)

    def cfg_of(r: dict[str, Any]) -> pc.PhysicsConfig:
        return replace(
            lin,
            pool="log",
            pool_residual=r["a"],
            pool_physics=r["b"],
            pool_temperature=r["temperature"],
            pool_floor=r["floor"],
        )

    cfgs = {"linear": lin, "fit_log_pool": fitted, "least_loss": cfg_of(rows[0])}
    if safe:
        cfgs["safe_most_right"] = cfg_of(safe[0])
    chk = _check(b, cls, args.check, cfgs)
    for name in cfgs:
        d = chk[name]["decisions"]
        print(
            f"check {name}: ECE {chk[name]['ece']}; "
            + "; ".join(f"{g}: {v['right']}/{v['missed']}/{v['wrong']}" for g, v in d.items())
        )
    out = {
        "bundle": args.bundle,
        "linear": {"log_loss": round(base_loss, 4), "wrong": wrong0, "right": right0},
        "grid": rows,
        "fit_log_pool": fit_rep,
        "configs": {k: v.to_json() for k, v in cfgs.items()},
        "check": chk,
        "seconds": round(time.perf_counter() - t0, 1),
    }
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
