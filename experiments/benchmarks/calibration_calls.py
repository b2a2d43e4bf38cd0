"""Per-call cost of the calibration benchmark's residual and reverse-mode gradient, for
comparing two versions of the code in one session (issue 5 follow-up).

    git worktree add /tmp/old 88a96d0
    python experiments/benchmarks/calibration_calls.py /tmp/old
    python experiments/benchmarks/calibration_calls.py .

Case: experiments/benchmarks/calibration.py ``case(p, 60 s, dt 0.01 s)``; best of 3 calls after
compilation.
"""

import importlib.util
import os
import sys

root = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else ".")
sys.path.insert(0, root)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
spec = importlib.util.spec_from_file_location(
    "cb", os.path.join(root, "experiments", "benchmarks", "calibration.py"))
cb = importlib.util.module_from_spec(spec)
spec.loader.exec_module(cb)
for p in (4, 20):
    prob, ps, truth = cb.case(p, 60.0, 1e-2)
    z0 = ps.to_free(ps.initial())
    prob.residual(z0)
    _, t_res = cb._timed(prob.residual, z0, reps=3)
    prob.residual_and_jacobian(z0)
    _, t_rj = cb._timed(prob.residual_and_jacobian, z0, reps=3)
    prob.value_and_grad(z0)
    _, t_grad = cb._timed(prob.value_and_grad, z0, reps=3)
    print(f"{root} p={p}: residual {t_res:.3f} s, residual+jacfwd {t_rj:.3f} s "
          f"({t_rj / t_res:.2f}x), reverse grad {t_grad:.3f} s ({t_grad / t_res:.2f}x)", flush=True)
