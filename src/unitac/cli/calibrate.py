"""``unitac calibrate``: measure a bundle's errors on held-out touches and store them in it.

The calibration is what lets a robot know how sure a touch is (`unitac react` acts only on
region probabilities of at least the map's ``min_confidence``). Give recordings the bundle did
not train on: ``--select held-out`` (default) keeps the ``point`` recordings of instance 0,
touches at non-marker points, which the demo's bundle never sees; ``--calib-only DIR...``
adds every recording of calibration-only datasets. What the demo calibrates its bundle with:

    unitac calibrate runs/demo/fr3/bundle --data runs/demo/fr3/data_instance0 \
        --calib-only runs/demo/fr3/data_instance0_calib

With ``--calib-only``, a bundle that refines also gets its physics region confidence and the
press-level calibration of the dispatcher's decision (``decision_map``, for the region map
``--map`` or the built-in one; opt-in with ``--decision-map``), both fitted on those touches.

``--check DIR...`` then measures how well calibrated the region probabilities are on other
held-out recordings (e.g. another robot instance), with the robot's region map (``--map``),
and replays the dispatcher on their presses, with the raw gate and through the decision map.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..data.outputs import check_output_file, json_has_keys, write_output_text
from ..errors import ConfigError


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "calibrate",
        help="store a bundle's held-out errors in it (region confidence for `unitac react`)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("bundle", metavar="BUNDLE", help="trained bundle folder")
    p.add_argument("--data", metavar="DIR", nargs="+", required=True, help="dataset folders")
    p.add_argument(
        "--select",
        choices=("held-out", "all"),
        default="held-out",
        help="held-out: instance 0's point recordings (default); all: every recording given",
    )
    p.add_argument(
        "--calib-only",
        metavar="DIR",
        nargs="+",
        default=[],
        help="datasets of calibration-only touches, every recording kept (the demo's "
        "data_instance0_calib: random points of the whole surface)",
    )
    p.add_argument(
        "--out", metavar="DIR", help="write the calibrated bundle here (default: in place)"
    )
    p.add_argument(
        "--k",
        type=int,
        help="neighbours per estimate (default: 1.25 sqrt(pairs), at least 16; 48 for ~1450 pairs)",
    )
    p.add_argument(
        "--no-physics",
        action="store_true",
        help="do not fit the physics region confidence (bundles that refine, with --calib-only)",
    )
    p.add_argument(
        "--veto",
        type=float,
        default=0.0,
        metavar="P",
        help="with the physics confidence: never act on a region the physics over the whole "
        "surface gives less than P (e.g. 0.01; its temperature fitted on the calibration-only "
        "touches, or off where that is unsafe; default 0: no veto)",
    )
    p.add_argument(
        "--certainty",
        action="store_true",
        help="with the physics confidence: also choose the residual transfer's neighbours by "
        "how certain each estimate is (the refiner's posterior spread; its scale fitted on the "
        "calibration-only touches, 0 where no scale is safer; off by default)",
    )
    p.add_argument(
        "--physics-weight-by-certainty",
        action="store_true",
        help="with the physics confidence: mix the physics at a larger weight where the "
        "refiner's posterior is tight (a two-step weight by its spread, fitted on the "
        "calibration-only touches, kept only where it adds no wrong press; off by default)",
    )
    p.add_argument(
        "--log-pool",
        action="store_true",
        help="with the physics confidence: where the refiner chose a point, combine it with the "
        "residual transfer as independent evidence (p ∝ p_res^a p_phys^b, fitted on the "
        "calibration-only touches, kept only where it adds no wrong press; off by default: "
        "the linear mixture)",
    )
    p.add_argument(
        "--decision-map",
        action="store_true",
        help="also fit the press-level calibration of the dispatcher's decision (with the "
        "physics confidence, on the same calibration-only touches, for --map; off by default: "
        "on the demo's data it cost FR3 4 right actions and removed no wrong one, "
        "docs/behaviors.md)",
    )
    p.add_argument(
        "--decision-z",
        type=float,
        default=None,
        metavar="Z",
        help="the decision map's Wilson lower bound per knot, in standard errors (>= 0; "
        "default 0: the isotonic fit itself)",
    )
    p.add_argument(
        "--decision-uncapped",
        action="store_true",
        help="let the decision map be surer than the frame-level p (default: the gate reads "
        "min(p, g(p)), only ever more cautious than p)",
    )
    p.add_argument(
        "--cells",
        type=int,
        nargs="?",
        const=64,
        default=None,
        metavar="K",
        help="also train the surface-cell classifier (K cells, default 64) on the non-point "
        "recordings of --cells-data and pool it with the physics confidence if that acts "
        "wrongly on no more, and rightly on no fewer, calibration-only presses (else "
        "decisions as before; `unitac demo` fits it where the bundle trains on generated "
        "frames; docs/behaviors.md, session 19)",
    )
    p.add_argument(
        "--cells-data", metavar="DIR", nargs="+", help="the bundle's training recordings (--data)"
    )
    p.add_argument("--check", metavar="DIR", nargs="+", help="recordings to measure reliability on")
    p.add_argument("--map", metavar="YAML", help="region map for --check (default: built-in)")
    p.add_argument("--json", metavar="PATH", help="write the reliability report as JSON")
    p.set_defaults(func=run)


#: what a --json reliability report holds (so that an earlier one may be replaced)
_is_report = json_has_keys("n", "ece", "ms_per_estimate", "data", "map")


def run(args: argparse.Namespace) -> int:
    from ..runtime.confidence import calibrate_bundle

    if args.k is not None and args.k < 1:
        raise ConfigError(f"--k must be >= 1, got {args.k}", field="k")
    if not 0.0 <= args.veto < 1.0:
        raise ConfigError(f"--veto must be in [0, 1), got {args.veto}", field="veto")
    check_decision_args(args)
    if args.cells is not None and (args.cells < 1 or not args.calib_only):
        raise ConfigError("--cells K needs K >= 1 and --calib-only touches", field="--cells")
    if args.log_pool and args.physics_weight_by_certainty:
        raise ConfigError(
            "--log-pool and --physics-weight-by-certainty: choose one", field="--log-pool"
        )
    if args.json:  # before the work: replace only an earlier reliability report
        check_output_file(args.json, kind="a reliability report", is_ours=_is_report)
    check_inputs(args)
    path, cal = calibrate_bundle(
        args.bundle,
        args.data,
        out=args.out,
        select=args.select,
        k=args.k,
        calib_only=args.calib_only,
    )
    err = cal.errors_m
    _physics(path, args)
    _cells(path, args)
    print(
        f"unitac calibrate: {cal.p_est.shape[0]} held-out estimates from "
        f"{np.unique(cal.episode).size} recordings (k = {cal.k}); "
        f"error median {100 * np.median(err):.1f} cm, "
        f"90th percentile {100 * np.percentile(err, 90):.1f} cm -> {path}"
    )
    if args.check:
        rep = check(path, args.check, map_path=args.map)
        print_reliability(rep)
        if args.json:
            write_output_text(
                args.json,
                json.dumps(rep, indent=1),
                kind="a reliability report",
                is_ours=_is_report,
            )
    return 0


def check_decision_args(args: argparse.Namespace) -> None:
    """The decision-map options make sense together (before any work)."""
    z = args.decision_z
    if z is not None and (not np.isfinite(z) or z < 0):
        raise ConfigError(f"must be a finite number >= 0, got {z}", field="--decision-z")
    for name, given in (
        ("--decision-z", z is not None),
        ("--decision-uncapped", args.decision_uncapped),
    ):
        if given and not args.decision_map:
            raise ConfigError("only applies with --decision-map", field=name)
    if args.map and not args.check and not args.calib_only:
        raise ConfigError(
            "only applies with --check DIR (the region map of the reliability check) or "
            "--calib-only DIR (the map the decision is calibrated for)",
            field="--map",
        )


def check_inputs(args: argparse.Namespace) -> None:
    """Before the bundle is calibrated (it is written, in place by default): every --data and
    --check dataset is of the bundle's robot, and the --check region map loads and fits it."""
    from ..behaviors.regions import builtin_region_map, load_region_map
    from ..data.loader import read_dataset_json
    from ..models.bundle import Bundle
    from ._common import check_same_robot

    bundle = Bundle.load(args.bundle)
    for folder in [*args.data, *args.calib_only, *(args.check or [])]:
        meta = read_dataset_json(folder)
        check_same_robot(
            bundle.robot_name,
            bundle.joint_names,
            str(meta.get("robot", "")),
            list(meta.get("joint_names") or []),
            what="bundle",
            other=f"dataset {folder}",
            path=args.bundle,
        )
    if args.check or args.map:
        robot = bundle.robot_model()
        rmap = load_region_map(args.map) if args.map else builtin_region_map(robot.name)
        rmap.bind(robot)


def _physics(path: Path, args: argparse.Namespace) -> None:
    """Fit the physics region confidence of a bundle that refines on the calibration-only
    touches and store it (`unitac.behaviors.physics_confidence`); else drop a stale one."""
    from ..behaviors import decision_map as dm
    from ..behaviors import physics_confidence as pc
    from ..behaviors.regions import builtin_region_map, load_region_map
    from ..models.bundle import Bundle
    from ..models.frames import load_training_data

    b = Bundle.load(path)
    if b.config.get("refine") is None or not args.calib_only or args.no_physics:
        stale = [b.config.pop(k, None) for k in (pc.CONFIG_KEY, dm.CONFIG_KEY)]
        if any(x is not None for x in stale):
            b.save(path)  # the residuals changed: an earlier fit is stale
        return
    robot = b.robot_model()
    rmap = load_region_map(args.map) if args.map else builtin_region_map(robot.name)
    frames = load_training_data(list(args.calib_only)).frames
    z = dm.DEFAULT_Z if args.decision_z is None else float(args.decision_z)
    try:
        fit = pc.fit_confidence(
            b,
            rmap.bind(robot),
            frames,
            decision=args.decision_map,
            decision_z=z,
            decision_cap=not args.decision_uncapped,
            veto=args.veto,
            certainty=args.certainty,
            weight_by_certainty=args.physics_weight_by_certainty,
            log_pool=args.log_pool,
        )
    except ConfigError as e:  # e.g. touches in one configuration only
        print(f"unitac calibrate: physics confidence not fitted ({e})")
        stale = [b.config.pop(k, None) for k in (pc.CONFIG_KEY, dm.CONFIG_KEY)]
        if any(x is not None for x in stale):
            b.save(path)
        return
    cfg, rep = fit.physics, fit.report
    pc.store(b, cfg, rep)
    b.config.pop(dm.CONFIG_KEY, None)
    if fit.decision is not None:
        fit.decision.store(b)
    b.save(path)
    print(
        f"unitac calibrate: physics confidence fitted on {rep['frames']} held-out estimates "
        f"({rep['used']} refined): temperature {cfg.temperature:g}, weight {cfg.weight:g} "
        f"(log loss {rep['log_loss']:.3f})"
    )
    if cfg.tight_weight is not None:
        print(
            f"unitac calibrate: physics weight {cfg.tight_weight:g} where the posterior's log "
            f"spread is <= {cfg.tight_certainty:g}"
        )
    if args.log_pool:
        print(f"unitac calibrate: {describe_pool(cfg, rep.get('log_pool') or {})}")
    if fit.decision is not None:
        print(f"unitac calibrate: {describe_decision(fit.decision)}")
    elif args.decision_map:
        print(f"unitac calibrate: decision not calibrated ({rep.get('decision_map')})")


def _cells(path: Path, args: argparse.Namespace) -> None:
    """With --cells, the surface-cell classifier (`unitac.cells_fit`); else drop a stale one."""
    from ..models.bundle import Bundle

    if args.cells is None:
        b = Bundle.load(path)
        if b.config.pop("cells", None) is not None:
            for k in [k for k in b.tensors if k.startswith("cells.")]:
                del b.tensors[k]
            b.save(path)  # the pool was fitted on the earlier residuals
        return
    from ..behaviors.regions import builtin_region_map, load_region_map
    from ..cells_fit import fit_cells

    name = Bundle.load(path).robot_model().name
    rmap = load_region_map(args.map) if args.map else builtin_region_map(name)
    data = args.cells_data or args.data
    rep = fit_cells(path, data=data, calib_only=args.calib_only, rmap=rmap, cells=args.cells)
    pool = rep["pool"]
    how = "not pooled (no pool as safe)" if pool is None else f"pooled a {pool['a']}, b {pool['b']}"
    print(
        f"unitac calibrate: {rep['cells']} surface cells, temperature {rep['temperature']:g} "
        f"(top-1 {rep['top1']:.2f} on {rep['frames']} held-out frames), {how}, "
        f"{rep['seconds']:.0f} s"
    )


def describe_pool(cfg: Any, rep: dict[str, Any]) -> str:
    """One line on the log pool's fit (`unitac.behaviors.physics_confidence.fit_log_pool`)."""
    lin = rep.get("linear", {})
    gates = "/".join(f"{g:g}" for g in rep.get("gates", []))
    if cfg.pool != "log":
        return (
            f"log pool not kept: none of {len(rep.get('replayed', []))} pools of less log loss "
            f"acts wrongly on no more calibration presses than the linear one "
            f"(wrong at {gates}: {lin.get('wrong')})"
        )
    got = rep["replayed"][-1]
    return (
        f"log pool a {cfg.pool_residual:g}, b {cfg.pool_physics:g}, temperature "
        f"{cfg.pool_temperature:g}, floor {cfg.pool_floor:g} (log loss {lin.get('log_loss')} -> "
        f"{got['log_loss']}; calibration presses at {gates}: wrong {lin.get('wrong')} -> "
        f"{got['wrong']}, right {lin.get('right')} -> {got['right']})"
    )


def describe_decision(d: Any) -> str:
    """One line on a `DecisionMap`: its presses and the raw p each usual gate needs."""
    fit = d.fit or {}
    need = ", ".join(
        f"{g:g} at p >= {'-' if t is None else f'{t:.2f}'}"
        for g in (0.8, 0.9, 0.95)
        for t in [d.threshold(g)]
    )
    return (
        f"decision calibrated on {fit.get('presses', '?')} held-out presses for map "
        f"{d.map_name} (z {fit.get('z', '?')}{', capped at p' if d.cap else ''}): acts {need}"
    )


def check(bundle: str | Path, data: list[str], *, map_path: str | None = None) -> dict[str, Any]:
    """Reliability of the calibrated region probabilities on held-out recordings `data`, on
    the frames the dispatcher decides on (6 per press for the reliability table, every one for
    the replayed decisions, `press_decisions`)."""
    from ..behaviors import physics_confidence as pc
    from ..behaviors.confidence import RegionConfidence, check_pairs, true_regions
    from ..behaviors.regions import builtin_region_map, load_region_map
    from ..models.bundle import Bundle
    from ..models.frames import load_training_data
    from ..runtime.confidence import Calibration, stream_pairs

    b = Bundle.load(bundle)
    cal = Calibration.from_bundle(b)
    if cal is None:
        raise ConfigError(f"bundle {bundle} has no calibration", field="calibration")
    robot = b.robot_model()
    rmap = load_region_map(map_path) if map_path else builtin_region_map(robot.name)
    cls = rmap.bind(robot)
    conf = RegionConfidence(cls, cal)
    phys = b.config.get(pc.CONFIG_KEY) is not None and b.config.get("refine") is not None
    pairs = stream_pairs(
        b, load_training_data(data).frames, per_recording=1_000_000, posterior=phys
    )
    t0 = time.perf_counter()
    probs = None
    if phys and pairs.posterior is not None:
        cfg = pc.PhysicsConfig.from_json(b.config[pc.CONFIG_KEY])
        pconf = pc.PhysicsConfidence(
            cls, conf, labels=pc.candidate_labels(b), source=lambda p: None, config=cfg
        )
        probs = [
            pconf.probs_of(post, p, q)
            for post, p, q in zip(pairs.posterior, pairs.p_est, pairs.q, strict=True)
        ]
    if probs is None:
        probs = [conf.region_probs(p, q) for p, q in zip(pairs.p_est, pairs.q, strict=True)]
    from ..cells_fit import pooled_probs

    probs, cells = pooled_probs(b, cls, pairs, load_training_data(data).frames, probs)
    rep = check_pairs(conf, pairs, sustain_s=rmap.dispatch.sustain_s, probs=probs)
    rep["ms_per_estimate"] = round(1e3 * (time.perf_counter() - t0) / max(1, rep["frames"]), 3)
    rep["physics"] = b.config.get(pc.CONFIG_KEY) if phys else None
    rep["cells"] = cells
    rep["data"] = list(data)
    rep["map"] = rmap.source
    rep.update(
        _check_decisions(
            b, rmap, pairs, probs, true_regions(conf, pairs.p_true, pairs.q, pairs.label)
        )
    )
    return rep


def _check_decisions(
    bundle: Any, rmap: Any, pairs: Any, probs: list[Any], truth: list[str | None]
) -> dict[str, Any]:
    """The dispatcher replayed on the check's presses with the raw gate (``press_raw``) and,
    where the bundle has a decision map for this region map, through it (``press_mapped``);
    ``decision_map``: that map's knots, or why there is none."""
    from ..behaviors.confidence import PRESS_THRESHOLDS
    from ..behaviors.decision_map import DecisionMap, replay

    kw = {
        "sustain_s": rmap.dispatch.sustain_s,
        "gates": PRESS_THRESHOLDS,
        "groups": rmap.action_groups(),
    }
    out: dict[str, Any] = {
        "press_raw": replay(probs, truth, pairs.episode, pairs.age, **kw),
        "press_mapped": None,
    }
    dmap = DecisionMap.from_bundle(bundle)
    use = None if dmap is None else dmap.for_map(rmap)
    if dmap is None:
        out["decision_map"] = "none in the bundle"
    elif use is None:
        out["decision_map"] = f"fitted for another region map ({dmap.map_name})"
    else:
        out["decision_map"] = {k: v for k, v in use.to_json().items() if k != "fit"}
        out["press_mapped"] = replay(probs, truth, pairs.episode, pairs.age, decision=use, **kw)
    return out


def print_reliability(rep: dict[str, Any]) -> None:
    print(
        f"  reliability on {rep['n']} held-out estimates of {rep['presses']} presses "
        f"({rep['map']}): ECE {rep['ece']:.3f}; "
        f"region probabilities {rep['ms_per_estimate']:.2f} ms per estimate"
    )
    print("  predicted p   n     mean p  observed")
    for lo, hi, n, mp, acc in rep["bins"]:
        print(f"  {lo:.1f}-{hi:.1f}    {n:5d}  {mp:6.3f}  {acc:6.3f}")
    print("  act at p >=  share acted  accuracy")
    for thr, g in rep["gates"].items():
        acc = "-" if g["accuracy"] is None else f"{g['accuracy']:.3f}"
        print(f"  {thr:>10}  {g['acted']:11.3f}  {acc:>8}")
    print("  the dispatcher replayed on the held-out presses (first sure region fires):")
    print("  act at p >=   right  missed  wrong")
    for thr, c in rep["decisions"].items():
        print(f"  {thr:>10}  {c['right']:6d}  {c['missed']:6d}  {c['wrong']:5d}  of {c['presses']}")
    dm = rep.get("decision_map")
    if isinstance(dm, str) or rep.get("press_mapped") is None:
        print(f"  decision map: {dm}")
        return
    raw, mapped = rep["press_raw"], rep["press_mapped"]
    print(
        "  the same, the gate read through the bundle's decision map (press-level ECE "
        f"{raw['ece']} raw -> {mapped['ece']} mapped):"
    )
    print("  act at     right  missed  wrong  fired  accuracy  confidence  | raw p: r/m/w")
    for thr in rep["decisions"]:
        m, r = mapped[thr], raw[thr]
        acc = "-" if m["accuracy"] is None else f"{m['accuracy']:.3f}"
        cf = "-" if m["confidence"] is None else f"{m['confidence']:.3f}"
        print(
            f"  {thr:>8}  {m['right']:6d}  {m['missed']:6d}  {m['wrong']:5d}  {m['fired']:5d}"
            f"  {acc:>8}  {cf:>10}  | {r['right']}/{r['missed']}/{r['wrong']}"
        )
