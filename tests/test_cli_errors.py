"""The CLI never shows a traceback without --debug (issue 13, item 5): an OSError (a path under
a regular file, a read-only folder, a full disk) and any library error become one line."""

from __future__ import annotations

import argparse
import errno
from pathlib import Path

import pytest

from unitac import cli


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = cli.main(argv)
    err = capsys.readouterr().err
    return code, err


def test_out_under_a_regular_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    code, err = _run(["markers", "--robot", "fr3", "--out", str(f / "sub" / "m.json")], capsys)
    assert code == 2
    assert err == f"unitac markers: error: {f}: is a file where a folder is needed (ENOTDIR)\n"


@pytest.mark.parametrize(
    ("exc", "line"),
    [
        (
            OSError(errno.ENOSPC, "No space left on device", "/data/b/model.safetensors"),
            "/data/b/model.safetensors: No space left on device (ENOSPC)",
        ),
        (
            PermissionError(errno.EROFS, "Read-only file system", "/ro/d"),
            "/ro/d: Read-only file system (EROFS)",
        ),
        (
            RuntimeError("ArrowInvalid: could not convert 'abc'\nwith type str"),
            "RuntimeError: ArrowInvalid: could not convert 'abc' with type str (unexpected; run "
            "with --debug to see where it happened)",
        ),
    ],
)
def test_errors_are_one_line(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    exc: Exception,
    line: str,
) -> None:
    parser = cli.build_parser()

    def boom(args: argparse.Namespace) -> int:
        raise exc

    real = parser.parse_args
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    monkeypatch.setattr(
        parser, "parse_args", lambda argv: argparse.Namespace(**{**vars(real(argv)), "func": boom})
    )
    code, err = _run(["robots"], capsys)
    assert err == f"unitac robots: error: {line}\n"
    assert code == (1 if isinstance(exc, RuntimeError) else 2)
    with pytest.raises(type(exc)):
        cli.main(["--debug", "robots"])
