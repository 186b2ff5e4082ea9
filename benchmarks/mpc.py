"""Linear MPC: seadrive's OSQP MPC against python-control and CVXPY on the same QPs.

Equal work: a closed loop of the OSQP MPC (condensed QP, the design's default) tracking the
Table I reference of ``designs/tushev2015.toml`` records, at every MPC sample, the QP's
parameters (reference window, state estimate, disturbance, last torque). A window of
25 consecutive samples (from sample 200 on, with the azimuth model, J_az(el),
unchanged over it) is then *replayed* to every solver in one process: each solves the same
sequence of QPs (the same scaled deviation QP: the design's two-mass, current-loop models,
5 states per axis, Bryson weights, Riccati terminal weight, hard torque and speed limits,
horizon N), each warm-started from its own previous solution, after 3 untimed
samples. Timed per sample: from the sample's parameters to the first torque (the QP data of
the sample, the solve, reading the solution).

* seadrive, condensed (default) and sparse form, OSQP warm-started from the solution shifted
  by one sample;
* CVXPY + OSQP: the sparse QP written with CVXPY ``Parameter``s (compiled once, DPP),
  ``warm_start=True`` (CVXPY reuses OSQP's previous solution, unshifted: its mechanism),
  the same OSQP settings (tolerance, iteration limit, rho, scaling, no polishing);
* python-control ``OptimalControlProblem`` on the same QP: the deviation dynamics with the
  sample's affine term as a discrete ``nlsys``, the same cost and terminal cost, torque and
  speed bounds as one ``LinearConstraint`` whose per-time bounds (``constraint_lb/ub``) are
  the sample's; SLSQP (its default), shooting, initial guess = the
  previous inputs shifted.

Every side's first move is compared with a tight solve (OSQP, eps 1e-9) of the same QP.
The long closed-loop runs (N = 20 and 50, both forms) give the absolute figures against the
targets. The plants read the angles without delay (``delay_s`` set to 0).

    python benchmarks/mpc.py [--quick]
"""

from __future__ import annotations

import dataclasses as dc
import math
import sys
import time

import numpy as np

import seadrive as sd
from _common import ROOT, entry, main_of, quiet_warnings
from seadrive.config.controllers import MpcSection
from seadrive.controllers.mpc.common import Preview
from seadrive.controllers.mpc.linear import make_mpc
from seadrive.controllers.mpc.qp import MpcQP
from seadrive.units import ARCSEC

FRICTION_NM = 50.0
WIND_NM = 30.0


def bench_design():
    """tushev2015 with no encoder delay and the ``[controller.mpc]`` defaults (the QP the
    peers can express: torque and speed limits, no friction model)."""
    design = sd.load_design(ROOT / "designs" / "tushev2015.toml")
    drv = design.drive
    design = dc.replace(
        design,
        drive=dc.replace(drv, azimuth=dc.replace(drv.azimuth, delay_s=0.0), elevation=dc.replace(drv.elevation, delay_s=0.0)),
    )
    return dc.replace(design, controller=dc.replace(design.controller, mpc=MpcSection()))


def make_preview(design, duration: float, dt: float) -> Preview:
    sim = design.simulation
    tgt, _ = sd.grid_point_target(design, sim.target_az_deg, sim.target_el_deg)
    t = np.arange(0.0, duration + 1.0, dt)
    return Preview.from_reference(sd.reference(design, tgt, t))


def measurement(t: float, angle, w0) -> sd.Measurement:
    return sd.Measurement(
        t=t, angle=np.asarray(angle, float), gyro=np.zeros(3),
        ref_angle=w0[0::3].copy(), ref_rate=w0[1::3].copy(), ref_accel=w0[2::3].copy(),
    )


def wind(t: float) -> np.ndarray:
    return WIND_NM * np.array([math.sin(2 * math.pi * 0.2 * t), math.sin(2 * math.pi * 0.13 * t + 1.0)])


def los_rms(err: np.ndarray, el: np.ndarray) -> float:
    """RMS of the small-angle line-of-sight error (arcsec) from per-axis errors (rad)."""
    e = np.hypot(err[:, 0] * np.cos(el), err[:, 1])
    return float(np.sqrt(np.mean(e**2)) / ARCSEC)


def linear_loop(ctl, pv: Preview, n: int, record: list | None = None):
    """Closed loop of the MPC's own discrete models (J_az at the actual elevation) with
    Coulomb friction and wind as unknown disturbances. ``record``: a list that receives, per
    MPC sample, ``(w, xhat, dhat, u_prev, el_key)`` of the QP solved. Returns (errors (n, 2),
    elevations)."""
    ad0 = [ctl._axis(0, ctl._key(pv.angle[1, 0])), ctl._axis(1, 0)]
    w0 = pv.window(0.0, 1, 1)[0]
    x = [ad.tm[: ad.n, :3] @ w0[3 * i : 3 * i + 3] for i, ad in enumerate(ad0)]
    err, els = [], []
    ctl.reset()
    plan = ctl.plan
    if record is not None:
        def rec(w, xhat, dhat, u_prev=None):
            record.append((w.copy(), xhat.copy(), np.array(dhat, copy=True), None if u_prev is None else u_prev.copy(), ctl._el_key))
            return plan(w, xhat, dhat, u_prev)

        ctl.plan = rec
    try:
        for k in range(n):
            t = k * ctl.dt_mpc
            w = pv.window(t, 2, ctl._stride)
            ang = np.array([ad0[i].m.c_angle @ x[i] for i in range(2)])
            m = measurement(t, ang, w[0])
            u = ctl.step(m)
            for _ in range(ctl.decim - 1):
                ctl.step(m)
            axes = [ctl._axis(0, ctl._key(ang[1])), ctl._axis(1, 0)]
            d = wind(t)
            for i, ad in enumerate(axes):
                spd = ad.m.c_speed @ x[i]
                di = d[i] - FRICTION_NM * math.tanh(spd / 1e-4)
                x[i] = ad.m.A @ x[i] + ad.m.B * u[i] + ad.m.Bd * di
            ang1 = np.array([axes[i].m.c_angle @ x[i] for i in range(2)])
            err.append(ang1 - w[1][0::3])
            els.append(ang1[1])
    finally:
        ctl.plan = plan
    return np.array(err), np.array(els)


# --------------------------------------------------------------------------------------
# the QP of one sample, for the peers: the sparse form's data
# --------------------------------------------------------------------------------------
class SparseData:
    """The sparse QP (:class:`seadrive.controllers.mpc.qp.MpcQP`) of a fixed pair of axis models: the cost
    blocks and, per sample, its affine dynamics term and bounds, read off ``set_bounds``."""

    def __init__(self, ctl) -> None:
        axes = list(ctl.qp.axes)
        self.qp = qp = MpcQP(axes, ctl.weights, ctl.limits, ctl.N, setup_solver=False)
        qp.set_maps()
        self.N, self.nt, self.na = ctl.N, qp.nt, qp.na
        N, nt, na = self.N, self.nt, self.na
        full = qp.P.toarray()
        full = full + np.triu(full, 1).T
        self.Q = full[nt : 2 * nt, nt : 2 * nt] / 2.0
        self.Pt = full[N * nt : (N + 1) * nt, N * nt : (N + 1) * nt] / 2.0
        self.R = full[qp.V_u : qp.V_u + na, qp.V_u : qp.V_u + na] / 2.0
        A = qp.A.toarray()
        r0 = qp.R_dyn  # rows of xi_1 = Ah xi_0 + Bh mu_0 - l_dyn[0]
        self.Ah = A[r0 : r0 + nt, 0:nt]
        self.Bh = A[r0 : r0 + nt, qp.V_u : qp.V_u + na]
        self.Cs = A[qp.R_v : qp.R_v + na, nt : 2 * nt]  # speed rows on xi_1
        # the sparse form as MpcQP lays it out: xi_{k+1} - (Ah xi_k + Bh mu_k) = -l_dyn[k]
        if not np.allclose(A[r0 : r0 + nt, nt : 2 * nt], -np.eye(nt)):
            raise RuntimeError("mpc benchmark: the sparse QP's layout is not the one expected")

    def sample(self, w, x0s, d, u_prev):
        """Per-sample data: x0, affine dynamics term r (N, nt) with xi_{k+1} = Ah xi_k + Bh
        mu_k + r_k, torque bounds (N, na), speed bounds (N, na) on xi_1..xi_N, feedforward."""
        qp = self.qp
        uff = qp.set_bounds(w, x0s, d, u_prev)
        return (qp.l_x0.copy(), -qp.l_dyn.copy(), qp.l_u.copy(), qp.u_u.copy(), qp.l_v.copy(), qp.u_v.copy(), uff)


def _sqrt_psd(m: np.ndarray) -> np.ndarray:
    """``L`` with ``L L' = m`` (symmetric PSD)."""
    lam, v = np.linalg.eigh(0.5 * (m + m.T))
    return v * np.sqrt(np.clip(lam, 0.0, None))


class CvxpyMPC:
    """The sparse QP in CVXPY with Parameters (DPP: canonicalised once), solved by OSQP with
    the MPC's settings and CVXPY's warm start."""

    def __init__(self, sd: SparseData, settings: dict) -> None:
        import cvxpy as cp

        N, nt, na = sd.N, sd.nt, sd.na
        self.sd = sd
        self.x = x = cp.Variable((N + 1, nt))
        self.u = u = cp.Variable((N, na))
        self.p_x0 = cp.Parameter(nt)
        self.p_r = cp.Parameter((N, nt))
        self.p_ul, self.p_uu = cp.Parameter((N, na)), cp.Parameter((N, na))
        self.p_vl, self.p_vu = cp.Parameter((N, na)), cp.Parameter((N, na))
        lq, lp, lr = _sqrt_psd(sd.Q), _sqrt_psd(sd.Pt), _sqrt_psd(sd.R)
        cost = cp.sum_squares(x[1:N] @ lq) + cp.sum_squares(x[N] @ lp) + cp.sum_squares(u @ lr)
        spd = x[1:] @ sd.Cs.T
        cons = [
            x[0] == self.p_x0,
            x[1:] == x[:-1] @ sd.Ah.T + u @ sd.Bh.T + self.p_r,
            u >= self.p_ul, u <= self.p_uu,
            spd >= self.p_vl, spd <= self.p_vu,
        ]
        self.prob = cp.Problem(cp.Minimize(cost), cons)
        if not self.prob.is_dcp(dpp=True):
            raise RuntimeError("mpc benchmark: the CVXPY problem is not DPP (it would be recompiled every sample)")
        keep = ("eps_abs", "eps_rel", "max_iter", "alpha", "check_termination", "adaptive_rho",
                "adaptive_rho_interval", "scaling", "polishing")
        self.opts = {k: settings[k] for k in keep if k in settings}
        self.opts["polishing"] = False
        self.iters = []

    def __call__(self, data) -> np.ndarray:
        x0, r, ul, uu, vl, vu, uff = data
        self.p_x0.value, self.p_r.value = x0, r
        self.p_ul.value, self.p_uu.value, self.p_vl.value, self.p_vu.value = ul, uu, vl, vu
        self.prob.solve(solver="OSQP", warm_start=True, **self.opts)
        st = self.prob.solver_stats
        self.iters.append(st.num_iters if st is not None and st.num_iters is not None else -1)
        return uff[0] + self.u.value[0] * self.sd.qp.su


class PythonControlMPC:
    """python-control's ``OptimalControlProblem`` on the same QP (see the module doc)."""

    def __init__(self, sd: SparseData, dt: float) -> None:
        import control
        import control.optimal as opt
        import scipy.optimize

        N, nt, na = sd.N, sd.nt, sd.na
        self.sd = sd
        self.r = np.zeros((N + 1, nt))
        ah, bh, rr = sd.Ah, sd.Bh, self.r

        def upd(t, x, u, params):
            return ah @ x + bh @ u + rr[min(int(round(t / dt)), N)]

        self.sys = control.nlsys(upd, None, dt=dt, states=nt, inputs=na, outputs=nt, name="qp_dyn")
        self.timepts = dt * np.arange(N + 1)
        cost = opt.quadratic_cost(self.sys, sd.Q, sd.R)  # k = 0..N-1 (the k = 0 state term is a constant)
        term = opt.quadratic_cost(self.sys, sd.Pt, np.zeros((na, na)))
        a = np.zeros((2 * na, nt + na))
        a[:na, :nt] = sd.Cs
        a[na:, nt:] = np.eye(na)
        big = np.full(2 * na, 1.0)
        cons = [scipy.optimize.LinearConstraint(a, -big, big)]
        self.ocp = opt.OptimalControlProblem(self.sys, self.timepts, cost, cons, terminal_cost=term)
        self.lb = self.ocp.constraint_lb.reshape(N + 1, 2 * na)  # views: written in place per sample
        self.ub = self.ocp.constraint_ub.reshape(N + 1, 2 * na)
        self.lb[0, :na], self.ub[0, :na] = -np.inf, np.inf  # xi_0 is fixed: no speed bound there
        self.lb[N, na:], self.ub[N, na:] = -np.inf, np.inf  # mu_N is not a move of the QP
        self.guess = np.zeros((na, N + 1))
        self.iters = []

    def __call__(self, data) -> np.ndarray:
        x0, r, ul, uu, vl, vu, uff = data
        N, na = self.sd.N, self.sd.na
        self.r[:N] = r
        self.lb[1:, :na], self.ub[1:, :na] = vl, vu
        self.lb[:N, na:], self.ub[:N, na:] = ul, uu
        res = self.ocp.compute_trajectory(x0, initial_guess=self.guess, return_states=False, print_summary=False)
        inp = res.inputs
        self.guess = np.hstack([inp[:, 1:], inp[:, -1:]])
        self.iters.append(int(getattr(res, "nit", -1)))
        return uff[0] + inp[:, 0] * self.sd.qp.su


# --------------------------------------------------------------------------------------
CPU: list[float] = []  # process CPU time (s) of every timed solve of the last replays


def _replay(solve, samples, warmup: int) -> tuple[np.ndarray, np.ndarray]:
    """Solve every sample in order; time the ones after ``warmup``. Returns (times s, u0 (n, 2));
    their CPU times are appended to ``CPU``."""
    ts, us = [], []
    for j, s in enumerate(samples):
        t0, c0 = time.perf_counter(), time.process_time()
        u0 = solve(s)
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        if j >= warmup:
            ts.append(dt)
            CPU.append(dc)
            us.append(u0)
    return np.array(ts), np.array(us)


def _cpu_median_us(start: int) -> float:
    return float(np.median(CPU[start:])) * 1e6


def _seadrive_solver(ctl, shift: bool = True):
    qp = ctl.qp

    def solve(s):
        w, xhat, d, u_prev, _ = s
        uff = qp.set_bounds(w, xhat * qp.inv_sx, d, u_prev)
        z, _, it = qp.solve(shift=shift)
        solve.iters.append(it)
        return uff[0] + qp.torques(z)[0]

    solve.iters = []
    return solve


def _fixed_model(design, pv, N: int, key: int, form: str, eps: float | None = None):
    ctl = make_mpc(design, pv, horizon=N, fallback=None, form=form)
    if eps is not None:
        ctl.qp.settings = dict(ctl.qp.settings, eps_abs=eps, max_iter=100000)
    ctl._set_axis0(key)
    ctl.qp.setup_osqp()
    ctl.qp._x_ws[:] = 0.0
    ctl.qp._y_ws[:] = 0.0
    return ctl


def _window(log, start: int, n: int) -> int:
    """First index >= start of ``n`` consecutive samples with the same azimuth model."""
    keys = [r[4] for r in log]
    for k0 in range(start, len(log) - n):
        if len(set(keys[k0 : k0 + n])) == 1:
            return k0
    raise RuntimeError("mpc benchmark: no window with a fixed azimuth model")


def _seadrive_sides(design, pv, N: int, key: int, win, warmup: int, repeat: int) -> dict:
    """seadrive's OSQP MPC on the window: ``{(form, shift): (times, u0, iters, cpu median us)}``,
    each repetition from a new OSQP set-up."""
    res: dict = {}
    for form in ("condensed", "sparse"):
        for shift in (True, False):
            c = _fixed_model(design, pv, N, key, form)
            times = []
            c_start = len(CPU)
            for _ in range(repeat):
                c.qp.setup_osqp()
                c.qp._x_ws[:] = 0.0
                c.qp._y_ws[:] = 0.0
                f = _seadrive_solver(c, shift)
                t, u = _replay(f, win, warmup)
                times.append(t)
            res[(form, shift)] = (np.concatenate(times), u, f.iters[warmup:], _cpu_median_us(c_start))
    return res


def _peers(c, win, warmup: int, repeat: int):
    """CVXPY (repeated) and python-control (once) on the window, the sparse QP of ``c``'s models;
    each sample's QP data is computed inside the timing."""
    sd = SparseData(c)

    def timed_data(solver):
        def solve(s):
            return solver(sd.sample(s[0], s[1] * sd.qp.inv_sx, s[2], s[3]))
        return solve

    cv = CvxpyMPC(sd, c.qp.settings)
    s0 = win[0]
    t0 = time.perf_counter()
    cv(sd.sample(s0[0], s0[1] * sd.qp.inv_sx, s0[2], s0[3]))  # compiles the problem (DPP), sets OSQP up: once
    cv_setup = time.perf_counter() - t0
    cv_times = []
    c_start = len(CPU)
    for _ in range(repeat):
        t, u_cv = _replay(timed_data(cv), win, warmup)
        cv_times.append(t)
    cv_cpu = _cpu_median_us(c_start)
    pc = PythonControlMPC(sd, c.dt_mpc)
    c_start = len(CPU)
    pc_t, u_pc = _replay(timed_data(pc), win, warmup)
    return (cv, np.concatenate(cv_times), u_cv, cv_cpu, cv_setup), (pc, pc_t, u_pc, _cpu_median_us(c_start))


def pairs(design, pv, *, start: int, samples: int, warmup: int, repeat: int) -> list[dict]:
    """The equal-work comparison on one replayed window (N = 20)."""
    N = 20
    ctl = make_mpc(design, pv, horizon=N, fallback=None, form="condensed")
    log: list = []
    linear_loop(ctl, pv, start + samples + warmup + 50, record=log)
    k0 = _window(log, start, samples + warmup)
    win = log[k0 : k0 + warmup + samples]
    key = win[0][4]
    # the tight reference of each sample's QP
    ref = _fixed_model(design, pv, N, key, "sparse", eps=1e-9)
    _, u_ref = _replay(_seadrive_solver(ref), win, warmup)
    res = _seadrive_sides(design, pv, N, key, win, warmup, repeat)
    (cv, cv_t, u_cv, cv_cpu, cv_setup), (pc, pc_t, u_pc, pc_cpu) = _peers(_fixed_model(design, pv, N, key, "sparse"), win,
                                                                         warmup, repeat)

    def err(u):
        return float(np.max(np.abs(u - u_ref)))

    best_t, best_u, best_it, best_cpu = res[("condensed", True)]
    med = {k: float(np.median(v[0])) * 1e6 for k, v in res.items()}
    m_best = med[("condensed", True)]
    m_cv, m_pc = float(np.median(cv_t)) * 1e6, float(np.median(pc_t)) * 1e6
    span = f"MPC samples {k0 + warmup}-{k0 + warmup + samples - 1} of the closed loop ({samples} samples, after {warmup} untimed)"
    same = (f"the same {samples} QPs in one process ({span}): N = 20, tushev2015's two-mass current-loop models "
            "(5 states per axis, J_az fixed over the window), the same weights, terminal weight, torque and "
            "speed limits; timed from the sample's parameters to the first torque")
    out = [
        entry("osqp_n20_replay_median_us", "OSQP MPC N=20 (condensed, default), replayed window, median per sample",
              m_best, "us", details={"p99_us": float(np.percentile(best_t, 99)) * 1e6, "iters_median": float(np.median(best_it)),
                                     "samples": samples, "repeats": repeat, "max_u0_error_nm": err(best_u), "cpu_median_us": best_cpu}),
        entry("osqp_sparse_n20_replay_median_us", "OSQP MPC N=20, sparse form, replayed window, median per sample",
              med[("sparse", True)], "us", details={"max_u0_error_nm": err(res[("sparse", True)][1]), "cpu_median_us": res[("sparse", True)][3]}),
        entry("osqp_n20_replay_unshifted_median_us", "OSQP MPC N=20 (condensed), warm start unshifted (CVXPY's kind)",
              med[("condensed", False)], "us", details={"sparse_unshifted_median_us": med[("sparse", False)]}),
        entry("cvxpy_osqp_n20_median_us", "CVXPY + OSQP, same QP (Parameters, compiled once), median per sample",
              m_cv, "us", details={"p99_us": float(np.percentile(cv_t, 99)) * 1e6, "setup_s": cv_setup,
                                   "iters_median": float(np.median(cv.iters[warmup:])), "max_u0_error_nm": err(u_cv),
                                   "cpu_median_us": cv_cpu}),
        entry("python_control_n20_median_us", "python-control OptimalControlProblem, same QP, median per sample",
              m_pc, "us", details={"p99_us": float(np.percentile(pc_t, 99)) * 1e6, "nit_median": float(np.median(pc.iters[warmup:])),
                                   "max_u0_error_nm": err(u_pc), "cpu_median_us": pc_cpu}),
        entry("ratio_python_control_over_osqp_n20", "python-control / seadrive OSQP MPC (N=20), same QPs", m_pc / m_best, "x",
              kind="ratio", target=(">=", 1000.0), equal_work=same + "; both warm-started from their previous solution shifted",
              differs=(f"the solver: python-control minimises with SciPy SLSQP (shooting, numerical gradients, ftol 1e-6: "
                       f"its first moves within {err(u_pc):.2g} N m of the tight solution) against OSQP eps_abs 1e-3 "
                       f"({err(best_u):.2g} N m)"),
              details={"seadrive_median_us": m_best, "python_control_median_us": m_pc, "ratio_of_cpu_medians": pc_cpu / best_cpu}),
        entry("ratio_cvxpy_over_osqp_n20", "CVXPY + OSQP / seadrive OSQP MPC (N=20), same QPs", m_cv / m_best, "x", kind="ratio",
              equal_work=same + "; the same OSQP settings (eps_abs 1e-3, eps_rel 0, max_iter 200, alpha 1, adaptive rho, "
              "no polishing), each in its best configuration",
              differs=("warm start: CVXPY reuses OSQP's previous solution unshifted (its mechanism), seadrive shifts it by one "
                       f"sample (seadrive unshifted: {med[('condensed', False)]:.0f} us); CVXPY solves its own canonical "
                       "(sparse) form, seadrive the condensed one (seadrive sparse: "
                       f"{med[('sparse', True)]:.0f} us); first moves within {err(u_cv):.2g} N m (CVXPY) and "
                       f"{err(best_u):.2g} N m (seadrive) of the tight solution"),
              details={"seadrive_median_us": m_best, "cvxpy_median_us": m_cv, "ratio_of_cpu_medians": cv_cpu / best_cpu,
                       "ratio_equal_warm_start_sparse_unshifted": m_cv / med[("sparse", False)]}),
    ]
    return out


def long_runs(design, pv, steps: int, settle: int) -> list[dict]:
    """The OSQP MPC in its closed loop over ``steps`` samples: the targets' figures."""
    out = []
    targets = {20: (60.0, 250.0), 50: (150.0, None)}
    for N in (20, 50):
        for form in ("condensed", "sparse"):
            ctl = make_mpc(design, pv, horizon=N, fallback=None, form=form)
            err, el = linear_loop(ctl, pv, steps)
            t = np.asarray(ctl.stats.solve_s[settle:]) * 1e6
            cpu = np.asarray(ctl.stats.solve_cpu_s[settle:]) * 1e6
            tag = f"osqp_n{N}" if form == "condensed" else f"osqp_sparse_n{N}"
            med_t, p99_t = targets[N]
            det = {"p99_us": float(np.percentile(t, 99)), "cpu_median_us": float(np.median(cpu)),
                   "cpu_p99_us": float(np.percentile(cpu, 99)), "iters_median": float(np.median(ctl.stats.iters[settle:])),
                   "samples": steps - settle, "failures": ctl.stats.failures, "los_rms_arcsec": los_rms(err[settle:], el[settle:])}
            label = f"OSQP MPC N={N} ({form}), closed loop, {steps - settle} samples, median per sample (observer, window, QP, solve)"
            out.append(entry(f"{tag}_median_us", label, float(np.median(t)), "us",
                             target=("<=", med_t) if form == "condensed" else None, details=det))
            if form == "condensed" and p99_t is not None:
                out.append(entry(f"{tag}_cpu_p99_us", f"OSQP MPC N={N} (condensed), CPU-time p99 per sample",
                                 det["cpu_p99_us"], "us", target=("<=", p99_t),
                                 note="CPU time: on the shared cores the wall p99 is the scheduler's time slice"))
    return out


def run(quick: bool = False) -> list[dict]:
    """The benchmark's entries (``benchmarks/_common.py``)."""
    quiet_warnings()
    design = bench_design()
    steps = 1000 if quick else 4000
    pv = make_preview(design, steps * 2e-3 + 1.0, 2e-3)
    out = pairs(design, pv, start=200, samples=8 if quick else 25, warmup=3, repeat=3 if quick else 10)
    out += long_runs(design, pv, steps, settle=100)
    return out


def main() -> None:
    main_of(run, __doc__, "fewer samples (a smoke run)")


if __name__ == "__main__":
    sys.exit(main())
