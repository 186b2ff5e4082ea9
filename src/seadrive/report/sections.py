"""The report's sections, in order: each a small function of the :class:`Context`."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..config.schema import Design
from ..units import GOAL_MAX_ARCSEC, GOAL_RMS_ARCSEC, meets_goal
from .context import SECTIONS, WIDE_FIGURES, Context, section

__all__ = ["SECTIONS"]
from .parameters import _is_paper_case, _value_text, parameter_rows, table_iii_rows


# --------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------
@section("design", "The design")
def _design_section(ctx: Context) -> list[str]:
    d = ctx.design
    src = Path(d.source)
    digest = hashlib.sha256(src.read_bytes()).hexdigest()[:16] if src.exists() else "—"
    blocks = [
        ctx.text(d.design.description or "(no description in the design file)"),
        ctx.table(
            ["item", "value"],
            [("design name", d.name), ("design file", str(src)), ("file SHA-256 (first 16 hex digits)", digest)],
            "Design file",
            num_cols=(),
        ),
    ]
    rows: list[Any] = []
    group = None
    for key, value, unit, doc, source in parameter_rows(d):
        top = key.split(".")[0]
        if top != group:
            group = top
            rows.append(f"[{top}]")
        rows.append((key, _value_text(value), unit or "—", doc, source))
    blocks.append(
        ctx.table(
            ["key", "value", "unit", "description", "source"],
            rows,
            "Every parameter of the design with its unit; source: the design file's comment on the key, "
            "'design file' when the key is given without comment, 'default' when the file leaves it out.",
            num_cols=(1,),
            cls="params",
        )
    )
    blocks += _base_changes_blocks(ctx)
    return blocks


def _base_changes_blocks(ctx: Context) -> list[str]:
    """For a design that extends another (``[design] base``): the values it changes, beside the
    base's (e.g. a drive identified from commissioning logs against the model assumed)."""
    from ..config.loader import load_design, read_design_tables

    d = ctx.design
    if not Path(d.source).exists():
        return []
    files = read_design_tables(d.source)[1]  # this file, then its bases
    if len(files) < 2:
        return []
    base = load_design(files[1])
    name = files[1].name
    ours = {k: (v, src) for k, v, _u, _doc, src in parameter_rows(d)}
    rows = []
    for key, bv, unit, doc, _src in parameter_rows(base):
        if key.startswith("design.") or key not in ours or ours[key][0] == bv:
            continue
        v = ours[key][0]
        num = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (v, bv))
        change = f"{100 * (v - bv) / bv:+.3g} %" if num and bv != 0 else "—"
        rows.append((key, _value_text(bv), _value_text(v), change, unit or "—", ours[key][1] or doc))
    if not rows:
        return [ctx.text(f"This design extends {name} and changes none of its values.")]
    return [ctx.table(["key", f"base ({name})", "this design", "change", "unit", "source (this file's comment)"], rows,
                      f"The values this design changes from its base file {name}, beside the base's "
                      "(for an identified design: the identified values against the model assumed).",
                      num_cols=(1, 2, 3))]


@section("disturbances", "Disturbance torques from ship motion (the paper's study)", jobs=("disturbances",))
def _disturbances_section(ctx: Context) -> list[str] | None:
    doc = ctx.json("disturbances.json")
    if doc is None:
        return None
    d = ctx.design
    st = d.require("study")
    paper = _is_paper_case(d)
    blocks = [
        ctx.text(
            f"Each grid point is simulated for {st.duration_s:g} s at {st.dt_s:g} s with the design's harmonic "
            f"ship motions; axes {st.axes}, ship angular accelerations from {st.rates} rates, grid azimuth = "
            f"{st.azimuth_of.replace('_', ' ')}. |M| is the dynamic torque J·(u·ω̇) of each axis; 'mean' is the "
            "time mean of |M| over the run.",
            "The paper column is Tushev & Drozdov (2015), Table III and section V, as restored in PAPER-NOTES.md."
            if paper
            else "This design does not have the paper's ship motions and inertias, so the paper's values are not "
            "shown next to it.",
        ),
        ctx.table(
            ["quantity", "paper", "seadrive", "where"],
            table_iii_rows(doc, d),
            "Table III reproduced: maxima and means of the ship-motion torques over the study grid.",
            num_cols=(2,),
        ),
    ]
    j0, j90 = d.mount.azimuth.inertia_el0, d.mount.azimuth.j90
    blocks += ctx.figures(
        [
            ("disturbances_az_var_max.png",
             f"Azimuth axis, variable inertia J_az(el) from {j0:g} to {j90:g} kg·m²: max |M| (N·m) over target "
             "azimuth and elevation (deg) (paper Fig. 8)."),
            ("disturbances_az_var_mean.png", "Azimuth axis, variable inertia: time mean of |M| (N·m) (paper Fig. 9)."),
            ("disturbances_el_max.png", "Elevation axis: max |M| (N·m) over the grid (paper Fig. 10)."),
            ("disturbances_el_mean.png", "Elevation axis: time mean of |M| (N·m) (paper Fig. 11)."),
            ("disturbances_az_const_max.png",
             f"Azimuth axis, constant inertia J_az = {j0:g} kg·m²: max |M| (N·m), flat over the grid."),
            ("disturbances_az_const_mean.png", "Azimuth axis, constant inertia: time mean of |M| (N·m)."),
        ]
    )
    return blocks


def _lim(x: float | None, fmt: str = "{:.3g}") -> str:
    return "—" if x is None or not math.isfinite(x) else fmt.format(x)


def _az_label(d: Design) -> str:
    st = d.study
    if st is not None and st.azimuth_of == "elevation_axis":
        return "grid azimuth: EL-axis direction from bow (deg)"
    return "target azimuth from bow (deg)"


def _trackable_top(el: np.ndarray, ok: np.ndarray) -> list[float | None]:
    """Per azimuth: the highest grid elevation up to which every grid point is trackable."""
    out: list[float | None] = []
    order = np.argsort(el)
    for j in range(ok.shape[1]):
        top = None
        for i in order:
            if not ok[i, j]:
                break
            top = float(el[i])
        out.append(top)
    return out


@section("reference", "Reference demand and trackable region", jobs=("reference",))
def _reference_section(ctx: Context) -> list[str] | None:
    doc = ctx.json("reference.json")
    if not doc or "grid" not in doc:
        return None
    d = ctx.design
    az = np.asarray(doc["grid"]["az_deg"], float)
    el = np.asarray(doc["grid"]["el_deg"], float)
    A, E = doc["azimuth"], doc["elevation"]
    ok = np.asarray(doc["trackable"], bool)
    dr = d.require("drive")
    lim = ctx.json("reference_limits.json") or {}
    top = lim.get("highest_trackable_el_deg") or doc.get("highest_el_deg") or _trackable_top(el, ok)
    why = lim.get("limited_by") or doc.get("limited_by") or [""] * az.size
    aacc = np.asarray(A["accel_max_rad_s2"], float)
    ator = np.asarray(A["torque_max_nm"], float)
    arate = np.asarray(A["rate_max_deg_s"], float)
    etor = np.asarray(E["torque_max_nm"], float)
    if ok.size == 1 and getattr(d, "target", None) is not None and not ctx.ran("disturbances"):
        return _reference_target_blocks(ctx, doc, dr)
    blocks = [ctx.text(
        "Each study target is followed under the ship's motion; the deck-frame axis rate, acceleration and the "
        "motor torque the drive needs (J·acceleration plus the disturbance torques) are maxima of absolute values "
        f"over the run. Drive limits: azimuth {dr.azimuth.torque_max_nm:g} N·m and {dr.azimuth.speed_max_deg_s:g} "
        f"deg/s, elevation {dr.elevation.torque_max_nm:g} N·m and {dr.elevation.speed_max_deg_s:g} deg/s. "
        f"{int(ok.sum())} of {ok.size} grid points are trackable."
    )]
    grid_top = _trackable_top(el, ok)
    rows = []
    for j, a in enumerate(az):
        g = grid_top[j]
        i = int(np.argmin(np.abs(el - g))) if g is not None else None
        rows.append((f"{a:g}", _lim(top[j], "{:.2f}") if top[j] is not None else "none",
                     why[j] if j < len(why) else "", "—" if g is None else f"{g:g}",
                     *((arate[i, j], aacc[i, j], ator[i, j]) if i is not None else ("—",) * 3)))
    blocks.append(ctx.table(
        ["azimuth (deg)", "highest trackable EL (deg)", "limited by", "highest trackable grid EL (deg)",
         "AZ rate there (deg/s)", "AZ accel there (rad/s²)", "AZ torque there (N·m)"],
        rows, "Trackable region: for each grid azimuth, the highest elevation the drives can follow, and the "
        "demand at the highest trackable grid point", num_cols=(1, 3, 4, 5, 6),
    ))
    dist = ctx.json("disturbances.json")
    itop = int(np.argmax(el))
    cmp_rows = [
        (f"AZ acceleration demand at EL {el[itop]:g}° (rad/s²)", f"{aacc[itop].min():.3g} – {aacc[itop].max():.3g}"),
        (f"AZ motor torque demand at EL {el[itop]:g}° (N·m)", f"{ator[itop].min():.4g} – {ator[itop].max():.4g}"),
        (f"EL motor torque demand at EL {el[itop]:g}° (N·m)", f"{etor[itop].min():.4g} – {etor[itop].max():.4g}"),
    ]
    if dist:
        vmax = np.asarray(dist["azimuth"]["variable_inertia"]["max_nm"], float)
        cmp_rows.append(("AZ ship-motion disturbance torque, max over the grid (N·m)", f"{vmax.max():.3g}"))
    cmp_rows.append(("AZ / EL drive torque limit (N·m)", f"{dr.azimuth.torque_max_nm:g} / {dr.elevation.torque_max_nm:g}"))
    blocks.append(ctx.table(["quantity", "value"], cmp_rows,
                            "What the reference demands next to the disturbance torques and the drive limits"))
    pngs = [Path(f) for f in ctx.results.get("reference", {}).get("files", []) if str(f).endswith(".png")]
    if pngs:
        for f in pngs:
            blocks.append(ctx.figure(f, _REFERENCE_CAPTIONS.get(f.name, _caption_from_name(f.name))))
        return blocks
    from ..io import plots

    mask = ~ok
    lab = {"az_label": _az_label(d), "el_label": "target elevation above deck (deg)"}
    blocks.append(ctx.figure(
        plots.grid_map(az, el, aacc, title="Azimuth acceleration demand (max |q̈_az|)", zlabel="rad/s²",
                       mask=mask, mask_label="not trackable", **lab),
        "Azimuth acceleration demand (rad/s²) over target azimuth and elevation (deg); hatched: not trackable.",
    ))
    blocks.append(ctx.figure(
        plots.grid_map(az, el, ator, title="Azimuth motor torque demand", zlabel="N·m", mask=mask,
                       mask_label="not trackable", contours=(dr.azimuth.torque_max_nm,), **lab),
        f"Azimuth motor torque demand (N·m) over target azimuth and elevation (deg); red contour: the "
        f"{dr.azimuth.torque_max_nm:g} N·m limit; hatched: not trackable.",
    ))
    return blocks


def _reference_target_blocks(ctx: Context, doc: dict[str, Any], dr: Any) -> list[str]:
    """The reference section for a design's single ``[target]`` (``reference.json`` is 1 x 1)."""
    A, E = doc["azimuth"], doc["elevation"]
    ok = bool(doc["trackable"][0][0])
    rows = []
    for axis, q, lim in (("azimuth", A, dr.azimuth), ("elevation", E, dr.elevation)):
        rows.append((axis, q["rate_max_deg_s"][0][0], lim.speed_max_deg_s, q["accel_max_rad_s2"][0][0],
                     q["torque_max_nm"][0][0], lim.torque_max_nm))
    tg = ctx.design.target
    blocks = [
        ctx.text(f"The design's {getattr(tg, 'kind', '')} target is followed under the ship's motion for the whole run; "
                 f"at its highest elevation it stands at earth azimuth {doc['grid']['az_deg'][0]:.2f}° and elevation "
                 f"{doc['grid']['el_deg'][0]:.2f}°. Maxima of absolute values over the run. Trackable with the "
                 f"[drive] limits: {'yes' if ok else 'NO'}."),
        ctx.table(["axis", "rate max (deg/s)", "speed limit (deg/s)", "acceleration max (rad/s²)",
                   "motor torque max (N·m)", "torque limit (N·m)"], rows,
                  "What the target's deck-frame reference demands of each drive, against the limits"),
    ]
    for f in [Path(f) for f in ctx.results.get("reference", {}).get("files", []) if str(f).endswith(".png")]:
        blocks.append(ctx.figure(f, _REFERENCE_CAPTIONS.get(f.name, _caption_from_name(f.name))))
    return blocks


_GRID = "over grid azimuth and target elevation (deg), maxima over the run"


_REFERENCE_CAPTIONS: dict[str, str] = {
    "reference_az_rate.png": f"Azimuth rate demand |q̇_az| (deg/s) {_GRID}.",
    "reference_az_accel.png": f"Azimuth acceleration demand |q̈_az| (rad/s²) {_GRID}.",
    "reference_az_torque.png": f"Azimuth motor torque demand, J_az(el)·q̈_az plus the disturbance torques (N·m), {_GRID}.",
    "reference_el_rate.png": f"Elevation rate demand |q̇_el| (deg/s) {_GRID}.",
    "reference_el_accel.png": f"Elevation acceleration demand |q̈_el| (rad/s²) {_GRID}.",
    "reference_el_torque.png": f"Elevation motor torque demand, J_el·q̈_el plus the disturbance torques (N·m), {_GRID}.",
    "reference_trackable.png": "Feasibility: the largest ratio of demand to drive limit (torque or speed, either axis) "
    "over grid azimuth and target elevation (deg); line: the highest trackable elevation per azimuth, refined "
    "to 0.01 deg.",
    "reference_track.png": "The design's target: deck-frame axis angles (deg), rates (deg/s) and accelerations "
    "(rad/s²) against time (s), with the drive limits dotted.",
}


def _caption_from_name(name: str) -> str:
    stem = Path(name).stem.replace("_", " ")
    return f"{stem} (written by the command; axis labels carry the units)."


@section("models", "Plant family: the drive models over elevation", jobs=("models",))
def _models_section(ctx: Context) -> list[str] | None:
    doc = ctx.json("models.json")
    if not doc:
        return None
    blocks = [ctx.text(
        "Torque → load-speed model of each axis (mechanics as in [drive.<axis>]), one per study elevation; "
        "the azimuth inertia follows J_az(el). DC gain in (rad/s)/(N·m); poles in rad/s."
    )]
    for axis in ("azimuth", "elevation"):
        rows = doc.get(axis) or []
        if not rows:
            continue
        same = all(r.get("poles") == rows[0].get("poles") for r in rows)
        show = rows[:1] if same else rows
        trs = []
        for r in show:
            poles = [complex(*p) for p in r.get("poles", [])]
            slow = min((abs(p) for p in poles), default=float("nan"))
            trs.append((
                f"{r['el_deg']:g}" + (" (all)" if same else ""),
                r.get("dc_gain"),
                slow,
                r.get("resonance_hz"),
                r.get("antiresonance_hz"),
                len(poles),
            ))
        blocks.append(ctx.table(
            ["elevation (deg)", "DC gain ((rad/s)/(N·m))", "slowest |pole| (rad/s)", "resonance (Hz)",
             "anti-resonance (Hz)", "poles"],
            trs,
            f"{axis.capitalize()} drive: torque → load-speed model"
            + (" (identical at every elevation)" if same else " at each study elevation"),
        ))
    blocks += ctx.figures([
        ("models_bode_azimuth.png", "Azimuth drive: Bode magnitude (dB of (rad/s)/(N·m)) and phase (deg) against "
         "frequency (Hz) of torque → load speed and torque → motor speed, one curve per study elevation "
         "(colour), the constant-J_az0 model dashed; bottom row: gain relative to the constant-J model (dB)."),
        ("models_bode_elevation.png", "Elevation drive: Bode magnitude (dB of (rad/s)/(N·m)) and phase (deg) against "
         "frequency (Hz); the elevation plant does not depend on elevation."),
    ])
    return blocks


def _axis_spec(d: Design) -> dict[str, float]:
    c = getattr(d, "controller", None)
    cs = getattr(c, "cascade", None) if c is not None else None
    if cs is None:
        return {}
    return {"gm_db": cs.gain_margin_db, "pm_deg": cs.phase_margin_deg, "ms": cs.ms_max}


def _controller_figures(ctx: Context, doc: dict[str, Any]) -> list[str]:
    import matplotlib.pyplot as plt

    spec = _axis_spec(ctx.design)
    blocks = []
    # margins over elevation
    fig, axs = plt.subplots(1, 3, figsize=(13, 3.6))
    for axis, c in (("azimuth", "C0"), ("elevation", "C1")):
        a = doc.get(axis)
        if not a:
            continue
        for ax, key, lab in zip(axs, ("gm_db", "pm_deg", "ms"), ("gain margin (dB)", "phase margin (deg)", "Ms"),
                                strict=True):
            ax.plot(a["el_deg"], [np.nan if v is None else v for v in a[key]], "o-", ms=3, color=c,
                    label=f"{axis} ({a.get('schedule', '')})")
            ax.set(xlabel="elevation (deg)", ylabel=lab)
    for ax, key in zip(axs, ("gm_db", "pm_deg", "ms"), strict=True):
        if key in spec:
            ax.axhline(spec[key], color="r", ls="--", lw=1, label="spec")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Stability margins of the position loop over elevation (variable-J plant)")
    fig.tight_layout()
    blocks.append(ctx.figure(fig, "Gain margin (dB), phase margin (deg) and sensitivity peak Ms of each axis at "
                              "every grid elevation (deg), on the variable-J plant; red dashed: the design's spec.",
                             wide=True))
    return blocks


@section("controllers", "Controllers: margins, Bode, Nyquist, steps, sensitivity", jobs=("design",))
def _controllers_section(ctx: Context) -> list[str] | None:
    doc = ctx.json("design.json")
    if not doc:
        return None
    spec = _axis_spec(ctx.design)
    blocks = []
    if spec:
        blocks.append(ctx.text(f"Specification: gain margin ≥ {spec['gm_db']:g} dB, phase margin ≥ {spec['pm_deg']:g}°, "
                               f"Ms ≤ {spec['ms']:g}, at every grid elevation on the variable-J plant."))
    for axis in ("azimuth", "elevation"):
        a = doc.get(axis)
        if not a:
            continue
        n = len(a.get("el_deg", []))
        fails = []
        rows = []
        for k in range(n):
            vals = {key: (a.get(key) or [None] * n)[k] for key in
                    ("gm_db", "pm_deg", "crossover_hz", "bandwidth_hz", "ms", "mt")}
            stable = (a.get("stable") or [True] * n)[k]
            meets = bool(stable) and all(v is not None for v in vals.values()) and (
                not spec or (vals["gm_db"] >= spec["gm_db"] and vals["pm_deg"] >= spec["pm_deg"]
                             and vals["ms"] <= spec["ms"]))
            if not meets:
                fails.append(a["el_deg"][k])
            rows.append((a["el_deg"][k], *vals.values(), "yes" if stable else "NO", "yes" if meets else "NO"))
        blocks.append(ctx.table(
            ["elevation (deg)", "GM (dB)", "PM (deg)", "crossover (Hz)", "bandwidth (Hz)", "Ms", "Mt", "stable",
             "meets spec"],
            rows, f"{axis.capitalize()} axis, {a.get('schedule', '')} design: margins of the position loop at every "
                  "grid elevation (variable-J plant)", num_cols=range(0, 7)))
        if fails:
            blocks.append(ctx.text(f"{axis.capitalize()}: the spec is NOT met at elevations "
                                   f"{', '.join(f'{e:g}' for e in fails)} deg."))
        steps = a.get("step_info") or []
        if steps:
            keys = list(steps[0])
            idx = range(len(steps)) if len(steps) <= 5 else sorted({0, len(steps) // 2, len(steps) - 1})
            blocks.append(ctx.table(["elevation (deg)", *[k.replace("_", " ") for k in keys]],
                                    [(a["el_deg"][k], *[steps[k].get(kk) for kk in keys]) for k in idx],
                                    f"{axis.capitalize()} axis: step responses (reference and disturbance step) at the "
                                    "lowest, middle and highest grid elevation", num_cols=range(0, len(keys) + 1)))
    alt = doc.get("alternative")
    if alt:
        rows = []
        for axis in ("azimuth", "elevation"):
            for name, a in ((doc.get(axis, {}).get("schedule", "main"), doc.get(axis)), (alt.get("schedule"), alt.get(axis))):
                if not a:
                    continue
                gm = [v for v in a.get("gm_db", []) if v is not None]
                pm = [v for v in a.get("pm_deg", []) if v is not None]
                ms = [v for v in a.get("ms", []) if v is not None]
                fails = a.get("fails_at_el_deg") or []
                rows.append((axis, name, min(gm) if gm else None, min(pm) if pm else None, max(ms) if ms else None,
                             ", ".join(f"{e:g}" for e in fails) if fails else "none"))
        blocks.append(ctx.table(
            ["axis", "schedule", "smallest GM (dB)", "smallest PM (deg)", "largest Ms", "spec missed at EL (deg)"],
            rows, "Constant-J design versus the elevation-scheduled design, both on the variable-J plant "
            "(worst case over the grid elevations)", num_cols=(2, 3, 4)))
    trk = doc.get("predicted_tracking") or []
    if trk:
        keys = [k for k in trk[0] if k not in ("los_az_deg", "el_deg")]
        blocks.append(ctx.table(
            ["LOS azimuth (deg)", "elevation (deg)", *[k.replace("_arcsec", " (arcsec)").replace("_s", " (s)")
                                                      .replace("_", " ") for k in keys]],
            [(t.get("los_az_deg"), t.get("el_deg"), *[t.get(k) for k in keys]) for t in trk],
            "Tracking error the design predicts for the Table I reference, from the closed-loop frequency response "
            "at the ship-motion frequencies (compare with the simulation below)", num_cols=range(0, 2 + len(keys))))
    blocks += _controller_figures(ctx, doc) if not ctx.has("design_margins.png") else []
    for f in ctx.results.get("design", {}).get("files", []):
        if str(f).endswith(".png"):
            name = Path(f).name
            blocks.append(ctx.figure(Path(f), _DESIGN_CAPTIONS.get(name, _caption_from_name(name)),
                                     wide=name in WIDE_FIGURES))
    return blocks


_DESIGN_CAPTIONS: dict[str, str] = {
    "design_bode.png": "Bode magnitude (dB) and phase (deg) against frequency (Hz) of the open position loop L of "
    "each axis, broken at the plant input, with the crossover, gain margin and phase margin marked; one curve per "
    "grid elevation.",
    "design_nyquist.png": "Nyquist plot of L near −1 (Re L, Im L) for each axis, with the circle |1+L| = 1/Ms of "
    "the spec.",
    "design_steps.png": "Step responses against time (s): unit position-reference step (feedback only, angle per step) and "
    "a 50 N·m disturbance-torque step on the load (angle error in arcsec), per axis and elevation.",
    "design_sensitivity.png": "Sensitivity |S| = |1/(1+L)| and complementary sensitivity |T| = |L/(1+L)| (dB) "
    "against frequency (Hz) for each axis, with the Ms bound.",
    "design_margins.png": "Gain margin (dB), phase margin (deg) and Ms of the constant-J and the scheduled design "
    "at every grid elevation (deg), on the variable-J plant, with the spec.",
}


@section("closed-loop", "Closed-loop results: pointing error",
         jobs=("simulate", "simulate:grid", "simulate:compare_inertia"))
def _simulate_section(ctx: Context) -> list[str] | None:
    doc = ctx.json("simulate.json")
    if not doc:
        return None
    pe = doc.get("pointing_error_arcsec", {})
    rows = []
    for k, lab in (("los", "drive line of sight (los)"), ("total_los", "total line of sight (incl. attitude sensor)"),
                   ("azimuth", "azimuth, on sky (Δaz·cos el)"), ("elevation", "elevation")):
        if k in pe:
            rows.append((lab, pe[k].get("rms"), pe[k].get("p95"), pe[k].get("max")))
    los = pe.get("los", {})
    met = meets_goal(los)
    sim = ctx.design.simulation if hasattr(ctx.design, "simulation") else None
    where = (f" Target at grid azimuth {sim.target_az_deg:g}°, elevation {sim.target_el_deg:g}°, "
             f"{sim.duration_s:g} s." if sim is not None else "")
    blocks = [ctx.text(f"Controller: {doc.get('controller', '?')}; statistics after a settling window of "
                       f"{doc.get('settle_s', float('nan')):g} s.{where} Goal: los RMS ≤ {GOAL_RMS_ARCSEC:g} arcsec and "
                       f"max ≤ {GOAL_MAX_ARCSEC:g} arcsec: {'MET' if met else 'NOT met'}.")]
    blocks.append(ctx.table(["error", "RMS (arcsec)", "p95 (arcsec)", "max (arcsec)"], rows,
                            "Pointing error of the closed loop (single run)"))
    tp, sf = doc.get("torque_peak_nm", {}), doc.get("saturated_fraction", {})
    dr = ctx.design.drive
    trs = []
    for axis in ("azimuth", "elevation"):
        if axis in tp:
            lim = getattr(dr, axis).torque_max_nm if dr else None
            trs.append((axis, tp.get(axis), lim, sf.get(axis)))
    if trs:
        blocks.append(ctx.table(["axis", "peak torque (N·m)", "limit (N·m)", "time saturated (fraction)"], trs,
                                "Motor torque of the closed loop (single run)"))
    blocks += _limits_blocks(ctx, ctx.json("simulate_limits.json"), "the single run")
    for key in ("simulate", "simulate:grid", "simulate:compare_inertia"):
        if key == "simulate:grid" and ctx.ran(key):
            g = ctx.json("simulate_grid.json")
            if g:
                blocks += _grid_blocks(ctx, g)
                gl = ctx.json("simulate_grid_limits.json")
                blocks += _limits_blocks(ctx, gl, f"the grid's worst point ({gl.get('target')})" if gl else "")
        if key == "simulate:compare_inertia" and ctx.ran(key):
            c = ctx.json("compare_inertia.json")
            if c:
                blocks += _inertia_blocks(ctx, c)
        for f in ctx.results.get(key, {}).get("files", []):
            if str(f).endswith(".png"):
                name = Path(f).name
                blocks.append(ctx.figure(Path(f), _SIMULATE_CAPTIONS.get(name, _caption_from_name(name)),
                                         wide=name in WIDE_FIGURES))
    return blocks


def _limits_blocks(ctx: Context, lim: dict[str, Any] | None, what: str) -> list[str]:
    """The limiting-term table of a ``simulate*_limits.json`` document."""
    if not lim or not lim.get("without"):
        return []
    base = lim.get("baseline", {})
    lrows = [("(nothing off: baseline)", base.get("los_rms_arcsec"), base.get("los_max_arcsec"), 1.0, 1.0)]
    failed = []
    for term, v in lim["without"].items():
        if "error" in v:
            lrows.append((term, "not run ¹", None, None, None))
            failed.append(f"{term}: {v['error']}")
        else:
            lrows.append((term, v.get("los_rms_arcsec"), v.get("los_max_arcsec"), v.get("rms_reduction_factor"),
                          v.get("max_reduction_factor")))
    out = [ctx.table(
        ["term switched off", "los RMS (arcsec)", "los max (arcsec)", "RMS reduction (×)", "max reduction (×)"],
        lrows, f"What limits the error of {what}, measured: the run repeated with one term switched off at a time "
               f"({lim.get('method', '')}). Limiting term: {lim.get('limiting_term_rms')} (RMS), "
               f"{lim.get('limiting_term_max')} (max).")]
    if failed:
        out.append(ctx.text(*[f"¹ {f}" for f in failed]))
    return out


def _grid_blocks(ctx: Context, g: dict[str, Any]) -> list[str]:
    pe = g["pointing_error_arcsec"]["los"]
    rms, mx = np.asarray(pe["rms"], float), np.asarray(pe["max"], float)
    met = np.asarray(g.get("goal_met", []), bool)
    az, el = g["grid"]["az_deg"], g["grid"]["el_deg"]
    rows = []
    for i, e in enumerate(el):
        rows.append((f"{e:g}", float(rms[i].max()), float(mx[i].max()),
                     f"{int(met[i].sum())} / {met.shape[1]}" if met.size else "—"))
    return [ctx.text(
        f"The whole study grid ({len(az)} × {len(el)} targets, controller {g.get('controller')}, J_az "
        f"{'variable' if g.get('variable_inertia') else 'constant'}), {g.get('wall_s', float('nan')):.1f} s on "
        f"{g.get('workers')} processes; goal met at {int(met.sum()) if met.size else 0} of {rms.size} points."),
        ctx.table(["elevation (deg)", "worst los RMS over azimuth (arcsec)", "worst los max (arcsec)",
                   "azimuths meeting the goal"], rows, "Drive line-of-sight error over the study grid, per elevation")]


def _inertia_blocks(ctx: Context, c: dict[str, Any]) -> list[str]:
    els = c.get("el_deg", [])
    rows = []
    for case in c.get("cases", []):
        res = {r["el_deg"]: r for r in case.get("results", [])}
        cells = []
        for e in els:
            r = res.get(e)
            cells.append("—" if r is None else f"{r['los_rms_arcsec']:.3g} / {r['los_max_arcsec']:.3g}")
        rows.append((case.get("case", "?"), *cells))
    ij = c.get("inertia_kg_m2", {})
    return [ctx.table(
        ["case", *[f"EL {e:g}°: RMS / max (arcsec)" for e in els]], rows,
        f"Constant versus variable inertia (J_az {ij.get('el0', 0):g} → {ij.get('el90', 0):g} kg·m²): drive LOS error "
        f"RMS / max after {c.get('settle_s', 0):g} s, target azimuth {c.get('target_az_deg', 0):g}°, same sea and seed",
        num_cols=range(1, 1 + len(els)))]


_SIMULATE_CAPTIONS: dict[str, str] = {
    "simulate_errors.png": "Pointing error (arcsec) against time (s): drive line of sight (los), total line of sight "
    "and the per-axis errors, the settling window shaded; below, the ship's roll, pitch and yaw (deg).",
    "simulate_histogram.png": "Distribution of the pointing errors (probability density, 1/arcsec) after the settling "
    "window: line-of-sight errors (left) and per-axis errors on the sky (right), in arcsec.",
    "simulate_torque.png": "Motor torque (N·m) of each axis against time (s), with its limit dashed and the settling "
    "window shaded.",
    "simulate_grid_los_rms.png": "Drive line-of-sight error RMS (arcsec) at every study target, over grid azimuth "
    f"and elevation (deg); red contour: the {GOAL_RMS_ARCSEC:g} arcsec goal.",
    "simulate_grid_los_max.png": "Drive line-of-sight error max (arcsec) at every study target, over grid azimuth "
    f"and elevation (deg); red contour: the {GOAL_MAX_ARCSEC:g} arcsec goal.",
    "compare_inertia.png": "Constant versus variable J_az: drive LOS error RMS (left) and max (right) in arcsec "
    "against target elevation (deg), for each plant/controller case; dotted: the goal.",
}


@section("mpc", "MPC timing", jobs=("mpc_timing",))
def _mpc_section(ctx: Context) -> list[str] | None:
    doc = ctx.json("mpc_timing.json")
    if not doc:
        return None
    rows = []
    for name, v in doc.get("controllers", {}).items():
        st, pe = v.get("stats", {}), v.get("pointing_error_arcsec", {}).get("los", {})
        rows.append((name, st.get("solves"), st.get("median_us"), st.get("p99_us"), st.get("iters_median"),
                     st.get("failures"), st.get("fallback"), st.get("rebuilds"), pe.get("rms"), pe.get("max")))
    sim = ctx.json("simulate.json")
    blocks = [ctx.text(
        f"A {doc.get('duration_s', 0):g} s closed-loop run of the design's single target with the MPC; times per "
        "step include the Python-side update of the problem. The MPC's speed targets: OSQP MPC at N = 20 median "
        "≤ 60 µs and p99 ≤ 250 µs; CasADi NMPC at N = 20 median ≤ 1.5 ms (make bench measures them, and the peers "
        "python-control, CVXPY, do-mpc and acados on the same problems: benchmarks/mpc.py, benchmarks/nmpc.py)."
        + (f" The cascade's single run above: los RMS {sim['pointing_error_arcsec']['los']['rms']:.3g} arcsec."
           if sim and "pointing_error_arcsec" in sim else "")),
        ctx.table(["controller", "solves", "median (µs)", "p99 (µs)", "iterations (median)", "failed", "fallback steps",
                   "QP rebuilds", "los RMS (arcsec)", "los max (arcsec)"], rows,
                  "MPC per-step solve statistics and its pointing error", num_cols=range(1, 10)),
    ]
    blocks += ctx.figures([("mpc_timing.png", "Histogram of the MPC solve time per step (µs, log scale) over the "
                            "closed-loop run, median and p99 in the legend.")])
    return blocks


from . import controllers as _controllers  # noqa: E402,F401  (registers the controller comparison section)
