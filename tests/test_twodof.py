"""2-DOF torsional models: scenarios and their config errors, the bit-speed step (bracketed
Newton, exact Karnopp inclusion), analytic steady states, the event-based Karnopp reference,
failure reporting, channel selection, batch = alone, gradients.

Compiled functions are shared (one per drive mode and friction law, dt traced)."""

import dataclasses
import glob
import logging
import os

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import twodof_reference as ref
from scipy.optimize import brentq

import jaxdrill
from jaxdrill import metrics as mt
from jaxdrill import twodof as td
from jaxdrill.config import ConfigError
from jaxdrill.twodof import (
    TwoDOF,
    TwoDOFDrive,
    TwoDOFSemiImplicit,
    at_rest,
    bit_friction,
    load_twodof_scenario,
    simulate_twodof,
    slip_torque,
    static_torque,
    steady_state,
)

ROOT = os.path.dirname(os.path.dirname(__file__))
SC = os.path.join(ROOT, "datasets", "scenarios")
# seed 004 Table 2 with Cgl (Table 1)
P004 = TwoDOF(J_t=2122., J_b=374., k=473., c=23.2, c_t=425., c_b=50., R_b=0.155575,
              wob=97347., mu_s=0.87, mu_c=0.55)
K004 = dataclasses.replace(P004, friction="karnopp", width=1e-6)
T1, SAVE = 40.0, 0.05
TS = np.arange(0.0, T1 + 1e-9, SAVE)
MAX_STEPS = int(T1 / 1e-3) + 16  # dt is traced below: steps bounded for dt >= 1e-3


def _runner(mode, set_name):
    """jit(p, set-point, dt, y0) -> Result on TS for one drive mode (one compile per friction
    law: it is static)."""
    @jax.jit
    def run(p, value, dt, y0):
        d = TwoDOFDrive(mode=mode, **{set_name: value})
        return simulate_twodof(p, d, T1, dt=dt, ts=TS, y0=y0, throw=False,
                               max_steps=MAX_STEPS)

    return run


RUN = {m: _runner(m, s) for m, s in (("speed", "omega"), ("torque", "torque"),
                                      ("coupled", "omega"), ("dc", "voltage"))}


def _run(p, mode, value, dt=5e-3, y0=None):
    d = TwoDOFDrive(mode=mode, **({"torque": value} if mode == "torque" else
                                  {"voltage": value} if mode == "dc" else {"omega": value}))
    y0 = at_rest(p, d) if y0 is None else y0
    return RUN[mode](p, jnp.asarray(value, dtype=float), jnp.asarray(dt), y0)


# -- scenarios and config ---------------------------------------------------------------------
def test_scenarios_load_in_si():
    files = sorted(glob.glob(os.path.join(SC, "twodof_*.toml")))
    assert len(files) == 4
    for f in files:
        s = load_twodof_scenario(f)
        assert s.t1 > 0 and s.dt > 0 and s.drive.mode in ("speed", "coupled", "dc")
        assert s.params.friction == "karnopp"  # each source's law
    b = load_twodof_scenario(os.path.join(SC, "twodof_002_benchmark.toml"))
    assert float(b.params.R_b) == pytest.approx(4.25 * 0.0254)
    assert float(b.drive.omega) == pytest.approx(100 * 2 * np.pi / 60)
    assert b.meta["cases"]["omega_rpm"][0] == 30  # data tables stay raw
    d = load_twodof_scenario(os.path.join(SC, "twodof_003_dcmotor.toml"))
    assert float(d.params.wob) == pytest.approx(20000 * 9.80665)
    assert float(d.params.v_f) == 0.0 and float(d.params.T_cut) == 2600.0
    assert float(d.params.eps_rock) == pytest.approx(130e6)
    r = load_twodof_scenario(os.path.join(SC, "twodof_004_rocks.toml"))
    assert r.meta["rocks"]["P-Cg-Qtz Ss"] == [1.07, 0.59]
    assert r.y0 is None and r.meta["scenario"]["name"] == "seed004_rocks"
    k = load_twodof_scenario(os.path.join(SC, "twodof_002_k421.toml"))
    assert k.y0 is not None and float(k.y0[1]) == pytest.approx(50 * 2 * np.pi / 60)


BASE = """[params]
J_t_kg_m2 = 2122.0
J_b_kg_m2 = 374.0
k_N_m_per_rad = 473.0
c_N_m_s_per_rad = 23.2
c_t_N_m_s_per_rad = 425.0
c_b_N_m_s_per_rad = 50.0
R_b_in = 6.125
wob_kN = 97.347
mu_s = 0.87
mu_c = 0.55
"""


@pytest.mark.parametrize("extra, match", [
    ("Jb_kg_m2 = 3.0\n", r"params\.Jb_kg_m2: unknown field\. Did you mean 'J_b_kg_m2'"),
    ("wob_ft = 3.0\n", r"params\.wob_ft: 'ft' is a unit of length, but wob is a force"),
    ("friction = \"coulomb\"\n", r"params\.friction: 'coulomb' is not allowed"),
    ("v_f_rad_per_s = 0.0\n", r"params\.v_f: 0 .* needs friction = \"karnopp\""),
    ("[drive]\nmode = \"coupled\"\n", r"params\.k_m: the coupled drive needs a motor coupling"),
    ("[simulaton]\nt1_s = 3\n", r"\[simulaton\]: unknown section\. Did you mean \[simulation\]"),
    ("friction = \"karnopp\"\n[drive]\nmode = \"torque\"\ntorque_N_m = 100.0\n[start]\n"
     "state = \"steady\"\n",
     r"start\.state: no sliding equilibrium"),
])
def test_config_errors_name_the_field(tmp_path, extra, match):
    f = tmp_path / "twodof_bad.toml"
    f.write_text(BASE + extra)
    with pytest.raises(ConfigError, match=match):
        load_twodof_scenario(f)


def test_config_missing_field_and_si(tmp_path):
    f = tmp_path / "twodof_missing.toml"
    f.write_text(BASE.replace("mu_c = 0.55\n", ""))
    with pytest.raises(ConfigError, match=r"params\.mu_c: missing"):
        load_twodof_scenario(f)
    f.write_text(BASE + "[drive]\nmode = \"speed\"\nomega_rpm = 60\n[start]\nstate = \"steady\"\n"
                 "twist_deg = 90\n")
    s = load_twodof_scenario(f)
    assert float(s.params.R_b) == pytest.approx(0.155575)
    assert float(s.params.wob) == pytest.approx(97347.0)
    assert float(s.y0[2]) == pytest.approx(np.pi / 2)  # override of the steady twist
    assert float(s.y0[3]) == pytest.approx(2 * np.pi)


# -- the bit-speed step -----------------------------------------------------------------------
def test_bracketed_newton_takes_an_upward_root_where_weakening_is_steep():
    """Seed 003 friction as a smooth law with v_f = 1e-3 (β ΔT γ / v_f ≈ 18 at h = 2 ms: the
    scalar equation g(w) = w − u + β T_fb(w) has three roots for some u). From starts all over
    the range the iteration converges (err <= 1) to a root of g where g increases (checked on a
    fine grid, independent of the iteration)."""
    p = TwoDOF(J_t=1030.45, J_b=223.44, k=481.29, c=0.0, c_t=51.38, c_b=39.79, R_b=0.1,
               wob=196133.0, mu_s=0.6, mu_c=0.4, arm=0.5, T_cut=2600.0, gamma_b=1.0, v_f=1e-3)
    beta = 2e-3 / 223.44
    assert beta * 0.5 * 0.1 * 196133.0 * 0.2 / 1e-3 > 10
    us = jnp.linspace(-0.1, 0.1, 21)
    uu, ww = jnp.meshgrid(us, us)

    @jax.jit
    def solve(u, w0):
        w, err = jax.vmap(lambda a, b: td._bit_speed_smooth(p, a, beta, b, 60, 1e-9, 1e-10))(
            u, w0)
        gfun = jax.vmap(jax.value_and_grad(lambda x: x + beta * bit_friction(p, x)))
        g, dg = gfun(w)
        return w, err, g - u, dg

    w, err, g, dg = solve(uu.ravel(), ww.ravel())
    assert bool(jnp.all(err <= 1.0))
    assert float(jnp.max(jnp.abs(g))) < 1e-9
    assert bool(jnp.all(dg > 0))
    assert np.any(np.isclose(np.asarray(uu.ravel()), 0.07))  # inside the three-root range
    # and the equation does have a decreasing middle root for some of these u
    grid = np.linspace(1e-3, 0.2, 20001)
    f = grid + beta * np.asarray(bit_friction(p, jnp.asarray(grid)))
    assert np.any(np.diff(f) < 0)


def test_karnopp_step_is_the_exact_inclusion():
    """w + β T_fb(w) ∋ u: stuck (w = 0) while |u| <= β T_s for a stuck bit, else the slip root;
    for the jump law (v_f = 0) the slip root is |u| − β T_d in closed form."""
    p = TwoDOF(J_t=1.0, J_b=1.0, k=1.0, c=0.0, c_t=0.0, c_b=0.0, R_b=0.1, wob=1e4, mu_s=0.6,
               mu_c=0.4, v_f=0.0, friction="karnopp")
    beta = 1e-3
    t_s, t_d = float(static_torque(p)), float(slip_torque(p, 1.0))
    assert (t_s, t_d) == pytest.approx((600.0, 400.0))
    step = jax.jit(lambda u, w0: td._bit_speed_karnopp(p, u, beta, w0, 60, 1e-12, 1e-14))
    s, err, stuck, sig = step(0.5, 0.0)  # stuck bit, |u| = 0.5 < β T_s = 0.6: stays stuck
    assert bool(stuck)
    s, err, stuck, sig = step(0.5, 1.0)  # slipping bit, |u| > β T_d = 0.4: keeps slipping
    assert not bool(stuck) and float(s) == pytest.approx(0.1, abs=1e-12) and float(sig) == 1
    s, err, stuck, sig = step(-0.7, 0.0)  # breaks free backwards
    assert not bool(stuck) and float(sig * s) == pytest.approx(-0.3, abs=1e-12)
    s, err, stuck, sig = step(0.3, 1.0)  # would reverse: sticks (|u| < β T_d)
    assert bool(stuck)
    pe = dataclasses.replace(p, v_f=0.05)  # steep exponential weakening: root on f' > 0
    s, err, stuck, _ = jax.jit(lambda: td._bit_speed_karnopp(pe, 10.0, 0.02, 1.0, 60, 1e-12,
                                                             1e-14))()
    f = lambda x: x + 0.02 * float(slip_torque(pe, x)) - 10.0  # noqa: E731
    s_m = float(td._weakening_minimum(pe, 0.02))
    assert s_m > 0 and f(0.0) > f(s_m) and f(s_m) < 0  # non-monotone, and a slip root
    assert not bool(stuck) and float(s) == pytest.approx(brentq(f, s_m, 10.0), abs=1e-10)


def test_karnopp_law_converges_to_event_reference_first_order():
    """Seed 004, Cgl at 5 rad/s, Karnopp law (the paper's): against the event-based scipy
    solution (rtol 1e-10) the rms error of bit speed halves with dt (first order) and peak and
    period are within 0.05 at dt = 5 ms."""
    w_ref = ref.karnopp_event(K004, TwoDOFDrive(mode="speed", omega=5.0), T1, TS)
    sl = mt.window(TS, 15.0)
    rms, peak, period = [], [], []
    for dt in (1e-2, 5e-3):
        r = _run(K004, "speed", 5.0, dt)
        assert bool(r.ok)
        w = np.asarray(r.bit_speed)
        rms.append(np.sqrt(np.mean((w - w_ref) ** 2)))
        peak.append(abs(w[sl].max() - w_ref[sl].max()))
        period.append(abs(float(mt.period(TS[sl], w[sl])) - float(mt.period(TS[sl],
                                                                             w_ref[sl]))))
    assert 1.6 < rms[0] / rms[1] < 2.6
    assert rms[1] < 0.35 and peak[1] < 0.05 and period[1] < 0.05
    assert w_ref[sl].max() == pytest.approx(16.42, abs=0.01)  # seed 004 text: ≈ 16.34


@pytest.mark.slow
def test_smooth_law_converges_to_event_based_karnopp():
    """Seed 004, Cgl at 5 rad/s: peak and period of the smoothed law approach the non-smooth
    event-based scipy solution as the width ε shrinks (experiments/twodof/convergence.py)."""
    w_ref = ref.karnopp_event(P004, TwoDOFDrive(mode="speed", omega=5.0), T1, TS)
    sl = mt.window(TS, 15.0)
    errs = []
    for eps in (1e-2, 1e-4):
        w = np.asarray(_run(eqx.tree_at(lambda q: q.width, P004, jnp.asarray(eps)), "speed",
                            5.0).bit_speed)
        errs.append([abs(w[sl].max() - w_ref[sl].max()),
                     abs(float(mt.period(TS[sl], w[sl])) - float(mt.period(TS[sl], w_ref[sl])))])
    errs = np.array(errs)
    assert np.all(errs[1] < errs[0])
    assert errs[1, 0] < 0.1 and errs[1, 1] < 0.1


def test_seed003_jump_law_at_1ms_matches_event_reference():
    """Seed 003 Fig 8 (225 V, 20 t, two-level law v_f = 0) at dt = 1 ms, dc drive from rest:
    stick-slip, and bit speed close to the event-based solution (rms < 0.2 rad/s over 40 s;
    the old smooth law needed ε/v_f <= 1e-4 and dt ~ 3e-5). Off bottom (W = 0, T_cut = 0) the
    same compiled model reaches ω = v nK / (nK² + R (c_t + c_b)) (linear, analytic)."""
    s = load_twodof_scenario(os.path.join(SC, "twodof_003_dcmotor.toml"))
    r = _run(s.params, "dc", 225.0, 1e-3)
    assert bool(r.ok)
    w = np.asarray(r.bit_speed)
    w_ref = ref.karnopp_event(s.params, TwoDOFDrive(mode="dc", voltage=225.0), T1, TS)
    assert np.sqrt(np.mean((w - w_ref) ** 2)) < 0.2
    sl = mt.window(TS, 20.0)
    assert np.min(w[sl]) == 0.0 and np.min(w_ref[sl]) == 0.0  # stuck exactly
    assert np.max(w[sl]) == pytest.approx(np.max(w_ref[sl]), rel=0.01)
    off = eqx.tree_at(lambda q: (q.wob, q.T_cut), s.params, (jnp.asarray(0.0),
                                                             jnp.asarray(0.0)))
    r = _run(off, "dc", 225.0, 5e-3)
    nk, ra, cs = 43.2, 0.01, 51.38 + 39.79
    om = 225.0 * nk / (nk**2 + ra * cs)
    assert float(r.top_drive_speed[-1]) == pytest.approx(om, rel=1e-4)
    # the current settles with the slow, lightly damped bit mode (c_b / 2 J_b = 0.09 /s):
    # its mean over 20-40 s
    i_mean = float(np.mean(np.asarray(r.motor_current)[sl]))
    assert i_mean == pytest.approx((225.0 - nk * om) / ra, rel=2e-2)


# -- steady states and starts -----------------------------------------------------------------
def test_steady_states_against_analytic_balances():
    """steady_state against torque balances solved independently (brentq)."""
    w = 20.0
    y = steady_state(P004, TwoDOFDrive(mode="speed", omega=w))
    tb = 50.0 * w + float(bit_friction(P004, jnp.asarray(w)))
    assert np.asarray(y) == pytest.approx([0.0, w, tb / 473.0, w, 0.0])
    pc = dataclasses.replace(P004, k_m=500.0, c_m=85.0, friction="karnopp")
    y = steady_state(pc, TwoDOFDrive(mode="coupled", omega=w))
    tb = 50.0 * w + float(slip_torque(pc, w))
    assert float(y[0]) == pytest.approx((425.0 * w + tb) / 500.0)
    low = eqx.tree_at(lambda q: (q.mu_s, q.mu_c), K004, (jnp.asarray(0.42), jnp.asarray(0.38)))
    y = steady_state(low, TwoDOFDrive(mode="torque", torque=18000.0))
    om = brentq(lambda x: 475.0 * x + float(slip_torque(low, x)) - 18000.0, 0.1, 50)
    assert float(y[1]) == pytest.approx(om, rel=1e-9) and float(y[3]) == float(y[1])
    p3 = TwoDOF(J_t=1030.45, J_b=223.44, k=481.29, c=0.0, c_t=51.38, c_b=39.79, R_b=0.1,
                wob=196133.0, mu_s=0.6, mu_c=0.4, arm=0.5, T_cut=2600.0, v_f=0.0,
                friction="karnopp")
    y = steady_state(p3, TwoDOFDrive(mode="dc", voltage=275.0))
    t_d = 0.5 * 0.1 * 196133.0 * 0.4 + 2600.0
    om = brentq(lambda x: 43.2 * x + 0.01 * (91.17 * x + t_d) / 43.2 - 275.0, 0.1, 50)
    assert float(y[1]) == pytest.approx(om, rel=1e-9)
    assert float(y[4]) == pytest.approx((91.17 * om + t_d) / 43.2, rel=1e-9)
    stall = steady_state(K004, TwoDOFDrive(mode="torque", torque=4000.0))  # below T_d
    assert bool(jnp.all(jnp.isnan(stall[1])))
    rest = at_rest(P004, TwoDOFDrive(mode="speed", omega=w))
    assert np.asarray(rest) == pytest.approx([0.0, w, 0.0, 0.0, 0.0])


def test_runs_reach_and_keep_steady_states():
    """From rest at 20 rad/s (no stick-slip, seed 004 Fig 3) the run settles near the sliding
    equilibrium; started on it, it stays there (a fixed point of the step), also where a
    stick-slip cycle coexists with it (Cgl at 5 rad/s, stick-slip from rest): the start
    decides, which is why the seed 002 K421 onsets must start as the source's code starts.
    Torque mode (seed 004 §3.2, 18000 N m, Phy): the run from rest follows the event-based
    scipy solution and the run from steady_state stays on it."""
    d = TwoDOFDrive(mode="speed", omega=20.0)
    y_eq = steady_state(K004, d)
    r = _run(K004, "speed", 20.0, 1e-2)
    assert float(r.twist[-1]) == pytest.approx(float(y_eq[2]), rel=2e-2)
    r = _run(K004, "speed", 20.0, 1e-2, y_eq)
    assert np.max(np.abs(np.asarray(r.twist) - float(y_eq[2]))) < 1e-9
    d = TwoDOFDrive(mode="speed", omega=5.0)
    r = _run(K004, "speed", 5.0, 5e-3, steady_state(K004, d))
    assert np.max(np.abs(np.asarray(r.bit_speed) - 5.0)) < 1e-6
    low = eqx.tree_at(lambda q: (q.mu_s, q.mu_c), K004, (jnp.asarray(0.42), jnp.asarray(0.38)))
    dq = TwoDOFDrive(mode="torque", torque=18000.0)
    r = _run(low, "torque", 18000.0, 1e-2)
    w, w_ref = np.asarray(r.bit_speed), ref.karnopp_event(low, dq, T1, TS)
    assert np.sqrt(np.mean((w - w_ref) ** 2)) < 0.05
    r = _run(low, "torque", 18000.0, 1e-2, steady_state(low, dq))
    assert np.max(np.abs(np.asarray(r.bit_speed) - float(steady_state(low, dq)[1]))) < 1e-8


def test_coupled_mode_matches_event_reference():
    """Seed 002 benchmark as its A3 code runs it (Karnopp, x0 = 0, 100 rpm, 160 kN: stick-slip,
    Table 4.8 at J_d = 600) against the event-based scipy solution: peak and period within 1 %,
    stuck phases present in both; started on steady_state it stays there."""
    s = load_twodof_scenario(os.path.join(SC, "twodof_002_benchmark.toml"))
    om = float(s.drive.omega)
    r = _run(s.params, "coupled", om, 5e-3)
    w = np.asarray(r.bit_speed)
    w_ref = ref.karnopp_event(s.params, s.drive, T1, TS)
    sl = mt.window(TS, 20.0)
    assert np.min(w[sl]) == 0.0 and np.min(w_ref[sl]) == 0.0
    assert np.max(w[sl]) == pytest.approx(np.max(w_ref[sl]), rel=1e-2)
    assert float(mt.period(TS[sl], w[sl])) == pytest.approx(float(mt.period(TS[sl], w_ref[sl])),
                                                             rel=1e-2)
    y_eq = steady_state(s.params, s.drive)
    r = _run(s.params, "coupled", om, 5e-3, y_eq)
    assert np.max(np.abs(np.asarray(r.motor_twist) - float(y_eq[0]))) < 1e-8


# -- failures and channels --------------------------------------------------------------------
def test_failed_step_is_reported_never_a_result():
    """A non-finite parameter is refused before the solve, naming the field
    (jaxdrill.sanity); a non-finite state (here from a NaN drive speed) ends the run with code
    != 0, the message of jaxdrill.simulate, non-finite outputs after the failure, and
    SolveError when throw=True; a non-converged step
    gets the 2-DOF remedy. Channel selection: a repeated selection does not recompile, an
    unknown name is refused with a did-you-mean. (One compilation for all of it.)"""
    d = TwoDOFDrive(mode="speed", omega=5.0)
    sel = ("bit_speed", "tob")
    r = simulate_twodof(P004, d, 1.0, dt=5e-3, channels=sel)
    assert set(r.channels) == set(sel) and bool(r.ok) and int(r.code) == 0
    with pytest.raises(ValueError, match="params.J_b: must be finite"):
        simulate_twodof(eqx.tree_at(lambda q: q.J_b, P004, jnp.asarray(np.nan)), d, 1.0,
                        dt=5e-3, channels=sel)
    bad, d = P004, TwoDOFDrive(mode="speed", omega=float("nan"))
    r = simulate_twodof(bad, d, 1.0, dt=5e-3, channels=list(sel), throw=False)
    assert not bool(r.ok) and int(r.code) == int(diffrax.RESULTS.nonfinite._value)
    assert "NaN/inf" in r.message and not np.any(np.isfinite(np.asarray(r.bit_speed)[1:]))
    with pytest.raises(jaxdrill.SolveError, match="simulate_twodof failed: the state became"):
        simulate_twodof(bad, d, 1.0, dt=5e-3, channels=sel)
    stalled = td.TwoDOFResult(ts=r.ts, channels=r.channels, stats=r.stats,
                              result=diffrax.RESULTS.nonlinear_max_steps_reached)
    assert "2-DOF bit-speed iteration did not converge" in stalled.message
    with pytest.raises(ValueError, match="did you mean 'bit_speed'"):
        simulate_twodof(P004, d, 1.0, channels=("bit_sped",))
    assert set(td.CHANNEL_NAMES) <= set(jaxdrill.channels.CHANNELS)


def test_channels_selection_compiles_once(caplog):
    d = TwoDOFDrive(mode="speed", omega=5.0)
    sel = ("bit_speed", "tob")
    r = simulate_twodof(P004, d, 1.0, dt=5e-3, channels=sel)
    p2 = eqx.tree_at(lambda q: q.wob, P004, jnp.asarray(90e3))
    with jax.log_compiles(True), caplog.at_level(logging.WARNING):
        caplog.clear()
        r2 = simulate_twodof(p2, d, 1.0, dt=5e-3, channels=list(sel))
    assert not [m for m in caplog.messages if "Compiling" in m], caplog.messages
    assert float(r2.tob[-1]) != float(r.tob[-1])


@pytest.mark.slow
def test_iteration_cap_failure_is_reported():
    d = TwoDOFDrive(mode="speed", omega=5.0)
    solver = TwoDOFSemiImplicit(max_iterations=1)
    r = simulate_twodof(P004, d, 1.0, dt=5e-3, solver=solver, throw=False)
    assert int(r.code) == int(diffrax.RESULTS.nonlinear_max_steps_reached._value)
    assert "2-DOF bit-speed iteration did not converge" in r.message
    assert not np.all(np.isfinite(np.asarray(r.bit_speed)))
    with pytest.raises(jaxdrill.SolveError, match="simulate_twodof failed: the 2-DOF"):
        simulate_twodof(P004, d, 1.0, dt=5e-3, solver=solver)


# -- batching and gradients -------------------------------------------------------------------
@pytest.mark.slow
def test_batch_equals_alone():
    """jit(vmap) over WOB equals the same runs one at a time (seed 004 Cgl at 5 rad/s)."""
    wobs = jnp.array([37347.0, 57347.0, 97347.0])
    d = TwoDOFDrive(mode="speed", omega=5.0)
    y0 = at_rest(K004, d)

    def metrics(r):
        out = mt.stick_slip_metrics(r.ts[400:], r.channels["bit_speed"][400:])
        out["code"] = r.code
        return out

    batch = jax.jit(jax.vmap(lambda w: metrics(RUN["speed"](
        eqx.tree_at(lambda q: q.wob, K004, w), jnp.asarray(5.0), jnp.asarray(5e-3), y0))))(wobs)
    for i, wob in enumerate(wobs):
        alone = metrics(_run(eqx.tree_at(lambda q: q.wob, K004, wob), "speed", 5.0))
        for k in ("severity", "stuck_fraction", "peak_bit_speed", "mean_bit_speed"):
            assert float(batch[k][i]) == pytest.approx(float(alone[k]), rel=1e-9, abs=1e-12)
    assert np.all(np.asarray(batch["code"]) == 0)
    assert float(batch["severity"][2]) > 1.0  # stick-slip at the paper's base WOB


def test_gradient_matches_finite_difference():
    """Smooth law: d(mean bit speed)/d ω_set near steady rotation is ~1; the smooth severity
    has a finite gradient through the stick-slip solution that matches central differences.
    (Value and derivative from one forward-mode compilation.)"""
    def sev(om, wob):
        p = eqx.tree_at(lambda q: q.wob, P004, wob)
        r = simulate_twodof(p, TwoDOFDrive(mode="speed", omega=om), 30.0, dt=1e-2,
                            throw=False, adjoint=diffrax.ForwardMode())
        w = r.channels["bit_speed"][300:]
        return jnp.stack([mt.smooth_severity(w, 0.5), jnp.mean(w)])

    fj = jax.jit(lambda om, wob: jax.jvp(lambda o: sev(o, wob), (om,), (jnp.ones_like(om),)))
    h = 1e-3

    def check(om, k, rel, abs_=0.0):
        _, tangent = fj(jnp.asarray(om), jnp.asarray(97347.0))
        fd = (fj(jnp.asarray(om + h), jnp.asarray(97347.0))[0][k]
              - fj(jnp.asarray(om - h), jnp.asarray(97347.0))[0][k]) / (2 * h)
        assert np.isfinite(float(tangent[k]))
        assert float(tangent[k]) == pytest.approx(float(fd), rel=rel, abs=abs_)
        return float(tangent[k])

    assert check(20.0, 1, 1e-4) == pytest.approx(1.0, abs=0.05)  # transient gone at 30 s
    check(5.0, 0, 5e-2, 1e-3)
