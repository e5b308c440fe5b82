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
from refine_floating_compare import _whole, _with_refine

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--splits", default="configuration,instance,points,whole")
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--kinds", default="", help="refiner kinds (default: fit_floating's)")
    ap.add_argument(
        "--settle",
        default="0",
        help="press_settle_s values [s] to train with (0: the plain press mean, the default)",
    )
    ap.add_argument("--summary", action="store_true", help="only the all-frames L2 per split")
    args = ap.parse_args()
    from dataclasses import replace

    from unitac.models.evaluate import evaluate_bundle
    from unitac.models.frames import rest_postures, rest_torques
    from unitac.models.model_based import CandidateSet
    from unitac.models.refine_floating import DEFAULT_KIND
    from unitac.models.splits import make_split

    data, fr, robot, surface, tare, q_rest, ctx = demo_context(
        args.dir, epochs=args.epochs, seed=0, refine=False
    )
    cand = CandidateSet.from_points(surface)
    opts0 = ctx["opts"]
    kinds = args.kinds.split(",") if args.kinds else [DEFAULT_KIND]
    head = "| split | since onset [s] | frames | detected [%] | mean abs f [N] | net | detected |"
    head += "".join(f" {k} | detected | moved [%] |" for k in kinds)
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for split in args.splits.split(","):
        fs, tare_s, q_rest_s = fr, tare, q_rest
        ctx["markers"] = data.markers
        if split == "whole":
            fs, tr_idx, te_idx, ctx["markers"] = _whole(args.dir)
            tare_s, q_rest_s = rest_torques(fs), rest_postures(fs)
        else:
            sp = make_split(fr, split, seed=0)
            tr_idx, te_idx = sp.train, sp.test
        tr, te = fs.subset(tr_idx), fs.subset(te_idx)
        ta, qr = tare_s[te_idx], q_rest_s[te_idx]
        dt = onset_time(te.t, np.asarray(te.episode), te.contact)
        for settle in (float(v) for v in args.settle.split(",")):
            ctx["opts"] = replace(opts0, press_settle_s=settle)
            cache = args.cache / f"settle{settle:g}" if args.cache is not None else None
            ours = train_cached("unitac", split, tr, ctx, cache)
            _, pred = evaluate_bundle(ours, te, tare=ta, q_rest=qr)
            preds = {"net": pred}
            for kind in kinds:
                wired = _with_refine(ours, robot, tr, cand, kind)
                _, preds[kind] = evaluate_bundle(wired, te, tare=ta, q_rest=qr)
            name = split if settle == 0 else f"{split}, settle {settle:g} s"
            if not args.summary:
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
