"""Targets: SGP4 against its verification output, the LEO chain against an independent
first-principles computation, stars against ERFA's own observed place, analytic target
derivatives against numerical derivatives, the ship's track, and input validation."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import erfa
import numpy as np
import pytest
import sgp4
from sgp4.api import Satrec

from seadrive.config.errors import DesignError
from seadrive.config.loader import parse_design, read_design_tables
from seadrive.config.schema import Ship
from seadrive.world.targets import (
    WGS84_A,
    WGS84_F,
    SatelliteTarget,
    StarTarget,
    from_design,
    read_tle,
    ship_track,
    utc_to_jd,
)

ROOT = Path(__file__).resolve().parents[1]
SGP4_DIR = Path(sgp4.__file__).parent
ISS = read_tle(ROOT / "designs" / "iss.tle", "ISS (ZARYA) 2019-366")


def _central(x: np.ndarray, h: float, order: int = 1) -> np.ndarray:
    """8th-order central difference (a check only; the code under test never differentiates numerically)."""
    c1 = np.array([1 / 280, -4 / 105, 1 / 5, -4 / 5, 0, 4 / 5, -1 / 5, 4 / 105, -1 / 280])
    c2 = np.array([-1 / 560, 8 / 315, -1 / 5, 8 / 5, -205 / 72, 8 / 5, -1 / 5, 8 / 315, -1 / 560])
    c = c1 if order == 1 else c2
    n = x.shape[-1]
    out = sum(c[k] * x[..., k : n - 8 + k] for k in range(9))
    return out / h**order


# ---------------------------------------------------------------------------------------
# seadrive's satellite propagation against Vallado's verification set
# ---------------------------------------------------------------------------------------
def _verification_set():
    ref: dict[int, list[list[float]]] = {}
    cur = None
    for line in (SGP4_DIR / "tcppver.out").read_text().splitlines():
        f = line.split()
        if len(f) == 2 and f[1] == "xx":
            cur = int(f[0])
            ref[cur] = []
        elif f and cur is not None:
            ref[cur].append([float(x) for x in f[:7]])
    lines = [ln for ln in (SGP4_DIR / "SGP4-VER.TLE").read_text().splitlines() if ln[:2] in ("1 ", "2 ")]
    return ref, list(zip(lines[::2], lines[1::2], strict=True))


def test_satellite_target_reproduces_the_sgp4_verification_output_tcppver():
    """``SatelliteTarget.teme`` (seadrive's path: the TLE epoch as an ISO UTC string, the run's
    time in seconds, ERFA's two-part Julian date) reproduces every position and velocity of
    tcppver.out (Vallado et al. 2006) to 1 cm and 1e-8 km/s; where the set's deliberate error
    cases stop SGP4 (decay, bad eccentricity), seadrive refuses with a DesignError naming the
    satellite instead of returning numbers: sample by sample, and as one run whose error comes
    after good samples (one output step past the end of a set that stops on an error)."""
    ref, tles = _verification_set()
    checked = refused = runs_refused_late = 0
    for l1, l2 in tles:
        sat = Satrec.twoline2rv(l1, l2)
        y, mo, d, hmsf = erfa.d2dtf("UTC", 9, sat.jdsatepoch, sat.jdsatepochF)
        h, m, sec, frac = (int(x) for x in hmsf)
        epoch = f"{int(y):04d}-{int(mo):02d}-{int(d):02d}T{h:02d}:{m:02d}:{sec:02d}.{frac:09d}Z"
        tgt = SatelliteTarget(line1=l1, line2=l2, utc=epoch)
        rows = ref[sat.satnum]
        for row in rows:
            if sat.sgp4_tsince(row[0])[0] != 0:  # a deliberate error case: refused, with the satellite named
                with pytest.raises(DesignError, match=f"satellite {sat.satnum}: SGP4 error"):
                    tgt.teme(np.array([row[0] * 60.0]))
                refused += 1
                continue
            r, v = tgt.teme(np.array([row[0] * 60.0]))
            assert np.allclose(r[:, 0], row[1:4], atol=1e-5, rtol=0), (sat.satnum, row[0])
            assert np.allclose(v[:, 0], row[4:7], atol=1e-8, rtol=0), (sat.satnum, row[0])
            checked += 1
        # the same times as one run: every row's numbers at once; where the set stops on an SGP4
        # error (decay, eccentricity out of range), a run one output step longer is refused as a
        # whole, though its first samples propagate
        good = [row for row in rows if sat.sgp4_tsince(row[0])[0] == 0]
        if not good:
            continue
        times = np.array([row[0] * 60.0 for row in good])
        r, v = tgt.teme(times)
        assert np.allclose(r.T, [row[1:4] for row in good], atol=1e-5, rtol=0), sat.satnum
        assert np.allclose(v.T, [row[4:7] for row in good], atol=1e-8, rtol=0), sat.satnum
        if len(good) >= 2 and sat.sgp4_tsince(nxt := 2 * good[-1][0] - good[-2][0])[0] != 0:
            with pytest.raises(DesignError, match=f"satellite {sat.satnum}: SGP4 error"):
                tgt.teme(np.append(times, nxt * 60.0))
            runs_refused_late += 1
    assert checked > 500
    assert refused >= 1  # the set's degenerate orbits
    assert runs_refused_late >= 5  # runs into the set's SGP4 errors (20413, 22312, 28350, 28872, 29141, 33333)


# ---------------------------------------------------------------------------------------
# LEO az/el/range: an independent TEME -> ECEF -> topocentric chain written here
# ---------------------------------------------------------------------------------------
def _independent_razel(r_teme_km: np.ndarray, jd_ut1: np.ndarray, lat_deg: float, lon_deg: float, h_m: float):
    """Vallado, Fundamentals of Astrodynamics, algorithms 15 (GMST, IAU 1982), 51 (site) and 27
    (rv2razel, SEZ frame), from the formulas, without seadrive or ERFA."""
    t = (jd_ut1 - 2451545.0) / 36525.0
    gmst_s = 67310.54841 + (876600.0 * 3600 + 8640184.812866) * t + 0.093104 * t**2 - 6.2e-6 * t**3
    th = np.mod(gmst_s, 86400.0) / 240.0 * math.pi / 180.0
    x = np.cos(th) * r_teme_km[0] + np.sin(th) * r_teme_km[1]  # TEME -> PEF: rotate the frame by +GMST
    y = -np.sin(th) * r_teme_km[0] + np.cos(th) * r_teme_km[1]
    z = r_teme_km[2]
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    e2 = WGS84_F * (2 - WGS84_F)
    c_e = WGS84_A / math.sqrt(1 - e2 * math.sin(lat) ** 2)
    s_e = c_e * (1 - e2)
    site = np.array(
        [(c_e + h_m) * math.cos(lat) * math.cos(lon), (c_e + h_m) * math.cos(lat) * math.sin(lon), (s_e + h_m) * math.sin(lat)]
    ) / 1000.0
    rho = np.stack([x, y, z]) - site[:, None]
    # SEZ: rotate about z by lon, then about y by (90 - lat)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    south = sl * co * rho[0] + sl * so * rho[1] - cl * rho[2]
    east = -so * rho[0] + co * rho[1]
    zen = cl * co * rho[0] + cl * so * rho[1] + sl * rho[2]
    rng = np.sqrt(south**2 + east**2 + zen**2)
    el = np.arcsin(zen / rng)
    az = np.mod(np.arctan2(east, -south), 2 * math.pi)
    return az, el, rng * 1000.0


def test_leo_pass_matches_independent_first_principles_chain():
    """ISS over a fixed site: az/el within 0.01 deg (in fact ~1e-6 deg), range within 1 m."""
    lat, lon, h = 44.0, -12.0, 20.0
    ship = Ship(latitude_deg=lat, longitude_deg=lon, altitude_m=h)
    sat = SatelliteTarget(ISS[1], ISS[2], "2020-01-02T08:25:00Z")
    rise, set_, _ = sat.find_pass(ship, 0.0, search_s=7200)
    t = np.linspace(rise, set_, 400)
    tr = sat.track(t, ship)
    az, el = tr.angles()[:2]
    r_teme, _ = sat.teme(t)
    u1, u2 = utc_to_jd("2020-01-02T08:25:00Z")
    az_i, el_i, rng_i = _independent_razel(r_teme, u1 + u2 + t / 86400.0, lat, lon, h)
    daz = np.angle(np.exp(1j * (az - az_i)))
    assert np.degrees(np.max(np.abs(daz * np.cos(el_i)))) < 0.01
    assert np.degrees(np.max(np.abs(el - el_i))) < 0.01
    assert np.max(np.abs(tr.range_m - rng_i)) < 1.0
    # and the actual agreement is far better than the requirement
    assert np.degrees(np.max(np.abs(el - el_i))) < 1e-5
    assert el_i.max() > math.radians(30) and np.all(el_i > -math.radians(0.1))


def test_satellite_derivatives_match_numerical_derivative_from_moving_ship():
    """Analytic LOS rate/accel (SGP4 velocity, two-body+J2 acceleration, frame rates) vs 8th-order differences."""
    ship = Ship(latitude_deg=44.0, longitude_deg=-12.0, altitude_m=20.0, speed_m_s=12.0, course_deg=37.0)
    sat = SatelliteTarget(ISS[1], ISS[2], "2020-01-02T08:25:00Z")
    h = 0.05
    t = 420.0 + h * np.arange(400)
    tr = sat.track(t, ship)
    d1 = _central(tr.los, h, 1)
    d2 = _central(tr.los, h, 2)
    s1 = np.max(np.abs(tr.los_rate))
    s2 = np.max(np.abs(tr.los_accel))
    # SGP4's own velocity is not exactly the derivative of its position (measured 1.6e-6
    # relative, 1 cm/s); the frame terms (Earth rotation 465 m/s, transport rate ~2 m/s here)
    # are far larger than the tolerance, so a wrong one fails
    assert np.max(np.abs(d1 - tr.los_rate[:, 4:-4])) < 3e-6 * s1
    # two-body + J2 stands in for SGP4's second derivative (measured 2.6e-5 relative)
    assert np.max(np.abs(d2 - tr.los_accel[:, 4:-4])) < 1e-4 * s2


def test_find_pass_rise_and_set_are_at_the_threshold():
    ship = Ship(latitude_deg=44.0, longitude_deg=-12.0)
    sat = SatelliteTarget(ISS[1], ISS[2], "2020-01-02T08:25:00Z")
    rise, set_, mx = sat.find_pass(ship, 10.0, search_s=7200)
    el = sat.track(np.array([rise, set_]), ship).angles()[1]
    assert np.allclose(np.degrees(el), 10.0, atol=1e-3)
    assert 200 < set_ - rise < 800 and math.radians(10) < mx < math.radians(90)


# ---------------------------------------------------------------------------------------
# stars
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("speed", [0.0, 10.0])
def test_star_matches_erfa_observed_place(speed):
    """Vega from a fixed site and from a ship under way vs erfa.atco13 (no refraction) at the
    ship's position: within 0.5 arcsec (seadrive leaves out diurnal aberration, <= 0.32 arcsec)."""
    ra, dec = math.radians(279.23473479), math.radians(38.78368896)
    ship = Ship(latitude_deg=35.0, longitude_deg=140.0, altitude_m=10.0, speed_m_s=speed, course_deg=200.0)
    utc = "2024-08-01T12:00:00Z"
    star = StarTarget(ra, dec, utc, dut1_s=0.1)
    t = np.linspace(0.0, 3600.0, 7)
    tr = star.track(t, ship)
    az, el = tr.angles()[:2]
    trk = ship_track(t, ship)
    u1, u2 = utc_to_jd(utc)
    aob, zob, *_ = erfa.atco13(ra, dec, 0, 0, 0, 0, u1, u2 + t / 86400.0, 0.1, trk.lon, trk.lat, 10.0, 0, 0, 0, 0, 0, 0)
    el_e = math.pi / 2 - zob
    daz = np.angle(np.exp(1j * (az - aob))) * np.cos(el_e)
    assert np.max(np.abs(np.degrees(daz)) * 3600) < 0.5
    assert np.max(np.abs(np.degrees(el - el_e)) * 3600) < 0.5


def test_star_derivatives_match_numerical_derivative():
    ship = Ship(latitude_deg=-30.0, longitude_deg=-70.0, speed_m_s=15.0, course_deg=300.0)
    star = StarTarget(math.radians(95.98795), math.radians(-52.69566), "2024-01-15T03:00:00Z")
    h = 20.0  # the sky turns on a scale of hours: truncation (w h)^8 ~ 1e-29, round-off ~1e-16/h
    t = h * np.arange(200)
    tr = star.track(t, ship)
    assert np.allclose(np.sum(tr.los**2, axis=0), 1.0, atol=1e-14)
    assert np.max(np.abs(_central(tr.los, h, 1) - tr.los_rate[:, 4:-4])) < 1e-9 * np.max(np.abs(tr.los_rate))
    assert np.max(np.abs(_central(tr.los, h, 2) - tr.los_accel[:, 4:-4])) < 1e-6 * np.max(np.abs(tr.los_accel))


# ---------------------------------------------------------------------------------------
# the ship's track
# ---------------------------------------------------------------------------------------
def test_ship_track_due_north_covers_the_meridian_arc():
    """Sailing north at v for T: the meridian arc integral of M(lat) from lat0 to lat(T) equals v T."""
    v, T = 10.0, 7200.0
    ship = Ship(latitude_deg=20.0, longitude_deg=5.0, speed_m_s=v, course_deg=0.0)
    tr = ship_track(np.array([0.0, T]), ship)
    e2 = WGS84_F * (2 - WGS84_F)
    lat = np.linspace(tr.lat[0], tr.lat[1], 2001)
    m = WGS84_A * (1 - e2) / (1 - e2 * np.sin(lat) ** 2) ** 1.5
    arc = np.sum((m[1:] + m[:-1]) / 2 * np.diff(lat))
    assert abs(arc - v * T) < 1e-3
    assert tr.lon[1] == pytest.approx(tr.lon[0], abs=1e-15)


def test_ship_track_rates_match_numerical_derivative():
    ship = Ship(latitude_deg=60.0, longitude_deg=-20.0, speed_m_s=12.0, course_deg=75.0)
    h = 1.0
    t = -50.0 + h * np.arange(120)
    tr = ship_track(t, ship)
    assert np.max(np.abs(_central(tr.lat, h) - tr.lat_rate[4:-4])) < 1e-9 * np.max(np.abs(tr.lat_rate))
    assert np.max(np.abs(_central(tr.lon, h) - tr.lon_rate[4:-4])) < 1e-9 * np.max(np.abs(tr.lon_rate))
    assert np.max(np.abs(_central(tr.lon_rate, h) - tr.lon_accel[4:-4])) < 1e-5 * np.max(np.abs(tr.lon_accel))


# ---------------------------------------------------------------------------------------
# files and validation
# ---------------------------------------------------------------------------------------
def test_shipped_tle_sets_are_valid(tmp_path):
    for path, names in (
        (ROOT / "designs" / "iss.tle", ["ISS (ZARYA) 2015-256", "ISS (ZARYA) 2019-366"]),
        (ROOT / "designs" / "leo_misc.tle", ["FUNCUBE-1 (AO-73)", "44160", "6251"]),
    ):
        for n in names:
            _, l1, l2 = read_tle(path, n)
            assert Satrec.twoline2rv(l1, l2).error == 0
    bad = tmp_path / "bad.tle"
    bad.write_text(ISS[0] + "\n" + ISS[1][:-1] + "0\n" + ISS[2] + "\n")
    with pytest.raises(DesignError, match="checksum"):
        read_tle(bad)
    with pytest.raises(DesignError, match="not found"):
        read_tle(ROOT / "designs" / "iss.tle", "HUBBLE")


def _design(target: str):
    table = read_design_tables(ROOT / "designs" / "leo_pass.toml")[0]  # with its base merged
    table["target"] = tomllib.loads(target)
    return parse_design(table, str(ROOT / "designs" / "x.toml"))


@pytest.mark.parametrize(
    "text, match",
    [
        ('kind = "star"\nra_deg = 10\ndec_deg = 5', "missing required key utc"),
        ('kind = "fixed"\naz_deg = 10', "missing required key el_deg"),
        ('kind = "fixed"\naz_deg = 10\nel_deg = 5\nra_deg = 3', "not used by kind"),
        ('kind = "satellite"\ntle_file = "iss.tle"\nutc = "2020-01-02 25:00:00"', "not a valid date"),
        ('kind = "planet"', "expected one of"),
        ('kind = "fixed"\naz_deg = 1\nel_deg = 2\nazimuth = 3', "unknown key"),
    ],
)
def test_target_section_is_validated(text, match):
    with pytest.raises(DesignError, match=match) as exc:
        _design(text)
    assert "\n" not in str(exc.value) and "[target]" in str(exc.value)


def test_missing_tle_file_is_one_clear_line():
    d = _design('kind = "satellite"\ntle_file = "nope.tle"\nutc = "2020-01-02T00:00:00Z"')
    with pytest.raises(DesignError, match="tle_file = 'nope.tle'.*no such TLE file"):
        from_design(d)
