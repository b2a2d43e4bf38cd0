"""Steady soft-string torque and drag against closed forms and an independent ODE solution.

References and tolerances:
- straight inclined hole: T = w L (cos I ± μ sin I), M = μ w r L sin I (exact in the model: no
  tension-curvature term, the weight term is exact per element) -> rtol 1e-10;
- weightless arc (B_f = 0) with end tension T0: capstan T0 exp(±μ θ); the Heun recursion is
  second order, error ≈ (μθ)³/(12 N²) relative -> rtol 1e-5 at N = 90;
- rotating weightless arc: M = μ r T0 θ (chord vs arc: θ²/(24 N²)) -> rtol 1e-4;
- build-hold well: scipy solve_ivp (rtol 1e-10) on the continuous soft-string ODE
  dT/ds = w cos I + s μ |T dt/ds + w (g - (g·t) t)| -> rtol 2e-4 at 5 m elements.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from jaxdrill import tnd
from jaxdrill.string import Bit, DrillPipe, DrillString
from jaxdrill.trajectory import Survey, build_hold_survey

RHO_MUD = 1200.0
M_PER_L = 30.0  # [kg/m]
R = 0.07  # [m]


def _straight(inc_deg, L=1000.0):
    s = Survey.from_degrees([0.0, L], [inc_deg, inc_deg], [45.0, 45.0])
    return tnd.Wellbore.from_survey(s, shoe_md=0.0)


@jax.jit
def _loads(params, string, well, depth, v, w, wob, tob):
    return tnd.loads(params, string, well, depth, v, w, wob, tob)


def _jit_explicit(params, string, well, depth, wob):
    return jax.jit(tnd.profile, static_argnames="scheme")(params, string, well, depth, 1.0, 0.0,
                                                          wob, 0.0, scheme="explicit")


@pytest.mark.parametrize("inc_deg", [0.0, 35.0, 90.0])
def test_straight_inclined_closed_form(inc_deg):
    L = 1000.0
    well = _straight(inc_deg, L)
    string = tnd.TnDString.uniform(L, M_PER_L, R, element_length=25.0)
    mu = 0.3
    p = tnd.TnDParams(mu_cased=0.1, mu_open=mu, mud_density=RHO_MUD)
    w = M_PER_L * tnd.G * (1 - RHO_MUD / tnd.RHO_STEEL)
    inc = np.radians(inc_deg)
    for v, sign in ((1.0, 1.0), (-1.0, -1.0)):
        out = _loads(p, string, well, L, v, 0.0, 0.0, 0.0)
        ref = w * L * (np.cos(inc) + sign * mu * np.sin(inc))
        np.testing.assert_allclose(out.tension, ref, rtol=1e-10, atol=1e-6)
    rot = _loads(p, string, well, L, 0.0, 1.0, 0.0, 0.0)
    np.testing.assert_allclose(rot.tension, w * L * np.cos(inc), rtol=1e-10, atol=1e-6)
    np.testing.assert_allclose(rot.torque, mu * w * R * L * np.sin(inc), rtol=1e-10, atol=1e-9)


def test_cased_open_split_and_block():
    """Shoe at 400 m of a 60° straight hole: friction splits by md; block weight adds."""
    L, shoe = 1000.0, 400.0
    s = Survey.from_degrees([0.0, L], [60.0, 60.0], [0.0, 0.0])
    well = tnd.Wellbore.from_survey(s, shoe_md=shoe)
    string = tnd.TnDString.uniform(L, M_PER_L, R, element_length=20.0)
    p = tnd.TnDParams(mu_cased=0.15, mu_open=0.35, mud_density=RHO_MUD, block_weight=5e5)
    w = M_PER_L * tnd.G * (1 - RHO_MUD / tnd.RHO_STEEL)
    i = np.radians(60.0)
    ref = 5e5 + w * L * np.cos(i) + w * np.sin(i) * (0.15 * shoe + 0.35 * (L - shoe))
    np.testing.assert_allclose(_loads(p, string, well, L, 1.0, 0.0, 0.0, 0.0).hookload, ref,
                               rtol=1e-10)


def _arc_well(theta=np.pi / 2, radius=300.0):
    L = radius * theta
    s = Survey.from_degrees([0.0, L], [0.0, np.degrees(theta)], [0.0, 0.0])
    return tnd.Wellbore.from_survey(s, shoe_md=0.0), L


def test_capstan_weightless_arc():
    theta, mu, T0 = np.pi / 2, 0.3, 1e5
    well, L = _arc_well(theta)
    string = tnd.TnDString.uniform(L, M_PER_L, R, element_length=L / 90)
    # B_f = 0 (mud as dense as steel) removes the weight; wob = -T0 pulls on the bit
    p = tnd.TnDParams(mu_cased=mu, mu_open=mu, mud_density=tnd.RHO_STEEL)
    up = _loads(p, string, well, L, 1.0, 0.0, -T0, 0.0)
    down = _loads(p, string, well, L, -1.0, 0.0, -T0, 0.0)
    np.testing.assert_allclose(up.tension, T0 * np.exp(mu * theta), rtol=1e-5)
    np.testing.assert_allclose(down.tension, T0 * np.exp(-mu * theta), rtol=1e-5)
    rot = _loads(p, string, well, L, 0.0, 1.0, -T0, 0.0)
    np.testing.assert_allclose(rot.torque, mu * R * T0 * theta, rtol=1e-4)
    np.testing.assert_allclose(rot.tension, T0, rtol=1e-12)


def test_explicit_scheme_first_order_heun_second_order():
    theta, mu, T0 = np.pi / 2, 0.4, 1e5
    well, L = _arc_well(theta)
    p = tnd.TnDParams(mu_cased=mu, mu_open=mu, mud_density=tnd.RHO_STEEL)
    ref = T0 * np.exp(mu * theta)
    err_e, err_h = [], []
    for n in (20, 40):
        string = tnd.TnDString.uniform(L, M_PER_L, R, element_length=L / n)
        T_e = _jit_explicit(p, string, well, L, -T0)[0][-1]
        err_e.append(abs(T_e - ref))
        err_h.append(abs(_loads(p, string, well, L, 1.0, 0.0, -T0, 0.0).tension - ref))
    assert 1.8 < err_e[0] / err_e[1] < 2.2  # first order (explicit Johancsik)
    assert 3.6 < err_h[0] / err_h[1] < 4.4  # second order (Heun)


def test_vector_normal_force_build_vs_drop():
    """Tension around a build pulls to the high side and cancels the weight's low-side pull;
    around a drop they add. The vector form gets both signs without a case split."""
    L, i0, d = 30.0, 40.0, 2.0
    w = M_PER_L * tnd.G * (1 - RHO_MUD / tnd.RHO_STEEL)
    string = tnd.TnDString.uniform(L, M_PER_L, R, element_length=L)
    p = tnd.TnDParams(mu_cased=0.3, mu_open=0.3, mud_density=RHO_MUD)
    beta, ibar = np.radians(d), np.radians(i0 + d / 2)
    T = w * L * np.sin(ibar) / (2 * np.sin(beta / 2))  # makes the build normal force vanish
    build = tnd.Wellbore.from_survey(Survey.from_degrees([0, L], [i0, i0 + d], [0, 0]), 0.0)
    drop = tnd.Wellbore.from_survey(Survey.from_degrees([0, L], [i0 + d, i0], [0, 0]), 0.0)
    Fn_b = _jit_explicit(p, string, build, L, -T)[2][0]
    Fn_d = _jit_explicit(p, string, drop, L, -T)[2][0]
    assert abs(Fn_b) < 1e-6 * w * L
    np.testing.assert_allclose(Fn_d, 2 * w * L * np.sin(ibar), rtol=1e-10)


def test_against_continuous_ode_build_hold():
    survey = build_hold_survey(kop=300.0, build_rate=np.radians(3.0) / 30.0,
                               hold_inc=np.radians(60.0), td=2500.0)
    well = tnd.Wellbore.from_survey(survey, shoe_md=1200.0)
    string = tnd.TnDString.uniform(2500.0, M_PER_L, R, element_length=5.0)
    p = tnd.TnDParams(mu_cased=0.2, mu_open=0.35, mud_density=RHO_MUD)
    w = M_PER_L * tnd.G * (1 - RHO_MUD / tnd.RHO_STEEL)
    k = np.radians(3.0) / 30.0

    def inc(md):
        return np.clip((md - 300.0) * k, 0.0, np.radians(60.0))

    def rhs(s, y, sign):  # s = md, integrated from TD upward: dT/d(-s)
        i = inc(s)
        t = np.array([np.sin(i), 0.0, np.cos(i)])
        dtds = (k if 300.0 < s < 300.0 + np.radians(60.0) / k else 0.0) * np.array(
            [np.cos(i), 0.0, -np.sin(i)])
        g = np.array([0.0, 0.0, 1.0])
        fn = np.linalg.norm(y[0] * dtds + w * (g - t[2] * t))
        mu = 0.2 if s < 1200.0 else 0.35
        return [-(w * np.cos(i) + sign * mu * fn)]

    breaks = [2500.0, 1200.0, 300.0 + np.radians(60.0) / k, 300.0, 0.0]
    for v, sign in ((1.0, 1.0), (-1.0, -1.0)):
        T = 0.0
        for a, b in zip(breaks[:-1], breaks[1:]):
            T = solve_ivp(rhs, (a, b), [T], args=(sign,), rtol=1e-10, atol=1e-6).y[0, -1]
        out = _loads(p, string, well, 2500.0, v, 0.0, 0.0, 0.0)
        np.testing.assert_allclose(out.tension, T, rtol=2e-4)


def test_depth_masking_and_vmap_sweep():
    """A string longer than the bit depth: only the bottom part is in the hole; the vmapped
    sweep equals calls one by one."""
    well = _straight(30.0, 3000.0)
    string = tnd.TnDString.uniform(3000.0, M_PER_L, R, element_length=30.0)
    p = tnd.TnDParams(mu_cased=0.2, mu_open=0.2, mud_density=RHO_MUD)
    w = M_PER_L * tnd.G * (1 - RHO_MUD / tnd.RHO_STEEL)
    depths = jnp.array([0.0, 415.0, 1000.0, 2990.0])
    b = jax.jit(tnd.broomstick)(p, string, well, depths)
    i = np.radians(30.0)
    np.testing.assert_allclose(b["pickup"], w * depths * (np.cos(i) + 0.2 * np.sin(i)),
                               rtol=1e-10, atol=1e-6)
    mus = jnp.array([0.1, 0.3])
    sw = jax.jit(tnd.sweep)(p, string, well, depths, mus, mus)
    assert sw["pickup"].shape == (2, 4)
    one = tnd.broomstick(tnd.TnDParams(0.3, 0.3, RHO_MUD), string, well, depths)
    np.testing.assert_allclose(sw["slackoff"][1], one["slackoff"], rtol=1e-12)


def test_gradients_match_finite_differences():
    survey = build_hold_survey(300.0, np.radians(3.0) / 30.0, np.radians(50.0), 2000.0)
    well = tnd.Wellbore.from_survey(survey, shoe_md=1000.0)
    ds = DrillString([DrillPipe(1800.0, 0.127, 0.1086, tool_joint_od=0.168,
                                mass_per_length=29.0),
                      DrillPipe(200.0, 0.2032, 0.0714)], Bit(0.216, mass=100.0))
    string = tnd.TnDString.from_drill_string(ds, element_length=20.0)
    p0 = tnd.TnDParams(0.2, 0.3, 1300.0, 4e5, 0.02, 1.0)

    def f(x):
        p = tnd.TnDParams(*x)
        a = tnd.loads(p, string, well, 1990.0, 1.0, 0.0)
        b = tnd.loads(p, string, well, 1990.0, 0.0, 1.0)
        return a.hookload + 1e3 * b.torque

    x0 = jnp.array([p0.mu_cased, p0.mu_open, p0.mud_density, p0.block_weight, p0.sheave,
                    p0.weight_factor])
    g = jax.grad(f)(x0)
    f_np = jax.jit(f)
    for i, h in enumerate([1e-6, 1e-6, 1e-3, 1.0, 1e-6, 1e-6]):
        e = jnp.zeros(6).at[i].set(h)
        fd = (f_np(x0 + e) - f_np(x0 - e)) / (2 * h)
        np.testing.assert_allclose(g[i], fd, rtol=1e-6, atol=1e-6)


def test_buoyancy_factor_and_vertical_hookload():
    np.testing.assert_allclose(tnd.buoyancy_factor(1350.0), 0.8278, atol=1e-4)  # EQUATIONS.md
    well = tnd.Wellbore.from_survey(Survey.from_degrees([0.0, 2000.0], [0, 0], [0, 0]), 500.0)
    ds = DrillString([DrillPipe(1000.0, 0.127, 0.1086), DrillPipe(100.0, 0.2032, 0.0714)],
                     Bit(0.216, mass=100.0))
    string = tnd.TnDString.from_drill_string(ds, 10.0)
    p = tnd.TnDParams(0.3, 0.3, 1350.0, block_weight=1e5)
    out = _loads(p, string, well, 1100.0, 1.0, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(out.hookload, 1e5 + ds.air_weight * 0.82780612,  # G0 = tnd.G
                               rtol=1e-7)
    # WOB and TOB on bottom in a vertical hole: hookload drops by WOB, torque equals TOB
    on = _loads(p, string, well, 1100.0, 0.0, 1.0, 5e4, 2e3)
    np.testing.assert_allclose(out.hookload - on.hookload, 5e4, rtol=1e-9)
    np.testing.assert_allclose(on.torque, 2e3, rtol=1e-9)


def test_bad_shoe_is_an_error():
    with pytest.raises(ValueError, match="shoe_md"):
        tnd.Wellbore.from_survey(Survey.from_degrees([0, 100], [0, 0], [0, 0]), -1.0)


@pytest.mark.parametrize("inc_deg", [30.0, 90.0])
def test_component_friction_override_two_sections(inc_deg):
    """Straight inclined hole, upper 600 m drill pipe with the hole's μ = 0.3, lower 400 m a
    lubricated section with its own mu_k = 0.1: the hookload is the sum of the two sections'
    closed forms, w L_i (cos I ± μ_i sin I), and the torque μ_i w r L_i sin I summed."""
    L1, L2, mu1, mu2 = 600.0, 400.0, 0.3, 0.1
    well = _straight(inc_deg, L1 + L2)
    ds = DrillString([DrillPipe(L1, 2 * R, 0.1, mass_per_length=M_PER_L),
                      DrillPipe(L2, 2 * R, 0.1, mass_per_length=M_PER_L, mu_k=mu2)], Bit(0.2))
    string = tnd.TnDString.from_drill_string(ds, element_length=25.0)
    np.testing.assert_array_equal(np.isnan(np.asarray(string.mu_override)),
                                  np.arange(40) >= 16)  # bit upward: 16 overridden elements
    p = tnd.TnDParams(mu_cased=0.9, mu_open=mu1, mud_density=RHO_MUD)
    w = M_PER_L * tnd.G * (1 - RHO_MUD / tnd.RHO_STEEL)
    inc = np.radians(inc_deg)
    for v, sign in ((1.0, 1.0), (-1.0, -1.0)):
        out = _loads(p, string, well, L1 + L2, v, 0.0, 0.0, 0.0)
        ref = sum(w * L * (np.cos(inc) + sign * mu * np.sin(inc)) for L, mu in ((L1, mu1),
                                                                               (L2, mu2)))
        np.testing.assert_allclose(out.tension, ref, rtol=1e-10, atol=1e-6)
    rot = _loads(p, string, well, L1 + L2, 0.0, 1.0, 0.0, 0.0)
    ref = (mu1 * L1 + mu2 * L2) * w * R * np.sin(inc)
    np.testing.assert_allclose(rot.torque, ref, rtol=1e-10, atol=1e-9)
    # the same string assembled with TnDString.stack, and the gradient still flows to mu_open
    st = tnd.TnDString.stack(tnd.TnDString.uniform(L2, M_PER_L, R, 25.0, mu=mu2),
                             tnd.TnDString.uniform(L1, M_PER_L, R, 25.0))
    out = _loads(p, st, well, L1 + L2, 1.0, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(out.tension, w * (L1 * (np.cos(inc) + mu1 * np.sin(inc))
                                                 + L2 * (np.cos(inc) + mu2 * np.sin(inc))),
                               rtol=1e-10)
    g = jax.grad(lambda m: tnd.loads(tnd.TnDParams(0.9, m, RHO_MUD), string, well,
                                     L1 + L2, 1.0).tension)(mu1)
    np.testing.assert_allclose(g, w * L1 * np.sin(inc), rtol=1e-9)
