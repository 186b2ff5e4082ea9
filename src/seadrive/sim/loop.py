"""The sampled-data closed loop: continuous plant, discrete controller, sensors, loads.

One controller period ``[t_k, t_k + dt)``
-----------------------------------------
1. The encoder reads the plant's axis angles, quantised to ``2 pi / 2^bits``; the reading
   reaches the controller ``delay_samples`` periods later (a FIFO in the loop state). The
   gyro (ship body rates, noisy and biased) and the reference (computed from the *measured*
   ship attitude) are exogenous and precomputed on the time grid, delayed alike.
2. The controller maps ``y_k`` (laid out as :data:`seadrive.controllers.base.Y_LAYOUT`) to the two
   torque commands, clipped to the drives' ``torque_max_nm`` and held (zero-order hold)
   over the period.
3. The continuous nonlinear plant ``x' = f(x, u, w)`` is integrated over the period with
   ``substeps`` fixed-step classical Runge-Kutta (RK4) steps of ``h = dt / substeps``. The
   exogenous vector ``w`` (ship motion, wind, ...) is given at the sample times and
   interpolated linearly inside the period (its highest frequency, a few tens of Hz, is far
   below the 2 kHz sample rate: the interpolation error is ``h^2 w''/8``, below 1e-4).

Speed: compiling the closed loop once
-------------------------------------
For a :class:`~seadrive.controllers.base.SymbolicController` the whole period (controller update,
saturation, quantisation, delay line and the RK4 sub-steps of the plant) is one CasADi
``Function`` ``(z_k, e_k) -> (z_{k+1}, out_k)`` with ``z = [x; c; fifo]``. It is rolled out
over the run in one of two ways:

- ``backend="c"`` (default when ``gcc`` works): the period function is generated as C, a
  20-line driver loops over the samples, and both are compiled into a shared library,
  cached under :func:`cache_dir` by the SHA-256 of the source (so a design compiles once and
  every later run, process and grid point reuses it);
- ``backend="vm"``: CasADi ``mapaccum`` in chunks in the CasADi virtual machine (no compiler
  needed; several times slower). Used automatically if compilation fails.

A plain :class:`~seadrive.controllers.base.Controller` (MPC) is stepped from Python. After each
``step`` the controller says (:meth:`~seadrive.controllers.base.Controller.hold_periods`, default
1) how many drive periods its torque holds whatever the measurements in between (an MPC
solving every ``decim``-th sample: ``decim``); the plant is advanced that many periods in one
call of a compiled driver (:func:`compile_hold`; CasADi ``mapaccum`` without a compiler), and
``step`` is then called at each of those samples with the measurement it would have seen
(encoder angles of the states just produced, quantised, through the delay line). A torque
other than the promised one re-advances the plant from that sample, so the result is always
the sample-by-sample one (``rollout_python(..., hold=False)``, kept as the reference).
On the grid, a Python-stepped controller runs each point in a fork of the process holding the
never-run controller, so that no point depends on which points ran before it in its process.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from ..config.errors import DesignError
from ..plant.nonlinear import rk4

__all__ = [
    "LoopSpec",
    "plant_period_function",
    "period_function",
    "plant_hold_function",
]


Backend = Literal["auto", "c", "vm"]


# --------------------------------------------------------------------------------------
# the loop, symbolically
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LoopSpec:
    """Everything the engine needs to build one controller period.

    Attributes
    ----------
    f
        Continuous plant ``Function('f', [x, u, w], [xdot])``: ``n_x`` states, 2 torque
        commands (N m), ``n_w`` exogenous inputs.
    encoder
        ``Function('enc', [x], [angles])``: the two axis angles the encoders read (rad).
    ctrl
        ``Function('ctrl', [c, y], [c_next, u])``: the controller, ``y`` of size
        ``2 + n_ext`` (encoder angles first, then the exogenous measurement part).
    dt
        Controller period (s).
    substeps
        RK4 steps per period.
    delay_samples
        Measurement delay of the encoder reading, in periods.
    encoder_step
        Encoder quantum per axis (rad); 0 for an ideal encoder.
    torque_limit
        Torque command limit per axis (N m), ``inf`` for none.
    """

    f: ca.Function
    encoder: ca.Function
    ctrl: ca.Function
    dt: float
    substeps: int = 4
    delay_samples: int = 0
    encoder_step: tuple[float, float] = (0.0, 0.0)
    torque_limit: tuple[float, float] = (np.inf, np.inf)

    @property
    def n_x(self) -> int:
        """Plant states."""
        return int(self.f.size1_in(0))

    @property
    def n_w(self) -> int:
        """Exogenous plant inputs."""
        return int(self.f.size1_in(2))

    @property
    def n_c(self) -> int:
        """Controller states."""
        return int(self.ctrl.size1_in(0))

    @property
    def n_ext(self) -> int:
        """Exogenous part of the measurement (gyro, reference)."""
        return int(self.ctrl.size1_in(1)) - 2

    @property
    def n_z(self) -> int:
        """Size of the loop state ``[x; c; fifo]``."""
        return self.n_x + self.n_c + 2 * self.delay_samples

    @property
    def n_e(self) -> int:
        """Size of the per-period exogenous vector ``[w_k; w_k+1; y_ext_k]``."""
        return 2 * self.n_w + self.n_ext

    N_OUT = 4  # out_k = [u_applied (2), u_commanded (2)]

    def _check(self) -> None:
        if self.f.size1_in(1) != 2:
            raise DesignError(f"plant f: expected 2 torque inputs, got {self.f.size1_in(1)}")
        if self.encoder.size1_out(0) != 2:
            raise DesignError("plant encoder: expected 2 angles")
        if self.ctrl.size1_out(1) != 2:
            raise DesignError("controller: expected 2 torque commands")
        if self.substeps < 1 or self.delay_samples < 0 or not self.dt > 0:
            raise DesignError("loop: expected substeps >= 1, delay_samples >= 0, dt > 0")


def _quantise(a: ca.SX, q: float) -> ca.SX:
    """Round to the nearest multiple of ``q`` (encoder counts); identity for ``q == 0``."""
    if q <= 0:
        return a
    return q * ca.floor(a / q + 0.5)


def _encoder_fifo(spec: LoopSpec, x: ca.SX, fifo: ca.SX, m: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The encoders at the state ``x``: the true angles, the quantised reading the controller
    sees ``m`` samples late (from the delay line ``fifo``, two entries per sample) and the
    delay line's next value."""
    ang = spec.encoder(x)
    reading = ca.vertcat(_quantise(ang[0], spec.encoder_step[0]), _quantise(ang[1], spec.encoder_step[1]))
    if m > 0:
        return ang, fifo[:2], ca.vertcat(fifo[2:], reading)
    return ang, reading, ca.SX(0, 1)


def _clip(u: ca.SX, lim: float) -> ca.SX:
    if not np.isfinite(lim):
        return u
    return ca.fmin(ca.fmax(u, -lim), lim)


def plant_period_function(spec: LoopSpec) -> ca.Function:
    """``Function('plant_period', [x, u, w0, w1], [x_next])``: the RK4 sub-steps over one period
    (:func:`seadrive.plant.nonlinear.rk4`, ``w`` interpolated linearly inside it)."""
    return rk4(spec.f, spec.dt, spec.substeps, interpolate=True, name="plant_period")


def period_function(spec: LoopSpec) -> ca.Function:
    """The closed loop over one controller period, ``(z_k, e_k) -> (z_{k+1}, out_k)``.

    ``z = [x (n_x); c (n_c); fifo (2 delay_samples)]``, the FIFO holding the encoder readings
    of the last ``delay_samples`` periods, oldest first. ``e = [w_k; w_{k+1}; y_ext_k]``.
    ``out = [u_applied_az, u_applied_el, u_cmd_az, u_cmd_el]`` (N m).
    """
    spec._check()
    nx, nc, nw, m = spec.n_x, spec.n_c, spec.n_w, spec.delay_samples
    z = ca.SX.sym("z", spec.n_z)
    e = ca.SX.sym("e", spec.n_e)
    x, c, fifo = z[:nx], z[nx : nx + nc], z[nx + nc :]
    w0, w1, yext = e[:nw], e[nw : 2 * nw], e[2 * nw :]
    ang, seen, fifo_next = _encoder_fifo(spec, x, fifo, m)
    c_next, u_cmd = spec.ctrl(c, ca.vertcat(seen, yext))
    u = ca.vertcat(_clip(u_cmd[0], spec.torque_limit[0]), _clip(u_cmd[1], spec.torque_limit[1]))
    x_next = plant_period_function(spec)(x, u, w0, w1)
    return ca.Function(
        "seadrive_period",
        [z, e],
        [ca.vertcat(x_next, c_next, fifo_next), ca.vertcat(u, u_cmd)],
        ["z", "e"],
        ["z_next", "out"],
        {"cse": True},  # common subexpressions of the RK4 stages: ~12 % fewer operations
    )


def plant_hold_function(spec: LoopSpec) -> ca.Function:
    """``Function('seadrive_plant', [x, u, w0, w1], [x_next, angles_next])``: one plant period
    (:func:`plant_period_function`) and the encoders' (unquantised) angles at its end."""
    pp = plant_period_function(spec)
    x = ca.SX.sym("x", spec.n_x)
    u = ca.SX.sym("u", 2)
    w0 = ca.SX.sym("w0", spec.n_w)
    w1 = ca.SX.sym("w1", spec.n_w)
    xn = pp(x, u, w0, w1)
    return ca.Function("seadrive_plant", [x, u, w0, w1], [xn, spec.encoder(xn)],
                       ["x", "u", "w0", "w1"], ["x_next", "angles_next"])
