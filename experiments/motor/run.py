"""Seed 000 mud-motor cases: Corral Canyon-like (a)-(f), a stall case, Poker Lake-like.

Runs the bundled ``datasets/scenarios/corral_canyon_7875in_motor_*.toml`` and
``poker_lake_9875in_interbedded_slide.toml`` (plus case (f) again without rocking, for the
comparison), writes the standard and motor figures per case under ``experiments/motor/out/<case>/``
and ``experiments/motor/out/metrics.json``, and prints the numbers quoted in RESULTS.md.
Usage: ``python experiments/motor/run.py [case ...]`` (all cases: about 2 min on 2 CPU cores).

Definitions (so the numbers can be checked):
- steady values: means over the last 10 s of a phase (or the window named in the key);
- peak at the slide -> rotate switch (c): max over 350..450 s, compared with the mean over
  340..350 s (end of the slide);
- torque oscillation amplitude (f): half the peak-to-peak of the channel over the rocking
  window 450..550 s (after the first 100 s of rocking), at the surface (top-drive torque), at the
  top of the motor (torque of the spring above the stator) and at the bit (TOB);
- axial drag (f): hookload and WOB means over 450..550 s with and without rocking (same block
  speed): the string weight that does not reach the bit is carried by friction or the hook;
- back-off: stator (string at the motor) speed below -1 rpm.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from jaxdrill.cli import summarise
from jaxdrill.plots import element_labels, save_standard_plots
from jaxdrill.scenario import load_scenario, parse_scenario
from jaxdrill.units import from_si

HERE = Path(__file__).resolve().parent
SCEN = HERE.parents[1] / "datasets" / "scenarios"
OUT = HERE / "out"
RPM = 60 / (2 * np.pi)
CC = "corral_canyon_7875in_motor_"


def _w(t, x, a, b, f=np.mean):
    sel = (t >= a) & (t <= b)
    return float(f(x[sel]))


def _peak(t, x, a, b):
    sel = (t >= a) & (t <= b)
    k = int(np.argmax(x[sel]))
    return float(x[sel][k]), float(t[sel][k])


def _run(sc, name):
    t0 = time.perf_counter()
    res = sc.run_simulation()
    wall = time.perf_counter() - t0
    out = OUT / name
    save_standard_plots(res, out, sc.drive, name=name, labels=element_labels(sc.string))
    s = summarise(res, sc.drive, sc)
    s["wall_time_s"] = wall
    (out / "summary.json").write_text(json.dumps(s, indent=2))
    t = np.asarray(res.ts)
    ch = {k: np.asarray(v) for k, v in res.channels.items()}
    return t, ch, s, wall


def _psi(x):
    return float(from_si(x, "psi"))


def _common(t, ch, s, wall):
    m = s["motor"]
    return {"wall_s": wall, "max_dp_psi": m["max_motor_dp_psi"], "max_spp_psi": m["max_spp_psi"],
            "stalled": m["stalled"], "first_stall_s": m["first_stall_s"],
            "stall_time_s": m["stall_time_s"], "min_stator_rpm": m["min_stator_rpm"],
            "min_stator_rpm_time_s": m["min_stator_rpm_time_s"],
            "first_backoff_s": m["first_backoff_s"], "backoff_time_s": m["backoff_time_s"]}


def case_simple(key, windows):
    sc = load_scenario(SCEN / f"{CC}{key}.toml")
    t, ch, s, wall = _run(sc, key)
    m = _common(t, ch, s, wall)
    for label, (a, b) in windows.items():
        m[label] = {
            "flow_gpm": float(from_si(_w(t, ch["flow_rate"], a, b), "gpm")),
            "top_drive_rpm": _w(t, ch["top_drive_speed"], a, b) * RPM,
            "rotor_rpm": _w(t, ch["motor_speed"], a, b) * RPM,
            "stator_rpm": _w(t, ch["stator_speed"], a, b) * RPM,
            "bit_rpm": _w(t, ch["bit_speed"], a, b) * RPM,
            "doc_mm_per_rev": _w(t, ch["doc"], a, b) * 1e3,
            "wob_kN": _w(t, ch["wob"], a, b) / 1e3,
            "tob_N_m": _w(t, ch["tob"], a, b),
            "dp_psi": _psi(_w(t, ch["motor_dp"], a, b)),
            "spp_psi": _psi(_w(t, ch["standpipe_pressure"], a, b)),
            "hookload_kN": _w(t, ch["hookload"], a, b) / 1e3,
            "surface_torque_N_m": _w(t, ch["surface_torque"], a, b),
        }
    return m


def case_c():
    sc = load_scenario(SCEN / f"{CC}c_slide_rotate.toml")
    t, ch, s, wall = _run(sc, "c_slide_rotate")
    m = _common(t, ch, s, wall)
    j = sc.model.motor.index  # spring below the stator; j - 1 is the stator element
    stator_angle = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(t) * (ch["stator_speed"][1:]
                                                                       + ch["stator_speed"][:-1]))])
    q_above = ch["element_torque"][:, j - 1]
    m["slide_end"] = {
        "stator_angle_rev_at_350s": float(np.interp(350.0, t, stator_angle) / (2 * np.pi)),
        "min_stator_angle_rev": float(np.min(stator_angle[t <= 350]) / (2 * np.pi)),
        "stator_element_torque_N_m": _w(t, q_above, 340, 350),
        "surface_torque_N_m": _w(t, ch["surface_torque"], 340, 350),
        "tob_N_m": _w(t, ch["tob"], 340, 350), "wob_kN": _w(t, ch["wob"], 340, 350) / 1e3,
        "doc_mm_per_rev": _w(t, ch["doc"], 340, 350) * 1e3,
        "dp_psi": _psi(_w(t, ch["motor_dp"], 340, 350)),
        "hookload_kN": _w(t, ch["hookload"], 340, 350) / 1e3,
        "bit_rpm": _w(t, ch["bit_speed"], 340, 350) * RPM,
    }
    pk = {}
    for k, scale, unit in (("doc", 1e3, "mm_per_rev"), ("wob", 1e-3, "kN"), ("tob", 1.0, "N_m"),
                           ("bit_speed", RPM, "rpm"), ("stator_speed", RPM, "rpm")):
        v, tt = _peak(t, ch[k], 350, 450)
        pk[f"{k}_{unit}"], pk[f"{k}_time_s"] = v * scale, tt
    v, tt = _peak(t, ch["motor_dp"], 350, 450)
    pk["dp_psi"], pk["dp_time_s"] = _psi(v), tt
    m["switch_peak"] = pk
    m["rotate_end"] = {
        "tob_N_m": _w(t, ch["tob"], 490, 500), "wob_kN": _w(t, ch["wob"], 490, 500) / 1e3,
        "doc_mm_per_rev": _w(t, ch["doc"], 490, 500) * 1e3,
        "dp_psi": _psi(_w(t, ch["motor_dp"], 490, 500)),
        "hookload_kN": _w(t, ch["hookload"], 490, 500) / 1e3,
        "surface_torque_N_m": _w(t, ch["surface_torque"], 490, 500),
        "stator_angle_rev_at_500s": float(stator_angle[-1] / (2 * np.pi)),
    }
    return m


def _rock_stats(t, ch, j, a=450.0, b=550.0):
    def amp(x):
        sel = (t >= a) & (t <= b)
        return float(0.5 * (np.max(x[sel]) - np.min(x[sel])))
    return {"surface_torque_amp_N_m": amp(ch["surface_torque"]),
            "stator_top_torque_amp_N_m": amp(ch["element_torque"][:, j - 1]),
            "tob_amp_N_m": amp(ch["tob"]), "tob_mean_N_m": _w(t, ch["tob"], a, b),
            "bit_rpm_amp": amp(ch["bit_speed"]) * RPM,
            "stator_rpm_amp": amp(ch["stator_speed"]) * RPM,
            "hookload_mean_kN": _w(t, ch["hookload"], a, b) / 1e3,
            "wob_mean_kN": _w(t, ch["wob"], a, b) / 1e3,
            "dp_mean_psi": _psi(_w(t, ch["motor_dp"], a, b)),
            "rop_mean_m_per_h": _w(t, ch["rop"], a, b) * 3600}


def case_f():
    path = SCEN / f"{CC}f_rocking.toml"
    sc = load_scenario(path)
    t, ch, s, wall = _run(sc, "f_rocking")
    m = _common(t, ch, s, wall)
    j = sc.model.motor.index
    m["rocking"] = _rock_stats(t, ch, j)
    raw = json.loads(json.dumps(sc.raw))
    raw["phase"][1]["rocking_amplitude_rpm"] = 0.0
    raw["scenario"]["name"] = "f_no_rocking"
    sc0 = parse_scenario(raw, base=SCEN)
    t0, ch0, s0, _ = _run(sc0, "f_no_rocking")
    m["no_rocking"] = _rock_stats(t0, ch0, j)
    return m


def case_stall():
    sc = load_scenario(SCEN / f"{CC}stall.toml")
    t, ch, s, wall = _run(sc, "stall")
    m = _common(t, ch, s, wall)
    mm = s["motor"]
    if mm["stalled"]:
        ts = mm["first_stall_s"]
        k = int(np.searchsorted(t, ts))
        m.update(first_stall_duration_s=mm["first_stall_duration_s"],
                 block_speed_at_stall_m_per_h=float(ch["block_velocity"][k] * 3600),
                 wob_at_stall_kN=float(ch["wob"][k] / 1e3),
                 motor_torque_at_stall_ft_lbf=float(from_si(ch["motor_torque"][k], "ft_lbf")),
                 dp_during_stall_psi=_psi(_w(t, ch["motor_dp"], ts + 1, ts + 5)),
                 spp_during_stall_psi=_psi(_w(t, ch["standpipe_pressure"], ts + 1, ts + 5)),
                 rotor_rpm_during_stall=_w(t, ch["motor_speed"], ts + 1, ts + 5) * RPM,
                 restart_s=ts + mm["first_stall_duration_s"],
                 rotor_rpm_end=_w(t, ch["motor_speed"], t[-1] - 5, t[-1]) * RPM,
                 dp_end_psi=_psi(_w(t, ch["motor_dp"], t[-1] - 5, t[-1])))
    return m


def case_poker():
    sc = load_scenario(SCEN / "poker_lake_9875in_interbedded_slide.toml")
    t, ch, s, wall = _run(sc, "poker_lake")
    m = _common(t, ch, s, wall)
    top, base = 1040.3, 1041.3
    hole = ch["hole_depth"]
    t_in = float(t[np.argmax(hole >= top)]) if np.any(hole >= top) else None
    t_out = float(t[np.argmax(hole >= base)]) if np.any(hole >= base) else None
    dp = ch["motor_dp"]
    m.update(t_enter_soft_s=t_in, t_leave_soft_s=t_out)
    if t_in is not None:
        m["dp_hard_before_psi"] = _psi(_w(t, dp, t_in - 10, t_in - 1))
        v, tt = _peak(t, dp, t_in - 1, t_in + 20)
        m["dp_peak_entering_psi"], m["dp_peak_entering_time_s"] = _psi(v), tt
        lo = float(np.min(dp[(t >= t_in) & (t <= t_in + 20)]))
        m["dp_min_entering_psi"] = _psi(lo)
        m["doc_peak_entering_mm"] = _peak(t, ch["doc"], t_in - 1, t_in + 20)[0] * 1e3
        m["doc_hard_before_mm"] = _w(t, ch["doc"], t_in - 10, t_in - 1) * 1e3
        m["wob_hard_before_kN"] = _w(t, ch["wob"], t_in - 10, t_in - 1) / 1e3
    if t_out is not None:
        m["dp_soft_steady_psi"] = _psi(_w(t, dp, t_out - 20, t_out - 1))
        m["wob_soft_steady_kN"] = _w(t, ch["wob"], t_out - 20, t_out - 1) / 1e3
        v, tt = _peak(t, dp, t_out, t[-1])
        m["dp_max_after_leaving_psi"], m["dp_max_after_leaving_time_s"] = _psi(v), tt
        m["dp_end_psi"] = _psi(_w(t, dp, t[-1] - 10, t[-1]))
        rec = np.nonzero((t > t_out) & (dp >= 0.95 * np.interp(t_in - 1, t, dp)))[0]
        m["dp_recovered_95pct_s"] = float(t[rec[0]]) if rec.size else None
    return m


CASES = {
    "b_pumps_on": lambda: case_simple("b_pumps_on", {"steady": (50, 60)}),
    "c_slide_rotate": case_c,
    "f_rocking": case_f,
    "stall": case_stall,
    "poker_lake": case_poker,
    "a_pumps_off": lambda: case_simple("a_pumps_off", {"steady": (50, 60)}),
    "d_rpm_steps": lambda: case_simple("d_rpm_steps", {f"{r}_rpm": (a - 10, a) for r, a in
                                                       ((30, 40), (60, 80), (90, 120),
                                                        (45, 160))}),
    "e_flow_steps": lambda: case_simple("e_flow_steps", {f"{q}_gpm": (a - 10, a) for q, a in
                                                         ((320, 40), (400, 80), (500, 120),
                                                          (350, 160))}),
}


def main(argv):
    names = argv or list(CASES)
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / "metrics.json"
    metrics = json.loads(path.read_text()) if path.is_file() else {}
    for n in names:
        metrics[n] = CASES[n]()
        print(n, json.dumps(metrics[n], indent=1))
        path.write_text(json.dumps(metrics, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main(sys.argv[1:])
