"""The robot profile YAML a user writes (format ``unitac.robot_profile``, version 1).

Every key but ``description`` (or ``builtin``) is optional; paths are relative to the YAML
file's folder::

    format: unitac.robot_profile
    version: 1
    name: my_arm                     # default: the description's robot name
    description: urdf/my_arm.urdf    # MJCF / URDF / xacro; or  builtin: fr3
    package_paths: [..]              # folders for package:// and $(find)
    xacro_args: {use_gripper: "true"}
    floating: false                  # URDF: add a free joint on the root link
    sensor: franka                   # franka | spot | ideal | a JSON/YAML file with the fields
    rate_hz: 30                      # sensor rate [Hz]
    home: [0, -0.5, 0, -2.0, 0, 1.6, 0.8]     # (n,) [rad], or {joint: value}
    postures: {ready: [...]}
    regions: {upper_arm: [link2, link3], hand: [link7]}   # link -> region grouping
    region_map: my_map.yaml          # default region map for `unitac react`
    actions: log                     # action catalogue: log | franka | spot
    executor: log                    # simulated executor: log | franka_pick | spot
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import yaml

from .._parse import read_text
from ..errors import ConfigError, UniTacError, UnknownNameError, check_format_header
from .model import RobotModel
from .profile import (
    ACTION_CATALOGS,
    EXECUTORS,
    PROFILE_FORMAT,
    PROFILE_VERSION,
    SENSOR_PRESETS,
    DescriptionRef,
)

PROFILE_KEYS = (
    "format",
    "version",
    "name",
    "description",
    "builtin",
    "package_paths",
    "xacro_args",
    "floating",
    "sensor",
    "rate_hz",
    "home",
    "postures",
    "regions",
    "region_map",
    "actions",
    "executor",
)


def load_profile_file(path: str | Path) -> RobotModel:
    """The robot a profile YAML describes, with that profile (see the module docstring)."""
    src = Path(path).expanduser()
    if src.is_dir():
        raise ConfigError("is a folder, not a robot profile file (YAML)", path=str(src))
    text = read_text(src, missing="robot profile file not found")
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ConfigError(
            f"not valid YAML{where}: {getattr(e, 'problem', e)}", path=str(src)
        ) from None
    return profile_from_dict(doc, source=src)


def profile_from_dict(doc: Any, *, source: Path) -> RobotModel:
    where = str(source)
    if not isinstance(doc, dict):
        raise ConfigError("expected a mapping of profile keys", path=where)
    unknown = sorted(set(doc) - set(PROFILE_KEYS))
    if unknown:
        raise ConfigError(
            f"unknown key {unknown[0]!r}; valid keys: {', '.join(PROFILE_KEYS)}", path=where
        )
    check_format_header(doc, fmt=PROFILE_FORMAT, version=PROFILE_VERSION, source=where)
    robot = _base_robot(doc, source)
    prof = robot.profile
    changes: dict[str, Any] = {}
    if "name" in doc:
        changes["name"] = _str(doc, "name", where)
    if "sensor" in doc:
        changes["sensor"] = _sensor(_str(doc, "sensor", where), source)
        changes["sensor_default"] = False
        changes["sensor_params"] = None  # a file's fields are read by the command (sources)
    if "rate_hz" in doc:
        rate = doc["rate_hz"]
        if not isinstance(rate, int | float) or isinstance(rate, bool) or not rate > 0:
            raise ConfigError(
                f"must be a number > 0 [Hz], got {rate!r}", path=where, field="rate_hz"
            )
        changes["rate_hz"] = float(rate)
    for key, valid in (("actions", ACTION_CATALOGS), ("executor", EXECUTORS)):
        if key in doc:
            v = _str(doc, key, where)
            if v not in valid:
                raise ConfigError(f"{v!r} is not one of: {', '.join(valid)}", path=where, field=key)
            changes[key] = v
    if "region_map" in doc:
        rm = _str(doc, "region_map", where)
        changes["region_map"] = str((source.parent / rm).resolve())
    if "home" in doc:
        changes["home"] = _joint_values(doc["home"], robot, where, "home")
    if "postures" in doc:
        if not isinstance(doc["postures"], dict):
            raise ConfigError("must map a name to joint values", path=where, field="postures")
        changes["postures"] = MappingProxyType(
            {
                str(k): _joint_values(v, robot, where, f"postures.{k}")
                for k, v in doc["postures"].items()
            }
        )
    if "regions" in doc:
        changes["link_regions"] = MappingProxyType(_link_regions(doc["regions"], robot, where))
    new = replace(prof, **changes)
    _check_executor(new.executor, new.actions, doc.get("builtin"), where)
    try:
        return robot.with_profile(new)
    except UnknownNameError as e:
        raise ConfigError(str(e), path=where) from None
    except UniTacError as e:
        raise ConfigError(str(e), path=where) from None


def _check_executor(executor: str, actions: str, builtin: Any, where: str) -> None:
    """Refuse at load time (not when `react` first acts) a simulated executor the robot cannot
    run: ``franka_pick`` and ``spot`` drive the built-in model whose profile has them (its
    joints, sites and pick scene), with that built-in's action catalogue."""
    if executor == "log":
        return
    from .profile import registered_profiles

    owner = next((p for p in registered_profiles() if p.executor == executor), None)
    if owner is None:  # pragma: no cover  (every executor but log belongs to a built-in)
        return
    if builtin != owner.name:
        base = f"built on {builtin!r}" if isinstance(builtin, str) else "from a description file"
        raise ConfigError(
            f"executor {executor!r} simulates the built-in {owner.name!r} (its joints, sites and "
            f"scene); this robot is {base}: use executor log (actions are logged), or "
            f"'builtin: {owner.name}'; valid here: [log]",
            path=where,
            field="executor",
        )
    if actions != owner.actions:
        raise ConfigError(
            f"executor {executor!r} runs {owner.actions!r} actions, not {actions!r}: set "
            f"actions: {owner.actions}, or executor: log",
            path=where,
            field="actions",
        )


def _base_robot(doc: dict[str, Any], source: Path) -> RobotModel:
    from .loader import load_description
    from .registry import builtin_names, load_robot

    where = str(source)
    if "builtin" in doc:
        name = _str(doc, "builtin", where)
        if name not in builtin_names():
            raise ConfigError(
                f"{name!r} is not a built-in robot; valid: {', '.join(builtin_names())}",
                path=where,
                field="builtin",
            )
        return load_robot(name)
    if "description" not in doc:
        raise ConfigError(
            "give 'description: FILE' (MJCF, URDF or xacro) or 'builtin: NAME'",
            path=where,
            field="description",
        )
    desc = (source.parent / _str(doc, "description", where)).resolve()
    pkgs = doc.get("package_paths") or []
    if not isinstance(pkgs, list) or not all(isinstance(p, str) for p in pkgs):
        raise ConfigError("must be a list of folders", path=where, field="package_paths")
    xa = doc.get("xacro_args") or {}
    if not isinstance(xa, dict):
        raise ConfigError("must map NAME to VALUE", path=where, field="xacro_args")
    fl = doc.get("floating")
    if fl is not None and not isinstance(fl, bool):
        raise ConfigError(f"must be true or false, got {fl!r}", path=where, field="floating")
    if not desc.is_file():
        raise ConfigError(
            f"description file {str(desc)!r} not found", path=where, field="description"
        )
    robot = load_description(
        desc,
        package_paths=[(source.parent / p).resolve() for p in pkgs],
        xacro_args={str(k): str(v) for k, v in xa.items()},
        floating=fl,
    )
    return robot


def _str(doc: Mapping[str, Any], key: str, where: str) -> str:
    v = doc[key]
    if not isinstance(v, str) or not v:
        raise ConfigError(f"must be a non-empty string, got {v!r}", path=where, field=key)
    return v


def _sensor(choice: str, source: Path) -> str:
    if choice in SENSOR_PRESETS:
        return choice
    f = (source.parent / choice).resolve()
    if not f.is_file():
        raise ConfigError(
            f"{choice!r} is neither a preset ({', '.join(SENSOR_PRESETS)}) nor a file",
            path=str(source),
            field="sensor",
        )
    return str(f)


def _joint_values(v: Any, robot: RobotModel, where: str, fld: str) -> tuple[float, ...]:
    """A posture [rad] (m for slide joints): all joints as a list, or some as a mapping (the
    others at home). Each value must be a finite number within its joint's limits."""
    if isinstance(v, dict):
        q: list[Any] = [float(x) for x in robot.home]
        for k, val in v.items():
            if k not in robot.joint_names:
                raise ConfigError(
                    f"unknown joint {k!r}; valid: {', '.join(robot.joint_names)}",
                    path=where,
                    field=fld,
                )
            q[robot.joint_index(k)] = val
    elif isinstance(v, list) and len(v) == robot.n:
        q = list(v)
    else:
        raise ConfigError(
            f"must be {robot.n} joint values [rad] ({', '.join(robot.joint_names)}) or a "
            "mapping joint -> value",
            path=where,
            field=fld,
        )
    limits = robot.joint_limits
    for k, (name, val) in enumerate(zip(robot.joint_names, q, strict=True)):
        lo, hi = float(limits[k, 0]), float(limits[k, 1])
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
            raise ConfigError(
                f"joint {name!r}: must be a finite number, got {val!r}", path=where, field=fld
            )
        if not lo - 1e-9 <= float(val) <= hi + 1e-9:
            raise ConfigError(
                f"joint {name!r}: {val} is outside its limits [{lo:g}, {hi:g}]",
                path=where,
                field=fld,
            )
    return tuple(float(x) for x in q)


def _link_regions(v: Any, robot: RobotModel, where: str) -> dict[str, str]:
    if not isinstance(v, dict):
        raise ConfigError("must map a region name to a list of links", path=where, field="regions")
    out: dict[str, str] = {}
    for region, links in v.items():
        if not isinstance(links, list) or not links:
            raise ConfigError("must be a list of links", path=where, field=f"regions.{region}")
        for link in links:
            if link in robot.unsensed_links:
                raise ConfigError(
                    f"link {link!r} cannot be sensed ({robot.unsensed_links[link]})",
                    path=where,
                    field=f"regions.{region}",
                )
            if link not in robot.links:
                raise ConfigError(
                    f"unknown touch link {link!r}; valid: {', '.join(robot.links)}",
                    path=where,
                    field=f"regions.{region}",
                )
            out[str(link)] = str(region)
    return out


__all__ = ["DescriptionRef", "load_profile_file", "profile_from_dict"]
