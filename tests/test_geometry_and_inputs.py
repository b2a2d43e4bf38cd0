"""Trajectory, drive schedules, units and input validation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

import jaxdrill as jd
from jaxdrill import units
from jaxdrill.trajectory import Survey, build_hold_survey, position_at, stations_xyz, tangent_at


def test_minimum_curvature_reproduces_a_circular_arc():
    """Constant build from vertical is a circle of radius R = 1/κ: TVD = R sin I,
    departure = R (1 − cos I), exactly (minimum curvature is exact on arcs)."""
    kappa = np.radians(3.0) / 30.0
    s = build_hold_survey(0.0, kappa, np.radians(90.0), 30.0 * 30, azimuth=np.radians(45.0))
    xyz = stations_xyz(s)
    R = 1.0 / kappa
    inc = np.minimum(s.md * kappa, np.pi / 2)
    arc = s.md <= np.pi / 2 / kappa
    np.testing.assert_allclose(xyz[arc, 2], R * np.sin(inc[arc]), rtol=1e-12, atol=1e-9)
    hor = np.hypot(xyz[:, 0], xyz[:, 1])
    np.testing.assert_allclose(hor[arc], R * (1 - np.cos(inc[arc])), rtol=1e-12, atol=1e-9)
    # between stations too, and the tangent is the arc's
    md = np.linspace(1.0, 600.0, 37)
    p = position_at(s, md)
    np.testing.assert_allclose(p[:, 2], R * np.sin(md * kappa), rtol=1e-10)
    t = tangent_at(s, md)
    np.testing.assert_allclose(np.arccos(t[:, 2]), md * kappa, rtol=1e-9)


def _model(**kw):
    from jaxdrill.examples import hebron_like

    return hebron_like(**kw)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Survey.from_degrees([0, 100, 90], [0, 1, 2], [0, 0, 0]), "strictly increasing"),
        (lambda: Survey.from_degrees([0, 100], [0, 190], [0, 0]), "0..180"),
        (lambda: Survey.from_degrees([0, 100], [0, -1], [0, 0]), "0..180"),
        (lambda: Survey.from_degrees([0, np.nan], [0, 1], [0, 0]), "NaN"),
        (lambda: jd.DrillPipe(-10.0, 0.127, 0.1), "length must be > 0"),
        (lambda: jd.DrillPipe(100.0, 0.1, 0.127), "must be smaller than od"),
        (lambda: jd.DrillPipe(100.0, 0.127, 0.127), "must be smaller than od"),
        (lambda: jd.DrillPipe(100.0, 0.127, 0.1, tool_joint_od=0.1), "tool_joint_od"),
        (lambda: jd.Bit(0.2, blades=0), "blades"),
        (lambda: units.to_si(1.0, "furlong"), "unknown unit 'furlong'"),
        (lambda: units.to_si(1.0, "psi", expect="length"), "is a pressure"),
        (lambda: jd.Phase("pooh", 10.0, block_velocity=+0.1), "must be negative"),
        (lambda: jd.Phase("drill", -1.0), "duration"),
        # model parameters, checked by Model.__check_init__ (build_model's argument names)
        (lambda: _model(mu_s_open=0.3, mu_k_open=0.4), "mu_k_open: kinetic friction"),
        (lambda: _model(mu_s_cased=-0.1, mu_k_cased=-0.2), "mu_s_cased: friction coefficients"),
        (lambda: _model(v_reg=0.0), "v_reg: the friction regularisation width"),
        (lambda: _model(v_stribeck=np.nan), "v_stribeck: must be finite"),
        (lambda: _model(c_bh_total=-5.0), "c_bh_tangential: borehole damping"),
        (lambda: _model(k_wob=-1e6, k_tq=1e5), "k_wob: the cutting coefficient"),
    ],
)
def test_bad_input_raises_a_message_that_names_the_field(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_units_round_trip_and_known_factors():
    for u in units.UNITS:
        x = np.array([0.3, 12.5, -4.0])
        np.testing.assert_allclose(units.from_si(units.to_si(x, u), u), x, rtol=1e-12)
    assert units.to_si(1.0, "klbf") == pytest.approx(4448.2216152605)
    assert units.to_si(1.0, "kft.lbf") == pytest.approx(1355.8179483314)
    assert units.to_si(320.0, "gpm") == pytest.approx(0.02018886, rel=1e-6)
    assert units.to_si(120.0, "rpm") == pytest.approx(4 * np.pi)


def test_schedule_integral_is_the_exact_integral():
    """Block position / top-drive angle: closed-form integral vs adaptive quadrature."""
    drive = jd.drive_from_phases([
        jd.Phase("drill", 30.0, 0.01, 12.0, ramp=7.0),
        jd.Phase("slide", 20.0, 0.005, 0.0, ramp=3.0, rocking_amplitude=2.0,
                 rocking_period=6.0),
        jd.Phase("pooh_rotate", 15.0, -0.02, 5.0, ramp=2.0),
    ])
    for sched in (drive.block_velocity, drive.rotary_speed):
        value = jax.jit(lambda t, s=sched: s(t))  # one program (quad calls it ~10^3 times)
        f = lambda t: float(value(t))  # noqa: E731
        for t in (3.0, 29.0, 41.5, 63.0, 80.0):
            ref, _ = quad(f, 0.0, t, limit=400, points=[7.0, 30.0, 33.0, 50.0, 52.0])
            assert float(sched.integral(t)) == pytest.approx(ref, abs=1e-7)
        # what a time step reads: value and integral from one knot search, several times at
        # once, the value as jnp.interp (plus the rocking sine) gives it
        ts = np.concatenate([np.linspace(-5.0, 90.0, 401), np.asarray(sched.t)])
        v, i = sched.sample(ts)
        np.testing.assert_allclose(v, [f(t) for t in ts], rtol=0, atol=1e-12)
        np.testing.assert_allclose(i, sched.integral(ts), rtol=0, atol=1e-12)
    # a single knot, a repeated knot (a jump) and a repeated last knot
    for t_k, v_k in (([3.0], [2.0]), ([0.0, 1.0, 1.0, 2.0], [0.0, 1.0, 3.0, 3.0]),
                     ([0.0, 1.0, 2.0, 2.0], [0.0, 1.0, 3.0, 5.0])):
        sched = jd.Schedule(t_k, v_k)
        ts = np.concatenate([np.linspace(-1.0, 4.0, 101), t_k])
        np.testing.assert_allclose(sched.sample(ts)[0], np.interp(ts, t_k, v_k), atol=1e-12)


def test_drive_from_log_interpolates_and_rejects_nulls():
    t = np.array([10.0, 11.0, 13.0])
    d = jd.drive_from_log(t, rotary_speed=np.array([0.0, 2.0, 2.0]),
                          block_velocity=np.array([0.1, 0.1, -0.1]))
    assert float(d.rotary_speed(0.5)) == pytest.approx(1.0)
    assert float(d.block_displacement(3.0)) == pytest.approx(0.1 + 0.0)
    with pytest.raises(ValueError, match="NaN/null"):
        jd.drive_from_log(t, rotary_speed=np.array([0.0, np.nan, 1.0]),
                          block_velocity=np.zeros(3))


def test_string_element_properties():
    """Tube inertia m (Do² + Di²)/8, D_eq = (27 D + 3 D_tj)/30, element count per target."""
    dp = jd.DrillPipe(1000.0, 0.127, 0.1086, tool_joint_od=0.1651)
    el = jd.DrillString([dp], jd.Bit(0.2159)).elements(element_length=40.0)
    assert el.n == 25
    m = 7840.0 * np.pi / 4 * (0.127**2 - 0.1086**2) * 40.0
    np.testing.assert_allclose(el.mass, m)
    np.testing.assert_allclose(el.inertia, m * (0.127**2 + 0.1086**2) / 8)
    np.testing.assert_allclose(el.contact_diameter, (27 * 0.127 + 3 * 0.1651) / 30)
    np.testing.assert_allclose(jnp.sum(el.length), 1000.0)
