"""Triangle meshes of a robot's geoms and the poses of its links, for drawing.

Every geom is sent to the browser once as a triangle mesh in its own frame (primitives are
tessellated here, so the axis conventions are MuJoCo's and nothing depends on how the browser
builds cylinders). After that only link poses change. Poses are in the robot base frame
(FR3 base link; Spot body frame), which is also the viewer's world frame.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..robots.model import RobotModel
from ..types import FloatArray

IntArray = NDArray[np.int64]

_G = mujoco.mjtGeom
_PLANE, _SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX, _MESH = (
    int(_G.mjGEOM_PLANE),
    int(_G.mjGEOM_SPHERE),
    int(_G.mjGEOM_CAPSULE),
    int(_G.mjGEOM_ELLIPSOID),
    int(_G.mjGEOM_CYLINDER),
    int(_G.mjGEOM_BOX),
    int(_G.mjGEOM_MESH),
)
_KIND = {
    _SPHERE: "sphere",
    _CAPSULE: "capsule",
    _ELLIPSOID: "ellipsoid",
    _CYLINDER: "cylinder",
    _BOX: "box",
    _MESH: "mesh",
}

#: which geoms to draw: "auto" = visual geoms where a link has them, else its collision geoms
GEOM_SELECTIONS = ("auto", "visual", "collision")


@dataclass(frozen=True)
class GeomShape:
    """One drawable geom: a triangle mesh fixed in a link.

    vertices: (V, 3) in the geom frame [m]; faces: (F, 3) vertex indices, counter-clockwise seen
    from outside; wxyz/position: geom frame in the link frame (unit quaternion w, x, y, z; [m]);
    rgb: colour, 0..255; flat: draw with flat shading (boxes, meshes with sharp edges).
    """

    geom_id: int
    link: str
    kind: str
    vertices: FloatArray
    faces: IntArray
    wxyz: FloatArray
    position: FloatArray
    rgb: tuple[int, int, int]
    opacity: float
    flat: bool


# -- tessellation ------------------------------------------------------------------------------
def box_mesh(half: Sequence[float]) -> tuple[FloatArray, IntArray]:
    """Box with half-extents (3,) [m], centred at the origin: 24 vertices, 12 triangles."""
    h = np.asarray(half, dtype=np.float64)
    verts: list[FloatArray] = []
    faces: list[list[int]] = []
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for sign in (1.0, -1.0):
            base = len(verts)
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis] = sign * h[axis]
                p[u] = a * h[u]
                p[v] = b * h[v]
                verts.append(p)
            # (u, v, axis) is right-handed, so u→v is counter-clockwise seen from +axis
            quad = [[0, 1, 2], [0, 2, 3]] if sign > 0 else [[0, 2, 1], [0, 3, 2]]
            faces.extend([[base + i for i in tri] for tri in quad])
    return np.array(verts), np.array(faces, dtype=np.int64)


def _ring_faces(a0: int, b0: int, seg: int) -> list[list[int]]:
    """Triangles joining ring a (lower z) to ring b (upper z), both counter-clockwise about z."""
    out: list[list[int]] = []
    for i in range(seg):
        j = (i + 1) % seg
        out.append([a0 + i, a0 + j, b0 + j])
        out.append([a0 + i, b0 + j, b0 + i])
    return out


def sphere_mesh(
    radius: float, *, segments: int = 24, rings: int = 12
) -> tuple[FloatArray, IntArray]:
    """UV sphere of `radius` [m] about the origin."""
    return capsule_mesh(radius, 0.0, segments=segments, rings=rings)


def capsule_mesh(
    radius: float, half_length: float, *, segments: int = 24, rings: int = 12
) -> tuple[FloatArray, IntArray]:
    """Capsule along z: a cylinder of `half_length` [m] either side of the origin with
    hemispherical ends of `radius` [m] (MuJoCo's capsule). rings: latitude steps per hemisphere
    pair (even)."""
    if radius <= 0 or half_length < 0:
        raise ConfigError(
            f"capsule needs radius > 0 and half_length >= 0, got {radius}, {half_length}"
        )
    half_rings = max(rings // 2, 2)
    th = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    verts: list[FloatArray] = [np.array([0.0, 0.0, -half_length - radius])]
    ring_starts: list[int] = []
    # latitudes from the south pole to the north pole; the equator is doubled when half_length > 0
    lats = [
        (-np.pi / 2 + np.pi / 2 * k / half_rings, -half_length) for k in range(1, half_rings + 1)
    ]
    lats += [
        (np.pi / 2 * k / half_rings, half_length)
        for k in range(0 if half_length > 0 else 1, half_rings)
    ]
    for phi, zc in lats:
        ring_starts.append(len(verts))
        for t in th:
            verts.append(
                np.array(
                    [
                        radius * np.cos(phi) * np.cos(t),
                        radius * np.cos(phi) * np.sin(t),
                        zc + radius * np.sin(phi),
                    ]
                )
            )
    verts.append(np.array([0.0, 0.0, half_length + radius]))
    top = len(verts) - 1
    faces: list[list[int]] = []
    first = ring_starts[0]
    for i in range(segments):
        faces.append([0, first + (i + 1) % segments, first + i])
    for a, b in itertools.pairwise(ring_starts):
        faces.extend(_ring_faces(a, b, segments))
    last = ring_starts[-1]
    for i in range(segments):
        faces.append([last + i, last + (i + 1) % segments, top])
    return np.array(verts), np.array(faces, dtype=np.int64)


def cylinder_mesh(
    radius: float, half_height: float, *, segments: int = 32
) -> tuple[FloatArray, IntArray]:
    """Closed cylinder along z from -half_height to +half_height [m]; caps have their own
    vertices so flat caps and a smooth side shade correctly."""
    th = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([radius * np.cos(th), radius * np.sin(th)], axis=1)
    verts: list[FloatArray] = []
    faces: list[list[int]] = []
    # side
    lo = len(verts)
    verts.extend(np.array([x, y, -half_height]) for x, y in ring)
    hi = len(verts)
    verts.extend(np.array([x, y, half_height]) for x, y in ring)
    faces.extend(_ring_faces(lo, hi, segments))
    # caps
    for sign in (-1.0, 1.0):
        c = len(verts)
        verts.append(np.array([0.0, 0.0, sign * half_height]))
        r0 = len(verts)
        verts.extend(np.array([x, y, sign * half_height]) for x, y in ring)
        for i in range(segments):
            j = (i + 1) % segments
            faces.append([c, r0 + i, r0 + j] if sign > 0 else [c, r0 + j, r0 + i])
    return np.array(verts), np.array(faces, dtype=np.int64)


def geom_mesh(m: mujoco.MjModel, g: int) -> tuple[FloatArray, IntArray, bool] | None:
    """Triangle mesh of geom g in its own frame and whether to flat-shade it; None when the
    geom type is not drawn (planes, height fields, SDFs)."""
    t, s = int(m.geom_type[g]), m.geom_size[g].astype(np.float64)
    if t == _SPHERE:
        return (*sphere_mesh(float(s[0])), False)
    if t == _CAPSULE:
        return (*capsule_mesh(float(s[0]), float(s[1])), False)
    if t == _ELLIPSOID:
        v, f = sphere_mesh(1.0)
        return v * s[:3], f, False
    if t == _CYLINDER:
        return (*cylinder_mesh(float(s[0]), float(s[1])), False)
    if t == _BOX:
        return (*box_mesh(s[:3]), True)
    if t == _MESH:
        mid = int(m.geom_dataid[g])
        va, vn = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
        fa, fn = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
        verts = m.mesh_vert[va : va + vn].astype(np.float64)
        faces = m.mesh_face[fa : fa + fn].astype(np.int64)
        return verts, faces, True
    return None


# -- which geoms, what colour ------------------------------------------------------------------
def _name(m: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    return (
        mujoco.mj_id2name(m, obj, i) or f"{'body' if obj == mujoco.mjtObj.mjOBJ_BODY else 'obj'}{i}"
    )


def _rgba(m: mujoco.MjModel, g: int) -> FloatArray:
    rgba: FloatArray = m.geom_rgba[g].astype(np.float64)
    mat = int(m.geom_matid[g])
    # MuJoCo draws the material colour unless the geom sets its own (default 0.5 grey)
    if mat >= 0 and np.allclose(rgba, (0.5, 0.5, 0.5, 1.0)):
        rgba = m.mat_rgba[mat].astype(np.float64)
    return rgba


def robot_shapes(
    robot: RobotModel,
    *,
    geoms: str = "auto",
    color: tuple[int, int, int] | None = None,
) -> list[GeomShape]:
    """The geoms to draw for a robot, as meshes fixed in their links.

    geoms: "auto" (per link: its visual geoms, contype = conaffinity = 0, if it has any, else its
    collision geoms), "visual" or "collision". Only MuJoCo's default visible groups 0-2 and
    geoms that are not fully transparent are drawn; geoms of the world body are not.
    color: one RGB colour (0..255) for every geom instead of the model's colours.
    """
    if geoms not in GEOM_SELECTIONS:
        raise ConfigError(
            f"geoms={geoms!r} is not valid; choose one of {', '.join(GEOM_SELECTIONS)}"
        )
    m = robot.model
    candidates: dict[int, list[int]] = {}
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if (
            b == 0
            or int(m.geom_group[g]) > 2
            or _rgba(m, g)[3] <= 0.0
            or int(m.geom_type[g]) not in _KIND
        ):
            continue
        candidates.setdefault(b, []).append(g)
    shapes: list[GeomShape] = []
    for b, gs in candidates.items():
        visual = [g for g in gs if m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0]
        collision = [g for g in gs if g not in visual]
        chosen = {"visual": visual, "collision": collision}.get(geoms, visual or collision)
        for g in chosen:
            mesh = geom_mesh(m, g)
            if mesh is None:
                continue
            verts, faces, flat = mesh
            rgba = _rgba(m, g)
            rgb = color if color is not None else tuple(round(255 * float(c)) for c in rgba[:3])
            shapes.append(
                GeomShape(
                    geom_id=g,
                    link=_name(m, mujoco.mjtObj.mjOBJ_BODY, b),
                    kind=_KIND[int(m.geom_type[g])],
                    vertices=verts,
                    faces=faces,
                    wxyz=m.geom_quat[g].astype(np.float64).copy(),
                    position=m.geom_pos[g].astype(np.float64).copy(),
                    rgb=(int(rgb[0]), int(rgb[1]), int(rgb[2])),
                    opacity=float(rgba[3]),
                    flat=flat,
                )
            )
    return shapes


# -- link poses --------------------------------------------------------------------------------
class LinkPoses:
    """Poses of chosen links in the robot base frame for a joint configuration.

    Owns its own ``MjData`` (so it can run on the viewer's thread without touching the model's
    scratch data). `poses(q)` returns (wxyz (L, 4), position (L, 3) [m]) in the order of `links`.
    """

    def __init__(self, robot: RobotModel, links: Sequence[str]) -> None:
        self.robot = robot
        self.links = tuple(links)
        for name in self.links:
            robot.body_id(name)  # an unknown link fails here
        self._data = mujoco.MjData(robot.model)
        self._wxyz = np.zeros((len(self.links), 4))

    def poses(self, q: Sequence[float] | FloatArray) -> tuple[FloatArray, FloatArray]:
        rot, pos = self.robot.link_poses(self.links, q, data=self._data)
        for k in range(len(self.links)):
            mujoco.mju_mat2Quat(self._wxyz[k], rot[0, k].reshape(9))
        return self._wxyz.copy(), pos[0].copy()


def quat_to_mat(wxyz: FloatArray) -> FloatArray:
    """Rotation matrix (3, 3) of a unit quaternion (w, x, y, z)."""
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, np.asarray(wxyz, dtype=np.float64))
    return r.reshape(3, 3)


def bounds(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Axis-aligned bounds (lo (3,), hi (3,)) of points (N, 3)."""
    return points.min(axis=0), points.max(axis=0)


def force_arrow(
    p_contact: FloatArray, force: FloatArray, *, m_per_n: float, min_n: float = 0.5
) -> FloatArray | None:
    """The arrow drawn for a force on the robot at a contact: (2, 3) [m] tail and tip in the
    base frame, the tip at the contact and the arrow along the force (it pushes the robot
    there), |force| * m_per_n long; None for forces under `min_n` [N] or not finite."""
    f = np.asarray(force, dtype=np.float64).reshape(3)
    mag = float(np.linalg.norm(f))
    if not np.isfinite(mag) or mag < min_n:
        return None
    tip = np.asarray(p_contact, dtype=np.float64).reshape(3)
    out: FloatArray = np.stack([tip - f * m_per_n, tip])
    return out
