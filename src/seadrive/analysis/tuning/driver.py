"""``tune(design, controller)``: the search over the controller's free parameters, the check of
the result on the whole plant family (every study elevation, every plant of the set, the exact
margins and the Nyquist count), and the before/after result with its figures."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...config.errors import DesignError
from ...config.schema import Design
from ...controllers.margins import robustness
from ...units import AXES
from .evaluate import AxisEvaluation, cascade_paths, evaluate_axis, lqg_paths
from .plants import AxisPlants, PlantCase, axis_plants, tune_spec, uncertainty_cases
from .search import SearchResult, multistart, trial_dict

__all__ = [
    "TuneResult",
    "tune",
]


def _study_grid(design: Design) -> tuple[list[float], list[float]]:
    """``(elevations, line-of-sight azimuths)`` (deg) of the study (or a default grid)."""
    if design.study is not None:
        return [float(e) for e in design.study.el_deg.values()], [float(a) for a in design.study.los_az_deg()]
    return [float(e) for e in np.arange(0.0, 76.0, 5.0)], [0.0, 45.0, 90.0]


def _ends(v: list[float], n: int = 3) -> list[float]:
    """``n`` values spread over ``v`` (its first and last included)."""
    idx = np.unique(np.round(np.linspace(0, len(v) - 1, min(n, len(v)))).astype(int))
    return [v[i] for i in idx]


@dataclass
class TuneResult:
    """Before and after a tuning.

    Attributes
    ----------
    design, tuned
        The design as given and with the tuned section(s).
    controller
        ``"cascade"`` or ``"lqg"``.
    parameters
        ``{"before": ..., "after": ...}``: the free parameters (cascade: per axis).
    search
        Per axis (cascade) or ``"both"`` (LQG) the :class:`SearchResult`.
    cases
        The plants of the set.
    check_el_deg, check_az_deg
        Elevations and line-of-sight azimuths of the check (the whole study grid's elevations).
    margins
        ``{"before"|"after": {axis: array (n_el, n_cases, 7)}}``: GM dB, PM deg, Ms, Mt, disk
        margin, crossover Hz, unstable closed-loop poles, at every check elevation and plant.
    predicted
        ``{"before"|"after": {"los", "azimuth", "elevation": array (n_el, n_az, n_cases)}}`` (arcsec RMS).
    spectra
        Predicted error spectra at the worst point, nominal plant, for the figure.
    wall_s
        Search and check time (s).
    """

    design: Design
    tuned: Design
    controller: str
    parameters: dict[str, Any]
    search: dict[str, SearchResult]
    cases: list[PlantCase]
    check_el_deg: list[float]
    check_az_deg: list[float]
    margins: dict[str, dict[str, np.ndarray]]
    predicted: dict[str, dict[str, np.ndarray]]
    spectra: dict[str, Any] = field(default_factory=dict)
    limits: dict[str, float] = field(default_factory=dict)
    wall_s: float = 0.0
    simulated: dict[str, Any] = field(default_factory=dict)

    def holds(self, which: str = "after") -> bool:
        """Every margin within the limits and every loop stable, at every check elevation and plant."""
        lim = self.limits
        for m in self.margins[which].values():
            if not (np.all(m[..., 6] == 0) and np.all(m[..., 0] >= lim["gm_db"]) and np.all(m[..., 1] >= lim["pm_deg"])
                    and np.all(m[..., 2] <= lim["ms"]) and np.all(m[..., 3] <= lim["mt"])
                    and np.all(m[..., 4] >= lim["disk_margin"])):
                return False
        return True

    def worst(self, which: str = "after") -> dict[str, float]:
        """Worst predicted LOS RMS over the set and the check grid, and the worst of each margin."""
        m = np.concatenate([v.reshape(-1, 7) for v in self.margins[which].values()])
        return {"los_rms_arcsec": float(np.nanmax(self.predicted[which]["los"])), "gm_db": float(m[:, 0].min()),
                "pm_deg": float(m[:, 1].min()), "ms": float(m[:, 2].max()), "mt": float(m[:, 3].max()),
                "disk_margin": float(m[:, 4].min()), "unstable_loops": int(np.sum(m[:, 6] > 0))}

    def to_dict(self) -> dict[str, Any]:
        """The ``tune.json`` document."""
        def arr(a: np.ndarray) -> Any:
            return np.where(np.isfinite(a), a, np.nan).tolist()

        names = ["gm_db", "pm_deg", "ms", "mt", "disk_margin", "crossover_hz", "unstable_poles"]
        out: dict[str, Any] = {
            "controller": self.controller,
            "design": self.design.name,
            "parameters": self.parameters,
            "limits": self.limits,
            "set": [c.to_dict() for c in self.cases],
            "check_el_deg": self.check_el_deg,
            "check_los_az_deg": self.check_az_deg,
            "cost_definition": "predicted drive LOS error RMS (arcsec): reference tracking (the harmonic ship motion's "
                               "exact Fourier series) + wind (the [loads] spectrum) + encoder quantisation through the "
                               "linear closed loop; worst over the plants of the set, the elevations and azimuths",
            "wall_s": self.wall_s,
            "margins_holding_after": self.holds("after"),
            "margins_holding_before": self.holds("before"),
        }
        for which in ("before", "after"):
            out[which] = {
                "worst": self.worst(which),
                "predicted_los_rms_arcsec": arr(self.predicted[which]["los"]),
                "predicted_los_rms_worst_over_set_arcsec": arr(np.nanmax(self.predicted[which]["los"], axis=2)),
                "margins": {ax: {n: arr(m[..., i]) for i, n in enumerate(names)} for ax, m in self.margins[which].items()},
            }
        out["search"] = {
            k: {"wall_s": r.wall_s, "starts": r.starts, "evaluations": len(r.trials),
                "best": None if r.best is None else trial_dict(r.best),
                "history": [[t.start, t.cost, t.shortfall, t.stable] for t in r.trials]}
            for k, r in self.search.items()
        }
        if self.simulated:
            out["simulated"] = self.simulated
        return out

    def plot(self) -> dict[str, Any]:
        """The figures: ``{"cost": ..., "margins": ..., "spectra": ...}`` (matplotlib figures)."""
        from .plots import plot_cost, plot_margins, plot_spectra

        return {"cost": plot_cost(self), "margins": plot_margins(self), "spectra": plot_spectra(self)}


# --------------------------------------------------------------------------------------
# the exact check on every plant
# --------------------------------------------------------------------------------------
def _cascade_robustness(g, pm):
    from ...controllers.cascade.loops import _controller_zpk, _k_fr, _plant_zpk, plant_response_zpk

    kz, kp_ = _controller_zpk(g)
    pz, pp = _plant_zpk(pm)
    pf = plant_response_zpk(pm, pz, pp)
    return robustness(lambda z: _k_fr(g, z)["K"] * pf(z), g.dt, np.concatenate([kp_, pp]), np.concatenate([kz, pz]))


def _exact_margins(ap: AxisPlants, per_el: list[Any], kind: str) -> np.ndarray:
    from ...controllers.lqg.synthesis import lqg_robustness

    out = np.zeros((len(ap.els), len(ap.cases), 7))
    for i in range(len(ap.els)):
        for j in range(len(ap.cases)):
            pm = ap.plants[i][j]
            r = _cascade_robustness(per_el[i], pm) if kind == "cascade" else lqg_robustness(per_el[i], pm)
            out[i, j] = (r.gm_db, r.pm_deg, r.ms, r.mt, r.disk_margin, r.crossover_hz, r.unstable_poles)
    return out


def _spectra(ap: AxisPlants, paths, k: int, a: int, loads) -> dict[str, Any]:
    """Nominal plant, reference elevation ``k``, azimuth ``a``: the wind error density and the
    tracking error lines (arcsec^2/Hz and arcsec^2)."""
    from ...units import ARCSEC

    i = k if ap.axis == "azimuth" else 0
    sky = math.cos(math.radians(ap.points_deg[k][0][1])) if ap.axis == "azimuth" else 1.0
    dt = ap.dt
    zw = np.exp(1j * ap.w_wind * dt)
    kw, _ = paths(i, zw, ap.w_wind)
    thd = ap.gd_wind[i][0] / (1 + kw * ap.pm_wind[i][0])
    from ...loads.wind import axis_wind_spectrum

    f_w = ap.w_wind / (2 * np.pi)
    lo = getattr(loads, ap.axis)
    s_w = axis_wind_spectrum(lo, f_w) if lo.wind_amplitude_nm > 0 and lo.wind_model != "constant" else 0.0 * f_w
    dens = np.abs(thd) ** 2 * s_w * (sky / ARCSEC) ** 2
    w_r, wgt = ap.ref_w[k][a]
    kr, rr = paths(i, np.exp(1j * w_r * dt), w_r)
    e = 1 - ap.g_ref[k][a][0] * rr / (1 + kr * ap.pm_ref[k][a][0])
    return {"wind_f_hz": f_w.tolist(), "wind_density_arcsec2_hz": dens.tolist(), "ref_f_hz": (w_r / (2 * np.pi)).tolist(),
            "ref_ms_arcsec2": (np.abs(e) ** 2 * wgt * (sky / ARCSEC) ** 2).tolist()}


# --------------------------------------------------------------------------------------
# the entry point
# --------------------------------------------------------------------------------------
def tune(design: Design, controller: str = "cascade", *, progress: Callable[[str], None] | None = None) -> TuneResult:
    """Tune the controller's free parameters on the design's plant family (see :mod:`seadrive.analysis.tuning`).

    Parameters
    ----------
    design
        The design (``[tune]`` for the set and the search, the controller's section for the
        spec and the starting point).
    controller
        ``"cascade"`` or ``"lqg"``.
    progress
        Called with a line per step.

    Raises
    ------
    DesignError
        For an unknown controller, or when no start reaches a point meeting every margin on
        every plant of the set (the message gives the best shortfall reached).
    """
    if controller not in ("cascade", "lqg"):
        raise DesignError(f"{design.source}: tune --controller {controller!r}: expected 'cascade' or 'lqg'")
    say = progress or (lambda s: None)
    t0 = time.perf_counter()
    tsp = tune_spec(design)
    design.require("drive")
    els, azs = _study_grid(design)
    search_els = list(tsp.el_deg) if tsp.el_deg else _ends(els, 5)
    search_azs = _ends(azs)
    from ...controllers.cascade.synthesis import cascade_spec

    cspec = cascade_spec(design)
    cases = uncertainty_cases(design, tsp, resonance_tolerance=cspec.resonance_tolerance if controller == "cascade"
                              else 0.0, stribeck=controller == "cascade")
    say(f"tune {design.name} ({controller}): {len(cases)} plants x elevations {search_els} deg x LOS azimuths "
        f"{search_azs} deg; {tsp.starts} starts, seed {tsp.seed}")
    plants = {}
    for ax in AXES:
        plants[ax] = axis_plants(design, ax, cases, search_els, search_azs)
    if controller == "cascade":
        res = _tune_cascade(design, plants, tsp, say)
    else:
        res = _tune_lqg(design, plants, tsp, say)
    tuned, params, searches, limits, before_ctl, after_ctl = res
    say("checking on every study elevation and plant of the set (exact margins, Nyquist)")
    check = {ax: axis_plants(design, ax, cases, els, search_azs) for ax in AXES}
    margins: dict[str, dict[str, np.ndarray]] = {}
    predicted: dict[str, dict[str, np.ndarray]] = {}
    spectra: dict[str, Any] = {}
    for which, make in (("before", before_ctl), ("after", after_ctl)):
        margins[which], predicted[which] = {}, {}
        evs: dict[str, AxisEvaluation] = {}
        for ax in AXES:
            per_el, paths, kind = make(ax, check[ax])
            evs[ax] = evaluate_axis(check[ax], paths, margins=False)
            margins[which][ax] = _exact_margins(check[ax], per_el, kind)
            predicted[which][ax] = evs[ax].rms_arcsec
        los = np.sqrt(evs["azimuth"].rms_arcsec ** 2 + evs["elevation"].rms_arcsec ** 2)
        predicted[which]["los"] = los
        k, a, _ = np.unravel_index(int(np.nanargmax(los)), los.shape)
        spectra[which] = {"el_deg": els[k], "los_az_deg": search_azs[a]}
        for ax in AXES:
            per_el, paths, kind = make(ax, check[ax])
            spectra[which][ax] = _spectra(check[ax], paths, int(k), int(a), design.loads)
    out = TuneResult(design=design, tuned=tuned, controller=controller, parameters=params, search=searches, cases=cases,
                     check_el_deg=els, check_az_deg=search_azs, margins=margins, predicted=predicted, spectra=spectra,
                     limits=limits, wall_s=time.perf_counter() - t0)
    w_b, w_a = out.worst("before"), out.worst("after")
    say(f"predicted worst LOS RMS over the set: {w_b['los_rms_arcsec']:.3f} -> {w_a['los_rms_arcsec']:.3f} arcsec; "
        f"margins {'hold' if out.holds('after') else 'DO NOT hold'} on every plant (worst PM {w_a['pm_deg']:.1f} deg, "
        f"Ms {w_a['ms']:.2f}); {out.wall_s:.0f} s")
    return out


def _tune_cascade(design: Design, plants: dict[str, AxisPlants], tsp, say):
    from ...controllers.cascade.synthesis import cascade_spec, design_cascade
    from .cascade import CascadeProblem, cascade_start, with_cascade_axis
    from .smooth import SmoothCascade

    cd0 = design_cascade(design, step=False, evaluate=False)
    spec = cascade_spec(design)
    tuned = design
    params: dict[str, Any] = {"before": {}, "after": {}}
    searches = {}
    limits = {}
    for ax in AXES:
        prob = CascadeProblem(design, ax, plants[ax], tsp)
        limits = {"gm_db": spec.gain_margin_db, "pm_deg": spec.phase_margin_deg, "ms": spec.ms_max, "mt": tsp.mt_max,
                  "disk_margin": tsp.disk_margin_min}
        x0 = cascade_start(design, ax, [g.scale for g in getattr(cd0, ax).gains])
        smooth = SmoothCascade(prob) if tsp.smooth else None
        say(f"{ax}: searching ({len(prob.box.params)} parameters)")
        r = multistart(prob.box, x0, prob.evaluate, starts=tsp.starts, seed=tsp.seed + AXES.index(ax),
                       max_evaluations=tsp.max_evaluations, smooth=smooth, progress=say)
        searches[ax] = r
        if r.best is None:
            best_short = min((t.shortfall for t in r.trials), default=math.inf)
            raise DesignError(f"{design.source}: [tune]: no start reached a cascade meeting every margin on every plant "
                              f"of the set on the {ax} axis (smallest shortfall {best_short:.3g}); widen the search "
                              "(starts, max_evaluations) or narrow the set")
        params["before"][ax] = x0
        params["after"][ax] = r.best.values
        tuned = with_cascade_axis(tuned, ax, r.best.values)
    # the tuned keys must synthesise to the gains judged: every scale 1
    cd1 = design_cascade(tuned, step=False, evaluate=False)
    for ad in cd1.axes():
        if any(g.scale != 1.0 for g in ad.gains):
            raise DesignError(f"{design.source}: [tune]: the tuned {ad.axis} targets do not synthesise at scale 1 "
                              f"(scales {[round(g.scale, 4) for g in ad.gains]})")

    def before(ax: str, ap: AxisPlants):
        gs = [cd0.gains_at(ax, float(e)) for e in ap.els]
        return gs, cascade_paths(gs, design), "cascade"

    def after(ax: str, ap: AxisPlants):
        gs = [cd1.gains_at(ax, float(e)) for e in ap.els]
        return gs, cascade_paths(gs, tuned), "cascade"

    return tuned, params, searches, limits, before, after


def _tune_lqg(design: Design, plants: dict[str, AxisPlants], tsp, say):
    from ...controllers.lqg.synthesis import lqg_spec as _spec
    from .lqg import LqgProblem, lqg_start, with_lqg

    prob = LqgProblem(design, plants, tsp)
    sp0 = _spec(design)
    limits = {"gm_db": sp0.gain_margin_db, "pm_deg": sp0.phase_margin_deg, "ms": sp0.ms_max, "mt": tsp.mt_max,
              "disk_margin": tsp.disk_margin_min}
    x0 = lqg_start(design)
    say(f"LQG weights: searching ({len(prob.box.params)} parameters, both axes)")
    r = multistart(prob.box, x0, prob.evaluate, starts=tsp.starts, seed=tsp.seed, max_evaluations=tsp.max_evaluations,
                   progress=say)
    if r.best is None:
        best_short = min((t.shortfall for t in r.trials), default=math.inf)
        raise DesignError(f"{design.source}: [tune]: no start reached an LQG meeting every margin on every plant of the "
                          f"set (smallest shortfall {best_short:.3g})")
    tuned = with_lqg(design, r.best.values)
    from ...controllers.lqg.synthesis import lqg_spec, synthesize_lqg_axis

    def make(d: Design):
        sp = lqg_spec(d)

        def f(ax: str, ap: AxisPlants):
            per_el = [synthesize_lqg_axis(d, ax, float(e) if (ax == "azimuth" and sp.schedule == "scheduled") else 0.0)
                      for e in ap.els]
            return per_el, lqg_paths(per_el), "lqg"
        return f

    return tuned, {"before": x0, "after": r.best.values}, {"both": r}, limits, make(design), make(tuned)
