"""The refiner's settings on a demo's FR3 data: held-out L2 per split and training seed.

    .venv/bin/python benchmarks/refine_point.py runs/demo/fr3 --cache-root DIR
        [--seeds 0 1] [--epochs 30] [--splits configuration,instance,points]
        [--variant NAME=KEY:VALUE,KEY:VALUE ...]

Per seed, trains our method on each split as the demo does (cached in
``DIR/cache_s<seed>_e<epochs>``, names as `refine_compare.py`; the points split shares the
instance split's training frames, so one network serves both), then scores the same network
with its bundle's ``refine`` section replaced by each variant (`RefineConfig` fields over the
bundle's own), as `evaluate_bundle` scores a split: mean L2 [cm] over all contact frames, and
on frames 0.2 s or more into the press (late), and the median force error [% of |f|].
``main`` is the bundle's own section.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

from refine_compare import _with_refine, demo_context, train_cached
from refine_links import _value


def variants(specs: list[str]) -> dict[str, dict[str, Any]]:
    """``NAME=KEY:VALUE,KEY:VALUE`` -> {NAME: {KEY: VALUE}}."""
    out: dict[str, dict[str, Any]] = {"main": {}}
    for spec in specs:
        name, _, body = spec.partition("=")
        out[name] = {k: _value(v) for k, v in (kv.split(":") for kv in body.split(",") if kv)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--cache-root", type=Path, required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--splits", default="configuration,instance,points")
    ap.add_argument("--variant", nargs="*", default=[])
    args = ap.parse_args()
    from unitac.models.evaluate import evaluate_bundle
    from unitac.models.refine import RefineConfig
    from unitac.models.splits import make_split

    todo = variants(args.variant)
    print("| seed | split | variant | L2 [cm] | late [cm] | median [cm] | force err [%] |")
    print("|---|---|---|---:|---:|---:|---:|")
    for seed in args.seeds:
        _, fr, _, surface, tare, q_rest, ctx = demo_context(args.dir, epochs=args.epochs, seed=seed)
        cache = args.cache_root / f"cache_s{seed}_e{args.epochs}"
        cache.mkdir(parents=True, exist_ok=True)
        for split in args.splits.split(","):
            sp = make_split(fr, split, seed=0)
            te, ta, qr = fr.subset(sp.test), tare[sp.test], q_rest[sp.test]
            name = "points" if split == "instance" else split
            ours = train_cached("unitac", name, fr.subset(sp.train), ctx, cache)
            own = RefineConfig.from_json(ours.config["refine"])
            for vname, over in todo.items():
                b = _with_refine(ours, surface, replace(own, **over))
                m, _ = evaluate_bundle(b, te, tare=ta, q_rest=qr)
                print(
                    f"| {seed} | {split} | {vname} | {m.l2_cm:.2f} | {m.l2_late_cm:.2f} | "
                    f"{m.l2_median_cm:.2f} | {m.force_err_median:.1f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
