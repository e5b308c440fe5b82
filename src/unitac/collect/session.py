"""Running a collection: the protocol over a recorder, written atomically, resumable.

A `Recorder` records one episode on demand: `SimRecorder` wraps the simulator (the virtual
toucher touches the target), `StreamRecorder` wraps any live `Source` (real robots; the person
touches, the labels come from the protocol). `CollectionSession.run()` walks the plan, skips
what the manifest says is done, writes each episode (tmp + fsync + rename), then marks it done.
"""

from __future__ import annotations

import abc
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..data.format import EPISODES_DIR, MANIFEST_FILE, EpisodeInfo
from ..data.loader import CACHE_DIR, episode_files
from ..data.lock import DatasetLock
from ..data.manifest import Manifest
from ..data.outputs import claim_output_dir
from ..data.writer import (
    dataset_json,
    remove_stale_temporaries,
    write_dataset_json,
    write_episode,
)
from ..errors import ConfigError, OutputFolderError, SourceError, joint_mismatch
from ..robots.markers import MarkerSet
from ..robots.model import RobotModel
from ..sources.base import Source
from ..types import EpisodeArrays, JointFrame, SurfacePoint
from .episode import episode_info, fixed_recorded_at, recorded_at_now
from .parallel import ParallelOptions, WorkerContext, record_in_parallel
from .prompts import (
    AutoOperator,
    CollectionObserver,
    CollectionSummary,
    OperatorAction,
    OperatorInput,
    Progress,
)
from .protocol import ProtocolSpec, Recording, plan_recordings

ProgressFn = Callable[[float], None]
#: with worker processes, how often the parent saves the manifest [s]
MANIFEST_SAVE_S = 0.25


class Recorder(abc.ABC):
    """Records one episode at a time. real: a person touches (operator prompts between
    configurations); False: simulation sets postures and touches by itself."""

    joint_names: tuple[str, ...]
    rate_hz: float
    real: bool = False

    @abc.abstractmethod
    def set_configuration(self, index: int) -> None:
        """Put the robot in configuration `index` (sim: deterministic posture; real: no-op,
        the operator has moved it)."""

    @abc.abstractmethod
    def record(
        self,
        duration_s: float,
        *,
        target: SurfacePoint | None,
        episode_seed: int,
        on_progress: ProgressFn | None = None,
    ) -> EpisodeArrays:
        """One recording of `duration_s` [s], touched at `target` (None: no contact)."""

    def metadata(self) -> dict[str, Any]:
        return {"kind": type(self).__name__}

    def close(self) -> None:  # noqa: B027  (optional hook)
        """Release the source."""


class SimRecorder(Recorder):
    """The simulator (`unitac.sources.sim.SimSource`): set_configuration / record."""

    real = False

    def __init__(self, sim: Any) -> None:
        self.sim = sim
        self.joint_names = tuple(sim.joint_names)
        self.rate_hz = float(sim.rate_hz)

    def set_configuration(self, index: int) -> None:
        self.sim.set_configuration(index)

    def record(
        self,
        duration_s: float,
        *,
        target: SurfacePoint | None,
        episode_seed: int,
        on_progress: ProgressFn | None = None,
    ) -> EpisodeArrays:
        arrays: EpisodeArrays = self.sim.record(
            duration_s, target=target, episode_seed=episode_seed
        )
        if on_progress is not None:
            on_progress(1.0)
        return arrays

    def metadata(self) -> dict[str, Any]:
        return dict(self.sim.metadata())

    def close(self) -> None:
        close = getattr(self.sim, "close", None)
        if callable(close):
            close()


class StreamRecorder(Recorder):
    """A live source (Spot, Franka, replay): takes frames for the duration.

    Labels come from the protocol, since a person does the touching: in a touch recording
    every frame has contact=True and p_base = the target point moved by forward kinematics at
    that frame's q; f_base is unknown (NaN). Sources with extra signals expose them per frame
    as ``source.last_extra`` (name -> (k,) array), e.g. Franka ``tau_ext_hat_filtered``.
    Frames whose time does not advance (a poll that returned the same state) are dropped.
    """

    real = True

    def __init__(self, source: Source, robot: RobotModel) -> None:
        if tuple(source.joint_names) != tuple(robot.joint_names):
            raise SourceError(
                f"the source's joints differ from robot {robot.name!r}'s "
                f"({joint_mismatch(source.joint_names, robot.joint_names)})"
            )
        self.source = source
        self.robot = robot
        self.joint_names = tuple(robot.joint_names)
        self.rate_hz = float(source.rate_hz)
        self._frames: Iterator[JointFrame] | None = None

    def set_configuration(self, index: int) -> None:
        """Nothing to do: the operator has moved the robot."""

    def record(
        self,
        duration_s: float,
        *,
        target: SurfacePoint | None,
        episode_seed: int,
        on_progress: ProgressFn | None = None,
    ) -> EpisodeArrays:
        if self._frames is None:
            self._frames = iter(self.source.frames())
        ts: list[float] = []
        qs: list[np.ndarray] = []
        taus: list[np.ndarray] = []
        extras: dict[str, list[np.ndarray]] = {}
        t0: float | None = None
        last_report = 0.0
        for fr in self._frames:
            if t0 is None:
                t0 = fr.t
            elif fr.t <= ts[-1] + t0:
                continue
            ts.append(fr.t - t0)
            qs.append(np.asarray(fr.q, dtype=np.float64))
            taus.append(np.asarray(fr.tau, dtype=np.float64))
            for name, v in (getattr(self.source, "last_extra", None) or {}).items():
                extras.setdefault(name, []).append(np.asarray(v, dtype=np.float64))
            frac = min(1.0, ts[-1] / duration_s)
            if on_progress is not None and frac - last_report >= 0.1:
                on_progress(frac)
                last_report = frac
            if ts[-1] >= duration_s - 0.5 / self.rate_hz:
                break
        if not ts:
            raise SourceError(f"source {type(self.source).__name__} ended before recording")
        t = np.asarray(ts)
        q = np.stack(qs)
        tau = np.stack(taus)
        n = len(t)
        if target is None:
            contact = np.zeros(n, dtype=bool)
            p_base = np.full((n, 3), np.nan)
        else:
            contact = np.ones(n, dtype=bool)
            p_base = np.stack([self.robot.point_base(target.link, target.p_link, qi) for qi in q])
        extra = {k: np.stack(v) for k, v in extras.items() if len(v) == n}
        return EpisodeArrays(
            t=t,
            q=q,
            tau=tau,
            contact=contact,
            p_base=p_base,
            f_base=np.full((n, 3), np.nan),
            link=target.link if target is not None else None,
            extra=extra,
        )

    def metadata(self) -> dict[str, Any]:
        return dict(self.source.metadata())

    def close(self) -> None:
        self.source.close()


@dataclass(frozen=True)
class CollectionConfig:
    """What to collect. session: label stored in every episode (e.g. the day); seed: the one
    seed every recording's seed derives from; source: ``sim``/``spot``/``franka``/...;
    marker_ids: restrict to these markers (None: all)."""

    out: Path
    spec: ProtocolSpec
    markers: MarkerSet
    seed: int = 0
    instance: int = 0
    session: str = "session0"
    source: str = "sim"
    marker_ids: tuple[int, ...] | None = None

    def fingerprint(self, robot: RobotModel, rate_hz: float) -> dict[str, Any]:
        """Parameters a resumed run must share with the first one."""
        return {
            "robot": robot.name,
            "joint_names": list(robot.joint_names),
            "rate_hz": float(rate_hz),
            "protocol": self.spec.name,
            "configurations": self.spec.configurations,
            "duration_s": self.spec.duration_s,
            "points": self.spec.points,
            "seed": self.seed,
            "instance": self.instance,
            "session": self.session,
            "source": self.source,
            "markers": self.markers.to_json(),
            "marker_ids": list(self.marker_ids) if self.marker_ids is not None else None,
        }


def redo_keys(
    recordings: Sequence[Recording], marker: int | str, configuration: int | None = None
) -> list[str]:
    """Keys to record again for ``--redo MARKER`` (an id, or ``none`` for the no-contact
    recordings), in every configuration or only `configuration`."""
    if isinstance(marker, str) and marker.lower() in ("none", "no_contact"):
        sel = [r for r in recordings if r.kind == "no_contact"]
    else:
        try:
            mid = int(marker)
        except ValueError:
            raise ConfigError(f"--redo takes a marker id or 'none', got {marker!r}") from None
        sel = [r for r in recordings if r.marker_id == mid]
        if not sel:
            ids = sorted({r.marker_id for r in recordings if r.marker_id is not None})
            raise ConfigError(f"--redo {mid}: no such marker in this collection (markers: {ids})")
    if configuration is not None:
        confs = sorted({r.configuration for r in recordings})
        if configuration not in confs:
            raise ConfigError(
                f"--configuration {configuration} is not in 0..{confs[-1]}", field="configuration"
            )
        sel = [r for r in sel if r.configuration == configuration]
    return [r.key for r in sel]


class CollectionSession:
    """One run of a collection into `config.out` (creating it, or resuming it)."""

    def __init__(
        self,
        robot: RobotModel,
        recorder: Recorder | None,
        config: CollectionConfig,
        *,
        observer: CollectionObserver | None = None,
        operator: OperatorInput | None = None,
    ) -> None:
        self.robot = robot
        self.recorder = recorder
        self.config = config
        self.observer = observer or CollectionObserver()
        self.operator = operator or AutoOperator()
        self.recordings = plan_recordings(
            config.spec,
            config.markers,
            seed=config.seed,
            robot=robot,
            marker_ids=config.marker_ids,
        )

    @property
    def rate_hz(self) -> float:
        return self.recorder.rate_hz if self.recorder is not None else self.config.spec.rate_hz

    def _episode_info(self, rec: Recording, arrays: EpisodeArrays) -> EpisodeInfo:
        return episode_info(
            rec,
            arrays,
            session=self.config.session,
            instance=self.config.instance,
            rate_hz=self.rate_hz,
            recorded_at=recorded_at_now(fixed_recorded_at()),
        )

    def run(
        self,
        *,
        dry_run: bool = False,
        redo: Sequence[str] = (),
        run_info: dict[str, Any] | None = None,
        validate: bool = True,
        parallel: ParallelOptions | None = None,
    ) -> CollectionSummary:
        """Record every pending recording (``redo``: keys to record again first marked pending).

        dry_run: walk the protocol (observer) without recording, writing or waiting for anyone.
        validate: when something was recorded, load the folder once at the end (raises
        `DatasetError` if it does not load; builds the frame cache so the next load is fast).
        parallel: record configurations in worker processes or on Ray (simulated sources only;
        `unitac.collect.parallel`); the dataset is the same as without. Observers then get no
        ``on_frames`` and no per-recording ``on_recording`` fractions.
        """
        t_start = time.monotonic()
        out = Path(self.config.out)
        lock: DatasetLock | None = None
        if not dry_run:
            if self.recorder is None:
                raise ConfigError("a collection that records needs a source")
            if tuple(self.recorder.joint_names) != tuple(self.robot.joint_names):
                raise SourceError(
                    f"the source's joints differ from robot {self.robot.name!r}'s "
                    f"({joint_mismatch(self.recorder.joint_names, self.robot.joint_names)})"
                )
            if parallel is not None and parallel.active and self.recorder.real:
                raise ConfigError(
                    "a real robot records one configuration at a time, with a person touching "
                    "it: --workers and --ray are for the simulator (use --workers 1)",
                    field="workers",
                )
            claim_output_dir(out, kind="dataset")
            lock = DatasetLock(out)
            for msg in lock.acquire():
                self.observer.on_message(msg)
        try:
            return self._run_locked(
                out,
                dry_run=dry_run,
                redo=redo,
                run_info=run_info,
                validate=validate,
                t0=t_start,
                parallel=parallel if parallel is not None and parallel.active else None,
                token=lock.token if lock is not None else None,
            )
        finally:
            if lock is not None:
                lock.release()

    def _run_locked(
        self,
        out: Path,
        *,
        dry_run: bool,
        redo: Sequence[str],
        run_info: dict[str, Any] | None,
        validate: bool,
        t0: float,
        parallel: ParallelOptions | None = None,
        token: str | None = None,
    ) -> CollectionSummary:
        t_start = t0
        cfg = self.config
        manifest: Manifest | None = None
        if not dry_run and self.recorder is not None:
            manifest = self._open_dataset(out, self.recorder, redo=redo, run_info=run_info)
        done_before = {
            r.key for r in self.recordings if manifest is not None and manifest.is_done(r.key)
        }
        pending = [r for r in self.recordings if r.key not in done_before]
        self.observer.on_start(self.recordings, pending=len(pending), dry_run=dry_run)
        real = bool(self.recorder.real) if self.recorder is not None else cfg.source != "sim"
        tally = _Tally()
        interrupted = self._walk_interruptible(
            pending,
            tally,
            manifest,
            dry_run=dry_run,
            real=real,
            t_start=t_start,
            parallel=parallel,
            token=token,
        )
        if validate and not dry_run and not interrupted and tally.recorded:
            # read everything back once: proves the folder loads and builds the frame cache
            # that makes the next load (training) fast
            from ..data.loader import load_dataset

            ds = load_dataset(out)
            self.observer.on_message(
                f"validated: {len(ds.episodes)} episodes, {ds.n_frames} frames load cleanly"
            )
        planned_keys = {r.key for r in self.recordings}
        done_planned = len(planned_keys & set(manifest.done)) if manifest is not None else 0
        summary = CollectionSummary(
            out=str(out),
            recorded=tally.recorded,
            skipped=tally.skipped,
            already_done=len(done_before),
            pending=len(self.recordings) - done_planned if not dry_run else len(pending),
            planned=len(self.recordings),
            frames=tally.frames,
            wall_s=time.monotonic() - t_start,
            size_bytes=_folder_size(out) if not dry_run else 0,
            dry_run=dry_run,
            quit=tally.quit,
        )
        self.observer.on_done(summary)
        if interrupted:
            raise KeyboardInterrupt
        return summary

    def _open_dataset(
        self,
        out: Path,
        recorder: Recorder,
        *,
        redo: Sequence[str],
        run_info: dict[str, Any] | None,
    ) -> Manifest:
        """Prepare `out` for recording (locked by the caller): clear stale temporaries, refuse
        another tool's episodes, open (or resume) the manifest, write dataset.json once, mark the
        `redo` keys pending and log this run."""
        cfg = self.config
        (out / EPISODES_DIR).mkdir(parents=True, exist_ok=True)
        # only the temporaries of writers that are gone (this process holds the lock)
        remove_stale_temporaries(out / EPISODES_DIR)
        remove_stale_temporaries(out)
        if not (out / MANIFEST_FILE).exists() and episode_files(out):
            # episodes that no unitac collection recorded (another tool's): never overwrite
            raise OutputFolderError(
                f"holds episodes but no {MANIFEST_FILE}, so `unitac collect` did not write "
                "them; refusing to record into it (collect into another --out)",
                path=str(out),
            )
        manifest = Manifest.open(out, cfg.fingerprint(self.robot, self.rate_hz))
        lost = manifest.reconcile(out)
        if lost:
            shown = ", ".join(lost[:5]) + (", ..." if len(lost) > 5 else "")
            self.observer.on_message(
                f"{len(lost)} recordings listed in manifest.json have no file in "
                f"{EPISODES_DIR}/ ({shown}); recording them again"
            )
        if not (out / "dataset.json").exists():
            write_dataset_json(
                out,
                dataset_json(
                    robot=self.robot.name,
                    joint_names=self.robot.joint_names,
                    rate_hz=self.rate_hz,
                    instance=cfg.instance,
                    markers=cfg.markers,
                    source=recorder.metadata(),
                    seeds={"collection": cfg.seed},
                    collection=manifest.fingerprint | {"markers": None},
                    robot_profile=self.robot.profile.to_json(),
                ),
            )
        if redo:
            manifest.forget(redo)
        manifest.add_run(
            (run_info or {}) | {"started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        )
        return manifest

    def _walk_interruptible(
        self,
        pending: Sequence[Recording],
        tally: _Tally,
        manifest: Manifest | None,
        *,
        dry_run: bool,
        real: bool,
        t_start: float,
        parallel: ParallelOptions | None,
        token: str | None,
    ) -> bool:
        """Walk `pending` (in workers when `parallel` and more than one configuration, or Ray);
        True when Ctrl-C stopped it. The manifest ends in protocol order either way."""
        try:
            # one configuration (or a resume inside one) gains nothing from local workers
            many = len({r.configuration for r in pending}) > 1 or (
                parallel is not None and parallel.ray is not None
            )
            if parallel is not None and not dry_run and many:
                self._walk_parallel(pending, tally, manifest, parallel, token=token)
            else:
                self._walk(pending, tally, manifest, dry_run=dry_run, real=real, t_start=t_start)
        except KeyboardInterrupt:
            # Ctrl-C: every finished recording is on disk; say so, then let the caller stop
            tally.quit = True
            self.observer.on_message("interrupted: the recording in progress was not kept")
            return True
        finally:
            if manifest is not None:
                self._manifest_in_protocol_order(manifest)
        return False

    def _walk(
        self,
        pending: Sequence[Recording],
        tally: _Tally,
        manifest: Manifest | None,
        *,
        dry_run: bool,
        real: bool,
        t_start: float,
    ) -> None:
        n_conf = self.config.spec.configurations
        current_conf: int | None = None
        for rec in pending:
            if rec.configuration != current_conf:
                current_conf = rec.configuration
                self.observer.on_configuration(rec.configuration, n_conf, real=real)
                if dry_run:  # a dry run shows every step but waits for nobody
                    self.observer.on_target(rec)
                    continue
                ready = self.operator.configuration_ready(rec.configuration, n_conf, real=real)
                if ready is OperatorAction.QUIT:
                    tally.quit = True
                    return
                if self.recorder is not None:
                    self.recorder.set_configuration(rec.configuration)
            self.observer.on_target(rec)
            if dry_run:
                continue
            action = self.operator.ready_to_record(rec)
            if action is OperatorAction.QUIT:
                tally.quit = True
                return
            if action is OperatorAction.NEXT:
                tally.skipped += 1
                continue
            while True:
                info = self._record_one(rec, tally.recorded, len(pending), t_start)
                if manifest is not None:
                    manifest.mark_done(rec.key, n_frames=info.n_frames)
                self.observer.on_recorded(rec, info)
                tally.recorded += 1
                tally.frames += info.n_frames
                answer = self.operator.review(rec, info)
                if answer is OperatorAction.REDO:
                    self.observer.on_message(f"recording {rec.key} again")
                    continue
                if answer is OperatorAction.QUIT:
                    tally.quit = True
                    return
                break

    def _walk_parallel(
        self,
        pending: Sequence[Recording],
        tally: _Tally,
        manifest: Manifest | None,
        options: ParallelOptions,
        *,
        token: str | None,
    ) -> None:
        """The configurations in worker processes (or on Ray); this process keeps the manifest."""
        if self.recorder is None:
            raise ConfigError("a collection that records needs a source")
        cfg = self.config
        ctx = WorkerContext(
            recorder=self.recorder,
            out=str(cfg.out),
            token=token,
            joint_names=tuple(self.robot.joint_names),
            session=cfg.session,
            instance=cfg.instance,
            rate_hz=self.rate_hz,
            duration_s=cfg.spec.duration_s,
            recorded_at=fixed_recorded_at(),
            write=options.ray is None,
        )
        n_conf = cfg.spec.configurations

        def started(k: int) -> None:
            self.observer.on_configuration(k, n_conf, real=False)

        saved = [time.monotonic()]

        def recorded(rec: Recording, info: EpisodeInfo) -> None:
            if manifest is not None:
                # the file is in place; with workers the manifest is saved at most every
                # MANIFEST_SAVE_S: one save per episode (~20 ms of fsync) caps the whole
                # collection (docs/benchmarks.md). A kill loses only the listing of the last
                # episodes: the resume records them again, to the same bytes.
                manifest.done[rec.key] = int(info.n_frames)
                if time.monotonic() - saved[0] >= MANIFEST_SAVE_S:
                    manifest.save()
                    saved[0] = time.monotonic()
            self.observer.on_target(rec)
            self.observer.on_recorded(rec, info)
            tally.recorded += 1
            tally.frames += info.n_frames

        try:
            record_in_parallel(
                pending, ctx, options, on_configuration=started, on_recorded=recorded
            )
        finally:
            if manifest is not None:
                manifest.save()

    def _manifest_in_protocol_order(self, manifest: Manifest) -> None:
        """List done recordings in protocol order (workers, resumes and redos finish in any
        order), so the same dataset always has the same manifest."""
        rank = {r.key: i for i, r in enumerate(self.recordings)}
        order = sorted(manifest.done, key=lambda key: rank.get(key, len(rank)))
        if order != list(manifest.done):
            manifest.done = {key: manifest.done[key] for key in order}
            manifest.save()

    def _record_one(self, rec: Recording, done: int, total: int, t_start: float) -> EpisodeInfo:
        if self.recorder is None:
            raise ConfigError("a collection that records needs a source")

        def progress(frac: float) -> None:
            self.observer.on_recording(Progress(done, total, rec, frac, time.monotonic() - t_start))

        progress(0.0)
        arrays = self.recorder.record(
            self.config.spec.duration_s,
            target=rec.target,
            episode_seed=rec.episode_seed,
            on_progress=progress,
        )
        info = self._episode_info(rec, arrays)
        write_episode(self.config.out, arrays, info, self.robot.joint_names)
        self.observer.on_frames(rec, arrays)
        return info


@dataclass
class _Tally:
    recorded: int = 0
    skipped: int = 0
    frames: int = 0
    quit: bool = False


def _folder_size(path: Path) -> int:
    """Bytes of the dataset proper: episodes and JSON files, not the derived cache."""
    if not path.is_dir():
        return 0
    return sum(
        p.stat().st_size
        for p in path.rglob("*")
        if p.is_file() and p.relative_to(path).parts[0] != CACHE_DIR
    )
