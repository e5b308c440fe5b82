"""Fit and check the physics region confidence (`unitac.behaviors.physics_confidence`) of a
bundle that refines, on held-out recordings only.

    .venv/bin/python benchmarks/physics_confidence.py BUNDLE --fit CALIB_DATA... \
        --check CHECK_DATA... [--out report.json] [--write BUNDLE_OUT]

--fit: recordings to fit the temperature and weight on (the demo's calibration-only touches,
``data_instance0_calib``: every recording kept); --check: other held-out recordings (another
robot instance) for the reliability table and the dispatcher replayed on each press, for the
residual transfer alone and with the physics. --write: save the bundle with the fitted
``physics_confidence`` section.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from unitac.behaviors.confidence import (
    RegionConfidence,
    _per_press,
    press_decisions,
    reliability,
    true_regions,
)
from unitac.behaviors.physics_confidence import (
    CONFIG_KEY,
    PhysicsConfig,
    PhysicsFrames,
    candidate_labels,
    fit_bundle,
    frame_probs,
)
from unitac.behaviors.regions import builtin_region_map
from unitac.models.bundle import Bundle
from unitac.models.frames import load_training_data
from unitac.runtime.confidence import Calibration, HeldOutPairs, stream_pairs


def configuration_parity(frames: Any, pairs: HeldOutPairs) -> np.ndarray:
    """Per pair, the parity of its recording's configuration (the cross-fit's folds)."""
    conf_of = {int(e): int(c) for e, c in zip(frames.episode, frames.configuration, strict=True)}
    return np.array([conf_of[int(e)] % 2 for e in pairs.episode], dtype=np.int64)


def frames_of(conf: RegionConfidence, pairs: HeldOutPairs) -> PhysicsFrames:
    assert pairs.posterior is not None
    res = [conf.region_probs(p, q) for p, q in zip(pairs.p_est, pairs.q, strict=True)]
    truth = true_regions(conf, pairs.p_true, pairs.q, pairs.label)
    return PhysicsFrames(pairs.posterior, pairs.p_est, pairs.q, res, truth, pairs.episode)


def report(probs: list[Any], fr: PhysicsFrames, pairs: HeldOutPairs, sustain: float) -> Any:
    six = _per_press(pairs.episode, 6)
    rep: dict[str, Any] = reliability([probs[i] for i in six], [fr.truth[i] for i in six])
    rep["decisions"] = press_decisions(
        probs, list(fr.truth), pairs.episode, pairs.age, sustain_s=sustain
    )
    return rep


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("bundle")
    ap.add_argument("--fit", nargs="+", required=True)
    ap.add_argument("--check", nargs="+", required=True)
    ap.add_argument("--out")
    ap.add_argument("--write")
    a = ap.parse_args()
    b = Bundle.load(a.bundle)
    robot = b.robot_model()
    rmap = builtin_region_map(robot.name)
    cls = rmap.bind(robot)
    cal = Calibration.from_bundle(b)
    assert cal is not None
    conf = RegionConfidence(cls, cal)
    labels = candidate_labels(b)
    t0 = time.perf_counter()
    fit_frames = load_training_data(a.fit).frames
    fit_pairs = stream_pairs(b, fit_frames, posterior=True)
    print(f"fit frames {fit_pairs.p_est.shape[0]} ({time.perf_counter() - t0:.0f} s)", flush=True)
    fold = configuration_parity(fit_frames, fit_pairs)
    cfg, fit_rep = fit_bundle(b, cls, fit_pairs, fold)
    print(f"fitted {cfg} {fit_rep['log_loss']} used {fit_rep['used']}", flush=True)
    for row in fit_rep["grid"]:
        print(f"  T {row[0]:6.2f}  w {row[1]:.2f}  loss {row[2]:.4f}  wrong {row[3]}")
    chk = stream_pairs(
        b, load_training_data(a.check).frames, per_recording=1_000_000, posterior=True
    )
    chk_fr = frames_of(conf, chk)
    sus = rmap.dispatch.sustain_s
    out: dict[str, Any] = {
        "bundle": a.bundle,
        "fit": a.fit,
        "check": a.check,
        "config": cfg.to_json(),
        "fit_report": fit_rep,
    }
    out["residual"] = report(list(chk_fr.residual), chk_fr, chk, sus)
    out["physics"] = report(frame_probs(cls, chk_fr, labels, cfg), chk_fr, chk, sus)
    for w in (0.5, 1.0):
        c2 = PhysicsConfig(temperature=cfg.temperature, weight=w)
        out[f"physics_w{w}"] = report(frame_probs(cls, chk_fr, labels, c2), chk_fr, chk, sus)
    for k in ("residual", "physics", "physics_w0.5", "physics_w1.0"):
        r = out[k]
        print(k, "ECE", r["ece"], "bins", r["bins"])
        print(
            "   decisions",
            {t: (c["right"], c["missed"], c["wrong"]) for t, c in r["decisions"].items()},
        )
    if a.out:
        Path(a.out).write_text(json.dumps(out, indent=1))
    if a.write:
        b.config[CONFIG_KEY] = {
            **cfg.to_json(),
            "fit": {k: v for k, v in fit_rep.items() if k != "grid"},
        }
        b.save(a.write)


if __name__ == "__main__":
    main()
