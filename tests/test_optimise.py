"""The gradient optimiser lands in the best cell of a dense grid sweep and meets the limits."""

import numpy as np
import pytest

from jaxdrill.optimise import best_feasible, optimise_operating_point, twodof_operating_fn
from jaxdrill.sweep import grid_design, sweep
from jaxdrill.twodof import TwoDOF

P = TwoDOF(J_t=2122., J_b=374., k=473., c=23.2, c_t=425., c_b=50., R_b=0.155575, wob=97347.,
           mu_s=0.87, mu_c=0.55)  # seed 004 Table 2, Cgl
SEV, TQ = 0.3, 20000.0


@pytest.mark.slow
def test_optimum_in_best_grid_cell_and_feasible():
    fn = twodof_operating_fn(P, t1=50.0, dt=1e-2, t_window=25.0)
    om, wob = np.linspace(4, 25, 8), np.linspace(40e3, 160e3, 9)  # spacing 3 rad/s, 15 kN
    df = sweep(fn, grid_design(omega=om, wob=wob), chunk_size=72, progress=False)
    best = best_feasible(df, "rop", {"severity": SEV, "max_torque": TQ})
    assert best is not None
    res = optimise_operating_point(fn, {"omega": (4, 25), "wob": (40e3, 160e3)},
                                   {"omega": 8.0, "wob": 60e3}, "rop",
                                   {"smooth_severity": SEV, "max_torque_soft": TQ},
                                   objective_scale=float(best.rop), outer=5, inner=20)
    x, m = res["x"], res["metrics"]
    # within the grid's best cell (one spacing around the best feasible grid point)
    assert abs(x["omega"] - best.omega) <= 3.0 + 1e-9
    assert abs(x["wob"] - best.wob) <= 15e3 + 1e-9
    # constraints, exact metrics, to the augmented-Lagrangian tolerance of 0.5 %
    assert m["severity"] <= SEV
    assert m["max_torque"] <= TQ * 1.005
    assert m["ok"] == 1.0
    # at least as good as the grid (the grid optimum is on a 3 rad/s x 15 kN lattice)
    assert m["rop"] >= 0.99 * float(best.rop)
    assert m["rop"] == pytest.approx(float(best.rop), rel=0.2)
