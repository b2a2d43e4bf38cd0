"""Mud-motor datasheet laws (seed 000): exact at constant torque, power balance, bad specs."""

import numpy as np
import pytest

from jaxdrill import motor
from jaxdrill.units import from_si, to_si

SCOUT = dict(rev_per_gal=0.28, flow_range_gpm=(300.0, 600.0), max_dp_psi=1130.0,
             stall_torque_ft_lbf=10460.0)


def test_seed_000_motor_numbers():
    spec = motor.MotorSpec.from_datasheet(**SCOUT)
    q = to_si(320.0, "gpm")
    # 0.28 rev/gal x 320 gpm = 89.6 rpm (seed 000), no load and well below stall
    assert from_si(float(motor.rotor_speed(q, 0.0, spec)), "rpm") == pytest.approx(89.6, rel=1e-9)
    # C4 = 1130 psi / 10460 lbf ft = 549.15 1/m³ (../shared/EQUATIONS.md)
    assert spec.c4 == pytest.approx(549.15, rel=1e-3)
    t = to_si(5000.0, "ft_lbf")
    assert float(motor.differential_pressure(1.0, t, spec)) == pytest.approx(spec.c4 * t, rel=1e-6)


def test_droop_law_and_power_balance_at_constant_torque():
    spec = motor.MotorSpec.from_datasheet(**SCOUT, c2_per_N_m=-1.65e-5, c3_per_N_m2=-2.7e-10)
    q, t = to_si(400.0, "gpm"), 3000.0
    w = float(motor.rotor_speed(q, t, spec))
    assert w == pytest.approx(spec.c1 * q * (1 - 1.65e-5 * t - 2.7e-10 * t * t), rel=1e-6)
    p_mech = t * w
    p_hyd = float(motor.differential_pressure(1.0, t, spec)) * q
    assert p_mech / p_hyd == pytest.approx(float(motor.efficiency(t, spec)), rel=1e-6)
    # the seed motor converts 85 % of the hydraulic power at low torque (C2 = C3 = 0)
    eff0 = float(motor.efficiency(0.0, motor.MotorSpec.from_datasheet(**SCOUT)))
    assert 0.8 < eff0 < 0.9


def test_stall_stops_the_rotor_and_saturates_pressure():
    spec = motor.MotorSpec.from_datasheet(**SCOUT)
    q = to_si(320.0, "gpm")
    torques = spec.stall_torque * np.array([0.5, 0.9, 1.1, 1.5])
    w = np.asarray(motor.rotor_speed(q, torques, spec))
    assert w[0] == pytest.approx(spec.c1 * q, rel=1e-6) and w[-1] < 1e-3 * w[0]
    dp = np.asarray(motor.differential_pressure(1.0, torques, spec))
    assert dp[-1] == pytest.approx(spec.dp_max, rel=1e-6)
    assert list(np.asarray(motor.stalled(torques, spec))) == [False, False, True, True]


@pytest.mark.parametrize("kw, match", [
    (dict(stall_torque_ft_lbf=0.0), "stall_torque"),
    (dict(stall_torque_ft_lbf=-5.0), "stall_torque"),
    (dict(flow_range_gpm=(600.0, 300.0)), "flow range"),
    (dict(rev_per_gal=0.0), "rev_per_gal"),
    (dict(c2_per_N_m=1e-4), "c2, c3 must be <= 0"),
])
def test_bad_motor_specs_are_rejected(kw, match):
    with pytest.raises(ValueError, match=match):
        motor.MotorSpec.from_datasheet(**(SCOUT | kw))


def test_flow_outside_the_datasheet_range_is_rejected():
    spec = motor.MotorSpec.from_datasheet(**SCOUT)
    spec.check_flow(0.0)  # pumps off is fine
    with pytest.raises(ValueError, match="outside the datasheet range"):
        spec.check_flow(to_si(800.0, "gpm"))
