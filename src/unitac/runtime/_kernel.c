/* UniTac live-estimator kernel: one frame, end to end except touch events.
 *
 *   raw [q (n), tau (n), t]  ->  checks (finite)  ->  inputs (pick, subtract tare/offset, scale,
 *   shift, optional clip)  ->  MLP (float32, ReLU hidden layers)  ->  heads (point, contact
 *   probability)  ->  filter (windowed EMA / EMA with edge reset / one-euro / none)  ->  nearest
 *   surface point (when the posture cache is fresh).
 *
 * Python (`unitac.runtime._fastmlp`) owns every buffer; this file only reads and writes them.
 * The numpy backend in `_fastmlp.py` implements the same steps; tests compare the two.
 * Compiled on first use with the system C compiler; no Python headers needed (ctypes).
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

/* ints[] layout (int64) -- keep in sync with _fastmlp.py */
enum {
    I_N = 0,        /* joints n */
    I_NIN,          /* network inputs */
    I_NLAYERS,      /* dense layers L (the last one holds every head, concatenated) */
    I_FILTER,       /* 0 none, 1 ema window, 2 ema window + edge reset, 3 one-euro */
    I_WINDOW,       /* ema window length */
    I_NCLOUD,       /* surface points (0: no projection) */
    I_NCLASS,       /* classes of the classification head (0: none) */
    I_OFF_POINT,    /* offset of the point head in the last layer (-1: none) */
    I_OFF_CONTACT,  /* offset of the contact logit (-1: none) */
    I_OFF_CLASS,    /* offset of the class logits (-1: none) */
    I_CACHE,        /* 1: posture cache in use (surface cloud, gravity, marker positions) */
    I_GRAV,         /* 1: some input needs g(q) */
    I_DET,          /* 1: contact probability from the tare-norm detector (overrides the heads') */
    I_PRESS,        /* 1: inputs from the press torque (see press_step), detector on its smoothed z */
    I_OFF_FORCE,    /* offset of the force head in the last layer (-1: none) */
    I_DIMS          /* dims[0..L] follow: inputs, then each layer's padded outputs */
};

/* dbl[] layout (float64 parameters) */
enum {
    D_ALPHA = 0,    /* ema smoothing factor */
    D_BW,           /* (1 - alpha)^window */
    D_R0, D_R1,     /* point-only head: prob = clip((|p| - r0) / (r1 - r0), 0, 1); r1 <= r0: |p| > r0 */
    D_ON, D_OFF,    /* edge-reset hysteresis on the raw probability */
    D_MINCUT, D_BETA, D_DCUT, /* one-euro: min cutoff [Hz], speed coefficient, derivative cutoff [Hz] */
    D_TOL,          /* posture cache tolerance, max |q - q_cache| [rad] */
    D_PSCALE,       /* 3: point de-normalisation p = y * scale + offset */
    D_POFF = D_PSCALE + 3,
    D_DTHR = D_POFF + 3, /* detector: p = 1 / (1 + (threshold / z)^slope) */
    D_DSLOPE,
    D_PSMOOTH,      /* press: smoothing time constant of the tared torque [s] (0: none) */
    D_PRESETK,      /* press: restart when the frame departs from the mean by this (noise units) */
    D_PMAX,         /* press: most frames in the mean (0: no limit) */
    D_FSCALE,       /* 3: force de-normalisation f = y * scale + offset [N] */
    D_FOFF = D_FSCALE + 3,
    D_DROWS = D_FOFF + 3, /* detector: rows k of the subspace projection (0: per joint, sigma) */
    D_PREL,         /* press: it goes on while z > D_PREL * threshold (hysteresis; 1: none) */
    D_PDROP,        /* press: it ends when smooth along the mean < D_PDROP * the mean (0: off) */
    D_PRING, D_PRINGS, /* press: onset above D_PRING * last peak * exp(-dt / D_PRINGS) */
    D_PSETTLE,      /* press: a frame s after the mean's start weighs 1 - exp(-s / this) (0: 1) */
    D_COUNT
};

/* state[] layout (float64): filter state */
enum {
    S_COUNT = 0, S_POS, S_ZSUM, S_EDGE, S_TPREV, S_HAVE,
    S_SUM = 8,      /* 4 */
    S_XPREV = 12,   /* one-euro: filtered values, 4 */
    S_DXPREV = 16,  /* one-euro: filtered derivatives, 4 */
    S_RING = 20     /* window * 4 */
};

/* out[] layout (float64) */
enum {
    O_P = 0,        /* filtered point, 3 [m] */
    O_PROB = 3,     /* filtered contact probability */
    O_RAWP = 4,     /* unfiltered point, 3 */
    O_RAWPROB = 7,
    O_IDX = 8,      /* nearest surface point index (-1: none) */
    O_DIST = 9,     /* its distance [m] */
    O_CLASS = 10,   /* arg-max class (classification head), -1 otherwise */
    O_FORCE = 11,   /* force head: force on the robot at the contact, base frame, 3 [N] */
    O_Z = 14,       /* detector score z of this frame (smoothed when I_PRESS) */
    O_PRESSN = 15,  /* frames in the press mean (0: not in a press) */
    O_COUNT = 16
};

/* input kinds (P_INKIND) */
enum { K_Q = 0, K_TAU, K_TAU_MINUS_GRAVITY, K_TAU_MINUS_TARE, K_TARE_NORM, K_TARE_UNIT, K_LEGW };

/* ptrs[] layout */
enum {
    P_INTS = 0, P_DBL, P_STATE, P_RAW, P_OUT,
    P_INKIND,       /* int64 (nin) */
    P_INJ,          /* int64 (nin): joint index */
    P_INSCALE,      /* double (nin): x_n = x * scale + offset */
    P_INOFF,        /* double (nin) */
    P_TARE,         /* double (n): rest torques [Nm] */
    P_QCACHE,       /* double (n): posture of the cache [rad] */
    P_G0,           /* double (n): g(q_cache) [Nm] */
    P_GJAC,         /* double (n, n): dg/dq at q_cache [Nm/rad] */
    P_GRAV,         /* double (n) scratch: g(q) */
    P_CLOUD,        /* double (ncloud, 3): surface points in the base frame [m] */
    P_MARKERS,      /* double (nclass - 1, 3): marker k at row k - 1, base frame [m] */
    P_H0, P_H1,     /* float scratch (max dim) */
    P_CLOUDSOA,     /* double (3, mpad): the cloud as x[], y[], z[], padded to a multiple of 8
                       with 1e300 (never nearest) */
    P_SIGMA,        /* double (n): detector noise per joint [Nm] */
    P_PRESS,        /* double (PS_HDR + 3n): press state, see press_step */
    P_LEGW,         /* double (13n): leg wrench maps L (6, n), B (6, n) and their posture q_ref (n):
                       wrench = L (tau - tare) + B (q - q_ref) */
    P_DPROJ,        /* double (n, n): detector subspace projection, first D_DROWS rows [1/Nm] */
    P_LAYERS        /* then W0, b0, W1, b1, ...: W packed (see dense), b padded, float32 */
};

#define UT_OK 0
#define UT_NONFINITE 1
#define UT_STALE_CACHE 2

/* y = W x + b for one frame. W is packed in panels of PW outputs: panel p holds
 * W[p*PW + k, i] at p*din*PW + i*PW + k (contiguous over i, so the panel streams from cache
 * while PW accumulators stay in registers). PW = 64 when dout is a multiple of 64, else 16;
 * dout is padded to a multiple of 16 with zero rows. Inputs that are exactly 0 (ReLU) are skipped:
 * about half of the hidden units, half of the weight traffic. */
typedef float v16 __attribute__((vector_size(64)));
static inline v16 ld16(const float *p) { v16 v; memcpy(&v, p, sizeof v); return v; }
static inline void st16(float *p, v16 v) { memcpy(p, &v, sizeof v); }

#define UT_MAX_DIN 4096

static void dense(const float *restrict x, int din, const float *restrict wp,
                  const float *restrict b, int dout, float *restrict y) {
    /* the inputs that are not 0, listed without branches (a branch per input mispredicts about
     * half the time on ReLU outputs) */
    int32_t nz[UT_MAX_DIN];
    int n = 0;
    if (din <= UT_MAX_DIN) {
        for (int i = 0; i < din; ++i) {
            nz[n] = i;
            n += x[i] != 0.0f;
        }
    }
    const int sparse = din <= UT_MAX_DIN;
    const int cnt = sparse ? n : din;
    if (dout % 64 == 0) {
        for (int j0 = 0; j0 < dout; j0 += 64) {
            const float *restrict p = wp + (int64_t)j0 * din;
            v16 a0 = ld16(b + j0), a1 = ld16(b + j0 + 16), a2 = ld16(b + j0 + 32), a3 = ld16(b + j0 + 48);
            for (int k = 0; k < cnt; ++k) {
                const int i = sparse ? nz[k] : k;
                const float xi = x[i];
                const float *restrict r = p + (int64_t)i * 64;
                const v16 xv = {xi, xi, xi, xi, xi, xi, xi, xi, xi, xi, xi, xi, xi, xi, xi, xi};
                a0 += xv * ld16(r);
                a1 += xv * ld16(r + 16);
                a2 += xv * ld16(r + 32);
                a3 += xv * ld16(r + 48);
            }
            st16(y + j0, a0);
            st16(y + j0 + 16, a1);
            st16(y + j0 + 32, a2);
            st16(y + j0 + 48, a3);
        }
    } else {
        for (int j0 = 0; j0 < dout; j0 += 16) {
            const float *restrict p = wp + (int64_t)j0 * din;
            v16 a0 = ld16(b + j0);
            for (int k = 0; k < cnt; ++k) {
                const int i = sparse ? nz[k] : k;
                const float xi = x[i];
                const v16 xv = {xi, xi, xi, xi, xi, xi, xi, xi, xi, xi, xi, xi, xi, xi, xi, xi};
                a0 += xv * ld16(p + (int64_t)i * 16);
            }
            st16(y + j0, a0);
        }
    }
}

static double one_euro_alpha(double cutoff, double dt) {
    const double tau = 1.0 / (6.283185307179586 * cutoff);
    return 1.0 / (1.0 + tau / dt);
}

static double sigmoid(double z) {
    return z >= 0.0 ? 1.0 / (1.0 + exp(-z)) : exp(z) / (1.0 + exp(z));
}

/* Nearest cloud point to the filtered point; writes index and distance into out.
 * Eight points at a time (structure of arrays, double): per lane the first nearest, then the
 * nearest lane, ties to the lower index -- the same choice as numpy's argmin. */
typedef double v8d __attribute__((vector_size(64)));
typedef int64_t v8l __attribute__((vector_size(64)));
static inline v8d ld8d(const double *p) { v8d v; memcpy(&v, p, sizeof v); return v; }

int ut_project(void **ptrs) {
    const int64_t *ints = (const int64_t *)ptrs[P_INTS];
    double *out = (double *)ptrs[P_OUT];
    const int64_t m = ints[I_NCLOUD];
    if (m <= 0) {
        out[O_IDX] = -1.0;
        out[O_DIST] = INFINITY;
        return UT_OK;
    }
    const int64_t mpad = (m + 7) / 8 * 8;
    const double *cx = (const double *)ptrs[P_CLOUDSOA], *cy = cx + mpad, *cz = cy + mpad;
    const double px = out[O_P], py = out[O_P + 1], pz = out[O_P + 2];
    const v8d vx = {px, px, px, px, px, px, px, px};
    const v8d vy = {py, py, py, py, py, py, py, py};
    const v8d vz = {pz, pz, pz, pz, pz, pz, pz, pz};
    v8d best = {INFINITY, INFINITY, INFINITY, INFINITY, INFINITY, INFINITY, INFINITY, INFINITY};
    v8l bidx = {-1, -1, -1, -1, -1, -1, -1, -1};
    v8l idx = {0, 1, 2, 3, 4, 5, 6, 7};
    const v8l eight = {8, 8, 8, 8, 8, 8, 8, 8};
    for (int64_t k = 0; k < mpad; k += 8) {
        const v8d dx = ld8d(cx + k) - vx, dy = ld8d(cy + k) - vy, dz = ld8d(cz + k) - vz;
        const v8d d2 = dx * dx + dy * dy + dz * dz;
        const v8l lt = d2 < best;
        best = (v8d)(((v8l)best & ~lt) | ((v8l)d2 & lt));
        bidx = (bidx & ~lt) | (idx & lt);
        idx += eight;
    }
    double bd = INFINITY;
    int64_t arg = -1;
    for (int c = 0; c < 8; ++c)
        if (bidx[c] >= 0 && (best[c] < bd || (best[c] == bd && bidx[c] < arg))) { bd = best[c]; arg = bidx[c]; }
    /* the distance of the chosen point as numpy computes it (from the (m, 3) table) */
    const double *cloud = (const double *)ptrs[P_CLOUD];
    if (arg >= 0) {
        const double dx = cloud[3 * arg] - px, dy = cloud[3 * arg + 1] - py, dz = cloud[3 * arg + 2] - pz;
        out[O_DIST] = sqrt(dx * dx + dy * dy + dz * dz);
    } else {
        out[O_DIST] = INFINITY;
    }
    out[O_IDX] = (double)arg;
    return UT_OK;
}

/* One frame. Returns UT_OK, UT_NONFINITE (nothing written) or UT_STALE_CACHE (q left the
 * posture cache: refresh it at this q and call again; nothing written). */
/* Detector score of a tared torque e (n) [Nm] through the subspace projection P (kr, n):
 * z = sqrt(mean_r((P e)_r^2)) (`unitac.models.detector`). x - x0 is e; x0 may be NULL. */
static double proj_z(int n, const double *restrict x, const double *restrict x0,
                     const double *restrict proj, int kr) {
    double zs = 0.0;
    for (int r = 0; r < kr; ++r) {
        const double *pr = proj + (int64_t)r * n;
        double s = 0.0;
        for (int j = 0; j < n; ++j) s += pr[j] * (x0 ? x[j] - x0[j] : x[j]);
        zs += s * s;
    }
    return sqrt(zs / kr);
}

/* The press torque of one frame.
 *
 * ps = [count, t_prev, have, peak, last peak, t_release, t0, wsum, sum (n), smooth (n), teff (n)]
 * (PS_HDR header values first). smooth: the tared torque e = tau - tare low-passed with time constant
 * ts [s] (exact exponential over the frame's dt); z = RMS over joints of smooth / sigma (or,
 * kr > 0, proj_z of smooth). A press starts when z exceeds the onset threshold (thr, or the
 * last press's ringing: ring * its peak z * exp(-(t - t_release) / ring_s), whichever is
 * larger; outside a press the returned score is z * thr / onset) and goes on while z > rel * thr
 * (hysteresis; inside, the returned score is z / rel) and, with drop > 0, until smooth's
 * component along the press mean falls below drop * the mean without leaving its direction (a
 * release). In a press teff = tare + the mean of e over the press so far; the mean restarts at
 * this frame when e's part orthogonal to the mean (in noise units, RMS over joints) exceeds k
 * (a slide moved the contact), and holds at most maxf frames (older frames fade as
 * (maxf - 1) / maxf per frame). With settle > 0 the mean is weighted: a frame s = t - t0 after the
 * frame before the mean's first (t0) weighs w = max(1 - exp(-s / settle), SETTLE_W_MIN), sum holds
 * sum w e and wsum sum w (press.py). Outside a press teff = tare + smooth. Returns the score. */
#define PS_HDR 8
#define SETTLE_W_MIN 1e-3
static double press_onset(const double *ps, double t, double thr, double ring, double ring_s) {
    if (!(ring > 0.0) || !(ps[4] > 0.0)) return thr;
    const double env = ring * ps[4] * exp(-(t - ps[5]) / ring_s);
    return env > thr ? env : thr;
}

static double press_step(int n, const double *restrict tau, const double *restrict tare,
                         const double *restrict sig, const double *restrict proj, int kr,
                         double t, double thr, const double *restrict pp,
                         double *restrict ps) {
    /* pp = [ts, k, maxf, rel, drop, ring, ring_s, settle] */
    const double ts = pp[0], k = pp[1], maxf = pp[2], rel = pp[3], drop = pp[4];
    const double ring = pp[5], ring_s = pp[6], settle = pp[7];
    const int weighted = settle > 0.0;
    const double t_prev = ps[2] != 0.0 ? ps[1] : t;
    double *sum = ps + PS_HDR, *sm = ps + PS_HDR + n, *te = ps + PS_HDR + 2 * n;
    double a = 0.0;
    if (ps[2] != 0.0 && t > ps[1] && ts > 0.0) a = exp(-(t - ps[1]) / ts);
    if (ps[2] == 0.0) a = 0.0;
    double zs = 0.0;
    for (int j = 0; j < n; ++j) {
        const double e = tau[j] - tare[j];
        sm[j] = a * sm[j] + (1.0 - a) * e;
        const double u = sm[j] / sig[j];
        zs += u * u;
    }
    ps[1] = t;
    ps[2] = 1.0;
    const double zraw = kr > 0 ? proj_z(n, sm, 0, proj, kr) : sqrt(zs / n);
    double z = zraw;
    double cnt = ps[0];
    if (cnt > 0.0) {
        z = zraw / rel;
        int ended = !(z > thr);
        if (!ended && drop > 0.0) {
            const double den = weighted ? ps[7] : cnt;
            double uu = 0.0, um = 0.0, mm = 0.0;
            for (int j = 0; j < n; ++j) {
                const double u = sm[j] / sig[j], m = sum[j] / (den * sig[j]);
                uu += u * u; um += u * m; mm += m * m;
            }
            if (mm > 0.0 && um < drop * mm && (!(k > 0.0) || uu - um * um / mm <= k * k * n))
                ended = 1;
        }
        if (ended) {
            ps[4] = ps[3];
            ps[5] = t;
            ps[0] = 0.0;
            for (int j = 0; j < n; ++j) te[j] = tare[j] + sm[j];
            const double on = press_onset(ps, t, thr, ring, ring_s);
            const double zo = on > thr ? zraw * thr / on : zraw;
            return zo < thr ? zo : thr;
        }
    } else {
        const double on = press_onset(ps, t, thr, ring, ring_s);
        if (!(z > on)) {
            for (int j = 0; j < n; ++j) te[j] = tare[j] + sm[j];
            return on > thr ? z * thr / on : z; /* (thr may be inf: scores only) */
        }
        ps[3] = 0.0;
    }
    if (zraw > ps[3]) ps[3] = zraw;
    if (cnt > 0.0 && k > 0.0) {
        const double den = weighted ? ps[7] : cnt;
        double uu = 0.0, um = 0.0, mm = 0.0;
        for (int j = 0; j < n; ++j) {
            const double u = (tau[j] - tare[j]) / sig[j], m = sum[j] / (den * sig[j]);
            uu += u * u; um += u * m; mm += m * m;
        }
        const double r2 = mm > 0.0 ? uu - um * um / mm : uu;
        if (r2 > k * k * n) cnt = 0.0;
    }
    if (cnt == 0.0) {
        for (int j = 0; j < n; ++j) sum[j] = 0.0;
        ps[6] = t_prev;
        ps[7] = 0.0;
    }
    if (maxf > 0.0 && cnt >= maxf) {
        const double f = (maxf - 1.0) / maxf;
        for (int j = 0; j < n; ++j) sum[j] *= f;
        ps[7] *= f;
        cnt = maxf - 1.0;
    }
    cnt += 1.0;
    if (weighted) {
        double w = 1.0 - exp(-(t - ps[6]) / settle);
        if (!(w > SETTLE_W_MIN)) w = SETTLE_W_MIN;
        ps[7] += w;
        for (int j = 0; j < n; ++j) {
            sum[j] += w * (tau[j] - tare[j]);
            te[j] = tare[j] + sum[j] / ps[7];
        }
    } else {
        for (int j = 0; j < n; ++j) {
            sum[j] += tau[j] - tare[j];
            te[j] = tare[j] + sum[j] / cnt;
        }
    }
    ps[0] = cnt;
    return z;
}

/* The press torque of many frames (BatchEstimator, training): rows of tau, tare (rows, n) [Nm]
 * and t (rows,) [s]; start[i] != 0 begins a new stream at row i (a recording). prm = [thr, ts, k,
 * maxf, kr, rel, drop, ring, ring_s, settle]; proj (n, n) the detector projection (first kr rows; kr = 0: per joint, sig); ps
 * scratch (3 + 3n). Writes teff (rows, n) and z (rows,). */
int ut_press_batch(const double *restrict tau, const double *restrict tare,
                   const double *restrict t, const uint8_t *restrict start, int64_t rows,
                   int64_t n, const double *restrict sig, const double *restrict proj,
                   const double *restrict prm, double *restrict ps, double *restrict teff,
                   double *restrict zout) {
    const double pp[8] = {prm[1], prm[2], prm[3], prm[5], prm[6], prm[7], prm[8], prm[9]};
    for (int64_t i = 0; i < rows; ++i) {
        if (i == 0 || start[i]) for (int h = 0; h < PS_HDR; ++h) ps[h] = 0.0;
        zout[i] = press_step((int)n, tau + i * n, tare + i * n, sig, proj, (int)prm[4], t[i],
                             prm[0], pp, ps);
        memcpy(teff + i * n, ps + PS_HDR + 2 * n, (size_t)n * sizeof(double));
    }
    return 0;
}

int ut_step(void **ptrs) {
    const int64_t *ints = (const int64_t *)ptrs[P_INTS];
    const double *dbl = (const double *)ptrs[P_DBL];
    double *st = (double *)ptrs[P_STATE];
    const double *raw = (const double *)ptrs[P_RAW];
    double *out = (double *)ptrs[P_OUT];
    const int n = (int)ints[I_N];
    const int nin = (int)ints[I_NIN];
    const int L = (int)ints[I_NLAYERS];
    const double *q = raw, *tau = raw + n;

    for (int i = 0; i < 2 * n + 1; ++i)
        if (!isfinite(raw[i])) return UT_NONFINITE;

    const double *qc = (const double *)ptrs[P_QCACHE];
    if (ints[I_CACHE]) {
        const double tol = dbl[D_TOL];
        for (int i = 0; i < n; ++i)
            if (fabs(q[i] - qc[i]) > tol) return UT_STALE_CACHE;
    }

    /* g(q) to first order around the cached posture */
    double *grav = (double *)ptrs[P_GRAV];
    if (ints[I_GRAV]) {
        const double *g0 = (const double *)ptrs[P_G0];
        const double *gj = (const double *)ptrs[P_GJAC];
        for (int i = 0; i < n; ++i) {
            double s = g0[i];
            for (int k = 0; k < n; ++k) s += gj[i * n + k] * (q[k] - qc[k]);
            grav[i] = s;
        }
    }

    /* inputs */
    const int64_t *kind = (const int64_t *)ptrs[P_INKIND];
    const int64_t *jix = (const int64_t *)ptrs[P_INJ];
    const double *scale = (const double *)ptrs[P_INSCALE];
    const double *off = (const double *)ptrs[P_INOFF];
    const double *tare = (const double *)ptrs[P_TARE];
    float *h0 = (float *)ptrs[P_H0], *h1 = (float *)ptrs[P_H1];
    const double *sig = (const double *)ptrs[P_SIGMA];
    double zdet = -1.0;
    if (ints[I_PRESS]) {
        /* inputs from the press torque; the detector from the smoothed z */
        double *ps = (double *)ptrs[P_PRESS];
        const double pp[8] = {dbl[D_PSMOOTH], dbl[D_PRESETK], dbl[D_PMAX], dbl[D_PREL],
                              dbl[D_PDROP], dbl[D_PRING], dbl[D_PRINGS], dbl[D_PSETTLE]};
        zdet = press_step(n, tau, tare, sig, (const double *)ptrs[P_DPROJ], (int)dbl[D_DROWS],
                          raw[2 * n], dbl[D_DTHR], pp, ps);
        tau = ps + PS_HDR + 2 * n;
        out[O_PRESSN] = ps[0];
    }
    double tnorm = -1.0; /* |tau - tare| [Nm], computed when an input needs it */
    double wr[6];
    int have_wr = 0;
    for (int i = 0; i < nin; ++i) {
        const int64_t j = jix[i];
        double v;
        if (kind[i] == K_LEGW) {
            if (!have_wr) {
                const double *lw = (const double *)ptrs[P_LEGW];
                const double *lb = lw + 6 * n, *qr = lw + 12 * n;
                for (int r = 0; r < 6; ++r) {
                    double s = 0.0;
                    for (int k = 0; k < n; ++k)
                        s += lw[r * n + k] * (tau[k] - tare[k]) + lb[r * n + k] * (q[k] - qr[k]);
                    wr[r] = s;
                }
                have_wr = 1;
            }
            h0[i] = (float)(wr[j] * scale[i] + off[i]);
            continue;
        }
        if ((kind[i] == K_TARE_NORM || kind[i] == K_TARE_UNIT) && tnorm < 0.0) {
            double s = 0.0;
            for (int k = 0; k < n; ++k) { const double e = tau[k] - tare[k]; s += e * e; }
            tnorm = sqrt(s);
        }
        switch (kind[i]) {
            case K_Q: v = q[j]; break;
            case K_TAU: v = tau[j]; break;
            case K_TAU_MINUS_GRAVITY: v = tau[j] - grav[j]; break;
            case K_TAU_MINUS_TARE: v = tau[j] - tare[j]; break;
            case K_TARE_NORM: v = tnorm; break;
            default: v = (tau[j] - tare[j]) / (tnorm > 0.01 ? tnorm : 0.01); /* K_TARE_UNIT */
        }
        h0[i] = (float)(v * scale[i] + off[i]);
    }

    /* network: ReLU after every layer but the last */
    const int64_t *dims = ints + I_DIMS;
    float *x = h0, *y = h1;
    for (int l = 0; l < L; ++l) {
        const float *w = (const float *)ptrs[P_LAYERS + 2 * l];
        const float *b = (const float *)ptrs[P_LAYERS + 2 * l + 1];
        const int din = (int)dims[l], dout = (int)dims[l + 1];
        dense(x, din, w, b, dout, y);
        if (l + 1 < L)
            for (int j = 0; j < dout; ++j) y[j] = y[j] > 0.0f ? y[j] : 0.0f;
        float *tmp = x; x = y; y = tmp;
    }

    /* heads (x holds the last layer's outputs) */
    double v[4] = {0.0, 0.0, 0.0, 0.0};
    const int64_t op = ints[I_OFF_POINT], oc = ints[I_OFF_CONTACT], ok = ints[I_OFF_CLASS];
    const int64_t nc = ints[I_NCLASS];
    int64_t best = -1;
    double p_none = 1.0;
    if (ok >= 0 && nc > 1) {
        /* softmax over the classes; class 0 = no contact, class k = marker k - 1 of the table */
        double zmax = -INFINITY, zs = 0.0, zbest = -INFINITY;
        for (int64_t k = 0; k < nc; ++k) if ((double)x[ok + k] > zmax) zmax = (double)x[ok + k];
        for (int64_t k = 0; k < nc; ++k) zs += exp((double)x[ok + k] - zmax);
        p_none = exp((double)x[ok] - zmax) / zs;
        for (int64_t k = 1; k < nc; ++k) if ((double)x[ok + k] > zbest) { zbest = (double)x[ok + k]; best = k; }
    }
    if (op >= 0) {
        for (int c = 0; c < 3; ++c) v[c] = (double)x[op + c] * dbl[D_PSCALE + c] + dbl[D_POFF + c];
    } else if (best >= 1) {
        const double *mk = (const double *)ptrs[P_MARKERS];
        for (int c = 0; c < 3; ++c) v[c] = mk[3 * (best - 1) + c];
    }
    if (oc >= 0) {
        v[3] = sigmoid((double)x[oc]);
    } else if (ok >= 0 && nc > 1) {
        v[3] = 1.0 - p_none;
    } else {
        const double r = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        if (dbl[D_R1] <= dbl[D_R0]) {
            v[3] = r > dbl[D_R0] ? 1.0 : 0.0; /* the paper's rule: contact iff |p| > radius */
        } else {
            const double pr = (r - dbl[D_R0]) / (dbl[D_R1] - dbl[D_R0]);
            v[3] = pr < 0.0 ? 0.0 : (pr > 1.0 ? 1.0 : pr);
        }
    }
    if (ints[I_DET]) {
        /* z = sqrt(mean_j(((tau_j - tare_j) / sigma_j)^2)): the tared torque in noise units */
        double z = zdet;
        if (z < 0.0 && dbl[D_DROWS] > 0.0) {
            z = proj_z(n, tau, tare, (const double *)ptrs[P_DPROJ], (int)dbl[D_DROWS]);
        } else if (z < 0.0) {
            double zs = 0.0;
            for (int j = 0; j < n; ++j) {
                const double e = (tau[j] - tare[j]) / sig[j];
                zs += e * e;
            }
            z = sqrt(zs / n);
        }
        out[O_Z] = z;
        z = z > 1e-12 ? z : 1e-12;
        v[3] = 1.0 / (1.0 + pow(dbl[D_DTHR] / z, dbl[D_DSLOPE]));
    }
    for (int c = 0; c < 4; ++c) out[O_RAWP + c] = v[c];
    const int64_t of = ints[I_OFF_FORCE];
    if (of >= 0)
        for (int c = 0; c < 3; ++c)
            out[O_FORCE + c] = (double)x[of + c] * dbl[D_FSCALE + c] + dbl[D_FOFF + c];
    out[O_CLASS] = ok >= 0 ? (double)(p_none >= 0.5 ? 0 : best) : -1.0;

    /* filter over (point, probability) */
    const int fk = (int)ints[I_FILTER];
    const double t = raw[2 * n];
    if (fk == 1 || fk == 2) {
        const int64_t W = ints[I_WINDOW];
        const double beta = 1.0 - dbl[D_ALPHA];
        double *ring = st + S_RING;
        if (fk == 2) {
            /* hysteresis on the raw probability; restart the window on each edge */
            const int was = st[S_EDGE] != 0.0;
            const int now = was ? (v[3] > dbl[D_OFF]) : (v[3] >= dbl[D_ON]);
            if (now != was) {
                st[S_EDGE] = now;
                st[S_COUNT] = 0.0;
                st[S_ZSUM] = 0.0;
                for (int c = 0; c < 4; ++c) st[S_SUM + c] = 0.0;
            }
        }
        const int64_t cnt = (int64_t)st[S_COUNT];
        const int64_t pos = (int64_t)st[S_POS];
        if (cnt < W) {
            for (int c = 0; c < 4; ++c) st[S_SUM + c] = beta * st[S_SUM + c] + v[c];
            st[S_ZSUM] = beta * st[S_ZSUM] + 1.0;
            st[S_COUNT] = (double)(cnt + 1);
        } else {
            for (int c = 0; c < 4; ++c)
                st[S_SUM + c] = beta * st[S_SUM + c] + v[c] - dbl[D_BW] * ring[4 * pos + c];
        }
        for (int c = 0; c < 4; ++c) ring[4 * pos + c] = v[c];
        st[S_POS] = (double)((pos + 1) % W);
        for (int c = 0; c < 4; ++c) out[O_P + c] = st[S_SUM + c] / st[S_ZSUM];
    } else if (fk == 3) {
        if (st[S_HAVE] == 0.0 || !(t > st[S_TPREV])) {
            for (int c = 0; c < 4; ++c) { st[S_XPREV + c] = v[c]; st[S_DXPREV + c] = 0.0; }
            st[S_HAVE] = 1.0;
        } else {
            const double dt = t - st[S_TPREV];
            const double ad = one_euro_alpha(dbl[D_DCUT], dt);
            for (int c = 0; c < 4; ++c) {
                const double dx = (v[c] - st[S_XPREV + c]) / dt;
                const double dxh = ad * dx + (1.0 - ad) * st[S_DXPREV + c];
                const double a = one_euro_alpha(dbl[D_MINCUT] + dbl[D_BETA] * fabs(dxh), dt);
                st[S_XPREV + c] = a * v[c] + (1.0 - a) * st[S_XPREV + c];
                st[S_DXPREV + c] = dxh;
            }
        }
        st[S_TPREV] = t;
        for (int c = 0; c < 4; ++c) out[O_P + c] = st[S_XPREV + c];
    } else {
        for (int c = 0; c < 4; ++c) out[O_P + c] = v[c];
    }

    return ut_project(ptrs);
}

/* -- batch helpers (BatchEstimator): one pass each over a chunk of rows ------------------------ */

/* y (rows, cols) += b (cols), then ReLU when relu != 0; in place, float32. */
int ut_bias_act(float *restrict y, const float *restrict b, int64_t rows, int64_t cols, int64_t relu) {
    for (int64_t r = 0; r < rows; ++r) {
        float *restrict yr = y + r * cols;
        if (relu) {
            for (int64_t c = 0; c < cols; ++c) {
                const float v = yr[c] + b[c];
                yr[c] = v > 0.0f ? v : 0.0f;
            }
        } else {
            for (int64_t c = 0; c < cols; ++c) yr[c] += b[c];
        }
    }
    return UT_OK;
}

/* x (rows, 2n) float32 = [tau, q] * scale + offset, from float64 tau, q (rows, n). */
int ut_tau_q(const double *restrict tau, const double *restrict q, int64_t rows, int64_t n,
             const double *restrict scale, const double *restrict offset, float *restrict x) {
    for (int64_t r = 0; r < rows; ++r) {
        const double *restrict tr = tau + r * n, *restrict qr = q + r * n;
        float *restrict xr = x + r * 2 * n;
        for (int64_t j = 0; j < n; ++j) xr[j] = (float)(tr[j] * scale[j] + offset[j]);
        for (int64_t j = 0; j < n; ++j) xr[n + j] = (float)(qr[j] * scale[n + j] + offset[n + j]);
    }
    return UT_OK;
}
