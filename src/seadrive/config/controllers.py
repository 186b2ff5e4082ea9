"""Design-file sections of the drive controllers (``[controller]``, ``[controller.mpc]``,
``[controller.cascade]`` and its axes), kept beside :mod:`seadrive.config.schema` (which holds
them in the design); the LQG's section is in :mod:`seadrive.config.tuning`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .errors import DesignError
from .fields import check_schedule_grid, param
from .tuning import LqgSection

__all__ = [
    "CascadeAxis",
    "CascadeSection",
    "ControllerSection",
    "MpcSection",
]


@dataclass(frozen=True)
class MpcSection:
    """``[controller.mpc]``: the model predictive drive controllers (linear OSQP and CasADi NMPC).

    The weights follow Bryson's rule: each is the size of an acceptable deviation, so the
    cost is ``sum (e/angle_error)^2 + (w/speed_error)^2 + (du/torque)^2`` with ``du`` the torque
    beyond the reference feedforward; the same sizes scale the QP/NLP variables to O(1).
    Limits default to the drive's ``torque_max_nm`` and ``speed_max_deg_s``.
    """

    horizon: int = param(20, doc="prediction horizon N (MPC samples)", ge=2, le=400)
    rate_hz: float = param(500.0, unit="Hz", doc="MPC rate (the drive rate must be a whole multiple)", gt=0)
    angle_error_arcsec: float = param(1.0, unit="arcsec", doc="acceptable angle tracking error (weight 1/e^2)", gt=0)
    speed_error_deg_s: float = param(0.01, unit="deg/s", doc="acceptable speed tracking error (weight 1/e^2)", gt=0)
    torque_nm: float = param(100.0, unit="N*m", doc="acceptable torque beyond the feedforward (weight 1/u^2)", gt=0)
    torque_max_nm: float | None = param(None, unit="N*m", doc="hard torque limit (default: the drive's)", gt=0)
    speed_max_deg_s: float | None = param(None, unit="deg/s", doc="hard speed limit (default: the drive's)", gt=0)
    torque_rate_max_nm_s: float | None = param(None, unit="N*m/s", doc="hard torque-rate limit (none if absent)", gt=0)
    error_soft_arcsec: float | None = param(None, unit="arcsec", doc="soft bound on the angle error (slack, none if absent)", gt=0)
    slack_weight: float = param(1.0e3, doc="weight of the squared scaled slack of the soft bound", gt=0)
    disturbance_rate_nm_s: float = param(2000.0, unit="N*m/s", doc="disturbance random-walk rate of the observer", gt=0)
    angle_noise_arcsec: float = param(0.05, unit="arcsec", doc="encoder noise floor of the observer", gt=0)
    el_update_deg: float = param(0.5, unit="deg", doc="elevation step at which J_az(el) updates the azimuth QP", gt=0)
    osqp_eps: float = param(1.0e-3, doc="OSQP absolute tolerance eps_abs on the scaled problem (eps_rel = 0)", gt=0, lt=1)
    osqp_max_iter: int = param(200, doc="OSQP iteration limit per solve", ge=1)
    qp_form: Literal["condensed", "sparse"] = param(
        "condensed", doc="QP the OSQP MPC solves: condensed (moves only) or sparse (states and moves); the same problem"
    )
    friction_feedforward: bool = param(
        False, doc="OSQP MPC: the [loads] friction model at the reference over the horizon as a known disturbance"
    )
    friction_ff_band_deg_s: float = param(
        0.01, unit="deg/s", doc="the friction model's smooth sign: tanh(reference rate / band)", gt=0
    )
    nmpc_solver: Literal["sqpmethod", "ipopt"] = param("sqpmethod", doc="NLP solver of the NMPC")
    nmpc_qpsol: Literal["qrqp", "osqp"] = param("qrqp", doc="QP solver inside sqpmethod")
    nmpc_tol: float = param(1.0e-6, doc="NLP tolerance (scaled problem)", gt=0, lt=1)
    nmpc_max_iter: int = param(20, doc="NLP iteration limit per solve", ge=1)
    nmpc_codegen: bool = param(False, doc="compile the NLP functions to C with gcc")
    nmpc_substeps: int = param(2, doc="RK4 steps per MPC sample in the NMPC model", ge=1, le=50)
    nmpc_mechanics: Literal["design", "rigid"] = param(
        "design", doc="NMPC prediction model: the drives' [drive.*] mechanics (two-mass: 8 states) or rigid (4)"
    )


@dataclass(frozen=True)
class CascadeAxis:
    """``[controller.cascade.<axis>]``: the loop-shaping targets of one axis.

    The speed loop is a PI (zero at ``speed_bandwidth / speed_integral_ratio``) on the
    speed estimated from the encoder, the position loop a P (or PI) whose gain sets the
    position bandwidth. The synthesis (:mod:`seadrive.controllers.cascade.synthesis`) scales the three target
    bandwidths (speed, position, observer) down together until the loop at every design
    elevation meets the margins of ``[controller.cascade]``.
    """

    speed_bandwidth_hz: float = param(10.0, unit="Hz", doc="target crossover of the speed loop", gt=0)
    position_bandwidth_hz: float = param(1.25, unit="Hz", doc="target position-loop gain Kp/(2 pi)", gt=0)
    speed_integral_ratio: float = param(8.0, doc="speed crossover / PI zero frequency", gt=1)
    position_integral_ratio: float = param(0.0, doc="position gain / PI zero frequency; 0: P position loop", ge=0)
    speed_filter_hz: float = param(200.0, unit="Hz", doc="first-order low-pass on the encoder-differenced speed", gt=0)
    notch: Literal["auto", "on", "off"] = param("auto", doc="notch on the two-mass resonance (auto: if two-mass)")
    notch_depth: float = param(0.05, doc="notch depth |N| at its centre (zeta_zero/zeta_pole)", gt=0, lt=1)
    notch_width: float = param(0.7, doc="notch pole damping zeta_pole (width)", gt=0, le=2)
    notch_frequency_ratio: float = param(
        1.0, doc="notch centre / the axis' free two-mass resonance (1: on the resonance)", gt=0.2, lt=5
    )
    observer_bandwidth_hz: float = param(2.0, unit="Hz", doc="target bandwidth of the observer's Q filter", gt=0)
    speed_lead_hz: float = param(
        0.0, unit="Hz", doc="zero of a first-order phase lead (1 + s/wz)/(1 + s/wp) on the speed error; 0: no lead", ge=0
    )
    speed_lead_ratio: float = param(1.0, doc="the lead's pole / zero frequency (1: no lead)", ge=1, le=100)


@dataclass(frozen=True)
class CascadeSection:
    """``[controller.cascade]``: the classical cascaded drive controller, synthesised from specs.

    Current loop (inside the drive, ``[drive.<axis>] current_loop_bandwidth_hz``) / speed PI
    (+ notch) / position P or PI, one per axis; optional disturbance observer on the speed
    loop and feed-forward of the reference (rate, J*acceleration) and of the ship's angular
    acceleration from the gyro. See :mod:`seadrive.controllers.cascade.synthesis` and :mod:`seadrive.controllers`.
    """

    schedule: Literal["constant", "scheduled"] = param(
        "scheduled", doc="gains for J_az0 only, or synthesised per elevation and interpolated"
    )
    design_el_deg: float = param(0.0, unit="deg", doc="elevation the constant design is made for", ge=0, le=90)
    el_grid_deg: tuple[float, ...] = param((), unit="deg", doc="evaluation/schedule grid (default: [study] el grid)")
    phase_margin_deg: float = param(45.0, unit="deg", doc="required phase margin", gt=0, lt=90)
    gain_margin_db: float = param(6.0, unit="dB", doc="required gain margin", gt=0)
    ms_max: float = param(2.0, doc="bound on the sensitivity peak Ms", gt=1)
    resonance_tolerance: float = param(
        0.0, doc="the spec must also hold with the two-mass resonance off by this fraction (stiffness (1 +- tol)^2)",
        ge=0, lt=0.5,
    )
    observer: bool = param(True, doc="disturbance observer on the speed loop")
    feedforward_rate: bool = param(True, doc="reference rate into the speed loop")
    feedforward_accel: bool = param(True, doc="J * reference acceleration into the torque")
    feedforward_gyro: bool = param(True, doc="J * ship angular acceleration (from the gyro) into the torque")
    delay_compensation: bool = param(True, doc="shift the reference by the measurement delay")
    gyro_filter_hz: float = param(5.0, unit="Hz", doc="low-pass of the differentiated gyro rates", gt=0)
    friction_feedforward: bool = param(
        False, doc="nominal friction model ([loads], Stribeck + viscous, angle table) at the reference rate into the torque"
    )
    friction_ff_band_deg_s: float = param(
        0.01, unit="deg/s", doc="friction feed-forward sign: tanh(reference rate / band)", gt=0
    )
    friction_ff_scale: float = param(1.0, doc="friction feed-forward gain (1: exact model; <1: underestimate)", ge=0)
    anti_windup_ratio: float = param(1.0, doc="back-calculation gain, in units of the PI zero frequency", ge=0)
    azimuth: CascadeAxis = param(factory=CascadeAxis, doc="azimuth loop targets")
    elevation: CascadeAxis = param(factory=CascadeAxis, doc="elevation loop targets")

    def _check(self) -> None:
        check_schedule_grid(self.el_grid_deg)


@dataclass(frozen=True)
class ControllerSection:
    """``[controller]``: the drive controllers and which one the simulator runs by default."""

    default: str = param("cascade", doc="controller run by default (a name known to make_controller)")
    mpc: MpcSection | None = param(None, doc="model predictive controllers")
    cascade: CascadeSection | None = param(None, doc="cascaded PI/PI/P controllers (loop shaping)")
    lqg: LqgSection | None = param(None, doc="LQ state feedback with integral action and a Kalman estimator")

    def _check(self) -> None:
        if not self.default.strip():
            raise DesignError(f"default = {self.default!r}: expected the name of a controller, e.g. 'cascade'")
