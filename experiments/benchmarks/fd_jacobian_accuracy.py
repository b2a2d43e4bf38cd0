"""How accurate is the finite-difference Jacobian the calibration benchmark's FD fit uses?

    python experiments/benchmarks/fd_jacobian_accuracy.py \
        experiments/benchmarks/calibration_prior.json \
        experiments/benchmarks/fd_jacobian_accuracy.json

For the p = 20 case of experiments/benchmarks/calibration.py (600 s, prior sd from the JSON),
at the start point and at the point where the FD fit stopped (from the benchmark's JSON):
scipy's 2-point Jacobian (what ``least_squares(jac="2-point")`` uses) and a 3-point one, each
against the forward-mode Jacobian (``Problem.residual_and_jacobian``), as the relative error of
each column over the data rows (median and max over columns) and of the gradient Jᵀr. Accuracy
only: no timing.
"""

from __future__ import annotations

import importlib.util
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", ".."))

import numpy as np  # noqa: E402
from scipy.optimize._numdiff import approx_derivative  # noqa: E402

import jaxdrill  # noqa: E402,F401  (the XLA setting, before any JAX computation)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    with open(argv[0]) as fh:
        res = json.load(fh)
    case = next(c for c in res["cases"] if c["p"] == 20)
    spec = importlib.util.spec_from_file_location("cb", os.path.join(HERE, "calibration.py"))
    cb = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cb)
    prob, ps, _ = cb.case(20, case["duration_s"], case["dt_s"], prior_sd=case["prior_sd"])
    nd = prob.n_data
    out = {"source": argv[0], "prior_sd": case["prior_sd"], "points": []}
    for label, x in [("start", ps.initial()), ("FD fit's end", np.array(case["fd"]["x"]))]:
        z = ps.to_free(x)
        r0, J = prob.residual_and_jacobian(z)
        g = J.T @ r0
        row = {"point": label, "loss": float(0.5 * r0 @ r0 / prob.n_used)}
        for method in ("2-point", "3-point"):
            A = approx_derivative(prob.residual, z, method=method,
                                  f0=r0 if method == "2-point" else None)
            err = np.linalg.norm(A[:nd] - J[:nd], axis=0) / np.linalg.norm(J[:nd], axis=0)
            row[method] = {"column_rel_err_median": float(np.median(err)),
                           "column_rel_err_max": float(err.max()),
                           "worst_column": ps.names[int(np.argmax(err))],
                           "gradient_rel_err": float(np.linalg.norm(A.T @ r0 - g)
                                                     / np.linalg.norm(g))}
        out["points"].append(row)
        print(json.dumps(row), flush=True)
    if len(argv) > 1:
        with open(argv[1], "w") as fh:
            json.dump(out, fh, indent=1)
    return out


if __name__ == "__main__":
    main()
