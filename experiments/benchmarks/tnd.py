"""Benchmark: soft-string T&D for 1000 depths x 100 friction factors, and a full calibration.

    python experiments/benchmarks/tnd.py [--json PATH]

Well: 60° build-hold to 3000 m, 2800 m 5 in drill pipe + 200 m collars in 30 m elements
(100 elements). Times are wall-clock after compilation (best of 3), plus the first call.
"""

import argparse
import json
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from calibration import tnd_fit  # noqa: E402
from jaxdrill import tnd  # noqa: E402
from jaxdrill.string import Bit, Collar, DrillPipe, DrillString  # noqa: E402
from jaxdrill.trajectory import build_hold_survey  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--json")
    a = ap.parse_args()
    survey = build_hold_survey(500.0, np.radians(2.5) / 30.0, np.radians(60.0), 3000.0)
    well = tnd.Wellbore.from_survey(survey, shoe_md=1500.0)
    ds = DrillString([DrillPipe(2800.0, 0.127, 0.1086, tool_joint_od=0.168,
                                mass_per_length=29.0), Collar(200.0, 0.171, 0.0714)],
                     Bit(0.216, mass=80.0))
    string = tnd.TnDString.from_drill_string(ds, 30.0)
    p = tnd.TnDParams(0.2, 0.3, 1300.0, 4e5)
    depths = jnp.linspace(10.0, 3000.0, 1000)
    mus = jnp.linspace(0.05, 0.5, 100)
    f = jax.jit(tnd.sweep)
    t0 = time.perf_counter()
    jax.block_until_ready(f(p, string, well, depths, mus, mus))
    first = time.perf_counter() - t0
    runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        jax.block_until_ready(f(p, string, well, depths, mus, mus))
        runs.append(time.perf_counter() - t0)
    d = np.repeat(np.arange(600.0, 3001.0, 100.0), 3)
    modes = np.tile(["pickup", "slackoff", "torque"], d.size // 3)
    codes = np.array([tnd_fit.MODE_CODES[m] for m in modes])
    clean = np.asarray(tnd_fit.predict(p, string, well, jnp.asarray(d), codes))
    sig = np.where(modes == "torque", 150.0, 5e3)
    pts = tnd_fit.Points(d, modes, clean + sig * np.random.default_rng(0).normal(size=d.size),
                         sig)
    t0 = time.perf_counter()
    res = tnd_fit.fit(pts, string, well, tnd.TnDParams(0.4, 0.1, 1300.0, 2e5),
                      ("mu_cased", "mu_open", "block_weight"))
    fit_s = time.perf_counter() - t0
    out = {"sweep_1000x100_first_call_s": first, "sweep_1000x100_s": min(runs),
           "scenarios_x_3_modes": 1000 * 100, "elements": int(string.length.size),
           "fit_75_points_3_params_s": fit_s, "fit_nfev": res.nfev,
           "fit_values": res.value, "device": str(jax.devices()[0])}
    print(json.dumps(out, indent=2))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
