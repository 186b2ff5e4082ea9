"""The ``seadrive`` command line: one sub-command per job, each a thin wrapper over the library.

Every command takes a design file, writes into ``--out`` (default ``results/<design>/``)
atomically, refuses to overwrite a finished result without ``--force``, and ends a bad
design file with one line on stderr and exit status 2 (never a traceback).

Each job is a function ``job_<name>(design, folder, *, quiet, ...) -> dict`` that the
report reuses; the ``cmd_<name>`` functions only parse arguments.
"""

from __future__ import annotations

import argparse
import contextvars
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .config import Design, DesignError, load_design
from .outputs import claim as _claim_outputs
from .outputs import out_dir, save_figure, write_json

__all__ = ["main", "job_disturbances"]


def _say(quiet: bool, *lines: str) -> None:
    if not quiet:
        for line in lines:
            print(line)


# --------------------------------------------------------------------------------------
# CLI-wide behaviour: progress display, --quiet, --dry-run (issue: report)
# --------------------------------------------------------------------------------------
def interactive() -> bool:
    """True when stdout and stderr are both terminals (only then are progress bars drawn)."""
    try:
        return sys.stdout.isatty() and sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed streams
        return False


def progress(iterable: Any = None, *, quiet: bool, total: int | None = None, desc: str = "", unit: str = "it") -> Any:
    """A tqdm progress bar on stderr for anything longer than a couple of seconds.

    Silent under ``--quiet`` and whenever stdout or stderr is not a terminal (pipes, CI,
    notebooks, tests). Use as ``for x in progress(items, quiet=quiet, desc="grid"):`` or as a
    context manager with ``.update(n)``.
    """
    from tqdm import tqdm

    return tqdm(
        iterable, total=total, desc=desc, unit=unit, file=sys.stderr, leave=False,
        dynamic_ncols=True, disable=quiet or not interactive(),
    )


_DRY_RUN: contextvars.ContextVar[bool] = contextvars.ContextVar("seadrive_dry_run", default=False)


class DryRunDone(Exception):
    """Raised by :func:`claim` under ``--dry-run``: the design loaded, the output folder is free."""


def claim(folder: Path, names: list[str], force: bool) -> None:
    """:func:`seadrive.outputs.claim`, and the end of a ``--dry-run``.

    Every command claims its output files after loading and checking the design and before
    any work, so ``--dry-run`` stops here: everything a command checks up front has been checked.
    """
    _claim_outputs(folder, names, force)
    if _DRY_RUN.get():
        raise DryRunDone(str(folder))


# --------------------------------------------------------------------------------------
# disturbances (issue: foundation)
# --------------------------------------------------------------------------------------
DISTURBANCE_FILES = [
    "disturbances.json",
    "disturbances_az_const_max.png",
    "disturbances_az_const_mean.png",
    "disturbances_az_var_max.png",
    "disturbances_az_var_mean.png",
    "disturbances_el_max.png",
    "disturbances_el_mean.png",
]


def job_disturbances(design: Design, folder: Path, *, quiet: bool = False) -> dict[str, Any]:
    """Run the paper's study, write ``disturbances.json`` and the surface PNGs, print Table III.

    Returns
    -------
    dict
        ``{"result": StudyResult, "files": [...], "summary": [rows]}``.
    """
    from . import plots
    from .disturbances import disturbance_study
    from .sea import ship_motion

    # the design's motion: [ship] harmonics, or one realisation of its [sea] ([sea] seed)
    res = disturbance_study(design, ship_motion(design))
    st = design.require("study")
    files = [write_json(folder / "disturbances.json", res.to_dict())]
    az_label = (
        "EL-axis azimuth from bow (deg)" if st.azimuth_of == "elevation_axis" else "LOS azimuth from bow (deg)"
    )
    el_label = "elevation above deck (deg)"
    j0, j90 = design.mount.azimuth.inertia_el0, design.mount.azimuth.j90
    figs = [
        ("az_const_max", res.az_const_max, f"Azimuth axis, constant J_az = {j0:g} kg m²: max |M|"),
        ("az_const_mean", res.az_const_mean, f"Azimuth axis, constant J_az = {j0:g} kg m²: mean |M|"),
        ("az_var_max", res.az_var_max, f"Azimuth axis, J_az(el) {j0:g}→{j90:g} kg m²: max |M| (paper Fig. 8)"),
        ("az_var_mean", res.az_var_mean, f"Azimuth axis, J_az(el) {j0:g}→{j90:g} kg m²: mean |M| (paper Fig. 9)"),
        ("el_max", res.el_max, "Elevation axis: max |M| (paper Fig. 10)"),
        ("el_mean", res.el_mean, "Elevation axis: mean |M| (paper Fig. 11)"),
    ]
    for key, z, title in figs:
        fig = plots.grid_surface(
            res.az_deg, res.el_deg, z, title=title, zlabel="torque (N·m)", az_label=az_label, el_label=el_label
        )
        files.append(save_figure(fig, folder / f"disturbances_{key}.png"))
    rows = res.summary_rows()
    lines = [
        f"Ship-motion disturbance torques, {design.name} ({st.duration_s:g} s at {st.dt_s:g} s per grid point, "
        f"{res.az_deg.size}x{res.el_deg.size} points; axes {st.axes}, {st.rates} rates)",
        f"{'axis':<10}{'quantity':<30}{'max N·m':>9} {'at az,el deg':>14}{'min N·m':>9} {'at az,el deg':>14}"
        f"{'dry friction / max':>20}",
    ]
    for r in rows:
        lines.append(
            f"{r['axis']:<10}{r['quantity']:<30}{r['max_nm']:9.2f} {_at(r['max_at']):>14}{r['min_nm']:9.2f} "
            f"{_at(r['min_at']):>14}{r['friction_over_max']:20.1f}"
        )
    lines.append(f"wrote {folder}/disturbances.json and {len(files) - 1} PNG surfaces")
    _say(quiet, *lines)
    return {"result": res, "files": files, "summary": rows}


def _at(p: tuple[float, float]) -> str:
    return f"{p[0]:g},{p[1]:g}"


def _prepared(args: argparse.Namespace, files: list[str], *sections: str) -> tuple[Design, Path]:
    """Load the design, require ``sections``, and claim ``files`` in the output folder
    (before any work, so that a refused run costs nothing)."""
    design = load_design(args.design)
    for name in sections:
        design.require(name)
    folder = out_dir(args.out, design.name)
    claim(folder, files, args.force)
    return design, folder


def cmd_disturbances(args: argparse.Namespace) -> int:
    design, folder = _prepared(args, DISTURBANCE_FILES, "study")
    job_disturbances(design, folder, quiet=args.quiet)
    return 0


# --------------------------------------------------------------------------------------
# design (issue: classical drive controllers)
# --------------------------------------------------------------------------------------
DESIGN_FILES = [
    "design.json",
    "design_bode.png",
    "design_nyquist.png",
    "design_steps.png",
    "design_sensitivity.png",
    "design_margins.png",
]


def job_design(design: Design, folder: Path, *, quiet: bool = False) -> dict[str, Any]:
    """Synthesise the cascade controller, write ``design.json`` and the PNGs, print the summary.

    Both schedules are evaluated on the variable-J plant; the design file's
    ``[controller.cascade] schedule`` is the main one, the other is reported beside it.
    """
    import numpy as np

    from . import design as dz

    spec = dz.cascade_spec(design)
    main = dz.design_cascade(design, spec.schedule)
    other = dz.design_cascade(design, "constant" if spec.schedule == "scheduled" else "scheduled", step=False)
    grid = [float(np.degrees(e)) for e in main.azimuth.el]
    els = sorted({grid[0], grid[len(grid) // 2], grid[-1]})
    los_az = design.study.los_az_deg() if design.study is not None else (0.0, 45.0, 90.0)
    azs = sorted({los_az[0], los_az[len(los_az) // 2], los_az[-1]})
    tracking = dz.predicted_tracking(main, [(a, e) for e in els for a in azs])
    files = [write_json(folder / "design.json", dz.design_document(main, other, tracking))]
    files.append(save_figure(dz.plot_bode(main), folder / "design_bode.png"))
    files.append(save_figure(dz.plot_nyquist(main), folder / "design_nyquist.png"))
    files.append(save_figure(dz.plot_steps(main), folder / "design_steps.png"))
    files.append(save_figure(dz.plot_sensitivity(main), folder / "design_sensitivity.png"))
    ordered = [main, other] if main.schedule == "constant" else [other, main]
    files.append(save_figure(dz.plot_margins(ordered), folder / "design_margins.png"))
    lines = dz.summary_lines(main, other, tracking)
    lines.append(f"wrote {folder}/design.json and {len(files) - 1} PNG figures")
    _say(quiet, *lines)
    return {"design": main, "alternative": other, "tracking": tracking, "files": files}


def cmd_design(args: argparse.Namespace) -> int:
    design, folder = _prepared(args, DESIGN_FILES, "drive")
    job_design(design, folder, quiet=args.quiet)
    return 0


# --------------------------------------------------------------------------------------
# parser
# --------------------------------------------------------------------------------------
def _common(p: argparse.ArgumentParser, multi: bool = False) -> None:
    if multi:
        p.add_argument("design", metavar="DESIGN", nargs="+", help="two or more design files (TOML)")
        out_help = "output folder (default: results/compare-<name>-<name>.../)"
    else:
        p.add_argument("design", metavar="DESIGN", help="design file (TOML), e.g. designs/tushev2015.toml")
        out_help = "output folder (default: results/<design name>/)"
    p.add_argument("--out", metavar="DIR", default=None, help=out_help)
    p.add_argument("--force", action="store_true", help="overwrite finished results in the output folder")
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors; no progress bars")
    p.add_argument(
        "--dry-run", action="store_true",
        help="load and check the design file(s) and the output folder, then stop without computing",
    )


COMMANDS: list[tuple[str, str, Callable[[argparse.ArgumentParser], None] | None, Callable[[argparse.Namespace], int]]] = [
    (
        "disturbances",
        "the paper's study: max and mean |M| of the ship-motion torques over the [study] grid "
        "(Table III), disturbances.json and surface PNGs",
        None,
        cmd_disturbances,
    ),
]


# --------------------------------------------------------------------------------------
# reference (issue: the reference and what it demands of the drives)
# --------------------------------------------------------------------------------------
REFERENCE_GRID_FILES = ["reference.json", "reference_limits.json", "reference_trackable.png"] + [
    f"reference_{a}_{q}.png" for a in ("az", "el") for q in ("rate", "accel", "torque")
]
REFERENCE_TARGET_FILES = ["reference.json", "reference_track.png"]


def _reference_grid(design: Design, grid: bool) -> bool:
    return grid or getattr(design, "target", None) is None


def job_reference(design: Design, folder: Path, *, quiet: bool = False, grid: bool = False) -> dict[str, Any]:
    """Reference demand: deck-frame rates, accelerations and motor torques against the drive limits.

    Over the ``[study]`` grid (``reference.json``, ``reference_limits.json`` with the highest
    trackable elevation per azimuth, demand and feasibility PNGs), or, when the design has a
    ``[target]`` (and not ``grid``), for that target's run (``reference.json`` with a 1 x 1
    grid at the target's highest elevation, ``reference_track.png``).
    """
    import numpy as np

    from . import kinematics as kin
    from .sea import ship_motion

    motion = ship_motion(design)  # [ship] harmonics, or one realisation of the [sea] ([sea] seed)
    files = []
    if _reference_grid(design, grid):
        design.require("study")
        design.require("drive")
        dem = kin.reference_demand(design, motion)
        files.append(write_json(folder / "reference.json", dem.to_dict()))
        files.append(write_json(folder / "reference_limits.json", {
            "az_deg": [float(a) for a in dem.az_deg],
            "azimuth_of": dem.azimuth_of,
            "highest_trackable_el_deg": dem.highest_el_deg,
            "limited_by": dem.limited_by,
            "tolerance_deg": 0.01,
            "drive_limits": dem.limits,
        }))
        for stem, fig in kin.demand_figures(dem, design.name).items():
            files.append(save_figure(fig, folder / f"{stem}.png"))
        lines = kin.demand_summary(design, dem)
    else:
        from .targets import from_design as target_from_design

        design.require("drive")
        tgt, duration, dt = target_from_design(design)
        t = np.arange(int(round(duration / dt)) + 1) * dt
        ref = kin.reference(design, tgt, t, motion=motion)
        dem = kin.target_demand(design, ref)
        files.append(write_json(folder / "reference.json", dem.to_dict()))
        dr = design.drive
        j_max = max(design.mount.azimuth.inertia_el0, design.mount.azimuth.j90)
        limits = {"az_rate": dr.azimuth.speed_max, "el_rate": dr.elevation.speed_max,
                  "az_accel": dr.azimuth.torque_max_nm / j_max, "el_accel": dr.elevation.torque_max_nm / design.mount.elevation.inertia}
        files.append(save_figure(ref.plot(limits=limits), folder / "reference_track.png"))
        epoch = ref.target.epoch_utc or "-"
        lines = [
            f"Reference demand, {design.name}: {ref.target.name}, {duration:g} s at {dt:g} s from {epoch}",
            f"  target: highest elevation {dem.el_deg[0]:.2f} deg at azimuth {dem.az_deg[0]:.2f} deg (earth)",
        ] + kin.demand_summary(design, dem)[1:]
    lines.append(f"wrote {folder}/reference.json and {sum(str(f).endswith('.png') for f in files)} PNGs")
    _say(quiet, *lines)
    return {"result": dem, "files": files, "summary": lines}


def cmd_reference(args: argparse.Namespace) -> int:
    design = load_design(args.design)
    grid = _reference_grid(design, args.grid)
    design.require("drive")
    if grid:
        design.require("study")
    folder = out_dir(args.out, design.name)
    claim(folder, REFERENCE_GRID_FILES if grid else REFERENCE_TARGET_FILES, args.force)
    job_reference(design, folder, quiet=args.quiet, grid=args.grid)
    return 0


def _reference_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--grid", action="store_true",
                   help="use the [study] grid even when the design has a [target] (default: the [target] if any)")


COMMANDS += [
    (
        "reference",
        "deck-frame reference of the [study] grid (or the [target]) under the ship's motion: axis rate, "
        "acceleration and motor torque demand (N·m) against the [drive] limits, the highest trackable "
        "elevation per azimuth; reference.json and demand/feasibility PNGs",
        _reference_args,
        cmd_reference,
    ),
]


# --------------------------------------------------------------------------------------
# report and compare (issue: report)
# --------------------------------------------------------------------------------------
def job_report(design: Design, folder: Path, *, quiet: bool = False, only: list[str] | None = None) -> dict[str, Any]:
    """Run every command the design supports into ``folder`` and write the self-contained ``report.html``."""
    from .report import build_report

    return build_report(design, folder, quiet=quiet, only=only)


def cmd_report(args: argparse.Namespace) -> int:
    from .report import parse_only, report_files, report_jobs

    only = parse_only(args.only, report_jobs())
    design = load_design(args.design)
    folder = out_dir(args.out, design.name)
    claim(folder, report_files(design, only), args.force)
    job_report(design, folder, quiet=args.quiet, only=only)
    return 0


def _report_args(p: argparse.ArgumentParser) -> None:
    from .report import report_jobs

    p.add_argument("--only", metavar="JOBS", default=None,
                   help="run only these commands, comma-separated, from: " + ", ".join(report_jobs())
                   + " (default: every one the design supports)")


def cmd_compare(args: argparse.Namespace) -> int:
    from .report import COMPARE_FILE, build_compare

    if len(args.design) < 2:
        raise DesignError("compare: expected two or more design files")
    designs = [load_design(p) for p in args.design]
    names = [d.name for d in designs]
    if len(set(names)) < len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise DesignError(f"compare: two designs are named {dup!r}: expected distinct [design] name values")
    from .report import COMPARE_JOBS, parse_only

    only = parse_only(args.only, list(COMPARE_JOBS))
    folder = out_dir(args.out, "compare-" + "-".join(names))
    claim(folder, [COMPARE_FILE, "compare.json"], args.force)
    build_compare(designs, folder, quiet=args.quiet, only=only)
    return 0


def _compare_args(p: argparse.ArgumentParser) -> None:
    from .report import COMPARE_JOBS

    p.add_argument("--only", metavar="JOBS", default=None,
                   help="run only these commands for each design, comma-separated, from: " + ", ".join(COMPARE_JOBS)
                   + " (default: all of them)")


COMMANDS += [
    (
        "report",
        "the design-review report: runs every command the design supports into the output folder "
        "and writes one self-contained report.html (figures embedded, opens from disk) beside their JSON",
        _report_args,
        cmd_report,
    ),
    (
        "compare",
        "key numbers and figures of two or more designs side by side (parameters that differ, "
        "disturbance torques in N·m, margins, pointing error in arcsec, peak torque in N·m): "
        "compare.html and compare.json; each design's results in a subfolder",
        _compare_args,
        cmd_compare,
    ),
]

# --------------------------------------------------------------------------------------
# models (issue: drive models)
# --------------------------------------------------------------------------------------
MODELS_FILES = ["models.json", "models_bode_azimuth.png", "models_bode_elevation.png"]


def job_models(design: Design, folder: Path, *, quiet: bool = False) -> dict[str, Any]:
    """Write ``models.json`` (torque -> load-speed model per axis and study elevation) and the
    Bode plots of the plant family; print a one-line summary per axis.

    Returns
    -------
    dict
        ``{"models": the models.json document, "files": [...]}``.
    """
    from .plant import bode_family_figure, models_document

    design.require("drive")
    st = design.require("study")
    doc = models_document(design)
    files = [write_json(folder / "models.json", doc)]
    for axis in ("azimuth", "elevation"):
        fig = bode_family_figure(design, axis, st.el_deg.values())
        files.append(save_figure(fig, folder / f"models_bode_{axis}.png"))
    lines = [f"Drive models, {design.name} (torque -> load speed, {len(doc['azimuth'])} study elevations)"]
    for axis, rows in doc.items():
        a, b = rows[0], rows[-1]
        res = (
            f"resonance {a['resonance_hz']:.1f} -> {b['resonance_hz']:.1f} Hz, anti-resonance "
            f"{a['antiresonance_hz']:.1f} -> {b['antiresonance_hz']:.1f} Hz"
            if a["resonance_hz"] is not None
            else "rigid"
        )
        lines.append(f"  {axis:<10} EL {a['el_deg']:g} -> {b['el_deg']:g} deg: {res}")
    lines.append(f"wrote {folder}/models.json and 2 Bode PNGs")
    _say(quiet, *lines)
    return {"models": doc, "files": files}


def cmd_models(args: argparse.Namespace) -> int:
    design, folder = _prepared(args, MODELS_FILES, "drive", "study")
    job_models(design, folder, quiet=args.quiet)
    return 0


COMMANDS += [
    (
        "models",
        "state-space models of the azimuth and elevation drives: models.json (poles, zeros, DC gain, "
        "resonance per study elevation) and Bode PNGs of the plant family (constant vs variable J_az)",
        None,
        cmd_models,
    ),
]

# --------------------------------------------------------------------------------------
# sweep (issue: irregular seas and Monte Carlo campaigns)
# --------------------------------------------------------------------------------------
SWEEP_PLOTS = (
    "az_max_nm",
    "el_max_nm",
    "roll_rms_deg",
    "los_rms_arcsec",
    "los_max_arcsec",
    "torque_peak_azimuth_nm",
    "torque_peak_elevation_nm",
)


def job_sweep(
    design: Design,
    folder: Path,
    *,
    quiet: bool = False,
    n_cases: int | None = None,
    workers: int | None = None,
    dask_address: str | None = None,
    resume: bool = False,
) -> dict[str, Any]:
    """Run (or resume) the ``[sweep]`` campaign into ``folder``: ``sweep.jsonl`` (one record
    per finished case), ``sweep_summary.json`` (statistics with 95 % confidence intervals per
    sea state) and ``sweep_<metric>.png``; print the summary.

    Returns
    -------
    dict
        ``{"records": [...], "summary": {...}, "files": [...]}``.
    """
    from .sweep import MANIFEST, RECORDS, SUMMARY, cases, plot_summary, run_sweep, summarise

    total = len(cases(design, n_cases))
    with progress(total=total, quiet=quiet, desc="sweep", unit="case") as bar:

        def tick(done: int, _total: int) -> None:
            bar.n = done
            bar.refresh()

        records = run_sweep(
            design, folder, n_cases=n_cases, workers=workers, dask_address=dask_address, resume=resume, progress=tick
        )
    summ = summarise(records)
    summ["design"] = design.name
    summ["job"] = (design.sweep.job if design.sweep is not None else "disturbances")
    files = [folder / RECORDS, folder / MANIFEST, write_json(folder / SUMMARY, summ)]
    metrics = next((r["metrics"] for r in records if "error" not in r), {})
    for m in SWEEP_PLOTS:
        if m in metrics:
            files.append(save_figure(plot_summary(records, m, title=f"{design.name}: {len(records)} cases"), folder / f"sweep_{m}.png"))
    lines = [f"Sweep {design.name}: {len(records)} cases ({summ['job']} job); mean [95 % CI] per sea state"]
    for g in summ["groups"]:
        ss = f"sea state {g['sea_state']}" if g["sea_state"] is not None else "design sea"
        ctl = f"{g['controller']}, " if g["controller"] else ""
        parts = []
        for m, st in g["stats"].items():
            ci = f" [{st['ci95'][0]:.3g}, {st['ci95'][1]:.3g}]" if st["ci95"] else ""
            parts.append(f"{m} {st['mean']:.3g}{ci}")
        lines.append(f"  {ctl}{ss} (n={next(iter(g['stats'].values()))['n']}): " + "; ".join(parts))
    if summ["failed"]:
        lines.append(f"  {len(summ['failed'])} case(s) failed, e.g. {summ['failed'][0]['id']}: {summ['failed'][0]['error']}")
    lines.append(f"wrote {folder}/{RECORDS}, {SUMMARY} and {len(files) - 3} PNGs")
    _say(quiet, *lines)
    return {"records": records, "summary": summ, "files": files}


def _sweep_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cases", type=int, default=None, metavar="N",
                   help="number of cases, each of [sweep] duration_s (s) of simulated time "
                   "(default: [sweep] seeds x every combination)")
    p.add_argument("--dask", metavar="ADDRESS", default=None,
                   help="run on a Dask distributed cluster (scheduler address, e.g. tcp://host:8786)")
    p.add_argument("--workers", type=int, default=None, metavar="W",
                   help="local worker processes, each running one case of [sweep] duration_s (s) "
                   "at a time (default: [sweep] workers; 0: one per CPU)")
    p.add_argument("--resume", action="store_true",
                   help="keep the finished cases in sweep.jsonl and compute only the missing ones")


def cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import RECORDS, SUMMARY, cases

    design = load_design(args.design)
    if args.cases is not None and args.cases < 1:
        raise DesignError(f"--cases {args.cases}: expected a whole number >= 1")
    if args.workers is not None and args.workers < 0:
        raise DesignError(f"--workers {args.workers}: expected a whole number >= 0")
    cases(design, args.cases)  # validates [sweep] against the design before any work
    folder = out_dir(args.out, design.name)
    claim(folder, [] if args.resume else [RECORDS, SUMMARY], args.force)
    job_sweep(design, folder, quiet=args.quiet, n_cases=args.cases, workers=args.workers,
              dask_address=args.dask, resume=args.resume)
    return 0


COMMANDS += [
    (
        "sweep",
        "Monte Carlo campaign over the [sweep] seeds x sea states x headings x targets: one JSON "
        "line per finished case (sweep.jsonl, resumable with --resume), local processes or a Dask "
        "cluster (--dask), summary with 95 percent confidence intervals and PNGs",
        _sweep_args,
        cmd_sweep,
    ),
]

# --------------------------------------------------------------------------------------
# simulate (issue: closed-loop simulation)
# --------------------------------------------------------------------------------------
def job_simulate(
    design: Design,
    folder: Path,
    *,
    quiet: bool = False,
    controller: str | None = None,
    grid: bool = False,
    compare_inertia: bool = False,
    limits: bool | None = None,
    workers: int | None = None,
    allow_saturation: bool = False,
) -> dict[str, Any]:
    """The closed-loop simulation: one run (``simulate.json``, ``timeseries.csv``, figures),
    or the whole study grid, or the constant-versus-variable inertia comparison.

    Returns
    -------
    dict
        The job's result: ``{"result"/"doc": ..., "files": [...]}``.
    """
    from . import simulate

    if grid:
        return simulate.job_grid(design, folder, controller=controller, workers=workers, quiet=quiet, limits=limits)
    if compare_inertia:
        return simulate.job_compare_inertia(design, folder, quiet=quiet)
    return simulate.job_single(design, folder, controller=controller, quiet=quiet, limits=limits,
                               allow_saturation=allow_saturation)


def _simulate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", metavar="NAME", default=None,
                   help="controller to run, a registered name such as cascade or mpc "
                        "(default: [controller] default, else cascade)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--grid", action="store_true",
                      help="simulate every point of the [study] grid in parallel processes (resumable: finished "
                           "points are kept in simulate_grid_points/) and write RMS/max maps in arcsec")
    mode.add_argument("--compare-inertia", action="store_true",
                      help="constant versus variable J_az: constant-J plant (baseline) and variable-J plant with "
                           "the constant-J design, the scheduled design and MPC; table and figure")
    p.add_argument("--limits", action="store_true", default=None,
                   help="always repeat the run with each error term switched off to measure what limits the "
                        "error (done anyway when the goal, los RMS <= 1 arcsec and max <= 5 arcsec, is missed)")
    p.add_argument("--no-limits", dest="limits", action="store_false",
                   help="never run the limiting-term study (one extra run per error term)")
    p.add_argument("--workers", type=int, metavar="N", default=None,
                   help="processes for --grid, each simulating one grid point of [simulation] duration_s (s) "
                        "at a time (default: [simulation] workers; 0 = one per CPU core)")
    p.add_argument("--allow-saturation", action="store_true",
                   help="accept a single run whose torque command sits at the drive's torque_max_nm (N*m) for more "
                        "than 5 %% of the run (default: such a drive is too weak for the target: exit 2)")


def cmd_simulate(args: argparse.Namespace) -> int:
    from . import simulate

    design = load_design(args.design)
    design.require("drive")
    if args.grid or args.compare_inertia:
        design.require("study")
    folder = out_dir(args.out, design.name)
    if args.grid:
        names = simulate.GRID_FILES
    elif args.compare_inertia:
        names = simulate.COMPARE_FILES
    else:
        names = simulate.SINGLE_FILES
    claim(folder, names, args.force)
    job_simulate(
        design, folder, quiet=args.quiet, controller=args.controller, grid=args.grid,
        compare_inertia=args.compare_inertia, limits=args.limits, workers=args.workers,
        allow_saturation=args.allow_saturation,
    )
    return 0


COMMANDS += [
    (
        "simulate",
        "closed-loop sampled-data simulation (nonlinear plant, controller at the drive rate, sensors, all "
        "loads): pointing error in arcsec (los, total_los, azimuth, elevation), simulate.json, "
        "timeseries.csv, PNGs; --grid for the whole study, --compare-inertia for constant vs variable J_az",
        _simulate_args,
        cmd_simulate,
    ),
]

_MULTI_DESIGN = {"compare"}  # commands that take several design files

_EPILOG = """\
every command:
  seadrive COMMAND DESIGN [--out DIR] [--force] [--quiet] [--dry-run]
  results go to --out DIR (default results/<design name>/); a finished result is never
  overwritten without --force; files are written atomically (temp file + rename).
  Progress bars (stderr) only when attached to a terminal and without --quiet.

units: SI inside (rad, s, N*m, kg*m^2); keys and options that are not SI say so in their
  name (amplitude_deg, period_s, speed_max_deg_s, error_arcsec, sample_rate_hz).

exit status: 0 done, 2 bad design file or refused output folder (one line on stderr
  naming the file, the key and what was expected), 1 I/O error, 130 interrupted.

examples:
  seadrive report designs/tushev2015.toml          # the whole design review, report.html
  seadrive disturbances designs/tushev2015.toml -q # the paper's Table III, JSON + PNG only
  seadrive compare designs/a.toml designs/b.toml   # side by side
  seadrive COMMAND --help                          # that command's options
"""


COMMANDS += [
    (
        "design",
        "synthesise the cascaded speed-PI/position-P controllers from [controller.cascade] (notch, disturbance "
        "observer, feed-forward), margins/Ms/Mt per elevation on the variable-J plant, constant vs scheduled; "
        "design.json, Bode/Nyquist/step/sensitivity/margin PNGs, predicted tracking error (arcsec)",
        None,
        cmd_design,
    ),
]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    parser = argparse.ArgumentParser(
        prog="seadrive",
        description="Control design for telescope drives on a ship's deck without a stabilised platform. "
        "SI units inside; degrees and arcseconds only where an option says so.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    try:
        from importlib.metadata import version

        parser.add_argument("--version", action="version", version=f"seadrive {version('seadrive')}")
    except Exception:  # pragma: no cover (not installed)
        pass
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, help_text, add_args, func in COMMANDS:
        p = sub.add_parser(name, help=help_text, description=help_text)
        _common(p, multi=name in _MULTI_DESIGN)
        if add_args is not None:
            add_args(p)
        p.set_defaults(func=func)
    return parser


_PARSER: list[argparse.ArgumentParser] = []


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``seadrive`` console script; returns the exit status."""
    if not _PARSER:  # built once per process (in-process callers: tests, notebooks)
        _PARSER.append(build_parser())
    args = _PARSER[0].parse_args(argv)
    token = _DRY_RUN.set(bool(getattr(args, "dry_run", False)))
    try:
        from threadpoolctl import threadpool_limits

        # one BLAS thread: the matrices here are small and OpenBLAS's threads contend with
        # the grid's worker processes and anything else on the machine
        with threadpool_limits(limits=1, user_api="blas"):
            return int(args.func(args) or 0)
    except DryRunDone as done:
        _say(args.quiet, f"{_designs_text(args)}: valid; output folder {done} is free (dry run, nothing computed)")
        return 0
    except DesignError as exc:
        print(f"seadrive: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output folder that cannot be created or written, a full disk
        print(f"seadrive: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("seadrive: interrupted", file=sys.stderr)
        return 130
    finally:
        _DRY_RUN.reset(token)


def _designs_text(args: argparse.Namespace) -> str:
    d = getattr(args, "design", "")
    return ", ".join(map(str, d)) if isinstance(d, list) else str(d)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
