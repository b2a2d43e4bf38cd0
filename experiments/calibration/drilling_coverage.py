"""Drilling truth recovery (mu_k, k_WOB from 10 min of 1 Hz surface data) and the coverage of
the Gauss-Newton 95 % intervals over noise draws (issue 5).

    python experiments/calibration/drilling_coverage.py recovery --json OUT.json
    python experiments/calibration/drilling_coverage.py coverage --draws 30 --json OUT.json

Both: the Hebron-like string (seed 000; ``--elements 130`` for 130 m elements = 20 elements,
default the 5-element model), drilling on bottom from rest (WOB 50 kN at t = 0) with rotary
speed and ROP steps, synthetic 1 Hz hookload and torque from the simulator at the true
parameters plus white noise (5 kN, 200 N m), 3 nulls and 2 spikes (±20 std) per channel.
Fitted: ``mu.open_hole`` (μ_k open hole, μ_s = 1.2 μ_k), ``k_wob`` (factor on the base k_WOB)
and ``block_weight``; truth 0.30 / 1.25 / 330 kN, start 0.25 / 1.0 / 300 kN; LM.

``recovery``: 600 s log, ``--seeds`` noise draws, relative errors. ``coverage``: ``--duration``
(default 60 s) log, ``--draws`` noise draws (one compilation), empirical coverage of the
nominal 95 % interval x ± 1.96 std per parameter, with its binomial standard error.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", ".."))

import jaxdrill as jd  # noqa: E402
from calibration import dynamic as dyn  # noqa: E402
from calibration.losses import ChannelSpec  # noqa: E402
from calibration.params import ParamSet  # noqa: E402
from jaxdrill.examples import hebron_like  # noqa: E402
from jaxdrill.units import to_si as si  # noqa: E402

NOISE = {"hookload": 5e3, "torque": 200.0}
CHANNELS = [ChannelSpec("hookload", scale=NOISE["hookload"]),
            ChannelSpec("torque", scale=NOISE["torque"])]
NAMES = ["mu.open_hole", "k_wob", "block_weight"]
TRUTH = np.array([0.30, 1.25, 3.3e5])
WOB0 = 5e4


def drive(duration):
    f = duration / 600.0
    return jd.drive_from_phases([
        jd.Phase("drill", 200 * f, si(30, "m_per_h"), si(120, "rpm"), ramp=20 * f),
        jd.Phase("drill", 200 * f, si(45, "m_per_h"), si(160, "rpm"), ramp=10 * f),
        jd.Phase("drill", 200 * f, si(20, "m_per_h"), si(80, "rpm"), ramp=10 * f)])


def setup(element_length=None):
    base = hebron_like(element_length=element_length, block_weight=3e5)
    ps = ParamSet(NAMES, base)
    return base, ps, ps.apply(base, TRUTH)


def one_fit(base, ps, truth_model, duration, seed, dt=1e-2, noisy=True, max_iter=15):
    log = dyn.synthetic_log(truth_model, drive(duration), duration, dt=dt, wob0=WOB0,
                            noise=NOISE if noisy else None, seed=max(seed, 0),
                            nulls=3 if noisy else 0, spikes=2 if noisy else 0)
    wins = dyn.prepare(log, [dyn.Window(0.0, duration, "drill", on_bottom=True, wob0=WOB0)],
                       CHANNELS, spinup=0.0)
    prob = dyn.Problem(base, ps, wins, CHANNELS, dt=dt)
    return dyn.fit(prob, "lm", max_iter=max_iter, ftol=1e-6, stats=False)


def recovery(a):
    base, ps, tm = setup(a.elements)
    rows = []
    for seed in a.seeds:
        t = time.perf_counter()
        r = one_fit(base, ps, tm, a.duration, seed, noisy=seed >= 0)
        err = r.x / TRUTH - 1
        rows.append({"seed": seed, "x": r.x.tolist(), "std": r.std.tolist(),
                     "rel_err": err.tolist(), "loss0": r.loss0, "loss": r.loss,
                     "n_iter": r.n_iter, "wall_s": time.perf_counter() - t,
                     "within_5pct": bool(np.all(np.abs(err) < 0.05)),
                     "within_2std": (np.abs(r.x - TRUTH) < 2 * r.std).tolist()})
        print(f"seed {seed}: " + ", ".join(f"{n} {x:.5g} ({e:+.2%}, std {s:.2g})" for n, x, e, s
                                           in zip(NAMES, r.x, err, r.std))
              + f"; loss {r.loss0:.3g} -> {r.loss:.4g}, {r.n_iter} it, "
              f"{rows[-1]['wall_s']:.0f} s", flush=True)
    return {"case": "recovery", "n_elements": int(base.n), "duration_s": a.duration,
            "names": NAMES, "truth": TRUTH.tolist(), "rows": rows}


def coverage(a):
    base, ps, tm = setup(a.elements)
    hits, rows = [], []
    t0 = time.perf_counter()
    for k in range(a.draws):
        r = one_fit(base, ps, tm, a.duration, 1000 + k, max_iter=8)
        inside = np.abs(r.x - TRUTH) <= 1.96 * r.std
        hits.append(inside)
        rows.append({"seed": 1000 + k, "x": r.x.tolist(), "std": r.std.tolist(),
                     "inside": inside.tolist(), "loss": r.loss, "n_iter": r.n_iter})
        print(f"draw {k}: inside {inside.astype(int)}  x {np.round(r.x, 5)}", flush=True)
    hits = np.array(hits)
    cov = hits.mean(0)
    se = np.sqrt(0.95 * 0.05 / a.draws)
    x = np.array([r["x"] for r in rows])
    std = np.array([r["std"] for r in rows])
    out = {"case": "coverage", "n_elements": int(base.n), "duration_s": a.duration,
           "draws": a.draws, "names": NAMES, "truth": TRUTH.tolist(),
           "coverage_95": cov.tolist(), "binomial_se_at_95": se,
           "joint_coverage_all3": float(hits.all(1).mean()),
           "spread_std_of_estimates": x.std(0, ddof=1).tolist(),
           "mean_reported_std": std.mean(0).tolist(),
           "bias": (x.mean(0) - TRUTH).tolist(), "wall_s": time.perf_counter() - t0,
           "rows": rows}
    for i, n in enumerate(NAMES):
        print(f"{n}: coverage {cov[i]:.2f} (nominal 0.95 ± {se:.2f}); std of estimates "
              f"{out['spread_std_of_estimates'][i]:.3g}, mean reported std "
              f"{out['mean_reported_std'][i]:.3g}")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=["recovery", "coverage"])
    ap.add_argument("--elements", type=float, default=None,
                    help="element length [m] (130: 20 elements; default: 5 elements)")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--seeds", type=int, nargs="+", default=[-1, 0, 1, 2],
                    help="noise seeds for recovery (-1: noise-free)")
    ap.add_argument("--draws", type=int, default=30)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    if a.duration is None:
        a.duration = 600.0 if a.what == "recovery" else 60.0
    out = recovery(a) if a.what == "recovery" else coverage(a)
    out["command"] = " ".join(["python"] + sys.argv)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
