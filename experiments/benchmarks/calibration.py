"""Calibration speed benchmark (issue 5): JAX Jacobians vs finite differences, same optimiser.

    cd experiments/benchmarks
    python calibration.py --max-nfev 40 --json calibration_prior.json   # p = 4 and 20, ~6 min
    python calibration.py --quick --json /tmp/calibration_quick.json    # 120 s log
    python calibration.py --table calibration_prior.json                # tables of a JSON

Case: the Hebron-like string with 130 m elements (20 elements, 2600 m, 60 deg hold, shoe
1500 m), drilling for ``duration`` s (600 s = 10 min; ``--quick``: 120 s) at 1 Hz with rotary
speed and ROP steps, synthetic surface log (hookload, torque) made by the simulator with the
true parameters plus white noise (5 kN, 200 N m). Fits:

- p = 4: ``mu.open_hole``, ``mu.cased_hole``, ``k_wob``, ``block_weight``.
- p = 20: ``mu.elements[i]`` for the 18 elements 2..19 (per-element friction), ``k_wob``,
  ``block_weight``. Two surface channels resolve only combinations of per-element friction, so
  each of the 18 carries a Gaussian prior (``--prior-sd``, default 0.05 around the base value,
  the start): the fit is the maximum a posteriori estimate, as an engineer would run it.
  ``--prior-sd 0`` gives the unregularised case of earlier runs, a flat valley in which the two
  fits stop at different points.

Each fit is ``scipy.optimize.least_squares(method="trf")`` on the residual of
:class:`calibration.dynamic.Problem` (jitted, ``diffrax.ForwardMode``), with identical
tolerances, fed (a) the JAX Jacobian (``jax.jacfwd`` through ``ForwardMode``; for p = 20 the
reverse-mode alternative, one ``jax.vjp`` per residual row, is far more expensive for a
least-squares Jacobian of n >> p rows and is timed per gradient only) or (b) finite differences
on the same jitted residual: ``jac="2-point"`` (variant ``fd``, p residual runs per Jacobian) or
``jac="3-point"`` (``fd3``, 2p runs; second-order accurate, the baseline that follows the JAX
fit's path where the 2-point Jacobian's error sends its fit elsewhere). Compilation is done
(and timed) before the fits. Besides each fit's wall time, every residual evaluation's loss
is recorded with its time, giving the time each fit first came within 1e-3 / 1e-4 / 1e-5
(relative) of the better final loss, and the time each first reached the loss both reach (the
worse of the two final losses): the two fits need not stop at the same point, so the wall-time
ratio alone partly compares where they stopped.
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


def case(p: int, duration: float, dt: float, seed: int = 0, prior_sd: float = 0.0):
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
    # a Gaussian prior on the per-element friction (mean: the base value, the fits' start)
    # makes the p = 20 problem well posed: the data move the combinations they resolve
    prior = ({nm: (float(x), prior_sd) for nm, x in zip(names, ps.initial())
              if nm.startswith("mu.elements")} if prior_sd > 0 else None)
    prob = dyn.Problem(base, ps, wins, CHANNELS, dt=dt, prior=prior)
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
             variants=("jax_eager", "fd"), x_scale="1.0", prior_sd: float = 0.0,
             seed: int = 0) -> dict:
    from scipy.optimize import least_squares

    t = time.perf_counter()
    prob, ps, truth = case(p, duration, dt, seed=seed, prior_sd=prior_sd)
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
    n_rows = prob.n_data + len(prob.prior)
    out = {"p": p, "prior_sd": prior_sd, "noise_seed": seed, "names": ps.names,
           "truth": truth.tolist(), "start": ps.initial().tolist(),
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
    # Problem.jacobian is the residual_and_jacobian pass (one compiled function, since session
    # 7; earlier JSONs timed a separate jacfwd): the second compile here is then a cache hit
    t = time.perf_counter()
    prob.residual_and_jacobian(z0)
    c_rj = time.perf_counter() - t
    _, t_rj = _timed(prob.residual_and_jacobian, z0, reps=1)
    out["compile_res_jac_s"] = c_rj - t_rj
    out["res_jac_s"] = t_rj
    kw = dict(method="trf", ftol=tol, xtol=tol, gtol=tol, max_nfev=max_nfev,
              x_scale=x_scale if x_scale == "jac" else float(x_scale))
    out["x_scale"] = x_scale
    out["tol"] = tol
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
                    "fd": (fun_plain, "2-point"), "fd3": (fun_plain, "3-point")}[label]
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
    for lab in variants:
        out[lab]["trace"] = traces[lab]
    add_ratios(out, variants)
    return out


FD_VARIANTS = ("fd", "fd3")


def add_ratios(case: dict, variants) -> None:
    """From the fits' traces: the time each first came within 1e-3 / 1e-4 / 1e-5 of the better
    final loss and reached the loss both reach (the worse final loss; exactly, to 1e-9, within
    the fits' own ftol, and within 1e-3 / 1e-4), and FD / JAX ratios of these and of the wall
    times. "Within ftol" is the headline: two losses that differ by less than the tolerance
    both fits stop at are the same loss to those fits."""
    best = min(case[lab]["loss"] for lab in variants)
    common = max(case[lab]["loss"] for lab in variants)
    case["common_loss"] = common
    for lab in variants:
        r = case[lab]
        for tol in (1e-3, 1e-4, 1e-5):
            hit = [t for t, v in r["trace"] if v <= best * (1 + tol)]
            r[f"time_to_loss_within_{tol:g}_s"] = hit[0] if hit else None
        for k, tol in (("", 1e-9), ("_within_0.001", 1e-3), ("_within_0.0001", 1e-4),
                       ("_within_ftol", case.get("tol", 1e-6))):
            hit = [t for t, v in r["trace"] if v <= common * (1 + tol)]
            r[f"time_to_common_loss{k}_s"] = hit[0] if hit else None
    keys = ([f"_to_loss_within_{tol:g}" for tol in (1e-3, 1e-4, 1e-5)]
            + [f"_to_common_loss{k}" for k in ("", "_within_0.001", "_within_0.0001",
                                                "_within_ftol")])
    # each finite-difference baseline (fd: 2-point, fd3: 3-point) against each JAX variant
    for lab in variants:
        if lab in FD_VARIANTS or "fd" not in case:
            continue
        case[f"ratio_fd_over_{lab}"] = case["fd"]["wall_s"] / case[lab]["wall_s"]
        case[f"loss_rel_diff_{lab}"] = abs(case["fd"]["loss"] - case[lab]["loss"]) / case[lab][
            "loss"]
        for k in keys:
            t_key = "time" + k + "_s"
            a_, b_ = case["fd"][t_key], case[lab][t_key]
            case[f"ratio_fd_over_{lab}{k}"] = a_ / b_ if a_ is not None and b_ is not None else None
    if "fd3" in variants:
        # the 3-point baseline against each other fit, with the loss both of that pair reach
        for lab in variants:
            if lab == "fd3":
                continue
            pair = max(case["fd3"]["loss"], case[lab]["loss"])
            case[f"fd3_vs_{lab}_common_loss"] = pair
            case[f"loss_rel_diff_fd3_{lab}"] = abs(case["fd3"]["loss"] - case[lab]["loss"]) / (
                case[lab]["loss"])
            case[f"ratio_fd3_over_{lab}"] = case["fd3"]["wall_s"] / case[lab]["wall_s"]
            for k, tol in (("", 1e-9), ("_within_0.0001", 1e-4),
                           ("_within_ftol", case.get("tol", 1e-6))):
                t_a, t_b = ([t for t, v in case[m]["trace"] if v <= pair * (1 + tol)]
                            for m in ("fd3", lab))
                case[f"ratio_fd3_over_{lab}_to_pair_loss{k}"] = (
                    t_a[0] / t_b[0] if t_a and t_b else None)


def _fmt(v, spec, suffix=""):
    return "" if v is None else f"{v:{spec}}{suffix}"


def table(res: dict) -> str:
    names = {"jax": "jax.jacfwd (ForwardMode), residual and Jacobian calls separate",
             "jax_eager": "jax.jacfwd (ForwardMode), residual + Jacobian in one pass",
             "fd": "2-point finite differences", "fd3": "3-point finite differences"}
    rows = ["| p | prior sd | Jacobian | wall [s] | evaluations (accepted) | residual calls | "
            "final loss | FD / this | to within 1e-3 / 1e-4 of the loss both reach [s] | "
            "FD / this there | to exactly that loss [s] | FD / this there | to that loss within "
            "ftol [s] | FD / this there |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in res["cases"]:
        for lab in names:
            if lab not in c:
                continue
            r = c[lab]
            ev = r["jacobian_calls"] if lab == "jax_eager" else r["nfev_optimiser"]
            t3, t4 = (_fmt(r.get(f"time_to_common_loss_within_{k}_s"), ".1f", "")
                      for k in ("0.001", "0.0001"))
            q3, q4 = (_fmt(c.get(f"ratio_fd_over_{lab}_to_common_loss_within_{k}"), ".2f", "x")
                      for k in ("0.001", "0.0001"))
            q_ftol = _fmt(c.get(f"ratio_fd_over_{lab}_to_common_loss_within_ftol"), ".2f", "x")
            rows.append(f"| {c['p']} | {c.get('prior_sd', 0.0):g} | {names[lab]} | "
                        f"{r['wall_s']:.1f} | {ev} ({r['iterations_njev']}) | "
                        f"{r['residual_calls']} | {r['loss']:.6f} | "
                        f"{_fmt(c.get(f'ratio_fd_over_{lab}'), '.2f', 'x')} | {t3} / {t4} | "
                        f"{q3} / {q4} | {_fmt(r.get('time_to_common_loss_s'), '.1f')} | "
                        f"{_fmt(c.get(f'ratio_fd_over_{lab}_to_common_loss'), '.2f', 'x')} | "
                        f"{_fmt(r.get('time_to_common_loss_within_ftol_s'), '.1f')} | "
                        f"{q_ftol} |")
    if any("fd3" in c for c in res["cases"]):
        rows += ["", "3-point finite differences against each other fit (the loss both of the "
                 "pair reach):", "",
                 "| p | other fit | final loss 3-point / other | 3-point / other: wall | to "
                 "within 1e-4 of the pair's loss | within ftol | exactly |",
                 "|---|---|---|---|---|---|---|"]
        for c in res["cases"]:
            for lab in (x for x in names if x in c and x != "fd3" and "fd3" in c):
                q = [_fmt(c.get(f"ratio_fd3_over_{lab}{k}"), ".2f", "x") for k in
                     ("", "_to_pair_loss_within_0.0001", "_to_pair_loss_within_ftol",
                      "_to_pair_loss")]
                rows.append(f"| {c['p']} | {names[lab]} | {c['fd3']['loss']:.6f} / "
                            f"{c[lab]['loss']:.6f} | " + " | ".join(q) + " |")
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
    ap.add_argument("--prior-sd", type=float, default=0.05,
                    help="sd of the Gaussian prior on each per-element friction factor at "
                    "p = 20 (0: no prior, the unresolvable valley of earlier runs)")
    ap.add_argument("--seed", type=int, default=0, help="noise seed of the synthetic log")
    ap.add_argument("--variants", default="jax_eager,fd",
                    help="comma list of jax, jax_eager, fd (2-point), fd3 (3-point)")
    ap.add_argument("--table", metavar="JSON",
                    help="print the tables of an earlier run's JSON (ratios recomputed from "
                    "its traces) and exit")
    a = ap.parse_args(argv)
    if a.table:
        with open(a.table) as fh:
            res = json.load(fh)
        cmd = res.get("command", "").split()
        tol = float(cmd[cmd.index("--tol") + 1]) if "--tol" in cmd else 1e-6
        for c in res["cases"]:
            c.setdefault("tol", tol)
            variants = [lab for lab in ("jax", "jax_eager", "fd", "fd3") if lab in c]
            if all("trace" in c[lab] for lab in variants):
                add_ratios(c, variants)
        print(table(res))
        return res
    duration = 120.0 if a.quick else 600.0
    if a.quick and a.max_nfev == 30:
        a.max_nfev = 10
    res = {"command": " ".join([os.path.basename(sys.executable)] + sys.argv),
           "machine": platform.platform(), "cpu_count": os.cpu_count(),
           "jax": jax.__version__, "blas_threads": 1, "cases": []}
    for p in a.p:
        res["cases"].append(run_case(p, duration, a.dt, a.tol, a.max_nfev,
                                     a.variants.split(","), a.x_scale,
                                     a.prior_sd if p == 20 else 0.0, a.seed))
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(res, fh, indent=1)
    print(table(res))
    return res


if __name__ == "__main__":
    main()
