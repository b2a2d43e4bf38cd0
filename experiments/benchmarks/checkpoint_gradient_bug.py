"""Wrong reverse-mode gradients from equinox's recursive checkpointing (upstream; found while
chasing issue 18's gradient check), reproduced without jaxdrill: a damped, forced oscillator
under plain Euler with constant steps, saved at 51 times (``SaveAt(ts=...)``), loss = sum of
squares of the saved states. Reference: the same solve with ``checkpoints = max_steps`` (every
step kept, nothing recomputed). Prints the step counts and checkpoint numbers whose gradient
differs from it.

    python experiments/benchmarks/checkpoint_gradient_bug.py     # ~3 min

Measured (equinox 0.13.8, diffrax 0.7.2, jax 0.10.2, CPU): with max_steps = steps + 16 (the
default checkpoints, ~sqrt(2 max_steps)) wrong by 17 % at 3500 and 3750 steps, right at every
other multiple of 250 from 500 to 8000; at 5000 steps and max_steps 8192, wrong with 113 and
127 checkpoints (127 is the default for 8192), right for 100-140 otherwise and for 60, 80, 99,
200, 300. Saving only at t1 (no ``ts``) was right at 5000 steps with 127 checkpoints.
jaxdrill.simulate therefore keeps every step for reverse mode (``_default_adjoint``).
"""

import jax
import jax.numpy as jnp

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402

SAVE = diffrax.SaveAt(ts=jnp.linspace(0.0, 25.0, 51))


def loss(p, n, max_steps, checkpoints=None):
    def f(t, y, a):
        return jnp.stack([y[1], -a[0] * y[0] - a[1] * y[1] + jnp.sin(t)])

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(f), diffrax.Euler(), 0.0, 25.0, 25.0 / n, jnp.array([1.0, 0.0]), args=p,
        saveat=SAVE, max_steps=max_steps, stepsize_controller=diffrax.ConstantStepSize(),
        adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=checkpoints))
    return jnp.sum(sol.ys ** 2)


def rel_error(n, max_steps, checkpoints=None):
    p = jnp.array([2.0, 0.1])
    ref = jax.jit(jax.grad(lambda p: loss(p, n, n, n)))(p)
    g = jax.jit(jax.grad(lambda p: loss(p, n, max_steps, checkpoints)))(p)
    return float(jnp.max(jnp.abs(g - ref) / jnp.abs(ref)))


def main():
    bad = [(n, e) for n in range(500, 8001, 250) if (e := rel_error(n, n + 16)) > 1e-8]
    print("max_steps = steps + 16, default checkpoints: wrong at", bad, flush=True)
    bad = [c for c in [*range(100, 141), 60, 80, 99, 200, 300] if rel_error(5000, 8192, c) > 1e-8]
    print("5000 steps, max_steps 8192: wrong with checkpoints", bad, flush=True)


if __name__ == "__main__":
    main()
