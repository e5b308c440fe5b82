"""The bundle's ``network`` section, read once: its numpy reference forward (float64, what
`Bundle.predict` and the tables use) and its live form, the runtime's `NetworkSpec`.

The one module of `unitac.models` that builds a runtime value (docs/architecture.md lists the
import): the methods name its type `RuntimeSpec` from here."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ...errors import BundleError
from ...types import FloatArray

if TYPE_CHECKING:
    from ...runtime.network import NetworkSpec
    from ..bundle import Bundle

    #: the runtime's network form, the return type of `Method.to_runtime_spec`
    RuntimeSpec = NetworkSpec


def mlp_heads(bundle: Bundle, x_n: FloatArray, names: tuple[str, ...]) -> dict[str, FloatArray]:
    """The heads `names` of the network on normalised inputs x_n (N, d), float64: ``point``
    (N, 3) [m] and ``force`` (N, 3) [N] de-normalised, ``contact`` (N, 1) and ``classes``
    (N, C) logits."""
    net = bundle.config["network"]
    h = x_n
    for layer in net["layers"]:
        if layer["kind"] == "linear":
            w = bundle.tensor(layer["weight"]).astype(np.float64)
            h = h @ w.T + bundle.tensor(layer["bias"]).astype(np.float64)
        elif layer["kind"] == "relu":
            h = np.maximum(h, 0.0)
        elif layer["kind"] == "dropout":
            pass  # identity at inference
        else:
            raise BundleError(f"unknown layer kind {layer['kind']!r}; valid: linear, relu, dropout")
    out: dict[str, FloatArray] = {}
    for name in names:
        hd = net["heads"][name]
        y: FloatArray = h @ bundle.tensor(hd["weight"]).astype(np.float64).T + bundle.tensor(
            hd["bias"]
        ).astype(np.float64)
        if "scale" in hd:
            y = y * bundle.tensor(hd["scale"]).astype(np.float64) + bundle.tensor(
                hd["offset"]
            ).astype(np.float64)
        out[name] = y
    return out


def softmax(logits: FloatArray) -> FloatArray:
    """Row-wise softmax of (N, C) logits."""
    z = logits - logits.max(axis=1, keepdims=True)
    prob: FloatArray = np.exp(z)
    prob /= prob.sum(axis=1, keepdims=True)
    return prob


def network_spec(
    b: Bundle, *, use: tuple[str, ...], radius: tuple[float, float] = (0.05, 0.05)
) -> NetworkSpec:
    """The `NetworkSpec` of an MLP bundle with the heads `use` (and ``force``, where present:
    the kernel picks its output rule from the heads it is given) and the no-contact radius
    (r0, r1) [m] of point-only networks."""
    from ...runtime.network import Head, NetworkSpec
    from ...runtime.press import PressSpec
    from ..detector import Detector

    net = b.config.get("network")
    if not isinstance(net, dict):
        raise BundleError(f"bundle method {b.method!r} has no 'network'")
    norm = b.config.get("normalization", {})
    scale = np.asarray(b.tensor(norm.get("scale", "in_scale")), dtype=np.float64).ravel()
    offset = np.asarray(b.tensor(norm.get("offset", "in_offset")), dtype=np.float64).ravel()
    heads: list[Head] = []
    denorm = {"point": (np.ones(3), np.zeros(3)), "force": (np.ones(3), np.zeros(3))}
    for name, hd in net.get("heads", {}).items():
        w = np.asarray(b.tensor(hd["weight"]), dtype=np.float32)
        heads.append(Head(str(name), w, np.asarray(b.tensor(hd["bias"]), dtype=np.float32)))
        if name in denorm and "scale" in hd:
            denorm[name] = (
                np.asarray(b.tensor(hd["scale"]), dtype=np.float64).ravel(),
                np.asarray(b.tensor(hd["offset"]), dtype=np.float64).ravel(),
            )
    kinds = [h.kind for h in heads]
    for k in use:
        if k not in kinds:
            output = b.config.get("output")
            raise BundleError(f"bundle output {output!r} needs head {k!r}; the network has {kinds}")
    return NetworkSpec(
        n_joints=len(b.joint_names),
        features=tuple(s["kind"] for s in b.features),
        in_scale=scale,
        in_offset=offset,
        trunk=_trunk(b, net.get("layers", [])),
        heads=tuple(h for h in heads if h.kind in use or h.kind == "force"),
        point_scale=denorm["point"][0],
        point_offset=denorm["point"][1],
        no_contact_radius=radius,
        detector=Detector.from_config(b.config, b.tensors),
        press=PressSpec.from_json(b.config["press"]) if b.config.get("press") else None,
        force_scale=denorm["force"][0],
        force_offset=denorm["force"][1],
    )


def _trunk(b: Bundle, layers: list[dict[str, Any]]) -> tuple[tuple[Any, Any], ...]:
    """The trunk's (weight, bias) float32 pairs; a ReLU must follow every linear layer."""
    trunk: list[tuple[Any, Any]] = []
    expect_relu = False
    for i, layer in enumerate(layers):
        kind = layer.get("kind")
        if kind == "linear":
            if expect_relu:
                raise BundleError(
                    f"network layer {i}: two linear layers without a ReLU between them"
                )
            trunk.append(
                (
                    np.asarray(b.tensor(layer["weight"]), dtype=np.float32),
                    np.asarray(b.tensor(layer["bias"]), dtype=np.float32),
                )
            )
            expect_relu = True
        elif kind == "relu":
            expect_relu = False
        elif kind != "dropout":
            raise BundleError(
                f"network layer {i}: unknown kind {kind!r}; valid: linear, relu, dropout"
            )
    if expect_relu:
        raise BundleError(
            "network: the trunk's last linear layer has no ReLU (the heads follow a ReLU)"
        )
    return tuple(trunk)
