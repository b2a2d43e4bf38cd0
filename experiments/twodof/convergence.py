"""Smoothed Karnopp vs the event-based scipy Karnopp reference (seed 004, Cgl, 5 rad/s, 60 s):
error of the bit speed as the width ε and the step dt shrink.
Run: python experiments/twodof/convergence.py
"""

import os
import sys

import equinox as eqx
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import reference as ref  # noqa: E402

from jaxdrill.twodof import TwoDOF, TwoDOFDrive, simulate_twodof  # noqa: E402

p = TwoDOF(J_t=2122., J_b=374., k=473., c=23.2, c_t=425., c_b=50., R_b=0.155575, wob=97347.,
           mu_s=0.87, mu_c=0.55)
d = TwoDOFDrive(mode="speed", omega=5.0)
ts = np.arange(0, 60.0001, 0.05)
wr = ref.karnopp_event(p, d, 60.0, ts)
print(f"reference peak {wr.max():.3f} rad/s")
print("| eps [rad/s] | dt [s] | max abs error | rms error | peak |")
print("|---|---|---|---|---|")
for eps in (1e-1, 1e-2, 1e-3, 1e-4):
    for dt in (1e-2, 2e-3):
        r = simulate_twodof(eqx.tree_at(lambda q: q.width, p, jnp.asarray(eps)), d, 60.0, dt=dt,
                            ts=ts)
        w = np.asarray(r.channels["bit_speed"])
        print(f"| {eps:g} | {dt:g} | {np.abs(w - wr).max():.2f} | "
              f"{np.sqrt(np.mean((w - wr) ** 2)):.2f} | {w.max():.2f} |")
