"""Sensors of the drives: angle encoders, the ship-rate gyro, the measurement delay.

All functions are vectorised over time (numpy arrays sampled on one time grid, the
simulator precomputes what it can) and seeded where random.

* **Encoder**: absolute angle, ``N`` bits per turn, step ``q = 2 pi / 2^N`` (rad); the
  reading is the nearest count, ``q * floor(angle/q + 1/2)`` (the same rounding as the
  simulator's compiled loop). Multi-turn: the angle is not wrapped.
* **Gyro** (the ship's IMU, body rates ``p, q, r``): white rate noise of density ``N``
  (``gyro_noise_deg_s_rthz``, the angle random walk) plus a constant bias
  (``gyro_bias_deg_h``). A sample that averages the rate over the period ``dt`` has the
  standard deviation ``sigma = N / sqrt(dt)`` (IEEE Std 952 / Allan variance:
  ``sigma(tau) = N / sqrt(tau)``).
* **Delay**: a pure delay of ``round(delay_s / dt)`` samples (a FIFO); the first reading is
  held until the line has filled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config.errors import DesignError
from ..config.schema import Design, Drives

__all__ = [
    "encoder_step",
    "quantise",
    "encoder_reading",
    "gyro_sigma",
    "gyro_measurement",
    "delay_samples",
    "delay",
    "SensorSpec",
]


def encoder_step(bits: int) -> float:
    """Encoder quantum ``2 pi / 2^bits`` (rad)."""
    if not isinstance(bits, int) or isinstance(bits, bool) or not 1 <= bits <= 62:
        raise DesignError(f"encoder_bits = {bits!r}: expected a whole number of bits in [1, 62]")
    return 2.0 * math.pi / 2.0**bits


def quantise(angle: ArrayLike, bits: int) -> NDArray[np.float64]:
    """Encoder reading of ``angle`` (rad): the nearest multiple of ``2 pi / 2^bits``."""
    q = encoder_step(bits)
    return q * np.floor(np.asarray(angle, float) / q + 0.5)


def encoder_reading(angle: ArrayLike, step: ArrayLike, out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Encoder readings ``q floor(a / q + 0.5)`` per axis, the last axis of ``angle`` (rad).

    Parameters
    ----------
    angle
        Axis angles (rad), the axes along the last dimension.
    step
        Encoder step ``q`` per axis (rad); an ideal encoder, ``q <= 0``, reads the angle itself.
    out
        Array to write the readings into (rad), shaped as ``angle``.

    Returns
    -------
    NDArray
        The readings (rad), ``out`` when given.
    """
    a = np.asarray(angle, float)
    qa = np.asarray(step, float).reshape(-1)
    if a.shape[-1] != qa.size:
        raise ValueError(f"encoder readings: {a.shape[-1]} angles for {qa.size} encoder steps")
    ideal = qa <= 0
    qs = np.where(ideal, 1.0, qa)
    r = np.multiply(qs, np.floor(a / qs + 0.5), out=out)
    if ideal.any():
        r[..., ideal] = a[..., ideal]
    return r


def gyro_sigma(noise_density_deg_s_rthz: float, dt: float) -> float:
    """Standard deviation (rad/s) of one gyro sample averaged over ``dt`` (s).

    ``sigma = N / sqrt(dt)``, ``N`` the rate noise density (deg/s/sqrt(Hz)) in rad.
    """
    if not dt > 0:
        raise DesignError(f"dt = {dt!r}: expected a sample period > 0 s")
    return math.radians(noise_density_deg_s_rthz) / math.sqrt(dt)


def gyro_measurement(
    rates: ArrayLike,
    dt: float,
    noise_density_deg_s_rthz: float,
    bias_deg_h: float,
    seed: int,
) -> NDArray[np.float64]:
    """Gyro readings of the body rates ``rates`` (rad/s, shape ``(3, n)`` or ``(n,)``).

    ``reading = rate + bias + sigma * e``, ``e`` standard normal from
    ``numpy.random.default_rng(seed)`` (same seed, same bits), ``sigma`` from
    :func:`gyro_sigma`, ``bias`` converted from deg/h to rad/s and equal on every channel.
    """
    r = np.asarray(rates, float)
    rng = np.random.default_rng(seed)
    bias = math.radians(bias_deg_h) / 3600.0
    sigma = gyro_sigma(noise_density_deg_s_rthz, dt)
    return r + bias + sigma * rng.standard_normal(r.shape)


def delay_samples(delay_s: float, dt: float) -> int:
    """Whole number of samples of a measurement delay (``delay_s`` rounded to ``dt``).

    Raises :class:`DesignError` when ``delay_s`` is not within 1 % of a whole number of
    periods (a fractional delay is not modelled).
    """
    if not dt > 0 or delay_s < 0:
        raise DesignError(f"delay_s = {delay_s!r}, dt = {dt!r}: expected delay_s >= 0 and dt > 0 (s)")
    n = round(delay_s / dt)
    if abs(delay_s - n * dt) > 0.01 * dt:
        raise DesignError(
            f"delay_s = {delay_s:g} s: expected a whole number of drive periods dt = {dt:g} s (e.g. {n * dt:g})"
        )
    return int(n)


def delay(signal: ArrayLike, n: int, axis: int = -1) -> NDArray[np.float64]:
    """Delay a sampled signal by ``n`` samples along ``axis``; the first sample is held."""
    x = np.asarray(signal, float)
    if n <= 0:
        return x.copy()
    x = np.moveaxis(x, axis, -1)
    head = np.repeat(x[..., :1], min(n, x.shape[-1]), axis=-1)
    out = np.concatenate([head, x[..., : max(x.shape[-1] - n, 0)]], axis=-1)
    return np.moveaxis(out, -1, axis)


@dataclass(frozen=True)
class SensorSpec:
    """The sensors of a design, in SI.

    Attributes
    ----------
    dt
        Drive sample period (s), ``1 / [drive.azimuth] sample_rate_hz``.
    encoder_bits
        ``(azimuth, elevation)`` encoder resolution.
    encoder_step
        ``(azimuth, elevation)`` quantum (rad).
    delay_samples
        Measurement delay (samples), from ``[drive.azimuth] delay_s``.
    gyro_noise_deg_s_rthz, gyro_bias_deg_h
        The ship-rate gyro (read from ``[drive.azimuth]``; the IMU is shared).
    """

    dt: float
    encoder_bits: tuple[int, int]
    encoder_step: tuple[float, float]
    delay_samples: int
    gyro_noise_deg_s_rthz: float
    gyro_bias_deg_h: float

    @staticmethod
    def from_design(design: Design) -> SensorSpec:
        """The sensors of ``[drive.azimuth]`` / ``[drive.elevation]`` (:meth:`from_drive`)."""
        return SensorSpec.from_drive(design.require("drive"), source=design.source)

    @staticmethod
    def from_drive(drive: Drives, *, source: str = "") -> SensorSpec:
        """The sensors of a ``[drive]`` section alone.

        Parameters
        ----------
        drive
            The :class:`seadrive.config.schema.Drives` section.
        source
            Where it comes from (a design file's path), for error messages.
        """
        az, el = drive.azimuth, drive.elevation
        if az.sample_rate_hz != el.sample_rate_hz:
            raise DesignError(
                f"{source}: [drive.elevation] sample_rate_hz = {el.sample_rate_hz:g}: expected the "
                f"azimuth's {az.sample_rate_hz:g} Hz (one drive controller clock)"
            )
        dt = 1.0 / az.sample_rate_hz
        return SensorSpec(
            dt=dt,
            encoder_bits=(az.encoder_bits, el.encoder_bits),
            encoder_step=(encoder_step(az.encoder_bits), encoder_step(el.encoder_bits)),
            delay_samples=delay_samples(max(az.delay_s, el.delay_s), dt),
            gyro_noise_deg_s_rthz=az.gyro_noise_deg_s_rthz,
            gyro_bias_deg_h=az.gyro_bias_deg_h,
        )

    def encoders(self, angles: ArrayLike) -> NDArray[np.float64]:
        """Encoder readings of ``[az, el]`` angles (rad), shape ``(2, ...)``."""
        a = np.asarray(angles, float)
        return np.stack([quantise(a[0], self.encoder_bits[0]), quantise(a[1], self.encoder_bits[1])])

    def gyro(self, rates: ArrayLike, seed: int) -> NDArray[np.float64]:
        """Gyro readings of body rates ``(3, n)`` (rad/s) sampled at ``dt``."""
        return gyro_measurement(rates, self.dt, self.gyro_noise_deg_s_rthz, self.gyro_bias_deg_h, seed)
