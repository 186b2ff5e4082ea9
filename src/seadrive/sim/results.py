"""The result of one closed-loop run (:class:`SimResult`): time series, errors, ``to_dict()``, CSV
and the figures (``plot()``)."""

from __future__ import annotations

import io
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CSV_COLUMNS",
    "SimResult",
]


# --------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------
CSV_COLUMNS = (
    "t_s",
    "target_az_deg",
    "target_el_deg",
    "roll_deg",
    "pitch_deg",
    "yaw_deg",
    "ref_az_deg",
    "ref_el_deg",
    "az_deg",
    "el_deg",
    "torque_az_nm",
    "torque_el_nm",
    "torque_cmd_az_nm",
    "torque_cmd_el_nm",
    "meas_roll_deg",
    "meas_pitch_deg",
    "meas_yaw_deg",
    "tracker_x_arcsec",
    "tracker_y_arcsec",
    "tracker_valid",
    "correction_az_deg",
    "correction_el_deg",
)


@dataclass
class SimResult:
    """One closed-loop run on the controller grid (SI arrays, shape ``(n,)`` or ``(k, n)``).

    Attributes
    ----------
    controller
        Controller name.
    t
        Sample times (s).
    target_az, target_el
        The target's true earth-frame direction (rad).
    euler
        True ship attitude ``(3, n)``, roll, pitch, yaw *including* the mean heading (rad).
    euler_meas
        The attitude as the INS reports it ``(3, n)`` (rad), from which ``ref_*`` is computed.
    ref_az, ref_el
        Deck-frame reference axis angles (rad).
    az, el
        Actual deck-frame axis angles (rad).
    torque, torque_cmd
        Applied and commanded motor torques ``(2, n)`` (N m).
    torque_limit
        ``(azimuth, elevation)`` torque limits (N m).
    errors
        :class:`~seadrive.sim.metrics.PointingErrors` after ``settle_s``.
    correction
        With ``[tracker]``: the outer loop's correction added to the reference ``(2, n)``
        (azimuth, elevation; rad), else ``None``. The drive's ``los`` is measured against
        ``ref + correction``.
    tracker
        With ``[tracker]``: per sample the centroid that arrived (x, y; rad) and the flags
        arrived, valid, inside, dropped ``(6, n)``, else ``None``.
    info
        Run settings (backend, sub-steps, timing, plant options).
    """

    controller: str
    t: NDArray[np.float64]
    target_az: NDArray[np.float64]
    target_el: NDArray[np.float64]
    euler: NDArray[np.float64]
    euler_meas: NDArray[np.float64]
    ref_az: NDArray[np.float64]
    ref_el: NDArray[np.float64]
    az: NDArray[np.float64]
    el: NDArray[np.float64]
    torque: NDArray[np.float64]
    torque_cmd: NDArray[np.float64]
    torque_limit: tuple[float, float]
    errors: object
    correction: NDArray[np.float64] | None = None
    tracker: NDArray[np.float64] | None = None
    info: dict = field(default_factory=dict)

    @property
    def settle_s(self) -> float:
        """Start of the statistics window (s)."""
        return self.errors.settle_s

    def saturated_fraction(self) -> dict[str, float]:
        """Fraction of samples (after ``settle_s``) whose command reached the torque limit."""
        keep = self.t >= self.settle_s - 1e-12
        out = {}
        for i, ax in enumerate(("azimuth", "elevation")):
            lim = self.torque_limit[i]
            out[ax] = float(np.mean(np.abs(self.torque_cmd[i, keep]) >= lim * (1 - 1e-12))) if np.isfinite(lim) else 0.0
        return out

    def torque_peak(self) -> dict[str, float]:
        """Peak applied motor torque per axis after ``settle_s`` (N m), the same window as the
        errors (the start-up transient from rest is excluded; the torque plot shows it)."""
        keep = self.t >= self.settle_s - 1e-12
        return {ax: float(np.max(np.abs(self.torque[i, keep]))) for i, ax in enumerate(("azimuth", "elevation"))}

    def to_dict(self) -> dict:
        """The ``simulate.json`` document (its keys are a contract; ``tracker`` with a camera,
        ``visibility`` when samples were left out of the statistics)."""
        doc = {
            "controller": self.controller,
            "settle_s": self.settle_s,
            "pointing_error_arcsec": self.errors.to_dict(),
            "torque_peak_nm": self.torque_peak(),
            "saturated_fraction": self.saturated_fraction(),
        }
        if self.tracker is not None:
            doc["tracker"] = self.tracker_summary()
        if "visibility" in self.info:
            doc["visibility"] = self.info["visibility"]
        return doc

    def tracker_summary(self) -> dict:
        """Frames, valid centroids, dropouts, losses and reacquisitions (time-stamped) of the camera."""
        from ..plant.camera import events

        arrived = self.tracker[2] > 0.5
        k = np.flatnonzero(arrived)
        valid = self.tracker[3, k] > 0.5
        inside = self.tracker[4, k] > 0.5
        dropped = self.tracker[5, k] > 0.5
        ev = events(self.t[k], dropped, inside)
        out = {"frames": int(k.size), "valid": int(valid.sum()), "dropped": int(dropped.sum()),
               "lost_frames": int((~inside & ~dropped).sum()), "losses": sum(e["event"] == "lost" for e in ev),
               "reacquisitions": sum(e["event"] == "reacquired" for e in ev), "events": ev}
        if "tracker" in self.info:
            out["outer_loop"] = {key: v for key, v in self.info["tracker"].items() if key != "loops"}
        return out

    def timeseries_csv(self) -> str:
        """``timeseries.csv`` text, columns :data:`CSV_COLUMNS`, ``%.15g``.

        Angles in degrees (target in the earth frame, attitude true with ``yaw_deg``
        including the mean heading, reference and actual axis angles in the deck frame),
        torques in N m. Fifteen significant digits resolve 1e-12 deg = 4e-9 arcsec. The
        camera's columns: ``tracker_x_arcsec``/``tracker_y_arcsec`` the centroid as the outer
        loop received it (empty when no frame with a centroid in the field arrived),
        ``tracker_valid`` 0/1, ``correction_az_deg``/``correction_el_deg`` the outer loop's
        correction of the reference (0 without a camera; the drive's ``los`` is against
        ``ref + correction``).
        """
        d = np.rad2deg
        cols = [
            self.t,
            d(self.target_az),
            d(self.target_el),
            *d(self.euler),
            d(self.ref_az),
            d(self.ref_el),
            d(self.az),
            d(self.el),
            *self.torque,
            *self.torque_cmd,
            *d(self.euler_meas),
        ]
        a = np.column_stack(cols)
        buf = io.StringIO()
        np.savetxt(buf, a, fmt="%.15g", delimiter=",", header=",".join(CSV_COLUMNS[: a.shape[1]]), comments="")
        lines = buf.getvalue().splitlines()
        n = self.t.size
        corr = np.zeros((2, n)) if self.correction is None else d(self.correction)
        cbuf = io.StringIO()
        np.savetxt(cbuf, corr.T, fmt="%.15g", delimiter=",")
        ctext = cbuf.getvalue().splitlines()
        xs = [""] * n
        ys = [""] * n
        vs = ["0"] * n
        if self.tracker is not None:
            from ..units import ARCSEC

            for k in np.flatnonzero(self.tracker[3] > 0.5):  # a centroid arrived (inside the field, not dropped)
                xs[k] = f"{self.tracker[0, k] / ARCSEC:.15g}"
                ys[k] = f"{self.tracker[1, k] / ARCSEC:.15g}"
                vs[k] = "1"
        out = [lines[0] + "," + ",".join(CSV_COLUMNS[a.shape[1]:])]
        out += [f"{lines[i + 1]},{xs[i]},{ys[i]},{vs[i]},{ctext[i]}" for i in range(n)]
        return "\n".join(out) + "\n"

    def plot(self):
        """Pointing errors versus time (arcsec): the drive errors (``los`` and the axes) on their
        own scale, ``total_los`` (the INS error the reference inherits, tens of arcsec) beneath
        on its own, and the ship attitude (deg)."""
        import matplotlib.pyplot as plt

        from ..io import plots  # noqa: F401  (selects the Agg backend)
        from ..units import ARCSEC

        s = self.errors.series
        has_total = "total_los" in s
        n = 3 if has_total else 2
        fig, axes = plt.subplots(n, 1, figsize=(9, 8.0 if has_total else 6.5), sharex=True,
                                 height_ratios=[2, 1, 1][:n])
        ax = axes[0]
        for key, style in (("los", dict(color="C3", lw=0.9)), ("azimuth", dict(color="C0", lw=0.6)),
                           ("elevation", dict(color="C2", lw=0.6))):
            if key in s:
                st = self.errors.stats[key]
                ax.plot(self.t, s[key] / ARCSEC, label=f"{key}: RMS {st.rms:.3g}, max {st.max:.3g}", **style)
        st = self.errors.stats["los"]
        lim = max(5 * st.p95, 1.2 * st.max, 1e-3)
        ax.set_ylim(-lim, lim)
        ax.set_ylabel("drive error (arcsec)")
        ax.set_title(f"{self.info.get('design', '')}: {self.controller}, target {self.info.get('target', '')}")
        panels = [ax]
        if has_total:
            axt = axes[1]
            st = self.errors.stats["total_los"]
            axt.plot(self.t, s["total_los"] / ARCSEC, color="0.4", lw=0.8,
                     label=f"total_los (on the sky: the INS error the reference inherits"
                           f"{', less what the camera removed' if self.tracker is not None else ''}): "
                           f"RMS {st.rms:.3g}, max {st.max:.3g}")
            axt.set_ylim(0, 1.1 * max(st.max, 1e-3))
            axt.set_ylabel("total LOS (arcsec)")
            panels.append(axt)
        for a in panels:
            a.axvspan(self.t[0], self.settle_s, color="0.9", zorder=-1, label=f"settling ({self.settle_s:g} s, excluded)")
            a.legend(fontsize=7, loc="upper right", ncol=2)
            a.grid(alpha=0.3)
        ax2 = axes[-1]
        for i, name in enumerate(("roll", "pitch", "yaw")):
            v = np.rad2deg(self.euler[i] - (self.euler[i].mean() if name == "yaw" else 0.0))
            ax2.plot(self.t, v, lw=0.9, label=name + (" (about the mean heading)" if name == "yaw" else ""))
        ax2.set_ylabel("ship attitude (deg)")
        ax2.set_xlabel("time (s)")
        ax2.legend(fontsize=7, loc="upper right", ncol=3)
        ax2.grid(alpha=0.3)
        fig.tight_layout()
        return fig


    def plot_histogram(self):
        """Histograms of the errors after the settling window (arcsec): ``los``, the axes, and
        ``total_los``, each on its own scale."""
        import matplotlib.pyplot as plt

        from ..io import plots  # noqa: F401
        from ..units import ARCSEC

        keep = self.t >= self.settle_s
        panels = [[("los", "C3")], [("azimuth", "C0"), ("elevation", "C2")]]
        if "total_los" in self.errors.series:
            panels.append([("total_los", "0.5")])
        fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4))
        xlabels = ["drive line-of-sight error (arcsec)", "axis error, on sky (arcsec)", "total line-of-sight error (arcsec)"]
        for ax, keys, xl in zip(axes, panels, xlabels, strict=False):
            for key, color in keys:
                st = self.errors.stats[key]
                ax.hist(self.errors.series[key][keep] / ARCSEC, bins=100, alpha=0.6, density=True, color=color,
                        label=f"{key}: RMS {st.rms:.3g}, p95 {st.p95:.3g}, max {st.max:.3g}")
            ax.set_xlabel(xl)
            ax.legend(fontsize=7)
        axes[0].set_ylabel("probability density (1/arcsec)")
        fig.suptitle(f"{self.controller}: error distribution for t >= {self.settle_s:g} s")
        fig.tight_layout()
        return fig


    def plot_torque(self):
        """Motor torques versus time against their limits (N m)."""
        import matplotlib.pyplot as plt

        from ..io import plots  # noqa: F401

        fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
        sat = self.saturated_fraction()
        for i, ax_name in enumerate(("azimuth", "elevation")):
            a = axes[i]
            a.plot(self.t, self.torque[i], lw=0.6, label="applied")
            lim = self.torque_limit[i]
            a.axhline(lim, color="r", ls="--", lw=1, label=f"limit ±{lim:g} N·m")
            a.axhline(-lim, color="r", ls="--", lw=1)
            a.set_ylabel(f"{ax_name} torque (N·m)")
            a.axvspan(self.t[0], self.settle_s, color="0.9", zorder=-1, label=f"settling ({self.settle_s:g} s)")
            a.set_title(f"{ax_name}: peak {self.torque_peak()[ax_name]:.4g} N·m and saturated "
                        f"{100 * sat[ax_name]:.2f} % of the time after {self.settle_s:g} s", fontsize=9)
            a.legend(fontsize=7, loc="upper right")
            a.grid(alpha=0.3)
        axes[1].set_xlabel("time (s)")
        fig.tight_layout()
        return fig
