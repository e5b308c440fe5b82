"""One exception base for UniTac; each subclass says what was wrong and what would be valid."""

from __future__ import annotations

from collections.abc import Iterable, Sequence


class UniTacError(Exception):
    """Base class of every error UniTac raises on purpose.

    The CLI prints ``str(error)`` as one line (``--debug`` shows the traceback).
    """


def _choices(valid: Iterable[str]) -> str:
    return ", ".join(sorted(str(v) for v in valid))


class UnknownNameError(UniTacError):
    """A name (robot, link, joint, region, marker, method, split...) that is not known."""

    def __init__(self, kind: str, name: str, valid: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.valid = tuple(sorted(str(v) for v in valid))
        super().__init__(
            f"unknown {kind} {name!r}; available {kind} names: [{_choices(self.valid)}]"
        )


class DescriptionError(UniTacError):
    """A robot description (MJCF/URDF/xacro) that cannot be read or compiled."""

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None) -> None:
        self.path = path
        self.line = line
        where = ""
        if path is not None:
            where = f"{path}:{line}: " if line is not None else f"{path}: "
        super().__init__(f"{where}{message}")


class DatasetError(UniTacError):
    """A dataset folder, episode file or field that does not validate."""

    def __init__(self, message: str, *, path: str | None = None, field: str | None = None) -> None:
        self.path = path
        self.field = field
        prefix = f"{path}: " if path else ""
        fld = f"field {field!r}: " if field else ""
        super().__init__(f"{prefix}{fld}{message}")


class ConfigError(UniTacError):
    """A configuration file or option value that is not valid."""

    def __init__(self, message: str, *, path: str | None = None, field: str | None = None) -> None:
        self.path = path
        self.field = field
        prefix = f"{path}: " if path else ""
        fld = f"{field}: " if field else ""
        super().__init__(f"{prefix}{fld}{message}")


def check_format_header(doc: dict[str, object], *, fmt: str, version: int, source: str) -> None:
    """Raise `ConfigError` unless a file's optional ``format``/``version`` keys match."""
    if doc.get("format", fmt) != fmt:
        raise ConfigError(
            f"format is {doc.get('format')!r}, expected {fmt!r}", path=source, field="format"
        )
    if doc.get("version", version) != version:
        raise ConfigError(
            f"version {doc.get('version')!r} is not supported (valid: {version})",
            path=source,
            field="version",
        )


class BundleError(UniTacError):
    """A model bundle that is missing files or does not match its robot/markers."""


class SourceError(UniTacError):
    """A joint-data source (simulator, robot SDK, replay) that failed or is misconfigured."""


class DependencyError(UniTacError):
    """An optional extra is needed but not installed."""

    def __init__(self, module: str, extra: str) -> None:
        self.module = module
        self.extra = extra
        super().__init__(
            f"this needs the optional module {module!r}; "
            f"install it with: pip install 'unitac[{extra}]'"
        )


class OutputFolderError(UniTacError):
    """An output path (``--out``, ``--onnx``) that this tool must not write into or replace:
    it holds something this tool did not write, or output of another kind."""

    def __init__(self, message: str, *, path: str) -> None:
        self.path = path
        super().__init__(f"{path}: {message}")


class DatasetLockedError(UniTacError):
    """A dataset folder that another process is writing (it holds the folder's lock)."""

    def __init__(self, message: str, *, path: str, holder: dict[str, object]) -> None:
        self.path = path
        self.holder = holder
        super().__init__(f"{path}: {message}")


def joint_mismatch(first: Sequence[str], second: Sequence[str]) -> str:
    """How two joint lists differ, short enough for a one-line error: the counts and the first
    position where they differ (a 19-joint list spelled out would hide the difference)."""
    a, b = list(first), list(second)
    head = f"{len(a)} joints against {len(b)}" if len(a) != len(b) else f"{len(a)} joints each"
    for i in range(min(len(a), len(b))):
        if a[i] != b[i]:
            return f"{head}; joint {i} is {a[i]!r} against {b[i]!r}"
    if len(a) != len(b):
        longer, extra = (a, "first") if len(a) > len(b) else (b, "second")
        return f"{head}; the {extra} goes on with {longer[min(len(a), len(b))]!r}"
    return head
