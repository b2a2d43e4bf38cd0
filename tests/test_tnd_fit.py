"""Friction-factor calibration on synthetic loads.

Truth: μ_cased = 0.22, μ_open = 0.31, block weight 400 kN on a 60° build-hold well with the shoe
at 1500 m; points every 100 m from 600 to 3000 m (pick-up, slack-off, torque), Gaussian noise
5 kN on hookloads and 150 N m on torques (seeded). Tolerances: recovered friction factors within
0.02 of the truth and within 3 Gauss-Newton standard deviations (σ ≈ 0.002 here)
(covers the truth), the block weight within 3 σ. A second test shows the covariance reports
an unresolved parameter (open-hole μ with no point below the shoe) as not resolved.

Profile likelihood: on this nearly linear problem the 95 % profile interval (Δloss/s² < 1.92)
must match x̂ ± 1.96 σ_GN: its σ-equivalent within 10 % of σ_GN (measured 0.4 % for the friction
factors, 2 % for the block weight), covering the truth; the unresolved open-hole μ must give an
open profile. Optax (Adam, decaying rate, early stopping) must reach the least-squares optimum:
every parameter within 0.01 σ_GN and the same loss to 1e-8 relative (measured ≤ 5e-5 σ).
"""

import jax.numpy as jnp
import numpy as np
import pytest

from calibration import tnd_fit
from jaxdrill import tnd
from jaxdrill.string import Bit, Collar, DrillPipe, DrillString
from jaxdrill.trajectory import build_hold_survey

TRUTH = dict(mu_cased=0.22, mu_open=0.31, block_weight=4e5)


@pytest.fixture(scope="module")
def case():
    survey = build_hold_survey(500.0, np.radians(2.5) / 30.0, np.radians(60.0), 3000.0)
    well = tnd.Wellbore.from_survey(survey, shoe_md=1500.0)
    ds = DrillString([DrillPipe(2800.0, 0.127, 0.1086, tool_joint_od=0.168, mass_per_length=29.),
                      Collar(200.0, 0.171, 0.0714)], Bit(0.216, mass=80.0))
    string = tnd.TnDString.from_drill_string(ds, element_length=50.0)
    truth = tnd.TnDParams(mud_density=1300.0, **TRUTH)
    depths = np.repeat(np.arange(600.0, 3001.0, 100.0), 3)
    modes = np.tile(["pickup", "slackoff", "torque"], depths.size // 3)
    codes = np.array([tnd_fit.MODE_CODES[m] for m in modes])
    clean = np.asarray(tnd_fit.predict(truth, string, well, jnp.asarray(depths), codes))
    rng = np.random.default_rng(42)
    sig = np.where(modes == "torque", 150.0, 5e3)
    pts = tnd_fit.Points(depths, modes, clean + sig * rng.normal(size=sig.size), sig)
    return string, well, pts


@pytest.fixture(scope="module")
def full_fit(case):
    string, well, pts = case
    init = tnd.TnDParams(mu_cased=0.4, mu_open=0.1, mud_density=1300.0, block_weight=2e5)
    names = ("mu_cased", "mu_open", "block_weight")
    return tnd_fit.fit(pts, string, well, init, names, profile=names), init


def test_recovers_friction_and_block(full_fit):
    res, _ = full_fit
    assert res.success
    for n, t in TRUTH.items():
        err = res.value[n] - t
        assert abs(err) < 3 * res.std[n], (n, res.value[n], res.std[n])
        if n.startswith("mu"):
            assert abs(err) < 0.02
            assert res.std[n] < 0.01
    # residual RMS close to the noise that was added
    assert 3.5e3 < res.rms["pickup"] < 6.5e3
    assert 80.0 < res.rms["torque"] < 200.0


def test_profile_interval_matches_gauss_newton(full_fit):
    res, _ = full_fit
    for n, t in TRUTH.items():
        pr = res.profiles[n]
        assert pr.closed == (True, True)
        assert pr.interval[0] < t < pr.interval[1], (n, pr.interval)
        assert pr.interval[0] < res.value[n] < pr.interval[1]
        assert abs(pr.sigma_equivalent / res.std[n] - 1.0) < 0.1, (n, pr.sigma_equivalent)
        np.testing.assert_allclose(pr.threshold, 1.9207, rtol=1e-4)
    assert "profile 95%" in res.table()
    assert set(res.profiles["mu_open"].as_dict()) >= {"interval", "closed", "sigma_equivalent"}


def test_optax_reaches_least_squares_optimum(case, full_fit):
    string, well, pts = case
    ref, init = full_fit
    res = tnd_fit.fit(pts, string, well, init, ref.names, optimizer="optax")
    assert res.success and "optax adam" in res.message
    for n in ref.names:
        assert abs(res.value[n] - ref.value[n]) < 0.01 * ref.std[n], (n, res.value[n])
        np.testing.assert_allclose(res.std[n], ref.std[n], rtol=1e-3)
    np.testing.assert_allclose(res.extra["loss"], ref.extra["loss"], rtol=1e-8)
    with pytest.raises(ValueError, match="optimizer"):
        tnd_fit.fit(pts, string, well, init, ref.names, optimizer="sgd")


def test_robust_to_outliers(case):
    string, well, pts = case
    bad = tnd_fit.Points(pts.depth, pts.mode, pts.value.copy(), pts.spread)
    bad.value[[3, 10, 40]] += 2e5  # three spikes of 200 kN
    init = tnd.TnDParams(mu_cased=0.3, mu_open=0.3, mud_density=1300.0, block_weight=4e5)
    res = tnd_fit.fit(bad, string, well, init, ("mu_cased", "mu_open"), huber_delta=1.5)
    assert abs(res.value["mu_cased"] - 0.22) < 0.02 and abs(res.value["mu_open"] - 0.31) < 0.02


def test_unresolved_parameter_is_reported(case):
    string, well, pts = case
    shallow = pts.subset(pts.depth <= 1400.0)  # nothing reaches open hole
    init = tnd.TnDParams(mu_cased=0.3, mu_open=0.3, mud_density=1300.0, block_weight=4e5)
    res = tnd_fit.fit(shallow, string, well, init, ("mu_cased", "mu_open"), profile=["mu_open"],
                      profile_options={"n_grid": 9})
    assert not np.isfinite(res.std["mu_open"])
    assert np.isfinite(res.std["mu_cased"]) and abs(res.value["mu_cased"] - 0.22) < 0.03
    pr = res.profiles["mu_open"]  # flat profile over the whole bound range: open both sides
    assert pr.closed == (False, False) and not np.isfinite(pr.sigma_equivalent)
    assert np.max(np.abs(pr.delta_loss)) < 1e-3


def test_bad_points_are_errors():
    with pytest.raises(ValueError, match="unknown mode"):
        tnd_fit.Points([1.0], ["tripping"], [1.0], [1.0])
