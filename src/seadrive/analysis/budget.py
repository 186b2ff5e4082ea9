"""Error budgets of a cascade design: predicted tracking of the ship-motion reference, wind, and the
disturbance budget per term."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..config.schema import Design
from ..controllers.cascade.loops import AxisGains, loop_metrics, step_output
from ..controllers.cascade.synthesis import (
    CascadeDesign,
    _closed_loop,
    _resonance,
    cascade_spec,
    closed_loop_response,
    plant_models,
    synthesize_axis,
)
from ..units import ARCSEC, AXES

__all__ = [
    "predicted_tracking_error",
    "wind_error_rms",
    "disturbance_budget",
    "explain_limits",
]


def predicted_tracking_error(cd: CascadeDesign, axis: str, el: float, freqs_hz, amplitudes_rad) -> float:
    """Peak tracking error (rad) of ``axis`` at ``el`` for a reference made of harmonics of the
    given frequencies (Hz) and amplitudes (rad): the sum of ``|E(f)| a`` (an upper bound of the
    peak; the RMS is ``sqrt(sum (|E| a)^2 / 2)``)."""
    g = cd.gains_at(axis, el)
    e = np.abs(closed_loop_response(g, cd.design, el, np.asarray(freqs_hz, float))["error_per_ref"])
    return float(np.sum(e * np.asarray(amplitudes_rad, float)))


def _common_period(periods: list[float], cap: float = 3600.0) -> float:
    """Least common multiple of the periods (s), to 1 ms; ``cap`` if larger."""
    from fractions import Fraction
    from math import lcm

    fr = [Fraction(p).limit_denominator(1000) for p in periods]
    den = lcm(*[f.denominator for f in fr])
    num = lcm(*[int(f * den) for f in fr])
    return min(float(num) / den, cap)


def _periodic_references(design: Design, points_deg: list[tuple[float, float]], dt_s: float
                         ) -> tuple[float, int, NDArray[np.float64], list]:
    """One period of the deck-frame reference of a fixed target at each point ``(los_az, el)``
    (deg) under the harmonic ship motion: the common period ``tp`` (s, :func:`_common_period`;
    60 s without motion), its ``n`` samples of about ``dt_s``, the ``rfft`` frequencies (Hz) and
    the references (:func:`seadrive.reference.kinematics.reference`)."""
    from ..reference.kinematics import reference
    from ..world.targets import FixedTarget

    ship = design.ship
    periods = [h.period_s for h in (ship.roll, ship.pitch, ship.yaw) if h.amplitude_deg > 0]
    tp = _common_period(periods) if periods else 60.0
    n = int(round(tp / dt_s))
    t = np.arange(n) * (tp / n)
    f = np.fft.rfftfreq(n, tp / n)
    refs = [reference(design, FixedTarget(az=math.radians(a + ship.heading_deg), el=math.radians(e)), t)
            for a, e in points_deg]
    return tp, n, f, refs


def predicted_tracking(
    cd: CascadeDesign, points_deg: list[tuple[float, float]], *, dt_s: float = 0.05
) -> list[dict[str, float]]:
    """Predicted tracking error for fixed targets under the design's harmonic ship motion.

    The harmonic rotations of ``[ship]`` repeat after the least common multiple of their
    periods (420 s for Table I), so does the deck-frame reference of a fixed target
    (:func:`seadrive.reference.kinematics.reference`). Its exact Fourier series over that period
    (FFT, no leakage) goes through the closed-loop error response ``1 - th/r`` of each axis
    (:func:`closed_loop_response`: feed-forward, delay compensation, the gains of the
    schedule at the point's elevation); the inverse FFT gives the error series and the LOS
    error ``sqrt((d_az cos el)^2 + d_el^2)``: its RMS and max (arcsec) are returned.
    """
    design = cd.design
    tp, n, f, refs = _periodic_references(design, points_deg, dt_s)
    out = []
    for (los_az_deg, el_deg), ref in zip(points_deg, refs, strict=True):
        errs = []
        for axis, r in (("azimuth", ref.az), ("elevation", ref.el)):
            el = math.radians(el_deg) if axis == "azimuth" else 0.0
            g = cd.gains_at(axis, el)
            spec_r = np.fft.rfft(r - r.mean())
            e_tf = np.ones_like(spec_r)
            e_tf[1:] = closed_loop_response(g, design, el, f[1:])["error_per_ref"]
            e_tf[0] = 0.0  # a constant reference is tracked exactly (integral action)
            errs.append(np.fft.irfft(spec_r * e_tf, n))
        los = np.hypot(errs[0] * math.cos(math.radians(el_deg)), errs[1]) / ARCSEC
        out.append(
            {
                "los_az_deg": los_az_deg,
                "el_deg": el_deg,
                "period_s": tp,
                "los_rms_arcsec": float(np.sqrt(np.mean(los**2))),
                "los_max_arcsec": float(los.max()),
                "azimuth_rms_arcsec": float(np.sqrt(np.mean(errs[0] ** 2)) * math.cos(math.radians(el_deg)) / ARCSEC),
                "elevation_rms_arcsec": float(np.sqrt(np.mean(errs[1] ** 2)) / ARCSEC),
            }
        )
    return out


# --------------------------------------------------------------------------------------
# what the loop shape leaves of the loads: the predicted error budget
# --------------------------------------------------------------------------------------
WIND_BANDS_HZ = (0.0, 0.3, 1.0, 3.0, 10.0, math.inf)
"""Band edges (Hz) of :func:`disturbance_budget`'s wind split."""


def wind_error_rms(g: AxisGains, design: Design, el: float, *, n: int = 3000) -> tuple[float, NDArray, NDArray]:
    """Predicted RMS axis error (rad) of the axis' wind torque through the closed loop.

    ``sqrt(int S(f) |th/d(f)|^2 df)`` with the design's wind spectrum
    (:func:`seadrive.loads.wind.axis_wind_spectrum`, ``sigma = wind_amplitude_nm / 3``) over
    the band the simulator's wind holds (:data:`seadrive.loads.wind.WIND_BAND_HZ`,
    :func:`seadrive.loads.wind.axis_wind`) and the disturbance-to-angle response of
    :func:`closed_loop_response` (loop of gains ``g`` on the plant at ``el``, rad).

    Returns
    -------
    (rms, f, density)
        RMS (rad), the frequency grid (Hz) and the error's spectral density (rad^2/Hz).
    """
    from ..loads.wind import WIND_BAND_HZ, axis_wind_spectrum

    lo = getattr(design.loads, g.axis)
    if lo.wind_amplitude_nm == 0 or lo.wind_model == "constant":
        f = np.array([0.0, 1.0])
        return 0.0, f, np.zeros(2)
    f = np.geomspace(*WIND_BAND_HZ, n)
    h = np.abs(closed_loop_response(g, design, el, f)["angle_per_torque"])
    dens = axis_wind_spectrum(lo, f) * h**2
    return float(math.sqrt(np.trapezoid(dens, f))), f, dens


def _rigid(design: Design, axis: str) -> Design:
    from dataclasses import replace

    drv = design.require("drive")
    return replace(design, drive=replace(drv, **{axis: replace(getattr(drv, axis), mechanics="rigid")}))


def disturbance_budget(cd: CascadeDesign, el_deg: float = 0.0, *, rigid: bool = True) -> dict[str, Any]:
    """What the loop shape leaves of the loads at elevation ``el_deg``, predicted from the
    linear closed loop of each axis, and what limits it.

    Per axis (``"azimuth"``, ``"elevation"``):

    * ``crossover_hz``, ``resonance_hz``: the loop's gain crossover and the axis' free
      two-mass resonance (``None`` for a rigid axis);
    * ``wind_rms_arcsec``: :func:`wind_error_rms` (azimuth on sky, times ``cos el``), and
      ``wind_rms_by_band_arcsec`` its split over :data:`WIND_BANDS_HZ` (the squares add up);
    * ``friction_reversal_peak_arcsec``: peak error of a velocity reversal without friction
      feed-forward, the response to the step ``Fc + Fs`` (running + breakaway friction, at the
      largest factor of the angle table) through ``th/d``; ``..._with_ff_arcsec``: the same
      times ``|1 - friction_ff_scale|`` when the feed-forward is on (the model's error only; the
      smoothed sign and the stick phase add a little, see the closed-loop test);
    * ``rigid``: with ``rigid=True``, the same spec synthesised on the axis made rigid (the
      resonance removed, everything else equal): its ``crossover_hz`` and ``wind_rms_arcsec``,
      i.e. what the resonance costs.

    ``explanation`` is a list of printable lines naming the limit. The simulator's
    limiting-term study (:func:`seadrive.jobs.simulate.job_limits`) measures which term limits;
    this says why, and by how much the loop could do better without the resonance.
    """
    design = cd.design
    spec = cascade_spec(design)
    el = math.radians(el_deg)
    out: dict[str, Any] = {"el_deg": el_deg, "method": "linear closed loop (closed_loop_response) and the "
                           "[loads] wind spectrum; friction as a step of Fc + Fs"}
    lines = []
    for axis in AXES:
        g = cd.gains_at(axis, el if axis == "azimuth" else 0.0)
        pm, _ = plant_models(design, axis, el)
        met = loop_metrics(g, pm)
        on_sky = math.cos(el) if axis == "azimuth" else 1.0
        rms, f, dens = wind_error_rms(g, design, el)
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(f))])  # trapezoid
        edges = np.interp(np.clip(WIND_BANDS_HZ, f[0], f[-1]), f, cum)
        bands = {f"{a:g}-{b:g} Hz": math.sqrt(max(float(hi - lo_), 0.0)) * on_sky / ARCSEC
                 for a, b, lo_, hi in zip(WIND_BANDS_HZ, WIND_BANDS_HZ[1:], edges, edges[1:], strict=False)}
        lo = getattr(design.loads, axis)
        fac = max(lo.nonuniformity_factor) if lo.nonuniformity_factor else 1.0
        jump = (lo.dry_friction_nm + lo.static_nm) * fac
        _ref, dist = _closed_loop(g, design, el)
        t = np.arange(int(round(1.0 / g.dt))) * g.dt
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yd = step_output(dist, t.size)  # = control.step_response(dist, T=t).outputs
        peak = jump * float(np.max(np.abs(yd))) * on_sky / ARCSEC
        wn = _resonance(design, axis, el)
        row: dict[str, Any] = {
            "crossover_hz": met.crossover_hz,
            "resonance_hz": None if wn is None else wn / (2 * math.pi),
            "wind_rms_arcsec": rms * on_sky / ARCSEC,
            "wind_rms_by_band_arcsec": bands,
            "friction_reversal_step_nm": jump,
            "friction_reversal_peak_arcsec": peak,
            "friction_reversal_peak_with_ff_arcsec": (
                peak * abs(1.0 - spec.friction_ff_scale) if spec.friction_feedforward else peak
            ),
        }
        if rigid and wn is not None:
            dr = _rigid(design, axis)
            gr = synthesize_axis(dr, axis, el)
            mr = loop_metrics(gr, plant_models(dr, axis, el)[0])
            row["rigid"] = {"crossover_hz": mr.crossover_hz,
                            "wind_rms_arcsec": wind_error_rms(gr, dr, el)[0] * on_sky / ARCSEC}
        out[axis] = row
        lines.append(_budget_line(axis, el_deg, row, lo.wind_amplitude_nm, spec))
    out["explanation"] = lines
    return out


def _budget_line(axis: str, el_deg: float, row: dict[str, Any], wind_amplitude_nm: float, spec: Any) -> str:
    """The printable line of one axis' budget ``row`` (:func:`disturbance_budget`)."""
    bands = row["wind_rms_by_band_arcsec"]
    top = max(bands, key=bands.get)
    txt = (f"predicted, {axis} at EL {el_deg:g} deg: crossover {row['crossover_hz']:.1f} Hz; wind (sigma "
           f"{wind_amplitude_nm / 3:g} N m) leaves {row['wind_rms_arcsec']:.2f} arcsec RMS, most of it at {top}; "
           f"a friction reversal ({row['friction_reversal_step_nm']:.0f} N m step) "
           f"{row['friction_reversal_peak_arcsec']:.1f} arcsec peak without friction feed-forward"
           + (f"; with it the model error (1 - scale {spec.friction_ff_scale:g}) leaves "
              f"{row['friction_reversal_peak_with_ff_arcsec']:.2f} (the stick phase adds a little)"
              if spec.friction_feedforward else " (feed-forward off)"))
    if "rigid" in row:
        txt += (f". Without the {row['resonance_hz']:.0f} Hz two-mass resonance (load-side encoder) the same "
                f"targets and margins give {row['rigid']['crossover_hz']:.1f} Hz and "
                f"{row['rigid']['wind_rms_arcsec']:.2f} arcsec of wind error: the resonance caps the disturbance "
                "rejection (a motor-side speed measurement or a stiffer axis would lift the cap)")
    return txt


def explain_limits(controller: Any, limits: dict[str, Any] | None = None, el_deg: float = 0.0) -> list[str]:
    """Printable lines saying what limits the pointing error of a cascade controller and why.

    For the ``seadrive simulate`` output: ``limits`` is the document of
    :func:`seadrive.jobs.simulate.job_limits` (the measurement: the run repeated with one term off),
    whose ``limiting_term_rms`` / ``limiting_term_max`` are quoted with their numbers; then the
    lines of :func:`disturbance_budget` at ``el_deg`` (the prediction: the wind error and its
    bands, the reversal step, what the same margins give without the resonance). Controllers
    that are not a :class:`seadrive.controllers.cascade.runtime.CascadeController` get the measured lines only.
    """
    lines = []
    if limits is not None:
        base = limits.get("baseline", {})
        for key, what in (("limiting_term_rms", "RMS"), ("limiting_term_max", "max")):
            term = limits.get(key)
            row = limits.get("without", {}).get(term or "", {})
            if term and "los_rms_arcsec" in row:
                b, w = (base.get("los_rms_arcsec"), row["los_rms_arcsec"]) if what == "RMS" else (
                    base.get("los_max_arcsec"), row["los_max_arcsec"])
                lines.append(f"measured: the los {what} is limited by {term} ({b:.3g} arcsec; {w:.3g} with {term} off)")
    cd = getattr(controller, "cascade", None)
    if isinstance(cd, CascadeDesign):
        lines += disturbance_budget(cd, el_deg)["explanation"]
    return lines
