"""Mud motor in the string (seed 000 motor model) against its datasheet laws and the core model."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill import motor as pdm
from jaxdrill.examples_motor import SCOUT_675, _motor_string
from jaxdrill.model import place
from jaxdrill.string import Collar, DrillString
from jaxdrill.trajectory import build_hold_survey
from jaxdrill.units import from_si
from jaxdrill.units import to_si as si

Q = si(320.0, "gpm")


def _well():
    return jd.Well(build_hold_survey(600.0, np.radians(4.0) / 30.0, np.radians(45.0), 2500.0),
                   si(7.875, "in"), casing_shoe_md=800.0, mud_density=1100.0)


def _model(motor_kw=None, ccs=si(10.0, "ksi")):
    string = _motor_string(1489.0, 4, 7.875)
    spec = pdm.MotorSpec.from_datasheet(**SCOUT_675, **(motor_kw or {}))
    return string, jd.build_model(string, _well(), motor=spec, ccs=ccs, rayleigh_beta=0.05)


def _drill(duration=60.0, flow=Q, rpm=30.0, rop=15.0):
    return jd.drive_from_phases([jd.Phase("drill", duration, si(rop, "m_per_h"), si(rpm, "rpm"),
                                          ramp=10.0, flow=flow, flow_ramp=10.0)])


@pytest.fixture(scope="module")
def steady():
    _, model = _model(motor_kw=dict(c2_per_N_m=-1.5e-5, c3_per_N_m2=-1e-9))
    return model, jd.simulate(model, _drill(), 60.0, save_every=1.0)


def test_steady_rotor_speed_and_pressure_follow_the_datasheet(steady):
    """At steady drilling: rotor speed = C1 Q (1 + C2 T + C3 T²), ΔP = C4 T, bit speed = stator
    speed + rotor speed, DOC per revolution = ROP / (bit rev/s) with 3 blades."""
    model, r = steady
    t = float(r.motor_torque[-1])
    assert t > 1000.0  # the motor really works against the bit
    spec = model.motor
    expect = spec.c1 * Q * (1 + spec.c2 * t + spec.c3 * t * t)
    assert float(r.motor_speed[-1]) == pytest.approx(float(expect), rel=1e-9)
    assert float(r.motor_dp[-1]) == pytest.approx(float(spec.c4) * t, rel=1e-6)
    assert float(r.bit_speed[-1]) == pytest.approx(float(r.stator_speed[-1] + r.motor_speed[-1]),
                                                   rel=1e-3)
    doc_rev = float(r.rop[-1]) / (float(r.bit_speed[-1]) / (2 * np.pi))
    assert float(r.doc[-1]) == pytest.approx(doc_rev, rel=1e-3)
    assert float(r.rop[-1]) == pytest.approx(si(15.0, "m_per_h"), rel=1e-3)
    # the reaction torque winds the string: torque above the motor = motor torque + friction
    assert float(r.surface_torque[-1]) > t


@pytest.mark.slow
def test_seed_000_case_b_rotor_adds_89_6_rpm():
    """320 gpm through the 0.28 rev/gal motor adds 89.6 rpm at the bit (seed 000 case 2)."""
    _, model = _model()
    r = jd.simulate(model, _drill(40.0, rpm=40.0), 40.0, save_every=1.0)
    assert from_si(float(r.motor_speed[-1]), "rpm") == pytest.approx(89.6, rel=1e-6)
    assert from_si(float(r.bit_speed[-1]), "rpm") == pytest.approx(129.6, rel=2e-3)


@pytest.mark.slow
def test_pumps_off_motor_reduces_to_the_core_model():
    """Same string and inputs, pumps off: the motor string equals the core simulator with the
    motor housing as a plain collar (no motor), to round-off."""
    string, with_motor = _model()
    comps = [Collar(c.length, c.od, c.id, c.mass_per_length, n_elements=c.n_elements)
             if c.kind == "motor" else c for c in string.components]
    plain = jd.build_model(DrillString(comps, string.bit), _well(), ccs=si(10.0, "ksi"),
                           rayleigh_beta=0.05)
    drive = _drill(20.0, flow=0.0)
    a = jd.simulate(with_motor, drive, 20.0, save_every=0.5)
    b = jd.simulate(plain, drive, 20.0, save_every=0.5)
    assert float(jnp.max(jnp.abs(a.motor_speed))) == 0.0
    for k in ("surface_torque", "hookload", "bit_speed", "wob", "tob"):
        np.testing.assert_allclose(a.channels[k], b.channels[k], rtol=1e-9, atol=1e-6)
    assert float(jnp.max(a.motor_dp)) < 1e-3  # no differential pressure with pumps off


@pytest.mark.slow
def test_stall_when_the_bit_is_loaded_past_stall_torque_and_restart_off_bottom():
    """Drilling fast into hard rock loads the motor past its stall torque: the rotor stops
    relative to the stator, ΔP sits at the stall pressure; picking up restarts it."""
    _, model = _model(ccs=si(30.0, "ksi"))
    drive = jd.drive_from_phases([
        jd.Phase("slide", 40.0, si(100.0, "m_per_h"), 0.0, ramp=5.0, flow=Q, flow_ramp=5.0),
        jd.Phase("pooh", 30.0, -0.1, 0.0, ramp=2.0, flow=Q)])
    r = jd.simulate(model, drive, 70.0, save_every=0.5)
    stalled = np.asarray(r.motor_stalled) > 0.5
    assert stalled[:80].any(), "no stall while drilling"
    i = int(np.argmax(stalled))
    assert float(r.motor_dp[i + 2]) == pytest.approx(float(model.motor.dp_max), rel=0.02)
    assert abs(float(r.motor_speed[i + 2])) < 0.05 * float(model.motor.c1 * Q)
    assert not stalled[-10:].any(), "no restart after picking up"
    assert float(r.motor_speed[-1]) == pytest.approx(float(model.motor.c1 * Q), rel=1e-3)


@pytest.mark.slow
def test_gradients_through_the_motor_match_finite_differences():
    """d(mean ΔP + mean bit speed)/d(C1, C2, k_WOB scale), both adjoints."""
    _, model = _model(motor_kw=dict(c2_per_N_m=-1.5e-5))
    model, y0 = place(model)
    drive = _drill(20.0)

    def loss(p, adjoint=None):
        m = eqx.tree_at(lambda m: (m.motor.c1, m.motor.c2, m.k_wob), model,
                        (model.motor.c1 * p[0], model.motor.c2 * p[1], model.k_wob * p[2]))
        r = jd.simulate(m, drive, 20.0, y0=y0, save_every=0.5, adjoint=adjoint)
        return jnp.mean(r.motor_dp) / 1e6 + jnp.mean(r.bit_speed) + jnp.mean(r.wob) / 1e4

    p0 = jnp.ones(3)
    g_rev = jax.jit(jax.grad(loss))(p0)
    g_fwd = jax.jit(jax.jacfwd(lambda p: loss(p, diffrax.ForwardMode())))(p0)
    f = jax.jit(loss)
    h = 1e-4
    fd = np.array([(f(p0 + h * e) - f(p0 - h * e)) / (2 * h) for e in np.eye(3)])
    assert np.all(np.abs(fd) > 1e-4)
    np.testing.assert_allclose(g_rev, fd, rtol=1e-4)
    np.testing.assert_allclose(g_fwd, fd, rtol=1e-4)


def test_motor_placement_errors():
    string = _motor_string(1489.0, 4, 7.875)
    with pytest.raises(ValueError, match="got no motor="):
        jd.build_model(string, _well())
    no_rotor = DrillString(string.components[:2], string.bit)
    with pytest.raises(ValueError, match="add a component below the motor"):
        jd.build_model(no_rotor, _well(), motor=pdm.MotorSpec.from_datasheet(**SCOUT_675))
