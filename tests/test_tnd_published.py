"""A published worked example: hookload of pipe hanging in a vertical hole.

"How to calculate overpull on a drill pipe" (westendchronicle.com, texts/10088): 10,000 ft of
25 lb/ft drill pipe in 20 lb/gal mud; buoyancy factor (65.5 − 20)/65.5 = 0.6947, air weight
250,000 lb, hookload 173,675 lb. The example takes steel as 65.5 lb/gal (7849 kg/m³); jaxdrill
uses 7840 kg/m³ (seed 000), which moves the hookload by 6e-4 relative."""

import pytest

from jaxdrill import tnd
from jaxdrill.trajectory import vertical_survey
from jaxdrill.units import from_si, to_si


def test_vertical_hookload_of_the_published_example():
    mud = to_si(20.0, "ppg")
    assert float(tnd.buoyancy_factor(mud, to_si(65.5, "ppg"))) == pytest.approx(0.6947, abs=5e-5)
    length = to_si(10000.0, "ft")
    string = tnd.TnDString.uniform(length, to_si(25.0, "lb_per_ft"), 0.06, element_length=30.0)
    well = tnd.Wellbore.from_survey(vertical_survey(length + 100.0), shoe_md=length + 100.0)
    loads = tnd.loads(tnd.TnDParams(mu_cased=0.3, mu_open=0.3, mud_density=mud), string, well,
                      length, hoist_speed=0.1)
    hookload_lb = from_si(float(loads.hookload), "lbf")  # friction plays no part when vertical
    assert hookload_lb == pytest.approx(173675.0, rel=1e-3)
    assert hookload_lb == pytest.approx(250000.0 * (1 - mud / tnd.RHO_STEEL), rel=1e-9)
