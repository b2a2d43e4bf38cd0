"""What diffrax's saving costs the forward-mode tangents (a probe for a later change).

    python experiments/benchmarks/saving_tangents.py 60 ts steps ts steps

The calibration benchmark's p = 20 case (19 tangents through the solve), T seconds: hookload and
surface torque saved with ``SaveAt(ts=1 Hz, fn=...)`` (what ``simulate`` does) or with
``SaveAt(steps=True, fn=...)`` and every 100th step taken afterwards; primal and ``jax.jacfwd``
time per step, best of 5 after compilation. Each label may be repeated (timing noise).
"""

import importlib.util
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", ".."))

import diffrax  # noqa: E402
import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import jaxdrill  # noqa: E402,F401  (the XLA setting, before any JAX computation)
from calibration import dynamic as dyn  # noqa: E402
from jaxdrill.simulate import surface_channels, vector_field  # noqa: E402
from jaxdrill.solver import SemiImplicit  # noqa: E402

spec = importlib.util.spec_from_file_location("cb", os.path.join(HERE, "calibration.py"))
cb = importlib.util.module_from_spec(spec)
spec.loader.exec_module(cb)


def best(f, *a, reps=5):
    jax.block_until_ready(f(*a))
    b = 1e9
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(f(*a))
        b = min(b, time.perf_counter() - t)
    return b


h = 1e-2
T = float(sys.argv[1])
k = int(round(T / h))
prob, ps, _ = cb.case(20, T, h)
z0 = jnp.asarray(ps.to_free(ps.initial()))[:-1]
b = prob.batch
drive = jax.tree_util.tree_map(lambda x: x[0], b.drive)


def setup(z):
    x = ps.to_natural(jnp.concatenate([z, jnp.zeros(1)]))
    model = ps.apply(prob.model, x)
    m = eqx.tree_at(lambda mm: mm.md_top0, model, b.bit0[0] - model.string_length)
    return dyn.place_traced(m, b.hole0[0], b.wob0[0])


def fn(t, y, a):
    c = surface_channels(t, y, a)
    return jnp.stack([c["hookload"], c["surface_torque"]])


def run(saveat_kind):
    def f(z):
        m, y0 = setup(z)
        if saveat_kind == "ts":
            sa = diffrax.SaveAt(ts=jnp.arange(0, T + 0.5, 1.0), fn=fn)
        else:
            sa = diffrax.SaveAt(steps=True, fn=fn)
        sol = diffrax.diffeqsolve(diffrax.ODETerm(vector_field), SemiImplicit(), 0.0, T, h, y0,
                                  args=(m, drive), saveat=sa,
                                  stepsize_controller=diffrax.ConstantStepSize(),
                                  max_steps=k + 16, throw=False, adjoint=diffrax.ForwardMode())
        ys = sol.ys
        if saveat_kind == "steps":
            ys = ys[99:k:100]
        return ys
    return f


for kind in sys.argv[2:]:
    f = run(kind)
    tp = best(jax.jit(f), z0)
    tj = best(jax.jit(jax.jacfwd(f)), z0)
    print(f"{kind:6s} primal {tp / k * 1e6:6.2f} us/step  jacfwd {tj / k * 1e6:6.2f}  "
          f"tangents {(tj - tp) / k * 1e6:5.2f}  ratio {tj / tp:.2f}", flush=True)
