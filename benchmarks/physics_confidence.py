"""Fit and check the physics region confidence (`unitac.behaviors.physics_confidence`) of a
bundle that refines, on held-out recordings only.

    .venv/bin/python benchmarks/physics_confidence.py BUNDLE --fit CALIB_DATA... \
        --check CHECK_DATA... [--scope radius|whole] [--veto P] [--weights W...] \
        [--temperatures T...] [--vetoes P...] [--out report.json] [--write BUNDLE_OUT]

--fit: recordings to fit the temperature and weight on (the demo's calibration-only touches,
``data_instance0_calib``: every recording kept); --check: other held-out recordings (another
robot instance) for the reliability table and the dispatcher replayed on each press, for the
residual transfer alone and with the physics. --write: save the bundle with the fitted
``physics_confidence`` section. --scope, --veto, --weights, --temperatures: what the fit
tries (`fit_physics`; default the library's); --vetoes: the fitted config with each veto
also checked. Also prints the cost of the physics per decided
frame (ms, the check's first 200 frames: the whole posterior's fit included).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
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
    VETO_TEMPERATURES,
    PhysicsConfig,
    PhysicsFrames,
    candidate_labels,
    classify_frames,
    fit_bundle,
    fit_veto,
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


def ms_per_frame(cls: Any, fr: PhysicsFrames, labels: Any, cfg: PhysicsConfig, n: int) -> float:
    """The physics part of `frame_probs` on the first n frames with a posterior [ms/frame]
    (run before anything else reads them, so that the lazy whole posteriors fit here)."""
    rows = [i for i, p in enumerate(fr.posterior) if p is not None][:n]
    sub = PhysicsFrames(
        [fr.posterior[i] for i in rows],
        fr.p_est[rows],
        fr.q[rows],
        [fr.residual[i] for i in rows],
        [fr.truth[i] for i in rows],
        fr.press[rows],
    )
    t0 = time.perf_counter()
    frame_probs(cls, sub, labels, cfg)
    return 1e3 * (time.perf_counter() - t0) / max(1, len(rows))


def diagnose(
    cls: Any, fr: PhysicsFrames, labels: Any, cfg: PhysicsConfig, cl: Any
) -> dict[str, Any]:
    """Where the check's decision frames of a true region go at the gate 0.9: per region,
    frames; those the whole posterior (T = 1, no network prior) makes sure (>= 0.9) of the
    truth ("decidable"); of these, the ones the config is not sure of, split by why: the
    radius posterior unused (the refiner fell back: spread, no candidate, small torque), used
    but itself < 0.9, or >= 0.9 and the mixture with the residual transfer < 0.9. cl:
    `classify_frames` of the frames (whole posteriors classified up to T >= 1)."""
    c_rad = PhysicsConfig(temperature=cfg.temperature, weight=1.0)
    c_whole = PhysicsConfig(temperature=1.0, weight=1.0, scope="whole")
    got = frame_probs(cls, fr, labels, cfg, classified=cl)
    rad = frame_probs(cls, fr, labels, c_rad, classified=cl)
    who = frame_probs(cls, fr, labels, c_whole, classified=cl)
    out: dict[str, Any] = {}
    for i, t in enumerate(fr.truth):
        if t is None:
            continue
        row = out.setdefault(
            t,
            dict.fromkeys(("frames", "decidable", "sure", "unused", "radius_low", "mixed_low"), 0),
        )
        row["frames"] += 1
        post = fr.posterior[i]
        if who[i].get(t, 0.0) < 0.9 or getattr(post, "whole", None) is None:
            continue
        row["decidable"] += 1
        if got[i].get(t, 0.0) >= 0.9:
            row["sure"] += 1
        elif post is None or not post.used:
            row["unused"] += 1
        elif rad[i].get(t, 0.0) < 0.9:
            row["radius_low"] += 1
        else:
            row["mixed_low"] += 1
    return out


def veto_matrix(fr: PhysicsFrames, cl: Any, cfg: PhysicsConfig) -> dict[str, dict[str, int]]:
    """Per true region ("none": no region), how many of its frames with a whole posterior
    have each map region vetoed (the whole posterior at the veto temperature gives it less
    than the veto): the diagonal is what the veto costs, the rest what it guards against."""
    out: dict[str, dict[str, int]] = {}
    for post, truth, (_, c) in zip(fr.posterior, fr.truth, cl, strict=True):
        whole = getattr(post, "whole", None)
        if whole is None or c is None:
            continue
        w = whole.weights(cfg.veto_temperature)
        sums = np.bincount(c[1][c[1] >= 0], weights=w[c[1] >= 0], minlength=len(c[0]))
        row = out.setdefault(str(truth) if truth is not None else "none", {"frames": 0})
        row["frames"] += 1
        for name, v in zip(c[0], sums, strict=True):
            if v < cfg.veto:
                row[name] = row.get(name, 0) + 1
    return out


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
    ap.add_argument("--scope", default="radius")
    ap.add_argument("--veto", type=float, default=0.0)
    ap.add_argument("--weights", type=float, nargs="+")
    ap.add_argument("--temperatures", type=float, nargs="+")
    ap.add_argument("--vetoes", type=float, nargs="*", default=[])
    a = ap.parse_args()
    opts: dict[str, Any] = {"scope": a.scope, "veto": a.veto}
    if a.weights:
        opts["weights"] = tuple(a.weights)
    if a.temperatures:
        opts["temperatures"] = tuple(a.temperatures)
    whole = a.scope == "whole" or a.veto > 0 or bool(a.vetoes)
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
    fit_pairs = stream_pairs(b, fit_frames, posterior=True, whole=whole)
    print(f"fit frames {fit_pairs.p_est.shape[0]} ({time.perf_counter() - t0:.0f} s)", flush=True)
    fold = configuration_parity(fit_frames, fit_pairs)
    t1 = time.perf_counter()
    cfg, fit_rep = fit_bundle(b, cls, fit_pairs, fold, **opts)
    print(
        f"fitted {cfg} {fit_rep['log_loss']} used {fit_rep['used']} "
        f"({time.perf_counter() - t1:.0f} s)",
        flush=True,
    )
    for row in fit_rep["grid"]:
        print(f"  T {row[0]:6.2f}  w {row[1]:.2f}  loss {row[2]:.4f}  wrong {row[3]}")
    chk = stream_pairs(
        b, load_training_data(a.check).frames, per_recording=1_000_000, posterior=True, whole=whole
    )
    chk_fr = frames_of(conf, chk)
    ms = ms_per_frame(cls, chk_fr, labels, cfg, 200)
    print(f"physics part: {ms:.2f} ms per decided frame", flush=True)
    sus = rmap.dispatch.sustain_s
    out: dict[str, Any] = {
        "bundle": a.bundle,
        "fit": a.fit,
        "check": a.check,
        "config": cfg.to_json(),
        "fit_report": fit_rep,
        "ms_per_frame": round(ms, 3),
    }
    t_whole = max(1.0, cfg.temperature, cfg.veto_temperature) if whole else None
    cl = classify_frames(cls, chk_fr, labels, max_temperature=t_whole)
    out["residual"] = report(list(chk_fr.residual), chk_fr, chk, sus)
    out["physics"] = report(frame_probs(cls, chk_fr, labels, cfg, classified=cl), chk_fr, chk, sus)
    for w in (0.5, 1.0):
        c2 = replace(cfg, weight=w)
        out[f"physics_w{w}"] = report(
            frame_probs(cls, chk_fr, labels, c2, classified=cl), chk_fr, chk, sus
        )
    if whole:
        out["diagnosis"] = diagnose(cls, chk_fr, labels, cfg, cl)
        for region, row in out["diagnosis"].items():
            print("diagnosis", region, row)
        veto = cfg.veto if cfg.veto > 0 else 0.01
        _, out["check_veto_false"] = fit_veto(
            chk_fr, cl, veto=veto, temperatures=[t for t in VETO_TEMPERATURES if t <= t_whole]
        )
        print(f"check: share of true regions vetoed at {veto:g} per T", out["check_veto_false"])
        if cfg.veto > 0:
            out["veto_matrix"] = veto_matrix(chk_fr, cl, cfg)
            for truth, row in out["veto_matrix"].items():
                n = row["frames"]
                print(
                    f"vetoed, true {truth} ({n} frames): own {row.get(truth, 0)},",
                    ", ".join(
                        f"{k} {v}" for k, v in sorted(row.items()) if k not in (truth, "frames")
                    ),
                )
    keys = ["residual", "physics", "physics_w0.5", "physics_w1.0"]
    if cfg.veto > 0:  # the same without the veto
        out["physics_noveto"] = report(
            frame_probs(cls, chk_fr, labels, replace(cfg, veto=0.0), classified=cl),
            chk_fr,
            chk,
            sus,
        )
        keys.append("physics_noveto")
    for v in a.vetoes:
        c3 = replace(cfg, veto=v)
        out[f"physics_veto{v:g}"] = report(
            frame_probs(cls, chk_fr, labels, c3, classified=cl), chk_fr, chk, sus
        )
        keys.append(f"physics_veto{v:g}")
    for k in keys:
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
