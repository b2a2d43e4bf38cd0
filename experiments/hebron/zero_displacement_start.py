"""Case 1 started from zero displacement (as seed 000 does) instead of static equilibrium.

Same metrics as ``run.py``. Usage: ``python experiments/hebron/zero_displacement_start.py``.
The bit is placed where static equilibrium would put it and the hole bottom there; with zero
stretch the string then falls onto bottom, so the first seconds carry a large WOB spike.
"""

from __future__ import annotations

import sys
from pathlib import Path

import equinox as eqx
import numpy as np

import jaxdrill as jd
from jaxdrill.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run as R  # noqa: E402

sc = load_scenario(R.SCEN / "hebron_12in_drill_trip.toml")
m, y = jd.place(sc.model)
print("static stretch at the bit [m]:", float(y.u[-1]))
y0 = eqx.tree_at(lambda s: s.u, y, y.u * 0)
res = jd.simulate(m, sc.drive, 240.0, dt=5e-3, y0=y0)
t = np.asarray(res.ts)
v = np.asarray(res.channels["element_velocity"]) * 3600
w = np.asarray(res.channels["element_speed"]) * R.RPM
rop = np.asarray(res.channels["rop"]) * 3600
wob = np.asarray(res.channels["wob"])
dr = t < 150
print("axial onset [s]:", [R._first(t[dr], v[dr, i] > 2.7) for i in range(5)])
print("rotary onset [s]:", [R._first(t[dr], w[dr, i] > 12) for i in range(5)])
print("bit rpm settled [s]:", R._settled(t, w[:, -1], 120, 30, 150),
      "bit velocity settled [s]:", R._settled(t, v[:, -1], 27, 30, 150),
      "ROP settled [s]:", R._settled(t, rop, 27, 30, 150))
print("first WOB > 1 kN [s]:", R._first(t, wob > 1e3), "max WOB [klbf]:", wob.max() / 4448.2216)
