"""The viewer's plain-value parts: latest-value slot, torque traces, colour ramps, eval reports."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest

from public_api import check_public_api
from unitac.errors import ConfigError
from unitac.viewer import EvalView, LatestValue, TorqueTrace, eval_view_from_json, load_eval_report
from unitac.viewer import _colors as C

# -- latest-value slot ---------------------------------------------------------------------------


def test_slot_gives_the_newest_value_once() -> None:
    s = LatestValue[int]()
    assert s.take() is None and s.peek() is None and s.count == 0
    for k in range(5):
        s.put(k)
    assert s.take() == 4  # intermediate values are dropped: a display only wants the newest
    assert s.take() is None  # nothing new
    assert s.peek() == 4
    s.put(7)
    assert s.poll() == (True, 7)
    assert s.poll() == (False, 7)


def test_slot_tells_a_new_none_from_no_news() -> None:
    s = LatestValue[int | None]()
    s.put(3)
    s.take()
    s.put(None)
    assert s.poll() == (True, None)
    assert s.poll() == (False, None)


def test_slot_with_a_concurrent_producer_ends_on_the_last_value() -> None:
    s = LatestValue[int]()
    seen: list[int] = []

    def produce() -> None:
        for k in range(20000):
            s.put(k)

    th = threading.Thread(target=produce)
    th.start()
    while th.is_alive():
        v = s.take()
        if v is not None:
            seen.append(v)
    th.join()
    last = s.take()
    final = last if last is not None else seen[-1]
    assert final == 19999
    assert seen == sorted(seen)  # never goes back in time


# -- torque traces -----------------------------------------------------------------------------


def test_trace_is_change_from_the_rest_period_normalised_per_joint() -> None:
    rng = np.random.default_rng(3)
    tr = TorqueTrace(2, window_s=10.0, rate_hz=100.0, rest_s=0.5)
    tau0 = np.array([5.0, -2.0])
    sigma = 0.01
    for k in range(200):  # 2 s at 100 Hz: rest for 0.5 s, then joint 0 is pushed
        t = k * 0.01
        touch = np.array([3.0 * np.sin(2 * np.pi * (t - 0.5)) if t >= 0.5 else 0.0, 0.0])
        tr.push(t, tau0 + touch + rng.normal(0.0, sigma, size=2))
    t, d = tr.arrays()
    assert t[-1] == 0.0 and t[0] == pytest.approx(-1.98)
    assert d.shape == (2, 199)  # the newest bin is still open
    assert np.max(np.abs(d[0])) == pytest.approx(1.0)  # the touched joint spans its range
    # the untouched joint is scaled by 6 x its rest noise: it stays well inside +-1
    assert np.max(np.abs(d[1])) < 0.7
    # the reference is the rest mean: the touch signal comes out undistorted
    expected0 = 3.0 * np.sin(2 * np.pi * (t[50:] + 1.98 - 0.5))
    corr = np.corrcoef(d[0, 50:], expected0)[0, 1]
    assert corr > 0.999


def test_trace_bins_average_the_samples() -> None:
    tr = TorqueTrace(1, rate_hz=100.0, rest_s=0.0)
    tr.set_reference([0.0], scale=[1.0])
    for k in range(1000):  # 1 kHz: +-1 alternating noise averages out in every 10-sample bin
        tr.push(k * 0.001, [0.5 + (1.0 if k % 2 else -1.0)])
    t, d = tr.arrays()
    assert len(tr) == 99 and np.allclose(d, 0.5)
    assert np.allclose(np.diff(t), 0.01)


def test_trace_with_a_given_reference_and_scale() -> None:
    tr = TorqueTrace(3, rate_hz=1000.0)
    tr.set_reference([1.0, 2.0, 3.0], scale=[2.0, 4.0, 0.5])
    tr.push(0.0, [3.0, 2.0, 2.0])
    tr.push(0.5, [1.0, 6.0, 3.5])
    tr.push(1.0, [0.0, 0.0, 0.0])  # closes the second bin
    _, d = tr.arrays()
    assert np.allclose(d, [[1.0, 0.0], [0.0, 1.0], [-2.0, 1.0]])
    tr.rezero()  # newest bin becomes the no-contact reference
    assert np.allclose(tr.arrays()[1][:, -1], 0.0)


def test_trace_decimates_and_keeps_only_the_window() -> None:
    tr = TorqueTrace(1, window_s=1.0, rate_hz=50.0)
    for k in range(3000):  # 3 s at 1 kHz
        tr.push(k * 0.001, [float(k)])
    t, _ = tr.arrays()
    assert len(tr) <= 53
    assert t[0] >= -1.0 and np.all(np.diff(t) >= 0.02 - 1e-9)
    tr2 = TorqueTrace(1, rate_hz=1000.0)
    for k in range(1000):
        tr2.push(k * 0.001, [float(k)])
    assert tr2.arrays(max_points=100)[0].size == 100


def test_trace_errors_name_the_problem() -> None:
    with pytest.raises(ConfigError, match=r"n >= 1"):
        TorqueTrace(0)
    with pytest.raises(ConfigError, match=r"window_s > 0"):
        TorqueTrace(2, window_s=0)
    tr = TorqueTrace(2)
    with pytest.raises(ConfigError, match=r"reference has shape \(3,\), expected \(2,\)"):
        tr.set_reference([1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match=r"scale must be > 0"):
        tr.set_reference([1.0, 2.0], scale=[1.0, 0.0])


# -- colours -------------------------------------------------------------------------------------


def test_probability_and_heat_ramps() -> None:
    assert C.probability_rgb(0.0) == C.EST_LOW_RGB
    assert C.probability_rgb(1.0) == C.EST_HIGH_RGB
    assert C.probability_rgb(7.0) == C.EST_HIGH_RGB  # clipped
    h = C.heat_rgb(np.array([0.0, 1.0, 2.0, np.nan]), vmin=0.0, vmax=1.0)
    assert h.dtype == np.uint8
    assert tuple(h[0]) == (40, 60, 170) and tuple(h[1]) == (220, 30, 30) == tuple(h[2])
    assert tuple(h[3]) == (160, 160, 160)
    assert C.hex_rgb((255, 0, 16)) == "#ff0010"


# -- evaluation reports ------------------------------------------------------------------------


def test_plain_report_round_trip(tmp_path: Path) -> None:
    doc = {
        "eps_cm": [0, 5, 10, 20],
        "curves": {"unitac": [0.0, 0.4, 0.8, 1.0], "knn": [0.0, 0.1, 0.3, 0.6]},
        "per_marker": [{"id": 0, "error_m": 0.02}, {"id": 3, "error_m": 0.11}],
        "per_region": {"left": 0.05, "top": {"error_m": 0.07}},
        "title": "fr3 held-out configurations",
    }
    path = tmp_path / "r.json"
    path.write_text(json.dumps(doc))
    v = load_eval_report(path)
    assert np.allclose(v.eps_m, [0.0, 0.05, 0.10, 0.20])
    assert set(v.curves) == {"unitac", "knn"}
    assert v.marker_error_m == {0: 0.02, 3: 0.11}
    assert v.region_error_m == {"left": 0.05, "top": 0.07}
    assert v.title == "fr3 held-out configurations"


def test_unitac_eval_report_is_read(tmp_path: Path) -> None:
    """The report.json that `unitac eval` writes (models.report.write_report)."""
    from unitac.models.evaluate import CURVE_EPS_M, Metrics
    from unitac.models.report import write_report

    eps_cm = [100.0 * e for e in CURVE_EPS_M]

    def met(scale: float) -> Metrics:
        acc = [100.0 * min(1.0, e / scale) for e in CURVE_EPS_M]
        per_region = {"left": {"frames": 10, "l2_cm": 3.0 * scale / 0.1, "acc": 90.0}}
        return Metrics(100, 60, 12.0, 5.0, 4.0, 80.0, 90.0, 85.0, 87.0, eps_cm, acc, per_region)

    _, js, _ = write_report(
        tmp_path, "spot_arm", {"random": {"unitac": met(0.1), "knn-regressor": met(0.3)}}
    )
    v = load_eval_report(js)
    assert list(v.curves) == ["unitac", "knn-regressor"]
    assert np.allclose(v.eps_m, CURVE_EPS_M)
    assert v.curves["unitac"][10] == pytest.approx(1.0)  # ε = 10 cm reaches 100 %
    assert v.region_error_m == {"left": pytest.approx(0.03)}  # heat from "unitac" by default
    assert load_eval_report(js, method="knn-regressor").region_error_m == {
        "left": pytest.approx(0.09)
    }
    assert "random" in v.title
    with pytest.raises(ConfigError, match=r"no split 'points'; splits in the report: random"):
        load_eval_report(js, split="points")
    with pytest.raises(ConfigError, match=r"no method 'cnn' .*methods: unitac, knn-regressor"):
        load_eval_report(js, method="cnn")


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ([1, 2], "expected a JSON object"),
        ({"curves": {}}, "missing 'eps_m'"),
        ({"eps_m": [0.0, 0.1]}, "missing 'curves'"),
        ({"eps_m": [0.1, 0.0], "accuracy": [0.0, 1.0]}, "increasing"),
        (
            {"eps_m": [0.0, 0.1], "accuracy": [0.0, 1.0, 1.0]},
            "has 3 values but there are 2 thresholds",
        ),
        ({"eps_m": [0.0, 0.1], "accuracy": [0.0, 50.0]}, r"accuracy must lie in \[0, 1\]"),
        ({"eps_m": [0.0, 0.1], "accuracy": [0.0, 1.0], "per_marker": 3}, "per_marker"),
        ({"eps_m": [0.0, 0.1], "accuracy": [0.0, 1.0], "per_region": {"a": "x"}}, "region 'a'"),
        ({"eps_m": "abc", "accuracy": [0.0, 1.0]}, "eps_m"),
        ({"splits": {}}, "non-empty"),
        ({"splits": {"random": {"unitac": {"acc": 3}}}}, "needs 'curve_eps_cm' and 'curve_acc'"),
    ],
)
def test_report_errors_name_the_field(doc: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        eval_view_from_json(doc, source="rep.json")


def test_report_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="evaluation report not found"):
        load_eval_report(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{oops")
    with pytest.raises(ConfigError, match=r"bad.json: not valid JSON \(line 1"):
        load_eval_report(bad)


def test_eval_view_validates_directly() -> None:
    with pytest.raises(ConfigError, match="at least 2 thresholds"):
        EvalView(np.array([0.1]), {})


VIEWER_PUBLIC = {
    "BrowserError", "DEFAULT_HOST", "DEFAULT_PORT", "EvalView", "GeomShape", "HeadlessBrowser",
    "LatestValue", "LinkPoses", "OPERATOR_COMMANDS", "TargetState", "TorqueTrace", "VIEW_MODES",
    "ViewedSource", "Viewer", "eval_view_from_json", "find_chromium", "live_callbacks",
    "load_eval_report", "open_viewer", "read_png", "robot_shapes", "screenshot",
}  # fmt: skip


def test_viewer_public_api_is_the_documented_list() -> None:
    import unitac
    import unitac.viewer as uv

    check_public_api(uv, VIEWER_PUBLIC)
    assert unitac.Viewer is uv.Viewer
