"""Tests of ``seadrive export --controller lqg`` (seadrive.controllers.export.lqg).

Truths checked: the exported C is the LQG (its replay of the default closed-loop run, 120 000
drive samples, reproduces the simulator's torques to 1e-9 N m; it equals the CasADi update on
random inputs that saturate the torque, lie between and beyond the schedule's grid points and
reverse the reference rate); the equations EXPORT.md states, evaluated in numpy from
``schedule.csv`` and ``controller.json`` alone, give the recorded torques; it is strict C99
with libm only and no globals; the software-in-the-loop closed loop equals the native LQG run;
``controller.mat``'s state spaces closed with the plant of their elevation have the margins
the LQG's synthesis reports at the plant input, and are the LQG's K(z) (its closed form); the
command takes ``--controller lqg``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess

import control
import numpy as np
import pytest

from seadrive.controllers.cascade import loops as lp
from seadrive.controllers.cascade import synthesis as sy

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None or shutil.which("make") is None,
                                reason="needs a C compiler and make")

N_DEFAULT = 120_000  # the default run: 60 s at 2 kHz
DURATION_S = 2.0  # the export's own record here (the C does not depend on it)


@pytest.fixture(scope="module")
def exported(tmp_path_factory, tushev):
    """The LQG exported with a short record (built and replayed by :func:`built`)."""
    from seadrive.jobs.export import job_export

    folder = tmp_path_factory.mktemp("export_lqg") / "tushev2015"
    return job_export(tushev, folder, controller="lqg", duration_s=DURATION_S, quiet=True, check_c=False)


@pytest.fixture(scope="module")
def built(exported, tmp_path_factory):
    """A copy of the export built with its own Makefile (the strict flags)."""
    dst = tmp_path_factory.mktemp("build_lqg") / "build"
    shutil.copytree(exported["folder"], dst)
    r = subprocess.run(["make", "-s"], cwd=dst, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return dst


@pytest.fixture(scope="module")
def compiled(exported):
    """The export's C as the simulator's controller (ctypes)."""
    from seadrive.controllers.export.sil import ExportedController

    return ExportedController(exported["folder"])


def _replay(folder, csv="replay.csv"):
    r = subprocess.run(["./replay", csv], cwd=folder, capture_output=True, text=True)
    return r.returncode, dict(kv.split("=") for kv in r.stdout.split())


def _default_record(design, ctl):
    """The design's default run with the LQG (seadrive simulate's single run, 60 s): the
    controller's inputs and torques at every drive sample, formed by ``seadrive export``'s own
    recording."""
    from seadrive.jobs.export import _record

    res, Y, U, _note = _record(design, ctl, None)
    return res.t, Y, U


def test_replay_of_the_default_run_and_can_fail(exported, built, tushev):
    """The exported C over the default run's 120 000 samples: the simulator's torques to 1e-9 N m."""
    from seadrive.controllers.export import replay

    rc, out = _replay(built)  # the export's own (short) record
    assert rc == 0 and int(out["samples"]) == int(round(DURATION_S * 2000))
    t, Y, U = _default_record(tushev, exported["controller"])
    assert t.size == N_DEFAULT
    (built / "default.csv").write_text(replay.replay_csv(t, Y, U, tolerance_nm=1e-9, header=["the default run"]))
    rc, out = _replay(built, "default.csv")
    assert rc == 0 and int(out["samples"]) == N_DEFAULT
    assert float(out["max_abs_error_nm"]) <= 1e-9
    # the check can fail: one recorded elevation torque moved by 1e-6 N m
    U[N_DEFAULT // 3, 1] += 1e-6
    (built / "bad.csv").write_text(replay.replay_csv(t, Y, U, tolerance_nm=1e-9, header=["one torque moved"]))
    rc, out = _replay(built, "bad.csv")
    assert rc == 1 and float(out["max_abs_error_nm"]) == pytest.approx(1e-6, rel=1e-3)


def test_c_equals_the_update_off_the_record(exported, compiled):
    """Random inputs: torques beyond the limit, elevations between the grid points and beyond
    the grid (the schedule's interpolation and its held ends), reversing reference rates."""
    ctl = exported["controller"]
    c = compiled
    c.reset()
    fn = ctl.symbolic()
    rng = np.random.default_rng(7)
    x = ctl.x0()
    saturated = 0
    grid = np.asarray(ctl.lqg.el)
    for k in range(300):
        y = rng.normal(size=11) * np.array([1e-4, 1e-4, 0.05, 0.05, 0.05, 1e-4, 1e-4, 0.1, 0.1, 1.0, 1.0])
        el = rng.uniform(grid[0] - 0.3, grid[-1] + 0.3)  # through the grid and beyond both ends
        y[1] += el
        y[6] += el
        if k > 200:  # large errors: the torque limit and the anti-windup
            y[[0, 1]] += rng.normal(size=2) * 0.05
        x, u = (np.asarray(v, float).ravel() for v in fn(x, y))
        uc = c.step_vector(y)
        assert np.max(np.abs(uc - u)) <= 1e-9 * max(1.0, float(np.max(np.abs(u))))
        saturated += int(np.any(np.abs(u) >= np.array(ctl.torque_max) - 1e-9))
    assert saturated > 20


def _numbers(table, el):
    """Every number of both axes at the measured elevations ``el`` (rad, one per sample):
    schedule.csv interpolated linearly, held at the ends (as EXPORT.md says); ``(len(el),
    columns - 1)``."""
    rows = np.asarray(table["rows"], float)
    if rows.shape[0] == 1:
        return np.repeat(rows[:1, 1:], len(el), axis=0)
    grid = np.radians(rows[:, 0])
    e = np.clip(el, grid[0], grid[-1])
    i = np.clip(np.searchsorted(grid, e, side="right") - 1, 0, len(grid) - 2)
    w = ((e - grid[i]) / (grid[i + 1] - grid[i]))[:, None]
    return (rows[i, 1:] * (1 - w) + rows[i + 1, 1:] * w)


def test_the_documented_equations_give_the_recorded_torques(exported):
    """EXPORT.md's difference equations in numpy, every number from schedule.csv /
    controller.json (nothing from the controller object): the recorded torques of the first
    4000 samples to 1e-6 N m (rounding of a different interpolation formula aside: any wrong
    equation, sign or number is off by far more)."""
    from seadrive.controllers.export import replay

    folder = exported["folder"]
    doc = json.loads((folder / "controller.json").read_text())
    table = doc["schedule_table"]
    header = (folder / "schedule.csv").read_text().splitlines()[0].split(",")
    assert header == table["columns"]
    _tol, _t, Y, U = replay.read_replay(folder / "replay.csv")
    T = doc["sample_time_s"]
    fr = doc["friction_feedforward"]
    rt = np.asarray(doc["axis_directions"]["tilt_rotation"])
    off = doc["axis_directions"]["azimuth_offset_rad"]
    ag = math.exp(-2 * math.pi * doc["options"]["gyro_filter_hz"] * T)
    st = {}
    w_prev = w_dot = None
    n_check = 4000
    numbers = _numbers(table, Y[:n_check, 1])
    split = {tag: [i - 1 for i, c in enumerate(table["columns"]) if i > 0 and c.startswith(f"{tag}_")]
             for tag in ("az", "el")}
    for k in range(n_check):
        y = Y[k]
        gyro = y[2:5]
        if k == 0:
            w_prev, w_dot = gyro.copy(), np.zeros(3)
        w_dot = ag * w_dot + (1 - ag) * (gyro - w_prev) / T
        w_prev = gyro.copy()
        for i, (tag, axis) in enumerate((("az", "azimuth"), ("el", "elevation"))):
            mo = doc["models"][axis]
            n, m, na = mo["n_plant_states"], mo["delay_samples"], mo["n_estimator_states"]
            v = numbers[k, split[tag]]
            sizes = (na * na, na, na, na, n, 1, (n + 1) * 4, 1)
            aa, ba, cy, lk, kx, kz, tm, jn = np.split(v, np.cumsum(sizes)[:-1])
            aa, tm = aa.reshape(na, na), tm.reshape(n + 1, 4)
            th, r, rd, rdd = y[i], y[5 + i], y[7 + i], y[9 + i]
            if k == 0:
                st[tag] = (np.concatenate([tm[:n] @ [th, rd, rdd, 0.0], np.full(m, th), [0.0]]), 0.0)
            xp, z = st[tag]
            xc = xp + lk * (th - cy @ xp)
            ff = tm @ [r, rd, rdd, xc[-1]]
            u = ff[n] - kx @ (xc[:n] - ff[:n]) - kz[0] * z
            ua = rt @ ([0, 0, 1.0] if i == 0 else [-math.sin(y[0] + off), math.cos(y[0] + off), 0.0])
            lo = fr[axis]
            f = np.interp(math.degrees(r), lo["angle_table_deg"], lo["factor_table"], period=360.0) \
                if lo["angle_table_deg"] else 1.0
            level = lo["Fc_nm"] * f + (lo["Fs_nm"] - lo["Fc_nm"]) * f * math.exp(-((rd / lo["vs_rad_s"]) ** 2))
            tau_dm = jn[0] * (ua @ w_dot) + fr["scale_1"] * level * math.tanh(rd / fr["band_rad_s"])
            t_un = u + tau_dm
            tmax = doc["torque_max_nm"][i]
            tau = min(max(t_un, -tmax), tmax)
            ca_ = np.asarray(mo["c_angle"])
            dz = 0.0 if abs(t_un) > tmax else T * (ca_ @ xc[:n] - r)
            st[tag] = (aa @ xc + ba * (tau - tau_dm), z + dz)
            assert abs(tau - U[k, i]) <= 1e-6, (k, tag, tau, U[k, i])


def test_c_is_strict_c99_with_libm_only_and_no_globals(built):
    """The Makefile's object (built with -Wconversion -Wshadow too): libm only, no globals."""
    from seadrive.controllers.export import cgen

    assert " ".join(cgen.STRICT_CFLAGS) in (built / "Makefile").read_text()
    obj = built / "controller.o"
    syms = [ln.split() for ln in subprocess.run(["nm", str(obj)], capture_output=True, text=True,
                                                  check=True).stdout.splitlines()]
    undefined = {s[-1] for s in syms if s[0] == "U"}
    assert undefined <= {"exp", "tanh", "sin", "cos", "sincos", "floor", "fmax", "fmin", "sqrt", "fabs"}, undefined
    defined = {s[-1]: s[-2] for s in syms if len(s) == 3}
    assert not [s for s, kind in defined.items() if kind in "DdBbCGgSs"], defined
    assert {s for s, kind in defined.items() if kind == "T"} == {"seadrive_ctl_init", "seadrive_ctl_step"}


def test_sil_closed_loop_equals_the_native_lqg(exported, compiled, tushev):
    from seadrive.sim.simulator import Simulator

    d = dataclasses.replace(tushev, simulation=dataclasses.replace(tushev.simulation, duration_s=1.0, settle_s=0.3))
    native = Simulator(d, exported["controller"]).run()
    sil = Simulator(d, compiled).run()
    assert sil.info["backend"].startswith("python")
    for key in ("los", "azimuth", "elevation"):
        a, b = native.errors.stats[key], sil.errors.stats[key]
        assert abs(a.rms - b.rms) <= 1e-6 and abs(a.max - b.max) <= 1e-6
    assert np.max(np.abs(native.torque - sil.torque)) <= 1e-9


def test_mat_state_spaces_have_the_synthesis_margins(exported, tushev):
    """controller.mat's feedback systems closed with the plant of their elevation: the GM and
    PM the LQG's synthesis reports at the plant input (design_lqg on the design, computed
    anew here), and the systems are the LQG's K(z) in closed form, of its minimal order."""
    import scipy.io

    from seadrive.controllers.lqg.synthesis import controller_response, design_lqg

    m = scipy.io.loadmat(exported["folder"] / "controller.mat", squeeze_me=True, struct_as_record=False)
    rep = design_lqg(tushev)  # the synthesis' report
    doc = json.loads((exported["folder"] / "controller.json").read_text())
    for axis in ("azimuth", "elevation"):
        cs = getattr(m["controller"], axis).feedback
        pl = getattr(m["plant"], axis)
        els = np.radians(np.atleast_1d(getattr(m["controller"], axis).el_deg))
        assert len(els) == len(rep.robustness[axis])
        for i in sorted({0, 5, len(els) - 1}):
            g = control.ss(cs.A[i], np.atleast_2d(cs.B[i]).reshape(-1, 1), np.atleast_2d(cs.C[i]),
                           np.atleast_2d(cs.D[i]), float(cs.Ts))
            p = control.ss(pl.A[i], np.atleast_2d(pl.B[i]).reshape(-1, 1), np.atleast_2d(pl.C[i]),
                           np.atleast_2d(pl.D[i]), float(pl.Ts))
            pm, _gd = sy.plant_models(tushev, axis, float(els[i]))
            assert np.allclose(p.A, pm.A) and np.allclose(p.C, pm.C)
            gm, pmd, _wc = lp.margins(control.series(-g, p))  # L = K P, K = -G
            ref = rep.robustness[axis][i]
            assert gm == pytest.approx(ref.gm_db, abs=0.05)
            assert pmd == pytest.approx(ref.pm_deg, abs=0.05)
            assert doc["margins_at_plant_input"][axis][i]["pm_deg"] == pytest.approx(ref.pm_deg, abs=1e-9)
            a = rep.at(axis, float(els[i]))
            assert g.nstates == a.aa.shape[0] + 1  # n + m + 1 estimator states and the integrator
            z = np.exp(2j * np.pi * np.array([0.5, 5.0, 50.0, 500.0]) * a.dt)
            gz = np.array([(np.asarray(g.C) @ np.linalg.solve(zi * np.eye(g.nstates) - np.asarray(g.A),
                                                              np.asarray(g.B)) + np.asarray(g.D)).item() for zi in z])
            assert np.max(np.abs(-gz - controller_response(a, z)) / np.abs(gz)) < 1e-8


def test_schedule_tables_and_docs(exported):
    from seadrive.controllers.lqg.runtime import _flat

    folder = exported["folder"]
    ctl = exported["controller"]
    header, *rows = (folder / "schedule.csv").read_text().splitlines()
    cols = header.split(",")
    vals = np.array([[float(v) for v in r.split(",")] for r in rows])
    assert vals.shape == (len(ctl.lqg.el), 1 + sum(_flat(lst[0]).size for lst in ctl.lqg.axes()))
    n_az = _flat(ctl.lqg.azimuth[0]).size
    for i, a in enumerate(ctl.lqg.azimuth):
        assert np.array_equal(vals[i, 1 : 1 + n_az], _flat(a))
        assert np.array_equal(vals[i, 1 + n_az :], _flat(ctl.lqg.elevation[0]))
    assert cols.index("az_Kz_nm_rad_s") > 0 and cols[-1] == "el_inertia_kg_m2"
    assert "az_Kx_load_angle_nm_rad" in cols and "az_L_d_nm_rad" in cols
    doc = json.loads((folder / "controller.json").read_text())
    assert doc["controller"] == "lqg" and len(doc["state"]) == ctl.n_state
    assert len(doc["schedule_table"]["units"]) == len(cols)
    md = (folder / "EXPORT.md").read_text()
    for must in ("## Call sequence", "## Difference equations", "## Discretisation", "## Block diagram",
                 "What the caller must provide", "Kalman", "margins"):
        assert must in md


def test_cli_takes_the_lqg(tushev_path, tmp_path, capsys):
    """``seadrive export --controller lqg`` passes the command's checks (no refusal); the NMPC is
    still refused with its reason (the linear MPC is exported: tests/test_export_mpc.py)."""
    from seadrive import cli

    rc = cli.main(["export", str(tushev_path), "--controller", "lqg", "--out", str(tmp_path / "x"), "--dry-run"])
    assert rc == 0 and "dry run" in capsys.readouterr().out and not (tmp_path / "x").exists()
    rc = cli.main(["export", str(tushev_path), "--controller", "nmpc", "--out", str(tmp_path / "y"), "-q"])
    assert rc == 2 and "cannot be exported" in capsys.readouterr().err
