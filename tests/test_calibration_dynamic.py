"""Dynamic fit on synthetic logs: truth recovery with and without noise, coverage of the
Gauss-Newton intervals, nulls/gap/spike handling, config errors. N = 5, 60 s at 1 Hz."""

import numpy as np
import pytest

import jaxdrill as jd
from calibration import dynamic as dyn
from calibration.channels import ChannelError, Log
from calibration.losses import ChannelSpec
from calibration.params import ConfigError, ParamSet
from jaxdrill.trajectory import build_hold_survey
from jaxdrill.units import to_si as si

TRUTH = {"mu.open_hole": 0.32, "block_weight": 3.3e5}
NOISE = {"hookload": 5e3, "torque": 200.0}  # [N], [N m]: 1 Hz rig sensors
CHANNELS = [ChannelSpec("hookload", scale=NOISE["hookload"]),
            ChannelSpec("torque", scale=NOISE["torque"])]


@pytest.fixture(scope="module")
def case_model():
    """(model, parameter set) of the synthetic case."""
    dp = jd.DrillPipe(2350, si(5.875, "in"), si(5.045, "in"), si(7.0, "in"),
                      si(23.4, "lb_per_ft"), n_elements=3)
    hw = jd.HWDP(140, si(5.875, "in"), si(4.0, "in"), si(7.0, "in"), si(57.0, "lb_per_ft"),
                 n_elements=1)
    dc = jd.Collar(110, si(8.0, "in"), si(2.8125, "in"), si(150.0, "lb_per_ft"), n_elements=1)
    well = jd.Well(build_hold_survey(500.0, np.radians(3) / 30, np.radians(60), 2700.0),
                   si(12.25, "in"), casing_shoe_md=1500.0)
    base = jd.build_model(jd.DrillString([dp, hw, dc], jd.Bit(si(12.25, "in"))), well,
                          ccs=si(20, "ksi"), block_weight=3e5)
    return base, ParamSet(list(TRUTH), base)


@pytest.fixture(scope="module")
def case(case_model):
    base, ps = case_model
    truth = ps.apply(base, np.array(list(TRUTH.values())))
    drive = jd.drive_from_phases([jd.Phase("pooh_rotate", 30, -0.1, si(100, "rpm"), ramp=10),
                                  jd.Phase("rih", 30, 0.15, 0.0, ramp=5)])
    # the same logging gap in both logs keeps the shapes (and the compiled fit) the same
    clean = dyn.synthetic_log(truth, drive, 60, hole_depth=2650.0, gap=(44, 47))
    noisy = dyn.synthetic_log(truth, drive, 60, hole_depth=2650.0, noise=NOISE, seed=3,
                              nulls=3, spikes=2, gap=(44, 47))
    return base, ps, clean, noisy


@pytest.fixture(scope="module")
def flat_log():
    """A 60 s, 1 Hz log with every channel the fit reads (constant rotation, block moving
    down at 0.1 m/s) and no simulation behind it: the config errors below are about the
    config, not the values, so the fast tier does not compile a simulation for them."""
    t = np.arange(61.0)
    ones = np.ones_like(t)
    ch = {"hookload": 1.2e6 * ones, "torque": 1.5e4 * ones, "rotary_speed": 10.0 * ones,
          "bit_rpm": 10.0 * ones, "wob": 0.0 * ones, "block_height": 30.0 - 0.1 * t,
          "block_velocity": 0.1 * ones, "bit_depth": 2600.0 + 0.1 * t,
          "hole_depth": 2650.0 * ones}
    return Log(t, "time", ch, source="test")


# two windows fitted jointly (vmapped): the first from rest, the second starts moving (after
# the spin-up ramp). Same shapes for both tests: one compilation.
WINDOWS = [dyn.Window(0, 45, "a", hole_depth=2650.0), dyn.Window(30, 60, "b", hole_depth=2650.0)]


def _fit(case, log, **kw):
    base, ps, _, _ = case
    wins = dyn.prepare(log, WINDOWS, CHANNELS, spinup=15.0)
    prob = dyn.Problem(base, ps, wins, CHANNELS, dt=1e-2)
    return dyn.fit(prob, "lm", max_iter=10, ftol=1e-4, **kw)


@pytest.mark.slow
def test_recovers_truth_without_noise(case):
    """Tolerance 1 %: the drive is rebuilt from 1 Hz samples and the spin-up is not the
    logged history, so a clean log is not matched exactly."""
    res = _fit(case, case[2], stats=False)
    np.testing.assert_allclose(res.x, list(TRUTH.values()), rtol=0.01)
    assert res.loss < 0.2 * res.loss0


@pytest.mark.slow
def test_recovers_truth_with_noise_gaps_and_spikes(case):
    """Tolerance: 2 % on mu and block weight; truth inside the 3-std interval (the 95 %
    coverage over many noise draws is measured in experiments/calibration)."""
    res = _fit(case, case[3])
    x = np.array(list(TRUTH.values()))
    np.testing.assert_allclose(res.x, x, rtol=0.02)
    assert np.all(np.abs(res.x - x) < 3 * res.std)
    assert np.all(np.isfinite(res.std)) and abs(res.corr[0, 1]) < 0.9
    # nulls, the gap and the spikes are masked and reported, never NaN
    assert np.isfinite(res.loss) and np.isfinite(res.loss0)
    st = {(s["window"], s["channel"]): s for s in res.stats_after}
    assert sum(s["null"] for s in st.values()) >= 1
    assert st[("b", "hookload")]["gap"] >= 2
    assert sum(s["spike"] for s in st.values()) >= 2
    assert all(np.isfinite(s["rms"]) for s in st.values())
    # the fitted hookload residual is near the sensor noise
    assert st[("a", "hookload")]["rms"] < 2.0 * NOISE["hookload"]


@pytest.mark.slow
def test_trf_reaches_the_lm_optimum(case):
    """scipy's trust-region least squares with the eager forward-mode Jacobians lands where LM
    does (both converged far below the noise-limited accuracy of the estimate) and stops at
    ``max_iter`` accepted steps when asked, returning the last accepted point."""
    base, ps, _, noisy = case
    wins = dyn.prepare(noisy, WINDOWS, CHANNELS, spinup=15.0)
    prob = dyn.Problem(base, ps, wins, CHANNELS, dt=1e-2)
    lm = dyn.fit(prob, "lm", max_iter=20, ftol=1e-10, stats=False)
    prob.n_fev = prob.n_jev = 0
    trf = dyn.fit(prob, "trf", max_iter=20, ftol=1e-10, xtol=1e-10, stats=False)
    np.testing.assert_allclose(trf.x, lm.x, rtol=1e-4)
    assert abs(trf.loss - lm.loss) < 1e-8 * lm.loss
    np.testing.assert_allclose(trf.x, list(TRUTH.values()), rtol=0.02)
    # every trial point came with its Jacobian: the one residual-only run is fit's final loss
    assert trf.optimiser == "trf" and trf.n_fev == 1 and trf.n_jev > 1
    one = dyn.fit(prob, "trf", max_iter=1, stats=False)
    assert one.message == "max_iter (1) reached" and len(one.history) == 2
    assert one.history[1] < one.history[0]
    np.testing.assert_allclose(one.loss, one.history[1], rtol=1e-12)


def test_bad_config_errors(case_model, flat_log):
    base, ps = case_model
    clean = flat_log
    with pytest.raises(ConfigError, match="outside the log"):
        dyn.prepare(clean, [dyn.Window(30, 500, "late")], CHANNELS)
    no_torque = Log(clean.index, "time", {k: v for k, v in clean.channels.items()
                                          if k != "torque"})
    with pytest.raises(ChannelError, match="torque"):
        dyn.prepare(no_torque, [dyn.Window(0, 30)], CHANNELS)
    with pytest.raises(ConfigError, match="cannot be simulated"):
        dyn.prepare(clean, [dyn.Window(0, 30)], [ChannelSpec("spp")])
    with pytest.raises(ConfigError, match="optimiser"):
        wins = dyn.prepare(clean, [dyn.Window(0, 30, hole_depth=2650.0)], CHANNELS)
        dyn.fit(dyn.Problem(base, ps, wins, CHANNELS, dt=1e-2), "newton")


@pytest.mark.slow
def test_prior_on_block_weight_gives_the_linear_gaussian_posterior(case):
    """Hookload is block weight plus what the string does, so with plain least squares on the
    hookload alone the maximum a posteriori block weight and its variance have closed forms:
    x = (Σw² x̂ + m/sd²)/(Σw² + 1/sd²) with x̂ the data-only estimate, and
    var = s²/(Σw² + s²/sd²) (w: 1/scale per used sample, s²: the residual variance)."""
    base, _, clean, _ = case
    chans = [ChannelSpec("hookload", scale=NOISE["hookload"], huber=None)]
    ps = ParamSet(["block_weight"], base)
    wins = dyn.prepare(clean, WINDOWS, chans, spinup=15.0)
    x0 = 3.0e5
    free = dyn.Problem(base, ps, wins, chans, dt=1e-2)
    b = free.batch
    used = np.asarray(b.mask[:, 0]) > 0
    e = (free.simulate([x0])["hookload"] - np.asarray(b.meas[:, 0]))[used]  # sim - meas
    w2 = np.broadcast_to(1.0 / np.asarray(b.scale[:, :1]) ** 2, used.shape)[used]
    x_hat = x0 - np.sum(w2 * e) / np.sum(w2)
    m, sd = x_hat - 20e3, 1.0 / np.sqrt(np.sum(w2))  # prior as strong as the data
    x_map = (np.sum(w2) * x_hat + m / sd**2) / (np.sum(w2) + 1 / sd**2)
    prob = dyn.Problem(base, ps, wins, chans, dt=1e-2, prior={"block_weight": (m, sd)})
    res = dyn.fit(prob, "lm", x0=[x0], max_iter=20, ftol=1e-12, stats=False)
    assert abs(res.x[0] - x_map) < 1.0  # [N]; x_map is 10 kN from both x_hat and m
    trf = dyn.fit(prob, "trf", x0=[x0], max_iter=20, ftol=1e-12, xtol=1e-12, stats=False)
    assert abs(trf.x[0] - x_map) < 1.0
    # the prior row and its Jacobian column
    z = ps.to_free(res.x)
    r, J = prob.residual_and_jacobian(z)
    assert r.size == prob.n_data + 1
    np.testing.assert_allclose(r[-1], (res.x[0] - m) / sd, rtol=1e-9)
    hz = 1e-6
    fd = (prob.residual(z + hz)[-1] - prob.residual(z - hz)[-1]) / (2 * hz)
    np.testing.assert_allclose(J[-1, 0], fd, rtol=1e-6)
    # the posterior variance, with s² = Σ r²/(n - p) of the data rows
    _, std, _, _ = dyn.covariance(prob, z, noise="rms")
    s2 = np.sum(r[:prob.n_data] ** 2) / (prob.n_used - 1)
    np.testing.assert_allclose(std[0], np.sqrt(s2 / (np.sum(w2) + s2 / sd**2)), rtol=1e-6)
    # the report and the JSON say which prior was used
    from calibration.report import markdown

    md = markdown(res)
    assert "prior mean ± sd" in md and f"{m:.5g} ± {sd:.2g}" in md and "with the prior rows" in md
    assert res.to_dict()["prior"] == {"block_weight": [m, sd]}


def test_bad_prior_errors(case_model, flat_log):
    base, ps = case_model
    clean = flat_log
    wins = dyn.prepare(clean, [dyn.Window(0, 30, hole_depth=2650.0)], CHANNELS)
    for prior, match in [({"k_wob": (1.0, 0.1)}, "not fitted"),
                         ({"mu.open_hole": (0.3, 0.0)}, "sd > 0"),
                         ({"mu.open_hole": (0.3,)}, r"\[mean, sd\]"),
                         ({"mu.open_hole": (2.0, 0.1)}, "outside its bounds")]:
        with pytest.raises(ConfigError, match=match):
            dyn.Problem(base, ps, wins, CHANNELS, dt=1e-2, prior=prior)


@pytest.mark.slow
def test_lm_eager_jacobians_take_the_same_steps(case):
    """LM with each trial's Jacobian computed in the same forward-mode pass (the default) takes
    the same steps as LM that runs the residual and, for accepted steps, the Jacobian apart."""
    base, ps, clean, _ = case
    wins = dyn.prepare(clean, WINDOWS, CHANNELS, spinup=15.0)
    prob = dyn.Problem(base, ps, wins, CHANNELS, dt=1e-2)
    z0 = ps.to_free(ps.initial())
    za, ha, na, _ = dyn._lm(prob, z0, max_iter=3, eager=True)
    n_eager = (prob.n_fev, prob.n_jev)
    zb, hb, nb, _ = dyn._lm(prob, z0, max_iter=3, eager=False)
    assert na == nb == 3
    np.testing.assert_allclose(za, zb, rtol=1e-9)
    np.testing.assert_allclose(ha, hb, rtol=1e-9)
    assert n_eager[0] == 0  # no separate residual runs in eager mode
