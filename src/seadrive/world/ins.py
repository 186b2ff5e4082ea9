"""The INS's attitude error from its datasheet: bias, slow error, angle random walk.

A navigation-grade INS reports each attitude angle (roll, pitch, heading) as the truth plus

* a **bias** ``b`` (constant over a run; ``[ins] *_bias_arcsec``);
* a **slow error**: the aided solution's residual, a second-order Gauss-Markov process
  ``x'' + 2 zeta w_n x' + w_n^2 x = w`` with ``w_n = 1 / correlation_time_s`` (``damping =
  1``: the classical critically damped process; ``damping < 1``: a damped oscillation, e.g.
  the Schuler mode with ``correlation_time_s = sqrt(R/g) = 806 s``). One-sided PSD (rad^2/Hz)
  ``S(f) = sigma_s^2 8 zeta w_n^3 / |w_n^2 - w^2 + 2j zeta w_n w|^2``, ``w = 2 pi f``, whose
  integral is ``sigma_s^2``;
* the **angle random walk** of the INS's gyros: above the aiding's corner ``w_a = w_n`` the
  attitude is integrated gyro white noise. An Ornstein-Uhlenbeck process ``a' = -w_a a + N xi``
  (``N`` the ARW in rad/sqrt(s), ``xi`` unit white noise), seen through the INS output's
  second-order Butterworth filter of ``output_bandwidth_hz``; one-sided PSD
  ``2 N^2 / (w^2 + w_a^2) / (1 + (w/w_b)^4)``, i.e. ``2 N^2 / (2 pi f)^2`` between the two
  corners; variance ``N^2 / (2 w_a)`` (times the filter's factor, computed exactly).

The datasheet's dynamic accuracy is the RMS of the random error, ``*_noise_arcsec``: the slow
error's variance is what is left of it after the random walk's, ``sigma_s^2 = sigma^2 -
sigma_a^2`` (a design whose random walk alone exceeds the accuracy is refused). Heading's bias
and slow error are multiplied by ``sec(latitude)`` (the gyrocompass error).

Realisation (seeded, same seed same bits): the slow error as a random-phase harmonic series
(24 log-spaced components over ``[f_n/30, 30 f_n]``, each carrying its band's power, scaled to
``sigma_s^2``) so that the reference gets its analytic rates; the random walk, whose spectrum
reaches the INS's output bandwidth, as the exact discretisation of its three-state linear model
(state from its stationary distribution, then ``s_{k+1} = Phi s_k + L e_k`` with ``L L' =
Q_d`` from Van Loan's matrix exponential), run per mode with :func:`scipy.signal.lfilter`;
its rate and acceleration are the filter's own states (the Butterworth output is twice
differentiable). ``model = "first_order"`` keeps the earlier model (a first-order spectrum).

Sources: Exail (iXblue) PHINS datasheet (roll/pitch 0.01 deg, heading 0.01 deg sec(latitude),
RMS); the random-walk PSD from IEEE Std 952-1997 (Allan variance ``sigma^2(tau) = N^2 / tau``);
Honeywell HG9900 datasheet for the navigation-grade ARW (<= 0.002 deg/sqrt(h)); the second-order
Gauss-Markov process as in Gelb, *Applied Optimal Estimation* (1974), table 3.8-1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config import DesignError
from ..config.schema import Ins
from ..units import ARCSEC
from .ship import Harmonics, ShipMotion, ShipState, _sample_uniform

__all__ = ["ARCSEC", "AxisErrorModel", "InsError", "axis_models", "ins_error", "first_order_error", "measured_motion",
           "MeasuredMotion"]

_AXES = ("roll", "pitch", "heading")
_N_SLOW = 24


def _van_loan(a: NDArray[np.float64], b: NDArray[np.float64], dt: float) -> tuple[NDArray, NDArray]:
    """Exact discretisation of ``s' = A s + B xi`` (unit white ``xi``) over ``dt``: ``(Phi, Q_d)``."""
    from scipy.linalg import expm

    n = a.shape[0]
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -a
    m[:n, n:] = b @ b.T
    m[n:, n:] = a.T
    e = expm(m * dt)
    phi = e[n:, n:].T
    q = phi @ e[:n, n:]
    return phi, 0.5 * (q + q.T)


@dataclass(frozen=True)
class AxisErrorModel:
    """One attitude axis' INS error (SI).

    Attributes
    ----------
    name
        ``"roll"``, ``"pitch"`` or ``"heading"``.
    bias
        Constant error (rad).
    rms
        RMS of the random error, slow plus random walk (rad): the datasheet accuracy's share.
    tau
        Correlation time of the slow error (s), ``1 / w_n``; also the random walk's corner.
    damping
        Damping of the slow error (1: second-order Gauss-Markov).
    arw
        Angle random walk ``N`` (rad/sqrt(s)).
    bandwidth_hz
        INS output bandwidth (Hz), second-order Butterworth.
    """

    name: str
    bias: float
    rms: float
    tau: float
    damping: float
    arw: float
    bandwidth_hz: float

    # ----- the random walk part: a' = -w_a a + N xi, then the Butterworth output y, y'
    def arw_system(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(A, B)`` of the random walk's states ``[a, y, y']`` (``y`` the output angle)."""
        wa, wb = 1.0 / self.tau, 2.0 * math.pi * self.bandwidth_hz
        a = np.array([[-wa, 0.0, 0.0], [0.0, 0.0, 1.0], [wb * wb, -wb * wb, -math.sqrt(2.0) * wb]])
        b = np.array([[self.arw], [0.0], [0.0]])
        return a, b

    def arw_covariance(self) -> NDArray[np.float64]:
        """Stationary covariance of ``[a, y, y']`` (continuous Lyapunov equation)."""
        from scipy.linalg import solve_continuous_lyapunov

        a, b = self.arw_system()
        p = solve_continuous_lyapunov(a, -b @ b.T)
        return 0.5 * (p + p.T)

    @property
    def arw_variance(self) -> float:
        """Variance of the random walk's output angle (rad^2), ``~ N^2 tau / 2``."""
        return float(self.arw_covariance()[1, 1]) if self.arw > 0 else 0.0

    @property
    def slow_rms(self) -> float:
        """RMS of the slow error (rad): ``sqrt(rms^2 - arw_variance)``."""
        return math.sqrt(max(self.rms**2 - self.arw_variance, 0.0))

    # ----- spectra (one-sided, rad^2/Hz)
    def slow_psd(self, f: ArrayLike) -> NDArray[np.float64]:
        """One-sided PSD of the slow error at ``f`` (Hz), rad^2/Hz."""
        w = 2.0 * np.pi * np.asarray(f, float)
        wn, z = 1.0 / self.tau, self.damping
        return self.slow_rms**2 * 8.0 * z * wn**3 / ((wn * wn - w * w) ** 2 + (2.0 * z * wn * w) ** 2)

    def arw_psd(self, f: ArrayLike) -> NDArray[np.float64]:
        """One-sided PSD of the random walk part at ``f`` (Hz), rad^2/Hz:
        ``2 N^2 / (w^2 + w_a^2) / (1 + (w/w_b)^4)``."""
        w = 2.0 * np.pi * np.asarray(f, float)
        wa, wb = 1.0 / self.tau, 2.0 * math.pi * self.bandwidth_hz
        return 2.0 * self.arw**2 / (w * w + wa * wa) / (1.0 + (w / wb) ** 4)

    def psd(self, f: ArrayLike) -> NDArray[np.float64]:
        """One-sided PSD of the whole random error (rad^2/Hz)."""
        return self.slow_psd(f) + self.arw_psd(f)

    # ----- realisations
    def slow_series(self, rng: np.random.Generator) -> Harmonics:
        """The bias plus the slow error as a random-phase harmonic series (rad)."""
        fn = 1.0 / (2.0 * math.pi * self.tau)
        edges = np.geomspace(fn / 30.0, 30.0 * fn, _N_SLOW + 1)
        f = rng.uniform(edges[:-1], edges[1:])
        ph = rng.uniform(-np.pi, np.pi, f.size)
        sig = self.slow_rms
        if sig <= 0:
            return Harmonics(np.zeros(0), np.zeros(0), np.zeros(0), offset=self.bias)
        # each component carries its band's power (5-point Gauss-Legendre in log f)
        x, wq = np.polynomial.legendre.leggauss(5)
        lo, hi = np.log(edges[:-1]), np.log(edges[1:])
        lf = 0.5 * (hi - lo)[:, None] * x + 0.5 * (hi + lo)[:, None]
        power = np.sum(wq * self.slow_psd(np.exp(lf)) * np.exp(lf), axis=1) * 0.5 * (hi - lo)
        a = np.sqrt(2.0 * power)
        a *= sig / math.sqrt(np.sum(a * a) / 2.0)
        return Harmonics(a, 2.0 * np.pi * f, ph, offset=self.bias)

    def arw_samples(self, rng: np.random.Generator, dt: float, n: int) -> NDArray[np.float64]:
        """The random walk part on ``t_k = k dt``, ``k < n``: ``(3, n)`` rows angle (rad), rate
        (rad/s), acceleration (rad/s^2); exact in distribution (stationary start)."""
        from scipy.linalg import cholesky
        from scipy.signal import lfilter

        out = np.zeros((3, n))
        if self.arw <= 0 or n == 0:
            return out
        a, b = self.arw_system()
        phi, qd = _van_loan(a, b, dt)
        s0 = cholesky(self.arw_covariance(), lower=True) @ rng.standard_normal(3)
        e = rng.standard_normal((n, 3))
        lam, v = np.linalg.eig(phi)
        order = np.argsort(np.abs(lam.imag))  # the real mode (the random walk's) first, then the pair
        lam, v = lam[order], v[:, order]
        vi = np.linalg.inv(v)
        m0 = vi @ s0
        g = vi @ cholesky(qd, lower=True)  # modal inputs mu_k = g e_k
        # the real mode: m_{k+1} = lam m_k + mu_k (lfilter, initial state m0)
        ep = e[: n - 1]
        m_r = np.empty(n)
        m_r[0] = m0[0].real
        m_r[1:] = lfilter([1.0], [1.0, -lam[0].real], ep @ g[0].real, zi=[lam[0].real * m_r[0]])[0]
        # the complex pair: one filter, its conjugate is the other mode
        mu = ep @ g[1].real + 1j * (ep @ g[1].imag)
        m_c = np.empty(n, complex)
        m_c[0] = m0[1]
        m_c[1:] = lfilter([1.0], [1.0, -lam[1]], mu, zi=[lam[1] * m0[1]])[0]
        cr, ci = m_c.real, m_c.imag
        s = [m_r * v[i, 0].real + 2.0 * (cr * v[i, 1].real - ci * v[i, 1].imag) for i in range(3)]
        wb = 2.0 * math.pi * self.bandwidth_hz
        out[0] = s[1]
        out[1] = s[2]
        out[2] = wb * wb * (s[0] - s[1]) - math.sqrt(2.0) * wb * s[2]
        return out


def axis_models(ins: Ins, latitude_deg: float = 0.0) -> tuple[AxisErrorModel, AxisErrorModel, AxisErrorModel]:
    """The three axes' error models of a datasheet ``[ins]`` at ``latitude_deg``.

    An axis whose ``*_noise_arcsec`` is 0 has no random error at all (its random walk
    included): all ``*_arcsec`` keys 0 is a perfect attitude sensor, as before.

    Raises
    ------
    DesignError
        When the angle random walk alone exceeds an axis' (non-zero) random error RMS.
    """
    sec = 1.0 / max(math.cos(math.radians(latitude_deg)), 1e-3)
    arw = math.radians(ins.arw_deg_rthr) / 60.0  # deg/sqrt(h) -> rad/sqrt(s)
    out = []
    for name, bias, noise, k in (
        ("roll", ins.roll_bias_arcsec, ins.roll_noise_arcsec, 1.0),
        ("pitch", ins.pitch_bias_arcsec, ins.pitch_noise_arcsec, 1.0),
        ("heading", ins.heading_bias_arcsec, ins.heading_noise_arcsec, sec),
    ):
        # an axis without random error (noise 0: the earlier files' perfect sensor) has no random walk either
        m = AxisErrorModel(name, k * bias * ARCSEC, k * noise * ARCSEC, ins.correlation_time_s, ins.damping,
                           arw if noise > 0 else 0.0, ins.output_bandwidth_hz)
        if m.arw_variance > m.rms**2 * (1 + 1e-12):
            raise DesignError(
                f"[ins] arw_deg_rthr = {ins.arw_deg_rthr:g}: its random walk ({math.sqrt(m.arw_variance) / ARCSEC:.3g} "
                f"arcsec RMS over the correlation time {ins.correlation_time_s:g} s) exceeds {name}_noise_arcsec = "
                f"{noise:g}: expected a random error RMS at least the random walk's"
            )
        out.append(m)
    return tuple(out)  # type: ignore[return-value]


@dataclass(frozen=True)
class InsError:
    """One realisation of the INS's attitude errors (roll, pitch, heading; rad).

    Attributes
    ----------
    slow
        Bias plus slow error per axis, :class:`~seadrive.ship.Harmonics` (analytic rates).
    fast
        The random walk part on ``t_k = k dt``: ``(3, 3, n)``, ``[axis][angle, rate, accel]``;
        ``None`` for the first-order model.
    dt
        Spacing of ``fast`` (s).
    models
        The axes' :class:`AxisErrorModel` (``None`` for the first-order model).
    """

    slow: tuple[Harmonics, Harmonics, Harmonics]
    fast: NDArray[np.float64] | None
    dt: float
    models: tuple[AxisErrorModel, ...] | None = None

    def on_grid(self, n: int | None = None) -> NDArray[np.float64]:
        """The whole error on ``t_k = k dt``: ``(3, 3, n)``, ``[axis][angle, rate, accel]``."""
        if n is None:
            if self.fast is None:
                raise ValueError("on_grid: give n, the first-order model has no grid of its own")
            n = self.fast.shape[2]
        t = np.arange(n) * self.dt
        out = np.stack([np.stack(h.evaluate(t, 2)) for h in self.slow])
        if self.fast is not None:
            out += self.fast[:, :, :n]
        return out


def first_order_error(ins: Ins, duration_s: float, seed: int, latitude_deg: float = 0.0,
                      n_components: int = 16) -> tuple[Harmonics, Harmonics, Harmonics]:
    """The earlier model (``model = "first_order"``): bias plus a random-phase series with a
    first-order spectrum ``1 / (1 + (f/fc)^2)`` on ``[1/(4 duration), 100 fc]`` (log-spaced
    bins), scaled to ``*_noise_arcsec`` RMS; heading times ``sec(latitude)``."""
    sec = 1.0 / max(np.cos(np.radians(latitude_deg)), 1e-3)
    rng = np.random.default_rng(seed)
    out = []
    fc = ins.corner_hz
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
    return tuple(out)  # type: ignore[return-value]


def ins_error(ins: Ins, duration_s: float, seed: int, latitude_deg: float = 0.0, dt: float = 0.01) -> InsError:
    """One seeded realisation of the ``[ins]`` errors over ``[0, duration_s]``.

    Parameters
    ----------
    ins
        The design's ``[ins]`` section.
    duration_s
        Run length (s); the random walk part has ``round(duration_s / dt) + 1`` samples.
    seed
        Random seed (same seed, same bits; the slow error does not depend on ``duration_s``
        or ``dt``, and a longer run's random walk starts with the shorter run's samples).
    latitude_deg
        Ship latitude (deg).
    dt
        Spacing of the random walk part (s), the drive period in the simulator.
    """
    if not dt > 0 or not duration_s > 0:
        raise ValueError(f"ins_error: expected duration_s > 0 and dt > 0, got {duration_s!r}, {dt!r}")
    if ins.kind == "first_order":
        return InsError(first_order_error(ins, duration_s, seed, latitude_deg), None, dt, None)
    models = axis_models(ins, latitude_deg)
    children = np.random.SeedSequence(seed).spawn(4)
    rng_slow = np.random.default_rng(children[0])
    slow = tuple(m.slow_series(rng_slow) for m in models)
    n = int(round(duration_s / dt)) + 1
    fast = np.stack([m.arw_samples(np.random.default_rng(c), dt, n) for m, c in zip(models, children[1:], strict=True)])
    return InsError(slow, fast, dt, models)  # type: ignore[arg-type]


def _add(h1: Harmonics, h2: Harmonics) -> Harmonics:
    return Harmonics(
        np.concatenate([h1.amplitude, h2.amplitude]),
        np.concatenate([h1.omega, h2.omega]),
        np.concatenate([h1.phase, h2.phase]),
        offset=h1.offset + h2.offset,
    )


def measured_motion(motion: ShipMotion, errors: tuple[Harmonics, Harmonics, Harmonics]) -> ShipMotion:
    """The ship motion as the INS reports it: true rotations plus the error series (the
    analytic part, :attr:`InsError.slow`; the random walk part is added on the time grid)."""
    r, p, y = errors
    return ShipMotion(
        roll=_add(motion.roll, r),
        pitch=_add(motion.pitch, p),
        yaw=_add(motion.yaw, y),
        surge=motion.surge,
        sway=motion.sway,
        heave=motion.heave,
    )


class MeasuredMotion:
    """The ship motion as the attitude sensors report it: the true motion plus the analytic part
    of the INS error (a :class:`~seadrive.world.ship.ShipMotion`), plus, on the run's time grid
    ``t_k = k dt``, the random walk part (and, with ``[attitude]``, minus the star-tracker
    filter's estimate), ``offset`` ``(3, 3, n)`` ``[axis][angle, rate, accel]`` (rad).

    :meth:`sample` on that grid (``t_0 = 0``, spacing ``dt``, at most ``n`` samples) adds the
    offset; it remembers the last grid (every target of a grid samples the same attitude).
    """

    def __init__(self, motion: ShipMotion, dt: float, offset: NDArray[np.float64] | None = None) -> None:
        self.motion = motion
        self.dt = dt
        self.offset = offset
        self._key = None
        self._state: ShipState | None = None

    def sample(self, t: ArrayLike) -> ShipState:
        """The measured motion on ``t`` (s)."""
        t = np.asarray(t, float)
        key = (t.size, float(t[0]) if t.size else 0.0, float(t[-1]) if t.size else 0.0)
        if key == self._key and self._state is not None:
            return self._state
        st = _sample_uniform(self.motion, t)
        if self.offset is not None and t.size:
            n = t.size
            on_grid = (n <= self.offset.shape[2] and abs(t[0]) < 1e-12
                       and (n < 2 or abs((t[-1] - t[0]) / (n - 1) - self.dt) < 1e-9 * self.dt))
            if not on_grid:
                raise ValueError("MeasuredMotion.sample: the random walk part exists only on the run's own time grid")
            o = self.offset[:, :, :n]
            st = ShipState(t=st.t, euler=st.euler + o[:, 0], euler_rate=st.euler_rate + o[:, 1],
                           euler_accel=st.euler_accel + o[:, 2], position=st.position, velocity=st.velocity,
                           acceleration=st.acceleration)
        self._key, self._state = key, st
        return st

    def __getattr__(self, name: str):
        return getattr(self.motion, name)
