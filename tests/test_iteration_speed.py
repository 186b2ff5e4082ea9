"""The faster design loop gives the numbers of the slower one.

* the constant-vs-variable inertia comparison run in two forked processes equals the same
  comparison run in this process, number for number (the MPC case included);
* the MPC's models derived ahead (``prepare_elevations``, what the grid does before forking
  its points) leave a run unchanged, and the buckets asked for are those derived.
"""

from __future__ import annotations

import dataclasses as dc
import json
import math

import pytest


def _short(design, duration=1.5, settle=0.5):
    return dc.replace(design, simulation=dc.replace(design.simulation, duration_s=duration, settle_s=settle))


def test_compare_inertia_in_processes_equals_in_this_process(tushev, tmp_path, monkeypatch):
    from seadrive.jobs import simulate as job

    monkeypatch.setenv("SEADRIVE_RESULT_CACHE", "off")
    d = _short(tushev)
    one = job.job_compare_inertia(d, tmp_path / "one", quiet=True, el_deg=(30.0, 60.0), workers=1)["doc"]
    two = job.job_compare_inertia(d, tmp_path / "two", quiet=True, el_deg=(30.0, 60.0), workers=2)["doc"]
    assert [c["controller"] for c in two["cases"]] == [c[1] for c in job.inertia_cases(d)]
    assert json.dumps(one, sort_keys=True) == json.dumps(two, sort_keys=True)
    # not vacuous: the cases differ from each other and the loop moved
    rms = [c["results"][1]["los_rms_arcsec"] for c in two["cases"]]
    assert len(set(rms)) == len(rms) and all(r > 0 for r in rms)


def test_mpc_models_derived_ahead_leave_a_run_unchanged(tushev):
    pytest.importorskip("osqp")
    from seadrive.analysis.grid import _in_fork
    from seadrive.sim.simulator import Simulator
    from seadrive.world.targets import grid_point_target

    d = _short(tushev)
    tgt, lab = grid_point_target(d, 30.0, 40.0)
    plain = Simulator(d, "mpc")
    before = _in_fork(plain.run, tgt, label=lab)
    ahead = Simulator(d, "mpc")
    ctl = ahead.controller
    n0 = len(ctl._cache)
    buckets = ctl.prepare_elevations(math.radians(30.0), math.radians(50.0))
    assert buckets == ctl._key(math.radians(50.0)) - ctl._key(math.radians(30.0)) + 1
    assert len(ctl._cache) >= n0 + buckets - 1  # the derived models are kept (one may be the initial one)
    after = _in_fork(ahead.run, tgt, label=lab)
    for k in ("los", "azimuth", "elevation"):
        assert after.errors.stats[k].rms == before.errors.stats[k].rms
        assert after.errors.stats[k].max == before.errors.stats[k].max
    assert (after.torque == before.torque).all()
