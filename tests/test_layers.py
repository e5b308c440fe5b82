"""The one-way layers: every import between the packages of src/unitac is one that
docs/architecture.md's table allows (read from the table itself, so the picture and the rule
cannot drift apart). Imports are parsed with `ast`: module level, inside functions and under
``TYPE_CHECKING`` alike."""

from __future__ import annotations

import ast
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src" / "unitac"
DOC = REPO / "docs" / "architecture.md"

#: imports that break the rule today, as (file under src/unitac, package imported). Each is
#: reported in docs/architecture.md, "Where the code breaks the rule today". Remove an entry
#: when its import is gone (the test says so).
KNOWN_VIOLATIONS = {
    ("viewer/screenshots.py", "collect"),
    ("viewer/screenshots.py", "runtime"),
    # the press maths (runtime/press.py) is shared by training and the live sensor, so models
    # imports runtime, which imports models.bundle: a cycle (lazy imports keep it working)
    ("models/bundle.py", "runtime"),
    ("models/schema.py", "runtime"),
    ("models/train.py", "runtime"),
    # a method's live form (`Method.to_runtime_spec`) is the runtime's NetworkSpec: built here
    ("models/methods/_network.py", "runtime"),
    # leg detection lives in the simulator (sources/sim/postures.py), training needs it
    ("models/leg_wrench.py", "sources"),
}

#: modules a package must not import even where it may import their package, with why
FORBIDDEN_MODULES = {
    "runtime": {"models.train": "training", "models.mlp": "torch"},
}


@dataclass(frozen=True)
class Import:
    """One import statement's target inside unitac: `unit` is the top-level package or module
    of src/unitac it reaches ("models", "errors", "__init__" for the package itself) and
    `module` the dotted path below unitac ("models.bundle")."""

    file: str
    line: int
    unit: str
    module: str


def unit_of(path: Path) -> str:
    """The package (or top-level module) a file of src/unitac belongs to."""
    rel = path.relative_to(SRC)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def imports_in(source: str, *, file: str, module: str, is_package: bool) -> list[Import]:
    """The unitac imports of one module's text. `module` is its dotted name below unitac
    ("models.train"; "" for unitac/__init__), `is_package` whether it is an __init__."""
    here = ["unitac", *(module.split(".") if module else [])]
    package = here if is_package else here[:-1]
    out: list[Import] = []
    for node in ast.walk(ast.parse(source)):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                target = ".".join([*base, *([node.module] if node.module else [])])
            else:
                target = node.module or ""
            # a name may be a submodule (`from .. import robots`) or an attribute; either way
            # the import reaches `target`'s package
            names = [f"{target}.{a.name}" for a in node.names]
        for name in names:
            parts = name.split(".")
            if parts[0] != "unitac":
                continue
            below = parts[1:]
            unit = below[0] if below else "__init__"
            if not (SRC / unit).is_dir() and not (SRC / f"{unit}.py").is_file():
                unit = "__init__"  # `from unitac import TouchSensor`: the package itself
                below = []
            out.append(Import(file, node.lineno, unit, ".".join(below)))
    return out


def all_imports() -> list[Import]:
    out: list[Import] = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC)
        is_package = path.name == "__init__.py"
        parts = rel.with_suffix("").parts
        module = ".".join(parts[:-1] if is_package else parts)
        out += imports_in(
            path.read_text(), file=rel.as_posix(), module=module, is_package=is_package
        )
    return out


def units() -> set[str]:
    return {unit_of(p) for p in SRC.rglob("*.py")}


def allowed_table() -> dict[str, set[str]]:
    """package -> the packages it may import, from docs/architecture.md's table."""
    text = DOC.read_text()
    start = text.index("<!-- layers:")
    body = text[start : text.index("<!-- end layers -->", start)]
    rows = [r for r in body.splitlines() if r.startswith("| `")]
    leaf_line = next(r for r in body.splitlines() if r.startswith("Leaves"))
    leaves = set(re.findall(r"`([a-z_]+)`", leaf_line))
    every = units()
    table: dict[str, set[str]] = {}
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        name = cells[0].strip("`")
        listed = set(re.findall(r"`([a-z_]+)`", cells[1]))
        if cells[1].startswith("every package"):
            table[name] = every - listed
        else:
            table[name] = listed | (set() if name in leaves else leaves)
    return table


def test_every_package_is_in_the_table() -> None:
    table = allowed_table()
    assert set(table) == units(), (
        f"docs/architecture.md lacks {sorted(units() - set(table))}, "
        f"lists unknown {sorted(set(table) - units())}"
    )
    for name, allowed in table.items():
        assert allowed <= units(), f"{name} may import unknown {sorted(allowed - units())}"


def test_no_package_imports_one_it_may_not() -> None:
    table = allowed_table()
    seen: set[tuple[str, str]] = set()
    bad: list[str] = []
    for imp in all_imports():
        src = unit_of(SRC / imp.file)
        if imp.unit == src:
            continue
        if imp.unit in table[src]:
            for forbidden, why in FORBIDDEN_MODULES.get(src, {}).items():
                if imp.module == forbidden or imp.module.startswith(forbidden + "."):
                    bad.append(f"{imp.file}:{imp.line} imports {imp.module} ({why})")
            continue
        if (imp.file, imp.unit) in KNOWN_VIOLATIONS:
            seen.add((imp.file, imp.unit))
            continue
        bad.append(f"{imp.file}:{imp.line} ({src}) imports {imp.module or 'unitac'}")
    assert not bad, "imports against docs/architecture.md:\n" + "\n".join(bad)
    gone = KNOWN_VIOLATIONS - seen
    assert not gone, f"fixed, so remove from KNOWN_VIOLATIONS (and the doc): {sorted(gone)}"


PARSED = [
    # (code, the module it is in, is it an __init__, (unit, module) it reaches)
    ("from ..models.bundle import Bundle", "runtime.estimator", False, "models.bundle.Bundle"),
    ("from . import _colors", "viewer", True, "viewer._colors"),
    ("from .. import __version__", "data.writer", False, "__init__:"),
    ("from ... import errors", "sources.sim.source", False, "errors"),
    ("import unitac.robots.model as m", "cli.train", False, "robots.model"),
    ("from unitac import TouchSensor", "demo", False, "__init__:"),
    ("def f():\n    from ..collect import x\n", "viewer.screenshots", False, "collect.x"),
    ("if TYPE_CHECKING:\n    from ..runtime import y\n", "viewer.stream", False, "runtime.y"),
    ("import numpy as np\nfrom numpy import linalg\n", "robots.model", False, None),
]


@pytest.mark.parametrize(("code", "module", "is_package", "expect"), PARSED)
def test_the_parser_resolves_relative_lazy_and_typing_imports(
    code: str, module: str, is_package: bool, expect: str | None
) -> None:
    got = imports_in(code, file="x.py", module=module, is_package=is_package)
    if expect is None:
        assert got == []
    elif expect.startswith("__init__:"):
        assert [(i.unit, i.module) for i in got] == [("__init__", "")]
    else:
        assert [(i.unit, i.module) for i in got] == [(expect.split(".")[0], expect)]


def test_an_upward_import_fails_the_check(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """The check itself can fail: robots importing runtime (an upward import) is reported."""
    fake = tmp_path / "unitac"
    fake.mkdir()
    for unit in units():
        if (SRC / unit).is_dir():
            (fake / unit).mkdir()
            (fake / unit / "__init__.py").write_text("")
        else:
            (fake / f"{unit}.py").write_text("")
    (fake / "robots" / "model.py").write_text("from ..runtime.estimator import TouchSensor\n")
    this = sys.modules[__name__]
    monkeypatch.setattr(this, "SRC", fake)
    monkeypatch.setattr(this, "KNOWN_VIOLATIONS", set())
    with pytest.raises(AssertionError, match=r"robots/model.py:1 \(robots\) imports runtime"):
        test_no_package_imports_one_it_may_not()
