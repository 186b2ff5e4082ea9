"""The report's controller comparison: cascade (as synthesised), cascade (tuned), LQG and MPC on one
table, and the tuning's figures. It reads ``controllers.json``, ``tune.json`` and ``tune_lqg.json``."""

from __future__ import annotations

from typing import Any

from .context import Context, section

__all__: list[str] = []


@section("controller-comparison", "Controller comparison: cascade (synthesised, tuned), LQG, MPC",
         jobs=("tune", "tune:lqg", "controllers"))
def _comparison_section(ctx: Context) -> list[str] | None:
    doc = ctx.json("controllers.json")
    if not doc:
        return None
    tc = ctx.json("tune.json") or {}
    lim = tc.get("limits") or (ctx.json("tune_lqg.json") or {}).get("limits") or {}
    pts = ", ".join(f"az {p['az_deg']:g}°/el {p['el_deg']:g}°" for p in doc.get("points", []))
    rows = []
    for r in doc.get("controllers", []):
        m: dict[str, Any] = r.get("margins_over_set") or {}
        sims = r.get("simulated", {}).get("runs", [])
        tq = [s.get("torque_peak_nm", {}) for s in sims]
        rows.append((r["controller"], m.get("gm_db"), m.get("pm_deg"), m.get("ms"), m.get("mt"), m.get("disk_margin"),
                     m.get("unstable_loops"), r.get("predicted_worst_los_rms_arcsec"),
                     max((s["los_rms_arcsec"] for s in sims), default=None),
                     max((s["los_max_arcsec"] for s in sims), default=None),
                     max((t.get("azimuth", 0.0) for t in tq), default=None),
                     max((t.get("elevation", 0.0) for t in tq), default=None)))
    n_pl = next((r.get("plants") for r in doc.get("controllers", []) if r.get("plants")), None)
    n_el = next((r.get("elevations") for r in doc.get("controllers", []) if r.get("elevations")), None)
    blocks = [ctx.text(
        "The drive controllers side by side. Margins: at the plant input, the worst over every plant of the [tune] "
        f"uncertainty set ({n_pl} plants) at every study elevation ({n_el}), stability by the Nyquist count"
        + (f"; required GM ≥ {lim.get('gm_db', 0):g} dB, PM ≥ {lim.get('pm_deg', 0):g}°, Ms ≤ {lim.get('ms', 0):g}, "
           f"Mt ≤ {lim.get('mt', 0):g}, disk margin ≥ {lim.get('disk_margin', 0):g}" if lim else "")
        + ". Predicted: the worst drive LOS error RMS over the set, the study's elevations and azimuths (linear "
        "closed loop: reference tracking, wind, encoder quantisation). Simulated: the nonlinear closed loop "
        f"({doc.get('duration_s') or 0:g} s, statistics after the settling window) at {pts}; the worst of the points. "
        "The MPC is not a linear loop: no margins and no linear prediction."),
        ctx.table(["controller", "GM (dB)", "PM (deg)", "Ms", "Mt", "disk margin", "unstable loops",
                   "predicted LOS RMS (arcsec)", "simulated LOS RMS (arcsec)", "simulated LOS max (arcsec)",
                   "peak torque AZ (N·m)", "peak torque EL (N·m)"], rows,
                  "Margins over the uncertainty set, predicted and simulated pointing error, peak torque",
                  num_cols=range(1, 12)),
    ]
    for name, what in (("tune", "cascade"), ("tune_lqg", "LQG")):
        blocks += ctx.figures([
            (f"{name}_cost.png", f"{what} tuning: predicted worst-case error RMS (arcsec, log) of every evaluation "
             "against the evaluation number, per start; filled: meeting every margin on every plant."),
            (f"{name}_margins.png", f"{what} tuning: GM (dB), PM (deg), Ms and disk margin at every plant of the set "
             "and every study elevation, before (grey) and after (blue), red dashed: the limits."),
            (f"{name}_spectra.png", f"{what} tuning: predicted error spectra at the worst point on the nominal plant, "
             "before and after: the wind error's density (arcsec/√Hz) and the reference tracking lines (arcsec RMS) "
             "against frequency (Hz)."),
        ])
    return blocks
