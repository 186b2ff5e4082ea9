"""What limits the closed-loop error: the design with one error term switched off."""

from __future__ import annotations

from ..config.errors import DesignError
from ..config.schema import Design

__all__ = [
    "TERMS",
    "POINTING_TERMS",
    "terms_for",
    "without",
]


# --------------------------------------------------------------------------------------
# switching terms off: the measured explanation of what limits the error
# --------------------------------------------------------------------------------------
TERMS = ("saturation", "sensor_noise", "delay", "resonance", "friction", "wind", "imbalance", "loads", "everything")
"""Terms :func:`without` can switch off, one at a time."""
#: the on-sky terms: the tracking camera's (with ``[tracker]``), the INS, the star tracker (with ``[attitude]``)
POINTING_TERMS = ("camera_noise", "camera_latency", "dropouts", "ins", "star_tracker")


def terms_for(design: Design) -> tuple[str, ...]:
    """The terms of the limiting-term study that apply to ``design``: :data:`TERMS`, then
    ``ins``, the camera's three with ``[tracker]`` and ``star_tracker`` with ``[attitude]``."""
    extra = ["ins"]
    if design.tracker is not None:
        extra = ["camera_noise", "camera_latency", "dropouts", *extra]
    if design.attitude is not None:
        extra.append("star_tracker")
    return TERMS[:-2] + tuple(extra) + TERMS[-2:]


def _perfect_ins(ins):
    import dataclasses as dc

    return dc.replace(ins, **{f.name: 0.0 for f in dc.fields(ins) if f.name.endswith("_arcsec")}, arw_deg_rthr=0.0)


def without(design: Design, term: str) -> Design:
    """A copy of ``design`` with one error term switched off (for the limiting-term study).

    ``saturation``: torque limits x1000; ``sensor_noise``: 40-bit encoders, noiseless and
    unbiased gyro, perfect INS; ``delay``: no measurement delay; ``resonance``: rigid
    mechanics; ``friction``: no dry (Coulomb, static) friction, viscous kept; ``wind``: no
    wind torque; ``imbalance``: no imbalance torque; ``loads``: friction, wind and imbalance
    together; ``everything``: all of the above (what is left is the response to the ship's
    motion and the reference itself). On-sky terms (:data:`POINTING_TERMS`): ``camera_noise``
    (no centroid noise), ``camera_latency`` (no latency; the outer loop is designed anew),
    ``dropouts`` (every frame has a centroid), ``ins`` (a perfect INS), ``star_tracker`` (a
    star tracker of 0.001 arcsec, no latency, always available).
    """
    import dataclasses as dc

    rep = dc.replace
    drv, loads = design.require("drive"), design.loads

    def drives(**kw):
        return rep(drv, azimuth=rep(drv.azimuth, **kw), elevation=rep(drv.elevation, **kw))

    def both(**kw):
        return rep(loads, azimuth=rep(loads.azimuth, **kw), elevation=rep(loads.elevation, **kw))

    if term == "saturation":
        big = dict(current_max_a=None)
        d2 = rep(
            drv,
            azimuth=rep(drv.azimuth, torque_max_nm=1000 * drv.azimuth.torque_max_nm, voltage_max_v=1e9, **big),
            elevation=rep(drv.elevation, torque_max_nm=1000 * drv.elevation.torque_max_nm, voltage_max_v=1e9, **big),
        )
        return rep(design, drive=d2)
    if term == "sensor_noise":
        return rep(design, drive=drives(encoder_bits=40, gyro_noise_deg_s_rthz=0.0, gyro_bias_deg_h=0.0),
                   ins=_perfect_ins(design.ins))
    if term == "ins":
        return rep(design, ins=_perfect_ins(design.ins))
    if term in ("camera_noise", "camera_latency", "dropouts"):
        tr = design.require("tracker")
        key = {"camera_noise": "noise_arcsec", "camera_latency": "latency_s", "dropouts": "dropout_probability"}[term]
        return rep(design, tracker=rep(tr, **{key: 0.0}))
    if term == "star_tracker":
        return rep(design, attitude=rep(design.require("attitude"), noise_arcsec=1e-3, latency_s=0.0, availability=1.0))
    if term == "delay":
        return rep(design, drive=drives(delay_s=0.0))
    if term == "resonance":
        return rep(design, drive=drives(mechanics="rigid"))
    if term == "friction":
        return rep(design, loads=both(dry_friction_nm=0.0, static_friction_nm=None))
    if term == "wind":
        return rep(design, loads=both(wind_amplitude_nm=0.0))
    if term == "imbalance":
        return rep(design, loads=both(imbalance_nm=0.0))
    if term == "loads":
        return without(without(without(design, "friction"), "wind"), "imbalance")
    if term == "everything":
        d2 = design
        for t in TERMS[:-2]:
            d2 = without(d2, t)
        return d2
    raise DesignError(f"term {term!r}: expected one of {', '.join(TERMS + POINTING_TERMS)}")
