"""What holds a touch's region probability down when its estimate is right (issue 11 item 4).

    .venv/bin/python benchmarks/confidence_decompose.py --bundle B --check DIR \\
        [--calib-only DIR] [--scales 0 0.01 0.02] [--ks 106 53 26]

B: a calibrated bundle that refines, with a physics confidence and per-pair certainties
(`unitac calibrate ... --calib-only ...` of this code). Streams the held-out recordings of
``--check`` (every decided frame, with the refiner's posteriors) and splits each frame's
probability of its true region into its parts: the residual transfer (`RegionConfidence`, the
k neighbours of the estimate on its link), the physics (the refiner's posterior, where it
chose the point) and their mixture (the bundle's T and w). Then, over the frames whose
estimate lies in the true region ("estimate right"):

- the parts: median p and the share >= 0.9 of the mixture, the residual transfer and the
  physics (where used);
- per true region (FR3: green link 2, red link 4, yellow link 7);
- by the press's age (the first 0.1 s after the dispatcher may decide, 0.25 s, and later);
- by the estimate's certainty (`unitac.runtime.confidence.certainty_of`, quartiles), with the
  calibration pairs' own median error in that quartile: whether the errors are
  heteroscedastic;
- by the true point's distance to the region's boundary (nearest surface sample classified
  otherwise, at the frame's posture);
- per k and certainty scale tried: the residual transfer's median p and the dispatcher
  replayed on the presses (right / missed / wrong at 0.8 and 0.9), and the median distance
  (link frame) of the k neighbours from the estimate.

With ``--calib-only`` the same replay on the calibration-only touches, the residual transfer
cross-fitted over the configurations' parity (`crossfit_residual`): every scale tried, the
honest test of wrong actions (whole-surface touches, boundaries included).
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from unitac.behaviors import physics_confidence as pc
from unitac.behaviors.confidence import RegionConfidence, press_decisions, true_regions
from unitac.behaviors.regions import builtin_region_map
from unitac.models.bundle import Bundle
from unitac.models.frames import load_training_data
from unitac.runtime.confidence import Calibration, certainty_of, stream_pairs

GATES = (0.8, 0.9)


def _p(probs: Mapping[str, float] | None, region: str | None) -> float:
    if probs is None:
        return float("nan")
    if region is None:
        return max(0.0, 1.0 - sum(probs.values()))
    return float(probs.get(region, 0.0))


def _stats(v: np.ndarray) -> str:
    v = v[np.isfinite(v)]
    if v.size == 0:
        return "- | -"
    return f"{np.median(v):.3f} | {100 * np.mean(v >= 0.9):.0f} %"


def _mix(
    phys: Sequence[Mapping[str, float] | None], res: Sequence[Mapping[str, float]], w: float
) -> list[Mapping[str, float]]:
    return [r if p is None else pc.mix(p, r, w) for p, r in zip(phys, res, strict=True)]


def _mix_by(
    phys: Sequence[Mapping[str, float] | None],
    res: Sequence[Mapping[str, float]],
    cfg: pc.PhysicsConfig,
    cert: Sequence[float] | np.ndarray,
) -> list[Mapping[str, float]]:
    """The mixture at the physics weight of each frame's certainty (`PhysicsConfig.weight_for`)."""
    return [
        r if p is None else pc.mix(p, r, cfg.weight_for(float(c)))
        for p, r, c in zip(phys, res, cert, strict=True)
    ]


def _decide(probs: Sequence[Mapping[str, float]], truth: list[str | None], pairs: Any) -> str:
    dec = press_decisions(list(probs), truth, pairs.episode, pairs.age, thresholds=GATES)
    return " | ".join(
        f"{d['right']} / {d['missed']} / {d['wrong']}" for d in (dec[f"{g:g}"] for g in GATES)
    )


def _boundary(conf: RegionConfidence, pairs: Any, truth: list[str | None]) -> np.ndarray:
    """Distance [m] of each true point to the nearest surface sample the map classifies
    otherwise than its true region, at its posture (postures alike to 1e-3 rad share one)."""
    out = np.full(len(truth), np.nan)
    keys = np.round(pairs.q, 3)
    _, group = np.unique(keys, axis=0, return_inverse=True)
    names: list[str | None] = []
    for g in np.unique(group):
        rows = np.flatnonzero(group == g)
        q = pairs.q[rows[0]]
        conf._pose(q)
        pts = conf._p_base.copy()
        found = conf.classifier.classify_many(pts, q, [str(x) for x in conf._labels])
        names = [None if r is None else r.name for r in found]
        for i in rows:
            other = np.array([n != truth[i] for n in names])
            if other.any():
                out[i] = float(np.min(np.linalg.norm(pts[other] - pairs.p_true[i], axis=1)))
    return out


def _neighbour_dist(conf: RegionConfidence, p: np.ndarray, q: np.ndarray) -> float:
    """Median distance [m] of the k neighbours' estimates from this one (link frame)."""
    tree = conf._pose(q)
    _, j = tree.query(p, k=1)
    lk = int(conf._link_of[int(j)])
    hit = conf._by_link.get(lk)
    if hit is None:
        return float("nan")
    rot, pos = conf.classifier.model.link_pose(conf._links[lk], q)
    d, _ = hit[0].query(rot.T @ (p - pos), k=min(conf._k, hit[1].shape[0]))
    return float(np.median(d))


def _per_region(probs: Sequence[Mapping[str, float]], truth: list[str | None], pairs: Any) -> None:
    """The dispatcher replayed at 0.9 per true region of the presses: right / missed / wrong."""
    regs = sorted({str(t) for t in truth})
    cells = []
    for reg in regs:
        rows = np.flatnonzero(np.array([str(t) == reg for t in truth]))
        sub = type(pairs)(
            pairs.p_est[rows],
            pairs.p_true[rows],
            pairs.q[rows],
            pairs.episode[rows],
            pairs.label[rows],
            pairs.age[rows],
        )
        line = _decide([probs[i] for i in rows], [truth[i] for i in rows], sub)
        cells.append(f"{reg}: {line.split(' | ')[1]}")
    print("  (first variant, per true region at 0.9, r/m/w: " + "; ".join(cells) + ")")


def check_set(
    args: argparse.Namespace,
    b: Bundle,
    cal: Calibration,
    cls: Any,
    wcfg: pc.PhysicsConfig | None = None,
) -> dict[str, Any]:
    """The decomposition on the --check recordings (see the module doc); wcfg: a physics
    weight by certainty to replay too (fitted on the calibration-only touches)."""
    cfg = pc.PhysicsConfig.from_json(b.config[pc.CONFIG_KEY])
    labels = pc.candidate_labels(b)
    t0 = time.perf_counter()
    pairs = stream_pairs(
        b, load_training_data(args.check).frames, per_recording=1_000_000, posterior=True
    )
    print(f"streamed {pairs.p_est.shape[0]} frames in {time.perf_counter() - t0:.0f} s")
    base = RegionConfidence(cls, replace(cal, certainty_scale=0.0))
    truth = true_regions(base, pairs.p_true, pairs.q, pairs.label)
    est_reg = true_regions(base, pairs.p_est, pairs.q, np.array([""] * len(truth)))
    assert pairs.posterior is not None
    cert = np.array([certainty_of(p) for p in pairs.posterior])
    phys: list[Mapping[str, float] | None] = [
        None
        if post is None or not post.used
        else pc.physics_probs(cls, post, q, labels, temperature=cfg.temperature)
        for post, q in zip(pairs.posterior, pairs.q, strict=True)
    ]
    right = np.array([t is not None and t == e for t, e in zip(truth, est_reg, strict=True)])
    res0 = [base.region_probs(p, q) for p, q in zip(pairs.p_est, pairs.q, strict=True)]
    mix0 = _mix(phys, res0, cfg.weight)
    pm = np.array([_p(x, t) for x, t in zip(mix0, truth, strict=True)])
    pr = np.array([_p(x, t) for x, t in zip(res0, truth, strict=True)])
    pp = np.array([_p(x, t) for x, t in zip(phys, truth, strict=True)])
    n_r = int(right.sum())
    print(
        f"\n{n_r} of {len(truth)} decided frames have the estimate in the true region "
        f"({int(np.unique(pairs.episode[right]).size)} presses); physics used on "
        f"{100 * np.mean([x is not None for x, r in zip(phys, right, strict=True) if r]):.0f} %"
    )
    print("\n| frames (estimate right) | n | mixed: median p / >= 0.9 | residual | physics |")
    print("|---|---:|---|---|---|")
    sel_rows: list[tuple[str, np.ndarray]] = [("all", right)]
    for reg in sorted({t for t in truth if t is not None}):
        sel_rows.append((reg, right & np.array([t == reg for t in truth])))
    age = pairs.age
    sel_rows += [
        ("age 0.25-0.35 s", right & (age < 0.35)),
        ("age 0.35-0.6 s", right & (age >= 0.35) & (age < 0.6)),
        ("age >= 0.6 s", right & (age >= 0.6)),
    ]
    qs = np.quantile(cal.certainty, [0.25, 0.5, 0.75]) if cal.certainty is not None else None
    if qs is not None:
        edges = [-np.inf, *qs, np.inf]
        for lo, hi in itertools.pairwise(edges):
            in_q = (cert >= lo) & (cert < hi)
            cal_q = (cal.certainty >= lo) & (cal.certainty < hi)
            err = 100 * float(np.median(cal.errors_m[cal_q]))
            sel_rows.append(
                (
                    f"certainty [{lo:.2f}, {hi:.2f}) (calibration median error {err:.1f} cm)",
                    right & in_q,
                )
            )
    dist = _boundary(base, pairs, truth)
    for lo, hi in ((0.0, 0.02), (0.02, 0.04), (0.04, 1.0)):
        sel_rows.append(
            (
                f"true point {100 * lo:.0f}-{100 * hi:.0f} cm from the boundary",
                right & (dist >= lo) & (dist < hi),
            )
        )
    for name, sel in sel_rows:
        print(
            f"| {name} | {int(sel.sum())} | {_stats(pm[sel])} | {_stats(pr[sel])} | "
            f"{_stats(pp[sel])} |"
        )
    print(
        "\n| residual transfer | median p (estimate right) | >= 0.9 | neighbour distance "
        "[cm] | presses 0.8 r/m/w | 0.9 r/m/w |"
    )
    print("|---|---:|---:|---:|---|---|")
    out: dict[str, Any] = {"frames": len(truth), "right_frames": n_r, "variants": []}
    if wcfg is not None:
        out["weight_by_certainty"] = _weight_lines(wcfg, phys, res0, cert, truth, pairs, right)
    for k in args.ks:
        for sc in args.scales:
            if sc > 0 and cal.certainty is None:
                continue
            conf = RegionConfidence(cls, replace(cal, k=int(k), certainty_scale=float(sc)))
            res = [
                conf.region_probs(p, q, certainty=c if sc > 0 else None)
                for p, q, c in zip(pairs.p_est, pairs.q, cert, strict=True)
            ]
            v = np.array([_p(x, t) for x, t in zip(res, truth, strict=True)])[right]
            mixed = _mix(phys, res, cfg.weight)
            nd = [
                _neighbour_dist(conf, pairs.p_est[i], pairs.q[i])
                for i in np.flatnonzero(right)[::10]
            ]
            line = _decide(mixed, truth, pairs)
            if k == args.ks[0] and sc == args.scales[0]:
                _per_region(mixed, truth, pairs)
            print(
                f"| k {k}, scale {sc:g} | {np.median(v):.3f} | {100 * np.mean(v >= 0.9):.0f} % | "
                f"{100 * np.nanmedian(nd):.1f} | {line} |"
            )
            out["variants"].append({"k": int(k), "scale": float(sc), "presses": line})
    return out


def _weight_lines(
    wcfg: pc.PhysicsConfig,
    phys: Sequence[Mapping[str, float] | None],
    res: Sequence[Mapping[str, float]],
    cert: np.ndarray,
    truth: list[str | None],
    pairs: Any,
    right: np.ndarray,
) -> dict[str, str]:
    """The fixed weight against the weight by certainty on the --check presses (k and scale
    of the bundle): presses at 0.8 / 0.9 and the mixture's median p (estimate right) per
    quartile of the refined frames' certainty."""
    fixed = replace(wcfg, tight_weight=None)
    used = np.array([p is not None for p in phys])
    qs = np.quantile(cert[used], [0.25, 0.5, 0.75]) if used.any() else np.zeros(3)
    edges = [-np.inf, *qs, np.inf]
    print(
        f"\nphysics weight by certainty (w {wcfg.tight_weight} where log spread <= "
        f"{wcfg.tight_certainty}, else {wcfg.weight:g}); refined frames' certainty quartiles "
        f"{', '.join(f'{x:.2f}' for x in qs)}"
    )
    print(
        "\n| weight | presses 0.8 r/m/w | 0.9 r/m/w | median p (estimate right, refined) per "
        "certainty quartile |"
    )
    print("|---|---|---|---|")
    out = {}
    for name, c in (("fixed", fixed), ("by certainty", wcfg)):
        mixed = _mix_by(phys, res, c, cert)
        pm = np.array([_p(x, t) for x, t in zip(mixed, truth, strict=True)])
        cells = [
            f"{np.median(pm[sel]):.3f}" if sel.any() else "-"
            for lo, hi in itertools.pairwise(edges)
            for sel in [right & used & (cert >= lo) & (cert < hi)]
        ]
        line = _decide(mixed, truth, pairs)
        out[name] = line
        print(f"| {name} | {line} | {' / '.join(cells)} |")
    return out


def calib_set(
    args: argparse.Namespace, b: Bundle, cal: Calibration, cls: Any
) -> pc.PhysicsConfig | None:
    """The dispatcher replayed on the calibration-only presses, cross-fitted, per scale; with
    --weight-by-certainty the physics weight by certainty fitted there (`fit_certainty_weight`,
    the residual transfer cross-fitted at the bundle's k and scale) and returned."""
    cfg = pc.PhysicsConfig.from_json(b.config[pc.CONFIG_KEY])
    labels = pc.candidate_labels(b)
    frames = load_training_data(args.calib_only).frames
    pairs = stream_pairs(b, frames, posterior=True)
    conf_of = {int(e): int(c) for e, c in zip(frames.episode, frames.configuration, strict=True)}
    fold = np.array([conf_of[int(e)] % 2 for e in pairs.episode], dtype=np.int64)
    base = RegionConfidence(cls, cal)
    truth = true_regions(base, pairs.p_true, pairs.q, pairs.label)
    assert pairs.posterior is not None
    phys = [
        None
        if post is None or not post.used
        else pc.physics_probs(cls, post, q, labels, temperature=cfg.temperature)
        for post, q in zip(pairs.posterior, pairs.q, strict=True)
    ]
    print(
        f"\ncalibration-only presses ({int(np.unique(pairs.episode).size)}, "
        f"{int(sum(t is None for t in truth))} frames of no region), cross-fitted:"
    )
    print("\n| k factor | certainty scale | log loss (residual) | presses 0.8 r/m/w | 0.9 r/m/w |")
    print("|---|---|---:|---|---|")
    for kf in args.k_factors:
        for sc in args.scales:
            res = pc.crossfit_residual(
                cls, cal, pairs, fold, certainty_scale=float(sc), k_factor=float(kf)
            )
            line = _decide(_mix(phys, res, cfg.weight), truth, pairs)
            print(f"| {kf:g} | {sc:g} | {pc.log_loss(res, truth):.4f} | {line} |")
    if not args.weight_by_certainty:
        return None
    res = pc.crossfit_residual(cls, cal, pairs, fold)
    frames_w = pc.PhysicsFrames(
        pairs.posterior, pairs.p_est, pairs.q, res, truth, pairs.episode, pairs.age
    )
    wcfg, rep = pc.fit_certainty_weight(cls, frames_w, labels, cfg)
    gates = ", ".join(f"{g:g}" for g in rep["gates"])
    print(f"\nphysics weight by certainty, cross-fitted (wrong / right presses at {gates}):")
    print("\n| step | log loss | wrong | right |")
    print("|---|---:|---|---|")
    fx = rep["fixed"]
    print(f"| fixed w {cfg.weight:g} | {fx['log_loss']:.4f} | {fx['wrong']} | {fx['right']} |")
    for r in rep["steps"]:
        print(
            f"| w {r['weight']:g} where <= {r['cut']:g} | {r['log_loss']:.4f} | {r['wrong']} | "
            f"{r['right']} |"
        )
    print(f"chosen: tight weight {wcfg.tight_weight}, cut {wcfg.tight_certainty:g}")
    if wcfg.tight_weight is None and rep["steps"]:
        # none accepted: still replay the least-loss step on --check, to see what it would do
        top = min(rep["steps"], key=lambda r: r["log_loss"])
        wcfg = replace(cfg, tight_weight=top["weight"], tight_certainty=top["cut"])
        print(f"(replaying the least-loss step on --check: w {top['weight']:g} <= {top['cut']:g})")
    return wcfg


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundle", type=Path, required=True)
    ap.add_argument("--check", nargs="+", required=True)
    ap.add_argument("--calib-only", nargs="+")
    ap.add_argument("--scales", type=float, nargs="+", default=[0.0, 0.01, 0.02])
    ap.add_argument("--ks", type=int, nargs="+", default=[106, 53, 26])
    ap.add_argument("--k-factors", type=float, nargs="+", default=[1.0, 0.5, 0.25])
    ap.add_argument("--no-check", action="store_true", help="only the calibration-only part")
    ap.add_argument(
        "--weight-by-certainty",
        action="store_true",
        help="fit the physics weight by certainty on --calib-only and replay it on --check",
    )
    ap.add_argument(
        "--tight",
        type=float,
        nargs=2,
        metavar=("W", "CUT"),
        help="replay this weight by certainty on --check instead (tight weight, log-spread cut)",
    )
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    b = Bundle.load(args.bundle)
    cal = Calibration.from_bundle(b)
    if cal is None:
        raise SystemExit(f"{args.bundle}: not calibrated")
    robot = b.robot_model()
    cls = builtin_region_map(robot.name).bind(robot)
    print(
        f"bundle {args.bundle}: {cal.p_est.shape[0]} pairs, k {cal.k}, certainty "
        f"{'yes' if cal.certainty is not None else 'no'} (scale {cal.certainty_scale:g})"
    )
    wcfg = calib_set(args, b, cal, cls) if args.calib_only else None
    if args.tight:
        cfg = pc.PhysicsConfig.from_json(b.config[pc.CONFIG_KEY])
        wcfg = replace(cfg, tight_weight=args.tight[0], tight_certainty=args.tight[1])
    out = {} if args.no_check else check_set(args, b, cal, cls, wcfg)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
