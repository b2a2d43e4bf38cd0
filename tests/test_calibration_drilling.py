"""Drilling case of the dynamic fit (issue 5): μ_k (open hole) and the k_WOB factor, with the
block weight, from 1 Hz surface hookload and torque while drilling on bottom (WOB = k_WOB x depth
of cut moves the hookload; ROP and rpm steps change the depth of cut), and the coverage of the
Gauss-Newton 95 % intervals over noise draws.

Short version of experiments/calibration/drilling_coverage.py (which uses 10 min of data and
30 draws): 5-element Hebron-like string, 60 s log, one compilation shared by all fits."""

import numpy as np
import pytest

import jaxdrill as jd
from calibration import dynamic as dyn
from calibration.losses import ChannelSpec
from calibration.params import ParamSet
from jaxdrill.examples import hebron_like
from jaxdrill.units import to_si as si

NOISE = {"hookload": 5e3, "torque": 200.0}
CHANNELS = [ChannelSpec("hookload", scale=NOISE["hookload"]),
            ChannelSpec("torque", scale=NOISE["torque"])]
NAMES = ["mu.open_hole", "k_wob", "block_weight"]
TRUTH = np.array([0.30, 1.25, 3.3e5])
START = np.array([0.25, 1.0, 3.0e5])
DURATION, WOB0 = 60.0, 5e4


@pytest.fixture(scope="module")
def case():
    base = hebron_like(block_weight=3e5)
    ps = ParamSet(NAMES, base)
    truth = ps.apply(base, TRUTH)
    drive = jd.drive_from_phases([
        jd.Phase("drill", 20, si(30, "m_per_h"), si(120, "rpm"), ramp=5),
        jd.Phase("drill", 20, si(45, "m_per_h"), si(160, "rpm"), ramp=3),
        jd.Phase("drill", 20, si(20, "m_per_h"), si(80, "rpm"), ramp=3)])
    return base, ps, truth, drive


def _fit(case, seed=None, x0=None, max_iter=12):
    base, ps, truth, drive = case
    noisy = seed is not None
    log = dyn.synthetic_log(truth, drive, DURATION, wob0=WOB0, noise=NOISE if noisy else None,
                            seed=seed or 0, nulls=2 if noisy else 0, spikes=1 if noisy else 0)
    wins = dyn.prepare(log, [dyn.Window(0.0, DURATION, "drill", on_bottom=True, wob0=WOB0)],
                       CHANNELS, spinup=0.0)
    prob = dyn.Problem(base, ps, wins, CHANNELS, dt=1e-2)
    return dyn.fit(prob, "lm", x0=START if x0 is None else x0, max_iter=max_iter, ftol=1e-6,
                   stats=False)


def test_drilling_case_is_sensitive_to_k_wob(case):
    """The premise: on bottom, a 10 % change of k_WOB moves the hookload (through WOB = k_WOB x
    depth of cut) by more than one noise std once the depth of cut has settled: about 6 x
    the standard error of a 30 s mean."""
    base, ps, truth, drive = case
    a = jd.simulate(truth, drive, DURATION, dt=1e-2, ts=np.arange(0, 61.0), wob0=WOB0)
    b = jd.simulate(ps.apply(base, TRUTH * [1, 1.1, 1]), drive, DURATION, dt=1e-2,
                    ts=np.arange(0, 61.0), wob0=WOB0)
    dh = np.abs(np.asarray(a.hookload - b.hookload))[-30:]
    assert np.mean(dh) > NOISE["hookload"], np.mean(dh)


@pytest.mark.slow
def test_drilling_recovers_truth_without_noise(case):
    """Start 17 %, 20 %, 9 % off; noise-free log from rest (no spin-up): exact to 0.5 %."""
    res = _fit(case)
    np.testing.assert_allclose(res.x, TRUTH, rtol=5e-3)
    assert res.loss < 1e-3 * res.loss0


@pytest.mark.slow
def test_drilling_recovers_truth_with_noise(case):
    """Realistic 1 Hz noise, nulls and a spike: μ_k and k_WOB within 5 % (issue 5 tolerance),
    block weight within 2 %, truth inside 3 std."""
    res = _fit(case, seed=7)
    err = np.abs(res.x / TRUTH - 1)
    assert err[0] < 0.05 and err[1] < 0.05 and err[2] < 0.02, res.x
    assert np.all(np.abs(res.x - TRUTH) < 3 * res.std), (res.x, res.std)


@pytest.mark.slow
def test_interval_coverage_over_noise_draws(case):
    """10 noise draws: each nominal 95 % interval covers the truth in >= 7 of 10 (P(<= 6 of 10)
    = 0.001 at the nominal rate; an std understated by 2x gives about 68 %, i.e. this fails
    half the time). Fits start at the truth (the minimiser, not the start, is tested); the
    30-draw study is experiments/calibration/drilling_coverage.py."""
    hits = []
    for k in range(10):
        res = _fit(case, seed=100 + k, x0=TRUTH, max_iter=5)
        assert np.all(np.isfinite(res.std))
        hits.append(np.abs(res.x - TRUTH) <= 1.96 * res.std)
    cover = np.mean(hits, axis=0)
    assert np.all(cover >= 0.7), cover
