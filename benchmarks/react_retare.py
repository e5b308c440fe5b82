"""Touches missed after a body-moving action, with and without the tare refresh
(`SensorOptions.tare_refresh_s`, `unitac.runtime.tare.TareRefresh`): Spot react runs played the
way ``unitac react`` plays them (`benchmarks/react_diagnose.py`'s `run`), every frame recorded.

    .venv/bin/python benchmarks/react_retare.py --bundle DIR [--generate 20]
        [--scenario-seeds 300 301] [--seeds 3 4 5] [--instances 0 1] [--refresh 0 1.0]
        [--out OUT.json]

``--refresh 0`` is the tare as main takes it (once at the start and after each action), a
positive value the refresh window [s]. Per run and setting: right / missed / wrong, the touches
after the run's first action and how many of them got no touch event at all, and the tare's
offset from the rest before each touch (the sensor's tare minus the mean torque of the 0.3 s
before the touch; legs: max |.| over the 12 leg joints [Nm]), before and after that action.
Without ``--generate`` the shipped script ``examples/touches_spot.yaml`` runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import react_diagnose
from unitac.runtime.sensor_options import SensorOptions

N_LEG = 12


def _options(refresh: float | None, quiet: float, guard: float) -> Any:
    """`SensorOptions` for react_diagnose's `run`, with the refresh window `refresh` [s]."""

    def make(**kw: Any) -> SensorOptions:
        return SensorOptions(
            tare_refresh_s=refresh, tare_refresh_quiet_s=quiet, tare_refresh_guard_s=guard, **kw
        )

    return make


def one(args: argparse.Namespace, sc: int | None, seed: int, inst: int, refresh: float) -> dict:
    """One run: its counts, after-action misses and tare offsets (see the module doc)."""
    ns = argparse.Namespace(
        bundle=args.bundle,
        robot="spot_arm",
        script=react_diagnose.ROOT / "examples/touches_spot.yaml",
        generate=args.generate if sc is not None else 0,
        scenario_seed=sc,
        seed=seed,
        instance=inst,
        no_confidence=False,
        no_noise=False,
        pause=None,
        duration=None,
        rest_track_s=None,
        rest_quiet_s=SensorOptions().rest_quiet_s,
        trace=None,
    )
    react_diagnose.SensorOptions = _options(
        refresh if refresh > 0 else None, args.refresh_quiet, args.refresh_guard
    )  # type: ignore[attr-defined]
    sensors: list[Any] = []
    make_sensor = react_diagnose.calibrated_sensor

    def keep(*a: Any, **k: Any) -> Any:
        out = make_sensor(*a, **k)
        sensors.append(out[0])
        return out

    react_diagnose.calibrated_sensor = keep  # type: ignore[attr-defined]
    try:
        res, a, _, _ = react_diagnose.run(ns)
    finally:
        react_diagnose.calibrated_sensor = make_sensor  # type: ignore[attr-defined]
    t = a["t"]
    t_act = min((d.t for d in res.dispatched), default=np.inf)
    actions = [str(d.action) for d in res.dispatched]
    off_pre: list[float] = []
    off_post: list[float] = []
    after = no_event = 0
    for o in res.outcomes:
        pre = (t >= o.t_start - 0.3) & (t < o.t_start)
        if o.t_start > t_act:
            after += 1
            no_event += o.reason == "no touch event"
        if pre.any() and np.isfinite(a["tare"][pre][:, 0]).all():
            d = a["tare"][pre].mean(0) - a["tau"][pre].mean(0)
            (off_post if o.t_start > t_act else off_pre).append(float(np.abs(d[:N_LEG]).max()))
    c = res.counts
    return {
        "scenario_seed": sc,
        "seed": seed,
        "instance": inst,
        "refresh_s": refresh,
        "right": c["right"],
        "missed": c["missed"],
        "wrong": c["wrong"],
        "touches": c["touches"],
        "actions": actions,
        "after_action": after,
        "no_event_after_action": no_event,
        "refreshes": sensors[0].tare_refreshes,
        "no_event": sum(o.reason == "no touch event" for o in res.outcomes),
        "tare_off_before": off_pre,
        "tare_off_after": off_post,
    }


def _rng(v: list[float]) -> str:
    return f"{min(v):.2f}-{max(v):.2f} (med {np.median(v):.2f})" if v else "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundle", type=Path, required=True)
    ap.add_argument("--generate", type=int, default=20)
    ap.add_argument("--scenario-seeds", type=int, nargs="*", default=[300])
    ap.add_argument("--shipped", action="store_true", help="also the shipped script")
    ap.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5])
    ap.add_argument("--instances", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--refresh", type=float, nargs="+", default=[0.0, 1.0])
    ap.add_argument("--refresh-quiet", type=float, default=SensorOptions().tare_refresh_quiet_s)
    ap.add_argument("--refresh-guard", type=float, default=SensorOptions().tare_refresh_guard_s)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    scenarios: list[int | None] = list(args.scenario_seeds) + ([None] if args.shipped else [])
    rows = []
    print(
        "| scenario | seed | inst | refresh [s] | right | missed | wrong | actions | after the "
        "first action: touches / no event | tare off before [Nm] | after [Nm] | refreshes |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---|---:|---|---|---:|")
    for sc in scenarios:
        for seed in args.seeds:
            for inst in args.instances:
                for refresh in args.refresh:
                    r = one(args, sc, seed, inst, refresh)
                    rows.append(r)
                    print(
                        f"| {sc if sc is not None else 'shipped'} | {seed} | {inst} | {refresh} "
                        f"| {r['right']} | {r['missed']} | {r['wrong']} "
                        f"| {', '.join(r['actions']) or '-'} "
                        f"| {r['after_action']} / {r['no_event_after_action']} "
                        f"| {_rng(r['tare_off_before'])} | {_rng(r['tare_off_after'])} "
                        f"| {r['refreshes']} |",
                        flush=True,
                    )
    print("\n| refresh [s] | runs | right | missed | wrong | after an action: touches / no event |")
    print("|---:|---:|---:|---:|---:|---:|")
    for refresh in args.refresh:
        rs = [r for r in rows if r["refresh_s"] == refresh]
        s = {k: sum(r[k] for r in rs) for k in ("right", "missed", "wrong", "after_action")}
        ne = sum(r["no_event_after_action"] for r in rs)
        print(
            f"| {refresh} | {len(rs)} | {s['right']} | {s['missed']} | {s['wrong']} "
            f"| {s['after_action']} / {ne} |"
        )
    if args.out is not None:
        meta = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
        args.out.write_text(json.dumps({"args": meta, "runs": rows}, indent=1))


if __name__ == "__main__":
    main()
