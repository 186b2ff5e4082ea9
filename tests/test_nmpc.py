"""Nonlinear model predictive drive control (seadrive.controllers.mpc.nonlinear).

Truths checked: around an operating point the NMPC's plan moves as the linear MPC's on the
linearised model (rigid and two-mass prediction models); its feedforward carries the model's
friction jump at a speed reversal; the torque limit holds in a large step; three NLP
algorithms reach the same optimum; on the two-mass telescope the two-mass NMPC's loop is
stable and accurate where the rigid NMPC's is not.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from seadrive.controllers.mpc.linear import LinearMPC
from seadrive.units import ARCSEC


@pytest.fixture(scope="module")
def tushev_mpc0(tushev):
    """tushev2015 with the [controller.mpc] defaults (1 arcsec / 0.01 deg/s / 100 N m weights):
    the problem the comparisons below were written for, whatever the design's own tuning."""
    import dataclasses as dc

    from seadrive.config.controllers import MpcSection

    return dc.replace(tushev, controller=dc.replace(tushev.controller, mpc=MpcSection()))


@pytest.fixture(scope="module")
def nmpc_pair(tushev_mpc0):
    """The rigid NMPC (CasADi VM, tight tolerance) and a linear MPC on the rigid linear models
    of the same design, same weights, limits, horizon and rate, at EL 30 deg."""
    from seadrive.controllers.mpc.linear import design_model_fn, design_weights_limits, mpc_settings
    from seadrive.controllers.mpc.nonlinear import NonlinearMPC

    el = math.radians(30.0)
    nm = NonlinearMPC(tushev_mpc0, None, horizon=12, tol=1e-10, max_iter=50, el0=el, fallback=None, mechanics="rigid")
    s = mpc_settings(tushev_mpc0)
    w, lims = design_weights_limits(tushev_mpc0, s)
    lin = LinearMPC(
        design_model_fn(tushev_mpc0, nm.dt_mpc, mechanics="rigid"), w, lims, 12, nm.dt_mpc, nm.dt, el0=el, eps=1e-9, max_iter=50000
    )
    return nm, lin, el


def test_nmpc_and_linear_mpc_agree_on_a_small_signal_step(nmpc_pair):
    """Around a tracking operating point (both axes moving, away from the friction kink) a
    small step of the initial pointing error moves the NMPC's plan as the linear MPC's: the
    nonlinear model linearises to the linear one (J_az(el), viscous friction, ZOH vs RK4)."""
    nm, lin, el = nmpc_pair
    N = 12
    tau = nm.dt_mpc * np.arange(N + 1)
    w = np.zeros((N + 1, 6))
    w[:, 0], w[:, 1] = 0.3 + 0.05 * tau, 0.05
    w[:, 3], w[:, 4] = el + 0.02 * tau, 0.02
    x_ref = np.array([w[0, 0], w[0, 1], w[0, 3], w[0, 4]])
    d = np.zeros(2)
    step = np.array([3.0 * ARCSEC, 0.0, -2.0 * ARCSEC, 0.0])
    nl0 = nm.plan(w, x_ref, d, shift=False)
    nl1 = nm.plan(w, x_ref + step, d, shift=False)
    li0 = lin.plan(w, x_ref, d)
    li1 = lin.plan(w, x_ref + step, d)
    assert nl0["ok"] and nl1["ok"] and li0.ok and li1.ok
    du_nl = nl1["u"] - nl0["u"]
    du_li = li1.u - li0.u
    assert np.abs(du_li[:, 0]).min() > 20.0  # a real response (N m), not noise
    scale = np.abs(du_li).max()
    assert np.abs(du_nl - du_li).max() < 0.01 * scale, (du_nl[:, :3], du_li[:, :3])


def test_nmpc_feedforward_carries_the_friction_jump_at_a_speed_reversal(nmpc_pair):
    """What the linear model leaves out: the azimuth reference reverses within the horizon;
    the NMPC's feedforward (its model's inverse dynamics) steps by the Coulomb friction
    difference across the reversal, F(w<0) - F(w>0) of the plant model (~2 x 50 N m; the
    model's sign is smoothed over 0.1 deg/s = 1.7e-3 rad/s, the samples compared are at
    +-8e-3 rad/s)."""
    nm, _, el = nmpc_pair
    N = 12
    tau = nm.dt_mpc * np.arange(N + 1)
    w = np.zeros((N + 1, 6))
    w[:, 1] = 1e-2 - 1.0 * tau  # crosses zero at 10 ms (k = 5); k = 1, 9 at +-8e-3 rad/s
    w[:, 0] = 0.3 + 1e-2 * tau - 0.5 * tau**2
    w[:, 2] = -1.0
    w[:, 3] = el
    x0 = np.array([w[0, 0], w[0, 1], el, 0.0])
    p = np.concatenate([x0, np.zeros(2), w.ravel(), nm._terminal()])
    uff = nm._u_fn(p, np.zeros(nm.nz)).full()  # torques at zero deviation: the feedforward
    aux = nm.plant.aux
    zw = np.zeros(nm.plant.n_exo)
    f_pos = float(aux(np.array([0.3, 0.01, el, 0.0]), np.zeros(2), zw)[1][0])
    f_neg = float(aux(np.array([0.3, -0.01, el, 0.0]), np.zeros(2), zw)[1][0])
    jump = uff[0, 9] - uff[0, 1]  # J_az a is constant along this window: the jump is friction's
    assert f_pos < -40.0 and f_neg > 40.0
    assert jump == pytest.approx(-(f_neg - f_pos), rel=0.05)


def test_nmpc_holds_the_torque_limit_in_a_large_step(nmpc_pair):
    """A 0.01 rad step saturates the torque: the NMPC's plan respects the limit."""
    nm, _, el = nmpc_pair
    N = 12
    w = np.zeros((N + 1, 6))
    w[:, 0], w[:, 3] = 0.3, el
    r = nm.plan(w, np.array([0.31, 0.0, el - 0.01, 0.0]), np.zeros(2), shift=False)
    tl = np.array([lim.torque for lim in nm.limits])
    assert r["ok"]
    assert np.all(np.abs(r["u"]) <= tl[:, None] * (1 + 1e-6))
    assert np.any(np.abs(r["u"][0]) >= tl[0] * (1 - 1e-3)) and np.any(np.abs(r["u"][1]) >= tl[1] * (1 - 1e-3))


def test_nmpc_solvers_agree(tushev_mpc0):
    """sqpmethod with qrqp, sqpmethod with OSQP and IPOPT reach the same optimum (three
    different algorithms on the one NLP)."""
    from seadrive.controllers.mpc.nonlinear import NonlinearMPC

    N = 8
    tau = 0.002 * np.arange(N + 1)
    w = np.zeros((N + 1, 6))
    w[:, 0], w[:, 1], w[:, 3] = 0.1 + 0.05 * tau, 0.05, 0.5
    xh = np.array([0.1 + 5 * ARCSEC, 0.05, 0.5 - 3 * ARCSEC, 0.0])
    plans = []
    for kw in ({"solver": "sqpmethod", "qpsol": "qrqp"}, {"solver": "sqpmethod", "qpsol": "osqp"}, {"solver": "ipopt"}):
        nm = NonlinearMPC(tushev_mpc0, None, horizon=N, tol=1e-9, max_iter=100, fallback=None, el0=0.5, mechanics="rigid", **kw)
        r = nm.plan(w, xh, np.array([10.0, -5.0]), shift=False)
        assert r["ok"], kw
        plans.append(r["u"])
    assert np.abs(plans[0][:, 0]).min() > 10.0
    for p in plans[1:]:
        assert np.allclose(p, plans[0], atol=1e-3 * np.abs(plans[0]).max())


def _tracking_window(el: float, N: int, dt: float) -> np.ndarray:
    """Both axes moving at constant rates (0.05 and 0.02 rad/s), away from the friction kink."""
    tau = dt * np.arange(N + 1)
    w = np.zeros((N + 1, 6))
    w[:, 0], w[:, 1] = 0.3 + 0.05 * tau, 0.05
    w[:, 3], w[:, 4] = el + 0.02 * tau, 0.02
    return w


def test_two_mass_nmpc_and_linear_two_mass_mpc_agree(tushev_mpc0):
    """The two-mass NMPC (8 states: load and motor angle and rate per axis) against the linear
    MPC on the linear two-mass models (no current loop), same weights, horizon and rate, at
    EL 30 deg: (1) at the exact-tracking state with no disturbance both plans are the same
    (the NMPC's disturbance torques make its model equal the observer's at k = 0: the
    Coulomb friction on the motor side, the Lagrangian coupling on the load); (2) a small
    step of the initial state (3 and -2 arcsec on both masses) changes both plans alike.
    Measured: the plans differ by 7e-5 of the step response's peak (190 N m)."""
    from seadrive.controllers.mpc.linear import design_model_fn, design_weights_limits, mpc_settings
    from seadrive.controllers.mpc.nonlinear import NonlinearMPC

    el, N = math.radians(30.0), 12
    nm = NonlinearMPC(tushev_mpc0, None, horizon=N, tol=1e-10, max_iter=50, el0=el, fallback=None)
    assert nm.plant.state_names == ("az", "az_rate", "az_motor", "az_motor_rate", "el", "el_rate", "el_motor", "el_motor_rate")
    s = mpc_settings(tushev_mpc0)
    w8, lims = design_weights_limits(tushev_mpc0, s)
    lin = LinearMPC(design_model_fn(tushev_mpc0, nm.dt_mpc), w8, lims, N, nm.dt_mpc, nm.dt, el0=el, eps=1e-9, max_iter=50000)
    assert lin.qp.nt == 8  # the linear MPC predicts with the two-mass models too
    w = _tracking_window(el, N, nm.dt_mpc)
    d = np.zeros(2)
    # the linear model's exact-tracking state: twisted springs (imbalance-free, Lagrangian-free)
    x_ref = np.concatenate([ad.tm[: ad.n, :3] @ w[0, 3 * i : 3 * i + 3] for i, ad in enumerate(lin.qp.axes)])
    step = np.array([3.0, 0.0, 3.0, 0.0, -2.0, 0.0, -2.0, 0.0]) * ARCSEC
    nl0 = nm.plan(w, x_ref, d, shift=False)
    nl1 = nm.plan(w, x_ref + step, d, shift=False)
    li0 = lin.plan(w, x_ref, d)
    li1 = lin.plan(w, x_ref + step, d)
    assert nl0["ok"] and nl1["ok"] and li0.ok and li1.ok
    du_li = li1.u - li0.u
    scale = np.abs(du_li).max()
    assert np.abs(du_li[:, 0]).min() > 20.0  # a real response (N m)
    assert np.abs(nl0["u"] - li0.u).max() < 0.01 * scale, (nl0["u"][:, :3], li0.u[:, :3])
    assert np.abs((nl1["u"] - nl0["u"]) - du_li).max() < 0.01 * scale


@pytest.fixture(scope="module")
def two_mass_runs():
    """The shipped designs/tushev2015_nmpc.toml (two-mass telescope, current loop, Stribeck
    friction, sensor noise, the Table I sea) in seadrive.sim, CasADi VM (no C code), no
    fallback controller: the design's two-mass NMPC for 1.0 s (statistics after 0.3 s) and a
    rigid NMPC (``mechanics="rigid"``) for 0.3 s (after 0.1 s)."""
    import dataclasses as dc
    from pathlib import Path

    from seadrive.config.loader import load_design
    from seadrive.controllers.mpc.nonlinear import NonlinearMPC
    from seadrive.sim.simulator import Simulator

    d = load_design(Path(__file__).resolve().parents[1] / "designs" / "tushev2015_nmpc.toml")
    out = {}
    for mech, dur, settle in (("design", 1.0, 0.3), ("rigid", 0.3, 0.1)):
        dd = dc.replace(d, simulation=dc.replace(d.simulation, duration_s=dur, settle_s=settle))
        ctl = NonlinearMPC(dd, None, mechanics=mech, codegen=False, fallback=None)
        res = Simulator(dd, ctl).run()
        out[mech] = (res, ctl)
    return out


def test_two_mass_nmpc_is_stable_and_accurate_on_the_two_mass_telescope(two_mass_runs):
    """On the two-mass structure (40/46 Hz modes) the NMPC predicting with the two-mass model
    keeps the pointing error small with every NLP solved; the rigid NMPC's loop, same weights
    and rate, goes unstable on the 46 Hz elevation mode. Measured: two-mass NMPC los RMS
    0.031 arcsec, max 0.069 over 0.3-1.0 s, no failed solve; rigid NMPC los RMS 510 arcsec
    over 0.1-0.3 s, 76 of 150 solves failing."""
    res, ctl = two_mass_runs["design"]
    assert ctl.nx == 8
    los = res.errors.stats["los"]
    assert los.rms < 0.2 and los.max < 0.5, (los.rms, los.max)
    assert ctl.stats.failures == 0 and ctl.stats.solves == 500
    res_r, ctl_r = two_mass_runs["rigid"]
    assert ctl_r.nx == 4
    los_r = res_r.errors.stats["los"]
    assert los_r.rms > 20.0 * los.rms and ctl_r.stats.failures > 0, (los_r.rms, ctl_r.stats.failures)
