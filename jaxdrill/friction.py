"""Contact friction laws, written pointwise (one contact) and lifted by broadcasting.

- Stribeck transition in the Tustin (1947) exponential form used by seed 000:
  μ_eff = μ_k + (μ_s − μ_k) exp(−|v_res| / V_cs).
- Coulomb force μ_eff F_n opposing the resultant sliding velocity of the contact, split along its
  axial and tangential components (seed 000 "fully coupled axial/rotational friction"), plus
  viscous borehole drag.
- Regularisation: the direction u/|u| is replaced by u/sqrt(|u|² + ε²), ε = ``v_reg`` [m/s].
  As ε → 0 this tends to Coulomb friction with a set-valued stick region; the tests show stick
  durations converge as ε shrinks. The square root keeps the gradient finite at u = 0, so no
  double-``where`` is needed (cf. optax ``safe_norm``).
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["smooth_norm", "smooth_sign", "smooth_relu", "smooth_step", "stribeck_mu",
           "contact_friction"]


def smooth_norm(x, y, eps):
    """sqrt(x² + y² + ε²): a norm with a finite gradient at the origin."""
    return jnp.sqrt(x * x + y * y + eps * eps)


def smooth_sign(x, eps):
    """x / sqrt(x² + ε²), a sign function regularised over a width ε."""
    return x / jnp.sqrt(x * x + eps * eps)


def smooth_relu(x, eps):
    """0.5 (x + sqrt(x² + ε²)): max(x, 0) rounded over a width ε (always > 0)."""
    return 0.5 * (x + jnp.sqrt(x * x + eps * eps))


def smooth_step(x, eps):
    """0.5 (1 + x / sqrt(x² + ε²)): a Heaviside step rounded over a width ε."""
    return 0.5 * (1.0 + smooth_sign(x, eps))


def stribeck_mu(speed, mu_s, mu_k, v_cs):
    """Friction coefficient at sliding ``speed`` [m/s] (Tustin form), V_cs [m/s]."""
    return mu_k + (mu_s - mu_k) * jnp.exp(-speed / v_cs)


def contact_friction(v_axial, v_tangential, normal_force, mu_s, mu_k, v_cs, v_reg):
    """Coulomb-Stribeck friction force on a pipe contact.

    Args:
        v_axial: axial sliding velocity [m/s] (down positive).
        v_tangential: tangential sliding velocity at the contact radius, ω r [m/s].
        normal_force: contact normal force F_n >= 0 [N].
        mu_s, mu_k: static and kinetic friction coefficients [-].
        v_cs: Stribeck velocity [m/s].
        v_reg: regularisation width ε [m/s].

    Returns:
        (F_axial, F_tangential) [N], each opposing its velocity component.
    """
    speed = smooth_norm(v_axial, v_tangential, v_reg)
    mu = stribeck_mu(speed, mu_s, mu_k, v_cs)
    scale = mu * normal_force / speed
    return -scale * v_axial, -scale * v_tangential
