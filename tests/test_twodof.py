"""2-DOF torsional models: scenarios, analytic steady states, the event-based Karnopp
reference, batch = alone, gradients."""

import glob
import os
import sys

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

from jaxdrill import metrics as mt
from jaxdrill.twodof import TwoDOF, TwoDOFDrive, bit_friction, load_twodof_scenario, simulate_twodof

ROOT = os.path.dirname(os.path.dirname(__file__))
sys.path.insert(0, os.path.join(ROOT, "experiments", "twodof"))
import reference as ref  # noqa: E402

SC = os.path.join(ROOT, "datasets", "scenarios")
P004 = TwoDOF(J_t=2122., J_b=374., k=473., c=23.2, c_t=425., c_b=50., R_b=0.155575,
              wob=97347., mu_s=0.87, mu_c=0.55)


@jax.jit
def _run(p, d):
    return simulate_twodof(p, d, 40.0, dt=5e-3, save_every=0.05, throw=False)


def test_scenarios_load_in_si():
    files = sorted(glob.glob(os.path.join(SC, "twodof_*.toml")))
    assert len(files) == 4
    for f in files:
        s = load_twodof_scenario(f)
        assert s.t1 > 0 and s.dt > 0 and s.drive.mode in ("speed", "coupled", "dc")
    b = load_twodof_scenario(os.path.join(SC, "twodof_002_benchmark.toml"))
    assert float(b.params.R_b) == pytest.approx(4.25 * 0.0254)
    assert float(b.drive.omega) == pytest.approx(100 * 2 * np.pi / 60)
    d = load_twodof_scenario(os.path.join(SC, "twodof_003_dcmotor.toml"))
    assert float(d.params.wob) == pytest.approx(20000 * 9.80665)
    r = load_twodof_scenario(os.path.join(SC, "twodof_004_rocks.toml"))
    assert r.meta["rocks"]["P-Cg-Qtz Ss"] == [1.07, 0.59]


def test_steady_twist_imposed_speed():
    """At 20 rad/s (seed 004 Fig 3: no stick-slip) the twist settles at (c_b ω + T_fb(ω)) / k."""
    d = TwoDOFDrive(mode="speed", omega=20.0)
    res = jax.jit(lambda p: simulate_twodof(p, d, 150.0, dt=1e-2, throw=False))(P004)
    assert res.ok
    w = 20.0
    phi = (50.0 * w + float(bit_friction(P004, jnp.asarray(w)))) / 473.0
    assert float(res.channels["twist"][-1]) == pytest.approx(phi, rel=2e-3)
    assert float(res.channels["bit_speed"][-1]) == pytest.approx(w, rel=2e-3)


def test_dc_motor_off_bottom_steady_speed():
    """Off bottom the DC-motor model is linear: ω = v nK / (nK² + R (c_t + c_b))."""
    p = eqx.tree_at(lambda q: (q.wob, q.c_t, q.c_b, q.J_t, q.J_b), P004,
                    (jnp.asarray(0.0), jnp.asarray(51.38), jnp.asarray(39.79),
                     jnp.asarray(1030.45), jnp.asarray(223.44)))
    d = TwoDOFDrive(mode="dc", voltage=225.0)
    res = _run(p, d)
    nk, r = 43.2, 0.01
    w = 225.0 * nk / (nk**2 + r * (51.38 + 39.79))
    assert float(res.channels["top_drive_speed"][-1]) == pytest.approx(w, rel=1e-3)
    i = (225.0 - nk * w) / r
    assert float(res.channels["motor_current"][-1]) == pytest.approx(i, rel=2e-2)


def test_torque_mode_steady_speed():
    """High imposed torque (seed 004 §3.2, 18000 N m, Phy): T_m = (c_t + c_b) ω + T_fb(ω)."""
    p = eqx.tree_at(lambda q: (q.mu_s, q.mu_c), P004, (jnp.asarray(0.42), jnp.asarray(0.38)))
    res = jax.jit(lambda p: simulate_twodof(p, TwoDOFDrive(mode="torque", torque=18000.0),
                                            150.0, dt=1e-2, throw=False))(p)
    w = brentq(lambda w: 475.0 * w + float(bit_friction(p, jnp.asarray(w))) - 18000.0, 0.1, 50)
    assert float(res.channels["bit_speed"][-1]) == pytest.approx(w, rel=1e-3)


def test_converges_to_event_based_karnopp():
    """Seed 004, Cgl at 5 rad/s: peak, period and stuck share approach the non-smooth event-based
    scipy solution as the regularisation width ε shrinks (experiments/twodof/convergence.py)."""
    d = TwoDOFDrive(mode="speed", omega=5.0)
    ts = np.arange(0.0, 40.0 + 1e-9, 0.05)
    w_ref = ref.karnopp_event(P004, d, 40.0, ts)
    sl = mt.window(ts, 15.0)
    errs = []
    for eps in (1e-2, 1e-4):
        w = np.asarray(_run(eqx.tree_at(lambda q: q.width, P004, jnp.asarray(eps)), d)
                       .channels["bit_speed"])
        errs.append([abs(w[sl].max() - w_ref[sl].max()),
                     abs(float(mt.period(ts[sl], w[sl])) - float(mt.period(ts[sl], w_ref[sl])))])
    errs = np.array(errs)
    assert np.all(errs[1] < errs[0])
    assert errs[1, 0] < 0.1  # peak bit speed within 0.1 rad/s of 16.4
    assert errs[1, 1] < 0.1  # period within 0.1 s of 7.2 s


def test_batch_equals_alone():
    wobs = jnp.array([37347.0, 57347.0, 97347.0])
    d = TwoDOFDrive(mode="speed", omega=5.0)

    def metrics(wob):
        r = simulate_twodof(eqx.tree_at(lambda q: q.wob, P004, wob), d, 40.0, dt=5e-3,
                            throw=False)
        return mt.stick_slip_metrics(r.ts[400:], r.channels["bit_speed"][400:])

    batch = jax.jit(jax.vmap(metrics))(wobs)
    one = jax.jit(metrics)
    for i, wob in enumerate(wobs):
        alone = one(wob)
        for k in ("severity", "stuck_fraction", "peak_bit_speed", "mean_bit_speed"):
            assert float(batch[k][i]) == pytest.approx(float(alone[k]), rel=1e-9, abs=1e-12)
    assert float(batch["severity"][2]) > 1.0  # stick-slip at the paper's base WOB


def test_gradient_matches_finite_difference():
    """d(mean bit speed)/d ω_set near steady rotation is ~1; the smooth severity has a finite
    gradient through the stick-slip solution that matches central differences."""
    def sev(om, wob):
        p = eqx.tree_at(lambda q: q.wob, P004, wob)
        r = simulate_twodof(p, TwoDOFDrive(mode="speed", omega=om), 30.0, dt=1e-2,
                            throw=False, adjoint=diffrax.ForwardMode())
        w = r.channels["bit_speed"][300:]
        return mt.smooth_severity(w, 0.5), jnp.mean(w)

    f = jax.jit(sev)
    g = jax.jit(jax.jacfwd(sev, argnums=0))
    h = 1e-3
    _, gm = g(20.0, 97347.0)
    fdm = (f(20.0 + h, 97347.0)[1] - f(20.0 - h, 97347.0)[1]) / (2 * h)
    assert float(gm) == pytest.approx(float(fdm), rel=1e-4)
    assert float(gm) == pytest.approx(1.0, abs=0.05)  # transient almost gone at 30 s
    gs, _ = g(5.0, 97347.0)
    fd = (f(5.0 + h, 97347.0)[0] - f(5.0 - h, 97347.0)[0]) / (2 * h)
    assert np.isfinite(float(gs))
    assert float(gs) == pytest.approx(float(fd), rel=5e-2, abs=1e-3)
