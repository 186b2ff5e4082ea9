"""Benchmark: ``seadrive tune`` on the default design (tuning by optimisation over the plant family).

Target: ``seadrive tune designs/tushev2015.toml`` (the cascade, the default ``[tune]``: 3 starts,
300 derivative-free evaluations per start after the CasADi-gradient stage, the check on every
study elevation and plant, the before/after closed-loop runs) in <= 5 min on 2 cores. The wall
time and the process' CPU time are both given: on a shared machine the wall time is the CPU
time divided by the share of a core the process got (the runner records the load average).
``quick``: the LQG is not tuned (the cascade alone, the target's run).

    .venv/bin/python benchmarks/tune.py [--quick] [--json]
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from pathlib import Path

from _common import ROOT, entry
from seadrive.config import load_design
from seadrive.jobs.tune import job_tune


def _timed(design, controller: str) -> tuple[float, float, object]:
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        out = job_tune(design, Path(tmp), controller=controller, simulate=True, quiet=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), out["result"]


def run(quick: bool = False) -> list[dict]:
    """The benchmark's entries (``benchmarks/_common.py``)."""
    d = load_design(ROOT / "designs" / "tushev2015.toml")
    out = []
    for controller in ("cascade",) if quick else ("cascade", "lqg"):
        wall, cpu, res = _timed(d, controller)
        wb, wa = res.worst("before"), res.worst("after")
        details = {"cpu_s": cpu, "search_and_check_s": res.wall_s, "plants": len(res.cases),
                   "evaluations": sum(len(r.trials) for r in res.search.values()),
                   "predicted_worst_los_before_arcsec": wb["los_rms_arcsec"],
                   "predicted_worst_los_after_arcsec": wa["los_rms_arcsec"], "margins_hold_after": res.holds("after")}
        out.append(entry(f"tune_{controller}_s", f"seadrive tune tushev2015 --controller {controller} (search, check on "
                         f"{len(res.cases)} plants x {len(res.check_el_deg)} elevations, before/after runs)", wall, "s",
                         target=("<=", 300.0) if controller == "cascade" else None, details=details))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the cascade only")
    ap.add_argument("--json", action="store_true", help="print the entries as JSON")
    args = ap.parse_args()
    entries = run(quick=args.quick)
    if args.json:
        print(json.dumps(entries, indent=1))
        return
    for e in entries:
        d = e["details"]
        print(f"{e['label']}: wall {e['value']:.1f} s (target {e['target']['value'] if e['target'] else '-'}), CPU "
              f"{d['cpu_s']:.1f} s; predicted worst LOS {d['predicted_worst_los_before_arcsec']:.3f} -> "
              f"{d['predicted_worst_los_after_arcsec']:.3f} arcsec, margins "
              f"{'hold' if d['margins_hold_after'] else 'DO NOT hold'} on every plant")


if __name__ == "__main__":
    main()
