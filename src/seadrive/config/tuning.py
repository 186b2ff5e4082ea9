"""Design-file sections of the LQG controller (``[controller.lqg]``) and of tuning by optimisation
(``[tune]``), kept beside :mod:`seadrive.config.schema` (which holds them in the design)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .errors import DesignError
from .fields import check_schedule_grid, param

__all__ = [
    "LqgSection",
    "TuneSection",
]


@dataclass(frozen=True)
class LqgSection:
    """``[controller.lqg]``: per axis a discrete LQ state feedback with integral action on the
    axis model (rigid or two-mass, current loop, measurement delay) and a steady-state Kalman
    estimator with a lumped input-disturbance torque, at the drive rate, scheduled on elevation.

    The weights follow Bryson's rule (each the size of an acceptable deviation). The
    feed-forward is the cascade's (``[controller.cascade]`` ``feedforward_gyro``,
    ``friction_feedforward`` and their settings) plus the reference's exact tracking state and
    torque (:func:`seadrive.controllers.lqg.synthesis.tracking_map`).
    See :mod:`seadrive.controllers.lqg`.
    """

    schedule: Literal["constant", "scheduled"] = param(
        "scheduled", doc="gains for J_az0 only, or per elevation and interpolated in the measured elevation"
    )
    el_grid_deg: tuple[float, ...] = param((), unit="deg", doc="schedule grid (default: the cascade's / [study] grid)")
    angle_error_arcsec: float = param(0.5, unit="arcsec", doc="acceptable load-angle error (LQ weight 1/e^2)", gt=0)
    speed_error_deg_s: float = param(0.01, unit="deg/s", doc="acceptable load-speed error (LQ weight 1/e^2)", gt=0)
    twist_error_arcsec: float = param(
        10.0, unit="arcsec", doc="acceptable motor-load twist beyond the tracking state (two-mass; LQ weight 1/e^2)", gt=0
    )
    torque_nm: float = param(3.0, unit="N*m", doc="acceptable torque beyond the feed-forward (LQ weight 1/u^2)", gt=0)
    integral_error_arcsec_s: float = param(
        0.05, unit="arcsec*s", doc="acceptable integral of the angle error (LQ weight 1/e^2 on the integrator)", gt=0
    )
    disturbance_rate_nm_s: float = param(
        10000.0, unit="N*m/s", doc="Kalman: random-walk rate of the lumped disturbance torque", gt=0
    )
    torque_noise_nm: float = param(
        300.0, unit="N*m", doc="Kalman: torque process noise per sample (model error; large: the LQ loop's margins recovered)", gt=0
    )
    angle_noise_arcsec: float = param(
        0.0, unit="arcsec", doc="Kalman: encoder noise (0: the quantisation step / sqrt(12))", ge=0
    )
    friction_ff_band_deg_s: float | None = param(
        None, unit="deg/s", doc="friction feed-forward sign tanh(rate / band) (default: the cascade's)", gt=0
    )
    disturbance_at: Literal["load", "motor"] = param(
        "load", doc="where the estimator's lumped disturbance torque acts (two-mass: load side or motor side)"
    )
    gain_margin_db: float = param(6.0, unit="dB", doc="required gain margin at the plant input", gt=0)
    phase_margin_deg: float = param(45.0, unit="deg", doc="required phase margin at the plant input", gt=0, lt=90)
    ms_max: float = param(2.0, doc="bound on the sensitivity peak Ms at the plant input", gt=1)
    anti_windup: bool = param(True, doc="hold the integrator while the torque is saturated")

    def _check(self) -> None:
        check_schedule_grid(self.el_grid_deg)



@dataclass(frozen=True)
class TuneSection:
    """``[tune]``: tuning by optimisation (``seadrive tune``) over the plant family and an
    uncertainty set, see :mod:`seadrive.analysis.tuning`.

    The set is every corner of the box: stiffness, inertias and friction each at ``1 - pct``,
    nominal and ``1 + pct``, the delay at ``-delay_samples`` ... ``+delay_samples`` (never
    below 0), at every elevation of ``el_deg``. The margins (GM, PM, Ms of the controller's own
    section, ``mt_max``, ``disk_margin_min``) are hard constraints at every plant of the set.
    """

    el_deg: tuple[float, ...] = param(
        (), unit="deg", doc="elevations of the search (default: 5 spread over the [study] grid; the check uses all)"
    )
    stiffness_pct: float = param(5.0, unit="%", doc="stiffness uncertainty +-", ge=0, lt=100)
    inertia_pct: float = param(5.0, unit="%", doc="inertia uncertainty +- (motor and load side together)", ge=0, lt=100)
    delay_samples: int = param(0, doc="delay uncertainty +- samples (0: the drive's delay is known)", ge=0, le=10)
    friction_pct: float = param(20.0, unit="%", doc="viscous friction uncertainty +- (and the friction model's error)", ge=0, lt=100)
    stribeck_fraction: float = param(
        0.0, doc="cascade: add the plant sliding through the Stribeck hump, the viscous friction minus this fraction of "
        "the dry friction's steepest fall with speed (a negative damping; judged on its margins only; 0: none)", ge=0, le=1,
    )
    disk_margin_min: float = param(0.6, doc="lowest balanced disk margin alpha at every plant of the set", ge=0, lt=2)
    mt_max: float = param(1.8, doc="bound on the complementary sensitivity peak Mt at every plant of the set", gt=1)
    seed: int = param(1, doc="seed of the multi-start points", ge=0)
    starts: int = param(3, doc="multi-start points (the design's own parameters are always one of them)", ge=1, le=64)
    max_evaluations: int = param(300, doc="cost evaluations per start (derivative-free stage)", ge=10)
    smooth: bool = param(True, doc="cascade: a gradient stage (CasADi, L-BFGS-B) before the derivative-free one per start")
    set_points: Literal["corners", "axes"] = param(
        "corners", doc="the uncertainty set: every corner of the box, or each parameter alone at its bounds"
    )

    def _check(self) -> None:
        if any(not 0 <= e <= 90 for e in self.el_deg):
            raise DesignError("el_deg: expected elevations within [0, 90] deg")
