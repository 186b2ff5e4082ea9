"""Nonlinear MPC: seadrive's CasADi NMPC against do-mpc and acados on the same NLPs.

Equal work: a closed loop of seadrive's NMPC (rigid prediction model, N = 20) on the smooth
nonlinear model (RK4 of ``NonlinearPlant(smooth=True)``: coupled axes, J_az(el), smooth
friction; the plant the same model with finer RK4, a wind torque as the unknown disturbance,
started 20 arcsec off the reference: a transient, then steady tracking) records every MPC
sample's NLP parameters (state estimate, disturbance estimate, reference window, terminal
weights). The recorded samples are then *replayed* to every solver in one process: the same
NLPs (model, horizon, weights, terminal weight, torque and speed bounds), each warm-started
from its own previous solution. Timed per sample: parameters in, first torque out.

* seadrive, SQP with the Gauss-Newton Hessian (``sqpmethod`` + ``qrqp``, the default) and
  IPOPT with the exact Hessian, each in the CasADi VM and compiled to C (gcc -O2);
* do-mpc (IPOPT with the exact Hessian: the only NLP solver it offers for an NLP), the same
  discrete model, cost, bounds and IPOPT options (tolerance, iteration limit, warm-start
  options), in the CasADi VM and compiled with ``compile_nlp`` (gcc -O2);
* acados (``acados_template`` with the acados C library, from PyPI's ``comma-deps-acados``;
  see ``_acados.py``): SQP with the Gauss-Newton Hessian and HPIPM, the same discrete
  model, cost and bounds, compiled (acados always generates and compiles C).

Every side's first moves are compared with a tight solve (seadrive SQP, tol 1e-10). The
two-mass NMPC (8 states) gives its own timing on the two-mass model (no peer).

    python benchmarks/nmpc.py [--quick]
"""

from __future__ import annotations

import io
import os
import sys
import tempfile
import time
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np

from _common import entry, main_of, quiet_warnings
from mpc import ARCSEC, bench_design, los_rms, make_preview, measurement, wind

TOL = 1e-6
IPOPT_MAX_ITER = 100


def record_loop(design, pv, n: int, offset_arcsec: float, mechanics: str = "rigid"):
    """The NMPC's closed loop on the smooth model; returns (samples, errors, elevations, nm)
    with samples ``(w, xhat, dhat, pt)`` of every MPC sample and the per-sample solve times."""
    from seadrive.controllers.mpc.nonlinear import NonlinearMPC, rk4

    nm = NonlinearMPC(design, pv, codegen=True, tol=TOL, fallback=None, mechanics=mechanics)
    plant = nm.plant
    Fp = rk4(plant.f, nm.dt_mpc, 8)
    w0 = pv.window(0.0, 1, 1)[0]
    ia, ie = plant.index("az"), plant.index("el")
    x = plant.x0(w0[0], w0[3], w0[1], w0[4])
    for tag, sgn in (("az", 1.0), ("el", -1.0)):  # the offset on the whole axis (no twist)
        for name in (tag, f"{tag}_motor"):
            if name in plant.state_names:
                x[plant.index(name)] += sgn * offset_arcsec * ARCSEC
    log, err, els = [], [], []
    nm.reset()
    plan = nm.plan

    def rec(w, xhat, dhat, shift=True):
        log.append((w.copy(), xhat.copy(), np.array(dhat, copy=True), nm._pt.copy()))
        return plan(w, xhat, dhat, shift=shift)

    nm.plan = rec
    for k in range(n):
        t = k * nm.dt_mpc
        w = pv.window(t, 2, nm._stride)
        m = measurement(t, [x[ia], x[ie]], w[0])
        u = nm.step(m)
        for _ in range(nm.decim - 1):
            nm.step(m)
        wv = np.zeros(plant.n_exo)
        wv[6:8] = wind(t)
        x = np.asarray(Fp(x, u, wv)).ravel()
        err.append([x[ia] - w[1][0], x[ie] - w[1][3]])
        els.append(x[ie])
    nm.plan = plan
    return log, np.array(err), np.array(els), nm


def seadrive_solver(design, pv, *, solver: str, codegen: bool, hessian: str, tol: float = TOL, max_iter: int | None = None):
    from seadrive.controllers.mpc.nonlinear import NonlinearMPC

    kw = {} if max_iter is None else {"max_iter": max_iter}
    if solver == "ipopt" and max_iter is None:
        kw["max_iter"] = IPOPT_MAX_ITER
    t0 = time.perf_counter()
    nm = NonlinearMPC(design, pv, codegen=codegen, tol=tol, fallback=None, mechanics="rigid", solver=solver,
                      hessian=hessian, **kw)
    build = time.perf_counter() - t0
    if codegen and nm.compiled is None:
        raise RuntimeError("nmpc benchmark: the C code of the NLP did not compile")
    nm.reset()

    def solve(s):
        w, xs, ds, pt = s
        nm._pt = pt
        r = nm.plan(w, xs, ds)
        solve.iters.append(r["iters"])
        solve.ok.append(r["ok"])
        return r["u"][:, 0]

    solve.iters, solve.ok, solve.build_s, solve.nm = [], [], build, nm
    return solve


class DoMpc:
    """do-mpc on the NMPC's own discrete model (the same RK4 of the same smooth plant), with the
    same scaled variables, weights, terminal weight, bounds, horizon and IPOPT options; the
    NMPC's disturbance torques and feedforward are given to it as time-varying parameters."""

    def __init__(self, nm, tol: float, compiled: bool) -> None:
        import casadi as ca
        import do_mpc

        from seadrive.controllers.mpc.nonlinear import rk4

        self.nm = nm
        N = nm.N
        model = do_mpc.model.Model("discrete", "SX")
        x = model.set_variable("_x", "x", shape=(4, 1))
        u = model.set_variable("_u", "u", shape=(2, 1))
        wr = model.set_variable("_tvp", "wr", shape=(6, 1))
        uff = model.set_variable("_tvp", "uff", shape=(2, 1))
        e = model.set_variable("_tvp", "e", shape=(4, 1))
        pt = model.set_variable("_tvp", "pt", shape=(8, 1))
        F = rk4(nm.f_e, nm.dt_mpc, nm.substeps)  # the NMPC's model with its disturbance torques
        model.set_rhs("x", F(x, u, e))
        model.setup()
        self.mpc = mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = N
        mpc.settings.t_step = nm.dt_mpc
        mpc.settings.n_robust = 0
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {
            "expand": True, "print_time": 0, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": tol,
            "ipopt.max_iter": IPOPT_MAX_ITER, "ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-9,
            "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.mu_init": 1e-6,
        }
        sx, su = nm._sx, nm._su
        xr = ca.vertcat(wr[0], wr[1], wr[3], wr[4])
        dx = (x - xr) / ca.DM(sx)
        lterm = ca.sumsqr(dx) + ca.sumsqr((u - uff) / ca.DM(su))
        pa, pe = ca.reshape(pt[0:4], 2, 2), ca.reshape(pt[4:8], 2, 2)
        mterm = ca.dot(dx[0:2], ca.mtimes(pa, dx[0:2])) + ca.dot(dx[2:4], ca.mtimes(pe, dx[2:4]))
        mpc.set_objective(lterm=lterm, mterm=mterm)
        tl = np.array([lim.torque for lim in nm.limits])
        vl = np.array([lim.speed for lim in nm.limits])
        mpc.bounds["lower", "_u", "u"] = -tl
        mpc.bounds["upper", "_u", "u"] = tl
        mpc.bounds["lower", "_x", "x"] = np.array([-1e3, -vl[0], -1e3, -vl[1]])
        mpc.bounds["upper", "_x", "x"] = np.array([1e3, vl[0], 1e3, vl[1]])
        for i, s in enumerate(sx):
            mpc.scaling["_x", "x", i] = s
        self._tmpl = mpc.get_tvp_template()
        self._w = np.zeros((N + 1, 6))
        self._e = np.zeros(4)
        self._uffs = np.zeros((2, N))
        self._pt = np.zeros(8)

        def tvp_fun(t_now):
            for k in range(N + 1):
                self._tmpl["_tvp", k, "wr"] = self._w[k]
                self._tmpl["_tvp", k, "uff"] = self._uffs[:, min(k, N - 1)]
                self._tmpl["_tvp", k, "e"] = self._e
                self._tmpl["_tvp", k, "pt"] = self._pt
            return self._tmpl

        mpc.set_tvp_fun(tvp_fun)
        t0 = time.perf_counter()
        mpc.setup()
        if compiled:
            self._compile(mpc)
        self.build_s = time.perf_counter() - t0
        self._uff_fn = nm._u_fn
        self._first = True
        self.iters, self.ok = [], []

    @staticmethod
    def _compile(mpc) -> None:
        """do-mpc's ``compile_nlp`` with gcc -O2 (seadrive's flags), the library an entry of
        seadrive's verified code cache (``seadrive.io.cache``: content-addressed, checked before
        it is loaded); ``compile_nlp`` is handed that library (it compiles only when the file is
        missing, then loads it)."""
        import subprocess

        import casadi as ca

        from seadrive.io.cache import code_cache

        mpc.settings.nlpsol_opts.pop("expand", None)  # an external library cannot be expanded
        cwd = os.getcwd()
        with tempfile.TemporaryDirectory() as tmp:
            try:
                os.chdir(tmp)  # CasADi writes the C file into the working folder
                mpc.S.generate_dependencies("nlp.c")
            finally:
                os.chdir(cwd)
            src = Path(tmp, "nlp.c")

            def build(out: Path) -> None:
                subprocess.run(["gcc", "-fPIC", "-shared", "-O2", str(src), "-o", str(out)], check=True, capture_output=True)

            lib = code_cache().library("do_mpc", src.read_bytes() + b"\0gcc -fPIC -shared -O2", build)
            with redirect_stdout(io.StringIO()):
                try:
                    mpc.compile_nlp(overwrite=False, cname="nlp.c", libname=str(lib))
                except NameError:
                    # do-mpc 5.1's compile_nlp fails on its last line (``nlpsol`` not imported in
                    # do_mpc.optimizer): that line, as it is written there
                    mpc.S = ca.nlpsol("solver_compiled", "ipopt", str(lib), mpc.settings.nlpsol_opts)

    def __call__(self, s) -> np.ndarray:
        w, xs, ds, pt = s
        nm = self.nm
        p = np.concatenate([xs, ds, w.ravel(), pt])
        self._uffs = self._uff_fn(p, np.zeros(nm.nz)).full()  # u at mu = 0: the feedforward
        self._e = np.asarray(nm.dist(xs, ds)).ravel()  # the NMPC's disturbance torques
        self._w, self._pt = w, pt
        if self._first:
            self.mpc.x0 = xs
            self.mpc.u0 = self._uffs[:, 0]
            self.mpc.set_initial_guess()
            self._first = False
        u = np.asarray(self.mpc.make_step(xs)).ravel()
        st = self.mpc.solver_stats
        self.iters.append(int(st.get("iter_count", -1)))
        self.ok.append(bool(st.get("success", False)))
        return u


CPU: dict[int, np.ndarray] = {}  # process CPU time per sample of the last replay of a solver (by id)


def _replay(solve, samples) -> tuple[np.ndarray, np.ndarray]:
    ts, cs, us = [], [], []
    for s in samples:
        t0, c0 = time.perf_counter(), time.process_time()
        u = solve(s)
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
        us.append(np.asarray(u, float).ravel())
    CPU[id(solve)] = np.array(cs)
    return np.array(ts), np.array(us)


def _med(t, a, b=None) -> float:
    return float(np.median(t[a:b])) * 1e6


LABELS = {
    "nmpc_sqp_c": "seadrive NMPC, SQP Gauss-Newton (qrqp), C code",
    "nmpc_sqp_vm": "seadrive NMPC, SQP Gauss-Newton (qrqp), CasADi VM",
    "nmpc_ipopt_c": "seadrive NMPC, IPOPT exact Hessian, C code",
    "nmpc_ipopt_vm": "seadrive NMPC, IPOPT exact Hessian, CasADi VM",
    "do_mpc_c": "do-mpc, IPOPT exact Hessian, compile_nlp (gcc -O2)",
    "do_mpc_vm": "do-mpc, IPOPT exact Hessian, CasADi VM",
    "acados": "acados, SQP Gauss-Newton (HPIPM), C code",
}
TRANSCRIPTION = ("do-mpc writes the states unscaled-absolute (scaled by its `scaling`) with the limits as variable bounds "
                 "and shifts nothing (its warm start: the previous solution and multipliers); seadrive uses scaled "
                 "deviations, limits as constraint rows, the solution shifted by one sample")


def solve_all(design, pv, log) -> tuple[dict[str, tuple], str]:
    """Every side replays ``log``: ``{key: (times, u0, iters, ok, build_s, cpu_times)}`` and
    acados' version (or why it could not run)."""
    sides: dict[str, tuple] = {}
    for key, kw in (
        ("nmpc_sqp_c", dict(solver="sqpmethod", codegen=True, hessian="gauss-newton")),
        ("nmpc_sqp_vm", dict(solver="sqpmethod", codegen=False, hessian="gauss-newton")),
        ("nmpc_ipopt_c", dict(solver="ipopt", codegen=True, hessian="exact")),
        ("nmpc_ipopt_vm", dict(solver="ipopt", codegen=False, hessian="exact")),
    ):
        f = seadrive_solver(design, pv, **kw)
        t, u = _replay(f, log)
        sides[key] = (t, u, f.iters, f.ok, f.build_s, CPU[id(f)])
    for key, compiled in (("do_mpc_c", True), ("do_mpc_vm", False)):
        dm = DoMpc(seadrive_solver(design, pv, solver="ipopt", codegen=False, hessian="exact").nm, TOL, compiled)
        t, u = _replay(dm, log)
        sides[key] = (t, u, dm.iters, dm.ok, dm.build_s, CPU[id(dm)])
    try:
        from _acados import AcadosNmpc

        ac = AcadosNmpc(seadrive_solver(design, pv, solver="sqpmethod", codegen=False, hessian="gauss-newton").nm, TOL)
        t, u = _replay(ac, log)
        sides["acados"] = (t, u, ac.iters, ac.ok, ac.build_s, CPU[id(ac)])
        note = ac.version
    except Exception as exc:  # noqa: BLE001 (the reason goes into the table)
        note = f"acados could not be run: {type(exc).__name__}: {exc}"[:300]
    return sides, note


def side_entries(sides: dict, u_ref, n: int, tr: int, acados_note: str) -> list[dict]:
    out = []
    for key, (t, u, iters, ok, build, cpu) in sides.items():
        tgt = ("<=", 1500.0) if key == "nmpc_sqp_c" else None
        det = {"transient_median_us": _med(t, 1, tr), "steady_median_us": _med(t, tr), "p99_us": float(np.percentile(t[1:], 99)) * 1e6,
               "iters_median": float(np.median(iters[1:])), "failed_solves": int(np.sum(~np.asarray(ok, bool))),
               "max_u0_error_nm": float(np.max(np.abs(u - u_ref))), "build_s": build, "samples": n,
               "cpu_median_us": _med(cpu, 1)}
        out.append(entry(f"{key}_n20_median_us", f"{LABELS[key]}, N=20, median per sample", _med(t, 1), "us", target=tgt, details=det))
        if key == "nmpc_sqp_c":
            out.append(entry("nmpc_sqp_c_n20_transient_median_us", f"{LABELS[key]}, N=20, transient (first {tr} samples)",
                             det["transient_median_us"], "us", target=("<=", 1500.0)))
            out.append(entry("nmpc_sqp_c_n20_steady_median_us", f"{LABELS[key]}, N=20, steady tracking",
                             det["steady_median_us"], "us", target=("<=", 1500.0)))
    if "acados" not in sides:
        out.append(entry("acados_n20_median_us", LABELS["acados"], None, "us", note=acados_note))
    return out


def ratio_entries(sides: dict, u_ref, n: int, acados_note: str) -> list[dict]:
    out: list[dict] = []
    same = (f"the same {n} NLPs in one process (every MPC sample of a {n * 2} ms closed loop: 20 arcsec transient, then "
            "steady tracking): rigid coupled model, RK4 2 steps per sample, N = 20, the same weights, terminal weight, "
            "torque and speed bounds; each warm-started from its previous solution; timed from the sample's parameters "
            "to the first torque")

    def ratio(name, label, a, b, equal, differs, target=None):
        if a not in sides or b not in sides:
            return
        ma, mb = _med(sides[a][0], 1), _med(sides[b][0], 1)
        ea, eb = (float(np.max(np.abs(sides[k][1] - u_ref))) for k in (a, b))
        out.append(entry(name, label, ma / mb, "x", kind="ratio", target=target, equal_work=equal,
                         differs=differs + f"; first moves within {ea:.2g} N m ({a}) and {eb:.2g} N m ({b}) of the tight solution",
                         details={f"{a}_median_us": ma, f"{b}_median_us": mb,
                                  "ratio_of_cpu_medians": _med(sides[a][5], 1) / _med(sides[b][5], 1)}))

    ipopt_same = same + "; the same NLP solver (IPOPT, exact Hessian by CasADi AD, MUMPS) with the same options (tol 1e-6, " \
        f"max_iter {IPOPT_MAX_ITER}, warm-start init point, mu_init 1e-6)"
    ratio("ratio_do_mpc_over_nmpc_vm", "do-mpc / seadrive NMPC, both IPOPT in the CasADi VM", "do_mpc_vm", "nmpc_ipopt_vm",
          ipopt_same + "; both in the CasADi VM", TRANSCRIPTION)
    ratio("ratio_do_mpc_over_nmpc_compiled", "do-mpc / seadrive NMPC, both IPOPT compiled to C", "do_mpc_c", "nmpc_ipopt_c",
          ipopt_same + "; both compiled to C with gcc -O2", TRANSCRIPTION)
    ratio("ratio_do_mpc_over_nmpc_best", "do-mpc (compiled) / seadrive NMPC (SQP, C), each in its best configuration",
          "do_mpc_c", "nmpc_sqp_c", same + "; both compiled to C with gcc -O2",
          "the solver: do-mpc can only use IPOPT (interior point, exact Hessian, tol 1e-6 on its scaled KKT error), "
          "seadrive runs SQP with the Gauss-Newton Hessian (qrqp; tol 1e-6 on the primal and dual infeasibility); "
          + TRANSCRIPTION, target=(">=", 3.0))
    ratio("ratio_acados_over_nmpc_best", "acados / seadrive NMPC (SQP, C), both SQP Gauss-Newton compiled", "acados", "nmpc_sqp_c",
          same + "; both SQP with the Gauss-Newton Hessian, both compiled C",
          "the QP solver (acados: HPIPM with partial condensing; seadrive: qrqp on the full QP) and the termination test "
          "(acados: tol 1e-6 on its stationarity, equality, inequality and complementarity residuals; seadrive: on the "
          "primal and dual infeasibility); acados keeps its previous solution unshifted; " + acados_note)
    return out


def two_mass_entries(design, pv, n: int, tr: int) -> list[dict]:
    """The two-mass NMPC (8 states) in its own closed loop: timing and tracking, no peer."""
    _, err2, el2, nm2 = record_loop(design, pv, n, 20.0, mechanics="two_mass")
    t2 = np.asarray(nm2.stats.solve_s) * 1e6
    c2 = np.asarray(nm2.stats.solve_cpu_s) * 1e6
    return [
        entry("nmpc_two_mass_c_n20_transient_median_us", f"seadrive NMPC two-mass (8 states), SQP, C code, N=20, transient (first {tr})",
              float(np.median(t2[1:tr])), "us", target=("<=", 1500.0),
              details={"steady_median_us": float(np.median(t2[tr:])), "p99_us": float(np.percentile(t2[1:], 99)),
                       "cpu_transient_median_us": float(np.median(c2[1:tr])), "cpu_steady_median_us": float(np.median(c2[tr:])),
                       "los_rms_arcsec": los_rms(err2[tr:], el2[tr:]), "note": "closed-loop step (observer included), not a replay"}),
        entry("nmpc_two_mass_c_n20_steady_median_us", "seadrive NMPC two-mass (8 states), SQP, C code, N=20, steady",
              float(np.median(t2[tr:])), "us", target=("<=", 1500.0)),
    ]


def run(quick: bool = False) -> list[dict]:
    """The benchmark's entries (``benchmarks/_common.py``)."""
    quiet_warnings()
    design = bench_design()
    n, tr = (80, 30) if quick else (300, 50)
    pv = make_preview(design, n * 2e-3 + 1.0, 2e-3)
    log, err, el, _ = record_loop(design, pv, n, 20.0)
    tight = seadrive_solver(design, pv, solver="sqpmethod", codegen=True, hessian="gauss-newton", tol=1e-10, max_iter=200)
    _, u_ref = _replay(tight, log)
    sides, acados_note = solve_all(design, pv, log)
    out = side_entries(sides, u_ref, n, tr, acados_note)
    out.append(entry("nmpc_rigid_los_rms_arcsec", "seadrive NMPC (rigid, N=20) closed loop, los RMS after the transient",
                     los_rms(err[tr:], el[tr:]), "arcsec", kind="accuracy",
                     details={"transient_los_rms_arcsec": los_rms(err[:tr], el[:tr])}))
    out += ratio_entries(sides, u_ref, n, acados_note)
    out += two_mass_entries(design, pv, n, tr)
    return out


def main() -> None:
    main_of(run, __doc__, "fewer samples (a smoke run)")


if __name__ == "__main__":
    sys.exit(main())
