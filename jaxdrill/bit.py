"""Bit-rock interaction: depth-of-cut law and the seed 000 coefficient correlations.

Cutting law (Detournay & Defourny 1992; seed 000): WOB = k_WOB d + c_bit ż_bit (while in contact),
TOB = k_TQ d, signed by the bit's rotation, where d is the depth of cut per revolution. No
reaction off bottom or when the bit is pulled up (d -> 0).

Depth of cut as ODE state. The rock surface under the blade, s [m MD], is carried as state and
relaxes towards the bit in the angle domain, ds/dθ = n_b d / (2π) with d = z_bit − s (for a
single blade, the surface left one revolution earlier, approximated by its first-order
transport model; cf. Aarsnes & Detournay 2019 who carry the surface as a transport state). In
steady drilling at ROP and rotary speed Ω this gives d = 2π ROP / (n_b Ω) = ROP / RPS per blade
pass, i.e. the seed's DOC = ROP / RPM, exactly. Tagging bottom, drilling ahead and picking up off
bottom all follow from the state: hole depth is max(s, z_bit).

Coefficients from confined compressive strength (seed 000, "Bit-rock interaction"):
- μ_rock = −0.0201 CCS[ksi] + 1.5333 (linear lab correlation, 0..60 ksi).
- log-linear alternative for hard rock (our construction, positive for all CCS): the exponential
  through the seed table's 2 ksi and 60 ksi points, μ_rock = 1.5730 exp(−0.026171 CCS[ksi]).
- the seed simulator's code (Open-Source-Drilling-Community/Dixit-Drillstring-Model-2023,
  ``initialize.py``) uses a logarithmic fit instead, μ_rock = −0.349 ln(CCS[ksi]) + 2.0436
  (1.80 at 2 ksi where the linear law gives 1.49; ``mu_rock="seed_log"``, for parity with seed
  runs; negative above 349 ksi).
- k_WOB = f_c · (0.5 CCS[ksi]) · WOB_ss / DOC_ss · (D_bit / 12.25 in), f_c = 0.8 the cutting
  fraction, with the steady-state reference WOB_ss = 1500 lbf and DOC_ss = ROP_ss / RPM_ss =
  27 m/h / 120 rpm = 0.147 in/rev (seed 000's values; the seed code reads them from its
  workbook's steady_state_inputs, so they are arguments here).
- k_TQ = (k_WOB / f_c) · D_bit · μ_rock / 3 (seed 000 writes the division by the cutting fraction;
  ../shared/EQUATIONS.md omits it; we follow the seed document).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .friction import smooth_relu, smooth_sign, smooth_step
from .units import to_si

__all__ = ["mu_rock_linear", "mu_rock_loglinear", "mu_rock_seed_log", "MU_ROCK_LAWS",
           "k_wob_from_ccs", "k_tq_from_ccs",
           "bit_reaction", "Formation", "DOC_SS", "CUTTING_FRACTION", "interp_profile",
           "bit_forces", "surface_ahead", "blade_cuts", "cut_rate", "surface_rate",
           "surface_step", "surface_at_stage"]

CUTTING_FRACTION = 0.8
WOB_SS = to_si(1500.0, "lbf")  # [N]
ROP_SS = to_si(27.0, "m_per_h")  # [m/s]
RPM_SS = 120.0  # [rev/min]
DOC_SS = ROP_SS / (RPM_SS / 60.0)  # [m/rev] = 0.147 in/rev
_LOGLIN_B = math.log(0.3273 / 1.4931) / (60.0 - 2.0)  # [1/ksi]
_LOGLIN_A = 1.4931 / math.exp(_LOGLIN_B * 2.0)


def _ksi(ccs_pa):
    return ccs_pa / to_si(1.0, "ksi")


def mu_rock_linear(ccs):
    """Seed 000 linear correlation; ``ccs`` [Pa]. Valid 0..60 ksi (negative beyond 76 ksi)."""
    k = _ksi(ccs)
    if np.any(np.asarray(k) > 76.0):
        raise ValueError("mu_rock_linear: CCS above 76 ksi gives a negative rock friction; use "
                         "mu_rock='loglinear'")
    return -0.0201 * k + 1.5333


def mu_rock_loglinear(ccs):
    """Exponential through the seed table's 2 and 60 ksi points; ``ccs`` [Pa]; positive for all."""
    return _LOGLIN_A * np.exp(_LOGLIN_B * _ksi(ccs))


def mu_rock_seed_log(ccs):
    """The seed code's logarithmic correlation −0.349 ln(CCS[ksi]) + 2.0436; ``ccs`` [Pa]
    (> 0; positive below 349 ksi)."""
    k = np.asarray(_ksi(ccs), float)
    if np.any(k <= 0) or np.any(k >= math.exp(2.0436 / 0.349)):
        raise ValueError("mu_rock_seed_log: CCS must be within 0..349 ksi (the log law is "
                         "negative above); use mu_rock='loglinear' for harder rock")
    return -0.349 * np.log(k) + 2.0436


MU_ROCK_LAWS = {"linear": mu_rock_linear, "loglinear": mu_rock_loglinear,
                "seed_log": mu_rock_seed_log}


def k_wob_from_ccs(ccs, bit_diameter, wob_ss=WOB_SS, rop_ss=ROP_SS, rpm_ss=RPM_SS):
    """Cutting stiffness k_WOB [N/m] from CCS [Pa] and bit diameter [m] (seed 000), with the
    steady-state reference WOB_ss [N], ROP_ss [m/s] and RPM_ss [rev/min]."""
    if not (wob_ss > 0 and rop_ss > 0 and rpm_ss > 0):
        raise ValueError("the steady-state reference wob_ss, rop_ss and rpm_ss must be > 0")
    doc_ss = rop_ss / (rpm_ss / 60.0)  # [m/rev]
    return (CUTTING_FRACTION * 0.5 * _ksi(ccs) * wob_ss / doc_ss
            * (bit_diameter / to_si(12.25, "in")))


def k_tq_from_ccs(ccs, bit_diameter, mu_rock="linear", wob_ss=WOB_SS, rop_ss=ROP_SS,
                  rpm_ss=RPM_SS):
    """Torque coefficient k_TQ [N m / m] from CCS [Pa] and bit diameter [m] (seed 000);
    ``mu_rock`` names the rock-friction law (:data:`MU_ROCK_LAWS`)."""
    if mu_rock not in MU_ROCK_LAWS:
        raise ValueError(f"mu_rock must be one of {', '.join(map(repr, MU_ROCK_LAWS))} "
                         f"(got {mu_rock!r})")
    return (k_wob_from_ccs(ccs, bit_diameter, wob_ss, rop_ss, rpm_ss) / CUTTING_FRACTION
            * bit_diameter * MU_ROCK_LAWS[mu_rock](ccs) / 3.0)


def bit_reaction(penetration, v_bit, w_bit, k_wob, k_tq, c_bit, doc_width, omega_width,
                 force_width=1.0):
    """Bit reaction at penetration z_bit − s [m], axial velocity [m/s], rotary speed [rad/s].

    Returns (WOB [N], TOB [N m], d [m]). ``doc_width`` [m], ``omega_width`` [rad/s] and
    ``force_width`` [N] are the regularisation widths of the contact, the sign of rotation and
    the no-tension condition.
    """
    d = smooth_relu(penetration, doc_width)
    contact = smooth_step(penetration, doc_width)
    wob = smooth_relu(k_wob * d + c_bit * v_bit, force_width) * contact
    tob = k_tq * d * smooth_sign(w_bit, omega_width)
    return wob, tob, d


class Formation:
    """Rock strength along measured depth: formation tops and their CCS, optional noise.

    ``tops`` [m MD] are the tops of the layers (first usually 0), ``ccs`` [Pa] their strengths.
    ``transition`` [m] rounds each boundary (0: sharp, as 1 mm ramps). ``noise`` is a relative
    standard deviation applied on a ``noise_step`` [m] depth grid, drawn from ``seed``
    (reproducible). ``profile`` returns knots (md, ccs) for piecewise-linear interpolation.
    """

    def __init__(self, tops, ccs, transition=0.0, noise=0.0, noise_step=0.05, seed=0):
        tops = np.atleast_1d(np.asarray(tops, float))
        ccs = np.atleast_1d(np.asarray(ccs, float))
        if tops.shape != ccs.shape:
            raise ValueError("formation: tops and ccs must have the same length")
        if np.any(np.diff(tops) <= 0):
            raise ValueError("formation: tops must be strictly increasing in MD")
        if np.any(ccs <= 0):
            raise ValueError("formation: ccs must be > 0 [Pa]")
        if transition < 0 or noise < 0:
            raise ValueError("formation: transition and noise must be >= 0")
        self.tops, self.ccs = tops, ccs
        self.transition, self.noise = transition, noise
        self.noise_step, self.seed = noise_step, seed

    def profile(self, md_min, md_max):
        """Knots (md [m], ccs [Pa]) covering [md_min, md_max]."""
        w = max(self.transition, 1e-3)
        md = [min(md_min, self.tops[0]) - 1.0]
        val = [self.ccs[0]]
        for k in range(1, len(self.tops)):
            md += [self.tops[k] - w / 2, self.tops[k] + w / 2]
            val += [self.ccs[k - 1], self.ccs[k]]
        md.append(max(md_max, self.tops[-1]) + 1.0)
        val.append(self.ccs[-1])
        md, val = np.asarray(md), np.asarray(val)
        if self.noise > 0:
            grid = np.arange(md_min, md_max + self.noise_step, self.noise_step)
            base = np.interp(grid, md, val)
            rng = np.random.default_rng(self.seed)
            noisy = base * np.clip(1.0 + self.noise * rng.standard_normal(grid.size), 0.05, None)
            return grid, noisy
        return md, val


def interp_profile(md, knots_md, knots_val):
    """Piecewise-linear profile lookup, held constant beyond the ends: ``jnp.interp`` up to
    rounding (at a repeated last knot, x equal to it gives the value before the step).

    The segment index does not depend on the inputs' tangents, so a derivative is a weighted
    pair of knot values: with many tangents (``jax.jacfwd`` of a fit to k_WOB) this measured
    about 3 µs per implicit step cheaper than ``jnp.interp``'s derivative (20 tangents, 20
    elements; experiments/calibration/RESULTS.md). (Two calls for two profiles on the same
    knots measured faster than one call sharing the index.)"""
    n = knots_md.shape[0]
    sg = jax.lax.stop_gradient
    i = jnp.clip(jnp.searchsorted(sg(knots_md), sg(md), side="right"), 1, n - 1)
    x0, x1 = knots_md[i - 1], knots_md[i]
    lam = jnp.clip((md - x0) / jnp.maximum(x1 - x0, 1e-300), 0.0, 1.0)
    return knots_val[i - 1] + lam * (knots_val[i] - knots_val[i - 1])


# -- the bit in the string model (duck-typed on jaxdrill.model.Model) -----------------------
def surface_ahead(model, s):
    """The rock surface the next blade meets [m MD] (the last transport cell)."""
    return s if model.surface_cells == 1 else s[-1]


def bit_forces(model, s, bit_depth, v_bit, w_bit):
    """(WOB [N], TOB [N m], cut per blade d [m], elastic WOB per metre of d [N/m]) at the bit.

    With n_b blades the depth of cut per revolution is n_b d (the seed's DOC), so the cutting
    forces are k_WOB n_b d and k_TQ n_b d."""
    nb = model.n_blades
    if model.blade_cells is not None:
        return _bit_forces_asymmetric(model, s, bit_depth, v_bit, w_bit)
    s = surface_ahead(model, s)
    k_wob, k_tq = model.rock(jnp.maximum(s, bit_depth))
    wob, tob, d = bit_reaction(bit_depth - s, v_bit, w_bit, nb * k_wob, nb * k_tq,
                                      model.c_bit, model.doc_width, model.omega_width)
    return wob, tob, d, nb * k_wob


def blade_cuts(model, s, bit_depth):
    """Asymmetric blades: (penetration of each blade into the surface arriving at it [m],
    the arriving surfaces). The surface arriving at the blade in cell c is cell c − 1
    (cyclic)."""
    idx = jnp.asarray(model.blade_cells)
    arriving = s[(idx - 1) % model.surface_cells]
    return bit_depth - arriving, arriving


def _bit_forces_asymmetric(model, s, bit_depth, v_bit, w_bit):
    """Sum of the blades' cutting forces, each blade at its own depth of cut (Richard, Germay &
    Detournay 2007, unequal blade spacing). Returns the mean cut per blade like the symmetric
    law, so DOC per revolution = n_b × mean."""
    nb = model.n_blades
    k_wob, k_tq = model.rock(jnp.maximum(jnp.max(s), bit_depth))
    pen, _ = blade_cuts(model, s, bit_depth)
    wob, tob, d = bit_reaction(pen, v_bit, w_bit, k_wob, k_tq, model.c_bit / nb,
                                      model.doc_width, model.omega_width)
    return jnp.sum(wob), jnp.sum(tob), jnp.mean(d), nb * k_wob


def cut_rate(model, d, w_bit):
    """Rate of penetration [m/s]: n_b d per revolution forwards."""
    return model.n_blades * smooth_relu(w_bit, model.omega_width) / (2 * jnp.pi) * d


def surface_rate(model, s, d, w_bit, bit_depth=None):
    """ds/dt of the rock-surface state.

    One cell: ds/dt = n_b ω⁺ d / 2π. With M cells the surface between two blades is carried
    by upwind transport in the bit's frame, ∂s/∂t + ω ∂s/∂ψ = 0 over the gap ψ ∈ [0, 2π/n_b)
    (Aarsnes & Detournay 2019 carry the surface as such a transport state), each cell relaxing
    to its upstream neighbour at a = M n_b ω⁺ / 2π; the blade writes the cut surface
    s_ahead + d into the first cell. M = 1 is the first-order model above; as M grows the
    chain tends to the pure delay of Richard, Germay & Detournay (2007), d(t) = z(t) − z(t − t_N),
    t_N the time to turn 2π / n_b. Steady DOC = ROP / RPS holds for any M. With unequal blade
    angles (``blade_cells``) the chain covers the whole revolution and each blade writes its
    cut at its own cell (``bit_depth`` [m] is then needed)."""
    if model.surface_cells == 1:
        return cut_rate(model, d, w_bit)
    omega = smooth_relu(w_bit, model.omega_width) / (2 * jnp.pi)
    if model.blade_cells is not None:  # full revolution, blades write at their cells
        upstream = jnp.roll(s, 1)
        pen, arriving = blade_cuts(model, s, bit_depth)
        cut = arriving + smooth_relu(pen, model.doc_width)
        upstream = upstream.at[jnp.asarray(model.blade_cells)].set(cut)
        return model.surface_cells * omega * (upstream - s)
    a = model.surface_cells * model.n_blades * omega
    upstream = jnp.concatenate([jnp.reshape(s[-1] + d, (1,)), s[:-1]])
    return a * (upstream - s)

def surface_step(model, s0, xb0, xb1, w_bit, h):
    """The rock surface after a step of size ``h`` [s]: the exact counterpart of
    :func:`surface_rate` for the implicit solver, with the bit depth linear from ``xb0`` to
    ``xb1`` [m] over the step and the bit speed ``w_bit`` [rad/s] held (its end-of-step value).

    One cell: the exact solution of ds/dt = a (z_bit − s), a = n_b ω⁺ / 2π (stable for any h,
    and exact in steady drilling: DOC = ROP / RPS at any step size); the surface only advances
    (no cutting off bottom). Transport cells: backward Euler along the chain (a linear
    recurrence), the blade writing the cut surface into the first cell; unequal blades: the
    chain covers a revolution and each blade writes its cut at its own cell (the wrap-around
    cell taken from the old state)."""
    rate = model.n_blades * smooth_relu(w_bit, model.omega_width) / (2 * jnp.pi)
    if model.surface_cells == 1:
        decay = -jnp.expm1(-rate * h)  # 1 − exp(−a h)
        vel = (xb1 - xb0) / h
        ds = (xb0 - s0) * decay + vel * (h - decay / rate)
        return s0 + smooth_relu(ds, model.doc_width * decay)
    return _surface_chain(model, s0, rate, h, xb1, s0[-1])


def surface_at_stage(model, s0, xb0, w0, xb, w_bit, tau, s_hat, alpha, ahead):
    """The rock surface at the end of an implicit stage of the second-order step
    (:mod:`jaxdrill.solver`), t₀ + ``tau`` [s], with the bit at ``xb`` [m] and turning at
    ``w_bit`` [rad/s] there (``xb0``, ``w0`` at t₀).

    One cell: the exact step of :func:`surface_step` from ``s0`` over ``tau`` with the rate
    held at the mean bit speed (w₀ + w)/2 (a time-varying rate frozen at its mean: second
    order; exact in steady drilling). Transport cells: the stage equation
    s = ŝ + alpha ṡ(s) of the chain (``s_hat`` = ŝ, :class:`jaxdrill.coupling.Stage`), a linear
    recurrence like :func:`surface_step`'s, with the wrap-around surface ``ahead`` (the cell the
    first blade meets) given by the caller, predicted to second order."""
    if model.surface_cells == 1:
        return surface_step(model, s0, xb0, xb, 0.5 * (w0 + w_bit), tau)
    rate = model.n_blades * smooth_relu(w_bit, model.omega_width) / (2 * jnp.pi)
    return _surface_chain(model, s_hat, rate, alpha, xb, ahead)


def _surface_chain(model, s_old, rate, h, xb1, ahead):
    """Backward Euler of the transport cells over ``h`` from ``s_old`` (module docstring of
    :func:`surface_step`), the cut written into the first cell from the surface ``ahead``."""
    if model.blade_cells is None:
        ah = model.surface_cells * rate * h
        inflow = ahead + smooth_relu(xb1 - ahead, model.doc_width)

        def cell(up, s_o):
            s_new = (s_o + ah * up) / (1.0 + ah)
            return s_new, s_new

        _, s1 = jax.lax.scan(cell, inflow, s_old)
        return s1
    ah = model.surface_cells * rate / model.n_blades * h
    is_blade = jnp.zeros(model.surface_cells, bool).at[jnp.asarray(model.blade_cells)].set(True)

    def cell(prev, c):
        s_o, blade = c
        up = jnp.where(blade, prev + smooth_relu(xb1 - prev, model.doc_width), prev)
        s_new = (s_o + ah * up) / (1.0 + ah)
        return s_new, s_new

    _, s1 = jax.lax.scan(cell, ahead, (s_old, is_blade))
    return s1
