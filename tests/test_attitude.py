"""Star-tracker-aided attitude (seadrive.world.attitude): the Kalman filter's steady state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from seadrive.config.schema import Attitude, Ins
from seadrive.world.attitude import AxisFilter, fuse, run_filter
from seadrive.world.ins import ARCSEC, axis_models, ins_error


def _truth(filt: AxisFilter, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The filter's own process model realised exactly: the INS error at each fix's measurement
    time and at its arrival (``latency`` later)."""
    rng = np.random.default_rng(seed)
    p1, q1 = filt.discrete(filt.latency)
    p2, q2 = filt.discrete(filt.period - filt.latency)
    l1 = np.linalg.cholesky(q1 + 1e-40 * np.eye(6))
    l2 = np.linalg.cholesky(q2 + 1e-40 * np.eye(6))
    _a, _b, c = filt.system()
    x = np.linalg.cholesky(filt.prior()) @ rng.standard_normal(6)
    at_meas, at_arr = np.empty(n), np.empty(n)
    for k in range(n):
        at_meas[k] = (c @ x).item()
        x = p1 @ x + l1 @ rng.standard_normal(6)
        at_arr[k] = (c @ x).item()
        x = p2 @ x + l2 @ rng.standard_normal(6)
    return at_meas, at_arr


@pytest.mark.parametrize("latency", [0.0, 0.03, 0.09])
def test_fused_error_variance_is_the_steady_state_covariance(latency):
    """Truth: on a still ship the fused attitude error (INS error minus the filter's estimate,
    carried to the fix's arrival) has the variance the filter predicts, C P C' of the
    steady-state Riccati solution (python-control dlqe, updated, carried over the latency); to
    10 % (measured: a few %). The 90 ms latency is there so that the carrying over counts: it adds
    19 % to the predicted variance (30 ms: 6 %, inside the tolerance)."""
    m = axis_models(Ins(arw_deg_rthr=0.02), 0.0)[0]  # a random walk large enough to matter
    filt = AxisFilter(m, period=0.1, noise=2.0 * ARCSEC, latency=latency)
    n = 15_000
    e_meas, e_arr = _truth(filt, n, seed=7)
    v = np.random.default_rng(8).standard_normal(n) * filt.noise
    xs = run_filter(filt, e_meas + v, np.ones(n, bool))
    p1, _q = filt.discrete(latency)
    _a, _b, c = filt.system()
    fused = e_arr - (xs @ (c @ p1).T).reshape(-1)
    emp = float(np.var(fused[3000:]))
    pred = filt.steady_state()["rms"] ** 2
    assert emp / pred == pytest.approx(1.0, rel=0.10)
    # and the fusion is worth having: well below the INS's own error
    assert math.sqrt(pred) < 0.2 * math.hypot(m.bias, m.rms)


def test_fuse_on_the_drive_grid():
    """The run-level fusion: seeded; the corrected attitude error (INS error minus the estimate)
    is far below the INS error once the filter has converged; frames without a solution are
    skipped."""
    ins = Ins()
    dt, dur = 5e-4, 30.0
    err = ins_error(ins, dur, seed=1, dt=dt)
    n = err.fast.shape[2]
    att = Attitude(rate_hz=10.0, noise_arcsec=2.0, latency_s=0.05, availability=0.7, seed=3)
    a = fuse(att, err, n)
    b = fuse(att, err, n)
    assert np.array_equal(a.estimate, b.estimate)
    assert a.fixes == 299 and 0.6 * a.fixes < a.used < 0.8 * a.fixes  # the first fix arrives at 0.15 s
    e = err.on_grid(n)[:, 0]
    resid = e - a.estimate[:, 0]
    late = slice(n // 2, None)
    for i in range(3):
        assert np.sqrt(np.mean(resid[i, late] ** 2)) < 0.2 * np.sqrt(np.mean(e[i, late] ** 2))
