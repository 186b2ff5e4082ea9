"""The tracking camera (seadrive.camera): geometry, exposure, latency, noise, field, dropouts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from seadrive.config import DesignError
from seadrive.config.schema import Tracker
from seadrive.geometry import unit_vector
from seadrive.plant.camera import CameraSpec, events, image_error, measure
from seadrive.units import ARCSEC


def test_image_coordinates_are_the_offsets_on_the_sky():
    """Truth: a target displaced in elevation by d is at y = d exactly (a rotation in the
    elevation plane), x = 0; displaced in azimuth by a, x = atan2(cos el sin a, cos^2 el cos a +
    sin^2 el) (the gnomonic projection), ~ a cos el for small a; the boresight is at (0, 0)."""
    az, el = 0.7, 0.9
    d = 100 * ARCSEC
    xy = image_error(az, el, unit_vector(az, el + d))
    assert xy[1] == pytest.approx(d, rel=1e-12) and abs(xy[0]) < 1e-15
    assert np.abs(image_error(az, el, unit_vector(az, el))).max() < 1e-15
    a = 200 * ARCSEC
    xy = image_error(az, el, unit_vector(az + a, el))
    ce, se = math.cos(el), math.sin(el)
    assert xy[0] == pytest.approx(math.atan2(ce * math.sin(a), ce * ce * math.cos(a) + se * se), rel=1e-12)
    assert xy[0] == pytest.approx(a * ce, rel=1e-6)


def _spec(**kw) -> CameraSpec:
    base = dict(dt=5e-4, frame=20, exposure=4, latency=20, noise=0.0, fov=300 * ARCSEC)
    base.update(kw)
    return CameraSpec(**base)


def test_exposure_is_a_box_average_and_latency_a_pure_delay():
    """Truth: on a ramp x = r t the frame arriving at sample k_a is the average of the E samples
    ending L samples earlier: r dt (k_a - L - (E - 1)/2), exactly."""
    spec = _spec()
    n = 2000
    r = 1e-4  # rad/s
    t = np.arange(n) * spec.dt
    img = np.stack([r * t, -2 * r * t])
    fr = measure(spec, img)
    ka = spec.arrivals(n)
    assert np.allclose(fr.t, ka * spec.dt, rtol=0, atol=1e-15)
    expect = r * spec.dt * (ka - spec.latency - (spec.exposure - 1) / 2)
    assert np.allclose(fr.x, expect, rtol=1e-12, atol=1e-18)
    assert np.allclose(fr.y, -2 * expect, rtol=1e-12, atol=1e-18)


def test_noise_is_seeded_white_with_the_given_sigma():
    spec = _spec(noise=0.3 * ARCSEC, seed=4)
    n = 400_000  # 10 000 frames
    img = np.zeros((2, n))
    a, b = measure(spec, img), measure(spec, img)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.y, b.y)
    for v in (a.x, a.y):
        assert np.std(v) / (0.3 * ARCSEC) == pytest.approx(1.0, abs=0.03)  # 3 sigma of the estimate: 2.1 %
        assert abs(np.corrcoef(v[1:], v[:-1])[0, 1]) < 0.04
    c = measure(_spec(noise=0.3 * ARCSEC, seed=5), img)
    assert not np.array_equal(a.x, c.x)


def test_dropouts_have_the_given_probability():
    spec = _spec(dropout=0.2, seed=1)
    n = 400_000
    fr = measure(spec, np.zeros((2, n)))
    m = fr.t.size
    p = fr.dropped.mean()
    assert abs(p - 0.2) < 4 * math.sqrt(0.2 * 0.8 / m)
    assert np.array_equal(fr.valid, ~fr.dropped)  # in the field: every frame with a centroid is valid
    assert np.all(np.isnan(fr.x[fr.dropped]))


def test_target_outside_the_field_is_lost_and_reacquired():
    """A target that drifts out of the field and back: the frames whose average lies outside are
    lost; the events are the first frame outside and the first frame back inside (checked
    against the box averages computed here)."""
    spec = _spec(fov=50 * ARCSEC, latency=30)
    n = 8000  # 4 s
    t = np.arange(n) * spec.dt
    x = 80 * ARCSEC * np.sin(2 * np.pi * t / 4.0)  # outside for |sin| > 5/8
    img = np.stack([x, 0 * x])
    fr = measure(spec, img)
    ka = spec.arrivals(n)
    ke = ka - spec.latency
    avg = np.array([x[k - spec.exposure + 1 : k + 1].mean() for k in ke])
    inside = np.abs(avg) <= spec.fov
    assert np.array_equal(fr.inside, inside)
    ev = fr.events()
    assert [e["event"] for e in ev] == ["lost", "reacquired", "lost", "reacquired"]
    changes = np.flatnonzero(np.diff(inside.astype(int))) + 1
    assert [e["t_s"] for e in ev] == pytest.approx(list(ka[changes] * spec.dt))
    assert np.all(np.isnan(fr.x[~inside]))


def test_events_ignore_dropped_frames():
    t = np.arange(6.0)
    dropped = np.array([0, 1, 0, 0, 1, 0], bool)
    inside = np.array([1, 0, 0, 1, 0, 1], bool)  # a dropped frame's flag says nothing
    assert events(t, dropped, inside) == [{"t_s": 2.0, "event": "lost"}, {"t_s": 3.0, "event": "reacquired"}]


def test_periods_must_be_whole_drive_periods():
    tr = Tracker(rate_hz=100.0, exposure_s=0.0021, latency_s=0.01, fov_arcsec=300.0)
    with pytest.raises(DesignError, match="exposure_s"):
        CameraSpec.from_tracker(tr, 5e-4)
    ok = CameraSpec.from_tracker(Tracker(rate_hz=100.0, exposure_s=0.002, latency_s=0.01, fov_arcsec=300.0), 5e-4)
    assert (ok.frame, ok.exposure, ok.latency) == (20, 4, 20)


def test_the_loop_function_equals_the_vectorised_camera():
    """The CasADi period function the simulator compiles (rolled over a series) and the numpy
    :func:`measure` give the same frames (noise, dropouts and the field included)."""
    import casadi as ca

    from seadrive.plant.camera import camera_function

    spec = _spec(noise=0.5 * ARCSEC, dropout=0.3, fov=40 * ARCSEC, latency=27, exposure=5, seed=3)
    n = 1500
    rng = np.random.default_rng(0)
    img = np.cumsum(rng.standard_normal((2, n)), axis=1) * 2 * ARCSEC
    ex = spec.exogenous(n)
    fr = measure(spec, img, ex)
    fn = camera_function(spec)
    q = ca.DM(np.tile(img[:, 0], spec.n_fifo))
    arrived, meas, valid, inside = [], [], [], []
    for k in range(n):
        q, mk, st = fn(q, img[:, k], ex[k])
        st = np.asarray(st).ravel()
        if st[0] > 0.5:
            arrived.append(k)
            meas.append(np.asarray(mk).ravel())
            valid.append(st[1] > 0.5)
            inside.append(st[2] > 0.5)
    assert np.array_equal(np.array(arrived) * spec.dt, fr.t)
    assert np.array_equal(np.array(valid), fr.valid) and np.array_equal(np.array(inside), fr.inside)
    assert 0 < fr.valid.sum() < fr.valid.size  # the case exercises lost and dropped frames
    mv = np.array(meas)[fr.valid]
    assert np.allclose(mv[:, 0], fr.x[fr.valid], rtol=1e-13, atol=1e-20)
    assert np.allclose(mv[:, 1], fr.y[fr.valid], rtol=1e-13, atol=1e-20)
