"""Kinematics: identities of earth <-> deck, analytic rates against numerical derivatives,
closed forms (pure yaw, pure roll, the 1/cos(el) law near the zenith, heave at finite
range, the lever arm), the keyhole, the demand engine against per-sample maxima, the
paper's EL 75 numbers, the reference-axes study and the reference command."""

from __future__ import annotations

import copy
import dataclasses as dc
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from seadrive import cli
from seadrive.analysis.study import disturbance_study
from seadrive.config.loader import load_design, parse_design
from seadrive.config.schema import Range
from seadrive.geometry import los_vector
from seadrive.jobs import reference as reference_job
from seadrive.reference.demand import reference_demand, target_demand
from seadrive.reference.kinematics import deck_to_earth, earth_to_deck, reference
from seadrive.world.ship import from_design
from seadrive.world.targets import FixedTarget, SatelliteTarget, read_tle

ROOT = Path(__file__).resolve().parents[1]
TUSHEV = tomllib.loads((ROOT / "designs" / "tushev2015.toml").read_text())
ANG = st.floats(-math.radians(30), math.radians(30), allow_nan=False)


def _design(**changes):
    """tushev2015 with sections replaced (``ship=..., mount=...`` as TOML tables)."""
    table = copy.deepcopy(TUSHEV)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(table.get(key), dict):
            table[key].update(value)
        else:
            table[key] = value
    return parse_design(table, str(ROOT / "designs" / "test.toml"))


STILL = {"ship": {k: {"amplitude_deg" if k in ("roll", "pitch", "yaw") else "amplitude_m": 0.0, "period_s": 1.0}
                  for k in ("roll", "pitch", "yaw", "heave", "surge", "sway")}}


def _central(x: np.ndarray, h: float, order: int = 1) -> np.ndarray:
    """8th-order central difference (a check; the code under test is analytic)."""
    c1 = np.array([1 / 280, -4 / 105, 1 / 5, -4 / 5, 0, 4 / 5, -1 / 5, 4 / 105, -1 / 280])
    c2 = np.array([-1 / 560, 8 / 315, -1 / 5, 8 / 5, -205 / 72, 8 / 5, -1 / 5, 8 / 315, -1 / 560])
    c = c1 if order == 1 else c2
    n = x.shape[-1]
    return sum(c[k] * x[..., k : n - 8 + k] for k in range(9)) / h**order


def _mount(tilt=0.0, toward=0.0, offset=0.0, pos=(0.0, 0.0, 0.0)):
    return {"mount": {"tilt_deg": tilt, "tilt_azimuth_deg": toward, "azimuth_offset_deg": offset, "position_m": list(pos)}}


# ---------------------------------------------------------------------------------------
# identities
# ---------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(
    az=st.floats(0, 2 * math.pi),
    el=st.floats(-math.radians(80), math.radians(85)),
    roll=ANG, pitch=ANG, yaw=ANG,
    heading=st.floats(-math.pi, math.pi),
    tilt=st.floats(0, 10), toward=st.floats(-180, 180), offset=st.floats(-20, 20),
)
def test_deck_to_earth_inverts_earth_to_deck(az, el, roll, pitch, yaw, heading, tilt, toward, offset):
    mount = _design(**_mount(tilt, toward, offset)).mount
    eu = np.array([[roll, roll * 0.5], [pitch, -pitch], [yaw, 0.3 * yaw]])
    azd, eld = earth_to_deck(az, el, eu, mount, heading=heading)
    aze, ele = deck_to_earth(azd, eld, eu, mount, heading=heading)
    u0 = los_vector(az, el)
    u1 = los_vector(aze, ele)
    assert np.all(np.linalg.norm(u1 - u0[:, None], axis=0) < 1e-12)
    assert np.allclose(ele, el, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(az=st.floats(0, 2 * math.pi), el=st.floats(-math.radians(85), math.radians(85)), yaw=st.floats(-1.0, 1.0),
       heading=st.floats(-math.pi, math.pi))
def test_pure_yaw_shifts_azimuth_by_minus_yaw(az, el, yaw, heading):
    eu = np.array([[0.0], [0.0], [yaw]])
    azd, eld = earth_to_deck(az, el, eu, heading=heading)
    assert abs(math.remainder(azd[0] - (az - heading - yaw), 2 * math.pi)) < 1e-12
    assert abs(eld[0] - el) < 1e-12


def test_zero_ship_motion_reference_equals_target():
    d = _design(**STILL)
    t = np.arange(0.0, 20.0, 0.05)
    ref = reference(d, FixedTarget(math.radians(123.0), math.radians(40.0)), t)
    assert np.allclose(ref.az, math.radians(123.0), atol=1e-13)
    assert np.allclose(ref.el, math.radians(40.0), atol=1e-13)
    assert np.max(np.abs(np.stack([ref.az_rate, ref.el_rate, ref.az_accel, ref.el_accel]))) < 1e-15
    # a moving target: the deck reference is the target's own earth az/el and derivatives
    name, l1, l2 = read_tle(ROOT / "designs" / "iss.tle", "ISS (ZARYA) 2019-366")
    sat = SatelliteTarget(l1, l2, "2020-01-02T08:25:00Z", t0_s=420.0)
    ref = reference(d, sat, t)
    az, el, a1, e1, a2, e2 = ref.target.angles()
    assert np.allclose(np.mod(ref.az - az + math.pi, 2 * math.pi) - math.pi, 0, atol=1e-12)
    for x, y in ((ref.el, el), (ref.az_rate, a1), (ref.el_rate, e1), (ref.az_accel, a2), (ref.el_accel, e2)):
        assert np.allclose(x, y, rtol=1e-12, atol=1e-15)


def test_measured_attitude_is_used_for_the_angles():
    d = load_design(ROOT / "designs" / "tushev2015.toml")
    t = np.arange(0.0, 10.0, 0.01)
    tgt = FixedTarget(math.radians(-40.0), math.radians(50.0))
    true = reference(d, tgt, t)
    same = reference(d, tgt, t, euler=true.euler)
    assert np.array_equal(true.az, same.az) and np.array_equal(true.az_accel, same.az_accel)
    bias = np.array([[0.0], [0.0], [math.radians(0.5)]])
    meas = reference(d, tgt, t, euler=true.euler + bias)
    # a yaw bias b acts like the target at earth azimuth az - b (yaw is the first rotation)
    shifted = reference(d, FixedTarget(math.radians(-40.5), math.radians(50.0)), t)
    assert np.allclose(meas.az, shifted.az, atol=1e-12) and np.allclose(meas.el, shifted.el, atol=1e-12)
    assert np.max(np.abs(meas.el - true.el)) > 1e-4
    with pytest.raises(Exception, match="euler: expected shape"):
        reference(d, tgt, t, euler=true.euler[:, :5])


# ---------------------------------------------------------------------------------------
# analytic derivatives against numerical ones
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", ["fixed", "satellite"])
def test_analytic_rates_and_accels_match_high_order_numerical_derivative(case):
    """Table I motions, tilted and misaligned mount, lever arm; 8th-order central differences
    at h = 10 ms on a smooth segment. Stated tolerance: 1e-7 of the largest rate and 1e-5 of
    the largest acceleration (fixed); for the satellite 3e-6 / 1e-4 (SGP4's velocity and the
    two-body+J2 acceleration are 1.6e-6 and 2.6e-5 off the derivatives of its position)."""
    d = _design(**_mount(2.0, 30.0, 5.0, (20.0, 3.0, -6.0)),
                ship={"heading_deg": 25.0, "latitude_deg": 44.0, "longitude_deg": -12.0, "speed_m_s": 8.0,
                      "course_deg": 25.0, "altitude_m": 20.0})
    h = 0.01
    if case == "fixed":
        tgt = FixedTarget(math.radians(100.0), math.radians(62.0))
        t, tol = 3.0 + h * np.arange(3000), (1e-7, 1e-5)
    else:
        name, l1, l2 = read_tle(ROOT / "designs" / "iss.tle", "ISS (ZARYA) 2019-366")
        tgt = SatelliteTarget(l1, l2, "2020-01-02T08:25:00Z", t0_s=430.0)
        t, tol = h * np.arange(3000), (3e-6, 1e-4)
    ref = reference(d, tgt, t)
    assert not ref.keyhole.any()
    for ang, rate, accel in ((ref.az, ref.az_rate, ref.az_accel), (ref.el, ref.el_rate, ref.el_accel)):
        s1, s2 = np.max(np.abs(rate)), np.max(np.abs(accel))
        assert np.max(np.abs(_central(ang, h) - rate[4:-4])) < tol[0] * s1
        assert np.max(np.abs(_central(rate, h) - accel[4:-4])) < tol[1] * s2 + 1e-7 * s1 / h
        assert np.max(np.abs(_central(ang, h, 2) - accel[4:-4])) < tol[1] * s2 + 1e-3 * s2


# ---------------------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------------------
def test_azimuth_rate_grows_like_one_over_cos_el_near_zenith():
    """Pure small roll A sin(wt), target dead ahead at elevation e: the deck azimuth is
    exactly -atan(sin(roll) tan e), so its rate peaks at A w tan e = A w sin e / cos e."""
    a_deg, period = 0.05, 12.0
    d = _design(ship={**STILL["ship"], "roll": {"amplitude_deg": a_deg, "period_s": period}})
    t = np.linspace(0.0, period, 4001)
    w = 2 * math.pi / period
    a = math.radians(a_deg)
    peaks = []
    for e_deg in (60.0, 70.0, 80.0, 85.0, 88.0):
        e = math.radians(e_deg)
        ref = reference(d, FixedTarget(0.0, e), t)
        roll = a * np.sin(w * t)
        u = np.sin(roll) * math.tan(e)
        exact = -(np.cos(roll) * a * w * np.cos(w * t) * math.tan(e)) / (1 + u * u)
        assert np.allclose(ref.az, -np.arctan(u), atol=1e-13)
        assert np.max(np.abs(ref.az_rate - exact)) < 1e-12 * np.max(np.abs(exact))
        peaks.append(np.max(np.abs(ref.az_rate)) * math.cos(e) / math.sin(e))
    assert np.allclose(peaks, a * w, rtol=1e-3)  # rate * cos(el) / sin(el) = A w: the 1/cos(el) law
    assert peaks[-1] / math.cos(math.radians(88)) > 10 * peaks[0] / math.cos(math.radians(60))


@pytest.mark.parametrize("el_deg", [0.0, 30.0])
def test_heave_of_4_m_moves_a_400_km_target_by_2_arcsec(el_deg):
    d0 = _design(**STILL)
    d1 = _design(ship={**STILL["ship"], "heave": {"amplitude_m": 4.0, "period_s": 9.0}})
    t = np.linspace(0.0, 9.0, 901)
    tgt = FixedTarget(math.radians(70.0), math.radians(el_deg), 400e3)
    r0, r1 = reference(d0, tgt, t), reference(d1, tgt, t)
    shift = np.degrees(np.max(np.abs(r1.el - r0.el))) * 3600
    expected = math.degrees(math.atan(4.0 * math.cos(math.radians(el_deg)) / 400e3)) * 3600
    assert shift == pytest.approx(expected, rel=1e-4)
    if el_deg == 0.0:
        assert shift == pytest.approx(2.06, abs=0.01)
    assert np.max(np.abs(r1.az - r0.az)) < 1e-15  # heave is vertical: no azimuth change
    # a target at infinity does not see translations
    inf = FixedTarget(math.radians(70.0), math.radians(el_deg))
    assert np.max(np.abs(reference(d1, inf, t).el - reference(d0, inf, t).el)) == 0.0


def test_lever_arm_of_a_rolling_ship_at_finite_range():
    """Mount 10 m above the roll axis, ship rolled by phi: the mount moves by R_x(phi) p, and the
    line of sight to a target 1 km away abeam is the direction of (target - R p) seen in the deck."""
    d = _design(**_mount(pos=(0.0, 0.0, -10.0)),
                ship={**STILL["ship"], "roll": {"amplitude_deg": 10.0, "period_s": 12.0}})
    t = np.array([3.0])  # roll at its maximum: 10 deg, starboard down
    phi = math.radians(10.0)
    target = np.array([0.0, 1000.0, 0.0])  # 1 km to starboard on the horizon
    ref = reference(d, FixedTarget(math.radians(90.0), 0.0, 1000.0), t)
    p = np.array([0.0, 0.0, -10.0])
    rx = np.array([[1, 0, 0], [0, math.cos(phi), -math.sin(phi)], [0, math.sin(phi), math.cos(phi)]])
    v = rx.T @ (target - rx @ p)  # in the deck frame
    assert ref.el[0] == pytest.approx(math.atan2(-v[2], math.hypot(v[0], v[1])), abs=1e-14)
    assert ref.az[0] == pytest.approx(math.atan2(v[1], v[0]), abs=1e-14)


def test_keyhole_is_defined_never_nan():
    d = _design(**STILL)
    t = np.linspace(0, 1, 11)
    ref = reference(d, FixedTarget(0.3, math.pi / 2), t)  # exactly at the zenith
    assert ref.keyhole.all() and np.all(ref.az == 0.0)
    for x in (ref.az_rate, ref.az_accel, ref.el_rate, ref.el_accel):
        assert np.all(np.isfinite(x))
    # passing through the deck zenith as the ship rolls: finite, flagged, azimuth held
    d = _design(ship={**STILL["ship"], "roll": {"amplitude_deg": 10.0, "period_s": 12.0}})
    t = np.array([2.0, 3.0, 4.0])  # roll = 10 deg at t = 3 s
    ref = reference(d, FixedTarget(math.radians(90.0), math.radians(80.0)), t)
    assert ref.keyhole[1] and not ref.keyhole[0]
    assert ref.az[1] == ref.az[0]
    assert np.all(np.isfinite(np.stack([ref.az_rate, ref.az_accel, ref.el_rate, ref.el_accel])))
    azd, eld = earth_to_deck(0.0, math.pi / 2, np.zeros((3, 4)))
    assert np.all(np.isfinite(azd)) and np.allclose(eld, math.pi / 2)


# ---------------------------------------------------------------------------------------
# demand
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tushev_demand():
    d = load_design(ROOT / "designs" / "tushev2015.toml")
    return d, reference_demand(d)


def test_demand_engine_equals_per_sample_maxima(tushev_demand):
    """The coarse + windowed engine returns the maxima over every sample: checked against the
    general single-target path (reference() + target_demand on all 60001 samples)."""
    d, dem = tushev_demand
    st_ = d.study
    t = np.arange(int(round(st_.duration_s / st_.dt_s)) + 1) * st_.dt_s
    los = st_.los_az_deg()
    for ia, ie in ((0, 15), (4, 9), (9, 15), (2, 0)):
        tgt = FixedTarget(math.radians(los[ia] + d.ship.heading_deg), math.radians(st_.el_deg.values()[ie]))
        ref = reference(d, tgt, t)
        one = target_demand(d, ref)
        assert np.max(np.abs(ref.az_rate)) == pytest.approx(dem.az_rate[ie, ia], rel=1e-12)
        assert np.max(np.abs(ref.az_accel)) == pytest.approx(dem.az_accel[ie, ia], rel=1e-10)
        assert np.max(np.abs(ref.el_accel)) == pytest.approx(dem.el_accel[ie, ia], rel=1e-10)
        for q in ("az_torque", "el_torque", "el_rate"):
            assert getattr(one, q)[0, 0] == pytest.approx(getattr(dem, q)[ie, ia], rel=1e-9), q


def test_highest_trackable_elevation_is_a_boundary_of_the_drive_limits(tushev_demand):
    """For grid azimuths (the worst one among them) the refined highest trackable elevation h is
    where a drive limit is reached: a target at h - 0.02 deg is trackable (every demand within its
    ``[drive]`` limit, recomputed here on a one-point grid) and one at h + 0.02 deg is not, on
    every limit that ``limited_by`` names."""
    d, dem = tushev_demand
    j_worst = int(np.argmin([x if x is not None else 1e9 for x in dem.highest_el_deg]))
    limit_of = {"azimuth torque": ("az_torque", d.drive.azimuth.torque_max_nm),
                "elevation torque": ("el_torque", d.drive.elevation.torque_max_nm),
                "azimuth speed": ("az_rate", d.drive.azimuth.speed_max),
                "elevation speed": ("el_rate", d.drive.elevation.speed_max)}
    for j in sorted({j_worst, 0, len(dem.az_deg) // 2}):
        h = dem.highest_el_deg[j]
        assert h is not None and 60.0 < h < 89.0
        az = float(dem.az_deg[j])
        names = dem.limited_by[j].split(", ")  # every limit exceeded just above h
        assert set(names) <= set(limit_of), (az, names)
        for el, ok in ((h - 0.02, True), (h + 0.02, False)):
            one = dc.replace(d, study=dc.replace(d.study, az_deg=Range(az, az, 1.0), el_deg=Range(el, el, 1.0)))
            p = reference_demand(one, limit=False)
            assert bool(p.trackable[0, 0]) is ok, (az, el)
            for name in names:
                q, lim = limit_of[name]
                assert bool(getattr(p, q)[0, 0] <= lim) is ok, (az, el, name)


def test_pure_yaw_needs_no_inertial_torque():
    """Under pure yaw an earth-fixed target keeps the azimuth rotor inertially still: az'' = -yaw''
    cancels u_az.w' = yaw'', so the motor supplies exactly friction + the wind bound."""
    loads = {"azimuth": {"dry_friction_nm": 50.0, "wind_amplitude_nm": 60.0},
             "elevation": {"dry_friction_nm": 50.0, "wind_amplitude_nm": 60.0}}
    d = _design(ship={**STILL["ship"], "yaw": {"amplitude_deg": 5.0, "period_s": 15.0}}, loads=loads,
                study={**TUSHEV["study"], "duration_s": 20.0, "el_deg": {"start": 0, "stop": 75, "step": 25}})
    dem = reference_demand(d, limit=False)
    assert np.allclose(dem.az_torque, 110.0, rtol=1e-9)
    j_acc = dem.az_accel * (1600 * np.cos(np.radians(dem.el_deg)) ** 2 + 1371 * np.sin(np.radians(dem.el_deg)) ** 2)[:, None]
    assert np.all(j_acc > 20.0)  # yet J_az * |az''| alone would have been tens of N m
    assert np.allclose(dem.az_accel, math.radians(5.0) * (2 * math.pi / 15.0) ** 2, rtol=1e-6)


def test_single_target_torque_on_a_still_ship_is_j_times_accel_plus_loads():
    """No ship motion, a satellite pass: azimuth torque = d/dt(J_az(el) az') + F sgn(az') + b az'
    and elevation torque = J_el el'' + F sgn(el') + b el' + |imbalance F_g l cos(el)|, + wind."""
    d = _design(**STILL)
    name, l1, l2 = read_tle(ROOT / "designs" / "iss.tle", "ISS (ZARYA) 2019-366")
    t = np.arange(0.0, 300.0, 0.05)
    ref = reference(d, SatelliteTarget(l1, l2, "2020-01-02T08:25:00Z", t0_s=400.0), t)
    one = target_demand(d, ref)
    la, le = d.loads.azimuth, d.loads.elevation
    j = 1600 * np.cos(ref.el) ** 2 + 1371 * np.sin(ref.el) ** 2
    dj = (1371 - 1600) * np.sin(2 * ref.el) * ref.el_rate
    fac = np.interp(np.degrees(ref.az), la.nonuniformity_deg, la.nonuniformity_factor, period=360)

    def fric(rate, lo, f=1.0):
        vs = math.radians(lo.stribeck_speed_deg_s)
        return np.sign(rate) * f * (lo.dry_friction_nm + (lo.static_nm - lo.dry_friction_nm) * np.exp(-(rate / vs) ** 2)) + lo.viscous_nm_s_rad * rate

    tau_az = np.abs(j * ref.az_accel + dj * ref.az_rate + fric(ref.az_rate, la, fac)) + la.wind_amplitude_nm
    tau_el = (np.abs(200.0 * ref.el_accel + fric(ref.el_rate, le)) + le.imbalance_nm * np.abs(np.cos(ref.el))
              + le.wind_amplitude_nm)
    assert one.az_torque[0, 0] == pytest.approx(tau_az.max(), rel=1e-9)
    assert one.el_torque[0, 0] == pytest.approx(tau_el.max(), rel=1e-9)


def test_reference_axes_study_pure_roll_closed_form():
    """Pure roll, line of sight dead ahead at el e: the deck azimuth is -atan(sin(roll) tan e) and
    the elevation axis (-sin az, cos az, 0) picks up M_el = -J_el (-sin az) roll''; with fixed
    axes (az = 0) it would be zero."""
    a, period = math.radians(10.0), 12.0
    d = _design(ship={**STILL["ship"], "roll": {"amplitude_deg": 10.0, "period_s": period}},
                study={"az_deg": {"start": 90, "stop": 90, "step": 10}, "el_deg": {"start": 60, "stop": 70, "step": 10},
                       "axes": "reference", "rates": "euler", "duration_s": 12.0, "dt_s": 0.001})
    res = disturbance_study(d)  # azimuth_of = elevation_axis: LOS at 90 - 90 = 0 (dead ahead)
    t = np.arange(12001) * 0.001
    w = 2 * math.pi / period
    roll = a * np.sin(w * t)
    for i, e_deg in enumerate((60.0, 70.0)):
        e = math.radians(e_deg)
        az = -np.arctan(np.sin(roll) * math.tan(e))
        m_el = np.abs(200.0 * np.sin(az) * (-a * w * w * np.sin(w * t)))
        assert res.el_max[i, 0] == pytest.approx(m_el.max(), rel=1e-10)
        assert res.el_mean[i, 0] == pytest.approx(m_el.mean(), rel=1e-10)
        assert res.el_max[i, 0] > 1.0
        # azimuth: J_az(el_ref) |u_az . roll''| with u_az = z: zero for pure roll
        assert res.az_var_max[i, 0] == 0.0
    rolling = {**STILL["ship"], "roll": {"amplitude_deg": 10.0, "period_s": period}}
    fixed = disturbance_study(_design(ship=rolling, study={**TUSHEV["study"], "axes": "fixed", "duration_s": 12.0}))
    assert np.allclose(fixed.el_max[:, 9], 0.0, atol=1e-9)  # LOS ahead, fixed axes: no roll torque on EL


def test_reference_axes_study_small_motion_matches_fixed_axes():
    d = load_design(ROOT / "designs" / "tushev2015.toml")
    small = {k: {**TUSHEV["ship"][k], "amplitude_deg": 0.01} for k in ("roll", "pitch", "yaw")}
    st_ = {**TUSHEV["study"], "duration_s": 15.0, "el_deg": {"start": 0, "stop": 60, "step": 20}}
    fx = disturbance_study(_design(ship=small, study={**st_, "axes": "fixed"}))
    rf = disturbance_study(_design(ship=small, study={**st_, "axes": "reference"}))
    assert np.allclose(rf.az_var_max, fx.az_var_max, rtol=1e-3)
    assert np.allclose(rf.el_max, fx.el_max, rtol=5e-3)
    assert np.allclose(rf.az_const_max, fx.az_const_max, rtol=1e-12)
    assert d.study.axes == "fixed"


# ---------------------------------------------------------------------------------------
# the command
# ---------------------------------------------------------------------------------------
def test_reference_command_writes_the_contract(tmp_path, capsys):
    out = tmp_path / "r"
    assert cli.main(["reference", str(ROOT / "designs" / "tushev2015.toml"), "--out", str(out)]) == 0
    doc = json.loads((out / "reference.json").read_text())
    assert set(doc) == {"grid", "azimuth", "elevation", "trackable"}
    assert set(doc["grid"]) == {"az_deg", "el_deg"}
    for ax in ("azimuth", "elevation"):
        assert set(doc[ax]) == {"rate_max_deg_s", "accel_max_rad_s2", "torque_max_nm"}
        for v in doc[ax].values():
            assert np.asarray(v).shape == (16, 10)
    assert np.asarray(doc["trackable"]).shape == (16, 10) and all(all(r) for r in doc["trackable"])
    assert 0.30 <= round(min(doc["azimuth"]["accel_max_rad_s2"][-1]), 2) and max(doc["azimuth"]["accel_max_rad_s2"][-1]) <= 0.7
    lim = json.loads((out / "reference_limits.json").read_text())
    assert len(lim["highest_trackable_el_deg"]) == 10
    for f in reference_job.REFERENCE_GRID_FILES:
        assert (out / f).stat().st_size > 0
    text = capsys.readouterr().out
    assert "ship motion" in text and "dry friction" in text and "rad/s^2" in text
    # a second run refuses to overwrite; a bad design file is one line and exit 2
    assert cli.main(["reference", str(ROOT / "designs" / "tushev2015.toml"), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "designs" / "tushev2015.toml").read_text().replace("torque_max_nm = 1100.0", "torque_max_nm = -1"))
    assert cli.main(["reference", str(bad), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "torque_max_nm" in err and len(err.strip().splitlines()) == 1


def test_reference_command_single_satellite_target(tmp_path):
    out = tmp_path / "leo"
    assert cli.main(["reference", str(ROOT / "designs" / "leo_pass.toml"), "--out", str(out), "-q"]) == 0
    doc = json.loads((out / "reference.json").read_text())
    assert np.asarray(doc["azimuth"]["torque_max_nm"]).shape == (1, 1)
    assert 45.0 < doc["grid"]["el_deg"][0] < 70.0  # the pass culminates at ~58 deg
    assert doc["trackable"] == [[True]]
    assert (out / "reference_track.png").stat().st_size > 0


def test_leo_pass_design_motion_is_the_papers():
    d = load_design(ROOT / "designs" / "leo_pass.toml")
    m = from_design(d.ship)
    assert m.roll.amplitude[0] == pytest.approx(math.radians(10.0))
    assert d.target.kind == "satellite" and d.target.find_pass
