"""Design iteration: how long an engineer waits for ``seadrive report`` and the MPC grid.

Each figure is the wall time of the command as a user types it, in a fresh process (the
installed ``seadrive`` of this checkout), on ``designs/tushev2015.toml``, with a per-user
cache folder of its own (``SEADRIVE_CACHE``, empty at the start: no compiled loop, no cached
controller, no stored result, as on a clean clone after ``make``):

* ``report_clean_s``: ``seadrive report designs/tushev2015.toml`` into a new folder;
* ``report_rerun_s``: the same again into another new folder (every job's result reused
  from the result cache, ``seadrive.jobs.resultcache``; ``details`` counts reused/computed
  from the report's table of runs);
* ``report_gain_changed_s``: a design that differs only by one controller gain
  (``[controller.cascade.elevation] position_bandwidth_hz`` 3.75 -> 3.5, the same name):
  only the jobs that read ``[controller]`` are computed, the others reused;
(The MPC grid's figure is ``benchmarks/mpc_grid.py``.)

Beside each wall time, ``details`` gives the CPU time of the command and its children (user +
system) and every job's wall time from the report. The machine's load average is recorded by
the runner; on shared cores the wall time is what the user waits, the CPU time the work done.

    python benchmarks/iteration.py [--quick] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import ROOT, entry

SEADRIVE = Path(sys.executable).with_name("seadrive")
GAIN_KEY = ("controller.cascade.elevation", "position_bandwidth_hz", 3.75, 3.5)


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def timed(args: list[str], cache: Path) -> tuple[float, float]:
    """``(wall_s, cpu_s)`` of ``seadrive *args`` with the cache folder ``cache``; raises on failure."""
    env = dict(os.environ, SEADRIVE_CACHE=str(cache), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    c0, t0 = _children_cpu(), time.perf_counter()
    r = subprocess.run([str(SEADRIVE), *args], cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if r.returncode != 0:
        raise RuntimeError(f"seadrive {' '.join(args)} failed ({r.returncode}): {(r.stderr or r.stdout)[-400:]}")
    return wall, cpu


def report_runs(html: Path) -> dict[str, tuple[float, str]]:
    """``{command: (wall s, "computed" | "reused ...")}`` from a report's table of runs."""
    text = html.read_text()
    i = text.find("The commands run for this report")
    rows = re.findall(r"<tr>(.*?)</tr>", text[max(0, i - 200): i + 20000], re.S)
    out = {}
    for r in rows:
        cells = [re.sub(r"<[^>]+>", "", c).strip() for c in re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", r, re.S)]
        if len(cells) >= 3 and cells[0] != "command":
            try:
                out[cells[0]] = (float(cells[1]), cells[2])
            except ValueError:
                continue
    return out


def _report_entry(name: str, label: str, wall: float, cpu: float, html: Path, target: float) -> dict:
    runs = report_runs(html)
    reused = sorted(k for k, (_, how) in runs.items() if how.startswith("reused"))
    computed = sorted(k for k, (_, how) in runs.items() if not how.startswith("reused"))
    return entry(name, label, wall, "s", target=("<=", target),
                 details={"cpu_s": cpu, "jobs_s": {k: v[0] for k, v in runs.items()}, "reused": reused,
                          "computed": computed})


def gain_changed_design(folder: Path) -> Path:
    """A design file in ``folder``: tushev2015 with one gain changed (same name)."""
    sec, key, old, new = GAIN_KEY
    base = (ROOT / "designs" / "tushev2015.toml").read_text()
    pattern = re.compile(rf"(\[{re.escape(sec)}\][^\[]*?\n{key}\s*=\s*){old}\b")
    text, n = pattern.subn(rf"\g<1>{new}", base, count=1)
    if n != 1:
        raise RuntimeError(f"[{sec}] {key} = {old} not found in designs/tushev2015.toml")
    p = folder / "tushev2015.toml"
    p.write_text(text)
    for f in ("rao_csv", "tle_file"):  # files the design names, next to it
        for m in re.findall(rf'{f}\s*=\s*"([^"]+)"', text):
            src = ROOT / "designs" / m
            if src.is_file() and not Path(m).is_absolute():
                (folder / m).parent.mkdir(parents=True, exist_ok=True)
                (folder / m).write_bytes(src.read_bytes())
    return p


def run(quick: bool = False) -> list[dict]:
    """The benchmark's entries (``benchmarks/_common.py``)."""
    out = []
    with tempfile.TemporaryDirectory(prefix="seadrive-iter-") as tmp:
        tmp = Path(tmp)
        cache = tmp / "cache"  # a fresh per-user cache: nothing compiled, cached or stored yet
        design = "designs/tushev2015.toml"
        wall, cpu = timed(["report", design, "--out", str(tmp / "r1"), "-q"], cache)
        out.append(_report_entry("report_clean_s", "seadrive report tushev2015 on a clean clone (empty cache), wall",
                                 wall, cpu, tmp / "r1" / "report.html", 90.0))
        wall, cpu = timed(["report", design, "--out", str(tmp / "r2"), "-q"], cache)
        out.append(_report_entry("report_rerun_s", "the same report re-run unchanged into another folder, wall",
                                 wall, cpu, tmp / "r2" / "report.html", 5.0))
        changed = gain_changed_design(tmp)
        wall, cpu = timed(["report", str(changed), "--out", str(tmp / "r3"), "-q"], cache)
        sec, key, old, new = GAIN_KEY
        out.append(_report_entry("report_gain_changed_s", f"the report with one gain changed ([{sec}] {key} "
                                 f"{old:g} -> {new:g}), wall", wall, cpu, tmp / "r3" / "report.html", 45.0))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the same (the figures have no smaller form)")
    ap.add_argument("--json", action="store_true", help="print the entries as JSON")
    args = ap.parse_args()
    for e in run(quick=args.quick):
        if args.json:
            print(json.dumps(e))
        else:
            t = e["target"]
            print(f"{e['label']}: {e['value']:.1f} s (target <= {t['value']:g}: {'met' if e['met'] else 'MISSED'}), "
                  f"CPU {e['details']['cpu_s']:.1f} s; reused {e['details'].get('reused', '-')}")


if __name__ == "__main__":
    main()
