"""Rolling the closed loop out over a run: compiled, in the CasADi VM, or stepped from Python
(MPC) with the plant advanced over held torques in one compiled call."""

from __future__ import annotations

import ctypes
import warnings
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..config.errors import DesignError
from ..controllers.base import Measurement
from ..plant.sensors import encoder_reading
from .codegen import _ptr, compile_rollout
from .loop import Backend, LoopSpec, period_function, plant_hold_function, plant_period_function

__all__ = [
    "Rollout",
    "rollout",
    "rollout_python",
]


@dataclass
class Rollout:
    """Result of a rollout on the controller grid ``t_k = k dt``, ``k = 0..n-1``.

    Attributes
    ----------
    t
        Sample times (s), ``(n,)``.
    x
        Plant state at the sample times, ``(n, n_x)``; ``x_end`` is the state at ``t_n``.
    c
        Controller state before the update at ``t_k``, ``(n, n_c)``.
    u, u_cmd
        Applied (clipped) and commanded torques over ``[t_k, t_k+1)``, ``(n, 2)`` (N m).
    backend
        ``"c"``, ``"vm"``; a Python-stepped controller: ``"python+c"`` / ``"python+vm"`` (the
        plant advanced over held torques, compiled or in the VM) or ``"python"`` (sample by
        sample).
    """

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    c: NDArray[np.float64]
    u: NDArray[np.float64]
    u_cmd: NDArray[np.float64]
    x_end: NDArray[np.float64]
    backend: str
    info: dict = field(default_factory=dict)


def _check_exo(spec: LoopSpec, w: NDArray[np.float64], y_ext: NDArray[np.float64]) -> None:
    n = y_ext.shape[0]
    if w.shape != (n + 1, spec.n_w):
        raise DesignError(f"exogenous w: expected shape {(n + 1, spec.n_w)}, got {w.shape}")
    if y_ext.ndim != 2 or y_ext.shape[1] != spec.n_ext:
        raise DesignError(f"measurement y_ext: expected {spec.n_ext} columns, got shape {y_ext.shape}")


def _exo_matrix(spec: LoopSpec, w: NDArray[np.float64], y_ext: NDArray[np.float64]) -> NDArray[np.float64]:
    _check_exo(spec, w, y_ext)
    return np.ascontiguousarray(np.hstack([w[:-1], w[1:], y_ext]), dtype=float)


def rollout(
    spec: LoopSpec,
    x0: NDArray[np.float64],
    c0: NDArray[np.float64],
    w: NDArray[np.float64],
    y_ext: NDArray[np.float64],
    *,
    backend: Backend = "auto",
    chunk: int = 4000,
    fn: ca.Function | None = None,
    lib: ctypes.CDLL | None = None,
) -> Rollout:
    """Run the compiled closed loop over ``n`` controller periods.

    Parameters
    ----------
    spec
        The loop (plant, encoder, symbolic controller, rates, limits).
    x0, c0
        Initial plant and controller states. The delay FIFO starts filled with the initial
        encoder reading (the drive was at rest there before ``t = 0``).
    w
        Exogenous plant inputs at ``t_0 .. t_n``, shape ``(n + 1, n_w)``.
    y_ext
        Exogenous measurement part at ``t_0 .. t_{n-1}``, shape ``(n, n_ext)`` (already
        delayed and noisy as the controller should see it).
    backend
        ``"c"`` (compiled), ``"vm"`` (CasADi ``mapaccum``) or ``"auto"`` (C, falling back to
        the VM with a warning when compilation fails).
    chunk
        Samples per ``mapaccum`` call on the VM backend.
    fn, lib
        The period function and its compiled library when already built (a
        :class:`Simulator` builds them once).
    """
    fn = period_function(spec) if fn is None else fn
    z0 = _initial_loop_state(spec, x0, c0)
    w = np.ascontiguousarray(w, dtype=float)
    y_ext = np.ascontiguousarray(y_ext, dtype=float)
    _check_exo(spec, w, y_ext)
    n = y_ext.shape[0]
    Z = np.empty((n + 1, spec.n_z))  # row 0: the initial loop state; row k+1: after period k
    Z[0] = z0
    OUT = np.empty((n, spec.N_OUT))
    used = None
    if backend in ("auto", "c"):
        try:
            lib = compile_rollout(fn, n_ext=spec.n_ext) if lib is None else lib
            rc = lib.seadrive_rollout(_ptr(Z), _ptr(w), _ptr(y_ext), n, _ptr(Z[1:]), _ptr(OUT))
            if rc != 0:
                raise RuntimeError(f"period function failed at sample {rc - 1}")
            used = "c"
        except RuntimeError as exc:
            if backend == "c":
                raise
            warnings.warn(f"{exc}; falling back to the CasADi VM", RuntimeWarning, stacklevel=2)
    if used is None:
        used = "vm"
        _rollout_vm(fn, _exo_matrix(spec, w, y_ext), Z, OUT, chunk)
    nx, nc = spec.n_x, spec.n_c
    return Rollout(
        t=np.arange(n) * spec.dt,
        x=Z[:n, :nx],
        c=Z[:n, nx : nx + nc],
        u=OUT[:, :2],
        u_cmd=OUT[:, 2:],
        x_end=Z[n, :nx].copy(),
        backend=used,
    )


def _initial_loop_state(spec: LoopSpec, x0: NDArray[np.float64], c0: NDArray[np.float64]) -> NDArray[np.float64]:
    """The loop state at ``t = 0``: plant, controller, and the delay FIFO filled with the
    initial (quantised) encoder reading."""
    x0 = np.asarray(x0, float).reshape(-1)
    c0 = np.asarray(c0, float).reshape(-1)
    if x0.size != spec.n_x or c0.size != spec.n_c:
        raise DesignError(f"initial state: expected {spec.n_x} plant and {spec.n_c} controller states")
    enc0 = encoder_reading(np.asarray(spec.encoder(x0), float).reshape(-1), spec.encoder_step)
    return np.concatenate([x0, c0, np.tile(enc0, spec.delay_samples)])


def _rollout_vm(fn: ca.Function, E: NDArray[np.float64], Z: NDArray[np.float64], OUT: NDArray[np.float64],
                chunk: int) -> None:
    """The period function over ``n`` samples in the CasADi VM (``mapaccum`` per ``chunk``),
    rows of ``Z`` and ``OUT`` filled in place from ``Z[0]``."""
    n = OUT.shape[0]
    maps: dict[int, ca.Function] = {}
    for i0 in range(0, n, chunk):
        m = min(chunk, n - i0)
        if m not in maps:
            maps[m] = fn.mapaccum("roll", m)
        zz, oo = maps[m](Z[i0], E[i0 : i0 + m].T)
        Z[i0 + 1 : i0 + m + 1] = np.asarray(zz).T
        OUT[i0 : i0 + m] = np.asarray(oo).T


class _HeldPlant:
    """Advance the plant ``h`` periods under one held torque in one call: the compiled
    :func:`compile_hold` driver, else CasADi ``mapaccum`` of the period in the VM."""

    def __init__(self, spec: LoopSpec, lib: ctypes.CDLL | None, W: NDArray[np.float64],
                 X: NDArray[np.float64], A: NDArray[np.float64]) -> None:
        self.spec, self.lib, self.W, self.X, self.A = spec, lib, W, X, A
        self.u = np.zeros(2)
        self.calls = 0
        if lib is not None:
            self._f = lib.seadrive_hold
            self._pw, self._px, self._pa, self._pu = (int(a.ctypes.data) for a in (W, X, A, self.u))
            self._sw, self._sx = 8 * W.shape[1], 8 * X.shape[1]
        else:
            self._fn = plant_hold_function(spec)
            self._maps: dict[int, ca.Function] = {}

    def __call__(self, k: int, h: int, u: NDArray[np.float64]) -> None:
        """States and encoder angles after periods ``k .. k+h-1`` into rows ``k+1 .. k+h``."""
        self.calls += 1
        if self.lib is not None:
            self.u[:] = u
            rc = self._f(self._px + k * self._sx, self._pw + k * self._sw, self._pu, h,
                         self._px + (k + 1) * self._sx, self._pa + (k + 1) * 16)
            if rc != 0:
                raise RuntimeError(f"plant period failed at sample {k + rc - 1}")
            return
        f = self._maps.get(h)
        if f is None:
            f = self._maps[h] = self._fn.mapaccum("hold", h)
        xs, angs = f(self.X[k], np.tile(np.asarray(u, float)[:, None], (1, h)), self.W[k : k + h].T,
                     self.W[k + 1 : k + h + 1].T)
        self.X[k + 1 : k + h + 1] = np.asarray(xs).T
        self.A[k + 1 : k + h + 1] = np.asarray(angs).T


def rollout_python(
    spec_plant: LoopSpec,
    controller,
    x0: NDArray[np.float64],
    w: NDArray[np.float64],
    y_ext: NDArray[np.float64],
    t0: float = 0.0,
    *,
    hold: bool = True,
    lib: ctypes.CDLL | None = None,
    outer=None,
) -> Rollout:
    """Closed loop with a Python :class:`~seadrive.controllers.base.Controller` (e.g. MPC).

    Same period as :func:`period_function` (quantisation, delay, clipping, RK4), but the
    controller's ``step`` is called from Python once per sample. ``spec_plant.ctrl`` is
    ignored (any function of the right sizes).

    With ``hold`` (default) the plant is advanced, after each ``step``, by the
    :meth:`~seadrive.controllers.base.Controller.hold_periods` the controller says its torque
    holds, in one call (the compiled :func:`compile_hold` driver ``lib``, else ``mapaccum``
    in the CasADi VM); ``step`` is then called at each of those samples with the
    measurement it would have seen sample by sample (encoder angles quantised and delayed
    from the states the call produced). If a torque differs from the promised one, the
    plant is advanced again from that sample: the result is the sample-by-sample one
    either way (``info`` counts plant calls and broken promises). ``hold=False``: one
    plant-period call in the VM per sample (the reference path).

    ``outer`` (optional, e.g. :class:`seadrive.sim.tracking.PythonTracker`) is called as
    ``outer(k, angles)`` once per sample, in order, with the axes' true (unquantised) angles at
    ``t_k``, before the controller's measurement of that sample is built from ``y_ext[k]``
    (which it may change).
    """
    w = np.asarray(w, float)
    y_ext = np.asarray(y_ext, float)
    n = y_ext.shape[0]
    if w.shape != (n + 1, spec_plant.n_w):
        raise DesignError(f"exogenous w: expected shape {(n + 1, spec_plant.n_w)}, got {w.shape}")
    x = np.asarray(x0, float).reshape(-1).copy()
    controller.reset()
    loop = _PythonLoop(spec_plant, controller, w, y_ext, t0, outer)
    return loop.held(x, lib) if hold else loop.per_sample(x)


def _measurement(y_ext: NDArray[np.float64], k: int, t: float, angle: NDArray[np.float64]):
    """The controller's :class:`~seadrive.controllers.base.Measurement` at sample ``k``: the
    encoder ``angle`` it sees, the gyro and the reference from row ``k`` of ``y_ext``."""
    ye = y_ext[k]
    return Measurement(t=t, angle=angle, gyro=ye[0:3], ref_angle=ye[3:5], ref_rate=ye[5:7], ref_accel=ye[7:9])


class _PythonLoop:
    """The closed loop of :func:`rollout_python`: a Python controller, the plant stepped per
    sample (:meth:`per_sample`) or over held torques (:meth:`held`); ``U``, ``UC`` the applied
    and commanded torques."""

    def __init__(self, spec_plant: LoopSpec, controller, w: NDArray[np.float64], y_ext: NDArray[np.float64],
                 t0: float, outer=None) -> None:
        self.spec, self.controller, self.w, self.y_ext, self.t0 = spec_plant, controller, w, y_ext, t0
        self.outer = outer  # called as outer(k, true angles) before the measurement of sample k
        self.n = n = y_ext.shape[0]
        self.q = spec_plant.encoder_step
        self.lim = np.asarray(spec_plant.torque_limit, float)
        self.m = spec_plant.delay_samples
        self.dt = spec_plant.dt
        self.U = np.empty((n, 2))
        self.UC = np.empty((n, 2))

    def per_sample(self, x: NDArray[np.float64]) -> Rollout:
        """One plant-period call in the VM per sample (the reference path)."""
        spec_plant, controller, w, y_ext, t0 = self.spec, self.controller, self.w, self.y_ext, self.t0
        n, q, lim, m, dt, U, UC = self.n, self.q, self.lim, self.m, self.dt, self.U, self.UC

        def read(xv):
            return encoder_reading(np.asarray(spec_plant.encoder(xv), float).reshape(-1), q)

        pp = plant_period_function(spec_plant)
        X = np.empty((n, x.size))
        fifo = [read(x)] * m
        for k in range(n):
            X[k] = x
            r = read(x)
            if m:
                seen = fifo.pop(0)
                fifo.append(r)
            else:
                seen = r
            if self.outer is not None:
                self.outer(k, np.asarray(spec_plant.encoder(x), float).reshape(-1))
            uc = np.asarray(controller.step(_measurement(y_ext, k, t0 + k * dt, seen)), float).reshape(-1)
            u = np.clip(uc, -lim, lim)
            UC[k] = uc
            U[k] = u
            x = np.asarray(pp(x, u, w[k], w[k + 1]), float).reshape(-1)
        return Rollout(
            t=t0 + np.arange(n) * dt, x=X, c=np.zeros((n, 0)), u=U, u_cmd=UC, x_end=x, backend="python",
            info={"plant_calls": n, "broken_holds": 0},
        )

    def held(self, x: NDArray[np.float64], lib: ctypes.CDLL | None) -> Rollout:
        """The plant advanced over each held torque in one call, the controller stepped at every
        sample of it, re-advanced from a broken promise."""
        spec_plant, controller, y_ext, t0 = self.spec, self.controller, self.y_ext, self.t0
        n, q, lim, m, dt, U, UC = self.n, self.q, self.lim, self.m, self.dt, self.U, self.UC
        W = np.ascontiguousarray(self.w)
        Xa = np.empty((n + 1, x.size))  # row k: the state at t_k
        A = np.empty((n + 1, 2))  # row k: the encoder angles of row k, unquantised
        Xa[0] = x
        A[0] = np.asarray(spec_plant.encoder(x), float).reshape(-1)
        R = np.empty((n + 1, 2))  # quantised readings, filled as the rows are produced
        R[0] = encoder_reading(A[0], q)
        advance = _HeldPlant(spec_plant, lib, W, Xa, A)
        lo, hi = -lim, lim

        def step(k: int) -> NDArray[np.float64]:
            if self.outer is not None:
                self.outer(k, A[k])
            uc = np.asarray(controller.step(_measurement(y_ext, k, t0 + k * dt, R[max(k - m, 0)].copy())), float).reshape(-1)
            UC[k] = uc
            np.minimum(np.maximum(uc, lo), hi, out=U[k])  # = np.clip(uc, -lim, lim)
            return U[k]

        broken = 0
        k = 0
        stepped = False  # the controller already stepped at k (a broken promise)
        while k < n:
            u = U[k] if stepped else step(k)
            h = max(1, min(int(controller.hold_periods()), n - k))
            advance(k, h, u)
            encoder_reading(A[k + 1 : k + h + 1], q, out=R[k + 1 : k + h + 1])
            stepped = False
            u0, u1 = u[0], u[1]
            for j in range(k + 1, k + h):
                uj = step(j)
                if not (uj[0] == u0 and uj[1] == u1):  # not the promised torque: advance again from j
                    broken += 1
                    stepped = True
                    k = j
                    break
            else:
                k += h
        return Rollout(
            t=t0 + np.arange(n) * dt, x=Xa[:n], c=np.zeros((n, 0)), u=U, u_cmd=UC, x_end=Xa[n].copy(),
            backend="python+" + ("c" if lib is not None else "vm"),
            info={"plant_calls": advance.calls, "broken_holds": broken},
        )
