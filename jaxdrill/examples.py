"""Small ready-made strings and wells (used by tests, benchmarks and the docs).

``hebron_like`` is the seed 000 "Hebron" 12.25 in section (about 2600 m, 3 DP + HWDP + collar,
60 degree hold, CCS 20 ksi). Seed 000 gives the hole size, DP/tool-joint sizes (Well 2: 5.875 in
DP, 7 in tool joints), length, inclination and CCS; component lengths, IDs and weights below are
typical catalogue values chosen by us.
"""

from __future__ import annotations

import numpy as np

from .model import Well, build_model
from .string import HWDP, Bit, Collar, DrillPipe, DrillString
from .trajectory import Survey, build_hold_survey
from .units import to_si as si

__all__ = ["hebron_string", "hebron_well", "hebron_like", "uniform_string", "straight_well"]


def hebron_string(n_dp=3, element_length=None) -> DrillString:
    per = {} if element_length is not None else {"n_elements": 1}
    dp = DrillPipe(2350.0, si(5.875, "in"), si(5.045, "in"), si(7.0, "in"),
                   si(23.4, "lb_per_ft"), name="DP 5-7/8",
                   **({} if element_length is not None else {"n_elements": n_dp}))
    hw = HWDP(140.0, si(5.875, "in"), si(4.0, "in"), si(7.0, "in"), si(57.0, "lb_per_ft"),
              name="HWDP", **per)
    dc = Collar(110.0, si(8.0, "in"), si(2.8125, "in"), si(150.0, "lb_per_ft"), name="DC 8",
                **per)
    return DrillString([dp, hw, dc], Bit(si(12.25, "in")))


def hebron_well(td=2700.0) -> Well:
    survey = build_hold_survey(500.0, np.radians(3.0) / 30.0, np.radians(60.0), td)
    return Well(survey, si(12.25, "in"), casing_shoe_md=1500.0, casing_id=si(12.415, "in"),
                mud_density=1350.0)


def hebron_like(n_dp=3, element_length=None, **kw):
    """The seed 000 Hebron-like model (5 elements by default)."""
    kw.setdefault("ccs", si(20.0, "ksi"))
    return build_model(hebron_string(n_dp, element_length), hebron_well(),
                       element_length=element_length, **kw)


def uniform_string(length, n_elements, od=si(5.0, "in"), id=si(4.276, "in"), bha=None,
                   bit_diameter=si(8.5, "in")) -> DrillString:
    """Plain drill pipe without tool joints (contact diameter = OD), optional BHA component."""
    comps = [DrillPipe(length, od, id, n_elements=n_elements)]
    if bha is not None:
        comps.append(bha)
    return DrillString(comps, Bit(bit_diameter))


def straight_well(inclination, td, hole_diameter=si(8.5, "in"), mud_density=1200.0) -> Well:
    """A straight hole at constant ``inclination`` [rad] from surface to ``td`` [m]."""
    s = Survey(np.array([0.0, td]), np.full(2, inclination), np.zeros(2))
    return Well(s, hole_diameter, mud_density=mud_density)
