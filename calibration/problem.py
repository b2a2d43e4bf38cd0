"""The dynamic calibration problem: residuals, Jacobians and gradients of windows simulated
together.

:class:`Problem` holds the base model, the fitted :class:`calibration.params.ParamSet`, the
prepared windows (:mod:`calibration.windows`) and the channels; its compiled functions
(residual, forward-mode residual-and-Jacobian through ``diffrax.ForwardMode``, reverse-mode
loss gradient) take the model and the data as arguments and are cached by the problem's
structure, so problems that differ only in data or parameter values compile once.

Priors. ``Problem(..., prior={name: (mean, sd)})`` adds a Gaussian prior on a parameter in
natural units: one residual row (x − mean)/sd per such parameter, after the data rows. The fit is
then the maximum a posteriori estimate. This is how to fit what surface channels cannot resolve
alone (friction per string section, or μ and borehole damping at one rpm): the data move the
combinations they see and the prior holds the rest near the engineer's estimate.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxdrill as jd
from calibration.losses import ChannelSpec, huber_residual, shifted
from calibration.params import OUTPUT_OFFSETS, ConfigError, ParamSet
from calibration.windows import Batch, WindowData, stack

__all__ = ["Problem", "place_traced", "residual_stats"]


def place_traced(model: jd.Model, hole_depth, wob):
    """:func:`jaxdrill.place` with ``wob`` [N] and ``hole_depth`` traced (vmapped over windows);
    a hole depth above the bit is taken as the bit depth."""
    bit0 = model.nominal_bit_depth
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
    rev = None  # jaxdrill.simulate's reverse-mode default (every step kept: see its docs)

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
