"""A simulated collection spread over worker processes, on this machine or on a Ray cluster.

The unit of work is one configuration: a worker settles the posture once, then records that
configuration's pending recordings in protocol order. Every recording's arrays depend only on
(seed, instance, configuration, episode seed) (`unitac.sources.sim.SimSource.record`), so the
files are the same whichever worker records them, in whatever order: the dataset is
byte-identical to a one-process run apart from each episode's ``recorded_at`` stamp (set
``SOURCE_DATE_EPOCH`` to fix that too).

Local workers (``--workers N``) are spawned processes that build their own recorder from a JSON
description of the parent's (`dumps_context`: the recorder class, the robot profile and the
simulator's arguments; nothing is unpickled by this code). The parent holds the dataset-folder lock
for the whole run (`unitac.data.lock`) and hands the workers its token; a worker checks that its
parent is alive and still holds the lock (`verify_lock`) before it writes each episode, atomically,
under its own pid (the temporary-file scheme of `unitac.data.writer`), then reports it; the parent
alone writes ``manifest.json`` (after the file is in place), so a resume after a kill anywhere
records again exactly what is missing. On Linux a worker is killed with its parent
(``PR_SET_PDEATHSIG``), so an orphan never writes into a folder a later run has locked.

On Ray (``--ray auto|ADDRESS``) the tasks run where the cluster puts them, which need not share
this machine's disk: a task returns its episodes as Parquet bytes, and this process writes them
(atomically, under the lock) and marks them done. Every node needs the same unitac installed,
and a robot from a description file needs that file at the same path (built-in robots are
rebuilt by name).
"""

from __future__ import annotations

import ctypes
import importlib
import json
import multiprocessing
import os
import queue
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pyarrow.parquet as pq

from ..data.format import EpisodeInfo
from ..data.lock import verify_lock
from ..data.writer import atomic_write_bytes, episode_table, write_episode
from ..errors import ConfigError, SourceError, UniTacError
from ..types import EpisodeArrays
from .episode import episode_info, recorded_at_now
from .protocol import Recording

if TYPE_CHECKING:
    from .session import Recorder

#: how long the parent waits for a worker's next message before checking that all still run [s]
POLL_S = 0.5
#: Linux prctl option: signal this process when its parent dies
_PR_SET_PDEATHSIG = 1


def default_workers() -> int:
    """One worker per core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover  (not Linux)
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class ParallelOptions:
    """How a simulated collection spreads out.

    workers: local worker processes (1: record in this process, as before); ray: run on a Ray
    cluster instead of local processes: ``"auto"`` (the cluster Ray finds: ``RAY_ADDRESS``, or
    the latest ``ray start`` on this machine; else a new local Ray instance) or an address such
    as ``ray://head:10001`` (None: local).
    """

    workers: int = 1
    ray: str | None = None

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ConfigError(f"must be >= 1, got {self.workers}", field="workers")
        if self.ray is not None and not self.ray.strip():
            raise ConfigError("give 'auto' or a cluster address", field="ray")

    @property
    def active(self) -> bool:
        """Whether recording leaves this process."""
        return self.ray is not None or self.workers > 1


@dataclass(frozen=True)
class WorkerContext:
    """What every job of one run shares.

    recorder: the (simulated) recorder, rebuilt in each worker from its JSON description
    (`recorder_spec`); out: dataset folder; token: the parent's lock token (checked before each
    write); duration_s: recording length [s]; rate_hz: sample rate [Hz]; recorded_at: fixed stamp
    (None: wall clock); write: the worker writes episode files itself (local), else it returns their
    bytes (Ray).
    """

    recorder: Recorder
    out: str
    token: str | None
    joint_names: tuple[str, ...]
    session: str
    instance: int
    rate_hz: float
    duration_s: float
    recorded_at: str | None
    write: bool


@dataclass(frozen=True)
class ConfigurationJob:
    """The pending recordings of one configuration, in protocol order."""

    configuration: int
    recordings: tuple[Recording, ...]


@dataclass(frozen=True)
class EpisodeDone:
    """A finished recording: its metadata, and its Parquet file when the worker did not write it."""

    info: EpisodeInfo
    data: bytes | None = None


#: the "format" of `dumps_context`'s JSON
CONTEXT_FORMAT = "unitac-worker-context/1"
_CONTEXT_FIELDS = ("out", "token", "session", "instance", "rate_hz", "duration_s", "recorded_at")


def _plain(value: Any) -> Any:
    """JSON for what `json` does not know: read-only mappings (a profile's actions) as objects,
    numpy scalars and arrays as numbers and lists."""
    if isinstance(value, Mapping):
        return dict(value)
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON")


def recorder_spec(recorder: Any) -> dict[str, Any]:
    """A JSON description from which a worker builds the same recorder (`build_recorder`):
    the class (`SimRecorder` or a subclass, whose ``spec_kwargs()`` may add JSON keyword
    arguments), the robot's profile and the `SimSource` arguments. `ConfigError` for a
    recorder that cannot be described so (another source, or a simulator given model objects).
    """
    from .session import SimRecorder

    sim = getattr(recorder, "sim", None)
    args = getattr(sim, "build_args", None)
    if not isinstance(recorder, SimRecorder) or sim is None or args is None:
        what = "a simulator built with model objects" if sim is not None else type(recorder)
        raise ConfigError(
            f"this source ({what}) cannot be sent to worker processes; use --workers 1",
            field="workers",
        )
    cls = type(recorder)
    spec_kwargs = getattr(recorder, "spec_kwargs", None)
    return {
        "class": f"{cls.__module__}:{cls.__qualname__}",
        "kwargs": dict(spec_kwargs()) if callable(spec_kwargs) else {},
        "robot_profile": sim.robot.profile.to_json(),
        "sim": dict(args),
    }


def build_recorder(spec: Mapping[str, Any]) -> Recorder:
    """The recorder `recorder_spec` described, with its own simulator (in a worker)."""
    from ..robots.record import robot_from_profile_json
    from ..sources.sim import SimSource  # type: ignore[attr-defined,unused-ignore]
    from .session import SimRecorder

    module, _, qualname = str(spec["class"]).partition(":")
    cls: Any = importlib.import_module(module)
    for part in qualname.split("."):
        cls = getattr(cls, part)
    if not (isinstance(cls, type) and issubclass(cls, SimRecorder)):
        raise ConfigError(f"{spec['class']} is not a SimRecorder", field="recorder")
    robot = robot_from_profile_json(spec["robot_profile"], source="worker context")
    recorder: Recorder = cls(SimSource(robot, **spec["sim"]), **spec["kwargs"])
    return recorder


def dumps_context(ctx: WorkerContext) -> str:
    """`ctx` as JSON text for the workers (`loads_context`); the recorder as `recorder_spec`.
    Raises `ConfigError` when the source cannot travel."""
    doc: dict[str, Any] = {"format": CONTEXT_FORMAT}
    doc.update({k: getattr(ctx, k) for k in _CONTEXT_FIELDS})
    doc["joint_names"] = list(ctx.joint_names)
    doc["write"] = ctx.write
    doc["recorder"] = recorder_spec(ctx.recorder)
    try:
        return json.dumps(doc, default=_plain)
    except (TypeError, ValueError) as e:
        raise ConfigError(
            f"this source cannot be sent to worker processes ({e}); use --workers 1",
            field="workers",
        ) from None


def loads_context(text: str) -> WorkerContext:
    """The `WorkerContext` `dumps_context` wrote, with a recorder of its own."""
    doc = json.loads(text)
    if doc.get("format") != CONTEXT_FORMAT:
        raise ConfigError(
            f"worker context format {doc.get('format')!r}; this unitac reads {CONTEXT_FORMAT}",
            field="format",
        )
    return WorkerContext(
        recorder=build_recorder(doc["recorder"]),
        joint_names=tuple(doc["joint_names"]),
        write=bool(doc["write"]),
        **{k: doc[k] for k in _CONTEXT_FIELDS},
    )


def plan_jobs(pending: Sequence[Recording]) -> list[ConfigurationJob]:
    """Group pending recordings by configuration (first-seen order, protocol order inside)."""
    groups: dict[int, list[Recording]] = {}
    for rec in pending:
        groups.setdefault(rec.configuration, []).append(rec)
    return [ConfigurationJob(k, tuple(v)) for k, v in groups.items()]


def episode_bytes(arrays: EpisodeArrays, info: EpisodeInfo, joint_names: Sequence[str]) -> bytes:
    """The bytes `unitac.data.writer.write_episode` would write for this episode."""
    sink = pa.BufferOutputStream()
    pq.write_table(episode_table(arrays, info, joint_names), sink, compression="snappy")
    data: bytes = sink.getvalue().to_pybytes()
    return data


def run_job(
    ctx: WorkerContext,
    job: ConfigurationJob,
    emit: Callable[[EpisodeDone], None],
    *,
    parent_pid: int | None = None,
) -> int:
    """Record one configuration's recordings (in a worker); returns how many.

    parent_pid: the process this worker writes for; each write first checks that it still
    runs and holds the lock (`SourceError` / `DatasetLockedError` otherwise, nothing written).
    """
    rec_ = ctx.recorder
    rec_.set_configuration(job.configuration)
    for rec in job.recordings:
        arrays = rec_.record(ctx.duration_s, target=rec.target, episode_seed=rec.episode_seed)
        info = episode_info(
            rec,
            arrays,
            session=ctx.session,
            instance=ctx.instance,
            rate_hz=ctx.rate_hz,
            recorded_at=recorded_at_now(ctx.recorded_at),
        )
        if not ctx.write:
            emit(EpisodeDone(info, episode_bytes(arrays, info, ctx.joint_names)))
            continue
        if parent_pid is not None and os.getppid() != parent_pid:
            raise SourceError(f"the collection (pid {parent_pid}) is gone; not writing {rec.key}")
        if ctx.token is not None:
            verify_lock(ctx.out, ctx.token)
        write_episode(ctx.out, arrays, info, ctx.joint_names)
        emit(EpisodeDone(info))
    return len(job.recordings)


def _die_with_parent(parent_pid: int) -> None:
    """Linux: have the kernel kill this worker when its parent dies; leave if it already has."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover  (no prctl)
            pass
    if os.getppid() != parent_pid:
        os._exit(1)


def _worker_main(inbox: Any, tasks: Any, events: Any, parent_pid: int) -> None:
    """A local worker: its context (JSON, `loads_context`) from `inbox`, then jobs from `tasks`
    until None; messages to `events`: ("start", k, None), ("episode", k, EpisodeDone),
    ("job", k, n), ("error", k, (text, ours))."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _die_with_parent(parent_pid)
    # the context comes through a queue, not the spawn arguments: a worker that dies while the
    # parent writes those would block the parent
    ctx = loads_context(inbox.get())
    try:
        while (job := tasks.get()) is not None:
            k = job.configuration
            events.put(("start", k, None))

            def emit(done: EpisodeDone, k: int = k) -> None:
                events.put(("episode", k, done))

            try:
                n = run_job(ctx, job, emit, parent_pid=parent_pid)
            except UniTacError as e:
                events.put(("error", k, (str(e), True)))
                return
            except Exception:
                events.put(("error", k, (traceback.format_exc(), False)))
                return
            events.put(("job", k, n))
    finally:
        ctx.recorder.close()
        events.close()
        events.join_thread()  # every message is in the pipe before this process ends


def _dead_worker(procs: Sequence[Any], *, all_gone_is_error: bool) -> SourceError | None:
    """The error to stop with when a worker died (and, with nothing more to read, when all
    ended); None while all is well."""
    for p in procs:
        if p.exitcode not in (None, 0):
            return SourceError(
                f"collection worker {p.name} (pid {p.pid}) died with {exit_text(p.exitcode)}; "
                "finished recordings are kept, run the same command again to resume"
            )
    if all_gone_is_error and all(p.exitcode is not None for p in procs):
        return SourceError("the collection workers ended before every job was done")
    return None


def exit_text(code: int | None) -> str:
    """How a worker process ended, from its exit code: ``signal NAME`` (killed) or ``exit
    code N``."""
    if code is not None and code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"exit code {code}"


def job_failure(k: int, text: str, ours: bool) -> Exception:
    """The error a failed job raises here: ours (`UniTacError`) as one `SourceError` line naming
    the configuration, anything else (a bug) with the worker's traceback."""
    if ours:
        return SourceError(f"configuration {k}: {text}")
    return RuntimeError(f"collection worker failed in configuration {k}:\n{text}")


#: (kind, configuration, payload): see `_worker_main`
Message = tuple[str, int, Any]


def _run_local(
    jobs: Sequence[ConfigurationJob], ctx: WorkerContext, workers: int
) -> Iterator[Message]:
    """Run `jobs` on `workers` spawned processes; yields their messages as they come."""
    text = dumps_context(ctx)
    mp = multiprocessing.get_context("spawn")
    tasks: Any = mp.Queue()
    events: Any = mp.Queue()
    for job in jobs:
        tasks.put(job)
    n = max(1, min(workers, len(jobs)))
    inboxes: list[Any] = [mp.Queue() for _ in range(n)]
    procs = [
        mp.Process(
            target=_worker_main,
            args=(inboxes[i], tasks, events, os.getpid()),
            name=f"unitac-collect-{i}",
            daemon=True,
        )
        for i in range(n)
    ]
    for inbox in inboxes:
        inbox.put(text)
        tasks.put(None)
    try:
        for p in procs:
            p.start()
        finished = 0
        checked = time.monotonic()
        failure: SourceError | None = None  # a worker died: take what was sent, then stop
        while finished < len(jobs):
            try:
                msg: Message = events.get(timeout=POLL_S if failure is None else 0.1)
            except queue.Empty:
                if failure is not None:
                    raise failure from None
                failure = _dead_worker(procs, all_gone_is_error=True)
                continue
            if failure is None and time.monotonic() - checked > POLL_S:
                failure = _dead_worker(procs, all_gone_is_error=False)  # also while others talk
                checked = time.monotonic()
            if msg[0] == "error":
                raise job_failure(msg[1], *msg[2])
            if msg[0] == "job":
                finished += 1
            yield msg
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=10)
        for q in (tasks, events, *inboxes):
            q.cancel_join_thread()  # a dead worker's unread messages must not hold us
            q.close()


def record_in_parallel(
    pending: Sequence[Recording],
    ctx: WorkerContext,
    options: ParallelOptions,
    *,
    on_configuration: Callable[[int], None],
    on_recorded: Callable[[Recording, EpisodeInfo], None],
) -> None:
    """Record `pending` as `options` says; calls `on_configuration(k)` when a configuration
    starts and `on_recorded(rec, info)` once each episode file is in place (from a worker, or
    written here from the bytes a Ray task returned)."""
    jobs = plan_jobs(pending)
    if not jobs:
        return
    by_key = {r.key: r for r in pending}
    if options.ray is not None:
        from .on_ray import run_on_ray

        messages = run_on_ray(jobs, ctx, options.ray)
    else:
        messages = _run_local(jobs, ctx, options.workers)
    for kind, k, payload in messages:
        if kind == "start":
            on_configuration(k)
        elif kind == "episode":
            done: EpisodeDone = payload
            if done.data is not None:
                atomic_write_bytes(Path(ctx.out) / done.info.file, done.data)
            on_recorded(by_key[done.info.key], done.info)


__all__ = [
    "ConfigurationJob",
    "EpisodeDone",
    "ParallelOptions",
    "WorkerContext",
    "build_recorder",
    "default_workers",
    "dumps_context",
    "episode_bytes",
    "loads_context",
    "plan_jobs",
    "record_in_parallel",
    "recorder_spec",
    "run_job",
]
