"""The cascade's blocks as discrete polynomials and state spaces, the loop broken at the plant input,
and its margins (GM, PM, Ms, Mt) from the frequency response."""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "controller_blocks",
    "controller_polys",
    "controller_tf",
    "controller_ss",
    "loop_tf",
    "LoopMetrics",
    "margins",
    "sensitivity_peaks",
    "loop_response",
    "loop_ss",
    "loop_metrics",
]


# --------------------------------------------------------------------------------------
# controller blocks (z-domain polynomials, descending powers)
# --------------------------------------------------------------------------------------
Poly = tuple[NDArray[np.float64], NDArray[np.float64]]


def _zdelay(m: int, dt: float) -> control.TransferFunction:
    den = np.zeros(m + 1)
    den[0] = 1.0
    return control.tf([1.0], den, dt)


def _pi(k: float, w: float, dt: float) -> Poly:
    """``k (1 + w T z/(z-1))``."""
    if w == 0:
        return np.array([k]), np.array([1.0])
    return np.array([k * (1 + w * dt), -k]), np.array([1.0, -1.0])


def _lead_poly(wz: float, wp: float, dt: float) -> Poly:
    """``(1 + s/wz) / (1 + s/wp)`` by Tustin's rule ``s = (2/T)(z-1)/(z+1)`` (unit gain at ``z = 1``)."""
    c = 2.0 / dt
    num = np.array([1 + c / wz, 1 - c / wz])
    den = np.array([1 + c / wp, 1 - c / wp])
    return num / den[0], den / den[0]


def _notch_poly(wn: float, zz: float, zp: float, dt: float) -> Poly:
    c = wn / math.tan(wn * dt / 2)
    num = np.array([c * c + 2 * zz * wn * c + wn * wn, 2 * (wn * wn - c * c), c * c - 2 * zz * wn * c + wn * wn])
    den = np.array([c * c + 2 * zp * wn * c + wn * wn, 2 * (wn * wn - c * c), c * c - 2 * zp * wn * c + wn * wn])
    return num / den[0], den / den[0]


def controller_blocks(g: AxisGains) -> dict[str, Poly]:
    """The blocks of the feedback part as z-polynomials ``(num, den)`` (see the module docstring).

    Keys ``Cv`` (the speed PI, times the lead when there is one), ``Cp, D, N, Q, Dd (Jn Delta^2/T^2), Mn``.
    """
    dt = g.dt
    a = math.exp(-g.wf * dt)
    cv = _pi(g.kv, g.wi, dt)
    if g.lead is not None:  # the speed PI and the lead in series: one block
        ld = _lead_poly(*g.lead, dt)
        cv = np.polymul(cv[0], ld[0]), np.polymul(cv[1], ld[1])
    blocks: dict[str, Poly] = {
        "Cv": cv,
        "Cp": _pi(g.kp, g.wpi, dt),
        "D": (np.array([(1 - a) / dt, -(1 - a) / dt]), np.array([1.0, -a])),
        "N": (np.array([1.0]), np.array([1.0])) if g.notch is None else _notch_poly(*g.notch, dt),
    }
    if g.observer:
        b = math.exp(-g.wq * dt)
        blocks["Q"] = (np.array([(1 - b) ** 2, 0.0, 0.0]), np.array([1.0, -2 * b, b * b]))
        blocks["Dd"] = (g.inertia / dt**2 * np.array([1.0, -2.0, 1.0]), np.array([1.0, 0.0, 0.0]))
        m = g.delay_samples
        den = np.zeros(m + 3)
        den[0] = 1.0
        num = np.zeros(m + 3)
        num[m + 1] = 0.5
        num[m + 2] = 0.5
        blocks["Mn"] = (np.trim_zeros(num, "f"), den)
    return blocks


def _tf(p: Poly, dt: float) -> control.TransferFunction:
    return control.tf(p[0], p[1], dt)


def controller_polys(g: AxisGains) -> Poly:
    """``(num, den)`` of ``K(z)`` by polynomial products of the blocks (no cancellation).

    ``K = nN A dMn / (dCv dCp dD dDd (dN dQ dMn - nN nQ nMn))`` with ``A = nCv (nCp dD +
    nD dCp) dQ dDd + nQ nDd dCv dCp dD`` (the common ``dQ`` cancelled exactly); without the
    observer ``K = nN nCv (nCp dD + nD dCp) / (dN dCv dCp dD)``.
    """
    b = controller_blocks(g)
    pm_ = np.polymul
    (ncv, dcv), (ncp, dcp), (nd, dd), (nn, dn) = b["Cv"], b["Cp"], b["D"], b["N"]
    kth_n = pm_(ncv, np.polyadd(pm_(ncp, dd), pm_(nd, dcp)))
    kth_d = pm_(dcv, pm_(dcp, dd))
    if not g.observer:
        return pm_(nn, kth_n), pm_(dn, kth_d)
    (nq, dq), (ndd, ddd), (nmn, dmn) = b["Q"], b["Dd"], b["Mn"]
    a = np.polyadd(pm_(pm_(kth_n, dq), ddd), pm_(pm_(nq, ndd), kth_d))
    num = pm_(pm_(nn, a), dmn)
    den = pm_(pm_(kth_d, ddd), np.polysub(pm_(pm_(dn, dq), dmn), pm_(pm_(nn, nq), nmn)))
    return num, den


def controller_tf(g: AxisGains) -> control.TransferFunction:
    """``K(z)`` of ``tau = -K th_m`` (python-control), from :func:`controller_polys`."""
    num, den = controller_polys(g)
    return control.tf(num / den[0], den / den[0], g.dt)


def controller_ss(g: AxisGains) -> control.StateSpace:
    """``K(z)`` as a state-space model interconnected from the low-order blocks.

    Well conditioned (the high-order polynomial of :func:`controller_tf` is not, with its
    poles clustered at ``z = 1``); used for closed-loop poles and responses.
    """
    b = {k: control.tf2ss(_tf(v, g.dt)) for k, v in controller_blocks(g).items()}
    kth = control.series(control.parallel(b["Cp"], b["D"]), b["Cv"])
    if not g.observer:
        return control.series(kth, b["N"])
    return control.series(control.parallel(kth, control.series(b["Dd"], b["Q"])), _fgain_ss(g))


def _roots(poly: NDArray[np.float64]) -> NDArray[np.complex128]:
    """Roots of a polynomial, trailing zero coefficients taken as exact roots at 0."""
    poly = np.asarray(poly, float).reshape(-1)
    nonzero = np.flatnonzero(poly)  # the leading and trailing zeros trimmed (np.trim_zeros, faster)
    if nonzero.size == 0:
        return np.zeros(0, complex)
    core = poly[nonzero[0] : nonzero[-1] + 1]
    nz = len(poly) - 1 - int(nonzero[-1])
    r = np.roots(core) if len(core) > 1 else np.array([])
    return np.concatenate([r.astype(complex), np.zeros(nz, complex)])


_ZPK: dict[Any, tuple[NDArray, NDArray]] = {}


def _controller_zpk(g: AxisGains) -> tuple[NDArray, NDArray]:
    """Zeros and poles of ``K(z)`` block by block; the integrators' poles at ``z = 1`` exact.

    Kept per gains (a pure function of ``g``: the synthesis asks for the same gains' roots
    once per plant variant); copies are returned."""
    if g not in _ZPK:
        if len(_ZPK) > 4096:
            _ZPK.clear()
        _ZPK[g] = _controller_zpk_of(g)
    zeros, poles = _ZPK[g]
    return zeros.copy(), poles.copy()


def _controller_zpk_of(g: AxisGains) -> tuple[NDArray, NDArray]:
    b = controller_blocks(g)
    (ncv, dcv), (ncp, dcp), (nd, dd), (nn, dn) = b["Cv"], b["Cp"], b["D"], b["N"]
    kth_n = np.polymul(ncv, np.polyadd(np.polymul(ncp, dd), np.polymul(nd, dcp)))
    kth_d = np.polymul(dcv, np.polymul(dcp, dd))
    poles = [np.ones(1 + (g.wpi > 0)), _roots(dd)]
    if g.lead is not None:
        poles.append(_roots(_lead_poly(*g.lead, g.dt)[1]))
    if not g.observer:
        return np.concatenate([_roots(nn), _roots(kth_n)]), np.concatenate(poles + [_roots(dn)])
    (nq, dq), (ndd, ddd), (nmn, dmn) = b["Q"], b["Dd"], b["Mn"]
    a = np.polyadd(np.polymul(np.polymul(kth_n, dq), ddd), np.polymul(np.polymul(nq, ndd), kth_d))
    dob = np.polysub(np.polymul(np.polymul(dn, dq), dmn), np.polymul(np.polymul(nn, nq), nmn))
    dob, _ = np.polydiv(dob, np.array([1.0, -1.0]))  # the observer's integrator, exactly at 1
    zeros = np.concatenate([_roots(nn), _roots(a), np.zeros(len(dmn) - 1, complex)])
    poles += [_roots(ddd), _roots(dob), np.ones(1)]
    return zeros, np.concatenate(poles)


def _plant_zpk(pm: control.StateSpace) -> tuple[NDArray, NDArray]:
    """Zeros and poles of the SISO discrete plant (poles at ``z = 1`` snapped to exactly 1)."""
    poles = np.linalg.eigvals(pm.A).astype(complex)
    poles[np.abs(poles - 1) < 1e-7] = 1.0
    zeros = np.asarray(control.zeros(pm), complex)
    zeros = zeros[np.isfinite(zeros)]
    return zeros, poles


def _real_poly(roots: NDArray) -> NDArray[np.float64]:
    return np.real(np.poly(roots)) if len(roots) else np.array([1.0])


def _fgain_ss(g: AxisGains) -> control.StateSpace:
    """``tau_c -> tau``: the notch, and with the observer ``N/(1 - N Q Mn)``."""
    b = {k: control.tf2ss(_tf(v, g.dt)) for k, v in controller_blocks(g).items()}
    if not g.observer:
        return b["N"]
    return control.feedback(b["N"], control.series(b["Mn"], b["Q"]), sign=+1)


def loop_tf(g: AxisGains, pm: control.StateSpace) -> control.TransferFunction:
    """Open loop ``L = K(z) Pm(z)`` broken at the plant input, as a transfer function.

    Built from the zeros and poles of the controller's blocks and of the plant (the poles
    at ``z = 1`` exact, common roots at 0 cancelled), the gain matched to the block-wise
    frequency response at the speed crossover. Plain polynomial algebra (``ss2tf``, tf
    products) loses the low-frequency accuracy with four poles at ``z = 1``.
    """
    kz, kp_ = _controller_zpk(g)
    pz, pp = _plant_zpk(pm)
    zeros = np.concatenate([kz, pz])
    poles = np.concatenate([kp_, pp])
    n0 = min(int(np.sum(zeros == 0)), int(np.sum(poles == 0)))
    zeros = np.concatenate([zeros[zeros != 0], np.zeros(int(np.sum(zeros == 0)) - n0)])
    poles = np.concatenate([poles[poles != 0], np.zeros(int(np.sum(poles == 0)) - n0)])
    num, den = _real_poly(zeros), _real_poly(poles)
    w0 = g.kv / g.inertia if g.inertia > 0 else 1.0
    z0 = np.exp(1j * min(w0, 0.5 * math.pi / g.dt) * g.dt)
    ref = _k_fr(g, np.array([z0]))["K"][0] * complex(np.asarray(pm(z0)).reshape(-1)[0])
    k = ref / (np.polyval(num, z0) / np.polyval(den, z0))
    return control.tf(float(np.real(k)) * num, den, g.dt)


def _fr(p: Poly, z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    return np.polyval(p[0], z) / np.polyval(p[1], z)


def _k_fr(g: AxisGains, z: NDArray[np.complex128]) -> dict[str, NDArray[np.complex128]]:
    """Frequency responses of K, of the reference paths and of the blocks at ``z``."""
    b = {k: _fr(v, z) for k, v in controller_blocks(g).items()}
    kth = b["Cv"] * (b["Cp"] + b["D"])
    if g.observer:
        den = 1 - b["N"] * b["Q"] * b["Mn"]
        k = b["N"] * (kth + b["Q"] * b["Dd"]) / den
        fg = b["N"] / den
    else:
        k = b["N"] * kth
        fg = b["N"]
    b["K"] = k
    b["F"] = fg  # tau_c -> tau
    return b


# --------------------------------------------------------------------------------------
# metrics
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LoopMetrics:
    """Margins and peaks of one loop ``L``.

    ``gm_db`` is the smallest *upper* gain margin (the factor > 1 by which the loop gain may
    grow before instability, over all phase crossovers; ``inf`` if none); ``pm_deg`` the
    smallest phase margin over all gain crossovers, ``crossover_hz`` the gain crossover at
    which it occurs; ``ms = max |1/(1+L)|``, ``mt = max |L/(1+L)|`` over the grid of
    :func:`frequency_grid`; ``bandwidth_hz`` the -3 dB bandwidth of the position tracking
    ``th/r_m`` (feedback only, no feed-forward); ``stable``: closed-loop poles inside the unit circle.
    """

    gm_db: float
    pm_deg: float
    crossover_hz: float
    bandwidth_hz: float
    ms: float
    mt: float
    stable: bool


def frequency_grid(dt: float, n: int = 2000) -> NDArray[np.float64]:
    """Angular frequencies (rad/s) of the peak search: log-spaced from 1e-3 Hz to 0.999 Nyquist."""
    return 2 * np.pi * np.logspace(-3, math.log10(0.999 / (2 * dt)), n)


def margins(loop: control.StateSpace | control.FrequencyResponseData) -> tuple[float, float, float]:
    """``(gm_db, pm_deg, crossover_hz)`` of a discrete loop with python-control.

    ``stability_margins(frd(loop, frequency_grid(dt)), returnall=True)`` (computed as
    python-control does, by :func:`seadrive.controllers.margins.frd_margins`): the upper gain
    margin (smallest GM > 1), the smallest |PM| and the crossover where it occurs (see
    :class:`LoopMetrics`). The loop is evaluated from its state-space form: python-control's
    polynomial methods (and any evaluation of the ``num/den`` coefficients) are not accurate
    for a loop with four poles at ``z = 1`` sampled at 2 kHz.
    """
    from ..margins import frd_margins

    if not isinstance(loop, control.FrequencyResponseData):
        loop = control.frd(loop, frequency_grid(loop.dt))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _w180, wc = frd_margins(np.asarray(loop.frdata).reshape(-1), np.asarray(loop.omega, float))
    gm = np.asarray(gm, float)
    up = gm[gm > 1.0]
    gm_db = float(20 * np.log10(up.min())) if up.size else math.inf
    pm = np.asarray(pm, float)
    if pm.size:
        i = int(np.argmin(np.abs(pm)))
        return gm_db, float(pm[i]), float(np.asarray(wc)[i] / (2 * math.pi))
    return gm_db, math.inf, math.nan


def sensitivity_peaks(lz: NDArray[np.complex128]) -> tuple[float, float]:
    """``(Ms, Mt)``: peaks of ``|1/(1+L)|`` and ``|L/(1+L)|`` of a sampled loop ``L``."""
    sens = 1.0 / (1.0 + lz)
    return float(np.abs(sens).max()), float(np.abs(lz * sens).max())


def _ss_response(sys: control.StateSpace, z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """SISO ``C (zI - A)^-1 B + D`` at many ``z``.

    By one eigen-decomposition when ``A`` is well diagonalisable (fast); otherwise (a
    defective ``A``: a rigid axis or a two-mass axis without viscous friction has a double
    pole at ``z = 1``, a Jordan block, whose eigenvectors are parallel) by a linear solve at
    every ``z``."""
    a = np.asarray(sys.A, float)
    b = np.asarray(sys.B, float)
    c = np.asarray(sys.C, float)
    d = float(np.asarray(sys.D).reshape(-1)[0])
    lam, v = np.linalg.eig(a)
    if np.linalg.cond(v) < 1e6:
        cb = (c @ v).reshape(-1) * np.linalg.solve(v, b).reshape(-1)
        return (cb[None, :] / (z[:, None] - lam[None, :])).sum(axis=1) + d
    n = a.shape[0]
    zi = np.asarray(z, complex)[:, None, None] * np.eye(n)[None] - a[None]
    x = np.linalg.solve(zi, np.broadcast_to(b.astype(complex), (len(z), n, 1)))
    return (c @ x).reshape(-1) + d


def solve_response(sys: control.StateSpace, z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """SISO ``C (zI - A)^-1 B + D`` at many ``z`` by a linear solve at each ``z``: python-control's
    ``sys(z)`` (its evaluation without slycot: ``solve(z I - A, B)`` point by point), the solves
    batched in numpy (the same LAPACK ``gesv`` per point, equal to rounding; measured equal
    bit for bit on the drive models)."""
    a = np.asarray(sys.A, float)
    n = a.shape[0]
    zz = np.asarray(z, complex).reshape(-1)
    if n <= 1:  # python-control's own closed forms for 0 and 1 state
        return np.asarray(sys(zz), complex).reshape(-1)
    b = np.asarray(sys.B, float).astype(complex)
    c = np.asarray(sys.C, float)
    d = np.asarray(sys.D, float).reshape(-1)[0]
    out = np.empty(zz.size, complex)
    eye = np.eye(n)
    for i in range(0, zz.size, 4096):  # chunks: bounded memory
        zc = zz[i : i + 4096]
        try:
            x = np.linalg.solve(zc[:, None, None] * eye - a, np.broadcast_to(b, (zc.size, n, 1)))
        except np.linalg.LinAlgError:  # z at a pole: python-control's own handling of that point
            out[i : i + 4096] = np.asarray(sys(zc), complex).reshape(-1)
            continue
        out[i : i + 4096] = (c @ x).reshape(-1) + d
    return out


def step_output(sys: control.StateSpace, n: int) -> NDArray[np.float64]:
    """Unit-step response ``y_0 .. y_(n-1)`` of a SISO discrete system from rest.

    The recurrence of python-control's ``step_response`` (scipy's ``dlsim``:
    ``x_(k+1) = A x_k + B``, ``y_k = C x_k + D``) with the same matrix-vector products, so the
    same numbers (measured equal bit for bit on the drive's closed loops), without the
    per-sample interpolation and bookkeeping that make ``dlsim`` three times slower.

    Parameters
    ----------
    sys
        Discrete SISO state space.
    n
        Number of samples (the response at ``t = k dt``, ``k < n``).
    """
    a = np.asarray(sys.A, float)
    b = np.asarray(sys.B, float)[:, 0]
    c = np.asarray(sys.C, float)
    d = np.asarray(sys.D, float).reshape(-1)[0]
    if not sys.isdtime(strict=True) or c.shape[0] != 1 or np.asarray(sys.B).shape[1] != 1:
        raise ValueError("step_output: expected a discrete SISO system")
    x = np.zeros((max(int(n), 1), a.shape[0]))
    xi = x[0]
    for k in range(int(n) - 1):
        xi = a @ xi + b
        x[k + 1] = xi
    return (x @ c[0] + d)[: int(n)]


def loop_response(g: AxisGains, pm: control.StateSpace, w: NDArray[np.float64]) -> NDArray[np.complex128]:
    """``L(e^{j w T})`` evaluated block by block (accurate at every frequency)."""
    z = np.exp(1j * w * g.dt)
    return _k_fr(g, z)["K"] * _ss_response(pm, z)


def _grid_margins(lz: NDArray[np.complex128], w: NDArray[np.float64]) -> tuple[float, float, float]:
    """Fast margins from a sampled loop (used inside the bisection only)."""
    mag = np.abs(lz)
    idx = np.where(np.diff(np.sign(mag - 1.0)) != 0)[0]
    pms = []
    for i in idx:
        t = (1 - mag[i]) / (mag[i + 1] - mag[i])
        lc = lz[i] + t * (lz[i + 1] - lz[i])
        pms.append(math.degrees(np.angle(-lc)))
    pm = min(pms, key=abs) if pms else math.inf
    im = lz.imag
    jdx = np.where((np.diff(np.sign(im)) != 0) & (lz.real[:-1] < 0))[0]
    gms = []
    for j in jdx:
        t = im[j] / (im[j] - im[j + 1])
        re = lz.real[j] + t * (lz.real[j + 1] - lz.real[j])
        if re < 0 and -re < 1:
            gms.append(-20 * math.log10(-re))
    gm = min(gms) if gms else math.inf
    return gm, pm, float(np.abs(1 / (1 + lz)).max())


def _stable(g: AxisGains, pm: control.StateSpace) -> bool:
    """No closed-loop pole outside the unit circle, by the Nyquist criterion on the block-wise
    frequency response (:func:`seadrive.controllers.margins.nyquist_unstable_poles`; the
    closed-loop eigenvalues of a slow loop, clustered at ``z = 1``, are not accurate enough)."""
    from ..margins import nyquist_unstable_poles

    kz, kp_ = _controller_zpk(g)
    cached = pm.__dict__.get("_seadrive_zpk")  # the plant's factored form, once per plant object
    if cached is None:
        pz, pp = _plant_zpk(pm)
        cached = pm.__dict__["_seadrive_zpk"] = (pz, pp, plant_response_zpk(pm, pz, pp))
    pz, pp, pfun = cached
    return nyquist_unstable_poles(lambda z: _k_fr(g, z)["K"] * pfun(z), g.dt, np.concatenate([kp_, pp]),
                                  np.concatenate([kz, pz])) == 0


def plant_response_zpk(pm: control.StateSpace, zeros: NDArray | None = None, poles: NDArray | None = None):
    """``z -> Pm(z)`` of a SISO discrete plant in factored form ``k prod(z - z_i) / prod(z - p_i)``,
    the gain matched to the state-space response at a tenth of Nyquist.

    Accurate at every ``z``, also next to a multiple pole at ``z = 1`` (a rigid axis without
    viscous friction), where solving ``(zI - A) x = B`` is not (its condition number grows
    as ``1 / |z - 1|^2``)."""
    if zeros is None or poles is None:
        zeros, poles = _plant_zpk(pm)
    z0 = np.exp(1j * np.array([0.1 * math.pi]))
    ref = _ss_response(pm, z0)[0]

    def factored(z: NDArray[np.complex128]) -> NDArray[np.complex128]:
        num = np.prod(z[:, None] - zeros[None, :], axis=1) if len(zeros) else np.ones(len(z), complex)
        return num / np.prod(z[:, None] - poles[None, :], axis=1)

    k = ref / factored(z0)[0]
    return lambda z: k * factored(np.asarray(z, complex).reshape(-1))


def loop_response_z(g: AxisGains, pm: control.StateSpace, z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """``L(z) = K(z) Pm(z)`` at arbitrary points ``z`` (block by block)."""
    return _k_fr(g, z)["K"] * _ss_response(pm, z)


def loop_ss(g: AxisGains, pm: control.StateSpace) -> control.StateSpace:
    """Open loop ``L = K Pm`` broken at the plant input, state space (well conditioned)."""
    return control.series(controller_ss(g), pm)


def loop_metrics(g: AxisGains, pm: control.StateSpace, loop: control.StateSpace | None = None) -> LoopMetrics:
    """All the metrics of the loop of gains ``g`` on plant ``Pm``.

    GM, PM and crossover by python-control (:func:`margins`) on the frequency response of
    the loop (block by block, equal to that of the state-space ``loop`` stored in
    ``design.json``; ``loop`` given: on that system instead); Ms, Mt and the bandwidth from the block-wise frequency
    response on :func:`frequency_grid`; stability from the closed-loop poles of the
    state-space interconnection.
    """
    w = frequency_grid(g.dt)
    z = np.exp(1j * w * g.dt)
    b = _k_fr(g, z)
    pz = _ss_response(pm, z)
    lz = b["K"] * pz
    gm_db, pm_deg, wc_hz = margins(control.frd(lz, w) if loop is None else loop)
    ms, mt = sensitivity_peaks(lz)
    # th / r_m (feedback only): th = G F Cv Cp r_m / (1 + L), G = Pm z^m the true angle
    tr = np.abs(pz * z ** g.delay_samples * b["F"] * b["Cv"] * b["Cp"] / (1 + lz))
    below = np.where(tr < tr[0] / math.sqrt(2))[0]
    bw = float(w[below[0]] / (2 * math.pi)) if below.size else math.inf
    return LoopMetrics(gm_db, pm_deg, wc_hz, bw, ms, mt, _stable(g, pm))


# --------------------------------------------------------------------------------------
# gains
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AxisGains:
    """The synthesised gains of one axis at one elevation (SI).

    Attributes
    ----------
    axis
        ``"azimuth"`` or ``"elevation"``.
    el
        Elevation (rad) the gains were synthesised for.
    dt
        Sample period (s).
    delay_samples
        Measurement delay ``m`` (samples) the loop and the observer account for.
    inertia
        Nominal inertia ``Jn`` (kg m^2) of the observer and the torque feed-forward.
    kv
        Speed-loop proportional gain (N m s/rad).
    wi
        Speed PI zero (rad/s).
    kp
        Position gain (1/s).
    wpi
        Position PI zero (rad/s); 0 for a P position loop.
    wf
        Corner of the speed estimate's low-pass (rad/s).
    notch
        ``(wn rad/s, zeta_zero, zeta_pole)`` or ``None``.
    observer
        Disturbance observer on.
    wq
        Q-filter corner (rad/s).
    scale
        Bandwidth scale the synthesis applied to the targets (1: targets met).
    current_kp, current_ki
        Gains of the drive's PI current loop that give its bandwidth by pole-zero
        cancellation (V/A, V/(A s)): ``Kp = L wc``, ``Ki = R wc``.
    lead
        ``(wz, wp)`` rad/s of the phase lead ``(1 + s/wz)/(1 + s/wp)`` in series with the speed
        PI (Tustin), or ``None``.
    """

    axis: str
    el: float
    dt: float
    delay_samples: int
    inertia: float
    kv: float
    wi: float
    kp: float
    wpi: float
    wf: float
    notch: tuple[float, float, float] | None
    observer: bool
    wq: float
    scale: float = 1.0
    current_kp: float = 0.0
    current_ki: float = 0.0
    lead: tuple[float, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON form, frequencies also in Hz."""
        d = asdict(self)
        d["el_deg"] = math.degrees(self.el)
        d["speed_bandwidth_hz"] = None
        d["wi_hz"] = self.wi / (2 * math.pi)
        d["kp_hz"] = self.kp / (2 * math.pi)
        d["wq_hz"] = self.wq / (2 * math.pi)
        d["notch_hz"] = None if self.notch is None else self.notch[0] / (2 * math.pi)
        if self.lead is None:
            d.pop("lead")  # (the documents of a cascade without the lead stay as they were)
        else:
            d["lead_hz"] = [v / (2 * math.pi) for v in self.lead]
        d.pop("speed_bandwidth_hz")
        return d
