"""Tests of ``seadrive export`` (seadrive.controllers.export, seadrive.jobs.export).

Truths checked: the exported C is the design (its replay of a closed-loop record of the
simulator reproduces the simulator's torques to 1e-9 N m, and it equals the CasADi update on
random inputs that drive it into the torque limit and beyond the schedule grid); it is strict
C99 needing nothing but libm and holding no global state; the software-in-the-loop closed loop
equals the native one; every ``controller.mat`` state space closed with the plant of its
elevation has the margins the design reports; the minimal realisation is exact and minimal
(orders known by construction, and the degree of K(z) after its exact cancellations); the
export refuses what it cannot export and never leaves half a folder.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import stat
import subprocess

import control
import numpy as np
import pytest

from seadrive.config import DesignError, load_design
from seadrive.controllers.cascade import loops as lp
from seadrive.controllers.cascade import synthesis as sy

gcc = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None or shutil.which("make") is None,
                         reason="needs a C compiler and make")

DURATION_S = 2.0  # the record of the tests (the full 60 s run is measured by hand, README)


@pytest.fixture(scope="module")
def exported(tmp_path_factory, tushev):
    from seadrive.jobs.export import job_export

    folder = tmp_path_factory.mktemp("export") / "tushev2015"
    out = job_export(tushev, folder, duration_s=DURATION_S, quiet=True,
                     check_c=shutil.which("gcc") is not None)
    return out


def _build(src, tmp_path):
    """Copy an export into ``tmp_path`` and ``make`` it there."""
    dst = tmp_path / "build"
    shutil.copytree(src, dst)
    r = subprocess.run(["make", "-s"], cwd=dst, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return dst


@gcc
def test_replay_reproduces_the_simulator_and_can_fail(exported, tmp_path):
    folder = exported["folder"]
    n = int(round(DURATION_S * 2000))
    assert exported["verification"]["c_replay"].startswith(f"samples={n} ")
    dst = _build(folder, tmp_path)
    r = subprocess.run(["./replay", "replay.csv"], cwd=dst, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    fields = dict(kv.split("=") for kv in r.stdout.split())
    assert int(fields["samples"]) == n
    assert float(fields["max_abs_error_nm"]) <= 1e-9
    assert float(fields["mean_step_ns"]) > 0
    # the check can fail: one recorded torque moved by 1e-6 N m
    lines = (dst / "replay.csv").read_text().splitlines()
    first = next(i for i, ln in enumerate(lines) if not ln.startswith("#")) + 1  # after the column names
    k = first + n // 2
    cols = lines[k].split(",")
    cols[-1] = repr(float(cols[-1]) + 1e-6)
    lines[k] = ",".join(cols)
    (dst / "bad.csv").write_text("\n".join(lines) + "\n")
    r = subprocess.run(["./replay", "bad.csv"], cwd=dst, capture_output=True, text=True)
    assert r.returncode == 1
    err = float(dict(kv.split("=") for kv in r.stdout.split())["max_abs_error_nm"])
    assert err == pytest.approx(1e-6, rel=1e-3)


def test_record_is_what_the_controller_saw(exported):
    """The CasADi update itself, stepped over the recorded inputs, gives the recorded torques
    (the record is the run, not a second simulation), and they are the run's own."""
    from seadrive.controllers.export import replay

    ctl = exported["controller"]
    tol, t, Y, U = replay.read_replay(exported["folder"] / "replay.csv")
    assert tol == 1e-9
    assert np.array_equal(U, exported["result"].torque_cmd.T)
    assert replay.check_symbolic(ctl.symbolic(), ctl.x0(), Y, U) == 0.0
    # a wrong delay line would not reproduce them
    Y2 = Y.copy()
    Y2[1:, :2] = Y[:-1, :2]
    assert replay.check_symbolic(ctl.symbolic(), ctl.x0(), Y2, U) > 1e-3


@gcc
def test_c_equals_the_update_beyond_the_record(exported):
    """Random inputs: errors that saturate the torque, elevations outside the schedule grid,
    reversing reference rates (the friction feed-forward's sign), gyro noise."""
    from seadrive.controllers.export.sil import ExportedController

    ctl = exported["controller"]
    c = ExportedController(exported["folder"])
    fn = ctl.symbolic()
    rng = np.random.default_rng(1)
    x = ctl.x0()
    saturated = 0
    for k in range(400):
        y = rng.normal(size=11) * np.array([0.5, 1.2, 0.05, 0.05, 0.05, 0.5, 1.2, 0.3, 0.3, 2.0, 2.0])
        if k < 50:  # near rest: the linear regime
            y *= 1e-4
        x, u = (np.asarray(v, float).ravel() for v in fn(x, y))
        uc = c.step_vector(y)
        assert np.max(np.abs(uc - u)) <= 1e-9 * max(1.0, np.max(np.abs(u)))
        saturated += int(np.any(np.abs(u) >= np.array(ctl.torque_max) - 1e-9))
    assert saturated > 50  # the limit was exercised


@gcc
def test_c_is_strict_c99_with_libm_only_and_no_globals(exported, tmp_path):
    from seadrive.controllers.export import cgen

    src = exported["folder"]
    obj = tmp_path / "controller.o"
    r = subprocess.run(["gcc", *cgen.STRICT_CFLAGS, "-c", str(src / "controller.c"), "-o", str(obj)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    syms = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout.split("\n")
    undefined = {ln.split()[-1] for ln in syms if ln.strip().startswith("U ")}
    libm = {"exp", "tanh", "sin", "cos", "sincos", "floor", "fmax", "fmin", "sqrt", "pow", "fabs", "log", "atan2",
            "tan", "ceil", "fmod"}
    assert undefined <= libm, undefined - libm
    defined = {ln.split()[-1]: ln.split()[-2] for ln in syms if len(ln.split()) == 3}
    assert {"seadrive_ctl_init", "seadrive_ctl_step"} <= set(defined)
    # no global variables: nothing in data/bss/common, every exported symbol a function
    assert not [s for s, kind in defined.items() if kind in "DdBbCGgSs"], defined
    assert {s for s, kind in defined.items() if kind == "T"} == {"seadrive_ctl_init", "seadrive_ctl_step"}
    # and it links with -lm alone
    main = tmp_path / "main.c"
    main.write_text('#include "controller.h"\nint main(void){seadrive_ctl_t s; seadrive_ctl_in_t i = {0};'
                    ' seadrive_ctl_out_t o; seadrive_ctl_init(&s); return seadrive_ctl_step(&s, &i, &o);}\n')
    r = subprocess.run(["gcc", *cgen.STRICT_CFLAGS, f"-I{src}", str(main), str(obj), "-lm", "-o",
                        str(tmp_path / "m")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert subprocess.run([str(tmp_path / "m")]).returncode == 0


@gcc
def test_sil_closed_loop_equals_the_native_one(exported, tushev):
    from seadrive.controllers.export.sil import ExportedController
    from seadrive.sim.simulator import Simulator

    d = dataclasses.replace(tushev, simulation=dataclasses.replace(tushev.simulation, duration_s=3.0, settle_s=1.0))
    native = Simulator(d, exported["controller"]).run()
    sil = Simulator(d, ExportedController(exported["folder"], d)).run()
    assert sil.info["backend"].startswith("python")  # the C stepped sample by sample
    for key in ("los", "azimuth", "elevation"):
        a, b = native.errors.stats[key], sil.errors.stats[key]
        assert abs(a.rms - b.rms) <= 1e-6 and abs(a.max - b.max) <= 1e-6
    assert np.max(np.abs(native.torque - sil.torque)) <= 1e-9


@gcc
def test_exported_dir_through_the_registry(exported, tushev, tmp_path):
    from seadrive.controllers.registry import make_controller

    c = make_controller(tushev, f"exported:{exported['folder']}")
    assert c.name == "exported" and c.dt == pytest.approx(5e-4)
    # a folder others can write is refused: its code would run
    bad = tmp_path / "open"
    shutil.copytree(exported["folder"], bad)
    os.chmod(bad, os.stat(bad).st_mode | stat.S_IWOTH)
    with pytest.raises(DesignError, match="writable by group/others"):
        make_controller(tushev, f"exported:{bad}")
    with pytest.raises(DesignError, match="cannot read the export"):
        make_controller(tushev, f"exported:{tmp_path / 'nothing'}")


def test_mat_state_spaces_have_the_design_margins(exported, tushev):
    """controller.mat's feedback systems closed with the plant of their elevation: the GM and PM
    design.json reports (seadrive.design.loop_metrics on the design's gains and plant)."""
    import scipy.io

    m = scipy.io.loadmat(exported["folder"] / "controller.mat", squeeze_me=True, struct_as_record=False)
    ctl = exported["controller"]
    for axis in ("azimuth", "elevation"):
        cs = getattr(m["controller"], axis).feedback
        pl = getattr(m["plant"], axis)
        ad = getattr(ctl.cascade, axis)
        assert list(np.atleast_1d(cs.input_names)) == [f"{axis[:2]}_angle_rad"]
        n_el = len(ad.el)
        for i in sorted({0, n_el // 2, n_el - 1}):
            el = float(ad.el[i])
            g = control.ss(cs.A[i], np.atleast_2d(cs.B[i]).reshape(-1, 1), np.atleast_2d(cs.C[i]),
                           np.atleast_2d(cs.D[i]), float(cs.Ts))
            p = control.ss(pl.A[i], np.atleast_2d(pl.B[i]).reshape(-1, 1), np.atleast_2d(pl.C[i]),
                           np.atleast_2d(pl.D[i]), float(pl.Ts))
            pm, _gd = sy.plant_models(tushev, axis, el)
            assert np.allclose(p.A, pm.A) and np.allclose(p.C, pm.C)
            gm, pmd, _wc = lp.margins(control.series(-g, p))  # L = K P, K = -G
            ref = lp.loop_metrics(ad.gains[i], pm)  # what design.json reports at this elevation
            assert gm == pytest.approx(ref.gm_db, abs=0.05)
            assert pmd == pytest.approx(ref.pm_deg, abs=0.05)
            # minimal: the degree of K(z) of the design's block polynomials after the exact
            # cancellations at z = 0 (trailing zero coefficients of both polynomials)
            num, den = lp.controller_polys(ad.gains[i])
            tz = min(len(num) - len(np.trim_zeros(num, "b")), len(den) - len(np.trim_zeros(den, "b")))
            assert g.nstates == len(den) - 1 - tz


def test_minimal_realization_removes_exactly_what_is_not_minimal():
    """Known by construction: a 3rd-order system with an integrator, plus an uncontrollable mode,
    an unobservable mode and a delay line whose poles at z = 0 cancel; a similarity transform
    hides the structure."""
    from seadrive.controllers.export.mat import frequency_error, minimal_realization, response_error

    dt = 5e-4
    rng = np.random.default_rng(3)
    core = control.ss(control.tf([1.0, -0.9], [1.0, -1.0], dt=dt) * control.tf([0.3, 0.1], [1.0, -1.5, 0.6], dt=dt), dt=dt)
    n0 = core.nstates
    a = np.zeros((n0 + 4, n0 + 4))
    a[:n0, :n0] = core.A
    a[n0, n0] = 0.7  # uncontrollable
    a[n0 + 1, n0 + 1] = 0.95  # unobservable
    a[n0 + 2, n0 + 3] = 1.0  # delay chain, never seen: nilpotent and unobservable
    b = np.vstack([core.B, [[0.0], [1.0], [1.0], [1.0]]])
    c = np.hstack([core.C, [[1.0, 0.0, 0.0, 0.0]]])
    c[0, n0 + 1] = 0.0
    q, _ = np.linalg.qr(rng.normal(size=a.shape))
    t = q @ np.diag(np.linspace(0.5, 2.0, a.shape[0]))  # mixes every state, well conditioned
    full = control.ss(np.linalg.solve(t, a @ t), np.linalg.solve(t, b), c @ t, core.D, dt)
    red = minimal_realization(full)
    assert red.nstates == n0
    assert response_error(full, red) < 1e-12
    assert frequency_error(full, red) < 1e-8
    assert minimal_realization(red).nstates == n0  # nothing more to remove


def test_schedule_tables_carry_the_gains_with_units(exported):
    import json

    folder = exported["folder"]
    ctl = exported["controller"]
    header, *rows = (folder / "schedule.csv").read_text().splitlines()
    cols = header.split(",")
    assert len(rows) == len(ctl.cascade.azimuth.el)
    units = ("_deg", "_nm_s_rad", "_rad_s", "_1_s", "_1", "_kg_m2", "_samples", "_s", "_v_a", "_v_a_s")
    assert all(c.endswith(units) for c in cols), [c for c in cols if not c.endswith(units)]
    vals = np.array([[float(v) for v in r.split(",")] for r in rows])
    i_kv = cols.index("az_kv_nm_s_rad")
    assert np.array_equal(vals[:, i_kv], [g.kv for g in ctl.cascade.azimuth.gains])
    assert np.allclose(vals[:, 0], np.degrees(ctl.cascade.azimuth.el))
    doc = json.loads((folder / "controller.json").read_text())
    assert doc["sample_time_s"] == ctl.dt and doc["schedule_table"]["columns"] == cols
    assert len(doc["state"]) == ctl.n_state == doc["state_spaces"]["azimuth"]["orders"]["jacobian"]
    md = (folder / "EXPORT.md").read_text()
    for must in ("## Call sequence", "## Difference equations", "## Discretisation", "## Block diagram",
                 "What the caller must provide"):
        assert must in md


def test_refusals_and_atomic_folder(tmp_path, tushev_path, monkeypatch, capsys):
    from seadrive import cli
    from seadrive.jobs import export as jx

    for name in ("nmpc", "cascade_nonsense"):  # the linear MPC is exported (tests/test_export_mpc.py)
        rc = cli.main(["export", str(tushev_path), "--controller", name, "--out", str(tmp_path / name), "-q"])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and len(err.splitlines()) == 1 and "cannot be exported" in err
        assert not (tmp_path / name).exists()
    # an existing folder: refused without --force; a non-export folder refused even with it
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    for extra, why in (([], "pass --force"), (["--force"], "not an export folder")):
        rc = cli.main(["export", str(tushev_path), "--out", str(other), "-q", *extra])
        assert rc == 2 and why in capsys.readouterr().err
    assert (other / "notes.txt").read_text() == "mine"
    # --dry-run computes nothing
    rc = cli.main(["export", str(tushev_path), "--out", str(tmp_path / "dry"), "--dry-run"])
    assert rc == 0 and "dry run" in capsys.readouterr().out and not (tmp_path / "dry").exists()
    # a failure at the last moment leaves neither the folder nor a temporary sibling
    design = load_design(tushev_path)

    def boom(tmp, folder):
        raise OSError("disk full")

    monkeypatch.setattr(jx, "_swap_in", boom)
    with pytest.raises(OSError, match="disk full"):
        jx.job_export(design, tmp_path / "half", duration_s=0.05, quiet=True, check_c=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other"]


def test_bad_duration_is_a_design_error(tushev):
    from seadrive.jobs.export import job_export

    with pytest.raises(DesignError, match="duration"):
        job_export(tushev, "unused", duration_s=-1.0, quiet=True)
