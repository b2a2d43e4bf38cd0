"""Ready-made mud-motor cases of seed 000 ("Mud-motor Integrated Drilling Simulator").

Corral Canyon-like 7.875 in section: 16600 ft string, 3-blade bit, CCS 2 ksi, 12 elements
(10 DP + stator + rotor/bit), motor 6.75 in 7/8 5.0 stage (0.28 rev/gal, 1130 psi,
10460 lbf ft). Seed 000 gives these; the well path (vertical to 2500 m, 10°/30 m build to 90°,
lateral), pipe sizes and motor lengths are our assumptions (typical for a Permian lateral).
Poker Lake-like 9.875 in section: 1040 m, 17 elements, CCS 12 -> 6 -> 12 ksi.
"""

from __future__ import annotations

import numpy as np

from .bit import Formation
from .model import Well, build_model
from .motor import MotorSpec
from .string import Bit, Component, DrillPipe, DrillString, Motor
from .trajectory import build_hold_survey
from .units import to_si as si

__all__ = ["SCOUT_675", "corral_canyon_like", "poker_lake_like"]

SCOUT_675 = dict(rev_per_gal=0.28, flow_range_gpm=(300.0, 600.0), max_dp_psi=1130.0,
                 stall_torque_ft_lbf=10460.0)


def _motor_string(dp_length, n_dp, hole_in, dp_od_in=5.0, dp_id_in=4.276, tj_in=6.625,
                  dp_weight=19.5, motor_od_in=6.75):
    dp = DrillPipe(dp_length, si(dp_od_in, "in"), si(dp_id_in, "in"), si(tj_in, "in"),
                   si(dp_weight, "lb_per_ft"), n_elements=n_dp, name="DP")
    # the housing carries the weight and the wall contact; the rotor (a 3.5 in steel shaft
    # inside it, no wall contact) turns the bit
    stator = Motor(7.0, si(motor_od_in, "in"), si(3.75, "in"), si(85.0, "lb_per_ft"),
                   n_elements=1, name="PDM stator")
    rotor = Component("other", 4.0, si(3.5, "in"), 0.0, n_elements=1, mu_s=0.0, mu_k=0.0,
                      name="rotor + bit")
    return DrillString([dp, stator, rotor], Bit(si(hole_in, "in"), blades=3, mass=40.0))


def corral_canyon_like(motor_kw=None, **kw):
    """(model) of the seed 000 Corral Canyon-like 7.875 in lateral with a 6.75 in PDM."""
    length = si(16600.0, "ft")
    string = _motor_string(length - 11.0, 10, 7.875)
    survey = build_hold_survey(2500.0, np.radians(10.0) / 30.0, np.radians(90.0), length + 500)
    well = Well(survey, si(7.875, "in"), casing_shoe_md=2400.0, mud_density=1100.0)
    spec = MotorSpec.from_datasheet(**SCOUT_675, **(motor_kw or {}))
    kw.setdefault("ccs", si(2.0, "ksi"))
    return build_model(string, well, motor=spec, **kw)


def poker_lake_like(motor_kw=None, soft_top=None, soft_base=None, **kw):
    """Poker Lake-like 9.875 in section (1040 m string, 17 elements) drilling
    12 ksi -> 6 ksi -> 12 ksi; the soft layer spans ``soft_top``..``soft_base`` [m MD] (default
    0.3 m to 1.3 m below the starting bit depth)."""
    length = 1040.0
    string = _motor_string(length - 11.0, 15, 9.875, dp_od_in=5.0, motor_od_in=6.75)
    survey = build_hold_survey(300.0, np.radians(3.0) / 30.0, np.radians(30.0), length + 300)
    well = Well(survey, si(9.875, "in"), casing_shoe_md=400.0, mud_density=1150.0)
    top = length + 0.3 if soft_top is None else soft_top
    base = length + 1.3 if soft_base is None else soft_base
    form = Formation([0.0, top, base], [si(12.0, "ksi"), si(6.0, "ksi"), si(12.0, "ksi")],
                     transition=0.02)
    spec = MotorSpec.from_datasheet(**SCOUT_675, **(motor_kw or {}))
    return build_model(string, well, motor=spec, formation=form, **kw)
