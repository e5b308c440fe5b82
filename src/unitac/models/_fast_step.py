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

Two implementations: `FastStep` (any device; a torch Adam does the update) and `FlatStep`
(CPU, the default: the same ops with the overhead taken out, a helper thread, denormals
flushed; the same weights to the bit, see its docstring and docs/benchmarks.md).
`tests/models/test_fast_step.py` checks gradients, updates and the loss against autograd, and
`FlatStep` against `FastStep` bit for bit.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

log = logging.getLogger(__name__)

NOISE: tuple[str, ...] = ("torch", "pcg64")
STEPS: tuple[str, ...] = ("flat", "plain")
# what FlatStep's helper thread does: nothing, the next batch, the next batch + weight gradients
OFFLOADS: tuple[str, ...] = ("none", "batch", "all")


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


def _net_parts(
    net: Any, losses: Mapping[str, HeadLoss]
) -> tuple[
    list[nn.Linear],
    dict[str, nn.Linear],
    dict[str, torch.Tensor],
    dict[str, torch.Tensor],
    list[torch.Tensor],
]:
    """What a step needs of ``net``: its trunk's Linear layers, the heads that get a loss, the
    output scale and offset of the point (and force) head, and every trained parameter
    (the layers' weights, then their biases, then each head's weight and bias)."""
    layers = [m for m in net.trunk if isinstance(m, nn.Linear)]
    heads = {name: net.heads[name] for name in losses}
    scales = {"point": net.point_scale}
    offsets = {"point": net.point_offset}
    if "force" in net.head_names:
        scales["force"] = net.force_scale
        offsets["force"] = net.force_offset
    params = [m.weight for m in layers] + [m.bias for m in layers]
    for h in heads.values():
        params += [h.weight, h.bias]
    return layers, heads, scales, offsets, params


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
        self.layers, self.heads, self.scales, self.offsets, params = _net_parts(net, losses)
        self.losses = dict(losses)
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
        g_h: torch.Tensor | None = None
        loss = 0.0
        for name, spec in self.losses.items():
            head = self.heads[name]
            z = torch.addmm(head.bias, h, head.weight.t())
            y = spec.target.index_select(0, idx)
            mask = spec.mask.index_select(0, idx) if spec.mask is not None else None
            g, part = _head_grad(name, spec, z, y, mask, self.scales, self.offsets, want_loss)
            loss += part
            head.weight.grad = torch.mm(g.t(), h)
            head.bias.grad = g.sum(0)
            g_h = torch.mm(g, head.weight) if g_h is None else g_h.addmm_(g, head.weight)
        if g_h is None:
            raise ValueError("no head to train")
        return g_h, loss if want_loss else float("nan")


def _head_grad(
    name: str,
    spec: HeadLoss,
    z: torch.Tensor,
    y: torch.Tensor,
    mask: torch.Tensor | None,
    scales: Mapping[str, torch.Tensor],
    offsets: Mapping[str, torch.Tensor],
    want_loss: bool,
) -> tuple[torch.Tensor, float]:
    """d loss / d z of one head (B, out) for its outputs z and targets y (B rows), and its
    share of the loss when ``want_loss`` (else 0)."""
    b = z.shape[0]
    loss = 0.0
    if name in ("point", "force"):
        e = (z * scales[name] + offsets[name] - y) / scales[name]
        if mask is not None:
            m = mask.to(z.dtype)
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
    return g, loss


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
    step: str = "flat",
    helper: bool = False,
    offload: str = "auto",
    flush_denormal: bool = True,
) -> float:
    """Train ``net`` (in place) for ``epochs`` over the rows of the raw features x (N, d) with
    a hand-written step and a fused Adam; the last batch's loss back.

    batches(n, batch, gen, device) yields each epoch's index batches (`train._batches_slice`);
    on_epoch(loss) is called after each epoch. step: ``flat`` (`FlatStep`, CPU; ``helper``: with
    its helper thread, doing ``offload``: one of `OFFLOADS`, or ``auto``: the fastest by wall
    time as it goes, `_Tuner`) or ``plain`` (`FastStep` + torch's fused Adam: the previous
    step, and the one on other devices). flush_denormal (``flat``): the CPU flushes denormal
    floats to zero while training (`torch.set_flush_denormal`; off again after): Adam's first
    moments of weights that see no gradient for a while decay through the denormal range
    (0.9^t), where every multiply is a slow microcode assist. Dropout noise: PCG64 bits seeded
    by ``seed`` on CPU (the same for both steps: the same weights to the bit), torch's
    generator (seeded by the caller) on other devices.
    """
    if step not in STEPS:
        raise ValueError(f"step {step!r}: one of {STEPS}")
    x_n = x * net.in_scale + net.in_offset  # the net's first op, done once for all rows
    if x.device.type != "cpu" or step == "plain":
        opt = adam(net.parameters(), lr=lr, weight_decay=weight_decay)
        noise = "pcg64" if x.device.type == "cpu" else "torch"
        plain = FastStep(net, x_n, losses, opt, noise=noise, seed=seed)

        def run(idx: torch.Tensor, nxt: torch.Tensor | None, want_loss: bool) -> float:
            return plain(idx, want_loss=want_loss)

        return _epochs(x.shape[0], epochs, batch, batches, gen, x.device, run, on_epoch)
    if offload not in (*OFFLOADS, "auto"):
        raise ValueError(f"offload {offload!r}: one of {(*OFFLOADS, 'auto')}")
    flat = FlatStep(
        net,
        x_n,
        losses,
        lr=lr,
        weight_decay=weight_decay,
        seed=seed,
        max_batch=batch,
        helper=helper,
        offload="all" if offload == "auto" else offload,
        flush_denormal=flush_denormal,
    )
    tuner = _Tuner(flat) if helper and offload == "auto" else None
    started = False

    def run_flat(idx: torch.Tensor, nxt: torch.Tensor | None, want_loss: bool) -> float:
        nonlocal started
        if not started:
            flat.prepare(idx)
            started = True
        loss = flat.step(nxt, want_loss=want_loss)
        if tuner is not None:
            tuner.tick()
        return loss

    try:
        torch.set_flush_denormal(flush_denormal)
        return _epochs(x.shape[0], epochs, batch, batches, gen, x.device, run_flat, on_epoch)
    finally:
        torch.set_flush_denormal(False)  # torch's default (it has no getter to restore from)
        flat.close()
        if tuner is not None:
            log.debug("fast step: steps per offload %s", tuner.steps, extra={"steps": tuner.steps})


class _Tuner:
    """Picks `FlatStep.offload` by measured wall time, as training goes: a trial runs each of
    `OFFLOADS` for ``window`` steps, in turn, ``rounds`` times (interleaved, so a change in the
    load others put on the cores falls on all of them), scores each by the median of its
    windows, then holds the fastest for ``hold`` steps, then tries again. The weights do not
    depend on it (`FlatStep`).

    steps: how many steps ran with each offload; clock: wall time [s].
    """

    def __init__(
        self,
        step: FlatStep,
        *,
        window: int = 16,
        rounds: int = 3,
        hold: int = 4096,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.step, self.window, self.rounds, self.hold = step, window, rounds, hold
        self.clock = clock
        self.steps = dict.fromkeys(OFFLOADS, 0)
        self._plan: list[str] = []  # the trial windows still to run, then None: hold
        self._times: dict[str, list[float]] = {}
        self._trial()

    def _trial(self) -> None:
        self._plan = list(OFFLOADS) * self.rounds
        self._times = {m: [] for m in OFFLOADS}
        self._next_phase(self._plan.pop(0), self.window)

    def _next_phase(self, mode: str, steps: int) -> None:
        self.step.offload, self._left, self._t0 = mode, steps, self.clock()

    def tick(self) -> None:
        """After each step: count it; at the end of a window or hold, go on to the next."""
        mode = self.step.offload
        self.steps[mode] += 1
        self._left -= 1
        if self._left > 0:
            return
        if not self._times:  # a hold ended
            self._trial()
            return
        self._times[mode].append(self.clock() - self._t0)
        if self._plan:
            self._next_phase(self._plan.pop(0), self.window)
            return
        best = min(OFFLOADS, key=lambda m: float(np.median(self._times[m])))
        self._times = {}
        self._next_phase(best, self.hold)


def _epochs(
    n: int,
    epochs: int,
    batch: int,
    batches: Any,
    gen: torch.Generator,
    device: torch.device,
    run: Any,
    on_epoch: Any,
) -> float:
    """The epochs' batches in order, each handed to run(idx, next_idx, want_loss) with the batch
    after it (None at the end; the next epoch's permutation is drawn one batch early, which
    draws the same permutations); the loss is asked on each epoch's last batch."""

    def stream() -> Iterator[tuple[torch.Tensor, bool]]:
        for _ in range(epochs):
            prev: torch.Tensor | None = None
            for idx in batches(n, batch, gen, device):
                if prev is not None:
                    yield prev, False
                prev = idx
            if prev is not None:
                yield prev, True
            else:
                yield torch.empty(0, dtype=torch.int64), True  # no rows: no step

    last = float("nan")
    it = stream()
    cur = next(it, None)
    while cur is not None:
        nxt = next(it, None)
        idx, end = cur
        nxt_idx = nxt[0] if nxt is not None and nxt[0].numel() else None
        if idx.numel():
            loss = run(idx, nxt_idx, end)
            last = loss if end else last
        if end and on_epoch is not None:
            on_epoch(last)
        cur = nxt
    return last


@dataclass(frozen=True)
class _Views:
    """`FlatStep`'s buffers as the views one batch of b rows in one slot uses, made once (a
    view costs a dispatch of its own, ~40 a step): x (b, d); per trunk layer i: acts, g_z,
    g_z_t (transposed), g_h (b, width_i) and noise (b, width_i, empty list without dropout);
    ys, ms: the heads' targets and masks (b, ...)."""

    x: torch.Tensor
    acts: list[torch.Tensor]
    g_z: list[torch.Tensor]
    g_z_t: list[torch.Tensor]
    g_h: list[torch.Tensor]
    noise: list[torch.Tensor]
    ys: dict[str, torch.Tensor]
    ms: dict[str, torch.Tensor]


class _Helper:
    """One helper thread that runs queued calls in order (numpy's bit generator and torch's
    kernels release the GIL, so its work overlaps the main thread's on a second core).

    ``submit(fn, *args)`` queues a call; ``wait()`` blocks until every queued call has run and
    re-raises the first error one of them raised (one wake-up a wait, not one a call).
    flush_denormal: the thread's CPU flushes denormal floats to zero (`torch.set_flush_denormal`).
    """

    _BARRIER = object()

    def __init__(self, *, flush_denormal: bool = False) -> None:
        self.flush_denormal = flush_denormal
        self._todo: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._done: queue.SimpleQueue[BaseException | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="unitac-fast-step", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        torch.set_num_threads(1)  # this thread's torch kernels on one core, like the main's
        torch.set_flush_denormal(self.flush_denormal)  # a per-thread CPU flag: as the main's
        err: BaseException | None = None
        while (item := self._todo.get()) is not None:
            if item is self._BARRIER:
                self._done.put(err)
                err = None
            elif err is None:  # after an error, skip to the barrier
                try:
                    item[0](*item[1])
                except BaseException as e:  # handed to the main thread by wait()
                    err = e

    def submit(self, fn: Any, *args: Any) -> None:
        self._todo.put((fn, args))

    def wait(self) -> None:
        self._todo.put(self._BARRIER)
        err = self._done.get()
        if err is not None:
            raise err

    def close(self) -> None:
        self.wait()
        self._todo.put(None)
        self._thread.join()


class FlatStep:
    """`FastStep` on CPU with its overhead taken out: the same arithmetic, op for op, so the
    same weights to the bit (`tests/models/test_fast_step.py`).

    - Adam is one call of torch's fused kernel (``torch._fused_adam_``, what
      ``Adam(fused=True).step()`` calls) on the parameter lists, without the optimizer's
      per-step grouping of the tensors and one step-count add per parameter;
    - activations, gradients and the batch are preallocated and written by ``out=`` ops;
    - with ``helper``, a second thread gathers the next batch and draws its dropout bits while
      this step runs (``offload="batch"``), and also computes each layer's weight and bias
      gradients while the main thread goes on down the backward pass (``"all"``); ``"none"``
      leaves it idle. Tasks in parallel, not a GEMM split across threads: each op is the same
      one-thread call in the same order, so the weights do not depend on ``offload``, and
      `offload` may be changed between steps (`fit_epochs` picks the fastest as it goes).

    x_n: (N, d) float32 normalised inputs (CPU); losses: as `FastStep`; lr, weight_decay:
    Adam's (betas 0.9, 0.999, eps 1e-8: torch's defaults); seed: the PCG64 of the dropout bits
    (the stream of `FastStep(noise="pcg64")`); max_batch: rows of the largest batch;
    flush_denormal: set the helper thread's CPU to flush denormals (the caller sets its own).
    Use: ``prepare(idx_0)``, then ``step(idx_1)``, ..., ``step(None)`` (each step trains on the
    batch given before and gathers the one it is handed), then ``close()``.
    """

    def __init__(
        self,
        net: Any,
        x_n: torch.Tensor,
        losses: Mapping[str, HeadLoss],
        *,
        lr: float,
        weight_decay: float,
        seed: int = 0,
        max_batch: int = 256,
        helper: bool = True,
        offload: str = "all",
        flush_denormal: bool = False,
    ) -> None:
        if offload not in OFFLOADS:
            raise ValueError(f"offload {offload!r}: one of {OFFLOADS}")
        if x_n.device.type != "cpu":
            raise ValueError(f"FlatStep runs on CPU; x_n is on {x_n.device}")
        self.x_n = x_n
        self.p = float(net.dropout)
        self.lr, self.weight_decay = float(lr), float(weight_decay)
        self._bits = np.random.Generator(np.random.PCG64(seed)).bit_generator
        self.layers, self.heads, self.scales, self.offsets, params = _net_parts(net, losses)
        self.losses = dict(losses)
        self._adam_state(params)
        self.widths = [lin.out_features for lin in self.layers]
        self._buffers(int(max_batch), x_n.shape[1])
        # views that stay valid: Adam updates the parameters in place
        self._w_t = [lin.weight.t() for lin in self.layers]
        self._head_w_t = {name: h.weight.t() for name, h in self.heads.items()}
        self._cache: dict[tuple[int, int], _Views] = {}
        self._next: tuple[int, int] | None = None  # (slot, rows) of the batch to train on
        self._helper = _Helper(flush_denormal=flush_denormal) if helper else None
        self.offload = offload if helper else "none"  # may change between steps

    def _adam_state(self, params: list[torch.Tensor]) -> None:
        """Adam's moments per parameter; the gradients preallocated (written by ``out=``)."""
        self.params = params
        self.grads = [torch.zeros_like(p) for p in params]
        for prm, g in zip(params, self.grads, strict=True):
            prm.grad = g
        self.exp_avg = [torch.zeros_like(p) for p in params]
        self.exp_avg_sq = [torch.zeros_like(p) for p in params]
        # one step count shared by all (torch's Adam keeps one float32 tensor per parameter,
        # all equal; the kernel only reads them)
        self.step_t = torch.zeros((), dtype=torch.float32)
        self._steps = [self.step_t] * len(params)

    def _buffers(self, mb: int, d: int) -> None:
        """Activations and gradients (mb, width) per layer; two slots of batch inputs, targets,
        masks and dropout noise: the one being trained on and the one being gathered."""
        self._acts = [torch.empty(mb, w) for w in self.widths]
        self._g_z = [torch.empty(mb, w) for w in self.widths]
        self._g_h = [torch.empty(mb, w) for w in self.widths]
        self._x = [torch.empty(mb, d) for _ in range(2)]
        self._ys = [
            {
                k: torch.empty((mb, *s.target.shape[1:]), dtype=s.target.dtype)
                for k, s in self.losses.items()
            }
            for _ in range(2)
        ]
        self._ms = [
            {
                k: torch.empty(mb, dtype=s.mask.dtype)
                for k, s in self.losses.items()
                if s.mask is not None
            }
            for _ in range(2)
        ]
        total = mb * sum(self.widths)
        self._keep = [np.empty(total, dtype=bool) for _ in range(2)]
        self._noise = [np.empty(total, dtype=np.float32) for _ in range(2)]
        self._noise_t = [torch.from_numpy(n) for n in self._noise]

    def _views(self, slot: int, b: int) -> _Views:
        """The views of batch size b in ``slot`` (made on first use)."""
        v = self._cache.get((slot, b))
        if v is None:
            noise, s = [], 0
            if self.p > 0.0:
                for w in self.widths:
                    noise.append(self._noise_t[slot][s : s + b * w].view(b, w))
                    s += b * w
            g_z = [t[:b] for t in self._g_z]
            v = _Views(
                x=self._x[slot][:b],
                acts=[t[:b] for t in self._acts],
                g_z=g_z,
                g_z_t=[t.t() for t in g_z],
                g_h=[t[:b] for t in self._g_h],
                noise=noise,
                ys={k: t[:b] for k, t in self._ys[slot].items()},
                ms={k: t[:b] for k, t in self._ms[slot].items()},
            )
            self._cache[(slot, b)] = v
        return v

    def prepare(self, idx: torch.Tensor) -> None:
        """Gather the first batch, rows ``idx`` (B,) of x_n, and draw its dropout noise."""
        if self._next is not None:
            raise RuntimeError("prepare() twice: step() trains on the batch prepared")
        self._gather(0, idx)
        self._next = (0, int(idx.shape[0]))

    def _gather(self, slot: int, idx: torch.Tensor) -> None:
        """Batch ``idx`` into the buffers of ``slot``: inputs, targets, masks, dropout noise
        (the draws of `FastStep._numpy_noise`, in the same order)."""
        b = int(idx.shape[0])
        if b > self._x[slot].shape[0]:
            raise ValueError(f"batch of {b} rows > max_batch {self._x[slot].shape[0]}")
        torch.index_select(self.x_n, 0, idx, out=self._x[slot][:b])
        for k, spec in self.losses.items():
            torch.index_select(spec.target, 0, idx, out=self._ys[slot][k][:b])
            if spec.mask is not None:
                torch.index_select(spec.mask, 0, idx, out=self._ms[slot][k][:b])
        if self.p > 0.0:
            total = b * sum(self.widths)
            raw = self._bits.random_raw((total + 1) // 2).view(np.uint32)[:total]
            keep = self._keep[slot][:total]
            np.less(raw, np.uint32(min(round((1.0 - self.p) * 2.0**32), 2**32 - 1)), out=keep)
            np.multiply(keep, np.float32(1.0 / (1.0 - self.p)), out=self._noise[slot][:total])

    @torch.no_grad()
    def step(self, next_idx: torch.Tensor | None = None, *, want_loss: bool = False) -> float:
        """Forward, backward and Adam on the batch prepared (by `prepare` or the step before);
        gathers ``next_idx`` (B,) for the next step meanwhile. The batch loss when
        ``want_loss``, else NaN."""
        if self._next is None:
            raise RuntimeError("step() without a batch: prepare(idx) first")
        helper = self._helper if self.offload != "none" else None  # its queue is empty
        slot, b = self._next
        self._next = None
        if next_idx is not None and helper is not None:
            helper.submit(self._gather, 1 - slot, next_idx)
        v = self._views(slot, b)
        acts = self._forward(v)
        g_h, loss = self._heads_backward(acts[-1], v, want_loss)
        grads_helper = helper if self.offload == "all" else None
        for i in range(len(self.layers) - 1, -1, -1):
            g_z = torch.ops.aten.threshold_backward.grad_input(
                g_h, acts[i + 1], 0.0, grad_input=v.g_z[i]
            )
            if v.noise:
                g_z.mul_(v.noise[i])
            if grads_helper is not None:
                grads_helper.submit(self._weight_grad, i, v.g_z_t[i], g_z, acts[i])
            else:
                self._weight_grad(i, v.g_z_t[i], g_z, acts[i])
            if i > 0:
                g_h = torch.mm(g_z, self.layers[i].weight, out=v.g_h[i - 1])
        if helper is not None:
            helper.wait()  # the weight gradients and the next batch
        elif next_idx is not None:  # the same bit stream as on the helper: batch after batch
            self._gather(1 - slot, next_idx)
        if next_idx is not None:
            self._next = (1 - slot, int(next_idx.shape[0]))
        self._adam()
        return loss

    def _forward(self, v: _Views) -> list[torch.Tensor]:
        """The trunk on the batch of ``v``: the activations [input, layer 1, ...]."""
        a = v.x
        acts = [a]
        for i, lin in enumerate(self.layers):
            z = torch.addmm(lin.bias, a, self._w_t[i], out=v.acts[i])
            if v.noise:
                z.mul_(v.noise[i])  # relu(z) * noise == relu(z * noise): noise >= 0
            a = z.relu_()
            acts.append(a)
        return acts

    def _weight_grad(self, i: int, g_z_t: torch.Tensor, g_z: torch.Tensor, a: torch.Tensor) -> None:
        """Trunk layer i: dW = g_z^T a (out, in) and db = the sum of g_z's rows, into its
        ``.grad`` (g_z_t: g_z transposed, a view)."""
        torch.mm(g_z_t, a, out=self.grads[i])
        torch.sum(g_z, 0, out=self.grads[len(self.layers) + i])

    def _adam(self) -> None:
        """torch's fused Adam kernel on the parameter lists (bitwise ``Adam(fused=True)``)."""
        self.step_t.add_(1.0)
        torch._fused_adam_(
            self.params,
            self.grads,
            self.exp_avg,
            self.exp_avg_sq,
            [],
            self._steps,
            lr=self.lr,
            beta1=0.9,
            beta2=0.999,
            weight_decay=self.weight_decay,
            eps=1e-8,
            amsgrad=False,
            maximize=False,
        )

    def _heads_backward(
        self, h: torch.Tensor, v: _Views, want_loss: bool
    ) -> tuple[torch.Tensor, float]:
        """Each head's loss gradient into its parameters; d loss / d h (b, width) back."""
        g_h = v.g_h[-1]
        first = True
        loss = 0.0
        for j, (name, spec) in enumerate(self.losses.items()):
            head = self.heads[name]
            z = torch.addmm(head.bias, h, self._head_w_t[name])
            y = v.ys[name]
            mask = v.ms.get(name)
            g, part = _head_grad(name, spec, z, y, mask, self.scales, self.offsets, want_loss)
            loss += part
            k = 2 * len(self.layers) + 2 * j  # the head's weight and bias in `params`
            torch.mm(g.t(), h, out=self.grads[k])
            torch.sum(g, 0, out=self.grads[k + 1])
            if first:
                torch.mm(g, head.weight, out=g_h)
                first = False
            else:
                g_h.addmm_(g, head.weight)
        if first:
            raise ValueError("no head to train")
        return g_h, loss if want_loss else float("nan")

    def close(self) -> None:
        """Stop the helper thread (if any); the step cannot run after."""
        if self._helper is not None:
            self._helper.close()
            self._helper = None
        self._next = None
