"""The sampled-data closed loop: exact discrete equivalents, integration convergence, backends.

Engine tests use a linear two-axis plant and a linear PID controller defined here, so that
the simulated response can be checked against python-control's discrete-time frequency
response of the same sampled-data loop: at the sample instants a ZOH-held torque through
``1/(J s^2 + b s)`` is exactly ``c2d(..., "zoh")``, and a torque interpolated linearly between
samples is exactly ``c2d(..., "foh")``.
"""

from __future__ import annotations

import casadi as ca
import control
import numpy as np
import pytest

from seadrive.sim.loop import LoopSpec
from seadrive.sim.rollout import rollout, rollout_python

FS = 2000.0
DT = 1.0 / FS
J = np.array([1600.0, 200.0])
B = np.array([5.0, 2.0])
BW = 2 * np.pi * np.array([15.0, 20.0])  # PID tuned from the bandwidth (rad/s)
KP = J * BW**2
KD = J * 2 * 0.8 * BW
KI = KP * BW / 8
SHIP_PERIODS = (12.0, 7.0, 15.0)  # Table I: roll, pitch, yaw


def linear_plant(friction: float = 0.0) -> tuple[ca.Function, ca.Function]:
    x = ca.SX.sym("x", 4)  # [az, el, az_rate, el_rate]
    u = ca.SX.sym("u", 2)
    w = ca.SX.sym("w", 2)  # disturbance torques on the loads (N m)
    tau_f = -friction * ca.tanh(x[2:] / 1e-3) if friction else 0
    f = ca.Function("f", [x, u, w], [ca.vertcat(x[2:], (u + w - B * x[2:] + tau_f) / J)])
    enc = ca.Function("enc", [x], [x[:2]])
    return f, enc


def pid() -> ca.Function:
    """u = kp e + kd (e - e_prev)/dt + I_{k+1}, I_{k+1} = I_k + ki dt e; e = ref - encoder."""
    c = ca.SX.sym("c", 4)  # [e_prev (2), I (2)]
    y = ca.SX.sym("y", 11)
    e = y[5:7] - y[0:2]
    i_next = c[2:] + KI * DT * e
    u = KP * e + KD * (e - c[:2]) / DT + i_next
    return ca.Function("pid", [c, y], [ca.vertcat(e, i_next), u])


def pid_tf() -> list[control.TransferFunction]:
    z = control.tf([1, 0], [1], dt=DT)
    return [KP[i] + KD[i] * (1 - 1 / z) / DT + KI[i] * DT / (1 - 1 / z) for i in range(2)]


def harmonic_fit(t, y, periods):
    cols = [np.ones_like(t)]
    for p in periods:
        cols += [np.sin(2 * np.pi * t / p), np.cos(2 * np.pi * t / p)]
    coef = np.linalg.lstsq(np.stack(cols, 1), y, rcond=None)[0]
    return np.hypot(coef[1::2], coef[2::2])


def test_steady_state_error_matches_the_closed_loop_frequency_response():
    """Reference on azimuth, ship-motion torque on elevation, at the Table I frequencies:
    the fitted steady-state amplitudes of the tracking error equal |S| and |G_d/(1+GC)|
    from python-control within 2 % (one sample of measurement delay included)."""
    f, enc = linear_plant()
    spec = LoopSpec(f, enc, pid(), dt=DT, substeps=4, delay_samples=1)
    n = int(60 * FS)
    t = np.arange(n + 1) * DT
    amps = np.array([0.02, 0.005, 0.01])  # rad of reference
    torques = np.array([30.0, 15.0, 20.0])  # N m of disturbance
    om = 2 * np.pi / np.array(SHIP_PERIODS)
    ref = (amps[:, None] * np.sin(np.outer(om, t))).sum(0)
    ref_d = (amps[:, None] * om[:, None] * np.cos(np.outer(om, t))).sum(0)
    dist = (torques[:, None] * np.sin(np.outer(om, t))).sum(0)
    w = np.stack([np.zeros_like(t), dist], 1)
    y_ext = np.zeros((n, 9))
    y_ext[:, 3] = ref[:-1]
    y_ext[:, 5] = ref_d[:-1]
    r = rollout(spec, np.zeros(4), np.zeros(4), w, y_ext)
    keep = r.t >= 20.0
    err_az = ref[:-1] - r.x[:, 0]
    err_el = -r.x[:, 1]

    zinv = control.tf([1], [1, 0], dt=DT)
    C = pid_tf()
    s = control.tf("s")
    G = [1 / (J[i] * s**2 + B[i] * s) for i in range(2)]
    g_zoh = [control.c2d(g, DT, "zoh") for g in G]
    g_foh = [control.c2d(g, DT, "foh") for g in G]
    # az: e = r - q, q = G C (r - z^-1 q)  ->  e/r = 1 - G C / (1 + z^-1 G C)
    e_az = 1 - control.feedback(g_zoh[0] * C[0], zinv)
    # el: q = G_d d - G C z^-1 q  ->  q/d = G_d / (1 + z^-1 G C)
    q_el = g_foh[1] * control.feedback(1, zinv * g_zoh[1] * C[1])
    want_az = amps * np.abs(e_az(np.exp(1j * om * DT)))
    want_el = torques * np.abs(q_el(np.exp(1j * om * DT)))
    got_az = harmonic_fit(r.t[keep], err_az[keep], SHIP_PERIODS)
    got_el = harmonic_fit(r.t[keep], err_el[keep], SHIP_PERIODS)
    np.testing.assert_allclose(got_az, want_az, rtol=0.02)
    np.testing.assert_allclose(got_el, want_el, rtol=0.02)
    # and much tighter than 2 % (measured: 4e-4): the sampled-data equivalence is exact up to
    # RK4 error and the finite fitting window
    np.testing.assert_allclose(got_az, want_az, rtol=1e-3)
    np.testing.assert_allclose(got_el, want_el, rtol=1e-3)


def _friction_run(substeps: int, backend: str = "auto", delay: int = 2, n: int = 40000):
    f, enc = linear_plant(friction=50.0)
    q = 2 * np.pi / 2**26
    spec = LoopSpec(
        f, enc, pid(), dt=DT, substeps=substeps, delay_samples=delay, encoder_step=(q, q),
        torque_limit=(2000.0, 600.0),
    )
    t = np.arange(n + 1) * DT
    om = 2 * np.pi / 12
    y_ext = np.zeros((n, 9))
    y_ext[:, 3] = 0.05 * np.sin(om * t[:-1])
    y_ext[:, 4] = 0.02 * np.sin(1.3 * om * t[:-1])
    y_ext[:, 5] = 0.05 * om * np.cos(om * t[:-1])
    y_ext[:, 6] = 0.02 * 1.3 * om * np.cos(1.3 * om * t[:-1])
    w = np.stack([20 * np.sin(3.0 * t), 10 * np.cos(5.0 * t)], 1)
    return spec, w, y_ext, rollout(spec, np.zeros(4), np.zeros(4), w, y_ext, backend=backend)


def test_halving_the_integration_step_changes_the_rms_error_by_under_one_percent():
    """With dry friction (smoothed at 1e-3 rad/s) and velocity reversals: RK4 at
    h = dt/4 = 125 us against h/2 and h/4."""
    rms = {}
    for sub in (4, 8, 16):
        _, _, y_ext, r = _friction_run(sub)
        e = y_ext[:, 3:5] - r.x[:, :2]
        rms[sub] = np.sqrt(np.mean(e[r.t > 5.0] ** 2))
    assert abs(rms[8] / rms[4] - 1) < 0.01
    assert abs(rms[16] / rms[8] - 1) < 0.01


def test_compiled_vm_and_python_backends_agree():
    spec, w, y_ext, rc = _friction_run(4, "c", n=6000)
    _, _, _, rv = _friction_run(4, "vm", n=6000)
    assert rc.backend == "c" and rv.backend == "vm"
    np.testing.assert_allclose(rv.x, rc.x, rtol=0, atol=1e-11)
    np.testing.assert_allclose(rv.u, rc.u, rtol=0, atol=1e-6)

    from seadrive.controllers.base import SymbolicController

    class Pid(SymbolicController):
        name = "pid"
        n_state = 4
        dt = DT

        def x0(self):
            return np.zeros(4)

        def symbolic(self):
            return pid()

    rp = rollout_python(spec, Pid(), np.zeros(4), w, y_ext)
    np.testing.assert_allclose(rp.x, rc.x, rtol=0, atol=1e-11)
    np.testing.assert_allclose(rp.u_cmd, rc.u_cmd, rtol=0, atol=1e-6)


def test_delay_line_and_saturation():
    """A controller that outputs its azimuth encoder reading shows the reading delayed by
    exactly ``delay_samples``; commands are clipped to the torque limit."""
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 2)
    w = ca.SX.sym("w", 2)
    f = ca.Function("f", [x, u, w], [ca.vertcat(w, 0, 0)])  # angles driven directly by w
    enc = ca.Function("enc", [x], [x[:2]])
    c = ca.SX.sym("c", 0)
    y = ca.SX.sym("y", 11)
    ctrl = ca.Function("echo", [c, y], [c, ca.vertcat(1e3 * y[0], 1e3 * y[1])])
    n = 200
    t = np.arange(n + 1) * DT
    wv = np.stack([np.ones_like(t), -np.ones_like(t)], 1)  # az = t, el = -t
    for m in (0, 3):
        spec = LoopSpec(f, enc, ctrl, dt=DT, substeps=2, delay_samples=m, torque_limit=(5e3, 1e9))
        r = rollout(spec, np.zeros(4), np.zeros(0), wv, np.zeros((n, 9)))
        seen = np.concatenate([np.zeros(m), r.x[: n - m, 0]])
        np.testing.assert_allclose(r.u_cmd[:, 0], 1e3 * seen, atol=1e-9)
        np.testing.assert_allclose(r.u[:, 0], np.minimum(1e3 * seen, 5e3), atol=1e-9)
        np.testing.assert_allclose(r.x[:, 1], -r.t, atol=1e-12)


def test_encoder_quantisation_is_rounding_to_counts():
    x = ca.SX.sym("x", 4)
    f = ca.Function("f", [x, ca.SX.sym("u", 2), ca.SX.sym("w", 2)], [ca.DM.zeros(4)])
    enc = ca.Function("enc", [x], [x[:2]])
    y = ca.SX.sym("y", 11)
    ctrl = ca.Function("echo", [ca.SX.sym("c", 0), y], [ca.SX(0, 1), y[:2]])
    bits = 12
    q = 2 * np.pi / 2**bits
    spec = LoopSpec(f, enc, ctrl, dt=DT, encoder_step=(q, q))
    x0 = np.array([0.30 * q, 2.7 * q, 0, 0])
    r = rollout(spec, x0, np.zeros(0), np.zeros((3, 2)), np.zeros((2, 9)))
    np.testing.assert_allclose(r.u_cmd[0], [0.0, 3 * q], atol=1e-15)


@pytest.mark.parametrize("bad", ["w", "y"])
def test_wrong_exogenous_shapes_are_refused(bad):
    from seadrive.config.errors import DesignError

    f, enc = linear_plant()
    spec = LoopSpec(f, enc, pid(), dt=DT)
    w = np.zeros((12 if bad == "w" else 11, 2))
    y = np.zeros((10, 8 if bad == "y" else 9))
    with pytest.raises(DesignError):
        rollout(spec, np.zeros(4), np.zeros(4), w, y)


# --------------------------------------------------------------------------------------
# the whole pipeline on the paper's design: real plant, reference and cascade controller
# --------------------------------------------------------------------------------------
import csv  # noqa: E402
import dataclasses as dc  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402

ARC = math.pi / 180 / 3600


def _short(design, duration=12.0, settle=2.0, **kw):
    return dc.replace(design, simulation=dc.replace(design.simulation, duration_s=duration, settle_s=settle, **kw))


@pytest.fixture(scope="module")
def cascade(tushev):
    from seadrive.controllers.registry import make_controller

    return make_controller(tushev, "cascade")


def test_still_ship_no_loads_an_offset_start_converges_to_the_target(tushev):
    """Ship motion, wind, imbalance, friction, gyro and INS errors off: the loop is linear. The
    axes start 100 arcsec off a fixed target on each axis: the error decays (to 1 % of its
    initial 141 arcsec within 0.6 s) and vanishes (< 1e-4 arcsec after 3 s). A loop that does
    not move keeps its 141 arcsec and fails."""
    from seadrive.analysis.limits import without
    from seadrive.config.schema import Ship
    from seadrive.sim.simulator import Simulator
    from seadrive.units import ARCSEC
    from seadrive.world.targets import FixedTarget

    d = _short(tushev, 3.5, 1.0)
    for term in ("wind", "imbalance", "sensor_noise", "friction"):
        d = without(d, term)
    d = dc.replace(d, ship=Ship())
    sim = Simulator(d, "cascade")
    sc = sim.scenario(FixedTarget(az=math.radians(30.0), el=math.radians(40.0)))
    ref = sc.ref
    off = 100 * ARCSEC
    x0 = sim.plant.x0(float(ref.az[0]) + off, float(ref.el[0]) - off, 0.0, 0.0)
    sim.controller.reset()
    ro = rollout(sim.spec, x0, np.asarray(sim.controller.x0(), float), sc.conditions.w, sc.y_ext,
                 fn=sim._fn, lib=sim._lib)
    err = np.hypot(ro.x[:, sim.plant.index("az")] - ref.az, ro.x[:, sim.plant.index("el")] - ref.el) / ARCSEC
    assert err[0] == pytest.approx(100 * math.sqrt(2), rel=1e-6)
    assert err[ro.t >= 0.6].max() < 0.01 * err[0]
    assert err[ro.t >= 3.0].max() < 1e-4
    assert np.max(np.abs(ro.u)) > 100.0  # it moved: the torque that pulled it in


def test_halving_the_integration_step_on_the_real_loop(tushev, cascade):
    """Nonlinear two-mass plant with Stribeck/stick-slip friction, current loop, cascade:
    RK4 at h = 250 us (the default, 2 sub-steps) against 125 us."""
    from seadrive.sim.simulator import Simulator

    d = _short(tushev, 20.0, 5.0)
    rms = [Simulator(d, cascade, substeps=k).run().errors.stats["los"].rms for k in (2, 4)]
    assert abs(rms[1] / rms[0] - 1) < 0.01


def _rot(roll, pitch, yaw):
    """R_nb = Rz(yaw) Ry(pitch) Rx(roll) for arrays: shape (n, 3, 3), written out here."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    o, z = np.ones_like(roll), np.zeros_like(roll)
    rx = np.stack([np.stack([o, z, z], -1), np.stack([z, cr, -sr], -1), np.stack([z, sr, cr], -1)], -2)
    ry = np.stack([np.stack([cp, z, sp], -1), np.stack([z, o, z], -1), np.stack([-sp, z, cp], -1)], -2)
    rz = np.stack([np.stack([cy, -sy, z], -1), np.stack([sy, cy, z], -1), np.stack([z, z, o], -1)], -2)
    return rz @ ry @ rx


def _dir(az, el):
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)], -1)


def _angle(u, v):
    return np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.sum(u * v, axis=-1))


def test_errors_recomputed_from_the_csv_equal_simulate_json(tushev, cascade, tmp_path):
    """simulate.json has exactly the specified keys; los and total_los recomputed from
    timeseries.csv by an independent formula agree with it to 0.01 arcsec."""
    from seadrive.jobs import simulate as sm

    d = _short(tushev)
    out = sm.job_single(d, tmp_path, controller=cascade, quiet=True, limits=False)
    doc = json.loads((tmp_path / "simulate.json").read_text())
    assert set(doc) == {"controller", "settle_s", "pointing_error_arcsec", "torque_peak_nm", "saturated_fraction", "goal"}
    assert set(doc["pointing_error_arcsec"]) == {"los", "total_los", "azimuth", "elevation"}
    for v in doc["pointing_error_arcsec"].values():
        assert set(v) == {"rms", "p95", "max"}
    assert set(doc["torque_peak_nm"]) == set(doc["saturated_fraction"]) == {"azimuth", "elevation"}
    with open(tmp_path / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    for col in ("t_s", "target_az_deg", "target_el_deg", "roll_deg", "pitch_deg", "yaw_deg", "ref_az_deg",
                "ref_el_deg", "az_deg", "el_deg", "torque_az_nm", "torque_el_nm"):
        assert col in head
    a = np.array([[float(x) if x else np.nan for x in r] for r in rows[1:]])  # tracker_x/y: empty without frames
    c = {k: a[:, i] for i, k in enumerate(head)}
    rad = {k: np.radians(v) for k, v in c.items() if k.endswith("_deg")}
    keep = c["t_s"] >= doc["settle_s"]
    assert d.mount.tilt_deg == 0 and d.mount.azimuth_offset_deg == 0  # deck frame = mount frame
    los = _angle(_dir(rad["ref_az_deg"], rad["ref_el_deg"]), _dir(rad["az_deg"], rad["el_deg"]))[keep] / ARC
    pointing_body = _dir(rad["az_deg"], rad["el_deg"])
    pointing_earth = np.einsum("nij,nj->ni", _rot(rad["roll_deg"], rad["pitch_deg"], rad["yaw_deg"]), pointing_body)
    tot = _angle(_dir(rad["target_az_deg"], rad["target_el_deg"]), pointing_earth)[keep] / ARC
    for name, e in (("los", los), ("total_los", tot)):
        want = doc["pointing_error_arcsec"][name]
        got = {"rms": np.sqrt(np.mean(e**2)), "p95": np.percentile(e, 95), "max": e.max()}
        for k in ("rms", "p95", "max"):
            assert got[k] == pytest.approx(want[k], abs=0.01), (name, k)
    assert out["result"].info["backend"] in ("c", "vm")


def test_perfect_attitude_sensor_makes_total_los_equal_los(tushev, cascade):
    """With a perfect INS the reference is the true target turned into the deck frame, so the
    two errors are the same angle: end-to-end check of earth_to_deck/deck_to_earth."""
    from seadrive.sim.simulator import Simulator

    d = _short(tushev, 8.0, 1.0)
    zero = {f.name: 0.0 for f in dc.fields(d.ins) if f.name.endswith("_arcsec")}
    d = dc.replace(d, ins=dc.replace(d.ins, **zero))
    sim = Simulator(d, cascade)
    r = sim.run()
    s = r.errors.series
    assert np.max(np.abs(s["total_los"] - s["los"])) / ARC < 0.01
    # a target at 400 km: heave, surge, sway and the lever arm move its line of sight
    from seadrive.world.targets import FixedTarget

    near = FixedTarget(az=math.radians(30.0), el=math.radians(50.0), range_m=4.0e5)
    rn = sim.run(near)
    sn = rn.errors.series
    assert np.max(np.abs(sn["total_los"] - sn["los"])) / ARC < 0.01
    far = sim.run(FixedTarget(az=math.radians(30.0), el=math.radians(50.0)))
    assert np.max(np.abs(np.rad2deg(rn.target_el - far.target_el))) * 3600 > 1.0  # 4 m of heave: ~2 arcsec
    # with the navigation-grade INS (0.01 deg RMS per axis) they differ by tens of arcsec
    r2 = Simulator(_short(tushev, 8.0, 1.0), cascade).run()
    s2 = r2.errors.series
    assert np.max(np.abs(s2["total_los"] - s2["los"])) / ARC > 10.0


def test_ins_error_has_the_design_rms_and_bias_and_is_seeded(tushev):
    """The first-order model ([ins] model = "first_order"; the datasheet model: tests/test_ins.py)."""
    import dataclasses

    from seadrive.world.ins import first_order_error as ins_error

    ins = dataclasses.replace(tushev.ins, model="first_order")
    errs = ins_error(ins, 60.0, seed=3)
    errs2 = ins_error(ins, 60.0, seed=3)
    errs3 = ins_error(ins, 60.0, seed=4)
    t = np.linspace(0, 4000, 400001)
    for h, bias, rms in zip(errs, (ins.roll_bias_arcsec, ins.pitch_bias_arcsec, ins.heading_bias_arcsec),
                            (ins.roll_noise_arcsec, ins.pitch_noise_arcsec, ins.heading_noise_arcsec), strict=True):
        x = h(t) / ARC
        assert h.offset / ARC == pytest.approx(bias)
        assert np.std(x) == pytest.approx(rms, rel=0.05)  # time average of the random part
    assert all(np.array_equal(a.phase, b.phase) for a, b in zip(errs, errs2, strict=True))
    assert not np.array_equal(errs[0].phase, errs3[0].phase)


def test_series_on_grid_equals_direct_evaluation():
    from seadrive.loads.wind import wind_torque
    from seadrive.world.ship import series_on_grid

    h = wind_torque(60.0, 0.1, 5)
    dt, n = 5e-4, 20011
    np.testing.assert_allclose(series_on_grid(h, dt, n), h(np.arange(n) * dt), rtol=0, atol=1e-10)


def test_grid_is_parallel_resumable_and_equals_single_runs(tushev, tmp_path):
    """A 2 x 2 grid on two processes; each point equals a single in-process run at that
    point; a second run finds every point stored and recomputes none."""
    from seadrive.config.schema import Range
    from seadrive.jobs.simulate import job_grid
    from seadrive.sim.simulator import Simulator
    from seadrive.world.targets import grid_point_target

    d = _short(tushev, 4.0, 1.0)
    d = dc.replace(d, study=dc.replace(d.study, az_deg=Range(0, 40, 40), el_deg=Range(30, 60, 30)))
    out = job_grid(d, tmp_path, controller="cascade", workers=2, quiet=True, limits=False)
    doc = out["doc"]
    assert doc["grid"]["az_deg"] == [0, 40] and doc["grid"]["el_deg"] == [30, 60]
    assert (tmp_path / "simulate_grid_los_rms.png").exists()
    sim = Simulator(d, "cascade")
    tgt, _ = grid_point_target(d, 40, 60)
    one = sim.run(tgt).errors.stats["los"]
    assert doc["pointing_error_arcsec"]["los"]["rms"][1][1] == pytest.approx(one.rms, rel=1e-12)
    assert doc["pointing_error_arcsec"]["los"]["max"][1][1] == pytest.approx(one.max, rel=1e-12)
    points = sorted((tmp_path / "simulate_grid_points").rglob("*.json"))
    assert len(points) == 4
    mtimes = [p.stat().st_mtime_ns for p in points]
    doc2 = job_grid(d, tmp_path, controller="cascade", workers=2, quiet=True, limits=False)["doc"]
    assert [p.stat().st_mtime_ns for p in points] == mtimes
    assert doc2["pointing_error_arcsec"] == doc["pointing_error_arcsec"]


def test_cli_simulate_writes_the_files_and_refuses_to_overwrite(tushev_path, tmp_path, capsys):
    from seadrive.cli import main

    text = tushev_path.read_text() + "\n[simulation]\nduration_s = 3.0\nsettle_s = 1.0\n"
    dfile = tmp_path / "short.toml"
    dfile.write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", str(dfile), "--out", str(out), "--quiet", "--no-limits"]) == 0
    for name in ("simulate.json", "timeseries.csv", "simulate_errors.png", "simulate_histogram.png",
                 "simulate_torque.png"):
        assert (out / name).exists()
    assert main(["simulate", str(dfile), "--out", str(out), "--quiet"]) == 2
    assert "--force" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text(tushev_path.read_text() + "\n[simulation]\nsettle_s = 100.0\n")
    assert main(["simulate", str(bad), "--out", str(tmp_path / "o2"), "--quiet"]) == 2
    assert "settle_s" in capsys.readouterr().err


def test_uniform_grid_sampling_equals_the_ship_module(tushev):
    from seadrive.world.ins import ins_error, measured_motion
    from seadrive.world.ship import _sample_uniform, from_design

    m = measured_motion(from_design(tushev.ship), ins_error(tushev.ins, 30.0, 1).slow)  # the analytic part
    t = 0.25 + np.arange(30001) * 1e-3
    a, b = _sample_uniform(m, t), m.sample(t)
    for name in ("euler", "euler_rate", "euler_accel", "position", "velocity", "acceleration"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-11)


def test_without_a_compiler_the_loop_falls_back_to_the_vm(monkeypatch):
    f, enc = linear_plant()
    spec = LoopSpec(f, enc, pid(), dt=DT, substeps=1)
    n = 400
    w = np.zeros((n + 1, 2))
    y = np.zeros((n, 9))
    y[:, 3] = 1e-3
    ref = rollout(spec, np.zeros(4), np.zeros(4), w, y, backend="vm")
    monkeypatch.setenv("CC", "no-such-compiler-seadrive")
    with pytest.warns(RuntimeWarning, match="falling back"):
        r = rollout(spec, np.zeros(4), np.zeros(4), w, y, backend="auto")
    assert r.backend == "vm"
    np.testing.assert_array_equal(r.x, ref.x)
    with pytest.raises(RuntimeError, match="no C compiler"):
        rollout(spec, np.zeros(4), np.zeros(4), w, y, backend="c")


def test_a_drive_too_weak_for_the_target_exits_2_with_one_line_and_keeps_the_results(tmp_path):
    """A drive too weak for the target is bad input — but the run is not lost."""
    from pathlib import Path

    from seadrive.cli import main

    base = Path(__file__).resolve().parents[1] / "designs" / "tushev2015.toml"
    p = tmp_path / "weak.toml"
    p.write_text(
        f'[design]\nbase = "{base}"\n[drive.azimuth]\ntorque_max_nm = 20.0\n'
        "[simulation]\nduration_s = 3.0\nsettle_s = 1.0\n"
    )
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(["simulate", str(p), "--out", str(tmp_path / "o"), "--quiet", "--no-limits"])
    assert rc == 2
    msg = err.getvalue()
    assert msg.count("\n") == 1 and str(p) in msg and "[drive.azimuth] torque_max_nm = 20" in msg
    doc = json.loads((tmp_path / "o" / "simulate.json").read_text())
    assert doc["saturated_fraction"]["azimuth"] > 0.05
    rc = main(["simulate", str(p), "--out", str(tmp_path / "o"), "--quiet", "--no-limits", "--force",
               "--allow-saturation"])
    assert rc == 0


# --------------------------------------------------------------------------------------
# Python-stepped controllers (MPC): the plant advanced over held torques in one call
# --------------------------------------------------------------------------------------
def _held(ctl):
    """The controller with the hold rule of a controller that solves every ``decim``-th sample
    and holds the torque in between unless in fallback (as the MPCs do), unless it states
    its own :meth:`hold_periods`."""
    from seadrive.controllers.base import Controller

    if type(ctl).hold_periods is not Controller.hold_periods:
        return ctl

    class Held(type(ctl)):
        def hold_periods(self):
            if self._in_fallback and self.fallback is not None:
                return 1
            return self.decim - (self._k - 1) % self.decim

    ctl.__class__ = Held
    return ctl


@pytest.fixture(scope="module")
def mpc_sim(tushev_path):
    from seadrive.config.loader import load_design
    from seadrive.controllers.registry import make_controller
    from seadrive.sim.simulator import Simulator

    d = _short(load_design(tushev_path.parent / "tushev2015_mpc.toml"), 1.0, 0.5)
    return Simulator(d, _held(make_controller(d, "mpc")))


def test_held_torque_fast_path_equals_sample_by_sample_for_the_mpc(mpc_sim):
    """The MPC (500 Hz, held over 4 drive periods) on the real plant: advancing the plant over
    each held torque in one call (compiled driver, and mapaccum in the CasADi VM) gives the
    sample-by-sample time series bit for bit, with a quarter of the plant calls. Each run
    starts from the same never-run controller (a fork of this process)."""
    from seadrive.analysis.grid import _in_fork
    from seadrive.sim.rollout import rollout_python
    from seadrive.world.targets import _single_target

    sim = mpc_sim
    assert sim.controller.decim == 4 and sim._lib is not None
    tgt, _ = _single_target(sim.design)
    inp = sim.scenario(tgt).as_dict()
    ref = inp["ref"]
    x0 = sim.plant.x0(float(ref.az[0]), float(ref.el[0]), float(ref.az_rate[0]), float(ref.el_rate[0]))

    def run(**kw):
        ro = rollout_python(sim.spec, sim.controller, x0, inp["w"], inp["y_ext"], **kw)
        return ro, sim.controller.stats.solves, sim.controller.stats.fallback

    slow, n_solves, n_fb = _in_fork(lambda: run(hold=False))
    n = slow.t.size
    assert n == 2000 and n_solves == 500 and slow.info["plant_calls"] == n
    for lib in (sim._lib, None):
        fast, s2, fb2 = _in_fork(lambda: run(lib=lib))  # noqa: B023 (called at once)
        assert fast.backend == ("python+c" if lib is not None else "python+vm")
        assert (s2, fb2) == (n_solves, n_fb)
        assert fast.info["plant_calls"] <= n // 4 + n_fb and fast.info["broken_holds"] == 0
        for name in ("x", "u", "u_cmd", "x_end"):
            np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=1e-12, atol=0)
    # the run is not trivial: the MPC tracks the moving reference (< 10 arcsec on both axes)
    ia, ie = sim.plant.index("az"), sim.plant.index("el")
    assert np.max(np.abs(slow.x[:, ia] - ref.az)) < 10 * ARC and np.max(np.abs(slow.x[:, ie] - ref.el)) < 10 * ARC
    assert np.ptp(ref.az) > 100 * ARC


def test_a_broken_hold_promise_costs_time_not_results(tushev, cascade):
    """A controller that promises 5 held periods but changes its torque at every sample (the
    cascade stepped from Python): the fast path notices each broken promise, advances the
    plant again from there and gives the sample-by-sample result."""
    from seadrive.controllers.base import Controller
    from seadrive.sim.rollout import rollout_python
    from seadrive.sim.simulator import Simulator
    from seadrive.world.targets import _single_target

    class Liar(Controller):
        name = "liar"
        dt = cascade.dt

        def reset(self):
            cascade.reset()

        def step(self, m):
            return cascade.step(m)

        def hold_periods(self):
            return 5

    d = _short(tushev, 0.2, 0.1)
    sim = Simulator(d, Liar())
    tgt, _ = _single_target(d)
    inp = sim.scenario(tgt).as_dict()
    ref = inp["ref"]
    x0 = sim.plant.x0(float(ref.az[0]), float(ref.el[0]), float(ref.az_rate[0]), float(ref.el_rate[0]))
    slow = rollout_python(sim.spec, sim.controller, x0, inp["w"], inp["y_ext"], hold=False)
    fast = rollout_python(sim.spec, sim.controller, x0, inp["w"], inp["y_ext"], lib=sim._lib)
    assert fast.info["broken_holds"] > 0.9 * slow.t.size  # torque changes at (nearly) every sample
    for name in ("x", "u", "u_cmd", "x_end"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=1e-12, atol=0)


def test_grid_with_a_python_stepped_controller_equals_single_runs(mpc_sim, tmp_path):
    """`--grid` with the MPC: three points on two processes (one runs two); each point equals a
    single run of a never-run controller (the worker runs every point from a pristine
    controller, so the result does not depend on which points a process ran before)."""
    from seadrive.analysis.grid import _in_fork, _point_doc, run_grid
    from seadrive.config.schema import Range

    d = mpc_sim.design
    d = dc.replace(d, study=dc.replace(d.study, az_deg=Range(0, 80, 40), el_deg=Range(30, 30, 30)))
    doc = run_grid(d, tmp_path, controller="mpc", workers=2, quiet=True).to_dict()
    assert doc["controller"] == "mpc"
    pts = {json.loads(p.read_text())["az_deg"]: json.loads(p.read_text())
           for p in (tmp_path / "simulate_grid_points").rglob("*.json")}
    assert sorted(pts) == [0, 40, 80] and all(p["controller_stats"]["solves"] == 500 for p in pts.values())
    for j, az in enumerate((0, 40, 80)):
        one = _in_fork(_point_doc, mpc_sim, az, 30)["pointing_error_arcsec"]["los"]
        assert doc["pointing_error_arcsec"]["los"]["rms"][0][j] == pytest.approx(one["rms"], rel=1e-12)
        assert doc["pointing_error_arcsec"]["los"]["max"][0][j] == pytest.approx(one["max"], rel=1e-12)


def test_a_synthesised_controller_is_read_back_from_the_cache(tushev, monkeypatch, tmp_path):
    """The cascade synthesised once is kept: a second simulator of the same design reads it
    back without synthesising (make_controller is not called) and compiles the same loop; a
    changed design synthesises again."""
    import seadrive.controllers.registry as controllers
    from seadrive.sim.simulator import Simulator, cached_controller

    monkeypatch.setenv("SEADRIVE_CACHE", str(tmp_path))
    d = _short(tushev, 0.2, 0.1)
    first = Simulator(d, "cascade")
    assert len(list(tmp_path.glob("controller_*.pkl"))) == 1

    def refuse(*a, **k):
        raise AssertionError("synthesised again")

    monkeypatch.setattr(controllers, "make_controller", refuse)
    again = Simulator(d, "cascade")
    assert again.controller is not first.controller
    assert again._fn.serialize() == first._fn.serialize() and again._lib is first._lib
    calls = []

    def counting(*a):
        calls.append(a)
        return first.controller  # a stand-in: what is checked is that the synthesis is asked for

    monkeypatch.setattr(controllers, "make_controller", counting)
    other = dc.replace(d, drive=dc.replace(d.drive, azimuth=dc.replace(d.drive.azimuth, delay_s=0.0)))
    cached_controller(other, "cascade")
    assert len(calls) == 1 and len(list(tmp_path.glob("controller_*.pkl"))) == 2


def test_grid_points_of_other_code_are_not_reused(tushev, tmp_path, monkeypatch):
    """The key of a stored grid point covers the closed loop's source: the same design with
    one line of seadrive.plant changed gets another key (its points are recomputed, not
    resumed), the unchanged code the same key."""
    import shutil
    from pathlib import Path

    from seadrive.analysis import grid as simulate

    pkg = Path(simulate.__file__).resolve().parents[1]
    copy = tmp_path / "seadrive"
    shutil.copytree(pkg, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(simulate, "__file__", str(copy / "analysis" / "grid.py"))
    k0 = simulate._design_key(tushev, "cascade", True)
    assert simulate._design_key(tushev, "cascade", True) == k0
    with open(copy / "plant" / "nonlinear.py", "a") as f:
        f.write("\n# an edit\n")
    assert simulate._design_key(tushev, "cascade", True) != k0


def test_limiting_term_study_is_the_runs_without_each_term(tushev, tmp_path, capsys):
    """``simulate_limits.json``: each term's row is the run of the design without that term
    (:func:`seadrive.analysis.limits.without`), its reduction factor the baseline's error over
    that run's, and the limiting term the one whose removal reduces the error most."""
    import json

    import seadrive as sd
    from seadrive.analysis.limits import without
    from seadrive.jobs.simulate import job_limits

    d = _short(tushev, duration=3.0, settle=1.0)
    out = job_limits(d, tmp_path, controller="cascade", terms=("wind", "resonance"), workers=2)
    doc = json.loads((tmp_path / "simulate_limits.json").read_text())
    assert doc == json.loads(json.dumps(out["doc"]))
    base = sd.Simulator(d, "cascade").run().errors.stats["los"]
    assert doc["baseline"]["los_rms_arcsec"] == pytest.approx(base.rms, rel=1e-12)
    for term in ("wind", "resonance"):
        st = sd.Simulator(without(d, term), "cascade").run().errors.stats["los"]
        row = doc["without"][term]
        assert row["los_rms_arcsec"] == pytest.approx(st.rms, rel=1e-12)
        assert row["rms_reduction_factor"] == pytest.approx(base.rms / st.rms, rel=1e-12)
    f = {t: doc["without"][t]["rms_reduction_factor"] for t in ("wind", "resonance")}
    assert doc["limiting_term_rms"] == max(f, key=f.get)
    assert f"limiting term: {doc['limiting_term_rms']} (RMS)" in capsys.readouterr().out
