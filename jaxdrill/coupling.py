"""How the surface and extra unknowns enter one implicit step: the one interface between the
physics providers (:mod:`jaxdrill.forces` for the string and its mud motor,
:mod:`jaxdrill.control` for a controlled top drive and the autodriller) and the numerics of
:mod:`jaxdrill.solver`.

- :class:`DriveSample`: what a step [t₀, t₁] reads from the drive, sampled once
  (:func:`sample_drive`).
- :class:`Extra`: a scalar unknown z solved together with the string's velocities, bordering
  the block-tridiagonal Newton system with one row and column. It drives one end of one torsional
  spring (the top drive's speed drives spring 0; the mud motor's rotor speed relative to the
  stator drives the spring below the stator) and carries its own residual equation.
- :class:`StepHooks`: the surface's part of a step (block kinematics, the prescribed drive-side
  speed, its extras and the update of its own state).
- :class:`Stage`: which implicit stage of the second-order step is being solved (its end time,
  its weights and the state at the stage before it), for the physics providers that advance
  their own states stage by stage (:func:`sample_stages` samples the drive for it).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp

__all__ = ["DriveSample", "sample_drive", "sample_stages", "Extra", "StepHooks",
           "prescribed_hooks", "Stage"]


class DriveSample(NamedTuple):
    """What one step [t₀, t₁] reads from the drive: ``block`` = (b₀, b₁, b_mid, v_block(t₁)),
    the top-drive angle at t₀ and t₁ and speed at t₁, and the pump flow at t₀ and t₁."""

    block: tuple
    a0: jnp.ndarray
    a1: jnp.ndarray
    w1: jnp.ndarray
    flow0: jnp.ndarray
    flow1: jnp.ndarray


def sample_drive(drive, t0, t1) -> DriveSample:
    """The drive over one step, one knot search per schedule (the step's Newton iterations
    and its differentiable update read these values; evaluated once, the step's traced
    program is smaller)."""
    v, b = drive.block_velocity.sample(jnp.stack([t0, t1, 0.5 * (t0 + t1)]))
    w, a = drive.rotary_speed.sample(jnp.stack([t0, t1]))
    q = drive.flow_at(jnp.stack([t0, t1])) * jnp.ones(2)
    return DriveSample((b[0], b[1], b[2], v[1]), a[0], a[1], w[1], q[0], q[1])


def sample_stages(drive, t0, t_stages) -> DriveSample:
    """The drive over [t₀, t_j] for each stage end t_j (one knot search per schedule for all
    stages), as one DriveSample whose leaves have a leading stage axis (the stages run as a
    ``lax.scan`` over it); its block mid-point entry is the block travel at t_j itself (an
    implicit stage evaluates its forces at its end time)."""
    ts = jnp.stack([t0, *t_stages])
    v, b = drive.block_velocity.sample(ts)
    w, a = drive.rotary_speed.sample(ts)
    q = drive.flow_at(ts) * jnp.ones(ts.shape)
    k = ts.shape[0] - 1

    def start(x):
        return jnp.broadcast_to(x[0], (k,))

    return DriveSample((start(b), b[1:], b[1:], v[1:]), start(a), a[1:], w[1:], start(q), q[1:])


class Stage(NamedTuple):
    """One implicit stage Y = Ŷ + alpha f(t₀ + tau, Y) of the two-stage SDIRK step
    (:mod:`jaxdrill.solver`). Every stage-wise advanced quantity y (an angle, a velocity, a
    controller state, written absolute, i.e. without the drive's own travel) has the hat
    Ŷ = y₀ at the first stage and Ŷ = y₀ + kappa (Y₁ − y₀) at the second, Y₁ its value at the
    first stage (``prev``: the whole state there; ``prev_tau``: the first stage's length). Both
    stages have the same alpha, and the first ends at t₀ + alpha.

    The two stages are one compiled program run twice (a ``lax.scan`` of length 2 in
    :func:`jaxdrill.solver.semi_implicit_step`), so what tells them apart is data, not Python
    structure: at the first stage ``prev`` is y₀ itself, ``kappa`` is 0 and ``first`` is true
    (a provider whose first stage differs in more than the hat selects with ``first``)."""

    tau: jnp.ndarray  # t_j − t₀ [s]
    alpha: jnp.ndarray  # weight of the stage's own rate [s]
    kappa: jnp.ndarray  # 0 at the first stage
    prev: object  # the state at the first stage (y₀ at the first stage itself)
    prev_tau: jnp.ndarray  # the first stage's tau
    first: jnp.ndarray  # bool: the first stage

    def hat(self, y0, y_prev):
        """Ŷ = y₀ + kappa (Y₁ − y₀) of a quantity with start value ``y0`` and first-stage value
        ``y_prev`` (y₀ at the first stage, where kappa is 0)."""
        return y0 + self.kappa * (y_prev - y0)


class Extra(NamedTuple):
    """A bordered scalar unknown z of the implicit step, coupled into the torsional chain
    through one spring: the spring's drive-side end turns at z, at the midpoint angle
    ``angle0 + angle_coef * z`` (so the spring's torque gains k_s (angle0 + angle_coef z) +
    c_s z).

    ``residual(z, q_s)`` is its own equation (q_s the torque of that spring at the midpoint /
    new velocities); ``resolve(q_s at z = 0, a)``, when given, returns the exact z for the
    current velocities (a = ∂q_s/∂z), re-solved before each Newton update (the mud motor's
    bracketed solve). ``tol`` = (w_a, w_r): the step converged in z when
    |Δz| <= w_a atol + w_r rtol |z|."""

    z0: jnp.ndarray
    spring: int
    angle0: jnp.ndarray
    angle_coef: jnp.ndarray
    residual: Callable
    tol: tuple
    resolve: Callable | None = None


class StepHooks(NamedTuple):
    """How the surface enters one implicit step (the prescribed drive, or surface control).

    ``string``: the string State at t₀; ``block``: (b₀, b₁, b_mid, v_block(t₁)), the block
    travel and velocity over the step; ``w_top``: the prescribed drive-side speed of spring 0
    at t₁ (0 when an extra unknown drives it); ``extras``: bordered unknowns (:class:`Extra`);
    ``finish(y1, x1, z1)``: the step's new state from the new string State, velocities and
    the hooks' extras (None: the string State is the state)."""

    string: object
    block: tuple
    w_top: jnp.ndarray
    extras: tuple = ()
    finish: Callable | None = None


def prescribed_hooks(ds: DriveSample, y0) -> StepHooks:
    """The core simulator's surface: block and top-drive rotation prescribed by the drive."""
    return StepHooks(y0, ds.block, ds.w1)
