"""Learned estimate vs learned + floating-base refinement, on a demo's Spot datasets.

    .venv/bin/python benchmarks/refine_floating_compare.py runs/demo/spot_arm \
        [--cache /tmp/refine_floating_cache] [--grid]

Per split, trains `unitac` (our default) exactly as `unitac demo` does (same options, seed 0,
the demo's surface sample; bundles kept in --cache when given), then scores on the held-out
frames ours alone and ours refined by `unitac.models.refine_floating` (the stance response of
the robot's model, Kp fitted on the split's training frames, whitened by the bundle detector's
rest σ) under several settings. Printed per row: mean / median L2 [cm] over contact frames, L2
on frames 0.2 s or more into the press, the median force error [% of |f|] (the refined force
where the physics chose the point, the network's elsewhere), the share of detected contact
frames refined, and L2 [cm] per region. Two measurement models (`--kinds`): ``wrench`` (the
legs' wrench + the arm's torques; its noise and model error fitted on the training frames)
and ``stance`` (every joint torque through the stance response; Kp fitted on the training
frames, whitened by the bundle detector's rest σ). ``statics`` (session 14: the legs' wrench
with the second-order statics, `leg_wrench.StandingStatics`, its ground stiffness fitted on the
training frames; ``statics-rigid``: the ground rigid) is what `fit_floating` writes; ``wrench``
is session 13's first-order map. Each kind wired as `unitac train` writes it is scored through
`Bundle.predict` too.
"""

from __future__ import annotations

import argparse
import itertools
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from refine_compare import demo_context, row, train_cached

GRID = {
    "radius_m": (0.12, 0.2, 0.3),
    "prior_m": (0.05, 0.1, 0.2),
    "model_error": (0.1, 0.2, 0.4),
    "max_spread_m": (0.1, 1.0),
}


def stance_kp(robot: Any, frames: Any) -> Any:
    """Kp (n,) [Nm/rad] fitted on `frames`' touches (as `floating_augment` does)."""
    from unitac.models.augment import fit_joint_stiffness
    from unitac.models.frames import rest_postures, rest_torques

    tare, q_rest = rest_torques(frames), rest_postures(frames)
    rest = frames.kind == "no_contact"
    q_noise = (frames.q[rest] - q_rest[rest]).std(axis=0)
    c = frames.contact
    return fit_joint_stiffness(frames.q[c] - q_rest[c], frames.tau[c] - tare[c], q_noise=q_noise)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--splits", default="configuration,instance,points")
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--grid", action="store_true", help="also the grid of settings")
    ap.add_argument("--kinds", default="wrench,stance", help="measurement models to compare")
    ap.add_argument(
        "--no-wired", action="store_true", help="skip scoring the wired kinds by Bundle.predict"
    )
    args = ap.parse_args()
    from unitac.models.detector import Detector
    from unitac.models.evaluate import evaluate_bundle, frame_regions
    from unitac.models.model_based import CandidateSet
    from unitac.models.refine import RefineConfig
    from unitac.models.refine_floating import FLOATING_DEFAULT

    # the network alone (refine=False): each kind's refinement is added below
    data, fr, robot, surface, tare, q_rest, ctx = demo_context(
        args.dir, epochs=args.epochs, seed=0, refine=False
    )
    base = FLOATING_DEFAULT
    variants: dict[str, RefineConfig] = {
        "default (floating)": base,
        "the fixed-base defaults": RefineConfig(),
        "no fallback on a flat residual": replace(base, max_spread_m=1.0),
        "model error 0.2": replace(base, model_error=0.2),
        "prior 5 cm": replace(base, prior_m=0.05),
        "radius 20 cm": replace(base, radius_m=0.2),
        "radius 20 cm, the refined force (the first defaults)": replace(
            base, radius_m=0.2, force=True
        ),
    }
    if args.grid:
        for vals in itertools.product(*GRID.values()):
            kw = dict(zip(GRID, vals, strict=True))
            variants[" ".join(f"{k}={v}" for k, v in kw.items())] = replace(base, **kw)
    print(f"{data.robot}: {len(fr)} frames; {len(surface)} surface candidates")
    print("| split / variant | L2 | median | late | force [%] | refined | L2 per region |")
    print("|---|---:|---:|---:|---:|---|---|")
    cand = CandidateSet.from_points(surface)
    kinds = args.kinds.split(",")
    for split in args.splits.split(","):
        ss = split_sets(args.dir, split, fr, tare, q_rest, data.markers)
        tr, te, ta, qr, ctx["markers"] = ss.tr, ss.te, ss.tare_te, ss.q_rest_te, ss.markers
        regions = frame_regions(te, markers=ctx["markers"], robot=robot, surface=surface)
        ours = train_cached("unitac", split, tr, ctx, args.cache)
        m_ours, pred = evaluate_bundle(ours, te, tare=ta, q_rest=qr, regions=regions)
        print(row(f"{split} / ours", m_ours, per_region=True), flush=True)
        det = Detector.from_config(ours.config, ours.tensors)
        if det is None:
            raise SystemExit("the unitac bundle has no tare-norm detector")
        press, _ = ours._press(det, te.tau, ta, te.t, te.episode)
        rows = np.nonzero(pred.p_contact > 0.5)[0]  # refined only while in contact, as live
        press_tr = None
        moving = any(k in MOVING for k in kinds)
        if any(k.endswith("-press") for k in kinds) or moving:  # the training frames' press
            press_tr, _ = ours._press(det, tr.tau, ss.tare_tr, tr.t, tr.episode)
        mo_tr = mo_te = None
        if moving:  # the press's mean posture and mean acceleration since the onset
            mf = int(ours.config["press"].get("max_frames", 0))
            t0 = time.perf_counter()
            mo_tr = _press_motion(robot, tr, press_tr, ss.tare_tr, mf)
            mo_te = _press_motion(robot, te, press, ta, mf)
            print(f"  press motion: {time.perf_counter() - t0:.0f} s", flush=True)
        for kind in kinds:
            t0 = time.perf_counter()
            ref = _refiner(
                kind,
                robot,
                cand,
                det.sigma,
                tr,
                ss.tare_tr,
                ss.q_rest_tr,
                press_tr,
                mo_tr,
            )
            q_in = te.q[rows]
            motion = late = None
            if kind in MOVING:
                assert mo_te is not None
                q_in = mo_te[0][rows]
                motion = mo_te[1][rows] if kind == "dynamics" else None
                if kind == "statics-late":
                    late = (mo_te[2][rows] - ta[rows], mo_te[3][rows])
            if kind.endswith("-kp"):  # the posture change of the press torque: −Kp⁻¹ Δτ
                q_in = qr[rows] - (press[rows] - ta[rows]) / stance_kp(robot, tr)
            fit_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            outs = _refine_all(
                ref,
                press[rows] - ta[rows],
                te.tau[rows] - ta[rows],
                q_in,
                qr[rows],
                ta[rows],
                pred.p_base[rows],
                variants,
                motion=motion,
                late=late,
            )
            dt = time.perf_counter() - t0
            for cname, (p_r, f_r, used) in outs.items():
                m = _score(pred, rows, p_r, f_r, te, regions)
                share = f"{100 * used.mean():.0f} % ({fit_s:.0f} + {dt:.0f} s)"
                print(row(f"{split} / {kind}: {cname}", m, share, per_region=True), flush=True)
        # the wired refinement of each kind: the same network with the sections `unitac
        # train` writes (`fit_floating`), through `Bundle.predict`
        for kind in [k for k in kinds if k in ("statics", "wrench") and not args.no_wired]:
            wired = _with_refine(ours, robot, tr, cand, kind)
            t0 = time.perf_counter()
            m_w, _ = evaluate_bundle(wired, te, tare=ta, q_rest=qr, regions=regions)
            dt = time.perf_counter() - t0
            name = f"{split} / wired {kind}: Bundle.predict"
            print(row(name, m_w, f"({dt:.0f} s)", per_region=True), flush=True)


def _with_refine(bundle: Any, robot: Any, tr: Any, cand: Any, kind: str) -> Any:
    """A copy of `bundle` with the surface samples and the floating refinement of `kind`
    fitted on the training frames `tr` (what `UnitacConfig(refine=None)` writes on a floating
    base)."""
    from unitac.models.bundle import Bundle
    from unitac.models.refine_floating import FLOATING_DEFAULT, fit_floating

    section, tensors = fit_floating(robot, tr, cand, seed=0, kind=kind)
    config = dict(
        bundle.config,
        surface_links=list(cand.links),
        refine=FLOATING_DEFAULT.to_json(),
        refine_floating=section,
    )
    tensors = dict(bundle.tensors, **tensors)
    tensors.update(
        {
            "surface.link_index": cand.link_index,
            "surface.p_link": cand.p_link,
            "surface.n_link": cand.n_link,
        }
    )
    return Bundle(config, tensors)


@dataclass(frozen=True)
class SplitSets:
    """One split of the demo's data: train and test frames, each side's tare (N, n) [Nm] and
    rest posture (N, n) [rad], and the training markers."""

    tr: Any
    te: Any
    tare_tr: Any
    q_rest_tr: Any
    tare_te: Any
    q_rest_te: Any
    markers: Any


def split_sets(root: Path, split: str, fr: Any, tare: Any, q_rest: Any, markers: Any) -> SplitSets:
    """``split`` of the demo's frames ``fr`` (with their tare and rest postures): ``whole`` is
    the tuning split (train on instance 0 (+ extra), test on its calibration-only touches,
    `_whole`, its own rest), any other name a `make_split` of ``fr`` (seed 0)."""
    from unitac.models.frames import rest_postures, rest_torques
    from unitac.models.splits import make_split

    if split == "whole":
        fr, tr_idx, te_idx, markers = _whole(root)
        tare, q_rest = rest_torques(fr), rest_postures(fr)
    else:
        sp = make_split(fr, split, seed=0)
        tr_idx, te_idx = sp.train, sp.test
    return SplitSets(
        fr.subset(tr_idx),
        fr.subset(te_idx),
        tare[tr_idx],
        q_rest[tr_idx],
        tare[te_idx],
        q_rest[te_idx],
        markers,
    )


def _whole(root: Path) -> tuple[Any, Any, Any, Any]:
    """Instance 0's marker touches (and the extra arm/gripper markers where collected) for
    training, its calibration-only touches at random points of the whole surface
    (``data_instance0_calib``, never in the demo's splits) for testing: frames, train and test
    indices, the training markers."""
    from unitac.models.frames import load_training_data

    dirs = [root / "data_instance0"]
    if (root / "data_instance0_extra").exists():
        dirs.append(root / "data_instance0_extra")
    train = load_training_data(dirs)
    n_tr = len(train.frames)
    fr = load_training_data([*dirs, root / "data_instance0_calib"]).frames
    if not np.array_equal(fr.q[:n_tr], train.frames.q):
        raise SystemExit("data_instance0_calib: frames not loaded after the training sets")
    return fr, np.arange(n_tr), np.arange(n_tr, len(fr)), train.markers


#: kinds on the press's mean posture (and, ``dynamics``, its mean acceleration; session 16)
MOVING = ("statics-qmean", "dynamics", "statics-late")


def _press_motion(robot: Any, fr: Any, press: Any, tare: Any, max_frames: int) -> Any:
    """The press's mean posture and mean acceleration per frame (`press_motion`)."""
    from unitac.models.refine_floating import press_counts, press_motion

    ep = np.asarray(fr.episode)
    starts = np.r_[True, ep[1:] != ep[:-1]]
    counts = press_counts(press, fr.tau, tare, starts=starts, max_frames=max_frames)
    q_mean, acc = press_motion(robot, fr.q, fr.t, counts, starts=starts)
    # the press's later half: the mean of τ and q over the last ⌈c / 2⌉ frames (the feet's
    # torsional friction creeps off within ~1 s; ``statics-late`` takes the moment from it)
    t_half, q_half = np.array(press, dtype=np.float64), fr.q.copy()
    for i in np.nonzero(counts > 0)[0]:
        h = max(1, (int(counts[i]) + 1) // 2)
        t_half[i] = fr.tau[i - h + 1 : i + 1].mean(axis=0)
        q_half[i] = fr.q[i - h + 1 : i + 1].mean(axis=0)
    return q_mean, acc, t_half, q_half


def _refiner(
    kind: str,
    robot: Any,
    cand: Any,
    sigma: Any,
    tr: Any,
    ta: Any,
    qr: Any,
    press: Any = None,
    motion: Any = None,
) -> Any:
    """The refiner of `kind` fitted on the training frames: the wrench kind's noise and model
    error (`fit_scale`), the stance kind's Kp (whitened by the detector's σ). A kind ending in
    ``-press``: its whitening from the press torques `press` (N, n) of the training frames,
    the error per newton of z at the true touch with the noise in it (what the refinement
    sees), the rest noise for the SNR gate only."""
    from unitac.models.refine_floating import (
        FloatingRefiner,
        fit_calibration,
        fit_ground,
        fit_scale,
    )

    if kind == "stance":
        return FloatingRefiner(robot, cand, kind=kind, scale=sigma, kp=stance_kp(robot, tr))
    nz = 6 + robot.n - len({j for leg in _feet(robot).joints for j in leg})
    ground, base = None, "wrench"
    if kind.startswith("statics") or kind == "dynamics":
        base = "dynamics" if kind == "dynamics" else "statics"
        if kind in ("statics", "statics-kp", "statics-press", *MOVING):
            ground = fit_ground(robot, tr, cand, ta, qr)
    probe = FloatingRefiner(robot, cand, kind=base, scale=np.ones(nz), ground_stiffness=ground)
    if kind == "wrench-calibrated":
        probe = probe.with_calibration(fit_calibration(probe, tr, ta, qr))
    noise, error, f0 = fit_scale(probe, tr, ta, qr)
    if kind.endswith("-press") or kind in MOVING:
        from unitac.models.refine_floating import touch_pairs

        kw = {} if kind not in MOVING else {"q": motion[0], "motion": motion[1]}
        z, zt, f = touch_pairs(probe, tr, ta, qr, tau=press, **kw)
        if kind == "statics-late":  # the moment rows from the press's later half
            z_h, _, _ = touch_pairs(probe, tr, ta, qr, tau=motion[2], q=motion[3])
            z[:, 3:6] = z_h[:, 3:6]
        f0 = float(np.median(f))
        error = np.sqrt(np.mean((z - zt) ** 2 / f[:, None] ** 2, axis=0))
        print(f"  {kind}: the press's error/N {np.round(error, 3).tolist()}", flush=True)
        return probe.with_scale(error * f0, noise)
    print(
        f"  {kind}: noise {np.round(noise, 3).tolist()}\n  error/N {np.round(error, 3).tolist()}"
        f" F0 {f0:.1f} N; ground stiffness {ground} N/m",
        flush=True,
    )
    scale = np.sqrt(noise**2 + (error * f0) ** 2)
    return probe.with_scale(scale, noise)


def _feet(robot: Any) -> Any:
    from unitac.models.leg_wrench import find_feet

    return find_feet(robot)


def _score(pred: Any, rows: Any, p_r: Any, f_r: Any, te: Any, regions: Any) -> Any:
    from unitac.models.bundle import Prediction
    from unitac.models.evaluate import score

    f_net = pred.force if pred.force is not None else np.full_like(pred.p_base, np.nan)
    p, f = pred.p_base.copy(), f_net.copy()
    p[rows] = p_r
    f[rows] = np.where(np.isfinite(f_r), f_r, f_net[rows])
    return score(Prediction(p, pred.p_contact, None, f), te, regions=regions)


def _refine_all(
    ref: Any,
    dtau: Any,
    dtau_f: Any,
    q: Any,
    q_rest: Any,
    tare: Any,
    p_hat: Any,
    configs: dict[str, Any],
    chunk: int = 64,
    motion: Any = None,
    late: Any = None,
) -> dict[str, tuple[Any, Any, Any]]:
    """Each config's refined points, forces (NaN: the net's) and used flags; the candidate
    fits are computed once per chunk for all configs (they differ only in the selection)."""
    from unitac.models.refine import select
    from unitac.models.refine_floating import batch_fits

    n = dtau.shape[0]
    r_max = max(c.radius_m for c in configs.values())
    names = [*configs, *(f"{k} + the network on the body" for k in configs)]
    out = {k: (p_hat.copy(), np.full((n, 3), np.nan), np.zeros(n, dtype=bool)) for k in names}
    on_body = ref._on_body
    nq = q_rest.shape[1]
    postures, which = np.unique(np.concatenate([q_rest, tare], axis=1), axis=0, return_inverse=True)
    which = which.reshape(-1)
    for c, both in enumerate(postures):
        q_ref, t_ref = both[:nq], both[nq:]
        cones = ref.cones(q_ref, t_ref)
        rows_c = np.nonzero(which == c)[0]
        mo = None if motion is None else motion[rows_c]
        z_all = ref.measure(dtau[rows_c], q[rows_c] - q_ref, q_ref, t_ref, mo)
        zf_all = ref.measure(dtau_f[rows_c], q[rows_c] - q_ref, q_ref, t_ref, mo)
        if late is not None:  # the moment rows from the press's later half
            z_h = ref.measure(late[0][rows_c], late[1][rows_c] - q_ref, q_ref, t_ref)
            z_all[:, 3:6] = z_h[:, 3:6]
        snr_all = np.linalg.norm(z_all * ref.noise_weights, axis=1)
        for s in range(0, rows_c.size, chunk):
            rows = rows_c[s : s + chunk]
            z, zf, snr = z_all[s : s + chunk], zf_all[s : s + chunk], snr_all[s : s + chunk]
            d2 = np.sum((cones.geometry.p_base[0][None] - p_hat[rows][:, None]) ** 2, axis=2)
            near = np.nonzero(np.any(d2 <= r_max**2, axis=0))[0]
            if near.size == 0:
                continue
            fits = batch_fits(cones, z, near)
            fits_f = batch_fits(cones, zf, near)
            for name, cfg in configs.items():
                p, f, k, ok, _ = select(fits, p_hat[rows], cfg)
                if cfg.force_torque == "frame":
                    f = fits_f.f_base[np.arange(rows.size), k]
                ok = ok & (snr >= cfg.min_snr)
                for key, use in (
                    (name, ok),
                    (f"{name} + the network on the body", ok & ~on_body[near[k]]),
                ):
                    po, fo, uo = out[key]
                    po[rows] = np.where(use[:, None], p, po[rows])
                    fo[rows] = np.where(use[:, None], f if cfg.force else np.nan, np.nan)
                    uo[rows] = use
    return out


if __name__ == "__main__":
    main()
