"""Fluid forces in the steady torque-and-drag model, true vs effective tension, the
[hydraulics] scenario section and `jaxdrill hydraulics`; fitting friction and fluid drag."""

import json
import math
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill import hydraulics as hy
from jaxdrill import rheology as rh
from jaxdrill import tnd
from jaxdrill.cli import main
from jaxdrill.scenario import ScenarioError, load_scenario, parse_scenario
from jaxdrill.trajectory import vertical_survey
from jaxdrill.units import to_si

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "datasets" / "scenarios"
RHO = 1200.0


@pytest.fixture(scope="module")
def vertical():
    """A uniform steel drill pipe (no tool joints) hanging in a vertical cased hole."""
    L = 900.0
    comp = jd.string.Component("drill_pipe", L, to_si(5, "in"), to_si(4.276, "in"))
    ds = jd.DrillString([comp], jd.Bit(to_si(8.5, "in")))
    well = jd.Well(vertical_survey(L + 50.0), to_si(8.5, "in"), casing_shoe_md=0.0,
                   mud_density=RHO)
    mud = rh.Fluid.power_law(0.4, 0.65, RHO)  # closed-form laminar law: quick to compile
    h = hy.Hydraulics.single(mud, hy.nozzle_area([12, 12, 12]))
    ts = tnd.TnDString.from_drill_string(ds, 30.0)
    sg = hy.StringFlowGeometry.from_drill_string(ds, 30.0)
    wb = tnd.Wellbore.from_survey(well.survey, 0.0)
    hole = hy.HoleGeometry.from_well(well, L)
    p = tnd.TnDParams(mu_cased=0.25, mu_open=0.3, mud_density=RHO)
    return dict(ds=ds, well=well, h=h, ts=ts, sg=sg, wb=wb, hole=hole, p=p, L=L, comp=comp)


def test_fluid_load_enters_tnd_as_axial_load(vertical):
    """Vertical hole (no wall contact): the hookload changes by exactly the summed element
    forces less the jets' push; scale 0 is the dry model; drag raises pick-up and lowers
    slack-off."""
    v = vertical
    args = (v["p"], v["ts"], v["wb"], v["sg"], v["hole"], v["h"], v["L"])
    @jax.jit
    def f(vs, q, c):
        return (hy.tnd_loads(*args, vs, 0.0, q, c).hookload,
                jnp.sum(hy.tnd_fluid_load(v["h"], v["sg"], v["hole"], v["L"], vs, q)),
                tnd.loads(v["p"], v["ts"], v["wb"], v["L"], vs).hookload)

    for vs, q in ((0.5, 0.0), (-0.5, 0.0), (0.3, 0.03), (0.0, 0.03)):
        jets = float(hy.jet_force(q, v["h"].tfa, RHO))
        wet, load, dry = (float(x) for x in f(vs, q, 1.0))
        assert wet - dry == pytest.approx(load - jets, rel=1e-9, abs=1e-6)
        assert float(f(vs, q, 0.0)[0]) == pytest.approx(dry, rel=1e-12)
        if q == 0.0:  # drag raises pick-up and lowers slack-off
            assert (wet - dry) * np.sign(vs) > 0


def test_true_and_effective_tension(vertical):
    """Hanging steel pipe, no flow: T_true(z) = w_air (L − z) − ρ g L (A_o − A_i) (the end
    load at the bottom), T_e = B_f w_air (L − z). Pumps on: at the surface
    T_true − T_e = p_i(0) A_i, with p_i(0) the standpipe pressure less the surface loss as
    :func:`jaxdrill.hydraulics.circulating` finds it on its own depth intervals."""
    v = vertical
    args = (v["p"], v["ts"], v["wb"], v["sg"], v["hole"], v["h"], jnp.asarray(v["L"]))
    prof = eqx.filter_jit(hy.tension_profile)
    a = jnp.asarray
    tp = prof(*args, a(0.0), a(0.0), a(0.0))
    c = v["comp"]
    a_o, a_i = math.pi / 4 * c.od**2, math.pi / 4 * c.id**2
    w_air = c.linear_mass * 9.80665
    z = np.asarray(tp["md_top"])
    np.testing.assert_allclose(np.asarray(tp["true"]),
                               w_air * (v["L"] - z) - RHO * 9.80665 * v["L"] * (a_o - a_i),
                               rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(np.asarray(tp["effective"]),
                               w_air * (1 - RHO / 7840.0) * (v["L"] - z), rtol=1e-9)
    q = 0.025
    tp = prof(*args, a(0.2), a(0.0), a(q))
    fp = hy.flow_path(v["ds"], v["well"])
    circ = hy.circulating(v["h"], fp, a(q), a(0.0), a(-0.2))  # hoisting: moving down −0.2
    p_top = float(circ["spp"] - circ["surface"])
    assert float(tp["true"][-1] - tp["effective"][-1]) == pytest.approx(p_top * a_i, rel=1e-9)


# -- fitting friction and fluid drag (no inverse crime) -----------------------------------------
@pytest.mark.slow
def test_friction_and_drag_from_two_trip_speeds():
    """Synthetic pick-up / slack-off hookloads of the Hebron-like string at 30 and 240 ft/min
    (pumps off) from a 10 m element string and the full Herschel-Bulkley drag law (a viscous
    water-based mud), 1 kN noise; fitted with a 50 m element string and a drag scale c.
    Friction alone: μ depends on the trip speed; friction and c: μ within 0.02, c within 10 %.
    (tests/references/drag_study.py; experiments/hydraulics/calibration_study.py runs more
    draws.)"""
    from references import drag_study as cs  # tests/ is on sys.path

    out = cs.study(fluid="viscous", noise=1000.0, seeds=1, speeds_ft_min=(30.0, 240.0))
    d = out["draws"][0]
    slow, fast = d["friction_only_30ft_min"], d["friction_only_240ft_min"]
    for k, least in (("mu_cased", 0.01), ("mu_open", 0.015)):
        gap = fast["value"][k] - slow["value"][k]  # the drag a friction-only fit absorbs
        assert gap > least and gap > 3 * math.hypot(fast["std"][k], slow["std"][k])
    joint = d["friction_and_drag"]["value"]
    assert abs(joint["mu_cased"] - 0.22) < 0.02 and abs(joint["mu_open"] - 0.30) < 0.02
    assert abs(joint["scale"] - 1.0) < 0.1


# -- the [hydraulics] section and the command --------------------------------------------------
def test_hebron_scenario_hydraulics_section():
    sc = load_scenario(SCEN / "hebron_12in_drill_trip.toml")
    cfg = sc.hydraulics
    assert cfg.model == "herschel_bulkley" and cfg.fann[600] == 58
    assert cfg.flow == pytest.approx(to_si(800, "gpm"))
    assert cfg.tfa == pytest.approx(hy.nozzle_area([14] * 6))
    assert cfg.pore == pytest.approx(to_si(11.0, "ppg"))
    pipe, ann = cfg.fluids(sc.well.mud_density)
    ref = rh.from_fann(cfg.fann, "herschel_bulkley", sc.well.mud_density)
    assert float(pipe.n) == pytest.approx(float(ref.n)) and pipe is ann
    assert float(pipe.reference_temperature) == pytest.approx(293.15)


def _with_hyd(**kw):
    data = load_scenario(SCEN / "hebron_12in_drill_trip.toml").raw
    data = json.loads(json.dumps(data))
    data["hydraulics"] = kw
    return data


@pytest.mark.parametrize("kw,match", [
    (dict(model="bingham", fann_600=60, fann_300=40, pv_cP=20, nozzles=[12]), "not both"),
    (dict(model="bingham", pv_cP=20, yp_lbf_per_100ft2=10), "nozzles: missing"),
    (dict(model="bingham", pv_cP=20, nozzles=[12]), "yield_point: missing"),
    (dict(model="bingham", pv_cP=20, yp_lbf_per_100ft2=10, fann600=60, nozzles=[12]),
     "Did you mean 'fann_600'"),
    (dict(model="bingham", pv_cP=20, yp_lbf_per_100ft2=10, nozzles=[12], pore_emw_ppg=12,
          fracture_emw_ppg=11), "must exceed the pore"),
    (dict(model="bingham", pv_cP=20, yp_lbf_per_100ft2=10, tfa_in2=0.3, nozzles=[12]),
     "not both"),
    (dict(model="bingham", pv_cP=20, yp_lbf_per_100ft2=10, nozzles=[12], motor_torque_N_m=5),
     "needs a \\[motor\\]"),
    (dict(model="power_law", fann_600=30, fann_300=40, nozzles=[12]), "must not fall"),
    (dict(model="plastic", nozzles=[12]), "not allowed"),
])
def test_hydraulics_section_errors(kw, match):
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(_with_hyd(**kw))


TINY = """
[scenario]
name = "tiny_hydraulics"
[well]
hole_diameter_in = 8.5
casing_shoe_md_m = 300
casing_id_in = 8.835
mud_density_ppg = 10
[well.survey]
md_m = [0, 1200]
inc_deg = [0, 0]
[[string.component]]
kind = "drill_pipe"
length_m = 1100
od_in = 5
id_in = 4.276
tool_joint_od_in = 6.625
[[string.component]]
kind = "collar"
length_m = 100
od_in = 6.5
id_in = 2.8125
[bit]
diameter_in = 8.5
[[phase]]
operation = "stop"
duration_s = 1
[hydraulics]
model = "power_law"
consistency_Pa_sn = 0.5
n = 0.65
flow_gpm = 400
nozzles = [12, 12, 12]
pore_emw_ppg = 9.6
fracture_emw_ppg = 10.6
trip_speed_ft_per_min = 100
max_trip_speed_ft_per_min = 300
"""


@pytest.mark.slow
def test_cli_hydraulics(tmp_path, capsys):
    """`jaxdrill hydraulics`: files written, the breakdown sums to the SPP, zero trip speed is
    the static ECD, and a scenario without [hydraulics] is a clear error."""
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    out = tmp_path / "out"
    assert main(["hydraulics", str(path), "--out", str(out), "--speeds", "3"]) == 0
    for f in ("spp_breakdown.csv", "ecd_profile.csv", "surge_swab.csv", "tnd_fluid.csv",
              "summary.json", "hydraulics.png", "surge_swab.png"):
        assert (out / f).is_file(), f
    s = json.loads((out / "summary.json").read_text())
    assert sum(s["breakdown_psi"].values()) == pytest.approx(s["standpipe_pressure_psi"],
                                                             rel=1e-12)
    assert s["ecd_bit_ppg"] > s["esd_bit_ppg"] == pytest.approx(10.0, rel=1e-9)
    assert s["hookload_N"]["pickup_pumps_off"] > s["hookload_N"]["pickup_no_fluid"]
    import pandas as pd

    ch = pd.read_csv(out / "surge_swab.csv")
    assert ch["surge_closed_Pa"].iloc[0] == 0.0 and ch["surge_closed_Pa"].iloc[-1] > 0
    assert np.all(np.diff(ch["swab_open_Pa"]) < 0)
    bad = tmp_path / "dry.toml"
    bad.write_text(TINY.split("[hydraulics]")[0])
    assert main(["hydraulics", str(bad), "--out", str(out)]) == 2
    assert "no [hydraulics] section" in capsys.readouterr().err
