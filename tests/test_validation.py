"""Input validation: one reproducer per finding of the reliability and security specification.

Each test feeds ``seadrive`` (in-process, ``seadrive.cli.main``) what a careless user or an
attacker would and checks the outcome: bad input ends with exit status 2 and exactly one line
on stderr naming the file and the key and what was expected, never a traceback; a job far too
large is refused before it allocates; ``--dry-run`` refuses what the real run refuses and writes
nothing; valid designs a user writes on day one run.

Numbered as the specification's findings: 5 sizes, 6 non-finite inputs and results, 8
tracebacks, 11 the dry run, 13 valid day-one designs, 14 messages.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from seadrive.cli import main
from seadrive.config.errors import DesignError

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "designs"
BASE = DESIGNS / "tushev2015.toml"
ISS_L1 = "1 25544U 98067A   19366.82137887  .00016717  00000-0  10270-3 0  9129"
ISS_L2 = "2 25544  51.6392  96.6358 0005156  88.7140 271.4601 15.49497216  6061"
SMALL_STUDY = '[study]\naz_deg = { start = 0, stop = 90, step = 90 }\nel_deg = { start = 0, stop = 60, step = 60 }\n' \
              'duration_s = 4.0\ndt_s = 0.01\n'


def run(argv: list[str], timeout_s: int = 30) -> tuple[int, str, str]:
    """``seadrive argv`` in this process: (exit status, stderr, stdout); a hang fails after ``timeout_s``."""
    err, out = io.StringIO(), io.StringIO()

    def hang(*_):
        raise TimeoutError(f"seadrive {' '.join(argv)} did not return within {timeout_s} s")

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(timeout_s)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                rc = main(argv)
            except SystemExit as exc:
                rc = exc.code if isinstance(exc.code, int) else 1
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return rc, err.getvalue(), out.getvalue()


def refused(argv: list[str], *needles: str, timeout_s: int = 30) -> str:
    """Run ``argv``; require exit 2 and one line on stderr containing every needle; return the line."""
    rc, err, _ = run(argv, timeout_s)
    lines = err.strip().splitlines()
    assert rc == 2, (argv, rc, err)
    assert len(lines) == 1 and lines[0].startswith("seadrive: error: "), err
    assert "Traceback" not in err and "numerical failure" not in err, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def derived(tmp: Path, name: str, body: str, base: Path = BASE) -> Path:
    """A design file ``name.toml`` in ``tmp`` that extends ``base`` with ``body``."""
    p = tmp / f"{name}.toml"
    p.write_text(f'[design]\nbase = "{base}"\nname = "{name}"\n{body}')
    return p


def tle_with(l2: str) -> str:
    from seadrive.world.targets import _tle_checksum

    return l2[:68] + _tle_checksum(l2)


# =====================================================================================
# 5. jobs far too large: refused before allocating, with the estimate and the key
# =====================================================================================
@pytest.mark.parametrize(
    ("cmd", "body", "key"),
    [
        ("simulate", "[simulation]\nduration_s = 1e6\n", "[simulation] duration_s"),
        ("reference", '[target]\nkind = "fixed"\naz_deg = 10.0\nel_deg = 30.0\nduration_s = 1e9\n', "[target] duration_s"),
        ("disturbances", "[study]\naz_deg = { start = 0, stop = 359.9999, step = 1e-4 }\n"
                         "el_deg = { start = 0, stop = 90, step = 1e-4 }\n", "[study] az_deg / el_deg"),
        ("sweep", "[sweep]\nseeds = 1000000000000\n", "[sweep] seeds"),
        ("simulate", "[drive.azimuth]\nsample_rate_hz = 1e6\n[drive.elevation]\nsample_rate_hz = 1e6\n"
                     "[simulation]\nduration_s = 3600.0\n", "[simulation] duration_s"),
    ],
)
def test_huge_jobs_are_refused_with_the_estimate_and_the_key(tmp_path, cmd, body, key):
    p = derived(tmp_path, "huge", body)
    for dry in (["--dry-run"], []):  # the real run refuses before creating anything, as the dry run does
        line = refused([cmd, str(p), "--out", str(tmp_path / "o"), "--quiet", *dry], str(p), key, "of memory",
                       "more than the memory available", timeout_s=60)
        assert not (tmp_path / "o").exists(), line


def test_absurd_rates_and_delays_are_refused_by_the_loader(tmp_path):
    for body, key in (("[drive.azimuth]\nsample_rate_hz = 1e9\n", "[drive.azimuth] sample_rate_hz"),
                      ("[drive.azimuth]\nsample_rate_hz = 1e308\n[drive.elevation]\nsample_rate_hz = 1e308\n",
                       "sample_rate_hz = 1e+308"),
                      ("[drive.azimuth]\ndelay_s = 1e6\n", "[drive.azimuth] delay_s")):
        p = derived(tmp_path, "rate", body)
        refused(["simulate", str(p), "--dry-run", "--out", str(tmp_path / "o")], str(p), key, "expected")


def test_max_memory_and_max_hours_limit_an_ordinary_job(tmp_path):
    out = str(tmp_path / "o")
    line = refused(["simulate", str(BASE), "--dry-run", "--out", out, "--max-memory", "10M"],
                   "more than --max-memory 10M", "[simulation] duration_s")
    assert "MiB of memory" in line
    refused(["simulate", str(BASE), "--dry-run", "--out", out, "--max-hours", "1e-5"], "more than --max-hours",
            "[simulation] duration_s")
    refused(["simulate", str(BASE), "--dry-run", "--out", out, "--max-memory", "lots"], "--max-memory 'lots'")
    rc, err, _ = run(["simulate", str(BASE), "--dry-run", "--out", out, "--max-memory", "64G", "--max-hours", "2"])
    assert rc == 0, err


def test_the_estimate_grows_with_the_job_and_follows_the_measured_coefficients():
    """The memory model: per-sample coefficient x samples (linear), workers x process size."""
    import dataclasses

    from seadrive.config.loader import load_design
    from seadrive.jobs.preflight import PROCESS_BYTES, SIM_BYTES_PER_SAMPLE, job_needs

    d = load_design(BASE)
    one = job_needs(d, "simulate:compare")[0].bytes
    d10 = dataclasses.replace(d, simulation=dataclasses.replace(d.simulation, duration_s=600.0))
    ten = job_needs(d10, "simulate:compare")[0].bytes
    assert ten - one == pytest.approx(540.0 * 2000.0 * SIM_BYTES_PER_SAMPLE, rel=1e-12)
    g2 = job_needs(d, "simulate:grid", workers=2)[0]
    g4 = job_needs(d, "simulate:grid", workers=4)[0]
    per_run = (60.0 * 2000.0 + 1 + 0.0005 * 2000.0) * SIM_BYTES_PER_SAMPLE
    assert g4.bytes - g2.bytes == pytest.approx(2 * (per_run + PROCESS_BYTES), rel=1e-12)


def test_workers_are_never_more_than_the_points(tmp_path, monkeypatch):
    """``--workers 5000`` on a 4-point grid starts 4 processes (the estimate says so, and run_grid does)."""
    import concurrent.futures as cf

    import seadrive.analysis.grid as grid
    from seadrive.config.loader import load_design
    from seadrive.jobs.preflight import job_needs

    p = derived(tmp_path, "four", SMALL_STUDY)
    d = load_design(p)
    assert "4 grid points on 4 processes" in job_needs(d, "simulate:grid", workers=5000)[0].what

    class Result:
        def __init__(self, target):
            self.info = {"loop_s": 0.0}
            self.target = target

        def to_dict(self):
            stats = {"rms": 1.0, "p95": 1.0, "max": 2.0}
            return {"pointing_error_arcsec": {k: stats for k in ("los", "total_los", "azimuth", "elevation")},
                    "torque_peak_nm": {"azimuth": 1.0, "elevation": 1.0},
                    "saturated_fraction": {"azimuth": 0.0, "elevation": 0.0}}

    class FakeSim:  # the grid's bookkeeping without building a closed loop
        name, variable_inertia, symbolic, controller = "fake", True, True, None

        def __init__(self, design, *a, **k):
            self.design = design

        def run(self, target, label=""):
            return Result(target)

    started = []

    class SerialPool:
        def __init__(self, max_workers, mp_context=None, initializer=None, initargs=()):
            started.append(max_workers)
            if initializer is not None:
                initializer(*initargs)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def submit(self, fn, *args):
            f = cf.Future()
            f.set_result(fn(*args))
            return f

    monkeypatch.setattr(grid, "Simulator", FakeSim)
    monkeypatch.setattr(cf, "ProcessPoolExecutor", SerialPool)
    doc = grid.run_grid(d, tmp_path / "g", workers=5000, quiet=True).to_dict()
    assert started == [4] and doc["workers"] == 4
    # 8. a stored point of the wrong structure (and one with the right key but a NaN) is recomputed
    pdir = next((tmp_path / "g" / "simulate_grid_points").iterdir())
    files = sorted(pdir.glob("*.json"))
    key = json.loads(files[0].read_text())["key"]
    files[0].write_text(json.dumps(["not", "a", "point"]))
    files[1].write_text(json.dumps({"key": key, "pointing_error_arcsec": {"los": "x"}}))
    files[2].write_text(json.dumps({**json.loads(files[2].read_text()), "torque_peak_nm": {"azimuth": "x"}}))
    started.clear()
    doc = grid.run_grid(d, tmp_path / "g", workers=5000, quiet=True).to_dict()
    assert started == [3] and doc["pointing_error_arcsec"]["los"]["rms"] == [[1.0, 1.0], [1.0, 1.0]]


@pytest.mark.parametrize("kind", ["fifo", "device", "folder", "large"])
@pytest.mark.parametrize("role", ["design", "base", "tle", "rao"])
def test_non_regular_and_oversized_input_files_are_refused_before_reading(tmp_path, kind, role):
    from seadrive.config.files import MAX_DATA_BYTES, MAX_DESIGN_BYTES

    bad = tmp_path / "bad"
    if kind == "fifo":
        os.mkfifo(bad)
    elif kind == "device":
        bad = Path("/dev/zero")
    elif kind == "folder":
        bad.mkdir()
    else:
        with open(bad, "wb") as fh:  # sparse: nothing is written but the size
            fh.truncate((MAX_DATA_BYTES if role in ("tle", "rao") else MAX_DESIGN_BYTES) + 1)
    if role == "design":
        path = bad
    elif role == "base":
        path = tmp_path / "d.toml"
        path.write_text(f'[design]\nbase = "{bad}"\n')
    elif role == "tle":
        path = derived(tmp_path, "d", f'[target]\ntle_file = "{bad}"\n', DESIGNS / "leo_pass.toml")
    else:
        path = derived(tmp_path, "d", f'[sea]\nrao_csv = "{bad}"\n', DESIGNS / "tushev2015_irregular.toml")
    cmd = "reference" if role == "tle" else "disturbances"
    expect = {"fifo": "FIFO", "device": "character device", "folder": "a folder", "large": "expected a"}[kind]
    line = refused([cmd, str(path), "--dry-run", "--out", str(tmp_path / "o")], str(path), expect, timeout_s=20)
    if role in ("tle", "rao"):
        assert ("[target] tle_file" if role == "tle" else "[sea] rao_csv") in line


# =====================================================================================
# 6. non-finite inputs and results
# =====================================================================================
def test_tle_with_a_letter_in_a_numeric_field_and_a_valid_checksum_is_refused(tmp_path):
    from seadrive.world.targets import _tle_checksum, read_tle

    bad = tle_with(ISS_L2[:8] + " 51.6A92" + ISS_L2[16:])
    assert _tle_checksum(bad) == bad[68]  # the checksum alone lets it through
    f = tmp_path / "bad.tle"
    f.write_text(f"ISS\n{ISS_L1}\n{bad}\n")
    with pytest.raises(DesignError, match=r"columns 9-17 \(inclination\) = ' 51.6A92 ': expected NNN.NNNN"):
        read_tle(f)
    f.write_text(f"ISS\n{ISS_L1}\n{ISS_L2}\n")
    assert read_tle(f)[2] == ISS_L2
    p = derived(tmp_path, "tle", f'[target]\ntle_file = "{f.with_name("x.tle")}"\nsatellite = "ISS"\n',
                DESIGNS / "leo_pass.toml")
    (tmp_path / "x.tle").write_text(f"ISS\n{ISS_L1}\n{bad}\n")
    for cmd in ("reference", "simulate"):
        refused([cmd, str(p), "--dry-run", "--out", str(tmp_path / "o")], str(p), "[target] tle_file", "inclination")


@pytest.mark.parametrize(
    ("field", "edit"),
    [
        ("eccentricity", lambda l2: l2[:26] + "0O05156" + l2[33:]),  # letter O for zero
        ("mean motion", lambda l2: l2[:52] + "15.4949721x" + l2[63:]),
        ("inclination", lambda l2: l2[:8] + " 191.0000"[1:] + l2[16:]),  # 191 deg: out of range
    ],
)
def test_tle_grammar_refuses_each_field(field, edit):
    from seadrive.world.tle import check_tle

    check_tle(ISS_L1, ISS_L2)
    with pytest.raises(DesignError, match=f"\\({field}\\)"):
        check_tle(ISS_L1, tle_with(edit(ISS_L2)))


@pytest.mark.parametrize(
    ("row", "what"),
    [
        ("roll,nan,0.5,1.0,10", "heading_deg = 'nan'"),
        ("roll,inf,0.5,1.0,10", "heading_deg = 'inf'"),
        ("roll,180,0.5,1e308,10", "amplitude = '1e308'"),
        ("roll,180,0.5,-1,10", "amplitude = '-1'"),
        ("roll,180,1e-300,1.0,10", "omega_rad_s = '1e-300'"),
        ('roll,180,0.5,"1.0\n2.0",10', "line 2: unexpected end of data"),  # a quoted newline
    ],
)
def test_rao_table_values_are_finite_and_in_range(tmp_path, row, what):
    f = tmp_path / "rao.csv"
    f.write_text(f"motion,heading_deg,omega_rad_s,amplitude,phase_deg\n{row}\nroll,180,0.6,1.0,10\n")
    p = derived(tmp_path, "rao", f'[sea]\nrao_csv = "{f}"\n', DESIGNS / "tushev2015_irregular.toml")
    for cmd in ("disturbances", "simulate"):
        refused([cmd, str(p), "--dry-run", "--out", str(tmp_path / "o")], str(p), "[sea] rao_csv", what)


def test_seeds_are_64_bit_integers(tmp_path):
    ok = derived(tmp_path, "ok", f"[loads.azimuth]\nwind_seed = {2**63 - 1}\n")
    assert run(["disturbances", str(ok), "--dry-run", "--out", str(tmp_path / "o")])[0] == 0
    for body, key in ((f"[loads.azimuth]\nwind_seed = {2**64}\n", "[loads.azimuth] wind_seed"),
                      (f"[simulation]\nseed = {2**63}\n", "[simulation] seed")):
        refused(["disturbances", str(derived(tmp_path, "big", body)), "--dry-run"], key, "within 64 bits")


def test_sweep_seeds_stay_64_bit(tmp_path):
    body = f"[sea]\nseed = {2**63 - 2}\n[sweep]\nseeds = 3\n"
    p = derived(tmp_path, "swseed", body, DESIGNS / "tushev2015_irregular.toml")
    refused(["sweep", str(p), "--dry-run", "--out", str(tmp_path / "o")], str(p), "[sea] seed = 9223372036854775806",
            "would use seed 9223372036854775808", "within 64 bits")
    ok = derived(tmp_path, "swok", body.replace("seeds = 3", "seeds = 2"), DESIGNS / "tushev2015_irregular.toml")
    assert run(["sweep", str(ok), "--dry-run", "--out", str(tmp_path / "o")])[0] == 0


@pytest.mark.parametrize("stage", ["disturbances", "reference"])
def test_a_non_finite_result_ends_the_command_naming_the_stage(tmp_path, monkeypatch, stage):
    """The guard at the end of each stage: a NaN in the result is exit 2, not a JSON of nulls."""
    import seadrive.analysis.study as study
    import seadrive.jobs.reference as jref

    p = derived(tmp_path, "nan", SMALL_STUDY)
    if stage == "disturbances":
        real = study.disturbance_study

        def poisoned(*a, **k):
            import dataclasses

            r = real(*a, **k)
            return dataclasses.replace(r, el_max=r.el_max * np.nan)

        monkeypatch.setattr(study, "disturbance_study", poisoned)
        expect = "disturbance study: el_max is NaN or infinite at 4 of 4 values"
    else:
        real = jref.reference_demand

        def poisoned(*a, **k):
            import dataclasses

            r = real(*a, **k)
            return dataclasses.replace(r, az_torque=np.where(r.az_torque > 0, np.inf, r.az_torque))

        monkeypatch.setattr(jref, "reference_demand", poisoned)
        expect = "reference demand: az_torque is NaN or infinite"
    refused([stage, str(p), "--out", str(tmp_path / "o"), "--quiet", "--no-cache"], str(p), expect, timeout_s=120)
    assert not (tmp_path / "o" / f"{stage}.json").exists()


# =====================================================================================
# 8. what used to be tracebacks
# =====================================================================================
@pytest.mark.parametrize(
    ("body", "needles"),
    [
        ("[loads.azimuth]\nwind_seed = " + "9" * 400 + "\n", ("[loads.azimuth] wind_seed", "(400 characters)")),
        ("[loads.azimuth]\nwind_amplitude_nm = " + "9" * 400 + "\n", ("wind_amplitude_nm", "expected a finite number")),
        ("[drive.azimuth]\nstiffness_nm_rad = 1e308\n", ("[drive.azimuth] stiffness_nm_rad", "expected")),
        ("[mount.elevation]\ninertia = 1e-300\n", ("[mount.elevation] inertia", "expected")),
        ("[loads.azimuth]\nwind_amplitude_nm = 1e308\n", ("[loads.azimuth] wind_amplitude_nm", "expected")),
    ],
)
def test_values_that_were_tracebacks_are_one_line(tmp_path, body, needles):
    p = derived(tmp_path, "tb", body)
    for cmd in ("models", "disturbances", "simulate"):
        refused([cmd, str(p), "--out", str(tmp_path / "o"), "--quiet"], str(p), *needles)


def test_base_into_a_symlink_loop(tmp_path):
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    p = tmp_path / "d.toml"
    p.write_text('[design]\nbase = "a"\n')
    refused(["disturbances", str(p), "--dry-run"], str(p), "[design] base = 'a'", "symbolic-link loop")
    refused(["disturbances", str(tmp_path / "a"), "--dry-run"], "symbolic-link loop")


def test_a_garbage_sweep_manifest_on_resume(tmp_path):
    p = derived(tmp_path, "sw", "[sweep]\nseeds = 2\nduration_s = 2.0\n")
    out = tmp_path / "o"
    out.mkdir()
    (out / "sweep.jsonl").write_text('{"id": "stored"}\n')  # a stored record: --resume reads the manifest
    for garbage, why in (("{not json", "unreadable (JSONDecodeError)"), ("[1, 2]", "another design"),
                         ("\udcff", "unreadable")):
        (out / "sweep_manifest.json").write_bytes(garbage.encode("utf-8", "surrogateescape"))
        refused(["sweep", str(p), "--resume", "--out", str(out), "--quiet", "--workers", "1"],
                "sweep_manifest.json" if "unreadable" in why else str(out), why, "--force")
    (out / "sweep_manifest.json").unlink()
    (out / "sweep.jsonl").write_text('[1]\n')  # a record that is JSON but not a record
    refused(["sweep", str(p), "--resume", "--out", str(out), "--quiet", "--workers", "1"], "sweep.jsonl: line 1",
            "damaged record")


# =====================================================================================
# 11. --dry-run: every check of the real run, nothing written
# =====================================================================================
COMMANDS = ["disturbances", "reference", "models", "design", "simulate", "sweep", "report"]


@pytest.mark.parametrize("cmd", COMMANDS)
def test_dry_run_writes_nothing_not_even_the_folder(tmp_path, cmd):
    out = tmp_path / "deep" / "out"
    rc, err, outtxt = run([cmd, str(BASE), "--dry-run", "--out", str(out)])
    assert rc == 0, err
    assert "dry run, nothing computed" in outtxt
    assert not (tmp_path / "deep").exists()


@pytest.mark.parametrize(
    ("design", "body", "cmd", "needles"),
    [
        (BASE, "[drive.elevation]\nsample_rate_hz = 1000.0\n", ["simulate"],
         ("[drive.elevation] sample_rate_hz = 1000", "expected the azimuth's 2000 Hz")),
        (DESIGNS / "tushev2015_mpc.toml", "[controller.mpc]\nrate_hz = 300.0\n", ["simulate"],
         ("[controller.mpc] rate_hz = 300", "divided by a whole number")),
        (BASE, "[controller.mpc]\nrate_hz = 300.0\n", ["simulate", "--controller", "mpc"],
         ("[controller.mpc] rate_hz = 300",)),
        (BASE, "[controller.mpc]\nrate_hz = 300.0\n", ["simulate", "--compare-inertia"],
         ("[controller.mpc] rate_hz = 300",)),
        (BASE, '[controller]\ndefault = "nosuch"\n', ["simulate"],
         ("[controller] default = 'nosuch'", "expected a controller name")),
    ],
)
def test_dry_run_refuses_what_the_real_run_refuses(tmp_path, design, body, cmd, needles):
    p = derived(tmp_path, "x", body, design)
    out = tmp_path / "o"
    dry = refused([*cmd, str(p), "--dry-run", "--out", str(out)], str(p), *needles)
    real = refused([*cmd, str(p), "--out", str(out), "--quiet"], str(p), *needles, timeout_s=120)
    assert dry == real and not out.exists()


def test_dry_run_of_the_report_refuses_a_job_the_report_would_list_as_failed(tmp_path):
    p = derived(tmp_path, "r", "[drive.elevation]\nsample_rate_hz = 1000.0\n")
    refused(["report", str(p), "--dry-run", "--out", str(tmp_path / "o")], str(p), "[drive.elevation] sample_rate_hz")


def test_read_only_out_folder_is_refused_in_the_dry_run(tmp_path):
    """An output folder the results cannot be written to: one this user may not write (non-root:
    a 0555 folder), or one on a read-only file system (root, who may write any folder: a read-only
    tmpfs mounted in a private mount namespace of a child process, gone with it)."""
    import shutil

    design = tmp_path / "d.toml"
    design.write_text(BASE.read_text())
    ro = tmp_path / "ro"
    ro.mkdir()
    argv = ["disturbances", str(design), "--dry-run", "--out", str(ro / "sub")]
    if os.geteuid() != 0:
        ro.chmod(0o555)
        try:
            rc, err, _ = run(argv)
        finally:
            ro.chmod(stat.S_IRWXU)
        expect = f"{ro}: not writable by you"
    else:
        if shutil.which("unshare") is None:
            pytest.skip("root without unshare(1): no read-only folder can be made for this user")
        code = f"import sys; from seadrive.cli import main; sys.exit(main({argv!r}))"
        script = 'mount -t tmpfs -o ro,size=64k tmpfs "$1" && exec "$2" -c "$3"'
        r = subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c", script, "sh", str(ro),
                            sys.executable, code], capture_output=True, text=True, timeout=120)
        rc, err = r.returncode, r.stderr
        expect = f"{ro}: on a read-only file system"
    assert rc == 2 and err.count("\n") == 1, err
    assert expect in err and "--out another folder" in err, err
    assert not (ro / "sub").exists()


# =====================================================================================
# 13. valid designs a user writes on day one run
# =====================================================================================
def test_no_yaw_gives_no_azimuth_torque_and_the_reference_summary_says_so(tmp_path):
    """Yaw amplitude 0: with an untilted azimuth axis the fixed-axes azimuth torque is -J u_az.w' = -J yaw''
    = 0 exactly (the paper's study); the reference's summary divides by it no more."""
    from seadrive.analysis.study import disturbance_study
    from seadrive.config.loader import load_design

    p = derived(tmp_path, "noyaw", SMALL_STUDY + "[ship.yaw]\namplitude_deg = 0.0\n")
    res = disturbance_study(load_design(p))
    assert np.max(res.az_const_max) == 0.0 and np.max(res.az_var_max) == 0.0
    assert np.min(res.el_max) > 0.0  # roll and pitch still act on the elevation axis
    rc, err, out = run(["reference", str(p), "--out", str(tmp_path / "r"), "--no-cache"], 300)
    assert rc == 0, err
    assert "no ship-motion disturbance torque on the azimuth (no yaw)" in out


def test_no_azimuth_friction_and_no_wind_runs_reference_and_report(tmp_path):
    p = derived(tmp_path, "nofric", SMALL_STUDY + "[loads.azimuth]\ndry_friction_nm = 0.0\nstatic_friction_nm = 0.0\n"
                                                  "wind_amplitude_nm = 0.0\n")
    rc, err, out = run(["report", str(p), "--only", "reference", "--out", str(tmp_path / "rep"), "--no-cache"], 300)
    assert rc == 0, err
    assert "with no azimuth friction or wind" in out  # the reference job's summary, echoed by the report
    page = (tmp_path / "rep" / "report.html").read_text()
    assert "with no azimuth friction or wind" in page and "FAILED" not in page


# =====================================================================================
# 14. messages
# =====================================================================================
def test_sgp4_errors_name_the_design_file(tmp_path):
    decayed = tle_with(ISS_L2[:26] + "9905156" + ISS_L2[33:])  # perigee inside the Earth: SGP4 error 6
    (tmp_path / "d.tle").write_text(f"DECAYED\n{ISS_L1}\n{decayed}\n")
    p = derived(tmp_path, "sgp", f'[target]\ntle_file = "{tmp_path / "d.tle"}"\nsatellite = "DECAYED"\n',
                DESIGNS / "leo_pass.toml")
    refused(["reference", str(p), "--dry-run", "--out", str(tmp_path / "o")], str(p), "SGP4 error 6")


def test_find_pass_errors_name_the_design_file(tmp_path):
    from seadrive.config.loader import load_design
    from seadrive.world.targets import SatelliteTarget

    d = load_design(DESIGNS / "leo_pass.toml")
    sat = SatelliteTarget(ISS_L1, ISS_L2, "2020-01-02T08:25:00Z", source=d.source)
    with pytest.raises(DesignError, match=f"^{d.source}: \\[target\\] satellite .*no complete pass above 89.9 deg"):
        sat.find_pass(d.ship, 89.9, search_s=600.0)


def test_empty_controller_names_the_key(tmp_path):
    p = derived(tmp_path, "c", '[controller]\ndefault = ""\n')
    refused(["disturbances", str(p), "--dry-run"], str(p), "[controller]: default = ''", "expected the name")
    refused(["simulate", str(BASE), "--controller", "", "--dry-run"], "--controller = ''", "expected a controller name")


def test_utf8_byte_order_mark_is_accepted(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + BASE.read_bytes())
    rc, err, _ = run(["disturbances", str(p), "--dry-run", "--out", str(tmp_path / "o")])
    assert rc == 0, err
    p.write_bytes(b"\xef\xbb\xbf\xff" + BASE.read_bytes())
    refused(["disturbances", str(p), "--dry-run"], str(p), "not UTF-8 text")


def test_out_at_a_regular_file_is_one_clear_line(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    refused(["disturbances", str(BASE), "--out", str(f)], f"{f}: a file, not a folder", "--out another folder")
    refused(["disturbances", str(BASE), "--out", str(f / "sub"), "--dry-run"], f"{f}: a file, not a folder")
    assert f.read_text() == "x"


@pytest.mark.parametrize("cmd", [["simulate", "--grid"], ["sweep"]])
def test_negative_workers_are_refused(tmp_path, cmd):
    refused([*cmd, str(BASE), "--workers", "-1", "--dry-run"], "--workers -1: expected a whole number >= 0")


def test_a_bound_violated_by_an_inherited_value_says_where_it_came_from(tmp_path):
    p = derived(tmp_path, "inh", "[loads.azimuth]\ndry_friction_nm = 120.0\n")
    refused(["disturbances", str(p), "--dry-run"], str(p), "static_friction_nm = 60: expected >= dry_friction_nm = 120",
            f"static_friction_nm is inherited from the base file {BASE}")
    own = derived(tmp_path, "own", "[loads.azimuth]\ndry_friction_nm = 120.0\nstatic_friction_nm = 60.0\n")
    line = refused(["disturbances", str(own), "--dry-run"], "static_friction_nm = 60")
    assert "inherited" not in line


def test_several_missing_keys_are_reported_together(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text("[mount.azimuth]\ninertia_el90 = 1.0\n[mount.elevation]\n[drive.azimuth]\ntorque_max_nm = 1.0\n"
                 "[drive.elevation]\n")
    refused(["disturbances", str(p), "--dry-run"], str(p), "missing required keys and tables (5)",
            "[mount.azimuth] inertia_el0 (kg*m^2)", "[mount.elevation] inertia", "[drive.azimuth] speed_max_deg_s",
            "[drive.elevation] torque_max_nm", "[drive.elevation] speed_max_deg_s")
    p.write_text(BASE.read_text().replace("inertia_el0 = 1600.0", ""))
    refused(["disturbances", str(p), "--dry-run"], "[mount.azimuth] inertia_el0: missing required key")


# the tracking camera's bad input: each refused with one line naming the key, and the value just
# inside each limit accepted (the check is where the specification puts it, not broader)
TRACKER = DESIGNS / "tushev2015_tracker.toml"


@pytest.mark.parametrize(
    ("body", "ok", "needles"),
    [  # bandwidth_hz = 0.2 Hz, 100 Hz frames, 3 x the RSS of the default [ins] errors = 187.4 arcsec
        ("[tracker]\nrate_hz = 0.39\nexposure_s = 0.002\n", "[tracker]\nrate_hz = 0.4\n",
         ("[tracker]: rate_hz = 0.39", "expected a frame rate >= 2 x the outer loop's bandwidth_hz = 0.2 Hz")),
        ("[tracker]\nlatency_s = 0.1001\n", "[tracker]\nlatency_s = 0.1\n",
         ("[tracker]: latency_s = 0.1001", "expected <= 10 frame periods (0.1 s at 100 Hz)")),
        ("[tracker]\nfov_arcsec = 187.0\n", "[tracker]\nfov_arcsec = 188.0\n",
         ("[tracker] fov_arcsec = 187", "expected a field at least the open-loop (INS) pointing error",
          "187.4 arcsec")),
        ("[tracker]\nnoise_arcsec = -0.1\n", "[tracker]\nnoise_arcsec = 0.0\n",
         ("[tracker] noise_arcsec = -0.1", "expected a finite number >= 0")),
    ],
)
def test_bad_tracking_camera_is_one_line_naming_the_key(tmp_path, body, ok, needles):
    p = derived(tmp_path, "cam", body, TRACKER)
    refused(["simulate", str(p), "--dry-run", "--out", str(tmp_path / "o")], str(p), *needles)
    from seadrive.config.loader import load_design

    assert load_design(derived(tmp_path, "camok", ok, TRACKER)).tracker is not None


def test_a_fine_azimuth_grid_is_named_as_what_to_change():
    """The study's memory is its samples times its azimuths: where the azimuths' share dominates,
    the estimate names the az_deg grid's step (not only duration_s); where it does not, duration_s."""
    import dataclasses

    from seadrive.config.loader import load_design
    from seadrive.config.schema import Range
    from seadrive.jobs.preflight import job_needs

    d = load_design("designs/tushev2015.toml")
    fine = dataclasses.replace(d, study=dataclasses.replace(d.study, az_deg=Range(0.0, 90.0, 1e-4)))
    [need] = job_needs(fine, "reference")
    assert "az_deg" in need.key and "step" in need.key
    [need] = job_needs(d, "reference")
    assert need.key == "[study] duration_s (or a larger dt_s)"
