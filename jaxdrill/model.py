"""The coupled axial-torsional lumped model (seed 000), vectorised over elements.

Topology. Element i (top to bottom) is a rigid mass at its centre; springs join the centres of
neighbouring elements (series stiffness of the two half elements), and spring 1 joins the top
drive to the centre of element 1 (half an element). The bit face lies half an element below the
last centre. Lumping at element centres keeps every element's weight in the string (the hanging
hookload is exact) and converges as N grows (see tests/test_model.py).

State (:class:`State`): axial displacement u and twist φ of each element *relative to the top
drive* (u = z − z_block, φ = θ − θ_td; twist stays small although rotation reaches thousands of
radians), absolute axial velocity v and rotary speed ω, and the rock surface s under the bit
(see ``jaxdrill.bit``). Positions along the hole move with the string: each element's
inclination, curvature and cased/open-hole flag are looked up at its current measured depth.

Forces on element i (down and clockwise positive):
  m v̇ = −T_i + T_{i+1} + W cos I − F_fric,ax − c_bh,ax v  (− WOB on the last element)
  J ω̇ =  Q_i − Q_{i+1} − r F_fric,tan − c_bh,t r² ω      (− TOB on the last element)
with spring tension T_i = k_a,i (u_i − u_{i−1}) + c_a,i (v_i − v_{i−1}) and spring torque
Q_i = k_t,i (φ_{i−1} − φ_i) + c_t,i (ω_{i−1} − ω_i) (element 0 is the top drive). W is the
buoyed weight (effective-tension approach: the surface hookload is the true tension at the top).
The contact normal force is the soft-string one (Johancsik et al. 1984) written as a vector:
F_n = | T̄ (t_bottom − t_top) + W (ĝ − (ĝ·t) t) |, with T̄ the element's mean elastic tension and
t the unit tangents; it reduces to the seed's B_f m g sin I in a straight hole.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import bit as bitlaw
from . import sanity
from .buckling import bending_stiffness
from .contact import geometry, in_casing, table_tangent
from .hydraulics import TOOL_JOINT_SHARE, FlowPath, Hydraulics
from .materials import DEFAULT_MUD_DENSITY, G0, RHO_STEEL, buoyancy_factor
from .motor import MotorParams, MotorSpec
from .string import KINDS, DrillString
from .trajectory import Survey, tangent_at

__all__ = ["State", "Model", "ModelValueError", "Well", "StringFluid", "build_model",
           "initial_state", "place", "stiffness_matrices", "DAMPING_SHARES", "C_BH_SPLITS",
           "NORMAL_FORCE_LAWS", "STARTS"]

# Share of the total borehole damping by element kind (seed 000).
DAMPING_SHARES = {"collar": 0.5, "hwdp": 0.3, "drill_pipe": 0.2, "stabiliser": 0.5,
                  "motor": 0.5, "other": 0.2}
# borehole damping split (build_model's c_bh_split), normal-force laws and starts (place)
C_BH_SPLITS = ("by_kind", "per_length")
NORMAL_FORCE_LAWS = ("soft_string", "weight_only")
STARTS = ("equilibrium", "zero_displacement")


class State(NamedTuple):
    u: jnp.ndarray  # axial displacement relative to the block [m], (N,)
    phi: jnp.ndarray  # twist relative to the top drive [rad], (N,)
    v: jnp.ndarray  # axial velocity [m/s], (N,)
    w: jnp.ndarray  # rotary speed [rad/s], (N,)
    s: jnp.ndarray  # rock surface under the bit [m MD]: () or (cells,) with surface_cells > 1
    motor: jnp.ndarray | None = None  # mud-motor rotor angle relative to the stator [rad], ()


def _f(x):
    return jnp.asarray(x, dtype=float)


class ModelValueError(ValueError):
    """A model parameter out of its physical range; ``field`` names the parameter."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


def _show(x):
    x = np.asarray(x)
    return f"{float(x):.6g}" if x.size == 1 else f"min {np.nanmin(x):.6g}, max {np.nanmax(x):.6g}"


# parameter -> (valid values, what to do); everything a simulation divides by is > 0
_POS, _NONNEG = (lambda x: x > 0), (lambda x: x >= 0)
_CHECKS = {
    "mass": (_POS, "element masses must be > 0 [kg]: check the string's weights and lengths"),
    "inertia": (_POS, "element inertias must be > 0 [kg m²]: check od/id"),
    "k_axial": (_POS, "axial stiffnesses must be > 0 [N/m]: check E and the cross-sections"),
    "k_torsion": (_POS, "torsional stiffnesses must be > 0 [N m/rad]: check G and od/id"),
    "c_axial": (_NONNEG, "structural damping must be >= 0: rayleigh_beta >= 0"),
    "c_torsion": (_NONNEG, "structural damping must be >= 0: rayleigh_beta >= 0"),
    "weight": (_NONNEG, "buoyed weights must be >= 0: the mud is denser than steel"),
    "contact_radius": (_POS, "contact radii must be > 0 [m]"),
    "length": (_POS, "element lengths must be > 0 [m]"),
    "c_bh_tangential": (_NONNEG, "borehole damping must be >= 0: c_bh_total >= 0"),
    "c_bh_axial": (_NONNEG, "axial borehole damping must be >= 0: c_bh_axial_total >= 0"),
    "mu_s_cased": (_NONNEG, "friction coefficients must be >= 0"),
    "mu_k_cased": (_NONNEG, "friction coefficients must be >= 0"),
    "mu_s_open": (_NONNEG, "friction coefficients must be >= 0"),
    "mu_k_open": (_NONNEG, "friction coefficients must be >= 0"),
    "mu_s_override": (_NONNEG, "component friction overrides must be >= 0"),
    "mu_k_override": (_NONNEG, "component friction overrides must be >= 0"),
    "v_stribeck": (_POS, "the Stribeck velocity must be > 0 [m/s]"),
    "v_reg": (_POS, "the friction regularisation width v_reg must be > 0 [m/s] (1e-3 typical)"),
    "k_wob": (_NONNEG, "the cutting coefficient k_wob must be >= 0 [N/m]"),
    "k_tq": (_NONNEG, "the torque coefficient k_tq must be >= 0 [N m/m]"),
    "c_bit": (_NONNEG, "the bit damping c_bit must be >= 0 [N s/m]"),
    "doc_width": (_POS, "the depth-of-cut regularisation doc_width must be > 0 [m]"),
    "omega_width": (_POS, "the bit-speed regularisation omega_width must be > 0 [rad/s]"),
    "geo_step": (_POS, "the geometry table step must be > 0 [m]"),
    "string_length": (_POS, "the string length must be > 0 [m]"),
    "block_weight": (_NONNEG, "block_weight must be >= 0 [N]"),
    "hole_diameter": (_POS, "the open-hole diameter must be > 0 [m]"),
    "casing_id": (_POS, "the casing ID must be > 0 [m]"),
    "bending_stiffness": (_POS, "bending stiffnesses EI must be > 0 [N m²]: check E and od/id"),
    "buckling_weight": (_NONNEG, "buoyed weights per length must be >= 0 [N/m]"),
    "buckling_od": (_POS, "the buckling contact OD must be > 0 [m]"),
}


class StringFluid(eqx.Module):
    """The circulating fluid in the lumped model (``Model.fluid``, filled by
    ``build_model(hydraulics=...)``): the fluid system (:class:`jaxdrill.hydraulics.Hydraulics`:
    muds, bit nozzles, surface loss) and each element's flow cross-sections. The laws are
    :mod:`jaxdrill.hydraulics`'; :mod:`jaxdrill.forces` adds the drag and the jets, and
    :mod:`jaxdrill.channels` the standpipe pressure (:meth:`Model.flow_path`)."""

    hydraulics: Hydraulics
    od: jnp.ndarray = eqx.field(converter=_f)  # body OD per element [m]
    od_tj: jnp.ndarray = eqx.field(converter=_f)  # tool-joint OD (= od without) [m]
    tj_share: jnp.ndarray = eqx.field(converter=_f)  # tool joints' share of the length [-]
    bore: jnp.ndarray = eqx.field(converter=_f)  # bore ID where pipe = 1 (else 1, unused) [m]
    pipe: jnp.ndarray = eqx.field(converter=_f)  # 1 where the bore carries the flow (above a
    # motor's power section), 0 for the motor and below (their loss is the motor ΔP)


class Model(eqx.Module):
    """All parameters of one string in one well, as JAX arrays (fit, sweep, vmap any of them).

    Per-element arrays have shape (N,); friction coefficients are scalars for cased and open
    hole, with per-element overrides where ``*_override_mask`` is 1.
    """

    # per element
    mass: jnp.ndarray = eqx.field(converter=_f)  # [kg]
    inertia: jnp.ndarray = eqx.field(converter=_f)  # [kg m²]
    k_axial: jnp.ndarray = eqx.field(converter=_f)  # spring above element i [N/m]
    k_torsion: jnp.ndarray = eqx.field(converter=_f)  # [N m/rad]
    c_axial: jnp.ndarray = eqx.field(converter=_f)  # structural damping of spring i [N s/m]
    c_torsion: jnp.ndarray = eqx.field(converter=_f)  # [N m s/rad]
    weight: jnp.ndarray = eqx.field(converter=_f)  # buoyed weight [N]
    contact_radius: jnp.ndarray = eqx.field(converter=_f)  # [m]
    length: jnp.ndarray = eqx.field(converter=_f)  # [m]
    s_centre: jnp.ndarray = eqx.field(converter=_f)  # centre distance below string top [m]
    c_bh_tangential: jnp.ndarray = eqx.field(converter=_f)  # borehole damping [N s/m]
    c_bh_axial: jnp.ndarray = eqx.field(converter=_f)  # [N s/m]
    override_mask: jnp.ndarray = eqx.field(converter=_f)  # 1 where mu_*_override apply
    mu_s_override: jnp.ndarray = eqx.field(converter=_f)
    mu_k_override: jnp.ndarray = eqx.field(converter=_f)
    # friction
    mu_s_cased: jnp.ndarray = eqx.field(converter=_f)
    mu_k_cased: jnp.ndarray = eqx.field(converter=_f)
    mu_s_open: jnp.ndarray = eqx.field(converter=_f)
    mu_k_open: jnp.ndarray = eqx.field(converter=_f)
    v_stribeck: jnp.ndarray = eqx.field(converter=_f)  # [m/s]
    v_reg: jnp.ndarray = eqx.field(converter=_f)  # regularisation width [m/s]
    casing_shoe_md: jnp.ndarray = eqx.field(converter=_f)  # [m]
    # bit-rock
    formation_md: jnp.ndarray = eqx.field(converter=_f)  # knots [m MD]
    k_wob: jnp.ndarray = eqx.field(converter=_f)  # at the knots [N/m]
    k_tq: jnp.ndarray = eqx.field(converter=_f)  # at the knots [N m/m]
    c_bit: jnp.ndarray = eqx.field(converter=_f)  # bit axial damping [N s/m]
    doc_width: jnp.ndarray = eqx.field(converter=_f)  # [m]
    omega_width: jnp.ndarray = eqx.field(converter=_f)  # [rad/s]
    # geometry table along MD (uniform grid)
    geo_md0: jnp.ndarray = eqx.field(converter=_f)
    geo_step: jnp.ndarray = eqx.field(converter=_f)
    geo_tangent: jnp.ndarray = eqx.field(converter=_f)  # (G, 3)
    # placement
    md_top0: jnp.ndarray = eqx.field(converter=_f)  # MD of the string top at u = 0, t = 0 [m]
    string_length: jnp.ndarray = eqx.field(converter=_f)  # [m]
    block_weight: jnp.ndarray = eqx.field(converter=_f)  # added to the hookload output [N]
    # hole: open-hole diameter and casing ID (above casing_shoe_md) [m]
    hole_diameter: jnp.ndarray = eqx.field(converter=_f)
    casing_id: jnp.ndarray = eqx.field(converter=_f)
    # buckling (jaxdrill.buckling, the element_buckling channel): EI [N m²], buoyed weight per
    # length without the bit [N/m], contact OD of the clearance (tool joint, else body) [m]
    bending_stiffness: jnp.ndarray = eqx.field(converter=_f)
    buckling_weight: jnp.ndarray = eqx.field(converter=_f)
    buckling_od: jnp.ndarray = eqx.field(converter=_f)
    n_blades: int = eqx.field(static=True, default=1)
    motor: MotorParams | None = None  # a PDM in the BHA (jaxdrill.motor), or none
    surface_cells: int = eqx.field(static=True, default=1)  # rock-surface transport cells
    # cells of the blades on a full-revolution surface chain (asymmetric blades), or None
    blade_cells: tuple | None = eqx.field(static=True, default=None)
    # the contact normal force: "soft_string" (tension and weight, jaxdrill.contact) or
    # "weight_only" (the seed code's B_f m g sin I)
    normal_force_law: str = eqx.field(static=True, default="soft_string")
    # False: no weight along the axis (the seed code's axial equation; parity runs only)
    axial_gravity: bool = eqx.field(static=True, default=True)
    fluid: StringFluid | None = None  # the circulating fluid (drag, jets, SPP), or none

    def __check_init__(self):
        """Value checks on concrete parameters (a model built inside ``jit`` is checked by
        whoever gave it its values). The message names the :func:`build_model` argument; the
        scenario layer maps it to the field path of the TOML file."""
        leaves = [getattr(self, f) for f in _CHECKS]
        if any(isinstance(x, jax.core.Tracer) for x in leaves):
            return
        for name, (test, fix) in _CHECKS.items():
            x = np.asarray(getattr(self, name))
            if not np.all(np.isfinite(x)):
                raise ModelValueError(name, f"{name}: must be finite (got {_show(x)})")
            if not np.all(test(x)):
                raise ModelValueError(name, f"{name}: {fix} (got {_show(x)})")
        for kind in ("cased", "open"):
            ms, mk = float(getattr(self, f"mu_s_{kind}")), float(getattr(self, f"mu_k_{kind}"))
            if mk > ms:
                raise ModelValueError(f"mu_k_{kind}", f"mu_k_{kind}: kinetic friction ({mk}) "
                                      f"must not exceed static friction mu_s_{kind} ({ms})")
        over = np.asarray(self.override_mask) > 0
        if np.any(np.asarray(self.mu_k_override)[over] > np.asarray(self.mu_s_override)[over]):
            raise ModelValueError("mu_k_override", "component friction override: mu_k must not "
                                  "exceed mu_s")

    @property
    def n(self) -> int:
        return int(self.mass.shape[-1])

    # -- geometry -------------------------------------------------------------------------
    def tangent(self, md):
        """Unit tangent at measured depth(s) ``md`` by linear interpolation of the table."""
        return table_tangent(self.geo_tangent, self.geo_md0, self.geo_step, md)

    def element_md(self, block, u):
        """Centre MD of each element [m] given block travel and relative displacement."""
        return self.md_top0 + block + self.s_centre + u

    def bit_depth(self, block, u):
        """Bit MD [m] given block travel and relative displacements (the bit face is half an
        element below the last centre)."""
        return self.md_top0 + block + self.string_length + u[..., -1]

    @property
    def nominal_bit_depth(self):
        """Bit MD [m] of the unstretched string with the block at its start: the depth given
        to :func:`build_model` (before :func:`place` adds the static stretch)."""
        return self.md_top0 + self.string_length

    def hole_at(self, md):
        """Hole diameter [m] at measured depth(s) ``md``: the casing ID above the shoe, the
        open hole below (:func:`jaxdrill.contact.in_casing`)."""
        cased = in_casing(md, self.casing_shoe_md)
        return cased * self.casing_id + (1.0 - cased) * self.hole_diameter

    def flow_path(self, block, u) -> FlowPath:
        """The circulating path along the elements at block travel ``block`` and displacements
        ``u`` (one interval per element, hole by its centre depth), for
        :func:`jaxdrill.hydraulics.circulating`; needs a fluid (``build_model(hydraulics=...)``).
        TVDs are not filled (the circulating losses do not use them)."""
        fl = self.fluid
        md = self.element_md(block, u)
        half = 0.5 * self.length
        zero = jnp.zeros_like(md)
        return FlowPath(md_top=md - half, md_bot=md + half, tvd_top=zero, tvd_bot=zero,
                        od=fl.od, od_tj=fl.od_tj, tj_share=fl.tj_share, id=fl.bore,
                        pipe=fl.pipe, hole=self.hole_at(md),
                        cased=in_casing(md, self.casing_shoe_md),
                        component=np.arange(self.n), has_motor=self.motor is not None)

    def mu(self, md):
        """(μ_s, μ_k) of each element at centre depths ``md``."""
        cased = in_casing(md, self.casing_shoe_md)
        mu_s = cased * self.mu_s_cased + (1.0 - cased) * self.mu_s_open
        mu_k = cased * self.mu_k_cased + (1.0 - cased) * self.mu_k_open
        m = self.override_mask
        return m * self.mu_s_override + (1 - m) * mu_s, m * self.mu_k_override + (1 - m) * mu_k

    def rock(self, hole_depth):
        """(k_WOB, k_TQ) at the hole depth."""
        return (bitlaw.interp_profile(hole_depth, self.formation_md, self.k_wob),
                bitlaw.interp_profile(hole_depth, self.formation_md, self.k_tq))


# -- construction -----------------------------------------------------------------------------
class Well:
    """The hole: survey, open-hole diameter [m], casing shoe MD [m] and casing ID [m], mud
    density [kg/m³]."""

    def __init__(self, survey: Survey, hole_diameter: float, casing_shoe_md: float = 0.0,
                 casing_id: float | None = None, mud_density: float = DEFAULT_MUD_DENSITY):
        if not isinstance(survey, Survey):
            raise TypeError("well.survey must be a jaxdrill.trajectory.Survey")
        if not hole_diameter > 0:
            raise ValueError("well.hole_diameter must be > 0 [m]")
        if casing_shoe_md < 0:
            raise ValueError("well.casing_shoe_md must be >= 0 [m]")
        if casing_id is not None and not casing_id > 0:
            raise ValueError("well.casing_id must be > 0 [m]")
        if not (0 <= mud_density < RHO_STEEL):
            raise ValueError("well.mud_density must be within 0..7840 kg/m³")
        self.survey, self.hole_diameter = survey, float(hole_diameter)
        self.casing_shoe_md, self.casing_id = float(casing_shoe_md), casing_id
        self.mud_density = float(mud_density)

    @property
    def buoyancy_factor(self) -> float:
        return buoyancy_factor(self.mud_density)


def _series(a, b):
    return a * b / (a + b)


def build_model(string: DrillString, well: Well, *, ccs=20e6, formation=None, k_wob=None,
                k_tq=None, mu_rock="linear", wob_ss=bitlaw.WOB_SS, rop_ss=bitlaw.ROP_SS,
                rpm_ss=bitlaw.RPM_SS, element_length=None, bit_depth=None,
                mu_s_cased=0.25, mu_k_cased=0.20, mu_s_open=0.30, mu_k_open=0.25,
                v_stribeck=0.05, v_reg=1e-3, c_bh_total=7500.0, c_bh_axial_total=None,
                c_bh_split="by_kind", normal_force="soft_string", axial_gravity=True,
                rayleigh_beta=2e-3, c_bit=0.0, doc_width=1e-6, omega_width=1e-2,
                motor: MotorSpec | None = None, spp_coefficient=0.0, surface_cells=1,
                blade_angles=None, hydraulics: Hydraulics | None = None,
                tool_joint_share=TOOL_JOINT_SHARE,
                block_weight=0.0, geometry_step=None) -> Model:
    """Discretise ``string`` in ``well`` into a :class:`Model`.

    Args (SI): ``ccs`` [Pa] of a homogeneous rock, or ``formation`` (``jaxdrill.bit.Formation``)
    by depth, or ``k_wob`` [N/m] and ``k_tq`` [N m/m] given directly; ``mu_rock`` the rock
    friction law of k_TQ (``"linear"``, ``"loglinear"`` or the seed code's ``"seed_log"``,
    :mod:`jaxdrill.bit`), ``wob_ss`` [N], ``rop_ss`` [m/s], ``rpm_ss`` [rev/min] the steady-state
    reference of the CCS correlations (seed 000: 1500 lbf, 27 m/h, 120 rpm). ``bit_depth``
    [m MD] of the bit at t = 0 (default: the string length, i.e. string top at the rotary
    table).

    Borehole damping. ``c_bh_split="by_kind"`` (default): ``c_bh_total`` [N s/m] is the total
    tangential damping, shared by kind (``DAMPING_SHARES``) and by length within a kind, each
    element's torque c_t,i r_i² ω at its own contact radius; ``c_bh_axial_total`` defaults to
    the seed's c_t ROP_ss / (RPM_ss π D_tj) ratio. ``"per_length"`` (the seed code's):
    c_t,i = c_bh_total / L_i on every element with the drill pipe's equivalent contact radius
    r_dp for all (torque c_bh_total / L_i r_dp² ω), and c_a,i = c_a / L_i with the seed's
    c_a = c_bh_total (ROP_ss D_dp² / (D_hole² − D_dp²)) / RPM_ss π D_eq (``c_bh_axial_total``
    replaces c_a when given).

    ``normal_force``: ``"soft_string"`` (tension and weight, :mod:`jaxdrill.contact`) or the
    seed code's ``"weight_only"`` (B_f m g sin I, inclination at the element's bottom end).
    ``axial_gravity=False`` drops the weight along the axis (the seed code's axial equation,
    for parity runs only: the hookload then carries no weight).

    ``hydraulics`` (:class:`jaxdrill.hydraulics.Hydraulics`, default none) adds the fluid's
    drag on every element and the jets' push on the bit (:func:`jaxdrill.forces.net_forces`)
    at the drive's pump flow, and the standpipe pressure from the circulating losses (instead
    of ``spp_coefficient``'s k Q²). Without an explicit ``c_bh_axial_total`` the axial
    borehole damping is then 0: the seed's c_a stands for the same mud drag.
    ``tool_joint_share``: the length share at the tool-joint OD in the fluid drag.

    ``rayleigh_beta`` [s] gives structural damping c = β k of every spring.
    ``v_reg`` [m/s] and ``omega_width`` [rad/s] are the friction and bit regularisation widths.
    """
    sanity.check_build(string, well, element_length, bit_depth, surface_cells, friction=dict(
        mu_s_cased=mu_s_cased, mu_k_cased=mu_k_cased, mu_s_open=mu_s_open, mu_k_open=mu_k_open))
    el = string.elements(element_length)
    n = el.n
    L_string = string.length
    if bit_depth is None:
        bit_depth = L_string
    if bit_depth < L_string - 1e-9:
        raise ValueError(f"bit_depth ({bit_depth:.2f} m) is shallower than the string length "
                         f"({L_string:.2f} m): the string top would be above the rotary table")
    for name, val, choices in (("c_bh_split", c_bh_split, C_BH_SPLITS),
                               ("normal_force", normal_force, NORMAL_FORCE_LAWS)):
        if val not in choices:
            raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))} "
                             f"(got {val!r})")
    for name, val in (("wob_ss", wob_ss), ("rop_ss", rop_ss), ("rpm_ss", rpm_ss)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be > 0 (got {val!r})")
    bf = well.buoyancy_factor
    mass = el.mass
    ea, gj = el.EA, el.GJ
    half = 0.5 * el.length
    k_a = np.empty(n)
    k_t = np.empty(n)
    k_a[0], k_t[0] = ea[0] / half[0], gj[0] / half[0]
    k_a[1:] = _series(ea[:-1] / half[:-1], ea[1:] / half[1:])
    k_t[1:] = _series(gj[:-1] / half[:-1], gj[1:] / half[1:])

    d_c = el.contact_diameter
    dh = well.hole_diameter
    rpm_ss_hz = rpm_ss / 60.0
    if c_bh_split == "by_kind":
        # borehole damping shared by kind, then by length within a kind
        kinds = [KINDS[k] for k in el.kind]
        present = sorted(set(kinds))
        share_sum = sum(DAMPING_SHARES[k] for k in present)
        c_t = np.zeros(n)
        for k in present:
            sel = np.array([kk == k for kk in kinds])
            share = c_bh_total * DAMPING_SHARES[k] / share_sum
            c_t[sel] = share * el.length[sel] / el.length[sel].sum()
        if c_bh_axial_total is None:
            ratio = rop_ss / (rpm_ss_hz * np.pi * d_c)
            c_a = c_t * ratio * d_c**2 / np.maximum(dh**2 - d_c**2, 1e-4)
        else:
            c_a = c_bh_axial_total * c_t / max(c_bh_total, 1e-12)
    else:
        # the seed code: c_t / L_i on every element at the drill pipe's contact radius, and its
        # axial c_a / L_i (its "mud velocity drag" ratio D_dp² / (D_hole² − D_dp²))
        dp = [i for i, c in enumerate(string.components) if c.kind == "drill_pipe"]
        if dp:
            ref = string.components[dp[0]]
            d_ref, od_ref = np.full(n, ref.contact_diameter), np.full(n, ref.od)
        else:  # no drill pipe: each element's own
            d_ref, od_ref = d_c, el.od
        c_t = c_bh_total / el.length * (d_ref / d_c) ** 2
        if c_bh_axial_total is None:
            mult = od_ref**2 / np.maximum(dh**2 - od_ref**2, 1e-4)
            c_a = c_bh_total * (rop_ss * mult) / rpm_ss_hz * np.pi * d_ref / el.length
        else:
            c_a = c_bh_axial_total / el.length

    # rock
    d_bit = string.bit.diameter
    if k_wob is not None or k_tq is not None:
        if k_wob is None or k_tq is None:
            raise ValueError("give both k_wob and k_tq, or neither (then ccs/formation is used)")
        fmd, kw, kt = np.array([0.0, 1.0]), np.full(2, float(k_wob)), np.full(2, float(k_tq))
    else:
        form = formation if formation is not None else bitlaw.Formation([0.0], [ccs])
        fmd, fccs = form.profile(0.0, bit_depth + 5000.0)
        kw = bitlaw.k_wob_from_ccs(fccs, d_bit, wob_ss, rop_ss, rpm_ss)
        kt = bitlaw.k_tq_from_ccs(fccs, d_bit, mu_rock, wob_ss, rop_ss, rpm_ss)

    # geometry table from the survey
    md_max = max(float(well.survey.md[-1]), bit_depth) + 2000.0
    step = geometry_step or max(0.5, min(5.0, float(np.min(el.length)) / 4.0))
    grid = np.arange(0.0, md_max + step, step)
    tang = tangent_at(well.survey, grid)

    mask = np.isfinite(el.mu_s_override) | np.isfinite(el.mu_k_override)
    mu_s_o = np.where(np.isfinite(el.mu_s_override), el.mu_s_override,
                      np.where(np.isfinite(el.mu_k_override), el.mu_k_override, 0.0))
    mu_k_o = np.where(np.isfinite(el.mu_k_override), el.mu_k_override, mu_s_o)
    mu_s_o = np.maximum(mu_s_o, mu_k_o)

    casing_id = well.casing_id if well.casing_id is not None else well.hole_diameter
    fluid = None
    if hydraulics is not None:
        fluid = _string_fluid(string, el, hydraulics, tool_joint_share, dh, casing_id,
                              well.casing_shoe_md, spp_coefficient)
        if c_bh_axial_total is None:
            c_a = np.zeros(n)  # the fluid drag replaces the seed's axial borehole damping

    # buckling: EI, buoyed weight per length without the bit, contact OD (tool joint, else body)
    mass_body = mass.copy()
    mass_body[-1] -= string.bit.mass
    tj_od = np.where(np.isfinite(el.tool_joint_od), el.tool_joint_od, el.od)

    return Model(
        mass=mass, inertia=el.inertia, k_axial=k_a, k_torsion=k_t,
        c_axial=rayleigh_beta * k_a, c_torsion=rayleigh_beta * k_t,
        weight=mass * G0 * bf, contact_radius=0.5 * d_c, length=el.length,
        s_centre=el.s_centre, c_bh_tangential=c_t, c_bh_axial=c_a,
        override_mask=mask.astype(float), mu_s_override=mu_s_o, mu_k_override=mu_k_o,
        mu_s_cased=mu_s_cased, mu_k_cased=mu_k_cased, mu_s_open=mu_s_open, mu_k_open=mu_k_open,
        v_stribeck=v_stribeck, v_reg=v_reg, casing_shoe_md=well.casing_shoe_md,
        formation_md=fmd, k_wob=kw, k_tq=kt, c_bit=c_bit, doc_width=doc_width,
        omega_width=omega_width, geo_md0=0.0, geo_step=step, geo_tangent=tang,
        md_top0=bit_depth - L_string, string_length=L_string, block_weight=block_weight,
        hole_diameter=dh, casing_id=casing_id,
        bending_stiffness=np.asarray(bending_stiffness(el.E, el.od, el.id)),
        buckling_weight=mass_body / el.length * G0 * bf, buckling_od=tj_od,
        n_blades=int(string.bit.blades),
        motor=_place_motor(string, el, motor, 0.0 if fluid is not None else spp_coefficient),
        surface_cells=_cells(surface_cells),
        blade_cells=_blade_cells(blade_angles, surface_cells, string.bit.blades),
        normal_force_law=normal_force, axial_gravity=bool(axial_gravity), fluid=fluid,
    )


def _string_fluid(string, el, hydraulics, tool_joint_share, hole, casing_id, shoe_md,
                  spp_coefficient) -> StringFluid:
    """Per-element flow cross-sections (as :func:`jaxdrill.hydraulics.flow_path` cuts a string),
    checked against the hole."""
    if not isinstance(hydraulics, Hydraulics):
        raise TypeError("hydraulics must be a jaxdrill.hydraulics.Hydraulics (e.g. "
                        "Hydraulics.single(fluid, tfa) or HydraulicsConfig.system(density))")
    if spp_coefficient:
        raise ValueError("spp_coefficient: give it or hydraulics, not both (with a fluid the "
                         "standpipe pressure comes from the circulating losses)")
    if not 0 <= tool_joint_share < 1:
        raise ValueError(f"tool_joint_share must be within 0..1 (got {tool_joint_share!r})")
    has_tj = np.isfinite(el.tool_joint_od)
    od_tj = np.where(has_tj, el.tool_joint_od, el.od)
    narrowest = min(hole, casing_id) if shoe_md > 0 else hole
    if np.max(od_tj) >= narrowest:
        i = int(np.argmax(od_tj))
        comp = string.components[el.component[i]]
        raise ValueError(f"{comp.name or comp.kind}: OD {od_tj[i]:.4f} m does not fit in the "
                         f"hole ({narrowest:.4f} m): no annulus for the fluid")
    motor_at = [i for i, c in enumerate(string.components) if c.kind == "motor"]
    pipe = el.component < (motor_at[0] if motor_at else len(string.components))
    if np.any(pipe & (el.id <= 0)):
        comp = string.components[el.component[int(np.argmax(pipe & (el.id <= 0)))]]
        raise ValueError(f"{comp.name or comp.kind}: id is 0, so the mud has no flow path "
                         "through it; give its bore, or place it below a 'motor' component")
    return StringFluid(hydraulics=hydraulics, od=el.od, od_tj=od_tj,
                       tj_share=np.where(has_tj, tool_joint_share, 0.0),
                       bore=np.where(pipe, el.id, 1.0), pipe=pipe.astype(float))


def _blade_cells(angles, cells, blades):
    """Cells of unequally spaced blades on a full-revolution chain of ``cells`` cells."""
    if angles is None:
        return None
    a = np.mod(np.asarray(angles, dtype=float), 2 * np.pi)
    if a.ndim != 1 or a.size != blades:
        raise ValueError(f"blade_angles: give one angle [rad] per blade ({blades} blades)")
    c = np.round(a / (2 * np.pi) * cells).astype(int) % cells
    if len(set(c.tolist())) != c.size or cells < 4 * blades:
        raise ValueError("blade_angles: blades fall in the same surface cell; raise "
                         f"surface_cells (now {cells}; use at least 4 per blade and more for "
                         "close blades)")
    return tuple(sorted(c.tolist()))


def _cells(m):
    if int(m) != m or m < 1:
        raise ValueError("surface_cells must be a positive integer (1: first-order surface "
                         "model; more: transport of the surface between blades)")
    return int(m)


def _place_motor(string: DrillString, el, spec, spp_coefficient):
    """The motor sits at the bottom of the string's (single) ``motor`` component: the rotor
    turns everything below it, which must be at least one element (the rotor / bit box)."""
    motor_comps = [i for i, c in enumerate(string.components) if c.kind == "motor"]
    if spec is None:
        if motor_comps:
            raise ValueError("string has a 'motor' component but build_model got no motor=: "
                             "pass motor=MotorSpec(...) (jaxdrill.motor), or use a collar")
        return None
    if len(motor_comps) != 1:
        raise ValueError("motor=: the string needs exactly one component of kind 'motor' (the "
                         f"stator housing); found {len(motor_comps)}")
    ci = motor_comps[0]
    below = np.nonzero(el.component > ci)[0]
    if below.size == 0:
        raise ValueError("motor: add a component below the motor (the rotor / bit box, e.g. "
                         "Component('other', length=1.0, od=..., id=...)); the rotor turns it")
    if not spp_coefficient >= 0:
        raise ValueError("spp_coefficient must be >= 0 [Pa s²/m⁶]")
    return MotorParams.from_spec(spec, int(below[0]), spp_coefficient)


def initial_state(model: Model, hole_depth=None, wob=0.0, start="equilibrium") -> State:
    """The state at t = 0 and the string-top MD that places the bit at the build depth.

    ``start="equilibrium"`` (default): static equilibrium at rest, the string hanging (bit off
    bottom or just touching) or resting on bottom with ``wob`` [N]. Friction is zero at rest,
    so the frictionless static tensions T_j = Σ_{i≥j} W_i cos I_i − WOB are an exact
    equilibrium of the model. ``"zero_displacement"``: at rest with every displacement zero
    (the seed code's start; unstretched, so with axial gravity the string then settles), the
    bit at the build depth, no WOB.

    ``hole_depth`` [m MD] defaults to the bit depth (bit touching bottom without load). The bit
    is placed at ``md_top0 + string_length`` (the depth given to :func:`build_model`)."""
    if start not in STARTS:
        raise ValueError(f"start must be one of {', '.join(map(repr, STARTS))} (got {start!r})")
    u0 = jnp.zeros(model.n)
    bit0 = model.nominal_bit_depth
    if hole_depth is None:
        hole_depth = bit0
    if start == "zero_displacement":
        if not isinstance(wob, jax.core.Tracer) and float(wob) != 0.0:
            raise ValueError("start='zero_displacement' starts without WOB (wob must be 0); "
                             "use start='equilibrium' for a bit resting on bottom")
        hole = jnp.asarray(hole_depth, float)
        hole = eqx.error_if(hole, hole < bit0 - 1e-9, "initial_state: hole_depth is above the "
                            "bit; give hole_depth >= bit depth")
        y = State(u=u0, phi=jnp.zeros(model.n), v=jnp.zeros(model.n), w=jnp.zeros(model.n),
                  s=hole if model.surface_cells == 1 else jnp.full(model.surface_cells, hole),
                  motor=None if model.motor is None else jnp.zeros(()))
        return y, model.md_top0
    # inclination at the unstretched position; the stretch (cm) does not change it materially
    cos_inc = geometry(model, 0.0, u0).cos_inc
    along = model.weight * cos_inc if model.axial_gravity else jnp.zeros(model.n)
    tension = jnp.cumsum(along[::-1])[::-1] - wob
    u = jnp.cumsum(tension / model.k_axial)
    # shift so that the bit sits at the requested depth: u is relative to the block, and the
    # block reference is chosen so that the bit is at md_top0 + string_length with this stretch
    model_md_top = model.md_top0 - u[-1]
    k_wob, _ = model.rock(hole_depth)
    hole_depth = jnp.asarray(hole_depth, float)
    wob = jnp.asarray(wob, float)
    hole_depth = eqx.error_if(
        hole_depth, (wob <= 0) & (hole_depth < bit0 - 1e-9),
        "initial_state: hole_depth is above the bit; give hole_depth >= bit depth, or a wob > 0 "
        "for a bit on bottom")
    # on bottom with a load: the rock surface sits one elastic penetration above the bit
    s = jnp.where(wob > 0, bit0 - wob / k_wob, hole_depth)
    y = State(u=u, phi=jnp.zeros(model.n), v=jnp.zeros(model.n), w=jnp.zeros(model.n),
              s=jnp.asarray(s, float) if model.surface_cells == 1
              else jnp.full(model.surface_cells, s, dtype=float),
              motor=None if model.motor is None else jnp.zeros(()))
    return y, model_md_top


def place(model: Model, hole_depth=None, wob=0.0, start="equilibrium"):
    """(model, y0): the model with its string top placed so that the bit is at the build depth
    in static equilibrium (or unstretched, ``start="zero_displacement"``: :func:`initial_state`),
    and the state at t = 0."""
    y0, md_top = initial_state(model, hole_depth, wob, start)
    return eqx.tree_at(lambda m: m.md_top0, model, md_top), y0


def stiffness_matrices(model: Model):
    """Linear mass and stiffness matrices (numpy) of the axial and torsional chains, top drive
    clamped: for modal analysis and tests."""
    ka = np.asarray(model.k_axial)
    kt = np.asarray(model.k_torsion)

    def chain(k):
        k_next = np.append(k[1:], 0.0)
        return np.diag(k + k_next) - np.diag(k[1:], 1) - np.diag(k[1:], -1)

    return (np.diag(np.asarray(model.mass)), chain(ka), np.diag(np.asarray(model.inertia)),
            chain(kt))

