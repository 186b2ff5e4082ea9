"""C99 of the linear MPC (:class:`seadrive.controllers.mpc.linear.LinearMPC`): the sample logic
(elevation bucket, window, observer, friction model, the condensed QP's data, OSQP's solve,
plan, shifted plan, fallback) written once here, the numbers from the controller's own objects
(:mod:`.mpcqp`), the fallback cascade as CasADi's code of its update (:mod:`.cgen`).

Every step mirrors :meth:`LinearMPC.step <seadrive.controllers.mpc.linear.LinearMPC.step>`:

1. a drive sample between MPC samples holds the torque (the fallback cascade, while it runs,
   is stepped at every drive sample);
2. at an MPC sample (every ``decim``-th): the elevation bucket ``round(el / el_step)`` of the
   measured elevation; a new bucket writes the azimuth's condensed ``P`` and ``A`` values into
   OSQP (``osqp_update_data_mat``: refactors) and selects the observer's matrix;
3. the reference over the horizon: constant-acceleration extrapolation of the measured one;
4. the observer: ``z+ = M [z; u_prev; f_prev; y]`` (first sample: the reference state at the
   measured angles);
5. the modelled friction along the window (``[loads]`` Stribeck + viscous, smooth sign);
6. ``q``, the bounds and the feed-forward: one sparse product per axis; OSQP warm-started from
   the last good solution shifted by one sample; solved;
7. solved (or stopped early, primal residual <= 10 eps_abs): the plan's first move; else the
   previous plan shifted while it lasts (``N`` samples), then the fallback (the cascade, reset
   when it takes over; without one the saturated LQ law); the torque limits.
"""

from __future__ import annotations

import math

import numpy as np

from .cgen import FIELDS, KernelSource
from .mpcqp import QpTables, c_array

__all__ = ["mpc_controller_h", "mpc_controller_c", "mpc_tables_h", "mpc_tables_c", "mpc_makefile", "MpcShape"]


class MpcShape:
    """Sizes and constants of an MPC export (from a :class:`~seadrive.controllers.mpc.linear.LinearMPC`).

    Parameters
    ----------
    ctl
        The controller.
    tables
        Its :func:`~seadrive.controllers.export.mpcqp.qp_tables`.
    fallback
        The fallback cascade's update (:class:`~seadrive.controllers.export.cgen.KernelSource`) or ``None``.
    """

    def __init__(self, ctl, tables: QpTables, fallback: KernelSource | None) -> None:
        qp = ctl.qp
        self.N, self.na, self.nv, self.nin = qp.N, qp.na, qp.nv, qp.nin
        self.nx = [ad.n for ad in qp.axes]
        self.nt = int(sum(self.nx))
        self.nz = self.nt + self.na
        self.decim = ctl.decim
        self.dt = ctl.dt
        self.el_step = ctl.el_step
        self.key_lo, self.key_hi = int(tables.keys[0]), int(tables.keys[-1])
        self.key0 = ctl._el_key0
        self.su = [float(v) for v in qp.su]
        self.tlim = [float(v) for v in ctl._tlim]
        self.eps_abs = float(qp.settings["eps_abs"])
        self.fallback = fallback
        self.ng = [3 + n + self.N + 1 + 2 for n in self.nx]
        self.nrow = self.nv + self.nin + self.N
        self.friction = ctl.disturbance_model is not None


def _h_cascade(fb: KernelSource | None) -> str:
    """The fallback cascade's members of the state struct (none without a cascade)."""
    if fb is None:
        return ""
    return f"""    /* the fallback cascade (CasADi's code of its update): state and work space */
    double cx[{fb.n_x}];
    double cx_next[{fb.n_x}];
    const double *carg[{max(fb.sz_arg, 1)}];
    double *cres[{max(fb.sz_res, 1)}];
    int ciw[{max(fb.sz_iw, 1)}];
    double cw[{max(fb.sz_w, 1)}];
"""


def _h_io(fields: str) -> str:
    """The input and output structs of ``controller.h``."""
    return f"""/** The measurements and the reference at one sample (all finite). */
typedef struct {{
{fields}
}} seadrive_ctl_in_t;

/** The motor torque commands of one sample, already limited to +-SEADRIVE_CTL_TORQUE_MAX_*_NM. */
typedef struct {{
    /** torque_az_nm: azimuth motor torque command (N m) */
    double torque_az_nm;
    /** torque_el_nm: elevation motor torque command (N m) */
    double torque_el_nm;
}} seadrive_ctl_out_t;

"""


def mpc_controller_h(sh: MpcShape, *, design_name: str, title: str) -> str:
    """``controller.h`` of the MPC export: the same API as the cascade's (input, output and
    state structs, ``seadrive_ctl_init``, ``seadrive_ctl_step``)."""
    fields = "\n".join(f"    /** {name}: {doc} ({unit}) */\n    double {cf};" for name, cf, unit, doc in FIELDS)
    fb = sh.fallback
    cascade = _h_cascade(fb)
    N = sh.N
    return f"""/* controller.h: the {title} of design "{design_name}", both axes, exported by seadrive.
 *
 * C99 (libm) plus OSQP's embedded solver (osqp/, Apache-2.0, built by the Makefile), no heap,
 * no globals: all state, the QP solver's included, lives in the caller-owned seadrive_ctl_t.
 * One call of seadrive_ctl_step per drive sample, every {sh.dt:.9g} s ({1 / sh.dt:.9g} Hz); the
 * QP is solved at every {sh.decim}th sample ({1 / (sh.dt * sh.decim):.9g} Hz), the torque held in
 * between. See EXPORT.md.
 *
 * Call sequence:
 *   static seadrive_ctl_t ctl;  (large: keep it off a small stack)
 *   seadrive_ctl_in_t in;  seadrive_ctl_out_t out;
 *   seadrive_ctl_init(&ctl);                 before the first sample (and to restart)
 *   every sample: fill `in`, seadrive_ctl_step(&ctl, &in, &out), apply out.torque_*_nm
 * The struct points into itself (OSQP's workspace): never copy it, initialise it in place.
 *
 * Units SI: rad, rad/s, rad/s^2, N m. Angles in the deck frame (azimuth from the bow,
 * clockwise towards starboard; elevation above the deck plane).
 */
#ifndef SEADRIVE_CTL_H
#define SEADRIVE_CTL_H

#include "qp_workspace.h"

#ifdef __cplusplus
extern "C" {{
#endif

/** Drive sample period (s). */
#define SEADRIVE_CTL_SAMPLE_TIME_S {float(sh.dt)!r}
/** Drive samples per MPC sample (the QP is solved at every SEADRIVE_CTL_DECIMATION-th call). */
#define SEADRIVE_CTL_DECIMATION {sh.decim}
/** Horizon (MPC samples). */
#define SEADRIVE_CTL_HORIZON {N}
/** Observer states (seadrive_ctl_t.z). */
#define SEADRIVE_CTL_N_OBSERVER {sh.nz}
/** Torque limits applied inside the controller (N m). */
#define SEADRIVE_CTL_TORQUE_MAX_AZ_NM {sh.tlim[0]!r}
#define SEADRIVE_CTL_TORQUE_MAX_EL_NM {sh.tlim[1]!r}
/** Elevation bucket width of the azimuth's QP data (rad) and the buckets tabulated. */
#define SEADRIVE_CTL_EL_STEP_RAD {float(sh.el_step)!r}
#define SEADRIVE_CTL_KEY_LO {sh.key_lo}
#define SEADRIVE_CTL_KEY_HI {sh.key_hi}

""" + _h_io(fields) + _h_state(sh, cascade) + """/** Reset to the initial state (before the first sample). */
void seadrive_ctl_init(seadrive_ctl_t *s);

/** Back-to-back tests only: set the observer state z (SEADRIVE_CTL_N_OBSERVER values, layout of
 *  seadrive_ctl_t.z), the friction torque of the last MPC sample and the held torque (N m) to a
 *  record's. Run open loop on recorded inputs, the MPC (observer and feedback) has a growing mode
 *  (a last-bit difference grows about tenfold per second): replay.c anchors it before each MPC
 *  sample, so that each step is compared from the record's state. Not needed in a drive. */
void seadrive_ctl_anchor(seadrive_ctl_t *s, const double *z, const double *f_prev, const double *u);

/** One sample: the measurements in, the torque commands out. Returns 0, or OSQP's error code
 *  when a bucket update fails (the torque is then the held one). */
int seadrive_ctl_step(seadrive_ctl_t *s, const seadrive_ctl_in_t *in, seadrive_ctl_out_t *out);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* SEADRIVE_CTL_H */
"""


def _h_state(sh: MpcShape, cascade: str) -> str:
    """The state struct of ``controller.h``."""
    N, na = sh.N, sh.na
    return f"""/** Controller state, owned by the caller; set by seadrive_ctl_init only. */
typedef struct {{
    sdq_ws_t qp;              /* OSQP's solver (workspace, settings, factorisation) */
    long k;                   /* drive samples stepped since init */
    int key;                  /* elevation bucket of the azimuth's QP data */
    int started;              /* the observer has its first estimate */
    int have_plan;            /* a good plan was made */
    int plan_age;             /* MPC samples since the last good plan */
    int in_fallback;          /* the fallback controller runs */
    double z[{sh.nz}];             /* observer: [x_az; x_el; d_az; d_el] (SI; d in N m) */
    double u[{na}];               /* torque applied over the current MPC sample (N m) */
    double f_prev[{na}];          /* modelled friction torque at its first horizon sample (N m) */
    double plan[{na}][{N}];          /* the last good plan (N m) */
    double x_ws[{na * sh.nv}];          /* last good solution (warm start) */
    double y_ws[{na * sh.nin}];
    double xw[{na * sh.nv}], yw[{na * sh.nin}];   /* work: shifted warm start */
    double w[{N + 1}][{3 * na}];         /* work: the reference over the horizon */
    double d[{N + 1}][{na}];          /* work: disturbance along the horizon (N m) */
    double q[{na * sh.nv}], l[{na * sh.nin}], uu[{na * sh.nin}], uff[{na}][{N}];   /* work: QP vectors */
    /* counters: solves, failed solves, shifted-plan samples, fallback samples, bucket updates;
       the last solve's OSQP status and iterations */
    long solves, failures, shifted, fallback, updates;
    int last_status, last_iter;
{cascade}}} seadrive_ctl_t;

"""


_TABLES = (  # name, C type, one per bucket
    ("px", "OSQPFloat", True), ("px_idx", "OSQPInt", False), ("ax", "OSQPFloat", True), ("ax_idx", "OSQPInt", False),
    ("gaz_ptr", "int", False), ("gaz_col", "int", False), ("gaz_val", "double", True),
    ("gel_ptr", "int", False), ("gel_col", "int", False), ("gel_val", "double", False),
    ("obs_ptr", "int", False), ("obs_col", "int", False), ("obs_val", "double", True),
    ("inv_sx", "double", True), ("tm_az", "double", True), ("lq_az", "double", True),
    ("tm_el", "double", False), ("lq_el", "double", False), ("lo", "double", False), ("hi", "double", False),
    ("tau", "double", False), ("tau2", "double", False), ("c_angle", "double", False),
    ("fac", "double", False), ("fric", "double", False), ("cx0", "double", False),
)


def _table_values(ctl, design, t: QpTables, fallback_x0) -> dict[str, np.ndarray]:
    qp = ctl.qp
    n0 = qp.axes[0].n
    tau = ctl.dt_mpc * np.arange(qp.N + 1)
    c_angle = np.concatenate([ad.m.c_angle for ad in qp.axes])
    vals = {
        "px": t.px, "px_idx": t.px_idx, "ax": t.ax, "ax_idx": t.ax_idx,
        "gaz_ptr": t.g[0][0], "gaz_col": t.g[0][1], "gaz_val": t.g[0][2],
        "gel_ptr": t.g[1][0], "gel_col": t.g[1][1], "gel_val": t.g[1][2],
        "obs_ptr": t.obs[0], "obs_col": t.obs[1], "obs_val": t.obs[2],
        "inv_sx": t.inv_sx, "tm_az": t.tm, "lq_az": t.lq, "tm_el": t.tm_el, "lq_el": t.lq_el,
        "lo": t.lo, "hi": t.hi, "tau": tau, "tau2": 0.5 * tau**2, "c_angle": c_angle,
        "cx0": np.zeros(1) if fallback_x0 is None else np.asarray(fallback_x0, float),
    }
    fac, fric = friction_tables(ctl, design)
    vals["fac"], vals["fric"] = fac, fric
    if c_angle.size != qp.nt or n0 != t.tm.shape[1] - 1:
        raise RuntimeError("mpc export: unexpected model sizes")  # programming error
    return vals


def friction_tables(ctl, design) -> tuple[np.ndarray, np.ndarray]:
    """The friction model's angle-factor tables ``(2, 36000)`` (0.01 deg grid) and its
    constants ``[dry, static, stribeck speed (rad/s), viscous]`` per axis and the sign's band
    (rad/s), as :func:`seadrive.controllers.mpc.model.friction_model` has them."""
    from ...loads.friction import friction_factor
    from ..mpc.model import mpc_settings

    s = mpc_settings(design)
    loads = (design.loads.azimuth, design.loads.elevation)
    grid = np.arange(36000) * 0.01
    facs = np.stack([friction_factor(np.radians(grid), ld.nonuniformity_deg, ld.nonuniformity_factor) for ld in loads])
    fric = [v for ld in loads for v in (ld.dry_friction_nm, ld.static_nm, ld.stribeck_speed_deg_s * (math.pi / 180.0),
                                        ld.viscous_nm_s_rad)]
    fric.append(math.radians(s.friction_ff_band_deg_s))
    return facs, np.asarray(fric, float)


def mpc_tables_h(vals: dict[str, np.ndarray]) -> str:
    """``mpc_tables.h``: declarations of the tables (``const`` data, read only)."""
    decl = "\n".join(f"extern const {ct} sdm_{n}[{max(np.asarray(vals[n]).size, 1)}];" for n, ct, _per in _TABLES)
    sizes = {"NPX": vals["px_idx"].size, "NAX": vals["ax_idx"].size, "NOBS": vals["obs_col"].size,
             "NGAZ": vals["gaz_col"].size}
    decl = "\n".join(f"#define SDM_{k} {v}" for k, v in sizes.items()) + "\n\n" + decl
    return f"""/* mpc_tables.h: the MPC's data per elevation bucket (read-only tables). Generated by seadrive export. */
#ifndef SEADRIVE_MPC_TABLES_H
#define SEADRIVE_MPC_TABLES_H

#include "osqp.h"

{decl}

#endif
"""


def mpc_tables_c(vals: dict[str, np.ndarray], *, design_name: str) -> str:
    """``mpc_tables.c``: the tables' values (doubles written exactly, ``repr``)."""
    parts = [f"""/* mpc_tables.c: design "{design_name}": the linear MPC's data, read off the simulator's own
 * objects by seadrive export (per azimuth elevation bucket: condensed P and A values, the map to
 * q / bounds / feed-forward, the observer's matrix, 1/s_x, tracking map, LQ gain). Do not edit. */
#include "mpc_tables.h"
"""]
    for n, ct, _per in _TABLES:
        parts.append(c_array(ct, f"sdm_{n}", vals[n]))
    return "\n".join(parts)


def _fallback_c(sh: MpcShape) -> tuple[str, str, str]:
    """The fallback's kernel text, its reset and its step (C statements)."""
    fb = sh.fallback
    if fb is None:
        return "", "", "    lq_law(s, in, u);\n"  # Python's _in_fallback stays False without a fallback
    ys = "\n".join(f"    y[{i}] = in->{cf};" for i, (_n, cf, _u, _d) in enumerate(FIELDS))
    kernel = fb.text + f"""
static void cascade_reset(seadrive_ctl_t *s)
{{
    int i;
    for (i = 0; i < {fb.n_x}; ++i) s->cx[i] = sdm_cx0[i];
}}

static void cascade_step(seadrive_ctl_t *s, const seadrive_ctl_in_t *in, double *u)
{{
    double y[{fb.n_y}];
    int i;
{ys}
    s->carg[0] = s->cx;
    s->carg[1] = y;
    s->cres[0] = s->cx_next;
    s->cres[1] = u;
    (void){fb.name}(s->carg, s->cres, s->ciw, s->cw, 0);
    for (i = 0; i < {fb.n_x}; ++i) s->cx[i] = s->cx_next[i];
}}
"""
    reset = "            if (!s->in_fallback) {\n                cascade_reset(s);\n                s->in_fallback = 1;\n            }\n"
    return kernel, reset, "    cascade_step(s, in, u);\n"


#: The saturated LQ law, the fallback without a cascade.
_C_LQ = r"""#if !HAVE_CASCADE
/* the saturated LQ law about the exact-tracking state of the measured reference (no cascade) */
static void lq_law(seadrive_ctl_t *s, const seadrive_ctl_in_t *in, double *u)
{
    const double ra[NA] = {in->ref_az_rad, in->ref_el_rad};
    const double rr[NA] = {in->ref_az_rate_rad_s, in->ref_el_rate_rad_s};
    const double rc[NA] = {in->ref_az_accel_rad_s2, in->ref_el_accel_rad_s2};
    int i, j;
    for (i = 0; i < NA; ++i) {
        long b = (long)(s->key - SEADRIVE_CTL_KEY_LO);
        const double *tm = i == 0 ? sdm_tm_az + b * (NX0 + 1) * 4 : sdm_tm_el;
        const double *kg = i == 0 ? sdm_lq_az + b * NX0 : sdm_lq_el;
        const double pv[4] = {ra[i], rr[i], rc[i], s->d[0][i]};
        double acc = 0.0, uf = 0.0;
        for (j = 0; j <= nx[i]; ++j) {
            double xu = tm[4 * j] * pv[0] + tm[4 * j + 1] * pv[1] + tm[4 * j + 2] * pv[2] + tm[4 * j + 3] * pv[3];
            if (j == nx[i]) uf = xu;
            else acc += kg[j] * (s->z[xoff[i] + j] - xu);
        }
        u[i] = uf - acc;
    }
}
#endif
"""

#: The sample logic's C functions that take nothing from the design (sizes come as macros).
_C_BODY = r"""static double clip(double v, double lim)
{
    return v < -lim ? -lim : (v > lim ? lim : v);
}

static int key_of(double el)
{
    double r = nearbyint(el / SEADRIVE_CTL_EL_STEP_RAD);  /* round half to even, as Python's round */
    if (!(r >= (double)SEADRIVE_CTL_KEY_LO)) return SEADRIVE_CTL_KEY_LO;  /* NaN too */
    if (r > (double)SEADRIVE_CTL_KEY_HI) return SEADRIVE_CTL_KEY_HI;
    return (int)r;
}

static int set_key(seadrive_ctl_t *s, int key)
{
    int b = key - SEADRIVE_CTL_KEY_LO;
    OSQPInt rc = osqp_update_data_mat(SDQ_SOLVER(&s->qp), sdm_px + (long)b * SDM_NPX, sdm_px_idx, SDM_NPX,
                                      sdm_ax + (long)b * SDM_NAX, sdm_ax_idx, SDM_NAX);
    s->key = key;
    s->updates += 1;
    return (int)rc;
}

/* the reference over the horizon: constant-acceleration extrapolation of the measured one */
static void window(seadrive_ctl_t *s, const seadrive_ctl_in_t *in)
{
    const double a[NA] = {in->ref_az_rad, in->ref_el_rad};
    const double r[NA] = {in->ref_az_rate_rad_s, in->ref_el_rate_rad_s};
    const double c[NA] = {in->ref_az_accel_rad_s2, in->ref_el_accel_rad_s2};
    int k, i;
    for (k = 0; k <= NH; ++k) {
        for (i = 0; i < NA; ++i) {
            s->w[k][3 * i] = a[i] + sdm_tau[k] * r[i] + sdm_tau2[k] * c[i];
            s->w[k][3 * i + 1] = r[i] + sdm_tau[k] * c[i];
            s->w[k][3 * i + 2] = c[i];
        }
    }
}

static void observer(seadrive_ctl_t *s, const seadrive_ctl_in_t *in)
{
    const double y[NA] = {in->az_rad, in->el_rad};
    int i, j, r;
    if (!s->started) {  /* the reference state at the measured angles */
        for (i = 0; i < NA; ++i) {
            const double *tm = i == 0 ? sdm_tm_az + (long)(s->key - SEADRIVE_CTL_KEY_LO) * (NX0 + 1) * 4 : sdm_tm_el;
            const double *ca = sdm_c_angle + xoff[i];
            double x[NX0 > NX1 ? NX0 : NX1];
            double cx = 0.0, cc = 0.0;
            for (j = 0; j < nx[i]; ++j) {
                x[j] = tm[4 * j] * s->w[0][3 * i] + tm[4 * j + 1] * s->w[0][3 * i + 1] + tm[4 * j + 2] * s->w[0][3 * i + 2];
                cx += ca[j] * x[j];
                cc += ca[j] * ca[j];
            }
            for (j = 0; j < nx[i]; ++j) s->z[xoff[i] + j] = x[j] + ca[j] * (y[i] - cx) / cc;
            s->z[NT + i] = 0.0;
        }
        s->started = 1;
        return;
    } else {
        double v[NZ + 3 * NA];
        double zn[NZ];
        const double *m = sdm_obs_val + (long)(s->key - SEADRIVE_CTL_KEY_LO) * SDM_NOBS;
        for (j = 0; j < NZ; ++j) v[j] = s->z[j];
        for (i = 0; i < NA; ++i) {
            v[NZ + i] = s->u[i];
            v[NZ + NA + i] = s->f_prev[i];
            v[NZ + 2 * NA + i] = y[i];
        }
        for (r = 0; r < NZ; ++r) {
            double acc = 0.0;
            for (j = sdm_obs_ptr[r]; j < sdm_obs_ptr[r + 1]; ++j) acc += m[j] * v[sdm_obs_col[j]];
            zn[r] = acc;
        }
        for (j = 0; j < NZ; ++j) s->z[j] = zn[j];
    }
}

/* the modelled disturbance along the horizon: the observer's estimate plus the friction model */
static void disturbance(seadrive_ctl_t *s)
{
    int k, i;
    for (k = 0; k <= NH; ++k) {
        for (i = 0; i < NA; ++i) s->d[k][i] = s->z[NT + i];
    }
#if FRICTION
    for (i = 0; i < NA; ++i) {
        const double *fr = sdm_fric + 4 * i;
        const double band = sdm_fric[4 * NA];
        long idx = (long)nearbyint(s->w[0][3 * i] * (18000.0 / 3.14159265358979311600)) % 36000L;
        double fac, cl, st;
        if (idx < 0) idx += 36000L;
        fac = sdm_fac[36000L * i + idx];
        cl = fr[0] * fac;
        st = fr[1] * fac;
        for (k = 0; k <= NH; ++k) {
            double v = s->w[k][3 * i + 1];
            double vr = v / fr[2];
            double level = cl + (st - cl) * exp(-(vr * vr));
            double f = -level * tanh(v / band) - fr[3] * v;
            if (k == 0) s->f_prev[i] = f;
            s->d[k][i] += f;
        }
    }
#endif
}

/* q, the bounds and the feed-forward of one sample: one sparse product per axis */
static void qp_vectors(seadrive_ctl_t *s)
{
    int i, r, j, k;
    const double *isx = sdm_inv_sx + (long)(s->key - SEADRIVE_CTL_KEY_LO) * NT;
    for (i = 0; i < NA; ++i) {
        double p[3 + (NX0 > NX1 ? NX0 : NX1) + NH + 1 + 2];
        const int *ptr = i == 0 ? sdm_gaz_ptr : sdm_gel_ptr;
        const int *col = i == 0 ? sdm_gaz_col : sdm_gel_col;
        const double *g = i == 0 ? sdm_gaz_val + (long)(s->key - SEADRIVE_CTL_KEY_LO) * SDM_NGAZ : sdm_gel_val;
        int o = 0;
        for (j = 0; j < 3; ++j) p[o++] = s->w[0][3 * i + j];
        for (j = 0; j < nx[i]; ++j) p[o++] = s->z[xoff[i] + j] * isx[xoff[i] + j];
        for (k = 0; k <= NH; ++k) p[o++] = s->d[k][i];
        p[o++] = s->u[i];
        p[o] = 1.0;
        for (r = 0; r < NROW; ++r) {
            double acc = 0.0;
            for (j = ptr[r]; j < ptr[r + 1]; ++j) acc += g[j] * p[col[j]];
            if (r < NV) s->q[i * NV + r] = acc;
            else if (r < NV + NIN) {
                s->l[i * NIN + r - NV] = acc + sdm_lo[i * NIN + r - NV];
                s->uu[i * NIN + r - NV] = acc + sdm_hi[i * NIN + r - NV];
            } else s->uff[i][r - NV - NIN] = acc;
        }
    }
}

static int solve(seadrive_ctl_t *s)
{
    OSQPSolver *sv = SDQ_SOLVER(&s->qp);
    int j, st, ok;
    osqp_update_data_vec(sv, s->q, s->l, s->uu);
    for (j = 0; j < NA * NV; ++j) s->xw[j] = s->x_ws[j + (j % NH < NH - 1 ? 1 : 0)];
    for (j = 0; j < NA * NIN; ++j) s->yw[j] = s->y_ws[j + (j % NH < NH - 1 ? 1 : 0)];
    osqp_warm_start(sv, s->xw, s->yw);
    osqp_solve(sv);
    st = (int)sv->info->status_val;
    s->last_status = st;
    s->last_iter = (int)sv->info->iter;
    s->solves += 1;
    ok = st == OSQP_SOLVED || ((st == OSQP_MAX_ITER_REACHED || st == OSQP_SOLVED_INACCURATE)
                               && sv->info->prim_res <= 10.0 * sv->settings->eps_abs);
    if (ok) {
        memcpy(s->x_ws, sv->solution->x, sizeof s->x_ws);
        memcpy(s->y_ws, sv->solution->y, sizeof s->y_ws);
    }
    return ok;
}

"""


def _c_head(sh: MpcShape, *, design_name: str, versions: str) -> str:
    """The head of ``controller.c``: sizes, constants, the fallback cascade's kernel."""
    kernel, _fb_reset, _fb_step = _fallback_c(sh)
    N, na, nv, nin = sh.N, sh.na, sh.nv, sh.nin
    n0, n1 = sh.nx
    return f"""/* controller.c: design "{design_name}": the linear MPC, exported by seadrive ({versions}).
 *
 * The sample logic of seadrive.controllers.mpc.linear.LinearMPC.step in C; the numbers in
 * mpc_tables.c; the QP solved by OSQP's own embedded code (osqp/) on the workspace in the
 * caller's struct (qp_workspace.c); the fallback cascade's update generated by CasADi. Do not
 * edit: export again.
 */
#include "controller.h"
#include "mpc_tables.h"

#include <math.h>
#include <string.h>

#define NA {na}
#define NH {N}
#define NV {nv}
#define NIN {nin}
#define NT {sh.nt}
#define NZ {sh.nz}
#define NX0 {n0}
#define NX1 {n1}
#define NROW {sh.nrow}
#define EPS_ABS {sh.eps_abs!r}
#define FRICTION {1 if sh.friction else 0}

static const double su[NA] = {{{sh.su[0]!r}, {sh.su[1]!r}}};
static const double tlim[NA] = {{{sh.tlim[0]!r}, {sh.tlim[1]!r}}};
static const int nx[NA] = {{NX0, NX1}};
static const int xoff[NA] = {{0, NX0}};

{kernel}
"""


def _c_tail(sh: MpcShape, fb_reset: str, fb_step: str) -> str:
    """The fallback, the MPC sample and the API functions of ``controller.c``."""
    return f"""#define HAVE_CASCADE {1 if sh.fallback is not None else 0}
""" + _C_LQ + f"""
static void fallback_step(seadrive_ctl_t *s, const seadrive_ctl_in_t *in, double *u)
{{
{fb_step}}}

static void mpc_sample(seadrive_ctl_t *s, const seadrive_ctl_in_t *in, int *rc)
{{
    double u[NA];
    int i, k, ok;
    int key = key_of(in->el_rad);
    if (key != s->key) *rc = set_key(s, key);
    window(s, in);
    observer(s, in);
    disturbance(s);
    qp_vectors(s);
    ok = solve(s);
    if (ok) {{
        for (i = 0; i < NA; ++i) {{
            for (k = 0; k < NH; ++k) s->plan[i][k] = s->uff[i][k] + s->x_ws[i * NV + k] * su[i];
            u[i] = s->plan[i][0];
        }}
        s->have_plan = 1;
        s->plan_age = 0;
        s->in_fallback = 0;
    }} else {{
        s->failures += 1;
        s->plan_age += 1;
        if (s->have_plan && s->plan_age < NH) {{
            s->shifted += 1;
            for (i = 0; i < NA; ++i) u[i] = s->plan[i][s->plan_age];
        }} else {{
            s->fallback += 1;
{fb_reset}            fallback_step(s, in, u);
        }}
    }}
    for (i = 0; i < NA; ++i) s->u[i] = clip(u[i], tlim[i]);
}}

void seadrive_ctl_init(seadrive_ctl_t *s)
{{
    memset(s, 0, sizeof *s);
    sdq_ws_init(&s->qp);
    s->key = {sh.key0};  /* the bucket OSQP's workspace was set up with */
}}

void seadrive_ctl_anchor(seadrive_ctl_t *s, const double *z, const double *f_prev, const double *u)
{{
    int i;
    for (i = 0; i < NZ; ++i) s->z[i] = z[i];
    for (i = 0; i < NA; ++i) {{
        s->f_prev[i] = f_prev[i];
        s->u[i] = u[i];
    }}
    s->started = 1;
}}

int seadrive_ctl_step(seadrive_ctl_t *s, const seadrive_ctl_in_t *in, seadrive_ctl_out_t *out)
{{
    int rc = 0;
    long k = s->k;
    s->k += 1;
    if (k % SEADRIVE_CTL_DECIMATION == 0) {{
        mpc_sample(s, in, &rc);
    }} else if (s->in_fallback) {{
        double u[NA];
        int i;
        s->fallback += 1;
        fallback_step(s, in, u);
        for (i = 0; i < NA; ++i) s->u[i] = clip(u[i], tlim[i]);
    }}
    out->torque_az_nm = s->u[0];
    out->torque_el_nm = s->u[1];
    return rc;
}}
"""


def mpc_controller_c(sh: MpcShape, *, design_name: str, versions: str) -> str:
    """``controller.c`` of the MPC export (the sample logic; see the module docstring)."""
    _kernel, fb_reset, fb_step = _fallback_c(sh)
    return _c_head(sh, design_name=design_name, versions=versions) + _C_BODY + _c_tail(sh, fb_reset, fb_step)


def mpc_makefile() -> str:
    """The MPC export's ``Makefile``: ``libseadrive_ctl.a`` (controller, tables, workspace and
    OSQP's sources) and ``replay``; seadrive's files with the strict flags, OSQP's with its own."""
    from .cgen import STRICT_CFLAGS

    flags = " ".join(STRICT_CFLAGS)
    return f"""# Builds the exported MPC: libseadrive_ctl.a (controller.c, mpc_tables.c, qp_workspace.c and
# OSQP's embedded sources in osqp/) and replay (the back-to-back test: ./replay replay.csv).
# seadrive's files build with the strict flags; OSQP's own (unmodified, Apache-2.0) with
# OSQP_CFLAGS (its code is not clean under -Wextra -Werror).
CC ?= cc
CFLAGS ?= {flags}
OSQP_CFLAGS ?= -std=c99 -O2
AR ?= ar
INC = -I. -Iosqp -Iosqp/inc/public -Iosqp/inc/private

OSQP_SRC = $(wildcard osqp/src/*.c)
OSQP_OBJ = $(OSQP_SRC:.c=.o)
OBJ = controller.o mpc_tables.o qp_workspace.o

all: libseadrive_ctl.a replay

osqp/src/%.o: osqp/src/%.c
\t$(CC) $(OSQP_CFLAGS) $(INC) -c $< -o $@

%.o: %.c controller.h qp_workspace.h mpc_tables.h
\t$(CC) $(CFLAGS) $(INC) -c $< -o $@

libseadrive_ctl.a: $(OBJ) $(OSQP_OBJ)
\t$(AR) rcs libseadrive_ctl.a $(OBJ) $(OSQP_OBJ)

replay: replay.c controller.h libseadrive_ctl.a
\t$(CC) $(CFLAGS) $(INC) replay.c libseadrive_ctl.a -lm -o replay

check: replay
\t./replay replay.csv

clean:
\trm -f $(OBJ) $(OSQP_OBJ) libseadrive_ctl.a replay

.PHONY: all check clean
"""
