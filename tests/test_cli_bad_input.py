"""More bad input for every command (session 12 sweep, docs/bad_input.md): binary and
wrong-type files, NaN/inf in datasets and markers, missing columns, another robot's dataset,
files where folders belong and the reverse, zero/negative options, unknown robots, a URDF with
no joints and an MJCF whose only joint is free.

Same rules as tests/test_cli_adversarial.py (whose `world` it reuses): the last stderr line
is ``unitac CMD: error: ...`` holding the given words, no traceback, the exit status given,
and the user's files unchanged. With UNITAC_BAD_INPUT_TABLE=FILE set, each case also appends
``id<TAB>command<TAB>status<TAB>line`` to FILE (how docs/bad_input.md was made)."""

# ruff: noqa: E501  (the table of cases reads best one case a line)
from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from test_cli_adversarial import _snapshot, user, world
from unitac import cli

__all__ = ["user", "world"]  # fixtures used by name

# fmt: off
#: (id, command line, exit status, words the error line must hold)
CASES: list[tuple[str, str, int, str]] = [
    # binary / wrong-type files where text is expected
    ("markers-binary", "simulate --robot fr3 --markers {bin_json} --duration 0.2", 2, "bin.json: not a text file"),
    ("markers-list", "simulate --robot fr3 --markers {list_json} --duration 0.2", 2, "expected a JSON object with a 'markers' list"),
    ("markers-nan", "collect --robot fr3 --markers {nan_markers} --dry-run", 2, "markers[0].point: must be 3 finite numbers"),
    ("markers-inf-normal", "collect --robot fr3 --markers {inf_markers} --dry-run", 2, "markers[0].normal: must be 3 finite numbers"),
    ("markers-folder", "collect --robot fr3 --markers {dir} --dry-run", 2, "a folder: is a folder, not a file"),
    ("profile-binary", "robots --profile {bin_yaml}", 2, "bin.yaml: not a text file"),
    ("profile-folder", "robots --profile {dir}", 2, "is a folder, not a robot profile file"),
    ("profile-list", "robots --profile {list_yaml}", 2, "expected a mapping of profile keys"),
    ("sensor-binary", "simulate --robot fr3 --sensor {bin_yaml} --duration 0.2", 2, "bin.yaml: not a text file"),
    ("sensor-folder", "simulate --robot fr3 --sensor {dir} --duration 0.2", 2, "--sensor: is a folder, not a sensor model file"),
    ("map-binary", "react --bundle {B} --map {bin_yaml} --script {SCRIPT} --oracle", 2, "bin.yaml: not a text file"),
    ("map-folder", "react --bundle {B} --map {dir} --script {SCRIPT}", 2, "is a folder, not a file"),
    ("script-binary", "react --bundle {B} --map {MAP} --script {bin_yaml} --oracle", 2, "bin.yaml: not a text file"),
    ("script-list", "react --bundle {B} --map {MAP} --script {list_yaml} --oracle", 2, "expected a mapping with 'robot' and 'touches'"),
    ("script-bad-region", "react --bundle {B} --map {MAP} --script {bad_region_script} --oracle", 2, "touches[0].region: 'elbow' is not a region of the map"),
    ("map-bad-label", "react --bundle {B} --map {bad_label_map} --script {SCRIPT} --oracle", 2, "regions[0].label: region 'hand': label 'fr3_hnd'"),
    ("description-binary", "robots --description {bin_urdf}", 2, "bin.urdf: not a text file"),
    ("description-no-joints", "robots --description {nojoint_urdf}", 2, "no link can be sensed"),
    ("description-free-only", "robots --description {free_xml}", 2, "the free joint is on body 'ball'"),
    ("simulate-free-only", "simulate --description {free_xml} --duration 0.2", 2, "the free joint is on body 'ball'"),
    ("eval-report-binary", "view --robot fr3 --eval {bin_json} --port 0 --seconds 0", 2, "bin.json: not a text file"),
    ("calibrate-map-binary", "calibrate {B} --data {D} --check {D} --map {bin_yaml}", 2, "bin.yaml: not a text file"),
    # datasets: NaN / inf, missing or wrong-type columns, another robot's
    ("train-nan-tau", "train --data {nan_data} --method knn-regressor --out {x}/b1", 2, "field 'tau': NaN or inf at frame"),
    ("train-inf-q", "train --data {inf_data} --method knn-regressor --out {x}/b2", 2, "field 'q': NaN or inf at frame"),
    ("train-missing-column", "train --data {nocol_data} --method knn-regressor --out {x}/b3", 2, "field 'tau.fr3_joint3': column missing"),
    ("train-string-column", "train --data {strcol_data} --method knn-regressor --out {x}/b4", 2, "field 'q.fr3_joint1': has type string; expected float64"),
    ("train-binary-episode", "train --data {binep_data} --method knn-regressor --out {x}/b5", 2, "cannot read Parquet file"),
    ("train-dataset-json-list", "train --data {listjson_data} --method knn-regressor --out {x}/b6", 2, "dataset.json: expected a JSON object"),
    ("eval-nan-tau", "eval --bundle {B} --data {nan_data} --out {x}/e1", 2, "field 'tau': NaN or inf at frame"),
    ("eval-other-robot", "eval --bundle {B} --data {SD} --out {x}/e2", 2, "is from robot 'spot_arm'"),
    ("calibrate-other-robot", "calibrate {B} --data {SD}", 2, "is from robot 'spot_arm'"),
    ("live-other-robot", "live --bundle {B} --source replay --data {SD} --seconds 0.2", 2, "is from robot 'spot_arm'"),
    ("view-dataset-json-list", "view --robot fr3 --data {listjson_data} --port 0 --seconds 0", 2, "dataset.json: expected a JSON object"),
    ("collect-into-other-robot", "collect --robot spot_arm --markers {SM} --configurations 1 --duration 0.3 --points 0 --out {D} --quiet --no-progress", 2, "holds a dataset of robot 'fr3', not 'spot_arm'"),
    ("collect-dry-into-other-robot", "collect --robot spot_arm --markers {SM} --dry-run --out {D}", 2, "holds a dataset of robot 'fr3', not 'spot_arm'"),
    # files where folders belong, folders where files belong
    ("train-data-file", "train --data {F} --out {x}/b7", 2, "no dataset.json here"),
    ("train-out-file", "train --data {D} --method knn-regressor --out {F}", 2, "is a file, not a folder; refusing to replace it with a bundle"),
    ("eval-bundle-file", "eval --bundle {F} --data {D} --out {x}/e3", 2, "not a bundle folder"),
    ("eval-out-file", "eval --bundle {B} --data {D} --out {F}", 2, "is a file, not a folder; refusing to replace it with a report"),
    ("live-bundle-file", "live --bundle {F}", 2, "--bundle: is a file; a bundle is a folder"),
    ("export-onnx-folder", "export --bundle {NB} --onnx {U}", 2, "is a folder; an ONNX export is one file"),
    ("collect-out-file", "collect --robot fr3 --points 0 --out {F}", 2, "is a file, not a folder; refusing to replace it with a dataset"),
    ("simulate-out-folder", "simulate --robot fr3 --duration 0.2 --out {U}", 2, "--out: is a folder; a simulated recording is one file"),
    ("react-json-folder", "react --bundle {B} --map {MAP} --script {SCRIPT} --oracle --json {U}", 2, "is a folder; a react result file is one file"),
    ("calibrate-data-file", "calibrate {B} --data {F}", 2, "no dataset.json here"),
    ("view-data-file", "view --robot fr3 --data {F} --port 0 --seconds 0", 2, "no dataset.json here"),
    ("demo-out-file", "demo --out {F}", 2, "is a file, not a folder; refusing to replace it with a demo"),
    ("bench-dir-file", "bench --dir {F}", 2, "--dir: is a file"),
    # zero / negative / non-finite numbers
    ("markers-n-negative", "markers --robot fr3 --layout random --n -2", 2, "number of markers must be at least 1, got -2"),
    ("simulate-duration-zero", "simulate --robot fr3 --duration 0", 2, "must be > 0 s, got 0.0"),
    ("simulate-duration-nan", "simulate --robot fr3 --duration nan", 2, "--duration: must be a number"),
    ("simulate-rate-negative", "simulate --robot fr3 --rate -30 --duration 0.2", 2, "must be in (0, 1000] Hz, got -30.0"),
    ("simulate-configuration-negative", "simulate --robot fr3 --configuration -2 --duration 0.2", 2, "configuration index must be >= -1 (-1 = home), got -2"),
    ("simulate-marker-unknown", "simulate --robot fr3 --markers {M} --marker 99 --duration 0.2", 2, "unknown marker '99'; available marker names"),
    ("simulate-instance-negative", "simulate --robot fr3 --instance -1 --duration 0.2", 2, "robot instance must be >= 0"),
    ("collect-duration-zero", "collect --robot fr3 --duration 0 --dry-run", 2, "duration: must be > 0"),
    ("collect-rate-zero", "collect --robot fr3 --rate 0 --dry-run", 2, "rate_hz: must be > 0"),
    ("collect-points-negative", "collect --robot fr3 --points -1 --dry-run", 2, "points: must be >= 0"),
    ("collect-workers-zero", "collect --robot fr3 --workers 0 --dry-run", 2, "--workers: must be >= 1"),
    ("collect-instance-negative", "collect --robot fr3 --instance -1 --dry-run", 2, "--instance: must be >= 0"),
    ("train-epochs-zero", "train --data {D} --epochs 0 --out {x}/b8", 2, "epochs (0)"),
    ("train-batch-negative", "train --data {D} --batch-size -4 --out {x}/b9", 2, "batch_size (-4)"),
    ("train-lr-inf", "train --data {D} --lr inf --out {x}/b10", 2, "--lr: must be a finite number > 0"),
    ("eval-eps-negative", "eval --bundle {B} --data {D} --eps -1 --out {x}/e4", 2, "eps must be > 0 [m]"),
    ("calibrate-k-zero", "calibrate {B} --data {D} --k 0", 2, "--k must be >= 1"),
    ("calibrate-veto-one", "calibrate {B} --data {D} --veto 1", 2, "--veto must be in [0, 1), got 1.0"),
    ("calibrate-cells-without-calib-only", "calibrate {B} --data {D} --cells", 2, "--cells K needs K >= 1 and --calib-only touches"),
    ("calibrate-cells-zero", "calibrate {B} --data {D} --calib-only {D} --cells 0", 2, "--cells K needs K >= 1"),
    ("calibrate-veto-nan", "calibrate {B} --data {D} --veto nan", 2, "--veto must be in [0, 1), got nan"),
    ("calibrate-decision-z-negative", "calibrate {B} --data {D} --decision-z -1", 2, "--decision-z: must be a finite number >= 0, got -1.0"),
    ("calibrate-decision-z-nan", "calibrate {B} --data {D} --decision-z nan", 2, "--decision-z: must be a finite number >= 0, got nan"),
    ("calibrate-decision-z-without-map", "calibrate {B} --data {D} --decision-z 1", 2, "--decision-z: only applies with --decision-map"),
    ("calibrate-uncapped-without-map", "calibrate {B} --data {D} --decision-uncapped", 2, "--decision-uncapped: only applies with --decision-map"),
    ("calibrate-map-alone", "calibrate {B} --data {D} --map {MAP}", 2, "--map: only applies with --check DIR"),
    ("export-opset-zero", "export --bundle {NB} --onnx {x}/m.onnx --opset 0", 2, "opset: must be an integer in 9.."),
    ("live-rate-nan", "live --bundle {B} --rate nan", 2, "--rate: must be a finite number > 0 Hz"),
    ("live-seconds-inf", "live --bundle {B} --seconds inf", 2, "--seconds: must be a finite number > 0 s"),
    ("react-generate-zero", "react --bundle {B} --map {MAP} --generate 0 --oracle", 2, "--generate must be >= 1, got 0"),
    ("react-generate-negative", "react --bundle {B} --map {MAP} --generate -3 --oracle", 2, "--generate must be >= 1, got -3"),
    ("react-min-confidence", "react --bundle {B} --map {MAP} --script {SCRIPT} --oracle --min-confidence 1.5", 2, "--min-confidence must be in (0, 1]"),
    ("react-tare-refresh-negative", "react --bundle {B} --map {MAP} --script {SCRIPT} --tare-refresh -1", 2, "--tare-refresh: tare_refresh_s: tare_refresh_s=-1.0 must be > 0 [s] or None (off)"),
    ("view-port-negative", "view --robot fr3 --port -1 --seconds 0", 2, "port must be in 0..65535"),
    ("view-n-zero", "view --robot fr3 --layout random --n 0 --port 0 --seconds 0", 2, "number of markers must be at least 1"),
    ("demo-epochs-zero", "demo --out {x}/dm2 --epochs 0", 2, "--epochs: must be >= 1"),
    ("demo-duration-negative", "demo --out {x}/dm3 --duration -1", 2, "--duration: must be a finite number > 0 s"),
    ("demo-rate-zero", "demo --out {x}/dm4 --rate 0", 2, "--rate: must be a finite number > 0 Hz"),
    # unknown robots, everywhere a robot is named
    ("markers-robot-unknown", "markers --robot nosuch", 2, "unknown robot 'nosuch'; available robot names: [fr3, spot_arm]"),
    ("simulate-robot-unknown", "simulate --robot nosuch", 2, "unknown robot 'nosuch'; available robot names: [fr3, spot_arm]"),
    ("collect-robot-unknown", "collect --robot nosuch --dry-run", 2, "unknown robot 'nosuch'; available robot names: [fr3, spot_arm]"),
    ("train-robot-unknown", "train --data {D} --robot nosuch --out {x}/b11", 2, "unknown robot 'nosuch'; available robot names: [fr3, spot_arm]"),
    ("live-robot-unknown", "live --robot nosuch --bundle {B}", 2, "unknown robot 'nosuch'; available robot names: [fr3, spot_arm]"),
    ("react-robot-unknown", "react --robot nosuch --generate 1 --oracle", 2, "unknown robot 'nosuch'; available robot names: [fr3, spot_arm]"),
    ("view-robot-unknown", "view --robot nosuch --seconds 0", 2, "unknown robot 'nosuch'; available robot names: [fr3, spot_arm]"),
    ("demo-robot-unknown", "demo --out {x}/dm5 --robots nosuch", 2, "unknown demo robot 'nosuch'"),
]
# fmt: on

NO_JOINT_URDF = """<robot name="statue">
  <link name="base">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>
  </link>
</robot>
"""

FREE_ONLY_MJCF = """<mujoco model="ball">
  <worldbody>
    <body name="ball" pos="0 0 0.5">
      <freejoint/>
      <geom type="sphere" size="0.1" mass="1"/>
    </body>
  </worldbody>
</mujoco>
"""


def _rewrite_episode(folder: Path, change: object) -> None:
    """Apply `change(table) -> table` to the first episode of the dataset copy `folder`."""
    ep = sorted((folder / "episodes").glob("*.parquet"))[0]
    table = pq.read_table(ep)
    pq.write_table(change(table), ep)  # type: ignore[operator]


def _set(table: pa.Table, column: str, value: float) -> pa.Table:
    col = table.column(column).to_numpy().copy()
    col[len(col) // 2] = value
    return table.set_column(table.schema.get_field_index(column), column, pa.array(col))


@pytest.fixture(scope="module")
def bad(world: dict[str, str]) -> Iterator[dict[str, str]]:
    """The broken inputs of this sweep, beside `world`'s (same folder)."""
    root = Path(world["x"])
    w = dict(world)
    rng = np.random.default_rng(12)
    for key, name in (("bin_json", "bin.json"), ("bin_yaml", "bin.yaml"), ("bin_urdf", "bin.urdf")):
        (root / name).write_bytes(b"\xff\xfe" + rng.bytes(300))
        w[key] = str(root / name)
    (root / "list.json").write_text("[1, 2, 3]\n")
    (root / "list.yaml").write_text("- 1\n- 2\n")
    w["list_json"], w["list_yaml"] = str(root / "list.json"), str(root / "list.yaml")
    markers = json.loads(Path(world["M"]).read_text())
    for key, fld, value in (
        ("nan_markers", "point", float("nan")),
        ("inf_markers", "normal", float("inf")),
    ):
        doc = json.loads(json.dumps(markers))
        doc["markers"][0][fld][1] = value
        (root / f"{key}.json").write_text(json.dumps(doc))
        w[key] = str(root / f"{key}.json")
    (root / "statue.urdf").write_text(NO_JOINT_URDF)
    (root / "ball.xml").write_text(FREE_ONLY_MJCF)
    w["nojoint_urdf"], w["free_xml"] = str(root / "statue.urdf"), str(root / "ball.xml")
    (root / "bad region.yaml").write_text(
        "robot: fr3\ntouches:\n  - {region: elbow, force_n: 10, duration_s: 0.5}\n"
    )
    w["bad_region_script"] = str(root / "bad region.yaml")
    (root / "bad label.yaml").write_text(
        "robot: fr3\nregions:\n  - {name: hand, label: fr3_hnd, action: pick_block}\n"
    )
    w["bad_label_map"] = str(root / "bad label.yaml")
    changes = {
        "nan_data": lambda t: _set(t, "tau.fr3_joint2", float("nan")),
        "inf_data": lambda t: _set(t, "q.fr3_joint4", float("inf")),
        "nocol_data": lambda t: t.drop(["tau.fr3_joint3"]),
        "strcol_data": lambda t: t.set_column(
            1, "q.fr3_joint1", pa.array([str(v) for v in t.column(1).to_pylist()])
        ),
    }
    for key, change in changes.items():
        folder = root / key
        shutil.copytree(world["D"], folder, ignore=shutil.ignore_patterns("cache"))
        _rewrite_episode(folder, change)
        w[key] = str(folder)
    folder = root / "binep_data"
    shutil.copytree(world["D"], folder, ignore=shutil.ignore_patterns("cache"))
    sorted((folder / "episodes").glob("*.parquet"))[0].write_bytes(rng.bytes(500))
    w["binep_data"] = str(folder)
    folder = root / "listjson_data"
    shutil.copytree(world["D"], folder, ignore=shutil.ignore_patterns("cache"))
    (folder / "dataset.json").write_text("[]")
    w["listjson_data"] = str(folder)
    w["NB"] = str(root / "net bündle")  # a bundle with a network (export, calibrate)
    code = cli.main(
        [
            *("train", "--data", world["D"], "--method", "paper-regression", "--epochs", "1"),
            *("--out", w["NB"], "--quiet"),
        ]
    )
    assert code == 0
    w["SD"] = str(root / "spot data")
    code = cli.main(
        [
            *("collect", "--robot", "spot_arm", "--configurations", "1", "--duration", "0.3"),
            *("--points", "0", "--markers", world["SM"], "--out", w["SD"], "--quiet"),
            "--no-progress",
        ]
    )
    assert code == 0
    yield w


@pytest.mark.parametrize(
    ("argv", "code", "words"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_more_bad_input_is_one_line(
    request: pytest.FixtureRequest,
    bad: dict[str, str],
    user: Path,
    capsys: pytest.CaptureFixture[str],
    argv: str,
    code: int,
    words: str,
) -> None:
    names = {**bad, "U": str(user), "F": str(user / "thesis.txt")}
    args = [a.format(**names) for a in argv.split()]
    before = _snapshot(user)
    outputs_before = sorted(p.name for p in Path(bad["x"]).iterdir())
    capsys.readouterr()
    try:
        got = cli.main(args)
    except SystemExit as e:  # argparse's own usage errors
        got = int(e.code or 0)
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1] if err.strip() else ""
    table = os.environ.get("UNITAC_BAD_INPUT_TABLE")
    if table:
        case = request.node.callspec.id
        with open(table, "a") as fh:
            fh.write(f"{case}\t{argv}\t{got}\t{last.replace(bad['x'], '<dir>')}\n")
    assert "Traceback" not in err
    assert got == code, err
    assert last.startswith(f"unitac {args[0]}: error: "), err
    assert words in last, last
    assert "unexpected" not in last
    assert _snapshot(user) == before, "a user file was changed"
    # no partial output: a refused command leaves no new entry beside the inputs
    assert sorted(p.name for p in Path(bad["x"]).iterdir()) == outputs_before
