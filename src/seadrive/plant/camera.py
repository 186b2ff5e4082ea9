"""The tracking camera: an image sensor on the telescope's line of sight (``[tracker]``).

It measures the target's offset from the boresight in two image axes, in rad (arcsec at the
edges): ``x`` cross-elevation (positive: the axis must turn to larger azimuth) and ``y``
elevation (positive: larger elevation). For a true target direction ``u`` (mount frame) and
the axis angles ``(az, el)`` the exact (gnomonic) image coordinates are

    ``x = atan2(u . e_x, u . b)``,  ``y = atan2(u . e_y, u . b)``,

with the boresight ``b = (cos el cos az, cos el sin az, -sin el)``, ``e_x = (-sin az, cos az,
0)`` and ``e_y = db/d(el)`` (``x ~ (az_u - az) cos el``, ``y ~ el_u - el``).

Timing, on the drive grid ``t_k = k dt`` (every period a whole number of samples): frame ``j``
integrates the image over its exposure (a box average of the ``E = exposure_s/dt`` samples
ending at ``k_e(j) = (j + 1) F - 1``, ``F = dt^-1/rate_hz``), and arrives ``L = latency_s/dt``
samples later, at ``k_a(j) = k_e(j) + L``, with the centroid noise (``noise_arcsec``, 1 sigma
per axis, white) added. A frame has no centroid with ``dropout_probability`` (seeded); a frame
whose (noiseless) average lies outside the square field ``|x|, |y| <= fov_arcsec`` is *lost*.
Loss and reacquisition events are the changes of that in-field flag between frames that had a
centroid (:func:`events`).

One period of the camera is one CasADi function (:func:`camera_function`): its state is the
last ``L + E - 1`` image samples (a FIFO, oldest first); the simulator compiles it into the
closed loop, and :func:`measure` rolls the same function over a given image-error series
(open loop). The random parts (noise, dropouts, the arrival flags) are exogenous inputs drawn
once per run (:meth:`CameraSpec.exogenous`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config.errors import DesignError
from ..config.schema import Design, Tracker
from ..units import ARCSEC

__all__ = ["CameraSpec", "image_error", "image_error_sx", "camera_function", "measure", "Frames", "events"]

#: columns of the camera's exogenous input per drive sample
EXO = ("arrive", "noise_x", "noise_y", "dropped")


def _whole(value_s: float, dt: float, key: str, allow_zero: bool) -> int:
    n = round(value_s / dt)
    if abs(value_s - n * dt) > 1e-6 * dt or (n < 1 and not allow_zero):
        raise DesignError(
            f"[tracker] {key} = {value_s:g} s: expected a whole number (>= {0 if allow_zero else 1}) of drive periods "
            f"dt = {dt:g} s"
        )
    return int(n)


@dataclass(frozen=True)
class CameraSpec:
    """The camera in drive samples (SI).

    Attributes
    ----------
    dt
        Drive period (s).
    frame, exposure, latency
        Frame period ``F``, exposure ``E`` and latency ``L`` in drive samples.
    noise, fov
        Centroid noise (rad, 1 sigma per axis) and field half-width (rad).
    dropout
        Probability that a frame has no centroid.
    seed
        Seed of the noise and the dropouts.
    """

    dt: float
    frame: int
    exposure: int
    latency: int
    noise: float
    fov: float
    dropout: float = 0.0
    seed: int = 0

    @staticmethod
    def from_tracker(tracker: Tracker, dt: float) -> CameraSpec:
        """The ``[tracker]`` camera on the drive grid of period ``dt`` (s)."""
        frame = _whole(1.0 / tracker.rate_hz, dt, "rate_hz (its frame period)", False)
        exposure = _whole(tracker.exposure_s, dt, "exposure_s", False)
        latency = _whole(tracker.latency_s, dt, "latency_s", True)
        return CameraSpec(dt, frame, exposure, latency, tracker.noise_arcsec * ARCSEC, tracker.fov_arcsec * ARCSEC,
                          tracker.dropout_probability, tracker.seed)

    @staticmethod
    def from_design(design: Design) -> CameraSpec:
        """The design's ``[tracker]`` camera at its drive rate."""
        tr = design.require("tracker")
        return CameraSpec.from_tracker(tr, 1.0 / design.require("drive").azimuth.sample_rate_hz)

    @property
    def n_fifo(self) -> int:
        """Image samples the camera keeps (its state has twice as many numbers)."""
        return self.latency + self.exposure - 1

    @property
    def rate_hz(self) -> float:
        """Frame rate (Hz)."""
        return 1.0 / (self.frame * self.dt)

    def exposed(self, n: int) -> NDArray[np.int64]:
        """Drive samples ``< n`` inside some frame's exposure (the only ones the camera reads)."""
        ke = np.arange(self.frame - 1, n, self.frame)
        return (ke[:, None] - np.arange(self.exposure)[None, ::-1]).reshape(-1)

    def arrivals(self, n: int) -> NDArray[np.int64]:
        """Drive samples ``k_a(j) < n`` at which frames arrive."""
        return np.arange(self.frame - 1 + self.latency, n, self.frame)

    def exogenous(self, n: int, out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """The camera's random and timing inputs over ``n`` drive samples, ``(n, 4)``: columns
        :data:`EXO` (arrival flag, the centroid noise of the frame arriving there (rad), the
        dropout flag). Seeded by ``seed``; a longer run starts with a shorter run's frames. Into
        ``out`` when given."""
        if out is None:
            out = np.zeros((n, len(EXO)))
        else:
            out[:] = 0.0
        ka = self.arrivals(n)
        noise_ss, drop_ss = np.random.SeedSequence(self.seed).spawn(2)
        out[ka, 0] = 1.0
        out[ka, 1:3] = self.noise * np.random.default_rng(noise_ss).standard_normal((ka.size, 2))
        out[ka, 3] = np.random.default_rng(drop_ss).random(ka.size) < self.dropout
        return out


def image_error(az: ArrayLike, el: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
    """Image coordinates ``(x, y)`` (rad, shape ``(2, ...)``) of the direction ``u`` (``(3, ...)``,
    mount frame) seen by a telescope at axis angles ``az, el`` (rad)."""
    az, el = np.asarray(az, float), np.asarray(el, float)
    u = np.asarray(u, float)
    ca_, sa, ce, se = np.cos(az), np.sin(az), np.cos(el), np.sin(el)
    ub = u[0] * ce * ca_ + u[1] * ce * sa - u[2] * se
    ux = -u[0] * sa + u[1] * ca_
    uy = -u[0] * se * ca_ - u[1] * se * sa - u[2] * ce
    return np.stack([np.arctan2(ux, ub), np.arctan2(uy, ub)])


def image_error_sx(az, el, u):
    """:func:`image_error` in CasADi (``u`` a 3-vector expression)."""
    ca_, sa, ce, se = ca.cos(az), ca.sin(az), ca.cos(el), ca.sin(el)
    ub = u[0] * ce * ca_ + u[1] * ce * sa - u[2] * se
    ux = -u[0] * sa + u[1] * ca_
    uy = -u[0] * se * ca_ - u[1] * se * sa - u[2] * ce
    return ca.vertcat(ca.atan2(ux, ub), ca.atan2(uy, ub))


def camera_function(spec: CameraSpec) -> ca.Function:
    """One drive period of the camera, ``(q, img, ex) -> (q_next, meas, status)``.

    ``q`` the FIFO of the last ``n_fifo`` image samples (``2 n_fifo``, ``[x, y]`` pairs, oldest
    first), ``img`` this sample's image error ``(x, y)`` (rad), ``ex`` the sample's row of
    :meth:`CameraSpec.exogenous`. ``meas`` the arriving frame's centroid (box average plus
    noise, rad; 0 when none arrives), ``status = [arrived, valid, inside]``: a frame arrived;
    it arrived with a centroid inside the field; it arrived and its (noiseless) average is inside
    the field (0 at the samples without an arrival).
    """
    m, e = spec.n_fifo, spec.exposure
    q = ca.SX.sym("q", 2 * m)
    img = ca.SX.sym("img", 2)
    ex = ca.SX.sym("ex", len(EXO))
    window = ca.vertcat(q, img)  # samples k - n_fifo .. k, pairs
    sx = sum(window[2 * i] for i in range(e)) / e  # the oldest E samples: k - L - E + 1 .. k - L
    sy = sum(window[2 * i + 1] for i in range(e)) / e
    arrived = ex[0]
    inside = arrived * ca.if_else(ca.fmax(ca.fabs(sx), ca.fabs(sy)) <= spec.fov, 1.0, 0.0)
    valid = (1.0 - ex[3]) * inside
    meas = ca.vertcat(arrived * (sx + ex[1]), arrived * (sy + ex[2]))
    q_next = window[2:] if m > 0 else ca.SX(0, 1)
    return ca.Function("camera", [q, img, ex], [q_next, meas, ca.vertcat(arrived, valid, inside)],
                       ["q", "img", "ex"], ["q_next", "meas", "status"])


@dataclass(frozen=True)
class Frames:
    """The frames of a run (arrays over the frames that arrived, SI).

    Attributes
    ----------
    t
        Arrival times (s).
    x, y
        Measured centroid (rad), NaN for frames without one (dropped or lost).
    valid
        A centroid inside the field arrived.
    dropped, inside
        The frame had no centroid; its average lay inside the field.
    """

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    valid: NDArray[np.bool_]
    dropped: NDArray[np.bool_]
    inside: NDArray[np.bool_]

    def events(self) -> list[dict]:
        """Loss and reacquisition events (see :func:`events`)."""
        return events(self.t, self.dropped, self.inside)


def events(t: ArrayLike, dropped: ArrayLike, inside: ArrayLike) -> list[dict]:
    """Time-stamped ``{"t_s", "event": "lost" | "reacquired"}``: the changes of the in-field flag
    between successive frames that had a centroid (a dropped frame says nothing). The target
    starts in the field."""
    t = np.asarray(t, float)
    d = np.asarray(dropped, bool)
    ins = np.asarray(inside, bool)
    out = []
    state = True
    for k in np.flatnonzero(~d):
        if bool(ins[k]) != state:
            state = bool(ins[k])
            out.append({"t_s": float(t[k]), "event": "reacquired" if state else "lost"})
    return out


def measure(spec: CameraSpec, img: ArrayLike, ex: ArrayLike | None = None) -> Frames:
    """The camera's frames for a given image-error series (open loop), vectorised in numpy (the
    same arithmetic as :func:`camera_function`, which the simulator compiles into the loop;
    ``tests/test_camera.py`` checks that the two agree).

    Parameters
    ----------
    spec
        The camera.
    img
        Image error ``(2, n)`` (rad) on the drive grid ``t_k = k dt``; before ``t_0`` it is
        taken as its first sample.
    ex
        Exogenous rows ``(n, 4)`` (default :meth:`CameraSpec.exogenous`).
    """
    img = np.asarray(img, float)
    n = img.shape[1]
    ex = spec.exogenous(n) if ex is None else np.asarray(ex, float)
    e, m = spec.exposure, spec.n_fifo
    k = np.flatnonzero(ex[:, 0] > 0.5)
    padded = np.concatenate([np.repeat(img[:, :1], m, axis=1), img], axis=1)  # padded[:, i + m] = img[:, i]
    box = np.zeros((2, k.size))
    for i in range(e):  # samples k - L - E + 1 .. k - L, as the camera function sums them
        box += padded[:, k + i]
    box /= e
    inside = np.max(np.abs(box), axis=0) <= spec.fov
    dropped = ex[k, 3] > 0.5
    valid = inside & ~dropped
    x = np.where(valid, box[0] + ex[k, 1], np.nan)
    y = np.where(valid, box[1] + ex[k, 2], np.nan)
    return Frames(k * spec.dt, x, y, valid, dropped, inside)
