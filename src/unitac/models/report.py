"""Reports: the paper's Table 1 as measured here beside the published numbers, per split, as
markdown + JSON, and accuracy-vs-ε curves as PNG (matplotlib, Agg backend)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..robots.builtin import SENSING_TARGETS
from .evaluate import Metrics


def _published() -> dict[str, dict[str, tuple[float, float]]]:
    """The paper's Table 1 (80/20 random frame split): method -> robot -> (acc % at ε = 12 cm,
    L2 cm), from the profiles of the robots the paper used."""
    from ..robots.profile import registered_profiles

    out: dict[str, dict[str, tuple[float, float]]] = {}
    for prof in registered_profiles():
        if prof.paper is None:
            continue
        for method, res in prof.paper.results.items():
            out.setdefault(method, {})[prof.name] = res
    return out


PUBLISHED: dict[str, dict[str, tuple[float, float]]] = _published()
METHOD_LABELS: dict[str, str] = {
    "knn-classifier": "KNN Classifier",
    "knn-regressor": "KNN Regressor",
    "paper-classification": "Classification",
    "paper-regression": "Regression",
    "model-based": "Model-based (CPF-style)",
    "unitac": "UniTac default (ours)",
}

Results = Mapping[str, Mapping[str, Metrics]]  # split -> method -> metrics


def _f(v: float, nd: int = 1) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{nd}f}"


def table_markdown(robot: str, results: Results) -> str:
    """One table per split: measured acc/L2 beside the published ones, and detection scores."""
    lines: list[str] = []
    for split, by_method in results.items():
        any_m = next(iter(by_method.values()), None)
        eps = any_m.eps_cm if any_m is not None else 12.0
        lines.append(
            f"**{robot}, split `{split}`** (acc within ε = {eps:.0f} cm; published = paper Table "
            "1, random split)"
        )
        lines.append("")
        lines.append(
            "| method | acc [%] | L2 [cm] | median L2 [cm] | published acc [%] | published L2 "
            "[cm] | contact precision [%] | recall [%] | test frames |"
        )
        lines.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        for method, m in by_method.items():
            pub = PUBLISHED.get(method, {}).get(robot)
            pa, pl = (f"{pub[0]:.1f}", f"{pub[1]:.1f}") if pub else ("", "")
            lines.append(
                f"| {METHOD_LABELS.get(method, method)} | {_f(m.acc)} | {_f(m.l2_cm)} | "
                f"{_f(m.l2_median_cm)} | {pa} | {pl} | "
                f"{_f(m.precision)} | {_f(m.recall)} | {m.n_frames} |"
            )
        lines.append("")
    return "\n".join(lines)


#: issue 11's targets for our method: late recall / precision [%], force [%] (L2 per split:
#: `SENSING_TARGETS`, kept with the built-in robots)
TARGET_RECALL, TARGET_PRECISION, TARGET_FORCE = 95.0, 98.0, 25.0


def sensing_markdown(robot: str, results: Results, *, method: str = "unitac") -> str:
    """Our method's whole-press and force numbers per split beside issue 11's targets: L2 over
    all contact frames and over frames >= 0.2 s after the press started, contact recall and
    precision on those frames, median force error (% of |f|)."""
    rows = [(s, bm[method]) for s, bm in results.items() if method in bm]
    if not rows:
        return ""
    tg = SENSING_TARGETS.get(robot, {})
    lines = [
        f"**{robot}, {METHOD_LABELS.get(method, method)}: whole press and force** (late = contact "
        f"frames 0.2 s or more after the press started; targets: L2 per split, recall >= "
        f"{TARGET_RECALL:.0f} % at precision >= {TARGET_PRECISION:.0f} % late, force <= "
        f"{TARGET_FORCE:.0f} % of |f| on `configuration`)",
        "",
        "| split | L2 [cm] | target [cm] | L2 late [cm] | recall late [%] | precision late [%] | "
        "force error median [% of abs f] |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for split, m in rows:
        t = tg.get(split)
        lines.append(
            f"| {split} | {_f(m.l2_cm)} | {_f(t) if t is not None else ''} | {_f(m.l2_late_cm)} | "
            f"{_f(m.recall_late)} | {_f(m.precision_late)} | {_f(m.force_err_median, 0)} |"
        )
    lines.append("")
    return "\n".join(lines)


def region_markdown(
    robot: str, results: Results, *, methods: tuple[str, ...] = ("paper-regression", "unitac")
) -> str:
    lines: list[str] = []
    for split, by_method in results.items():
        chosen = [m for m in methods if m in by_method and by_method[m].per_region]
        if not chosen:
            continue
        regions = sorted({r for m in chosen for r in by_method[m].per_region})
        lines.append(f"**{robot}, split `{split}`, per region** (L2 [cm] / acc [%])")
        lines.append("")
        lines.append(
            "| region | frames | " + " | ".join(METHOD_LABELS.get(m, m) for m in chosen) + " |"
        )
        lines.append("|---|---:|" + "---:|" * len(chosen))
        for r in regions:
            cells = []
            frames = 0
            for m in chosen:
                d = by_method[m].per_region.get(r)
                if d is None:
                    cells.append("")
                    continue
                frames = int(d["frames"])
                cells.append(f"{d['l2_cm']:.1f} / {d['acc']:.0f}")
            lines.append(f"| {r} | {frames} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def plot_curves(robot: str, split: str, by_method: Mapping[str, Metrics], path: str | Path) -> Path:
    """Accuracy [%] vs ε [cm] for every method on one split, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import io

    import matplotlib.pyplot as plt

    from ..data.writer import atomic_write_bytes

    path = Path(path)
    fig, ax = plt.subplots(figsize=(5.5, 3.8), dpi=110)
    for method, m in by_method.items():
        ax.plot(
            m.curve_eps_cm,
            m.curve_acc,
            label=METHOD_LABELS.get(method, method),
            lw=2 if method == "unitac" else 1.3,
        )
    ax.axvline(12.0, color="0.6", ls="--", lw=0.8)
    ax.set_xlabel("ε [cm]")
    ax.set_ylabel("accuracy within ε [%]")
    ax.set_title(f"{robot}: split {split}")
    ax.set_ylim(0, 100)
    ax.set_xlim(0, max(m.curve_eps_cm[-1] for m in by_method.values()) if by_method else 40)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return path


def write_report(
    out_dir: str | Path,
    robot: str,
    results: Results,
    *,
    header: str = "",
    meta: dict[str, Any] | None = None,
) -> tuple[Path, Path, list[Path]]:
    """report.md, report.json and accuracy_vs_eps_<split>.png in out_dir, each written
    atomically. out_dir must be absent, empty, an earlier report or a demo folder
    (`unitac.data.outputs.claim_output_dir`; else `OutputFolderError`)."""
    from ..data.outputs import claim_output_dir
    from ..data.writer import atomic_write_bytes

    out = claim_output_dir(out_dir, kind="report", accept=("demo",))
    pngs = [
        plot_curves(robot, s, bm, out / f"accuracy_vs_eps_{s}.png") for s, bm in results.items()
    ]
    md = [f"# UniTac results: {robot}", ""]
    if header:
        md += [header, ""]
    md += [table_markdown(robot, results), region_markdown(robot, results)]
    md += ["Curves: " + ", ".join(f"[{p.name}]({p.name})" for p in pngs), ""]
    md_path = out / "report.md"
    atomic_write_bytes(md_path, "\n".join(md).encode())
    doc = {
        "robot": robot,
        "meta": meta or {},
        "published": {k: v.get(robot) for k, v in PUBLISHED.items()},
        "splits": {s: {m: met.to_json() for m, met in bm.items()} for s, bm in results.items()},
    }
    js_path = out / "report.json"
    atomic_write_bytes(js_path, json.dumps(doc, indent=1, default=lambda o: None).encode())
    return md_path, js_path, pngs
