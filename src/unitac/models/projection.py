"""Projecting an estimated contact point onto the robot's surface at the frame's posture.

The surface is a fixed set of sampled points (link, p_link); at joint positions q they are
placed in the base frame by forward kinematics and the estimate snaps to the nearest one.
The runtime needs the robot model (FK of the sampled links) and the points, which a bundle
stores (``surface.link_index``, ``surface.p_link``).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..robots.model import RobotModel
from ..types import FloatArray
from .model_based import CandidateSet


def link_poses(
    robot: RobotModel, links: tuple[str, ...], q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Rotations (N, L, 3, 3) and origins (N, L, 3) of `links` in the base frame for q (N, n)
    (`RobotModel.link_poses`, on scratch data of its own so that it may run beside others)."""
    return robot.link_poses(links, np.atleast_2d(q), data=mujoco.MjData(robot.model))


class SurfaceProjector:
    """Snap points to the nearest sampled surface point at each frame's posture."""

    def __init__(self, robot: RobotModel, surface: CandidateSet) -> None:
        self.robot = robot
        self.surface = surface

    def surface_points(self, q: FloatArray) -> FloatArray:
        """All surface points in the base frame for every row of q: (N, M, 3) [m]."""
        rot, org = link_poses(self.robot, self.surface.links, q)
        li = self.surface.link_index
        out: FloatArray = np.einsum("bmij,mj->bmi", rot[:, li], self.surface.p_link) + org[:, li]
        return out

    def project(
        self, q: FloatArray, p_base: FloatArray, *, chunk: int = 512
    ) -> tuple[FloatArray, NDArray[np.int64]]:
        """Nearest surface point (N, 3) [m] and its index (N,) for estimates p_base (N, 3)."""
        q = np.atleast_2d(q)
        p_base = np.atleast_2d(p_base)
        out = np.empty_like(p_base)
        idx = np.empty(p_base.shape[0], dtype=np.int64)
        for s in range(0, q.shape[0], chunk):
            pts = self.surface_points(q[s : s + chunk])
            d2 = np.sum((pts - p_base[s : s + chunk, None, :]) ** 2, axis=2)
            k = np.argmin(d2, axis=1)
            out[s : s + chunk] = pts[np.arange(pts.shape[0]), k]
            idx[s : s + chunk] = k
        return out, idx
