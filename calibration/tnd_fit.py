"""Friction-factor calibration of the soft-string model (:mod:`jaxdrill.tnd`) to measured points.

Each measured point is (bit depth [m], mode, value, spread): mode "pickup", "slackoff" or
"rotating" for a hookload [N], "torque" for an off-bottom rotating torque [N m]. The fitted
parameters are any subset of :class:`jaxdrill.tnd.TnDParams` leaves (``mu_cased``, ``mu_open``,
``block_weight``, ``sheave``, ``weight_factor``); each is optimised in an unbounded variable
through a transform onto its bounds (scaled logistic), as jaxley's ``optimize/transforms``.

The solver is ``scipy.optimize.least_squares`` (trust-region reflective) with its Huber loss on
residuals scaled by each point's spread, and the Jacobian from ``jax.jacfwd`` of the jitted
model. Uncertainty: Gauss-Newton covariance in the natural parameters,
Cov = s² (Jᵀ W J)⁻¹ with the Huber weights W at the solution and s² = Σ w r² / (n - p) (the spread
sets relative weights; the scale is re-estimated from the residuals). A singular or
ill-conditioned Jᵀ W J is reported as "not resolved" (infinite standard deviation) rather than
hidden behind a pseudo-inverse.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import least_squares

from jaxdrill import tnd

__all__ = ["Points", "FitResult", "fit", "predict", "BOUNDS", "MODE_CODES"]

MODE_CODES = {"pickup": 0, "slackoff": 1, "rotating": 2, "torque": 3}
# default bounds of each parameter (natural units): (low, high)
BOUNDS = {"mu_cased": (0.0, 1.0), "mu_open": (0.0, 1.0), "block_weight": (0.0, 3e6),
          "sheave": (-0.2, 0.2), "weight_factor": (0.5, 2.0), "mud_density": (800.0, 2500.0)}
_SPEED = jnp.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])  # (v, ω) per mode


@dataclass
class Points:
    """Measured points in SI. ``mode``: names from ``MODE_CODES``."""

    depth: np.ndarray  # bit depth [m]
    mode: np.ndarray  # str
    value: np.ndarray  # hookload [N] or torque [N m]
    spread: np.ndarray  # standard deviation within the interval, same unit as value
    time: np.ndarray | None = None  # interval centre [s] (for reports)

    def __post_init__(self):
        self.depth = np.asarray(self.depth, float)
        self.mode = np.asarray(self.mode, dtype=str)
        self.value = np.asarray(self.value, float)
        self.spread = np.asarray(self.spread, float)
        bad = sorted(set(self.mode) - set(MODE_CODES))
        if bad:
            raise ValueError(f"points: unknown mode(s) {bad}; use {list(MODE_CODES)}")
        n = self.depth.size
        if not (self.mode.size == self.value.size == self.spread.size == n):
            raise ValueError("points: depth, mode, value and spread must have the same length")
        if not np.all(np.isfinite(self.depth) & np.isfinite(self.value)):
            raise ValueError("points: depth and value must be finite (drop NaN points first)")

    @property
    def codes(self):
        return np.array([MODE_CODES[m] for m in self.mode], dtype=int)

    def __len__(self):
        return int(self.depth.size)

    def subset(self, mask) -> Points:
        m = np.asarray(mask, bool)
        return Points(self.depth[m], self.mode[m], self.value[m], self.spread[m],
                      None if self.time is None else self.time[m])


def predict(params: tnd.TnDParams, string: tnd.TnDString, well: tnd.Wellbore, depth, codes):
    """Model value at each point: hookload [N] for modes 0-2, off-bottom torque [N m] for 3."""
    vw = _SPEED[jnp.asarray(codes)]

    def one(d, v, w, c):
        out = tnd.loads(params, string, well, d, v, w)
        return jnp.where(c == 3, out.torque, out.hookload)

    return jax.vmap(one)(jnp.asarray(depth, float), vw[:, 0], vw[:, 1], jnp.asarray(codes))


def _to_natural(z, lo, hi):
    return lo + (hi - lo) * jax.nn.sigmoid(z)


def _to_free(x, lo, hi):
    f = np.clip((np.asarray(x, float) - lo) / (hi - lo), 1e-9, 1 - 1e-9)
    return np.log(f / (1 - f))


@dataclass
class FitResult:
    names: list[str]
    value: dict[str, float]
    std: dict[str, float]  # inf where not resolved by the data
    cov: np.ndarray
    corr: np.ndarray
    params: tnd.TnDParams
    residual: np.ndarray  # measured - model, SI
    rms: dict[str, float]  # residual RMS per mode [N or N m]
    scaled_rms: float
    cond: float  # condition number of the scaled Gauss-Newton matrix
    success: bool
    message: str
    nfev: int
    extra: dict = field(default_factory=dict)

    def table(self) -> str:
        rows = [f"{'parameter':<14}{'value':>14}{'std':>14}"]
        for n in self.names:
            s = self.std[n]
            rows.append(f"{n:<14}{self.value[n]:>14.5g}"
                        f"{('not resolved' if not np.isfinite(s) else f'{s:.3g}'):>14}")
        return "\n".join(rows)


def fit(points: Points, string: tnd.TnDString, well: tnd.Wellbore,
        initial: tnd.TnDParams | None = None, fit_names=("mu_cased", "mu_open"),
        bounds: dict | None = None, huber_delta: float = 1.5, spread_floor=(2e3, 50.0),
        max_nfev: int = 200, cond_limit: float = 1e10) -> FitResult:
    """Fit ``fit_names`` to ``points``; other parameters stay at ``initial``.

    ``spread_floor`` (hookload [N], torque [N m]) keeps a nearly constant interval from getting
    an absurd weight; ``huber_delta`` is the Huber threshold in units of the scaled residual.
    """
    initial = initial or tnd.TnDParams()
    bounds = {**BOUNDS, **(bounds or {})}
    names = list(fit_names)
    for n in names:
        if n not in BOUNDS:
            raise ValueError(f"cannot fit {n!r}; choose from {list(BOUNDS)}")
    if len(points) < len(names):
        raise ValueError(f"{len(points)} points cannot determine {len(names)} parameters")
    lo = np.array([bounds[n][0] for n in names])
    hi = np.array([bounds[n][1] for n in names])
    codes = jnp.asarray(points.codes)
    depth = jnp.asarray(points.depth)
    meas = jnp.asarray(points.value)
    is_tq = points.codes == 3
    floor = np.where(is_tq, spread_floor[1], spread_floor[0])
    scale = jnp.asarray(np.maximum(np.nan_to_num(points.spread, nan=0.0), floor))

    def with_natural(x):
        return eqx.tree_at(lambda p: tuple(getattr(p, n) for n in names), initial,
                           tuple(x[i] for i in range(len(names))))

    def resid_nat(x):
        return (predict(with_natural(x), string, well, depth, codes) - meas) / scale

    def resid_free(z):
        return resid_nat(_to_natural(z, jnp.asarray(lo), jnp.asarray(hi)))

    r_f = jax.jit(resid_free)
    j_f = jax.jit(jax.jacfwd(resid_free))
    x0 = np.array([float(getattr(initial, n)) for n in names])
    z0 = _to_free(x0, lo, hi)
    sol = least_squares(lambda z: np.asarray(r_f(z)), z0, jac=lambda z: np.asarray(j_f(z)),
                        loss="huber", f_scale=huber_delta, max_nfev=max_nfev)
    x = np.asarray(_to_natural(jnp.asarray(sol.x), jnp.asarray(lo), jnp.asarray(hi)))
    r = np.asarray(jax.jit(resid_nat)(jnp.asarray(x)))
    J = np.asarray(jax.jit(jax.jacfwd(resid_nat))(jnp.asarray(x)))
    w = np.minimum(1.0, huber_delta / np.maximum(np.abs(r), 1e-300))  # Huber IRLS weights
    n, p = r.size, len(names)
    s2 = float(np.sum(w * r**2) / max(n - p, 1))
    A = J.T @ (w[:, None] * J)
    d = np.sqrt(np.maximum(np.diag(A), 1e-300))
    As = A / np.outer(d, d)
    cond = float(np.linalg.cond(As)) if p else 1.0
    cov = np.full((p, p), np.inf)
    # greedily set aside the parameter the data say least about (sensitivity x range) until the
    # rest is well conditioned; those set aside are "not resolved" (std = inf)
    keep = list(range(p))
    while keep:
        sub = np.array(keep)
        Asub = As[np.ix_(sub, sub)]
        if np.linalg.cond(Asub) < cond_limit:
            cov[np.ix_(sub, sub)] = s2 * np.linalg.inv(Asub) / np.outer(d[sub], d[sub])
            break
        keep.remove(keep[int(np.argmin(d[sub] * (hi[sub] - lo[sub])))])
    std = np.sqrt(np.where(np.isfinite(np.diag(cov)), np.diag(cov), np.inf))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    params = with_natural(jnp.asarray(x))
    pred = np.asarray(predict(params, string, well, depth, codes))
    res = points.value - pred
    rms = {m: float(np.sqrt(np.mean(res[points.mode == m] ** 2)))
           for m in MODE_CODES if np.any(points.mode == m)}
    return FitResult(names, dict(zip(names, map(float, x))), dict(zip(names, map(float, std))),
                     cov, corr, params, res, rms, float(np.sqrt(np.mean(r**2))), cond,
                     bool(sol.success), str(sol.message), int(sol.nfev))
