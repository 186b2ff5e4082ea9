"""Targets: earth-frame lines of sight as time series, with analytic time derivatives.

A target turns a time vector ``t`` (s after the target's epoch) and the design's ``[ship]``
voyage into a :class:`TargetTrack`: the line of sight in the **local NED frame of the ship's
mean position** (x north, y east, z down; the point moves along the ship's course at its
speed, and the frame turns with it), together with its first and second time derivatives
*as seen in that frame*. Those derivatives are analytic: Earth rotation and the ship's
transport rate through the frame's angular velocity, the satellite's SGP4 velocity and its
two-body + J2 gravitational acceleration. No finite differences.

Kinds
-----
- :class:`FixedTarget`: a fixed azimuth/elevation in the local horizon frame (the paper's
  study grid; optionally at a finite range, to study the lever arm and heave).
- :class:`StarTarget`: ICRS right ascension/declination at a UTC time. ERFA
  (``pyerfa``) gives the apparent CIRS place (precession-nutation, annual aberration, light
  deflection, ``atci13``) at the epoch; the sky then turns with the Earth rotation angle
  ``era00`` (UT1 = UTC + ``dut1_s``). Ignored, each below 0.4 arcsec: diurnal aberration,
  polar motion, the change of the CIRS place within the run. Refraction is not modelled
  (the line of sight is geometric, as the drives care about its motion, not its bending).
- :class:`SatelliteTarget`: a two-line element set propagated with ``sgp4`` (Vallado's
  C++ SGP4, WGS-72 constants) in TEME; TEME -> pseudo-Earth-fixed through the IAU 1982
  GMST (``erfa.gmst82``, as SGP4 expects), polar motion ignored; the site on the WGS-84
  ellipsoid (``erfa.gd2gc``). Range is finite, so the ship's heave/surge/sway and the
  mount's lever arm matter (see :mod:`seadrive.reference.kinematics`).

The ship's mean track is a rhumb line on the WGS-84 ellipsoid from ``[ship] latitude_deg,
longitude_deg`` at ``t = 0`` with ``speed_m_s`` along ``course_deg`` at constant
``altitude_m``: ``lat' = v cos(course)/(M + h)``, ``lon' = v sin(course)/((N + h) cos lat)``
(M, N the meridian and prime-vertical radii), integrated to 1e-12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config.errors import DesignError
from ..config.fields import parse_utc
from ..config.schema import Design, Ship

__all__ = [
    "WGS84_A",
    "WGS84_F",
    "TargetTrack",
    "ShipTrack",
    "ship_track",
    "ned_basis",
    "utc_to_jd",
    "FixedTarget",
    "grid_targets",
    "StarTarget",
    "read_tle",
    "SatelliteTarget",
    "from_design",
    "grid_point_target",
]


WGS84_A = 6378137.0  # m


WGS84_F = 1.0 / 298.257223563


_E2 = WGS84_F * (2.0 - WGS84_F)


#: Earth rotation angle rate (rad/s of UT1), IAU 2000: 2 pi * 1.00273781191135448 per day
ERA_RATE = 2.0 * math.pi * 1.00273781191135448 / 86400.0


# WGS-72 constants used by SGP4 (Vallado et al. 2006), km and km^3/s^2
_MU72 = 398600.8


_RE72 = 6378.135


_J2_72 = 0.001082616


# --------------------------------------------------------------------------------------
# the result: a line of sight in local NED with derivatives
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TargetTrack:
    """A target's line of sight from the ship's mean position, local NED frame.

    Attributes
    ----------
    t
        Time (s after ``epoch_utc``), shape ``(n,)``.
    los, los_rate, los_accel
        ``(3, n)``: the line-of-sight vector and its first two time derivatives as seen in
        the (moving, turning) local NED frame. A unit vector (1, 1/s, 1/s^2) when
        ``finite`` is false; the position of the target relative to the ship's mean
        position (m, m/s, m/s^2) when it is true.
    finite
        Whether the range is finite (then translations and the lever arm change the line
        of sight).
    name
        What the target is.
    epoch_utc
        UTC of ``t = 0`` (ISO 8601) for sky targets, ``None`` for fixed ones.
    """

    t: NDArray[np.float64]
    los: NDArray[np.float64]
    los_rate: NDArray[np.float64]
    los_accel: NDArray[np.float64]
    finite: bool
    name: str = ""
    epoch_utc: str | None = None

    def angles(self) -> tuple[NDArray[np.float64], ...]:
        """Earth azimuth/elevation and their derivatives.

        Returns
        -------
        az, el, az_rate, el_rate, az_accel, el_accel
            rad, rad/s, rad/s^2; azimuth from north towards east, unwrapped, first
            sample in [0, 2 pi).
        """
        from ..geometry import angle_rates, unwrap_azimuth

        az, el, a1, e1, a2, e2, key = angle_rates(self.los, self.los_rate, self.los_accel)
        return unwrap_azimuth(az, key, positive=True), el, a1, e1, a2, e2

    @property
    def range_m(self) -> NDArray[np.float64]:
        """Range (m); ``inf`` for targets at infinity."""
        if not self.finite:
            return np.full(self.t.shape, np.inf)
        return np.sqrt(np.sum(self.los**2, axis=0))


# --------------------------------------------------------------------------------------
# the ship's mean track
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ShipTrack:
    """Geodetic position of the ship's mean track and its time derivatives (rad, rad/s, rad/s^2)."""

    lat: NDArray[np.float64]
    lon: NDArray[np.float64]
    lat_rate: NDArray[np.float64]
    lon_rate: NDArray[np.float64]
    lat_accel: NDArray[np.float64]
    lon_accel: NDArray[np.float64]
    altitude_m: float
    velocity_ned: tuple[float, float, float]

    def transport_rate(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Angular velocity of the local NED frame relative to the Earth, in NED, and its rate.

        ``w_en = (lon' cos lat, -lat', -lon' sin lat)`` (rad/s), shape ``(3, n)``.
        """
        c, s = np.cos(self.lat), np.sin(self.lat)
        w = np.stack([self.lon_rate * c, -self.lat_rate, -self.lon_rate * s])
        dw = np.stack(
            [
                self.lon_accel * c - self.lon_rate * s * self.lat_rate,
                -self.lat_accel,
                -self.lon_accel * s - self.lon_rate * c * self.lat_rate,
            ]
        )
        return w, dw

    def frame_rate(self, earth_rate: float | NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Angular velocity of the local NED frame relative to inertial space (rad/s), and its rate.

        ``earth_rate`` is the rate of the angle that turns the celestial frame into the
        Earth-fixed one (ERA or GMST rate).
        """
        w, dw = self.transport_rate()
        c, s = np.cos(self.lat), np.sin(self.lat)
        we = earth_rate
        w = w + np.stack([we * c, np.zeros_like(c), -we * s])
        dw = dw + np.stack([-we * s * self.lat_rate, np.zeros_like(c), -we * c * self.lat_rate])
        return w, dw


def _radii(lat: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    s, c = np.sin(lat), np.cos(lat)
    w2 = 1.0 - _E2 * s * s
    w = np.sqrt(w2)
    m = WGS84_A * (1 - _E2) / (w2 * w)
    n = WGS84_A / w
    dm = 3 * WGS84_A * (1 - _E2) * _E2 * s * c / (w2 * w2 * w)
    dn = WGS84_A * _E2 * s * c / (w2 * w)
    return m, n, dm, dn


def _track_rates(lat: NDArray[np.float64], v_n: float, v_e: float, h: float) -> tuple[NDArray[np.float64], ...]:
    m, n, dm, dn = _radii(lat)
    c, s = np.cos(lat), np.sin(lat)
    dlat = v_n / (m + h)
    dlon = v_e / ((n + h) * c)
    ddlat = -dlat * dlat * dm / (m + h)
    ddlon = -dlon * dlat * (dn * c - (n + h) * s) / ((n + h) * c)
    return dlat, dlon, ddlat, ddlon


def ship_track(t: ArrayLike, ship: Ship) -> ShipTrack:
    """The ship's mean track: a rhumb line from ``[ship]`` lat/lon at ``t = 0``.

    Parameters
    ----------
    t
        Time (s), shape ``(n,)``; may be negative.
    ship
        The design's ``[ship]`` section (latitude_deg, longitude_deg, altitude_m, speed_m_s,
        course_deg).

    Raises
    ------
    DesignError
        When the track comes within 0.1 deg of a pole (longitude is undefined there).
    """
    t = np.asarray(t, dtype=float)
    lat0, lon0 = math.radians(ship.latitude_deg), math.radians(ship.longitude_deg)
    h = ship.altitude_m
    crs = math.radians(ship.course_deg)
    v_n, v_e = ship.speed_m_s * math.cos(crs), ship.speed_m_s * math.sin(crs)
    if abs(ship.latitude_deg) > 89.9:
        raise DesignError(f"[ship] latitude_deg = {ship.latitude_deg:g}: expected within 89.9 deg of the equator")
    if ship.speed_m_s == 0.0 or t.size == 0:
        lat = np.full(t.shape, lat0)
        lon = np.full(t.shape, lon0)
    else:
        from scipy.integrate import solve_ivp

        def rhs(_tt: float, y: NDArray[np.float64]) -> list[float]:
            d = _track_rates(np.array(y[0]), v_n, v_e, h)
            return [float(d[0]), float(d[1])]

        lat = np.empty(t.shape)
        lon = np.empty(t.shape)
        for side in (t >= 0, t < 0):
            if not side.any():
                continue
            ts = t[side]
            end = float(ts.max() if ts[0] >= 0 else ts.min())
            if end == 0.0:
                lat[side], lon[side] = lat0, lon0
                continue
            sol = solve_ivp(rhs, (0.0, end), [lat0, lon0], method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True)
            y = sol.sol(ts)
            lat[side], lon[side] = y[0], y[1]
        if np.any(np.abs(lat) > math.radians(89.9)):
            raise DesignError(
                "[ship] course_deg/speed_m_s: the ship's track comes within 0.1 deg of a pole during the run"
            )
    dlat, dlon, ddlat, ddlon = _track_rates(lat, v_n, v_e, h)
    return ShipTrack(lat, lon, dlat, dlon, ddlat, ddlon, h, (v_n, v_e, 0.0))


def ned_basis(lat: ArrayLike, lon: ArrayLike) -> NDArray[np.float64]:
    """Rows of the Earth-fixed -> local NED rotation, shape ``(3, 3, n)``: ``ned = B @ ecef``.

    ``B[0] = north = (-sin lat cos lon, -sin lat sin lon, cos lat)``, ``B[1] = east =
    (-sin lon, cos lon, 0)``, ``B[2] = down = -(cos lat cos lon, cos lat sin lon, sin lat)``
    (geodetic latitude).
    """
    la, lo = np.asarray(lat, float), np.asarray(lon, float)
    sl, cl, so, co = np.sin(la), np.cos(la), np.sin(lo), np.cos(lo)
    z = np.zeros_like(sl * so)
    return np.array(
        [
            [-sl * co, -sl * so, cl + z],
            [-so + z, co + z, z],
            [-cl * co, -cl * so, -sl + z],
        ]
    )


def _apply(b: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """``b[:, :, k] @ v[:, k]`` for every sample."""
    return np.einsum("ijn,jn->in", b, v)


def _r3_apply(theta: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Frame rotation ``R3(theta) v`` = ``(c x + s y, -s x + c y, z)``."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2] * np.ones_like(c)])


def utc_to_jd(text: str) -> tuple[float, float]:
    """Two-part UTC Julian date (ERFA quasi-JD) of an ISO 8601 UTC time."""
    import erfa

    y, mo, d, hh, mm, sec = parse_utc(text)
    j1, j2 = erfa.dtf2d("UTC", y, mo, d, hh, mm, sec)
    return float(j1), float(j2)


def _jd_to_iso(j1: float, j2: float) -> str:
    import erfa

    y, mo, d, hmsf = erfa.d2dtf("UTC", 3, j1, j2)
    h, m, s, f = (int(x) for x in hmsf)
    return f"{int(y):04d}-{int(mo):02d}-{int(d):02d}T{h:02d}:{m:02d}:{s:02d}.{f:03d}Z"


# --------------------------------------------------------------------------------------
# fixed az/el
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FixedTarget:
    """A fixed direction in the local horizon frame (and, optionally, a finite range).

    Parameters
    ----------
    az
        Azimuth from north towards east (rad).
    el
        Elevation above the horizon (rad).
    range_m
        Distance (m); ``inf`` (default) for a target at infinity.
    name
        A label for reports.
    """

    az: float
    el: float
    range_m: float = math.inf
    name: str = ""

    def track(self, t: ArrayLike, ship: Ship | None = None) -> TargetTrack:
        """Constant line of sight on ``t`` (s); ``ship`` is not used (the direction is local)."""
        t = np.asarray(t, dtype=float)
        ce = math.cos(self.el)
        u = np.array([ce * math.cos(self.az), ce * math.sin(self.az), -math.sin(self.el)])
        finite = math.isfinite(self.range_m)
        v = u * (self.range_m if finite else 1.0)
        los = np.repeat(v[:, None], t.size, axis=1)
        z = np.zeros_like(los)
        name = self.name or f"fixed az {math.degrees(self.az):g} deg, el {math.degrees(self.el):g} deg"
        return TargetTrack(t, los, z, z.copy(), finite, name, None)


def grid_targets(design: Design) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Earth-frame az/el of the ``[study]`` grid points, as fixed targets.

    The grid azimuth is the deck azimuth of the line of sight *at rest* (from the bow,
    towards starboard); with ``[study] azimuth_of = "elevation_axis"`` (the paper's
    coordinate, used by ``tushev2015``) the line of sight is at ``az - 90 deg``, see
    :meth:`seadrive.config.schema.Study.los_az_deg`. The earth azimuth is then
    ``heading + los_az``; the grid elevation is the elevation above the horizon.

    Returns
    -------
    los_az, az_e, el_e
        ``(n_el, n_az)`` arrays (rad): deck LOS azimuth at rest, earth azimuth, elevation.
    """
    st = design.require("study")
    los = np.deg2rad(np.asarray(st.los_az_deg()))
    el = np.deg2rad(np.asarray(st.el_deg.values()))
    los_g, el_g = np.meshgrid(los, el)
    return los_g, los_g + math.radians(design.ship.heading_deg), el_g


# --------------------------------------------------------------------------------------
# stars
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class StarTarget:
    """A star at ICRS right ascension/declination, observed from the moving ship.

    Parameters
    ----------
    ra, dec
        ICRS coordinates (rad) at epoch J2000 (proper motion and parallax ignored).
    utc
        UTC of ``t = 0`` (ISO 8601).
    dut1_s
        UT1 - UTC (s); 0 by default (|UT1-UTC| < 0.9 s moves the star by < 14 arcsec in
        hour angle but changes its rates by nothing).
    name
        A label for reports.
    """

    ra: float
    dec: float
    utc: str
    dut1_s: float = 0.0
    name: str = ""

    def cirs_direction(self) -> NDArray[np.float64]:
        """Unit vector of the apparent CIRS place at ``utc`` (ERFA ``atci13``)."""
        import erfa

        u1, u2 = utc_to_jd(self.utc)
        a1, a2 = erfa.utctai(u1, u2)
        t1, t2 = erfa.taitt(a1, a2)
        ri, di, _eo = erfa.atci13(self.ra, self.dec, 0.0, 0.0, 0.0, 0.0, t1, t2)
        return np.array([math.cos(di) * math.cos(ri), math.cos(di) * math.sin(ri), math.sin(di)])

    def track(self, t: ArrayLike, ship: Ship) -> TargetTrack:
        """Unit line of sight and its derivatives in the ship's local NED frame."""
        import erfa

        t = np.asarray(t, dtype=float)
        s_c = self.cirs_direction()
        u1, u2 = utc_to_jd(self.utc)
        b1, b2 = erfa.utcut1(u1, u2, self.dut1_s)
        era = erfa.era00(b1, b2 + t / 86400.0)
        s_e = _r3_apply(era, np.repeat(s_c[:, None], t.size, axis=1))
        tr = ship_track(t, ship)
        y = _apply(ned_basis(tr.lat, tr.lon), s_e)
        om, dom = tr.frame_rate(ERA_RATE)
        y1 = -np.cross(om, y, axis=0)
        y2 = -np.cross(dom, y, axis=0) - np.cross(om, y1, axis=0)
        name = self.name or f"star RA {math.degrees(self.ra):.4f} deg, Dec {math.degrees(self.dec):.4f} deg"
        return TargetTrack(t, y, y1, y2, False, name, self.utc)


# --------------------------------------------------------------------------------------
# satellites
# --------------------------------------------------------------------------------------
def read_tle(path: str | Path, satellite: str | None = None) -> tuple[str, str, str]:
    """Read one two-line element set from a file (3-line or 2-line format, ``#`` comments).

    Parameters
    ----------
    path
        The TLE file.
    satellite
        Name (case-insensitive, the line before line 1) or catalogue number; the first
        set when ``None``.

    Returns
    -------
    name, line1, line2

    Raises
    ------
    DesignError
        Missing file, no such satellite, or a line whose checksum is wrong.
    """
    from ..config.files import MAX_DATA_BYTES, read_input_text
    from .tle import check_tle

    p = Path(path)
    lines = [ln.rstrip() for ln in read_input_text(p, "TLE file", MAX_DATA_BYTES, "ascii").splitlines()]
    lines = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    sets = []
    for i, ln in enumerate(lines):
        if ln.startswith("1 ") and i + 1 < len(lines) and lines[i + 1].startswith("2 "):
            name = lines[i - 1].strip() if i > 0 and lines[i - 1][:2] not in ("1 ", "2 ") else ""
            if name.startswith("0 "):
                name = name[2:].strip()
            sets.append((name, ln, lines[i + 1]))
    if not sets:
        raise DesignError(f"{p}: no two-line element set found")
    for _name, l1, l2 in sets:
        for ln in (l1, l2):
            if len(ln) < 69 or _tle_checksum(ln) != ln[68]:
                raise DesignError(f"{p}: TLE line {ln[:20]!r}...: bad length or checksum")
        try:
            check_tle(l1, l2)
        except DesignError as exc:
            raise DesignError(f"{p}: set {(_name or l1[2:7])!r}: {exc}") from None
    if satellite is None:
        return sets[0]
    key = satellite.strip().lower()
    for name, l1, l2 in sets:
        if name.lower() == key or l1[2:7].strip().lstrip("0") == key.lstrip("0"):
            return name, l1, l2
    names = ", ".join(n or s[2:7] for n, s, _ in sets)
    raise DesignError(f"{p}: satellite {satellite!r} not found (sets in the file: {names})")


def _tle_checksum(line: str) -> str:
    s = sum(int(c) if c.isdigit() else (1 if c == "-" else 0) for c in line[:68])
    return str(s % 10)


def _gmst_rate(t_cent: NDArray[np.float64]) -> NDArray[np.float64]:
    """d(GMST82)/dt (rad/s of UT1), the derivative of the IAU 1982 polynomial."""
    return 2 * math.pi / 86400.0 * (1.0 + (8640184.812866 + 2 * 0.093104 * t_cent - 3 * 6.2e-6 * t_cent**2) / 3155760000.0)


def _gravity_j2(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Two-body + J2 acceleration (km/s^2) in TEME, WGS-72 (the constants of SGP4)."""
    x, y, z = r
    r2 = x * x + y * y + z * z
    rn = np.sqrt(r2)
    k = -_MU72 / (r2 * rn)
    f = 1.5 * _J2_72 * _RE72**2 / r2
    z2 = z * z / r2
    return np.stack([k * x * (1 + f * (1 - 5 * z2)), k * y * (1 + f * (1 - 5 * z2)), k * z * (1 + f * (3 - 5 * z2))])


@dataclass(frozen=True)
class SatelliteTarget:
    """An Earth satellite from a two-line element set, observed from the moving ship.

    Parameters
    ----------
    line1, line2
        The TLE.
    utc
        UTC (ISO 8601) at which the ship is at ``[ship]`` latitude/longitude.
    dut1_s
        UT1 - UTC (s) used for GMST.
    t0_s
        Time of the run's ``t = 0`` after ``utc`` (s), e.g. the rise found by
        :meth:`find_pass`; the ship's track is integrated from ``utc``.
    name
        A label for reports (default: the TLE's).
    source
        The design file the set comes from, named in the messages of SGP4 and pass-search errors.
    """

    line1: str
    line2: str
    utc: str
    dut1_s: float = 0.0
    name: str = ""
    t0_s: float = 0.0
    source: str = field(default="", compare=False)
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def _where(self) -> str:
        return f"{self.source}: " if self.source else ""

    def satrec(self):  # noqa: ANN201 (sgp4.api.Satrec)
        """The ``sgp4.api.Satrec`` (WGS-72)."""
        if "sat" not in self._cache:
            from sgp4.api import Satrec

            self._cache["sat"] = Satrec.twoline2rv(self.line1, self.line2)
        return self._cache["sat"]

    def teme(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """SGP4 position (km) and velocity (km/s) in TEME, each ``(3, n)``."""
        t = np.asarray(t, dtype=float) + self.t0_s
        u1, u2 = utc_to_jd(self.utc)
        sat = self.satrec()
        jd = np.full(t.shape, u1)
        fr = u2 + t / 86400.0
        e, r, v = sat.sgp4_array(jd, fr)
        if np.any(e != 0):
            from sgp4.api import SGP4_ERRORS

            code = int(e[np.nonzero(e)[0][0]])
            raise DesignError(
                f"{self._where()}[target] satellite {self.name or self.line1[2:7]}: SGP4 error {code} "
                f"({SGP4_ERRORS.get(code, 'unknown')}) during the run"
            )
        return np.ascontiguousarray(r.T), np.ascontiguousarray(v.T)

    def track(self, t: ArrayLike, ship: Ship) -> TargetTrack:
        """Position of the satellite relative to the ship's mean position, local NED (m)."""
        import erfa

        t_run = np.asarray(t, dtype=float)
        r, v = self.teme(t_run)
        t = t_run + self.t0_s
        a = _gravity_j2(r)
        r, v, a = r * 1e3, v * 1e3, a * 1e3
        u1, u2 = utc_to_jd(self.utc)
        b1, b2 = erfa.utcut1(u1, u2, self.dut1_s)
        b2t = b2 + t / 86400.0
        theta = erfa.gmst82(b1, b2t)
        wg = _gmst_rate(((b1 - 2451545.0) + b2t) / 36525.0)
        tr = ship_track(t, ship)
        nb = ned_basis(tr.lat, tr.lon)
        om, dom = tr.frame_rate(wg)
        # u = Q r with Q = N(lat, lon) R3(GMST): TEME -> NED
        qr, qv, qa = (_apply(nb, _r3_apply(theta, x)) for x in (r, v, a))
        u1_ = qv - np.cross(om, qr, axis=0)
        u2_ = qa - np.cross(om, qv, axis=0) - np.cross(dom, qr, axis=0) - np.cross(om, u1_, axis=0)
        # the site's own position in NED axes, s = N r_site; s' = v_ned - w_en x s
        site = erfa.gd2gc(1, tr.lon, tr.lat, tr.altitude_m)  # (n, 3) m
        s = _apply(nb, np.ascontiguousarray(np.atleast_2d(site).T))
        wen, dwen = tr.transport_rate()
        vn = np.array(tr.velocity_ned)[:, None]
        s1 = vn - np.cross(wen, s, axis=0)
        s2 = -np.cross(dwen, s, axis=0) - np.cross(wen, s1, axis=0)
        name = self.name or f"satellite {self.line1[2:7].strip()}"
        epoch = self.utc if self.t0_s == 0.0 else _jd_to_iso(u1, u2 + self.t0_s / 86400.0)
        return TargetTrack(t_run, qr - s, u1_ - s1, u2_ - s2, True, name, epoch)

    def find_pass(
        self, ship: Ship, min_elevation_deg: float = 10.0, search_s: float = 86400.0, step_s: float = 20.0
    ) -> tuple[float, float, float]:
        """The first pass above ``min_elevation_deg`` after ``utc``.

        A scan at ``step_s`` finds the first rise; the rise and set times are refined by
        bisection to 1 ms.

        Returns
        -------
        rise_s, set_s, max_el
            Times (s after ``utc + t0_s``) and the highest elevation (rad) on the scan.

        Raises
        ------
        DesignError
            No complete pass within ``search_s``.
        """
        lim = math.radians(min_elevation_deg)

        def elev(tt: NDArray[np.float64]) -> NDArray[np.float64]:
            y = self.track(tt, ship).los
            return np.arctan2(-y[2], np.hypot(y[0], y[1]))

        ts = np.arange(0.0, search_s + step_s, step_s)
        e = elev(ts)
        above = e > lim
        rises = np.nonzero(~above[:-1] & above[1:])[0]
        for i in rises:
            sets_ = np.nonzero(above[i + 1 :] & ~np.append(above[i + 2 :], False))[0]
            if sets_.size == 0 or i + 1 + sets_[0] + 1 >= ts.size:
                continue
            j = i + 1 + sets_[0]

            def bisect(lo: float, hi: float, rising: bool) -> float:
                for _ in range(40):
                    mid = 0.5 * (lo + hi)
                    up = elev(np.array([mid]))[0] > lim
                    if up == rising:
                        hi = mid
                    else:
                        lo = mid
                    if hi - lo < 1e-3:
                        break
                return 0.5 * (lo + hi)

            t_rise = bisect(ts[i], ts[i + 1], True)
            t_set = bisect(ts[j], ts[j + 1], False)
            return t_rise, t_set, float(e[i + 1 : j + 1].max())
        raise DesignError(
            f"{self._where()}[target] satellite {self.name or self.line1[2:7]}: no complete pass above {min_elevation_deg:g} deg "
            f"within {search_s / 3600:g} h after {self.utc}"
        )


# --------------------------------------------------------------------------------------
# from a design's [target] section
# --------------------------------------------------------------------------------------
def from_design(design: Design) -> tuple[FixedTarget | StarTarget | SatelliteTarget, float, float]:
    """The design's ``[target]`` as a target object and its run: ``(target, duration_s, dt_s)``.

    For a satellite with ``find_pass = true`` the run's ``t = 0`` is the rise of the first
    pass above ``min_elevation_deg`` after ``utc`` (``SatelliteTarget.t0_s``; the ship is at
    ``[ship]`` latitude/longitude at ``utc`` and sails on from there) and, unless
    ``duration_s`` is given, the run lasts until it sets; without ``find_pass`` it starts at
    ``utc`` and lasts until the satellite sets below ``min_elevation_deg`` (a satellite below it
    at ``utc`` is refused). A star's run lasts 600 s unless ``duration_s`` is given.

    Parameters
    ----------
    design
        A design with a ``[target]`` section.

    Returns
    -------
    (target, float, float)
        The target, the run's duration (s) and sample period (s).
    """
    tg = design.require("target")
    if tg.kind == "fixed":
        rng = math.inf if tg.range_m is None else tg.range_m
        return FixedTarget(math.radians(tg.az_deg), math.radians(tg.el_deg), rng), tg.duration_s or 60.0, tg.dt_s
    if tg.kind == "star":
        tgt = StarTarget(math.radians(tg.ra_deg), math.radians(tg.dec_deg), tg.utc, tg.dut1_s, tg.name or "")
        return tgt, tg.duration_s or 600.0, tg.dt_s
    base = Path(design.source).parent if design.source not in ("", "<string>") else Path(".")
    path = Path(tg.tle_file)
    if not path.is_absolute():
        path = base / path
    try:
        name, l1, l2 = read_tle(path, tg.satellite)
    except DesignError as exc:
        raise DesignError(f"{design.source}: [target] tle_file = {tg.tle_file!r}: {exc}") from None
    sat = SatelliteTarget(l1, l2, tg.utc, tg.dut1_s, tg.name or name, source=design.source)
    duration = tg.duration_s
    if tg.find_pass:
        rise, set_, _ = sat.find_pass(design.ship, tg.min_elevation_deg)
        sat = SatelliteTarget(l1, l2, tg.utc, tg.dut1_s, tg.name or name, t0_s=rise, source=design.source)
        if duration is None:
            duration = set_ - rise
    elif duration is None:  # from utc until the satellite sets below min_elevation_deg
        duration = _visible_for(sat, design.ship, tg.min_elevation_deg, tg.utc)
    return sat, duration, tg.dt_s


def _visible_for(sat: SatelliteTarget, ship: Ship, min_elevation_deg: float, utc: str, step_s: float = 10.0,
                 search_s: float = 86400.0) -> float:
    """Seconds from ``t = 0`` until ``sat`` sets below ``min_elevation_deg`` (scan, then bisection to
    1 ms). Raises :class:`DesignError` when it is below at ``t = 0`` (the run would ask for a time
    the target is not visible)."""
    lim = math.radians(min_elevation_deg)

    def elev(tt: NDArray[np.float64]) -> NDArray[np.float64]:
        y = sat.track(tt, ship).los
        return np.arctan2(-y[2], np.hypot(y[0], y[1]))

    e0 = float(elev(np.array([0.0]))[0])
    if e0 <= lim:
        raise DesignError(
            f"[target] utc = {utc!r}: the satellite is at {math.degrees(e0):.1f} deg, below min_elevation_deg = "
            f"{min_elevation_deg:g}, at the start: expected a utc within a pass, find_pass = true or duration_s"
        )
    ts = np.arange(0.0, search_s + step_s, step_s)
    below = np.nonzero(elev(ts) <= lim)[0]
    if below.size == 0:
        return float(search_s)
    lo, hi = float(ts[below[0] - 1]), float(ts[below[0]])
    while hi - lo > 1e-3:
        mid = 0.5 * (lo + hi)
        if elev(np.array([mid]))[0] > lim:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------------------
# the simulator of a design
# --------------------------------------------------------------------------------------
def _single_target(design: Design):
    """The design's single-run target and a label: ``[target]`` if present, else the
    ``[simulation] target_az_deg/target_el_deg`` grid point (study-grid azimuth coordinate)."""

    if getattr(design, "target", None) is not None:

        tgt, _, _ = from_design(design)
        return tgt, getattr(tgt, "name", "") or "[target]"
    sim = design.simulation
    return grid_point_target(design, sim.target_az_deg, sim.target_el_deg)


def grid_point_target(design: Design, az_deg: float, el_deg: float):
    """A fixed earth target for a point given like the ``[study]`` grid (deg).

    The grid azimuth is the deck azimuth of the line of sight at rest (minus 90 deg with
    ``[study] azimuth_of = "elevation_axis"``), the earth azimuth ``heading + that``
    (as :func:`seadrive.world.targets.grid_targets`).

    Parameters
    ----------
    design
        The design (``[ship] heading_deg``, ``[study] azimuth_of``).
    az_deg, el_deg
        The grid point (deg).

    Returns
    -------
    (FixedTarget, str)
        The target and a label naming the point.
    """

    st = design.study
    off = -90.0 if (st is not None and st.azimuth_of == "elevation_axis") else 0.0
    los_az = az_deg + off
    az_e = np.radians(los_az + design.ship.heading_deg)
    label = f"az {az_deg:g} deg, el {el_deg:g} deg"
    return FixedTarget(float(az_e), float(np.radians(el_deg)), name=label), label
