"""``seadrive report``: every job the design supports into one folder, then ``report.html``."""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import html
import io
import multiprocessing as mp
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..config.errors import DesignError
from ..config.loader import load_design
from ..config.schema import Design
from ..io.console import _ticking
from ..io.outputs import write_text
from ..report.context import REPORT_FILE, SECTIONS, Context
from ..report.html import render_html
from .base import begin
from .registry import JOBS, available_jobs, planned_jobs
from .resultcache import run_cached

__all__ = [
    "build_report",
]


# --------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------
def job_report(design: Design, folder: Path, *, quiet: bool = False, only: list[str] | None = None,
               workers: int | None = None) -> dict[str, Any]:
    """Run every command the design supports into ``folder`` and write the self-contained ``report.html``."""

    return build_report(design, folder, quiet=quiet, only=only, workers=workers)


def cmd_report(args: argparse.Namespace) -> int:
    from .registry import parse_only, planned_jobs, report_files, report_jobs

    only = parse_only(args.only, report_jobs())
    if args.workers is not None and args.workers < 0:
        raise DesignError(f"--workers {args.workers}: expected a number of processes >= 0 (0: the default, [simulation] workers or one per CPU core)")
    design = load_design(args.design)
    todo, _ = planned_jobs(design, only)
    # sizes refused up front; a job whose inputs it refuses is listed in the report (and --dry-run refuses it)
    folder = begin(args, design.name, report_files(design, only), [(design, k) for k in todo], inputs=False)
    build_report(design, folder, quiet=args.quiet, only=only, use_cache=not args.no_cache, workers=args.workers)
    return 0


def _report_args(p: argparse.ArgumentParser) -> None:
    from .registry import report_jobs

    p.add_argument("--only", metavar="JOBS", default=None,
                   help="run only these commands, comma-separated, from: " + ", ".join(report_jobs())
                   + " (default: every one the design supports)")
    p.add_argument("--workers", type=int, metavar="N", default=None,
                   help="the most jobs busy at a time (processes): jobs that do not depend on each other run side "
                        "by side (default: [simulation] workers, else one per CPU core; 1: one job after the other)")


def _run_jobs(
    design: Design, folder: Path, todo: list[str], *, quiet: bool, echo: bool = True, desc: str = "report",
    use_cache: bool = True, workers: int | None = 1,
) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Run the jobs ``todo``; returns ``({key: result}, [failure messages])``, both in ``todo`` order.

    A job that refuses the design (:class:`DesignError`) is recorded and the others still run.
    ``workers``: the most processes busy at a time (``None`` or 0: ``[simulation] workers``,
    else one per core); above 1 the jobs run side by side in forked processes
    (:mod:`seadrive.jobs.parallel`), with the same results, printed in the same order.
    """
    from ..io.console import _say, progress

    avail = available_jobs()
    results: dict[str, dict[str, Any]] = {}
    failures: list[str] = []
    slots = _slots(design, workers)
    if slots > 1 and len(todo) > 1 and "fork" in mp.get_all_start_methods():
        return _run_side_by_side(design, folder, todo, slots, quiet=quiet, echo=echo, desc=desc, use_cache=use_cache)
    with progress(total=len(todo), quiet=quiet, desc=desc, unit="job") as bar:
        for key in todo:
            bar.set_description(f"{desc}: {key.replace(':', ' ')}")
            t0 = time.perf_counter()
            buf = io.StringIO()
            try:
                with contextlib.redirect_stdout(buf), _ticking(bar):
                    res = run_cached(key, avail[key], design, folder, quiet=quiet, use_cache=use_cache,
                                     **JOBS[key].kwargs)
            except DesignError as exc:
                failures.append(f"{key.replace(':', ' ')}: {exc}")
                bar.update(1)
                continue
            dt = time.perf_counter() - t0
            results[key] = dict(res or {})
            results[key]["_stdout"] = res.get("_stdout", buf.getvalue())
            results[key]["_seconds"] = dt
            if echo and buf.getvalue():
                bar.clear()
                _say(quiet, buf.getvalue().rstrip("\n"))
            bar.update(1)
    return results, failures


def _slots(design: Design, workers: int | None) -> int:
    """The most processes busy at a time: ``workers``, else ``[simulation] workers``, else one per core."""
    if workers:
        return max(1, int(workers))
    sim = getattr(design, "simulation", None)
    return max(1, int(getattr(sim, "workers", 0) or 0) or os.cpu_count() or 1)


def _run_side_by_side(
    design: Design, folder: Path, todo: list[str], slots: int, *, quiet: bool, echo: bool, desc: str,
    use_cache: bool,
) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """:func:`_run_jobs` with the jobs in forked processes, ``slots`` busy at most."""
    from ..io.console import _say, progress
    from .parallel import run_side_by_side
    from .preflight import job_needs
    from .resultcache import code_digest

    avail = available_jobs()
    code_digest()  # once here, not in every job's process

    def run(key: str) -> dict[str, Any]:
        return run_cached(key, avail[key], design, folder, quiet=quiet, use_cache=use_cache, **JOBS[key].kwargs)

    estimate = {}
    for k in todo:
        try:
            estimate[k] = sum(n.seconds for n in job_needs(design, k))
        except (ValueError, DesignError):
            estimate[k] = 0.0
    sim = getattr(design, "simulation", None)
    pool_size = int(getattr(sim, "workers", 0) or 0) or os.cpu_count() or 1
    results: dict[str, dict[str, Any]] = {}
    failures: list[str] = []
    with progress(total=len(todo), quiet=quiet, desc=desc, unit="job") as bar:
        bar.set_description(f"{desc}: {len(todo)} jobs on {slots} processes")
        outcomes = run_side_by_side(
            todo, run, slots=slots, pool_size=pool_size, after={k: JOBS[k].after for k in todo},
            pools={k for k in todo if JOBS[k].pool}, estimate=estimate, tick=bar.refresh)
        for key, kind, payload, out, dt in outcomes:
            if kind == "refused":
                failures.append(f"{key.replace(':', ' ')}: {payload}")
                bar.update(1)
                continue
            results[key] = dict(payload)
            results[key]["_stdout"] = payload.get("_stdout", out)
            results[key]["_seconds"] = dt
            if echo and out:
                bar.clear()
                _say(quiet, out.rstrip("\n"))
            bar.update(1)
    return results, failures


def build_report(
    design: Design, folder: Path, *, quiet: bool = False, only: Sequence[str] | None = None, use_cache: bool = True,
    workers: int | None = None,
) -> dict[str, Any]:
    """Run every job the design supports (or the job keys ``only``) into ``folder``; write ``report.html``.

    A job whose inputs (and seadrive's code) are unchanged since it last ran is not run again:
    its files come from the result cache (:mod:`seadrive.jobs.resultcache`), unless ``use_cache``
    is false; the report's table of runs says which. Jobs that do not depend on each other run
    side by side on ``workers`` processes (default ``[simulation] workers``, else one per core;
    1: one after the other).

    Returns
    -------
    dict
        ``{"files": [...], "sections": [keys shown], "missing": [notes], "seconds": {job: s}}``.
    """
    from importlib.metadata import PackageNotFoundError, version

    try:
        __version__ = version("seadrive")
    except PackageNotFoundError:  # pragma: no cover (source tree without install)
        __version__ = "unknown"
    t_start = time.perf_counter()
    todo, notes = planned_jobs(design, only)
    results, failures = _run_jobs(design, folder, todo, quiet=quiet, use_cache=use_cache, workers=workers)
    notes = [f"FAILED {f}" for f in failures] + notes
    ctx = Context(design=design, folder=folder, results=results)
    shown: list[tuple[str, str, list[str]]] = []
    if failures:
        shown.append(("problems", "Problems", [
            ctx.text("These commands refused the design; their sections are missing or incomplete:"),
            "<ul>" + "".join(f"<li>{html.escape(f)}</li>" for f in failures) + "</ul>",
        ]))
    for s in SECTIONS:
        if s.jobs and s.jobs[0] not in results:
            continue
        blocks = s.build(ctx)
        if blocks:
            shown.append((s.key, s.title, blocks))
    run_rows = [(n.replace(":", " --").replace("_", "-"), f"{r['_seconds']:.2f}",
                 "reused (inputs unchanged)" if r.get("_cached") else "computed",
                 ", ".join(Path(f).name for f in r.get("files", []))) for n, r in results.items()]
    if run_rows:
        blocks = [ctx.table(["command", "wall time (s)", "result", "files written"], run_rows,
                            "The commands run for this report", num_cols=(1,))]
        for n, r in results.items():
            if r["_stdout"].strip():
                blocks.append(f"<h3>seadrive {html.escape(n)}</h3>" + ctx.pre(r["_stdout"].rstrip()))
        shown.append(("runs", "Command summaries", blocks))
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    page = render_html(
        f"seadrive design review: {design.name}",
        f"{design.source} · seadrive {__version__} · {stamp}",
        shown,
        notes,
    )
    path = write_text(folder / REPORT_FILE, page)
    total = time.perf_counter() - t_start
    from ..io.console import _say

    _say(quiet, f"wrote {path} ({len(page) / 1e6:.1f} MB, {len(shown)} sections, {ctx._n_fig} figures, "
                f"{ctx._n_tab} tables) in {total:.1f} s")
    if failures:
        more = f" (and {len(failures) - 1} more)" if len(failures) > 1 else ""
        raise DesignError(f"{failures[0]}{more}; the report without it is in {path}")
    return {
        "files": [path],
        "sections": [k for k, _, _ in shown],
        "missing": notes,
        "seconds": {n: r["_seconds"] for n, r in results.items()},
        "reused": [n for n, r in results.items() if r.get("_cached")],
    }
