"""Two-degree-of-freedom torsional stick-slip models (seeds 002-004) as first-class scenarios.

Equations (EQUATIONS.md, "Two-degree-of-freedom torsional models"; seed 004 eq. (1)-(3),
seed 003 eq. (5)-(9), seed 002 eq. (3.1)-(3.4) and its appendix A3/A4 code):

    J_t ω̇_t = T_drive − c_t ω_t − k φ − c (ω_t − ω_b)
    J_b ω̇_b = k φ + c (ω_t − ω_b) − c_b ω_b − T_fb
    φ̇ = ω_t − ω_b

with the top drive driven by one of (``TwoDOFDrive.mode``):
- ``"speed"``: ω_t imposed (seed 004 §3.1; the top equation is dropped);
- ``"torque"``: T_drive = T_m imposed (seed 004 §3.2);
- ``"coupled"``: a motor at imposed speed Ω behind a spring-damper, T_drive = k_m φ_m +
  c_m (Ω − ω_t), φ̇_m = Ω − ω_t (seed 002 / Navarro-López & Suárez 2004: J_d is the top inertia,
  k_d, c_d the motor coupling, k_b, c_b the string, c_b1 the bit damping);
- ``"dc"``: DC motor, L di/dt = v − R i − nK ω_t, T_drive = nK i (seed 003 eq. (6)-(9)).

Bit friction T_fb (``TwoDOF.friction``). The slip torque is T_slip(|ω|) = arm R_b W μ_b(|ω|) +
T_cut with μ_b = μ_c + (μ_s − μ_c) exp(−γ_b |ω| / v_f) (seeds 002/004; ``T_cut`` is seed 003's
cutting torque ½ R² ε d, ``arm`` its factor ½ in T_s = ½ N μ R); the static torque is
T_s = arm R_b W μ_s + T_cut. ``v_f = 0`` makes the drop from μ_s to μ_c a jump: the two-level
(static/dynamic) Karnopp law of seed 003 eq. (2)-(3).

- ``"karnopp"``: the non-smooth law of the papers (Karnopp 1985): stuck while |ω_b| < D_v
  (``width``) and |T_e| <= T_s, T_fb = T_e there (T_e = k φ + c (ω_t − ω_b) − c_b ω_b), else
  T_slip(|ω_b|) sign ω_b. The semi-implicit step solves the step's inclusion exactly (below), so
  a stuck bit has ω_b = 0 exactly and no regularisation width enters the dynamics.
- ``"smooth"`` (default): T_fb(ω) = T_slip(⟨ω⟩) ω / ⟨ω⟩, ⟨ω⟩ = sqrt(ω² + ε²), ε = ``width``: a
  stiff viscous stick branch of slope T_s / ε, C∞ (no events, no NaN gradient at ω = 0),
  Karnopp's rule in the limit ε → 0. Needs v_f > 0. Convergence as ε shrinks against an
  event-based scipy Karnopp reference: experiments/twodof/convergence.py.

Integration: :class:`TwoDOFSemiImplicit`, fixed steps; springs by the implicit midpoint /
trapezoidal rule, dampers, friction and the armature circuit backward Euler. The 3x3 linear part
is eliminated exactly (Cramer's rule), leaving one scalar equation for the new bit speed w,

    g(w) = w − u + β T_fb(w) = 0,   β = h (A⁻¹)_bb > 0 [rad/s per N·m].

With steep velocity weakening (β ΔT γ_b / v_f > 1, ΔT = arm R_b W (μ_s − μ_c)) g is not monotone
and a plain Newton iteration may cycle; the step therefore uses a bracketed, damped Newton
iteration (Newton inside a sign-change bracket, bisection when Newton leaves it or does not
halve the residual, Press et al., Numerical Recipes, ``rtsafe``), started from the previous bit
speed. The bracket is kept with g(lo) < 0 < g(hi), so the root it converges to is one where g
crosses upwards (a stable branch of the step map; the middle root of a non-monotone g is never
taken). For ``"karnopp"`` the inclusion w + β T_fb(w) ∋ u is solved directly: stuck (w = 0) when
|u| <= β T_s and the bit was stuck or no slip solution exists, else the slip root of
s + β T_slip(s) = |u| on the branch where its left side increases (a closed form for v_f = 0).
A step that does not converge (or a non-finite state) ends the run with a result code and the
message of :mod:`jaxdrill.simulate`; diffrax fills the outputs after a failure with inf, so
read ``Result.ok`` / ``code`` / ``message`` before the channels. Tsit5 / Kvaerno5 may be passed
as ``solver=`` for comparison (experiments/benchmarks/sweep.py).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from typing import ClassVar, NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from . import config
from .config import ConfigError, Field
from .simulate import Result, SolveError, _default_adjoint, _raise_if_failed, _traced

__all__ = [
    "TwoDOF", "TwoDOFDrive", "TwoDOFSemiImplicit", "TwoDOFScenario", "TwoDOFResult",
    "simulate_twodof", "bit_friction", "slip_torque", "static_torque", "external_torque",
    "vector_field", "output_channels", "steady_state", "at_rest", "load_twodof_scenario",
    "MODES", "FRICTION_LAWS", "CHANNEL_NAMES",
]

MODES = ("speed", "torque", "coupled", "dc")
FRICTION_LAWS = ("smooth", "karnopp")


def _arr():
    return eqx.field(converter=jnp.asarray)


def _arr_d(default):
    return eqx.field(converter=jnp.asarray, default=default)


class TwoDOF(eqx.Module):
    """Parameters of the 2-DOF torsional model (SI; every float an array)."""

    J_t: jnp.ndarray = _arr()  # top-drive (or drill-pipe, seed 002) inertia [kg·m²]
    J_b: jnp.ndarray = _arr()  # BHA inertia [kg·m²]
    k: jnp.ndarray = _arr()  # string torsional stiffness [N·m/rad]
    c: jnp.ndarray = _arr()  # string torsional damping [N·m·s/rad]
    c_t: jnp.ndarray = _arr()  # top-drive damping to ground [N·m·s/rad]
    c_b: jnp.ndarray = _arr()  # bit/mud viscous damping [N·m·s/rad]
    R_b: jnp.ndarray = _arr()  # bit radius [m]
    wob: jnp.ndarray = _arr()  # weight on bit [N]
    mu_s: jnp.ndarray = _arr()  # static bit friction coefficient [-]
    mu_c: jnp.ndarray = _arr()  # Coulomb (dynamic) bit friction coefficient [-]
    gamma_b: jnp.ndarray = _arr_d(0.9)  # decay constant [-]
    v_f: jnp.ndarray = _arr_d(1.0)  # decay speed [rad/s]; 0: static/dynamic jump (karnopp)
    arm: jnp.ndarray = _arr_d(1.0)  # T_s = arm μ_s W R_b [-]
    T_cut: jnp.ndarray = _arr_d(0.0)  # cutting torque [N·m]
    width: jnp.ndarray = _arr_d(1e-4)  # smooth: ε; karnopp: stick band D_v [rad/s]
    k_m: jnp.ndarray = _arr_d(0.0)  # motor coupling [N·m/rad]
    c_m: jnp.ndarray = _arr_d(0.0)  # motor coupling [N·m·s/rad]
    R_a: jnp.ndarray = _arr_d(0.01)  # armature resistance [Ω]
    L_a: jnp.ndarray = _arr_d(0.005)  # armature inductance [H]
    nK: jnp.ndarray = _arr_d(43.2)  # gear ratio x motor constant [N·m/A]
    eps_rock: jnp.ndarray = _arr_d(130e6)  # intrinsic specific energy [Pa]
    zeta: jnp.ndarray = _arr_d(0.6)  # Detournay ζ [-]
    friction: str = eqx.field(static=True, default="smooth")  # FRICTION_LAWS

    def __check_init__(self):
        if self.friction not in FRICTION_LAWS:
            raise ValueError(f"TwoDOF.friction must be one of {FRICTION_LAWS}, got "
                             f"{self.friction!r}")


class TwoDOFDrive(eqx.Module):
    """What drives the top: ``mode`` (static) and its set-points (reached after ``ramp`` s)."""

    mode: str = eqx.field(static=True, default="speed")
    omega: jnp.ndarray = _arr_d(10.0)  # [rad/s] speed/coupled
    torque: jnp.ndarray = _arr_d(0.0)  # [N·m] torque mode
    voltage: jnp.ndarray = _arr_d(0.0)  # [V] dc mode
    ramp: jnp.ndarray = _arr_d(0.0)  # ramp time [s]

    def __check_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"TwoDOFDrive.mode must be one of {MODES}, got {self.mode!r}")

    def _ramp(self, t):
        r = jnp.maximum(self.ramp, 1e-12)
        return jnp.where(self.ramp > 0, jnp.clip(t / r, 0.0, 1.0), 1.0)

    def speed(self, t):
        return self.omega * self._ramp(t)

    def set_torque(self, t):
        return self.torque * self._ramp(t)

    def set_voltage(self, t):
        return self.voltage * self._ramp(t)


# -- bit friction (pointwise laws) ------------------------------------------------------------
def slip_torque(p: TwoDOF, speed):
    """Sliding bit torque T_slip(|ω|) [N·m] at ``speed`` = |ω_b| >= 0 [rad/s] (seeds 002/004
    μ_b law; v_f = 0: μ_c, the dynamic level of seed 003's two-level law)."""
    vf = jnp.where(p.v_f > 0, p.v_f, 1.0)
    decay = jnp.where(p.v_f > 0, jnp.exp(-p.gamma_b * speed / vf), 0.0)
    return p.arm * p.R_b * p.wob * (p.mu_c + (p.mu_s - p.mu_c) * decay) + p.T_cut


def static_torque(p: TwoDOF):
    """Break-away bit torque T_s = arm R_b W μ_s + T_cut [N·m]."""
    return p.arm * p.R_b * p.wob * p.mu_s + p.T_cut


def external_torque(p: TwoDOF, wt, phi, wb):
    """T_e = k φ + c (ω_t − ω_b) − c_b ω_b [N·m]: what the string and mud apply to the bit."""
    return p.k * phi + p.c * (wt - wb) - p.c_b * wb


def bit_friction(p: TwoDOF, w, t_e=None):
    """Bit friction torque T_fb(ω_b) [N·m] of law ``p.friction`` (module docstring). The
    Karnopp law needs the external torque ``t_e`` (:func:`external_torque`) in its stick band."""
    if p.friction == "smooth":
        a = jnp.sqrt(w * w + p.width**2)
        return slip_torque(p, a) * w / a
    if t_e is None:
        raise ValueError("bit_friction: the Karnopp law needs the external torque t_e")
    t_s = static_torque(p)
    slip = slip_torque(p, jnp.abs(w)) * jnp.sign(w)
    return jnp.where(jnp.abs(w) < p.width, jnp.clip(t_e, -t_s, t_s), slip)


# state y = [φ_m (motor-top twist), ω_t, φ (top-bit twist), ω_b, i (armature current)]


def _drive_torque(p, d, t, y):
    phm, wt, i = y[0], y[1], y[4]
    if d.mode == "torque":
        return d.set_torque(t)
    if d.mode == "coupled":
        return p.k_m * phm + p.c_m * (d.speed(t) - wt)
    if d.mode == "dc":
        return p.nK * i
    return p.k * y[2] + p.c * (wt - y[3]) + p.c_t * wt  # speed: torque to hold ω_t


def vector_field(t, y, args):
    """dy/dt (for explicit/implicit diffrax solvers and dense output; the Karnopp law is
    discontinuous here, as in the seeds' MATLAB codes)."""
    p, d = args
    wt, phi, wb, i = y[1], y[2], y[3], y[4]
    spring = p.k * phi + p.c * (wt - wb)
    dwb = (spring - p.c_b * wb - bit_friction(p, wb, spring - p.c_b * wb)) / p.J_b
    if d.mode == "speed":
        dwt = jax.grad(d.speed)(jnp.asarray(t, dtype=float))
    else:
        dwt = (_drive_torque(p, d, t, y) - p.c_t * wt - spring) / p.J_t
    dphm = d.speed(t) - wt if d.mode == "coupled" else jnp.zeros_like(wt)
    di = (d.set_voltage(t) - p.R_a * i - p.nK * wt) / p.L_a if d.mode == "dc" \
        else jnp.zeros_like(wt)
    return jnp.stack([dphm, dwt, wt - wb, dwb, di])


# -- one bracketed Newton iteration (shared by the step and the steady states) ----------------
def _rtsafe(f, lo, hi, x0, max_iterations, rtol, atol):
    """Root of the scalar ``f`` in [lo, hi] with f(lo) <= 0 <= f(hi): Newton inside the
    bracket, bisection when Newton leaves it or does not halve the step (Numerical Recipes
    ``rtsafe``). Returns (x, err): err <= 1 when the last step was within atol + rtol |x|."""
    def fd(x):
        return jax.jvp(f, (x,), (jnp.ones_like(x),))

    def cond(c):
        k, _, _, _, _, err = c
        return (k < max_iterations) & (err > 1.0)

    def body(c):
        k, x, lo, hi, dx_old, _ = c
        fx, dfx = fd(x)
        lo = jnp.where(fx < 0, x, lo)
        hi = jnp.where(fx > 0, x, hi)
        newton = x - fx / jnp.where(dfx > 0, dfx, 1.0)
        use_newton = ((dfx > 0) & (newton > lo) & (newton < hi)
                      & (jnp.abs(2.0 * fx) <= jnp.abs(dx_old * dfx)))
        x_new = jnp.where(fx == 0, x, jnp.where(use_newton, newton, 0.5 * (lo + hi)))
        dx = x_new - x
        err = jnp.abs(dx) / (atol + rtol * jnp.abs(x_new))
        return k + 1, x_new, lo, hi, dx, err

    x0 = jnp.clip(x0, lo, hi)
    init = (0, x0, lo, hi, hi - lo, jnp.asarray(jnp.inf, dtype=x0.dtype))
    _, x, _, _, _, err = jax.lax.while_loop(cond, body, init)
    return x, err


def _linear_part(p, d, t0, t1, y0):
    """A z = r − h T_fb(ω_b1) e_b for z = (ω_t1, ω_b1, i1): returns (A, r)."""
    h = t1 - t0
    phm0, wt0, phi0, wb0, i0 = y0[0], y0[1], y0[2], y0[3], y0[4]
    q = 0.25 * h * h  # springs at the midpoint: φ_mid = φ0 + h/4 (Δ velocities sum)
    phi_lag = phi0 + 0.25 * h * (wt0 - wb0)
    z = jnp.zeros_like(wt0)
    one = jnp.ones_like(wt0)
    # top row
    if d.mode == "speed":
        row_t, r_t = jnp.stack([one, z, z]), d.speed(t1)
    else:
        att = p.J_t + h * (p.c_t + p.c) + q * p.k
        r_t = p.J_t * wt0 - h * p.k * phi_lag
        ati = z
        if d.mode == "torque":
            r_t = r_t + h * d.set_torque(t1)
        elif d.mode == "coupled":
            w0, w1 = d.speed(t0), d.speed(t1)
            att = att + h * p.c_m + q * p.k_m
            r_t = r_t + h * (p.k_m * (phm0 + 0.25 * h * (w0 + w1 - wt0)) + p.c_m * w1)
        else:  # dc
            ati = -h * p.nK
        row_t = jnp.stack([att, -h * p.c - q * p.k, ati])
    # bit row
    row_b = jnp.stack([-h * p.c - q * p.k, p.J_b + h * (p.c + p.c_b) + q * p.k, z])
    r_b = p.J_b * wb0 + h * p.k * phi_lag
    # armature row
    if d.mode == "dc":
        row_i = jnp.stack([h * p.nK, z, p.L_a + h * p.R_a])
        r_i = p.L_a * i0 + h * d.set_voltage(t1)
    else:
        row_i, r_i = jnp.stack([z, z, one]), i0
    return jnp.stack([row_t, row_b, row_i]), jnp.stack([r_t, r_b, r_i])


def _solve3(a, b):
    """Cramer's rule for one 3x3 system (cheap and exact under vmap)."""
    def det(m):
        return (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
                - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
                + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))

    d = det(a)
    return jnp.stack([det(a.at[:, j].set(b)) for j in range(3)]) / d


def _reduced(p, d, t0, t1, y0):
    """(u, q, β): z = u − (h T_fb) q, so the bit speed solves w = u_b − β T_fb(w), β = h q_b."""
    a, r = _linear_part(p, d, t0, t1, y0)
    u = _solve3(a, r)
    q = _solve3(a, jnp.array([0.0, 1.0, 0.0]))
    return u, q, (t1 - t0) * q[1]


def _weakening_minimum(p, beta):
    """Speed s_m >= 0 where s + β T_slip(s) has its minimum (0 when it is increasing)."""
    big_a = p.arm * p.R_b * p.wob * (p.mu_s - p.mu_c)
    vf = jnp.where(p.v_f > 0, p.v_f, 1.0)
    slope = beta * big_a * p.gamma_b / vf
    steep = (p.v_f > 0) & (slope > 1.0)
    return jnp.where(steep, vf / jnp.maximum(p.gamma_b, 1e-300)
                     * jnp.log(jnp.where(steep, slope, 1.0)), 0.0)


def _bit_speed_smooth(pc, u_b, beta, w0, max_iterations, rtol, atol):
    t_max = (jnp.abs(pc.arm * pc.R_b * pc.wob) * jnp.maximum(jnp.abs(pc.mu_s), jnp.abs(pc.mu_c))
             + jnp.abs(pc.T_cut))
    lo, hi = u_b - beta * t_max, u_b + beta * t_max

    def g(w):
        return w - u_b + beta * bit_friction(pc, w)

    return _rtsafe(g, lo, hi, w0, max_iterations, rtol, atol)


def _bit_speed_karnopp(pc, u_b, beta, w0, max_iterations, rtol, atol):
    """(w, err, stuck, sigma, s): the exact solution of w + β T_fb(w) ∋ u_b (module docstring)."""
    sigma = jnp.where(u_b >= 0, 1.0, -1.0)
    mag = jnp.abs(u_b)
    s_m = _weakening_minimum(pc, beta)
    f_min = s_m + beta * slip_torque(pc, s_m)  # for s_m = 0 the limit s -> 0+ of f
    slip_exists = mag > f_min
    stick_ok = mag <= beta * static_torque(pc)
    was_slipping = w0 * sigma > 0
    stuck = ~slip_exists | (stick_ok & ~was_slipping)
    hi = jnp.maximum(mag, s_m)

    def f(s):
        return s + beta * slip_torque(pc, s) - mag

    s, err = _rtsafe(f, s_m, hi, jnp.abs(w0), max_iterations, rtol, atol)
    return s, jnp.where(stuck, 0.0, err), stuck, sigma


def semi_implicit_step(p: TwoDOF, d: TwoDOFDrive, t0, t1, y0, max_iterations=60, rtol=1e-9,
                       atol=1e-10):
    """One step of the semi-implicit scheme (module docstring). Returns (y1, err) with err <= 1
    when the bit-speed iteration converged (inf for a non-finite state). The iteration runs on
    constants; one last differentiable Newton update gives the implicit-function-theorem
    derivative."""
    h = t1 - t0
    pc, dc, yc = jax.lax.stop_gradient((p, d, y0))
    u_c, _, beta_c = _reduced(pc, dc, t0, t1, yc)
    u, q, beta = _reduced(p, d, t0, t1, y0)
    sg = jax.lax.stop_gradient
    if p.friction == "smooth":
        w_star, err = _bit_speed_smooth(pc, u_c[1], beta_c, yc[3], max_iterations, rtol, atol)

        def g(w):
            return w - u[1] + beta * bit_friction(p, w)

        gv, dgv = jax.jvp(g, (w_star,), (jnp.ones_like(w_star),))
        wb1 = w_star - gv / sg(dgv)
    else:
        s_star, err, stuck, sigma = _bit_speed_karnopp(pc, u_c[1], beta_c, yc[3],
                                                       max_iterations, rtol, atol)

        def f(s):
            return s + beta * slip_torque(p, s) - jnp.abs(u[1])

        fv, dfv = jax.jvp(f, (s_star,), (jnp.ones_like(s_star),))
        s1 = s_star - jnp.where(stuck, 0.0, fv) / sg(jnp.where(stuck | (dfv <= 0), 1.0, dfv))
        wb1 = jnp.where(stuck, 0.0, sigma * s1)
    # the friction torque of the step is (u_b − w) / β, so z = u − (u_b − w) q / q_b
    zz = u - (u[1] - wb1) * q / q[1]
    wt1, i1 = zz[0], zz[2]
    phm0, wt0, phi0, wb0 = y0[0], y0[1], y0[2], y0[3]
    phi1 = phi0 + 0.5 * h * (wt0 + wt1 - wb0 - wb1)
    if d.mode == "coupled":
        phm1 = phm0 + 0.5 * h * (d.speed(t0) + d.speed(t1) - wt0 - wt1)
    else:
        phm1 = phm0
    y1 = jnp.stack([phm1, wt1, phi1, wb1, i1])
    return y1, jnp.where(jnp.all(jnp.isfinite(y1)), err, jnp.inf)


class TwoDOFSemiImplicit(diffrax.AbstractSolver):
    """diffrax solver for the 2-DOF model (module docstring); use ConstantStepSize and
    ``args = (params, drive)``. ``max_iterations`` bounds the bracketed Newton iteration of
    one step (bisection alone needs about 40 to reach rtol from the first bracket)."""

    max_iterations: int = eqx.field(static=True, default=60)
    rtol: float = eqx.field(static=True, default=1e-9)
    atol: float = eqx.field(static=True, default=1e-10)

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.LocalLinearInterpolation

    def order(self, terms):
        return 1

    def init(self, terms, t0, t1, y0, args):
        return None

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        p, d = args
        y1, err = semi_implicit_step(p, d, t0, t1, y0, self.max_iterations, self.rtol,
                                     self.atol)
        result = diffrax.RESULTS.where(
            jnp.isfinite(err),
            diffrax.RESULTS.where(err <= 1.0, diffrax.RESULTS.successful,
                                  diffrax.RESULTS.nonlinear_max_steps_reached),
            diffrax.RESULTS.nonfinite)
        return y1, None, dict(y0=y0, y1=y1), None, result

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)


# -- outputs ----------------------------------------------------------------------------------
CHANNEL_NAMES = ("bit_speed", "top_drive_speed", "twist", "tob", "surface_torque",
                 "torque_difference", "motor_current", "motor_twist", "wob", "rop")


def output_channels(t, y, args):
    """Output channels of one state (SI; names and units: :mod:`jaxdrill.channels`)."""
    p, d = args
    wt, phi, wb = y[1], y[2], y[3]
    tfb = bit_friction(p, wb, external_torque(p, wt, phi, wb))
    tdrv = _drive_torque(p, d, t, y)
    doc = p.wob / (p.R_b * p.zeta * p.eps_rock)  # depth of cut per rev, Detournay W = a ζ ε d
    return {
        "bit_speed": wb, "top_drive_speed": wt, "twist": phi, "tob": tfb,
        "surface_torque": tdrv, "torque_difference": tdrv - tfb, "motor_current": y[4],
        "motor_twist": y[0], "wob": p.wob + 0.0 * wb,
        "rop": doc * jnp.maximum(wb, 0.0) / (2 * jnp.pi),
    }


@dataclasses.dataclass(frozen=True)
class _Selected:
    """:func:`output_channels` restricted to ``names``. Compared by value, so a repeated call
    with the same selection hits diffrax's compilation cache (a closure would not)."""

    names: tuple

    def __call__(self, t, y, args):
        out = output_channels(t, y, args)
        return {n: out[n] for n in self.names}


def _select(names):
    names = (names,) if isinstance(names, str) else tuple(names)
    unknown = [n for n in names if n not in CHANNEL_NAMES]
    if unknown or not names:
        hint = ""
        if unknown:
            close = difflib.get_close_matches(unknown[0], CHANNEL_NAMES, 1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"simulate_twodof: channels {unknown or names!r} unknown or empty"
                         f"{hint}; available: {', '.join(CHANNEL_NAMES)}")
    return _Selected(names)


class TwoDOFResult(Result):
    """:class:`jaxdrill.Result` of :func:`simulate_twodof`, with the integer result ``code``
    (0: successful; usable under ``jit``/``vmap``, where ``message`` is not)."""

    @property
    def code(self):
        return self.result._value

    @property
    def message(self) -> str:
        text = Result.message.fget(self)
        if text.startswith("the semi-implicit Newton"):
            text = ("the 2-DOF bit-speed iteration did not converge in a step: raise "
                    "TwoDOFSemiImplicit(max_iterations=...), reduce dt, or use "
                    "friction='karnopp' for a steep static/dynamic drop (v_f small)")
        return text


# -- starts -----------------------------------------------------------------------------------
def at_rest(p: TwoDOF, d: TwoDOFDrive, t=0.0):
    """Everything at rest, springs relaxed, the bit stuck; in ``speed`` mode the top drive at
    its imposed speed at ``t`` (it is kinematic)."""
    z = jnp.zeros_like(p.J_t * 1.0)
    wt0 = d.speed(t) + z if d.mode == "speed" else z
    return jnp.stack([z, wt0, z, z, z])


def steady_state(p: TwoDOF, d: TwoDOFDrive, t=0.0):
    """The sliding equilibrium at the drive's set-point at ``t``: ω_t = ω_b = Ω, string twist
    k φ = c_b Ω + T_slip(Ω), motor coupling (coupled) k_m φ_m = c_t Ω + k φ, armature current
    (dc) nK i = c_t Ω + k φ. In ``torque`` and ``dc`` mode Ω solves the torque balance (a
    bracketed Newton iteration on [0, Ω_max]); it is NaN when the drive cannot overcome the
    bit's static torque (no sliding equilibrium above break-away). With velocity weakening this
    equilibrium may be unstable: a run started exactly on it stays there until round-off grows."""
    def tfb(w):  # sliding branch, w > 0
        return slip_torque(p, w) if p.friction == "karnopp" else bit_friction(p, w)

    cs = p.c_t + p.c_b
    if d.mode in ("speed", "coupled"):
        om = d.speed(t) + 0.0 * p.J_t
    else:
        if d.mode == "torque":
            def h(w):
                return cs * w + tfb(w) - d.set_torque(t)
            hi = d.set_torque(t) / jnp.maximum(cs, 1e-12)
        else:
            def h(w):
                return p.nK * w + p.R_a * (cs * w + tfb(w)) / p.nK - d.set_voltage(t)
            hi = d.set_voltage(t) / p.nK
        lo = jnp.minimum(1e-12, hi)
        pc = jax.lax.stop_gradient
        om, _ = _rtsafe(lambda w: pc(h(w)), lo, jnp.maximum(hi, lo), hi, 200, 1e-12, 1e-14)
        ok = (h(lo) < 0) & (jnp.abs(h(om)) <= 1e-6 * (1.0 + jnp.abs(d.set_torque(t))
                                                      + jnp.abs(d.set_voltage(t))))
        om = jnp.where(ok, om, jnp.nan)
    t_bit = p.c_b * om + tfb(om)
    phi = t_bit / p.k
    z = 0.0 * om
    phm = (p.c_t * om + t_bit) / jnp.where(p.k_m > 0, p.k_m, 1.0) if d.mode == "coupled" else z
    cur = (cs * om + tfb(om)) / p.nK if d.mode == "dc" else z
    return jnp.stack([phm, om, phi, om, cur])


# -- simulate ---------------------------------------------------------------------------------
def simulate_twodof(params: TwoDOF, drive: TwoDOFDrive, t1: float, *, dt: float = 5e-3,
                    save_every: float = 0.05, ts=None, y0=None, solver=None, adjoint=None,
                    throw: bool = True, max_steps: int | None = None, rtol=1e-8,
                    atol=1e-10, channels=None) -> TwoDOFResult:
    """Simulate the 2-DOF model from ``y0`` (default :func:`at_rest`; see also
    :func:`steady_state`) to ``t1`` [s].

    Returns a :class:`TwoDOFResult` with channels bit_speed, top_drive_speed, twist, tob,
    surface_torque, torque_difference (T_drive − T_fb), motor_current, motor_twist, wob, rop
    (``channels``: a subset of these names; a repeated selection compiles once). ``solver``
    defaults to :class:`TwoDOFSemiImplicit` with fixed step ``dt``; any other diffrax solver runs
    with a PID controller (``rtol``, ``atol``). A failed solve raises
    :class:`jaxdrill.SolveError` with the reason (``throw=False``: ``ok``/``code``/``message``
    on the result, as :func:`jaxdrill.simulate`).
    """
    for name, v in (("t1", t1), ("dt", dt)):
        if not isinstance(v, jax.core.Tracer) and not v > 0:
            raise ValueError(f"simulate_twodof: {name} must be > 0 [s], got {v!r}")
    from .sanity import check_twodof

    check_twodof(params, dt if isinstance(solver, (type(None), TwoDOFSemiImplicit)) else None)
    if ts is None:
        n_out = int(math.floor(t1 / save_every + 1e-9)) + 1
        ts = jnp.linspace(0.0, save_every * (n_out - 1), n_out)
    ts = jnp.asarray(ts, dtype=float)
    y0 = at_rest(params, drive) if y0 is None else jnp.asarray(y0, dtype=float)
    fn = output_channels if channels is None else _select(channels)
    solver = TwoDOFSemiImplicit() if solver is None else solver
    fixed = isinstance(solver, TwoDOFSemiImplicit)
    controller = diffrax.ConstantStepSize() if fixed else diffrax.PIDController(rtol=rtol,
                                                                              atol=atol)
    if max_steps is None:
        if fixed and isinstance(t1 / dt, jax.core.Tracer):
            raise ValueError("simulate_twodof: with a traced t1 or dt pass max_steps "
                             "(an upper bound of t1 / dt)")
        max_steps = int(math.ceil(t1 / dt)) + 16 if fixed else 2_000_000
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field), solver, t0=0.0, t1=t1, dt0=dt, y0=y0,
        args=(params, drive), saveat=diffrax.SaveAt(ts=ts, fn=fn),
        stepsize_controller=controller, max_steps=max_steps, throw=False,
        adjoint=_default_adjoint(fixed and _traced((params, drive, y0, t1, dt)), max_steps, y0)
        if adjoint is None else adjoint)
    res = TwoDOFResult(ts=ts, channels=sol.ys, result=sol.result,
                       stats={"num_steps": sol.stats["num_steps"]})
    if throw:
        try:
            res = _raise_if_failed(res)
        except SolveError as e:
            raise SolveError(str(e).replace("jaxdrill.simulate", "simulate_twodof", 1)) from None
    return res


# ----------------------------------------------------------------------------------------------
# scenarios (datasets/scenarios/twodof_*.toml, documented in datasets/scenarios/TWODOF.md)


class TwoDOFScenario(NamedTuple):
    params: TwoDOF
    drive: TwoDOFDrive
    t1: float  # [s]
    dt: float  # [s]
    meta: dict  # [scenario] and the file's data tables (raw TOML, unit-suffixed keys)
    y0: jnp.ndarray | None = None  # initial state ([start]); None: at rest
    save_every: float | None = None  # [s]


SCHEMA: dict[str, tuple[Field, ...]] = {
    "scenario": (
        Field("name", "str", "label of the scenario (summary, plots)"),
        Field("source", "str", "where the numbers come from"),
        Field("description", "str", "free text"),
    ),
    "params": (
        Field("J_t", "inertia", "top-drive inertia (seed 002: drill pipe J_d)", check=">0"),
        Field("J_b", "inertia", "BHA inertia", check=">0"),
        Field("k", "rotational_stiffness", "string torsional stiffness", check=">0"),
        Field("c", "rotational_damping", "string torsional damping", check=">=0"),
        Field("c_t", "rotational_damping", "top-drive damping to ground", check=">=0"),
        Field("c_b", "rotational_damping", "bit / mud viscous damping", check=">=0"),
        Field("R_b", "length", "bit radius", check=">0"),
        Field("wob", "force", "weight on bit", check=">=0"),
        Field("mu_s", "number", "static bit friction coefficient", check=">=0"),
        Field("mu_c", "number", "Coulomb (dynamic) bit friction coefficient", check=">=0"),
        Field("gamma_b", "number", "decay constant of μ_b", 0.9, ">=0"),
        Field("v_f", "angular_velocity", "decay speed of μ_b (0: static/dynamic jump, karnopp "
              "only)", 1.0, ">=0"),
        Field("arm", "number", "T_s = arm μ_s W R_b (seed 003: 0.5)", 1.0, ">0"),
        Field("T_cut", "torque", "cutting torque added to static and sliding torque", 0.0,
              ">=0"),
        Field("width", "angular_velocity", "smooth: regularisation ε; karnopp: stick band D_v",
              1e-4, ">0"),
        Field("friction", "str", "bit friction law", "smooth", choices=FRICTION_LAWS),
        Field("k_m", "rotational_stiffness", "motor coupling stiffness (coupled drive)", 0.0,
              ">=0"),
        Field("c_m", "rotational_damping", "motor coupling damping (coupled drive)", 0.0,
              ">=0"),
        Field("R_a", "resistance", "armature resistance (dc drive)", 0.01, ">0"),
        Field("L_a", "inductance", "armature inductance (dc drive)", 0.005, ">0"),
        Field("nK", "number", "gear ratio x motor torque constant [N·m/A] (dc drive)", 43.2,
              ">0"),
        Field("eps_rock", "pressure", "intrinsic specific energy (ROP output)", 130e6, ">0"),
        Field("zeta", "number", "Detournay ζ (ROP output)", 0.6, ">0"),
    ),
    "drive": (
        Field("mode", "str", "what drives the top", "speed", choices=MODES),
        Field("omega", "angular_velocity", "imposed speed (speed, coupled)", 10.0),
        Field("torque", "torque", "imposed torque (torque)", 0.0),
        Field("voltage", "voltage", "armature voltage (dc)", 0.0),
        Field("ramp", "time", "ramp time to the set-point", 0.0, ">=0"),
    ),
    "simulation": (
        Field("t1", "time", "simulated time", 100.0, ">0"),
        Field("dt", "time", "fixed step of TwoDOFSemiImplicit", 5e-3, ">0"),
        Field("save_every", "time", "output interval (default: the CLI's choice)", check=">0"),
    ),
    "start": (
        Field("state", "str", "base initial state", "rest", choices=("rest", "steady")),
        Field("motor_twist", "angle", "override: twist of the motor coupling φ_m"),
        Field("top_drive_speed", "angular_velocity", "override: ω_t"),
        Field("twist", "angle", "override: string twist φ"),
        Field("bit_speed", "angular_velocity", "override: ω_b"),
        Field("motor_current", "current", "override: armature current i"),
    ),
}
_REQUIRED = ("J_t", "J_b", "k", "c", "c_t", "c_b", "R_b", "wob", "mu_s", "mu_c")
_STATE = ("motor_twist", "top_drive_speed", "twist", "bit_speed", "motor_current")


def load_twodof_scenario(path) -> TwoDOFScenario:
    """Read a 2-DOF scenario (``datasets/scenarios/twodof_*.toml``, TWODOF.md there): tables
    [scenario], [params], [drive], [simulation], [start] with unit-suffixed keys (``J_t_kg_m2``,
    ``wob_kN``, ``omega_rpm``; :mod:`jaxdrill.config`). Any other table is data for the
    reproductions (rock lists, case grids), kept raw in ``meta``. Mistakes raise
    :class:`jaxdrill.config.ConfigError` naming the field."""
    data = config.read_toml(path, "2-DOF scenario file")
    where = f"{path}: "
    for name in data:
        if name not in SCHEMA and isinstance(data[name], dict):
            close = difflib.get_close_matches(name, SCHEMA, 1, cutoff=0.75)
            if close:
                raise ConfigError(f"{where}[{name}]: unknown section. Did you mean "
                                  f"[{close[0]}]? (other tables are kept as data)")
        elif name not in SCHEMA:
            raise ConfigError(f"{where}{name}: top-level keys must be inside a table; "
                              f"sections: {', '.join(f'[{s}]' for s in SCHEMA)}")
    if "params" not in data:
        raise ConfigError(f"{where}[params]: missing; a 2-DOF scenario needs the model's "
                          f"parameters ({', '.join(_REQUIRED)})")
    tab = {}
    for sec, fields in SCHEMA.items():
        try:
            tab[sec] = config.parse_table(data.get(sec, {}), fields, sec)
        except ConfigError as e:
            raise ConfigError(where + str(e)) from None
    pr = tab["params"]
    missing = [n for n in _REQUIRED if pr[n] is None]
    if missing:
        f = next(g for g in SCHEMA["params"] if g.name == missing[0])
        raise ConfigError(f"{where}params.{missing[0]}: missing; write "
                          f"{' or '.join(config.field_keys(f)[:3])} ({f.doc})")
    if pr["friction"] == "smooth" and pr["v_f"] == 0:
        raise ConfigError(f"{where}params.v_f: 0 (a static/dynamic jump) needs "
                          "friction = \"karnopp\"; the smooth law needs v_f > 0")
    dr = tab["drive"]
    if dr["mode"] == "coupled" and pr["k_m"] == 0 and pr["c_m"] == 0:
        raise ConfigError(f"{where}params.k_m: the coupled drive needs a motor coupling; give "
                          "k_m_N_m_per_rad and/or c_m_N_m_s_per_rad > 0")
    friction = pr.pop("friction")
    params = TwoDOF(**{k: float(v) for k, v in pr.items()}, friction=friction)
    mode = dr.pop("mode")
    drive = TwoDOFDrive(mode=mode, **{k: float(v) for k, v in dr.items()})
    st = tab["start"]
    y0 = None
    if st["state"] == "steady" or any(st[k] is not None for k in _STATE):
        base = steady_state(params, drive) if st["state"] == "steady" else at_rest(params,
                                                                                  drive)
        over = [base[i] if st[k] is None else float(st[k]) for i, k in enumerate(_STATE)]
        y0 = jnp.stack([jnp.asarray(v, dtype=float) for v in over])
        if not bool(jnp.all(jnp.isfinite(y0))):
            raise ConfigError(f"{where}start.state: no sliding equilibrium for this drive (it "
                              "cannot overcome the static bit torque); use state = \"rest\"")
    sim = tab["simulation"]
    meta = {k: v for k, v in data.items() if k not in SCHEMA}
    meta["scenario"] = tab["scenario"]
    return TwoDOFScenario(params, drive, float(sim["t1"]), float(sim["dt"]), meta, y0,
                          None if sim["save_every"] is None else float(sim["save_every"]))

