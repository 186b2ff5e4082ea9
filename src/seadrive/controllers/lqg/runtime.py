"""The LQG drive controller at run time: one CasADi definition for ``step`` and for the compiled
simulator (Kalman estimator with the delay line and the disturbance torque, tracking feed-forward,
LQ feedback with integral action and anti-windup, the cascade's gyro and friction feed-forward,
the elevation schedule, the torque limit)."""

from __future__ import annotations

import math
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
from .synthesis import AxisLqg, LqgDesign

__all__ = [
    "LqgController",
    "make_lqg",
]


def _flat(a: AxisLqg) -> NDArray[np.float64]:
    """Every per-elevation number of one axis in one vector (the order :meth:`LqgController._unpack` reads)."""
    return np.concatenate([a.aa.reshape(-1), a.ba, a.cy, a.lk, a.kx, [a.kz], a.tm.reshape(-1), [a.inertia]])


class LqgController(SymbolicController):
    """LQG of both axes as one CasADi update (see :mod:`seadrive.controllers.lqg.synthesis`).

    Per axis the state is ``[xp (n + m + 1), z]``: the a-priori estimate (plant states, the
    encoder's delay line, the disturbance torque) and the integral of the angle error; then the
    shared ``[w_prev (3), w_dot (3), started]`` (gyro rates, their filtered derivative, the
    first-sample flag). At the first sample the estimate starts on the tracking state of the
    reference rate and acceleration at the measured angle (no transient from a zero state).
    The azimuth's numbers are interpolated in the *measured* elevation over the schedule grid
    (held at the ends).

    Feed-forward: the reference through the tracking map (inside the estimator's view: it is
    the model's input); the modelled disturbances, ``J u . omega_dot`` of the ship's rotation
    (gyro) and the friction model at the reference rate without its viscous part (the model
    holds the viscous friction; its smooth sign's band ``[controller.lqg] friction_ff_band_deg_s``,
    default the cascade's), are added to the torque and kept out of the estimator's input, as in :class:`seadrive.controllers.cascade.runtime.CascadeController`. The integrator
    holds while the torque saturates (``anti_windup``).

    Parameters
    ----------
    lqg
        The synthesised :class:`LqgDesign`.
    """

    name = "lqg"

    def __init__(self, lqg: LqgDesign) -> None:
        super().__init__()
        from ..cascade.synthesis import cascade_spec
        from .synthesis import lqg_spec

        self.lqg = lqg
        design = lqg.design
        self.design = design
        self.spec = lqg_spec(design)
        self.cspec = cascade_spec(design)
        drv = design.require("drive")
        self.dt = one_sample_period(design, "the LQG")
        self.torque_max = (drv.azimuth.torque_max_nm, drv.elevation.torque_max_nm)
        self.na = tuple(lst[0].aa.shape[0] for lst in lqg.axes())
        self.n_axis = tuple(na + 1 for na in self.na)
        self.n_state = sum(self.n_axis) + 7
        self._rtilt, self._az_offset = mount_frame(design)

    def x0(self) -> NDArray[np.float64]:
        return np.zeros(self.n_state)

    def _numbers(self, axis_list: list[AxisLqg], el):
        """The axis' numbers as CasADi expressions of the measured elevation ``el``."""
        table = np.array([_flat(a) for a in axis_list])
        return scheduled_numbers(table, np.asarray(self.lqg.el, float), el, exact=True)

    @staticmethod
    def _unpack(v: list, a: AxisLqg) -> dict[str, Any]:
        import casadi as ca

        n, na = a.n, a.aa.shape[0]
        i = 0

        def take(k):
            nonlocal i
            out = v[i : i + k]
            i += k
            return out

        aa = ca.reshape(ca.vertcat(*take(na * na)), na, na).T  # row-major
        ba = ca.vertcat(*take(na))
        cy = ca.vertcat(*take(na))
        lk = ca.vertcat(*take(na))
        kx = ca.vertcat(*take(n))
        kz = take(1)[0]
        tm = ca.reshape(ca.vertcat(*take((n + 1) * 4)), 4, n + 1).T
        jn = take(1)[0]
        return {"aa": aa, "ba": ba, "cy": cy, "lk": lk, "kx": kx, "kz": kz, "tm": tm, "jn": jn}

    def symbolic(self):
        import casadi as ca

        cs = self.cspec
        dt = self.dt
        x = ca.SX.sym("x", self.n_state)
        y = ca.SX.sym("y", N_Y)
        iy = {k: i for i, k in enumerate(Y_LAYOUT)}
        off = (0, self.n_axis[0])
        base = self.n_axis[0] + self.n_axis[1]
        w_prev, w_dot, started = x[base : base + 3], x[base + 3 : base + 6], x[base + 6]
        gyro = y[iy["p"] : iy["r"] + 1]
        first = started < 0.5
        w_prev_e = ca.if_else(first, gyro, w_prev)
        ag = np.exp(-2 * np.pi * cs.gyro_filter_hz * dt)
        w_dot_n = ag * w_dot + (1 - ag) * (gyro - w_prev_e) / dt
        az_m, el_m = y[iy["az"]], y[iy["el"]]
        u_az = ca.DM(self._rtilt @ np.array([0.0, 0.0, 1.0]))
        a_axis = az_m + self._az_offset
        u_el = ca.mtimes(ca.DM(self._rtilt), ca.vertcat(-ca.sin(a_axis), ca.cos(a_axis), 0))
        x_next, u = [], []
        for k, lst in enumerate(self.lqg.axes()):
            a0 = lst[0]
            n, na, m = a0.n, self.na[k], a0.delay_samples
            p = self._unpack(self._numbers(lst, el_m), a0)
            xs = x[off[k] : off[k] + self.n_axis[k]]
            xp, zi = xs[:na], xs[na]
            th = y[iy["az"] + k]
            r, rd, rdd = y[iy["ref_az"] + k], y[iy["ref_az_rate"] + k], y[iy["ref_az_accel"] + k]
            # first sample: the tracking state of the reference's rate and acceleration at the measured angle
            init = ca.mtimes(p["tm"][:n, :], ca.vertcat(th, rd, rdd, 0))
            xp0 = ca.vertcat(init, ca.SX.ones(m) * th, 0) if m > 0 else ca.vertcat(init, 0)
            xp = ca.if_else(first, xp0, xp)
            xc = xp + p["lk"] * (th - ca.dot(p["cy"], xp))
            d_hat = xc[na - 1]
            ff = ca.mtimes(p["tm"], ca.vertcat(r, rd, rdd, d_hat))
            x_ref, u_ff = ff[:n], ff[n]
            e = xc[:n] - x_ref
            u_fb = -ca.dot(p["kx"], e) - p["kz"] * zi
            tau_dm = 0
            if cs.feedforward_gyro:
                uu = u_az if k == 0 else u_el
                tau_dm = tau_dm + p["jn"] * ca.dot(uu, w_dot_n)
            if cs.friction_feedforward:
                lo = getattr(self.design.loads, AXES[k])
                band = cs.friction_ff_band_deg_s if self.spec.friction_ff_band_deg_s is None else self.spec.friction_ff_band_deg_s
                tau_dm = tau_dm + friction_feedforward(lo, r, rd, math.radians(band), cs.friction_ff_scale, xp=ca) \
                    - cs.friction_ff_scale * lo.viscous_nm_s_rad * rd
            t_un = u_ff + u_fb + tau_dm
            tmax = self.torque_max[k]
            t_sat = ca.fmin(ca.fmax(t_un, -tmax), tmax)
            xp_n = ca.mtimes(p["aa"], xc) + p["ba"] * (t_sat - tau_dm)
            err = ca.dot(a0.c_angle, xc[:n]) - r
            dz = dt * err
            if self.spec.anti_windup:
                dz = ca.if_else(ca.fabs(t_un) > tmax, 0, dz)
            x_next += [xp_n, zi + dz]
            u.append(t_sat)
        x_next += [gyro, w_dot_n, ca.SX(1.0)]
        return ca.Function("lqg", [x, y], [ca.vertcat(*x_next), ca.vertcat(*u)], ["x", "y"], ["x_next", "u"])

    def linearization(self, axis: str, el: float):
        """The update linearised at rest at elevation ``el`` (rad), after the first sample:
        ``control.StateSpace`` from the axis' encoder angle to its torque (``u = G y``)."""
        import casadi as ca
        import control

        fn = self.symbolic()
        k = AXES.index(axis)
        xs = ca.SX.sym("x", self.n_state)
        ys = ca.SX.sym("y", N_Y)
        xn, uu = fn(xs, ys)
        off = 0 if k == 0 else self.n_axis[0]
        idx = list(range(off, off + self.n_axis[k]))
        jac = ca.Function("j", [xs, ys], [ca.jacobian(xn[idx], xs[idx]), ca.jacobian(xn[idx], ys[k]),
                                          ca.jacobian(uu[k], xs[idx]), ca.jacobian(uu[k], ys[k])])
        x0 = np.zeros(self.n_state)
        x0[-1] = 1.0
        y0 = np.zeros(N_Y)
        y0[Y_LAYOUT.index("el")] = y0[Y_LAYOUT.index("ref_el")] = el
        a, b, c, d = (np.asarray(v, float) for v in jac(x0, y0))
        return control.ss(a, b, c, d, self.dt)


def make_lqg(design: Design, **_: Any) -> LqgController:
    """The LQG controller of ``design`` (``[controller.lqg]``), synthesised without evaluating margins."""
    from .synthesis import design_lqg

    return LqgController(design_lqg(design, evaluate=False))
