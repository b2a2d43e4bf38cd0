"""Seed 000 motor cases (c), (f) and Poker Lake rerun with the autodriller in WOB control.

Same scenarios as ``run.py`` (``datasets/scenarios/corral_canyon_7875in_motor_*.toml``,
``poker_lake_9875in_interbedded_slide.toml``), prescribed top-drive speed (the scenario's rpm,
rocking included), but the block velocity comes from ``jaxdrill.control.Autodriller``: ROP mode
(the scenario's block speed) until ``T_WOB``, then WOB mode (incremental PI, default gains) with
the block speed limited to [0, ``V_MAX_FACTOR`` x the scenario's ROP].

Set-points (from the ROP-controlled run of the same scenario, computed here):
- WOB set-point = mean bit WOB of the ROP run before the event ((c), (f): 340-350 s, end of the
  slide; Poker Lake: the 10 s before the bit enters the soft bed);
- the driller's zero (``hookload_off_bottom``) = mean (hookload + bit WOB) of the ROP run in the
  same window, i.e. the slack-off weight while sliding, so the surface WOB estimate
  (zero - hookload) equals the bit WOB in steady sliding. (The default, the static hanging
  hookload, is about 240 kN too high in this 5 km lateral because of the sliding drag.)
- case (c) twice: "fixed zero" (the slide zero is kept after the switch to rotation) and
  "re-zeroed" (the zero moves to the rotating slack-off weight, mean (hookload + WOB) of the ROP
  run over 490-500 s, ramped over 350-355 s like the rpm; done through the WOB set-point
  schedule, wob_set = W + zero_slide - zero(t), since ``hookload_off_bottom`` is a constant);
  the re-zeroed case once more with softer WOB gains (``SOFT_GAINS``: K_p / 5, K_i / 10).

Definitions of the numbers as in ``run.py`` (windows, peaks 350-450 s, oscillation amplitude =
half peak-to-peak over 450-550 s, back-off = stator below -1 rpm). Writes standard + motor
figures to ``experiments/motor/out/wob_<case>/``, comparison figures ``out/wob_<case>.png`` and
``out/wob_metrics.json``. Usage: ``python experiments/motor/wob_control.py [c f poker]``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from jaxdrill.cli import summarise
from jaxdrill.control import Autodriller, Control
from jaxdrill.drive import Schedule
from jaxdrill.plots import element_labels, save_standard_plots
from jaxdrill.scenario import load_scenario, parse_scenario
from jaxdrill.units import from_si, to_si

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import CC, OUT, RPM, SCEN, _peak, _psi, _w  # noqa: E402
from run import _rock_stats as _rock_stats_rop  # noqa: E402

T_WOB = {"corral": 100.0, "poker": 25.0}  # start of WOB mode [s]
V_MAX_FACTOR = 3.0
SOFT_GAINS = {"kp_wob": 1e-6, "ki_wob": 2e-7}  # (c) once more with gains / 5, / 10


def _run(sc, name, control=None):
    t0 = time.perf_counter()
    res = sc.run_simulation(control=control)
    wall = time.perf_counter() - t0
    t = np.asarray(res.ts)
    ch = {k: np.asarray(v) for k, v in res.channels.items()}
    s = summarise(res, sc.drive, sc)
    s["wall_time_s"] = wall
    if control is not None:
        out = OUT / f"wob_{name}"
        save_standard_plots(res, out, sc.drive, name=f"{name} (WOB control)",
                            labels=element_labels(sc.string))
        (out / "summary.json").write_text(json.dumps(s, indent=2))
    print(f"  {name}: {'WOB' if control is not None else 'ROP'} control, {wall:.1f} s wall",
          flush=True)
    return t, ch, s


def _motor(s, t, ch):
    m = s["motor"]
    return {"stalled": m["stalled"], "first_stall_s": m["first_stall_s"],
            "stall_time_s": m["stall_time_s"], "max_dp_psi": m["max_motor_dp_psi"],
            "min_stator_rpm": m["min_stator_rpm"], "first_backoff_s": m["first_backoff_s"],
            "backoff_time_s": m["backoff_time_s"], "wall_s": s["wall_time_s"]}


def _zero(t, ch, a, b):
    return _w(t, ch["hookload"] + ch["wob"], a, b)


def _autodriller(t_wob, wob_set, zero, v_rop, **gains):
    return Autodriller([(0.0, "rop"), (t_wob, "wob")], wob_set=wob_set,
                       hookload_off_bottom=zero, v_min=0.0, v_max=V_MAX_FACTOR * v_rop, **gains)


def _figure(name, runs, events=()):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = (("wob", 1e-3, "bit WOB [kN]"), ("wob_estimate", 1e-3, "surface WOB est. [kN]"),
            ("block_velocity", 3600.0, "block speed [m/h]"), ("rop", 3600.0, "ROP [m/h]"),
            ("motor_dp", float(from_si(1.0, "psi")), "motor ΔP [psi]"),
            ("tob", 1.0, "TOB [N m]"), ("hookload", 1e-3, "hookload [kN]"),
            ("surface_torque", 1e-3, "surface torque [kN m]"))
    fig, axes = plt.subplots(4, 2, figsize=(12, 11), sharex=True)
    for ax, (k, sc, lab) in zip(axes.flat, keys):
        for label, (t, ch) in runs.items():
            if k in ch:
                ax.plot(t, ch[k] * sc, lw=0.8, label=label)
        for te in events:
            ax.axvline(te, color="k", lw=0.5, ls=":")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(f"{name}: ROP vs WOB control")
    fig.tight_layout()
    fig.savefig(OUT / f"wob_{name}.png", dpi=110)
    plt.close(fig)


def _case_c_metrics(t, ch, sc):
    j = sc.model.motor.index
    m = {"slide_end": {
        "wob_kN": _w(t, ch["wob"], 340, 350) / 1e3,
        "wob_estimate_kN": _w(t, ch.get("wob_estimate", ch["wob"]), 340, 350) / 1e3,
        "doc_mm_per_rev": _w(t, ch["doc"], 340, 350) * 1e3,
        "tob_N_m": _w(t, ch["tob"], 340, 350), "dp_psi": _psi(_w(t, ch["motor_dp"], 340, 350)),
        "rop_m_per_h": _w(t, ch["rop"], 340, 350) * 3600,
        "block_m_per_h": _w(t, ch["block_velocity"], 340, 350) * 3600,
        "hookload_kN": _w(t, ch["hookload"], 340, 350) / 1e3,
        "stator_element_torque_N_m": _w(t, ch["element_torque"][:, j - 1], 340, 350)}}
    pk = {}
    for k, scale, unit in (("doc", 1e3, "mm_per_rev"), ("wob", 1e-3, "kN"), ("tob", 1.0, "N_m"),
                           ("bit_speed", RPM, "rpm")):
        v, tt = _peak(t, ch[k], 350, 450)
        pk[f"{k}_{unit}"], pk[f"{k}_time_s"] = v * scale, tt
    v, tt = _peak(t, ch["motor_dp"], 350, 450)
    pk["dp_psi"], pk["dp_time_s"] = _psi(v), tt
    pk["min_block_m_per_h_350_450"] = _w(t, ch["block_velocity"], 350, 450, np.min) * 3600
    pk["max_block_m_per_h_350_450"] = _w(t, ch["block_velocity"], 350, 450, np.max) * 3600
    sel = (t >= 350) & (t <= 450)
    pk["block_stopped_s_350_450"] = float(np.sum(ch["block_velocity"][sel] * 3600 < 0.5)
                                          * (t[1] - t[0]))
    pk["min_rotor_rpm_350_450"] = _w(t, ch["motor_speed"], 350, 450, np.min) * RPM
    pk["wob_max_350_500_kN"] = _w(t, ch["wob"], 350, 500, np.max) / 1e3
    m["switch_peak"] = pk
    m["rotate_end"] = {
        "wob_kN": _w(t, ch["wob"], 490, 500) / 1e3,
        "wob_estimate_kN": _w(t, ch.get("wob_estimate", ch["wob"]), 490, 500) / 1e3,
        "tob_N_m": _w(t, ch["tob"], 490, 500), "doc_mm_per_rev": _w(t, ch["doc"], 490, 500) * 1e3,
        "dp_psi": _psi(_w(t, ch["motor_dp"], 490, 500)),
        "rop_m_per_h": _w(t, ch["rop"], 490, 500) * 3600,
        "hookload_kN": _w(t, ch["hookload"], 490, 500) / 1e3}
    return m


def case_c_and_f(which=("c", "f")):
    sc = load_scenario(SCEN / f"{CC}c_slide_rotate.toml")
    v_rop = float(to_si(20.0, "m_per_h"))
    t, ch, s = _run(sc, "c_slide_rotate")
    w_set = _w(t, ch["wob"], 340, 350)
    zero_slide = _zero(t, ch, 340, 350)
    zero_rot = _zero(t, ch, 490, 500)
    res = {"setpoints": {"wob_set_kN": w_set / 1e3, "zero_slide_kN": zero_slide / 1e3,
                         "zero_rotate_kN": zero_rot / 1e3, "t_wob_s": T_WOB["corral"],
                         "v_max_m_per_h": V_MAX_FACTOR * 20.0}}
    if "c" in which:
        rop = _case_c_metrics(t, ch, sc) | {"motor": _motor(s, t, ch)}
        runs = {"ROP control": (t, ch)}
        out = {"rop_control": rop}
        shift = zero_rot - zero_slide
        rezero = Schedule([0.0, 350.0, 355.0], [w_set, w_set, w_set - shift])
        variants = {"fixed_zero": (w_set, {}), "rezeroed": (rezero, {}),
                    "rezeroed_soft_gains": (rezero, SOFT_GAINS)}
        for label, (ws, gains) in variants.items():
            ctl = Control(autodriller=_autodriller(T_WOB["corral"], ws, zero_slide, v_rop,
                                                   **gains))
            tw, chw, sw = _run(sc, f"c_slide_rotate_{label}", ctl)
            out[label] = _case_c_metrics(tw, chw, sc) | {"motor": _motor(sw, tw, chw)}
            runs[f"WOB control, {label.replace('_', ' ')}"] = (tw, chw)
        _figure("c_slide_rotate", runs, (T_WOB["corral"], 350.0))
        res["c"] = out
    if "f" in which:
        scf = load_scenario(SCEN / f"{CC}f_rocking.toml")
        raw = json.loads(json.dumps(scf.raw))
        raw["phase"][1]["rocking_amplitude_rpm"] = 0.0
        raw["scenario"]["name"] = "f_no_rocking"
        sc0 = parse_scenario(raw, base=SCEN)
        j = scf.model.motor.index
        ctl = Control(autodriller=_autodriller(T_WOB["corral"], w_set, zero_slide, v_rop))
        out, runs = {}, {}
        for label, scen in (("rocking", scf), ("no_rocking", sc0)):
            tw, chw, sw = _run(scen, f"f_{label}", ctl)
            out[label] = _rock_stats(tw, chw, j) | {"motor": _motor(sw, tw, chw)}
            runs[f"WOB control, {label.replace('_', ' ')}"] = (tw, chw)
        a, b = out["rocking"], out["no_rocking"]
        # (hookload + WOB) with minus without rocking: the drag freed by rocking
        out["drag_freed_kN"] = ((a["hookload_mean_kN"] + a["wob_mean_kN"])
                                - (b["hookload_mean_kN"] + b["wob_mean_kN"]))
        _figure("f_rocking", runs, (T_WOB["corral"], 350.0))
        res["f"] = out
    return res


def _rock_stats(t, ch, j, a=450.0, b=550.0):
    """run.py's rocking statistics plus the autodriller's view (surface WOB, block speed)."""
    sel = (t >= a) & (t <= b)
    return _rock_stats_rop(t, ch, j, a, b) | {
        "wob_estimate_mean_kN": _w(t, ch["wob_estimate"], a, b) / 1e3,
        "block_mean_m_per_h": _w(t, ch["block_velocity"], a, b) * 3600,
        "block_stopped_s": float(np.sum(ch["block_velocity"][sel] * 3600 < 0.5)
                                 * (t[1] - t[0])),
    }


def _poker_metrics(t, ch, top=1040.3, base=1041.3):
    hole = ch["hole_depth"]
    t_in = float(t[np.argmax(hole >= top)]) if np.any(hole >= top) else None
    t_out = float(t[np.argmax(hole >= base)]) if np.any(hole >= base) else None
    dp, m = ch["motor_dp"], {"t_enter_soft_s": t_in, "t_leave_soft_s": t_out}
    if t_in is None:
        return m
    m["dp_hard_before_psi"] = _psi(_w(t, dp, t_in - 10, t_in - 1))
    v, tt = _peak(t, dp, t_in - 1, t_in + 20)
    m["dp_peak_entering_psi"], m["dp_peak_entering_time_s"] = _psi(v), tt
    m["dp_min_entering_psi"] = _psi(float(np.min(dp[(t >= t_in) & (t <= t_in + 20)])))
    m["doc_hard_before_mm"] = _w(t, ch["doc"], t_in - 10, t_in - 1) * 1e3
    m["doc_peak_entering_mm"] = _peak(t, ch["doc"], t_in - 1, t_in + 20)[0] * 1e3
    m["wob_hard_before_kN"] = _w(t, ch["wob"], t_in - 10, t_in - 1) / 1e3
    m["rop_hard_before_m_per_h"] = _w(t, ch["rop"], t_in - 10, t_in - 1) * 3600
    if t_out is None:
        return m
    a = max(t_in + 1, t_out - 20)
    m["dp_soft_steady_psi"] = _psi(_w(t, dp, a, t_out - 1))
    m["wob_soft_steady_kN"] = _w(t, ch["wob"], a, t_out - 1) / 1e3
    m["doc_soft_steady_mm"] = _w(t, ch["doc"], a, t_out - 1) * 1e3
    m["rop_soft_steady_m_per_h"] = _w(t, ch["rop"], a, t_out - 1) * 3600
    m["soft_window_s"] = [a, t_out - 1]
    v, tt = _peak(t, dp, t_out, t[-1])
    m["dp_max_after_leaving_psi"], m["dp_max_after_leaving_time_s"] = _psi(v), tt
    m["dp_min_after_leaving_psi"] = _psi(_w(t, dp, t_out, t_out + 20, np.min))
    m["wob_max_after_leaving_kN"] = _w(t, ch["wob"], t_out, t[-1], np.max) / 1e3
    m["dp_end_psi"] = _psi(_w(t, dp, t[-1] - 10, t[-1]))
    m["rop_end_m_per_h"] = _w(t, ch["rop"], t[-1] - 10, t[-1]) * 3600
    m["wob_end_kN"] = _w(t, ch["wob"], t[-1] - 10, t[-1]) / 1e3
    rec = np.nonzero((t > t_out) & (dp >= 0.95 * np.interp(t_in - 1, t, dp)))[0]
    m["dp_recovered_95pct_s"] = float(t[rec[0]]) if rec.size else None
    return m


def case_poker():
    sc = load_scenario(SCEN / "poker_lake_9875in_interbedded_slide.toml")
    v_rop = float(to_si(30.0, "m_per_h"))
    t, ch, s = _run(sc, "poker_lake")
    rop = _poker_metrics(t, ch) | {"motor": _motor(s, t, ch)}
    t_in = rop["t_enter_soft_s"]
    w_set = _w(t, ch["wob"], t_in - 10, t_in - 1)
    zero = _zero(t, ch, t_in - 10, t_in - 1)
    ctl = Control(autodriller=_autodriller(T_WOB["poker"], w_set, zero, v_rop))
    tw, chw, sw = _run(sc, "poker_lake", ctl)
    wob = _poker_metrics(tw, chw) | {"motor": _motor(sw, tw, chw)}
    ev = [T_WOB["poker"]] + [x for x in (wob["t_enter_soft_s"], wob["t_leave_soft_s"]) if x]
    _figure("poker_lake", {"ROP control": (t, ch), "WOB control": (tw, chw)}, ev)
    return {"setpoints": {"wob_set_kN": w_set / 1e3, "zero_kN": zero / 1e3,
                          "t_wob_s": T_WOB["poker"], "v_max_m_per_h": V_MAX_FACTOR * 30.0},
            "rop_control": rop, "wob_control": wob}


def main(argv):
    names = argv or ["c", "f", "poker"]
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / "wob_metrics.json"
    metrics = json.loads(path.read_text()) if path.is_file() else {}
    t0 = time.perf_counter()
    if "c" in names or "f" in names:
        r = case_c_and_f([n for n in names if n in ("c", "f")])
        metrics["corral_setpoints"] = r.pop("setpoints")
        metrics.update(r)
    if "poker" in names:
        metrics["poker"] = case_poker()
    path.write_text(json.dumps(metrics, indent=2))
    print(json.dumps(metrics, indent=1))
    print(f"wrote {path} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main(sys.argv[1:])
