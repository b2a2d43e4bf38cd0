"""Calibration speed benchmark (issue 5): JAX Jacobians vs finite differences, same optimiser.

    python experiments/benchmarks/calibration.py --json experiments/benchmarks/calibration_full.json
    python experiments/benchmarks/calibration.py --quick --json /tmp/calibration_quick.json

Case: the Hebron-like string with 130 m elements (20 elements, 2600 m, 60 deg hold, shoe
1500 m), drilling for ``duration`` s (600 s = 10 min; ``--quick``: 120 s) at 1 Hz with rotary
speed and ROP steps, synthetic surface log (hookload, torque) made by the simulator with the
true parameters plus white noise (5 kN, 200 N m). Fits:

- p = 4: ``mu.open_hole``, ``mu.cased_hole``, ``k_wob``, ``block_weight``.
- p = 20: ``mu.elements[i]`` for the 18 elements 2..19 (per-element friction), ``k_wob``,
  ``block_weight``. Per-element friction is not resolvable from two surface channels (only
  combinations are); this is a speed case, both runs end at the same (noise-floor) loss.

Each fit is ``scipy.optimize.least_squares(method="trf")`` on the residual of
:class:`calibration.dynamic.Problem` (jitted, ``diffrax.ForwardMode``), with identical
tolerances, fed (a) the JAX Jacobian (``jax.jacfwd`` through ``ForwardMode``; for p = 20 the
reverse-mode alternative, one ``jax.vjp`` per residual row, is far more expensive for a
least-squares Jacobian of n >> p rows and is timed per gradient only) or (b) ``jac="2-point"``
finite differences on the same jitted residual. Compilation is done (and timed) before the
fits. Besides each fit's wall time, every residual evaluation's loss is recorded with its time,
giving the time each fit first came within 1e-3 / 1e-4 / 1e-5 (relative) of the better final
loss: where the per-element friction is not resolvable (p = 20) the two stop at different
points of a flat valley, and the wall-time ratio then mostly compares stopping rules.
BLAS threads are pinned to 1 (set before numpy is imported); XLA keeps its default CPU
threading, with jaxdrill's loop-hoisting setting (jaxdrill/_xla.py) applied at import.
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

import jax  # noqa: E402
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
WOB0 = 5e4


def drilling_drive(duration: float) -> jd.Drive:
    """From rest: ramp to 120 rpm / 30 m/h, then rpm and ROP steps (fractions of duration)."""
    f = duration / 600.0
    return jd.drive_from_phases([
        jd.Phase("drill", 200 * f, si(30, "m_per_h"), si(120, "rpm"), ramp=20 * f),
        jd.Phase("drill", 200 * f, si(45, "m_per_h"), si(160, "rpm"), ramp=10 * f),
        jd.Phase("drill", 200 * f, si(20, "m_per_h"), si(80, "rpm"), ramp=10 * f)])


def case(p: int, duration: float, dt: float, seed: int = 0):
    base = hebron_like(element_length=130.0, block_weight=3e5)
    assert base.n == 20, base.n
    if p == 4:
        names = ["mu.open_hole", "mu.cased_hole", "k_wob", "block_weight"]
        truth = np.array([0.30, 0.22, 1.25, 3.3e5])
    else:
        els = list(range(2, 20))
        names = [f"mu.elements[{i}]" for i in els] + ["k_wob", "block_weight"]
        mu_el = 0.25 + 0.06 * np.sin(np.arange(len(els)))
        truth = np.concatenate([mu_el, [1.25, 3.3e5]])
    ps = ParamSet(names, base)
    true_model = ps.apply(base, truth)
    drive = drilling_drive(duration)
    log = dyn.synthetic_log(true_model, drive, duration, dt=dt, wob0=WOB0, noise=NOISE,
                            seed=seed)
    wins = dyn.prepare(log, [dyn.Window(0.0, duration, "drill", on_bottom=True, wob0=WOB0)],
                       CHANNELS, spinup=0.0)
    prob = dyn.Problem(base, ps, wins, CHANNELS, dt=dt)
    return prob, ps, truth


def _timed(f, *a, reps=1):
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        out = f(*a)
        jax.block_until_ready(out)
        best = min(best, time.perf_counter() - t)
    return out, best


def run_case(p: int, duration: float, dt: float, tol: float, max_nfev: int,
             variants=("jax_eager", "fd"), x_scale="1.0") -> dict:
    from scipy.optimize import least_squares

    t = time.perf_counter()
    prob, ps, truth = case(p, duration, dt)
    setup = time.perf_counter() - t
    z0 = ps.to_free(ps.initial())
    # compile (and time one call of each after compilation)
    t = time.perf_counter()
    prob.residual(z0)
    c_res = time.perf_counter() - t
    t = time.perf_counter()
    prob.jacobian(z0)
    c_jac = time.perf_counter() - t
    _, t_res = _timed(prob.residual, z0, reps=2)
    _, t_jac = _timed(prob.jacobian, z0, reps=1)
    t = time.perf_counter()
    prob.value_and_grad(z0)
    c_vg = time.perf_counter() - t
    _, t_vg = _timed(prob.value_and_grad, z0, reps=1)
    n_rows = int(np.asarray(prob.batch.mask).size)
    out = {"p": p, "names": ps.names, "truth": truth.tolist(), "start": ps.initial().tolist(),
           "duration_s": duration, "dt_s": dt, "n_elements": int(prob.model.n),
           "n_residuals": n_rows, "n_used": prob.n_used, "setup_s": setup,
           "compile_residual_s": c_res - t_res, "compile_jacfwd_s": c_jac - t_jac,
           "compile_grad_s": c_vg - t_vg, "residual_s": t_res, "jacfwd_s": t_jac,
           "reverse_grad_s": t_vg, "jacfwd_over_residual": t_jac / t_res,
           "reverse_grad_over_residual": t_vg / t_res,
           "reverse_jacobian_estimate_s": t_vg * prob.n_used,
           "fd_jacobian_estimate_s": t_res * p}
    print(f"p={p}: residual {t_res:.2f} s, jacfwd {t_jac:.2f} s "
          f"({t_jac / t_res:.2f}x), reverse grad {t_vg:.2f} s ({t_vg / t_res:.2f}x)", flush=True)
    t = time.perf_counter()
    prob.residual_and_jacobian(z0)
    c_rj = time.perf_counter() - t
    _, t_rj = _timed(prob.residual_and_jacobian, z0, reps=1)
    out["compile_res_jac_s"] = c_rj - t_rj
    out["res_jac_s"] = t_rj
    kw = dict(method="trf", ftol=tol, xtol=tol, gtol=tol, max_nfev=max_nfev,
              x_scale=x_scale if x_scale == "jac" else float(x_scale))
    out["x_scale"] = x_scale
    traces = {}
    for label in variants:
        prob.n_fev = prob.n_jev = 0
        cache = {}
        trace = traces[label] = []  # (seconds since the fit started, loss) of every evaluation
        t_start = [0.0]

        def record(r):
            trace.append((time.perf_counter() - t_start[0],
                          float(0.5 * np.sum(np.asarray(r) ** 2) / prob.n_used)))
            return r

        def fun_eager(z):
            r, J = prob.residual_and_jacobian(z)
            cache["z"], cache["J"] = np.array(z), J
            return record(r)

        def fun_plain(z):
            return record(prob.residual(z))

        def jac_eager(z):
            if "z" in cache and np.array_equal(cache["z"], z):
                return cache["J"]
            return prob.jacobian(z)

        fun, jac = {"jax": (fun_plain, prob.jacobian), "jax_eager": (fun_eager, jac_eager),
                    "fd": (fun_plain, "2-point")}[label]
        t = t_start[0] = time.perf_counter()
        sol = least_squares(fun, z0, jac=jac, **kw)
        wall = time.perf_counter() - t
        x = np.asarray(ps.to_natural(sol.x))
        loss = float(0.5 * np.sum(sol.fun**2) / prob.n_used)
        out[label] = {"wall_s": wall, "loss": loss, "loss0": prob.loss(z0),
                      "iterations_njev": int(sol.njev), "nfev_optimiser": int(sol.nfev),
                      "residual_calls": prob.n_fev - 1, "jacobian_calls": prob.n_jev,
                      "status": int(sol.status), "message": str(sol.message),
                      "x": x.tolist(),
                      "rel_err_k_wob": float(x[-2] / truth[-2] - 1),
                      "rel_err_block_weight": float(x[-1] / truth[-1] - 1)}
        print(f"  {label}: {wall:.1f} s, loss {loss:.6g}, {sol.njev} jac, "
              f"{prob.n_fev - 1} residual calls, {sol.message}", flush=True)
    # time to reach the better of the final losses within a tolerance: stopping rules differ
    # between the two (in a flat valley one may take many tiny steps after the other stopped)
    best = min(out[lab]["loss"] for lab in variants)
    for lab in variants:
        for tol_rel in (1e-3, 1e-4, 1e-5):
            hit = [t for t, v in traces[lab] if v <= best * (1 + tol_rel)]
            out[lab][f"time_to_loss_within_{tol_rel:g}_s"] = hit[0] if hit else None
    for lab in variants:
        if lab != "fd" and "fd" in out:
            out[f"ratio_fd_over_{lab}"] = out["fd"]["wall_s"] / out[lab]["wall_s"]
            out[f"loss_rel_diff_{lab}"] = abs(out["fd"]["loss"] - out[lab]["loss"]) / out[lab][
                "loss"]
            for tol_rel in (1e-3, 1e-4, 1e-5):
                k = f"time_to_loss_within_{tol_rel:g}_s"
                a_, b_ = out["fd"][k], out[lab][k]
                out[f"ratio_fd_over_{lab}_to_loss_within_{tol_rel:g}"] = (
                    a_ / b_ if a_ is not None and b_ is not None else None)
    return out


def table(res: dict) -> str:
    names = {"jax": "jax.jacfwd (ForwardMode), residual and Jacobian calls separate",
             "jax_eager": "jax.jacfwd (ForwardMode), residual + Jacobian in one pass",
             "fd": "2-point finite differences"}
    rows = ["| p | Jacobian | wall [s] | Jacobians | residual calls | final loss | "
            "FD / this | to within 1e-4 of the best loss [s] | FD / this there |",
            "|---|---|---|---|---|---|---|---|---|"]
    for c in res["cases"]:
        for lab in names:
            if lab not in c:
                continue
            r = c[lab]
            ratio = c.get(f"ratio_fd_over_{lab}")
            tt = r.get("time_to_loss_within_0.0001_s")
            rt = c.get(f"ratio_fd_over_{lab}_to_loss_within_0.0001")
            rows.append(f"| {c['p']} | {names[lab]} | {r['wall_s']:.1f} | {r['jacobian_calls']} "
                        f"| {r['residual_calls']} | {r['loss']:.6f} | "
                        f"{'' if ratio is None else f'{ratio:.2f}x'} | "
                        f"{'-' if tt is None else f'{tt:.1f}'} | "
                        f"{'' if rt is None else f'{rt:.2f}x'} |")
    rows.append("")
    rows.append("| p | residual [s] | jacfwd [s] (x residual) | residual+jacfwd [s] | reverse "
                "grad [s] (x residual) | compile res / jacfwd / grad [s] |")
    rows.append("|---|---|---|---|---|---|")
    for c in res["cases"]:
        rows.append(f"| {c['p']} | {c['residual_s']:.2f} | {c['jacfwd_s']:.2f} "
                    f"({c['jacfwd_over_residual']:.2f}) | {c['res_jac_s']:.2f} | "
                    f"{c['reverse_grad_s']:.2f} ({c['reverse_grad_over_residual']:.2f}) | "
                    f"{c['compile_residual_s']:.1f} / {c['compile_jacfwd_s']:.1f} / "
                    f"{c['compile_grad_s']:.1f} |")
    return "\n".join(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="120 s log instead of 600 s, max_nfev 10 (unless given)")
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--p", type=int, nargs="+", default=[4, 20], choices=[4, 20])
    ap.add_argument("--dt", type=float, default=1e-2, help="simulator step [s]")
    ap.add_argument("--tol", type=float, default=1e-6, help="least_squares ftol=xtol=gtol")
    ap.add_argument("--max-nfev", type=int, default=30)
    ap.add_argument("--x-scale", default="1.0",
                    help="least_squares x_scale for both fits: a number (default 1) or 'jac'")
    ap.add_argument("--variants", default="jax_eager,fd",
                    help="comma list of jax, jax_eager, fd")
    a = ap.parse_args(argv)
    duration = 120.0 if a.quick else 600.0
    if a.quick and a.max_nfev == 30:
        a.max_nfev = 10
    res = {"command": " ".join([os.path.basename(sys.executable)] + sys.argv),
           "machine": platform.platform(), "cpu_count": os.cpu_count(),
           "jax": jax.__version__, "blas_threads": 1, "cases": []}
    for p in a.p:
        res["cases"].append(run_case(p, duration, a.dt, a.tol, a.max_nfev,
                                     a.variants.split(","), a.x_scale))
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(res, fh, indent=1)
    print(table(res))
    return res


if __name__ == "__main__":
    main()
