"""Touches missed after a body-moving action, with main's tare and with this branch's: the
settled re-tare after an action (`TouchSensor.retare_settled`) and the refresh from still,
untouched windows (`SensorOptions.tare_refresh_s`, `unitac.runtime.tare.TareRefresh`). Spot
react runs played the way ``unitac react`` plays them (`benchmarks/react_diagnose.py`'s
`run`), every frame recorded.

    .venv/bin/python benchmarks/react_retare.py --bundle DIR [--generate 20]
        [--scenario-seeds 300 301] [--shipped] [--seeds 3 4 5] [--instances 0 1]
        [--configs main settle refresh both] [--pre-action sidepass [--pre-param KEY VALUE]]
        [--frames OUT.npz] [--out OUT.json]
    .venv/bin/python benchmarks/react_retare.py --from-outcomes A.json [B.json ...]

``--configs`` (`CONFIGS`): ``main`` re-tares after an action as at the start (a 0.5 s steady
window, at most 5 s); ``settle`` with a 1 s steady window, at most 8 s; ``refresh`` adds the
refresh only; ``both`` is this branch's ``unitac react``. Per run and setting: right / missed
/ wrong (and each wrong touch), the touches after the run's first action and how many of them
got no touch event at all, the tare's offset from the rest before each touch (the sensor's
tare minus the mean torque of the 0.3 s before the touch; legs: max |.| over the 12 leg joints
[Nm]), before and after that action, and the refreshes. ``--from-outcomes`` counts the
touches after an action and those with no touch event in `react_outcomes.py` JSON files.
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
from unitac.behaviors.actions import ActionSpec
from unitac.runtime.sensor_options import SensorOptions

N_LEG = 12


#: name -> (refresh window [s] or None, re-tare window after an action [s], its longest wait [s])
CONFIGS: dict[str, tuple[float | None, float, float]] = {
    "main": (None, 0.5, 5.0),  # main's tare: the after-action re-tare as the start's
    "settle": (None, 1.0, 8.0),  # the settled re-tare after an action
    "refresh": (0.5, 0.5, 5.0),  # the refresh only
    "both": (0.5, 1.0, 8.0),  # this branch's react default
}


def _options(config: str, quiet: float, guard: float) -> Any:
    """`SensorOptions` for react_diagnose's `run` with the tare setting `config` (`CONFIGS`)."""
    refresh, settle, settle_max = CONFIGS[config]

    def make(**kw: Any) -> SensorOptions:
        return SensorOptions(
            tare_refresh_s=refresh,
            tare_refresh_quiet_s=quiet,
            tare_refresh_guard_s=guard,
            retare_settle_s=settle,
            retare_settle_max_s=settle_max,
            **kw,
        )

    return make


def one(args: argparse.Namespace, sc: int | None, seed: int, inst: int, config: str) -> dict:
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
    react_diagnose.SensorOptions = _options(  # type: ignore[attr-defined]
        config, args.refresh_quiet, args.refresh_guard
    )
    sensors: list[Any] = []
    make_sensor = react_diagnose.calibrated_sensor

    def keep(*a: Any, **k: Any) -> Any:
        out = make_sensor(*a, **k)
        sensors.append(out[0])
        return out

    play = react_diagnose.run_scenario
    t_pre: list[float] = []

    def play_after_action(
        sim: Any, sensor: Any, dispatcher: Any, executor: Any, *a: Any, **k: Any
    ) -> Any:
        # the body-moving action first, as if a touch had asked for it; the scenario's re-tare
        # after it and its wait for the robot to be still are the ones of a decided action
        t_pre.append(float(sim.data.time))
        executor.start(ActionSpec(args.pre_action, dict(args.pre_param)), t_pre[0])
        return play(sim, sensor, dispatcher, executor, *a, **k)

    react_diagnose.calibrated_sensor = keep  # type: ignore[attr-defined]
    if args.pre_action:
        react_diagnose.run_scenario = play_after_action  # type: ignore[attr-defined]
    try:
        res, a, _, _ = react_diagnose.run(ns)
    finally:
        react_diagnose.calibrated_sensor = make_sensor  # type: ignore[attr-defined]
        react_diagnose.run_scenario = play  # type: ignore[attr-defined]
    if args.frames is not None:  # every frame of the last run (react_diagnose's arrays)
        np.savez_compressed(args.frames, **a)
    t = a["t"]
    t_act = min([d.t for d in res.dispatched] + t_pre, default=np.inf)
    actions = [f"(first) {args.pre_action}"] * bool(t_pre) + [str(d.action) for d in res.dispatched]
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
        "config": config,
        "right": c["right"],
        "missed": c["missed"],
        "wrong": c["wrong"],
        "touches": c["touches"],
        "actions": actions,
        "after_action": after,
        "no_event_after_action": no_event,
        "refreshes": sensors[0].tare_refreshes,
        "refreshes_in_touch": _refreshes_in_touch(a, CONFIGS[config][0] or 0.0, args.refresh_guard),
        "wrong_touches": [
            f"#{o.index + 1} {o.target} -> {o.action} (p {o.confidence:.2f}, t {o.t_start:.1f} s)"
            for o in res.outcomes
            if o.outcome == "wrong"
        ],
        "no_event": sum(o.reason == "no touch event" for o in res.outcomes),
        "tare_off_before": off_pre,
        "tare_off_after": off_post,
    }


def _refreshes_in_touch(a: dict[str, Any], window_s: float, guard_s: float) -> int:
    """Refreshes (tare changes between two tared frames) whose window, the `window_s` [s]
    before the last `guard_s` [s] (the tare is the window's mean), holds a frame where the
    simulator applied a touch force: touches taken into the tare."""
    t, tare, touch = a["t"], a["tare"], np.isfinite(a["p_true"][:, 0])
    ok = np.isfinite(tare[:, 0])
    changed = np.zeros(ok.shape, bool)
    changed[1:] = ok[1:] & ok[:-1] & np.any(np.abs(np.diff(tare, axis=0)) > 1e-12, axis=1)
    bad = 0
    for k in np.flatnonzero(changed):
        w = (t >= t[k] - guard_s - window_s - 0.02) & (t <= t[k] - guard_s)
        bad += bool(np.any(touch & w))
    return bad


def _rng(v: list[float]) -> str:
    return f"{min(v):.2f}-{max(v):.2f} (med {np.median(v):.2f})" if v else "-"


def from_outcomes(paths: list[Path]) -> None:
    """Per `benchmarks/react_outcomes.py` JSON: right / missed / wrong, and the touches that
    follow an action in their run (by the last action before them) with how many of them got
    no touch event at all."""
    print("| outcomes | right | missed | wrong | after an action: touches / no event | by action |")
    print("|---|---:|---:|---:|---:|---|")
    for p in paths:
        runs = json.loads(p.read_text())["runs"]
        c = {k: sum(r["counts"][k] for r in runs) for k in ("right", "missed", "wrong")}
        by: dict[str, list[int]] = {}
        for r in runs:
            last: str | None = None
            for o in r["touches"]:
                if last is not None:
                    n = by.setdefault(last, [0, 0])
                    n[0] += 1
                    n[1] += o["reason"] == "no touch event"
                if o["action"] is not None:
                    last = str(o["action"]).split("(")[0]
        tot = [sum(v[0] for v in by.values()), sum(v[1] for v in by.values())]
        per = ", ".join(f"{k} {v[0]}/{v[1]}" for k, v in sorted(by.items()))
        print(
            f"| {p} | {c['right']} | {c['missed']} | {c['wrong']} | {tot[0]} / {tot[1]} | {per} |"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundle", type=Path)
    ap.add_argument(
        "--from-outcomes",
        type=Path,
        nargs="+",
        help="only count, in these react_outcomes.py JSON files (no runs)",
    )
    ap.add_argument("--generate", type=int, default=20)
    ap.add_argument("--scenario-seeds", type=int, nargs="*", default=[300])
    ap.add_argument("--shipped", action="store_true", help="also the shipped script")
    ap.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5])
    ap.add_argument("--instances", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--configs", nargs="+", default=["main", "both"], choices=sorted(CONFIGS))
    ap.add_argument("--refresh-quiet", type=float, default=SensorOptions().tare_refresh_quiet_s)
    ap.add_argument("--refresh-guard", type=float, default=SensorOptions().tare_refresh_guard_s)
    ap.add_argument("--pre-action", help="a Spot action run before the first touch (e.g. sidepass)")
    ap.add_argument(
        "--pre-param",
        nargs=2,
        action="append",
        default=[],
        metavar=("KEY", "VALUE"),
        help="a parameter of --pre-action (e.g. direction right)",
    )
    ap.add_argument("--frames", type=Path, help="save the last run's frames (npz)")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    if args.from_outcomes:
        from_outcomes(args.from_outcomes)
        return
    if args.bundle is None:
        ap.error("--bundle is required (or --from-outcomes)")
    scenarios: list[int | None] = list(args.scenario_seeds) + ([None] if args.shipped else [])
    rows = []
    print(
        "| scenario | seed | inst | tare | right | missed | wrong | actions | after the "
        "first action: touches / no event | tare off before [Nm] | after [Nm] | refreshes |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---|---:|---|---|---:|")
    for sc in scenarios:
        for seed in args.seeds:
            for inst in args.instances:
                for config in args.configs:
                    r = one(args, sc, seed, inst, config)
                    rows.append(r)
                    print(
                        f"| {sc if sc is not None else 'shipped'} | {seed} | {inst} | {config} "
                        f"| {r['right']} | {r['missed']} | {r['wrong']} "
                        f"| {', '.join(r['actions']) or '-'} "
                        f"| {r['after_action']} / {r['no_event_after_action']} "
                        f"| {_rng(r['tare_off_before'])} | {_rng(r['tare_off_after'])} "
                        f"| {r['refreshes']} ({r['refreshes_in_touch']} in a touch) |",
                        flush=True,
                    )
                    for w in r["wrong_touches"]:
                        print(f"  wrong: {w}")
    print("\n| tare | runs | right | missed | wrong | after an action: touches / no event |")
    print("|---:|---:|---:|---:|---:|---:|")
    for config in args.configs:
        rs = [r for r in rows if r["config"] == config]
        s = {k: sum(r[k] for r in rs) for k in ("right", "missed", "wrong", "after_action")}
        ne = sum(r["no_event_after_action"] for r in rs)
        print(
            f"| {config} | {len(rs)} | {s['right']} | {s['missed']} | {s['wrong']} "
            f"| {s['after_action']} / {ne} |"
        )
    if args.out is not None:
        meta = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
        args.out.write_text(json.dumps({"args": meta, "runs": rows}, indent=1))


if __name__ == "__main__":
    main()
