"""Surface control (jaxdrill.control): PI top drive against its closed-loop transfer function,
torque limit and stall, impedance matching against the analytic reflection coefficient, the WOB
autodriller with bumpless switching, and gradients with respect to controller gains."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import signal

import jaxdrill as jd
from jaxdrill import control as C
from jaxdrill.examples import straight_well, uniform_string

C_WAVE = float(np.sqrt(79.3e9 / 7840.0))  # torsional wave speed of steel [m/s]


def test_pi_speed_loop_on_a_rigid_string_follows_its_transfer_function():
    """100 m of pipe in a vertical hole off bottom (first torsional mode ~50 rad/s, far above
    the loop's 3 rad/s): a rigid body J_tot ω̇ = K_p e + K_i ∫e − c ω, so
    ω/ω_set = (K_p s + K_i)/(J_tot s² + (K_p + c) s + K_i). Step to 10 rad/s (overshoot to
    11.4). Measured: max error 0.71 % of the set-point at dt = 5 ms (0.50 % at 2.5 ms; the
    rest is the string's flexibility, which the rigid-body transfer function leaves out)."""
    m = jd.build_model(uniform_string(100.0, 2), straight_well(0.0, 3000.0), c_bh_total=2000.0)
    m, y0 = jd.place(m, hole_depth=1000.0)
    drive = jd.drive_from_phases([jd.Phase("rotate_off_bottom", 6.0, 0.0, 10.0)])
    kp, ki, j_td = 500.0, 1000.0, 100.0
    ctl = C.Control(top_drive=C.TopDrive(inertia=j_td, kp=kp, ki=ki))
    j_tot = j_td + float(jnp.sum(m.inertia))
    c = float(jnp.sum(m.c_bh_tangential * m.contact_radius**2))
    tt = np.linspace(0.0, 6.0, 60001)
    _, ref, _ = signal.lsim(signal.lti([kp, ki], [j_tot, kp + c, ki]),
                            np.asarray(drive.rotary_speed(tt)), tt)
    r = jd.simulate(m, drive, 6.0, save_every=0.05, y0=y0, control=ctl)
    err = np.max(np.abs(np.asarray(r.top_drive_speed) - np.interp(np.asarray(r.ts), tt, ref)))
    assert err / 10.0 < 1e-2
    # steady state: the motor torque balances the borehole drag c ω
    assert float(r.top_drive_torque[-1]) == pytest.approx(c * 10.0, rel=2e-3)
    assert float(np.max(ref)) > 11.0  # the check covers the overshoot


@pytest.fixture(scope="module")
def friction_case():
    """1000 m pipe in a 34° hole, rotating off bottom: steady torque ~2.3 kN m, break-out torque
    ~6 kN m (static friction)."""
    m = jd.build_model(uniform_string(1000.0, 4), straight_well(0.6, 3000.0))
    m, y0 = jd.place(m, hole_depth=1100.0)
    drive = jd.drive_from_phases([jd.Phase("rotate_off_bottom", 8.0, 0.0, 10.0, ramp=2.0)])
    return m, y0, drive


def _run(case, td, t1=8.0):
    m, y0, drive = case
    return jd.simulate(m, drive, t1, save_every=0.05, y0=y0, control=C.Control(top_drive=td))


@pytest.mark.slow
def test_torque_limit_stall_and_no_stall(friction_case):
    """Limit 1.5 kN m below the required torque: the top drive stalls (speed ~0, torque at the
    limit, bit stuck). Limit 4 kN m, above the steady torque but below the break-out torque:
    the drive sits at the limit during break-out, then recovers to the set-point. No limit:
    never near it."""
    free = _run(friction_case, C.plain_pi(500.0, 3.0, torque_limit=1e5))
    q_ss = float(np.mean(np.asarray(free.top_drive_torque)[-40:]))
    assert 1800.0 < q_ss < 3000.0
    assert float(np.max(free.top_drive_torque)) > 5000.0  # break-out peak
    last = slice(-60, None)  # last 3 s
    assert np.mean(np.asarray(free.top_drive_speed)[last]) == pytest.approx(10.0, abs=0.1)

    stall = _run(friction_case, C.plain_pi(500.0, 3.0, torque_limit=1500.0))
    assert np.max(np.abs(np.asarray(stall.top_drive_speed)[last])) < 0.5
    assert np.max(np.abs(np.asarray(stall.bit_speed)[last])) < 0.1
    np.testing.assert_allclose(np.asarray(stall.top_drive_torque)[last], 1500.0, rtol=2e-3)

    rec = _run(friction_case, C.plain_pi(500.0, 3.0, torque_limit=4000.0))
    tq = np.asarray(rec.top_drive_torque)
    assert np.max(tq) == pytest.approx(4000.0, rel=2e-3)  # hit the limit ...
    assert np.mean(np.asarray(rec.top_drive_speed)[last]) == pytest.approx(10.0, abs=0.1)
    assert np.max(tq[last]) < 3500.0  # ... and left it: no windup, no stall


@pytest.mark.slow
def test_impedance_matched_top_drive_absorbs_a_torsional_pulse():
    """An upgoing torque pulse (Gaussian, σ = 200 m, 0.3 kN m) in 4000 m of 5 in pipe (100
    elements, no borehole drag), recorded 1020 m below the top before and after it reflects at
    the top drive. Reflected/incident (L2 norm of the element torque): stiff PI (1000 kg m²,
    5 rad/s) 0.963; Z-Torque (torque feedback 1/ζ, 100 rad/s inner loop) 0.022: ratio 44. The
    analytic reflection, R(iω) = (Z − ζ)/(Z + ζ) of the lumped top-drive impedance applied to
    the recorded incident pulse, predicts 0.967 and 0.021."""
    L = 4000.0
    m = jd.build_model(uniform_string(L, 100), straight_well(0.0, 6000.0), c_bh_total=0.0,
                       rayleigh_beta=1e-4)
    m, y0 = jd.place(m, hole_depth=L + 500.0)
    zeta = C.pipe_impedance(m)
    assert zeta == pytest.approx(C.pipe_impedance(od=0.127, id=0.1086), rel=1e-3)
    x = np.asarray(m.s_centre)
    x_spring = x - 0.5 * np.asarray(m.length)

    def pulse(z):
        return np.exp(-0.5 * ((z - 2000.0) / 200.0) ** 2)

    # upgoing wave θ = f(x + c t): ω = c f', Q = −GJ θ_x = −ζ ω
    phi = np.cumsum(zeta * pulse(x_spring) / np.asarray(m.k_torsion))
    y0 = y0._replace(w=jnp.asarray(pulse(x)), phi=jnp.asarray(phi))
    drive = jd.drive_from_phases([jd.Phase("stop", 1.4)])
    ts = np.linspace(0.0, 1.4, 701)
    j = 25
    split = 2000.0 / C_WAVE  # between the incident and reflected passages at element j
    ratios, preds = {}, {}
    for name, td in (("stiff", C.plain_pi(1000.0, 5.0)),
                     ("z", C.z_torque(m, 1000.0, bandwidth=100.0))):
        r = jd.simulate(m, drive, 1.4, dt=2e-3, ts=ts, y0=y0, control=C.Control(top_drive=td))
        q = np.asarray(r.element_torque)[:, j]
        inc, ref = np.where(ts < split, q, 0.0), np.where(ts >= split, q, 0.0)
        assert np.max(np.abs(inc)) == pytest.approx(zeta, rel=0.05)
        ratios[name] = np.linalg.norm(ref) / np.linalg.norm(inc)
        # analytic: R(iω) on the incident pulse, delayed by the round trip 2 x_j / c
        n_fft = len(ts) * 200  # long enough for the slow (τ_f) tail of the Z-Torque response
        om = np.fft.rfftfreq(n_fft, ts[1] - ts[0]) * 2 * np.pi
        pred = np.fft.irfft(C.reflection_coefficient(td, np.maximum(om, 1e-9), zeta)
                            * np.fft.rfft(inc, n_fft), n_fft)
        k = int(round(2 * x[j] / C_WAVE / (ts[1] - ts[0])))
        shifted = np.where(ts >= split, np.concatenate([np.zeros(k), pred[:len(ts) - k]]), 0.0)
        preds[name] = np.linalg.norm(shifted) / np.linalg.norm(inc)
        assert np.linalg.norm(ref - shifted) / np.linalg.norm(inc) < 0.03, name
    assert ratios["stiff"] == pytest.approx(preds["stiff"], abs=0.02)
    assert ratios["stiff"] > 0.9
    assert ratios["z"] == pytest.approx(preds["z"], abs=0.01)
    assert ratios["stiff"] / ratios["z"] > 20.0


def test_soft_torque_tuning_rule_zero_reflection_at_the_first_mode():
    m = jd.build_model(uniform_string(3000.0, 30), straight_well(0.0, 4000.0))
    w0, zeta = C.first_torsional_mode(m), C.pipe_impedance(m)
    assert w0 == pytest.approx(np.pi * C_WAVE / (2 * 3000.0), rel=0.01)  # clamped-free pipe
    td = C.soft_torque(m, inertia=800.0)
    assert abs(C.reflection_coefficient(td, w0, zeta)) < 1e-9
    assert abs(C.reflection_coefficient(C.plain_pi(800.0, 5.0), w0, zeta)) > 0.9


@pytest.mark.slow
def test_wob_autodriller_holds_the_set_point_and_switches_bumplessly():
    """Drilling 1000 m of pipe into 20 ksi rock at 10 rad/s: ROP mode (5 m/h) for 10 s, then WOB
    mode at 60 kN. Steady WOB (surface estimate and at the bit) within 1 % of the set-point;
    the block velocity is continuous across the switch (sampled every step there)."""
    from jaxdrill.units import to_si as si

    m = jd.build_model(uniform_string(1000.0, 4), straight_well(0.0, 3000.0), ccs=si(20, "ksi"))
    m, y0 = jd.place(m, wob=30e3)
    v_rop = si(5.0, "m_per_h")
    drive = jd.drive_from_phases([jd.Phase("drill", 40.0, v_rop, 10.0, ramp=1.0)])
    ad = C.Autodriller([(0.0, "rop"), (10.0, "wob")], wob_set=60e3)
    dense = 9.9 + 5e-3 * np.arange(41)  # every step across the switch at t = 10 s
    ts = np.unique(np.round(np.concatenate([np.arange(0.0, 40.0001, 0.05), dense]), 9))
    r = jd.simulate(m, drive, 40.0, ts=ts, y0=y0, control=C.Control(autodriller=ad))
    late = ts > 32.0
    assert np.mean(np.asarray(r.wob_estimate)[late]) == pytest.approx(60e3, rel=1e-2)
    assert np.mean(np.asarray(r.wob)[late]) == pytest.approx(60e3, rel=1e-2)
    assert np.mean(np.asarray(r.rop)[late]) > 1.5 * v_rop  # more WOB: faster than in ROP mode
    v = np.asarray(r.block_velocity)
    before = (ts > 5.0) & (ts <= 10.0)
    assert np.mean(v[before]) == pytest.approx(v_rop, rel=1e-2)  # ROP mode follows the schedule
    # bumpless: the first step in WOB mode changes v no more than the following ones do (the
    # integral rate K_i e); a positional PI would jump by K_p e (0.1 m/s here)
    k = int(np.searchsorted(ts, 10.0))
    steps = np.abs(np.diff(v[k:k + 12]))
    assert steps[0] <= 1.3 * steps[1]  # a smooth start (measured 3.7e-4, 3.3e-4, 2.9e-4 m/s)
    e_switch = 60e3 - float(r.wob_estimate[k])
    assert steps[0] < 0.01 * float(ad.kp_wob) * abs(e_switch)


@pytest.mark.slow
def test_gradients_wrt_controller_gains_match_finite_differences(friction_case):
    """d/d(scale of K_p, K_i, g_q) of the bit-speed error over 4 s of break-out and rotation,
    reverse mode through ``simulate`` against central differences (h = 1e-4)."""
    m, y0, drive = friction_case
    base = C.plain_pi(500.0, 3.0, torque_gain=1.0 / C.pipe_impedance(m), torque_filter=2.0)

    def loss(s):
        td = C.TopDrive(inertia=base.inertia, kp=base.kp * s[0], ki=base.ki * s[1],
                        torque_gain=base.torque_gain * s[2], torque_filter=base.torque_filter)
        r = jd.simulate(m, drive, 4.0, save_every=0.1, y0=y0, control=C.Control(top_drive=td))
        return jnp.mean((r.bit_speed - r.top_drive_speed_setpoint) ** 2)

    x0 = jnp.ones(3)
    g = np.asarray(jax.jit(jax.grad(loss))(x0))
    f = jax.jit(loss)
    fd = np.array([(f(x0 + 1e-4 * e) - f(x0 - 1e-4 * e)) / 2e-4 for e in np.eye(3)])
    assert np.all(np.abs(fd) > 1e-4)
    np.testing.assert_allclose(g, fd, rtol=1e-3)


def _motor_case(surface_cells=1):
    """1500 m string with the 6.75 in PDM in a vertical 7.875 in hole, 10 ksi rock; 30 rpm at
    surface, 320 gpm (the rotor adds 89.6 rpm), ROP schedule 15 m/h."""
    from jaxdrill import motor as pdm
    from jaxdrill.examples_motor import SCOUT_675, _motor_string
    from jaxdrill.units import to_si as si

    m = jd.build_model(_motor_string(1489.0, 4, 7.875),
                       straight_well(0.0, 2500.0, si(7.875, "in")),
                       motor=pdm.MotorSpec.from_datasheet(**SCOUT_675), ccs=si(10.0, "ksi"),
                       rayleigh_beta=0.05, surface_cells=surface_cells)
    drive = jd.drive_from_phases([jd.Phase("drill", 40.0, si(15, "m_per_h"), si(30, "rpm"),
                                           ramp=5.0, flow=si(320.0, "gpm"), flow_ramp=5.0)])
    return m, drive


@pytest.mark.slow
def test_wob_autodriller_with_a_mud_motor_and_a_dynamic_top_drive():
    """ROP mode, then WOB mode at 40 kN from 15 s, with a PI top drive: both the top-drive and
    the rotor speed are bordered unknowns of the step. Measured at 32-40 s: WOB estimate
    39.99 kN, bit WOB 39.4 kN, ΔP 2.46 MPa = C4 T, bit speed = stator + rotor speed."""
    m, drive = _motor_case()
    ad = C.Autodriller([(0.0, "rop"), (15.0, "wob")], wob_set=40e3)
    r = jd.simulate(m, drive, 40.0, save_every=0.5,
                    control=C.Control(top_drive=C.plain_pi(500.0, 3.0), autodriller=ad))
    late = np.asarray(r.ts) > 32.0
    assert np.mean(np.asarray(r.wob_estimate)[late]) == pytest.approx(40e3, rel=1e-2)
    assert np.mean(np.asarray(r.wob)[late]) == pytest.approx(40e3, rel=3e-2)
    assert np.mean(np.asarray(r.top_drive_speed)[late]) == pytest.approx(np.pi, rel=1e-2)
    np.testing.assert_allclose(np.asarray(r.motor_dp)[late],
                               float(m.motor.c4) * np.asarray(r.motor_torque)[late], rtol=1e-6)
    assert float(r.motor_dp[-1]) > 1e6  # the motor works against the bit
    np.testing.assert_allclose(np.asarray(r.bit_speed)[late],
                               np.asarray(r.stator_speed + r.motor_speed)[late], rtol=2e-3)


@pytest.mark.slow
def test_dp_autodriller_holds_the_motor_differential_pressure():
    """ΔP mode at 2 MPa from 15 s (rock surface with 3 transport cells): the mean motor ΔP over
    32-40 s is within 1 % of the set-point (measured 1.999 MPa). Without a motor the mode is
    refused."""
    m, drive = _motor_case(surface_cells=3)
    ad = C.Autodriller([(0.0, "rop"), (15.0, "dp")], dp_set=2.0e6)
    r = jd.simulate(m, drive, 40.0, save_every=0.5, control=C.Control(autodriller=ad))
    late = np.asarray(r.ts) > 32.0
    assert np.mean(np.asarray(r.motor_dp)[late]) == pytest.approx(2.0e6, rel=1e-2)
    assert float(r.rop[-1]) > float(drive.block_velocity(40.0))  # faster than the schedule
    plain = jd.build_model(uniform_string(1000.0, 4), straight_well(0.0, 3000.0))
    with pytest.raises(ValueError, match="mud motor"):
        jd.simulate(plain, drive, 1.0, control=C.Control(autodriller=ad))
