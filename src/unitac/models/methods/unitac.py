"""``unitac``: our default (chosen by the held-out numbers in docs/results.md).

Features of the tared external torque τ − τ_rest only: its direction and its norm (no q: with
tens of postures the network generalises to new postures better without it), plus, on floating
bases, the touch wrench the legs carry. Contact from a threshold on the tared torque in noise
units (``detector="tare_norm"``, `unitac.models.detector`; per joint, or with
``detector_subspace`` the whitened signal-subspace score when it fits the training frames
better: the default on fixed-base arms), or a contact-probability head (``"head"``, BCE).
With ``press``, the features are of the press torque (the tared torque averaged since the
detected onset; `unitac.runtime.press`).
The point head (UniTac-Net trunk, targets standardised) trains on the contact frames the
detector sees; a force head beside it on the frames' true force; ``augment`` extra frames from
the robot model at random surface points near the training postures (fixed-base arms
τ_ext = −J_p(q)ᵀ f; floating bases their stance's quasi-static response, only with
``augment_floating``: `unitac.models.augment`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ...errors import ConfigError, UnknownNameError
from ...types import FloatArray
from ._common import FeatureMethod, Inputs, MlpConfig, check_output
from ._network import mlp_heads, network_spec
from .base import BundleParts, FitContext, Prediction, register

if TYPE_CHECKING:
    from ...robots.model import RobotModel
    from ..bundle import Bundle
    from ..frames import LabeledFrames
    from ..train import TrainOptions
    from ._network import RuntimeSpec

UNITAC_FEATURES: tuple[str, ...] = ("tau_minus_tare_unit", "tau_minus_tare_norm")
DETECTORS: tuple[str, ...] = ("head", "tare_norm")
FORCE_HEADS: tuple[str, ...] = ("probe", "joint")
POINT_FRAMES: tuple[str, ...] = ("contact", "detected")


@dataclass(frozen=True)
class UnitacConfig(MlpConfig):
    """Our default's config (the options are described in `unitac.models.train.TrainOptions`):
    detector ``tare_norm`` | ``head``; point_frames ``detected`` | ``contact``; augment frames (0:
    off), their posture spread [rad] and force range [N]; press and its smoothing [s], restart
    threshold (noise units), frame cap, release (hysteresis; None: fitted), drop and ring (the end
    of a press at its release, `unitac.runtime.press.PressSpec`; press_rebound: use them, None:
    on floating bases); force head on/off,
    ``joint`` | ``probe``, its loss weight; leg_wrench feature on floating bases;
    detector_subspace: also try the tare-norm detector's signal-subspace scores (ranks
    `unitac.models.train.DETECTOR_RANKS`; None: on fixed-base arms only) and, standing on
    feet, without the stance's internal foot forces (detector_stance, None: on for floating
    bases); refine: the model-based refinement of contact estimates (`unitac.models.refine`,
    `unitac.models.refine_floating` on a floating base; None: on where it can run)."""

    detector: str = "tare_norm"
    point_frames: str = "detected"
    augment: int = 20000
    augment_spread_rad: float = 0.15
    augment_force_n: tuple[float, float] = (3.0, 30.0)
    augment_floating: bool = False
    press: bool = True
    press_smooth_s: float = 0.1
    press_reset_k: float = 4.0
    press_max_frames: int = 0
    press_release: float | None = 1.0
    press_drop: float = 0.3
    press_ring: float = 0.8
    press_ring_s: float = 1.0
    press_rebound: bool | None = None
    press_settle_s: float = 0.0
    force: bool = True
    force_head: str = "joint"
    force_weight: float = 1.0
    leg_wrench: bool = True
    detector_subspace: bool | None = None
    detector_stance: bool | None = None
    refine: bool | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.detector not in DETECTORS:
            raise UnknownNameError("detector", self.detector, DETECTORS)
        if self.force_head not in FORCE_HEADS:
            raise UnknownNameError("force head fit", self.force_head, FORCE_HEADS)
        if self.point_frames not in POINT_FRAMES:
            raise UnknownNameError("point_frames choice", self.point_frames, POINT_FRAMES)
        if self.augment < 0:
            raise ConfigError(f"must be >= 0 (0: off), got {self.augment}", field="augment")


@register
class Unitac(FeatureMethod):
    name = "unitac"
    config_type = UnitacConfig
    outputs = ("point_detector", "point_contact")
    live = True
    default_features = UNITAC_FEATURES

    def features_for(self, config: UnitacConfig, robot: RobotModel | None) -> tuple[str, ...]:
        if config.leg_wrench and robot is not None and robot.floating_base:
            return (*UNITAC_FEATURES, "leg_wrench")
        return UNITAC_FEATURES

    def tared(self, config: UnitacConfig) -> bool:
        return config.detector == "tare_norm"

    def fit_on(
        self, inp: Inputs, config: UnitacConfig, ctx: FitContext, parts: BundleParts
    ) -> None:
        from ..train import _fit_mlp

        frames = inp.frames
        opts = config.apply_to(ctx.options)
        x, mask = inp.x, frames.contact
        targets: dict[str, Any] = {"point": np.nan_to_num(frames.p_base)}
        press: Any = None  # a `unitac.runtime.press.PressSpec`
        if config.detector == "tare_norm":
            x, mask, press = _fit_tare_norm(inp, config, parts, robot=ctx.robot)
            parts.sections["output"] = "point_detector"
        else:
            targets["contact"] = frames.contact.astype(np.float64)
            parts.sections["output"] = "point_contact"
        f_true = np.asarray(frames.f_base)
        force_mask = mask & np.all(np.isfinite(f_true), axis=1)
        use_force = config.force and "contact" not in targets and bool(np.any(force_mask))
        if use_force:
            targets["force"] = np.nan_to_num(f_true)
        if config.augment > 0:
            x, targets, mask, force_mask = _augmented(
                inp, opts, ctx, parts, x, targets, mask, force_mask, press=press is not None
            )
        _fit_mlp(
            x,
            targets,
            opts,
            parts.sections,
            parts.tensors,
            point_mask=mask,
            force_mask=force_mask if use_force else None,
        )
        _fit_refine(config, ctx, parts, frames)

    def predict_on(self, bundle: Bundle, q: FloatArray, x_n: FloatArray, output: str) -> Prediction:
        if output == "point_contact":
            out = mlp_heads(bundle, x_n, ("point", "contact"))
            return Prediction(out["point"], 1.0 / (1.0 + np.exp(-out["contact"][:, 0])))
        # "point_detector": the contact probability is the detector's (`Bundle.predict`)
        has_force = "force" in bundle.config["network"]["heads"]
        out = mlp_heads(bundle, x_n, ("point", "force") if has_force else ("point",))
        return Prediction(out["point"], np.ones(x_n.shape[0]), None, out.get("force"))

    def to_runtime_spec(self, bundle: Bundle) -> RuntimeSpec:
        output = check_output(bundle, self.outputs)
        use = ("point", "contact") if output == "point_contact" else ("point",)
        return network_spec(bundle, use=use)


def _fit_tare_norm(
    inp: Inputs, config: UnitacConfig, parts: BundleParts, *, robot: Any
) -> tuple[FloatArray, Any, Any]:
    """The tare-norm detector (`fit_press_detector`; robot: the robot model or None) and the
    inputs on it: features (N, d), the point head's frame mask (N,), the press or None."""
    from ..train import _press_torque

    frames, tare = inp.frames, inp.tare
    if tare is None:
        raise ConfigError("detector 'tare_norm' needs tared features", field="detector")
    sections, tensors = parts.sections, parts.tensors
    floating = robot is not None and robot.floating_base
    press, z = fit_press_detector(frames, tare, config, parts, floating=floating, robot=robot)
    x = inp.x
    if press is not None:
        x = inp.features(_press_torque(frames, tare, sections, tensors, press))
    mask = frames.contact
    if config.point_frames == "detected":
        mask = mask & (z > float(sections["detector"]["threshold"]))
    return x, mask, press


def fit_press_detector(
    frames: Any,
    tare: FloatArray,
    config: UnitacConfig,
    parts: BundleParts,
    *,
    floating: bool = False,
    robot: Any = None,
) -> tuple[Any, FloatArray]:
    """Fit the tare-norm detector into `parts` (its ``detector`` and ``press`` sections and
    tensors): the press smoothing, and with ``detector_subspace`` (None: on a fixed base) the
    score, that fit the training frames better, then the press's release (`_fit_release`).
    frames: the training frames (N); tare: their rest torques (N, n) [Nm]; floating: the robot
    stands on a floating base (``press_rebound`` None: the press's drop and ring are on only
    then, since a fixed arm does not rebound after a release and on FR3 they cost recall;
    ``detector_subspace`` None: the subspace only without it); robot: the robot model (None:
    none), for the stance's internal foot forces the subspace scores leave out
    (``detector_stance``). Returns the press spec (None without press estimation) and the
    detector scores z (N,) of the training frames."""
    from ..train import DETECTOR_RANKS, _fit_detector, _press_spec

    sections, tensors = parts.sections, parts.tensors
    press = _press_spec(config) if config.press else None
    rebound = floating if config.press_rebound is None else config.press_rebound
    if press is not None and not rebound:
        press = replace(press, drop=0.0, ring=0.0)
    subspace = not floating if config.detector_subspace is None else config.detector_subspace
    ranks = DETECTOR_RANKS if subspace else ()
    ignore = _stance_directions(frames, config, robot, floating=floating) if ranks else None
    z = _fit_detector(frames, tare, sections, tensors, press=press, ranks=ranks, ignore=ignore)
    if press is not None and press.smooth_s > 0:
        # smoothing pays where the rest noise is white (Spot's); where slow offsets dominate it
        # (FR3's) it only lags: keep the detector that fits better
        flat = replace(press, smooth_s=0.0)
        alt = BundleParts()
        z2 = _fit_detector(
            frames, tare, alt.sections, alt.tensors, press=flat, ranks=ranks, ignore=ignore
        )
        f1_s = float(sections["detector"]["train_f1"])
        f1_0 = float(alt.sections["detector"]["train_f1"])
        if f1_0 > f1_s:
            press, z = flat, z2
            tensors.pop("detector.proj", None)  # the unsmoothed fit may be per joint
            sections.update(alt.sections)
            tensors.update(alt.tensors)
        sections["detector"]["smoothing_choice"] = {
            "train_f1_smoothed": f1_s,
            "train_f1_unsmoothed": f1_0,
            "chosen_smooth_s": press.smooth_s,
        }
    if press is not None:
        press, z = _fit_release(frames, tare, sections, tensors, press, config.press_release)
        sections["press"] = press.to_json()
    if ignore is not None and sections["detector"].get("rank", 0):
        sections["detector"]["ignored_directions"] = int(ignore.shape[1])
    return press, z


def _stance_directions(
    frames: Any, config: UnitacConfig, robot: Any, *, floating: bool
) -> FloatArray | None:
    """The torque directions (n, m) the subspace scores leave out: the stance's internal foot
    forces at the training frames' mean posture (`unitac.models.detector.stance_internal_torques`)
    when ``detector_stance`` (None: on a floating base) and the robot model is known; else
    None."""
    on = floating if config.detector_stance is None else config.detector_stance
    if not on or robot is None:
        return None
    from ..detector import stance_internal_torques

    basis = stance_internal_torques(robot, np.asarray(frames.q, dtype=np.float64).mean(axis=0))
    return basis if basis.shape[1] else None


def _fit_release(
    frames: Any,
    tare: FloatArray,
    sections: dict[str, Any],
    tensors: dict[str, Any],
    press: Any,
    release: float | None,
) -> tuple[Any, FloatArray]:
    """The press's release (hysteresis: a press goes on while z > release × threshold): the
    given one, or (None) the one of `unitac.models.train.PRESS_RELEASES` with the best training
    F1 among those keeping DETECTOR_MIN_PRECISION on the training frames, at the fitted
    threshold. Why: a light press's score hovers around the threshold, so without it the
    detector flickers in and out of the press (frames missed, and a touch that bounces).
    Returns the press spec and the detector scores (N,) of the training frames with it."""
    from ..train import DETECTOR_MIN_PRECISION, PRESS_RELEASES, _press_scores

    det = sections["detector"]
    cands = PRESS_RELEASES if release is None else (float(release),)
    c = frames.contact
    best: tuple[float, Any, FloatArray] | None = None
    choice: dict[str, float] = {}
    for r in cands:
        spec = replace(press, release=r)
        z = _press_scores(frames, tare, tensors, det, spec)
        hit = z > float(det["threshold"])
        tp, fp = float(np.sum(hit & c)), float(np.sum(hit & ~c))
        prec = tp / (tp + fp) if tp + fp > 0 else 0.0
        f1 = 2 * tp / (2 * tp + fp + float(np.sum(~hit & c)))
        choice[f"train_f1_release_{r:g}"] = f1
        ok = prec >= DETECTOR_MIN_PRECISION or r == 1.0 or len(cands) == 1
        if ok and (best is None or f1 > best[0]):
            best = (f1, spec, z)
    if best is None:  # pragma: no cover  (1.0 is always a candidate when fitted)
        raise ConfigError("no press release keeps the training precision", field="press_release")
    det["release_choice"] = choice
    return best[1], best[2]


def _fit_refine(
    config: UnitacConfig, ctx: FitContext, parts: BundleParts, frames: LabeledFrames
) -> None:
    """With ``refine`` (None: on where it can run: the tare-norm detector and a robot model,
    fixed base or standing on feet): the surface samples (its candidates) and the ``refine``
    section (`unitac.models.refine.RefineConfig`); on a floating base also the
    ``refine_floating`` section and tensors, fitted on the training frames
    (`unitac.models.refine_floating.fit_floating`). On a fixed base the refined force has the
    network's force as its prior (`unitac.models.force`)."""
    robot = ctx.robot
    able = robot is not None and config.detector == "tare_norm"
    on = able if config.refine is None else config.refine
    if not on:
        return
    if robot is None or not able:
        raise ConfigError(
            "the model-based refinement needs the robot model and the 'tare_norm' detector",
            field="refine",
        )
    from ..force import FORCE_PRIOR
    from ..refine import REPORT_DEFAULT, RefineConfig
    from ..train import _surface

    opts = config.apply_to(ctx.options)
    _surface(robot, opts, parts.sections, parts.tensors, points=ctx.surface)
    if not robot.floating_base:
        cfg = RefineConfig(force_prior=FORCE_PRIOR, **REPORT_DEFAULT)
        parts.sections["refine"] = cfg.to_json()
        return
    from ..model_based import CandidateSet
    from ..refine_floating import FLOATING_DEFAULT, POINT_SPREAD_M, fit_floating

    cand = CandidateSet(
        tuple(parts.sections["surface_links"]),
        parts.tensors["surface.link_index"],
        parts.tensors["surface.p_link"],
        parts.tensors["surface.n_link"],
    )
    section, tensors = fit_floating(robot, frames, cand, seed=opts.seed)
    # the refined force with the network's as its prior (the physics alone is worse)
    refine = replace(
        FLOATING_DEFAULT, force=True, force_prior=FORCE_PRIOR, max_spread_m=POINT_SPREAD_M
    )
    parts.sections["refine"] = refine.to_json()
    parts.sections["refine_floating"] = section
    parts.tensors.update(tensors)


def _augmented(
    inp: Inputs,
    opts: TrainOptions,
    ctx: FitContext,
    parts: BundleParts,
    x: FloatArray,
    targets: dict[str, Any],
    mask: Any,
    force_mask: Any,
    *,
    press: bool,
) -> tuple[FloatArray, dict[str, Any], Any, Any]:
    """Training inputs with the robot model's extra frames appended (fixed-base arms by
    −J_pᵀ f; floating bases by their stance response when ``augment_floating``, off by
    default: see `unitac.models.augment`): x, targets, point mask, force mask."""
    from ..train import _augment_any

    robot = ctx.robot
    if robot is None:
        raise ConfigError("augmentation needs the robot model", field="augment")
    aug = _augment_any(robot, inp.frames, inp.specs, opts, ctx.surface, press)
    if aug is None:
        why = "a feature needs the absolute torque (generated touches are tared)"
        if robot.floating_base and not opts.augment_floating:
            why = "floating base: generated touches are off (augment_floating)"
        parts.sections["augment"] = {"frames": 0, "why": why}
        return x, targets, mask, force_mask
    x_aug, p_aug, f_aug, summary = aug
    new_targets = {"point": np.concatenate([targets["point"], p_aug])}
    if "force" in targets:
        new_targets["force"] = np.concatenate([targets["force"], f_aug])
        force_mask = np.concatenate([force_mask, np.ones(len(p_aug), dtype=bool)])
    parts.sections["augment"] = summary
    return (
        np.concatenate([x, x_aug]),
        new_targets,
        np.concatenate([mask, np.ones(len(p_aug), dtype=bool)]),
        force_mask,
    )
