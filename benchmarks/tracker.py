"""Benchmark: what the tracking camera and its outer loop add to a closed-loop run.

Target (on-sky pointing specification): the camera loop adds <= 20 % to a 60 s cascade
simulation. Side by side in one process, each in its best configuration (simulators built and
compiled beforehand, caches warm): ``designs/tushev2015.toml`` (no camera) and
``designs/tushev2015_tracker.toml`` (100 Hz camera, the attitude estimator in the compiled
loop), same sea, seed and target, runs alternated; medians of the whole run (the scenario, the
loop, the metrics) and of its parts.

    .venv/bin/python benchmarks/tracker.py [--repeat 7] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

from seadrive.config.loader import load_design
from seadrive.sim.simulator import Simulator

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    sims = {
        "without camera": Simulator(load_design(ROOT / "designs" / "tushev2015.toml")),
        "with camera": Simulator(load_design(ROOT / "designs" / "tushev2015_tracker.toml")),
    }
    for s in sims.values():  # warm: the compiled libraries, the first scenario
        s.run()
    times: dict[str, dict[str, list[float]]] = {k: {"run_s": [], "inputs_s": [], "loop_s": []} for k in sims}
    results = {}
    for _ in range(args.repeat):
        for name, sim in sims.items():
            sim.__dict__.pop("_conditions", None)  # every run builds its scenario anew (the INS, the sea ...)
            t0 = time.perf_counter()
            r = sim.run()
            times[name]["run_s"].append(time.perf_counter() - t0)
            times[name]["inputs_s"].append(r.info["inputs_s"])
            times[name]["loop_s"].append(r.info["loop_s"])
            results[name] = r.errors.stats["total_los"]
    med = {k: {p: statistics.median(v) for p, v in d.items()} for k, d in times.items()}
    ratio = med["with camera"]["run_s"] / med["without camera"]["run_s"]
    doc = {
        "medians_s": med,
        "ratio_run": ratio,
        "ratio_loop": med["with camera"]["loop_s"] / med["without camera"]["loop_s"],
        "target_ratio": 1.2,
        "met": ratio <= 1.2,
        "repeat": args.repeat,
        "load_1min": os.getloadavg()[0],
        "total_los_rms_arcsec": {k: v.rms for k, v in results.items()},
    }
    if args.json:
        print(json.dumps(doc, indent=1))
        return
    for k, m in med.items():
        print(f"{k:<16} run {m['run_s']:.3f} s (scenario {m['inputs_s']:.3f}, loop {m['loop_s']:.3f}), "
              f"total_los RMS {results[k].rms:.3g} arcsec")
    print(f"camera loop / no camera: {ratio:.3f} (whole run), {doc['ratio_loop']:.3f} (loop); target <= 1.2: "
          f"{'met' if doc['met'] else 'NOT met'} (load {doc['load_1min']:.1f}, medians of {args.repeat})")


if __name__ == "__main__":
    main()
