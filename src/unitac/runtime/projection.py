"""Surface points and the posture cache: what the live estimator needs of the robot model.

The estimate is placed on the robot by its nearest point among a fixed table of surface points
(link, p_link, region). Those points move with q, so their base-frame positions, the marker
positions of a classification head and the gravity torques g(q) with their Jacobian are kept in
a *posture cache*: recomputed (forward kinematics, one call per frame at most) only when some
joint moved more than ``tol`` [rad] since the last refresh. A robot held still by its controller
refreshes once; one that moves refreshes on most frames (tens of us each).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..errors import BundleError
from ..robots.markers import MarkerSet
from ..robots.model import RobotModel
from ..types import FloatArray, SurfacePoint
from ._fastmlp import KernelBuffers


@dataclass(frozen=True)
class SurfaceTable:
    """Surface points: link_index (m,) into `links`, p_link (m, 3) [m] in the link frame,
    region_index (m,) into `regions`."""

    links: tuple[str, ...]
    link_index: NDArray[np.int64]
    p_link: FloatArray
    regions: tuple[str, ...]
    region_index: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.link_index.shape[0])

    @staticmethod
    def from_points(points: Sequence[SurfacePoint]) -> SurfaceTable:
        if not points:
            raise BundleError("a surface table needs at least one point")
        links = tuple(sorted({p.link for p in points}))
        regions = tuple(sorted({p.region for p in points}))
        return SurfaceTable(
            links,
            np.array([links.index(p.link) for p in points], dtype=np.int64),
            np.array([p.p_link for p in points], dtype=np.float64).reshape(-1, 3),
            regions,
            np.array([regions.index(p.region) for p in points], dtype=np.int64),
        )

    @staticmethod
    def from_arrays(
        robot: RobotModel,
        links: Sequence[str],
        link_index: NDArray[np.int64],
        p_link: FloatArray,
        n_link: FloatArray,
    ) -> SurfaceTable:
        """Points as a bundle stores them; regions from the robot's `region_of`."""
        pts = [
            SurfacePoint(links[int(li)], p, nv, robot.region_of(links[int(li)], p, nv))
            for li, p, nv in zip(link_index, p_link, n_link, strict=True)
        ]
        return SurfaceTable.from_points(pts)

    def concat(self, other: SurfaceTable) -> SurfaceTable:
        pts = self.points() + other.points()
        return SurfaceTable.from_points(pts)

    def points(self) -> list[SurfacePoint]:
        z = np.zeros(3)
        return [
            SurfacePoint(self.links[int(li)], p.copy(), z, self.regions[int(ri)])
            for li, p, ri in zip(self.link_index, self.p_link, self.region_index, strict=True)
        ]


def marker_table(markers: MarkerSet) -> SurfaceTable:
    return SurfaceTable.from_points([mk.point for mk in markers])


class PostureCache:
    """Fills the kernel's posture-dependent buffers at a posture q.

    surface: the table to project onto (or None); class_points: marker points (link, p_link) of a
    classification head's classes 1..C-1 placed by FK (or None: `class_table` (C-1, 3) is
    static); gravity: also compute g(q) and dg/dq (central differences, step 1e-6 rad).
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        surface: SurfaceTable | None,
        class_points: Sequence[tuple[str, FloatArray]] | None = None,
        class_table: FloatArray | None = None,
        gravity: bool = False,
    ) -> None:
        self.robot = robot
        self.surface = surface
        self.gravity = gravity
        self._data = mujoco.MjData(robot.model)
        links: list[str] = list(surface.links) if surface is not None else []
        self._class_links: NDArray[np.int64] | None = None
        self._class_p: FloatArray | None = None
        if class_points is not None:
            for link, _ in class_points:
                if link not in links:
                    links.append(link)
            self._class_links = np.array(
                [links.index(lk) for lk, _ in class_points], dtype=np.int64
            )
            self._class_p = np.array([p for _, p in class_points], dtype=np.float64).reshape(-1, 3)
        self._class_table = (
            None if class_table is None else np.asarray(class_table, dtype=np.float64)
        )
        self._links = tuple(links)
        for lk in links:
            robot.body_id(lk)  # an unknown link fails here, not on the first frame
        if surface is not None:
            self._surf_links = np.array(
                [links.index(surface.links[int(i)]) for i in surface.link_index]
            )
        self.refreshes = 0

    def link_poses(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Rotations (L, 3, 3) and origins (L, 3) [m] of the cached links in the base frame."""
        rot, org = self.robot.link_poses(self._links, q, data=self._data)
        return rot[0], org[0]

    def refresh(self, q: FloatArray, buf: KernelBuffers) -> None:
        """Recompute every posture-dependent buffer of `buf` at q (n,) [rad]."""
        q = np.asarray(q, dtype=np.float64)
        if self._links:
            rot, org = self.link_poses(q)
            if self.surface is not None:
                li = self._surf_links
                buf.set_cloud(np.einsum("mij,mj->mi", rot[li], self.surface.p_link) + org[li])
            if self._class_links is not None and self._class_p is not None:
                li = self._class_links
                buf.markers[: len(li)] = np.einsum("mij,mj->mi", rot[li], self._class_p) + org[li]
        if self._class_table is not None:
            buf.markers[: self._class_table.shape[0]] = self._class_table
        if self.gravity:
            # g at q, then at q +- h e_k for every joint k, in one batch
            h = 1e-6
            step = h * np.eye(q.shape[0])
            g = self.robot.gravity_batch(np.vstack([q, q + step, q - step]), data=self._data)
            n = q.shape[0]
            buf.g0[:] = g[0]
            buf.gjac[:, :] = (g[1 : 1 + n] - g[1 + n :]).T / (2 * h)
        buf.qcache[:] = q
        self.refreshes += 1
