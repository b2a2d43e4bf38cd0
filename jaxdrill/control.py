"""Surface control: a dynamic top drive with a speed controller, stick-slip mitigation, and an
autodriller for the drawworks (issue 7; seed 000 "Under Development").

Top drive (:class:`TopDrive`). The top drive becomes element 0 of the torsional chain, with
inertia J_td, joined to string element 1 by spring 1. Its angle is kept relative to the
set-point angle θ_set(t) = ∫ ω_set dt of ``drive.rotary_speed`` (exact integral), so the state is
the angle deviation δ = θ_td − θ_set (small) and the speed ω_td; the string's twist φ is then
relative to θ_set as well (a known function of time, so twist stays small). The motor torque is

    e     = ω_set − ω_td − g_q (Q₁ − Q_f)                 (speed error, with torque feedback)
    T_raw = K_p e + I,    İ = K_i e − (T_raw − T_m)/T_t   (PI, back-calculation anti-windup)
    T_m   = sat(T_raw)                                    (smooth torque limit ±T_lim, width w)
    J_td ω̇_td = T_m − Q₁ − c_td ω_td

with Q₁ the torque of spring 1 (elastic + structural damping) and Q_f a first-order low-pass
of Q₁ (time constant τ_f). Without saturation and torque feedback I = −K_i δ (the integral of the
speed error is minus the angle deviation); the integral is nevertheless its own state because
anti-windup must stop it growing while the drive is stalled at the torque limit, so that the top
drive recovers without over-speeding to "catch up" the lost revolutions.

Where it is integrated. The top-drive speed is an extra unknown of the semi-implicit step of
``jaxdrill.solver`` (one bordered row and column on its block-tridiagonal Newton system, like the
mud motor's rotor speed; this module only supplies the hooks, :func:`step_hooks`), with the
controller torque in the residual at the new velocities (backward Euler for the proportional and
integral terms, the spring at the midpoint). Stiff speed controllers
(K_p / J_td ≫ 1/dt) therefore stay stable at dt = 5 ms. The anti-windup term and the filter Q_f
are lagged by one step (explicit; stable for T_t, τ_f ≫ dt, checked in ``TopDrive``).

Stick-slip mitigation (tuning rules, :func:`soft_torque` and :func:`z_torque`). Seen from the
string, a top drive with inertia J and PI gains has the mechanical impedance
Z(s) = −Q₁/ω = (J s + C(s)) / (1 + g_q C(s) H(s)), C = K_p + K_i/s, H = τ_f s/(1 + τ_f s); a
torsional wave reaching it is reflected with R = (Z − ζ)/(Z + ζ), ζ = I_p sqrt(G ρ) the pipe's
characteristic impedance (:func:`reflection_coefficient`). A stiff speed controller (|Z| ≫ ζ)
reflects waves fully (R → 1) and feeds stick-slip.

- SoftTorque/SoftSpeed style (after Kyllingstad & Nessjøen 2009, SPE/IADC 119660): a "soft" PI
  whose integral term (a torsional spring K_i) resonates with the top-drive inertia at the
  string's first torsional mode ω₀, K_i = J ω₀², so Z(iω₀) = K_p, and K_p = ζ makes R(iω₀) = 0:
  the top drive is a tuned damper absorbing the stick-slip mode.
- Z-Torque style (after Dwars et al. 2015, SPE/IADC 173045): a stiff inner speed loop plus torque
  feedback g_q = 1/ζ on the high-passed string torque: above 1/τ_f and within the inner loop's
  bandwidth Z → ζ, so downgoing waves are absorbed over a broad band, while the mean speed still
  follows the set-point (the low-passed torque is not fed back).
Both set the gains from string properties; any gain can also be set by hand (the fields of
:class:`TopDrive`), and all gains are differentiable parameters (``jax.grad`` through
``simulate``).

Autodriller (:class:`Autodriller`). The block velocity becomes a state, updated after each step
(explicit: autodrillers are slow loops, seconds; the block moves at constant velocity within a
step so the string's u stays relative to the actual block). Modes, each a PI loop in incremental
(velocity) form, weighted by a piecewise-constant mode schedule:

    ROP:    v̇_b = (v_set − v_b)/τ_rop                 (follows ``drive.block_velocity``)
    WOB:    Δv_b = K_p,w Δe_w + K_i,w e_w Δt,  e_w = WOB_set − (HL_off − HL)
    torque: Δv_b = K_p,q Δe_q + K_i,q e_q Δt,  e_q = TQ_set − Q_surface
    ΔP:     Δv_b = K_p,p Δe_p + K_i,p e_p Δt,  e_p = ΔP_set − ΔP_motor  (needs ``model.motor``)

then v_b is limited smoothly to [v_min, v_max]. The incremental form makes switching bumpless:
a switch changes the rate of change of v_b, never v_b itself, and the limits give anti-windup for
free. Every mode's error is tracked every step (also when inactive), so the proportional term
does not kick at a switch. The surface WOB estimate uses the off-bottom hookload HL_off given by
the driller (default: the static hanging hookload, :func:`off_bottom_hookload`).

Use: ``simulate(model, drive, t1, control=Control(top_drive=TopDrive(...),
autodriller=Autodriller(...)))``; either part may be None (prescribed speed / block velocity,
the core simulator's default). Extra channels: top_drive_torque (motor torque),
top_drive_speed_setpoint, top_drive_integral, wob_estimate; top_drive_speed is the actual speed.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import forces
from . import motor as pdm
from .channels import string_channels
from .contact import geometry
from .coupling import DriveSample, Extra, StepHooks, sample_drive
from .drive import Schedule
from .friction import smooth_relu
from .materials import STEEL
from .model import State, stiffness_matrices
from .springs import offset_torque, spring_loads

__all__ = ["TopDrive", "Autodriller", "Control", "SurfaceState", "ControlledState",
           "MODES", "pipe_impedance", "first_torsional_mode", "plain_pi", "soft_torque",
           "z_torque", "top_drive_impedance", "reflection_coefficient", "off_bottom_hookload",
           "vector_field", "controlled_channels", "initial_surface_state", "step_hooks",
           "stage_hooks"]

MODES = ("rop", "wob", "torque", "dp")


def _f(x):
    return jnp.asarray(x, dtype=float)


def saturate(x, limit, width):
    """x limited to ±limit, rounded over ``width`` (exact well inside the limits)."""
    return x - smooth_relu(x - limit, width) + smooth_relu(-x - limit, width)


class TopDrive(eqx.Module):
    """Dynamic top drive with a PI speed controller, torque limit and optional torque feedback.

    SI units: ``inertia`` J_td [kg m²] (referred to the main shaft, motor and gearbox included),
    ``kp`` [N m s/rad], ``ki`` [N m/rad], ``torque_limit`` T_lim [N m] with saturation
    ``limit_width`` [N m], ``torque_gain`` g_q [rad/(N m s)] (0: plain PI; 1/ζ: Z-Torque),
    ``torque_filter`` τ_f [s], ``antiwindup_time`` T_t [s], ``damping`` c_td [N m s/rad].
    """

    inertia: jnp.ndarray = eqx.field(converter=_f, default=1000.0)
    kp: jnp.ndarray = eqx.field(converter=_f, default=2.0e4)
    ki: jnp.ndarray = eqx.field(converter=_f, default=1.0e5)
    torque_limit: jnp.ndarray = eqx.field(converter=_f, default=1.0e5)
    limit_width: jnp.ndarray = eqx.field(converter=_f, default=100.0)
    torque_gain: jnp.ndarray = eqx.field(converter=_f, default=0.0)
    torque_filter: jnp.ndarray = eqx.field(converter=_f, default=5.0)
    antiwindup_time: jnp.ndarray = eqx.field(converter=_f, default=0.2)
    damping: jnp.ndarray = eqx.field(converter=_f, default=0.0)

    def speed_error(self, w_set, w_td, q1, q_f):
        """e = ω_set − ω_td − g_q (Q₁ − Q_f) [rad/s]."""
        return w_set - w_td - self.torque_gain * (q1 - q_f)

    def motor_torque(self, w_set, w_td, q1, q_f, integral0, excess0, h):
        """(T_m, T_raw, I₁) at the end of a step of size h (backward Euler in e)."""
        e = self.speed_error(w_set, w_td, q1, q_f)
        integral = integral0 + h * (self.ki * e - excess0 / self.antiwindup_time)
        raw = self.kp * e + integral
        return saturate(raw, self.torque_limit, self.limit_width), raw, integral

    def stage_torque(self, w_set, w_td, q1, filtered_hat, integral_hat, alpha):
        """(T_m, T_raw, I, Q_f) at the end of an implicit stage Y = Ŷ + alpha Ẏ of the
        second-order step (:class:`jaxdrill.coupling.Stage`), every controller state at the
        stage: the filter Q_f = (Q̂_f + a Q₁) / (1 + a), a = alpha/τ_f, and the integral with its
        anti-windup, I = Î + alpha (K_i e − (T_raw − T_m)/T_t), which is the scalar monotone
        equation T_raw (1 + b) − b sat(T_raw) = K_p e + Î + alpha K_i e, b = alpha/T_t, solved by
        Newton (iterations on constants, one differentiable update: implicit-function
        derivatives)."""
        a = alpha / self.torque_filter
        q_f = (filtered_hat + a * q1) / (1.0 + a)
        e = self.speed_error(w_set, w_td, q1, q_f)
        c = self.kp * e + integral_hat + alpha * self.ki * e
        b = alpha / self.antiwindup_time

        def g(r, c):
            return r * (1.0 + b) - b * saturate(r, self.torque_limit, self.limit_width) - c

        def newton(r, c):
            return r - g(r, c) / jax.grad(g)(r, c)

        sg = jax.lax.stop_gradient
        r = sg(c)
        for _ in range(4):
            r = sg(newton(r, sg(c)))
        raw = newton(r, c)
        return saturate(raw, self.torque_limit, self.limit_width), raw, raw - self.kp * e, q_f


def _const(x):
    if isinstance(x, Schedule):
        return x
    return Schedule(np.zeros(1), np.full(1, float(x)))


class Autodriller(eqx.Module):
    """Drawworks autodriller (see the module docstring). ``modes``: sequence of
    (start time [s], mode name in ``MODES``), piecewise constant from each start (the first
    mode also holds before its start). Set-points are floats or :class:`~jaxdrill.Schedule`
    (``wob_set`` [N], ``torque_set`` [N m]); gains ``kp_wob`` [(m/s)/N], ``ki_wob``
    [(m/s²)/N], ``kp_torque`` [(m/s)/(N m)], ``ki_torque`` [(m/s²)/(N m)]; ``rop_time`` τ_rop
    [s]; ``dp_set`` [Pa] with ``kp_dp`` [(m/s)/Pa], ``ki_dp`` [(m/s²)/Pa] (the mud motor's
    differential pressure; needs a model with a motor); limits ``v_min``, ``v_max`` [m/s]
    rounded over ``v_width``; ``hookload_off_bottom`` [N] (None: :func:`off_bottom_hookload`
    of the model at the start)."""

    mode_t: jnp.ndarray
    mode_w: jnp.ndarray  # (K, 4) one-hot weights of MODES
    wob_set: Schedule
    torque_set: Schedule
    dp_set: Schedule
    kp_wob: jnp.ndarray
    ki_wob: jnp.ndarray
    kp_torque: jnp.ndarray
    ki_torque: jnp.ndarray
    kp_dp: jnp.ndarray
    ki_dp: jnp.ndarray
    rop_time: jnp.ndarray
    v_min: jnp.ndarray
    v_max: jnp.ndarray
    v_width: jnp.ndarray
    hookload_off_bottom: jnp.ndarray | None
    uses_dp: bool = eqx.field(static=True)

    def __init__(self, modes=((0.0, "rop"),), *, wob_set=0.0, torque_set=0.0, dp_set=0.0,
                 kp_wob=5e-6, ki_wob=2e-6, kp_torque=5e-5, ki_torque=2e-5, kp_dp=8e-8,
                 ki_dp=3e-8, rop_time=1.0, v_min=0.0, v_max=0.02, v_width=1e-5,
                 hookload_off_bottom=None):
        modes = list(modes)
        if not modes:
            raise ValueError("autodriller: give at least one (start time, mode)")
        ts = [float(t) for t, _ in modes]
        if any(b <= a for a, b in zip(ts, ts[1:])):
            raise ValueError("autodriller: mode start times must be strictly increasing")
        w = np.zeros((len(modes), len(MODES)))
        for i, (_, name) in enumerate(modes):
            if name not in MODES:
                raise ValueError(f"autodriller: mode must be one of {MODES}, got {name!r}")
            w[i, MODES.index(name)] = 1.0
        self.mode_t, self.mode_w = _f(ts), _f(w)
        self.wob_set, self.torque_set, self.dp_set = (_const(wob_set), _const(torque_set),
                                                      _const(dp_set))
        self.kp_wob, self.ki_wob = _f(kp_wob), _f(ki_wob)
        self.kp_torque, self.ki_torque = _f(kp_torque), _f(ki_torque)
        self.kp_dp, self.ki_dp = _f(kp_dp), _f(ki_dp)
        self.uses_dp = any(name == "dp" for _, name in modes)
        self.rop_time, self.v_min, self.v_max, self.v_width = (_f(rop_time), _f(v_min),
                                                               _f(v_max), _f(v_width))
        self.hookload_off_bottom = (None if hookload_off_bottom is None
                                    else _f(hookload_off_bottom))

    def weights(self, t):
        k = jnp.clip(jnp.searchsorted(self.mode_t, t, side="right") - 1, 0,
                     self.mode_t.size - 1)
        return self.mode_w[k]

    def update(self, t1, h, v0, v_rop_set, e_w0, e_q0, e_w1, e_q1, e_p0=0.0, e_p1=0.0):
        """Block velocity at the end of a step (incremental PI, bumpless, smooth limits)."""
        w = self.weights(t1)
        dv_rop = (v_rop_set - v0) * (-jnp.expm1(-h / self.rop_time))
        dv_wob = self.kp_wob * (e_w1 - e_w0) + self.ki_wob * h * e_w1
        dv_tq = self.kp_torque * (e_q1 - e_q0) + self.ki_torque * h * e_q1
        dv_dp = self.kp_dp * (e_p1 - e_p0) + self.ki_dp * h * e_p1
        v = v0 + w[0] * dv_rop + w[1] * dv_wob + w[2] * dv_tq + w[3] * dv_dp
        return saturate(v - 0.5 * (self.v_min + self.v_max), 0.5 * (self.v_max - self.v_min),
                        self.v_width) + 0.5 * (self.v_min + self.v_max)


class Control(eqx.Module):
    """Surface control: ``top_drive`` (None: prescribed speed) and ``autodriller`` (None:
    prescribed block velocity)."""

    top_drive: TopDrive | None = None
    autodriller: Autodriller | None = None

    def step_hooks(self, model, drive, t0, t1, y0, ds=None):
        """The hooks of :func:`jaxdrill.solver.semi_implicit_step` (see :func:`step_hooks`)."""
        return step_hooks(model, drive, self, t0, t1, y0, ds)

    def stage_hooks(self, model, drive, t0, y0, ds, stage):
        """The hooks of one stage of the second-order step (see :func:`stage_hooks`)."""
        return stage_hooks(model, drive, self, t0, y0, ds, stage)


class SurfaceState(NamedTuple):
    td_angle: jnp.ndarray  # δ = θ_td − θ_set [rad]
    td_speed: jnp.ndarray  # ω_td [rad/s]
    td_integral: jnp.ndarray  # I [N m]
    td_excess: jnp.ndarray  # T_raw − T_m of the last step [N m]
    td_torque_filtered: jnp.ndarray  # Q_f [N m]
    td_torque: jnp.ndarray  # T_m [N m] (output)
    block_position: jnp.ndarray  # block travel since t = 0 [m, down positive]
    block_velocity: jnp.ndarray  # [m/s]
    wob_error: jnp.ndarray  # autodriller WOB error of the last step [N]
    torque_error: jnp.ndarray  # autodriller torque error of the last step [N m]
    hookload_off_bottom: jnp.ndarray  # [N] (constant)
    dp_error: jnp.ndarray  # autodriller ΔP error of the last step [Pa] (0 without a motor)


class ControlledState(NamedTuple):
    string: State
    surface: SurfaceState


# -- tuning rules -----------------------------------------------------------------------------
def pipe_impedance(model=None, *, od=None, id=None, G=STEEL.G, rho=STEEL.rho):
    """Characteristic torsional impedance ζ = I_p sqrt(G ρ) = sqrt(GJ · J') [N m s/rad], of the
    pipe at the top of ``model`` (from element 1's torsional stiffness and inertia), or of a
    tube of ``od``/``id`` [m]."""
    if model is not None:
        gj = float(model.k_torsion[0]) * 0.5 * float(model.length[0])
        jp = float(model.inertia[0]) / float(model.length[0])
        return float(np.sqrt(gj * jp))
    ip = np.pi / 32.0 * (od**4 - id**4)
    return float(ip * np.sqrt(G * rho))


def first_torsional_mode(model) -> float:
    """First torsional natural frequency [rad/s] of the lumped string, top clamped (the
    stick-slip frequency of a stiffly controlled string)."""
    _, _, jm, kt = stiffness_matrices(model)
    d = 1.0 / np.sqrt(np.diag(jm))
    return float(np.sqrt(np.min(np.linalg.eigvalsh(d[:, None] * kt * d[None, :]))))


def plain_pi(inertia=1000.0, bandwidth=5.0, damping_ratio=1.0, **kw) -> TopDrive:
    """A stiff rig speed controller: closed-loop natural frequency ``bandwidth`` [rad/s] and
    damping ratio for the top drive alone (K_i = J ω_n², K_p = 2 ζ_c J ω_n)."""
    return TopDrive(inertia=inertia, kp=2 * damping_ratio * inertia * bandwidth,
                    ki=inertia * bandwidth**2, **kw)


def soft_torque(model, inertia=1000.0, omega0=None, zeta=None, **kw) -> TopDrive:
    """SoftTorque/SoftSpeed-style tuned damper: K_i = J ω₀², K_p = ζ (so R(iω₀) = 0)."""
    omega0 = first_torsional_mode(model) if omega0 is None else omega0
    zeta = pipe_impedance(model) if zeta is None else zeta
    return TopDrive(inertia=inertia, kp=zeta, ki=inertia * omega0**2, **kw)


def z_torque(model, inertia=1000.0, bandwidth=None, omega0=None, zeta=None, **kw) -> TopDrive:
    """Z-Torque-style impedance matching: a stiff inner speed loop (closed-loop bandwidth
    default 20 ω₀, critically damped) with torque feedback g_q = 1/ζ, high-passed with
    τ_f = 10/ω₀ (so the mean speed still follows the set-point)."""
    omega0 = first_torsional_mode(model) if omega0 is None else omega0
    zeta = pipe_impedance(model) if zeta is None else zeta
    bw = 20.0 * omega0 if bandwidth is None else bandwidth
    kw.setdefault("torque_filter", 10.0 / omega0)
    return TopDrive(inertia=inertia, kp=2 * inertia * bw, ki=inertia * bw**2,
                    torque_gain=1.0 / zeta, **kw)


def top_drive_impedance(td: TopDrive, omega):
    """Z(iω) = −Q₁/ω_td of the linear controlled top drive (no saturation), complex."""
    s = 1j * np.asarray(omega, float)
    c = float(td.kp) + float(td.ki) / s
    hp = float(td.torque_filter) * s / (1.0 + float(td.torque_filter) * s)
    return (float(td.inertia) * s + float(td.damping) + c) / (1.0 + float(td.torque_gain) * c * hp)


def reflection_coefficient(td: TopDrive, omega, zeta):
    """R(iω) = (Z − ζ)/(Z + ζ) of a torque wave at the top drive (lumped impedance)."""
    z = top_drive_impedance(td, omega)
    return (z - zeta) / (z + zeta)


def off_bottom_hookload(model):
    """Static off-bottom hookload [N] (tension at the top plus the block weight)."""
    cos_inc = geometry(model, 0.0, jnp.zeros(model.n)).cos_inc
    return jnp.sum(model.weight * cos_inc) + model.block_weight


def initial_surface_state(model, drive, control: Control, y0: State):
    """Surface state consistent with the string state y0 (at rest, t = 0)."""
    z = jnp.zeros(())
    ad = control.autodriller
    hl_off = off_bottom_hookload(model)
    if ad is not None and ad.hookload_off_bottom is not None:
        hl_off = ad.hookload_off_bottom
    hl, tq = _surface_loads(model, y0, z, drive.block_velocity(0.0), drive.rotary_speed(0.0))
    wob_set = ad.wob_set(0.0) if ad is not None else 0.0
    tq_set = ad.torque_set(0.0) if ad is not None else 0.0
    return SurfaceState(
        td_angle=z, td_speed=z + drive.rotary_speed(0.0), td_integral=z, td_excess=z,
        td_torque_filtered=tq, td_torque=tq, block_position=z,
        block_velocity=z + drive.block_velocity(0.0),
        wob_error=z + wob_set - (hl_off - hl), torque_error=z + tq_set - tq,
        hookload_off_bottom=z + hl_off,
        dp_error=z if ad is None else z + _dp_error(model, drive, ad, 0.0, y0))


def _surface_loads(model, y: State, delta, v_blk, w_td):
    """(hookload [N], surface torque Q₁ [N m]) of a string state; φ relative to θ_set,
    top-drive angle deviation δ."""
    tension, torque = spring_loads(model, y.u, y.phi, y.v, y.w, v_blk, w_td, ((0, delta, 0.0),))
    return tension[0] + model.block_weight, torque[0]


# -- the surface in the semi-implicit step (jaxdrill.coupling.StepHooks) ----------------------
def step_hooks(model, drive, control: Control, t0, t1, y0: ControlledState,
               ds: DriveSample | None = None) -> StepHooks:
    """The surface's part of one implicit step: block kinematics (prescribed or the
    autodriller's constant velocity over the step), the top drive's speed as a bordered extra
    unknown driving spring 1 (or the prescribed speed), and the surface state's update.
    ``ds``: the drive's set-points over the step (:func:`jaxdrill.solver.sample_drive`)."""
    ys, sf = y0
    td, ad = control.top_drive, control.autodriller
    h = t1 - t0
    ds = sample_drive(drive, t0, t1) if ds is None else ds
    if ad is None:
        block = ds.block
    else:
        b0 = sf.block_position
        b1 = b0 + h * sf.block_velocity
        block = (b0, b1, 0.5 * (b0 + b1), sf.block_velocity)
    v_blk1 = block[3]
    da = ds.a1 - ds.a0
    w_set1 = ds.w1
    def delta_mid(w_td):
        return sf.td_angle + 0.25 * h * (sf.td_speed + w_td) - 0.5 * da

    def torque(w_td, q1):
        return td.motor_torque(w_set1, w_td, q1, sf.td_torque_filtered, sf.td_integral,
                               sf.td_excess, h)

    if td is None:
        extras, w_top = (), w_set1
    else:
        def top_residual(w_td, q1):  # J ω̇ = T_m − Q₁ − c ω, backward Euler
            tm, _, _ = torque(w_td, q1)
            return td.inertia * (w_td - sf.td_speed) - h * (tm - q1 - td.damping * w_td)

        r0 = 1.0 / jax.lax.stop_gradient(model.contact_radius[0])
        extras = (Extra(z0=sf.td_speed, spring=0, angle0=delta_mid(0.0), angle_coef=0.25 * h,
                        residual=top_residual, tol=(r0, r0)),)
        w_top = jnp.zeros(())

    def finish(string: State, x, z):
        if td is None:
            delta1, w_td1 = sf.td_angle, w_set1
            tm, excess, integral = sf.td_torque, sf.td_excess, sf.td_integral
        else:
            w_td = z[0]
            phim0 = ys.phi[0] + 0.25 * h * (ys.w[0] + x[0, 1]) - 0.5 * da
            q1m = offset_torque(model, 0, delta_mid(w_td) - phim0, w_td - x[0, 1])
            tm, raw, integral = torque(w_td, q1m)
            excess = raw - tm
            delta1 = sf.td_angle + 0.5 * h * (sf.td_speed + w_td) - da
            w_td1 = w_td
        hl, q1 = _surface_loads(model, string, delta1, v_blk1, w_td1)
        if td is None:
            tm = q1
            qf = q1
        else:
            qf = sf.td_torque_filtered + (q1 - sf.td_torque_filtered) * (
                -jnp.expm1(-h / td.torque_filter))
        return _closed_state(model, drive, ad, sf, ds, t1, h, string, block, hl, q1,
                             sf._replace(td_angle=delta1, td_speed=w_td1, td_integral=integral,
                                         td_excess=excess, td_torque_filtered=qf,
                                         td_torque=tm))

    return StepHooks(ys, block, w_top, extras, finish)


def stage_hooks(model, drive, control: Control, t0, y0: ControlledState, ds: DriveSample,
                stage) -> StepHooks:
    """The surface's part of one implicit stage of the second-order step
    (:class:`jaxdrill.coupling.Stage`, ending at t₀ + tau; ``ds``: the drive over [t₀, t_j]):
    the top drive's speed ω as the bordered unknown with its angle, speed, integral and torque
    filter all advanced stage by stage (Y = Ŷ + alpha Ẏ, :meth:`TopDrive.stage_torque`; the
    angle written absolute, δ + θ_set, for its hat). The autodriller stays a sampled-data loop:
    the block moves at its held velocity over the step and the last stage updates it once
    (as :func:`step_hooks`). The first stage's state carries only the stage-wise quantities
    (both stages run as one program: the first stage's state is selected by ``stage.first``)."""
    ys, sf = y0
    td, ad = control.top_drive, control.autodriller
    psf = stage.prev.surface  # y₀'s at the first stage
    t_j = t0 + stage.tau
    alpha = stage.alpha
    if ad is None:
        block = ds.block
    else:
        b0 = sf.block_position
        b_j = b0 + stage.tau * sf.block_velocity
        block = (b0, b_j, b_j, sf.block_velocity)
    v_blk = block[3]
    da = ds.a1 - ds.a0
    w_set = ds.w1

    def hat(name):
        return stage.hat(getattr(sf, name), getattr(psf, name))

    if td is None:
        extras, w_top = (), w_set
    else:
        w_hat = hat("td_speed")
        q_f_hat, i_hat = hat("td_torque_filtered"), hat("td_integral")
        # the angle's hat, written absolute (δ + θ_set): δ₀ + kappa alpha ω₁ − Δθ_set
        delta_hat = sf.td_angle - da + stage.kappa * alpha * psf.td_speed

        def torque(w_td, q1):
            return td.stage_torque(w_set, w_td, q1, q_f_hat, i_hat, alpha)

        def top_residual(w_td, q1):  # J ω̇ = T_m − Q₁ − c ω at the stage
            tm = torque(w_td, q1)[0]
            return td.inertia * (w_td - w_hat) - alpha * (tm - q1 - td.damping * w_td)

        r0 = 1.0 / jax.lax.stop_gradient(model.contact_radius[0])
        z0 = psf.td_speed
        extras = (Extra(z0=z0, spring=0, angle0=delta_hat, angle_coef=alpha,
                        residual=top_residual, tol=(r0, r0)),)
        w_top = jnp.zeros(())

    def finish(string: State, x, z):
        if td is None:
            delta, w_td = sf.td_angle, w_set
            integral, excess = sf.td_integral, sf.td_excess
        else:
            w_td = z[0]
            delta = delta_hat + alpha * w_td
            q1s = offset_torque(model, 0, delta - string.phi[0], w_td - string.w[0])
            tm, raw, integral, qf = torque(w_td, q1s)
            excess = raw - tm
        zero = jnp.zeros(())
        # first stage: the stage-wise quantities only
        staged = ControlledState(string, sf._replace(
            td_angle=delta, td_speed=w_td, td_integral=integral,
            td_torque_filtered=qf if td is not None else sf.td_torque_filtered,
            td_excess=zero + excess))
        hl, q1 = _surface_loads(model, string, delta, v_blk, w_td)
        if td is None:
            tm = qf = q1
        closed = _closed_state(model, drive, ad, sf, ds, t_j, stage.tau, string, block, hl, q1,
                               sf._replace(td_angle=delta, td_speed=w_td, td_integral=integral,
                                           td_excess=excess, td_torque_filtered=qf,
                                           td_torque=tm))
        return jax.tree.map(lambda a, b: jnp.where(stage.first, a, b), staged, closed)

    return StepHooks(ys, block, w_top, extras, finish)


def _closed_state(model, drive, ad, sf, ds, t, h, string: State, block, hl, q1,
                  top: SurfaceState) -> ControlledState:
    """The controlled state at the end of a step (or of the SDIRK's last stage) at time ``t``
    after ``h``: the top drive's new fields in ``top`` (td_*), the autodriller's errors and its
    next block velocity from the surface hookload ``hl`` and torque ``q1`` (or the drive's
    block velocity without an autodriller)."""
    if ad is None:
        v_next = ds.block[3]
        e_w, e_q, e_p = sf.wob_error, sf.torque_error, sf.dp_error
    else:
        e_w = ad.wob_set(t) - (sf.hookload_off_bottom - hl)
        e_q = ad.torque_set(t) - q1
        e_p = _dp_error(model, drive, ad, t, string)
        v_next = ad.update(t, h, sf.block_velocity, ds.block[3],
                           sf.wob_error, sf.torque_error, e_w, e_q, sf.dp_error, e_p)
    surf = top._replace(block_position=block[1], block_velocity=v_next, wob_error=e_w,
                        torque_error=e_q, hookload_off_bottom=sf.hookload_off_bottom,
                        dp_error=e_p)
    return ControlledState(string, surf)


def _dp_error(model, drive, ad: Autodriller, t, y: State):
    """ΔP set-point minus the motor's differential pressure (0 without a motor)."""
    if model.motor is None:
        return jnp.zeros(())
    q = drive.flow_at(t)
    _, t_motor = pdm.motor_state(model, y, q)
    return ad.dp_set(t) - pdm.differential_pressure(pdm.pumps_on(q), t_motor, model.motor)


def vector_field(t, y: ControlledState, args):
    """d/dt of the controlled system; ``args = (model, drive, control)``: the string
    (:func:`jaxdrill.forces.string_rates`) driven by the top drive's angle deviation δ and speed
    ω_td on spring 0, and the top drive and its controller (module docstring):
    δ̇ = ω_td − ω_set, J ω̇_td = T_m − Q₁ − c ω_td, İ = K_i e − (T_raw − T_m)/T_t,
    Q̇_f = (Q₁ − Q_f)/τ_f. The autodriller is a sampled-data controller (it updates the block
    velocity once per step of the semi-implicit solver): here its states are held and the block
    moves at the held velocity. For references (scipy, linearisation) of the controlled top
    drive."""
    model, drive, control = args
    ys, sf = y
    td, ad = control.top_drive, control.autodriller
    w_set = drive.rotary_speed(t)
    if ad is None:
        block, v_blk = drive.block_displacement(t), drive.block_velocity(t)
    else:
        block, v_blk = sf.block_position, sf.block_velocity
    if td is None:
        top = forces.Top(block, v_blk, w_set)
    else:
        top = forces.Top(block, v_blk, sf.td_speed, ((0, sf.td_angle, 0.0),))
    rates, f = forces.string_rates(model, ys, top, w_set, drive.flow_at(t))
    zero = jnp.zeros(())
    if td is None:
        d_angle = d_speed = d_integral = d_filter = zero
    else:
        q1 = f.torque[0]
        tm, raw, _ = td.motor_torque(w_set, sf.td_speed, q1, sf.td_torque_filtered,
                                     sf.td_integral, zero, 0.0)
        e = td.speed_error(w_set, sf.td_speed, q1, sf.td_torque_filtered)
        d_angle = sf.td_speed - w_set
        d_speed = (tm - q1 - td.damping * sf.td_speed) / td.inertia
        d_integral = td.ki * e - (raw - tm) / td.antiwindup_time
        d_filter = (q1 - sf.td_torque_filtered) / td.torque_filter
    d_surface = SurfaceState(
        td_angle=d_angle, td_speed=d_speed, td_integral=d_integral, td_excess=zero,
        td_torque_filtered=d_filter, td_torque=zero, block_position=zero + v_blk,
        block_velocity=zero, wob_error=zero, torque_error=zero, hookload_off_bottom=zero,
        dp_error=zero)
    return ControlledState(rates, d_surface)


def controlled_channels(t, y: ControlledState, args):
    """Output channels with surface control (``surface_channels`` plus the controller's)."""
    model, drive, control = args
    ys, sf = y
    ad = control.autodriller
    if ad is None:
        block, v_blk = drive.block_displacement(t), drive.block_velocity(t)
    else:
        block, v_blk = sf.block_position, sf.block_velocity
    w_td = sf.td_speed if control.top_drive is not None else drive.rotary_speed(t)
    out = string_channels(model, drive, t, ys, block, v_blk, w_td, sf.td_angle)
    hookload = out["hookload"]
    out.update(
        top_drive_torque=sf.td_torque if control.top_drive is not None
        else out["surface_torque"],
        top_drive_speed_setpoint=drive.rotary_speed(t),
        top_drive_integral=sf.td_integral,
        wob_estimate=sf.hookload_off_bottom - hookload,
    )
    return out


def wrap_initial_state(model, drive, control, y0):
    """ControlledState from a string State (or pass a ControlledState through)."""
    ad = control.autodriller
    if ad is not None and ad.uses_dp and model.motor is None:
        raise ValueError("autodriller: differential-pressure ('dp') mode needs a mud motor in "
                         "the model (build_model(..., motor=MotorSpec(...)))")
    if isinstance(y0, ControlledState):
        return y0
    return ControlledState(y0, initial_surface_state(model, drive, control, y0))

