"""Sweeps and workers under misuse: concurrent runs, bad Dask addresses, a killed parent, a
resume without its manifest.

Truths checked: two sweeps into one folder: the second stops at once (or with ``--wait``
resumes after the first and computes nothing), every case stored exactly once; duplicated
records in a file count once; every kind of bad Dask address (refused, silent, an HTTP
server, a garbage greeting, a bad URL) is one line and exit 2 well within 60 s, and with
``--force`` leaves a finished sweep byte for byte as it was; ``kill -9`` of a sweep, of a
grid and of a fork-server pool leaves no worker alive after a few seconds; ``--resume``
without the manifest, or with records of another design, is refused.
"""

from __future__ import annotations

import dataclasses
import http.server
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest

from seadrive.analysis import cluster, sweep
from seadrive.cli import main
from seadrive.config.errors import DesignError
from seadrive.config.loader import load_design
from test_sweep import small_sweep_text

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def design_path(tmp_path_factory) -> Path:
    """The shipped irregular design with a small, fast [sweep] (cases of ~0.06 s)."""
    p = tmp_path_factory.mktemp("design") / "small_sweep.toml"
    p.write_text(small_sweep_text())
    return p


@pytest.fixture(scope="module")
def design(design_path):
    return load_design(design_path)


@pytest.fixture(scope="module")
def finished(design, tmp_path_factory) -> Path:
    """A finished 4-case sweep (records, manifest, summary written by the command)."""
    out = tmp_path_factory.mktemp("finished")
    assert main(["sweep", str(design.source), "--out", str(out), "--cases", "4", "-q"]) == 0
    return out


def _ids(folder: Path) -> list[str]:
    return [json.loads(x)["id"] for x in (folder / sweep.RECORDS).read_text().splitlines()]


# ---------------------------------------------------------------- two runs, one folder
def test_two_sweeps_into_one_folder_store_each_case_once(design_path, tmp_path, capsys):
    out, n = tmp_path / "out", 60
    first = subprocess.Popen([sys.executable, "-m", "seadrive.cli", "sweep", str(design_path), "--out", str(out),
                              "--cases", str(n), "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        rec = out / sweep.RECORDS
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and first.poll() is None and not (rec.exists() and rec.read_bytes()):
            time.sleep(0.02)
        assert first.poll() is None, first.communicate()  # the first run is inside its sweep
        t0 = time.monotonic()
        assert main(["sweep", str(design_path), "--out", str(out), "--cases", str(n), "--resume", "-q"]) == 2
        assert time.monotonic() - t0 < 10
        err = capsys.readouterr().err
        assert f"another seadrive run (pid {first.pid})" in err and len(err.strip().splitlines()) == 1
        # with --wait: after the first, a resume that finds every case done
        assert main(["sweep", str(design_path), "--out", str(out), "--cases", str(n), "--resume", "--wait", "-q"]) == 0
        assert first.wait(timeout=120) == 0
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    ids = _ids(out)
    assert len(ids) == n and set(Counter(ids).values()) == {1}
    assert {c.id for c in sweep.cases(load_design(design_path), n)} == set(ids)


def test_duplicated_records_count_once(design, tmp_path):
    recs = sweep.run_sweep(design, tmp_path, n_cases=4, workers=1)
    path = tmp_path / sweep.RECORDS
    lines = path.read_bytes()
    path.write_bytes(lines + lines)  # as two concurrent runs left it before the lock
    again = sweep.run_sweep(design, tmp_path, n_cases=4, workers=1, resume=True)
    assert [r["id"] for r in again] == [r["id"] for r in recs]
    summ = sweep.summarise(again)
    assert summ["cases"] == 4 and sum(g["stats"]["el_max_nm"]["n"] for g in summ["groups"]) == 4


# ---------------------------------------------------------------- Dask addresses
class _Listeners:
    """Loopback listeners started for the test (each accept loop bounded by the test's end)."""

    def __init__(self) -> None:
        self.closers: list = []

    def _tcp(self, on_accept) -> str:
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        s.listen(8)
        s.settimeout(0.2)
        stop = threading.Event()
        held: list[socket.socket] = []

        def loop() -> None:
            while not stop.is_set():
                try:
                    c, _ = s.accept()
                except OSError:
                    continue
                held.append(c)
                on_accept(c)

        th = threading.Thread(target=loop, daemon=True)
        th.start()

        def close() -> None:
            stop.set()
            th.join(5)
            for c in held:
                c.close()
            s.close()

        self.closers.append(close)
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"

    def refused(self) -> str:
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()  # nothing listens there now
        return f"tcp://127.0.0.1:{port}"

    def silent(self) -> str:
        return self._tcp(lambda c: None)  # accepts, never answers

    def garbage(self) -> str:
        return self._tcp(lambda c: c.sendall(b"HTTP/1.0 200 OK\r\n\r\n"))  # speaks first, not Dask

    def http(self) -> str:
        srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.BaseHTTPRequestHandler)
        th = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.1}, daemon=True)
        th.start()
        self.closers.append(lambda: (srv.shutdown(), srv.server_close(), th.join(5)))
        return f"tcp://127.0.0.1:{srv.server_address[1]}"

    def close(self) -> None:
        for c in self.closers:
            c()


@pytest.fixture
def listeners():
    ls = _Listeners()
    yield ls
    ls.close()


@pytest.mark.parametrize("kind", ["refused", "silent", "garbage", "http", "foo://bar:1", "", "inproc://nothing",
                                  "tcp://127.0.0.1:99999", "tcp://:8786", "tcp://127.0.0.1:port"])
def test_a_bad_dask_address_is_one_line_and_leaves_a_finished_sweep(design_path, finished, tmp_path, listeners,
                                                                    monkeypatch, capsys, kind):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 3.0)  # the silent listener: 3 s instead of 20
    address = getattr(listeners, kind)() if hasattr(listeners, kind) and kind.isalpha() else kind
    before = {p.name: p.read_bytes() for p in finished.iterdir() if p.is_file()}
    t0 = time.monotonic()
    code = main(["sweep", str(design_path), "--out", str(finished), "--cases", "4", "--force", "--dask", address, "-q"])
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err
    assert code == 2 and elapsed < 3.0 + 10
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err and "--dask" in err, err
    assert {p.name: p.read_bytes() for p in finished.iterdir() if p.is_file()} == before
    # and a fresh folder stays empty (nothing written before the connection)
    fresh = tmp_path / "fresh"
    assert main(["sweep", str(design_path), "--out", str(fresh), "--cases", "4", "--dask", address, "-q"]) == 2
    assert not fresh.exists()


# ---------------------------------------------------------------- workers die with the parent
def _children(pid: int) -> set[int]:
    """Every live descendant of ``pid`` (from /proc)."""
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            kids.setdefault(int(fields[1]), []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            out.add(c)
            todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has ended (its new parent may be slow to reap it)


def _kill_parent_and_watch(cmd: list[str], ready, n_workers: int, env=None) -> list[int]:
    """Start ``cmd``, wait until ``ready()`` and ``n_workers`` descendants, ``kill -9`` the
    parent alone; returns the descendants still alive 5 s later."""
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    try:
        deadline = time.monotonic() + 180
        workers: set[int] = set()
        while time.monotonic() < deadline and proc.poll() is None:
            workers = _children(proc.pid)
            if len(workers) >= n_workers and ready():
                break
            time.sleep(0.05)
        assert proc.poll() is None and len(workers) >= n_workers, proc.communicate()
        time.sleep(0.3)
        workers = _children(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)  # the parent only
        proc.wait(timeout=30)
        end = time.monotonic() + 5
        while time.monotonic() < end and any(_alive(p) for p in workers):
            time.sleep(0.1)
        return [p for p in workers if _alive(p)]
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # whatever this test started and is still there
        except ProcessLookupError:
            pass


def test_a_killed_sweep_leaves_no_worker(design_path, tmp_path):
    rec = tmp_path / "out" / sweep.RECORDS
    left = _kill_parent_and_watch(
        [sys.executable, "-m", "seadrive.cli", "sweep", str(design_path), "--out", str(tmp_path / "out"),
         "--cases", "2000", "--workers", "2", "-q"],
        lambda: rec.exists() and rec.read_bytes().count(b"\n") >= 2, 2)
    assert left == []


_FORKSERVER_SWEEP = """
import sys, threading
from seadrive.analysis import sweep
from seadrive.config.loader import load_design
threading.Thread(target=threading.Event().wait, daemon=True).start()  # a thread: the sweep uses a fork server
assert sweep._mp_context().get_start_method() == "forkserver"
sweep.run_sweep(load_design(sys.argv[1]), sys.argv[2], n_cases=2000, workers=2)
"""


def test_a_killed_sweep_leaves_no_fork_server_worker(design_path, tmp_path):
    rec = tmp_path / "out" / sweep.RECORDS
    left = _kill_parent_and_watch([sys.executable, "-c", _FORKSERVER_SWEEP, str(design_path), str(tmp_path / "out")],
                                  lambda: rec.exists() and rec.read_bytes().count(b"\n") >= 2, 3)
    assert left == []


_GRID = """
import os, sys, time
from pathlib import Path
import seadrive.analysis.grid as grid
from seadrive.config.loader import load_design

def slow_point(sim, a, e):  # a grid point that takes long: stands for a long closed-loop run
    (Path(sys.argv[2]) / f"started_{os.getpid()}").touch()
    if sys.argv[3] == "fork":
        return grid._in_fork(time.sleep, 600)  # the per-point child of a Python-stepped controller
    time.sleep(600)

grid._grid_point = slow_point
grid.run_grid(load_design(sys.argv[1]), Path(sys.argv[2]), workers=2, quiet=True)
"""


@pytest.mark.parametrize("mode", ["pool", "fork"])
def test_a_killed_grid_leaves_no_worker(tmp_path, mode):
    out = tmp_path / "out"
    out.mkdir()
    left = _kill_parent_and_watch([sys.executable, "-c", _GRID, str(ROOT / "designs" / "tushev2015.toml"), str(out),
                                   mode], lambda: len(list(out.glob("started_*"))) >= 2, 4 if mode == "fork" else 2)
    assert left == []


# ---------------------------------------------------------------- resume
def test_resume_needs_the_manifest_and_the_same_design(design, design_path, tmp_path, capsys):
    sweep.run_sweep(design, tmp_path, n_cases=4, workers=1)
    records = (tmp_path / sweep.RECORDS).read_bytes()
    manifest = tmp_path / sweep.MANIFEST
    kept = manifest.read_bytes()
    manifest.unlink()
    with pytest.raises(DesignError, match="sweep_manifest.json: missing"):
        sweep.run_sweep(design, tmp_path, n_cases=4, workers=1, resume=True)
    assert main(["sweep", str(design_path), "--out", str(tmp_path), "--cases", "4", "--resume", "-q"]) == 2
    assert "missing" in capsys.readouterr().err
    assert (tmp_path / sweep.RECORDS).read_bytes() == records
    # records of another design under this design's manifest (copied in): refused by their digest
    other = dataclasses.replace(design, mount=dataclasses.replace(
        design.mount, azimuth=dataclasses.replace(design.mount.azimuth, inertia_el0=design.mount.azimuth.inertia_el0 * 1.1)))
    elsewhere = tmp_path / "other"
    sweep.run_sweep(other, elsewhere, n_cases=4, workers=1)
    (tmp_path / sweep.RECORDS).write_bytes((elsewhere / sweep.RECORDS).read_bytes())
    manifest.write_bytes(kept)
    with pytest.raises(DesignError, match="made with another design"):
        sweep.run_sweep(design, tmp_path, n_cases=4, workers=1, resume=True)
    # and the other design's own manifest says so too
    manifest.write_bytes((elsewhere / sweep.MANIFEST).read_bytes())
    with pytest.raises(DesignError, match="another design"):
        sweep.run_sweep(design, tmp_path, n_cases=4, workers=1, resume=True)
    manifest.write_text("{not json")
    with pytest.raises(DesignError, match="unreadable"):
        sweep.run_sweep(design, tmp_path, n_cases=4, workers=1, resume=True)
