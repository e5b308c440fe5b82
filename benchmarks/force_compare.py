"""Where the force error comes from, and force variants, on a demo's datasets.

    .venv/bin/python benchmarks/force_compare.py /work/runs_s15/fr3 [--cache DIR]
        [--splits configuration,instance,points]

Per split, trains `unitac` as `unitac demo` does (seed 0; bundles kept in --cache) and scores
its force on the held-out contact frames with a known force of at least 1 N (the metric of
`unitac.models.evaluate`, median |f̂ − f| / |f| [%]), broken down by detection, time since the
press started, |f|, point error and region; then variants of the force, each scored the same way:
main (the bundle as trained, refine config as written), head (the force head alone), head x
scale (the head's force times the frame's tared torque over the press torque, projected: the
press's direction with the frame's magnitude), phys@est / phys@true (fixed base: the cone NNLS
force at the surface sample nearest the estimated / the true point, per-frame torque), and
refine with ``force_prior`` 0 (the physics alone at the refiner's point) and `FORCE_PRIOR` (the
physics with the network's force as its prior, `unitac.models.force`; on a floating base with
the refined force on).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def med(rel: Any, sel: Any) -> str:
    """Median of rel[sel] [%] and the count."""
    if not np.any(sel):
        return "– (0)"
    return f"{100 * float(np.median(rel[sel])):.1f} ({int(np.sum(sel))})"


def rel_err(f_hat: Any, f: Any) -> Any:
    """|f̂ − f| / |f| per frame (NaN estimates count as 100 %: no force reported)."""
    fn = np.linalg.norm(f, axis=1)
    e = np.linalg.norm(np.nan_to_num(f_hat) - f, axis=1) / np.maximum(fn, 1e-9)
    return np.where(np.all(np.isfinite(f_hat), axis=1), e, 1.0)


def since_onset(te: Any) -> Any:
    """Time [s] since the first contact frame of each frame's episode (NaN off contact)."""
    out = np.full(len(te), np.nan)
    for ep in np.unique(te.episode[te.contact]):
        rows = np.nonzero((te.episode == ep) & te.contact)[0]
        out[rows] = te.t[rows] - te.t[rows[0]]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--splits", default="configuration,instance,points")
    ap.add_argument("--cache", type=Path, default=None)
    args = ap.parse_args()
    from refine_compare import demo_context, train_cached
    from unitac.models.evaluate import evaluate_bundle, frame_regions
    from unitac.models.splits import make_split

    data, fr, robot, surface, tare, q_rest, ctx = demo_context(args.dir, epochs=30, seed=0)
    for split in args.splits.split(","):
        sp = make_split(fr, split, seed=0)
        te, ta, qr = fr.subset(sp.test), tare[sp.test], q_rest[sp.test]
        b = train_cached("unitac", split, fr.subset(sp.train), ctx, args.cache)
        regions = frame_regions(te, markers=data.markers, robot=robot, surface=surface)
        m, pred = evaluate_bundle(b, te, tare=ta, q_rest=qr)
        variants = force_variants(b, te, ta, qr, pred)
        f = np.asarray(te.f_base)
        fn = np.linalg.norm(f, axis=1)
        ok = te.contact & np.isfinite(fn) & (fn >= 1.0)
        print(f"\n## {data.robot} {split}: metric {m.force_err_median:.1f} % over {m.force_frames}")
        ts = since_onset(te)
        det = pred.p_contact > 0.5
        perr = np.linalg.norm(pred.p_base - te.p_base, axis=1)
        groups: dict[str, Any] = {
            "all": ok,
            "detected": ok & det,
            "not detected": ok & ~det,
            "t<0.1s": ok & (ts < 0.1),
            "0.1-0.2s": ok & (ts >= 0.1) & (ts < 0.2),
            "0.2-0.5s": ok & (ts >= 0.2) & (ts < 0.5),
            "t>=0.5s": ok & (ts >= 0.5),
            "|f|<3N": ok & (fn < 3),
            "3-8N": ok & (fn >= 3) & (fn < 8),
            "8-15N": ok & (fn >= 8) & (fn < 15),
            ">=15N": ok & (fn >= 15),
            "det & perr<3cm": ok & det & (perr < 0.03),
            "det & perr 3-8cm": ok & det & (perr >= 0.03) & (perr < 0.08),
            "det & perr>=8cm": ok & det & (perr >= 0.08),
            "det & t>=0.2s": ok & det & (ts >= 0.2),
        }
        for r in sorted(set(regions[ok].tolist())):
            groups[f"region {r}"] = ok & (regions == r)
        names = list(variants)
        print("| group | " + " | ".join(names) + " |")
        print("|---|" + "---:|" * len(names))
        rels = {k: rel_err(v, f) for k, v in variants.items()}
        for g, sel in groups.items():
            print(f"| {g} | " + " | ".join(med(rels[k], sel) for k in names) + " |", flush=True)


def force_variants(b: Any, te: Any, ta: Any, qr: Any, pred: Any) -> dict[str, Any]:
    """Force estimates (N, 3) [N] of the test frames by each variant."""
    from unitac.models.bundle import Bundle
    from unitac.models.detector import Detector
    from unitac.models.force import FORCE_PRIOR

    out: dict[str, Any] = {"main": pred.force}
    cfg = dict(b.config)
    if "refine" in cfg:
        cfg["refine"] = dict(cfg["refine"], force=False)
    head_b = Bundle(cfg, b.tensors)
    head = head_b.predict(te.q, te.tau, tare=ta, t=te.t, episode=te.episode, q_rest=qr).force
    out["head"] = head
    det = Detector.from_config(b.config, b.tensors)
    assert det is not None
    press, _ = b._press(det, te.tau, ta, te.t, te.episode)
    w = 1.0 / det.sigma
    e_now = (te.tau - ta) * w
    e_press = (press - ta) * w
    s = np.sum(e_now * e_press, axis=1) / np.maximum(np.sum(e_press**2, axis=1), 1e-12)
    out["head x scale"] = head * np.clip(s, 0.0, 3.0)[:, None]
    out["main x scale (head rows)"] = np.where(
        np.isfinite(pred.force) & (np.abs(pred.force - head) > 1e-9).any(axis=1, keepdims=True),
        pred.force,
        out["head x scale"],
    )
    if not b.robot_model().floating_base:
        out.update(physics_variants(b, te, ta, qr, pred, s))
        for rho in (0.0, FORCE_PRIOR):
            cfg_r = dict(b.config, refine=dict(b.config["refine"], force_prior=rho))
            fr_ = Bundle(cfg_r, b.tensors).predict(
                te.q, te.tau, tare=ta, t=te.t, episode=te.episode, q_rest=qr
            )
            out[f"refine, force_prior {rho}"] = fr_.force
    elif "refine" in cfg:
        for rho in (0.0, FORCE_PRIOR):
            cfg_r = dict(b.config, refine=dict(b.config["refine"], force=True, force_prior=rho))
            fb = Bundle(cfg_r, b.tensors).predict(
                te.q, te.tau, tare=ta, t=te.t, episode=te.episode, q_rest=qr
            )
            out[f"refine, force_prior {rho}"] = fb.force
    return out


def physics_variants(b: Any, te: Any, ta: Any, qr: Any, pred: Any, s: Any) -> dict[str, Any]:
    """Fixed base: the cone NNLS force at the estimated point and at the true point, fitted to
    the per-frame tared external torque, and to the press torque x scale."""
    from unitac.models.refine import bundle_refiner, tared_external_torque

    ref = bundle_refiner(b)
    robot = ref.localizer.robot
    det_rows = np.nonzero(te.contact | (pred.p_contact > 0.5))[0]
    ext = tared_external_torque(robot, te.q, te.tau, ta, qr)
    f_est = np.full((len(te), 3), np.nan)
    f_true = np.full((len(te), 3), np.nan)
    for c in range(0, det_rows.size, 32):
        rows = det_rows[c : c + 32]
        geo = ref.localizer.geometry(te.q[rows])
        k_est = np.argmin(np.sum((geo.p_base - pred.p_base[rows][:, None]) ** 2, axis=2), axis=1)
        pt = np.nan_to_num(te.p_base[rows])
        k_true = np.argmin(np.sum((geo.p_base - pt[:, None]) ** 2, axis=2), axis=1)
        f_est[rows] = ref.force_at(geo, k_est, ext[rows])
        f_true[rows] = ref.force_at(geo, k_true, ext[rows])
    det = pred.p_contact > 0.5
    return {
        "phys@est (det)": np.where(det[:, None], f_est, pred.force),
        "phys@true": f_true,
    }


if __name__ == "__main__":
    main()
