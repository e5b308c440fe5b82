"""Input features, described declaratively so that any runtime can recompute them per frame.

A bundle's ``config.json`` lists its features in order, e.g.
``[{"kind": "tau_minus_tare"}, {"kind": "q"}]``; the network input is their concatenation.
Every kind is computable from one frame's (q, tau) plus a small per-stream state:

- ``q``: joint positions, (n,) [rad].
- ``tau``: measured joint torques, (n,) [Nm].
- ``tau_minus_gravity``: τ − g(q), the external torque by the robot model, (n,) [Nm]; needs the
  robot model (``RobotModel.gravity_torques``, base held fixed).
- ``tau_minus_tare``: τ − τ_rest, (n,) [Nm]; needs the stream's tare τ_rest, (n,) [Nm]: the
  mean torque captured at rest, without contact, in the current posture.
- ``tau_minus_tare_norm``: ‖τ − τ_rest‖ as one column, (1,) [Nm].
- ``tau_minus_tare_unit``: (τ − τ_rest) / max(‖τ − τ_rest‖, 0.01 Nm), (n,): the direction of
  the external torque, free of the touch's force magnitude.
- ``leg_wrench``: floating bases: the touch wrench [f (3) N, m (3) Nm] on the body carried by
  the legs, L (τ − τ_rest) + B (q − q_rest) with the maps of `unitac.models.leg_wrench.
  wrench_map` at the tare's posture q_rest, (6,); needs the robot model and q_rest.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..robots.model import RobotModel
from ..types import FloatArray

FEATURE_KINDS: tuple[str, ...] = (
    "q",
    "tau",
    "tau_minus_gravity",
    "tau_minus_tare",
    "tau_minus_tare_norm",
    "tau_minus_tare_unit",
    "leg_wrench",
)
#: columns of the leg-wrench feature: force (3) [N], moment about the base origin (3) [Nm]
LEG_WRENCH_DIM = 6


def parse_features(specs: Sequence[Any], *, source: str = "features") -> list[dict[str, str]]:
    """Validate a feature list from a config; returns plain dicts ``{"kind": ...}``."""
    if not isinstance(specs, (list, tuple)) or not specs:
        raise ConfigError(
            f"must be a non-empty list of {{'kind': ...}}; kinds: {list(FEATURE_KINDS)}",
            field=source,
        )
    out: list[dict[str, str]] = []
    for k, spec in enumerate(specs):
        kind = spec.get("kind") if isinstance(spec, dict) else spec
        if kind not in FEATURE_KINDS:
            raise ConfigError(
                f"unknown feature kind {kind!r}; valid kinds: {list(FEATURE_KINDS)}",
                field=f"{source}[{k}]",
            )
        out.append({"kind": str(kind)})
    return out


def needs_tare(specs: Sequence[dict[str, str]]) -> bool:
    return any(s["kind"].startswith("tau_minus_tare") for s in specs)


def needs_robot(specs: Sequence[dict[str, str]]) -> bool:
    return any(s["kind"] in ("tau_minus_gravity", "leg_wrench") for s in specs)


def needs_legs(specs: Sequence[dict[str, str]]) -> bool:
    return any(s["kind"] == "leg_wrench" for s in specs)


def leg_wrench_batch(
    robot: RobotModel, q: FloatArray, tau: FloatArray, tare: FloatArray, q_rest: FloatArray
) -> FloatArray:
    """The ``leg_wrench`` feature of N frames, (N, 6): q, tau, tare, q_rest (N, n) (tare and
    q_rest may be (n,)); the maps are computed once per distinct rest posture."""
    from .leg_wrench import find_feet, wrench_map

    q = np.atleast_2d(q)
    ext = np.atleast_2d(tau) - tare
    qr = np.broadcast_to(np.asarray(q_rest, dtype=np.float64), q.shape)
    feet = find_feet(robot)
    out = np.empty((q.shape[0], LEG_WRENCH_DIM))
    keys, inv = np.unique(qr, axis=0, return_inverse=True)
    for k, q_ref in enumerate(keys):
        sel = inv.reshape(-1) == k
        lmap, bmap = wrench_map(robot, feet, q_ref)
        out[sel] = ext[sel] @ lmap.T + (q[sel] - q_ref) @ bmap.T
    return out


def gravity_batch(robot: RobotModel, q: FloatArray) -> FloatArray:
    """g(q) for every row of q (N, n) [rad] -> (N, n) [Nm] (`RobotModel.gravity_batch`)."""
    return robot.gravity_batch(q)


def feature_dim(specs: Sequence[dict[str, str]], n_joints: int) -> int:
    dims = {"tau_minus_tare_norm": 1, "leg_wrench": LEG_WRENCH_DIM}
    return sum(dims.get(s["kind"], n_joints) for s in specs)


def compute_features(
    specs: Sequence[dict[str, str]],
    q: FloatArray,
    tau: FloatArray,
    *,
    tare: FloatArray | None = None,
    robot: RobotModel | None = None,
    gravity: FloatArray | None = None,
    leg_wrench: FloatArray | None = None,
) -> FloatArray:
    """The network input for N frames, (N, d).

    q, tau: (N, n) [rad], [Nm]; tare: (N, n) or (n,) rest torques [Nm] (needed by the
    ``tau_minus_tare*`` kinds); robot: for ``tau_minus_gravity`` (or pass `gravity` (N, n));
    leg_wrench: (N, 6) the ``leg_wrench`` columns (`leg_wrench_batch`).
    """
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    tau = np.atleast_2d(np.asarray(tau, dtype=np.float64))
    if q.shape != tau.shape:
        raise ConfigError(
            f"q {q.shape} and tau {tau.shape} must have the same shape (N, n)", field="tau"
        )
    cols: list[FloatArray] = []
    ext: FloatArray | None = None
    for spec in specs:
        kind = spec["kind"]
        if kind == "q":
            cols.append(q)
        elif kind == "tau":
            cols.append(tau)
        elif kind == "tau_minus_gravity":
            if gravity is None:
                if robot is None:
                    raise ConfigError(
                        "feature 'tau_minus_gravity' needs the robot model", field="features"
                    )
                gravity = gravity_batch(robot, q)
            cols.append(tau - gravity)
        elif kind == "leg_wrench":
            if leg_wrench is None:
                raise ConfigError(
                    "feature 'leg_wrench' needs the leg wrench (N, 6): see leg_wrench_batch",
                    field="features",
                )
            cols.append(np.asarray(leg_wrench, dtype=np.float64).reshape(q.shape[0], -1))
        elif kind in ("tau_minus_tare", "tau_minus_tare_norm", "tau_minus_tare_unit"):
            if tare is None:
                raise ConfigError(
                    f"feature {kind!r} needs a tare: the rest torques of the posture, (n,) [Nm]",
                    field="tare",
                )
            tare_a = np.asarray(tare, dtype=np.float64)
            if tare_a.shape not in (tau.shape, tau.shape[1:], (1, tau.shape[1])):
                raise ConfigError(
                    f"tare has shape {tare_a.shape}, expected {tau.shape[1:]} or {tau.shape}",
                    field="tare",
                )
            ext = tau - tare_a
            if kind == "tau_minus_tare":
                cols.append(ext)
            elif kind == "tau_minus_tare_unit":
                cols.append(ext / np.maximum(np.linalg.norm(ext, axis=1, keepdims=True), 0.01))
            else:
                cols.append(np.linalg.norm(ext, axis=1, keepdims=True))
        else:  # parse_features keeps this unreachable
            raise ConfigError(
                f"unknown feature kind {kind!r}; valid kinds: {list(FEATURE_KINDS)}",
                field="features",
            )
    return np.concatenate(cols, axis=1)
