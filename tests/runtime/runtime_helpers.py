"""Helpers of the runtime tests: small seeded networks and a PyTorch twin."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from unitac.runtime.network import NetworkSpec, random_spec


def torch_forward(spec: NetworkSpec, x_raw: np.ndarray) -> dict[str, np.ndarray]:
    """The network in PyTorch eager (float32), written independently of the runtime code."""
    torch = pytest.importorskip("torch", reason="needs the train extra")
    torch.set_num_threads(1)
    layers: list[object] = []
    for w, b in spec.trunk:
        lin = torch.nn.Linear(w.shape[1], w.shape[0])
        with torch.no_grad():
            lin.weight.copy_(torch.from_numpy(w))
            lin.bias.copy_(torch.from_numpy(b))
        layers += [lin, torch.nn.ReLU()]
    trunk = torch.nn.Sequential(*layers).eval()
    x = torch.from_numpy(x_raw.astype(np.float32))
    scale = torch.from_numpy(spec.in_scale.astype(np.float32))
    off = torch.from_numpy(spec.in_offset.astype(np.float32))
    out: dict[str, np.ndarray] = {}
    with torch.inference_mode():
        h = trunk(x * scale + off)
        for hd in spec.heads:
            y = h @ torch.from_numpy(hd.weight).T + torch.from_numpy(hd.bias)
            if hd.kind == "point":
                y = y * torch.from_numpy(spec.point_scale.astype(np.float32)) + torch.from_numpy(
                    spec.point_offset.astype(np.float32)
                )
                out["point"] = y.numpy().astype(np.float64)
            elif hd.kind == "contact":
                out["contact"] = torch.sigmoid(y[:, 0]).numpy().astype(np.float64)
            else:
                out["classes"] = torch.softmax(y, dim=1).numpy().astype(np.float64)
    return out


def make_spec(
    n: int = 7,
    *,
    seed: int = 0,
    features: Sequence[str] = ("tau", "q"),
    heads: Sequence[str] = ("point", "contact"),
    n_classes: int = 0,
    hidden: Sequence[int] = (64, 128, 256, 128),
) -> NetworkSpec:
    return random_spec(
        n,
        rng=np.random.default_rng(seed),
        features=features,
        heads=heads,
        n_classes=n_classes,
        hidden=hidden,
    )


def save_bundle(
    spec: NetworkSpec, path: object, *, robot: str, joint_names: Sequence[str]
) -> object:
    """Write `spec` as a bundle folder in unitac.models.bundle's format (method ``unitac``)."""
    from unitac.models.bundle import BUNDLE_FORMAT, BUNDLE_VERSION, Bundle

    tensors: dict[str, np.ndarray] = {"in_scale": spec.in_scale, "in_offset": spec.in_offset}
    layers: list[dict[str, object]] = []
    for i, (w, b) in enumerate(spec.trunk):
        tensors[f"trunk.{3 * i}.weight"] = w
        tensors[f"trunk.{3 * i}.bias"] = b
        layers += [
            {
                "kind": "linear",
                "in": w.shape[1],
                "out": w.shape[0],
                "weight": f"trunk.{3 * i}.weight",
                "bias": f"trunk.{3 * i}.bias",
            },
            {"kind": "relu"},
            {"kind": "dropout", "p": 0.3, "inference": "identity"},
        ]
    heads: dict[str, dict[str, str]] = {}
    for h in spec.heads:
        tensors[f"heads.{h.kind}.weight"] = h.weight
        tensors[f"heads.{h.kind}.bias"] = h.bias
        heads[h.kind] = {"weight": f"heads.{h.kind}.weight", "bias": f"heads.{h.kind}.bias"}
        if h.kind == "point":
            tensors["point_scale"] = spec.point_scale
            tensors["point_offset"] = spec.point_offset
            heads["point"].update(scale="point_scale", offset="point_offset")
    config = {
        "format": BUNDLE_FORMAT,
        "version": BUNDLE_VERSION,
        "method": "unitac",
        "robot": robot,
        "joint_names": list(joint_names),
        "markers": None,
        "projection": None,
        "features": [{"kind": k} for k in spec.features],
        "needs": {"tare": spec.needs_tare, "robot_model": spec.needs_gravity},
        "normalization": {
            "kind": "minmax",
            "range": [-1, 1],
            "scale": "in_scale",
            "offset": "in_offset",
        },
        "network": {
            "in_dim": spec.in_dim,
            "hidden": [int(w.shape[0]) for w, _ in spec.trunk],
            "dropout": 0.3,
            "layers": layers,
            "heads": heads,
        },
        "output": "point_contact",
    }
    return Bundle(config, tensors).save(path)  # type: ignore[arg-type]
