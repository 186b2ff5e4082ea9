"""The datasheet INS error model (seadrive.world.ins): the spectrum's two ends against the
closed forms, the variance accounting, seeding."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.signal import welch

from seadrive.config import DesignError
from seadrive.config.schema import Ins
from seadrive.world.ins import ARCSEC, axis_models, ins_error


def test_psd_at_10_hz_is_the_angle_random_walk():
    """Truth: above the aiding's corner the attitude error is integrated gyro white noise, one-sided
    PSD 2 N^2 / (2 pi f)^2 (IEEE Std 952); at 10 Hz, to 10 %, on the whole realised error
    (bias, slow error and random walk together), default datasheet INS."""
    ins = Ins()
    dt, dur = 1e-3, 240.0
    err = ins_error(ins, dur, seed=11, latitude_deg=0.0, dt=dt)
    x = err.on_grid()  # (axis, [angle, rate, accel], n)
    n_rad = math.radians(ins.arw_deg_rthr) / 60.0
    expect = 2.0 * n_rad**2 / (2.0 * math.pi * 10.0) ** 2
    for axis in range(3):
        f, p = welch(x[axis, 0], fs=1.0 / dt, nperseg=4096)
        band = (f > 9.0) & (f < 11.0)
        assert np.mean(p[band]) / expect == pytest.approx(1.0, rel=0.10)


def test_long_record_rms_is_the_datasheet_accuracy():
    """Truth: the RMS of the INS error over a long record is the datasheet accuracy
    sqrt(bias^2 + noise^2) per axis (heading times sec(latitude)), to 5 %. Short correlation time
    (3 s) so that a 20 000 s record is long; a random walk large enough to carry a third of the
    variance, so that its share is counted too."""
    ins = Ins(roll_noise_arcsec=40.0, pitch_noise_arcsec=40.0, heading_noise_arcsec=40.0,
              correlation_time_s=3.0, arw_deg_rthr=0.3)
    lat = 60.0
    models = axis_models(ins, lat)
    assert models[0].arw_variance / models[0].rms**2 == pytest.approx(0.30, abs=0.05)
    err = ins_error(ins, 20000.0, seed=5, latitude_deg=lat, dt=0.02)
    x = err.on_grid()[:, 0]
    for axis, k in ((0, 1.0), (1, 1.0), (2, 2.0)):  # sec(60 deg) = 2
        rms = math.sqrt(np.mean(x[axis] ** 2)) / ARCSEC
        assert rms == pytest.approx(k * math.hypot(25.5, 40.0), rel=0.05)


def test_same_seed_same_bits_and_prefix():
    ins = Ins()
    a = ins_error(ins, 2.0, seed=3, dt=5e-4)
    b = ins_error(ins, 2.0, seed=3, dt=5e-4)
    c = ins_error(ins, 2.0, seed=4, dt=5e-4)
    longer = ins_error(ins, 3.0, seed=3, dt=5e-4)
    assert np.array_equal(a.on_grid(), b.on_grid())
    assert not np.array_equal(a.on_grid(), c.on_grid())
    # a longer run starts with the shorter run's samples; the slow error does not depend on the length
    n = a.fast.shape[2]
    assert np.array_equal(longer.fast[:, :, :n], a.fast)
    assert all(np.array_equal(h1.omega, h2.omega) for h1, h2 in zip(a.slow, longer.slow, strict=True))


def test_rates_are_the_derivatives_of_the_angle():
    """The realised rate and acceleration rows are the time derivatives of the angle row (the
    reference needs consistent rates): the angle's central differences are the rate; the
    acceleration is continuous but rough (it carries the random walk's state), so the rate's
    increments over 5 ms equal the acceleration integrated over them."""
    err = ins_error(Ins(), 4.0, seed=1, dt=1e-4)
    x = err.on_grid()
    dt = err.dt
    m = 50
    for axis in range(3):
        d1 = (x[axis, 0, 2:] - x[axis, 0, :-2]) / (2 * dt)
        assert np.std(d1 - x[axis, 1, 1:-1]) < 0.01 * np.std(x[axis, 1])
        acc = x[axis, 2]
        inc = x[axis, 1, m::m] - x[axis, 1, :-m:m]
        trap = np.add.reduceat(0.5 * (acc[1:] + acc[:-1]) * dt, np.arange(0, acc.size - 1, m))[: inc.size]
        assert np.std(trap - inc) < 0.05 * np.std(inc)


def test_random_walk_larger_than_the_accuracy_is_refused():
    with pytest.raises(DesignError, match="arw_deg_rthr"):
        axis_models(Ins(arw_deg_rthr=0.5))


def test_first_order_model_is_kept_for_old_files():
    ins = dataclasses.replace(Ins(), noise_corner_hz=0.05)
    assert ins.kind == "first_order"
    err = ins_error(ins, 60.0, seed=0, dt=5e-4)
    assert err.fast is None
    # time-averaged RMS of its random part is exactly *_noise_arcsec (its construction)
    assert math.sqrt(err.slow[0].variance) / ARCSEC == pytest.approx(25.5, rel=1e-12)
