"""The closed-loop simulator: seadrive's compiled loop against its VM and Python paths,
python-control and scipy ``solve_ivp``, on the same closed loop and samples.

The loop: ``designs/tushev2015.toml``, cascade controller, nonlinear plant with Stribeck
friction (two-mass axes, current loop, all loads), encoders quantised and delayed, 2 kHz.
Every side runs the same first ``--span`` seconds (the same exogenous inputs, initial state
and controller) in one process, and its axis angles are compared with the compiled loop's:

* seadrive ``backend="c"`` (the period function as C, compiled once, cached);
* seadrive ``backend="vm"`` (the period function rolled out by CasADi ``mapaccum``);
* seadrive ``rollout_python(hold=False)``: the controller stepped from Python, the plant
  advanced one period per call in the CasADi VM;
* python-control ``input_output_response`` of one discrete ``nlsys`` of the whole loop whose
  update evaluates the controller once per sample and the plant period once (the RK4
  sub-steps of the same CasADi plant; outputs read from the state), the best python-control
  offers here (an ``interconnect`` of plant and controller evaluates the controller's
  output function 4-6 times per sample to resolve its algebraic loop);
* scipy ``solve_ivp`` (RK45, rtol 1e-6, atol 1e-10 rad: tighter, 1e-8 / 1e-12, took twice
  as long for the same agreement, 0.0063 arcsec, measured) on the continuous plant ``f`` between the
  samples, the same controller evaluated once per sample from Python, the torque held.

Also the absolute figures: 60 s of closed loop, compiled loop and whole run (inputs, loop,
metrics), against the 0.5 s target; and the ``--grid`` run of the default study (60 s target).

    python benchmarks/simulate.py [--quick]
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import seadrive as sd
from _common import ROOT, entry, main_of, median_time, quiet_warnings
from seadrive.sim.loop import plant_period_function
from seadrive.sim.rollout import rollout, rollout_python
from seadrive.units import ARCSEC
from seadrive.world.targets import _single_target


class Loop:
    """The pieces every side needs: spec, inputs over the span, initial states, encoder."""

    def __init__(self, sim: sd.Simulator, target, span_s: float) -> None:
        self.sim, self.spec = sim, sim.spec
        sc = sim.scenario(target)
        self.n = n = int(round(span_s / sim.spec.dt))
        self.w = np.ascontiguousarray(sc.conditions.w[: n + 1])
        self.y = np.ascontiguousarray(sc.y_ext[:n])
        ref = sc.ref
        self.x0 = sim.plant.x0(float(ref.az[0]), float(ref.el[0]), float(ref.az_rate[0]), float(ref.el_rate[0]))
        sim.controller.reset()
        self.c0 = np.asarray(sim.controller.x0(), float)
        self.q = np.asarray(sim.spec.encoder_step, float)
        self.lim = np.asarray(sim.spec.torque_limit, float)
        self.ia, self.ie = sim.plant.index("az"), sim.plant.index("el")

    def read(self, x) -> np.ndarray:
        a = np.asarray(self.spec.encoder(x), float).reshape(-1)
        q = self.q
        return np.where(q > 0, q * np.floor(a / np.where(q > 0, q, 1.0) + 0.5), a)


def python_control(lp: Loop):
    """python-control: the whole loop as one discrete ``nlsys``; returns (angles (n, 2), calls)."""
    import control

    spec = lp.spec
    pp = plant_period_function(spec)
    ctrl = spec.ctrl
    nx, nc, nw, m = spec.n_x, spec.n_c, spec.n_w, spec.delay_samples
    calls = [0]

    def upd(t, z, u, params):
        x, c, fifo = z[:nx], z[nx : nx + nc], z[nx + nc : nx + nc + 2 * m]
        r = lp.read(x)
        seen = fifo[:2] if m else r
        calls[0] += 1
        c1, uc = ctrl(c, np.concatenate([seen, u[2 * nw :]]))
        ua = np.clip(np.asarray(uc, float).reshape(-1), -lp.lim, lp.lim)
        x1 = np.asarray(pp(x, ua, u[:nw], u[nw : 2 * nw]), float).reshape(-1)
        fifo1 = np.concatenate([fifo[2:], r]) if m else fifo
        return np.concatenate([x1, np.asarray(c1, float).reshape(-1), fifo1])

    def out(t, z, u, params):
        return z[[lp.ia, lp.ie]]

    ns = nx + nc + 2 * m
    sys_ = control.nlsys(upd, out, dt=spec.dt, states=ns, inputs=2 * nw + spec.n_ext, outputs=2, name="closed_loop")
    fifo0 = np.tile(lp.read(lp.x0), m)
    z0 = np.concatenate([lp.x0, lp.c0, fifo0])
    U = np.hstack([lp.w[:-1], lp.w[1:], lp.y]).T
    T = np.arange(lp.n) * spec.dt
    resp = control.input_output_response(sys_, T, U, z0)
    return resp.states[[lp.ia, lp.ie]].T, calls[0]


def scipy_ivp(lp: Loop, rtol: float = 1e-6, atol: float = 1e-10):
    """solve_ivp between the samples, the controller once per sample; returns (angles, rhs calls)."""
    from scipy.integrate import solve_ivp

    spec = lp.spec
    f, ctrl, dt, m = lp.sim.plant.f, spec.ctrl, spec.dt, spec.delay_samples
    x, c = lp.x0.copy(), lp.c0.copy()
    fifo = [lp.read(x)] * m
    ang = np.empty((lp.n, 2))
    nfev = 0
    for k in range(lp.n):
        ang[k] = x[[lp.ia, lp.ie]]
        r = lp.read(x)
        if m:
            seen = fifo.pop(0)
            fifo.append(r)
        else:
            seen = r
        c1, uc = ctrl(c, np.concatenate([seen, lp.y[k]]))
        c = np.asarray(c1, float).reshape(-1)
        u = np.clip(np.asarray(uc, float).reshape(-1), -lp.lim, lp.lim)
        w0, w1, t0 = lp.w[k], lp.w[k + 1], k * dt

        def rhs(t, xx, u=u, w0=w0, w1=w1, t0=t0):
            s = (t - t0) / dt
            return np.asarray(f(xx, u, w0 + s * (w1 - w0)), float).reshape(-1)

        sol = solve_ivp(rhs, (t0, t0 + dt), x, method="RK45", rtol=rtol, atol=atol)
        nfev += sol.nfev
        x = sol.y[:, -1]
    return ang, nfev


def same_loop(sim: sd.Simulator, target, span_s: float, repeat: int) -> list[dict]:
    lp = Loop(sim, target, span_s)
    spec = lp.spec

    def c_run():
        return rollout(spec, lp.x0, lp.c0, lp.w, lp.y, fn=sim._fn, lib=sim._lib, backend="c")

    ref = c_run()
    ang_ref = ref.x[:, [lp.ia, lp.ie]]
    t_c, _ = median_time(c_run, repeat)
    t_vm, _ = median_time(lambda: rollout(spec, lp.x0, lp.c0, lp.w, lp.y, fn=sim._fn, backend="vm"), max(1, repeat // 3))
    ro_vm = rollout(spec, lp.x0, lp.c0, lp.w, lp.y, fn=sim._fn, backend="vm")
    t0 = time.perf_counter()
    ro_py = rollout_python(spec, sim.controller, lp.x0, lp.w, lp.y, hold=False)
    t_py = time.perf_counter() - t0
    t0 = time.perf_counter()
    ang_pc, pc_calls = python_control(lp)
    t_pc = time.perf_counter() - t0
    t0 = time.perf_counter()
    ang_ivp, nfev = scipy_ivp(lp)
    t_ivp = time.perf_counter() - t0

    def diff(a):
        return float(np.max(np.abs(a - ang_ref)) / ARCSEC)

    d_vm, d_py, d_pc, d_ivp = diff(ro_vm.x[:, [lp.ia, lp.ie]]), diff(ro_py.x[:, [lp.ia, lp.ie]]), diff(ang_pc), diff(ang_ivp)
    n = lp.n
    same = (f"the same closed loop over the same {n} samples ({span_s:g} s at 2 kHz) in one process: tushev2015, cascade, "
            "nonlinear plant (two-mass, current loop, Stribeck friction, all loads), quantised and delayed encoders, "
            "the same exogenous inputs and initial state")
    out = [
        entry("sim_span_c_s", f"seadrive compiled loop (C), {span_s:g} s simulated", t_c, "s", details={"samples": n, "repeats": repeat}),
        entry("sim_span_vm_s", f"seadrive loop in the CasADi VM (mapaccum), {span_s:g} s simulated", t_vm, "s",
              details={"max_angle_difference_arcsec": d_vm}),
        entry("sim_span_python_s", f"seadrive Python rollout (controller stepped from Python), {span_s:g} s", t_py, "s",
              details={"max_angle_difference_arcsec": d_py}),
        entry("sim_span_python_control_s", f"python-control input_output_response, {span_s:g} s", t_pc, "s",
              details={"max_angle_difference_arcsec": d_pc, "controller_calls_per_sample": pc_calls / n}),
        entry("sim_span_solve_ivp_s", f"scipy solve_ivp (RK45) between samples, {span_s:g} s", t_ivp, "s",
              details={"max_angle_difference_arcsec": d_ivp, "rhs_calls_per_sample": nfev / n}),
        entry("ratio_python_control_over_sim_c", "python-control / seadrive compiled loop, same loop and samples", t_pc / t_c, "x",
              kind="ratio", target=(">=", 100.0), equal_work=same + "; the same RK4 sub-steps of the same CasADi plant and the "
              f"controller once per sample ({pc_calls / n:.2f} calls per sample counted)",
              differs=f"python-control steps the loop from Python (callbacks into CasADi); angles agree to {d_pc:.1e} arcsec",
              details={"seadrive_s": t_c, "python_control_s": t_pc}),
        entry("ratio_solve_ivp_over_sim_c", "scipy solve_ivp / seadrive compiled loop, same loop and samples", t_ivp / t_c, "x",
              kind="ratio", equal_work=same + "; the controller once per sample at the same sample times, the torque held",
              differs=(f"the integrator: adaptive RK45 (rtol 1e-6, atol 1e-10 rad; {nfev / n:.1f} plant evaluations per sample) "
                       f"against 2 fixed RK4 steps per sample (8 evaluations); angles agree to {d_ivp:.2g} arcsec"),
              details={"seadrive_s": t_c, "solve_ivp_s": t_ivp}),
        entry("ratio_vm_over_sim_c", "seadrive VM backend / compiled loop", t_vm / t_c, "x", kind="ratio",
              equal_work=same + "; the same period function", differs="CasADi's virtual machine instead of the C code",
              details={"seadrive_c_s": t_c, "seadrive_vm_s": t_vm}),
        entry("ratio_python_rollout_over_sim_c", "seadrive Python rollout / compiled loop", t_py / t_c, "x", kind="ratio",
              equal_work=same, differs="the controller stepped from Python and the plant period called once per sample in the VM",
              details={"seadrive_c_s": t_c, "seadrive_python_s": t_py}),
    ]
    return out


def full_run(sim: sd.Simulator, target, label: str, repeat: int) -> list[dict]:
    sim.run(target, label=label)  # warm-up (inputs cache, library loaded)
    runs, loops = [], []
    for _ in range(repeat):
        sim.__dict__.get("_conditions", {}).clear()  # time the whole run, inputs included
        t0 = time.perf_counter()
        res = sim.run(target, label=label)
        runs.append(time.perf_counter() - t0)
        loops.append(res.info["loop_s"])
    det = {"samples": int(res.t.size), "repeats": repeat, "backend": res.info["backend"], "los_rms_arcsec": res.errors.stats["los"].rms}
    return [
        entry("sim_60s_loop_s", "seadrive compiled loop, 60 s at 2 kHz (cascade, Stribeck friction)", statistics.median(loops), "s",
              target=("<=", 0.5), details=det),
        entry("sim_60s_run_s", "seadrive whole run, 60 s (inputs, loop, metrics)", statistics.median(runs), "s", target=("<=", 0.5)),
    ]


def grid(design) -> list[dict]:
    import resource

    from seadrive.analysis.grid import run_grid

    def cpu():
        a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime

    la = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), cpu()
        doc = run_grid(design, Path(tmp), controller="cascade", workers=os.cpu_count(), quiet=True).to_dict()
        wall = time.perf_counter() - t0
    pts = len(doc["grid"]["az_deg"]) * len(doc["grid"]["el_deg"])
    return [entry("sim_grid_s", f"seadrive simulate --grid, {pts} points x 60 s, {doc['workers']} processes", wall, "s",
                  target=("<=", 60.0), details={"cpu_s": cpu() - c0, "load_average_1min_start": la, "points": pts})]


def run(quick: bool = False) -> list[dict]:
    """The benchmark's entries (``benchmarks/_common.py``)."""
    quiet_warnings()
    design = sd.load_design(ROOT / "designs" / "tushev2015.toml")
    sim = sd.Simulator(design, "cascade", friction="stribeck")
    target, label = _single_target(design)
    out = full_run(sim, target, label, 3 if quick else 7)
    out += same_loop(sim, target, 0.5 if quick else 1.0, 5 if quick else 21)
    if not quick:
        out += grid(design)
    return out


def main() -> None:
    main_of(run, __doc__, "fewer samples, no grid (a smoke run)")


if __name__ == "__main__":
    sys.exit(main())
