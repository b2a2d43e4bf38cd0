"""The project's two least-squares optimisers on the calibration benchmark's cases:
``fit(prob, "lm")`` (Levenberg-Marquardt, calibration/dynamic.py) against ``fit(prob, "trf")``
(scipy least_squares, trust-region reflective), both with eager forward-mode Jacobians, the
same start, ``max_iter`` and ``ftol``.

    python experiments/benchmarks/optimisers.py                  # p = 4 and 20, seed 0
    python experiments/benchmarks/optimisers.py --p 20 --seed 1 --json optimisers_p20_seed1.json

Case: experiments/benchmarks/calibration.py ``case(p, 600 s, dt 0.01 s, seed)``, p = 20 with the
Gaussian prior of sd 0.05 on the 18 per-element friction factors. Compilation is done before
the timed fits. Reported: final loss, forward-mode passes (= evaluations), accepted steps,
wall time, the optimiser's stopping message.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", ".."))

import jaxdrill  # noqa: E402,F401  (the XLA setting, before any JAX computation)
from calibration import dynamic as dyn  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--p", type=int, nargs="+", default=[4, 20], choices=[4, 20])
    ap.add_argument("--seed", type=int, default=0, help="noise seed of the synthetic log")
    ap.add_argument("--max-iter", type=int, default=30)
    ap.add_argument("--ftol", type=float, default=1e-6)
    ap.add_argument("--json", help="write the results here")
    a = ap.parse_args(argv)
    spec = importlib.util.spec_from_file_location("cb", os.path.join(HERE, "calibration.py"))
    cb = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cb)
    out = {"command": " ".join([os.path.basename(sys.executable)] + sys.argv), "cases": []}
    rows = ["| p | optimiser | final loss | evaluations | accepted steps | wall [s] | message |",
            "|---|---|---|---|---|---|---|"]
    for p in a.p:
        prob, ps, _ = cb.case(p, 600.0, 1e-2, seed=a.seed, prior_sd=0.05 if p == 20 else 0.0)
        z0 = ps.to_free(ps.initial())
        prob.residual(z0), prob.residual_and_jacobian(z0)  # compile
        case = {"p": p, "seed": a.seed}
        for opt in ("lm", "trf"):
            prob.n_fev = prob.n_jev = 0
            t = time.perf_counter()
            res = dyn.fit(prob, opt, max_iter=a.max_iter, ftol=a.ftol, stats=False)
            wall = time.perf_counter() - t
            # passes inside the optimiser: fit adds one for the covariance
            ev = res.n_jev - 1
            case[opt] = {"loss": res.loss, "evaluations": ev, "accepted": res.n_iter,
                         "wall_s": wall, "message": res.message, "x": res.x.tolist()}
            rows.append(f"| {p} | {opt} | {res.loss:.6f} | {ev} | {res.n_iter} | {wall:.1f} | "
                        f"{res.message} |")
            print(rows[-1], flush=True)
        out["cases"].append(case)
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(out, fh, indent=1)
    print("\n".join(rows))
    return out


if __name__ == "__main__":
    main()
