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
def case():
    dp = jd.DrillPipe(2350, si(5.875, "in"), si(5.045, "in"), si(7.0, "in"),
                      si(23.4, "lb_per_ft"), n_elements=3)
    hw = jd.HWDP(140, si(5.875, "in"), si(4.0, "in"), si(7.0, "in"), si(57.0, "lb_per_ft"),
                 n_elements=1)
    dc = jd.Collar(110, si(8.0, "in"), si(2.8125, "in"), si(150.0, "lb_per_ft"), n_elements=1)
    well = jd.Well(build_hold_survey(500.0, np.radians(3) / 30, np.radians(60), 2700.0),
                   si(12.25, "in"), casing_shoe_md=1500.0)
    base = jd.build_model(jd.DrillString([dp, hw, dc], jd.Bit(si(12.25, "in"))), well,
                          ccs=si(20, "ksi"), block_weight=3e5)
    ps = ParamSet(list(TRUTH), base)
    truth = ps.apply(base, np.array(list(TRUTH.values())))
    drive = jd.drive_from_phases([jd.Phase("pooh_rotate", 30, -0.1, si(100, "rpm"), ramp=10),
                                  jd.Phase("rih", 30, 0.15, 0.0, ramp=5)])
    # the same logging gap in both logs keeps the shapes (and the compiled fit) the same
    clean = dyn.synthetic_log(truth, drive, 60, hole_depth=2650.0, gap=(44, 47))
    noisy = dyn.synthetic_log(truth, drive, 60, hole_depth=2650.0, noise=NOISE, seed=3,
                              nulls=3, spikes=2, gap=(44, 47))
    return base, ps, clean, noisy


# two windows fitted jointly (vmapped): the first from rest, the second starts moving (after
# the spin-up ramp). Same shapes for both tests: one compilation.
WINDOWS = [dyn.Window(0, 45, "a", hole_depth=2650.0), dyn.Window(30, 60, "b", hole_depth=2650.0)]


def _fit(case, log, **kw):
    base, ps, _, _ = case
    wins = dyn.prepare(log, WINDOWS, CHANNELS, spinup=15.0)
    prob = dyn.Problem(base, ps, wins, CHANNELS, dt=1e-2)
    return dyn.fit(prob, "lm", max_iter=10, ftol=1e-4, **kw)


def test_recovers_truth_without_noise(case):
    """Tolerance 1 %: the drive is rebuilt from 1 Hz samples and the spin-up is not the
    logged history, so a clean log is not matched exactly."""
    res = _fit(case, case[2], stats=False)
    np.testing.assert_allclose(res.x, list(TRUTH.values()), rtol=0.01)
    assert res.loss < 0.2 * res.loss0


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


def test_bad_config_errors(case):
    base, ps, clean, _ = case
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
