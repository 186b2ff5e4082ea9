"""Star-tracker-aided attitude (``[attitude]``): a Kalman filter that estimates the INS's error
from star-tracker fixes and corrects the attitude the reference is computed from.

Per attitude axis (roll, pitch, heading; small angles, the axes independent) the filter's
process model is the INS error model of :mod:`seadrive.world.ins` in state-space form,

    ``e = b + s + y``, states ``[b, s, s', a, y, y']``:

the bias ``b`` (a random walk that wanders its own size in a day, so that the filter has a
steady state), the slow error ``s`` (``s'' + 2 zeta w_n s' + w_n^2 s = w_s``, intensity ``4
zeta w_n^3 sigma_s^2``) and the INS gyros' angle random walk through the output filter (``a' =
-w_a a + N xi``, ``y'' + sqrt(2) w_b y' + w_b^2 y = w_b^2 a``): the INS integrates its gyros,
so the fast part of its error is the gyros' random walk, and the filter propagates between
fixes with exactly that model. A star tracker fix at ``t_k`` measures the attitude at ``t_k -
latency`` with white noise ``noise_arcsec``: the innovation is ``INS - star tracker = e(t_k -
latency) + v``. The filter runs on the fixes' time line (exact discretisation, Van Loan; time
varying, from the stationary prior), skips the frames without a solution (``availability``,
seeded), and its estimate is carried forward to the present by the model's mean,
``x(t) = Phi(t - t_k + latency) x_k``; the corrected attitude is ``INS - C x(t)``, with its
rates ``C A x(t)`` and ``C A^2 x(t)`` for the reference.

The steady state (python-control ``dlqe``: the a-priori covariance ``P``; after a fix ``P+ = P
- P C' (C P C' + R)^-1 C P``; carried over the latency) is the predicted fused error, which
``tests/test_attitude.py`` checks against the filter run on the model's own realisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..config import DesignError
from ..config.schema import Attitude
from .ins import ARCSEC, AxisErrorModel, InsError, _van_loan

__all__ = ["AxisFilter", "FusedAttitude", "fuse"]

_DAY_S = 86400.0


@dataclass(frozen=True)
class AxisFilter:
    """The star-tracker filter of one attitude axis.

    Attributes
    ----------
    model
        The axis' INS error model.
    period
        Star tracker frame period (s).
    noise
        Star tracker noise (rad, 1 sigma).
    latency
        Age of a fix when it arrives (s).
    """

    model: AxisErrorModel
    period: float
    noise: float
    latency: float = 0.0

    def system(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Continuous ``(A, B, C)``, unit-intensity white inputs ``[w_b, w_s, xi]``."""
        m = self.model
        wn, z = 1.0 / m.tau, m.damping
        a_arw, b_arw = m.arw_system()
        a = np.zeros((6, 6))
        a[1, 2] = 1.0
        a[2, 1], a[2, 2] = -wn * wn, -2.0 * z * wn
        a[3:, 3:] = a_arw
        b = np.zeros((6, 3))
        b[0, 0] = max(abs(m.bias), m.rms, ARCSEC) / math.sqrt(_DAY_S)
        b[2, 1] = math.sqrt(4.0 * z * wn**3) * m.slow_rms
        b[3:, 2:] = b_arw
        c = np.array([[1.0, 1.0, 0.0, 0.0, 1.0, 0.0]])
        return a, b, c

    def prior(self) -> NDArray[np.float64]:
        """The stationary covariance of the states (the bias: its datasheet size)."""
        from scipy.linalg import solve_continuous_lyapunov

        a, b, _c = self.system()
        p = np.zeros((6, 6))
        p[0, 0] = self.model.bias**2
        p[1:3, 1:3] = solve_continuous_lyapunov(a[1:3, 1:3], -b[1:3] @ b[1:3].T)
        p[3:, 3:] = self.model.arw_covariance()
        return 0.5 * (p + p.T)

    def discrete(self, dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(Phi, Q_d)`` over ``dt`` (s)."""
        a, b, _c = self.system()
        return _van_loan(a, b, dt)

    def steady_state(self) -> dict[str, NDArray[np.float64] | float]:
        """The steady-state filter (python-control ``dlqe``): ``P`` (a priori), ``P_post`` (after
        a fix), ``P_now`` (carried over the latency), ``K`` (update gain) and ``rms``, the
        predicted RMS of the fused attitude error at the fixes (rad)."""
        import control

        phi, qd = self.discrete(self.period)
        _a, _b, c = self.system()
        g = np.linalg.cholesky(qd + 1e-30 * np.eye(6))
        _l, p, _e = control.dlqe(phi, g, c, np.eye(6), np.array([[self.noise**2]]))
        p = np.asarray(p)
        c1 = c.reshape(-1)
        s = float(c1 @ p @ c1) + self.noise**2
        k = p @ c1 / s
        pp = p - np.outer(k, c1 @ p)
        if self.latency > 0:
            pl, ql = self.discrete(self.latency)
            pn = pl @ pp @ pl.T + ql
        else:
            pn = pp
        return {"P": p, "P_post": pp, "P_now": pn, "K": k, "rms": math.sqrt(float(c1 @ pn @ c1))}


@dataclass(frozen=True)
class FusedAttitude:
    """The filter's estimate of the INS error on the drive grid and what it did.

    Attributes
    ----------
    estimate
        ``(3, 3, n)``: per axis the estimated INS error, its rate and acceleration (rad, rad/s,
        rad/s^2); the corrected attitude is the INS's minus it.
    fixes, used
        Star tracker frames in the run, and those with a solution.
    predicted_rms
        Steady-state RMS of the fused error per axis at the fixes (rad).
    """

    estimate: NDArray[np.float64]
    fixes: int
    used: int
    predicted_rms: tuple[float, float, float]

    def to_dict(self) -> dict:
        """JSON summary (arcsec)."""
        return {"fixes": self.fixes, "used": self.used,
                "predicted_rms_arcsec": dict(zip(("roll", "pitch", "heading"),
                                                 (r / ARCSEC for r in self.predicted_rms), strict=True))}


def _whole(value_s: float, dt: float, key: str, allow_zero: bool) -> int:
    n = round(value_s / dt)
    if abs(value_s - n * dt) > 1e-6 * dt or (n < 1 and not allow_zero):
        raise DesignError(f"[attitude] {key} = {value_s:g} s: expected a whole number of drive periods dt = {dt:g} s")
    return int(n)


def run_filter(filt: AxisFilter, z: NDArray[np.float64], have: NDArray[np.bool_]) -> NDArray[np.float64]:
    """The time-varying filter over the fixes ``z`` (rad; ``have`` False: no solution, predict
    only). Returns the state estimate after each fix's update, ``(n_fix, 6)``, for the fix's
    measurement time."""
    phi, qd = filt.discrete(filt.period)
    _a, _b, c = filt.system()
    c = c.reshape(-1)
    r = filt.noise**2
    x = np.zeros(6)
    p = filt.prior()
    out = np.empty((z.size, 6))
    for k in range(z.size):
        if k > 0:
            x = phi @ x
            p = phi @ p @ phi.T + qd
        if have[k]:
            pc = p @ c
            s = float(c @ pc) + r
            kk = pc / s
            x = x + kk * (z[k] - c @ x)
            ikc = np.eye(6) - np.outer(kk, c)
            p = ikc @ p @ ikc.T + r * np.outer(kk, kk)  # Joseph form
        out[k] = x
    return out


def fuse(att: Attitude, err: InsError, n: int) -> FusedAttitude:
    """The star-tracker filter of every axis over a run of ``n`` drive samples.

    Parameters
    ----------
    att
        ``[attitude]``.
    err
        The INS error realisation (datasheet model: it carries its grid and models).
    n
        Drive samples of the run (``t_k = k err.dt``).
    """
    if err.models is None or err.fast is None:
        raise DesignError("[attitude]: the star-tracker filter needs the datasheet INS model ([ins] model = 'datasheet')")
    dt = err.dt
    f = _whole(1.0 / att.rate_hz, dt, "rate_hz (its frame period)", False)
    lat = _whole(att.latency_s, dt, "latency_s", True)
    e = err.on_grid(n)[:, 0]  # (3, n) the INS error itself
    arrive = np.arange(f - 1 + lat, n, f)  # the fix measuring sample k - lat arrives at k
    meas_at = arrive - lat
    noise_ss, avail_ss = np.random.SeedSequence(att.seed).spawn(2)
    v = np.random.default_rng(noise_ss).standard_normal((arrive.size, 3)) * att.noise_arcsec * ARCSEC
    have = np.random.default_rng(avail_ss).random(arrive.size) < att.availability
    est = np.zeros((3, 3, n))
    tau = (lat + np.arange(f)) * dt  # from a fix's measurement time to the samples it serves
    pred = []
    for i, m in enumerate(err.models):
        filt = AxisFilter(m, f * dt, att.noise_arcsec * ARCSEC, lat * dt)
        pred.append(float(filt.steady_state()["rms"]))
        xs = run_filter(filt, e[i, meas_at] + v[:, i], have)
        a, _b, c = filt.system()
        from scipy.linalg import expm

        rows = []
        for t in tau:
            ph = expm(a * t)
            rows.append(np.vstack([c @ ph, c @ a @ ph, c @ a @ a @ ph]))
        mats = np.stack(rows)  # (f, 3, 6)
        vals = np.einsum("fdj,kj->dkf", mats, xs).reshape(3, -1)  # fix k serves samples arrive[k] + 0..f-1
        idx = (arrive[:, None] + np.arange(f)[None, :]).reshape(-1)
        keep = idx < n
        est[i][:, idx[keep]] = vals[:, keep]
    return FusedAttitude(est, int(arrive.size), int(have.sum()), tuple(pred))  # type: ignore[arg-type]
