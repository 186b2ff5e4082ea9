"""The LQG drive controller (seadrive.controllers.lqg).

Truths checked: the run-time CasADi update linearised at rest is the synthesis' controller
(one definition for both); the separation principle (the nominal closed loop's poles are the
LQ regulator's and the Kalman estimator's, plus the encoder delay line's zeros); integral
action with the disturbance estimate (a load torque's angle response falls as w^2 at low
frequency); the tracking feed-forward (the reference error falls faster than w^3: the tracking
state of a constant-acceleration reference is exact); the margins at the plant input of the
default weights on the paper's telescope; the registry.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from seadrive.controllers.base import Measurement
from seadrive.controllers.cascade.synthesis import plant_models
from seadrive.controllers.lqg.synthesis import (
    controller_paths,
    controller_statespace,
    design_lqg,
    synthesize_lqg_axis,
)
from seadrive.controllers.registry import available_controllers, make_controller
from seadrive.plant.linear import linear_model


@pytest.fixture(scope="module")
def lqg(tushev):
    return make_controller(tushev, "lqg")


def _fr(sys, z):
    a, b, c, d = (np.asarray(v, float) for v in (sys.A, sys.B, sys.C, sys.D))
    n = a.shape[0]
    return np.array([(c @ np.linalg.solve(zz * np.eye(n) - a, b))[0, 0] + d[0, 0] for zz in z])


@pytest.mark.parametrize("axis, el_deg", [("azimuth", 0.0), ("azimuth", 40.0), ("elevation", 0.0)])
def test_runtime_linearisation_is_the_synthesised_controller(lqg, axis, el_deg):
    el = math.radians(el_deg)
    lin = lqg.linearization(axis, el)
    a = lqg.lqg.at(axis, el)
    ref = controller_statespace(a)
    z = np.exp(1j * 2 * np.pi * np.array([0.01, 0.3, 3.0, 30.0, 300.0]) * a.dt)
    np.testing.assert_allclose(_fr(lin, z), _fr(ref, z), rtol=1e-7)


def test_closed_loop_poles_are_the_regulator_and_estimator_poles(tushev):
    """Separation principle, elevation axis (two-mass, current loop, 1 sample of delay)."""
    a = synthesize_lqg_axis(tushev, "elevation", 0.0)
    pm, _ = plant_models(tushev, "elevation", 0.0)
    k = controller_statespace(a)  # u = G y: positive feedback of the measured angle
    cl = control.feedback(pm, k, sign=+1)
    got = np.sort_complex(np.asarray(cl.poles(), complex))
    n, na = a.n, a.aa.shape[0]
    ar = np.zeros((n + 1, n + 1))
    ar[:n, :n] = a.aa[:n, :n]
    ar[n, :n] = a.dt * a.c_angle
    ar[n, n] = 1.0
    br = np.append(a.ba[:n], 0.0)
    reg = np.linalg.eigvals(ar - np.outer(br, np.append(a.kx, a.kz)))
    est = np.linalg.eigvals(a.aa @ (np.eye(na) - np.outer(a.lk, a.cy)))
    expected = np.sort_complex(np.concatenate([reg, est, np.zeros(a.delay_samples)]))
    assert got.size == expected.size
    # match each expected pole to the nearest computed one
    for p in expected:
        assert np.min(np.abs(got - p)) < 1e-5
    assert np.all(np.abs(reg) < 1) and np.all(np.abs(est) < 1)


@pytest.mark.parametrize("axis", ["azimuth", "elevation"])
def test_integral_action_and_tracking_feedforward(tushev, axis):
    a = synthesize_lqg_axis(tushev, axis, 0.0)
    sys = linear_model(tushev, axis, el=0.0, current_loop=True, dt=a.dt)
    g = sys[sys.output_index["angle"], sys.input_index["torque"]]
    gd = sys[sys.output_index["angle"], sys.input_index["disturbance"]]
    w = 2 * np.pi * np.array([1e-3, 1e-2, 1e-1])
    z = np.exp(1j * w * a.dt)
    k, r = controller_paths(a, z, w)
    gz, gdz = _fr(g, z), _fr(gd, z)
    pm = gz * z ** (-a.delay_samples)
    thd = np.abs(gdz / (1 + k * pm))
    err = np.abs(1 - gz * r / (1 + k * pm))
    slope_d = math.log10(thd[1] / thd[0])
    slope_e = math.log10(err[2] / err[1])
    assert 1.9 < slope_d < 2.1  # a constant load torque leaves no angle error, a ramp neither
    assert slope_e > 3.5  # the tracking state follows position, rate and acceleration exactly


def test_margins_at_the_plant_input_of_the_default_weights(tushev):
    """The default [controller.lqg] weights on the paper's telescope: GM >= 6 dB, PM >= 45 deg,
    Ms <= 2 at every schedule elevation, both axes (design_lqg raises otherwise)."""
    lq = design_lqg(tushev)
    for axis in ("azimuth", "elevation"):
        rows = lq.robustness[axis]
        assert len(rows) == len(tushev.study.el_deg.values())
        for r in rows:
            assert r.stable and r.gm_db >= 6.0 and r.pm_deg >= 45.0 and r.ms <= 2.0


def test_registry_and_step(tushev, lqg):
    assert "lqg" in available_controllers()
    assert lqg.name == "lqg"
    lqg.reset()
    el = math.radians(30.0)
    m = Measurement(t=0.0, angle=np.array([0.1, el]), gyro=np.zeros(3), ref_angle=np.array([0.1, el]),
                    ref_rate=np.array([0.01, 0.0]), ref_accel=np.zeros(2))
    u = lqg.step(m)
    assert u.shape == (2,) and np.all(np.isfinite(u))
    # at rest on the reference with no load: the torque is the feed-forward of the reference motion
    # (viscous friction of the rate, 5 N m s/rad x 0.01 rad/s, plus the friction model), small
    assert abs(u[1]) < 1e-6 * 600
