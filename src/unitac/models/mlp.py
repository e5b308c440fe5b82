"""UniTac-Net: the paper's MLP trunk (64-128-256-128, ReLU, dropout 0.3) with output heads.

Heads (any subset): ``point`` (3, linear: the contact point in the robot base frame [m], after an
affine de-normalisation ``p = out * point_scale + point_offset``), ``contact`` (1, a logit of the
contact probability), ``classes`` (C logits: class 0 = no contact, class k = the k-th marker),
``force`` (3, linear: the force on the robot at the contact, base frame [N], de-normalised by
``force_scale`` / ``force_offset``, buffers that exist only with this head).
The input normalisation is part of the module (buffers ``in_scale``/``in_offset``), so the module
maps raw features to outputs; that is also what ONNX export writes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from .paper import PAPER_DROPOUT, PAPER_HIDDEN

HEAD_SIZES = {"point": 3, "contact": 1, "force": 3}


class UniTacNet(nn.Module):
    """features (B, d) -> {"point": (B, 3), "contact": (B,), "classes": (B, C)} (heads chosen)."""

    in_scale: torch.Tensor
    in_offset: torch.Tensor
    point_scale: torch.Tensor
    point_offset: torch.Tensor
    force_scale: torch.Tensor  # only with a force head
    force_offset: torch.Tensor

    def __init__(
        self,
        in_dim: int,
        *,
        heads: Sequence[str],
        n_classes: int = 0,
        hidden: Sequence[int] = PAPER_HIDDEN,
        dropout: float = PAPER_DROPOUT,
    ) -> None:
        super().__init__()
        self.in_dim = in_dim
        self.hidden = tuple(int(h) for h in hidden)
        self.dropout = float(dropout)
        layers: list[nn.Module] = []
        width = in_dim
        for h in self.hidden:
            layers += [nn.Linear(width, h), nn.ReLU(), nn.Dropout(self.dropout)]
            width = h
        self.trunk = nn.Sequential(*layers)
        self.head_names = tuple(heads)
        self.heads = nn.ModuleDict()
        for name in self.head_names:
            size = n_classes if name == "classes" else HEAD_SIZES[name]
            self.heads[name] = nn.Linear(width, size)
        self.register_buffer("in_scale", torch.ones(in_dim))
        self.register_buffer("in_offset", torch.zeros(in_dim))
        self.register_buffer("point_scale", torch.ones(3))
        self.register_buffer("point_offset", torch.zeros(3))
        if "force" in self.head_names:
            self.register_buffer("force_scale", torch.ones(3))
            self.register_buffer("force_offset", torch.zeros(3))

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        h = self.trunk(x * self.in_scale + self.in_offset)
        out: dict[str, torch.Tensor] = {}
        for name in self.head_names:
            y = self.heads[name](h)
            if name == "point":
                y = y * self.point_scale + self.point_offset
            elif name == "contact":
                y = y[:, 0]
            elif name == "force":
                y = y * self.force_scale + self.force_offset
            out[name] = y
        return out

    def layer_config(self) -> list[dict[str, Any]]:
        """The trunk as a declarative list (tensor names refer to the safetensors file)."""
        out: list[dict[str, Any]] = []
        for i, layer in enumerate(self.trunk):
            if isinstance(layer, nn.Linear):
                out.append(
                    {
                        "kind": "linear",
                        "in": layer.in_features,
                        "out": layer.out_features,
                        "weight": f"trunk.{i}.weight",
                        "bias": f"trunk.{i}.bias",
                    }
                )
            elif isinstance(layer, nn.ReLU):
                out.append({"kind": "relu"})
            elif isinstance(layer, nn.Dropout):
                out.append({"kind": "dropout", "p": layer.p, "inference": "identity"})
        return out
