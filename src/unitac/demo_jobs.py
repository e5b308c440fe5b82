"""The robots of ``unitac demo --jobs N``: one spawned worker process per robot, N at once.

Each worker runs one robot's whole demo (`unitac.demo._run_robot`: collections, every method x
split, the live bundle, its calibration, the report) exactly as the one-process demo does, with
the same seeds: every file it writes is the same as a ``--jobs 1`` run's (the timings aside, and
the torch thread count named in the report's ``meta["machine"]``). The parent keeps the overall
progress and prints what the workers send, a whole message at a time, each line prefixed by its
robot (``[fr3] ...``), so two robots' lines never mix within a line. The docs (results.md,
results.json, the curves) are written once by the parent after all robots.

A worker ignores Ctrl-C (the parent's to handle: it stops every worker, and a second run resumes
the collections); on Linux it dies with its parent (``PR_SET_PDEATHSIG``). A worker's UniTacError
reaches the user as one line naming the robot (its traceback only behind ``--debug``); a worker
that dies (e.g. killed for memory) stops the demo with a one-line error too.
"""

from __future__ import annotations

import io
import multiprocessing
import os
import queue
import signal
import sys
import traceback
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from .errors import UniTacError

if TYPE_CHECKING:
    from .demo import DemoOptions

#: how long the parent waits for a worker's message before checking that all still run [s]
POLL_S = 0.5


def default_jobs(n_robots: int) -> int:
    """Robots at once when ``--jobs`` is not given: one per robot, at most one per core."""
    from .collect.parallel import default_workers

    return max(1, min(n_robots, default_workers()))


class RemoteTraceback(Exception):
    """A worker's traceback, as the cause of the error it raised here (``--debug`` shows it)."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self.text = text

    def __str__(self) -> str:
        return self.text


class _RemoteSteps:
    """The overall progress bar's `update` inside a worker: each step goes to the parent."""

    def __init__(self, events: Any, name: str) -> None:
        self.events, self.name = events, name

    def update(self, n: int = 1, *, what: str | None = None) -> None:
        self.events.put(("step", self.name, (n, what)))


class _LineSender(io.TextIOBase):
    """A worker's sys.stdout / sys.stderr: complete lines go to the parent as one "log"
    message per write (what the collector prints), the rest when a newline or `close` comes."""

    def __init__(self, events: Any, name: str) -> None:
        super().__init__()
        self.events, self.name, self._buf = events, name, ""

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        self._buf += text
        if "\n" in self._buf:
            done, self._buf = self._buf.rsplit("\n", 1)
            self.events.put(("log", self.name, done))
        return len(text)

    def close(self) -> None:
        if self._buf:
            self.events.put(("log", self.name, self._buf))
            self._buf = ""
        super().close()


def _worker_main(
    name: str,
    opts: DemoOptions,
    methods: tuple[str, ...],
    splits: tuple[str, ...],
    threads: int,
    events: Any,
    parent_pid: int,
) -> None:
    """One robot's demo in this (spawned) process; messages to `events`: ("log", name, text),
    ("step", name, (n, what)), then ("done", name, {"results", "meta"}) or ("error", name,
    (text, ours, traceback))."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    from .collect.parallel import _die_with_parent

    _die_with_parent(parent_pid)
    import torch

    from .demo import _run_robot

    torch.set_num_threads(threads)

    def log(text: str) -> None:
        events.put(("log", name, text))

    out = _LineSender(events, name)
    sys.stdout = sys.stderr = out  # the collector's own lines: prefixed by the parent too
    try:
        doc = _run_robot(name, opts, methods, splits, overall=_RemoteSteps(events, name), log=log)
    except UniTacError as e:
        events.put(("error", name, (str(e), True, traceback.format_exc())))
    except Exception as e:  # a bug: one line here, the traceback behind --debug
        events.put(("error", name, (f"{type(e).__name__}: {e}", False, traceback.format_exc())))
    else:
        events.put(("done", name, doc))
    finally:
        out.close()
        sys.stdout, sys.stderr = sys.__stdout__, sys.__stderr__
        events.close()
        events.join_thread()  # every message is in the pipe before this process ends


def worker_failure(name: str, text: str, ours: bool, tb: str) -> Exception:
    """The error a failed robot raises in the parent: one line naming the robot (ours: a
    `UniTacError`; a bug: a RuntimeError), the worker's traceback as its cause."""
    err: Exception
    if ours:
        err = UniTacError(f"{name}: {text}")
    else:
        err = RuntimeError(f"{name} demo worker failed: {text}")
    err.__cause__ = RemoteTraceback(tb)
    return err


def _exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"exit code {code}"


def run_robots(
    names: Sequence[str],
    opts: DemoOptions,
    methods: tuple[str, ...],
    splits: tuple[str, ...],
    *,
    jobs: int,
    overall: Any,
    log: Callable[[str], None],
) -> dict[str, dict[str, Any]]:
    """Run `names` on up to `jobs` worker processes at once; {robot: {"results", "meta"}} in
    the order of `names`. Each worker gets ``threads // jobs`` torch threads (at least 1) and
    its collections ``cores // jobs`` processes, unless `opts` sets them."""
    import torch

    from .collect.parallel import default_workers

    threads = max(1, torch.get_num_threads() // jobs)
    if opts.collect_workers is None:
        opts = replace(opts, collect_workers=max(1, default_workers() // jobs))
    opts = replace(opts, progress=False)  # the parent's overall bar only
    mp = multiprocessing.get_context("spawn")
    events: Any = mp.Queue()
    pending = list(names)
    running: dict[str, Any] = {}
    docs: dict[str, dict[str, Any]] = {}
    try:
        while pending or running:
            while pending and len(running) < jobs:
                name = pending.pop(0)
                args = (name, opts, methods, splits, threads, events, os.getpid())
                p = mp.Process(target=_worker_main, args=args, name=f"unitac-demo-{name}")
                p.start()
                running[name] = p
            try:
                kind, name, payload = events.get(timeout=POLL_S)
            except queue.Empty:
                _check_alive(running)
                continue
            if kind == "log":
                for line in str(payload).split("\n"):
                    log(f"[{name}] {line}".rstrip())
            elif kind == "step":
                overall.update(payload[0], what=payload[1])
            elif kind == "done":
                docs[name] = payload
                running.pop(name).join()
            elif kind == "error":
                raise worker_failure(name, *payload)
    finally:
        _stop(list(running.values()))
        events.cancel_join_thread()
        events.close()
    return {n: docs[n] for n in names}


def _check_alive(running: dict[str, Any]) -> None:
    """Raise when a worker ended without its results (killed, or crashed outside Python)."""
    for name, p in running.items():
        if p.exitcode is not None:
            raise UniTacError(
                f"{name}: the demo worker (pid {p.pid}) died with {_exit_text(p.exitcode)}; "
                "collected data is kept, run the same command again to resume"
            )


def _stop(procs: Sequence[Any]) -> None:
    """End the workers still running (their collection workers die with them)."""
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=10)
