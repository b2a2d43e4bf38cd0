"""XLA:CPU loop hoisting (jaxdrill/_xla.py): the same work with XLA's default limit and with
the limit jaxdrill sets at import, each in a fresh subprocess (the flag is read when JAX starts).

    python experiments/benchmarks/xla_threshold.py --json experiments/benchmarks/xla_threshold.json

Cases (best of 3 calls after compilation; compile time = first call minus best):
- ``calibration``: the issue-5 benchmark problem (experiments/benchmarks/calibration.py
  ``case``), 20 elements, 60 s of 1 Hz data, dt 0.01 s, p = 4 and 20: residual, residual with
  its forward-mode Jacobian (one ``jacfwd`` pass), reverse-mode gradient of the loss.
- ``sweep``: ``jax.vmap`` of ``simulate`` over B = 1, 64 and 512 values of the open-hole
  friction factor (Hebron-like string, 130 m elements: 20 elements, 20 s drilling, dt 0.01 s).
- ``fine``: the same string with 10 m elements (260 elements), B = 1 and 16.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))


def _best(f, *a, reps=3):
    import jax

    t = time.perf_counter()
    jax.block_until_ready(f(*a))
    first = time.perf_counter() - t
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(f(*a))
        best = min(best, time.perf_counter() - t)
    return best, first - best


def worker() -> dict:
    sys.path.insert(0, ROOT)
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import jaxdrill as jd
    from jaxdrill import _xla
    from jaxdrill.examples import hebron_like
    from jaxdrill.units import to_si as si

    spec = importlib.util.spec_from_file_location("cb", os.path.join(HERE, "calibration.py"))
    cb = importlib.util.module_from_spec(spec)  # the calibration benchmark next to this file
    spec.loader.exec_module(cb)

    out = {"xla": _xla.status(), "jax": jax.__version__, "cases": []}
    for p in (4, 20):
        prob, ps, _ = cb.case(p, 60.0, 1e-2)
        z0 = jnp.asarray(ps.to_free(ps.initial()))
        row = {"case": "calibration", "p": p}
        a = (prob.model, prob.batch, prob._pr)
        for name, f in [("residual", lambda z: prob._f["res"](z, *a)),
                        ("res_jac", lambda z: prob._f["res_jac"](z, *a)),
                        ("reverse_grad", lambda z: prob._f["vg"](z, *a, prob.n_used))]:
            row[name + "_s"], row[name + "_compile_s"] = _best(f, z0)
        out["cases"].append(row)
        print(row, file=sys.stderr, flush=True)

    T = 20.0
    drive = jd.drive_from_phases([jd.Phase("drill", T, si(30, "m_per_h"), si(120, "rpm"),
                                           ramp=5.0)])
    for label, el, batches in [("sweep", 130.0, (1, 64, 512)), ("fine", 10.0, (1, 16))]:
        model, y0 = jd.place(hebron_like(element_length=el), None, 5e4)

        def one(mu, model=model, y0=y0):
            m = eqx.tree_at(lambda mm: mm.mu_k_open, model, mu)
            res = jd.simulate(m, drive, T, dt=1e-2, y0=y0, save_every=1.0,
                              channels=("surface_torque",))
            return res.channels["surface_torque"].mean()

        f = jax.jit(jax.vmap(one))
        for b in batches:
            t, c = _best(f, jnp.linspace(0.15, 0.35, b))
            row = {"case": label, "n_elements": model.n, "batch": b, "simulated_s": T,
                   "wall_s": t, "compile_s": c}
            out["cases"].append(row)
            print(row, file=sys.stderr, flush=True)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        print(json.dumps(worker()))
        return None
    from jaxdrill._xla import KEY, THRESHOLD  # noqa: F401 (no JAX computation here)

    runs = {}
    for label, flags in [("xla_default", ""),
                         ("jaxdrill", f"--xla_backend_extra_options={KEY}={THRESHOLD}")]:
        env = dict(os.environ, XLA_FLAGS=flags, JAXDRILL_KEEP_XLA_FLAGS="1")
        proc = subprocess.run([sys.executable, os.path.abspath(__file__), "--worker"], env=env,
                              capture_output=True, text=True, check=True)
        runs[label] = json.loads(proc.stdout.strip().splitlines()[-1])
    rows = ["| case | XLA default [s] | jaxdrill setting [s] | speed-up |", "|---|---|---|---|"]
    for a_, b_ in zip(runs["xla_default"]["cases"], runs["jaxdrill"]["cases"]):
        if a_["case"] == "calibration":
            for k in ("residual", "res_jac", "reverse_grad"):
                rows.append(f"| calibration p={a_['p']}: {k} | {a_[k + '_s']:.3f} | "
                            f"{b_[k + '_s']:.3f} | {a_[k + '_s'] / b_[k + '_s']:.2f}x |")
        else:
            rows.append(f"| {a_['case']} N={a_['n_elements']} B={a_['batch']} | "
                        f"{a_['wall_s']:.3f} | {b_['wall_s']:.3f} | "
                        f"{a_['wall_s'] / b_['wall_s']:.2f}x |")
    res = {"command": " ".join([os.path.basename(sys.executable)] + sys.argv),
           "machine": platform.platform(), "cpu_count": os.cpu_count(), "runs": runs,
           "table": rows}
    print("\n".join(rows))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return res


if __name__ == "__main__":
    main()
