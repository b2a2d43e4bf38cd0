"""The block-tridiagonal solver of the implicit step against a dense solve (numpy), values and
derivatives (its custom JVP reuses the factors; short strings take an unrolled tangent sweep)."""

import equinox as eqx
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


def test_normal_force_derivative_matches_the_plain_formula():
    """The normal force with its hand-formed tangent (jaxdrill.model.normal_force_at) equals
    normal_force(geometry(...)) in value and in derivative, in the depth, the tensions, the WOB
    and the pipe weight, and in the geometry table (the fallback path)."""
    from jaxdrill.examples import hebron_like
    from jaxdrill.model import geometry, normal_force, normal_force_at

    model = hebron_like(element_length=130.0)
    rng = np.random.default_rng(5)
    n = model.n
    u = jnp.asarray(rng.normal(scale=2.0, size=n))
    ten = jnp.asarray(rng.normal(scale=2e5, size=n))
    wob = jnp.asarray(4e4)
    block = jnp.asarray(3.0)

    def ours(u, ten, wob, weight, table):
        m = eqx.tree_at(lambda mm: (mm.weight, mm.geo_tangent), model, (weight, table))
        return normal_force_at(m, block, u, ten, wob)

    def plain(u, ten, wob, weight, table):
        m = eqx.tree_at(lambda mm: (mm.weight, mm.geo_tangent), model, (weight, table))
        return normal_force(m, geometry(m, block, u), ten, wob)

    args = (u, ten, wob, model.weight, model.geo_tangent)
    np.testing.assert_allclose(ours(*args), plain(*args), rtol=1e-12)
    for argnums in [(0, 1, 2, 3), (0, 1, 2, 3, 4)]:
        dirs = tuple(jnp.asarray(rng.normal(size=np.shape(args[i]))) * (
            1.0 if i in (0, 4) else 1e4) for i in argnums)

        def restrict(f):
            return lambda *a: f(*[a[argnums.index(i)] if i in argnums else args[i]
                                  for i in range(5)])

        _, t_ours = jax.jvp(restrict(ours), tuple(args[i] for i in argnums), dirs)
        _, t_ref = jax.jvp(restrict(plain), tuple(args[i] for i in argnums), dirs)
        np.testing.assert_allclose(t_ours, t_ref, rtol=1e-9, atol=1e-6)
    g = jax.grad(lambda u: jnp.sum(ours(u, *args[1:])))(u)
    g_ref = jax.grad(lambda u: jnp.sum(plain(u, *args[1:])))(u)
    np.testing.assert_allclose(g, g_ref, rtol=1e-9, atol=1e-9)
    # and a central difference in the depth (the geometry really varies with it)
    md = np.asarray(model.element_md(block, u))
    i = int(np.argmin(np.abs(md - 800.0)))  # in the build section (kick-off 500 m)
    assert 600.0 < md[i] < 1000.0
    e = jnp.zeros(n).at[i].set(1e-3)
    fd = (ours(u + e, *args[1:]) - ours(u - e, *args[1:])) / 2e-3
    _, t = jax.jvp(lambda u: ours(u, *args[1:]), (u,), (e / 1e-3,))
    np.testing.assert_allclose(t, fd, rtol=1e-5, atol=1e-6)
    # u enters only through the depth here (tensions held): the depth term is really tested
    assert abs(float(t[i])) > 1e-4 * float(ours(*args)[i])
