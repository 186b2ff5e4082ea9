"""Tests of ``seadrive export --controller mpc`` (seadrive.controllers.export.mpc).

Truths checked: the exported C of the linear MPC (OSQP's own embedded solver on a workspace in
the caller's struct) replays a closed-loop record of the simulator within the solver's stated
tolerance, and fails when the C loses a term of the controller (the friction model) or the
record is moved beyond it; the software-in-the-loop closed loop has the native run's ``los``
RMS and max to 1e-3 arcsec; ``controller.mat`` holds the QP data per elevation bucket equal
to the controller's own; the NMPC is refused in one line without a folder.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess

import numpy as np
import pytest

from seadrive.config import DesignError

gcc = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None or shutil.which("make") is None,
                         reason="needs a C compiler and make")

DURATION_S = 1.0  # a short record (the full 60 s run is measured by hand, README)


@pytest.fixture(scope="module")
def design(tushev):
    """tushev2015 with a [mount] elevation range of 50-70 deg: 43 elevation buckets in the C
    instead of 183 (0-90 deg), a smaller export that builds faster; the run (target el 60 deg,
    the ship's motion) stays inside it."""
    return dataclasses.replace(tushev, mount=dataclasses.replace(tushev.mount, elevation_min_deg=50.0,
                                                                 elevation_max_deg=70.0))


@pytest.fixture(scope="module")
def exported(tmp_path_factory, design):
    from seadrive.jobs.export import job_export

    folder = tmp_path_factory.mktemp("export_mpc") / "tushev2015_mpc"
    # the C is built and replayed by the tests themselves (one build less than check_c=True)
    return job_export(design, folder, controller="mpc", duration_s=DURATION_S, quiet=True, check_c=False)


def _build(src, dst):
    shutil.copytree(src, dst)
    r = subprocess.run(["make", "-s"], cwd=dst, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return dst


def _replay(dst, name="replay.csv"):
    r = subprocess.run(["./replay", name], cwd=dst, capture_output=True, text=True)
    return r.returncode, dict(kv.split("=") for kv in r.stdout.split())


@gcc
def test_replay_within_the_solver_tolerance_and_can_fail(exported, tmp_path):
    from seadrive.controllers.export.mpcreplay import read_mpc_replay

    folder = exported["folder"]
    ctl = exported["controller"]
    tol, t, _Y, U, S = read_mpc_replay(folder / "replay.csv")
    # the stated tolerance: OSQP's eps_abs on the scaled QP times the torque scale
    assert tol == pytest.approx(ctl.qp.settings["eps_abs"] * max(ctl.qp.su))
    assert "eps_abs" in (folder / "replay.csv").read_text().split("\nt_s,")[0]
    dst = _build(folder, tmp_path / "build")
    rc, f = _replay(dst)
    assert rc == 0 and int(f["samples"]) == t.size == int(round(DURATION_S * 2000))
    assert float(f["max_abs_error_nm"]) <= tol
    # a recorded torque moved beyond the tolerance fails
    lines = (dst / "replay.csv").read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if not ln.startswith("#")) + 1 + t.size // 2
    cols = lines[k].split(",")
    cols[12] = repr(float(cols[12]) + 2 * tol)  # torque_az_nm
    lines[k] = ",".join(cols)
    (dst / "bad.csv").write_text("\n".join(lines) + "\n")
    rc, f = _replay(dst, "bad.csv")
    assert rc == 1 and float(f["max_abs_error_nm"]) == pytest.approx(2 * tol, rel=0.05)
    # the C without the friction model along the horizon is not the controller: the replay fails
    src = (dst / "controller.c").read_text()
    assert src.count("s->d[k][i] += f;") == 1
    (dst / "controller.c").write_text(src.replace("s->d[k][i] += f;", "(void)f;"))
    r = subprocess.run(["make", "-s", "replay"], cwd=dst, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rc, f = _replay(dst)
    assert rc == 1 and float(f["max_abs_error_nm"]) > tol
    assert U.shape == (t.size, 2) and S.shape == (t.size, ctl.qp.nt + 4)


@gcc
def test_sil_closed_loop_has_the_native_statistics(exported, design):
    from seadrive.controllers.export.sil import ExportedController
    from seadrive.sim.simulator import Simulator

    d = dataclasses.replace(design, simulation=dataclasses.replace(design.simulation, duration_s=1.0, settle_s=0.3))
    native = Simulator(d, exported["controller"]).run()
    sil = Simulator(d, ExportedController(exported["folder"], d)).run()
    for key in ("los", "azimuth", "elevation"):
        a, b = native.errors.stats[key], sil.errors.stats[key]
        assert abs(a.rms - b.rms) <= 1e-3 and abs(a.max - b.max) <= 1e-3, key


def test_mat_holds_the_qp_data_per_bucket(exported):
    import scipy.io

    ctl = exported["controller"]
    m = scipy.io.loadmat(exported["folder"] / "controller.mat", simplify_cells=True)
    assert int(m["N"]) == ctl.N and m["Ts_mpc"] == pytest.approx(ctl.dt_mpc)
    el = np.atleast_1d(m["el_rad"])
    b = int(np.argmin(np.abs(el - np.radians(60.0))))
    key = int(round(el[b] / ctl.el_step))
    c = ctl.qp.condensed(0, ctl._axis(0, key))
    assert np.array_equal(m["qp_az"]["P"][:, :, b], c.P) and np.array_equal(m["qp_az"]["A"][:, :, b], c.A)
    # the condensed Hessian is the QP's: symmetric positive definite
    assert np.allclose(c.P, c.P.T) and np.linalg.eigvalsh(c.P).min() > 0
    # the prediction matrices predict the model's own recursion x+ = A x + B u + Bd d
    mod = ctl._axis(0, key).m
    rng = np.random.default_rng(0)
    x0, u, dd = rng.normal(size=mod.A.shape[0]), rng.normal(size=ctl.N), rng.normal(size=ctl.N)
    x, xs = x0, []
    for k in range(ctl.N):
        x = mod.A @ x + mod.B * u[k] + mod.Bd * dd[k]
        xs.append(x)
    q = m["qp_az"]
    pred = q["Phi"][:, :, b] @ x0 + q["Gamma"][:, :, b] @ u + q["Gamma_d"][:, :, b] @ dd
    assert np.allclose(pred, np.concatenate(xs), rtol=1e-9, atol=1e-12)


def test_nmpc_is_refused_in_one_line_without_a_folder(tushev, tmp_path):
    from seadrive.jobs.export import job_export

    with pytest.raises(DesignError) as exc:
        job_export(tushev, tmp_path / "n", controller="nmpc", quiet=True)
    msg = str(exc.value)
    assert "\n" not in msg and "nmpc" in msg and "cannot be exported" in msg
    assert not (tmp_path / "n").exists() and list(tmp_path.iterdir()) == []
