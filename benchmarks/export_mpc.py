"""Benchmark: the exported linear MPC's C step against the Python-side step it replaces.

Target: the C step at an MPC sample (observer, window, friction model, QP data, OSQP's solve,
plan) <= 20 us at N = 20 on this machine, printed beside the Python-side
``LinearMPC.step`` at the same samples (ratio).

Equal work: both step the same controller (tushev2015's ``[controller.mpc]``, N = 20, condensed
QP, OSQP eps_abs 1e-3, warm-started) over the same record (``replay.csv`` of a
``seadrive export --controller mpc``: the inputs of one closed-loop run), in their best
configuration: the C built by the export's own Makefile (``-O2``, OSQP's sources ``-O2``),
each step timed inside C (``./replay``: CLOCK_MONOTONIC around the call, the file parsed
before; the record's state set before each MPC sample, outside the clock); Python through
``step(Measurement)`` (the simulator's interface; its own per-solve clock ``stats.solve_s``
around the same work). Medians over the MPC samples. Both reproduce the record's torques
(the replay's max error is printed).

    .venv/bin/python benchmarks/export_mpc.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from _common import ROOT, entry


def _c_steps(folder: Path) -> dict:
    """Build the export with its Makefile in a private folder and run ``./replay``: its two lines."""
    from seadrive.controllers.export import cgen

    with cgen.private_dir() as tmp:
        dst = Path(tmp) / "b"
        subprocess.run(["cp", "-r", str(folder), str(dst)], check=True)
        subprocess.run(["make", "-s", "replay"], cwd=dst, check=True)
        out = subprocess.run(["./replay", "replay.csv"], cwd=dst, capture_output=True, text=True, check=False).stdout
    return {k: float(v) for k, v in (kv.split("=") for kv in out.split())} | {"line": out.strip()}


def _python_steps(design, folder: Path) -> dict:
    """Step the native MPC over the record's inputs: its median per-solve time and agreement."""
    from seadrive.controllers.base import Measurement
    from seadrive.controllers.export.mpcreplay import read_mpc_replay
    from seadrive.sim.simulator import cached_controller

    ctl = cached_controller(design, "mpc")
    _tol, t, Y, U, _S = read_mpc_replay(folder / "replay.csv")
    ctl.reset()
    err = 0.0
    for k in range(t.size):
        y = Y[k]
        u = ctl.step(Measurement(float(t[k]), y[0:2].copy(), y[2:5].copy(), y[5:7].copy(), y[7:9].copy(),
                                 y[9:11].copy()))
        err = max(err, float(np.max(np.abs(u - U[k]))))
    s = np.asarray(ctl.stats.solve_s) * 1e6
    c = np.asarray(ctl.stats.solve_cpu_s) * 1e6
    return {"median_us": float(np.median(s)), "p99_us": float(np.percentile(s, 99)),
            "cpu_median_us": float(np.median(c)), "solves": int(s.size), "max_err_nm": err,
            "iters_median": float(np.median(ctl.stats.iters))}


def run(quick: bool = False) -> list[dict]:
    """The benchmark's entries (``benchmarks/_common.py``)."""
    from seadrive.config import load_design
    from seadrive.jobs.export import job_export

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    design = load_design(ROOT / "designs" / "tushev2015.toml")
    duration = 2.0 if quick else 10.0
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "export"
        job_export(design, folder, controller="mpc", duration_s=duration, quiet=True, check_c=False)
        c = _c_steps(folder)
        py = _python_steps(design, folder)
    c_us = c["median_mpc_step_ns"] * 1e-3
    det = {"c_p99_us": c["p99_mpc_step_ns"] * 1e-3, "c_mean_per_drive_sample_ns": c["mean_step_ns"],
           "mpc_samples": int(c["mpc_samples"]), "replay": c["line"], "python_median_us": py["median_us"],
           "python_p99_us": py["p99_us"], "python_cpu_median_us": py["cpu_median_us"],
           "python_vs_record_max_nm": py["max_err_nm"], "iters_median": py["iters_median"],
           "record_s": duration, "load_1min": os.getloadavg()[0]}
    return [
        entry("mpc_c_step_n20_median_us", f"exported OSQP MPC (C, N = 20), median step at an MPC sample over a "
              f"{duration:g} s record", c_us, "us", target=("<=", 20.0), details=det),
        entry("mpc_python_over_c_step", "Python LinearMPC.step / exported C step, medians at the MPC samples",
              py["median_us"] / c_us, "x", kind="ratio",
              equal_work="the same controller, record, samples, QP (N = 20, condensed), OSQP settings and warm starts",
              differs="C steps from the record's observer state at each MPC sample (replay anchoring); Python "
                      "follows its own (bit-identical to the record)", details=det),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 2 s record")
    args = ap.parse_args()
    for e in run(args.quick):
        print(json.dumps(e))


if __name__ == "__main__":
    sys.exit(main())
