"""``seadrive design``: the cascade synthesis, ``design.json`` and its figures."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.budget import predicted_tracking
from ..config.schema import Design
from ..controllers.cascade.synthesis import CascadeDesign, cascade_spec, design_cascade
from ..io.console import _say
from ..io.outputs import save_figure, write_json
from .base import _prepared
from .resultcache import run_cached


# --------------------------------------------------------------------------------------
# the summary
# --------------------------------------------------------------------------------------
def summary_lines(cd: CascadeDesign, other: CascadeDesign | None, tracking: list[dict[str, float]]) -> list[str]:
    """The printed summary of ``seadrive design``."""
    spec = cascade_spec(cd.design)
    lines = [
        f"Cascade design {cd.design.name} ({cd.schedule}); spec GM >= {spec.gain_margin_db:g} dB, "
        f"PM >= {spec.phase_margin_deg:g} deg, Ms <= {spec.ms_max:g}; on the variable-J plant",
        f"{'axis':<10}{'EL deg':>8}{'GM dB':>8}{'PM deg':>8}{'fc Hz':>8}{'BW Hz':>8}{'Ms':>7}{'Mt':>7}"
        f"{'Kv N m s/rad':>14}{'Kp 1/s':>9}{'scale':>7}",
    ]
    for ad in cd.axes():
        for i, (e, m, g) in enumerate(zip(ad.el, ad.metrics, ad.gains, strict=True)):
            if ad.axis == "elevation" and i > 0 and ad.schedule == "constant":
                continue
            if i % 3 and i != len(ad.el) - 1:
                continue
            lines.append(
                f"{ad.axis:<10}{np.degrees(e):8.0f}{m.gm_db:8.2f}{m.pm_deg:8.1f}{m.crossover_hz:8.2f}"
                f"{m.bandwidth_hz:8.2f}{m.ms:7.2f}{m.mt:7.2f}{g.kv:14.4g}{g.kp:9.3f}{g.scale:7.3f}"
            )
        fails = ad.failing_el_deg(spec)
        lines.append(
            f"  {ad.axis}: spec {'met at every grid elevation' if not fails else 'NOT met at EL ' + _els(fails)}"
        )
    if other is not None:
        for ad in other.axes():
            fails = ad.failing_el_deg(spec)
            lines.append(
                f"  the {other.schedule} design ({ad.axis}): "
                + ("meets the spec everywhere" if not fails else f"fails the spec at EL {_els(fails)} deg")
            )
    for ad in cd.axes():
        si = ad.step[0] if ad.step else None
        if si:
            lines.append(
                f"  {ad.axis}: step rise {si['rise_time_s']:.3f} s, overshoot {si['overshoot_pct']:.1f} %, "
                f"settling {si['settling_time_s']:.3f} s; 50 N m disturbance step: peak "
                f"{si['disturbance_peak_arcsec_per_50nm']:.2f} arcsec, final {si['disturbance_final_rad_per_nm']:.1e} rad/N m"
            )
    lines.append("Predicted drive LOS tracking error for the Table I reference (linear closed loop, ship frequencies):")
    for p in tracking:
        lines.append(
            f"  LOS az {p['los_az_deg']:6.1f} deg, EL {p['el_deg']:4.1f} deg: RMS {p['los_rms_arcsec']:.4f} arcsec, "
            f"max {p['los_max_arcsec']:.4f} arcsec (over the {p['period_s']:g} s period of the ship motion)"
        )
    return lines


def _els(v: list[float]) -> str:
    return ", ".join(f"{x:g}" for x in v)


# --------------------------------------------------------------------------------------
# design: the classical drive controllers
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
    spec = cascade_spec(design)
    main = design_cascade(design, spec.schedule)
    other = design_cascade(design, "constant" if spec.schedule == "scheduled" else "scheduled", step=False)
    grid = [float(np.degrees(e)) for e in main.azimuth.el]
    els = sorted({grid[0], grid[len(grid) // 2], grid[-1]})
    los_az = design.study.los_az_deg() if design.study is not None else (0.0, 45.0, 90.0)
    azs = sorted({los_az[0], los_az[len(los_az) // 2], los_az[-1]})
    tracking = predicted_tracking(main, [(a, e) for e in els for a in azs])
    doc = main.to_dict(other, tracking)
    outer = None
    if design.tracker is not None:  # the outer loop on the camera, around this cascade
        from ..controllers.cascade.runtime import CascadeController
        from ..controllers.outer import design_for

        outer = design_for(design, CascadeController(main))
        doc["tracker"] = outer.to_dict()
    files = [write_json(folder / "design.json", doc)]
    if outer is not None:
        files.append(save_figure(outer.plot(), folder / "design_tracker.png"))
    files.append(save_figure(main.plot_bode(), folder / "design_bode.png"))
    files.append(save_figure(main.plot_nyquist(), folder / "design_nyquist.png"))
    files.append(save_figure(main.plot_steps(), folder / "design_steps.png"))
    files.append(save_figure(main.plot_sensitivity(), folder / "design_sensitivity.png"))
    first, second = (main, other) if main.schedule == "constant" else (other, main)
    files.append(save_figure(first.plot_margins(second), folder / "design_margins.png"))
    lines = summary_lines(main, other, tracking)
    if outer is not None:
        t = doc["tracker"]
        lines.append(f"outer loop on the camera ({t['rate_hz']:g} Hz, latency {1e3 * t['latency_s']:g} ms): crossover "
                     f"{t['bandwidth_hz']:.3g} Hz, phase margin >= {t['phase_margin_min_deg']:.3g} deg, gain margin >= "
                     f"{t['gain_margin_min_db']:.3g} dB over elevation; centroid noise on the sky "
                     f"{t['noise_rms_arcsec']:.3g} arcsec RMS")
    lines.append(f"wrote {folder}/design.json and {len(files) - 1} PNG figures")
    _say(quiet, *lines)
    return {"design": main, "alternative": other, "tracking": tracking, "files": files}


def cmd_design(args: argparse.Namespace) -> int:
    design, folder = _prepared(args, DESIGN_FILES, "drive")
    run_cached("design", job_design, design, folder, quiet=args.quiet, use_cache=not args.no_cache)
    return 0
