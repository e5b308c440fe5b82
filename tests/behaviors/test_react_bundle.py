"""``unitac react`` with a real (tiny) bundle trained in the test on planted FR3 contacts.

Localisation accuracy is not asserted here (two epochs on planted contacts); what is checked is
the wiring: the bundle's sensor is calibrated at rest, tared, run on the simulated frames, and
its touches reach the dispatcher."""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from unitac.behaviors.scenario import calibrated_sensor
from unitac.cli import react
from unitac.models import TrainOptions, train
from unitac.models.synthetic import synthetic_frames
from unitac.robots import MarkerSet
from unitac.runtime.confidence import measure_calibration
from unitac.sources.sim.source import SimSource


@pytest.fixture(scope="module")
def bundle(fr3: Any, tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch = pytest.importorskip("torch", reason="training needs the train extra")

    torch.set_num_threads(1)
    rng = np.random.default_rng(5)
    pts = [
        fr3.sample_surface(1, rng=rng, links=[lk])[0]
        for lk in ("fr3_link2", "fr3_link4", "fr3_link7")
    ]
    others = [fr3.sample_surface(1, rng=rng, links=[lk])[0] for lk in ("fr3_link3", "fr3_link5")]
    markers = MarkerSet.from_points("fr3", "test", pts)
    frames = synthetic_frames(
        fr3, pts, n_configurations=3, frames_per_episode=15, seed=5, points=others
    )
    opts = TrainOptions(epochs=2, seed=0, surface_points=150)
    train_part = frames.subset(np.flatnonzero(frames.kind != "point"))
    b = train("unitac", train_part, robot=fr3, markers=markers, options=opts)
    root = tmp_path_factory.mktemp("bundle")
    b.save(root / "uncalibrated")
    # its errors on the held-out point recordings (what `unitac calibrate` stores)
    held = frames.subset(np.flatnonzero(frames.kind != "marker"))
    measure_calibration(b, held, robot=fr3, skip_s=0.0, k=8).store(b)
    out: Path = b.save(root / "unitac")
    return out


def test_calibrated_sensor_thresholds_sit_above_rest(fr3: Any, bundle: Path) -> None:
    sim = SimSource(fr3, seed=0)
    sensor, events, rest = calibrated_sensor(bundle, fr3, iter(sim.step, None), quiet_s=0.5)
    assert 0.0 <= rest <= 1.0
    assert events.off >= max(0.4, min(rest + 0.1, 0.8)) - 1e-12
    assert events.off < events.on <= 0.95
    assert sensor.tare is not None and sensor.tare.shape == (7,)
    est = sensor.update(sim.step())  # tared already: estimates from the first frame on
    assert est is not None


def test_react_runs_with_a_bundle(
    tmp_path: Path, bundle: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    script = tmp_path / "t.yaml"
    script.write_text(
        "robot: fr3\nstart_s: 0.6\ntouches:\n  - {region: red_button, force_n: 20, pause_s: 0.3}\n"
    )
    p = argparse.ArgumentParser(prog="unitac")
    react.register(p.add_subparsers(dest="command"))
    args = p.parse_args(
        ["react", "--robot", "fr3", "--script", str(script), "--bundle", str(bundle)]
    )
    code = args.func(args)
    text = capsys.readouterr().out
    assert f"sensor: bundle {bundle} (at rest p95 contact probability" in text
    assert "touch  1/1  red_button" in text
    assert "confidence: calibrated on" in text
    m = re.search(r"unitac react: 1 touches: ([01]) right, ([01]) missed, ([01]) wrong", text)
    assert m is not None and sum(int(x) for x in m.groups()) == 1
    assert code == (0 if m.group(1) == "1" else 1)


def test_react_refuses_a_bundle_without_calibration(tmp_path: Path, bundle: Path) -> None:
    from unitac.errors import ConfigError

    script = tmp_path / "t.yaml"
    script.write_text("robot: fr3\ntouches:\n  - {region: red_button}\n")
    p = argparse.ArgumentParser(prog="unitac")
    react.register(p.add_subparsers(dest="command"))
    raw = str(bundle.parent / "uncalibrated")
    args = p.parse_args(["react", "--robot", "fr3", "--script", str(script), "--bundle", raw])
    with pytest.raises(ConfigError, match=r"has no calibration .* run `unitac calibrate"):
        args.func(args)


def test_calibrate_command_errors_name_the_problem(bundle: Path, tmp_path: Path) -> None:
    from unitac.cli import calibrate
    from unitac.errors import ConfigError

    with pytest.raises(ConfigError, match=r"has no calibration"):
        calibrate.check(bundle.parent / "uncalibrated", [str(tmp_path)])
    p = argparse.ArgumentParser(prog="unitac")
    calibrate.register(p.add_subparsers(dest="command"))
    args = p.parse_args(["calibrate", str(bundle), "--data", str(tmp_path), "--k", "0"])
    with pytest.raises(ConfigError, match=r"--k must be >= 1, got 0"):
        args.func(args)


def test_react_reads_the_decision_map_only_for_its_region_map(
    fr3: Any, bundle: Path, tmp_path: Path
) -> None:
    """A bundle with a press-level decision map for the built-in map: `react` gates through
    it and says where it acts; a decision map of another map: the raw p, said once in the
    confidence line; an older bundle (none): the raw p, nothing said."""
    from unitac.behaviors.decision_map import DecisionMap, map_key
    from unitac.behaviors.regions import builtin_region_map
    from unitac.models.bundle import Bundle

    rmap = builtin_region_map("fr3")
    cls = rmap.bind(fr3)
    b = Bundle.load(bundle)
    one = np.array([0.5, 0.7])
    DecisionMap(one, np.array([0.6, 0.95]), one, np.array([0.5, 0.9]), key=map_key(rmap)).store(b)
    ours = b.save(tmp_path / "ours")
    DecisionMap(one, one, one, one, key="0" * 16, map_name="other.yaml").store(b)
    other = b.save(tmp_path / "other")
    ns = argparse.Namespace(oracle=False, no_confidence=False, min_confidence=None)
    _, line, dec = react._confidence(argparse.Namespace(**vars(ns), bundle=str(ours)), cls, 0)
    assert isinstance(dec, DecisionMap) and dec.region(0.75) == pytest.approx(0.95)
    assert "the gate reads the press-level calibration (acts at sustained p >= 0.70)" in line
    _, line, dec = react._confidence(argparse.Namespace(**vars(ns), bundle=str(other)), cls, 0)
    assert dec is None
    assert line.count("fitted for another region map (other.yaml): deciding on the raw p") == 1
    _, line, dec = react._confidence(argparse.Namespace(**vars(ns), bundle=str(bundle)), cls, 0)
    assert dec is None and "press-level" not in line
