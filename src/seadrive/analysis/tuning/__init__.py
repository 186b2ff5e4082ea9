"""Tuning by optimisation over the plant family and an uncertainty set (``seadrive tune``).

A controller's free parameters (the cascade's ``[controller.cascade.<axis>]`` targets and
ratios, the LQG's ``[controller.lqg]`` weights) are searched to minimise the predicted
worst-case drive error over the study's elevations and the ``[tune]`` set of plants
(stiffness, inertias, friction, delay), driven by the design's own reference (the harmonic
ship motion's deck-frame reference, exactly) and disturbance (the wind spectrum, the encoder
quantisation), with every margin (GM, PM, Ms of the controller's section, Mt and the disk
margin of ``[tune]``) a hard constraint at every plant. Multi-start (the design's own point
and seeded random points); per start a smooth stage with CasADi gradients where the problem is
smooth (the cascade: :class:`~seadrive.analysis.tuning.smooth.SmoothCascade`) and a
derivative-free one on the exact, nonsmooth problem (Nelder-Mead,
:func:`~seadrive.analysis.tuning.search.multistart`). The result is checked on every study
elevation and every plant with the exact margins and the Nyquist count.

Modules: ``plants`` (the set and its frequency responses), ``evaluate`` (a candidate's
predicted error and margins), ``search`` (multi-start), ``cascade``/``lqg`` (each controller's
parameters and problem), ``smooth`` (the CasADi stage), ``driver`` (:func:`tune`), ``plots``.
"""

from .driver import TuneResult, tune
from .plants import PlantCase, tune_spec, uncertainty_cases

__all__ = [
    "tune",
    "TuneResult",
    "PlantCase",
    "tune_spec",
    "uncertainty_cases",
]
