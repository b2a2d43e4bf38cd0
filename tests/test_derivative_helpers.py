"""Helpers that make tangents cheap, against plain JAX on the same formulas: elementwise_jvp
(the contact law's JVP from per-element partials; the contact forces also against central
differences) and interp_profile (the rock-property lookup) against jnp.interp."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdrill._ad import elementwise_jvp
from jaxdrill.bit import interp_profile
from jaxdrill.contact import contact_forces, geometry
from jaxdrill.examples import hebron_like
from jaxdrill.model import place


def law(v, w, fn, mu, eps):
    speed = jnp.sqrt(v * v + w * w + eps * eps)
    s = mu * (1.0 + jnp.exp(-speed)) * fn / speed
    return -s * v, -s * w + jnp.tanh(v) * eps


fast = elementwise_jvp(law)
rng = np.random.default_rng(3)
ARGS = (jnp.asarray(rng.normal(size=7)), jnp.asarray(rng.normal(size=7)),
        jnp.asarray(rng.uniform(1e3, 5e3, 7)), jnp.asarray(rng.uniform(0.1, 0.4, 7)),
        jnp.asarray(0.05))  # the last one a broadcast scalar


def _flat(f):
    return lambda *a: jnp.concatenate(f(*a))


@pytest.mark.parametrize("argnums", [(0,), (2, 3), (0, 1, 2, 3, 4), (4,)])
def test_jacfwd_jacrev_and_values_match_plain_autodiff(argnums):
    for a, b in zip(jax.jit(fast)(*ARGS), jax.jit(law)(*ARGS)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    for mode in (jax.jacfwd, jax.jacrev):  # compiled (op by op each check took seconds)
        got = jax.jit(mode(_flat(fast), argnums=argnums))(*ARGS)
        want = jax.jit(mode(_flat(law), argnums=argnums))(*ARGS)
        for g, w_ in zip(got, want):
            np.testing.assert_allclose(np.asarray(g), np.asarray(w_), rtol=1e-12, atol=1e-12)


def test_second_derivative_and_vmap():
    def loss(f):
        return lambda x: jnp.sum(f(x, *ARGS[1:])[0] ** 2)

    np.testing.assert_allclose(np.asarray(jax.jit(jax.hessian(loss(fast)))(ARGS[0])),
                               np.asarray(jax.jit(jax.hessian(loss(law)))(ARGS[0])),
                               rtol=1e-10)
    batch = jnp.stack([ARGS[0], 2 * ARGS[0]])
    got = jax.jit(jax.vmap(jax.grad(loss(fast))))(batch)
    want = jax.jit(jax.vmap(jax.grad(loss(law))))(batch)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-10,
                               atol=1e-12 * float(jnp.max(jnp.abs(want))))


def test_contact_forces_derivative_matches_central_difference():
    model, y0 = place(hebron_like(), hole_depth=2600.0)
    geo = geometry(model, 0.0, y0.u)
    fn = jnp.linspace(2e3, 8e3, model.n)
    v = jnp.linspace(-0.05, 0.05, model.n)
    w = jnp.linspace(0.5, 3.0, model.n)

    @jax.jit  # one program (op by op: ~4 s)
    def f(s):  # along a direction in (fn, v, w, mu_k)
        g = geo._replace(mu_k=geo.mu_k * (1 + 0.1 * s))
        return jnp.concatenate(contact_forces(model, g, fn * (1 + 0.2 * s), v + 0.01 * s,
                                              w * (1 - 0.1 * s)))

    h = 1e-5
    fd = (f(h) - f(-h)) / (2 * h)
    ad = jax.jvp(f, (0.0,), (1.0,))[1]
    np.testing.assert_allclose(np.asarray(ad), np.asarray(fd), rtol=1e-6,
                               atol=1e-6 * float(jnp.max(jnp.abs(fd))))


@pytest.mark.parametrize("knots", [[0.0, 1000.0, 1500.0, 2600.0], [0.0, 1000.0, 1000.0, 2600.0],
                                   [500.0, 2000.0]])
def test_interp_profile_matches_jnp_interp_in_value_and_derivative(knots):
    xp = jnp.asarray(knots)
    fp = jnp.asarray(np.linspace(2.0, 5.0, len(knots)) ** 2)
    gp = jnp.asarray(np.linspace(7.0, 1.0, len(knots)))
    x = jnp.asarray(np.r_[np.linspace(-200.0, 3000.0, 41), knots])  # outside, inside, at knots
    ours, plain = jax.jit(interp_profile), jax.jit(jnp.interp)  # (op by op: ~6 s a case)
    for v in (fp, gp):  # rounding apart
        np.testing.assert_allclose(np.asarray(ours(x, xp, v)), np.asarray(plain(x, xp, v)),
                                   rtol=1e-14)
    off = x[~np.isin(np.asarray(x), knots)]  # derivatives away from the kinks
    for arg in (0, 2):
        got = jax.jit(jax.jacfwd(interp_profile, argnums=arg))(off, xp, fp)
        want = jax.jit(jax.jacfwd(jnp.interp, argnums=arg))(off, xp, fp)
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-12, atol=1e-15)
    g = jax.jit(jax.grad(lambda f: jnp.sum(interp_profile(off, xp, f) ** 2)))(fp)
    np.testing.assert_allclose(np.asarray(g), np.asarray(jax.jit(
        jax.grad(lambda f: jnp.sum(jnp.interp(off, xp, f) ** 2)))(fp)), rtol=1e-12)
