"""The block-tridiagonal solver of the implicit step against a dense solve (numpy), values and
derivatives (its custom JVP reuses the factors; short strings take an unrolled tangent sweep)."""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import release_compiled_programs  # tests/ is on sys.path

import jaxdrill as jd
from jaxdrill import solver
from jaxdrill.solver import block_tridiagonal_solve


@pytest.fixture
def _release_after():
    """A test that compiles its own large program (a dense Jacobian of the step residual takes
    ~0.5 GB to compile) releases it at once, so a worker stays under 1.5 GB."""
    yield
    release_compiled_programs()


def _system(n, seed):
    rng = np.random.default_rng(seed)
    diag = rng.normal(size=(n, 2, 2)) + 6.0 * np.eye(2)
    lower = rng.normal(size=(n, 2))
    upper = rng.normal(size=(n, 2))
    return diag, lower, upper


def _dense(diag, lower, upper):
    """The (2N, 2N) matrix of row i: diag[i] x_i + lower[i] * x_{i-1} + upper[i] * x_{i+1}
    (entry [2i + r, 2j + c] is a[i, r, j, c]; three scatters, differentiable)."""
    n = diag.shape[0]
    i, k = jnp.arange(n), jnp.arange(2)[None, :]
    below, above = i[1:, None], i[:-1, None]
    a = jnp.zeros((n, 2, n, 2), jnp.result_type(diag, lower, upper))
    a = a.at[i, :, i, :].set(diag)
    a = a.at[below, k, below - 1, k].set(lower[1:])
    a = a.at[above, k, above + 1, k].set(upper[:-1])
    return a.reshape(2 * n, 2 * n)


@pytest.mark.parametrize("n", [1, 2, 7, solver.UNROLL_TANGENT_MAX_N + 6])
@pytest.mark.parametrize("m", [None, 3])
def test_solution_matches_dense_solve(n, m):
    diag, lower, upper = _system(n, n)
    rhs = np.random.default_rng(1).normal(size=(n, 2) if m is None else (n, 2, m))
    x = jax.jit(block_tridiagonal_solve)(jnp.asarray(diag), jnp.asarray(lower),
                                         jnp.asarray(upper), jnp.asarray(rhs))
    a = np.asarray(jax.jit(_dense)(diag, lower, upper))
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

    w = jnp.asarray(rng.normal(size=(n, 2)))

    @functools.partial(jax.jit, static_argnums=0)  # one program (op by op: twice as long)
    def transforms(f, args, dirs, w):
        return (jax.jvp(f, args, dirs),
                jax.grad(lambda *a: jnp.sum(w * f(*a)), argnums=(0, 1, 2, 3))(*args),
                jax.jacfwd(f, argnums=3)(*args))  # batched tangents (what jax.jacfwd sends)

    args = (diag, lower, upper, rhs)
    ((x, dx), g, jac), ((x_ref, dx_ref), g_ref, jac_ref) = (
        transforms(f, args, dirs, w) for f in (ours, dense))
    np.testing.assert_allclose(x, x_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(dx, dx_ref, rtol=1e-9, atol=1e-11)
    for a, b_ in zip(g, g_ref):
        np.testing.assert_allclose(a, b_, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(jac, jac_ref, rtol=1e-9, atol=1e-11)


def test_normal_force_derivative_matches_the_plain_formula():
    """The normal force with its hand-formed tangent (jaxdrill.contact.normal_force_and_cos_inc)
    equals the plain soft-string law on geometry(...) in value and in derivative, in the depth,
    the tensions, the WOB and the pipe weight, and in the geometry table (the fallback path);
    so does the cosine of the inclination it returns for gravity, against the model's tangent
    at the element centres."""
    from jaxdrill.contact import (
        geometry,
        mean_tension,
        normal_force_and_cos_inc,
        soft_string_normal_force,
    )
    from jaxdrill.examples import hebron_like

    model = hebron_like(element_length=130.0)
    rng = np.random.default_rng(5)
    n = model.n
    u = jnp.asarray(rng.normal(scale=2.0, size=n))
    ten = jnp.asarray(rng.normal(scale=2e5, size=n))
    wob = jnp.asarray(4e4)
    block = jnp.asarray(3.0)

    def ours(u, ten, wob, weight, table):
        m = eqx.tree_at(lambda mm: (mm.weight, mm.geo_tangent), model, (weight, table))
        return normal_force_and_cos_inc(m, block, u, ten, wob)

    def plain(u, ten, wob, weight, table):
        m = eqx.tree_at(lambda mm: (mm.weight, mm.geo_tangent), model, (weight, table))
        geo = geometry(m, block, u)
        return (soft_string_normal_force(mean_tension(ten, wob), geo.dtangent,
                                         m.weight[:, None] * geo.glat),
                m.tangent(m.element_md(block, u))[:, 2])

    ours, plain = jax.jit(ours), jax.jit(plain)  # op by op took 10 s
    args = (u, ten, wob, model.weight, model.geo_tangent)
    for a, b in zip(ours(*args), plain(*args)):
        np.testing.assert_allclose(a, b, rtol=1e-12)
    assert float(jnp.max(jnp.abs(jnp.diff(plain(*args)[1])))) > 1e-3  # a curved well
    for argnums in [(0, 1, 2, 3), (0, 1, 2, 3, 4)]:
        dirs = tuple(jnp.asarray(rng.normal(size=np.shape(args[i]))) * (
            1.0 if i in (0, 4) else 1e4) for i in argnums)

        def restrict(f):
            return lambda *a: f(*[a[argnums.index(i)] if i in argnums else args[i]
                                  for i in range(5)])

        _, t_ours = jax.jvp(restrict(ours), tuple(args[i] for i in argnums), dirs)
        _, t_ref = jax.jvp(restrict(plain), tuple(args[i] for i in argnums), dirs)
        np.testing.assert_allclose(t_ours[0], t_ref[0], rtol=1e-9, atol=1e-6)
        np.testing.assert_allclose(t_ours[1], t_ref[1], rtol=1e-9, atol=1e-15)
        assert float(jnp.max(jnp.abs(t_ref[1]))) > 1e-6  # the depth moves cos I
    def scalar(f):  # both outputs, cos I weighted like a weight in N
        return lambda u: jnp.sum(f(u, *args[1:])[0]) + 1e5 * jnp.sum(f(u, *args[1:])[1])

    g, g_ref = jax.grad(scalar(ours))(u), jax.grad(scalar(plain))(u)
    np.testing.assert_allclose(g, g_ref, rtol=1e-9, atol=1e-9)
    # and a central difference in the depth (the geometry really varies with it)
    md = np.asarray(model.element_md(block, u))
    i = int(np.argmin(np.abs(md - 800.0)))  # in the build section (kick-off 500 m)
    assert 600.0 < md[i] < 1000.0
    e = jnp.zeros(n).at[i].set(1e-3)
    fd = (ours(u + e, *args[1:])[0] - ours(u - e, *args[1:])[0]) / 2e-3
    _, (t, _) = jax.jvp(lambda u: ours(u, *args[1:]), (u,), (e / 1e-3,))
    np.testing.assert_allclose(t, fd, rtol=1e-5, atol=1e-6)
    # u enters only through the depth here (tensions held): the depth term is really tested
    assert abs(float(t[i])) > 1e-4 * float(ours(*args)[0][i])


@pytest.mark.parametrize("on_bottom, fluid", [
    pytest.param(True, False, marks=pytest.mark.slow),  # (the fast tier: on bottom with fluid)
    (False, False), (True, True)])
@pytest.mark.usefixtures("_release_after")
def test_newton_matrix_is_the_dense_jacobian_of_the_step_residual(on_bottom, fluid):
    """The implicit step's block-tridiagonal Newton matrix (the spring chain's constant part plus
    jaxdrill.forces.local_jacobian) equals jax.jacfwd of the step's residual (the force balance
    jaxdrill.forces.net_forces) at a random sliding state, drilling and off bottom, and with the
    fluid drag on (a power-law mud, pumps on: the drag depends nonlinearly on each element's own
    velocity): the solver's "exact Jacobian" claim, and the check that a force added to
    net_forces is also in local_jacobian. (The lagged normal force is held in both, so the match
    is to roundoff.)"""
    from jaxdrill.coupling import sample_drive
    from jaxdrill.examples import hebron_like
    from jaxdrill.hydraulics import Hydraulics
    from jaxdrill.rheology import Fluid
    from jaxdrill.solver import _system

    kw = {}
    if fluid:
        kw = dict(hydraulics=Hydraulics.single(Fluid.power_law(0.6, 0.65, 1350.0), 6e-4))
    model, y0 = jd.place(hebron_like(n_dp=3, **kw), hole_depth=None if on_bottom else 2700.0)
    rng = np.random.default_rng(3)
    y0 = y0._replace(v=jnp.asarray(rng.normal(0, 0.01, model.n)),
                     w=jnp.asarray(rng.normal(8.0, 3.0, model.n)).at[1].set(1e-4))
    if on_bottom:  # the bit 2 mm into the rock
        y0 = y0._replace(s=model.bit_depth(0.0, y0.u) - 2e-3)
    drive = jd.drive_from_phases([jd.Phase("drill", 10.0, 0.01, 12.0,
                                           flow=0.05 if fluid else 0.0)])
    t0, t1 = jnp.asarray(1.0), jnp.asarray(1.005)
    h_step = 0.005
    noise = jnp.asarray(rng.normal(0, 1e-3, (model.n, 2)))

    @eqx.filter_jit  # one program (op by op, the Jacobian took ~10 s)
    def jacobians(model, drive, y0):
        sys_ = _system(model, drive, None, t0, t1, y0, sample_drive(drive, t0, t1))
        x = sys_.x0 + noise
        dense = jax.jacfwd(lambda xx: sys_.residual(xx.reshape(-1, 2), sys_.z0)[0].ravel())(
            x.ravel())
        return x, dense, sys_.matrix(x)

    x, dense, (diag, lower, upper) = jacobians(model, drive, y0)
    n = model.n
    full = np.asarray(_dense(diag, lower, upper))
    scale = np.max(np.abs(dense), axis=1, keepdims=True)
    np.testing.assert_allclose(full / scale, np.asarray(dense) / scale, atol=1e-12)
    if fluid:  # the drag's own diagonal is really in the matrix (far above the tolerance)
        from jaxdrill import forces

        lag = forces.lagged(model, 0.0, y0.u, y0.s, 0.0, 0.0, 0.05)
        _, dd = jax.jvp(lambda v: forces.fluid_drag(model, lag, v), (x[:, 0],),
                        (jnp.ones(n),))
        assert np.all(np.asarray(-h_step * dd) > 1e-6 * np.asarray(scale[::2, 0]))
