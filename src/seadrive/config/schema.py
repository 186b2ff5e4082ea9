"""Design files: TOML read with :mod:`tomllib`, validated into frozen dataclasses.

A design file is the single description of one telescope, its ship, its sea and its
controllers. Every section is a frozen dataclass below; every field carries its unit and a
one-line description in ``metadata`` (the report prints them), and its bounds.

Validation is strict: an unknown key, a missing required key, a wrong type or an
out-of-range value raises :class:`DesignError` with one line that names the file, the key
and what was expected, e.g.::

    designs/x.toml: [mount.azimuth] inertia_el0 = -5.0: expected a number > 0 (kg*m^2)

Units follow the project rule: SI inside; keys that are not SI say so in their name
(``amplitude_deg``, ``period_s``, ``speed_max_deg_s``). The dataclasses keep the values as
written (degrees where the key says ``_deg``); conversion to SI happens in the modules that
consume them, through the properties defined here (e.g. :attr:`Harmonic.amplitude`).

Adding a section: write a frozen dataclass whose fields use :func:`param`, add it as a field
of its parent. Nothing else is needed: the loader walks the type hints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from .controllers import ControllerSection
from .errors import DesignError
from .fields import folder_name_problem, param
from .pointing import Attitude, Goal, Ins, Tracker, check_mount_limits
from .tuning import TuneSection

__all__ = [
    "Design",
]


# --------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Range:
    """An inclusive grid ``start, start+step, ..., stop`` (stop included when on the grid).

    Attributes
    ----------
    start, stop, step
        First value, last value, spacing (the unit of the key that holds the range)."""

    start: float = param(unit="deg", doc="first value")
    stop: float = param(unit="deg", doc="last value (included if on the grid)")
    step: float = param(unit="deg", doc="spacing", gt=0)

    def _check(self) -> None:
        if self.stop < self.start:
            raise DesignError(f"stop = {self.stop:g} must be >= start = {self.start:g}")

    def values(self) -> tuple[float, ...]:
        """Grid values, stop included when it falls on the grid (to 1e-9 of a step)."""
        n = int(math.floor((self.stop - self.start) / self.step + 1e-9)) + 1
        return tuple(self.start + i * self.step for i in range(n))


@dataclass(frozen=True)
class Harmonic:
    """One rotational ship motion: ``amplitude*sin(2*pi*t/period + phase)``."""

    amplitude_deg: float = param(unit="deg", doc="amplitude", ge=0, le=90)
    period_s: float = param(unit="s", doc="period (ships: seconds to minutes)", ge=0.5, le=3600)
    phase_deg: float = param(0.0, unit="deg", doc="initial phase")

    @property
    def amplitude(self) -> float:
        """Amplitude in rad."""
        return math.radians(self.amplitude_deg)

    @property
    def phase(self) -> float:
        """Initial phase in rad."""
        return math.radians(self.phase_deg)


@dataclass(frozen=True)
class Translation:
    """One translational ship motion: ``amplitude*sin(2*pi*t/period + phase)``."""

    amplitude_m: float = param(unit="m", doc="amplitude", ge=0, le=100)
    period_s: float = param(unit="s", doc="period (ships: seconds to minutes)", ge=0.5, le=3600)
    phase_deg: float = param(0.0, unit="deg", doc="initial phase")

    @property
    def amplitude(self) -> float:
        """Amplitude in m."""
        return self.amplitude_m

    @property
    def phase(self) -> float:
        """Initial phase in rad."""
        return math.radians(self.phase_deg)


def _still() -> Harmonic:
    return Harmonic(amplitude_deg=0.0, period_s=1.0)


def _still_t() -> Translation:
    return Translation(amplitude_m=0.0, period_s=1.0)


@dataclass(frozen=True)
class Ship:
    """Harmonic ship motions (the paper's Table I) and the ship's voyage.

    Rotations follow SNAME/Fossen: roll about x (forward), pitch about y (starboard), yaw
    about z (down), attitude Z-Y-X. Heave is along z (down), surge along x, sway along y.
    A motion left out of the file is absent (zero amplitude).
    """

    roll: Harmonic = param(factory=_still, doc="roll about x (forward)")
    pitch: Harmonic = param(factory=_still, doc="pitch about y (starboard)")
    yaw: Harmonic = param(factory=_still, doc="yaw about z (down), about the mean heading")
    heave: Translation = param(factory=_still_t, doc="heave along z (down)")
    surge: Translation = param(factory=_still_t, doc="surge along x (forward)")
    sway: Translation = param(factory=_still_t, doc="sway along y (starboard)")
    heading_deg: float = param(0.0, unit="deg", doc="mean heading, from north towards east")
    latitude_deg: float = param(0.0, unit="deg", doc="ship latitude (targets on the sky)", ge=-90, le=90)
    longitude_deg: float = param(0.0, unit="deg", doc="ship longitude, east positive", ge=-180, le=360)
    altitude_m: float = param(0.0, unit="m", doc="height of the mount above the WGS-84 ellipsoid", ge=-1e4, le=1e5)
    speed_m_s: float = param(0.0, unit="m/s", doc="ship speed over ground", ge=0, le=100)
    course_deg: float = param(0.0, unit="deg", doc="course over ground, from north towards east")


@dataclass(frozen=True)
class Tube:
    """Geometry of the elevation tube, to derive the azimuth inertia at EL 90.

    The tube rotates with elevation about its centre; at EL 0 its length lies horizontal,
    at EL 90 it stands along the azimuth axis. ``shape``: ``solid`` (solid cylinder, the
    paper's formula), ``thin`` (thin-walled tube), ``thick`` (thick-walled, needs
    ``inner_radius_m``). ``rest_inertia`` is the part of the azimuth inertia that does not
    change with elevation (fork, azimuth table, motor rotor).
    """

    shape: Literal["solid", "thin", "thick"] = param(doc="tube model")
    radius_m: float = param(unit="m", doc="outer radius", gt=0, le=1e3)
    length_m: float = param(unit="m", doc="length", gt=0, le=1e3)
    inner_radius_m: float = param(0.0, unit="m", doc="inner radius (thick tube)", ge=0)
    rest_inertia: float = param(0.0, unit="kg*m^2", doc="elevation-independent azimuth inertia", ge=0, le=1e8)

    def _check(self) -> None:
        if self.shape == "thick" and not 0 < self.inner_radius_m < self.radius_m:
            raise DesignError(
                f"inner_radius_m = {self.inner_radius_m:g}: expected 0 < inner_radius_m < radius_m "
                f"= {self.radius_m:g} for a thick tube"
            )


@dataclass(frozen=True)
class AzimuthMount:
    """Azimuth axis inertia, constant or varying with elevation."""

    inertia_el0: float = param(unit="kg*m^2", doc="azimuth inertia with the tube horizontal (EL 0)", ge=1e-4, le=1e8)
    inertia_el90: float | None = param(
        None, unit="kg*m^2", doc="azimuth inertia with the tube vertical (EL 90); or give [tube]", ge=1e-4, le=1e8
    )
    tube: Tube | None = param(None, doc="tube geometry from which inertia_el90 is derived")

    def _check(self) -> None:
        if self.inertia_el90 is None and self.tube is None:
            raise DesignError("give inertia_el90 (kg*m^2) or a [tube] table to derive it from")
        if self.inertia_el90 is not None and self.tube is not None:
            raise DesignError("give either inertia_el90 or [tube], not both")
        if self.tube is not None and self.tube.rest_inertia >= self.inertia_el0:
            raise DesignError(
                f"tube.rest_inertia = {self.tube.rest_inertia:g} must be < inertia_el0 = {self.inertia_el0:g}"
            )

    @property
    def j90(self) -> float:
        """Azimuth inertia at EL 90 (kg m^2), given or derived from the tube geometry."""
        if self.inertia_el90 is not None:
            return self.inertia_el90
        from ..geometry import inertia_el90_from_tube

        t = self.tube
        if t is None:
            raise DesignError("[mount.azimuth]: give inertia_el90 (kg*m^2) or a [tube] table to derive it from")
        return inertia_el90_from_tube(
            self.inertia_el0, t.shape, t.radius_m, t.length_m, t.inner_radius_m, t.rest_inertia
        )


@dataclass(frozen=True)
class ElevationMount:
    """Elevation axis inertia."""

    inertia: float = param(unit="kg*m^2", doc="elevation axis inertia", ge=1e-4, le=1e8)


@dataclass(frozen=True)
class Mount:
    """The alt-azimuth mount on the deck.

    ``position_m`` is the mount's offset from the ship's centre of rotation in the body frame
    (x forward, y starboard, z down). ``tilt_deg`` tilts the azimuth axis from the deck
    normal towards the deck direction ``tilt_azimuth_deg`` (from the bow towards starboard);
    ``azimuth_offset_deg`` is the azimuth encoder's zero misalignment from the bow.
    """

    azimuth: AzimuthMount = param(doc="azimuth axis")
    elevation: ElevationMount = param(doc="elevation axis")
    position_m: tuple[float, float, float] = param((0.0, 0.0, 0.0), unit="m", doc="offset from the centre of rotation, body frame")
    tilt_deg: float = param(0.0, unit="deg", doc="azimuth axis tilt from the deck normal", ge=0, lt=90)
    tilt_azimuth_deg: float = param(0.0, unit="deg", doc="deck direction towards which the azimuth axis tilts")
    azimuth_offset_deg: float = param(0.0, unit="deg", doc="azimuth zero misalignment from the bow")
    elevation_min_deg: float | None = param(None, unit="deg", doc="lower travel limit of the elevation axis", ge=-90, le=90)
    elevation_max_deg: float | None = param(None, unit="deg", doc="upper travel limit of the elevation axis", ge=-90, le=90)
    horizon_az_deg: tuple[float, ...] = param((), unit="deg", doc="horizon mask: deck azimuths from the bow (increasing)")
    horizon_el_deg: tuple[float, ...] = param((), unit="deg", doc="horizon mask: lowest visible deck elevation at each azimuth", ge=-90, le=90)

    def _check(self) -> None:
        check_mount_limits(self)


@dataclass(frozen=True)
class AxisLoads:
    """Loads on one axis that do not come from ship rotation (the paper's section II).

    Dry friction has a running (Coulomb) level and a static (breakaway) level, optionally
    scaled by an angle-dependent factor tabulated at ``nonuniformity_deg`` (periodic linear
    interpolation). Wind torque is a random process with a von Karman-like spectrum whose
    peak bound is ``wind_amplitude_nm`` (sigma = amplitude / 3), or the constant bounding
    torque when ``wind_model = "constant"``.
    """

    dry_friction_nm: float = param(0.0, unit="N*m", doc="running (Coulomb) dry friction", ge=0, le=1e7)
    static_friction_nm: float | None = param(None, unit="N*m", doc="breakaway friction (default: = dry)", ge=0, le=1e7)
    viscous_nm_s_rad: float = param(0.0, unit="N*m*s/rad", doc="viscous friction coefficient", ge=0, le=1e9)
    stribeck_speed_deg_s: float = param(0.05, unit="deg/s", doc="Stribeck velocity", ge=1e-6, le=1e4)
    nonuniformity_deg: tuple[float, ...] = param((), unit="deg", doc="axis angles of the friction factor table")
    nonuniformity_factor: tuple[float, ...] = param((), doc="dry-friction factor at those angles", gt=0)
    wind_amplitude_nm: float = param(0.0, unit="N*m", doc="wind torque amplitude (bound)", ge=0, le=1e7)
    wind_model: Literal["spectrum", "constant"] = param("spectrum", doc="random spectrum or bounding constant")
    wind_corner_hz: float = param(0.1, unit="Hz", doc="gust corner U/(L sqrt(70.8)) of the wind torque spectrum", ge=1e-6, le=1e3)
    wind_admittance_hz: float | None = param(
        None, unit="Hz", doc="aerodynamic admittance corner U/(2 sqrt(A)); none: point-like body", ge=1e-6, le=1e4
    )
    wind_seed: int = param(0, doc="seed of the wind phases", ge=0)
    imbalance_nm: float = param(0.0, unit="N*m", doc="imbalance torque amplitude F_g*l_AB", ge=0, le=1e7)

    def _check(self) -> None:
        if len(self.nonuniformity_deg) != len(self.nonuniformity_factor):
            raise DesignError(
                f"nonuniformity_deg has {len(self.nonuniformity_deg)} values but nonuniformity_factor has "
                f"{len(self.nonuniformity_factor)}: expected the same number"
            )
        a = self.nonuniformity_deg
        if any(b <= c for c, b in zip(a, a[1:], strict=False)):
            raise DesignError("nonuniformity_deg: expected strictly increasing angles")
        if a and a[-1] - a[0] >= 360:
            raise DesignError("nonuniformity_deg: expected angles spanning less than 360 deg")
        if self.static_friction_nm is not None and self.static_friction_nm < self.dry_friction_nm:
            raise DesignError(
                f"static_friction_nm = {self.static_friction_nm:g}: expected >= dry_friction_nm = "
                f"{self.dry_friction_nm:g}"
            )

    @property
    def static_nm(self) -> float:
        """Breakaway friction (N m)."""
        return self.dry_friction_nm if self.static_friction_nm is None else self.static_friction_nm


@dataclass(frozen=True)
class Loads:
    """Per-axis loads."""

    azimuth: AxisLoads = param(factory=AxisLoads, doc="azimuth axis loads")
    elevation: AxisLoads = param(factory=AxisLoads, doc="elevation axis loads")


@dataclass(frozen=True)
class Drive:
    """One axis drive: direct-drive PM motor, current loop, mechanics, sensors.

    Only ``torque_max_nm`` and ``speed_max_deg_s`` are needed by the reference-demand study;
    the remaining keys describe the motor, the current loop, the two-mass mechanics and the
    sensors used by the plant models and the controllers.
    """

    torque_max_nm: float = param(unit="N*m", doc="peak motor torque", ge=1e-6, le=1e7)
    speed_max_deg_s: float = param(unit="deg/s", doc="maximum axis speed", ge=1e-6, le=1e5)
    torque_constant_nm_a: float = param(1.0, unit="N*m/A", doc="motor torque constant", ge=1e-6, le=1e5)
    back_emf_v_s_rad: float | None = param(None, unit="V*s/rad", doc="back-EMF constant (default: = torque constant)", ge=1e-6, le=1e5)
    resistance_ohm: float = param(1.0, unit="ohm", doc="winding resistance (phase-equivalent)", ge=1e-6, le=1e5)
    inductance_h: float = param(0.01, unit="H", doc="winding inductance", ge=1e-9, le=1e3)
    current_max_a: float | None = param(None, unit="A", doc="current limit (default: torque_max / Kt)", gt=0, le=1e6)
    voltage_max_v: float = param(600.0, unit="V", doc="DC-link voltage limit", ge=1e-3, le=1e6)
    current_loop_bandwidth_hz: float = param(500.0, unit="Hz", doc="closed current-loop bandwidth", ge=1e-3, le=1e6)
    mechanics: Literal["rigid", "two_mass"] = param("rigid", doc="rigid axis or two-mass with a resonance")
    motor_inertia_fraction: float = param(0.2, doc="share of the axis inertia on the motor side (two-mass)", gt=0, lt=1)
    stiffness_nm_rad: float = param(1.0e8, unit="N*m/rad", doc="torsional stiffness motor-load (two-mass)", ge=1e-3, le=1e12)
    damping_nm_s_rad: float = param(0.0, unit="N*m*s/rad", doc="torsional damping motor-load (two-mass)", ge=0, le=1e9)
    sample_rate_hz: float = param(2000.0, unit="Hz", doc="drive controller sample rate", gt=0, le=1e6)
    encoder_bits: int = param(26, doc="encoder resolution per turn", ge=8, le=40)
    gyro_noise_deg_s_rthz: float = param(0.0, unit="deg/s/sqrt(Hz)", doc="gyro angular-rate noise density", ge=0, le=1e3)
    gyro_bias_deg_h: float = param(0.0, unit="deg/h", doc="gyro bias", ge=-1e6, le=1e6)
    delay_s: float = param(0.0, unit="s", doc="measurement delay", ge=0, le=1)
    # friction-model numerics (the friction levels themselves are [loads.<axis>])
    stick_speed_deg_s: float = param(1.0e-2, unit="deg/s", doc="Karnopp stick band: below it the axis may stick", ge=1e-9, le=1e3)
    stick_time_s: float = param(2.0e-3, unit="s", doc="time constant with which a stuck axis is braked to rest", ge=1e-9, le=1e3)
    lugre_stiffness_nm_rad: float = param(2.0e6, unit="N*m/rad", doc="LuGre bristle stiffness sigma0", ge=1e-3, le=1e12)
    lugre_damping_nm_s_rad: float = param(0.0, unit="N*m*s/rad", doc="LuGre bristle damping sigma1", ge=0, le=1e9)

    def _check(self) -> None:
        kt = self.torque_constant_nm_a
        if self.current_max_a is not None and kt * self.current_max_a < self.torque_max_nm * (1 - 1e-9):
            raise DesignError(
                f"torque_max_nm = {self.torque_max_nm:g} exceeds torque_constant_nm_a*current_max_a = "
                f"{kt * self.current_max_a:g}: expected torque_max_nm <= Kt*Imax"
            )

    @property
    def speed_max(self) -> float:
        """Maximum axis speed (rad/s)."""
        return math.radians(self.speed_max_deg_s)

    @property
    def current_max(self) -> float:
        """Current limit (A)."""
        return self.torque_max_nm / self.torque_constant_nm_a if self.current_max_a is None else self.current_max_a

    @property
    def back_emf(self) -> float:
        """Back-EMF constant (V s/rad)."""
        return self.torque_constant_nm_a if self.back_emf_v_s_rad is None else self.back_emf_v_s_rad


@dataclass(frozen=True)
class Drives:
    """The two axis drives."""

    azimuth: Drive = param(doc="azimuth drive")
    elevation: Drive = param(doc="elevation drive")


@dataclass(frozen=True)
class Study:
    """The paper's study: a grid of target positions, each simulated for ``duration_s``.

    ``azimuth_of`` says what the grid's azimuth means. ``line_of_sight`` (default): the
    deck azimuth of the line of sight, from the bow towards starboard (the project's
    convention). ``elevation_axis``: the paper's coordinate, the direction of the
    elevation axis from the bow (its formula M_el = J_el(cos a*roll'' + sin a*pitch'') and
    its text "at azimuth 0 rolling has maximum contribution" only hold for that reading);
    the line of sight then points at deck azimuth ``az - 90 deg``.

    ``axes``: ``fixed`` is the paper's simplification (axes held at the grid angles while the
    ship moves); ``reference`` moves the axes along the deck-frame reference.
    ``rates``: ``euler`` uses the Euler-angle second derivatives as the paper does;
    ``body`` uses the exact body-frame angular acceleration.
    """

    az_deg: Range = param(doc="azimuth grid")
    el_deg: Range = param(doc="elevation grid")
    duration_s: float = param(60.0, unit="s", doc="simulated time per grid point", gt=0)
    dt_s: float = param(0.001, unit="s", doc="time step", gt=0)
    azimuth_of: Literal["line_of_sight", "elevation_axis"] = param("line_of_sight", doc="meaning of the grid azimuth")
    axes: Literal["fixed", "reference"] = param("fixed", doc="axes held at the grid angles or following the reference")
    rates: Literal["euler", "body"] = param("euler", doc="ship angular acceleration: Euler-angle or body-frame")

    def _check(self) -> None:
        if self.dt_s > self.duration_s:
            raise DesignError(f"dt_s = {self.dt_s:g}: expected <= duration_s = {self.duration_s:g}")
        if self.duration_s / self.dt_s > 5e7:
            raise DesignError(f"duration_s/dt_s = {self.duration_s / self.dt_s:.3g} samples: expected <= 5e7")
        if self.el_deg.start < -90:
            raise DesignError(f"el_deg.start = {self.el_deg.start:g}: expected an elevation >= -90 deg")
        if self.el_deg.stop > 90:
            raise DesignError(f"el_deg.stop = {self.el_deg.stop:g}: expected an elevation <= 90 deg")

    def los_az_deg(self) -> tuple[float, ...]:
        """Deck azimuths of the line of sight for the grid (deg)."""
        off = -90.0 if self.azimuth_of == "elevation_axis" else 0.0
        return tuple(a + off for a in self.az_deg.values())


@dataclass(frozen=True)
class Resonance:
    """Parametric response of one ship motion to the waves: a damped second-order resonance.

    ``H(w, mu) = gain * c(mu) * e(w) / (1 - (w_e/w_n)^2 + 2 i zeta w_e/w_n)`` with
    ``w_n = 2 pi / period_s`` and the encounter frequency ``w_e``; ``e(w)`` is the wave slope
    ``w^2/g`` per metre of wave amplitude for rotations and 1 for translations, ``c(mu)`` the
    heading factor (see :mod:`seadrive.world.sea`). ``gain`` is the static (long-wave) gain.
    """

    period_s: float = param(unit="s", doc="natural period of the motion (encounter frequency)", ge=0.5, le=3600)
    damping: float = param(doc="damping ratio zeta of the resonance", gt=0, le=10)
    gain: float = param(1.0, doc="static gain: rad per rad of wave slope (rotations), m per m (translations)", ge=0, le=100)


def _res(period_s: float, damping: float, gain: float = 1.0) -> Any:
    return lambda: Resonance(period_s=period_s, damping=damping, gain=gain)


@dataclass(frozen=True)
class Responses:
    """Parametric RAOs of the six motions (defaults: the paper's Table I periods as natural periods)."""

    roll: Resonance = param(factory=_res(12.0, 0.10), doc="roll: excited by beam seas")
    pitch: Resonance = param(factory=_res(7.0, 0.30), doc="pitch: excited by head and following seas")
    yaw: Resonance = param(factory=_res(15.0, 0.50, 0.5), doc="yaw: excited by bow and quartering seas")
    heave: Resonance = param(factory=_res(9.0, 0.30), doc="heave: all headings")
    surge: Resonance = param(factory=_res(10.0, 0.70), doc="surge: head and following seas")
    sway: Resonance = param(factory=_res(13.0, 0.70), doc="sway: beam seas")


@dataclass(frozen=True)
class Sea:
    """The sea the ship sails in: harmonic (the ``[ship]`` motions, Table I) or a wave spectrum.

    ``kind = "harmonic"`` (default) takes the motion from ``[ship]``. A spectrum
    (``jonswap``, ``pierson_moskowitz``: fully developed, Hs only; ``bretschneider``: the
    ITTC two-parameter form) is given by ``sea_state`` (3-8, a preset of Hs and Tp) or by
    ``hs_m`` with ``tp_s`` or ``tz_s``. The ship's six motions follow through RAOs: the CSV
    table ``rao_csv`` (path relative to the design file) for the motions it lists, the
    parametric ``[sea.response.<motion>]`` for the others. The ship's speed is
    ``[ship] speed_m_s``. See :mod:`seadrive.world.sea`.
    """

    kind: Literal["harmonic", "jonswap", "pierson_moskowitz", "bretschneider"] = param(
        "harmonic", doc="harmonic [ship] motions or a wave spectrum"
    )
    sea_state: int | None = param(None, doc="WMO sea-state code preset (Hs, Tp)", ge=3, le=8)
    hs_m: float | None = param(None, unit="m", doc="significant wave height", gt=0, le=30)
    tp_s: float | None = param(None, unit="s", doc="peak period", ge=1, le=40)
    tz_s: float | None = param(None, unit="s", doc="mean zero-crossing period (instead of tp_s)", ge=1, le=30)
    gamma: float | None = param(None, doc="JONSWAP peak enhancement (default: DNV-RP-C205 rule)", ge=1, le=10)
    sigma_a: float = param(0.07, doc="JONSWAP spectral width below the peak", gt=0, le=1)
    sigma_b: float = param(0.09, doc="JONSWAP spectral width above the peak", gt=0, le=1)
    wave_heading_deg: float = param(
        180.0, unit="deg", doc="direction the waves travel, from the bow towards starboard: 180 head, 0 following"
    )
    seed: int = param(0, doc="seed of the random phases and frequencies", ge=0)
    components: int = param(200, doc="number of wave components (memory of a sample ~ 16384 x this x 16 B)", ge=4, le=2000)
    band: tuple[float, float] = param((0.5, 5.0), doc="synthesised band, multiples of the peak frequency", gt=0)
    length_m: float = param(0.0, unit="m", doc="waterplane length for wave averaging of the parametric RAOs (0: none)", ge=0, le=1e3)
    beam_m: float = param(0.0, unit="m", doc="waterplane beam for wave averaging of the parametric RAOs (0: none)", ge=0, le=1e3)
    rao_csv: str = param("", doc="RAO table (CSV) relative to the design file; empty: parametric RAOs")
    response: Responses = param(factory=Responses, doc="parametric RAOs of the six motions")

    def _check(self) -> None:
        given = [k for k in ("sea_state", "hs_m", "tp_s", "tz_s", "gamma") if getattr(self, k) is not None]
        if self.kind == "harmonic":
            if given or self.rao_csv:
                what = given[0] if given else "rao_csv"
                raise DesignError(f"{what}: applies to a wave spectrum; kind = 'harmonic' takes the motion from [ship]")
            return
        if self.sea_state is not None and (self.hs_m is not None or self.tp_s is not None or self.tz_s is not None):
            raise DesignError("give sea_state or hs_m (with tp_s or tz_s), not both")
        if self.sea_state is None and self.hs_m is None:
            raise DesignError(f"kind = {self.kind!r}: expected sea_state (3-8) or hs_m (m)")
        if self.tp_s is not None and self.tz_s is not None:
            raise DesignError("give tp_s or tz_s, not both")
        if self.kind == "pierson_moskowitz" and (self.tp_s is not None or self.tz_s is not None):
            raise DesignError(
                "kind = 'pierson_moskowitz' is the one-parameter fully developed sea (Tp from Hs); "
                "use kind = 'bretschneider' to give a period"
            )
        if self.sea_state is None and self.kind != "pierson_moskowitz" and self.tp_s is None and self.tz_s is None:
            raise DesignError(f"kind = {self.kind!r}: expected tp_s or tz_s (s) with hs_m")
        if self.gamma is not None and self.kind != "jonswap":
            raise DesignError(f"gamma: only for kind = 'jonswap', not {self.kind!r}")
        if not self.band[0] < self.band[1]:
            raise DesignError(f"band = {list(self.band)}: expected [low, high] with low < high")


@dataclass(frozen=True)
class Sweep:
    """A Monte Carlo campaign: what varies from case to case (``seadrive sweep``).

    The cases are the product controllers x sea states x headings x targets, repeated for
    seeds ``[sea] seed + 0, 1, ...`` (seed-major: all combinations of one seed before the
    next seed, so a partial run stays balanced). An empty list keeps the design's own value.
    ``targets_deg`` are ``[az, el]`` pairs in the ``[study]`` grid's coordinate.
    ``job``: ``disturbances`` runs the paper's fixed-axes torque study for the case's
    target and sea realisation (max and mean ``|M|`` per axis); ``closed_loop`` simulates
    the drives with the case's controller (``seadrive.sim.simulator.Simulator``) for
    ``duration_s``: RMS/max pointing errors (arcsec), peak torques (N m). A closed-loop
    case's seed seeds both the sea and the sensors; its default target is ``[simulation]``'s.
    """

    job: Literal["disturbances", "closed_loop"] = param("disturbances", doc="what one case computes")
    seeds: int = param(4, doc="seeds per combination (when --cases is not given)", ge=1)
    sea_states: tuple[int, ...] = param((), doc="sea-state presets to sweep (empty: the design's [sea])", ge=3, le=8)
    headings_deg: tuple[float, ...] = param((), unit="deg", doc="wave headings to sweep (empty: the design's)")
    targets_deg: tuple[tuple[float, float], ...] = param((), unit="deg", doc="[az, el] targets (empty: the study's first point)")
    controllers: tuple[str, ...] = param((), doc="controllers to sweep (empty: the design's default)")
    duration_s: float = param(60.0, unit="s", doc="simulated time per case", gt=0)
    dt_s: float = param(0.01, unit="s", doc="time step of the disturbances job", gt=0)
    workers: int = param(0, doc="local worker processes (0: one per core)", ge=0)

    def _check(self) -> None:
        if self.dt_s > self.duration_s:
            raise DesignError(f"dt_s = {self.dt_s:g}: expected <= duration_s = {self.duration_s:g}")
        if self.duration_s / self.dt_s > 5e7:
            raise DesignError(f"duration_s/dt_s = {self.duration_s / self.dt_s:.3g} samples: expected <= 5e7")
        for name in ("sea_states", "headings_deg", "targets_deg", "controllers"):
            v = getattr(self, name)
            if len(set(v)) != len(v):
                raise DesignError(f"{name}: expected distinct values, got {list(v)}")
        for _az, el in self.targets_deg:
            if not -90.0 <= el <= 90.0:
                raise DesignError(f"targets_deg: elevation {el:g}: expected within [-90, 90] deg")


@dataclass(frozen=True)
class Simulation:
    """``[simulation]``: the sampled-data closed-loop run (``seadrive simulate``).

    The plant is integrated with ``substeps`` fixed-step RK4 steps per controller period
    (``h = 1 / (sample_rate_hz * substeps)``; the default 2 sub-steps at 2 kHz is h = 250 us:
    on ``tushev2015`` with the cascade the los RMS changes by 3e-6 (relative) from 1 to 8
    sub-steps; ``tests/test_simulate.py`` checks that halving h changes it by < 1 %).
    Statistics are taken over ``t >= settle_s``. The single-run target is a fixed point given like a point of the
    ``[study]`` grid (``target_az_deg`` in the grid's azimuth coordinate, see
    :class:`Study`); ``seed`` seeds every sensor noise (gyro, INS) of the run.
    """

    duration_s: float = param(60.0, unit="s", doc="simulated time", gt=0)
    settle_s: float = param(10.0, unit="s", doc="settling window excluded from the statistics", ge=0)
    substeps: int = param(2, doc="RK4 integration steps per controller period", ge=1, le=200)
    seed: int = param(0, doc="seed of the sensor noises (gyro, attitude)", ge=0)
    target_az_deg: float = param(40.0, unit="deg", doc="single-run target azimuth (study-grid coordinate)")
    target_el_deg: float = param(60.0, unit="deg", doc="single-run target elevation above the deck", ge=-90, le=90)
    variable_inertia: bool = param(True, doc="plant with J_az following the actual elevation")
    backend: Literal["auto", "c", "vm"] = param("auto", doc="closed-loop rollout: compiled C, CasADi VM, or C falling back to the VM")
    workers: int = param(0, doc="processes of a --grid run (0: one per core)", ge=0)

    def _check(self) -> None:
        if self.settle_s >= self.duration_s:
            raise DesignError(f"settle_s = {self.settle_s:g}: expected < duration_s = {self.duration_s:g} s")


@dataclass(frozen=True)
class Target:
    """``[target]``: the design's single target, an earth-frame line of sight (:mod:`seadrive.world.targets`).

    ``kind = "fixed"``: ``az_deg`` (from north towards east) and ``el_deg`` (above the
    horizon) in the local horizon frame, optionally at a finite ``range_m``.
    ``kind = "star"``: ICRS ``ra_deg``/``dec_deg`` (J2000) observed from ``utc`` on.
    ``kind = "satellite"``: the set ``satellite`` (name or catalogue number; default the
    first) of the TLE file ``tle_file`` (relative to the design file), from ``utc`` on; with
    ``find_pass = true`` the run starts at the rise of the first pass above
    ``min_elevation_deg`` after ``utc`` and lasts until it sets (unless ``duration_s`` is
    given). ``t = 0`` of the run is the (found) start time; the run lasts ``duration_s`` at
    ``dt_s``. The ship's position and voyage come from ``[ship]``.
    """

    kind: Literal["fixed", "star", "satellite"] = param(doc="what is tracked")
    name: str = param("", doc="label (default: from the TLE file or the coordinates)")
    az_deg: float | None = param(None, unit="deg", doc="fixed: azimuth from north towards east")
    el_deg: float | None = param(None, unit="deg", doc="fixed: elevation above the horizon", ge=-90, le=90)
    range_m: float | None = param(None, unit="m", doc="fixed: distance (default: infinity)", ge=1, le=1e13)
    ra_deg: float | None = param(None, unit="deg", doc="star: ICRS right ascension", ge=0, lt=360)
    dec_deg: float | None = param(None, unit="deg", doc="star: ICRS declination", ge=-90, le=90)
    utc: str | None = param(None, doc="star/satellite: UTC of t = 0 (ISO 8601, e.g. 2019-12-09T16:30:00Z)")
    dut1_s: float = param(0.0, unit="s", doc="UT1 - UTC", ge=-1, le=1)
    tle_file: str | None = param(None, doc="satellite: TLE file, relative to the design file")
    satellite: str | None = param(None, doc="satellite: name or catalogue number in the TLE file")
    find_pass: bool = param(False, doc="satellite: start at the rise of the first pass after utc")
    min_elevation_deg: float = param(10.0, unit="deg", doc="satellite: elevation that defines a pass", ge=0, lt=90)
    duration_s: float | None = param(None, unit="s", doc="length of the run (default: fixed 60, star 600, pass length)", gt=0)
    dt_s: float = param(0.01, unit="s", doc="time step of the run", gt=0)

    def _check(self) -> None:
        need = {"fixed": ("az_deg", "el_deg"), "star": ("ra_deg", "dec_deg", "utc"), "satellite": ("tle_file", "utc")}
        own = {
            "fixed": ("az_deg", "el_deg", "range_m"),
            "star": ("ra_deg", "dec_deg"),
            "satellite": ("tle_file", "satellite"),
        }
        for key in need[self.kind]:
            if getattr(self, key) is None:
                raise DesignError(f"kind = {self.kind!r}: missing required key {key}")
        for kind, keys in own.items():
            if kind == self.kind:
                continue
            for key in keys:
                if getattr(self, key) is not None and key not in own[self.kind]:
                    raise DesignError(f"{key}: not used by kind = {self.kind!r} (it belongs to kind = {kind!r})")
        if self.kind == "fixed" and self.utc is not None:
            raise DesignError("utc: not used by kind = 'fixed' (a fixed direction has no epoch)")
        if self.kind != "satellite" and self.find_pass:
            raise DesignError(f"find_pass: only for kind = 'satellite', not {self.kind!r}")
        if self.utc is not None:
            from .fields import parse_utc

            parse_utc(self.utc)
        if self.duration_s is not None and self.dt_s > self.duration_s:
            raise DesignError(f"dt_s = {self.dt_s:g}: expected <= duration_s = {self.duration_s:g}")










@dataclass(frozen=True)
class Meta:
    """Free text about the design."""

    name: str = param("", doc="short name (default: the file name); one folder name: no '/', '\\', NUL, '.' or '..'")
    description: str = param("", doc="what this design is for")
    base: str = param("", doc="design file this one extends (path relative to this file); its tables are merged under this file's")

    def _check(self) -> None:
        if self.name and (why := folder_name_problem(self.name)) is not None:
            raise DesignError(f"name = {self.name!r}: {why}; expected one folder name (no '/', '\\', NUL, '.', '..')")


@dataclass(frozen=True)
class Design:
    """A whole design file (each section's keys are documented in its schema: ``param(doc=...)``).

    Attributes
    ----------
    source
        The file the design was read from (``"<string>"`` for a table parsed directly).
    """

    mount: Mount = param(doc="the mount")
    ship: Ship = param(factory=Ship, doc="ship motions and voyage")
    loads: Loads = param(factory=Loads, doc="friction, wind, imbalance")
    drive: Drives | None = param(None, doc="axis drives")
    study: Study | None = param(None, doc="the paper's study grid")
    controller: ControllerSection | None = param(None, doc="drive controllers")
    target: Target | None = param(None, doc="the single target: fixed, star or satellite")
    sea: Sea | None = param(None, doc="irregular sea: wave spectrum, heading, RAOs")
    sweep: Sweep | None = param(None, doc="Monte Carlo campaign: what varies per case")
    tune: TuneSection | None = param(None, doc="tuning by optimisation over the plant family and an uncertainty set")
    simulation: Simulation = param(factory=Simulation, doc="closed-loop simulation run")
    ins: Ins = param(factory=Ins, doc="attitude sensor (INS) error model")
    tracker: Tracker | None = param(None, doc="tracking camera and the outer loop it closes")
    attitude: Attitude | None = param(None, doc="star-tracker-aided attitude")
    goal: Goal = param(factory=Goal, doc="pointing budget (drive and on-sky)")
    design: Meta = param(factory=Meta, doc="name and description")
    source: str = field(default="<string>", compare=False)

    @property
    def name(self) -> str:
        """The design's name: ``[design] name`` or the file's stem."""
        if self.design.name:
            return self.design.name
        return Path(self.source).stem if self.source not in ("", "<string>") else "design"

    def _check(self) -> None:
        tr = self.tracker
        if tr is not None:
            ins = self.ins
            sec = 1.0 / max(math.cos(math.radians(self.ship.latitude_deg)), 1e-3)
            rms2 = (ins.roll_bias_arcsec**2 + ins.roll_noise_arcsec**2 + ins.pitch_bias_arcsec**2
                    + ins.pitch_noise_arcsec**2 + sec**2 * (ins.heading_bias_arcsec**2 + ins.heading_noise_arcsec**2))
            bound = 3.0 * math.sqrt(rms2)
            if tr.fov_arcsec < bound:
                raise DesignError(
                    f"[tracker] fov_arcsec = {tr.fov_arcsec:g}: expected a field at least the open-loop (INS) pointing "
                    f"error, 3 x the RSS of the [ins] errors = {bound:.4g} arcsec"
                )

    def require(self, section: str) -> Any:
        """Return a top-level optional section, or raise a clear error if it is absent."""
        value = getattr(self, section)
        if value is None:
            raise DesignError(f"{self.source}: [{section}]: missing section, needed by this command")
        return value
