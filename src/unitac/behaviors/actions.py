"""Actions a touch can trigger, and the catalogues of actions each robot backend knows.

An `ActionSpec` is a name plus a few parameters (``lift_leg`` with ``leg: fl``); an
`ActionCatalog` lists the actions a backend can run and the valid values of each parameter, so a
region map can be checked before anything moves.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from ..errors import ConfigError

ParamValue = str | float


@dataclass(frozen=True)
class ActionSpec:
    """An action to run: its name and parameters (strings or numbers, SI units)."""

    name: str
    params: Mapping[str, ParamValue] = field(default_factory=lambda: MappingProxyType({}))

    def __str__(self) -> str:
        if not self.params:
            return self.name
        args = ", ".join(f"{k}={v}" for k, v in sorted(self.params.items()))
        return f"{self.name}({args})"

    def get_str(self, key: str, default: str) -> str:
        v = self.params.get(key, default)
        return str(v)

    def get_float(self, key: str, default: float) -> float:
        v = self.params.get(key, default)
        return float(v)


@dataclass(frozen=True)
class ParamInfo:
    """One parameter of an action.

    choices: valid string values (None: a number is expected, within [lo, hi]).
    default: the value used when the map gives none.
    """

    name: str
    default: ParamValue
    choices: tuple[str, ...] | None = None
    lo: float = float("-inf")
    hi: float = float("inf")
    doc: str = ""


@dataclass(frozen=True)
class ActionInfo:
    """An action a backend knows: name, what it does, its parameters."""

    name: str
    doc: str
    params: tuple[ParamInfo, ...] = ()
    kind: str = "motion"


@dataclass(frozen=True)
class ActionCatalog:
    """The actions of one backend (Spot, Franka, or a logging backend that accepts any name)."""

    name: str
    actions: tuple[ActionInfo, ...]
    accept_any: bool = False

    def __iter__(self) -> Iterator[ActionInfo]:
        return iter(self.actions)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.actions)

    def info(self, name: str) -> ActionInfo | None:
        for a in self.actions:
            if a.name == name:
                return a
        return None

    def validate(
        self, spec: ActionSpec, *, path: str | None = None, field: str = "action"
    ) -> ActionSpec:
        """The spec with defaults filled in; raises ConfigError naming the valid choices."""
        info = self.info(spec.name)
        if info is None:
            if self.accept_any:
                return spec
            raise ConfigError(
                f"unknown action {spec.name!r} for {self.name}; "
                f"valid actions: [{', '.join(self.names)}]",
                path=path,
                field=field,
            )
        known = {p.name: p for p in info.params}
        for key in spec.params:
            if key not in known:
                valid = ", ".join(sorted(known)) or "none"
                raise ConfigError(
                    f"action {spec.name!r} has no parameter {key!r}; valid parameters: [{valid}]",
                    path=path,
                    field=f"{field}.{key}",
                )
        out: dict[str, ParamValue] = {}
        for p in info.params:
            raw = spec.params.get(p.name, p.default)
            if p.choices is not None:
                if str(raw) not in p.choices:
                    raise ConfigError(
                        f"{p.name}={raw!r} is not valid for action {spec.name!r}; valid values: "
                        f"[{', '.join(p.choices)}]",
                        path=path,
                        field=f"{field}.{p.name}",
                    )
                out[p.name] = str(raw)
            else:
                if isinstance(raw, bool) or not isinstance(raw, int | float):
                    raise ConfigError(
                        f"{p.name} of action {spec.name!r} must be a number, got {raw!r}",
                        path=path,
                        field=f"{field}.{p.name}",
                    )
                if not p.lo <= float(raw) <= p.hi:
                    raise ConfigError(
                        f"{p.name}={raw} of action {spec.name!r} is outside [{p.lo}, {p.hi}]",
                        path=path,
                        field=f"{field}.{p.name}",
                    )
                out[p.name] = float(raw)
        return ActionSpec(spec.name, MappingProxyType(out))


_SIDE = ("left", "right")
_LEG = ("fl", "fr", "hl", "hr")

#: Spot: the paper's pHRI design (motion actions from horse training, posture changes and body
#: expressions from dogs). ``direction`` is the side the robot moves or turns *towards*; a
#: region map sets it to the side away from the touch.
SPOT_ACTIONS = ActionCatalog(
    "spot",
    (
        ActionInfo(
            "turn_on_forehand",
            "turn away from the touch, stepping with the front legs, hind legs stepping in place",
            (
                ParamInfo("direction", "left", _SIDE, doc="side the front end turns towards"),
                ParamInfo("yaw", 0.35, lo=0.0, hi=1.0, doc="turn angle [rad]"),
            ),
        ),
        ActionInfo(
            "turn_on_haunches",
            "step the hind legs sideways while the front legs stay put",
            (
                ParamInfo("direction", "left", _SIDE, doc="side the rear end moves towards"),
                ParamInfo("yaw", 0.35, lo=0.0, hi=1.0, doc="turn angle [rad]"),
            ),
        ),
        ActionInfo(
            "shift_on_forehand",
            "shift the body weight forward, over the front legs (touch on the lower rear)",
            (ParamInfo("distance", 0.08, lo=0.0, hi=0.15, doc="body shift [m]"),),
            kind="posture",
        ),
        ActionInfo(
            "shift_on_haunches",
            "shift the body weight back, over the hind legs (touch on the lower front)",
            (ParamInfo("distance", 0.08, lo=0.0, hi=0.15, doc="body shift [m]"),),
            kind="posture",
        ),
        ActionInfo(
            "sidepass",
            "one lateral step away from the touch, body kept aligned",
            (
                ParamInfo("direction", "left", _SIDE, doc="side to step towards"),
                ParamInfo("distance", 0.2, lo=0.0, hi=0.4, doc="lateral step [m]"),
            ),
        ),
        ActionInfo(
            "lift_leg",
            "lift the leg nearest the touch, like a horse offering its hoof",
            (
                ParamInfo("leg", "fl", _LEG, doc="leg to lift"),
                ParamInfo("height", 0.12, lo=0.0, hi=0.25, doc="foot lift [m]"),
            ),
            kind="posture",
        ),
        ActionInfo("lie_down", "lower the body fully to the ground", kind="posture"),
        ActionInfo("sit", "lower the hindquarters, like a dog patted on the hip", kind="posture"),
        ActionInfo(
            "wiggle",
            "sway the body, like a puppy patted on the neck",
            (ParamInfo("cycles", 2.0, lo=1.0, hi=6.0, doc="sway cycles"),),
            kind="expression",
        ),
        ActionInfo(
            "play_bow", "bow the front down and sway while opening the gripper", kind="expression"
        ),
    ),
)

_COLOURS = ("green", "red", "yellow")

#: FR3: the paper's virtual buttons; a touch on a button picks up the block of its colour.
FRANKA_ACTIONS = ActionCatalog(
    "franka",
    (
        ActionInfo(
            "pick_block",
            "reach, grasp, lift and return the block of this colour from the table",
            (ParamInfo("colour", "green", _COLOURS, doc="block colour"),),
        ),
    ),
)

#: Any other robot: actions are only logged (any name is accepted).
LOG_ACTIONS = ActionCatalog("log", (), accept_any=True)


#: catalogue by the name a robot profile gives (``RobotProfile.actions``)
CATALOGS: dict[str, ActionCatalog] = {
    c.name: c for c in (SPOT_ACTIONS, FRANKA_ACTIONS, LOG_ACTIONS)
}


def catalog_for(robot: str) -> ActionCatalog:
    """The action catalogue of a robot (by name): the one its profile names (Spot, Franka);
    robots without a registered profile only log their actions."""
    from ..robots.profile import registered_profile

    prof = registered_profile(robot)
    return CATALOGS[prof.actions] if prof is not None else LOG_ACTIONS
