"""Sanity of inputs, checked before anything is compiled: geometry, physical ranges, size, dt.

One home for the checks that a scenario or a model is physically possible and affordable. Each
check raises :class:`SanityError` (a ``ValueError``; ``field`` names the input, in the words of
the scenario file where there is one) or warns with :class:`SanityWarning`, and says what to
change. Called with one line each from :func:`jaxdrill.build_model` (:func:`check_build`),
:func:`jaxdrill.simulate` (:func:`check_model`, :func:`check_state`, :func:`check_run`),
:func:`jaxdrill.twodof.simulate_twodof` (:func:`check_twodof`) and the scenario layer
(:func:`check_build_hold`, :func:`check_phases`, :func:`check_scenario`).

Parameter *values* (positive masses and stiffnesses, finite numbers, μ_k <= μ_s) are checked
by ``Model.__check_init__`` (:mod:`jaxdrill.model`); :func:`check_model` calls it again on a
model that was changed with ``eqx.tree_at`` (which does not run it), so a NaN or a negative
mass is reported as such before the solve.

Limits (:data:`LIMITS`): the element count, rock-surface cells, string length, geometry-table
size and the memory of a run's outputs. A model above a limit is refused with an estimate of its
memory and run time; raise the limit with :func:`limits` (``with sanity.limits(max_elements=
20000): ...``), the environment (``JAXDRILL_MAX_ELEMENTS``, ``JAXDRILL_FORCE=1`` lifts all
limits) or the CLI (``--max-elements``, ``--force``).

Accuracy guard on dt (:func:`dt_guard`): the semi-implicit step is stable for any dt, so a large
step runs on and returns a smooth, wrong answer. Two time scales bound dt: the first axial and
torsional periods of the string (dt <= T_1 / ``DT_PER_PERIOD``) and, with velocity-weakening
friction, the time an element takes to cross the Stribeck velocity when it breaks loose (dt <=
that time / ``DT_PER_STRIBECK``); see :func:`dt_guard` for the measured basis.
"""

from __future__ import annotations

import contextlib
import math
import os
import warnings

import numpy as np

__all__ = ["SanityError", "SanityWarning", "LIMITS", "limits", "check_build", "check_model",
           "check_state", "check_run", "check_twodof", "check_build_hold", "check_phases",
           "check_scenario", "check_start", "estimate", "dt_guard", "modal_periods",
           "stribeck_time"]


class SanityError(ValueError):
    """An input that is physically impossible or above a limit; ``field`` names it."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


class SanityWarning(UserWarning):
    """An input that is possible but suspicious (a likely typo of scale, an inaccurate dt)."""


# the default limits; JAXDRILL_<NAME upper> overrides each, JAXDRILL_FORCE=1 lifts them all
LIMITS = {
    "max_elements": 5000,  # lumped elements of one model
    "max_surface_cells": 10_000,  # rock-surface transport cells of the bit
    "max_string_length": 20_000.0,  # [m]; the longest wells are about 15 km
    "max_geometry_points": 4_000_000,  # depth table of the geometry (3 floats each)
    "max_output_bytes": 8 * 1024**3,  # saved channels of one run
}
_override: list[dict] = []

# friction coefficients: above WARN a warning, above MAX an error (no drilling friction factor
# is near 1; steel on rock in air is about 0.6)
MU_WARN, MU_MAX = 1.0, 2.0
# block speed [m/s]: a rig hoists at up to about 1.5-2 m/s; drilling above ~300 m/h is rare
BLOCK_SPEED_WARN, BLOCK_SPEED_MAX = 2.0, 10.0
ROP_WARN = 300.0 / 3600.0  # [m/s]
RPM_WARN = 400.0 * 2 * math.pi / 60  # [rad/s] surface rotary speed
# run time per element and step [s] on one core of the 2-core development machine (measured:
# experiments/benchmarks/first_call.py, N = 63 at dt = 5 ms: 0.27 µs; doubled for a loaded
# machine), and a typical compile time [s]
SECONDS_PER_ELEMENT_STEP = 6e-7
COMPILE_S = 20.0
# dt guard factors (see dt_guard)
DT_PER_PERIOD = 50.0
DT_PER_STRIBECK = 2.0


def _limit(name):
    if os.environ.get("JAXDRILL_FORCE", "") not in ("", "0"):
        return math.inf
    for o in reversed(_override):
        if o.get("force"):
            return math.inf
        if name in o:
            return o[name]
    env = os.environ.get("JAXDRILL_" + name.upper())
    return float(env) if env else LIMITS[name]


@contextlib.contextmanager
def limits(force: bool = False, **values):
    """Raise (or with ``force=True`` lift) the limits of :data:`LIMITS` inside a ``with``."""
    unknown = set(values) - set(LIMITS)
    if unknown:
        raise ValueError(f"sanity.limits: unknown limit(s) {sorted(unknown)}; known: "
                         f"{', '.join(LIMITS)}")
    _override.append(dict(values, force=force))
    try:
        yield
    finally:
        _override.pop()


def _warn(field, message):
    warnings.warn(f"{field}: {message}", SanityWarning, stacklevel=3)


def _inch(x):
    return f"{x / 0.0254:.3f} in"


def _raise_limit(field, what, value, name, fix):
    raise SanityError(field, f"{field}: {what} ({value:g}) exceeds the limit of "
                      f"{_limit(name):g}; {fix}, or raise the limit (--{name.replace('_', '-')} "
                      f"on the command line, jaxdrill.sanity.limits({name}=...) in Python, "
                      "--force / JAXDRILL_FORCE=1 to lift all limits)")


# -- model construction ------------------------------------------------------------------------
def _element_count(string, element_length):
    n = 0
    for c in string.components:
        if c.n_elements is not None:
            n += int(c.n_elements)
        elif element_length is not None and element_length > 0:
            n += max(1, int(round(c.length / element_length)))
        else:
            n += 1
    return n


def _max_od(c):
    """Largest outer diameter of a component [m]: body, tool joints, blades."""
    return max(x for x in (c.od, c.tool_joint_od, c.contact_od) if x is not None)


def check_build(string, well, element_length=None, bit_depth=None, surface_cells=1,
                friction=None) -> None:
    """Checks of :func:`jaxdrill.build_model`'s inputs, before the string is discretised:
    size limits, string and bit against the survey, hole and casing against bit and BHA, the
    shoe against TD, friction coefficients (``friction``: name -> value) and surface cells."""
    length = string.length
    bit = bit_depth if bit_depth is not None else length
    if length > _limit("max_string_length"):
        _raise_limit("string", "string length [m]", length, "max_string_length",
                     "check the components' length unit suffixes (length_m vs length_ft)")
    n = _element_count(string, element_length)
    if n > _limit("max_elements"):
        est = estimate(n, 60.0, 5e-3, 601)
        _raise_limit("run.element_length", "element count", n, "max_elements",
                     f"(about {est['run_s_per_simulated_s']:.2g} s of run time per simulated "
                     "second at dt = 5 ms) use a longer element_length or fewer n_elements")
    td = float(well.survey.md[-1])
    if bit > td * (1 + 1e-9) + 1e-6:
        raise SanityError("well.survey", f"well.survey: the bit at {bit:.2f} m MD (string "
                          f"length {length:.2f} m) is below the survey's last station at "
                          f"{td:.2f} m; extend the survey to the bit depth or beyond (add a "
                          "station), or check the string's lengths and unit suffixes")
    min_len = min(c.length / (c.n_elements or max(1, round(c.length / element_length))
                              if element_length else (c.n_elements or 1))
                  for c in string.components)
    step = max(0.5, min(5.0, min_len / 4.0))
    points = (max(td, bit) + 2000.0) / step
    if points > _limit("max_geometry_points"):
        _raise_limit("well.survey", "geometry table points", points, "max_geometry_points",
                     f"the well is {max(td, bit):.4g} m deep; check the survey's and the "
                     "string's unit suffixes")
    hole, d_bit = well.hole_diameter, string.bit.diameter
    if d_bit > hole * (1 + 1e-9):
        raise SanityError("well.hole_diameter", f"well.hole_diameter: the hole ({_inch(hole)}) "
                          f"is smaller than the bit ({_inch(d_bit)}); the bit drills the hole: "
                          "give hole_diameter >= bit diameter (or leave it out)")
    for i, c in enumerate(string.components):
        od = _max_od(c)
        if od > hole * (1 + 1e-9):
            raise SanityError(f"string.component[{i}]",
                              f"string.component[{i}] ({c.name or c.kind}): its largest OD "
                              f"({_inch(od)}) does not fit in the {_inch(hole)} hole; check "
                              "od, tool_joint_od, blade_od and hole_diameter (and their units)")
    shoe, cid = well.casing_shoe_md, well.casing_id
    if shoe > 0 and cid is not None:
        if d_bit > cid * (1 + 1e-9):
            raise SanityError("well.casing_id", f"well.casing_id: the bit ({_inch(d_bit)}) "
                              f"does not pass the casing (ID {_inch(cid)}); check casing_id "
                              "and the bit diameter (and their units)")
        for i, c in enumerate(string.components):
            od = _max_od(c)
            if od > cid * (1 + 1e-9):
                raise SanityError(f"string.component[{i}]",
                                  f"string.component[{i}] ({c.name or c.kind}): its largest "
                                  f"OD ({_inch(od)}, tool joints or blades included) does not "
                                  f"pass the casing (ID {_inch(cid)}); check tool_joint_od, "
                                  "blade_od and well.casing_id")
    if shoe > td * (1 + 1e-9) + 1e-6:
        raise SanityError("well.casing_shoe_md", f"well.casing_shoe_md: the shoe ({shoe:.2f} m)"
                          f" is below TD (the survey's last station, {td:.2f} m); a casing "
                          "shoe lies above the open hole: check the depth and its unit")
    for name, mu in (friction or {}).items():
        _check_mu(f"friction.{name}", mu)
    if surface_cells is not None and surface_cells > _limit("max_surface_cells"):
        _raise_limit("bit.surface_cells", "surface cells", surface_cells,
                     "max_surface_cells", "4-64 cells per blade resolve the blade-to-blade "
                     "delay (experiments/motor); use fewer")


def _check_mu(field, mu):
    if mu is None:
        return
    mu = float(mu)
    if not math.isfinite(mu):
        raise SanityError(field, f"{field}: must be finite (got {mu!r})")
    if mu > MU_MAX:
        raise SanityError(field, f"{field}: friction coefficient {mu:g} is far above any "
                          f"drill-string value (0.1-0.5 typical, {MU_MAX:g} the most accepted); "
                          "check the value")
    if mu > MU_WARN:
        _warn(field, f"friction coefficient {mu:g} is above {MU_WARN:g} (0.1-0.5 typical)")


def check_build_hold(kop, td) -> None:
    """A build-and-hold survey needs its kick-off above TD."""
    if kop >= td:
        raise SanityError("well.survey.build_hold.kop", f"well.survey.build_hold.kop: the "
                          f"kick-off point ({kop:.2f} m) is not above TD ({td:.2f} m); give "
                          "kop < td (a vertical well: kop = td - 1 or a station list)")


def check_phases(phases, path="phase") -> None:
    """Block speed, ROP and rotary speed of drive phases (errors far out of range, warnings
    for unusual values)."""
    drilling = ("drill", "slide")
    for i, p in enumerate(phases):
        where = f"{path}[{i}]"
        v = abs(float(p.block_velocity))
        if v > BLOCK_SPEED_MAX:
            raise SanityError(f"{where}.block_velocity",
                              f"{where}.block_velocity: {v:g} m/s ({v * 3600:.4g} m/h) is beyond "
                              f"any rig (blocks move at up to ~{BLOCK_SPEED_WARN:g} m/s, drilling "
                              "at 1-100 m/h); check the value and its unit suffix (rop_m_per_h)")
        if v > BLOCK_SPEED_WARN:
            _warn(f"{where}.block_velocity", f"{v:g} m/s is faster than rigs hoist "
                  f"(~{BLOCK_SPEED_WARN:g} m/s)")
        elif p.operation in drilling and v > ROP_WARN:
            _warn(f"{where}.rop", f"ROP {v * 3600:.4g} m/h is unusually high for drilling "
                  f"(> {ROP_WARN * 3600:.0f} m/h); check the unit suffix")
        w = abs(float(p.rotary_speed))
        if w > RPM_WARN:
            _warn(f"{where}.rotary_speed", f"{w * 60 / (2 * math.pi):.4g} rpm is above what "
                  f"top drives turn (~{RPM_WARN * 60 / (2 * math.pi):.0f} rpm)")


def check_scenario(model, run, well) -> None:
    """Scenario-level checks: the shoe above the given hole depth, wob0 within the string's
    weight (``run``: :class:`jaxdrill.scenario.RunOptions`)."""
    if run.hole_depth is not None and well.casing_shoe_md > run.hole_depth + 1e-6:
        raise SanityError("well.casing_shoe_md", f"well.casing_shoe_md: the shoe "
                          f"({well.casing_shoe_md:.2f} m) is below the hole depth "
                          f"({run.hole_depth:.2f} m, run.hole_depth); casing is set in "
                          "drilled hole: check both depths")
    check_start(model, run.hole_depth, run.wob0, "run.wob0")


def check_start(model, hole_depth=None, wob0=0.0, field="wob0", only_placement=False) -> None:
    """The static start of :func:`jaxdrill.place`: an initial WOB within the string's buoyed
    weight (more would need the block to push down), and a hole bottom not above an unloaded
    bit. ``only_placement``: the second check alone (what ``place`` itself requires)."""
    if _traced((model.weight, model.md_top0, hole_depth, wob0)):
        return
    wob = 0.0 if wob0 is None else float(wob0)
    if not only_placement:
        w = float(np.sum(np.asarray(model.weight)))
        if not math.isfinite(wob) or wob < 0:
            raise SanityError(field, f"{field}: the initial WOB must be finite and >= 0 (got "
                              f"{wob!r})")
        if wob > w:
            raise SanityError(field, f"{field}: {wob:.4g} N is more than the string's buoyed "
                              f"weight ({w:.4g} N): the hookload would be negative; give a "
                              "smaller initial WOB")
    if hole_depth is not None:
        bit0 = float(model.nominal_bit_depth)
        h = float(hole_depth)
        if not math.isfinite(h):
            raise SanityError("hole_depth", f"hole_depth: must be finite (got {h!r})")
        if wob <= 0 and h < bit0 - 1e-9:
            raise SanityError("hole_depth", f"hole_depth: {h:.2f} m is above the bit "
                              f"({bit0:.2f} m); give hole_depth >= bit depth, or a wob0 > 0 "
                              "for a bit on bottom")


# -- before a solve ----------------------------------------------------------------------------
def _traced(x) -> bool:
    import jax

    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(x))


def check_model(model) -> None:
    """Re-run ``Model.__check_init__`` on a concrete model (``eqx.tree_at`` skips it), so a NaN
    or a negative mass or inertia is reported as such before the solve."""
    if _traced(model):
        return
    model.__check_init__()


def check_state(y0, name="y0") -> None:
    """A concrete initial state must be finite."""
    import jax

    if y0 is None or _traced(y0):
        return
    for path, leaf in jax.tree_util.tree_leaves_with_path(y0):
        a = np.asarray(leaf)
        if not np.all(np.isfinite(a)):
            where = jax.tree_util.keystr(path)
            raise SanityError(name, f"{name}{where}: the initial state is not finite (NaN/inf): "
                              "check the state passed as y0 (or the inputs of place/steady_state)")


def estimate(n_elements: int, t1: float, dt: float, n_out: int, n_surface: int = 18,
             n_per_element: int = 5, saved_elements: bool = True) -> dict:
    """Rough cost of one run: memory of the saved outputs [bytes], run time after compilation
    [s] (:data:`SECONDS_PER_ELEMENT_STEP`), and a typical compile time [s]."""
    steps = max(1, math.ceil(t1 / dt))
    per_sample = n_surface + (n_per_element * n_elements if saved_elements else 0)
    out_bytes = 8.0 * n_out * per_sample
    run_s = SECONDS_PER_ELEMENT_STEP * steps * max(n_elements, 5)
    return {"n_elements": n_elements, "steps": steps, "output_bytes": out_bytes,
            "run_s": run_s, "run_s_per_simulated_s": run_s / t1, "compile_s": COMPILE_S}


def check_run(model, t1, dt, n_out, n_surface=18, n_per_element=5) -> dict:
    """Size and accuracy of a run before it starts: refuses outputs above
    ``max_output_bytes``, warns when dt fails :func:`dt_guard`; returns :func:`estimate`."""
    if _traced((model, t1, dt)):
        return {}
    est = estimate(model.n, float(t1), float(dt), int(n_out), n_surface, n_per_element,
                   n_per_element > 0)
    if est["output_bytes"] > _limit("max_output_bytes"):
        _raise_limit("run.save_every", "output size [bytes]", est["output_bytes"],
                     "max_output_bytes", f"{n_out} samples of {model.n} elements: save less "
                     "often (save_every), a shorter run, or only some channels (channels=...)")
    msg = dt_guard(model, float(dt))
    if msg:
        _warn("run.dt", msg)
    return est


def modal_periods(model) -> dict:
    """Periods [s] of the first and the highest axial and torsional modes of the lumped chains
    (top clamped, bit free): the longest physical period and the shortest one the element
    discretisation resolves."""
    from scipy.linalg import eigvalsh_tridiagonal

    out = {}
    for name, k, m in (("axial", model.k_axial, model.mass),
                       ("torsional", model.k_torsion, model.inertia)):
        k, m = np.asarray(k, float), np.asarray(m, float)
        k_next = np.append(k[1:], 0.0)
        d = (k + k_next) / m  # M^-1/2 K M^-1/2, symmetric tridiagonal
        e = -k[1:] / np.sqrt(m[:-1] * m[1:])
        lam = eigvalsh_tridiagonal(d, e) if k.size > 1 else d
        lam = lam[lam > 0]
        out[f"{name}_first"] = float(2 * np.pi / np.sqrt(lam.min()))
        out[f"{name}_shortest"] = float(2 * np.pi / np.sqrt(lam.max()))
    return out


def stribeck_time(model) -> float:
    """The shortest time [s] an element takes to cross the Stribeck velocity when it breaks
    loose: v_s / (Δμ g_b sin I), with Δμ = μ_s − μ_k (the force freed per unit of normal
    force), g_b the buoyed weight per mass and I the element's inclination (the normal force
    of a straight hole, W sin I). inf without velocity weakening or in a vertical hole."""
    d_mu = max(float(model.mu_s_open) - float(model.mu_k_open),
               float(model.mu_s_cased) - float(model.mu_k_cased))
    if d_mu <= 0:
        return math.inf
    md = float(np.asarray(model.md_top0)) + np.asarray(model.s_centre, float)
    tab = np.asarray(model.geo_tangent, float)
    x = (md - float(model.geo_md0)) / float(model.geo_step)
    tz = np.interp(x, np.arange(tab.shape[0]), tab[:, 2])
    sin_i = np.sqrt(np.clip(1.0 - tz * tz, 0.0, 1.0))
    g_b = np.asarray(model.weight, float) / np.asarray(model.mass, float)
    rate = d_mu * g_b * sin_i  # [m/s²]
    top = float(np.max(rate))
    return float(model.v_stribeck) / top if top > 0 else math.inf


def dt_guard(model, dt: float) -> str:
    """A message when ``dt`` [s] is too coarse for the model, with the step that satisfies
    the guard; "" when it is fine.

    - dt <= T_1 / ``DT_PER_PERIOD`` (50), T_1 the shorter of the first axial and torsional
      periods (:func:`modal_periods`): the solver is first order, and on the bundled Hebron-like
      case (T_1 = 2.53 s axial) the largest bit-speed error against dt = 1 ms over its 240 s
      was 0.5 % at dt = 5 ms, 2.1 % at 20 ms, 5.3 % at 50 ms (= T_1/50) and 14 % at 0.1-0.2 s
      (``python experiments/benchmarks/dt_guard.py``). The highest lumped modes are not used:
      they are local to short elements (a motor's rotor, a stabiliser) and the A-stable scheme
      integrates them stably without changing the surface and bit channels (the core
      benchmark's N = 498 at 5 ms agrees with its reference as well as N = 63 does);
    - dt <= :func:`stribeck_time` / ``DT_PER_STRIBECK`` (2): the velocity-weakening drop from
      static to kinetic friction happens within that time when an element breaks loose, and a
      step must not jump over it (the smooth regularisation ``v_reg`` below it is handled
      implicitly, at any step)."""
    if _traced(model):
        return ""
    p = modal_periods(model)
    t1 = min(p["axial_first"], p["torsional_first"])
    which = "axial" if p["axial_first"] <= p["torsional_first"] else "torsional"
    lim_modal = t1 / DT_PER_PERIOD
    tau = stribeck_time(model)
    lim_fric = tau / DT_PER_STRIBECK
    limit = min(lim_modal, lim_fric)
    if dt <= limit * (1 + 1e-9):
        return ""
    if lim_modal <= lim_fric:
        why = (f"the first {which} period ({t1:.3g} s) needs dt <= T/{DT_PER_PERIOD:g} = "
               f"{lim_modal:.3g} s")
    else:
        why = (f"the friction law's velocity weakening (elements cross the Stribeck velocity "
               f"in {tau:.3g} s when they break loose) needs dt <= {lim_fric:.3g} s")
    return (f"dt = {dt:g} s is coarse for this model: {why}; the solver stays stable but the "
            f"answer is not converged (first order in dt): use dt <= {_round_down(limit):g} s")


def _round_down(x):
    """A round number <= x (1, 2 or 5 times a power of ten)."""
    e = math.floor(math.log10(x))
    for m in (5, 2, 1):
        if m * 10**e <= x:
            return m * 10**e
    return 10**e


# -- the 2-DOF model -------------------------------------------------------------------------
_TWODOF_POSITIVE = ("J_t", "J_b", "k", "R_b")
_TWODOF_NONNEG = ("c", "c_t", "c_b", "wob", "mu_s", "mu_c", "gamma_b", "v_f", "T_cut", "k_m",
                  "c_m")


def check_twodof(params, dt=None) -> None:
    """Finite values, positive inertias and stiffness, non-negative damping and friction of a
    :class:`jaxdrill.twodof.TwoDOF` (concrete values only)."""
    if _traced(params):
        return
    for name in _TWODOF_POSITIVE + _TWODOF_NONNEG + ("width", "arm", "R_a", "L_a", "nK"):
        x = np.asarray(getattr(params, name), float)
        if not np.all(np.isfinite(x)):
            raise SanityError(f"params.{name}", f"params.{name}: must be finite (got {x!r})")
    for name in _TWODOF_POSITIVE + ("width",):
        x = np.asarray(getattr(params, name), float)
        if np.any(x <= 0):
            what = {"J_t": "inertia", "J_b": "inertia", "k": "stiffness", "R_b": "bit radius",
                    "width": "regularisation width"}[name]
            raise SanityError(f"params.{name}", f"params.{name}: the {what} must be > 0 (got "
                              f"{float(np.min(x)):g}); check the sign and unit")
    for name in _TWODOF_NONNEG:
        x = np.asarray(getattr(params, name), float)
        if np.any(x < 0):
            raise SanityError(f"params.{name}", f"params.{name}: must be >= 0 (got "
                              f"{float(np.min(x)):g})")
    if np.any(np.asarray(params.mu_c) > np.asarray(params.mu_s)):
        raise SanityError("params.mu_c", "params.mu_c: the Coulomb (dynamic) coefficient must "
                          "not exceed the static one mu_s")
    if dt is not None and not _traced(dt):
        # the torsional mode of the two inertias on the string spring (shorter than the bit
        # on a clamped top, so it bounds both the speed-driven and the free-top cases)
        k, jb, jt = (float(np.max(params.k)), float(np.min(params.J_b)),
                     float(np.min(params.J_t)))
        period = 2 * math.pi / math.sqrt(k * (1.0 / jb + 1.0 / jt))
        if dt > period / 20:
            _warn("simulation.dt", f"dt = {dt:g} s is coarse for the 2-DOF model: its "
                  f"torsional period is {period:.3g} s; use dt <= {_round_down(period / 20):g} s "
                  "(T/20)")
