"""The floating refiner with the press's age in its measurement (issue 11, session 17 H3): two
uses of the yaw moment's time course, on a demo's Spot datasets, the network unchanged.

    .venv/bin/python benchmarks/refine_press_age.py runs/demo/spot_arm \
        [--splits whole,configuration] [--cache /tmp/press_tc] \
        [--inflate 5:1.0:3] [--gain 0.35:0.2:5]

The feet's torsional friction carries the yaw moment early in a push and lets it through
within ~1 s (`press_timecourse.py --wrench`: the press mean's mz is 0.1-0.5 of the true one in
the first 0.5 s, ~1 after 1 s). Per split (trained as `press_timecourse.py` trains, cached in
``CACHE/settle0``), the default wired refinement (``wrench``) of the network's estimate, and:

- ``--inflate ROWS:T:K``: z's rows ROWS (``+``-separated indices; 5 = mz) whitened K times
  wider on frames of a press younger than T [s] (the press's frame count from the press
  torques, `press_counts`, at the recording's rate): the early moment trusted less;
- ``--gain TAU:DELTA:ROWS``: those rows divided by the share the friction has let through,
  G = the mean over the press mean's frames of 1 − exp(−(s + DELTA) / TAU), s the frame's time
  since the frame before the press's first (at least 0.25): the early moment corrected.

Prints L2 [cm] over the contact frames (as `evaluate.score`) for each.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from refine_compare import demo_context, train_cached
from refine_floating_compare import _with_refine, split_sets


def share_let_through(counts: Any, t: Any, *, tau: float, delta: float, g_min: float = 0.25) -> Any:
    """G (N,) per frame: the mean over its press mean's frames of 1 − exp(−(s + delta) / tau)
    (1 outside a press); counts (N,) the press's frames (`press_counts`), t (N,) [s]."""
    g = np.ones(counts.shape[0])
    for i in np.nonzero(counts > 0)[0]:
        c = int(counts[i])
        t0 = t[i - c] if i - c >= 0 else t[0]
        s = t[i - c + 1 : i + 1] - t0
        g[i] = max(g_min, float(np.mean(1.0 - np.exp(-(s + delta) / tau))))
    return g


def _scaled(ref: Any, rows: tuple[int, ...], divide: Any) -> Any:
    """`ref` whose measured z rows `rows` are divided by `divide` (B,) (one refine call of B
    frames at one tare)."""
    out = object.__new__(type(ref))
    out.__dict__.update(ref.__dict__)
    base = ref.measure

    def measure(*a: Any, **kw: Any) -> Any:
        z = base(*a, **kw).copy()
        if z.shape[0] == divide.shape[0]:
            z[:, list(rows)] /= divide[:, None]
        return z

    out.measure = measure
    return out


def refined(
    ref: Any, press: Any, te: Any, ta: Any, qr: Any, p_net: Any, rows: Any, **kw: Any
) -> Any:
    """The refined points (N, 3) [m] of the frames `rows` (the network's elsewhere), one
    refine call per tare; kw ``zrows`` and ``divide`` (N,): `_scaled`."""
    p = p_net.copy()
    tares = np.concatenate([qr[rows], ta[rows]], axis=1)
    _, which = np.unique(tares, axis=0, return_inverse=True)
    which = which.reshape(-1)
    for k in np.unique(which):
        rr = rows[which == k]
        r = _scaled(ref, kw["zrows"], kw["divide"][rr]) if "divide" in kw else ref
        out = r.refine(press[rr] - ta[rr], te.q[rr], qr[rr], p_net[rr], tau_rest=ta[rr])
        p[rr] = out.p_base
    return p


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--splits", default="whole,configuration")
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--inflate", default="5:1.0:3", help="ROWS:T:K, comma-separated")
    ap.add_argument("--gain", default="0.35:0.2:5", help="TAU:DELTA:ROWS, comma-separated")
    args = ap.parse_args()
    from unitac.models.detector import Detector
    from unitac.models.evaluate import evaluate_bundle
    from unitac.models.model_based import CandidateSet
    from unitac.models.refine import bundle_refiner
    from unitac.models.refine_floating import press_counts

    data, fr, robot, surface, tare, q_rest, ctx = demo_context(
        args.dir, epochs=30, seed=0, refine=False
    )
    cand = CandidateSet.from_points(surface)
    cache = args.cache / "settle0" if args.cache is not None else None
    for split in args.splits.split(","):
        ss = split_sets(args.dir, split, fr, tare, q_rest, data.markers)
        tr, te, ta, qr, ctx["markers"] = ss.tr, ss.te, ss.tare_te, ss.q_rest_te, ss.markers
        ours = train_cached("unitac", split, tr, ctx, cache)
        _, pred = evaluate_bundle(ours, te, tare=ta, q_rest=qr)
        wired = _with_refine(ours, robot, tr, cand, "wrench")
        det = Detector.from_config(wired.config, wired.tensors)
        assert det is not None
        press, _ = wired._press(det, te.tau, ta, te.t, te.episode)
        ep = np.asarray(te.episode)
        counts = press_counts(press, te.tau, ta, starts=np.r_[True, ep[1:] != ep[:-1]])
        ref = bundle_refiner(wired)
        rows = np.nonzero(pred.p_contact > 0.5)[0]
        c = te.contact
        true = te.p_base[c]

        p0 = refined(ref, press, te, ta, qr, pred.p_base, rows)
        print(
            f"{split}: network {_l2(pred.p_base, c, true):.2f},"
            f" refined (wrench) {_l2(p0, c, true):.2f} cm"
        )
        rate = 1.0 / float(np.median(np.diff(te.t)[np.diff(te.t) > 0]))
        for v in (x for x in args.inflate.split(",") if x):
            zr, t_s, k = v.split(":")
            zrows = tuple(int(r) for r in zr.split("+"))
            wide = ref.with_scale(_widen(ref, zrows, float(k)), 1.0 / ref.noise_weights)
            p2 = refined(wide, press, te, ta, qr, pred.p_base, rows)
            young = (counts / rate < float(t_s))[:, None]
            p = np.where(young, p2, p0)
            print(
                f"  rows {zrows} x{k} before {t_s} s: {_l2(p, c, true):.2f}"
                f" (always: {_l2(p2, c, true):.2f})"
            )
        for v in (x for x in args.gain.split(",") if x):
            tau_s, delta, zr = v.split(":")
            zrows = tuple(int(r) for r in zr.split("+"))
            g = share_let_through(counts, te.t, tau=float(tau_s), delta=float(delta))
            p = refined(ref, press, te, ta, qr, pred.p_base, rows, zrows=zrows, divide=g)
            print(
                f"  rows {zrows} / G(tau {tau_s} s, delta {delta} s): {_l2(p, c, true):.2f}"
                f" (median G {np.median(g[rows]):.2f})",
                flush=True,
            )


def _l2(p: Any, c: Any, true: Any) -> float:
    """Mean L2 [cm] of points p (N, 3) [m] on the contact frames c (N,) against true (C, 3)."""
    return 100.0 * float(np.linalg.norm(p[c] - true, axis=1).mean())


def _widen(ref: Any, rows: tuple[int, ...], k: float) -> Any:
    sc = 1.0 / np.asarray(ref.weights, dtype=np.float64)
    sc[list(rows)] *= k
    return sc


if __name__ == "__main__":
    main()
