"""`TouchSensor`: a trained bundle as a live, per-frame touch sensor.

One `JointFrame` in, one `ContactEstimate` out (or None for a dropped frame): features ->
normalisation -> network -> heads (contact probability from the contact/classes head, the
``|p| > radius`` rule of the paper's regression, or the bundle's tare-norm detector) -> filter ->
nearest surface point (link, region), in one call of a compiled kernel (`_kernel.c`; numpy when
no C compiler is found), then touch events (`event` after each `update`).
The network maths is the trained model's (float32 layers, like PyTorch), so the unfiltered
outputs match ``Bundle.torch_module()`` to float32 rounding.

Bad frames (NaN/inf, wrong length, time not increasing) are dropped and counted in `stats`;
they never raise and never produce an estimate or change the filter.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Unpack

import numpy as np
from numpy.typing import NDArray

from ..errors import BundleError, ConfigError, joint_mismatch
from ..models.methods import live_method_names
from ..types import ContactEstimate, FloatArray, JointFrame, TouchEvent
from ._fastmlp import (
    I_CACHE,
    O_CLASS,
    O_DIST,
    O_FORCE,
    O_IDX,
    O_P,
    O_PRESSN,
    O_RAWP,
    O_Z,
    UT_NONFINITE,
    UT_STALE_CACHE,
    KernelBuffers,
    make_kernel,
)
from .events import TouchEventDetector
from .filters import EmaWindow
from .network import NetworkSpec
from .press import PS_HDR, press_batch
from .projection import PostureCache, SurfaceTable, marker_table
from .sensor_options import SensorOptionKw, SensorOptions
from .tare import RestTracker, Tare, TareRefresh

if TYPE_CHECKING:
    from ..models.bundle import Bundle
    from ..robots.model import RobotModel

_CE: Any = ContactEstimate  # its slot descriptors (typed as the fields on the class)
#: the slot-setting fast path knows these fields (any further ones get their defaults); if
#: ContactEstimate changes them, it uses its __init__
_CE_FIELDS = fields(ContactEstimate)
_FAST_ESTIMATE = tuple(f.name for f in _CE_FIELDS[:6]) == (
    "t",
    "p_contact",
    "in_contact",
    "link",
    "region",
    "force",
) and hasattr(ContactEstimate, "__slots__")
_new_estimate = ContactEstimate.__new__
_set_t = _CE.t.__set__
_set_p = _CE.p_contact.__set__
_set_prob = _CE.in_contact.__set__
_set_link = _CE.link.__set__
_set_region = _CE.region.__set__
_set_force = _CE.force.__set__
_set_p_decision = _CE.p_decision.__set__
#: fields after `force` (added by others), set to their defaults: (setter, default)
_CE_EXTRA = tuple((getattr(_CE, f.name).__set__, f.default) for f in _CE_FIELDS[6:])

#: bundle methods the live estimator runs (the MLP ones)
LIVE_METHODS: tuple[str, ...] = live_method_names()


@dataclass(frozen=True)
class SensorStats:
    """Counters since construction: frames offered, estimates produced, frames dropped by reason
    (nonfinite: NaN/inf in q, tau or t; shape: wrong length or not an array; time: t not after the
    previous frame's), frames used for the tare, posture-cache refreshes."""

    frames: int
    estimates: int
    dropped_nonfinite: int
    dropped_shape: int
    dropped_time: int
    taring: int
    refreshes: int

    @property
    def dropped(self) -> int:
        return self.dropped_nonfinite + self.dropped_shape + self.dropped_time


class TouchSensor:
    """Live touch sensing from joint positions and torques.

    spec: the network; joint_names: its input order; robot: for surface projection, FK of class
    markers and gravity features (None: no link/region); surface: points to project onto;
    class_points / class_table: the class markers (FK points (link, p_link (3,) [m]), or
    fixed positions (classes - 1, 3) [m] base frame); tare: rest torques (n,) [Nm] for
    ``tau_minus_tare`` features, else the first ``tare_s`` seconds of the stream are averaged
    (see `Tare`); options: filter, events, snap, tare window, re-tare, cache tolerance and
    backend (`SensorOptions`); the same as keywords (``filter=``, ``tare_s=``, ...) override
    its fields.
    """

    def __init__(
        self,
        spec: NetworkSpec,
        *,
        joint_names: Sequence[str],
        robot: RobotModel | None = None,
        surface: SurfaceTable | None = None,
        class_points: Sequence[tuple[str, FloatArray]] | None = None,
        class_table: FloatArray | None = None,
        tare: FloatArray | None = None,
        options: SensorOptions | None = None,
        **option_kw: Unpack[SensorOptionKw],
    ) -> None:
        opts = options if options is not None else SensorOptions()
        if option_kw:
            opts = replace(opts, **option_kw)
        self.options = opts
        self.spec = spec
        self.joint_names = tuple(joint_names)
        _check_inputs(spec, self.joint_names, robot, surface, class_points, class_table)
        n = spec.n_joints
        self.filter = opts.filter if opts.filter is not None else EmaWindow()
        self.robot = robot
        self.surface = surface
        self.snap = bool(opts.snap) and surface is not None
        self.retare_move = opts.retare_move
        det_sigma = spec.detector.sigma if spec.detector is not None else None
        self._tare = Tare(
            n,
            tare_s=opts.tare_s,
            steady=opts.tare_steady,
            max_s=opts.tare_max_s,
            sigma=det_sigma,
            needed=spec.needs_tare,
        )
        #: follows the rest torques between touches (None: off, or no tare to follow)
        self._track: RestTracker | None = (
            RestTracker(n, time_s=opts.rest_track_s, quiet_s=opts.rest_quiet_s, move_rad=0.01)
            if opts.rest_track_s is not None and spec.needs_tare
            else None
        )
        #: takes the tare again while the robot is still and untouched (None: off)
        self._refresh: TareRefresh | None = (
            TareRefresh(
                n,
                window_s=opts.tare_refresh_s,
                quiet_s=opts.tare_refresh_quiet_s,
                guard_s=opts.tare_refresh_guard_s,
                steady=opts.tare_refresh_steady,
                sigma=det_sigma,
            )
            if opts.tare_refresh_s is not None and spec.needs_tare
            else None
        )
        self._build_kernel(class_points, class_table)
        self._detector = TouchEventDetector(opts.events)
        self.event: TouchEvent | None = None
        self._t_last = -np.inf
        self._t_tare = -np.inf  # when the tare last changed [s]
        self._frames = self._nonfinite = self._bad_shape = self._bad_time = 0
        self._feet: Any = None
        self._refiner: Any = None  # a `unitac.models.refine.LiveRefiner` (`set_refiner`)
        #: the refiner's `Posterior` of the last frame, with that frame's point (`posterior`)
        self._post: tuple[FloatArray, Any] | None = None
        self._legw_pending = False  # leg-wrench maps to compute at the next frame's posture
        if spec.needs_legs and robot is not None:
            from ..models.leg_wrench import find_feet

            self._feet = find_feet(robot)
            self._legw_pending = True
        if tare is not None:
            self.set_tare(tare)

    def _build_kernel(
        self,
        class_points: Sequence[tuple[str, FloatArray]] | None,
        class_table: FloatArray | None,
    ) -> None:
        """The kernel, its buffers (and their views the hot path reads), the posture cache."""
        spec, robot, surface, opts = self.spec, self.robot, self.surface, self.options
        n = spec.n_joints
        n_cloud = len(surface) if surface is not None else 0
        self._buf = KernelBuffers(
            spec, filter_cfg=self.filter, n_cloud=n_cloud, cache_tol=opts.cache_tol
        )
        self._kernel = make_kernel(self._buf, backend=opts.backend)
        self._cache: PostureCache | None = None
        if self._buf.uses_cache:
            if robot is None:
                if class_table is None:
                    raise ConfigError("a posture cache needs the robot model", field="robot")
                self._buf.markers[: class_table.shape[0]] = class_table
                self._buf.ints[I_CACHE] = 0  # static class table: nothing posture-dependent
            else:
                self._cache = PostureCache(
                    robot,
                    surface=surface,
                    class_points=class_points,
                    class_table=class_table,
                    gravity=spec.needs_gravity,
                )
        elif class_table is not None:
            self._buf.markers[: class_table.shape[0]] = class_table
        if opts.retare_move is not None and not self._buf.ints[I_CACHE]:
            self._buf.ints[I_CACHE] = 1  # the kernel reports posture moves beyond cache_tol
            self._buf.qcache[:] = np.inf
        self._step = self._kernel.step_fn
        self._out = self._buf.out
        self._rq = self._buf.raw[:n]
        self._rtau = self._buf.raw[n : 2 * n]
        self._raw = self._buf.raw
        self._n = n
        self._shape = (n,)
        if surface is not None:
            self._point_link = tuple(surface.links[int(i)] for i in surface.link_index)
            self._point_region = tuple(surface.regions[int(i)] for i in surface.region_index)
        else:
            self._point_link = ()
            self._point_region = ()
        self._p_view = self._buf.out[O_P : O_P + 3]  # the filtered point, copied per estimate
        self._f_view = self._buf.out[O_FORCE : O_FORCE + 3]  # the force head's output [N]
        self._has_force = "force" in spec.head_kinds
        self._mv = self._buf.out.data  # memoryview: item reads give Python floats, fast

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_bundle(
        cls,
        bundle: str | Path | Bundle,
        *,
        robot: RobotModel | None = None,
        tare: FloatArray | None = None,
        project: bool = True,
        options: SensorOptions | None = None,
        **option_kw: Unpack[SensorOptionKw],
    ) -> TouchSensor:
        """A sensor from a bundle folder (or a loaded `Bundle`) of an MLP method.

        robot: default the bundle's robot by name; project: find link/region of each estimate
        (needs the robot); options / keywords: see `SensorOptions` (snap None: what the
        bundle's ``projection`` says).
        """
        from ..models.bundle import Bundle

        b = bundle if isinstance(bundle, Bundle) else Bundle.load(bundle)
        if b.method not in LIVE_METHODS or "network" not in b.config:
            raise BundleError(
                f"bundle method {b.method!r} has no network the live estimator can run; "
                f"valid methods: {list(LIVE_METHODS)}"
            )
        opts = options if options is not None else SensorOptions()
        if option_kw:
            opts = replace(opts, **option_kw)
        spec = spec_from_bundle(b)
        if robot is not None:
            b.attach_robot(robot)
        need_robot = (
            project
            or spec.needs_gravity
            or spec.needs_legs
            or b.config.get("classes", {}).get("points") == "fk"
        )
        rob = b.robot_model() if need_robot else None
        surface = bundle_surface(b, rob) if (project and rob is not None) else None
        class_points, class_table = _class_targets(b, spec)
        if class_points is not None and rob is None:
            rob = b.robot_model()
        if opts.snap is None:
            opts = replace(opts, snap=bool(b.config.get("projection")))
        sensor = cls(
            spec,
            joint_names=b.joint_names,
            robot=rob,
            surface=surface,
            class_points=class_points,
            class_table=class_table,
            tare=tare,
            options=opts,
        )
        if b.config.get("refine") is not None:  # the robot model refines contact frames
            from ..models.refine import live_refiner

            sensor.set_refiner(live_refiner(b, cache_tol=opts.cache_tol))
        return sensor

    @property
    def refiner(self) -> Any:
        """The live refiner of contact frames (`set_refiner`), or None."""
        return self._refiner

    def posterior(self, point: FloatArray) -> Any:
        """The refiner's `unitac.models.refine.Posterior` of the last frame when `point` (3,)
        [m] is that frame's estimate (None: not refined, no posterior asked for,
        `LiveRefiner.posterior`, or another point). Read by
        `unitac.behaviors.physics_confidence.PhysicsConfidence` while a touch is decided."""
        if self._post is None or not np.array_equal(self._post[0], point):
            return None
        return self._post[1]

    def set_refiner(self, refiner: Any) -> None:
        """Refine contact frames (p_contact > 0.5) with the robot model: a
        `unitac.models.refine.LiveRefiner` (or `LiveFloatingRefiner`) whose candidates are the
        first points of this sensor's surface (a bundle's own surface samples are), or None:
        off."""
        self._refiner = refiner

    # -- properties -----------------------------------------------------------------------
    @property
    def backend(self) -> str:
        """``c`` (compiled kernel) or ``numpy``."""
        return self._kernel.name

    @property
    def n(self) -> int:
        return self._n

    @property
    def tare_s(self) -> float:
        """Window of a tare captured from the stream [s]."""
        return self._tare.tare_s

    @property
    def tare_steady(self) -> float | None:
        """Steadiness a captured tare window must have (see `SensorOptions`)."""
        return self._tare.steady

    @property
    def tare_max_s(self) -> float:
        """After this long [s] a captured tare keeps its latest window anyway."""
        return self._tare.max_s

    @property
    def tare_refreshes(self) -> int:
        """Tares taken again from still, untouched windows (see `TareRefresh`)."""
        return self._refresh.refreshes if self._refresh is not None else 0

    @property
    def rest_updates(self) -> int:
        """Frames whose torques moved the tare towards the rest (see `RestTracker`)."""
        return self._track.updates if self._track is not None else 0

    @property
    def tare_slides(self) -> int:
        """Tare windows dropped as not steady."""
        return self._tare.slides

    @property
    def stats(self) -> SensorStats:
        dropped = self._nonfinite + self._bad_shape + self._bad_time
        taring = self._tare.frames
        return SensorStats(
            self._frames,
            self._frames - dropped - taring,
            self._nonfinite,
            self._bad_shape,
            self._bad_time,
            taring,
            self._cache.refreshes if self._cache is not None else 0,
        )

    @property
    def raw(self) -> tuple[FloatArray, float]:
        """The last estimate before filtering: point (3,) [m] and contact probability."""
        return self._out[O_RAWP : O_RAWP + 3].copy(), float(self._out[O_RAWP + 3])

    @property
    def last_class(self) -> int:
        """Arg-max class of the last frame (classification heads; 0 = no contact; -1: none)."""
        return int(self._out[O_CLASS])

    @property
    def press_frames(self) -> int:
        """Frames in the current press mean (0: not in a press, or no press estimation)."""
        return int(self._out[O_PRESSN])

    @property
    def last_score(self) -> float:
        """The detector score z of the last frame (noise units; smoothed with press estimation)."""
        return float(self._out[O_Z])

    @property
    def last_surface_distance(self) -> float:
        """Distance from the filtered point to the nearest surface point [m] (inf: none)."""
        return float(self._out[O_DIST])

    @property
    def touching(self) -> bool:
        return self._detector.touching

    @property
    def taring(self) -> bool:
        """True while the sensor captures its tare (no estimates; keep the robot untouched)."""
        return self._tare.needed

    @property
    def tare(self) -> FloatArray | None:
        """Rest torques in use (n,) [Nm], or None before the tare is known."""
        return None if self._tare.needed else self._buf.tare.copy()

    # -- state ------------------------------------------------------------------------------
    def set_tare(self, tau_rest: FloatArray, *, q: FloatArray | None = None) -> None:
        """Rest torques (n,) [Nm]: the mean torque at rest, without contact, in this posture
        (q (n,) [rad]; default: the posture of the next frame)."""
        tr = np.asarray(tau_rest, dtype=np.float64)
        if tr.shape != self._shape or not np.all(np.isfinite(tr)):
            raise ConfigError(
                f"tare must be {self._shape} finite rest torques [Nm], got shape {tr.shape}",
                field="tare",
            )
        self._tare.accept(q)
        self._buf.tare[:] = tr
        self._t_tare = self._t_last  # [s] (-inf: before the first frame)
        if self._track is not None:
            self._track.hold()
        if self._refresh is not None:
            self._refresh.hold()
        if self._feet is not None:
            if q is None:
                self._legw_pending = True
            else:
                self._set_leg_maps(np.asarray(q, dtype=np.float64))

    def _set_leg_maps(self, q_ref: FloatArray) -> None:
        """The leg-wrench maps at the tare's posture q_ref (n,) [rad] into the kernel."""
        from ..models.leg_wrench import wrench_map

        if self.robot is None or self._feet is None:  # pragma: no cover  (checked in __init__)
            return
        lmap, bmap = wrench_map(self.robot, self._feet, q_ref)
        n = self._n
        self._buf.legw[: 6 * n] = lmap.ravel()
        self._buf.legw[6 * n : 12 * n] = bmap.ravel()
        self._buf.legw[12 * n :] = q_ref
        self._legw_pending = False

    def retare(self) -> None:
        """Capture a new tare from the next `tare_s` seconds of frames (after a posture change)."""
        if self.spec.needs_tare:
            self._tare.restart()

    def retare_settled(self) -> None:
        """Capture a new tare after a motion of the robot: as `retare`, over a window of
        ``retare_settle_s`` [s], waiting up to ``retare_settle_max_s`` [s] for a steady one
        (`SensorOptions`). Why: a stance sways for ~2 s after a body motion and then creeps;
        a longer steady window is taken later, where the creep is slower (the simulated Spot,
        12 runs of 6 actions: the tare's offset from the rest 5 s later, median 0.32 -> 0.19
        Nm; `benchmarks/stance_creep.py`, docs/behaviors.md, session 17 H2). No estimates
        until it is in: a touch meanwhile is missed, never decided on the stale tare."""
        if self.spec.needs_tare:
            o = self.options
            self._tare.restart(window_s=o.retare_settle_s, max_s=o.retare_settle_max_s)

    def reset(self) -> None:
        """Clear the filter and the touch state (e.g. after the stream went stale)."""
        self._buf.reset_filter()
        self._detector.reset()
        self._post = None
        if self._track is not None:
            self._track.hold()  # quiet again from the next frame on
        if self._refresh is not None:
            self._refresh.hold()

    def close_touch(self, t: float) -> TouchEvent | None:
        """End a touch in progress now (stale or closed stream); None when not touching."""
        return self._detector.close(t, self._out[O_P : O_P + 3])

    def tare_drift(self) -> float:
        """How much the torques moved during the current tare window (see `Tare.drift`)."""
        return self._tare.drift()

    # -- the hot path -----------------------------------------------------------------------
    def update(self, frame: JointFrame) -> ContactEstimate | None:
        """Process one frame; None when it is dropped (see `stats`) or used for the tare.

        After the call, `event` holds the touch event this frame gave (or None).
        """
        self.event = None
        self._frames += 1
        t = frame.t
        if not t > self._t_last:
            if t != t or t in (np.inf, -np.inf):
                self._nonfinite += 1
            else:
                self._bad_time += 1
            return None
        q = frame.q
        tau = frame.tau
        try:
            if q.shape != self._shape or tau.shape != self._shape:
                self._bad_shape += 1
                return None
            self._rq[:] = q
            self._rtau[:] = tau
        except (AttributeError, TypeError, ValueError):
            self._bad_shape += 1
            return None
        self._raw[-1] = t
        if self._tare.needed:
            self._accumulate_tare(t)
            return None
        if self._legw_pending:
            self._set_leg_maps(self._rq.copy())
        rc = self._step()
        if rc:
            if rc == UT_STALE_CACHE:
                if self._posture_moved(t):
                    return None
                rc = self._step()
            if rc == UT_NONFINITE:
                self._nonfinite += 1
                return None
        self._t_last = t
        mv = self._mv
        idx = int(mv[O_IDX])
        prob = mv[3]
        if idx >= 0:
            link: str | None = self._point_link[idx]
            region: str | None = self._point_region[idx]
            p = self._buf.cloud[idx].copy() if self.snap else self._p_view.copy()
        else:
            link = region = None
            p = self._p_view.copy()
        force = self._f_view.copy() if self._has_force else None
        p_dec = None  # the decision point where it is not the reported p
        if self._refiner is not None and prob > 0.5:
            p, link, region, force, p_dec = self._refined(p, link, region, force)
        elif self._post is not None:
            self._post = None
        # ContactEstimate(t, p, prob, link, region) without the frozen dataclass's __init__
        # (0.65 us of object.__setattr__ calls): the slot descriptors set the same fields
        if _FAST_ESTIMATE:
            est = _new_estimate(ContactEstimate)
            _set_t(est, t)
            _set_p(est, p)
            _set_prob(est, prob)
            _set_link(est, link)
            _set_region(est, region)
            _set_force(est, force)
            for setter, default in _CE_EXTRA:
                setter(est, default)
            if p_dec is not None:
                _set_p_decision(est, p_dec)
        else:  # pragma: no cover  (ContactEstimate changed its fields)
            est = ContactEstimate(t, p, prob, link, region, force, p_decision=p_dec)
        # most frames change nothing in the event state machine: skip the call then
        det = self._detector
        if not (det.idle_lo <= prob < det.idle_hi and (det.idle_any or region == det.idle_region)):
            # (det.would_change, inlined); the event carries the point the decisions read
            self.event = det.update(t, prob, region, p if p_dec is None else p_dec)
        if self._track is not None:  # after the estimate: this frame used the tare as it was
            rest = not det.touching and prob < det.config.off
            self._track.step(t, self._rq, self._rtau, self._buf.tare, rest=rest)
        if self._refresh is not None:
            rest = not det.touching and prob < det.config.off
            new = self._refresh.step(t, self._rq, self._rtau, rest=rest)
            if new is not None:
                self._refreshed(*new)
        return est

    def _refreshed(self, tau_rest: FloatArray, q_rest: FloatArray) -> None:
        """A still, untouched window's mean torque (n,) [Nm] in posture q_rest (n,) [rad]
        moves the tare from the next frame on (`TareRefresh`), by at most
        ``tare_refresh_rate`` [Nm/s] times the time since the tare last changed per joint: a
        stance creeps at 0.02-0.1 Nm/s, while a light touch the detector does not see is a
        step, and so enters the tare only slowly. The refresh goes on counting."""
        refresh = self._refresh
        t = self._t_last
        step = self.options.tare_refresh_rate * (t - self._t_tare)
        cur = self._buf.tare
        new = cur + np.clip(tau_rest - cur, -step, step)
        self._refresh = None  # set_tare would restart its quiet time
        try:
            self.set_tare(new, q=q_rest)
        finally:
            self._refresh = refresh

    def _refined(
        self, p: FloatArray, link: str | None, region: str | None, force: FloatArray | None
    ) -> tuple[FloatArray, str | None, str | None, FloatArray | None, FloatArray | None]:
        """The refinement of this contact frame's estimate (unchanged where the physics is
        ambiguous or the torque small): the reported point (3,) [m], link, region, force (3,)
        [N] (the force head's output `force` is the refined force's prior,
        `unitac.models.force`), and the decision point (3,) [m] where it is not the reported
        one (`unitac.models.refine.RefineConfig.report`; None: the same). link, region and the
        `posterior` lookup are the decision point's."""
        n = self._n
        tau_in = self._buf.press[PS_HDR + 2 * n : PS_HDR + 3 * n] if self.spec.press else self._rtau
        out = self._refiner.step(
            self._rq,
            tau_in,
            self._buf.tare,
            self._tare.q,
            self._p_view,
            tau_frame=self._rtau,
            force_prior=force,
        )
        post = getattr(out, "posterior", None)
        k = int(out.index[0])
        if k >= 0:
            if k < len(self._point_link):
                link, region = self._point_link[k], self._point_region[k]
            if self._refiner.refiner.config.force:
                force = out.force[0].copy()
            p = out.p_base[0].copy()
        self._post = None if post is None or post[0] is None else (p, post[0])
        rep = getattr(out, "p_report", None)  # (the report may refine where the decision did not)
        if rep is None or np.array_equal(rep[0], p):
            return p, link, region, force, None
        return rep[0].copy(), link, region, force, p

    def _posture_moved(self, t: float) -> bool:
        """The kernel saw the posture move beyond the cache tolerance: refresh the cache, or,
        past ``retare_move`` since the tare, start a new tare from this frame (True)."""
        tare = self._tare
        if tare.q[0] != tare.q[0]:  # NaN: the tare's posture is this one
            tare.q[:] = self._rq
        if (
            self.retare_move is not None
            and self.spec.needs_tare
            and tare.moved(self._rq, self.retare_move)
        ):
            # a new posture: its rest torques differ; tare again from this frame on
            self.retare()
            self.reset()
            self._accumulate_tare(t)
            return True
        if self._cache is not None:
            self._cache.refresh(self._rq, self._buf)
        else:  # only watching the posture (retare_move)
            self._buf.qcache[:] = self._rq
        return False

    def _accumulate_tare(self, t: float) -> None:
        if not (np.all(np.isfinite(self._rq)) and np.all(np.isfinite(self._rtau))):
            self._nonfinite += 1
            return
        self._t_last = t
        rest = self._tare.add(t, self._rtau, self._rq)
        if rest is not None:
            self.set_tare(rest, q=self._tare.q.copy())

    # -- batches ----------------------------------------------------------------------------
    def batch(self, *, chunk: int = 2048) -> BatchEstimator:
        """A batch estimator on the same network (recorded datasets; unfiltered)."""
        return BatchEstimator(self.spec, robot=self.robot, chunk=chunk, backend=self.backend)


def _check_inputs(
    spec: NetworkSpec,
    joint_names: tuple[str, ...],
    robot: RobotModel | None,
    surface: SurfaceTable | None,
    class_points: Sequence[tuple[str, FloatArray]] | None,
    class_table: FloatArray | None,
) -> None:
    """What a `TouchSensor` is built from fits together (one-line `ConfigError`s)."""
    n = spec.n_joints
    if len(joint_names) != n:
        raise ConfigError(
            f"{len(joint_names)} joint names for a network of {n} joints", field="joint_names"
        )
    if robot is None and (spec.needs_gravity or spec.needs_legs or class_points is not None):
        raise ConfigError(
            "this network needs the robot model (gravity features or class markers)",
            field="robot",
        )
    if robot is not None and tuple(robot.joint_names) != joint_names:
        raise ConfigError(
            f"robot {robot.name!r}'s joints differ from the network's "
            f"({joint_mismatch(robot.joint_names, joint_names)})",
            field="robot",
        )
    if surface is not None and robot is None:
        raise ConfigError("surface projection needs the robot model", field="robot")
    if (
        spec.n_classes
        and "point" not in spec.head_kinds
        and class_points is None
        and class_table is None
    ):
        raise ConfigError(
            "a classification head needs class_points (FK) or class_table", field="class_points"
        )


class BatchEstimator:
    """Unfiltered estimates of many frames: chunked float32 GEMMs into preallocated buffers.

    ``run(q, tau, tare=)`` -> point (N, 3) [m] and contact probability (N,), the same maths as
    `NetworkSpec.forward_batch` at a fraction of the memory traffic. numpy's BLAS uses its own
    threads (set OPENBLAS_NUM_THREADS / OMP_NUM_THREADS to choose the number of cores).
    """

    def __init__(
        self,
        spec: NetworkSpec,
        *,
        robot: RobotModel | None = None,
        chunk: int = 2048,
        backend: str = "auto",
    ) -> None:
        if spec.n_classes and "point" not in spec.head_kinds:
            raise ConfigError(
                "BatchEstimator runs point heads only; use Bundle.predict for classes",
                field="heads",
            )
        if spec.needs_gravity and robot is None:
            raise ConfigError("feature 'tau_minus_gravity' needs the robot model", field="robot")
        if spec.needs_legs:
            raise ConfigError(
                "BatchEstimator does not run the 'leg_wrench' feature; use Bundle.predict",
                field="features",
            )
        if chunk < 1:
            raise ConfigError(f"chunk={chunk} must be >= 1", field="chunk")
        self.spec = spec
        self.robot = robot
        self.chunk = int(chunk)
        #: the force head's output of the last `run`, (N, 3) [N] (None without a force head)
        self.force: FloatArray | None = None
        w_last, b_last, self._offsets = spec.last_layer()
        layers = [*spec.trunk, (w_last, b_last)]
        self._wt = [np.ascontiguousarray(w.T, dtype=np.float32) for w, _ in layers]
        self._b = [np.ascontiguousarray(b, dtype=np.float32) for _, b in layers]
        self._h = [np.empty((self.chunk, w.shape[1]), dtype=np.float32) for w in self._wt]
        self._x = np.empty((self.chunk, spec.in_dim), dtype=np.float32)
        self._scale = spec.in_scale.astype(np.float32)
        self._offset = spec.in_offset.astype(np.float32)
        self._scale64 = np.ascontiguousarray(spec.in_scale, dtype=np.float64)
        self._offset64 = np.ascontiguousarray(spec.in_offset, dtype=np.float64)
        # the kernel library's one-pass helpers (bias + ReLU, [tau, q] normalisation), or numpy
        from ._fastmlp import load_library

        if backend not in ("auto", "c", "numpy"):
            raise ConfigError(
                f"unknown backend {backend!r}; valid: auto, c, numpy", field="backend"
            )
        self._lib = None if backend == "numpy" else load_library()
        if backend == "c" and self._lib is None:
            raise ConfigError(
                "backend 'c' was asked for but the kernel cannot be built", field="backend"
            )

    @property
    def flops_per_frame(self) -> int:
        """Multiply-adds x 2 of the network's matrix products per frame."""
        return int(sum(2 * w.shape[0] * w.shape[1] for w in self._wt))

    def run(
        self,
        q: FloatArray,
        tau: FloatArray,
        *,
        tare: FloatArray | None = None,
        t: FloatArray | None = None,
        episode: NDArray[Any] | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Points (N, 3) [m] and contact probabilities (N,); the force head's output, (N, 3)
        [N], is in `force` afterwards (None without one). t: (N,) [s] and episode: (N,)
        recording ids, for networks on the press torque (frames in time order; see
        `unitac.runtime.press`)."""
        spec = self.spec
        q = np.asarray(q, dtype=np.float64)
        tau = np.asarray(tau, dtype=np.float64)
        n_frames = q.shape[0]
        p_out = np.empty((n_frames, 3))
        prob = np.empty(n_frames)
        of = self._offsets.get("force", -1)
        f_out = np.empty((n_frames, 3)) if of >= 0 else None
        z_press: FloatArray | None = None
        if spec.press is not None and spec.detector is not None:
            if t is None or tare is None:
                raise ConfigError(
                    "a network on the press torque needs t= [s] and tare= [Nm]", field="t"
                )
            tau, z_press = press_batch(
                tau,
                tare,
                t,
                sigma=spec.detector.sigma,
                threshold=spec.detector.threshold,
                spec=spec.press,
                episode=episode,
                backend="numpy" if self._lib is None else "auto",
                proj=spec.detector.proj,
            )
        op = self._offsets.get("point", -1)
        oc = self._offsets.get("contact", -1)
        ok = self._offsets.get("classes", -1)
        nc = spec.n_classes
        r0, r1 = spec.no_contact_radius
        # the C normalisation of [tau, q] needs both arrays C-contiguous
        fast = spec.features == ("tau", "q") and tau.flags.c_contiguous and q.flags.c_contiguous
        for s in range(0, n_frames, self.chunk):
            e = min(s + self.chunk, n_frames)
            h = self._forward(self._inputs(q[s:e], tau[s:e], tare, fast=fast))
            p_out[s:e] = h[:, op : op + 3] * spec.point_scale + spec.point_offset
            if f_out is not None:
                f_out[s:e] = h[:, of : of + 3] * spec.force_scale + spec.force_offset
            if oc >= 0:
                prob[s:e] = 0.5 * (1.0 + np.tanh(0.5 * h[:, oc].astype(np.float64)))
            elif ok >= 0 and nc > 1:
                z = h[:, ok : ok + nc].astype(np.float64)
                z = np.exp(z - z.max(axis=1, keepdims=True))
                prob[s:e] = 1.0 - z[:, 0] / z.sum(axis=1)
            else:
                r = np.linalg.norm(p_out[s:e], axis=1)
                prob[s:e] = _radius_prob(r, r0, r1)
            if spec.detector is not None:
                if tare is None:
                    raise ConfigError("the tare-norm detector needs tare= [Nm]", field="tare")
                if z_press is not None:
                    prob[s:e] = spec.detector.probability_of_score(z_press[s:e])
                else:
                    t_tare = tare if np.ndim(tare) == 1 else np.asarray(tare)[s:e]
                    prob[s:e] = spec.detector.probability(tau[s:e], t_tare)
        self.force = f_out
        return p_out, prob

    def _inputs(
        self, q: FloatArray, tau: FloatArray, tare: FloatArray | None, *, fast: bool
    ) -> Any:
        """The normalised network inputs (m, in_dim) float32 of one chunk of frames (a view of
        the preallocated buffer); fast: features [tau, q] in C-contiguous arrays (the kernel
        library normalises them in one pass)."""
        spec = self.spec
        m = q.shape[0]
        grav = None
        if spec.needs_gravity and self.robot is not None:
            grav = np.array([self.robot.gravity_torques(qi) for qi in q])
        x = self._x[:m]
        lib = self._lib
        if fast and lib is not None:
            lib.ut_tau_q(
                tau.ctypes.data,
                q.ctypes.data,
                m,
                spec.n_joints,
                self._scale64.ctypes.data,
                self._offset64.ctypes.data,
                x.ctypes.data,
            )
        else:
            x[:] = spec.features_batch(q, tau, tare=tare, gravity=grav)
            np.multiply(x, self._scale, out=x)
            np.add(x, self._offset, out=x)
        return x

    def _forward(self, x: Any) -> Any:
        """The layers (ReLU between them) on inputs x (m, in_dim): the last layer's outputs
        (m, out) float32, a view of the preallocated buffers."""
        m = x.shape[0]
        lib = self._lib
        h: Any = x
        last = len(self._wt) - 1
        for i, (wt, b) in enumerate(zip(self._wt, self._b, strict=True)):
            y = self._h[i][:m]
            np.matmul(h, wt, out=y)
            if lib is not None:
                lib.ut_bias_act(y.ctypes.data, b.ctypes.data, m, y.shape[1], int(i < last))
            else:
                np.add(y, b, out=y)
                if i < last:
                    np.maximum(y, 0.0, out=y)
            h = y
        return h


def _radius_prob(r: FloatArray, r0: float, r1: float) -> FloatArray:
    if r1 <= r0:
        out: FloatArray = (r > r0).astype(np.float64)
        return out
    pr: FloatArray = np.clip((r - r0) / (r1 - r0), 0.0, 1.0)
    return pr


# -- bundles ----------------------------------------------------------------------------------
def spec_from_bundle(b: Bundle) -> NetworkSpec:
    """The `NetworkSpec` of a bundle of a live method (`LIVE_METHODS`), made by the bundle's
    method (`unitac.models.methods`: ``to_runtime_spec``; see `unitac.models.bundle` for the
    config)."""
    from ..models.methods import get_method

    spec = get_method(b.method).to_runtime_spec(b) if "network" in b.config else None
    if spec is None:
        raise BundleError(
            f"bundle method {b.method!r} has no 'network'; valid methods: {list(LIVE_METHODS)}"
        )
    return spec


def bundle_surface(b: Bundle, robot: RobotModel) -> SurfaceTable | None:
    """The points to project onto: the bundle's sampled surface, plus its markers."""
    table: SurfaceTable | None = None
    if "surface.p_link" in b.tensors and "surface_links" in b.config:
        table = SurfaceTable.from_arrays(
            robot,
            tuple(b.config["surface_links"]),
            np.asarray(b.tensor("surface.link_index"), dtype=np.int64),
            np.asarray(b.tensor("surface.p_link"), dtype=np.float64),
            np.asarray(b.tensor("surface.n_link"), dtype=np.float64),
        )
    markers = b.markers
    if markers is not None and len(markers):
        mt = marker_table(markers)
        table = mt if table is None else table.concat(mt)
    if table is None:
        import numpy.random as npr

        table = SurfaceTable.from_points(robot.sample_surface(500, rng=npr.default_rng(0)))
    return table


def _class_targets(
    b: Bundle, spec: NetworkSpec
) -> tuple[list[tuple[str, FloatArray]] | None, FloatArray | None]:
    if spec.n_classes == 0:
        return None, None
    cfg = b.config.get("classes", {})
    if cfg.get("points") == "fk":
        markers = b.markers
        if markers is None:
            raise BundleError("classes.points is 'fk' but the bundle has no markers")
        ids = cfg.get("marker_ids", [])
        pts = [(markers.by_id(int(i)).link, markers.by_id(int(i)).point.p_link) for i in ids]
        if len(pts) != spec.n_classes - 1:
            raise BundleError(
                f"classes.marker_ids has {len(pts)} ids for {spec.n_classes - 1} marker classes"
            )
        return pts, None
    table = np.asarray(b.tensor("classes.positions"), dtype=np.float64)
    return None, table[1:]
