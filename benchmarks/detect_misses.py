"""Where the tare-norm detector's late misses are (issue 11's recall target), on a demo's
held-out splits, and how much of them an ideal detector could find.

    .venv/bin/python benchmarks/detect_misses.py /work/runs_s17/spot_arm
        [--splits configuration,instance] [--variants default,subspace,physics]

Per split the detector is fitted on the training part as `unitac train` fits it
(`unitac.models.methods.unitac.fit_press_detector`, the variant's options) and run causally
over the held-out part (`unitac.runtime.press.press_batch`); contact iff z > threshold. Late
frames: contact frames 0.2 s or more after their press started (`late_contact`). The first
variant's undetected late frames are broken down by the true force's magnitude, region, link
group, time into the press, the score against the threshold, and the **oracle SNR** d:

    d = sqrt(s' C (C' Σ C)^-1 C' s)

s (n,) [Nm]: the frame's tared torque averaged over ±5 frames of its contact (non-causal: an
estimate of the noise-free touch torque); Σ: the covariance of the detector's smoothed tared
torque on the held-out no-contact recordings (what the still robot shows the smoothed score);
C: the torque directions orthogonal to the stance's internal foot forces
(`stance_internal_torques`; identity on a fixed base). d is the SNR of the matched filter that
knows the touch's torque, the best any detector can do on that frame (Neyman-Pearson); at the
detector's false-alarm level (the rest score's 99.5th percentile × 4^(1/6), ``D_HALF`` = 2.576
× 1.26 = 3.24 for a unit Gaussian) it detects half the frames of d = 3.24. So "within the
noise": d < 3.24 (no detector finds them at that false-alarm rate); "noise-free score below
the threshold": decidable (d >= 3.24), but the detector's own score of s stays under its
threshold (a better statistic could find them); "noise": d >= 3.24 and the noise-free score
above the threshold (missed frames of an otherwise detected signal).

The other variants' rows: late recall / precision (as `detect_compare.py`) and how many of the
first variant's late misses they find; then where each variant's false frames are (a
recording's start, before the touch, after it).
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path
from typing import Any

import numpy as np

VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "settled": {"_settle": 3.0},
    "subspace": {"detector_subspace": True},
    "subspace settled": {"detector_subspace": True, "_settle": 3.0},
    "subspace release 0.8": {"detector_subspace": True, "press_release": 0.8},
    "subspace release 0.6": {"detector_subspace": True, "press_release": 0.6},
    "subspace smooth 0.2": {"detector_subspace": True, "press_smooth_s": 0.2},
    "subspace smooth 0.3": {"detector_subspace": True, "press_smooth_s": 0.3},
    "blind per joint": {"detector_subspace": False, "_blind": True},
    "rank 6": {"detector_subspace": True, "_ranks": (6,)},
    "rank 12": {"detector_subspace": True, "_ranks": (12,)},
}
"""Detector options (`UnitacConfig`) per variant; ``_ranks``: the subspace ranks tried
(`unitac.models.train.DETECTOR_RANKS`), ``_settle``: `DETECTOR_REST_SETTLE` (the floor's rest
quantile after each rest recording's first that many smoothing time constants; 0 the default),
``_blind``: the per-joint score without the stance's internal forces (`per_joint_projection`).
"rank 12" on Spot is every whitened direction outside the stance's internal forces (19 joints,
6 internal directions; 13 is the whole space, which the fit does not try)."""

#: the matched filter's SNR at which it detects half the frames at the detector's floor
D_HALF = 2.576 * 4.0 ** (1.0 / 6.0)


def smooth(e: Any, t: Any, starts: Any, tau_s: float) -> Any:
    """Causal exponential smoothing of e (N, n) with time constant tau_s [s], restarted at
    `starts` (as `unitac.runtime.press`)."""
    out = np.empty_like(e)
    acc = np.zeros(e.shape[1])
    for i in range(e.shape[0]):
        a = 0.0 if starts[i] or tau_s <= 0 else float(np.exp(-(t[i] - t[i - 1]) / tau_s))
        acc = a * acc + (1.0 - a) * e[i]
        out[i] = acc
    return out


def local_mean(e: Any, contact: Any, episode: Any, half: int = 5) -> Any:
    """e (N, n) averaged over ±half frames among the contact frames of the same episode."""
    out = np.full_like(e, np.nan)
    idx = np.nonzero(contact)[0]
    for ep in np.unique(episode[idx]):
        rows = idx[episode[idx] == ep]
        c = np.cumsum(np.vstack([np.zeros(e.shape[1]), e[rows]]), axis=0)
        k = np.arange(rows.size)
        lo, hi = np.maximum(k - half, 0), np.minimum(k + half + 1, rows.size)
        out[rows] = (c[hi] - c[lo]) / (hi - lo)[:, None]
    return out


def breakdown(name: str, bins: list[tuple[str, Any]], late: Any, miss: Any) -> None:
    """Print one table: per bin, late frames, recall [%], share of the misses [%]."""
    n_miss = max(int(miss.sum()), 1)
    print(f"\n| {name} | late frames | recall late [%] | share of misses [%] |")
    print("|---|---:|---:|---:|")
    for label, sel in bins:
        n = int((late & sel).sum())
        m = int((miss & sel).sum())
        rec = 100.0 * (n - m) / n if n else float("nan")
        print(f"| {label} | {n} | {rec:.1f} | {100.0 * m / n_miss:.1f} |")


def fit_run(tr: Any, te: Any, tare_tr: Any, tare_te: Any, opts: dict[str, Any], robot: Any) -> Any:
    """(hit (N_te,), z (N_te,), threshold, parts) of one variant fitted on tr, run over te."""
    import importlib

    from unitac.models.methods.base import BundleParts
    from unitac.models.methods.unitac import UnitacConfig, fit_press_detector
    from unitac.runtime.press import press_batch

    train_mod: Any = importlib.import_module("unitac.models.train")

    parts = BundleParts()
    opts = dict(opts)
    ranks = opts.pop("_ranks", train_mod.DETECTOR_RANKS)
    settle = opts.pop("_settle", train_mod.DETECTOR_REST_SETTLE)
    keep = train_mod.DETECTOR_RANKS, train_mod.DETECTOR_REST_SETTLE, train_mod._fit_detector
    train_mod.DETECTOR_RANKS, train_mod.DETECTOR_REST_SETTLE = ranks, settle
    if opts.pop("_blind", False):
        from unitac.models.detector import stance_internal_torques

        basis = stance_internal_torques(robot, np.asarray(tr.q).mean(axis=0))
        fit = keep[2]

        def blind(*a: Any, **kw: Any) -> Any:
            return fit(*a, **{**kw, "ignore": basis, "blind_per_joint": True})

        train_mod._fit_detector = blind
    try:
        press, _ = fit_press_detector(
            tr, tare_tr, UnitacConfig(**opts), parts, floating=robot.floating_base, robot=robot
        )
    finally:
        train_mod.DETECTOR_RANKS, train_mod.DETECTOR_REST_SETTLE, train_mod._fit_detector = keep
    det = parts.sections["detector"]
    _, z = press_batch(
        te.tau,
        tare_te,
        te.t,
        sigma=parts.tensors["detector.sigma"],
        threshold=float(det["threshold"]),
        spec=press,
        episode=te.episode,
        proj=parts.tensors.get("detector.proj"),
    )
    thr = float(det["threshold"])
    return z > thr, z, thr, parts, press


def run_split(fr: Any, tare: Any, split: str, names: list[str], robot: Any) -> None:
    from unitac.models.evaluate import late_contact
    from unitac.models.splits import make_split

    sp = make_split(fr, split, seed=0)
    tr, te = fr.subset(sp.train), fr.subset(sp.test)
    tare_tr, tare_te = tare[sp.train], tare[sp.test]
    late = late_contact(te)
    rest = ~te.contact
    print(f"\n### split {split}: {len(te)} test frames, {int(late.sum())} late contact frames")
    print(
        "\n| variant | recall late [%] | precision late [%] | threshold | rank "
        "| of the misses found |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    hits: dict[str, Any] = {}
    first: Any = None
    for name in names:
        hit, z, thr, parts, press = fit_run(tr, te, tare_tr, tare_te, VARIANTS[name], robot)
        hits[name] = hit
        if first is None:
            first = (hit, z, thr, parts, press)
        tp_l = float(np.sum(hit & late))
        fp = float(np.sum(hit & rest))
        miss0 = late & ~first[0]
        found = int(np.sum(hit & miss0))
        print(
            f"| {name} | {100 * tp_l / late.sum():.1f} | {100 * tp_l / (tp_l + fp):.1f} | "
            f"{thr:.2f} (floor {float(parts.sections['detector']['threshold_floor']):.2f}) | "
            f"{parts.sections['detector'].get('rank', 0)} | "
            f"{found} of {int(miss0.sum())} |",
            flush=True,
        )
    if len(names) > 1:  # either of the first two variants' presses
        either = hits[names[0]] | hits[names[1]]
        tp_l, fp = float(np.sum(either & late)), float(np.sum(either & rest))
        found = int(np.sum(either & late & ~first[0]))
        print(
            f"| {names[0]} or {names[1]} | {100 * tp_l / late.sum():.1f} | "
            f"{100 * tp_l / (tp_l + fp):.1f} | - | - | {found} |"
        )
    hit, z, thr, parts, press = first
    false_alarms(te, hits, names, press.smooth_s)
    tables(tr, te, tare_tr, tare_te, late, hit, z, thr, parts, press, robot, split)


def false_alarms(te: Any, hits: dict[str, Any], names: list[str], smooth_s: float) -> None:
    """Where each variant's false detections are: a recording's first 3 smoothing time
    constants (the smoothed score's start), before the touch, after its release."""
    rest = ~te.contact
    start = te.t < 3.0 * smooth_s
    first_c: dict[int, float] = {}
    for i in np.nonzero(te.contact)[0]:
        first_c.setdefault(int(te.episode[i]), float(te.t[i]))
    before = np.array([te.t[i] < first_c.get(int(te.episode[i]), np.inf) for i in range(len(te))])
    print("\n| variant | false frames | at a recording's start | before the touch | after it |")
    print("|---|---:|---:|---:|---:|")
    for name in names:
        fa = hits[name] & rest
        print(
            f"| {name} | {int(fa.sum())} | {int((fa & start).sum())} | "
            f"{int((fa & before & ~start).sum())} | {int((fa & ~before & ~start).sum())} |"
        )


def oracle_snr(tr: Any, te: Any, e: Any, tare_tr: Any, press: Any, robot: Any, quiet: Any) -> Any:
    """d (N_te,): the matched filter's SNR of every test frame (see the module docstring), the
    smoothed noise's covariance from the training frames `quiet` (N_tr,)."""
    from unitac.models.detector import complement, stance_internal_torques
    from unitac.runtime.press import stream_starts

    c = complement(stance_internal_torques(robot, np.asarray(te.q).mean(axis=0)))
    e_tr = (tr.tau - tare_tr) @ c
    e_sm = smooth(e_tr, tr.t, stream_starts(tr.episode, tr.t), press.smooth_s)
    cov = np.cov(e_sm[quiet].T)
    cov_raw = np.cov(e_tr[quiet].T)
    sc = np.nan_to_num(local_mean(e, te.contact, te.episode)) @ c
    # s's own noise (the mean of up to 11 frames) adds tr(cov^-1 cov_raw) / 11 to d^2: removed
    bias = float(np.trace(np.linalg.solve(cov, cov_raw))) / 11.0
    d2 = np.einsum("ij,ij->i", sc, np.linalg.solve(cov, sc.T).T)
    return np.sqrt(np.maximum(d2 - bias, 0.0))


def tables(
    tr: Any,
    te: Any,
    tare_tr: Any,
    tare_te: Any,
    late: Any,
    hit: Any,
    z: Any,
    thr: float,
    parts: Any,
    press: Any,
    robot: Any,
    split: str,
) -> None:
    """The breakdown of the first variant's late misses (see the module docstring)."""
    from unitac.models.detector import detector_z

    miss = late & ~hit
    e = te.tau - tare_te
    fmag = np.linalg.norm(np.nan_to_num(te.f_base), axis=1)
    t0: dict[int, float] = {}
    for i in np.nonzero(te.contact)[0]:
        t0.setdefault(int(te.episode[i]), float(te.t[i]))
    age = np.array([te.t[i] - t0.get(int(te.episode[i]), np.nan) for i in range(len(te))])

    def ranges(x: Any, edges: tuple[float, ...]) -> list[tuple[str, Any]]:
        return [(f"{lo:g}-{hi:g}", (x >= lo) & (x < hi)) for lo, hi in itertools.pairwise(edges)]

    breakdown("true force [N]", ranges(fmag, (0, 2, 4, 8, 15, 1e9)), late, miss)
    breakdown("region", [(r, te.region == r) for r in sorted(set(te.region[late]))], late, miss)
    arm = np.char.startswith(te.link.astype(str), "arm")
    breakdown("link", [("body", te.link == "body"), ("arm links", arm)], late, miss)
    breakdown("time into the press [s]", ranges(age, (0.2, 0.4, 0.8, 1.2, 99)), late, miss)
    breakdown("score / threshold", ranges(z / thr, (0, 0.5, 0.8, 1.0, 99)), late, miss)
    seen = np.zeros(len(te), dtype=bool)  # a hit earlier in the same recording
    never = np.zeros(len(te), dtype=bool)
    for ep in np.unique(te.episode):
        rows = np.nonzero(te.episode == ep)[0]
        seen[rows] = np.cumsum(hit[rows]) > 0
        never[rows] = not np.any(hit[rows])
    breakdown(
        "press state at the miss",
        [
            ("a hit earlier in the recording (a dip)", seen),
            ("no hit yet, one later", ~seen & ~never),
            ("recording never detected", never),
        ],
        late,
        miss,
    )
    s = np.nan_to_num(local_mean(e, te.contact, te.episode))
    proj = parts.tensors.get("detector.proj")
    z_free = detector_z(s, parts.tensors["detector.sigma"], proj) / float(press.release)
    noise = {
        "the still robot (no-contact recordings)": tr.kind == "no_contact",
        "every no-contact frame (rebounds included)": ~tr.contact,
    }
    n_l, n_m = float(late.sum()), max(float(miss.sum()), 1.0)
    rec0 = 100.0 * (n_l - miss.sum()) / n_l
    for label_n, quiet in noise.items():
        d = oracle_snr(tr, te, e, tare_tr, press, robot, quiet)
        breakdown(
            f"oracle SNR d, noise of {label_n}", ranges(d, (0, 2, D_HALF, 5, 8, 1e9)), late, miss
        )
        within = d < D_HALF
        below = ~within & (z_free <= thr)
        print(
            f"\n| {split} late misses, noise of {label_n} | frames | share [%] "
            "| recall if found [%] |"
        )
        print("|---|---:|---:|---:|")
        for label, sel in (
            (f"within the noise (d < {D_HALF:.2f})", within),
            ("decidable, the detector's noise-free score below its threshold", below),
            ("decidable, noise-free score above the threshold", ~within & ~below),
        ):
            m = float(np.sum(miss & sel))
            print(f"| {label} | {int(m)} | {100 * m / n_m:.1f} | {rec0 + 100 * m / n_l:.1f} |")
        print(
            "\nlate frames an oracle finds half the time or more: "
            f"{100 * np.mean(d[late] >= D_HALF):.1f} %"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", type=Path)
    ap.add_argument("--splits", default="configuration,instance")
    ap.add_argument("--variants", default="default,subspace")
    args = ap.parse_args()
    from unitac.models.frames import load_training_data, rest_torques
    from unitac.robots import load_robot

    names = args.variants.split(",")
    for n in names:
        if n not in VARIANTS:
            raise SystemExit(f"unknown variant {n!r}; valid: {sorted(VARIANTS)}")
    data = load_training_data([args.dir / "data_instance0", args.dir / "data_instance1"])
    fr = data.frames
    tare = rest_torques(fr)
    robot = load_robot(data.robot)
    print(f"{data.robot}: {len(fr)} frames ({args.dir})")
    for split in args.splits.split(","):
        run_split(fr, tare, split, names, robot)


if __name__ == "__main__":
    main()
