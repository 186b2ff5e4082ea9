"""Benchmark: evaluating the nonlinear two-axis plant (seadrive.plant.nonlinear.NonlinearPlant).

Measured side by side in one process, medians of several repeats:

* ``f`` on one state: one CasADi ``Function`` call from Python (``f_numpy``), the cost the
  Python-stepped MPC loop pays per call;
* ``f`` on 10 000 states at once (``f_numpy`` with a matrix: ``f.map``), per state;
* one simulated minute at 2 kHz with 4 RK4 sub-steps (480 000 RK4 steps, open loop,
  constant inputs) built once as a CasADi ``mapaccum``, against a Python loop of RK4 steps
  calling ``f_numpy`` (timed on 2 000 steps and scaled: it is linear in steps).

    .venv/bin/python benchmarks/plant.py [--json]
"""

from __future__ import annotations

import argparse
import json

import casadi as ca
import numpy as np

from _common import ROOT, entry, median_time
from seadrive.config.loader import load_design
from seadrive.plant.nonlinear import EXO_NAMES, NonlinearPlant, rk4


def _median_time(fn, repeat: int) -> float:
    return median_time(fn, repeat)[0]


def _setup(design: str):
    """The plant (Stribeck friction), gravity only, constant torques, a moving state."""
    p = NonlinearPlant(load_design(design), friction="stribeck")
    w = np.zeros(len(EXO_NAMES))
    w[EXO_NAMES.index("gz")] = 9.80665
    u = np.array([100.0, 20.0])
    x0 = p.x0(az=0.3, el=0.6, az_rate=0.01, el_rate=0.005)
    return p, w, u, x0


def _mapaccum(p, u, w, h: float, n: int) -> ca.Function:
    """``n`` RK4 steps of ``h`` (the package's :func:`rk4`, ``u`` and ``w`` constant) as one mapaccum."""
    x = ca.SX.sym("x", p.n_state)
    step = ca.Function("rk4", [x], [rk4(p.f, h, 1)(x, u, w)])
    return step.mapaccum(n)


def _python_rk4(p, x0, u, w, h: float, n: int) -> None:
    """The same ``n`` RK4 steps in a Python loop calling ``f_numpy``."""
    xv = x0.copy()
    for _ in range(n):
        a = p.f_numpy(xv, u, w)
        b = p.f_numpy(xv + h / 2 * a, u, w)
        c = p.f_numpy(xv + h / 2 * b, u, w)
        e = p.f_numpy(xv + h * c, u, w)
        xv = xv + h / 6 * (a + 2 * b + 2 * c + e)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--design", default=str(ROOT / "designs" / "tushev2015.toml"))
    args = ap.parse_args()
    p, w, u, x0 = _setup(args.design)

    t_one = _median_time(lambda: [p.f_numpy(x0, u, w) for _ in range(1000)], 5) / 1000
    X = np.tile(x0[:, None], (1, 10_000)) * (1 + 1e-3 * np.random.default_rng(0).standard_normal((p.n_state, 10_000)))
    p.f_numpy(X, u, w)  # build the map once
    t_map = _median_time(lambda: p.f_numpy(X, u, w), 5) / 10_000

    h = 0.5e-3 / 4
    n_steps = 480_000
    roll = _mapaccum(p, u, w, h, n_steps)
    t_roll = _median_time(lambda: roll(x0), 3)
    t_py = _median_time(lambda: _python_rk4(p, x0, u, w, h, 2000), 3) * n_steps / 2000
    res = {
        "n_state": p.n_state,
        "f_one_call_us": t_one * 1e6,
        "f_mapped_per_state_us": t_map * 1e6,
        "rollout_60s_mapaccum_s": t_roll,
        "rollout_60s_python_loop_s": t_py,
        "ratio_python_over_mapaccum": t_py / t_roll,
    }
    if args.json:
        print(json.dumps(res))
        return
    print(f"NonlinearPlant ({p.n_state} states, stribeck friction, current loop, two-mass)")
    print(f"  f, one call from Python      {res['f_one_call_us']:9.2f} us")
    print(f"  f, mapped over 10 000 states {res['f_mapped_per_state_us']:9.3f} us per state")
    print(f"  60 s at 2 kHz x 4 RK4 steps  {t_roll:9.3f} s  (CasADi mapaccum, built once)")
    print(f"  the same, Python RK4 loop    {t_py:9.1f} s  (scaled from 2000 steps)  ratio {t_py / t_roll:.0f}x")


def run(quick: bool = False) -> list[dict]:
    """Entries for ``benchmarks/run.py`` (``benchmarks/_common.py``); the RK4 comparison on the
    same 2 000 steps on both sides (nothing scaled)."""
    p, w, u, x0 = _setup(str(ROOT / "designs" / "tushev2015.toml"))
    t_one = _median_time(lambda: [p.f_numpy(x0, u, w) for _ in range(1000)], 5) / 1000
    h, n = 0.5e-3 / 4, 2000
    roll = _mapaccum(p, u, w, h, n)
    roll(x0)
    t_roll = _median_time(lambda: roll(x0), 5)
    t_py = _median_time(lambda: _python_rk4(p, x0, u, w, h, n), 3)
    return [
        entry("plant_f_one_call_us", f"NonlinearPlant f ({p.n_state} states), one call from Python", t_one * 1e6, "us"),
        entry("ratio_python_rk4_over_mapaccum", f"Python RK4 loop / CasADi mapaccum, the same {n} RK4 steps", t_py / t_roll, "x",
              kind="ratio", equal_work=f"the same {n} RK4 steps of the same plant from the same state, one process",
              differs="the loop in Python (4 f calls per step) against one mapaccum call in the CasADi VM",
              details={"mapaccum_s": t_roll, "python_s": t_py}),
    ]


if __name__ == "__main__":
    main()
