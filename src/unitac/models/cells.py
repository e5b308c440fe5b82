"""A surface-cell classifier: the network's own posterior over where on the robot a touch is.

The robot's surface (the bundle's own surface samples, ``surface.*``) is cut into K **cells**
by a seeded k-means of the samples' link-frame positions, link by link (a cell never spans two
links; each link gets cells in proportion to its samples). A small MLP on the bundle network's
own normalised inputs (the press torque's features, `unitac.models.features`) is trained by
cross-entropy to name the cell of the true contact point, plus class 0 "no contact", on the
bundle's training frames (the recordings, and on fixed-base arms the robot model's generated
frames, as `unitac.models.methods.unitac` trains its point head). Its logits divided by a
temperature fitted on held-out touches (least log loss of the true cell) give p(cell | torques).

A region map then needs no retraining: p(region) = sum over cells of p(cell) x the share of that
cell's samples the map puts in the region (`unitac.behaviors.cells`), so one classifier serves
every map, as the residual transfer does.

Stored in the bundle (format of `unitac.models.bundle`): config section ``cells`` (version 1:
cells, hidden sizes, temperature, the fit's report) and tensors ``cells.sample_cell`` (S,) the
cell of each surface sample, ``cells.{i}.weight`` / ``cells.{i}.bias`` the MLP's linear layers
(ReLU between them). A bundle without the section has no cell classifier; nothing else changes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.cluster.vq import kmeans2
from scipy.spatial import cKDTree

from ..errors import BundleError, ConfigError
from ..types import FloatArray

if TYPE_CHECKING:
    from ..data.frames import LabeledFrames
    from ..robots.model import RobotModel
    from .bundle import Bundle

CONFIG_KEY = "cells"
VERSION = 1
#: temperatures the fit tries (least log loss of the true cell on held-out frames)
TEMPERATURES: tuple[float, ...] = (0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 6.0, 8.0)


def partition_cells(
    link_index: NDArray[np.int64], p_link: FloatArray, *, cells: int, seed: int = 0
) -> NDArray[np.int64]:
    """The cell of every surface sample, (S,) in 0..K-1, K <= `cells`.

    link_index (S,): each sample's link; p_link (S, 3) [m]: its position in that link's frame.
    Each link gets max(1, round(cells x its share of the samples)) cells (at most its sample
    count), found by a seeded k-means++ of its samples; empty clusters are dropped, so every
    cell holds at least one sample and lies on one link."""
    li = np.asarray(link_index, dtype=np.int64).reshape(-1)
    p = np.asarray(p_link, dtype=np.float64).reshape(-1, 3)
    if li.shape[0] != p.shape[0] or li.size == 0:
        raise ConfigError(
            f"link_index {li.shape} and p_link {p.shape} must describe the same S >= 1 samples",
            field="surface",
        )
    if cells < 1:
        raise ConfigError(f"cells={cells} must be >= 1", field="cells")
    out = np.empty(li.shape[0], dtype=np.int64)
    nxt = 0
    for j, lk in enumerate(np.unique(li)):
        sel = np.flatnonzero(li == lk)
        k = int(min(sel.size, max(1, round(cells * sel.size / li.size))))
        if k == 1:
            lab = np.zeros(sel.size, dtype=np.int64)
        else:
            _, lab = kmeans2(p[sel], k, minit="++", seed=np.random.default_rng([seed, j]))
        _, lab = np.unique(lab, return_inverse=True)  # drop empty clusters
        out[sel] = nxt + lab.reshape(-1)
        nxt += int(lab.max()) + 1
    return out


@dataclass(frozen=True)
class Surface:
    """A bundle's surface samples: links (L,), link index (S,), p_link (S, 3) [m] link frame."""

    links: tuple[str, ...]
    link_index: NDArray[np.int64]
    p_link: FloatArray

    @staticmethod
    def of_bundle(bundle: Bundle) -> Surface:
        """The bundle's ``surface.*`` samples (the refiner's candidates)."""
        if "surface_links" not in bundle.config:
            raise BundleError("the cell classifier needs a bundle with surface samples (surface.*)")
        return Surface(
            tuple(str(x) for x in bundle.config["surface_links"]),
            np.asarray(bundle.tensor("surface.link_index"), dtype=np.int64).reshape(-1),
            np.asarray(bundle.tensor("surface.p_link"), dtype=np.float64).reshape(-1, 3),
        )


def nearest_samples(
    robot: RobotModel, surface: Surface, p_base: FloatArray, q: FloatArray
) -> NDArray[np.int64]:
    """The surface sample nearest each point p_base (N, 3) [m] base frame at its posture q
    (N, n) [rad]: every point is taken into every link's frame (batched forward kinematics)
    and matched to that link's samples; the nearest over the links wins. Returns (N,)."""
    p = np.asarray(p_base, dtype=np.float64).reshape(-1, 3)
    qa = np.atleast_2d(np.asarray(q, dtype=np.float64))
    best_d = np.full(p.shape[0], np.inf)
    best_i = np.zeros(p.shape[0], dtype=np.int64)
    chunk = 4096
    for s in range(0, p.shape[0], chunk):
        rot, org = robot.link_poses(surface.links, qa[s : s + chunk])
        pc = p[s : s + chunk]
        for lk in range(len(surface.links)):
            rows = np.flatnonzero(surface.link_index == lk)
            if rows.size == 0:
                continue
            # p_link = R^T (p - o), per frame
            loc = np.einsum("nji,nj->ni", rot[:, lk], pc - org[:, lk])
            d, j = cKDTree(surface.p_link[rows]).query(loc, k=1)
            better = d < best_d[s : s + chunk]
            best_d[s : s + chunk][better] = d[better]
            best_i[s : s + chunk][better] = rows[np.asarray(j)[better]]
    return best_i


@dataclass(frozen=True)
class CellModel:
    """A trained cell classifier: `layers` (weight (out, in), bias (out,)) float32 with a ReLU
    between them, on the bundle network's normalised inputs (N, d); `sample_cell` (S,) the cell
    of each of the bundle's surface samples; `temperature` dividing the logits; `report` the
    fit's numbers. Classes: 0 no contact, 1 + c the cell c."""

    layers: tuple[tuple[NDArray[np.float32], NDArray[np.float32]], ...]
    sample_cell: NDArray[np.int64]
    temperature: float = 1.0
    report: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if not self.layers:
            raise ConfigError("a cell model needs at least one layer", field="cells")
        if self.temperature <= 0:
            raise ConfigError(f"temperature {self.temperature} must be > 0", field="temperature")
        if self.layers[-1][0].shape[0] != self.cells + 1:
            raise BundleError(
                f"cells: the last layer has {self.layers[-1][0].shape[0]} outputs, expected "
                f"{self.cells + 1} (no contact + {self.cells} cells)"
            )

    @property
    def cells(self) -> int:
        """K, the number of cells."""
        return int(self.sample_cell.max()) + 1

    def logits(self, x_n: FloatArray) -> FloatArray:
        """Raw logits (N, K + 1) of normalised inputs x_n (N, d)."""
        h = np.atleast_2d(np.asarray(x_n, dtype=np.float64))
        for i, (w, b) in enumerate(self.layers):
            h = h @ w.T.astype(np.float64) + b.astype(np.float64)
            if i < len(self.layers) - 1:
                h = np.maximum(h, 0.0)
        return h

    def probs(self, x_n: FloatArray, *, temperature: float | None = None) -> FloatArray:
        """p(class) (N, K + 1) at the model's temperature (or `temperature`)."""
        return softmax(self.logits(x_n) / (temperature or self.temperature))

    def store(self, bundle: Bundle) -> None:
        """Write the ``cells`` section and ``cells.*`` tensors into `bundle` (replacing any)."""
        for k in [k for k in bundle.tensors if k.startswith("cells.")]:
            del bundle.tensors[k]
        bundle.tensors["cells.sample_cell"] = self.sample_cell.astype(np.int64)
        for i, (w, b) in enumerate(self.layers):
            bundle.tensors[f"cells.{i}.weight"] = np.ascontiguousarray(w, dtype=np.float32)
            bundle.tensors[f"cells.{i}.bias"] = np.ascontiguousarray(b, dtype=np.float32)
        bundle.config[CONFIG_KEY] = {
            "version": VERSION,
            "cells": self.cells,
            "layers": len(self.layers),
            "hidden": [int(w.shape[0]) for w, _ in self.layers[:-1]],
            "temperature": float(self.temperature),
            "classes": "0 no contact, 1 + cell",
            "fit": self.report or {},
        }

    @staticmethod
    def from_bundle(bundle: Bundle) -> CellModel | None:
        """The bundle's cell classifier (None: the bundle has none)."""
        sec = bundle.config.get(CONFIG_KEY)
        if sec is None:
            return None
        if not isinstance(sec, dict) or int(sec.get("version", 0)) != VERSION:
            raise BundleError(f"config '{CONFIG_KEY}': unknown version; valid: {VERSION}")
        n = int(sec["layers"])
        layers = tuple(
            (
                np.asarray(bundle.tensor(f"cells.{i}.weight"), dtype=np.float32),
                np.asarray(bundle.tensor(f"cells.{i}.bias"), dtype=np.float32),
            )
            for i in range(n)
        )
        return CellModel(
            layers,
            np.asarray(bundle.tensor("cells.sample_cell"), dtype=np.int64),
            float(sec["temperature"]),
            dict(sec.get("fit", {})),
        )


def softmax(z: FloatArray) -> FloatArray:
    """Row-wise softmax of (N, C)."""
    e = np.exp(z - z.max(axis=1, keepdims=True))
    out: FloatArray = e / e.sum(axis=1, keepdims=True)
    return out


def normalise(bundle: Bundle, x: FloatArray) -> FloatArray:
    """The bundle network's normalised inputs of raw features x (N, d)."""
    scale = np.asarray(bundle.tensor("in_scale"), dtype=np.float64).ravel()
    offset = np.asarray(bundle.tensor("in_offset"), dtype=np.float64).ravel()
    out: FloatArray = x * scale + offset
    return out


def press_inputs(bundle: Bundle, frames: LabeledFrames) -> tuple[FloatArray, NDArray[np.bool_]]:
    """The bundle network's normalised inputs of every frame (N, d), from the press torque as
    the live sensor computes it (causal per recording, the bundle's detector and press), and
    whether the detector is on at the frame (N,) (all True for a bundle without the tare-norm
    detector). The tare is each posture's rest mean (`unitac.models.frames.rest_torques`)."""
    from .detector import Detector
    from .features import needs_legs
    from .frames import rest_postures, rest_torques

    tare = rest_torques(frames)
    q_rest = rest_postures(frames) if needs_legs(bundle.features) else None
    tau_in = frames.tau
    on = np.ones(len(frames), dtype=bool)
    det = Detector.from_config(bundle.config, bundle.tensors)
    if bundle.config.get("press") and det is not None:
        tau_in, z = bundle._press(det, frames.tau, tare, frames.t, frames.episode)
        on = z > float(det.threshold)
    x = bundle.input_features(frames.q, tau_in, tare=tare, q_rest=q_rest)
    return normalise(bundle, x), on


@dataclass(frozen=True)
class TrainingSet:
    """Cell-classifier training inputs: x_n (N, d) normalised; y (N,) class (0 no contact,
    1 + cell); generated (N,) True for the robot model's generated frames."""

    x_n: FloatArray
    y: NDArray[np.int64]
    generated: NDArray[np.bool_]


def training_set(
    bundle: Bundle,
    frames: LabeledFrames,
    robot: RobotModel,
    sample_cell: NDArray[np.int64],
    *,
    generated: bool = True,
    max_rest: int | None = None,
    seed: int = 0,
) -> TrainingSet:
    """The bundle's training frames labelled by cell: the contact frames the detector sees
    (the point head's ``detected`` frames) by their true point's cell, rest frames as class 0
    (at most `max_rest` of them, seeded; None: as many as contact frames), and with
    `generated`, where the bundle was trained on them (section ``augment`` frames > 0), the
    robot model's frames (`unitac.models.train._augment`, the bundle's training options)."""
    surface = Surface.of_bundle(bundle)
    x_n, on = press_inputs(bundle, frames)
    touch = frames.contact & on
    rows = np.flatnonzero(touch)
    cell = sample_cell[nearest_samples(robot, surface, frames.p_base[rows], frames.q[rows])]
    rest = np.flatnonzero(~frames.contact)
    rng = np.random.default_rng([seed, 0xCE11])
    cap = rows.size if max_rest is None else max_rest
    if rest.size > cap:
        rest = np.sort(rng.choice(rest, size=cap, replace=False))
    xs = [x_n[rows], x_n[rest]]
    ys = [cell + 1, np.zeros(rest.size, dtype=np.int64)]
    gen = [np.zeros(rows.size + rest.size, dtype=bool)]
    aug = bundle.config.get("augment") or {}
    if generated and int(aug.get("frames", 0)) > 0 and not robot.floating_base:
        xa, pa, qa = _generated(bundle, frames, robot, surface)
        xs.append(xa)
        ys.append(sample_cell[nearest_samples(robot, surface, pa, qa)] + 1)
        gen.append(np.ones(xa.shape[0], dtype=bool))
    return TrainingSet(np.concatenate(xs), np.concatenate(ys), np.concatenate(gen))


def _generated(
    bundle: Bundle, frames: LabeledFrames, robot: RobotModel, surface: Surface
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The robot model's generated press frames of the bundle's training options, on its
    surface samples: normalised inputs (A, d), points (A, 3) [m], postures (A, n) [rad]."""
    from ..types import SurfacePoint
    from .train import TrainOptions, _augment, augment_postures, augment_rng

    stored = bundle.config.get("training", {}).get("options", {})
    base = TrainOptions()
    opts = replace(
        base,
        seed=int(stored.get("seed", base.seed)),
        augment=int(stored.get("augment", base.augment)),
        augment_spread_rad=float(stored.get("augment_spread_rad", base.augment_spread_rad)),
        augment_force_n=tuple(stored.get("augment_force_n", base.augment_force_n)),
    )
    n_link = np.asarray(bundle.tensor("surface.n_link"), dtype=np.float64).reshape(-1, 3)
    pts = [
        SurfacePoint(surface.links[int(li)], surface.p_link[i], n_link[i], "")
        for i, li in enumerate(surface.link_index)
    ]
    press = bool(bundle.config.get("press"))
    x, p, _ = _augment(robot, frames, list(bundle.features), opts, points=pts, press=press)
    # _augment's postures are not returned: recover each frame's by its point (the point lies
    # on a sample at that posture); redo the draw of its postures with its seed
    q = augment_postures(robot, frames, opts, augment_rng(opts))
    return normalise(bundle, x), p, q


def train_cells(
    data: TrainingSet,
    sample_cell: NDArray[np.int64],
    *,
    hidden: Sequence[int] = (128, 128),
    epochs: int = 30,
    batch: int = 256,
    lr: float = 1e-3,
    weight_decay: float = 1e-4,
    seed: int = 0,
    threads: int | None = 1,
) -> CellModel:
    """Train the cell MLP (Adam, cross-entropy, seeded, CPU) on `data`; temperature 1."""
    import torch

    k = int(sample_cell.max()) + 1
    if data.y.size == 0 or int(data.y.max()) > k:
        raise ConfigError(f"training classes must lie in 0..{k} and not be empty", field="cells")
    prev = torch.get_num_threads()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        if threads:
            torch.set_num_threads(threads)
        try:
            dims = [data.x_n.shape[1], *hidden, k + 1]
            mods: list[torch.nn.Module] = []
            for i in range(len(dims) - 1):
                mods.append(torch.nn.Linear(dims[i], dims[i + 1]))
                if i < len(dims) - 2:
                    mods.append(torch.nn.ReLU())
            net = torch.nn.Sequential(*mods)
            opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=weight_decay)
            x = torch.from_numpy(data.x_n.astype(np.float32))
            y = torch.from_numpy(data.y.astype(np.int64))
            gen = torch.Generator().manual_seed(seed)
            for _ in range(epochs):
                perm = torch.randperm(x.shape[0], generator=gen)
                for s in range(0, x.shape[0], batch):
                    idx = perm[s : s + batch]
                    opt.zero_grad()
                    loss: Any = torch.nn.functional.cross_entropy(net(x[idx]), y[idx])
                    loss.backward()
                    opt.step()
        finally:
            torch.set_num_threads(prev)
    lin = [m for m in net if isinstance(m, torch.nn.Linear)]
    layers = tuple(
        (m.weight.detach().numpy().astype(np.float32), m.bias.detach().numpy().astype(np.float32))
        for m in lin
    )
    return CellModel(layers, np.asarray(sample_cell, dtype=np.int64), 1.0)


def cell_log_loss(probs: FloatArray, y: NDArray[np.int64]) -> float:
    """Mean -log p(true class) of (N, C) probabilities, p clipped at 1e-6."""
    p = probs[np.arange(y.size), y]
    return float(-np.mean(np.log(np.maximum(p, 1e-6))))


def fit_temperature(
    model: CellModel,
    x_n: FloatArray,
    y: NDArray[np.int64],
    *,
    temperatures: Sequence[float] = TEMPERATURES,
) -> tuple[CellModel, dict[str, Any]]:
    """The temperature of least log loss of the true class on held-out frames x_n (N, d),
    y (N,); returns the model with it and the fit's report (frames, loss per temperature)."""
    if y.size == 0:
        raise ConfigError("no held-out frames to fit the cells' temperature on", field="cells")
    z = model.logits(x_n)
    losses = {float(t): cell_log_loss(softmax(z / t), y) for t in temperatures}
    best = min(losses, key=lambda t: losses[t])
    rep = {
        "frames": int(y.size),
        "temperature": best,
        "log_loss": round(losses[best], 4),
        "log_loss_t1": round(cell_log_loss(softmax(z), y), 4),
        "top1": round(float(np.mean(np.argmax(z, axis=1) == y)), 4),
    }
    return replace(model, temperature=best, report={**(model.report or {}), **rep}), rep
