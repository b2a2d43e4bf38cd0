"""Operating-parameter optimisation by gradient: maximise ROP under stick-slip and rig limits.

Problem: max_x ROP(x) s.t. g_i(x) = m_i(x) / limit_i − 1 <= 0 (smooth stick-slip severity,
peak surface torque, ...), x in a box (RPM, WOB or ROP set-point; the box holds the equipment
limits such as WOB max). The box is removed by a logistic transform x = lo + (hi − lo) σ(u)
(cf. jaxley ``optimize/transforms``); the inequalities by the augmented Lagrangian of
Rockafellar (1973), L = f + Σ [max(0, λ_i + ρ g_i)² − λ_i²] / (2ρ), minimised in u by optax
Adam, with λ_i ← max(0, λ_i + ρ g_i) after each inner loop (Nocedal & Wright 2006, §17.4).
Gradients are forward mode (``jax.jacfwd``; few parameters, long simulations), so simulate with
``adjoint=diffrax.ForwardMode()`` inside ``metrics_fn``.

``metrics_fn`` has the signature of a :func:`jaxdrill.sweep.sweep` scenario function (dict of
scalar inputs -> dict of scalar metrics), so the same function gives the dense grid to compare.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from . import metrics as mt
from .twodof import TwoDOF, TwoDOFDrive, simulate_twodof

__all__ = ["optimise_operating_point", "twodof_operating_fn", "best_feasible"]


def twodof_operating_fn(params: TwoDOF, t1=60.0, dt=1e-2, t_window=30.0, save_every=0.05,
                        severity_width=0.5, torque_width=100.0, mode="speed"):
    """Scenario function of the 2-DOF model for (omega [rad/s], wob [N]): mean ROP [m/s],
    smooth and exact severity [-] and peak surface torque (soft and exact) [N·m] on the window
    t >= ``t_window``. Usable by ``sweep`` and by :func:`optimise_operating_point`."""
    n0 = int(round(t_window / save_every))

    def fn(row):
        p = eqx.tree_at(lambda q: q.wob, params, jnp.asarray(row["wob"], dtype=float))
        d = TwoDOFDrive(mode=mode, omega=row["omega"])
        r = simulate_twodof(p, d, t1, dt=dt, save_every=save_every, throw=False,
                            adjoint=diffrax.ForwardMode())
        w = r.channels["bit_speed"][n0:]
        tq = r.channels["surface_torque"][n0:]
        soft_tq = torque_width * jax.scipy.special.logsumexp(tq / torque_width)
        return {
            "rop": mt.mean_rop(r.channels["rop"][n0:]),
            "smooth_severity": mt.smooth_severity(w, severity_width),
            "severity": mt.severity(w),
            "stuck_fraction": mt.stuck_fraction(w),
            "max_torque_soft": soft_tq,  # >= the exact max: a conservative constraint
            "max_torque": jnp.max(tq),
            "ok": (r.result._value == 0).astype(float),
        }

    return fn


def optimise_operating_point(metrics_fn: Callable[[dict], dict], bounds: Mapping[str, tuple],
                             x0: Mapping[str, float], objective: str,
                             constraints: Mapping[str, float], objective_scale: float = 1.0,
                             outer: int = 6, inner: int = 25, lr: float = 0.15,
                             rho: float = 10.0, rho_growth: float = 2.0) -> dict:
    """Maximise ``metrics_fn(x)[objective]`` subject to ``metrics_fn(x)[name] <= limit`` for
    ``constraints`` {name: limit}, x in ``bounds`` {name: (lo, hi)}, from ``x0``.

    Returns {"x": dict, "metrics": dict at x, "history": list of (x, f, g), "multipliers"}.
    """
    names = list(bounds)
    lo = jnp.array([bounds[k][0] for k in names], dtype=float)
    hi = jnp.array([bounds[k][1] for k in names], dtype=float)
    cnames = list(constraints)
    lim = jnp.array([constraints[k] for k in cnames], dtype=float)

    def to_x(u):
        return lo + (hi - lo) * jax.nn.sigmoid(u)

    def parts(u):
        x = to_x(u)
        m = metrics_fn({k: x[i] for i, k in enumerate(names)})
        f = -m[objective] / objective_scale
        g = jnp.stack([m[k] for k in cnames]) / lim - 1.0
        return jnp.concatenate([f[None], g]), m

    jac = jax.jit(jax.jacfwd(parts, has_aux=True))
    s0 = (jnp.array([x0[k] for k in names], dtype=float) - lo) / (hi - lo)
    u = jnp.log(jnp.clip(s0, 1e-6, 1 - 1e-6)) - jnp.log1p(-jnp.clip(s0, 1e-6, 1 - 1e-6))
    lam = jnp.zeros(len(cnames))
    opt = optax.adam(lr)
    history = []
    for _ in range(outer):
        state = opt.init(u)
        for _ in range(inner):
            j, m = jac(u)
            vals = jnp.stack([m[objective] / objective_scale]
                             + [m[k] / constraints[k] - 1.0 for k in cnames])
            f, g = -vals[0], vals[1:]
            df, dg = j[0], j[1:]
            act = jnp.maximum(0.0, lam + rho * g)
            grad = df + act @ dg
            history.append((np.asarray(to_x(u)), float(f), np.asarray(g)))
            upd, state = opt.update(grad, state)
            u = optax.apply_updates(u, upd)
        _, m = jac(u)
        g = jnp.stack([m[k] for k in cnames]) / lim - 1.0
        lam = jnp.maximum(0.0, lam + rho * g)
        rho = rho * rho_growth
    x = to_x(u)
    _, m = jac(u)
    return {"x": {k: float(x[i]) for i, k in enumerate(names)},
            "metrics": {k: float(v) for k, v in m.items()}, "history": history,
            "multipliers": {k: float(lam[i]) for i, k in enumerate(cnames)}}


def best_feasible(df, objective: str, constraints: Mapping[str, float]):
    """The row of a sweep table with the largest ``objective`` among rows meeting every
    ``constraints`` {column: limit} (<=); None when no row is feasible."""
    ok = np.ones(len(df), dtype=bool)
    for k, v in constraints.items():
        ok &= df[k].to_numpy() <= v
    if "ok" in df:
        ok &= df["ok"].to_numpy() > 0.5
    if not ok.any():
        return None
    sub = df[ok]
    return sub.loc[sub[objective].idxmax()]
