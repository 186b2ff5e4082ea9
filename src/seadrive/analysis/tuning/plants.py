"""The plant family a tuning is judged on: the uncertainty set of ``[tune]`` at the study's
elevations, each plant's frequency responses on the frequency grids of the cost and of the
margins, the design's reference spectra and wind spectrum.

Everything the cost needs from a plant is computed here once (a python-control model per
plant, its responses on fixed grids); a candidate controller is then judged by products of
arrays (:mod:`seadrive.analysis.tuning.evaluate`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from ...config.schema import Design, TuneSection
from ...controllers.cascade.loops import (
    _plant_zpk,
    _ss_response,
    frequency_grid,
    plant_response_zpk,
)
from ...units import AXES

__all__ = [
    "tune_spec",
    "PlantCase",
    "case_design",
    "uncertainty_cases",
    "AxisPlants",
    "axis_plants",
]


def tune_spec(design: Design) -> TuneSection:
    """The ``[tune]`` section (defaults when the design has none)."""
    return design.tune if design.tune is not None else TuneSection()


@dataclass(frozen=True)
class PlantCase:
    """One plant of the uncertainty set: factors on the nominal design.

    Attributes
    ----------
    stiffness, inertia, friction
        Factors on the torsional stiffness, on every inertia (motor and load side, both axes'
        mount inertias) and on the viscous friction.
    delay
        Samples added to the measurement delay (never below 0 in total).
    resonance
        Factor on the stiffness that moves the two-mass resonance (the synthesis'
        ``resonance_tolerance`` variants), applied on top of ``stiffness``.
    stribeck
        Fraction of the dry friction's steepest fall with speed
        (:func:`seadrive.loads.friction.stribeck_slope_max`) taken off the viscous friction: the
        axis linearised where it slides slowly through the Stribeck hump (at velocity reversals),
        a negative damping. Such a plant is judged on its margins only (it holds for moments,
        not along the run: its predicted error is not part of the cost).
    """

    stiffness: float = 1.0
    inertia: float = 1.0
    friction: float = 1.0
    delay: int = 0
    resonance: float = 1.0
    stribeck: float = 0.0

    @property
    def margins_only(self) -> bool:
        """Judged on its margins, not on its predicted error (the Stribeck plant)."""
        return self.stribeck > 0

    @property
    def label(self) -> str:
        """``"k+10% J-10% b+20% m+1"`` (nominal: ``"nominal"``)."""
        parts = []
        for tag, f in (("k", self.stiffness * self.resonance), ("J", self.inertia), ("b", self.friction)):
            if abs(f - 1.0) > 1e-12:
                parts.append(f"{tag}{100 * (f - 1):+.3g}%")
        if self.delay:
            parts.append(f"m{self.delay:+d}")
        if self.stribeck:
            parts.append(f"Stribeck x{self.stribeck:g}")
        return " ".join(parts) or "nominal"

    def to_dict(self) -> dict[str, float | int | str]:
        """JSON form."""
        return {"label": self.label, "stiffness": self.stiffness * self.resonance, "inertia": self.inertia,
                "friction": self.friction, "delay_samples": self.delay, "stribeck": self.stribeck}


def case_design(design: Design, case: PlantCase) -> Design:
    """The design with the case's factors applied (both axes)."""
    drv = design.require("drive")
    drives = {}
    for ax in AXES:
        dr = getattr(drv, ax)
        m0 = int(round(dr.delay_s * dr.sample_rate_hz))
        m = max(0, m0 + case.delay)
        drives[ax] = replace(dr, stiffness_nm_rad=dr.stiffness_nm_rad * case.stiffness * case.resonance,
                             delay_s=m / dr.sample_rate_hz)
    mt = design.mount
    az = replace(mt.azimuth, inertia_el0=mt.azimuth.inertia_el0 * case.inertia, inertia_el90=mt.azimuth.j90 * case.inertia,
                 tube=None)
    el = replace(mt.elevation, inertia=mt.elevation.inertia * case.inertia)
    loads = design.loads
    from ...loads.friction import stribeck_slope_max

    lo = {ax: replace(getattr(loads, ax), viscous_nm_s_rad=getattr(loads, ax).viscous_nm_s_rad * case.friction
                      - case.stribeck * stribeck_slope_max(getattr(loads, ax)))
          for ax in AXES}
    return replace(design, drive=replace(drv, **drives), mount=replace(mt, azimuth=az, elevation=el),
                   loads=replace(loads, **lo))


def uncertainty_cases(design: Design, spec: TuneSection | None = None, *, resonance_tolerance: float = 0.0,
                      stribeck: bool = False) -> list[PlantCase]:
    """The plants of the set: the nominal first, then (``set_points = "corners"``) every corner
    of the box or (``"axes"``) each factor alone at its bounds, then the synthesis' resonance
    variants (stiffness times ``(1 -+ resonance_tolerance)^2``), then with ``stribeck`` and
    ``[tune] stribeck_fraction > 0`` the nominal plant sliding through the Stribeck hump
    (:class:`PlantCase` ``stribeck``; only where the static friction exceeds the Coulomb level on
    some axis). Duplicates are dropped."""
    sp = tune_spec(design) if spec is None else spec
    ks = (1 - sp.stiffness_pct / 100, 1 + sp.stiffness_pct / 100) if sp.stiffness_pct > 0 else ()
    js = (1 - sp.inertia_pct / 100, 1 + sp.inertia_pct / 100) if sp.inertia_pct > 0 else ()
    bs = (1 - sp.friction_pct / 100, 1 + sp.friction_pct / 100) if sp.friction_pct > 0 else ()
    ms = (-sp.delay_samples, sp.delay_samples) if sp.delay_samples > 0 else ()
    cases = [PlantCase()]
    if sp.set_points == "corners":
        for k, j, b, m in itertools.product(ks or (1.0,), js or (1.0,), bs or (1.0,), ms or (0,)):
            cases.append(PlantCase(stiffness=k, inertia=j, friction=b, delay=m))
    else:
        cases += [PlantCase(stiffness=k) for k in ks] + [PlantCase(inertia=j) for j in js]
        cases += [PlantCase(friction=b) for b in bs] + [PlantCase(delay=m) for m in ms]
    if resonance_tolerance > 0:
        cases += [PlantCase(resonance=f * f) for f in (1 - resonance_tolerance, 1 + resonance_tolerance)]
    if stribeck and sp.stribeck_fraction > 0 and any(
            getattr(design.loads, ax).static_nm > getattr(design.loads, ax).dry_friction_nm for ax in AXES):
        cases.append(PlantCase(stribeck=sp.stribeck_fraction))
    out, seen = [], set()
    for c in cases:
        key = (round(c.stiffness * c.resonance, 12), round(c.inertia, 12), round(c.friction, 12), c.delay,
               round(c.stribeck, 12))
        if key not in seen:
            seen.add(key)
            out.append(c)
    return out


# --------------------------------------------------------------------------------------
# one axis: every plant of the set at every elevation, on the grids
# --------------------------------------------------------------------------------------
@dataclass
class AxisPlants:
    """The responses of one axis' plants on the cost and margin grids.

    Attributes
    ----------
    axis
        ``"azimuth"`` or ``"elevation"``.
    dt
        Sample period (s).
    els
        Elevations (rad) of the set (one, 0, for the elevation axis: its plant does not depend on it).
    cases
        The plants (:class:`PlantCase`), the same at every elevation.
    delays
        Measurement delay (samples) of each case, ``(n_cases,)``.
    w_m
        Margin grid (rad/s): :func:`frequency_grid` with 1500 points (the synthesis' own) and a
        dense band over the two-mass resonances.
    g_m, pm_m
        ``(n_el, n_cases, n_m)``: torque -> true angle ``G`` and -> measured angle ``Pm = z^-m G``.
    w_wind, wind_weight
        Wind grid (rad/s) and the trapezoid weights ``S_wind(f) df`` (N m^2), ``(n_w,)``.
    gd_wind, g_wind, pm_wind
        ``(n_el, n_cases, n_w)``: disturbance -> angle ``Gd``, ``G`` and ``Pm`` on the wind grid.
    ref_w
        Per elevation a list over the study azimuths of the reference lines: ``(w rad/s,
        |R|^2 weight)`` such that the tracking error's mean square is ``sum |E(w)|^2 weight``.
    g_ref, pm_ref
        Per elevation and azimuth ``(n_cases, n_lines)`` responses at the reference lines.
    noise_var
        Encoder quantisation variance (rad^2).
    nominal
        Per elevation the nominal plant as a python-control model (for the Nyquist count).
    """

    axis: str
    dt: float
    els: NDArray[np.float64]
    cases: list[PlantCase]
    delays: NDArray[np.int64]
    w_m: NDArray[np.float64]
    g_m: NDArray[np.complex128]
    pm_m: NDArray[np.complex128]
    w_wind: NDArray[np.float64]
    wind_weight: NDArray[np.float64]
    gd_wind: NDArray[np.complex128]
    g_wind: NDArray[np.complex128]
    pm_wind: NDArray[np.complex128]
    ref_w: list[list[tuple[NDArray[np.float64], NDArray[np.float64]]]]
    g_ref: list[list[NDArray[np.complex128]]]
    pm_ref: list[list[NDArray[np.complex128]]]
    noise_var: float
    points_deg: list[list[tuple[float, float]]] = field(default_factory=list)
    nominal: list = field(default_factory=list)
    plants: list[list] = field(default_factory=list)


def _responses(design: Design, axis: str, el: float, zs: list[NDArray[np.complex128]]):
    """``(G, Gd, m, Pm_ss)`` of the design's axis at ``el``: responses at each array of ``zs``."""
    from ...controllers.cascade.synthesis import delay_samples, plant_models
    from ...plant.linear import linear_model

    dr = getattr(design.require("drive"), axis)
    dt = 1.0 / dr.sample_rate_hz
    sys = linear_model(design, axis, el=el, current_loop=True, dt=dt)
    g = sys[sys.output_index["angle"], sys.input_index["torque"]]
    gd = sys[sys.output_index["angle"], sys.input_index["disturbance"]]
    gz, gp = _plant_zpk(g)
    gfun = plant_response_zpk(g, gz, gp)
    out_g = [gfun(z) for z in zs]
    out_gd = [_ss_response(gd, z) for z in zs]
    return out_g, out_gd, delay_samples(design, axis), plant_models(design, axis, el)[0]


def _reference_lines(design: Design, points_deg: list[tuple[float, float]], *, dt_s: float = 0.05,
                     energy: float = 1 - 1e-7) -> dict[str, list[tuple[NDArray, NDArray]]]:
    """Per axis and point the lines of the deck-frame reference under the harmonic ship motion
    (as :func:`seadrive.analysis.budget.predicted_tracking`: exact Fourier series over the
    common period), those carrying ``energy`` of its mean square: ``(w, weight)``, the mean
    square of the tracking error being ``sum |E(w)|^2 weight``."""
    from ..budget import _periodic_references

    _, n, f, refs = _periodic_references(design, points_deg, dt_s)
    out: dict[str, list] = {ax: [] for ax in AXES}
    for ref in refs:
        for ax, r in (("azimuth", ref.az), ("elevation", ref.el)):
            spec = np.fft.rfft(r - r.mean())[1 : n // 2]
            wgt = 2 * np.abs(spec) ** 2 / n**2
            order = np.argsort(wgt)[::-1]
            cum = np.cumsum(wgt[order])
            keep = order[: int(np.searchsorted(cum, energy * cum[-1])) + 1] if cum[-1] > 0 else order[:1]
            keep = np.sort(keep)
            out[ax].append((2 * np.pi * f[1 : n // 2][keep], wgt[keep]))
    return out


def _margin_grid(design: Design, axis: str, cases: list[PlantCase], els: NDArray[np.float64], dt: float
                 ) -> NDArray[np.float64]:
    """The synthesis' 1500-point grid, with 600 more points over the band of the two-mass
    resonances of every plant and elevation (+-15 %): the sensitivity peak of a lightly damped
    mode is narrower than the log grid's step."""
    from ...controllers.cascade.synthesis import _resonance

    w = frequency_grid(dt, 1500)
    wns = [wn for c in cases for e in els if (wn := _resonance(case_design(design, c), axis, float(e))) is not None]
    if wns:
        lo, hi = 0.85 * min(wns), min(1.15 * max(wns), w[-1])
        if lo < hi:
            w = np.unique(np.concatenate([w, np.linspace(lo, hi, 600)]))
    return w


def axis_plants(design: Design, axis: str, cases: list[PlantCase], els_deg: list[float],
                los_az_deg: list[float], *, n_wind: int = 400) -> AxisPlants:
    """Every plant of ``cases`` for ``axis`` at the elevations ``els_deg`` on the grids of the
    cost and the margins (see :class:`AxisPlants`); the reference lines of the targets
    ``(los_az, el)`` for every ``los_az`` of ``los_az_deg`` at those elevations."""
    from ...loads.wind import WIND_BAND_HZ, axis_wind_spectrum

    dr = getattr(design.require("drive"), axis)
    dt = 1.0 / dr.sample_rate_hz
    els = np.radians(els_deg) if axis == "azimuth" else np.array([0.0])
    w_m = _margin_grid(design, axis, cases, els, dt)
    lo = getattr(design.loads, axis)
    if lo.wind_amplitude_nm > 0 and lo.wind_model != "constant":
        f_w = np.geomspace(*WIND_BAND_HZ, n_wind)
        s_w = axis_wind_spectrum(lo, f_w)
        wgt = np.zeros(n_wind)
        df = np.diff(f_w)
        wgt[:-1] += 0.5 * df * s_w[:-1]
        wgt[1:] += 0.5 * df * s_w[1:]
    else:
        f_w, wgt = np.array([1.0]), np.zeros(1)
    w_w = 2 * np.pi * f_w
    pts_all = [[(a, float(e)) for a in los_az_deg] for e in els_deg]
    ref_all = [_reference_lines(design, pts)[axis] for pts in pts_all]
    # the elevation axis: one plant (at EL 0) but the reference of every study elevation
    n_el = len(els)
    shape = (n_el, len(cases))
    g_m = np.zeros((*shape, w_m.size), complex)
    g_w = np.zeros((*shape, w_w.size), complex)
    gd_w = np.zeros_like(g_w)
    delays = np.zeros(len(cases), int)
    # reference lines: those of reference elevation k belong to plant elevation k (azimuth) or 0
    owner = [k if axis == "azimuth" else 0 for k in range(len(ref_all))]
    g_ref: list[list] = [[np.zeros((len(cases), w_r.size), complex) for w_r, _ in refs] for refs in ref_all]
    nominal, plants = [], []
    for i, e in enumerate(els):
        mine = [(k, a) for k in range(len(ref_all)) if owner[k] == i for a in range(len(ref_all[k]))]
        w_lines = np.concatenate([ref_all[k][a][0] for k, a in mine]) if mine else np.zeros(0)
        row = []
        for j, c in enumerate(cases):
            dc = case_design(design, c)
            zs = [np.exp(1j * w_m * dt), np.exp(1j * w_w * dt), np.exp(1j * w_lines * dt)]
            (gm_, gw_, gl_), (_gdm, gdw_, _gdl), m, pm_ss = _responses(dc, axis, float(e), zs)
            g_m[i, j], g_w[i, j], gd_w[i, j] = gm_, gw_, gdw_
            delays[j] = m
            pos = 0
            for k, a in mine:
                nw = ref_all[k][a][0].size
                g_ref[k][a][j] = gl_[pos : pos + nw]
                pos += nw
            row.append(pm_ss)
            if j == 0:
                nominal.append(pm_ss)
        plants.append(row)
    zm = np.exp(1j * w_m * dt)
    zw = np.exp(1j * w_w * dt)
    pm_m = g_m * zm[None, None, :] ** (-delays[None, :, None])
    pm_w = g_w * zw[None, None, :] ** (-delays[None, :, None])
    pm_ref = [[arr * np.exp(1j * w_r * dt)[None, :] ** (-delays[:, None]) for arr, (w_r, _) in zip(gl, refs, strict=True)]
              for gl, refs in zip(g_ref, ref_all, strict=True)]
    q = 2 * math.pi / 2**dr.encoder_bits
    return AxisPlants(axis=axis, dt=dt, els=els, cases=cases, delays=delays, w_m=w_m, g_m=g_m, pm_m=pm_m, w_wind=w_w,
                      wind_weight=wgt, gd_wind=gd_w, g_wind=g_w, pm_wind=pm_w, ref_w=ref_all, g_ref=g_ref, pm_ref=pm_ref,
                      noise_var=q * q / 12.0, points_deg=pts_all, nominal=nominal, plants=plants)
