"""The LQG's tuning problem: its free parameters are the weights of ``[controller.lqg]`` (shared by
both axes), the controller the synthesis' own (:func:`seadrive.controllers.lqg.synthesis.synthesize_lqg_axis`
per schedule elevation, on the nominal design), judged on both axes' plant families at once:
the cost is the worst predicted line-of-sight error ``sqrt(az_sky^2 + el^2)``."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ...config.errors import DesignError
from ...config.schema import Design
from ...config.tuning import LqgSection, TuneSection
from ...controllers.lqg.synthesis import AxisLqg, lqg_spec, synthesize_lqg_axis
from ...controllers.margins import nyquist_unstable_poles
from .evaluate import AxisEvaluation, evaluate_axis, lqg_paths
from .plants import AxisPlants
from .search import Box, Parameter

__all__ = [
    "LQG_KEYS",
    "lqg_box",
    "lqg_start",
    "with_lqg",
    "LqgProblem",
]

LQG_KEYS = ("angle_error_arcsec", "speed_error_deg_s", "torque_nm", "integral_error_arcsec_s",
            "disturbance_rate_nm_s", "torque_noise_nm")


def lqg_box() -> Box:
    """The weights searched (log scale, decades around any sensible drive)."""
    return Box((
        Parameter("angle_error_arcsec", 0.01, 20.0), Parameter("speed_error_deg_s", 1e-4, 1.0),
        Parameter("torque_nm", 0.05, 1e4), Parameter("integral_error_arcsec_s", 1e-4, 10.0),
        Parameter("disturbance_rate_nm_s", 10.0, 1e7), Parameter("torque_noise_nm", 0.01, 1e6),
    ))


def lqg_start(design: Design) -> dict[str, float]:
    """The design's own weights."""
    sp = lqg_spec(design)
    return {k: float(getattr(sp, k)) for k in LQG_KEYS}


def with_lqg(design: Design, values: dict[str, float]) -> Design:
    """The design with ``[controller.lqg]`` set to ``values``."""
    from ...config.controllers import ControllerSection

    sp = replace(lqg_spec(design), **{k: float(v) for k, v in values.items()})
    ctl = design.controller if design.controller is not None else ControllerSection()
    return replace(design, controller=replace(ctl, lqg=sp))


class LqgProblem:
    """Both axes' LQG on their plant families.

    Parameters
    ----------
    design
        The design.
    plants
        ``{"azimuth": AxisPlants, "elevation": AxisPlants}`` (the same cases and reference points).
    tune
        ``[tune]``.
    """

    def __init__(self, design: Design, plants: dict[str, AxisPlants], tune: TuneSection) -> None:
        self.design, self.plants, self.tune = design, plants, tune
        self.box = lqg_box()
        sp = lqg_spec(design)
        self.limits = (sp.gain_margin_db + 0.02, sp.phase_margin_deg + 0.1, sp.ms_max - 0.005, tune.mt_max - 0.005,
                       tune.disk_margin_min + 0.002)

    def controllers(self, values: dict[str, float]) -> dict[str, list[AxisLqg]]:
        """Per axis the LQG at each of the set's elevations (the elevation axis: one)."""
        sp: LqgSection = replace(lqg_spec(self.design), **values)
        out = {}
        for ax, ap in self.plants.items():
            els = [float(e) for e in ap.els] if ax == "azimuth" and sp.schedule == "scheduled" else [0.0] * len(ap.els)
            out[ax] = [synthesize_lqg_axis(self.design, ax, e, spec=sp) for e in els]
        return out

    def judge(self, values: dict[str, float], *, stability: bool = True
              ) -> tuple[dict[str, AxisEvaluation], bool, dict[str, list[AxisLqg]]]:
        """Both axes' evaluations, the nominal loops' stability (Nyquist) and the controllers."""
        ctl = self.controllers(values)
        evs = {ax: evaluate_axis(ap, lqg_paths(ctl[ax])) for ax, ap in self.plants.items()}
        return evs, (self.nominal_stable(ctl) if stability else True), ctl

    def nominal_stable(self, ctl: dict[str, list[AxisLqg]]) -> bool:
        """Every nominal loop stable (Nyquist count)."""
        from ...controllers.cascade.loops import _plant_zpk, plant_response_zpk
        from ...controllers.lqg.synthesis import controller_response, controller_statespace

        for ax, ap in self.plants.items():
            for a, pm in zip(ctl[ax], ap.nominal, strict=True):
                pz, pp = _plant_zpk(pm)
                pf = plant_response_zpk(pm, pz, pp)
                kp = np.linalg.eigvals(np.asarray(controller_statespace(a).A, float)).astype(complex)
                n = nyquist_unstable_poles(lambda z, a=a, pf=pf: controller_response(a, z) * pf(z), a.dt,
                                           np.concatenate([kp, pp]), pz)
                if n:
                    return False
        return True

    @staticmethod
    def los(evs: dict[str, AxisEvaluation]) -> np.ndarray:
        """Predicted LOS RMS ``(n_ref_el, n_az, n_cases)`` (arcsec): the axes' on-sky errors combined."""
        return np.sqrt(evs["azimuth"].rms_arcsec**2 + evs["elevation"].rms_arcsec**2)

    def evaluate(self, values: dict[str, float]) -> tuple[float, float, bool]:
        """``(cost, shortfall, stable)`` for :func:`seadrive.analysis.tuning.search.multistart`."""
        try:
            evs, _, ctl = self.judge(values, stability=False)
        except (DesignError, ValueError, ArithmeticError, np.linalg.LinAlgError):  # e.g. no stabilising DARE solution
            return math.inf, math.inf, False
        short = sum(ev.violation(*self.limits) for ev in evs.values())
        stable = short > 0 or self.nominal_stable(ctl)
        return float(self.los(evs).max()), short, stable
