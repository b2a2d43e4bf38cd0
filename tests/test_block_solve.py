"""The block-tridiagonal solver of the implicit step against a dense solve (numpy), values and
derivatives (its custom JVP reuses the factors; short strings take an unrolled tangent sweep)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdrill import solver
from jaxdrill.solver import block_tridiagonal_solve


def _system(n, seed):
    rng = np.random.default_rng(seed)
    diag = rng.normal(size=(n, 2, 2)) + 6.0 * np.eye(2)
    lower = rng.normal(size=(n, 2))
    upper = rng.normal(size=(n, 2))
    return diag, lower, upper


def _dense(diag, lower, upper):
    """The (2N, 2N) matrix of row i: diag[i] x_i + lower[i] * x_{i-1} + upper[i] * x_{i+1}."""
    n = diag.shape[0]
    a = jnp.zeros((2 * n, 2 * n))
    for i in range(n):
        a = a.at[2 * i:2 * i + 2, 2 * i:2 * i + 2].set(diag[i])
        if i > 0:
            a = a.at[2 * i + jnp.arange(2), 2 * (i - 1) + jnp.arange(2)].set(lower[i])
        if i < n - 1:
            a = a.at[2 * i + jnp.arange(2), 2 * (i + 1) + jnp.arange(2)].set(upper[i])
    return a


@pytest.mark.parametrize("n", [1, 2, 7, solver.UNROLL_TANGENT_MAX_N + 6])
@pytest.mark.parametrize("m", [None, 3])
def test_solution_matches_dense_solve(n, m):
    diag, lower, upper = _system(n, n)
    rhs = np.random.default_rng(1).normal(size=(n, 2) if m is None else (n, 2, m))
    x = block_tridiagonal_solve(jnp.asarray(diag), jnp.asarray(lower), jnp.asarray(upper),
                                jnp.asarray(rhs))
    a = np.asarray(_dense(diag, lower, upper))
    ref = np.linalg.solve(a, rhs.reshape(2 * n, -1)).reshape(rhs.shape)
    np.testing.assert_allclose(np.asarray(x), ref, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("n", [5, solver.UNROLL_TANGENT_MAX_N + 6])
def test_forward_and_reverse_derivatives_match_the_dense_solve(n):
    """Tangents in every argument (matrix entries included) and a reverse-mode gradient agree
    with differentiating the dense solve."""
    diag, lower, upper = (jnp.asarray(a) for a in _system(n, 3))
    rng = np.random.default_rng(4)
    rhs = jnp.asarray(rng.normal(size=(n, 2)))
    dirs = tuple(jnp.asarray(rng.normal(size=a.shape)) for a in (diag, lower, upper, rhs))

    def ours(d, lo, up, b):
        return block_tridiagonal_solve(d, lo, up, b)

    def dense(d, lo, up, b):
        return jnp.linalg.solve(_dense(d, lo, up), b.reshape(-1)).reshape(b.shape)

    x, dx = jax.jvp(ours, (diag, lower, upper, rhs), dirs)
    x_ref, dx_ref = jax.jvp(dense, (diag, lower, upper, rhs), dirs)
    np.testing.assert_allclose(x, x_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(dx, dx_ref, rtol=1e-9, atol=1e-11)
    w = jnp.asarray(rng.normal(size=(n, 2)))
    g = jax.grad(lambda *a: jnp.sum(w * ours(*a)), argnums=(0, 1, 2, 3))(
        diag, lower, upper, rhs)
    g_ref = jax.grad(lambda *a: jnp.sum(w * dense(*a)), argnums=(0, 1, 2, 3))(
        diag, lower, upper, rhs)
    for a, b_ in zip(g, g_ref):
        np.testing.assert_allclose(a, b_, rtol=1e-9, atol=1e-11)
    # batched tangents (what jax.jacfwd sends) agree too
    jac = jax.jacfwd(ours, argnums=3)(diag, lower, upper, rhs)
    jac_ref = jax.jacfwd(dense, argnums=3)(diag, lower, upper, rhs)
    np.testing.assert_allclose(jac, jac_ref, rtol=1e-9, atol=1e-11)
