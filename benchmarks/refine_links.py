"""Why does the refiner miss on some links? Network, refiner and exact bound, touch by touch.

    .venv/bin/python benchmarks/refine_links.py runs/demo/fr3 --cache DIR [--split points]
        [--links fr3_link3,fr3_link4] [--epochs 30] [--seed 0] [--refine KEY=VALUE ...]

Trains (or loads from --cache, as `refine_compare.py` names them) our method on the split as
the demo does, then on the held-out contact frames of the chosen links reports:

1. per frame (means over the frames): the network's error, the refiner's gates (SNR of the
   tared press torque vs `min_snr`, the physics' posterior spread vs `max_spread_m`, whether
   the true point lies within `radius_m` of the network's estimate), the refined error, and
   both errors by time into the press;
2. per recording, the exact bound (`DecisionBound` at the recording's mean posture over its
   hold, the frames with |f| >= half the recording's largest): its posterior given the
   recording's own hold-mean tared torque (z_rec) and given the quasi-static model's torque
   of the recorded force at the recorded point, -J_pᵀ f (z_model); the whitened misfit
   |z_rec - z_model| (in the bound's noise units: > ~3 is model error, sim vs the quasi-static
   model), and the error [cm] of the bound's MMSE and MAP with each. A bound on z_rec close to
   the truth with a refined error far from it is estimator error (radius, prior, gates).

``--refine`` overrides `RefineConfig` fields (e.g. ``--refine radius_m=0.3``) for a what-if.
"""

from __future__ import annotations

import argparse
import itertools
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from refine_compare import demo_context, train_cached

BINS_S = (0.0, 0.2, 0.5, 1.0, 1.5, 99.0)


def _since_onset(te: Any) -> Any:
    """Per frame, seconds since the first contact frame of its recording (NaN before)."""
    out = np.full(len(te), np.nan)
    for e in np.unique(te.episode):
        idx = np.flatnonzero(te.episode == e)
        c = idx[te.contact[idx]]
        if c.size:
            out[idx] = te.t[idx] - te.t[c[0]]
    return out


def frame_table(te: Any, rows: Any, p_net: Any, out: Any, cfg: Any, age: Any) -> None:
    """Print the per-frame gates and errors of the refiner on the contact frames `rows`."""
    truth = te.p_base[rows]
    e_net = np.linalg.norm(p_net - truth, axis=1)
    e_ref = np.linalg.norm(out.p_base - truth, axis=1)
    snr_ok = out.snr >= cfg.min_snr
    spread_ok = np.where(np.isfinite(out.spread), out.spread <= cfg.max_spread_m, False)
    inside = e_net <= cfg.radius_m
    print(
        f"frames {rows.size}: network {100 * e_net.mean():.1f} cm, refined "
        f"{100 * e_ref.mean():.1f} cm; refined {100 * out.used.mean():.0f} %; SNR >= "
        f"{cfg.min_snr:g}: {100 * snr_ok.mean():.0f} % (median SNR {np.median(out.snr):.0f}); "
        f"spread <= {100 * cfg.max_spread_m:g} cm: {100 * spread_ok.mean():.0f} % (median "
        f"{100 * np.nanmedian(out.spread):.1f} cm); truth within {100 * cfg.radius_m:g} cm of "
        f"the network: {100 * inside.mean():.0f} %"
    )
    for name, sel in (
        ("refined, truth inside", out.used & inside),
        ("refined, truth outside", out.used & ~inside),
        ("not refined", ~out.used),
    ):
        if np.any(sel):
            print(
                f"  {name}: {100 * sel.mean():.0f} % of frames, network "
                f"{100 * e_net[sel].mean():.1f} cm, refined {100 * e_ref[sel].mean():.1f} cm"
            )
    print("  | since onset [s] | frames | network [cm] | refined [cm] | refined [%] | SNR |")
    print("  |---|---:|---:|---:|---:|---:|")
    for lo, hi in itertools.pairwise(BINS_S):
        sel = (age >= lo) & (age < hi)
        if np.any(sel):
            print(
                f"  | {lo:g}-{hi:g} | {sel.sum()} | {100 * e_net[sel].mean():.1f} | "
                f"{100 * e_ref[sel].mean():.1f} | {100 * out.used[sel].mean():.0f} | "
                f"{np.median(out.snr[sel]):.0f} |"
            )


def bound_table(te: Any, robot: Any, ta: Any, qr: Any, links: list[str], samples: int) -> None:
    """Print, per recording on `links`, the exact bound on its own torques and the model's."""
    from unitac.behaviors.regions import builtin_region_map
    from unitac.models.identifiability import BoundOptions, DecisionBound
    from unitac.models.refine import tared_external_torque
    from unitac.sources.sim.sensors import SensorModel

    cls = builtin_region_map(robot.name).bind(robot)
    sensor = SensorModel.for_profile(robot.profile)
    print(
        "| episode | link | |f| [N] | frames | misfit | bound z_rec MMSE / MAP [cm] |"
        " bound z_model MMSE / MAP [cm] |"
    )
    print("|---|---|---:|---:|---:|---|---|")
    acc: list[list[float]] = []
    for e in np.unique(te.episode[np.isin(te.link, links) & te.contact]):
        idx = np.flatnonzero((te.episode == e) & te.contact)
        fn = np.linalg.norm(te.f_base[idx], axis=1)
        hold = idx[fn >= 0.5 * np.nanmax(fn)]
        q = te.q[hold].mean(axis=0)
        ext = tared_external_torque(robot, te.q[hold], te.tau[hold], ta[hold], qr[hold])
        z_rec = ext.mean(axis=0)
        link = str(te.link[hold[0]])
        z_mod = np.zeros(robot.n)
        for i in hold:  # -J_pᵀ f at the recorded point, each hold frame's posture
            r, o = robot.link_pose(link, te.q[i])
            p_link = r.T @ (te.p_base[i] - o)
            z_mod += -robot.point_jacobian(link, p_link, te.q[i]).T @ te.f_base[i]
        z_mod /= hold.size
        db = DecisionBound(
            cls,
            q,
            sensor=sensor,
            rate_hz=float(robot.profile.rate_hz),
            n_frames=hold.size,
            tau_rest=ta[hold[0]],
            options=BoundOptions(samples=samples, seed=0),
        )
        truth = te.p_base[hold].mean(axis=0)
        misfit = float(np.linalg.norm(db._white @ (z_rec - z_mod)))
        errs: list[float] = []
        for z in (z_rec, z_mod):
            post = db.posterior(z[None])[0]
            errs.append(100 * float(np.linalg.norm(post @ db.p_base - truth)))
            errs.append(100 * float(np.linalg.norm(db.p_base[int(np.argmax(post))] - truth)))
        acc.append([misfit, *errs])
        print(
            f"| {e} | {link} | {np.nanmax(fn):.1f} | {hold.size} | {misfit:.1f} | "
            f"{errs[0]:.1f} / {errs[1]:.1f} | {errs[2]:.1f} / {errs[3]:.1f} |",
            flush=True,
        )
    a = np.array(acc)
    print(
        f"| mean | | | | {np.median(a[:, 0]):.1f} (median) | {a[:, 1].mean():.1f} / "
        f"{a[:, 2].mean():.1f} | {a[:, 3].mean():.1f} / {a[:, 4].mean():.1f} |"
    )


def _mmse_table(te: Any, rows: Any, out: Any, temperature: float) -> None:
    """What-if: the posterior mean in the disc instead of its least-cost candidate."""
    truth = te.p_base[rows]
    p_mean, p_snap = out.p_base.copy(), out.p_base.copy()
    for i, po in enumerate(out.posterior):
        if po is None or not po.used:
            continue
        w = po.weights(temperature)
        p_mean[i] = w @ po.p_base
        p_snap[i] = po.p_base[int(np.argmin(np.sum((po.p_base - p_mean[i]) ** 2, axis=1)))]
    for name, p in (("MAP", out.p_base), ("MMSE", p_mean), ("MMSE snapped", p_snap)):
        e = np.linalg.norm(p - truth, axis=1)
        print(f"  {name} (T {temperature:g}): {100 * e.mean():.2f} cm")


def _phys_min(po: Any, p_net: Any, prior_m: float) -> float:
    if po is None:
        return float("inf")
    d2 = np.sum((po.p_base - p_net) ** 2, axis=1)
    return float(np.min(po.cost - d2 / prior_m**2))


def _wide_table(te: Any, rows: Any, p_net: Any, out: Any, out2: Any, cfg: Any) -> None:
    """What-if: the wide disc's answer where its physics fits much better than the disc's."""
    truth = te.p_base[rows]
    gain = np.array(
        [
            _phys_min(a, p_net[i], cfg.prior_m) - _phys_min(b, p_net[i], cfg.prior_m)
            for i, (a, b) in enumerate(zip(out.posterior, out2.posterior, strict=True))
        ]
    )
    gain = np.where(np.isfinite(gain), gain, 0.0)
    for thr in (2.0, 4.0, 9.0, 16.0, 25.0):
        use = (gain > thr) & out2.used
        p = np.where(use[:, None], out2.p_base, out.p_base)
        e = np.linalg.norm(p - truth, axis=1)
        print(
            f"  wide where the fit gains > {thr:g}: {100 * use.mean():.0f} % of frames, "
            f"{100 * e.mean():.2f} cm"
        )


def _value(text: str) -> Any:
    """A `RefineConfig` override's value: a number where it reads as one, else the text."""
    try:
        return float(text)
    except ValueError:
        return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--split", default="points")
    ap.add_argument("--links", default="fr3_link3,fr3_link4")
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--samples", type=int, default=3000, help="the bound's surface samples")
    ap.add_argument("--no-bound", action="store_true")
    ap.add_argument("--temperature", type=float, default=1.0)
    ap.add_argument("--wide", type=float, default=0.0, help="what-if: a wider disc [m]")
    ap.add_argument("--sigma-scale", type=float, default=1.0, help="what-if: σ times this")
    ap.add_argument("--refine", nargs="*", default=[], help="RefineConfig KEY=VALUE overrides")
    args = ap.parse_args()
    from unitac.models.bundle import Bundle
    from unitac.models.detector import Detector
    from unitac.models.refine import bundle_refiner, tared_external_torque
    from unitac.models.splits import make_split

    _, fr, robot, _, tare, q_rest, ctx = demo_context(args.dir, epochs=args.epochs, seed=args.seed)
    sp = make_split(fr, args.split, seed=0)
    te, ta, qr = fr.subset(sp.test), tare[sp.test], q_rest[sp.test]
    name = "points" if args.split == "instance" else args.split  # the same training frames
    ours = train_cached("unitac", name, fr.subset(sp.train), ctx, args.cache)
    net = Bundle({k: v for k, v in ours.config.items() if k != "refine"}, dict(ours.tensors))
    pred = net.predict(te.q, te.tau, tare=ta, t=te.t, episode=te.episode, q_rest=qr)
    det = Detector.from_config(ours.config, ours.tensors)
    if det is None:
        raise SystemExit("the bundle has no tare-norm detector")
    press, _ = ours._press(det, te.tau, ta, te.t, te.episode)
    ref = bundle_refiner(ours)
    over = {k: _value(v) for k, v in (kv.split("=") for kv in args.refine)}
    ref.config = replace(ref.config, **over)
    ref.config = replace(ref.config, sigma_scale=ref.config.sigma_scale * args.sigma_scale)
    ref.weights = ref.weights / args.sigma_scale
    links = sorted(set(te.link[te.contact])) if args.links == "all" else args.links.split(",")
    rows = np.flatnonzero(te.contact & (pred.p_contact > 0.5) & np.isin(te.link, links))
    ext = tared_external_torque(robot, te.q[rows], press[rows], ta[rows], qr[rows])
    out = ref.refine(te.q[rows], ext, pred.p_base[rows], posterior=True)
    if args.wide > 0:
        ref2 = replace(ref.config, radius_m=args.wide)
        ref.config, keep = ref2, ref.config
        out2 = ref.refine(te.q[rows], ext, pred.p_base[rows], posterior=True)
        ref.config = keep
        _wide_table(te, rows, pred.p_base[rows], out, out2, keep)
    print(f"{args.split}, links {links}, refine {ref.config}")
    frame_table(te, rows, pred.p_base[rows], out, ref.config, _since_onset(te)[rows])
    _mmse_table(te, rows, out, args.temperature)
    if not args.no_bound:
        bound_table(te, robot, ta, qr, links, args.samples)


if __name__ == "__main__":
    main()
