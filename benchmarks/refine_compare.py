"""Learned estimate + model-based refinement vs each alone, on a demo's FR3 datasets.

    .venv/bin/python benchmarks/refine_compare.py runs/demo/fr3 [--cache /tmp/refine_cache]

Per split, trains `unitac` (our default) and `model-based` exactly as `unitac demo` does (same
options, seed 0, the demo's surface sample; bundles kept in --cache when given), then scores
on the held-out frames: ours alone, model-based alone, and the refinement
(`unitac.models.refine`) of ours with the physics on the press torque (what the net sees) or
on the per-frame tared torque, over a small grid of its settings. Printed per row: mean and
median L2 [cm] over contact frames, L2 on frames 0.2 s or more into the press, the median
force error [% of |f|] (the refined force: the chosen candidate's NNLS force where the physics
was used, the network's elsewhere), and the share of detected contact frames refined.
"""

from __future__ import annotations

import argparse
import itertools
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

GRID = {
    "radius_m": (0.08, 0.12, 0.2),
    "prior_m": (0.03, 0.05, 0.1),
    "model_error": (0.02, 0.05, 0.1),
    "max_spread_m": (0.03, 0.05, 1.0),
    "min_snr": (10.0,),
}


def train_cached(method: str, split: str, tr: Any, ctx: dict[str, Any], cache: Path | None) -> Any:
    """`method` trained on `tr` as the demo trains it (ctx: robot, markers, surface, opts),
    kept in / loaded from ``cache/<split>_<method>`` when a cache folder is given."""
    from unitac.models.bundle import Bundle
    from unitac.models.train import train

    path = cache / f"{split}_{method}" if cache is not None else None
    if path is not None and (path / "config.json").exists():
        return Bundle.load(path)
    b = train(
        method, tr, options=ctx["opts"], **{k: ctx[k] for k in ("robot", "markers", "surface")}
    )
    if path is not None:
        b.save(path)
    return b


def row(name: str, m: Any, extra: str = "", *, per_region: bool = False) -> str:
    """One table row of metrics `m` (`unitac.models.evaluate`): L2 mean / median / late [cm],
    median force error [%], `extra`, and with `per_region` the L2 [cm] of each region."""
    cells = (
        f"| {name} | {m.l2_cm:.2f} | {m.l2_median_cm:.2f} | {m.l2_late_cm:.2f} | "
        f"{m.force_err_median:.0f} | {extra} |"
    )
    if per_region:
        cells += " " + " ".join(f"{r} {v['l2_cm']:.1f}" for r, v in m.per_region.items()) + " |"
    return cells


def demo_context(
    root: Path, **train_opts: Any
) -> tuple[Any, Any, Any, Any, Any, Any, dict[str, Any]]:
    """A demo folder's datasets (instances 0 and 1) as the demo scores them: (data, frames,
    robot, the demo's surface sample, rest torques, rest postures, the `train_cached`
    context with `TrainOptions(**train_opts)`)."""
    from unitac.models.frames import load_training_data, rest_postures, rest_torques
    from unitac.models.train import TrainOptions
    from unitac.robots import load_robot

    data = load_training_data([root / "data_instance0", root / "data_instance1"])
    fr, robot = data.frames, load_robot(data.robot)
    surface = robot.sample_surface(1500, rng=np.random.default_rng([0, 7919]))  # the demo's
    tare, q_rest = rest_torques(fr), rest_postures(fr)
    ctx = {
        "robot": robot,
        "markers": data.markers,
        "surface": surface,
        "opts": TrainOptions(**train_opts),
    }
    return data, fr, robot, surface, tare, q_rest, ctx


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--splits", default="configuration,instance,points")
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--grid", action="store_true", help="also the grid of settings")
    ap.add_argument("--live", type=int, default=0, help="also stream this many test frames")
    args = ap.parse_args()
    from unitac.models.bundle import Prediction
    from unitac.models.detector import Detector
    from unitac.models.evaluate import evaluate_bundle, score
    from unitac.models.refine import RefineConfig, tared_external_torque
    from unitac.models.splits import make_split

    data, fr, robot, surface, tare, q_rest, ctx = demo_context(args.dir, epochs=args.epochs, seed=0)
    base = RefineConfig()
    variants = {
        "default": base,
        "no physics (the nearest surface sample to ours)": replace(base, model_error=1e6),
        "no fallback on a flat residual": replace(base, max_spread_m=1.0),
        "fallback at spread 3 cm": replace(base, max_spread_m=0.03),
        "fallback at spread 5 cm": replace(base, max_spread_m=0.05),
        "force fitted to the press torque": replace(base, force_torque="press"),
    }
    if args.grid:
        for vals in itertools.product(*GRID.values()):
            kw = dict(zip(GRID, vals, strict=True))
            variants[" ".join(f"{k}={v}" for k, v in kw.items())] = replace(base, **kw)
    print(f"{data.robot}: {len(fr)} frames; {len(surface)} surface candidates")
    print("| split / variant | L2 | median | late | force [%] | refined |")
    print("|---|---:|---:|---:|---:|---|")
    for split in args.splits.split(","):
        sp = make_split(fr, split, seed=0)
        tr, te = fr.subset(sp.train), fr.subset(sp.test)
        ta, qr = tare[sp.test], q_rest[sp.test]
        ours = train_cached("unitac", split, tr, ctx, args.cache)
        mb = train_cached("model-based", split, tr, ctx, args.cache)
        m_ours, pred = evaluate_bundle(ours, te, tare=ta, q_rest=qr)
        m_mb, _ = evaluate_bundle(mb, te, tare=ta, q_rest=qr)
        print(row(f"{split} / ours", m_ours), flush=True)
        print(row(f"{split} / model-based", m_mb), flush=True)
        det = Detector.from_config(ours.config, ours.tensors)
        if det is None:
            raise SystemExit("the unitac bundle has no tare-norm detector")
        press, _ = ours._press(det, te.tau, ta, te.t, te.episode)
        rows = np.nonzero(pred.p_contact > 0.5)[0]  # refined only while in contact, as live
        f_net = pred.force if pred.force is not None else np.full_like(pred.p_base, np.nan)
        ext_frame = tared_external_torque(robot, te.q[rows], te.tau[rows], ta[rows], qr[rows])
        for src, tau_in in (("press", press), ("frame", te.tau)):
            t0 = time.perf_counter()
            ext = tared_external_torque(robot, te.q[rows], tau_in[rows], ta[rows], qr[rows])
            todo = variants if src == "press" else {"default": base}
            outs = _refine_all(
                robot, surface, det.sigma, te.q[rows], ext, ext_frame, pred.p_base[rows], todo
            )
            dt = time.perf_counter() - t0
            for cname, (p_r, f_r, used) in outs.items():
                p, f = pred.p_base.copy(), f_net.copy()
                p[rows] = p_r
                f[rows] = np.where(np.isfinite(f_r), f_r, f_net[rows])
                m = score(Prediction(p, pred.p_contact, None, f), te)
                share = f"{100 * used.mean():.0f} % ({dt:.0f} s)"
                label = f"{split} / refine, physics on the {src} torque: {cname}"
                print(row(label, m, share), flush=True)
                if src == "press" and cname == "default":
                    m2 = score(Prediction(pred.p_base, pred.p_contact, None, f), te)
                    print(row(f"{split} / ours, the refined force only", m2), flush=True)
        # the wired option: the same network with the bundle's `refine` section (what
        # `UnitacConfig(refine=True)` writes), through `Bundle.predict`
        wired = _with_refine(ours, surface, base)
        t0 = time.perf_counter()
        m_w, p_w = evaluate_bundle(wired, te, tare=ta, q_rest=qr)
        print(
            row(
                f"{split} / wired: Bundle.predict, refine on",
                m_w,
                f"({time.perf_counter() - t0:.0f} s)",
            ),
            flush=True,
        )
        for tol in (1e-12, 0.01) if args.live else ():
            live = _live(wired, te, ta, qr, p_w.p_base, args.live, tol)
            print(f"{split} / {live}", flush=True)


def replay(sensor: Any, te: Any, ta: Any, qr: Any, n: int) -> Iterator[tuple[int, Any, float]]:
    """Stream the first `n` frames of `te` (`LabeledFrames`; ta, qr: each frame's tare torque
    and posture) through the live `sensor` as `unitac live` would, re-tared at every recording
    (after one warm-up frame that builds its kernel): (frame index, estimate or None, the
    update's wall time [s])."""
    from unitac.types import JointFrame

    sensor.set_tare(ta[0], q=qr[0])
    sensor.update(JointFrame(-1.0, te.q[0], ta[0]))  # warm up (kernel build)
    sensor.reset()
    sensor.set_tare(ta[0], q=qr[0])
    for i in range(n):
        if i and (te.episode[i] != te.episode[i - 1] or np.any(ta[i] != ta[i - 1])):
            sensor.reset()
            sensor.set_tare(ta[i], q=qr[i])
        frame = JointFrame(10.0 * float(te.episode[i]) + float(te.t[i]), te.q[i], te.tau[i])
        t0 = time.perf_counter()
        est = sensor.update(frame)
        yield i, est, time.perf_counter() - t0


def _live(wired: Any, te: Any, ta: Any, qr: Any, pred_p: Any, frames: int, cache_tol: float) -> str:
    """`TouchSensor` on the first `frames` test frames (no filter; cache_tol 1e-12: Jacobians
    recomputed at every posture change, as offline; 0.01: the default): per-frame time of
    contact and idle frames [µs] and the largest live − offline point difference on contact
    frames [m]."""
    from unitac.runtime.estimator import TouchSensor
    from unitac.runtime.filters import NoFilter

    sensor = TouchSensor.from_bundle(wired, filter=NoFilter(), cache_tol=cache_tol)
    dt_c: list[float] = []
    dt_i: list[float] = []
    diff = 0.0
    for i, est, dt in replay(sensor, te, ta, qr, min(frames, len(te))):
        if est is None:
            continue
        if est.in_contact > 0.5:
            dt_c.append(dt)
            diff = max(diff, float(np.max(np.abs(est.p_contact - pred_p[i]))))
        else:
            dt_i.append(dt)
    return (
        f"live (cache_tol {cache_tol:g} rad): contact frame median "
        f"{1e6 * np.median(dt_c):.0f} µs ({len(dt_c)} frames), idle "
        f"{1e6 * np.median(dt_i):.0f} µs ({len(dt_i)}); max |live - offline| {diff:.1e} m"
    )


def _with_refine(bundle: Any, surface: Any, cfg: Any) -> Any:
    """A copy of `bundle` with the surface samples and a ``refine`` section."""
    from unitac.models.bundle import Bundle
    from unitac.models.model_based import CandidateSet

    cand = CandidateSet.from_points(surface)
    config = dict(bundle.config, surface_links=list(cand.links), refine=cfg.to_json())
    tensors = dict(bundle.tensors)
    tensors.update(
        {
            "surface.link_index": cand.link_index,
            "surface.p_link": cand.p_link,
            "surface.n_link": cand.n_link,
        }
    )
    return Bundle(config, tensors)


def _refine_all(
    robot: Any,
    surface: Any,
    sigma: Any,
    q: Any,
    ext: Any,
    ext_frame: Any,
    p_hat: Any,
    configs: dict[str, Any],
    chunk: int = 32,
) -> dict[str, tuple[Any, Any, Any]]:
    """Each config's refined points, forces (NaN: the net's) and used flags; the candidate
    fits are computed once for all configs (they differ only in the selection)."""
    from unitac.models.model_based import CandidateSet
    from unitac.models.refine import Refiner, select

    first = next(iter(configs.values()))
    ref = Refiner(robot, CandidateSet.from_points(surface), sigma=sigma, config=first)
    n = q.shape[0]
    snr = np.linalg.norm(ext * ref.weights, axis=1)
    out = {k: (p_hat.copy(), np.full((n, 3), np.nan), np.zeros(n, dtype=bool)) for k in configs}
    for s in range(0, n, chunk):
        sl = slice(s, s + chunk)
        geo = ref.localizer.geometry(q[sl])
        fits = ref.localizer.candidate_fits(None, ext[sl], weights=ref.weights, geometry=geo)
        for name, cfg in configs.items():
            p, f, k, ok, _ = select(fits, p_hat[sl], cfg)
            if cfg.force_torque == "frame":
                f = ref.force_at(geo, k, ext_frame[sl])
            ok = ok & (snr[sl] >= cfg.min_snr)
            po, fo, uo = out[name]
            po[sl] = np.where(ok[:, None], p, po[sl])
            fo[sl] = np.where(ok[:, None], f if cfg.force else np.nan, np.nan)
            uo[sl] = ok
    return out


if __name__ == "__main__":
    main()
