"""A standing robot's refiner gates on a demo's data: held-out L2 per split (issue 11, s19 H2).

    .venv/bin/python benchmarks/refine_gates_l2.py runs/demo/spot_arm --cache-root DIR \\
        [--seed 0] [--epochs 30] [--splits configuration,instance,points] \\
        [--variant NAME=KEY:VALUE,KEY:VALUE ...]

Trains our method on each split as the demo does (`refine_compare.train_cached`, cached in
``DIR/cache_s<seed>_e<epochs>``; the points split shares the instance split's network), then
scores the same network with each variant of its refiner, as `evaluate_bundle` scores a
split: mean L2 [cm] over all contact frames, on frames 0.2 s or more into the press (late),
the median, and the share of the contact frames the physics refined. A variant's keys are
`RefineConfig` fields over the bundle's own, and ``spread`` (the floating refiner's spread
gate, `unitac.models.refine_floating.SPREADS`) written to its ``refine_floating`` section.
``main`` is the bundle as trained.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

from refine_compare import _with_refine, demo_context, train_cached
from refine_point import variants


def _variant_bundle(ours: Any, surface: Any, over: dict[str, Any]) -> Any:
    """`ours` with its ``refine`` section overridden by `over` (``spread`` goes to the
    ``refine_floating`` section)."""
    from unitac.models.bundle import Bundle
    from unitac.models.refine import RefineConfig

    over = dict(over)
    spread = over.pop("spread", None)
    own = RefineConfig.from_json(ours.config["refine"])
    b = _with_refine(ours, surface, replace(own, **over))
    if spread is None:
        return b
    config = dict(b.config)
    config["refine_floating"] = dict(config["refine_floating"], spread=str(spread))
    return Bundle(config, b.tensors)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--cache-root", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--splits", default="configuration,instance,points")
    ap.add_argument("--variant", nargs="*", default=[])
    args = ap.parse_args()
    from unitac.models.evaluate import evaluate_bundle
    from unitac.models.splits import make_split

    todo = variants(args.variant)
    print("| split | variant | L2 [cm] | late [cm] | median [cm] | force error, median [%] |")
    print("|---|---|---:|---:|---:|---:|")
    _, fr, _, surface, tare, q_rest, ctx = demo_context(
        args.dir, epochs=args.epochs, seed=args.seed
    )
    cache = args.cache_root / f"cache_s{args.seed}_e{args.epochs}"
    cache.mkdir(parents=True, exist_ok=True)
    for split in args.splits.split(","):
        sp = make_split(fr, split, seed=0)
        te, ta, qr = fr.subset(sp.test), tare[sp.test], q_rest[sp.test]
        name = "points" if split == "instance" else split
        ours = train_cached("unitac", name, fr.subset(sp.train), ctx, cache)
        for vname, over in todo.items():
            b = _variant_bundle(ours, surface, over)
            m, _ = evaluate_bundle(b, te, tare=ta, q_rest=qr)
            print(
                f"| {split} | {vname} | {m.l2_cm:.2f} | {m.l2_late_cm:.2f} | "
                f"{m.l2_median_cm:.2f} | {m.force_err_median:.0f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
