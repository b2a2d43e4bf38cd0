"""The force balance of the lumped string: written once, called by the continuous vector field
(diffrax and scipy references, linearisation) and by the implicit step of
:mod:`jaxdrill.solver` alike.

Forces on element i (down and clockwise positive; :mod:`jaxdrill.model` for the topology):

    m v̇ = −T_i + T_{i+1} + W cos I − F_fric,ax − c_bh,ax v + F_fluid  (− WOB − F_jet at the bit)
    J ω̇ =  Q_i − Q_{i+1} − r F_fric,tan − c_bh,t r² ω                    (− TOB at the bit)

- springs (:mod:`jaxdrill.springs`): elastic at the positions q = (u, φ), structural damping at
  the velocities x = (v, ω), with the drive side of spring 0 at the top kinematics (:class:`Top`)
  and offsets where a spring's drive side turns by itself (top drive, mud motor);
- gravity W cos I and the soft-string normal force F_n (:mod:`jaxdrill.contact`) are *lagged*
  (:class:`Lagged`, :func:`lagged`): evaluated at a given position (the current state in the
  vector field, the predicted midpoint in the implicit step);
- contact friction and borehole drag (:func:`jaxdrill.contact.contact_forces`) at the
  velocities, with the lagged normal force;
- the bit (:func:`jaxdrill.bit.bit_forces`) at the bit depth from q and the bit's velocities;
- with a fluid (``Model.fluid``, :func:`fluid_forces`): the annular fluid's axial force on each
  element at its own velocity and the pump flow (:func:`jaxdrill.hydraulics.element_fluid_drag`,
  hole diameter at the lagged depth) and the jets' push ρ Q²/A on the bit
  (:func:`jaxdrill.hydraulics.jet_force`). ``build_model`` then sets the axial borehole
  damping c_bh,ax to 0 unless it is given: the seed's c_a is a stand-in for the same mud drag.

A new force is one function in one module, added here: in :func:`net_forces`, and beside it in
:func:`local_jacobian` if it depends nonlinearly on an element's own velocity (the implicit
step's Newton matrix takes its block diagonal from there).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import bit as bitlaw
from . import hydraulics as hyd
from . import motor as pdm
from .contact import (
    Geometry,
    contact_forces,
    contact_forces_at,
    geometry,
    normal_force_and_cos_inc,
    weight_normal_force_at,
)
from .model import State
from .springs import elastic_loads, node_from_springs, spring_loads

__all__ = ["Top", "Lagged", "Forces", "lagged", "net_forces", "local_jacobian", "string_rates",
           "vector_field", "step_extras", "finish_step", "fluid_drag", "fluid_forces",
           "stage_extras", "stage_surface", "finish_stage"]


class Top(NamedTuple):
    """Kinematics of the drive side of the chain: block travel [m] and velocity [m/s] (down
    positive), the drive-side speed of spring 0 [rad/s], and offsets (spring, angle [rad],
    speed [rad/s]) of springs whose drive side turns by itself (:mod:`jaxdrill.springs`)."""

    block: jnp.ndarray
    v: jnp.ndarray
    w: jnp.ndarray
    offsets: tuple = ()


class Lagged(NamedTuple):
    """Quantities evaluated at a given position and held over the velocities: the contact
    geometry (friction coefficients by depth), gravity along the axis [N] and the contact
    normal force [N] of each element; with a fluid, the pump flow [m³/s] and each element's
    hole diameter [m] (casing ID or open hole by depth)."""

    geo: Geometry
    gravity: jnp.ndarray
    normal_force: jnp.ndarray
    flow: jnp.ndarray | float = 0.0
    hole: jnp.ndarray | None = None


class Forces(NamedTuple):
    axial: jnp.ndarray  # net axial force on each element [N]
    torsional: jnp.ndarray  # net torque on each element [N m]
    tension: jnp.ndarray  # spring tensions [N]
    torque: jnp.ndarray  # spring torques [N m]
    wob: jnp.ndarray  # [N]
    tob: jnp.ndarray  # [N m]
    cut: jnp.ndarray  # depth of cut per blade d [m]


def lagged(model, block, u, s, v_bit, w_bit, flow=0.0) -> Lagged:
    """Gravity and normal force at block travel ``block`` and displacements ``u``; ``s`` the
    rock surface and the bit's velocities give the elastic WOB at the bottom of the string;
    ``flow`` [m³/s] the pump flow (used with a fluid; the implicit step passes its end value).
    Friction coefficients and the hole diameter jump at the shoe: they carry no depth
    derivative (gravity and the normal force carry theirs)."""
    geo = geometry(model, block, jax.lax.stop_gradient(u))
    if model.normal_force_law == "weight_only":
        fn = weight_normal_force_at(model, block, u)
        cos_inc = model.tangent(model.element_md(block, u))[:, 2]
    else:
        t_el, _ = elastic_loads(model, u, jnp.zeros_like(u))
        _, _, d, k_wob = bitlaw.bit_forces(model, s, model.bit_depth(block, u), v_bit, w_bit)
        fn, cos_inc = normal_force_and_cos_inc(model, block, u, t_el, k_wob * d)
    gravity = model.weight * cos_inc if model.axial_gravity else jnp.zeros(model.n)
    if model.fluid is None:
        return Lagged(geo, gravity, fn)
    hole = model.hole_at(model.element_md(block, jax.lax.stop_gradient(u)))
    return Lagged(geo, gravity, fn, jnp.asarray(flow, float), hole)


def fluid_drag(model, lag: Lagged, v):
    """The annular fluid's axial force on each element [N] (down positive) at velocities ``v``
    [m/s] and the lagged pump flow and hole diameters (:func:`jaxdrill.hydraulics.
    element_fluid_drag`, body and tool joints); elementwise in v."""
    fl = model.fluid
    h = fl.hydraulics
    return hyd.element_fluid_drag(v, lag.flow, fl.od, fl.od_tj, fl.tj_share, lag.hole,
                                  model.length, h.annulus_fluid, h.v_reg)


def fluid_forces(model, lag: Lagged, v):
    """:func:`fluid_drag` plus the jets' push up on the bit, ρ Q²/A
    (:func:`jaxdrill.hydraulics.jet_force`) [N], down positive."""
    h = model.fluid.hydraulics
    jets = hyd.jet_force(lag.flow, h.tfa, h.pipe_fluid.density)
    return fluid_drag(model, lag, v) - jets * _at_bit(model)


def net_forces(model, q, x, top: Top, s, lag: Lagged) -> Forces:
    """Net force and torque on every element at positions ``q`` = (u, φ) and velocities
    ``x`` = (v, ω), with the drive side at ``top``, rock surface ``s`` and lagged ``lag``."""
    (u, phi), (v, w) = q, x
    tension, torque = spring_loads(model, u, phi, v, w, top.v, top.w, top.offsets)
    fa, fq = node_from_springs(tension, torque)
    ca, cq = contact_forces(model, lag.geo, lag.normal_force, v, w)
    wob, tob, d, _ = bitlaw.bit_forces(model, s, model.bit_depth(top.block, u), v[-1], w[-1])
    at_bit = _at_bit(model)
    fa = fa + lag.gravity + ca + (-wob) * at_bit
    if model.fluid is not None:
        fa = fa + fluid_forces(model, lag, v)
    fq = fq + cq + (-tob) * at_bit
    return Forces(fa, fq, tension, torque, wob, tob, d)


def _at_bit(model):
    return jnp.zeros(model.n).at[-1].set(1.0)  # (one-hot sums fuse; a scatter does not)


def local_jacobian(model, x, top: Top, s, lag: Lagged, bit_displacement):
    """The 2x2 diagonal blocks (N, force, velocity) of ∂(net forces)/∂(v, ω) that are
    nonlinear and local to each element (contact friction and borehole drag with the lagged
    normal force, the fluid drag, the bit on the last element): the implicit step's Newton
    matrix adds the spring chain's constant part. ``bit_displacement(v_bit)``: the bit
    element's displacement u as a function of its new velocity (the scheme's position map);
    ``s`` the rock surface, or a function ``s(u_bit, w_bit)`` where the scheme advances it with
    the bit (a stage of the second-order step, :func:`stage_surface`). A force added to
    :func:`net_forces` that depends nonlinearly on an element's own velocity is added here too
    (tests/test_block_solve.py checks this matrix against a dense Jacobian of the step)."""
    geo, fn = lag.geo, lag.normal_force
    jl = jax.vmap(jax.jacfwd(lambda v, w, i: jnp.stack(
        contact_forces_at(model, geo, fn, v, w, i)), argnums=(0, 1)))(
        x[:, 0], x[:, 1], jnp.arange(model.n))
    jloc = jnp.stack([jl[0], jl[1]], axis=-1)

    def bit(vb, wb):
        ub = bit_displacement(vb)
        xb = model.bit_depth(top.block, jnp.reshape(ub, (1,)))
        wob, tob, _, _ = bitlaw.bit_forces(model, s(ub, wb) if callable(s) else s, xb, vb, wb)
        return jnp.stack([-wob, -tob])

    jb = jax.jacfwd(bit, argnums=(0, 1))(x[-1, 0], x[-1, 1])
    jloc = jloc.at[-1].add(jnp.stack(jb, axis=-1))
    if model.fluid is not None:  # elementwise in v: one JVP gives the diagonal
        _, dd = jax.jvp(lambda vv: fluid_drag(model, lag, vv), (x[:, 0],),
                        (jnp.ones(model.n),))
        jloc = jloc.at[:, 0, 0].add(dd)
    return jloc


def string_rates(model, y: State, top: Top, w_ref, flow) -> tuple[State, Forces]:
    """dy/dt of the string state for the drive-side kinematics ``top``; twist φ is relative to
    a reference rotation turning at ``w_ref`` [rad/s] (the prescribed top-drive speed, or a
    controlled top drive's set-point). With a mud motor its rotor speed is solved here and its
    offset added to ``top``."""
    w_m = None
    if model.motor is not None:
        w_m, _ = pdm.motor_state(model, y, flow)
        top = top._replace(offsets=top.offsets + ((model.motor.index, y.motor, w_m),))
    lag = lagged(model, top.block, y.u, y.s, y.v[-1], y.w[-1], flow)
    f = net_forces(model, (y.u, y.phi), (y.v, y.w), top, y.s, lag)
    xb = model.bit_depth(top.block, y.u)
    rates = State(u=y.v - top.v, phi=y.w - w_ref, v=f.axial / model.mass,
                  w=f.torsional / model.inertia,
                  s=bitlaw.surface_rate(model, y.s, f.cut, y.w[-1], xb), motor=w_m)
    return rates, f


def vector_field(t, y: State, args):
    """dy/dt of the continuous model with the drive prescribed; ``args = (model, drive)`` or
    ``(model, drive, None)``. For diffrax/scipy references and linearisation (surface control:
    :func:`jaxdrill.control.vector_field`)."""
    model, drive = args[0], args[1]
    w_td = drive.rotary_speed(t)
    top = Top(drive.block_displacement(t), drive.block_velocity(t), w_td)
    return string_rates(model, y, top, w_td, drive.flow_at(t))[0]


def step_extras(model, ds, y0: State, h) -> tuple:
    """Bordered unknowns the string itself adds to an implicit step (the mud motor's rotor
    speed, :func:`jaxdrill.motor.step_extra`)."""
    return () if model.motor is None else (pdm.step_extra(model, ds, y0, h),)


def finish_step(model, y0: State, u1, phi1, v1, w1, z, block0, block1, h) -> State:
    """The string state at the end of a step from the new positions and velocities: the rock
    surface by its exact step (:func:`jaxdrill.bit.surface_step`, bit depth linear between the
    block travels ``block0`` and ``block1``), the motor angle by :func:`jaxdrill.motor.advance`
    (``z``: this model's bordered unknowns, :func:`step_extras`)."""
    xb0 = model.bit_depth(block0, y0.u)
    xb1 = model.bit_depth(block1, u1)
    s1 = bitlaw.surface_step(model, y0.s, xb0, xb1, w1[-1], h)
    motor = None if model.motor is None else pdm.advance(y0.motor, z[0], h)
    return State(u=u1, phi=phi1, v=v1, w=w1, s=s1, motor=motor)


# -- the string in a stage of the second-order step (jaxdrill.coupling.Stage) ------------------
def stage_extras(model, ds, y0: State, stage) -> tuple:
    """Bordered unknowns of the string in an implicit stage (the mud motor's rotor speed,
    :func:`jaxdrill.motor.stage_extra`); ``ds``: the drive over [t₀, t_j]."""
    return () if model.motor is None else (pdm.stage_extra(model, ds, y0, stage),)


def stage_surface(model, y0: State, stage, block0, block):
    """The rock surface at the end of a stage as a function ``s(u_bit, w_bit)`` of the bit
    element's displacement and speed there (:func:`jaxdrill.bit.surface_at_stage`; block
    travel ``block0`` at t₀ and ``block`` at the stage). Transport cells: the wrap-around
    surface is predicted from the last known rate (at t₀ for the first stage, the first stage's
    for the second: second order)."""
    xb0 = model.bit_depth(block0, y0.u)
    w0 = y0.w[-1]
    s_hat = stage.hat(y0.s, stage.prev.s)
    if model.surface_cells == 1:
        ahead = None
    else:
        # first stage: at the rate at t₀; second: from the first stage, at its rate
        # (Y₁ − y₀)/alpha (the stages share alpha)
        _, _, d0, _ = bitlaw.bit_forces(model, y0.s, xb0, y0.v[-1], w0)
        rate0 = bitlaw.surface_rate(model, y0.s, d0, w0, xb0)
        s1 = stage.prev.s[-1]
        ahead = jnp.where(stage.first, y0.s[-1] + stage.tau * rate0[-1],
                          s1 + (stage.tau - stage.prev_tau) * (s1 - y0.s[-1]) / stage.alpha)

    def surface(u_bit, w_bit):
        return bitlaw.surface_at_stage(model, y0.s, xb0, w0,
                                       model.bit_depth(block, jnp.reshape(u_bit, (1,))),
                                       w_bit, stage.tau, s_hat, stage.alpha, ahead)

    return surface


def finish_stage(model, y0: State, stage, u, phi, v, w, z, s) -> State:
    """The string state at the end of a stage from its positions, velocities, rock surface and
    this model's bordered unknowns ``z`` (:func:`stage_extras`): the motor angle
    θ = θ̂ + alpha ω_m (:func:`jaxdrill.motor.advance`)."""
    motor = None if model.motor is None else pdm.advance(
        stage.hat(y0.motor, stage.prev.motor), z[0], stage.alpha)
    return State(u=u, phi=phi, v=v, w=w, s=s, motor=motor)
