"""Order of the second-order step with pumps on (issue 18): the fluid case of
tests/test_solver.py (Hebron-like string lowered while rotating, Herschel-Bulkley mud at
600 gpm, fluid drag and jets) against scipy Radau (rtol 1e-8) on the same right-hand side, at
dt 4, 2, 1, 0.5 and 0.25 ms: the largest error / largest value of each channel and the ratio per
halving.

    python experiments/benchmarks/fluid_order.py      # ~4 min on one core
"""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))
jax.config.update("jax_enable_x64", True)

from test_solver import _radau, _radau_case  # noqa: E402

import jaxdrill as jd  # noqa: E402


def main():
    model, y0, drive, ctl, vf, chan, keys = _radau_case("fluid")
    ts = np.arange(0.0, 8.0001, 0.5)
    ref = _radau(vf, chan, y0, (model, drive, ctl), 8.0, ts)
    errs = {}
    for dt in (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4):
        r = jd.simulate(model, drive, 8.0, dt=dt, y0=y0, ts=ts, max_steps=32768)
        errs[dt] = {k: float(jnp.max(jnp.abs(r.channels[k] - ref[k])) / jnp.max(jnp.abs(ref[k])))
                    for k in keys}
        print(f"dt {dt:g}:", ", ".join(f"{k} {v:.3e}" for k, v in errs[dt].items()), flush=True)
    dts = sorted(errs, reverse=True)
    for a, b in zip(dts, dts[1:]):
        print(f"{a * 1e3:g} -> {b * 1e3:g} ms:",
              ", ".join(f"{k} {errs[a][k] / errs[b][k]:.2f}" for k in keys))
    print("4 -> 1 ms, per halving:",
          ", ".join(f"{k} {(errs[4e-3][k] / errs[1e-3][k]) ** 0.5:.2f}" for k in keys))


if __name__ == "__main__":
    main()
