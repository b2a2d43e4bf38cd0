"""Scenario files: one TOML file describes a well, a string, the rock and the surface drive.

Keys carry their unit as a suffix (``length_m = 2350`` or ``length_ft = 7710``, ``od_in``,
``rop_m_per_h``, ``ccs_ksi``); suffixes are the names of :data:`jaxdrill.units.UNITS` and are
converted to SI once, here, with :func:`jaxdrill.units.to_si` (dimension-checked). Every section's
allowed fields are in :data:`SCHEMA`; ``datasets/scenarios/README.md`` documents each one (a test
checks that every schema field is documented). Mistakes raise :class:`ScenarioError` naming the
field path (``string.component[2].id_in``) and the fix.

Sections: ``[scenario]``, ``[run]``, ``[well]`` (+ ``[well.survey]``), ``[rig]``,
``[[string.component]]`` (top to bottom), ``[bit]``, ``[friction]``, ``[damping]``, ``[rock]``
(+ ``[rock.formation]``), ``[motor]`` (a mud motor: its datasheet; the string then holds one
``kind = "motor"`` component, the stator housing, and the rotor / bit box below it), ``[[phase]]``
or ``[drive]`` (a measured drive log), ``[hydraulics]`` (mud rheology, flow, nozzles, pore and
fracture limits: :mod:`jaxdrill.hydraulics`, ``jaxdrill hydraulics``; unless
``in_simulation = false`` also the fluid of the simulation: drag, jets and standpipe pressure,
``build_model(hydraulics=...)``). Phase pump flows are checked against the motor's datasheet
flow range; without a motor they need a ``[hydraulics]`` section.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import bit as bitlaw
from . import config, sanity, units
from .bit import Formation
from .config import ConfigError, Field
from .drive import OPERATIONS, Drive, Phase, from_log, from_phases
from .hydraulics import FANN_SPEEDS, TOOL_JOINT_SHARE, HydraulicsConfig
from .materials import DEFAULT_MUD_DENSITY, Steel
from .model import (
    C_BH_SPLITS,
    NORMAL_FORCE_LAWS,
    STARTS,
    Model,
    ModelValueError,
    Well,
    build_model,
    place,
)
from .motor import MotorSpec
from .rheology import MODELS
from .string import KINDS, Bit, Component, DrillString
from .trajectory import Survey, build_hold_survey

__all__ = ["ScenarioError", "Scenario", "RunOptions", "Field", "SCHEMA", "load_scenario",
           "parse_scenario", "is_twodof_scenario"]


class ScenarioError(ConfigError):
    """A scenario file that cannot be used: the message names the field path and the fix."""


SCHEMA: dict[str, tuple[Field, ...]] = {
    "scenario": (
        Field("name", "str", "label of the scenario (plots, summary)"),
        Field("description", "str", "free text: what the case is, its source"),
    ),
    "run": (
        Field("duration", "time", "simulated time; default: the sum of the phase durations "
              "(or the drive log's length)", check=">0"),
        Field("dt", "time", "fixed step of the semi-implicit solver", 5e-3, ">0"),
        Field("save_every", "time", "output interval of the result table", 0.1, ">0"),
        Field("element_length", "length", "target element length for components without "
              "n_elements", check=">0"),
        Field("bit_depth", "length", "bit MD at t = 0; default: the string length (string top "
              "at the rotary table)", check=">0"),
        Field("hole_depth", "length", "hole MD at t = 0; default: the bit depth (bit touching "
              "bottom). Deeper than the bit: bit off bottom", check=">0"),
        Field("wob0", "force", "initial weight on bit of the static equilibrium", 0.0, ">=0"),
        Field("start", "str", "state at t = 0: equilibrium (static, hanging or on bottom with "
              "wob0) or zero_displacement (at rest, unstretched: the seed code's start)",
              "equilibrium", choices=STARTS),
        Field("axial_gravity", "bool", "weight along the string axis; false drops it (the "
              "seed code's axial equation, for parity runs only: no weight in the hookload)",
              True),
    ),
    "rig": (
        Field("block_weight", "force", "travelling-block weight added to the hookload", 0.0,
              ">=0"),
    ),
    "well": (
        Field("hole_diameter", "length", "open-hole diameter; default: the bit diameter",
              check=">0"),
        Field("casing_shoe_md", "length", "MD of the last casing shoe (cased above)", 0.0, ">=0"),
        Field("casing_id", "length", "casing inner diameter", check=">0"),
        Field("mud_density", "density", "mud density (buoyancy)", DEFAULT_MUD_DENSITY, ">=0"),
    ),
    "well.survey": (
        Field("md", "length", "station measured depths, strictly increasing", array=True,
              check=">=0"),
        Field("inc", "angle", "station inclinations, within 0..180 degrees", array=True,
              check="0..180deg"),
        Field("azi", "angle", "station azimuths (default 0 at every station)", array=True),
        Field("file", "str", "CSV of stations relative to the TOML file, with unit-suffixed "
              "columns md_<unit>, inc_<unit>, azi_<unit> (azi optional)"),
    ),
    "well.survey.build_hold": (
        Field("kop", "length", "kick-off point MD (vertical above)", check=">=0"),
        Field("build_rate", "curvature", "build rate (e.g. build_rate_deg_per_30m)", check=">0"),
        Field("hold_inc", "angle", "hold inclination", check="0..180deg"),
        Field("td", "length", "total depth MD of the survey", check=">0"),
        Field("azi", "angle", "azimuth of the well", 0.0),
        Field("step", "length", "station spacing in the build", 30.0, ">0"),
    ),
    "string.component": (
        Field("kind", "str", "component kind (\"motor\": the stator housing of the [motor]; "
              "\"other\": e.g. the rotor / bit box below it)", choices=KINDS),
        Field("name", "str", "label for tables and plots", ""),
        Field("length", "length", "total length of the component", check=">0"),
        Field("od", "length", "body outer diameter", check=">0"),
        Field("id", "length", "body inner diameter, smaller than od", check=">=0"),
        Field("tool_joint_od", "length", "tool-joint OD (drill pipe, HWDP), >= od", check=">0"),
        Field("mass_per_length", "mass_per_length", "nominal air weight per length "
              "(weight_lb_per_ft or mass_per_length_kg_per_m); default steel body", check=">0",
              aliases=("weight",)),
        Field("contact_od", "length", "contact diameter against the hole (stabiliser blade "
              "OD); default by kind", check=">0", aliases=("blade_od",)),
        Field("n_elements", "int", "lumped elements in this component", check=">0"),
        Field("mu_s", "number", "static friction override for this component", check=">=0"),
        Field("mu_k", "number", "kinetic friction override for this component", check=">=0"),
        Field("grade", "str", "API drill-pipe grade (E-75, X-95, G-105, S-135) for the limits "
              "of `jaxdrill tnd plan`", choices=("E", "X", "G", "S", "E-75", "X-95", "G-105",
                                                "S-135", "E75", "X95", "G105", "S135")),
        Field("yield_strength", "pressure", "minimum yield strength instead of a grade "
              "(e.g. yield_strength_ksi = 110)", check=">0"),
        Field("makeup_torque", "torque", "tool-joint make-up torque (torque limit of the plan); "
              "default: estimated from the tube", check=">0"),
        Field("youngs_modulus", "pressure", "Young's modulus E (axial stiffness, EI); default "
              "steel 210 GPa", check=">0", aliases=("E",)),
        Field("shear_modulus", "pressure", "shear modulus G (torsional stiffness); default "
              "steel 79.3 GPa", check=">0", aliases=("G",)),
    ),
    "bit": (
        Field("diameter", "length", "bit diameter", check=">0"),
        Field("blades", "int", "number of blades (cuts per revolution)", 1, ">0"),
        Field("mass", "mass", "bit mass, lumped into the last element", 0.0, ">=0"),
        Field("surface_cells", "int", "rock-surface transport cells between blades (1: the "
              "first-order law; more: tends to the blade-to-blade delay); with blade_angles, "
              "cells per revolution", 1, ">0"),
        Field("blade_angles", "angle", "angles of unequally spaced blades, one per blade "
              "(needs surface_cells >= 4 per blade); default: equal spacing", array=True),
    ),
    "friction": (
        Field("mu_s_cased", "number", "static friction coefficient in casing", 0.25, ">=0"),
        Field("mu_k_cased", "number", "kinetic friction coefficient in casing", 0.20, ">=0"),
        Field("mu_s_open", "number", "static friction coefficient in open hole", 0.30, ">=0"),
        Field("mu_k_open", "number", "kinetic friction coefficient in open hole", 0.25, ">=0"),
        Field("v_stribeck", "velocity", "Stribeck velocity of the static-to-kinetic decay", 0.05,
              ">0"),
        Field("v_reg", "velocity", "regularisation width of the friction law near zero speed",
              1e-3, ">0"),
        Field("normal_force", "str", "contact normal force: soft_string (tension and weight) or "
              "weight_only (the seed code's B_f m g sin I)", "soft_string",
              choices=NORMAL_FORCE_LAWS),
    ),
    "damping": (
        Field("c_bh_total", "damping", "total tangential borehole damping, shared by kind",
              7500.0, ">=0"),
        Field("c_bh_axial_total", "damping", "total axial borehole damping; default from the "
              "seed's ROP/RPM ratio", check=">=0"),
        Field("rayleigh_beta", "time", "structural damping c = beta k of every spring", 2e-3,
              ">=0"),
        Field("c_bh_split", "str", "borehole damping per element: by_kind (c_bh_total shared "
              "by component kind) or per_length (c_bh_total / L on every element at the drill "
              "pipe's radius, and the seed's axial c_a / L: the seed code's)", "by_kind",
              choices=C_BH_SPLITS),
    ),
    "rock": (
        Field("ccs", "pressure", "confined compressive strength of a homogeneous rock", 20e6,
              ">0"),
        Field("k_wob", "stiffness", "cutting WOB per depth of cut, given directly (with k_tq)",
              check=">0"),
        Field("k_tq", "force", "cutting TOB per depth of cut [N m/m = N], given directly (with "
              "k_wob)", check=">0"),
        Field("mu_rock", "str", "CCS-to-rock-friction correlation (seed_log: the seed code's "
              "-0.349 ln(CCS[ksi]) + 2.0436)", "linear", choices=tuple(bitlaw.MU_ROCK_LAWS)),
        Field("wob_ss", "force", "steady-state reference WOB of the CCS correlations",
              bitlaw.WOB_SS, ">0"),
        Field("rop_ss", "velocity", "steady-state reference ROP of the CCS correlations (and of "
              "the default axial borehole damping)", bitlaw.ROP_SS, ">0"),
        Field("rpm_ss", "number", "steady-state reference rotary speed [rev/min] of the CCS "
              "correlations (and of the default axial borehole damping)", bitlaw.RPM_SS, ">0"),
        Field("c_bit", "damping", "bit axial damping while in contact", 0.0, ">=0"),
        Field("doc_width", "length", "regularisation width of the depth of cut", 1e-6, ">0"),
        Field("omega_width", "angular_velocity", "regularisation width of the bit speed", 1e-2,
              ">0"),
    ),
    "rock.formation": (
        Field("top_md", "length", "tops of the layers, strictly increasing", array=True,
              check=">=0"),
        Field("ccs", "pressure", "CCS of each layer", array=True, check=">0"),
        Field("transition", "length", "width over which each boundary is rounded", 0.0, ">=0"),
        Field("noise", "number", "relative standard deviation of CCS noise", 0.0, ">=0"),
        Field("noise_step", "length", "depth step of the noise", 0.05, ">0"),
        Field("seed", "int", "random seed of the noise", 0, ">=0"),
    ),
    "phase": (
        Field("operation", "str", "operation (sets the allowed signs of block velocity and "
              "rotary speed)", choices=tuple(sorted(OPERATIONS))),
        Field("name", "str", "label of the phase", ""),
        Field("duration", "time", "phase duration", check=">0"),
        Field("block_velocity", "velocity", "block velocity, down positive (signed)", 0.0,
              aliases=("rop",)),
        Field("speed", "velocity", "block speed magnitude; the sign follows the operation (up "
              "for pooh*, back_ream)", check=">=0"),
        Field("rotary_speed", "angular_velocity", "top-drive speed, clockwise positive "
              "(rotary_speed_rpm, or the key rpm)", 0.0, aliases=("rpm_bare",)),
        Field("ramp", "time", "linear ramp from the previous phase's values", 0.0, ">=0"),
        Field("rocking_amplitude", "angular_velocity", "pipe-rocking sine amplitude on the "
              "rotary speed", 0.0, ">=0"),
        Field("rocking_period", "time", "pipe-rocking period", 20.0, ">0"),
        Field("flow", "flow_rate", "pump flow rate through the motor at the end of the flow "
              "ramp (0: pumps off); within the [motor] datasheet range", 0.0, ">=0"),
        Field("flow_ramp", "time", "linear ramp of the flow from the previous phase's value; "
              "default: the phase's ramp", check=">=0"),
    ),
    "motor": (
        Field("rev_per_gal", "number", "rotor revolutions per US gallon (datasheet RPG; C1)",
              check=">0"),
        Field("flow_min", "flow_rate", "lowest datasheet flow rate", check=">=0"),
        Field("flow_max", "flow_rate", "highest datasheet flow rate", check=">0"),
        Field("flow_range", "flow_rate", "datasheet flow range as [min, max] (instead of "
              "flow_min and flow_max)", array=True, check=">=0"),
        Field("max_differential_pressure", "pressure", "maximum operating (stall) differential "
              "pressure", check=">0"),
        Field("stall_torque", "torque", "torque at the maximum differential pressure",
              check=">0"),
        Field("c2", "number", "linear droop of the speed curve, C2 [1/(N m)], <= 0", 0.0),
        Field("c3", "number", "quadratic droop of the speed curve, C3 [1/(N m)²], <= 0", 0.0),
        Field("stall_width", "torque", "smoothing width of the stall transition; default 2 % "
              "of the stall torque", check=">0"),
        Field("spp_coefficient", "pressure_per_flow2", "off-bottom standpipe-pressure "
              "coefficient k of SPP = k Q² + motor ΔP (e.g. spp_coefficient_psi_per_gpm2)",
              0.0, ">=0"),
    ),
    "hydraulics": (
        Field("model", "str", "fluid model of the mud (its density is [well] mud_density)",
              choices=MODELS),
        *(Field(f"fann_{r}", "number", f"Fann dial reading at {r} rpm [degrees]", check=">=0")
          for r in FANN_SPEEDS),
        Field("method", "str", "Herschel-Bulkley fit to Fann readings: api (tau_y = 2 theta3 - "
              "theta6, n and K from 600/300) or least_squares (all readings)", "api",
              choices=("api", "least_squares")),
        Field("low_shear_annulus", "bool", "power law from Fann readings: annulus from theta100 "
              "and theta3, pipe from theta600 and theta300 (API RP 13D 1995)", False),
        Field("viscosity", "dynamic_viscosity", "Newtonian viscosity", check=">0"),
        Field("plastic_viscosity", "dynamic_viscosity", "Bingham plastic viscosity PV",
              check=">0", aliases=("pv",)),
        Field("yield_point", "pressure", "yield stress: Bingham YP or Herschel-Bulkley tau_y",
              check=">=0", aliases=("yp",)),
        Field("consistency", "consistency", "consistency index K (power law, Herschel-Bulkley)",
              check=">0", aliases=("k",)),
        Field("n", "number", "flow behaviour index (power law, Herschel-Bulkley)", check=">0"),
        Field("flow", "flow_rate", "pump flow rate of the standpipe-pressure and ECD analysis",
              0.0, ">=0"),
        Field("nozzles", "number", "bit nozzle sizes in 32nds of an inch", array=True,
              check=">0"),
        Field("tfa", "area", "total flow area of the bit nozzles (instead of nozzles)",
              check=">0"),
        Field("discharge_coefficient", "number", "nozzle discharge coefficient", 0.95, ">0"),
        Field("surface_loss", "pressure", "surface-equipment pressure loss at the flow "
              "(scaled with flow squared)", 0.0, ">=0"),
        Field("pore_emw", "density", "pore pressure as an equivalent mud density"),
        Field("pore_gradient", "pressure_gradient", "pore pressure gradient (instead of "
              "pore_emw)", check=">0"),
        Field("fracture_emw", "density", "fracture pressure as an equivalent mud density"),
        Field("fracture_gradient", "pressure_gradient", "fracture gradient (instead of "
              "fracture_emw)", check=">0"),
        Field("compressibility", "compressibility", "mud compressibility (1/rho) d rho / dp", 0.0,
              ">=0"),
        Field("thermal_expansion", "thermal_expansion", "mud thermal expansion -(1/rho) d rho "
              "/ dT", 0.0, ">=0"),
        Field("surface_temperature", "temperature", "mud temperature at the surface (and the "
              "reference of mud_density)", 288.15),
        Field("temperature_gradient", "temperature_gradient", "static temperature gradient "
              "along TVD", 0.0, ">=0"),
        Field("trip_speed", "velocity", "trip speed of the surge / swab profile and the "
              "pick-up / slack-off loads with fluid drag", 0.5, ">0"),
        Field("max_trip_speed", "velocity", "upper end of the surge / swab chart and of the "
              "trip-speed search", 2.0, ">0"),
        Field("tool_joint_share", "number", "share of a pipe joint's length at the tool-joint "
              "OD (annulus losses, fluid drag)", TOOL_JOINT_SHARE, ">=0"),
        Field("element_length", "length", "element length of the torque-and-drag loads with "
              "fluid drag", 30.0, ">0"),
        Field("motor_torque", "torque", "mud-motor torque for its differential pressure in the "
              "standpipe pressure (needs a [motor])", 0.0, ">=0"),
        Field("in_simulation", "bool", "use the fluid in `jaxdrill simulate`: drag on every "
              "element and the jets at the bit at the phases' pump flow, standpipe pressure "
              "from the losses; false: only `jaxdrill hydraulics` reads the section", True),
    ),
    "drive": (
        Field("log", "str", "CSV relative to the TOML file: time_<unit>, rotary_speed_<unit> "
              "(or rpm), and block_velocity_<unit> or block_position_<unit> (down positive)"),
    ),
}

# sub-tables allowed inside a section (they have their own schema entries)
_SUBTABLES = {"well": ("survey",), "well.survey": ("build_hold",), "rock": ("formation",)}
_TOP = ("scenario", "run", "rig", "well", "string", "bit", "friction", "damping", "rock",
        "motor", "phase", "drive", "hydraulics")


def field_keys(f: Field) -> list[str]:
    """Example spellings of a field's key (for messages and the README check)."""
    return config.field_keys(f)


def _unit_names(dim):
    return config.unit_names(dim)


def parse_table(table: dict, section: str, path: str) -> dict:
    """Check and convert one TOML table against ``SCHEMA[section]`` (:func:`jaxdrill.config.
    parse_table`): returns base name -> SI value (defaults filled in; missing optional fields
    are ``None``)."""
    return config.parse_table(table, SCHEMA[section], path, _SUBTABLES.get(section, ()),
                              error=ScenarioError)


# -- sections to library objects ---------------------------------------------------------------
# build_model parameter -> scenario field (ModelValueError.field names the parameter)
_MODEL_FIELDS = {
    **{f"mu_{a}_{b}": f"friction.mu_{a}_{b}" for a in "sk" for b in ("cased", "open")},
    "v_stribeck": "friction.v_stribeck", "v_reg": "friction.v_reg",
    "mu_s_override": "string.component", "mu_k_override": "string.component",
    "k_wob": "rock", "k_tq": "rock", "c_bit": "rock.c_bit", "doc_width": "rock.doc_width",
    "omega_width": "rock.omega_width", "c_bh_tangential": "damping.c_bh_total",
    "c_bh_axial": "damping.c_bh_axial_total", "c_axial": "damping.rayleigh_beta",
    "c_torsion": "damping.rayleigh_beta", "block_weight": "rig.block_weight",
    "weight": "well.mud_density", "hole_diameter": "well.hole_diameter",
    "casing_id": "well.casing_id", "bending_stiffness": "string.component",
    "buckling_weight": "well.mud_density", "buckling_od": "string.component",
}


def _build_model(*a, **kw):
    """:func:`build_model`; a parameter out of range comes back with its scenario field."""
    try:
        return build_model(*a, **kw)
    except sanity.SanityError as e:  # its message starts with the scenario field
        raise ScenarioError(str(e)) from None
    except ModelValueError as e:
        raise ScenarioError(f"{_MODEL_FIELDS.get(e.field, 'string')}: {e}") from None
    except ValueError as e:
        raise ScenarioError(f"model: {e}") from None


def _sane(check, *a, **kw):
    """A :mod:`jaxdrill.sanity` check; its error comes back as a :class:`ScenarioError`."""
    try:
        return check(*a, **kw)
    except sanity.SanityError as e:
        raise ScenarioError(str(e)) from None


def _reraise(path, fn, *a, **kw):
    """Call a library constructor; its ValueError comes back with the field path in front."""
    return config.reraise(path, fn, *a, error=ScenarioError, **kw)


def _read_csv_columns(path: Path, where: str):
    import pandas as pd

    if not path.is_file():
        raise ScenarioError(f"{where}: file {str(path)!r} not found (paths are relative to the "
                            "scenario file)")
    try:
        return pd.read_csv(path)
    except Exception as e:  # pandas raises many types for a bad file
        raise ScenarioError(f"{where}: cannot read {str(path)!r} as CSV: {e}") from None


def _column(df, base, dim, where, required=True):
    """SI values of the column ``base_<unit>`` of ``df``; ``rpm`` alone counts for rotary speed."""
    hits = [c for c in df.columns if c == base or c.startswith(base + "_")]
    if base == "rotary_speed" and "rpm" in df.columns:
        hits.append("rpm")
    if not hits:
        if required:
            raise ScenarioError(f"{where}: no column {base}_<unit> (have {list(df.columns)}); "
                                f"name it e.g. {base}_{_unit_names(dim)[0]}")
        return None
    if len(hits) > 1:
        raise ScenarioError(f"{where}: several columns for {base}: {hits}; keep one")
    col = hits[0]
    unit = "rpm" if col == "rpm" else col[len(base) + 1:]
    if unit not in units.UNITS or units.UNITS[unit][0] != dim:
        raise ScenarioError(f"{where}: column {col!r}: unit {unit!r} is not a {dim} unit; use "
                            f"one of {', '.join(_unit_names(dim))}")
    vals = df[col].to_numpy(float)
    if not np.all(np.isfinite(vals)):
        raise ScenarioError(f"{where}: column {col!r} has empty or non-numeric cells")
    return units.to_si(vals, unit)


def _survey(tbl: dict, base: Path) -> Survey:
    path = "well.survey"
    p = parse_table(tbl, "well.survey", path)
    if "build_hold" in tbl:
        if p["md"] is not None or p["file"] is not None:
            raise ScenarioError(f"{path}: give stations (md/inc/azi), file, or [well.survey."
                                "build_hold], only one of them")
        bh = parse_table(tbl["build_hold"], "well.survey.build_hold", path + ".build_hold")
        for k in ("kop", "build_rate", "hold_inc", "td"):
            if bh[k] is None:
                raise ScenarioError(f"{path}.build_hold.{k}: missing; give e.g. "
                                    f"{field_keys(_field('well.survey.build_hold', k))[0]}")
        _sane(sanity.check_build_hold, bh["kop"], bh["td"])
        return _reraise(path + ".build_hold", build_hold_survey, bh["kop"], bh["build_rate"],
                        bh["hold_inc"], bh["td"], azimuth=bh["azi"], step=bh["step"])
    if p["file"] is not None:
        if p["md"] is not None:
            raise ScenarioError(f"{path}: give either stations (md/inc/azi) or file, not both")
        where = f"{path}.file"
        df = _read_csv_columns(base / p["file"], where)
        md = _column(df, "md", "length", where)
        inc = _column(df, "inc", "angle", where)
        azi = _column(df, "azi", "angle", where, required=False)
        names = {"md": f"{where} (md column)", "inc": f"{where} (inc column)"}
    else:
        if p["md"] is None or p["inc"] is None:
            raise ScenarioError(f"{path}: give stations md_m = [...] and inc_deg = [...] "
                                "(azi_deg optional), or file = \"survey.csv\", or a "
                                "[well.survey.build_hold] table")
        md, inc, azi = p["md"], p["inc"], p["azi"]
        names = {k: f"{path}.{_key_for(tbl, 'well.survey', k)}" for k in ("md", "inc")}
    if azi is None:
        azi = np.zeros_like(md)
    if not (len(md) == len(inc) == len(azi)):
        raise ScenarioError(f"{path}: md, inc and azi need the same number of stations (got "
                            f"{len(md)}, {len(inc)}, {len(azi)})")
    if np.any(np.diff(md) <= 0):
        k = int(np.argmax(np.diff(md) <= 0)) + 1
        raise ScenarioError(f"{names['md']}: md must be strictly increasing; station {k} "
                            f"({md[k]:.3f} m) is not deeper than station {k - 1} "
                            f"({md[k - 1]:.3f} m). Sort the stations by md and drop duplicates")
    off = (inc < 0) | (inc > math.pi + 1e-12)
    if np.any(off):
        k = int(np.argmax(off))
        raise ScenarioError(f"{names['inc']}: inclination must be within 0..180 degrees; "
                            f"station {k} has {math.degrees(inc[k]):.3f} degrees")
    return _reraise(path, Survey, md, inc, azi)


def _key_for(tbl, section, name):
    """The key under which field ``name`` was given in ``tbl`` (None if absent)."""
    for k in tbl:
        f, _ = config.match_key(k, SCHEMA[section])
        if f is not None and f.name == name:
            return k
    return None


def _field(section, name) -> Field:
    return next(f for f in SCHEMA[section] if f.name == name)


def _component(tbl: dict, path: str) -> Component:
    p = parse_table(tbl, "string.component", path)
    for k in ("kind", "length", "od", "id"):
        if p[k] is None:
            f = _field("string.component", k)
            ex = field_keys(f)[0] if f.dim not in config.PLAIN else f'{k} = "drill_pipe"'
            raise ScenarioError(f"{path}.{k}: missing; every component needs kind, length, od "
                                f"and id (e.g. {ex})")
    if p["id"] >= p["od"]:
        raise ScenarioError(f"{path}: id ({p['id'] / 0.0254:.4f} in) must be smaller than od "
                            f"({p['od'] / 0.0254:.4f} in); check that id and od are not swapped "
                            "and that their unit suffixes are right")
    if p["tool_joint_od"] is not None and p["tool_joint_od"] < p["od"]:
        raise ScenarioError(f"{path}.tool_joint_od: must be >= od; check the unit suffix")
    if p["kind"] == "stabiliser" and p["contact_od"] is None:
        raise ScenarioError(f"{path}.blade_od: a stabiliser needs its blade OD "
                            "(blade_od_in = ...)")
    steel = Steel()
    material = Steel(steel.E if p["youngs_modulus"] is None else p["youngs_modulus"],
                     steel.G if p["shear_modulus"] is None else p["shear_modulus"], steel.rho)
    return _reraise(path, Component, p["kind"], p["length"], p["od"], p["id"],
                    p["tool_joint_od"], p["mass_per_length"], contact_od=p["contact_od"],
                    n_elements=p["n_elements"], mu_s=p["mu_s"], mu_k=p["mu_k"], name=p["name"],
                    grade=p["grade"], yield_strength=p["yield_strength"],
                    makeup_torque=p["makeup_torque"], material=material)


def _phases(lst, path="phase") -> tuple[Phase, ...]:
    if not isinstance(lst, list) or not lst:
        raise ScenarioError(f"{path}: give the phases as [[phase]] tables")
    out = []
    for i, tbl in enumerate(lst):
        where = f"{path}[{i}]"
        p = parse_table(tbl, "phase", where)
        for k in ("operation", "duration"):
            if p[k] is None:
                raise ScenarioError(f"{where}.{k}: missing; every phase needs operation and "
                                    "duration (e.g. duration_s = 60)")
        v = p["block_velocity"]
        if p["speed"] is not None:
            if _key_for(tbl, "phase", "block_velocity") is not None:
                raise ScenarioError(f"{where}: give speed or block_velocity/rop, not both")
            sign = OPERATIONS[p["operation"]][0]
            if sign is None:
                raise ScenarioError(f"{where}.speed: operation 'custom' has no direction; give "
                                    "a signed block_velocity instead")
            v = p["speed"] * sign
        out.append(_reraise(where, Phase, p["operation"], p["duration"], v, p["rotary_speed"],
                            p["ramp"], p["rocking_amplitude"], p["rocking_period"], p["name"],
                            flow=p["flow"], flow_ramp=p["flow_ramp"]))
    _sane(sanity.check_phases, out, path)
    return tuple(out)


def _motor(data: dict, string: DrillString, phases, fluid: bool = False) -> tuple:
    """(MotorSpec or None, spp coefficient [Pa s²/m⁶]) from [motor], checked against the string
    (one ``motor`` component with something below it) and the phases' pump flows (without a
    motor allowed only with a fluid in the simulation, ``fluid``)."""
    comps = string.components
    at = [i for i, c in enumerate(comps) if c.kind == "motor"]
    flows = [(i, p) for i, p in enumerate(phases) if p.flow > 0]
    if "motor" not in data:
        if at:
            raise ScenarioError(f"string.component[{at[0]}].kind: a 'motor' component needs a "
                                "[motor] section (rev_per_gal, flow_range_gpm, "
                                "max_differential_pressure_psi, stall_torque_ft_lbf); or use "
                                "kind = \"collar\"")
        if flows and not fluid:
            i, _ = flows[0]
            raise ScenarioError(f"phase[{i}].flow: a pump flow needs a mud motor in the string "
                                "(a [motor] section and a kind = \"motor\" component) or a "
                                "[hydraulics] section (the fluid's drag, jets and standpipe "
                                "pressure)")
        return None, 0.0
    m = parse_table(data["motor"], "motor", "motor")
    for k in ("rev_per_gal", "max_differential_pressure", "stall_torque"):
        if m[k] is None:
            f = _field("motor", k)
            raise ScenarioError(f"motor.{k}: missing; the datasheet needs rev_per_gal, the flow "
                                "range, max_differential_pressure and stall_torque (e.g. "
                                f"{field_keys(f)[0] if f.dim not in config.PLAIN else k} = ...)")
    if m["flow_range"] is not None:
        if m["flow_min"] is not None or m["flow_max"] is not None:
            raise ScenarioError("motor.flow_range: give flow_range or flow_min/flow_max, not "
                                "both")
        if len(m["flow_range"]) != 2:
            raise ScenarioError("motor.flow_range: give two values, [min, max] (e.g. "
                                "flow_range_gpm = [300, 600])")
        m["flow_min"], m["flow_max"] = (float(x) for x in m["flow_range"])
    if m["flow_min"] is None or m["flow_max"] is None:
        raise ScenarioError("motor.flow_range: missing; give flow_range_gpm = [min, max] or "
                            "flow_min_gpm and flow_max_gpm")
    if not m["flow_min"] < m["flow_max"]:
        raise ScenarioError("motor.flow_max: must be larger than flow_min")
    for k in ("c2", "c3"):
        if m[k] > 0:
            raise ScenarioError(f"motor.{k}: must be <= 0 (the motor slows as torque rises), "
                                f"got {m[k]!r}")
    gal = units.to_si(1.0, "gpm") * 60.0
    spec = _reraise("motor", MotorSpec, c1=2 * math.pi * m["rev_per_gal"] / gal,
                    flow_min=m["flow_min"], flow_max=m["flow_max"],
                    dp_max=m["max_differential_pressure"], stall_torque=m["stall_torque"],
                    c2=m["c2"], c3=m["c3"], stall_width=m["stall_width"])
    if len(at) != 1:
        raise ScenarioError(f"string.component: [motor] needs exactly one component with kind = "
                            f"\"motor\" (the stator housing); found {len(at)}")
    if at[0] == len(comps) - 1:
        raise ScenarioError(f"string.component[{at[0]}]: add a component below the motor (the "
                            "rotor / bit box, kind = \"other\", e.g. length_m = 4, od_in = "
                            "3.5, id_in = 0, mu_s = 0, mu_k = 0); the rotor turns it")
    for i, p in flows:
        try:
            spec.check_flow(p.flow)
        except ValueError:
            gpm = units.to_si(1.0, "gpm")
            raise ScenarioError(
                f"phase[{i}].flow ({p.name or p.operation!r}): {p.flow / gpm:.1f} gpm is "
                f"outside the motor's datasheet range {spec.flow_min / gpm:.0f}-"
                f"{spec.flow_max / gpm:.0f} gpm (motor.flow_range); change the pump schedule "
                "or the motor (0 = pumps off is allowed)") from None
    return spec, m["spp_coefficient"]


def _drive_log(tbl, base: Path) -> Drive:
    p = parse_table(tbl, "drive", "drive")
    if p["log"] is None:
        raise ScenarioError("drive.log: missing; give log = \"drive.csv\" or use [[phase]] "
                            "tables instead of [drive]")
    where = "drive.log"
    df = _read_csv_columns(base / p["log"], where)
    t = _column(df, "time", "time", where)
    w = _column(df, "rotary_speed", "angular_velocity", where)
    v = _column(df, "block_velocity", "velocity", where, required=False)
    x = _column(df, "block_position", "length", where, required=False)
    return _reraise(where, from_log, t, w, block_velocity=v, block_position=x)


@dataclass(frozen=True)
class RunOptions:
    """[run] in SI: duration [s], dt [s], save_every [s], hole_depth [m] or None, wob0 [N],
    element_length [m] or None, start (:data:`jaxdrill.model.STARTS`)."""

    duration: float
    dt: float = 5e-3
    save_every: float = 0.1
    hole_depth: float | None = None
    wob0: float = 0.0
    element_length: float | None = None
    start: str = "equilibrium"


@dataclass
class Scenario:
    """A loaded scenario: the (unplaced) :class:`Model`, the :class:`Drive`, run options, and
    the objects they were built from."""

    name: str
    model: Model
    drive: Drive
    run: RunOptions
    string: DrillString
    well: Well
    phases: tuple = ()
    path: Path | None = None
    description: str = ""
    raw: dict = field(default_factory=dict, repr=False)
    hydraulics: HydraulicsConfig | None = None  # the [hydraulics] section (jaxdrill.hydraulics)
    motor: MotorSpec | None = None  # the [motor] datasheet, if any

    def run_simulation(self, progress: bool = False, dt: float | None = None, **kw):
        """``jaxdrill.simulate`` with this scenario's options (``dt`` overrides [run].dt)."""
        from .simulate import simulate

        model = self.model
        if self.run.start != "equilibrium" and "y0" not in kw:
            model, kw["y0"] = place(model, self.run.hole_depth, self.run.wob0, self.run.start)
        return simulate(model, self.drive, self.run.duration,
                        dt=self.run.dt if dt is None else dt, save_every=self.run.save_every,
                        hole_depth=self.run.hole_depth, wob0=self.run.wob0, progress=progress,
                        **kw)


def is_twodof_scenario(path) -> bool:
    """True when ``path`` is a 2-DOF torsional scenario (a ``[params]`` table, the format of
    ``datasets/scenarios/twodof_*.toml`` read by :func:`jaxdrill.twodof.load_twodof_scenario`);
    False for a lumped string scenario or a file that cannot be read (``load_scenario`` then
    reports the problem)."""
    try:
        data = config.read_toml(path)
    except ConfigError:
        return False
    return isinstance(data.get("params"), dict)


def load_scenario(path) -> Scenario:
    """Read a TOML scenario file (paths inside it are relative to the file)."""
    path = Path(path)
    data = config.read_toml(path, "scenario file", error=ScenarioError)
    return parse_scenario(data, base=path.parent, path=path)


def parse_scenario(data: dict, base=".", path=None) -> Scenario:
    """Build a :class:`Scenario` from an already parsed TOML dict."""
    base = Path(base)
    if "params" in data:  # the other format kept in datasets/scenarios (twodof_*.toml)
        raise ScenarioError("params: this is a 2-DOF torsional scenario (twodof_*.toml), not a "
                            "lumped string scenario; load it with "
                            "jaxdrill.twodof.load_twodof_scenario (`jaxdrill simulate` "
                            "dispatches to it by itself)")
    config.check_sections(data, _TOP, error=ScenarioError)
    meta = parse_table(data.get("scenario", {}), "scenario", "scenario")
    run = parse_table(data.get("run", {}), "run", "run")
    rig = parse_table(data.get("rig", {}), "rig", "rig")

    # string
    st = data.get("string")
    if not isinstance(st, dict) or "component" not in st:
        raise ScenarioError("string.component: missing; list the components top to bottom as "
                            "[[string.component]] tables")
    extra = [k for k in st if k != "component"]
    if extra:
        raise ScenarioError(f"string.{extra[0]}: unknown field; [string] holds only the "
                            "[[string.component]] list")
    comps = st["component"]
    if not isinstance(comps, list) or not comps:
        raise ScenarioError("string.component: write components as [[string.component]] tables")
    components = [_component(c, f"string.component[{i}]") for i, c in enumerate(comps)]
    bit = parse_table(data.get("bit", {}), "bit", "bit")
    well_t = data.get("well")
    if not isinstance(well_t, dict):
        raise ScenarioError("well: missing [well] section (hole_diameter_in, survey, ...)")
    w = parse_table(well_t, "well", "well")
    if bit["diameter"] is None:
        if w["hole_diameter"] is None:
            raise ScenarioError("bit.diameter: missing; give bit.diameter_in (or "
                                "well.hole_diameter_in)")
        bit["diameter"] = w["hole_diameter"]
    bit_obj = _reraise("bit", Bit, bit["diameter"], bit["blades"], bit["mass"])
    string = _reraise("string", DrillString, components, bit_obj)

    if "survey" not in well_t:
        raise ScenarioError("well.survey: missing; give [well.survey] stations, file, or "
                            "[well.survey.build_hold]")
    survey = _survey(well_t["survey"], base)
    hole_d = w["hole_diameter"] if w["hole_diameter"] is not None else bit["diameter"]
    well = _reraise("well", Well, survey, hole_d, w["casing_shoe_md"], w["casing_id"],
                    w["mud_density"])

    fr = parse_table(data.get("friction", {}), "friction", "friction")
    dm = parse_table(data.get("damping", {}), "damping", "damping")
    rock_t = data.get("rock", {})
    rk = parse_table(rock_t, "rock", "rock")
    kw = dict(mu_rock=rk["mu_rock"], c_bit=rk["c_bit"], doc_width=rk["doc_width"],
              omega_width=rk["omega_width"], wob_ss=rk["wob_ss"], rop_ss=rk["rop_ss"],
              rpm_ss=rk["rpm_ss"])
    given_ccs = _key_for({k: v for k, v in rock_t.items() if k != "formation"}, "rock",
                         "ccs") is not None
    if (rk["k_wob"] is None) != (rk["k_tq"] is None):
        raise ScenarioError("rock: give both k_wob_N_per_m and k_tq_N, or neither")
    if rk["k_wob"] is not None:
        if given_ccs or "formation" in rock_t:
            raise ScenarioError("rock: give k_wob/k_tq, ccs or [rock.formation], only one")
        kw.update(k_wob=rk["k_wob"], k_tq=rk["k_tq"])
    elif "formation" in rock_t:
        if given_ccs:
            raise ScenarioError("rock: give ccs or [rock.formation], not both")
        fm = parse_table(rock_t["formation"], "rock.formation", "rock.formation")
        if fm["top_md"] is None or fm["ccs"] is None:
            raise ScenarioError("rock.formation: give top_md_m = [...] and ccs_ksi = [...]")
        kw["formation"] = _reraise("rock.formation", Formation, fm["top_md"], fm["ccs"],
                                   fm["transition"], fm["noise"], fm["noise_step"], fm["seed"])
    else:
        kw["ccs"] = rk["ccs"]

    if "phase" in data and "drive" in data:
        raise ScenarioError("drive: give either [[phase]] tables or [drive] log, not both")
    phases: tuple = ()
    if "drive" in data:
        drive = _drive_log(data["drive"], base)
        default_t = float(drive.block_velocity.t[-1])
    elif "phase" in data:
        phases = _phases(data["phase"])
        drive = _reraise("phase", from_phases, phases)
        default_t = float(sum(p.duration for p in phases))
    else:
        raise ScenarioError("phase: missing; give the surface drive as [[phase]] tables "
                            "(operation, duration_s, ...) or a [drive] log")

    kw.update(surface_cells=bit["surface_cells"], blade_angles=bit["blade_angles"])
    hyd, hp = None, None
    if "hydraulics" in data:
        hp = parse_table(data["hydraulics"], "hydraulics", "hydraulics")
        hyd = _reraise("hydraulics", HydraulicsConfig.from_table, hp)
    fluid_on = hyd is not None and hp["in_simulation"]
    spec, spp_k = _motor(data, string, phases, fluid=fluid_on)
    if spec is not None:
        kw.update(motor=spec, spp_coefficient=spp_k)
    if fluid_on:
        if spp_k > 0:
            raise ScenarioError("motor.spp_coefficient: with a [hydraulics] section the "
                                "standpipe pressure comes from the circulating losses; drop "
                                "spp_coefficient, or set hydraulics.in_simulation = false")
        kw.update(hydraulics=_reraise("hydraulics", hyd.system, well.mud_density),
                  tool_joint_share=hyd.tool_joint_share)
    model = _build_model(string, well, element_length=run["element_length"],
                     bit_depth=run["bit_depth"], mu_s_cased=fr["mu_s_cased"],
                     mu_k_cased=fr["mu_k_cased"], mu_s_open=fr["mu_s_open"],
                     mu_k_open=fr["mu_k_open"], v_stribeck=fr["v_stribeck"], v_reg=fr["v_reg"],
                     normal_force=fr["normal_force"], c_bh_split=dm["c_bh_split"],
                     c_bh_total=dm["c_bh_total"], c_bh_axial_total=dm["c_bh_axial_total"],
                     rayleigh_beta=dm["rayleigh_beta"], block_weight=rig["block_weight"],
                     axial_gravity=run["axial_gravity"], **kw)
    bit_depth = run["bit_depth"] if run["bit_depth"] is not None else string.length
    if run["hole_depth"] is not None and run["hole_depth"] < bit_depth - 1e-9:
        raise ScenarioError(f"run.hole_depth: {run['hole_depth']:.2f} m is above the bit "
                            f"({bit_depth:.2f} m); give hole_depth >= bit depth, or wob0 for a "
                            "bit on bottom")
    if run["start"] == "zero_displacement" and run["wob0"] > 0:
        raise ScenarioError("run.wob0: a zero_displacement start has no WOB; drop wob0 or use "
                            "start = \"equilibrium\"")
    opts = RunOptions(duration=run["duration"] or default_t, dt=run["dt"],
                      save_every=run["save_every"], hole_depth=run["hole_depth"],
                      wob0=run["wob0"], element_length=run["element_length"],
                      start=run["start"])
    _sane(sanity.check_scenario, model, opts, well)
    if opts.dt > opts.save_every:
        raise ScenarioError(f"run.dt: the step ({opts.dt} s) must not exceed save_every "
                            f"({opts.save_every} s)")
    name = meta["name"] or (Path(path).stem if path else "scenario")
    if hyd is not None:
        if hyd.motor_torque > 0 and spec is None:
            raise ScenarioError("hydraulics.motor_torque: needs a [motor] section (the motor's "
                                "differential pressure comes from its datasheet)")
    return Scenario(name=name, model=model, drive=drive, run=opts, string=string, well=well,
                    phases=phases, path=Path(path) if path else None,
                    description=meta["description"] or "", raw=data, hydraulics=hyd,
                    motor=spec)
