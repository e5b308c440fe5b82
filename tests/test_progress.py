"""Progress display: a tqdm bar on a terminal, plain lines in a log (never bar frames)."""

from __future__ import annotations

import io
import sys

import pytest

from unitac._progress import LineProgress, ProgressBar, TqdmProgress, progress_bar


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_log_gets_one_line_per_phase_and_no_bar_frames() -> None:
    log = io.StringIO()
    bar = progress_bar(200, desc="collect", unit="rec", stream=log)
    assert isinstance(bar, LineProgress)
    for _ in range(200):
        bar.update(1)
    bar.set_postfix(loss="0.0100")
    bar.close()
    bar.close()  # idempotent
    text = log.getvalue()
    assert "\r" not in text and "\x1b" not in text
    lines = text.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("collect: 200/200 rec in ") and lines[0].endswith(", loss 0.0100")


def test_terminal_gets_a_tqdm_bar() -> None:
    tty = Tty()
    with progress_bar(5, desc="train", unit="epoch", stream=tty) as bar:
        assert isinstance(bar, TqdmProgress)
        bar.update(5)
    assert "\r" in tty.getvalue() and "5/5" in tty.getvalue()


def test_disabled_draws_nothing_but_counts(capsys: pytest.CaptureFixture[str]) -> None:
    tty = Tty()
    bar = progress_bar(3, desc="eval", unit="step", enabled=False, stream=tty)
    assert type(bar) is ProgressBar
    bar.update(2)
    bar.close()
    assert bar.n == 2 and tty.getvalue() == ""
    bar.write("a line")
    assert capsys.readouterr().out == "a line\n"


def test_a_line_per_step_with_the_time_left() -> None:
    """each=True (the demo's overall bar): left = elapsed / done x remaining."""
    now = [100.0]
    log = io.StringIO()
    bar = LineProgress(4, desc="demo", unit="step", stream=log, each=True, clock=lambda: now[0])
    now[0] += 30.0
    bar.update(1, what="fr3 collected")
    now[0] += 90.0
    bar.update(1)
    bar.close()  # nothing more: each step had its line
    lines = log.getvalue().splitlines()
    assert lines == [
        "demo: 1/4 step (fr3 collected); 30 s elapsed, about 1 min 30 s left",
        "demo: 2/4 step; 2 min 00 s elapsed, about 2 min 00 s left",
    ]


def test_default_stream_is_stderr_and_pipes_are_logs(capsys: pytest.CaptureFixture[str]) -> None:
    bar = progress_bar(1, desc="eval", unit="step")
    assert isinstance(bar, LineProgress) and bar.stream is sys.stderr  # (pytest captures it)
    bar.update(1)
    bar.close()
    assert capsys.readouterr().err.startswith("eval: 1/1 step in ")


def test_collect_observer_in_a_log(capsys: pytest.CaptureFixture[str]) -> None:
    """`unitac collect` into a log: targets on stdout, one progress line on stderr."""
    from types import SimpleNamespace

    from unitac.collect import TerminalObserver

    recs = [SimpleNamespace(configuration=k // 3) for k in range(6)]
    obs = TerminalObserver(verbose=False)
    obs.on_start(recs, pending=6, dry_run=False)  # type: ignore[arg-type]
    for r in recs:
        obs.on_recorded(r, None)  # type: ignore[arg-type]
    obs.on_message("a message")
    summary = SimpleNamespace(lines=lambda: ["summary"])
    obs.on_done(summary)  # type: ignore[arg-type]
    out, err = capsys.readouterr()
    assert err.splitlines()[0].startswith("collect: 6/6 rec in ") and len(err.splitlines()) == 1
    assert "a message" in out and "summary" in out and "\r" not in out + err
