"""The scenario of a closed-loop run, built once: everything the loop receives but does not compute.

A :class:`Scenario` holds, on one time grid at the drive period, the ship's true motion, the
attitude the INS measures, the gyro's readings, the loads' exogenous series (wind, ship
motion, apparent gravity: the plant's ``w``), the target's track, the reference computed from
the *measured* attitude (what the controller is asked to follow) and the target's *true* line
of sight from the mount (what the telescope should point at). The plant, the controller and
the simulator receive it; nothing below rebuilds the world from the design.

The target-independent part (:class:`Conditions`: sea, INS, gyro, wind) is shared by every
target of a grid: :meth:`Scenario.retarget` reuses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..config.schema import Design
from ..loads.wind import axis_wind
from ..plant.nonlinear import exogenous
from ..plant.sensors import SensorSpec, delay
from ..reference.kinematics import Reference, frame_series, mount_displacement, reference
from ..world.attitude import fuse
from ..world.ins import MeasuredMotion, ins_error, measured_motion
from ..world.sea import ship_motion
from ..world.ship import ShipMotion, ShipState, _sample_uniform, series_on_grid
from ..world.targets import _single_target

__all__ = ["Conditions", "Scenario"]


@dataclass
class Conditions:
    """The target-independent inputs of a run on the drive's time grid.

    Attributes
    ----------
    t
        ``(n + 1,)`` sample times (s).
    n
        Number of drive periods.
    motion
        The ship's true motion (harmonic ``[ship]`` or an irregular ``[sea]`` realisation).
    state
        ``motion`` sampled on ``t`` (attitude, rates, accelerations; translations).
    w
        The plant's exogenous series ``(n_w, n + 1)`` (ship motion, wind, gravity).
    gyro
        Gyro readings of the body rates (rad/s), ``(3, n)``, delayed like the encoders.
    measured
        The attitude as the INS measures it (true + error), sampled lazily.
    euler
        True Z-Y-X attitude ``(3, n)`` (rad), yaw including the mean heading.
    heading
        Mean heading (rad).
    attitude
        The star-tracker fusion (:class:`~seadrive.world.attitude.FusedAttitude`) with
        ``[attitude]``, else ``None``.
    """

    t: NDArray[np.float64]
    n: int
    motion: ShipMotion
    state: ShipState
    w: NDArray[np.float64]
    gyro: NDArray[np.float64]
    measured: Any
    euler: NDArray[np.float64]
    heading: float
    attitude: Any = None
    _frames: Any = field(default=None, repr=False)

    @classmethod
    def build(cls, design: Design, sensors: SensorSpec, duration_s: float, seed: int,
              sea_seed: int | None = None) -> Conditions:
        """Sample the sea, the INS, the gyro and the wind of ``design`` over ``duration_s`` (s).

        Parameters
        ----------
        design
            The design (``[ship]``/``[sea]``, ``[loads]``, ``[ins]``, ``[mount]``).
        sensors
            The drive's sensors (sample period, gyro, delay).
        duration_s
            Length of the run (s).
        seed
            Seed of the sensors and the INS error.
        sea_seed
            Seed of an irregular sea (default ``[sea] seed``).
        """
        dt = sensors.dt
        n = int(round(duration_s / dt))
        t = np.arange(n + 1) * dt
        motion = ship_motion(design, sea_seed)
        state = _sample_uniform(motion, t)
        winds = [series_on_grid(axis_wind(getattr(design.loads, ax)), dt, n + 1) for ax in ("azimuth", "elevation")]
        w = exogenous(design, state, winds[0], winds[1])
        # the INS: the reference is computed from the measured attitude (true + error); with
        # [attitude], corrected by the star-tracker filter's estimate of the INS error
        err = ins_error(design.ins, duration_s, seed, design.ship.latitude_deg, dt=dt)
        offset = None if err.fast is None else err.fast[:, :, : n + 1]
        fused = None
        if design.attitude is not None:
            fused = fuse(design.attitude, err, n + 1)
            offset = (0.0 if offset is None else offset) - fused.estimate
        meas = MeasuredMotion(measured_motion(motion, err.slow), dt, offset)
        heading = float(np.radians(design.ship.heading_deg))
        euler_true = state.euler[:, :-1].copy()
        euler_true[2] += heading
        # the gyro: true body rates + bias + white noise (seeded), delayed like the encoders
        omega = state.body_rates()[0][:, :-1]
        gyro = delay(sensors.gyro(omega, seed + 7919), sensors.delay_samples, axis=1)
        return cls(t=t, n=n, motion=motion, state=state, w=w, gyro=gyro, measured=meas, euler=euler_true,
                   heading=heading, attitude=fused)

    def frames(self, design: Design) -> Any:
        """The measured attitude's frame series on ``t[:-1]`` (the same for every target; cached)."""
        if self._frames is None:
            st = self.measured.sample(self.t[:-1])
            self._frames = frame_series(st.euler, st.euler_rate, st.euler_accel,
                                        math.radians(design.ship.heading_deg), design.mount)
        return self._frames


@dataclass
class Scenario:
    """One closed-loop run's inputs: the :class:`Conditions` and a target.

    Attributes
    ----------
    design
        The design it was built from.
    conditions
        The target-independent part (shared by :meth:`retarget`).
    target
        The target (fixed direction, star or satellite).
    label
        A short text naming the target.
    ref
        The reference from the *measured* attitude (:class:`~seadrive.reference.kinematics.Reference`).
    y_ext
        The controller's exogenous inputs per sample ``(n, 9)``: gyro rates, reference angles,
        rates and accelerations.
    euler_meas
        The measured attitude ``(3, n)`` (rad), yaw including the heading.
    target_az, target_el
        The target's true earth-frame direction from the mount (rad), ``(n,)`` or scalars.
    """

    design: Design
    conditions: Conditions
    target: Any
    label: str
    ref: Reference
    y_ext: NDArray[np.float64]
    euler_meas: NDArray[np.float64]
    target_az: Any
    target_el: Any
    _u: Any = field(default=None, repr=False)
    _vis: Any = field(default=None, repr=False)

    @classmethod
    def build(cls, design: Design, target: Any = None, *, sensors: SensorSpec | None = None,
              duration_s: float | None = None, seed: int | None = None, label: str = "",
              conditions: Conditions | None = None) -> Scenario:
        """The scenario of ``design`` for ``target`` (default: the design's single-run target).

        Parameters
        ----------
        design
            The design.
        target
            A target object (:mod:`seadrive.world.targets`); ``None``: ``[target]`` or the
            ``[simulation]`` azimuth/elevation.
        sensors
            The drive's sensors (default: from the design).
        duration_s
            Length (s); default ``[simulation] duration_s``.
        seed
            Seed of the sensors (default ``[simulation] seed``); given explicitly it also seeds
            an irregular sea (else ``[sea] seed``).
        label
            Text naming the target (default: from the design).
        conditions
            Reuse these target-independent inputs (see :meth:`retarget`).
        """
        if target is None:
            target, label = _single_target(design)
        if conditions is None:
            sim = design.simulation
            sensors = SensorSpec.from_design(design) if sensors is None else sensors
            duration = sim.duration_s if duration_s is None else duration_s
            conditions = Conditions.build(design, sensors, float(duration), sim.seed if seed is None else int(seed), seed)
        return cls._for_target(design, conditions, target, label)

    @classmethod
    def _for_target(cls, design: Design, c: Conditions, target: Any, label: str) -> Scenario:
        t = c.t[:-1]
        track = target.track(t, design.ship)
        ref = reference(design, track, t, motion=c.measured, frames=c.frames(design))
        euler_meas = np.array(ref.euler, float)
        euler_meas[2] += c.heading
        y_ext = np.column_stack([c.gyro.T, ref.az, ref.el, ref.az_rate, ref.el_rate, ref.az_accel, ref.el_accel])
        # the target's TRUE line of sight from the mount (finite range: minus the mount's
        # true displacement by heave/surge/sway and the lever arm)
        u = track.los
        if track.finite:
            u = u - mount_displacement(c.motion.sample(t), design.mount, c.heading)[0]
        taz = np.arctan2(u[1], u[0])
        tel = np.arctan2(-u[2], np.hypot(u[0], u[1]))
        return cls(design=design, conditions=c, target=target, label=label, ref=ref, y_ext=y_ext,
                   euler_meas=euler_meas, target_az=taz, target_el=tel)

    def true_direction(self, idx: NDArray[np.int64] | None = None) -> NDArray[np.float64]:
        """The target's true direction from the mount in the mount frame, ``(n, 3)`` unit
        vectors (the true attitude turns it from the earth frame): what the camera sees and
        the axes should point at. ``idx``: only at those samples (the rows elsewhere are zero;
        not cached)."""
        from ..geometry import unit_vector
        from ..reference.kinematics import earth_to_deck

        c = self.conditions
        n = c.n
        if idx is not None:
            out = np.zeros((n, 3))
            if self._u is not None:
                out[idx] = self._u[idx]
                return out
            taz = np.broadcast_to(np.asarray(self.target_az, float), (n,))[idx]
            tel = np.broadcast_to(np.asarray(self.target_el, float), (n,))[idx]
            az, el = earth_to_deck(taz, tel, c.euler[:, idx], self.design.mount, heading=0.0)
            out[idx] = unit_vector(az, el).T
            return out
        if self._u is None:
            taz = np.broadcast_to(np.asarray(self.target_az, float), (n,))
            tel = np.broadcast_to(np.asarray(self.target_el, float), (n,))
            az, el = earth_to_deck(taz, tel, c.euler, self.design.mount, heading=0.0)
            self._u = np.ascontiguousarray(unit_vector(az, el).T)
        return self._u

    def _visibility(self) -> tuple[NDArray[np.bool_] | None, dict]:
        """Which samples count: the target above the true horizon and, when ``[mount]`` sets
        them, within the elevation axis' travel limits and above the horizon mask (deck frame,
        the direction the axes must reach)."""
        if self._vis is not None:
            return self._vis
        m = self.design.mount
        n = self.conditions.n
        tel = np.broadcast_to(np.asarray(self.target_el, float), (n,))
        reasons = {"below_horizon": tel < 0.0}
        limits = m.elevation_min_deg is not None or m.elevation_max_deg is not None or bool(m.horizon_az_deg)
        if limits:
            u = self.true_direction()
            el_d = np.degrees(np.arctan2(-u[:, 2], np.hypot(u[:, 0], u[:, 1])))
            if m.elevation_min_deg is not None:
                reasons["below_elevation_min"] = el_d < m.elevation_min_deg
            if m.elevation_max_deg is not None:
                reasons["above_elevation_max"] = el_d > m.elevation_max_deg
            if m.horizon_az_deg:
                az_d = np.degrees(np.arctan2(u[:, 1], u[:, 0])) % 360.0
                floor = np.interp(az_d, m.horizon_az_deg,
                                  m.horizon_el_deg, period=360.0)
                reasons["horizon_mask"] = el_d < floor
        out = np.zeros(n, bool)
        for r in reasons.values():
            out |= r
        keep = None if not out.any() else ~out
        info: dict = {}
        if limits or out.any():
            t = self.conditions.t[:n]
            edges = np.flatnonzero(np.diff(np.r_[0, out.astype(np.int8), 0]))
            intervals = [[float(t[a]), float(t[b - 1])] for a, b in zip(edges[::2], edges[1::2], strict=True)]
            info = {"visibility": {"excluded_samples": int(out.sum()), "excluded_fraction": float(out.mean()),
                                   "excluded_intervals_s": intervals[:20],
                                   "reasons": {k: int(v.sum()) for k, v in reasons.items()}}}
        self._vis = (keep, info)
        return self._vis

    def visible(self) -> NDArray[np.bool_] | None:
        """Samples that count in the statistics (``None``: all of them)."""
        return self._visibility()[0]

    def visibility_info(self) -> dict:
        """``{"visibility": {...}}`` (excluded samples, their share, intervals, reasons) when the
        mount sets limits or samples were excluded, else ``{}``."""
        return self._visibility()[1]

    def retarget(self, target: Any, label: str = "") -> Scenario:
        """The same conditions (sea, INS, gyro, wind) with another target."""
        return self._for_target(self.design, self.conditions, target, label)

    def as_dict(self) -> dict[str, Any]:
        """The scenario as the dict the earlier ``Simulator.inputs`` returned (keys ``t``, ``n``,
        ``motion``, ``state``, ``w``, ``gyro``, ``meas``, ``euler``, ``heading``, ``ref``,
        ``y_ext``, ``euler_meas``, ``target_az``, ``target_el``)."""
        c = self.conditions
        return {"t": c.t, "n": c.n, "motion": c.motion, "state": c.state, "w": c.w, "gyro": c.gyro,
                "meas": c.measured, "euler": c.euler, "heading": c.heading, "ref": self.ref, "y_ext": self.y_ext,
                "euler_meas": self.euler_meas, "target_az": self.target_az, "target_el": self.target_el}
