"""Progress for long work: a tqdm bar on a terminal, plain lines in a log.

A bar redraws itself with carriage returns; written to a file or a pipe (CI, ``nohup``,
``| tee``) every redraw becomes log noise. So `progress_bar` draws a tqdm bar only when its
stream is a terminal; otherwise it writes one line when the phase ends (``each=False``: collect,
train, eval) or one line per step with the time left (``each=True``: the demo's overall bar,
whose steps are themselves phases).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from types import TracebackType
from typing import IO, Any


def is_terminal(stream: IO[str]) -> bool:
    """Whether `stream` is an interactive terminal (False for files, pipes, closed streams)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def _duration(seconds: float) -> str:
    s = max(0, round(seconds))
    if s < 60:
        return f"{s} s"
    m, s = divmod(s, 60)
    if m < 60:
        return f"{m} min {s:02d} s"
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min"


class ProgressBar:
    """Counts the steps of one phase; the base draws nothing (progress off).

    total: steps expected; desc: what the phase is (``collect``, ``train``, ``demo``); unit: the
    step's name (``rec``, ``epoch``).
    """

    def __init__(self, total: int, *, desc: str, unit: str) -> None:
        self.total = int(total)
        self.desc = desc
        self.unit = unit
        self.n = 0
        self.postfix: dict[str, str] = {}

    def update(self, n: int = 1, *, what: str | None = None) -> None:
        """`n` more steps done (what: the step just finished, for a line per step)."""
        self.n += n

    def set_postfix(self, **values: Any) -> None:
        """Values shown beside the count (e.g. ``loss="0.0123"``)."""
        self.postfix = {k: str(v) for k, v in values.items()}

    def write(self, text: str, *, file: IO[str] | None = None) -> None:
        """A line of other output to `file` (default stdout), printed without breaking a bar."""
        print(text, file=file if file is not None else sys.stdout, flush=True)

    def close(self) -> None:
        """The phase is over."""

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class LineProgress(ProgressBar):
    """For a log: one line at the end of the phase, or (each=True) one line per update with the
    time elapsed and left (left = elapsed / done x remaining). clock: seconds, monotonic."""

    def __init__(
        self,
        total: int,
        *,
        desc: str,
        unit: str,
        stream: IO[str],
        each: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__(total, desc=desc, unit=unit)
        self.stream = stream
        self.each = each
        self._clock = clock
        self._t0 = clock()
        self._closed = False

    def _extra(self) -> str:
        return "".join(f", {k} {v}" for k, v in self.postfix.items())

    def update(self, n: int = 1, *, what: str | None = None) -> None:
        super().update(n)
        if not self.each:
            return
        elapsed = self._clock() - self._t0
        left = elapsed / self.n * max(0, self.total - self.n) if self.n else float("nan")
        done = f" ({what})" if what else ""
        self._line(
            f"{self.desc}: {self.n}/{self.total} {self.unit}{done}; {_duration(elapsed)} "
            f"elapsed, about {_duration(left)} left{self._extra()}"
        )

    def _line(self, text: str) -> None:
        print(text, file=self.stream, flush=True)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if not self.each:
            elapsed = self._clock() - self._t0
            self._line(
                f"{self.desc}: {self.n}/{self.total} {self.unit} in {elapsed:.1f} s{self._extra()}"
            )


class TqdmProgress(ProgressBar):
    """A tqdm bar on a terminal (with its rate and time left)."""

    def __init__(
        self, total: int, *, desc: str, unit: str, stream: IO[str], leave: bool = True
    ) -> None:
        super().__init__(total, desc=desc, unit=unit)
        from tqdm import tqdm

        self.stream = stream
        self._bar: Any = tqdm(
            total=total, desc=desc, unit=unit, file=stream, dynamic_ncols=True, leave=leave
        )

    def update(self, n: int = 1, *, what: str | None = None) -> None:
        super().update(n)
        self._bar.update(n)

    def set_postfix(self, **values: Any) -> None:
        super().set_postfix(**values)
        self._bar.set_postfix(**values)

    def write(self, text: str, *, file: IO[str] | None = None) -> None:
        self._bar.write(text, file=file if file is not None else sys.stdout)

    def close(self) -> None:
        self._bar.close()


def progress_bar(
    total: int,
    *,
    desc: str,
    unit: str,
    enabled: bool = True,
    stream: IO[str] | None = None,
    leave: bool = True,
    each: bool = False,
) -> ProgressBar:
    """The progress display for a phase of `total` steps, drawn on `stream` (default stderr):
    nothing when not enabled; a tqdm bar on a terminal; plain lines otherwise (see the module
    docstring). leave: keep the finished bar on screen; each: a line per step in a log."""
    out = stream if stream is not None else sys.stderr
    if not enabled:
        return ProgressBar(total, desc=desc, unit=unit)
    if is_terminal(out):
        return TqdmProgress(total, desc=desc, unit=unit, stream=out, leave=leave)
    return LineProgress(total, desc=desc, unit=unit, stream=out, each=each)
