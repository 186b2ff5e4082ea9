"""The sampled-data closed loop: continuous plant, discrete controller, sensors, loads.

One controller period ``[t_k, t_k + dt)``
-----------------------------------------
1. The encoder reads the plant's axis angles, quantised to ``2 pi / 2^bits``; the reading
   reaches the controller ``delay_samples`` periods later (a FIFO in the loop state). The
   gyro (ship body rates, noisy and biased) and the reference (computed from the *measured*
   ship attitude) are exogenous and precomputed on the time grid, delayed alike.
2. The controller maps ``y_k`` (laid out as :data:`seadrive.controllers.Y_LAYOUT`) to the two
   torque commands, clipped to the drives' ``torque_max_nm`` and held (zero-order hold)
   over the period.
3. The continuous nonlinear plant ``x' = f(x, u, w)`` is integrated over the period with
   ``substeps`` fixed-step classical Runge-Kutta (RK4) steps of ``h = dt / substeps``. The
   exogenous vector ``w`` (ship motion, wind, ...) is given at the sample times and
   interpolated linearly inside the period (its highest frequency, a few tens of Hz, is far
   below the 2 kHz sample rate: the interpolation error is ``h^2 w''/8``, below 1e-4).

Speed: compiling the closed loop once
-------------------------------------
For a :class:`~seadrive.controllers.SymbolicController` the whole period (controller update,
saturation, quantisation, delay line and the RK4 sub-steps of the plant) is one CasADi
``Function`` ``(z_k, e_k) -> (z_{k+1}, out_k)`` with ``z = [x; c; fifo]``. It is rolled out
over the run in one of two ways:

- ``backend="c"`` (default when ``gcc`` works): the period function is generated as C, a
  20-line driver loops over the samples, and both are compiled into a shared library,
  cached under :func:`cache_dir` by the SHA-256 of the source (so a design compiles once and
  every later run, process and grid point reuses it);
- ``backend="vm"``: CasADi ``mapaccum`` in chunks in the CasADi virtual machine (no compiler
  needed; several times slower). Used automatically if compilation fails.

A plain :class:`~seadrive.controllers.Controller` (MPC) is stepped from Python. After each
``step`` the controller says (:meth:`~seadrive.controllers.Controller.hold_periods`, default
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

import ctypes
import hashlib
import io
import math
import os
import shutil
import subprocess
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .config import Design, DesignError, Ins

__all__ = [
    "LoopSpec",
    "Rollout",
    "plant_period_function",
    "period_function",
    "rollout",
    "rollout_python",
    "cache_dir",
    "compile_rollout",
    "plant_hold_function",
    "compile_hold",
    "ins_error",
    "measured_motion",
    "series_on_grid",
    "SimResult",
    "CSV_COLUMNS",
    "plot_errors",
    "plot_histogram",
    "plot_torque",
    "TERMS",
    "without",
    "grid_point_target",
    "cached_controller",
    "Simulator",
    "meets_goal",
    "job_single",
    "job_limits",
    "run_grid",
    "job_grid",
    "inertia_cases",
    "job_compare_inertia",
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


def _clip(u: ca.SX, lim: float) -> ca.SX:
    if not np.isfinite(lim):
        return u
    return ca.fmin(ca.fmax(u, -lim), lim)


def plant_period_function(spec: LoopSpec) -> ca.Function:
    """``Function('plant_period', [x, u, w0, w1], [x_next])``: RK4 sub-steps over one period."""
    nx, nw = spec.n_x, spec.n_w
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", 2)
    w0 = ca.SX.sym("w0", nw)
    w1 = ca.SX.sym("w1", nw)
    n = spec.substeps
    h = spec.dt / n
    xk = x
    for i in range(n):
        s0 = i / n
        wa = w0 + s0 * (w1 - w0)
        wm = w0 + (s0 + 0.5 / n) * (w1 - w0)
        wb = w0 + (s0 + 1.0 / n) * (w1 - w0)
        k1 = spec.f(xk, u, wa)
        k2 = spec.f(xk + (h / 2) * k1, u, wm)
        k3 = spec.f(xk + (h / 2) * k2, u, wm)
        k4 = spec.f(xk + h * k3, u, wb)
        xk = xk + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("plant_period", [x, u, w0, w1], [xk], ["x", "u", "w0", "w1"], ["x_next"])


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
    ang = spec.encoder(x)
    reading = ca.vertcat(_quantise(ang[0], spec.encoder_step[0]), _quantise(ang[1], spec.encoder_step[1]))
    if m > 0:
        seen = fifo[:2]
        fifo_next = ca.vertcat(fifo[2:], reading)
    else:
        seen = reading
        fifo_next = ca.SX(0, 1)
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


# --------------------------------------------------------------------------------------
# compiled rollout
# --------------------------------------------------------------------------------------
def cache_dir() -> Path:
    """Folder of compiled closed loops: ``$SEADRIVE_CACHE`` or ``<tmp>/seadrive-cache-<uid>``."""
    env = os.environ.get("SEADRIVE_CACHE")
    p = Path(env) if env else Path(tempfile.gettempdir()) / f"seadrive-cache-{os.getuid()}"
    p.mkdir(parents=True, exist_ok=True)
    return p


_DRIVER = r"""
/* seadrive driver: roll the closed-loop period function over n samples; e_k = [w_k; w_k+1; y_k]
   is gathered from the rows of W (n+1 rows of n_w) and Y (n rows of n_e - 2 n_w). */
#include <string.h>
CASADI_SYMBOL_EXPORT int seadrive_rollout(const double* z0, const double* W, const double* Y, long long n,
                                          double* Z, double* OUT) {
  const casadi_real* arg[%(sz_arg)d + 1];
  casadi_real* res[%(sz_res)d + 1];
  casadi_int iw[%(sz_iw)d + 1];
  casadi_real w[%(sz_w)d + 1];
  casadi_real e[%(n_e)d + 1];
  const int nw = (%(n_e)d - %(n_y)d) / 2;
  const double* zk = z0;
  long long k;
  for (k = 0; k < n; ++k) {
    memcpy(e, W + k * nw, 2 * nw * sizeof(double));  /* w_k and w_k+1: consecutive rows */
    memcpy(e + 2 * nw, Y + k * %(n_y)d, %(n_y)d * sizeof(double));
    arg[0] = zk;
    arg[1] = e;
    res[0] = Z + k * %(n_z)d;
    res[1] = OUT + k * %(n_out)d;
    if (seadrive_period(arg, res, iw, w, 0)) return (int)(k + 1);
    zk = res[0];
  }
  return 0;
}
"""

_HOLD_DRIVER = r"""
/* seadrive driver: advance the plant n periods under one held torque u. */
CASADI_SYMBOL_EXPORT int seadrive_hold(const double* x0, const double* W, const double* u, long long n,
                                       double* X, double* A) {
  const casadi_real* arg[%(sz_arg)d + 1];
  casadi_real* res[%(sz_res)d + 1];
  casadi_int iw[%(sz_iw)d + 1];
  casadi_real w[%(sz_w)d + 1];
  const double* xk = x0;
  long long k;
  for (k = 0; k < n; ++k) {
    arg[0] = xk;
    arg[1] = u;
    arg[2] = W + k * %(n_w)d;
    arg[3] = W + (k + 1) * %(n_w)d;
    res[0] = X + k * %(n_x)d;
    res[1] = A + k * 2;
    if (seadrive_plant(arg, res, iw, w, 0)) return (int)(k + 1);
    xk = res[0];
  }
  return 0;
}
"""

_LIBS: dict[str, ctypes.CDLL] = {}


def _compile_c(fn: ca.Function, driver: str, symbol: str, argtypes: list, cflags: tuple[str, ...],
               n_y: int = 0) -> ctypes.CDLL:
    """C of ``fn`` plus a driver (``driver % sizes``), compiled once (cached by the SHA-256 of
    the source under :func:`cache_dir`), loaded; ``symbol`` gets ``argtypes`` and an ``int``
    result."""
    cg = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
    cg.add(fn)
    src = cg.dump() + driver % {
        "sz_arg": fn.sz_arg(),
        "sz_res": fn.sz_res(),
        "sz_iw": fn.sz_iw(),
        "sz_w": fn.sz_w(),
        "n_e": fn.size1_in(1),
        "n_z": fn.size1_in(0),
        "n_x": fn.size1_in(0),
        "n_w": fn.size1_in(fn.n_in() - 1),
        "n_out": fn.size1_out(fn.n_out() - 1),
        "n_y": n_y,
    }
    cc = os.environ.get("CC", "gcc")
    key = hashlib.sha256((src + cc + " ".join(cflags)).encode()).hexdigest()[:24]
    if key in _LIBS:
        return _LIBS[key]
    folder = cache_dir()
    so = folder / f"loop_{key}.so"
    if not so.exists():
        if shutil.which(cc) is None:
            raise RuntimeError(f"no C compiler {cc!r} on PATH")
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            c_file = Path(tmp) / "loop.c"
            c_file.write_text(src)
            out = Path(tmp) / "loop.so"
            cmd = [cc, *cflags, "-fPIC", "-shared", "-o", str(out), str(c_file), "-lm"]
            r = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if r.returncode != 0:
                raise RuntimeError(f"compiling the closed loop failed: {r.stderr.strip()[:500]}")
            os.replace(out, so)  # atomic: concurrent processes never load half a library
    lib = ctypes.CDLL(str(so))
    f = getattr(lib, symbol)
    f.argtypes = argtypes
    f.restype = ctypes.c_int
    _LIBS[key] = lib
    return lib


def compile_rollout(fn: ca.Function, *, n_ext: int, cflags: tuple[str, ...] = ("-O2",)) -> ctypes.CDLL:
    """Generate C for the period function plus the driver, compile (cached by hash), load.

    Parameters
    ----------
    fn
        The period function of :func:`period_function`.
    n_ext
        Size of the exogenous measurement part (``LoopSpec.n_ext``).
    cflags
        Extra compiler flags.

    Returns
    -------
    ctypes.CDLL
        A library exporting ``seadrive_rollout(z0, W, Y, n, Z, OUT)``: ``W`` the ``n + 1``
        rows of ``w``, ``Y`` the ``n`` rows of ``y_ext`` (C order), the period's
        ``e_k = [w_k; w_k+1; y_k]`` gathered from them.

    Raises
    ------
    RuntimeError
        When no C compiler is found or compilation fails.
    """
    dp = ctypes.POINTER(ctypes.c_double)
    return _compile_c(fn, _DRIVER, "seadrive_rollout", [dp, dp, dp, ctypes.c_longlong, dp, dp], cflags, n_y=n_ext)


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


def compile_hold(spec: LoopSpec, *, cflags: tuple[str, ...] = ("-O2",)) -> ctypes.CDLL:
    """The plant of ``spec`` compiled with a driver that advances it ``n`` periods under one
    held torque: ``seadrive_hold(x0, W, u, n, X, A)`` (``W``: rows ``w_k .. w_k+n``; ``X``,
    ``A``: the ``n`` states and encoder angles after each period). Cached like
    :func:`compile_rollout`; raises ``RuntimeError`` when compilation fails."""
    vp = ctypes.c_void_p
    return _compile_c(plant_hold_function(spec), _HOLD_DRIVER, "seadrive_hold",
                      [vp, vp, vp, ctypes.c_longlong, vp, vp], cflags)


def _ptr(a: NDArray[np.float64]):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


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
    x0 = np.asarray(x0, float).reshape(-1)
    c0 = np.asarray(c0, float).reshape(-1)
    if x0.size != spec.n_x or c0.size != spec.n_c:
        raise DesignError(f"initial state: expected {spec.n_x} plant and {spec.n_c} controller states")
    enc0 = np.asarray(spec.encoder(x0), float).reshape(-1)
    q = spec.encoder_step
    enc0 = np.array([qi * np.floor(a / qi + 0.5) if qi > 0 else a for a, qi in zip(enc0, q, strict=True)])
    w = np.ascontiguousarray(w, dtype=float)
    y_ext = np.ascontiguousarray(y_ext, dtype=float)
    _check_exo(spec, w, y_ext)
    n = y_ext.shape[0]
    Z = np.empty((n + 1, spec.n_z))  # row 0: the initial loop state; row k+1: after period k
    Z[0] = np.concatenate([x0, c0, np.tile(enc0, spec.delay_samples)])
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
        E = _exo_matrix(spec, w, y_ext)
        maps: dict[int, ca.Function] = {}
        for i0 in range(0, n, chunk):
            m = min(chunk, n - i0)
            if m not in maps:
                maps[m] = fn.mapaccum("roll", m)
            zz, oo = maps[m](Z[i0], E[i0 : i0 + m].T)
            Z[i0 + 1 : i0 + m + 1] = np.asarray(zz).T
            OUT[i0 : i0 + m] = np.asarray(oo).T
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
) -> Rollout:
    """Closed loop with a Python :class:`~seadrive.controllers.Controller` (e.g. MPC).

    Same period as :func:`period_function` (quantisation, delay, clipping, RK4), but the
    controller's ``step`` is called from Python once per sample. ``spec_plant.ctrl`` is
    ignored (any function of the right sizes).

    With ``hold`` (default) the plant is advanced, after each ``step``, by the
    :meth:`~seadrive.controllers.Controller.hold_periods` the controller says its torque
    holds, in one call (the compiled :func:`compile_hold` driver ``lib``, else ``mapaccum``
    in the CasADi VM); ``step`` is then called at each of those samples with the
    measurement it would have seen sample by sample (encoder angles quantised and delayed
    from the states the call produced). If a torque differs from the promised one, the
    plant is advanced again from that sample: the result is the sample-by-sample one
    either way (``info`` counts plant calls and broken promises). ``hold=False``: one
    plant-period call in the VM per sample (the reference path).
    """
    from .controllers import Measurement

    w = np.asarray(w, float)
    y_ext = np.asarray(y_ext, float)
    n = y_ext.shape[0]
    if w.shape != (n + 1, spec_plant.n_w):
        raise DesignError(f"exogenous w: expected shape {(n + 1, spec_plant.n_w)}, got {w.shape}")
    q = spec_plant.encoder_step
    lim = np.asarray(spec_plant.torque_limit, float)
    m = spec_plant.delay_samples
    dt = spec_plant.dt
    x = np.asarray(x0, float).reshape(-1).copy()
    U = np.empty((n, 2))
    UC = np.empty((n, 2))

    def read(xv):
        a = np.asarray(spec_plant.encoder(xv), float).reshape(-1)
        return np.array([qi * np.floor(ai / qi + 0.5) if qi > 0 else ai for ai, qi in zip(a, q, strict=True)])

    controller.reset()
    if not hold:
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
            ye = y_ext[k]
            meas = Measurement(
                t=t0 + k * dt, angle=seen, gyro=ye[0:3], ref_angle=ye[3:5], ref_rate=ye[5:7], ref_accel=ye[7:9]
            )
            uc = np.asarray(controller.step(meas), float).reshape(-1)
            u = np.clip(uc, -lim, lim)
            UC[k] = uc
            U[k] = u
            x = np.asarray(pp(x, u, w[k], w[k + 1]), float).reshape(-1)
        return Rollout(
            t=t0 + np.arange(n) * dt, x=X, c=np.zeros((n, 0)), u=U, u_cmd=UC, x_end=x, backend="python",
            info={"plant_calls": n, "broken_holds": 0},
        )

    W = np.ascontiguousarray(w)
    Xa = np.empty((n + 1, x.size))  # row k: the state at t_k
    A = np.empty((n + 1, 2))  # row k: the encoder angles of row k, unquantised
    Xa[0] = x
    A[0] = np.asarray(spec_plant.encoder(x), float).reshape(-1)
    qa = np.asarray(q, float)
    ideal = qa <= 0  # ideal encoders read the angle itself
    qs = np.where(ideal, 1.0, qa)
    R = np.empty((n + 1, 2))  # quantised readings, filled as the rows are produced
    R[0] = read(x)
    advance = _HeldPlant(spec_plant, lib, W, Xa, A)
    lo, hi = -lim, lim

    def quantise(i0: int, i1: int) -> None:  # as read(): q * floor(a / q + 0.5), elementwise
        a = A[i0:i1]
        r = R[i0:i1]
        np.multiply(qs, np.floor(a / qs + 0.5), out=r)
        if ideal.any():
            r[:, ideal] = a[:, ideal]

    def measurement(k: int):
        ye = y_ext[k]
        return Measurement(t=t0 + k * dt, angle=R[max(k - m, 0)].copy(), gyro=ye[0:3], ref_angle=ye[3:5],
                           ref_rate=ye[5:7], ref_accel=ye[7:9])

    broken = 0
    k = 0
    stepped = False  # the controller already stepped at k (a broken promise)
    while k < n:
        if not stepped:
            uc = np.asarray(controller.step(measurement(k)), float).reshape(-1)
            UC[k] = uc
            np.minimum(np.maximum(uc, lo), hi, out=U[k])  # = np.clip(uc, -lim, lim)
        u = U[k]
        h = max(1, min(int(controller.hold_periods()), n - k))
        advance(k, h, u)
        quantise(k + 1, k + h + 1)
        stepped = False
        u0, u1 = u[0], u[1]
        for j in range(k + 1, k + h):
            uc = np.asarray(controller.step(measurement(j)), float).reshape(-1)
            UC[j] = uc
            uj = U[j]
            np.minimum(np.maximum(uc, lo), hi, out=uj)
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


# --------------------------------------------------------------------------------------
# the attitude sensor (INS) error
# --------------------------------------------------------------------------------------
def ins_error(ins: Ins, duration_s: float, seed: int, latitude_deg: float = 0.0, n_components: int = 16):
    """Attitude-sensor errors (roll, pitch, yaw) as :class:`~seadrive.ship.Harmonics` (rad).

    Each is ``bias + e(t)``: ``e`` a random-phase harmonic series with a first-order
    (Gauss-Markov) spectrum ``S(f) ~ 1 / (1 + (f/fc)^2)`` on ``[1/(4 duration), 100 fc]``,
    log-spaced bins, scaled so that its time-averaged RMS is exactly the design's
    ``*_noise_arcsec``. Heading terms are multiplied by ``sec(latitude)`` (the gyrocompass
    error of a north-seeking INS). Drawn from ``numpy.random.default_rng(seed)``; the rates
    of the series are analytic (the reference needs them).

    Parameters
    ----------
    ins
        The design's ``[ins]`` section.
    duration_s
        Run length (s), sets the lowest frequency.
    seed
        Random seed.
    latitude_deg
        Ship latitude (deg).
    n_components
        Harmonics per axis.
    """
    from .metrics import ARCSEC
    from .ship import Harmonics

    sec = 1.0 / max(np.cos(np.radians(latitude_deg)), 1e-3)
    rng = np.random.default_rng(seed)
    out = []
    fc = ins.noise_corner_hz
    f_lo, f_hi = 1.0 / (4.0 * duration_s), 100.0 * fc
    edges = np.geomspace(min(f_lo, fc / 10), max(f_hi, 10 * f_lo), n_components + 1)
    for bias, rms, k in (
        (ins.roll_bias_arcsec, ins.roll_noise_arcsec, 1.0),
        (ins.pitch_bias_arcsec, ins.pitch_noise_arcsec, 1.0),
        (ins.heading_bias_arcsec, ins.heading_noise_arcsec, sec),
    ):
        f = rng.uniform(edges[:-1], edges[1:])
        ph = rng.uniform(-np.pi, np.pi, f.size)
        if rms > 0:
            a = np.sqrt(np.diff(edges) / (1.0 + (f / fc) ** 2))
            a *= k * rms * ARCSEC / np.sqrt(np.sum(a * a) / 2.0)
        else:
            a = np.zeros(0)
            f = ph = np.zeros(0)
        out.append(Harmonics(a, 2 * np.pi * f, ph, offset=k * bias * ARCSEC))
    return tuple(out)


def series_on_grid(h, dt: float, n: int, block: int = 512) -> NDArray[np.float64]:
    """A :class:`~seadrive.ship.Harmonics` series on the uniform grid ``t_k = k dt``, ``k < n``.

    By angle addition in blocks of ``block`` samples, ``sin(w (T_b + j dt) + p) =
    sin(w T_b + p) cos(w j dt) + cos(w T_b + p) sin(w j dt)``: two matrix products instead
    of ``n x K`` sines, exact to rounding (a 256-component wind torque over 120 000 samples
    takes milliseconds instead of seconds).
    """
    out = np.full(n, float(h.offset))
    if h.amplitude.size == 0 or n == 0:
        return out
    nb = -(-n // block)
    arg0 = np.outer(np.arange(nb) * (block * dt), h.omega) + h.phase
    s0 = np.sin(arg0) * h.amplitude
    c0 = np.cos(arg0) * h.amplitude
    wj = np.outer(h.omega, np.arange(block) * dt)
    # einsum, not BLAS: a multi-threaded BLAS on a busy machine is 20x slower for these shapes
    x = np.einsum("bk,kj->bj", s0, np.cos(wj)) + np.einsum("bk,kj->bj", c0, np.sin(wj))
    out += x.reshape(-1)[:n]
    return out


def _add(h1, h2):
    from .ship import Harmonics

    return Harmonics(
        np.concatenate([h1.amplitude, h2.amplitude]),
        np.concatenate([h1.omega, h2.omega]),
        np.concatenate([h1.phase, h2.phase]),
        offset=h1.offset + h2.offset,
    )


def measured_motion(motion, errors):
    """The ship motion as the INS reports it: true rotations plus :func:`ins_error` terms."""
    from .ship import ShipMotion

    r, p, y = errors
    return ShipMotion(
        roll=_add(motion.roll, r),
        pitch=_add(motion.pitch, p),
        yaw=_add(motion.yaw, y),
        surge=motion.surge,
        sway=motion.sway,
        heave=motion.heave,
    )


# --------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------
CSV_COLUMNS = (
    "t_s",
    "target_az_deg",
    "target_el_deg",
    "roll_deg",
    "pitch_deg",
    "yaw_deg",
    "ref_az_deg",
    "ref_el_deg",
    "az_deg",
    "el_deg",
    "torque_az_nm",
    "torque_el_nm",
    "torque_cmd_az_nm",
    "torque_cmd_el_nm",
    "meas_roll_deg",
    "meas_pitch_deg",
    "meas_yaw_deg",
)


@dataclass
class SimResult:
    """One closed-loop run on the controller grid (SI arrays, shape ``(n,)`` or ``(k, n)``).

    Attributes
    ----------
    controller
        Controller name.
    t
        Sample times (s).
    target_az, target_el
        The target's true earth-frame direction (rad).
    euler
        True ship attitude ``(3, n)``, roll, pitch, yaw *including* the mean heading (rad).
    euler_meas
        The attitude as the INS reports it ``(3, n)`` (rad), from which ``ref_*`` is computed.
    ref_az, ref_el
        Deck-frame reference axis angles (rad).
    az, el
        Actual deck-frame axis angles (rad).
    torque, torque_cmd
        Applied and commanded motor torques ``(2, n)`` (N m).
    torque_limit
        ``(azimuth, elevation)`` torque limits (N m).
    errors
        :class:`~seadrive.metrics.PointingErrors` after ``settle_s``.
    info
        Run settings (backend, sub-steps, timing, plant options).
    """

    controller: str
    t: NDArray[np.float64]
    target_az: NDArray[np.float64]
    target_el: NDArray[np.float64]
    euler: NDArray[np.float64]
    euler_meas: NDArray[np.float64]
    ref_az: NDArray[np.float64]
    ref_el: NDArray[np.float64]
    az: NDArray[np.float64]
    el: NDArray[np.float64]
    torque: NDArray[np.float64]
    torque_cmd: NDArray[np.float64]
    torque_limit: tuple[float, float]
    errors: object
    info: dict = field(default_factory=dict)

    @property
    def settle_s(self) -> float:
        """Start of the statistics window (s)."""
        return self.errors.settle_s

    def saturated_fraction(self) -> dict[str, float]:
        """Fraction of samples (after ``settle_s``) whose command reached the torque limit."""
        keep = self.t >= self.settle_s - 1e-12
        out = {}
        for i, ax in enumerate(("azimuth", "elevation")):
            lim = self.torque_limit[i]
            out[ax] = float(np.mean(np.abs(self.torque_cmd[i, keep]) >= lim * (1 - 1e-12))) if np.isfinite(lim) else 0.0
        return out

    def torque_peak(self) -> dict[str, float]:
        """Peak applied motor torque per axis after ``settle_s`` (N m), the same window as the
        errors (the start-up transient from rest is excluded; the torque plot shows it)."""
        keep = self.t >= self.settle_s - 1e-12
        return {ax: float(np.max(np.abs(self.torque[i, keep]))) for i, ax in enumerate(("azimuth", "elevation"))}

    def to_dict(self) -> dict:
        """The ``simulate.json`` document (its keys are a contract)."""
        return {
            "controller": self.controller,
            "settle_s": self.settle_s,
            "pointing_error_arcsec": self.errors.to_dict(),
            "torque_peak_nm": self.torque_peak(),
            "saturated_fraction": self.saturated_fraction(),
        }

    def timeseries_csv(self) -> str:
        """``timeseries.csv`` text, columns :data:`CSV_COLUMNS`, ``%.15g``.

        Angles in degrees (target in the earth frame, attitude true with ``yaw_deg``
        including the mean heading, reference and actual axis angles in the deck frame),
        torques in N m. Fifteen significant digits resolve 1e-12 deg = 4e-9 arcsec.
        """
        d = np.rad2deg
        cols = [
            self.t,
            d(self.target_az),
            d(self.target_el),
            *d(self.euler),
            d(self.ref_az),
            d(self.ref_el),
            d(self.az),
            d(self.el),
            *self.torque,
            *self.torque_cmd,
            *d(self.euler_meas),
        ]
        a = np.column_stack(cols)
        buf = io.StringIO()
        np.savetxt(buf, a, fmt="%.15g", delimiter=",", header=",".join(CSV_COLUMNS), comments="")
        return buf.getvalue()


# --------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------
def plot_errors(res: SimResult):
    """Pointing errors versus time (arcsec): the drive errors (``los`` and the axes) on their
    own scale, ``total_los`` (the INS error the reference inherits, tens of arcsec) beneath
    on its own, and the ship attitude (deg)."""
    import matplotlib.pyplot as plt

    from . import plots  # noqa: F401  (selects the Agg backend)
    from .metrics import ARCSEC

    s = res.errors.series
    has_total = "total_los" in s
    n = 3 if has_total else 2
    fig, axes = plt.subplots(n, 1, figsize=(9, 8.0 if has_total else 6.5), sharex=True,
                             height_ratios=[2, 1, 1][:n])
    ax = axes[0]
    for key, style in (("los", dict(color="C3", lw=0.9)), ("azimuth", dict(color="C0", lw=0.6)),
                       ("elevation", dict(color="C2", lw=0.6))):
        if key in s:
            st = res.errors.stats[key]
            ax.plot(res.t, s[key] / ARCSEC, label=f"{key}: RMS {st.rms:.3g}, max {st.max:.3g}", **style)
    st = res.errors.stats["los"]
    lim = max(5 * st.p95, 1.2 * st.max, 1e-3)
    ax.set_ylim(-lim, lim)
    ax.set_ylabel("drive error (arcsec)")
    ax.set_title(f"{res.info.get('design', '')}: {res.controller}, target {res.info.get('target', '')}")
    panels = [ax]
    if has_total:
        axt = axes[1]
        st = res.errors.stats["total_los"]
        axt.plot(res.t, s["total_los"] / ARCSEC, color="0.4", lw=0.8,
                 label=f"total_los (with the INS error): RMS {st.rms:.3g}, max {st.max:.3g}")
        axt.set_ylim(0, 1.1 * max(st.max, 1e-3))
        axt.set_ylabel("total LOS (arcsec)")
        panels.append(axt)
    for a in panels:
        a.axvspan(res.t[0], res.settle_s, color="0.9", zorder=-1, label=f"settling ({res.settle_s:g} s, excluded)")
        a.legend(fontsize=7, loc="upper right", ncol=2)
        a.grid(alpha=0.3)
    ax2 = axes[-1]
    for i, name in enumerate(("roll", "pitch", "yaw")):
        v = np.rad2deg(res.euler[i] - (res.euler[i].mean() if name == "yaw" else 0.0))
        ax2.plot(res.t, v, lw=0.9, label=name + (" (about the mean heading)" if name == "yaw" else ""))
    ax2.set_ylabel("ship attitude (deg)")
    ax2.set_xlabel("time (s)")
    ax2.legend(fontsize=7, loc="upper right", ncol=3)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_histogram(res: SimResult):
    """Histograms of the errors after the settling window (arcsec): ``los``, the axes, and
    ``total_los``, each on its own scale."""
    import matplotlib.pyplot as plt

    from . import plots  # noqa: F401
    from .metrics import ARCSEC

    keep = res.t >= res.settle_s
    panels = [[("los", "C3")], [("azimuth", "C0"), ("elevation", "C2")]]
    if "total_los" in res.errors.series:
        panels.append([("total_los", "0.5")])
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4))
    xlabels = ["drive line-of-sight error (arcsec)", "axis error, on sky (arcsec)", "total line-of-sight error (arcsec)"]
    for ax, keys, xl in zip(axes, panels, xlabels, strict=False):
        for key, color in keys:
            st = res.errors.stats[key]
            ax.hist(res.errors.series[key][keep] / ARCSEC, bins=100, alpha=0.6, density=True, color=color,
                    label=f"{key}: RMS {st.rms:.3g}, p95 {st.p95:.3g}, max {st.max:.3g}")
        ax.set_xlabel(xl)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("probability density (1/arcsec)")
    fig.suptitle(f"{res.controller}: error distribution for t >= {res.settle_s:g} s")
    fig.tight_layout()
    return fig


def plot_torque(res: SimResult):
    """Motor torques versus time against their limits (N m)."""
    import matplotlib.pyplot as plt

    from . import plots  # noqa: F401

    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    sat = res.saturated_fraction()
    for i, ax_name in enumerate(("azimuth", "elevation")):
        a = axes[i]
        a.plot(res.t, res.torque[i], lw=0.6, label="applied")
        lim = res.torque_limit[i]
        a.axhline(lim, color="r", ls="--", lw=1, label=f"limit ±{lim:g} N·m")
        a.axhline(-lim, color="r", ls="--", lw=1)
        a.set_ylabel(f"{ax_name} torque (N·m)")
        a.axvspan(res.t[0], res.settle_s, color="0.9", zorder=-1, label=f"settling ({res.settle_s:g} s)")
        a.set_title(f"{ax_name}: peak {res.torque_peak()[ax_name]:.4g} N·m and saturated "
                    f"{100 * sat[ax_name]:.2f} % of the time after {res.settle_s:g} s", fontsize=9)
        a.legend(fontsize=7, loc="upper right")
        a.grid(alpha=0.3)
    axes[1].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------
# switching terms off: the measured explanation of what limits the error
# --------------------------------------------------------------------------------------
TERMS = ("saturation", "sensor_noise", "delay", "resonance", "friction", "wind", "imbalance", "loads", "everything")
"""Terms :func:`without` can switch off, one at a time."""


def without(design: Design, term: str) -> Design:
    """A copy of ``design`` with one error term switched off (for the limiting-term study).

    ``saturation``: torque limits x1000; ``sensor_noise``: 40-bit encoders, noiseless and
    unbiased gyro, perfect INS; ``delay``: no measurement delay; ``resonance``: rigid
    mechanics; ``friction``: no dry (Coulomb, static) friction, viscous kept; ``wind``: no
    wind torque; ``imbalance``: no imbalance torque; ``loads``: friction, wind and imbalance
    together; ``everything``: all of the above (what is left is the response to the ship's
    motion and the reference itself).
    """
    import dataclasses as dc

    rep = dc.replace
    drv, loads = design.require("drive"), design.loads

    def drives(**kw):
        return rep(drv, azimuth=rep(drv.azimuth, **kw), elevation=rep(drv.elevation, **kw))

    def both(**kw):
        return rep(loads, azimuth=rep(loads.azimuth, **kw), elevation=rep(loads.elevation, **kw))

    if term == "saturation":
        big = dict(current_max_a=None)
        d2 = rep(
            drv,
            azimuth=rep(drv.azimuth, torque_max_nm=1000 * drv.azimuth.torque_max_nm, voltage_max_v=1e9, **big),
            elevation=rep(drv.elevation, torque_max_nm=1000 * drv.elevation.torque_max_nm, voltage_max_v=1e9, **big),
        )
        return rep(design, drive=d2)
    if term == "sensor_noise":
        ins0 = rep(design.ins, **{f.name: 0.0 for f in dc.fields(design.ins) if f.name.endswith("_arcsec")})
        return rep(design, drive=drives(encoder_bits=40, gyro_noise_deg_s_rthz=0.0, gyro_bias_deg_h=0.0), ins=ins0)
    if term == "delay":
        return rep(design, drive=drives(delay_s=0.0))
    if term == "resonance":
        return rep(design, drive=drives(mechanics="rigid"))
    if term == "friction":
        return rep(design, loads=both(dry_friction_nm=0.0, static_friction_nm=None))
    if term == "wind":
        return rep(design, loads=both(wind_amplitude_nm=0.0))
    if term == "imbalance":
        return rep(design, loads=both(imbalance_nm=0.0))
    if term == "loads":
        return without(without(without(design, "friction"), "wind"), "imbalance")
    if term == "everything":
        d2 = design
        for t in TERMS[:-2]:
            d2 = without(d2, t)
        return d2
    raise DesignError(f"term {term!r}: expected one of {', '.join(TERMS)}")


# --------------------------------------------------------------------------------------
# the simulator of a design
# --------------------------------------------------------------------------------------
def _single_target(design: Design):
    """The design's single-run target and a label: ``[target]`` if present, else the
    ``[simulation] target_az_deg/target_el_deg`` grid point (study-grid azimuth coordinate)."""

    if getattr(design, "target", None) is not None:
        from .targets import from_design as target_from_design

        tgt, _, _ = target_from_design(design)
        return tgt, getattr(tgt, "name", "") or "[target]"
    sim = design.simulation
    return grid_point_target(design, sim.target_az_deg, sim.target_el_deg)


def grid_point_target(design: Design, az_deg: float, el_deg: float):
    """A fixed earth target for a point given like the ``[study]`` grid (deg).

    The grid azimuth is the deck azimuth of the line of sight at rest (minus 90 deg with
    ``[study] azimuth_of = "elevation_axis"``), the earth azimuth ``heading + that``
    (as :func:`seadrive.targets.grid_targets`).
    """
    from .targets import FixedTarget

    st = design.study
    off = -90.0 if (st is not None and st.azimuth_of == "elevation_axis") else 0.0
    los_az = az_deg + off
    az_e = np.radians(los_az + design.ship.heading_deg)
    label = f"az {az_deg:g} deg, el {el_deg:g} deg"
    return FixedTarget(float(az_e), float(np.radians(el_deg)), name=label), label


class _SampledMotion:
    """A ship motion whose :meth:`sample` remembers its last time grid (the reference of every
    grid point samples the same measured motion on the same grid)."""

    def __init__(self, motion) -> None:
        self.motion = motion
        self._key = None
        self._state = None

    def sample(self, t):
        t = np.asarray(t, float)
        key = (t.size, float(t[0]) if t.size else 0.0, float(t[-1]) if t.size else 0.0)
        if key != self._key:
            self._state = _sample_uniform(self.motion, t)
            self._key = key
        return self._state

    def __getattr__(self, name):
        return getattr(self.motion, name)


def _derivative_series(h, k: int, t0: float):
    """The ``k``-th time derivative of a Harmonics series, as a Harmonics series, with the time
    origin moved to ``t0``: ``d^k/dt^k a sin(w t + p) = a w^k sin(w t + p + k pi/2)``."""
    from .ship import Harmonics

    return Harmonics(h.amplitude * h.omega**k, h.omega, h.phase + h.omega * t0 + k * np.pi / 2,
                     offset=h.offset if k == 0 else 0.0)


def _sample_uniform(motion, t):
    """``motion.sample(t)`` for a uniform grid by :func:`series_on_grid` (exact to rounding);
    any other grid falls back to ``motion.sample``."""
    from .ship import ShipState

    n = t.size
    if n < 3:
        return motion.sample(t)
    dt = (t[-1] - t[0]) / (n - 1)
    if not np.allclose(np.diff(t), dt, rtol=0, atol=1e-9 * max(dt, 1e-300)):
        return motion.sample(t)

    def ev(h):
        return [series_on_grid(_derivative_series(h, k, float(t[0])), dt, n) for k in range(3)]

    rot = [ev(h) for h in (motion.roll, motion.pitch, motion.yaw)]
    tra = [ev(h) for h in (motion.surge, motion.sway, motion.heave)]
    return ShipState.from_series(t, rot, tra)


#: Modules that only register other controllers: their code is not on a cascade's synthesis path.
_REGISTRANTS = ("seadrive.mpc", "seadrive.nmpc")


def _code_digest(modules: list[str]) -> str:
    """SHA-256 of the source files of ``modules`` (seadrive modules) and of the numerical
    libraries' versions."""
    import sys
    from importlib.metadata import PackageNotFoundError, version

    h = hashlib.sha256()
    for name in modules:
        f = getattr(sys.modules.get(name), "__file__", None)
        h.update(name.encode() + (Path(f).read_bytes() if f else b"?"))
    for dist in ("control", "casadi", "numpy", "scipy"):
        try:
            h.update(f"{dist}={version(dist)}".encode())
        except PackageNotFoundError:
            h.update(f"{dist}=?".encode())
    return h.hexdigest()


def cached_controller(design: Design, name: str):
    """:func:`seadrive.controllers.make_controller`, the synthesised
    :class:`~seadrive.controllers.SymbolicController` kept under :func:`cache_dir` (pickled,
    under the SHA-256 of the design's full ``repr`` and the name, with a digest of the
    source of every seadrive module loaded when it was synthesised and of the numerical
    libraries' versions: a change to any of them synthesises again).

    The cascade synthesis takes seconds (it dominates the limiting-term study's nine
    variants); the same design with the same code gives the same controller, so a re-run
    reads it back (the restored controller's CasADi update is the same function, the compiled
    loop the same library). Controllers that are not symbolic (MPC) are built every time, with
    the cached cascade as their fallback.
    """
    import pickle
    import sys

    from .controllers import SymbolicController, make_controller

    key = hashlib.sha256(repr((design, name)).encode()).hexdigest()[:24]
    path = cache_dir() / f"controller_{key}.pkl"
    try:
        modules, digest, ctl = pickle.loads(path.read_bytes())
        if isinstance(ctl, SymbolicController) and _code_digest(modules) == digest:
            return ctl
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError, TypeError, ValueError):
        pass
    if name in ("mpc", "nmpc"):  # built every time, but their fallback cascade comes from the cache
        try:
            fallback = cached_controller(design, "cascade")
        except DesignError:  # no classical design to fall back on: the MPC's saturated LQ law
            fallback = None
        return make_controller(design, name, fallback=fallback)
    ctl = make_controller(design, name)
    if isinstance(ctl, SymbolicController):
        modules = sorted(m for m in list(sys.modules) if m.startswith("seadrive.") and m not in _REGISTRANTS)
        try:
            data = pickle.dumps((modules, _code_digest(modules), ctl))
        except (pickle.PicklingError, TypeError, AttributeError):
            return ctl
        try:
            with tempfile.NamedTemporaryFile(dir=path.parent, delete=False, suffix=".tmp") as f:
                f.write(data)
            os.replace(f.name, path)  # atomic: a concurrent reader sees the whole file or none
        except OSError:  # a cache that cannot be written costs the next run time, not this one
            pass
    return ctl


class Simulator:
    """The closed loop of one design and controller, built (and compiled) once, run many times.

    Parameters
    ----------
    design
        A design with ``[mount]``, ``[ship]``, ``[loads]``, ``[drive]``.
    controller
        A name known to :func:`seadrive.controllers.make_controller` (default
        ``[controller] default`` or ``"cascade"``), or a :class:`Controller` instance.
    variable_inertia
        Plant with ``J_az(el)`` (default ``[simulation] variable_inertia``).
    friction
        Plant friction model (see :class:`seadrive.plant.NonlinearPlant`).
    substeps, backend
        Override ``[simulation] substeps`` / ``backend``.
    """

    def __init__(
        self,
        design: Design,
        controller=None,
        *,
        variable_inertia: bool | None = None,
        friction: str = "stribeck",
        substeps: int | None = None,
        backend: Backend | None = None,
    ) -> None:
        from .controllers import Controller, SymbolicController
        from .plant import NonlinearPlant
        from .sensors import SensorSpec

        sim = design.simulation
        self.design = design
        self.variable_inertia = sim.variable_inertia if variable_inertia is None else variable_inertia
        self.substeps = sim.substeps if substeps is None else substeps
        self.backend: Backend = sim.backend if backend is None else backend
        self.sensors = SensorSpec.from_design(design)
        self.plant = NonlinearPlant(design, variable_inertia=self.variable_inertia, friction=friction)
        if isinstance(controller, Controller):
            self.controller = controller
        else:
            if controller is None:
                ctl = getattr(design, "controller", None)
                controller = ctl.default if ctl is not None else "cascade"
            self.controller = cached_controller(design, controller)
        self.name = getattr(self.controller, "name", str(controller))
        dt = self.sensors.dt
        if abs(getattr(self.controller, "dt", dt) - dt) > 1e-12 * dt:
            raise DesignError(
                f"controller {self.name!r} runs at dt = {self.controller.dt:g} s: expected the drive period {dt:g} s"
            )
        drv = design.require("drive")
        self.torque_limit = (drv.azimuth.torque_max_nm, drv.elevation.torque_max_nm)
        self.symbolic = isinstance(self.controller, SymbolicController)
        if self.symbolic:
            ctrl_fn = self.controller.symbolic()
        else:
            y = ca.SX.sym("y", 11)
            ctrl_fn = ca.Function("none", [ca.SX.sym("c", 0), y], [ca.SX(0, 1), ca.SX.zeros(2)])
        self.spec = LoopSpec(
            f=self.plant.f,
            encoder=self.plant.encoder,
            ctrl=ctrl_fn,
            dt=dt,
            substeps=self.substeps,
            delay_samples=self.sensors.delay_samples,
            encoder_step=self.sensors.encoder_step,
            torque_limit=self.torque_limit,
        )
        self._fn = period_function(self.spec)
        self._lib = None
        if self.backend in ("auto", "c"):
            try:  # the whole loop, or for a Python-stepped controller the plant's hold driver
                self._lib = compile_rollout(self._fn, n_ext=self.spec.n_ext) if self.symbolic else compile_hold(self.spec)
            except RuntimeError as exc:
                if self.backend == "c":
                    raise
                warnings.warn(f"{exc}; the closed loop runs in the CasADi VM", RuntimeWarning, stacklevel=2)

    # ----------------------------------------------------------------------------------
    def sea(self, duration_s: float | None = None, seed: int | None = None) -> dict:
        """The target-independent inputs of a run (cached): time grid, ship motion, wind, the
        plant's ``w``, the gyro readings, the INS-measured motion.

        The ship motion is :func:`seadrive.sea.ship_motion` (harmonic ``[ship]``, or an
        irregular ``[sea]`` realisation). ``seed`` (default ``[simulation] seed``) seeds the
        sensors; given explicitly it also seeds the irregular sea (else ``[sea] seed``).
        """
        from .disturbances import axis_wind
        from .plant import exogenous
        from .sea import ship_motion
        from .sensors import delay

        d = self.design
        sim = d.simulation
        duration = sim.duration_s if duration_s is None else duration_s
        sea_seed = seed
        seed = sim.seed if seed is None else seed
        key = (float(duration), int(seed), sea_seed)
        cache = self.__dict__.setdefault("_sea", {})
        if key in cache:
            return cache[key]
        dt = self.sensors.dt
        n = int(round(duration / dt))
        t = np.arange(n + 1) * dt
        motion = ship_motion(d, sea_seed)
        state = _sample_uniform(motion, t)
        winds = []
        for ax in ("azimuth", "elevation"):
            winds.append(series_on_grid(axis_wind(getattr(d.loads, ax)), dt, n + 1))
        w = exogenous(d, state, winds[0], winds[1])
        # the INS: the reference is computed from the measured attitude (true + error)
        meas = _SampledMotion(measured_motion(motion, ins_error(d.ins, duration, seed, d.ship.latitude_deg)))
        heading = np.radians(d.ship.heading_deg)
        euler_true = state.euler[:, :-1].copy()
        euler_true[2] += heading
        # the gyro: true body rates + bias + white noise (seeded), delayed like the encoders
        omega = state.body_rates()[0][:, :-1]
        gyro = delay(self.sensors.gyro(omega, seed + 7919), self.sensors.delay_samples, axis=1)
        out = {"t": t, "n": n, "motion": motion, "state": state, "w": w, "gyro": gyro, "meas": meas,
               "euler": euler_true, "heading": heading}
        cache.clear()
        cache[key] = out
        return out

    def inputs(self, target, duration_s: float | None = None, seed: int | None = None) -> dict:
        """Exogenous inputs of a run on the controller grid: everything but the loop itself.

        Returns the :meth:`sea` dict plus the reference (from the measured attitude), the
        controller's ``y_ext`` ``(n, 9)``, the measured attitude and the target's true
        earth-frame direction from the mount.
        """
        from .kinematics import frame_series, mount_displacement, reference

        d = self.design
        sea = self.sea(duration_s, seed)
        t = sea["t"][:-1]
        track = target.track(t, d.ship)
        if "frames" not in sea:  # the measured attitude's frames: the same for every target
            st = sea["meas"].sample(t)
            sea["frames"] = frame_series(st.euler, st.euler_rate, st.euler_accel,
                                         math.radians(d.ship.heading_deg), d.mount)
        ref = reference(d, track, t, motion=sea["meas"], frames=sea["frames"])
        euler_meas = np.array(ref.euler, float)
        euler_meas[2] += sea["heading"]
        y_ext = np.column_stack(
            [sea["gyro"].T, ref.az, ref.el, ref.az_rate, ref.el_rate, ref.az_accel, ref.el_accel]
        )
        # the target's TRUE line of sight from the mount (finite range: minus the mount's
        # true displacement by heave/surge/sway and the lever arm)
        u = track.los
        if track.finite:
            u = u - mount_displacement(sea["motion"].sample(t), d.mount, sea["heading"])[0]
        taz = np.arctan2(u[1], u[0])
        tel = np.arctan2(-u[2], np.hypot(u[0], u[1]))
        return {**sea, "ref": ref, "y_ext": y_ext, "euler_meas": euler_meas, "target_az": taz, "target_el": tel}

    def run(self, target=None, *, duration_s: float | None = None, seed: int | None = None, label: str = "") -> SimResult:
        """Simulate one target (default: the design's single-run target)."""
        import time

        from .metrics import pointing_errors

        if target is None:
            target, label = _single_target(self.design)
        t_start = time.perf_counter()
        inp = self.inputs(target, duration_s, seed)
        t_inputs = time.perf_counter() - t_start
        ref = inp["ref"]
        x0 = self.plant.x0(float(ref.az[0]), float(ref.el[0]), float(ref.az_rate[0]), float(ref.el_rate[0]))
        t1 = time.perf_counter()
        if self.symbolic:
            self.controller.reset()
            c0 = np.asarray(self.controller.x0(), float)
            ro = rollout(self.spec, x0, c0, inp["w"], inp["y_ext"], fn=self._fn, lib=self._lib,
                         backend="c" if self._lib is not None else "vm")
        else:
            prep = getattr(self.controller, "prepare", None)
            if prep is not None:
                prep(ref)
            ro = rollout_python(self.spec, self.controller, x0, inp["w"], inp["y_ext"], lib=self._lib)
        t_loop = time.perf_counter() - t1
        ia, ie = self.plant.index("az"), self.plant.index("el")
        az, el = ro.x[:, ia], ro.x[:, ie]
        sim = self.design.simulation
        errs = pointing_errors(
            ro.t, ref.az, ref.el, az, el, sim.settle_s,
            target_az=inp["target_az"], target_el=inp["target_el"], euler=inp["euler"], mount=self.design.mount,
        )
        return SimResult(
            controller=self.name,
            t=ro.t,
            target_az=np.broadcast_to(inp["target_az"], ro.t.shape).astype(float),
            target_el=np.broadcast_to(inp["target_el"], ro.t.shape).astype(float),
            euler=inp["euler"],
            euler_meas=inp["euler_meas"],
            ref_az=np.asarray(ref.az, float),
            ref_el=np.asarray(ref.el, float),
            az=az,
            el=el,
            torque=ro.u.T.copy(),
            torque_cmd=ro.u_cmd.T.copy(),
            torque_limit=self.torque_limit,
            errors=errs,
            info={
                "design": self.design.name,
                "target": label,
                "backend": ro.backend,
                "substeps": self.substeps,
                "rk4_step_s": self.spec.dt / self.substeps,
                "variable_inertia": self.variable_inertia,
                "inputs_s": t_inputs,
                "loop_s": t_loop,
            },
        )


# --------------------------------------------------------------------------------------
# jobs (the CLI's `seadrive simulate`, reused by the report)
# --------------------------------------------------------------------------------------
GOAL_RMS_ARCSEC = 1.0
GOAL_MAX_ARCSEC = 5.0
SINGLE_FILES = ["simulate.json", "timeseries.csv", "simulate_errors.png", "simulate_histogram.png",
                "simulate_torque.png"]
GRID_FILES = ["simulate_grid.json", "simulate_grid_los_rms.png", "simulate_grid_los_max.png"]
COMPARE_FILES = ["compare_inertia.json", "compare_inertia.png"]
LIMITS_FILES = ["simulate_limits.json"]


def meets_goal(stats: dict) -> bool:
    """``los`` RMS <= 1 arcsec and max <= 5 arcsec (the issue's goal)."""
    return stats["rms"] <= GOAL_RMS_ARCSEC and stats["max"] <= GOAL_MAX_ARCSEC


def _summary_lines(res: SimResult) -> list[str]:
    d = res.to_dict()
    pe = d["pointing_error_arcsec"]
    lines = [
        f"closed loop {res.info.get('design')}: controller {res.controller}, target {res.info.get('target')}, "
        f"{res.t[-1] + res.t[1]:g} s at {1 / res.t[1]:g} Hz, RK4 h = {1e6 * res.info['rk4_step_s']:.4g} us "
        f"({res.info['substeps']} per sample), {res.info['backend']} backend, "
        f"J_az {'variable' if res.info['variable_inertia'] else 'constant'}",
        f"pointing error (arcsec) after the settling window t >= {res.settle_s:g} s:",
        f"  {'':<10}{'RMS':>10}{'p95':>10}{'max':>10}",
    ]
    for k, v in pe.items():
        lines.append(f"  {k:<10}{v['rms']:10.4g}{v['p95']:10.4g}{v['max']:10.4g}")
    tp, sf = d["torque_peak_nm"], d["saturated_fraction"]
    lines.append(
        f"torque peak az {tp['azimuth']:.4g} / el {tp['elevation']:.4g} N·m (limits {res.torque_limit[0]:g} / "
        f"{res.torque_limit[1]:g}); saturated az {100 * sf['azimuth']:.2f} % / el {100 * sf['elevation']:.2f} %"
    )
    ok = meets_goal(pe["los"])
    lines.append(
        f"goal los RMS <= {GOAL_RMS_ARCSEC:g} and max <= {GOAL_MAX_ARCSEC:g} arcsec: {'MET' if ok else 'NOT met'}"
    )
    return lines


#: Share of the samples after ``settle_s`` whose torque command may reach the limit before a
#: single run calls the drive too weak for its target.
SATURATION_LIMIT = 0.05


def job_single(design: Design, folder: Path, *, controller=None, quiet: bool = False, limits: bool | None = None,
               allow_saturation: bool = False) -> dict:
    """One run: ``simulate.json``, ``timeseries.csv``, three figures; the limiting-term study
    (:func:`job_limits`) when the goal is not met (or ``limits=True``).

    A drive too weak for the target (its torque command at the limit for more than
    :data:`SATURATION_LIMIT` of the run after ``settle_s``) raises :class:`DesignError` naming
    the ``[drive.<axis>] torque_max_nm`` key, after the results are written, unless
    ``allow_saturation``.
    """
    from .outputs import save_figure, write_json, write_text

    sim = Simulator(design, controller)
    res = sim.run()
    doc = res.to_dict()
    stats = getattr(sim.controller, "stats", None)  # an MPC's solve statistics
    if stats is not None and hasattr(stats, "to_dict"):
        doc["controller_stats"] = stats.to_dict()
    files = [
        write_json(folder / "simulate.json", doc),
        write_text(folder / "timeseries.csv", res.timeseries_csv()),
        save_figure(plot_errors(res), folder / "simulate_errors.png"),
        save_figure(plot_histogram(res), folder / "simulate_histogram.png"),
        save_figure(plot_torque(res), folder / "simulate_torque.png"),
    ]
    lines = _summary_lines(res)
    if "controller_stats" in doc:
        cs = doc["controller_stats"]
        lines.append(
            f"{res.controller}: {cs['solves']} solves, per step median {cs['median_us']:.0f} us, p99 {cs['p99_us']:.0f} us "
            f"(incl. the Python side), {cs['failures']} failed, {cs.get('early', 0)} stopped early (applied), "
            f"{cs['fallback']} fallback steps"
        )
    out = {"result": res, "files": files}
    if not quiet:
        print("\n".join(lines))
    sat = res.saturated_fraction()
    weak = [ax for ax in ("azimuth", "elevation") if sat[ax] > SATURATION_LIMIT]
    if weak and not allow_saturation:
        ax = weak[0]
        i = 0 if ax == "azimuth" else 1
        keep = res.t >= res.settle_s - 1e-12
        need = float(np.max(np.abs(res.torque_cmd[i, keep])))
        raise DesignError(
            f"{design.source}: [drive.{ax}] torque_max_nm = {res.torque_limit[i]:g}: the command sits at the limit "
            f"{100 * sat[ax]:.0f} % of the run and asks up to {need:.0f} N*m: expected a drive strong enough for "
            f"the target (results written to {folder}; --allow-saturation accepts them)"
        )
    goal = meets_goal(res.to_dict()["pointing_error_arcsec"]["los"])
    if limits or (limits is None and not goal):
        lim = job_limits(design, folder, controller=controller, quiet=quiet, baseline=res)
        out["limits"] = lim
        files += lim["files"]
    return out


def _limit_row(design: Design, controller, term: str, point: tuple[float, float] | None) -> dict:
    """The run of the limiting-term study with ``term`` off: ``los`` RMS and max (arcsec) and the
    saturated fractions, or ``{"error": ...}`` when the variant is bad input."""
    try:
        d2 = without(design, term)
        tg, lab = (None, "") if point is None else grid_point_target(d2, *point)
        r = Simulator(d2, controller).run(tg, label=lab)
    except DesignError as exc:
        return {"error": str(exc)}
    s = r.errors.stats["los"]
    return {"los_rms_arcsec": s.rms, "los_max_arcsec": s.max, "saturated_fraction": r.saturated_fraction()}


def job_limits(design: Design, folder: Path, *, controller=None, quiet: bool = False, baseline: SimResult | None = None,
               terms: tuple[str, ...] = TERMS, point: tuple[float, float] | None = None,
               filename: str = "simulate_limits.json", workers: int | None = None) -> dict:
    """What limits the error, measured: the single run repeated with each term switched off.

    Writes ``filename`` (``simulate_limits.json``; the grid's: ``simulate_grid_limits.json``): per term the ``los`` RMS and max (arcsec) without it and
    the factor by which removing it reduces the RMS; the term with the largest factor is the
    limit. The terms run in parallel processes (``workers``, default ``[simulation]
    workers``, else one per core) when the controller is given by name.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from .outputs import write_json

    workers = workers or design.simulation.workers or os.cpu_count() or 1
    parallel = workers > 1 and len(terms) > 1 and (controller is None or isinstance(controller, str)) \
        and "fork" in mp.get_all_start_methods()
    ex = ProcessPoolExecutor(max_workers=min(workers, len(terms)), mp_context=mp.get_context("fork")) \
        if parallel else None
    try:
        futs = {t: ex.submit(_limit_row, design, controller, t, point) for t in terms} if ex is not None else {}
        if baseline is None:  # meanwhile, in this process
            tg, lab = (None, "") if point is None else grid_point_target(design, *point)
            baseline = Simulator(design, controller).run(tg, label=lab)
        found = {t: (futs[t].result() if ex is not None else _limit_row(design, controller, t, point)) for t in terms}
    finally:
        if ex is not None:
            ex.shutdown(cancel_futures=True)
    base = baseline.errors.stats["los"]
    rows = {}
    for term, row in found.items():
        if "error" in row:
            rows[term] = row
            continue
        rms, mx = row["los_rms_arcsec"], row["los_max_arcsec"]
        rows[term] = {
            "los_rms_arcsec": rms,
            "los_max_arcsec": mx,
            "rms_reduction_factor": base.rms / rms if rms > 0 else float("inf"),
            "max_reduction_factor": base.max / mx if mx > 0 else float("inf"),
            "saturated_fraction": row["saturated_fraction"],
        }
    ok = {k: v for k, v in rows.items() if "error" not in v and k not in ("loads", "everything")}
    limit = max(ok, key=lambda k: ok[k]["rms_reduction_factor"]) if ok else None
    limit_max = max(ok, key=lambda k: ok[k]["max_reduction_factor"]) if ok else None
    doc = {
        "controller": baseline.controller,
        "target": baseline.info.get("target"),
        "settle_s": baseline.settle_s,
        "baseline": {"los_rms_arcsec": base.rms, "los_max_arcsec": base.max},
        "without": rows,
        "limiting_term_rms": limit,
        "limiting_term_max": limit_max,
        "method": "each term switched off alone (seadrive.simulate.without), same sea, seed and target",
    }
    files = [write_json(folder / filename, doc)]
    if not quiet:
        print(f"what limits los (measured: the run repeated with one term off; baseline RMS {base.rms:.4g}, "
              f"max {base.max:.4g} arcsec):")
        print(f"  {'term off':<14}{'RMS':>10}{'max':>10}{'RMS gain':>10}{'max gain':>10}")
        for k, v in rows.items():
            if "error" in v:
                print(f"  {k:<14} failed: {v['error']}")
            else:
                print(f"  {k:<14}{v['los_rms_arcsec']:10.4g}{v['los_max_arcsec']:10.4g}"
                      f"{v['rms_reduction_factor']:10.3g}{v['max_reduction_factor']:10.3g}")
        print(f"  limiting term: {limit} (RMS), {limit_max} (max)")
    return {"doc": doc, "files": files}


# --------------------------------------------------------------------------------------
# the study grid, in parallel, resumable
# --------------------------------------------------------------------------------------
_WORKER: dict = {}


def _point_doc(sim: Simulator, az_deg: float, el_deg: float) -> dict:
    tgt, label = grid_point_target(sim.design, az_deg, el_deg)
    r = sim.run(tgt, label=label)
    doc = r.to_dict()
    doc["az_deg"], doc["el_deg"] = az_deg, el_deg
    doc["loop_s"] = r.info["loop_s"]
    stats = getattr(sim.controller, "stats", None)  # e.g. the MPC's solves, failures, fallback
    if hasattr(stats, "to_dict"):
        doc["controller_stats"] = stats.to_dict()
    return doc


def _in_fork(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` in a forked child of this process; its result (or exception) comes back
    pickled through a pipe. The child starts from this process' objects as they are now and
    whatever it changes dies with it."""
    import pickle

    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover (the child; coverage does not follow it)
        code = 0
        try:
            os.close(r)
            try:
                data = pickle.dumps((True, fn(*args, **kwargs)))
            except BaseException as exc:  # noqa: BLE001 (handed to the parent)
                try:
                    data = pickle.dumps((False, exc))
                except Exception:  # noqa: BLE001
                    data = pickle.dumps((False, RuntimeError(repr(exc))))
            with os.fdopen(w, "wb") as f:
                f.write(data)
        except BaseException:  # noqa: BLE001
            code = 1
        finally:
            os._exit(code)
    os.close(w)
    with os.fdopen(r, "rb") as f:
        data = f.read()
    _, status = os.waitpid(pid, 0)
    if not data:
        raise RuntimeError(f"grid point process {pid} died (wait status {status})")
    ok, val = pickle.loads(data)
    if not ok:
        raise val
    return val


def _grid_point(sim: Simulator, az_deg: float, el_deg: float) -> dict:
    """One grid point. A controller stepped from Python runs it in a fork of the process holding
    the never-run controller: every point starts from the same controller state whichever
    points its process ran before (``reset()`` of a controller need not restore everything,
    e.g. the adapted step size of a QP solver), so the grid equals single runs bit for bit."""
    if not sim.symbolic and hasattr(os, "fork"):
        return _in_fork(_point_doc, sim, az_deg, el_deg)
    return _point_doc(sim, az_deg, el_deg)


def _grid_worker(az_deg: float, el_deg: float) -> dict:
    sim = _WORKER.get("sim")
    if sim is None:  # spawned worker: build once per process
        sim = _WORKER["sim"] = Simulator(_WORKER["design"], _WORKER["controller"],
                                         variable_inertia=_WORKER["variable_inertia"])
    return _grid_point(sim, az_deg, el_deg)


def _grid_init(design: Design, controller, variable_inertia) -> None:
    _WORKER.update(design=design, controller=controller, variable_inertia=variable_inertia)


#: the modules a closed-loop result depends on: a stored grid point computed by other code
#: (an edited or updated seadrive) is not reused
_LOOP_MODULES = ("config", "ship", "sea", "disturbances", "kinematics", "targets", "plant", "sensors",
                 "controllers", "design", "mpc", "nmpc", "simulate", "metrics")


def _design_key(design: Design, controller, variable_inertia) -> str:
    h = hashlib.sha256(repr((design, controller, variable_inertia)).encode())
    pkg = Path(__file__).resolve().parent
    for m in _LOOP_MODULES:
        f = pkg / f"{m}.py"
        h.update(m.encode() + (f.read_bytes() if f.exists() else b"?"))
    h.update(_code_digest([]).encode())  # the numerical libraries' versions
    return h.hexdigest()[:16]


def run_grid(design: Design, folder: Path, *, controller=None, variable_inertia: bool | None = None,
             workers: int | None = None, quiet: bool = False, keep: dict | None = None) -> dict:
    """Every point of the ``[study]`` grid, in parallel processes, resumable.

    Each finished point is stored at once in ``simulate_grid_points/<controller>/`` (with a
    key of the design and settings); a re-run skips the points already there. ``keep``: a
    dict that receives the (never-run) :class:`Simulator` under ``"sim"``.

    Returns
    -------
    dict
        ``simulate_grid.json`` document: ``grid``, then per error kind ``rms`` and ``max``
        maps ``[el][az]`` (arcsec), torque peaks and saturated fractions.
    """
    import json
    import multiprocessing as mp
    import time
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from .outputs import write_json

    st = design.require("study")
    az_list = list(st.az_deg.values())
    el_list = list(st.el_deg.values())
    sim0 = Simulator(design, controller, variable_inertia=variable_inertia)
    name = sim0.name
    key = _design_key(design, name, sim0.variable_inertia)
    pdir = folder / "simulate_grid_points" / f"{name}_{'varJ' if sim0.variable_inertia else 'constJ'}"
    pdir.mkdir(parents=True, exist_ok=True)

    def path(a, e):
        return pdir / f"az{a:g}_el{e:g}.json"

    done: dict[tuple[float, float], dict] = {}
    todo = []
    for e in el_list:
        for a in az_list:
            p = path(a, e)
            if p.exists():
                try:
                    doc = json.loads(p.read_text())
                    if doc.get("key") == key:
                        done[(a, e)] = doc
                        continue
                except (OSError, ValueError):
                    pass
            todo.append((a, e))
    n_cpu = os.cpu_count() or 1
    workers = workers or design.simulation.workers or n_cpu
    t0 = time.perf_counter()
    if not quiet and done:
        print(f"grid: {len(done)} of {len(az_list) * len(el_list)} points already done in {pdir}, resuming")
    bar = None
    if not quiet:
        try:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), desc=f"grid {name}", unit="pt", disable=None)
        except ImportError:  # pragma: no cover
            bar = None

    def store(a, e, doc):
        doc["key"] = key
        write_json(path(a, e), doc)
        done[(a, e)] = doc
        if bar is not None:
            bar.update(1)

    if workers <= 1 or len(todo) <= 1:
        for a, e in todo:
            store(a, e, _grid_point(sim0, a, e))
    else:
        methods = mp.get_all_start_methods()
        ctx = mp.get_context("fork" if "fork" in methods else "spawn")
        _WORKER.clear()
        if ctx.get_start_method() == "fork":
            _WORKER["sim"] = sim0  # inherited by the forked workers: no rebuild, no recompilation
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_grid_init,
                                 initargs=(design, controller if isinstance(controller, str) else name,
                                           sim0.variable_inertia)) as ex:
            futs = {ex.submit(_grid_worker, a, e): (a, e) for a, e in todo}
            for fut in as_completed(futs):
                a, e = futs[fut]
                store(a, e, fut.result())
        _WORKER.clear()
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t0

    def grid_of(f):
        return [[f(done[(a, e)]) for a in az_list] for e in el_list]

    kinds = ("los", "total_los", "azimuth", "elevation")
    doc = {
        "controller": name,
        "variable_inertia": sim0.variable_inertia,
        "settle_s": design.simulation.settle_s,
        "grid": {"az_deg": az_list, "el_deg": el_list, "azimuth_of": st.azimuth_of},
        "pointing_error_arcsec": {
            k: {s: grid_of(lambda d, k=k, s=s: d["pointing_error_arcsec"][k][s]) for s in ("rms", "p95", "max")}
            for k in kinds
        },
        "torque_peak_nm": {ax: grid_of(lambda d, ax=ax: d["torque_peak_nm"][ax]) for ax in ("azimuth", "elevation")},
        "saturated_fraction": {ax: grid_of(lambda d, ax=ax: d["saturated_fraction"][ax])
                               for ax in ("azimuth", "elevation")},
        "goal_met": grid_of(lambda d: meets_goal(d["pointing_error_arcsec"]["los"])),
        "wall_s": wall,
        "workers": workers,
    }
    if keep is not None:
        keep["sim"] = sim0
    return doc


def job_grid(design: Design, folder: Path, *, controller=None, workers: int | None = None, quiet: bool = False,
             limits: bool | None = None) -> dict:
    """``seadrive simulate --grid``: :func:`run_grid`, ``simulate_grid.json`` and two maps; when
    the goal is missed somewhere (or ``limits=True``), the limiting-term study
    (:func:`job_limits`) at the grid point of the largest ``los`` RMS."""
    from . import plots
    from .outputs import save_figure, write_json

    keep: dict = {}
    doc = run_grid(design, folder, controller=controller, workers=workers, quiet=quiet, keep=keep)
    st = design.require("study")
    az_label = "EL-axis azimuth from bow (deg)" if st.azimuth_of == "elevation_axis" else "LOS azimuth from bow (deg)"
    files = [write_json(folder / "simulate_grid.json", doc)]
    pe = doc["pointing_error_arcsec"]["los"]
    for stat, goal in (("rms", GOAL_RMS_ARCSEC), ("max", GOAL_MAX_ARCSEC)):
        fig = plots.grid_map(
            doc["grid"]["az_deg"], doc["grid"]["el_deg"], np.array(pe[stat]),
            title=f"{design.name}, {doc['controller']}: drive LOS error {stat.upper()} (arcsec), "
                  f"t >= {doc['settle_s']:g} s; red: goal {goal:g}",
            zlabel=f"los {stat} (arcsec)", az_label=az_label, el_label="elevation (deg)",
            contours=(goal,), fmt="{:.2g}",
        )
        files.append(save_figure(fig, folder / f"simulate_grid_los_{stat}.png"))
    if not quiet:
        rms, mx = np.array(pe["rms"]), np.array(pe["max"])
        met = np.array(doc["goal_met"])
        i = np.unravel_index(np.argmax(rms), rms.shape)
        j = np.unravel_index(np.argmax(mx), mx.shape)
        print(f"grid {design.name}, {doc['controller']}: {rms.size} points in {doc['wall_s']:.1f} s on "
              f"{doc['workers']} processes")
        print(f"  los RMS {rms.min():.3g} .. {rms.max():.3g} arcsec (worst at az {doc['grid']['az_deg'][i[1]]:g}, "
              f"el {doc['grid']['el_deg'][i[0]]:g}); max up to {mx.max():.3g} (az {doc['grid']['az_deg'][j[1]]:g}, "
              f"el {doc['grid']['el_deg'][j[0]]:g})")
        print(f"  goal (RMS <= {GOAL_RMS_ARCSEC:g}, max <= {GOAL_MAX_ARCSEC:g}) met at {int(met.sum())} of "
              f"{met.size} points")
    out = {"doc": doc, "files": files}
    if limits or (limits is None and not all(all(r) for r in doc["goal_met"])):
        rms = np.array(pe["rms"])
        i, j = np.unravel_index(np.argmax(rms), rms.shape)
        pt = (float(doc["grid"]["az_deg"][j]), float(doc["grid"]["el_deg"][i]))
        if not quiet:
            print(f"  limiting-term study at the worst point az {pt[0]:g}, el {pt[1]:g} deg:")
        sim0 = keep["sim"]  # the grid's simulator: no second synthesis for the baseline
        tg, lab = grid_point_target(design, *pt)
        base = sim0.run(tg, label=lab) if sim0.symbolic else _in_fork(sim0.run, tg, label=lab)
        lim = job_limits(design, folder, controller=controller, quiet=quiet, point=pt, baseline=base,
                         filename="simulate_grid_limits.json", workers=workers)
        out["limits"] = lim
        files += lim["files"]
    return out


# --------------------------------------------------------------------------------------
# constant versus variable inertia
# --------------------------------------------------------------------------------------
def inertia_cases(design: Design) -> list[tuple[str, str, bool]]:
    """The comparison's cases: ``(label, controller name, variable-J plant)``.

    Baseline: the constant-J plant with the constant-J design (``cascade_constant``); then the
    variable-J plant with (a) the constant-J design, (b) the elevation-scheduled design
    (``cascade_scheduled``), (c) MPC when registered.
    """
    from .controllers import available_controllers

    cases = [
        ("constant-J plant, constant-J design (baseline)", "cascade_constant", False),
        ("variable-J plant, constant-J design", "cascade_constant", True),
        ("variable-J plant, scheduled design", "cascade_scheduled", True),
    ]
    if "mpc" in available_controllers():
        cases.append(("variable-J plant, MPC", "mpc", True))
    return cases


def job_compare_inertia(design: Design, folder: Path, *, quiet: bool = False, el_deg: tuple[float, ...] | None = None) -> dict:
    """Constant versus variable inertia: one table (``compare_inertia.json``) and one figure.

    Same sea, seed and target azimuth for every case, at the elevations ``el_deg`` (default:
    0, 30, 60, 75 and the single-run target's).
    """
    import matplotlib.pyplot as plt

    from . import plots  # noqa: F401
    from .outputs import save_figure, write_json

    sim_cfg = design.simulation
    if el_deg is None:
        el_deg = tuple(sorted({0.0, 30.0, 60.0, 75.0, float(sim_cfg.target_el_deg)}))
    az = float(sim_cfg.target_az_deg)
    rows = []
    for label, ctrl, var in inertia_cases(design):
        d = design
        sim = Simulator(d, ctrl, variable_inertia=var)
        per_el = []
        for e in el_deg:
            tgt, tl = grid_point_target(d, az, e)
            r = sim.run(tgt, label=tl)
            st = r.errors.stats
            per_el.append({"el_deg": e, "los_rms_arcsec": st["los"].rms, "los_max_arcsec": st["los"].max,
                           "azimuth_rms_arcsec": st["azimuth"].rms, "azimuth_max_arcsec": st["azimuth"].max,
                           "elevation_rms_arcsec": st["elevation"].rms, "elevation_max_arcsec": st["elevation"].max,
                           "torque_peak_nm": r.torque_peak(), "saturated_fraction": r.saturated_fraction()})
        rows.append({"case": label, "controller": ctrl, "variable_inertia_plant": var, "results": per_el})
    doc = {"target_az_deg": az, "el_deg": list(el_deg), "settle_s": sim_cfg.settle_s,
           "duration_s": sim_cfg.duration_s, "cases": rows,
           "inertia_kg_m2": {"el0": design.mount.azimuth.inertia_el0, "el90": design.mount.azimuth.j90}}
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    panels = (("los", "drive LOS error", GOAL_RMS_ARCSEC), ("azimuth", "azimuth error (on sky)", None),
              ("elevation", "elevation error", None))
    for k, (key, title, goal) in enumerate(panels):
        a = ax[k]
        for i, row in enumerate(rows):
            e = [p["el_deg"] for p in row["results"]]
            a.plot(e, [p[f"{key}_rms_arcsec"] for p in row["results"]], "o-", color=f"C{i}",
                   label=f"{row['case']}: RMS")
            a.plot(e, [p[f"{key}_max_arcsec"] for p in row["results"]], "s--", color=f"C{i}", alpha=0.6,
                   label=f"{row['case']}: max")
        if goal is not None:
            a.axhline(GOAL_RMS_ARCSEC, color="k", lw=1, ls=":", label=f"goal RMS {GOAL_RMS_ARCSEC:g}")
            a.axhline(GOAL_MAX_ARCSEC, color="k", lw=1, ls="-.", label=f"goal max {GOAL_MAX_ARCSEC:g}")
        a.set_title(f"{title}: RMS (solid), max (dashed)", fontsize=10)
        a.set_xlabel("target elevation (deg)")
        a.set_ylabel(f"{title} (arcsec)")
        a.set_yscale("log")
        a.grid(alpha=0.3, which="both")
    handles, labels = ax[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=7, bbox_to_anchor=(0.5, -0.12))
    fig.suptitle(f"{design.name}: constant vs variable J_az ({doc['inertia_kg_m2']['el0']:g} -> "
                 f"{doc['inertia_kg_m2']['el90']:g} kg m²), same sea and seed, target az {az:g} deg, "
                 f"statistics for t >= {sim_cfg.settle_s:g} s")
    fig.tight_layout()
    files = [write_json(folder / "compare_inertia.json", doc), save_figure(fig, folder / "compare_inertia.png")]
    if not quiet:
        head = "".join(f"{'EL ' + format(e, 'g'):>16}" for e in el_deg)
        print(f"constant vs variable inertia, {design.name}: RMS / max (arcsec) after {sim_cfg.settle_s:g} s, "
              f"target az {az:g} deg")
        for key in ("los", "azimuth", "elevation"):
            print(f"  {key + ' error':<48}{head}")
            for row in rows:
                cells = "".join(f"{p[key + '_rms_arcsec']:8.3g}/{p[key + '_max_arcsec']:<7.3g}"
                                for p in row["results"])
                print(f"    {row['case']:<46}{cells}")
    return {"doc": doc, "files": files}
