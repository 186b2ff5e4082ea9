"""The report's controller comparison: the cascade as synthesised, the cascade tuned, the LQG and the
MPC on one table (margins over the ``[tune]`` set, predicted and simulated error, peak torque),
``controllers.json``.

The margins and predicted errors come from the tuning jobs' documents in the same folder
(``tune.json``: the cascade before and after; ``tune_lqg.json``: the design's LQG, its
"before"); the closed loop of each controller is run here at the same grid points (the worst
predicted ones of ``tune.json``, else the study's first point), for the study's duration.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..config.schema import Design
from ..io.console import _say
from ..io.outputs import write_json
from .base import grid_runs

__all__ = [
    "CONTROLLERS_FILES",
    "job_controllers",
]


CONTROLLERS_FILES = ["controllers.json"]


def _read(folder: Path, name: str) -> Any:
    p = folder / name
    return json.loads(p.read_text(encoding="utf-8")) if p.exists() else None


def _summary(doc: dict[str, Any] | None, which: str) -> dict[str, Any] | None:
    if not doc or which not in doc:
        return None
    w = doc[which]["worst"]
    return {"margins_over_set": {k: w[k] for k in ("gm_db", "pm_deg", "ms", "mt", "disk_margin", "unstable_loops")},
            "predicted_worst_los_rms_arcsec": w["los_rms_arcsec"], "plants": len(doc.get("set", [])),
            "elevations": len(doc.get("check_el_deg", []))}


def job_controllers(design: Design, folder: Path, *, quiet: bool = False) -> dict[str, Any]:
    """Write ``controllers.json``: per controller the margins over the set and the predicted worst
    error (from the tuning documents, where present), the simulated error and peak torque at
    common grid points."""
    from ..config.loader import load_design

    tc = _read(folder, "tune.json")
    tl = _read(folder, "tune_lqg.json")
    points = []
    if tc and tc.get("simulated"):
        points = [(p["az_deg"], p["el_deg"]) for p in tc["simulated"]["points"]]
    if not points and design.study is not None:
        points = [(float(design.study.az_deg.values()[0]), float(design.study.el_deg.values()[0]))]
    entries: list[tuple[str, Design | None, str, dict[str, Any] | None]] = [
        ("cascade (as synthesised)", design, "cascade", _summary(tc, "before")),
    ]
    if (folder / "tuned.toml").exists():
        entries.append(("cascade (tuned)", load_design(folder / "tuned.toml"), "cascade", _summary(tc, "after")))
    entries.append(("LQG", design, "lqg", _summary(tl, "before")))
    if (folder / "tuned_lqg.toml").exists():
        entries.append(("LQG (tuned)", load_design(folder / "tuned_lqg.toml"), "lqg", _summary(tl, "after")))
    ctl = design.controller
    if ctl is not None and ctl.mpc is not None:
        entries.append(("MPC", design, "mpc", None))
    rows = []
    for label, d, name, summ in entries:
        row = {"controller": label, "name": name, **(summ or {"margins_over_set": None,
                                                               "predicted_worst_los_rms_arcsec": None})}
        row["simulated"] = grid_runs(d, name, points, d.study.duration_s if d.study is not None else None)
        rows.append(row)
    doc = {"design": design.name, "points": [{"az_deg": a, "el_deg": e} for a, e in points],
           "duration_s": design.study.duration_s if design.study is not None else None, "controllers": rows,
           "note": "margins at the plant input over the [tune] set and every study elevation (tune.json, "
                   "tune_lqg.json); the MPC is not a linear loop: no margins, no linear prediction"}
    files = [write_json(folder / "controllers.json", doc)]
    lines = [f"controllers of {design.name} at {', '.join(f'az {a:g}/el {e:g}' for a, e in points)}:"]
    for r in rows:
        sims = r["simulated"]["runs"]
        lines.append(f"  {r['controller']:<26} simulated los RMS {max(s['los_rms_arcsec'] for s in sims):.3f}, max "
                     f"{max(s['los_max_arcsec'] for s in sims):.3f} arcsec"
                     + (f"; predicted worst {r['predicted_worst_los_rms_arcsec']:.3f}"
                        if r.get("predicted_worst_los_rms_arcsec") is not None else ""))
    _say(quiet, *lines)
    return {"controllers": doc, "files": files}
