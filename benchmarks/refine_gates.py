"""Why a standing robot's refiner falls back, and what other gates would give (issue 11, s19).

    .venv/bin/python benchmarks/refine_gates.py --bundle B --data DIR [DIR ...] \\
        [--per-recording 6] [--cache X.npz] [--variant min_snr=5 --variant max_spread_m=0.2]

B: a calibrated bundle that refines with a floating base (`refine_floating`). Streams every
recording of --data with a touch through the bundle's live sensor, as `unitac calibrate
--check` does (its tare, filter and press; the frames a dispatcher decides on: 0.25 s after
the sensor's onset until its release, at most --per-recording per press spread evenly), and
keeps each decided frame's refinement inputs. Then per frame:

- which gate of the refiner makes it fall back (`FloatingRefiner.gates`: SNR, no candidate in
  the radius, the physics' posterior spread, max_fit, the outside check, the body flag; the
  first failed in the refiner's order, and each one alone), by the true point's region (the
  robot's face label) and by the press's age;
- the error of the refined point where used against the network's, and of the network where
  the refiner falls back;
- the physics' probability of the true region (the bundle's region map, the physics
  confidence's temperature) where used.

Each --variant (comma-separated RefineConfig fields, e.g. ``min_snr=5,max_spread_m=0.2``, or
``spread=posterior`` for the refiner's spread gate read on the posterior with the network's
prior) replays the refiner on the same inputs: coverage, error and the physics' p of the true
region. --cache keeps the streamed inputs (npz), so variants need no second stream.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from unitac.behaviors import physics_confidence as pc
from unitac.behaviors.confidence import RegionConfidence, true_regions
from unitac.behaviors.regions import builtin_region_map
from unitac.models.bundle import Bundle
from unitac.models.frames import load_training_data, rest_torques
from unitac.models.refine import bundle_refiner
from unitac.models.refine_floating import GATES, FloatingRefiner
from unitac.runtime.confidence import Calibration, _decision_frames, _DeferredRefinement
from unitac.runtime.estimator import TouchSensor

AGES = ((0.25, 0.35), (0.35, 0.6), (0.6, 1.0), (1.0, np.inf))


def stream(b: Bundle, folders: list[str], per_recording: int) -> dict[str, np.ndarray]:
    """Every decided frame's refinement inputs (q, tau_in, tare, q_rest, p_learned), its
    true point, face label, posture, press age and recording (`stream_pairs`' frames)."""
    frames = load_training_data(folders).frames
    tare = rest_torques(frames)
    sensor = TouchSensor.from_bundle(b, tare=tare[0], tare_steady=None)
    deferred = _DeferredRefinement.install(sensor)
    if deferred is None:
        raise SystemExit("the bundle does not refine")
    keys = ("q", "tau_in", "tare", "q_rest", "p_learned", "p_true", "label", "age", "episode")
    out: dict[str, list[Any]] = {k: [] for k in keys}
    t_off = 0.0
    for ep in np.unique(frames.episode[frames.contact]):
        rows = np.flatnonzero(frames.episode == ep)
        sensor.reset()
        sensor.set_tare(tare[rows[0]])
        keep = _decision_frames(sensor, frames, rows, t_off, 0.25, 0.25, deferred)
        t_off += float(frames.t[rows[-1]]) + 1.0
        if not keep:
            continue
        pick = np.unique(np.linspace(0, len(keep) - 1, min(per_recording, len(keep))).round())
        for j in pick.astype(int):
            row, _, age, _, inputs = keep[j]
            if inputs is None:
                continue
            q, tau_in, ta, q_rest, p_learned = inputs[:5]
            for k, v in zip(
                keys,
                (
                    q,
                    tau_in,
                    ta,
                    np.where(np.isfinite(q_rest), q_rest, q),
                    p_learned,
                    frames.p_base[row],
                    str(frames.region[row]),
                    age,
                    int(ep),
                ),
                strict=True,
            ):
                out[k].append(v)
    return {k: np.array(v) for k, v in out.items()}


def _cfg_variant(ref: FloatingRefiner, text: str) -> FloatingRefiner:
    """`ref` with a variant's fields (`module doc`)."""
    kw: dict[str, Any] = {}
    spread = None
    for item in filter(None, text.split(",")):
        name, val = item.split("=")
        if name == "spread":
            spread = val
        else:
            kw[name] = type(getattr(ref.config, name))(float(val) if val[0].isdigit() else val)
    out = ref.with_config(replace(ref.config, **kw))
    if spread is not None:
        out = out.with_spread(spread)
    return out


def _table(title: str, groups: list[tuple[str, np.ndarray]], reason: np.ndarray) -> None:
    names = ["used", *GATES]
    print(f"\n| {title} | frames | " + " | ".join(names) + " |")
    print("|---|---:|" + "---:|" * len(names))
    for name, sel in groups:
        n = int(sel.sum())
        if n == 0:
            continue
        cells = [f"{100 * np.mean(reason[sel] == g):.0f} %" for g in names]
        print(f"| {name} | {n} | " + " | ".join(cells) + " |")


def _p_true(
    ref: FloatingRefiner,
    d: dict[str, np.ndarray],
    cls: Any,
    labels: Any,
    truth: list[Any],
    temperature: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Refine every frame (batched: each frame's result is its own, at its tare): used (N,),
    the estimate (N, 3) [m] and the physics' p of the true region (N,) (NaN: not used)."""
    r = ref.refine(
        d["tau_in"] - d["tare"],
        d["q"],
        d["q_rest"],
        d["p_learned"],
        tau_rest=d["tare"],
        posterior=True,
    )
    assert r.posterior is not None
    p = np.full(r.used.size, np.nan)
    for i in np.flatnonzero(r.used):
        post = r.posterior[i]
        if post is None:
            continue
        probs = pc.physics_probs(cls, post, d["q"][i], labels, temperature=temperature)
        t = truth[i]
        p[i] = max(0.0, 1.0 - sum(probs.values())) if t is None else probs.get(t, 0.0)
    return r.used, r.p_base, p


def _cm(v: np.ndarray) -> str:
    return f"{100 * v.mean():.1f}" if v.size else "-"


def _gate_tables(ref: FloatingRefiner, d: dict[str, np.ndarray]) -> None:
    """The first gate failed per group of frames, each gate alone and the gated values'
    quantiles."""
    g = ref.gates(d["tau_in"] - d["tare"], d["q"], d["q_rest"], d["p_learned"], tau_rest=d["tare"])
    reason = g.reason()
    n = reason.size
    print(f"{n} decided frames, {np.unique(d['episode']).size} presses; refiner {ref.config}")
    groups = [("all", np.ones(n, bool))]
    groups += [(f"true face {r}", d["label"] == r) for r in sorted(set(d["label"]))]
    groups += [(f"age {lo:g}-{hi:g} s", (d["age"] >= lo) & (d["age"] < hi)) for lo, hi in AGES]
    _table("first gate failed", groups, reason)
    print(
        "\neach gate alone: "
        + ", ".join(f"{k} {100 * np.mean(v):.0f} %" for k, v in g.failed().items())
    )
    for name, v in (
        ("snr", g.snr),
        ("spread [m]", g.spread),
        ("posterior spread [m]", g.spread_post),
        ("fit", g.fit),
    ):
        qs = np.nanquantile(v, [0.1, 0.25, 0.5, 0.75, 0.9])
        print(f"{name} quantiles 10/25/50/75/90 %: " + " / ".join(f"{x:.3g}" for x in qs))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundle", type=Path, required=True)
    ap.add_argument("--data", nargs="+", required=True)
    ap.add_argument("--per-recording", type=int, default=6)
    ap.add_argument("--cache", type=Path)
    ap.add_argument("--variant", action="append", default=[])
    ap.add_argument("--no-gates", action="store_true", help="only the variants' table")
    ap.add_argument("--per-face", action="store_true", help="variants per true face too")
    args = ap.parse_args(argv)
    b = Bundle.load(args.bundle)
    ref = bundle_refiner(b)
    if not isinstance(ref, FloatingRefiner):
        raise SystemExit("not a floating-base bundle")
    if args.cache is not None and args.cache.exists():
        d = dict(np.load(args.cache))
    else:
        t0 = time.perf_counter()
        d = stream(b, args.data, args.per_recording)
        print(f"streamed {d['q'].shape[0]} decided frames in {time.perf_counter() - t0:.0f} s")
        if args.cache is not None:
            np.savez(args.cache, **d)
    robot = b.robot_model()
    cls = builtin_region_map(robot.name).bind(robot)
    cal = Calibration.from_bundle(b)
    assert cal is not None
    truth = true_regions(RegionConfidence(cls, cal), d["p_true"], d["q"], d["label"])
    labels = pc.candidate_labels(b)
    temp = float(pc.PhysicsConfig.from_json(b.config[pc.CONFIG_KEY]).temperature)
    if not args.no_gates:
        _gate_tables(ref, d)
    err_net = np.linalg.norm(d["p_learned"] - d["p_true"], axis=1)
    print(
        "\n| refiner | frames | used | L2 used: refined / network [cm] | L2 fell back: network | "
        "L2 all frames [cm] (network alone) | physics p(true region) used: median, >= 0.9 |"
    )
    print("|---|---|---:|---|---:|---|---|")
    faces = [("all", np.ones(err_net.size, bool))]
    if args.per_face:
        faces += [(r, d["label"] == r) for r in sorted(set(d["label"]))]
    for name in ["bundle", *args.variant]:
        r = ref if name == "bundle" else _cfg_variant(ref, name)
        used, est, p = _p_true(r, d, cls, labels, truth, temp)
        e = np.linalg.norm(est - d["p_true"], axis=1)
        for face, sel in faces:
            u, pu = used & sel, p[used & sel]
            print(
                f"| {name} | {face} ({int(sel.sum())}) | {100 * np.mean(used[sel]):.0f} % | "
                f"{_cm(e[u])} / {_cm(err_net[u])} | {_cm(err_net[sel & ~used])} | "
                f"{_cm(e[sel])} ({_cm(err_net[sel])}) | "
                f"{np.median(pu) if pu.size else float('nan'):.3f}, "
                f"{100 * np.mean(pu >= 0.9) if pu.size else 0:.0f} % |"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
