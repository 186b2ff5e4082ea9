"""The outer (on-sky) loop closed on the tracking camera: design, margins, noise.

The camera (:mod:`seadrive.plant.camera`) measures, at its frame rate, the target's offset from the
boresight in the two image axes. An estimator of the slowly varying pointing offset (attitude
error, misalignment, the drive's slow residual) turns each valid measurement ``m_j`` into a
correction of the axis references,

    ``c_j = c_{j-1} + g m_j``

(a discrete integrator: the steady-state estimator of a random-walk offset seen in white
noise), applied from the frame's arrival until the next one (zero-order hold at the frame
rate); ``c`` is in image axes and enters the references as ``dAz = c_x / cos(el)``, ``dEl =
c_y``. A lost target (outside the field) resets ``c`` to zero: the INS pointing, open loop,
until the target is back in the field; a dropped frame holds ``c``. The fast ship motion stays
fed forward in the drive (gyro, INS reference), only the slow error goes through this loop.

Design, per image axis, on the drive's closed loop ``T(z)`` (reference angle -> axis angle,
feedback only: the correction has no rate feed-forward) at every elevation of the drive's
grid: the chain seen from one correction step is ``Q = H T B z^-L`` at the drive rate (``H``
the ``F``-sample hold, ``B`` the ``E``-sample exposure average, ``L`` the latency in samples),
sampled at the exposure ends: the camera-rate plant ``P_c(e^{j theta}) = (1/F) sum_{k<F}
Q(e^{j (theta - 2 pi k)/F})`` (downsampling: exact, aliases included), and the loop ``L_c =
g z/(z-1) P_c``. ``g`` per axis puts the crossover at ``bandwidth_hz`` at the elevation where
the loop gain is largest (at or below it elsewhere); the bandwidth is lowered (x0.85) until
the phase and gain margins of ``[tracker]`` hold and the lifted closed loop (``A^F``, exact) is
stable at every elevation. Margins by python-control (``stability_margins`` of the ``frd``).

Noise: white centroid noise ``sigma`` per frame and axis reaches the correction through
``N_c = g z/(z-1) / (1 + L_c)``; the on-sky error it causes at the drive rate, averaged over
the frame (the loop is periodic), has the variance ``sigma^2 (1/2 pi) int |H T|^2(W)
|N_c(e^{j W F})|^2 / F dW`` (:meth:`OuterLoopDesign.noise_rms`), the closed loop's noise
bandwidth.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import control
import numpy as np
from numpy.typing import NDArray

from ..config.errors import DesignError
from ..config.schema import Tracker
from ..plant.camera import CameraSpec
from ..units import ARCSEC

__all__ = ["InnerLoop", "AxisLoop", "OuterLoopDesign", "camera_plant", "noise_gain", "lifted_plant",
           "design_outer_loop", "design_for", "inner_loops"]

AXES = ("x", "y")  # image axes: cross-elevation (azimuth drive), elevation (elevation drive)


def _ss_freq(sys: control.StateSpace, z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """SISO ``C (zI - A)^-1 B + D`` at many ``z``: by one eigen-decomposition when ``A`` is well
    diagonalisable, else by a solve per point."""
    a, b, c = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    d = float(np.asarray(sys.D).reshape(-1)[0])
    if a.shape[0] == 0:
        return np.full(z.shape, d, complex)
    lam, v = np.linalg.eig(a)
    if np.linalg.cond(v) < 1e8:
        cb = (c @ v).reshape(-1) * np.linalg.solve(v, b).reshape(-1)
        out = np.empty(z.shape, complex)
        for i in range(0, z.size, 65536):  # chunks: bounded memory
            zz = z[i : i + 65536]
            out[i : i + 65536] = (cb[None, :] / (zz[:, None] - lam[None, :])).sum(axis=1)
        return out + d
    eye = np.eye(a.shape[0])
    return np.array([(c @ np.linalg.solve(zi * eye - a, b)).item() for zi in z]) + d


def _fir(n: int, z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """``sum_{i<n} z^-i`` at ``z`` (the hold or, divided by ``n``, the exposure average)."""
    zi = 1.0 / z
    near = np.abs(zi - 1.0) < 1e-9
    out = np.where(near, float(n), (1.0 - zi**n) / np.where(near, 1.0, 1.0 - zi))
    return out


@dataclass(frozen=True)
class InnerLoop:
    """The drive's closed loop (reference angle -> angle) of one axis at one elevation.

    Attributes
    ----------
    el_deg
        Elevation (deg).
    ss
        State-space model at the drive period (python-control), for the closed loop's poles.
    freq
        ``freq(z) -> T(z)`` at many points (default: from ``ss``); the cascade's own block-wise
        evaluation is accurate where its state-space form (non-minimal: cancelled integrators at
        ``z = 1``) is not.
    """

    el_deg: float
    ss: control.StateSpace
    freq: object = None
    key: object = None  # equal keys: the same loop (its metrics are computed once)

    def response(self, z: NDArray[np.complex128]) -> NDArray[np.complex128]:
        """``T(z)``."""
        return self.freq(z) if self.freq is not None else _ss_freq(self.ss, z)


def camera_plant(inner: InnerLoop, cam: CameraSpec, theta: NDArray[np.float64]) -> NDArray[np.complex128]:
    """The camera-rate plant ``P_c(e^{j theta})`` (rad per frame), exactly: the alias sum ``(1/F)
    sum_{k<F} Q(e^{j (theta - 2 pi k)/F})`` of the drive-rate chain ``Q = H T B z^-L``."""
    f = cam.frame
    w = (np.asarray(theta, float)[None, :] - 2.0 * np.pi * np.arange(f)[:, None]) / f
    z = np.exp(1j * w).reshape(-1)
    q = _fir(f, z) * inner.response(z) * _fir(cam.exposure, z) / cam.exposure * z ** (-cam.latency)
    return q.reshape(f, -1).sum(axis=0) / f


def noise_gain(inner: InnerLoop, cam: CameraSpec, gain: float, m: int = 1 << 14) -> float:
    """On-sky RMS (at the drive rate, averaged over the frame) per unit white centroid noise:
    ``sqrt((1/2 pi) int |H T|^2(W) |N_c(e^{j W F})|^2 / F dW)``, ``N_c = g z/(z-1)/(1 + L_c)``, on
    the uniform grid ``W_n = 2 pi (n + 1/2) / (F m)`` whose aliases ``W_n - 2 pi k/F`` are grid
    points too (``P_c`` is the sum of ``F`` rows)."""
    f = cam.frame
    n = f * m
    w = 2.0 * np.pi * (np.arange(n) + 0.5) / n
    z = np.exp(1j * w)
    ht = _fir(f, z) * inner.response(z)
    q = ht * _fir(cam.exposure, z) / cam.exposure * z ** (-cam.latency)
    pc = q.reshape(f, m).sum(axis=0) / f  # at theta_i = 2 pi (i + 1/2)/m (mod 2 pi)
    zc = np.exp(1j * 2.0 * np.pi * (np.arange(m) + 0.5) / m)
    nc = gain * zc / ((zc - 1.0) + gain * zc * pc)
    s = np.abs(ht) ** 2 * np.tile(np.abs(nc) ** 2, f) / f
    return float(math.sqrt(np.mean(s)))


def lifted_plant(inner: control.StateSpace, cam: CameraSpec) -> control.StateSpace:
    """``P_c`` as a state-space model at the camera rate (python-control): the drive-rate chain
    ``H T B z^-L`` (``tf2ss``/``series``) sampled every ``F`` samples, ``D + C (zI - A^F)^-1
    A^(F-1) B``. Used for the closed loop's poles."""
    dt = cam.dt
    f, e, lat = cam.frame, cam.exposure, cam.latency
    hold = control.tf(np.ones(f), np.r_[1.0, np.zeros(f - 1)], dt)
    box = control.tf(np.ones(e) / e, np.r_[1.0, np.zeros(e - 1)], dt)
    chain = control.series(control.tf2ss(hold), inner, control.tf2ss(box))
    if lat > 0:
        chain = control.series(chain, control.tf2ss(control.tf([1.0], np.r_[1.0, np.zeros(lat)], dt)))
    a, b, c, d = (np.asarray(x) for x in (chain.A, chain.B, chain.C, chain.D))
    af1 = np.linalg.matrix_power(a, f - 1)
    return control.ss(af1 @ a, af1 @ b, c, d, dt * f)


@dataclass
class AxisLoop:
    """The outer loop of one image axis at one elevation."""

    axis: str
    el_deg: float
    gain: float
    crossover_hz: float
    phase_margin_deg: float
    gain_margin_db: float
    stable: bool
    noise_gain: float  # on-sky RMS per unit centroid noise (1 sigma)

    def to_dict(self) -> dict:
        """JSON entry (Hz, deg, dB)."""
        return {k: getattr(self, k) for k in ("axis", "el_deg", "gain", "crossover_hz", "phase_margin_deg",
                                              "gain_margin_db", "stable", "noise_gain")}


def _loop_metrics(inner: InnerLoop, cam: CameraSpec, gain: float, fc: float) -> tuple[float, float, float]:
    """``(crossover_hz, pm_deg, gm_db)`` of ``L_c = g z/(z-1) P_c`` (python-control
    ``stability_margins`` of its frequency response on a log grid up to the camera's Nyquist)."""
    tf = cam.frame * cam.dt
    f = np.geomspace(fc / 100.0, 0.999 / (2 * tf), 400)
    theta = 2 * np.pi * f * tf
    z = np.exp(1j * theta)
    lc = gain * z / (z - 1.0) * camera_plant(inner, cam, theta)
    from .margins import frd_margins  # python-control's FRD margins, bit for bit, faster

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _w180, wc = frd_margins(lc, 2 * np.pi * f)
    gm = np.asarray(gm, float)
    up = gm[gm > 1.0]
    gm_db = float(20 * np.log10(up.min())) if up.size else math.inf
    pm = np.asarray(pm, float)
    if not pm.size:
        return math.nan, math.inf, gm_db
    i = int(np.argmin(np.abs(pm)))
    return float(np.asarray(wc)[i] / (2 * math.pi)), float(pm[i]), gm_db


def _stable(inner: InnerLoop, cam: CameraSpec, gain: float) -> bool:
    """Every pole of the lifted closed loop inside the unit circle, except the inner model's own
    modes on it that the loop cannot move (integrators of a non-minimal form, cancelled in
    ``T``): poles on the circle that are also open-loop poles."""
    pl = lifted_plant(inner.ss, cam)
    k = control.tf([gain, 0.0], [1.0, -1.0], pl.dt)
    cl = control.feedback(control.series(control.tf2ss(k), pl), 1, sign=-1)
    p = np.asarray(cl.poles())
    po = np.linalg.eigvals(np.asarray(pl.A))
    po = po[np.abs(np.abs(po) - 1.0) < 1e-9]
    bad = [x for x in p if abs(x) >= 1.0 - 1e-9 and not (po.size and np.min(np.abs(po - x)) < 1e-6)]
    return not bad


@dataclass
class OuterLoopDesign:
    """The outer loop's design: gains per image axis and its metrics over elevation.

    Attributes
    ----------
    tracker
        The ``[tracker]`` section.
    camera
        The camera on the drive grid.
    bandwidth_hz
        The crossover the design aimed at (``[tracker] bandwidth_hz``, lowered if needed).
    gain
        ``{"x": g_x, "y": g_y}``, the integrator gains per frame.
    loops
        :class:`AxisLoop` per axis and elevation.
    inner
        What the drive's closed loop was (``"cascade"``, ...).
    """

    tracker: Tracker
    camera: CameraSpec
    bandwidth_hz: float
    gain: dict[str, float]
    loops: list[AxisLoop] = field(default_factory=list)
    inner: str = "cascade"

    def worst(self, key: str = "phase_margin_deg") -> AxisLoop:
        """The loop with the smallest ``key``."""
        return min(self.loops, key=lambda lp: getattr(lp, key))

    def noise_rms(self, sigma: float | None = None) -> float:
        """Predicted on-sky RMS (rad) of the centroid noise alone, both axes (``sqrt(sx^2 +
        sy^2)``), at the worst elevation; ``sigma`` defaults to the camera's noise (rad)."""
        s = self.camera.noise if sigma is None else sigma
        worst = {a: max(lp.noise_gain for lp in self.loops if lp.axis == a) for a in AXES}
        return s * math.hypot(worst["x"], worst["y"])

    def to_dict(self) -> dict:
        """The ``design.json`` entry ``tracker``."""
        cam = self.camera
        w = self.worst()
        return {
            "inner_loop": self.inner,
            "rate_hz": cam.rate_hz,
            "exposure_s": cam.exposure * cam.dt,
            "latency_s": cam.latency * cam.dt,
            "bandwidth_hz": self.bandwidth_hz,
            "bandwidth_requested_hz": self.tracker.bandwidth_hz,
            "gain_per_frame": dict(self.gain),
            "phase_margin_min_deg": w.phase_margin_deg,
            "gain_margin_min_db": self.worst("gain_margin_db").gain_margin_db,
            "worst": {"axis": w.axis, "el_deg": w.el_deg},
            "noise_rms_arcsec": self.noise_rms() / ARCSEC,
            "loops": [lp.to_dict() for lp in self.loops],
        }

    def plot(self):
        """Margins and crossover of both image axes over elevation."""
        import matplotlib.pyplot as plt

        from ..io import plots  # noqa: F401  (Agg backend)

        fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
        for a, color in zip(AXES, ("C0", "C2"), strict=True):
            lp = [x for x in self.loops if x.axis == a]
            e = [x.el_deg for x in lp]
            ax[0].plot(e, [x.crossover_hz for x in lp], "o-", color=color, label=f"{a}")
            ax[1].plot(e, [x.phase_margin_deg for x in lp], "o-", color=color, label=f"{a}")
            ax[2].plot(e, [x.gain_margin_db for x in lp], "o-", color=color, label=f"{a}")
        ax[1].axhline(self.tracker.phase_margin_deg, color="r", ls="--", lw=1, label="required")
        ax[2].axhline(self.tracker.gain_margin_db, color="r", ls="--", lw=1, label="required")
        for a, yl in zip(ax, ("crossover (Hz)", "phase margin (deg)", "gain margin (dB)"), strict=True):
            a.set_xlabel("elevation (deg)")
            a.set_ylabel(yl)
            a.grid(alpha=0.3)
            a.legend(fontsize=7)
        fig.suptitle(f"outer loop on the camera ({self.camera.rate_hz:g} Hz, latency "
                     f"{1e3 * self.camera.latency * self.camera.dt:g} ms) around the {self.inner}")
        fig.tight_layout()
        return fig


def design_outer_loop(tracker: Tracker, cam: CameraSpec, inner: dict[str, list[InnerLoop]], *,
                      label: str = "cascade") -> OuterLoopDesign:
    """Synthesise the outer loop on the drive's closed loops.

    Parameters
    ----------
    tracker
        ``[tracker]`` (bandwidth, required margins).
    cam
        The camera on the drive grid.
    inner
        ``{"x": [InnerLoop, ...], "y": [...]}``: the drive's closed loops of the azimuth
        (``x``) and elevation (``y``) axes per elevation.
    label
        What the inner loop is, for the report.

    Raises
    ------
    DesignError
        When no bandwidth down to 1/50 of ``bandwidth_hz`` meets the margins.
    """
    tf = cam.frame * cam.dt
    fc = tracker.bandwidth_hz
    while fc >= tracker.bandwidth_hz / 50.0:
        th_c = np.array([2 * math.pi * fc * tf])
        zc = np.exp(1j * th_c)
        gains, loops, ok = {}, [], True
        memo: dict = {}
        for a in AXES:
            g = 1.0 / max(float(np.abs(zc / (zc - 1.0) * camera_plant(il, cam, th_c))[0]) for il in inner[a])
            gains[a] = g
            for il in inner[a]:
                k = (a, il.key) if il.key is not None else (a, id(il))
                if k not in memo:
                    memo[k] = (*_loop_metrics(il, cam, g, fc), _stable(il, cam, g))
                xo, pm, gm, st = memo[k]
                loops.append(AxisLoop(a, il.el_deg, g, xo, pm, gm, st, math.nan))
                ok = ok and st and pm >= tracker.phase_margin_deg and gm >= tracker.gain_margin_db
        if ok:
            m = max(1 << 12, min(1 << 14, 1 << int(math.ceil(math.log2(100 * 2 * math.pi / th_c[0])))))
            noise: dict = {}
            for lp, il in zip(loops, [il for a in AXES for il in inner[a]], strict=True):
                k = (lp.axis, il.key) if il.key is not None else (lp.axis, id(il))
                if k not in noise:
                    noise[k] = noise_gain(il, cam, lp.gain, m)
                lp.noise_gain = noise[k]
            return OuterLoopDesign(tracker, cam, fc, gains, loops, label)
        fc *= 0.85
    raise DesignError(
        f"[tracker] bandwidth_hz = {tracker.bandwidth_hz:g}: no outer-loop bandwidth down to "
        f"{tracker.bandwidth_hz / 50:g} Hz meets phase_margin_deg = {tracker.phase_margin_deg:g} and gain_margin_db = "
        f"{tracker.gain_margin_db:g} with the camera's latency and sampling: expected a faster camera or drive"
    )


def inner_loops(controller, design, el_deg: list[float] | None = None) -> tuple[dict, str]:
    """The drive's closed loops (reference angle -> angle) per image axis and elevation.

    A cascade controller gives its own (its gains at each elevation of its grid); any other
    controller (an MPC follows its reference at least as fast) is represented by the design's
    cascade, synthesised for the purpose.
    """
    import math as _m

    from .cascade.loops import _k_fr, _ss_response
    from .cascade.synthesis import _closed_loop, design_cascade, plant_models

    cd = getattr(controller, "cascade", None)
    label = "cascade"
    if cd is None:
        cd = design_cascade(design, step=False, evaluate=False)
        label = f"cascade (standing in for {getattr(controller, 'name', 'the controller')})"
    grid = cd.azimuth.el if el_deg is None else np.radians(el_deg)
    out: dict[str, list] = {"x": [], "y": []}
    for e in grid:
        for a, axis in zip(AXES, ("azimuth", "elevation"), strict=True):
            g = cd.gains_at(axis, float(e))
            ref, _dist = _closed_loop(g, design, float(e))

            pm, _gd = plant_models(design, axis, float(e))

            def freq(z, g=g, pm=pm):  # closed_loop_response(feedforward=False)'s T, the plant by eigenvalues
                b = _k_fr(g, z)
                pz = _ss_response(pm, z)
                return pz * z**g.delay_samples * b["F"] * b["Cv"] * b["Cp"] / (1.0 + b["K"] * pz)

            key = (id(g), *(np.asarray(x).tobytes() for x in (pm.A, pm.B, pm.C, pm.D)))
            out[a].append(InnerLoop(_m.degrees(float(e)), ref, freq, key))
    return out, label


def design_for(design, controller) -> OuterLoopDesign:
    """The outer loop of ``design``'s ``[tracker]`` around ``controller``'s drive loops."""
    cam = CameraSpec.from_design(design)
    inner, label = inner_loops(controller, design)
    return design_outer_loop(design.require("tracker"), cam, inner, label=label)
