"""Spot's estimate over the press: L2 of the network and of the refined estimate against the
time since the touch's onset, on a demo's datasets (issue 11, session 17 H3).

    .venv/bin/python benchmarks/press_timecourse.py runs/demo/spot_arm \
        [--splits configuration,instance,points,whole] [--cache /tmp/press_tc]

Per split, trains `unitac` exactly as `unitac demo` does (seed 0, the demo's surface sample,
the network alone; bundles kept in --cache) and wires the floating refinement `unitac train`
writes (`fit_floating`, the default kind, or each of --kinds), then scores both through
`Bundle.predict` (causal per recording, as live) on the held-out frames, binned by the time
since the touch's true onset (the first contact frame of its recording) [s]: the frames, the
share detected (p > 0.5), the mean true |f| [N], the mean L2 [cm] of the network and of the
refined estimate on the contact frames (as `evaluate.score`) and on the detected ones, and the
share of the detected frames the refiner moved. ``whole`` is
the tuning split (train on instance 0 and the extra markers, test on its calibration touches).
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path
from typing import Any

import numpy as np

from refine_compare import demo_context, train_cached
from refine_floating_compare import _with_refine, split_sets

#: the bins of the time since the onset [s]
EDGES = (0.0, 0.2, 0.5, 1.0, 1.5, np.inf)


def onset_time(t: Any, episode: Any, contact: Any) -> Any:
    """Time since the first contact frame of each frame's recording, (N,) [s] (NaN: no
    contact in the recording yet or at all)."""
    out = np.full(t.shape[0], np.nan)
    for e in np.unique(episode):
        rows = np.nonzero(episode == e)[0]
        c = rows[contact[rows]]
        if c.size:
            out[rows] = t[rows] - t[c[0]]
    return out


def table(
    name: str, te: Any, preds: dict[str, Any], dt: Any, p_net: Any, edges: tuple[float, ...]
) -> list[str]:
    """Rows of the time course of `preds` (name -> Prediction) on the contact frames of `te`."""
    c = te.contact
    f_true = np.linalg.norm(np.asarray(te.f_base, dtype=np.float64), axis=1)
    lines = []
    for lo, hi in itertools.pairwise(edges):
        b = c & (dt >= lo - 1e-9) & (dt < hi - 1e-9)
        det = b & (p_net > 0.5)
        cells = [
            f"{name}",
            f"{lo:g}-{hi:g}",
            f"{int(b.sum())}",
            f"{100 * det.sum() / max(1, b.sum()):.0f}",
            f"{np.nanmean(f_true[b]):.1f}" if b.any() else "-",
        ]
        base = None
        for pr in preds.values():
            err = 100 * np.linalg.norm(pr.p_base - te.p_base, axis=1)
            cells.append(f"{err[b].mean():.2f}" if b.any() else "-")
            cells.append(f"{err[det].mean():.2f}" if det.any() else "-")
            if base is None:
                base = pr.p_base
            else:
                moved = np.any(np.abs(pr.p_base[det] - base[det]) > 1e-9, axis=1)
                cells.append(f"{100 * moved.mean():.0f}" if det.any() else "-")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _sub(cache: Path | None, settle: float, seed: int = 0) -> Path | None:
    name = f"settle{settle:g}" + (f"_seed{seed}" if seed else "")
    return cache / name if cache is not None else None


def wrench_course(
    robot: Any, bundle: Any, tr: Any, tare: Any, q_rest: Any, *, sample: int = 4000
) -> list[str]:
    """The legs' wrench (`refine_floating` kind ``wrench``, first order) of the frame's and of
    the press's tared torque against the model's of the true force, per bin of the time since
    the onset, on up to `sample` contact frames of the training frames `tr` with |f| >= 3 N:
    the slope of measured on true (least squares through 0) of fx fy fz mx my mz and the RMS
    error per newton (mz [m]: the feet's torsional friction carries the yaw moment early)."""
    from unitac.models.detector import Detector
    from unitac.models.model_based import CandidateSet
    from unitac.models.refine_floating import FloatingRefiner, touch_pairs

    det = Detector.from_config(bundle.config, bundle.tensors)
    assert det is not None
    press, _ = bundle._press(det, tr.tau, tare, tr.t, tr.episode)
    from unitac.models.leg_wrench import find_feet

    pts = robot.sample_surface(8, rng=np.random.default_rng(0))
    legs = {j for leg in find_feet(robot).joints for j in leg}
    nz = 6 + robot.n - len(legs)
    ref = FloatingRefiner(robot, CandidateSet.from_points(pts), kind="wrench", scale=np.ones(nz))
    dt = onset_time(tr.t, np.asarray(tr.episode), tr.contact)
    fm = np.linalg.norm(np.asarray(tr.f_base, dtype=np.float64), axis=1)
    ok = np.nonzero(tr.contact & np.isfinite(fm) & (fm >= 3.0))[0]
    sel = np.sort(np.random.default_rng(0).choice(ok, size=min(sample, ok.size), replace=False))
    sub = tr.subset(sel)
    lines = [
        "| torque | since onset [s] | frames | slope fx fy fz mx my mz | error/N (same) |",
        "|---|---|---:|---|---|",
    ]
    for name, tau in (("frame", sub.tau), ("press", press[sel])):
        z, zt, f = touch_pairs(ref, sub, tare[sel], q_rest[sel], tau=tau, max_frames=sel.size)
        for lo, hi in itertools.pairwise(EDGES):
            b = (dt[sel] >= lo - 1e-9) & (dt[sel] < hi - 1e-9)
            if b.sum() < 20:
                continue
            slope = [float(z[b, k] @ zt[b, k] / (zt[b, k] @ zt[b, k])) for k in range(6)]
            err = np.sqrt(np.mean((z[b, :6] - zt[b, :6]) ** 2 / f[b, None] ** 2, axis=0))
            lines.append(
                f"| {name} | {lo:g}-{hi:g} | {int(b.sum())} | "
                + " ".join(f"{v:.2f}" for v in slope)
                + " | "
                + " ".join(f"{v:.3f}" for v in err)
                + " |"
            )
    return lines


def _press_torque(bundle: Any, te: Any, tare: Any, *, settle_s: float) -> Any:
    """The press torques (N, n) [Nm] of `bundle`'s press spec with another settle_s [s]."""
    from dataclasses import replace

    from unitac.models.detector import Detector
    from unitac.runtime.press import PressSpec, press_batch

    det = Detector.from_config(bundle.config, bundle.tensors)
    assert det is not None
    spec = replace(PressSpec.from_json(bundle.config["press"]), settle_s=settle_s)
    teff, _ = press_batch(
        te.tau,
        tare,
        te.t,
        sigma=det.sigma,
        threshold=det.threshold,
        spec=spec,
        episode=te.episode,
        proj=det.proj,
    )
    return teff


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--splits", default="configuration,instance,points,whole")
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0, help="the training seed (the demo's: 0)")
    ap.add_argument("--kinds", default="", help="refiner kinds (default: fit_floating's)")
    ap.add_argument(
        "--settle",
        default="0",
        help="press_settle_s values [s] to train with (0: the plain press mean, the default)",
    )
    ap.add_argument(
        "--refine-settle",
        default="",
        help="settle_s values [s] of the refiner's press torque only (the network's unchanged)",
    )
    ap.add_argument("--summary", action="store_true", help="only the all-frames L2 per split")
    ap.add_argument(
        "--wrench",
        action="store_true",
        help="also the legs' wrench against the true one per bin, on the training frames",
    )
    args = ap.parse_args()
    from dataclasses import replace

    from unitac.models.evaluate import evaluate_bundle
    from unitac.models.model_based import CandidateSet
    from unitac.models.refine import refine_prediction
    from unitac.models.refine_floating import DEFAULT_KIND

    data, fr, robot, surface, tare, q_rest, ctx = demo_context(
        args.dir, epochs=args.epochs, seed=args.seed, refine=False
    )
    cand = CandidateSet.from_points(surface)
    opts0 = ctx["opts"]
    kinds = args.kinds.split(",") if args.kinds else [DEFAULT_KIND]
    for split in args.splits.split(","):
        ss = split_sets(args.dir, split, fr, tare, q_rest, data.markers)
        tr, te, ta, qr, ctx["markers"] = ss.tr, ss.te, ss.tare_te, ss.q_rest_te, ss.markers
        dt = onset_time(te.t, np.asarray(te.episode), te.contact)
        if args.wrench:
            ours = train_cached("unitac", split, tr, ctx, _sub(args.cache, 0.0, args.seed))
            for line in wrench_course(robot, ours, tr, ss.tare_tr, ss.q_rest_tr):
                print(line, flush=True)
        for settle in (float(v) for v in args.settle.split(",")):
            ctx["opts"] = replace(opts0, press_settle_s=settle)
            cache = _sub(args.cache, settle, args.seed)
            ours = train_cached("unitac", split, tr, ctx, cache)
            _, pred = evaluate_bundle(ours, te, tare=ta, q_rest=qr)
            preds = {"net": pred}
            for kind in kinds:
                wired = _with_refine(ours, robot, tr, cand, kind)
                _, preds[kind] = evaluate_bundle(wired, te, tare=ta, q_rest=qr)
                for rs in (float(v) for v in args.refine_settle.split(",") if v):
                    tau_w = _press_torque(wired, te, ta, settle_s=rs)
                    preds[f"{kind}, its press settle {rs:g} s"] = refine_prediction(
                        wired, te.q, tau_w, pred, tare=ta, q_rest=qr, tau_frame=te.tau
                    )
            name = split if settle == 0 else f"{split}, settle {settle:g} s"
            if not args.summary:
                keys = list(preds)
                head = "| split | since onset [s] | frames | detected [%] | mean abs f [N] |"
                head += f" {keys[0]} | detected |"
                head += "".join(f" {k} | detected | moved [%] |" for k in keys[1:])
                print(head)
                print("|" + "---|" * (head.count("|") - 1))
                for line in table(name, te, preds, dt, pred.p_contact, EDGES):
                    print(line, flush=True)
            late = te.contact & (dt >= 0.2 - 1e-9)
            for key, pr in preds.items():
                err = 100 * np.linalg.norm(pr.p_base - te.p_base, axis=1)
                rec = 100 * np.mean(pr.p_contact[te.contact] > 0.5)
                print(
                    f"  {name} / {key}: L2 {err[te.contact].mean():.2f} cm, late (0.2 s or"
                    f" more) {err[late].mean():.2f} cm, recall {rec:.1f} %",
                    flush=True,
                )


if __name__ == "__main__":
    main()
