"""Mud-motor scenario files: the [motor] section, motor / rotor components and phase flows.

References: the bundled Corral Canyon TOML must load to exactly the model of
``jaxdrill.examples_motor.corral_canyon_like()`` (built in SI from the seed 000 datasheet), the
TOML drive must equal the same phases built in Python; bad motor fields must raise errors naming
the field path; a short CLI run writes the motor numbers into summary.json.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import jax
import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.cli import main
from jaxdrill.examples_motor import corral_canyon_like, poker_lake_like
from jaxdrill.scenario import ScenarioError, load_scenario, parse_scenario
from jaxdrill.units import to_si as si

SCEN = Path(__file__).resolve().parents[1] / "datasets" / "scenarios"
CASE_B = SCEN / "corral_canyon_7875in_motor_b_pumps_on.toml"


def _close(a, b, rtol=1e-12):
    assert jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=1e-12)


def test_motor_toml_equals_the_python_builders():
    sc = load_scenario(CASE_B)
    _close(sc.model, corral_canyon_like())
    ref = jd.drive_from_phases([jd.Phase("drill", 60, si(20, "m_per_h"), si(40, "rpm"), ramp=10,
                                         flow=si(320, "gpm"), flow_ramp=10,
                                         name="rotate, pumps on")])
    _close(sc.drive, ref)
    assert sc.model.n == 12 and sc.model.motor.index == 11
    pl = load_scenario(SCEN / "poker_lake_9875in_interbedded_slide.toml")
    _close(pl.model, poker_lake_like())
    assert pl.model.n == 17


def test_every_bundled_motor_scenario_loads():
    files = sorted(SCEN.glob("corral_canyon_7875in_motor_*.toml"))
    assert len(files) == 7
    for f in files + [SCEN / "poker_lake_9875in_interbedded_slide.toml"]:
        sc = load_scenario(f)
        assert sc.model.motor is not None and sc.run.duration <= 600


def _raw():
    import tomllib

    return tomllib.loads(CASE_B.read_text())


def test_motor_field_spellings_give_the_same_spec():
    a = parse_scenario(_raw(), base=SCEN)
    raw = _raw()
    m = raw["motor"]
    del m["flow_range_gpm"], m["max_differential_pressure_psi"], m["stall_torque_ft_lbf"]
    m.update(flow_min_m3_per_s=si(300.0, "gpm"), flow_max_gpm=600.0,
             max_differential_pressure_Pa=si(1130.0, "psi"),
             stall_torque_N_m=si(10460.0, "ft_lbf"), spp_coefficient_psi_per_gpm2=0.0)
    raw["phase"][0]["flow_m3_per_s"] = si(raw["phase"][0].pop("flow_gpm"), "gpm")
    b = parse_scenario(raw, base=SCEN)
    _close(a.model, b.model)
    _close(a.drive, b.drive)
    raw["motor"]["spp_coefficient_psi_per_gpm2"] = 0.005
    c = parse_scenario(raw, base=SCEN)
    assert float(c.model.motor.k_offbottom) == pytest.approx(si(0.005 * 320**2, "psi")
                                                             / si(320.0, "gpm") ** 2)


@pytest.mark.parametrize("edit, match", [
    (lambda r: r["motor"].update(rev_per_gallon=0.28), r"motor\.rev_per_gallon: unknown field"),
    (lambda r: r["motor"].pop("rev_per_gal"), r"motor\.rev_per_gal: missing"),
    (lambda r: r["motor"].update(c2=1e-5), r"motor\.c2: must be <= 0"),
    (lambda r: r["motor"].update(flow_min_gpm=300.0), r"motor\.flow_range: give flow_range or"),
    (lambda r: r["motor"].update(stall_torque_psi=10.0), r"motor\.stall_torque_psi.*torque"),
    (lambda r: r["phase"][0].update(flow_gpm=700.0),
     r"phase\[0\]\.flow \('rotate, pumps on'\): 700\.0 gpm is outside .*range 300-600 gpm"),
    (lambda r: r["phase"][0].update(flow_gpm=100.0), r"phase\[0\]\.flow .*outside"),
    (lambda r: r["string"]["component"].pop(), r"string\.component\[1\]: add a component below"),
    (lambda r: r.pop("motor"), r"string\.component\[1\]\.kind: a 'motor' component needs a"),
    (lambda r: r["string"]["component"][1].update(kind="collar"),
     r"string\.component: \[motor\] needs exactly one component with kind = \"motor\""),
])
def test_bad_motor_fields_name_the_field(edit, match):
    raw = copy.deepcopy(_raw())
    edit(raw)
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(raw, base=SCEN)


def test_flow_without_motor_is_an_error():
    raw = _raw()
    raw.pop("motor")
    raw["string"]["component"][1]["kind"] = "collar"
    with pytest.raises(ScenarioError, match=r"phase\[0\]\.flow: a pump flow needs a mud motor"):
        parse_scenario(raw, base=SCEN)
    raw["phase"][0]["flow_gpm"] = 0.0
    assert parse_scenario(raw, base=SCEN).model.motor is None


@pytest.mark.slow
def test_cli_motor_summary(tmp_path):
    out = tmp_path / "o"
    rc = main(["simulate", str(CASE_B), "--out", str(out), "--duration", "10", "--no-progress"])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    m = s["motor"]
    for k in ("max_motor_dp_psi", "max_spp_psi", "stalled", "first_stall_s", "stall_time_s",
              "min_stator_rpm", "first_backoff_s", "backoff_time_s", "max_rotor_rpm"):
        assert k in m
    assert m["max_rotor_rpm"] == pytest.approx(89.6, rel=1e-6)  # 320 gpm x 0.28 rev/gal
    assert m["max_flow_gpm"] == pytest.approx(320.0)
    assert not m["stalled"]
    assert (out / "motor.png").is_file()
