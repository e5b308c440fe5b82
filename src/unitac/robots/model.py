"""`RobotModel`: a compiled MuJoCo model plus what MuJoCo does not carry.

The model knows joint names as the vendor SDK reports them, the robot base frame, body regions
and the touchable surface. Kinematic quantities are returned in the robot base frame
(FR3: base link; Spot: body frame, x forward / y left / z up).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ..errors import UniTacError, UnknownNameError
from ..types import FloatArray, SurfacePoint
from .profile import RobotProfile

#: region_of(link, p_link, normal_link) -> region label
RegionFn = Callable[[str, FloatArray, FloatArray], str]


@dataclass(frozen=True)
class RobotSpec:
    """Facts about a robot that the MJCF does not hold.

    joint_names: SDK joint names, in the robot's declared order.
    mj_joint_names: the matching joint names inside the MuJoCo model (same order).
    base_link: body whose frame is the robot frame.
    touch_links: links whose surface can be touched (markers, contacts).
    region_of: region label of a surface point; default: the link name.
    regions: every label region_of can return.
    home: joint configuration the robot is held in by default, (n,) [rad].
    profile: the robot's profile (sensor, rates, actions, ...); None: the generic default.
    """

    name: str
    joint_names: tuple[str, ...]
    mj_joint_names: tuple[str, ...]
    base_link: str
    touch_links: tuple[str, ...]
    regions: tuple[str, ...]
    home: tuple[float, ...]
    region_of: RegionFn | None = None
    description: str = ""
    extra: dict[str, object] = field(default_factory=dict)
    profile: RobotProfile | None = None


class RobotModel:
    """A robot: compiled MuJoCo model, joint order, frames, surface and regions.

    Not thread-safe: each instance owns one scratch ``MjData``. Use `copy()` per thread.
    """

    def __init__(
        self, mj_model: mujoco.MjModel, spec: RobotSpec, *, mjcf: str | None = None
    ) -> None:
        self.model = mj_model
        self.spec = spec
        #: MJCF text the model compiles from (mesh paths absolute), for bundles and the
        #: simulator's scene; None when unknown
        self.mjcf = mjcf
        self._data = mujoco.MjData(mj_model)
        if len(spec.joint_names) != len(spec.mj_joint_names):
            raise UniTacError(
                f"robot {spec.name!r}: {len(spec.joint_names)} joint names but "
                f"{len(spec.mj_joint_names)} MuJoCo joint names"
            )
        mj_joints = [
            mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(mj_model.njnt)
        ]
        self._jnt_ids = np.empty(len(spec.mj_joint_names), dtype=np.int64)
        for k, name in enumerate(spec.mj_joint_names):
            jid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise UnknownNameError("joint", name, [j for j in mj_joints if j])
            if int(mj_model.jnt_type[jid]) not in (
                int(mujoco.mjtJoint.mjJNT_HINGE),
                int(mujoco.mjtJoint.mjJNT_SLIDE),
            ):
                raise UniTacError(
                    f"robot {spec.name!r}: joint {name!r} is not a hinge or slide joint"
                )
            self._jnt_ids[k] = jid
        #: qpos / qvel addresses of the declared joints, (n,)
        self.qpos_adr = mj_model.jnt_qposadr[self._jnt_ids].astype(np.int64)
        self.dof_adr = mj_model.jnt_dofadr[self._jnt_ids].astype(np.int64)
        free = [
            j
            for j in range(mj_model.njnt)
            if int(mj_model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)
        ]
        self.floating_base = bool(free)
        self._free_jnt = free[0] if free else -1
        self._base_id = self._body_id(spec.base_link)
        for link in spec.touch_links:
            self._body_id(link)
        self.home = np.asarray(spec.home, dtype=np.float64)
        if self.home.shape != (self.n,):
            raise UniTacError(
                f"robot {spec.name!r}: home has {self.home.size} values, expected {self.n}"
            )

    # -- names -------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def profile(self) -> RobotProfile:
        """The robot's profile (the generic default when the spec has none)."""
        return self.spec.profile if self.spec.profile is not None else RobotProfile(self.name)

    @property
    def unsensed_links(self) -> dict[str, str]:
        """Links with collision geometry that no declared joint can sense, with the reason.

        Fixed base: a force on a link reaches only the joints between it and the world, so a
        link with no declared joint there (the base, links welded to it) is felt by none.
        A floating base stands on its legs: every link is felt through them.
        """
        if self.floating_base:
            return {}
        m = self.model
        moving = np.zeros(m.nbody, dtype=bool)
        declared = set(int(j) for j in self._jnt_ids)
        for b in range(1, m.nbody):
            parent = int(m.body_parentid[b])
            own = any(int(m.jnt_bodyid[j]) == b and j in declared for j in range(m.njnt))
            moving[b] = moving[parent] or own
        out: dict[str, str] = {}
        for b in range(1, m.nbody):
            if moving[b] or not _has_collision(m, b):
                continue
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
            if b == self._base_id:
                out[name] = "the fixed base: bolted to the world, no joint can feel a touch on it"
            else:
                out[name] = (
                    f"welded to the fixed base {self.base_link!r}: no joint between it and "
                    "the world"
                )
        return out

    @property
    def n(self) -> int:
        """Number of declared (sensed) joints."""
        return len(self.spec.joint_names)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.spec.joint_names

    @property
    def joint_limits(self) -> FloatArray:
        """(n, 2) lower/upper position limits [rad]; ±inf where the joint is unlimited."""
        lim: FloatArray = self.model.jnt_range[self._jnt_ids].astype(np.float64).copy()
        unlimited = self.model.jnt_limited[self._jnt_ids] == 0
        lim[unlimited] = (-np.inf, np.inf)
        return lim

    @property
    def links(self) -> tuple[str, ...]:
        """Touchable links."""
        return self.spec.touch_links

    @property
    def regions(self) -> tuple[str, ...]:
        return self.spec.regions

    @property
    def joint_units(self) -> tuple[str, ...]:
        """Unit of each declared joint's position, (n,): ``rad`` (hinge) or ``m`` (slide); its
        torque is then in Nm or N."""
        slide = int(mujoco.mjtJoint.mjJNT_SLIDE)
        return tuple("m" if int(self.model.jnt_type[j]) == slide else "rad" for j in self._jnt_ids)

    @property
    def base_link(self) -> str:
        return self.spec.base_link

    @property
    def total_mass(self) -> float:
        """Mass of every body but the world [kg]."""
        return float(np.sum(self.model.body_mass[1:]))

    def joint_index(self, name: str) -> int:
        try:
            return self.spec.joint_names.index(name)
        except ValueError:
            raise UnknownNameError("joint", name, self.spec.joint_names) from None

    def body_id(self, link: str) -> int:
        return self._body_id(link)

    def _body_id(self, link: str) -> int:
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, link)
        if bid < 0:
            names = [
                mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, i)
                for i in range(1, self.model.nbody)
            ]
            raise UnknownNameError("link", link, [b for b in names if b])
        return int(bid)

    def region_of(self, link: str, p_link: FloatArray, normal_link: FloatArray) -> str:
        if self.spec.region_of is None:
            return link
        return self.spec.region_of(link, p_link, normal_link)

    def copy(self) -> RobotModel:
        """Same model, own scratch data (for another thread)."""
        return RobotModel(self.model, self.spec, mjcf=self.mjcf)

    def with_profile(self, profile: RobotProfile) -> RobotModel:
        """The same robot with this profile (home, link regions and name taken from it)."""
        spec = _apply_profile(self.spec, profile)
        return RobotModel(self.model, spec, mjcf=self.mjcf)

    # -- configuration -----------------------------------------------------------------------
    def qpos(
        self, q: Sequence[float] | FloatArray, base_pose: FloatArray | None = None
    ) -> FloatArray:
        """Full MuJoCo qpos for joint positions q, (n,) [rad].

        base_pose: for floating-base robots, (7,) world position [m] + quaternion (w, x, y, z);
        default the model's reference pose. Joints not declared stay at their reference value.
        """
        qv = self._check_q(q)
        qpos: FloatArray = self.model.qpos0.astype(np.float64).copy()
        qpos[self.qpos_adr] = qv
        if self.floating_base and base_pose is not None:
            adr = self.model.jnt_qposadr[self._free_jnt]
            qpos[adr : adr + 7] = np.asarray(base_pose, dtype=np.float64)
        return qpos

    def _check_q(self, q: Sequence[float] | FloatArray) -> FloatArray:
        qv = np.asarray(q, dtype=np.float64)
        if qv.shape != (self.n,):
            raise UniTacError(f"robot {self.name!r}: q has shape {qv.shape}, expected ({self.n},)")
        return qv

    def _kinematics(self, q: Sequence[float] | FloatArray) -> mujoco.MjData:
        d = self._data
        d.qpos[:] = self.qpos(q)
        d.qvel[:] = 0.0
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        return d

    def _base_frame(self, d: mujoco.MjData) -> tuple[FloatArray, FloatArray]:
        return d.xmat[self._base_id].reshape(3, 3).copy(), d.xpos[self._base_id].copy()

    # -- kinematics (robot base frame) ---------------------------------------------------------
    def link_pose(
        self, link: str, q: Sequence[float] | FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Pose of a link frame in the base frame: rotation (3, 3) and position (3,) [m]."""
        rot, org = self.link_poses((link,), self._check_q(q))
        return rot[0, 0], org[0, 0]

    def link_poses(
        self,
        links: Sequence[str],
        q: Sequence[float] | FloatArray,
        *,
        data: mujoco.MjData | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Forward kinematics of a batch: the poses of `links` in the base frame for every row.

        q: (N, n) [rad], joints in declared order (a single (n,) posture counts as N = 1); for a
        floating base the base stays at the model's reference pose (poses are relative to it
        anyway). Returns rotations (N, L, 3, 3) (link frame to base frame) and origins
        (N, L, 3) [m], L = len(links). `data`: scratch ``MjData`` of this model to use (a
        caller on another thread passes its own; default: the model's scratch data).

        One ``mj_kinematics`` per row (MuJoCo's FK is sequential per posture); the change to
        the base frame is one vectorised product over all rows and links.
        """
        qv = np.asarray(q, dtype=np.float64)
        qs = qv[None, :] if qv.ndim == 1 else qv
        if qs.ndim != 2 or qs.shape[1] != self.n:
            raise UniTacError(
                f"robot {self.name!r}: q has shape {qv.shape}, expected (N, {self.n}) or "
                f"({self.n},)"
            )
        ids = [self._body_id(lk) for lk in links]
        d = self._data if data is None else data
        n_rows, base, qpos0 = qs.shape[0], self._base_id, self.model.qpos0
        mat = np.empty((n_rows, len(ids), 3, 3))
        pos = np.empty((n_rows, len(ids), 3))
        r_wb = np.empty((n_rows, 3, 3))
        p_wb = np.empty((n_rows, 3))
        for i in range(n_rows):
            d.qpos[:] = qpos0
            d.qpos[self.qpos_adr] = qs[i]
            mujoco.mj_kinematics(self.model, d)
            mat[i] = d.xmat[ids].reshape(-1, 3, 3)
            pos[i] = d.xpos[ids]
            r_wb[i] = d.xmat[base].reshape(3, 3)
            p_wb[i] = d.xpos[base]
        # R_bl = R_wbᵀ R_wl and p_bl = R_wbᵀ (p_wl − p_wb) (as row vectors: (p_wl − p_wb) R_wb)
        rot: FloatArray = np.matmul(np.swapaxes(r_wb, 1, 2)[:, None], mat)
        org: FloatArray = np.matmul((pos - p_wb[:, None, :])[:, :, None, :], r_wb[:, None])[
            :, :, 0, :
        ]
        return rot, org

    def point_base(
        self, link: str, p_link: FloatArray, q: Sequence[float] | FloatArray
    ) -> FloatArray:
        """A point fixed in `link`, expressed in the base frame, (3,) [m]."""
        r, p = self.link_pose(link, q)
        return r @ np.asarray(p_link, dtype=np.float64) + p

    def normal_base(
        self, link: str, n_link: FloatArray, q: Sequence[float] | FloatArray
    ) -> FloatArray:
        r, _ = self.link_pose(link, q)
        return r @ np.asarray(n_link, dtype=np.float64)

    def point_jacobian(
        self, link: str, p_link: FloatArray, q: Sequence[float] | FloatArray
    ) -> FloatArray:
        """J_p = d p_base / d q for a point fixed in `link`, (3, n) [m/rad].

        For a floating base the base is held still, so columns are the declared joints only.
        """
        d = self._kinematics(q)
        bid = self._body_id(link)
        p_world = d.xmat[bid].reshape(3, 3) @ np.asarray(p_link, dtype=np.float64) + d.xpos[bid]
        jacp = np.zeros((3, self.model.nv))
        mujoco.mj_jac(self.model, d, jacp, None, p_world, bid)
        r_wb, _ = self._base_frame(d)
        return r_wb.T @ jacp[:, self.dof_adr]

    def gravity_torques(
        self, q: Sequence[float] | FloatArray, *, data: mujoco.MjData | None = None
    ) -> FloatArray:
        """g(q): joint torques that hold the robot still against gravity, (n,) [Nm].

        For a floating base: with the base held fixed (no ground contact accounted for).
        `data`: scratch ``MjData`` of this model (see `gravity_batch`).
        """
        out: FloatArray = self.gravity_batch(self._check_q(q)[None, :], data=data)[0]
        return out

    def gravity_batch(self, q: FloatArray, *, data: mujoco.MjData | None = None) -> FloatArray:
        """g(q) for every row of q (N, n) [rad] -> (N, n) [Nm]: recursive Newton-Euler at zero
        velocity and acceleration (MuJoCo ``mj_rne``; rigid-body terms only: no springs,
        joint limits or contacts), base held fixed for a floating base.

        `data`: scratch ``MjData`` of this model to use (a caller on another thread, such as
        the simulator, passes its own; default: the model's scratch data).
        """
        qs = np.asarray(q, dtype=np.float64)
        if qs.ndim != 2 or qs.shape[1] != self.n:
            raise UniTacError(
                f"robot {self.name!r}: q has shape {qs.shape}, expected (N, {self.n})"
            )
        d = self._data if data is None else data
        qpos = np.repeat(self.model.qpos0.astype(np.float64)[None, :], qs.shape[0], axis=0)
        qpos[:, self.qpos_adr] = qs
        res = np.zeros(self.model.nv)
        out = np.empty_like(qs)
        for i in range(qs.shape[0]):
            d.qpos[:] = qpos[i]
            d.qvel[:] = 0.0
            mujoco.mj_kinematics(self.model, d)
            mujoco.mj_comPos(self.model, d)
            mujoco.mj_comVel(self.model, d)
            mujoco.mj_rne(self.model, d, 0, res)
            out[i] = res[self.dof_adr]
        return out

    def inverse_dynamics(
        self,
        q: Sequence[float] | FloatArray,
        qd: Sequence[float] | FloatArray,
        qdd: Sequence[float] | FloatArray,
    ) -> FloatArray:
        """τ = M(q) q̈ + C(q, q̇) q̇ + g(q) for the declared joints, (n,) [Nm].

        Base held fixed for floating-base robots; undeclared joints held at rest.
        """
        d = self._data
        d.qpos[:] = self.qpos(q)
        d.qvel[:] = 0.0
        d.qvel[self.dof_adr] = self._check_q(qd)
        qacc = np.zeros(self.model.nv)
        qacc[self.dof_adr] = self._check_q(qdd)
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_comVel(self.model, d)
        # Rigid-body dynamics only (recursive Newton-Euler): no joint-limit or contact forces,
        # no passive springs/damping.
        d.qacc[:] = qacc
        res = np.zeros(self.model.nv)
        mujoco.mj_rne(self.model, d, 1, res)
        out: FloatArray = res[self.dof_adr].copy()
        return out

    # -- surface ---------------------------------------------------------------------------
    def surface_geoms(self, link: str) -> list[int]:
        """Collision geoms of a link that make up its touchable surface."""
        bid = self._body_id(link)
        m = self.model
        return [
            g
            for g in range(m.ngeom)
            if m.geom_bodyid[g] == bid and (m.geom_contype[g] != 0 or m.geom_conaffinity[g] != 0)
        ]

    def sample_surface(
        self,
        n: int,
        *,
        rng: np.random.Generator,
        links: Sequence[str] | None = None,
        regions: Sequence[str] | None = None,
        exclude_inside: bool = True,
    ) -> list[SurfacePoint]:
        """Area-uniform random points on the outer surface of the chosen links/regions."""
        from .surface import sample_surface  # local: keeps this module small

        return sample_surface(
            self, n, rng=rng, links=links, regions=regions, exclude_inside=exclude_inside
        )


def _has_collision(m: mujoco.MjModel, b: int) -> bool:
    return any(
        int(m.geom_bodyid[g]) == b and (m.geom_contype[g] != 0 or m.geom_conaffinity[g] != 0)
        for g in range(m.ngeom)
    )


def _apply_profile(spec: RobotSpec, profile: RobotProfile) -> RobotSpec:
    """`spec` with the profile's name, home and link regions (validated against the model)."""
    home = spec.home
    if profile.home is not None:
        if len(profile.home) != len(spec.joint_names):
            raise UniTacError(
                f"robot profile {profile.name!r}: home has {len(profile.home)} values, the robot "
                f"has {len(spec.joint_names)} joints ({', '.join(spec.joint_names)})"
            )
        home = tuple(profile.home)
    region_of = spec.region_of
    regions = spec.regions
    extra = dict(spec.extra)
    if profile.link_regions:
        for link in profile.link_regions:
            if link not in spec.touch_links:
                raise UnknownNameError("touch link", link, spec.touch_links)
        lr = dict(profile.link_regions)
        base_fn = spec.region_of

        def region_of_fn(link: str, p: FloatArray, n: FloatArray) -> str:
            if link in lr:
                return lr[link]
            return base_fn(link, p, n) if base_fn is not None else link

        region_of = region_of_fn
        names: list[str] = []
        for link in spec.touch_links:
            r = lr.get(link)
            if r is None:
                r = link if base_fn is None else None
            if r is not None and r not in names:
                names.append(r)
        if base_fn is not None:
            names += [r for r in spec.regions if r not in names]
        regions = tuple(names)
    if profile.postures:
        for pname, q in profile.postures.items():
            if len(q) != len(spec.joint_names):
                raise UniTacError(
                    f"robot profile {profile.name!r}: posture {pname!r} has {len(q)} values, "
                    f"expected {len(spec.joint_names)}"
                )
        extra["postures"] = {**dict(extra.get("postures") or {}), **dict(profile.postures)}  # type: ignore[call-overload]
    return RobotSpec(
        name=profile.name,
        joint_names=spec.joint_names,
        mj_joint_names=spec.mj_joint_names,
        base_link=spec.base_link,
        touch_links=spec.touch_links,
        regions=regions,
        home=home,
        region_of=region_of,
        description=spec.description,
        extra=extra,
        profile=profile,
    )
