"""Result objects in python-control's style: each has ``.to_dict()`` (its command's JSON document)
and ``.plot()``; the jobs write what those methods give.

Truths checked: the grid result's document is the ``simulate_grid.json`` layout and its worst
point is the arg-max of the map; the sweep result is the sequence of its records and its
document is their summary (Student's interval of a known sample); a grid demand draws the seven
figures of ``seadrive reference`` and refuses an unknown quantity; the cascade design's
``to_dict`` is ``design.json`` (tests/test_golden.py holds it to the stored copy).
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import seadrive as sd  # noqa: E402
from seadrive.analysis.grid import GridResult  # noqa: E402
from seadrive.analysis.sweep import SweepResult, summarise  # noqa: E402
from seadrive.controllers.cascade.synthesis import CascadeDesign  # noqa: E402
from seadrive.reference.demand import Demand  # noqa: E402


@pytest.mark.parametrize("cls", [sd.StudyResult, sd.Reference, Demand, CascadeDesign, sd.SimResult, GridResult,
                                 SweepResult])
def test_every_result_has_to_dict_and_plot(cls):
    assert callable(getattr(cls, "to_dict", None)) and callable(getattr(cls, "plot", None)), cls.__name__


def _grid() -> GridResult:
    az, el = [0.0, 40.0, 80.0], [30.0, 60.0]
    rms = [[0.2, 0.9, 0.4], [0.3, 0.5, 1.7]]  # worst RMS at (az 80, el 60)
    mx = [[9.0, 1.0, 2.0], [3.0, 4.0, 5.0]]  # worst max at (az 0, el 30)
    pe = {k: {"rms": rms, "p95": rms, "max": mx} for k in ("los", "total_los", "azimuth", "elevation")}
    zero = [[0.0] * 3, [0.0] * 3]
    return GridResult(controller="cascade", variable_inertia=True, settle_s=10.0, az_deg=az, el_deg=el,
                      azimuth_of="line_of_sight", pointing_error_arcsec=pe,
                      torque_peak_nm={"azimuth": zero, "elevation": zero},
                      saturated_fraction={"azimuth": zero, "elevation": zero},
                      goal_met=[[False, False, True], [True, True, False]], wall_s=1.0, workers=2, design_name="x")


def test_grid_result_document_and_worst_point():
    g = _grid()
    doc = g.to_dict()
    assert list(doc) == ["controller", "variable_inertia", "settle_s", "grid", "pointing_error_arcsec",
                         "torque_peak_nm", "saturated_fraction", "goal_met", "wall_s", "workers"]
    assert doc["grid"] == {"az_deg": [0.0, 40.0, 80.0], "el_deg": [30.0, 60.0], "azimuth_of": "line_of_sight"}
    assert g.worst_point("rms") == (80.0, 60.0)
    assert g.worst_point("max") == (0.0, 30.0)
    fig = g.plot("max")
    assert "MAX" in fig.axes[0].get_title() and "goal 5" in fig.axes[0].get_title()
    plt.close(fig)
    with pytest.raises(ValueError, match="expected 'rms' or 'max'"):
        g.plot("p50")


def _records() -> list[dict]:
    vals = [1.0, 2.0, 3.0, 4.0, 5.0]
    recs = [{"id": str(i), "index": i, "params": {"controller": None, "sea_state": 5, "heading_deg": 180.0},
             "metrics": {"m": v}} for i, v in enumerate(vals)]
    recs.append({"id": "5", "index": 5, "params": {"controller": None, "sea_state": 5, "heading_deg": 180.0},
                 "metrics": {}, "error": "boom"})
    return recs


def test_sweep_result_is_its_records_and_their_summary():
    recs = _records()
    res = SweepResult(recs, design_name="d", job="disturbances")
    assert len(res) == 6 and res[2] is recs[2] and list(res) == recs and res[-1]["error"] == "boom"
    doc = res.to_dict()
    assert doc == {**summarise(recs), "design": "d", "job": "disturbances"}
    st = doc["groups"][0]["stats"]["m"]
    # mean 3, s = sqrt(2.5), t(0.975, 4) = 2.776 (table): half width 1.963
    assert st["n"] == 5 and st["mean"] == 3.0
    assert st["ci95"][1] - 3.0 == pytest.approx(2.776 * math.sqrt(2.5) / math.sqrt(5), rel=1e-3)
    assert doc["failed"] == [{"id": "5", "error": "boom"}]
    assert res.metrics == ["m"]
    fig = res.plot("m")
    assert fig.axes[0].get_title() == "d: 6 cases"
    plt.close(fig)
    with pytest.raises(ValueError, match="expected one of m"):
        res.plot("los_rms_arcsec")


def test_grid_demand_draws_the_reference_figures():
    n_el, n_az = 2, 3
    z = np.arange(n_el * n_az, dtype=float).reshape(n_el, n_az)
    dem = Demand(az_deg=np.array([0.0, 45.0, 90.0]), el_deg=np.array([30.0, 60.0]), az_rate=z * 1e-3,
                 az_accel=z, az_torque=100 * z, el_rate=z * 1e-3, el_accel=z, el_torque=10 * z,
                 keyhole=np.zeros((n_el, n_az), bool), trackable=z < 4,
                 limits={"azimuth_speed_max_deg_s": 45.0, "azimuth_torque_max_nm": 300.0,
                         "elevation_speed_max_deg_s": 30.0, "elevation_torque_max_nm": 200.0},
                 highest_el_deg=[65.0, 61.2, None], limited_by=["", "azimuth torque", "lowest grid elevation"])
    figs = dem.figures("d")
    assert list(figs) == ["reference_az_rate", "reference_az_accel", "reference_az_torque", "reference_el_rate",
                          "reference_el_accel", "reference_el_torque", "reference_trackable"]
    assert figs["reference_az_torque"].axes[0].get_title().endswith("— d")
    for f in figs.values():
        plt.close(f)
    with pytest.raises(ValueError, match="expected 'trackable' or one of"):
        dem.plot("az_jerk")


def test_grid_map_outlines_exactly_the_cells_above_the_goal():
    """The goal on a grid map is drawn as the outline of each cell above it (not a contour
    interpolated between grid points): one red rectangle per such cell, spanning that cell."""
    from matplotlib.patches import Rectangle

    from seadrive.io.plots import grid_map

    az, el = [0.0, 10.0, 20.0], [0.0, 30.0]
    z = np.array([[1.0, 6.0, 2.0], [5.0, 7.5, np.nan]])  # 5.0 is at the goal, not above it
    fig = grid_map(az, el, z, title="t", zlabel="z", contours=(5.0,))
    rects = [p for p in fig.axes[0].patches if isinstance(p, Rectangle) and p.get_edgecolor()[:3] == (1.0, 0.0, 0.0)]
    cells = sorted((round(r.get_x() + r.get_width() / 2, 9), round(r.get_y() + r.get_height() / 2, 9)) for r in rects)
    assert cells == [(10.0, 0.0), (10.0, 30.0)]
    assert all(math.isclose(r.get_width(), 10.0) and math.isclose(r.get_height(), 30.0) for r in rects)
    plt.close(fig)
