"""Would the physics over the whole surface veto `arm` on a lower-leg touch? (issue 11,
session 18, H2 item 3: Spot's one wrong action of the session-17 final seeds was a lower-leg
touch, where no action is expected, decided `arm` at p 0.99.)

    .venv/bin/python benchmarks/leg_veto.py --bundle B --data DIR [--out results.json]

B: a calibrated Spot bundle with a physics confidence; DIR: recordings it did not train on
with touches on the lower legs (the demo's data_instance0_calib: random points of the whole
surface). Streams the lower-leg and the arm recordings (and the rest recordings their tare
needs) through the live sensor with the whole-surface posteriors attached (as `unitac react`
does with ``fallback: whole``), then per decision frame: the region probabilities the
dispatcher gets (the bundle's config, and the linear pool where it records a log pool), the
dispatcher replayed per press (wrong: any region fired on a lower-leg press), and the whole
posterior's mass on `arm` at the veto temperatures 1-16: on lower-leg frames (the veto's
gain) and on true arm frames (its false vetoes).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from typing import Any

import numpy as np

from unitac.behaviors import physics_confidence as pc
from unitac.behaviors.confidence import RegionConfidence, press_decisions, true_regions
from unitac.behaviors.regions import builtin_region_map
from unitac.models.bundle import Bundle
from unitac.models.frames import load_training_data
from unitac.runtime.confidence import Calibration, stream_pairs

TEMPS = (1.0, 2.0, 4.0, 8.0, 16.0)
GATES = (0.8, 0.85, 0.9, 0.95)
#: the veto thresholds whose shares are reported
VETOES = (0.01, 0.05, 0.1, 0.15)


def _subset(frames: Any) -> Any:
    """The lower-leg and arm touches' recordings and every recording without contact."""
    link = np.asarray(frames.link).astype(str)
    touch = np.asarray(frames.contact) > 0
    ep = np.asarray(frames.episode)
    keep_ep = set(ep[touch & (np.char.find(link, "lower_leg") >= 0)]) | set(
        ep[touch & (np.char.find(link, "arm_link") >= 0)]
    )
    rest = set(ep) - set(ep[touch])
    return frames.subset(np.isin(ep, sorted(keep_ep | rest)))


def _share(x: np.ndarray) -> float | None:
    return round(float(x.mean()), 4) if x.size else None


def _q(x: np.ndarray) -> dict[str, float]:
    return {k: round(float(np.quantile(x, v)), 4) for k, v in (("p10", 0.1), ("median", 0.5))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bundle", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out")
    args = ap.parse_args()
    b = Bundle.load(args.bundle)
    robot = b.robot_model()
    cls = builtin_region_map(robot.name).bind(robot)
    cal = Calibration.from_bundle(b)
    assert cal is not None
    conf = RegionConfidence(cls, cal)
    frames = _subset(load_training_data([args.data]).frames)
    pairs = stream_pairs(b, frames, per_recording=1_000_000, posterior=True, whole=True)
    assert pairs.posterior is not None
    truth = true_regions(conf, pairs.p_true, pairs.q, pairs.label)
    ep_link = {
        int(e): str(lk)
        for e, lk, c in zip(frames.episode, frames.link, frames.contact, strict=True)
        if c > 0
    }
    leg = np.array(["lower_leg" in ep_link.get(int(e), "") for e in pairs.episode])
    arm = np.array([t == "arm" for t in truth])
    cfg = pc.PhysicsConfig.from_json(b.config[pc.CONFIG_KEY])
    cfgs = {"bundle": cfg}
    if cfg.pool == "log":
        cfgs["linear"] = replace(cfg, pool="linear")
    labels = pc.candidate_labels(b)
    out: dict[str, Any] = {
        "frames": len(truth),
        "leg_frames": int(leg.sum()),
        "arm_frames": int(arm.sum()),
    }
    out["leg_presses"] = int(np.unique(pairs.episode[leg]).size)
    whole_arm = {t: np.zeros(len(truth)) for t in TEMPS}
    for i, post in enumerate(pairs.posterior):
        w = pc.whole_of(post)
        if w is None or not (leg[i] or arm[i]):
            continue
        for t in TEMPS:
            whole_arm[t][i] = pc.physics_probs(cls, w, pairs.q[i], labels, temperature=t).get(
                "arm", 0.0
            )
    has_whole = np.array([pc.whole_of(p) is not None for p in pairs.posterior])
    for name, c in cfgs.items():
        pcf = pc.PhysicsConfidence(cls, conf, labels=labels, source=lambda p: None, config=c)
        probs = [
            dict(pcf.probs_of(post, p, q))
            for post, p, q in zip(pairs.posterior, pairs.p_est, pairs.q, strict=True)
        ]
        sel = np.flatnonzero(leg)
        dec = press_decisions(
            [probs[i] for i in sel],
            [truth[i] for i in sel],
            pairs.episode[sel],
            pairs.age[sel],
            thresholds=GATES,
        )
        parm = np.array([probs[i].get("arm", 0.0) for i in range(len(probs))])
        sure = leg & (parm >= 0.9) & has_whole
        row: dict[str, Any] = {"leg_presses_wrong": {g: v["wrong"] for g, v in dec.items()}}
        row["leg_frames_arm_ge_0.9"] = int((leg & (parm >= 0.9)).sum())
        row["leg_presses_arm_ge_0.9"] = int(np.unique(pairs.episode[leg & (parm >= 0.9)]).size)
        row["whole_arm_on_those"] = (
            {str(t): _q(whole_arm[t][sure]) for t in TEMPS} if sure.any() else None
        )
        row["vetoed_at_0.01"] = {str(t): int((whole_arm[t][sure] < 0.01).sum()) for t in TEMPS}
        # the lower-leg frames the pool gives `arm` most: that p and the whole posterior's arm
        top = sel[np.argsort(-parm[sel])[:8]]
        row["leg_top_arm"] = [
            {
                "p_arm": round(float(parm[i]), 3),
                **{str(t): round(float(whole_arm[t][i]), 4) for t in TEMPS},
            }
            for i in top
        ]
        out[name] = row
    ok = arm & has_whole
    out["arm_whole_arm"] = {str(t): _q(whole_arm[t][ok]) for t in TEMPS} if ok.any() else None
    out["arm_false_veto_0.01"] = (
        {str(t): round(float((whole_arm[t][ok] < 0.01).mean()), 4) for t in TEMPS}
        if ok.any()
        else None
    )
    okl = leg & has_whole
    for v in VETOES:  # the share of lower-leg / true arm frames whose `arm` a veto at v removes
        out[f"leg_veto_{v:g}"] = {str(t): _share(whole_arm[t][okl] < v) for t in TEMPS}
        out[f"arm_false_veto_{v:g}"] = {str(t): _share(whole_arm[t][ok] < v) for t in TEMPS}
    out["leg_veto_0.01"] = (
        {str(t): round(float((whole_arm[t][okl] < 0.01).mean()), 4) for t in TEMPS}
        if okl.any()
        else None
    )
    out["leg_whole_arm"] = {str(t): _q(whole_arm[t][okl]) for t in TEMPS} if okl.any() else None
    print(json.dumps(out, indent=1))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
