"""Marker layouts: where the toucher presses during data collection.

``paper_layout`` reproduces the paper's marker counts:

- Spot with arm: 104 markers: 26 ``left``, 26 ``right``, 26 ``top``, 12 ``rear`` (the paper's
  "back"), 10 ``front``, 4 ``arm``; none on the legs, gripper or belly.
- FR3: 10 markers over all arm links ``fr3_link1..fr3_link7`` and ``fr3_hand``: one per link, the
  two left over on the links with the largest touchable area.

Within a region the markers are spread evenly: many candidate surface points are drawn
(area-uniform, seeded), candidates a finger could not reach in the home posture are removed
(the robot lies within 5 cm along the outward normal: a ray test, which sees meshes, and
probes inside primitives; e.g. the top of Spot's body under the stowed arm), and k-means
(Lloyd) centroids over the candidates, snapped to the nearest candidate, are the markers.
Layouts are deterministic for a given seed.

``random_layout`` gives n area-uniform random points on chosen links / regions.

``unitac_layout`` is our own protocol's: the paper layout (same ids, same points) plus markers
where the region map acts but the paper marks little or nothing: on Spot 8 more on the arm
(``arm``: the paper has 4) and 8 on the gripper (``gripper``: the paper has none), ids 104-119;
on FR3 it is the paper layout (the paper's 10 markers cover every link the region map uses).
"""

from __future__ import annotations

import shlex
from collections.abc import Sequence

import mujoco
import numpy as np

from ..errors import ConfigError, UniTacError
from ..types import FloatArray, SurfacePoint
from .markers import MarkerSet
from .model import RobotModel

#: the paper's Spot marker counts per region, in marker-id order
SPOT_PAPER_COUNTS: dict[str, int] = {
    "left": 26,
    "right": 26,
    "top": 26,
    "rear": 12,
    "front": 10,
    "arm": 4,
}
#: the paper's FR3 marker count and the links it covers
FR3_PAPER_COUNT = 10
FR3_PAPER_LINKS = (*(f"fr3_link{i}" for i in range(1, 8)), "fr3_hand")
#: clearance a fingertip needs along the outward normal [m]
REACH_CLEARANCE = 0.05
LAYOUTS = ("paper", "random", "unitac")
#: markers our protocol adds to the paper layout on Spot, per region
SPOT_UNITAC_EXTRA: dict[str, int] = {"arm": 8, "gripper": 8}


def paper_layout(robot: RobotModel, *, seed: int = 0, candidates: int = 6000) -> MarkerSet:
    """The paper's marker layout for Spot with arm (104) or FR3 (10); see the module docstring.

    Works for the built-ins and for the official descriptions they are recognised from.
    candidates: surface points drawn per link group to choose from.
    """
    rng = np.random.default_rng(seed)
    if set(SPOT_PAPER_COUNTS) <= set(robot.regions) and "body" in robot.links:
        body = _candidates(robot, ["body"], candidates, rng)
        arm_links = [lk for lk in robot.links if robot.region_of(lk, _Z, _Z) == "arm"]
        arm = _candidates(robot, arm_links, candidates // 2, rng)
        points: list[SurfacePoint] = []
        for region, k in SPOT_PAPER_COUNTS.items():
            pool = [sp for sp in (arm if region == "arm" else body) if sp.region == region]
            points += _spread(robot, pool, k, rng=rng, where=f"region {region!r}")
        return MarkerSet.from_points(robot.name, "paper", points)
    if all(link in robot.links for link in FR3_PAPER_LINKS):
        counts = _allocate(robot, FR3_PAPER_LINKS, FR3_PAPER_COUNT)
        points = []
        for link, k in zip(FR3_PAPER_LINKS, counts, strict=True):
            pool = _candidates(robot, [link], candidates // 8, rng)
            points += _spread(robot, pool, k, rng=rng, where=f"link {link!r}")
        return MarkerSet.from_points(robot.name, "paper", points)
    raise NoPaperLayoutError(
        f"robot {robot.name!r} has no paper layout (that needs Spot's regions "
        f"{sorted(SPOT_PAPER_COUNTS)} or FR3's links {list(FR3_PAPER_LINKS)}); "
        f"make random markers: unitac markers {robot_args_hint(robot)} --layout random "
        "--n 20 --out markers.json",
        field="layout",
    )


class NoPaperLayoutError(ConfigError):
    """The robot has no paper layout (the message says how to make random markers)."""


def robot_args_hint(robot: RobotModel) -> str:
    """The command-line options that name this robot (for messages that give a command)."""
    ref = robot.profile.description
    if ref.builtin:
        return f"--robot {ref.builtin}"
    if ref.path:
        # quoted, so that the command can be pasted as is (paths with spaces)
        parts = [f"--description {shlex.quote(str(ref.path))}"]
        parts += [f"--package-path {shlex.quote(str(p))}" for p in ref.package_paths]
        parts += [f"--xacro-arg {shlex.quote(f'{k}:={v}')}" for k, v in ref.xacro_args]
        if ref.floating and "floating" not in dict(ref.xacro_args):
            parts.append("--xacro-arg floating:=true")
        return " ".join(parts)
    return "--description FILE"


def unitac_layout(robot: RobotModel, *, seed: int = 0, candidates: int = 6000) -> MarkerSet:
    """Our protocol's layout: `paper_layout` plus, on Spot, SPOT_UNITAC_EXTRA markers on the arm
    and gripper (spread like the paper's, after its ids); see the module docstring."""
    base = paper_layout(robot, seed=seed, candidates=candidates)
    if not set(SPOT_UNITAC_EXTRA) <= set(robot.regions) or "body" not in robot.links:
        return MarkerSet.from_points(robot.name, "unitac", [m.point for m in base])
    rng = np.random.default_rng([seed, 0x756E6974])
    arm_links = [lk for lk in robot.links if robot.region_of(lk, _Z, _Z) in SPOT_UNITAC_EXTRA]
    pool = _candidates(robot, arm_links, candidates // 2, rng)
    points = [m.point for m in base]
    for region, k in SPOT_UNITAC_EXTRA.items():
        sub = [sp for sp in pool if sp.region == region]
        points += _spread(robot, sub, k, rng=rng, where=f"region {region!r}")
    return MarkerSet.from_points(robot.name, "unitac", points)


def random_layout(
    robot: RobotModel,
    n: int,
    *,
    links: Sequence[str] | None = None,
    regions: Sequence[str] | None = None,
    seed: int = 0,
) -> MarkerSet:
    """n area-uniform random surface points on the chosen links and regions (default: all)."""
    if n < 1:
        raise ConfigError(f"number of markers must be at least 1, got {n}", field="n")
    rng = np.random.default_rng(seed)
    pts = robot.sample_surface(n, rng=rng, links=links, regions=regions)
    return MarkerSet.from_points(robot.name, "random", pts)


def make_layout(
    robot: RobotModel,
    layout: str,
    *,
    n: int | None = None,
    links: Sequence[str] | None = None,
    regions: Sequence[str] | None = None,
    seed: int = 0,
) -> MarkerSet:
    """A layout by name: ``paper``, ``unitac`` (paper + arm/gripper markers) or ``random``
    (which needs n)."""
    if layout == "unitac":
        if n is not None or links or regions:
            raise ConfigError(
                "the unitac layout is fixed; --n/--links/--regions need --layout random"
            )
        return unitac_layout(robot, seed=seed)
    if layout == "paper":
        if n is not None or links or regions:
            raise ConfigError(
                "the paper layout is fixed; --n/--links/--regions need --layout random"
            )
        return paper_layout(robot, seed=seed)
    if layout == "random":
        if n is None:
            raise ConfigError("the random layout needs a number of markers (--n N)", field="n")
        return random_layout(robot, n, links=links, regions=regions, seed=seed)
    raise ConfigError(
        f"unknown layout {layout!r}; valid layouts: {', '.join(LAYOUTS)}", field="layout"
    )


# -- internals ------------------------------------------------------------------------------------
def _allocate(robot: RobotModel, links: Sequence[str], total: int) -> list[int]:
    """One marker per link, the rest by touchable area (largest remainder)."""
    if total < len(links):
        raise UniTacError(f"{total} markers cannot cover {len(links)} links")
    areas = np.array([_link_area(robot, link) for link in links])
    extra = total - len(links)
    share = extra * areas / areas.sum()
    counts = np.floor(share).astype(int)
    rest = extra - int(counts.sum())
    order = np.argsort(-(share - counts), kind="stable")
    counts[order[:rest]] += 1
    return [int(c) + 1 for c in counts]


def _link_area(robot: RobotModel, link: str) -> float:
    from .surface import geom_area

    return float(sum(geom_area(robot.model, g) for g in robot.surface_geoms(link)))


_Z = np.zeros(3)


def _candidates(
    robot: RobotModel, links: Sequence[str], n: int, rng: np.random.Generator
) -> list[SurfacePoint]:
    """About n area-uniform points on the outer surface of the links (home posture)."""
    from .surface import geom_area, geom_in_body, sample_geom

    m = robot.model
    geoms = [(link, g) for link in links for g in robot.surface_geoms(link)]
    if not geoms:
        raise UniTacError(f"robot {robot.name!r}: links {list(links)} have no collision geometry")
    areas = np.array([geom_area(m, g) for _, g in geoms])
    picks = rng.choice(len(geoms), size=n, p=areas / areas.sum())
    pts: list[SurfacePoint] = []
    for k in picks:
        link, g = geoms[int(k)]
        p_geom, n_geom = sample_geom(m, g, rng)
        r_bg, p_bg = geom_in_body(m, g)
        p_link, n_link = r_bg @ p_geom + p_bg, r_bg @ n_geom
        pts.append(SurfacePoint(link, p_link, n_link, robot.region_of(link, p_link, n_link)))
    p_base = np.array([robot.point_base(sp.link, sp.p_link, robot.home) for sp in pts])
    own = np.array([g for _, g in (geoms[int(k)] for k in picks)])
    inside = _inside_any(robot, p_base, own, margin=1e-4)
    return [sp for sp, bad in zip(pts, inside, strict=True) if not bad]


def _spread(
    robot: RobotModel, pool: Sequence[SurfacePoint], k: int, *, rng: np.random.Generator, where: str
) -> list[SurfacePoint]:
    """k evenly spread, reachable points of the pool (k-means centroids snapped to candidates)."""
    if not pool:
        raise UniTacError(f"robot {robot.name!r}: no surface points on {where}")
    p_base = np.array([robot.point_base(sp.link, sp.p_link, robot.home) for sp in pool])
    n_base = np.array([robot.normal_base(sp.link, sp.normal_link, robot.home) for sp in pool])
    blocked = _occluded(robot, p_base, n_base)
    # a ray that starts inside a geom only sees its far side: also probe along the normal
    for step in np.linspace(0.005, REACH_CLEARANCE, 6):
        blocked |= _inside_any(robot, p_base + step * n_base, None, margin=0.0)
    idx = np.flatnonzero(~blocked)
    if len(idx) < k:
        raise UniTacError(
            f"robot {robot.name!r}: only {len(idx)} reachable points on {where}, need {k}"
        )
    chosen = _kmeans_snap(p_base[idx], k)
    return [pool[i] for i in idx[chosen]]


def _occluded(robot: RobotModel, p_base: FloatArray, n_base: FloatArray) -> np.ndarray:
    """(N,) True where a ray along the outward normal hits the robot within REACH_CLEARANCE.

    Home posture; collision geoms (group 0) of any body but the world (a floor does not block).
    """
    m = robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = robot.qpos(robot.home)
    mujoco.mj_kinematics(m, d)
    bid = robot.body_id(robot.base_link)
    r_wb, p_wb = d.xmat[bid].reshape(3, 3), d.xpos[bid]
    start = (p_base + 1e-4 * n_base) @ r_wb.T + p_wb
    dirs = n_base @ r_wb.T
    group = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)
    geom_id = np.zeros(1, dtype=np.int32)
    out = np.zeros(len(p_base), dtype=bool)
    for i in range(len(p_base)):
        dist = mujoco.mj_ray(m, d, start[i], dirs[i], group, 1, -1, geom_id)
        out[i] = 0 <= dist <= REACH_CLEARANCE and int(m.geom_bodyid[geom_id[0]]) != 0
    return out


def _inside_any(
    robot: RobotModel, p_base: FloatArray, own: np.ndarray | None, *, margin: float
) -> np.ndarray:
    """(N,) True where a base-frame point is deeper than margin inside a collision geom (home).

    own: per point, a geom to ignore (the one it was sampled on), or None.
    """
    m = robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = robot.qpos(robot.home)
    mujoco.mj_kinematics(m, d)
    bid = robot.body_id(robot.base_link)
    world = p_base @ d.xmat[bid].reshape(3, 3).T + d.xpos[bid]
    out = np.zeros(len(p_base), dtype=bool)
    for g in range(m.ngeom):
        if m.geom_bodyid[g] == 0 or (m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0):
            continue
        local = (world - d.geom_xpos[g]) @ d.geom_xmat[g].reshape(3, 3)
        hit = _sdf(m, g, local) < -margin
        if own is not None:
            hit &= own != g
        out |= hit
    return out


def _kmeans_snap(x: FloatArray, k: int, iters: int = 30) -> list[int]:
    """Indices of k distinct points of x (N, 3) nearest to k-means centroids.

    Farthest-point initialisation, then Lloyd iterations (deterministic given x).
    """
    first = int(np.argmin(np.linalg.norm(x - x.mean(axis=0), axis=1)))
    centers = [first]
    d = np.linalg.norm(x - x[first], axis=1)
    for _ in range(1, k):
        nxt = int(np.argmax(d))
        centers.append(nxt)
        d = np.minimum(d, np.linalg.norm(x - x[nxt], axis=1))
    c = x[centers].copy()
    for _ in range(iters):
        lab = np.argmin(np.linalg.norm(x[:, None, :] - c[None, :, :], axis=2), axis=1)
        for j in range(k):
            members = x[lab == j]
            if len(members):
                c[j] = members.mean(axis=0)
    # snap to distinct nearest candidates, greedily
    taken: set[int] = set()
    out: list[int] = []
    for j in range(k):
        order = np.argsort(np.linalg.norm(x - c[j], axis=1))
        pick = next(int(i) for i in order if int(i) not in taken)
        taken.add(pick)
        out.append(pick)
    return out


def _sdf(m: mujoco.MjModel, g: int, x: FloatArray) -> FloatArray:
    """Signed distance of points x (N, 3), geom frame, to a primitive geom [m]; +inf for meshes."""
    t, s = int(m.geom_type[g]), m.geom_size[g]
    gt = mujoco.mjtGeom
    if t == int(gt.mjGEOM_SPHERE):
        out: FloatArray = np.linalg.norm(x, axis=1) - s[0]
    elif t == int(gt.mjGEOM_CAPSULE):
        z = np.clip(x[:, 2], -s[1], s[1])
        out = np.linalg.norm(x - np.stack([0 * z, 0 * z, z], axis=1), axis=1) - s[0]
    elif t == int(gt.mjGEOM_CYLINDER):
        dd = np.stack([np.hypot(x[:, 0], x[:, 1]) - s[0], np.abs(x[:, 2]) - s[1]], axis=1)
        out = np.minimum(dd.max(axis=1), 0.0) + np.linalg.norm(np.maximum(dd, 0.0), axis=1)
    elif t == int(gt.mjGEOM_BOX):
        qd = np.abs(x) - s[:3]
        out = np.linalg.norm(np.maximum(qd, 0.0), axis=1) + np.minimum(qd.max(axis=1), 0.0)
    elif t == int(gt.mjGEOM_ELLIPSOID):
        k0 = np.linalg.norm(x / s[:3], axis=1)
        k1 = np.linalg.norm(x / s[:3] ** 2, axis=1)
        out = k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)
    else:
        out = np.full(len(x), np.inf)
    return out
