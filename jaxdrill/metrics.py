"""Stick-slip and drilling-dysfunction metrics: pure functions of sampled signals (SI).

Every function takes arrays already cut to the steady window (use :func:`window` with a static
start time) and works under ``jit``/``vmap``. ``smooth_severity`` and ``smooth_stuck_fraction``
are differentiable surrogates for optimisation; the others are the plain definitions.

Definitions:
- stick-slip severity (max − min) / (2 mean) of bit speed (e.g. Kyllingstad & Halsey 1988,
  as used by seeds 002-004 qualitatively); 0 for steady rotation, 1 for a full stick-slip that
  just touches zero with a symmetric oscillation, > 1 for a stick-slip with spikes;
- stuck fraction: time share with |ω_b| below a threshold;
- period: mean interval between upward zero crossings of the mean-removed signal;
- axial stick-slip: time share with an element's axial speed ~0 while the block moves;
- MSE after Teale (1965): MSE = WOB/A + 2π N T / (A ROP), with N [rev/s] (here ω T with ω
  [rad/s]); averaged as work per volume (mean WOB / A + mean(ω T) / (A mean ROP)), which equals
  Teale's formula for constant signals.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jax.scipy.special import logsumexp

__all__ = [
    "window", "severity", "smooth_severity", "stuck_fraction", "smooth_stuck_fraction",
    "period", "peak", "axial_stick_fraction", "mse_teale", "mean_rop", "stick_slip_metrics",
]


def window(ts, t_start: float) -> slice:
    """A static slice of the samples with t >= ``t_start`` (``ts`` a concrete, uniform grid)."""
    import numpy as np

    ts = np.asarray(ts)
    return slice(int(np.searchsorted(ts, t_start - 1e-12)), None)


def severity(w):
    """Stick-slip severity (max − min) / (2 mean) [-] of a bit-speed trace ``w`` [rad/s]."""
    return (jnp.max(w) - jnp.min(w)) / (2.0 * jnp.mean(w))


def smooth_severity(w, width=0.05):
    """Differentiable severity: max and min replaced by log-sum-exp soft extrema.

    ``width`` [rad/s] is the softening temperature; the soft extrema are within ``width``·ln(n)
    of the exact ones and equal them for a constant signal (the log n offset is removed).
    """
    n = w.shape[-1]
    smax = width * (logsumexp(w / width) - math.log(n))
    smin = -width * (logsumexp(-w / width) - math.log(n))
    return (smax - smin) / (2.0 * jnp.mean(w))


def stuck_fraction(w, threshold=0.1):
    """Fraction of samples with |ω| < ``threshold`` [rad/s]."""
    return jnp.mean(jnp.abs(w) < threshold)


def smooth_stuck_fraction(w, threshold=0.1, width=0.02):
    """Differentiable stuck fraction: a logistic step of ``width`` [rad/s] at ``threshold``."""
    return jnp.mean(jnp.tanh((threshold - jnp.abs(w)) / width) * 0.5 + 0.5)


def period(ts, x, min_amplitude=1e-3):
    """Oscillation period [s]: mean interval between upward zero crossings of x − mean(x).

    Crossing times are linearly interpolated between samples. NaN when fewer than two crossings
    or when the peak-to-peak amplitude is below ``min_amplitude`` (no oscillation).
    """
    y = x - jnp.mean(x)
    y0, y1 = y[:-1], y[1:]
    up = (y0 < 0) & (y1 >= 0)
    frac = jnp.where(up, -y0 / jnp.where(up, y1 - y0, 1.0), 0.0)
    tc = ts[:-1] + frac * (ts[1:] - ts[:-1])
    n = jnp.sum(up)
    first = jnp.min(jnp.where(up, tc, jnp.inf))
    last = jnp.max(jnp.where(up, tc, -jnp.inf))
    p = (last - first) / jnp.maximum(n - 1, 1)
    ok = (n >= 2) & (jnp.max(x) - jnp.min(x) > min_amplitude)
    return jnp.where(ok, p, jnp.nan)


def peak(w):
    """Peak value (e.g. peak bit speed [rad/s])."""
    return jnp.max(w)


def axial_stick_fraction(v_elem, v_block, threshold=1e-4):
    """Per element: time share with |axial speed| < ``threshold`` [m/s] while the block moves.

    ``v_elem`` (time, element) [m/s], ``v_block`` (time,) [m/s]. Samples with the block at rest
    are not counted; 0 when the block never moves.
    """
    moving = jnp.abs(v_block) >= threshold
    stuck = (jnp.abs(v_elem) < threshold) & moving[:, None]
    return jnp.sum(stuck, axis=0) / jnp.maximum(jnp.sum(moving), 1)


def mse_teale(wob, tob, omega, rop, bit_diameter):
    """Mechanical specific energy [Pa] after Teale (1965), averaged as work per volume.

    wob [N], tob [N·m], omega [rad/s], rop [m/s] (arrays over time or scalars), bit diameter [m].
    """
    area = jnp.pi * bit_diameter**2 / 4.0
    return jnp.mean(wob) / area + jnp.mean(omega * tob) / (area * jnp.mean(rop))


def mean_rop(rop):
    """Mean rate of penetration [m/s]."""
    return jnp.mean(rop)


def stick_slip_metrics(ts, bit_speed, stuck_threshold=0.1, smooth_width=0.05):
    """The torsional metrics of one run on its steady window, as a dict of scalars."""
    return {
        "severity": severity(bit_speed),
        "smooth_severity": smooth_severity(bit_speed, smooth_width),
        "stuck_fraction": stuck_fraction(bit_speed, stuck_threshold),
        "period": period(ts, bit_speed),
        "peak_bit_speed": peak(bit_speed),
        "mean_bit_speed": jnp.mean(bit_speed),
    }
