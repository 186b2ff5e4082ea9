"""Figures shared by the commands and the report (matplotlib, Agg backend).

Every function returns a :class:`matplotlib.figure.Figure`; save it with
:func:`seadrive.io.outputs.save_figure`. Axis labels carry units.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")  # figures are files: no display, on any machine

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from numpy.typing import ArrayLike  # noqa: E402

__all__ = [
    "grid_surface",
    "grid_map",
]


def grid_surface(
    az_deg: ArrayLike,
    el_deg: ArrayLike,
    z: ArrayLike,
    *,
    title: str,
    zlabel: str,
    az_label: str = "target azimuth (deg)",
    el_label: str = "target elevation (deg)",
    caption: str | None = None,
) -> Figure:
    """3-D surface of a ``[el][az]`` grid quantity, like the paper's Figs. 8-11.

    A flat surface (a constant over the grid) keeps a readable z range around its value.
    """
    az = np.asarray(az_deg, float)
    el = np.asarray(el_deg, float)
    z = np.asarray(z, float)
    A, E = np.meshgrid(az, el)
    fig = plt.figure(figsize=(7.0, 5.2))
    ax = fig.add_subplot(111, projection="3d")
    surf = ax.plot_surface(A, E, z, cmap="viridis", edgecolor="k", linewidth=0.2, antialiased=True)
    lo, hi = float(np.nanmin(z)), float(np.nanmax(z))
    if hi - lo < 1e-6 * max(1.0, abs(hi)):
        pad = 0.05 * max(abs(hi), 1.0)
        ax.set_zlim(lo - pad, hi + pad)
    ax.set_xlabel(az_label)
    ax.set_ylabel(el_label)
    ax.set_zlabel(zlabel)
    ax.set_title(title)
    ax.view_init(elev=28, azim=-125)
    fig.colorbar(surf, ax=ax, shrink=0.6, pad=0.12, label=zlabel)
    if caption:
        fig.text(0.02, 0.01, caption, fontsize=8, ha="left", va="bottom", wrap=True)
    return fig


def grid_map(
    az_deg: ArrayLike,
    el_deg: ArrayLike,
    z: ArrayLike,
    *,
    title: str,
    zlabel: str,
    az_label: str = "target azimuth (deg)",
    el_label: str = "target elevation (deg)",
    mask: ArrayLike | None = None,
    mask_label: str = "",
    fmt: str = "{:.3g}",
    contours: Sequence[float] = (),
) -> Figure:
    """Annotated heat map of a ``[el][az]`` grid quantity; ``mask`` hatches cells (e.g. infeasible)."""
    az = np.asarray(az_deg, float)
    el = np.asarray(el_deg, float)
    z = np.asarray(z, float)
    fig, ax = plt.subplots(figsize=(7.5, 5.5))

    def edges(v: np.ndarray) -> np.ndarray:
        if v.size == 1:
            return np.array([v[0] - 0.5, v[0] + 0.5])
        mid = (v[1:] + v[:-1]) / 2
        return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])

    pc = ax.pcolormesh(edges(az), edges(el), z, cmap="viridis", shading="flat")
    fig.colorbar(pc, ax=ax, label=zlabel)
    if z.size <= 400:
        for i, e in enumerate(el):
            for j, a in enumerate(az):
                if np.isfinite(z[i, j]):  # dark text on the bright end of the colour map
                    light = pc.norm(z[i, j]) > 0.65
                    ax.text(a, e, fmt.format(z[i, j]), ha="center", va="center", fontsize=6, color="k" if light else "w")
    if mask is not None:
        m = np.asarray(mask, bool)
        if m.any():
            ax.contourf(az, el, m.astype(float), levels=[0.5, 1.5], hatches=["//"], colors="none")
            ax.plot([], [], "s", mfc="none", mec="k", label=mask_label or "masked")
    ex, ey = edges(az), edges(el)
    for c in contours:  # the cells above the level outlined (not a contour interpolated between points)
        above = np.isfinite(z) & (z > c)
        if not above.any():
            continue
        for i, j in zip(*np.nonzero(above), strict=True):
            ax.add_patch(Rectangle((ex[j], ey[i]), ex[j + 1] - ex[j], ey[i + 1] - ey[i], fill=False, ec="r", lw=1.4))
        ax.plot([], [], "s", mfc="none", mec="r", label=f"above {c:g} ({int(above.sum())} of {above.size})")
    if ax.get_legend_handles_labels()[0]:  # below the map, not over its cells
        fig.subplots_adjust(bottom=0.2)
        fig.legend(loc="lower center", fontsize=8, ncol=2, frameon=False)
    ax.set_xlabel(az_label)
    ax.set_ylabel(el_label)
    ax.set_title(title)
    return fig
