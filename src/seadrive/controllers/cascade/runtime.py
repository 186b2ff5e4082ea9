"""The cascaded classical controller at run time: one CasADi definition for ``step`` and for the
compiled simulator (delay compensation, speed estimate, PI/P, notch, disturbance observer,
feed-forward, elevation schedule, torque limit)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...config.schema import Design
from ...loads.friction import friction_feedforward
from ...units import AXES
from ..base import (
    N_Y,
    Y_LAYOUT,
    SymbolicController,
    mount_frame,
    one_sample_period,
    scheduled_numbers,
)

__all__ = [
    "CascadeController",
]


# --------------------------------------------------------------------------------------
# the cascaded classical controller
# --------------------------------------------------------------------------------------
def _axis_params(g) -> list[float]:
    """Per-sample coefficients of one axis from its gains (the order of :data:`_PARAMS`, then
    with the speed lead its ``b0, b1, a1``)."""
    from .loops import _lead_poly, controller_blocks

    b = controller_blocks(g)
    if g.notch is None:
        nb, na = [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]
    else:
        nb, na = list(b["N"][0]), list(b["N"][1])
    return [
        g.kv, g.wi, g.kp, g.wpi, math.exp(-g.wf * g.dt), math.exp(-g.wq * g.dt), g.inertia,
        nb[0], nb[1], nb[2], na[1], na[2], 1.0 / g.wf,
    ] + ([] if g.lead is None else _lead_list(_lead_poly(*g.lead, g.dt)))


def _lead_list(p) -> list[float]:
    return [float(p[0][0]), float(p[0][1]), float(p[1][1])]


_PARAMS = ("kv", "wi", "kp", "wpi", "a_speed", "b_q", "inertia", "n_b0", "n_b1", "n_b2", "n_a1", "n_a2", "tau_f")


class CascadeController(SymbolicController):
    """Cascaded speed-PI / position-P(I) controller of both axes, with notch, disturbance
    observer and feed-forward, as one CasADi update (see :mod:`seadrive.controllers.cascade.synthesis`).

    Per axis the state is ``[th1, th2, v, iv, ip, n1, n2, q1, q2, tau_1..tau_{m+2}]``
    (previous two encoder angles, filtered speed, speed and position integrators, notch and
    Q-filter states, the last ``m + 2`` applied torques), and with the speed loop's phase lead
    (``speed_lead_hz``) its filter state last; then the shared ``[w_prev (3),
    w_dot (3), started]`` (gyro rates, their filtered derivative, first-sample flag).
    The gains are interpolated in the *measured* elevation over the schedule grid
    (``scheduled``) or constant; outside the grid they are held at the end values.

    Feed-forward: the reference rate into the speed loop and ``Jn r''`` into the torque
    (inside the observer's view: it is an input, not a disturbance); the feed-forward of
    *modelled disturbances*, ``Jn u . omega_dot`` of the ship's rotation (gyro) and the
    friction model at the reference rate (:func:`~seadrive.loads.friction.friction_feedforward`, ``[controller.cascade]
    friction_feedforward``), is added after the observer and the notch, and subtracted from
    the torque history the observer compares the measured acceleration with: the observer
    then estimates only the residual (friction minus its model, wind, ...). Were it left in,
    the observer would estimate the full friction and cancel it a second time, and the slow
    speed integrator would have to take the surplus out (measured on tushev2015, grid point
    az 40 / EL 40, wind off, the former 16 Hz loop targets: max EL error 42.8 arcsec with the
    friction feed-forward inside the observer's view, 2.4 arcsec outside it).

    Parameters
    ----------
    cascade
        The synthesised :class:`seadrive.controllers.cascade.synthesis.CascadeDesign`.
    """

    name = "cascade"

    def __init__(self, cascade) -> None:
        super().__init__()
        from .synthesis import cascade_spec

        self.cascade = cascade
        design = cascade.design
        self.design = design
        self.spec = cascade_spec(design)
        drv = design.require("drive")
        self.dt = one_sample_period(design, "the cascade")
        self.torque_max = (drv.azimuth.torque_max_nm, drv.elevation.torque_max_nm)
        self.m = tuple(ad.gains[0].delay_samples for ad in cascade.axes())
        self.lead = tuple(ad.gains[0].lead is not None for ad in cascade.axes())
        self.n_axis = tuple(9 + m + 2 + int(ld) for m, ld in zip(self.m, self.lead, strict=True))
        self.n_state = sum(self.n_axis) + 7
        self.name = "cascade" if cascade.schedule == "scheduled" else "cascade_constant"
        self._rtilt, self._az_offset = mount_frame(design)

    def x0(self) -> NDArray[np.float64]:
        return np.zeros(self.n_state)

    def _params(self, axis_design, el):
        """Coefficients of an axis as CasADi expressions of the measured elevation ``el``."""
        table = np.array([_axis_params(g) for g in axis_design.gains])  # (n_el, n_par)
        return scheduled_numbers(table, np.asarray(axis_design.el, float), el, exact=False)

    def symbolic(self):
        """The controller's update ``(x_next, u) = f(x, y)`` as one CasADi function: the
        shared gyro part, then each axis (:meth:`_axis_update`)."""
        import casadi as ca

        sp = self.spec
        dt = self.dt
        x = ca.SX.sym("x", self.n_state)
        y = ca.SX.sym("y", N_Y)
        iy = {k: i for i, k in enumerate(Y_LAYOUT)}
        n_ax = self.n_axis
        off = (0, n_ax[0])
        base = n_ax[0] + n_ax[1]
        w_prev = x[base : base + 3]
        w_dot = x[base + 3 : base + 6]
        started = x[base + 6]
        gyro = y[iy["p"] : iy["r"] + 1]
        first = started < 0.5
        w_prev_e = ca.if_else(first, gyro, w_prev)
        ag = np.exp(-2 * np.pi * sp.gyro_filter_hz * dt)
        w_dot_n = ag * w_dot + (1 - ag) * (gyro - w_prev_e) / dt
        az_m = y[iy["az"]]
        u_az = ca.DM(self._rtilt @ np.array([0.0, 0.0, 1.0]))
        a_axis = az_m + self._az_offset
        u_el = ca.mtimes(ca.DM(self._rtilt), ca.vertcat(-ca.sin(a_axis), ca.cos(a_axis), 0))
        x_next = []
        u = []
        for k, ad in enumerate(self.cascade.axes()):
            xs = x[off[k] : off[k] + n_ax[k]]
            # the ship-motion feed-forward: the gyro's angular acceleration on the axis' direction
            ship = ca.dot(u_az if k == 0 else u_el, w_dot_n) if sp.feedforward_gyro else None
            xk, t_sat = self._axis_update(k, ad, xs, y, iy, first, ship)
            x_next += xk
            u.append(t_sat)
        x_next += [gyro, w_dot_n, ca.SX(1.0)]
        return ca.Function("cascade", [x, y], [ca.vertcat(*x_next), ca.vertcat(*u)], ["x", "y"], ["x_next", "u"])

    def _axis_update(self, k: int, ad, xs, y, iy: dict, first, ship):
        """One axis: delay compensation, speed estimate, position P(I) and speed PI loops,
        feed-forwards, disturbance observer, notch, torque limit with anti-windup. ``ship`` is
        ``u . omega_dot`` (gyro feed-forward on) or ``None``. Returns the axis' next state
        (list of parts) and its saturated torque."""
        import casadi as ca

        sp = self.spec
        dt = self.dt
        m = self.m[k]
        th1, th2, vf, iv, ip, n1, n2, q1, q2 = (xs[i] for i in range(9))
        tau_h = xs[9 : 9 + m + 2]
        kv, wi, kp, wpi, a, b, jn, nb0, nb1, nb2, na1, na2, tau_f, *lead = self._params(ad, y[iy["el"]])
        th = y[iy["az"] + k]
        th1e = ca.if_else(first, th, th1)
        th2e = ca.if_else(first, th, th2)
        r = y[iy["ref_az"] + k]
        rd = y[iy["ref_az_rate"] + k]
        rdd = y[iy["ref_az_accel"] + k]
        tm = m * dt
        r_m = r - tm * rd + 0.5 * tm * tm * rdd if sp.delay_compensation else r
        vf_n = a * vf + (1 - a) * (th - th1e) / dt
        e = r_m - th
        ip_n = ip + wpi * dt * e
        w_cmd = kp * (e + ip_n)
        if sp.feedforward_rate:
            w_cmd = w_cmd + rd - (tm + dt / 2 + tau_f) * rdd
        ev = w_cmd - vf_n
        ld_n = []
        if lead:  # the phase lead on the speed error, direct form II transposed
            lb0, lb1, la1 = lead
            ev_l = lb0 * ev + xs[9 + m + 2]
            ld_n = [lb1 * ev - la1 * ev_l]
            ev = ev_l
        iv_pre = iv + wi * dt * ev
        tau_c = kv * (ev + iv_pre)
        ff = 0
        if sp.feedforward_accel:
            ff = ff + rdd
        tau_c = tau_c + jn * ff
        # feed-forward of *modelled disturbances* (ship motion from the gyro, friction):
        # added after the observer and the notch, and taken out of the torque history the
        # observer compares the measured acceleration with, so that the observer estimates
        # only what the models miss (else it would cancel the modelled torque a second time)
        tau_dm = 0
        if ship is not None:
            tau_dm = tau_dm + jn * ship
        if sp.friction_feedforward:
            tau_dm = tau_dm + friction_feedforward(
                getattr(self.design.loads, AXES[k]), r, rd, math.radians(sp.friction_ff_band_deg_s),
                sp.friction_ff_scale, xp=ca,
            )
        if ad.gains[0].observer:
            wd = jn * (th - 2 * th1e + th2e) / dt**2 - 0.5 * (tau_h[m] + tau_h[m + 1])
            q1n = b * q1 + (1 - b) * wd
            q2n = b * q2 + (1 - b) * q1n
            tau_in = tau_c - q2n
        else:
            q1n, q2n = q1, q2
            tau_in = tau_c
        # notch, direct form II transposed
        t_nf = nb0 * tau_in + n1
        n1n = nb1 * tau_in - na1 * t_nf + n2
        n2n = nb2 * tau_in - na2 * t_nf
        t_un = t_nf + tau_dm
        tmax = self.torque_max[k]
        t_sat = ca.fmin(ca.fmax(t_un, -tmax), tmax)
        iv_n = iv_pre + sp.anti_windup_ratio * wi * dt * (t_sat - t_un) / kv
        tau_hn = ca.vertcat(t_sat - tau_dm, tau_h[: m + 1])
        return [th, th1e, vf_n, iv_n, ip_n, n1n, n2n, q1n, q2n, tau_hn, *ld_n], t_sat

    def linearization(self, axis: str, el: float):
        """The controller's feedback part linearised at rest at elevation ``el`` (rad):
        ``control.StateSpace`` from the axis' encoder angle to its torque (sign included:
        ``tau = G th``, i.e. ``G = -K``)."""
        import casadi as ca
        import control

        fn = self.symbolic()
        k = 0 if axis == "azimuth" else 1
        x = ca.SX.sym("x", self.n_state)
        y = ca.SX.sym("y", N_Y)
        xn, u = fn(x, y)
        jac = ca.Function("j", [x, y], [ca.jacobian(xn, x), ca.jacobian(xn, y[k]), ca.jacobian(u[k], x),
                                        ca.jacobian(u[k], y[k])])
        x0 = np.zeros(self.n_state)
        x0[-1] = 1.0  # started
        y0 = np.zeros(N_Y)
        y0[Y_LAYOUT.index("el")] = y0[Y_LAYOUT.index("ref_el")] = el
        # at rest at (0, el): the elevation axis' previous angles hold el
        x0[self.n_axis[0]] = x0[self.n_axis[0] + 1] = el
        a, b, c, d = (np.asarray(v, float) for v in jac(x0, y0))
        return control.ss(a, b, c, d, self.dt)


def make_cascade(design: Design, schedule: str | None = None, **_: Any) -> CascadeController:
    from .synthesis import design_cascade

    return CascadeController(design_cascade(design, schedule, step=False, evaluate=False))


def make_cascade_constant(design: Design, **_: Any) -> CascadeController:
    return make_cascade(design, "constant")


def make_cascade_scheduled(design: Design, **_: Any) -> CascadeController:
    return make_cascade(design, "scheduled")


#: the cascade's factories by controller name (the registry's and the MPCs' fallback)
CASCADES: dict[str, Callable[..., CascadeController]] = {
    "cascade": make_cascade,
    "cascade_constant": make_cascade_constant,
    "cascade_scheduled": make_cascade_scheduled,
}
