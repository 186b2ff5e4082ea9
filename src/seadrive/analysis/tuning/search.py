"""The search: free parameters in a box (log or linear), multi-start from the design's own point
and seeded random points, a local method per start (a smooth one where the problem is smooth,
a derivative-free one on the exact nonsmooth problem), every evaluation recorded.

The exact problem is nonsmooth (a worst case over plants, margins read at crossovers, a
stability count): it is solved with :func:`scipy.optimize.minimize` ``method="Nelder-Mead"``
on ``cost + penalty * shortfall`` (the normalised margin shortfalls summed over the plants;
an unstable nominal loop adds a large constant), which is exact once the shortfall is zero.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Parameter",
    "Box",
    "Trial",
    "SearchResult",
    "multistart",
]


@dataclass(frozen=True)
class Parameter:
    """One free parameter: its design key, bounds and search scale.

    Attributes
    ----------
    key
        The design-file key it sets (``speed_bandwidth_hz``, ...).
    lo, hi
        Bounds in the key's own unit.
    log
        Searched in ``log(value)`` (positive parameters spanning decades).
    """

    key: str
    lo: float
    hi: float
    log: bool = True

    def to_search(self, v: float) -> float:
        """Value -> search coordinate."""
        v = min(max(v, self.lo), self.hi)
        return math.log(v) if self.log else v

    def from_search(self, s: float) -> float:
        """Search coordinate -> value (clipped to the bounds)."""
        v = math.exp(s) if self.log else s
        return min(max(v, self.lo), self.hi)

    @property
    def search_bounds(self) -> tuple[float, float]:
        """Bounds of the search coordinate."""
        return (math.log(self.lo), math.log(self.hi)) if self.log else (self.lo, self.hi)


@dataclass(frozen=True)
class Box:
    """The free parameters together."""

    params: tuple[Parameter, ...]

    def to_search(self, values: dict[str, float]) -> NDArray[np.float64]:
        """``{key: value}`` -> search vector."""
        return np.array([p.to_search(values[p.key]) for p in self.params])

    def values(self, s: NDArray[np.float64]) -> dict[str, float]:
        """Search vector -> ``{key: value}``."""
        return {p.key: p.from_search(float(x)) for p, x in zip(self.params, s, strict=True)}

    @property
    def bounds(self) -> list[tuple[float, float]]:
        """Search-space bounds."""
        return [p.search_bounds for p in self.params]


@dataclass
class Trial:
    """One evaluation: ``cost`` (the predicted worst-case error, arcsec), ``shortfall`` (0: every
    margin met on every plant), ``stable`` (the nominal loops), the start it belongs to."""

    start: int
    values: dict[str, float]
    cost: float
    shortfall: float
    stable: bool
    objective: float


@dataclass
class SearchResult:
    """All starts: every trial, the best feasible point (``None`` if none) and the time taken."""

    trials: list[Trial] = field(default_factory=list)
    best: Trial | None = None
    starts: list[dict[str, float]] = field(default_factory=list)
    wall_s: float = 0.0

    def feasible(self) -> list[Trial]:
        """Trials meeting every constraint, best first."""
        return sorted((t for t in self.trials if t.shortfall == 0 and t.stable), key=lambda t: t.cost)


def multistart(
    box: Box,
    x0: dict[str, float],
    evaluate: Callable[[dict[str, float]], tuple[float, float, bool]],
    *,
    starts: int,
    seed: int,
    max_evaluations: int,
    penalty: float = 10.0,
    spread: float = 0.5,
    smooth: Callable[[dict[str, float]], dict[str, float]] | None = None,
    progress: Callable[[str], None] | None = None,
) -> SearchResult:
    """Minimise ``cost`` subject to ``shortfall == 0`` and ``stable`` from ``starts`` points.

    Parameters
    ----------
    box
        The free parameters.
    x0
        The design's own values (always the first start).
    evaluate
        ``values -> (cost, shortfall, stable)``.
    starts
        Number of starts; the others are ``x0`` moved by ``spread`` (search units, i.e. a factor
        ``e^spread`` on a log parameter) uniformly at random, seeded by ``seed``.
    max_evaluations
        Evaluations per start.
    penalty
        Weight of the shortfall in the objective.
    smooth
        Optional first stage per start: ``values -> values`` (a gradient method on a smooth
        version of the problem); the derivative-free search then starts from its point when
        that is better on the exact objective.
    progress
        Called with a line after each start.
    """
    from scipy.optimize import minimize

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    res = SearchResult()
    s0 = box.to_search(x0)
    lo = np.array([b[0] for b in box.bounds])
    hi = np.array([b[1] for b in box.bounds])
    points = [s0] + [np.clip(s0 + rng.uniform(-spread, spread, s0.size), lo, hi) for _ in range(starts - 1)]
    for k, sp in enumerate(points):
        res.starts.append(box.values(sp))

        def fun(s: NDArray[np.float64], k: int = k) -> float:
            vals = box.values(np.clip(s, lo, hi))
            cost, short, stable = evaluate(vals)
            obj = cost + penalty * short + (0.0 if stable else 100.0)
            if not math.isfinite(obj):
                obj = 1e6
            res.trials.append(Trial(k, vals, cost, short, stable, obj))
            return obj

        if smooth is not None:
            f0 = fun(sp)
            try:
                sm = box.to_search(smooth(box.values(sp)))
            except (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError):
                sm = sp
            if fun(sm) < f0:
                sp = sm
        simplex = np.vstack([sp] + [np.clip(sp + np.eye(sp.size)[i] * 0.2 * np.where(sp + 0.2 <= hi, 1, -1), lo, hi)
                                    for i in range(sp.size)])
        minimize(fun, sp, method="Nelder-Mead", bounds=list(zip(lo, hi, strict=True)),
                 options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-5, "initial_simplex": simplex})
        if progress is not None:
            feas = [t for t in res.trials if t.start == k and t.shortfall == 0 and t.stable]
            best = min((t.cost for t in feas), default=math.nan)
            progress(f"  start {k + 1}/{len(points)}: {sum(t.start == k for t in res.trials)} evaluations, "
                     f"best feasible {best:.4g} arcsec")
    feas = res.feasible()
    res.best = feas[0] if feas else None
    res.wall_s = time.perf_counter() - t0
    return res


def trial_dict(t: Trial) -> dict[str, Any]:
    """JSON form of a trial."""
    return {"start": t.start, "values": t.values, "cost_arcsec": t.cost, "shortfall": t.shortfall, "stable": t.stable}
