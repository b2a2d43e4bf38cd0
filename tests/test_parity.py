"""The seed-parity options of build_model (issue 18), each against the seed code's definition
written out independently here: the log rock-friction correlation, borehole damping c_t / L_i
at the drill pipe's radius, the weight-only normal force, and E, G per component."""

import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill import bit as bitlaw
from jaxdrill.contact import weight_normal_force_at
from jaxdrill.examples import straight_well, uniform_string
from jaxdrill.materials import Steel
from jaxdrill.units import to_si as si


def test_seed_log_rock_friction_is_the_seed_correlation():
    """μ_rock = −0.349 ln(CCS [ksi]) + 2.0436: 1.80 at 2 ksi (the issue's number, where the
    linear law gives 1.49), and k_TQ scales with μ_rock at the same k_WOB."""
    ccs = si(np.array([2.0, 10.0, 40.0]), "ksi")
    mu = bitlaw.mu_rock_seed_log(ccs)
    np.testing.assert_allclose(mu, -0.349 * np.log([2.0, 10.0, 40.0]) + 2.0436, rtol=1e-12)
    assert float(mu[0]) == pytest.approx(1.80, abs=5e-3)
    assert float(bitlaw.mu_rock_linear(ccs[:1])[0]) == pytest.approx(1.49, abs=5e-3)
    d = si(8.5, "in")
    kt = {law: bitlaw.k_tq_from_ccs(ccs, d, law) for law in ("seed_log", "linear")}
    np.testing.assert_allclose(kt["seed_log"] / kt["linear"],
                               mu / bitlaw.mu_rock_linear(ccs), rtol=1e-12)
    with pytest.raises(ValueError, match="349 ksi"):
        bitlaw.mu_rock_seed_log(si(400.0, "ksi"))


def test_per_length_damping_is_ct_over_length_at_the_drill_pipe_radius():
    """c_bh_split="per_length": every element's torsional damping torque is
    (c_bh_total / L_i) r_dp² ω, r_dp the drill pipe's contact radius, whatever the element's
    own radius (collars here); the default shares c_bh_total by kind and length."""
    collar = jd.Collar(100.0, si(6.5, "in"), si(2.8125, "in"), si(91.0, "lb_per_ft"),
                       n_elements=2)
    string = uniform_string(900.0, 3, bha=collar)
    well = straight_well(0.0, 2000.0)
    c_total = 800.0
    m = jd.build_model(string, well, c_bh_total=c_total, c_bh_split="per_length")
    r_dp = 0.5 * string.components[0].contact_diameter
    torque_coef = np.asarray(m.c_bh_tangential) * np.asarray(m.contact_radius) ** 2
    np.testing.assert_allclose(torque_coef, c_total / np.asarray(m.length) * r_dp**2,
                               rtol=1e-12)
    default = jd.build_model(string, well, c_bh_total=c_total)
    assert float(np.sum(default.c_bh_tangential)) == pytest.approx(c_total, rel=1e-12)
    with pytest.raises(ValueError, match="c_bh_split must be one of"):
        jd.build_model(string, well, c_bh_split="seed")


def test_weight_only_normal_force_is_buoyed_weight_times_sin_inclination():
    """normal_force="weight_only": F_n = B_f m g sin I per element, whatever the tension; in a
    straight hole the soft-string force is the same (no curvature term)."""
    inc = np.radians(35.0)
    string = uniform_string(1200.0, 6)
    well = straight_well(inc, 3000.0)
    m = jd.build_model(string, well, normal_force="weight_only")
    fn = np.asarray(weight_normal_force_at(m, 0.0, np.zeros(m.n)))
    np.testing.assert_allclose(fn, np.asarray(m.weight) * np.sin(inc), rtol=1e-10)
    model, y0 = jd.place(jd.build_model(string, well))
    r = jd.simulate(model, jd.drive_from_phases([jd.Phase("rih", 0.2, 0.0, 0.0)]), 0.2,
                    y0=y0, save_every=0.1, channels=("element_normal_force",))
    np.testing.assert_allclose(np.asarray(r.channels["element_normal_force"])[-1],
                               np.asarray(model.weight) * np.sin(inc), rtol=1e-6)


def test_youngs_and_shear_modulus_per_component():
    """E and G of a component set its springs: the top spring of a one-component string is
    E A / (L/2) axially and G J / (L/2) in torsion (L the element length)."""
    E, G = 180e9, 70e9
    od, id_ = si(5.0, "in"), si(4.276, "in")
    area = np.pi / 4 * (od**2 - id_**2)
    polar = np.pi / 32 * (od**4 - id_**4)
    pipe = jd.DrillPipe(1000.0, od, id_, od, si(19.5, "lb_per_ft"), n_elements=4,
                        material=Steel(E, G, 7850.0))
    m = jd.build_model(jd.DrillString([pipe], jd.Bit(si(8.5, "in"))), straight_well(0.0, 2000.0))
    half = 0.5 * float(m.length[0])
    assert float(m.k_axial[0]) == pytest.approx(E * area / half, rel=1e-12)
    assert float(m.k_torsion[0]) == pytest.approx(G * polar / half, rel=1e-12)
    with pytest.raises(ValueError, match="youngs_modulus"):
        jd.DrillPipe(1000.0, od, id_, material=Steel(-1.0, G, 7850.0))
