"""What the feature-based methods share: their config fields, the inputs they train on (features,
tare, normalisation, written to the bundle), the optional surface projection, and the
normalised inputs at inference."""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ...errors import BundleError, ConfigError
from ...types import FloatArray
from ..features import (
    compute_features,
    leg_wrench_batch,
    needs_legs,
    needs_robot,
    needs_tare,
    parse_features,
)
from ..frames import rest_postures, rest_torques
from ..normalize import MinMaxNormalizer
from ..paper import PAPER_BATCH, PAPER_DROPOUT, PAPER_EPOCHS, PAPER_HIDDEN, PAPER_LR
from .base import BundleParts, FitContext, Method, MethodConfig, Prediction

if TYPE_CHECKING:
    from ...robots.model import RobotModel
    from ..bundle import Bundle
    from ..frames import LabeledFrames

#: the paper's inputs, [τ, q]
PAPER_FEATURES: tuple[str, ...] = ("tau", "q")


@dataclass(frozen=True)
class FeatureConfig(MethodConfig):
    """Config of a method on input features.

    features: feature kinds overriding the method's default (None: the default; see
    `unitac.models.features`); projection: snap estimates onto the sampled surface (None, False:
    off); surface_points: surface samples for the projection; seed: of every random choice."""

    features: tuple[str, ...] | None = None
    projection: bool | None = None
    surface_points: int = 1500
    seed: int = 0

    def __post_init__(self) -> None:
        if self.features:
            parse_features(list(self.features))
        if self.surface_points < 1:
            raise ConfigError(f"must be >= 1, got {self.surface_points}", field="surface_points")


@dataclass(frozen=True)
class MlpConfig(FeatureConfig):
    """Config of an MLP method (UniTac-Net trunk; defaults the paper's): epochs, lr (Adam),
    batch_size, hidden widths, dropout after each hidden layer, weight_decay (Adam's L2)."""

    epochs: int = PAPER_EPOCHS
    lr: float = PAPER_LR
    batch_size: int = PAPER_BATCH
    hidden: tuple[int, ...] = PAPER_HIDDEN
    dropout: float = PAPER_DROPOUT
    weight_decay: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.epochs < 1 or self.batch_size < 1 or not self.lr > 0:
            raise ConfigError(
                f"epochs ({self.epochs}) and batch_size ({self.batch_size}) must be >= 1 and lr "
                f"({self.lr}) > 0",
                field="options",
            )
        if not self.hidden or any(int(h) < 1 for h in self.hidden):
            raise ConfigError(f"must be widths >= 1, got {self.hidden}", field="hidden")
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"dropout {self.dropout} must be in [0, 1)", field="dropout")


@dataclass(frozen=True)
class Inputs:
    """The training inputs of a feature method: `specs` (feature kinds), `tare` (N, n) rest
    torques [Nm] or None, `q_rest` (N, n) rest postures [rad] or None, `x` (N, d) raw features
    of the frames' torques, `norm` their min-max normalisation."""

    frames: LabeledFrames
    robot: RobotModel | None
    specs: list[dict[str, str]]
    tare: FloatArray | None
    q_rest: FloatArray | None
    x: FloatArray
    norm: MinMaxNormalizer

    def features(self, tau_in: FloatArray) -> FloatArray:
        """Raw features (N, d) of the frames with torques `tau_in` (N, n) [Nm] (e.g. the press
        torque) in place of theirs."""
        return _features(self.frames, self.robot, self.specs, tau_in, self.tare, self.q_rest)


def _features(
    frames: LabeledFrames,
    robot: RobotModel | None,
    specs: list[dict[str, str]],
    tau_in: FloatArray,
    tare: FloatArray | None,
    q_rest: FloatArray | None,
) -> FloatArray:
    lw = None
    if q_rest is not None and robot is not None and tare is not None:
        lw = leg_wrench_batch(robot, frames.q, tau_in, tare, q_rest)
    return compute_features(specs, frames.q, tau_in, tare=tare, robot=robot, leg_wrench=lw)


class FeatureMethod(Method):
    """A method on input features. `fit` computes them (`fit_inputs`: features, tare,
    normalisation), hands them to `fit_on`, then adds the projection; `predict` normalises the
    frames' features and hands them to `predict_on`. Subclasses set `default_features`."""

    default_features: ClassVar[tuple[str, ...]] = PAPER_FEATURES

    def features_for(self, config: Any, robot: RobotModel | None) -> tuple[str, ...]:
        """The feature kinds when the config names none."""
        return self.default_features

    def tared(self, config: Any) -> bool:
        """Whether the fit needs the tare even where no feature does (a detector on it)."""
        return False

    def fit(self, frames: LabeledFrames, config: Any, *, ctx: FitContext) -> BundleParts:
        parts = BundleParts()
        kinds = config.features or self.features_for(config, ctx.robot)
        inp = fit_inputs(frames, kinds, robot=ctx.robot, tare=self.tared(config), parts=parts)
        self.fit_on(inp, config, ctx, parts)
        fit_projection(config, ctx, parts)
        return parts

    @abstractmethod
    def fit_on(self, inp: Inputs, config: Any, ctx: FitContext, parts: BundleParts) -> None:
        """Fit on the inputs `inp`; write the sections (``output`` among them) and tensors."""

    def predict(
        self,
        bundle: Bundle,
        q: FloatArray,
        tau: FloatArray,
        *,
        tare: FloatArray | None = None,
        q_rest: FloatArray | None = None,
    ) -> Prediction:
        output = check_output(bundle, self.outputs)
        x_n = normalized_input(bundle, q, tau, tare=tare, q_rest=q_rest)
        return self.predict_on(bundle, q, x_n, output)

    @abstractmethod
    def predict_on(self, bundle: Bundle, q: FloatArray, x_n: FloatArray, output: str) -> Prediction:
        """Outputs from the normalised inputs x_n (N, d) of frames at postures q (N, n) [rad]."""


def fit_classes(
    frames: LabeledFrames, ctx: FitContext, parts: BundleParts
) -> tuple[NDArray[np.int64], NDArray[np.bool_], list[int]]:
    """Classes of the frames (0 no contact, 1 + marker index; -1 none: dropped) and the class
    table (``classes``, ``classes.positions``): labels (N,), the kept frames (N,), marker ids."""
    from ..train import _class_table, _marker_ids, class_labels

    ids = _marker_ids(frames, ctx.markers)
    labels = class_labels(frames, ids)
    _class_table(frames, labels, ids, ctx.markers, ctx.robot, parts.sections, parts.tensors)
    return labels, labels >= 0, ids


def fit_inputs(
    frames: LabeledFrames,
    kinds: tuple[str, ...],
    *,
    robot: RobotModel | None,
    tare: bool,
    parts: BundleParts,
) -> Inputs:
    """Features `kinds` of `frames`, their tare (when a feature needs it, or `tare`) and
    normalisation; writes ``features``, ``needs``, ``normalization`` and its tensors."""
    specs = parse_features([{"kind": k} for k in kinds])
    if needs_robot(specs) and robot is None:
        raise ConfigError("feature 'tau_minus_gravity' needs the robot model", field="features")
    use_tare = needs_tare(specs) or tare
    tare_a = rest_torques(frames) if use_tare else None
    q_rest = rest_postures(frames) if needs_legs(specs) else None
    x = _features(frames, robot, specs, frames.tau, tare_a, q_rest)
    norm = MinMaxNormalizer.fit(x)
    parts.sections["features"] = specs
    parts.sections["needs"] = {"tare": use_tare, "robot_model": needs_robot(specs)}
    parts.sections["normalization"] = {
        "kind": "minmax",
        "range": [-1, 1],
        "scale": "in_scale",
        "offset": "in_offset",
    }
    parts.tensors["in_scale"] = norm.scale
    parts.tensors["in_offset"] = norm.offset
    return Inputs(frames, robot, specs, tare_a, q_rest, x, norm)


def fit_projection(config: FeatureConfig, ctx: FitContext, parts: BundleParts) -> None:
    """With ``projection`` on: sample the surface (or take ``ctx.surface``) into the bundle."""
    if not config.projection:
        return
    from ..train import _surface

    if ctx.robot is None:
        raise ConfigError("projection onto the surface needs the robot model", field="projection")
    opts = config.apply_to(ctx.options)
    _surface(ctx.robot, opts, parts.sections, parts.tensors, points=ctx.surface)
    parts.sections["projection"] = {"kind": "surface", "needs": "robot model FK at the frame's q"}


def point_target(frames: LabeledFrames) -> FloatArray:
    """The (0, 0, 0)-trick target (N, 3) [m]: the contact point, or the origin for no contact."""
    out: FloatArray = np.where(frames.contact[:, None], np.nan_to_num(frames.p_base), 0.0)
    return out


def normalized_input(
    bundle: Bundle,
    q: FloatArray,
    tau: FloatArray,
    *,
    tare: FloatArray | None,
    q_rest: FloatArray | None,
) -> FloatArray:
    """The bundle's normalised inputs x_n = x * in_scale + in_offset, (N, d), float64."""
    x = bundle.input_features(q, tau, tare=tare, q_rest=q_rest)
    scale = bundle.tensor("in_scale").astype(np.float64)
    out: FloatArray = x * scale + bundle.tensor("in_offset").astype(np.float64)
    return out


def radius_contact(bundle: Bundle, p: FloatArray) -> FloatArray:
    """The paper's no-contact rule: contact iff ‖p‖ > ``contact_radius`` [m], as 0/1, (N,)."""
    out: FloatArray = (np.linalg.norm(p, axis=1) > float(bundle.config["contact_radius"])).astype(
        np.float64
    )
    return out


def check_output(bundle: Bundle, valid: tuple[str, ...]) -> str:
    """The bundle's ``output``, which must be one of `valid` (its method's)."""
    out = str(bundle.config["output"])
    if out not in valid:
        raise BundleError(
            f"bundle method {bundle.method!r} has output {out!r}; valid: {list(valid)}"
        )
    return out
