"""Speed at equal accuracy (issue 18): jaxdrill first and second order, LSODA, fixed-step RK45.

The stick-slip case of ``core.py`` (2500 m string, 60° well, 50 rpm; the bit sticks about half
of the time from t ≈ 12 s). Two quantities a user reads off a stick-slip run, on a 5 ms output
grid after t = 20 s:
- the peak bit speed (the mean of the per-cycle maxima of bit speed: one maximum per slip
  phase, a cycle ending where the bit sticks);
- the mean surface torque;
- the peak bit speed of the first slip (after the first stick): the later cycles of this case
  are irregular, so the mean peak does not settle as dt -> 0, while a solution over the first
  seconds from a fixed start does (see :func:`first_slip_peak`);
- the peak of the first slip above 1.5 x the surface speed (:func:`first_overshoot_peak`),
  for N = 498, where the bit first creeps instead of sticking.
Reference: the second-order step at ``--ref-dt`` (0.1 ms). For each method and step (or
tolerance) the error of both against the reference and the wall time (jaxdrill: first call
including compilation, and the best warm call). "Time at equal accuracy" is the cheapest run
of a method whose peak bit speed is within 2 % and mean torque within 0.5 % of the reference.

    python experiments/benchmarks/order.py --n 20 63 --json experiments/benchmarks/order.json
    python experiments/benchmarks/order.py --n 20 --span 40 --no-baselines   # quick

``--traces F.npz`` keeps every run's two channels, so a metric can be recomputed later.

The baselines (scipy LSODA with a banded Jacobian, Dormand-Prince at fixed 1 ms and 0.5 ms)
run on tests/references/numpy_model.py, which is the first-order scheme's right-hand side
(checked to 1e-10 against jaxdrill.forces.vector_field by tests/test_numpy_model.py).
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import core  # noqa: E402

import jaxdrill as jd  # noqa: E402

OUT_DT = 0.005  # [s] output grid
T_FROM = 20.0  # [s] start of the statistics window
RPM = 30.0 / np.pi
CHANNELS = ("surface_torque", "bit_speed")  # what every method of the table returns


def first_slip_peak(wb):
    """Peak bit speed [rpm] of the first slip: the maximum of bit speed between the end of the
    first stick (speed below 1 rpm, after the start-up) and the next one. A solution over a few
    seconds from a fixed start converges as dt -> 0, whereas the later cycles of this case are
    irregular (small differences grow from cycle to cycle), so their mean peak does not."""
    w = np.asarray(wb) * RPM
    moving = np.flatnonzero(w > 1.0)
    if moving.size == 0:
        return float("nan")
    stuck = np.flatnonzero((w < 1.0) & (np.arange(w.size) > moving[0]))
    if stuck.size == 0:
        return float("nan")
    after = stuck[0] + np.flatnonzero(w[stuck[0]:] > 1.0)
    if after.size == 0:
        return float("nan")
    again = after[0] + np.flatnonzero(w[after[0]:] < 1.0)
    end = again[0] if again.size else w.size
    return float(w[after[0]:end].max())


def first_overshoot_peak(wb, surface_rpm):
    """Peak bit speed [rpm] of the first slip that overshoots the surface speed by half: the
    maximum of bit speed over the first interval where it exceeds 1.5 x ``surface_rpm``,
    whether the bit stuck before it or not. Like :func:`first_slip_peak` a solution over the
    first seconds from a fixed start. At N = 498 the bit first creeps at about 1.6 rpm for
    tens of seconds instead of sticking, so there ``first_slip_peak`` reads the creep and this
    reads the first real slip. (The two read the same slip at N = 20 and 124; at N = 63 and
    249 the break-away at start-up already overshoots, 85 and 108 rpm in the references.)"""
    w = np.asarray(wb) * RPM
    above = np.flatnonzero(w > 1.5 * surface_rpm)
    if above.size == 0:
        return float("nan")
    below = above[0] + np.flatnonzero(w[above[0]:] <= 1.5 * surface_rpm)
    end = below[0] if below.size else w.size
    return float(w[above[0]:end].max())


def stats(tq, wb):
    """(peak bit speed [rpm], mean surface torque [N m], cycles) after T_FROM."""
    t = np.arange(len(wb)) * OUT_DT
    sel = t >= T_FROM
    w, q = np.asarray(wb)[sel] * RPM, np.asarray(tq)[sel]
    stuck = w < 1.0
    # slip phases: runs of not-stuck between stuck samples; their maxima
    edges = np.flatnonzero(np.diff(stuck.astype(int)) != 0) + 1
    peaks = [seg.max() for seg, st in zip(np.split(w, edges), np.split(stuck, edges))
             if not st[0] and seg.size > 5]
    if len(peaks) > 2:  # drop the (possibly cut) first and last slip of the window
        peaks = peaks[1:-1]
    peak = float(np.mean(peaks)) if peaks else float(w.max())
    return peak, float(q.mean()), len(peaks)


def jax_runs(model, y0, drive, span, dt, order, repeat=1):
    ts = jnp.asarray(np.arange(0.0, span + 1e-9, OUT_DT))
    solver = jd.SemiImplicit(order=order)

    @jax.jit
    def f(m, d, y):
        # the two channels the baselines compute, as a user asks for them (saving every
        # channel on the 5 ms grid costs 1.2 of 3.5 s at N = 249, 30 s, 2.5 ms)
        r = jd.simulate(m, d, span, dt=dt, y0=y, ts=ts, solver=solver, channels=CHANNELS)
        return r.channels["surface_torque"], r.channels["bit_speed"]

    t = time.perf_counter()
    tq, wb = jax.block_until_ready(f(model, drive, y0))
    first = time.perf_counter() - t
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(f(model, drive, y0))
        best = min(best, time.perf_counter() - t)
    return np.asarray(tq), np.asarray(wb), first, best


def row(method, setting, tq, wb, ref, first, warm):
    peak, mean, cycles = stats(tq, wb)
    first_peak = first_slip_peak(wb)
    over_peak = first_overshoot_peak(wb, core.RPM)
    e_peak, e_mean = abs(peak / ref[0] - 1), abs(mean / ref[1] - 1)
    e_first, e_over = abs(first_peak / ref[3] - 1), abs(over_peak / ref[4] - 1)
    return dict(method=method, setting=setting, peak_rpm=peak, mean_torque=mean, cycles=cycles,
                first_slip_peak_rpm=first_peak, err_first_slip_peak=e_first,
                first_overshoot_peak_rpm=over_peak, err_first_overshoot_peak=e_over,
                err_peak=e_peak, err_mean_torque=e_mean, first_s=first, warm_s=warm,
                within=bool(e_peak <= 0.02 and e_mean <= 0.005),
                within_first=bool(e_first <= 0.02 and e_mean <= 0.005),
                within_overshoot=bool(e_over <= 0.02 and e_mean <= 0.005))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[20, 63])
    ap.add_argument("--span", type=float, default=60.0, help="simulated time [s]")
    ap.add_argument("--ref-dt", type=float, default=1e-4)
    ap.add_argument("--dts", type=float, nargs="*", default=[1e-2, 5e-3, 2.5e-3, 1e-3, 5e-4],
                    help="jaxdrill steps [s] (none: only the reference and the baselines)")
    ap.add_argument("--rtols", type=float, nargs="*", default=[1e-4, 1e-5, 1e-6])
    ap.add_argument("--rk-steps", type=float, nargs="*", default=[1e-3, 5e-4])
    ap.add_argument("--rpm", type=float, default=None,
                    help="surface speed [rpm] (default: core.py's 50 rpm)")
    ap.add_argument("--no-baselines", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--traces", default=None,
                    help="save every run's surface torque and bit speed to this .npz")
    a = ap.parse_args(argv)
    core.SAVE_EVERY = OUT_DT  # the baselines' output grid
    if a.rpm is not None:
        core.RPM = a.rpm
    rows, traces = [], {}
    for n_target in a.n:
        model, y0, drive = core.build(n_target)
        n = model.n
        tq, wb, first, _ = jax_runs(model, y0, drive, a.span, a.ref_dt, 2, repeat=0)
        ref = stats(tq, wb) + (first_slip_peak(wb), first_overshoot_peak(wb, core.RPM))
        traces[f"N{n} reference"] = np.stack([tq, wb])
        print(f"N={n}: reference (order 2, dt {a.ref_dt:g}): peak {ref[0]:.2f} rpm over "
              f"{ref[2]} cycles, first slip {ref[3]:.2f} rpm, first overshoot {ref[4]:.2f} rpm, "
              f"mean torque {ref[1]:.1f} N m ({first:.1f} s)", flush=True)
        here = []

        def add(method, setting, tq, wb, first, warm):
            here.append(row(method, setting, tq, wb, ref, first, warm))
            traces[f"N{n} {method} {setting}"] = np.stack([tq, wb])
            return here[-1]

        for order in (1, 2):
            for dt in a.dts:
                tq, wb, first, warm = jax_runs(model, y0, drive, a.span, dt, order)
                print(_fmt(add(f"jaxdrill order {order}", f"dt {dt:g}", tq, wb, first, warm)),
                      flush=True)
        if not a.no_baselines:
            for rtol in a.rtols:
                t = time.perf_counter()
                try:
                    tq, wb, wall, _ = core.lsoda(model, y0, drive, a.span, rtol)
                except RuntimeError as err:
                    print(f"LSODA rtol {rtol:g}: {err}")
                    continue
                print(_fmt(add("LSODA (banded)", f"rtol {rtol:g}", tq, wb, wall, wall)),
                      f"({time.perf_counter() - t:.0f} s)", flush=True)
            for h in a.rk_steps:
                try:
                    tq, wb, wall = core.rk45_fixed(model, y0, drive, a.span, h=h)
                except RuntimeError as err:
                    print(f"RK45 h {h:g}: {err}")
                    continue
                print(_fmt(add("RK45 fixed", f"h {h:g}", tq, wb, wall, wall)), flush=True)
        for r in here:
            r.update(n_elements=n, ref_peak_rpm=ref[0], ref_mean_torque=ref[1])
        rows += here
        _summary(here, n)
    if a.json:
        info = dict(machine=platform.processor() or platform.machine(), jax=jax.__version__,
                    cpus=os.cpu_count(), span_s=a.span, ref_dt=a.ref_dt, out_dt=OUT_DT,
                    t_from=T_FROM, command="python " + " ".join(sys.argv))
        Path(a.json).write_text(json.dumps(dict(info=info, rows=rows), indent=1))
    if a.traces:
        np.savez_compressed(a.traces, **traces)
    return rows


def _fmt(r):
    ok = "ok" if r["within"] else "  "
    return (f"  {ok} {r['method']:<18} {r['setting']:<11} peak {r['peak_rpm']:7.2f} rpm "
            f"({100 * r['err_peak']:5.2f} %), first slip {r['first_slip_peak_rpm']:7.2f} rpm "
            f"({100 * r['err_first_slip_peak']:5.2f} %), first overshoot "
            f"{r['first_overshoot_peak_rpm']:7.2f} rpm ({100 * r['err_first_overshoot_peak']:5.2f}"
            f" %), mean torque err "
            f"{100 * r['err_mean_torque']:6.3f} %,"
            f" first {r['first_s']:6.2f} s, warm {r['warm_s']:7.3f} s")


def _summary(rows, n):
    for key, what in (("within", "mean peak"), ("within_first", "first-slip peak"),
                      ("within_overshoot", "first-overshoot peak")):
        print(f"N={n}: cheapest run within 2 % ({what}) and 0.5 % mean torque:")
        for method in dict.fromkeys(r["method"] for r in rows):
            ok = [r for r in rows if r["method"] == method and r[key]]
            if ok:
                b = min(ok, key=lambda r: r["warm_s"])
                print(f"  {method:<18} {b['setting']:<11} warm {b['warm_s']:.3f} s "
                      f"(first {b['first_s']:.2f} s)")
            else:
                print(f"  {method:<18} none of the settings tried")


if __name__ == "__main__":
    main()
