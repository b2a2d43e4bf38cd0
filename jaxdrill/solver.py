"""The simulator's own diffrax solver: a semi-implicit scheme for stiff friction.

Why. Smoothed Coulomb friction is stiff: near zero sliding speed its slope is μ F_n / ε, so
explicit solvers take steps set by the regularisation width ε, not by the dynamics (a probe:
Tsit5 needed 55k steps for 120 s at N = 5 and 1.15M at N = 100). Dense implicit solvers
(Kvaerno5) pay a dense Newton solve that grows as N³. This scheme keeps the structure.

Scheme (one step of size h from t₀ with velocities x₀ = (v, ω) and positions q₀ = (u, φ)):
- positions by the trapezoidal rule: q₁ = q₀ + h (x₀ + x₁)/2 − Δq_td (exact top-drive travel);
- springs at the midpoint q_m = (q₀ + q₁)/2 (implicit midpoint: A-stable, no numerical damping
  of the conservative part, second order);
- dampers, friction, borehole drag and the bit law at the new velocities x₁ (backward Euler:
  L-stable on the stiff, dissipative part); the contact normal force is taken at the predicted
  midpoint positions (lagged, explicit).
This is M (x₁ − x₀) = h F(t₁, q_m(x₁), x₁). It is solved by Newton's method with the exact
Jacobian of every term except the lagged normal force. The Jacobian is block tridiagonal with
2x2 blocks (axial and torsional velocity of one element are coupled by the friction law; springs
and dampers couple neighbours), solved exactly by the block Thomas algorithm in a ``lax.scan``
(O(N), constant compile time). A Newton update that would reverse the sliding direction of a
component faster than the regularisation width lands it at zero instead: this keeps Newton out
of the well-known overshoot cycle of sign-like functions when an element sticks. If that guarded
iteration has not converged after half the iteration budget (a root far across zero: a motor
stalling, the stator backing off), Newton restarts from the old velocities without the guard.

The physics comes from :mod:`jaxdrill.forces` (the force balance, the same function the vector
field calls); this module owns the scheme, Newton and the linear algebra.

Extra unknowns. A few scalar unknowns that drive one spring's end
(:class:`jaxdrill.coupling.Extra`) are solved with the velocities by bordering the
block-tridiagonal system with k rows and columns: one block-Thomas sweep with k + 1 right-hand
sides, A Y = [−R, B], then the k x k Schur complement. The mud motor supplies its rotor speed
(:func:`jaxdrill.motor.step_extra`, re-solved exactly by bracketing for the current velocities
before each update); surface control (:mod:`jaxdrill.control`) supplies a dynamic top drive's
speed through :class:`jaxdrill.coupling.StepHooks`, which also give the block kinematics and
the surface state's update. Both come through the same interface.

The rock surface s is advanced afterwards with the exact solution of ds/dt = a (z_bit − s)
for z_bit linear over the step (stable for any h, and exact in steady drilling: DOC = ROP/RPS
holds at any step size); it only advances forwards (no cutting off bottom).

Newton's start. Each stage starts from the velocities extrapolated linearly to its end: the
first (and the first-order step) by the last step's secant slope, which the diffrax solver
carries as its state (:func:`velocity_slope`; zero after a jump), the second through the first
stage's end. The root is the same to Newton's tolerance; the start saves about a fifth of the
iterations (N = 249, 2.5 ms: 2.93 -> 2.35 per stage; experiments/benchmarks/README.md).

Error control: fixed steps (chosen by the convergence study in ``experiments/``); after the
last Newton iteration the update must be below ``rtol``/``atol``, otherwise the step reports
``RESULTS.nonlinear_max_steps_reached`` (the solve fails with that reason, never silently).

Derivatives. Newton's root x* has a custom JVP (:func:`_newton_root`): the tangent of one
more update x* − A⁻¹ R(x*) with x* and A held constant, the implicit-function one ẋ* = −A⁻¹ Ṙ.
Only a derivative program carries that update; a plain solve compiles and runs the Newton
loop alone. The linear solve has its own JVP (:func:`block_tridiagonal_solve`): the tangent
right-hand sides reuse the block factors, in a sweep that is unrolled for short strings. A
forward-mode Jacobian (``jax.jacfwd`` with ``diffrax.ForwardMode``, as the calibration uses)
pushes all its tangents through that one update per step; at N = 20 on a CPU, 20 tangents cost
about 0.9 of a residual run (experiments/benchmarks/calibration.py; the step alone:
experiments/benchmarks/step_tangents.py).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar, NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero

from . import forces, springs
from .coupling import DriveSample, Stage, prescribed_hooks, sample_drive, sample_stages

__all__ = ["SemiImplicit", "block_tridiagonal_solve", "semi_implicit_step"]


# strings of up to this many elements take the tangent substitution unrolled (straight-line
# code): a loop whose carry holds many tangents is not fused into one kernel on CPU, and its
# per-iteration overhead then dominates a forward-mode Jacobian
UNROLL_TANGENT_MAX_N = 64


def _factor_row(c_prev, d, lo, up):
    """One row of the block LU on scalars: S_i = D_i − diag(lo_i) C_{i−1}, and (S_i⁻¹,
    C_i = S_i⁻¹ diag(up_i)), each 2x2 as four row-major entries; ``d`` the four entries of D_i,
    ``lo``/``up`` the two of each off-diagonal block."""
    c00, c01, c10, c11 = c_prev
    (a00, a01, a10, a11), (l0, l1), (u0, u1) = d, lo, up
    s00, s01 = a00 - l0 * c00, a01 - l0 * c01
    s10, s11 = a10 - l1 * c10, a11 - l1 * c11
    det = s00 * s11 - s01 * s10
    i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
    return (i00, i01, i10, i11), (i00 * u0, i01 * u1, i10 * u0, i11 * u1)


def _factor(diag, lower, upper):
    """Block LU of the block-tridiagonal matrix: S_i⁻¹ (N, 4) and C_i = S_i⁻¹ U_i (N, 4), with
    S_i = D_i − L_i C_{i−1} (row-major 2x2 entries)."""

    def fwd(carry, row):
        d, lo, up = row
        sinv, c = _factor_row(carry, (d[0, 0], d[0, 1], d[1, 0], d[1, 1]), lo, up)
        return c, (jnp.stack(sinv), jnp.stack(c))

    z = jnp.zeros((), diag.dtype)
    _, (sinv, cs) = jax.lax.scan(fwd, (z, z, z, z), (diag, lower, upper))
    return sinv, cs


def _substitute(sinv, cs, lower, rhs, unroll=1):
    """Forward substitution y_i = S_i⁻¹ (b_i − L_i y_{i−1}), then back x_i = y_i − C_i x_{i+1};
    rhs (N, 2, ...). One array per carry and per output."""
    extra = rhs.ndim - 2

    def col(a):  # per-row coefficients (2,) against the rhs rows (2, ...)
        return a.reshape(a.shape + (1,) * extra)

    def fwd(y_prev, row):
        b, a, lo = row
        r = b - col(lo) * y_prev
        y = jnp.stack([a[0] * r[0] + a[1] * r[1], a[2] * r[0] + a[3] * r[1]])
        return y, y

    zr = jnp.zeros(rhs.shape[1:], rhs.dtype)
    _, ys = jax.lax.scan(fwd, zr, (rhs, sinv, lower), unroll=unroll)

    def bwd(x_next, row):
        y, c = row
        x = y - jnp.stack([c[0] * x_next[0] + c[1] * x_next[1],
                           c[2] * x_next[0] + c[3] * x_next[1]])
        return x, x

    _, xs = jax.lax.scan(bwd, zr, (ys, cs), reverse=True, unroll=unroll)
    return xs


def _matvec(diag, lower, upper, x):
    """The block-tridiagonal matrix times x (N, 2, ...)."""
    extra = x.ndim - 2
    lo = lower.reshape(lower.shape + (1,) * extra)
    up = upper.reshape(upper.shape + (1,) * extra)
    zero = jnp.zeros_like(x[:1])
    below = jnp.concatenate([zero, x[:-1]])
    above = jnp.concatenate([x[1:], zero])
    return jnp.einsum("nij,nj...->ni...", diag, x) + lo * below + up * above


@jax.custom_jvp
def block_tridiagonal_solve(diag, lower, upper, rhs):
    """Solve a block-tridiagonal system with 2x2 diagonal blocks and diagonal off-diagonal blocks.

    Row i reads ``diag[i] @ x[i] + lower[i] * x[i-1] + upper[i] * x[i+1] = rhs[i]``
    (``diag`` (N, 2, 2), ``lower``/``upper`` (N, 2), ``rhs`` (N, 2) or (N, 2, m) for m
    right-hand sides in one sweep; ``lower[0]`` and ``upper[-1]`` are ignored). Block Thomas
    algorithm, no pivoting: the Newton matrices here are block diagonally dominant (mass plus
    dissipation). The value comes from one fused factor-and-forward-substitution sweep and a
    back substitution (measured 11 % faster for a whole simulation than separate factor and
    substitution sweeps, with jaxdrill's XLA setting).

    Derivative: x' = A⁻¹ (b' − A' x), with the factors stored (S_i⁻¹, C_i) and the 2x2
    algebra written out element by element; for N up to ``UNROLL_TANGENT_MAX_N`` the tangent
    substitution is unrolled.
    """
    lower = lower.at[0].set(0.0)
    upper = upper.at[-1].set(0.0)
    return _thomas(diag, lower, upper, rhs)


# rows per iteration of the primal block-Thomas sweeps: two halve the loop's per-row overhead
# (N = 498: 15.3 -> 11.2 us a solve, in a throwaway timing; 3 and 4 were no faster)
THOMAS_UNROLL = 2


def _thomas(diag, lower, upper, rhs):
    """The primal solve: factorisation and forward substitution in one sweep, then back
    substitution. Written on scalar rows (each 2x2 entry its own (N,) array and carry): the
    loop body is then a few scalar operations per row."""

    def fwd(carry, row):  # carry: C_{i−1} (4 entries), y_{i−1} (2); row: D_i, L_i, U_i, b_i
        (i00, i01, i10, i11), c = _factor_row(carry[:4], row[:4], row[4:6], row[6:8])
        (l0, l1), (b0, b1), (p0, p1) = row[4:6], row[8:], carry[4:]
        r0, r1 = b0 - l0 * p0, b1 - l1 * p1  # y_i = S_i⁻¹ (b_i − L_i y_{i−1})
        out = c + (i00 * r0 + i01 * r1, i10 * r0 + i11 * r1)
        return out, out

    zb = jnp.zeros(rhs.shape[2:], rhs.dtype)
    z = jnp.zeros((), diag.dtype)
    rows = (diag[:, 0, 0], diag[:, 0, 1], diag[:, 1, 0], diag[:, 1, 1], lower[:, 0],
            lower[:, 1], upper[:, 0], upper[:, 1], rhs[:, 0], rhs[:, 1])
    _, (c00, c01, c10, c11, p0, p1) = jax.lax.scan(fwd, (z, z, z, z, zb, zb), rows,
                                                   unroll=THOMAS_UNROLL)

    def bwd(x_next, row):
        x0, x1 = x_next
        e00, e01, e10, e11, q0, q1 = row
        x = (q0 - e00 * x0 - e01 * x1, q1 - e10 * x0 - e11 * x1)
        return x, x

    _, (x0, x1) = jax.lax.scan(bwd, (zb, zb), (c00, c01, c10, c11, p0, p1), reverse=True,
                               unroll=THOMAS_UNROLL)
    return jnp.stack([x0, x1], axis=1)


def _block_tridiagonal_solve_jvp(primals, tangents):
    diag, lower, upper, rhs = primals
    d_diag, d_lower, d_upper, d_rhs = tangents
    lower = lower.at[0].set(0.0)
    upper = upper.at[-1].set(0.0)
    sinv, cs = _factor(diag, lower, upper)  # stored factors, shared by the tangents
    x = _substitute(sinv, cs, lower, rhs)
    b = _instantiate(d_rhs, rhs)
    if not all(isinstance(t, SymbolicZero) for t in (d_diag, d_lower, d_upper)):
        d_diag, d_lower, d_upper = (_instantiate(t, p) for t, p in zip(
            (d_diag, d_lower, d_upper), (diag, lower, upper)))
        b = b - _matvec(d_diag, d_lower.at[0].set(0.0), d_upper.at[-1].set(0.0), x)
    unroll = True if diag.shape[0] <= UNROLL_TANGENT_MAX_N else 1
    return x, _substitute(sinv, cs, lower, b, unroll=unroll)


def _instantiate(t, like):
    return jnp.zeros_like(like) if isinstance(t, SymbolicZero) else t


block_tridiagonal_solve.defjvp(_block_tridiagonal_solve_jvp, symbolic_zeros=True)


class System(NamedTuple):
    """The implicit equation of one step or stage: Newton's start (x0, z0) and the velocities
    it restarts from (``x_restart``), ``residual(x, z)`` -> (velocity residuals (N, 2), extra
    residuals (k,), spring torques), the Newton ``matrix(x)`` of the velocities,
    ``newton_update(x, z)`` -> (dx, dz), ``finish(x, z)`` -> (new state, new rock surface),
    and the extras' tolerances."""

    x0: jnp.ndarray
    x_restart: jnp.ndarray
    z0: jnp.ndarray
    residual: Callable
    matrix: Callable
    newton_update: Callable
    finish: Callable
    tols: list


class _Equation(NamedTuple):
    """M (x − x_hat) = alpha F(q(x), x) in the velocities x (N, 2) and extras z (k,), Newton
    started at ``x_start`` (restarted at ``x_restart``, see :func:`_newton_loop`): the
    positions ``positions(x)`` = q̂ + beta x (linear), the drive side at (block, v_block,
    w_top) and the extras' offsets, the rock surface ``surface`` (fixed, or a function
    s(u_bit, w_bit)), the lagged quantities ``lag``; ``bit_u_hat`` the bit element's q̂ (for
    the Newton matrix); ``finish(x, z)`` -> (state, rock surface)."""

    x_hat: jnp.ndarray
    x_start: jnp.ndarray
    x_restart: jnp.ndarray
    positions: Callable
    alpha: jnp.ndarray
    beta: jnp.ndarray
    bit_u_hat: jnp.ndarray
    block: jnp.ndarray
    v_block: jnp.ndarray
    w_top: jnp.ndarray
    extras: tuple
    surface: object
    lag: forces.Lagged
    finish: Callable


def _build(model, eq: _Equation) -> System:
    """The Newton system of one implicit equation (:class:`_Equation`): residual from
    :func:`jaxdrill.forces.net_forces`, the exact Newton matrix (spring chain's constant part
    plus :func:`jaxdrill.forces.local_jacobian`) bordered with the extras (one block-Thomas
    sweep with k + 1 right-hand sides, A Y = [−R, B], then the k x k Schur complement)."""
    extras = eq.extras
    n_ext = len(extras)
    alpha, beta = eq.alpha, eq.beta
    m, jz = model.mass, model.inertia
    ka, kt = model.k_axial, model.k_torsion
    ca_, ct_ = model.c_axial, model.c_torsion
    z0 = jnp.stack([jnp.asarray(e.z0, float) for e in extras]) if n_ext else jnp.zeros(0)
    x_hat = eq.x_hat
    positions = eq.positions

    def top(z):
        return forces.Top(eq.block, eq.v_block, eq.w_top, tuple(
            (e.spring, e.angle0 + e.angle_coef * z[i], z[i]) for i, e in enumerate(extras)))

    def surface(q, x):
        return eq.surface(q[0][-1], x[-1, 1]) if callable(eq.surface) else eq.surface

    def residual(x, z):
        q = positions(x)
        f = forces.net_forces(model, q, (x[:, 0], x[:, 1]), top(z), surface(q, x), eq.lag)
        v, w = x[:, 0], x[:, 1]
        # stacked as rows, then transposed: stacked as columns, XLA:CPU fuses the whole force
        # balance into one loop over the (N, 2) output that computes the shared terms (the
        # friction law's square root and exponential) per output entry, unvectorised: 2.3x
        # slower at N = 498 (32 vs 14 us)
        res = jnp.stack([m * (v - x_hat[:, 0]) - alpha * f.axial,
                         jz * (w - x_hat[:, 1]) - alpha * f.torsional]).T
        if not n_ext:
            return res, jnp.zeros(0), f.torque
        rz = jnp.stack([e.residual(z[i], f.torque[e.spring]) for i, e in enumerate(extras)])
        return res, rz, f.torque

    # constant parts of the Newton matrix: mass, springs (through the positions), dampers
    def nxt(a):
        return jnp.concatenate([a[1:], jnp.zeros(1)])

    diag_a = m + alpha * (beta * (ka + nxt(ka)) + ca_ + nxt(ca_))
    diag_t = jz + alpha * (beta * (kt + nxt(kt)) + ct_ + nxt(ct_))
    off_a = -alpha * (beta * ka + ca_)  # coupling of element i with i-1 (spring i)
    off_t = -alpha * (beta * kt + ct_)
    lower = jnp.stack([off_a, off_t], axis=-1)
    upper = jnp.concatenate([lower[1:], jnp.zeros((1, 2))], axis=0)
    base = jnp.zeros((model.n, 2, 2)).at[:, 0, 0].set(diag_a).at[:, 1, 1].set(diag_t)
    # the Newton matrix is a constant (its inputs are stopped: no tangent work through it); its
    # block diagonal from the elementwise local forces: one JVP per velocity component
    sg = jax.lax.stop_gradient
    m_c, lag_c, top_c, ub_c, beta_c = sg((model, eq.lag, top(z0), eq.bit_u_hat, beta))
    s_c = eq.surface if callable(eq.surface) else sg(eq.surface)

    def jac_local(xs):
        return forces.local_jacobian(m_c, xs, top_c, s_c, lag_c,
                                     lambda vb: ub_c + beta_c * vb)

    # bordering constants: columns ∂R/∂z (through spring s: ∂q_s/∂z = k_s c_z + c_s), the
    # pattern of the rows ∂r_z/∂x = ∂r_z/∂q_s ∂q_s/∂x (e_s = −∂q_s/∂ω_s = ∂q_s/∂ω_{s−1}), and
    # ∂q_s/∂z_k of the extras sharing a spring (for the corner ∂r_z/∂z)
    dq_dz = [kt[e.spring] * e.angle_coef + ct_[e.spring] for e in extras]
    col = jnp.zeros((model.n, 2, n_ext))
    row_pat = jnp.zeros((n_ext, model.n, 2))
    cross = jnp.zeros((n_ext, n_ext))
    for i, e in enumerate(extras):
        s, e_s = e.spring, kt[e.spring] * beta + ct_[e.spring]
        col = col.at[s, 1, i].add(-alpha * dq_dz[i])
        row_pat = row_pat.at[i, s, 1].add(-e_s)
        if s > 0:
            col = col.at[s - 1, 1, i].add(alpha * dq_dz[i])
            row_pat = row_pat.at[i, s - 1, 1].add(e_s)
        for k, f in enumerate(extras):
            if f.spring == s:
                cross = cross.at[i, k].add(dq_dz[k])
    col, row_pat, cross = sg(col), sg(row_pat), sg(cross)

    def matrix(x):
        """The Newton matrix of the velocities (diag (N, 2, 2), lower, upper (N, 2)), a
        constant: exact but for the lagged normal force and geometry."""
        return sg(base - alpha * jac_local(sg(x))), sg(lower), sg(upper)

    def newton_update(x, z_in):
        z = z_in
        for i, e in enumerate(extras):  # exact re-solve for the given velocities (motor)
            if e.resolve is not None:
                t_i = top(z.at[i].set(0.0))
                _, q0 = springs.spring_loads(model, *positions(x), x[:, 0], x[:, 1], t_i.v,
                                             t_i.w, t_i.offsets)
                z = z.at[i].set(e.resolve(q0[e.spring], dq_dz[i]))
        res, rz, q = residual(x, z)
        a, lo, up = matrix(x)
        if not n_ext:
            return block_tridiagonal_solve(a, lo, up, -res), z
        dr = [jax.grad(e.residual, argnums=(0, 1))(z[i], q[e.spring])
              for i, e in enumerate(extras)]
        dr_dz = sg(jnp.stack([d[0] for d in dr]))
        dr_dq = sg(jnp.stack([d[1] for d in dr]))
        row = dr_dq[:, None, None] * row_pat
        corner = jnp.diag(dr_dz) + dr_dq[:, None] * cross
        y = block_tridiagonal_solve(a, lo, up, jnp.concatenate([-res[..., None], col], -1))
        y_r, y_c = y[..., 0], y[..., 1:]
        schur = corner - jnp.einsum("inc,ncj->ij", row, y_c)
        g = -rz - jnp.einsum("inc,nc->i", row, y_r)
        dz = g / schur[0, 0] if n_ext == 1 else jnp.linalg.solve(schur, g)
        # dz returned as the change from the caller's z (re-solved extras included)
        return y_r - y_c @ dz, z + dz - z_in

    tols = [e.tol for e in extras]
    return System(eq.x_start, eq.x_restart, z0, residual, matrix, newton_update, eq.finish, tols)


def _system(model, drive, control, t0, t1, y0, ds: DriveSample, slope=0.0) -> System:
    """The implicit equation of one first-order step (:class:`System`, module docstring).
    ``ds``: the drive over the step; ``slope``: the velocities' rate for Newton's start
    (:func:`velocity_slope`; 0: start at the old velocities).

    x (N, 2) are the new velocities (v, ω); z (k,) the bordered extra unknowns
    (:class:`~jaxdrill.coupling.Extra`): those of the string (the mud motor's rotor speed,
    :func:`jaxdrill.forces.step_extras`) and those the surface hooks add (a dynamic top drive's
    speed, :mod:`jaxdrill.control`). The forces come from :func:`jaxdrill.forces.net_forces`;
    this function owns only the scheme."""
    hooks = (prescribed_hooks(ds, y0) if control is None
             else control.step_hooks(model, drive, t0, t1, y0, ds))
    ys = hooks.string
    h = t1 - t0
    b0, b1, bm, v_blk1 = hooks.block
    db, da = b1 - b0, ds.a1 - ds.a0
    own = forces.step_extras(model, ds, ys, h)
    n_own = len(own)

    # positions at the midpoint as functions of the unknown velocities
    def mid(x):
        u = ys.u + 0.25 * h * (ys.v + x[:, 0]) - 0.5 * db
        phi = ys.phi + 0.25 * h * (ys.w + x[:, 1]) - 0.5 * da
        return u, phi

    # lagged quantities (gravity, normal force, friction coefficients) at the predicted midpoint
    x0 = velocities(ys)
    u_p, _ = mid(x0)
    lag = forces.lagged(model, bm, u_p, ys.s, ys.v[-1], ys.w[-1], flow=ds.flow1)

    def finish(x, z):
        v1, w1 = x[:, 0], x[:, 1]
        u1 = ys.u + 0.5 * h * (ys.v + v1) - db
        phi1 = ys.phi + 0.5 * h * (ys.w + w1) - da
        y1 = forces.finish_step(model, ys, u1, phi1, v1, w1, z[:n_own], b0, b1, h)
        if hooks.finish is None:
            return y1, y1.s
        return hooks.finish(y1, x, z[n_own:]), y1.s

    u_hat_bit = ys.u[-1] + 0.25 * h * ys.v[-1] - 0.5 * db
    return _build(model, _Equation(x0, x0 + h * slope, x0, mid, h, 0.25 * h, u_hat_bit, bm,
                                   v_blk1, hooks.w_top, own + tuple(hooks.extras), ys.s, lag,
                                   finish))


# the two-stage SDIRK of Alexander (1977): L-stable, stiffly accurate, second order
GAMMA = 1.0 - 0.5 ** 0.5
KAPPA = (1.0 - GAMMA) / GAMMA  # second stage's hat: y₀ + KAPPA (Y₁ − y₀)


def _stage_system(model, drive, control, t0, y0, ds: DriveSample, stage: Stage,
                  slope=0.0) -> System:
    """The implicit equation of one stage of the second-order step (module docstring):
    M (x − x̂) = alpha F(t_j, q̂ + alpha x, x), positions absolute-to-the-drive by their hats
    (q̂ = q₀ + KAPPA alpha x₁ − drive travel to t_j at the second stage), the rock surface,
    the motor angle and the surface-control states advanced stage by stage by their providers
    (:func:`jaxdrill.forces.stage_surface`, :func:`jaxdrill.forces.stage_extras`,
    :func:`jaxdrill.control.stage_hooks`). ``ds``: the drive over [t₀, t_j]; ``slope``: the
    velocities' rate at the step's start for Newton's first-stage start."""
    hooks = (prescribed_hooks(ds, y0) if control is None
             else control.stage_hooks(model, drive, t0, y0, ds, stage))
    ys = hooks.string
    prev = stage.prev if control is None else stage.prev.string
    st = stage._replace(prev=prev)  # the string's stage (its own state at stage 1)
    b0, b_j, _, v_blk = hooks.block
    db, da = b_j - b0, ds.a1 - ds.a0
    alpha = stage.alpha
    x0 = velocities(ys)
    # (first stage: prev is y₀ and kappa 0, so the hats are y₀'s and the prediction x₀)
    x_pred = velocities(prev)
    x_hat = x0 + stage.kappa * (x_pred - x0)
    u_hat = ys.u + stage.kappa * alpha * prev.v - db
    phi_hat = ys.phi + stage.kappa * alpha * prev.w - da

    def positions(x):
        return u_hat + alpha * x[:, 0], phi_hat + alpha * x[:, 1]

    surface = forces.stage_surface(model, ys, st, b0, b_j)
    own = forces.stage_extras(model, ds, ys, st)
    n_own = len(own)
    # lagged quantities at the stage's predicted positions (velocities of the stage before)
    u_p, _ = positions(x_pred)
    lag = forces.lagged(model, b_j, u_p, surface(u_p[-1], x_pred[-1, 1]), x_pred[-1, 0],
                        x_pred[-1, 1], flow=ds.flow1)

    def finish(x, z):
        (u, phi), s = positions(x), surface(u_hat[-1] + alpha * x[-1, 0], x[-1, 1])
        y = forces.finish_stage(model, ys, st, u, phi, x[:, 0], x[:, 1], z[:n_own], s)
        if hooks.finish is None:
            return y, s
        return hooks.finish(y, x, z[n_own:]), s

    # Newton's start: the velocities extrapolated linearly to the stage's end, from the step's
    # start by the last step's slope at the first stage, through the first stage's end at the
    # second (the root is the same; the extrapolated start saves iterations)
    x_start = jnp.where(stage.first, x0 + stage.tau * slope,
                        x0 + (stage.tau / stage.prev_tau) * (x_pred - x0))
    return _build(model, _Equation(x_hat, x_start, x_pred, positions, alpha, alpha, u_hat[-1],
                                   b_j, v_blk, hooks.w_top, own + tuple(hooks.extras), surface,
                                   lag, finish))


def _newton_loop(build, args, max_iterations, rtol, atol):
    """Newton's method for the equation ``build(*args)`` (no derivatives): (x*, z*, err), err
    the last update in units of the tolerance."""
    x0, x_restart, z0, _, _, update, _, tols = build(*args)
    model = args[0]
    r = model.contact_radius
    guard = jnp.stack([model.v_reg * jnp.ones(model.n), model.v_reg / r], axis=-1)
    tol_a = jnp.stack([jnp.asarray(t[0], float) for t in tols]) if tols else jnp.zeros(0)
    tol_r = jnp.stack([jnp.asarray(t[1], float) for t in tols]) if tols else jnp.zeros(0)

    def err_of(x, dx, z, dz):
        scale = (atol + rtol * jnp.abs(x)).at[:, 1].multiply(1.0 / r)
        e = jnp.max(jnp.abs(dx) / scale)
        if not tols:
            return e
        return jnp.maximum(e, jnp.max(jnp.abs(dz) / (tol_a * atol + tol_r * rtol * jnp.abs(z))))

    # Stop rule: the last update below the tolerance, which leaves an error far below it
    # (about 1e-4 of it on tests/test_solver.py's stick-slip case). Stopping instead on the
    # error estimated from the rate of convergence, theta / (1 - theta) |dx| (Hairer and
    # Wanner), saves 17-22 % of the iterations but leaves errors up to the tolerance, which a
    # sensitive case amplifies: the bundled RIH scenario's bit velocity moved by 5e-3 of its
    # largest value (measured 2026-12-18; benchmarks README). Not adopted.
    # Newton with the sign guard first; if that has not converged after half the budget
    # (a true root far across zero, e.g. a stalling motor), restart without the guard from the
    # velocities before extrapolation (x_restart)
    switch = max_iterations // 2

    def cond(c):
        k, _, _, err = c
        return (k < max_iterations) & (err > 1.0)

    def body(c):
        k, x, z, err = c
        restart = (k == switch) & (err > 1.0)
        x = jnp.where(restart, x_restart, x)
        z = jnp.where(restart, z0, z)
        dx, dz = update(x, z)
        x_new = x + dx
        flip = (x * x_new < 0) & (jnp.abs(x) > guard) & (k < switch)
        x_new = jnp.where(flip, 0.0, x_new)
        return k + 1, x_new, z + dz, err_of(x_new, x_new - x, z + dz, dz)

    _, x_star, z_star, err = jax.lax.while_loop(cond, body, (0, x0, z0, jnp.inf))
    return x_star, z_star, err


@eqx.filter_custom_jvp
def _newton_root(args, *, build, max_iterations, rtol, atol):
    """The root (x*, z*, err) of ``build(*args)`` by :func:`_newton_loop`, with the
    implicit-function derivative as its JVP (:func:`_newton_root_jvp`)."""
    return _newton_loop(build, args, max_iterations, rtol, atol)


@_newton_root.def_jvp
def _newton_root_jvp(primals, tangents, *, build, max_iterations, rtol, atol):
    """ẋ* = −A⁻¹ Ṙ(x*): the tangent of one Newton update at the root with the root held fixed
    (the Newton matrix A is a constant of the update, and R(x*) ≈ 0). Only the derivative
    program carries this update; a plain solve compiles the Newton loop alone."""
    (args,), (t_args,) = primals, tangents
    x_star, z_star, err = _newton_loop(build, args, max_iterations, rtol, atol)

    def update(a):
        return build(*a).newton_update(x_star, z_star)

    _, (dx_t, dz_t) = eqx.filter_jvp(update, (args,), (t_args,))
    return (x_star, z_star, err), (dx_t, dz_t, jnp.zeros_like(err))


def _solve(build, args, max_iterations, rtol, atol):
    """The new state of the equation ``build(*args)``: Newton's root (derivatives by the
    implicit-function theorem, :func:`_newton_root`), then the step's finish. Returns
    (new state, err)."""
    x1, z1, err = _newton_root(args, build=build, max_iterations=max_iterations, rtol=rtol,
                               atol=atol)
    y1, s1 = build(*args).finish(x1, z1)
    finite = jnp.all(jnp.isfinite(x1)) & jnp.all(jnp.isfinite(z1)) & jnp.all(jnp.isfinite(s1))
    return y1, jnp.where(finite, err, jnp.inf)


def semi_implicit_step(model, drive, t0, t1, y0, max_iterations=30, rtol=1e-6, atol=1e-8,
                       control=None, *, order=2, slope=None):
    """One step of the scheme described in the module docstring (``control``: surface
    control, :mod:`jaxdrill.control`; y0 is then its ``ControlledState``; ``order`` 2: the
    two-stage SDIRK, 1: the first-order scheme). ``slope`` (N, 2): an estimate of the
    velocities' rate at t0 (the last step's, :func:`velocity_slope`), from which Newton starts
    at the velocities extrapolated to the (first) stage; None: zero. It changes only where
    Newton starts, not the root.

    Newton iterates in a ``lax.while_loop`` (no derivative flows through the iterations); the
    root's derivative is that of one more Newton update at the root with everything but the
    root differentiable. Since the Newton matrix is exact and treated as a constant, that is
    the implicit-function-theorem derivative −J⁻¹ ∂R/∂p of the solution, for forward and
    reverse mode alike (stage by stage: the second stage's derivative carries the first's).

    Returns (y1, err): ``err`` is the largest last Newton update in units of the tolerance
    (the step converged when err <= 1; inf when the state is not finite).
    """
    if slope is None:
        slope = jnp.zeros_like(velocities(y0, control))
    slope = jax.lax.stop_gradient(slope)
    if order == 1:
        ds = sample_drive(drive, t0, t1)
        return _solve(_system, (model, drive, control, t0, t1, y0, ds, slope), max_iterations,
                      rtol, atol)
    if order != 2:
        raise ValueError(f"SemiImplicit: order must be 1 or 2 (got {order!r})")
    h = t1 - t0
    tau1 = GAMMA * h
    # the two stages as one program run twice (half the compile time of two copies): what
    # differs between them is data (coupling.Stage)
    xs = (sample_stages(drive, t0, (t0 + tau1, t1)), jnp.stack([tau1, h]),
          jnp.array([0.0, KAPPA]), jnp.array([True, False]))

    def stage(carry, x):
        y_prev, err = carry
        ds, tau, kappa, first = x
        st = Stage(tau, GAMMA * h, kappa, prev=y_prev, prev_tau=tau1, first=first)
        y, e = _solve(_stage_system, (model, drive, control, t0, y0, ds, st, slope),
                      max_iterations, rtol, atol)
        return (y, jnp.maximum(err, e)), None

    (y1, err), _ = jax.lax.scan(stage, (y0, jnp.zeros(())), xs)
    return y1, err


def velocities(y, control=None):
    """The string's velocities (N, 2) = (v, ω) of a state (a ``ControlledState`` under surface
    control)."""
    ys = y if control is None else y.string
    return jnp.stack([ys.v, ys.w], axis=-1)


def velocity_slope(y0, y1, h, control=None):
    """The secant rate of the velocities over a step of length h from y0 to y1: the next
    step's Newton start (:func:`semi_implicit_step`), with no derivative through it."""
    return jax.lax.stop_gradient((velocities(y1, control) - velocities(y0, control)) / h)


# diffrax traces a solver's step three times for one solve (output structure, the checkpointed
# loop's body, the loop itself); as a nested compiled function its trace is made once and
# reused for the other two (JAX caches the jaxpr of a jitted function per argument signature)
_step_program = eqx.filter_jit(semi_implicit_step)


def _unpack(args):
    if not (isinstance(args, tuple) and len(args) == 3):
        raise TypeError("SemiImplicit: args must be (model, drive, control), control None for a "
                        "prescribed drive (jaxdrill.simulate passes them)")
    return args


class SemiImplicit(diffrax.AbstractSolver):
    """diffrax solver for :mod:`jaxdrill.model`: see the module docstring. ``order`` 2 (the
    default): the two-stage L-stable SDIRK; 1: the first-order scheme (implicit midpoint for
    the springs, backward Euler for the dissipative forces; one implicit solve per step).

    Use with ``diffrax.ConstantStepSize`` (or ``StepTo``) and ``args = (model, drive,
    control)``: ``control`` None for a prescribed drive, or a :class:`jaxdrill.control.Control`
    (its ``step_hooks``/``stage_hooks`` give the block kinematics, a dynamic top drive's speed
    as a bordered extra unknown, and the surface state's update). The term
    (``jaxdrill.forces.vector_field`` or ``jaxdrill.control.vector_field``) is used only for
    dense output of other solvers.
    """

    max_iterations: int = eqx.field(static=True, default=30)
    rtol: float = eqx.field(static=True, default=1e-6)
    atol: float = eqx.field(static=True, default=1e-8)
    scheme_order: int = eqx.field(static=True, default=2)

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.LocalLinearInterpolation

    def __init__(self, max_iterations: int = 30, rtol: float = 1e-6, atol: float = 1e-8,
                 order: int = 2):
        if order not in (1, 2):
            raise ValueError(f"SemiImplicit: order must be 1 or 2 (got {order!r})")
        self.max_iterations, self.rtol, self.atol = max_iterations, rtol, atol
        self.scheme_order = order

    def order(self, terms):
        return self.scheme_order

    def init(self, terms, t0, t1, y0, args):
        # the solver's state: the last step's velocity slope, Newton's start for the next step
        return jnp.zeros_like(velocities(y0, _unpack(args)[2]))

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        model, drive, control = _unpack(args)
        slope = jnp.where(made_jump, 0.0, solver_state)  # no slope across a jump
        y1, err = _step_program(model, drive, t0, t1, y0, self.max_iterations, self.rtol,
                                self.atol, control=control, order=self.scheme_order,
                                slope=slope)
        # a non-finite new state (err = inf) is its own result, not a Newton failure
        result = diffrax.RESULTS.where(
            jnp.isfinite(err), diffrax.RESULTS.where(err <= 1.0, diffrax.RESULTS.successful,
                                                     diffrax.RESULTS.nonlinear_max_steps_reached),
            diffrax.RESULTS.nonfinite)
        return (y1, None, dict(y0=y0, y1=y1), velocity_slope(y0, y1, t1 - t0, control),
                result)

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)
