"""Synthesis on every physical drive, the Nyquist stability count, and tuning by optimisation.

Truths checked: the cascade synthesises (margins met, by python-control's margins on the
final loop) on a rigid axis without viscous friction (a double pole at z = 1), at 10 kHz, at
500 Hz and with 3 samples of delay; an infeasible spec is refused with what the structure
reaches; the Nyquist count equals the closed-loop eigenvalue count on well-conditioned loops
and the closed-form count of a first-order loop; a rigid axis' continuous-time loop shape is
scale invariant, so its stability verdict must not change with the bandwidth scale (the
closed-loop eigenvalues of the slow loops do, wrongly).
"""

from __future__ import annotations

import copy
import math

import control
import numpy as np
import pytest

from seadrive.config.errors import DesignError
from seadrive.config.loader import parse_design, read_design_tables
from seadrive.controllers.cascade.loops import (
    _controller_zpk,
    _plant_zpk,
    _stable,
    controller_ss,
    loop_metrics,
    loop_response_z,
)
from seadrive.controllers.cascade.synthesis import _gains, _replace, plant_models, synthesize_axis
from seadrive.controllers.margins import disk_margin, nyquist_unstable_poles


def _tushev_variant(tushev_path, **drive) -> object:
    table, _ = read_design_tables(tushev_path)
    t = copy.deepcopy(table)
    for ax in ("azimuth", "elevation"):
        t["drive"][ax].update(drive)
    return parse_design(t, "tushev-variant")


def _rigid_design(viscous: float = 0.0, delay_samples: int = 0, rate: float = 2000.0, inertia: float = 1600.0):
    dr = {"torque_max_nm": 1000.0, "speed_max_deg_s": 30.0, "sample_rate_hz": rate, "delay_s": delay_samples / rate}
    return parse_design({
        "mount": {"azimuth": {"inertia_el0": inertia, "inertia_el90": 0.857 * inertia}, "elevation": {"inertia": 200.0}},
        "drive": {"azimuth": dict(dr), "elevation": dict(dr)},
        "loads": {"azimuth": {"viscous_nm_s_rad": viscous}, "elevation": {"viscous_nm_s_rad": viscous}},
    })


def _meets(design, axis, g):
    m = loop_metrics(g, plant_models(design, axis, 0.0)[0])
    assert m.stable
    assert m.gm_db >= 6.0 and m.pm_deg >= 45.0 and m.ms <= 2.0
    return m


def test_rigid_axis_without_viscous_friction_synthesises():
    """The default axis (rigid, no viscous friction, no delay): its plant has a Jordan block at
    z = 1, whose eigen-decomposition gave a frequency response 1e8 too large (Kv 2.5e8 N m s/rad
    instead of ~1e5); the targets are met at scale 1."""
    d = _rigid_design()
    for axis in ("azimuth", "elevation"):
        g = synthesize_axis(d, axis, 0.0)
        assert g.scale == 1.0
        m = _meets(d, axis, g)
        # 10 Hz speed target on J: Kv ~ J * 2 pi * 10 within the loop's discrete/filter corrections
        j = 1600.0 if axis == "azimuth" else 200.0
        assert 0.8 < g.kv / (j * 2 * math.pi * 10.0) < 1.25
        assert abs(m.crossover_hz - 10.0) < 0.5


@pytest.mark.parametrize("drive", [
    {"sample_rate_hz": 10000.0, "delay_s": 1e-4},      # 10 kHz, 1 sample
    {"sample_rate_hz": 500.0, "delay_s": 2e-3},        # 500 Hz, 1 sample
    {"delay_s": 1.5e-3},                               # 2 kHz, 3 samples
], ids=["10kHz", "500Hz", "3samples"])
def test_two_mass_telescope_synthesises_at_other_rates_and_delays(tushev_path, drive):
    d = _tushev_variant(tushev_path, **drive)
    g = synthesize_axis(d, "elevation", 0.0)
    assert g.delay_samples == round(d.drive.elevation.delay_s * d.drive.elevation.sample_rate_hz)
    m = _meets(d, "elevation", g)
    # the two-mass mode (46 Hz) caps the loop well below it, a delay lowers it further
    assert 5.0 < m.crossover_hz < 20.0


def test_infeasible_spec_says_what_the_structure_reaches():
    """PM >= 89.9 deg: a loop with a PI speed loop (lag) and a P position loop (phase of ``Cp + D``
    below 90 deg) on a double integrator has PM < 90 deg at every crossover. Refused, the
    message names the plant, the best phase margin reached at the required GM and Ms and the
    shortfall."""
    d = _rigid_design()
    d = parse_design({
        "mount": {"azimuth": {"inertia_el0": 1600.0, "inertia_el90": 1371.0}, "elevation": {"inertia": 200.0}},
        "drive": {ax: {"torque_max_nm": 1000.0, "speed_max_deg_s": 30.0, "delay_s": 5e-4} for ax in ("azimuth", "elevation")},
        "controller": {"cascade": {"phase_margin_deg": 89.9}},
    }, "rigid-design")
    with pytest.raises(DesignError) as err:
        synthesize_axis(d, "elevation", 0.0)
    msg = str(err.value)
    assert msg.startswith("rigid-design: [controller.cascade.elevation]: the spec GM >= 6 dB, PM >= 89.9 deg")
    assert "(rigid, J = 200 kg*m^2, 1 sample of delay at 2000 Hz)" in msg
    best = float(msg.split("at most PM ")[1].split(" deg")[0])
    short = float(msg.split("), ")[-1].split(" deg short")[0])
    assert 60.0 < best < 89.9
    assert short == pytest.approx(89.9 - best, abs=0.051)


# --------------------------------------------------------------------------------------
# the Nyquist count
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("k", [0.5, 1.5, 2.5, -0.3])
def test_nyquist_count_of_a_discrete_integrator(k):
    """``L = k/(z-1)``: closed-loop pole ``1 - k``, unstable iff ``k > 2`` or ``k < 0``."""
    n = nyquist_unstable_poles(lambda z: k / (z - 1.0), 1e-3, np.array([1.0 + 0j]))
    assert n == int(abs(1.0 - k) > 1.0)


def test_nyquist_count_with_an_undamped_mode():
    """``L = c (z - 0.5) / (z^2 - 2 cos(t) z + 1)``: open-loop poles on the unit circle; the
    closed-loop poles are the roots of ``z^2 + (c - 2 cos t) z + 1 - 0.5 c``."""
    t = 0.3
    for c in (-3.0, -0.5, 0.2, 1.0, 2.5, 3.5, 5.0):
        def lfun(z, c=c):
            return c * (z - 0.5) / (z * z - 2 * math.cos(t) * z + 1.0)
        poles = np.array([np.exp(1j * t), np.exp(-1j * t)])
        expected = int(np.sum(np.abs(np.roots([1.0, c - 2 * math.cos(t), 1.0 - 0.5 * c])) > 1.0))
        assert nyquist_unstable_poles(lfun, 1e-3, poles, np.array([0.5 + 0j])) == expected, c


def test_nyquist_count_equals_the_eigenvalue_count_on_well_conditioned_loops(tushev):
    """Gains of the telescope's elevation loop scaled up and down: stable and unstable loops
    (0, 2 or 4 closed-loop poles outside), counted both ways."""
    g0 = synthesize_axis(tushev, "elevation", 0.0)
    pm, _ = plant_models(tushev, "elevation", 0.0)
    counts = set()
    for f, kpf in [(0.05, 1), (1, 1), (2, 1), (3, 1), (5, 1), (1, 20), (30, 20)]:
        g = _replace(g0, kv=g0.kv * f, kp=g0.kp * kpf)
        cl = control.feedback(pm, controller_ss(g), sign=-1)
        p = np.abs(cl.poles())
        assert p.max() > 1.0 + 1e-4 or p.max() < 1.0 - 1e-4  # away from the ambiguous band
        ne = int(np.sum(p > 1.0))
        kz, kp_ = _controller_zpk(g)
        pz, pp = _plant_zpk(pm)
        nn = nyquist_unstable_poles(lambda z, g=g: loop_response_z(g, pm, z), g.dt,
                                    np.concatenate([kp_, pp]), np.concatenate([kz, pz]))
        assert nn == ne
        counts.add(ne)
    assert counts == {0, 2, 4}


def test_stability_verdict_is_scale_invariant_on_a_rigid_axis():
    """A rigid axis: as the bandwidth scale ``s`` falls the delay (3 samples at 500 Hz) and the
    sampling vanish from the loop shape, which tends to the continuous-time one at scale 1
    with the frequency divided by ``s``: every small scale is stable with the same phase
    margin. The closed-loop eigenvalues of these slow loops (poles clustered within 1e-4 of
    z = 1, 1e6 kg*m^2) say otherwise; the Nyquist count does not."""
    d = _rigid_design(delay_samples=3, rate=500.0, inertia=1e6)
    pm, _ = plant_models(d, "azimuth", 0.0)
    from seadrive.controllers.cascade.loops import _ss_response, frequency_grid

    w = frequency_grid(pm.dt, 1500)
    pfr = _ss_response(pm, np.exp(1j * w * pm.dt))
    pms, eig_unstable = [], 0
    for s in np.geomspace(1e-3, 1e-2, 5):
        g = _gains(d, "azimuth", 0.0, float(s), pfr, w, 1e6, 0.0)
        assert _stable(g, pm)
        pms.append(loop_metrics(g, pm).pm_deg)
        cl = control.feedback(pm, controller_ss(g), sign=-1)
        eig_unstable += int(np.abs(cl.poles()).max() > 1.0)
    assert max(pms) - min(pms) < 0.5  # the same loop shape
    assert eig_unstable >= 1  # what the eigenvalue test got wrong


def test_disk_margin_of_a_pure_gain_loop():
    """``L = k`` (constant): ``|S - T| = |1 - k|/|1 + k|``, alpha = ``2 (1 + k)/|1 - k|``."""
    for k in (0.2, 0.5, 3.0):
        assert disk_margin(np.full(5, k + 0j)) == pytest.approx(2 * (1 + k) / abs(1 - k))


# --------------------------------------------------------------------------------------
# tuning
# --------------------------------------------------------------------------------------
def _small_tushev(tushev_path, **tune):
    """The paper's telescope on a 2 x 2 study grid with a small [tune] search."""
    table, _ = read_design_tables(tushev_path)
    t = copy.deepcopy(table)
    t["study"]["el_deg"] = {"start": 0, "stop": 75, "step": 75}
    t["study"]["az_deg"] = {"start": 0, "stop": 90, "step": 90}
    t["tune"] = {"starts": 1, "max_evaluations": 12, "smooth": False, **tune}
    return parse_design(t, str(tushev_path))


def test_uncertainty_set_is_the_corners_of_the_box(tushev):
    from seadrive.analysis.tuning.plants import case_design, uncertainty_cases
    from seadrive.config.schema import TuneSection

    cases = uncertainty_cases(tushev, TuneSection(stiffness_pct=5, inertia_pct=5, friction_pct=20, delay_samples=1),
                              resonance_tolerance=0.025)
    assert cases[0].label == "nominal"
    assert len(cases) == 1 + 16 + 2
    c = next(c for c in cases if c.stiffness > 1 and c.inertia < 1 and c.friction > 1 and c.delay > 0)
    d = case_design(tushev, c)
    assert d.drive.elevation.stiffness_nm_rad == pytest.approx(1.05 * tushev.drive.elevation.stiffness_nm_rad)
    assert d.mount.elevation.inertia == pytest.approx(0.95 * 200.0)
    assert d.mount.azimuth.j90 == pytest.approx(0.95 * 1371.0)
    assert d.loads.azimuth.viscous_nm_s_rad == pytest.approx(1.2 * 5.0)
    assert d.drive.azimuth.delay_s == pytest.approx(2 / 2000.0)
    assert cases[-1].resonance == pytest.approx(1.025**2)


@pytest.fixture(scope="module")
def el_plants(tushev):
    from seadrive.analysis.tuning.plants import axis_plants as build
    from seadrive.analysis.tuning.plants import uncertainty_cases
    from seadrive.config.schema import TuneSection

    cases = uncertainty_cases(tushev, TuneSection(), resonance_tolerance=0.025)
    return build(tushev, "elevation", cases, [0.0, 75.0], [-90.0, 0.0])


def test_predicted_error_equals_the_budgets(tushev, el_plants):
    """The tuner's nominal wind and tracking terms equal seadrive.analysis.budget's (other grids)."""
    from seadrive.analysis.budget import predicted_tracking, wind_error_rms
    from seadrive.analysis.tuning.evaluate import cascade_paths, evaluate_axis
    from seadrive.controllers.cascade.synthesis import design_cascade
    from seadrive.units import ARCSEC

    cd = design_cascade(tushev, "constant", step=False, evaluate=False)  # the elevation axis: the same gains
    g = cd.gains_at("elevation", 0.0)
    ev = evaluate_axis(el_plants, cascade_paths([g], tushev))
    wind = wind_error_rms(g, tushev, 0.0)[0] / ARCSEC
    assert ev.wind_arcsec[0, 0, 0] == pytest.approx(wind, rel=0.01)
    track = predicted_tracking(cd, [(-90.0, 0.0), (0.0, 75.0)])
    assert ev.track_arcsec[0, 0, 0] == pytest.approx(track[0]["elevation_rms_arcsec"], rel=0.01)
    assert ev.track_arcsec[1, 1, 0] == pytest.approx(track[1]["elevation_rms_arcsec"], rel=0.01)
    # the margins on the nominal plant are python-control's on the same loop
    m = loop_metrics(g, el_plants.nominal[0])
    assert ev.margins[0, 0, 1] == pytest.approx(m.pm_deg, abs=0.05)
    # Ms: the tuner's grid is denser over the resonance, its peak at least python-control's grid's
    assert m.ms * (1 - 1e-5) <= ev.margins[0, 0, 2] <= m.ms * 1.02


@pytest.mark.parametrize("lead", [None, (20.0, 8.0)])
def test_smooth_problem_is_the_numpy_problem(tushev, el_plants, lead):
    """The CasADi expressions of the smooth stage give the numpy evaluation's cost and peaks
    (Ms within the log-sum-exp's bias ln(n)/rho), without and with the speed lead."""
    import casadi as ca

    from seadrive.analysis.tuning.cascade import CascadeProblem, cascade_start
    from seadrive.analysis.tuning.smooth import build_nlp
    from seadrive.config.schema import TuneSection

    prob = CascadeProblem(tushev, "elevation", el_plants, TuneSection())
    x0 = cascade_start(tushev, "elevation", [0.42])
    if lead is not None:
        x0.update(speed_lead_hz=lead[0], speed_lead_ratio=lead[1])
    x0 = prob.box.values(prob.box.to_search(x0))  # the point in the box (speed_filter_hz 1000 -> 900)
    nlp = build_nlp(prob, rho=1000.0)
    g = np.asarray(ca.Function("g", [nlp["x"]], [nlp["g"]])(np.append(prob.box.to_search(x0), 0.0))).reshape(-1)
    kinds = np.array(nlp["kinds"])
    ev, _, _ = prob.judge(x0, stability=False)
    ms = np.sqrt(g[kinds == "ms"] + 1) * prob.limits[2]
    bias = math.log(el_plants.w_m.size) / 1000.0
    assert np.all(ms >= ev.margins[..., 2].reshape(-1) * (1 - 1e-6))
    assert np.all(ms <= ev.margins[..., 2].reshape(-1) * math.sqrt(1 + bias) * (1 + 1e-3))
    assert np.sort(np.sqrt(g[kinds == "cost"]))[-1] == pytest.approx(ev.worst_arcsec, rel=3e-3)


def test_search_is_reproducible(tushev, el_plants):
    from seadrive.analysis.tuning.cascade import CascadeProblem, cascade_start
    from seadrive.analysis.tuning.search import multistart
    from seadrive.config.schema import TuneSection

    prob = CascadeProblem(tushev, "elevation", el_plants, TuneSection())
    x0 = cascade_start(tushev, "elevation", [0.42])
    runs = [multistart(prob.box, x0, prob.evaluate, starts=2, seed=s, max_evaluations=12) for s in (7, 7, 8)]
    a, b, c = ([(t.start, tuple(t.values.values()), t.cost, t.shortfall) for t in r.trials] for r in runs)
    assert a == b
    assert runs[0].starts[0] == runs[2].starts[0] and runs[0].starts[1] != runs[2].starts[1]
    assert c != a


def test_tune_job_writes_a_fragment_that_synthesises_to_the_judged_gains(tushev_path, tmp_path):
    """``seadrive tune``'s files; ``tuned.toml`` loads (its base resolved from the output folder)
    and synthesises at scale 1 to the gains the search judged; the margins table covers every
    check elevation and plant."""
    import json

    from seadrive.analysis.tuning import tune_spec
    from seadrive.analysis.tuning.cascade import CascadeProblem
    from seadrive.config.loader import load_design
    from seadrive.controllers.cascade.synthesis import design_cascade
    from seadrive.jobs.tune import TUNE_FILES, job_tune

    d = _small_tushev(tushev_path, stiffness_pct=0.0, inertia_pct=0.0, friction_pct=0.0)
    out = job_tune(d, tmp_path, controller="cascade", simulate=False, quiet=True)
    for name in TUNE_FILES:
        assert (tmp_path / name).is_file()
    res = out["result"]
    tuned = load_design(tmp_path / "tuned.toml")
    assert tuned.name == "tushev2015_tuned"
    cd = design_cascade(tuned, step=False, evaluate=False)
    for ad in cd.axes():
        assert all(g.scale == 1.0 for g in ad.gains)
    prob = CascadeProblem(tuned, "elevation", _plants_for(tuned), tune_spec(tuned))
    judged = prob.gains(res.parameters["after"]["elevation"])[0]
    assert cd.gains_at("elevation", 0.0).kv == pytest.approx(judged.kv, rel=1e-9)
    doc = json.loads((tmp_path / "tune.json").read_text())
    for which in ("before", "after"):
        m = doc[which]["margins"]["azimuth"]["pm_deg"]
        assert len(m) == 2 and len(m[0]) == len(doc["set"])
    assert doc["after"]["worst"]["unstable_loops"] == 0


def _plants_for(design):
    from seadrive.analysis.tuning.plants import axis_plants as build
    from seadrive.analysis.tuning.plants import uncertainty_cases

    return build(design, "elevation", uncertainty_cases(design)[:1], [0.0], [0.0])


def test_bad_tune_and_lqg_keys_are_design_errors(tushev_path):
    table, _ = read_design_tables(tushev_path)
    for section, key, value in (("tune", "stiffness_pct", -1.0), ("tune", "starts", 0), ("tune", "nonsense", 1.0)):
        t = copy.deepcopy(table)
        t[section] = {key: value}
        with pytest.raises(DesignError, match=rf"\[{section}\] {key}"):
            parse_design(t, "x.toml")
    t = copy.deepcopy(table)
    t["controller"]["lqg"] = {"torque_nm": 0.0}
    with pytest.raises(DesignError, match=r"\[controller.lqg\] torque_nm"):
        parse_design(t, "x.toml")


def test_cli_tune_dry_run(tushev_path, tmp_path, capsys):
    from seadrive.cli import main

    assert main(["tune", str(tushev_path), "--out", str(tmp_path), "--dry-run"]) == 0
    assert "valid" in capsys.readouterr().out
    assert main(["tune", str(tushev_path), "--controller", "lqg", "--out", str(tmp_path), "--dry-run", "-q"]) == 0
    with pytest.raises(SystemExit):
        main(["tune", str(tushev_path), "--controller", "pid"])


def _lead_design(tushev_path, hz: float = 20.0, ratio: float = 8.0, axis: str = "elevation"):
    table, _ = read_design_tables(tushev_path)
    t = copy.deepcopy(table)
    t["controller"]["cascade"][axis].update({"speed_lead_hz": hz, "speed_lead_ratio": ratio})
    return parse_design(t, "lead.toml")


def test_speed_lead_is_in_every_form_of_the_loop(tushev_path):
    """The speed loop's phase lead: unit gain at DC and, at the frequency Tustin maps onto
    sqrt(wz wp), the closed-form peak phase asin((r-1)/(r+1)); the same ``K(z)`` in the block-wise
    response, the state-space interconnection, the zeros and poles the Nyquist count uses, and the
    run-time CasADi update's linearisation."""
    from seadrive.controllers.cascade.loops import _k_fr, _lead_poly
    from seadrive.controllers.cascade.runtime import CascadeController
    from seadrive.controllers.cascade.synthesis import design_cascade

    d = _lead_design(tushev_path)
    cd = design_cascade(d, "scheduled", step=False, evaluate=False)
    g = cd.gains_at("elevation", 0.3)
    assert g.lead == pytest.approx((2 * math.pi * 20.0, 2 * math.pi * 160.0))
    assert cd.gains_at("azimuth", 0.3).lead is None
    num, den = _lead_poly(*g.lead, g.dt)
    assert np.polyval(num, 1.0) / np.polyval(den, 1.0) == pytest.approx(1.0, rel=1e-12)
    w_peak = 2 / g.dt * math.atan(math.sqrt(g.lead[0] * g.lead[1]) * g.dt / 2)
    z_peak = np.exp(1j * w_peak * g.dt)
    assert np.angle(np.polyval(num, z_peak) / np.polyval(den, z_peak)) == pytest.approx(math.asin(7 / 9), rel=1e-9)
    f = np.array([0.05, 0.2, 2.0, 10.0, 40.0, 400.0])
    z = np.exp(2j * np.pi * f * g.dt)
    k_blocks = _k_fr(g, z)["K"]
    k_ss = np.array([complex(np.asarray(controller_ss(g)(v)).reshape(-1)[0]) for v in z])
    assert np.allclose(k_ss, k_blocks, rtol=1e-7)
    kz, kp = _controller_zpk(g)
    factored = np.prod(z[:, None] - kz[None, :], axis=1) / np.prod(z[:, None] - kp[None, :], axis=1)
    ratio = k_blocks / factored
    assert np.allclose(ratio, ratio[0], rtol=1e-4)  # the same zeros and poles, one constant gain (roots to ~1e-5)
    lin = CascadeController(cd).linearization("elevation", 0.3)
    k_rt = np.array([complex(np.asarray(lin(v)).reshape(-1)[0]) for v in z])
    assert np.allclose(k_rt, -k_blocks, rtol=1e-7)
    # the crossover rule holds with the lead in the speed loop: |N Cv D Pm| = 1 at the scaled target
    m = loop_metrics(g, plant_models(d, "elevation", 0.3)[0])
    assert m.stable


def test_speed_lead_pole_beyond_the_rate_is_a_design_error(tushev_path):
    from seadrive.controllers.cascade.synthesis import design_cascade

    with pytest.raises(DesignError, match=r"\[controller.cascade.elevation\] speed_lead_hz x speed_lead_ratio"):
        design_cascade(_lead_design(tushev_path, hz=100.0, ratio=10.0), step=False, evaluate=False)
    table, _ = read_design_tables(tushev_path)
    t = copy.deepcopy(table)
    t["controller"]["cascade"]["elevation"]["speed_lead_ratio"] = 0.5
    with pytest.raises(DesignError, match=r"speed_lead_ratio"):
        parse_design(t, "x.toml")


def test_stribeck_plant_is_the_friction_linearised_where_it_falls_fastest(tushev_path):
    """``stribeck_slope_max`` is the largest ``-dg/dv`` of the Stribeck level (a fine grid's
    finite differences); the set's Stribeck plant is the nominal one with that much negative
    viscous damping: on a rigid axis an open-loop pole at ``exp(slope / J T)`` exactly; it is
    judged on its margins only (its predicted error is NaN, outside the cost)."""
    from seadrive.analysis.tuning.evaluate import cascade_paths, evaluate_axis
    from seadrive.analysis.tuning.plants import axis_plants, case_design, uncertainty_cases
    from seadrive.config.schema import TuneSection
    from seadrive.controllers.cascade.synthesis import design_cascade
    from seadrive.loads.friction import stribeck_level, stribeck_slope_max

    d = _tushev_variant(tushev_path, mechanics="rigid")
    lo = d.loads.elevation
    vs = math.radians(lo.stribeck_speed_deg_s)
    v = np.linspace(0.0, 3 * vs, 200001)
    g = stribeck_level(v, lo.dry_friction_nm, lo.static_nm, vs)
    assert stribeck_slope_max(lo) == pytest.approx(np.max(-np.diff(g) / np.diff(v)), rel=1e-6)
    cases = uncertainty_cases(d, TuneSection(stribeck_fraction=1.0), stribeck=True)
    assert [c.margins_only for c in cases].count(True) == 1 and cases[-1].stribeck == 1.0
    assert len(uncertainty_cases(d, TuneSection(stribeck_fraction=1.0))) == len(cases) - 1  # asked for only
    b = case_design(d, cases[-1]).loads.elevation.viscous_nm_s_rad
    assert b == pytest.approx(lo.viscous_nm_s_rad - stribeck_slope_max(lo), rel=1e-12)
    ap = axis_plants(d, "elevation", [cases[0], cases[-1]], [0.0], [0.0])
    dt = ap.dt
    poles = np.linalg.eigvals(np.asarray(ap.plants[0][1].A, float))
    j = d.mount.elevation.inertia
    assert np.max(np.abs(poles)) == pytest.approx(math.exp(-b / j * dt), rel=1e-9)
    cd = design_cascade(d, step=False, evaluate=False)
    ev = evaluate_axis(ap, cascade_paths([cd.gains_at("elevation", 0.0)], d))
    assert np.all(np.isfinite(ev.rms_arcsec[..., 0])) and np.all(np.isnan(ev.rms_arcsec[..., 1]))
    assert ev.worst_arcsec == pytest.approx(float(ev.rms_arcsec[..., 0].max()))
    assert np.all(np.isfinite(ev.margins[0, 1, :3]))


def test_export_tables_carry_the_speed_lead(tushev_path):
    """The export's state names and schedule of a cascade with a speed lead: one more state on
    that axis, the lead's Tustin coefficients as columns (the identity 1, 0, 0 on the other)."""
    from seadrive.controllers.cascade.loops import _lead_poly
    from seadrive.controllers.cascade.runtime import CascadeController
    from seadrive.controllers.cascade.synthesis import design_cascade
    from seadrive.controllers.export.tables import schedule_table, state_names

    ctl = CascadeController(design_cascade(_lead_design(tushev_path), step=False, evaluate=False))
    names = state_names(ctl)
    assert len(names) == ctl.n_state and sum("speed_lead" in n for n in names) == 1
    tab = schedule_table(ctl)
    row = dict(zip(tab["columns"], tab["rows"][0], strict=True))
    num, den = _lead_poly(*ctl.cascade.elevation.gains[0].lead, ctl.dt)
    assert (row["el_lead_b0_1"], row["el_lead_b1_1"], row["el_lead_a1_1"]) == pytest.approx((num[0], num[1], den[1]))
    assert (row["az_lead_b0_1"], row["az_lead_b1_1"], row["az_lead_a1_1"]) == (1.0, 0.0, 0.0)
