"""Physics of the lumped model against closed forms (each test states its reference)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

import jaxdrill as jd
from jaxdrill.channels import surface_channels
from jaxdrill.examples import straight_well, uniform_string
from jaxdrill.forces import vector_field
from jaxdrill.model import place
from jaxdrill.string import Collar
from jaxdrill.units import to_si as si

G = 9.81


def test_hanging_hookload_equals_buoyed_weight():
    """Vertical hole, bit off bottom: hookload = Σ m g (1 − ρ_mud/ρ_steel), exactly."""
    string = uniform_string(1500.0, 7, bha=Collar(100.0, si(6.5, "in"), si(2.8125, "in"),
                                                  n_elements=2))
    well = straight_well(0.0, 3000.0, mud_density=1400.0)
    model, y0 = place(jd.build_model(string, well), hole_depth=1700.0)
    drive = jd.drive_from_phases([jd.Phase("stop", 5.0)])
    ch = eqx.filter_jit(surface_channels)(0.0, y0, (model, drive))  # (op by op: ~10 s)
    closed = string.air_weight * (1 - 1400.0 / 7840.0)
    assert float(ch["hookload"]) == pytest.approx(closed, rel=1e-12)
    # and it is an equilibrium: nothing moves in 5 s
    res = jd.simulate(model, drive, 5.0, y0=y0, save_every=1.0)
    np.testing.assert_allclose(res.hookload, closed, rtol=1e-9)
    assert float(jnp.max(jnp.abs(res.element_velocity))) < 1e-9


def _torsion_eigenfrequency(model):
    """Lowest angular frequency of the model's own linearised torsion (from its vector field)."""
    drive = jd.drive_from_phases([jd.Phase("stop", 1.0)])
    y0 = jd.State(*(jnp.zeros(model.n),) * 4, s=jnp.asarray(1e5))

    def dw(phi):
        return vector_field(0.0, y0._replace(phi=phi), (model, drive)).w

    a = np.asarray(jax.jacfwd(dw)(jnp.zeros(model.n)))  # = −J⁻¹ K
    return float(np.sqrt(np.min(np.linalg.eigvals(-a).real)))


@pytest.mark.slow
def test_torsional_frequency_converges_to_clamped_free_with_lumped_bha():
    """Uniform shaft clamped at the top drive with a lumped BHA inertia J_b at the bottom:
    (ωL/c) tan(ωL/c) = J_pipe / J_b, c = sqrt(G I_p / (ρ I_p)) (e.g. Dareing 1984; Kreuzer &
    Steidl 2012). Centre lumping converges at second order: the error falls ~4x per doubling."""
    L, od, id_ = 3000.0, si(5.0, "in"), si(4.276, "in")
    bit = jd.Bit(si(8.5, "in"), mass=8000.0)  # inertia m r²/2 of the bit, lumped at the bottom
    stiff = Collar(0.5, si(8.0, "in"), si(2.8125, "in"), n_elements=1)
    errs = []
    for n in (5, 10, 20, 40):
        string = jd.DrillString([jd.DrillPipe(L, od, id_, n_elements=n), stiff], bit)
        model = jd.build_model(string, straight_well(0.0, 4000.0), mu_s_open=0.0,
                               mu_k_open=0.0, mu_s_cased=0.0, mu_k_cased=0.0, c_bh_total=0.0,
                               rayleigh_beta=0.0)
        pipe = string.components[0]
        j_pipe = pipe.linear_inertia * L
        j_b = float(model.inertia[-1])
        c = np.sqrt(pipe.material.G * pipe.polar_moment / pipe.linear_inertia)
        x = brentq(lambda x: x * np.tan(x) - j_pipe / j_b, 1e-6, np.pi / 2 - 1e-9)
        exact = x * c / L
        errs.append(abs(_torsion_eigenfrequency(model) - exact) / exact)
    errs = np.array(errs)
    assert errs[-1] < 2e-4
    order = np.log2(errs[:-1] / errs[1:])
    assert np.all(order > 1.8), f"convergence orders {order}"


# -- steady torque and drag in a straight inclined hole ---------------------------------------
MU = 0.3
INC = np.radians(40.0)


def _straight_model(**kw):
    string = uniform_string(1000.0, 8)
    well = straight_well(INC, 3000.0, mud_density=1200.0)
    kw = dict(mu_s_open=MU, mu_k_open=MU, mu_s_cased=MU, mu_k_cased=MU, c_bh_total=0.0,
              v_reg=1e-5, rayleigh_beta=0.05) | kw
    return string, jd.build_model(string, well, **kw)


class _Runs(dict):
    """The straight-hole runs by name, each simulated when first asked for (the fast tier
    needs only "rotate")."""

    def __init__(self, model, y0):
        super().__init__()
        self.model, self.y0 = model, y0

    def __missing__(self, name):
        v, rpm = {"pick_up": (-0.2, 0.0), "slack_off": (0.2, 0.0),
                  "rotate": (0.0, si(100.0, "rpm"))}[name]
        op = {"pick_up": "pooh", "slack_off": "rih", "rotate": "rotate_off_bottom"}[name]
        drive = jd.drive_from_phases([jd.Phase(op, 40.0, v, rpm, ramp=5.0)])
        self[name] = jd.simulate(self.model, drive, 40.0, y0=self.y0, save_every=0.5)
        return self[name]


@pytest.fixture(scope="module")
def straight_runs():
    string, model = _straight_model()
    model, y0 = place(model, hole_depth=2500.0)
    w_l = string.air_weight * (1 - 1200.0 / 7840.0)
    return w_l, model, _Runs(model, y0)


@pytest.mark.slow
def test_pick_up_and_slack_off_hookload_closed_form(straight_runs):
    """Hookload = w L (cos I ± μ sin I) while pulling / lowering at steady speed."""
    w_l, _, runs = straight_runs
    for name, sign in (("pick_up", +1), ("slack_off", -1)):
        hl = float(jnp.mean(runs[name].hookload[-10:]))
        closed = w_l * (np.cos(INC) + sign * MU * np.sin(INC))
        assert hl == pytest.approx(closed, rel=2e-4), name


def test_rotating_off_bottom_torque_closed_form(straight_runs):
    """Off-bottom torque = μ w L sin I r (r = contact radius), hookload = w L cos I."""
    w_l, model, runs = straight_runs
    r = float(model.contact_radius[0])
    tq = float(jnp.mean(runs["rotate"].surface_torque[-10:]))
    assert tq == pytest.approx(MU * w_l * np.sin(INC) * r, rel=2e-4)
    hl = float(jnp.mean(runs["rotate"].hookload[-10:]))
    assert hl == pytest.approx(w_l * np.cos(INC), rel=2e-4)


@pytest.mark.slow
def test_steady_drilling_depth_of_cut_and_wob():
    """At steady drilling DOC = ROP / (rev/s) and WOB = k_WOB DOC (seed 000 law)."""
    string = uniform_string(800.0, 4, bha=Collar(100.0, si(6.5, "in"), si(2.8125, "in"),
                                                 n_elements=1))
    model = jd.build_model(string, straight_well(np.radians(20.0), 2000.0), ccs=si(10, "ksi"),
                           rayleigh_beta=0.05)
    rop, rpm = si(20.0, "m_per_h"), si(90.0, "rpm")
    drive = jd.drive_from_phases([jd.Phase("drill", 80.0, rop, rpm, ramp=10.0)])
    res = jd.simulate(model, drive, 80.0, save_every=1.0)
    doc = float(res.doc[-1])
    assert doc == pytest.approx(rop / (rpm / (2 * np.pi)), rel=1e-5)
    assert float(res.rop[-1]) == pytest.approx(rop, rel=1e-5)
    assert float(res.wob[-1]) == pytest.approx(float(model.k_wob[0]) * doc, rel=1e-6)
    # the bit drills ahead: hole depth grew by about ROP x (time on bottom)
    assert float(res.hole_depth[-1] - res.hole_depth[0]) > 0.5 * rop * 70.0


@pytest.mark.slow
def test_vmap_over_scenarios_matches_single_runs():
    string, model = _straight_model()
    model, y0 = place(model, hole_depth=2500.0)
    drive = jd.drive_from_phases([jd.Phase("rotate_off_bottom", 6.0, 0.0, 8.0, ramp=2.0)])
    mus = jnp.array([0.2, 0.28])  # below mu_s_open 0.3

    def run(mu):
        m = eqx.tree_at(lambda m: m.mu_k_open, model, mu)
        return jd.simulate(m, drive, 6.0, y0=y0, save_every=1.0).surface_torque

    batched = jax.vmap(run)(mus)
    for i, mu in enumerate(mus):
        np.testing.assert_allclose(batched[i], run(mu), rtol=1e-10, atol=1e-8)
