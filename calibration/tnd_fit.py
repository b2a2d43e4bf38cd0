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

from calibration.uncertainty import gauss_newton_covariance
from jaxdrill import tnd

__all__ = ["Points", "FitResult", "Profile", "fit", "profile_likelihood", "predict", "BOUNDS",
           "MODE_CODES"]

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


@jax.jit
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
    profiles: dict = field(default_factory=dict)  # name -> Profile (see profile_likelihood)
    _problem: object = field(default=None, repr=False)

    def table(self) -> str:
        rows = [f"{'parameter':<14}{'value':>14}{'std':>14}"]
        for n in self.names:
            s = self.std[n]
            row = (f"{n:<14}{self.value[n]:>14.5g}"
                   f"{('not resolved' if not np.isfinite(s) else f'{s:.3g}'):>14}")
            if n in self.profiles:
                pr = self.profiles[n]
                lo = f"{pr.interval[0]:.5g}" if pr.closed[0] else f"<{pr.interval[0]:.4g}"
                hi = f"{pr.interval[1]:.5g}" if pr.closed[1] else f">{pr.interval[1]:.4g}"
                row += f"   profile {pr.level:.0%}: [{lo}, {hi}]"
            rows.append(row)
        return "\n".join(rows)


def _huber(r, delta):
    a = jnp.abs(r)
    return jnp.where(a <= delta, 0.5 * r * r, delta * a - 0.5 * delta * delta)


class _Problem:
    """Scaled residuals of the chosen parameters, jitted once and shared by the optimisers, the
    covariance and the profiles."""

    def __init__(self, points, string, well, initial, names, bounds, huber_delta, spread_floor):
        self.points, self.string, self.well, self.initial = points, string, well, initial
        self.names, self.delta = list(names), float(huber_delta)
        self.lo = np.array([bounds[n][0] for n in names], float)
        self.hi = np.array([bounds[n][1] for n in names], float)
        codes = jnp.asarray(points.codes)
        depth = jnp.asarray(points.depth)
        meas = jnp.asarray(points.value)
        floor = np.where(points.codes == 3, spread_floor[1], spread_floor[0])
        scale = jnp.asarray(np.maximum(np.nan_to_num(points.spread, nan=0.0), floor))
        lo, hi = jnp.asarray(self.lo), jnp.asarray(self.hi)

        def resid_nat(x):
            return (predict(self.with_natural(x), string, well, depth, codes) - meas) / scale

        def resid_free(z):
            return resid_nat(_to_natural(z, lo, hi))

        def loss_free(z):
            return jnp.sum(_huber(resid_free(z), self.delta))

        self.resid_nat = jax.jit(resid_nat)
        self.jac_nat = jax.jit(jax.jacfwd(resid_nat))
        self.resid_free = jax.jit(resid_free)
        self.jac_free = jax.jit(jax.jacfwd(resid_free))
        self.loss_free = loss_free

        # profiles: parameter k held at a natural value c, the others free (mask in the vector)
        def resid_fixed(z, c, k_mask):
            x = jnp.where(k_mask, c, _to_natural(z, lo, hi))
            return resid_nat(x)

        self.resid_fixed = jax.jit(resid_fixed)
        self.jac_fixed = jax.jit(jax.jacfwd(resid_fixed))

    def with_natural(self, x):
        return eqx.tree_at(lambda p: tuple(getattr(p, n) for n in self.names), self.initial,
                           tuple(x[i] for i in range(len(self.names))))

    def to_free(self, x):
        return _to_free(x, self.lo, self.hi)

    def to_natural(self, z):
        return np.array(_to_natural(jnp.asarray(z), jnp.asarray(self.lo), jnp.asarray(self.hi)))

    def loss_nat(self, x) -> float:
        return float(jnp.sum(_huber(self.resid_nat(jnp.asarray(x, float)), self.delta)))


def _least_squares(prob: _Problem, z0, max_nfev):
    sol = least_squares(lambda z: np.asarray(prob.resid_free(z)), z0,
                        jac=lambda z: np.asarray(prob.jac_free(z)), loss="huber",
                        f_scale=prob.delta, max_nfev=max_nfev)
    return sol.x, bool(sol.success), str(sol.message), int(sol.nfev)


def _optax(prob: _Problem, z0, learning_rate=0.05, max_steps=6000, decay=1e-2, patience=300,
           rtol=1e-10, chunk=100):
    """Adam on the robust loss in the free (transformed) variables with an exponentially decaying
    learning rate (``learning_rate`` down to ``learning_rate * decay`` over ``max_steps``) and
    early stopping: stop when the best loss has not improved by ``rtol`` (relative) within
    ``patience`` steps. Returns the best iterate seen."""
    import optax

    sched = optax.exponential_decay(learning_rate, transition_steps=max_steps, decay_rate=decay)
    opt = optax.adam(sched)
    vg = jax.value_and_grad(prob.loss_free)

    @jax.jit
    def run_chunk(z, state):
        def body(carry, _):
            z, state = carry
            loss, g = vg(z)
            upd, state = opt.update(g, state, z)
            return (optax.apply_updates(z, upd), state), (loss, z)

        (z, state), (losses, zs) = jax.lax.scan(body, (z, state), None, length=chunk)
        return z, state, losses, zs

    z = jnp.asarray(z0, float)
    state = opt.init(z)
    best, best_z, best_step, step = np.inf, np.asarray(z0, float), 0, 0
    stopped = False
    while step < max_steps:
        z, state, losses, zs = run_chunk(z, state)
        losses = np.asarray(losses)
        for i, ls in enumerate(losses):
            if ls < best * (1 - rtol) - 1e-300:
                best, best_z, best_step = float(ls), np.asarray(zs[i]), step + i
        step += chunk
        if step - best_step >= patience:
            stopped = True
            break
    msg = (f"optax adam: early stop at step {step} (best at {best_step})" if stopped
           else f"optax adam: {max_steps} steps (best at {best_step})")
    return best_z, bool(np.isfinite(best)), msg, step


def fit(points: Points, string: tnd.TnDString, well: tnd.Wellbore,
        initial: tnd.TnDParams | None = None, fit_names=("mu_cased", "mu_open"),
        bounds: dict | None = None, huber_delta: float = 1.5, spread_floor=(2e3, 50.0),
        max_nfev: int = 200, cond_limit: float = 1e10, optimizer: str = "least_squares",
        optax_options: dict | None = None, profile=(), profile_options: dict | None = None
        ) -> FitResult:
    """Fit ``fit_names`` to ``points``; other parameters stay at ``initial``.

    ``spread_floor`` (hookload [N], torque [N m]) keeps a nearly constant interval from getting
    an absurd weight; ``huber_delta`` is the Huber threshold in units of the scaled residual.
    ``optimizer``: "least_squares" (scipy trust region, default) or "optax" (Adam with a decaying
    learning rate and early stopping, :func:`_optax`; ``optax_options`` go to it); both minimise
    the same Huber loss Σ ρ_δ(r_i) in the same transformed variables. ``profile``: names whose
    profile-likelihood interval is computed (:func:`profile_likelihood`, with
    ``profile_options``); they are stored in ``result.profiles``.
    """
    initial = initial or tnd.TnDParams()
    bounds = {**BOUNDS, **(bounds or {})}
    names = list(fit_names)
    for n in names:
        if n not in BOUNDS:
            raise ValueError(f"cannot fit {n!r}; choose from {list(BOUNDS)}")
    if len(points) < len(names):
        raise ValueError(f"{len(points)} points cannot determine {len(names)} parameters")
    if optimizer not in ("least_squares", "optax"):
        raise ValueError(f"optimizer must be 'least_squares' or 'optax' (got {optimizer!r})")
    prob = _Problem(points, string, well, initial, names, bounds, huber_delta, spread_floor)
    x0 = np.array([float(getattr(initial, n)) for n in names])
    z0 = prob.to_free(x0)
    if optimizer == "least_squares":
        z, ok, msg, nfev = _least_squares(prob, z0, max_nfev)
    else:
        z, ok, msg, nfev = _optax(prob, z0, **(optax_options or {}))
    res = _finish(prob, prob.to_natural(z), ok, msg, nfev, cond_limit)
    res.extra.update(optimizer=optimizer, bounds={n: bounds[n] for n in names},
                     loss=prob.loss_nat(np.array([res.value[n] for n in names])))
    res._problem = prob
    for n in profile:
        res.profiles[n] = profile_likelihood(res, n, **(profile_options or {}))
    return res


def _finish(prob: _Problem, x, ok, msg, nfev, cond_limit) -> FitResult:
    names, lo, hi, delta, points = prob.names, prob.lo, prob.hi, prob.delta, prob.points
    r = np.asarray(prob.resid_nat(jnp.asarray(x)))
    J = np.asarray(prob.jac_nat(jnp.asarray(x)))
    w = np.minimum(1.0, delta / np.maximum(np.abs(r), 1e-300))  # Huber IRLS weights
    n, p = r.size, len(names)
    s2 = float(np.sum(w * r**2) / max(n - p, 1))
    A = J.T @ (w[:, None] * J)
    # set aside first the parameter the data say least about: sensitivity x range
    info = np.sqrt(np.maximum(np.diag(A), 1e-300)) * (hi - lo)
    cov, std, corr, cond = gauss_newton_covariance(A, s2, cond_limit, info)
    params = prob.with_natural(jnp.asarray(x))
    pred = np.asarray(predict(params, prob.string, prob.well, jnp.asarray(points.depth),
                              jnp.asarray(points.codes)))
    res = points.value - pred
    rms = {m: float(np.sqrt(np.mean(res[points.mode == m] ** 2)))
           for m in MODE_CODES if np.any(points.mode == m)}
    out = FitResult(names, dict(zip(names, map(float, x))), dict(zip(names, map(float, std))),
                    cov, corr, params, res, rms, float(np.sqrt(np.mean(r**2))), cond, ok, msg,
                    nfev)
    out.extra["s2"] = s2
    return out


@dataclass
class Profile:
    """Profile of the robust loss in one parameter (the others re-optimised at each value).

    ``delta_loss`` = (L_p(value) - L̂) / s², s² the Gauss-Newton residual scale, so that for a
    quadratic loss ``delta_loss`` = ((value - x̂) / σ_GN)² / 2; the interval is where
    ``delta_loss`` < χ²₁(level) / 2 (1.92 at 95 %). ``closed``: (low side, high side) crossed
    the threshold inside the grid; an open side ends at the grid end (usually the bound) and
    means the data do not bound the parameter on that side.
    """

    name: str
    best: float
    grid: np.ndarray
    delta_loss: np.ndarray
    threshold: float
    interval: tuple[float, float]
    closed: tuple[bool, bool]
    level: float

    @property
    def sigma_equivalent(self) -> float:
        """Half-width / z(level): the σ a Gaussian with this interval would have (inf if open)."""
        from scipy.stats import norm

        if not all(self.closed):
            return float("inf")
        return 0.5 * (self.interval[1] - self.interval[0]) / float(norm.ppf(0.5 + self.level / 2))

    def as_dict(self) -> dict:
        return {"best": self.best, "interval": list(self.interval), "closed": list(self.closed),
                "level": self.level, "sigma_equivalent": self.sigma_equivalent,
                "grid": self.grid.tolist(), "delta_loss": self.delta_loss.tolist()}


def profile_likelihood(res: FitResult, name: str, n_grid: int = 17, span: float = 4.0,
                       level: float = 0.95, max_nfev: int = 50) -> Profile:
    """Profile-likelihood interval of ``name`` for a result of :func:`fit`.

    Grid of ``n_grid`` values over x̂ ± ``span`` σ_GN (the whole bound range where σ_GN is not
    finite or the bounds are closer), each side walked outward from x̂ with the other fitted
    parameters re-optimised by least squares (warm-started from the neighbour) on the same Huber
    loss; Δ = (L_p - L̂)/s² is compared with χ²₁(level)/2 and the crossing interpolated linearly.
    """
    from scipy.stats import chi2

    prob: _Problem = res._problem
    k = prob.names.index(name)
    lo, hi = prob.lo[k], prob.hi[k]
    xh = np.array([res.value[n] for n in prob.names])
    s2 = max(res.extra["s2"], 1e-300)
    sig = res.std[name]
    a, b = (xh[k] - span * sig, xh[k] + span * sig) if np.isfinite(sig) else (lo, hi)
    a, b = max(a, lo), min(b, hi)
    half = n_grid // 2
    left = np.linspace(xh[k], a, half + 1)[1:]
    right = np.linspace(xh[k], b, half + 1)[1:]
    mask = jnp.asarray(np.arange(len(prob.names)) == k)
    others = np.arange(len(prob.names)) != k
    z_hat = prob.to_free(xh)
    L_hat = prob.loss_nat(xh)

    def walk(values):
        z = z_hat.copy()
        out = []
        for c in values:
            if others.any():
                def f(zo, c=c):
                    zz = z.copy()
                    zz[others] = zo
                    return np.asarray(prob.resid_fixed(jnp.asarray(zz), c, mask))

                def jf(zo, c=c):
                    zz = z.copy()
                    zz[others] = zo
                    return np.asarray(prob.jac_fixed(jnp.asarray(zz), c, mask))[:, others]

                sol = least_squares(f, z[others], jac=jf, loss="huber", f_scale=prob.delta,
                                    max_nfev=max_nfev)
                z[others] = sol.x
            x = np.array(prob.to_natural(z))
            x[k] = c
            out.append((prob.loss_nat(x) - L_hat) / s2)
        return np.array(out)

    dl, dr = walk(left), walk(right)
    thr = float(chi2.ppf(level, 1)) / 2.0

    def crossing(values, d):
        prev_v, prev_d = xh[k], 0.0
        for v, dd in zip(values, d):
            if dd >= thr:
                f = (thr - prev_d) / max(dd - prev_d, 1e-300)
                return prev_v + f * (v - prev_v), True
            prev_v, prev_d = v, dd
        return (values[-1] if len(values) else xh[k]), False

    (i_lo, c_lo), (i_hi, c_hi) = crossing(left, dl), crossing(right, dr)
    grid = np.concatenate([left[::-1], [xh[k]], right])
    delta = np.concatenate([dl[::-1], [0.0], dr])
    return Profile(name, float(xh[k]), grid, delta, thr, (float(i_lo), float(i_hi)),
                   (bool(c_lo), bool(c_hi)), level)
