"""The legs' wrench of the press so far on a demo's Spot recordings: statics against statics
plus the whole body's rate of momentum from the joints alone (the ``dynamics`` kind's z).

    .venv/bin/python benchmarks/leg_wrench_dynamics_demo.py runs/demo/spot_arm \
        --cache /tmp/refine_floating_cache [--windows 0.15 0.3 0.45 0.6] [--ground 2e4]

On the tuning split's training frames (``whole``: instance 0's marker touches; the network
trained as `refine_floating_compare.py` does, kept in --cache), per contact frame inside a
detected press with a known force of 3 N or more (3,000 drawn, seed 0): the model error per
newton, RMS of (z − z_true) / |f| (noise in), of z = L Δτ_press + B Δq (+ D ā) with

- ``frame q``: Δq the frame's posture change (what the refinement uses today);
- ``press mean q``: Δq the mean over the press's frames (the same frames as the press torque);
- ``press mean q + dynamics (W s)``: and the press's mean acceleration since its onset,
  Δv / max(Δt, W), v from the planted feet's forward kinematics (`press_motion`, window W).

- ``the press's later half``: the mean of τ and q over the press's later half only (the feet's
  torsional friction, which carries the yaw moment early in a push, creeps off within ~1 s).

"late": the frames 0.4 s or more into the detected press.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--windows", type=float, nargs="*", default=[0.15, 0.3, 0.45, 0.6])
    ap.add_argument("--ground", type=float, default=2e4, help="ground stiffness [N/m]")
    ap.add_argument("--frames", type=int, default=3000)
    args = ap.parse_args()
    from refine_compare import demo_context, train_cached
    from refine_floating_compare import _whole
    from unitac.models.detector import Detector
    from unitac.models.frames import rest_postures, rest_torques
    from unitac.models.leg_wrench import StandingStatics, find_feet
    from unitac.models.model_based import CandidateSet
    from unitac.models.refine_floating import FloatingRefiner, press_counts, press_motion

    _, _, robot, _, _, _, ctx = demo_context(args.dir, epochs=30, seed=0, refine=False)
    fs, tr_idx, _, ctx["markers"] = _whole(args.dir)
    tr = fs.subset(tr_idx)
    ta, qr = rest_torques(fs)[tr_idx], rest_postures(fs)[tr_idx]
    ours = train_cached("unitac", "whole", tr, ctx, args.cache)
    det = Detector.from_config(ours.config, ours.tensors)
    if det is None:
        raise SystemExit("the unitac bundle has no tare-norm detector")
    press, _ = ours._press(det, tr.tau, ta, tr.t, tr.episode)
    ep = np.asarray(tr.episode)
    starts = np.r_[True, ep[1:] != ep[:-1]]
    mf = int(ours.config["press"].get("max_frames", 0))
    cnt = press_counts(press, tr.tau, ta, starts=starts, max_frames=mf)
    rate = 1.0 / float(np.median(np.diff(tr.t)))
    print(
        f"{len(tr)} frames at {rate:.0f} Hz: contact {100 * tr.contact.mean():.0f} %, in a "
        f"detected press {100 * (cnt > 0).mean():.0f} %"
    )
    cand = CandidateSet.from_points(robot.sample_surface(50, rng=np.random.default_rng(0)))
    nz = StandingStatics(robot, find_feet(robot)).nz
    ref = FloatingRefiner(
        robot, cand, kind="dynamics", scale=np.ones(nz), ground_stiffness=args.ground
    )
    fmag = np.linalg.norm(tr.f_base, axis=1)
    ok = np.nonzero(tr.contact & np.isfinite(fmag) & (fmag >= 3.0) & (cnt > 0))[0]
    ok = np.sort(np.random.default_rng(0).choice(ok, min(args.frames, ok.size), replace=False))
    zt = np.array(
        [ref.truth(tr.q[i], str(tr.link[i]), tr.p_base[i], tr.f_base[i], qr[i], ta[i]) for i in ok]
    )
    variants: dict[str, tuple[Any, Any]] = {"frame q": (tr.q, None)}
    for w in args.windows:
        qm, acc = press_motion(robot, tr.q, tr.t, cnt, starts=starts, window_s=w)
        variants["press mean q"] = (qm, None)
        variants[f"press mean q + dynamics ({w:.2f} s)"] = (qm, acc)
    # the press's later half only (the feet's torsional friction creeps off within ~1 s):
    # the mean of τ and q over the last ⌈c / 2⌉ frames of the press mean
    half_t, half_q = press.copy(), tr.q.copy()
    for i in ok:
        h = max(1, (int(cnt[i]) + 1) // 2)
        half_t[i] = tr.tau[i - h + 1 : i + 1].mean(axis=0)
        half_q[i] = tr.q[i - h + 1 : i + 1].mean(axis=0)
    late = cnt[ok] >= round(0.4 * rate)
    print(f"{ok.size} frames ({late.sum()} late); model error per newton, RMS (N/N, m)")
    print("| z | frames | fx | fy | fz | mx | my | mz |")
    print("|---|---|" + "---:|" * 6)
    variants["the press's later half (mean τ and q)"] = (half_q, None)
    for name, (qq, mo) in variants.items():
        tt = half_t if name.startswith("the press's later half") else press
        e = np.array(
            [
                ref.measure(
                    tt[i] - ta[i], qq[i] - qr[i], qr[i], ta[i], None if mo is None else mo[i]
                )[0]
                for i in ok
            ]
        )
        e = (e - zt) / fmag[ok, None]
        for sel, lab in ((slice(None), "all"), (late, "late")):
            rms = np.sqrt(np.mean(e[sel, :6] ** 2, axis=0))
            print(f"| {name} | {lab} | " + " | ".join(f"{c:.3f}" for c in rms) + " |")


if __name__ == "__main__":
    main()
