"""The configurations of a collection as Ray tasks (``unitac collect --ray auto|ADDRESS``).

A task builds its recorder from the `WorkerContext` as JSON (`dumps_context`: nothing is
unpickled by this code), records one configuration and returns its episodes as
Parquet bytes; `unitac.collect.parallel.record_in_parallel` writes them here, under the lock,
since the cluster's nodes need not share this machine's disk. Needs the ``ray`` extra.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

from ..errors import DependencyError, SourceError, UniTacError
from .parallel import (
    ConfigurationJob,
    EpisodeDone,
    Message,
    WorkerContext,
    dumps_context,
    job_failure,
    loads_context,
    run_job,
)


def _ray_job(text: str, job: ConfigurationJob) -> list[EpisodeDone]:
    """One configuration on a Ray worker (`text`: the `WorkerContext` as JSON): its episodes
    as Parquet bytes."""
    try:
        ctx: WorkerContext = loads_context(text)
    except UniTacError as e:
        raise SourceError(str(e)) from None
    out: list[EpisodeDone] = []
    try:
        run_job(ctx, job, out.append)
    except UniTacError as e:
        # our errors carry keyword-only fields that do not unpickle: send the text
        raise SourceError(str(e)) from None
    finally:
        ctx.recorder.close()
    return out


def run_on_ray(
    jobs: Sequence[ConfigurationJob], ctx: WorkerContext, address: str
) -> Iterator[Message]:
    """Run `jobs` as Ray tasks (one CPU each); yields messages as tasks finish."""
    text = dumps_context(ctx)
    try:
        import ray  # type: ignore[import-not-found,unused-ignore]
    except ImportError:
        raise DependencyError("ray", "ray") from None
    started = False
    if not ray.is_initialized():
        ray.init(address=None if address == "auto" else address, log_to_driver=False)
        started = True
    refs: dict[Any, ConfigurationJob] = {}
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_ray_job)
        ctx_ref = ray.put(text)
        refs = {task.remote(ctx_ref, job): job for job in jobs}
        waiting = list(refs)
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=1)
            for ref in ready:
                k = refs[ref].configuration
                try:
                    done: list[EpisodeDone] = ray.get(ref)
                except ray.exceptions.RayTaskError as e:
                    cause = e.cause if isinstance(e.cause, UniTacError) else None
                    if cause is not None:
                        raise job_failure(k, str(cause), True) from None
                    raise job_failure(k, str(e), False) from None
                yield ("start", k, None)
                for d in done:
                    yield ("episode", k, d)
                yield ("job", k, len(done))
    finally:
        for ref in refs:
            if not _ready(ray, ref):  # interrupted or failed: stop what still runs
                ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


def _ready(ray: Any, ref: Any) -> bool:
    ready, _ = ray.wait([ref], timeout=0)
    return bool(ready)
