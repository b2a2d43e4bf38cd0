"""Hookload step offset (issue 18): the Hebron-like string in a vertical hole, on bottom,
drilling (slack-off) at 27 m/h for 40 s; sliding or rotating at 120 rpm; pumps off or on
(600 gpm, the Hebron mud). Mean hookload and WOB of the last 10 s against the second-order
step at dt 0.25 ms, per order and dt. Results: experiments/benchmarks/hookload_offset.txt.

    python experiments/benchmarks/hookload_offset.py     # ~8 min on one core
"""

from pathlib import Path

import numpy as np

import jaxdrill as jd
from jaxdrill.examples import hebron_string, straight_well
from jaxdrill.hydraulics import Hydraulics
from jaxdrill.scenario import load_scenario
from jaxdrill.units import to_si as si

ROOT = Path(__file__).resolve().parents[2]
CASES = [(o, dt) for o in (1, 2) for dt in (5e-3, 2.5e-3, 1e-3)] + [(2, 2.5e-4)]


def late_means(model, y0, drive, order, dt):
    r = jd.simulate(model, drive, 40.0, dt=dt, y0=y0, save_every=0.5,
                    solver=jd.SemiImplicit(order=order), channels=("hookload", "wob"))
    return tuple(float(np.mean(np.asarray(r.channels[k])[-20:])) for k in ("hookload", "wob"))


def main():
    sc = load_scenario(ROOT / "datasets" / "scenarios" / "hebron_12in_drill_trip.toml")
    pipe, ann = sc.hydraulics.fluids(sc.well.mud_density)
    hyd = Hydraulics(pipe, ann, sc.hydraulics.tfa, v_reg=1e-2)
    well = straight_well(0.0, 4000.0, si(12.25, "in"), mud_density=sc.well.mud_density)
    for pumps in (False, True):
        m0 = jd.build_model(hebron_string(3), well, ccs=si(20, "ksi"),
                            hydraulics=hyd if pumps else None)
        model, y0 = jd.place(m0, hole_depth=float(m0.nominal_bit_depth) + 0.05)
        for rpm in (0.0, 120.0):
            drive = jd.drive_from_phases([jd.Phase(
                "drill", 40.0, si(27, "m_per_h"), si(rpm, "rpm"), ramp=5.0,
                flow=si(600, "gpm") if pumps else 0.0, flow_ramp=5.0)])
            out = {c: late_means(model, y0, drive, *c) for c in CASES}
            ref = out[(2, 2.5e-4)]
            print(f"pumps {'on' if pumps else 'off'}, {rpm:g} rpm: hookload {ref[0]:.1f} N, "
                  f"WOB {ref[1]:.1f} N (order 2, dt 0.25 ms)", flush=True)
            for (order, dt), (h, w) in out.items():
                print(f"  order {order} dt {dt * 1e3:g} ms: hookload - ref {h - ref[0]:+.2f} N, "
                      f"WOB - ref {w - ref[1]:+.2f} N", flush=True)


if __name__ == "__main__":
    main()
