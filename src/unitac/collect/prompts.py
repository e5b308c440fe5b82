"""How a collection talks to people: observers (show) and operator input (decide).

`CollectionObserver` is told what happens (a target to touch, recording progress, done); the
terminal printer and the tqdm progress bar are observers, and the web viewer provides another.
`OperatorInput` answers the collector's questions (ready? keep or redo?); `AutoOperator` answers
at once (simulation), `TerminalOperator` reads the keyboard, and a viewer can implement its own
(record / next / redo buttons) by feeding a `QueueOperator`.
"""

from __future__ import annotations

import enum
import queue
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import IO, TYPE_CHECKING, Any

from .._progress import ProgressBar, progress_bar
from ..errors import UniTacError

if TYPE_CHECKING:
    from ..data.format import EpisodeInfo
    from ..types import EpisodeArrays
    from .protocol import Recording


class OperatorAction(enum.Enum):
    """What the operator wants: record the target now, go to the next one without recording
    (skip; it stays pending), record the last one again, or stop (progress is kept)."""

    RECORD = "record"
    NEXT = "next"
    REDO = "redo"
    QUIT = "quit"


@dataclass(frozen=True)
class Progress:
    """Where a collection stands.

    done / total: recordings finished / planned in this run; fraction: of the current
    recording, 0..1; elapsed_s: wall time of this run [s].
    """

    done: int
    total: int
    recording: Recording | None
    fraction: float
    elapsed_s: float


@dataclass(frozen=True)
class CollectionSummary:
    """What a run did. size_bytes: episodes + JSON on disk (not the derived cache); wall_s:
    this run's wall time [s], validation included."""

    out: str
    recorded: int
    skipped: int
    already_done: int
    pending: int
    planned: int
    frames: int
    wall_s: float
    size_bytes: int
    dry_run: bool
    quit: bool

    def lines(self) -> list[str]:
        mb = self.size_bytes / 1e6
        if self.dry_run:
            return [
                f"dry run: {self.pending} recordings to do of {self.planned} planned; "
                "nothing recorded"
            ]
        return [
            f"dataset {self.out}",
            f"  recordings: {self.recorded} recorded now, {self.already_done} done before, "
            f"{self.skipped} skipped, {self.pending} pending, of {self.planned} planned",
            f"  frames recorded now: {self.frames}",
            f"  wall time: {self.wall_s:.1f} s; size on disk: {mb:.2f} MB",
        ]


class CollectionObserver:
    """Hooks called by the collector; every method is optional (defaults do nothing).

    Order: on_start, then per configuration on_configuration, and per recording on_target,
    on_recording (fraction 0 .. 1, at least twice), on_frames, on_recorded; finally on_done.
    """

    def on_start(self, recordings: Sequence[Recording], *, pending: int, dry_run: bool) -> None:
        """The plan (every recording) and how many are still to do."""

    def on_configuration(self, index: int, total: int, *, real: bool) -> None:
        """A new posture: simulation sets it; on a real robot the operator moves the robot."""

    def on_target(self, recording: Recording) -> None:
        """Show what to touch next (marker id, link/region, coordinates); None target: hands off."""

    def on_recording(self, progress: Progress) -> None:
        """Progress within the current recording."""

    def on_frames(self, recording: Recording, arrays: EpisodeArrays) -> None:
        """The recorded arrays (posture ``arrays.q``, torque traces), once on disk."""

    def on_recorded(self, recording: Recording, info: EpisodeInfo) -> None:
        """A recording is safely on disk."""

    def on_message(self, text: str) -> None:
        """A line for the operator."""

    def on_done(self, summary: CollectionSummary) -> None:
        """The run ended (finished, quit, or dry run)."""


class ObserverGroup(CollectionObserver):
    """Forwards every call to several observers, in order."""

    def __init__(self, observers: Sequence[CollectionObserver]) -> None:
        self.observers = tuple(observers)

    def _each(self, name: str, *args: Any, **kwargs: Any) -> None:
        for ob in self.observers:
            getattr(ob, name)(*args, **kwargs)

    def on_start(self, recordings: Sequence[Recording], *, pending: int, dry_run: bool) -> None:
        self._each("on_start", recordings, pending=pending, dry_run=dry_run)

    def on_configuration(self, index: int, total: int, *, real: bool) -> None:
        self._each("on_configuration", index, total, real=real)

    def on_target(self, recording: Recording) -> None:
        self._each("on_target", recording)

    def on_recording(self, progress: Progress) -> None:
        self._each("on_recording", progress)

    def on_frames(self, recording: Recording, arrays: EpisodeArrays) -> None:
        self._each("on_frames", recording, arrays)

    def on_recorded(self, recording: Recording, info: EpisodeInfo) -> None:
        self._each("on_recorded", recording, info)

    def on_message(self, text: str) -> None:
        self._each("on_message", text)

    def on_done(self, summary: CollectionSummary) -> None:
        self._each("on_done", summary)


class TerminalObserver(CollectionObserver):
    """Prints the protocol to a terminal: targets, configurations, the summary; with
    ``progress=True`` a tqdm bar on stderr counts recordings (lines are written above it), or,
    when stderr is not a terminal, one line at the end (`unitac._progress`)."""

    def __init__(
        self, *, stream: IO[str] | None = None, progress: bool = True, verbose: bool = True
    ):
        self.stream = stream or sys.stdout
        self.progress = progress
        self.verbose = verbose
        self._bar: ProgressBar | None = None

    def _print(self, text: str) -> None:
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def on_start(self, recordings: Sequence[Recording], *, pending: int, dry_run: bool) -> None:
        n_conf = len({r.configuration for r in recordings})
        self._print(
            f"protocol: {len(recordings)} recordings over {n_conf} configurations; "
            f"{pending} to do{' (dry run)' if dry_run else ''}"
        )
        if self.progress and not dry_run and pending:
            self._bar = progress_bar(pending, desc="collect", unit="rec", stream=sys.stderr)

    def on_configuration(self, index: int, total: int, *, real: bool) -> None:
        how = "move the robot to a new posture" if real else "posture randomised"
        self._print(f"== configuration {index + 1}/{total}: {how}")

    def on_target(self, recording: Recording) -> None:
        if self.verbose:
            self._print(f"-> {recording.describe()}")

    def on_recorded(self, recording: Recording, info: EpisodeInfo) -> None:
        if self._bar is not None:
            self._bar.update(1)

    def on_message(self, text: str) -> None:
        self._print(text)

    def on_done(self, summary: CollectionSummary) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        for line in summary.lines():
            print(line, file=self.stream, flush=True)


class OperatorInput:
    """Answers the collector's questions. Subclass and override; defaults answer like
    `AutoOperator` (go on at once)."""

    def configuration_ready(self, index: int, total: int, *, real: bool) -> OperatorAction:
        """Robot is in configuration `index`? RECORD to go on, QUIT to stop."""
        return OperatorAction.RECORD

    def ready_to_record(self, recording: Recording) -> OperatorAction:
        """Toucher in place? RECORD, NEXT (skip, stays pending) or QUIT."""
        return OperatorAction.RECORD

    def review(self, recording: Recording, info: EpisodeInfo) -> OperatorAction:
        """After a recording: NEXT to keep it, REDO to record it again, QUIT to stop."""
        return OperatorAction.NEXT


class AutoOperator(OperatorInput):
    """Unattended collection (simulation with the virtual toucher): always go on."""


class TerminalOperator(OperatorInput):
    """Keyboard prompts: Enter = record / keep, ``s`` = skip, ``r`` = redo, ``q`` = quit."""

    def __init__(
        self,
        *,
        read: Callable[[str], str] | None = None,
        review_each: bool = False,
    ) -> None:
        self._read = read or input
        self.review_each = review_each

    def _ask(self, prompt: str, choices: dict[str, OperatorAction]) -> OperatorAction:
        while True:
            try:
                ans = self._read(prompt).strip().lower()
            except EOFError:
                return OperatorAction.QUIT
            if ans in choices:
                return choices[ans]
            print(f"please answer one of: {', '.join(repr(c) if c else 'Enter' for c in choices)}")

    def configuration_ready(self, index: int, total: int, *, real: bool) -> OperatorAction:
        if not real:
            return OperatorAction.RECORD
        return self._ask(
            f"Move the robot to posture {index + 1}/{total} and hold it still; "
            "Enter when ready, q to quit: ",
            {"": OperatorAction.RECORD, "q": OperatorAction.QUIT},
        )

    def ready_to_record(self, recording: Recording) -> OperatorAction:
        what = "hands off the robot" if recording.target is None else "touch and hold the marker"
        return self._ask(
            f"{what}; Enter to record, s to skip, q to quit: ",
            {"": OperatorAction.RECORD, "s": OperatorAction.NEXT, "q": OperatorAction.QUIT},
        )

    def review(self, recording: Recording, info: EpisodeInfo) -> OperatorAction:
        if not self.review_each:
            return OperatorAction.NEXT
        return self._ask(
            "Enter to keep, r to redo, q to quit: ",
            {"": OperatorAction.NEXT, "r": OperatorAction.REDO, "q": OperatorAction.QUIT},
        )


class QueueOperator(OperatorInput):
    """Answers from a queue that another thread (e.g. the web viewer's buttons) fills with
    `OperatorAction`s. `timeout_s`: how long to wait for an answer [s] (None: forever)."""

    def __init__(self, *, timeout_s: float | None = None, auto_review: bool = True) -> None:
        self.actions: queue.Queue[OperatorAction] = queue.Queue()
        self.timeout_s = timeout_s
        self.auto_review = auto_review

    def push(self, action: OperatorAction | str) -> None:
        """Called by the UI: ``"record"``, ``"next"``, ``"redo"`` or ``"quit"``."""
        if isinstance(action, str):
            try:
                action = OperatorAction(action)
            except ValueError:
                valid = ", ".join(a.value for a in OperatorAction)
                raise UniTacError(f"unknown operator action {action!r}; valid: {valid}") from None
        self.actions.put(action)

    def _next(self) -> OperatorAction:
        try:
            return self.actions.get(timeout=self.timeout_s)
        except queue.Empty:
            return OperatorAction.QUIT

    def configuration_ready(self, index: int, total: int, *, real: bool) -> OperatorAction:
        return self._next() if real else OperatorAction.RECORD

    def ready_to_record(self, recording: Recording) -> OperatorAction:
        return self._next()

    def review(self, recording: Recording, info: EpisodeInfo) -> OperatorAction:
        return OperatorAction.NEXT if self.auto_review else self._next()
