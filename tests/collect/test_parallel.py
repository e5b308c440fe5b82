"""Parallel collection (worker processes, Ray): the same dataset as one process, byte for byte.

Every test runs the real simulator (FR3: fast) and compares the whole dataset folder against a
one-process run: each episode file byte for byte (``SOURCE_DATE_EPOCH`` fixes the one stamp
that would differ), dataset.json but its provenance, and the manifest's ``done`` in order.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from unitac.cli import collect as collect_cli
from unitac.collect import (
    CollectionConfig,
    CollectionObserver,
    CollectionSession,
    ProtocolSpec,
    SimRecorder,
)
from unitac.collect.episode import SOURCE_DATE_EPOCH, episode_info, fixed_recorded_at
from unitac.collect.parallel import ParallelOptions, episode_bytes, plan_jobs
from unitac.collect.protocol import plan_recordings
from unitac.data.writer import write_episode
from unitac.errors import ConfigError, DependencyError, SourceError
from unitac.robots import MarkerSet, RobotModel, load_robot
from unitac.sources.sim import SimSource

REPO = Path(__file__).resolve().parents[2]
SPEC = ProtocolSpec("test", configurations=3, rate_hz=30.0, duration_s=0.5, points=1)
SEED = 7


def _session(robot: RobotModel, markers: MarkerSet, out: Path, **kw: Any) -> CollectionSession:
    rec = SimRecorder(SimSource(robot, rate_hz=SPEC.rate_hz, seed=SEED))
    cfg = CollectionConfig(out=out, spec=SPEC, markers=markers, seed=SEED, source="sim")
    return CollectionSession(robot, rec, cfg, **kw)


def folder_digest(out: Path) -> dict[str, Any]:
    """What must be equal between two runs: every episode file's bytes, dataset.json without
    its provenance (time, command line), the manifest's done list in order."""
    episodes = {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted((out / "episodes").iterdir())
    }
    meta = json.loads((out / "dataset.json").read_text())
    meta.pop("provenance")
    manifest = json.loads((out / "manifest.json").read_text())
    return {
        "episodes": episodes,
        "dataset.json": meta,
        "done": list(manifest["done"].items()),
        "fingerprint": manifest["fingerprint"],
    }


@pytest.fixture(scope="module")
def reference(
    tmp_path_factory: pytest.TempPathFactory, fr3: RobotModel, fr3_markers: MarkerSet
) -> dict[str, Any]:
    """The one-process collection every parallel run must reproduce."""
    out = tmp_path_factory.mktemp("ref") / "d"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(SOURCE_DATE_EPOCH, "1700000000")
        summary = _session(fr3, fr3_markers, out).run()
    assert summary.recorded == SPEC.configurations * (1 + len(fr3_markers) + SPEC.points)
    return folder_digest(out)


def test_two_workers_give_the_same_bytes(
    reference: dict[str, Any],
    fr3: RobotModel,
    fr3_markers: MarkerSet,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv(SOURCE_DATE_EPOCH, "1700000000")
    out = tmp_path / "d"
    seen: list[int] = []

    class Obs(CollectionObserver):
        def on_configuration(self, index: int, total: int, *, real: bool) -> None:
            seen.append(index)

    summary = _session(fr3, fr3_markers, out, observer=Obs()).run(
        parallel=ParallelOptions(workers=2)
    )
    assert summary.recorded == len(reference["episodes"]) and summary.pending == 0
    assert sorted(seen) == list(range(SPEC.configurations))
    got = folder_digest(out)
    assert got == reference
    assert not list((out / "episodes").glob(".tmp*"))
    assert (out / ".unitac-lock").read_text() == ""  # released


def test_only_recorded_at_differs_without_source_date_epoch(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without the fixed stamp the files differ, and only in ``recorded_at``."""
    monkeypatch.delenv(SOURCE_DATE_EPOCH, raising=False)
    import pyarrow.parquet as pq

    from unitac.data.format import EPISODE_META_KEY

    spec_one = ProtocolSpec("test", configurations=2, rate_hz=30.0, duration_s=0.3)
    outs = []
    for i, par in enumerate((None, ParallelOptions(workers=2))):
        rec = SimRecorder(SimSource(fr3, rate_hz=30.0, seed=SEED))
        cfg = CollectionConfig(out=tmp_path / str(i), spec=spec_one, markers=fr3_markers)
        CollectionSession(fr3, rec, cfg).run(parallel=par, validate=False)
        outs.append(tmp_path / str(i))
    for p in sorted((outs[0] / "episodes").iterdir()):
        a, b = pq.read_table(p), pq.read_table(outs[1] / "episodes" / p.name)
        assert a.schema == b.schema  # (the schema without its metadata)
        assert a.to_pandas().equals(b.to_pandas())  # NaN where NaN (Table.equals says unequal)
        ma = json.loads(a.schema.metadata[EPISODE_META_KEY])
        mb = json.loads(b.schema.metadata[EPISODE_META_KEY])
        assert ma["recorded_at"] and mb["recorded_at"]
        ma.pop("recorded_at"), mb.pop("recorded_at")
        assert ma == mb


def test_resume_after_a_worker_dies(
    reference: dict[str, Any],
    fr3: RobotModel,
    fr3_markers: MarkerSet,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A worker killed mid-run: the run stops with one line, what finished is kept, and the
    same command resumes to the same bytes."""
    monkeypatch.setenv(SOURCE_DATE_EPOCH, "1700000000")
    out = tmp_path / "d"
    rec = DyingRecorder(SimSource(fr3, rate_hz=SPEC.rate_hz, seed=SEED), die_in=1, after=2)
    cfg = CollectionConfig(out=out, spec=SPEC, markers=fr3_markers, seed=SEED, source="sim")
    with pytest.raises(SourceError, match=r"worker .* died with signal SIGKILL.*resume"):
        CollectionSession(fr3, rec, cfg).run(parallel=ParallelOptions(workers=2))
    done = json.loads((out / "manifest.json").read_text())["done"]
    assert 2 <= len(done) < len(reference["episodes"])
    # (an episode the worker wrote but had not yet reported when it died is not listed: the
    # resume records it again, to the same bytes)
    summary = _session(fr3, fr3_markers, out).run(parallel=ParallelOptions(workers=2))
    assert summary.already_done == len(done)
    assert folder_digest(out) == reference
    assert not list((out / "episodes").glob(".tmp*"))


class DyingRecorder(SimRecorder):
    """Kills its own process (as the OOM killer would) in configuration `die_in`, after `after`
    recordings there, mid-recording."""

    def __init__(self, sim: SimSource, *, die_in: int, after: int) -> None:
        super().__init__(sim)
        self.die_in, self.after, self._k, self._n = die_in, after, -1, 0

    def spec_kwargs(self) -> dict[str, int]:
        """What the workers' copies are built with (`unitac.collect.parallel.recorder_spec`)."""
        return {"die_in": self.die_in, "after": self.after}

    def set_configuration(self, index: int) -> None:
        super().set_configuration(index)
        self._k, self._n = index, 0

    def record(self, duration_s: float, **kw: Any) -> Any:
        if self._k == self.die_in and self._n == self.after:
            os.kill(os.getpid(), signal.SIGKILL)
        self._n += 1
        return super().record(duration_s, **kw)


def test_episode_bytes_are_the_written_file(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    """What a Ray task returns is exactly what a local worker writes."""
    sim = SimSource(fr3, rate_hz=30.0, seed=1)
    sim.set_configuration(0)
    rec = plan_recordings(SPEC, fr3_markers, seed=1, robot=fr3)[1]
    arrays = sim.record(0.3, target=rec.target, episode_seed=rec.episode_seed)
    info = episode_info(
        rec, arrays, session="s", instance=0, rate_hz=30.0, recorded_at="2026-01-01T00:00:00Z"
    )
    path = write_episode(tmp_path, arrays, info, fr3.joint_names)
    assert episode_bytes(arrays, info, fr3.joint_names) == path.read_bytes()


def test_jobs_are_configurations_in_protocol_order(fr3: RobotModel, fr3_markers: MarkerSet) -> None:
    recs = plan_recordings(SPEC, fr3_markers, seed=0, robot=fr3)
    pending = [r for r in recs if r.key not in {"c0000_none", "c0001_m001"}]
    jobs = plan_jobs(pending)
    assert [j.configuration for j in jobs] == [0, 1, 2]
    assert [r for j in jobs for r in j.recordings] == pending


def test_source_date_epoch_is_checked(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(SOURCE_DATE_EPOCH, "86400")
    assert fixed_recorded_at() == "1970-01-02T00:00:00Z"
    monkeypatch.setenv(SOURCE_DATE_EPOCH, "yesterday")
    with pytest.raises(ConfigError, match=r"SOURCE_DATE_EPOCH.*whole number"):
        fixed_recorded_at()


def test_real_robots_and_bad_options_are_refused(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    from unitac.collect import StreamRecorder

    class Live(StreamRecorder):
        def __init__(self) -> None:
            self.joint_names = tuple(fr3.joint_names)
            self.rate_hz = 30.0

    cfg = CollectionConfig(out=tmp_path / "d", spec=SPEC, markers=fr3_markers, source="franka")
    session = CollectionSession(fr3, Live(), cfg)
    with pytest.raises(ConfigError, match="real robot records one configuration at a time"):
        session.run(parallel=ParallelOptions(workers=2))
    assert not (tmp_path / "d").exists()  # refused before anything was written
    with pytest.raises(ConfigError, match="workers: must be >= 1"):
        ParallelOptions(workers=0)

    def parse(*argv: str) -> argparse.Namespace:
        p = argparse.ArgumentParser()
        collect_cli.register(p.add_subparsers())
        return p.parse_args(["collect", "--robot", "fr3", *argv])

    with pytest.raises(ConfigError, match=r"--workers 2: a real robot.*--source franka"):
        collect_cli.parallel_from_args(parse("--source", "franka", "--workers", "2"))
    with pytest.raises(ConfigError, match="--ray runs the simulator"):
        collect_cli.parallel_from_args(parse("--source", "spot", "--ray", "auto"))
    with pytest.raises(ConfigError, match="--workers or --ray, not both"):
        collect_cli.parallel_from_args(parse("--workers", "2", "--ray", "auto"))
    with pytest.raises(ConfigError, match="--view"):
        collect_cli.parallel_from_args(parse("--workers", "2", "--view"))
    assert collect_cli.parallel_from_args(parse("--source", "franka")) is None
    assert collect_cli.parallel_from_args(parse("--workers", "1")) is None
    assert collect_cli.parallel_from_args(parse("--workers", "3")) == ParallelOptions(workers=3)
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(sys.modules, "ray", None)  # as if the extra were not installed
        with pytest.raises(DependencyError, match=r"pip install 'unitac\[ray\]'"):
            collect_cli.parallel_from_args(parse("--ray", "auto"))
    if importlib.util.find_spec("ray") is not None:
        assert collect_cli.parallel_from_args(parse("--ray", "auto")) == ParallelOptions(ray="auto")


# --- the CLI, killed with SIGKILL mid-run, then resumed ----------------------------------------


#: long enough that a signal sent once 3 recordings are listed lands mid-run on a fast, quiet
#: machine too (with 4 configurations the whole run could finish before the signal arrived)
_CONFIGURATIONS = 16


def _cli(out: Path, markers: Path, workers: int) -> list[str]:
    return [
        sys.executable,
        "-c",
        "import sys; from unitac.cli import main; sys.exit(main())",
        "collect",
        "--robot",
        "spot_arm",
        "--markers",
        str(markers),
        "--configurations",
        str(_CONFIGURATIONS),
        "--duration",
        "1",
        "--seed",
        "5",
        "--out",
        str(out),
        "--workers",
        str(workers),
        "--no-progress",
        "--quiet",
    ]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env["MUJOCO_GL"] = "disable"
    env[SOURCE_DATE_EPOCH] = "1700000000"
    return env


def _done(out: Path) -> int:
    try:
        return len(json.loads((out / "manifest.json").read_text())["done"])
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        return 0


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(x) for x in text.split()]


@pytest.mark.slow
def test_sigkill_with_workers_then_resume_gives_the_same_bytes(tmp_path: Path) -> None:
    robot = load_robot("spot_arm")
    pts = robot.sample_surface(4, rng=np.random.default_rng(2), links=["body", "arm_link_wr1"])
    markers = tmp_path / "markers.json"
    MarkerSet.from_points("spot_arm", "test", pts).save(markers)
    total = _CONFIGURATIONS * (1 + 4)
    full, part = tmp_path / "full", tmp_path / "part"
    r = subprocess.run(
        _cli(full, markers, 1), env=_env(), capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    proc = subprocess.Popen(
        _cli(part, markers, 2), env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 300
    workers: set[int] = set()
    while _done(part) < 3 and time.monotonic() < deadline and proc.poll() is None:
        workers.update(p for p in _children(proc.pid) if _is_worker(p))
        time.sleep(0.002)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    killed_at = _done(part)
    assert 3 <= killed_at < total, f"kill landed after {killed_at} of {total} recordings"
    # the workers die with their parent: nothing writes into the folder after the kill
    time.sleep(1.0)
    if sys.platform.startswith("linux"):
        assert workers, "no worker process was seen"
        alive = [p for p in workers if _is_worker(p)]
        assert not alive, f"workers {alive} outlived their parent"
    files = sorted(p.name for p in (part / "episodes").iterdir())
    time.sleep(0.5)
    assert sorted(p.name for p in (part / "episodes").iterdir()) == files
    r = subprocess.run(
        _cli(part, markers, 2), env=_env(), capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert f"{killed_at} done before" in r.stdout
    assert folder_digest(part) == folder_digest(full)
    assert not list((part / "episodes").glob(".tmp*"))


@pytest.mark.slow
def test_ctrl_c_with_workers_stops_them_and_resumes(tmp_path: Path) -> None:
    """SIGINT to the whole process group (what Ctrl-C does): one line, exit 130, the workers
    gone, the lock released, and the same command resumes to the same bytes."""
    robot = load_robot("spot_arm")
    pts = robot.sample_surface(4, rng=np.random.default_rng(2), links=["body", "arm_link_wr1"])
    markers = tmp_path / "markers.json"
    MarkerSet.from_points("spot_arm", "test", pts).save(markers)
    full, part = tmp_path / "full", tmp_path / "part"
    r = subprocess.run(
        _cli(full, markers, 1), env=_env(), capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    proc = subprocess.Popen(
        _cli(part, markers, 2),
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a shell gives a job
        # a terminal's job gets SIGINT at its default; a background job of a non-interactive
        # shell (CI run under nohup ... &) inherits it ignored, and then Python never raises
        # KeyboardInterrupt: give the child what a user's Ctrl-C meets
        preexec_fn=_default_sigint,
    )
    deadline = time.monotonic() + 300
    workers: set[int] = set()
    while _done(part) < 3 and time.monotonic() < deadline and proc.poll() is None:
        workers.update(p for p in _children(proc.pid) if _is_worker(p))
        time.sleep(0.002)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in out + err
    assert "Traceback" not in err
    if sys.platform.startswith("linux"):
        assert workers and not [p for p in workers if _is_worker(p)]
    assert (part / ".unitac-lock").read_text() == ""
    r = subprocess.run(
        _cli(part, markers, 2), env=_env(), capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert folder_digest(part) == folder_digest(full)


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _is_worker(pid: int) -> bool:
    """A running (not zombie) spawned multiprocessing worker."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
    except (OSError, IndexError):
        return False
    return state != "Z" and "spawn_main" in cmd


# --- Ray -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def local_ray() -> Any:
    ray = pytest.importorskip("ray", reason="the 'ray' extra is not installed")
    with pytest.MonkeyPatch.context() as mp:
        # Ray's workers inherit this environment: our source, and this folder (the recorders
        # defined here travel by reference)
        here = str(Path(__file__).parent)
        mp.setenv(
            "PYTHONPATH",
            os.pathsep.join([str(REPO / "src"), here, os.environ.get("PYTHONPATH", "")]),
        )
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_ray_with_two_workers_gives_the_same_bytes(
    local_ray: Any,
    reference: dict[str, Any],
    fr3: RobotModel,
    fr3_markers: MarkerSet,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv(SOURCE_DATE_EPOCH, "1700000000")
    out = tmp_path / "d"
    summary = _session(fr3, fr3_markers, out).run(parallel=ParallelOptions(ray="auto"))
    assert summary.recorded == len(reference["episodes"])
    assert folder_digest(out) == reference
    assert local_ray.is_initialized()  # an instance we did not start is left running
    # a failing task: one line naming the configuration
    out2 = tmp_path / "d2"
    rec = BrokenRecorder(SimSource(fr3, rate_hz=SPEC.rate_hz, seed=SEED))
    cfg = CollectionConfig(out=out2, spec=SPEC, markers=fr3_markers, seed=SEED, source="sim")
    with pytest.raises(SourceError, match=r"configuration 1: .*diverged"):
        CollectionSession(fr3, rec, cfg).run(parallel=ParallelOptions(ray="auto"))


class BrokenRecorder(SimRecorder):
    """Fails in configuration 1 as a diverging simulation would."""

    def set_configuration(self, index: int) -> None:
        if index == 1:
            raise SourceError("robot 'fr3': simulation diverged while settling configuration 1")
        super().set_configuration(index)


def test_context_travels_as_json_without_pickle(fr3: RobotModel) -> None:
    """The workers' context is JSON text (a profile's read-only mappings as objects); a worker
    rebuilds the same recorder from it; a source that cannot be described is refused."""
    from types import MappingProxyType

    from unitac.collect.parallel import WorkerContext, dumps_context, loads_context

    rec = DyingRecorder(SimSource(fr3, rate_hz=30.0, seed=1, instance=2), die_in=4, after=5)
    ctx = WorkerContext(rec, "out", "tok", tuple(fr3.joint_names), "s", 2, 30.0, 0.5, None, True)
    text = dumps_context(ctx)
    doc = json.loads(text)  # plain JSON: no pickle anywhere
    assert doc["recorder"]["sim"] == {
        "rate_hz": 30.0,
        "seed": 1,
        "instance": 2,
        "noise": True,
        "timestep_max": 0.0025,
    }
    back = loads_context(text)
    assert type(back.recorder) is DyingRecorder
    assert (back.recorder.die_in, back.recorder.after) == (4, 5)  # type: ignore[attr-defined]
    assert back.recorder.sim.robot.joint_names == fr3.joint_names  # type: ignore[attr-defined]
    assert (back.out, back.token, back.instance, back.write) == ("out", "tok", 2, True)
    # the rebuilt simulator records the same arrays
    a, b = rec.sim, back.recorder.sim  # type: ignore[attr-defined]
    a.set_configuration(0), b.set_configuration(0)
    ra, rb = a.record(0.2, target=None, episode_seed=3), b.record(0.2, target=None, episode_seed=3)
    np.testing.assert_array_equal(ra.tau, rb.tau)
    np.testing.assert_array_equal(ra.q, rb.q)
    # read-only mappings (as in a profile's actions) become JSON objects
    assert json.loads(dumps_context(ctx))["recorder"]["kwargs"] == {"die_in": 4, "after": 5}
    from unitac.collect.parallel import _plain

    assert _plain(MappingProxyType({"speed": 0.2})) == {"speed": 0.2}
    with pytest.raises(ConfigError, match="cannot be sent to worker processes"):
        dumps_context(WorkerContext(lambda: 0, "o", None, (), "s", 0, 30.0, 0.5, None, True))  # type: ignore[arg-type]
    from unitac.sources.sim.toucher import ToucherModel

    custom = SimRecorder(SimSource(fr3, rate_hz=30.0, seed=1, toucher=ToucherModel()))
    with pytest.raises(ConfigError, match=r"model objects.*--workers 1"):
        dumps_context(WorkerContext(custom, "o", None, (), "s", 0, 30.0, 0.5, None, True))
    bad = dict(doc, format="unitac-worker-context/0")
    with pytest.raises(ConfigError, match="worker context format"):
        loads_context(json.dumps(bad))
    evil = json.loads(text)
    evil["recorder"]["class"] = "subprocess:Popen"
    with pytest.raises(ConfigError, match="is not a SimRecorder"):
        loads_context(json.dumps(evil))
