"""The `Method` interface, the typed config each method carries, and the one registry.

A method is one class (one file under ``unitac/models/methods``) with a frozen config dataclass
beside it (lerobot's ``configuration_*`` / ``modeling_*`` pairing, mink's one class per file):

- ``fit(frames, config, ctx=...)`` -> `BundleParts`: the config sections and tensors it trains;
- ``to_runtime_spec(bundle)`` -> the live estimator's `NetworkSpec`, or None (no network);
- ``predict(bundle, q, tau, ...)`` -> `Prediction`: the numpy reference inference.

`register` adds a method class, `get_method` finds one by name (a one-line error listing the
valid names), `method_names` lists them in registration order (the demo's table order).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any, ClassVar, Self, TypeVar

import numpy as np
from numpy.typing import NDArray

from ...errors import BundleError, UniTacError, UnknownNameError
from ...types import FloatArray, SurfacePoint

if TYPE_CHECKING:
    from ...robots.markers import MarkerSet
    from ...robots.model import RobotModel
    from ..bundle import Bundle
    from ..frames import LabeledFrames
    from ..train import TrainOptions
    from ._network import RuntimeSpec


@dataclass(frozen=True)
class Prediction:
    """Per-frame outputs: p_base (N, 3) [m] robot base frame; p_contact (N,) in [0, 1];
    cls (N,) predicted class (0 = no contact, k = k-th marker of ``classes.marker_ids``) or None;
    force (N, 3) force on the robot at the contact, base frame [N], or None (no force head)."""

    p_base: FloatArray
    p_contact: FloatArray
    cls: NDArray[np.int64] | None = None
    force: FloatArray | None = None


@dataclass(frozen=True)
class MethodConfig:
    """Base of the methods' typed configs. Field names are those of `TrainOptions`, so a config
    is read from the options (`from_options`) and the options a fit hands to the fitting
    primitives are the config's values (`apply_to`): the config is what the method trains with.

    Written to the bundle as ``method_config`` (`to_json`, with its `VERSION`)."""

    VERSION: ClassVar[int] = 1

    @classmethod
    def from_options(cls, options: Any) -> Self:
        """The config of these options: a `TrainOptions`, or a mapping of its fields (an old
        bundle's ``training.options``); fields it does not have keep their defaults."""
        doc: Mapping[str, Any] = options if isinstance(options, Mapping) else vars(options)
        kwargs = {f.name: _tuples(doc[f.name]) for f in fields(cls) if f.name in doc}
        return cls(**kwargs)

    @classmethod
    def from_json(cls, doc: Any, *, source: str) -> Self:
        """Read ``method_config`` as `to_json` wrote it; a one-line `BundleError` otherwise."""
        if not isinstance(doc, dict):
            raise BundleError(f"{source}: must be an object, got {type(doc).__name__}")
        if doc.get("version") != cls.VERSION:
            raise BundleError(
                f"{source}: {cls.__name__} version {doc.get('version')!r} not supported "
                f"(valid: {cls.VERSION}); retrain the bundle with `unitac train`"
            )
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(doc) - names - {"version"})
        if unknown:
            raise BundleError(f"{source}: unknown key {unknown[0]!r}; valid keys: {sorted(names)}")
        try:
            return cls(**{k: _tuples(v) for k, v in doc.items() if k != "version"})
        except (UniTacError, TypeError, ValueError) as e:  # a ConfigError names the field
            raise BundleError(f"{source}: {e}") from None

    def to_json(self) -> dict[str, Any]:
        """Plain JSON: ``{"version": VERSION, <field>: value, ...}`` (tuples as lists)."""
        return {"version": self.VERSION, **{k: _lists(v) for k, v in asdict(self).items()}}

    def apply_to(self, options: TrainOptions) -> TrainOptions:
        """`options` with this config's values (what the fitting primitives read)."""
        return replace(options, **{f.name: getattr(self, f.name) for f in fields(self)})


ConfigT = TypeVar("ConfigT", bound=MethodConfig)


@dataclass(frozen=True)
class FitContext:
    """What a fit needs besides its frames and config.

    robot: the robot model (FK, Jacobians, gravity) or None; markers: the marker set or None;
    options: the run's `TrainOptions` (device, threads, loop, progress; the config's fields
    override its own); surface: sampled surface points to search or project onto, or None
    (sampled in the fit, seeded)."""

    robot: RobotModel | None
    markers: MarkerSet | None
    options: TrainOptions
    surface: list[SurfacePoint] | None = None


@dataclass(frozen=True)
class BundleParts:
    """What a fit produces: the bundle config's method sections (``features``, ``output``,
    ``network``, ``detector``, ...: see `unitac.models.bundle`) and the named tensors."""

    sections: dict[str, Any] = field(default_factory=dict)
    tensors: dict[str, NDArray[Any]] = field(default_factory=dict)


class Method(ABC):
    """One way to localise touches. Subclasses set `name`, `config_type`, `outputs` (the
    ``output`` values its bundles may hold) and `live` (the live estimator runs it)."""

    name: ClassVar[str]
    config_type: ClassVar[type[MethodConfig]]
    outputs: ClassVar[tuple[str, ...]]
    live: ClassVar[bool] = False

    def config(self, options: Any) -> MethodConfig:
        """This method's typed config from `TrainOptions` (or a mapping of its fields)."""
        return self.config_type.from_options(options)

    @abstractmethod
    def fit(self, frames: LabeledFrames, config: Any, *, ctx: FitContext) -> BundleParts:
        """Train on `frames` (all of them) with `config` (a `config_type`)."""

    @abstractmethod
    def predict(
        self,
        bundle: Bundle,
        q: FloatArray,
        tau: FloatArray,
        *,
        tare: FloatArray | None = None,
        q_rest: FloatArray | None = None,
    ) -> Prediction:
        """The method's outputs for frames q (N, n) [rad], tau (N, n) [Nm] (the press torque,
        for a bundle on it), before the bundle's detector and projection (`Bundle.predict`)."""

    def to_runtime_spec(self, bundle: Bundle) -> RuntimeSpec | None:
        """The live estimator's form of the bundle; None: the method has no live network."""
        return None


_REGISTRY: dict[str, Method] = {}

MethodT = TypeVar("MethodT", bound=type[Method])


def register(cls: MethodT) -> MethodT:
    """Class decorator: add a method to the registry under its `name` (once)."""
    if cls.name in _REGISTRY:
        raise ValueError(f"method {cls.name!r} is registered twice")
    _REGISTRY[cls.name] = cls()
    return cls


def get_method(name: str) -> Method:
    """The registered method `name`; `UnknownNameError` (listing the valid names) otherwise."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise UnknownNameError("method", name, method_names()) from None


def method_names() -> tuple[str, ...]:
    """The registered methods' names, in registration order."""
    return tuple(_REGISTRY)


def live_method_names() -> tuple[str, ...]:
    """The methods whose bundles the live estimator runs."""
    return tuple(n for n, m in _REGISTRY.items() if m.live)


def _tuples(v: Any) -> Any:
    return tuple(_tuples(x) for x in v) if isinstance(v, list | tuple) else v


def _lists(v: Any) -> Any:
    return [_lists(x) for x in v] if isinstance(v, list | tuple) else v
