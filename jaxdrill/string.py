"""Drill-string components and their discretisation into lumped elements.

Components are listed top (surface) to bottom (bit) as a drilling engineer writes a string
tally. Each component is cut into elements; every element carries its own mass, polar inertia,
axial and torsional stiffness, contact diameter and kind. Geometry is done here once, in numpy;
the simulator turns the element table into JAX arrays (``jaxdrill.model``).

Choices, with sources:
- Polar mass moment of inertia of a tube J = m (Do² + Di²) / 8 (thick-walled cylinder). Seed 000
  writes 1/4 m (Do² + Di²), twice the tube value; we use the textbook value.
- Drill-pipe contact diameter with tool joints D_eq = (27 D + 3 D_tj) / 30 (seed 000, after
  Cayeux SPE-199678-MS: a 30 ft joint with about 3 ft of tool joint).
- Steel E = 210 GPa, G = 79.3 GPa, ρ = 7840 kg/m³ (seed 000) by default; each component's
  ``material`` (:class:`jaxdrill.materials.Steel`: E, G, ρ) may differ (another alloy, or the
  seed workbook's E and G for a parity run: :func:`Component.with_moduli`).
- Strength: an API grade (E, X, G, S; :data:`jaxdrill.limits.GRADES`) or a yield strength, and
  the tool-joint make-up torque, for the limits of the torque-and-drag plan
  (:mod:`jaxdrill.tnd_plan`); the dynamic model does not use them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import limits
from .materials import Steel
from .units import G0

__all__ = ["Steel", "Component", "DrillPipe", "HWDP", "Collar", "Stabiliser", "Motor", "Bit",
           "DrillString", "ElementTable", "KINDS"]

KINDS = ("drill_pipe", "hwdp", "collar", "stabiliser", "motor", "other")


def _positive(name, value, what="> 0"):
    if value is None or not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be {what} (got {value!r})")


@dataclass(frozen=True)
class Component:
    """One string component (a length of pipe of one kind), SI units.

    Attributes:
        kind: one of ``KINDS``; decides the default contact diameter and damping share.
        length: total length [m].
        od, id: body outer / inner diameter [m].
        tool_joint_od: tool-joint OD [m] (drill pipe, HWDP); ``None`` means no tool joints.
        mass_per_length: air mass per length [kg/m] (nominal weight / g). ``None`` means steel
            body ρ A.
        contact_od: contact diameter against the hole [m]; default by kind (see module doc).
        n_elements: number of lumped elements; ``None`` uses the string's target element length.
        mu_s, mu_k: friction coefficient overrides for this component (low-friction stabiliser,
            lubricant trial); ``None`` uses the hole's cased / open-hole values.
        name: a label for tables and plots.
        material: E, G [Pa] and density ρ [kg/m³] (:class:`jaxdrill.materials.Steel`, default
            steel); E and G set the axial and torsional stiffness and EI (buckling), ρ the mass
            when ``mass_per_length`` is not given.
        grade: API drill-pipe grade, one of ``E``, ``X``, ``G``, ``S`` (``E-75`` ... ``S-135``
            accepted); ``None``: not given.
        yield_strength: minimum yield strength [Pa] instead of a grade (another steel).
        makeup_torque: tool-joint make-up torque [N m]; ``None``: estimated in the plan.
    """

    kind: str
    length: float
    od: float
    id: float
    tool_joint_od: float | None = None
    mass_per_length: float | None = None
    contact_od: float | None = None
    n_elements: int | None = None
    mu_s: float | None = None
    mu_k: float | None = None
    name: str = ""
    material: Steel = field(default_factory=Steel)
    grade: str | None = None
    yield_strength: float | None = None
    makeup_torque: float | None = None

    def __post_init__(self):
        label = self.name or self.kind
        if self.kind not in KINDS:
            raise ValueError(f"{label}: kind must be one of {KINDS} (got {self.kind!r})")
        _positive(f"{label}.length", self.length)
        _positive(f"{label}.od", self.od)
        if self.id is None or self.id < 0:
            raise ValueError(f"{label}.id must be >= 0 (got {self.id!r})")
        if self.id >= self.od:
            raise ValueError(
                f"{label}: id ({self.id:.4f} m) must be smaller than od ({self.od:.4f} m); "
                "check that the two are not swapped and are in the same unit"
            )
        if self.tool_joint_od is not None and self.tool_joint_od < self.od:
            raise ValueError(f"{label}.tool_joint_od must be >= od (got {self.tool_joint_od!r})")
        if self.mass_per_length is not None:
            _positive(f"{label}.mass_per_length", self.mass_per_length)
        if self.contact_od is not None:
            _positive(f"{label}.contact_od", self.contact_od)
        if self.n_elements is not None and (int(self.n_elements) != self.n_elements
                                            or self.n_elements < 1):
            raise ValueError(f"{label}.n_elements must be a positive integer")
        for nm in ("mu_s", "mu_k"):
            v = getattr(self, nm)
            if v is not None and not (0 <= v < 5):
                raise ValueError(f"{label}.{nm} must be within 0..5 (got {v!r})")
        if self.grade is not None:
            if self.yield_strength is not None:
                raise ValueError(f"{label}: give grade or yield_strength, not both")
            try:
                object.__setattr__(self, "grade", limits.normalise_grade(self.grade))
            except ValueError as e:
                raise ValueError(f"{label}.{e}") from None
        if self.yield_strength is not None:
            _positive(f"{label}.yield_strength", self.yield_strength)
        if self.makeup_torque is not None:
            _positive(f"{label}.makeup_torque", self.makeup_torque)
        if not isinstance(self.material, Steel):
            raise ValueError(f"{label}.material must be a jaxdrill.materials.Steel(E, G, rho)")
        _positive(f"{label}.youngs_modulus (E)", self.material.E)
        _positive(f"{label}.shear_modulus (G)", self.material.G)
        _positive(f"{label}.material.rho", self.material.rho)

    def with_moduli(self, E=None, G=None) -> Component:
        """This component with Young's modulus ``E`` and shear modulus ``G`` [Pa] (None keeps
        the current value)."""
        from dataclasses import replace

        m = self.material
        return replace(self, material=Steel(m.E if E is None else float(E),
                                            m.G if G is None else float(G), m.rho))

    # -- derived section properties --------------------------------------------------------
    @property
    def area(self) -> float:  # [m²]
        return np.pi / 4.0 * (self.od**2 - self.id**2)

    @property
    def polar_moment(self) -> float:  # Ip [m⁴]
        return np.pi / 32.0 * (self.od**4 - self.id**4)

    @property
    def linear_mass(self) -> float:  # [kg/m]
        if self.mass_per_length is not None:
            return float(self.mass_per_length)
        return self.material.rho * self.area

    @property
    def contact_diameter(self) -> float:  # [m]
        if self.contact_od is not None:
            return float(self.contact_od)
        if self.tool_joint_od is not None:
            return (27.0 * self.od + 3.0 * self.tool_joint_od) / 30.0
        return float(self.od)

    @property
    def minimum_yield(self) -> float:
        """Minimum yield strength [Pa]: the given one, the grade's, the API Spec 7-1 value
        for a collar, else NaN (unknown)."""
        if self.yield_strength is not None:
            return float(self.yield_strength)
        if self.grade is not None:
            return limits.grade_yield(self.grade)
        if self.kind == "collar":
            return limits.collar_yield(self.od)
        return float("nan")

    @property
    def linear_inertia(self) -> float:  # polar mass moment of inertia per length [kg m]
        return self.linear_mass * (self.od**2 + self.id**2) / 8.0


def DrillPipe(length, od, id, tool_joint_od=None, mass_per_length=None, **kw) -> Component:
    return Component("drill_pipe", length, od, id, tool_joint_od, mass_per_length, **kw)


def HWDP(length, od, id, tool_joint_od=None, mass_per_length=None, **kw) -> Component:
    return Component("hwdp", length, od, id, tool_joint_od, mass_per_length, **kw)


def Collar(length, od, id, mass_per_length=None, **kw) -> Component:
    return Component("collar", length, od, id, None, mass_per_length, **kw)


def Stabiliser(length, od, id, blade_od, mass_per_length=None, **kw) -> Component:
    return Component("stabiliser", length, od, id, None, mass_per_length, contact_od=blade_od,
                     **kw)


def Motor(length, od, id, mass_per_length=None, **kw) -> Component:
    """Motor housing as a string component (the power section itself is ``jaxdrill.motor``)."""
    return Component("motor", length, od, id, None, mass_per_length, **kw)


@dataclass(frozen=True)
class Bit:
    """Drill bit: diameter [m] (= open-hole diameter unless the hole says otherwise), number of
    blades, and its mass [kg] lumped into the last element."""

    diameter: float
    blades: int = 1
    mass: float = 0.0

    def __post_init__(self):
        _positive("bit.diameter", self.diameter)
        if int(self.blades) != self.blades or self.blades < 1:
            raise ValueError(f"bit.blades must be a positive integer (got {self.blades!r})")
        if self.mass < 0:
            raise ValueError("bit.mass must be >= 0")


@dataclass(frozen=True)
class ElementTable:
    """Lumped elements, top to bottom (numpy, SI). Element i spans [md_top[i], md_bottom[i]]
    measured from the top of the string; its mass is lumped at its centre."""

    length: np.ndarray  # [m]
    mass: np.ndarray  # [kg]
    inertia: np.ndarray  # polar mass moment of inertia [kg m²]
    EA: np.ndarray  # axial rigidity [N]
    GJ: np.ndarray  # torsional rigidity [N m²]
    contact_diameter: np.ndarray  # [m]
    od: np.ndarray  # [m]
    id: np.ndarray  # [m]
    kind: np.ndarray  # index into KINDS
    component: np.ndarray  # index of the component each element belongs to
    mu_s_override: np.ndarray  # NaN where the hole value applies
    mu_k_override: np.ndarray  # NaN where the hole value applies
    E: np.ndarray | None = None  # Young's modulus [Pa]
    yield_strength: np.ndarray | None = None  # minimum yield [Pa], NaN where unknown
    tool_joint_od: np.ndarray | None = None  # [m], NaN without tool joints
    makeup_torque: np.ndarray | None = None  # [N m], NaN where not given

    @property
    def n(self) -> int:
        return int(self.length.size)

    @property
    def s_bottom(self) -> np.ndarray:  # distance from the top of the string [m]
        return np.cumsum(self.length)

    @property
    def s_top(self) -> np.ndarray:
        return self.s_bottom - self.length

    @property
    def s_centre(self) -> np.ndarray:
        return self.s_bottom - 0.5 * self.length


@dataclass(frozen=True)
class DrillString:
    """Components top to bottom, and the bit below the last one."""

    components: tuple[Component, ...]
    bit: Bit

    def __post_init__(self):
        object.__setattr__(self, "components", tuple(self.components))
        if not self.components:
            raise ValueError("drill string: at least one component is needed")

    @property
    def length(self) -> float:
        return float(sum(c.length for c in self.components))

    @property
    def air_weight(self) -> float:  # [N]
        mass = sum(c.linear_mass * c.length for c in self.components) + self.bit.mass
        return float(mass) * G0

    def elements(self, element_length: float | None = None) -> ElementTable:
        """Cut the string into elements: ``n_elements`` per component where given, else about
        ``element_length`` [m] each (at least one per component)."""
        if element_length is not None:
            _positive("element_length", element_length)
        rows = []
        for ci, c in enumerate(self.components):
            if c.n_elements is not None:
                n = int(c.n_elements)
            elif element_length is not None:
                n = max(1, int(round(c.length / element_length)))
            else:
                n = 1
            L = c.length / n
            for _ in range(n):
                rows.append((L, c.linear_mass * L, c.linear_inertia * L, c.material.E * c.area,
                             c.material.G * c.polar_moment, c.contact_diameter, c.od, c.id,
                             KINDS.index(c.kind), ci,
                             np.nan if c.mu_s is None else c.mu_s,
                             np.nan if c.mu_k is None else c.mu_k, c.material.E,
                             c.minimum_yield,
                             np.nan if c.tool_joint_od is None else c.tool_joint_od,
                             np.nan if c.makeup_torque is None else c.makeup_torque))
        a = np.array(rows, dtype=float)
        mass = a[:, 1].copy()
        inertia = a[:, 2].copy()
        # the bit's mass sits in the last element; its inertia as a solid disc of bit diameter / 2
        mass[-1] += self.bit.mass
        inertia[-1] += self.bit.mass * (self.bit.diameter / 2.0) ** 2 / 2.0
        return ElementTable(
            length=a[:, 0], mass=mass, inertia=inertia, EA=a[:, 3], GJ=a[:, 4],
            contact_diameter=a[:, 5], od=a[:, 6], id=a[:, 7], kind=a[:, 8].astype(int),
            component=a[:, 9].astype(int), mu_s_override=a[:, 10], mu_k_override=a[:, 11],
            E=a[:, 12], yield_strength=a[:, 13], tool_joint_od=a[:, 14], makeup_torque=a[:, 15],
        )
