"""LM with eager Jacobians (each trial point's Jacobian from the same forward-mode pass as its
residual, the default of ``calibration.dynamic.fit(..., "lm")``) against LM that runs the
residual and, for accepted steps, the Jacobian apart. Same iterates; wall time of each.

    python experiments/benchmarks/lm_eager.py 4      # the calibration benchmark's p = 4 case
    python experiments/benchmarks/lm_eager.py 20     # p = 20 with the prior (sd 0.05)

Case: experiments/benchmarks/calibration.py ``case(p, 600 s, dt 0.01 s)``; LM with
max_iter 15, ftol 1e-6, from the base values; compilation before the timed fits; each variant
twice.
"""

import importlib.util
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", ".."))

import jaxdrill  # noqa: E402,F401  (the XLA setting, before any JAX computation)
from calibration import dynamic as dyn  # noqa: E402


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    p = int(argv[0]) if argv else 4
    spec = importlib.util.spec_from_file_location("cb", os.path.join(HERE, "calibration.py"))
    cb = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cb)
    prob, ps, _ = cb.case(p, 600.0, 1e-2, prior_sd=0.05 if p == 20 else 0.0)
    z0 = ps.to_free(ps.initial())
    prob.residual(z0), prob.residual_and_jacobian(z0), prob.jacobian(z0)  # compile
    for eager in (False, True, False, True):
        prob.n_fev = prob.n_jev = 0
        t = time.perf_counter()
        _, hist, nit, msg = dyn._lm(prob, z0, max_iter=15, ftol=1e-6, eager=eager)
        wall = time.perf_counter() - t
        print(f"p={p} eager={eager}: {wall:.2f} s, {nit} iterations, loss {hist[-1]:.8f}, "
              f"{prob.n_fev} residual runs, {prob.n_jev} Jacobian passes; {msg}",
              flush=True)


if __name__ == "__main__":
    main()
