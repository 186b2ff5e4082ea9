"""seadrive's faster forms of python-control computations give python-control's numbers.

The design loop evaluates margins, frequency responses and step responses hundreds of times;
``frd_margins``, ``solve_response`` and ``step_output`` compute them as python-control does
(same spline, same roots, same solves, same recurrence) without its per-point Python loops.
They must return the same numbers, bit for bit, on loops like the drive's: a sampled
two-mass axis with a delay and a PI speed / P position cascade at several gains (stable,
marginal and unstable loops, several crossings).
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

from seadrive.controllers.cascade.loops import solve_response, step_output
from seadrive.controllers.margins import frd_margins

DT = 5e-4


def _axis_plant() -> control.StateSpace:
    """Torque -> load angle of a two-mass axis (motor 2, load 20 kg m^2, 40 Hz resonance), ZOH at 2 kHz."""
    jm, jl, c = 2.0, 20.0, 30.0
    k = (2 * np.pi * 40.0) ** 2 * jm * jl / (jm + jl)
    a = np.array([[0, 1, 0, 0], [-k / jm, -c / jm, k / jm, c / jm], [0, 0, 0, 1], [k / jl, c / jl, -k / jl, -c / jl]])
    b = np.array([[0.0], [1 / jm], [0.0], [0.0]])
    cm = np.array([[0.0, 0.0, 1.0, 0.0]])
    return control.c2d(control.ss(a, b, cm, 0.0), DT)


def _loop(kv: float, delay: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """``L(e^{jwT})`` of a PI speed loop and P position loop around the axis, on 2000 log frequencies."""
    w = 2 * np.pi * np.logspace(-3, np.log10(0.999 / (2 * DT)), 2000)
    z = np.exp(1j * w * DT)
    p = solve_response(_axis_plant(), z)
    wi, kp = 2 * np.pi * 2.0, 2 * np.pi * 1.5
    cv = kv * (1 + wi * DT * z / (z - 1))
    d = (z - 1) / (DT * z)  # backward-difference speed
    return cv * (kp + d) * p * z ** (-delay), w


@pytest.mark.parametrize("kv", [30.0, 300.0, 1500.0, 6000.0, 20000.0])
def test_frd_margins_equal_python_control(kv):
    lz, w = _loop(kv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _sm, w180, wc, _ws = control.stability_margins(control.frd(lz, w), returnall=True)
    ours = frd_margins(lz, w)
    for name, ref, got in zip(("gm", "pm", "w_180", "wc"), (gm, pm, w180, wc), ours, strict=True):
        ref = np.asarray(ref, float)
        assert got.shape == ref.shape, f"{name}: {got.shape} != {ref.shape}"
        assert np.array_equal(got, ref), f"{name}: {got} != {ref}"


def test_frd_margins_finds_crossings():
    """Not vacuous: the loops above have gain and phase crossovers."""
    gm, pm, w180, wc = frd_margins(*_loop(1500.0))
    assert wc.size >= 1 and w180.size >= 1 and np.all(np.isfinite(pm))


def test_frd_margins_refuses_bad_grids():
    lz, w = _loop(300.0)
    with pytest.raises(ValueError):
        frd_margins(lz[:1], w[:1])
    with pytest.raises(ValueError):
        frd_margins(lz, w[::-1])


def test_solve_response_equals_python_control():
    sys = _axis_plant()
    z = np.exp(1j * 2 * np.pi * np.geomspace(0.01, 999.0, 3000) * DT)
    ref = np.asarray(sys(z)).reshape(-1)
    assert np.array_equal(solve_response(sys, z), ref)


def test_step_output_equals_python_control():
    """The closed position loop's unit-step response over 4 s, sample for sample."""
    kv = 1500.0
    p = _axis_plant()
    wi, kp = 2 * np.pi * 2.0, 2 * np.pi * 1.5
    z = control.tf([1.0, 0.0], [1.0], DT)
    k = kv * (1 + wi * DT * z / (z - 1)) * (kp + (z - 1) / (DT * z)) * z ** (-2)
    cl = control.feedback(control.series(control.tf2ss(k), p), 1, sign=-1)
    n = int(round(4.0 / DT))
    t = np.arange(n) * DT
    ref = control.step_response(cl, T=t).outputs.reshape(-1)
    got = step_output(cl, n)
    assert got.shape == ref.shape
    assert np.array_equal(got, ref)
    assert abs(ref[-1]) > 0.1  # the loop moves: the comparison is not of two zero series


def test_step_output_refuses_a_continuous_system():
    with pytest.raises(ValueError):
        step_output(control.ss([[-1.0]], [[1.0]], [[1.0]], 0.0), 10)
