"""Check a package's public API against the list its tests document (shared by three tests)."""

from __future__ import annotations

import dataclasses
import importlib
from types import ModuleType


def public_names(mod: ModuleType) -> set[str]:
    """The names `mod` offers its users: attributes without a leading underscore that are not
    its own submodules (``unitac.robots`` is a package, not an export)."""
    return {
        n for n, v in vars(mod).items() if not n.startswith("_") and not isinstance(v, ModuleType)
    }


def _docstring(obj: object) -> str:
    """The object's own docstring; "" for none (a dataclass's generated signature counts as
    none, and a class does not inherit its base's)."""
    doc = vars(obj).get("__doc__") if isinstance(obj, type) else getattr(obj, "__doc__", None)
    name = getattr(obj, "__name__", "")
    if not doc or (dataclasses.is_dataclass(obj) and doc.startswith(f"{name}(")):
        return ""
    return str(doc).strip()


def check_public_api(mod: ModuleType, expected: set[str]) -> None:
    """`mod` exports exactly `expected`; each class or function re-exported is the object its
    defining unitac module holds under that name, and has a docstring."""
    names = public_names(mod)
    missing, extra = sorted(expected - names), sorted(names - expected)
    assert names == expected, f"{mod.__name__}: missing {missing}, undocumented {extra}"
    for n in sorted(names):
        obj = getattr(mod, n)
        if not callable(obj):
            continue  # a constant (DEFAULT_PORT, VIEW_MODES): its value is tested where used
        home = str(obj.__module__)
        assert home.split(".")[0] == "unitac", f"{mod.__name__}.{n} comes from {home}"
        assert getattr(importlib.import_module(home), obj.__name__) is obj, f"{n} vs {home}"
        assert _docstring(obj), f"{mod.__name__}.{n} ({home}) has no docstring"
