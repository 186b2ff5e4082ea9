"""Benchmark: the exported C controller's step against the Python-side step it replaces.

Targets: the C step of the cascade (both axes) <= 1 us per sample on this machine, printed
beside the Python-side ``CascadeController.step`` (ratio). The LQG's C step (both axes: the
Kalman estimators with the delay line, the LQ feedback, the schedule's interpolation of every
number in the measured elevation) is measured the same way, beside ``LqgController.step``
(no target of its own).

Equal work: both step the same controller over the same record (``replay.csv`` of a
``seadrive export``: the inputs of one closed-loop run, every drive sample), from the same
initial state, in their best configuration: the C built by the export's own Makefile (``-O2``)
and timed inside C over the whole record (a small harness beside ``replay.c``: wall clock and
process CPU time around the stepping loop alone, the file parsed before); Python through
``step(Measurement)`` (the simulator's interface, one CasADi ``Function`` call per sample) and,
as its lower bound, the bare CasADi call ``fn(x, y)`` on a prepared vector. Medians over
``--repeat`` runs. The SIL path (ctypes into the same C, what ``exported:DIR`` costs per sample
in the simulator) is printed too. Both must agree: the C's torques equal Python's.

``run()`` (the runner's contract, ``benchmarks/run.py``): both controllers over the design's
default run (``quick``: a 5 s record, fewer repeats).

    .venv/bin/python benchmarks/export.py [--controller cascade|lqg|both] [--dir EXPORT] [--duration 60]
                                          [--repeat 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import entry
from seadrive.config import load_design
from seadrive.controllers.base import Measurement
from seadrive.controllers.export import cgen, replay
from seadrive.controllers.export.sil import ExportedController
from seadrive.jobs.export import job_export
from seadrive.sim.simulator import cached_controller

ROOT = Path(__file__).resolve().parents[1]

BENCH_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "controller.h"
/* times the stepping loop over the rows of a replay.csv: wall and CPU ns per sample */
int main(int argc, char **argv)
{
    FILE *f = fopen(argv[1], "r");
    char line[4096];
    double *rows = NULL;
    size_t n = 0, cap = 0, k;
    int header = 0, i;
    seadrive_ctl_t ctl;
    seadrive_ctl_in_t in;
    seadrive_ctl_out_t out;
    struct timespec w0, w1, c0, c1;
    double sink = 0.0;
    (void)argc;
    if (f == NULL) return 2;
    while (fgets(line, (int)sizeof line, f) != NULL) {
        char *p = line, *e;
        if (line[0] == '#') continue;
        if (!header) { header = 1; continue; }
        if (n == cap) { cap = cap ? 2 * cap : 4096; rows = (double *)realloc(rows, cap * 11 * sizeof(double)); }
        strtod(p, &e); p = e + 1;  /* t_s */
        for (i = 0; i < 11; ++i) { rows[n * 11 + (size_t)i] = strtod(p, &e); p = e + 1; }
        ++n;
    }
    fclose(f);
    seadrive_ctl_init(&ctl);
    clock_gettime(CLOCK_MONOTONIC, &w0);
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
    for (k = 0; k < n; ++k) {
        const double *r = rows + k * 11;
        in.az_rad = r[0]; in.el_rad = r[1]; in.gyro_p_rad_s = r[2]; in.gyro_q_rad_s = r[3];
        in.gyro_r_rad_s = r[4]; in.ref_az_rad = r[5]; in.ref_el_rad = r[6]; in.ref_az_rate_rad_s = r[7];
        in.ref_el_rate_rad_s = r[8]; in.ref_az_accel_rad_s2 = r[9]; in.ref_el_accel_rad_s2 = r[10];
        seadrive_ctl_step(&ctl, &in, &out);
        sink += out.torque_az_nm + out.torque_el_nm;
    }
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
    clock_gettime(CLOCK_MONOTONIC, &w1);
    printf("%lu %.3f %.3f %.17g\n", (unsigned long)n,
           ((double)(w1.tv_sec - w0.tv_sec) * 1e9 + (double)(w1.tv_nsec - w0.tv_nsec)) / (double)n,
           ((double)(c1.tv_sec - c0.tv_sec) * 1e9 + (double)(c1.tv_nsec - c0.tv_nsec)) / (double)n, sink);
    free(rows);
    return 0;
}
"""


def c_times(folder: Path, repeat: int) -> dict:
    """Median wall and CPU ns per C step over the record, and the replay's own line."""
    with cgen.private_dir() as tmp:
        t = Path(tmp)
        for n in ("controller.h", "controller.c", "replay.c", "Makefile", "replay.csv"):
            (t / n).write_bytes((folder / n).read_bytes())
        (t / "bench.c").write_text(BENCH_C)
        subprocess.run(["make", "-s", "all"], cwd=t, check=True)
        subprocess.run(["cc", *cgen.CFLAGS, "bench.c", "libseadrive_ctl.a", "-lm", "-o", "bench"], cwd=t, check=True)
        walls, cpus = [], []
        for _ in range(repeat):
            n, w, c, _sink = subprocess.run(["./bench", "replay.csv"], cwd=t, capture_output=True, text=True,
                                            check=True).stdout.split()
            walls.append(float(w))
            cpus.append(float(c))
        line = subprocess.run(["./replay", "replay.csv"], cwd=t, capture_output=True, text=True).stdout.strip()
    return {"samples": int(n), "wall_ns": statistics.median(walls), "cpu_ns": statistics.median(cpus),
            "wall_ns_all": walls, "replay": line}


def python_times(design, Y: np.ndarray, repeat: int, n_max: int, controller: str = "cascade") -> dict:
    """Median us per ``step(Measurement)`` and per bare CasADi call over the first ``n_max`` rows."""
    ctl = cached_controller(design, controller)
    fn = ctl.symbolic()
    Y = Y[:n_max]
    meas = [Measurement(k * ctl.dt, y[0:2].copy(), y[2:5].copy(), y[5:7].copy(), y[7:9].copy(), y[9:11].copy())
            for k, y in enumerate(Y)]
    step, bare, cpu = [], [], []
    u_py = None
    for _ in range(repeat):
        ctl.reset()
        t0, c0 = time.perf_counter(), time.process_time()
        u_py = [ctl.step(m) for m in meas]
        step.append((time.perf_counter() - t0) / len(meas) * 1e6)
        cpu.append((time.process_time() - c0) / len(meas) * 1e6)
        x = ctl.x0()
        t0 = time.perf_counter()
        for y in Y:
            x, _u = fn(x, y)
        bare.append((time.perf_counter() - t0) / len(Y) * 1e6)
    return {"samples": len(meas), "step_us": statistics.median(step), "step_cpu_us": statistics.median(cpu),
            "bare_us": statistics.median(bare), "u": np.array(u_py)}


def sil_times(folder: Path, Y: np.ndarray, repeat: int, n_max: int) -> dict:
    c = ExportedController(folder)
    Y = Y[:n_max]
    meas = [Measurement(0.0, y[0:2].copy(), y[2:5].copy(), y[5:7].copy(), y[7:9].copy(), y[9:11].copy()) for y in Y]
    out = []
    u = None
    for _ in range(repeat):
        c.reset()
        t0 = time.perf_counter()
        u = [c.step(m) for m in meas]
        out.append((time.perf_counter() - t0) / len(meas) * 1e6)
    return {"step_us": statistics.median(out), "u": np.array(u)}


def measure(design, controller: str, *, folder: Path | None = None, duration: float | None = None, repeat: int = 5,
            python_samples: int = 40000) -> dict:
    """Export ``controller`` (or take the export in ``folder``) and time its C, Python and SIL steps."""
    with tempfile.TemporaryDirectory() as tmp:
        if folder is None:
            folder = Path(tmp) / "export"
            job_export(design, folder, controller=controller, duration_s=duration, quiet=True)
        _tol, _t, Y, U = replay.read_replay(folder / "replay.csv")
        c = c_times(folder, repeat)
        py = python_times(design, Y, max(1, repeat // 2), python_samples, controller)
        sil = sil_times(folder, Y, max(1, repeat // 2), python_samples)
    n = py["samples"]
    return {
        "controller": controller, "samples_c": c["samples"], "c_step_ns_wall": c["wall_ns"],
        "c_step_ns_cpu": c["cpu_ns"], "python_step_us": py["step_us"], "python_step_cpu_us": py["step_cpu_us"],
        "casadi_call_us": py["bare_us"], "sil_ctypes_step_us": sil["step_us"],
        "ratio_python_over_c": py["step_us"] * 1e3 / c["wall_ns"],
        "ratio_casadi_call_over_c": py["bare_us"] * 1e3 / c["wall_ns"],
        "python_vs_record_max_nm": float(np.max(np.abs(py["u"] - U[:n]))),
        "sil_vs_record_max_nm": float(np.max(np.abs(sil["u"] - U[:n]))), "python_samples": n,
        "replay": c["replay"], "load_1min": os.getloadavg()[0],
        "target_c_step_ns": 1000.0 if controller == "cascade" else None,
    }


def run(quick: bool = False) -> list[dict]:
    """The benchmark's entries (``benchmarks/_common.py``): per controller the C step and the
    Python step over the C step."""
    design = load_design(ROOT / "designs" / "tushev2015.toml")
    out = []
    for controller in ("cascade", "lqg"):
        r = measure(design, controller, duration=5.0 if quick else None, repeat=3 if quick else 5,
                    python_samples=4000 if quick else 40000)
        details = {k: v for k, v in r.items() if k not in ("controller",)}
        out.append(entry(f"c_step_{controller}_ns", f"exported {controller} of tushev2015, C step of both axes (-O2, "
                         f"{r['samples_c']} samples of the {'5 s' if quick else 'default'} run)", r["c_step_ns_wall"], "ns",
                         target=("<=", 1000.0) if controller == "cascade" else None, details=details))
        out.append(entry(f"python_over_c_{controller}", f"{controller}: Python step(Measurement) / C step",
                         r["ratio_python_over_c"], "x", kind="ratio",
                         equal_work="the same controller update over the same recorded inputs from the same state; "
                                    "torques equal (max differences in details)",
                         differs="Python timed on the first python_samples rows (per-sample time), C on all"))
    return out


def _print(design, r: dict) -> None:
    tgt = r["target_c_step_ns"]
    met = "" if tgt is None else f"   (target <= {tgt:g} ns: {'met' if r['c_step_ns_wall'] <= tgt else 'NOT met'})"
    print(f"exported {r['controller']} of {design.name}, both axes, {r['samples_c']} samples "
          f"(load {r['load_1min']:.1f}):")
    print(f"  C step (export's -O2)      {r['c_step_ns_wall']:8.1f} ns wall, {r['c_step_ns_cpu']:.1f} ns CPU{met}")
    print(f"  Python step(Measurement)   {1e3 * r['python_step_us']:8.0f} ns  ({r['ratio_python_over_c']:.0f}x the C "
          "step)")
    print(f"  bare CasADi call fn(x, y)  {1e3 * r['casadi_call_us']:8.0f} ns  ({r['ratio_casadi_call_over_c']:.0f}x)")
    print(f"  SIL step through ctypes    {1e3 * r['sil_ctypes_step_us']:8.0f} ns")
    print(f"  agreement with the record: Python {r['python_vs_record_max_nm']:.3g} N m, SIL "
          f"{r['sil_vs_record_max_nm']:.3g} N m; {r['replay']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--controller", choices=("cascade", "lqg", "both"), default="both")
    ap.add_argument("--dir", type=Path, default=None, help="an existing export folder (default: export now)")
    ap.add_argument("--design", default=str(ROOT / "designs" / "tushev2015.toml"))
    ap.add_argument("--duration", type=float, default=None, help="record length in s (default the design's)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--python-samples", type=int, default=40000,
                    help="rows the Python steps are timed on (per-sample time; it is linear)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    design = load_design(a.design)
    names = ("cascade", "lqg") if a.controller == "both" else (a.controller,)
    if a.dir is not None and len(names) > 1:
        ap.error("--dir takes one export: pass --controller cascade or lqg")
    res = [measure(design, c, folder=a.dir, duration=a.duration, repeat=a.repeat, python_samples=a.python_samples)
           for c in names]
    if a.json:
        print(json.dumps(res, indent=1))
        return
    for r in res:
        _print(design, r)


if __name__ == "__main__":
    main()
