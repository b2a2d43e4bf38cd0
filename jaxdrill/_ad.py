"""Derivative helpers for the implicit step.

:func:`elementwise_jvp` gives an elementwise law (output k depends on the inputs at k only,
scalars broadcast) a JVP formed from its per-element partial derivatives: the partials are
computed once from the primal values, and each tangent then costs one multiply-add per input.
JAX's own JVP of such a law is correct, but with many tangents at once (``jax.jacfwd`` of a
calibration residual) XLA on CPU was measured to spend about twice the rest of the tangent work
on it (a 20-element string, 20 tangents per step: 16.0 µs of tangent work per step with JAX's
JVP of the contact law, 7.3 µs with this rule; ``experiments/benchmarks/step_tangents.py``,
experiments/calibration/RESULTS.md).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero

__all__ = ["elementwise_jvp"]


def elementwise_jvp(f):
    """Wrap ``f(*arrays) -> tuple of arrays``, elementwise with broadcasting, in a custom JVP
    ``out_j' = Σ_i ∂f_j/∂x_i ⊙ x_i'`` (inputs without a tangent are skipped). Reverse mode,
    ``vmap`` and higher derivatives work through it (the partials are themselves JAX
    derivatives of ``f``)."""

    fj = jax.custom_jvp(f)

    def rule(primals, tangents):
        out = f(*primals)
        live = [i for i, t in enumerate(tangents) if not isinstance(t, SymbolicZero)]
        shape = jnp.broadcast_shapes(*[jnp.shape(p) for p in primals])
        full = [jnp.broadcast_to(jnp.asarray(p, float), shape) for p in primals]

        def partials(i):  # ∂f_j/∂x_i per element: elementwise, so a JVP with all ones
            def fi(x):
                return f(*full[:i], x, *full[i + 1:])

            return jax.jvp(fi, (full[i],), (jnp.ones(shape),))[1]

        cols = [partials(i) for i in live]
        t_out = []
        for j, o in enumerate(out):
            acc = jnp.zeros(jnp.shape(o))
            for c, i in zip(cols, live):
                acc = acc + c[j] * tangents[i]
            t_out.append(acc)
        return out, tuple(t_out)

    fj.defjvp(rule, symbolic_zeros=True)

    @functools.wraps(f)
    def wrapped(*args):
        return fj(*args)

    return wrapped
