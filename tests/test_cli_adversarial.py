"""Every command against bad input, as a user or an adversary gives it (docs/reliability.md).

One table: command line -> exit status and the words its one error line must hold. Each case
also checks the rules that hold for all of them: the last line of stderr is
``unitac CMD: error: ...``, no traceback, and the user's own files (a folder with a file in it,
planted beside the outputs) are still there, byte for byte.

Placeholders in the command lines: {D} a small FR3 dataset, {B} a KNN bundle trained on it,
{M} its FR3 marker file, {SM} a Spot marker file, {MAP}/{SCRIPT} an FR3 region map and touch
script, {U} the user's folder, {F} the user's file in it, and the broken files the `world`
fixture writes (a truncated Parquet episode, safetensors, JSON, URDF; empty files).
"""

# ruff: noqa: E501  (the table of cases reads best one case a line)
from __future__ import annotations

import os
import shutil
import struct
from collections.abc import Iterator
from pathlib import Path

import pytest

from unitac import cli

USER_TEXT = "my thesis, not unitac's\n"

# fmt: off
#: (id, command line, exit status, words the error line must hold)
CASES: list[tuple[str, str, int, str]] = [
    # robot descriptions and profiles
    ("description-folder", "robots --description {dir}", 2, "is a folder; give the description file"),
    ("description-json", "robots --description {empty_json}", 2, "unknown description format '.json'"),
    ("description-name", "robots --description fr3", 2, "fr3: description file not found"),
    ("description-missing", "robots --description {x}/no.urdf", 2, "description file not found"),
    ("description-empty-urdf", "robots --description {empty_urdf}", 2, "malformed XML"),
    ("description-empty-mjcf", "robots --description {empty_xml}", 2, "MuJoCo cannot load it"),
    ("description-truncated", "robots --description {trunc_urdf}", 2, "malformed XML"),
    ("description-and-robot", "robots --robot fr3 --description {arm}", 2, "give one of"),
    ("floating-typo", "robots --description {arm} --xacro-arg floating:=ture", 2, "floating:='ture' is not a yes/no value"),
    ("package-path-missing", "robots --description {arm} --package-path {x}/nope", 2, "--package-path: no such folder"),
    ("xacro-arg-builtin", "robots --robot fr3 --xacro-arg hand:=0", 2, "--xacro-arg only apply with --description"),
    ("xacro-arg-garbage", "robots --description {arm} --xacro-arg garbage", 2, "must look like NAME:=VALUE"),
    ("package-path-builtin", "robots --robot fr3 --package-path {x}", 2, "--package-path only apply with --description"),
    ("profile-empty", "robots --profile {empty_yaml}", 2, "expected a mapping of profile keys"),
    ("profile-bad-yaml", "robots --profile {bad_yaml}", 2, "not valid YAML"),
    ("robot-unknown", "robots --robot nosuch", 2, "available robot names: [fr3, spot_arm]"),
    # markers
    ("markers-over-user-file", "markers --robot fr3 --layout random --n 3 --out {F}", 2, "is not a marker file this tool wrote"),
    ("markers-out-folder", "markers --robot fr3 --layout random --n 3 --out {U}", 2, "is a folder"),
    ("markers-n-zero", "markers --robot fr3 --layout random --n 0", 2, "at least 1"),
    ("markers-out-under-file", "markers --robot fr3 --layout random --n 3 --out {F}/m.json", 2, "is a file where a folder is needed (ENOTDIR)"),
    # simulate
    ("simulate-over-user-npz", "simulate --robot fr3 --duration 0.2 --out {U}/mine.npz", 2, "is not a simulated recording this tool wrote"),
    ("simulate-markers-empty", "simulate --robot fr3 --markers {empty_json}", 2, "not valid JSON"),
    ("simulate-sensor-bad", "simulate --robot fr3 --sensor {bad_yaml}", 2, "not valid JSON/YAML"),
    ("simulate-duration-huge", "simulate --robot fr3 --duration 1e9", 2, "--duration: must be <= 3600 s"),
    ("simulate-suffix", "simulate --robot fr3 --out {x}/s.txt", 2, "must end in .npz or .parquet"),
    # collect
    ("collect-user-folder", "collect --robot fr3 --points 0 --out {U}", 2, "not unitac output"),
    ("collect-wrong-robot-markers", "collect --robot spot_arm --markers {M} --out {x}/c", 2, "the markers are for robot 'fr3', not 'spot_arm'"),
    ("collect-markers-truncated", "collect --robot fr3 --markers {trunc_json} --out {x}/c", 2, "not valid JSON"),
    ("collect-configurations-zero", "collect --robot fr3 --configurations 0 --out {x}/c", 2, "configurations: must be >= 1"),
    ("collect-configurations-huge", "collect --robot fr3 --configurations 100000000 --dry-run", 2, "--configurations: must be <= 10000, got 1e+08"),
    ("collect-duration-huge", "collect --robot fr3 --duration 1e9 --out {x}/c", 2, "--duration: must be <= 3600 s"),
    ("collect-points-huge", "collect --robot fr3 --points 100000000 --out {x}/c", 2, "--points: must be <= 10000"),
    # train
    ("train-no-dataset", "train --data {x}/nope --out {x}/b", 2, "no dataset.json here"),
    ("train-truncated-parquet", "train --data {trunc_data} --method knn-regressor --out {x}/b", 2, "cannot read Parquet file"),
    ("train-corrupt-dataset-json", "train --data {bad_json_data} --out {x}/b", 2, "dataset.json: not valid JSON"),
    ("train-user-folder", "train --data {D} --method knn-regressor --out {U}", 2, "not unitac output"),
    ("train-onto-dataset", "train --data {D} --method knn-regressor --out {D}", 2, "it holds a unitac dataset"),
    ("train-lr-nan", "train --data {D} --lr nan --out {x}/b", 2, "--lr: must be a finite number > 0"),
    ("train-threads", "train --data {D} --method knn-regressor --threads -3 --out {x}/b", 2, "--threads: must be >= 1"),
    ("train-device", "train --data {D} --device garbage --out {x}/b", 2, "unknown torch device 'garbage'"),
    ("train-augment", "train --data {D} --augment -1 --out {x}/b", 2, "--augment: must be >= 0"),
    ("train-wrong-robot", "train --data {D} --robot spot_arm --out {x}/b", 2, "dataset is from robot 'fr3'"),
    # eval, export
    ("eval-truncated-safetensors", "eval --bundle {trunc_bundle} --data {D} --out {x}/e", 2, "cannot read safetensors"),
    ("eval-corrupt-config", "eval --bundle {bad_config_bundle} --data {D} --out {x}/e", 2, "config.json: not valid JSON"),
    ("eval-dataset-as-bundle", "eval --bundle {D} --data {D} --out {x}/e", 2, "config.json: missing"),
    ("eval-bundle-as-dataset", "eval --bundle {B} --data {B} --out {x}/e", 2, "no dataset.json here"),
    ("eval-user-folder", "eval --bundle {B} --data {D} --out {U}", 2, "not unitac output"),
    ("export-no-network", "export --bundle {B} --onnx {x}/m.onnx", 2, "has no network to export"),
    # live
    ("live-seconds", "live --bundle {B} --seconds -1", 2, "--seconds: must be a finite number > 0 s"),
    ("live-rate", "live --bundle {B} --rate 0", 2, "--rate: must be a finite number > 0 Hz"),
    ("live-tare", "live --bundle {B} --tare -1", 2, "--tare: must be a finite number >= 0 s"),
    ("live-no-bundle", "live --bundle {x}/nope", 2, "not found"),
    ("live-filter", "live --bundle {B} --filter kalman", 2, "valid filters"),
    # react
    ("react-json-over-user-file", "react --bundle {B} --map {MAP} --script {SCRIPT} --oracle --json {F}", 2, "is not a react result file this tool wrote"),
    ("react-write-script-over-user-file", "react --bundle {B} --map {MAP} --generate 1 --write-script {F} --oracle", 2, "is not a generated touch script this tool wrote"),
    ("react-wrong-robot-markers", "react --bundle {B} --map {MAP} --script {SCRIPT} --oracle --markers {SM}", 2, "the markers are for robot 'spot_arm', not 'fr3'"),
    ("react-duration", "react --bundle {B} --map {MAP} --script {SCRIPT} --oracle --duration -1", 2, "--duration: must be > 0 s"),
    ("react-map-empty", "react --bundle {B} --map {empty_yaml} --script {SCRIPT}", 2, "expected a mapping"),
    ("react-script-as-map", "react --bundle {B} --map {SCRIPT} --script {SCRIPT}", 2, "unknown key 'start_s'"),
    ("react-map-folder", "react --bundle {B} --map {dir} --script {SCRIPT}", 2, "is a folder, not a file"),
    ("calibrate-json-over-user-file", "calibrate {B} --data {D} --check {D} --json {F}", 2, "is not a reliability report this tool wrote"),
    ("calibrate-no-bundle", "calibrate {x}/nope --data {D}", 2, "not a bundle folder"),
    # view, blocks, demo
    ("view-wrong-robot-data", "view --robot spot_arm --data {D} --port 0 --seconds 0", 2, "dataset is from robot 'fr3'"),
    ("view-screenshot-over-user-file", "view --robot fr3 --screenshot {F}", 2, "is not a unitac screenshot this tool wrote"),
    ("view-seconds", "view --robot fr3 --seconds -1", 2, "--seconds: must be >= 0 s"),
    ("view-eval-truncated", "view --robot fr3 --eval {trunc_json} --port 0 --seconds 0", 2, "not valid JSON"),
    ("blocks-over-user-file", "blocks --host 127.0.0.1 --out {F}", 2, "is not a block calibration this tool wrote"),
    ("demo-user-folder", "demo --out {U}", 2, "not unitac output"),
    ("demo-docs-over-user-file", "demo --out {x}/dm --docs {U}", 2, "results.md: exists and is not a demo results page"),
    ("demo-docs-file", "demo --out {x}/dm --docs {F}", 2, "is a file; --docs needs a folder"),
    ("demo-configurations-huge", "demo --out {x}/dm --configurations 100000000", 2, "--configurations: must be <= 10000"),
    ("demo-threads", "demo --out {x}/dm --threads -1", 2, "--threads: must be >= 1"),
]
# fmt: on


def _binary_stl(path: Path) -> None:
    """A 0.1 m cube as binary STL (12 triangles)."""
    v = [(x, y, z) for x in (0.0, 0.1) for y in (0.0, 0.1) for z in (0.0, 0.1)]
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1)]
    faces += [(2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    with open(path, "wb") as fh:
        fh.write(b"\0" * 80 + struct.pack("<I", len(faces)))
        for a, b, c in faces:
            fh.write(struct.pack("<12fH", 0, 0, 0, *v[a], *v[b], *v[c], 0))


ARM = """<robot name="qa_arm">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="10" velocity="1"/></joint>
  <link name="l1">
    <inertial><origin xyz="0 0 0.05"/><mass value="1"/>
      <inertia ixx="0.002" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><mesh filename="package://qa_arm/cube.stl"/></geometry></collision>
  </link>
</robot>
"""


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    """Real artefacts (a dataset, a bundle, marker files) and broken copies, in a folder whose
    name has spaces and non-ASCII letters."""
    root = tmp_path_factory.mktemp("adv") / "ü ñ space"
    root.mkdir()
    w = {"x": str(root)}

    def main_ok(*argv: str) -> None:
        assert cli.main(list(argv)) == 0, argv

    w["M"], w["SM"] = str(root / "fr3 markers.json"), str(root / "spot markers.json")
    main_ok("markers", "--robot", "fr3", "--layout", "random", "--n", "4", "--out", w["M"])
    main_ok("markers", "--robot", "spot_arm", "--layout", "random", "--n", "2", "--out", w["SM"])
    w["D"], w["B"] = str(root / "data set"), str(root / "bündle")
    main_ok(
        *("collect", "--robot", "fr3", "--configurations", "2", "--duration", "0.3", "--points"),
        *("0", "--markers", w["M"], "--out", w["D"], "--no-progress", "--quiet"),
    )
    main_ok("train", "--data", w["D"], "--method", "knn-regressor", "--out", w["B"], "--quiet")
    # broken copies
    for name, src in (("trunc_data", "D"), ("bad_json_data", "D")):
        w[name] = str(root / name)
        shutil.copytree(w[src], w[name], ignore=shutil.ignore_patterns("cache"))
    ep = sorted((root / "trunc_data" / "episodes").glob("*.parquet"))[0]
    ep.write_bytes(ep.read_bytes()[:200])
    dj = root / "bad_json_data" / "dataset.json"
    dj.write_text(dj.read_text()[:300])
    for name in ("trunc_bundle", "bad_config_bundle"):
        w[name] = str(root / name)
        shutil.copytree(w["B"], w[name])
    st = root / "trunc_bundle" / "model.safetensors"
    st.write_bytes(st.read_bytes()[:100])
    (root / "bad_config_bundle" / "config.json").write_text('{"format":')
    files = {
        "empty_json": ("empty.json", ""),
        "empty_yaml": ("empty.yaml", ""),
        "empty_urdf": ("empty.urdf", ""),
        "empty_xml": ("empty.xml", ""),
        "trunc_json": ("trunc.json", '{"format": "unitac.markers", "markers": [{"id'),
        "trunc_urdf": ("trunc.urdf", ARM[:200]),
        "bad_yaml": ("bad.yaml", "robot: fr3\nregions:\n  - name: [unclosed\n"),
        "MAP": ("map.yaml", "robot: fr3\nregions:\n  - {name: hand, link: fr3_hand, "),
        "SCRIPT": ("touches.yaml", "robot: fr3\nstart_s: 0.5\ntouches:\n"),
    }
    files["MAP"] = ("map.yaml", files["MAP"][1] + "action: pick_block}\n")
    files["SCRIPT"] = (
        "touches.yaml",
        files["SCRIPT"][1] + "  - {region: hand, force_n: 10, duration_s: 0.5}\n",
    )
    for key, (name, text) in files.items():
        (root / name).write_text(text)
        w[key] = str(root / name)
    pkg = root / "qa_arm"
    pkg.mkdir()
    _binary_stl(pkg / "cube.stl")
    (pkg / "arm.urdf").write_text(ARM)
    w["arm"] = str(pkg / "arm.urdf")
    (root / "a folder").mkdir()
    w["dir"] = str(root / "a folder")
    yield w


@pytest.fixture
def user(tmp_path: Path) -> Path:
    """The user's own folder, with files this tool did not write."""
    u = tmp_path / "my ünits"
    u.mkdir()
    (u / "thesis.txt").write_text(USER_TEXT)
    (u / "mine.npz").write_bytes(b"not numpy")
    (u / "results.md").write_text("# My results\n")
    return u


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize(
    ("argv", "code", "words"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_input_is_one_line(
    world: dict[str, str],
    user: Path,
    capsys: pytest.CaptureFixture[str],
    argv: str,
    code: int,
    words: str,
) -> None:
    names = {**world, "U": str(user), "F": str(user / "thesis.txt")}
    args = [a.format(**names) for a in argv.split()]
    before = _snapshot(user)
    capsys.readouterr()
    try:
        got = cli.main(args)
    except SystemExit as e:  # argparse's own usage errors
        got = int(e.code or 0)
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1] if err.strip() else ""
    assert "Traceback" not in err
    assert got == code, err
    assert last.startswith(f"unitac {args[0]}: error: "), err
    assert words in last, last
    assert "unexpected" not in last
    assert _snapshot(user) == before, "a user file was changed"


def test_outputs_replace_their_own_earlier_files(world: dict[str, str]) -> None:
    """The refusals above leave the normal case working: a second run replaces the file the
    first one wrote (marker file, recording of each format, react results)."""
    root = Path(world["x"])
    m = root / "again ü.json"
    for _ in range(2):
        assert (
            cli.main(
                ["markers", "--robot", "fr3", "--layout", "random", "--n", "2", "--out", str(m)]
            )
            == 0
        )
    for suffix in (".npz", ".parquet"):
        s = root / f"rec ü{suffix}"
        for _ in range(2):
            argv = ["simulate", "--robot", "fr3", "--duration", "0.2", "--out", str(s)]
            assert cli.main(argv) == 0
        assert s.is_file() and not Path(str(s) + ".npz").exists()
    assert sorted(p.name for p in root.iterdir() if p.name.startswith(".")) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_read_only_output_folder(
    world: dict[str, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        code = cli.main(["markers", "--robot", "fr3", "--out", str(ro / "m.json")])
    finally:
        ro.chmod(0o755)
    err = capsys.readouterr().err
    assert code == 2 and "Permission denied (EACCES)" in err and "Traceback" not in err
