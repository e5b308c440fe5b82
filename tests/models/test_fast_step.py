"""The hand-written training step equals autograd + torch Adam; its dropout noise; determinism."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from torch.nn import functional

from unitac.models._fast_step import (
    OFFLOADS,
    FastStep,
    FlatStep,
    HeadLoss,
    _Tuner,
    adam,
    fit_epochs,
)
from unitac.models.frames import LabeledFrames
from unitac.models.mlp import UniTacNet
from unitac.models.train import TrainOptions, train
from unitac.robots.markers import MarkerSet
from unitac.robots.model import RobotModel

N, D, B = 300, 9, 64


def _data(seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        "x": torch.randn(N, D, generator=g),
        "point": torch.randn(N, 3, generator=g),
        "force": torch.randn(N, 3, generator=g) * 5.0,
        "contact": (torch.rand(N, generator=g) < 0.6).float(),
        "classes": torch.randint(0, 5, (N,), generator=g),
        "pmask": torch.rand(N, generator=g) < 0.7,
        "fmask": torch.rand(N, generator=g) < 0.5,
    }


def _net(heads: list[str], seed: int = 1) -> UniTacNet:
    torch.manual_seed(seed)
    net = UniTacNet(D, heads=heads, n_classes=5, hidden=(16, 32, 8), dropout=0.3)
    with torch.no_grad():  # non-trivial buffers, so their use is checked too
        net.in_scale.uniform_(0.5, 2.0)
        net.in_offset.uniform_(-0.5, 0.5)
        net.point_scale.uniform_(0.5, 2.0)
        net.point_offset.uniform_(-1.0, 1.0)
        if "force" in heads:
            net.force_scale.uniform_(1.0, 5.0)
            net.force_offset.uniform_(-1.0, 1.0)
    return net


def _autograd_loss(net: UniTacNet, d: dict[str, torch.Tensor], idx: torch.Tensor) -> torch.Tensor:
    """The losses of `train._fit_mlp` (point and force masked, force weight 0.5), by autograd."""
    out = net(d["x"][idx])
    loss = torch.zeros(())
    if "classes" in out:
        loss = loss + functional.cross_entropy(out["classes"], d["classes"][idx])
    if "point" in out:
        err = (out["point"] - d["point"][idx]) / net.point_scale
        m = d["pmask"][idx].float()
        loss = loss + (err.pow(2).sum(1) * m).sum() / (3.0 * m.sum().clamp(min=1.0))
    if "force" in out:
        ferr = (out["force"] - d["force"][idx]) / net.force_scale
        fm = d["fmask"][idx].float()
        loss = loss + 0.5 * (ferr.pow(2).sum(1) * fm).sum() / (3.0 * fm.sum().clamp(min=1.0))
    if "contact" in out:
        loss = loss + functional.binary_cross_entropy_with_logits(out["contact"], d["contact"][idx])
    return loss


def _losses(heads: list[str], d: dict[str, torch.Tensor]) -> dict[str, HeadLoss]:
    specs = {
        "point": HeadLoss("point", d["point"], d["pmask"]),
        "force": HeadLoss("force", d["force"], d["fmask"], weight=0.5),
        "contact": HeadLoss("contact", d["contact"]),
        "classes": HeadLoss("classes", d["classes"]),
    }
    return {h: specs[h] for h in heads}


@pytest.mark.parametrize(
    "heads", [["point"], ["point", "force", "contact"], ["classes"], ["contact"]]
)
@pytest.mark.parametrize("fused", [False, True])
def test_fast_step_equals_autograd_and_adam(heads: list[str], fused: bool) -> None:
    torch.set_num_threads(1)
    d = _data()
    ref = _net(heads)
    fast = copy.deepcopy(ref)
    ref.train()
    opt_ref = torch.optim.Adam(ref.parameters(), lr=2.5e-3)
    opt_fast = (
        adam(fast.parameters(), lr=2.5e-3, weight_decay=0.0)
        if fused
        else torch.optim.Adam(fast.parameters(), lr=2.5e-3)
    )
    x_n = d["x"] * fast.in_scale + fast.in_offset
    step = FastStep(fast, x_n, _losses(heads, d), opt_fast, noise="torch")
    perm = torch.randperm(N, generator=torch.Generator().manual_seed(5))
    for s in range(4):  # several steps: the Adam moments are compared too
        idx = perm[s * B : (s + 1) * B]
        torch.manual_seed(100 + s)  # the same dropout draws for both
        loss_ref = _autograd_loss(ref, d, idx)
        opt_ref.zero_grad(set_to_none=True)
        loss_ref.backward()  # type: ignore[no-untyped-call]
        opt_ref.step()
        torch.manual_seed(100 + s)
        loss_fast = step(idx, want_loss=True)
        assert loss_fast == pytest.approx(float(loss_ref.detach()), rel=1e-5)
        for (name, p_ref), p_fast in zip(ref.named_parameters(), fast.parameters(), strict=True):
            assert p_ref.grad is not None and p_fast.grad is not None, name
            torch.testing.assert_close(p_fast.grad, p_ref.grad, rtol=1e-5, atol=1e-6)
            torch.testing.assert_close(p_fast, p_ref, rtol=1e-5, atol=1e-6)
    # and the parameters moved: the comparison is not between two untouched nets
    assert not torch.equal(fast.trunk[0].weight, _net(heads).trunk[0].weight)


def test_fast_step_without_dropout_equals_autograd() -> None:
    d = _data(1)
    torch.manual_seed(2)
    ref = UniTacNet(D, heads=["point"], hidden=(16, 8), dropout=0.0)
    fast = copy.deepcopy(ref)
    opt_ref = torch.optim.Adam(ref.parameters(), lr=1e-2)
    step = FastStep(fast, d["x"], _losses(["point"], d), torch.optim.Adam(fast.parameters(), 1e-2))
    idx = torch.arange(B)
    loss_ref = _autograd_loss(ref, d, idx)
    loss_ref.backward()  # type: ignore[no-untyped-call]
    opt_ref.step()
    assert step(idx, want_loss=True) == pytest.approx(float(loss_ref.detach()), rel=1e-5)
    for p_ref, p_fast in zip(ref.parameters(), fast.parameters(), strict=True):
        torch.testing.assert_close(p_fast, p_ref, rtol=1e-5, atol=1e-6)


def test_pcg64_noise_is_dropout_noise_and_seeded() -> None:
    net = _net(["point"])
    d = _data()
    step = FastStep(
        net,
        d["x"],
        _losses(["point"], d),
        adam(net.parameters(), lr=1e-3, weight_decay=0.0),
        noise="pcg64",
        seed=7,
    )
    noises = step._numpy_noise(4000)
    assert [tuple(n.shape) for n in noises] == [(4000, 16), (4000, 32), (4000, 8)]
    flat = torch.cat([n.reshape(-1) for n in noises])
    kept = flat > 0
    assert torch.all(flat[kept] == torch.tensor(1.0 / 0.7, dtype=torch.float32))
    frac = float(kept.float().mean())  # 224,000 draws: sd of the fraction 0.001
    assert abs(frac - 0.7) < 0.005
    again = FastStep(
        net,
        d["x"],
        _losses(["point"], d),
        adam(net.parameters(), lr=1e-3, weight_decay=0.0),
        noise="pcg64",
        seed=7,
    )._numpy_noise(4000)
    other = FastStep(
        net,
        d["x"],
        _losses(["point"], d),
        adam(net.parameters(), lr=1e-3, weight_decay=0.0),
        noise="pcg64",
        seed=8,
    )._numpy_noise(4000)
    assert torch.equal(torch.cat([n.reshape(-1) for n in again]), flat)
    assert not torch.equal(torch.cat([n.reshape(-1) for n in other]), flat)
    with pytest.raises(ValueError, match="noise 'gauss'"):
        FastStep(
            net,
            d["x"],
            _losses(["point"], d),
            adam(net.parameters(), lr=1e-3, weight_decay=0.0),
            noise="gauss",
        )


def test_fast_loop_is_deterministic_and_learns(
    arm: RobotModel, arm_markers: MarkerSet, arm_frames: LabeledFrames
) -> None:
    small = arm_frames.subset(np.arange(0, len(arm_frames), 3))
    runs = {
        (loop, seed): train(
            "paper-regression",
            small,
            robot=arm,
            markers=arm_markers,
            options=TrainOptions(epochs=8, seed=seed, loop=loop),
        )
        for loop, seed in (("fast", 3), ("fast", 4), ("slice", 3))
    }
    a, c, s = runs[("fast", 3)], runs[("fast", 4)], runs[("slice", 3)]
    b = train(
        "paper-regression",
        small,
        robot=arm,
        markers=arm_markers,
        options=TrainOptions(epochs=8, seed=3, loop="fast"),
    )
    for k in a.tensors:
        np.testing.assert_array_equal(a.tensors[k], b.tensors[k])
    assert not np.array_equal(a.tensors["heads.point.weight"], c.tensors["heads.point.weight"])
    # the same losses as the autograd loop: its final loss is as low, within noise
    loss_fast, loss_slice = a.config["network"]["final_loss"], s.config["network"]["final_loss"]
    assert np.isfinite(loss_fast) and loss_fast < 1.5 * loss_slice + 0.05


def _flat_and_plain(
    heads: list[str], *, helper: bool, offload: str = "all"
) -> tuple[UniTacNet, FlatStep, UniTacNet, FastStep, dict[str, torch.Tensor]]:
    d = _data()
    plain_net = _net(heads)
    flat_net = copy.deepcopy(plain_net)
    x_n = d["x"] * plain_net.in_scale + plain_net.in_offset
    plain = FastStep(
        plain_net,
        x_n,
        _losses(heads, d),
        adam(plain_net.parameters(), lr=2.5e-3, weight_decay=1e-4),
        noise="pcg64",
        seed=11,
    )
    flat = FlatStep(
        flat_net,
        x_n,
        _losses(heads, d),
        lr=2.5e-3,
        weight_decay=1e-4,
        seed=11,
        max_batch=B,
        helper=helper,
        offload=offload,
    )
    return flat_net, flat, plain_net, plain, d


@pytest.mark.parametrize(
    ("helper", "offload"),
    [(False, "none"), (True, "none"), (True, "batch"), (True, "all"), (True, "switch")],
)
@pytest.mark.parametrize("heads", [["point", "force", "contact"], ["classes"]])
def test_flat_step_is_the_previous_step_to_the_bit(
    heads: list[str], helper: bool, offload: str
) -> None:
    """At every offload, and switching offload every step (as `_Tuner` does)."""
    torch.set_num_threads(1)
    flat_net, flat, plain_net, plain, _ = _flat_and_plain(
        heads, helper=helper, offload="all" if offload == "switch" else offload
    )
    perm = torch.randperm(N, generator=torch.Generator().manual_seed(5))
    batches = [perm[s : s + B] for s in range(0, N, B)]  # 4 of 64 rows, then 44
    batches += [perm[s : s + B] for s in range(0, N, B)]  # a second epoch
    flat.prepare(batches[0])
    for k, idx in enumerate(batches):
        nxt = batches[k + 1] if k + 1 < len(batches) else None
        want = k in (4, len(batches) - 1)
        loss_plain = plain(idx, want_loss=want)
        if offload == "switch":
            flat.offload = OFFLOADS[k % 3]
        loss_flat = flat.step(nxt, want_loss=want)
        assert (loss_flat == loss_plain) if want else np.isnan(loss_flat)
        for (name, p_plain), p_flat in zip(
            plain_net.named_parameters(), flat_net.parameters(), strict=True
        ):
            if p_plain.grad is None:  # a head without a loss: untouched by both
                continue
            assert torch.equal(p_flat.grad, p_plain.grad), (k, name)
            assert torch.equal(p_flat, p_plain), (k, name)
    flat.close()
    assert not torch.equal(flat_net.trunk[0].weight, _net(heads).trunk[0].weight)


def test_flat_step_equals_autograd_with_its_own_dropout_noise() -> None:
    """The pcg64 noise path against autograd directly: the reference net is run by hand with
    the very noise the step drew (relu(lin(h)) * noise per layer)."""
    torch.set_num_threads(1)
    heads = ["point", "force", "contact"]
    d = _data(2)
    ref = _net(heads)
    flat_net = copy.deepcopy(ref)
    opt_ref = torch.optim.Adam(ref.parameters(), lr=2.5e-3)
    x_n = d["x"] * ref.in_scale + ref.in_offset
    flat = FlatStep(
        flat_net, x_n, _losses(heads, d), lr=2.5e-3, weight_decay=0.0, seed=3, helper=False
    )
    perm = torch.randperm(N, generator=torch.Generator().manual_seed(6))
    flat.prepare(perm[:B])
    for s in range(3):
        idx = perm[s * B : (s + 1) * B]
        slot = flat._next[0] if flat._next is not None else 0
        noise = flat._noise_t[slot].clone()
        h = d["x"][idx] * ref.in_scale + ref.in_offset
        o = 0
        for lin in [m for m in ref.trunk if isinstance(m, torch.nn.Linear)]:
            w = lin.out_features
            h = torch.relu(lin(h)) * noise[o : o + B * w].view(B, w)
            o += B * w
        out = {name: ref.heads[name](h) for name in heads}
        out["point"] = out["point"] * ref.point_scale + ref.point_offset
        out["force"] = out["force"] * ref.force_scale + ref.force_offset
        out["contact"] = out["contact"][:, 0]
        loss_ref = _loss_of(out, d, idx, ref)
        opt_ref.zero_grad(set_to_none=True)
        loss_ref.backward()  # type: ignore[no-untyped-call]
        opt_ref.step()
        loss = flat.step(perm[(s + 1) * B : (s + 2) * B], want_loss=True)
        assert loss == pytest.approx(float(loss_ref.detach()), rel=1e-5)
        for (name, p_ref), p_flat in zip(
            ref.named_parameters(), flat_net.parameters(), strict=True
        ):
            assert p_ref.grad is not None and p_flat.grad is not None, name
            torch.testing.assert_close(p_flat.grad, p_ref.grad, rtol=1e-5, atol=1e-6)
            torch.testing.assert_close(p_flat, p_ref, rtol=1e-5, atol=1e-6)


def _loss_of(
    out: dict[str, torch.Tensor], d: dict[str, torch.Tensor], idx: torch.Tensor, net: UniTacNet
) -> torch.Tensor:
    """`_autograd_loss` on given outputs (point, force masked; contact)."""
    err = (out["point"] - d["point"][idx]) / net.point_scale
    m = d["pmask"][idx].float()
    loss = (err.pow(2).sum(1) * m).sum() / (3.0 * m.sum().clamp(min=1.0))
    ferr = (out["force"] - d["force"][idx]) / net.force_scale
    fm = d["fmask"][idx].float()
    loss = loss + 0.5 * (ferr.pow(2).sum(1) * fm).sum() / (3.0 * fm.sum().clamp(min=1.0))
    return loss + functional.binary_cross_entropy_with_logits(out["contact"], d["contact"][idx])


def test_flat_step_errors_name_the_problem() -> None:
    _, flat, _, _, _ = _flat_and_plain(["point"], helper=True)
    with pytest.raises(RuntimeError, match="prepare"):
        flat.step(None)
    with pytest.raises(ValueError, match="batch of 65 rows > max_batch 64"):
        flat.prepare(torch.arange(65))
    flat.prepare(torch.arange(B))
    with pytest.raises(RuntimeError, match="prepare\\(\\) twice"):
        flat.prepare(torch.arange(B))
    # an error on the helper thread reaches the caller of step(), not a silent thread
    with pytest.raises(ValueError, match="batch of 65 rows"):
        flat.step(torch.arange(65))
    flat.close()
    with pytest.raises(ValueError, match="offload 'both'"):
        _flat_and_plain(["point"], helper=True, offload="both")
    with pytest.raises(ValueError, match="step 'jit'"):
        fit_epochs(
            _net(["point"]),
            torch.zeros(4, D),
            {},
            epochs=1,
            batch=2,
            lr=1e-3,
            weight_decay=0.0,
            seed=0,
            batches=None,
            gen=torch.Generator(),
            step="jit",
        )


def test_fast_loop_same_bundle_at_any_thread_count_and_as_the_previous_step(
    arm: RobotModel, arm_markers: MarkerSet, arm_frames: LabeledFrames
) -> None:
    small = arm_frames.subset(np.arange(0, len(arm_frames), 3))
    bundles = {
        (loop, threads): train(
            "paper-regression",
            small,
            robot=arm,
            markers=arm_markers,
            options=TrainOptions(epochs=3, seed=3, loop=loop, threads=threads),
        )
        for loop, threads in (("fast", 1), ("fast", 2), ("fast1", 1))
    }
    ref = bundles[("fast", 1)]
    for key, b in bundles.items():
        for k in ref.tensors:
            np.testing.assert_array_equal(b.tensors[k], ref.tensors[k], err_msg=f"{key} {k}")
        assert b.config["network"]["final_loss"] == ref.config["network"]["final_loss"]


def test_tuner_tries_each_offload_then_holds_the_fastest() -> None:
    class Step:
        offload = "all"

    now = [0.0]
    cost = {"none": 3.0, "batch": 1.0, "all": 2.0}  # seconds a step, by offload
    step = Step()
    tuner = _Tuner(step, window=2, rounds=3, hold=5, clock=lambda: now[0])  # type: ignore[arg-type]
    seen = []
    spike = {3}  # a step of the first "batch" window hit by a stall: the median ignores it
    for k in range(2 * (3 * 3 * 2 + 5)):  # two rounds: the trial, then the hold
        seen.append(step.offload)
        now[0] += cost[step.offload] + (100.0 if k in spike else 0.0)
        tuner.tick()
    trial = (["none"] * 2 + ["batch"] * 2 + ["all"] * 2) * 3
    assert seen == (trial + ["batch"] * 5) * 2
    assert tuner.steps == {"none": 12, "batch": 22, "all": 12}
    cost["batch"] = 9.0  # the second core got busy: the next trial picks another
    for _ in range(3 * 3 * 2 + 1):
        now[0] += cost[step.offload]
        tuner.tick()
    assert step.offload == "all"


def test_fit_epochs_flushes_denormals_while_training_only() -> None:
    d = _data()
    net = _net(["point"])
    tiny = torch.tensor([1e-39])  # a denormal float32
    seen: list[float] = []

    def batches(
        n: int, batch: int, gen: torch.Generator, device: torch.device
    ) -> list[torch.Tensor]:
        return [torch.arange(0, B), torch.arange(B, 2 * B)]

    fit_epochs(
        net,
        d["x"],
        {"point": HeadLoss("point", d["point"])},
        epochs=2,
        batch=B,
        lr=1e-3,
        weight_decay=0.0,
        seed=0,
        batches=batches,
        gen=torch.Generator(),
        on_epoch=lambda loss: seen.append(float((tiny * 1.0).item())),
        helper=True,
    )
    assert seen == [0.0, 0.0]  # flushed to zero while training
    assert float((tiny * 1.0).item()) > 0.0  # and not after


def test_cli_threads_reach_the_training_options() -> None:
    from unitac.cli import build_parser
    from unitac.cli.train import options_from_args

    prev = torch.get_num_threads()
    try:
        parser = build_parser()
        one = parser.parse_args(["train", "--data", "d", "--out", "o", "--threads", "1"])
        assert options_from_args(one).threads == 1  # no helper thread either
        default = parser.parse_args(["train", "--data", "d", "--out", "o"])
        assert options_from_args(default).threads == TrainOptions().threads == 1
        two = parser.parse_args(["train", "--data", "d", "--out", "o", "--threads", "2"])
        assert options_from_args(two).threads == 2  # the helper thread
    finally:
        torch.set_num_threads(prev)


def test_flat_step_without_dropout_is_the_previous_step() -> None:
    d = _data(1)
    torch.manual_seed(2)
    plain_net = UniTacNet(D, heads=["point"], hidden=(16, 8), dropout=0.0)
    flat_net = copy.deepcopy(plain_net)
    init = copy.deepcopy(plain_net)
    plain = FastStep(
        plain_net,
        d["x"],
        _losses(["point"], d),
        adam(plain_net.parameters(), lr=1e-2, weight_decay=0.0),
    )
    flat = FlatStep(flat_net, d["x"], _losses(["point"], d), lr=1e-2, weight_decay=0.0, max_batch=B)
    flat.prepare(torch.arange(B))
    for k in range(3):
        plain(torch.arange(k * B, (k + 1) * B))
        flat.step(torch.arange((k + 1) * B, (k + 2) * B) if k < 2 else None)
    flat.close()
    for p_plain, p_flat in zip(plain_net.parameters(), flat_net.parameters(), strict=True):
        assert torch.equal(p_flat, p_plain)
    assert not torch.equal(flat_net.heads["point"].weight, init.heads["point"].weight)
