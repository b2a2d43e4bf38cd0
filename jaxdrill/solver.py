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

The rock surface s is advanced afterwards with the exact solution of ds/dt = a (z_bit − s)
for z_bit linear over the step (stable for any h, and exact in steady drilling: DOC = ROP/RPS
holds at any step size); it only advances forwards (no cutting off bottom).

Error control: fixed steps (chosen by the convergence study in ``experiments/``); after the
last Newton iteration the update must be below ``rtol``/``atol``, otherwise the step reports
``RESULTS.nonlinear_max_steps_reached`` (the solve fails with that reason, never silently).
"""

from __future__ import annotations

from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from .friction import contact_friction, smooth_relu
from .model import (
    State,
    bit_forces,
    contact_forces,
    flow_at,
    geometry,
    motor_state,
    node_from_springs,
    normal_force,
    spring_damping,
    spring_elastic,
)
from .motor import rotor_speed, solve_motor_speed

__all__ = ["SemiImplicit", "block_tridiagonal_solve", "semi_implicit_step"]


def _inv2(a):
    det = a[..., 0, 0] * a[..., 1, 1] - a[..., 0, 1] * a[..., 1, 0]
    adj = jnp.stack([jnp.stack([a[..., 1, 1], -a[..., 0, 1]], -1),
                     jnp.stack([-a[..., 1, 0], a[..., 0, 0]], -1)], -2)
    return adj / det[..., None, None]


def block_tridiagonal_solve(diag, lower, upper, rhs):
    """Solve a block-tridiagonal system with 2x2 diagonal blocks and diagonal off-diagonal blocks.

    Row i reads ``diag[i] @ x[i] + lower[i] * x[i-1] + upper[i] * x[i+1] = rhs[i]``
    (``diag`` (N, 2, 2), ``lower``/``upper``/``rhs`` (N, 2); ``lower[0]`` and ``upper[-1]``
    are ignored). Block Thomas algorithm, no pivoting: the Newton matrices here are block
    diagonally dominant (mass plus dissipation).
    """
    eye = jnp.eye(2)

    def fwd(carry, row):
        cp_prev, dp_prev = carry
        d, lo, up, b = row
        s = d - lo[:, None] * cp_prev
        s_inv = _inv2(s)
        cp = s_inv * up[None, :]  # S⁻¹ diag(up)
        dp = s_inv @ (b - lo * dp_prev)
        return (cp, dp), (cp, dp)

    lower = lower.at[0].set(0.0)
    upper = upper.at[-1].set(0.0)
    _, (cps, dps) = jax.lax.scan(fwd, (0.0 * eye, jnp.zeros(2)), (diag, lower, upper, rhs))

    def bwd(x_next, row):
        cp, dp = row
        x = dp - cp @ x_next
        return x, x

    _, xs = jax.lax.scan(bwd, jnp.zeros(2), (cps, dps), reverse=True)
    return xs


def _system(model, drive, t0, t1, y0: State):
    """The implicit equation of one step: (x0, wm0, newton_update(x, wm), finish(x, wm)).

    x (N, 2) are the new velocities (v, ω); wm is the mud motor's rotor speed relative to the
    stator over the step (a scalar; unused without a motor). The motor angle advances by the
    implicit midpoint rule, θ₁ = θ₀ + h ω_m with ω_m = ω_r(Q, T(θ_mid)), T the spring torque below
    the stator: one bordered row and column on the block-tridiagonal system, solved with two
    block-Thomas solves (Sherman-Morrison style bordering)."""
    h = t1 - t0
    b0, b1 = drive.block_displacement(t0), drive.block_displacement(t1)
    a0, a1 = drive.rotation(t0), drive.rotation(t1)
    bm = drive.block_displacement(0.5 * (t0 + t1))
    v_td1, w_td1 = drive.block_velocity(t1), drive.rotary_speed(t1)
    db, da = b1 - b0, a1 - a0
    m, jz = model.mass, model.inertia
    has_motor = model.motor is not None
    flow1 = flow_at(drive, t1)

    # positions at the midpoint as functions of the unknown velocities
    def mid(x):
        u = y0.u + 0.25 * h * (y0.v + x[:, 0]) - 0.5 * db
        phi = y0.phi + 0.25 * h * (y0.w + x[:, 1]) - 0.5 * da
        return u, phi

    def theta_mid(wm):
        return y0.motor + 0.5 * h * wm if has_motor else None

    # lagged quantities at the predicted midpoint: geometry, normal force
    x0 = jnp.stack([y0.v, y0.w], axis=-1)
    # initial motor speed: the motor law at the start of the step (not 0: a Newton start far
    # from the root makes the bit's friction-like TOB law flip sign)
    wm0 = motor_state(model, drive, t0, y0)[0] if has_motor else jnp.zeros(())
    u_p, phi_p = mid(x0)
    geo = geometry(model, bm, u_p)
    t_el_p, _ = spring_elastic(model, u_p, phi_p)
    xb_p = model.bit_depth(bm, u_p)
    _, _, d_p, k_wob_p = bit_forces(model, y0.s, xb_p, y0.v[-1], y0.w[-1])
    fn = normal_force(model, geo, t_el_p, k_wob_p * d_p)
    gravity = model.weight * geo.cos_inc

    def bit(vb, wb):  # bit reaction, through the midpoint bit depth
        ub = y0.u[-1] + 0.25 * h * (y0.v[-1] + vb) - 0.5 * db
        xb = model.md_top0 + bm + model.string_length + ub
        wob, tob, _, _ = bit_forces(model, y0.s, xb, vb, wb)
        return -wob, -tob

    def residual(x, wm):
        u, phi = mid(x)
        v, w = x[:, 0], x[:, 1]
        t_el, q_el = spring_elastic(model, u, phi, theta_mid(wm))
        t_d, q_d = spring_damping(model, v, w, v_td1, w_td1, wm if has_motor else None)
        fa, fq = node_from_springs(t_el + t_d, q_el + q_d)
        ca, cq = contact_forces(model, geo, fn, v, w)
        ba, bq = bit(v[-1], w[-1])
        fa = (fa + gravity + ca).at[-1].add(ba)
        fq = (fq + cq).at[-1].add(bq)
        res = jnp.stack([m * (v - y0.v) - h * fa, jz * (w - y0.w) - h * fq], axis=-1)
        if not has_motor:
            return res, jnp.zeros(()), jnp.zeros(())
        t_motor = q_el[model.motor.index] + q_d[model.motor.index]
        return res, wm - rotor_speed(flow1, t_motor, model.motor), t_motor

    # constant parts of the Newton matrix: mass, springs (through the midpoint), dampers
    ka, kt = model.k_axial, model.k_torsion
    ca_, ct_ = model.c_axial, model.c_torsion

    def nxt(a):
        return jnp.concatenate([a[1:], jnp.zeros(1)])

    diag_a = m + h * (0.25 * h * (ka + nxt(ka)) + ca_ + nxt(ca_))
    diag_t = jz + h * (0.25 * h * (kt + nxt(kt)) + ct_ + nxt(ct_))
    off_a = -h * (0.25 * h * ka + ca_)  # coupling of element i with i-1 (spring i)
    off_t = -h * (0.25 * h * kt + ct_)
    lower = jnp.stack([off_a, off_t], axis=-1)
    upper = jnp.concatenate([lower[1:], jnp.zeros((1, 2))], axis=0)
    base = jnp.zeros((model.n, 2, 2)).at[:, 0, 0].set(diag_a).at[:, 1, 1].set(diag_t)
    jac_local = jax.vmap(jax.jacfwd(lambda v, w, i: jnp.stack(
        contact_forces_one(model, geo, fn, v, w, i)), argnums=(0, 1)))
    jac_bit = jax.jacfwd(lambda vb, wb: jnp.stack(bit(vb, wb)), argnums=(0, 1))
    idx = jnp.arange(model.n)
    sg = jax.lax.stop_gradient

    def motor_speed(x):
        """ω_m solving ω = ω_r(Q, T0 + a ω) exactly for the given velocities x (see
        ``jaxdrill.motor.solve_motor_speed``)."""
        j = model.motor.index
        u, phi = mid(x)
        _, q_el = spring_elastic(model, u, phi, theta_mid(0.0))
        _, q_d = spring_damping(model, x[:, 0], x[:, 1], v_td1, w_td1, 0.0)
        return solve_motor_speed(model.motor, flow1, q_el[j] + q_d[j],
                                 kt[j] * 0.5 * h + ct_[j])

    def newton_update(x, wm_in):
        wm = motor_speed(x) if has_motor else wm_in
        res, r_m, t_motor = residual(x, wm)
        jl = jac_local(x[:, 0], x[:, 1], idx)
        jloc = jnp.stack([jl[0], jl[1]], axis=-1)  # (N, force, velocity)
        jloc = jloc.at[-1].add(jnp.stack(jac_bit(x[-1, 0], x[-1, 1]), axis=-1))
        a, lo, up = sg(base - h * jloc), sg(lower), sg(upper)
        if not has_motor:
            return block_tridiagonal_solve(a, lo, up, -res), jnp.zeros(())
        j = model.motor.index
        fp = sg(jax.grad(rotor_speed, argnums=1)(flow1, t_motor, model.motor))  # dω_r/dT
        dt_dwm = sg(kt[j] * 0.5 * h + ct_[j])  # ∂T/∂ω_m
        e = sg(kt[j] * 0.25 * h + ct_[j])  # −∂T/∂ω_j = ∂T/∂ω_{j-1}
        col = jnp.zeros((model.n, 2)).at[j, 1].add(-h * dt_dwm).at[j - 1, 1].add(h * dt_dwm)
        row = jnp.zeros((model.n, 2)).at[j, 1].add(fp * e).at[j - 1, 1].add(-fp * e)
        corner = 1.0 - fp * dt_dwm
        y1 = block_tridiagonal_solve(a, lo, up, -res)
        y2 = block_tridiagonal_solve(a, lo, up, col)
        dwm = (-r_m - jnp.sum(row * y1)) / (corner - jnp.sum(row * y2))
        # returned as the change from the caller's wm (the motor speed is re-solved each time)
        return y1 - y2 * dwm, wm + dwm - wm_in

    def finish(x, wm):
        v1, w1 = x[:, 0], x[:, 1]
        u1 = y0.u + 0.5 * h * (y0.v + v1) - db
        phi1 = y0.phi + 0.5 * h * (y0.w + w1) - da
        xb0 = model.md_top0 + b0 + model.string_length + y0.u[-1]
        xb1 = model.md_top0 + b1 + model.string_length + u1[-1]
        rate = model.n_blades * smooth_relu(w1[-1], model.omega_width) / (2 * jnp.pi)
        if model.surface_cells == 1:
            # rock surface: exact solution of ds/dt = a (z_bit − s), z_bit linear in the step
            decay = -jnp.expm1(-rate * h)  # 1 − exp(−a h)
            vel = (xb1 - xb0) / h
            ds = (xb0 - y0.s) * decay + vel * (h - decay / rate)
            s1 = y0.s + smooth_relu(ds, model.doc_width * decay)
        else:
            # transport cells by backward Euler (a linear recurrence along the cells); the
            # blade writes the cut surface into the first cell
            ah = model.surface_cells * rate * h
            ahead = y0.s[-1]
            inflow = ahead + smooth_relu(xb1 - ahead, model.doc_width)

            def cell(up, s_old):
                s_new = (s_old + ah * up) / (1.0 + ah)
                return s_new, s_new

            _, s1 = jax.lax.scan(cell, inflow, y0.s)
        motor = y0.motor + h * wm if has_motor else None
        return State(u=u1, phi=phi1, v=v1, w=w1, s=s1, motor=motor)

    return x0, wm0, newton_update, finish


def semi_implicit_step(model, drive, t0, t1, y0: State, max_iterations=30, rtol=1e-6,
                       atol=1e-8):
    """One step of the scheme described in the module docstring.

    Newton iterates in a ``lax.while_loop`` on constants (no derivative flows through the
    iterations); the converged velocities then take one more Newton update with everything
    differentiable. Since the Newton matrix is exact and treated as a constant, that update's
    derivative is the implicit-function-theorem derivative −J⁻¹ ∂R/∂p of the solution, for
    forward and reverse mode alike.

    Returns (y1, err): ``err`` is the last Newton update in units of the tolerance (the step
    converged when err <= 1; inf when the state is not finite).
    """
    const = jax.lax.stop_gradient((model, drive, t0, t1, y0))
    x0, wm0, update_c, _ = _system(*const)
    r = jax.lax.stop_gradient(model.contact_radius)
    guard = jnp.stack([model.v_reg * jnp.ones(model.n), model.v_reg / r], axis=-1)
    guard = jax.lax.stop_gradient(guard)
    r_min = jnp.min(r)

    def err_of(x, dx, wm, dwm):
        scale = (atol + rtol * jnp.abs(x)).at[:, 1].multiply(1.0 / r)
        e_m = jnp.abs(dwm) / (atol / r_min + rtol * jnp.abs(wm))
        return jnp.maximum(jnp.max(jnp.abs(dx) / scale), e_m)

    # Newton with the sign guard first; if that has not converged after half the budget
    # (a true root far across zero, e.g. a stalling motor), restart from x0 without the guard
    switch = max_iterations // 2

    def cond(c):
        k, _, _, err = c
        return (k < max_iterations) & (err > 1.0)

    def body(c):
        k, x, wm, err = c
        restart = (k == switch) & (err > 1.0)
        x = jnp.where(restart, x0, x)
        wm = jnp.where(restart, wm0, wm)
        dx, dwm = update_c(x, wm)
        x_new = x + dx
        flip = (x * x_new < 0) & (jnp.abs(x) > guard) & (k < switch)
        x_new = jnp.where(flip, 0.0, x_new)
        return k + 1, x_new, wm + dwm, err_of(x_new, x_new - x, wm + dwm, dwm)

    _, x_star, wm_star, err = jax.lax.while_loop(cond, body, (0, x0, wm0, jnp.inf))
    x_star, wm_star = jax.lax.stop_gradient((x_star, wm_star))
    _, _, update, finish = _system(model, drive, t0, t1, y0)
    dx, dwm = update(x_star, wm_star)  # differentiable, and one more (quadratic) update
    y1 = finish(x_star + dx, wm_star + dwm)
    finite = jnp.all(jnp.isfinite(y1.v)) & jnp.all(jnp.isfinite(y1.w)) & jnp.all(jnp.isfinite(y1.s))
    return y1, jnp.where(finite, err, jnp.inf)


def contact_forces_one(model, geo, fn, v, w, i):
    """Friction and drag of element ``i`` alone (scalar v, w), for the per-element Jacobian."""
    r = model.contact_radius[i]
    fa, ft = contact_friction(v, w * r, fn[i], geo.mu_s[i], geo.mu_k[i], model.v_stribeck,
                              model.v_reg)
    return fa - model.c_bh_axial[i] * v, (ft - model.c_bh_tangential[i] * w * r) * r


class SemiImplicit(diffrax.AbstractSolver):
    """diffrax solver for :mod:`jaxdrill.model`: see the module docstring.

    Use with ``diffrax.ConstantStepSize`` (or ``StepTo``) and ``args = (model, drive)``, or
    ``(model, drive, control)`` with surface control (:mod:`jaxdrill.control`: the top drive
    is then row 0 of the Newton system); the term is the model's ``vector_field`` (used only
    for dense output of other solvers).
    """

    max_iterations: int = eqx.field(static=True, default=30)
    rtol: float = eqx.field(static=True, default=1e-6)
    atol: float = eqx.field(static=True, default=1e-8)

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.LocalLinearInterpolation

    def order(self, terms):
        return 1

    def init(self, terms, t0, t1, y0, args):
        return None

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del solver_state, made_jump
        if len(args) == 3:  # (model, drive, control): surface control (jaxdrill.control)
            from .control import controlled_step

            y1, err = controlled_step(*args, t0, t1, y0, self.max_iterations, self.rtol,
                                      self.atol)
        else:
            model, drive = args
            y1, err = semi_implicit_step(model, drive, t0, t1, y0, self.max_iterations,
                                         self.rtol, self.atol)
        result = diffrax.RESULTS.where(err <= 1.0, diffrax.RESULTS.successful,
                                       diffrax.RESULTS.nonlinear_max_steps_reached)
        return y1, None, dict(y0=y0, y1=y1), None, result

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)
