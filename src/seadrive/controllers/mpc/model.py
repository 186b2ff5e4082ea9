"""The MPC's prediction model and its linear-quadratic ingredients: per-axis state space, Bryson
weights, limits, the DARE, the terminal weight, the tracking map and the steady-state Kalman
observer with its lumped disturbance torque."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from ...config.controllers import MpcSection
from ...config.errors import DesignError
from ...config.schema import Design
from ...units import ARCSEC

__all__ = [
    "AxisModel",
    "Weights",
    "AxisLimits",
    "tracking_map",
    "observer_gain",
    "mpc_settings",
]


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
        """From a discrete :class:`control.StateSpace` of :func:`seadrive.plant.linear.linear_model`.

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


# --------------------------------------------------------------------------------------
# from a design
# --------------------------------------------------------------------------------------
def mpc_settings(design: Design) -> MpcSection:
    """The ``[controller.mpc]`` section (defaults when absent)."""
    ctl = design.controller
    if ctl is None or ctl.mpc is None:
        return MpcSection()
    return ctl.mpc


def mpc_decimation(design: Design) -> int:
    """Drive samples per MPC sample: ``[drive] sample_rate_hz / [controller.mpc] rate_hz``, a whole number.

    Raises
    ------
    DesignError
        When the MPC rate does not divide the drive rate (or exceeds it).
    """
    s = mpc_settings(design)
    fs = design.require("drive").azimuth.sample_rate_hz
    ratio = fs / s.rate_hz
    if not math.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise DesignError(
            f"{design.source}: [controller.mpc] rate_hz = {s.rate_hz:g}: expected the drive rate {fs:g} Hz "
            "divided by a whole number"
        )
    return int(round(ratio))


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


def mpc_period(design: Design, s: MpcSection) -> tuple[float, int]:
    """The drive period (s) and the MPC's decimation (:func:`mpc_decimation`).

    Parameters
    ----------
    design
        The design (``[drive]``: one ``sample_rate_hz`` for both axes).
    s
        Its ``[controller.mpc]`` section (``rate_hz``: the drive rate divided by a whole number).
    """
    drives = design.require("drive")
    fs = drives.azimuth.sample_rate_hz
    if drives.elevation.sample_rate_hz != fs:
        raise DesignError(f"{design.source}: [drive] expected the same sample_rate_hz on both axes for the MPC")
    return 1.0 / fs, mpc_decimation(design)


def observer_noise(design: Design, s: MpcSection, dt_mpc: float) -> tuple[list[float], list[float], float]:
    """The observer's noise levels per axis and the encoder delay it compensates.

    Parameters
    ----------
    design
        The design (``[drive.*] encoder_bits``, ``delay_s``, ``sample_rate_hz``).
    s
        Its ``[controller.mpc]`` section (``disturbance_rate_nm_s``, ``angle_noise_arcsec``).
    dt_mpc
        The MPC period (s).

    Returns
    -------
    (list of float, list of float, float)
        The disturbance step per MPC period (N m), the angle noise (rad: the encoder's
        quantisation and ``angle_noise_arcsec`` together) and the delay (s, whole drive samples
        as the simulator applies it).
    """
    from ...plant.sensors import delay_samples

    drives = design.require("drive")
    sig_d, sig_y = [], []
    for ax in ("azimuth", "elevation"):
        sig_d.append(s.disturbance_rate_nm_s * dt_mpc)
        lsb = 2 * math.pi / 2 ** getattr(drives, ax).encoder_bits
        sig_y.append(math.hypot(lsb / math.sqrt(12.0), s.angle_noise_arcsec * ARCSEC))
    dt = 1.0 / drives.azimuth.sample_rate_hz
    return sig_d, sig_y, delay_samples(max(drives.azimuth.delay_s, drives.elevation.delay_s), dt) * dt


def design_model_fn(
    design: Design,
    dt_mpc: float,
    *,
    variable_inertia: bool = True,
    mechanics: str | None = None,
    current_loop: bool = False,
) -> ModelFn:
    """``model_fn(i, el)`` from :func:`seadrive.plant.linear.linear_model` (ZOH at ``dt_mpc``;
    ``mechanics`` overrides the design's rigid/two-mass choice; ``current_loop`` includes the
    current loop's first-order lag, a ``motor_torque`` state)."""
    from ...plant.linear import linear_model

    def fn(i: int, el: float) -> AxisModel:
        ax = ("azimuth", "elevation")[i]
        sys = linear_model(
            design, ax, el=el if i == 0 else 0.0, dt=dt_mpc, variable_inertia=variable_inertia, mechanics=mechanics,
            current_loop=current_loop,
        )
        return AxisModel.from_statespace(sys)

    return fn


def friction_model(design: Design, s: MpcSection) -> Callable[[NDArray, NDArray], NDArray]:
    """The friction torque on each axis at the given angles and rates, ``(N+1, 2)`` in and out:
    the sliding friction of ``[loads]`` (:func:`seadrive.loads.friction.sliding_friction`,
    Stribeck + viscous with the angle table, smooth sign over ``friction_ff_band_deg_s``),
    minus the feed-forward (:func:`seadrive.loads.friction.friction_feedforward`).
    The angle table is read at the first angle of the window, to the nearest 0.01 deg, and
    held over it (over a 40 ms horizon the axes move by well under the table's 20 deg
    spacing)."""
    from ...loads.friction import friction_factor, sliding_friction, stribeck_level

    loads = (design.loads.azimuth, design.loads.elevation)
    band = math.radians(s.friction_ff_band_deg_s)
    dry = np.array([ld.dry_friction_nm for ld in loads])
    static = np.array([ld.static_nm for ld in loads])
    vs = np.array([ld.stribeck_speed_deg_s for ld in loads]) * (math.pi / 180.0)
    visc = np.array([ld.viscous_nm_s_rad for ld in loads])
    # the angle tables on a fine periodic grid (0.01 deg, the table's own linear interpolation):
    # a look-up by index per sample instead of the interpolation
    grid = np.arange(36000) * 0.01
    facs = np.stack([friction_factor(np.radians(grid), ld.nonuniformity_deg, ld.nonuniformity_factor) for ld in loads])
    per_rad = 18000.0 / math.pi  # grid points per rad
    fac = np.empty(2)

    def sign(v: NDArray) -> NDArray:
        return np.tanh(v / band)

    def fn(angle: NDArray, rate: NDArray) -> NDArray:
        for i in range(2):
            fac[i] = facs[i, int(round(angle[0, i] * per_rad)) % 36000]
        return sliding_friction(rate, stribeck_level(rate, dry * fac, static * fac, vs), visc, sign)

    return fn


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


ModelFn = Callable[[int, float], AxisModel]
