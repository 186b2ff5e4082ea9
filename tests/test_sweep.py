"""Monte Carlo campaigns: case list, record store, resume after a real kill, Dask = local.

Truths checked: the case list is the declared product, seed-major, any prefix balanced over
(controller, sea state); a case's record is the disturbance study of that case computed
directly; a sweep killed with SIGKILL part-way and resumed holds every case exactly once
with the records of an uninterrupted run; a partial last line is cut and recomputed; a
Dask LocalCluster (2 worker processes, 1 thread each) gives the records of the local run;
the confidence interval is Student's (t(0.975, 4) = 2.776 from the table).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from seadrive.analysis import sweep
from seadrive.analysis.study import disturbance_study
from seadrive.cli import main
from seadrive.config.errors import DesignError
from seadrive.config.loader import load_design
from seadrive.config.schema import Range, Sweep
from seadrive.world.sea import ship_motion

ROOT = Path(__file__).resolve().parents[1]
N_CASES = 30

SWEEP_BLOCK = """
[sweep]
job = "disturbances"
seeds = 2
sea_states = [4, 6]
headings_deg = [90.0, 180.0]
targets_deg = [[40.0, 60.0], [0.0, 30.0]]
duration_s = 30.0
dt_s = 0.02
workers = 1
"""


def _irregular_text() -> str:
    """The shipped irregular design, its base made absolute so a copy elsewhere still loads."""
    text = (ROOT / "designs" / "tushev2015_irregular.toml").read_text()
    return text.replace('base = "tushev2015.toml"', f'base = "{ROOT / "designs" / "tushev2015.toml"}"')


def small_sweep_text() -> str:
    """The shipped irregular design, 60 wave components, with :data:`SWEEP_BLOCK` as its [sweep]
    (also the design of tests/test_security_sweep.py)."""
    text = _irregular_text()
    return text[: text.index("[sweep]")].replace("components = 200 ", "components = 60  ") + SWEEP_BLOCK


@pytest.fixture(scope="module")
def design_path(tmp_path_factory) -> Path:
    """The shipped irregular design with a small, fast [sweep] (cases of ~0.06 s)."""
    p = tmp_path_factory.mktemp("design") / "small_sweep.toml"
    p.write_text(small_sweep_text())
    # the RAO path and the design's other keys stay valid in the copy
    assert load_design(p).sea.components == 60
    return p


@pytest.fixture(scope="module")
def design(design_path):
    return load_design(design_path)


@pytest.fixture(scope="module")
def reference(design, tmp_path_factory):
    """An uninterrupted run of N_CASES cases in this process."""
    out = tmp_path_factory.mktemp("reference")
    return sweep.run_sweep(design, out, n_cases=N_CASES, workers=1)


def _core(records):
    return {r["id"]: (r["params"], r["metrics"]) for r in records}


# ---------------------------------------------------------------- the case list
def test_case_list(design):
    cs = sweep.cases(design)
    assert len(cs) == 2 * 2 * 2 * 2  # seeds x sea states x headings x targets
    assert len({c.id for c in cs}) == len(cs)
    assert [c.seed for c in cs] == [0] * 8 + [1] * 8  # seed-major, from [sea] seed = 0
    for n in range(1, len(cs) + 1):  # every prefix is balanced over sea states
        k = Counter(c.sea_state for c in cs[:n])
        assert max(k.values()) - min(k.values(), default=0) <= 1
    assert sweep.cases(design, 5) == cs[:5]
    assert [c.seed for c in sweep.cases(design, 20)[16:]] == [2, 2, 2, 2]


def test_case_is_the_study_of_that_case(design):
    c = sweep.cases(design)[5]
    rec = sweep.run_case(design, c)
    d = sweep.case_design(design, c)
    assert (d.sea.sea_state, d.sea.wave_heading_deg, d.sea.seed) == (
        c.sea_state,
        c.heading_deg,
        c.seed,
    )
    assert d.sea.hs_m is None and d.study == design.study and d.mount == design.mount
    st = dataclasses.replace(
        design.study,
        az_deg=Range(start=c.target_az_deg, stop=c.target_az_deg, step=5.0),
        el_deg=Range(start=c.target_el_deg, stop=c.target_el_deg, step=5.0),
        duration_s=30.0,
        dt_s=0.02,
    )
    d = dataclasses.replace(d, study=st)
    res = disturbance_study(d, ship_motion(d, c.seed))
    assert rec["metrics"]["az_max_nm"] == float(res.az_var_max[0, 0])
    assert rec["metrics"]["el_mean_nm"] == float(res.el_mean[0, 0])
    assert rec["params"] == {
        "controller": None,
        "sea_state": c.sea_state,
        "heading_deg": c.heading_deg,
        "target_az_deg": c.target_az_deg,
        "target_el_deg": c.target_el_deg,
        "seed": c.seed,
    }


def test_bad_sweeps(design, tushev):
    with pytest.raises(DesignError, match="need a wave spectrum"):
        sweep.cases(dataclasses.replace(tushev, sweep=design.sweep))
    with pytest.raises(DesignError, match="has no controller"):
        sweep.cases(
            dataclasses.replace(
                design, sweep=dataclasses.replace(design.sweep, controllers=("cascade",))
            )
        )
    with pytest.raises(DesignError, match="at least 1 case"):
        sweep.cases(design, 0)


# ---------------------------------------------------------------- the store
def test_store_drops_a_partial_last_line_and_refuses_damage(tmp_path):
    p = tmp_path / "s.jsonl"
    fd = os.open(p, os.O_WRONLY | os.O_APPEND | os.O_CREAT)
    for i in range(3):
        sweep.append_record(fd, {"id": str(i), "metrics": {"x": i / 3}})
    os.close(fd)
    good = p.read_bytes()
    p.write_bytes(good + b'{"id": "3", "metr')  # killed mid-write
    assert [r["id"] for r in sweep.read_records(p)] == ["0", "1", "2"]
    assert p.read_bytes() != good  # not repaired unless asked
    sweep.read_records(p, repair=True)
    assert p.read_bytes() == good
    p.write_bytes(b'{"id": "0"}\nnot json\n{"id": "2"}\n')
    with pytest.raises(DesignError, match="line 2: damaged record"):
        sweep.read_records(p)


def test_resume_after_a_cut_file(design, reference, tmp_path):
    """A run whose file holds 5 records and half of the 6th resumes to the full set."""
    n = 10
    ref = {k: v for k, v in _core(reference).items() if k in {c.id for c in sweep.cases(design, n)}}
    sweep.run_sweep(design, tmp_path, n_cases=n, workers=1)
    lines = (tmp_path / sweep.RECORDS).read_bytes().split(b"\n")
    (tmp_path / sweep.RECORDS).write_bytes(b"\n".join(lines[:5]) + b"\n" + lines[5][:25])
    recs = sweep.run_sweep(design, tmp_path, n_cases=n, workers=1, resume=True)
    assert _core(recs) == ref
    ids = [json.loads(x)["id"] for x in (tmp_path / sweep.RECORDS).read_text().splitlines()]
    assert Counter(ids) == Counter(list(ref))
    # resuming a finished sweep computes nothing
    before = (tmp_path / sweep.RECORDS).read_bytes()
    sweep.run_sweep(design, tmp_path, n_cases=n, workers=1, resume=True)
    assert (tmp_path / sweep.RECORDS).read_bytes() == before
    # resuming with another [sweep] is refused
    other = dataclasses.replace(design, sweep=dataclasses.replace(design.sweep, duration_s=20.0))
    with pytest.raises(DesignError, match="another design"):
        sweep.run_sweep(other, tmp_path, n_cases=n, resume=True)


# ---------------------------------------------------------------- a real kill
def test_killed_sweep_resumes_to_the_uninterrupted_result(design_path, reference, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "seadrive.cli", "sweep", str(design_path), "--out", str(out),
           "--cases", str(N_CASES), "--workers", "2", "-q"]  # fmt: skip
    proc = subprocess.Popen(
        cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    rec = out / sweep.RECORDS
    deadline = time.monotonic() + 60
    n = 0
    while time.monotonic() < deadline and proc.poll() is None:
        n = rec.read_bytes().count(b"\n") if rec.exists() else 0
        if n >= 3:
            break
        time.sleep(0.01)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep, its forkserver and its workers
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    n_killed = rec.read_bytes().count(b"\n")
    assert 3 <= n_killed < N_CASES
    # the stored records so far are exactly the reference's
    ref = _core(reference)
    for r in sweep.read_records(rec):
        assert ref[r["id"]] == (r["params"], r["metrics"])
    assert (
        main(
            [
                "sweep",
                str(design_path),
                "--out",
                str(out),
                "--cases",
                str(N_CASES),
                "--resume",
                "-q",
            ]
        )
        == 0
    )
    ids = [json.loads(x)["id"] for x in rec.read_text().splitlines()]
    assert len(ids) == N_CASES and Counter(ids) == Counter(list(ref))
    assert _core(sweep.read_records(rec)) == ref
    summ = json.loads((out / sweep.SUMMARY).read_text())
    assert summ["cases"] == N_CASES
    assert (out / "sweep_el_max_nm.png").stat().st_size > 10_000
    # without --resume or --force a finished sweep is not overwritten
    assert main(["sweep", str(design_path), "--out", str(out), "--cases", "4", "-q"]) == 2


# ---------------------------------------------------------------- Dask
def test_dask_local_cluster_gives_the_local_records(design_path, reference, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    n = 12
    with distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None, silence_logs=40
    ) as cluster:
        code = main(
            [
                "sweep",
                str(design_path),
                "--out",
                str(tmp_path),
                "--cases",
                str(n),
                "--dask",
                cluster.scheduler_address,
                "-q",
            ]
        )
        assert code == 0
    recs = sweep.read_records(tmp_path / sweep.RECORDS)
    assert len(recs) == n
    ref = _core(reference)
    assert _core(recs) == {k: ref[k] for k in _core(recs)}
    assert {r["id"] for r in recs} == {c.id for c in sweep.cases(load_design(design_path), n)}


def test_unreachable_dask_scheduler_is_one_clear_line(design_path, tmp_path, capsys):
    code = main(
        [
            "sweep",
            str(design_path),
            "--out",
            str(tmp_path),
            "--cases",
            "2",
            "--dask",
            "tcp://127.0.0.1:9",
            "-q",
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "cannot connect" in err and "Traceback" not in err


# ---------------------------------------------------------------- summary
def test_confidence_interval_is_students():
    recs = [
        {
            "params": {"controller": None, "sea_state": 5, "heading_deg": 90.0},
            "metrics": {"m": float(x)},
        }
        for x in (1, 2, 3, 4, 5)
    ]
    st = sweep.summarise(recs)["groups"][0]["stats"]["m"]
    half = 2.776 * math.sqrt(2.5) / math.sqrt(5)  # t(0.975, 4) = 2.776 (tables)
    assert st["mean"] == 3.0 and st["n"] == 5
    assert st["ci95"] == pytest.approx([3 - half, 3 + half], rel=1e-3)
    assert st["median"] == 3.0 and st["max"] == 5.0
    assert np.isclose(st["std"], math.sqrt(2.5))


# ---------------------------------------------------------------- the closed-loop job
CLOSED_LOOP_BLOCK = """
[sweep]
job = "closed_loop"
seeds = 1
targets_deg = [[40.0, 60.0], [0.0, 30.0]]
duration_s = 12.0
workers = 1
"""


def test_closed_loop_job_is_the_simulator_run(tmp_path):
    from seadrive.sim.simulator import Simulator
    from seadrive.world.targets import grid_point_target

    p = tmp_path / "cl.toml"
    p.write_text((ROOT / "designs" / "tushev2015.toml").read_text() + CLOSED_LOOP_BLOCK)
    d = load_design(p)
    recs = sweep.run_sweep(d, tmp_path / "out", workers=1)
    assert len(recs) == 2
    sim = Simulator(d)
    for r in recs:
        prm = r["params"]
        tgt, label = grid_point_target(d, prm["target_az_deg"], prm["target_el_deg"])
        direct = sim.run(tgt, duration_s=12.0, seed=prm["seed"], label=label)
        los = direct.errors.to_dict()["los"]
        assert r["metrics"]["los_rms_arcsec"] == los["rms"]
        assert r["metrics"]["los_max_arcsec"] == los["max"]
        assert r["metrics"]["torque_peak_azimuth_nm"] == direct.torque_peak()["azimuth"]
        # the torque limiter holds
        assert r["metrics"]["torque_peak_azimuth_nm"] <= d.drive.azimuth.torque_max_nm * (1 + 1e-12)
        assert r["metrics"]["torque_peak_elevation_nm"] <= d.drive.elevation.torque_max_nm * (
            1 + 1e-12
        )
    assert recs[0]["metrics"] != recs[1]["metrics"]


def test_closed_loop_job_never_reports_another_sea(tmp_path):
    """With a [sea] spectrum the closed loop flies the case's sea: the two sea states give two
    different motions (the higher sea state rolls more) and two different pointing errors."""
    text = _irregular_text()
    text = text[: text.index("[sweep]")] + CLOSED_LOOP_BLOCK.replace(
        "targets_deg = [[40.0, 60.0], [0.0, 30.0]]",
        "targets_deg = [[40.0, 60.0]]\nsea_states = [4, 6]",
    )
    p = tmp_path / "cl_irr.toml"
    p.write_text(text)
    d = load_design(p)
    recs = sorted(sweep.run_sweep(d, tmp_path / "out", workers=1), key=lambda r: r["params"]["sea_state"])
    assert [r["params"]["sea_state"] for r in recs] == [4, 6]
    m4, m6 = (r["metrics"] for r in recs)
    assert m4["los_rms_arcsec"] != m6["los_rms_arcsec"]
    # the motions the two cases flew: the higher sea state rolls more
    from seadrive.world.sea import ship_motion

    t = np.arange(0.0, 30.0, 0.01)
    rolls = []
    for c in sorted(sweep.cases(d), key=lambda c: c.sea_state):
        st = ship_motion(sweep.case_design(d, c), c.seed).sample(t)
        rolls.append(float(np.sqrt(np.mean(st.euler[0] ** 2))))
    assert rolls[1] > 1.5 * rolls[0] > 0


def test_a_numerical_failure_is_a_finished_case(design, tmp_path, monkeypatch):
    """A case whose job raises RuntimeError is stored with its error (not retried by
    --resume) and counted, not averaged, by the summary; a DesignError stops the sweep."""
    job = sweep.JOBS["disturbances"]

    def flaky(d, c):
        if c.index == 2:
            raise RuntimeError("closed loop failed at sample 17")
        return job(d, c)

    monkeypatch.setitem(sweep.JOBS, "disturbances", flaky)
    recs = sweep.run_sweep(design, tmp_path, n_cases=4, workers=1)
    assert [("error" in r) for r in recs] == [False, False, True, False]
    assert recs[2]["metrics"] == {} and "sample 17" in recs[2]["error"]
    summ = sweep.summarise(recs)
    assert summ["failed"] == [{"id": recs[2]["id"], "error": recs[2]["error"]}]
    assert sum(next(iter(g["stats"].values()))["n"] for g in summ["groups"]) == 3
    monkeypatch.setitem(sweep.JOBS, "disturbances", job)
    again = sweep.run_sweep(design, tmp_path, n_cases=4, workers=1, resume=True)
    assert again[2]["error"] == recs[2]["error"]  # finished: not recomputed

    def wrong(d, c):
        raise DesignError("x.toml: [sea] bad")

    monkeypatch.setitem(sweep.JOBS, "disturbances", wrong)
    with pytest.raises(DesignError, match="bad"):
        sweep.run_sweep(design, tmp_path / "b", n_cases=2, workers=1)


def test_unknown_controller_is_refused_up_front(tushev):
    sw = dataclasses.replace(
        tushev.sweep or Sweep(), job="closed_loop", controllers=("cascade", "pidd")
    )
    with pytest.raises(
        DesignError, match=r"\[sweep\] controllers: 'pidd' unknown \(known: .*cascade"
    ):
        sweep.cases(dataclasses.replace(tushev, sweep=sw, study=tushev.study))
