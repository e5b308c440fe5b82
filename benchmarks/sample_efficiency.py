"""Sample efficiency: held-out L2 against the minutes of touching collected, both robots.

    .venv/bin/python benchmarks/sample_efficiency.py runs/demo --out docs/sample_efficiency.png

For each robot folder (``DIR/fr3``, ``DIR/spot_arm`` as `unitac demo` writes them), the
``configuration`` split of instance 0 (seed 0) is held out; the training part is cut to a
budget of touching time — whole recordings drawn at random (seeded) until their contact frames
reach the budget, each configuration's no-contact recordings always kept (they are the tare,
not touching) — and ``paper-regression`` and ``unitac`` are trained on it and scored on the
held-out configurations (mean L2 [cm] over contact frames). Budgets: 2, 5, 10 and 30 min and the
paper's (Spot 150 min, FR3 12 min); a budget above what the dataset holds is skipped (the
largest point is then "all of it"). Writes the PNG and a JSON beside it.

``--methods`` adds ``unitac-aug`` (ours with model-generated touches on a floating base too) and
``unitac-no-aug`` (ours without any) beside the two.
``--max-passes F``: a model is trained for at most F frame-passes (epochs × training frames),
so the large budgets get fewer epochs (at least 2); the JSON and the plot say which points did.
The paper-scale data: ``unitac collect --robot spot_arm --protocol paper`` (50 configurations,
60 Hz) and ``unitac collect --robot fr3 --protocol paper --configurations 100`` into
``DIR/<robot>/data_instance0``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

BUDGETS_MIN = (2.0, 5.0, 10.0, 30.0)
PAPER_MIN = {"spot_arm": 150.0, "fr3": 12.0}
METHODS = ("paper-regression", "unitac")
#: method label -> (trained method, TrainOptions overrides)
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "paper-regression": ("paper-regression", {}),
    "unitac": ("unitac", {}),
    "unitac-aug": ("unitac", {"augment_floating": True}),
    "unitac-no-aug": ("unitac", {"augment": 0}),
}


def _subset(frames: Any, idx: Any, minutes: float, rate: float, seed: int) -> Any:
    """Training indices within `minutes` of touching: random whole recordings (+ no-contact)."""
    tr = frames.subset(idx)
    eps = np.unique(tr.episode[tr.kind != "no_contact"])
    rng = np.random.default_rng(seed)
    order = rng.permutation(eps)
    budget = minutes * 60.0 * rate
    keep: list[int] = []
    total = 0
    for e in order:
        c = int(np.sum(tr.contact[tr.episode == e]))
        if total + c > budget and keep:
            break
        keep.append(int(e))
        total += c
    sel = np.isin(tr.episode, keep) | (tr.kind == "no_contact")
    return idx[sel], total / rate / 60.0


def run_robot(
    folder: Path,
    *,
    epochs: int,
    seed: int,
    methods: tuple[str, ...] = METHODS,
    max_passes: float = 0.0,
    only: tuple[str, ...] = (),
) -> dict[str, Any]:
    from unitac.models.evaluate import evaluate_bundle
    from unitac.models.frames import load_training_data, rest_postures, rest_torques
    from unitac.models.splits import make_split
    from unitac.models.train import TrainOptions, train
    from unitac.robots import load_robot

    data = load_training_data([folder / "data_instance0"])
    fr = data.frames
    robot = load_robot(data.robot)
    dt = np.diff(fr.t)
    rate = float(1.0 / np.median(dt[dt > 0]))  # frames per second of the recordings
    tare, q_rest = rest_torques(fr), rest_postures(fr)
    sp = make_split(fr, "configuration", seed=seed)
    te = fr.subset(sp.test)
    have = float(np.sum(fr.contact[sp.train])) / rate / 60.0
    budgets = [b for b in (*BUDGETS_MIN, PAPER_MIN.get(data.robot, 0.0)) if 0 < b < have]
    budgets.append(have)
    if only:  # a part of the curve (to run its points in parallel): minutes, "paper", "all"
        named = {"paper": PAPER_MIN.get(data.robot, -1.0), "all": have}
        want = [named[k] if k in named else float(k) for k in only]
        budgets = [b for b in budgets if any(abs(b - w) < 1e-9 for w in want)]
    # a variant that changes nothing for this robot is left out (the floating-base switch on a
    # fixed arm; "no augmentation" where the default already generates none)
    same = {"unitac-aug": not robot.floating_base, "unitac-no-aug": robot.floating_base}
    methods = tuple(m for m in methods if not same.get(m, False))
    out: dict[str, Any] = {
        "robot": data.robot,
        "available_min": have,
        "methods": list(methods),
        "points": [],
    }
    for b in sorted(set(budgets)):
        idx, minutes = _subset(fr, sp.train, b, rate, seed)
        ep = epochs
        if max_passes > 0:
            ep = max(2, min(epochs, int(max_passes // max(len(idx), 1))))
        row: dict[str, Any] = {"budget_min": b, "minutes": minutes, "epochs": ep, "seconds": {}}
        for label in methods:
            method, over = VARIANTS[label]
            t0 = time.perf_counter()
            bundle = train(
                method,
                fr.subset(idx),
                robot=robot,
                markers=data.markers,
                options=TrainOptions(epochs=ep, seed=seed, **over),
            )
            m, _ = evaluate_bundle(bundle, te, tare=tare[sp.test], q_rest=q_rest[sp.test])
            row[label] = m.l2_cm
            row["seconds"][label] = round(time.perf_counter() - t0, 1)
            print(
                f"{data.robot} {minutes:5.1f} min {label:17s} L2 {m.l2_cm:5.1f} cm "
                f"({ep} epochs, {len(idx)} frames, {time.perf_counter() - t0:.0f} s)",
                flush=True,
            )
        out["points"].append(row)
    return out


def plot(results: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5.5 * len(results), 4.2), squeeze=False)
    for ax, res in zip(axes[0], results, strict=True):
        mins = [p["minutes"] for p in res["points"]]
        styles = {
            "paper-regression": "o--",
            "unitac": "s-",
            "unitac-aug": "d-.",
            "unitac-no-aug": "^:",
        }
        for method in res.get("methods", METHODS):
            pts = [p for p in res["points"] if method in p]  # a variant may cover fewer points
            ax.plot(
                [p["minutes"] for p in pts], [p[method] for p in pts], styles[method], label=method
            )
        full = max(p.get("epochs", 0) for p in res["points"])
        for p in res["points"]:
            if p.get("epochs", full) < full:
                top = max(p[m] for m in res.get("methods", METHODS) if m in p)
                ax.annotate(
                    f"{p['epochs']} epochs",
                    (p["minutes"], top),
                    textcoords="offset points",
                    xytext=(0, 6),
                    ha="center",
                    fontsize=8,
                )
        ax.set_xscale("log")
        ax.set_xticks(mins)
        ax.set_xticklabels([f"{m:.1f}" if m < 10 else f"{m:.0f}" for m in mins], fontsize=8)
        ax.minorticks_off()
        ax.set_xlabel("minutes of touching (contact time in training)")
        ax.set_ylabel("mean L2, held-out configurations [cm]")
        paper = PAPER_MIN.get(res["robot"])
        title = (
            f"{res['robot']}: the training part holds {res['available_min']:.1f} min of touching"
        )
        title += f"\n(paper's budget {paper:.0f} min of recording)" if paper else ""
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.set_ylim(bottom=0)
        ax.legend()
    fig.suptitle(
        "held-out configurations, seed 0; a point marked 'N epochs' was trained for fewer than "
        "30 epochs (a cap on epochs x frames, --max-passes)",
        fontsize=8,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path, help="a demo output folder (holds fr3/ and spot_arm/)")
    ap.add_argument("--out", type=Path, default=Path("docs/sample_efficiency.png"))
    ap.add_argument("--robots", default="fr3,spot_arm")
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--methods", default=",".join(METHODS), help=f"of {list(VARIANTS)}")
    ap.add_argument("--max-passes", type=float, default=0.0, help="frame-passes cap (0: none)")
    ap.add_argument("--budgets", default="", help="only these points: e.g. 5,10 or 30,paper,all")
    ap.add_argument("--replot", action="store_true", help="only redraw from the JSON beside --out")
    args = ap.parse_args()
    if args.replot:
        results = json.loads(args.out.with_suffix(".json").read_text())
    else:
        methods = tuple(args.methods.split(","))
        results = [
            run_robot(
                args.dir / r,
                epochs=args.epochs,
                seed=args.seed,
                methods=methods,
                max_passes=args.max_passes,
                only=tuple(b for b in args.budgets.split(",") if b),
            )
            for r in args.robots.split(",")
        ]
    plot(results, args.out)
    args.out.with_suffix(".json").write_text(json.dumps(results, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
