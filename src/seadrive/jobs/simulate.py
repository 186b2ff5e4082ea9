"""``seadrive simulate``: one run, the limiting-term study, the grid, constant vs variable inertia."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.grid import _in_fork, run_grid
from ..analysis.limits import terms_for, without
from ..config.errors import DesignError
from ..config.loader import load_design
from ..config.schema import Design
from ..sim.metrics import goal_line, goal_verdict
from ..sim.results import SimResult
from ..sim.simulator import Simulator
from ..units import GOAL_MAX_ARCSEC, GOAL_RMS_ARCSEC, meets_goal
from ..world.targets import grid_point_target
from .base import begin
from .resultcache import run_cached

__all__ = [
    "job_single",
    "job_limits",
    "job_grid",
    "inertia_cases",
    "job_compare_inertia",
]


SINGLE_FILES = ["simulate.json", "timeseries.csv", "simulate_errors.png", "simulate_histogram.png",
                "simulate_torque.png"]


GRID_FILES = ["simulate_grid.json", "simulate_grid_los_rms.png", "simulate_grid_los_max.png"]


COMPARE_FILES = ["compare_inertia.json", "compare_inertia.png"]


LIMITS_FILES = ["simulate_limits.json"]


def _summary_lines(res: SimResult, goal=None) -> list[str]:
    d = res.to_dict()
    pe = d["pointing_error_arcsec"]
    lines = [
        f"closed loop {res.info.get('design')}: controller {res.controller}, target {res.info.get('target')}, "
        f"{res.t[-1] + res.t[1]:g} s at {1 / res.t[1]:g} Hz, RK4 h = {1e6 * res.info['rk4_step_s']:.4g} us "
        f"({res.info['substeps']} per sample), {res.info['backend']} backend, "
        f"J_az {'variable' if res.info['variable_inertia'] else 'constant'}",
        f"pointing error (arcsec) after the settling window t >= {res.settle_s:g} s:",
        f"  {'':<10}{'RMS':>10}{'p95':>10}{'max':>10}",
    ]
    for k, v in pe.items():
        lines.append(f"  {k:<10}{v['rms']:10.4g}{v['p95']:10.4g}{v['max']:10.4g}")
    tp, sf = d["torque_peak_nm"], d["saturated_fraction"]
    lines.append(
        f"torque peak az {tp['azimuth']:.4g} / el {tp['elevation']:.4g} N·m (limits {res.torque_limit[0]:g} / "
        f"{res.torque_limit[1]:g}); saturated az {100 * sf['azimuth']:.2f} % / el {100 * sf['elevation']:.2f} %"
    )
    if "tracker" in d:
        tr = d["tracker"]
        ol = tr.get("outer_loop", {})
        lines.append(
            f"tracking camera: {tr['frames']} frames, {tr['valid']} valid, {tr['dropped']} dropped, {tr['lost_frames']} "
            f"outside the field ({tr['losses']} losses, {tr['reacquisitions']} reacquisitions); outer loop "
            f"{ol.get('bandwidth_hz', float('nan')):.3g} Hz, phase margin {ol.get('phase_margin_min_deg', float('nan')):.3g} deg"
        )
    if "visibility" in d:
        v = d["visibility"]
        lines.append(f"left out of the statistics: {v['excluded_samples']} samples ({100 * v['excluded_fraction']:.1f} %) with "
                     f"the target outside the limits ({', '.join(f'{k} {n}' for k, n in v['reasons'].items() if n)})")
    if goal is None:
        ok = meets_goal(pe["los"])
        lines.append(
            f"goal los RMS <= {GOAL_RMS_ARCSEC:g} and max <= {GOAL_MAX_ARCSEC:g} arcsec: {'MET' if ok else 'NOT met'}"
        )
    else:
        lines.append(goal_line(goal_verdict(goal, pe)))
    return lines


#: Share of the samples after ``settle_s`` whose torque command may reach the limit before a
#: single run calls the drive too weak for its target.
SATURATION_LIMIT = 0.05


def job_single(design: Design, folder: Path, *, controller=None, quiet: bool = False, limits: bool | None = None,
               allow_saturation: bool = False) -> dict:
    """One run: ``simulate.json``, ``timeseries.csv``, three figures; the limiting-term study
    (:func:`job_limits`) when the goal is not met (or ``limits=True``).

    A drive too weak for the target (its torque command at the limit for more than
    :data:`SATURATION_LIMIT` of the run after ``settle_s``) raises :class:`DesignError` naming
    the ``[drive.<axis>] torque_max_nm`` key, after the results are written, unless
    ``allow_saturation``.
    """
    from ..io.outputs import save_figure, write_json, write_text

    sim = Simulator(design, controller)
    res = sim.run()
    doc = res.to_dict()
    doc["goal"] = goal_verdict(design.goal, doc["pointing_error_arcsec"])
    stats = getattr(sim.controller, "stats", None)  # an MPC's solve statistics
    if stats is not None and hasattr(stats, "to_dict"):
        doc["controller_stats"] = stats.to_dict()
    files = [
        write_json(folder / "simulate.json", doc),
        write_text(folder / "timeseries.csv", res.timeseries_csv()),
        save_figure(res.plot(), folder / "simulate_errors.png"),
        save_figure(res.plot_histogram(), folder / "simulate_histogram.png"),
        save_figure(res.plot_torque(), folder / "simulate_torque.png"),
    ]
    lines = _summary_lines(res, design.goal)
    if "controller_stats" in doc:
        cs = doc["controller_stats"]
        lines.append(
            f"{res.controller}: {cs['solves']} solves, per step median {cs['median_us']:.0f} us, p99 {cs['p99_us']:.0f} us "
            f"(incl. the Python side), {cs['failures']} failed, {cs.get('early', 0)} stopped early (applied), "
            f"{cs['fallback']} fallback steps"
        )
    out = {"result": res, "files": files}
    if not quiet:
        print("\n".join(lines))
    sat = res.saturated_fraction()
    weak = [ax for ax in ("azimuth", "elevation") if sat[ax] > SATURATION_LIMIT]
    if weak and not allow_saturation:
        ax = weak[0]
        i = 0 if ax == "azimuth" else 1
        keep = res.t >= res.settle_s - 1e-12
        need = float(np.max(np.abs(res.torque_cmd[i, keep])))
        raise DesignError(
            f"{design.source}: [drive.{ax}] torque_max_nm = {res.torque_limit[i]:g}: the command sits at the limit "
            f"{100 * sat[ax]:.0f} % of the run and asks up to {need:.0f} N*m: expected a drive strong enough for "
            f"the target (results written to {folder}; --allow-saturation accepts them)"
        )
    goal = doc["goal"]["met"]
    if limits or (limits is None and not goal):
        lim = job_limits(design, folder, controller=controller, quiet=quiet, baseline=res)
        out["limits"] = lim
        files += lim["files"]
    return out


def _limit_row(design: Design, controller, term: str, point: tuple[float, float] | None) -> dict:
    """The run of the limiting-term study with ``term`` off: ``los`` RMS and max (arcsec) and the
    saturated fractions, or ``{"error": ...}`` when the variant is bad input."""
    try:
        d2 = without(design, term)
        tg, lab = (None, "") if point is None else grid_point_target(d2, *point)
        r = Simulator(d2, controller).run(tg, label=lab)
    except DesignError as exc:
        return {"error": str(exc)}
    s = r.errors.stats["los"]
    out = {"los_rms_arcsec": s.rms, "los_max_arcsec": s.max, "saturated_fraction": r.saturated_fraction()}
    tl = r.errors.stats.get("total_los")
    if tl is not None:
        out.update(total_rms_arcsec=tl.rms, total_max_arcsec=tl.max)
    return out


def _limit_runs(design: Design, controller, terms: tuple[str, ...], point: tuple[float, float] | None,
                workers: int | None, baseline: SimResult | None) -> tuple[SimResult, dict]:
    """The runs of :func:`job_limits`: one per term switched off (in forked processes when the
    controller is given by name), and the baseline unless given (meanwhile, in this process)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from ..analysis.workers import die_with_parent

    workers = workers or design.simulation.workers or os.cpu_count() or 1
    parallel = workers > 1 and len(terms) > 1 and (controller is None or isinstance(controller, str)) \
        and "fork" in mp.get_all_start_methods()
    ex = ProcessPoolExecutor(max_workers=min(workers, len(terms)), mp_context=mp.get_context("fork"),
                             initializer=die_with_parent, initargs=(os.getpid(),)) if parallel else None
    try:
        futs = {t: ex.submit(_limit_row, design, controller, t, point) for t in terms} if ex is not None else {}
        if baseline is None:
            tg, lab = (None, "") if point is None else grid_point_target(design, *point)
            baseline = Simulator(design, controller).run(tg, label=lab)
        found = {t: (futs[t].result() if ex is not None else _limit_row(design, controller, t, point)) for t in terms}
    finally:
        if ex is not None:
            ex.shutdown(cancel_futures=True)
    return baseline, found


def _print_limits(doc: dict, rows: dict, pre: str, base) -> None:
    """The table :func:`job_limits` prints: per term switched off the error and its reduction."""
    print(f"what limits {doc['judges']} (measured: the run repeated with one term off; baseline RMS {base.rms:.4g}, "
          f"max {base.max:.4g} arcsec):")
    print(f"  {'term off':<14}{'RMS':>10}{'max':>10}{'RMS gain':>10}{'max gain':>10}")
    for k, v in rows.items():
        if "error" in v:
            print(f"  {k:<14} failed: {v['error']}")
        else:
            print(f"  {k:<14}{v[f'{pre}_rms_arcsec']:10.4g}{v[f'{pre}_max_arcsec']:10.4g}"
                  f"{v['rms_reduction_factor']:10.3g}{v['max_reduction_factor']:10.3g}")
    print(f"  limiting term: {doc['limiting_term_rms']} (RMS), {doc['limiting_term_max']} (max)")


def job_limits(design: Design, folder: Path, *, controller=None, quiet: bool = False, baseline: SimResult | None = None,
               terms: tuple[str, ...] | None = None, point: tuple[float, float] | None = None,
               filename: str = "simulate_limits.json", workers: int | None = None) -> dict:
    """What limits the error, measured: the single run repeated with each term switched off.

    Writes ``filename`` (``simulate_limits.json``; the grid's: ``simulate_grid_limits.json``): per term the ``los`` RMS and max (arcsec) without it and
    the factor by which removing it reduces the RMS; the term with the largest factor is the
    limit. The terms run in parallel processes (``workers``, default ``[simulation]
    workers``, else one per core) when the controller is given by name. ``terms`` default:
    :func:`~seadrive.analysis.limits.terms_for` the design (the camera's, the INS's and the star
    tracker's terms too). The error judged is the on-sky ``total_los`` when ``[goal]`` sets a
    total limit, else the drive's ``los``; both are reported per term.
    """
    from ..io.outputs import write_json

    terms = terms_for(design) if terms is None else terms
    baseline, found = _limit_runs(design, controller, terms, point, workers, baseline)
    judged = "total_los" if (design.goal.total_rms_arcsec is not None or design.goal.total_max_arcsec is not None) \
        and "total_los" in baseline.errors.stats else "los"
    pre = "los" if judged == "los" else "total"
    base = baseline.errors.stats[judged]
    rows = {}
    for term, row in found.items():
        if "error" in row:
            rows[term] = row
            continue
        rms, mx = row[f"{pre}_rms_arcsec"], row[f"{pre}_max_arcsec"]
        rows[term] = {
            **{k: v for k, v in row.items() if k.endswith("_arcsec")},
            "rms_reduction_factor": base.rms / rms if rms > 0 else float("inf"),
            "max_reduction_factor": base.max / mx if mx > 0 else float("inf"),
            "saturated_fraction": row["saturated_fraction"],
        }
    ok = {k: v for k, v in rows.items() if "error" not in v and k not in ("loads", "everything")}
    limit = max(ok, key=lambda k: ok[k]["rms_reduction_factor"]) if ok else None
    limit_max = max(ok, key=lambda k: ok[k]["max_reduction_factor"]) if ok else None
    bl = {"los_rms_arcsec": baseline.errors.stats["los"].rms, "los_max_arcsec": baseline.errors.stats["los"].max}
    if "total_los" in baseline.errors.stats:
        bl.update(total_rms_arcsec=baseline.errors.stats["total_los"].rms,
                  total_max_arcsec=baseline.errors.stats["total_los"].max)
    doc = {
        "controller": baseline.controller,
        "target": baseline.info.get("target"),
        "settle_s": baseline.settle_s,
        "judges": judged,
        "baseline": bl,
        "without": rows,
        "limiting_term_rms": limit,
        "limiting_term_max": limit_max,
        "method": "each term switched off alone (seadrive.analysis.limits.without), same sea, seed and target",
    }
    files = [write_json(folder / filename, doc)]
    if not quiet:
        _print_limits(doc, rows, pre, base)
    return {"doc": doc, "files": files}


def job_grid(design: Design, folder: Path, *, controller=None, workers: int | None = None, quiet: bool = False,
             limits: bool | None = None) -> dict:
    """``seadrive simulate --grid``: :func:`run_grid`, ``simulate_grid.json`` and two maps; when
    the goal is missed somewhere (or ``limits=True``), the limiting-term study
    (:func:`job_limits`) at the grid point of the largest ``los`` RMS."""
    from ..io.outputs import save_figure, write_json

    keep: dict = {}
    res = run_grid(design, folder, controller=controller, workers=workers, quiet=quiet, keep=keep)
    doc = res.to_dict()
    files = [write_json(folder / "simulate_grid.json", doc)]
    for stat in ("rms", "max"):
        files.append(save_figure(res.plot(stat), folder / f"simulate_grid_los_{stat}.png"))
    if not quiet:
        pe = res.pointing_error_arcsec["los"]
        rms, mx = np.array(pe["rms"]), np.array(pe["max"])
        met = np.array(res.goal_met)
        (ai, ei), (aj, ej) = res.worst_point("rms"), res.worst_point("max")
        print(f"grid {design.name}, {res.controller}: {rms.size} points in {res.wall_s:.1f} s on "
              f"{res.workers} processes")
        print(f"  los RMS {rms.min():.3g} .. {rms.max():.3g} arcsec (worst at az {ai:g}, el {ei:g}); max up to "
              f"{mx.max():.3g} (az {aj:g}, el {ej:g})")
        print(f"  goal (RMS <= {GOAL_RMS_ARCSEC:g}, max <= {GOAL_MAX_ARCSEC:g}) met at {int(met.sum())} of "
              f"{met.size} points")
    out = {"result": res, "doc": doc, "files": files}
    if limits or (limits is None and not all(all(r) for r in res.goal_met)):
        pt = res.worst_point("rms")
        if not quiet:
            print(f"  limiting-term study at the worst point az {pt[0]:g}, el {pt[1]:g} deg:")
        sim0 = keep["sim"]  # the grid's simulator: no second synthesis for the baseline
        tg, lab = grid_point_target(design, *pt)
        base = sim0.run(tg, label=lab) if sim0.symbolic else _in_fork(sim0.run, tg, label=lab)
        lim = job_limits(design, folder, controller=controller, quiet=quiet, point=pt, baseline=base,
                         filename="simulate_grid_limits.json", workers=workers)
        out["limits"] = lim
        files += lim["files"]
    return out


# --------------------------------------------------------------------------------------
# constant versus variable inertia
# --------------------------------------------------------------------------------------
def inertia_cases(design: Design) -> list[tuple[str, str, bool]]:
    """The comparison's cases: ``(label, controller name, variable-J plant)``.

    Baseline: the constant-J plant with the constant-J design (``cascade_constant``); then the
    variable-J plant with (a) the constant-J design, (b) the elevation-scheduled design
    (``cascade_scheduled``), (c) MPC when registered.
    """
    from ..controllers.registry import available_controllers

    cases = [
        ("constant-J plant, constant-J design (baseline)", "cascade_constant", False),
        ("variable-J plant, constant-J design", "cascade_constant", True),
        ("variable-J plant, scheduled design", "cascade_scheduled", True),
    ]
    if "mpc" in available_controllers():
        cases.append(("variable-J plant, MPC", "mpc", True))
    return cases


_INERTIA_SIMS: list[Simulator] = []


def _inertia_point(i: int, az: float, e: float) -> dict:
    """One run of the comparison: case ``i``'s simulator (:data:`_INERTIA_SIMS`) at elevation ``e``.
    A controller stepped from Python runs in a fork of its never-run simulator (as a grid
    point: every run starts from the same controller state, whatever ran before)."""
    sim = _INERTIA_SIMS[i]
    tgt, tl = grid_point_target(sim.design, az, e)
    r = sim.run(tgt, label=tl) if sim.symbolic or not hasattr(os, "fork") else _in_fork(sim.run, tgt, label=tl)
    st = r.errors.stats
    return {"el_deg": e, "los_rms_arcsec": st["los"].rms, "los_max_arcsec": st["los"].max,
            "azimuth_rms_arcsec": st["azimuth"].rms, "azimuth_max_arcsec": st["azimuth"].max,
            "elevation_rms_arcsec": st["elevation"].rms, "elevation_max_arcsec": st["elevation"].max,
            "torque_peak_nm": r.torque_peak(), "saturated_fraction": r.saturated_fraction()}


def _inertia_runs(sims: list[Simulator], az: float, els: list[float], workers: int) -> dict[tuple[int, float], dict]:
    """Every ``(case, elevation)`` run of the comparison, in ``workers`` processes forked from this
    one (they inherit the built simulators: no synthesis or compilation again; they die with
    this process), the longest (Python-stepped) cases first; in this process without ``fork``."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from ..analysis.workers import die_with_parent

    tasks = sorted(((i, e) for i in range(len(sims)) for e in els), key=lambda t: sims[t[0]].symbolic)
    _INERTIA_SIMS[:] = sims
    try:
        if workers <= 1 or len(tasks) <= 1 or "fork" not in mp.get_all_start_methods():
            return {t: _inertia_point(t[0], az, t[1]) for t in tasks}
        with ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=mp.get_context("fork"),
                                 initializer=die_with_parent, initargs=(os.getpid(),)) as ex:
            futs = {t: ex.submit(_inertia_point, t[0], az, t[1]) for t in tasks}
            return {t: f.result() for t, f in futs.items()}
    finally:
        _INERTIA_SIMS.clear()


def job_compare_inertia(design: Design, folder: Path, *, quiet: bool = False, el_deg: tuple[float, ...] | None = None,
                        workers: int | None = None) -> dict:
    """Constant versus variable inertia: one table (``compare_inertia.json``) and one figure.

    Same sea, seed and target azimuth for every case, at the elevations ``el_deg`` (default:
    0, 30, 60, 75 and the single-run target's). The runs go to ``workers`` processes (default
    ``[simulation] workers``, else one per core); the numbers do not depend on how many.
    """
    import matplotlib.pyplot as plt

    from ..io import plots  # noqa: F401
    from ..io.outputs import save_figure, write_json

    sim_cfg = design.simulation
    if el_deg is None:
        el_deg = tuple(sorted({0.0, 30.0, 60.0, 75.0, float(sim_cfg.target_el_deg)}))
    az = float(sim_cfg.target_az_deg)
    cases = inertia_cases(design)
    sims = [Simulator(design, ctrl, variable_inertia=var) for _, ctrl, var in cases]
    found = _inertia_runs(sims, az, list(el_deg), workers or sim_cfg.workers or os.cpu_count() or 1)
    rows = [{"case": label, "controller": ctrl, "variable_inertia_plant": var,
             "results": [found[(i, e)] for e in el_deg]} for i, (label, ctrl, var) in enumerate(cases)]
    doc = {"target_az_deg": az, "el_deg": list(el_deg), "settle_s": sim_cfg.settle_s,
           "duration_s": sim_cfg.duration_s, "cases": rows,
           "inertia_kg_m2": {"el0": design.mount.azimuth.inertia_el0, "el90": design.mount.azimuth.j90}}
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    panels = (("los", "drive LOS error", GOAL_RMS_ARCSEC), ("azimuth", "azimuth error (on sky)", None),
              ("elevation", "elevation error", None))
    for k, (key, title, goal) in enumerate(panels):
        a = ax[k]
        for i, row in enumerate(rows):
            e = [p["el_deg"] for p in row["results"]]
            a.plot(e, [p[f"{key}_rms_arcsec"] for p in row["results"]], "o-", color=f"C{i}",
                   label=f"{row['case']}: RMS")
            a.plot(e, [p[f"{key}_max_arcsec"] for p in row["results"]], "s--", color=f"C{i}", alpha=0.6,
                   label=f"{row['case']}: max")
        if goal is not None:
            a.axhline(GOAL_RMS_ARCSEC, color="k", lw=1, ls=":", label=f"goal RMS {GOAL_RMS_ARCSEC:g}")
            a.axhline(GOAL_MAX_ARCSEC, color="k", lw=1, ls="-.", label=f"goal max {GOAL_MAX_ARCSEC:g}")
        a.set_title(f"{title}: RMS (solid), max (dashed)", fontsize=10)
        a.set_xlabel("target elevation (deg)")
        a.set_ylabel(f"{title} (arcsec)")
        a.set_yscale("log")
        a.grid(alpha=0.3, which="both")
    handles, labels = ax[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=7, bbox_to_anchor=(0.5, -0.12))
    fig.suptitle(f"{design.name}: constant vs variable J_az ({doc['inertia_kg_m2']['el0']:g} -> "
                 f"{doc['inertia_kg_m2']['el90']:g} kg m²), same sea and seed, target az {az:g} deg, "
                 f"statistics for t >= {sim_cfg.settle_s:g} s")
    fig.tight_layout()
    files = [write_json(folder / "compare_inertia.json", doc), save_figure(fig, folder / "compare_inertia.png")]
    if not quiet:
        head = "".join(f"{'EL ' + format(e, 'g'):>16}" for e in el_deg)
        print(f"constant vs variable inertia, {design.name}: RMS / max (arcsec) after {sim_cfg.settle_s:g} s, "
              f"target az {az:g} deg")
        for key in ("los", "azimuth", "elevation"):
            print(f"  {key + ' error':<48}{head}")
            for row in rows:
                cells = "".join(f"{p[key + '_rms_arcsec']:8.3g}/{p[key + '_max_arcsec']:<7.3g}"
                                for p in row["results"])
                print(f"    {row['case']:<46}{cells}")
    return {"doc": doc, "files": files}


# --------------------------------------------------------------------------------------
# simulate: the closed loop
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
    if grid:
        return job_grid(design, folder, controller=controller, workers=workers, quiet=quiet, limits=limits)
    if compare_inertia:
        return job_compare_inertia(design, folder, quiet=quiet)
    return job_single(design, folder, controller=controller, quiet=quiet, limits=limits,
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
                        f"error (done anyway when the goal, los RMS <= {GOAL_RMS_ARCSEC:g} arcsec and max <= "
                        f"{GOAL_MAX_ARCSEC:g} arcsec, is missed)")
    p.add_argument("--no-limits", dest="limits", action="store_false",
                   help="never run the limiting-term study (one extra run per error term)")
    p.add_argument("--workers", type=int, metavar="N", default=None,
                   help="processes for --grid, each simulating one grid point of [simulation] duration_s (s) "
                        "at a time (default: [simulation] workers; 0 = one per CPU core)")
    p.add_argument("--allow-saturation", action="store_true",
                   help="accept a single run whose torque command sits at the drive's torque_max_nm (N*m) for more "
                        "than 5 %% of the run (default: such a drive is too weak for the target: exit 2)")


def cmd_simulate(args: argparse.Namespace) -> int:
    design = load_design(args.design)
    design.require("drive")
    if args.grid or args.compare_inertia:
        design.require("study")
    if args.grid:
        names, key = GRID_FILES, "simulate:grid"
    elif args.compare_inertia:
        names, key = COMPARE_FILES, "simulate:compare_inertia"
    else:
        names, key = SINGLE_FILES, "simulate"
    folder = begin(args, design.name, names, [(design, key)])
    sil = str(args.controller or "").startswith("exported:")  # the export's C is not in the cache key: run it
    run_cached(key, job_simulate, design, folder, quiet=args.quiet, use_cache=not args.no_cache and not sil,
               unkeyed={"workers": args.workers}, controller=args.controller, grid=args.grid,
               compare_inertia=args.compare_inertia, limits=args.limits, allow_saturation=args.allow_saturation)
    return 0


#: elevations of the report's constant-vs-variable-inertia runs: up to the top of the paper's
#: grid, where J_az(el) is furthest from J_az0 (at EL 0 the two plants are the same by
#: definition), three so the figure shows the trend; ``seadrive simulate --compare-inertia``
#: itself runs 0, 30, 60 and 75 deg
REPORT_INERTIA_EL_DEG = (30.0, 60.0, 75.0)


def _job_compare_inertia(design: Design, folder: Path, *, quiet: bool = False) -> dict[str, Any]:
    st = design.study
    els = tuple(e for e in REPORT_INERTIA_EL_DEG if st is None or st.el_deg.start <= e <= st.el_deg.stop)
    if not els and st is not None:
        els = (float(st.el_deg.values()[-1]),)
    return job_compare_inertia(design, folder, quiet=quiet, el_deg=els or None)
