"""The semi-implicit solver against independent references: scipy on the same right-hand side,
an event-based non-smooth stick-slip solution, finite differences for gradients."""

import warnings
from pathlib import Path

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree
from scipy.integrate import solve_ivp

import jaxdrill as jd
from jaxdrill.channels import surface_channels
from jaxdrill.examples import hebron_like, straight_well, uniform_string
from jaxdrill.forces import vector_field
from jaxdrill.model import place
from jaxdrill.units import to_si as si

ROOT = Path(__file__).resolve().parents[1]


def _radau(vf, channels_fn, y0, args, t_end, ts):
    """Channels of scipy Radau (rtol 1e-8, atol 1e-10, exact Jacobian by jax.jacfwd) on the
    vector field ``vf`` itself, at times ``ts``. (On the core case rtol 1e-10 moves the state by
    3e-11 of its largest magnitude and takes 5x longer; the errors measured against it are
    1e-4 and above.)"""
    flat0, unravel = ravel_pytree(y0)

    def rhs(t, x):
        return ravel_pytree(vf(t, unravel(x), args))[0]

    f, jac = jax.jit(rhs), jax.jit(jax.jacfwd(rhs, argnums=1))
    sol = solve_ivp(lambda t, x: np.asarray(f(t, x)), (0.0, t_end), np.asarray(flat0),
                    method="Radau", t_eval=ts, rtol=1e-8, atol=1e-10,
                    jac=lambda t, x: np.asarray(jac(t, x)))
    assert sol.status == 0
    # one compiled program (op by op, the vmapped channels took ~10 s)
    return eqx.filter_jit(lambda t, x, a: jax.vmap(lambda ti, xi: channels_fn(
        ti, unravel(xi), a))(t, x))(jnp.asarray(ts), jnp.asarray(sol.y.T), args)


def _radau_case(kind):
    """(model, y0, drive, control, vector field, channels fn, channels compared) of one case:
    a Hebron-like string (4 elements) lowered while rotating until it tags bottom and drills;
    the same with 4 rock-surface transport cells, or with a PI top drive; 900 m of pipe with a
    mud motor (seed 000's datasheet) in a vertical hole, pumps on, sliding onto bottom."""
    from jaxdrill import control as C
    from jaxdrill.examples_motor import SCOUT_675
    from jaxdrill.motor import MotorSpec
    from jaxdrill.string import Component, Motor

    keys = ("surface_torque", "hookload", "bit_speed", "wob")
    if kind == "fluid":  # the Hebron mud (Herschel-Bulkley), pumps on: fluid drag and jets
        from jaxdrill.hydraulics import Hydraulics
        from jaxdrill.scenario import load_scenario

        sc = load_scenario(ROOT / "datasets" / "scenarios" / "hebron_12in_drill_trip.toml")
        pipe, ann = sc.hydraulics.fluids(sc.well.mud_density)
        hyd = Hydraulics(pipe, ann, sc.hydraulics.tfa, v_reg=1e-2)
        model, y0 = place(hebron_like(n_dp=2, v_reg=1e-2, hydraulics=hyd), hole_depth=2600.1)
        drive = jd.drive_from_phases([jd.Phase("rih_rotate", 8.0, 0.05, si(60, "rpm"), ramp=3.0,
                                               flow=si(600, "gpm"), flow_ramp=3.0)])
        return (model, y0, drive, None, vector_field, surface_channels,
                keys + ("standpipe_pressure",))
    if kind == "motor":
        string = jd.DrillString([
            jd.DrillPipe(900.0, si(5.0, "in"), si(4.276, "in"), si(6.625, "in"),
                         si(19.5, "lb_per_ft"), n_elements=2),
            Motor(7.0, si(6.75, "in"), si(3.75, "in"), si(85.0, "lb_per_ft"), n_elements=1),
            Component("other", 4.0, si(3.5, "in"), 0.0, n_elements=1, mu_s=0.0, mu_k=0.0)],
            jd.Bit(si(7.875, "in"), blades=3, mass=40.0))
        m0 = jd.build_model(string, straight_well(0.0, 2000.0, si(7.875, "in")),
                            ccs=si(2.0, "ksi"), v_reg=1e-2,
                            motor=MotorSpec.from_datasheet(**SCOUT_675))
        model, y0 = place(m0, hole_depth=float(m0.nominal_bit_depth) + 0.1)
        drive = jd.drive_from_phases([jd.Phase("slide", 8.0, 0.05, 0.0, ramp=2.0,
                                               flow=si(320, "gpm"), flow_ramp=3.0)])
        # (the rotor speed is C1 Q here, exact in both: far from stall, no droop)
        return model, y0, drive, None, vector_field, surface_channels, keys + ("motor_dp",)
    model = hebron_like(n_dp=2, v_reg=1e-2, surface_cells=4 if kind == "cells" else 1)
    model, y0 = place(model, hole_depth=2600.1)
    drive = jd.drive_from_phases([jd.Phase("rih_rotate", 8.0, 0.05, si(60, "rpm"), ramp=3.0)])
    if kind == "control":
        ctl = C.Control(top_drive=C.plain_pi(bandwidth=3.0))
        y0 = C.wrap_initial_state(model, drive, ctl, y0)
        return (model, y0, drive, ctl, C.vector_field, C.controlled_channels,
                keys + ("top_drive_speed",))
    return model, y0, drive, None, vector_field, surface_channels, keys


_SLOW = pytest.mark.slow


@pytest.mark.parametrize("kind, order", [
    ("core", 2), pytest.param("core", 1, marks=_SLOW), pytest.param("cells", 2, marks=_SLOW),
    pytest.param("motor", 2, marks=_SLOW), pytest.param("control", 2, marks=_SLOW),
    pytest.param("fluid", 2, marks=_SLOW)])
def test_agrees_with_scipy_radau_on_the_same_rhs_and_converges_at_its_order(kind, order):
    """Reference: scipy Radau, rtol 1e-8, on the vector field itself (``jaxdrill.forces.
    vector_field``, or ``jaxdrill.control.vector_field`` with a controlled top drive), which
    calls the same force balance as the implicit step. The default step (two-stage SDIRK) is
    second order: the error falls about 4x per halving of dt (measured 4.6 for the core case,
    4.0-4.1 for the fluid case over 4 -> 1 ms); the first-order scheme
    (``SemiImplicit(order=1)``: backward Euler in the dissipative forces) halves it. Cases: the
    core model, rock-surface transport cells, a mud motor, a PI top drive, the fluid drag with
    pumps on (:func:`_radau_case`)."""
    model, y0, drive, ctl, vf, chan, keys = _radau_case(kind)
    ts = np.arange(0.0, 8.0001, 0.5)
    ref = _radau(vf, chan, y0, (model, drive, ctl), 8.0, ts)
    assert float(jnp.max(ref["wob"])) > 1e4  # the case really drills
    errs = {}
    # With pumps on, single halvings scatter (2 -> 1 ms: WOB 2.6, hookload 2.9; 1 -> 0.5 ms:
    # 4.2, 4.1; 4 -> 2 ms: 6.5, 6.0), so that case is measured over two halvings, 4 -> 1 ms
    # (measured 4.0-4.1 per halving on every channel)
    coarse = 4e-3 if kind == "fluid" else 2e-3
    for dt in (coarse, 1e-3):  # one step bound for both: one compilation
        r = jd.simulate(model, drive, 8.0, dt=dt, y0=y0, ts=ts, control=ctl,
                        solver=jd.SemiImplicit(order=order), max_steps=8192)
        errs[dt] = {k: float(jnp.max(jnp.abs(r.channels[k] - ref[k])) / jnp.max(jnp.abs(ref[k])))
                    for k in keys}
    halvings = round(np.log2(coarse / 1e-3))
    for k, e in errs[1e-3].items():
        assert e < (5e-3 if order == 1 else 5e-4), (k, e)
        # the error ratio per halving is 2^order (a channel whose leading error term happens to
        # be small converges faster over this range: at most twice that)
        ratio = (errs[coarse][k] / e) ** (1.0 / halvings)
        assert 0.7 * 2 ** order <= ratio <= 2.0 * 2 ** order, (k, ratio, errs)


def _stick_slip_reference(k, c, m, g_along, fn, v_block, mu_s, mu_k, v_cs, u0, t_end):
    """Event-based non-smooth solution of one mass on a spring dragged at constant speed with
    Coulomb-Stribeck friction: stick while |F| <= μ_s F_n, slip until v = 0. Returns stick
    intervals. (Set-valued friction, no regularisation.)"""
    def slip(t, y):
        u, v = y
        fs = -k * u - c * (v - v_block) + g_along
        mu = mu_k + (mu_s - mu_k) * np.exp(-abs(v) / v_cs)
        return [v - v_block, (fs - mu * fn * np.sign(v)) / m]

    def stopped(t, y):
        return y[1]

    stopped.terminal, stopped.direction = True, -1
    t, u, sticks = 0.0, u0, []
    while t < t_end:
        u_break = (c * v_block + g_along - mu_s * fn) / k  # stuck: u decreases at v_block
        tb = t + (u - u_break) / v_block
        sticks.append((t, min(tb, t_end)))
        if tb >= t_end:
            break
        s = solve_ivp(slip, (tb, t_end), [u_break, 1e-12], events=stopped, rtol=1e-11,
                      atol=1e-13, max_step=0.01)
        if s.status != 1:
            break
        t, u = s.t_events[0][0], s.y_events[0][0][0]
        assert abs(-k * u + c * v_block + g_along) <= mu_s * fn  # sticks again
    return sticks


@pytest.mark.slow
def test_stick_durations_converge_to_the_nonsmooth_reference_as_width_shrinks():
    """Axial stick-slip of one element lowered at 2 cm/s (RIH without rotation) in a 60° hole.
    As v_reg shrinks 1e-3 -> 1e-5 m/s, stick durations approach the event-based solution."""
    inc, v_block, mu_s, mu_k, v_cs = np.radians(60.0), 0.02, 0.4, 0.25, 0.05
    base = jd.build_model(uniform_string(1000.0, 1), straight_well(inc, 3000.0), mu_s_open=mu_s,
                          mu_k_open=mu_k, v_stribeck=v_cs, c_bh_total=0.0, rayleigh_beta=1e-3)
    base, y0 = place(base, hole_depth=2900.0)
    w = float(base.weight[0])
    t_end = 12.0
    sticks = _stick_slip_reference(float(base.k_axial[0]), float(base.c_axial[0]),
                                   float(base.mass[0]), w * np.cos(inc), w * np.sin(inc),
                                   v_block, mu_s, mu_k, v_cs, float(y0.u[0]), t_end)
    ref_stick = np.mean([b - a for a, b in sticks[1:-1]])
    ref_period = np.mean(np.diff([a for a, _ in sticks[1:]]))
    drive = jd.drive_from_phases([jd.Phase("rih", t_end, v_block, 0.0)])
    ts = np.arange(0.0, t_end, 1e-3)
    widths = jnp.array([1e-3, 1e-4, 1e-5])

    def velocity(eps):
        m = eqx.tree_at(lambda m: m.v_reg, base, eps)
        return jd.simulate(m, drive, t_end, dt=1e-3, y0=y0, ts=ts).element_velocity[:, 0]

    v = np.asarray(jax.vmap(velocity)(widths))
    errs = []
    for eps, vi in zip(np.asarray(widths), v):
        stuck = (np.abs(vi) < 10 * eps).astype(int)
        starts, ends = np.where(np.diff(stuck) == 1)[0], np.where(np.diff(stuck) == -1)[0]
        durs = np.array([ts[ends[ends > a][0]] - ts[a] for a in starts if np.any(ends > a)])
        errs.append(abs(np.mean(durs[: len(sticks) - 2]) - ref_stick) / ref_stick)
        period = np.mean(np.diff(ts[starts]))
    assert errs[0] > errs[1] > errs[2], errs
    assert errs[-1] < 0.015, errs
    assert period == pytest.approx(ref_period, rel=5e-3)


# -- gradients ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def grad_case():
    # Stribeck velocity 0.5 m/s: μ_s acts during sliding too, not only at break-away
    model, y0 = place(hebron_like(v_stribeck=0.5), hole_depth=2600.0)
    drive = jd.drive_from_phases([jd.Phase("drill", 10.0, si(27, "m_per_h"), si(120, "rpm"),
                                           ramp=4.0)])
    names = ("mu_k_open", "mu_s_open", "c_bh_tangential", "k_wob")
    scale0 = jnp.ones(4)

    def loss(scale, adjoint=None):
        m = eqx.tree_at(lambda m: [getattr(m, n) for n in names], model,
                        [getattr(model, n) * s for n, s in zip(names, scale)])
        r = jd.simulate(m, drive, 10.0, y0=y0, save_every=0.5, adjoint=adjoint)
        return (jnp.mean(r.surface_torque) / 1e4 + jnp.mean(r.hookload) / 1e6
                + jnp.mean(r.wob) / 1e4 + jnp.mean(r.bit_speed))

    return loss, scale0


def _central_fd(f, x, h=1e-4, jit=True):
    f = jax.jit(f) if jit else f
    return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.size)])


@pytest.mark.parametrize("mode", ["reverse", pytest.param("forward", marks=pytest.mark.slow)])
def test_gradients_match_central_finite_differences(grad_case, mode):
    """d loss / d (μ_k, μ_s, borehole torsional damping, k_WOB) against central differences
    (h = 1e-4 on scale factors, rtol 1e-4; on the earlier 25 s version of this case the
    measured relative error was <= 7e-6). The loss carries noise of
    ~1e-10 from the solver's discrete Newton iteration counts, which bounds the difference
    quotient's accuracy; forward mode, reverse mode and a 1000x tighter Newton tolerance give
    the same gradient to 1e-8."""
    loss, x0 = grad_case
    if mode == "reverse":
        # one compiled program gives the loss for the differences and the gradient
        value_and_grad = jax.jit(jax.value_and_grad(loss))
        g = value_and_grad(x0)[1]
        fd = _central_fd(lambda x: value_and_grad(x)[0], x0, jit=False)
    else:
        g = jax.jit(jax.jacfwd(lambda s: loss(s, diffrax.ForwardMode())))(x0)
        fd = _central_fd(loss, x0)
    assert np.all(np.abs(fd) > 1e-6)  # every parameter matters in this case
    g = np.asarray(g)
    np.testing.assert_allclose(g, fd, rtol=1e-4)


def test_reverse_mode_keeps_every_step_where_it_fits():
    """The default adjoint of a traced fixed-step solve keeps every step (equinox's recursive
    checkpointing gets some step counts wrong: jaxdrill.simulate._default_adjoint); an eager
    solve keeps the default; above the memory bound the default comes back with a warning."""
    from jaxdrill.simulate import ALL_STEPS_BYTES, _default_adjoint

    y0 = jd.State(*(jnp.zeros(63),) * 4, s=jnp.asarray(0.0))
    assert _default_adjoint(True, 6016, y0).checkpoints == 6016
    assert _default_adjoint(False, 6016, y0).checkpoints is None
    too_many = ALL_STEPS_BYTES // (4 * 8 * (4 * 63 + 1)) + 1
    with pytest.warns(RuntimeWarning, match="too many to keep every step"):
        assert _default_adjoint(True, too_many, y0).checkpoints is None


@pytest.mark.slow
def test_reverse_mode_with_a_loose_step_bound_matches_forward_mode():
    """The case that exposed equinox's checkpointing error: grad_case over 25 s (5000 steps)
    with max_steps = 8192, whose default 127 checkpoints gave d loss / d μ_s 19 % off forward
    mode (measured: maxrel 0.189 with RecursiveCheckpointAdjoint(); 8e-12 keeping every
    step). Reference: forward mode (diffrax.ForwardMode, jax.jacfwd) at the tight bound."""
    model, y0 = place(hebron_like(v_stribeck=0.5), hole_depth=2600.0)
    drive = jd.drive_from_phases([jd.Phase("drill", 25.0, si(27, "m_per_h"), si(120, "rpm"),
                                           ramp=4.0)])
    names = ("mu_k_open", "mu_s_open", "c_bh_tangential", "k_wob")

    def loss(scale, adjoint=None, max_steps=None):
        m = eqx.tree_at(lambda m: [getattr(m, n) for n in names], model,
                        [getattr(model, n) * s for n, s in zip(names, scale)])
        r = jd.simulate(m, drive, 25.0, y0=y0, save_every=0.5, adjoint=adjoint,
                        max_steps=max_steps)
        return (jnp.mean(r.surface_torque) / 1e4 + jnp.mean(r.hookload) / 1e6
                + jnp.mean(r.wob) / 1e4 + jnp.mean(r.bit_speed))

    x0 = jnp.ones(4)
    fwd = jax.jit(jax.jacfwd(lambda s: loss(s, diffrax.ForwardMode())))(x0)
    rev = jax.jit(jax.grad(lambda s: loss(s, max_steps=8192)))(x0)
    np.testing.assert_allclose(rev, fwd, rtol=1e-8)


# -- structure ------------------------------------------------------------------------------
def _count_eqns(jaxpr):
    """Equations in a jaxpr, including those of nested jaxprs (loops, conditionals, calls)."""
    n = 0
    for eqn in jaxpr.eqns:
        n += 1
        for p in eqn.params.values():
            for sub in p if isinstance(p, (tuple, list)) else (p,):
                inner = getattr(sub, "jaxpr", None)
                if inner is not None:
                    n += _count_eqns(inner if hasattr(inner, "eqns") else inner.jaxpr)
    return n


@pytest.mark.slow
def test_traced_program_does_not_grow_with_element_count():
    """No Python loop over elements: the jaxpr of a simulation has the same number of equations
    for N = 5 and N = 200 (so compile time does not grow with N)."""
    drive = jd.drive_from_phases([jd.Phase("drill", 1.0, 0.01, 10.0)])

    def count(n):
        model, y0 = place(jd.build_model(uniform_string(2000.0, n), straight_well(0.5, 3000.0)))
        jaxpr = jax.make_jaxpr(lambda m: jd.simulate(m, drive, 1.0, y0=y0).channels)(model)
        return _count_eqns(jaxpr.jaxpr)

    n5 = count(5)
    assert n5 > 500  # the whole program is counted, not just its outer call
    assert n5 == count(200)


@pytest.mark.slow
def test_hookload_and_wob_carry_no_step_offset_with_the_default_step():
    """Issue 18's hookload offset: the Hebron-like string in a vertical hole, rotating at
    120 rpm and drilling at 27 m/h for 40 s (the bit tags bottom at once). Reference: the
    same run at dt 0.5 ms (the dt -> 0 limit). The first-order step carries a first-order
    offset in the last 10 s's mean hookload and WOB (measured -112 / -56 / -22 N hookload and
    -89 / -44 / -18 N WOB at 5 / 2.5 / 1 ms, against dt 0.25 ms); the second-order default
    removes it (-0.02 / -0.01 / 0.00 N)."""
    from jaxdrill.examples import hebron_string

    well = straight_well(0.0, 4000.0, si(12.25, "in"), mud_density=1200.0)
    m0 = jd.build_model(hebron_string(3), well, ccs=si(20, "ksi"))
    model, y0 = place(m0, hole_depth=float(m0.nominal_bit_depth) + 0.05)
    drive = jd.drive_from_phases([jd.Phase("drill", 40.0, si(27, "m_per_h"), si(120, "rpm"),
                                           ramp=5.0)])

    def late_means(dt, order=2):
        r = jd.simulate(model, drive, 40.0, dt=dt, y0=y0, save_every=0.5,
                        solver=jd.SemiImplicit(order=order), channels=("hookload", "wob"))
        return np.array([float(np.mean(np.asarray(r.channels[k])[-20:]))
                         for k in ("hookload", "wob")])

    ref = late_means(5e-4)
    assert abs(late_means(5e-3) - ref).max() < 0.5  # [N], of ~9e5 N hookload, ~4e4 N WOB
    assert (abs(late_means(5e-3, order=1) - ref) > 20.0).all()  # the offset the test guards


def test_semi_implicit_carries_the_last_steps_velocity_slope_as_its_state():
    """SemiImplicit's solver state is Newton's start for the next step: zero at the start, the
    secant (v1 − v0) / h of each step after it, and not used across a jump; the step it
    returns is the plain step's (the start moves only where Newton begins)."""
    from jaxdrill import solver

    model, y0 = place(hebron_like(n_dp=4), hole_depth=2600.0)
    drive = jd.drive_from_phases([jd.Phase("drill", 2.0, si(27, "m_per_h"), si(60, "rpm"),
                                           ramp=0.5)])
    sol, h, args = jd.SemiImplicit(), 5e-3, (model, drive, None)
    state = sol.init(None, 0.0, h, y0, args)
    assert state.shape == (model.n, 2) and not np.any(np.asarray(state))
    y, t = y0, 0.0
    for _ in range(3):
        y1, _, _, state1, result = sol.step(None, t, t + h, y, args, state, False)
        assert result == diffrax.RESULTS.successful
        want = np.stack([y1.v - y.v, y1.w - y.w], -1) / h
        np.testing.assert_allclose(np.asarray(state1), want, rtol=1e-12, atol=1e-12)
        plain, _ = solver._step_program(model, drive, t, t + h, y, sol.max_iterations, sol.rtol,
                                        sol.atol, control=None, order=2,
                                        slope=jnp.zeros((model.n, 2)))
        for a, b in ((y1.v, plain.v), (y1.w, plain.w)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-8, atol=1e-10)
        y, t, state = y1, t + h, state1
    assert np.any(np.asarray(state))  # the string is moving: a non-zero slope to carry
    # across a jump the slope is dropped: the step is the one started from zero slope
    jump, *_ = sol.step(None, t, t + h, y, args, 1e6 * state, True)
    zero, *_ = sol.step(None, t, t + h, y, args, jnp.zeros_like(state), False)
    np.testing.assert_array_equal(np.asarray(jump.w), np.asarray(zero.w))


def test_newton_stops_with_the_root_within_its_tolerance():
    """Newton's root is within its tolerance. Checked step by step against the same step
    solved to rtol 1e-12 (a 14-element string started from rest: break-away, sticking
    elements, sliding): the velocities differ by less than the default tolerance (rtol 1e-6,
    atol 1e-8, the solver's own scale with ω in units of the contact radius), also when Newton
    starts from the extrapolated velocities as SemiImplicit starts it. Measured: at
    most 1.1e-4 of it with the stop rule in use (the last update below the tolerance; 5.6e-5
    from the extrapolated start); 0.15 of
    it with a stop on the rate-of-convergence estimate (not adopted, jaxdrill/solver.py); a
    rule that trusts that estimate 10⁶x too much leaves 170x the tolerance, so the check can
    fail."""
    from jaxdrill import solver

    model, y0 = place(hebron_like(n_dp=12), hole_depth=2600.0)
    drive = jd.drive_from_phases([jd.Phase("drill", 6.0, si(27, "m_per_h"), si(60, "rpm"),
                                           ramp=2.0)])
    dt, r = 5e-3, model.contact_radius
    rtol, atol = jd.SemiImplicit().rtol, jd.SemiImplicit().atol  # the defaults under test

    def body(c, t):
        # the default step started where SemiImplicit starts it (extrapolated by the last
        # step's slope), the tight one from the step's own velocities
        y, slope = c
        y1, _ = solver.semi_implicit_step(model, drive, t, t + dt, y, slope=slope)
        y2, e2 = solver.semi_implicit_step(model, drive, t, t + dt, y, max_iterations=60,
                                           rtol=1e-12, atol=1e-14)
        x1, x2 = jnp.stack([y1.v, y1.w], -1), jnp.stack([y2.v, y2.w], -1)
        scale = (atol + rtol * jnp.abs(x2)).at[:, 1].multiply(1.0 / r)
        return ((y1, solver.velocity_slope(y, y1, dt)),
                (jnp.max(jnp.abs(x1 - x2) / scale), e2, jnp.min(jnp.abs(y1.w))))

    ts = jnp.arange(1200) * dt
    c0 = (y0, jnp.zeros((model.n, 2)))
    _, (err, e_tight, w_min) = jax.jit(lambda c: jax.lax.scan(body, c, ts))(c0)
    assert float(jnp.max(e_tight)) <= 1.0  # the tight reference converged at every step
    assert int(jnp.sum(w_min < 1e-3)) > 100  # steps with a (nearly) stuck element
    assert float(jnp.max(err)) < 1.0, float(jnp.max(err))


def test_failed_solve_says_why_and_throw_false_returns_the_code():
    model, y0 = place(hebron_like(), hole_depth=2600.0)
    drive = jd.drive_from_phases([jd.Phase("drill", 5.0, 0.01, 12.0, ramp=1.0)])
    starved = jd.SemiImplicit(max_iterations=1)
    with pytest.raises(jd.SolveError, match="did not converge"):
        jd.simulate(model, drive, 5.0, y0=y0, solver=starved)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = jd.simulate(model, drive, 5.0, y0=y0, solver=starved, throw=False)
    assert not bool(r.ok)
    assert "reduce dt" in r.message
    # the samples after the failure are inf: no buckling warning read off them
    assert not [w for w in caught if "buckling" in str(w.message)], caught


@pytest.mark.slow
def test_channels_selects_what_is_saved_and_names_unknown_ones():
    model, y0 = place(hebron_like(), hole_depth=2600.0)
    drive = jd.drive_from_phases([jd.Phase("drill", 3.0, si(27, "m_per_h"), si(60, "rpm"),
                                           ramp=1.0)])
    full = jd.simulate(model, drive, 3.0, y0=y0, save_every=0.5)
    some = jd.simulate(model, drive, 3.0, y0=y0, save_every=0.5,
                       channels=("hookload", "element_tension"))
    assert set(some.channels) == {"hookload", "element_tension"}
    for k in some.channels:  # the same numbers as the full output
        np.testing.assert_array_equal(np.asarray(some.channels[k]), np.asarray(full.channels[k]))
    with pytest.raises(ValueError, match="hook_load.*available: .*hookload"):
        jd.simulate(model, drive, 3.0, y0=y0, channels=("hook_load",))


@pytest.mark.slow
def test_drives_that_differ_only_in_phase_labels_share_one_compilation():
    """Phase names and start times are static labels (plots, summaries): ``simulate`` drops
    them, so a second drive with other labels but the same schedule shapes compiles nothing
    new, and gives what its own schedules give."""
    compiles = []

    def listen(event, duration, **kw):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles.append(duration)

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        model = jd.build_model(uniform_string(500.0, 3), straight_well(0.0, 1000.0))
        rpm = si(60.0, "rpm")
        up = jd.drive_from_phases([jd.Phase("rotate_off_bottom", 4.0, 0.0, rpm, ramp=1.0)])
        down = jd.drive_from_phases([jd.Phase("pooh_rotate", 1.0, -0.1, rpm, ramp=0.5),
                                     jd.Phase("back_ream", 3.0, -0.1, rpm, ramp=0.5)])
        other = jd.drive_from_phases([jd.Phase("back_ream", 2.0, -0.2, rpm, ramp=0.5),
                                      jd.Phase("pooh_rotate", 2.0, -0.2, rpm, ramp=0.5,
                                               name="ream up")])
        assert other.phase_names != down.phase_names and other.phase_starts != down.phase_starts
        assert down.unlabelled().phase_names == () and up.unlabelled() is not up
        a = jd.simulate(model, down, 4.0, save_every=0.5)
        n = len(compiles)
        b = jd.simulate(model, other, 4.0, save_every=0.5)
        assert len(compiles) == n, f"{len(compiles) - n} new compilations"
    finally:  # older JAX has no public unregister: the listener then only appends
        unregister = getattr(jax.monitoring, "unregister_event_duration_listener", None)
        if unregister is not None:
            unregister(listen)
    assert n > 0  # the listener sees compilations at all
    # the second run followed its own schedule (block pulled twice as fast from 0.5 s on)
    ha, hb = np.asarray(a.hookload), np.asarray(b.hookload)
    assert np.all(np.isfinite(hb)) and not np.allclose(ha, hb)
