"""Reproduce the two seed 000 no-motor cases (Hebron P1D-OP17-like 12.25 in section).

Runs ``datasets/scenarios/hebron_12in_drill_trip.toml`` and ``hebron_12in_rih_no_rotation.toml``,
writes the standard figures and ``metrics.json`` under ``experiments/hebron/out/``, and prints
the numbers quoted in RESULTS.md. Usage: ``python experiments/hebron/run.py`` (about 1 min on
2 CPU cores).

Measured here (definitions, so the numbers can be checked):
- onset of motion of element i: first time its axial speed exceeds 10 % of the block's target
  speed (27 m/h) or its rotary speed exceeds 10 % of 120 rpm;
- arrival at the bit: first time the bit's rotary speed stays within 5 % of the top-drive speed
  for the rest of the drilling phase (same for axial velocity vs the block, and ROP vs 27 m/h).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from jaxdrill.cli import summarise
from jaxdrill.plots import element_labels, save_standard_plots
from jaxdrill.scenario import load_scenario

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SCEN = ROOT / "datasets" / "scenarios"
RPM = 60 / (2 * np.pi)


def _first(t, cond):
    k = np.nonzero(cond)[0]
    return float(t[k[0]]) if k.size else None


def _settled(t, x, target, t0, t1, tol=0.05):
    """First time in [t0, t1] after which |x - target| <= tol |target| until t1."""
    sel = (t >= t0) & (t <= t1)
    ok = np.abs(x[sel] - target) <= tol * abs(target)
    if not ok[-1]:
        return None
    bad = np.nonzero(~ok)[0]
    return float(t[sel][bad[-1] + 1]) if bad.size else float(t[sel][0])


def case1(out):
    sc = load_scenario(SCEN / "hebron_12in_drill_trip.toml")
    res = sc.run_simulation()
    t = np.asarray(res.ts)
    ch = {k: np.asarray(v) for k, v in res.channels.items()}
    v_el = ch["element_velocity"] * 3600  # m/h
    w_el = ch["element_speed"] * RPM
    labels = element_labels(sc.string)
    drill = (t >= 0) & (t < 150)
    m = {"labels": labels,
         "axial_onset_s": [_first(t[drill], v_el[drill, i] > 2.7) for i in range(v_el.shape[1])],
         "rotary_onset_s": [_first(t[drill], w_el[drill, i] > 12) for i in range(w_el.shape[1])],
         "bit_rpm_settled_s": _settled(t, w_el[:, -1], 120.0, 30.0, 150.0),
         "bit_velocity_settled_s": _settled(t, v_el[:, -1], 27.0, 30.0, 150.0),
         "rop_settled_s": _settled(t, ch["rop"] * 3600, 27.0, 30.0, 150.0),
         "first_wob_s": _first(t, ch["wob"] > 1e3)}
    for name, a, b in (("end_of_drilling", 145, 150), ("end_of_stop", 175, 180),
                       ("end_of_pooh", 235, 240)):
        s = (t >= a) & (t <= b)
        m[name] = {"element_velocity_m_per_h": np.round(v_el[s].mean(0), 2).tolist(),
                   "element_rpm": np.round(w_el[s].mean(0), 1).tolist(),
                   "wob_klbf": float(ch["wob"][s].mean() / 4448.2216),
                   "tob_kft_lbf": float(ch["tob"][s].mean() / 1355.8179),
                   "rop_m_per_h": float(ch["rop"][s].mean() * 3600),
                   "hookload_klbf": float(ch["hookload"][s].mean() / 4448.2216),
                   "surface_torque_kft_lbf": float(ch["surface_torque"][s].mean() / 1355.8179)}
    # after the block stops (150 s) and reverses (180 s): when does the bit follow?
    m["bit_stops_after_block_stop_s"] = _first(t[t >= 150], np.abs(v_el[t >= 150, -1]) < 2.7)
    m["bit_moves_up_after_pooh_start_s"] = _first(t[t >= 180], v_el[t >= 180, -1] < -2.7)
    m["bit_rpm_range_drilling"] = [float(w_el[(t > 60) & (t < 150), -1].min()),
                                   float(w_el[(t > 60) & (t < 150), -1].max())]
    m["summary"] = summarise(res, sc.drive, sc)
    save_standard_plots(res, out / "drill_trip", sc.drive, name=sc.name, labels=labels)
    return m


def case2(out):
    sc = load_scenario(SCEN / "hebron_12in_rih_no_rotation.toml")
    res = sc.run_simulation()
    t = np.asarray(res.ts)
    ch = {k: np.asarray(v) for k, v in res.channels.items()}
    v = ch["element_velocity"] * 60  # m/min
    block = 5.0
    steady = t > 20
    stuck = np.abs(v) < 0.05 * block
    events = [int(np.sum(np.diff(stuck[steady, i].astype(int)) == 1)) for i in range(v.shape[1])]
    labels = element_labels(sc.string)
    m = {"labels": labels, "block_speed_m_per_min": block,
         "stuck_fraction_after_20s": np.round(stuck[steady].mean(0), 3).tolist(),
         "stick_events_after_20s": events,
         "v_min_m_per_min": np.round(v[steady].min(0), 2).tolist(),
         "v_max_m_per_min": np.round(v[steady].max(0), 2).tolist(),
         "v_mean_m_per_min": np.round(v[steady].mean(0), 2).tolist(),
         "bit_axial_onset_s": _first(t, v[:, -1] > 0.1 * block),
         "hookload_range_klbf": [float(ch["hookload"][steady].min() / 4448.2216),
                                 float(ch["hookload"][steady].max() / 4448.2216)],
         "max_bit_rpm": float(np.abs(ch["bit_speed"]).max() * RPM),
         "summary": summarise(res, sc.drive, sc)}
    save_standard_plots(res, out / "rih_no_rotation", sc.drive, name=sc.name, labels=labels)
    return m


def main(argv=None):
    out = HERE / "out"
    out.mkdir(exist_ok=True)
    metrics = {"case1_drill_trip": case1(out), "case2_rih_no_rotation": case2(out)}
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    for case, m in metrics.items():
        print(f"== {case}")
        for k, v in m.items():
            if k != "summary":
                print(f"  {k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
