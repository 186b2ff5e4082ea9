"""The tracking camera and the outer loop inside the closed loop (``[tracker]``).

Each drive period the camera (:func:`seadrive.plant.camera.camera_function`) sees the image of
the target's *true* direction from the mount (the scenario's ``u``, mount frame) at the axes'
*actual* angles. What it sees of the INS's error is not a constant offset: a slowly varying
attitude error ``e`` (roll, pitch, heading) moves the image by ``J(t) e``, and ``J`` turns with
the ship's motion (tens of arcsec of image motion at the ship's periods on ``tushev2015``). The
estimator therefore estimates ``e`` itself: ``s`` (3), a Kalman filter with a random-walk model
whose steady-state gain in the observed directions is the outer loop's designed gain ``g``
(:mod:`seadrive.controllers.outer`), measurement matrix ``J(t)`` (:func:`attitude_jacobian`: the
image motion per attitude error, at the *measured* attitude and reference, by central
differences of the kinematics), gains precomputed per frame for the run's frame schedule
(:func:`estimator_gains`). At a frame's arrival ``s <- s + K_j m_j`` (:func:`outer_update`); the
correction ``c = J(t) s`` (image axes) is added, every sample, to the reference the drive
controller receives: ``ref_az + c_x / cos(ref_el)``, ``ref_el + c_y``. The rates and
accelerations fed forward stay the reference's: the fast ship motion is still fed forward from
the gyro and the INS, and the attitude estimate carries the ship-period part of the correction
through ``J(t)`` without the loop having to follow it. (A misalignment or a slow drive residual,
not modelled separately, is absorbed by ``s``.)

Two implementations of the same law, tested equal (``tests/test_tracking.py``):

* a symbolic controller: the camera, the estimator and the correction are part of the one
  CasADi period function (:func:`tracked_period_function`), compiled to C with the loop (state
  ``[x; c; encoder FIFO; camera FIFO; correction]``, exogenous ``[w_k; w_k+1; y_ext; u; camera
  inputs]``): the camera costs no Python call per frame;
* a controller stepped from Python (MPC): :class:`PythonTracker`, called by
  :func:`seadrive.sim.rollout.rollout_python` at every sample before the controller's
  measurement is built, with the true angles of that sample.

A lost target (a frame whose average lies outside the field) resets the correction to zero,
the INS's open-loop pointing; a dropped frame keeps it; the camera keeps measuring and the
loop closes again when the target is back in the field.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..config.errors import DesignError
from ..plant.camera import CameraSpec, camera_function, image_error, image_error_sx
from .codegen import _compile_c, _ptr
from .loop import LoopSpec, _clip, _encoder_fifo, plant_period_function
from .rollout import Rollout, _initial_loop_state, _rollout_vm

__all__ = ["COS_MIN", "DRIVE_CORRELATION_S", "TrackerLoop", "prior_ratio", "attitude_jacobian", "estimator_gains", "estimator_inputs", "outer_update_sx",
           "outer_update", "tracked_period_function", "tracked_rollout", "compile_tracked", "exogenous_matrix", "exo_views", "PythonTracker",
           "N_TRACK_OUT", "N_TRACK_EXO"]

#: the cross-elevation correction becomes an azimuth one divided by max(cos(el), COS_MIN)
COS_MIN = 0.01
#: per-sample outputs beyond the torques: applied correction (az, el; rad), centroid (x, y;
#: rad), status (arrived, valid, inside)
N_TRACK_OUT = 7
#: extra exogenous columns of the tracked loop: u (3), camera (4), J, J', J'' (2 x 3 each), K (3 x 2)
N_TRACK_EXO = 3 + 4 + 18 + 6
#: frames per block (at most) of the gain schedule's information filter
BLOCK = 25


@dataclass(frozen=True)
class TrackerLoop:
    """The camera and the outer loop's designed gain per frame (``g``, the smaller of the two
    image axes' of :func:`seadrive.controllers.outer.design_outer_loop`); ``prior``: the INS's
    error variance per axis (roll, pitch, heading) over the measurement noise variance, the
    estimator's start (``None``: its steady state)."""

    camera: CameraSpec
    gain: float
    prior: tuple[float, float, float] | None = None


#: correlation time of the drive's own error as the camera sees it (s): a cascade's position loop
#: of ~0.5 Hz; it weighs the drive's error as measurement noise (:func:`prior_ratio`)
DRIVE_CORRELATION_S = 0.25


def prior_ratio(ins, latitude_deg: float, noise_arcsec: float, rate_hz: float, drive_arcsec: float = 1.0
                ) -> tuple[float, float, float]:
    """The estimator's start: the INS's error variance per axis (``bias^2 + noise^2``, heading
    times ``sec^2(latitude)``) over the measurement noise variance per frame: the centroid noise
    and the drive's own error (``drive_arcsec`` RMS), which is not white but correlated over
    :data:`DRIVE_CORRELATION_S`: as white noise at the frame rate it weighs ``drive^2 2 tau f``
    (what it adds to a mean over many frames). A start far above that would let the drive's slow
    error into the weakly observed direction for tens of seconds (measured on the MPC: 0.29
    arcsec on the sky with the bare ratio against 0.24 with this one); none at all leaves that
    direction unlearnt (cascade, el 0: 1.09 against 0.92)."""
    sec = 1.0 / max(math.cos(math.radians(latitude_deg)), 1e-3)
    r = noise_arcsec**2 + drive_arcsec**2 * 2.0 * DRIVE_CORRELATION_S * rate_hz
    return tuple(float(k * k * (b * b + n * n) / r) for b, n, k in (
        (ins.roll_bias_arcsec, ins.roll_noise_arcsec, 1.0), (ins.pitch_bias_arcsec, ins.pitch_noise_arcsec, 1.0),
        (ins.heading_bias_arcsec, ins.heading_noise_arcsec, sec)))  # type: ignore[return-value]


def attitude_jacobian(sc, every: int, out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """``J`` per drive sample and its first two time derivatives, ``(n, 18)`` (``J``, ``J'``, ``J''``
    row-major 2 x 3 each; into ``out`` when given): the image
    motion (x, y; rad) per attitude error (roll, pitch, heading; rad) of the INS, at the measured
    attitude and the reference (what the system knows), by central differences of
    :func:`~seadrive.reference.kinematics.earth_to_deck` every ``every`` samples (the frame
    period), its derivatives there by central differences, all three interpolated linearly in
    between (J turns with the ship's motion, periods of seconds: the interpolation error over a 10
    ms frame is ~1e-5 of J)."""
    from ..geometry import unit_vector
    from ..reference.kinematics import earth_to_deck

    c = sc.conditions
    n = c.n
    idx = np.arange(0, n, every)
    if idx[-1] != n - 1:
        idx = np.r_[idx, n - 1]
    eul = np.asarray(sc.euler_meas, float)[:, idx]
    taz = np.broadcast_to(np.asarray(sc.target_az, float), (n,))[idx]
    tel = np.broadcast_to(np.asarray(sc.target_el, float), (n,))[idx]
    raz, rel = np.asarray(sc.ref.az, float)[idx], np.asarray(sc.ref.el, float)[idx]
    h = 1e-6
    jac = np.zeros((idx.size, 2, 3))
    for i in range(3):
        for sgn in (1.0, -1.0):
            e2 = eul.copy()
            e2[i] -= sgn * h  # the true attitude is the measured one minus the error
            az, el = earth_to_deck(taz, tel, e2, sc.design.mount, heading=0.0)
            jac[:, :, i] += sgn * image_error(raz, rel, unit_vector(az, el)).T / (2 * h)
    dt = c.t[1] - c.t[0]
    tn = idx * dt
    nodes = [jac.reshape(idx.size, 6)]
    for _ in range(2):  # first and second derivatives at the nodes (central differences, one-sided at the ends)
        nodes.append(np.gradient(nodes[-1], tn, axis=0))
    node = np.concatenate(nodes, axis=1)  # (m, 18)
    # linear interpolation between the nodes (every ``every`` samples; the last node at n - 1)
    out = np.empty((n, 18)) if out is None else out
    m = idx.size
    full = (m - 2) * every  # samples covered by the uniform segments
    w = (np.arange(every) / every)[None, :, None]
    out[:full] = (node[: m - 2, None, :] + w * (node[1 : m - 1] - node[: m - 2])[:, None, :]).reshape(full, 18)
    k = np.arange(full, n)
    frac = ((k - idx[m - 2]) / max(idx[m - 1] - idx[m - 2], 1))[:, None]
    out[full:] = node[m - 2] + frac * (node[m - 1] - node[m - 2])
    return out


def estimator_gains(jac: NDArray[np.float64], arrivals: NDArray[np.int64], dropped: NDArray[np.bool_],
                    gain: float, prior: tuple[float, float, float] | None = None) -> NDArray[np.float64]:
    """The Kalman gains ``K_j`` (3 x 2) of the attitude estimator at each frame's arrival, ``(n_f, 3, 2)``.

    Information filter per block of ``B`` frames (:data:`BLOCK`, fewer when ``g > 0.02``): ``P- =
    P+ + B q I``, ``P+ = (P-^-1 + sum J'J / r)^-1``, ``K_j = P+ J_j' / r`` (``r = 1``: it cancels);
    a dropped frame has no gain. The random walk ``q`` is the one for which the block filter's
    steady state on a unit measurement, ``1/p = 1/(p + B q) + B``, gives the per-frame gain ``p =
    g``, the designed one: in the observed directions the loop is the designed loop. It starts in
    that steady state (``P_0 = g I``, not the INS's prior: gains above ``g`` would leave the
    designed margins); the direction the camera does not see (rotation about the line of sight)
    is learnt as the ship's motion turns it into view.
    """
    g = float(gain)
    b_len = max(1, min(BLOCK, int(0.5 / g)))
    q = (1.0 / (1.0 / g - b_len) - g) / b_len
    p = np.eye(3) * g if prior is None else np.diag(np.maximum(np.asarray(prior, float), g))
    nf = arrivals.size
    out = np.zeros((nf, 3, 2))
    js = jac[arrivals]
    use = ~np.asarray(dropped, bool)
    eye = np.eye(3)
    jt = np.ascontiguousarray(np.swapaxes(js, 1, 2))  # J_j' (3 x 2)
    jtj = jt @ js  # J_j' J_j (3 x 3)
    for b in range(0, nf, b_len):
        ub = use[b : b + b_len]
        pp = p + ub.size * q * eye
        info = jtj[b : b + b_len][ub].sum(axis=0)
        p = np.linalg.inv(np.linalg.inv(pp) + info)
        p = 0.5 * (p + p.T)
        out[b : b + b_len] = (p @ jt[b : b + b_len]) * ub[:, None, None]
    return out


def estimator_inputs(sc, tl: TrackerLoop, cam_ex: NDArray[np.float64], out: NDArray[np.float64] | None = None
                     ) -> NDArray[np.float64]:
    """The estimator's exogenous inputs per drive sample ``(n, 24)`` (into ``out`` when given):
    ``J``, ``J'``, ``J''`` (row-major 2 x 3 each) and, at arrivals, ``K`` (row-major 3 x 2; zero
    elsewhere)."""
    n = sc.conditions.n
    cam = tl.camera
    out = np.empty((n, 24)) if out is None else out
    attitude_jacobian(sc, cam.frame, out[:, :18])
    ka = cam.arrivals(n)
    kk = estimator_gains(out[ka, :6].reshape(ka.size, 2, 3), np.arange(ka.size), cam_ex[ka, 3] > 0.5, tl.gain,
                         tl.prior)
    out[:, 18:] = 0.0
    out[ka, 18:] = kk.reshape(ka.size, 6)
    return out


def outer_update_sx(s, meas, status, ex, jk):
    """The estimator at one drive sample (CasADi): a valid centroid adds ``K m``; a frame that
    arrived with its centroid outside the field (lost) resets the estimate (the INS pointing,
    open loop); otherwise it holds. ``jk`` the sample's ``[J, J', J'' (6 each), K (6)]``."""
    arrived, valid, inside = status[0], status[1], status[2]
    lost = arrived * (1.0 - ex[3]) * (1.0 - inside)
    k = ca.reshape(jk[18:24], 2, 3).T  # row-major 3 x 2
    return (1.0 - lost) * (s + valid * ca.mtimes(k, meas))


def outer_update(s: NDArray[np.float64], meas: NDArray[np.float64], arrived: bool, dropped: bool, inside: bool,
                 jk: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`outer_update_sx` in numpy."""
    lost = arrived and not dropped and not inside
    valid = arrived and not dropped and inside
    if lost:
        return np.zeros(3)
    if valid:
        k = jk[18:24].reshape(3, 2)
        return s + k @ meas
    return s.copy()


def _axis_correction_sx(s, jk, ref_el, ref_el_rate):
    """The correction of the reference angles, rates and accelerations (az, el each): ``c =
    J s`` and its derivatives ``J' s``, ``J'' s`` (``s`` holds between frames), azimuth divided by
    ``cos(el)`` (its rate with the ``tan(el) el'`` term)."""
    out = []
    for d in range(3):
        j = ca.reshape(jk[6 * d : 6 * d + 6], 3, 2).T  # row-major 2 x 3
        out.append(ca.mtimes(j, s))
    c, c1, c2 = out
    ce = ca.fmax(ca.cos(ref_el), COS_MIN)
    te = ca.sin(ref_el) / ce
    return ca.vertcat(c[0] / ce, c[1], c1[0] / ce + c[0] / ce * te * ref_el_rate, c1[1], c2[0] / ce, c2[1])


def tracked_period_function(spec: LoopSpec, tl: TrackerLoop) -> ca.Function:
    """The closed loop over one period with the camera and the outer loop,
    ``(z_k, e_k) -> (z_{k+1}, out_k)``.

    ``z = [x; c; encoder FIFO (2 delay_samples); camera FIFO (2 n_fifo); attitude estimate (3)]``,
    ``e = [w_k; w_{k+1}; y_ext_k (n_ext); u_k (3, the target's true direction, mount frame);
    camera inputs (4); J (6); K (6)]``, ``out = [u_applied (2), u_cmd (2), applied correction
    az/el (2), centroid (2), status (3)]``.
    """
    spec._check()
    cam = tl.camera
    cf = camera_function(cam)
    nx, nc, nw, m, nq = spec.n_x, spec.n_c, spec.n_w, spec.delay_samples, 2 * cam.n_fifo
    ny = spec.n_ext
    z = ca.SX.sym("z", spec.n_z + nq + 3)
    e = ca.SX.sym("e", spec.n_e + N_TRACK_EXO)
    x, c = z[:nx], z[nx : nx + nc]
    fifo = z[nx + nc : spec.n_z]
    q = z[spec.n_z : spec.n_z + nq]
    corr = z[spec.n_z + nq :]
    w0, w1 = e[:nw], e[nw : 2 * nw]
    yext = e[2 * nw : 2 * nw + ny]
    u_true = e[2 * nw + ny : 2 * nw + ny + 3]
    ex = e[2 * nw + ny + 3 : 2 * nw + ny + 7]
    jk = e[2 * nw + ny + 7 :]
    ang, seen, fifo_next = _encoder_fifo(spec, x, fifo, m)
    img = image_error_sx(ang[0], ang[1], u_true)
    q_next, meas, status = cf(q, img, ex)
    corr_next = outer_update_sx(corr, meas, status, ex, jk)
    dref = _axis_correction_sx(corr_next, jk, yext[4], yext[6])
    y = ca.vertcat(seen, yext[0:3], yext[3:9] + dref, yext[9:])
    c_next, u_cmd = spec.ctrl(c, y)
    u = ca.vertcat(_clip(u_cmd[0], spec.torque_limit[0]), _clip(u_cmd[1], spec.torque_limit[1]))
    x_next = plant_period_function(spec)(x, u, w0, w1)
    return ca.Function(
        "seadrive_period",
        [z, e],
        [ca.vertcat(x_next, c_next, fifo_next, q_next, corr_next), ca.vertcat(u, u_cmd, dref[:2], meas, status)],
        ["z", "e"],
        ["z_next", "out"],
        {"cse": True},
    )


def _initial_fifo(spec: LoopSpec, x0: NDArray[np.float64], u0: NDArray[np.float64], n_fifo: int) -> NDArray:
    ang = np.asarray(spec.encoder(x0), float).reshape(-1)
    return np.tile(image_error(ang[0], ang[1], u0), n_fifo)


def exogenous_matrix(y_ext: NDArray[np.float64], n_track: int = N_TRACK_EXO) -> NDArray[np.float64]:
    """The tracked loop's per-sample exogenous rows ``(n, n_ext + 31)``, the controller's
    ``y_ext`` copied in front; the columns after it (``u``, camera, estimator) to be filled in
    place (:func:`exo_views`)."""
    y = np.empty((y_ext.shape[0], y_ext.shape[1] + n_track))
    y[:, : y_ext.shape[1]] = y_ext
    return y


def exo_views(y: NDArray[np.float64], n_ext: int) -> tuple[NDArray, NDArray, NDArray]:
    """Views ``(u (n, 3), camera (n, 4), estimator (n, 24))`` into the rows of :func:`exogenous_matrix`."""
    return y[:, n_ext : n_ext + 3], y[:, n_ext + 3 : n_ext + 7], y[:, n_ext + 7 :]


def tracked_rollout(spec: LoopSpec, tl: TrackerLoop, x0: NDArray[np.float64], c0: NDArray[np.float64],
                    w: NDArray[np.float64], y_ext: NDArray[np.float64], u_true: NDArray[np.float64],
                    cam_ex: NDArray[np.float64], est: NDArray[np.float64], *, Y: NDArray[np.float64] | None = None, fn: ca.Function | None = None,
                    lib: ctypes.CDLL | None = None, chunk: int = 4000) -> tuple[Rollout, NDArray[np.float64]]:
    """Run the tracked loop (compiled when ``lib`` is given or can be built, else the CasADi VM).

    Parameters
    ----------
    spec, tl
        The loop and the camera/outer loop.
    x0, c0
        Initial plant and controller states.
    w
        Exogenous plant inputs ``(n + 1, n_w)``.
    y_ext
        The controller's exogenous inputs ``(n, n_ext)`` (the uncorrected reference).
    u_true
        The target's true direction from the mount, mount frame, ``(n, 3)``.
    cam_ex
        The camera's inputs ``(n, 4)`` (:meth:`~seadrive.plant.camera.CameraSpec.exogenous`).
    est
        The estimator's inputs ``(n, 24)`` (:func:`estimator_inputs`).
    Y
        All of them already in one C-ordered matrix (:func:`exogenous_matrix`); the four above
        are then not copied.

    Returns
    -------
    Rollout, NDArray
        The rollout (compiled: without the controller's states, ``c`` empty) and the per-sample
        tracker outputs ``(n, 7)``: applied correction az, el
        (rad), centroid x, y (rad), arrived, valid, inside.
    """
    fn = tracked_period_function(spec, tl) if fn is None else fn
    n = y_ext.shape[0]
    if u_true.shape != (n, 3) or cam_ex.shape != (n, 4) or est.shape != (n, 24) or w.shape != (n + 1, spec.n_w):
            raise DesignError(f"tracked rollout: expected u {(n, 3)}, camera {(n, 4)}, estimator {(n, 24)}, w {(n + 1, spec.n_w)}")
    x0 = np.asarray(x0, float).reshape(-1)
    nz = int(fn.size1_in(0))
    n_out = int(fn.size1_out(1))
    z0 = np.concatenate([_initial_loop_state(spec, x0, c0), _initial_fifo(spec, x0, u_true[0], tl.camera.n_fifo),
                         np.zeros(3)])
    if Y is None:
        Y = np.ascontiguousarray(np.hstack([y_ext, u_true, cam_ex, est]), dtype=float)
    W = np.ascontiguousarray(w, dtype=float)
    OUT = np.empty((n, n_out))
    nx, nc = spec.n_x, spec.n_c
    if lib is not None:
        X = np.empty((n, nx))
        zend = np.empty(nz)
        rc = lib.seadrive_tracked(_ptr(z0), _ptr(W), _ptr(Y), n, nx, _ptr(X), _ptr(OUT), _ptr(zend))
        if rc != 0:
            raise RuntimeError(f"period function failed at sample {rc - 1}")
        ro = Rollout(t=np.arange(n) * spec.dt, x=X, c=np.zeros((n, 0)), u=OUT[:, :2], u_cmd=OUT[:, 2:4],
                     x_end=zend[:nx].copy(), backend="c")
        return ro, OUT[:, 4:]
    Z = np.empty((n + 1, nz))
    Z[0] = z0
    E = np.hstack([W[:-1], W[1:], Y])
    _rollout_vm(fn, E, Z, OUT, chunk)
    ro = Rollout(t=np.arange(n) * spec.dt, x=Z[:n, :nx], c=Z[:n, nx : nx + nc], u=OUT[:, :2], u_cmd=OUT[:, 2:4],
                 x_end=Z[n, :nx].copy(), backend="vm")
    return ro, OUT[:, 4:]


_TRACKED_DRIVER = r"""
/* seadrive driver of the tracked loop: roll the period function over n samples keeping the loop
   state in two buffers; store the plant state x_k (the first n_x entries of z_k) before each
   period, the outputs, and the last z. e_k = [w_k; w_k+1; y_k] from the rows of W and Y. */
#include <string.h>
CASADI_SYMBOL_EXPORT int seadrive_tracked(const double* z0, const double* W, const double* Y, long long n,
                                          long long nx, double* X, double* OUT, double* zend) {
  const casadi_real* arg[%(sz_arg)d + 1];
  casadi_real* res[%(sz_res)d + 1];
  casadi_int iw[%(sz_iw)d + 1];
  casadi_real w[%(sz_w)d + 1];
  casadi_real e[%(n_e)d + 1];
  casadi_real za[%(n_z)d + 1], zb[%(n_z)d + 1];
  casadi_real *zk = za, *zn = zb, *tmp;
  const int nw = (%(n_e)d - %(n_y)d) / 2;
  long long k;
  memcpy(za, z0, %(n_z)d * sizeof(double));
  for (k = 0; k < n; ++k) {
    memcpy(X + k * nx, zk, nx * sizeof(double));
    memcpy(e, W + k * nw, 2 * nw * sizeof(double));
    memcpy(e + 2 * nw, Y + k * %(n_y)d, %(n_y)d * sizeof(double));
    arg[0] = zk;
    arg[1] = e;
    res[0] = zn;
    res[1] = OUT + k * %(n_out)d;
    if (seadrive_period(arg, res, iw, w, 0)) return (int)(k + 1);
    tmp = zk; zk = zn; zn = tmp;
  }
  memcpy(zend, zk, %(n_z)d * sizeof(double));
  return 0;
}
"""


def compile_tracked(fn: ca.Function, n_ext: int, cflags: tuple[str, ...] = ("-O2",)) -> ctypes.CDLL:
    """The tracked period function compiled with its driver ``seadrive_tracked`` (which keeps the
    loop state in two buffers and stores only the plant's states: the camera's and the
    controller's states are not written out per sample), cached by hash like
    :func:`seadrive.sim.codegen.compile_rollout`."""
    dp = ctypes.POINTER(ctypes.c_double)
    return _compile_c(fn, _TRACKED_DRIVER, "seadrive_tracked",
                      [dp, dp, dp, ctypes.c_longlong, ctypes.c_longlong, dp, dp, dp], cflags, n_y=n_ext + N_TRACK_EXO)


class PythonTracker:
    """The camera and the outer loop for a controller stepped from Python.

    :func:`seadrive.sim.rollout.rollout_python` calls it at every sample ``k``, in order, with
    the axes' true angles at ``t_k`` before it builds the controller's measurement; it writes the
    corrected reference into ``y_ext[k]`` (the array the rollout reads). At a frame's arrival
    the centroid is the box average of the image samples of its exposure, as the camera
    function computes it.
    """

    def __init__(self, tl: TrackerLoop, y_ext: NDArray[np.float64], u_true: NDArray[np.float64],
                 cam_ex: NDArray[np.float64], est: NDArray[np.float64]) -> None:
        self.tl = tl
        self.y = y_ext
        self.ref = y_ext[:, 3:9].copy()
        self.u = u_true
        self.ex = cam_ex
        self.est = est
        n = y_ext.shape[0]
        self.img = np.zeros((n, 2))
        self.corr = np.zeros((n, 3))  # the estimator's state after sample k
        self.out = np.zeros((n, N_TRACK_OUT))

    def __call__(self, k: int, angles: NDArray[np.float64]) -> None:
        cam = self.tl.camera
        self.img[k] = image_error(angles[0], angles[1], self.u[k])
        prev = self.corr[k - 1] if k > 0 else np.zeros(3)
        ex = self.ex[k]
        arrived = ex[0] > 0.5
        meas = np.zeros(2)
        valid = inside = False
        if arrived:
            m = cam.n_fifo
            s = np.zeros(2)
            for i in range(cam.exposure):  # window sample i is k - m + i (before t_0: the first sample)
                s = s + self.img[max(k - m + i, 0)]
            box = s / cam.exposure
            inside = bool(max(abs(box[0]), abs(box[1])) <= cam.fov)
            valid = inside and not ex[3] > 0.5
            meas = box + ex[1:3]
        jk = self.est[k]
        corr = outer_update(prev, meas, arrived, ex[3] > 0.5, inside, jk)
        self.corr[k] = corr
        c, c1, c2 = (jk[6 * d : 6 * d + 6].reshape(2, 3) @ corr for d in range(3))
        ce = max(math.cos(self.ref[k, 1]), COS_MIN)
        te = math.sin(self.ref[k, 1]) / ce
        dref = np.array([c[0] / ce, c[1], c1[0] / ce + c[0] / ce * te * self.ref[k, 3], c1[1], c2[0] / ce, c2[1]])
        self.y[k, 3:9] = self.ref[k] + dref
        self.out[k] = [dref[0], dref[1], meas[0] if arrived else 0.0, meas[1] if arrived else 0.0,
                       float(arrived), float(valid), float(inside)]
