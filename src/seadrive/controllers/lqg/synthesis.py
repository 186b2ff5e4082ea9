"""LQG drive controller of one axis: model, LQ state feedback with integral action, steady-state
Kalman estimator with the measurement delay and a lumped disturbance torque, the controller's
transfer function and its margins at the plant input.

Model (one axis, discrete at the drive rate ``T``, ZOH)
-------------------------------------------------------
``x+ = A x + B u + Bd d`` from :func:`seadrive.plant.linear.linear_model` (rigid or two-mass,
with the current loop's torque state, J_az at the elevation), ``d`` a torque on the load. The
estimator's model appends the delay line of the encoder, ``s_1+ = angle(x)``, ``s_i+ = s_(i-1)``
(``m`` samples: the encoder reads ``y = s_m``, or ``angle(x)`` when ``m = 0``), and ``d`` as a
random walk: ``xa = [x; s_1 .. s_m; d]``.

Kalman estimator (current form): ``xc = xp + L (y - Cy xp)``, ``xp+ = Aa xc + Ba u``, with
``L = P Cy' (Cy P Cy' + V)^-1``, ``P`` the a-priori covariance of the filtering DARE; the
process noise is ``torque_noise_nm`` on the torque input and ``disturbance_rate_nm_s * T`` per
sample on ``d``, the measurement noise ``angle_noise_arcsec`` (default the encoder's
quantisation step over sqrt(12)).

LQ state feedback with integral action on ``[x - x_ref; z]``, ``z+ = z + T (angle - r)``:
Bryson weights (``angle_error_arcsec`` on the load angle, ``speed_error_deg_s`` on the load
speed, ``twist_error_arcsec`` on motor minus load angle, ``integral_error_arcsec_s`` on ``z``,
``torque_nm`` on the torque beyond the feed-forward), ``K`` from the regulator DARE
(:func:`scipy.linalg.solve_discrete_are`, on states scaled to O(1)).

Tracking and feed-forward: ``[x_ref; u_ff] = Tm [r, r', r'', d]``
(:func:`seadrive.controllers.mpc.model.tracking_map`: the state and torque with which the
discrete model follows a constant-acceleration reference exactly, and cancels ``d``), so that
``u = u_ff(r, d_hat) - K (xc - x_ref) - Kz z``; plus, outside the estimator's view, the
cascade's feed-forward of modelled disturbances (the ship's rotation from the gyro, the
friction model). The delay needs no compensation of the reference: the estimator predicts
the present state.

The controller seen from the plant (references zero): ``u = -K(z) y``; the loop broken at the
plant input is ``L = K(z) Pm(z)`` with ``Pm`` the plant of
:func:`seadrive.controllers.cascade.synthesis.plant_models` (torque -> delayed angle), as for the
cascade.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from ...config.errors import DesignError
from ...config.schema import Design
from ...config.tuning import LqgSection
from ...units import ARCSEC, AXES
from ..margins import LoopRobustness, robustness

__all__ = [
    "lqg_spec",
    "AxisLqg",
    "LqgDesign",
    "synthesize_lqg_axis",
    "design_lqg",
    "controller_statespace",
    "controller_response",
    "controller_paths",
    "lqg_robustness",
]


def lqg_spec(design: Design) -> LqgSection:
    """The ``[controller.lqg]`` section (defaults when the design has none)."""
    ctl = design.controller
    if ctl is not None and ctl.lqg is not None:
        return ctl.lqg
    return LqgSection()


def el_grid(design: Design) -> NDArray[np.float64]:
    """Schedule grid (rad): ``[controller.lqg] el_grid_deg``, else the cascade's grid."""
    from ..cascade.synthesis import el_grid as cascade_grid

    spec = lqg_spec(design)
    return np.radians(spec.el_grid_deg) if spec.el_grid_deg else cascade_grid(design)


@dataclass(frozen=True)
class AxisLqg:
    """The LQG of one axis at one elevation (SI).

    Attributes
    ----------
    axis, el, dt, delay_samples
        Axis, elevation (rad), sample period (s), measurement delay ``m`` (samples).
    n
        States of the plant model ``x`` (the estimator has ``n + m + 1``).
    aa, ba, cy
        Estimator model ``xa+ = aa xa + ba u``, measurement ``y = cy xa``.
    lk
        Kalman gain (current form), ``(n + m + 1,)``.
    kx, kz
        State feedback on ``x - x_ref`` (``(n,)``) and on the integrator ``z``.
    tm
        Tracking map ``[x_ref; u_ff] = tm [r, r', r'', d]``, ``(n + 1, 4)``.
    c_angle
        Load angle from ``x``, ``(n,)``.
    inertia
        Axis inertia (kg m^2) of the gyro feed-forward.
    kinds
        Per plant state ``"angle"``, ``"speed"`` or ``"torque"``.
    """

    axis: str
    el: float
    dt: float
    delay_samples: int
    n: int
    aa: NDArray[np.float64]
    ba: NDArray[np.float64]
    cy: NDArray[np.float64]
    lk: NDArray[np.float64]
    kx: NDArray[np.float64]
    kz: float
    tm: NDArray[np.float64]
    c_angle: NDArray[np.float64]
    inertia: float
    kinds: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON form (matrices as nested lists)."""
        return {
            "axis": self.axis, "el_deg": math.degrees(self.el), "dt": self.dt, "delay_samples": self.delay_samples,
            "n": self.n, "inertia": self.inertia, "kz": self.kz, "kx": self.kx.tolist(), "lk": self.lk.tolist(),
            "aa": self.aa.tolist(), "ba": self.ba.tolist(), "cy": self.cy.tolist(), "tm": self.tm.tolist(),
        }


def _scaled_dare(a: NDArray, b: NDArray, q: NDArray, r: NDArray, s: NDArray) -> NDArray:
    """DARE ``X = A'XA - A'XB (R + B'XB)^-1 B'XA + Q`` on the states scaled by ``s`` (x = s xs)."""
    a_s = a * s[None, :] / s[:, None]
    b_s = b / s[:, None]
    q_s = q * s[:, None] * s[None, :]
    try:
        xs = scipy.linalg.solve_discrete_are(a_s, b_s, q_s, r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"lqg: the Riccati equation has no stabilising solution ({exc})") from None
    return xs / s[:, None] / s[None, :]


def _model(design: Design, axis: str, el: float, disturbance_at: str = "load"):
    """The axis model at the drive rate; ``disturbance_at = "motor"``: its disturbance input
    moved to the motor side (a torque on ``J_m``, ZOH like the rest)."""
    from dataclasses import replace

    from ...plant.linear import linear_model, zoh
    from ..mpc.model import AxisModel

    dr = getattr(design.require("drive"), axis)
    dt = 1.0 / dr.sample_rate_hz
    e = el if axis == "azimuth" else 0.0
    sys = linear_model(design, axis, el=e, current_loop=True, dt=dt)
    m = AxisModel.from_statespace(sys)
    states = list(sys.state_labels)
    if disturbance_at == "motor" and "motor_speed" in states:
        from ...plant.linear import axis_parameters

        sc = linear_model(design, axis, el=e, current_loop=True)
        b = np.zeros((len(states), 1))
        b[states.index("motor_speed"), 0] = 1.0 / axis_parameters(design, axis, el=e).motor_inertia
        _, bd = zoh(np.asarray(sc.A, float), b, dt)
        m = replace(m, Bd=bd[:, 0].copy())
    return m, sys


def synthesize_lqg_axis(design: Design, axis: str, el: float, *, spec: LqgSection | None = None) -> AxisLqg:
    """The LQG of ``axis`` for the plant at elevation ``el`` (rad); see the module docstring.

    Parameters
    ----------
    design
        The design (``[drive]``, ``[mount]``, ``[loads]``, ``[controller.lqg]``).
    axis
        ``"azimuth"`` or ``"elevation"``.
    el
        Elevation (rad) of the model.
    spec
        Weights to use instead of the design's ``[controller.lqg]`` (the tuner's candidates).
    """
    from ..cascade.synthesis import delay_samples
    from ..mpc.model import tracking_map

    sp = lqg_spec(design) if spec is None else spec
    dr = getattr(design.require("drive"), axis)
    dt = 1.0 / dr.sample_rate_hz
    m_model, sys = _model(design, axis, el, sp.disturbance_at)
    a, b, bd, n = m_model.A, m_model.B, m_model.Bd, m_model.n
    ca, cs = m_model.c_angle, m_model.c_speed
    states = list(sys.state_labels)
    m = delay_samples(design, axis)
    # ---- regulator on [x; z]
    e_a = sp.angle_error_arcsec * ARCSEC
    e_s = math.radians(sp.speed_error_deg_s)
    e_z = sp.integral_error_arcsec_s * ARCSEC
    e_t = sp.twist_error_arcsec * ARCSEC
    q = np.outer(ca, ca) / e_a**2 + np.outer(cs, cs) / e_s**2
    if "motor_angle" in states:
        ct = np.zeros(n)
        ct[states.index("motor_angle")] = 1.0
        ct -= ca
        q += np.outer(ct, ct) / e_t**2
    ar = np.zeros((n + 1, n + 1))
    ar[:n, :n] = a
    ar[n, :n] = dt * ca
    ar[n, n] = 1.0
    br = np.append(b, 0.0)[:, None]
    qr = np.zeros((n + 1, n + 1))
    qr[:n, :n] = q
    qr[n, n] = 1.0 / e_z**2
    scale = {"angle": e_a, "speed": e_s, "torque": sp.torque_nm}
    sr = np.array([scale[k] for k in m_model.kinds] + [e_z])
    xr = _scaled_dare(ar, br * sp.torque_nm, qr, np.array([[1.0]]), sr)
    br_u = br * sp.torque_nm
    k_s = np.linalg.solve(np.array([[1.0]]) + br_u.T @ xr @ br_u, br_u.T @ xr @ ar)  # (1, n+1) on unscaled x
    k = (k_s * sp.torque_nm).reshape(-1)
    # ---- estimator on [x; s_1..s_m; d]
    na = n + m + 1
    aa = np.zeros((na, na))
    aa[:n, :n] = a
    aa[:n, na - 1] = bd
    if m > 0:
        aa[n, :n] = ca
        for i in range(1, m):
            aa[n + i, n + i - 1] = 1.0
    aa[na - 1, na - 1] = 1.0
    ba = np.zeros(na)
    ba[:n] = b
    cy = np.zeros(na)
    if m > 0:
        cy[n + m - 1] = 1.0
    else:
        cy[:n] = ca
    sig_u = sp.torque_noise_nm
    sig_d = sp.disturbance_rate_nm_s * dt
    sig_y = sp.angle_noise_arcsec * ARCSEC if sp.angle_noise_arcsec > 0 else 2 * math.pi / 2**dr.encoder_bits / math.sqrt(12)
    w = np.outer(ba, ba) * sig_u**2
    w[na - 1, na - 1] += sig_d**2
    # scales: angles by the measurement noise, speeds by it per sample, torques by the noises
    per = {"angle": sig_y, "speed": sig_y / dt, "torque": max(sig_u, sig_d)}
    se = np.array([per[kk] for kk in m_model.kinds] + [sig_y] * m + [sig_d])
    p = _scaled_dare(aa.T, cy[:, None], w + np.diag((1e-9 * se) ** 2), np.array([[sig_y**2]]), se)
    lk = p @ cy / (cy @ p @ cy + sig_y**2)
    return AxisLqg(
        axis=axis, el=el, dt=dt, delay_samples=m, n=n, aa=aa, ba=ba, cy=cy, lk=lk, kx=k[:n].copy(), kz=float(k[n]),
        tm=tracking_map(m_model), c_angle=ca.copy(), inertia=float(m_model_inertia(design, axis, el)),
        kinds=tuple(m_model.kinds),
    )


def m_model_inertia(design: Design, axis: str, el: float) -> float:
    """Total axis inertia (kg m^2) at ``el``."""
    from ...plant.linear import axis_parameters

    return axis_parameters(design, axis, el=el if axis == "azimuth" else 0.0).inertia


def controller_statespace(a: AxisLqg) -> control.StateSpace:
    """The controller from the encoder angle ``y`` to the torque ``u`` at zero reference,
    ``u = -K(z) y`` (returned: ``-K``, i.e. ``u = G y``), state ``[xp; z]``.

    With ``xc = M xp + L y`` (``M = I - L Cy``) and ``u = G xc - Kz z``,
    ``G = -Kx S + (Kx Tx_d + Tu_d) e_d'`` (``S`` the plant states of ``xa``, ``e_d`` the
    disturbance state, ``Tx_d, Tu_d`` the tracking map's disturbance column)."""
    n, na = a.n, a.aa.shape[0]
    sel = np.zeros((n, na))
    sel[:, :n] = np.eye(n)
    ed = np.zeros(na)
    ed[na - 1] = 1.0
    tx_d, tu_d = a.tm[:n, 3], a.tm[n, 3]
    g = -a.kx @ sel + (a.kx @ tx_d + tu_d) * ed  # (na,)
    mm = np.eye(na) - np.outer(a.lk, a.cy)
    ak = np.zeros((na + 1, na + 1))
    ak[:na, :na] = a.aa @ mm + np.outer(a.ba, g @ mm)
    ak[:na, na] = -a.ba * a.kz
    ak[na, :na] = a.dt * (a.c_angle @ sel @ mm)
    ak[na, na] = 1.0
    bk = np.zeros((na + 1, 1))
    bk[:na, 0] = a.aa @ a.lk + a.ba * (g @ a.lk)
    bk[na, 0] = a.dt * (a.c_angle @ sel @ a.lk)
    ck = np.append(g @ mm, -a.kz)[None, :]
    dk = np.array([[g @ a.lk]])
    return control.ss(ak, bk, ck, dk, a.dt)


def controller_response(a: AxisLqg, z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """``K(z)`` (``u = -K y``) at the points ``z``, by a linear solve per point."""
    k = controller_statespace(a)
    aa, bb, cc, dd = (np.asarray(v, float) for v in (k.A, k.B, k.C, k.D))
    nk = aa.shape[0]
    zi = np.asarray(z, complex)[:, None, None] * np.eye(nk)[None] - aa[None]
    x = np.linalg.solve(zi, np.broadcast_to(bb.astype(complex), (len(z), nk, 1)))
    return -((cc @ x).reshape(-1) + dd[0, 0])


def controller_paths(a: AxisLqg, z: NDArray[np.complex128], w: NDArray[np.float64]
                     ) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """``(K, R)`` at the points ``z = exp(j w T)``: the torque is ``u = -K y + R r`` for the encoder
    angle ``y`` and a sinusoidal reference ``r`` (``r' = j w r``, ``r'' = -w^2 r``).

    ``R = Ck (zI - Ak)^-1 Ek rho + H rho`` with ``rho = [1, j w, -w^2]``, ``H = Tu_r + Kx Tx_r`` (the
    tracking map's reference columns) and ``Ek = [Ba H; -T e_1']`` (the integrator's ``-T r``)."""
    k = controller_statespace(a)
    ak, bk, ck, dk = (np.asarray(v, float) for v in (k.A, k.B, k.C, k.D))
    n, na = a.n, a.aa.shape[0]
    h = a.tm[n, :3] + a.kx @ a.tm[:n, :3]  # (3,)
    ek = np.zeros((na + 1, 3))
    ek[:na] = np.outer(a.ba, h)
    ek[na, 0] = -a.dt
    rho = np.stack([np.ones_like(w), 1j * w, -(w**2)], axis=1).astype(complex)  # (nf, 3)
    nk = ak.shape[0]
    zi = np.asarray(z, complex)[:, None, None] * np.eye(nk)[None] - ak[None]
    rhs = np.concatenate([np.broadcast_to(bk.astype(complex), (len(z), nk, 1)), (ek @ rho.T).T[:, :, None]], axis=2)
    x = np.linalg.solve(zi, rhs)  # (nf, nk, 2)
    cx = (ck @ x)[:, 0, :]  # (nf, 2)
    kk = -(cx[:, 0] + dk[0, 0])
    rr = cx[:, 1] + rho @ h
    return kk, rr


def lqg_robustness(a: AxisLqg, pm: control.StateSpace, w: NDArray[np.float64] | None = None) -> LoopRobustness:
    """GM, PM, Ms, Mt, disk margin and the Nyquist stability count of ``L = K(z) Pm(z)``.

    ``pm`` is a plant (torque -> measured angle, delay included) of
    :func:`seadrive.controllers.cascade.synthesis.plant_models`: the design's own, or one of an
    uncertainty set.
    """
    from ..cascade.loops import _plant_zpk, plant_response_zpk

    k = controller_statespace(a)
    pz, pp = _plant_zpk(pm)
    pfun = plant_response_zpk(pm, pz, pp)
    kp = np.linalg.eigvals(np.asarray(k.A, float)).astype(complex)
    kp[np.abs(kp - 1.0) < 1e-9] = 1.0
    return robustness(lambda z: controller_response(a, z) * pfun(z), a.dt, np.concatenate([kp, pp]), pz, w)


# --------------------------------------------------------------------------------------
# both axes over the schedule
# --------------------------------------------------------------------------------------
@dataclass
class LqgDesign:
    """The LQG of both axes: per axis the gains at each schedule elevation (the elevation axis'
    model does not depend on elevation: one design) and their robustness on the design's plant."""

    design: Design
    schedule: str
    el: NDArray[np.float64]
    azimuth: list[AxisLqg]
    elevation: list[AxisLqg]
    robustness: dict[str, list[LoopRobustness]] = field(default_factory=dict)

    def axes(self) -> tuple[list[AxisLqg], list[AxisLqg]]:
        """``(azimuth, elevation)``."""
        return self.azimuth, self.elevation

    def at(self, axis: str, el: float) -> AxisLqg:
        """The design of ``axis`` nearest to the elevation ``el`` (rad)."""
        lst = getattr(self, axis)
        if len(lst) == 1:
            return lst[0]
        return lst[int(np.argmin(np.abs(self.el - el)))]

    def to_dict(self) -> dict[str, Any]:
        """Margins per axis and elevation (the gains are in ``gains``)."""
        out: dict[str, Any] = {"schedule": self.schedule, "el_deg": [math.degrees(e) for e in self.el]}
        for ax in AXES:
            out[ax] = {"robustness": [r.to_dict() for r in self.robustness.get(ax, [])],
                       "gains": [g.to_dict() for g in getattr(self, ax)]}
        return out


def design_lqg(design: Design, *, evaluate: bool = True, spec: LqgSection | None = None) -> LqgDesign:
    """Synthesise the LQG of both axes over the schedule grid; with ``evaluate`` also its
    robustness on the design's plant at every grid elevation (:func:`lqg_robustness`).

    Raises
    ------
    DesignError
        When ``[controller.lqg]`` asks for a margin the loop does not have at some grid
        elevation: the message names the axis, the elevation and the margins reached.
    """
    from ..cascade.synthesis import plant_models

    sp = lqg_spec(design) if spec is None else spec
    grid = el_grid(design)
    sched = sp.schedule
    az_els = grid if sched == "scheduled" else np.array([0.0])
    az = [synthesize_lqg_axis(design, "azimuth", float(e), spec=sp) for e in az_els]
    el_ax = [synthesize_lqg_axis(design, "elevation", 0.0, spec=sp)]
    out = LqgDesign(design, sched, az_els.copy(), az, el_ax)
    if evaluate:
        for ax in AXES:
            rows = []
            for e in grid:
                a = out.at(ax, float(e))
                pm, _ = plant_models(design, ax, float(e))
                rows.append(lqg_robustness(a, pm))
            out.robustness[ax] = rows
            for e, r in zip(grid, rows, strict=True):
                if not r.meets(sp.gain_margin_db, sp.phase_margin_deg, sp.ms_max):
                    raise DesignError(
                        f"{design.source}: [controller.lqg]: at EL {math.degrees(e):g} deg the {ax} loop (broken at the "
                        f"plant input) has GM {r.gm_db:.2f} dB, PM {r.pm_deg:.1f} deg, Ms {r.ms:.2f}"
                        f"{'' if r.stable else ', unstable'}: expected GM >= {sp.gain_margin_db:g} dB, "
                        f"PM >= {sp.phase_margin_deg:g} deg, Ms <= {sp.ms_max:g} (weigh the torque more, or the "
                        f"angle less)"
                    )
    return out
