"""The cascade's tuning problem: its free parameters are the design keys of
``[controller.cascade.<axis>]``, its gains the synthesis' own (:func:`seadrive.controllers.cascade.synthesis._gains`
at scale 1: ``Kv`` from the crossover rule at each schedule elevation), so that the tuned keys,
written to a design file, synthesise to exactly the gains the search judged."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from ...config.controllers import CascadeAxis
from ...config.schema import Design, TuneSection
from ...controllers.cascade.loops import AxisGains, _ss_response, _stable
from ...controllers.cascade.synthesis import _gains, _inertia, _resonance, cascade_spec
from .evaluate import AxisEvaluation, cascade_paths, evaluate_axis
from .plants import AxisPlants
from .search import Box, Parameter

__all__ = [
    "cascade_box",
    "cascade_start",
    "with_cascade_axis",
    "CascadeProblem",
]


def cascade_box(design: Design, axis: str) -> Box:
    """The free parameters of one axis: speed crossover, PI zero, position gain and integral,
    speed-filter corner, the speed loop's phase lead (zero and pole/zero ratio; ratio 1: no
    lead), observer bandwidth (observer on), notch width, depth and frequency (two-mass axis)."""
    rate = getattr(design.require("drive"), axis).sample_rate_hz
    spec = cascade_spec(design)
    ps = [
        Parameter("speed_bandwidth_hz", 0.5, 0.2 * rate),
        Parameter("position_bandwidth_hz", 0.05, 0.05 * rate),
        Parameter("speed_integral_ratio", 1.2, 200.0),
        Parameter("position_integral", 0.0, 1.0, log=False),  # 1 / position_integral_ratio (0: P)
        Parameter("speed_filter_hz", 10.0, 0.45 * rate),
        # the lead's pole (zero x ratio) must stay below 0.45 x the rate: 0.02 x rate x 20
        Parameter("speed_lead_hz", 0.5, 0.02 * rate),
        Parameter("speed_lead_ratio", 1.0, 20.0),
    ]
    if spec.observer:
        ps.append(Parameter("observer_bandwidth_hz", 0.05, 0.2 * rate))
    wn = _resonance(design, axis, 0.0)
    if wn is not None and getattr(spec, axis).notch != "off" and 1.6 * wn < 0.8 * math.pi * rate:
        ps += [Parameter("notch_width", 0.05, 2.0), Parameter("notch_depth", 1e-3, 0.95),
               Parameter("notch_frequency_ratio", 0.6, 1.6)]
    return Box(tuple(ps))


def _axis_values(ax: CascadeAxis) -> dict[str, float]:
    return {
        "speed_bandwidth_hz": ax.speed_bandwidth_hz, "position_bandwidth_hz": ax.position_bandwidth_hz,
        "speed_integral_ratio": ax.speed_integral_ratio,
        "position_integral": 1.0 / ax.position_integral_ratio if ax.position_integral_ratio > 0 else 0.0,
        "speed_filter_hz": ax.speed_filter_hz, "observer_bandwidth_hz": ax.observer_bandwidth_hz,
        "notch_width": ax.notch_width, "notch_depth": ax.notch_depth, "notch_frequency_ratio": ax.notch_frequency_ratio,
        # no lead (ratio 1): the search starts from a zero at the speed target
        "speed_lead_hz": ax.speed_lead_hz if ax.speed_lead_hz > 0 else ax.speed_bandwidth_hz,
        "speed_lead_ratio": ax.speed_lead_ratio if ax.speed_lead_hz > 0 else 1.0,
    }


def cascade_start(design: Design, axis: str, scales: list[float]) -> dict[str, float]:
    """The design's own point: its targets times the smallest scale the synthesis applied on
    this axis (so that the start meets the spec at scale 1), its ratios as they are."""
    v = _axis_values(getattr(cascade_spec(design), axis))
    s = min(scales)
    for k in ("speed_bandwidth_hz", "position_bandwidth_hz", "observer_bandwidth_hz"):
        v[k] *= s
    return v


def axis_section(design: Design, axis: str, values: dict[str, float]) -> CascadeAxis:
    """``[controller.cascade.<axis>]`` with ``values`` (keys of :func:`cascade_box`)."""
    kw: dict[str, Any] = {k: float(v) for k, v in values.items() if k != "position_integral"}
    if "position_integral" in values:
        pi = float(values["position_integral"])
        kw["position_integral_ratio"] = 1.0 / pi if pi > 1e-3 else 0.0
    return replace(getattr(cascade_spec(design), axis), **kw)


def with_cascade_axis(design: Design, axis: str, values: dict[str, float]) -> Design:
    """The design with ``[controller.cascade.<axis>]`` set to ``values``."""
    spec = cascade_spec(design)
    ctl = design.controller
    new_spec = replace(spec, **{axis: axis_section(design, axis, values)})
    if ctl is None:
        from ...config.controllers import ControllerSection

        return replace(design, controller=ControllerSection(cascade=new_spec))
    return replace(design, controller=replace(ctl, cascade=new_spec))


class CascadeProblem:
    """One axis' cascade on its plant family ``ap``.

    Parameters
    ----------
    design
        The design (its other axis and every other key stay as they are).
    axis
        ``"azimuth"`` or ``"elevation"``.
    ap
        The plants (:func:`seadrive.analysis.tuning.plants.axis_plants`), nominal first.
    tune
        ``[tune]``: the Mt and disk-margin bounds.
    """

    def __init__(self, design: Design, axis: str, ap: AxisPlants, tune: TuneSection) -> None:
        self.design, self.axis, self.ap, self.tune = design, axis, ap, tune
        self.spec = cascade_spec(design)
        self.box = cascade_box(design, axis)
        from ...controllers.cascade.loops import frequency_grid

        w = self._w_syn = frequency_grid(ap.dt, 1500)  # the synthesis' grid: Kv by its own interpolation
        z = np.exp(1j * w * ap.dt)
        self._pm_fr = [_ss_response(p, z) for p in ap.nominal]
        el_ref = math.radians(self.spec.design_el_deg)
        constant = axis == "elevation" or self.spec.schedule == "constant"
        self._els = [el_ref if constant else float(e) for e in ap.els]
        self._jn = [_inertia(design, axis, e) for e in self._els]
        if constant and axis == "azimuth":  # the constant design's gains come from the plant at el_ref
            from ...controllers.cascade.synthesis import plant_models

            pm_ref = plant_models(design, axis, el_ref)[0]
            self._pm_fr = [_ss_response(pm_ref, z)] * len(ap.els)
        # the synthesis' own allowances (it must meet the spec at scale 1 on the tuned keys), and a
        # little more: the check reads the margins with the exact Nyquist-grade evaluation
        # the Nyquist count on the nominal plants and on those judged on their margins only (the
        # Stribeck plant: open-loop unstable, where Ms alone does not say the loop is stable)
        self._count = [(i, ap.nominal[i]) for i in range(len(ap.els))] + [
            (i, ap.plants[i][j]) for j, c in enumerate(ap.cases) if c.margins_only for i in range(len(ap.els))]
        self.limits = (self.spec.gain_margin_db + 0.02, self.spec.phase_margin_deg + 0.1, self.spec.ms_max - 0.005,
                       tune.mt_max - 0.005, tune.disk_margin_min + 0.002)

    def gains(self, values: dict[str, float]) -> list[AxisGains]:
        """The gains at each of the set's elevations (scale 1, the synthesis' rule)."""
        d2 = with_cascade_axis(self.design, self.axis, values)
        w = self._w_syn
        return [_gains(d2, self.axis, e, 1.0, pf, w, jn, e) for e, pf, jn in zip(self._els, self._pm_fr, self._jn,
                                                                                 strict=True)]

    def judge(self, values: dict[str, float], *, stability: bool = True) -> tuple[AxisEvaluation, bool, list[AxisGains]]:
        """The evaluation on the set, the nominal loops' stability (Nyquist) and the gains."""
        gs = self.gains(values)
        d2 = with_cascade_axis(self.design, self.axis, values)
        ev = evaluate_axis(self.ap, cascade_paths(gs, d2))
        stable = all(_stable(gs[i], p) for i, p in self._count) if stability else True
        return ev, stable, gs

    def evaluate(self, values: dict[str, float]) -> tuple[float, float, bool]:
        """``(cost, shortfall, stable)`` for :func:`seadrive.analysis.tuning.search.multistart`."""
        try:
            ev, _, gs = self.judge(values, stability=False)
        except (ValueError, ZeroDivisionError, FloatingPointError, np.linalg.LinAlgError):
            return math.inf, math.inf, False
        short = ev.violation(*self.limits)
        # the Nyquist count only where it decides (a shortfall already costs the objective)
        stable = short > 0 or all(_stable(gs[i], p) for i, p in self._count)
        return ev.worst_arcsec, short, stable
