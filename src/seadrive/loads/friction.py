"""Friction on an axis: ONE law, written once over an array namespace ``xp`` (``numpy`` for the
study, the reference demand and the MPC's model; ``casadi`` for the plant and the controllers'
feed-forward).

* the dry-friction level at an angle: ``[loads.<axis>] dry_friction_nm`` / ``static_nm`` times
  the once-per-turn angle factor (:func:`friction_factor`, periodic linear interpolation of
  the ``nonuniformity_deg`` / ``nonuniformity_factor`` table; ``numpy.interp`` in numpy, its
  ramp form in CasADi);
* the Stribeck level ``g(v) = Fc + (Fs - Fc) exp(-(v/vs)^2)`` (:func:`stribeck_level`);
* the sliding friction torque ``-g(v) sgn(v) - b v`` with a chosen sign function: ``sign``
  (the plant), ``tanh(v / band)`` (smooth: NMPC, feed-forward), ``copysign(1, v)`` (the
  demand) (:func:`sliding_friction`);
* LuGre's bristle dynamics on the same Stribeck level (:func:`lugre_rates`).

The feed-forward (:func:`friction_feedforward`) is minus the sliding friction at the
reference; the numpy helpers (:func:`stribeck_friction`, :func:`coulomb_friction`, ...) are
the same law with numpy's sign.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config.schema import AxisLoads

__all__ = [
    "friction_factor",
    "stribeck_level",
    "stribeck_slope_max",
    "sliding_friction",
    "lugre_rates",
    "friction_feedforward",
    "viscous_friction",
    "coulomb_friction",
    "stribeck_friction",
    "stick_slip_friction",
]


# --------------------------------------------------------------------------------------
# the law, over a namespace xp (numpy or casadi)
# --------------------------------------------------------------------------------------
def friction_factor(angle: Any, table_deg: Sequence[float], table_factor: Sequence[float], *, xp: Any = np,
                    smooth_deg: float = 0.0) -> Any:
    """Angle-dependent dry-friction factor: periodic linear interpolation of a table.

    numpy: ``numpy.interp(deg(angle), table_deg, table_factor, period=360)``. CasADi: the same
    function written as ramps ``f_0 + m_0 u + sum (m_i - m_{i-1}) max(0, u - t_i)`` of the
    wrapped angle ``u`` (equal to 1e-12, tests/test_plant.py); ``smooth_deg > 0`` rounds its
    kinks for NMPC (``max(0, y)`` -> softplus ``w log(1 + exp(y/w))`` of that width: off by
    ``w exp(-|y|/w)``, 0.013 deg half-way between 20-deg table points at w = 2 deg). The numpy
    side stays ``numpy.interp``: the ramps differ from it in the last bit, and the MPC's closed
    loop carries a last-bit change of its friction model to 17 % of a torque peak.

    Parameters
    ----------
    angle
        Axis angle (rad): float, numpy array or CasADi expression.
    table_deg, table_factor
        The ``[loads.<axis>] nonuniformity_deg`` / ``nonuniformity_factor`` table (deg,
        increasing, spanning < 360); empty tables give 1.
    xp
        The namespace of ``angle``: ``numpy`` (default) or ``casadi``.
    smooth_deg
        Width of the rounded kinks (deg); 0: exact.
    """
    xs = [float(v) for v in table_deg]
    fs = [float(v) for v in table_factor]
    if xp is np:
        a = np.asarray(angle, float)
        if not xs:
            return np.ones_like(a)
        if smooth_deg <= 0:
            return np.interp(np.rad2deg(a), xs, fs, period=360.0)
        angle = a
    elif not xs:
        return 1.0 + 0.0 * angle
    x0 = xs[0]
    t = [v - x0 for v in xs] + [360.0]
    f = fs + [fs[0]]
    slopes = [(f[i + 1] - f[i]) / (t[i + 1] - t[i]) for i in range(len(t) - 1)]
    a = angle * (180.0 / math.pi) - x0
    u = a - 360.0 * xp.floor(a / 360.0)
    out = f[0] + slopes[0] * u
    for i in range(1, len(slopes)):
        y = u - t[i]
        ramp = xp.fmax(y, 0.0) if smooth_deg <= 0 else smooth_deg * xp.log1p(xp.exp(y / smooth_deg))
        out = out + (slopes[i] - slopes[i - 1]) * ramp
    return out


def stribeck_level(speed: Any, coulomb: Any, static: Any, stribeck_speed: Any, *, xp: Any = np) -> Any:
    """The dry-friction level at a speed, ``g(v) = Fc + (Fs - Fc) exp(-(v/vs)^2)`` (N m).

    Parameters
    ----------
    speed
        Axis speed ``v`` (rad/s).
    coulomb, static
        Running and breakaway levels ``Fc``, ``Fs`` (N m).
    stribeck_speed
        Stribeck velocity ``vs`` (rad/s).
    xp
        ``numpy`` (default) or ``casadi``.
    """
    return coulomb + (static - coulomb) * xp.exp(-((speed / stribeck_speed) ** 2))


def stribeck_slope_max(loads: AxisLoads) -> float:
    """The steepest fall of the dry-friction level with speed (N m s/rad, >= 0):
    ``max_v -dg/dv = sqrt(2) exp(-1/2) (Fs - Fc) / vs`` at ``v = vs / sqrt(2)``
    (:func:`stribeck_level`), with the levels at the largest factor of the angle table. Sliding
    there, the friction acts as a *negative* viscous damping of this size."""
    fac = max(loads.nonuniformity_factor) if loads.nonuniformity_factor else 1.0
    vs = math.radians(loads.stribeck_speed_deg_s)
    return math.sqrt(2.0) * math.exp(-0.5) * fac * (loads.static_nm - loads.dry_friction_nm) / vs


def sliding_friction(speed: Any, level: Any, viscous: Any, sign: Callable[[Any], Any]) -> Any:
    """The friction torque on a sliding axis, ``-level sign(v) - b v`` (N m).

    Parameters
    ----------
    speed
        Axis speed ``v`` (rad/s).
    level
        Dry-friction level (N m): a constant (Coulomb) or :func:`stribeck_level`.
    viscous
        Viscous coefficient ``b`` (N m s/rad).
    sign
        The sign function: ``numpy.sign`` / ``casadi.sign``, or a smooth one such as
        ``lambda v: xp.tanh(v / band)``.
    """
    return -level * sign(speed) - viscous * speed


def lugre_rates(v: Any, z: Any, coulomb: Any, static: Any, stribeck_speed: float, sigma0: float, sigma1: float,
                viscous: float, *, smooth_speed: float = 0.0, xp: Any = np) -> tuple[Any, Any]:
    """LuGre friction: bristle rate ``z'`` and the friction torque on the axis (N m).

    ``g(v)`` the Stribeck level (:func:`stribeck_level`), ``z' = v - sigma0 |v| z / g(v)``,
    torque ``= -(sigma0 z + sigma1 z' + b v)``. At constant speed the steady state
    ``z = g(v) sgn(v) / sigma0`` gives ``-g(v) sgn(v) - b v``: the Stribeck curve
    (:func:`stribeck_friction`).

    Parameters
    ----------
    v, z
        Axis speed (rad/s) and bristle deflection (rad).
    coulomb, static, stribeck_speed
        ``Fc``, ``Fs`` (N m) and ``vs`` (rad/s).
    sigma0, sigma1, viscous
        Bristle stiffness (N m/rad), bristle damping and viscous coefficient (N m s/rad).
    smooth_speed
        ``> 0``: ``|v|`` replaced by ``sqrt(v^2 + smooth_speed^2)`` (rad/s).
    xp
        ``numpy`` (default: floats and arrays) or ``casadi``.
    """
    g = stribeck_level(v, coulomb, static, stribeck_speed, xp=xp)
    av = xp.sqrt(v * v + smooth_speed**2) if smooth_speed > 0 else xp.fabs(v)
    zdot = v - sigma0 * av * z / g
    return zdot, -(sigma0 * z + sigma1 * zdot + viscous * v)


def friction_feedforward(loads: AxisLoads, angle: Any, rate: Any, band: float, scale: float = 1.0, *,
                         xp: Any = np) -> Any:
    """Friction feed-forward torque (N m): what the motor adds to cancel the nominal friction.

    Minus the sliding friction (:func:`sliding_friction`) at the Stribeck level
    (:func:`stribeck_level`) of ``[loads.<axis>]``, the levels times the angle factor
    (:func:`friction_factor`, the plant's own), with the smooth sign ``tanh(v/band)``:
    ``scale * ((Fc + (Fs - Fc) exp(-(v/vs)^2)) tanh(v/band) + b v)``. For ``|v| >> band``
    (``tanh = sgn`` to 1e-8 beyond ``10 band``) it is minus the plant's sliding friction
    (:class:`seadrive.plant.nonlinear.NonlinearPlant`, model ``"stribeck"``) at speed ``v``
    and angle ``angle``; the ``tanh`` makes the sign change at a velocity reversal a smooth
    ramp of width ``~2 band`` instead of a torque step.

    Parameters
    ----------
    loads
        :class:`seadrive.config.schema.AxisLoads` of the axis.
    angle
        Axis angle (rad) where the angle factor is read (the controller passes the reference
        angle).
    rate
        Axis speed (rad/s) at which the model is evaluated (the controller passes the
        reference rate).
    band
        Velocity band of the smooth sign (rad/s), > 0.
    scale
        Gain on the model (1: exact; e.g. 0.8 models a 20 % underestimated friction).
    xp
        ``numpy`` (default) or ``casadi``, the namespace of ``angle`` and ``rate``.
    """
    if xp is np:
        rate = np.asarray(rate, float)
    fac = friction_factor(angle, loads.nonuniformity_deg, loads.nonuniformity_factor, xp=xp)
    level = stribeck_level(rate, loads.dry_friction_nm * fac, loads.static_nm * fac,
                           loads.stribeck_speed_deg_s * (math.pi / 180.0), xp=xp)
    return -scale * sliding_friction(rate, level, loads.viscous_nm_s_rad, lambda v: xp.tanh(v / band))


# --------------------------------------------------------------------------------------
# numpy forms of the same law
# --------------------------------------------------------------------------------------
def viscous_friction(omega: ArrayLike, k: float) -> NDArray[np.float64]:
    """Viscous friction ``-k omega`` (N m); ``k`` in N m s/rad, ``omega`` in rad/s."""
    return sliding_friction(np.asarray(omega, float), 0.0, k, np.sign)


def coulomb_friction(omega: ArrayLike, level: ArrayLike) -> NDArray[np.float64]:
    """Dry (Coulomb) friction ``-M_max sgn(omega)`` (N m); zero at exactly zero speed."""
    return sliding_friction(np.asarray(omega, float), np.asarray(level, float), 0.0, np.sign)


def stribeck_friction(
    omega: ArrayLike, coulomb: ArrayLike, static: ArrayLike, stribeck_speed: float, viscous: float = 0.0
) -> NDArray[np.float64]:
    """Steady-state Stribeck curve (N m).

    ``-(Fc + (Fs - Fc) exp(-(omega/vs)^2)) sgn(omega) - b omega``.

    Parameters
    ----------
    omega
        Axis speed (rad/s).
    coulomb, static
        Running and breakaway friction levels (N m).
    stribeck_speed
        Stribeck velocity ``vs`` (rad/s).
    viscous
        Viscous coefficient ``b`` (N m s/rad).
    """
    w = np.asarray(omega, float)
    level = stribeck_level(w, np.asarray(coulomb, float), np.asarray(static, float), stribeck_speed)
    return sliding_friction(w, level, viscous, np.sign)


def stick_slip_friction(
    omega: ArrayLike, applied: ArrayLike, coulomb: ArrayLike, static: ArrayLike, omega_eps: float
) -> NDArray[np.float64]:
    """Karnopp stick-slip friction (N m): holds the axis when it is (nearly) still.

    Inside ``|omega| < omega_eps`` the friction cancels the other torques ``applied`` up to
    the breakaway level; outside it is Coulomb friction.

    Parameters
    ----------
    omega
        Axis speed (rad/s).
    applied
        Sum of all other torques on the axis (N m).
    coulomb, static
        Running and breakaway levels (N m).
    omega_eps
        Stick band (rad/s).
    """
    w = np.asarray(omega, float)
    a = np.asarray(applied, float)
    stuck = np.abs(w) < omega_eps
    hold = -np.clip(a, -np.asarray(static, float), np.asarray(static, float))
    return np.where(stuck, hold, coulomb_friction(w, coulomb))


def axis_load_friction_levels(loads: AxisLoads, angle: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Running and breakaway dry-friction levels (N m) at axis angle(s) ``angle`` (rad)."""
    f = friction_factor(angle, loads.nonuniformity_deg, loads.nonuniformity_factor)
    return loads.dry_friction_nm * f, loads.static_nm * f


FRICTION_MODELS = ("stribeck", "coulomb", "lugre", "none")


def _sx_clip(x, lo, hi, smooth: bool, width: float):
    """``clip(x, lo, hi)`` in CasADi; ``smooth``: a smooth saturation of corner ``width``."""
    import casadi as ca

    if not smooth:
        return ca.fmin(ca.fmax(x, lo), hi)
    # smooth saturation: 0.5 (sqrt((x-lo)^2+e^2) - sqrt((x-hi)^2+e^2)) + (lo+hi)/2
    e2 = width**2
    return 0.5 * (ca.sqrt((x - lo) ** 2 + e2) - ca.sqrt((x - hi) ** 2 + e2)) + 0.5 * (lo + hi)
