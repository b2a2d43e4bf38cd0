"""Hydraulics of the circulating system: pressure losses in the pipe, the bit and the annulus,
standpipe pressure, ECD, surge and swab, and the fluid's axial force on the string.

Laws (pointwise, pure jnp, SI; the fluid is a :class:`jaxdrill.rheology.Fluid`):

- **Laminar flow, exact for any Herschel-Bulkley fluid.** The wall shear stress τ_w that drives
  a mean velocity V follows from the Rabinowitsch-Mooney relations, pipe
  8V/D = (4/τ_w³) ∫₀^τw τ² γ̇(τ) dτ and plane slot 12V/D_h = (3/τ_w²) ∫₀^τw τ γ̇(τ) dτ
  (D_h = d_hole − d_pipe: the narrow-slot approximation of the concentric annulus that API
  RP 13D uses). For τ = τ_y + K γ̇ⁿ, with S = τ_w − τ_y and m = 1/n, in closed form

      8V/D   = 4 S^(m+1) / (K^m τ_w³) [S²/(m+3) + 2 τ_y S/(m+2) + τ_y²/(m+1)]
      12V/D_h = 3 S^(m+1) / (K^m τ_w²) [S/(m+2) + τ_y/(m+1)],

  which give Hagen-Poiseuille (dp/dL = 32 μ V/D²), the slot law 12 μ V/h², the power-law
  τ_w = K ((3n+1)/(4n) 8V/D)ⁿ and ((2n+1)/(3n) 12V/D_h)ⁿ of API RP 13D, and the Buckingham-Reiner
  Bingham solution 8V/D = (τ_w/μ_p) [1 − 4ξ/3 + ξ⁴/3], ξ = τ_y/τ_w (whose linearisation is the
  field formula dp/dL = μ_p V/(1500 d²) + τ_y/(225 d), Bourgoyne et al. 1986 ch. 4). With a yield
  stress it is solved for τ_w by Newton's method in log S (fixed iterations, one final
  differentiable step: the implicit-function derivative).
- **Regime and turbulence.** Generalised Reynolds number Re = 8 ρV²/τ_w,lam (pipe) or
  12 ρV²/τ_w,lam (slot), so that laminar f = 16/Re (24/Re) reproduces the exact laminar loss
  (Metzner & Reed 1955); the API effective-viscosity Reynolds numbers are the same numbers.
  Turbulent Fanning factor of Dodge & Metzner (1959) in API RP 13D's explicit form
  f = a/Re^b, a = (log₁₀ n' + 3.93)/50, b = (1.75 − log₁₀ n')/7, with n' = d ln τ_w / d ln(8V/D)
  the local flow index (n for a power law). Regime limits Re₁ = 3470 − 1370 n' (end of laminar)
  and Re₂ = 4270 − 1370 n' (fully turbulent) (Guo & Liu 2011 eq. 2.35; API RP 13D); between
  them f is blended with a C¹ smoothstep weight s (laminar 0, turbulent 1), so losses stay
  smooth and differentiable in flow, speed and every fluid parameter. Δp/ΔL = 4 τ_w/D
  (= 2 f ρ V²/D); in field units API's f V² ρ / (25.81 D).
- **Bit nozzles.** Δp = ρ Q² / (2 C_d² A²) with total flow area A and C_d = 0.95 by default
  (API's 156 ρ Q²/(Σ d_N²)² with d_N in 32nds, Bourgoyne et al. eq. 4.31); jet momentum flux
  ρ Q²/A pushes the bit up (hydraulic impact force, Bourgoyne et al. 1986).
- **Moving pipe (surge / swab).** Burkhardt (1961): the fluid clinging to the moving pipe adds
  a Couette flow, so the annular pressure gradient is that of a stationary pipe at the effective
  velocity v_e = ū − K_c w (ū mean annular velocity, w pipe velocity, both up positive). The
  laminar clinging constant is the mean of the Newtonian Couette profile in a concentric annulus,
  K_c = 1/(2 ln(1/α)) − α²/(1 − α²), α = d_pipe/d_hole (0.5 in a narrow slot; 0.447 at
  α = 0.729 where Burkhardt's chart, as fitted by Guo & Liu 2011 eq. 2.81, reads 0.45);
  turbulent K_c = 0.1 α + 0.41 (Guo & Liu eq. 2.82, Burkhardt's turbulent curve), blended with
  the regime weight of the linearised slot law at the laminar effective velocity.
  Displacement: a closed-ended string moving down at v sends q + v A_o up the annulus (q the
  flow through the string relative to it, A_o = π d_o²/4); an open-ended one splits the
  displaced steel volume between annulus and bore so that both paths lose the same pressure
  (:func:`open_end_flow`).
- **Fluid force on the string.** With effective tension T_e = T − p_i A_i + p_o A_o
  (Lubinski 1950, Klinkenberg 1951), the balance of an element gives
  dT_e/ds = w_b cos I − (A_o G + π d_o τ_p) (s up the string), where G is the annulus's
  frictional pressure gradient (positive when it rises with depth) and τ_p the shear the
  annular fluid puts on the pipe wall; the flow inside the pipe drops out (its wall shear is
  balanced by its own pressure gradient). The pipe's share of the annular shear is that of the
  Newtonian concentric annulus: the Poiseuille part puts π G (r_m² − r₁²) on the pipe, r_m the
  radius of zero shear, r_m² = (r₂² − r₁²)/(2 ln(r₂/r₁)), and the Couette part the stress
  μ_a w/(r₁ ln(r₂/r₁)) (μ_a the apparent viscosity at the flow's shear rate), so
  A_o G + π d_o τ_p = π r_m² G − 2π μ_a w / ln(r₂/r₁): exact for laminar Newtonian flow but
  for the slot's G (tested against the exact moving-pipe solution).
  :func:`fluid_drag_force` is that force on one element, down positive; the jets add ρ Q²/A up
  at the bit. The hookload is the effective tension at the surface (the annulus is open there
  and the standpipe pressure acts inside the top drive); the true tension at depth is
  T = T_e + p_i A_i − p_o A_o (:func:`tension_profile`).

Velocities enter through a smooth speed sqrt(V² + ε²) and sign V/sqrt(V² + ε²), ε = ``v_reg``
[m/s]: exact for laminar Newtonian flow, and a yield-stress fluid's gel drag becomes a smooth
Coulomb-like force (friction.py does the same for contact friction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .friction import smooth_norm
from .materials import G0
from .rheology import Fluid, density_at, shear_stress

__all__ = [
    "V_REG", "TOOL_JOINT_SHARE", "laminar_wall_stress", "wall_shear_stress",
    "friction_regime", "pipe_gradient", "annulus_flow", "clinging_constant",
    "bit_pressure_drop", "jet_force", "fluid_drag_force", "element_fluid_drag",
    "Hydraulics", "FlowPath", "flow_path", "pipe_losses", "annulus_losses", "circulating",
    "pressure_profile", "open_end_flow", "surge_profile", "max_trip_speed", "nozzle_area",
    "spp_coefficient",
    "StringFlowGeometry", "HoleGeometry", "tnd_fluid_load", "tnd_loads", "tension_profile",
    "HydraulicsConfig", "FANN_SPEEDS",
]

V_REG = 1e-3  # [m/s] regularisation width of the velocity sign (see the module doc)
# share of a drill-pipe joint's length taken by its tool joint: ~3 ft of a 30 ft joint, the
# same convention as the contact diameter (27 D + 3 D_tj)/30 in jaxdrill.string
TOOL_JOINT_SHARE = 0.1
_PHI_MIN = 1e-12  # [1/s] floor of the nominal shear rate (log of the flow curve)
_NEWTON_ITERS = 40
# geometry constants: nominal shear rate c V/D, Reynolds number c ρV²/τ, laminar f = c/Re
_GEO = {"pipe": (8.0, 8.0, 16.0), "slot": (12.0, 12.0, 24.0)}


def _arr(x):
    return jnp.asarray(x, dtype=float)


# -- laminar flow of a Herschel-Bulkley fluid --------------------------------------------------
def _log_flow_curve(u, fluid: Fluid, geometry: str):
    """log Φ(τ_w) at τ_w = τ_y + e^u: Φ = 8V/D (pipe) or 12V/D_h (slot) [1/s]."""
    m = 1.0 / fluid.n
    s = jnp.exp(u)
    ty = fluid.yield_stress
    tau = ty + s
    if geometry == "pipe":
        br = s * s / (m + 3.0) + 2.0 * ty * s / (m + 2.0) + ty * ty / (m + 1.0)
        c, p = 4.0, 3.0
    else:
        br = s / (m + 2.0) + ty / (m + 1.0)
        c, p = 3.0, 2.0
    return (math.log(c) - m * jnp.log(fluid.consistency) + (m + 1.0) * u - p * jnp.log(tau)
            + jnp.log(br))


def _power_coef(n, geometry):
    return (3.0 * n + 1.0) / (4.0 * n) if geometry == "pipe" else (2.0 * n + 1.0) / (3.0 * n)


def laminar_wall_stress(phi, fluid: Fluid, geometry: str = "pipe"):
    """Laminar wall shear stress τ_w [Pa] and local flow index n' at nominal shear rate
    ``phi`` [1/s] (8V/D in a pipe, 12V/D_h in a slot; >= 0), exact for the fluid's law."""
    if geometry not in _GEO:
        raise ValueError(f"geometry must be 'pipe' or 'slot' (got {geometry!r})")
    phi = jnp.maximum(_arr(phi), _PHI_MIN)
    if not fluid.has_yield:  # closed form τ_w = K (c Φ)ⁿ
        tau = fluid.consistency * (_power_coef(fluid.n, geometry) * phi) ** fluid.n
        return tau, jnp.broadcast_to(fluid.n, jnp.shape(tau))
    target = jnp.log(phi)

    def g(u, fl):
        return _log_flow_curve(u, fl, geometry) - target

    def dg(u, fl):
        return jax.jvp(lambda x: g(x, fl), (u,), (jnp.ones_like(u),))

    fl0 = jax.lax.stop_gradient(fluid)
    t0 = jax.lax.stop_gradient(target)
    m = 1.0 / fl0.n
    c = 4.0 if geometry == "pipe" else 3.0
    # start from the smaller of the power-law and the yield-dominated solutions (log space)
    u_pl = jnp.log(fl0.consistency) + fl0.n * (jnp.log(_power_coef(fl0.n, geometry)) + t0)
    u_y = (t0 + m * jnp.log(fl0.consistency) + jnp.log(fl0.yield_stress + 1e-300)
           + jnp.log(m + 1.0) - math.log(c)) / (m + 1.0)
    u0 = -jnp.logaddexp(-u_pl, -u_y)

    def body(_, u):
        val, der = dg(u, fl0)
        return u - jnp.clip(val / der, -3.0, 3.0)

    u = jax.lax.stop_gradient(jax.lax.fori_loop(0, _NEWTON_ITERS, body, u0))
    val, der = dg(u, fluid)
    u = u - val / der  # one differentiable step: the implicit-function derivative
    der = dg(u, fluid)[1]  # at the differentiable root, so that n' has its derivative too
    s = jnp.exp(u)
    tau = fluid.yield_stress + s
    n_loc = s / (tau * der)  # 1 / (d ln Φ / d ln τ_w)
    return tau, n_loc


def _smoothstep(x):
    t = jnp.clip(x, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def friction_regime(re, n_loc):
    """(turbulent Fanning factor a/Re^b, regime weight s: 0 laminar, 1 turbulent)."""
    nn = jnp.clip(n_loc, 0.1, 2.0)
    a = (jnp.log10(nn) + 3.93) / 50.0
    b = (1.75 - jnp.log10(nn)) / 7.0
    re1 = 3470.0 - 1370.0 * nn
    re2 = 4270.0 - 1370.0 * nn
    s = _smoothstep((re - re1) / (re2 - re1))
    return a * jnp.maximum(re, 1.0) ** (-b), s


def wall_shear_stress(speed, diameter, fluid: Fluid, geometry: str = "pipe"):
    """Wall shear stress [Pa] at mean ``speed`` >= 0 [m/s] in a pipe of ``diameter`` [m] or a
    slot of hydraulic diameter ``diameter`` (d_hole − d_pipe), laminar to turbulent; returns
    (τ_w, Re, regime weight s)."""
    c_phi, c_re, _ = _GEO[geometry]
    speed = _arr(speed)
    tau_lam, n_loc = laminar_wall_stress(c_phi * speed / diameter, fluid, geometry)
    dyn = fluid.density * speed * speed  # ρ V² [Pa]
    re = c_re * dyn / tau_lam
    f_turb, s = friction_regime(re, n_loc)
    tau = tau_lam + s * (0.5 * f_turb * dyn - tau_lam)
    return tau, re, s


def _smooth_speed(v, v_reg):
    sp = jnp.sqrt(v * v + v_reg * v_reg)
    return sp, v / sp


def pipe_gradient(q, diameter, fluid: Fluid, v_reg=V_REG):
    """Frictional pressure drop per length [Pa/m] of flow ``q`` [m³/s] in a pipe of inner
    ``diameter`` [m], signed with q (the pressure falls by it along +q)."""
    v = _arr(q) / (0.25 * jnp.pi * diameter**2)
    sp, sgn = _smooth_speed(v, v_reg)
    tau, _, _ = wall_shear_stress(sp, diameter, fluid, "pipe")
    return 4.0 * tau / diameter * sgn


def clinging_constant(alpha):
    """Laminar clinging constant K_c of a concentric annulus, α = d_pipe / d_hole: the mean of
    the Newtonian Couette profile over the annulus per unit pipe velocity (Burkhardt 1961)."""
    a = jnp.clip(_arr(alpha), 1e-9, 1.0 - 1e-6)
    return jnp.where(a > 0.999, 0.5, 0.5 / jnp.log(1.0 / a) - a * a / (1.0 - a * a))


def _turbulent_clinging(alpha):
    return 0.1 * alpha + 0.41


def annulus_flow(u_mean, w_pipe, d_pipe, d_hole, fluid: Fluid, v_reg=V_REG):
    """Annular flow past a moving pipe (up positive): mean fluid velocity ``u_mean`` [m/s]
    (ground frame), pipe velocity ``w_pipe`` [m/s]. Returns (G, τ_p, Re, s): the frictional
    pressure gradient G [Pa/m] (positive when the pressure rises with depth, i.e. effective
    flow up), the shear stress of the fluid on the pipe wall τ_p [Pa] (up positive), the
    Reynolds number and the regime weight."""
    u_mean, w = _arr(u_mean), _arr(w_pipe)
    alpha = d_pipe / d_hole
    dh = d_hole - d_pipe
    k_lam, k_turb = clinging_constant(alpha), _turbulent_clinging(alpha)
    # regime of the clinging constant's blend, from the linearised slot law
    # τ ≈ 1.5 τ_y + K ((2n+1)/(3n) 12 v/D_h)ⁿ at the laminar effective velocity and its local
    # index n' = d ln τ / d ln v (no root solve)
    sp0, _ = _smooth_speed(u_mean - k_lam * w, v_reg)
    visc = fluid.consistency * (_power_coef(fluid.n, "slot") * 12.0 * sp0 / dh) ** fluid.n
    tau0 = 1.5 * fluid.yield_stress + visc
    _, s0 = friction_regime(12.0 * fluid.density * sp0 * sp0 / tau0, fluid.n * visc / tau0)
    ve = u_mean - (k_lam + s0 * (k_turb - k_lam)) * w
    sp, sgn = _smooth_speed(ve, v_reg)
    tau, re, s = wall_shear_stress(sp, dh, fluid, "slot")
    grad = 4.0 * tau / dh * sgn
    # the pipe's share of the wall shear: the Newtonian concentric annulus's, whose Poiseuille
    # part vanishes at r_m² = (r2² − r1²) / (2 ln(r2/r1)) (force π G (r_m² − r1²) on the pipe)
    # and whose Couette part is μ w / (r1 ln(r2/r1)) at the pipe wall, with the apparent
    # viscosity μ_a of the flow's shear rate
    r1, r2 = 0.5 * d_pipe, 0.5 * d_hole
    lnr = jnp.log(1.0 / jnp.clip(alpha, 1e-9, 1.0 - 1e-9))
    rm2 = (r2 * r2 - r1 * r1) / (2.0 * lnr)
    couette = w / (r1 * lnr)  # [1/s]
    gdot = smooth_norm(12.0 * ve / dh, couette, 2.0 * v_reg / dh)  # finite gradient at 0
    mu_a = shear_stress(fluid, gdot) / gdot  # apparent viscosity of the flow [Pa s]
    tau_p = grad * (rm2 - r1 * r1) / (2.0 * r1) - mu_a * couette
    return grad, tau_p, re, s


def bit_pressure_drop(q, tfa, density, cd=0.95):
    """Pressure drop across the bit nozzles [Pa], signed with the flow ``q`` [m³/s];
    ``tfa`` total flow area [m²], discharge coefficient ``cd``."""
    q = _arr(q)
    return density * q * jnp.abs(q) / (2.0 * cd * cd * tfa * tfa)


def jet_force(q, tfa, density):
    """Momentum flux of the nozzle jets ρ Q²/A [N]: the jets' push up on the bit (the
    hydraulic impact force on the hole bottom), signed with ``q`` (down positive)."""
    q = _arr(q)
    return density * q * jnp.abs(q) / tfa


def fluid_drag_force(v, q, od, hole_diameter, length, fluid: Fluid, v_reg=V_REG):
    """Axial force of the annular fluid on one string element [N], **down positive**.

    Args (SI; broadcast over elements):
        v: element axial velocity [m/s], down positive (the dynamic model's convention).
        q: flow down through the string relative to it [m³/s]: the pump flow (closed-ended
            string or pumps on); an open-ended string with pumps off takes the split of
            :func:`open_end_flow`.
        od: element outer diameter [m]; hole_diameter: casing ID above the shoe, open hole
            below [m]; length: element length in the hole [m].
        fluid: the annulus fluid; v_reg: velocity regularisation width [m/s].

    The annulus carries q + v A_o upwards (continuity at the element); the force is
    −L (A_o G + π d_o τ_p) of :func:`annulus_flow` (see the module doc). Smooth in v and q,
    differentiable in every argument, pure jnp (no branching on values)."""
    v, q = _arr(v), _arr(q)
    a_o = 0.25 * jnp.pi * od * od
    a_ann = 0.25 * jnp.pi * (hole_diameter * hole_diameter - od * od)
    grad, tau_p, _, _ = annulus_flow((q + v * a_o) / a_ann, -v, od, hole_diameter, fluid, v_reg)
    return -length * (a_o * grad + jnp.pi * od * tau_p)


def element_fluid_drag(v, q, od, od_tool_joint, tool_joint_share, hole_diameter, length,
                       fluid: Fluid, v_reg=V_REG):
    """:func:`fluid_drag_force` of an element whose ``tool_joint_share`` of the length has the
    tool-joint OD (0 for collars, motors, ...) [N], down positive. Body and tool joints in one
    stacked evaluation (half the traced program of two calls)."""
    v, q, od, od_tj, d_h, length = jnp.broadcast_arrays(*(_arr(x) for x in (
        v, q, od, od_tool_joint, hole_diameter, length)))
    two = lambda x: jnp.stack([x, x])  # noqa: E731
    f = fluid_drag_force(two(v), two(q), jnp.stack([od, od_tj]), two(d_h), two(length), fluid,
                         v_reg)
    return f[0] + tool_joint_share * (f[1] - f[0])


# -- the circulating system -------------------------------------------------------------------
def nozzle_area(nozzles_32nds) -> float:
    """Total flow area [m²] of bit nozzles given in 32nds of an inch (e.g. [12, 12, 12])."""
    d = np.asarray(nozzles_32nds, float) / 32.0 * 0.0254
    if d.size == 0 or np.any(~np.isfinite(d)) or np.any(d <= 0):
        raise ValueError(f"nozzles: give positive sizes in 32nds of an inch (got "
                         f"{nozzles_32nds!r})")
    return float(np.sum(0.25 * np.pi * d * d))


class Hydraulics(eqx.Module):
    """The circulating system's parameters (SI), every float an array leaf.

    Attributes:
        pipe_fluid, annulus_fluid: the mud as seen inside the string and in the annulus (the
            same fluid, or API RP 13D's two power-law fits, :func:`jaxdrill.rheology.
            api_power_law`).
        tfa: total flow area of the bit nozzles [m²]; cd: nozzle discharge coefficient [-].
        surface_loss: surface-equipment loss (standpipe, hose, swivel, top drive) [Pa] at
            ``surface_flow`` [m³/s], scaled with (Q / surface_flow)² at other flows.
        surface_temperature [K], temperature_gradient [K/m]: static temperature along TVD
            (the density's temperature dependence).
        v_reg: velocity regularisation width [m/s] (static).
    """

    pipe_fluid: Fluid
    annulus_fluid: Fluid
    tfa: jax.Array = eqx.field(converter=_arr)
    cd: jax.Array = eqx.field(converter=_arr, default=0.95)
    surface_loss: jax.Array = eqx.field(converter=_arr, default=0.0)
    surface_flow: jax.Array = eqx.field(converter=_arr, default=1.0)
    surface_temperature: jax.Array = eqx.field(converter=_arr, default=288.15)
    temperature_gradient: jax.Array = eqx.field(converter=_arr, default=0.0)
    v_reg: float = eqx.field(static=True, default=V_REG)

    @classmethod
    def single(cls, fluid: Fluid, tfa, **kw) -> Hydraulics:
        """One fluid in pipe and annulus."""
        return cls(fluid, fluid, tfa, **kw)

    def surface_pressure_loss(self, q):
        q = _arr(q)
        return self.surface_loss * q * jnp.abs(q) / self.surface_flow**2

    def temperature(self, tvd):
        return self.surface_temperature + self.temperature_gradient * tvd


class FlowPath(eqx.Module):
    """The well from the surface to the bit as depth intervals (top down), each with one
    string cross-section and one hole diameter: arrays of shape (n,), SI.

    ``od`` body OD, ``od_tj`` tool-joint OD (= od where there is none), ``tj_share`` the tool
    joints' share of the length, ``id`` bore, ``pipe`` 1 where the bore carries the flow with
    pipe friction (0 for the motor's power section and the parts below it, whose loss is the
    motor ΔP), ``hole`` casing ID above the shoe and open-hole diameter below, ``cased`` 1
    inside casing, ``component`` index of the string component (numpy, for reports)."""

    md_top: jax.Array
    md_bot: jax.Array
    tvd_top: jax.Array
    tvd_bot: jax.Array
    od: jax.Array
    od_tj: jax.Array
    tj_share: jax.Array
    id: jax.Array
    pipe: jax.Array
    hole: jax.Array
    cased: jax.Array
    component: np.ndarray  # (numpy, for reports)
    has_motor: bool = eqx.field(static=True, default=False)

    @property
    def length(self):
        return self.md_bot - self.md_top

    @property
    def bit_depth(self):
        return self.md_bot[-1]


def flow_path(string, well, bit_depth=None, tool_joint_share=TOOL_JOINT_SHARE,
              max_length=50.0) -> FlowPath:
    """The :class:`FlowPath` of ``string`` (a :class:`jaxdrill.DrillString`) in ``well`` (a
    :class:`jaxdrill.Well`) with the bit at ``bit_depth`` [m MD] (default: the string length;
    only the bottom ``bit_depth`` metres of the string are in the hole). Intervals break at
    component boundaries and at the casing shoe and are at most ``max_length`` [m] long."""
    from .trajectory import position_at

    total = string.length
    bit_depth = total if bit_depth is None else float(bit_depth)
    if not 0 < bit_depth <= total + 1e-9:
        raise ValueError(f"bit_depth ({bit_depth:.2f} m) must be within 0..the string length "
                         f"({total:.2f} m)")
    if not max_length > 0:
        raise ValueError("max_length must be > 0 [m]")
    if not 0 <= tool_joint_share < 1:
        raise ValueError(f"tool_joint_share must be within 0..1 (got {tool_joint_share!r})")
    comps = string.components
    motor_at = [i for i, c in enumerate(comps) if c.kind == "motor"]
    first_motor = motor_at[0] if motor_at else len(comps)
    shoe = float(well.casing_shoe_md)
    casing_id = well.casing_id if well.casing_id is not None else well.hole_diameter
    below = np.cumsum([c.length for c in comps][::-1])[::-1]  # distance bit -> top of each
    rows = []
    for i, c in enumerate(comps):
        top = bit_depth - below[i]
        bot = top + c.length
        top, bot = max(top, 0.0), max(bot, 0.0)
        if bot - top <= 1e-12:
            continue
        cuts = [top, bot] + ([shoe] if top < shoe < bot else [])
        cuts = sorted(cuts)
        for a, b in zip(cuts[:-1], cuts[1:]):
            k = max(1, int(math.ceil((b - a) / max_length - 1e-9)))
            edges = np.linspace(a, b, k + 1)
            for e0, e1 in zip(edges[:-1], edges[1:]):
                cased = 0.5 * (e0 + e1) < shoe
                hole = float(casing_id if cased else well.hole_diameter)
                pipe = i < first_motor
                od_tj = c.tool_joint_od if c.tool_joint_od is not None else c.od
                name = c.name or c.kind
                if max(od_tj, c.od) >= hole:
                    raise ValueError(f"{name}: OD {max(od_tj, c.od):.4f} m does not fit in the "
                                     f"{'casing' if cased else 'hole'} ({hole:.4f} m); check "
                                     "the diameters and their units")
                if pipe and not c.id > 0:
                    raise ValueError(f"{name}: id is 0, so the mud has no flow path through "
                                     "it; give its bore (id_in) or, for a mud motor's rotor "
                                     "and bit box, place it below a kind = \"motor\" component")
                share = tool_joint_share if c.tool_joint_od is not None else 0.0
                rows.append((e0, e1, c.od, od_tj, share, c.id, float(pipe), hole,
                             float(cased), i))
    a = np.array(rows, float)
    tvd = position_at(well.survey, np.concatenate([a[:, 0], a[:, 1]]))[:, 2]
    n = a.shape[0]
    j = jnp.asarray
    return FlowPath(md_top=j(a[:, 0]), md_bot=j(a[:, 1]), tvd_top=j(tvd[:n]),
                    tvd_bot=j(tvd[n:]), od=j(a[:, 2]), od_tj=j(a[:, 3]), tj_share=j(a[:, 4]),
                    id=j(a[:, 5]), pipe=j(a[:, 6]), hole=j(a[:, 7]), cased=j(a[:, 8]),
                    component=a[:, 9].astype(int), has_motor=bool(motor_at))


def pipe_losses(h: Hydraulics, fp: FlowPath, q):
    """Frictional pressure loss inside the string [Pa] per interval for flow ``q`` [m³/s]
    down through it (relative to the pipe)."""
    safe_id = jnp.where(fp.pipe > 0, fp.id, 1.0)
    return fp.pipe * pipe_gradient(q, safe_id, h.pipe_fluid, h.v_reg) * fp.length


def _annulus_gradient(h: Hydraulics, od, hole, q, v_down):
    a_o = 0.25 * jnp.pi * od * od
    a_ann = 0.25 * jnp.pi * (hole * hole - od * od)
    grad, _, _, _ = annulus_flow((q + v_down * a_o) / a_ann, -v_down, od, hole,
                                 h.annulus_fluid, h.v_reg)
    return grad


def annulus_losses(h: Hydraulics, fp: FlowPath, q, v_down=0.0):
    """Frictional pressure change over each annulus interval [Pa] (bottom minus top, positive
    for effective flow up) with ``q`` [m³/s] through the string and the string moving down at
    ``v_down`` [m/s] (one value, or one per interval); tool joints over their share of the
    length."""
    return _section_gradient(h, fp.od, fp.od_tj, fp.tj_share, fp.hole, q, v_down) * fp.length


def _section_gradient(h, od, od_tj, share, hole, q, v_down):
    """Length-weighted annular gradient of body and tool joints (one stacked evaluation);
    ``v_down`` one velocity or one per interval."""
    n = od.shape[0]
    v2 = jnp.broadcast_to(_arr(v_down), od.shape)
    g = _annulus_gradient(h, jnp.concatenate([od, od_tj]), jnp.concatenate([hole, hole]), q,
                          jnp.concatenate([v2, v2]))
    return g[:n] + share * (g[n:] - g[:n])


@eqx.filter_jit
def circulating(h: Hydraulics, fp: FlowPath, q, motor_dp=0.0, v_down=0.0) -> dict:
    """Standpipe pressure and its parts [Pa] at pump flow ``q`` [m³/s] (string moving down at
    ``v_down`` [m/s], default at rest): SPP = surface + Σ pipe + bit + motor ΔP + Σ annulus
    (the hydrostatic heads cancel in the U-tube). Per-interval arrays under "pipe_intervals"
    and "annulus_intervals"; "jet_force" the jets' push on the bit [N]."""
    pipe = pipe_losses(h, fp, q)
    ann = annulus_losses(h, fp, q, v_down)
    surface = h.surface_pressure_loss(q)
    bit = bit_pressure_drop(q, h.tfa, h.pipe_fluid.density, h.cd)
    motor_dp = _arr(motor_dp)
    parts = dict(surface=surface, pipe=jnp.sum(pipe), bit=bit, motor=motor_dp,
                 annulus=jnp.sum(ann))
    spp = parts["surface"] + parts["pipe"] + parts["bit"] + parts["motor"] + parts["annulus"]
    return dict(parts, spp=spp, pipe_intervals=pipe, annulus_intervals=ann,
                jet_force=jet_force(q, h.tfa, h.pipe_fluid.density))


def spp_coefficient(h: Hydraulics, fp: FlowPath, q) -> float:
    """k [Pa s²/m⁶] with k q² = the circulating losses without a motor at flow ``q`` [m³/s]:
    the value of the dynamic model's placeholder SPP = k Q² + motor ΔP
    (``build_model(spp_coefficient=...)``, ``[motor] spp_coefficient``) that reproduces these
    hydraulics at ``q`` (turbulent losses grow like Q^1.75-1.8, laminar ones like Q^n)."""
    q = float(q)
    if not q > 0:
        raise ValueError("spp_coefficient needs a flow q > 0 [m³/s]")
    return float(circulating(h, fp, jnp.asarray(q))["spp"]) / q**2


def _column(fluid: Fluid, h: Hydraulics, tvd_nodes, dp_fric, p0=0.0):
    """Pressures [Pa] at the nodes of a fluid column (top down): hydrostatic head with the
    density at the local pressure and temperature (midpoint rule per interval) plus the
    interval's frictional change ``dp_fric`` [Pa]."""
    dz = jnp.diff(tvd_nodes)
    tmid = h.temperature(0.5 * (tvd_nodes[1:] + tvd_nodes[:-1]))

    def step(p, x):
        dzk, tk, fk = x
        rho1 = density_at(fluid, p, tk)
        pmid = p + 0.5 * (rho1 * G0 * dzk + fk)
        p_new = p + density_at(fluid, pmid, tk) * G0 * dzk + fk
        return p_new, p_new

    p0 = _arr(p0)
    _, ps = jax.lax.scan(step, p0, (dz, tmid, dp_fric))
    return jnp.concatenate([p0[None], ps])


def _nodes(fp: FlowPath):
    return (jnp.concatenate([fp.md_top[:1], fp.md_bot]),
            jnp.concatenate([fp.tvd_top[:1], fp.tvd_bot]))


@eqx.filter_jit
def pressure_profile(h: Hydraulics, fp: FlowPath, q=0.0, v_down=0.0, through_flow=None,
                     motor_dp=0.0) -> dict:
    """Annulus and bore pressures [Pa] and equivalent densities [kg/m³] at the interval nodes
    (surface to bit), circulating ``q`` [m³/s] with the string moving down at ``v_down`` [m/s]
    (``through_flow``: the flow through the string relative to it if not ``q``, e.g. an
    open-ended trip's :func:`open_end_flow`). ECD = p / (g TVD); ESD the static value.
    Keys: md, tvd, annulus, static, bore, ecd, esd (NaN at TVD 0)."""
    qt = _arr(q) if through_flow is None else _arr(through_flow)
    md, tvd = _nodes(fp)
    parts = circulating(h, fp, qt, motor_dp, v_down)
    ann, pipe = parts["annulus_intervals"], parts["pipe_intervals"]
    p_a = _column(h.annulus_fluid, h, tvd, ann)
    p_s = _column(h.annulus_fluid, h, tvd, jnp.zeros_like(ann))
    p_top_bore = parts["spp"] - parts["surface"]
    # the motor's ΔP is lost across the first interval without pipe flow
    first = jnp.cumsum(1.0 - fp.pipe) == 1.0
    drop = pipe + jnp.where(first & (fp.pipe == 0), _arr(motor_dp), 0.0)
    p_b = _column(h.pipe_fluid, h, tvd, -drop, p_top_bore)
    denom = jnp.where(tvd > 1e-6, G0 * tvd, jnp.nan)
    return dict(md=md, tvd=tvd, annulus=p_a, static=p_s, bore=p_b, ecd=p_a / denom,
                esd=p_s / denom)


def _open_end_residual(h: Hydraulics, fp: FlowPath, q, v_down):
    """Bottom-hole pressure (less hydrostatic) by the annulus minus that by the bore, for a
    relative flow ``q`` down through the open-ended string moving down at ``v_down``."""
    ann = jnp.sum(annulus_losses(h, fp, q, v_down))
    bore = -jnp.sum(pipe_losses(h, fp, q)) - bit_pressure_drop(q, h.tfa,
                                                                h.pipe_fluid.density, h.cd)
    return ann - bore


def open_end_flow(h: Hydraulics, fp: FlowPath, v_down, iterations: int = 80):
    """Flow through an open-ended string relative to it [m³/s] (down positive) while it moves
    down at ``v_down`` [m/s] with the pumps off: the split of the displaced steel volume at
    which the annulus and the bore (with the bit nozzles) lose the same pressure. Bisection,
    then one differentiable Newton step (implicit-function derivative)."""
    if fp.has_motor:
        raise ValueError("open-ended trip: the string has a mud motor, whose power section is "
                         "no open flow path; treat the string as closed-ended")
    return _open_end_flow(h, fp, _arr(v_down), iterations)


@eqx.filter_jit
def _open_end_flow(h, fp, v, iterations):
    a_max = 0.25 * jnp.pi * jnp.max(fp.od_tj) ** 2
    span = 2.0 * jnp.abs(v) * a_max + 1e-9

    def f(q):
        return _open_end_residual(h, fp, q, v)

    def bisect(_, lohi):
        lo, hi = lohi
        mid = 0.5 * (lo + hi)
        up = f(mid) > 0
        return jnp.where(up, lo, mid), jnp.where(up, mid, hi)

    lo, hi = jax.lax.stop_gradient(jax.lax.fori_loop(0, iterations, bisect, (-span, span)))
    q = 0.5 * (lo + hi)
    return q - f(q) / jax.grad(f)(q)


def surge_profile(h: Hydraulics, fp: FlowPath, v_down, closed=True, q=0.0) -> dict:
    """:func:`pressure_profile` of a trip at ``v_down`` [m/s] (down positive: surge; up: swab),
    closed-ended (float, or pumps on at ``q``) or open-ended (pumps off). Adds "surge": the
    annulus pressure minus the static one [Pa], and "through_flow" [m³/s]."""
    v_down = _arr(v_down)
    if closed:
        qt = _arr(q)
    else:
        if float(q) != 0.0:
            raise ValueError("open-ended trip with the pumps on: the pump sets the flow "
                             "through the string; use closed=True")
        qt = open_end_flow(h, fp, v_down)
    out = pressure_profile(h, fp, _arr(q), v_down, through_flow=qt)
    out["surge"] = out["annulus"] - out["static"]
    out["through_flow"] = qt
    return out


def max_trip_speed(h: Hydraulics, fp: FlowPath, pore=None, fracture=None, closed=True,
                   direction="in", v_max=5.0, shoe_md=0.0) -> dict:
    """Largest trip speed [m/s] that keeps the ECD between the pore and fracture equivalent
    densities [kg/m³] in the open hole (md >= ``shoe_md``; the shoe node included): running in
    (``direction="in"``) checks the fracture limit against the surge, pulling out ("out") the
    pore limit against the swab. Returns {"speed", "limited_by", "margin_at_zero"}; speed is
    0 when the static mud already breaks the limit and ``v_max`` when no speed up to it does."""
    if direction not in ("in", "out"):
        raise ValueError(f"direction must be 'in' or 'out' (got {direction!r})")
    limit = fracture if direction == "in" else pore
    if limit is None:
        return {"speed": float("nan"), "limited_by": "no limit given", "margin_at_zero": None}
    md = np.asarray(_nodes(fp)[0])
    sel = (md >= float(shoe_md) - 1e-9) & (np.asarray(_nodes(fp)[1]) > 1e-6)
    sign = 1.0 if direction == "in" else -1.0

    def margin(v):
        ecd = np.asarray(surge_profile(h, fp, sign * v, closed)["ecd"])[sel]
        return float(np.min(limit - ecd)) if direction == "in" else float(np.min(ecd - limit))

    m0 = margin(0.0)
    if m0 <= 0:
        return {"speed": 0.0, "limited_by": "static mud outside the window",
                "margin_at_zero": m0}
    if margin(v_max) > 0:
        return {"speed": float(v_max), "limited_by": f"none up to {v_max} m/s",
                "margin_at_zero": m0}
    from scipy.optimize import brentq

    v = brentq(margin, 0.0, v_max, xtol=1e-5)
    return {"speed": float(v), "limited_by": "fracture" if direction == "in" else "pore",
            "margin_at_zero": m0}


# -- coupling to the steady torque-and-drag model (jaxdrill.tnd) ------------------------------
class StringFlowGeometry(eqx.Module):
    """Per-element cross-sections of a string for the fluid force, ordered from the bit upward
    like :meth:`jaxdrill.tnd.TnDString.from_drill_string` (same element length)."""

    length: jax.Array
    u_top: jax.Array
    od: jax.Array
    od_tj: jax.Array
    tj_share: jax.Array
    id: jax.Array
    pipe: jax.Array  # 1 where the bore carries the flow (above a motor)

    @classmethod
    def from_drill_string(cls, ds, element_length: float = 30.0,
                          tool_joint_share=TOOL_JOINT_SHARE) -> StringFlowGeometry:
        et = ds.elements(element_length)
        comps = ds.components
        tj = np.array([comps[c].tool_joint_od if comps[c].tool_joint_od is not None
                       else comps[c].od for c in et.component])
        share = np.array([tool_joint_share if comps[c].tool_joint_od is not None else 0.0
                          for c in et.component])
        motor = [i for i, c in enumerate(comps) if c.kind == "motor"]
        pipe = (et.component < (motor[0] if motor else len(comps))).astype(float)
        rev = lambda a: jnp.asarray(np.asarray(a, float)[::-1].copy())  # noqa: E731
        length = np.asarray(et.length)[::-1]
        return cls(length=jnp.asarray(length.copy()), u_top=jnp.asarray(np.cumsum(length)),
                   od=rev(et.od), od_tj=rev(tj), tj_share=rev(share), id=rev(et.id),
                   pipe=rev(pipe))


class HoleGeometry(eqx.Module):
    """Hole diameter and TVD along MD for jitted code: casing ID above ``shoe_md`` [m], the
    open-hole diameter below; TVD interpolated from a table [m]."""

    shoe_md: jax.Array = eqx.field(converter=_arr)
    casing_id: jax.Array = eqx.field(converter=_arr)
    hole_diameter: jax.Array = eqx.field(converter=_arr)
    md_table: jax.Array = eqx.field(converter=_arr)
    tvd_table: jax.Array = eqx.field(converter=_arr)

    @classmethod
    def from_well(cls, well, md_max=None, step: float = 10.0) -> HoleGeometry:
        from .trajectory import position_at

        top = float(md_max) if md_max is not None else float(well.survey.md[-1])
        md = np.linspace(0.0, max(top, 1.0), max(2, int(math.ceil(max(top, 1.0) / step)) + 1))
        cid = well.casing_id if well.casing_id is not None else well.hole_diameter
        return cls(well.casing_shoe_md, cid, well.hole_diameter, md,
                   position_at(well.survey, md)[:, 2])

    def diameter_at(self, md):
        return jnp.where(md < self.shoe_md, self.casing_id, self.hole_diameter)

    def tvd_at(self, md):
        return jnp.interp(md, self.md_table, self.tvd_table)


def _in_hole(sg: StringFlowGeometry, bit_depth):
    md_bot = jnp.clip(bit_depth - (sg.u_top - sg.length), 0.0, None)
    md_top = jnp.clip(bit_depth - sg.u_top, 0.0, None)
    return md_top, md_bot


def tnd_fluid_load(h: Hydraulics, sg: StringFlowGeometry, hole: HoleGeometry, bit_depth,
                   hoist_speed=0.0, flow=0.0, scale=1.0):
    """Per-element fluid force for :func:`jaxdrill.tnd.profile`'s ``axial_load`` [N] (bit
    upward, positive where it pulls the string down), for the string hoisted at
    ``hoist_speed`` [m/s] (up positive, the T&D convention) with ``flow`` [m³/s] down through
    it relative to it (pump flow; closed-ended when 0), times ``scale`` (a fit parameter)."""
    md_top, md_bot = _in_hole(sg, bit_depth)
    d_h = hole.diameter_at(0.5 * (md_top + md_bot))
    f = element_fluid_drag(-_arr(hoist_speed), flow, sg.od, sg.od_tj, sg.tj_share, d_h,
                           md_bot - md_top, h.annulus_fluid, h.v_reg)
    return scale * f


def tnd_loads(params, string, wellbore, sg: StringFlowGeometry, hole: HoleGeometry,
              h: Hydraulics, bit_depth, hoist_speed=0.0, omega=0.0, flow=0.0, scale=1.0,
              wob=0.0, tob=0.0, scheme="heun"):
    """:func:`jaxdrill.tnd.loads` with the fluid's axial force on every element and the jets'
    push ρ Q²/A on the bit (both times ``scale``)."""
    from . import tnd

    load = tnd_fluid_load(h, sg, hole, bit_depth, hoist_speed, flow, scale)
    jets = scale * jet_force(flow, h.tfa, h.pipe_fluid.density)
    return tnd.loads(params, string, wellbore, bit_depth, hoist_speed, omega, wob=wob + jets,
                     tob=tob, scheme=scheme, axial_load=load)


def tension_profile(params, string, wellbore, sg: StringFlowGeometry, hole: HoleGeometry,
                    h: Hydraulics, bit_depth, hoist_speed=0.0, omega=0.0, flow=0.0,
                    scale=1.0, motor_dp=0.0, wob=0.0, tob=0.0) -> dict:
    """Effective and true tension [N] at the top of each element (bit upward) with the fluid
    forces, and the pressures used (SI). Effective tension T_e is what the soft-string model
    carries (buoyed weight); the true (steel) tension is T = T_e + p_i A_i − p_o A_o
    (Lubinski 1950; Klinkenberg 1951), p_i / p_o the bore and annulus pressures at the element
    top (hydrostatic at the T&D mud density plus the friction above), A_i, A_o the body's bore
    and outer areas. At the surface p_o = 0, so the hookload equals the effective tension,
    while the steel just below the top drive carries T_e + p_i A_i."""
    from . import tnd

    load = tnd_fluid_load(h, sg, hole, bit_depth, hoist_speed, flow, scale)
    jets = scale * jet_force(flow, h.tfa, h.pipe_fluid.density)
    T, M, Fn, md_top = tnd.profile(params, string, wellbore, bit_depth, hoist_speed, omega,
                                   wob + jets, tob, axial_load=load)
    md_t, md_b = _in_hole(sg, bit_depth)
    dl = md_b - md_t
    d_h = hole.diameter_at(0.5 * (md_t + md_b))
    v = -_arr(hoist_speed)
    g_ann = _section_gradient(h, sg.od, sg.od_tj, sg.tj_share, d_h, flow, v) * dl  # [Pa]
    g_pipe = sg.pipe * pipe_gradient(flow, jnp.where(sg.pipe > 0, sg.id, 1.0), h.pipe_fluid,
                                     h.v_reg) * dl
    # friction above each element's top: elements above j are j+1..N-1 (bit upward)
    above = lambda x: jnp.cumsum(x[::-1])[::-1] - x  # noqa: E731
    tvd_top = hole.tvd_at(md_t)
    p_hyd = params.mud_density * G0 * tvd_top
    bit = bit_pressure_drop(flow, h.tfa, h.pipe_fluid.density, h.cd)
    p_bore_top = jnp.sum(g_pipe) + bit + _arr(motor_dp) + jnp.sum(g_ann)
    motor_above = jnp.cumsum(1.0 - sg.pipe[::-1])[::-1] - (1.0 - sg.pipe)  # motors above j
    p_o = p_hyd + above(g_ann)
    p_i = p_hyd + p_bore_top - above(g_pipe) - jnp.where(motor_above > 0, _arr(motor_dp), 0.0)
    a_i = 0.25 * jnp.pi * sg.id**2
    a_o = 0.25 * jnp.pi * sg.od**2
    return dict(md_top=md_top, effective=T, true=T + p_i * a_i - p_o * a_o, torque=M,
                normal_force=Fn, p_bore=p_i, p_annulus=p_o, fluid_load=load)



# -- the [hydraulics] section of a scenario file ----------------------------------------------
FANN_SPEEDS = (600, 300, 200, 100, 6, 3)  # rpm of the fann_<rpm> fields


@dataclass(frozen=True)
class HydraulicsConfig:
    """A scenario's ``[hydraulics]`` section in SI (see datasets/scenarios/README.md). The mud
    density is the well's (``[well] mud_density``); pore and fracture limits are equivalent
    densities [kg/m³]."""

    model: str
    fann: dict | None = None  # rpm -> dial reading
    method: str = "api"
    low_shear_annulus: bool = False
    viscosity: float | None = None  # [Pa s]
    plastic_viscosity: float | None = None  # [Pa s]
    yield_point: float | None = None  # [Pa]
    consistency: float | None = None  # [Pa s^n]
    n: float | None = None
    flow: float = 0.0  # [m³/s]
    tfa: float = 0.0  # [m²]
    cd: float = 0.95
    surface_loss: float = 0.0  # [Pa] at ``flow``
    pore: float | None = None  # [kg/m³]
    fracture: float | None = None  # [kg/m³]
    compressibility: float = 0.0  # [1/Pa]
    thermal_expansion: float = 0.0  # [1/K]
    surface_temperature: float = 288.15  # [K]
    temperature_gradient: float = 0.0  # [K/m]
    trip_speed: float = 0.5  # [m/s]
    max_trip_speed: float = 2.0  # [m/s]
    tool_joint_share: float = TOOL_JOINT_SHARE
    element_length: float = 30.0  # [m]
    motor_torque: float = 0.0  # [N m]
    extra: dict = field(default_factory=dict)

    @classmethod
    def from_table(cls, p: dict) -> HydraulicsConfig:
        """From :func:`jaxdrill.config.parse_table` output (SI); raises ValueError naming the
        field and the fix."""
        from .rheology import MODELS

        if p.get("model") is None:
            raise ValueError(f"hydraulics.model: missing; give model = one of {MODELS}")
        fann = {r: p[f"fann_{r}"] for r in FANN_SPEEDS if p.get(f"fann_{r}") is not None}
        names = ("viscosity", "plastic_viscosity", "yield_point", "consistency", "n")
        given = [k for k in names if p.get(k) is not None]
        model = p["model"]
        if fann and given:
            raise ValueError(f"hydraulics.{given[0]}: give Fann readings (fann_600, ...) or "
                             "the model's parameters, not both")
        if not fann:
            need = {"newtonian": ("viscosity",), "bingham": ("plastic_viscosity", "yield_point"),
                    "power_law": ("consistency", "n"),
                    "herschel_bulkley": ("yield_point", "consistency", "n")}[model]
            miss = [k for k in need if p.get(k) is None]
            if miss:
                raise ValueError(f"hydraulics.{miss[0]}: missing; a {model} fluid needs "
                                 f"{', '.join(need)} (or Fann readings fann_600, fann_300, ...)")
            extra = [k for k in given if k not in need]
            if extra:
                raise ValueError(f"hydraulics.{extra[0]}: not a parameter of a {model} fluid "
                                 f"(it takes {', '.join(need)})")
        if p.get("nozzles") is not None and p.get("tfa") is not None:
            raise ValueError("hydraulics.tfa: give nozzles (32nds) or tfa, not both")
        if p.get("nozzles") is not None:
            tfa = nozzle_area(p["nozzles"])
        elif p.get("tfa") is not None:
            tfa = float(p["tfa"])
        else:
            raise ValueError("hydraulics.nozzles: missing; give the bit nozzles in 32nds "
                             "(nozzles = [12, 12, 12]) or the total flow area (tfa_in2 = 0.33)")
        limits = {}
        for k in ("pore", "fracture"):
            emw, grad = p.get(f"{k}_emw"), p.get(f"{k}_gradient")
            if emw is not None and grad is not None:
                raise ValueError(f"hydraulics.{k}_gradient: give {k}_emw or {k}_gradient, "
                                 "not both")
            limits[k] = emw if emw is not None else (None if grad is None else grad / G0)
        if (limits["pore"] is not None and limits["fracture"] is not None
                and not limits["pore"] < limits["fracture"]):
            raise ValueError("hydraulics.fracture_emw: the fracture limit must exceed the pore "
                             "limit")
        if not 0 <= p.get("tool_joint_share", TOOL_JOINT_SHARE) < 1:
            raise ValueError("hydraulics.tool_joint_share: must be within 0..1")
        if p.get("method", "api") != "api" and model != "herschel_bulkley":
            raise ValueError("hydraulics.method: only Herschel-Bulkley fits from Fann readings "
                             "have a method")
        if p.get("low_shear_annulus") and not (fann and model == "power_law"):
            raise ValueError("hydraulics.low_shear_annulus: applies to a power-law fluid from "
                             "Fann readings (annulus from θ100 and θ3, API RP 13D 1995)")
        if p.get("discharge_coefficient") is not None:
            p = {**p, "cd": p["discharge_coefficient"]}
        kw = {k: p[k] for k in ("flow", "cd", "surface_loss", "compressibility",
                                "thermal_expansion", "surface_temperature",
                                "temperature_gradient", "trip_speed", "max_trip_speed",
                                "tool_joint_share", "element_length", "motor_torque", "method",
                                "low_shear_annulus") if p.get(k) is not None}
        cfg = cls(model=model, fann=fann or None, tfa=tfa, pore=limits["pore"],
                  fracture=limits["fracture"], **{k: p[k] for k in given}, **kw)
        cfg.fluids(1000.0)  # check the readings now (clear error at load time)
        return cfg

    def fluids(self, density: float) -> tuple[Fluid, Fluid]:
        """(pipe, annulus) fluids at surface ``density`` [kg/m³]."""
        from . import rheology as rh

        kw = dict(compressibility=self.compressibility,
                  thermal_expansion=self.thermal_expansion,
                  reference_temperature=self.surface_temperature)
        if self.fann:
            if self.model == "power_law" and self.low_shear_annulus:
                return rh.api_power_law(self.fann, density, **kw)
            f = rh.from_fann(self.fann, self.model, density, method=self.method, **kw)
            return f, f
        m = self.model
        if m == "newtonian":
            f = Fluid.newtonian(self.viscosity, density, **kw)
        elif m == "bingham":
            f = Fluid.bingham(self.plastic_viscosity, self.yield_point, density, **kw)
        elif m == "power_law":
            f = Fluid.power_law(self.consistency, self.n, density, **kw)
        else:
            f = Fluid.herschel_bulkley(self.yield_point, self.consistency, self.n, density, **kw)
        return f, f

    def system(self, density: float) -> Hydraulics:
        """The :class:`Hydraulics` of this section with the mud at ``density`` [kg/m³]."""
        pipe, ann = self.fluids(density)
        return Hydraulics(pipe, ann, self.tfa, cd=self.cd, surface_loss=self.surface_loss,
                          surface_flow=self.flow if self.flow > 0 else 1.0,
                          surface_temperature=self.surface_temperature,
                          temperature_gradient=self.temperature_gradient)
