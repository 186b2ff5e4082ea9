"""What the benchmark modules share: the entry format of ``benchmarks/results.json``, timing
helpers and the machine's state. Not a benchmark itself (the runner skips ``_*.py``).

An entry (one figure) is a dict:

``name``
    Identifier, unique within its benchmark module (``osqp_n20_median_us``).
``label``
    One line for people: what was measured.
``value``, ``unit``
    The figure (a float; ``None`` when it could not be measured, then ``note`` says why).
``kind``
    ``"time"`` (an absolute time), ``"ratio"`` (peer time / seadrive time on equal work),
    ``"accuracy"`` (an agreement or tracking figure) or ``"count"``.
``target``
    ``{"op": "<=" | ">=", "value": x}`` or ``None``; ``met`` is then ``True``/``False``
    (``None`` without a target or without a value).
``equal_work``
    Ratios only (required): what is the same on both sides (samples, problem, model,
    tolerance, configuration).
``differs``
    What is not the same and cannot be (``""`` when nothing).
``details``
    Optional dict of supporting numbers (p99, iterations, samples, repeats, both medians,
    ``cpu_median_us`` / ``ratio_of_cpu_medians``: process CPU time, shown beside the wall time).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT / "src") not in sys.path:
    sys.path.insert(0, str(ROOT / "src"))

KINDS = ("time", "ratio", "accuracy", "count")


def entry(
    name: str,
    label: str,
    value: float | None,
    unit: str,
    *,
    kind: str = "time",
    target: tuple[str, float] | None = None,
    equal_work: str | None = None,
    differs: str = "",
    details: dict | None = None,
    note: str = "",
) -> dict:
    """One figure of ``results.json`` (format in the module docstring).

    Parameters
    ----------
    target
        ``("<=", x)`` or ``(">=", x)``: the figure meets its target when ``value op x``.
    """
    if kind not in KINDS:
        raise ValueError(f"entry {name}: kind {kind!r}: expected one of {KINDS}")
    if kind == "ratio" and not equal_work:
        raise ValueError(f"entry {name}: a ratio needs equal_work (what is the same on both sides)")
    v = None if value is None or not math.isfinite(float(value)) else float(value)
    tgt = None
    met = None
    if target is not None:
        op, x = target
        if op not in ("<=", ">="):
            raise ValueError(f"entry {name}: target op {op!r}: expected '<=' or '>='")
        tgt = {"op": op, "value": float(x)}
        if v is not None:
            met = bool(v <= x) if op == "<=" else bool(v >= x)
    out = {"name": name, "label": label, "value": v, "unit": unit, "kind": kind, "target": tgt, "met": met}
    if kind == "ratio":
        out["equal_work"] = equal_work
        out["differs"] = differs
    elif equal_work:
        out["equal_work"] = equal_work
        out["differs"] = differs
    if details:
        out["details"] = details
    if note:
        out["note"] = note
    return out


def median_time(fn: Callable[[], object], repeat: int) -> tuple[float, list[float]]:
    """Median wall time (s) of ``repeat`` calls of ``fn`` and all the times."""
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), ts


def load_average() -> list[float]:
    """The 1, 5 and 15 minute load averages."""
    return [round(x, 2) for x in os.getloadavg()]


def quiet_warnings() -> None:
    """Peers warn about things that do not matter here (unbounded rows, deprecations)."""
    import warnings

    warnings.simplefilter("ignore")


def private_cache(name: str) -> Path:
    """A folder for a peer's generated and compiled code that is a folder, not one library
    (acados' solver), inside seadrive's checked code cache: owned by this user and writable by
    nobody else (code is loaded from it). One library goes into the cache itself
    (``seadrive.io.cache.code_cache().library``: content-addressed and verified)."""
    from seadrive.io.cache import cache_dir

    p = cache_dir() / name
    p.mkdir(mode=0o700, parents=True, exist_ok=True)
    for q in (p.parent, p):
        st = q.stat()
        if st.st_uid != os.getuid() or st.st_mode & 0o022:
            raise RuntimeError(f"{q}: not a private folder of this user (owner {st.st_uid}, mode {oct(st.st_mode)})")
    return p


def main_of(run: Callable[[bool], list[dict]], doc: str, quick_help: str) -> None:
    """A benchmark's command line: ``--quick`` (``quick_help``), then one JSON entry a line."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=quick_help)
    args = ap.parse_args()
    for e in run(args.quick):
        print(json.dumps(e))
