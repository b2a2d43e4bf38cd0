"""Output channels of every model: name, SI unit and meaning, in one table, and their values
for a string state (:func:`string_channels`, the ``fn`` of ``diffrax.SaveAt``).

``Result.to_pandas`` names its columns ``<name>_<unit>``; the CLI, the plots and the calibration
(``calibration/``, which maps measured log channels onto these names) read units from here.
Element channels (``element_*``) are (time, element) arrays, element 1 at the top.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["Channel", "CHANNELS", "unit_of", "column_name", "string_channels",
           "surface_channels", "warn_if_buckled"]


class Channel(NamedTuple):
    unit: str  # SI unit suffix (a name of jaxdrill.units.UNITS, or "1" for a ratio/flag)
    doc: str
    model: str  # "string" (jaxdrill.simulate), "control", "motor", "fluid" or "twodof"


# "fluid": models with a mud motor or a circulating fluid (build_model(hydraulics=...))
_S, _C, _M, _F, _T = "string", "control", "motor", "fluid", "twodof"

CHANNELS: dict[str, Channel] = {
    # surface
    "hookload": Channel("N", "tension at the top of the string plus the block weight", _S),
    "surface_torque": Channel("N_m", "torque at the top of the string (top-drive output)", _S),
    "top_drive_speed": Channel("rad_per_s", "top-drive rotary speed, clockwise positive", _S),
    "block_velocity": Channel("m_per_s", "block velocity, down positive", _S),
    "block_position": Channel("m", "block travel since t = 0, down positive (a log's block "
                              "height is up positive: calibration converts once)", _S),
    "top_drive_angle": Channel("rad", "top-drive angle since t = 0", _S),
    # downhole
    "bit_depth": Channel("m", "bit measured depth", _S),
    "hole_depth": Channel("m", "hole measured depth (deepest rock surface or the bit)", _S),
    "wob": Channel("N", "weight on bit", _S),
    "tob": Channel("N_m", "torque on bit", _S),
    "doc": Channel("m", "depth of cut per revolution", _S),
    "bit_speed": Channel("rad_per_s", "bit rotary speed", _S),
    "bit_velocity": Channel("m_per_s", "bit axial velocity, down positive", _S),
    "rop": Channel("m_per_s", "rate of penetration (rock cut per second)", _S),
    # per element
    "element_velocity": Channel("m_per_s", "axial velocity of each element", _S),
    "element_speed": Channel("rad_per_s", "rotary speed of each element", _S),
    "element_tension": Channel("N", "mean axial force of each element (tension positive)", _S),
    "element_torque": Channel("N_m", "mean torque of each element", _S),
    "element_md": Channel("m", "centre measured depth of each element", _S),
    "element_normal_force": Channel("N", "wall contact (normal) force of each element", _S),
    "element_friction_force": Channel("N", "axial contact friction on each element, down "
                                      "positive (borehole damping and fluid drag not "
                                      "included)", _S),
    "element_friction_torque": Channel("N_m", "contact friction torque on each element, "
                                       "clockwise positive (borehole damping not included)",
                                       _S),
    "element_buckling": Channel("1", "buckling state of each element: 0 none, 1 sinusoidal, "
                                "2 helical (compression against jaxdrill.buckling's critical "
                                "loads at the element's depth)", _S),
    "element_compression_ratio": Channel("1", "compression (minus element_tension) over the "
                                         "critical sinusoidal load: > 1 buckled", _S),
    # surface control (jaxdrill.control)
    "top_drive_torque": Channel("N_m", "top-drive motor torque", _C),
    "top_drive_speed_setpoint": Channel("rad_per_s", "speed set-point of the top drive", _C),
    "top_drive_integral": Channel("N_m", "integral term of the top-drive PI controller", _C),
    "wob_estimate": Channel("N", "surface WOB estimate: off-bottom hookload minus hookload", _C),
    # mud motor (jaxdrill.motor)
    "flow_rate": Channel("m3_per_s", "pump flow rate through the string", _F),
    "motor_torque": Channel("N_m", "torque the rotor transmits", _M),
    "motor_speed": Channel("rad_per_s", "rotor speed relative to the stator", _M),
    "motor_dp": Channel("Pa", "motor differential pressure", _M),
    "standpipe_pressure": Channel("Pa", "standpipe pressure: with a fluid the circulating "
                                  "losses (surface + pipe + bit + annulus) plus the motor ΔP "
                                  "(jaxdrill.hydraulics.circulating); without, the motor's "
                                  "k Q² + ΔP", _F),
    "stator_speed": Channel("rad_per_s", "rotary speed of the stator (string above the motor)",
                            _M),
    "motor_stalled": Channel("1", "1 while the motor is stalled", _M),
    # two-degree-of-freedom torsional models (jaxdrill.twodof)
    "twist": Channel("rad", "twist of the string spring, top minus bit angle", _T),
    "torque_difference": Channel("N_m", "drive torque minus bit torque", _T),
    "motor_current": Channel("A", "DC motor armature current", _T),
    "motor_twist": Channel("rad", "twist of the motor coupling", _T),
}


def unit_of(name: str) -> str:
    """SI unit suffix of channel ``name`` ("" when the name is not a known channel)."""
    ch = CHANNELS.get(name)
    return ch.unit if ch is not None else ""


def column_name(name: str, element: int | None = None) -> str:
    """Table column of a channel: ``hookload_N``, ``element_speed_rad_per_s_3``."""
    unit = unit_of(name)
    base = f"{name}_{unit}" if unit else name
    return base if element is None else f"{base}_{element}"


def string_channels(model, drive, t, y, block, v_td, w_td, td_angle=0.0):
    """Channels of a string state for given top-drive kinematics: block travel [m], block
    velocity [m/s], top-drive speed [rad/s] and its angle ``td_angle`` [rad] relative to the
    drive schedule (0 when prescribed; a controlled top drive lags or leads it)."""
    import jax.numpy as jnp

    from . import bit as bitlaw
    from . import forces
    from . import hydraulics as hyd
    from . import motor as pdm
    from .buckling import buckling_state, element_critical_loads
    from .friction import contact_friction
    from .springs import spring_loads

    flow = drive.flow_at(t)
    offsets = ((0, td_angle, 0.0),)
    w_m = None
    if model.motor is not None:
        w_m, _ = pdm.motor_state(model, y, flow)
        offsets = offsets + ((model.motor.index, y.motor, w_m),)
    tension, torque = spring_loads(model, y.u, y.phi, y.v, y.w, v_td, w_td, offsets)
    xb = model.bit_depth(block, y.u)
    wob, tob, d, _ = bitlaw.bit_forces(model, y.s, xb, y.v[-1], y.w[-1])
    # loads at element centres: mean of the springs above and below (the bit below the last)
    below_t = jnp.concatenate([tension[1:], -jnp.reshape(wob, (1,))])
    below_q = jnp.concatenate([torque[1:], jnp.reshape(tob, (1,))])
    md = model.element_md(block, y.u)
    t_mean = 0.5 * (tension + below_t)
    # contact: the force balance's own normal force and friction law (jaxdrill.forces)
    lag = forces.lagged(model, block, y.u, y.s, y.v[-1], y.w[-1], flow)
    r = model.contact_radius
    f_ax, f_tan = contact_friction(y.v, y.w * r, lag.normal_force, lag.geo.mu_s, lag.geo.mu_k,
                                   model.v_stribeck, model.v_reg)
    # buckling at the elements' current depth (jaxdrill.buckling)
    half = 0.5 * model.length
    clearance = jnp.maximum(0.5 * (model.hole_at(md) - model.buckling_od), 1e-4)
    f_sin, f_hel = element_critical_loads(model.bending_stiffness, model.buckling_weight,
                                          clearance, model.tangent(md - half),
                                          model.tangent(md + half), model.length)
    compression = -t_mean
    out = dict(
        hookload=tension[0] + model.block_weight,
        surface_torque=torque[0],
        top_drive_speed=w_td,
        block_velocity=v_td,
        block_position=block,
        top_drive_angle=drive.rotation(t) + td_angle,
        bit_depth=xb,
        hole_depth=jnp.maximum(jnp.max(y.s), xb),
        wob=wob,
        tob=tob,
        doc=model.n_blades * d,
        bit_speed=y.w[-1],
        bit_velocity=y.v[-1],
        rop=bitlaw.cut_rate(model, d, y.w[-1]),
        element_velocity=y.v,
        element_speed=y.w,
        element_tension=t_mean,
        element_torque=0.5 * (torque + below_q),
        element_md=md,
        element_normal_force=lag.normal_force,
        element_friction_force=f_ax,
        element_friction_torque=f_tan * r,
        element_buckling=buckling_state(compression, f_sin, f_hel).astype(float),
        element_compression_ratio=compression / f_sin,
    )
    if model.motor is not None:
        out.update(pdm.motor_channels(model, flow, y, w_m, torque))
    if model.fluid is not None:  # SPP from the circulating losses along the elements
        dp = out["motor_dp"] if model.motor is not None else 0.0
        parts = hyd.circulating(model.fluid.hydraulics, model.flow_path(block, y.u), flow, dp,
                                y.v)
        out.update(flow_rate=flow, standpipe_pressure=parts["spp"])
    return out


def warn_if_buckled(result, stacklevel: int = 2) -> bool:
    """Warn (``UserWarning``) when a result's ``element_buckling`` channel shows an element
    whose compression exceeded its critical sinusoidal load; naming the first element and time.
    Returns whether it warned (False without the channel, or while traced)."""
    import warnings

    import jax
    import numpy as np

    ch = result.channels.get("element_buckling") if isinstance(result.channels, dict) else None
    if ch is None or isinstance(ch, jax.core.Tracer):
        return False
    state = np.asarray(ch)
    if state.ndim != 2:
        return False
    # samples after a failed solve are inf (diffrax fills them): not a buckled string
    finite = np.all(np.isfinite(state), axis=1)
    md_ch = result.channels.get("element_md")
    if md_ch is not None:
        finite &= np.all(np.isfinite(np.asarray(md_ch)), axis=1)
    state = np.where(finite[:, None], state, 0)
    if not np.any(state >= 1):
        return False
    ti, ei = np.argwhere(state >= 1)[0]
    ratio = result.channels.get("element_compression_ratio")
    how = "" if ratio is None else f" ({float(np.asarray(ratio)[ti, ei]):.2f} x F_sin)"
    md = result.channels.get("element_md")
    where = "" if md is None else f" at md {float(np.asarray(md)[ti, ei]):.0f} m"
    n_el = int(np.any(state >= 1, axis=0).sum())
    helical = ", some helically" if np.any(state >= 2) else ""
    t = float(np.asarray(result.ts)[ti])
    warnings.warn(f"buckling: element {ei + 1}{where} is compressed above its critical "
                  f"sinusoidal load{how} at t = {t:.2f} s; {n_el} element(s) "
                  f"buckle during the run{helical} (channels element_buckling, "
                  "element_compression_ratio; jaxdrill.buckling)", stacklevel=stacklevel + 1)
    return True


def surface_channels(t, y, args):
    """Output channels at time t (SI) with the drive prescribed; ``args = (model, drive, ...)``."""
    model, drive = args[0], args[1]
    return string_channels(model, drive, t, y, drive.block_displacement(t),
                           drive.block_velocity(t), drive.rotary_speed(t))
