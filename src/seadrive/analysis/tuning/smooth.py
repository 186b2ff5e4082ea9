"""The cascade's tuning problem in smooth form in CasADi, its gradient by automatic differentiation:
the first stage of each start (L-BFGS-B on its penalty form, :class:`SmoothCascade`).

Everything of :mod:`seadrive.analysis.tuning.evaluate` is written again as CasADi expressions
of the search vector (complex numbers as pairs of real expressions, frequency responses as
rows over the fixed grids): the synthesis' gains (``Kv`` from the crossover rule on the
nominal plant, through a linear interpolant of its response, as
:func:`seadrive.controllers.cascade.synthesis._gains` does), the blocks, ``K``, the reference
path, and per plant the predicted mean squares. The worst case is an epigraph variable ``t``
(``rms^2 <= t^2`` at every plant, elevation and target). The margins become smooth
constraints per plant, each the log-sum-exp (``rho`` sharp) over the margin grid of:

* ``|S|^2 / Ms^2 - 1`` (sensitivity peak; with ``Ms <= 2`` it also bounds GM >= 6 dB),
* ``|T|^2 / Mt^2 - 1``,
* ``|S - T|^2 alpha^2 / 4 - 1`` (the balanced disk margin ``alpha``),
* ``(2 sin(PM/2))^2 exp(-(ln |L|^2 / (2 sigma))^2) - |1 + L|^2`` (the phase margin: at a gain
  crossover ``|1 + L| = 2 sin(PM/2)``; the bump of width ``sigma`` in ``ln |L|`` makes it a
  condition near the crossovers only).

The exact, nonsmooth problem (margins at the crossovers, the Nyquist count) is the second
stage's (:func:`seadrive.analysis.tuning.search.multistart`'s derivative-free polish). The
constrained form solved by IPOPT (``build_nlp`` as it stands, limited-memory Hessian) was
tried and wandered off from the infeasible starts (the design's own point violates the set's
margins); the penalty form reaches the feasible region in a few iterations (measured: 10
L-BFGS-B iterations from the design's point to a point meeting every margin).
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from ...units import ARCSEC
from .cascade import CascadeProblem

__all__ = [
    "build_nlp",
    "SmoothCascade",
]


class _Cx:
    """A complex array as two real CasADi (or numpy) arrays of one shape."""

    __slots__ = ("re", "im")

    def __init__(self, re: Any, im: Any) -> None:
        self.re, self.im = re, im

    @staticmethod
    def of(z: np.ndarray) -> _Cx:
        return _Cx(ca.DM(np.real(z)), ca.DM(np.imag(z)))

    def __add__(self, o: Any) -> _Cx:
        o = _lift(o)
        return _Cx(self.re + o.re, self.im + o.im)

    __radd__ = __add__

    def __sub__(self, o: Any) -> _Cx:
        o = _lift(o)
        return _Cx(self.re - o.re, self.im - o.im)

    def __rsub__(self, o: Any) -> _Cx:
        return _lift(o) - self

    def __mul__(self, o: Any) -> _Cx:
        o = _lift(o)
        return _Cx(self.re * o.re - self.im * o.im, self.re * o.im + self.im * o.re)

    __rmul__ = __mul__

    def __truediv__(self, o: Any) -> _Cx:
        o = _lift(o)
        den = o.re * o.re + o.im * o.im
        return _Cx((self.re * o.re + self.im * o.im) / den, (self.im * o.re - self.re * o.im) / den)

    def __rtruediv__(self, o: Any) -> _Cx:
        return _lift(o) / self

    def abs2(self) -> Any:
        return self.re * self.re + self.im * self.im

    def rows(self, n: int) -> _Cx:
        """A (1, nf) row repeated to (n, nf)."""
        return _Cx(ca.repmat(self.re, n, 1), ca.repmat(self.im, n, 1))


def _lift(o: Any) -> _Cx:
    return o if isinstance(o, _Cx) else _Cx(o, 0.0)


def _row(z: np.ndarray) -> _Cx:
    return _Cx.of(np.asarray(z, complex).reshape(1, -1))


def _blocks(p: dict[str, Any], z: np.ndarray, w: np.ndarray, dt: float, m: int, jn: float, observer: bool,
            notch: bool, wn0: float) -> tuple[_Cx, _Cx, dict[str, _Cx]]:
    """``(K, R)`` rows over ``z`` (and the blocks) for the gains in ``p`` (CasADi scalars)."""
    zc = np.asarray(z, complex).reshape(-1)
    c1 = _row(zc / (zc - 1))
    cv = (1 + p["wi"] * dt * c1) * p["kv"]
    if "wlz" in p:
        cv = cv * _lead(p, _row(2 / dt * (zc - 1) / (zc + 1)))
    cp = (1 + p["wpi"] * dt * c1) * p["kp"]
    a = ca.exp(-p["wf"] * dt)
    d = _row(zc - 1) / (_row(zc) - a) * ((1 - a) / dt)
    if notch:
        wn, zz, zp = p["wn"], p["zz"], p["zp"]
        c = wn / ca.tan(wn * dt / 2)
        z2, z1 = _row(zc * zc), _row(zc)
        num = z2 * (c * c + 2 * zz * wn * c + wn * wn) + z1 * (2 * (wn * wn - c * c)) + (c * c - 2 * zz * wn * c + wn * wn)
        den = z2 * (c * c + 2 * zp * wn * c + wn * wn) + z1 * (2 * (wn * wn - c * c)) + (c * c - 2 * zp * wn * c + wn * wn)
        nn = num / den
    else:
        nn = _Cx(ca.DM.ones(1, zc.size), ca.DM.zeros(1, zc.size))
    kth = cv * (cp + d)
    if observer:
        b = ca.exp(-p["wq"] * dt)
        q1 = _row(zc) / (_row(zc) - b) * (1 - b)
        q = q1 * q1
        dd = _row((1 - 2 / zc + 1 / zc**2) * jn / dt**2)
        mn = _row(0.5 * (zc ** (-(m + 1)) + zc ** (-(m + 2))))
        den_o = 1 - nn * q * mn
        k = nn * (kth + q * dd) / den_o
        f = nn / den_o
    else:
        k, f = nn * kth, nn
    return k, f, {"Cv": cv, "Cp": cp, "D": d, "N": nn}


def _lead(p: dict[str, Any], s: _Cx) -> _Cx:
    """The speed lead ``(1 + s/wz)/(1 + s/wp)`` at the Tustin ``s`` (a row or a point)."""
    return (1 + s * (1 / p["wlz"])) / (1 + s * (1 / p["wlp"]))


def _gain_symbols(prob: CascadeProblem, s: Any, i: int) -> dict[str, Any]:
    """The gains at the set's elevation ``i`` as CasADi expressions of the search vector ``s``:
    the rule of :func:`seadrive.controllers.cascade.synthesis._gains` (``Kv`` at the crossover)."""
    box, ap = prob.box, prob.ap
    dt = ap.dt
    v = {}
    for k, par in enumerate(box.params):
        v[par.key] = ca.exp(s[k]) if par.log else s[k]
    wv = 2 * math.pi * v["speed_bandwidth_hz"]
    p: dict[str, Any] = {
        "wi": wv / v["speed_integral_ratio"], "kp": 2 * math.pi * v["position_bandwidth_hz"],
        "wf": 2 * math.pi * v["speed_filter_hz"],
    }
    p["wpi"] = p["kp"] * v["position_integral"]
    p["wq"] = 2 * math.pi * v["observer_bandwidth_hz"] if "observer_bandwidth_hz" in v else 0.0
    if "speed_lead_hz" in v:
        p["wlz"] = 2 * math.pi * v["speed_lead_hz"]
        p["wlp"] = p["wlz"] * v["speed_lead_ratio"]
    notch = "notch_width" in v
    wn0 = 0.0
    if notch:
        from ...controllers.cascade.synthesis import _resonance

        wn0 = _resonance(prob.design, prob.axis, prob._els[i])
        p["wn"] = wn0 * v["notch_frequency_ratio"]
        p["zp"] = v["notch_width"]
        p["zz"] = v["notch_depth"] * v["notch_width"]
    # Kv: |N Cv(kv=1) D Pm| = 1 at wv, Pm by linear interpolation of the nominal response (as the synthesis)
    w = prob._w_syn
    pf = prob._pm_fr[i]
    ipr = ca.interpolant(f"pr{i}", "linear", [w], np.real(pf))
    ipi = ca.interpolant(f"pi{i}", "linear", [w], np.imag(pf))
    pv = _Cx(ipr(wv), ipi(wv))
    zv = _Cx(ca.cos(wv * dt), ca.sin(wv * dt))
    c1 = zv / (zv - 1)
    cv1 = 1 + p["wi"] * dt * c1
    if "wlz" in p:
        cv1 = cv1 * _lead(p, (zv - 1) / (zv + 1) * (2 / dt))
    a = ca.exp(-p["wf"] * dt)
    dv = (zv - 1) / (zv - a) * ((1 - a) / dt)
    if notch:
        wn, zz, zp = p["wn"], p["zz"], p["zp"]
        c = wn / ca.tan(wn * dt / 2)
        z2 = zv * zv
        num = z2 * (c * c + 2 * zz * wn * c + wn * wn) + zv * (2 * (wn * wn - c * c)) + (c * c - 2 * zz * wn * c + wn * wn)
        den = z2 * (c * c + 2 * zp * wn * c + wn * wn) + zv * (2 * (wn * wn - c * c)) + (c * c - 2 * zp * wn * c + wn * wn)
        nv = num / den
    else:
        nv = _Cx(1.0, 0.0)
    p["kv"] = 1.0 / ca.sqrt((nv * cv1 * dv * pv).abs2())
    p["notch"] = notch
    p["wn0"] = wn0
    return p


def _ks(x: Any, rho: float) -> Any:
    """Smooth max of the entries of a row: ``logsumexp(rho x) / rho``."""
    return ca.logsumexp(rho * ca.vec(x)) / rho


def build_nlp(prob: CascadeProblem, *, rho: float = 1000.0, sigma: float = 0.15) -> dict[str, Any]:
    """The smooth problem: ``{"x": [s; t], "f": t, "g": ..., "lbg", "ubg", "kinds"}`` with
    ``kinds`` naming each constraint row (``"ms"``, ``"mt"``, ``"disk"``, ``"pm"``, ``"cost"``)."""
    ap, box = prob.ap, prob.box
    gm_db, pm_deg, ms, mt, disk = prob.limits
    dt = ap.dt
    n_p = len(box.params)
    s = ca.MX.sym("s", n_p)
    t = ca.MX.sym("t")
    spec = prob.spec
    cons, lbg, ubg, kinds = [], [], [], []
    c_pm = (2 * math.sin(math.radians(pm_deg) / 2)) ** 2
    om = ap.w_m * dt
    dom = np.diff(om)
    n_c = len(ap.cases)
    ms_t = min(ms, 1.0 / (1.0 - 10 ** (-gm_db / 20)))  # Ms alone implies the gain margin
    per_el: list[tuple[Any, Any]] = []
    for i in range(len(ap.els)):
        p = _gain_symbols(prob, s, i)
        m, jn = int(ap.delays[0]), prob._jn[i]
        zm = np.exp(1j * ap.w_m * dt)
        km, _f, _ = _blocks(p, zm, ap.w_m, dt, m, jn, spec.observer, p["notch"], p["wn0"])
        l_m = km.rows(n_c) * _Cx.of(ap.pm_m[i])
        one_l = 1 + l_m
        s2 = 1 / one_l.abs2()
        t2 = l_m.abs2() * s2
        st2 = (1 - l_m).abs2() * s2
        bump = ca.exp(-((ca.log(l_m.abs2() + 1e-300)) / (2 * sigma)) ** 2)
        for j in range(n_c):
            cons += [_ks(s2[j, :] / ms_t**2 - 1, rho), _ks(t2[j, :] / mt**2 - 1, rho)]
            lbg += [-ca.inf, -ca.inf]
            ubg += [0.0, 0.0]
            kinds += ["ms", "mt"]
            if disk > 0:
                cons.append(_ks(st2[j, :] * disk**2 / 4 - 1, rho))
                lbg.append(-ca.inf)
                ubg.append(0.0)
                kinds.append("disk")
            cons.append(_ks(bump[j, :] - one_l.abs2()[j, :] / c_pm, rho))
            lbg.append(-ca.inf)
            ubg.append(0.0)
            kinds.append("pm")
        noise = ap.noise_var * ca.mtimes(0.5 * (t2[:, 1:] + t2[:, :-1]), ca.DM(dom)) / math.pi  # (n_c, 1)
        zw = np.exp(1j * ap.w_wind * dt)
        kw, _f, _ = _blocks(p, zw, ap.w_wind, dt, m, jn, spec.observer, p["notch"], p["wn0"])
        thd = _Cx.of(ap.gd_wind[i]) / (1 + kw.rows(n_c) * _Cx.of(ap.pm_wind[i]))
        wind = ca.mtimes(thd.abs2(), ca.DM(ap.wind_weight))  # (n_c, 1)
        per_el.append((wind, noise, p, m, jn))

    for k, refs in enumerate(ap.ref_w):
        i = k if ap.axis == "azimuth" else 0
        wind, noise, p, m, jn = per_el[i]
        sky = math.cos(math.radians(ap.points_deg[k][0][1])) if ap.axis == "azimuth" else 1.0
        for a, (w_r, wgt) in enumerate(refs):
            zr = np.exp(1j * w_r * dt)
            kr, fr, b = _blocks(p, zr, w_r, dt, m, jn, spec.observer, p["notch"], p["wn0"])
            jw = 1j * w_r
            tm = m * dt
            r_m = _row(1 - (tm * jw - 0.5 * (tm * jw) ** 2)) if spec.delay_compensation else _row(np.ones_like(jw))
            tau_v = tm + dt / 2 + 1 / p["wf"]
            w_ff = (_row(jw) + _row(w_r**2 + 0j) * tau_v) if spec.feedforward_rate else _row(0 * jw)
            tau_ff = _row(-jn * w_r**2 + 0j) if spec.feedforward_accel else _row(0 * jw)
            rr = fr * (b["Cv"] * b["Cp"] * r_m + b["Cv"] * w_ff + tau_ff)
            e = 1 - _Cx.of(ap.g_ref[k][a]) * rr.rows(n_c) / (1 + kr.rows(n_c) * _Cx.of(ap.pm_ref[k][a]))
            track = ca.mtimes(e.abs2(), ca.DM(wgt))
            ms2 = (track + wind + noise) * (sky / ARCSEC) ** 2
            keep = [j for j, c in enumerate(ap.cases) if not c.margins_only]  # the cost's plants
            cons.append(ms2[keep] - t * t)
            lbg += [-ca.inf] * len(keep)
            ubg += [0.0] * len(keep)
            kinds += ["cost"] * len(keep)
    return {"x": ca.vertcat(s, t), "f": t, "g": ca.vertcat(*cons), "lbg": lbg, "ubg": ubg, "kinds": kinds}


class SmoothCascade:
    """The smooth first stage: ``values -> values`` by L-BFGS-B (:func:`scipy.optimize.minimize`)
    with the gradient from CasADi's reverse mode, on the penalty form of :func:`build_nlp`:
    ``KS_50(rms) + mu sum softplus_200(g) / 200`` (``KS``: the log-sum-exp smooth max of the
    predicted RMS over the set; ``softplus``: the smooth ``max(0, g)`` of each margin constraint).
    The function and its gradient are built once per problem.

    Parameters
    ----------
    prob
        The axis' problem.
    mu
        Weight of the constraints.
    max_iter
        L-BFGS-B iterations per call.
    """

    def __init__(self, prob: CascadeProblem, *, mu: float = 10.0, max_iter: int = 100, rho: float = 1000.0) -> None:
        self.prob, self.max_iter = prob, max_iter
        nlp = build_nlp(prob, rho=rho)
        kinds = np.array(nlp["kinds"])
        x = nlp["x"]
        g0 = ca.substitute(nlp["g"], x[-1], ca.MX(0.0))  # the cost rows at t = 0: the mean squares
        costs = g0[np.where(kinds == "cost")[0].tolist()]
        cons = g0[np.where(kinds != "cost")[0].tolist()]
        s = x[:-1]
        f = ca.logsumexp(50 * ca.sqrt(ca.fmax(costs, 1e-30))) / 50 + mu * ca.sum1(ca.log1p(ca.exp(200 * cons)) / 200)
        self._fg = ca.Function("tune_penalty", [s], [f, ca.gradient(f, s)])
        self.last: dict[str, Any] = {}

    def __call__(self, start: dict[str, float]) -> dict[str, float]:
        from scipy.optimize import minimize

        box = self.prob.box

        def fg(v: np.ndarray) -> tuple[float, np.ndarray]:
            a, b = self._fg(v)
            fa = float(a)
            gb = np.asarray(b, float).reshape(-1)
            if not (math.isfinite(fa) and np.all(np.isfinite(gb))):
                return 1e6, np.zeros_like(v)
            return fa, gb

        r = minimize(fg, box.to_search(start), jac=True, method="L-BFGS-B", bounds=box.bounds,
                     options={"maxiter": self.max_iter})
        self.last = {"iterations": int(r.nit), "evaluations": int(r.nfev), "message": str(r.message), "f": float(r.fun)}
        return box.values(r.x)
