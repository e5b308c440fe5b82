"""Press-level calibration of the dispatcher's decision (`unitac.behaviors.decision_map`):
g is monotone and fitted to planted press outcomes (under- and over-confident presses); a
dispatcher reading its gate through g fires where the raw gate would not and refuses where
the raw gate would; another region map decides as before; the map round-trips through JSON
and a bundle; bad sections name their key."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pytest

from unitac.behaviors.actions import ActionSpec
from unitac.behaviors.decision_map import (
    CONFIG_KEY,
    DecisionMap,
    fit_decision_map,
    isotonic,
    map_key,
    replay,
    sustained_series,
    wilson_lower,
)
from unitac.behaviors.dispatch import Dispatcher
from unitac.behaviors.regions import DispatchSettings, RegionMap, parse_region_map
from unitac.errors import BundleError, ConfigError
from unitac.robots.model import RobotModel
from unitac.types import TouchEvent

MAP = """
robot: two_link
dispatch: {confirm_s: 0.25, sustain_s: 0.25}
regions:
  - name: inner
    link: l1
    box: {min: [-0.1, -0.1, -0.1], max: [0.25, 0.1, 0.1]}
    action: beep
  - name: outer
    link: l1
    box: {min: [0.25, -0.1, -0.1], max: [0.6, 0.1, 0.1]}
    action: wave
"""
OTHER = MAP.replace("0.25, -0.1, -0.1", "0.3, -0.1, -0.1")


def _presses(
    spec: list[tuple[float, int, int]], frames: int = 8, dt: float = 0.05
) -> tuple[list[Mapping[str, float]], list[str | None], np.ndarray, np.ndarray]:
    """Planted presses: per (p, n right, n wrong) presses whose every decision frame gives
    region ``inner`` probability p (the rest: no region); right ones are truly ``inner``,
    wrong ones ``outer``. Returns probs, truth, press, age per frame."""
    probs: list[Mapping[str, float]] = []
    truth: list[str | None] = []
    press: list[int] = []
    age: list[float] = []
    k = 0
    for p, n_right, n_wrong in spec:
        for i in range(n_right + n_wrong):
            tr = "inner" if i < n_right else "outer"
            for j in range(frames):
                probs.append({"inner": p})
                truth.append(tr)
                press.append(k)
                age.append(0.25 + j * dt)
            k += 1
    return probs, truth, np.array(press, dtype=np.int64), np.array(age)


def test_isotonic_and_wilson() -> None:
    y = np.array([0.2, 0.6, 0.4, 0.9, 0.1, 1.0])
    w = np.array([1.0, 1.0, 3.0, 1.0, 1.0, 2.0])
    fit = isotonic(y, w)
    assert np.all(np.diff(fit) >= -1e-12)
    # pooled blocks are the weighted means of their members
    assert fit[1] == pytest.approx((0.6 + 3 * 0.4) / 4)
    assert fit[3] == pytest.approx(0.5) and fit[4] == pytest.approx(0.5)
    # the bound is below the proportion, tighter with more trials, 0 without any
    lb = wilson_lower(np.array([0.9, 0.9, 0.9]), np.array([10.0, 1000.0, 0.0]), 1.0)
    assert lb[0] < lb[1] < 0.9 and lb[2] == 0.0


def test_sustained_series_averages_the_last_sustain_s() -> None:
    probs = [{"a": 0.2}, {"a": 1.0}, {"a": 1.0}, {}]
    rows = np.arange(4)
    age = np.array([0.0, 0.1, 0.2, 0.6])
    s = sustained_series(probs, rows, age, 0.15)
    assert s[0] == ("a", pytest.approx(0.2), pytest.approx(0.8))
    assert s[1][1] == pytest.approx(0.6)  # frames at 0.0 and 0.1
    assert s[2][1] == pytest.approx(1.0)  # frames at 0.1 and 0.2
    assert s[3] == (None, 0.0, 1.0)  # only the empty frame in its window


def test_under_confident_presses_map_up(two_link: RobotModel) -> None:
    """Presses right 99 % at p 0.6 (FR3's case): g(0.6) ~ 0.99 (the isotonic fit; the
    Wilson bound a little lower) and the gate 0.9 is met from p 0.6 on."""
    rmap = parse_region_map(MAP)
    probs, truth, press, age = _presses([(0.6, 495, 5)])
    g0 = fit_decision_map(probs, truth, press, age, rmap, z=0.0)
    assert g0.region(0.6) == pytest.approx(0.99, abs=1e-9)
    g1 = fit_decision_map(probs, truth, press, age, rmap, z=1.0)
    assert 0.97 < g1.region(0.6) < 0.99
    assert g1.threshold(0.9) is not None and g1.threshold(0.9) <= 0.6
    # above the presses seen the map stays at its last value (no extrapolation upwards)
    assert g1.region(0.95) == pytest.approx(g1.region(0.6))


def test_over_confident_presses_map_down(two_link: RobotModel) -> None:
    """Presses right 50 % at p 0.95 (Spot's case): g(0.95) ~ 0.5, the gate 0.9 never met;
    mixed with sure presses higher up, g is monotone and only those reach 0.9."""
    rmap = parse_region_map(MAP)
    probs, truth, press, age = _presses([(0.95, 100, 100)])
    g = fit_decision_map(probs, truth, press, age, rmap, z=0.0)
    assert g.region(0.95) == pytest.approx(0.5, abs=1e-9)
    assert g.threshold(0.9) is None
    probs, truth, press, age = _presses([(0.7, 60, 40), (0.93, 40, 60), (0.99, 200, 0)])
    g = fit_decision_map(probs, truth, press, age, rmap, z=0.0)
    vals = [g.region(p) for p in np.linspace(0.0, 1.0, 101)]
    assert np.all(np.diff(vals) >= -1e-12) and min(vals) >= 0.0 and max(vals) <= 1.0
    # gate 0.7 fires all 400 presses (300 right), gate 0.93 the 300 above it (240 right),
    # gate 0.99 the 200 sure ones: the isotonic fit pools nothing here
    assert g.region(0.7) == pytest.approx(0.75)
    assert g.region(0.93) == pytest.approx(0.8)
    assert g.region(0.99) == pytest.approx(1.0)
    assert g.threshold(0.9) == pytest.approx(0.94)


def test_no_region_presses(two_link: RobotModel) -> None:
    """A press with no true region is wrong whatever fires; "no region" gets its own map."""
    rmap = parse_region_map(MAP)
    probs, truth, press, age = _presses([(0.05, 0, 0)])
    probs = [{"inner": 0.1}] * 40 + [{"inner": 0.1}] * 40
    truth = [None] * 40 + ["inner"] * 40
    press = np.repeat(np.arange(10), 8)
    age = np.tile(0.25 + 0.05 * np.arange(8), 10)
    g = fit_decision_map(probs, truth, press, age, rmap, z=0.0, min_presses=1)
    # p(no region) 0.9 on every press, half of them truly off every region
    assert g.none(0.9) == pytest.approx(0.5)
    rep = replay(probs, truth, press, age, sustain_s=0.25, gates=(0.01,))
    # at gate 0.01 every press fires inner: 5 right, the 5 with no region wrong
    assert rep["0.01"]["right"] == 5 and rep["0.01"]["wrong"] == 5


def _dispatch(decision: DecisionMap | None, p: float, two_link: RobotModel) -> Dispatcher:
    """A confirm_s dispatcher fed one press whose every frame gives ``inner`` probability p."""

    class Conf:
        def region_probs(self, point: object, q: object, label: object) -> Mapping[str, float]:
            return {"inner": p}

    class Ex:
        def start(self, action: ActionSpec, t: float) -> float:
            return 0.5

        def busy(self, t: float) -> bool:
            return False

    cls = parse_region_map(MAP).bind(two_link)
    d = Dispatcher(cls, Ex(), confidence=Conf(), decision=decision)
    q = np.zeros(1)
    pt = np.array([0.1, 0.0, 0.14])
    d.handle(TouchEvent("start", 0.0, "l1", pt), q)
    for k in range(1, 20):
        d.observe(0.05 * k, pt, "l1", q, contact=1.0)
    d.handle(TouchEvent("end", 1.0, "l1", pt), q)
    return d


def _planted(rmap: RegionMap, spec: list[tuple[float, int, int]]) -> DecisionMap:
    probs, truth, press, age = _presses(spec)
    return fit_decision_map(probs, truth, press, age, rmap, z=0.0)


def test_dispatcher_reads_the_gate_through_the_map(two_link: RobotModel) -> None:
    rmap = parse_region_map(MAP)
    up = _planted(rmap, [(0.6, 99, 1)])
    # the raw gate 0.9 refuses a press at p 0.6; through the map (right 99 %) it fires,
    # and the decision's confidence is g(p)
    raw = _dispatch(None, 0.6, two_link)
    assert not raw.dispatched and raw.decisions[-1].reason == "unsure"
    mapped = _dispatch(up, 0.6, two_link)
    assert len(mapped.dispatched) == 1
    assert mapped.dispatched[0].confidence == pytest.approx(0.99)
    assert mapped.dispatched[0].probs["inner"] == pytest.approx(0.6)  # the raw means kept
    # the raw gate fires a press at p 0.95; through the map (right 50 %) it refuses
    down = _planted(rmap, [(0.95, 50, 50)])
    assert len(_dispatch(None, 0.95, two_link).dispatched) == 1
    refused = _dispatch(down, 0.95, two_link)
    assert not refused.dispatched
    assert refused.decisions[-1].reason == "unsure"
    assert refused.decisions[-1].confidence == pytest.approx(0.5)


def test_map_key_and_another_map(two_link: RobotModel) -> None:
    """The map is keyed to its region map's content: the same map (even from another file)
    has the same key, a moved boundary or other timing another; with another map the
    dispatcher gets no decision map (decides on the raw p)."""
    rmap = parse_region_map(MAP)
    same = parse_region_map(MAP, source="elsewhere.yaml")
    assert map_key(rmap) == map_key(same)
    assert map_key(rmap) != map_key(parse_region_map(OTHER))
    slower = RegionMap(rmap.robot, rmap.regions, rmap.source, DispatchSettings(sustain_s=0.5))
    assert map_key(rmap) != map_key(slower)
    # the gate the map is read at is not part of the key
    gate = RegionMap(rmap.robot, rmap.regions, rmap.source, DispatchSettings(min_confidence=0.8))
    assert map_key(gate) == map_key(
        RegionMap(rmap.robot, rmap.regions, rmap.source, DispatchSettings())
    )
    dmap = _planted(rmap, [(0.6, 99, 1)])
    assert dmap.for_map(same) is dmap
    assert dmap.for_map(parse_region_map(OTHER)) is None


def test_json_and_bundle_round_trip(two_link: RobotModel, tmp_path: object) -> None:
    from pathlib import Path

    from unitac.models.bundle import Bundle

    rmap = parse_region_map(MAP)
    dmap = _planted(rmap, [(0.7, 60, 40), (0.93, 40, 60), (0.99, 200, 0)])
    back = DecisionMap.from_json(dmap.to_json())
    for p in np.linspace(0.0, 1.0, 41):
        assert back.region(p) == pytest.approx(dmap.region(p), abs=1e-4)
        assert back.none(p) == pytest.approx(dmap.none(p), abs=1e-4)
    assert back.key == dmap.key and back.fit is not None and back.fit["presses"] == 400
    # through a saved bundle (config JSON)
    b = Bundle({"format": "unitac.bundle", "version": 1, "robot": "two_link"}, {})
    assert DecisionMap.from_bundle(b) is None  # an older bundle: none
    dmap.store(b)
    b2 = Bundle(dict(b.config), {})
    out = Path(str(tmp_path)) / "cfg.json"
    import json

    out.write_text(json.dumps(b2.config))
    b3 = Bundle(json.loads(out.read_text()), {})
    loaded = DecisionMap.from_bundle(b3)
    assert loaded is not None and loaded.threshold(0.9) == dmap.threshold(0.9)


def test_bad_sections_name_their_key() -> None:
    good = {
        "version": 1,
        "map": {"key": "abc", "name": "m"},
        "region": {"p": [0.5, 0.9], "g": [0.4, 0.8]},
        "none": {"p": [0.5], "g": [0.5]},
    }
    assert DecisionMap.from_json(good).region(0.95) == pytest.approx(0.8)
    with pytest.raises(BundleError, match=r"decision_map: unknown key 'gate'"):
        DecisionMap.from_json({**good, "gate": 1})
    with pytest.raises(BundleError, match=r"decision_map: version 2; valid: 1"):
        DecisionMap.from_json({**good, "version": 2})
    with pytest.raises(BundleError, match=r"decision_map: .*must not decrease"):
        DecisionMap.from_json({**good, "region": {"p": [0.5, 0.9], "g": [0.8, 0.4]}})
    with pytest.raises(BundleError, match=r"decision_map: missing or bad field 'none'"):
        DecisionMap.from_json({k: v for k, v in good.items() if k != "none"})
    with pytest.raises(BundleError, match=r"decision_map: must be an object"):
        DecisionMap.from_json([1])
    with pytest.raises(ConfigError, match="z"):
        fit_decision_map(
            [{}], [None], np.zeros(1, np.int64), np.zeros(1), parse_region_map(MAP), z=-1
        )
    assert CONFIG_KEY == "decision_map"


def test_capped_map_is_never_surer_than_p(two_link: RobotModel) -> None:
    """cap (the default of `calibrate` and the demo): the gate reads min(p, g(p)), so it
    only ever refuses more than the raw gate; it survives JSON; a bad flag names its key."""
    rmap = parse_region_map(MAP)
    probs, truth, press, age = _presses([(0.6, 99, 1)])
    up = fit_decision_map(probs, truth, press, age, rmap, z=0.0, cap=True)
    assert up.region(0.6) == pytest.approx(0.6) and up.threshold(0.9) == pytest.approx(0.9)
    for p in np.linspace(0.0, 1.0, 21):
        assert up.region(p) <= p + 1e-12 and up.none(p) <= p + 1e-12
    assert not _dispatch(up, 0.6, two_link).dispatched  # as the raw gate: unsure
    probs, truth, press, age = _presses([(0.95, 50, 50)])
    down = fit_decision_map(probs, truth, press, age, rmap, z=0.0, cap=True)
    assert not _dispatch(down, 0.95, two_link).dispatched  # refused where the raw gate fires
    back = DecisionMap.from_json(up.to_json())
    assert back.cap and back.region(0.6) == pytest.approx(0.6)
    with pytest.raises(BundleError, match=r"decision_map: cap: must be true or false"):
        DecisionMap.from_json({**up.to_json(), "cap": "yes"})


def test_too_few_presses_fit_no_map(two_link: RobotModel) -> None:
    """Fewer presses than `min_presses` fire at every gate: no map (the gate reads p)."""
    probs, truth, press, age = _presses([(0.95, 5, 4)])
    with pytest.raises(ConfigError, match=r"9 held-out presses, fewer than 10 .* raw p"):
        fit_decision_map(probs, truth, press, age, parse_region_map(MAP))
