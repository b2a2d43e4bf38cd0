"""Virtual downhole sensor: bit speed, WOB, TOB and depth of cut from surface channels.

The simulator is run as the process model of a state estimator. Inputs (known, from the log):
top-drive speed and block position (the drive, ``jaxdrill.drive.from_log``; the block
velocity is the Savitzky-Golay derivative of the position). Measurements: hookload and surface
torque. State: the model's :class:`jaxdrill.State` (u, φ, v, ω of every element and the rock
surface under the bit), advanced between samples by ``jaxdrill.solver.semi_implicit_step`` at
the estimator's own ``dt``.

Estimators (``method``):
- ``"ekf"`` (default): extended Kalman filter; the transition Jacobian over a sample interval is
  pushed through the implicit steps in forward mode (the solver's implicit-function
  derivative: one tangent per state), the measurement Jacobian by ``jax.jacfwd``.
- ``"ukf"``: unscented Kalman filter (Julier & Uhlmann 2004) with the spherical-radial
  (cubature) points ±sqrt(n) σ (Arasaratnam & Haykin 2009): 2n + 1 points propagated through
  the simulator with ``jax.vmap``.
Both update with the Joseph form (the UKF with its own covariance form) and skip missing (NaN)
measurements channel by channel. The choice was made by measurement on a synthetic stick-slip
log (experiments/estimate/RESULTS.md: 2500 m string, truth with 50 elements at dt 2 ms, log at
10 Hz with noise, estimator with 11 elements at 10 ms): the UKF's bit speed is closer (RMS
error 0.43 against 0.61 rad/s), both classify stick and slip alike (0.968, 0.967) and cover the
truth with their 95 % bands (0.987, 0.974), but the EKF ran 99x faster than real time and the
UKF 3x (the EKF's n tangents ride on one implicit solve per step, the UKF solves 2n + 1), so the
EKF is the default. A sliding-window moving-horizon estimate was not built: it would cost a
window of simulations per sample where the filters already meet the checks.

Model error and its size: a process noise of white accelerations on the element speeds and
velocities and a random walk of the rock surface (:class:`Noise`), and two augmented states: a
hookload bias (the model's static hookload is off by the block-weight error and its own
discretisation, which the filter would otherwise read as WOB) and a friction scale on every
friction coefficient (a mis-calibrated or changed hole shows as its drift, and the bands carry
its uncertainty). With ``adapt`` the process noise is scaled by λ ≥ 1, an exponentially
weighted mean of the normalised innovation squared per measured channel (NIS / m, covariance
matching after Mehra 1972): when the data disagree with the model more than its bands admit,
λ rises and the bands widen. :attr:`Estimate.message` gives the verdict (consistent, or MODEL
MISMATCH with the friction drift and the inflation).

Outputs: bit speed, WOB, TOB, DOC (per revolution) with standard deviations and 95 % bands
(mean ± 1.96 σ, the outputs' mean and spread over the state estimate's unscented points), the
bit classified as stuck where |estimated bit speed| < ``stuck_threshold`` with the probability
of it, and a moving stick-slip severity (max − min)/(2 mean) of the estimated bit speed with
the range the 95 % bands allow.

Initial state: at rest in static equilibrium (``init="rest"``, the log starts at rest), or the
steady sliding state at the log's first top-drive speed and block velocity (``init="sliding"``,
:func:`jaxdrill.stability.steady_state` on bottom, a Newton solve of the twist off bottom).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .channels import surface_channels
from .drive import from_log
from .forces import vector_field
from .model import Model, State, place
from .solver import semi_implicit_step

__all__ = ["SurfaceLog", "Noise", "Estimate", "estimate", "apply_calibration", "log_from_result",
           "OUTPUTS", "MEASURED", "INPUTS"]

MEASURED = ("hookload", "surface_torque")
INPUTS = ("top_drive_speed", "block_position")
OUTPUTS = ("bit_speed", "wob", "tob", "doc")
# other names of the same channels (calibration.channels.STANDARD uses torque / rotary_speed)
ALIASES = {"torque": "surface_torque", "rotary_speed": "top_drive_speed"}
Z95 = 1.959963984540054


# -- the log ------------------------------------------------------------------------------------
@dataclass
class SurfaceLog:
    """Surface channels on a time grid, SI: ``t`` [s]; ``channels`` {name: (K,) array} with
    hookload [N], surface_torque [N m], top_drive_speed [rad/s], block_position [m, travel down
    positive]; NaN = missing. ``truth``: downhole channels where known (synthetic logs)."""

    t: np.ndarray
    channels: dict
    truth: dict = field(default_factory=dict)

    def __post_init__(self):
        self.t = np.asarray(self.t, float)
        if self.t.ndim != 1 or self.t.size < 3 or np.any(np.diff(self.t) <= 0):
            raise ValueError("log: time must be 1-D, strictly increasing, >= 3 samples")
        ch = {}
        for k, v in self.channels.items():
            ch[ALIASES.get(k, k)] = np.asarray(v, float)
        missing = [k for k in MEASURED + INPUTS if k not in ch]
        if missing:
            raise ValueError(f"log: missing channel(s) {missing}; the estimator needs "
                             f"{list(MEASURED + INPUTS)} (SI; block_position is travel, down "
                             "positive)")
        for k, v in ch.items():
            if v.shape != self.t.shape:
                raise ValueError(f"log: channel {k!r} has {v.size} samples, time has "
                                 f"{self.t.size}")
        self.channels = ch
        self.truth = {ALIASES.get(k, k): np.asarray(v, float) for k, v in self.truth.items()}

    @classmethod
    def from_frame(cls, df, time_column=None):
        """From a DataFrame with columns named as ``Result.to_pandas`` writes them
        (``hookload_N``, ``surface_torque_N_m``, ...) or plain channel names; the index (or
        ``time_column``) is time [s]. Downhole columns become the truth."""
        from .channels import column_name

        t = df[time_column].to_numpy(float) if time_column else df.index.to_numpy(float)
        names = {}
        for c in df.columns:
            for name in MEASURED + INPUTS + OUTPUTS + tuple(ALIASES):
                if c in (name, column_name(name)):
                    names[ALIASES.get(name, name)] = df[c].to_numpy(float)
        ch = {k: v for k, v in names.items() if k in MEASURED + INPUTS}
        truth = {k: v for k, v in names.items() if k in OUTPUTS}
        return cls(t, ch, truth)

    @property
    def dt(self) -> float:
        return float(np.median(np.diff(self.t)))

    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def _fill(t, x, name):
    ok = np.isfinite(x)
    if ok.sum() < 2:
        raise ValueError(f"log: channel {name!r} has fewer than 2 valid samples")
    return np.interp(t, t[ok], x[ok])


def uniform(log: SurfaceLog, rate=None) -> SurfaceLog:
    """The log on a uniform grid (``rate`` [Hz], default the median spacing), linear
    interpolation; a gap longer than 1.5 samples stays NaN in the measured channels."""
    dt = 1.0 / rate if rate else log.dt
    n = int(math.floor((log.t[-1] - log.t[0]) / dt + 1e-9)) + 1
    t = log.t[0] + dt * np.arange(n)
    if n == log.t.size and np.allclose(t, log.t, atol=1e-9 * max(1.0, abs(t[-1]))):
        return log
    ch = {}
    for k, v in log.channels.items():
        ok = np.isfinite(v)
        x = np.interp(t, log.t[ok], v[ok]) if ok.sum() >= 2 else np.full(n, np.nan)
        if k in MEASURED:
            # samples that fall in a gap of the original log stay missing
            j = np.clip(np.searchsorted(log.t[ok], t), 1, ok.sum() - 1)
            gap = log.t[ok][j] - log.t[ok][j - 1]
            x = np.where(gap > 1.5 * log.dt + 1e-12, np.nan, x)
        ch[k] = x
    truth = {k: np.interp(t, log.t, v) for k, v in log.truth.items()}
    return SurfaceLog(t, ch, truth)


def _window(seconds, dt, n):
    """An odd Savitzky-Golay window of about ``seconds``, at least 5 samples, at most n."""
    win = max(5, int(round(seconds / dt)) | 1)
    return min(win, n if n % 2 else n - 1)


def drive_of(log: SurfaceLog, block_smooth=2.0, speed_smooth=None):
    """The estimator's drive: the measured top-drive speed (smoothed by a Savitzky-Golay filter
    of order 2 over ``speed_smooth`` [s] when given: slow logs of a speed-controlled drive,
    whose sample-to-sample noise would otherwise kick the string) and the block velocity as
    the Savitzky-Golay derivative of the block position over ``block_smooth`` [s]."""
    from scipy.signal import savgol_filter

    t = log.t
    w = _fill(t, log.channels["top_drive_speed"], "top_drive_speed")
    x = _fill(t, log.channels["block_position"], "block_position")
    if speed_smooth:
        w = savgol_filter(w, _window(speed_smooth, log.dt, t.size), 2)
    v = savgol_filter(x, _window(block_smooth, log.dt, t.size), 2, deriv=1, delta=log.dt)
    return from_log(t, w, block_velocity=v)


def noise_floor(x, dt):
    """Robust white-noise std of a sampled signal: 1.4826 MAD of its second differences
    / sqrt(6) (a smooth signal's second difference is O(dt²); white noise's has variance 6σ²)."""
    d2 = np.diff(x[np.isfinite(x)], 2)
    if d2.size < 5:
        return np.nan
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


# -- noise model --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Noise:
    """Measurement and process noise (SI). ``hookload`` [N] and ``torque`` [N m]: measurement
    std (None: :func:`noise_floor` of the log, at least ``floor_*``). Process noise as white
    accelerations, std per sqrt(s): ``speed`` [rad/s/√s] on element rotary speeds, ``velocity``
    [m/s/√s] on axial velocities, ``twist`` [rad/√s], ``displacement`` [m/√s], ``surface``
    [m/√s] on the rock surface. Initial std: ``p0_speed`` [rad/s], ``p0_twist`` [rad],
    ``p0_velocity`` [m/s], ``p0_displacement`` [m], ``p0_surface`` [m].

    Hookload bias: the model's static hookload is off by the block-weight error and by its own
    discretisation (a coarse string through a build section: 20 kN at 5 elements against 24 in
    experiments/estimate), which the filter would otherwise read as WOB. It is a state, a slow
    random walk ``bias`` [N/√s] from 0 ± ``p0_bias`` [N]; it is resolved where the WOB is
    known (the log starts at rest with ``wob0``, or off bottom).

    Friction scale: one factor on every friction coefficient of the model (μ_s, μ_k, cased,
    open and per-component), a state (its logarithm, so it stays positive) starting at
    1 ± ``p0_friction`` (relative; set it from the calibration's standard error) with a random
    walk ``friction`` [relative per √s]. A model whose
    friction is off (mis-calibrated, or the hole changed) then shows it as a drift of this
    factor, and the bands carry its uncertainty."""

    hookload: float | None = None
    torque: float | None = None
    floor_hookload: float = 500.0
    floor_torque: float = 50.0
    speed: float = 1.0
    velocity: float = 0.01
    twist: float = 0.0
    displacement: float = 0.0
    surface: float = 2e-4
    p0_speed: float = 0.1
    p0_twist: float = 0.05
    p0_velocity: float = 0.005
    p0_displacement: float = 0.01
    p0_surface: float = 1e-3
    bias: float = 100.0
    p0_bias: float = 3e4
    friction: float = 2e-3
    p0_friction: float = 0.1


def friction_scaled(model: Model, f):
    """``model`` with every friction coefficient multiplied by ``f``."""
    return eqx.tree_at(
        lambda m: (m.mu_s_cased, m.mu_k_cased, m.mu_s_open, m.mu_k_open, m.mu_s_override,
                   m.mu_k_override), model,
        (f * model.mu_s_cased, f * model.mu_k_cased, f * model.mu_s_open, f * model.mu_k_open,
         f * model.mu_s_override, f * model.mu_k_override))


def _diag_of(state_like: State, n: int, u, phi, v, w, s):
    return ravel_pytree(state_like._replace(
        u=jnp.full(n, u), phi=jnp.full(n, phi), v=jnp.full(n, v), w=jnp.full(n, w),
        s=jnp.full(jnp.shape(state_like.s), s)))[0]


# -- result -------------------------------------------------------------------------------------
@dataclass
class Estimate:
    """Estimator output on the log's grid ``t`` [s]. ``mean`` / ``std`` {channel: (K,)} for
    bit_speed [rad/s], wob [N], tob [N m], doc [m] and the predicted hookload and surface torque;
    ``p_stuck`` (K,), ``stuck`` (K,) bool (p_stuck > 0.5), ``severity`` / ``severity_low`` /
    ``severity_high`` (K,) over the trailing ``severity_window``; ``nis`` (K,) normalised
    innovation squared per measured channel, ``inflation`` (K,) λ; ``message``; timings;
    ``truth`` (downhole channels where known) and ``measured`` (the log's hookload and
    surface torque)."""

    t: np.ndarray
    mean: dict
    std: dict
    p_stuck: np.ndarray
    stuck: np.ndarray
    severity: np.ndarray
    severity_low: np.ndarray
    severity_high: np.ndarray
    nis: np.ndarray
    inflation: np.ndarray
    method: str
    message: str
    stuck_threshold: float
    compile_s: float
    run_s: float
    run_cpu_s: float
    log_duration_s: float
    n_elements: int
    dt: float
    failed_steps: int
    noise: Noise
    truth: dict = field(default_factory=dict)
    measured: dict = field(default_factory=dict)

    def band(self, name, level_z=Z95):
        m, s = self.mean[name], self.std[name]
        return m - level_z * s, m + level_z * s

    @property
    def realtime_factor(self) -> float:
        """Log duration / filter wall time (compiled)."""
        return self.log_duration_s / max(self.run_s, 1e-12)

    def to_pandas(self):
        """One row per sample: time_s, and per output <name>_<unit>, _std, _lo95, _hi95;
        p_stuck, stuck, severity (+ low/high), nis, inflation; truth_<name> where known."""
        import pandas as pd

        from .channels import column_name

        cols = {}
        for k in self.mean:
            c = column_name(k)
            lo, hi = self.band(k)
            cols[c] = self.mean[k]
            cols[c + "_std"] = self.std[k]
            cols[c + "_lo95"] = lo
            cols[c + "_hi95"] = hi
        cols.update(p_stuck=self.p_stuck, stuck=self.stuck.astype(int), severity=self.severity,
                    severity_low=self.severity_low, severity_high=self.severity_high,
                    nis=self.nis, inflation=self.inflation)
        for k, v in self.truth.items():
            cols["truth_" + column_name(k)] = v
        for k, v in self.measured.items():
            cols["measured_" + column_name(k)] = v
        return pd.DataFrame(cols, index=pd.Index(self.t, name="time_s"))

    def scores(self, stuck_threshold=None) -> dict:
        """Against the truth (synthetic logs): RMS error and 95 % band coverage per output,
        stick/no-stick classification rate (truth stuck: |ω_bit| < threshold)."""
        if not self.truth:
            return {}
        thr = self.stuck_threshold if stuck_threshold is None else stuck_threshold
        out = {}
        for k, v in self.truth.items():
            if k not in self.mean:
                continue
            lo, hi = self.band(k)
            out[f"{k}_rms"] = float(np.sqrt(np.mean((self.mean[k] - v) ** 2)))
            out[f"{k}_coverage95"] = float(np.mean((v >= lo) & (v <= hi)))
            out[f"{k}_mean_std"] = float(np.mean(self.std[k]))
        if "bit_speed" in self.truth:
            true_stuck = np.abs(self.truth["bit_speed"]) < thr
            out["stuck_fraction_true"] = float(np.mean(true_stuck))
            out["stuck_fraction_est"] = float(np.mean(self.stuck))
            out["classification"] = float(np.mean(true_stuck == self.stuck))
        return out

    def summary(self) -> dict:
        s = {"method": self.method, "n_elements": self.n_elements, "dt_s": self.dt,
             "log_duration_s": self.log_duration_s, "compile_s": self.compile_s,
             "run_s": self.run_s, "run_cpu_s": self.run_cpu_s,
             "realtime_factor": self.realtime_factor,
             "cpu_realtime_factor": self.log_duration_s / max(self.run_cpu_s, 1e-12),
             "samples": int(self.t.size), "failed_steps": self.failed_steps,
             "mean_nis_per_channel": float(np.nanmean(self.nis)),
             "mean_inflation": float(np.mean(self.inflation)),
             "max_inflation": float(np.max(self.inflation)),
             "stuck_fraction": float(np.mean(self.stuck)),
             "mean_severity": float(np.nanmean(self.severity)),
             "message": self.message}
        for k in OUTPUTS:
            s[f"mean_{k}"] = float(np.mean(self.mean[k]))
            s[f"mean_std_{k}"] = float(np.mean(self.std[k]))
        s.update(self.scores())
        return s


# -- the filter ---------------------------------------------------------------------------------
def _initial(model: Model, log: SurfaceLog, drive, init, hole_depth, wob0):
    """(placed model, initial State)."""
    if init == "rest":
        return place(model, hole_depth, 0.0 if wob0 is None else wob0)
    if init != "sliding":
        raise ValueError("estimate: init must be 'rest' or 'sliding'")
    w0 = float(drive.rotary_speed(0.0))
    v0 = float(drive.block_velocity(0.0))
    bit0 = float(model.nominal_bit_depth)
    on_bottom = hole_depth is None or hole_depth <= bit0 + 1e-6
    if on_bottom and v0 > 0 and w0 > 0:
        from .stability import steady_state

        m, y, _, err = steady_state(model, w0, v0, 0.0 if wob0 is None else wob0)
        if not float(err) < 1e-6:
            raise ValueError("estimate: init='sliding' found no steady sliding state at the "
                             "log's first speed and ROP; use init='rest'")
        return m, y
    return _sliding_off_bottom(model, drive, w0, v0, hole_depth)


def _sliding_off_bottom(model, drive, w0, v0, hole_depth):
    """Steady rotation off bottom (or with the block still): Newton on (u, φ) for v̇ = ω̇ = 0
    at ω = w0, v = v0, the rock surface held."""
    m, y = place(model, hole_depth, 0.0)
    return m, _twist_newton(m, drive, y, jnp.asarray(w0, float), jnp.asarray(v0, float))


@eqx.filter_jit
def _twist_newton(m, drive, y, w0, v0):
    n = m.n
    y = y._replace(v=jnp.full(n, 1.0) * v0, w=jnp.full(n, 1.0) * w0)

    def resid(z):
        f = vector_field(0.0, y._replace(u=z[:n], phi=z[n:]), (m, drive))
        return jnp.concatenate([f.v * m.mass, f.w * m.inertia])

    def body(_, z):
        return z - jnp.linalg.solve(jax.jacfwd(resid)(z), resid(z))

    z = jax.lax.fori_loop(0, 30, body, jnp.concatenate([y.u, y.phi]))
    return y._replace(u=z[:n], phi=z[n:])


def _filter_fn(method, n_sub, h, alpha):
    """The jitted filter: (model, drive, x0, p0, q, r, z (K, 2), t (K,), beta, lam_max) ->
    per-sample records."""

    # x = (flattened State, hookload bias [N], log of the friction scale); both extra states
    # are random walks (``Noise.bias``, ``Noise.friction``); the log keeps the scale positive
    def step_chain(model, drive, x, t0, unravel):
        mf = friction_scaled(model, jnp.exp(x[-1]))

        def body(c, j):
            xx, e = c
            y1, err = semi_implicit_step(mf, drive, t0 + j * h, t0 + (j + 1) * h, unravel(xx))
            return (ravel_pytree(y1)[0], jnp.maximum(e, err)), None

        (x1, e), _ = jax.lax.scan(body, (x[:-2], jnp.zeros(())), jnp.arange(n_sub))
        return jnp.concatenate([x1, x[-2:]]), e

    def outputs(model, drive, x, t, unravel):
        ch = surface_channels(t, unravel(x[:-2]),
                              (friction_scaled(model, jnp.exp(x[-1])), drive))
        return jnp.stack([ch["bit_speed"], ch["wob"], ch["tob"], ch["doc"],
                          ch["hookload"] + x[-2], ch["surface_torque"], x[-2],
                          jnp.exp(x[-1])])

    def run(model, drive, x0, p0, q, r, z, t, beta, lam_max, unravel_like):
        unravel = ravel_pytree(unravel_like)[1]
        n = x0.size

        def meas(x, tt):
            return outputs(model, drive, x, tt, unravel)[4:6]

        def update(x, p, zk, tk):
            valid = jnp.isfinite(zk)
            if method == "ekf":
                zp = meas(x, tk)
                hm = jax.jacfwd(meas)(x, tk)
                hm = jnp.where(valid[:, None], hm, 0.0)
                s = hm @ p @ hm.T + jnp.diag(r)
                pxz = p @ hm.T
            else:
                xs = _sigma(x, p, alpha)
                zs = jax.vmap(meas, (0, None))(xs, tk)
                wm, wc = _weights(n, alpha)
                zp = wm @ zs
                dz = jnp.where(valid[None, :], zs - zp, 0.0)
                dx = xs - x
                s = (dz.T * wc) @ dz + jnp.diag(r)
                pxz = (dx.T * wc) @ dz
            nu = jnp.where(valid, zk - zp, 0.0)
            s = 0.5 * (s + s.T)
            kg = jnp.linalg.solve(s, pxz.T).T
            kg = jnp.where(valid[None, :], kg, 0.0)
            x1 = x + kg @ nu
            if method == "ekf":
                ikh = jnp.eye(n) - kg @ hm
                p1 = ikh @ p @ ikh.T + (kg * r) @ kg.T
            else:
                p1 = p - kg @ s @ kg.T
            p1 = 0.5 * (p1 + p1.T)
            dof = jnp.maximum(jnp.sum(valid), 1)
            nis = jnp.where(jnp.any(valid), nu @ jnp.linalg.solve(s, nu) / dof, jnp.nan)
            return x1, p1, nis

        def predict(x, p, t0, t1, lam):
            if method == "ekf":
                basis = jnp.eye(n)

                def push(v):
                    return jax.jvp(lambda xx: step_chain(model, drive, xx, t0, unravel), (x,),
                                   (v,), has_aux=True)

                x1, cols, e = jax.vmap(push, out_axes=(None, 1, None))(basis)
                p1 = cols @ p @ cols.T
            else:
                xs = _sigma(x, p, alpha)
                x1s, es = jax.vmap(lambda xx: step_chain(model, drive, xx, t0, unravel))(xs)
                wm, wc = _weights(n, alpha)
                x1 = wm @ x1s
                d = x1s - x1
                p1 = (d.T * wc) @ d
                e = jnp.max(es)
            p1 = p1 + lam * q * (t1 - t0)
            return x1, 0.5 * (p1 + p1.T), e

        def record(x, p, tk):
            # the outputs' spread through the unscented points for both filters: the bit
            # torque's sign law is a step at zero speed, whose linearisation would give a stuck
            # bit an unbounded TOB band; the points give the spread the law allows (±k_TQ d).
            # The EKF reports the outputs at its point estimate, the UKF their mean.
            xs = _sigma(x, p, alpha)
            gs = jax.vmap(lambda xx: outputs(model, drive, xx, tk, unravel))(xs)
            wm, wc = _weights(n, alpha)
            centre = wm @ gs
            var = wc @ (gs - centre) ** 2
            mean = outputs(model, drive, x, tk, unravel) if method == "ekf" else centre
            return mean, jnp.sqrt(jnp.maximum(var, 0.0))

        x, p, nis0 = update(x0, p0, z[0], t[0])
        lam0 = jnp.ones(())
        m0, s0 = record(x, p, t[0])

        def body(c, k):
            x, p, ew, fail = c
            lam = jnp.clip(ew, 1.0, lam_max)
            xp, pp, e = predict(x, p, t[k - 1], t[k], lam)
            bad = ~jnp.isfinite(e) | ~jnp.all(jnp.isfinite(xp))
            xp = jnp.where(bad, x, xp)
            pp = jnp.where(bad, p, pp)
            x1, p1, nis = update(xp, pp, z[k], t[k])
            ew1 = jnp.where(jnp.isfinite(nis), (1 - beta) * ew + beta * nis, ew)
            mean, std = record(x1, p1, t[k])
            return (x1, p1, ew1, fail + (e > 1.0).astype(int)), (mean, std, nis, lam)

        (_, _, _, fail), (means, stds, nis, lams) = jax.lax.scan(
            body, (x, p, jnp.ones(()), jnp.zeros((), int)), jnp.arange(1, t.size))
        means = jnp.concatenate([m0[None], means])
        stds = jnp.concatenate([s0[None], stds])
        nis = jnp.concatenate([jnp.reshape(nis0, (1,)), nis])
        lams = jnp.concatenate([jnp.reshape(lam0, (1,)), lams])
        return means, stds, nis, lams, fail

    return jax.jit(run)


def _weights(n, alpha):
    """Unscented weights (mean, covariance) for 2n + 1 points with κ = 0, β = 2: α = 1 gives
    the cubature rule (centre weight 0)."""
    lam = alpha * alpha * n - n
    wm = jnp.full(2 * n + 1, 1.0 / (2 * (n + lam)))
    wc = wm
    wm = wm.at[0].set(lam / (n + lam))
    wc = wc.at[0].set(lam / (n + lam) + (1 - alpha * alpha + 2.0))
    return wm, wc


def _sigma(x, p, alpha):
    n = x.size
    lam = alpha * alpha * n - n
    jitter = 1e-18 * (jnp.trace(p) / n + 1.0)
    c = jnp.linalg.cholesky(p + jitter * jnp.eye(n))
    d = jnp.sqrt(n + lam) * c.T
    return jnp.concatenate([x[None], x + d, x - d])


_FILTERS: dict = {}


def _compiled(method, n_sub, h, alpha, args):
    """The filter compiled for these arguments' structure and shapes (kept per process, so a
    second log of the same length and model shape costs no compilation)."""
    leaves, tree = jax.tree_util.tree_flatten(args)
    sig = (method, n_sub, float(h), float(alpha), tree,
           tuple((jnp.shape(a), jnp.result_type(a)) for a in leaves))
    if sig not in _FILTERS:
        _FILTERS[sig] = _filter_fn(method, n_sub, h, alpha).lower(*args).compile()
    return _FILTERS[sig]


def estimate(model: Model, log: SurfaceLog, *, method="ekf", dt=0.01, noise: Noise = Noise(),
             hole_depth=None, wob0=None, init="rest", adapt=True, adapt_time=10.0,
             max_inflation=1e4, stuck_threshold=0.5, severity_window=20.0, block_smooth=2.0,
             alpha=1.0, rate=None, friction=True, speed_smooth=None) -> Estimate:
    """Run the virtual sensor over ``log`` (:class:`SurfaceLog`, or a DataFrame read with
    :meth:`SurfaceLog.from_frame`) with ``model`` built with its bit at the bit depth of the
    log's first sample (``build_model(..., bit_depth=...)``; ``hole_depth`` [m MD] and ``wob0``
    [N] as in :func:`jaxdrill.place`).

    ``method`` "ekf" (default) or "ukf"; ``dt`` [s] the simulator step (the log's spacing is
    cut into whole steps); ``noise`` (:class:`Noise`); ``adapt``: covariance matching with a
    time constant ``adapt_time`` [s] (module docstring); ``stuck_threshold`` [rad/s];
    ``severity_window`` [s]; ``block_smooth`` [s] the smoothing window of the block velocity
    and ``speed_smooth`` [s] of the top-drive speed (default none);
    ``rate`` [Hz] resample the log first (default: its median spacing); ``friction=False``
    holds the friction scale at 1 (no friction state: a mis-calibration then shows only as
    inflated process noise)."""
    if method not in ("ukf", "ekf"):
        raise ValueError(f"estimate: method must be 'ukf' or 'ekf' (got {method!r})")
    if not dt > 0:
        raise ValueError("estimate: dt must be > 0 [s]")
    if model.motor is not None or model.surface_cells != 1:
        raise ValueError("estimate: models with a mud motor or rock-surface cells are not "
                         "supported yet (build the model without motor= and surface_cells)")
    if not isinstance(log, SurfaceLog):
        log = SurfaceLog.from_frame(log)
    if not friction:
        noise = dataclasses.replace(noise, friction=0.0, p0_friction=0.0)
    log = uniform(log, rate)
    t = log.t - log.t[0]
    n_sub = max(1, int(round(log.dt / dt)))
    h = log.dt / n_sub
    drive = drive_of(SurfaceLog(t, log.channels), block_smooth, speed_smooth)
    model, y0 = _initial(model, SurfaceLog(t, log.channels), drive, init, hole_depth, wob0)
    x0 = jnp.concatenate([ravel_pytree(y0)[0], jnp.zeros(2)])  # + bias, log friction scale
    n_el = model.n
    z = np.stack([log.channels["hookload"], log.channels["surface_torque"]], axis=1)
    r_hl = noise.hookload if noise.hookload is not None else max(
        noise.floor_hookload, np.nan_to_num(noise_floor(z[:, 0], log.dt)))
    r_tq = noise.torque if noise.torque is not None else max(
        noise.floor_torque, np.nan_to_num(noise_floor(z[:, 1], log.dt)))
    nz = dataclasses.replace(noise, hookload=float(r_hl), torque=float(r_tq))
    q = jnp.concatenate([_diag_of(y0, n_el, noise.displacement**2, noise.twist**2,
                                  noise.velocity**2, noise.speed**2, noise.surface**2),
                         jnp.array([noise.bias**2, noise.friction**2])])
    p0 = jnp.concatenate([_diag_of(y0, n_el, noise.p0_displacement**2, noise.p0_twist**2,
                                   noise.p0_velocity**2, noise.p0_speed**2,
                                   noise.p0_surface**2),
                          jnp.array([noise.p0_bias**2, noise.p0_friction**2])])
    beta = min(1.0, log.dt / adapt_time) if adapt else 0.0
    args = (model, drive, x0, jnp.diag(p0), jnp.diag(q), jnp.array([r_hl**2, r_tq**2]),
            jnp.asarray(z), jnp.asarray(t), jnp.asarray(beta),
            jnp.asarray(max_inflation if adapt else 1.0), y0)
    t0 = time.perf_counter()
    compiled = _compiled(method, n_sub, h, alpha, args)
    t1, c1 = time.perf_counter(), time.process_time()
    means, stds, nis, lams, fail = jax.block_until_ready(compiled(*args))
    t2, c2 = time.perf_counter(), time.process_time()
    means, stds = np.asarray(means), np.asarray(stds)
    if not np.all(np.isfinite(means)):
        raise FloatingPointError("estimate: the filter diverged (non-finite estimate); check "
                                 "the log's units and the initial state (bit depth, WOB)")
    names = OUTPUTS + ("hookload", "surface_torque", "hookload_bias", "friction_scale")
    mean = {k: means[:, i] for i, k in enumerate(names)}
    std = {k: stds[:, i] for i, k in enumerate(names)}
    p_stuck = _p_inside(mean["bit_speed"], std["bit_speed"], stuck_threshold)
    sev, lo, hi = _severity(t, mean["bit_speed"], std["bit_speed"], severity_window)
    lams = np.asarray(lams)
    nis = np.asarray(nis)
    msg = _message(nis, lams, adapt, float(mean["friction_scale"][-1]),
                   float(std["friction_scale"][-1]))
    return Estimate(t=log.t, mean=mean, std=std, p_stuck=p_stuck,
                    stuck=np.abs(mean["bit_speed"]) < stuck_threshold,
                    severity=sev, severity_low=lo, severity_high=hi, nis=nis, inflation=lams,
                    method=method, message=msg, stuck_threshold=float(stuck_threshold),
                    compile_s=t1 - t0, run_s=t2 - t1, run_cpu_s=c2 - c1,
                    log_duration_s=float(t[-1]),
                    n_elements=n_el, dt=float(h), failed_steps=int(fail), noise=nz,
                    truth=dict(log.truth),
                    measured={k: log.channels[k] for k in MEASURED})


def _p_inside(m, s, thr):
    """P(|X| < thr) for X ~ N(m, s²)."""
    from scipy.special import ndtr

    s = np.maximum(s, 1e-12)
    return ndtr((thr - m) / s) - ndtr((-thr - m) / s)


def _severity(t, w, s, window):
    """Trailing-window severity (max − min)/(2 mean) of the estimated bit speed, and the
    range the 95 % bands allow (lower: the bands' inner envelope, upper: the outer)."""
    import pandas as pd

    dt = float(np.median(np.diff(t)))
    k = max(2, int(round(window / dt)))
    lo_b, hi_b = w - Z95 * s, w + Z95 * s
    roll = lambda a, f: getattr(pd.Series(a).rolling(k, min_periods=k), f)().to_numpy()  # noqa
    mean = roll(w, "mean")
    mean = np.where(np.abs(mean) > 1e-6, mean, np.nan)
    sev = (roll(w, "max") - roll(w, "min")) / (2 * mean)
    hi = (roll(hi_b, "max") - roll(lo_b, "min")) / (2 * mean)
    lo = np.maximum(0.0, (roll(lo_b, "max") - roll(hi_b, "min")) / (2 * mean))
    return sev, lo, hi


def _message(nis, lams, adapt, f_end, f_std_end):
    """Consistency verdict: the innovations (NIS), the process-noise inflation λ and the drift
    of the friction scale from the model's value."""
    mean_nis = float(np.nanmean(nis))
    med = float(np.median(lams))
    parts = []
    if abs(f_end - 1.0) > max(3.0 * f_std_end, 0.05):
        parts.append(f"friction {100 * (f_end - 1):+.0f} % off the model's (scale {f_end:.3f}"
                     f" ± {f_std_end:.3f}): the model looks mis-calibrated or the hole has "
                     "changed; the bands carry the friction uncertainty")
    if (adapt and med > 1.5) or mean_nis > 1.5:
        parts.append(f"the data disagree with the model beyond its noise (mean NIS per "
                     f"channel {mean_nis:.2f}, 1 expected)"
                     + (f"; process noise inflated x{med:.1f} (median), "
                        f"x{float(np.max(lams)):.1f} (max): the bands are widened accordingly"
                        if adapt else "; adaptation off: the bands are too narrow"))
    if parts:
        return "MODEL MISMATCH: " + "; ".join(parts) + ". Recalibrate (jaxdrill calibrate)."
    return (f"consistent: mean NIS per channel {mean_nis:.2f} (1 expected), inflation "
            f"x{med:.2f} (median), friction scale {f_end:.3f} ± {f_std_end:.3f}")


# -- calibration results ------------------------------------------------------------------------
def apply_calibration(model: Model, path_or_dict) -> tuple[Model, dict]:
    """``model`` with the parameters of a ``jaxdrill calibrate`` result (its ``result.json``:
    ``names`` and ``value`` lists, optional ``std``; or a {"parameters": {name: value}}
    table) written in, by the calibration package's own name map
    (``calibration.params.ParamSet``). Returns (model, {name: (value, std or None)})."""
    import json

    d = path_or_dict
    if not isinstance(d, dict):
        with open(d) as fh:
            d = json.load(fh)
    if "names" in d and ("value" in d or "x" in d):
        names = list(d["names"])
        vals = list(d.get("value", d.get("x")))
        stds = list(d.get("std") or [None] * len(names))
    elif "parameters" in d and isinstance(d["parameters"], dict):
        names = list(d["parameters"])
        vals = [d["parameters"][k] for k in names]
        stds = [None] * len(names)
    else:
        raise ValueError("calibration result: expected 'names' and 'value' lists (the "
                         "result.json of jaxdrill calibrate) or a 'parameters' table; got keys "
                         f"{sorted(d)}")
    if len(vals) != len(names):
        raise ValueError("calibration result: 'names' and 'value' differ in length")
    try:
        from calibration.params import ParamSet
    except ImportError as e:  # the calibration package is not installed
        raise ValueError("calibration result: applying it needs the calibration package "
                         f"(calibration.params): {e}") from None
    ps = ParamSet(names, model)
    model = ps.apply(model, np.asarray(vals, float))
    return model, {k: (float(v), None if s is None else float(s))
                   for k, v, s in zip(names, vals, stds)}




def log_from_result(res, noise=None, seed=0, rate=None) -> SurfaceLog:
    """A synthetic :class:`SurfaceLog` from a simulation :class:`jaxdrill.Result`: the surface
    channels with white Gaussian noise of std ``noise`` {channel: std (SI)} (default: 2 kN
    hookload, 200 N m torque, 0.02 rad/s top-drive speed, 1 mm block position) drawn from
    ``seed``, and the downhole channels as the truth; ``rate`` [Hz] decimates the result."""
    noise = {"hookload": 2e3, "surface_torque": 200.0, "top_drive_speed": 0.02,
             "block_position": 1e-3} | dict(noise or {})
    t = np.asarray(res.ts)
    step = 1 if rate is None else max(1, int(round(1.0 / (rate * float(np.median(np.diff(t)))))))
    rng = np.random.default_rng(seed)
    ch = {}
    for k in MEASURED + INPUTS:
        x = np.asarray(res.channels[k])[::step]
        ch[k] = x + noise.get(k, 0.0) * rng.standard_normal(x.shape)
    truth = {k: np.asarray(res.channels[k])[::step] for k in OUTPUTS}
    return SurfaceLog(t[::step], ch, truth)


# -- config file and report (``jaxdrill estimate CONFIG.toml``) -----------------------------------
def _config_fields():
    from .config import Field

    log = (Field("format", "str", "log format", "jaxdrill",
                 choices=("jaxdrill", "dsats", "csv", "las")),
           Field("path", "str", "log file, relative to the config"),
           Field("map", "str", "csv: channel map, calibration.csvlog.parse_map syntax"),
           Field("header", "bool", "csv: the file has a header row", True),
           Field("block_up", "bool", "the log's block position is a height (up positive)",
                 True),
           Field("start", "time", "first log time used [log clock]"),
           Field("end", "time", "last log time used [log clock]"),
           Field("rate", "frequency", "resample to this rate"))
    start = (Field("bit_depth", "length", "bit depth at the first sample (default: the "
                   "scenario's)", check=">0"),
             Field("hole_depth", "length", "hole depth at the first sample (default: the bit "
                   "depth: on bottom)", check=">0"),
             Field("wob0", "force", "WOB at the first sample (init = rest)", 0.0, ">=0"),
             Field("init", "str", "rest or sliding", "rest", choices=("rest", "sliding")))
    est = (Field("method", "str", "ekf or ukf", "ekf", choices=("ekf", "ukf")),
           Field("dt", "time", "simulator step", 0.01, ">0"),
           Field("element_length", "length", "re-cut the string for the estimator", None,
                 ">0"),
           Field("stuck_threshold", "angular_velocity", "stuck when |bit speed| below",
                 0.5, ">0"),
           Field("severity_window", "time", "trailing window of the severity", 20.0, ">0"),
           Field("block_smooth", "time", "smoothing window of the block velocity", 2.0, ">0"),
           Field("speed_smooth", "time", "smoothing window of the top-drive speed", None,
                 ">0"),
           Field("adapt", "bool", "covariance matching", True),
           Field("friction", "bool", "estimate a friction scale", True),
           Field("adapt_time", "time", "time constant of the covariance matching", 10.0,
                 ">0"))
    noise = tuple(Field(f.name, "number", "SI value (see jaxdrill.estimate.Noise)", None,
                        ">=0") for f in dataclasses.fields(Noise))
    return log, start, est, noise


def load_config(path):
    """(model, SurfaceLog, options dict) from a ``jaxdrill estimate`` TOML file."""
    from pathlib import Path

    from .config import ConfigError, check_sections, parse_table, read_toml
    from .scenario import load_scenario

    path = Path(path)
    data = read_toml(path, "estimate config")
    check_sections(data, ("scenario", "calibration", "log", "start", "estimator", "report"))
    base = path.parent
    if "scenario" not in data:
        raise ConfigError(f"{path}: scenario: missing; give scenario = \"SCENARIO.toml\" (the "
                          "string, well, friction and rock of the model)")
    lf, sf, ef, nf = _config_fields()
    lc = parse_table(data.get("log", {}), lf, "log")
    st = parse_table(data.get("start", {}), sf, "start")
    ec = parse_table(data.get("estimator", {}), ef, "estimator", subtables=("noise",))
    nc = parse_table(data.get("estimator", {}).get("noise", {}), nf, "estimator.noise")
    if lc["path"] is None:
        raise ConfigError("log.path: missing; give the log file (relative to the config)")
    sc = load_scenario(base / data["scenario"])
    string = sc.string
    if ec["element_length"] is not None:
        string = dataclasses.replace(string, components=tuple(
            dataclasses.replace(c, n_elements=None) for c in string.components))
    log = read_log(base / lc["path"], lc)
    bit0 = st["bit_depth"] or float(sc.model.nominal_bit_depth)
    model = _rebuild(sc, string, bit0, ec["element_length"])
    calib = {}
    noise_kw = {k: v for k, v in nc.items() if v is not None}
    if "calibration" in data:
        model, calib = apply_calibration(model, base / data["calibration"])
        rel = [s / v for k, (v, s) in calib.items() if k.startswith("mu") and s and v]
        if rel and "p0_friction" not in noise_kw:
            noise_kw["p0_friction"] = float(max(max(rel), 0.02))
    opts = dict(friction=ec["friction"], method=ec["method"], dt=ec["dt"], noise=Noise(**noise_kw),
                hole_depth=st["hole_depth"], wob0=st["wob0"], init=st["init"],
                adapt=ec["adapt"], adapt_time=ec["adapt_time"],
                stuck_threshold=ec["stuck_threshold"], severity_window=ec["severity_window"],
                block_smooth=ec["block_smooth"], speed_smooth=ec["speed_smooth"],
                rate=lc["rate"])
    rep = data.get("report", {})
    meta = {"scenario": sc.name, "config": str(path), "calibration": calib,
            "bit_depth0_m": bit0, "out": str(base / rep.get("out", "out/estimate")),
            "title": rep.get("title", f"virtual sensor: {sc.name}")}
    return model, log, opts, meta


def _rebuild(sc, string, bit_depth, element_length):
    """The scenario's model with the bit at ``bit_depth`` (the string top moved down the hole:
    only ``md_top0`` changes) and, with ``element_length``, re-cut; rock, friction and damping
    as the scenario built them (damping totals kept)."""
    m0 = sc.model
    if element_length is not None:
        from .model import build_model

        m = build_model(string, sc.well, element_length=element_length,
                        k_wob=1.0, k_tq=1.0, rayleigh_beta=float(m0.c_torsion[0]
                                                                 / m0.k_torsion[0]),
                        c_bh_total=float(np.sum(m0.c_bh_tangential)),
                        c_bh_axial_total=float(np.sum(m0.c_bh_axial)),
                        mu_s_cased=m0.mu_s_cased, mu_k_cased=m0.mu_k_cased,
                        mu_s_open=m0.mu_s_open, mu_k_open=m0.mu_k_open,
                        v_stribeck=m0.v_stribeck, v_reg=m0.v_reg, c_bit=m0.c_bit,
                        doc_width=m0.doc_width, omega_width=m0.omega_width,
                        block_weight=m0.block_weight)
        m0 = eqx.tree_at(lambda x: (x.formation_md, x.k_wob, x.k_tq, x.md_top0), m,
                         (m0.formation_md, m0.k_wob, m0.k_tq, m0.md_top0))
    if bit_depth < float(m0.string_length) - 1e-9:
        raise ValueError(f"start.bit_depth ({bit_depth:.1f} m) is shallower than the string "
                         f"({float(m0.string_length):.1f} m)")
    return eqx.tree_at(lambda x: x.md_top0, m0, jnp.asarray(bit_depth - m0.string_length))


def read_log(path, lc: dict) -> SurfaceLog:
    """A :class:`SurfaceLog` from a file: ``format`` "jaxdrill" (a ``jaxdrill simulate``
    result table: SI columns ``hookload_N`` ...; downhole columns are the truth), "dsats"
    (DSATS SampleData1.csv), "csv" (with a ``map``, ``calibration.csvlog`` syntax) or "las";
    the last three through the calibration package's readers (``block_up``: the block
    position is a height, converted to travel down positive). ``start`` / ``end`` [s] cut a
    window of the log's clock."""
    import pandas as pd

    fmt = lc.get("format", "jaxdrill")
    if fmt == "jaxdrill":
        df = pd.read_csv(path, index_col=0)
        log = SurfaceLog.from_frame(df)
        t, ch, truth = log.t, log.channels, log.truth
    else:
        try:
            if fmt == "dsats":
                from calibration.csvlog import DSATS_MAP, read_csv

                raw = read_csv(path, DSATS_MAP, header=False)
            elif fmt == "csv":
                from calibration.csvlog import parse_map, read_csv

                raw = read_csv(path, parse_map([s.strip() for s in (lc.get("map") or "")
                                                .split(",") if s.strip()]),
                               header=lc.get("header", True))
            else:
                from calibration.las import read_las

                raw = read_las(path)
        except ImportError as e:
            raise ValueError(f"log.format {fmt!r} needs the calibration package's readers: "
                             f"{e}") from None
        missing = [k for k in ("hookload", "torque", "rotary_speed", "block_position")
                   if k not in raw.channels]
        if missing:
            raise ValueError(f"log {path}: missing channel(s) {missing} (map them with "
                             "log.map)")
        t = raw.index
        h = raw.channels["block_position"]
        ok = np.isfinite(h)
        ref = h[ok][0] if ok.any() else 0.0
        travel = (ref - h) if lc.get("block_up", True) else (h - ref)
        ch = {"hookload": raw.channels["hookload"], "surface_torque": raw.channels["torque"],
              "top_drive_speed": raw.channels["rotary_speed"], "block_position": travel}
        truth = {}
    sel = np.ones(t.size, bool)
    if lc.get("start") is not None:
        sel &= t >= lc["start"]
    if lc.get("end") is not None:
        sel &= t <= lc["end"]
    if sel.sum() < 3:
        raise ValueError(f"log {path}: fewer than 3 samples in log.start..log.end")
    ch = {k: v[sel] for k, v in ch.items()}
    ch["block_position"] = ch["block_position"] - np.nanmean(ch["block_position"][:1])
    return SurfaceLog(t[sel], ch, {k: v[sel] for k, v in truth.items()})


def report(est: Estimate, out_dir, title="virtual sensor", meta=None, plots=True) -> dict:
    """Write ``estimate.csv`` (:meth:`Estimate.to_pandas`), ``summary.json`` and
    ``estimate.png`` into ``out_dir``; returns the summary."""
    import json
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    est.to_pandas().to_csv(out / "estimate.csv", float_format="%.6g")
    s = est.summary() | {"meta": meta or {}}
    files = [out / "estimate.csv", out / "summary.json"]
    if plots:
        from .plots import _plt, estimate_figure

        fig = estimate_figure(est, title=title)
        fig.savefig(out / "estimate.png", dpi=110)
        _plt().close(fig)
        files.append(out / "estimate.png")
    s["files"] = [str(f) for f in files]
    (out / "summary.json").write_text(json.dumps(s, indent=2, default=float))
    return s
