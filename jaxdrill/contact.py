"""Contact of the string with the wall: the soft-string normal force, written once.

Soft-string model (Johancsik, Friesen & Dawson 1984, SPE 11380, their eq. 1) in vector form: an
element between unit tangents t_top and t_bottom, under mean axial tension T and with weight
W_⊥ across its axis (buoyed weight times ĝ − (ĝ·t) t), presses on the wall with

    F_n = | T (t_bottom − t_top) + W_⊥ |,

which is sqrt((T Δφ sin ī)² + (T Δi + w ΔL sin ī)²) for small angles; the sign of the Δi term
(build vs drop) comes out of the geometry. In a straight hole it is the seed's B_f m g sin I.
The steady torque-and-drag model (:mod:`jaxdrill.tnd`) and the dynamic model both call
:func:`soft_string_normal_force`.

For the dynamic model this module also holds each element's contact geometry at its current
measured depth (:func:`geometry`: inclination, tangent change, cross-axis gravity, the cased or
open-hole friction coefficients; the geometry table is looked up by :func:`table_tangent`), the
normal force with its cheap many-tangent derivative (:func:`normal_force_at`) and the contact
law with borehole drag per element (:func:`contact_forces`: Stribeck friction from
:mod:`jaxdrill.friction`, opposing the resultant sliding velocity).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero

from ._ad import elementwise_jvp
from .friction import contact_friction

__all__ = ["soft_string_normal_force", "soft_string_force_vector", "contact_norm",
           "NORMAL_FORCE_FLOOR", "Geometry", "geometry", "table_tangent", "in_casing",
           "mean_tension", "normal_force_at", "normal_force_and_cos_inc",
           "weight_normal_force_at", "contact_forces", "contact_forces_at", "contact_law"]

# [N] regularisation of |.|: keeps the gradient finite where the force vanishes (a vertical,
# straight element); far below any load of interest (steady T&D stays exact to 1e-9 N m in a
# vertical hole)
NORMAL_FORCE_FLOOR = 1e-12


def soft_string_force_vector(tension, dtangent, weight_perp, axis=-1):
    """The wall reaction vector T (t_bottom − t_top) + W_⊥ [N], its three components along
    ``axis`` of ``dtangent`` and ``weight_perp`` (the last by default)."""
    return jnp.expand_dims(jnp.asarray(tension), axis) * dtangent + weight_perp


def contact_norm(f, axis=-1):
    """|f| over ``axis`` (the last by default), rounded at zero by :data:`NORMAL_FORCE_FLOOR`
    [N]."""
    return jnp.sqrt(jnp.sum(f * f, axis=axis) + NORMAL_FORCE_FLOOR**2)


def soft_string_normal_force(tension, dtangent, weight_perp, axis=-1):
    """Wall contact force [N] of one element (or of many, broadcasting over leading axes).

    Args:
        tension: mean axial force T [N] (tension positive), shape (...).
        dtangent: t_bottom − t_top, shape (..., 3) (the components along ``axis``).
        weight_perp: buoyed weight across the axis W (ĝ − (ĝ·t) t) [N], shape (..., 3).
    """
    return contact_norm(soft_string_force_vector(tension, dtangent, weight_perp, axis), axis)


def in_casing(md, shoe_md):
    """1.0 where measured depth ``md`` [m] is above the casing shoe (cased hole), else 0.0."""
    return (md < shoe_md).astype(float)


class Geometry(NamedTuple):
    cos_inc: jnp.ndarray  # (N,)
    dtangent: jnp.ndarray  # t_bottom − t_top, (N, 3)
    glat: jnp.ndarray  # ĝ − (ĝ·t) t at the centre, (N, 3)
    mu_s: jnp.ndarray
    mu_k: jnp.ndarray


def geometry(model, block, u) -> Geometry:
    """Contact geometry and friction coefficients of every element at block travel ``block``
    [m] and displacements ``u`` [m]."""
    md = model.element_md(block, u)
    dtangent, glat, cos_inc = _contact_vectors(model.geo_tangent, model.geo_md0, model.geo_step,
                                               0.5 * model.length, md)
    mu_s, mu_k = model.mu(md)
    return Geometry(cos_inc, dtangent, glat, mu_s, mu_k)


def table_tangent(table, md0, step, md):
    """Unit tangent at measured depth(s) ``md`` from a uniform table of tangents (first row at
    ``md0``, spacing ``step``), linearly interpolated and renormalised."""
    return jnp.stack(_table_tangent_rows(table, md0, step, md), axis=-1)


def _table_tangent_rows(table, md0, step, md):
    """:func:`table_tangent` as its three components (north, east, down), each shaped as
    ``md``: elementwise algebra on them runs on contiguous rows, which XLA:CPU vectorises (on
    the (N, 3) layout the dynamic normal force took ~1.3x as long at N = 498)."""
    x = (md - md0) / step
    g = table.shape[0]
    k = jnp.clip(jnp.floor(jax.lax.stop_gradient(x)), 0, g - 2).astype(jnp.int32)
    f = jnp.clip(x - k, 0.0, 1.0)
    t0, t1 = table[k], table[k + 1]
    t = [t0[..., j] + f * (t1[..., j] - t0[..., j]) for j in range(3)]
    inv = jax.lax.rsqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
    return [tj * inv for tj in t]


def _contact_vectors(table, md0, step, half, md):
    """(Δt = t_bottom − t_top, g_⊥ = ĝ − (ĝ·t) t at the centre, cos of the inclination) per
    element ((N, 3), (N, 3), (N,)), from one table lookup."""
    d, g, cos_inc = _contact_rows(table, md0, step, half, md)
    return d.T, g.T, cos_inc


def _contact_rows(table, md0, step, half, md):
    """:func:`_contact_vectors` with the components as rows ((3, N), (3, N), (N,)), from one
    lookup of the top, bottom and centre tangents."""
    n, e, z = _table_tangent_rows(table, md0, step, jnp.stack([md - half, md + half, md]))
    d = jnp.stack([n[1] - n[0], e[1] - e[0], z[1] - z[0]])
    g = jnp.stack([-z[2] * n[2], -z[2] * e[2], 1.0 - z[2] * z[2]])
    return d, g, z[2]


def mean_tension(tension_el, wob_el):
    """Mean axial force of each element: its top spring and the one below (−WOB at the bit)."""
    below = jnp.concatenate([tension_el[1:], -jnp.reshape(wob_el, (1,))])
    return 0.5 * (tension_el + below)


def normal_force_at(model, block, u, tension_el, wob_el):
    """Soft-string contact force per element [N] from the elastic spring tensions (N,) and the
    elastic WOB, with the geometry at the elements' current depth (block travel, displacements
    u), and a derivative that is cheap to push many tangents through.

    F_n,i = |T̄_i Δt_i(md_i) + w_i g_⊥,i(md_i)| depends on element i's own depth, mean tension
    and weight only, so its tangent is a F_n' = a T̄' + b w' + c md' with a, b, c per element,
    formed once in the forward pass; a forward-mode Jacobian then costs a few products per
    tangent instead of the 3-vector algebra of the contact geometry."""
    return normal_force_and_cos_inc(model, block, u, tension_el, wob_el)[0]


def normal_force_and_cos_inc(model, block, u, tension_el, wob_el):
    """(:func:`normal_force_at`, the cosine of each element's inclination at its centre) from
    one table lookup (the dynamic model's gravity takes the second)."""
    md = model.element_md(block, u)
    tbar = mean_tension(tension_el, wob_el)
    return _normal_force_core(model.geo_tangent, model.geo_md0, model.geo_step,
                              0.5 * model.length, model.weight, md, tbar)


def weight_normal_force_at(model, block, u):
    """The seed code's normal force B_f m g sin I per element [N] (its ``survey_interpol``: the
    buoyed weight across the axis, no tension term), with the inclination at each element's
    bottom end, where the seed interpolates its survey; ``build_model(normal_force=
    "weight_only")``, for parity with seed runs."""
    md = model.element_md(block, u) + 0.5 * model.length
    t = model.tangent(md)
    glat = jnp.array([0.0, 0.0, 1.0]) - t[:, 2:3] * t  # |ĝ − (ĝ·t) t| = sin I
    return contact_norm(model.weight[:, None] * glat)


def _normal_force_plain(table, md0, step, half, weight, md, tbar):
    d, g, cos_inc = _contact_rows(table, md0, step, half, md)
    return soft_string_normal_force(tbar, d, weight * g, axis=0), cos_inc


@jax.custom_jvp
def _normal_force_core(table, md0, step, half, weight, md, tbar):
    """(F_n, cos I) per element: the normal force and, from the same lookup, the cosine of the
    inclination at the centre (gravity's)."""
    return _normal_force_plain(table, md0, step, half, weight, md, tbar)


def _normal_force_core_jvp(primals, tangents):
    table, md0, step, half, weight, md, tbar = primals
    if not all(isinstance(t, SymbolicZero) for t in tangents[:4]):  # the geometry itself varies
        filled = tuple(jnp.zeros_like(p) if isinstance(t, SymbolicZero) else t
                       for p, t in zip(primals, tangents))
        return jax.jvp(_normal_force_plain, primals, filled)
    d_weight, d_md, d_tbar = tangents[4:]
    (d, g, cos_inc), (dd, dg, dcos) = jax.jvp(
        lambda m: _contact_rows(table, md0, step, half, m), (md,),
        (jnp.ones_like(md),))  # element i's vectors depend on md_i only
    f = soft_string_force_vector(tbar, d, weight * g, axis=0)
    fn = contact_norm(f, axis=0)
    out = jnp.zeros_like(fn)
    if not isinstance(d_tbar, SymbolicZero):
        out = out + jnp.sum(f * d, axis=0) / fn * d_tbar
    if not isinstance(d_weight, SymbolicZero):
        out = out + jnp.sum(f * g, axis=0) / fn * d_weight
    if not isinstance(d_md, SymbolicZero):
        df = tbar * dd + weight * dg
        out = out + jnp.sum(f * df, axis=0) / fn * d_md
        return (fn, cos_inc), (out, dcos * d_md)
    return (fn, cos_inc), (out, jnp.zeros_like(cos_inc))


_normal_force_core.defjvp(_normal_force_core_jvp, symbolic_zeros=True)


def contact_forces(model, geo: Geometry, fn, v, w):
    """Friction and borehole drag on each element: (axial force [N], torque [N m])."""
    return contact_law(v, w, model.contact_radius, fn, geo.mu_s, geo.mu_k, model.v_stribeck,
                        model.v_reg, model.c_bh_axial, model.c_bh_tangential)


def _contact_law(v, w, r, fn, mu_s, mu_k, v_cs, v_reg, c_axial, c_tangential):
    fa, ft = contact_friction(v, w * r, fn, mu_s, mu_k, v_cs, v_reg)
    return fa - c_axial * v, (ft - c_tangential * w * r) * r


# per element: many tangents cost a multiply-add each (jaxdrill._ad)
contact_law = elementwise_jvp(_contact_law)
contact_law.__doc__ = """Contact friction plus viscous borehole drag of one element (broadcasting):
axial force [N] and torque [N m] at axial velocity v [m/s], rotary speed ω [rad/s], contact
radius r [m], normal force F_n [N] (seed 000: c_a ż axially, c_t ω r tangentially)."""


def contact_forces_at(model, geo: Geometry, fn, v, w, i):
    """:func:`contact_forces` of element ``i`` alone (scalar v, w), for per-element Jacobians."""
    return _contact_law(v, w, model.contact_radius[i], fn[i], geo.mu_s[i], geo.mu_k[i],
                        model.v_stribeck, model.v_reg, model.c_bh_axial[i],
                        model.c_bh_tangential[i])


