"""Linear model predictive drive control with OSQP: one sparse QP, built once, re-solved.

The problem
-----------
Each axis ``i`` is a discrete linear model at the MPC rate (:class:`AxisModel`),
``x+ = A x + B u + Bd d`` with outputs ``angle = c_angle x`` and ``speed = c_speed x``.
The reference (known ahead for harmonic seas: :class:`Preview`) gives the angle, rate and
acceleration at every horizon sample; a *tracking map* turns them (and the observer's
disturbance estimate ``d``) into the state ``x_ref`` and the feedforward torque ``u_ff`` of
exact tracking (:func:`tracking_map`). The QP is written in deviations from them,
``x~ = x - x_ref``, ``u~ = u - u_ff``::

    min  sum_k (c_angle x~_k / e_angle)^2 + (c_speed x~_k / e_speed)^2 + (u~_k / e_torque)^2
         + x~_N' P x~_N  + slack terms
    s.t. x~_{k+1} = A x~_k + B u~_k + r_k        (r_k: the reference's own model residual)
         |u_k| <= u_max,  |speed_k| <= v_max     (hard)
         |u_k - u_{k-1}| <= du_max dt            (hard, optional)
         |angle error_k| <= e_soft + s_k, s_k>=0 (soft, optional)

``P`` solves the discrete Riccati equation of the same weights, so with the constraints
inactive the first move is the infinite-horizon LQ law, whatever ``N``. Every variable is
divided by its acceptable size (Bryson's rule: the weights' own scales), so the scaled
problem is O(1). In deviation form the cost is fixed: from one sample to the next only the
bounds ``l, u`` change (initial state, residuals, limits shifted by the feedforward), and
when the azimuth inertia ``J_az(el)`` moves the dynamics blocks and the terminal block are
written into ``A`` and ``P`` *in place* (``Ax_idx``, ``Px_idx``): no rebuild. The previous
solution, shifted by one sample, warm-starts OSQP.

That sparse QP (:class:`MpcQP`) is the definition. By default it is solved in condensed form
(:class:`CondensedQP`): the states eliminated per axis, the ``N`` moves (and slacks) left,
``q``, ``l``, ``u`` and the feedforward written by one product per sample; two OSQP
iterations instead of four in steady tracking, a smaller KKT system (benchmarks/mpc.py).

The disturbance along the horizon may vary per sample: the observer's estimate plus a
modelled torque (the friction model at the reference, ``disturbance_model``), which the
observer also takes as a known input.

A failed solve (infeasible, or stopped early without meeting the constraints) never stops a
simulation: the controller applies the previous plan shifted by the samples since it was
computed, and after ``N`` failed samples in a row hands over to a fallback controller (the
classical cascade, or the saturated LQ law when none is given); an iterate stopped early
that meets the constraints is applied. :class:`MpcStats` counts every case.

Both axes live in one block-diagonal QP (one OSQP call per sample).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from .config import Design, DesignError, MpcSection
from .controllers import Controller, Measurement, register

__all__ = [
    "ARCSEC",
    "AxisModel",
    "AxisLimits",
    "Weights",
    "Preview",
    "tracking_map",
    "observer_gain",
    "MpcQP",
    "MpcStats",
    "Plan",
    "LinearMPC",
    "mpc_settings",
    "make_mpc",
]

ARCSEC = math.pi / (180.0 * 3600.0)  # rad per arcsec

_SOLVED = {"solved"}
_INF = 1.0e30  # OSQP_INFTY


# --------------------------------------------------------------------------------------
# models, weights, limits
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AxisModel:
    """One axis, discrete at the MPC rate: ``x+ = A x + B u + Bd d`` (SI).

    Attributes
    ----------
    A, B, Bd
        ``(n, n)``, ``(n,)``, ``(n,)``: state matrix, torque input (N m), disturbance input (N m).
    c_angle, c_speed
        ``(n,)``: the pointing angle (rad) and the load speed (rad/s) as functions of the state.
    dt
        Sample period (s).
    kinds
        Per state ``"angle"``, ``"speed"`` or ``"torque"``: selects the state's scale.
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    Bd: NDArray[np.float64]
    c_angle: NDArray[np.float64]
    c_speed: NDArray[np.float64]
    dt: float
    kinds: tuple[str, ...]

    @property
    def n(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @classmethod
    def from_statespace(cls, sys) -> AxisModel:
        """From a discrete :class:`control.StateSpace` of :func:`seadrive.plant.linear_model`.

        Uses input ``torque`` and ``disturbance``, outputs ``angle`` and ``load_speed``; the
        state names give each state's kind (``*angle`` angle, ``*speed`` speed, ``*torque``
        torque).
        """
        if not sys.dt:
            raise DesignError("mpc: expected a discrete model (dt > 0)")
        ins = list(sys.input_labels)
        outs = list(sys.output_labels)
        A = np.asarray(sys.A, float)
        B = np.asarray(sys.B, float)
        C = np.asarray(sys.C, float)
        kinds = []
        for s in sys.state_labels:
            if s.endswith("torque"):
                kinds.append("torque")
            elif s.endswith("speed") or s.endswith("rate"):
                kinds.append("speed")
            else:
                kinds.append("angle")
        return cls(
            A=A,
            B=B[:, ins.index("torque")].copy(),
            Bd=B[:, ins.index("disturbance")].copy(),
            c_angle=C[outs.index("angle")].copy(),
            c_speed=C[outs.index("load_speed")].copy(),
            dt=float(sys.dt),
            kinds=tuple(kinds),
        )


@dataclass(frozen=True)
class Weights:
    """Acceptable sizes (Bryson's rule; also the QP's scales), SI.

    Attributes
    ----------
    angle
        Angle tracking error (rad).
    speed
        Speed tracking error (rad/s).
    torque
        Torque beyond the feedforward (N m).
    slack
        Weight of the scaled slack of the soft angle bound (linear and quadratic).
    """

    angle: float
    speed: float
    torque: float
    slack: float = 1.0e3

    def state_weight(self, m: AxisModel) -> NDArray[np.float64]:
        """``Q = c_a' c_a / e_a^2 + c_s' c_s / e_s^2`` (n x n)."""
        return np.outer(m.c_angle, m.c_angle) / self.angle**2 + np.outer(m.c_speed, m.c_speed) / self.speed**2

    def input_weight(self) -> float:
        """``R = 1 / e_u^2``."""
        return 1.0 / self.torque**2

    def state_scale(self, m: AxisModel) -> NDArray[np.float64]:
        """Per-state scale (rad, rad/s or N m) of the deviation variables."""
        s = {"angle": self.angle, "speed": self.speed, "torque": self.torque}
        return np.array([s[k] for k in m.kinds])


@dataclass(frozen=True)
class AxisLimits:
    """Hard limits of one axis (SI). ``torque_rate = None``: no torque-rate limit;
    ``error_soft = None``: no soft bound on the angle tracking error (rad)."""

    torque: float
    speed: float
    torque_rate: float | None = None
    error_soft: float | None = None


def one_blas_thread():
    """Context: BLAS on one thread. The MPC's matrices are small (tens to hundreds of rows);
    OpenBLAS's threads only contend on a shared machine (measured: a 50 x 255 by 255 x 255
    product 35 ms on 2 threads under load, 0.23 ms on one; the N = 50 build 6.8 -> 0.56 s)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def dare(
    a: NDArray[np.float64], b: NDArray[np.float64], q: NDArray[np.float64], r: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Stabilising solution of ``X = A'XA - A'XB (R + B'XB)^-1 B'XA + Q``.

    The structured doubling algorithm (quadratic convergence, a few small matrix products
    per iteration): for the small, well-scaled systems here it is ~50x faster than
    :func:`scipy.linalg.solve_discrete_are` (which balances and runs a QZ), and it matters
    because the azimuth model is re-derived at every elevation step.
    """
    n = a.shape[0]
    eye = np.eye(n)
    ak = np.array(a, float)
    gk = b @ np.linalg.solve(np.atleast_2d(r), b.T)
    hk = np.array(q, float)
    for _ in range(100):
        wk = np.linalg.inv(eye + gk @ hk)
        a1 = ak @ wk
        h1 = hk + ak.T @ hk @ wk @ ak
        gk = gk + a1 @ gk @ ak.T
        ak = a1 @ ak
        if np.abs(h1 - hk).max() <= 1e-13 * max(1.0, np.abs(h1).max()):
            hk = h1
            break
        hk = h1
    else:
        raise DesignError("mpc: the Riccati iteration did not converge (is the axis model stabilisable?)")
    return 0.5 * (hk + hk.T)


def terminal_weight(m: AxisModel, w: Weights) -> NDArray[np.float64]:
    """Solution ``P`` of the discrete algebraic Riccati equation of the MPC's weights."""
    q = w.state_weight(m)
    r = np.array([[w.input_weight()]])
    # scale to O(1) for the solver, then back
    s = w.state_scale(m)
    a = m.A / s[:, None] * s[None, :]
    b = (m.B / s * w.torque)[:, None]
    qs = q * s[:, None] * s[None, :]
    ps = dare(a, b, qs, r * w.torque**2)
    ps = 0.5 * (ps + ps.T)
    return ps / s[:, None] / s[None, :]


def lq_gain(m: AxisModel, w: Weights, p: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Infinite-horizon LQ gain ``K`` (``u~ = -K x~``) of the MPC's weights."""
    p = terminal_weight(m, w) if p is None else p
    r = w.input_weight()
    b = m.B
    return (b @ p @ m.A) / (r + b @ p @ b)


def tracking_map(m: AxisModel) -> NDArray[np.float64]:
    """Map ``[angle, rate, accel, d]`` of the reference to ``[x_ref; u_ff]``, ``(n+1, 4)``.

    The reference is locally a constant-acceleration motion; the state and torque that make
    the *discrete* model follow it exactly solve, with ``x_k = v0 + v1 t_k + v2 t_k^2/2`` and
    ``u_k = u0 + u1 t_k``, the coefficient equations of ``x_{k+1} = A x_k + B u_k + Bd d``
    together with ``angle(v0, v1, v2) = (theta, omega, alpha)`` and
    ``speed(v0, v1, v2) = (omega, alpha, 0)``. Solved once by least squares (exact for the
    rigid and two-mass models); the rows of ``v0`` and ``u0`` are returned.
    """
    n, dt = m.n, m.dt
    eye = np.eye(n)
    a, b = m.A, m.B
    # unknowns z = [v0, v1, v2, u0, u1]  (3n + 2); parameters p = [theta, omega, alpha, d]
    nz = 3 * n + 2
    rows_g, rows_h = [], []
    # t^2 terms: (A - I) v2 / 2 = 0  -> (A - I) v2 = 0
    g = np.zeros((n, nz))
    g[:, 2 * n : 3 * n] = a - eye
    rows_g.append(g)
    rows_h.append(np.zeros((n, 4)))
    # t^1 terms: v1 + v2 dt = A v1 + B u1
    g = np.zeros((n, nz))
    g[:, n : 2 * n] = eye - a
    g[:, 2 * n : 3 * n] = dt * eye
    g[:, 3 * n + 1] = -b
    rows_g.append(g)
    rows_h.append(np.zeros((n, 4)))
    # t^0 terms: v0 + v1 dt + v2 dt^2/2 = A v0 + B u0 + Bd d
    g = np.zeros((n, nz))
    g[:, :n] = eye - a
    g[:, n : 2 * n] = dt * eye
    g[:, 2 * n : 3 * n] = 0.5 * dt**2 * eye
    g[:, 3 * n] = -b
    h = np.zeros((n, 4))
    h[:, 3] = m.Bd
    rows_g.append(g)
    rows_h.append(h)
    # outputs
    for c, vals in ((m.c_angle, (0, 1, 2)), (m.c_speed, (1, 2, None))):
        for block, pidx in enumerate(vals):
            g = np.zeros((1, nz))
            g[0, block * n : (block + 1) * n] = c
            h = np.zeros((1, 4))
            if pidx is not None:
                h[0, pidx] = 1.0
            rows_g.append(g)
            rows_h.append(h)
    G = np.vstack(rows_g)
    H = np.vstack(rows_h)
    # column scaling for conditioning (u in N m, states in rad)
    cs = np.ones(nz)
    bn = np.abs(b).max()
    cs[3 * n :] = 1.0 / bn if bn > 0 else 1.0
    Z = np.linalg.lstsq(G * cs, H, rcond=None)[0] * cs[:, None]
    res = G @ Z - H
    if np.abs(res).max() > 1e-6 * max(1.0, np.abs(H).max()):
        raise DesignError("mpc: the axis model cannot follow a constant-acceleration reference exactly")
    return np.vstack([Z[:n], Z[3 * n : 3 * n + 1]])


def observer_gain(m: AxisModel, sigma_d: float, sigma_y: float, delay: float = 0.0) -> NDArray[np.float64]:
    """Steady-state Kalman gain (current-estimator form) of the model augmented with a
    random-walk input disturbance, from the angle measurement.

    Parameters
    ----------
    m
        The axis model.
    sigma_d
        Disturbance random-walk step per sample (N m); the torque input gets the same noise.
    sigma_y
        Angle measurement noise (rad).
    delay
        Measurement delay (s): the encoder reads ``angle(t - delay) ~ (c_angle - delay
        c_speed) x(t)`` (the neglected term, ``delay^2 accel / 2``, is 1e-8 rad at 0.5 ms).

    Returns
    -------
    ndarray (n+1,)
        ``L`` with ``xa(k|k) = xa(k|k-1) + L (y - c_meas x(k|k-1))``, ``xa = [x; d]``.
    """
    n = m.n
    aa = np.zeros((n + 1, n + 1))
    aa[:n, :n] = m.A
    aa[:n, n] = m.Bd
    aa[n, n] = 1.0
    ca = np.append(m.c_angle - delay * m.c_speed, 0.0)
    g = np.append(m.B, 0.0)
    w = np.outer(g, g) * sigma_d**2
    w[n, n] += sigma_d**2
    w += np.eye(n + 1) * 1e-30
    # scale the states for the Riccati solver
    s = np.append(np.where(np.abs(m.c_angle) > 0, sigma_y, 1.0), sigma_d)
    s = np.maximum(s, 1e-12)
    ass = aa / s[:, None] * s[None, :]
    ws = w / s[:, None] / s[None, :]
    cs = (ca * s) / sigma_y
    p = dare(ass.T, cs[:, None], ws, np.array([[1.0]]))
    k = p @ cs / (cs @ p @ cs + 1.0)
    return k * s / sigma_y


# --------------------------------------------------------------------------------------
# the reference over the horizon
# --------------------------------------------------------------------------------------
class Preview:
    """The reference of both axes on a uniform time grid, read over the horizon by slicing.

    Parameters
    ----------
    t0, dt
        Time of the first sample and spacing (s).
    angle, rate, accel
        ``(2, n)`` reference angles (rad), rates (rad/s), accelerations (rad/s^2) of
        ``[azimuth, elevation]``. Past the last sample the last value is held.
    """

    def __init__(self, t0: float, dt: float, angle: ArrayLike, rate: ArrayLike, accel: ArrayLike) -> None:
        self.t0 = float(t0)
        self.dt = float(dt)
        angle = np.asarray(angle, float)
        rate = np.asarray(rate, float)
        accel = np.asarray(accel, float)
        if not (angle.shape == rate.shape == accel.shape) or angle.ndim != 2 or angle.shape[1] < 2:
            raise DesignError("mpc preview: expected angle, rate, accel of the same shape (n_axes, n >= 2)")
        if not (np.all(np.isfinite(angle)) and np.all(np.isfinite(rate)) and np.all(np.isfinite(accel))):
            raise DesignError("mpc preview: the reference contains NaN or infinite values")
        self.n_axes, self.n = angle.shape
        # (n, 3 n_axes) rows of [angle, rate, accel] per axis: a horizon is one slice
        self.table = np.ascontiguousarray(np.stack([angle, rate, accel], axis=1).reshape(3 * self.n_axes, -1).T)

    @property
    def angle(self) -> NDArray[np.float64]:
        """``(n_axes, n)`` reference angles (rad)."""
        return self.table[:, 0::3].T

    @property
    def rate(self) -> NDArray[np.float64]:
        """``(n_axes, n)`` reference rates (rad/s)."""
        return self.table[:, 1::3].T

    @property
    def accel(self) -> NDArray[np.float64]:
        """``(n_axes, n)`` reference accelerations (rad/s^2)."""
        return self.table[:, 2::3].T

    @classmethod
    def from_function(
        cls, fn: Callable[[NDArray[np.float64]], tuple[ArrayLike, ArrayLike, ArrayLike]], t0: float, t1: float, dt: float
    ) -> Preview:
        """Sample ``fn(t) -> (angle, rate, accel)`` (each ``(2, len(t))``) once on ``[t0, t1]``."""
        t = t0 + dt * np.arange(int(math.ceil((t1 - t0) / dt - 1e-9)) + 1)
        a, r, c = fn(t)
        return cls(t0, dt, a, r, c)

    @classmethod
    def from_reference(cls, ref) -> Preview:
        """From a :class:`seadrive.kinematics.Reference`-like object sampled uniformly
        (attributes ``t``, ``az``, ``el``, ``az_rate``, ``el_rate``, ``az_accel``, ``el_accel``)."""
        t = np.asarray(ref.t, float)
        dt = float(t[1] - t[0])
        return cls(
            t[0],
            dt,
            np.vstack([ref.az, ref.el]),
            np.vstack([ref.az_rate, ref.el_rate]),
            np.vstack([ref.az_accel, ref.el_accel]),
        )

    def window(self, t: float, n: int, stride: int) -> NDArray[np.float64]:
        """Reference at ``t, t + stride dt, ...`` (``n`` samples): ``(n, 3 n_axes)`` rows of
        ``[angle, rate, accel]`` per axis (a view when inside the table)."""
        i0 = int(round((t - self.t0) / self.dt))
        i1 = i0 + stride * (n - 1)
        if i0 >= 0 and i1 < self.n:  # the common case: a view, no copy
            return self.table[i0 : i1 + 1 : stride]
        idx = i0 + stride * np.arange(n)
        np.clip(idx, 0, self.n - 1, out=idx)
        return self.table[idx]


def extrapolate(angle: ArrayLike, rate: ArrayLike, accel: ArrayLike, tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """Constant-acceleration extrapolation of the current reference over ``tau`` (s), in the
    layout of :meth:`Preview.window` (used when a controller has no preview)."""
    now = np.array((angle, rate, accel), float)  # (3, n_axes)
    n = len(tau)
    key = (n, float(tau[-1]))
    m = _EXTRAPOLATION.get(key)
    if m is None:
        t = np.asarray(tau, float)
        m = np.zeros((n, 3, 3))
        m[:, 0, 0] = m[:, 1, 1] = m[:, 2, 2] = 1.0
        m[:, 0, 1] = m[:, 1, 2] = t
        m[:, 0, 2] = 0.5 * t**2
        m = _EXTRAPOLATION[key] = m.reshape(3 * n, 3)
    return (m @ now).reshape(n, 3, -1).transpose(0, 2, 1).reshape(n, -1)


_EXTRAPOLATION: dict[tuple[int, float], NDArray[np.float64]] = {}


# --------------------------------------------------------------------------------------
# the QP
# --------------------------------------------------------------------------------------
@dataclass
class Plan:
    """One solve: the planned torques and the solver's report.

    Attributes
    ----------
    u
        ``(n_axes, N)`` planned motor torques (N m), feedforward included.
    z
        The scaled solution vector (:meth:`MpcQP.states` gives the planned states).
    status
        OSQP status string.
    iters
        OSQP iterations.
    ok
        The plan may be applied: solved, or stopped early primal feasible (see
        :meth:`_WarmSolve.solve`).
    """

    u: NDArray[np.float64]
    z: NDArray[np.float64]
    status: str
    iters: int
    ok: bool


class _AxisData:
    """One axis at one elevation: model, tracking map, observer and LQ gains, and the scaled
    maps from the reference ``[angle, rate, accel]`` and disturbance ``d`` to the bounds."""

    def __init__(self, m: AxisModel, w: Weights, sigma_d: float = 1.0, sigma_y: float = 1e-7, delay: float = 0.0) -> None:
        self.m = m
        n = self.n = m.n
        self.tm = tracking_map(m)
        self.lg = observer_gain(m, sigma_d, sigma_y, delay)
        self.k = lq_gain(m, w)
        self.p_term = terminal_weight(m, w)
        sx = self.sx = w.state_scale(m)
        mx = self.tm[:n]  # (n, 4)
        mu = self.tm[n]  # (4,)
        ed = np.zeros(4)
        ed[3] = 1.0
        g0 = m.A @ mx + np.outer(m.B, mu) + np.outer(m.Bd, ed)  # r_k = g0 p_k - mx p_{k+1}
        e0 = -g0 / sx[:, None]  # scaled rhs of the dynamics rows: -r/s_x = e0 p_k + e1 p_{k+1}
        e1 = mx / sx[:, None]
        self.e0 = e0[:, :3].T  # (3, n)
        self.e1 = e1[:, :3].T
        self.ed0 = e0[:, 3].copy()  # (n,): the disturbance of sample k
        self.ed1 = e1[:, 3].copy()  # and of sample k + 1
        self.mx0 = e1[:, :3].T  # x_ref_0 / s_x = mx0' w_0 + mxd d
        self.mxd = e1[:, 3]
        self.mu = mu[:3]  # u_ff = mu' w + mud d
        self.mud = mu[3]
        # augmented observer model [x; d]
        self.aa = np.zeros((n + 1, n + 1))
        self.aa[:n, :n] = m.A
        self.aa[:n, n] = m.Bd
        self.aa[n, n] = 1.0
        self.ba = np.append(m.B, 0.0)
        self.ca = np.append(m.c_angle - delay * m.c_speed, 0.0)  # what the (delayed) encoder reads


class _WarmSolve:
    """The re-solve both QP forms share: write the sample's vectors, warm-start from the last
    good solution shifted by one sample (index arrays ``_shift``), solve. The host sets
    ``_ext`` (OSQP's compiled solver), ``q``, ``l``, ``u``, ``_q_varies``, ``_shift``,
    ``_x_ws``, ``_y_ws``."""

    #: statuses whose iterate is used when it is primal feasible to 10 x eps_abs: OSQP stopped
    #: short of the optimality tolerance (the dual residual), not of the constraints
    _USABLE = frozenset({"maximum iterations reached", "solved inaccurate"})

    def solve(self, shift: bool = True) -> tuple[NDArray, str, int]:
        """Solve with the current vectors. Returns the scaled primal solution, the status and
        the iterations; ``self.usable`` says whether the solution may be applied: solved,
        or stopped early (iteration limit, inaccurate) at a primal residual below 10 x
        ``eps_abs`` (constraints met to that, optimality not yet; real-time MPC applies
        such iterates, and the hardware limits are clipped anyway)."""
        ext = self._ext
        ext.update_data_vec(q=self.q if self._q_varies else None, l=self.l, u=self.u)
        if shift:
            xs, ys = self._shift
            ext.warm_start(self._x_ws[xs], self._y_ws[ys])
        ext.solve()
        info = ext.info
        st = info.status
        sol = ext.solution
        x = sol.x  # a copy of the solver's vector
        ok = st in _SOLVED or (st in self._USABLE and info.prim_res <= 10.0 * ext.get_settings().eps_abs)
        self.usable = ok
        if ok:
            self._x_ws = x
            self._y_ws = sol.y
        return x, st, int(info.iter)

    def matrices(self) -> dict[str, NDArray]:
        """The current ``P, q, A, l, u`` (dense copies), for inspection and tests."""
        return {"P": self.P.toarray(), "q": self.q.copy(), "A": self.A.toarray(), "l": self.l.copy(), "u": self.u.copy()}


class MpcQP(_WarmSolve):
    """The sparse OSQP problem of all axes, built once; re-solved with new bounds.

    Layout: variables ``[xi_0..xi_N (k-major, all axes), mu_0..mu_{N-1} (all axes),
    slacks]``, every one divided by its scale; constraint rows grouped by kind and k-major
    over all axes, so each kind of bound is written for all axes by one array operation.

    Parameters
    ----------
    axes
        One :class:`_AxisData` per axis (same ``dt``).
    weights, limits
        One :class:`Weights` / :class:`AxisLimits` per axis. The torque-rate limit and the
        soft bound must be given for every axis or for none.
    N
        Horizon (samples).
    eps, max_iter
        OSQP ``eps_abs = eps_rel`` (scaled problem) and iteration limit.
    """

    def __init__(
        self,
        axes: Sequence[_AxisData],
        weights: Sequence[Weights],
        limits: Sequence[AxisLimits],
        N: int,
        *,
        eps: float = 1e-3,
        max_iter: int = 200,
        setup_solver: bool = True,
    ) -> None:
        if N < 2:
            raise DesignError(f"mpc: horizon N = {N}: expected >= 2")
        self.setup_solver = setup_solver
        self.N = N
        self.axes = list(axes)
        self.weights = list(weights)
        self.limits = list(limits)
        na = self.na = len(self.axes)
        self.dt = self.axes[0].m.dt
        rate = [lim.torque_rate is not None for lim in self.limits]
        soft = [lim.error_soft is not None for lim in self.limits]
        if len(set(rate)) > 1 or len(set(soft)) > 1:
            raise DesignError("mpc: give the torque-rate limit and the soft bound for every axis or for none")
        self.rate, self.soft = rate[0], soft[0]
        self.ns = [a.n for a in self.axes]
        self.off = np.concatenate([[0], np.cumsum(self.ns)]).astype(int)
        nt = self.nt = int(self.off[-1])
        # variables
        self.V_u = nt * (N + 1)
        self.V_s = self.V_u + na * N
        self.nv = self.V_s + (na * N if self.soft else 0)
        # rows
        self.R_dyn = nt  # rows 0..nt-1: initial state
        self.R_u = nt * (N + 1)
        self.R_v = self.R_u + na * N
        self.R_du = self.R_v + na * N
        self.R_soft = self.R_du + (na * N if self.rate else 0)  # first move + N-1 differences
        self.nr = self.R_soft + (3 * na * N if self.soft else 0)
        self.su = np.array([w.torque for w in self.weights])
        self.inv_su = 1.0 / self.su
        self.tmax_s = np.array([lim.torque for lim in self.limits]) / self.su
        self.inv_v = 1.0 / np.array([lim.speed for lim in self.limits])
        if self.rate:
            self.dmax = np.array([lim.torque_rate for lim in self.limits]) * self.dt
            self.dmax_s = self.dmax * self.inv_su
        self.settings = dict(
            # absolute tolerance on the scaled problem (0.1 N m of torque, 1e-3 arcsec at the
            # default weights); a relative one would let a plan far from the reference (large
            # |z|) overrun the torque limit by eps_rel |z|
            eps_abs=eps,
            eps_rel=0.0,
            max_iter=max_iter,
            warm_starting=True,
            polishing=False,
            verbose=False,
            # relaxation 1 and a frequent termination check: in steady tracking the shifted
            # warm start is within tolerance after 2-4 iterations (measured, benchmarks/mpc.py)
            alpha=1.0,
            check_termination=2,
            adaptive_rho=True,
            adaptive_rho_interval=10,
            scaling=10,
        )
        self._build()

    # ---------------------------------------------------------------- build
    def _dyn_values(self, i: int) -> tuple[NDArray, NDArray]:
        """Scaled dynamics blocks ``S^-1 A S`` and ``S^-1 B s_u`` of axis ``i``."""
        ad = self.axes[i]
        ah = ad.m.A / ad.sx[:, None] * ad.sx[None, :]
        bh = ad.m.B / ad.sx * self.su[i]
        return ah, bh

    def _terminal_values(self, i: int) -> NDArray:
        ad = self.axes[i]
        return ad.p_term * ad.sx[:, None] * ad.sx[None, :]

    def _build(self) -> None:
        N, nt, na = self.N, self.nt, self.na
        pr, pc, pv = [], [], []
        ar, ac, av = [], [], []
        q = np.zeros(self.nv)

        def add_a(r, c, v):
            ar.append(r)
            ac.append(c)
            av.append(v)
            return len(av) - 1

        def add_p(r, c, v):
            pr.append(r)
            pc.append(c)
            pv.append(v)
            return len(pv) - 1

        self._a_ids, self._p_ids, self._a_pat, self._p_pat = [], [], [], []
        for i, (ad, w) in enumerate(zip(self.axes, self.weights, strict=True)):
            n, o = ad.n, int(self.off[i])
            qx = w.state_weight(ad.m) * ad.sx[:, None] * ad.sx[None, :]
            ph = self._terminal_values(i)
            for k in range(1, N):  # xi_0 is fixed: no cost
                for a in range(n):
                    for b in range(a, n):
                        if qx[a, b] != 0.0:
                            add_p(k * nt + o + a, k * nt + o + b, 2.0 * qx[a, b])
            prow, pcol = np.triu_indices(n)
            keep = ph[prow, pcol] != 0.0
            prow, pcol = prow[keep], pcol[keep]
            self._p_pat.append((prow, pcol))
            self._p_ids.append(np.array([add_p(N * nt + o + a, N * nt + o + b, 2.0 * ph[a, b]) for a, b in zip(prow, pcol, strict=True)]))
            ru = 2.0 * w.input_weight() * self.su[i] ** 2
            for k in range(N):
                add_p(self.V_u + k * na + i, self.V_u + k * na + i, ru)
            if self.soft:
                for k in range(N):
                    add_p(self.V_s + k * na + i, self.V_s + k * na + i, 2.0 * w.slack)
                    q[self.V_s + k * na + i] = w.slack
            # dynamics
            ah, bh = self._dyn_values(i)
            arow, acol = np.nonzero(ah)
            brow = np.nonzero(bh)[0]
            self._a_pat.append((arow, acol, brow))
            ids_a, ids_b = [], []
            for a in range(n):
                add_a(o + a, o + a, 1.0)  # xi_0 = x0
            for k in range(N):
                r = self.R_dyn + k * nt + o
                for a, b in zip(arow, acol, strict=True):
                    ids_a.append(add_a(r + a, k * nt + o + b, ah[a, b]))
                for a in brow:
                    ids_b.append(add_a(r + a, self.V_u + k * na + i, bh[a]))
                for a in range(n):
                    add_a(r + a, (k + 1) * nt + o + a, -1.0)
            self._a_ids.append((np.array(ids_a), np.array(ids_b)))
            # torque
            for k in range(N):
                add_a(self.R_u + k * na + i, self.V_u + k * na + i, 1.0)
            # speed, k = 1..N
            cs = ad.m.c_speed * ad.sx * self.inv_v[i]
            for k in range(N):
                for a in np.nonzero(cs)[0]:
                    add_a(self.R_v + k * na + i, (k + 1) * nt + o + a, cs[a])
            # torque rate: first move against the applied torque, then differences
            if self.rate:
                add_a(self.R_du + i, self.V_u + i, 1.0)
                for k in range(1, N):
                    add_a(self.R_du + k * na + i, self.V_u + k * na + i, 1.0)
                    add_a(self.R_du + k * na + i, self.V_u + (k - 1) * na + i, -1.0)
            # soft angle-error bound, k = 1..N: e - s <= b, e + s >= -b, s >= 0
            if self.soft:
                ca = ad.m.c_angle * ad.sx / w.angle
                for k in range(N):
                    r1 = self.R_soft + k * na + i
                    r2 = self.R_soft + (N + k) * na + i
                    for a in np.nonzero(ca)[0]:
                        add_a(r1, (k + 1) * nt + o + a, ca[a])
                        add_a(r2, (k + 1) * nt + o + a, ca[a])
                    add_a(r1, self.V_s + k * na + i, -1.0)
                    add_a(r2, self.V_s + k * na + i, 1.0)
                    add_a(self.R_soft + (2 * N + k) * na + i, self.V_s + k * na + i, 1.0)

        self.P, p_pos = _csc_with_order(pr, pc, pv, (self.nv, self.nv))
        self.A, a_pos = _csc_with_order(ar, ac, av, (self.nr, self.nv))
        self.q = q
        self._ax_idx = [(a_pos[ia], a_pos[ib]) for ia, ib in self._a_ids]
        self._px_idx = [p_pos[ids] for ids in self._p_ids]
        self.l = np.zeros(self.nr)
        self.u = np.zeros(self.nr)
        if self.soft:
            b = np.array([lim.error_soft / w.angle for lim, w in zip(self.limits, self.weights, strict=True)])
            r = self.R_soft
            self.l[r : r + na * N] = -_INF
            self.u[r : r + na * N] = np.tile(b, N)
            self.l[r + na * N : r + 2 * na * N] = -np.tile(b, N)
            self.u[r + na * N : r + 2 * na * N] = _INF
            self.l[r + 2 * na * N : r + 3 * na * N] = 0.0
            self.u[r + 2 * na * N : r + 3 * na * N] = _INF
        self._lu0 = (self.l.copy(), self.u.copy())  # the bounds OSQP is set up with
        if self.setup_solver:
            self.setup_osqp()
        self._x_ws = np.zeros(self.nv)
        self._y_ws = np.zeros(self.nr)
        self._shift = self._shift_index()
        self._q_varies = False  # the cost is fixed in deviation form
        # views of the bound vectors, by kind
        self.l_x0 = self.l[:nt]
        self.l_dyn = self.l[nt : self.R_u].reshape(N, nt)
        self.l_u = self.l[self.R_u : self.R_v].reshape(N, na)
        self.u_u = self.u[self.R_u : self.R_v].reshape(N, na)
        self.l_v = self.l[self.R_v : self.R_du].reshape(N, na)
        self.u_v = self.u[self.R_v : self.R_du].reshape(N, na)
        if self.rate:
            self.l_du = self.l[self.R_du : self.R_soft].reshape(N, na)
            self.u_du = self.u[self.R_du : self.R_soft].reshape(N, na)

    def setup_osqp(self) -> None:
        """A new OSQP solver on the current matrices (with the bounds of the build: every
        sample writes its own)."""
        self.solver = osqp.OSQP()
        self.solver.setup(self.P, self.q, self.A, *self._lu0, **self.settings)
        # the compiled solver: the wrapper's solve() builds a results namespace per call
        # (~10 us); the hot path talks to the extension object directly
        self._ext = self.solver._solver

    def _shift_index(self) -> tuple[NDArray, NDArray]:
        """Index arrays that shift a solution by one sample (the last sample repeated)."""
        N, nt, na = self.N, self.nt, self.na
        xs = np.arange(self.nv)
        xs[: nt * N] += nt
        xs[self.V_u : self.V_u + na * (N - 1)] += na
        if self.soft:
            xs[self.V_s : self.V_s + na * (N - 1)] += na
        ys = np.arange(self.nr)
        ys[nt : nt * N] += nt
        for r0 in (self.R_u, self.R_v):
            ys[r0 : r0 + na * (N - 1)] += na
        return xs, ys

    # ---------------------------------------------------------------- updates
    def update_axis(self, i: int, ad: _AxisData) -> bool:
        """Write a new model of axis ``i`` (same structure) into ``A`` and ``P`` in place
        (OSQP ``Ax_idx`` / ``Px_idx``).

        Returns ``True`` when done in place, ``False`` (after a full rebuild) when the new
        model has a nonzero where the old one had a structural zero.
        """
        self.axes[i] = ad
        ah, bh = self._dyn_values(i)
        ph = self._terminal_values(i)
        arow, acol, brow = self._a_pat[i]
        prow, pcol = self._p_pat[i]
        za = ah.copy()
        za[arow, acol] = 0.0
        zb = bh.copy()
        zb[brow] = 0.0
        zp = np.triu(ph).copy()
        zp[prow, pcol] = 0.0
        if np.any(za) or np.any(zb) or np.any(zp):
            self._build()
            return False
        ia, ib = self._ax_idx[i]
        self.A.data[ia] = np.tile(ah[arow, acol], self.N)
        self.A.data[ib] = np.tile(bh[brow], self.N)
        ip = self._px_idx[i]
        self.P.data[ip] = 2.0 * ph[prow, pcol]
        idx = np.concatenate([ia, ib])
        if self.setup_solver:
            self.solver.update(Ax=self.A.data[idx], Ax_idx=idx, Px=self.P.data[ip], Px_idx=ip)
        return True

    def set_bounds(
        self,
        w: NDArray,
        x0s: NDArray,
        d: NDArray,
        u_prev: NDArray | None,
    ) -> NDArray:
        """Write the bounds for one sample; returns the feedforward torques ``(N, n_axes)``.

        Parameters
        ----------
        w
            ``(N+1, 3 n_axes)`` reference ``[angle, rate, accel]`` per axis over the horizon.
        x0s
            ``(n_total,)`` state estimate divided by the state scales (absolute).
        d
            ``(n_axes,)`` disturbance torques (N m), held over the horizon, or ``(N+1,
            n_axes)``, one per sample (an estimate plus a modelled change, e.g. friction at
            a velocity reversal ahead).
        u_prev
            ``(n_axes,)`` torques applied over the last sample (N m), for the rate limit.
        """
        N = self.N
        e0, e1, ed0, ed1, mx0, mxd, mu, mud = self._maps
        dk = np.broadcast_to(d, (N + 1, self.na))
        dyn = self.l_dyn
        np.matmul(w[:N], e0, out=dyn)
        dyn += w[1:] @ e1
        dyn += dk[:N] @ ed0
        dyn += dk[1:] @ ed1
        np.subtract(x0s, w[0] @ mx0 + dk[0] @ mxd, out=self.l_x0)
        self.u[: self.R_u] = self.l[: self.R_u]
        uff = w[:N] @ mu
        uff += dk[:N] * mud
        hi = self.u_u
        np.multiply(uff, -self.inv_su, out=hi)
        np.subtract(hi, self.tmax_s, out=self.l_u)
        hi += self.tmax_s
        lv = self.l_v
        np.multiply(w[1:, 1::3], -self.inv_v, out=lv)
        np.add(lv, 1.0, out=self.u_v)
        lv -= 1.0
        if self.rate:
            ld, ud = self.l_du, self.u_du
            if u_prev is None:
                ld[0] = -_INF
                ud[0] = _INF
            else:
                np.multiply(u_prev - uff[0], self.inv_su, out=ud[0])
                np.subtract(ud[0], self.dmax_s, out=ld[0])
                ud[0] += self.dmax_s
            dff = np.diff(uff, axis=0) * self.inv_su
            np.subtract(-self.dmax_s, dff, out=ld[1:])
            np.subtract(self.dmax_s, dff, out=ud[1:])
        return uff

    def set_maps(self) -> None:
        """Assemble the per-axis bound maps (after a change of model)."""
        nt, na = self.nt, self.na
        e0 = np.zeros((3 * na, nt))
        e1 = np.zeros((3 * na, nt))
        ed0 = np.zeros((na, nt))
        ed1 = np.zeros((na, nt))
        mx0 = np.zeros((3 * na, nt))
        mxd = np.zeros((na, nt))
        mu = np.zeros((3 * na, na))
        mud = np.zeros(na)
        for i, ad in enumerate(self.axes):
            o1, o2 = int(self.off[i]), int(self.off[i + 1])
            e0[3 * i : 3 * i + 3, o1:o2] = ad.e0
            e1[3 * i : 3 * i + 3, o1:o2] = ad.e1
            ed0[i, o1:o2] = ad.ed0
            ed1[i, o1:o2] = ad.ed1
            mx0[3 * i : 3 * i + 3, o1:o2] = ad.mx0
            mxd[i, o1:o2] = ad.mxd
            mu[3 * i : 3 * i + 3, i] = ad.mu
            mud[i] = ad.mud
        self._maps = (e0, e1, ed0, ed1, mx0, mxd, mu, mud)
        self.inv_sx = np.concatenate([1.0 / ad.sx for ad in self.axes])
        self.sx = np.concatenate([ad.sx for ad in self.axes])

    def torques(self, z: NDArray) -> NDArray:
        """Planned torque deviations ``u~`` ``(N, n_axes)`` (N m) of a solution ``z``."""
        return z[self.V_u : self.V_s].reshape(self.N, self.na) * self.su

    def states(self, z: NDArray) -> NDArray:
        """Planned state deviations ``(N+1, n_total)`` (SI) of a solution ``z``."""
        return z[: self.V_u].reshape(self.N + 1, self.nt) * self.sx


def _csc_with_order(rows, cols, vals, shape) -> tuple[sp.csc_matrix, NDArray]:
    """A csc matrix of the coo entries (no duplicates) and, for each coo entry, its position
    in ``data``."""
    rows = np.asarray(rows, np.int64)
    cols = np.asarray(cols, np.int64)
    vals = np.asarray(vals, float)
    ids = np.arange(1, len(vals) + 1, dtype=float)
    marker = sp.csc_matrix((ids, (rows, cols)), shape=shape)
    marker.sort_indices()
    if marker.nnz != len(vals):
        raise RuntimeError("mpc: duplicate entries in the QP matrix")  # programming error
    order = marker.data.astype(np.int64) - 1  # csc position -> coo id
    pos = np.empty_like(order)
    pos[order] = np.arange(len(order))
    mat = sp.csc_matrix((vals[order], marker.indices.copy(), marker.indptr.copy()), shape=shape)
    return mat, pos


class _CondensedAxis:
    """One axis' QP of :class:`MpcQP` with its states eliminated, and the affine map from the
    sample's parameters to its ``q``, bounds and feedforward.

    The sparse QP ``min z'Pz/2 + q'z, l <= Az <= u`` of one axis has equality rows (initial
    state and dynamics) ``E_x xi + E_v v = e`` with ``E_x`` block lower triangular and unit
    diagonal, so ``xi = S v + T e`` (``S = -E_x^-1 E_v``, ``T = E_x^-1``, by forward
    substitution: exact zeros stay zeros). Substituting ``z = Z v + Y e`` gives the same
    problem in the moves (and slacks) ``v`` alone: ``P_c = Z'PZ``, ``q_c = Z'q + Z'PY e``,
    ``A_c = A_in Z``, bounds ``l_in - A_in Y e``, ``u_in - A_in Y e``.

    The sparse bounds are affine in the sample's parameters ``p = [w (N+1 rows of angle,
    rate, accel), x0 / s_x, d (N+1), u_prev]`` (:meth:`MpcQP.set_bounds` is sums and scalings), so
    the map is read off :meth:`MpcQP.set_bounds` itself, column by column, and composed with
    the condensing: one ``(R, len(p) + 1)`` matrix ``G`` (last column: the constant) gives
    ``[q_c; b; u_ff]`` with ``b`` the finite side of each bound row (the other side is ``b``
    plus a constant width, or infinite).
    """

    def __init__(self, ad: _AxisData, w: Weights, lim: AxisLimits, N: int) -> None:
        sq = MpcQP([ad], [w], [lim], N, setup_solver=False)
        sq.set_maps()
        self.n = n = ad.n
        nx, req = sq.V_u, sq.R_u
        self.nv = sq.nv - nx
        self.nin = sq.nr - req
        a = sq.A.toarray()
        pf = sq.P.toarray()
        pf = pf + np.triu(pf, 1).T
        sol = scipy.linalg.solve_triangular(a[:req, :nx], np.hstack([-a[:req, nx:], np.eye(req)]), lower=True)
        S, T = sol[:, : self.nv], sol[:, self.nv :]
        pxx, pxv, pvv = pf[:nx, :nx], pf[:nx, nx:], pf[nx:, nx:]
        spx = S.T @ pxx
        self.P = spx @ S + S.T @ pxv + pxv.T @ S + pvv
        self.P = 0.5 * (self.P + self.P.T)
        ain = a[req:]
        self.A = ain[:, :nx] @ S + ain[:, nx:]
        mq = (spx + pxv.T) @ T  # Z'PY
        mb = ain[:, :nx] @ T  # A_in Y
        q0 = S.T @ sq.q[:nx] + sq.q[nx:]
        # the sparse bounds as an affine map of p, read off set_bounds
        nw = 3 * (N + 1)
        self.n_p = np_ = nw + n + N + 2

        def bounds(p: NDArray) -> NDArray:
            uff = sq.set_bounds(p[:nw].reshape(N + 1, 3), p[nw : nw + n], p[nw + n : nw + n + N + 1, None], p[-1:])
            return np.concatenate([sq.l, sq.u, uff[:, 0]])

        f0 = bounds(np.zeros(np_))
        cols = np.empty((len(f0), np_))
        for j in range(np_):
            e = np.zeros(np_)
            e[j] = 1.0
            cols[:, j] = bounds(e) - f0
        nr = sq.nr
        ge, he = cols[:req], f0[:req]  # equality rows (l = u)
        gl, hl = cols[req:nr], f0[req:nr]
        gu, hu = cols[nr + req : 2 * nr], f0[nr + req : 2 * nr]
        inf_l, inf_u = hl <= -_INF, hu >= _INF
        if np.any(gl[inf_l]) or np.any(gu[inf_u]):
            raise RuntimeError("mpc: an infinite bound depends on the sample")  # programming error
        gl = gl - mb @ ge
        hl = np.where(inf_l, -_INF, hl - mb @ he)
        gu = gu - mb @ ge
        hu = np.where(inf_u, _INF, hu - mb @ he)
        # one side per row: b = l (+ width = u) where l is finite, else b = u
        use_u = inf_l
        gb = np.where(use_u[:, None], gu, gl)
        hb = np.where(use_u, hu, hl)
        both = ~inf_l & ~inf_u
        width = hu - hl
        if both.any() and np.abs((gu - gl)[both]).max() > 1e-9 * max(1.0, np.abs(gl[both]).max()):
            raise RuntimeError("mpc: a bound row's width depends on the sample")  # programming error
        self.lo_off = np.where(use_u, -_INF, 0.0)
        self.hi_off = np.where(use_u, 0.0, np.where(inf_u, _INF, width))
        gq = mq @ ge
        hq = q0 + mq @ he
        self.G = np.vstack(
            [np.hstack([gq, hq[:, None]]), np.hstack([gb, hb[:, None]]), np.hstack([cols[2 * nr :], f0[2 * nr :, None]])]
        )
        self.rate_row = 2 * N if sq.rate else None  # the first torque-rate row (needs u_prev)


class CondensedQP(_WarmSolve):
    """The MPC's QP of all axes in condensed form: the moves (and slacks) are the only
    variables, the states eliminated per axis (:class:`_CondensedAxis`). The same problem as
    :class:`MpcQP` (a test compares the solutions), smaller (``N`` instead of ``(n+1) N + n``
    variables per axis) and a few times faster to solve for the horizons used here; one
    matrix-vector product per sample gives ``q``, ``l``, ``u`` and the feedforward.

    Same interface as :class:`MpcQP` (``update_axis``, ``set_maps``, ``set_bounds``,
    ``solve``, ``torques``, ``matrices``). Layout: axis-major, each axis ``[moves (N),
    slacks (N, if soft)]`` and rows ``[torque, speed, torque rate, soft]`` blocks of ``N``.
    A new ``J_az(el)`` rewrites the azimuth's blocks of ``P`` and ``A`` in place
    (``Px_idx``, ``Ax_idx``); the condensed data of every model is cached.
    """

    def __init__(
        self,
        axes: Sequence[_AxisData],
        weights: Sequence[Weights],
        limits: Sequence[AxisLimits],
        N: int,
        *,
        eps: float = 1e-3,
        max_iter: int = 200,
    ) -> None:
        probe = MpcQP(axes, weights, limits, N, eps=eps, max_iter=max_iter, setup_solver=False)  # checks
        self.N, self.na, self.rate, self.soft = N, probe.na, probe.rate, probe.soft
        self.settings = probe.settings
        self.su, self.off, self.nt = probe.su, probe.off, probe.nt
        self.axes = list(axes)
        self.weights = list(weights)
        self.limits = list(limits)
        self._cond: dict[_AxisData, _CondensedAxis] = {}
        self._maps_cache: dict[tuple[int, ...], tuple] = {}
        self._vals: dict[tuple[int, _AxisData], tuple[NDArray, NDArray]] = {}
        self._build()

    def condensed(self, i: int, ad: _AxisData) -> _CondensedAxis:
        """The condensed data of axis ``i`` with model ``ad`` (cached)."""
        c = self._cond.get(ad)
        if c is None:
            with one_blas_thread():
                c = self._cond[ad] = _CondensedAxis(ad, self.weights[i], self.limits[i], self.N)
        return c

    def _build(self) -> None:
        N, na = self.N, self.na
        self._vals = {}  # the values of each model in this pattern
        cs = [self.condensed(i, ad) for i, ad in enumerate(self.axes)]
        nv, nin = cs[0].nv, cs[0].nin
        self.nv, self.nin = nv, nin
        pr, pc, pv, ar, ac, av = [], [], [], [], [], []
        self._p_pat, self._a_pat, p_cnt, a_cnt = [], [], [0], [0]
        for i, c in enumerate(cs):
            r, col = np.nonzero(np.triu(c.P))
            self._p_pat.append((r, col))
            pr.append(r + i * nv)
            pc.append(col + i * nv)
            pv.append(c.P[r, col])
            p_cnt.append(p_cnt[-1] + len(r))
            r, col = np.nonzero(c.A)
            self._a_pat.append((r, col))
            ar.append(r + i * nin)
            ac.append(col + i * nv)
            av.append(c.A[r, col])
            a_cnt.append(a_cnt[-1] + len(r))
        cat = np.concatenate
        self.P, p_pos = _csc_with_order(cat(pr), cat(pc), cat(pv), (na * nv, na * nv))
        self.A, a_pos = _csc_with_order(cat(ar), cat(ac), cat(av), (na * nin, na * nv))
        self._px_idx = [p_pos[p_cnt[i] : p_cnt[i + 1]] for i in range(na)]
        self._ax_idx = [a_pos[a_cnt[i] : a_cnt[i + 1]] for i in range(na)]
        self.q = np.zeros(na * nv)
        self.l = np.zeros(na * nin)
        self.u = np.zeros(na * nin)
        self.set_maps()
        self.setup_osqp()
        self._x_ws = np.zeros(na * nv)
        self._y_ws = np.zeros(na * nin)
        # warm start: every variable and row block is N long, k-major: shift by one sample
        k, r = np.arange(na * nv), np.arange(na * nin)
        self._shift = (k + (k % N < N - 1), r + (r % N < N - 1))
        self._q_varies = True

    def setup_osqp(self) -> None:
        """A new OSQP solver on the current matrices (placeholder ``q`` and bounds: every
        sample writes its own)."""
        m = self.na * self.nin
        self.solver = osqp.OSQP()
        self.solver.setup(self.P, np.zeros(self.na * self.nv), self.A, np.full(m, -1.0), np.full(m, 1.0), **self.settings)
        self._ext = self.solver._solver

    def _assemble(self, cs: Sequence[_CondensedAxis]) -> tuple:
        """The per-sample maps of one set of axis models (see :meth:`set_bounds`)."""
        N, na, nt = self.N, self.na, self.nt
        npm = max(c.n_p for c in cs) + 1
        G = np.zeros((na, cs[0].G.shape[0], npm))
        gidx = np.zeros((na, npm), np.int64)
        nw = 3 * (N + 1)
        o_x, o_d = 3 * na * (N + 1), 3 * na * (N + 1) + nt  # where x0s and d start in v
        o_u = o_d + (N + 1) * na
        pad = o_u + na  # index of a zero; pad + 1: of the one
        k, j = np.divmod(np.arange(nw), 3)
        for i, c in enumerate(cs):
            n = c.n
            G[i, :, : c.n_p] = c.G[:, :-1]
            G[i, :, -1] = c.G[:, -1]
            g = np.full(npm, pad)
            g[:nw] = k * 3 * na + 3 * i + j
            g[nw : nw + n] = o_x + self.off[i] + np.arange(n)
            g[nw + n : nw + n + N + 1] = o_d + np.arange(N + 1) * na + i
            g[nw + n + N + 1] = o_u + i
            g[-1] = pad + 1
            gidx[i] = g
        lo = np.concatenate([c.lo_off for c in cs])
        hi = np.concatenate([c.hi_off for c in cs])
        rate_rows = None if cs[0].rate_row is None else np.array([i * self.nin + cs[0].rate_row for i in range(na)])
        inv_sx = np.concatenate([1.0 / ad.sx for ad in self.axes])
        sx = np.concatenate([ad.sx for ad in self.axes])
        return G, gidx, lo, hi, rate_rows, inv_sx, sx

    def set_maps(self) -> None:
        """Select the per-sample maps of the current axis models (assembled once per set of
        models: an elevation seen again costs a dictionary look-up)."""
        key = tuple(id(ad) for ad in self.axes)
        m = self._maps_cache.get(key)
        if m is None:
            m = self._maps_cache[key] = self._assemble([self.condensed(i, ad) for i, ad in enumerate(self.axes)])
        self._G, self._gidx, self._lo, self._hi, self._rate_rows, self.inv_sx, self.sx = m
        self._r = (self.nv, self.nv + self.nin)
        N, na = self.N, self.na
        v = np.zeros(3 * na * (N + 1) + self.nt + (N + 1) * na + na + 2)
        v[-1] = 1.0  # [w, x0s, d, u_prev, 0, 1]: see _assemble
        o = np.cumsum([0, 3 * na * (N + 1), self.nt, (N + 1) * na, na])
        self._v = (v, (v[: o[1]].reshape(N + 1, 3 * na), v[o[1] : o[2]], v[o[2] : o[3]].reshape(N + 1, na), v[o[3] : o[4]]))

    def update_axis(self, i: int, ad: _AxisData) -> bool:
        """Write axis ``i``'s condensed blocks for a new model into ``P`` and ``A`` in place
        (``Px_idx`` / ``Ax_idx``); ``False`` (after a rebuild) if the new blocks have a
        nonzero outside the old pattern. The values to write are gathered once per model."""
        self.axes[i] = ad
        vals = self._vals.get((i, ad))
        if vals is None:
            c = self.condensed(i, ad)
            pr, pcol = self._p_pat[i]
            ar, acol = self._a_pat[i]
            zp = np.triu(c.P)
            zp[pr, pcol] = 0.0
            za = c.A.copy()
            za[ar, acol] = 0.0
            if np.any(zp) or np.any(za):
                self._build()
                return False
            vals = self._vals[(i, ad)] = (np.ascontiguousarray(c.P[pr, pcol]), np.ascontiguousarray(c.A[ar, acol]))
        ip, ia = self._px_idx[i], self._ax_idx[i]
        self.P.data[ip] = vals[0]
        self.A.data[ia] = vals[1]
        self._ext.update_data_mat(P_x=vals[0], P_i=ip, A_x=vals[1], A_i=ia)  # refactors the KKT system
        return True

    def set_bounds(self, w: NDArray, x0s: NDArray, d: NDArray, u_prev: NDArray | None) -> NDArray:
        """Write ``q``, ``l``, ``u`` for one sample (arguments as :meth:`MpcQP.set_bounds`);
        returns the feedforward torques ``(N, n_axes)``."""
        v, (vw, vx, vd, vu) = self._v
        vw[:] = w
        vx[:] = x0s
        vd[:] = d  # (n_axes,) broadcast over the horizon, or (N+1, n_axes)
        vu[:] = 0.0 if u_prev is None else u_prev
        out = np.matmul(self._G, v[self._gidx][:, :, None])[:, :, 0]
        a, b = self._r
        self.q = out[:, :a].ravel()
        base = out[:, a:b].ravel()
        self.l = base + self._lo
        self.u = base + self._hi
        if u_prev is None and self._rate_rows is not None:
            self.l[self._rate_rows] = -_INF
            self.u[self._rate_rows] = _INF
        return out[:, b:].T

    def torques(self, z: NDArray) -> NDArray:
        """Planned torque deviations ``u~`` ``(N, n_axes)`` (N m) of a solution ``z``."""
        return z.reshape(self.na, self.nv)[:, : self.N].T * self.su


# --------------------------------------------------------------------------------------
# the controller
# --------------------------------------------------------------------------------------
@dataclass
class MpcStats:
    """What happened over a run.

    Attributes
    ----------
    solves
        QP solves.
    failures
        Solves whose result was not applied (infeasible, or stopped early and not primal
        feasible).
    early
        Solves stopped early (iteration limit, inaccurate) but primal feasible, applied.
    shifted
        Samples that applied the previous plan, shifted.
    fallback
        Samples run by the fallback controller.
    updates
        In-place model updates (``J_az(el)`` changed).
    rebuilds
        Full rebuilds of the QP (expected 0).
    iters, solve_s, solve_cpu_s
        Iterations, wall time and process CPU time (s) of every solve, including the
        Python-side update (on a shared machine the CPU time leaves out the waits).
    statuses
        Count of every non-``solved`` status.
    """

    solves: int = 0
    failures: int = 0
    early: int = 0
    shifted: int = 0
    fallback: int = 0
    updates: int = 0
    rebuilds: int = 0
    iters: list[int] = field(default_factory=list)
    solve_s: list[float] = field(default_factory=list)
    solve_cpu_s: list[float] = field(default_factory=list)
    statuses: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready summary (times in microseconds)."""
        it = np.asarray(self.iters) if self.iters else np.zeros(1)
        ts = np.asarray(self.solve_s) * 1e6 if self.solve_s else np.zeros(1)
        return {
            "solves": self.solves,
            "failures": self.failures,
            "early": self.early,
            "shifted": self.shifted,
            "fallback": self.fallback,
            "updates": self.updates,
            "rebuilds": self.rebuilds,
            "iters_median": float(np.median(it)),
            "median_us": float(np.median(ts)),
            "p99_us": float(np.percentile(ts, 99)),
            "cpu_median_us": float(np.median(self.solve_cpu_s) * 1e6) if self.solve_cpu_s else 0.0,
            "cpu_p99_us": float(np.percentile(self.solve_cpu_s, 99) * 1e6) if self.solve_cpu_s else 0.0,
            "statuses": dict(self.statuses),
        }


class Observer:
    """Steady-state Kalman observer of all axes, each augmented with a random-walk input
    disturbance; state ``[x_0; x_1; ...; d_0; d_1; ...]``, measurement the encoder angles.

    A *known* disturbance (a modelled torque such as the friction model at the reference
    rate) can be given as an input: the random-walk state then estimates only the rest.

    Parameters
    ----------
    axes
        One :class:`_AxisData` per axis (model and gain).
    """

    def __init__(self, axes: Sequence[_AxisData]) -> None:
        self.set_axes(axes)
        self.reset()

    def set_axes(self, axes: Sequence[_AxisData]) -> None:
        """New models (same sizes), e.g. a new ``J_az(el)``; the estimate is kept. The
        assembled matrices are cached per set of models (an elevation seen again costs a
        dictionary look-up)."""
        self.axes = list(axes)
        key = tuple(id(ad) for ad in self.axes)
        cache = self.__dict__.setdefault("_cache", {})
        if key in cache:
            self.m, self.nt = cache[key]
            return
        na = len(self.axes)
        nz = sum(ad.n + 1 for ad in self.axes)
        aa = scipy.linalg.block_diag(*[ad.aa for ad in self.axes])
        ba, bk = np.zeros((nz, na)), np.zeros((nz, na))
        ca, lg = np.zeros((na, nz)), np.zeros((nz, na))
        ix, idd = [], []
        o = 0
        for i, ad in enumerate(self.axes):
            ba[o : o + ad.n + 1, i] = ad.ba
            bk[o : o + ad.n, i] = ad.m.Bd
            ca[i, o : o + ad.n + 1] = ad.ca
            lg[o : o + ad.n + 1, i] = ad.lg
            ix.extend(range(o, o + ad.n))
            idd.append(o + ad.n)
            o += ad.n + 1
        perm = np.array(ix + idd)  # per-axis [x_i; d_i] -> [x_0; x_1; d_0; d_1]
        aa, ba, bk, ca, lg = aa[perm][:, perm], ba[perm], bk[perm], ca[:, perm], lg[perm]
        # predict and correct in one product: z+ = (I - L C)(A z + B u + B_d f) + L y
        ilc = np.eye(nz) - lg @ ca
        self.m = np.hstack([ilc @ aa, ilc @ ba, ilc @ bk, lg])
        self.nt = len(ix)
        cache[key] = (self.m, self.nt)

    def reset(self) -> None:
        """Forget the estimate (the next update starts on the reference)."""
        self.z: NDArray | None = None

    def update(self, y: NDArray, u_prev: NDArray, w0: NDArray, known: NDArray | None = None) -> tuple[NDArray, NDArray]:
        """One sample: predict with the torques ``u_prev`` applied since the last one and the
        known disturbance torques ``known`` over it (N m; ``None``: none), correct with the
        encoder angles ``y`` (rad). The first call starts on the reference state of ``w0``
        (one row of :meth:`Preview.window`) at the measured angles.

        Returns the state estimate (axes stacked, SI) and the estimates of the unknown
        disturbance torques (N m).
        """
        z = self.z
        na = len(self.axes)
        if z is None:
            z = np.zeros(self.nt + na)
            o = 0
            for i, ad in enumerate(self.axes):
                x = ad.tm[: ad.n, :3] @ w0[3 * i : 3 * i + 3]
                c = ad.m.c_angle
                x += c * (y[i] - c @ x) / (c @ c)
                z[o : o + ad.n] = x
                o += ad.n
        else:
            z = self.m @ np.concatenate((z, u_prev, np.zeros(na) if known is None else known, y))
        self.z = z
        return z[: self.nt], z[self.nt :]


ModelFn = Callable[[int, float], AxisModel]


class _ModelCache:
    """What the linear and the nonlinear MPC share: the axis models by elevation bucket
    (``el_step`` wide; the azimuth's moves with J_az(el), the elevation's does not: bucket 0)
    and what to apply after a solve (the plan, the shifted plan, the fallback). The host sets
    ``model_fn``, ``el_step``, ``weights``, ``sigma_d``, ``sigma_y``, ``delay``, ``N``,
    ``stats``, ``fallback``, ``_plan``, ``_plan_age``, ``_in_fallback`` and an empty ``_cache``,
    and says where each axis' states lie (``_fallback_axes``)."""

    def _key(self, el: float) -> int:
        return int(round(el / self.el_step))

    def _axis(self, i: int, key: int) -> _AxisData:
        """Model and precomputed matrices of axis ``i`` at elevation bucket ``key``."""
        ck = (i, key if i == 0 else 0)
        hit = self._cache.get(ck)
        if hit is None:
            with one_blas_thread():
                m = self.model_fn(i, key * self.el_step)
                if abs(m.dt - self.dt_mpc) > 1e-9 * self.dt_mpc:
                    raise DesignError(f"mpc: the axis-{i} model is discrete at {m.dt:g} s: expected the MPC period {self.dt_mpc:g} s")
                hit = _AxisData(m, self.weights[i], self.sigma_d[i], self.sigma_y[i], self.delay)
            self._cache[ck] = hit
        return hit

    def _fallback_axes(self) -> list[tuple[_AxisData, slice]]:
        """Each axis' model and the slice of its states in the observer's state vector."""
        raise NotImplementedError

    def _take_preview(self, preview: Preview | None, who: str) -> None:
        """Keep the reference ahead (``None``: extrapolate), check that its spacing divides
        the MPC period, and derive now, not in the loop, the azimuth models of the
        elevations it will visit. The host has set ``N``, ``dt_mpc`` and what
        :meth:`_axis` needs."""
        self.preview = preview
        self._stride = 0
        self._tau = self.dt_mpc * np.arange(self.N + 1)
        self._now = np.zeros(6)
        if preview is None:
            return
        self._stride = int(round(self.dt_mpc / preview.dt))
        if self._stride < 1 or abs(self._stride * preview.dt - self.dt_mpc) > 1e-9 * self.dt_mpc:
            raise DesignError(f"{who}: the preview spacing {preview.dt:g} s must divide the MPC period {self.dt_mpc:g} s")
        el = preview.angle[1]
        for key in range(self._key(float(el.min())) - 2, self._key(float(el.max())) + 3):
            self._axis(0, key)

    def window(self, m: Measurement) -> NDArray:
        """The reference over the horizon at the measurement's time.

        With a preview, its shape ahead is anchored on the measured reference of this
        sample (``w + (ref_now - w[0])``): the measurement is what the drive must follow
        now, the preview says how it moves on. Without one, the measured reference is
        extrapolated at constant acceleration (over a 40 ms horizon of a 0.05-0.2 Hz sea the
        neglected jerk term is below 0.1 arcsec).
        """
        if self.preview is None:
            return extrapolate(m.ref_angle, m.ref_rate, m.ref_accel, self._tau)
        w = self.preview.window(m.t, self.N + 1, self._stride)
        now = self._now  # [angle, rate, accel] per axis
        now[0::3] = m.ref_angle
        now[1::3] = m.ref_rate
        now[2::3] = m.ref_accel
        return w + (now - w[0])

    def _between_solves(self, m: Measurement) -> NDArray | None:
        """A drive sample between MPC samples: the held torque (or, while the fallback runs,
        its torque at the drive rate); ``None`` at an MPC sample. Counts the sample in ``_k``."""
        k = self._k
        self._k += 1
        if k % self.decim == 0:
            return None
        if self._in_fallback and self.fallback is not None:
            self.stats.fallback += 1
            np.minimum(np.maximum(np.asarray(self.fallback.step(m), float), -self._tlim), self._tlim, out=self._u)
        return self._u.copy()

    def hold_periods(self) -> int:
        """Drive periods over which the torque of the last :meth:`step` holds: to the next
        MPC sample (``decim`` drive periods apart), or 1 while the fallback controller runs
        (it may change the torque every period). The host counts steps in ``_k``."""
        if self._in_fallback and self.fallback is not None:
            return 1
        return self.decim - (self._k - 1) % self.decim

    def _next_move(self, ok: bool, status: str, plan: NDArray, m: Measurement, xs: NDArray, ds: NDArray) -> NDArray:
        """The move to apply after a solve: the new plan's first move; after a failed solve
        the shifted previous plan while it lasts (``N`` samples), then the fallback; counted
        in ``stats``."""
        st = self.stats
        if ok:
            self._plan = plan
            self._plan_age = 0
            self._in_fallback = False
            return plan[:, 0]
        st.statuses[status] = st.statuses.get(status, 0) + 1
        st.failures += 1
        self._plan_age += 1
        if self._plan is not None and self._plan_age < self.N:
            st.shifted += 1
            return self._plan[:, self._plan_age]
        st.fallback += 1
        return self._fallback(m, xs, ds)

    def _fallback(self, m: Measurement, xs: NDArray, ds: NDArray) -> NDArray:
        """Torque when the plan is spent: the fallback controller, else the saturated LQ law
        about the exact-tracking state of the measured reference."""
        if self.fallback is not None:
            if not self._in_fallback:
                self.fallback.reset()
                self._in_fallback = True
            return np.asarray(self.fallback.step(m), float)
        u = np.empty(2)
        for i, (ad, sl) in enumerate(self._fallback_axes()):
            xu = ad.tm @ np.array([m.ref_angle[i], m.ref_rate[i], m.ref_accel[i], ds[i]])
            u[i] = xu[ad.n] - ad.k @ (xs[sl] - xu[: ad.n])
        return u


class LinearMPC(_ModelCache, Controller):
    """Two-axis linear MPC (OSQP) with a disturbance observer, behind the controller interface.

    Parameters
    ----------
    model_fn
        ``model_fn(axis_index, el) -> AxisModel`` at the MPC rate (axis 0 azimuth, 1
        elevation; ``el`` in rad, used by the azimuth for ``J_az(el)``).
    weights, limits
        Per axis.
    N
        Horizon (MPC samples).
    dt_mpc
        MPC sample period (s), a whole multiple of ``dt``.
    dt
        Drive sample period (s): :meth:`step` is called at this rate and holds the torque
        between MPC samples.
    preview
        The reference ahead (:class:`Preview`); ``None``: extrapolate the measured reference
        at constant acceleration.
    sigma_d, sigma_y
        Observer tuning per axis: disturbance random-walk step per MPC sample (N m) and
        angle noise (rad).
    el_step
        Elevation quantum (rad) at which the azimuth model is re-evaluated.
    el0
        Elevation (rad) of the initial azimuth model.
    fallback
        Controller run after ``N`` failed samples in a row (reset when it takes over);
        ``None``: the saturated LQ law.
    eps, max_iter
        OSQP settings.
    timing
        Record the time of every solve (``stats.solve_s``).
    delay
        Measurement delay (s) of the encoder angles; the reference in the measurement is
        taken as current (as the simulator gives it).
    form
        ``"condensed"`` (:class:`CondensedQP`, the moves only) or ``"sparse"``
        (:class:`MpcQP`, states and moves): the same QP, solved in either form.
    disturbance_model
        ``f(angles, rates) -> torques``, each ``(N+1, n_axes)``: a modelled disturbance
        torque (N m) along the reference over the horizon (e.g. minus the friction model, so
        that a velocity reversal ahead is planned for). It is a known input of the observer,
        whose random walk then estimates only the rest. ``None``: none.
    """

    name = "mpc"

    def __init__(
        self,
        model_fn: ModelFn,
        weights: Sequence[Weights],
        limits: Sequence[AxisLimits],
        N: int,
        dt_mpc: float,
        dt: float,
        *,
        preview: Preview | None = None,
        sigma_d: Sequence[float] = (1.0, 1.0),
        sigma_y: Sequence[float] = (1e-7, 1e-7),
        el_step: float = math.radians(0.5),
        el0: float = 0.0,
        fallback: Controller | None = None,
        eps: float = 1e-3,
        max_iter: int = 200,
        timing: bool = True,
        delay: float = 0.0,
        form: str = "condensed",
        disturbance_model: Callable[[NDArray, NDArray], NDArray] | None = None,
    ) -> None:
        if form not in ("condensed", "sparse"):
            raise DesignError(f"mpc: qp_form = {form!r}: expected 'condensed' or 'sparse'")
        self.form = form
        self.disturbance_model = disturbance_model
        self.delay = delay
        ratio = dt_mpc / dt
        self.decim = int(round(ratio))
        if self.decim < 1 or abs(ratio - self.decim) > 1e-6 * ratio:
            raise DesignError(f"mpc: MPC period {dt_mpc:g} s is not a whole multiple of the drive period {dt:g} s")
        self.dt = dt
        self.dt_mpc = dt_mpc
        self.N = N
        self.model_fn = model_fn
        self.weights = list(weights)
        self.limits = list(limits)
        self.sigma_d = list(sigma_d)
        self.sigma_y = list(sigma_y)
        self.el_step = el_step
        self.fallback = fallback
        self.timing = timing
        self._cache: dict[tuple[int, int], _AxisData] = {}
        self._take_preview(preview, "mpc")
        self._el_key0 = self._key(el0)
        axes = [self._axis(0, self._el_key0), self._axis(1, 0)]
        qp_cls = CondensedQP if form == "condensed" else MpcQP
        self.qp = qp_cls(axes, self.weights, self.limits, N, eps=eps, max_iter=max_iter)
        self.stats = MpcStats()
        for key in sorted({k for (i, k) in self._cache if i == 0}):  # assemble each model's QP data once
            self._set_axis0(key)
        self._tlim = np.array([lim.torque for lim in self.limits])
        self._dlim = np.array([lim.torque_rate * dt_mpc for lim in self.limits]) if self.qp.rate else None
        self.reset()

    # ------------------------------------------------------------ model cache: _ModelCache

    def _set_axis0(self, key: int) -> None:
        ad = self._axis(0, key)
        self._el_key = key
        if ad is self.qp.axes[0]:
            return
        if self.qp.update_axis(0, ad):
            self.stats.updates += 1
        else:
            self.stats.rebuilds += 1
        self._observer_matrices()

    def _observer_matrices(self) -> None:
        self.qp.set_maps()
        if getattr(self, "observer", None) is None:
            self.observer = Observer(self.qp.axes)
        else:
            self.observer.set_axes(self.qp.axes)

    def reset(self) -> None:
        self._k = 0
        self.stats = MpcStats()
        self._el_key = self._el_key0
        if self.qp.axes[0] is not self._axis(0, self._el_key0):
            self.qp.update_axis(0, self._axis(0, self._el_key0))
        self._observer_matrices()
        self.observer.reset()
        self._u = np.zeros(2)  # torque applied over the current MPC sample
        self._dk0: NDArray | None = None  # modelled disturbance over the current MPC sample
        self._plan: NDArray | None = None  # (N, 2) absolute torques of the last good plan
        self._plan_age = 0
        self._in_fallback = False
        self.last: Plan | None = None
        self.qp._x_ws[:] = 0.0
        self.qp._y_ws[:] = 0.0
        # OSQP adapts rho (and refactors) during a run: a new solver for every run, so that a
        # run after reset() is bit for bit the run of a new controller
        self.qp.setup_osqp()

    # ------------------------------------------------------------ one solve
    def plan(self, w: NDArray, xhat: NDArray, dhat: NDArray, u_prev: NDArray | None = None) -> Plan:
        """Solve for the state estimate ``xhat`` (``(n_total,)``, SI, absolute, axes
        stacked) and disturbance torques ``dhat`` (N m; ``(n_axes,)`` held over the horizon
        or ``(N+1, n_axes)``) with the reference window ``w`` (layout of
        :meth:`Preview.window`, ``N+1`` rows). Returns the :class:`Plan`."""
        qp = self.qp
        uff = qp.set_bounds(w, xhat * qp.inv_sx, dhat, u_prev)
        z, status, iters = qp.solve()
        u = uff + qp.torques(z)
        return Plan(u=u.T, z=z, status=status, iters=iters, ok=qp.usable)

    # ------------------------------------------------------------ controller interface
    def step(self, m: Measurement) -> NDArray[np.float64]:
        held = self._between_solves(m)
        if held is not None:
            return held
        if self.timing:
            t0, c0 = _now(), _cpu()
        key = self._key(float(m.angle[1]))
        if key != self._el_key:
            self._set_axis0(key)
        w = self.window(m)
        xs, ds = self.observer.update(m.angle, self._u, w[0], self._dk0)
        if self.disturbance_model is not None:
            dk = self.disturbance_model(w[:, 0::3], w[:, 1::3])
            self._dk0 = dk[0]
            ds = ds + dk  # (N+1, n_axes): the estimate plus the model along the horizon
        p = self.plan(w, xs, ds, self._u)
        self.last = p
        st = self.stats
        st.solves += 1
        st.iters.append(p.iters)
        if p.ok and p.status not in _SOLVED:
            st.early += 1
        u = self._next_move(p.ok, p.status, p.u, m, xs, ds if ds.ndim == 1 else ds[0])
        if self._dlim is not None:  # the hardware limits hold on every path (shifted, fallback)
            u = np.minimum(np.maximum(u, self._u - self._dlim), self._u + self._dlim)
        np.minimum(np.maximum(u, -self._tlim), self._tlim, out=self._u)
        if self.timing:
            st.solve_s.append(_now() - t0)
            st.solve_cpu_s.append(_cpu() - c0)
        return self._u.copy()

    def _fallback_axes(self) -> list[tuple[_AxisData, slice]]:
        return [(ad, slice(self.qp.off[i], self.qp.off[i + 1])) for i, ad in enumerate(self.qp.axes)]


def _now() -> float:
    return time.perf_counter()


def _cpu() -> float:
    return time.process_time()


# --------------------------------------------------------------------------------------
# from a design
# --------------------------------------------------------------------------------------
def mpc_settings(design: Design) -> MpcSection:
    """The ``[controller.mpc]`` section (defaults when absent)."""
    ctl = design.controller
    if ctl is None or ctl.mpc is None:
        return MpcSection()
    return ctl.mpc


def design_weights_limits(design: Design, s: MpcSection) -> tuple[list[Weights], list[AxisLimits]]:
    """Per-axis weights and limits of a design's ``[controller.mpc]`` and ``[drive]``."""
    drives = design.require("drive")
    w, lims = [], []
    for ax in ("azimuth", "elevation"):
        dr = getattr(drives, ax)
        w.append(
            Weights(
                angle=s.angle_error_arcsec * ARCSEC,
                speed=math.radians(s.speed_error_deg_s),
                torque=s.torque_nm,
                slack=s.slack_weight,
            )
        )
        lims.append(
            AxisLimits(
                torque=dr.torque_max_nm if s.torque_max_nm is None else min(s.torque_max_nm, dr.torque_max_nm),
                speed=dr.speed_max if s.speed_max_deg_s is None else math.radians(s.speed_max_deg_s),
                torque_rate=s.torque_rate_max_nm_s,
                error_soft=None if s.error_soft_arcsec is None else s.error_soft_arcsec * ARCSEC,
            )
        )
    return w, lims


def design_model_fn(
    design: Design,
    dt_mpc: float,
    *,
    variable_inertia: bool = True,
    mechanics: str | None = None,
    current_loop: bool = False,
) -> ModelFn:
    """``model_fn(i, el)`` from :func:`seadrive.plant.linear_model` (ZOH at ``dt_mpc``;
    ``mechanics`` overrides the design's rigid/two-mass choice; ``current_loop`` includes the
    current loop's first-order lag, a ``motor_torque`` state)."""
    from .plant import linear_model

    def fn(i: int, el: float) -> AxisModel:
        ax = ("azimuth", "elevation")[i]
        sys = linear_model(
            design, ax, el=el if i == 0 else 0.0, dt=dt_mpc, variable_inertia=variable_inertia, mechanics=mechanics,
            current_loop=current_loop,
        )
        return AxisModel.from_statespace(sys)

    return fn


def make_mpc(
    design: Design,
    preview: Preview | None = None,
    *,
    fallback: Controller | None = None,
    variable_inertia: bool = True,
    horizon: int | None = None,
    el0: float | None = None,
    timing: bool = True,
    current_loop: bool = True,
    form: str | None = None,
) -> LinearMPC:
    """The linear MPC of a design (``[controller.mpc]``, ``[drive]``, the plant models).

    Parameters
    ----------
    design
        The design.
    preview
        The reference ahead; ``None``: constant-acceleration extrapolation.
    fallback
        Controller used after ``N`` failed solves in a row (the classical cascade).
    variable_inertia
        Schedule the azimuth model on ``J_az(el)`` (``False``: ``J_az0``).
    horizon
        Override ``[controller.mpc] horizon``.
    el0
        Elevation (rad) of the initial azimuth model (default: the preview's first sample).
    timing
        Record per-solve times.
    current_loop
        Model the current loop's lag (``[drive.*] current_loop_bandwidth_hz``).
    form
        Override ``[controller.mpc] qp_form`` (``"condensed"`` or ``"sparse"``).

    The encoder delay (``[drive.*] delay_s``, whole drive samples as the simulator applies it)
    is compensated in the observer.
    """
    s = mpc_settings(design)
    drives = design.require("drive")
    fs = drives.azimuth.sample_rate_hz
    if drives.elevation.sample_rate_hz != fs:
        raise DesignError(f"{design.source}: [drive] expected the same sample_rate_hz on both axes for the MPC")
    dt = 1.0 / fs
    ratio = fs / s.rate_hz
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise DesignError(
            f"{design.source}: [controller.mpc] rate_hz = {s.rate_hz:g}: expected the drive rate {fs:g} Hz "
            "divided by a whole number"
        )
    dt_mpc = dt * round(ratio)
    w, lims = design_weights_limits(design, s)
    sig_d, sig_y = [], []
    for ax in ("azimuth", "elevation"):
        dr = getattr(drives, ax)
        sig_d.append(s.disturbance_rate_nm_s * dt_mpc)
        lsb = 2 * math.pi / 2**dr.encoder_bits
        sig_y.append(math.hypot(lsb / math.sqrt(12.0), s.angle_noise_arcsec * ARCSEC))
    if el0 is None:
        el0 = float(preview.angle[1, 0]) if preview is not None else 0.0
    from .sensors import delay_samples

    delay = delay_samples(max(drives.azimuth.delay_s, drives.elevation.delay_s), dt) * dt
    return LinearMPC(
        design_model_fn(design, dt_mpc, variable_inertia=variable_inertia, current_loop=current_loop),
        w,
        lims,
        s.horizon if horizon is None else horizon,
        dt_mpc,
        dt,
        preview=preview,
        sigma_d=sig_d,
        sigma_y=sig_y,
        el_step=math.radians(s.el_update_deg),
        el0=el0,
        fallback=fallback,
        eps=s.osqp_eps,
        max_iter=s.osqp_max_iter,
        timing=timing,
        delay=delay,
        form=s.qp_form if form is None else form,
        disturbance_model=friction_model(design, s) if s.friction_feedforward else None,
    )


def friction_model(design: Design, s: MpcSection) -> Callable[[NDArray, NDArray], NDArray]:
    """Minus the friction feed-forward of ``[loads]`` (:func:`seadrive.controllers.friction_feedforward`,
    Stribeck + viscous with the angle table, smooth sign over ``friction_ff_band_deg_s``):
    the friction torque on each axis at the given angles and rates, ``(N+1, 2)`` in and out.
    The angle table is read at the first angle of the window, to the nearest 0.01 deg, and
    held over it (over a 40 ms horizon the axes move by well under the table's 20 deg
    spacing)."""
    from .controllers import _friction_ff
    from .disturbances import friction_factor

    loads = (design.loads.azimuth, design.loads.elevation)
    band = math.radians(s.friction_ff_band_deg_s)
    lv = SimpleNamespace(
        dry_friction_nm=np.array([ld.dry_friction_nm for ld in loads]),
        static_nm=np.array([ld.static_nm for ld in loads]),
        stribeck_speed_deg_s=np.array([ld.stribeck_speed_deg_s for ld in loads]),
        viscous_nm_s_rad=np.array([ld.viscous_nm_s_rad for ld in loads]),
    )
    # the angle tables on a fine periodic grid (0.01 deg, the table's own linear interpolation):
    # a look-up by index per sample instead of a periodic numpy.interp
    grid = np.arange(36000) * 0.01
    facs = np.stack([friction_factor(np.radians(grid), ld.nonuniformity_deg, ld.nonuniformity_factor) for ld in loads])
    per_rad = 18000.0 / math.pi  # grid points per rad
    fac = np.empty(2)

    def fn(angle: NDArray, rate: NDArray) -> NDArray:
        for i in range(2):
            fac[i] = facs[i, int(round(angle[0, i] * per_rad)) % 36000]
        return -_friction_ff(lv, fac, rate, band, 1.0, np.exp, np.tanh)

    return fn


@register("mpc")
def _mpc_factory(design: Design, *, preview: Preview | None = None, fallback: Controller | str | None = "cascade", **kw) -> LinearMPC:
    """Registry entry ``"mpc"``: :func:`make_mpc`; ``fallback`` a controller, a registered
    name (default the design's cascade, when it can be made) or ``None`` (the LQ law)."""
    return make_mpc(design, preview, fallback=_resolve_fallback(design, fallback), **kw)


def _resolve_fallback(design: Design, fallback: Controller | str | None) -> Controller | None:
    if fallback is None or isinstance(fallback, Controller):
        return fallback
    from .controllers import make_controller

    try:
        return make_controller(design, fallback)
    except DesignError:
        return None  # no classical design to fall back on: the saturated LQ law


@register("nmpc")
def _nmpc_lazy(design: Design, **kw) -> Controller:
    """Registry entry ``"nmpc"``: :class:`seadrive.nmpc.NonlinearMPC` (imported on demand)."""
    from .nmpc import _nmpc_factory

    return _nmpc_factory(design, **kw)
