"""Kinematics: earth-frame lines of sight <-> deck-frame axis angles, rates and accelerations.

Convention (README "Conventions", used everywhere)
--------------------------------------------------
- *Earth*: local NED (x north, y east, z down). Azimuth from north, clockwise towards
  east; elevation above the horizon. A line of sight is ``(cos el cos az, cos el sin az,
  -sin el)``.
- *Ship body*: x bow, y starboard, z down. Attitude Z-Y-X,
  ``R_nb = Rz(heading + yaw) Ry(pitch) Rx(roll)`` maps body vectors to NED. Every
  ``euler`` array here is ``(3, n)`` = (roll, pitch, yaw) with **yaw about the mean
  heading**, exactly like :attr:`seadrive.ship.ShipState.euler`; the mean heading is a
  separate argument ``heading`` (rad; ``[ship] heading_deg`` in :func:`reference`). Pass
  ``heading=0`` and an absolute yaw if that is what you have.
- *Mount*: ``R_bm = T(tilt, tilt_azimuth) Rz(azimuth_offset)`` maps mount vectors to the
  body. ``T`` tilts the deck's z axis by ``[mount] tilt_deg`` towards the deck direction
  ``tilt_azimuth_deg`` (the same rotation as :mod:`seadrive.disturbances`, so the
  downward azimuth axis leans towards ``tilt_azimuth_deg`` and its upper end away from
  it); ``Rz(offset)`` puts the azimuth encoder's zero at ``azimuth_offset_deg`` from the
  bow. Mount azimuth ``az = atan2(m_y, m_x)`` (from the encoder zero towards starboard),
  elevation ``el = atan2(-m_z, hypot(m_x, m_y))`` above the azimuth table.

Derivatives are analytic: with ``C(t) = R_bm^T R_nb^T`` and the body rate ``w`` (from the
ship's analytic Euler rates, :func:`seadrive.ship.body_rates`),
``C' = R_bm^T (-[w]x) R_nb^T`` and ``C'' = R_bm^T (-[w']x + [w]x[w]x) R_nb^T``; the mount-frame
line of sight ``v = C u`` and ``v' = C' u + C u'``, ``v'' = C'' u + 2 C' u' + C u''`` with the
target's own analytic derivatives ``u', u''`` (:mod:`seadrive.targets`). Azimuth and
elevation follow from ``v`` by the chain rule of ``atan2`` (no normalisation needed):
``az' = (x y' - y x')/h^2``, ``el' = (h s' - s h')/rho^2`` (``h = hypot(x, y)``, ``s = -z``,
``rho = |v|``) and their derivatives. No finite differences anywhere.

Keyhole (the mount's zenith)
----------------------------
At ``h = 0`` the azimuth is undefined and its rate unbounded (it goes as ``1/cos el``
near the zenith and as ``1/miss distance`` through it). seadrive defines: ``h^2`` is
clamped to ``(KEYHOLE_EPS * rho)^2`` (``KEYHOLE_EPS = 1e-9`` rad, 0.2 milliarcsecond from
the zenith) in every rate and acceleration, so they stay finite (very large) and never NaN;
within that cone the azimuth *angle* is held at its last defined value (0 if the run starts
there); the samples are flagged in :attr:`Reference.keyhole` and the demand study counts
such a target as not trackable.

Finite range (satellites)
-------------------------
The line of sight from the mount is ``u = r_target - d`` with the mount's displacement
``d = H(heading) (surge, sway, heave) + R_nb p`` (NED, m): translations are those of the
seakeeping frame (surge along the mean heading, sway to starboard of it, heave down), ``p``
is ``[mount] position_m`` in the body frame. ``d' = H (..)' + R_nb (w x p)``,
``d'' = H (..)'' + R_nb (w' x p + w x (w x p))``. For a target at infinity ``u`` is a
direction and ``d`` does not matter. 4 m of heave moves a satellite at 400 km by
``4 cos(el)/4e5`` rad, 2.06 arcsec at the horizon.

Demand (:func:`reference_demand`)
---------------------------------
The motor torque an axis needs to follow the reference, with signs (so the ship-motion
torque of :mod:`seadrive.disturbances` and the reference acceleration partly cancel: under
pure yaw an earth-fixed target needs no inertial torque at all): azimuth
``d/dt(J_az(el) (az' + u_az.w)) + friction(az')``, elevation
``J_el (el'' + u_el.w' - az' h.w) + friction(el')`` (``u_el`` turns with azimuth, ``h``
the horizontal line of sight), each ``|.|`` plus ``|imbalance|`` (either sign) and the wind
bound. Friction is the Stribeck curve with the ``[loads]`` levels and the azimuth
non-uniformity table. Products of inertia and gyroscopic cross-couplings are neglected, as
in the paper. A target is trackable where both axes stay within ``[drive]``
``torque_max_nm`` and ``speed_max_deg_s`` and it never enters the keyhole.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import Design, DesignError, Mount
from .ship import ShipMotion, ShipState, body_rates, from_design
from .targets import FixedTarget, SatelliteTarget, StarTarget, TargetTrack

__all__ = [
    "KEYHOLE_EPS",
    "los_vector",
    "attitude_matrix",
    "mount_rotation",
    "earth_to_deck",
    "deck_to_earth",
    "angle_rates",
    "unwrap_azimuth",
    "frame_series",
    "mount_displacement",
    "Reference",
    "reference",
    "Demand",
    "reference_demand",
    "highest_trackable",
    "reference_axes_study",
    "target_demand",
    "demand_figures",
    "demand_summary",
]

#: keyhole cone half-angle (rad) inside which the azimuth is held and h^2 clamped
KEYHOLE_EPS = 1e-9
_CHUNK_ELEMS = 1 << 15  # samples x points per chunk of the grid engine (fits in L2)


# --------------------------------------------------------------------------------------
# rotations
# --------------------------------------------------------------------------------------
def los_vector(az: ArrayLike, el: ArrayLike) -> NDArray[np.float64]:
    """Unit line of sight ``(cos el cos az, cos el sin az, -sin el)``, shape ``(3, ...)``.

    Works for the earth frame (az from north) and the mount frame (az from the bow/encoder
    zero) alike: both are x-y-z(down) frames.
    """
    az, el = np.broadcast_arrays(np.asarray(az, float), np.asarray(el, float))
    ce = np.cos(el)
    return np.stack([ce * np.cos(az), ce * np.sin(az), -np.sin(el)])


def attitude_matrix(euler: ArrayLike, heading: float = 0.0) -> NDArray[np.float64]:
    """``R_nb = Rz(heading + yaw) Ry(pitch) Rx(roll)``, shape ``(n, 3, 3)`` (body -> NED).

    Parameters
    ----------
    euler
        ``(3, n)`` roll, pitch, yaw about the mean heading (rad).
    heading
        Mean heading (rad), from north towards east.
    """
    e = np.asarray(euler, float)
    ph, th, ps = e[0], e[1], e[2] + heading
    cf, sf, ct, st, cp, sp = np.cos(ph), np.sin(ph), np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
    # stored component-major ((3, 3, n) contiguous, seen as (n, 3, 3)): every element write
    # below, and the products of the frame series, run over contiguous samples (5x faster)
    r = np.moveaxis(np.empty((3, 3) + ph.shape), (0, 1), (-2, -1))
    r[..., 0, 0] = cp * ct
    r[..., 0, 1] = cp * st * sf - sp * cf
    r[..., 0, 2] = cp * st * cf + sp * sf
    r[..., 1, 0] = sp * ct
    r[..., 1, 1] = sp * st * sf + cp * cf
    r[..., 1, 2] = sp * st * cf - cp * sf
    r[..., 2, 0] = -st
    r[..., 2, 1] = ct * sf
    r[..., 2, 2] = ct * cf
    return r


def mount_rotation(mount: Mount | None) -> NDArray[np.float64]:
    """``R_bm`` (3, 3): mount -> body, from ``tilt_deg``, ``tilt_azimuth_deg``, ``azimuth_offset_deg``."""
    if mount is None:
        return np.eye(3)
    from .disturbances import _tilt_rotation

    off = math.radians(mount.azimuth_offset_deg)
    rz = np.array([[math.cos(off), -math.sin(off), 0.0], [math.sin(off), math.cos(off), 0.0], [0.0, 0.0, 1.0]])
    return _tilt_rotation(math.radians(mount.tilt_deg), math.radians(mount.tilt_azimuth_deg)) @ rz


def _component_major(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a`` ``(n, 3, 3)`` as an ``(n, 3, 3)`` view of ``(3, 3, n)`` contiguous storage (a copy
    unless it is stored so already)."""
    return np.moveaxis(np.ascontiguousarray(np.moveaxis(a, 0, -1)), -1, 0)


def _cross_rows(w: NDArray[np.float64], a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``[w]x @ a`` for ``w`` ``(3, n)`` and ``a`` ``(n, 3, 3)``: each column of ``a`` crossed by
    ``w``. Computed and returned component-major (see :func:`_component_major`)."""
    w0, w1, w2 = w
    at = np.moveaxis(a, 0, -1)  # (3, 3, n): at[i, j] = a[:, i, j]
    out = np.empty(at.shape)
    np.subtract(w1 * at[2], w2 * at[1], out=out[0])
    np.subtract(w2 * at[0], w0 * at[2], out=out[1])
    np.subtract(w0 * at[1], w1 * at[0], out=out[2])
    return np.moveaxis(out, -1, 0)


def frame_series(
    euler: ArrayLike,
    euler_rate: ArrayLike,
    euler_accel: ArrayLike,
    heading: float = 0.0,
    mount: Mount | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``C = R_bm^T R_nb^T`` (NED -> mount) and its analytic first and second time derivatives.

    Returns
    -------
    c, dc, ddc
        ``(n, 3, 3)`` each: ``C``, ``C' = R_bm^T (-[w]x) R_nb^T``,
        ``C'' = R_bm^T (-[w']x + [w]x[w]x) R_nb^T`` with the body rate ``w`` and its
        derivative from the Euler angles and their analytic rates.
    """
    e = np.asarray(euler, float)
    rt = _component_major(np.swapaxes(attitude_matrix(e, heading), -1, -2))  # NED -> body
    w, dw = body_rates(e, np.asarray(euler_rate, float), np.asarray(euler_accel, float))
    wrt = _cross_rows(w, rt)
    dc = -wrt
    ddc = _cross_rows(w, wrt) - _cross_rows(dw, rt)
    c = rt
    bmt = mount_rotation(mount).T
    if not np.array_equal(bmt, np.eye(3)):
        c, dc, ddc = (np.einsum("ik,nkj->nij", bmt, x) for x in (c, dc, ddc))
    return c, dc, ddc


# --------------------------------------------------------------------------------------
# angles and their derivatives from a vector and its derivatives
# --------------------------------------------------------------------------------------
def angle_rates(
    v: NDArray[np.float64], v1: NDArray[np.float64], v2: NDArray[np.float64], *, angles: bool = True
) -> tuple[Any, ...]:
    """Azimuth/elevation of ``v`` (x-y-z-down frame) and their first two time derivatives.

    Parameters
    ----------
    v, v1, v2
        ``(3, ...)``: vector and its first and second time derivatives (any length unit).
    angles
        Also return the (wrapped) angles; otherwise ``az`` and ``el`` are ``None``.

    Returns
    -------
    az, el, az_rate, el_rate, az_accel, el_accel, keyhole
        rad, rad/s, rad/s^2 (``az`` wrapped to (-pi, pi]); ``keyhole`` flags samples within
        :data:`KEYHOLE_EPS` of the frame's zenith/nadir (``h^2`` clamped there, see the module doc).
    """
    x, y, z = v[0], v[1], v[2]
    x1, y1, z1 = v1[0], v1[1], v1[2]
    x2, y2, z2 = v2[0], v2[1], v2[2]
    h2 = x * x + y * y
    rho2 = h2 + z * z
    rho2 = np.maximum(rho2, np.finfo(float).tiny)
    floor = (KEYHOLE_EPS * KEYHOLE_EPS) * rho2
    key = h2 < floor
    h2c = np.maximum(h2, floor)
    h = np.sqrt(h2c)
    hh1 = x * x1 + y * y1  # h h'
    az1 = (x * y1 - y * x1) / h2c
    az2 = (x * y2 - y * x2) / h2c - 2.0 * az1 * hh1 / h2c
    h1 = hh1 / h
    s, s1, s2 = -z, -z1, -z2
    el1 = (h * s1 - s * h1) / rho2
    hdd = (x1 * x1 + y1 * y1 + x * x2 + y * y2 - h1 * h1) / h
    el2 = (h * s2 - s * hdd) / rho2 - 2.0 * el1 * (hh1 + s * s1) / rho2
    if not angles:
        return None, None, az1, el1, az2, el2, key
    az = np.arctan2(y, x)
    el = np.arctan2(s, np.sqrt(h2))
    return az, el, az1, el1, az2, el2, key


def unwrap_azimuth(az: NDArray[np.float64], keyhole: NDArray[np.bool_] | None = None, *, positive: bool = False) -> NDArray[np.float64]:
    """Unwrap azimuth along the last axis, holding it through keyhole samples.

    The first sample is wrapped to (-pi, pi] (``positive=False``, deck) or [0, 2 pi)
    (``positive=True``, earth).
    """
    a = np.array(az, dtype=float, copy=True)
    if keyhole is not None and np.any(keyhole):
        n = a.shape[-1]
        idx = np.where(keyhole, 0, np.arange(n))
        idx = np.maximum.accumulate(idx, axis=-1)
        lead = np.cumsum(~keyhole, axis=-1) == 0  # before the first defined sample
        a = np.take_along_axis(a, idx, axis=-1)
        a[lead] = 0.0
    a = np.unwrap(a, axis=-1)
    first = a[..., :1]
    if positive:
        shift = np.mod(first, 2 * np.pi) - first
    else:
        shift = (np.pi - np.mod(np.pi - first, 2 * np.pi)) - first
    return a + shift


# --------------------------------------------------------------------------------------
# earth <-> deck (angles only)
# --------------------------------------------------------------------------------------
def _rt_apply(euler: NDArray[np.float64], heading: float, v: NDArray[np.float64], inverse: bool) -> NDArray[np.float64]:
    """``R_nb^T v`` (``inverse=True``: NED -> body) or ``R_nb v`` via the three elementary rotations."""
    ph, th, ps = euler[0], euler[1], euler[2] + heading
    x, y, z = v[0], v[1], v[2]
    if inverse:
        c, s = np.cos(ps), np.sin(ps)
        x, y = c * x + s * y, -s * x + c * y
        c, s = np.cos(th), np.sin(th)
        x, z = c * x - s * z, s * x + c * z
        c, s = np.cos(ph), np.sin(ph)
        y, z = c * y + s * z, -s * y + c * z
    else:
        c, s = np.cos(ph), np.sin(ph)
        y, z = c * y - s * z, s * y + c * z
        c, s = np.cos(th), np.sin(th)
        x, z = c * x + s * z, -s * x + c * z
        c, s = np.cos(ps), np.sin(ps)
        x, y = c * x - s * y, s * x + c * y
    return np.stack(np.broadcast_arrays(x, y, z))


def earth_to_deck(
    az_e: ArrayLike, el_e: ArrayLike, euler: ArrayLike, mount: Mount | None = None, *, heading: float = 0.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Earth azimuth/elevation -> mount (deck) azimuth/elevation for a time series.

    Parameters
    ----------
    az_e, el_e
        Earth azimuth from north towards east and elevation above the horizon (rad),
        broadcastable against ``euler[0]`` (shape ``(n,)`` or scalars).
    euler
        ``(3, n)`` roll, pitch, yaw about the mean heading (rad), as ``ShipState.euler``;
        ``(3,)`` for a single attitude (then ``az_e``, ``el_e`` may be any shape).
    mount
        ``[mount]`` section for tilt / azimuth offset; ``None`` = ideal mount.
    heading
        Mean heading (rad) added to the yaw.

    Returns
    -------
    az_d, el_d
        Mount azimuth (from the bow/encoder zero towards starboard; unwrapped along the
        last axis, first sample in (-pi, pi], held through the keyhole) and elevation above
        the azimuth table (rad).
    """
    e = np.asarray(euler, float)
    if e.ndim == 1:  # one sample
        az, el = earth_to_deck(np.asarray(az_e, float)[..., None], np.asarray(el_e, float)[..., None], e[:, None], mount, heading=heading)
        return az[..., 0], el[..., 0]
    u = los_vector(az_e, el_e)
    b = _rt_apply(e, heading, u, True)
    m = np.einsum("ji,j...->i...", mount_rotation(mount), b)
    h2 = m[0] ** 2 + m[1] ** 2
    key = h2 < KEYHOLE_EPS**2 * np.sum(m * m, axis=0)
    az = unwrap_azimuth(np.arctan2(m[1], m[0]), key)
    return az, np.arctan2(-m[2], np.sqrt(h2))


def deck_to_earth(
    az_d: ArrayLike, el_d: ArrayLike, euler: ArrayLike, mount: Mount | None = None, *, heading: float = 0.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mount (deck) azimuth/elevation -> earth azimuth/elevation; the inverse of :func:`earth_to_deck`.

    Used by the simulator to turn the *achieved* axis angles into an earth-frame line of
    sight. Arguments as :func:`earth_to_deck` (``euler`` is the attitude to use: true or
    measured). Returns earth azimuth (from north; unwrapped, first sample in [0, 2 pi)) and
    elevation (rad).
    """
    e = np.asarray(euler, float)
    if e.ndim == 1:  # one sample
        az, el = deck_to_earth(np.asarray(az_d, float)[..., None], np.asarray(el_d, float)[..., None], e[:, None], mount, heading=heading)
        return az[..., 0], el[..., 0]
    m = los_vector(az_d, el_d)
    b = np.einsum("ij,j...->i...", mount_rotation(mount), m)
    n = _rt_apply(e, heading, b, False)
    h2 = n[0] ** 2 + n[1] ** 2
    key = h2 < KEYHOLE_EPS**2 * np.sum(n * n, axis=0)
    az = unwrap_azimuth(np.arctan2(n[1], n[0]), key, positive=True)
    return az, np.arctan2(-n[2], np.sqrt(h2))


# --------------------------------------------------------------------------------------
# translations and lever arm
# --------------------------------------------------------------------------------------
def mount_displacement(
    state: ShipState, mount: Mount | None, heading: float = 0.0, euler: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The mount's displacement from the ship's mean position, NED (m, m/s, m/s^2), ``(3, n)`` each.

    ``d = H(heading) (surge, sway, heave) + R_nb p`` with ``p = [mount] position_m``;
    see the module doc. ``euler`` overrides the attitude (e.g. measured).
    """
    e = state.euler if euler is None else np.asarray(euler, float)
    ch, sh = math.cos(heading), math.sin(heading)

    def hrot(v: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.stack([ch * v[0] - sh * v[1], sh * v[0] + ch * v[1], v[2]])

    d, d1, d2 = hrot(state.position), hrot(state.velocity), hrot(state.acceleration)
    p = np.zeros(3) if mount is None else np.asarray(mount.position_m, float)
    if np.any(p != 0):
        w, dw = body_rates(e, state.euler_rate, state.euler_accel)
        pp = np.repeat(p[:, None], e.shape[1], axis=1)
        wp = np.cross(w, pp, axis=0)
        a_b = np.cross(dw, pp, axis=0) + np.cross(w, wp, axis=0)
        d = d + _rt_apply(e, heading, pp, False)
        d1 = d1 + _rt_apply(e, heading, wp, False)
        d2 = d2 + _rt_apply(e, heading, a_b, False)
    return d, d1, d2


# --------------------------------------------------------------------------------------
# the reference for one target
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Reference:
    """Deck-frame axis commands for one target (mount frame; rad, rad/s, rad/s^2; shape ``(n,)``).

    ``az`` is unwrapped (first sample in (-pi, pi]) and held through keyhole samples
    (flagged in ``keyhole``). ``target`` is the earth-frame line of sight it came from,
    ``ship`` the (true) ship state, ``euler`` the attitude actually used (true or measured).
    """

    t: NDArray[np.float64]
    az: NDArray[np.float64]
    el: NDArray[np.float64]
    az_rate: NDArray[np.float64]
    el_rate: NDArray[np.float64]
    az_accel: NDArray[np.float64]
    el_accel: NDArray[np.float64]
    target: TargetTrack
    ship: ShipState
    euler: NDArray[np.float64]
    keyhole: NDArray[np.bool_] = field(repr=False, default_factory=lambda: np.zeros(0, bool))
    los: NDArray[np.float64] = field(repr=False, default_factory=lambda: np.zeros((3, 0)))
    los_rate: NDArray[np.float64] = field(repr=False, default_factory=lambda: np.zeros((3, 0)))
    los_accel: NDArray[np.float64] = field(repr=False, default_factory=lambda: np.zeros((3, 0)))

    def plot(self, *, title: str = "", limits: dict[str, float] | None = None):  # noqa: ANN201 (Figure)
        """Axis angles, rates and accelerations against time; ``limits`` draws drive limits.

        ``limits`` keys: ``az_rate``, ``el_rate`` (rad/s), ``az_accel``, ``el_accel``
        (rad/s^2, e.g. torque limit / inertia).
        """
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        lim = limits or {}
        fig, axs = plt.subplots(3, 1, figsize=(8.0, 8.0), sharex=True)
        d = np.rad2deg
        axs[0].plot(self.t, d(self.az), label="azimuth (from bow)")
        axs[0].plot(self.t, d(self.el), label="elevation (above deck)")
        e_az, e_el = self.target.angles()[:2]
        axs[0].plot(self.t, d(e_el), "k--", lw=0.8, label="target elevation (earth)")
        axs[0].set_ylabel("angle (deg)")
        axs[1].plot(self.t, d(self.az_rate), label="azimuth rate")
        axs[1].plot(self.t, d(self.el_rate), label="elevation rate")
        axs[1].set_ylabel("rate (deg/s)")
        axs[2].plot(self.t, self.az_accel, label="azimuth acceleration")
        axs[2].plot(self.t, self.el_accel, label="elevation acceleration")
        axs[2].set_ylabel("acceleration (rad/s²)")
        axs[2].set_xlabel("time (s)")
        for key, ax, conv in (("az_rate", axs[1], d), ("el_rate", axs[1], d), ("az_accel", axs[2], float), ("el_accel", axs[2], float)):
            if key in lim:
                v = conv(lim[key])
                c = "C0" if key.startswith("az") else "C1"
                ax.axhline(v, color=c, ls=":", lw=1)
                what = " (torque max / J)" if key.endswith("accel") else ""
                ax.axhline(-v, color=c, ls=":", lw=1, label=f"{key.replace('_', ' ')} limit{what}")
        for ax in axs:
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8, loc="upper right")
        axs[0].set_title(title or f"Deck-frame reference: {self.target.name}")
        fig.tight_layout()
        return fig


def _motion(design: Design, motion: ShipMotion | None) -> ShipMotion:
    """``motion``, or the design's own: :func:`seadrive.sea.ship_motion` (``[ship]`` harmonics,
    or one realisation of the ``[sea]``)."""
    if motion is not None:
        return motion
    from .sea import ship_motion

    return ship_motion(design)


def _check_euler(euler: ArrayLike, n: int) -> NDArray[np.float64]:
    e = np.asarray(euler, float)
    if e.shape != (3, n):
        raise DesignError(f"euler: expected shape (3, {n}) (roll, pitch, yaw rad), got {e.shape}")
    if not np.all(np.isfinite(e)):
        raise DesignError("euler: expected finite angles (rad), got NaN or inf")
    return e


def reference(
    design: Design,
    target: FixedTarget | StarTarget | SatelliteTarget | TargetTrack | None,
    t: ArrayLike,
    euler: ArrayLike | None = None,
    *,
    motion: ShipMotion | None = None,
    frames: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> Reference:
    """Deck-frame axis reference (angles, analytic rates and accelerations) for one target.

    Parameters
    ----------
    design
        Gives ``[mount]`` (tilt, offset, position) and ``[ship]`` (motions, heading, voyage).
    target
        A target of :mod:`seadrive.targets` (tracked on ``t``), an already computed
        :class:`~seadrive.targets.TargetTrack` on the same ``t``, or ``None`` for the
        design's ``[target]``.
    t
        Time (s after the target's epoch), shape ``(n,)``.
    euler
        ``(3, n)`` attitude to use instead of the true one, e.g. a *measured* (noisy,
        biased) roll, pitch, yaw about the mean heading (rad). It changes the angles (and
        the conversion of rates to the body frame); the Euler *rates and accelerations*
        stay those of the true motion, since a measured attitude has no analytic
        derivative. Translations (heave, surge, sway) are the true ones.
    motion
        Ship motion to use instead of the design's own (:func:`seadrive.sea.ship_motion`:
        the ``[ship]`` harmonics, or one realisation of its ``[sea]``).
    frames
        :func:`frame_series` of this ``t`` and attitude when already computed: it does not
        depend on the target (the simulator reuses it for every target of one sea).

    Returns
    -------
    Reference
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise DesignError(f"t: expected a 1-D time vector (s), got shape {t.shape}")
    motion = _motion(design, motion)
    state = motion.sample(t)
    if target is None:
        from .targets import from_design as target_from_design

        target = target_from_design(design)[0]
    track = target if isinstance(target, TargetTrack) else target.track(t, design.ship)
    if track.t.shape != t.shape:
        raise DesignError(f"target track has {track.t.size} samples but t has {t.size}")
    att = state.euler if euler is None else _check_euler(euler, t.size)
    heading = math.radians(design.ship.heading_deg)
    if frames is None:
        frames = frame_series(att, state.euler_rate, state.euler_accel, heading, design.mount)
    c, dc, ddc = frames
    u, u1, u2 = track.los, track.los_rate, track.los_accel
    if track.finite:
        d, d1, d2 = mount_displacement(state, design.mount, heading, att)
        u, u1, u2 = u - d, u1 - d1, u2 - d2
    v = np.einsum("nij,jn->in", c, u)
    v1 = np.einsum("nij,jn->in", dc, u) + np.einsum("nij,jn->in", c, u1)
    v2 = np.einsum("nij,jn->in", ddc, u) + 2 * np.einsum("nij,jn->in", dc, u1) + np.einsum("nij,jn->in", c, u2)
    az, el, a1, e1, a2, e2, key = angle_rates(v, v1, v2)
    return Reference(
        t=t,
        az=unwrap_azimuth(az, key),
        el=el,
        az_rate=a1,
        el_rate=e1,
        az_accel=a2,
        el_accel=e2,
        target=track,
        ship=state,
        euler=att,
        keyhole=key,
        los=v,
        los_rate=v1,
        los_accel=v2,
    )


# --------------------------------------------------------------------------------------
# the grid engine: many fixed targets at once
# --------------------------------------------------------------------------------------
def _grid_los(az_e: ArrayLike, el_e: ArrayLike) -> NDArray[np.float64]:
    return los_vector(np.ravel(az_e), np.ravel(el_e))  # (3, P)


def _chunks(n_t: int, n_p: int) -> list[slice]:
    step = max(64, _CHUNK_ELEMS // max(n_p, 1))
    return [slice(i, min(i + step, n_t)) for i in range(0, n_t, step)]


def _apply_chunk(m: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
    """``m[k] @ w`` for a chunk of time samples, components first: ``(3, nc, P)``."""
    nc = m.shape[0]
    mt = np.ascontiguousarray(m.transpose(1, 0, 2)).reshape(3 * nc, 3)
    return (mt @ w).reshape(3, nc, w.shape[1])


@dataclass(frozen=True)
class _Frames:
    """What the grid engine needs from the ship per time sample (mount frame)."""

    c: NDArray[np.float64]  # (n, 3, 3) NED -> mount
    dc: NDArray[np.float64]
    ddc: NDArray[np.float64]
    w: NDArray[np.float64]  # (3, n) body angular velocity, mount axes
    dw: NDArray[np.float64]  # (3, n) body angular acceleration, mount axes
    g: NDArray[np.float64]  # (3, n) gravity direction (NED down), mount axes


def _frames_at(design: Design, motion: ShipMotion, t: NDArray[np.float64]) -> _Frames:
    state = motion.sample(t)
    heading = math.radians(design.ship.heading_deg)
    c, dc, ddc = frame_series(state.euler, state.euler_rate, state.euler_accel, heading, design.mount)
    w, dw = state.body_rates()
    bmt = mount_rotation(design.mount).T
    return _Frames(c, dc, ddc, bmt @ w, bmt @ dw, np.ascontiguousarray(c[:, :, 2].T))


class _FrameCache:
    """Frames on the study's time samples, computed on demand and kept (13 MB for 60001 samples):
    the coarse pass, the windows and every bisection step of the trackable search share them."""

    def __init__(self, design: Design, motion: ShipMotion, t: NDArray[np.float64]):
        n = t.size
        self.design, self.motion, self.t = design, motion, t
        self.done = np.zeros(n, bool)
        self.c = np.empty((n, 3, 3))
        self.dc = np.empty((n, 3, 3))
        self.ddc = np.empty((n, 3, 3))
        self.w = np.empty((3, n))
        self.dw = np.empty((3, n))
        self.g = np.empty((3, n))
        self.k = _stride(motion, float(t[1] - t[0]) if n > 1 else 1.0, n)

    def at(self, idx: NDArray[np.int64]) -> _Frames:
        """The frames at sample indices ``idx`` (1-D)."""
        need = np.unique(idx[~self.done[idx]])
        if need.size:
            f = _frames_at(self.design, self.motion, self.t[need])
            self.c[need], self.dc[need], self.ddc[need] = f.c, f.dc, f.ddc
            self.w[:, need], self.dw[:, need], self.g[:, need] = f.w, f.dw, f.g
            self.done[need] = True
        return _Frames(self.c[idx], self.dc[idx], self.ddc[idx], self.w[:, idx], self.dw[:, idx], self.g[:, idx])


@dataclass(frozen=True)
class _Axis:
    """Loads of one axis as the engine uses them (N m, rad/s)."""

    dry: float
    static: float
    viscous: float
    stribeck: float
    table_deg: tuple[float, ...]
    table_factor: tuple[float, ...]
    imbalance: float
    wind: float


def _axis(loads: Any) -> _Axis:
    return _Axis(
        loads.dry_friction_nm,
        loads.static_nm,
        loads.viscous_nm_s_rad,
        math.radians(loads.stribeck_speed_deg_s),
        tuple(loads.nonuniformity_deg),
        tuple(loads.nonuniformity_factor),
        loads.imbalance_nm,
        loads.wind_amplitude_nm,
    )


def _friction(tau: NDArray[np.float64], rate: NDArray[np.float64], ax: _Axis, angle: Any) -> NDArray[np.float64]:
    """Add the torque the motor must supply against friction: Stribeck curve with the sign of the rate."""
    if ax.dry == 0.0 and ax.static == 0.0 and ax.viscous == 0.0:
        return tau
    if ax.table_deg:
        from .disturbances import friction_factor

        fac = friction_factor(angle(), ax.table_deg, ax.table_factor)
    else:
        fac = 1.0
    tau = tau + np.copysign(ax.dry * fac, rate) + ax.viscous * rate
    if ax.static > ax.dry:
        near = np.abs(rate) < 6.0 * ax.stribeck  # elsewhere exp(-36) < 3e-16
        if np.any(near):
            r = rate[near]
            f = fac[near] if np.ndim(fac) else fac
            tau[near] += np.copysign((ax.static - ax.dry) * f * np.exp(-((r / ax.stribeck) ** 2)), r)
    return tau


def _core(
    v: NDArray[np.float64],
    v1: NDArray[np.float64],
    v2: NDArray[np.float64],
    fw: NDArray[np.float64],
    fdw: NDArray[np.float64],
    g: NDArray[np.float64],
    design: Design,
) -> tuple[list[NDArray[np.float64]], NDArray[np.bool_], tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Per-sample |az'|, |az''|, |tau_az|, |el'|, |el''|, |tau_el| for unit lines of sight ``v``.

    ``v, v1, v2`` are ``(3, ...)`` (mount frame, ``|v| = 1`` so ``rho = 1`` and
    ``h h' + s s' = 0``); ``fw, fdw, g`` are the mount-frame body rate, acceleration and
    gravity direction, broadcastable. Torques as in :func:`reference_demand` (without wind).
    Also returns the keyhole flags and the signed rates ``(az', el')``.
    """
    mt = design.mount
    j0, j90, jel = mt.azimuth.inertia_el0, mt.azimuth.j90, mt.elevation.inertia
    la, le = _axis(design.loads.azimuth), _axis(design.loads.elevation)
    x, y, z = v[0], v[1], v[2]
    x1, y1, z1 = v1[0], v1[1], v1[2]
    x2, y2, z2 = v2[0], v2[1], v2[2]
    eps2 = KEYHOLE_EPS * KEYHOLE_EPS
    h2 = x * x + y * y
    key = h2 < eps2
    h2c = np.maximum(h2, eps2)
    inv = 1.0 / h2c
    ih = np.sqrt(inv)  # 1/h
    h = h2c * ih
    hh1 = x * x1 + y * y1  # h h'
    a1 = (x * y1 - y * x1) * inv
    a2 = (x * y2 - y * x2 - 2.0 * a1 * hh1) * inv
    e1 = (z * hh1 - h2c * z1) * ih  # (h s' - s h') with s = -z, rho = 1
    h1 = hh1 * ih
    e2 = z * ((x1 * x1 + y1 * y1 + x * x2 + y * y2 - h1 * h1) * ih) - h * z2  # h s'' - s h''
    # azimuth: d/dt(J_az(el) (az' + u_az.w)), J_az = J0 - (J0 - J90) sin^2 el, sin el = -z
    dj = j0 - j90
    tau = (j0 - dj * z * z) * (a2 + fdw[2]) + (2.0 * dj) * z * h * e1 * (a1 + fw[2])
    tau = np.abs(_friction(tau, a1, la, lambda: np.arctan2(y, x)))
    if la.imbalance:
        tau = tau + la.imbalance * np.hypot(g[0], g[1])  # F_g l sin(beta), beta = axis from vertical
    t_az = tau
    # elevation: J_el (el'' + u_el.w' - az' h.w), u_el = (-sin az, cos az, 0), h = (cos az, sin az, 0)
    tau = jel * (e2 + ((x * fdw[1] - y * fdw[0]) - a1 * (x * fw[0] + y * fw[1])) * ih)
    tau = np.abs(_friction(tau, e1, le, lambda: np.arctan2(-z, h)))
    if le.imbalance:
        tau = tau + le.imbalance * np.abs(z * (g[0] * x + g[1] * y) * ih - g[2] * h)
    return [np.abs(a1), np.abs(a2), t_az, np.abs(e1), np.abs(e2), tau], key, (a1, e1)


def _eval_at(
    design: Design, cache: _FrameCache, w: NDArray[np.float64], ti: NDArray[np.int64], pi: NDArray[np.int64]
) -> tuple[list[NDArray[np.float64]], NDArray[np.bool_]]:
    """:func:`_core` at the (time index, point index) pairs ``(ti, pi)``."""
    uniq, inv = np.unique(ti, return_inverse=True)  # windows of nearby points share samples
    fw = cache.at(uniq)
    wp = w[:, pi]
    v = np.einsum("nij,jn->in", fw.c[inv], wp)
    v1 = np.einsum("nij,jn->in", fw.dc[inv], wp)
    v2 = np.einsum("nij,jn->in", fw.ddc[inv], wp)
    vals, key, _ = _core(v, v1, v2, fw.w[:, inv], fw.dw[:, inv], fw.g[:, inv], design)
    return vals, key


_QUANT = ("az_rate", "az_accel", "az_torque", "el_rate", "el_accel", "el_torque")


def _stride(motion: ShipMotion, dt: float, n_t: int) -> int:
    """Coarse-pass stride: about 1/500 of the shortest rotational period, in samples (1..64)."""
    rots = getattr(motion, "rotations", None)
    if rots is None:  # a motion given as samples only: no coarse pass
        return 1
    om = [m.omega for m in rots if m.omega.size]
    if not om or not np.any(np.concatenate(om) > 0):
        return max(1, min(64, n_t - 1))
    t_min = 2 * math.pi / float(np.max(np.concatenate(om)))
    return max(1, min(64, int(t_min / 500.0 / dt)))


def _demand_points(design: Design, cache: _FrameCache, az_e: ArrayLike, el_e: ArrayLike) -> dict[str, NDArray[np.float64]]:
    """Maxima over the samples ``t`` of the six demand quantities for fixed targets (P points).

    Two passes, both exact evaluations of the analytic signals: a coarse pass every
    ``k`` samples (:func:`_stride`, ~1/500 of the shortest ship period, at most 64) finds, per point and
    quantity, the sample of the largest value; a fine pass evaluates every sample within
    ``k`` of it. The result is the maximum over all samples of ``t`` unless two separate
    peaks lie within the coarse pass' sampling error of each other (then it is within
    that error, ~1e-5 relative). A test checks it against the brute-force per-sample maxima.
    """
    w = _grid_los(az_e, el_e)
    p = w.shape[1]
    n_t = cache.t.size
    k = cache.k
    ic = np.arange(0, n_t, k)
    if ic[-1] != n_t - 1:
        ic = np.append(ic, n_t - 1)
    fr = cache.at(ic)
    best = np.zeros((6, p))
    arg = np.zeros((6, p), dtype=np.int64)
    keyhole = np.zeros(p, bool)
    cross: list[list[NDArray[np.int64]]] = [[], []]  # (coarse index, point) of rate sign changes, az / el
    prev = [None, None]
    for sl in _chunks(ic.size, p):
        v = _apply_chunk(fr.c[sl], w)
        v1 = _apply_chunk(fr.dc[sl], w)
        v2 = _apply_chunk(fr.ddc[sl], w)
        vals, key, rates = _core(v, v1, v2, fr.w[:, sl, None], fr.dw[:, sl, None], fr.g[:, sl, None], design)
        keyhole |= key.any(axis=0)
        for q, a in enumerate(vals):
            i = np.argmax(a, axis=0)
            m = a[i, np.arange(p)]
            better = m > best[q]
            best[q] = np.where(better, m, best[q])
            arg[q] = np.where(better, ic[sl][i], arg[q])
        if k > 1:
            for r in range(2):
                sg = np.signbit(rates[r])
                if prev[r] is not None:
                    sg_all = np.concatenate([prev[r][None], sg])
                    i0 = sl.start - 1
                else:
                    sg_all, i0 = sg, sl.start
                ii, pp = np.nonzero(sg_all[1:] != sg_all[:-1])
                if ii.size:
                    cross[r].append(np.stack([ii + i0, pp]))
                prev[r] = sg[-1]
    if k > 1:
        # around the coarse maximum of each quantity
        off = np.arange(-(k - 1), k)
        idx = np.clip(arg[:, :, None] + off, 0, n_t - 1)  # (6, P, 2k-1)
        pts = np.broadcast_to(np.arange(p)[None, :, None], idx.shape)
        vals, key = _eval_at(design, cache, w, idx.reshape(-1), pts.reshape(-1))
        keyhole |= key.reshape(idx.shape).any(axis=(0, 2))
        for q, a in enumerate(vals):
            best[q] = np.maximum(best[q], a.reshape(idx.shape)[q].max(axis=1))
        # friction switches sign with the rate: the torque jumps there, so every coarse
        # interval in which the rate changes sign is evaluated at every sample
        for r, q in ((0, 2), (1, 5)):
            if not cross[r]:
                continue
            cp = np.concatenate(cross[r], axis=1)
            start = ic[cp[0]]
            idx = np.minimum(start[:, None] + np.arange(k + 1), n_t - 1)
            pts = np.broadcast_to(cp[1][:, None], idx.shape)
            vals, key = _eval_at(design, cache, w, idx.reshape(-1), pts.reshape(-1))
            keyhole |= np.bincount(pts.reshape(-1), weights=key, minlength=p) > 0
            np.maximum.at(best[q], cp[1], vals[q].reshape(idx.shape).max(axis=1))
    out = {name: best[q] for q, name in enumerate(_QUANT)}
    out["az_torque"] = out["az_torque"] + design.loads.azimuth.wind_amplitude_nm
    out["el_torque"] = out["el_torque"] + design.loads.elevation.wind_amplitude_nm
    out["keyhole"] = keyhole
    return out


def _study_time(design: Design) -> NDArray[np.float64]:
    st = design.require("study")
    n_t = int(round(st.duration_s / st.dt_s)) + 1
    return np.arange(n_t) * st.dt_s


def _feasible(design: Design, d: dict[str, NDArray[np.float64]]) -> NDArray[np.bool_]:
    dr = design.require("drive")
    da, de = dr.azimuth, dr.elevation
    return (
        (d["az_rate"] <= da.speed_max)
        & (d["az_torque"] <= da.torque_max_nm)
        & (d["el_rate"] <= de.speed_max)
        & (d["el_torque"] <= de.torque_max_nm)
        & ~d["keyhole"].astype(bool)
    )


@dataclass(frozen=True)
class Demand:
    """What the reference demands of the drives over the ``[study]`` grid, arrays ``[el][az]``.

    Rates (rad/s), accelerations (rad/s^2) and motor torques (N m) are maxima of absolute
    values over the run. ``trackable`` is true where both axes stay within ``[drive]``
    ``speed_max_deg_s`` and ``torque_max_nm`` (and the target never enters the keyhole).
    ``highest_el_deg[j]`` is the highest elevation (deg, refined to ``0.01 deg`` above the
    grid) up to which azimuth ``az_deg[j]`` stays trackable from the lowest grid elevation,
    ``None`` when not even that is; ``limited_by`` names what fails just above it.
    """

    az_deg: NDArray[np.float64]
    el_deg: NDArray[np.float64]
    az_rate: NDArray[np.float64]
    az_accel: NDArray[np.float64]
    az_torque: NDArray[np.float64]
    el_rate: NDArray[np.float64]
    el_accel: NDArray[np.float64]
    el_torque: NDArray[np.float64]
    keyhole: NDArray[np.bool_]
    trackable: NDArray[np.bool_]
    limits: dict[str, float]
    azimuth_of: str = "line_of_sight"
    highest_el_deg: list[float | None] = field(default_factory=list)
    limited_by: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        """The ``reference.json`` document (its shape is a contract)."""

        def m(a: NDArray[np.float64], scale: float = 1.0) -> list[list[float]]:
            return [[float(x) * scale for x in row] for row in a]

        r2d = 180.0 / math.pi
        return {
            "grid": {"az_deg": [float(a) for a in self.az_deg], "el_deg": [float(e) for e in self.el_deg]},
            "azimuth": {
                "rate_max_deg_s": m(self.az_rate, r2d),
                "accel_max_rad_s2": m(self.az_accel),
                "torque_max_nm": m(self.az_torque),
            },
            "elevation": {
                "rate_max_deg_s": m(self.el_rate, r2d),
                "accel_max_rad_s2": m(self.el_accel),
                "torque_max_nm": m(self.el_torque),
            },
            "trackable": [[bool(x) for x in row] for row in self.trackable],
        }


def reference_demand(design: Design, motion: ShipMotion | None = None, *, limit: bool = True) -> Demand:
    """Reference rate, acceleration and motor-torque demand over the ``[study]`` grid.

    Every grid point is a fixed earth-frame target (:func:`seadrive.targets.grid_targets`:
    azimuth ``heading + los_az``, ``los_az`` from ``[study] azimuth_of``) followed for
    ``duration_s`` at ``dt_s`` under the ship's motion; see :func:`_demand_points` for the
    torque. One pass over time for the whole grid, chunked.

    Parameters
    ----------
    design
        Needs ``[mount]``, ``[ship]``, ``[study]``, ``[drive]``, ``[loads]``.
    motion
        Ship motion instead of the design's own (:func:`seadrive.sea.ship_motion`).
    limit
        Also find the highest trackable elevation per azimuth (bisection above the grid).
    """
    st = design.require("study")
    design.require("drive")
    t = _study_time(design)
    cache = _FrameCache(design, _motion(design, motion), t)
    _, az_e, el_e = _grid_targets(design)
    d = _demand_points(design, cache, az_e, el_e)
    shape = az_e.shape
    res = {k: v.reshape(shape) for k, v in d.items()}
    ok = _feasible(design, d).reshape(shape)
    dr = design.drive
    limits = {
        "azimuth_torque_max_nm": dr.azimuth.torque_max_nm,
        "azimuth_speed_max_deg_s": dr.azimuth.speed_max_deg_s,
        "elevation_torque_max_nm": dr.elevation.torque_max_nm,
        "elevation_speed_max_deg_s": dr.elevation.speed_max_deg_s,
    }
    dem = Demand(
        az_deg=np.asarray(st.az_deg.values()),
        el_deg=np.asarray(st.el_deg.values()),
        az_rate=res["az_rate"],
        az_accel=res["az_accel"],
        az_torque=res["az_torque"],
        el_rate=res["el_rate"],
        el_accel=res["el_accel"],
        el_torque=res["el_torque"],
        keyhole=res["keyhole"].astype(bool),
        trackable=ok,
        limits=limits,
        azimuth_of=st.azimuth_of,
    )
    if not limit:
        return dem
    hi, why = highest_trackable(design, dem, cache=cache)
    return Demand(**{**dem.__dict__, "highest_el_deg": hi, "limited_by": why})


def _grid_targets(design: Design) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    from .targets import grid_targets

    return grid_targets(design)


def _why(design: Design, d: dict[str, NDArray[np.float64]], i: int) -> str:
    dr = design.drive
    r = []
    if d["keyhole"][i]:
        r.append("keyhole")
    if d["az_torque"][i] > dr.azimuth.torque_max_nm:
        r.append("azimuth torque")
    if d["az_rate"][i] > dr.azimuth.speed_max:
        r.append("azimuth speed")
    if d["el_torque"][i] > dr.elevation.torque_max_nm:
        r.append("elevation torque")
    if d["el_rate"][i] > dr.elevation.speed_max:
        r.append("elevation speed")
    return ", ".join(r)


def highest_trackable(
    design: Design,
    dem: Demand,
    motion: ShipMotion | None = None,
    *,
    tol_deg: float = 0.01,
    el_max_deg: float = 89.99,
    cache: _FrameCache | None = None,
) -> tuple[list[float | None], list[str]]:
    """Highest trackable elevation per grid azimuth, refined by bisection (deg).

    Start from the highest grid elevation reached contiguously from the lowest; above
    the grid, step up by the grid step until a point fails (or ``el_max_deg``), then bisect
    every azimuth at once to ``tol_deg``. Assumes the demand grows with elevation between
    the bracketing points (it does for ship motions: the keyhole is at the zenith).
    """
    st = design.require("study")
    if cache is None:
        cache = _FrameCache(design, _motion(design, motion), _study_time(design))
    heading = math.radians(design.ship.heading_deg)
    los = np.deg2rad(np.asarray(st.los_az_deg())) + heading
    el = dem.el_deg
    n_az = los.size
    ok = dem.trackable
    lo = np.full(n_az, np.nan)
    hi = np.full(n_az, np.nan)
    for j in range(n_az):
        bad = np.nonzero(~ok[:, j])[0]
        if bad.size == 0:
            lo[j] = el[-1]
        elif bad[0] > 0:
            lo[j], hi[j] = el[bad[0] - 1], el[bad[0]]
    step = st.el_deg.step
    # above the grid: step up until failing
    todo = np.isfinite(lo) & ~np.isfinite(hi)
    probe = lo.copy()
    while todo.any():
        probe = np.where(todo, np.minimum(probe + step, el_max_deg), probe)
        idx = np.nonzero(todo)[0]
        d = _demand_points(design, cache, los[idx], np.deg2rad(probe[idx]))
        f = _feasible(design, d)
        for k, j in enumerate(idx):
            if not f[k]:
                hi[j] = probe[j]
                todo[j] = False
            elif probe[j] >= el_max_deg:
                lo[j] = hi[j] = el_max_deg
                todo[j] = False
            else:
                lo[j] = probe[j]
    # bisection, all azimuths at once
    act = np.isfinite(lo) & np.isfinite(hi) & (hi - lo > tol_deg)
    while act.any():
        idx = np.nonzero(act)[0]
        mid = 0.5 * (lo[idx] + hi[idx])
        f = _feasible(design, _demand_points(design, cache, los[idx], np.deg2rad(mid)))
        lo[idx] = np.where(f, mid, lo[idx])
        hi[idx] = np.where(f, hi[idx], mid)
        act = np.isfinite(lo) & np.isfinite(hi) & (hi - lo > tol_deg)
    why = []
    fin = np.isfinite(hi) & (hi < el_max_deg)
    if fin.any():
        idx = np.nonzero(fin)[0]
        d = _demand_points(design, cache, los[idx], np.deg2rad(hi[idx]))
        reasons = {j: _why(design, d, k) for k, j in enumerate(idx)}
    else:
        reasons = {}
    for j in range(n_az):
        why.append(reasons.get(j, "" if np.isfinite(lo[j]) else "lowest grid elevation"))
    return [None if not np.isfinite(x) else round(float(x), 4) for x in lo], why


# --------------------------------------------------------------------------------------
# the paper's study with the axes following the reference
# --------------------------------------------------------------------------------------
def reference_axes_study(design: Design, motion: ShipMotion | None = None):  # noqa: ANN201 (StudyResult)
    """The paper's study with the axes following the deck-frame reference (``[study] axes = "reference"``).

    Each grid point is a fixed earth-frame target (as in :func:`reference_demand`); the
    axes move along its reference, so ``M_az = -J_az(el_ref(t)) u_az.w'(t)`` and
    ``M_el = -J_el u_el(az_ref(t)).w'(t)`` with ``w'`` the Euler-angle second derivatives
    (``[study] rates = "euler"``, the paper's) or the body-frame angular acceleration
    (``"body"``). ``u_az`` is fixed in the body (so the constant-J azimuth torque is that of
    the fixed-axes study); ``u_el`` turns with the reference azimuth. Whole grid, one pass
    over time, chunked.

    Returns
    -------
    seadrive.disturbances.StudyResult
    """
    from .disturbances import StudyResult

    st = design.require("study")
    mt = design.mount
    t = _study_time(design)
    motion = from_design(design.ship) if motion is None else motion
    state = motion.sample(t)
    heading = math.radians(design.ship.heading_deg)
    c = np.swapaxes(attitude_matrix(state.euler, heading), -1, -2)
    bm = mount_rotation(mt)
    c = bm.T @ c
    od = state.euler_accel if st.rates == "euler" else state.body_rates()[1]
    od_m = bm.T @ od  # in the mount frame: u_az = e_z, u_el = (-sin az, cos az, 0)
    _, az_e, el_e = _grid_targets(design)
    shape = az_e.shape
    w = _grid_los(az_e, el_e)
    p = w.shape[1]
    j0, j90, jel = mt.azimuth.inertia_el0, mt.azimuth.j90, mt.elevation.inertia
    a_max = np.zeros(p)
    a_sum = np.zeros(p)
    e_max = np.zeros(p)
    e_sum = np.zeros(p)
    for sl in _chunks(t.size, p):
        x, y, z = _apply_chunk(c[sl], w)
        h2 = x * x + y * y
        rho2 = h2 + z * z
        h = np.sqrt(np.maximum(h2, KEYHOLE_EPS**2 * rho2))
        m_az = np.abs((j0 - (j0 - j90) * (z * z / rho2)) * od_m[2, sl][:, None])
        m_el = np.abs(jel * (-y * od_m[0, sl][:, None] + x * od_m[1, sl][:, None]) / h)
        a_max = np.maximum(a_max, m_az.max(axis=0))
        a_sum += m_az.sum(axis=0)
        e_max = np.maximum(e_max, m_el.max(axis=0))
        e_sum += m_el.sum(axis=0)
    az_c = np.abs(j0 * od_m[2])
    ones = np.ones(shape)
    return StudyResult(
        az_deg=np.asarray(st.az_deg.values()),
        el_deg=np.asarray(st.el_deg.values()),
        az_const_max=az_c.max() * ones,
        az_const_mean=az_c.mean() * ones,
        az_var_max=a_max.reshape(shape),
        az_var_mean=(a_sum / t.size).reshape(shape),
        el_max=e_max.reshape(shape),
        el_mean=(e_sum / t.size).reshape(shape),
        dry_friction_nm={
            "azimuth": design.loads.azimuth.dry_friction_nm,
            "elevation": design.loads.elevation.dry_friction_nm,
        },
        settings={"axes": st.axes, "rates": st.rates, "azimuth_of": st.azimuth_of, "samples": int(t.size)},
    )


# --------------------------------------------------------------------------------------
# demand of a single target, figures and summary
# --------------------------------------------------------------------------------------
def _unit(v: NDArray[np.float64], v1: NDArray[np.float64], v2: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Unit vector ``n = v/|v|`` and its first two time derivatives."""
    rho = np.sqrt(np.sum(v * v, axis=0))
    n = v / rho
    r1 = np.sum(n * v1, axis=0)
    n1 = (v1 - n * r1) / rho
    r2 = (np.sum(v1 * v1, axis=0) + np.sum(v * v2, axis=0)) / rho - r1 * r1 / rho
    n2 = (v2 - 2.0 * n1 * r1 - n * r2) / rho
    return n, n1, n2


def target_demand(design: Design, ref: Reference) -> Demand:
    """The :class:`Demand` of one target's reference: ``1 x 1`` arrays.

    The grid of the result holds the target's earth azimuth (deg, from north) and elevation
    at its highest elevation during the run. Torques as in :func:`reference_demand`, on
    every sample of ``ref.t``.
    """
    dr = design.require("drive")
    heading = math.radians(design.ship.heading_deg)
    st = ref.ship
    e = ref.euler
    c = mount_rotation(design.mount).T @ np.swapaxes(attitude_matrix(e, heading), -1, -2)
    w, dw = body_rates(e, st.euler_rate, st.euler_accel)
    bmt = mount_rotation(design.mount).T
    n, n1, n2 = _unit(ref.los, ref.los_rate, ref.los_accel)
    vals, key, _ = _core(n, n1, n2, bmt @ w, bmt @ dw, np.ascontiguousarray(c[:, :, 2].T), design)
    mx = [float(a.max()) if a.size else 0.0 for a in vals]
    mx[2] += design.loads.azimuth.wind_amplitude_nm
    mx[5] += design.loads.elevation.wind_amplitude_nm
    d = {q: np.array([mx[i]]) for i, q in enumerate(_QUANT)}
    d["keyhole"] = np.array([bool(key.any())])
    ok = _feasible(design, d)
    eaz, eel = ref.target.angles()[:2]
    i = int(np.argmax(eel))
    one = {q: d[q].reshape(1, 1) for q in _QUANT}
    return Demand(
        az_deg=np.array([math.degrees(float(eaz[i]) % (2 * math.pi))]),
        el_deg=np.array([math.degrees(float(eel[i]))]),
        keyhole=d["keyhole"].reshape(1, 1),
        trackable=ok.reshape(1, 1),
        limits={
            "azimuth_torque_max_nm": dr.azimuth.torque_max_nm,
            "azimuth_speed_max_deg_s": dr.azimuth.speed_max_deg_s,
            "elevation_torque_max_nm": dr.elevation.torque_max_nm,
            "elevation_speed_max_deg_s": dr.elevation.speed_max_deg_s,
        },
        azimuth_of="earth",
        **one,
    )


def _az_label(azimuth_of: str) -> str:
    if azimuth_of == "elevation_axis":
        return "grid azimuth = EL-axis direction from bow (deg); LOS at az - 90"
    if azimuth_of == "earth":
        return "earth azimuth from north (deg)"
    return "LOS azimuth from bow at rest (deg)"


def demand_figures(dem: Demand, design_name: str = "") -> dict[str, Any]:
    """PNG-ready figures of a grid :class:`Demand`: six demand maps and the feasibility map.

    Keys are file stems (``reference_az_rate``, ... ``reference_trackable``). Cells that
    are not trackable are hatched; the torque and rate maps draw the drive limit as a red
    contour.
    """
    from . import plots

    lim = dem.limits
    az_label = _az_label(dem.azimuth_of)
    el_label = "target elevation above the horizon (deg)"
    r2d = 180.0 / math.pi
    mask = ~dem.trackable
    sfx = f" — {design_name}" if design_name else ""
    spec = [
        ("reference_az_rate", dem.az_rate * r2d, "Azimuth rate demand max |az'|", "deg/s", lim["azimuth_speed_max_deg_s"]),
        ("reference_az_accel", dem.az_accel, "Azimuth acceleration demand max |az''|", "rad/s²", None),
        ("reference_az_torque", dem.az_torque, "Azimuth motor torque demand (J·accel + disturbances)", "N·m", lim["azimuth_torque_max_nm"]),
        ("reference_el_rate", dem.el_rate * r2d, "Elevation rate demand max |el'|", "deg/s", lim["elevation_speed_max_deg_s"]),
        ("reference_el_accel", dem.el_accel, "Elevation acceleration demand max |el''|", "rad/s²", None),
        ("reference_el_torque", dem.el_torque, "Elevation motor torque demand (J·accel + disturbances)", "N·m", lim["elevation_torque_max_nm"]),
    ]
    figs: dict[str, Any] = {}
    for stem, z, title, unit, limit in spec:
        figs[stem] = plots.grid_map(
            dem.az_deg, dem.el_deg, z, title=title + sfx, zlabel=unit, az_label=az_label, el_label=el_label,
            mask=mask, mask_label="not trackable", contours=() if limit is None else (limit,),
        )
    figs["reference_trackable"] = _trackable_figure(dem, az_label, el_label, sfx)
    return figs


def _trackable_figure(dem: Demand, az_label: str, el_label: str, sfx: str) -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    lim = dem.limits
    ratio = np.maximum.reduce(
        [
            dem.az_torque / lim["azimuth_torque_max_nm"],
            dem.az_rate * (180 / math.pi) / lim["azimuth_speed_max_deg_s"],
            dem.el_torque / lim["elevation_torque_max_nm"],
            dem.el_rate * (180 / math.pi) / lim["elevation_speed_max_deg_s"],
        ]
    )
    fig, ax = plt.subplots(figsize=(7.5, 5.5))

    def edges(v: NDArray[np.float64]) -> NDArray[np.float64]:
        if v.size == 1:
            return np.array([v[0] - 0.5, v[0] + 0.5])
        mid = (v[1:] + v[:-1]) / 2
        return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])

    pc = ax.pcolormesh(edges(dem.az_deg), edges(dem.el_deg), ratio, cmap=ListedColormap(plt.cm.RdYlGn_r(np.linspace(0, 1, 256))), vmin=0, vmax=max(1.5, float(np.nanmax(ratio))))
    fig.colorbar(pc, ax=ax, label="largest demand / drive limit (torque or speed, either axis)")
    for i, e in enumerate(dem.el_deg):
        for j, a in enumerate(dem.az_deg):
            ax.text(a, e, f"{ratio[i, j]:.2f}", ha="center", va="center", fontsize=6, color="k")
    if dem.highest_el_deg:
        top = [np.nan if x is None else x for x in dem.highest_el_deg]
        ax.plot(dem.az_deg, top, "k-o", ms=3, lw=1.5, label="highest trackable elevation (refined to 0.01 deg)")
        for a, x in zip(dem.az_deg, top, strict=True):
            if np.isfinite(x):
                ax.annotate(f"{x:.1f}", (a, x), textcoords="offset points", xytext=(0, 7), ha="center", fontsize=7,
                            bbox={"boxstyle": "round,pad=0.1", "fc": "w", "ec": "none", "alpha": 0.8})
        finite = [x for x in top if np.isfinite(x)]
        top_el = max(finite) if finite else dem.el_deg[-1]  # nothing trackable: keep the grid's range
        ax.set_ylim(dem.el_deg[0] - 0.6 * (dem.el_deg[1] - dem.el_deg[0] if dem.el_deg.size > 1 else 1), max(top_el + 3, dem.el_deg[-1] + 3))
        ax.legend(loc="lower left", fontsize=8)
    ax.set_xlabel(az_label)
    ax.set_ylabel(el_label)
    ax.set_title(
        f"Feasibility: AZ {lim['azimuth_torque_max_nm']:g} N·m / {lim['azimuth_speed_max_deg_s']:g} deg/s, "
        f"EL {lim['elevation_torque_max_nm']:g} N·m / {lim['elevation_speed_max_deg_s']:g} deg/s{sfx}",
        fontsize=10,
    )
    return fig


def demand_summary(design: Design, dem: Demand, motion: ShipMotion | None = None) -> list[str]:
    """Summary lines: demand at the top grid elevation next to the foundation's disturbance torques
    (computed with the same ship ``motion``; default the design's own)."""
    from .disturbances import disturbance_study

    lz = design.loads
    lim = dem.limits
    r2d = 180.0 / math.pi
    i = dem.el_deg.size - 1
    e_top = float(dem.el_deg[i])
    mt = design.mount
    j_top = mt.azimuth.inertia_el0 * math.cos(math.radians(e_top)) ** 2 + mt.azimuth.j90 * math.sin(math.radians(e_top)) ** 2

    def rng(a: NDArray[np.float64], fmt: str) -> str:
        lo, hi = fmt.format(float(a.min())), fmt.format(float(a.max()))
        return lo if lo == hi else f"{lo}–{hi}"

    lines = []
    st = design.study
    if dem.azimuth_of != "earth" and st is not None:
        lines.append(
            f"Reference demand, {design.name}: {dem.az_deg.size}x{dem.el_deg.size} fixed earth targets, "
            f"{st.duration_s:g} s at {st.dt_s:g} s under the ship's motion ({_az_label(dem.azimuth_of)})"
        )
    a_acc = dem.az_accel[i]
    lines += [
        f"  at EL {e_top:g} deg over the grid azimuths:",
        f"    AZ rate {rng(dem.az_rate[i] * r2d, '{:.1f}')} deg/s, accel {rng(a_acc, '{:.2f}')} rad/s^2 "
        f"-> J_az(el)*accel = {rng(a_acc * j_top, '{:.0f}')} N m, motor torque {rng(dem.az_torque[i], '{:.0f}')} N m",
        f"    EL rate {rng(dem.el_rate[i] * r2d, '{:.1f}')} deg/s, accel {rng(dem.el_accel[i], '{:.3f}')} rad/s^2, "
        f"motor torque {rng(dem.el_torque[i], '{:.0f}')} N m",
    ]
    fa = max(lz.azimuth.nonuniformity_factor, default=1.0)
    dist_line = ""
    if st is not None and dem.azimuth_of != "earth":
        ds = disturbance_study(design, _motion(design, motion))
        ship_az = float(ds.az_var_max[i].max())
        ship_el = float(ds.el_max.max())
        dist_line = f"ship motion {ship_az:.1f} (AZ, at EL {e_top:g}) / {ship_el:.1f} (EL)"
        lines.append(
            f"  disturbance torques (foundation, N m): {dist_line}, dry friction {lz.azimuth.dry_friction_nm:g}"
            f" (x{fa:.2f} non-uniformity: {lz.azimuth.dry_friction_nm * fa:.1f}) / {lz.elevation.dry_friction_nm:g},"
            f" wind bound {lz.azimuth.wind_amplitude_nm:g} / {lz.elevation.wind_amplitude_nm:g},"
            f" imbalance {lz.azimuth.imbalance_nm:g} / {lz.elevation.imbalance_nm:g}"
        )
        lines.append(
            f"  -> the azimuth acceleration demand alone asks {float((a_acc * j_top).min()):.0f}–"
            f"{float((a_acc * j_top).max()):.0f} N m, {float((a_acc * j_top).min()) / ship_az:.0f}–"
            f"{float((a_acc * j_top).max()) / ship_az:.0f}x the ship-motion disturbance torque and "
            f"{float((a_acc * j_top).max()) / (lz.azimuth.dry_friction_nm * fa + lz.azimuth.wind_amplitude_nm):.1f}x"
            f" friction + wind together"
        )
    lines.append(
        f"  drive limits: AZ {lim['azimuth_torque_max_nm']:g} N m, {lim['azimuth_speed_max_deg_s']:g} deg/s; "
        f"EL {lim['elevation_torque_max_nm']:g} N m, {lim['elevation_speed_max_deg_s']:g} deg/s; "
        f"trackable {int(dem.trackable.sum())} of {dem.trackable.size}"
    )
    if dem.highest_el_deg:
        parts = [
            f"{a:g}: {'none' if x is None else f'{x:.2f}'}" + (f" ({w})" if w else "")
            for a, x, w in zip(dem.az_deg, dem.highest_el_deg, dem.limited_by, strict=True)
        ]
        lines.append("  highest trackable elevation (deg) per grid azimuth: " + "; ".join(parts))
    return lines
