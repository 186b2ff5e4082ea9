"""The outer loop on the tracking camera (seadrive.outer): the camera-rate plant, margins with the
camera's delay, the noise-to-output transfer, the bandwidth reduction."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from seadrive.config import DesignError
from seadrive.config.schema import Tracker
from seadrive.controllers.outer import InnerLoop, camera_plant, design_outer_loop, lifted_plant
from seadrive.plant.camera import CameraSpec
from seadrive.units import ARCSEC

DT = 5e-4


def _lag(bandwidth_hz: float) -> tuple[float, control.StateSpace]:
    """A first-order drive loop y[k+1] = a y[k] + (1 - a) r[k]."""
    a = math.exp(-2 * math.pi * bandwidth_hz * DT)
    return a, control.ss([[a]], [[1 - a]], [[1.0]], [[0.0]], DT)


def _cam(latency: int, exposure: int = 4) -> CameraSpec:
    return CameraSpec(dt=DT, frame=20, exposure=exposure, latency=latency, noise=0.3 * ARCSEC, fov=300 * ARCSEC)


def _tracker(**kw) -> Tracker:
    base = dict(rate_hz=100.0, exposure_s=0.002, fov_arcsec=300.0, bandwidth_hz=1.0, phase_margin_deg=10.0,
                gain_margin_db=1.0)
    base.update(kw)
    return Tracker(**base)


def test_alias_sum_equals_the_lifted_state_space():
    """Two computations of the camera-rate plant agree: the downsampling alias sum of the
    drive-rate chain and python-control's lifted state space (A^F) evaluated at the same points."""
    _a, t = _lag(5.0)
    il = InnerLoop(0.0, t)
    for lat in (0, 13, 20, 47):
        cam = _cam(lat, exposure=3)
        theta = np.array([0.01, 0.2, 1.0, 2.5, 3.1])
        pc = camera_plant(il, cam, theta)
        pl = lifted_plant(t, cam)
        ref = np.array([complex(pl(np.exp(1j * th))) for th in theta])
        assert np.abs(pc - ref).max() < 1e-9 * np.abs(ref).max()


def test_latency_lowers_the_phase_margin_by_360_fc_latency():
    """Truth: a pure delay L in the camera path leaves |L_c| (and so the gain and the crossover
    f_c) as it is and lowers the phase margin by 360 f_c L degrees; to 0.5 deg."""
    _a, t = _lag(5.0)
    inner = {"x": [InnerLoop(0.0, t)], "y": [InnerLoop(0.0, t)]}
    base = design_outer_loop(_tracker(), _cam(0), inner).worst()
    for lat in (10, 20, 50):  # 5, 10, 25 ms
        d = design_outer_loop(_tracker(), _cam(lat), inner)
        lp = d.worst()
        assert lp.gain == pytest.approx(base.gain, rel=1e-3)
        assert lp.crossover_hz == pytest.approx(base.crossover_hz, rel=1e-3)
        drop = 360.0 * lp.crossover_hz * lat * DT
        assert base.phase_margin_deg - lp.phase_margin_deg == pytest.approx(drop, abs=0.5)


def _simulate(a: float, cam: CameraSpec, g: float, sigma: float, frames: int, seed: int) -> np.ndarray:
    """The outer loop on the first-order drive loop, sample by sample at the drive rate: target at
    0, image error -y averaged over the exposure, delayed, noisy; c += g m at each arrival, held."""
    f, e, lat = cam.frame, cam.exposure, cam.latency
    rng = np.random.default_rng(seed)
    n = f * (frames + 1) + lat + 1
    y = np.zeros(n)
    c, cur = 0.0, 0
    for j in range(frames):
        ka = f - 1 + lat + j * f
        y[cur : ka + 1] = c + (y[cur] - c) * a ** np.arange(ka - cur + 1)  # constant input c since cur
        ke = ka - lat
        m = -y[ke - e + 1 : ke + 1].mean() + sigma * rng.standard_normal()
        c += g * m
        cur = ka
    return y[:cur]


def test_camera_noise_alone_gives_the_predicted_on_sky_rms():
    """Truth: with only centroid noise, the on-sky error's RMS (at the drive rate) is sigma times
    the closed loop's noise gain sqrt((1/2 pi) int |H T|^2 |N_c|^2 / F): to 10 % (measured: a few %)."""
    a, t = _lag(5.0)
    cam = _cam(20)
    inner = {"x": [InnerLoop(0.0, t)], "y": [InnerLoop(0.0, t)]}
    d = design_outer_loop(_tracker(bandwidth_hz=1.0), cam, inner)
    lp = d.worst()
    sigma = cam.noise
    y = _simulate(a, cam, lp.gain, sigma, frames=40_000, seed=2)
    rms = math.sqrt(np.mean(y[20_000:] ** 2))
    assert rms / (sigma * lp.noise_gain) == pytest.approx(1.0, rel=0.10)
    # both axes together: the on-sky (los) RMS is the root sum of squares
    assert d.noise_rms() == pytest.approx(math.sqrt(2) * sigma * lp.noise_gain, rel=1e-12)


def test_bandwidth_is_lowered_until_the_margins_hold():
    _a, t = _lag(2.0)
    inner = {"x": [InnerLoop(0.0, t)], "y": [InnerLoop(0.0, t)]}
    d = design_outer_loop(_tracker(bandwidth_hz=5.0, phase_margin_deg=45.0, gain_margin_db=6.0), _cam(20), inner)
    assert d.bandwidth_hz < 5.0
    w = d.worst()
    assert w.phase_margin_deg >= 45.0 and d.worst("gain_margin_db").gain_margin_db >= 6.0 and w.stable
    # and the loop one step faster than the design would not have held
    assert d.bandwidth_hz / 0.85 <= 5.0 + 1e-12


def test_impossible_margins_are_refused():
    _a, t = _lag(0.05)
    inner = {"x": [InnerLoop(0.0, t)], "y": [InnerLoop(0.0, t)]}
    with pytest.raises(DesignError, match="bandwidth_hz"):
        design_outer_loop(_tracker(bandwidth_hz=5.0, phase_margin_deg=89.9), _cam(0), inner)
