"""A hand-written training step for `UniTacNet`: forward, loss gradient and backward by hand.

Why: the network is small (38-64-128-256-128-3: ~77k multiply-adds a frame), so with autograd a
batch-256 step is dominated by per-op overhead (graph building, ~60 autograd nodes, the
optimizer's bookkeeping), not by its GEMMs. This step issues only the GEMMs and a few
element-wise ops, writes the gradients straight into each parameter's ``.grad`` and leaves the
update to a torch Adam (``fused=True`` where the device has the fused kernel).

What it computes is exactly the autograd step of `unitac.models.train._fit_mlp`:

- trunk: ``z = a W^T + b``, ``a' = relu(z) * noise`` with ``noise = bernoulli(1 - p) / (1 - p)``
  drawn like torch's CPU dropout (``empty_like(z).bernoulli_(1 - p)`` from the default
  generator, in the same order), so the same seed gives the same dropout masks;
- heads and their losses (means over the batch, B rows):
  ``point``/``force``: e = (out - y) / scale with out = z * scale + offset, so de/dz = 1;
  L = sum_i m_i |e_i|^2 / (3 max(sum m, 1)) (m: the row mask, all ones without one), so
  dL/dz = 2 m_i e_i / (3 max(sum m, 1)), times ``force_weight`` for the force head;
  ``classes``: cross-entropy, dL/dz = (softmax(z) - onehot(y)) / B;
  ``contact``: BCE with logits, dL/dz = (sigmoid(z) - y) / B;
- backward: dW = g^T a, db = sum_rows g, g_prev = (g W) * mask (mask = noise where z > 0,
  else 0).

`tests/models/test_fast_step.py` checks gradients, updates and the loss against autograd.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

NOISE: tuple[str, ...] = ("torch", "pcg64")


@dataclass(frozen=True)
class HeadLoss:
    """How one head enters the loss.

    name: ``point`` | ``force`` | ``classes`` | ``contact``; target: (N, 3) float, (N,) int64
    or (N,) float on the training device; mask: (N,) bool rows that count (point/force), or
    None for all; weight: the loss weight.
    """

    name: str
    target: torch.Tensor
    mask: torch.Tensor | None = None
    weight: float = 1.0


class FastStep:
    """One training step of ``net`` on rows ``idx`` of ``x_n`` (inputs already normalised).

    x_n: (N, d) float32, the features after ``in_scale``/``in_offset`` (the net's first op);
    losses: the heads that are trained (a head of the net without a loss gets no gradient,
    like the ``probe`` force head); opt: the optimizer over ``net.parameters()``; noise:
    where dropout masks come from, ``torch`` (the default generator, the draws of torch's CPU
    dropout: bitwise the autograd loop's masks) or ``pcg64`` (numpy bits seeded by ``seed``,
    CPU only: faster).
    """

    def __init__(
        self,
        net: Any,
        x_n: torch.Tensor,
        losses: Mapping[str, HeadLoss],
        opt: torch.optim.Optimizer,
        *,
        noise: str = "torch",
        seed: int = 0,
    ) -> None:
        if noise not in NOISE:
            raise ValueError(f"noise {noise!r}: one of {NOISE}")
        self.x_n = x_n
        self.opt = opt
        self.p = float(net.dropout)
        self.noise = noise
        self._bits = np.random.Generator(np.random.PCG64(seed)).bit_generator
        self._buf: tuple[NDArray[np.bool_], NDArray[np.float32]] | None = None
        self.layers = [m for m in net.trunk if isinstance(m, nn.Linear)]
        self.heads = {name: net.heads[name] for name in losses}
        self.losses = dict(losses)
        self.scales = {"point": net.point_scale}
        self.offsets = {"point": net.point_offset}
        if "force" in net.head_names:
            self.scales["force"] = net.force_scale
            self.offsets["force"] = net.force_offset
        params = [m.weight for m in self.layers] + [m.bias for m in self.layers]
        for h in self.heads.values():
            params += [h.weight, h.bias]
        for prm in params:
            prm.grad = torch.zeros_like(prm)

    @torch.no_grad()
    def __call__(self, idx: torch.Tensor, *, want_loss: bool = False) -> float:
        """Forward, backward and ``opt.step()`` on the rows ``idx`` (B,); the batch loss when
        ``want_loss`` (a device sync, so only asked once an epoch), else NaN."""
        a = self.x_n.index_select(0, idx)
        acts = [a]
        masks: list[torch.Tensor | None] = []
        keep = 1.0 - self.p
        noises = self._numpy_noise(a.shape[0]) if self.noise == "pcg64" and self.p > 0 else None
        for i, lin in enumerate(self.layers):
            z = torch.addmm(lin.bias, a, lin.weight.t())
            if self.p == 0.0:
                a = torch.relu(z)
                masks.append(None)
            else:
                if noises is not None:
                    noise = noises[i]
                else:  # torch's CPU dropout: the same draws from the default generator
                    noise = torch.empty_like(z).bernoulli_(keep)
                    noise.div_(keep)
                # relu(z) * noise == relu(z * noise) (noise >= 0); its gradient is
                # threshold(g, a) * noise: float ops only (bool ops are slow on CPU)
                a = torch.relu(z.mul_(noise))
                masks.append(noise)
            acts.append(a)
        g_h, loss = self._heads_backward(a, idx, want_loss)
        for i in range(len(self.layers) - 1, -1, -1):
            lin = self.layers[i]
            g_z = torch.ops.aten.threshold_backward(g_h, acts[i + 1], 0.0)
            if masks[i] is not None:
                g_z.mul_(masks[i])
            lin.weight.grad = torch.mm(g_z.t(), acts[i])
            lin.bias.grad = g_z.sum(0)
            if i > 0:
                g_h = torch.mm(g_z, lin.weight)
        self.opt.step()
        return loss

    def _numpy_noise(self, b: int) -> list[torch.Tensor]:
        """Dropout noise of every trunk layer for a batch of b rows: keep with probability
        1 - p (a 32-bit uniform below round((1 - p) 2^32): off by < 2^-32), scaled 1 / (1 - p);
        (b, width) views of one buffer, rewritten by the next call."""
        widths = [lin.out_features for lin in self.layers]
        total = b * sum(widths)
        if self._buf is None or self._buf[0].size < total:
            self._buf = (np.empty(total, dtype=bool), np.empty(total, dtype=np.float32))
        keep_b, noise_f = self._buf[0][:total], self._buf[1][:total]
        raw = self._bits.random_raw((total + 1) // 2).view(np.uint32)[:total]
        np.less(raw, np.uint32(min(round((1.0 - self.p) * 2.0**32), 2**32 - 1)), out=keep_b)
        np.multiply(keep_b, np.float32(1.0 / (1.0 - self.p)), out=noise_f)
        flat = torch.from_numpy(noise_f)
        out, s = [], 0
        for w in widths:
            out.append(flat[s : s + b * w].view(b, w))
            s += b * w
        return out

    def _heads_backward(
        self, h: torch.Tensor, idx: torch.Tensor, want_loss: bool
    ) -> tuple[torch.Tensor, float]:
        """Each head's loss gradient into its parameters; d loss / d h (B, width) back."""
        b = h.shape[0]
        g_h: torch.Tensor | None = None
        loss = 0.0
        for name, spec in self.losses.items():
            head = self.heads[name]
            z = torch.addmm(head.bias, h, head.weight.t())
            y = spec.target.index_select(0, idx)
            if name in ("point", "force"):
                e = (z * self.scales[name] + self.offsets[name] - y) / self.scales[name]
                if spec.mask is not None:
                    m = spec.mask.index_select(0, idx).to(z.dtype)
                    denom = 3.0 * m.sum().clamp(min=1.0)
                    g = e * (m[:, None] * (2.0 * spec.weight) / denom)
                    if want_loss:
                        loss += spec.weight * float((e.pow(2).sum(1) * m).sum() / denom)
                else:
                    g = e * (2.0 * spec.weight / (3.0 * b))
                    if want_loss:
                        loss += spec.weight * float(e.pow(2).mean())
            elif name == "classes":
                g = torch.softmax(z, dim=1)
                if want_loss:
                    loss += float(nn.functional.cross_entropy(z, y))
                g[torch.arange(b, device=z.device), y] -= 1.0
                g.div_(b)
            elif name == "contact":
                if want_loss:
                    loss += float(nn.functional.binary_cross_entropy_with_logits(z[:, 0], y))
                g = (torch.sigmoid(z) - y[:, None]).div_(b)
            else:
                raise KeyError(name)
            head.weight.grad = torch.mm(g.t(), h)
            head.bias.grad = g.sum(0)
            g_h = torch.mm(g, head.weight) if g_h is None else g_h.addmm_(g, head.weight)
        if g_h is None:
            raise ValueError("no head to train")
        return g_h, loss if want_loss else float("nan")


def adam(params: Any, *, lr: float, weight_decay: float) -> torch.optim.Adam:
    """torch Adam, with the fused kernel where this torch has it for the device (CPU and CUDA
    in torch >= 2.4), else the default (foreach) implementation."""
    params = list(params)
    try:
        return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, fused=True)
    except (RuntimeError, ValueError):  # no fused kernel for this device/dtype
        return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)


def fit_epochs(
    net: Any,
    x: torch.Tensor,
    losses: Mapping[str, HeadLoss],
    *,
    epochs: int,
    batch: int,
    lr: float,
    weight_decay: float,
    seed: int,
    batches: Any,
    gen: torch.Generator,
    on_epoch: Any = None,
) -> float:
    """Train ``net`` (in place) for ``epochs`` over the rows of the raw features x (N, d) with
    `FastStep` and a fused Adam; the last batch's loss back.

    batches(n, batch, gen, device) yields each epoch's index batches (`train._batches_slice`);
    on_epoch(loss) is called after each epoch. Dropout noise: PCG64 bits seeded by ``seed``
    on CPU, torch's generator (seeded by the caller) on other devices.
    """
    x_n = x * net.in_scale + net.in_offset  # the net's first op, done once for all rows
    opt = adam(net.parameters(), lr=lr, weight_decay=weight_decay)
    noise = "pcg64" if x.device.type == "cpu" else "torch"
    step = FastStep(net, x_n, losses, opt, noise=noise, seed=seed)
    last = float("nan")
    for _ in range(epochs):
        idx_prev: torch.Tensor | None = None
        for idx in batches(x.shape[0], batch, gen, x.device):
            if idx_prev is not None:
                step(idx_prev)
            idx_prev = idx
        if idx_prev is not None:  # the epoch's last batch also gives the loss
            last = step(idx_prev, want_loss=True)
        if on_epoch is not None:
            on_epoch(last)
    return last
