"""Benchmark: what the tracking camera and its outer loop add to a closed-loop run.

Target (on-sky pointing specification): the camera loop adds <= 20 % to a 60 s cascade
simulation. Side by side in one process, each in its best configuration (simulators built and
compiled beforehand, caches warm): ``designs/tushev2015.toml`` (no camera) and
``designs/tushev2015_tracker.toml`` (100 Hz camera, the attitude estimator in the compiled
loop), same sea, seed and target, runs alternated; medians of the whole run (the scenario, the
loop, the metrics) and of its parts.

    .venv/bin/python benchmarks/tracker.py [--repeat 7] [--json]

``make bench`` runs it through :func:`run` (entries ``sim_60s_tracker_run_s`` and
``ratio_tracker_over_plain_run``, the target).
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
#: the specification's target: the camera loop adds <= 20 % to the run
TARGET = 1.2


def measure(repeat: int = 7) -> dict:
    """Both simulators built and warmed, then ``repeat`` alternated runs of each: the medians
    (wall and process CPU time, s) of the whole run and its parts, their ratios, the load."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    sims = {
        "without camera": Simulator(load_design(ROOT / "designs" / "tushev2015.toml")),
        "with camera": Simulator(load_design(ROOT / "designs" / "tushev2015_tracker.toml")),
    }
    for s in sims.values():  # warm: the compiled libraries, the first scenario
        s.run()
    times: dict[str, dict[str, list[float]]] = {k: {"run_s": [], "cpu_s": [], "inputs_s": [], "loop_s": []} for k in sims}
    results = {}
    load0 = os.getloadavg()[0]
    for _ in range(repeat):
        for name, sim in sims.items():
            sim.__dict__.pop("_conditions", None)  # every run builds its scenario anew (the INS, the sea ...)
            t0, c0 = time.perf_counter(), time.process_time()
            r = sim.run()
            times[name]["run_s"].append(time.perf_counter() - t0)
            times[name]["cpu_s"].append(time.process_time() - c0)
            times[name]["inputs_s"].append(r.info["inputs_s"])
            times[name]["loop_s"].append(r.info["loop_s"])
            results[name] = r.errors.stats["total_los"]
    med = {k: {p: statistics.median(v) for p, v in d.items()} for k, d in times.items()}
    ratio = med["with camera"]["run_s"] / med["without camera"]["run_s"]
    return {
        "medians_s": med,
        "ratio_run": ratio,
        "ratio_cpu": med["with camera"]["cpu_s"] / med["without camera"]["cpu_s"],
        "ratio_loop": med["with camera"]["loop_s"] / med["without camera"]["loop_s"],
        "target_ratio": TARGET,
        "met": ratio <= TARGET,
        "repeat": repeat,
        "load_1min": [round(load0, 2), round(os.getloadavg()[0], 2)],
        "total_los_rms_arcsec": {k: v.rms for k, v in results.items()},
    }


def run(quick: bool = False) -> list[dict]:
    """The benchmark's entries (``benchmarks/_common.py``): the ratio against its target and both
    runs' medians. ``quick``: 3 runs of each instead of 7."""
    from _common import entry

    doc = measure(3 if quick else 7)
    med = doc["medians_s"]
    details = {"medians_s": med, "ratio_of_cpu_medians": doc["ratio_cpu"], "ratio_loop": doc["ratio_loop"],
               "repeat": doc["repeat"], "load_1min_start_end": doc["load_1min"],
               "total_los_rms_arcsec": doc["total_los_rms_arcsec"]}
    return [
        entry("sim_60s_tracker_run_s", "60 s cascade run with the 100 Hz camera and its outer loop (tushev2015_tracker)",
              med["with camera"]["run_s"], "s", details={"cpu_median_s": med["with camera"]["cpu_s"]}),
        entry("ratio_tracker_over_plain_run", "60 s cascade run: with the camera loop / without (whole run)",
              doc["ratio_run"], "x", kind="ratio", target=("<=", TARGET),
              equal_work="the same design, controller, compiled backend, sea, seed, target and 60 s at 2 kHz; "
                         "both simulators built and warm, runs alternated in one process, medians",
              differs="the camera side also runs the camera, the attitude estimator and the reference correction "
                      "(what is measured)", details=details),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    doc = measure(args.repeat)
    med = doc["medians_s"]
    if args.json:
        print(json.dumps(doc, indent=1))
        return
    for k, m in med.items():
        print(f"{k:<16} run {m['run_s']:.3f} s (CPU {m['cpu_s']:.3f}; scenario {m['inputs_s']:.3f}, loop {m['loop_s']:.3f}), "
              f"total_los RMS {doc['total_los_rms_arcsec'][k]:.3g} arcsec")
    print(f"camera loop / no camera: {doc['ratio_run']:.3f} (whole run; CPU {doc['ratio_cpu']:.3f}), {doc['ratio_loop']:.3f} "
          f"(loop); target <= {TARGET}: {'met' if doc['met'] else 'NOT met'} (load {doc['load_1min']}, medians of {args.repeat})")


if __name__ == "__main__":
    main()
