"""The exported controller described for people and for programs: ``schedule.csv``,
``controller.json`` and ``EXPORT.md``.

Every number comes from the synthesised :class:`seadrive.controllers.cascade.runtime.CascadeController` (its
gains, the per-sample coefficients its update uses, its options); the difference equations in
``EXPORT.md`` are those of :meth:`~seadrive.controllers.cascade.runtime.CascadeController.symbolic`, written out.
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np

from .cgen import FIELDS

__all__ = ["SCHEDULE_COLUMNS", "state_names", "schedule_table", "schedule_csv", "controller_document",
           "interface_sections", "export_markdown"]

#: Per axis: ``(column suffix, AxisGains attribute or coefficient, unit, meaning)``; the column is
#: ``<az|el>_<suffix>``; ``_1`` marks a dimensionless number.
SCHEDULE_COLUMNS: tuple[tuple[str, str, str, str], ...] = (
    ("kv_nm_s_rad", "kv", "N m s/rad", "speed-loop proportional gain Kv"),
    ("wi_rad_s", "wi", "rad/s", "speed PI zero wi"),
    ("kp_1_s", "kp", "1/s", "position gain Kp"),
    ("wpi_rad_s", "wpi", "rad/s", "position PI zero (0: P position loop)"),
    ("wf_rad_s", "wf", "rad/s", "corner of the speed estimate's low-pass"),
    ("notch_wn_rad_s", "notch_wn", "rad/s", "notch centre (0: no notch)"),
    ("notch_zeta_zero_1", "notch_zz", "1", "notch zero damping"),
    ("notch_zeta_pole_1", "notch_zp", "1", "notch pole damping"),
    ("observer_1", "observer", "1", "disturbance observer on (1) or off (0)"),
    ("wq_rad_s", "wq", "rad/s", "observer Q-filter corner"),
    ("inertia_kg_m2", "inertia", "kg m^2", "nominal inertia Jn of the observer and the feed-forward"),
    ("delay_samples", "delay_samples", "samples", "measurement delay m the loop compensates"),
    ("a_speed_1", "a_speed", "1", "speed filter coefficient a = exp(-wf T)"),
    ("b_q_1", "b_q", "1", "Q-filter coefficient b = exp(-wq T)"),
    ("tau_f_s", "tau_f", "s", "speed-estimate lag 1/wf in the rate feed-forward"),
    ("notch_b0_1", "n_b0", "1", "notch numerator b0 (Tustin, pre-warped at wn)"),
    ("notch_b1_1", "n_b1", "1", "notch numerator b1"),
    ("notch_b2_1", "n_b2", "1", "notch numerator b2"),
    ("notch_a1_1", "n_a1", "1", "notch denominator a1 (a0 = 1)"),
    ("notch_a2_1", "n_a2", "1", "notch denominator a2"),
    ("current_kp_v_a", "current_kp", "V/A", "drive's PI current-loop proportional gain (in the drive, for reference)"),
    ("current_ki_v_a_s", "current_ki", "V/(A s)", "drive's PI current-loop integral gain (in the drive, for reference)"),
    ("scale_1", "scale", "1", "bandwidth scale the synthesis applied to the targets (1: targets met)"),
)

#: With a speed lead (``speed_lead_hz``) on some axis, these columns follow (identity ``1, 0, 0`` on an
#: axis without one).
LEAD_COLUMNS: tuple[tuple[str, str, str, str], ...] = (
    ("lead_b0_1", "l_b0", "1", "speed lead numerator b0 (Tustin of (1 + s/wz)/(1 + s/wp))"),
    ("lead_b1_1", "l_b1", "1", "speed lead numerator b1"),
    ("lead_a1_1", "l_a1", "1", "speed lead denominator a1 (a0 = 1)"),
)

#: Coefficients the update interpolates in the measured elevation (the others follow from them).
INTERPOLATED = ("kv", "wi", "kp", "wpi", "a_speed", "b_q", "inertia", "n_b0", "n_b1", "n_b2", "n_a1", "n_a2", "tau_f")


def state_names(ctl) -> list[str]:
    """Names (with units) of the cascade's state vector, in order.

    Parameters
    ----------
    ctl
        The :class:`~seadrive.controllers.cascade.runtime.CascadeController`.
    """
    names: list[str] = []
    for tag, m in zip(("az", "el"), ctl.m, strict=True):
        names += [f"{tag}_angle_prev1_rad (encoder angle one sample ago)",
                  f"{tag}_angle_prev2_rad (two samples ago)",
                  f"{tag}_speed_est_rad_s (filtered speed estimate)",
                  f"{tag}_speed_integrator_rad_s (speed PI integral state)",
                  f"{tag}_position_integrator_rad (position PI integral state)",
                  f"{tag}_notch_s1_nm (notch state 1, DF-II transposed)",
                  f"{tag}_notch_s2_nm (notch state 2)",
                  f"{tag}_observer_q1_nm (observer Q-filter stage 1)",
                  f"{tag}_observer_q2_nm (observer Q-filter stage 2 = disturbance estimate)"]
        names += [f"{tag}_torque_hist{i + 1}_nm (applied torque minus modelled-disturbance feed-forward, "
                  f"{i + 1} sample(s) ago)" for i in range(m + 2)]
        if ctl.lead[("az", "el").index(tag)]:
            names.append(f"{tag}_speed_lead_rad_s (speed lead state, DF-II transposed)")
    return with_shared_states(ctl, names)


def with_shared_states(ctl, names: list[str]) -> list[str]:
    """``names`` (the axes' states) followed by the states every exported controller ends with
    (the gyro filter's and the started flag), checked against ``ctl.n_state``.

    Parameters
    ----------
    ctl
        The controller (its ``n_state``).
    names
        The per-axis state names, in the state vector's order.

    Raises
    ------
    RuntimeError
        The names do not count ``ctl.n_state`` states.
    """
    names = [*names, *(f"gyro_prev_{c}_rad_s (previous gyro rate)" for c in "pqr"),
             *(f"gyro_accel_{c}_rad_s2 (filtered derivative of the gyro rate)" for c in "pqr"),
             "started_1 (0 before the first sample, then 1)"]
    if len(names) != ctl.n_state:
        raise RuntimeError(f"state layout: {len(names)} names for {ctl.n_state} states")
    return names


def _gain_values(g) -> dict[str, float]:
    from ..cascade.runtime import _axis_params

    names = ("kv", "wi", "kp", "wpi", "a_speed", "b_q", "inertia", "n_b0", "n_b1", "n_b2", "n_a1", "n_a2", "tau_f")
    par = dict(zip(names + (("l_b0", "l_b1", "l_a1") if g.lead is not None else ()), _axis_params(g), strict=True))
    par.setdefault("l_b0", 1.0)
    par.setdefault("l_b1", 0.0)
    par.setdefault("l_a1", 0.0)
    wn, zz, zp = g.notch if g.notch is not None else (0.0, 0.0, 0.0)
    return {**par, "wf": g.wf, "wq": g.wq, "notch_wn": wn, "notch_zz": zz, "notch_zp": zp,
            "observer": float(g.observer), "delay_samples": float(g.delay_samples), "current_kp": g.current_kp,
            "current_ki": g.current_ki, "scale": g.scale}


def schedule_table(ctl) -> dict[str, Any]:
    """``{"el_deg": [...], "columns": [...], "units": [...], "rows": [[...]]}``: one row per
    schedule elevation, both axes' gains and per-sample coefficients.

    Parameters
    ----------
    ctl
        The :class:`~seadrive.controllers.cascade.runtime.CascadeController`.
    """
    axes = ctl.cascade.axes()
    grid = np.asarray(axes[0].el, float)
    if not np.allclose(grid, axes[1].el):
        raise RuntimeError("the two axes' schedule grids differ")
    columns, units = ["el_deg"], ["deg"]
    cols = SCHEDULE_COLUMNS + (LEAD_COLUMNS if any(ctl.lead) else ())
    for tag in ("az", "el"):
        for suffix, _attr, unit, _doc in cols:
            columns.append(f"{tag}_{suffix}")
            units.append(unit)
    rows = []
    for i, e in enumerate(grid):
        row = [math.degrees(float(e))]
        for ad in axes:
            vals = _gain_values(ad.gains[i])
            row += [float(vals[attr]) for _s, attr, _u, _d in cols]
        rows.append(row)
    return {"el_deg": [r[0] for r in rows], "columns": columns, "units": units, "rows": rows}


def schedule_csv(table: dict[str, Any]) -> str:
    """``schedule.csv``: the header (units in the names, ``_1`` dimensionless), ``%.17g`` rows.

    Parameters
    ----------
    table
        :func:`schedule_table`.
    """
    buf = io.StringIO()
    buf.write(",".join(table["columns"]) + "\n")
    np.savetxt(buf, np.asarray(table["rows"], float), fmt="%.17g", delimiter=",")
    return buf.getvalue()


def _friction(ctl) -> dict[str, Any]:
    sp = ctl.spec
    doc: dict[str, Any] = {
        "enabled": bool(sp.friction_feedforward),
        "law": "tau_fr = scale * ((Fc f(r) + (Fs - Fc) f(r) exp(-(r'/vs)^2)) tanh(r'/band) + b r'), f(r) the "
               "angle factor: periodic linear interpolation of factor_table over angle_table_deg at the "
               "reference angle r (deg), r' the reference rate",
        "band_rad_s": math.radians(sp.friction_ff_band_deg_s),
        "scale_1": sp.friction_ff_scale,
    }
    for axis in ("azimuth", "elevation"):
        lo = getattr(ctl.design.loads, axis)
        doc[axis] = {"Fc_nm": lo.dry_friction_nm, "Fs_nm": lo.static_nm,
                     "vs_rad_s": math.radians(lo.stribeck_speed_deg_s), "b_nm_s_rad": lo.viscous_nm_s_rad,
                     "angle_table_deg": list(lo.nonuniformity_deg), "factor_table": list(lo.nonuniformity_factor)}
    return doc


def controller_document(ctl, table: dict[str, Any], spaces: dict[str, Any] | None, extra: dict[str, Any]) -> dict[str, Any]:
    """``controller.json``: the controller, machine-readable (everything ``EXPORT.md`` says).

    Parameters
    ----------
    ctl
        The :class:`~seadrive.controllers.cascade.runtime.CascadeController`.
    table
        :func:`schedule_table`.
    spaces
        :func:`seadrive.controllers.export.mat.controller_state_spaces` (orders and checks), or ``None``.
    extra
        Further top-level entries (verification, replay, versions).
    """
    sp = ctl.spec
    doc: dict[str, Any] = {
        "format": "seadrive-controller-export/1",
        "design": ctl.design.name,
        "controller": ctl.name,
        "schedule": ctl.cascade.schedule,
        "sample_time_s": ctl.dt,
        "delay_samples": list(ctl.m),
        "torque_max_nm": list(ctl.torque_max),
        "discretisation": "discrete by design at the drive rate (no continuous prototype is sampled): backward-"
                          "difference speed estimate and integrators, first-order low-pass exp(-w T), notch by "
                          "Tustin pre-warped at its centre; the plant models ZOH",
        "inputs": [{"name": n, "c_field": cf, "unit": u, "description": d} for n, cf, u, d in FIELDS],
        "outputs": [{"name": "torque_az_nm", "unit": "N m"}, {"name": "torque_el_nm", "unit": "N m"}],
        "state": state_names(ctl),
        "schedule_table": {"variable": "measured elevation (encoder), rad; linear interpolation of the "
                                       f"coefficients {', '.join(INTERPOLATED)}, held at the end values "
                                       "outside the grid",
                           **table},
        "options": {
            "observer": [bool(ad.gains[0].observer) for ad in ctl.cascade.axes()],
            "delay_compensation": sp.delay_compensation, "feedforward_rate": sp.feedforward_rate,
            "feedforward_accel": sp.feedforward_accel, "feedforward_gyro": sp.feedforward_gyro,
            "gyro_filter_hz": sp.gyro_filter_hz, "anti_windup_ratio_1": sp.anti_windup_ratio,
        },
        "friction_feedforward": _friction(ctl),
        "axis_directions": {
            "tilt_rotation": np.asarray(ctl._rtilt, float).tolist(),
            "azimuth_offset_rad": float(ctl._az_offset),
            "u_az": "R_tilt (0, 0, 1)", "u_el": "R_tilt (-sin(az + offset), cos(az + offset), 0)",
        },
    }
    if spaces is not None:
        doc["state_spaces"] = {
            axis: {"orders": s["orders"], "markov_error": s["markov_error"], "frequency_error": s["frequency_error"]}
            for axis, s in spaces.items()
        }
    doc.update(extra)
    return doc


def interface_sections(delay_samples: int, *, mat_what: str, tables_what: str,
                       delay_note: str = "the controller compensates that delay: do not compensate it again") -> list[str]:
    """The sections of ``EXPORT.md`` every exported controller shares (its C interface is the
    same): the files, the call sequence, what the caller must provide and the frames.

    Parameters
    ----------
    delay_samples
        Measurement delay of the encoder readings the controller is given (samples).
    mat_what, tables_what
        What ``controller.mat`` and ``schedule.csv``/``controller.json`` hold (one line each).
    delay_note
        How the controller handles the delay (the Frames paragraph's parenthesis).
    """
    lines = [
        "## Files",
        "",
        "| file | what |",
        "| --- | --- |",
        "| `controller.h`, `controller.c` | the controller, C99, `<math.h>` only, no heap, no globals |",
        "| `Makefile` | `make` builds `libseadrive_ctl.a` and `replay` (`-std=c99 -pedantic -Wall -Wextra "
        "-Werror -O2 -Wconversion -Wshadow`); `make check` runs the replay |",
        "| `replay.csv`, `replay.c` | one closed-loop run of the simulator, every sample: the controller's inputs "
        "and the torques; `./replay replay.csv` prints `samples=N max_abs_error_nm=X mean_step_ns=Y`, exit 0 "
        "when X is within the header's `tolerance_nm` |",
        f"| `controller.mat` | {mat_what} |",
        f"| `schedule.csv`, `controller.json` | {tables_what} |",
        "",
        "## Call sequence",
        "",
        "```c",
        '#include "controller.h"',
        "seadrive_ctl_t ctl;            /* caller-owned state, no heap */",
        "seadrive_ctl_in_t in;",
        "seadrive_ctl_out_t out;",
        "seadrive_ctl_init(&ctl);       /* once before the first sample, and to restart */",
        "for (;;) {                     /* every T */",
        "    /* fill in: encoder angles, gyro rates, reference angle/rate/acceleration */",
        "    seadrive_ctl_step(&ctl, &in, &out);",
        "    /* apply out.torque_az_nm, out.torque_el_nm (already limited) */",
        "}",
        "```",
        "",
        "## What the caller must provide, every sample (SI, all finite)",
        "",
        "| field | unit | meaning |",
        "| --- | --- | --- |",
    ]
    lines += [f"| `{cf}` | {u} | {d} |" for _n, cf, u, d in FIELDS]
    lines += [
        "",
        "Frames: deck azimuth from the bow, clockwise towards starboard; elevation above the deck plane; "
        "body rates in the ship frame (x bow, y starboard, z down). The encoder angles are the load-side "
        f"readings as they arrive, {delay_samples} sample(s) old ({delay_note}); the gyro rates delayed alike. "
        "The reference is the axis command for the same sample time as the torque being computed (not "
        "delayed). The output torque is the motor torque command to the current loop, positive in the axis' "
        "positive direction.",
        "",
    ]
    return lines


def export_markdown(ctl, table: dict[str, Any], spaces: dict[str, Any] | None, extra: dict[str, Any]) -> str:
    """``EXPORT.md``: block diagram, difference equations, call sequence, discretisation, what
    the caller must provide, and what was verified.

    Parameters
    ----------
    ctl, table, spaces, extra
        As for :func:`controller_document`.
    """
    sp = ctl.spec
    dt = ctl.dt
    m_az, m_el = ctl.m
    ver = extra.get("verification", {})
    lines = [
        f"# Exported controller: {ctl.name} of design `{ctl.design.name}`",
        "",
        f"Both axes, one call per drive sample, T = {dt:.9g} s ({1 / dt:.9g} Hz). Measurement delay "
        f"m = {m_az} (azimuth) / {m_el} (elevation) samples. Torque limits {ctl.torque_max[0]:g} / "
        f"{ctl.torque_max[1]:g} N m. Schedule: `{ctl.cascade.schedule}` on the measured elevation over "
        f"{len(table['el_deg'])} grid points ({table['el_deg'][0]:g} to {table['el_deg'][-1]:g} deg).",
        "",
        *interface_sections(m_az, mat_what="per axis and schedule elevation the minimal linear controller (`feedback`: "
                            "angle -> torque; `full`: every linear input), the plant family, the schedule",
                            tables_what="the gains per elevation with units; everything here, machine-readable"),
        *_md_diagram(),
        *_md_equations(ctl, sp),
        *_md_numbers(ctl, sp),
        *_md_discretisation(m_az),
    ]
    if spaces is not None:
        for axis, s in spaces.items():
            lines.append(f"- {axis}: feedback orders {sorted(set(s['orders']['feedback']))}, full orders "
                         f"{sorted(set(s['orders']['full']))} (from {s['orders']['jacobian']} states).")
    return "\n".join(lines + md_verification(ver, extra))


def md_verification(ver: dict[str, Any], extra: dict[str, Any]) -> list[str]:
    """``EXPORT.md``'s closing lines: the checks made at export (``ver``), the CasADi version.

    Parameters
    ----------
    ver
        The verification entries (name -> result); empty when there was no C compiler.
    extra
        The export's extra facts (``casadi_version``).
    """
    lines = ["", "## Verification at export", ""]
    lines += [f"- {k}: {v}" for k, v in ver.items()] if ver else ["- not verified (no C compiler)"]
    return lines + ["", f"Generated by seadrive with CasADi {extra.get('casadi_version', '?')}.", ""]


def _md_diagram() -> list[str]:
    """``EXPORT.md``: the block diagram of one axis."""
    return [
        "## Block diagram (one axis)",
        "",
        "```",
        "  r, r', r''  --->[delay comp.: r_m = r - mT r' + (mT)^2 r''/2]--(+)--> e -->[Kp (1 + wpi T z/(z-1))]--(+)--> w_cmd",
        "                                                                 ^ -th                                   ^ w_ff = r' - (mT + T/2 + 1/wf) r''",
        "  th (encoder) --->[D(z) = (1-a)(z-1)/(T(z-a))]--> v ------------------------------------------------(-)",
        "  w_cmd - v -->[Kv (1 + wi T z/(z-1)), anti-windup]--(+ Jn r'')--> tau_c --(-)--> [notch N(z)] --(+ tau_dm)--> [limit] --> tau",
        "                                                                           ^ d_hat",
        "  d_hat = Q(z) [ Jn (th - 2 th z^-1 + th z^-2)/T^2 - (tau_h[m] + tau_h[m+1])/2 ],  Q = ((1-b) z/(z-b))^2",
        "  tau_dm = Jn u . omega_dot (gyro, filtered derivative) + friction model at (r, r')   (outside the observer)",
        "```",
        "",
    ]


def _md_equations(ctl: Any, sp: Any) -> list[str]:
    """``EXPORT.md``: the difference equations, with the paths the spec ``sp`` switches on."""
    return [
        "## Difference equations (sample k; per axis; all coefficients in `schedule.csv`, interpolated in the "
        "measured elevation)",
        "",
        "First sample: `th[k-1] = th[k-2] = th[k]` and `gyro[k-1] = gyro[k]` (no start-up kick).",
        "",
        "```",
        "th_d  = th[k] - th[k-1]",
        "v[k]  = a v[k-1] + (1 - a) th_d / T                                   speed estimate",
        "r_m   = r - mT r' + (mT)^2 r''/2" + ("" if sp.delay_compensation else "   (off: r_m = r)"),
        "e     = r_m - th[k]",
        "ip[k] = ip[k-1] + wpi T e",
        "w_cmd = Kp (e + ip[k])" + (" + r' - (mT + T/2 + tau_f) r''" if sp.feedforward_rate else ""),
        "ev    = w_cmd - v[k]",
        *(["ev    = l_b0 ev + ld[k-1];  ld[k] = l_b1 ev - l_a1 (l_b0 ev + ld[k-1])   speed lead (before the PI)"]
          if any(ctl.lead) else []),
        "iv'   = iv[k-1] + wi T ev",
        "tau_c = Kv (ev + iv')" + (" + Jn r''" if sp.feedforward_accel else ""),
        "wd    = Jn (th[k] - 2 th[k-1] + th[k-2]) / T^2 - (h[m] + h[m+1]) / 2   observer (h: torque history)",
        "q1[k] = b q1[k-1] + (1 - b) wd",
        "q2[k] = b q2[k-1] + (1 - b) q1[k]                                     d_hat = q2[k]",
        "t_in  = tau_c - q2[k]",
        "t_n   = b0 t_in + s1                                                  notch, DF-II transposed",
        "s1    = b1 t_in - a1 t_n + s2",
        "s2    = b2 t_in - a2 t_n",
        "w_dot = ag w_dot + (1 - ag) (gyro[k] - gyro[k-1]) / T,  ag = exp(-2 pi f_g T)",
        "tau_dm = " + " + ".join(
            (["Jn u . w_dot"] if sp.feedforward_gyro else []) + (["tau_fr(r, r')"] if sp.friction_feedforward else [])
        ) if (sp.feedforward_gyro or sp.friction_feedforward) else "tau_dm = 0",
        "t_un  = t_n + tau_dm",
        "tau   = min(max(t_un, -tau_max), tau_max)                             output",
        "iv[k] = iv' + r_aw wi T (tau - t_un) / Kv                             anti-windup (back-calculation)",
        "h     = [tau - tau_dm, h[0], ..., h[m]]                               torque history, m + 2 long",
        "```",
        "",
    ]


def _md_numbers(ctl: Any, sp: Any) -> list[str]:
    """``EXPORT.md``: this design's numbers (azimuth at the first grid elevation) and the friction model."""
    g_az = ctl.cascade.azimuth.gains[0]
    return [
        f"Numbers of this design (azimuth at the first grid elevation): Kv = {g_az.kv:.6g} N m s/rad, wi = "
        f"{g_az.wi:.6g} rad/s, Kp = {g_az.kp:.6g} 1/s, wf = {g_az.wf:.6g} rad/s, wq = {g_az.wq:.6g} rad/s, Jn = "
        f"{g_az.inertia:.6g} kg m^2; gyro filter f_g = {sp.gyro_filter_hz:g} Hz; anti-windup r_aw = "
        f"{sp.anti_windup_ratio:g}. Axis directions: `u_az = R_tilt (0,0,1)`, `u_el = R_tilt (-sin(az + "
        "offset), cos(az + offset), 0)` with the measured azimuth (`controller.json` axis_directions).",
        "",
        "Friction model (`controller.json` friction_feedforward): " + (
            "`tau_fr = s ((Fc f + (Fs - Fc) f exp(-(r'/vs)^2)) tanh(r'/band) + b r')`, `f` the angle factor "
            "table at the reference angle." if sp.friction_feedforward else "off."),
        "",
    ]


def _md_discretisation(m_az: int) -> list[str]:
    """``EXPORT.md``: the discretisation and the linear state spaces of ``controller.mat``."""
    return [
        "## Discretisation",
        "",
        "The controller is discrete by design at the drive rate (it is not a sampled continuous prototype): "
        "backward-difference speed estimate and integrators (`T z/(z-1)`), first-order low-passes "
        "`(1-a) z/(z-a)` with `a = exp(-w T)`, the notch by Tustin pre-warped at its centre. The plant models "
        "in `controller.mat` are the zero-order-hold discretisation at T with the current loop and the "
        f"measurement delay ({m_az} sample(s)).",
        "",
        "## The linear state spaces (`controller.mat`)",
        "",
        "`controller.<axis>.feedback`: `tau = G(z) th`, the encoder angle (rad) to the torque (N m) at rest at "
        "each schedule elevation (one cell per elevation, `el_deg`); the loop broken at the plant input is "
        "`L = -G P` with `plant.<axis>` (torque command -> measured angle). `controller.<axis>.full`: inputs "
        "angle, reference angle, rate, acceleration, gyro p, q, r (the elevation axis' gyro projection taken "
        "at azimuth 0). The friction feed-forward (a static nonlinearity of the reference) and the torque "
        "limit are not in them. Each is an exact minimal realisation of the Jacobian of the generated "
        "update: no truncation (checked: Markov parameters to 1e-12, frequency response above 0.01 Hz to "
        "1e-7).",
    ]
