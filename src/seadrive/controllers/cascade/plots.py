"""Figures of a cascade design: Bode, Nyquist, sensitivity, steps, margins over elevation.

Called by the :class:`seadrive.controllers.cascade.synthesis.CascadeDesign` methods
(``plot_bode``, ...); the data come from the design object itself (``loop_responses``,
``closed_loops``, ``spec``), so this module imports nothing of the synthesis."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ...units import ARCSEC
from .loops import frequency_grid, step_output


# --------------------------------------------------------------------------------------
# figures (cd: a CascadeDesign)
# --------------------------------------------------------------------------------------
def plot_bode(cd: Any):
    """Bode of the open loops over the elevation grid, margins of the first one marked."""
    import matplotlib.pyplot as plt

    from ...io import plots  # noqa: F401  (Agg backend)

    fig, axs = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for j, ad in enumerate(cd.axes()):
        dt = ad.gains[0].dt
        w = frequency_grid(dt)
        f = w / (2 * np.pi)
        fam = cd.loop_responses(ad.axis, w)
        cmap = plt.get_cmap("viridis")
        for i, (eld, lz) in enumerate(fam):
            col = cmap(i / max(1, len(fam) - 1))
            lab = f"EL {eld:g}°" if i in (0, len(fam) - 1) or len(fam) == 1 else None
            axs[0, j].semilogx(f, 20 * np.log10(np.abs(lz)), color=col, lw=0.8, label=lab)
            ph = np.degrees(np.unwrap(np.angle(lz)))
            ic = int(np.argmin(np.abs(np.abs(lz) - 1.0) + (f < 0.5) * 1e9))
            ph -= 360.0 * np.round((ph[ic] + 135.0) / 360.0)  # phase at the crossover in (-315, 45]
            axs[1, j].semilogx(f, ph, color=col, lw=0.8)
        m = ad.metrics[0]
        axs[0, j].axhline(0, color="k", lw=0.5)
        axs[0, j].axvline(m.crossover_hz, color="r", ls="--", lw=0.8, label=f"crossover {m.crossover_hz:.2f} Hz")
        axs[1, j].axhline(-180, color="k", lw=0.5)
        axs[1, j].axvline(m.crossover_hz, color="r", ls="--", lw=0.8)
        axs[1, j].annotate(f"PM {m.pm_deg:.1f}°", (m.crossover_hz, -180 + m.pm_deg), color="r", fontsize=8)
        axs[0, j].set_title(
            f"{ad.axis}: L = K·P (broken at the plant input), {ad.schedule}\nGM {m.gm_db:.1f} dB, PM {m.pm_deg:.1f}° "
            f"at EL {np.degrees(ad.el[0]):g}°", fontsize=9)
        axs[0, j].set_ylim(-80, 120)
        axs[1, j].set_ylim(-720, 0)
        axs[0, j].set_ylabel("|L| (dB)")
        axs[1, j].set_ylabel("phase (deg)")
        axs[1, j].set_xlabel("frequency (Hz)")
        axs[0, j].legend(fontsize=7)
        for a in axs[:, j]:
            a.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    return fig


def plot_nyquist(cd: Any):
    """Nyquist plots near -1 with the Ms circle of the spec."""
    import matplotlib.pyplot as plt

    spec = cd.spec
    fig, axs = plt.subplots(1, 2, figsize=(11, 5))
    for j, ad in enumerate(cd.axes()):
        w = frequency_grid(ad.gains[0].dt)
        fam = cd.loop_responses(ad.axis, w)
        cmap = plt.get_cmap("viridis")
        for i, (eld, lz) in enumerate(fam):
            lab = f"EL {eld:g}°" if i in (0, len(fam) - 1) else None
            axs[j].plot(lz.real, lz.imag, color=cmap(i / max(1, len(fam) - 1)), lw=0.8, label=lab)
        th = np.linspace(0, 2 * np.pi, 200)
        r = 1 / spec.ms_max
        axs[j].plot(-1 + r * np.cos(th), r * np.sin(th), "r--", lw=0.8, label=f"|1+L| = 1/Ms, Ms = {spec.ms_max:g}")
        axs[j].plot([-1], [0], "r+", ms=10)
        axs[j].set_xlim(-3, 1.5)
        axs[j].set_ylim(-2.5, 2.5)
        axs[j].set_aspect("equal")
        axs[j].set_xlabel("Re L")
        axs[j].set_ylabel("Im L")
        axs[j].set_title(f"{ad.axis}: Nyquist of L near -1 ({ad.schedule})", fontsize=9)
        axs[j].legend(fontsize=7)
        axs[j].grid(True, lw=0.3)
    fig.tight_layout()
    return fig


def plot_sensitivity(cd: Any):
    """|S| and |T| over the elevation grid."""
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    for j, ad in enumerate(cd.axes()):
        w = frequency_grid(ad.gains[0].dt)
        f = w / (2 * np.pi)
        fam = cd.loop_responses(ad.axis, w)
        for i, (eld, lz) in enumerate(fam):
            lab = i in (0, len(fam) - 1)
            s = 1 / (1 + lz)
            axs[j].semilogx(f, 20 * np.log10(np.abs(s)), color="C0", lw=0.7, alpha=0.4 + 0.6 * (i == 0),
                            label=f"|S| EL {eld:g}°" if lab else None)
            axs[j].semilogx(f, 20 * np.log10(np.abs(lz * s)), color="C1", lw=0.7, alpha=0.4 + 0.6 * (i == 0),
                            label=f"|T| EL {eld:g}°" if lab else None)
        ms = max(m.ms for m in ad.metrics)
        axs[j].axhline(20 * np.log10(ms), color="C0", ls=":", lw=0.8, label=f"max Ms = {ms:.2f}")
        axs[j].set_ylim(-120, 15)
        axs[j].set_xlabel("frequency (Hz)")
        axs[j].set_ylabel("magnitude (dB)")
        axs[j].set_title(f"{ad.axis}: sensitivity S = 1/(1+L), T = L/(1+L)", fontsize=9)
        axs[j].legend(fontsize=7)
        axs[j].grid(True, which="both", lw=0.3)
    fig.tight_layout()
    return fig


def plot_steps(cd: Any):
    """Reference step (feedback only) and 50 N m disturbance step, elevation family overlaid."""
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(2, 2, figsize=(11, 7))
    for j, ad in enumerate(cd.axes()):
        dt = ad.gains[0].dt
        t = np.arange(int(round(3.0 / dt))) * dt
        idx = range(len(ad.el)) if ad.axis == "azimuth" else [0]
        for i in idx:
            ref, dist = cd.closed_loops(ad.axis, i)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                yr = step_output(ref, t.size)  # = control.step_response(ref, T=t).outputs
                yd = step_output(dist, t.size) * 50.0 / ARCSEC
            lab = f"EL {np.degrees(ad.el[i]):g}°" if i in (0, len(ad.el) - 1) else None
            col = plt.get_cmap("viridis")(i / max(1, len(ad.el) - 1))
            axs[0, j].plot(t, yr, color=col, lw=0.8, label=lab)
            axs[1, j].plot(t, yd, color=col, lw=0.8, label=lab)
        axs[0, j].set_title(f"{ad.axis}: unit position-reference step (feedback only)", fontsize=9)
        axs[0, j].set_ylabel("angle / step")
        axs[1, j].set_title(f"{ad.axis}: 50 N·m disturbance-torque step on the load", fontsize=9)
        axs[1, j].set_ylabel("angle error (arcsec)")
        for a in axs[:, j]:
            a.set_xlabel("time (s)")
            a.grid(True, lw=0.3)
            a.legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_margins(designs: list[Any]):
    """GM, PM and Ms against elevation for several designs (constant vs scheduled)."""
    import matplotlib.pyplot as plt

    spec = designs[0].spec
    fig, axs = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for cd in designs:
        for j, ad in enumerate(cd.axes()):
            eld = np.degrees(ad.el)
            axs[0, j].plot(eld, [m.gm_db for m in ad.metrics], "o-", ms=3, label=ad.schedule)
            axs[1, j].plot(eld, [m.pm_deg for m in ad.metrics], "o-", ms=3, label=ad.schedule)
            axs[2, j].plot(eld, [m.ms for m in ad.metrics], "o-", ms=3, label=ad.schedule)
            axs[0, j].set_title(f"{ad.axis} on the variable-J plant", fontsize=9)
    for j in range(2):
        axs[0, j].axhline(spec.gain_margin_db, color="r", ls="--", lw=0.8, label="spec")
        axs[1, j].axhline(spec.phase_margin_deg, color="r", ls="--", lw=0.8, label="spec")
        axs[2, j].axhline(spec.ms_max, color="r", ls="--", lw=0.8, label="spec")
        axs[0, j].set_ylabel("GM (dB)")
        axs[1, j].set_ylabel("PM (deg)")
        axs[2, j].set_ylabel("Ms")
        axs[2, j].set_xlabel("elevation (deg)")
        for a in axs[:, j]:
            a.grid(True, lw=0.3)
            a.legend(fontsize=7)
    fig.tight_layout()
    return fig
