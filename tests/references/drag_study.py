"""Friction and fluid drag from trips at two speeds (synthetic, no inverse crime).

Data: pick-up and slack-off hookloads of the Hebron-like string and well
(datasets/scenarios/hebron_12in_drill_trip.toml) at bit depths 1200-2600 m and two trip speeds,
pumps off (closed-ended string), made with 10 m elements, the full Herschel-Bulkley fluid-drag
law of jaxdrill.hydraulics and the true friction factors (μ_cased 0.22, μ_open 0.30), plus
Gaussian noise. Fit: a coarser string (50 m elements) with the same law times a drag scale c, by
scipy least squares (Levenberg-Marquardt) with JAX forward-mode Jacobians.

1. friction alone (c = 0), each speed on its own: the fitted μ changes with trip speed;
2. friction and drag scale together, both speeds: μ within 0.02, c within 10 % of 1.

``--fluid viscous`` uses a viscous water-based mud (Fann 90/55/43/29/6/5) instead of the
scenario's oil-based mud (58/35/27/18/7/6), whose drag is mostly its yield stress.

The study lives with the tests (tests/test_hydraulics_tnd.py runs one draw); the command line
with more draws is experiments/hydraulics/calibration_study.py.
"""

from __future__ import annotations

import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import least_squares

import jaxdrill  # noqa: F401  (float64)
from jaxdrill import hydraulics as hy
from jaxdrill import rheology as rh
from jaxdrill import tnd
from jaxdrill.scenario import load_scenario
from jaxdrill.units import to_si

_HEBRON = (Path(__file__).resolve().parents[2] / "datasets" / "scenarios"
           / "hebron_12in_drill_trip.toml")

NAMES = ("mu_cased", "mu_open", "scale")
TRUE = np.array([0.22, 0.30, 1.0])
VISCOUS_FANN = {600: 90, 300: 55, 200: 43, 100: 29, 6: 6, 3: 5}


def setup(scenario=_HEBRON, fluid="obm"):
    sc = load_scenario(scenario)
    h = sc.hydraulics.system(sc.well.mud_density)
    if fluid == "viscous":
        h = hy.Hydraulics.single(rh.from_fann(VISCOUS_FANN, "herschel_bulkley",
                                              density=sc.well.mud_density), h.tfa)
    wb = tnd.Wellbore.from_survey(sc.well.survey, sc.well.casing_shoe_md)
    hole = hy.HoleGeometry.from_well(sc.well, sc.string.length)
    return sc, h, wb, hole


def hookloads(sc, h, wb, hole, element_length):
    """θ = (μ_cased, μ_open, c), depths [m], signed hoist speeds [m/s] -> hookloads [N]."""
    ts = tnd.TnDString.from_drill_string(sc.string, element_length)
    sg = hy.StringFlowGeometry.from_drill_string(sc.string, element_length)
    rho = sc.well.mud_density

    def predict(theta, depth, speed):
        p = tnd.TnDParams(mu_cased=theta[0], mu_open=theta[1], mud_density=rho)
        return jax.vmap(lambda d, v: hy.tnd_loads(p, ts, wb, sg, hole, h, d, v, 0.0, 0.0,
                                                  theta[2]).hookload)(depth, speed)

    return predict


def points(depths, speeds):
    """(depth, signed hoist speed, speed index) of pick-up and slack-off at every speed."""
    d, v, k = [], [], []
    for i, s in enumerate(speeds):
        for sign in (1.0, -1.0):
            d.append(depths)
            v.append(np.full(depths.shape, sign * s))
            k.append(np.full(depths.shape, i))
    return jnp.asarray(np.concatenate(d)), jnp.asarray(np.concatenate(v)), np.concatenate(k)


class Fitter:
    """Least squares of any subset of θ on any subset of the points: one compiled residual and
    one compiled 3-column Jacobian for every fit (weights select the points, data is an
    argument)."""

    def __init__(self, predict, depth, speed, scale_N=1e3):
        def resid(th, w, data):
            return w * (predict(th, depth, speed) - data) / scale_N

        self.r = jax.jit(resid)
        self.j = jax.jit(jax.jacfwd(resid))

    def fit(self, names, x0, weights, data):
        idx = [NAMES.index(n) for n in names]
        w = jnp.asarray(weights, float)
        data = jnp.asarray(data)

        def full(z):
            th = np.zeros(3)
            th[idx] = z
            return jnp.asarray(th)

        sol = least_squares(lambda z: np.asarray(self.r(full(z), w, data)), x0,
                            jac=lambda z: np.asarray(self.j(full(z), w, data))[:, idx],
                            method="lm")
        J = np.asarray(self.j(full(sol.x), w, data))[:, idx]
        n = int(np.sum(np.asarray(weights) > 0))
        s2 = float(np.sum(sol.fun**2) / max(n - len(idx), 1))
        std = np.sqrt(np.diag(s2 * np.linalg.inv(J.T @ J)))
        return ({nm: float(x) for nm, x in zip(names, sol.x)},
                {nm: float(x) for nm, x in zip(names, std)})


def study(fluid="obm", noise=1000.0, seeds=3, speeds_ft_min=(30.0, 150.0), fine=10.0,
          coarse=50.0, n_depths=12):
    t0 = time.perf_counter()
    sc, h, wb, hole = setup(fluid=fluid)
    depths = np.linspace(1200.0, sc.string.length, n_depths)
    speeds = tuple(to_si(s, "ft_per_min") for s in speeds_ft_min)
    depth, speed, k = points(depths, speeds)
    truth = jnp.asarray(TRUE)
    make_data = jax.jit(hookloads(sc, h, wb, hole, fine))
    clean = make_data(truth, depth, speed)
    no_drag = make_data(truth.at[2].set(0.0), depth, speed)
    predict = hookloads(sc, h, wb, hole, coarse)
    out = {"fluid": fluid, "truth": dict(zip(NAMES, TRUE.tolist())),
           "speeds_ft_per_min": list(speeds_ft_min), "noise_N": noise,
           "fine_element_m": fine, "coarse_element_m": coarse,
           "depths_m": [float(depths[0]), float(depths[-1]), n_depths],
           "drag_in_data_kN": [float(np.min(clean - no_drag)) / 1e3,
                               float(np.max(clean - no_drag)) / 1e3], "draws": []}
    fitter = Fitter(predict, depth, speed)
    for seed in range(seeds):
        data = clean + noise * np.random.default_rng(seed).standard_normal(clean.shape)
        draw = {"seed": seed}
        for i in range(len(speeds)):
            val, std = fitter.fit(["mu_cased", "mu_open"], [0.25, 0.25], k == i, data)
            draw[f"friction_only_{speeds_ft_min[i]:g}ft_min"] = {"value": val, "std": std}
        val, std = fitter.fit(list(NAMES), [0.25, 0.25, 0.5], np.ones(k.shape), data)
        draw["friction_and_drag"] = {"value": val, "std": std}
        out["draws"].append(draw)
    out["wall_time_s"] = time.perf_counter() - t0
    return out
