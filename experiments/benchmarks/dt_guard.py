"""The measured basis of the dt accuracy guard (jaxdrill.sanity.dt_guard, issue 19).

Runs a scenario at several fixed steps and prints the largest and the RMS error of bit speed,
hookload, surface torque and WOB against dt = 1 ms, relative to the reference's largest value
(max) and RMS (rms), with the guard's message for each dt. Default: the bundled Hebron-like
drill / stop / POOH case (240 s, 5 elements; first axial period 2.53 s, so T_1/50 = 0.05 s).

    python experiments/benchmarks/dt_guard.py [SCENARIO.toml] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

from jaxdrill import sanity
from jaxdrill.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
DTS = (0.001, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2)
CHANNELS = ("bit_speed", "hookload", "surface_torque", "wob")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenario", nargs="?",
                    default=str(ROOT / "datasets/scenarios/hebron_12in_drill_trip.toml"))
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario)
    info = {"scenario": args.scenario, "n_elements": sc.model.n,
            "periods_s": sanity.modal_periods(sc.model),
            "stribeck_time_s": sanity.stribeck_time(sc.model)}
    print(info)
    runs = {}
    for dt in DTS:
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            t = time.perf_counter()
            r = sc.run_simulation(dt=dt, throw=False)
        runs[dt] = {k: np.asarray(r.channels[k]) for k in CHANNELS}
        print(f"dt {dt:g}: {'ok' if bool(r.ok) else r.message} in {time.perf_counter() - t:.1f} "
              f"s; guard: {[str(x.message) for x in w if x.category is sanity.SanityWarning]}",
              flush=True)
    ref = runs[DTS[0]]
    rows = []
    for dt, ch in runs.items():
        row = {"dt": dt, "guard": sanity.dt_guard(sc.model, dt)}
        for k in CHANNELS:
            e = np.abs(ch[k] - ref[k])
            row[f"{k}_max"] = float(np.max(e) / np.max(np.abs(ref[k])))
            row[f"{k}_rms"] = float(np.sqrt(np.mean(e**2)) / np.sqrt(np.mean(ref[k] ** 2)))
        rows.append(row)
        print(f"dt {dt:g}: " + ", ".join(f"{k} max {row[f'{k}_max']:.2e} rms "
                                         f"{row[f'{k}_rms']:.2e}" for k in CHANNELS))
    if args.json:
        args.json.write_text(json.dumps({"info": info, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
