"""The design-file sections of on-sky pointing: the INS (``[ins]``), the tracking camera and its
outer loop (``[tracker]``), star-tracker-aided attitude (``[attitude]``) and the pointing budget
(``[goal]``). Part of the schema (:mod:`seadrive.config.schema` imports them)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from .errors import DesignError
from .fields import param

__all__ = ["Ins", "Tracker", "Attitude", "Goal", "check_mount_limits"]


@dataclass(frozen=True)
class Ins:
    """``[ins]``: the attitude sensor whose measured attitude the reference is computed from.

    Each axis' error is a constant bias plus a random error of RMS ``*_noise_arcsec``
    (:mod:`seadrive.world.ins`). ``model = "datasheet"`` (the default) builds the random error
    from the datasheet's quantities: a slow error (a second-order Gauss-Markov process of
    ``correlation_time_s``, or with ``damping < 1`` a damped oscillation such as the Schuler
    mode: ``correlation_time_s = 806`` s is 1/omega_Schuler) plus the angle random walk
    ``arw_deg_rthr`` of the INS's gyros above the aiding's corner ``1/(2 pi correlation_time_s)``
    (one-sided PSD ``2 N^2/(2 pi f)^2``), band-limited by the INS output
    (``output_bandwidth_hz``, second-order Butterworth); the slow error's RMS is what is left of
    ``*_noise_arcsec`` after the random walk's. ``model = "first_order"`` is the earlier model
    (a first-order spectrum of corner ``noise_corner_hz``; implied when only that key is given).
    Defaults: a navigation-grade marine INS, Exail (iXblue) PHINS datasheet: roll/pitch 0.01
    deg RMS, heading 0.01 deg x secant(latitude) RMS, split evenly into bias and random error
    (0.01 deg / sqrt(2) = 25.5 arcsec each, our assumption); the PHINS datasheet gives no angle
    random walk: 0.002 deg/sqrt(h) is the navigation-grade class value (Honeywell HG9900
    datasheet, <= 0.002 deg/sqrt(h)); the 300 s correlation time and the 100 Hz output
    bandwidth are our assumptions (PHINS outputs up to 200 Hz). All ``*_arcsec`` zero is a perfect
    attitude sensor (an axis with no random error has no random walk either).
    """

    roll_bias_arcsec: float = param(25.5, unit="arcsec", doc="roll bias", ge=-36000, le=36000)
    pitch_bias_arcsec: float = param(25.5, unit="arcsec", doc="pitch bias", ge=-36000, le=36000)
    heading_bias_arcsec: float = param(25.5, unit="arcsec", doc="heading bias (at the equator; x sec(latitude))", ge=-36000, le=36000)
    roll_noise_arcsec: float = param(25.5, unit="arcsec", doc="roll random error, RMS", ge=0, le=36000)
    pitch_noise_arcsec: float = param(25.5, unit="arcsec", doc="pitch random error, RMS", ge=0, le=36000)
    heading_noise_arcsec: float = param(25.5, unit="arcsec", doc="heading random error, RMS (x sec(latitude))", ge=0, le=36000)
    model: Literal["datasheet", "first_order"] | None = param(
        None, doc="random error model: datasheet (slow + angle random walk) or first_order (default: datasheet)"
    )
    noise_corner_hz: float | None = param(None, unit="Hz", doc="first_order: corner of the first-order spectrum (default 0.05)", ge=1e-6, le=1e3)
    correlation_time_s: float = param(300.0, unit="s", doc="datasheet: correlation time of the slow error", gt=0, le=1e7)
    damping: float = param(1.0, doc="datasheet: damping of the slow error (1: second-order Gauss-Markov)", gt=0, le=1)
    arw_deg_rthr: float = param(0.002, unit="deg/sqrt(h)", doc="datasheet: angle random walk of the INS's gyros", ge=0, le=100)
    output_bandwidth_hz: float = param(100.0, unit="Hz", doc="datasheet: INS output bandwidth (2nd-order Butterworth)", gt=0, le=1e5)

    @property
    def kind(self) -> str:
        """The random error model in force: ``model``, else ``first_order`` when only
        ``noise_corner_hz`` is given, else ``datasheet``."""
        if self.model is not None:
            return self.model
        return "first_order" if self.noise_corner_hz is not None else "datasheet"

    @property
    def corner_hz(self) -> float:
        """The first-order model's corner (Hz), default 0.05."""
        return 0.05 if self.noise_corner_hz is None else self.noise_corner_hz

    def _check(self) -> None:
        if self.model == "datasheet" and self.noise_corner_hz is not None:
            raise DesignError("noise_corner_hz: only used by model = 'first_order', not 'datasheet'")


@dataclass(frozen=True)
class Tracker:
    """``[tracker]``: a tracking camera on the telescope's line of sight and the outer loop it
    closes (:mod:`seadrive.plant.camera`, :mod:`seadrive.controllers.outer`).

    The camera measures the target's offset from the boresight in two image axes
    (cross-elevation ``x``, elevation ``y``), averaged over ``exposure_s`` (box), ``latency_s``
    old when it arrives, with ``noise_arcsec`` (1 sigma per axis) and ``dropout_probability``
    of frames without a centroid; outside the square field ``|x|, |y| <= fov_arcsec`` the
    target is lost (the loop falls back to the INS pointing until it re-enters). The outer loop
    integrates the image error into a correction of the axis references at the frame rate,
    with the crossover ``bandwidth_hz`` (lowered, if needed, until the margins hold at every
    elevation). Absent: no camera loop.
    """

    rate_hz: float = param(unit="Hz", doc="frame rate", gt=0)
    exposure_s: float = param(unit="s", doc="exposure (the frame averages the image motion over it)", gt=0)
    fov_arcsec: float = param(unit="arcsec", doc="half-width of the (square) field", gt=0)
    latency_s: float = param(0.0, unit="s", doc="readout and centroiding: age of a measurement when it arrives", ge=0)
    noise_arcsec: float = param(0.0, unit="arcsec", doc="centroid noise, 1 sigma per image axis", ge=0)
    dropout_probability: float = param(0.0, doc="probability that a frame has no centroid", ge=0, lt=1)
    seed: int = param(0, doc="seed of the centroid noise and the dropouts", ge=0)
    bandwidth_hz: float = param(0.5, unit="Hz", doc="target crossover of the outer loop", gt=0)
    phase_margin_deg: float = param(45.0, unit="deg", doc="required phase margin of the outer loop", gt=0, lt=90)
    gain_margin_db: float = param(6.0, unit="dB", doc="required gain margin of the outer loop", gt=0)

    def _check(self) -> None:
        frame = 1.0 / self.rate_hz
        if self.rate_hz < 2.0 * self.bandwidth_hz:
            raise DesignError(
                f"rate_hz = {self.rate_hz:g}: expected a frame rate >= 2 x the outer loop's bandwidth_hz = "
                f"{self.bandwidth_hz:g} Hz"
            )
        if self.exposure_s > frame * (1 + 1e-9):
            raise DesignError(f"exposure_s = {self.exposure_s:g}: expected <= the frame period {frame:g} s")
        if self.latency_s > 10.0 * frame * (1 + 1e-9):
            raise DesignError(
                f"latency_s = {self.latency_s:g}: expected <= 10 frame periods ({10 * frame:g} s at {self.rate_hz:g} Hz)"
            )


@dataclass(frozen=True)
class Attitude:
    """``[attitude]``: star-tracker-aided attitude (:mod:`seadrive.world.attitude`).

    A star tracker (``rate_hz``, ``noise_arcsec`` per axis, ``latency_s``, a frame has a
    solution with probability ``availability``) measures the attitude; a Kalman filter whose
    process model is the ``[ins]`` error model (slow error and the gyros' angle random walk)
    estimates the INS's error from the fixes and corrects the attitude the reference is
    computed from. Absent: the INS alone.
    """

    rate_hz: float = param(10.0, unit="Hz", doc="star tracker frame rate", gt=0)
    noise_arcsec: float = param(2.0, unit="arcsec", doc="star tracker noise, 1 sigma per axis", gt=0)
    latency_s: float = param(0.0, unit="s", doc="age of a star tracker fix when it arrives", ge=0)
    availability: float = param(1.0, doc="probability that a frame has an attitude solution", ge=0, le=1)
    seed: int = param(0, doc="seed of the star tracker noise and availability", ge=0)

    def _check(self) -> None:
        if self.latency_s > 10.0 / self.rate_hz * (1 + 1e-9):
            raise DesignError(f"latency_s = {self.latency_s:g}: expected <= 10 frame periods ({10 / self.rate_hz:g} s)")


@dataclass(frozen=True)
class Goal:
    """``[goal]``: the pointing budget a run is judged against (arcsec, after ``settle_s``).

    ``los_*``: the drive's error (reference versus the axes); ``total_*``: the on-sky error (the
    target's true line of sight versus the axes), none by default.
    """

    los_rms_arcsec: float | None = param(1.0, unit="arcsec", doc="drive los error, RMS", gt=0)
    los_max_arcsec: float | None = param(5.0, unit="arcsec", doc="drive los error, maximum", gt=0)
    total_rms_arcsec: float | None = param(None, unit="arcsec", doc="on-sky (total) los error, RMS", gt=0)
    total_max_arcsec: float | None = param(None, unit="arcsec", doc="on-sky (total) los error, maximum", gt=0)


def check_mount_limits(mount) -> None:
    """``[mount]``'s elevation travel limits and horizon mask: ``elevation_min_deg <
    elevation_max_deg``, one horizon elevation per azimuth, azimuths strictly increasing within
    360 deg (raises :class:`DesignError` naming the key)."""
    lo, hi = mount.elevation_min_deg, mount.elevation_max_deg
    if lo is not None and hi is not None and not lo < hi:
        raise DesignError(f"elevation_max_deg = {hi:g}: expected > elevation_min_deg = {lo:g}")
    a = mount.horizon_az_deg
    if len(a) != len(mount.horizon_el_deg):
        raise DesignError(f"horizon_el_deg: expected one elevation per horizon_az_deg entry ({len(a)}), "
                          f"got {len(mount.horizon_el_deg)}")
    if any(b <= x for x, b in zip(a, a[1:], strict=False)) or (a and a[-1] - a[0] >= 360):
        raise DesignError("horizon_az_deg: expected strictly increasing azimuths spanning less than 360 deg")
