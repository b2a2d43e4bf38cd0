"""Two-degree-of-freedom torsional stick-slip models (seeds 002-004) as first-class scenarios.

Equations (EQUATIONS.md, "Two-degree-of-freedom torsional models"; seed 004 eq. (1)-(3),
seed 003 eq. (5)-(9), seed 002 eq. (3.1)-(3.4) and its appendix A3 code):

    J_t ω̇_t = T_drive − c_t ω_t − k φ − c (ω_t − ω_b)
    J_b ω̇_b = k φ + c (ω_t − ω_b) − c_b ω_b − T_fb(ω_b)
    φ̇ = ω_t − ω_b

with the top drive driven by one of (``TwoDOFDrive.mode``):
- ``"speed"``: ω_t imposed (seed 004 §3.1; the top equation is dropped);
- ``"torque"``: T_drive = T_m imposed (seed 004 §3.2);
- ``"coupled"``: a motor at imposed speed Ω behind a spring-damper, T_drive = k_m φ_m +
  c_m (Ω − ω_t), φ̇_m = Ω − ω_t (seed 002 / Navarro-López & Suárez 2004: J_d is the top inertia,
  k_d, c_d the motor coupling, k_b, c_b the string, c_b1 the bit damping);
- ``"dc"``: DC motor, L di/dt = v − R i − nK ω_t, T_drive = nK i (seed 003 eq. (6)-(9)).

Bit friction: Karnopp (1985) with the velocity-weakening law of seeds 002/004,
μ_b(ω) = μ_c + (μ_s − μ_c) exp(−γ_b |ω| / v_f), T_slip = arm R_b W μ_b + T_cut (``T_cut`` is
seed 003's cutting torque ½ R² ε d; ``arm`` its factor ½ in T_s = ½ N μ R). Smoothing: the
ideal Karnopp law (stuck while |ω_b| < D_v and |T_e| <= T_s) is replaced by

    T_fb(ω) = T_slip(⟨ω⟩) ω / ⟨ω⟩,   ⟨ω⟩ = sqrt(ω² + ε²),   ε = ``width`` [rad/s].

For |ω| >> ε this is the slip law; near zero it is a stiff viscous branch of slope T_s / ε, so
a stuck bit creeps at |ω_b| <= ε |T_e| / T_s and breaks free when |T_e| exceeds T_s, exactly
Karnopp's rule in the limit ε → 0 (the stick band D_v of the papers is 1e-6 rad/s; ε plays its
role). The right-hand side is C∞ (no events, no NaN gradient at ω = 0). Convergence as ε
shrinks against an event-based scipy Karnopp reference: experiments/twodof/convergence.py.

Integration: the stick branch is stiff (slope T_s / (ε J_b)), so the default solver is
:class:`TwoDOFSemiImplicit`: fixed steps, springs by the implicit midpoint / trapezoidal rule,
dampers, friction and the armature circuit backward Euler, the single nonlinear unknown ω_b by
a scalar Newton iteration (the 3x3 linear part is eliminated exactly by Cramer's rule).
Tsit5 / Kvaerno5 may be passed as ``solver=`` for comparison (benchmarks/sweep.py).
"""

from __future__ import annotations

import math
from typing import ClassVar, NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .simulate import Result
from .units import to_si

__all__ = [
    "TwoDOF", "TwoDOFDrive", "TwoDOFSemiImplicit", "TwoDOFScenario", "simulate_twodof",
    "bit_friction", "vector_field", "load_twodof_scenario", "MODES",
]

MODES = ("speed", "torque", "coupled", "dc")


def _arr():
    return eqx.field(converter=jnp.asarray)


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
    gamma_b: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.9)  # decay constant [-]
    v_f: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)  # decay speed [rad/s]
    arm: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)  # T_s = arm μ_s W R_b [-]
    T_cut: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)  # cutting torque [N·m]
    width: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1e-4)  # Karnopp ε [rad/s]
    k_m: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)  # motor coupling [N·m/rad]
    c_m: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)  # motor coupling [N·m·s/rad]
    R_a: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.01)  # armature resistance [Ω]
    L_a: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.005)  # armature inductance [H]
    nK: jnp.ndarray = eqx.field(converter=jnp.asarray, default=43.2)  # gear x motor const [N·m/A]
    eps_rock: jnp.ndarray = eqx.field(converter=jnp.asarray, default=130e6)  # spec. energy [Pa]
    zeta: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.6)  # Detournay ζ [-]


class TwoDOFDrive(eqx.Module):
    """What drives the top: ``mode`` (static) and its set-points (reached after ``ramp`` s)."""

    mode: str = eqx.field(static=True, default="speed")
    omega: jnp.ndarray = eqx.field(converter=jnp.asarray, default=10.0)  # [rad/s] speed/coupled
    torque: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)  # [N·m] torque mode
    voltage: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)  # [V] dc mode
    ramp: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)  # ramp time [s]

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


def bit_friction(p: TwoDOF, w):
    """Smoothed Karnopp bit torque T_fb(ω_b) [N·m] (module docstring)."""
    a = jnp.sqrt(w * w + p.width**2)
    mu = p.mu_c + (p.mu_s - p.mu_c) * jnp.exp(-p.gamma_b * a / p.v_f)
    return (p.arm * p.R_b * p.wob * mu + p.T_cut) * w / a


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
    """dy/dt of the smoothed model (for explicit/implicit diffrax solvers and dense output)."""
    p, d = args
    wt, phi, wb, i = y[1], y[2], y[3], y[4]
    spring = p.k * phi + p.c * (wt - wb)
    dwb = (spring - p.c_b * wb - bit_friction(p, wb)) / p.J_b
    if d.mode == "speed":
        dwt = jax.grad(d.speed)(jnp.asarray(t, dtype=float))
    else:
        dwt = (_drive_torque(p, d, t, y) - p.c_t * wt - spring) / p.J_t
    dphm = d.speed(t) - wt if d.mode == "coupled" else jnp.zeros_like(wt)
    di = (d.set_voltage(t) - p.R_a * i - p.nK * wt) / p.L_a if d.mode == "dc" \
        else jnp.zeros_like(wt)
    return jnp.stack([dphm, dwt, wt - wb, dwb, di])


def _solve3(a, b):
    """Cramer's rule for one 3x3 system (cheap and exact under vmap)."""
    def det(m):
        return (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
                - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
                + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))

    d = det(a)
    return jnp.stack([det(a.at[:, j].set(b)) for j in range(3)]) / d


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


def semi_implicit_step(p: TwoDOF, d: TwoDOFDrive, t0, t1, y0, max_iterations=30, rtol=1e-9,
                       atol=1e-10):
    """One step of the semi-implicit scheme (module docstring). Returns (y1, err) with err <= 1
    when the scalar Newton iteration converged. The iteration runs on constants; one last
    differentiable Newton update gives the implicit-function-theorem derivative."""
    h = t1 - t0

    def setup(p, d, y0):
        a, r = _linear_part(p, d, t0, t1, y0)
        u = _solve3(a, r)
        qv = _solve3(a, jnp.array([0.0, 1.0, 0.0]))

        def g(w):
            return w - u[1] + h * qv[1] * bit_friction(p, w)

        return u, qv, g

    pc, dc, yc = jax.lax.stop_gradient((p, d, y0))
    _, _, gc = setup(pc, dc, yc)
    dg = jax.grad(gc)
    width = jax.lax.stop_gradient(p.width)

    def cond(c):
        k, _, err = c
        return (k < max_iterations) & (err > 1.0)

    def body(c):
        k, w, _ = c
        w_new = w - gc(w) / dg(w)
        w_new = jnp.where((w * w_new < 0) & (jnp.abs(w) > width), 0.0, w_new)
        err = jnp.abs(w_new - w) / (atol + rtol * jnp.abs(w_new))
        return k + 1, w_new, err

    _, w_star, err = jax.lax.while_loop(cond, body, (0, yc[3], jnp.inf))
    w_star = jax.lax.stop_gradient(w_star)
    u, qv, g = setup(p, d, y0)
    wb1 = w_star - g(w_star) / jax.lax.stop_gradient(dg(w_star))
    zz = u - h * bit_friction(p, wb1) * qv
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
    ``args = (params, drive)``."""

    max_iterations: int = eqx.field(static=True, default=30)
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
        result = diffrax.RESULTS.where(err <= 1.0, diffrax.RESULTS.successful,
                                       diffrax.RESULTS.nonlinear_max_steps_reached)
        return y1, None, dict(y0=y0, y1=y1), None, result

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)


def channels(t, y, args):
    """Output channels of one state (SI)."""
    p, d = args
    wt, phi, wb = y[1], y[2], y[3]
    tfb = bit_friction(p, wb)
    tdrv = _drive_torque(p, d, t, y)
    doc = p.wob / (p.R_b * p.zeta * p.eps_rock)  # depth of cut per rev, Detournay W = a ζ ε d
    return {
        "bit_speed": wb, "top_drive_speed": wt, "twist": phi, "tob": tfb,
        "surface_torque": tdrv, "torque_difference": tdrv - tfb, "motor_current": y[4],
        "motor_twist": y[0], "wob": p.wob + 0.0 * wb,
        "rop": doc * jnp.maximum(wb, 0.0) / (2 * jnp.pi),
    }


def initial_state(p: TwoDOF, d: TwoDOFDrive):
    """At rest with the bit stuck, the top drive at its set speed in ``speed`` mode."""
    wt0 = d.speed(0.0) if d.mode == "speed" else jnp.zeros_like(p.J_t)
    z = jnp.zeros_like(p.J_t)
    return jnp.stack([z, wt0 + z, z, z, z])


def simulate_twodof(params: TwoDOF, drive: TwoDOFDrive, t1: float, *, dt: float = 5e-3,
                    save_every: float = 0.05, ts=None, y0=None, solver=None, adjoint=None,
                    throw: bool = True, max_steps: int | None = None, rtol=1e-8,
                    atol=1e-10) -> Result:
    """Simulate the 2-DOF model from ``y0`` (default :func:`initial_state`) to ``t1`` [s].

    Returns a :class:`jaxdrill.Result` with channels bit_speed, top_drive_speed, twist, tob,
    surface_torque, torque_difference (T_drive − T_fb), motor_current, motor_twist, wob, rop.
    ``solver`` defaults to :class:`TwoDOFSemiImplicit` with fixed step ``dt``; any other diffrax
    solver runs with a PID controller (``rtol``, ``atol``).
    """
    if not t1 > 0 or not dt > 0:
        raise ValueError("t1 and dt must be > 0 [s]")
    if ts is None:
        n_out = int(math.floor(t1 / save_every + 1e-9)) + 1
        ts = jnp.linspace(0.0, save_every * (n_out - 1), n_out)
    ts = jnp.asarray(ts, dtype=float)
    y0 = initial_state(params, drive) if y0 is None else jnp.asarray(y0)
    solver = TwoDOFSemiImplicit() if solver is None else solver
    fixed = isinstance(solver, TwoDOFSemiImplicit)
    controller = diffrax.ConstantStepSize() if fixed else diffrax.PIDController(rtol=rtol,
                                                                              atol=atol)
    if max_steps is None:
        max_steps = int(math.ceil(t1 / dt)) + 16 if fixed else 2_000_000
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field), solver, t0=0.0, t1=t1, dt0=dt, y0=y0,
        args=(params, drive), saveat=diffrax.SaveAt(ts=ts, fn=channels),
        stepsize_controller=controller, max_steps=max_steps, throw=False,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint)
    res = Result(ts=ts, channels=sol.ys, result=sol.result,
                 stats={"num_steps": sol.stats["num_steps"]})
    if throw and not isinstance(sol.result._value, jax.core.Tracer):
        if not bool(jnp.all(res.ok)):
            from .simulate import SolveError

            raise SolveError(f"simulate_twodof failed: {res.message}")
    return res


# ----------------------------------------------------------------------------------------------
# scenarios


class TwoDOFScenario(NamedTuple):
    params: TwoDOF
    drive: TwoDOFDrive
    t1: float  # [s]
    dt: float  # [s]
    meta: dict  # name, source and any extra tables (cases), converted to SI


def _si_table(tab: dict) -> dict:
    """Keys ``name__unit = value`` become ``name = to_si(value, unit)``; tables recurse."""
    out = {}
    for key, val in tab.items():
        if isinstance(val, dict):
            out[key] = _si_table(val)
        elif "__" in key and isinstance(val, (int, float, list)):
            name, unit = key.split("__", 1)
            out[name] = to_si(val if not isinstance(val, list) else np.asarray(val, float), unit)
            if isinstance(out[name], np.ndarray):
                out[name] = out[name].tolist()
        else:
            out[key] = val
    return out


def load_twodof_scenario(path) -> TwoDOFScenario:
    """Read ``datasets/scenarios/twodof_*.toml``: tables [scenario], [params], [drive],
    [simulation], and optional extra tables (kept in ``meta``). Keys carry unit suffixes after a
    double underscore (``J_t__kg_m2``, ``wob__kN``); no suffix means SI."""
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib
    with open(path, "rb") as f:
        raw = tomllib.load(f)
    tab = _si_table(raw)
    for need in ("params", "drive"):
        if need not in tab:
            raise ValueError(f"{path}: missing table [{need}]")
    names = set(TwoDOF.__dataclass_fields__)
    bad = set(tab["params"]) - names
    if bad:
        raise ValueError(f"{path}: unknown [params] keys {sorted(bad)}; known: {sorted(names)}")
    params = TwoDOF(**{k: float(v) for k, v in tab["params"].items()})
    dr = dict(tab["drive"])
    drive = TwoDOFDrive(mode=dr.pop("mode", "speed"), **{k: float(v) for k, v in dr.items()})
    sim = tab.get("simulation", {})
    meta = {k: v for k, v in tab.items() if k not in ("params", "drive", "simulation")}
    return TwoDOFScenario(params, drive, float(sim.get("t1", 100.0)), float(sim.get("dt", 5e-3)),
                          meta)
