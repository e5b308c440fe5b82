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
import itertools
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


def _held_out(b: Bundle, cls: Any, folder: str) -> tuple[RegionConfidence, Any, Any, Any]:
    """The held-out recordings of `folder` streamed through the bundle's sensor: the residual
    transfer, its pairs (every frame, with posteriors), their `PhysicsFrames` and the
    candidates' face labels."""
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
    return conf, pairs, fr, pc.candidate_labels(b)


def _check(b: Bundle, cls: Any, folder: str, cfgs: dict[str, pc.PhysicsConfig]) -> dict[str, Any]:
    """`unitac calibrate --check`'s press table and ECE for each config."""
    conf, pairs, fr, labels = _held_out(b, cls, folder)
    out: dict[str, Any] = {}
    for name, cfg in cfgs.items():
        probs = list(pc.frame_probs(cls, fr, labels, cfg))
        rep = check_pairs(conf, pairs, sustain_s=cls.map.dispatch.sustain_s, probs=probs)
        out[name] = {"ece": round(float(rep["ece"]), 4), "decisions": rep["decisions"]}
    out["presses"] = int(np.unique(pairs.episode).size)
    return out


def _agree_probs(
    cls: Any,
    fr: pc.PhysicsFrames,
    labels: Any,
    lin: pc.PhysicsConfig,
    cfg: pc.PhysicsConfig,
    cl: Any = None,
) -> list[Any]:
    """`cfg`'s log pool on the frames where the physics (at the pool's T) and the residual
    transfer have the same most probable class, the linear pool `lin` elsewhere (cl: the
    frames' `classify_frames`)."""
    if cl is None:
        cl = pc.classify_frames(cls, fr, labels, max_temperature=None)
    names = tuple(r.name for r in cls.map.regions)
    logp = pc.frame_probs(cls, fr, labels, cfg, classified=cl)
    linp = pc.frame_probs(cls, fr, labels, lin, classified=cl)
    ph_cfg = replace(lin, weight=1.0, temperature=cfg.pool_temperature)
    phys = pc.frame_probs(cls, fr, labels, ph_cfg, classified=cl)
    top_p = np.argmax(pc._matrix(phys, names), axis=1)
    top_r = np.argmax(pc._matrix(list(fr.residual), names), axis=1)
    out = []
    for i, post in enumerate(fr.posterior):
        used = post is not None and post.used
        out.append(logp[i] if used and top_p[i] == top_r[i] else linp[i])
    return out


def _agree(
    cls: Any, fr: pc.PhysicsFrames, labels: Any, lin: pc.PhysicsConfig, base: Any, wrong0: Any
) -> list[dict[str, Any]]:
    """The agreement-gated pools of a small grid on the calibration-only presses: log loss,
    wrong and right per gate, safe (no more wrong than the linear pool at any gate)."""
    rows = []
    cl = pc.classify_frames(cls, fr, labels, max_temperature=None)
    for a, b_, t, eps in itertools.product(
        (0.5, 1.0), (0.5, 1.0), (1.0, 2.0, 4.0, 16.0), (0.001, 0.05)
    ):
        cfg = replace(
            lin, pool="log", pool_residual=a, pool_physics=b_, pool_temperature=t, pool_floor=eps
        )
        probs = _agree_probs(cls, fr, labels, lin, cfg, cl)
        right, wrong = pc._presses(probs, fr, GATES, cls.map.dispatch.sustain_s)
        safe = all(x <= y for x, y in zip(wrong, wrong0, strict=True))
        loss = pc.log_loss(probs, fr.truth)
        rows.append(
            {
                **pc._pool_key(cfg),
                "log_loss": round(loss, 4),
                "wrong": wrong,
                "right": right,
                "safe": safe,
            }
        )
    rows.sort(key=lambda r: (not r["safe"], -r["right"][2], r["log_loss"]))
    for r in rows[:6]:
        print("  agree-gated:", r)
    return rows


def _check_agree(
    b: Bundle, cls: Any, folder: str, lin: pc.PhysicsConfig, cfgs: list[pc.PhysicsConfig]
) -> dict[str, Any]:
    """The agreement-gated pools replayed on the held-out recordings."""
    conf, pairs, fr, labels = _held_out(b, cls, folder)
    out: dict[str, Any] = {}
    for i, cfg in enumerate(cfgs):
        probs = _agree_probs(cls, fr, labels, lin, cfg)
        rep = check_pairs(conf, pairs, sustain_s=cls.map.dispatch.sustain_s, probs=probs)
        out[f"agree_{i}"] = {
            "config": pc._pool_key(cfg),
            "ece": round(float(rep["ece"]), 4),
            "decisions": rep["decisions"],
        }
        d = rep["decisions"]
        print(
            f"check agree_{i} {pc._pool_key(cfg)}: ECE {out[f'agree_{i}']['ece']}; "
            + "; ".join(f"{g}: {v['right']}/{v['missed']}/{v['wrong']}" for g, v in d.items())
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bundle", required=True)
    ap.add_argument("--calib-only", required=True)
    ap.add_argument("--check", required=True)
    ap.add_argument("--out")
    ap.add_argument(
        "--agree",
        action="store_true",
        help="also score the pools applied only where both members' most probable class "
        "(regions and no region) agree, the linear pool elsewhere (not in the product)",
    )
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
    agree_rows = _agree(cls, fr, labels, lin, base, wrong0) if args.agree else []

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
    if agree_rows:
        chk.update(_check_agree(b, cls, args.check, lin, [cfg_of(r) for r in agree_rows[:2]]))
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
        "agree": agree_rows,
        "seconds": round(time.perf_counter() - t0, 1),
    }
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
