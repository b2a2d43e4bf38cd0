"""Virtual downhole sensor (jaxdrill.estimate) on synthetic logs made with another element
count, step and noise than the estimator uses (no inverse crime)."""

import dataclasses
import json

import equinox as eqx
import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill import estimate as E
from jaxdrill.channels import surface_channels
from jaxdrill.scenario import load_scenario

SCENARIO = "experiments/estimate/stickslip_2500m.toml"
NOISE = {"hookload": 2e3, "surface_torque": 200.0, "top_drive_speed": 0.02,
         "block_position": 1e-3}


def _truth(duration, element_length, dt, seed=1):
    """The scenario's string re-cut to ``element_length`` and simulated at ``dt`` from rest;
    (scenario, truth model, result, noisy 10 Hz log)."""
    sc = load_scenario(SCENARIO)
    string = dataclasses.replace(sc.string, components=tuple(
        dataclasses.replace(c, n_elements=None) for c in sc.string.components))
    m = jd.build_model(string, sc.well, element_length=element_length,
                       ccs=jd.units.to_si(20, "ksi"), mu_s_open=0.35, mu_k_open=0.20,
                       mu_s_cased=0.28, mu_k_cased=0.16, v_stribeck=0.3, c_bh_total=1000.0,
                       rayleigh_beta=1e-3)
    res = jd.simulate(m, sc.drive, duration, dt=dt, save_every=0.1)
    return sc, m, res, E.log_from_result(res, NOISE, seed=seed)


def test_log_checks_resampling_and_noise_floor():
    """Missing channels are named; a gap in the log stays missing after resampling; the
    noise floor of a smooth signal plus white noise (σ = 3) is recovered within 10 %."""
    t = np.arange(50) * 0.1
    ch = {"hookload": np.ones(50), "surface_torque": np.ones(50),
          "top_drive_speed": np.ones(50)}
    with pytest.raises(ValueError, match="block_position"):
        E.SurfaceLog(t, ch)
    ch["block_position"] = np.zeros(50)
    keep = np.r_[0:20, 25:50]  # 0.5 s gap
    log = E.SurfaceLog(t[keep], {k: v[keep] for k, v in ch.items()})
    u = E.uniform(log)
    assert u.t.size == 50
    assert np.isnan(u.channels["hookload"][21]) and np.isfinite(u.channels["hookload"][30])
    assert np.all(np.isfinite(u.channels["top_drive_speed"]))  # inputs are interpolated
    rng = np.random.default_rng(0)
    tt = np.linspace(0, 100, 5001)
    x = 1e4 * np.sin(0.3 * tt) + 3.0 * rng.standard_normal(tt.size)
    assert E.noise_floor(x, tt[1] - tt[0]) == pytest.approx(3.0, rel=0.1)


def test_calibration_result_carries_into_the_model():
    """A `jaxdrill calibrate` result.json (the DSATS rotating fit in experiments/calibration)
    writes its values into the model: block weight as given, μ_k open as given with μ_s kept
    in the scenario's ratio; a file of another shape is refused with what is expected."""
    sc = load_scenario("datasets/calibration/dsats_assumed_string.toml")
    path = "experiments/calibration/dsats_rotating/result.json"
    with open(path) as fh:
        d = json.load(fh)
    m, cal = E.apply_calibration(sc.model, path)
    vals = dict(zip(d["names"], d["value"]))
    assert float(m.block_weight) == pytest.approx(vals["block_weight"], rel=1e-12)
    assert float(m.mu_k_open) == pytest.approx(vals["mu.open_hole"], rel=1e-12)
    ratio = float(sc.model.mu_s_open / sc.model.mu_k_open)
    assert float(m.mu_s_open) == pytest.approx(ratio * vals["mu.open_hole"], rel=1e-12)
    np.testing.assert_allclose(np.asarray(m.c_bh_tangential),
                               vals["c_t.borehole"] * np.asarray(sc.model.c_bh_tangential))
    assert cal["block_weight"][1] == pytest.approx(d["std"][d["names"].index("block_weight")])
    with pytest.raises(ValueError, match="names"):
        E.apply_calibration(sc.model, {"fitted": [1, 2]})
    with pytest.raises(ValueError, match="method"):
        E.estimate(sc.model, None, method="particle")


@pytest.fixture(scope="module")
def short_case(tmp_path_factory):
    """25 s of the stick-slip scenario (bit stuck to 10 s, then two slips): truth with 125 m
    elements (20) at dt 5 ms, 10 Hz log with noise; the estimator is the scenario's 11-element
    model at 10 ms, run through `jaxdrill estimate CONFIG.toml` (the log as a jaxdrill result
    table). One filter compilation serves the tests below."""
    from jaxdrill.cli import main

    sc, truth_m, res, log = _truth(25.0, 125.0, 5e-3)
    d = tmp_path_factory.mktemp("estimate")
    import pandas as pd

    from jaxdrill.channels import column_name

    cols = {column_name(k): v for k, v in log.channels.items()}
    cols |= {column_name(k): v for k, v in log.truth.items()}
    pd.DataFrame(cols, index=pd.Index(log.t, name="time_s")).to_csv(d / "log.csv")
    scen = (d / "scenario.toml")
    scen.write_text(open(SCENARIO).read())
    (d / "est.toml").write_text('scenario = "scenario.toml"\n[log]\nformat = "jaxdrill"\n'
                                'path = "log.csv"\n[report]\nout = "out"\n')
    assert main(["estimate", str(d / "est.toml")]) == 0
    return sc, truth_m, res, log, d


@pytest.mark.slow
def test_cli_estimate_tracks_stick_slip_on_a_short_log(short_case):
    """Bit speed within 0.8 rad/s RMS (the top drive turns at 5.2 rad/s; the bit sticks and
    peaks at ~18 rad/s), 95 % bands covering ≥ 85 % of the truth, stick/slip classification
    ≥ 90 % over 25 s (the slow test asserts the issue's 95 % on 120 s), and the hookload bias
    state finds the static hookload the 11-element model misses against the 20-element truth
    (its own discretisation) to within 2 kN."""
    import pandas as pd

    sc, truth_m, res, log, d = short_case
    s = json.loads((d / "out" / "summary.json").read_text())
    assert s["bit_speed_rms"] < 0.8
    assert s["bit_speed_coverage95"] > 0.85
    assert s["classification"] > 0.90
    assert 0.2 < s["stuck_fraction_true"] < 0.8  # the log does contain stick and slip
    df = pd.read_csv(d / "out" / "estimate.csv", index_col=0)
    m, y0 = jd.place(sc.model)
    drive = sc.drive
    hl_model = float(eqx.filter_jit(surface_channels)(0.0, y0, (m, drive))["hookload"])
    offset = float(res.hookload[0]) - hl_model
    assert df["hookload_bias"].iloc[5] == pytest.approx(offset, abs=2e3)
    assert (d / "out" / "estimate.png").stat().st_size > 20_000


@pytest.mark.slow
def test_missing_samples_are_skipped_not_fatal(short_case):
    """Nulls in the measured channels (2 s of hookload, 1 s of torque) skip those updates:
    the estimate stays finite and its bands widen over the gap (same compiled filter)."""
    sc, _, _, log, _ = short_case
    ch = {k: v.copy() for k, v in log.channels.items()}
    ch["hookload"][150:170] = np.nan
    ch["surface_torque"][160:170] = np.nan
    gap = E.SurfaceLog(log.t, ch, log.truth)
    full = E.estimate(sc.model, log)
    est = E.estimate(sc.model, gap)
    assert np.all(np.isfinite(est.mean["bit_speed"]))
    assert est.std["bit_speed"][169] > full.std["bit_speed"][169]
    assert np.isnan(est.nis[165])


@pytest.mark.slow
def test_virtual_sensor_meets_the_issue_checks_on_120_s_of_stick_slip():
    """120 s, truth with 50 m elements (50) at dt 2 ms, 10 Hz log with noise; estimator: 11
    elements at 10 ms, EKF. Calibrated: bit-speed RMS < 0.7 rad/s (measured 0.61; the bit
    spans 0-19 rad/s), 95 % band coverage ≥ 0.95 (0.97), stick/slip classification ≥ 0.95
    (0.967). Friction 20 % high in the estimator's model: it says
    MODEL MISMATCH and its friction scale lands at 1/1.2 of the calibrated run's; with the
    friction state off, the covariance matching widens the bit-speed bands (mean std ≥ 1.1x
    the calibrated run's) and says so."""
    sc, _, _, log = _truth(120.0, 50.0, 2e-3)
    cal = E.estimate(sc.model, log)
    s = cal.scores()
    assert s["bit_speed_rms"] < 0.7
    assert s["bit_speed_coverage95"] >= 0.95
    assert s["classification"] >= 0.95
    assert cal.message.startswith("consistent")
    bad_model = E.friction_scaled(sc.model, 1.2)
    bad = E.estimate(bad_model, log)
    assert "MODEL MISMATCH" in bad.message
    f_cal, f_bad = cal.mean["friction_scale"][-1], bad.mean["friction_scale"][-1]
    assert f_bad == pytest.approx(f_cal / 1.2, rel=0.02)
    ref = E.estimate(sc.model, log, friction=False)
    nofr = E.estimate(bad_model, log, friction=False)
    assert "MODEL MISMATCH" in nofr.message and "widened" in nofr.message
    assert np.mean(nofr.std["bit_speed"]) > 1.1 * np.mean(ref.std["bit_speed"])
    assert np.mean(nofr.inflation) > 1.5 * np.mean(ref.inflation)
