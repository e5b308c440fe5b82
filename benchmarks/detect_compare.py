"""Contact detection alone (our method's tare-norm detector, no network): frame-level recall and
precision on a demo's held-out splits, for detector variants.

    .venv/bin/python benchmarks/detect_compare.py runs/demo/spot_arm runs/demo/fr3
        [--splits configuration,instance,points] [--variants main,default]

Per robot folder (``data_instance0`` + ``data_instance1``, as the demo's tables use) and split,
the detector is fitted on the training part exactly as `unitac train` fits it
(`unitac.models.methods.unitac.fit_press_detector`) and run causally per recording over the
held-out part (`unitac.runtime.press.press_batch`, what the live sensor computes); contact iff
p > 0.5. Printed: recall and precision over all frames, and "late" (issue 11's target): recall
on contact frames 0.2 s or more after their press started, precision over those and every
no-contact frame (as `unitac.models.evaluate.score`); then the fitted threshold and release.
Seconds: the fit's wall time. Variants: ``main`` (session 12's default: per joint, no
hysteresis, no drop or ring), ``default`` (this code's: drop and ring on floating bases, no
hysteresis, the subspace score on fixed bases), ``per joint`` (default, per-joint score),
``rebound`` (drop and ring on any robot), ``fitted release``
(default + the release fitted), ``release only`` (the release fitted, no drop or ring),
``release X`` (fixed), ``subspace`` (whitened signal-subspace score; on a floating base without
the stance's internal foot forces), ``subspace with stance`` (with them, as before session 15).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

VARIANTS: dict[str, dict[str, Any]] = {
    "main": {"press_release": 1.0, "press_rebound": False, "detector_subspace": False},
    "default": {},
    "per joint": {"detector_subspace": False},
    "rebound": {"press_rebound": True},
    "fitted release": {"press_release": None},
    "release only": {"press_release": None, "press_rebound": False},
    "release 0.8": {"press_release": 0.8},
    "release 0.6": {"press_release": 0.6},
    "release 0.4": {"press_release": 0.4},
    "subspace": {"detector_subspace": True},
    "subspace main": {"detector_subspace": True, "press_release": 1.0},
    "subspace with stance": {"detector_subspace": True, "detector_stance": False},
}


def detection(contact: Any, late: Any, hit: Any) -> tuple[float, float, float, float]:
    """(recall, precision, late recall, late precision) [%] of detections hit (N,) against
    contact (N,) and the late contact frames late (N,) (see the module docstring)."""
    tp = float(np.sum(hit & contact))
    fp = float(np.sum(hit & ~contact))
    tp_l = float(np.sum(hit & late))
    rec = 100.0 * tp / max(float(contact.sum()), 1.0)
    prec = 100.0 * tp / (tp + fp) if tp + fp > 0 else float("nan")
    rec_l = 100.0 * tp_l / max(float(late.sum()), 1.0)
    prec_l = 100.0 * tp_l / (tp_l + fp) if tp_l + fp > 0 else float("nan")
    return rec, prec, rec_l, prec_l


def run_split(
    fr: Any, tare: Any, split: str, names: list[str], *, floating: bool, robot: Any
) -> None:
    """Fit and score every variant on one split (prints one table row each); floating: the
    robot has a floating base, robot: its model (as `unitac train` passes them)."""
    from unitac.models.evaluate import late_contact
    from unitac.models.methods.base import BundleParts
    from unitac.models.methods.unitac import UnitacConfig, fit_press_detector
    from unitac.models.splits import make_split
    from unitac.runtime.press import press_batch

    sp = make_split(fr, split, seed=0)
    tr, te = fr.subset(sp.train), fr.subset(sp.test)
    late = late_contact(te)
    for name in names:
        t0 = time.perf_counter()
        parts = BundleParts()
        cfg = UnitacConfig(**VARIANTS[name])
        press, _ = fit_press_detector(
            tr, tare[sp.train], cfg, parts, floating=floating, robot=robot
        )
        fit_s = time.perf_counter() - t0
        det = parts.sections["detector"]
        _, z = press_batch(
            te.tau,
            tare[sp.test],
            te.t,
            sigma=parts.tensors["detector.sigma"],
            threshold=float(det["threshold"]),
            spec=press,
            episode=te.episode,
            proj=parts.tensors.get("detector.proj"),
        )
        hit = z > float(det["threshold"])
        rec, prec, rec_l, prec_l = detection(te.contact, late, hit)
        print(
            f"| {split} | {name} | {rec:.1f} | {prec:.1f} | {rec_l:.1f} | {prec_l:.1f} | "
            f"{float(det['threshold']):.2f} | {press.release:g} | rank {det.get('rank', 0)}, "
            f"smooth {press.smooth_s:g} s | {fit_s:.1f} |",
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", type=Path, nargs="+")
    ap.add_argument("--splits", default="configuration,instance,points")
    ap.add_argument("--variants", default="main,default")
    args = ap.parse_args()
    from unitac.models.frames import load_training_data, rest_torques
    from unitac.robots import load_robot

    names = args.variants.split(",")
    for n in names:
        if n not in VARIANTS:
            raise SystemExit(f"unknown variant {n!r}; valid: {sorted(VARIANTS)}")
    for d in args.dirs:
        data = load_training_data([d / "data_instance0", d / "data_instance1"])
        fr = data.frames
        tare = rest_torques(fr)
        robot = load_robot(data.robot)
        floating = robot.floating_base
        print(f"\n{data.robot}: {len(fr)} frames ({d})")
        print(
            "| split | variant | recall | precision | recall late | precision late | threshold "
            "| release | score | fit [s] |"
        )
        print("|---|---|---:|---:|---:|---:|---:|---:|---|---:|")
        for split in args.splits.split(","):
            run_split(fr, tare, split, names, floating=floating, robot=robot)


if __name__ == "__main__":
    main()
