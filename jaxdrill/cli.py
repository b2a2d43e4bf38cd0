"""The ``jaxdrill`` command line.

``jaxdrill simulate SCENARIO.toml --out DIR`` writes ``DIR/result.csv`` (SI, the columns of
:meth:`jaxdrill.Result.to_pandas`), ``DIR/summary.json`` and the standard figures. A 2-DOF
torsional scenario (``datasets/scenarios/twodof_*.toml``, a ``[params]`` table) is dispatched to
:func:`jaxdrill.twodof.load_twodof_scenario` / :func:`~jaxdrill.twodof.simulate_twodof`: the
table holds its channels (SI), the summary its stick-slip metrics on the steady window (second
half of the run) and the figure ``twodof.png`` bit and top-drive speed and torques. A bad scenario
prints the :class:`~jaxdrill.scenario.ScenarioError` message (no traceback) and exits with 2.
``jaxdrill tnd ...`` is registered when ``calibration.cli_tnd`` is importable (it lives outside
the library: the CLI may dispatch to ``calibration`` lazily, never the reverse).
``jaxdrill hydraulics SCENARIO.toml --out DIR`` runs :func:`jaxdrill.hydraulics_report.run`.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import os
import sys
import time
from pathlib import Path

from ._messages import _first_meaningful, describe_error

__all__ = ["main", "build_parser", "summarise", "motor_summary", "summarise_twodof",
           "describe_error"]

_RPM = 60.0 / (2.0 * math.pi)


def _add_limits(p):
    p.add_argument("--max-elements", type=int, default=None,
                   help="refuse models with more lumped elements (default 5000, "
                   "jaxdrill.sanity.LIMITS)")
    p.add_argument("--force", action="store_true",
                   help="run models above the size limits (memory and run time are estimated "
                   "and printed first)")


def _add_simulate(sub):
    p = sub.add_parser("simulate", help="simulate a TOML scenario and write the result table, "
                       "a summary and plots",
                       description="Simulate a scenario file (see datasets/scenarios/README.md).")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--out", required=True, help="output directory (created if missing)")
    p.add_argument("--dt", type=float, default=None, help="solver step [s]; overrides [run].dt")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time [s]; overrides [run].duration ([simulation].t1 of a "
                   "2-DOF scenario)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--format", choices=("csv", "parquet"), default="csv",
                   help="result table format (parquet needs pyarrow installed)")
    _add_limits(p)
    p.set_defaults(_handler=_simulate)


def _add_sweep(sub):
    p = sub.add_parser("sweep", help="run a scenario over a grid or Latin hypercube of its "
                       "fields: a table of metrics and heat maps",
                       description="Sweep a scenario (see datasets/scenarios/README.md, "
                       "'Sweep files'): chunked, resumable, one row per scenario.")
    p.add_argument("sweep", help="sweep TOML file ([sweep] and [[sweep.field]] tables)")
    p.add_argument("--out", required=True, help="output folder (created if missing; a rerun "
                   "into it resumes the same sweep)")
    p.add_argument("--fresh", action="store_true", help="start over when the folder holds a "
                   "different sweep (its chunks are deleted)")
    p.add_argument("--dask", metavar="ADDRESS", help="run the chunks on a Dask cluster "
                   "(scheduler address, e.g. tcp://host:8786)")
    p.add_argument("--chunk-size", type=int, default=None, help="scenarios per compiled batch; "
                   "overrides [sweep].chunk_size")
    p.add_argument("--no-plots", action="store_true", help="skip the heat maps")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--format", choices=("csv", "parquet"), default=None,
                   help="table format (default: parquet when pyarrow is installed, else csv)")
    _add_limits(p)
    p.set_defaults(_handler=lambda args: importlib.import_module(
        "jaxdrill.scenario_sweep").run_cli(args))


def _add_calibration_command(sub, module_name):
    """Register a command from ``calibration.<module_name>`` (``add_parser``/``run``) if present.

    Dispatched lazily: ``jaxdrill/`` never depends on ``calibration/``; a missing or broken
    calibration module must never break ``jaxdrill simulate``."""
    try:
        if importlib.util.find_spec(f"calibration.{module_name}") is None:
            return
        mod = importlib.import_module(f"calibration.{module_name}")
    except Exception:
        return
    if not (hasattr(mod, "add_parser") and hasattr(mod, "run")):
        return
    p = mod.add_parser(sub)
    p.set_defaults(_handler=lambda args: 0 if mod.run(args) is not None else 1)


def _add_hydraulics(sub):
    """``jaxdrill hydraulics SCENARIO.toml --out DIR`` (:mod:`jaxdrill.hydraulics_report`, imported
    when the command runs)."""
    p = sub.add_parser("hydraulics", help="standpipe pressure, ECD, surge / swab and fluid drag "
                       "of a scenario with a [hydraulics] section",
                       description="Hydraulics of a scenario file (see datasets/scenarios/"
                       "README.md, [hydraulics]).")
    p.add_argument("scenario", help="scenario TOML file with a [hydraulics] section")
    p.add_argument("--out", required=True, help="output directory (created if missing)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--speeds", type=int, default=21, help="trip speeds of the surge / swab "
                   "chart (from 0 to [hydraulics] max_trip_speed)")
    p.set_defaults(_handler=lambda args: importlib.import_module(
        "jaxdrill.hydraulics_report").run(args))


def _add_modes(sub):
    p = sub.add_parser("modes", help="natural frequencies along bit depth and critical RPM "
                       "bands of a scenario", description="Axial and torsional modes along bit "
                       "depth, Campbell crossings and RPM bands to avoid (jaxdrill.modes).")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--out", required=True, help="output directory (created if missing)")
    p.add_argument("--depths", default=None, help="bit depths [m MD]: 'START:STOP:COUNT' or a "
                   "comma list (default: 12 from a fifth of the scenario's bit depth to it)")
    p.add_argument("--top", default="clamped", help="torsional top boundary: clamped, free, "
                   "plain_pi, soft_torque or z_torque (the tuned drives are retuned per depth)")
    p.add_argument("--td-inertia", type=float, default=1000.0,
                   help="top-drive inertia for --top plain_pi/soft_torque/z_torque [kg m²]")
    p.add_argument("--bit", default="free", choices=("free", "on_bottom"))
    p.add_argument("--n-modes", type=int, default=5)
    p.add_argument("--rpm-max", type=float, default=250.0)
    p.add_argument("--margin", type=float, default=0.1,
                   help="band half-width around each critical speed (relative)")
    p.add_argument("--element-length", type=float, default=None,
                   help="re-cut every component to about this element length [m] (default: "
                   "the scenario's elements)")
    p.add_argument("--roller-cone", action="store_true",
                   help="three-cone roller bit: add the 3x axial excitation")
    p.add_argument("--no-plots", action="store_true")
    p.set_defaults(_handler=_modes)


def _modes(args) -> int:
    import numpy as np

    from .modes import report
    from .scenario import load_scenario

    depths = None
    if args.depths:
        if ":" in args.depths:
            a, b, n = args.depths.split(":")
            depths = np.linspace(float(a), float(b), int(n))
        else:
            depths = [float(x) for x in args.depths.split(",")]
    sc = load_scenario(args.scenario)
    s = report(sc, args.out, depths=depths, top=args.top, bit=args.bit, n_modes=args.n_modes,
               rpm_range=(0.0, args.rpm_max), margin=args.margin, td_inertia=args.td_inertia,
               element_length=args.element_length, roller_cone=args.roller_cone,
               plots=not args.no_plots)
    here = s["at_bit_depth"]
    bands = ", ".join(f"{b['rpm_low']:.0f}-{b['rpm_high']:.0f}"
                      for b in here["rpm_bands_to_avoid"]) or "none"
    print(f"jaxdrill: {sc.name}: bit at {here['bit_depth_m']:.0f} m: torsional "
          f"{', '.join(f'{f:.3f}' for f in here['torsional_frequency_hz'])} Hz, axial "
          f"{', '.join(f'{f:.3f}' for f in here['axial_frequency_hz'])} Hz; RPM bands to avoid: "
          f"{bands}; wrote {args.out}")
    return 0


def _add_estimate(sub):
    p = sub.add_parser("estimate", help="virtual downhole sensor: bit speed, WOB, TOB and DOC "
                       "with uncertainty from surface channels",
                       description="State estimation on the simulator over a surface log "
                       "(jaxdrill.estimate; config fields in experiments/estimate/README.md).")
    p.add_argument("config", help="estimate config TOML file")
    p.add_argument("--out", default=None, help="output directory (overrides [report].out)")
    p.add_argument("--method", choices=("ekf", "ukf"), default=None,
                   help="override [estimator].method")
    p.add_argument("--no-plots", action="store_true")
    p.set_defaults(_handler=_estimate)


def _estimate(args) -> int:
    from .estimate import estimate, load_config, report

    model, log, opts, meta = load_config(args.config)
    if args.method:
        opts["method"] = args.method
    est = estimate(model, log, **opts)
    out = args.out or meta["out"]
    s = report(est, out, title=meta["title"], meta=meta, plots=not args.no_plots)
    sc = "".join(f", {k} {s[k]:.3g}" for k in ("bit_speed_rms", "bit_speed_coverage95",
                                               "classification") if k in s)
    print(f"jaxdrill: {meta['scenario']}: {est.method} over {est.log_duration_s:.0f} s of log "
          f"in {est.run_s:.2f} s ({est.realtime_factor:.0f}x real time, compile "
          f"{est.compile_s:.1f} s); mean bit speed {s['mean_bit_speed'] * _RPM:.1f} rpm, stuck "
          f"{100 * s['stuck_fraction']:.0f} %{sc}; {est.message}; wrote {out}")
    return 0


def _add_cache(sub):
    p = sub.add_parser("cache", help="the persistent compilation cache: where it is, its size; "
                       "--clear empties it",
                       description="JAX's persistent compilation cache as jaxdrill sets it up "
                       "(jaxdrill/cache.py; JAXDRILL_CACHE=0 turns it off, JAXDRILL_CACHE_DIR "
                       "moves it).")
    p.add_argument("--clear", action="store_true", help="delete the cached executables")
    p.set_defaults(_handler=_cache)


def _add_import_seed(sub):
    from .seed_import import add_parser

    add_parser(sub)


# command -> (one-line help for `jaxdrill --help`, registration); only the command being run
# is registered in full, so `jaxdrill --help` imports neither JAX nor numpy nor calibration/
_COMMANDS = {
    "simulate": ("simulate a TOML scenario and write the result table, a summary and plots",
                 _add_simulate),
    "sweep": ("run a scenario over a grid or Latin hypercube of its fields: a table of metrics "
              "and heat maps", _add_sweep),
    "hydraulics": ("standpipe pressure, ECD, surge / swab and fluid drag of a scenario with a "
                   "[hydraulics] section", _add_hydraulics),
    "import-seed": ("convert the seed simulator's input workbook (xlsx) into a jaxdrill "
                    "scenario", _add_import_seed),
    "tnd": ("steady torque and drag: friction-factor calibration (calibrate) and T&D plans "
            "(plan)", lambda sub: _add_calibration_command(sub, "cli_tnd")),
    "calibrate": ("dynamic calibration to a time log (TOML)",
                  lambda sub: _add_calibration_command(sub, "cli_calibrate")),
    "modes": ("natural frequencies along bit depth and critical RPM bands of a scenario",
              _add_modes),
    "estimate": ("virtual downhole sensor: bit speed, WOB, TOB and DOC with uncertainty from "
                 "surface channels", _add_estimate),
    "cache": ("the persistent compilation cache: where it is, its size; --clear empties it",
              _add_cache),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``jaxdrill`` parser. ``command`` (the one about to run) is registered with all its
    options and the others as one-line stubs; ``None`` registers every command in full."""
    ap = argparse.ArgumentParser(prog="jaxdrill", description="Drill-string dynamics simulator.")
    sub = ap.add_subparsers(dest="command", required=True)
    for name, (text, register) in _COMMANDS.items():
        if command is None or name == command:
            before = set(sub.choices)
            register(sub)
            if name in sub.choices or name in before:
                continue
        # a stub: listed in --help; (a calibration command that failed to register says so)
        stub = sub.add_parser(name, help=text, add_help=False)
        stub.add_argument("_rest", nargs=argparse.REMAINDER)
        stub.set_defaults(_handler=lambda args, n=name: _unavailable(n))
    return ap


def _unavailable(name) -> int:
    raise RuntimeError(f"the {name!r} command is not available: its module (calibration/) "
                       "could not be imported; run from the repository root or reinstall")


def _cache(args) -> int:
    from . import cache

    st = cache.status()
    if args.clear:
        n = cache.clear()
        where = st["directory"] or cache.directory()
        print(f"jaxdrill: removed {n} cached executables from {where}")
        return 0
    state = "on" if st["enabled"] else "off"
    print(f"jaxdrill: compilation cache {state} ({st['reason']}); folder "
          f"{st['directory'] or cache.directory()}: {st['entries']} entries, "
          f"{st['traced_programs']} traced programs, {st['bytes'] / 1e6:.1f} MB")
    return 0


def _window_stats(t, ch, t0, t1) -> dict:
    """Means and extremes of the main channels over t0 <= t <= t1 (field and SI units)."""
    import numpy as np

    sel = (t >= t0) & (t <= t1)
    if not np.any(sel):
        return {}
    w = np.asarray(ch["bit_speed"])[sel]
    mean_w = float(np.mean(w))
    out = {
        "t_start_s": float(t0), "t_end_s": float(t1),
        "mean_wob_N": float(np.mean(np.asarray(ch["wob"])[sel])),
        "mean_tob_N_m": float(np.mean(np.asarray(ch["tob"])[sel])),
        "mean_rop_m_per_h": float(np.mean(np.asarray(ch["rop"])[sel]) * 3600.0),
        "mean_hookload_N": float(np.mean(np.asarray(ch["hookload"])[sel])),
        "mean_surface_torque_N_m": float(np.mean(np.asarray(ch["surface_torque"])[sel])),
        "mean_bit_rpm": mean_w * _RPM,
        "max_bit_rpm": float(np.max(w)) * _RPM,
        "min_bit_rpm": float(np.min(w)) * _RPM,
    }
    # stick-slip severity (max - min) / (2 mean) of the bit speed (a common field definition)
    out["stick_slip_severity"] = (float((np.max(w) - np.min(w)) / (2 * mean_w))
                                  if abs(mean_w) > 1e-6 else None)
    return out


def summarise(res, drive, scenario=None) -> dict:
    """Key numbers of a result: final ROP, per-phase means (WOB, TOB, ROP, hookload, torque),
    bit speed extremes and stick-slip severity, first bit motion times. SI with unit suffixes
    (rpm and m/h where named so)."""
    import numpy as np

    t = np.asarray(res.ts)
    ch = {k: np.asarray(v) for k, v in res.channels.items()}
    starts = list(getattr(drive, "phase_starts", ()) or [0.0])
    names = list(getattr(drive, "phase_names", ()) or ["log"])
    ends = starts[1:] + [float(t[-1])]
    phases = []
    for name, a, b in zip(names, starts, ends):
        st = _window_stats(t, ch, a, min(b, float(t[-1])))
        if st:
            phases.append({"name": name, **st})
    bit_rpm = ch["bit_speed"] * _RPM
    moving = np.nonzero(np.abs(bit_rpm) > 1.0)[0]
    v_bit = ch["bit_velocity"] * 3600.0
    axial = np.nonzero(np.abs(v_bit) > 1.0)[0]
    out = {
        "scenario": getattr(scenario, "name", ""),
        "duration_s": float(t[-1]),
        "n_elements": int(ch["element_speed"].shape[1]),
        "final_rop_m_per_h": float(ch["rop"][-1] * 3600.0),
        "final_bit_depth_m": float(ch["bit_depth"][-1]),
        "final_hole_depth_m": float(ch["hole_depth"][-1]),
        "max_bit_rpm": float(np.max(bit_rpm)),
        "min_bit_rpm": float(np.min(bit_rpm)),
        "first_bit_rotation_s": float(t[moving[0]]) if moving.size else None,
        "first_bit_axial_motion_s": float(t[axial[0]]) if axial.size else None,
        "last_phase": phases[-1] if phases else {},
        "phases": phases,
        "num_steps": int(np.asarray(res.stats.get("num_steps", 0))),
    }
    if "motor_dp" in ch:
        out["motor"] = motor_summary(t, ch)
    return out


def _runs(t, flag):
    """(start, duration) of each run of True in ``flag`` on the grid ``t``."""
    import numpy as np

    f = np.concatenate([[False], np.asarray(flag, bool), [False]])
    d = np.diff(f.astype(int))
    a, b = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    return [(float(t[i]), float(t[j - 1] - t[i]) + dt) for i, j in zip(a, b)]


def motor_summary(t, ch, backoff_rpm=-1.0) -> dict:
    """Mud-motor numbers of a result: max differential pressure and SPP, stall (first time,
    total and first-episode duration, count), rotor speed range, and back-off of the string at
    the motor (stator speed below ``backoff_rpm``: first time and total time). SI, psi where
    named so."""
    import numpy as np

    from .units import from_si

    t = np.asarray(t)
    dp, spp = np.asarray(ch["motor_dp"]), np.asarray(ch["standpipe_pressure"])
    stall = _runs(t, np.asarray(ch["motor_stalled"]) > 0.5)
    st_rpm = np.asarray(ch["stator_speed"]) * _RPM
    back = _runs(t, st_rpm < backoff_rpm)
    k = int(np.argmax(dp))
    return {
        "max_flow_gpm": float(from_si(float(np.max(ch["flow_rate"])), "gpm")),
        "max_motor_dp_Pa": float(dp[k]), "max_motor_dp_psi": float(from_si(float(dp[k]), "psi")),
        "max_motor_dp_time_s": float(t[k]),
        "max_spp_Pa": float(np.max(spp)), "max_spp_psi": float(from_si(float(np.max(spp)), "psi")),
        "max_motor_torque_N_m": float(np.max(ch["motor_torque"])),
        "max_rotor_rpm": float(np.max(ch["motor_speed"]) * _RPM),
        "stalled": bool(stall),
        "first_stall_s": stall[0][0] if stall else None,
        "first_stall_duration_s": stall[0][1] if stall else None,
        "stall_time_s": float(sum(d for _, d in stall)),
        "stall_count": len(stall),
        "min_stator_rpm": float(np.min(st_rpm)),
        "min_stator_rpm_time_s": float(t[int(np.argmin(st_rpm))]),
        "backoff_threshold_rpm": float(backoff_rpm),
        "first_backoff_s": back[0][0] if back else None,
        "backoff_time_s": float(sum(d for _, d in back)),
    }


def _check_format(fmt) -> None:
    if fmt == "parquet" and importlib.util.find_spec("pyarrow") is None:
        raise UsageError("--format parquet needs pyarrow (pip install pyarrow); use --format "
                          "csv")


class UsageError(ValueError):
    """A command-line option that cannot be used; the message says which and what to do."""


def _limits(args):
    """The sanity limits the options ask for (a context manager)."""
    from . import sanity

    kw = {} if args.max_elements is None else {"max_elements": args.max_elements}
    return sanity.limits(force=args.force, **kw)


def _print_estimate(model, t1, dt, save_every) -> None:
    """Before a big run (over a minute of run time, 1000 elements or 500 MB of outputs): its
    estimated size and run time, on stderr."""
    from . import sanity

    est = sanity.estimate(model.n, t1, dt, int(t1 / save_every) + 1)
    if est["run_s"] < 60 and model.n < 1000 and est["output_bytes"] < 5e8:
        return
    print(f"jaxdrill: large run: {model.n} elements, {est['steps']} steps of {dt:g} s; outputs "
          f"~{est['output_bytes'] / 1e6:.3g} MB, run ~{est['run_s']:.3g} s after compilation "
          "(estimates)", file=sys.stderr)


def _simulate(args) -> int:
    import dataclasses

    from .scenario import is_twodof_scenario, load_scenario

    _check_format(args.format)
    for opt in ("dt", "duration"):
        v = getattr(args, opt)
        if v is not None and not (v > 0 and math.isfinite(v)):
            raise UsageError(f"--{opt} must be > 0 [s] (got {v!r})")
    if is_twodof_scenario(args.scenario):
        return _simulate_twodof(args)
    from ._outputs import OutputFolder, prepare_folder

    prepare_folder(args.out)
    with _limits(args):
        sc = load_scenario(args.scenario)
    if args.duration is not None:
        sc = dataclasses.replace(sc, run=dataclasses.replace(sc.run,
                                                             duration=float(args.duration)))
    dt = sc.run.dt if args.dt is None else args.dt
    if dt > sc.run.save_every:
        raise UsageError(f"--dt {dt:g} s is larger than the output interval [run].save_every "
                          f"({sc.run.save_every:g} s); use a smaller step")
    out = OutputFolder(args.out)
    t0 = time.perf_counter()
    try:
        _print_estimate(sc.model, sc.run.duration, dt, sc.run.save_every)
        with _limits(args):
            res = sc.run_simulation(progress=not args.no_progress, dt=dt)
        wall = time.perf_counter() - t0
        written = _write_simulation(sc, res, out, args, wall)
    except BaseException as e:
        out.fail(describe_error(e), {"scenario": sc.name,
                                     "wall_time_s": time.perf_counter() - t0})
        raise
    summary = json.loads(written[-1].read_text())
    mot = ""
    if "motor" in summary:
        m = summary["motor"]
        mot = (f"motor: max dP {m['max_motor_dp_psi']:.0f} psi, SPP {m['max_spp_psi']:.0f} psi, "
               + (f"stall at {m['first_stall_s']:.1f} s for {m['first_stall_duration_s']:.1f} s"
                  if m["stalled"] else "no stall")
               + f", min stator {m['min_stator_rpm']:.1f} rpm; ")
    print(f"jaxdrill: {sc.name}: {summary['duration_s']:.1f} s simulated in {wall:.1f} s; "
          f"{mot}wrote {', '.join(str(p) for p in written)}")
    return 0


def _write_simulation(sc, res, out, args, wall):
    """The table, summary and figures of a lumped-string run, through ``out``
    (:class:`jaxdrill._outputs.OutputFolder`)."""
    from .plots import element_labels, save_standard_plots

    df = res.to_pandas()
    if args.format == "parquet":
        df.to_parquet(out.file("result.parquet"))
    else:
        df.to_csv(out.file("result.csv"))
    summary = summarise(res, sc.drive, sc)
    summary["wall_time_s"] = wall
    if not args.no_plots:
        labels = element_labels(sc.string, sc.run.element_length)
        save_standard_plots(res, out.partial, sc.drive, name=sc.name, labels=labels)
    return out.commit(summary)


# SI units of the 2-DOF channels (column names of the result table)
def summarise_twodof(res, t_steady: float, name="", stuck_threshold=0.1) -> dict:
    """Stick-slip metrics of a 2-DOF result on its steady window t >= ``t_steady`` [s]:
    severity (max − min) / (2 mean) of bit speed, peak bit speed, stuck fraction
    (|ω_b| < ``stuck_threshold`` rad/s), period, means of bit speed, TOB and drive torque."""
    import numpy as np

    from . import metrics

    t = np.asarray(res.ts)
    ch = {k: np.asarray(v) for k, v in res.channels.items()}
    sl = metrics.window(t, t_steady)
    w = ch["bit_speed"][sl]
    m = {k: float(v) for k, v in metrics.stick_slip_metrics(t[sl], w, stuck_threshold).items()}
    mean_w = m["mean_bit_speed"]
    return {
        "scenario": name, "model": "twodof", "duration_s": float(t[-1]),
        "steady_window_s": [float(t[sl][0]), float(t[-1])],
        "stick_slip_severity": m["severity"] if abs(mean_w) > 1e-9 else None,
        "peak_bit_speed_rad_per_s": m["peak_bit_speed"],
        "peak_bit_rpm": m["peak_bit_speed"] * _RPM,
        "stuck_fraction": m["stuck_fraction"], "stuck_threshold_rad_per_s": stuck_threshold,
        "period_s": m["period"] if math.isfinite(m["period"]) else None,
        "mean_bit_speed_rad_per_s": mean_w, "mean_bit_rpm": mean_w * _RPM,
        "mean_top_drive_rpm": float(np.mean(ch["top_drive_speed"][sl])) * _RPM,
        "mean_tob_N_m": float(np.mean(ch["tob"][sl])),
        "mean_surface_torque_N_m": float(np.mean(ch["surface_torque"][sl])),
        "max_surface_torque_N_m": float(np.max(ch["surface_torque"][sl])),
        "num_steps": int(np.asarray(res.stats.get("num_steps", 0))),
    }


def _simulate_twodof(args) -> int:
    import numpy as np
    import pandas as pd

    from ._outputs import OutputFolder
    from .plots import save_twodof_plot
    from .scenario import ScenarioError
    from .twodof import load_twodof_scenario, simulate_twodof

    if args.format == "parquet":
        raise UsageError("--format parquet is not supported for 2-DOF scenarios; use --format "
                          "csv")
    try:
        sc = load_twodof_scenario(args.scenario)
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    name = sc.meta.get("scenario", {}).get("name") or Path(args.scenario).stem
    t1 = float(args.duration) if args.duration is not None else sc.t1
    dt = float(args.dt) if args.dt is not None else sc.dt
    save_every = sc.save_every or max(dt, min(0.05, t1 / 200.0))
    out = OutputFolder(args.out)
    t0 = time.perf_counter()
    try:
        res = simulate_twodof(sc.params, sc.drive, t1, dt=dt, save_every=save_every, y0=sc.y0)
        wall = time.perf_counter() - t0
        from .channels import column_name

        cols = {column_name(k): np.asarray(v) for k, v in res.channels.items()}
        df = pd.DataFrame(cols, index=pd.Index(np.asarray(res.ts), name="time_s"))
        df.to_csv(out.file("result.csv"))
        summary = summarise_twodof(res, 0.5 * float(np.asarray(res.ts)[-1]), name=name)
        summary.update(mode=sc.drive.mode, friction=sc.params.friction, dt_s=dt,
                       wall_time_s=wall)
        if not args.no_plots:
            save_twodof_plot(res, out.partial, name=name)
        written = out.commit(summary)
    except BaseException as e:
        out.fail(describe_error(e), {"scenario": name})
        raise
    sev = summary["stick_slip_severity"]
    print(f"jaxdrill: {name} (2-DOF, {sc.drive.mode} drive): {t1:.1f} s simulated in "
          f"{wall:.1f} s; severity {sev if sev is None else round(sev, 3)}; "
          f"wrote {', '.join(str(p) for p in written)}")
    return 0


def _command_of(argv) -> str | None:
    for a in argv:
        if not a.startswith("-"):
            return a
    return None


def main(argv=None) -> int:
    """Entry point of the ``jaxdrill`` command; returns the exit code. A failure prints one
    line, ``jaxdrill: <what>: <cause> (<fix>)``, to stderr and returns 2 (130 when
    interrupted); ``JAXDRILL_TRACEBACK=1`` re-raises it instead."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = _command_of(argv)
    ap = build_parser(command if command in _COMMANDS else "")
    args = ap.parse_args(argv)
    try:
        return int(args._handler(args) or 0)
    except SystemExit as e:  # a calibration command ends with SystemExit("message")
        if e.code is None or isinstance(e.code, int):
            return int(e.code or 0)
        print(f"jaxdrill: error: {_first_meaningful(str(e.code))}", file=sys.stderr)
        return 2
    except BaseException as e:
        if os.environ.get("JAXDRILL_TRACEBACK", "") not in ("", "0"):
            raise
        print(f"jaxdrill: {describe_error(e)}", file=sys.stderr)
        return 130 if isinstance(e, KeyboardInterrupt) else 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
