"""Cost of forward-mode tangents through the implicit step alone (no diffrax loop, no outputs):
a ``lax.scan`` of ``semi_implicit_step`` over the calibration benchmark's model and drive, timed
as a primal run and as ``jax.jacfwd`` with respect to the p free parameters (p tangents per
step). Used for the session-3 tangent work in experiments/calibration/RESULTS.md.

    python experiments/benchmarks/step_tangents.py            # p = 20, 20 s (2000 steps)
    python experiments/benchmarks/step_tangents.py --p 4
    python experiments/benchmarks/step_tangents.py --ablate contact_forces   # one ablation

Ablations (timing only, the derivatives are then wrong): ``--ablate F`` stops the derivative at
the output of the solver's F (normal_force_at, spring_elastic, node_from_springs,
contact_forces), so XLA drops the tangent work through it; ``--ablate block_solve`` replaces the
block solve's tangent substitution by a scaled copy of its right-hand side.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", ".."))

import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import jaxdrill  # noqa: E402,F401  (the XLA setting, before any JAX computation)
from calibration import dynamic as dyn  # noqa: E402
from jaxdrill import solver  # noqa: E402


def _best(f, *a, reps=3):
    jax.block_until_ready(f(*a))
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(f(*a))
        best = min(best, time.perf_counter() - t)
    return best


def _ablate(name):
    if name == "block_solve":
        @jax.custom_jvp
        def solve(diag, lower, upper, rhs):
            return solver._thomas(diag, lower.at[0].set(0.0), upper.at[-1].set(0.0), rhs)

        def jvp(primals, tangents):
            return solve(*primals), 1e-3 * solver._instantiate(tangents[3], primals[3])

        solve.defjvp(jvp, symbolic_zeros=True)
        solver.block_tridiagonal_solve = solve
        return
    f = getattr(solver, name)
    setattr(solver, name, lambda *a, **k: jax.lax.stop_gradient(f(*a, **k)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--p", type=int, default=20, choices=[4, 20])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds")
    ap.add_argument("--ablate", choices=["normal_force_at", "spring_elastic", "node_from_springs",
                                         "contact_forces", "block_solve"])
    a = ap.parse_args(argv)
    if a.ablate:
        _ablate(a.ablate)
    spec = importlib.util.spec_from_file_location("cb", os.path.join(HERE, "calibration.py"))
    cb = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cb)
    h = 1e-2
    k = int(round(a.duration / h))
    prob, ps, _ = cb.case(a.p, a.duration, h)
    z0 = jnp.asarray(ps.to_free(ps.initial()))
    b = prob.batch
    drive = jax.tree_util.tree_map(lambda x: x[0], b.drive)

    def run(z):
        model = ps.apply(prob.model, ps.to_natural(z))
        m = eqx.tree_at(lambda mm: mm.md_top0, model, b.bit0[0] - model.string_length)
        m, y0 = dyn.place_traced(m, b.hole0[0], b.wob0[0])

        def body(y, i):
            y1, _ = solver.semi_implicit_step(m, drive, i * h, (i + 1) * h, y)
            return y1, None

        return jax.lax.scan(body, y0, jnp.arange(k))[0].v

    t_p = _best(jax.jit(run), z0)
    t_j = _best(jax.jit(jax.jacfwd(run)), z0)
    print(f"{'ablation ' + a.ablate + ', ' if a.ablate else ''}"
          f"p = {a.p}, N = {prob.model.n}, {k} steps: primal {t_p / k * 1e6:.2f} µs/step, "
          f"jacfwd {t_j / k * 1e6:.2f} µs/step, tangents {(t_j - t_p) / k * 1e6:.2f} µs/step")


if __name__ == "__main__":
    main()
