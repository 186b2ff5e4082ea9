"""Robustness of a sampled SISO loop from its frequency response: closed-loop stability by the
Nyquist criterion, the margins GM/PM, the sensitivity peaks Ms/Mt and the disk margin.

Why Nyquist and not the closed-loop eigenvalues
-----------------------------------------------
A drive loop has up to four open-loop poles at ``z = 1`` (the axis' two integrations and the
controller's integrators). The closed-loop poles near ``z = 1`` of a slow loop form a cluster
whose eigenvalues a state-space realisation gives only to ~``eps^(1/4)`` (measured: poles at
``1 - 2e-5`` returned as ``1 + 1.1e-4``, an "unstable" loop that is stable). The frequency
response of the loop is computed accurately block by block, so the argument principle on it
decides stability exactly; the eigenvalues serve only where they are well away from the
unit circle.

The count (``z`` on the unit circle counter-clockwise, indented *outside* around the
``n1`` open-loop poles at ``z = 1`` so that they count as inside): the closed loop has
``Z = P - Delta arg(1 + L) / (2 pi)`` poles outside the unit circle, ``P`` the open-loop poles
outside. By the conjugate symmetry ``Delta arg = 2 Delta_(0+ -> pi) arg(1 + L) - n1 pi`` (the
small arc around ``z = 1`` turns ``(z - 1)^-n1`` by ``-n1 pi``).

Disk margin
-----------
The balanced (skew 0) disk margin ``alpha = 1 / max |S - T| / 2 = 2 / max |(1 - L)/(1 + L)|``
(Seiler, Packard, Gahinet, *An introduction to disk margins*, IEEE CSM 2020): the loop stays
stable for every simultaneous gain and phase change in the disk it defines, i.e. gains in
``[(2 - alpha)/(2 + alpha), (2 + alpha)/(2 - alpha)]`` together with phases up to
``2 atan(alpha / 2)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "LoopRobustness",
    "nyquist_unstable_poles",
    "grid_margins",
    "frd_margins",
    "disk_margin",
    "robustness",
]


#: poles closer than this to ``z = 1`` count as the loop's integrators (on the contour's indentation)
AT_ONE = 1e-6


def _split_poles(poles: NDArray[np.complex128]) -> tuple[int, int, list[tuple[float, int]], bool]:
    """``(n1, p_out, on_circle, at_minus_one)``: poles at ``z = 1``, strictly outside, the other
    poles on the circle in the upper half-plane as ``(angle, multiplicity)``, any at ``z = -1``."""
    p = np.asarray(poles, complex).reshape(-1)
    at1 = np.abs(p - 1.0) < AT_ONE
    rest = p[~at1]
    r = np.abs(rest)
    on = rest[np.abs(r - 1.0) <= 1e-10]
    minus1 = bool(np.any(np.abs(on + 1.0) < AT_ONE))
    upper = sorted(float(np.angle(q)) for q in on if q.imag > 0 and abs(q + 1.0) >= AT_ONE)
    groups: list[tuple[float, int]] = []
    for a in upper:
        if groups and abs(a - groups[-1][0]) < AT_ONE:
            groups[-1] = (groups[-1][0], groups[-1][1] + 1)
        else:
            groups.append((a, 1))
    return int(at1.sum()), int(np.sum(r > 1.0 + 1e-10)), groups, minus1


def nyquist_unstable_poles(
    lfun: Callable[[NDArray[np.complex128]], NDArray[np.complex128]],
    dt: float,
    poles: NDArray[np.complex128],
    zeros: NDArray[np.complex128] | None = None,
    *,
    n: int = 4000,
    max_refine: int = 40,
) -> int:
    """Closed-loop poles of ``1 / (1 + L)`` outside the unit circle, by the Nyquist criterion.

    Parameters
    ----------
    lfun
        ``z -> L(z)`` (vectorised), accurate on the unit circle.
    dt
        Sample period (s).
    poles, zeros
        Open-loop poles and zeros of ``L`` (their positions set the lowest frequency of the
        contour: well below every corner other than the integrators at ``z = 1``). Open-loop
        poles on the unit circle elsewhere (an undamped mode) are passed on small arcs outside
        the circle, each turning ``1 + L`` by ``-pi`` per pole.
    n
        Initial points of the log-spaced contour; segments on which ``arg(1 + L)`` turns by
        more than 0.5 rad are bisected (at most ``max_refine`` passes).

    Returns
    -------
    int
        The count (0: stable). A closed-loop pole on the unit circle, or an open-loop pole at
        ``z = -1``, counts as one unstable pole.
    """
    n1, p_out, on_circle, minus1 = _split_poles(poles)
    if minus1:
        return max(1, p_out)
    sing = np.concatenate([np.asarray(poles, complex).reshape(-1),
                           np.zeros(0) if zeros is None else np.asarray(zeros, complex).reshape(-1)])
    d = np.abs(sing - 1.0)
    d = d[(d >= AT_ONE) & np.isfinite(d)]
    corner = float(d.min()) / dt if d.size else 1.0 / dt
    w_lo = max(1e-3 * corner, 1e-3 * AT_ONE / dt)
    w = np.geomspace(w_lo, math.pi / dt, n)
    jumps = []  # (w just below, w just above, turn) around the poles on the circle
    for ang, mult in on_circle:
        wa, wb = ang / dt * (1 - 1e-7), ang / dt * (1 + 1e-7)
        w = np.concatenate([w[(w < wa) | (w > wb)], [wa, wb]])
        jumps.append((wa, -math.pi * mult))
    w = np.sort(w)
    skip = np.isin(w[:-1], [j[0] for j in jumps])
    f = 1.0 + lfun(np.exp(1j * w * dt))
    for _ in range(max_refine):
        step = np.abs(np.angle(f[1:] / f[:-1]))
        step[skip] = 0.0
        bad = np.where(step > 0.5)[0]
        if bad.size == 0:
            break
        wm = np.sqrt(w[bad] * w[bad + 1])
        if np.any(wm <= w[bad]) or np.any(wm >= w[bad + 1]):
            return max(1, p_out)  # 1 + L passes through 0 on the circle: a pole on it
        fm = 1.0 + lfun(np.exp(1j * wm * dt))
        w = np.insert(w, bad + 1, wm)
        f = np.insert(f, bad + 1, fm)
        skip = np.insert(skip, bad + 1, False)
    else:
        return max(1, p_out)
    if np.any(np.abs(f) < 1e-12) or not np.all(np.isfinite(f)):
        return max(1, p_out)
    steps = np.angle(f[1:] / f[:-1])
    darg = float(np.sum(steps[~skip])) + sum(j[1] for j in jumps)
    total = 2.0 * darg - n1 * math.pi
    return int(round(p_out - total / (2 * math.pi)))


def grid_margins(lz: NDArray[np.complex128], w: NDArray[np.float64]) -> tuple[float, float, float, float]:
    """``(gm_db, pm_deg, crossover_rad_s, ms)`` of a sampled loop.

    ``gm_db``: the smallest upper gain margin (factor > 1 to the ``-1`` point, over all
    crossings of the negative real axis inside the unit circle; ``inf`` if none); ``pm_deg``:
    the smallest phase margin (signed, its absolute value the smallest) over all gain
    crossovers (``inf`` if none), ``crossover_rad_s`` where it occurs; ``ms = max |1/(1+L)|``.
    Crossings are found by linear interpolation between grid points.
    """
    mag = np.abs(lz)
    idx = np.where(np.diff(np.sign(mag - 1.0)) != 0)[0]
    pm, wc = math.inf, math.nan
    for i in idx:
        t = (1 - mag[i]) / (mag[i + 1] - mag[i])
        lc = lz[i] + t * (lz[i + 1] - lz[i])
        p = math.degrees(float(np.angle(-lc)))
        if abs(p) < abs(pm):
            pm, wc = p, float(w[i] + t * (w[i + 1] - w[i]))
    im = lz.imag
    jdx = np.where((np.diff(np.sign(im)) != 0) & (lz.real[:-1] < 0))[0]
    gm = math.inf
    for j in jdx:
        t = im[j] / (im[j] - im[j + 1])
        re = lz.real[j] + t * (lz.real[j + 1] - lz.real[j])
        if re < 0 and -re < 1:
            gm = min(gm, -20 * math.log10(-re))
    return gm, pm, wc, float(np.abs(1 / (1 + lz)).max())


def frd_margins(lz: NDArray[np.complex128], w: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """``(gm, pm_deg, w_180, wc)`` of a sampled loop, python-control's ``stability_margins`` of
    ``frd(lz, w)`` (``returnall=True``, its FRD method) computed the same way, faster.

    The same interpolating spline of the response (``splprep``, ``s = 0``, weights
    ``1 / (|L| + 0.001)``), the same sign changes on the grid and the same ``brentq`` roots of
    the phase (``angle(-L)``) and of ``|L| - 1``, so the same numbers bit for bit; but the
    spline is built once, evaluated over the grid in one call instead of point by point, and
    the stability-margin search (``wms``, a ``minimize_scalar`` per local minimum of
    ``|1 + L|``), which seadrive does not use, is left out.

    Parameters
    ----------
    lz
        The loop's frequency response ``L(e^{j w T})`` (complex) at ``w``.
    w
        Increasing angular frequencies (rad/s), at least two.

    Returns
    -------
    gm, pm_deg, w_180, wc
        Gain margins (factors) at the phase crossovers ``w_180`` (rad/s) where the loop is
        on the negative real half-axis, and phase margins (deg) at the gain crossovers ``wc``
        (rad/s), each sorted by frequency.
    """
    from scipy.interpolate import splev, splprep
    from scipy.optimize import brentq

    lz = np.asarray(lz, complex).reshape(-1)
    w = np.asarray(w, float).reshape(-1)
    if w.size < 2 or w.size != lz.size:
        raise ValueError(f"frd_margins: expected at least two frequencies and as many responses, got {w.size} and {lz.size}")
    if np.any(np.diff(w) <= 0):
        raise ValueError("frd_margins: the frequencies must increase")
    degree = 3 if w.size > 3 else w.size - 1
    tck, _u = splprep(u=w, x=[lz.real, lz.imag], w=1.0 / (np.abs(lz) + 0.001), s=0.0, k=degree)

    def resp(x):
        x = np.asarray(x, float)
        if x.size == 0:
            return np.zeros(x.shape, complex)
        re, im = splev(x, tck, der=0)
        return re + 1.0j * im

    on_grid = resp(w)
    widx = np.where(np.diff(np.sign(np.angle(-on_grid))))[0]
    widx = widx[np.real(resp(w[widx])) <= 0]
    w_180 = np.array([brentq(lambda x: np.angle(-resp(x)), w[i], w[i + 1]) for i in widx])
    widx = np.where(np.diff(np.sign(np.abs(on_grid) - 1)))[0]
    wc = np.array([brentq(lambda x: np.abs(resp(x)) - 1, w[i], w[i + 1]) for i in widx])
    with np.errstate(all="ignore"):  # |L| = 0 gives an infinite margin
        gm = 1.0 / np.abs(resp(w_180))
    pm = np.remainder(np.angle(resp(wc), deg=True), 360.0) - 180.0
    return gm, pm, w_180, wc


def disk_margin(lz: NDArray[np.complex128]) -> float:
    """Balanced disk margin ``alpha = 2 / max |(1 - L)/(1 + L)|`` of a sampled loop (see the module)."""
    return float(2.0 / np.abs((1.0 - lz) / (1.0 + lz)).max())


@dataclass(frozen=True)
class LoopRobustness:
    """Every robustness figure of one loop ``L`` broken at the plant input.

    Attributes
    ----------
    gm_db, pm_deg, crossover_hz
        Smallest upper gain margin (dB), smallest phase margin (deg) and its gain crossover (Hz).
    ms, mt
        Peaks of ``|1/(1+L)|`` and ``|L/(1+L)|``.
    disk_margin
        Balanced disk margin ``alpha``; ``disk_gm_db``, ``disk_pm_deg`` the gain and phase
        variations it guarantees (each alone).
    unstable_poles
        Closed-loop poles outside the unit circle (Nyquist count).
    """

    gm_db: float
    pm_deg: float
    crossover_hz: float
    ms: float
    mt: float
    disk_margin: float
    disk_gm_db: float
    disk_pm_deg: float
    unstable_poles: int

    @property
    def stable(self) -> bool:
        """No closed-loop pole outside the unit circle."""
        return self.unstable_poles == 0

    def meets(self, gm_db: float, pm_deg: float, ms: float, mt: float = math.inf, disk: float = 0.0) -> bool:
        """Stable and every figure within the bounds (``GM >= gm_db``, ``PM >= pm_deg``, ...)."""
        return (self.stable and self.gm_db >= gm_db and self.pm_deg >= pm_deg and self.ms <= ms
                and self.mt <= mt and self.disk_margin >= disk)

    def to_dict(self) -> dict[str, Any]:
        """JSON form (``inf`` as a string)."""
        d = asdict(self)
        d["stable"] = self.stable
        return {k: (str(v) if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def _refined_peak(lfun, dt: float, w: NDArray[np.float64], lz: NDArray[np.complex128], fn, *, top: int = 4,
                  n: int = 81) -> float:
    """The peak of ``fn(L)`` over frequency: the grid's, refined on a dense grid between the
    neighbours of its ``top`` largest local maxima (a lightly damped resonance is narrower
    than a log grid's step)."""
    v = fn(lz)
    peak = float(v.max())
    inner = np.where((v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:]))[0] + 1
    for i in inner[np.argsort(v[inner])[::-1][:top]]:
        wr = np.linspace(w[i - 1], w[i + 1], n)
        peak = max(peak, float(fn(lfun(np.exp(1j * wr * dt))).max()))
    return peak


def _disk_figures(alpha: float) -> tuple[float, float]:
    if alpha >= 2.0:
        return math.inf, 90.0
    return 20 * math.log10((2 + alpha) / (2 - alpha)), math.degrees(2 * math.atan(alpha / 2))


def robustness(
    lfun: Callable[[NDArray[np.complex128]], NDArray[np.complex128]],
    dt: float,
    poles: NDArray[np.complex128],
    zeros: NDArray[np.complex128] | None = None,
    w: NDArray[np.float64] | None = None,
) -> LoopRobustness:
    """All the figures of :class:`LoopRobustness` for the loop ``z -> L(z)``.

    Parameters
    ----------
    lfun
        ``z -> L(z)``, vectorised.
    dt
        Sample period (s).
    poles, zeros
        Open-loop poles (and zeros) of ``L`` (for the Nyquist count).
    w
        Frequencies (rad/s) of the margin and peak search (default: log-spaced from 1e-3 Hz to
        0.999 Nyquist, 2000 points).
    """
    if w is None:
        w = 2 * np.pi * np.logspace(-3, math.log10(0.999 / (2 * dt)), 2000)
    lz = lfun(np.exp(1j * w * dt))
    gm, pm, wc, _ = grid_margins(lz, w)
    ms = _refined_peak(lfun, dt, w, lz, lambda x: np.abs(1 / (1 + x)))
    mt = _refined_peak(lfun, dt, w, lz, lambda x: np.abs(x / (1 + x)))
    alpha = 2.0 / _refined_peak(lfun, dt, w, lz, lambda x: np.abs((1 - x) / (1 + x)))
    dgm, dpm = _disk_figures(alpha)
    nu = nyquist_unstable_poles(lfun, dt, poles, zeros)
    return LoopRobustness(gm, pm, wc / (2 * math.pi), ms, mt, alpha, dgm, dpm, nu)
