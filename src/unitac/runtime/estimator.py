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
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BundleError, ConfigError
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
from .events import EventConfig, TouchEventDetector
from .filters import EmaWindow, FilterConfig
from .network import Detector, Head, NetworkSpec
from .press import PressSpec, press_batch
from .projection import PostureCache, SurfaceTable, marker_table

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
#: fields after `force` (added by others), set to their defaults: (setter, default)
_CE_EXTRA = tuple((getattr(_CE, f.name).__set__, f.default) for f in _CE_FIELDS[6:])

#: fewest frames in a tare window for its steadiness check (each half's mean from >= 5)
_TARE_MIN_FRAMES = 10

#: bundle methods the live estimator runs (the MLP ones)
LIVE_METHODS: tuple[str, ...] = ("paper-regression", "paper-classification", "unitac")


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
    filter: `EmaWindow` (the paper's, default), `EmaReset`, `OneEuro` or `NoFilter`;
    events: thresholds and dwells of the touch events; snap: report the nearest surface point
    as ``p_contact`` instead of the filtered network point; tare: rest torques (n,) [Nm] for
    ``tau_minus_tare`` features, else the first ``tare_s`` seconds of the stream are averaged
    (no estimates then; the robot must not be touched); tare_steady: a tare window is kept only
    if `tare_drift` (the means of its two halves apart, RMS over joints in units of the torque
    noise: the detector's sigma, else the window's own per-joint std) is at most this many times
    what white noise gives, sqrt(4 / frames); otherwise it slides on by half a window, since the
    robot is still settling (a stance after a motion takes ~1.5 s on Spot) and its mean is not
    the rest torques (None: keep the first window; a window of fewer than 10 frames is too
    short to tell and is kept too); tare_max_s: after this long [s] the latest
    window is kept anyway; retare_move: tare again when a joint
    moved more than this [rad] since the tare (a recording's next posture; None: never);
    cache_tol: posture-cache tolerance [rad];
    backend: ``auto``, ``c`` or ``numpy``.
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
        filter: FilterConfig | None = None,
        events: EventConfig | None = None,
        snap: bool = False,
        tare: FloatArray | None = None,
        tare_s: float = 0.5,
        tare_steady: float | None = 1.5,
        tare_max_s: float = 5.0,
        retare_move: float | None = None,
        cache_tol: float = 0.01,
        backend: str = "auto",
    ) -> None:
        self.spec = spec
        self.joint_names = tuple(joint_names)
        n = spec.n_joints
        if len(self.joint_names) != n:
            raise ConfigError(
                f"{len(self.joint_names)} joint names for a network of {n} joints",
                field="joint_names",
            )
        if robot is None and (spec.needs_gravity or spec.needs_legs or class_points is not None):
            raise ConfigError(
                "this network needs the robot model (gravity features or class markers)",
                field="robot",
            )
        if robot is not None and tuple(robot.joint_names) != self.joint_names:
            raise ConfigError(
                f"robot {robot.name!r} joints {list(robot.joint_names)} differ from the network's "
                f"{list(self.joint_names)}",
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
        if not cache_tol > 0:
            raise ConfigError(f"cache_tol={cache_tol} must be > 0 [rad]", field="cache_tol")
        self.filter = filter if filter is not None else EmaWindow()
        self.robot = robot
        self.surface = surface
        self.snap = bool(snap) and surface is not None
        self.tare_s = float(tare_s)
        if tare_steady is not None and not tare_steady > 0:
            raise ConfigError(
                f"tare_steady={tare_steady} must be > 0 (times the white-noise drift) or None",
                field="tare_steady",
            )
        if not tare_max_s >= self.tare_s:
            raise ConfigError(
                f"tare_max_s={tare_max_s} must be >= tare_s={self.tare_s} [s]", field="tare_max_s"
            )
        self.tare_steady = tare_steady
        self.tare_max_s = float(tare_max_s)
        self.tare_slides = 0  # tare windows dropped as not steady
        det_sigma = spec.detector.sigma if spec.detector is not None else None
        self._tare_sigma: FloatArray | None = det_sigma
        self._tare_frames: list[FloatArray] = []
        self._tare_times: list[float] = []
        self._tare_begin: float | None = None
        n_cloud = len(surface) if surface is not None else 0
        self._buf = KernelBuffers(
            spec, filter_cfg=self.filter, n_cloud=n_cloud, cache_tol=cache_tol
        )
        self._kernel = make_kernel(self._buf, backend=backend)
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
        self._detector = TouchEventDetector(events)
        self._ev_on = self._detector.config.on
        self._ev_off = self._detector.config.off
        self._p_view = self._buf.out[O_P : O_P + 3]  # the filtered point, copied per estimate
        self._f_view = self._buf.out[O_FORCE : O_FORCE + 3]  # the force head's output [N]
        self._has_force = "force" in spec.head_kinds
        self._mv = self._buf.out.data  # memoryview: item reads give Python floats, fast
        self.event: TouchEvent | None = None
        self._t_last = -np.inf
        self._frames = self._nonfinite = self._bad_shape = self._bad_time = 0
        self._taring = 0
        self._needs_tare = spec.needs_tare
        self._tare_sum = np.zeros(n)
        self._tare_t0: float | None = None
        self._tare_n = 0
        self._q_tare = np.full(n, np.nan)  # posture of the tare [rad] (NaN: the next frame's)
        self.retare_move = retare_move
        if retare_move is not None and not retare_move > cache_tol:
            raise ConfigError(
                f"retare_move={retare_move} must exceed cache_tol={cache_tol} [rad]",
                field="retare_move",
            )
        if retare_move is not None and not self._buf.ints[I_CACHE]:
            self._buf.ints[I_CACHE] = 1  # the kernel reports posture moves beyond cache_tol
            self._buf.qcache[:] = np.inf
        self._feet: Any = None
        self._legw_pending = False  # leg-wrench maps to compute at the next frame's posture
        if spec.needs_legs and robot is not None:
            from ..models.leg_wrench import find_feet

            self._feet = find_feet(robot)
            self._legw_pending = True
        if tare is not None:
            self.set_tare(tare)

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_bundle(
        cls,
        bundle: str | Path | Bundle,
        *,
        robot: RobotModel | None = None,
        filter: FilterConfig | None = None,
        events: EventConfig | None = None,
        snap: bool | None = None,
        tare: FloatArray | None = None,
        tare_s: float = 0.5,
        tare_steady: float | None = 1.5,
        tare_max_s: float = 5.0,
        retare_move: float | None = None,
        project: bool = True,
        cache_tol: float = 0.01,
        backend: str = "auto",
    ) -> TouchSensor:
        """A sensor from a bundle folder (or a loaded `Bundle`) of an MLP method.

        robot: default the bundle's robot by name; project: find link/region of each estimate
        (needs the robot); snap: default what the bundle's ``projection`` says.
        """
        from ..models.bundle import Bundle

        b = bundle if isinstance(bundle, Bundle) else Bundle.load(bundle)
        if b.method not in LIVE_METHODS or "network" not in b.config:
            raise BundleError(
                f"bundle method {b.method!r} has no network the live estimator can run; "
                f"valid methods: {list(LIVE_METHODS)}"
            )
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
        if snap is None:
            snap = bool(b.config.get("projection"))
        return cls(
            spec,
            joint_names=b.joint_names,
            robot=rob,
            surface=surface,
            class_points=class_points,
            class_table=class_table,
            filter=filter,
            events=events,
            snap=snap,
            tare=tare,
            tare_s=tare_s,
            tare_steady=tare_steady,
            tare_max_s=tare_max_s,
            retare_move=retare_move,
            cache_tol=cache_tol,
            backend=backend,
        )

    # -- properties -----------------------------------------------------------------------
    @property
    def backend(self) -> str:
        """``c`` (compiled kernel) or ``numpy``."""
        return self._kernel.name

    @property
    def n(self) -> int:
        return self._n

    @property
    def stats(self) -> SensorStats:
        dropped = self._nonfinite + self._bad_shape + self._bad_time
        return SensorStats(
            self._frames,
            self._frames - dropped - self._taring,
            self._nonfinite,
            self._bad_shape,
            self._bad_time,
            self._taring,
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
        return self._needs_tare

    @property
    def tare(self) -> FloatArray | None:
        """Rest torques in use (n,) [Nm], or None before the tare is known."""
        return None if self._needs_tare else self._buf.tare.copy()

    # -- state ------------------------------------------------------------------------------
    def set_tare(self, tau_rest: FloatArray, *, q: FloatArray | None = None) -> None:
        """Rest torques (n,) [Nm]: the mean torque at rest, without contact, in this posture
        (q (n,) [rad]; default: the posture of the next frame)."""
        self._q_tare[:] = np.nan if q is None else np.asarray(q, dtype=np.float64)
        tr = np.asarray(tau_rest, dtype=np.float64)
        if tr.shape != self._shape or not np.all(np.isfinite(tr)):
            raise ConfigError(
                f"tare must be {self._shape} finite rest torques [Nm], got shape {tr.shape}",
                field="tare",
            )
        self._buf.tare[:] = tr
        self._needs_tare = False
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
            self._needs_tare = True
            self._tare_sum[:] = 0.0
            self._tare_t0 = None
            self._tare_n = 0
            self._tare_frames.clear()
            self._tare_times.clear()
            self._tare_begin = None

    def reset(self) -> None:
        """Clear the filter and the touch state (e.g. after the stream went stale)."""
        self._buf.reset_filter()
        self._detector.reset()

    def close_touch(self, t: float) -> TouchEvent | None:
        """End a touch in progress now (stale or closed stream); None when not touching."""
        return self._detector.close(t, self._out[O_P : O_P + 3])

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
        if self._needs_tare:
            self._accumulate_tare(t)
            return None
        if self._legw_pending:
            self._set_leg_maps(self._rq.copy())
        rc = self._step()
        if rc:
            if rc == UT_STALE_CACHE:
                if self._q_tare[0] != self._q_tare[0]:  # NaN: the tare's posture is this one
                    self._q_tare[:] = self._rq
                if (
                    self.retare_move is not None
                    and self.spec.needs_tare
                    and float(np.max(np.abs(self._rq - self._q_tare))) > self.retare_move
                ):
                    # a new posture: its rest torques differ; tare again from this frame on
                    self.retare()
                    self.reset()
                    self._accumulate_tare(t)
                    return None
                if self._cache is not None:
                    self._cache.refresh(self._rq, self._buf)
                else:  # only watching the posture (retare_move)
                    self._buf.qcache[:] = self._rq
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
        # ContactEstimate(t, p, prob, link, region) without the frozen dataclass's __init__
        # (0.65 us of object.__setattr__ calls): the slot descriptors set the same fields
        if _FAST_ESTIMATE:
            est = _new_estimate(ContactEstimate)
            _set_t(est, t)
            _set_p(est, p)
            _set_prob(est, prob)
            _set_link(est, link)
            _set_region(est, region)
            _set_force(est, self._f_view.copy() if self._has_force else None)
            for setter, default in _CE_EXTRA:
                setter(est, default)
        else:  # pragma: no cover  (ContactEstimate changed its fields)
            est = ContactEstimate(
                t, p, prob, link, region, self._f_view.copy() if self._has_force else None
            )
        # most frames change nothing in the event state machine: skip the call then
        det = self._detector
        if det.touching:
            quiet = (
                prob >= self._ev_off
                and region == det.region
                and det._pending is None
                and det._cand is None
            )
        else:
            quiet = prob < self._ev_on and det._pending is None
        if not quiet:
            self.event = det.update(t, prob, region, p)
        return est

    def _accumulate_tare(self, t: float) -> None:
        if not (np.all(np.isfinite(self._rq)) and np.all(np.isfinite(self._rtau))):
            self._nonfinite += 1
            return
        self._t_last = t
        if self._tare_t0 is None:
            self._tare_t0 = t
            self._tare_n = 0
            self._q_tare[:] = self._rq
        if self._tare_begin is None:
            self._tare_begin = t
        self._tare_frames.append(self._rtau.copy())
        self._tare_times.append(t)
        self._tare_sum += self._rtau
        self._tare_n += 1
        self._taring += 1
        if t - self._tare_t0 < self.tare_s:
            return
        if (
            self.tare_steady is not None
            and self._tare_n >= _TARE_MIN_FRAMES
            and t - self._tare_begin < self.tare_max_s
            and self.tare_drift() > self.tare_steady * np.sqrt(4.0 / self._tare_n)
        ):
            # still settling: drop the first half of the window and go on
            h = self._tare_n // 2
            del self._tare_frames[:h]
            del self._tare_times[:h]
            w = np.asarray(self._tare_frames)
            self._tare_sum[:] = w.sum(axis=0)
            self._tare_n = len(w)
            self._tare_t0 = self._tare_times[0]
            self._q_tare[:] = self._rq
            self.tare_slides += 1
            return
        self.set_tare(self._tare_sum / self._tare_n, q=self._q_tare.copy())
        self._tare_frames.clear()
        self._tare_times.clear()
        self._tare_begin = None

    def tare_drift(self) -> float:
        """RMS over joints of (mean of the tare window's second half - its first half) / sigma:
        how much the torques moved during the window in noise units (white noise gives about
        sqrt(4 / frames)); 0 with fewer than 2 frames."""
        n = len(self._tare_frames)
        if n < 2:
            return 0.0
        w = np.asarray(self._tare_frames)
        h = n // 2
        sigma = self._tare_sigma if self._tare_sigma is not None else w.std(axis=0)
        d = (w[h:].mean(axis=0) - w[:h].mean(axis=0)) / np.maximum(sigma, 1e-3)
        return float(np.sqrt(np.mean(d**2)))

    # -- batches ----------------------------------------------------------------------------
    def batch(self, *, chunk: int = 2048) -> BatchEstimator:
        """A batch estimator on the same network (recorded datasets; unfiltered)."""
        return BatchEstimator(self.spec, robot=self.robot, chunk=chunk, backend=self.backend)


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
        for s in range(0, n_frames, self.chunk):
            e = min(s + self.chunk, n_frames)
            m = e - s
            grav = None
            if spec.needs_gravity and self.robot is not None:
                grav = np.array([self.robot.gravity_torques(qi) for qi in q[s:e]])
            x = self._x[:m]
            lib = self._lib
            if (
                spec.features == ("tau", "q")
                and lib is not None
                and tau.flags.c_contiguous
                and q.flags.c_contiguous
            ):
                n = spec.n_joints
                lib.ut_tau_q(
                    tau[s:e].ctypes.data,
                    q[s:e].ctypes.data,
                    m,
                    n,
                    self._scale64.ctypes.data,
                    self._offset64.ctypes.data,
                    x.ctypes.data,
                )
            else:
                x[:] = spec.features_batch(q[s:e], tau[s:e], tare=tare, gravity=grav)
                np.multiply(x, self._scale, out=x)
                np.add(x, self._offset, out=x)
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
                    zc = np.maximum(z_press[s:e], 1e-12)
                    prob[s:e] = 1.0 / (1.0 + (spec.detector.threshold / zc) ** spec.detector.slope)
                else:
                    t_tare = tare if np.ndim(tare) == 1 else np.asarray(tare)[s:e]
                    prob[s:e] = spec.detector.probability(tau[s:e], t_tare)
        self.force = f_out
        return p_out, prob


def _radius_prob(r: FloatArray, r0: float, r1: float) -> FloatArray:
    if r1 <= r0:
        out: FloatArray = (r > r0).astype(np.float64)
        return out
    pr: FloatArray = np.clip((r - r0) / (r1 - r0), 0.0, 1.0)
    return pr


# -- bundles ----------------------------------------------------------------------------------
def spec_from_bundle(b: Bundle) -> NetworkSpec:
    """The `NetworkSpec` of an MLP bundle (see `unitac.models.bundle` for the config)."""
    net = b.config.get("network")
    if not isinstance(net, dict):
        raise BundleError(
            f"bundle method {b.method!r} has no 'network'; valid methods: {list(LIVE_METHODS)}"
        )
    norm = b.config.get("normalization", {})
    scale = np.asarray(b.tensor(norm.get("scale", "in_scale")), dtype=np.float64).ravel()
    offset = np.asarray(b.tensor(norm.get("offset", "in_offset")), dtype=np.float64).ravel()
    trunk: list[tuple[Any, Any]] = []
    layers = net.get("layers", [])
    expect_relu = False
    for i, layer in enumerate(layers):
        kind = layer.get("kind")
        if kind == "linear":
            if expect_relu:
                raise BundleError(
                    f"network layer {i}: two linear layers without a ReLU between them"
                )
            trunk.append(
                (
                    np.asarray(b.tensor(layer["weight"]), dtype=np.float32),
                    np.asarray(b.tensor(layer["bias"]), dtype=np.float32),
                )
            )
            expect_relu = True
        elif kind == "relu":
            expect_relu = False
        elif kind == "dropout":
            continue
        else:
            raise BundleError(
                f"network layer {i}: unknown kind {kind!r}; valid: linear, relu, dropout"
            )
    if expect_relu:
        raise BundleError(
            "network: the trunk's last linear layer has no ReLU (the heads follow a ReLU)"
        )
    heads: list[Head] = []
    pscale, poff = np.ones(3), np.zeros(3)
    fscale, foff = np.ones(3), np.zeros(3)
    for name, hd in net.get("heads", {}).items():
        w = np.asarray(b.tensor(hd["weight"]), dtype=np.float32)
        bias = np.asarray(b.tensor(hd["bias"]), dtype=np.float32)
        heads.append(Head(str(name), w, bias))
        if name == "point" and "scale" in hd:
            pscale = np.asarray(b.tensor(hd["scale"]), dtype=np.float64).ravel()
            poff = np.asarray(b.tensor(hd["offset"]), dtype=np.float64).ravel()
        if name == "force" and "scale" in hd:
            fscale = np.asarray(b.tensor(hd["scale"]), dtype=np.float64).ravel()
            foff = np.asarray(b.tensor(hd["offset"]), dtype=np.float64).ravel()
    output = b.config.get("output")
    valid_outputs = ("point_zero", "point_contact", "point_detector", "classes")
    if output not in valid_outputs:
        raise BundleError(
            f"bundle output {output!r} is not a network output; valid: {list(valid_outputs)}"
        )
    kinds = [h.kind for h in heads]
    # the kernel picks the output rule from the heads present: keep only what `output` uses
    use = {
        "point_zero": ("point",),
        "point_contact": ("point", "contact"),
        "point_detector": ("point",),
        "classes": ("classes",),
    }[output]
    for k in use:
        if k not in kinds:
            raise BundleError(f"bundle output {output!r} needs head {k!r}; the network has {kinds}")
    heads = [h for h in heads if h.kind in use or h.kind == "force"]
    radius = (0.05, 0.05)
    if output == "point_zero":
        r = float(b.config.get("contact_radius", 0.05))
        radius = (r, r)
    detector: Detector | None = None
    det = b.config.get("detector")
    if det is not None:
        if det.get("kind", "tare_norm") != "tare_norm":
            raise BundleError(f"unknown detector kind {det.get('kind')!r}; valid: tare_norm")
        detector = Detector(
            np.asarray(b.tensor(det["sigma"]), dtype=np.float64).ravel(),
            float(det["threshold"]),
            float(det["slope"]),
            np.asarray(b.tensor(det["proj"]), dtype=np.float64) if det.get("proj") else None,
        )
    press = PressSpec.from_json(b.config["press"]) if b.config.get("press") else None
    return NetworkSpec(
        n_joints=len(b.joint_names),
        features=tuple(s["kind"] for s in b.features),
        in_scale=scale,
        in_offset=offset,
        trunk=tuple(trunk),
        heads=tuple(heads),
        point_scale=pscale,
        point_offset=poff,
        no_contact_radius=radius,
        detector=detector,
        press=press,
        force_scale=fscale,
        force_offset=foff,
    )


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
