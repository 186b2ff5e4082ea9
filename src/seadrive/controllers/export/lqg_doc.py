"""The exported LQG described for programs and people: ``controller.json`` and ``EXPORT.md``.

Every number comes from the synthesised :class:`seadrive.controllers.lqg.runtime.LqgController`;
the difference equations are those of its
:meth:`~seadrive.controllers.lqg.runtime.LqgController.symbolic`, written out.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace
from typing import Any

import numpy as np

from .cgen import FIELDS
from .tables import interface_sections, md_verification

__all__ = ["controller_document", "export_markdown"]

#: The update's per-sample equations of one axis (the numbers of ``schedule.csv``, interpolated).
EQUATIONS = (
    "first sample (started = 0): xp = [Tx [th, r', r'', 0]; th (m times); 0], gyro_prev = gyro",
    "xc     = xp + L (th - Cy xp)                          Kalman correction (current form)",
    "d_hat  = xc[n + m]                                    the disturbance estimate (last state)",
    "[x_ref; u_ff] = Tm [r, r', r'', d_hat]                tracking state and torque (feed-forward)",
    "u_fb   = -Kx (xc[0..n-1] - x_ref) - Kz z              LQ feedback with integral action",
    "w_dot  = ag w_dot + (1 - ag) (gyro - gyro_prev) / T,  ag = exp(-2 pi f_g T)",
    "tau_dm = Jn u . w_dot + tau_fr(r, r') - s b r'        modelled disturbances, outside the estimator",
    "t_un   = u_ff + u_fb + tau_dm",
    "tau    = min(max(t_un, -tau_max), tau_max)            output",
    "xp+    = Aa xc + Ba (tau - tau_dm)                    prediction (the model sees the torque it models)",
    "z+     = z + T (c_angle xc[0..n-1] - r)               held (z+ = z) while |t_un| > tau_max",
    "gyro_prev+ = gyro, started+ = 1",
)


def _friction(ctl) -> dict[str, Any]:
    """The friction feed-forward (the cascade's law, the LQG's band, without the viscous part)."""
    from .tables import _friction as cascade_friction

    band = ctl.spec.friction_ff_band_deg_s if ctl.spec.friction_ff_band_deg_s is not None \
        else ctl.cspec.friction_ff_band_deg_s
    doc = cascade_friction(SimpleNamespace(spec=dataclasses.replace(ctl.cspec, friction_ff_band_deg_s=band),
                                           design=ctl.design))
    doc["law"] += "; the LQG adds tau_fr - scale b r' (its model holds the viscous friction b)"
    return doc


def controller_document(ctl, table: dict[str, Any], spaces: dict[str, Any], margins: dict[str, list],
                        extra: dict[str, Any], *, meta: dict[str, Any], states: list[list[tuple]]) -> dict[str, Any]:
    """``controller.json``: the LQG, machine-readable (everything ``EXPORT.md`` says).

    Parameters
    ----------
    ctl
        The :class:`~seadrive.controllers.lqg.runtime.LqgController`.
    table
        :func:`seadrive.controllers.export.lqg.schedule_table`.
    spaces
        :func:`seadrive.controllers.export.mat.controller_state_spaces` of the LQG.
    margins
        :func:`seadrive.controllers.export.lqg.reported_margins`.
    extra
        Further top-level entries (verification, replay, versions).
    meta
        :func:`seadrive.controllers.export.lqg.c_meta`.
    states
        Per axis :func:`seadrive.controllers.export.lqg.estimator_states`.
    """
    cs = ctl.cspec
    models = {}
    for k, lst in enumerate(ctl.lqg.axes()):
        a = lst[0]
        models[a.axis] = {
            "n_plant_states": a.n, "delay_samples": a.delay_samples, "n_estimator_states": int(a.aa.shape[0]),
            "estimator_states": [{"label": lab, "meaning": doc} for lab, _d, doc in states[k]],
            "c_angle": a.c_angle.tolist(), "designs": len(lst),
            "schedule": "interpolated in the measured elevation" if len(lst) > 1 else "one design (constant)",
        }
    doc: dict[str, Any] = {
        "format": "seadrive-controller-export/1",
        "design": ctl.design.name,
        "controller": ctl.name,
        "schedule": ctl.lqg.schedule,
        "sample_time_s": ctl.dt,
        "delay_samples": list(meta["delay_samples"]),
        "torque_max_nm": list(ctl.torque_max),
        "discretisation": "the plant model zero-order-hold at the drive rate (current loop included), the "
                          "encoder delay as a delay line of m samples in the estimator's model, the integrator "
                          "forward Euler z+ = z + T e; Kalman and LQ gains from the discrete Riccati equations",
        "inputs": [{"name": n, "c_field": cf, "unit": u, "description": d} for n, cf, u, d in FIELDS],
        "outputs": [{"name": "torque_az_nm", "unit": "N m"}, {"name": "torque_el_nm", "unit": "N m"}],
        "state": list(meta["state_names"]),
        "equations": list(EQUATIONS),
        "models": models,
        "weights": dataclasses.asdict(ctl.spec),
        "schedule_table": {"variable": "measured elevation (encoder), rad; every number linearly interpolated "
                                       "(the azimuth's, when scheduled), held at the end values outside the grid",
                           **table},
        "options": {"feedforward_gyro": cs.feedforward_gyro, "gyro_filter_hz": cs.gyro_filter_hz,
                    "anti_windup": ctl.spec.anti_windup},
        "friction_feedforward": _friction(ctl),
        "axis_directions": {
            "tilt_rotation": np.asarray(ctl._rtilt, float).tolist(),
            "azimuth_offset_rad": float(ctl._az_offset),
            "u_az": "R_tilt (0, 0, 1)", "u_el": "R_tilt (-sin(az + offset), cos(az + offset), 0)",
        },
        "margins_at_plant_input": margins,
        "state_spaces": {axis: {"el_deg": np.degrees(s["el"]).tolist(), "orders": s["orders"],
                                "markov_error": s["markov_error"], "frequency_error": s["frequency_error"]}
                         for axis, s in spaces.items()},
    }
    doc.update(extra)
    return doc


def _margin_lines(margins: dict[str, list]) -> list[str]:
    lines = ["| axis | EL (deg) | GM (dB) | PM (deg) | Ms | Mt | disk margin |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for axis, rows in margins.items():
        for r in rows:
            lines.append(f"| {axis} | {r['el_deg']:g} | {float(r['gm_db']):.2f} | {float(r['pm_deg']):.2f} | "
                         f"{r['ms']:.3f} | {r['mt']:.3f} | {r['disk_margin']:.3f} |")
    return lines


def _linear_sections(m_az: int, spaces: dict[str, Any], margins: dict[str, list]) -> list[str]:
    """``EXPORT.md``: the discretisation, the state spaces and the margins."""
    lines = [
        "## Discretisation and synthesis",
        "",
        "The plant model (rigid or two-mass, the current loop's torque state, J_az of the elevation) is the "
        f"zero-order-hold discretisation at T; the measurement delay ({m_az} sample(s)) is a delay line in the "
        "estimator's model; the integrator is `z+ = z + T e`. The Kalman gain (current form) comes from the "
        "filtering DARE with the process noise `torque_noise_nm` on the torque and `disturbance_rate_nm_s T` on "
        "`d` per sample and the encoder's noise; the LQ gain from the regulator DARE with Bryson weights "
        "(`controller.json` weights). Nothing continuous is sampled at run time.",
        "",
        "## The linear state spaces (`controller.mat`) and the margins at the plant input",
        "",
        "`controller.<axis>.feedback`: `tau = G(z) th`, the encoder angle (rad) to the torque (N m), the update "
        "differentiated at rest at each grid elevation (the estimate on the tracking state of the angle; "
        "`el_deg`); the loop broken at the plant input is `L = -G P` with `plant.<axis>` (torque command -> "
        "measured angle). `full`: inputs angle, reference angle, rate, acceleration, gyro p, q, r (the "
        "elevation axis' gyro projection at azimuth 0). Friction feed-forward and torque limit are not in them. "
        "Each is an exact minimal realisation of the Jacobian (Markov parameters to 1e-12, frequency response "
        "above 0.01 Hz to 1e-7).",
    ]
    for axis, s in spaces.items():
        lines.append(f"- {axis}: feedback orders {sorted(set(s['orders']['feedback']))}, full orders "
                     f"{sorted(set(s['orders']['full']))} (from {s['orders']['jacobian']} states).")
    lines += ["", "The margins the synthesis reports (`controller.json` margins_at_plant_input; "
              "`controller.mat` margins_at_plant_input):", "", *_margin_lines(margins)]
    return lines


def export_markdown(ctl, table: dict[str, Any], spaces: dict[str, Any], margins: dict[str, list],
                    extra: dict[str, Any], *, meta: dict[str, Any]) -> str:
    """``EXPORT.md`` of the LQG: block diagram, difference equations, call sequence,
    discretisation, what the caller must provide, the margins and what was verified.

    Parameters
    ----------
    ctl, table, spaces, margins, extra, meta
        As for :func:`controller_document`.
    """
    sp, cs = ctl.spec, ctl.cspec
    dt = ctl.dt
    m_az, m_el = meta["delay_samples"]
    n_az, n_el = (lst[0].n for lst in ctl.lqg.axes())
    ver = extra.get("verification", {})
    lines = [
        f"# Exported controller: {ctl.name} of design `{ctl.design.name}`",
        "",
        f"The LQG drive controller of both axes, one call per drive sample, T = {dt:.9g} s ({1 / dt:.9g} Hz). "
        f"Per axis a steady-state Kalman estimator (the plant model, the encoder's delay line of m = {m_az} "
        f"(azimuth) / {m_el} (elevation) samples, a lumped disturbance torque), LQ state feedback with integral "
        f"action and anti-windup, the reference's tracking state and torque, the gyro and friction "
        f"feed-forward outside the estimator, the torque limits {ctl.torque_max[0]:g} / {ctl.torque_max[1]:g} N m. "
        f"Schedule: `{ctl.lqg.schedule}`, the azimuth's numbers on the measured elevation over "
        f"{len(table['el_deg'])} grid point(s) ({table['el_deg'][0]:g} to {table['el_deg'][-1]:g} deg); the "
        "elevation axis has one design.",
        "",
        *interface_sections(m_az, mat_what="per axis and grid elevation the minimal linear controller (`feedback`: "
                            "angle -> torque; `full`: every linear input), the plant family, the schedule, the "
                            "margins at the plant input",
                            tables_what="every number of the update per schedule elevation, units in the column "
                            "names; everything here, machine-readable",
                            delay_note="the estimator's delay line accounts for it: do not compensate it again"),
        "## Block diagram (one axis)",
        "",
        "```",
        "  th (encoder, m samples old) --(-)-->[ L ]--(+)--> xc ------------------------------+",
        "                                ^ Cy xp          ^ xp                                  |",
        "                                +------[ z^-1 ]<-+-- Aa xc + Ba (tau - tau_dm) <------+--+",
        "  r, r', r'', d_hat = xc[last] -->[ Tm ]--> x_ref, u_ff                               |  |",
        "  u = u_ff - Kx (xc[plant] - x_ref) - Kz z,   z+ = z + T (angle(xc) - r)  <----------+  |",
        "  tau_dm = Jn u . w_dot(gyro) + friction model(r, r') - s b r'                          |",
        "  tau = limit(u + tau_dm) ----------------------------------------------------> motor --+",
        "```",
        "",
        "## Difference equations (sample k, per axis; every number in `schedule.csv`, interpolated in the "
        "measured elevation, held at the ends)",
        "",
        f"`xp` is the a-priori estimate of `xa = [x; s_1..s_m; d]` (n = {n_az} / {n_el} plant states: "
        "`controller.json` models; the delay line `s_1 <- angle(x)`, `s_i <- s_(i-1)`, the encoder reads "
        "`s_m`; `d` a random-walk torque), `z` the integral of the angle error.",
        "",
        "```",
        *EQUATIONS,
        "```",
        "",
        f"Gyro filter f_g = {cs.gyro_filter_hz:g} Hz ({'on' if cs.feedforward_gyro else 'off'}); axis directions "
        "`u_az = R_tilt (0,0,1)`, `u_el = R_tilt (-sin(az + offset), cos(az + offset), 0)` with the measured "
        "azimuth (`controller.json` axis_directions). Friction model (`controller.json` friction_feedforward): "
        + ("`tau_fr = s ((Fc f + (Fs - Fc) f exp(-(r'/vs)^2)) tanh(r'/band) + b r')`, `f` the angle factor "
           "table at the reference angle; the LQG adds `tau_fr - s b r'` (its model holds the viscous friction)."
           if cs.friction_feedforward else "off.") + f" Anti-windup: {'on' if sp.anti_windup else 'off'}.",
        "",
        *_linear_sections(m_az, spaces, margins),
    ]
    return "\n".join(lines + md_verification(ver, extra))
