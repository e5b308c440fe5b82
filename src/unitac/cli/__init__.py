"""The ``unitac`` command line. Each subcommand lives in its own module of this package and
exposes ``register(subparsers)``; the command's function returns an exit code.

Errors derived from `UniTacError` print one line (``--debug`` shows the traceback); so do an
`OSError` (read-only folder, full disk, a path under a regular file: the line names the path)
and, as a last resort, any other exception a library raised (named by type, exit status 1).
"""

from __future__ import annotations

import argparse
import errno
import importlib
import sys
from collections.abc import Sequence

from ..errors import UniTacError

#: subcommand modules, in the order ``--help`` lists them
COMMAND_MODULES: tuple[str, ...] = (
    "robots",
    "markers",
    "simulate",
    "collect",
    "train",
    "eval",
    "calibrate",
    "export",
    "demo",
    "live",
    "react",
    "regions",
    "blocks",
    "view",
    "bench",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="unitac",
        description="Whole-body touch sensing from joint positions and torques.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod_name in COMMAND_MODULES:
        mod = importlib.import_module(f"{__name__}.{mod_name}")
        mod.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
        return int(code or 0)
    except UniTacError as e:
        if args.debug:
            raise
        _error(args.command, str(e))
        return 2
    except KeyboardInterrupt:
        print(f"unitac {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as e:
        if args.debug:
            raise
        _error(args.command, os_error_line(e))
        return 2
    except Exception as e:  # a library's own error type: still one line, never a traceback
        if args.debug:
            raise
        _error(
            args.command,
            f"{type(e).__name__}: {e} (unexpected; run with --debug to see where it happened)",
        )
        return 1


def os_error_line(e: OSError) -> str:
    """One line for an OSError: the path(s), the reason, and the errno name."""
    where = " -> ".join(str(f) for f in (e.filename, e.filename2) if f is not None)
    reason = e.strerror or str(e)
    if isinstance(e, (FileExistsError, NotADirectoryError)) and e.filename is not None:
        from pathlib import Path

        for q in (Path(e.filename), *Path(e.filename).parents):
            if q.exists() or q.is_symlink():
                if not q.is_dir():
                    where, reason = str(q), "is a file where a folder is needed"
                break
    code = errno.errorcode.get(e.errno or -1)
    tail = f" ({code})" if code else ""
    return f"{where}: {reason}{tail}" if where else f"{reason}{tail}"


def _error(command: str, message: str) -> None:
    one_line = " ".join(message.split())  # a message must never spill over several lines
    print(f"unitac {command}: error: {one_line}", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
