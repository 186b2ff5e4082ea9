"""Drive controllers behind one interface, so the simulator never knows which design it runs.

The interface
-------------
A :class:`Controller` is discrete, runs at ``dt`` (s), and maps one :class:`Measurement`
(what the drive electronics see at a sample) to the two motor torque commands (N m,
``[azimuth, elevation]``)::

    ctrl.reset()
    u = ctrl.step(measurement)        # ndarray (2,), N m

Controllers whose update can be written as CasADi expressions (the classical designs)
subclass :class:`SymbolicController`: they define the state size, the initial state and
one symbolic update ``(x, y) -> (x_next, u)``. ``step`` then evaluates that same function,
and the simulator can compile the whole closed loop (plant + controller) once with CasADi
(``mapaccum``) instead of calling Python at every sample: one definition serves both.
Controllers that cannot (MPC solving a QP at every sample) implement ``step`` directly.

The measurement vector
----------------------
``y`` (for the symbolic form) is laid out as :data:`Y_LAYOUT`, all SI, deck frame:
encoder angles ``az, el`` (rad, quantised and delayed by the simulator), the gyro's ship
body rates ``p, q, r`` (rad/s, noisy and biased), and the reference at this sample: angles
``ref_az, ref_el`` (rad), rates (rad/s) and accelerations (rad/s^2).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import Design, DesignError

__all__ = [
    "Y_LAYOUT",
    "N_Y",
    "Measurement",
    "Controller",
    "SymbolicController",
    "CascadeController",
    "friction_feedforward_sx",
    "friction_feedforward",
    "register",
    "make_controller",
    "available_controllers",
]

Y_LAYOUT: tuple[str, ...] = (
    "az",
    "el",
    "p",
    "q",
    "r",
    "ref_az",
    "ref_el",
    "ref_az_rate",
    "ref_el_rate",
    "ref_az_accel",
    "ref_el_accel",
)
N_Y = len(Y_LAYOUT)


@dataclass(frozen=True)
class Measurement:
    """What the drive controller sees at one sample (SI, deck frame).

    Attributes
    ----------
    t
        Sample time (s).
    angle
        Encoder angles ``[az, el]`` (rad), quantised and delayed.
    gyro
        Measured ship body angular rates ``[p, q, r]`` (rad/s).
    ref_angle, ref_rate, ref_accel
        Reference ``[az, el]`` angles (rad), rates (rad/s), accelerations (rad/s^2).
    """

    t: float
    angle: NDArray[np.float64]
    gyro: NDArray[np.float64]
    ref_angle: NDArray[np.float64]
    ref_rate: NDArray[np.float64]
    ref_accel: NDArray[np.float64]

    def vector(self) -> NDArray[np.float64]:
        """The measurement as the ``y`` vector of :data:`Y_LAYOUT`."""
        return np.concatenate([self.angle, self.gyro, self.ref_angle, self.ref_rate, self.ref_accel])


class Controller(ABC):
    """A discrete two-axis drive controller.

    Attributes
    ----------
    name
        Short name used in outputs (``"cascade"``, ``"mpc"``, ...).
    dt
        Sample period (s).
    """

    name: str = "controller"
    dt: float

    @abstractmethod
    def reset(self) -> None:
        """Return to the initial state (before the first sample)."""

    @abstractmethod
    def step(self, m: Measurement) -> NDArray[np.float64]:
        """One sample: the measurement in, the torque commands ``[az, el]`` (N m) out."""

    def hold_periods(self) -> int:
        """Drive periods, counted from the sample just stepped, over which the torque the last
        :meth:`step` returned stays as it is whatever the measurements in between (optional).

        Asked by the simulator right after each :meth:`step`. ``h > 1`` promises that the
        next ``h - 1`` calls of :meth:`step` return the same torque (a controller solving
        every ``decim``-th sample and holding in between, as the MPCs do unless in
        fallback). The simulator then advances the plant ``h`` periods in one compiled call
        and afterwards still calls :meth:`step` at each of those samples with the exact
        measurement it would have seen; a broken promise only costs time (the plant is
        advanced again from that sample), never a different result. Default 1: every
        sample may change the torque.
        """
        return 1


class SymbolicController(Controller):
    """A controller defined by one CasADi update ``(x, y) -> (x_next, u)``.

    Subclasses set ``n_state`` and implement :meth:`x0` and :meth:`symbolic`.
    """

    n_state: int

    def __init__(self) -> None:
        self._fn = None
        self._x: NDArray[np.float64] | None = None

    @abstractmethod
    def x0(self) -> NDArray[np.float64]:
        """Initial controller state, shape ``(n_state,)``."""

    @abstractmethod
    def symbolic(self):  # -> casadi.Function
        """CasADi ``Function('ctrl', [x, y], [x_next, u])`` with ``x`` of size ``n_state``,
        ``y`` of size :data:`N_Y` laid out as :data:`Y_LAYOUT`, ``u`` of size 2 (N m)."""

    def reset(self) -> None:
        self._x = np.asarray(self.x0(), float).copy()

    def step(self, m: Measurement) -> NDArray[np.float64]:
        if self._fn is None:
            self._fn = self.symbolic()
        if self._x is None:
            self.reset()
        x_next, u = self._fn(self._x, m.vector())
        self._x = np.asarray(x_next, float).reshape(-1)
        return np.asarray(u, float).reshape(-1)


# --------------------------------------------------------------------------------------
# registry: controllers by name
# --------------------------------------------------------------------------------------
_REGISTRY: dict[str, Callable[..., Controller]] = {}


def register(name: str) -> Callable[[Callable[..., Controller]], Callable[..., Controller]]:
    """Decorator: register a factory ``f(design, **options) -> Controller`` under ``name``."""

    def deco(factory: Callable[..., Controller]) -> Callable[..., Controller]:
        _REGISTRY[name] = factory
        return factory

    return deco


def available_controllers() -> list[str]:
    """Names :func:`make_controller` knows (importing the modules that register more)."""
    _load_plugins()
    return sorted(_REGISTRY)


def _load_plugins() -> None:
    import importlib

    for mod in ("seadrive.mpc",):  # modules that register controllers of their own
        try:
            importlib.import_module(mod)
        except ImportError:
            pass


def make_controller(design: Design, name: str = "cascade", **options: Any) -> Controller:
    """The controller ``name`` for ``design`` (a registered factory).

    Parameters
    ----------
    design
        The design.
    name
        ``"cascade"`` (the design's ``[controller.cascade] schedule``), ``"cascade_constant"``,
        ``"cascade_scheduled"``, or a name registered by another module (``"mpc"``, ...).
    **options
        Passed to the factory.

    Raises
    ------
    DesignError
        For an unknown name.
    """
    if name not in _REGISTRY:
        _load_plugins()
    if name not in _REGISTRY:
        known = ", ".join(sorted(_REGISTRY))
        raise DesignError(f"{design.source}: controller {name!r}: unknown (known: {known})")
    return _REGISTRY[name](design, **options)


# --------------------------------------------------------------------------------------
# the cascaded classical controller
# --------------------------------------------------------------------------------------
def _axis_params(g) -> list[float]:
    """Per-sample coefficients of one axis from its gains (the order of :data:`_PARAMS`)."""
    from .design import controller_blocks

    b = controller_blocks(g)
    if g.notch is None:
        nb, na = [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]
    else:
        nb, na = list(b["N"][0]), list(b["N"][1])
    return [
        g.kv, g.wi, g.kp, g.wpi, math.exp(-g.wf * g.dt), math.exp(-g.wq * g.dt), g.inertia,
        nb[0], nb[1], nb[2], na[1], na[2], 1.0 / g.wf,
    ]


AXES = ("azimuth", "elevation")


def friction_feedforward_sx(loads, angle, rate, band: float, scale: float = 1.0):
    """Friction feed-forward torque (N m): what the motor adds to cancel the nominal friction.

    ``scale * ((Fc + (Fs - Fc) exp(-(v/vs)^2)) tanh(v/band) + b v)`` with the running and
    breakaway levels ``Fc, Fs`` of ``[loads.<axis>]`` times the angle factor of its
    non-uniformity table (:func:`seadrive.plant.friction_factor_sx`, the plant's own
    function), the Stribeck speed ``vs`` and viscous ``b`` of the same section. For
    ``|v| >> band`` (``tanh = sgn`` to 1e-8 beyond ``10 band``) it is minus the plant's
    sliding friction (:class:`seadrive.plant.NonlinearPlant`, model ``"stribeck"``) at speed
    ``v`` and angle ``angle``; the ``tanh`` makes the sign change at a velocity reversal a
    smooth ramp of width ``~2 band`` instead of a torque step.

    Parameters
    ----------
    loads
        :class:`seadrive.config.AxisLoads` of the axis.
    angle
        Axis angle (rad) where the angle factor is read (the controller passes the reference
        angle), CasADi expression or float.
    rate
        Axis speed (rad/s) at which the model is evaluated (the controller passes the
        reference rate), CasADi expression or float.
    band
        Velocity band of the smooth sign (rad/s), > 0.
    scale
        Gain on the model (1: exact; e.g. 0.8 models a 20 % underestimated friction).
    """
    import casadi as ca

    from .plant import friction_factor_sx

    fac = friction_factor_sx(angle, loads.nonuniformity_deg, loads.nonuniformity_factor)
    return _friction_ff(loads, fac, rate, band, scale, ca.exp, ca.tanh)


def friction_feedforward(loads, angle: ArrayLike, rate: ArrayLike, band: float, scale: float = 1.0) -> NDArray[np.float64]:
    """:func:`friction_feedforward_sx` for numpy arrays (N m; angle in rad, rate and band in
    rad/s); the angle factor by :func:`seadrive.disturbances.friction_factor`, the same
    interpolation."""
    from .disturbances import friction_factor

    fac = friction_factor(angle, loads.nonuniformity_deg, loads.nonuniformity_factor)
    return _friction_ff(loads, fac, np.asarray(rate, float), band, scale, np.exp, np.tanh)


def _friction_ff(loads, fac, rate, band: float, scale: float, exp, tanh):
    fc = loads.dry_friction_nm * fac
    fs = loads.static_nm * fac
    vs = loads.stribeck_speed_deg_s * (math.pi / 180.0)  # float or array
    level = fc + (fs - fc) * exp(-((rate / vs) ** 2))
    return scale * (level * tanh(rate / band) + loads.viscous_nm_s_rad * rate)


_PARAMS = ("kv", "wi", "kp", "wpi", "a_speed", "b_q", "inertia", "n_b0", "n_b1", "n_b2", "n_a1", "n_a2", "tau_f")


class CascadeController(SymbolicController):
    """Cascaded speed-PI / position-P(I) controller of both axes, with notch, disturbance
    observer and feed-forward, as one CasADi update (see :mod:`seadrive.design`).

    Per axis the state is ``[th1, th2, v, iv, ip, n1, n2, q1, q2, tau_1..tau_{m+2}]``
    (previous two encoder angles, filtered speed, speed and position integrators, notch and
    Q-filter states, the last ``m + 2`` applied torques); then the shared ``[w_prev (3),
    w_dot (3), started]`` (gyro rates, their filtered derivative, first-sample flag).
    The gains are interpolated in the *measured* elevation over the schedule grid
    (``scheduled``) or constant; outside the grid they are held at the end values.

    Feed-forward: the reference rate into the speed loop and ``Jn r''`` into the torque
    (inside the observer's view: it is an input, not a disturbance); the feed-forward of
    *modelled disturbances*, ``Jn u . omega_dot`` of the ship's rotation (gyro) and the
    friction model at the reference rate (:func:`friction_feedforward_sx`, ``[controller.cascade]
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
        The synthesised :class:`seadrive.design.CascadeDesign`.
    """

    name = "cascade"

    def __init__(self, cascade) -> None:
        super().__init__()
        from .design import cascade_spec

        self.cascade = cascade
        design = cascade.design
        self.design = design
        self.spec = cascade_spec(design)
        drv = design.require("drive")
        self.dt = 1.0 / drv.azimuth.sample_rate_hz
        if abs(drv.elevation.sample_rate_hz * self.dt - 1) > 1e-12:
            raise DesignError(f"{design.source}: [drive]: the cascade needs one sample_rate_hz for both axes")
        self.torque_max = (drv.azimuth.torque_max_nm, drv.elevation.torque_max_nm)
        self.m = tuple(ad.gains[0].delay_samples for ad in cascade.axes())
        self.n_axis = tuple(9 + m + 2 for m in self.m)
        self.n_state = sum(self.n_axis) + 7
        self.name = "cascade" if cascade.schedule == "scheduled" else "cascade_constant"
        mt = design.mount
        from .disturbances import _tilt_rotation

        self._rtilt = _tilt_rotation(np.radians(mt.tilt_deg), np.radians(mt.tilt_azimuth_deg))
        self._az_offset = np.radians(mt.azimuth_offset_deg)

    def x0(self) -> NDArray[np.float64]:
        return np.zeros(self.n_state)

    def _params(self, axis_design, el):
        """Coefficients of an axis as CasADi expressions of the measured elevation ``el``."""
        import casadi as ca

        table = np.array([_axis_params(g) for g in axis_design.gains])  # (n_el, n_par)
        grid = np.asarray(axis_design.el, float)
        if np.allclose(table, table[0]) or grid.size < 2:
            return [ca.SX(float(v)) for v in table[0]]
        elc = ca.fmin(ca.fmax(el, float(grid[0])), float(grid[-1]))
        out = []
        for j in range(table.shape[1]):
            col = table[:, j]
            out.append(ca.SX(float(col[0])) if np.allclose(col, col[0]) else ca.pw_lin(elc, ca.DM(grid), ca.DM(col)))
        return out

    def symbolic(self):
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
        az_m, el_m = y[iy["az"]], y[iy["el"]]
        u_az = ca.DM(self._rtilt @ np.array([0.0, 0.0, 1.0]))
        a_axis = az_m + self._az_offset
        u_el = ca.mtimes(ca.DM(self._rtilt), ca.vertcat(-ca.sin(a_axis), ca.cos(a_axis), 0))
        x_next = []
        u = []
        for k, ad in enumerate(self.cascade.axes()):
            m = self.m[k]
            xs = x[off[k] : off[k] + n_ax[k]]
            th1, th2, vf, iv, ip, n1, n2, q1, q2 = (xs[i] for i in range(9))
            tau_h = xs[9 : 9 + m + 2]
            kv, wi, kp, wpi, a, b, jn, nb0, nb1, nb2, na1, na2, tau_f = self._params(ad, el_m)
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
            if sp.feedforward_gyro:
                uu = u_az if k == 0 else u_el
                tau_dm = tau_dm + jn * ca.dot(uu, w_dot_n)
            if sp.friction_feedforward:
                tau_dm = tau_dm + friction_feedforward_sx(
                    getattr(self.design.loads, AXES[k]), r, rd, math.radians(sp.friction_ff_band_deg_s),
                    sp.friction_ff_scale,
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
            x_next += [th, th1e, vf_n, iv_n, ip_n, n1n, n2n, q1n, q2n, tau_hn]
            u.append(t_sat)
        x_next += [gyro, w_dot_n, ca.SX(1.0)]
        return ca.Function("cascade", [x, y], [ca.vertcat(*x_next), ca.vertcat(*u)], ["x", "y"], ["x_next", "u"])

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


@register("cascade")
def _make_cascade(design: Design, schedule: str | None = None, **_: Any) -> CascadeController:
    from .design import design_cascade

    return CascadeController(design_cascade(design, schedule, step=False, evaluate=False))


@register("cascade_constant")
def _make_cascade_constant(design: Design, **_: Any) -> CascadeController:
    return _make_cascade(design, "constant")


@register("cascade_scheduled")
def _make_cascade_scheduled(design: Design, **_: Any) -> CascadeController:
    return _make_cascade(design, "scheduled")
