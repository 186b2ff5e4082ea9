"""A candidate controller on the plant family: its predicted drive error at every plant, elevation
and target of the set, and every margin at every plant.

The controller of one axis at one elevation is given by two responses on any points
``z = exp(j w T)``: ``K`` (the feedback, ``u = -K y`` from the encoder angle) and ``R`` (the
torque per unit sinusoidal reference ``r``, with ``r' = j w r`` and ``r'' = -w^2 r``: the
feed-forward and the reference's way through the feedback). With a plant's ``G`` (torque ->
true angle), ``Pm = z^-m G`` (-> measured angle) and ``Gd`` (load torque -> angle):

* tracking error per unit reference ``E = 1 - G R / (1 + K Pm)``;
* angle per load torque ``Gd / (1 + K Pm)`` (the wind);
* angle per encoder noise ``-T = -K Pm / (1 + K Pm)`` (the quantisation, white, ``q^2/12``).

The mean squares add: ``sum |E|^2 w_ref`` over the reference's lines (the exact Fourier
series of :func:`seadrive.analysis.budget.predicted_tracking`), ``sum |Gd/(1+L)|^2 S_wind df``
(:func:`seadrive.analysis.budget.wind_error_rms`) and ``q^2/12 (1/pi) int_0^pi |T|^2 dWT``. The
azimuth error is taken on the sky (times ``cos el``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...controllers.margins import disk_margin, grid_margins
from ...units import ARCSEC
from .plants import AxisPlants

__all__ = [
    "Paths",
    "AxisEvaluation",
    "evaluate_axis",
    "cascade_paths",
    "lqg_paths",
]

#: ``paths(i, z, w) -> (K, R)``: the controller at the set's elevation index ``i``
Paths = Callable[[int, NDArray[np.complex128], NDArray[np.float64]], tuple[NDArray[np.complex128], NDArray[np.complex128]]]


def cascade_paths(gains: list[Any], design) -> Paths:
    """The cascade's ``(K, R)`` (see :func:`seadrive.controllers.cascade.synthesis.closed_loop_response`:
    delay compensation of the reference, rate and acceleration feed-forward), ``gains[i]`` the
    :class:`~seadrive.controllers.cascade.loops.AxisGains` at elevation index ``i``."""
    from ...controllers.cascade.loops import _k_fr
    from ...controllers.cascade.synthesis import cascade_spec

    spec = cascade_spec(design)

    def paths(i: int, z: NDArray[np.complex128], w: NDArray[np.float64]):
        g = gains[i]
        b = _k_fr(g, z)
        jw = 1j * w
        tm = g.delay_samples * g.dt
        r_m = 1 - (tm * jw - 0.5 * (tm * jw) ** 2) if spec.delay_compensation else np.ones_like(jw)
        tau_v = tm + g.dt / 2 + 1 / g.wf
        w_ff = (jw + tau_v * w**2) if spec.feedforward_rate else 0.0 * jw
        tau_ff = (-g.inertia * w**2) if spec.feedforward_accel else 0.0 * jw
        return b["K"], b["F"] * (b["Cv"] * b["Cp"] * r_m + b["Cv"] * w_ff + tau_ff)

    return paths


def lqg_paths(axes: list[Any]) -> Paths:
    """The LQG's ``(K, R)`` (:func:`seadrive.controllers.lqg.synthesis.controller_paths`),
    ``axes[i]`` the :class:`~seadrive.controllers.lqg.synthesis.AxisLqg` at elevation index ``i``."""
    from ...controllers.lqg.synthesis import controller_paths

    return lambda i, z, w: controller_paths(axes[i], z, w)


@dataclass
class AxisEvaluation:
    """One axis' controller on its plant family.

    Attributes
    ----------
    rms_arcsec
        Predicted error RMS ``(n_ref_el, n_az, n_cases)`` (azimuth: on the sky), arcsec; NaN
        at a plant judged on its margins only (:attr:`~seadrive.analysis.tuning.plants.PlantCase.margins_only`).
    track_arcsec, wind_arcsec, noise_arcsec
        Its parts (RMS of each), the same shape.
    margins
        ``(n_el, n_cases, 6)``: GM dB, PM deg, Ms, Mt, disk margin, crossover Hz.
    """

    rms_arcsec: NDArray[np.float64]
    track_arcsec: NDArray[np.float64]
    wind_arcsec: NDArray[np.float64]
    noise_arcsec: NDArray[np.float64]
    margins: NDArray[np.float64]

    @property
    def worst_arcsec(self) -> float:
        """The worst predicted RMS over the set, elevations and targets."""
        return float(np.nanmax(self.rms_arcsec))

    def violation(self, gm_db: float, pm_deg: float, ms: float, mt: float, disk: float) -> float:
        """Sum over the plants of the normalised shortfalls of the margins (0: all met)."""
        m = self.margins
        v = (np.maximum(0.0, gm_db - m[..., 0]) / gm_db + np.maximum(0.0, pm_deg - m[..., 1]) / pm_deg
             + np.maximum(0.0, m[..., 2] - ms) / ms + np.maximum(0.0, m[..., 3] - mt) / mt
             + (np.maximum(0.0, disk - m[..., 4]) / disk if disk > 0 else 0.0))
        return float(np.sum(np.where(np.isfinite(v), v, 10.0)))

    def worst_margins(self) -> dict[str, float]:
        """The worst of each figure over the set."""
        m = self.margins
        return {"gm_db": float(m[..., 0].min()), "pm_deg": float(m[..., 1].min()), "ms": float(m[..., 2].max()),
                "mt": float(m[..., 3].max()), "disk_margin": float(m[..., 4].min())}


def evaluate_axis(ap: AxisPlants, paths: Paths, *, margins: bool = True) -> AxisEvaluation:
    """Predicted errors and margins of the controller ``paths`` on every plant of ``ap``."""
    dt = ap.dt
    n_c = len(ap.cases)
    n_el = len(ap.els)
    on_sky = [math.cos(math.radians(pts[0][1])) if ap.axis == "azimuth" else 1.0 for pts in ap.points_deg]
    n_ref_el = len(ap.ref_w)
    n_az = len(ap.ref_w[0]) if n_ref_el else 0
    track = np.zeros((n_ref_el, n_az, n_c))
    wind = np.zeros((n_ref_el, n_az, n_c))
    noise = np.zeros((n_ref_el, n_az, n_c))
    mar = np.zeros((n_el, n_c, 6))
    zm = np.exp(1j * ap.w_m * dt)
    zw = np.exp(1j * ap.w_wind * dt)
    om = ap.w_m * dt
    dom = np.diff(om)
    per_el_wind, per_el_noise = [], []
    for i in range(n_el):
        km, _ = paths(i, zm, ap.w_m)
        lm = km[None, :] * ap.pm_m[i]
        t = lm / (1 + lm)
        t2 = np.abs(t) ** 2
        per_el_noise.append(ap.noise_var * np.sum(0.5 * (t2[:, 1:] + t2[:, :-1]) * dom, axis=1) / math.pi)
        kw, _ = paths(i, zw, ap.w_wind)
        thd = ap.gd_wind[i] / (1 + kw[None, :] * ap.pm_wind[i])
        per_el_wind.append(np.abs(thd) ** 2 @ ap.wind_weight)
        if margins:
            for j in range(n_c):
                gm, pm, wc, ms = grid_margins(lm[j], ap.w_m)
                mar[i, j] = (gm, pm, ms, float(np.abs(t[j]).max()), disk_margin(lm[j]), wc / (2 * math.pi))
    for k in range(n_ref_el):
        i = k if ap.axis == "azimuth" else 0
        for a, (w_r, wgt) in enumerate(ap.ref_w[k]):
            zr = np.exp(1j * w_r * dt)
            kr, rr = paths(i, zr, w_r)
            e = 1 - ap.g_ref[k][a] * rr[None, :] / (1 + kr[None, :] * ap.pm_ref[k][a])
            track[k, a] = np.abs(e) ** 2 @ wgt
            wind[k, a] = per_el_wind[i]
            noise[k, a] = per_el_noise[i]
    sky = np.array(on_sky)[:, None, None] / ARCSEC
    tr, wi, no = np.sqrt(track) * sky, np.sqrt(wind) * sky, np.sqrt(noise) * sky
    only = [j for j, c in enumerate(ap.cases) if c.margins_only]
    for a in (tr, wi, no):
        a[..., only] = np.nan
    return AxisEvaluation(np.sqrt(tr**2 + wi**2 + no**2), tr, wi, no, mar)
