"""Linear stability of steady drilling, and the simulated stick-slip map it is compared with.

Steady sliding state. With the block lowered at a constant ROP and the top drive turning at a
constant Ω, the model has a steady state in the frame of the drive: every element moves at
v = ROP and turns at ω = Ω, with constant displacement u and twist φ relative to the top drive,
and the bit cuts d = 2π ROP / (n_b Ω) per blade (the rock surface keeps pace with the bit). It
is found by Newton's method on the model's own right-hand side
(:func:`jaxdrill.forces.vector_field`): v̇ = 0, ω̇ = 0, ṡ = ROP for (u, φ, s). In WOB terms the
law WOB = n_b k_WOB d + c_bit ROP gives ROP = WOB / (2π n_b k_WOB / Ω + c_bit)
(:func:`rop_for_wob`).

Linearisation. A = ∂f/∂y at that state (``jax.jacfwd`` of the vector field, all of it: the
Stribeck slope of the wall friction, the viscous and structural damping, the soft-string normal
force's dependence on tension and position, and the bit's regenerative depth of cut: a faster
bit cuts less per turn, so the torque on bit falls with speed, a negative damping TOB / Ω
behind the lag 2π / (n_b Ω) of the surface relaxation). The sliding state is linearly unstable
when an eigenvalue has Re λ > 0; the growth rate σ = max Re λ and the frequency of that mode
are returned (:func:`linear_stability`). With the top-drive speed prescribed the top is clamped
(a stiff speed controller).

Simulated map. The same grid simulated with :func:`jaxdrill.sweep.sweep` (:func:`simulated_map`),
either from the sliding state with a small perturbation (the linear question: does it grow?) or
from rest on bottom with the speed and ROP ramped up (the driller's start-up). Where the sliding
state is linearly stable but the start-up reaches stick-slip, a stable limit cycle coexists with
the stable sliding state (bistability, found this way in experiments/modes/RESULTS.md): the
linear map cannot see it.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from . import metrics
from .channels import surface_channels
from .drive import Drive, Schedule
from .forces import vector_field
from .model import Model, State, place

__all__ = ["constant_drive", "rop_for_wob", "steady_state", "jacobian", "linear_stability",
           "analyse",
           "stability_map", "simulated_map", "sliding_perturbation", "mode_perturbation"]


def constant_drive(rop, omega, ramp=0.0, t_end=1.0):
    """Block velocity ``rop`` [m/s] and top-drive speed ``omega`` [rad/s] (traceable), held
    from t = 0, or ramped from rest over ``ramp`` [s] (a static float)."""
    if ramp > 0:
        t = np.array([0.0, ramp, max(t_end, 2 * ramp)])
        z = jnp.zeros(())
        return Drive(Schedule(t, jnp.stack([z, rop + z, rop + z])),
                     Schedule(t, jnp.stack([z, omega + z, omega + z])))
    return Drive(Schedule(np.zeros(1), jnp.reshape(rop, (1,))),
                 Schedule(np.zeros(1), jnp.reshape(omega, (1,))))


def _bit_stiffness(model: Model, depth):
    k_wob, _ = model.rock(depth)
    return model.n_blades * k_wob


def rop_for_wob(model: Model, wob, omega):
    """Steady ROP [m/s] at ``wob`` [N] and bit speed ``omega`` [rad/s]: WOB = n_b k_WOB d +
    c_bit ROP with d = 2π ROP / (n_b Ω), k_WOB at the bit (seed 000 law, :mod:`jaxdrill.bit`)."""
    k = _bit_stiffness(model, model.nominal_bit_depth)
    return wob / (2 * jnp.pi * k / omega + model.c_bit)


def _a(x):
    return jnp.asarray(x, dtype=float)


def steady_state(model: Model, omega, rop, wob_guess=0.0, max_iterations=40, tol=1e-10):
    """(placed model, steady state :class:`State`, drive, relative residual): the steady
    sliding state at top-drive speed ``omega`` [rad/s] and ROP ``rop`` [m/s] (module docstring).

    The model is placed with its bit on bottom at the build depth under ``wob_guess`` [N]
    (:func:`jaxdrill.model.place`), which also starts Newton. Traceable and vmappable."""
    m, y, drive, err, _ = _steady_state(model, _a(omega), _a(rop), _a(wob_guess),
                                        int(max_iterations), float(tol))
    return m, y, drive, err


@eqx.filter_jit
def _steady_state(model, omega, rop, wob_guess, max_iterations, tol):
    """Newton on (u, φ, s) with the Jacobian taken from the full A = ∂f/∂y (one forward-mode
    pass per iteration gives both); returns A at the converged state as well."""
    model, y0 = place(model, None, wob_guess)
    drive = constant_drive(rop, omega)
    n = model.n
    y0 = y0._replace(v=jnp.full(n, 1.0) * rop, w=jnp.full(n, 1.0) * omega)
    x0, unravel = ravel_pytree(y0)
    # flat layout of State: u (n), φ (n), v (n), ω (n), s (1)
    cols = jnp.concatenate([jnp.arange(2 * n), jnp.array([4 * n])])
    rows = jnp.arange(2 * n, 4 * n + 1)
    scale = jnp.concatenate([model.mass, model.inertia, jnp.full(1, 1e6)])
    target = jnp.zeros(2 * n + 1).at[-1].set(rop)
    ref = jnp.sum(model.weight) + 1.0

    def full(x):
        f = ravel_pytree(vector_field(0.0, unravel(x), (model, drive)))[0]
        return f, f

    def cond(c):
        k, _, err, _ = c
        return (k < max_iterations) & (err > tol)

    def body(c):
        k, x, _, _ = c
        a, f = jax.jacfwd(full, has_aux=True)(x)
        r = f[rows] - target
        err = jnp.max(jnp.abs(r * scale)) / ref
        dz = jnp.linalg.solve(a[rows][:, cols], -r)
        x = jnp.where(err > tol, x.at[cols].add(dz), x)
        return k + 1, x, err, a

    a0 = jnp.zeros((x0.size, x0.size))
    _, x, err, a = jax.lax.while_loop(cond, body, (0, x0, jnp.inf, a0))
    return model, unravel(x), drive, err, a


def jacobian(model: Model, drive: Drive, y: State, t=0.0):
    """(A, unravel): A = ∂f/∂y of the flattened vector field at ``y`` (``jax.jacfwd``) and the
    map from a flat vector back to a :class:`State`."""
    return _jacobian(model, drive, y, _a(t)), ravel_pytree(y)[1]


@eqx.filter_jit
def _jacobian(model, drive, y, t):
    flat, unravel = ravel_pytree(y)

    def f(x):
        return ravel_pytree(vector_field(t, unravel(x), (model, drive)))[0]

    return jax.jacfwd(f)(flat)


def linear_stability(model: Model, omega, wob):
    """Linear stability of steady drilling at top-drive speed ``omega`` [rad/s] and ``wob``
    [N]: a dict of scalars (traceable, vmappable): ``growth_rate`` σ = max Re λ [1/s],
    ``frequency_hz`` |Im λ| / 2π of that mode, ``rop`` [m/s], and of the steady state
    ``steady_wob`` [N], ``tob`` [N m], ``doc`` [m], ``surface_torque`` [N m], ``hookload`` [N]
    and ``residual`` (relative)."""
    return analyse(model, omega, wob)[0]


def analyse(model: Model, omega, wob):
    """(:func:`linear_stability`'s dict, placed model, steady :class:`State`, drive, A,
    eigenvalues λ) at top-drive speed ``omega`` [rad/s] and ``wob`` [N] (one compiled call)."""
    return _analyse(model, _a(omega), _a(wob))


@eqx.filter_jit
def _analyse(model, omega, wob):
    rop = rop_for_wob(model, wob, omega)
    m, y, drive, err, a = _steady_state(model, omega, rop, wob, 40, 1e-10)
    lam = jnp.linalg.eigvals(a)
    k = jnp.argmax(lam.real)
    ch = surface_channels(0.0, y, (m, drive))
    out = {"growth_rate": lam.real[k], "frequency_hz": jnp.abs(lam.imag[k]) / (2 * jnp.pi),
           "rop": rop, "steady_wob": ch["wob"], "surface_torque": ch["surface_torque"],
           "hookload": ch["hookload"], "tob": ch["tob"], "doc": ch["doc"], "residual": err}
    return out, m, y, drive, a, lam


def stability_map(model: Model, rpms, wobs, chunk_size=256, progress=False):
    """:func:`linear_stability` over the grid ``rpms`` [rpm] x ``wobs`` [N] (through
    :func:`jaxdrill.sweep.sweep`): a DataFrame with columns rpm, wob, growth_rate,
    frequency_hz, rop, steady_wob, surface_torque, residual, stable."""
    from .sweep import grid_design, sweep

    def fn(row):
        return _analyse(model, row["rpm"] * (2 * jnp.pi / 60.0), row["wob"])[0]

    df = sweep(fn, grid_design(rpm=rpms, wob=wobs), chunk_size=chunk_size, progress=progress)
    df["stable"] = df["growth_rate"] < 0.0
    return df


def sliding_perturbation(model: Model, y: State, amplitude):
    """``y`` with the bit speed raised by ``amplitude`` [rad/s] and the other elements in
    proportion to their depth (a smooth kick that excites the low torsional modes)."""
    frac = model.s_centre / model.string_length
    return y._replace(w=y.w + amplitude * frac)


def mode_perturbation(model: Model, y: State, a, amplitude):
    """``y`` displaced along the least stable eigenvector of ``a`` (the real part, scaled so
    that the bit speed moves by ``amplitude`` [rad/s]): a kick that puts the perturbation into
    the mode whose growth the linear map predicts (a generic kick may hold only a few per cent
    of it, and slowly decaying modes then dominate a finite run)."""
    flat, unravel = ravel_pytree(y)
    lam, vec = jnp.linalg.eig(a)
    v = vec[:, jnp.argmax(lam.real)]
    ib = 4 * model.n - 1  # the bit's rotary speed in the flat State (u, φ, v, ω, s)
    v = jnp.real(v / jnp.where(jnp.abs(v[ib]) > 0, v[ib], 1.0))
    return unravel(flat + amplitude * v)


def simulated_map(model: Model, rpms, wobs, *, start="rest", duration=60.0, ramp=10.0,
                  window=0.5, dt=5e-3, kick=0.2, kick_shape="mode", stuck_threshold=0.1,
                  chunk_size=64, progress=False, out_path=None):
    """Simulate every (rpm, wob) of the grid with :func:`jaxdrill.simulate` in
    :func:`jaxdrill.sweep.sweep` and measure stick-slip on the last ``window`` fraction of
    ``duration`` [s]: severity (max − min)/(2 mean) and stuck fraction (|ω_bit| <
    ``stuck_threshold`` [rad/s]) of the bit speed, the ratio of the bit-speed oscillation
    amplitude at the end to the initial kick (``growth``), and the growth rate from the
    second to the last quarter of the run, ln(a₄/a₂)/(duration/2) [1/s]
    (``late_growth_rate``: past the decaying modes' transient, comparable with the linear σ
    until the oscillation saturates into a limit cycle).

    ``start``: "rest" (static equilibrium on bottom under the WOB; top-drive speed and ROP
    ramped from zero over ``ramp`` [s]) or "sliding" (the steady sliding state with the bit
    speed kicked by ``kick`` [rad/s]: along the least stable mode, :func:`mode_perturbation`,
    or with ``kick_shape="smooth"`` by :func:`sliding_perturbation`)."""
    from .simulate import simulate
    from .sweep import grid_design, sweep

    if start not in ("rest", "sliding"):
        raise ValueError("simulated_map: start must be 'rest' or 'sliding'")
    if kick_shape not in ("mode", "smooth"):
        raise ValueError("simulated_map: kick_shape must be 'mode' or 'smooth'")
    n_out = int(round(duration / 0.05)) + 1
    ts = np.linspace(0.0, duration, n_out)
    sl = metrics.window(ts, (1.0 - window) * duration)
    q2 = slice(int(0.25 * (n_out - 1)), int(0.5 * (n_out - 1)))  # second and last quarters
    q4 = slice(int(0.75 * (n_out - 1)), n_out)

    def fn(row):
        omega = row["rpm"] * (2 * jnp.pi / 60.0)
        wob = row["wob"]
        rop = rop_for_wob(model, wob, omega)
        if start == "rest":
            drive = constant_drive(rop, omega, ramp=ramp, t_end=duration)
            res = simulate(model, drive, duration, dt=dt, ts=ts, wob0=wob, throw=False,
                           channels=("bit_speed",))
            amp0 = omega
        else:
            m, y, drive, _, a = _steady_state(model, omega, rop, wob, 40, 1e-10)
            y = (mode_perturbation(m, y, a, kick) if kick_shape == "mode"
                 else sliding_perturbation(m, y, kick))
            res = simulate(m, drive, duration, dt=dt, ts=ts, y0=y, throw=False,
                           channels=("bit_speed",))
            amp0 = kick
        w = res.bit_speed
        ws = w[sl]
        amp = 0.5 * (jnp.max(ws) - jnp.min(ws))
        a1 = 0.5 * (jnp.max(w[q2]) - jnp.min(w[q2]))
        a2 = 0.5 * (jnp.max(w[q4]) - jnp.min(w[q4]))
        return {"severity": metrics.severity(ws),
                "stuck_fraction": metrics.stuck_fraction(ws, stuck_threshold),
                "growth": amp / amp0,
                "late_growth_rate": jnp.log(a2 / a1) / (0.5 * duration),
                "ok": res.ok.astype(float)}

    return sweep(fn, grid_design(rpm=rpms, wob=wobs), chunk_size=chunk_size, progress=progress,
                 out_path=out_path)

