"""Metrics on signals with known answers (sine, stuck-then-slip trace, constant drilling)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdrill import metrics as mt

DT = 1e-3


def _sine(mean=10.0, amp=4.0, per=2.5, t1=20.0):
    ts = np.arange(0.0, t1, DT)
    return ts, mean + amp * np.sin(2 * np.pi * ts / per + 0.3)


def _stick_slip(stuck=3.0, slip=2.0, amp=15.0, cycles=6):
    """w = 0 for ``stuck`` s, then a half sine of height ``amp`` for ``slip`` s, repeated."""
    per = stuck + slip
    ts = np.arange(0.0, cycles * per, DT)
    ph = np.mod(ts, per)
    w = np.where(ph < stuck, 0.0, amp * np.sin(np.pi * np.clip(ph - stuck, 0, slip) / slip))
    return ts, w, per


def test_sine_known_answers():
    ts, w = _sine()
    assert float(mt.severity(w)) == pytest.approx(4.0 / 10.0, rel=1e-5)
    assert float(mt.peak(w)) == pytest.approx(14.0, rel=1e-6)
    assert float(mt.period(ts, w)) == pytest.approx(2.5, rel=1e-4)
    assert float(mt.stuck_fraction(w, 0.1)) == 0.0
    # a sine through zero: |sin| < s for a share 2 arcsin(s)/π of the time
    w0 = 4.0 * np.sin(2 * np.pi * ts / 2.5)
    assert float(mt.stuck_fraction(w0, 1.0)) == pytest.approx(2 * np.arcsin(0.25) / np.pi,
                                                               abs=2e-3)


def test_stuck_then_slip_known_answers():
    ts, w, per = _stick_slip()
    assert float(mt.stuck_fraction(w, 1e-9 + 1e-12)) == pytest.approx(3.0 / 5.0, abs=2e-3)
    assert float(mt.period(ts, w)) == pytest.approx(per, rel=1e-3)
    mean = 15.0 * (2 / np.pi) * 2.0 / 5.0
    assert float(mt.severity(w)) == pytest.approx(15.0 / (2 * mean), rel=1e-3)
    assert float(mt.peak(w)) == pytest.approx(15.0, rel=1e-5)


def test_smooth_surrogates_converge_and_have_gradients():
    ts, w, _ = _stick_slip()
    exact = float(mt.severity(w))
    errs = [abs(float(mt.smooth_severity(jnp.asarray(w), s)) - exact) for s in (0.5, 0.05, 0.005)]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 0.01 * exact
    assert float(mt.smooth_severity(jnp.full(100, 3.0), 0.1)) == pytest.approx(0.0, abs=1e-12)
    g = jax.grad(lambda a: mt.smooth_severity(a * jnp.asarray(w) + 1.0))(1.0)
    assert np.isfinite(float(g)) and float(g) > 0
    sf = float(mt.smooth_stuck_fraction(jnp.asarray(w), 0.1, 0.001))
    assert sf == pytest.approx(float(mt.stuck_fraction(w, 0.1)), abs=0.01)


def test_no_oscillation_period_is_nan():
    ts = np.arange(0, 5, DT)
    assert np.isnan(float(mt.period(ts, np.full_like(ts, 2.0))))


def test_mse_teale_constant_signals():
    d = 0.2159  # 8.5 in
    area = np.pi * d**2 / 4
    wob, tob, rpm, rop = 100e3, 5e3, 120.0, 20.0 / 3600
    omega = rpm * 2 * np.pi / 60
    teale = wob / area + 2 * np.pi * (rpm / 60) * tob / (area * rop)
    n = 50
    got = mt.mse_teale(np.full(n, wob), np.full(n, tob), np.full(n, omega), np.full(n, rop), d)
    assert float(got) == pytest.approx(teale, rel=1e-12)
    assert float(mt.mean_rop(np.full(n, rop))) == pytest.approx(rop)


def test_axial_stick_fraction():
    t = np.arange(0, 10, DT)
    vb = np.where(t < 2, 0.0, 0.01)  # block moves from 2 s
    v1 = np.where((t > 4) & (t < 7), 0.0, 0.01)  # element 1 held for 3 s of 8 moving
    v = np.stack([vb, v1], axis=1)
    got = np.asarray(mt.axial_stick_fraction(v, vb, 1e-4))
    assert got[0] == pytest.approx(0.0)
    assert got[1] == pytest.approx(3.0 / 8.0, abs=1e-3)


def test_window_and_bundle_under_vmap():
    ts, w = _sine()
    sl = mt.window(ts, 5.0)
    assert ts[sl][0] == pytest.approx(5.0)
    batch = jnp.stack([jnp.asarray(w[sl]), 2 * jnp.asarray(w[sl])])
    out = jax.jit(jax.vmap(lambda x: mt.stick_slip_metrics(jnp.asarray(ts[sl]), x)))(batch)
    np.testing.assert_allclose(np.asarray(out["severity"]), [0.4, 0.4], rtol=1e-5)
    np.testing.assert_allclose(np.asarray(out["period"]), [2.5, 2.5], rtol=1e-4)
