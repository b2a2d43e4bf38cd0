"""Positive-displacement mud motor (PDM) laws, from a datasheet (seed 000, "Mud-motor Integrated
Drilling Simulator").

Rotor speed relative to the stator: ω_r = C1 Q (1 + C2 T + C3 T²), T the torque the rotor
transmits to everything below it (TOB plus the friction of the BHA below the motor);
differential pressure ΔP = C4 T with C4 = ΔP_max / T_stall. C1 is the datasheet's revolutions per
volume (0.28 rev/gal for the 6.75 in 7/8 5.0 stage of seed 000: 320 gpm -> 89.6 rpm). C2, C3 <= 0
come from the performance chart (seed 000 ran with 0).

Stall: the motor cannot deliver more than its stall torque; as T approaches T_stall the rotor
stops and ΔP saturates at the stall pressure (the seal between cavities is lost, fluid bypasses).
The speed factor (1 + C2 T + C3 T²) is multiplied by a smooth stall factor that falls from 1 to 0
over ``stall_width`` [N m] (logistic) around T_stall, so the law is smooth for the solver and its
gradients; :func:`stalled` flags it.

Hydraulic and mechanical power: P_h = ΔP Q, P_m = T ω_r; their ratio is the motor's efficiency
η = T C1 Q (1 + C2 T + C3 T²) / (C4 T Q) = C1 (1 + C2 T + C3 T²) / C4 (per radian, SI).

In the string (:mod:`jaxdrill.forces`): the rotor turns the spring below the stator (an offset
of that spring, :mod:`jaxdrill.springs`) at ω_m relative to the stator, with the rotor angle
θ_m as ODE state; :func:`motor_state` solves the motor law for ω_m at a string state,
:func:`step_extra` supplies ω_m as a bordered unknown of the implicit step
(:class:`jaxdrill.coupling.Extra`, like the controlled top drive's speed) and :func:`advance`
steps θ_m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp

from .coupling import Extra
from .friction import smooth_relu
from .springs import elastic_loads
from .units import to_si

__all__ = ["MotorSpec", "MotorParams", "motor_speed_at", "solve_motor_speed", "pumps_on",
           "rotor_speed", "differential_pressure", "stall_factor", "stalled",
           "standpipe_pressure", "efficiency", "motor_state", "step_extra", "stage_extra",
           "advance", "motor_channels"]


@dataclass(frozen=True)
class MotorSpec:
    """A PDM as a datasheet gives it (SI inside; use :meth:`from_datasheet` for field units).

    Attributes:
        c1: rotor angle per volume [rad/m³] (2π × rev/volume).
        flow_min, flow_max: operating flow range [m³/s].
        dp_max: maximum operating differential pressure (stall pressure) [Pa].
        stall_torque: torque at ``dp_max`` [N m].
        c2: [1/(N m)], c3: [1/(N m)²], performance-chart droop (<= 0).
        stall_width: smoothing width of the stall transition [N m].
    """

    c1: float
    flow_min: float
    flow_max: float
    dp_max: float
    stall_torque: float
    c2: float = 0.0
    c3: float = 0.0
    stall_width: float | None = None

    def __post_init__(self):
        if not self.c1 > 0:
            raise ValueError("motor.rev_per_gal (c1) must be > 0")
        if not (0 <= self.flow_min < self.flow_max):
            raise ValueError("motor flow range: need 0 <= flow_min < flow_max")
        if not self.dp_max > 0:
            raise ValueError("motor.max_differential_pressure must be > 0")
        if not self.stall_torque > 0:
            raise ValueError("motor.stall_torque (torque at max differential pressure) must be "
                             "> 0 [N m]")
        if self.c2 > 0 or self.c3 > 0:
            raise ValueError("motor c2, c3 must be <= 0 (speed falls as torque rises)")
        if self.stall_width is not None and not self.stall_width > 0:
            raise ValueError("motor.stall_width must be > 0 [N m]")
        if self.stall_width is None:
            object.__setattr__(self, "stall_width", 0.02 * self.stall_torque)

    @classmethod
    def from_datasheet(cls, rev_per_gal, flow_range_gpm, max_dp_psi, stall_torque_ft_lbf,
                       c2_per_N_m=0.0, c3_per_N_m2=0.0, **kw) -> MotorSpec:
        """Field-unit datasheet values (rev/gal, gpm, psi, ft·lbf). C2 [1/(N m)] and C3
        [1/(N m)²] are the relative droop of the speed curve, as in the bracket of the law."""
        gal = to_si(1.0, "gpm") * 60.0  # [m³]
        return cls(c1=2 * math.pi * rev_per_gal / gal,
                   flow_min=to_si(flow_range_gpm[0], "gpm"),
                   flow_max=to_si(flow_range_gpm[1], "gpm"),
                   dp_max=to_si(max_dp_psi, "psi"),
                   stall_torque=to_si(stall_torque_ft_lbf, "ft_lbf"),
                   c2=c2_per_N_m, c3=c3_per_N_m2, **kw)

    @property
    def c4(self) -> float:
        """ΔP per torque [Pa/(N m) = 1/m³]."""
        return self.dp_max / self.stall_torque

    def check_flow(self, q):
        """Raise if a scheduled flow rate [m³/s] is outside the datasheet range (0 = pumps off
        is allowed)."""
        q = float(q)
        if q != 0.0 and not (self.flow_min <= q <= self.flow_max):
            raise ValueError(f"motor flow rate {q:.4g} m³/s is outside the datasheet range "
                             f"{self.flow_min:.4g}..{self.flow_max:.4g} m³/s; change the pump "
                             "schedule or the motor")


def stall_factor(torque, stall_torque, width):
    """1 well below stall, 0 beyond it: a logistic step of e-folding ``width`` [N m]."""
    return jax.nn.sigmoid((stall_torque - torque) / width)


def rotor_speed(flow, torque, spec: MotorSpec):
    """Rotor speed relative to the stator [rad/s] at flow [m³/s] and torque [N m]."""
    tp = smooth_relu(torque, spec.stall_width * 1e-3)  # an overrunning rotor (T < 0) runs free
    droop = 1.0 + spec.c2 * tp + spec.c3 * tp**2
    return (spec.c1 * flow * jnp.maximum(droop, 0.0)
            * stall_factor(torque, spec.stall_torque, spec.stall_width))


def differential_pressure(flow_on, torque, spec: MotorSpec):
    """ΔP [Pa] = C4 T, saturating at the stall pressure; ``flow_on`` in 0..1 (pumps off: 0)."""
    t = jnp.minimum(smooth_relu(torque, spec.stall_width * 1e-3), spec.stall_torque)
    return flow_on * spec.c4 * t


def stalled(torque, spec: MotorSpec):
    """True where the motor is stalled: the torque asked of it is at or past stall torque."""
    return torque >= spec.stall_torque


def standpipe_pressure(flow, dp_motor, k_offbottom):
    """SPP [Pa] = k Q² (off-bottom losses, ``k_offbottom`` [Pa s²/m⁶]) + motor ΔP."""
    return k_offbottom * flow**2 + dp_motor


def efficiency(torque, spec: MotorSpec):
    """Mechanical over hydraulic power, T ω_r / (ΔP Q), below stall."""
    return spec.c1 * (1.0 + spec.c2 * torque + spec.c3 * torque**2) / spec.c4


def _f(x):
    return jnp.asarray(x, dtype=float)


class MotorParams(eqx.Module):
    """A motor placed in a model: the datasheet coefficients as JAX arrays (fit, sweep, vmap)
    and ``index``, the spring (element boundary) below the stator where the rotor turns."""

    c1: jnp.ndarray = eqx.field(converter=_f)  # [rad/m³]
    c2: jnp.ndarray = eqx.field(converter=_f)  # [1/(N m)]
    c3: jnp.ndarray = eqx.field(converter=_f)  # [1/(N m)²]
    c4: jnp.ndarray = eqx.field(converter=_f)  # [Pa/(N m)]
    stall_torque: jnp.ndarray = eqx.field(converter=_f)  # [N m]
    stall_width: jnp.ndarray = eqx.field(converter=_f)  # [N m]
    dp_max: jnp.ndarray = eqx.field(converter=_f)  # [Pa]
    k_offbottom: jnp.ndarray = eqx.field(converter=_f)  # SPP = k Q² + ΔP [Pa s²/m⁶]
    index: int = eqx.field(static=True, default=0)

    @classmethod
    def from_spec(cls, spec: MotorSpec, index: int, k_offbottom: float = 0.0) -> MotorParams:
        return cls(c1=spec.c1, c2=spec.c2, c3=spec.c3, c4=spec.c4,
                   stall_torque=spec.stall_torque, stall_width=spec.stall_width,
                   dp_max=spec.dp_max, k_offbottom=k_offbottom, index=int(index))


def pumps_on(flow, q_eps=1e-9):
    """0 with pumps off, ~1 at any working flow [m³/s] (q / (q + q_eps))."""
    q = jnp.maximum(flow, 0.0)
    return q / (q + q_eps)


def solve_motor_speed(mp, flow, t0, a, iterations=60):
    """ω_m with ω_m = ω_r(Q, t0 + a ω_m), a >= 0 [N m s/rad]: the rotor speed when the torque
    it transmits itself depends on it (through the connection's damper and twist). Scalar and
    monotone (dω_r/dT <= 0) with its root in [0, C1 Q]: bisection finds it robustly (Newton
    alone cycles on the stall step); one Newton step from the bracketed root carries the
    implicit-function derivative (the bisection itself is not differentiated)."""
    def g(w):
        return w - rotor_speed(flow, t0 + a * w, mp)

    def bisect(_, lohi):
        lo, hi = lohi
        mid = 0.5 * (lo + hi)
        up = g(mid) > 0
        return jnp.where(up, lo, mid), jnp.where(up, mid, hi)

    hi0 = mp.c1 * jnp.maximum(flow, 0.0) + 1e-12
    lo, hi = jax.lax.fori_loop(0, iterations, bisect,
                               jax.lax.stop_gradient((jnp.zeros(()), hi0)))
    w = jax.lax.stop_gradient(0.5 * (lo + hi))
    return w - g(w) / jax.grad(g)(w)


def motor_speed_at(mp, flow, torque_elastic, c, dw):
    """Rotor speed ω_m relative to the stator with the spring torque
    T = T_el − c (Δω − ω_m) (Δω the elements' relative speed, c the connection's damper)."""
    return solve_motor_speed(mp, flow, torque_elastic - c * dw, c)


# -- the motor in the string (duck-typed on jaxdrill.model.Model and State) -----------------
def motor_state(model, y, flow):
    """(rotor speed relative to the stator [rad/s], motor torque [N m]) at a string state ``y``
    and pump flow [m³/s].

    The torque the rotor transmits is the torque of the spring below the stator, which itself
    depends on the rotor speed through the spring's damper: the scalar equation is solved by
    bracketing (:func:`motor_speed_at`)."""
    j = model.motor.index
    _, q_el = elastic_loads(model, y.u, y.phi, ((j, y.motor),))  # the rotor turns spring j
    q_el_j = q_el[j]
    dw = y.w[j] - y.w[j - 1]
    c = model.c_torsion[j]
    w_m = motor_speed_at(model.motor, flow, q_el_j, c, dw)
    return w_m, q_el_j - c * (dw - w_m)


def step_extra(model, ds, y0, h) -> Extra:
    """The rotor speed ω_m as a bordered unknown of one implicit step of size ``h`` [s] from the
    string state ``y0`` (``ds``: the drive over the step, :class:`jaxdrill.coupling.DriveSample`).
    The motor angle advances by the implicit midpoint rule, θ₁ = θ₀ + h ω_m with
    ω_m = ω_r(Q₁, T(θ_mid)). Newton starts from the motor law at the start of the step (not 0:
    a start far from the root makes the bit's friction-like TOB law flip sign)."""
    return _extra(model, ds.flow1, motor_state(model, y0, ds.flow0)[0], y0.motor, 0.5 * h)


def stage_extra(model, ds, y0, stage) -> Extra:
    """ω_m as the bordered unknown of an implicit stage of the second-order step
    (:class:`jaxdrill.coupling.Stage`; ``ds``: the drive over [t₀, t_j]): the motor law at the
    stage's flow, with the rotor angle θ = θ̂ + alpha ω_m at the stage. Newton starts from the
    motor law at the state before the stage."""
    # (the state before the stage: y₀ at the first, the first stage's at the second)
    z0 = motor_state(model, stage.prev, jnp.where(stage.first, ds.flow0, ds.flow1))[0]
    return _extra(model, ds.flow1, z0, stage.hat(y0.motor, stage.prev.motor), stage.alpha)


def _extra(model, flow1, z0, angle0, angle_coef) -> Extra:
    mp = model.motor
    r_min = jnp.min(jax.lax.stop_gradient(model.contact_radius))
    return Extra(z0=z0, spring=mp.index, angle0=angle0,
                 angle_coef=angle_coef, residual=lambda wm, t: wm - rotor_speed(flow1, t, mp),
                 tol=(1.0 / r_min, 1.0),
                 resolve=lambda q0, a: solve_motor_speed(mp, flow1, q0, a))


def advance(angle0, w_m, h):
    """Rotor angle after a step of size ``h`` [s] at rotor speed ``w_m`` [rad/s]."""
    return angle0 + h * w_m


def motor_channels(model, flow, y, w_m, spring_torque):
    """Output channels of the motor (SI; :data:`jaxdrill.channels.CHANNELS`)."""
    j, mp = model.motor.index, model.motor
    t_m = spring_torque[j]
    dp = differential_pressure(pumps_on(flow), t_m, mp)
    return dict(flow_rate=flow, motor_torque=t_m, motor_speed=w_m, motor_dp=dp,
                standpipe_pressure=standpipe_pressure(flow, dp, mp.k_offbottom),
                stator_speed=y.w[j - 1],
                motor_stalled=(stalled(t_m, mp) & (flow > 0)).astype(float))
