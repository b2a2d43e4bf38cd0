"""Sweep throughput: jaxdrill batched vs a Python loop over scipy ``solve_ivp``, same equations.

python experiments/benchmarks/sweep.py [--devices 2] [--hebron]
Throughput = simulated seconds x scenarios / wall second (compile time excluded, reported).
Seed 004 map: 32 RPM x 32 WOB = 1024 scenarios (Cgl, 100 s each). The scipy loop runs a subset
and is scaled (said in the output). BLAS/OpenMP threads pinned to 1.
"""

import os
import sys

for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[v] = "1"
if "--devices" in sys.argv:
    nd = sys.argv[sys.argv.index("--devices") + 1]
    os.environ["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={nd}"

import time  # noqa: E402

import diffrax  # noqa: E402
import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "twodof"))
import reference as ref  # noqa: E402

from jaxdrill.twodof import TwoDOF, TwoDOFDrive, simulate_twodof  # noqa: E402

T1 = 100.0
P = TwoDOF(J_t=2122., J_b=374., k=473., c=23.2, c_t=425., c_b=50., R_b=0.155575, wob=97347.,
           mu_s=0.87, mu_c=0.55)
OM, WOB = np.meshgrid(np.linspace(2, 25, 32), np.linspace(20e3, 160e3, 32))
OM, WOB = OM.ravel(), WOB.ravel()


def jax_runner(solver=None, dt=1e-2):
    def one(om, wob):
        p = eqx.tree_at(lambda q: q.wob, P, wob)
        r = simulate_twodof(p, TwoDOFDrive(mode="speed", omega=om), T1, dt=dt, save_every=0.1,
                            solver=solver, throw=False, rtol=1e-6, atol=1e-8)
        w = r.channels["bit_speed"][500:]
        return jnp.max(w) - jnp.min(w), r.stats["num_steps"]

    return jax.jit(jax.vmap(one))


def timed(f, *args):
    t0 = time.perf_counter()
    out = jax.block_until_ready(f(*args))
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = jax.block_until_ready(f(*args))
    return out, t_first - (time.perf_counter() - t0), time.perf_counter() - t0


def main():
    n = len(OM)
    print(f"devices: {jax.devices()}")
    rows = []
    # semi-implicit, whole batch, optionally sharded over host devices
    om, wob = jnp.asarray(OM), jnp.asarray(WOB)
    if len(jax.devices()) > 1:
        from jax.sharding import Mesh, NamedSharding, PartitionSpec
        mesh = Mesh(np.array(jax.devices()), ("b",))
        om = jax.device_put(om, NamedSharding(mesh, PartitionSpec("b")))
        wob = jax.device_put(wob, NamedSharding(mesh, PartitionSpec("b")))
    for dt in (1e-2, 5e-3):
        (_, steps), tc, tw = timed(jax_runner(dt=dt), om, wob)
        rows.append((f"jaxdrill semi-implicit dt={dt:g}, vmap {n}", n, tw, tc))
    # explicit and implicit diffrax solvers, subset
    for name, solver, m in (("Tsit5 (PID 1e-6)", diffrax.Tsit5(), 64),
                            ("Kvaerno5 (PID 1e-6)", diffrax.Kvaerno5(), 16)):
        (_, steps), tc, tw = timed(jax_runner(solver), jnp.asarray(OM[:m]), jnp.asarray(WOB[:m]))
        rows.append((f"jaxdrill {name}, vmap {m} (mean steps {float(np.mean(steps)):.0f})",
                     m, tw, tc))
    # scipy loop, subset, same smoothed equations
    for method, m in (("LSODA", 32), ("RK45", 4)):
        idx = np.random.default_rng(0).choice(n, m, replace=False)
        t0 = time.perf_counter()
        for i in idx:
            p = eqx.tree_at(lambda q: q.wob, P, jnp.asarray(WOB[i]))
            d = TwoDOFDrive(mode="speed", omega=float(OM[i]))
            solve_ivp(ref.smooth_rhs(p, d), (0, T1), ref.initial(p, d), method=method,
                      rtol=1e-6, atol=1e-8, t_eval=np.arange(0, T1, 0.1))
        rows.append((f"scipy solve_ivp {method} loop, {m} random of {n} (scaled)", m,
                     time.perf_counter() - t0, 0.0))
    print("| run | scenarios timed | wall [s] | compile [s] | throughput [sim s / wall s] |")
    print("|---|---|---|---|---|")
    for name, m, tw, tc in rows:
        print(f"| {name} | {m} | {tw:.2f} | {tc:.1f} | {m * T1 / tw:,.0f} |")


if __name__ == "__main__":
    main()
