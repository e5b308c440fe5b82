"""Planted-contact frames from the static model, for tests and benchmarks (not the simulator).

τ = g(q) − J_p(q)ᵀ f + offset_instance + noise: each configuration is a random posture near
home; per configuration one no-contact episode, then one episode per marker (and optionally
per extra surface point) with a force f in the friction cone of the inward normal, magnitude
uniform in `force_n`. Only meaningful for fixed-base arms (the legs of a floating-base robot
carry the load through ground contact, which this model does not have).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..robots.model import RobotModel
from ..types import FloatArray, SurfacePoint
from .frames import LabeledFrames


def synthetic_frames(
    robot: RobotModel,
    markers: Sequence[SurfacePoint],
    *,
    n_configurations: int,
    frames_per_episode: int,
    seed: int,
    spread_rad: float = 0.4,
    force_n: tuple[float, float] = (5.0, 20.0),
    noise_nm: float = 0.02,
    instance: int = 0,
    instance_offset_nm: float = 0.0,
    points: Sequence[SurfacePoint] = (),
    rate_hz: float = 30.0,
) -> LabeledFrames:
    """Frames of `n_configurations` postures; marker ids are the indices into `markers`; each
    episode's times run from 0 at `rate_hz`; f_base holds the planted forces [N]."""
    rng = np.random.default_rng(seed)
    n = robot.n
    lim = robot.joint_limits
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
    offset = rng.normal(0.0, instance_offset_nm, size=n) if instance_offset_nm > 0 else np.zeros(n)
    cols: dict[str, list[object]] = {
        k: []
        for k in ("q", "tau", "contact", "p", "f", "marker", "conf", "ep", "kind", "link", "region")
    }
    episode = 0
    targets: list[tuple[str, int, SurfacePoint | None]] = [("no_contact", -1, None)]
    targets += [("marker", i, p) for i, p in enumerate(markers)]
    targets += [("point", -1, p) for p in points]
    for c in range(n_configurations):
        q0 = np.clip(robot.home + rng.uniform(-spread_rad, spread_rad, size=n), lo, hi)
        g = robot.gravity_torques(q0)
        for kind, mid, sp in targets:
            t = frames_per_episode
            q, tau, p, fb = _episode(
                robot, rng, q0, g + offset, sp, t, noise_nm=noise_nm, force_n=force_n
            )
            cols["q"].append(q)
            cols["tau"].append(tau)
            cols["contact"].append(np.full(t, sp is not None))
            cols["p"].append(p)
            cols["f"].append(fb)
            cols["marker"].append(np.full(t, mid, dtype=np.int64))
            cols["conf"].append(np.full(t, c, dtype=np.int64))
            cols["ep"].append(np.full(t, episode, dtype=np.int64))
            cols["kind"].append(np.full(t, kind))
            cols["link"].append(np.full(t, sp.link if sp is not None else "", dtype=object))
            cols["region"].append(np.full(t, sp.region if sp is not None else "", dtype=object))
            episode += 1
    return _frames_of(cols, instance=instance, rate_hz=rate_hz)


def _episode(
    robot: RobotModel,
    rng: np.random.Generator,
    q0: FloatArray,
    tau0: FloatArray,
    sp: SurfacePoint | None,
    t: int,
    *,
    noise_nm: float,
    force_n: tuple[float, float],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """One episode of `t` frames at posture `q0` (n,): q, τ = `tau0` + noise − J_pᵀ f (t, n),
    the contact point p (t, 3) [m, base] and force f (t, 3) [N] (NaN without contact `sp`)."""
    n = robot.n
    q = np.tile(q0, (t, 1))
    tau = np.tile(tau0, (t, 1)) + rng.normal(0.0, noise_nm, size=(t, n))
    p = np.full((t, 3), np.nan)
    fb = np.full((t, 3), np.nan)
    if sp is not None:
        jac = robot.point_jacobian(sp.link, sp.p_link, q0)
        p_b = robot.point_base(sp.link, sp.p_link, q0)
        n_b = robot.normal_base(sp.link, sp.normal_link, q0)
        for i in range(t):
            f = _cone_force(rng, -n_b, force_n)
            tau[i] -= jac.T @ f
            fb[i] = f
        p[:] = p_b
    return q, tau, p, fb


def _frames_of(cols: dict[str, list[object]], *, instance: int, rate_hz: float) -> LabeledFrames:
    """The episodes' columns (lists of per-episode arrays) concatenated into frames."""

    def cat(k: str) -> NDArray[Any]:
        return np.concatenate(cols[k])  # type: ignore[arg-type]

    n_frames = cat("q").shape[0]
    return LabeledFrames(
        q=cat("q"),
        tau=cat("tau"),
        contact=cat("contact").astype(bool),
        p_base=cat("p"),
        marker=cat("marker"),
        configuration=cat("conf"),
        episode=cat("ep"),
        instance=np.full(n_frames, instance, dtype=np.int64),
        kind=cat("kind").astype(str),
        t=np.concatenate(
            [np.arange(len(e), dtype=np.float64) / rate_hz for e in cols["ep"]]  # type: ignore[arg-type]
        ),
        link=cat("link").astype(str),
        region=cat("region").astype(str),
        f_base=cat("f"),
    )


def _cone_force(
    rng: np.random.Generator, inward: FloatArray, force_n: tuple[float, float], mu: float = 0.3
) -> FloatArray:
    d = inward + 0.5 * mu * rng.uniform(-1, 1, size=3)
    d /= np.linalg.norm(d)
    return float(rng.uniform(*force_n)) * d
