"""What a user waits for first (issue 19): cold, warm-cache and warm calls against RK45.

The stick-slip case of ``core.py`` (2500 m string, 60° well, 50 rpm, ~63 elements), 60 s
simulated at the default step (second order, dt = 5 ms), called as a user calls it:
``jd.simulate(model, drive, 60.0, save_every=0.1)`` in a fresh Python process.

- **cold**: a new process with an empty compilation cache (``JAXDRILL_CACHE_DIR`` set to a new
  folder): the first call traces, compiles and runs;
- **warm cache**: a second new process on the same cache folder: the first call reads the
  traced program (jaxdrill._export) and the compiled one (JAX's persistent cache) back and runs;
- **warm**: the second call in that process (the program is in memory).
Each child also reports its import time (``import jaxdrill``, JAX included), the time to build
the model, and what its first call spent tracing, lowering and compiling (or reading back),
from JAX's own duration events. The baseline is the seed-simulator-style fixed-step
Dormand-Prince RK45 at 1 ms on the same right-hand side (tests/references/numpy_model.py, no
compilation), timed over ``--rk-span`` seconds and scaled to 60 s (its cost per step is
constant). Accuracy is on record beside the speed: the largest error of surface torque and
bit speed over the RK45 span (the spin-up and the first slips), divided by the largest value
of the reference, jaxdrill's second-order step at ``--ref-dt``. The ratios are given per RK45
step and at equal accuracy: against the cheapest step tried that is at least as accurate as
jaxdrill, or, where none is, against the most accurate one tried (a lower bound, said so).

    python experiments/benchmarks/first_call.py --rk-steps 1e-3 5e-4 2.5e-4 --ref-dt 2.5e-4 \
        --json experiments/benchmarks/first_call.json
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

HERE = Path(__file__).resolve().parent


def child(n_target: int, t1: float, dt: float) -> dict:
    """One user session: import, build, first call, second call (printed as JSON)."""
    t = time.perf_counter()
    import jax

    import jaxdrill as jd
    t_import = time.perf_counter() - t
    spent = {"trace": 0.0, "lower": 0.0, "compile": 0.0}  # of the first call, from JAX's events
    events = {"/jax/core/compile/jaxpr_trace_duration": "trace",
              "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
              "/jax/core/compile/backend_compile_duration": "compile"}

    def on_event(event, duration, **kw):
        if event in events and record[0]:
            spent[events[event]] += duration

    record = [True]
    jax.monitoring.register_event_duration_secs_listener(on_event)
    sys.path.insert(0, str(HERE))
    import core

    t = time.perf_counter()
    model, y0, drive = core.build(n_target)
    t_build = time.perf_counter() - t
    calls = []
    for _ in range(2):
        t = time.perf_counter()
        r = jd.simulate(model, drive, t1, dt=dt, y0=y0, save_every=core.SAVE_EVERY)
        jax.block_until_ready(r.channels)
        calls.append(time.perf_counter() - t)
        record[0] = False
    return dict(n=int(model.n), import_s=t_import, build_s=t_build, first_s=calls[0],
                warm_s=calls[1], first_call_spent_s=spent, cache=jd.cache.status())


def _spawn(args, cache_dir):
    env = dict(os.environ, JAXDRILL_CACHE_DIR=str(cache_dir))
    out = subprocess.run([sys.executable, __file__, "--child", *args], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=63)
    ap.add_argument("--t1", type=float, default=60.0, help="simulated time [s]")
    ap.add_argument("--dt", type=float, default=5e-3)
    ap.add_argument("--rk-span", type=float, default=15.0, help="RK45 timed span [s]")
    ap.add_argument("--rk-steps", type=float, nargs="+", default=[1e-3, 5e-4],
                    help="RK45 fixed steps [s]")
    ap.add_argument("--ref-dt", type=float, default=5e-4)
    ap.add_argument("--json", default=None)
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(child(int(a.child[0]), float(a.child[1]), float(a.child[2]))))
        return None
    args = [str(a.n), str(a.t1), str(a.dt)]
    with tempfile.TemporaryDirectory() as cache:
        cold = _spawn(args, cache)
        again = _spawn(args, cache)
    for name, r in (("cold", cold), ("warm cache", again)):
        sp = r["first_call_spent_s"]
        print(f"{name + ':':<11} import {r['import_s']:.1f} s, first call {r['first_s']:.2f} s "
              f"= warm call {r['warm_s']:.2f} s + {r['first_s'] - r['warm_s']:.2f} s before "
              f"running (JAX's events, which nest and overlap: tracing {sp['trace']:.2f} s, "
              f"lowering {sp['lower']:.2f} s, compiling or reading back {sp['compile']:.2f} s)",
              flush=True)

    import jax
    import numpy as np

    import jaxdrill as jd
    sys.path.insert(0, str(HERE))
    import core

    model, y0, drive = core.build(a.n)
    ref = jd.simulate(model, drive, a.rk_span, dt=a.ref_dt, y0=y0, save_every=core.SAVE_EVERY)
    mine = jd.simulate(model, drive, a.rk_span, dt=a.dt, y0=y0, save_every=core.SAVE_EVERY)
    jax.block_until_ready((ref.channels, mine.channels))

    def rel_max(x, r):
        x, r = np.asarray(x), np.asarray(r)
        return float(np.max(np.abs(x - r)) / np.max(np.abs(r)))

    def errors(tq, wb):
        return {"surface_torque": rel_max(tq, ref.surface_torque),
                "bit_speed": rel_max(wb, ref.bit_speed)}

    err = {"jaxdrill": errors(mine.surface_torque, mine.bit_speed)}
    rk = {}
    for h in a.rk_steps:
        tq_rk, wb_rk, wall = core.rk45_fixed(model, y0, drive, a.rk_span, h=h)
        e = errors(tq_rk, wb_rk)
        rk[h] = dict(span_wall_s=wall, wall_s=wall * a.t1 / a.rk_span, error=e,
                     as_accurate=all(e[k] <= err["jaxdrill"][k] for k in e))
        err[f"rk45_{h:g}"] = e
        print(f"RK45 {h * 1e3:g} ms: {wall:.1f} s for {a.rk_span:g} s -> {rk[h]['wall_s']:.0f} s "
              f"for {a.t1:g} s; error torque {e['surface_torque']:.2e}, bit speed "
              f"{e['bit_speed']:.2e}", flush=True)
    print(f"jaxdrill {a.dt * 1e3:g} ms error over {a.rk_span:g} s vs dt {a.ref_dt:g}: torque "
          f"{err['jaxdrill']['surface_torque']:.2e}, bit speed {err['jaxdrill']['bit_speed']:.2e}")
    print(f"  import jaxdrill: {cold['import_s']:.1f} s cold, {again['import_s']:.1f} s again")
    rows = {}
    for h, r in rk.items():
        tag = "equal or better accuracy" if r["as_accurate"] else "less accurate than jaxdrill"
        print(f"N = {cold['n']}, {a.t1:g} s simulated, dt {a.dt:g} s (second order) vs RK45 "
              f"{h * 1e3:g} ms ({r['wall_s']:.0f} s; {tag}):")
        for k, sec in (("cold", cold["first_s"]), ("warm_cache", again["first_s"]),
                       ("warm", again["warm_s"])):
            rows[f"{k}_vs_rk45_{h:g}"] = dict(jaxdrill_s=sec, rk45_s=r["wall_s"],
                                              ratio=r["wall_s"] / sec,
                                              rk45_as_accurate=r["as_accurate"])
            print(f"  {k:<11} {sec:8.2f} s   {r['wall_s'] / sec:7.1f}x faster than RK45")
    # at equal accuracy: the cheapest RK45 step tried that is at least as accurate as jaxdrill;
    # if none is, the most accurate one tried, which gives a lower bound of the ratio
    good = [h for h, r in rk.items() if r["as_accurate"]]
    h_eq = min(good, key=lambda h: rk[h]["wall_s"]) if good else min(
        rk, key=lambda h: max(rk[h]["error"].values()))
    bound = not good
    eq = rk[h_eq]
    print(f"At equal accuracy (RK45 {h_eq * 1e3:g} ms, {eq['wall_s']:.0f} s"
          + (", still less accurate than jaxdrill: the ratios are lower bounds)" if bound
             else ")") + ":")
    for k, sec in (("cold", cold["first_s"]), ("warm_cache", again["first_s"]),
                   ("warm", again["warm_s"])):
        rows[f"{k}_vs_rk45_equal_accuracy"] = dict(jaxdrill_s=sec, rk45_s=eq["wall_s"],
                                                   rk45_step_s=h_eq,
                                                   ratio=eq["wall_s"] / sec,
                                                   lower_bound=bound)
        print(f"  {k:<11} {sec:8.2f} s   {'>= ' if bound else ''}{eq['wall_s'] / sec:.1f}x")
    # a less accurate step between the accurate one and the next larger one tried bounds the
    # ratio from below wherever the accuracy is reached in between
    coarser = [h for h in rk if h > h_eq and not rk[h]["as_accurate"]]
    if not bound and coarser:
        h_lo = min(coarser)
        print(f"  (RK45 at {h_lo * 1e3:g} ms is less accurate, so any step as accurate costs more "
              f"than {rk[h_lo]['wall_s']:.0f} s: cold >= "
              f"{rk[h_lo]['wall_s'] / cold['first_s']:.1f}x)")
        rows["cold_vs_rk45_equal_accuracy"]["lower_bound_ratio"] = (
            rk[h_lo]["wall_s"] / cold["first_s"])
    if a.json:
        info = dict(machine=platform.processor() or platform.machine(), cpus=os.cpu_count(),
                    jax=jax.__version__, command="python " + " ".join(sys.argv))
        Path(a.json).write_text(json.dumps(dict(
            info=info, n=cold["n"], t1=a.t1, dt=a.dt, rk45={f"{h:g}": r for h, r in rk.items()},
            rk45_span_s=a.rk_span,
            cold=cold, warm_cache=again, rows=rows, rel_max_error=err,
            load_avg=os.getloadavg()), indent=1, default=str))
    return rows


if __name__ == "__main__":
    main()
