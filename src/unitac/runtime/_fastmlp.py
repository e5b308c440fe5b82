"""The per-frame kernel: buffers, the compiled C backend and its numpy twin.

`_kernel.c` is compiled with the system C compiler (``cc``/``gcc``, ``-O3 -march=native``) the
first time it is needed and cached under ``$UNITAC_CACHE_DIR`` (default
``~/.cache/unitac/kernels``), keyed by the source, the flags and the machine. Without a compiler
the numpy backend runs the same maths (slower: tens of us a frame). ``UNITAC_KERNEL=numpy``
forces numpy, ``UNITAC_KERNEL=c`` makes a failed build an error.

Both backends read and write the same `KernelBuffers`; nothing here allocates per frame.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import UniTacError
from ..models.detector import detector_z
from ..types import FloatArray
from .filters import EmaReset, EmaWindow, FilterConfig, NoFilter, OneEuro
from .network import NetworkSpec
from .press import PS_COUNT, PS_HDR, press_step_numpy, state_size

_SRC = Path(__file__).with_name("_kernel.c")
_CFLAGS = (
    "-O3",
    "-march=native",
    "-fPIC",
    "-shared",
    "-std=c11",
    "-ffp-contract=fast",
    "-fno-math-errno",
)

# Layouts: keep in sync with _kernel.c
(I_N, I_NIN, I_NLAYERS, I_FILTER, I_WINDOW, I_NCLOUD, I_NCLASS, I_OFF_POINT, I_OFF_CONTACT,
 I_OFF_CLASS, I_CACHE, I_GRAV, I_DET, I_PRESS, I_OFF_FORCE, I_DIMS) = range(16)  # fmt: skip
(D_ALPHA, D_BW, D_R0, D_R1, D_ON, D_OFF, D_MINCUT, D_BETA, D_DCUT, D_TOL) = range(10)  # fmt: skip
D_PSCALE = 10
D_POFF = 13
D_DTHR, D_DSLOPE, D_PSMOOTH, D_PRESETK, D_PMAX = 16, 17, 18, 19, 20
D_FSCALE = 21
D_FOFF = 24
D_DROWS = 27
D_PREL, D_PDROP, D_PRING, D_PRINGS, D_PSETTLE = 28, 29, 30, 31, 32
D_COUNT = 33
S_COUNT, S_POS, S_ZSUM, S_EDGE, S_TPREV, S_HAVE = range(6)
S_SUM, S_XPREV, S_DXPREV, S_RING = 8, 12, 16, 20
O_P, O_PROB, O_RAWP, O_RAWPROB, O_IDX, O_DIST, O_CLASS = 0, 3, 4, 7, 8, 9, 10
O_FORCE, O_Z, O_PRESSN, O_COUNT = 11, 14, 15, 16
K_Q, K_TAU, K_TAU_MINUS_GRAVITY, K_TAU_MINUS_TARE, K_TARE_NORM, K_TARE_UNIT, K_LEGW = range(7)
(P_INTS, P_DBL, P_STATE, P_RAW, P_OUT, P_INKIND, P_INJ, P_INSCALE, P_INOFF, P_TARE, P_QCACHE,
 P_G0, P_GJAC, P_GRAV, P_CLOUD, P_MARKERS, P_H0, P_H1, P_CLOUDSOA, P_SIGMA, P_PRESS, P_LEGW,
 P_DPROJ, P_LAYERS) = range(24)  # fmt: skip

UT_OK, UT_NONFINITE, UT_STALE_CACHE = 0, 1, 2
FILTER_CODE = {"none": 0, "ema": 1, "ema-reset": 2, "one-euro": 3}

F32 = NDArray[np.float32]
I64 = NDArray[np.int64]


class KernelBuffers:
    """Every array the kernel reads or writes, allocated once.

    raw: (2n + 1,) = q [rad], tau [Nm], t [s] of the frame being processed; out: see O_*;
    cloud: (m, 3) surface points in the base frame [m] at posture qcache; markers: (C - 1, 3)
    marker positions for a classification head; tare (n,) [Nm]; g0 (n,), gjac (n, n): g(q) and
    dg/dq at qcache.
    """

    def __init__(
        self,
        spec: NetworkSpec,
        *,
        filter_cfg: FilterConfig,
        n_cloud: int,
        cache_tol: float,
    ) -> None:
        n = spec.n_joints
        self.spec = spec
        self.n = n
        w_last, b_last, offsets = spec.last_layer()
        layers = [*spec.trunk, (w_last, b_last)]
        packed = pack_layers(layers)
        dims = [spec.in_dim] + [int(b.shape[0]) for _, b in packed]
        self.uses_cache = (
            n_cloud > 0 or spec.needs_gravity or ("classes" in offsets and "point" not in offsets)
        )
        window = filter_cfg.window if isinstance(filter_cfg, (EmaWindow, EmaReset)) else 1
        self.ints: I64 = _int_params(
            spec,
            filter_cfg,
            offsets,
            dims,
            n_cloud=n_cloud,
            window=window,
            uses_cache=self.uses_cache,
        )
        self.dbl: FloatArray = _double_params(spec, filter_cfg, cache_tol=cache_tol)
        #: per-joint detector scale sigma (n,) [Nm]; detector subspace projection (first
        #: dbl[D_DROWS] rows; none: per joint) [1/Nm]
        self.sigma, self.dproj = _detector_arrays(spec)
        #: press state (its layout: `unitac.runtime.press`, the PS_* indices)
        self.press: FloatArray = np.zeros(state_size(n))
        #: leg wrench maps: L (6, n), B (6, n), q_ref (n): wrench = L (tau - tare) + B (q - q_ref)
        self.legw: FloatArray = np.zeros(13 * n)

        self.state: FloatArray = np.zeros(S_RING + 4 * window)
        self.raw: FloatArray = np.zeros(2 * n + 1)
        self.out: FloatArray = np.zeros(O_COUNT)
        kinds, joints = spec.input_columns()
        self.inkind: I64 = np.ascontiguousarray(kinds)
        self.inj: I64 = np.ascontiguousarray(joints)
        self.inscale: FloatArray = np.ascontiguousarray(spec.in_scale, dtype=np.float64)
        self.inoff: FloatArray = np.ascontiguousarray(spec.in_offset, dtype=np.float64)
        self.tare: FloatArray = np.zeros(n)
        self.qcache: FloatArray = np.full(n, np.inf if self.uses_cache else 0.0)
        self.g0: FloatArray = np.zeros(n)
        self.gjac: FloatArray = np.zeros((n, n))
        self.grav: FloatArray = np.zeros(n)
        self.cloud: FloatArray = np.zeros((max(n_cloud, 1), 3))
        #: the cloud as x[], y[], z[] rows padded to a multiple of 8 (the C kernel's layout)
        self.cloud_soa: FloatArray = np.full((3, max(-(-n_cloud // 8) * 8, 8)), 1e300)
        self.markers: FloatArray = np.zeros((max(spec.n_classes - 1, 1), 3))
        width = max(dims)
        self.h0: F32 = np.zeros(width, dtype=np.float32)
        self.h1: F32 = np.zeros(width, dtype=np.float32)
        # numpy backend: (in, out) float32, unpadded; C backend: `packed`
        self.weights_t: list[F32] = [np.ascontiguousarray(w.T, dtype=np.float32) for w, _ in layers]
        self.biases: list[F32] = [np.ascontiguousarray(b, dtype=np.float32) for _, b in layers]
        self.packed = packed
        self.offsets = offsets

    def arrays(self) -> list[np.ndarray]:
        """The arrays in P_* order (then W0, b0, W1, b1, ...)."""
        out: list[np.ndarray] = [
            self.ints, self.dbl, self.state, self.raw, self.out, self.inkind, self.inj,
            self.inscale, self.inoff, self.tare, self.qcache, self.g0, self.gjac, self.grav,
            self.cloud, self.markers, self.h0, self.h1, self.cloud_soa, self.sigma, self.press,
            self.legw, self.dproj,
        ]  # fmt: skip
        for w, b in self.packed:
            out += [w, b]
        return out

    def set_cloud(self, points: FloatArray) -> None:
        """Surface points in the base frame (m, 3) [m], into both layouts."""
        m = points.shape[0]
        self.cloud[:m] = points
        self.cloud_soa[:, :m] = points.T

    @property
    def det_proj(self) -> FloatArray | None:
        """The detector's subspace projection (k, n) [1/Nm], None for the per-joint score."""
        k = int(self.dbl[D_DROWS])
        return self.dproj[:k] if k > 0 else None

    def reset_filter(self) -> None:
        """Clear the output filter and the press state (a new stream)."""
        self.state[:] = 0.0
        self.press[:] = 0.0


def _int_params(
    spec: NetworkSpec,
    filter_cfg: FilterConfig,
    offsets: dict[str, int],
    dims: list[int],
    *,
    n_cloud: int,
    window: int,
    uses_cache: bool,
) -> I64:
    """The kernel's integer parameters (see I_*): sizes, head offsets, flags, layer widths."""
    ints: I64 = np.zeros(I_DIMS + len(dims), dtype=np.int64)
    ints[I_N] = spec.n_joints
    ints[I_NIN] = spec.in_dim
    ints[I_NLAYERS] = len(dims) - 1
    ints[I_FILTER] = FILTER_CODE[filter_cfg.name]
    ints[I_WINDOW] = window
    ints[I_NCLOUD] = n_cloud
    ints[I_NCLASS] = spec.n_classes
    ints[I_OFF_POINT] = offsets.get("point", -1)
    ints[I_OFF_CONTACT] = offsets.get("contact", -1)
    ints[I_OFF_CLASS] = offsets.get("classes", -1)
    ints[I_CACHE] = int(uses_cache)
    ints[I_GRAV] = int(spec.needs_gravity)
    ints[I_DET] = int(spec.detector is not None)
    ints[I_PRESS] = int(spec.press is not None)
    ints[I_OFF_FORCE] = offsets.get("force", -1)
    ints[I_DIMS:] = dims
    return ints


def _double_params(spec: NetworkSpec, filter_cfg: FilterConfig, *, cache_tol: float) -> FloatArray:
    """The kernel's float parameters (see D_*): filter, radius rule, cache tolerance [rad],
    output scales and offsets, detector and press settings."""
    dbl: FloatArray = np.zeros(D_COUNT)
    if isinstance(filter_cfg, (EmaWindow, EmaReset)):
        dbl[D_ALPHA] = filter_cfg.alpha
        dbl[D_BW] = (1.0 - filter_cfg.alpha) ** filter_cfg.window
    if isinstance(filter_cfg, EmaReset):
        dbl[D_ON] = filter_cfg.on
        dbl[D_OFF] = filter_cfg.off
    if isinstance(filter_cfg, OneEuro):
        dbl[D_MINCUT] = filter_cfg.min_cutoff
        dbl[D_BETA] = filter_cfg.beta
        dbl[D_DCUT] = filter_cfg.d_cutoff
    dbl[D_R0], dbl[D_R1] = spec.no_contact_radius
    dbl[D_TOL] = cache_tol
    dbl[D_PSCALE : D_PSCALE + 3] = spec.point_scale
    dbl[D_POFF : D_POFF + 3] = spec.point_offset
    if spec.detector is not None:
        if spec.detector.proj is not None:
            dbl[D_DROWS] = float(spec.detector.proj.shape[0])
        dbl[D_DTHR] = spec.detector.threshold
        dbl[D_DSLOPE] = spec.detector.slope
    if spec.press is not None:
        dbl[D_PSMOOTH] = spec.press.smooth_s
        dbl[D_PRESETK] = spec.press.reset_k
        dbl[D_PMAX] = float(spec.press.max_frames)
        dbl[D_PREL] = spec.press.release
        dbl[D_PDROP] = spec.press.drop
        dbl[D_PRING] = spec.press.ring
        dbl[D_PRINGS] = spec.press.ring_s
        dbl[D_PSETTLE] = spec.press.settle_s
    dbl[D_FSCALE : D_FSCALE + 3] = spec.force_scale
    dbl[D_FOFF : D_FOFF + 3] = spec.force_offset
    return dbl


def _detector_arrays(spec: NetworkSpec) -> tuple[FloatArray, FloatArray]:
    """The detector's per-joint sigma (n,) [Nm] (ones without a detector) and its subspace
    projection padded to (n, n) [1/Nm] (zeros without one)."""
    n = spec.n_joints
    sigma: FloatArray = np.ones(n)
    dproj: FloatArray = np.zeros((n, n))
    if spec.detector is not None:
        sigma[:] = spec.detector.sigma
        if spec.detector.proj is not None:
            dproj[: spec.detector.proj.shape[0]] = spec.detector.proj
    return sigma, dproj


def panel_width(dout_padded: int) -> int:
    """Outputs per weight panel of the C kernel (see ``dense`` in _kernel.c)."""
    return 64 if dout_padded % 64 == 0 else 16


def pack_layers(layers: list[tuple[F32, F32]]) -> list[tuple[F32, F32]]:
    """Weights (out, in) and biases (out,) -> the C kernel's panels and padded biases.

    Outputs are padded with zero rows to a multiple of 16, and each layer's inputs to the
    previous layer's padded outputs (zero columns), so padded units are 0 and skipped.
    """
    out: list[tuple[F32, F32]] = []
    din_pad = int(layers[0][0].shape[1])
    for w, b in layers:
        dout, din = int(w.shape[0]), int(w.shape[1])
        dpad = -(-dout // 16) * 16
        pw = panel_width(dpad)
        full = np.zeros((dpad, din_pad), dtype=np.float32)
        full[:dout, :din] = w
        # panel p, input i, lane k  <-  W[p * pw + k, i]
        panels = full.reshape(dpad // pw, pw, din_pad).transpose(0, 2, 1)
        bias = np.zeros(dpad, dtype=np.float32)
        bias[:dout] = b
        out.append((np.ascontiguousarray(panels).reshape(-1), bias))
        din_pad = dpad
    return out


# -- C backend ---------------------------------------------------------------------------------
_LIB_LOCK = threading.Lock()
_LIB: ctypes.CDLL | None = None
_LIB_ERROR: str | None = None


def _cache_dir() -> Path:
    env = os.environ.get("UNITAC_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "unitac" / "kernels"


def _machine_key() -> str:
    flags = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                flags = line
                break
    except OSError:
        pass
    return f"{platform.machine()}|{platform.processor()}|{flags}"


def find_compiler() -> str | None:
    for name in (os.environ.get("CC", ""), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return name
    return None


def build_library(*, force: bool = False) -> Path:
    """Compile `_kernel.c` into the cache (once) and return the shared library's path.

    Raises UniTacError naming the compiler and its message when the build fails.
    """
    cc = find_compiler()
    if cc is None:
        raise UniTacError(
            "no C compiler found (tried $CC, cc, gcc, clang); the numpy kernel runs instead"
        )
    src = _SRC.read_bytes()
    key = hashlib.sha256(
        src + " ".join(_CFLAGS).encode() + cc.encode() + _machine_key().encode()
    ).hexdigest()[:16]
    suffix = ".dylib" if sys.platform == "darwin" else ".so"
    out = _cache_dir() / f"unitac_kernel_{key}{suffix}"
    if out.exists() and not force:
        return out
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only home: build into the temporary folder instead
        out = Path(tempfile.gettempdir()) / f"unitac-kernels-{os.getuid()}" / out.name
        if out.exists() and not force:
            return out
        out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".kernel.", suffix=suffix, dir=out.parent)
    os.close(fd)
    try:
        res = subprocess.run(
            [cc, *_CFLAGS, str(_SRC), "-o", tmp, "-lm"],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        if res.returncode != 0:
            msg = (res.stderr or res.stdout).strip().splitlines()
            raise UniTacError(
                f"compiling {_SRC.name} with {cc} failed: {msg[0] if msg else res.returncode}"
            )
        os.replace(tmp, out)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return out


def load_library() -> ctypes.CDLL | None:
    """The compiled kernel, or None (reason in `library_error()`) when it cannot be built."""
    global _LIB, _LIB_ERROR
    with _LIB_LOCK:
        if _LIB is not None or _LIB_ERROR is not None:
            return _LIB
        try:
            lib = ctypes.CDLL(str(build_library()))
            for fn in (lib.ut_step, lib.ut_project):
                fn.argtypes = [ctypes.c_void_p]
                fn.restype = ctypes.c_int
            vp, i64 = ctypes.c_void_p, ctypes.c_int64
            lib.ut_bias_act.argtypes = [vp, vp, i64, i64, i64]
            lib.ut_bias_act.restype = ctypes.c_int
            lib.ut_tau_q.argtypes = [vp, vp, i64, i64, vp, vp, vp]
            lib.ut_tau_q.restype = ctypes.c_int
            lib.ut_press_batch.argtypes = [vp, vp, vp, vp, i64, i64, vp, vp, vp, vp, vp, vp]
            lib.ut_press_batch.restype = ctypes.c_int
            _LIB = lib
        except (UniTacError, OSError, subprocess.SubprocessError) as e:
            _LIB_ERROR = str(e)
        return _LIB


def library_error() -> str | None:
    return _LIB_ERROR


class CKernel:
    """The compiled kernel over `KernelBuffers`."""

    name = "c"

    def __init__(self, buf: KernelBuffers, lib: ctypes.CDLL) -> None:
        self.buf = buf
        self._keep = buf.arrays()
        for a in self._keep:
            if not a.flags.c_contiguous:
                raise UniTacError("kernel buffers must be C-contiguous")
        self._ptrs = (ctypes.c_void_p * len(self._keep))(*[a.ctypes.data for a in self._keep])
        self._addr = ctypes.addressof(self._ptrs)
        self._step = lib.ut_step
        self._project = lib.ut_project
        #: zero-argument step returning the kernel's code: the ctypes call with its argument bound
        self.step_fn: Callable[[], int] = functools.partial(self._step, self._addr)

    def step(self) -> int:
        return int(self._step(self._addr))

    def project(self) -> int:
        return int(self._project(self._addr))


class NumpyKernel:
    """The same maths as `_kernel.c` in numpy (used without a C compiler, and to test it)."""

    name = "numpy"

    def __init__(self, buf: KernelBuffers) -> None:
        self.buf = buf
        self.step_fn: Callable[[], int] = self.step

    def project(self) -> int:
        b = self.buf
        m = int(b.ints[I_NCLOUD])
        if m == 0:
            b.out[O_IDX] = -1.0
            b.out[O_DIST] = np.inf
            return UT_OK
        d2 = np.sum((b.cloud[:m] - b.out[O_P : O_P + 3]) ** 2, axis=1)
        k = int(np.argmin(d2))
        b.out[O_IDX] = float(k)
        b.out[O_DIST] = float(np.sqrt(d2[k]))
        return UT_OK

    def step(self) -> int:
        """One frame from `KernelBuffers.raw` into `KernelBuffers.out`; a UT_* code."""
        b = self.buf
        n = b.n
        raw = b.raw
        if not np.all(np.isfinite(raw)):
            return UT_NONFINITE
        q, tau, t = raw[:n], raw[n : 2 * n], float(raw[2 * n])
        if b.ints[I_CACHE] and np.any(np.abs(q - b.qcache) > b.dbl[D_TOL]):
            return UT_STALE_CACHE
        if b.ints[I_GRAV]:
            b.grav[:] = b.g0 + b.gjac @ (q - b.qcache)
        zdet = -1.0
        if b.ints[I_PRESS] and b.spec.press is not None:
            zdet = press_step_numpy(
                b.press, tau, b.tare, b.sigma, t, float(b.dbl[D_DTHR]), b.spec.press, b.det_proj
            )
            tau = b.press[PS_HDR + 2 * n :]
            b.out[O_PRESSN] = b.press[PS_COUNT]
        y = self._forward(self._inputs(q, tau))
        v = self._decode(y, tau, zdet)
        self._filter(v, t)
        return self.project()

    def _inputs(self, q: FloatArray, tau: FloatArray) -> FloatArray:
        """The network's raw input columns (see K_*) from q (n,) [rad] and tau (n,) [Nm]."""
        b = self.buf
        n = b.n
        vals = np.empty(b.inkind.shape[0])
        for code, src in (
            (K_Q, q),
            (K_TAU, tau),
            (K_TAU_MINUS_GRAVITY, tau - b.grav),
            (K_TAU_MINUS_TARE, tau - b.tare),
        ):
            sel = b.inkind == code
            vals[sel] = src[b.inj[sel]]
        tnorm = float(np.linalg.norm(tau - b.tare))
        vals[b.inkind == K_TARE_NORM] = tnorm
        sel = b.inkind == K_TARE_UNIT
        vals[sel] = (tau - b.tare)[b.inj[sel]] / max(tnorm, 0.01)
        sel = b.inkind == K_LEGW
        if np.any(sel):
            lw = b.legw[: 6 * n].reshape(6, n)
            lb = b.legw[6 * n : 12 * n].reshape(6, n)
            wr = lw @ (tau - b.tare) + lb @ (q - b.legw[12 * n :])
            vals[sel] = wr[b.inj[sel]]
        return vals

    def _forward(self, vals: FloatArray) -> FloatArray:
        """The normalised inputs through the float32 MLP: the fused heads' outputs, float64."""
        b = self.buf
        h = (vals * b.inscale + b.inoff).astype(np.float32)
        nl = len(b.weights_t)
        for i, (w, bias) in enumerate(zip(b.weights_t, b.biases, strict=True)):
            h = h @ w + bias
            if i + 1 < nl:
                h = np.maximum(h, np.float32(0.0))
        y: FloatArray = h.astype(np.float64)
        return y

    def _decode(self, y: FloatArray, tau: FloatArray, zdet: float) -> FloatArray:
        """Heads -> the unfiltered estimate v = (point (3,) [m], probability); also writes the
        raw estimate, force [N], class and detector score into `KernelBuffers.out`.

        tau: the torques the features used (n,) [Nm]; zdet: the press step's detector score
        (< 0: none, computed here).
        """
        b = self.buf
        v = np.zeros(4)
        op, oc, ok = int(b.ints[I_OFF_POINT]), int(b.ints[I_OFF_CONTACT]), int(b.ints[I_OFF_CLASS])
        nc = int(b.ints[I_NCLASS])
        best, p_none = -1, 1.0
        if ok >= 0 and nc > 1:
            z = y[ok : ok + nc]
            e = np.exp(z - z.max())
            p_none = float(e[0] / e.sum())
            best = 1 + int(np.argmax(z[1:]))
        if op >= 0:
            v[:3] = y[op : op + 3] * b.dbl[D_PSCALE : D_PSCALE + 3] + b.dbl[D_POFF : D_POFF + 3]
        elif best >= 1:
            v[:3] = b.markers[best - 1]
        if oc >= 0:
            v[3] = 0.5 * (1.0 + np.tanh(0.5 * y[oc]))
        elif ok >= 0 and nc > 1:
            v[3] = 1.0 - p_none
        else:
            r = float(np.linalg.norm(v[:3]))
            if b.dbl[D_R1] <= b.dbl[D_R0]:
                v[3] = 1.0 if r > b.dbl[D_R0] else 0.0
            else:
                v[3] = min(max((r - b.dbl[D_R0]) / (b.dbl[D_R1] - b.dbl[D_R0]), 0.0), 1.0)
        if b.ints[I_DET]:
            zd = zdet if zdet >= 0.0 else float(detector_z(tau - b.tare, b.sigma, b.det_proj)[0])
            b.out[O_Z] = zd
            zd = max(zd, 1e-12)
            v[3] = 1.0 / (1.0 + (b.dbl[D_DTHR] / zd) ** b.dbl[D_DSLOPE])
        b.out[O_RAWP : O_RAWP + 4] = v
        of = int(b.ints[I_OFF_FORCE])
        if of >= 0:
            b.out[O_FORCE : O_FORCE + 3] = (
                y[of : of + 3] * b.dbl[D_FSCALE : D_FSCALE + 3] + b.dbl[D_FOFF : D_FOFF + 3]
            )
        b.out[O_CLASS] = float((0 if p_none >= 0.5 else best) if ok >= 0 else -1)
        return v

    def _filter(self, v: FloatArray, t: float) -> None:
        """The output filter over v (4,) at time t [s] into out[O_P : O_P + 4]."""
        fk = int(self.buf.ints[I_FILTER])
        if fk in (1, 2):
            self._ema_window(v, reset=fk == 2)
        elif fk == 3:
            self._one_euro(v, t)
        else:
            self.buf.out[O_P : O_P + 4] = v

    def _ema_window(self, v: FloatArray, *, reset: bool) -> None:
        """Windowed EMA (reset: restarted when the probability crosses the on/off edges)."""
        b = self.buf
        st = b.state
        w_len = int(b.ints[I_WINDOW])
        beta = 1.0 - b.dbl[D_ALPHA]
        if reset:
            was = st[S_EDGE] != 0.0
            now = v[3] > b.dbl[D_OFF] if was else v[3] >= b.dbl[D_ON]
            if now != was:
                st[S_EDGE] = float(now)
                st[S_COUNT] = 0.0
                st[S_ZSUM] = 0.0
                st[S_SUM : S_SUM + 4] = 0.0
        cnt, pos = int(st[S_COUNT]), int(st[S_POS])
        ring = st[S_RING:].reshape(w_len, 4)
        if cnt < w_len:
            st[S_SUM : S_SUM + 4] = beta * st[S_SUM : S_SUM + 4] + v
            st[S_ZSUM] = beta * st[S_ZSUM] + 1.0
            st[S_COUNT] = cnt + 1
        else:
            st[S_SUM : S_SUM + 4] = beta * st[S_SUM : S_SUM + 4] + v - b.dbl[D_BW] * ring[pos]
        ring[pos] = v
        st[S_POS] = (pos + 1) % w_len
        b.out[O_P : O_P + 4] = st[S_SUM : S_SUM + 4] / st[S_ZSUM]

    def _one_euro(self, v: FloatArray, t: float) -> None:
        """One-euro filter (restarted when time does not advance)."""
        b = self.buf
        st = b.state
        if st[S_HAVE] == 0.0 or not t > st[S_TPREV]:
            st[S_XPREV : S_XPREV + 4] = v
            st[S_DXPREV : S_DXPREV + 4] = 0.0
            st[S_HAVE] = 1.0
        else:
            dt = t - st[S_TPREV]
            ad = _alpha(b.dbl[D_DCUT], dt)
            xp = st[S_XPREV : S_XPREV + 4]
            dxh = ad * (v - xp) / dt + (1.0 - ad) * st[S_DXPREV : S_DXPREV + 4]
            a = _alpha_v(b.dbl[D_MINCUT] + b.dbl[D_BETA] * np.abs(dxh), dt)
            st[S_XPREV : S_XPREV + 4] = a * v + (1.0 - a) * xp
            st[S_DXPREV : S_DXPREV + 4] = dxh
        st[S_TPREV] = t
        b.out[O_P : O_P + 4] = st[S_XPREV : S_XPREV + 4]


def _alpha(cutoff: float, dt: float) -> float:
    return 1.0 / (1.0 + 1.0 / (2.0 * np.pi * cutoff) / dt)


def _alpha_v(cutoff: FloatArray, dt: float) -> FloatArray:
    out: FloatArray = 1.0 / (1.0 + 1.0 / (2.0 * np.pi * cutoff) / dt)
    return out


def make_kernel(buf: KernelBuffers, *, backend: str = "auto") -> CKernel | NumpyKernel:
    """The fastest kernel there is: backend ``auto`` (C if it builds, else numpy), ``c``, ``numpy``.

    The environment variable UNITAC_KERNEL overrides ``auto``.
    """
    if backend == "auto":
        backend = os.environ.get("UNITAC_KERNEL", "auto") or "auto"
    if backend not in ("auto", "c", "numpy"):
        raise UniTacError(f"unknown kernel backend {backend!r}; valid backends: auto, c, numpy")
    if backend == "numpy":
        return NumpyKernel(buf)
    lib = load_library()
    if lib is None:
        if backend == "c":
            raise UniTacError(
                f"kernel backend 'c' was asked for but cannot be built: {library_error()}"
            )
        return NumpyKernel(buf)
    return CKernel(buf, lib)


__all__ = ["CKernel", "KernelBuffers", "NoFilter", "NumpyKernel", "make_kernel"]
