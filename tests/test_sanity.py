"""Inputs that were accepted silently (issue 19) now stop with an error that names the field and
the fix, or warn, before anything is compiled (jaxdrill.sanity). Each case is the tiny test
scenario with one value changed; the references are the physical facts each check encodes (a
bit drills its own hole, a tool joint must pass the casing, ...)."""

from __future__ import annotations

import copy
import math
import warnings

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from test_scenario import TINY_SI  # tests/ is on sys.path (pytest prepend import mode)

import jaxdrill as jd
from jaxdrill import sanity
from jaxdrill.examples import hebron_like, straight_well, uniform_string
from jaxdrill.sanity import SanityError, SanityWarning
from jaxdrill.scenario import ScenarioError, parse_scenario


def _tiny(**changes):
    """TINY_SI with ``changes`` {"section.key": value} ("phase[0].rop_m_per_s": ...)."""
    d = copy.deepcopy(TINY_SI)
    for path, v in changes.items():
        node = d
        parts = path.split(".")
        for p in parts[:-1]:
            if p.endswith("]"):
                name, i = p[:-1].split("[")
                node = node[name][int(i)]
            else:
                node = node.setdefault(p, {})
        if v is None:
            node.pop(parts[-1], None)
        else:
            node[parts[-1]] = v
    return d


def test_the_tiny_scenario_passes_every_check():
    with warnings.catch_warnings():
        warnings.simplefilter("error", SanityWarning)
        parse_scenario(_tiny())


@pytest.mark.parametrize("changes, field, words", [
    # a string longer than the survey (survey to 600 m, string 600 m: add 100 m of pipe)
    ({"string.component[0].length_m": 600.0}, "well.survey", "below the survey's last station"),
    # the bit placed deeper than the survey's TD
    ({"run.bit_depth_m": 900.0}, "well.survey", "extend the survey"),
    # a hole smaller than the bit
    ({"well.hole_diameter_m": 0.25}, "well.hole_diameter", "smaller than the bit"),
    # a hole smaller than the collar OD (bit smaller too, so the collar is what does not fit)
    ({"well.hole_diameter_m": 0.2, "bit.diameter_m": 0.19}, "string.component[1]",
     "does not fit"),
    # a casing ID smaller than the drill pipe's tool joints (0.1651 m)
    # (the bit passes the casing, the hole takes the collars)
    ({"well.casing_id_m": 0.162, "well.hole_diameter_m": 0.25, "bit.diameter_m": 0.16},
     "string.component[0]", "does not pass the casing"),
    # the bit larger than the casing ID
    ({"well.casing_id_m": 0.30}, "well.casing_id", "does not pass the casing"),
    # a casing shoe below TD
    ({"well.casing_shoe_md_m": 700.0}, "well.casing_shoe_md", "below TD"),
    # μ = 500
    ({"friction.mu_s_open": 500.0, "friction.mu_k_open": 400.0}, "friction.mu_s_open",
     "far above any drill-string value"),
    # ROP 1e6 m/h (the hookload went to -9.6e7 N)
    ({"phase[0].rop_m_per_s": None, "phase[0].rop_m_per_h": 1e6}, "phase[0].block_velocity",
     "beyond any rig"),
    # surface_cells = 2e6
    ({"bit.surface_cells": 2_000_000}, "bit.surface_cells", "exceeds the limit"),
    # a typo of scale in a length (1e9 m)
    ({"string.component[0].length_m": 1e9}, "string", "exceeds the limit"),
    # 260 000 elements: refused before anything is allocated, with a run-time estimate
    ({"string.component[0].n_elements": None, "string.component[1].n_elements": None,
      "run.element_length_m": 0.002}, "run.element_length", "s of run time per simulated"),
    # an initial WOB above the string's buoyed weight
    ({"run.wob0_kN": 5000.0}, "run.wob0", "hookload would be negative"),
])
def test_silently_accepted_inputs_are_refused_with_the_field(changes, field, words):
    with pytest.raises(ScenarioError) as e:
        parse_scenario(_tiny(**changes))
    msg = str(e.value)
    assert msg.startswith(field), msg
    assert words in msg, msg


def test_kick_off_below_td_is_refused():
    d = _tiny()
    d["well"]["survey"] = {"build_hold": {"kop_m": 800.0, "build_rate_deg_per_30m": 3.0,
                                          "hold_inc_deg": 30.0, "td_m": 700.0}}
    with pytest.raises(ScenarioError, match=r"well.survey.build_hold.kop: .*not above TD"):
        parse_scenario(d)


@pytest.mark.parametrize("changes, field", [
    ({"friction.mu_s_open": 1.4, "friction.mu_k_open": 1.2}, "friction.mu_s_open"),
    ({"phase[0].rop_m_per_s": None, "phase[0].rop_m_per_h": 500.0}, "phase[0].rop"),
    ({"phase[1].rotary_speed_rad_per_s": 50.0}, "phase[1].rotary_speed"),
])
def test_unusual_values_warn_with_the_field(changes, field):
    with pytest.warns(SanityWarning, match=field.replace("[", r"\[").replace("]", r"\]")):
        parse_scenario(_tiny(**changes))


def test_limits_can_be_raised_or_lifted():
    """The element limit refuses a big model; sanity.limits raises it, force lifts it (the
    check itself is cheap: no model is built here)."""
    string = uniform_string(2000.0, 8000)
    well = straight_well(0.0, 3000.0)
    with pytest.raises(SanityError, match="element count .8000. exceeds the limit of 5000"):
        sanity.check_build(string, well)
    with sanity.limits(max_elements=10_000):
        sanity.check_build(string, well)
    with sanity.limits(force=True):
        sanity.check_build(string, well)
    with pytest.raises(ValueError, match="unknown limit"):
        with sanity.limits(max_things=1):
            pass


def test_estimate_scales_with_elements_steps_and_outputs():
    a = sanity.estimate(63, 60.0, 5e-3, 601)
    b = sanity.estimate(126, 120.0, 5e-3, 1201)
    assert a["steps"] == 12_000 and b["steps"] == 24_000
    assert b["run_s"] == pytest.approx(4 * a["run_s"])
    assert a["output_bytes"] == 8 * 601 * (18 + 5 * 63)


def test_dt_guard_warns_with_the_step_that_satisfies_it():
    """Hebron-like model: first axial period 2.5 s, so dt <= T/50 = 0.05 s passes; dt = 0.2 s
    (measured 14 % bit-speed error, experiments/benchmarks/dt_guard.py) warns and names the
    step to use; simulate warns before compiling (the warning as an error stops it there)."""
    model = hebron_like()
    periods = sanity.modal_periods(model)
    # the lumped chain's first torsional period against the closed form of a uniform rod
    # (4 L / c for a clamped-free rod, c = sqrt(G/rho)): within the BHA's effect, ~10 %
    c_t = math.sqrt(79.3e9 / 7840.0)
    assert periods["torsional_first"] == pytest.approx(4 * 2600.0 / c_t, rel=0.35)
    assert sanity.dt_guard(model, 5e-3) == "" and sanity.dt_guard(model, 0.05) == ""
    msg = sanity.dt_guard(model, 0.2)
    assert "first axial period" in msg and "use dt <= 0.05 s" in msg
    drive = jd.drive_from_phases([jd.Phase("drill", 2.0, 0.0075, 12.0, ramp=1.0)])
    with warnings.catch_warnings():
        warnings.simplefilter("error", SanityWarning)
        with pytest.raises(SanityWarning, match="run.dt: dt = 0.2 s is coarse"):
            jd.simulate(model, drive, 2.0, dt=0.2, save_every=0.2)


def test_friction_time_scale_of_the_guard():
    """A steep Stribeck decay (v_s = 1 mm/s) in an inclined hole makes the friction time scale
    v_s / (Δμ g_b sin I) the binding one."""
    model = jd.build_model(uniform_string(1000.0, 4), straight_well(np.radians(60), 3000.0),
                           v_stribeck=1e-3, mu_s_open=0.4, mu_k_open=0.2)
    g_b = 9.80665 * (1 - 1200.0 / 7840.0)
    tau = 1e-3 / (0.2 * g_b * math.sin(np.radians(60)))
    assert sanity.stribeck_time(model) == pytest.approx(tau, rel=1e-3)
    assert "Stribeck velocity" in sanity.dt_guard(model, 5e-3)


def test_nonfinite_and_negative_parameters_are_named_before_the_solve():
    """eqx.tree_at does not rerun Model's checks: simulate does, before compiling, so a NaN
    friction factor or a negative mass is reported as such (not as a Newton failure)."""
    model = jd.build_model(uniform_string(500.0, 3), straight_well(0.0, 1000.0))
    drive = jd.drive_from_phases([jd.Phase("rotate_off_bottom", 1.0, 0.0, 6.0, ramp=0.5)])
    nan_mu = eqx.tree_at(lambda m: m.mu_k_open, model, jnp.asarray(np.nan))
    with pytest.raises(ValueError, match="mu_k_open: must be finite"):
        jd.simulate(nan_mu, drive, 1.0)
    neg = eqx.tree_at(lambda m: m.mass, model, -model.mass)
    with pytest.raises(ValueError, match="mass: element masses must be > 0"):
        jd.simulate(neg, drive, 1.0)
    neg_j = eqx.tree_at(lambda m: m.inertia, model, model.inertia.at[1].set(-1.0))
    with pytest.raises(ValueError, match="inertia: element inertias must be > 0"):
        jd.simulate(neg_j, drive, 1.0)
    placed, y0 = jd.place(model)
    bad = y0._replace(w=y0.w.at[0].set(jnp.inf))
    with pytest.raises(SanityError, match=r"y0.*not finite"):
        jd.simulate(placed, drive, 1.0, y0=bad)
    with pytest.raises(SanityError, match="hole_depth: .* is above the bit"):
        jd.simulate(model, drive, 1.0, hole_depth=100.0)


def test_twodof_inertias_and_nonfinite_values_are_named():
    from jaxdrill.twodof import TwoDOF, TwoDOFDrive, simulate_twodof

    p = TwoDOF(J_t=2122., J_b=374., k=473., c=23.2, c_t=425., c_b=50., R_b=0.155575,
               wob=97347., mu_s=0.87, mu_c=0.55)
    d = TwoDOFDrive(omega=10.0)
    for name, value, words in (("J_b", -374.0, "params.J_b: the inertia must be > 0"),
                               ("k", np.nan, "params.k: must be finite"),
                               ("wob", -1.0, "params.wob: must be >= 0")):
        bad = eqx.tree_at(lambda q, n=name: getattr(q, n), p, jnp.asarray(value))
        with pytest.raises(SanityError, match=words.replace(".", r"\.")):
            simulate_twodof(bad, d, 1.0)
    with pytest.warns(SanityWarning, match="coarse for the 2-DOF model"):
        sanity.check_twodof(p, dt=0.5)
