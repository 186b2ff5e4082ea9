"""Loop-shaping synthesis of the cascaded drive controller, and its margin tables.

Structure (one axis, discrete at the drive rate ``T = 1/sample_rate_hz``)
-----------------------------------------------------------------------
::

    e_m   = r_m - th_m                         position error on the delayed encoder angle
    w_cmd = Cp(z) e_m + w_ff                   position P (or PI) + rate feed-forward
    v     = D(z) th_m                          speed from the encoder: backward difference + low-pass
    tau_c = Cv(z) (w_cmd - v) + tau_ff         speed PI + torque feed-forward
    d_hat = Q(z) [Jn Delta^2 th_m / T^2 - Mn(z) tau]     disturbance observer (optional)
    tau   = sat( N(z) (tau_c - d_hat) )        notch on the two-mass resonance, torque limit

* ``Cv = Kv (1 + wi T z/(z-1))`` (times an optional phase lead ``(1 + s/wz)/(1 + s/wp)``, Tustin,
  ``speed_lead_hz`` / ``speed_lead_ratio``), ``Cp = Kp (1 + wpi T z/(z-1))`` (backward-Euler integrators),
  ``D = (1-a)(z-1)/(T (z-a))`` with ``a = exp(-wf T)``;
* ``N``: notch ``(s^2 + 2 zeta_z wn s + wn^2)/(s^2 + 2 zeta_p wn s + wn^2)`` at the free
  resonance ``wn = sqrt(k (Jm+Jl)/(Jm Jl))``, Tustin with pre-warping at ``wn``;
* the observer's nominal plant is the rigid axis ``1/(Jn s^2)`` with ZOH and the measurement
  delay of ``m`` samples, whose exact discrete inverse gives ``Jn Delta^2 th_m / T^2 =
  Mn(z) tau`` with the FIR ``Mn = (z^-(m+1) + z^-(m+2))/2``: for the nominal plant and no
  disturbance ``d_hat = 0`` exactly; ``Q = ((1-b) z/(z-b))^2``, ``b = exp(-wq T)``;
* ``r_m = r - m T r' + (m T)^2 r''/2`` (delay compensation: the reference as the delayed
  encoder will see it), ``w_ff = r' - tau_v r''`` with ``tau_v = m T + T/2 + 1/wf`` the lag
  of the speed estimate, ``tau_ff = Jn r''``; the modelled-disturbance feed-forward
  ``Jn u . omega_dot`` (the ship's angular acceleration about the axis, from the
  differentiated gyro rates) plus the friction model at the reference rate (optional) is
  added after the notch and kept out of the observer's torque history (see
  :class:`seadrive.controllers.cascade.runtime.CascadeController`). None of it changes ``K``.

Linear feedback (references and saturation aside) ``tau = -K(z) th_m`` with
``K = N (Cv (Cp + D) + Q Jn Delta^2/T^2) / (1 - N Q Mn)``; the loop broken at the plant
input is ``L = K(z) z^-m G(z)`` with ``G`` the ZOH discretisation of the plant's torque ->
load-angle model including the current loop (:func:`seadrive.plant.linear.linear_model`). All
margins, Ms and Mt are computed on that ``L``; it is what ``design.json`` stores.

Synthesis from specifications
-----------------------------
For each axis and design elevation: with the ratios of the design file fixed, a single
scale ``s`` (<= 1) multiplies the three target bandwidths (speed crossover, position gain,
observer). ``Kv`` is set so that the speed loop ``N Cv D z^-m G`` crosses 0 dB exactly at the
scaled speed bandwidth on the discrete model (sampling, delay, current loop, resonance and
notch included). ``s`` is the largest value (bisection) for which the closed loop is stable
with GM, PM and Ms meeting the spec; ``s = 1`` when the targets are achievable. With
``resonance_tolerance > 0`` the spec must hold as well on the plants whose two-mass
resonance is that fraction lower and higher (:func:`resonance_variants`; the notch stays on
the nominal frequency), so that the notch is not tuned to a resonance known exactly.

Feasibility need not be monotone in ``s`` (a low or undamped resonance, a long delay: the
smallest scales can fail while larger ones pass; and the closed-loop eigenvalues of a slow
loop are too inaccurate to judge, so stability is decided by the Nyquist criterion,
:func:`seadrive.controllers.margins.nyquist_unstable_poles`). When ``s = 1e-3`` fails, the
scales are scanned downwards from 1 (30 steps over three decades) and the largest feasible
one refined; when none is, ``Kv`` is freed from its crossover rule (0.03-30 times it: the
rule fails where viscous friction flattens the speed response of a small inertia) and the
largest feasible scale taken; when still none is, the error says what the structure can
reach (the best phase margin at the required GM and Ms, ...). A resonance above 0.8 x
Nyquist gets no notch (``notch = "auto"``); the discrete plant keeps its alias.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray

from ...config.controllers import CascadeAxis, CascadeSection
from ...config.errors import DesignError
from ...config.schema import Design
from ...units import ARCSEC, AXES
from .loops import (
    AxisGains,
    LoopMetrics,
    _fgain_ss,
    _grid_margins,
    _k_fr,
    _ss_response,
    _stable,
    _tf,
    _zdelay,
    controller_blocks,
    controller_ss,
    frequency_grid,
    loop_metrics,
    loop_response,
    loop_ss,
    loop_tf,
    solve_response,
    step_output,
)

__all__ = [
    "AxisGains",
    "cascade_spec",
    "plant_models",
    "resonance_variants",
    "synthesize_axis",
    "AxisDesign",
    "CascadeDesign",
    "design_cascade",
    "closed_loop_response",
]




def cascade_spec(design: Design) -> CascadeSection:
    """The ``[controller.cascade]`` section (defaults when the design has none)."""
    ctl = design.controller
    if ctl is not None and ctl.cascade is not None:
        return ctl.cascade
    return CascadeSection()


def _axis_spec(spec: CascadeSection, axis: str) -> CascadeAxis:
    return getattr(spec, axis)


def el_grid(design: Design) -> NDArray[np.float64]:
    """Evaluation / schedule grid (rad): ``[controller.cascade] el_grid_deg`` or the ``[study]`` grid."""
    spec = cascade_spec(design)
    if spec.el_grid_deg:
        return np.radians(spec.el_grid_deg)
    if design.study is not None:
        return np.radians(design.study.el_deg.values())
    return np.radians(np.arange(0.0, 76.0, 5.0))


# --------------------------------------------------------------------------------------
# plant
# --------------------------------------------------------------------------------------
def _drive(design: Design, axis: str):
    return getattr(design.require("drive"), axis)


def delay_samples(design: Design, axis: str) -> int:
    """Measurement delay in whole samples (as the simulator applies it)."""
    dr = _drive(design, axis)
    return int(round(dr.delay_s * dr.sample_rate_hz))


def plant_models(
    design: Design, axis: str, el: float, *, variable_inertia: bool = True
) -> tuple[control.StateSpace, control.StateSpace]:
    """Discrete plant of one axis at elevation ``el`` (rad), ZOH at the drive rate.

    Returns
    -------
    (Pm, Gd)
        ``Pm``: torque command (N m) -> *measured* (delayed) load angle (rad), the current
        loop included; ``Gd``: disturbance torque on the load (N m) -> true load angle (rad).
    """
    from ...plant.linear import linear_model

    dr = _drive(design, axis)
    dt = 1.0 / dr.sample_rate_hz
    sys = linear_model(design, axis, el=el, current_loop=True, dt=dt, variable_inertia=variable_inertia)
    g = sys[sys.output_index["angle"], sys.input_index["torque"]]
    gd = sys[sys.output_index["angle"], sys.input_index["disturbance"]]
    m = delay_samples(design, axis)
    pm = g if m == 0 else control.series(g, control.tf2ss(_zdelay(m, dt)))
    return pm, gd


def _resonance(design: Design, axis: str, el: float) -> float | None:
    from ...plant.linear import axis_parameters

    p = axis_parameters(design, axis, el=el)
    if p.mechanics != "two_mass":
        return None
    jm, jl, k = p.motor_inertia, p.load_inertia, p.stiffness
    return math.sqrt(k * (jm + jl) / (jm * jl))


def _inertia(design: Design, axis: str, el: float) -> float:
    from ...plant.linear import axis_parameters

    return axis_parameters(design, axis, el=el).inertia


# --------------------------------------------------------------------------------------
# synthesis
# --------------------------------------------------------------------------------------
def _gains(
    design: Design, axis: str, el: float, scale: float, pm_fr: NDArray[np.complex128], w: NDArray[np.float64],
    inertia: float, resonance_el: float,
) -> AxisGains:
    spec = cascade_spec(design)
    ax = _axis_spec(spec, axis)
    dr = _drive(design, axis)
    dt = 1.0 / dr.sample_rate_hz
    wv = 2 * math.pi * ax.speed_bandwidth_hz * scale
    wi = wv / ax.speed_integral_ratio
    kp = 2 * math.pi * ax.position_bandwidth_hz * scale
    wpi = kp / ax.position_integral_ratio if ax.position_integral_ratio > 0 else 0.0
    wn = _resonance(design, axis, resonance_el)
    use_notch = ax.notch == "on" or (ax.notch == "auto" and wn is not None)
    if use_notch and wn is None:
        raise DesignError(
            f"{design.source}: [controller.cascade.{axis}] notch = 'on': the axis is rigid (no resonance to notch)"
        )
    if use_notch and wn is not None and wn * ax.notch_frequency_ratio >= 0.8 * math.pi / dt:
        if ax.notch == "on":
            raise DesignError(
                f"{design.source}: [controller.cascade.{axis}] notch = 'on': the resonance {wn / (2 * math.pi):.4g} Hz "
                f"is above 0.8 x the Nyquist frequency {0.5 / dt:g} Hz, where a discrete notch cannot be placed"
            )
        use_notch = False  # "auto": the mode is beyond the controller's band, the ZOH model holds its alias
    notch = (wn * ax.notch_frequency_ratio, ax.notch_depth * ax.notch_width, ax.notch_width) if use_notch else None
    wc_cur = 2 * math.pi * dr.current_loop_bandwidth_hz
    lead = None
    if ax.speed_lead_hz > 0 and ax.speed_lead_ratio > 1:
        if ax.speed_lead_hz * ax.speed_lead_ratio >= 0.45 * dr.sample_rate_hz:
            raise DesignError(
                f"{design.source}: [controller.cascade.{axis}] speed_lead_hz x speed_lead_ratio = "
                f"{ax.speed_lead_hz * ax.speed_lead_ratio:.4g} Hz: expected the lead's pole below 0.45 x the sample "
                f"rate ({0.45 * dr.sample_rate_hz:g} Hz)"
            )
        lead = (2 * math.pi * ax.speed_lead_hz, 2 * math.pi * ax.speed_lead_hz * ax.speed_lead_ratio)
    g = AxisGains(
        axis=axis, el=el, dt=dt, delay_samples=delay_samples(design, axis), inertia=inertia, kv=1.0, wi=wi,
        kp=kp, wpi=wpi, wf=2 * math.pi * ax.speed_filter_hz, notch=notch, observer=spec.observer,
        wq=2 * math.pi * ax.observer_bandwidth_hz * scale, scale=scale,
        current_kp=dr.inductance_h * wc_cur, current_ki=dr.resistance_ohm * wc_cur, lead=lead,
    )
    # Kv: the speed loop N Cv D Pm crosses 0 dB at wv on the discrete model
    zv = np.exp(1j * wv * dt)
    b = _k_fr(g, np.array([zv]))
    pv = np.interp(wv, w, pm_fr.real) + 1j * np.interp(wv, w, pm_fr.imag)
    kv = 1.0 / abs(b["N"][0] * b["Cv"][0] * b["D"][0] * pv)
    return _replace(g, kv=kv)


def _replace(g: AxisGains, **kw: Any) -> AxisGains:
    from dataclasses import replace

    return replace(g, **kw)


def _meets(gm: float, pm: float, ms: float, spec: CascadeSection) -> bool:
    return gm >= spec.gain_margin_db and pm >= spec.phase_margin_deg and ms <= spec.ms_max


def _meets_safely(gm: float, pm: float, ms: float, spec: CascadeSection) -> bool:
    """The spec with a small allowance for the difference between the bisection's grid margins
    and the reported python-control ones (0.02 dB, 0.05 deg, 0.002)."""
    return gm >= spec.gain_margin_db + 0.02 and pm >= spec.phase_margin_deg + 0.05 and ms <= spec.ms_max - 0.002


def resonance_variants(design: Design, axis: str) -> list[Design]:
    """Copies of ``design`` with the axis' two-mass resonance moved by ``-+[controller.cascade]
    resonance_tolerance`` (stiffness times ``(1 -+ tol)^2``); empty for a zero tolerance or a
    rigid axis. The synthesis requires the margin spec on these plants too."""
    from dataclasses import replace

    tol = cascade_spec(design).resonance_tolerance
    drv = design.require("drive")
    dr = getattr(drv, axis)
    if tol <= 0 or dr.mechanics != "two_mass":
        return []
    return [replace(design, drive=replace(drv, **{axis: replace(dr, stiffness_nm_rad=dr.stiffness_nm_rad * f**2)}))
            for f in (1.0 - tol, 1.0 + tol)]


def synthesize_axis(
    design: Design, axis: str, el: float, *, inertia: float | None = None, resonance_el: float | None = None,
    iterations: int = 14,
) -> AxisGains:
    """Synthesise the gains of one axis for the plant at elevation ``el`` (rad).

    Parameters
    ----------
    design
        The design (``[drive]``, ``[mount]``, ``[controller.cascade]``).
    axis
        ``"azimuth"`` or ``"elevation"``.
    el
        Elevation (rad) of the plant the gains are made for.
    inertia
        Nominal inertia of the observer / feed-forward (default: the plant's at ``el``).
    resonance_el
        Elevation whose resonance the notch is centred on (default ``el``).
    iterations
        Bisection steps on the bandwidth scale.

    Raises
    ------
    DesignError
        When no bandwidth scale down to 1/1000 of the targets meets the spec (also with Kv
        freed from its crossover rule); the message says what the structure reaches on this
        plant (the best phase margin at the required GM and Ms, or the best GM, or the
        smallest Ms) and by how much it falls short.
    """
    spec = cascade_spec(design)
    pm, _ = plant_models(design, axis, el)
    dt = pm.dt
    w = frequency_grid(dt, 1500)
    z = np.exp(1j * w * dt)
    pm_fr = _ss_response(pm, z)
    jn = _inertia(design, axis, el) if inertia is None else inertia
    rel = el if resonance_el is None else resonance_el

    # robustness: the spec must also hold with the resonance off by +-resonance_tolerance
    # (stiffness scaled by (1 +- tol)^2; the notch stays on the nominal frequency)
    others = [plant_models(d2, axis, el)[0] for d2 in resonance_variants(design, axis)]
    others_fr = [_ss_response(p2, z) for p2 in others]
    seen: dict[tuple[float, float], tuple[AxisGains, list[tuple[float, float, float, float, bool]]]] = {}

    def ok(s: float, kv_factor: float = 1.0) -> tuple[bool, AxisGains]:
        g = _gains(design, axis, el, s, pm_fr, w, jn, rel)
        if kv_factor != 1.0:
            g = _replace(g, kv=g.kv * kv_factor)
        kz = _k_fr(g, z)["K"]
        good, rows = True, []
        for p_fr, p_ss in [(pm_fr, pm), *zip(others_fr, others, strict=True)]:
            gm, pmd, ms = _grid_margins(kz * p_fr, w)
            st = _stable(g, p_ss)
            rows.append((gm, pmd, ms, _crossover_hz(kz * p_fr, w), st))
            good = good and _meets_safely(gm, pmd, ms, spec) and st
        seen[(s, kv_factor)] = (g, rows)
        return good, g

    good, g = ok(1.0)
    if good:
        return g
    lo, hi = 1e-3, 1.0
    good_lo, g_lo = ok(lo)
    if not good_lo:
        # feasibility is not monotone in the scale (an undamped or low resonance, a long delay):
        # scan the scales downwards and refine below the largest feasible one
        scan = np.geomspace(1.0, 1e-3, 31)[1:-1]
        for k, sc in enumerate(scan):
            good, gk = ok(float(sc))
            if good:
                lo, hi, g_lo = float(sc), float(np.geomspace(1.0, 1e-3, 31)[k]), gk
                break
        else:
            # the crossover rule for Kv fails where the speed response is flat (viscous friction
            # dominating a small inertia) or a mode sits near the target: free Kv as well
            best = _kv_scan(ok, spec, seen)
            if best is None:
                raise DesignError(_infeasible(design, axis, el, spec, seen, others))
            return best
        iterations = 8
    for _ in range(iterations):
        mid = math.sqrt(lo * hi)
        good, gm_ = ok(mid)
        if good:
            lo, g_lo = mid, gm_
        else:
            hi = mid
    return g_lo


def _kv_scan(ok: Any, spec: CascadeSection, seen: dict) -> AxisGains | None:
    """Scales x Kv factors (0.03 to 30 of the crossover rule): the feasible point of the largest
    scale, among those the one with the most phase margin; ``None`` if none is feasible."""
    found = []
    for sc in np.geomspace(1.0, 1e-3, 7):
        for f in np.geomspace(0.03, 30.0, 7):
            if abs(f - 1.0) < 1e-12:
                continue
            good, g = ok(float(sc), float(f))
            if good:
                found.append((float(sc), min(r[1] for r in seen[(float(sc), float(f))][1]), g))
        if found:
            break
    if not found:
        return None
    return max(found, key=lambda t: (t[0], t[1]))[2]


def _crossover_hz(lz: NDArray[np.complex128], w: NDArray[np.float64]) -> float:
    """Highest gain crossover (Hz) of a sampled loop (NaN if none)."""
    idx = np.where(np.diff(np.sign(np.abs(lz) - 1.0)) != 0)[0]
    return float(w[idx[-1]] / (2 * math.pi)) if idx.size else math.nan


def _plant_words(design: Design, axis: str, el: float) -> str:
    """``"two-mass, free resonance 40 Hz (damping ratio 0.020), 1 sample of delay at 2000 Hz"``."""
    from ...plant.linear import axis_parameters

    p = axis_parameters(design, axis, el=el)
    dr = _drive(design, axis)
    m = delay_samples(design, axis)
    words = "rigid"
    if p.mechanics == "two_mass":
        wn = math.sqrt(p.stiffness * (p.motor_inertia + p.load_inertia) / (p.motor_inertia * p.load_inertia))
        mu = p.motor_inertia * p.load_inertia / (p.motor_inertia + p.load_inertia)
        zeta = p.damping / (2 * math.sqrt(p.stiffness * mu))
        words = f"two-mass, free resonance {wn / (2 * math.pi):.3g} Hz (damping ratio {zeta:.3g})"
    return (f"{words}, J = {p.inertia:.4g} kg*m^2, {m} sample{'s' if m != 1 else ''} of delay at "
            f"{dr.sample_rate_hz:g} Hz")


def _infeasible(design: Design, axis: str, el: float, spec: CascadeSection,
                seen: dict[float, tuple[AxisGains, list[tuple[float, float, float, float, bool]]]],
                others: list[control.StateSpace]) -> str:
    """The message of an infeasible spec: what the cascade structure can reach on this plant,
    over every bandwidth scale tried, and which requirement it cannot meet."""
    names = ["the nominal plant"] + [f"the plant with the resonance {sgn}{100 * cascade_spec(design).resonance_tolerance:g} %"
                                 for sgn in ("-", "+")][: len(others)]
    worst = []  # per scale: the worst figures over the plants
    for (sc, _f), (_g, rows) in sorted(seen.items(), reverse=True):
        gm = min(r[0] for r in rows)
        pm = min(r[1] for r in rows)
        ms = max(r[2] for r in rows)
        st = all(r[4] for r in rows)
        binding = names[int(np.argmin([r[1] for r in rows]))]
        worst.append((sc, gm, pm, ms, st, rows[0][3], binding))
    head = (f"{design.source}: [controller.cascade.{axis}]: the spec GM >= {spec.gain_margin_db:g} dB, "
            f"PM >= {spec.phase_margin_deg:g} deg, Ms <= {spec.ms_max:g} cannot be met on this axis "
            f"({_plant_words(design, axis, el)}) at any bandwidth from 1/1000 of the targets to the targets")
    from ...plant.linear import axis_parameters

    par = axis_parameters(design, axis, el=el)
    wv = 2 * math.pi * _axis_spec(spec, axis).speed_bandwidth_hz
    hint = ""
    if spec.observer and par.viscous / par.inertia > wv:
        hint = (f" (the viscous corner b/J = {par.viscous / par.inertia:.3g} rad/s is above the speed-loop target "
                f"{wv:.3g} rad/s: the disturbance observer's rigid model does not hold; try observer = false)")

    def pm_txt(v: float) -> str:
        return f"PM {v:.1f} deg" if math.isfinite(v) else "no gain crossover"

    stable = [r for r in worst if r[4]]
    if not stable:
        return head + ": the loop is unstable at every one (a lightly damped or undamped mode in the loop)" + hint
    both = [r for r in stable if r[1] >= spec.gain_margin_db and r[3] <= spec.ms_max]
    if both:
        b = max(both, key=lambda r: r[2])
        return head + (f": it allows at most PM {b[2]:.1f} deg at GM >= {spec.gain_margin_db:g} dB and "
                       f"Ms <= {spec.ms_max:g} (speed-loop crossover {b[5]:.3g} Hz, on {b[6]}), "
                       f"{spec.phase_margin_deg - b[2]:.1f} deg short") + hint
    ms_ok = [r for r in stable if r[3] <= spec.ms_max]
    if ms_ok:
        b = max(ms_ok, key=lambda r: r[1])
        return head + (f": it allows at most GM {b[1]:.1f} dB at Ms <= {spec.ms_max:g} ({pm_txt(b[2])}, "
                       f"crossover {b[5]:.3g} Hz), {spec.gain_margin_db - b[1]:.1f} dB short") + hint
    b = min(stable, key=lambda r: r[3])
    return head + (f": the smallest sensitivity peak it reaches is Ms {b[3]:.2f} (GM {b[1]:.1f} dB, {pm_txt(b[2])}"
                   + (f", crossover {b[5]:.3g} Hz" if math.isfinite(b[5]) else "") + f"), above {spec.ms_max:g}") + hint


# --------------------------------------------------------------------------------------
# the design: both axes, constant or scheduled, over the elevation grid
# --------------------------------------------------------------------------------------
@dataclass
class AxisDesign:
    """One axis: gains per grid elevation and the metrics on the variable-J plant there."""

    axis: str
    schedule: str
    el: NDArray[np.float64]
    gains: list[AxisGains]
    metrics: list[LoopMetrics]
    loops: list[tuple[control.TransferFunction, control.StateSpace]]
    step: list[dict[str, float]] = field(default_factory=list)

    def failing_el_deg(self, spec: CascadeSection) -> list[float]:
        """Grid elevations (deg) where the spec (GM, PM, Ms, stability) is not met."""
        return [
            float(np.degrees(e))
            for e, m in zip(self.el, self.metrics, strict=True)
            if not (m.stable and _meets(m.gm_db, m.pm_deg, m.ms, spec))
        ]

    def to_dict(self) -> dict[str, Any]:
        """The ``design.json`` entry of this axis."""
        return {
            "schedule": self.schedule,
            "el_deg": [float(np.degrees(e)) for e in self.el],
            "gm_db": [m.gm_db for m in self.metrics],
            "pm_deg": [m.pm_deg for m in self.metrics],
            "crossover_hz": [m.crossover_hz for m in self.metrics],
            "bandwidth_hz": [m.bandwidth_hz for m in self.metrics],
            "ms": [m.ms for m in self.metrics],
            "mt": [m.mt for m in self.metrics],
            "stable": [m.stable for m in self.metrics],
            "loop": [
                {
                    "num": [float(v) for v in tf.num[0][0]],
                    "den": [float(v) for v in tf.den[0][0]],
                    "dt": float(tf.dt),
                    "A": np.asarray(ss.A).tolist(),
                    "B": np.asarray(ss.B).tolist(),
                    "C": np.asarray(ss.C).tolist(),
                    "D": np.asarray(ss.D).tolist(),
                }
                for tf, ss in self.loops
            ],
            "gains": [g.to_dict() for g in self.gains],
            "step_info": self.step,
        }


@dataclass
class CascadeDesign:
    """The cascade design of both axes.

    Attributes
    ----------
    design
        The design it was synthesised for.
    schedule
        ``"constant"`` (one design for J_az0) or ``"scheduled"`` (per elevation).
    azimuth, elevation
        Each axis' gains, loops and margins over the design elevations."""

    design: Design
    schedule: str
    azimuth: AxisDesign
    elevation: AxisDesign

    def axes(self) -> tuple[AxisDesign, AxisDesign]:
        """``(azimuth, elevation)``."""
        return self.azimuth, self.elevation

    def gains_at(self, axis: str, el: float) -> AxisGains:
        """Gains of ``axis`` at a grid elevation (rad) (nearest grid point)."""
        ad = getattr(self, axis)
        return ad.gains[int(np.argmin(np.abs(ad.el - el)))]

    @property
    def spec(self) -> CascadeSection:
        """The ``[controller.cascade]`` section it was synthesised for (defaults when absent)."""
        return cascade_spec(self.design)

    def loop_responses(self, axis: str, w: NDArray[np.float64]) -> list[tuple[float, NDArray[np.complex128]]]:
        """The open loop ``L(e^{j w dt})`` of ``axis`` at each grid elevation: ``[(el_deg, L), ...]``.

        Parameters
        ----------
        axis
            ``"azimuth"`` or ``"elevation"``.
        w
            Angular frequencies (rad/s).
        """
        ad = getattr(self, axis)
        out = []
        for e, g in zip(ad.el, ad.gains, strict=True):
            pm, _ = plant_models(self.design, ad.axis, float(e))
            out.append((float(np.degrees(e)), loop_response(g, pm, w)))
        return out

    def closed_loops(self, axis: str, i: int) -> tuple[control.StateSpace, control.StateSpace]:
        """``(ref, dist)`` closed loops of ``axis`` at its ``i``-th grid elevation: position
        reference -> true angle (feedback only) and load disturbance torque (N m) -> true angle (rad).

        Parameters
        ----------
        axis
            ``"azimuth"`` or ``"elevation"``.
        i
            Index into the axis' elevation grid.
        """
        ad = getattr(self, axis)
        return _closed_loop(ad.gains[i], self.design, float(ad.el[i]))

    def to_dict(self, other: CascadeDesign | None = None, tracking: list[dict[str, float]] | None = None) -> dict[str, Any]:
        """The ``design.json`` document: per axis schedule, el_deg, gm_db, pm_deg, crossover_hz,
        bandwidth_hz, ms, mt, loop, stable, gains, step_info and the failing elevations; the
        spec and the definitions; the ``other`` schedule's margins; the predicted ``tracking``.

        Parameters
        ----------
        other
            The other schedule's design, reported beside this one (``alternative``).
        tracking
            The predicted tracking errors (:func:`seadrive.analysis.budget.predicted_tracking`).
        """
        spec = self.spec
        doc: dict[str, Any] = {ad.axis: ad.to_dict() for ad in self.axes()}
        for ad in self.axes():
            doc[ad.axis]["fails_at_el_deg"] = ad.failing_el_deg(spec)
        doc["spec"] = asdict(spec)
        doc["definitions"] = dict(_DEFINITIONS)
        if other is not None:
            doc["alternative"] = {
                "schedule": other.schedule,
                **{
                    ad.axis: {
                        "el_deg": [float(np.degrees(e)) for e in ad.el],
                        "gm_db": [m.gm_db for m in ad.metrics],
                        "pm_deg": [m.pm_deg for m in ad.metrics],
                        "ms": [m.ms for m in ad.metrics],
                        "mt": [m.mt for m in ad.metrics],
                        "fails_at_el_deg": ad.failing_el_deg(spec),
                    }
                    for ad in other.axes()
                },
            }
        if tracking is not None:
            doc["predicted_tracking"] = tracking
        return doc

    def plot(self):  # noqa: ANN201 (matplotlib Figure)
        """The Bode plot (:meth:`plot_bode`)."""
        return self.plot_bode()

    def plot_bode(self):  # noqa: ANN201 (matplotlib Figure)
        """Bode of the open loops over the elevation grid, margins of the first one marked."""
        from .plots import plot_bode

        return plot_bode(self)

    def plot_nyquist(self):  # noqa: ANN201 (matplotlib Figure)
        """Nyquist plots near -1 with the Ms circle of the spec."""
        from .plots import plot_nyquist

        return plot_nyquist(self)

    def plot_sensitivity(self):  # noqa: ANN201 (matplotlib Figure)
        """``|S|`` and ``|T|`` over the elevation grid."""
        from .plots import plot_sensitivity

        return plot_sensitivity(self)

    def plot_steps(self):  # noqa: ANN201 (matplotlib Figure)
        """Reference step (feedback only) and 50 N m disturbance step, elevation family overlaid."""
        from .plots import plot_steps

        return plot_steps(self)

    def plot_margins(self, *others: CascadeDesign):  # noqa: ANN201 (matplotlib Figure)
        """GM, PM and Ms against elevation of this design and ``others`` (e.g. the other schedule).

        Parameters
        ----------
        others
            More designs of the same design file, drawn in the order given after this one.
        """
        from .plots import plot_margins

        return plot_margins([self, *others])


#: what the keys of ``design.json`` mean
_DEFINITIONS = {
    "loop": "L(z) = K(z) z^-m G(z), broken at the plant input (torque), ZOH plant with the current loop, "
    "m samples of measurement delay; num/den in descending powers of z (ill-conditioned for evaluation: "
    "four poles at z = 1 at 2 kHz); A, B, C, D the same loop as a well-conditioned state space",
    "gm_db": "smallest upper gain margin (factor > 1) over all phase crossovers",
    "pm_deg": "smallest phase margin over all gain crossovers; crossover_hz where it occurs",
    "bandwidth_hz": "-3 dB bandwidth of the position tracking th/r (feedback only)",
    "ms": "max |1/(1+L)|", "mt": "max |L/(1+L)|",
}


def _closed_loop(g: AxisGains, design: Design, el: float) -> tuple[control.StateSpace, control.StateSpace]:
    """Closed loops of one axis (python-control ``feedback`` on the two-input plant).

    Returns ``(ref, dist)``: position reference ``r_m`` -> true angle (feedback only, no
    feed-forward) and disturbance torque on the load -> true angle.
    """
    from ...plant.linear import linear_model

    dt = g.dt
    sys = linear_model(design, g.axis, el=el, current_loop=True, dt=dt)
    plant = sys[[sys.output_index["angle"]], [sys.input_index["torque"], sys.input_index["disturbance"]]]
    k = controller_ss(g)
    m = g.delay_samples
    km = k if m == 0 else control.series(control.tf2ss(_zdelay(m, dt)), k)
    # feedback path: th -> [-K z^-m th ; 0]; feedback() applies the minus sign
    fb = control.ss(km.A, km.B, np.vstack([km.C, np.zeros_like(km.C)]), np.vstack([km.D, np.zeros_like(km.D)]), dt)
    cl = control.feedback(plant, fb, sign=-1)
    pre = control.series(control.tf2ss(_tf(controller_blocks(g)["Cp"], dt)), control.tf2ss(_tf(controller_blocks(g)["Cv"], dt)), _fgain_ss(g))
    ref = control.series(pre, cl[0, 0])
    return ref, cl[0, 1]


def _step_info(g: AxisGains, design: Design, el: float) -> dict[str, float]:
    """Rise, overshoot and settling of the reference step (feedback only) and the peak and
    settling of a disturbance-torque step, from the closed loop (python-control)."""
    ref, dist = _closed_loop(g, design, el)
    dt = g.dt
    n = int(round(4.0 / dt))
    t = np.arange(n) * dt
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yr = step_output(ref, n)  # = control.step_response(ref, T=t).outputs, faster
        yd = step_output(dist, n)
        ri = control.step_info(yr, T=t, yfinal=1.0)
    peak = float(np.max(np.abs(yd)))
    tail = np.where(np.abs(yd) > 0.02 * peak)[0]
    return {
        "rise_time_s": float(ri["RiseTime"]),
        "overshoot_pct": float(ri["Overshoot"]),
        "settling_time_s": float(ri["SettlingTime"]),
        "disturbance_peak_rad_per_nm": peak,
        "disturbance_peak_arcsec_per_50nm": 50 * peak / ARCSEC,
        "disturbance_settling_time_s": float(t[tail[-1]] if tail.size else 0.0),
        "disturbance_final_rad_per_nm": float(yd[-1]),
    }


def _ref_el(design: Design) -> float:
    return math.radians(cascade_spec(design).design_el_deg)


def design_cascade(
    design: Design, schedule: str | None = None, *, step: bool = True, evaluate: bool = True
) -> CascadeDesign:
    """Synthesise and evaluate both axes over the elevation grid, on the variable-J plant.

    Parameters
    ----------
    design
        The design.
    schedule
        ``"constant"``: one set of gains per axis, made for the plant at ``design_el_deg``
        (J_az0 at EL 0) and evaluated at every grid elevation; ``"scheduled"``: gains
        synthesised at every grid elevation (the runtime controller interpolates them in
        elevation). Default ``[controller.cascade] schedule``.
    step
        Compute the step-response figures (slower).
    evaluate
        Compute the margins at every grid elevation (``False``: gains only, for a
        runtime controller).
    """
    spec = cascade_spec(design)
    sched = spec.schedule if schedule is None else schedule
    if sched not in ("constant", "scheduled"):
        raise DesignError(f"schedule {sched!r}: expected 'constant' or 'scheduled'")
    grid = el_grid(design)
    out = {}
    for axis in AXES:
        el_ref = _ref_el(design)
        gains: list[AxisGains] = []
        if sched == "constant" or axis == "elevation":
            g0 = synthesize_axis(design, axis, el_ref)
            gains = [g0] * grid.size
        else:
            gains = [synthesize_axis(design, axis, float(e)) for e in grid]
        metrics, loops, steps = [], [], []
        for e, g in zip(grid, gains, strict=True) if evaluate else ():
            pm, _gd = plant_models(design, axis, float(e))
            lss = loop_ss(g, pm)
            metrics.append(loop_metrics(g, pm))
            loops.append((loop_tf(g, pm), lss))
            if step:
                steps.append(_step_info(g, design, float(e)))
        out[axis] = AxisDesign(axis, sched, grid.copy(), gains, metrics, loops, steps)
    return CascadeDesign(design, sched, out["azimuth"], out["elevation"])


# --------------------------------------------------------------------------------------
# closed-loop frequency responses and the predicted tracking error
# --------------------------------------------------------------------------------------
def closed_loop_response(
    g: AxisGains, design: Design, el: float, freqs_hz: NDArray[np.float64], *,
    feedforward: bool | None = None, observer: bool | None = None,
) -> dict[str, NDArray[np.complex128]]:
    """Closed-loop responses of one axis at ``freqs_hz``, from the linear loop.

    Returns ``{"error_per_ref": (r - th)/r with the design's feed-forward and delay
    compensation, "angle_per_torque": th/d (disturbance torque on the load, rad/N m),
    "S": 1/(1+L)}``; ``r' = j w r``, ``r'' = -w^2 r`` (a sinusoidal reference).
    """
    spec = cascade_spec(design)
    axis = g.axis
    if observer is not None and observer != g.observer:
        g = _replace(g, observer=observer)
    ff = spec if feedforward is None else None
    pm, gd = plant_models(design, axis, el)
    w = 2 * np.pi * np.asarray(freqs_hz, float)
    z = np.exp(1j * w * g.dt)
    b = _k_fr(g, z)
    pz = solve_response(pm, z)  # = pm(z), batched
    gdz = solve_response(gd, z)
    m = g.delay_samples
    gz = pz * z**m  # torque -> true angle
    lz = b["K"] * pz
    jw = 1j * w
    dt = g.dt
    rate_on = spec.feedforward_rate if ff is not None else bool(feedforward)
    acc_on = spec.feedforward_accel if ff is not None else bool(feedforward)
    dc_on = spec.delay_compensation if ff is not None else bool(feedforward)
    tm = m * dt
    r_m = 1 - (tm * jw - 0.5 * (tm * jw) ** 2 if dc_on else 0.0)
    tau_v = m * dt + dt / 2 + 1 / g.wf
    w_ff = (jw + tau_v * w**2) if rate_on else 0.0 * jw
    tau_ff = (-g.inertia * w**2) if acc_on else 0.0 * jw
    drive = b["F"] * (b["Cv"] * b["Cp"] * r_m + b["Cv"] * w_ff + tau_ff)
    th = gz * drive / (1 + lz)
    # disturbance: th = Gd d - Gz K z^-m th ... with th_m = z^-m th for the disturbance path too
    th_d = gdz / (1 + b["K"] * gz * z ** (-m))
    return {"error_per_ref": 1 - th, "angle_per_torque": th_d, "S": 1 / (1 + lz)}
