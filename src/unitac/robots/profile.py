"""Robot profiles: everything robot-specific that the MuJoCo model does not say.

A `RobotProfile` is a frozen value: where the description came from (`DescriptionRef`), the
sensor model and rate, the paper's setup (if the paper used this robot), the region map,
action catalogue and simulated executor that `react` uses, and the link-to-region grouping.
Code outside `unitac.robots` reads these fields; it never branches on a robot's name.

Built-in robots register their profiles (`register_profile`, in `unitac.robots.builtin`). Any
other description gets `default_profile`: Franka-like sensors (printed as a default, so the user
can choose with ``--sensor``), 30 Hz, actions only logged. A user may write a profile YAML
(`load_profile_file`, format ``unitac.robot_profile`` version 1; see docs/your_own_robot.md).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ..errors import ConfigError, UnknownNameError

PROFILE_FORMAT = "unitac.robot_profile"
PROFILE_VERSION = 1
#: sensor models a profile may name; anything else is a JSON/YAML file with the fields
SENSOR_PRESETS = ("franka", "spot", "ideal")
#: executors `unitac react` can simulate (behaviors.scenario builds them)
EXECUTORS = ("log", "franka_pick", "spot")
#: action catalogues (behaviors.actions)
ACTION_CATALOGS = ("log", "franka", "spot")


@dataclass(frozen=True)
class DescriptionRef:
    """Where a robot's description is: a built-in name, or a file with what it needs.

    path: absolute path of the MJCF / URDF / xacro file; package_paths: absolute folders
    for ``package://`` and ``$(find)``; xacro_args: ``NAME:=VALUE`` arguments as pairs;
    floating: free joint added on a URDF root; content_hash: ``sha256:`` of the file's bytes.
    """

    builtin: str | None = None
    path: str | None = None
    package_paths: tuple[str, ...] = ()
    xacro_args: tuple[tuple[str, str], ...] = ()
    floating: bool | None = None
    content_hash: str = ""

    @staticmethod
    def for_file(
        path: str | Path,
        *,
        package_paths: Sequence[str | Path] = (),
        xacro_args: Mapping[str, str] | None = None,
        floating: bool | None = None,
    ) -> DescriptionRef:
        p = Path(path).expanduser().resolve()
        return DescriptionRef(
            path=str(p),
            package_paths=tuple(str(Path(x).expanduser().resolve()) for x in package_paths),
            xacro_args=tuple(sorted((str(k), str(v)) for k, v in (xacro_args or {}).items())),
            floating=floating,
            content_hash=file_hash(p) if p.is_file() else "",
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "builtin": self.builtin,
            "path": self.path,
            "package_paths": list(self.package_paths),
            "xacro_args": dict(self.xacro_args),
            "floating": self.floating,
            "content_hash": self.content_hash,
        }

    @staticmethod
    def from_json(doc: Mapping[str, Any], *, source: str = "<profile>") -> DescriptionRef:
        if not isinstance(doc, Mapping):
            raise ConfigError("must be a mapping", path=source, field="description")
        xa = doc.get("xacro_args") or {}
        if not isinstance(xa, Mapping):
            raise ConfigError("must map NAME to VALUE", path=source, field="xacro_args")
        fl = doc.get("floating")
        return DescriptionRef(
            builtin=_opt_str(doc.get("builtin"), source, "description.builtin"),
            path=_opt_str(doc.get("path"), source, "description.path"),
            package_paths=tuple(str(p) for p in doc.get("package_paths") or ()),
            xacro_args=tuple(sorted((str(k), str(v)) for k, v in xa.items())),
            floating=None if fl is None else bool(fl),
            content_hash=str(doc.get("content_hash") or ""),
        )


@dataclass(frozen=True)
class PaperSetup:
    """The paper's collection for this robot and the numbers it reports.

    configurations, markers: counts; rate_hz [Hz]; duration_s: per recording [s];
    results: method -> (accuracy within 12 cm [%], mean L2 error [cm]) as the paper reports.
    """

    configurations: int
    rate_hz: float
    duration_s: float
    markers: int
    results: Mapping[str, tuple[float, float]] = field(default_factory=lambda: MappingProxyType({}))


@dataclass(frozen=True)
class RobotProfile:
    """What is robot-specific beyond the model (see the module docstring).

    name: robot name (datasets, bundles, region maps and touch scripts carry it).
    description: where the model comes from.
    sensor: sensor model: a preset of `SENSOR_PRESETS` or a JSON/YAML file with its fields;
    sensor_default: True when nobody chose it (a robot without a preset): commands print so.
    sensor_params: for a sensor file, its fields as read (so datasets and bundles do not need
    the file), else None.
    rate_hz: sensor rate [Hz]. paper: the paper's setup, None if the paper did not use it.
    region_map: built-in region map name (``behaviors/maps/<name>.yaml``) or a YAML path.
    actions: action catalogue (`ACTION_CATALOGS`); executor: simulated executor (`EXECUTORS`).
    link_regions: link -> region label (links not listed are their own region).
    home: joint configuration to hold, (n,) [rad], or None for the model's own.
    postures: named joint configurations, each (n,) [rad].
    family: built-in robot this one is (a copy of / the official description of), or None.
    demo_sizes: what `unitac demo` collects for it (configurations, duration_s, rate_hz,
    points), or None: the demo does not run it.
    """

    name: str
    description: DescriptionRef = field(default_factory=DescriptionRef)
    sensor: str = "franka"
    sensor_default: bool = True
    sensor_params: Mapping[str, Any] | None = None
    rate_hz: float = 30.0
    paper: PaperSetup | None = None
    region_map: str | None = None
    actions: str = "log"
    executor: str = "log"
    link_regions: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    home: tuple[float, ...] | None = None
    postures: Mapping[str, tuple[float, ...]] = field(default_factory=lambda: MappingProxyType({}))
    family: str | None = None
    demo_sizes: Mapping[str, float] | None = None

    def __post_init__(self) -> None:
        if not self.name:
            raise ConfigError("a robot profile needs a name", field="name")
        if not self.rate_hz > 0:
            raise ConfigError(f"must be > 0 Hz, got {self.rate_hz}", field="rate_hz")
        if self.actions not in ACTION_CATALOGS:
            raise UnknownNameError("action catalogue", self.actions, ACTION_CATALOGS)
        if self.executor not in EXECUTORS:
            raise UnknownNameError("executor", self.executor, EXECUTORS)

    def with_sensor(self, choice: str, *, params: Mapping[str, Any] | None = None) -> RobotProfile:
        """The same profile with the sensor model the user chose (params: a file's fields)."""
        return replace(self, sensor=choice, sensor_default=False, sensor_params=params)

    def to_json(self) -> dict[str, Any]:
        """The profile as JSON (what dataset.json and bundles record)."""
        return {
            "name": self.name,
            "description": self.description.to_json(),
            "sensor": self.sensor,
            "sensor_default": self.sensor_default,
            "sensor_params": None if self.sensor_params is None else dict(self.sensor_params),
            "rate_hz": self.rate_hz,
            "region_map": self.region_map,
            "actions": self.actions,
            "executor": self.executor,
            "link_regions": dict(self.link_regions),
            "home": None if self.home is None else list(self.home),
            "postures": {k: list(v) for k, v in self.postures.items()},
            "family": self.family,
        }

    @staticmethod
    def from_json(doc: Mapping[str, Any], *, source: str = "<profile>") -> RobotProfile:
        """A profile from `to_json` output; the paper setup comes from the family's profile."""
        if not isinstance(doc, Mapping) or not isinstance(doc.get("name"), str):
            raise ConfigError("a robot profile needs a 'name' string", path=source, field="name")
        family = doc.get("family")
        paper = _PROFILES[family].paper if isinstance(family, str) and family in _PROFILES else None
        try:
            return RobotProfile(
                name=str(doc["name"]),
                description=DescriptionRef.from_json(doc.get("description") or {}, source=source),
                sensor=str(doc.get("sensor", "franka")),
                sensor_default=bool(doc.get("sensor_default", True)),
                sensor_params=doc.get("sensor_params") or None,
                rate_hz=float(doc.get("rate_hz", 30.0)),
                paper=paper,
                region_map=_opt_str(doc.get("region_map"), source, "region_map"),
                actions=str(doc.get("actions", "log")),
                executor=str(doc.get("executor", "log")),
                link_regions=MappingProxyType(
                    {str(k): str(v) for k, v in (doc.get("link_regions") or {}).items()}
                ),
                home=None if doc.get("home") is None else tuple(float(v) for v in doc["home"]),
                postures=MappingProxyType(
                    {
                        str(k): tuple(float(x) for x in v)
                        for k, v in (doc.get("postures") or {}).items()
                    }
                ),
                family=family if isinstance(family, str) else None,
            )
        except UnknownNameError as e:
            raise ConfigError(str(e), path=source) from None
        except (TypeError, ValueError, AttributeError) as e:
            raise ConfigError(f"malformed robot profile ({e})", path=source) from None


def _opt_str(v: Any, source: str, fld: str) -> str | None:
    if v is None:
        return None
    if not isinstance(v, str):
        raise ConfigError(f"must be a string, got {v!r}", path=source, field=fld)
    return v


def file_hash(path: str | Path) -> str:
    """``sha256:<hex>`` of a file's bytes."""
    h = hashlib.sha256(Path(path).read_bytes())
    return f"sha256:{h.hexdigest()}"


# -- registry -------------------------------------------------------------------------------------
_PROFILES: dict[str, RobotProfile] = {}


def register_profile(profile: RobotProfile) -> None:
    """Register a built-in robot's profile (its name must be a built-in robot name)."""
    _PROFILES[profile.name] = profile


def registered_profiles() -> tuple[RobotProfile, ...]:
    """Every registered (built-in) profile, by name."""
    from .registry import builtin_names

    return tuple(_PROFILES[n] for n in builtin_names() if n in _PROFILES)


def builtin_with_executor(executor: str) -> RobotProfile:
    """The built-in robot whose profile has this simulated executor (e.g. ``franka_pick``)."""
    for prof in registered_profiles():
        if prof.executor == executor:
            return prof
    raise UnknownNameError(
        "built-in executor", executor, [p.executor for p in registered_profiles()]
    )


def registered_profile(name: str) -> RobotProfile | None:
    """The registered profile of a built-in robot, or None."""
    from .registry import builtin_names

    builtin_names()  # the built-ins register their profiles on import
    return _PROFILES.get(name)


def default_profile(
    name: str, description: DescriptionRef, *, family: str | None = None
) -> RobotProfile:
    """The profile a loaded description gets: its family's (when the description is a copy or
    the official description of a built-in: sensor, rate, paper setup, region map, actions;
    actions are logged, not simulated), else the generic one (sensor chosen by default)."""
    base = registered_profile(family) if family else None
    if base is not None:
        # the simulated executor needs the built-in model's extras (sites, scene): log instead
        return replace(
            base,
            name=name,
            description=description,
            family=family,
            executor="log",
            demo_sizes=None,
        )
    return RobotProfile(name=name, description=description)
