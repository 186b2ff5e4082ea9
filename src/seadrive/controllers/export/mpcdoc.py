"""The MPC export's descriptions: ``controller.json``, ``controller.mat`` (the QP data per
elevation bucket), ``schedule.csv`` and ``EXPORT.md``."""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np

from .cgen import FIELDS

__all__ = ["mpc_document", "mpc_mat", "mpc_schedule_csv", "mpc_markdown", "prediction_matrices"]


def _settings(ctl, sh) -> dict[str, Any]:
    w0, l0 = ctl.weights, ctl.limits
    return {
        "horizon": sh.N, "mpc_period_s": ctl.dt_mpc, "decimation": sh.decim, "el_step_rad": ctl.el_step,
        "weights": [{"angle_rad": w.angle, "speed_rad_s": w.speed, "torque_nm": w.torque} for w in w0],
        "limits": [{"torque_nm": lim.torque, "speed_rad_s": lim.speed, "torque_rate_nm_s": lim.torque_rate,
                    "error_soft_rad": lim.error_soft} for lim in l0],
        "osqp": dict(ctl.qp.settings), "observer_sigma_d_nm": list(ctl.sigma_d), "observer_sigma_y_rad": list(ctl.sigma_y),
        "encoder_delay_s": ctl.delay, "friction_feedforward": ctl.disturbance_model is not None,
        "fallback": "cascade" if ctl.fallback is not None else "saturated LQ law",
    }


def mpc_document(ctl, design, sh, tables, extra: dict[str, Any]) -> dict[str, Any]:
    """``controller.json`` of an MPC export."""
    doc: dict[str, Any] = {
        "format": "seadrive-controller-export/1",
        "design": design.name,
        "controller": "mpc",
        "schedule": "azimuth QP data per elevation bucket",
        "sample_time_s": ctl.dt,
        "torque_max_nm": sh.tlim,
        "discretisation": "plant models ZOH at the MPC period (current loop included), the QP solved every "
                          f"{sh.decim} drive samples, torque held in between",
        "inputs": [{"name": n, "c_field": cf, "unit": u, "description": d} for n, cf, u, d in FIELDS],
        "outputs": [{"name": "torque_az_nm", "unit": "N m"}, {"name": "torque_el_nm", "unit": "N m"}],
        "mpc": _settings(ctl, sh),
        "buckets": {"el_rad": (tables.keys * ctl.el_step).tolist(), "key_lo": sh.key_lo, "key_hi": sh.key_hi},
    }
    doc.update(extra)
    return doc


def mpc_mat(ctl, design, sh, tables) -> dict[str, Any]:
    """``controller.mat``: the QP data per azimuth elevation bucket (condensed ``P``, ``A``, the
    affine map ``G`` to ``[q; b; u_ff]``, the observer's matrix, the models), the elevation's."""
    keys = tables.keys
    az = [ctl._axis(0, int(k)) for k in keys]
    el = ctl._axis(1, 0)
    pred = tables.prediction
    s = _settings(ctl, sh)
    doc = {
        "design": design.name, "controller": "mpc", "Ts": ctl.dt, "Ts_mpc": ctl.dt_mpc, "N": sh.N,
        "el_rad": keys * ctl.el_step,
        "weights_angle_rad": np.array([w["angle_rad"] for w in s["weights"]]),
        "weights_speed_rad_s": np.array([w["speed_rad_s"] for w in s["weights"]]),
        "weights_torque_nm": np.array([w["torque_nm"] for w in s["weights"]]),
        "torque_max_nm": np.array(sh.tlim), "speed_max_rad_s": np.array([lim.speed for lim in ctl.limits]),
        "osqp_eps_abs": sh.eps_abs, "osqp_max_iter": float(ctl.qp.settings["max_iter"]),
        "qp_az": {
            "P": np.stack([p["P"] for p in pred], axis=-1), "A": np.stack([p["A"] for p in pred], axis=-1),
            "G": np.stack([p["G"] for p in pred], axis=-1),
            "G_columns": "window rows [angle, rate, accel] k = 0..N, x0/s_x, d k = 0..N, u_prev, 0, 1",
            "G_rows": "q (N), finite bound side b (speed and torque rows), u_ff (N)",
            "model_A": np.stack([a.m.A for a in az], axis=-1), "model_B": np.stack([a.m.B for a in az], axis=-1),
            "s_x": np.stack([a.sx for a in az], axis=-1), "lq_gain": np.stack([a.k for a in az], axis=-1),
            "terminal_weight": np.stack([a.p_term for a in az], axis=-1),
            **_predictions([a.m for a in az], sh.N),
        },
        "qp_el": {
            "P": ctl.qp.condensed(1, el).P, "A": ctl.qp.condensed(1, el).A, "model_A": el.m.A, "model_B": el.m.B,
            "s_x": el.sx, "lq_gain": el.k, "terminal_weight": el.p_term, **_predictions([el.m], sh.N, stack=False),
        },
        "bounds_lo_offset": tables.lo, "bounds_hi_offset": tables.hi,
        "observer_M": np.stack([_dense(tables.obs, i, sh.nz) for i in range(len(keys))], axis=-1),
        "observer_M_columns": "[z (x_az, x_el, d_az, d_el); u_prev (2); friction model (2); encoder angles (2)]",
        "prediction": "x_1..x_N = Phi x_0 + Gamma u_0..u_{N-1} + Gamma_d d_0..d_{N-1} (SI, k-major), per bucket "
                      "in qp_az (last index) and in qp_el",
    }
    return doc


def prediction_matrices(m, N: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Phi, Gamma, Gamma_d`` of ``x_1..x_N = Phi x_0 + Gamma u + Gamma_d d`` (SI, stacked
    k-major) for the discrete model ``m`` (``A``, ``B``, ``Bd``) over ``N`` samples."""
    n = m.A.shape[0]
    phi = np.zeros((N * n, n))
    gam = np.zeros((N * n, N))
    gad = np.zeros((N * n, N))
    ak = np.eye(n)
    powers = [np.eye(n)]
    for _ in range(N):
        ak = m.A @ ak
        powers.append(ak)
    for k in range(N):
        phi[k * n:(k + 1) * n] = powers[k + 1]
        for j in range(k + 1):
            gam[k * n:(k + 1) * n, j] = powers[k - j] @ m.B
            gad[k * n:(k + 1) * n, j] = powers[k - j] @ m.Bd
    return phi, gam, gad


def _predictions(models: list, N: int, stack: bool = True) -> dict[str, np.ndarray]:
    mats = [prediction_matrices(m, N) for m in models]
    names = ("Phi", "Gamma", "Gamma_d")
    if not stack:
        return dict(zip(names, mats[0], strict=True))
    return {nm: np.stack([mt[i] for mt in mats], axis=-1) for i, nm in enumerate(names)}


def _dense(csr, i: int, nrow: int) -> np.ndarray:
    ptr, col, val = csr
    out = np.zeros((nrow, int(col.max()) + 1 if col.size else 0))
    for r in range(nrow):
        out[r, col[ptr[r] : ptr[r + 1]]] = val[i, ptr[r] : ptr[r + 1]]
    return out


def mpc_schedule_csv(ctl, tables) -> str:
    """``schedule.csv``: one row per azimuth elevation bucket: its elevation, the azimuth model's
    inertia seen by the model (from its ``B``), the LQ gain and the observer's gain."""
    buf = io.StringIO()
    n = tables.lq.shape[1]
    head = ["el_deg", "az_model_B_first_nonzero", *(f"az_lq_gain_{j}_nm_per_scaled_state" for j in range(n)),
            *(f"az_observer_gain_{j}_per_rad" for j in range(n + 1))]
    buf.write(",".join(head) + "\n")
    for b, k in enumerate(tables.keys):
        ad = ctl._axis(0, int(k))
        bnz = ad.m.B[np.nonzero(ad.m.B)[0][0]] if np.any(ad.m.B) else 0.0
        row = [math.degrees(k * ctl.el_step), bnz, *tables.lq[b], *ad.lg]
        buf.write(",".join(f"{float(v)!r}" for v in row) + "\n")
    return buf.getvalue()


def mpc_markdown(ctl, design, sh, doc: dict[str, Any]) -> str:
    """``EXPORT.md`` of an MPC export."""
    ver = doc.get("verification", {})
    fb = "the design's cascade (CasADi's C of its update, reset when it takes over)" if ctl.fallback is not None \
        else "the saturated LQ law about the reference"
    return f"""# Export of {design.name}: linear MPC (OSQP), both axes

Files: `controller.h` / `controller.c` (the sample logic), `mpc_tables.c/.h` (the numbers per
elevation bucket), `qp_workspace.c/.h` (OSQP's generated workspace as a struct member),
`osqp/` (OSQP {doc.get('osqp_version')}'s embedded sources, unmodified, Apache-2.0, `osqp/LICENSE`),
`Makefile`, `replay.c` + `replay.csv`, `controller.mat`, `schedule.csv`, `controller.json`.

## Call sequence
```c
static seadrive_ctl_t ctl;   /* large; never copy it (OSQP's workspace points into itself) */
seadrive_ctl_init(&ctl);
/* every {sh.dt:g} s: */ seadrive_ctl_step(&ctl, &in, &out);
```
Build: `make` (seadrive's files with `-std=c99 -pedantic -Wall -Wextra -Werror -O2 -Wconversion
-Wshadow`, OSQP's with `-std=c99 -O2`), include folders `{' '.join('-I' + d for d in doc['c_include_dirs'])}`.
OSQP's sources keep two read-only message tables (`OSQP_STATUS_MESSAGE`, `OSQP_ERROR_MESSAGE`)
at file scope; everything that changes lives in `seadrive_ctl_t`.

## One step (every drive sample; the QP every {sh.decim}th: {1 / ctl.dt_mpc:g} Hz, N = {sh.N})
1. Between MPC samples the torque is held (the fallback, while it runs, is stepped).
2. Elevation bucket `b = round(el / {ctl.el_step:.9g})` (measured elevation, clamped to
   {sh.key_lo}..{sh.key_hi}); a new bucket writes the azimuth's condensed `P` and `A` values into
   OSQP (`osqp_update_data_mat`, refactorisation) and selects the observer's matrix.
3. Window: `w_k = [a + t_k r + t_k^2 c / 2, r + t_k c, c]` per axis, `t_k = k {ctl.dt_mpc:g} s`,
   `k = 0..N` (constant-acceleration extrapolation of the reference).
4. Observer (steady-state Kalman, random-walk disturbance, encoder delay {ctl.delay:g} s
   compensated): `z+ = M [z; u_prev; f_prev; y]`; the first sample starts on the reference
   state at the measured angles.
5. Disturbance along the horizon: the estimate plus the friction model at the window
   (`-(Fc + (Fs - Fc) exp(-(v/vs)^2)) tanh(v / band) - b v`, angle factor on a 0.01 deg grid).
6. `[q; b; u_ff] = G [now; x0 / s_x; d_0..d_N; u_prev; 1]` per axis, `l = b + lo`, `u = b + hi`;
   OSQP warm-started with the last good solution shifted by one sample; solved
   (eps_abs {sh.eps_abs:g}, eps_rel 0, max_iter {ctl.qp.settings['max_iter']}, adaptive rho every 10).
7. Solved, or stopped early with primal residual <= 10 eps_abs: the plan's first move,
   `u = u_ff,0 + su z_0`; else the previous plan shifted while it lasts ({sh.N} samples), then
   {fb}. Torques limited to +-{sh.tlim[0]:g} / +-{sh.tlim[1]:g} N m.

The QP data is read off the simulator's own objects (`CondensedQP`): `controller.mat` holds
it per bucket (`qp_az.P`, `qp_az.A`, `qp_az.G`, models, LQ gains, terminal weights, observer
matrices), with the weights, horizon and limits.

## Verified at export
- build: {ver.get('c_build', 'not built')}
- replay over the recorded run: {ver.get('c_replay', 'not run')} (tolerance {doc['replay']['tolerance_nm']:g} N m:
  OSQP's eps_abs on the scaled QP times the torque scale; see `replay.csv`'s header)

Run open loop on recorded inputs the MPC (observer and feedback) has a growing mode (about
tenfold per second): a last-bit difference leaves the record within seconds. `replay.csv`
therefore also holds the controller's state after every sample (observer `z`, the last
friction torque), and `./replay` sets the C's state to it before every MPC sample
(`seadrive_ctl_anchor`, for back-to-back tests only; `./replay replay.csv --free` runs free).
In a drive the loop is closed through the plant: `seadrive_ctl_anchor` is not called.
"""
