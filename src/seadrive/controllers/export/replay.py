"""The back-to-back record: what the simulator's controller saw and commanded, sample by sample.

``replay.csv`` holds, for every drive sample of one closed-loop run, the controller's inputs
``y`` (:data:`seadrive.controllers.base.Y_LAYOUT`, as the simulator fed them: encoder readings
quantised and delayed, gyro, reference) and the torque commands the simulator's controller
returned. ``replay.c`` (:func:`seadrive.controllers.export.cgen.replay_c`) steps the exported
C over the inputs and compares. The inputs are rebuilt from the run (plant angles at the
sample times through the encoder's quantiser and the delay line, exactly as the simulator's
loop does it) and checked here against the run's own torques before anything is written
(:func:`check_symbolic`): the file is a faithful record, not a second simulation.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ...plant.sensors import encoder_reading
from .cgen import FIELDS

__all__ = ["COLUMNS", "controller_inputs", "check_symbolic", "replay_csv", "read_replay"]

#: Column names of ``replay.csv`` (units in the names).
COLUMNS: tuple[str, ...] = ("t_s", *(cf for _n, cf, _u, _d in FIELDS), "torque_az_nm", "torque_el_nm")


def controller_inputs(angles: NDArray[np.float64], encoder_step: tuple[float, float], delay_samples: int,
                      y_ext: NDArray[np.float64]) -> NDArray[np.float64]:
    """The controller's ``y`` at every sample of a run, as the simulator's loop formed it.

    Parameters
    ----------
    angles
        Plant load angles ``[az, el]`` at the sample times (rad), ``(n, 2)``.
    encoder_step
        Encoder quantum per axis (rad); 0 for an ideal encoder.
    delay_samples
        Measurement delay (samples): sample ``k`` sees the reading of ``k - m`` (the reading
        at ``t = 0`` before that, the drive at rest there before the run).
    y_ext
        The exogenous part (gyro, reference) as the loop fed it, ``(n, 9)``.

    Returns
    -------
    ndarray
        ``(n, 11)`` in :data:`~seadrive.controllers.base.Y_LAYOUT` order.
    """
    read = encoder_reading(angles, encoder_step)  # the loop's q * floor(a / q + 0.5)
    m = int(delay_samples)
    seen = np.vstack([np.repeat(read[:1], m, axis=0), read[: read.shape[0] - m]]) if m else read
    return np.hstack([seen, np.asarray(y_ext, float)])


def check_symbolic(fn, x0: NDArray[np.float64], Y: NDArray[np.float64], U: NDArray[np.float64]) -> float:
    """Max |u - U| (N m) of the CasADi update ``fn`` (``(x, y) -> (x_next, u)``) stepped from
    ``x0`` over the rows of ``Y``, against the recorded torques ``U`` ``(n, 2)``.

    Parameters
    ----------
    fn
        The controller's ``casadi.Function``.
    x0
        Its initial state.
    Y, U
        The recorded inputs ``(n, 11)`` and torques ``(n, 2)`` (N m).
    """
    n = Y.shape[0]
    if n == 0:
        return 0.0
    chunk = min(n, 10000)  # one mapaccum of a chunk, applied chunk by chunk: building one of 120 000 costs more
    roll = fn.mapaccum("replay", chunk)
    x = np.asarray(x0, float)
    yt = np.asarray(Y, float).T
    err = 0.0
    for i in range(0, n, chunk):
        yc = yt[:, i : i + chunk]
        if yc.shape[1] < chunk:
            roll = fn.mapaccum("replay", yc.shape[1])
        xs, u = roll(x, yc)
        x = np.asarray(xs, float)[:, -1]
        e = float(np.max(np.abs(np.asarray(u, float).T - U[i : i + chunk])))
        if not e <= err:  # a NaN is kept (and fails the caller's check)
            err = e
    return err


def replay_csv(t: NDArray[np.float64], Y: NDArray[np.float64], U: NDArray[np.float64], *, tolerance_nm: float,
               header: list[str]) -> str:
    """The text of ``replay.csv``: ``#`` lines (``header``, then ``tolerance_nm = ...``), the
    column names, one row per sample, every number as ``%.17g`` (read back bit for bit).

    Parameters
    ----------
    t, Y, U
        Sample times (s), controller inputs ``(n, 11)`` (SI), torque commands ``(n, 2)`` (N m).
    tolerance_nm
        The replay's tolerance (N m), written into the header.
    header
        Comment lines (without ``#``).
    """
    if Y.shape[0] != t.size or U.shape != (t.size, 2) or Y.shape[1] != len(FIELDS):
        raise ValueError(f"replay: expected t (n,), Y (n, {len(FIELDS)}), U (n, 2); got {t.shape}, {Y.shape}, {U.shape}")
    return csv_text(COLUMNS, np.column_stack([t, Y, U]), tolerance_nm=tolerance_nm, header=header)


def csv_text(columns, data: NDArray[np.float64], *, tolerance_nm: float, header: list[str]) -> str:
    """The text of a replay record: ``#`` lines (``header``, then ``tolerance_nm = ...``), the
    ``columns`` names, one row of ``data`` per sample, every number as ``%.17g``.

    Parameters
    ----------
    columns
        The column names.
    data
        The rows ``(n, len(columns))``.
    tolerance_nm
        The replay's tolerance (N m), written into the header.
    header
        Comment lines (without ``#``).
    """
    buf = io.StringIO()
    for line in header:
        buf.write(f"# {line}\n")
    buf.write(f"# tolerance_nm = {float(tolerance_nm)!r}\n")
    buf.write(",".join(columns) + "\n")
    np.savetxt(buf, data, fmt="%.17g", delimiter=",")
    return buf.getvalue()


def read_csv(path: str | Path) -> tuple[float | None, tuple[str, ...] | None, NDArray[np.float64] | None]:
    """``(tolerance_nm, column names, rows)`` of a replay record (:func:`csv_text`); ``None``
    for what the file lacks.

    Parameters
    ----------
    path
        The file.
    """
    tol, names, data = None, None, None
    with open(path) as fh:
        for line in fh:
            if line.startswith("#"):
                if "tolerance_nm =" in line:
                    tol = float(line.split("tolerance_nm =", 1)[1])
                continue
            names = tuple(line.strip().split(","))
            break
        if names is not None:
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    return tol, names, data


def read_replay(path: str | Path) -> tuple[float, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(tolerance_nm, t, Y, U)`` from a ``replay.csv``.

    Parameters
    ----------
    path
        The file.

    Raises
    ------
    ValueError
        The file has no ``tolerance_nm`` line or not the expected columns.
    """
    tol, names, data = read_csv(path)
    if tol is None or names != COLUMNS:
        raise ValueError(f"{path}: expected a 'tolerance_nm =' header line and the columns {','.join(COLUMNS)}")
    return tol, data[:, 0], data[:, 1:-2], data[:, -2:]
