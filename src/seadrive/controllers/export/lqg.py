"""The LQG drive controller's export: its state, its schedule table, its linear state spaces and
the descriptions (``controller.mat``, ``schedule.csv``, ``controller.json``, ``EXPORT.md``).

The C is made as for the cascade (:mod:`.cgen`): CasADi's code of the LQG's one symbolic update
(:meth:`seadrive.controllers.lqg.runtime.LqgController.symbolic`), the function the simulator
compiles, so the Kalman estimator with the encoder delay line, the LQ feedback with integral
action and anti-windup, the tracking and modelled-disturbance feed-forward, the torque limit
and the elevation schedule (CasADi's ``pw_lin`` of every number in the measured elevation,
held at the grid's ends) are the runtime's, operation for operation. What is LQG-specific is
here:

* :func:`state_names`: the state vector, in order, with units;
* :func:`schedule_table`: every number the update interpolates, one row per schedule
  elevation, one column per entry of the matrices with its unit;
* :func:`linear_controller`: the update differentiated at rest (the estimate on the tracking
  state of the measured angle, so that the torque is far from its limit), friction
  feed-forward off, through :func:`seadrive.controllers.export.mat.jacobian_system`; the
  minimal realisations and their checks are :func:`.mat.controller_state_spaces`'s;
* :func:`reported_margins`: the margins the LQG's synthesis reports at the plant input
  (:func:`seadrive.controllers.lqg.synthesis.lqg_robustness` on the design's plant at every
  grid elevation), written into ``controller.json`` beside the state spaces that reproduce them;
* :func:`describe`: the description files (the prose in :mod:`.lqg_doc`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import mat, tables

__all__ = ["c_meta", "state_names", "estimator_states", "schedule_columns", "schedule_table", "rest_state",
           "linear_controller", "grids", "reported_margins", "describe"]

#: Unit of a plant state kind as exponents of (N m, rad, s).
_DIM = {"angle": (0, 1, 0), "speed": (0, 1, -1), "torque": (1, 0, 0)}
_NAMES = ("nm", "rad", "s")
_HUMAN = ("N m", "rad", "s")


def _unit(num: tuple[int, int, int], den: tuple[int, int, int] = (0, 0, 0)) -> tuple[str, str]:
    """``(column token, human unit)`` of ``num / den`` (exponents of N m, rad, s), e.g.
    ``("nm_s_rad", "N m s/rad")``; ``("1", "1")`` when dimensionless."""
    e = [a - b for a, b in zip(num, den, strict=True)]

    def part(names, sign):
        out = []
        for nm, k in zip(names, e, strict=True):
            p = k * sign
            if p > 0:
                out.append(nm + (str(p) if p > 1 else ""))
        return out

    up, dn = part(_NAMES, 1), part(_NAMES, -1)
    hu, hd = part(_HUMAN, 1), part(_HUMAN, -1)
    token = "_".join(up or ["1"]) + ("_" + "_".join(dn) if dn else "")
    human = (" ".join(hu) or "1") + ("" if not hd else "/" + (hd[0] if len(hd) == 1 else "(" + " ".join(hd) + ")"))
    human = human.replace("rad2", "rad^2").replace("s2", "s^2")
    return token, human


def _labels(design, axis: str) -> list[str]:
    """State labels of the axis' plant model (:func:`seadrive.plant.linear.linear_model`)."""
    from ...plant.linear import linear_model

    dt = 1.0 / getattr(design.require("drive"), axis).sample_rate_hz
    labels = list(linear_model(design, axis, el=0.0, current_loop=True, dt=dt).state_labels)
    return ["load_angle" if lab == "angle" else lab for lab in labels]


def estimator_states(ctl, k: int) -> list[tuple[str, tuple[int, int, int], str]]:
    """The estimator state ``xa`` of axis ``k`` (0 azimuth, 1 elevation):
    ``(label, unit exponents (N m, rad, s), meaning)`` per state."""
    a0 = ctl.lqg.axes()[k][0]
    labels = _labels(ctl.design, a0.axis)
    if len(labels) != a0.n:
        raise RuntimeError(f"{a0.axis}: {len(labels)} state labels for a model of {a0.n} states")
    out = [(lab, _DIM[kind], f"estimate of the plant state {lab}") for lab, kind in zip(labels, a0.kinds, strict=True)]
    out += [(f"enc{i + 1}", (0, 1, 0), f"encoder delay line: the angle {i + 1} sample(s) ago")
            for i in range(a0.delay_samples)]
    out.append(("d", (1, 0, 0), "lumped disturbance torque on the "
                + ("motor" if ctl.spec.disturbance_at == "motor" else "load") + " (random walk)"))
    return out


def state_names(ctl) -> list[str]:
    """Names (with units) of the LQG's state vector, in order.

    Parameters
    ----------
    ctl
        The :class:`~seadrive.controllers.lqg.runtime.LqgController`.
    """
    names: list[str] = []
    for k, tag in enumerate(("az", "el")):
        for lab, dim, doc in estimator_states(ctl, k):
            names.append(f"{tag}_xp_{lab}_{_unit(dim)[0]} (a-priori {doc})")
        names.append(f"{tag}_angle_error_integral_rad_s (integral z of the angle error, held in saturation)")
    return tables.with_shared_states(ctl, names)


def c_meta(ctl) -> dict[str, Any]:
    """What :mod:`.cgen` needs beside the update: state names, title, delay, source line."""
    return {"state_names": state_names(ctl), "title": f"LQG drive controller ({ctl.lqg.schedule} gains)",
            "delay_samples": tuple(lst[0].delay_samples for lst in ctl.lqg.axes()),
            "source_note": "seadrive.controllers.lqg.runtime.LqgController.symbolic() (the synthesised LQG of both "
                           "axes),"}


def schedule_columns(ctl, k: int) -> list[tuple[str, str, str]]:
    """Per number of axis ``k``, in the order the update reads them
    (:func:`seadrive.controllers.lqg.runtime._flat`): ``(column, unit, meaning)``."""
    tag = ("az", "el")[k]
    st = estimator_states(ctl, k)
    n = ctl.lqg.axes()[k][0].n
    nm, rad = (1, 0, 0), (0, 1, 0)
    cols: list[tuple[str, str, str]] = []

    def add(name, num, den, doc):
        tok, hum = _unit(num, den)
        cols.append((f"{tag}_{name}_{tok}", hum, doc))

    for i, (li, di, _) in enumerate(st):
        for j, (lj, dj, _) in enumerate(st):
            add(f"Aa_{li}__{lj}", di, dj, f"estimator model Aa[{i}][{j}] (row {li}, column {lj})")
    for li, di, _ in st:
        add(f"Ba_{li}", di, nm, f"estimator model input Ba ({li} per N m of torque)")
    for lj, dj, _ in st:
        add(f"Cy_{lj}", rad, dj, f"measurement row Cy (encoder angle per {lj})")
    for li, di, _ in st:
        add(f"L_{li}", di, rad, f"Kalman gain L (current form) of {li}")
    for lj, dj, _ in st[:n]:
        add(f"Kx_{lj}", nm, dj, f"LQ state feedback on {lj} - its tracking value")
    add("Kz", nm, (0, 1, 1), "LQ feedback on the angle-error integral z")
    ins = (("r", rad), ("r1", (0, 1, -1)), ("r2", (0, 1, -2)), ("d", nm))
    outs = [(lab, dim) for lab, dim, _ in st[:n]] + [("u_ff", nm)]
    for i, (lo, do) in enumerate(outs):
        for j, (lin, din) in enumerate(ins):
            add(f"Tm_{lo}__{lin}", do, din, f"tracking map Tm[{i}][{j}]: [x_ref; u_ff] = Tm [r, r', r'', d]")
    cols.append((f"{tag}_inertia_kg_m2", "kg m^2", "axis inertia Jn of the gyro feed-forward"))
    return cols


def schedule_table(ctl) -> dict[str, Any]:
    """``{"el_deg", "columns", "units", "meaning", "rows"}``: one row per schedule elevation of
    the azimuth (``[controller.lqg] schedule``), every number the update uses for both axes
    (the elevation axis has one design: the same in every row).

    Parameters
    ----------
    ctl
        The :class:`~seadrive.controllers.lqg.runtime.LqgController`.
    """
    from ..lqg.runtime import _flat

    lqg = ctl.lqg
    columns, units, meaning = ["el_deg"], ["deg"], ["schedule elevation (measured, encoder)"]
    for k in range(2):
        for c, u, d in schedule_columns(ctl, k):
            columns.append(c)
            units.append(u)
            meaning.append(d)
    rows = []
    for i, e in enumerate(np.asarray(lqg.el, float)):
        row = [math.degrees(float(e))]
        for lst in lqg.axes():
            row += [float(v) for v in _flat(lst[i if len(lst) > 1 else 0])]
        rows.append(row)
    if len(rows[0]) != len(columns):
        raise RuntimeError(f"schedule table: {len(rows[0])} numbers for {len(columns)} columns")
    return {"el_deg": [r[0] for r in rows], "columns": columns, "units": units, "meaning": meaning, "rows": rows}


def rest_state(ctl, az: float, el: float) -> NDArray[np.float64]:
    """The LQG's state at rest at ``(az, el)`` (rad) after the first sample: per axis the
    estimate on the tracking state of the angle at zero rate (the first sample's start), the
    delay line on the angle, no disturbance, no integral; the gyro at rest; ``started = 1``."""
    x0 = np.zeros(ctl.n_state)
    off = 0
    for lst, ang in zip(ctl.lqg.axes(), (az, el), strict=True):
        a = lst[0] if len(lst) == 1 else ctl.lqg.at(lst[0].axis, el)
        n, m = a.n, a.delay_samples
        x0[off : off + n] = a.tm[:n, :] @ np.array([ang, 0.0, 0.0, 0.0])
        x0[off + n : off + n + m] = ang
        off += a.aa.shape[0] + 1
    x0[-1] = 1.0
    return x0


def _jacobian(ctl, k: int):
    """:func:`.mat.jacobian_function` of axis ``k`` of the LQG's update without friction
    feed-forward (a shallow copy with the cascade's option it uses off)."""
    c = copy.copy(ctl)
    c.cspec = dataclasses.replace(ctl.cspec, friction_feedforward=False)
    c._fn = None
    return mat.jacobian_function(c.symbolic(), k)


def linear_controller(ctl, axis: str, el: float, az: float = 0.0, *, _cache: dict | None = None):
    """The LQG's update differentiated at rest at ``(az, el)`` (rad), friction feed-forward off.

    Parameters
    ----------
    ctl
        The :class:`~seadrive.controllers.lqg.runtime.LqgController`.
    axis
        ``"azimuth"`` or ``"elevation"``.
    el, az
        The operating point (rad).

    Returns
    -------
    control.StateSpace
        All states, inputs :data:`seadrive.controllers.export.mat.FULL_INPUTS` of the axis,
        output its torque (N m). Not minimal.
    """
    if axis not in ("azimuth", "elevation"):
        raise ValueError(f"axis {axis!r}: expected 'azimuth' or 'elevation'")
    k = 0 if axis == "azimuth" else 1
    cache = {} if _cache is None else _cache
    if k not in cache:
        cache[k] = _jacobian(ctl, k)
    return mat.jacobian_system(cache[k], k, rest_state(ctl, az, el), az, el, ctl.dt)


def grids(ctl) -> dict[str, NDArray[np.float64]]:
    """Per axis the elevations (rad) of the state spaces: the synthesis' grid, where it reports
    the margins (:func:`seadrive.controllers.lqg.synthesis.el_grid`)."""
    from ..lqg.synthesis import el_grid

    g = np.asarray(el_grid(ctl.design), float)
    return {"azimuth": g, "elevation": g}


def reported_margins(ctl, grid: dict[str, NDArray[np.float64]]) -> dict[str, list[dict[str, Any]]]:
    """The margins the LQG's synthesis reports at the plant input, per axis and grid elevation
    (:func:`seadrive.controllers.lqg.synthesis.lqg_robustness` of the design at that elevation
    on the design's plant, as :func:`~seadrive.controllers.lqg.synthesis.design_lqg` does)."""
    from ..cascade.synthesis import plant_models
    from ..lqg.synthesis import lqg_robustness

    out: dict[str, list[dict[str, Any]]] = {}
    for axis in ("azimuth", "elevation"):
        rows = []
        for e in grid[axis]:
            r = lqg_robustness(ctl.lqg.at(axis, float(e)), plant_models(ctl.design, axis, float(e))[0])
            rows.append({"el_deg": math.degrees(float(e)), **r.to_dict()})
        out[axis] = rows
    return out


def describe(ctl, verification: dict[str, Any], extra: dict[str, Any]) -> tuple[dict[str, bytes], dict[str, Any]]:
    """``controller.mat``, ``schedule.csv``, ``EXPORT.md`` (bytes) and the ``controller.json``
    document of the LQG.

    Parameters
    ----------
    ctl
        The :class:`~seadrive.controllers.lqg.runtime.LqgController`.
    verification
        What was verified at export (C build, replay).
    extra
        Top-level entries of ``controller.json`` (versions, replay, files).

    Raises
    ------
    RuntimeError
        A minimal realisation is not exact (:func:`.mat.controller_state_spaces`).
    """
    from . import lqg_doc

    table = schedule_table(ctl)
    g = grids(ctl)
    cache: dict = {}  # one Jacobian function per axis for all the grid's elevations
    spaces = mat.controller_state_spaces(ctl, grids=g, linearize=lambda c, axis, el: linear_controller(
        c, axis, el, _cache=cache))
    margins = reported_margins(ctl, g)
    plants = mat.plant_family(ctl.design, g["azimuth"])
    doc = mat.mat_document(ctl, spaces, plants, {"schedule": table}, delay_samples=c_meta(ctl)["delay_samples"])
    doc["schedule"]["units"] = mat._cell(list(table["units"]))
    doc["margins_at_plant_input"] = {ax: {k: np.array([r[k] for r in rows], float)
                                          for k in ("el_deg", "gm_db", "pm_deg", "ms", "mt", "disk_margin")}
                                     for ax, rows in margins.items()}
    doc["definitions"]["feedback"] = (
        "tau = G(z) th: encoder angle of the axis (rad, as read, delayed) -> torque command (N m), the LQG "
        "(estimator, LQ feedback, integrator) linearised at rest at that elevation; G = -K(z); the loop broken "
        "at the plant input is L = -G P, its margins margins_at_plant_input")
    doc["definitions"]["schedule"] = ("values: one row per schedule elevation, the numbers of columns (units in "
                                      "units), linearly interpolated in the measured elevation, held at the ends")
    extra = {**extra, "verification": verification}
    meta = c_meta(ctl)
    jdoc = lqg_doc.controller_document(ctl, table, spaces, margins, extra, meta=meta,
                                       states=[estimator_states(ctl, k) for k in range(2)])
    files = {
        "controller.mat": mat.mat_bytes(doc),
        "schedule.csv": tables.schedule_csv(table).encode(),
        "EXPORT.md": lqg_doc.export_markdown(ctl, table, spaces, margins, extra, meta=meta).encode(),
    }
    return files, jdoc
