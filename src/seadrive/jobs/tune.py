"""``seadrive tune``: tuning by optimisation over the plant family (:mod:`seadrive.analysis.tuning`),
``tuned.toml`` (a design fragment with the design's own keys), ``tune.json`` and three figures."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

from ..config.schema import Design
from ..io.console import _say
from ..io.outputs import save_figure, write_json, write_text
from .base import _prepared, grid_runs

__all__ = [
    "TUNE_FILES",
    "tune_files",
    "tuned_fragment",
    "job_tune",
    "cmd_tune",
]


TUNE_FILES = ["tuned.toml", "tune.json", "tune_cost.png", "tune_margins.png", "tune_spectra.png"]


def tune_files(controller: str) -> list[str]:
    """What ``seadrive tune --controller NAME`` writes: the cascade's :data:`TUNE_FILES`, the LQG's
    the same names with ``_lqg`` (``tuned_lqg.toml``, ``tune_lqg.json``, ...), so both fit one folder."""
    if controller == "cascade":
        return list(TUNE_FILES)
    return ["tuned_lqg.toml", "tune_lqg.json", "tune_lqg_cost.png", "tune_lqg_margins.png", "tune_lqg_spectra.png"]


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(float(v))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return str(v)


def tuned_fragment(res: Any, folder: Path) -> str:
    """The text of ``tuned.toml``: ``[design] base`` = the tuned design file (relative to
    ``folder``) and the tuned keys of its controller section, with the result as comments."""
    d = res.design
    base = os.path.relpath(Path(d.source).resolve(), Path(folder).resolve())
    wb, wa = res.worst("before"), res.worst("after")
    lim = res.limits
    lines = [
        f"# seadrive tune --controller {res.controller} of {d.source}: predicted worst-case LOS error RMS over the",
        f"# [tune] set ({len(res.cases)} plants) and the study's elevations {wb['los_rms_arcsec']:.3f} -> "
        f"{wa['los_rms_arcsec']:.3f} arcsec;",
        f"# margins on every plant: GM {wa['gm_db']:.2f} dB (>= {lim['gm_db']:g}), PM {wa['pm_deg']:.2f} deg "
        f"(>= {lim['pm_deg']:g}), Ms {wa['ms']:.3f} (<= {lim['ms']:g}), Mt {wa['mt']:.3f} (<= {lim['mt']:g}), "
        f"disk {wa['disk_margin']:.3f} (>= {lim['disk_margin']:g}); "
        + ("all hold" if res.holds("after") else "NOT all hold (see tune.json)"),
        "",
        "[design]",
        f"base = {_toml_value(base)}",
        f"name = {_toml_value(d.name + ('_tuned' if res.controller == 'cascade' else '_lqg_tuned'))}",
        f"description = {_toml_value(f'{d.name} with its {res.controller} tuned by seadrive tune')}",
        "",
    ]
    if res.controller == "cascade":
        from ..analysis.tuning.cascade import axis_section

        for ax, vals in res.parameters["after"].items():
            sec = axis_section(d, ax, vals)
            lines.append(f"[controller.cascade.{ax}]")
            for key in ("speed_bandwidth_hz", "position_bandwidth_hz", "speed_integral_ratio", "position_integral_ratio",
                        "speed_filter_hz", "observer_bandwidth_hz", "notch_width", "notch_depth", "notch_frequency_ratio", "speed_lead_hz",
                        "speed_lead_ratio"):
                if key in vals or (key == "position_integral_ratio" and "position_integral" in vals):
                    lines.append(f"{key} = {_toml_value(float(getattr(sec, key)))}")
            lines.append("")
    else:
        lines += ["[controller]", 'default = "lqg"', "", "[controller.lqg]"]
        lines += [f"{k} = {_toml_value(float(v))}" for k, v in res.parameters["after"].items()]
        lines.append("")
    return "\n".join(lines)


def _simulate(design: Design, tuned: Design, controller: str, points: list[tuple[float, float]]) -> dict[str, Any]:
    """The closed loop before and after at the grid points ``(az, el)`` (deg), the study's duration."""
    dur = design.study.duration_s if design.study is not None else None
    out: dict[str, Any] = {"points": [{"az_deg": a, "el_deg": e} for a, e in points], "duration_s": dur}
    for which, d in (("before", design), ("after", tuned)):
        out[which] = grid_runs(d, controller, points, dur, axes=True)
    return out


def _worst_points(res: Any) -> list[tuple[float, float]]:
    """The grid points (study az, el in deg) of the worst predicted LOS RMS before and after."""
    import numpy as np

    d = res.design
    pts = []
    if d.study is None:
        return pts
    az_grid = [float(a) for a in d.study.az_deg.values()]
    los_grid = [float(a) for a in d.study.los_az_deg()]
    for which in ("before", "after"):
        los = np.nanmax(res.predicted[which]["los"], axis=2)
        k, a = np.unravel_index(int(np.argmax(los)), los.shape)
        az = az_grid[los_grid.index(res.check_az_deg[a])] if res.check_az_deg[a] in los_grid else az_grid[0]
        p = (az, float(res.check_el_deg[k]))
        if p not in pts:
            pts.append(p)
    return pts


def job_tune(design: Design, folder: Path, *, controller: str = "cascade", simulate: bool = True,
             quiet: bool = False) -> dict[str, Any]:
    """Tune, write ``tuned.toml``, ``tune.json`` and the figures, print the summary.

    Parameters
    ----------
    design
        The design.
    folder
        Output folder.
    controller
        ``"cascade"`` or ``"lqg"``.
    simulate
        Also simulate before and after at the worst predicted grid points (the study's duration).
    quiet
        Print nothing.
    """
    from ..analysis.tuning import tune

    t0 = time.perf_counter()
    res = tune(design, controller, progress=None if quiet else (lambda s: print(s, flush=True)))
    if simulate:
        res.simulated = _simulate(design, res.tuned, controller, _worst_points(res))
    names = tune_files(controller)
    files = [write_text(folder / names[0], tuned_fragment(res, folder))]
    doc = res.to_dict()
    doc["wall_s_total"] = time.perf_counter() - t0
    files.append(write_json(folder / names[1], doc))
    for name, fig in res.plot().items():
        files.append(save_figure(fig, folder / next(n for n in names if n.endswith(f"_{name}.png"))))
    lines = []
    for which in ("before", "after"):
        w = res.worst(which)
        lines.append(f"  {which:<6}: predicted worst LOS RMS {w['los_rms_arcsec']:.3f} arcsec; GM {w['gm_db']:.2f} dB, "
                     f"PM {w['pm_deg']:.1f} deg, Ms {w['ms']:.3f}, Mt {w['mt']:.3f}, disk {w['disk_margin']:.3f}, "
                     f"unstable loops {w['unstable_loops']}")
    for which in ("before", "after") if res.simulated else ():
        for r in res.simulated[which]["runs"]:
            lines.append(f"  {which:<6}: simulated at az {r['az_deg']:g}, el {r['el_deg']:g}: los RMS "
                         f"{r['los_rms_arcsec']:.3f}, max {r['los_max_arcsec']:.3f} arcsec")
    lines.append(f"wrote {folder}/{names[0]}, {names[1]} and 3 PNGs in {doc['wall_s_total']:.0f} s "
                 f"(search and check {res.wall_s:.0f} s)")
    _say(quiet, *lines)
    return {"result": res, "files": files}


def _tune_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", choices=("cascade", "lqg"), default="cascade",
                   help="controller to tune: the cascade's [controller.cascade.<axis>] targets and ratios, or the "
                        "LQG's [controller.lqg] weights (default cascade)")
    p.add_argument("--no-simulate", action="store_true",
                   help="skip the before/after closed-loop runs at the worst predicted grid points")


def cmd_tune(args: argparse.Namespace) -> int:
    design, folder = _prepared(args, tune_files(args.controller), "drive")
    job_tune(design, folder, controller=args.controller, simulate=not args.no_simulate, quiet=args.quiet)
    return 0
