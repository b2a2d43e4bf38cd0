"""The dynamic model and the steady soft-string model agree at steady pick-up, slack-off and
rotation (issue 4): same string, same build-hold well, same Coulomb friction."""

import jax.numpy as jnp
import pytest

import jaxdrill as jd
from jaxdrill import tnd
from jaxdrill.examples import hebron_string, hebron_well
from jaxdrill.model import place
from jaxdrill.units import to_si as si

MU_CASED, MU_OPEN = 0.22, 0.30


@pytest.mark.parametrize("mode, v, rpm", [("pickup", -0.2, 0.0), ("slackoff", 0.2, 0.0),
                                         ("rotating", 0.0, 80.0)])
def test_dynamic_steady_state_equals_soft_string_torque_and_drag(mode, v, rpm):
    """Tolerance 1 %: the dynamic string is lumped at 50 m, the steady one integrated at 10 m;
    the casing shoe (1500 m) is taken at element centres in the dynamic model."""
    string, well = hebron_string(element_length=50.0), hebron_well()
    model = jd.build_model(string, well, element_length=50.0, mu_s_cased=MU_CASED,
                           mu_k_cased=MU_CASED, mu_s_open=MU_OPEN, mu_k_open=MU_OPEN,
                           c_bh_total=0.0, v_reg=1e-5, rayleigh_beta=0.5)
    model, y0 = place(model, hole_depth=2650.0)
    op = {"pickup": "pooh", "slackoff": "rih", "rotating": "rotate_off_bottom"}[mode]
    drive = jd.drive_from_phases([jd.Phase(op, 30.0, v, si(rpm, "rpm"), ramp=5.0)])
    res = jd.simulate(model, drive, 30.0, y0=y0, save_every=0.5)
    bit_depth = float(res.bit_depth[-1])

    params = tnd.TnDParams(mu_cased=MU_CASED, mu_open=MU_OPEN, mud_density=well.mud_density)
    steady = tnd.loads(params, tnd.TnDString.from_drill_string(string, 10.0),
                       tnd.Wellbore.from_survey(well.survey, well.casing_shoe_md), bit_depth,
                       hoist_speed=-v, omega=si(rpm, "rpm"))
    assert float(jnp.mean(res.hookload[-6:])) == pytest.approx(float(steady.hookload), rel=0.01)
    if mode == "rotating":
        assert float(steady.torque) > 1e4
        assert float(jnp.mean(res.surface_torque[-6:])) == pytest.approx(float(steady.torque),
                                                                         rel=0.01)
    else:  # friction matters: the two modes differ by far more than the tolerance
        free = tnd.loads(tnd.TnDParams(mu_cased=0.0, mu_open=0.0, mud_density=well.mud_density),
                         tnd.TnDString.from_drill_string(string, 10.0),
                         tnd.Wellbore.from_survey(well.survey, well.casing_shoe_md), bit_depth)
        assert abs(float(steady.hookload - free.hookload)) > 0.1 * float(free.hookload)
