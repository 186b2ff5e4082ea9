"""Drive controllers behind one interface, so the simulator never knows which design it runs.

The interface
-------------
A :class:`Controller` is discrete, runs at ``dt`` (s), and maps one :class:`Measurement`
(what the drive electronics see at a sample) to the two motor torque commands (N m,
``[azimuth, elevation]``)::

    ctrl.reset()
    u = ctrl.step(measurement)        # ndarray (2,), N m

Controllers whose update can be written as CasADi expressions (the classical designs)
subclass :class:`SymbolicController`: they define the state size, the initial state and
one symbolic update ``(x, y) -> (x_next, u)``. ``step`` then evaluates that same function,
and the simulator can compile the whole closed loop (plant + controller) once with CasADi
(``mapaccum``) instead of calling Python at every sample: one definition serves both.
Controllers that cannot (MPC solving a QP at every sample) implement ``step`` directly.

The measurement vector
----------------------
``y`` (for the symbolic form) is laid out as :data:`Y_LAYOUT`, all SI, deck frame:
encoder angles ``az, el`` (rad, quantised and delayed by the simulator), the gyro's ship
body rates ``p, q, r`` (rad/s, noisy and biased), and the reference at this sample: angles
``ref_az, ref_el`` (rad), rates (rad/s) and accelerations (rad/s^2).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Y_LAYOUT",
    "N_Y",
    "Measurement",
    "Controller",
    "SymbolicController",
    "one_sample_period",
    "mount_frame",
    "scheduled_numbers",
]


Y_LAYOUT: tuple[str, ...] = (
    "az",
    "el",
    "p",
    "q",
    "r",
    "ref_az",
    "ref_el",
    "ref_az_rate",
    "ref_el_rate",
    "ref_az_accel",
    "ref_el_accel",
)


N_Y = len(Y_LAYOUT)


@dataclass(frozen=True)
class Measurement:
    """What the drive controller sees at one sample (SI, deck frame).

    Attributes
    ----------
    t
        Sample time (s).
    angle
        Encoder angles ``[az, el]`` (rad), quantised and delayed.
    gyro
        Measured ship body angular rates ``[p, q, r]`` (rad/s).
    ref_angle, ref_rate, ref_accel
        Reference ``[az, el]`` angles (rad), rates (rad/s), accelerations (rad/s^2).
    """

    t: float
    angle: NDArray[np.float64]
    gyro: NDArray[np.float64]
    ref_angle: NDArray[np.float64]
    ref_rate: NDArray[np.float64]
    ref_accel: NDArray[np.float64]

    def vector(self) -> NDArray[np.float64]:
        """The measurement as the ``y`` vector of :data:`Y_LAYOUT`."""
        return np.concatenate([self.angle, self.gyro, self.ref_angle, self.ref_rate, self.ref_accel])


class Controller(ABC):
    """A discrete two-axis drive controller.

    Attributes
    ----------
    name
        Short name used in outputs (``"cascade"``, ``"mpc"``, ...).
    dt
        Sample period (s).
    """

    name: str = "controller"
    dt: float

    @abstractmethod
    def reset(self) -> None:
        """Return to the initial state (before the first sample)."""

    @abstractmethod
    def step(self, m: Measurement) -> NDArray[np.float64]:
        """One sample: the measurement in, the torque commands ``[az, el]`` (N m) out."""

    def hold_periods(self) -> int:
        """Drive periods, counted from the sample just stepped, over which the torque the last
        :meth:`step` returned stays as it is whatever the measurements in between (optional).

        Asked by the simulator right after each :meth:`step`. ``h > 1`` promises that the
        next ``h - 1`` calls of :meth:`step` return the same torque (a controller solving
        every ``decim``-th sample and holding in between, as the MPCs do unless in
        fallback). The simulator then advances the plant ``h`` periods in one compiled call
        and afterwards still calls :meth:`step` at each of those samples with the exact
        measurement it would have seen; a broken promise only costs time (the plant is
        advanced again from that sample), never a different result. Default 1: every
        sample may change the torque.
        """
        return 1


class SymbolicController(Controller):
    """A controller defined by one CasADi update ``(x, y) -> (x_next, u)``.

    Subclasses set ``n_state`` and implement :meth:`x0` and :meth:`symbolic`.
    """

    n_state: int

    def __init__(self) -> None:
        self._fn = None
        self._x: NDArray[np.float64] | None = None

    @abstractmethod
    def x0(self) -> NDArray[np.float64]:
        """Initial controller state, shape ``(n_state,)``."""

    @abstractmethod
    def symbolic(self):  # -> casadi.Function
        """CasADi ``Function('ctrl', [x, y], [x_next, u])`` with ``x`` of size ``n_state``,
        ``y`` of size :data:`N_Y` laid out as :data:`Y_LAYOUT`, ``u`` of size 2 (N m)."""

    def reset(self) -> None:
        self._x = np.asarray(self.x0(), float).copy()

    def step(self, m: Measurement) -> NDArray[np.float64]:
        if self._fn is None:
            self._fn = self.symbolic()
        if self._x is None:
            self.reset()
        x_next, u = self._fn(self._x, m.vector())
        self._x = np.asarray(x_next, float).reshape(-1)
        return np.asarray(u, float).reshape(-1)


def one_sample_period(design, what: str) -> float:
    """The sample period (s) shared by both axes of ``[drive]``.

    Parameters
    ----------
    design
        The design (its ``[drive]`` section is required).
    what
        The controller, for the :class:`~seadrive.config.errors.DesignError` raised when the
        axes' ``sample_rate_hz`` differ.
    """
    from ..config.errors import DesignError

    drv = design.require("drive")
    dt = 1.0 / drv.azimuth.sample_rate_hz
    if abs(drv.elevation.sample_rate_hz * dt - 1) > 1e-12:
        raise DesignError(f"{design.source}: [drive]: {what} needs one sample_rate_hz for both axes")
    return dt


def mount_frame(design) -> tuple[NDArray[np.float64], float]:
    """The mount's tilt rotation (3x3) and azimuth offset (rad) of ``[mount]``.

    Parameters
    ----------
    design
        The design.
    """
    from ..geometry import _tilt_rotation

    mt = design.mount
    return (_tilt_rotation(np.radians(mt.tilt_deg), np.radians(mt.tilt_azimuth_deg)),
            np.radians(mt.azimuth_offset_deg))


def scheduled_numbers(table: NDArray[np.float64], grid: NDArray[np.float64], el, *, exact: bool) -> list:
    """Columns of ``table`` as CasADi expressions of the measured elevation: a constant where a
    column does not change along the grid, else linear interpolation clamped to the grid.

    Parameters
    ----------
    table
        One row per elevation of ``grid``, one column per number.
    grid
        The schedule's elevations (rad), increasing.
    el
        The measured elevation (rad), a CasADi expression.
    exact
        "Does not change" means equal values; else :func:`numpy.allclose` (its default
        tolerances).
    """
    import casadi as ca

    def same(a, b) -> bool:
        return bool(np.all(a == b)) if exact else bool(np.allclose(a, b))

    if table.shape[0] < 2 or grid.size < 2 or same(table, table[0]):
        return [ca.SX(float(v)) for v in table[0]]
    elc = ca.fmin(ca.fmax(el, float(grid[0])), float(grid[-1]))
    out = []
    for j in range(table.shape[1]):
        col = table[:, j]
        out.append(ca.SX(float(col[0])) if same(col, col[0]) else ca.pw_lin(elc, ca.DM(grid), ca.DM(col)))
    return out
