"""Writing a bundle, a report or an ONNX file never destroys what this tool did not write
(issue 13, item 1): absent, empty or an earlier output of the same kind only; atomic."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from unitac.data.outputs import MARKER_FILE, claim_output_dir, output_kind
from unitac.errors import OutputFolderError
from unitac.models.bundle import Bundle
from unitac.models.frames import LabeledFrames
from unitac.models.train import TrainOptions, train
from unitac.robots.model import RobotModel


@pytest.fixture(scope="module")
def knn(arm: RobotModel, arm_frames: LabeledFrames) -> Bundle:
    sub = arm_frames.subset(np.arange(0, len(arm_frames), 5))
    return train("knn-regressor", sub, robot=arm, options=TrainOptions(augment=0))


def _dataset(d: Path) -> None:
    (d / "episodes").mkdir(parents=True)
    (d / "dataset.json").write_text(json.dumps({"format": "unitac.dataset"}))
    (d / "episodes" / "c0000_none.parquet").write_bytes(b"PAR1 episode")


def test_train_out_onto_a_dataset_is_refused_and_the_dataset_kept(
    knn: Bundle, tmp_path: Path
) -> None:
    d = tmp_path / "D"
    _dataset(d)
    with pytest.raises(OutputFolderError, match=r"D: it holds a unitac dataset; refusing"):
        knn.save(d)
    assert (d / "episodes" / "c0000_none.parquet").read_bytes() == b"PAR1 episode"
    assert sorted(p.name for p in d.iterdir()) == ["dataset.json", "episodes"]


def test_any_other_folder_is_refused(knn: Bundle, tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    (runs / "old").mkdir(parents=True)
    (runs / "notes.txt").write_text("mine")
    with pytest.raises(OutputFolderError, match=r"not unitac output \(2 entries: notes.txt, old"):
        knn.save(runs)
    assert (runs / "notes.txt").read_text() == "mine" and (runs / "old").is_dir()
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputFolderError, match="is a file, not a folder"):
        knn.save(f)
    with pytest.raises(OutputFolderError, match=r"file: is a file where a folder is needed"):
        knn.save(f / "sub")  # was NotADirectoryError


def test_earlier_bundle_is_replaced_but_not_foreign_files(knn: Bundle, tmp_path: Path) -> None:
    b = tmp_path / "b"
    b.mkdir()  # empty folder: fine
    knn.save(b)
    assert output_kind(b) == "bundle"
    marker = json.loads((b / MARKER_FILE).read_text())
    assert marker["kind"] == "bundle" and marker["files"] == ["config.json", "model.safetensors"]
    cfg = json.loads((b / "config.json").read_text())
    cfg["training"]["note"] = "second"
    Bundle(cfg, dict(knn.tensors)).save(b)
    assert json.loads((b / "config.json").read_text())["training"]["note"] == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]  # no temporaries left
    (b / "my_notes.md").write_text("mine")
    with pytest.raises(OutputFolderError, match=r"did not write \(my_notes.md\)"):
        knn.save(b)
    assert (b / "my_notes.md").read_text() == "mine"
    # a bundle from before markers (config.json + model.safetensors only) is replaced
    (b / "my_notes.md").unlink()
    (b / MARKER_FILE).unlink()
    knn.save(b)
    assert (b / MARKER_FILE).is_file()
    Bundle.load(b)


def test_failed_write_keeps_the_earlier_bundle(knn: Bundle, tmp_path: Path) -> None:
    b = knn.save(tmp_path / "b")
    before = (b / "model.safetensors").read_bytes()
    bad = Bundle({**knn.config, "oops": object()}, dict(knn.tensors))
    with pytest.raises(TypeError):
        bad.save(b)
    assert (b / "model.safetensors").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]


def test_report_folders(tmp_path: Path) -> None:
    from unitac.models.report import write_report

    md, _js, _ = write_report(tmp_path / "r", "toy", {})
    assert md.is_file() and output_kind(tmp_path / "r") == "report"
    write_report(tmp_path / "r", "toy", {})  # an earlier report: fine
    other = tmp_path / "o"
    other.mkdir()
    (other / "a.txt").write_text("x")
    with pytest.raises(OutputFolderError, match="not unitac output"):
        write_report(other, "toy", {})
    assert sorted(p.name for p in other.iterdir()) == ["a.txt"]
    # a demo folder may hold reports
    demo = claim_output_dir(tmp_path / "demo", kind="demo")
    write_report(demo, "toy", {})
    assert output_kind(demo) == "demo"


def test_onnx_export_replaces_only_its_own_file(
    arm: RobotModel, arm_frames: LabeledFrames, tmp_path: Path
) -> None:
    pytest.importorskip("onnx", reason="the train extra is not installed")
    from unitac.models.export import export_onnx

    sub = arm_frames.subset(np.arange(0, len(arm_frames), 5))
    b = train("paper-regression", sub, robot=arm, options=TrainOptions(epochs=1, augment=0))
    path = export_onnx(b, tmp_path / "m.onnx")
    export_onnx(b, path)  # our own earlier export: replaced
    mine = tmp_path / "thesis.onnx"
    mine.write_bytes(b"not ours")
    with pytest.raises(OutputFolderError, match="is not an ONNX export this tool wrote"):
        export_onnx(b, mine)
    assert mine.read_bytes() == b"not ours"
    with pytest.raises(OutputFolderError, match="is a folder"):
        export_onnx(b, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.onnx", "thesis.onnx"]


def test_a_killed_replace_is_cleaned_but_foreign_files_stay(knn: Bundle, tmp_path: Path) -> None:
    import subprocess
    import sys

    from unitac.data.writer import host_name

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    tag = f".tmp~{int(dead.stdout)}~{host_name()}~b"
    filling = tmp_path / f"{tag}.x1"  # a new bundle a killed save was writing
    filling.mkdir()
    (filling / "model.safetensors").write_bytes(b"half")
    old = tmp_path / f"{tag}.old.x2"  # an old bundle it had set aside, with a user's file
    old.mkdir()
    (old / "config.json").write_text("{}")
    (old / "mine.txt").write_text("mine")
    (old / MARKER_FILE).write_text(
        json.dumps({"format": "unitac.output", "kind": "bundle", "files": ["config.json"]})
    )
    knn.save(tmp_path / "b")
    assert not filling.exists()
    assert sorted(p.name for p in old.iterdir()) == ["mine.txt"]


def test_demo_refuses_a_foreign_folder_before_any_work(tmp_path: Path) -> None:
    from unitac.demo import DemoOptions, run_demo

    out = tmp_path / "runs"
    out.mkdir()
    (out / "paper.pdf").write_bytes(b"%PDF")
    with pytest.raises(OutputFolderError, match=r"runs: it is not empty and not unitac output"):
        run_demo(DemoOptions(out=out, robots=("fr3",)), log=lambda s: None)
    assert sorted(p.name for p in out.iterdir()) == ["paper.pdf"]
    # an earlier demo (from before markers: a robot folder holding its dataset) is accepted
    legacy = tmp_path / "demo"
    (legacy / "fr3" / "data_instance0").mkdir(parents=True)
    (legacy / "fr3" / "data_instance0" / "dataset.json").write_text('{"format": "unitac.dataset"}')
    assert output_kind(legacy) == "demo" and output_kind(legacy / "fr3") == "demo"


def test_a_symlinked_bundle_folder_keeps_its_link(knn: Bundle, tmp_path: Path) -> None:
    real = knn.save(tmp_path / "real")
    link = tmp_path / "current"
    link.symlink_to(real)
    knn.save(link)
    assert link.is_symlink() and link.resolve() == real.resolve()
    assert Bundle.load(link).method == "knn-regressor"


def test_replace_swaps_in_one_step_and_falls_back_to_two_renames(
    knn: Bundle, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from unitac.data import outputs

    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_text("a")
    (b / "y").write_text("b")
    assert outputs._exchange(a, b)  # Linux renameat2(RENAME_EXCHANGE)
    assert [p.name for p in b.iterdir()] == ["x"] and [p.name for p in a.iterdir()] == ["y"]
    path = knn.save(tmp_path / "bundle")
    knn.save(path)  # one-step swap
    monkeypatch.setattr(outputs, "_exchange", lambda x, y: False)
    knn.save(path)  # two renames
    assert Bundle.load(path).method == "knn-regressor"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b", "bundle"]
