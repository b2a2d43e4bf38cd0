"""Dynamic calibration: fit model parameters to time-based surface (and downhole) logs.

Workflow. A :class:`Window` picks a stretch of a time :class:`calibration.channels.Log` (by time
or by rig state, :func:`windows_from_states`). :func:`prepare` turns each window into the
simulator's drive (measured block velocity and top-drive speed, ``jaxdrill.drive``), its start
(bit and hole depth, WOB) and the measured channels with their masks; all windows are padded to
one length and stacked, so that :class:`Problem` simulates them together with ``jax.vmap``
(shared parameters, window-specific starts). :func:`fit` minimises the robust loss of
:mod:`calibration.losses` over the parameters named in a :class:`calibration.params.ParamSet`.

Spin-up. The simulator starts from static equilibrium at rest (:func:`jaxdrill.place`), but a
window usually starts while rotating or moving. Each window's drive therefore begins with a
linear ramp of ``spinup`` seconds from rest to the drive's first sample; the loss ignores the
ramp. The block travels v₀ x spinup / 2 during the ramp, so the bit starts that much higher to be
at the logged depth when the window begins. Windows on bottom start with the bit loaded by
``wob0`` (the logged WOB at the start when present).

Optimisers: ``lm`` (Levenberg-Marquardt, Marquardt scaling and Nielsen's damping update, on the
Huber residuals; Jacobian by ``jax.jacfwd`` through ``diffrax.ForwardMode``, computed with each
trial point's residual in one pass so that an accepted step has it already), ``trf``
(``scipy.optimize.least_squares``' trust-region reflective method with the same eager
Jacobians; on the calibration benchmark's 20-parameter case it reached a lower loss than
``lm`` in fewer evaluations, 0.479624 in 26 against 0.480021 in 34,
experiments/benchmarks/optimisers.py), ``adam`` (optax
adam with an exponentially decaying step and early stopping; reverse-mode gradient),
``lbfgs`` (``scipy.optimize.minimize`` L-BFGS-B with the reverse-mode gradient: the choice for
many parameters). Several starts (``n_starts``) are run and
the lowest loss kept.

Priors. ``Problem(..., prior={name: (mean, sd)})`` adds a Gaussian prior on a parameter in
natural units: one residual row (x − mean)/sd per such parameter, after the data rows. The fit is
then the maximum a posteriori estimate. This is how to fit what surface channels cannot resolve
alone (friction per string section, or μ and borehole damping at one rpm): the data move the
combinations they see and the prior holds the rest near the engineer's estimate.

Uncertainty: Gauss-Newton covariance of the natural parameters at the optimum,
Cov = s² (Jᵀ J)⁻¹ with J the Jacobian of the (Huber-)scaled residuals and s² the robust
(1.4826 MAD)² of the used residuals (:func:`covariance`; ``Σ r²/(n - p)`` on request); with
priors, Cov = (Jᵀ J / s² + J_pᵀ J_p)⁻¹ (J_p: the prior rows).
Residuals of 1 Hz field data are autocorrelated; the covariance then understates the spread
(the report prints the lag-1 autocorrelation so the reader can judge; with white noise, as in
the synthetic tests, the 95 % intervals cover the truth at about the nominal rate:
experiments/calibration/RESULTS.md).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxdrill as jd
from calibration.channels import ChannelError, Log
from calibration.losses import ChannelSpec, clean_mask, huber_residual, robust_scale, shifted
from calibration.params import OUTPUT_OFFSETS, ConfigError, ParamSet
from calibration.uncertainty import gauss_newton_covariance
from jaxdrill.drive import Schedule

__all__ = ["Window", "WindowData", "Batch", "prepare", "stack", "Problem", "FitResult", "fit",
           "windows_from_states", "residual_stats", "covariance", "synthetic_log",
           "SCALE_FLOOR"]

# smallest residual scale per measured channel [SI]: sensor resolution
SCALE_FLOOR = {"hookload": 2e3, "torque": 50.0, "bit_rpm": 0.05, "downhole_rpm": 0.05,
               "bit_speed": 0.05, "wob": 2e3}


@dataclass
class Window:
    """A stretch ``[t0, t1]`` [s, log index] of a time log. ``bit_depth`` / ``hole_depth``
    [m MD] at t0 override the log's channels; ``on_bottom`` starts the bit loaded with
    ``wob0`` [N] (None: the logged WOB at t0, else 0)."""

    t0: float
    t1: float
    name: str = ""
    state: str = ""
    bit_depth: float | None = None
    hole_depth: float | None = None
    on_bottom: bool = False
    wob0: float | None = None


@dataclass
class WindowData:
    """One prepared window (numpy, SI, simulation time: 0 = start of the spin-up)."""

    window: Window
    t_log: np.ndarray  # log index of the samples [s]
    ts: np.ndarray  # simulation time of the samples [s]
    drive_t: np.ndarray
    drive_v: np.ndarray  # block velocity [m/s, down +]
    drive_w: np.ndarray  # top-drive speed [rad/s]
    meas: np.ndarray  # (n_channels, n) NaN where null
    mask: np.ndarray  # (n_channels, n) bool
    counts: list[dict]
    scale: np.ndarray  # (n_channels,)
    bit0: float  # bit depth at simulation t = 0 [m]
    hole0: float
    wob0: float
    filled_drive: int  # drive samples filled by interpolation (nulls)


class Batch(eqx.Module):
    """All windows stacked (leading axis = window) and padded to one length."""

    ts: jnp.ndarray  # (W, n)
    drive: jd.Drive  # leaves (W, k)
    meas: jnp.ndarray  # (W, C, n), 0 where masked
    mask: jnp.ndarray  # (W, C, n) float
    scale: jnp.ndarray  # (W, C)
    bit0: jnp.ndarray  # (W,)
    hole0: jnp.ndarray
    wob0: jnp.ndarray


def _fill(t, x):
    ok = np.isfinite(x)
    if not ok.any():
        return None, int(x.size)
    return np.interp(t, t[ok], x[ok]), int((~ok).sum())


def _at(log: Log, name, t0):
    if name not in log:
        return None
    x = log[name]
    ok = np.isfinite(x)
    if not ok.any():
        return None
    return float(np.interp(t0, log.index[ok], x[ok]))


def prepare(log: Log, windows, channels, *, spinup: float = 20.0, block_up: bool = True,
            block_smooth: int = 1, drive_mode: str = "speed") -> list[WindowData]:
    """Prepare windows of ``log`` for fitting ``channels`` (list of :class:`ChannelSpec`).

    ``block_up``: the log's ``block_position`` is a height (up positive), as rig block height
    is; the drive's velocity is down positive. A ``block_velocity`` channel [m/s, down
    positive], when the log has one, is used instead of differentiating the height.
    ``block_smooth`` [samples] is a moving average of the block position before
    differentiation (for quantised block height; it blurs accelerations, so 1 = none by
    default). Errors
    (:class:`ConfigError`, :class:`calibration.channels.ChannelError`) name the window and the
    channel.
    """
    if log.index_kind != "time":
        raise ConfigError("dynamic calibration needs a time-indexed log")
    if drive_mode != "speed":
        raise ConfigError("drive_mode: only 'speed' (measured top-drive speed drives the "
                          "string) is implemented; a torque-controlled top drive is not")
    windows = list(windows)
    if not windows:
        raise ConfigError("no windows to fit: give [[window]] entries or a rig-state rule")
    channels = list(channels)
    if not channels:
        raise ConfigError("no channels to fit: give at least one [[channel]] (hookload, "
                          "torque, bit_rpm)")
    from calibration.losses import SIM_CHANNEL

    for c in channels:
        if c.name not in SIM_CHANNEL:
            raise ConfigError(f"channel {c.name!r} cannot be simulated; choose from "
                              f"{sorted(SIM_CHANNEL)}")
    log.require("block_position", "rotary_speed", *[c.name for c in channels])
    lo, hi = float(log.index[0]), float(log.index[-1])
    out = []
    for k, w in enumerate(windows):
        label = f"window {w.name or k!r}"
        if not (w.t1 > w.t0):
            raise ConfigError(f"{label}: end ({w.t1}) must be after start ({w.t0})")
        if w.t0 < lo or w.t1 > hi:
            raise ConfigError(f"{label}: [{w.t0}, {w.t1}] s lies outside the log "
                              f"[{lo:.1f}, {hi:.1f}] s")
        sel = (log.index >= w.t0) & (log.index <= w.t1)
        t = log.index[sel]
        if t.size < 5:
            raise ConfigError(f"{label}: only {t.size} samples in [{w.t0}, {w.t1}] s")
        x, nx = _fill(t, log["block_position"][sel])
        rpm, nr = _fill(t, log["rotary_speed"][sel])
        if x is None or rpm is None:
            raise ChannelError(f"{label}: block_position or rotary_speed is null throughout")
        if block_smooth > 1:
            pad = np.pad(x, (block_smooth // 2, block_smooth - 1 - block_smooth // 2),
                         mode="edge")
            x = np.convolve(pad, np.ones(block_smooth) / block_smooth, mode="valid")
        v = np.gradient(x, t) * (-1.0 if block_up else 1.0)
        if "block_velocity" in log:  # a logged block speed (down positive) beats d(height)/dt
            vl, _ = _fill(t, log["block_velocity"][sel])
            v = v if vl is None else vl
        # spin-up: from rest at simulation t = 0 to the first sample at t = spinup
        ts = t - t[0] + spinup
        if spinup > 0:
            dt_ = np.concatenate([[0.0], ts])
            dv = np.concatenate([[0.0], v])
            dw = np.concatenate([[0.0], rpm])
        else:
            dt_, dv, dw = ts, v, rpm
        travel = 0.5 * v[0] * spinup
        bd = w.bit_depth if w.bit_depth is not None else _at(log, "bit_depth", w.t0)
        if bd is None:
            raise ChannelError(f"{label}: no bit depth: the log has no bit_depth channel; give "
                               "bit_depth_m for the window (or a reference depth in [log])")
        hd = w.hole_depth if w.hole_depth is not None else _at(log, "hole_depth", w.t0)
        bit0 = bd - travel
        if w.on_bottom:
            hd = bit0
            wob0 = w.wob0 if w.wob0 is not None else (_at(log, "wob", w.t0) or 0.0)
        else:
            hd = max(hd if hd is not None else bd + 50.0, bd + 1.0, bit0 + 1.0)
            wob0 = 0.0
        meas, mask, counts, scale = [], [], [], []
        for c in channels:
            y = np.array(log[c.name][sel], float)
            m, cnt = clean_mask(t, y, c)
            meas.append(y)
            mask.append(m)
            counts.append(cnt)
            if cnt["used"] < 3:
                raise ChannelError(f"{label}: channel {c.name!r} has {cnt['used']} usable "
                                   f"samples of {cnt['n']} (nulls {cnt['null']})")
            scale.append(c.scale if c.scale is not None
                         else robust_scale(y, m, SCALE_FLOOR.get(c.name, 1e-9)))
        out.append(WindowData(w, t, ts, dt_, dv, dw, np.array(meas), np.array(mask), counts,
                              np.array(scale, float), float(bit0), float(hd), float(wob0),
                              nx + nr))
    return out


def stack(wins: list[WindowData]) -> tuple[Batch, float]:
    """Pad and stack prepared windows; returns the batch and the common end time [s]."""
    n = max(w.ts.size for w in wins)
    k = max(w.drive_t.size for w in wins)
    t_end = max(float(w.ts[-1]) for w in wins)
    ts, dt_, dv, dw, meas, mask = [], [], [], [], [], []
    for w in wins:
        p = n - w.ts.size
        pad_t = np.linspace(w.ts[-1], t_end, p + 2)[1:-1] if p else np.zeros(0)
        if p and t_end == w.ts[-1]:
            pad_t = np.full(p, t_end)
        ts.append(np.concatenate([w.ts, pad_t]))
        q = k - w.drive_t.size
        kt = np.concatenate([w.drive_t, w.drive_t[-1] + 1e-3 * np.arange(1, q + 1)])
        dt_.append(kt)
        dv.append(np.concatenate([w.drive_v, np.full(q, w.drive_v[-1])]))
        dw.append(np.concatenate([w.drive_w, np.full(q, w.drive_w[-1])]))
        mm = np.concatenate([w.mask, np.zeros((w.mask.shape[0], p), bool)], axis=1)
        yy = np.concatenate([np.nan_to_num(np.where(w.mask, w.meas, 0.0)),
                             np.zeros((w.meas.shape[0], p))], axis=1)
        meas.append(yy)
        mask.append(mm)
    # stack per-window drives leaf by leaf (tree_map skips the 1-D check of Schedule)
    drives = [jd.Drive(Schedule(a, b), Schedule(a, c)) for a, b, c in zip(dt_, dv, dw)]
    drive = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *drives)
    b = Batch(ts=jnp.asarray(np.array(ts)), drive=drive, meas=jnp.asarray(np.array(meas)),
              mask=jnp.asarray(np.array(mask), dtype=float),
              scale=jnp.asarray(np.array([w.scale for w in wins])),
              bit0=jnp.asarray([w.bit0 for w in wins]), hole0=jnp.asarray([w.hole0 for w in wins]),
              wob0=jnp.asarray([w.wob0 for w in wins]))
    return b, t_end


def place_traced(model: jd.Model, hole_depth, wob):
    """:func:`jaxdrill.place` with ``wob`` [N] and ``hole_depth`` traced (vmapped over windows);
    a hole depth above the bit is taken as the bit depth."""
    bit0 = model.md_top0 + model.string_length
    return jd.place(model, jnp.maximum(hole_depth, bit0), wob)


_JIT: dict = {}  # compiled residual / Jacobian / gradient, shared by problems of one shape


class Problem:
    """The residual, loss, Jacobian and gradient of one calibration problem.

    ``model`` is the (unplaced) base model; each window places it at its own start depth.
    ``dt`` [s] is the simulator step. ``residual(z)``, ``jacobian(z)`` (forward mode),
    ``loss(z)``, ``value_and_grad(z)`` (reverse mode) take the free parameter vector. The
    jitted functions take the model and the data as arguments and are cached by the problem's
    structure, so problems that differ only in data or parameter values compile once.
    """

    def __init__(self, model: jd.Model, pset: ParamSet, wins: list[WindowData],
                 channels: list[ChannelSpec], dt: float = 1e-2, prior: dict | None = None):
        self.model, self.pset, self.wins, self.channels = model, pset, wins, list(channels)
        self.batch, self.t_end = stack(wins)
        self.dt = float(dt)
        self.n_used = int(np.asarray(self.batch.mask).sum())
        self.n_data = int(np.asarray(self.batch.mask).size)  # data rows of the residual
        self.prior = _check_prior(prior, pset)
        if self.n_used + len(self.prior) <= pset.p:
            raise ConfigError(f"{self.n_used} usable samples cannot determine {pset.p} "
                              "parameters")
        idx = tuple(pset.names.index(nm) for nm in self.prior)
        self._pr = (jnp.asarray([m for m, _ in self.prior.values()], float),
                    jnp.asarray([1.0 / s for _, s in self.prior.values()], float))
        self.n_fev = self.n_jev = self.n_gev = 0
        key = (pset.signature(), tuple((c.sim, c.shift, c.weight, c.huber) for c in channels),
               self.dt, self.t_end, idx)
        if key not in _JIT:
            _JIT[key] = _compile(pset, self.channels, self.dt, self.t_end, idx)
        self._f = _JIT[key]

    def _z(self, z):
        return jnp.asarray(z, float)

    def residual(self, z) -> np.ndarray:
        self.n_fev += 1
        r, _ = self._f["res"](self._z(z), self.model, self.batch, self._pr)
        return np.asarray(r)

    def jacobian(self, z) -> np.ndarray:
        """Forward-mode Jacobian: the pass of :meth:`residual_and_jacobian` (one compiled
        function for both; the residual rides along at no extra cost)."""
        return self.residual_and_jacobian(z)[1]

    def residual_and_jacobian(self, z) -> tuple[np.ndarray, np.ndarray]:
        """Residual and forward-mode Jacobian from one ``jacfwd`` pass (the primal is shared
        by the tangents: cheaper than :meth:`residual` then :meth:`jacobian`)."""
        self.n_jev += 1
        J, r = self._f["res_jac"](self._z(z), self.model, self.batch, self._pr)
        return np.asarray(r), np.asarray(J)

    def loss(self, z) -> float:
        r = self.residual(z)
        return float(0.5 * np.sum(r**2) / self.n_used)

    def value_and_grad(self, z):
        self.n_gev += 1
        v, g = self._f["vg"](self._z(z), self.model, self.batch, self._pr, self.n_used)
        return float(v), np.asarray(g)

    def simulate(self, x) -> dict:
        """Simulated channels (numpy, (W, n)) at natural parameters ``x``."""
        _, (ch, ok) = self._f["res"](jnp.asarray(self.pset.to_free(x)), self.model, self.batch,
                                     self._pr)
        return {k: np.asarray(v) for k, v in ch.items()} | {"ok": np.asarray(ok)}


def _check_prior(prior, pset: ParamSet) -> dict:
    """{name: (mean, sd)} in natural units, checked against the fitted names and bounds."""
    out = {}
    for nm, v in dict(prior or {}).items():
        if nm not in pset.names:
            raise ConfigError(f"prior given for {nm!r}, which is not fitted ({pset.names})")
        try:
            mean, sd = (float(a) for a in v)
        except (TypeError, ValueError):
            raise ConfigError(f"prior of {nm!r} must be [mean, sd] (natural units), "
                              f"got {v!r}") from None
        i = pset.names.index(nm)
        if not (np.isfinite(mean) and np.isfinite(sd) and sd > 0):
            raise ConfigError(f"prior of {nm!r}: mean and sd must be finite and sd > 0, "
                              f"got [{mean}, {sd}]")
        if not pset.lo[i] <= mean <= pset.hi[i]:
            raise ConfigError(f"prior mean of {nm!r} ({mean}) outside its bounds "
                              f"[{pset.lo[i]}, {pset.hi[i]}]")
        out[nm] = (mean, sd)
    return out


def _compile(pset: ParamSet, channels, dt, t_end, prior_idx=()) -> dict:
    sim_names = [c.sim for c in channels]
    saved = tuple(sorted(set(sim_names)))  # save only what is compared (tangents cost)
    weights = jnp.asarray([math.sqrt(c.weight) for c in channels])
    shifts = [c.shift for c in channels]
    deltas = [c.huber for c in channels]

    def simulate_nat(x, model, b: Batch, adjoint):
        model = pset.apply(model, x)

        def one(d, ts, b0, h0, w0):
            m = eqx.tree_at(lambda mm: mm.md_top0, model, b0 - model.string_length)
            m, y0 = place_traced(m, h0, w0)
            res = jd.simulate(m, d, t_end, dt=dt, y0=y0, ts=ts, throw=False, adjoint=adjoint,
                              channels=saved)
            return (res.channels,
                    res.result == diffrax.RESULTS.successful)

        return jax.vmap(one)(b.drive, b.ts, b.bit0, b.hole0, b.wob0)

    # parameters that only offset an output channel (block weight: hookload) enter after the
    # simulation, so a forward-mode Jacobian pushes no tangent for them through it
    offsets = [(i, OUTPUT_OFFSETS[nm]) for i, nm in enumerate(pset.names) if nm in OUTPUT_OFFSETS]
    out_idx = [i for i, _ in offsets]
    sim_idx = [i for i in range(pset.p) if i not in out_idx]
    sg = jax.lax.stop_gradient

    def channels(z, model, b: Batch, adjoint):
        x = pset.to_natural(z)
        if out_idx:
            x = x.at[jnp.asarray(out_idx)].set(sg(x[jnp.asarray(out_idx)]))
        return simulate_nat(x, model, b, adjoint)

    def tail(ch, ok, z, b: Batch):
        """Residual vector from the simulated channels (and the output offsets' tangents)."""
        if offsets:
            x = pset.to_natural(z)
            ch = dict(ch)
            for i, name in offsets:
                if name in ch:  # value unchanged (the simulation has it), derivative added
                    ch[name] = ch[name] + (x[i] - sg(x[i]))
        sims = jnp.stack([jax.vmap(shifted)(b.ts, ch[nm], jnp.full(b.ts.shape[0], s))
                          for nm, s in zip(sim_names, shifts)], axis=1)  # (W, C, n)
        r = (sims - b.meas) / b.scale[:, :, None] * weights[None, :, None]
        r = jnp.where(b.mask > 0, r, 0.0)
        r = jnp.where(ok[:, None, None], r, jnp.nan)  # a failed solve is never a quiet zero
        r = jnp.stack([huber_residual(r[:, i], d) for i, d in enumerate(deltas)], axis=1)
        return r.reshape(-1)

    pidx = jnp.asarray(prior_idx, int)

    def prior_rows(z, pr):
        """(x_i − mean_i) / sd_i of the parameters with a Gaussian prior (natural units)."""
        if not prior_idx:
            return jnp.zeros(0)
        return (pset.to_natural(z)[pidx] - pr[0]) * pr[1]

    def residual(z, model, b: Batch, pr, adjoint):
        ch, ok = channels(z, model, b, adjoint)
        return jnp.concatenate([tail(ch, ok, z, b), prior_rows(z, pr)]), (ch, ok)

    fwd = diffrax.ForwardMode()
    rev = diffrax.RecursiveCheckpointAdjoint()

    def data_jac(z, model, b: Batch):
        """(Jacobian, residual): one forward-mode pass through the simulation for the
        parameters it reads, the chain rule through the (cheap) residual tail for them, and
        the output offsets' columns from the tail alone."""
        z = jnp.asarray(z, float)
        if not out_idx:
            return jax.jacfwd(lambda zz: (lambda r: (r, r))(tail(*channels(zz, model, b, fwd),
                                                                   zz, b)), has_aux=True)(z)
        si, oi = jnp.asarray(sim_idx, int), jnp.asarray(out_idx, int)
        if sim_idx:
            def ch_of(zs):
                c = channels(z.at[si].set(zs), model, b, fwd)
                return c[0], c

            jch, (ch, ok) = jax.jacfwd(ch_of, has_aux=True)(z[si])
        else:
            ch, ok = channels(z, model, b, fwd)
        r = tail(ch, ok, z, b)
        jac = jnp.zeros((r.shape[0], pset.p))
        if sim_idx:
            j_sim = jax.vmap(lambda t: jax.jvp(lambda c: tail(c, ok, z, b), (ch,), (t,))[1],
                             in_axes=-1, out_axes=-1)(jch)
            jac = jac.at[:, si].set(j_sim)
        j_out = jax.jacfwd(lambda zo: tail(ch, ok, z.at[oi].set(zo), b))(z[oi])
        return jac.at[:, oi].set(j_out), r

    def res_jac(z, model, b: Batch, pr):
        z = jnp.asarray(z, float)
        jac, r = data_jac(z, model, b)
        if not prior_idx:
            return jac, r
        return (jnp.concatenate([jac, jax.jacfwd(prior_rows)(z, pr)]),
                jnp.concatenate([r, prior_rows(z, pr)]))

    def loss(z, model, b, pr, n_used):
        r, _ = residual(z, model, b, pr, rev)
        return 0.5 * jnp.sum(r**2) / n_used

    return {"res": jax.jit(lambda z, m, b, pr: residual(z, m, b, pr, fwd)),
            "res_jac": jax.jit(res_jac),
            "vg": jax.jit(jax.value_and_grad(loss))}


@dataclass
class FitResult:
    names: list[str]
    x: np.ndarray  # natural values
    x0: np.ndarray
    std: np.ndarray  # inf where not resolved
    cov: np.ndarray
    corr: np.ndarray
    cond: float
    loss0: float
    loss: float
    history: list[float]
    n_iter: int
    n_fev: int
    n_jev: int
    n_gev: int
    wall_s: float
    optimiser: str
    message: str
    starts: list[dict] = field(default_factory=list)
    stats_before: list[dict] = field(default_factory=list)
    stats_after: list[dict] = field(default_factory=list)
    units: list[str] = field(default_factory=list)
    prior: dict = field(default_factory=dict)  # name -> (mean, sd), natural units

    def interval(self, level: float = 0.95) -> np.ndarray:
        from scipy.stats import norm

        q = norm.ppf(0.5 + level / 2)
        return np.stack([self.x - q * self.std, self.x + q * self.std], axis=1)

    def table(self) -> str:
        rows = [f"{'parameter':<20}{'start':>12}{'fitted':>12}{'std':>12}  unit"]
        for i, n in enumerate(self.names):
            s = self.std[i]
            rows.append(f"{n:<20}{self.x0[i]:>12.5g}{self.x[i]:>12.5g}"
                        f"{('n/r' if not np.isfinite(s) else f'{s:.3g}'):>12}  {self.units[i]}")
        return "\n".join(rows)

    def to_dict(self) -> dict:
        return {"names": self.names, "value": self.x.tolist(), "start": self.x0.tolist(),
                "std": [float(s) if np.isfinite(s) else None for s in self.std],
                "corr": np.where(np.isfinite(self.corr), self.corr, np.nan).tolist(),
                "cond": self.cond, "loss0": self.loss0, "loss": self.loss,
                "history": self.history, "n_iter": self.n_iter, "n_fev": self.n_fev,
                "n_jev": self.n_jev, "n_gev": self.n_gev, "wall_s": self.wall_s,
                "optimiser": self.optimiser, "message": self.message, "starts": self.starts,
                "residuals_before": self.stats_before, "residuals_after": self.stats_after,
                "units": self.units, "prior": {k: list(v) for k, v in self.prior.items()}}


# -- optimisers ---------------------------------------------------------------------------
def _lm(prob: Problem, z0, max_iter=30, ftol=1e-6, xtol=1e-8, gtol=1e-10, patience=2,
        callback=None, eager=True):
    """Levenberg-Marquardt (Marquardt 1963, Nielsen 1999 damping update) on the residual.

    ``eager``: every trial point is evaluated with its Jacobian in one forward-mode pass
    (:meth:`Problem.residual_and_jacobian`), so an accepted step has its Jacobian already; a
    rejected one wastes the tangents. Otherwise a trial costs a residual run and an accepted
    step a Jacobian pass (which runs the simulation again). The iterates are the same."""
    z = np.asarray(z0, float)
    r, J = prob.residual_and_jacobian(z) if eager else (prob.residual(z), None)
    cost = 0.5 * float(r @ r)
    if not np.isfinite(cost):
        return z, [np.inf], 0, "the simulation failed at the start point"
    lam, nu = 1e-3, 2.0
    hist = [cost / prob.n_used]
    small = 0
    msg = f"max_iter ({max_iter}) reached"
    it = 0
    for it in range(1, max_iter + 1):
        if J is None:
            J = prob.jacobian(z)
        g = J.T @ r
        A = J.T @ J
        if np.max(np.abs(g)) < gtol * max(1.0, cost):
            msg = "gradient below gtol"
            break
        D = np.maximum(np.diag(A), 1e-12 * max(1.0, np.max(np.diag(A))))
        accepted = False
        while lam < 1e12:
            step = np.linalg.solve(A + lam * np.diag(D), -g)
            rn, Jn = (prob.residual_and_jacobian(z + step) if eager
                      else (prob.residual(z + step), None))
            cn = 0.5 * float(rn @ rn)
            pred = -(g @ step + 0.5 * step @ A @ step)
            rho = (cost - cn) / pred if pred > 0 else -1.0
            if np.isfinite(cn) and rho > 0:
                accepted = True
                rel = (cost - cn) / max(cost, 1e-300)
                z, r, cost, J = z + step, rn, cn, Jn
                lam *= max(1 / 3, 1 - (2 * rho - 1) ** 3)
                nu = 2.0
                break
            lam *= nu
            nu *= 2.0
        hist.append(cost / prob.n_used)
        if callback:
            callback(it, z, hist[-1])
        if not accepted:
            msg = "no step reduces the loss (damping limit)"
            break
        small = small + 1 if rel < ftol else 0
        if small >= patience:
            msg = f"loss change below ftol for {patience} iterations"
            break
        if np.max(np.abs(step)) < xtol:
            msg = "step below xtol"
            break
    return z, hist, it, msg


def _adam(prob: Problem, z0, max_iter=200, lr=0.05, decay=0.02, patience=15, rtol=1e-5,
          callback=None):
    """optax adam with lr x exp(-decay x step); early stop after ``patience`` steps without a
    relative improvement of ``rtol``."""
    import optax

    sched = optax.exponential_decay(lr, transition_steps=1, decay_rate=math.exp(-decay))
    opt = optax.adam(sched)
    z = jnp.asarray(z0, float)
    state = opt.init(z)
    best, best_z, since = np.inf, np.asarray(z), 0
    hist = []
    msg = f"max_iter ({max_iter}) reached"
    it = 0
    for it in range(1, max_iter + 1):
        v, g = prob.value_and_grad(z)
        hist.append(v)
        if callback:
            callback(it, np.asarray(z), v)
        if not np.isfinite(v):
            msg = "the simulation failed"
            break
        if v < best * (1 - rtol):
            best, best_z, since = v, np.asarray(z), 0
        else:
            since += 1
            if since >= patience:
                msg = f"no improvement for {patience} steps (early stop)"
                break
        upd, state = opt.update(jnp.asarray(g), state)
        z = optax.apply_updates(z, upd)
    return best_z, hist, it, msg


def _lbfgs(prob: Problem, z0, max_iter=100, ftol=1e-9, gtol=1e-7, callback=None, fd=False):
    """scipy L-BFGS-B; ``fd=True`` uses its finite-difference gradient (the benchmark's
    non-differentiable alternative)."""
    from scipy.optimize import minimize

    hist = []

    def f(z):
        v, g = prob.value_and_grad(z)
        hist.append(v)
        return v, g

    def f_only(z):
        v = prob.loss(z)
        hist.append(v)
        return v

    cb = (lambda zk: callback(len(hist), zk, hist[-1])) if callback else None
    if fd:
        sol = minimize(f_only, z0, method="L-BFGS-B", jac="2-point",
                       options=dict(maxiter=max_iter, ftol=ftol, gtol=gtol), callback=cb)
    else:
        sol = minimize(f, z0, method="L-BFGS-B", jac=True,
                       options=dict(maxiter=max_iter, ftol=ftol, gtol=gtol), callback=cb)
    return sol.x, hist, int(sol.nit), str(sol.message)


class _Done(Exception):
    pass


def _trf(prob: Problem, z0, max_iter=30, ftol=1e-6, xtol=1e-8, gtol=1e-8, callback=None):
    """``scipy.optimize.least_squares`` (trust-region reflective, unbounded: the parameters are
    free) on the residual, for at most ``max_iter`` accepted steps. Each trial point is
    evaluated with its Jacobian in one forward-mode pass, as in :func:`_lm`; scipy asks for the
    Jacobian only at accepted points, where it is then at hand. The calibration benchmark
    (experiments/benchmarks/calibration.py) times this against the same least_squares with
    2-point finite differences."""
    from scipy.optimize import least_squares

    last, hist = {}, []

    def fun(z):
        last["z"] = np.array(z)
        last["r"], last["J"] = prob.residual_and_jacobian(z)
        return last["r"]

    def jac(z, *_):  # once per accepted point, right after fun there
        if not np.array_equal(last["z"], z):  # not expected of scipy; keeps r and J together
            fun(z)
        r = last["r"]
        hist.append(0.5 * float(r @ r) / prob.n_used)
        last["accepted"] = np.array(z)
        if callback:
            callback(len(hist) - 1, np.asarray(z), hist[-1])
        if len(hist) > max_iter:
            raise _Done
        return last["J"]

    try:
        sol = least_squares(fun, np.asarray(z0, float), jac=jac, method="trf", x_scale=1.0,
                            ftol=ftol, xtol=xtol, gtol=gtol, max_nfev=4 * max_iter + 10)
    except _Done:
        return last["accepted"], hist, max_iter, f"max_iter ({max_iter}) reached"
    except ValueError as e:  # scipy refuses a non-finite residual at the start
        if "initial point" not in str(e):
            raise
        return np.asarray(z0, float), [np.inf], 0, "the simulation failed at the start point"
    return sol.x, hist, len(hist) - 1, str(sol.message)


OPTIMISERS = {"lm": _lm, "trf": _trf, "adam": _adam, "lbfgs": _lbfgs}


# -- statistics and uncertainty -----------------------------------------------------------
def residual_stats(prob: Problem, x) -> tuple[list[dict], dict]:
    """Per window and channel: n used, masked counts, bias, RMS, MAD (SI, measured - sim),
    lag-1 autocorrelation; and the simulated channels."""
    sim = prob.simulate(x)
    out = []
    for i, w in enumerate(prob.wins):
        n = w.ts.size
        for c, spec in enumerate(prob.channels):
            s = np.interp(w.ts - spec.shift, w.ts, sim[spec.sim][i, :n])
            m = w.mask[c]
            e = (w.meas[c] - s)[m]
            ac = float(np.corrcoef(e[:-1], e[1:])[0, 1]) if e.size > 3 and e.std() > 0 else 0.0
            out.append({"window": w.window.name or str(i), "channel": spec.name,
                        **w.counts[c], "scale": float(w.scale[c]),
                        "bias": float(e.mean()), "rms": float(np.sqrt(np.mean(e**2))),
                        "mad": float(1.4826 * np.median(np.abs(e - np.median(e)))),
                        "lag1_autocorr": ac, "solve_ok": bool(sim["ok"][i])})
    return out, sim


def covariance(prob: Problem, z, cond_limit: float = 1e12, noise: str = "mad"):
    """Gauss-Newton covariance of the natural parameters (module doc). Parameters the data do
    not resolve (singular or ill-conditioned JᵀJ) get infinite std, set aside greedily by
    their sensitivity.

    ``noise``: the residual variance s². ``"mad"`` (default): (1.4826 MAD)² of the used scaled
    residuals, times n/(n - p): spikes that the Hampel mask missed sit beyond the Huber δ, where
    the fit gives them little weight; they would inflate Σ r²/(n - p) (the coverage study,
    experiments/calibration/RESULTS.md, measured 100 % coverage of the nominal 95 % with it).
    ``"rms"``: Σ r²/(n - p)."""
    r_all, Jz = prob.residual_and_jacobian(z)
    dxdz = prob.pset.dnatural_dfree(z)
    J = Jz / dxdz[None, :]
    nd = prob.n_data
    r, J, J_prior = r_all[:nd], J[:nd], J[nd:]
    n, p = prob.n_used, prob.pset.p
    if noise == "rms":
        s2 = float(r @ r / max(n - p, 1))
    elif noise == "mad":
        used = r[np.asarray(prob.batch.mask).reshape(-1) > 0]
        s2 = float((1.4826 * np.median(np.abs(used - np.median(used)))) ** 2
                   * n / max(n - p, 1))
    else:
        raise ConfigError(f"covariance noise {noise!r}: choose 'mad' or 'rms'")
    # the prior rows have unit variance by construction: (Jᵀ J / s² + J_pᵀ J_p)⁻¹
    # = s² (Jᵀ J + s² J_pᵀ J_p)⁻¹
    cov, std, corr, cond = gauss_newton_covariance(J.T @ J + s2 * (J_prior.T @ J_prior), s2,
                                                   cond_limit)
    return cov, std, corr, cond


def fit(prob: Problem, optimiser: str = "lm", n_starts: int = 1, seed: int = 0,
        x0=None, start_spread: float = 0.7, progress: bool = False, stats: bool = True,
        **opt_kw) -> FitResult:
    """Fit the problem's parameters. Start 0 is ``x0`` (default: the base model's values);
    starts 1.. are random (:meth:`ParamSet.sample_free`). The start with the lowest final loss
    wins. ``opt_kw`` go to the optimiser (``max_iter``, ``ftol``, ``lr``, ...)."""
    if optimiser not in OPTIMISERS:
        raise ConfigError(f"optimiser {optimiser!r}: choose from {sorted(OPTIMISERS)}")
    pset = prob.pset
    x0 = pset.initial() if x0 is None else np.asarray(x0, float)
    z_starts = [pset.to_free(x0)]
    if n_starts > 1:
        rng = np.random.default_rng(seed)
        z_starts += list(pset.sample_free(rng, n_starts - 1, around=x0, spread=start_spread))
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n_starts * opt_kw.get("max_iter", 30), desc="calibrate", unit="it")

    def cb(it, z, loss):
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{loss:.4g}")

    starts, best = [], None
    for k, zs in enumerate(z_starts):
        z, hist, nit, msg = OPTIMISERS[optimiser](prob, np.asarray(zs), callback=cb, **opt_kw)
        if k == 0:
            loss0 = hist[0]  # every optimiser's first evaluation is the loss at its start
        lf = prob.loss(z)
        starts.append({"start": np.asarray(pset.to_natural(jnp.asarray(zs))).tolist(),
                       "fitted": np.asarray(pset.to_natural(jnp.asarray(z))).tolist(),
                       "loss": lf, "n_iter": nit, "message": msg})
        if best is None or (np.isfinite(lf) and lf < best[1]):
            best = (z, lf, hist, nit, msg)
    if bar is not None:
        bar.close()
    z, lf, hist, nit, msg = best
    wall = time.perf_counter() - t0
    x = np.asarray(pset.to_natural(jnp.asarray(z)))
    cov, std, corr, cond = covariance(prob, z)
    sb = sa = []
    if stats:
        sb, _ = residual_stats(prob, x0)
        sa, _ = residual_stats(prob, x)
    return FitResult(pset.names, x, x0, std, cov, corr, cond, loss0, lf, [float(h) for h in hist],
                     nit, prob.n_fev, prob.n_jev, prob.n_gev, wall, optimiser, msg, starts, sb,
                     sa, pset.units(), dict(prob.prior))


# -- windows by rig state -----------------------------------------------------------------
def windows_from_states(log: Log, states, wanted, min_duration: float = 60.0,
                        max_duration: float = 600.0, max_windows: int = 4, trim: float = 5.0,
                        depth_of=None) -> list[Window]:
    """Windows over runs of rig states in ``wanted`` (names of
    :func:`calibration.segmentation.rig_states`) of at least ``min_duration`` [s], cut to
    ``max_duration`` and trimmed by ``trim`` [s] at each end; the longest ``max_windows``."""
    states = np.asarray(states)
    t = log.index
    ok = np.isin(states, list(wanted))
    runs = []
    i = 0
    while i < t.size:
        if not ok[i]:
            i += 1
            continue
        j = i
        while j + 1 < t.size and states[j + 1] == states[i]:
            j += 1
        t0, t1 = t[i] + trim, t[j] - trim
        if t1 - t0 >= min_duration:
            runs.append((t1 - t0, t0, min(t1, t0 + max_duration), str(states[i])))
        i = j + 1
    runs.sort(reverse=True)
    out = []
    for k, (_, t0, t1, st) in enumerate(sorted(runs[:max_windows], key=lambda r: r[1])):
        out.append(Window(float(t0), float(t1), name=f"{st}@{t0:.0f}s", state=st,
                          bit_depth=None if depth_of is None else depth_of(t0),
                          on_bottom=st == "drilling"))
    return out


# -- synthetic logs -------------------------------------------------------------------------
def synthetic_log(model: jd.Model, drive: jd.Drive, duration: float, *, dt: float = 1e-2,
                  rate: float = 1.0, hole_depth=None, wob0: float = 0.0, noise=None,
                  seed: int = 0, nulls: int = 0, spikes: int = 0, gap=None,
                  block_height0: float = 30.0) -> Log:
    """A 'field' log made by the simulator: ``rate`` [Hz] samples of hookload, torque, top-drive
    speed, bit speed (``bit_rpm``), WOB, block height (up positive, from ``block_height0`` [m]),
    block velocity (down positive), bit and hole depth. ``noise``: channel -> standard
    deviation [SI] (white Gaussian);
    ``nulls`` random NaN samples and ``spikes`` outliers (±20 std) per noisy channel; ``gap``
    (t0, t1) [s] removes those samples altogether (a logging gap)."""
    ts = np.arange(0.0, duration + 1e-9, 1.0 / rate)
    res = jd.simulate(model, drive, float(ts[-1]), dt=dt, ts=ts, hole_depth=hole_depth,
                      wob0=wob0)
    c = {k: np.asarray(v) for k, v in res.channels.items()}
    ch = {"hookload": c["hookload"], "torque": c["surface_torque"],
          "rotary_speed": c["top_drive_speed"], "bit_rpm": c["bit_speed"], "wob": c["wob"],
          "block_position": block_height0 - c["block_position"],
          "block_velocity": c["block_velocity"], "bit_depth": c["bit_depth"],
          "hole_depth": c["hole_depth"]}
    rng = np.random.default_rng(seed)
    for name, sd in (noise or {}).items():
        x = ch[name] + rng.normal(0.0, sd, ts.size)
        if spikes:
            i = rng.choice(ts.size, spikes, replace=False)
            x[i] += 20 * sd * rng.choice([-1, 1], spikes)
        if nulls:
            x[rng.choice(ts.size, nulls, replace=False)] = np.nan
        ch[name] = x
    keep = np.ones(ts.size, bool)
    if gap is not None:
        keep = ~((ts >= gap[0]) & (ts < gap[1]))
    return Log(ts[keep], "time", {k: v[keep] for k, v in ch.items()}, source="synthetic")
