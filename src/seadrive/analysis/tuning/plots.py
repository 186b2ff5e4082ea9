"""The tuning's figures: the cost over the evaluations, the margins over the set, the predicted
error spectra before and after."""

from __future__ import annotations

from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from ...units import AXES

__all__ = [
    "plot_cost",
    "plot_margins",
    "plot_spectra",
]


def plot_cost(res: Any) -> Figure:
    """Predicted worst-case error (arcsec) of every evaluation, per search and start; the
    evaluations meeting every margin on every plant filled, the others hollow."""
    n = len(res.search)
    fig, axes = plt.subplots(1, n, figsize=(6.0 * n, 4.0), squeeze=False)
    for ax, (name, r) in zip(axes[0], res.search.items(), strict=True):
        starts = sorted({t.start for t in r.trials})
        for k in starts:
            tr = [(i, t) for i, t in enumerate(r.trials) if t.start == k]
            idx = np.array([i for i, _ in tr])
            cost = np.array([t.cost if np.isfinite(t.cost) else np.nan for _, t in tr])
            ok = np.array([t.shortfall == 0 and t.stable for _, t in tr])
            line = ax.semilogy(idx[ok], cost[ok], ".", ms=3, label=f"start {k + 1}")[0]
            ax.semilogy(idx[~ok], cost[~ok], ".", ms=3, mfc="none", color=line.get_color(), alpha=0.3)
        if r.best is not None:
            ax.axhline(r.best.cost, color="k", lw=0.8, ls="--", label=f"best {r.best.cost:.3g}")
        ax.set_xlabel("evaluation")
        ax.set_ylabel("predicted worst-case error RMS (arcsec)")
        ax.set_title(f"{res.controller} search: {name}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_margins(res: Any) -> Figure:
    """GM, PM, Ms and the disk margin at every plant of the set and every check elevation,
    before and after, with the limits."""
    names = [("GM (dB)", 0, "gm_db", "min"), ("PM (deg)", 1, "pm_deg", "min"), ("Ms", 2, "ms", "max"),
             ("disk margin", 4, "disk_margin", "min")]
    fig, axes = plt.subplots(len(AXES), len(names), figsize=(14.0, 6.0), squeeze=False)
    for r, axis in enumerate(AXES):
        for c, (label, i, key, _) in enumerate(names):
            ax = axes[r][c]
            for which, style in (("before", dict(color="0.6", marker="x", ls="none")),
                                 ("after", dict(color="C0", marker=".", ls="none"))):
                m = res.margins[which][axis]  # (n_el, n_cases, 7)
                v = np.where(np.isfinite(m[..., i]), m[..., i], np.nan)
                x = np.arange(v.size)
                ax.plot(x, v.reshape(-1), ms=3, label=which, **style)
            ax.axhline(res.limits[key], color="r", lw=0.8, ls="--", label="limit")
            ax.set_title(f"{axis}: {label}", fontsize=9)
            ax.set_xlabel("plant x elevation", fontsize=8)
            ax.grid(True, alpha=0.3)
            if r == 0 and c == 0:
                ax.legend(fontsize=7)
    fig.suptitle(f"{res.controller}: margins at the plant input over the set ({len(res.cases)} plants x "
                 f"{len(res.check_el_deg)} elevations)", fontsize=10)
    fig.tight_layout()
    return fig


def plot_spectra(res: Any) -> Figure:
    """Predicted error spectra at the worst point (nominal plant), before and after: the wind
    error's density and the reference tracking error's lines."""
    fig, axes = plt.subplots(1, len(AXES), figsize=(12.0, 4.2), squeeze=False)
    for ax, axis in zip(axes[0], AXES, strict=True):
        for which, color in (("before", "0.5"), ("after", "C0")):
            sp = res.spectra[which][axis]
            f = np.asarray(sp["wind_f_hz"])
            d = np.sqrt(np.maximum(np.asarray(sp["wind_density_arcsec2_hz"]), 0.0))
            ax.loglog(f, d, color=color, label=f"{which}: wind (arcsec/sqrt(Hz))")
            fr = np.asarray(sp["ref_f_hz"])
            rr = np.sqrt(np.maximum(np.asarray(sp["ref_ms_arcsec2"]), 1e-30))
            ax.loglog(fr, rr, "o", color=color, ms=3, mfc="none", label=f"{which}: tracking lines (arcsec RMS)")
        ax.set_xlabel("frequency (Hz)")
        ax.set_title(f"{axis} (EL {res.spectra['after']['el_deg']:g} deg, LOS az {res.spectra['after']['los_az_deg']:g} deg)",
                     fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{res.controller}: predicted error spectra before / after tuning (nominal plant)", fontsize=10)
    fig.tight_layout()
    return fig
