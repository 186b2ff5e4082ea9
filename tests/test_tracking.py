"""The camera and the outer loop in the closed loop (seadrive.sim.tracking): the compiled loop
and the Python-stepped one are the same law; the on-sky truths of the specification."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest

import seadrive as sd
from seadrive.sim.codegen import compile_hold
from seadrive.sim.rollout import rollout_python
from seadrive.sim.simulator import Simulator
from seadrive.sim.tracking import PythonTracker, estimator_inputs, tracked_rollout
from seadrive.units import ARCSEC

DESIGN = "designs/tushev2015_tracker.toml"


@pytest.fixture(scope="module")
def base():
    d = sd.load_design(DESIGN)
    d = dc.replace(d, simulation=dc.replace(d.simulation, duration_s=4.0, settle_s=1.0))
    return d, Simulator(d)


def test_compiled_and_python_stepped_tracker_agree(base):
    """The same cascade through the compiled tracked loop and through rollout_python with the
    PythonTracker: the same frames and flags, the same axis angles and corrections to 0.01 arcsec
    (centroid noise on, a dropout probability so that every branch of the estimator runs; the
    two differ by rounding, which now and then moves a quantised encoder reading by one count,
    2e-8 rad, so they part at the 1e-3 arcsec level)."""
    d0, _ = base
    d = dc.replace(d0, tracker=dc.replace(d0.tracker, dropout_probability=0.3, seed=4))
    sim = Simulator(d)
    sc = sim.scenario()
    c = sc.conditions
    ref = sc.ref
    x0 = sim.plant.x0(float(ref.az[0]), float(ref.el[0]), float(ref.az_rate[0]), float(ref.el_rate[0]))
    u = sc.true_direction()
    cam_ex = sim.tracker.camera.exogenous(c.n)
    est = estimator_inputs(sc, sim.tracker, cam_ex)
    sim.controller.reset()
    ro, track = tracked_rollout(sim.spec, sim.tracker, x0, sim.controller.x0(), c.w, sc.y_ext, u, cam_ex, est,
                                fn=sim._fn, lib=sim._lib)
    y = sc.y_ext.copy()
    pt = PythonTracker(sim.tracker, y, u, cam_ex, est)
    rp = rollout_python(sim.spec, sim.controller, x0, c.w, y, lib=compile_hold(sim.spec), outer=pt, hold=True)
    assert track[:, 4].sum() > 100 and 0 < track[:, 5].sum() < track[:, 4].sum()  # frames, some dropped
    ia, ie = sim.plant.index("az"), sim.plant.index("el")
    assert np.abs(rp.x[:, [ia, ie]] - ro.x[:, [ia, ie]]).max() < 0.01 * ARCSEC
    assert np.abs(pt.out[:, :2] - track[:, :2]).max() < 0.01 * ARCSEC
    assert np.array_equal(pt.out[:, 4:], track[:, 4:])


def _variant(d, **kw):
    return dc.replace(d, **kw)


def _perfect_ins(ins):
    return dc.replace(ins, **{f.name: 0.0 for f in dc.fields(ins) if f.name.endswith("_arcsec")}, arw_deg_rthr=0.0)


def _seen_through_the_outer_loop(run, sim) -> float:
    """The on-sky RMS (arcsec, after settle_s) that a run's drive error (``run``: no camera, a
    perfect INS; image axes: the azimuth error on the sky and the elevation error) becomes under
    ``sim``'s outer loop, by the closed form: each axis filtered by the loop's sensitivity
    ``S = 1/(1 + L)`` at the drive rate, ``L = g z^F/(z^F - 1) H T B z^-L / F`` (``T`` the drive's
    closed loop at the target's elevation, ``H`` the frame's hold, ``B`` the exposure average:
    the camera-rate loop of seadrive.controllers.outer without its aliases, which matter only
    where S is 1), applied by FFT to the whole record."""
    from seadrive.controllers.outer import inner_loops

    cam, g = sim.tracker.camera, sim.tracker.gain
    inner, _ = inner_loops(sim.controller, sim.design)
    el = float(np.degrees(np.median(run.target_el)))
    n = run.t.size
    z = np.exp(1j * 2 * np.pi * np.fft.rfftfreq(n))
    z[0] = np.exp(1e-9j)

    def fir(m):  # sum_{i<m} z^-i
        return (1.0 - z ** (-m)) / (1.0 - 1.0 / z)

    keep = run.t >= run.settle_s
    ms = 0.0
    for axis, key in (("x", "azimuth"), ("y", "elevation")):
        t_z = min(inner[axis], key=lambda lp: abs(lp.el_deg - el)).response(z)
        q = fir(cam.frame) * t_z * fir(cam.exposure) / cam.exposure * z ** (-cam.latency)
        zf = z**cam.frame
        s = 1.0 / (1.0 + g * zf / (zf - 1.0) * q / cam.frame)
        e = np.fft.irfft(np.fft.rfft(run.errors.series[key]) * s, n)
        ms += float(np.mean(e[keep] ** 2))
    return float(np.sqrt(ms)) / ARCSEC


def test_perfect_camera_removes_the_ins_error(base):
    """Truth: a perfect camera (no noise, no latency, a one-sample exposure, which allows a 1 Hz
    outer loop) removes the INS's error: with the navigation-grade INS (70 arcsec on the sky
    without the camera) the on-sky error equals, to 0.01 arcsec RMS after the estimator's
    acquisition (20 s), (a) the on-sky error with a perfect INS and the same camera loop
    (measured: 0.003) and (b) the drive error of a perfect-INS run without the camera seen
    through the outer loop's sensitivity, by the closed form (measured: 0.002). The camera loop
    acts on everything it sees, the drive's own error in its band too: the drive error itself
    (0.84 arcsec) is not the on-sky error (1.00 at 1 Hz, 0.88 at 0.2 Hz, each matched by the
    closed form to 1e-3). The maximum, one sample, to 0.1 (measured 0.03)."""
    d0, sim0 = base
    d = dc.replace(d0, simulation=dc.replace(d0.simulation, duration_s=60.0, settle_s=20.0),
                   tracker=dc.replace(d0.tracker, noise_arcsec=0.0, latency_s=0.0, exposure_s=0.0005, bandwidth_hz=1.0))
    sim = Simulator(d, sim0.controller)
    real = sim.run()
    perfect = Simulator(dc.replace(d, ins=_perfect_ins(d.ins)), sim0.controller).run()
    drive = Simulator(dc.replace(d, ins=_perfect_ins(d.ins), tracker=None), sim0.controller).run()
    a, b = real.errors.stats["total_los"], perfect.errors.stats["total_los"]
    assert abs(a.rms - b.rms) < 0.01 and abs(a.max - b.max) < 0.1
    predicted = _seen_through_the_outer_loop(drive, sim)
    assert abs(a.rms - predicted) < 0.01
    assert abs(predicted - drive.errors.stats["los"].rms) > 0.1  # the loop's action on the drive error is counted
    untracked = Simulator(dc.replace(d, tracker=None), sim0.controller).run()
    assert untracked.errors.stats["total_los"].rms > 30.0


def test_the_cached_outer_loop_predicts_this_designs_noise(base):
    """The outer loop is cached without the centroid noise (the loop does not depend on it); its
    predicted noise is this design's: linear in the noise, zero without it, whichever design
    stored the cache entry."""
    from seadrive.sim.simulator import cached_outer_loop

    d0, sim0 = base
    rms = [cached_outer_loop(dc.replace(d0, tracker=dc.replace(d0.tracker, noise_arcsec=s)), sim0.controller)
           ["design"]["noise_rms_arcsec"] for s in (0.0, 0.3, 0.6)]
    assert rms[0] == 0.0 and rms[1] > 0.0 and rms[2] == pytest.approx(2.0 * rms[1], rel=1e-12)


def test_camera_noise_alone_matches_the_noise_bandwidth(base):
    """Truth: on a still ship with no loads and a perfect INS, the on-sky error is the camera's
    centroid noise through the outer loop: its RMS is the closed loop's predicted noise gain
    (seadrive.controllers.outer, both image axes) to 10 %."""
    from seadrive.config.schema import Loads, Ship

    d0, sim0 = base
    zero_loads = dc.replace(Loads(), azimuth=dc.replace(d0.loads.azimuth, dry_friction_nm=0.0, static_friction_nm=None,
                                                            wind_amplitude_nm=0.0, imbalance_nm=0.0),
                            elevation=dc.replace(d0.loads.elevation, dry_friction_nm=0.0, static_friction_nm=None,
                                                 wind_amplitude_nm=0.0, imbalance_nm=0.0))
    d = dc.replace(d0, ship=dc.replace(Ship(), heading_deg=d0.ship.heading_deg), loads=zero_loads,
                   ins=_perfect_ins(d0.ins), simulation=dc.replace(d0.simulation, duration_s=130.0, settle_s=10.0),
                   tracker=dc.replace(d0.tracker, noise_arcsec=5.0, bandwidth_hz=1.0))
    sim = Simulator(d, sim0.controller)
    r = sim.run()
    pred = sim.outer["design"]["noise_rms_arcsec"]
    assert r.errors.stats["total_los"].rms / pred == pytest.approx(1.0, rel=0.10)
    quiet = Simulator(dc.replace(d, tracker=dc.replace(d.tracker, noise_arcsec=0.0)), sim0.controller).run()
    assert quiet.errors.stats["total_los"].rms < 0.1 * pred  # what is left without the noise


def test_a_target_out_of_the_field_is_lost_counted_and_reacquired(base):
    """The target jumps 400 arcsec (outside the 300 arcsec field) for 0.5 s: the frames of that
    time are lost, the outer loop falls back to the INS pointing (correction zero), and the target
    is reacquired when it is back; one loss, one reacquisition, time-stamped."""
    from seadrive.geometry import unit_vector

    d0, sim0 = base
    sc = sim0.scenario()
    u = sc.true_direction().copy()
    k0, k1 = 4000, 5000  # 2.0 .. 2.5 s
    ang = np.arctan2(u[k0:k1, 1], u[k0:k1, 0]), np.arctan2(-u[k0:k1, 2], np.hypot(u[k0:k1, 0], u[k0:k1, 1]))
    u[k0:k1] = unit_vector(ang[0], ang[1] + 400 * ARCSEC).T
    sc._u = u
    r = sim0.run(scenario=sc)
    ts = r.tracker_summary()
    assert ts["losses"] == 1 and ts["reacquisitions"] == 1
    (lost, back) = ts["events"]
    cam = sim0.tracker.camera
    delay = (cam.latency + cam.exposure) * cam.dt
    assert lost["event"] == "lost" and 2.0 <= lost["t_s"] <= 2.0 + delay + cam.frame * cam.dt
    assert back["event"] == "reacquired" and 2.5 <= back["t_s"] <= 2.5 + delay + cam.frame * cam.dt
    during = (r.t > lost["t_s"]) & (r.t < back["t_s"])
    assert np.all(r.correction[:, during] == 0.0)


def test_samples_outside_the_elevation_limit_are_left_out(base):
    """[mount] elevation_min_deg above part of the target's deck elevation: those samples are
    counted, reported and left out of the statistics; a limit above it for the whole run is
    refused with one clear error."""
    d0, sim0 = base
    sc = sim0.scenario()
    el_deck = np.degrees(np.arcsin(-sc.true_direction()[:, 2]))
    cut = float(np.median(el_deck))
    d = dc.replace(d0, mount=dc.replace(d0.mount, elevation_min_deg=cut))
    sim = Simulator(d, sim0.controller)
    r = sim.run()
    vis = r.to_dict()["visibility"]
    below = int(np.sum(el_deck < cut))
    assert vis["excluded_samples"] == below and vis["reasons"]["below_elevation_min"] == below
    keep = (r.t >= r.settle_s) & (el_deck >= cut)
    los = r.errors.series["los"][keep] / ARCSEC
    assert r.errors.stats["los"].rms == pytest.approx(float(np.sqrt(np.mean(los**2))), rel=1e-12)
    high = dc.replace(d0, mount=dc.replace(d0.mount, elevation_min_deg=float(el_deck.max()) + 1.0))
    with pytest.raises(sd.DesignError, match="whole run"):
        Simulator(high, sim0.controller).run()


def test_a_satellite_pass_ends_at_the_horizon():
    """A satellite tracked from a time inside its pass runs, by default, until it sets below
    min_elevation_deg: its elevation at the end of the run is that limit (and the run ends when
    the found pass ends); a start below it is refused."""
    import math
    from datetime import UTC, datetime, timedelta

    from seadrive.config.loader import parse_design, read_design_tables
    from seadrive.world.targets import from_design

    table = read_design_tables("designs/leo_pass.toml")[0]
    table["ship"] = {**table["ship"], "speed_m_s": 0.0}  # the ship starts at [ship]'s position at utc: keep it there
    d = parse_design(table, "designs/leo_pass.toml")
    sat, pass_s, _dt = from_design(d)  # find_pass: t = 0 at the rise above 10 deg
    rise_utc = datetime.fromisoformat(d.target.utc.replace("Z", "+00:00")) + timedelta(seconds=sat.t0_s)
    start = (rise_utc + timedelta(seconds=120.0)).astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
    table["target"] = {**table["target"], "find_pass": False, "utc": start}
    d2 = parse_design(table, "designs/leo_pass.toml")
    sat2, dur, _ = from_design(d2)
    assert dur == pytest.approx(pass_s - 120.0, abs=0.05)
    los = sat2.track(np.array([dur]), d2.ship).los
    assert math.degrees(math.atan2(-los[2, 0], math.hypot(los[0, 0], los[1, 0]))) == pytest.approx(10.0, abs=0.01)
    late = (rise_utc + timedelta(seconds=pass_s + 60.0)).astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
    table["target"] = {**table["target"], "utc": late}
    with pytest.raises(sd.DesignError, match="below min_elevation_deg"):
        from_design(parse_design(table, "designs/leo_pass.toml"))


def test_timeseries_csv_recomputes_both_errors_with_the_camera(base):
    """timeseries.csv with the camera: the drive's los from ref + correction and the on-sky
    total_los from the target, the true attitude and the axes (the existing columns keep their
    meaning), equal to the run's, to 1e-6 arcsec; the centroid columns are empty without a frame."""
    import csv
    import io

    from seadrive.geometry import unit_vector
    from seadrive.sim.metrics import total_los_error

    _d0, sim0 = base
    r = sim0.run()
    rows = list(csv.reader(io.StringIO(r.timeseries_csv())))
    head = rows[0]
    for col in ("tracker_x_arcsec", "tracker_y_arcsec", "tracker_valid", "correction_az_deg", "correction_el_deg"):
        assert col in head
    cols = {k: [row[i] for row in rows[1:]] for i, k in enumerate(head)}
    valid = np.array(cols["tracker_valid"], float) > 0.5
    assert valid.sum() == r.tracker_summary()["valid"]
    assert all(x == "" for x, v in zip(cols["tracker_x_arcsec"], valid, strict=True) if not v)
    num = {k: np.radians(np.array(v, float)) for k, v in cols.items() if k.endswith("_deg")}
    keep = np.array(cols["t_s"], float) >= r.settle_s
    ref = unit_vector(num["ref_az_deg"] + num["correction_az_deg"], num["ref_el_deg"] + num["correction_el_deg"])
    act = unit_vector(num["az_deg"], num["el_deg"])
    los = np.arctan2(np.linalg.norm(np.cross(ref.T, act.T), axis=1), np.sum(ref * act, axis=0))[keep] / ARCSEC
    assert float(np.sqrt(np.mean(los**2))) == pytest.approx(r.errors.stats["los"].rms, abs=1e-6)
    euler = np.stack([num["roll_deg"], num["pitch_deg"], num["yaw_deg"]])
    tot = total_los_error(num["target_az_deg"], num["target_el_deg"], num["az_deg"], num["el_deg"], euler,
                          sim0.design.mount)[keep] / ARCSEC
    assert float(np.sqrt(np.mean(tot**2))) == pytest.approx(r.errors.stats["total_los"].rms, abs=1e-6)
