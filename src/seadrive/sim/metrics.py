"""Pointing errors of a simulated run, in arcseconds.

Four errors are defined, each a time series:

``los``
    The drive's line-of-sight error: the angle between the commanded direction (the
    reference axis angles) and the direction actually pointed (the actual axis angles),
    both in the deck frame. It is what the drive and its controller decide.
``total_los``
    The angle between the target's *true* earth-frame line of sight and the direction
    actually pointed, turned into the earth frame with the *true* ship attitude. It adds
    the reference error that comes from computing the reference with a measured (biased,
    noisy) attitude.
``azimuth``
    The on-sky azimuth error ``(az - ref_az) cos(ref_el)`` (signed, deck frame).
``elevation``
    ``el - ref_el`` (signed, deck frame).

Directions are unit vectors ``(cos el cos az, cos el sin az, -sin el)`` (NED earth frame
and the deck frame x bow, y starboard, z down alike: azimuth clockwise seen from above,
elevation up). The angle between two unit vectors is ``atan2(|u x v|, u . v)``: unlike
``arccos(u . v)`` it keeps full relative precision for tiny angles (``arccos`` of a dot
product within 1e-16 of 1 cannot resolve angles below about 2e-8 rad = 0.004 arcsec).

Statistics (:func:`error_stats`) are RMS, 95th percentile and maximum of ``|e|`` over the
samples at or after the settling time ``settle_s``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config.errors import DesignError
from ..geometry import angle_between, unit_vector, wrap_angle
from ..units import ARCSEC

__all__ = [
    "los_error",
    "azimuth_error",
    "elevation_error",
    "total_los_error",
    "ErrorStats",
    "error_stats",
    "PointingErrors",
    "pointing_errors",
    "goal_verdict",
    "goal_line",
]


def los_error(ref_az: ArrayLike, ref_el: ArrayLike, az: ArrayLike, el: ArrayLike) -> NDArray[np.float64]:
    """Drive line-of-sight error (rad): angle between commanded and actual deck directions."""
    return angle_between(unit_vector(ref_az, ref_el), unit_vector(az, el))


def azimuth_error(ref_az: ArrayLike, ref_el: ArrayLike, az: ArrayLike) -> NDArray[np.float64]:
    """On-sky azimuth error ``wrap(az - ref_az) cos(ref_el)`` (rad, signed)."""
    return wrap_angle(np.asarray(az, float) - np.asarray(ref_az, float)) * np.cos(np.asarray(ref_el, float))


def elevation_error(ref_el: ArrayLike, el: ArrayLike) -> NDArray[np.float64]:
    """Elevation error ``el - ref_el`` (rad, signed)."""
    return np.asarray(el, float) - np.asarray(ref_el, float)


def total_los_error(
    target_az: ArrayLike,
    target_el: ArrayLike,
    az: ArrayLike,
    el: ArrayLike,
    euler: ArrayLike,
    mount=None,
) -> NDArray[np.float64]:
    """Total line-of-sight error (rad): true earth-frame line of sight versus the pointed one.

    Parameters
    ----------
    target_az, target_el
        The target's true earth-frame azimuth (from north, towards east) and elevation (rad).
    az, el
        Actual deck-frame axis angles (rad).
    euler
        True ship attitude ``(3, n)``: roll, pitch, and yaw *including* the mean heading
        (rad); turned to earth with :func:`seadrive.reference.kinematics.deck_to_earth` (heading 0).
    mount
        The design's ``[mount]`` (tilt, azimuth offset), passed on to ``deck_to_earth``.
    """
    from ..reference.kinematics import deck_to_earth

    eaz, eel = deck_to_earth(np.asarray(az, float), np.asarray(el, float), np.asarray(euler, float), mount, heading=0.0)
    return angle_between(unit_vector(target_az, target_el), unit_vector(eaz, eel))


@dataclass(frozen=True)
class ErrorStats:
    """RMS, 95th percentile and maximum of ``|e|`` (arcsec) after the settling window."""

    rms: float
    p95: float
    max: float

    def to_dict(self) -> dict[str, float]:
        """``{"rms": .., "p95": .., "max": ..}`` (arcsec)."""
        return {"rms": self.rms, "p95": self.p95, "max": self.max}


def error_stats(t: ArrayLike, e: ArrayLike, settle_s: float, keep: ArrayLike | None = None) -> ErrorStats:
    """Statistics of an error series (rad in, arcsec out) over ``t >= settle_s``.

    Parameters
    ----------
    t
        Sample times (s).
    e
        Error samples (rad), signed or not.
    settle_s
        Start of the evaluation window (s); earlier samples are the settling transient.
    keep
        Samples that count (e.g. the target within the mount's limits); default all.

    Raises
    ------
    DesignError
        When no sample lies in the window, or the error is not finite.
    """
    t = np.asarray(t, float)
    sel = t >= settle_s - 1e-12
    if keep is not None:
        if np.any(sel) and not np.any(sel & np.asarray(keep, bool)):
            raise DesignError(
                "the target is below the horizon or outside the [mount] elevation limits / horizon mask for the whole "
                f"run after settle_s = {settle_s:g} s: expected a time when it is visible"
            )
        sel = sel & np.asarray(keep, bool)
    a = np.abs(np.asarray(e, float))[sel] / ARCSEC
    if a.size == 0:
        raise DesignError(
            f"settle_s = {settle_s:g} s: expected a settling window shorter than the run ({t[-1]:g} s)"
        )
    if not np.all(np.isfinite(a)):
        raise DesignError("closed loop: the simulation diverged (the pointing error is NaN or infinite): expected "
                          "a stable loop (check the [drive] and [controller] values)")
    return ErrorStats(
        rms=float(np.sqrt(np.mean(a * a))), p95=float(np.percentile(a, 95.0)), max=float(np.max(a))
    )


@dataclass(frozen=True)
class PointingErrors:
    """The four pointing-error series (rad) and their statistics (arcsec)."""

    settle_s: float
    series: dict[str, NDArray[np.float64]]
    stats: dict[str, ErrorStats]

    def to_dict(self) -> dict[str, dict[str, float]]:
        """``{"los": {...}, "total_los": {...}, "azimuth": {...}, "elevation": {...}}`` (arcsec)."""
        return {k: v.to_dict() for k, v in self.stats.items()}


def pointing_errors(
    t: ArrayLike,
    ref_az: ArrayLike,
    ref_el: ArrayLike,
    az: ArrayLike,
    el: ArrayLike,
    settle_s: float,
    *,
    target_az: ArrayLike | None = None,
    target_el: ArrayLike | None = None,
    euler: ArrayLike | None = None,
    mount=None,
    keep: ArrayLike | None = None,
) -> PointingErrors:
    """All four pointing errors of a run and their statistics after ``settle_s``.

    ``total_los`` needs the true target direction and ship attitude; without them it is
    left out.

    Parameters
    ----------
    t
        Sample times (s).
    ref_az, ref_el, az, el
        Reference and actual deck-frame axis angles (rad).
    settle_s
        Start of the evaluation window (s).
    target_az, target_el, euler, mount
        See :func:`total_los_error`.
    keep
        Samples that count in the statistics (default all; see :func:`error_stats`).
    """
    series = {
        "los": los_error(ref_az, ref_el, az, el),
        "total_los": None,
        "azimuth": azimuth_error(ref_az, ref_el, az),
        "elevation": elevation_error(ref_el, el),
    }
    if target_az is not None and target_el is not None and euler is not None:
        series["total_los"] = total_los_error(target_az, target_el, az, el, euler, mount)
    series = {k: v for k, v in series.items() if v is not None}
    stats = {k: error_stats(t, v, settle_s, keep) for k, v in series.items()}
    return PointingErrors(settle_s=float(settle_s), series=series, stats=stats)


#: ``[goal]`` keys -> (error, statistic)
GOAL_KEYS = {"los_rms_arcsec": ("los", "rms"), "los_max_arcsec": ("los", "max"),
             "total_rms_arcsec": ("total_los", "rms"), "total_max_arcsec": ("total_los", "max")}


def goal_verdict(goal, pe: dict) -> dict:
    """The ``simulate.json`` entry ``goal``: per ``[goal]`` key ``{limit, measured, met}``
    (``limit`` ``None``: not judged, ``met`` ``None``), ``met`` over the judged ones and
    ``judges``, the errors judged (``los``: the drive following its reference; ``total_los``: the
    telescope on the target, on the sky).

    Parameters
    ----------
    goal
        The ``[goal]`` section.
    pe
        ``pointing_error_arcsec`` of a run (arcsec).
    """
    out: dict = {}
    judged = []
    for key, (err, stat) in GOAL_KEYS.items():
        lim = getattr(goal, key)
        meas = pe.get(err, {}).get(stat)
        if lim is None or meas is None:
            out[key] = {"limit": lim, "measured": meas, "met": None}
            continue
        ok = bool(meas <= lim)
        out[key] = {"limit": lim, "measured": meas, "met": ok}
        judged.append((err, ok))
    out["judges"] = sorted({e for e, _ in judged}, key=["los", "total_los"].index)
    out["met"] = all(ok for _e, ok in judged)
    return out


def goal_line(verdict: dict) -> str:
    """One line: the verdict, naming which error it judges."""
    names = {"los": "drive los (reference vs axes)", "total_los": "on-sky total_los (target vs axes)"}
    parts = []
    for err in verdict["judges"]:
        lim = [f"{k.split('_')[-2].replace('rms', 'RMS')} <= {v['limit']:g}" for k, v in verdict.items()
               if isinstance(v, dict) and v.get("limit") is not None and GOAL_KEYS[k][0] == err]
        ok = all(v["met"] for k, v in verdict.items() if isinstance(v, dict) and v.get("met") is not None
                 and GOAL_KEYS[k][0] == err)
        parts.append(f"{names[err]} {' and '.join(lim)} arcsec: {'MET' if ok else 'NOT met'}")
    if not parts:
        return "goal: none set ([goal] limits all empty)"
    return "goal " + "; ".join(parts) + f" -> {'MET' if verdict['met'] else 'NOT met'}"
