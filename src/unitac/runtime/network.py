"""What the runtime needs of a trained network, as plain arrays, and a batch reference forward.

`NetworkSpec` mirrors `unitac.models.mlp.UniTacNet` (features -> affine input normalisation ->
Linear/ReLU trunk -> heads ``point`` / ``contact`` / ``classes``) without importing torch, so the
live estimator runs where only numpy is installed. `spec_from_bundle` builds it from a bundle
(through the bundle's method: `unitac.models.methods`). The feature kinds (`FEATURE_KINDS`) and
the contact detector's formula (`Detector`) are those of `unitac.models`, defined once there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import BundleError
from ..models.detector import Detector as Detector
from ..models.features import FEATURE_KINDS as FEATURE_KINDS
from ..types import FloatArray
from .press import PressSpec

F32 = NDArray[np.float32]

#: input codes of the kernel, one per feature kind (same order as FEATURE_KINDS)
_KIND_CODE = {k: i for i, k in enumerate(FEATURE_KINDS)}
HEAD_KINDS: tuple[str, ...] = ("point", "contact", "classes", "force")


@dataclass(frozen=True)
class Head:
    """One output head: kind (point, contact, classes or force), weight (out, in), bias (out,).

    ``force``: the force on the robot at the contact, base frame [N], de-normalised by the spec's
    force_scale / force_offset."""

    kind: str
    weight: F32
    bias: F32


@dataclass(frozen=True)
class NetworkSpec:
    """A trained network in runtime form.

    features: feature kinds in input order (each one n columns, ``tau_minus_tare_norm`` one);
    in_scale, in_offset: (d,) input normalisation x_n = x * in_scale + in_offset;
    trunk: (weight (out, in), bias (out,)) float32 layers, ReLU after each (dropout is identity at
    inference); heads: the output heads on the trunk's last layer; point_scale, point_offset: (3,)
    de-normalisation of the point head, p_base = y * scale + offset [m];
    no_contact_radius: (r0, r1) [m] for networks with a point head only (the paper's, which
    outputs the origin for "no contact"): contact probability clip((|p| - r0) / (r1 - r0), 0, 1),
    or 1 if |p| > r0 else 0 when r1 == r0 (the bundle's ``contact_radius`` rule);
    press: the inputs come from the press torque (`unitac.runtime.press`) and the detector from
    its smoothed score (needs the detector); force_scale, force_offset: (3,) de-normalisation of
    the force head, f_base = y * scale + offset [N].
    """

    n_joints: int
    features: tuple[str, ...]
    in_scale: FloatArray
    in_offset: FloatArray
    trunk: tuple[tuple[F32, F32], ...]
    heads: tuple[Head, ...]
    point_scale: FloatArray = field(default_factory=lambda: np.ones(3))
    point_offset: FloatArray = field(default_factory=lambda: np.zeros(3))
    no_contact_radius: tuple[float, float] = (0.05, 0.10)
    detector: Detector | None = None
    press: PressSpec | None = None
    force_scale: FloatArray = field(default_factory=lambda: np.ones(3))
    force_offset: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        if self.press is not None and self.detector is None:
            raise BundleError("press estimation needs the tare-norm detector (its onset)")
        for k in self.features:
            if k not in _KIND_CODE:
                raise BundleError(f"unknown feature kind {k!r}; valid kinds: {list(FEATURE_KINDS)}")
        if not self.heads:
            raise BundleError(f"the network has no output head; valid heads: {list(HEAD_KINDS)}")
        kinds = [h.kind for h in self.heads]
        for k in kinds:
            if k not in HEAD_KINDS:
                raise BundleError(f"unknown head {k!r}; valid heads: {list(HEAD_KINDS)}")
        if "point" not in kinds and "classes" not in kinds:
            raise BundleError(
                f"heads {kinds}: need a 'point' or a 'classes' head to place a contact"
            )
        d = self.in_dim
        if self.in_scale.shape != (d,) or self.in_offset.shape != (d,):
            raise BundleError(
                f"input normalisation has shapes {self.in_scale.shape}/{self.in_offset.shape}, "
                f"expected ({d},) for features {list(self.features)} of {self.n_joints} joints"
            )
        width = d
        for i, (w, b) in enumerate(self.trunk):
            if w.ndim != 2 or w.shape[1] != width or b.shape != (w.shape[0],):
                raise BundleError(
                    f"trunk layer {i}: weight {w.shape}, bias {b.shape} do not follow width {width}"
                )
            width = w.shape[0]
        sizes = {"point": 3, "contact": 1, "force": 3}
        for h in self.heads:
            if (
                h.weight.ndim != 2
                or h.weight.shape[1] != width
                or h.bias.shape != (h.weight.shape[0],)
            ):
                raise BundleError(
                    f"head {h.kind!r}: weight {h.weight.shape}, bias {h.bias.shape} "
                    f"do not take width {width}"
                )
            if h.kind in sizes and h.weight.shape[0] != sizes[h.kind]:
                raise BundleError(
                    f"head {h.kind!r} has {h.weight.shape[0]} outputs, expected {sizes[h.kind]}"
                )
        if self.detector is not None and self.detector.sigma.shape != (self.n_joints,):
            raise BundleError(
                f"detector sigma has shape {self.detector.sigma.shape}, expected ({self.n_joints},)"
            )
        dp = self.detector.proj if self.detector is not None else None
        if dp is not None and (
            dp.ndim != 2
            or dp.shape[1] != self.n_joints
            or dp.shape[0] < 1
            or dp.shape[0] > self.n_joints
        ):
            raise BundleError(
                f"detector proj has shape {dp.shape}, expected (k, {self.n_joints}) with "
                f"1 <= k <= {self.n_joints}"
            )
        r0, r1 = self.no_contact_radius
        if not 0.0 <= r0 <= r1:
            raise BundleError(
                f"no_contact_radius {self.no_contact_radius} must satisfy 0 <= r0 <= r1 [m]"
            )

    # -- shapes ---------------------------------------------------------------------------
    @property
    def in_dim(self) -> int:
        dims = {"tau_minus_tare_norm": 1, "leg_wrench": 6}
        return sum(dims.get(k, self.n_joints) for k in self.features)

    @property
    def head_kinds(self) -> tuple[str, ...]:
        return tuple(h.kind for h in self.heads)

    def head(self, kind: str) -> Head | None:
        for h in self.heads:
            if h.kind == kind:
                return h
        return None

    @property
    def n_classes(self) -> int:
        h = self.head("classes")
        return 0 if h is None else int(h.weight.shape[0])

    @property
    def needs_tare(self) -> bool:
        return self.detector is not None or any(
            k.startswith("tau_minus_tare") for k in self.features
        )

    @property
    def needs_gravity(self) -> bool:
        return "tau_minus_gravity" in self.features

    @property
    def needs_legs(self) -> bool:
        """Inputs include the leg wrench (a floating base's legs as a force sensor)."""
        return "leg_wrench" in self.features

    def input_columns(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Per network input: kernel kind code and joint index, both (d,)."""
        kinds: list[int] = []
        joints: list[int] = []
        for k in self.features:
            if k == "tau_minus_tare_norm":
                kinds.append(_KIND_CODE[k])
                joints.append(0)
            elif k == "leg_wrench":
                kinds += [_KIND_CODE[k]] * 6
                joints += list(range(6))
            else:
                kinds += [_KIND_CODE[k]] * self.n_joints
                joints += list(range(self.n_joints))
        return np.asarray(kinds, dtype=np.int64), np.asarray(joints, dtype=np.int64)

    def last_layer(self) -> tuple[F32, F32, dict[str, int]]:
        """Every head fused into one layer: weight (out, in), bias (out,), offsets by head kind."""
        offsets: dict[str, int] = {}
        ws: list[F32] = []
        bs: list[F32] = []
        k = 0
        for h in self.heads:
            offsets[h.kind] = k
            k += h.weight.shape[0]
            ws.append(h.weight)
            bs.append(h.bias)
        return np.vstack(ws).astype(np.float32), np.concatenate(bs).astype(np.float32), offsets

    # -- reference forward ------------------------------------------------------------------
    def features_batch(
        self,
        q: FloatArray,
        tau: FloatArray,
        *,
        tare: FloatArray | None = None,
        gravity: FloatArray | None = None,
        leg_wrench: FloatArray | None = None,
    ) -> FloatArray:
        """Raw (unnormalised) network inputs for N frames, (N, d).

        q, tau: (N, n) [rad], [Nm]; tare: (n,) or (N, n) rest torques [Nm] (features
        ``tau_minus_tare*``); gravity: (N, n) g(q) [Nm] (feature ``tau_minus_gravity``).
        """
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        tau = np.atleast_2d(np.asarray(tau, dtype=np.float64))
        if q.shape != tau.shape or q.shape[1] != self.n_joints:
            raise BundleError(f"q {q.shape} and tau {tau.shape} must both be (N, {self.n_joints})")
        cols: list[FloatArray] = []
        for k in self.features:
            if k == "q":
                cols.append(q)
            elif k == "tau":
                cols.append(tau)
            elif k == "leg_wrench":
                if leg_wrench is None:
                    raise BundleError("feature 'leg_wrench' needs the leg wrench, (N, 6)")
                cols.append(np.asarray(leg_wrench, dtype=np.float64))
            elif k == "tau_minus_gravity":
                if gravity is None:
                    raise BundleError(
                        "feature 'tau_minus_gravity' needs gravity torques g(q), (N, n) [Nm]"
                    )
                cols.append(tau - np.asarray(gravity, dtype=np.float64))
            else:
                if tare is None:
                    raise BundleError(
                        f"feature {k!r} needs a tare: rest torques of the posture, (n,) [Nm]"
                    )
                ext = tau - np.asarray(tare, dtype=np.float64)
                norm = np.linalg.norm(ext, axis=1, keepdims=True)
                if k == "tau_minus_tare":
                    cols.append(ext)
                elif k == "tau_minus_tare_unit":
                    cols.append(ext / np.maximum(norm, 0.01))
                else:
                    cols.append(norm)
        return np.concatenate(cols, axis=1)

    def forward_batch(
        self,
        q: FloatArray,
        tau: FloatArray,
        *,
        tare: FloatArray | None = None,
        gravity: FloatArray | None = None,
    ) -> dict[str, FloatArray]:
        """Head outputs for N frames, float32 maths like the trained model.

        Returns ``point`` (N, 3) [m], ``contact`` (N,) logits, ``classes`` (N, C) logits (the
        heads the network has).
        """
        x = self.features_batch(q, tau, tare=tare, gravity=gravity)
        h = (x * self.in_scale + self.in_offset).astype(np.float32)
        for w, b in self.trunk:
            h = np.maximum(h @ w.T + b, np.float32(0.0))
        out: dict[str, FloatArray] = {}
        for hd in self.heads:
            y = (h @ hd.weight.T + hd.bias).astype(np.float64)
            if hd.kind == "point":
                out["point"] = y * self.point_scale + self.point_offset
            elif hd.kind == "contact":
                out["contact"] = y[:, 0]
            elif hd.kind == "force":
                out["force"] = y * self.force_scale + self.force_offset
            else:
                out["classes"] = y
        return out


def contact_probability(
    spec: NetworkSpec,
    heads: dict[str, FloatArray],
    *,
    tau: FloatArray | None = None,
    tare: FloatArray | None = None,
) -> FloatArray:
    """Contact probability (N,) from head outputs, the rule the kernel applies per frame
    (a `Detector` needs the frames' tau (N, n) and the tare [Nm])."""
    if spec.detector is not None:
        if tau is None or tare is None:
            raise BundleError("the tare-norm detector needs tau and tare [Nm]")
        return spec.detector.probability(tau, tare)
    if "contact" in heads:
        z = heads["contact"]
        out: FloatArray = 0.5 * (1.0 + np.tanh(0.5 * z))  # = sigmoid(z), without overflow
        return out
    if "classes" in heads:
        z = heads["classes"] - heads["classes"].max(axis=1, keepdims=True)
        e = np.exp(z)
        p0: FloatArray = 1.0 - e[:, 0] / e.sum(axis=1)
        return p0
    r = np.linalg.norm(heads["point"], axis=1)
    r0, r1 = spec.no_contact_radius
    if r1 <= r0:
        step: FloatArray = (r > r0).astype(np.float64)
        return step
    pr: FloatArray = np.clip((r - r0) / (r1 - r0), 0.0, 1.0)
    return pr


def random_spec(
    n_joints: int,
    *,
    rng: np.random.Generator,
    features: Sequence[str] = ("tau", "q"),
    hidden: Sequence[int] = (64, 128, 256, 128),
    heads: Sequence[str] = ("point", "contact"),
    n_classes: int = 0,
) -> NetworkSpec:
    """A network with random (He-initialised) weights, for tests and benchmarks."""
    d = sum(1 if k == "tau_minus_tare_norm" else n_joints for k in features)
    trunk: list[tuple[F32, F32]] = []
    width = d
    for h in hidden:
        w = (rng.standard_normal((h, width)) * np.sqrt(2.0 / width)).astype(np.float32)
        b = (0.1 * rng.standard_normal(h)).astype(np.float32)
        trunk.append((w, b))
        width = h
    sizes = {"point": 3, "contact": 1, "classes": n_classes}
    hs = tuple(
        Head(
            k,
            (rng.standard_normal((sizes[k], width)) * np.sqrt(1.0 / width)).astype(np.float32),
            (0.1 * rng.standard_normal(sizes[k])).astype(np.float32),
        )
        for k in heads
    )
    return NetworkSpec(
        n_joints=n_joints,
        features=tuple(features),
        in_scale=rng.uniform(0.2, 2.0, d),
        in_offset=rng.uniform(-0.5, 0.5, d),
        trunk=tuple(trunk),
        heads=hs,
        point_scale=np.full(3, 0.3),
        point_offset=np.array([0.2, 0.0, 0.4]),
    )
