"""``jaxdrill calibrate CONFIG.toml``: dynamic calibration of a model to a time log.

    python -m calibration.cli_calibrate datasets/calibration/dsats_rotating.toml

The TOML file (paths relative to it; SI values unless a key says otherwise):

- ``scenario``: a jaxdrill scenario file (string, well, friction, rock: the base model).
- ``[log]``: ``format`` (``dsats``, ``csv``, ``witsml``, ``las``), ``path`` (file, or folder of
  WITSML logs), ``map`` (csv: list of ``name=COLUMN:unit``), ``block_up`` (block position is a
  height, default true), ``bit_depth_m`` with ``bit_depth_at_s``: bit depth at that log time,
  to rebuild a bit-depth channel from the block height when the log has none.
- ``[[window]]``: ``name``, ``start_s``, ``end_s``, optional ``bit_depth_m``, ``hole_depth_m``,
  ``on_bottom``, ``wob0_N``; or ``[windows_by_state]`` with ``states`` (names of
  :func:`calibration.segmentation.rig_states`), ``min_duration_s``, ``max_duration_s``,
  ``max_windows``.
- ``[[channel]]``: ``name`` (hookload, torque, bit_rpm), ``scale`` [SI] (default: estimated),
  ``huber`` (δ in scaled units, default 3), ``shift_s``, ``weight``.
- ``[fit]``: ``parameters`` (names of :mod:`calibration.params`), ``bounds`` (table name ->
  [low, high]), ``prior`` (table name -> [mean, sd], natural units: a Gaussian prior, for
  parameters the data resolve only in combination), ``optimiser`` (lm, trf, adam, lbfgs),
  ``max_iter``, ``n_starts``, ``seed``, ``dt_s`` (simulator step, default 0.01), ``spinup_s``
  (default 20).
- ``[report]``: ``out`` folder, ``title``.
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import time

import numpy as np

__all__ = ["add_parser", "run", "main", "load_config", "build_problem"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``calibrate`` on an argparse ``subparsers``."""
    p = subparsers.add_parser("calibrate", help="dynamic calibration to a time log (TOML)")
    _args(p)
    p.set_defaults(func=run)
    return p


def _args(p):
    p.add_argument("config", help="calibration TOML file")
    p.add_argument("--out", help="report folder (overrides [report].out)")
    p.add_argument("--max-iter", type=int, help="override [fit].max_iter")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")


def load_config(path) -> dict:
    import tomllib

    from calibration.params import ConfigError

    if not os.path.isfile(path):
        raise ConfigError(f"{path}: config file not found")
    with open(path, "rb") as fh:
        try:
            cfg = tomllib.load(fh)
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{path}: not valid TOML: {e}") from None
    allowed = {"scenario", "log", "window", "windows_by_state", "channel", "fit", "report"}
    bad = sorted(set(cfg) - allowed)
    if bad:
        raise ConfigError(f"{path}: unknown section(s) {bad}; allowed: {sorted(allowed)}")
    for need in ("scenario", "log", "channel", "fit"):
        if need not in cfg:
            raise ConfigError(f"{path}: missing '{need}'")
    cfg["_base"] = os.path.dirname(os.path.abspath(path))
    return cfg


def _read_log(lc: dict, base: str):
    from calibration.params import ConfigError

    fmt = lc.get("format", "csv")
    path = os.path.join(base, lc["path"])
    if fmt == "dsats":
        from calibration.csvlog import DSATS_MAP, read_csv

        return read_csv(path, DSATS_MAP, header=False)
    if fmt == "csv":
        from calibration.csvlog import parse_map, read_csv

        return read_csv(path, parse_map(lc.get("map", [])), header=lc.get("header", True))
    if fmt == "las":
        from calibration.las import read_las

        return read_las(path)
    if fmt == "witsml":
        from calibration.channels import VOLVE_MAP
        from calibration.witsml import read_logs

        files = sorted(glob.glob(os.path.join(path, lc.get("glob", "GenTime*.xml"))))
        if not files:
            raise ConfigError(f"[log] no WITSML logs matching {lc.get('glob', 'GenTime*.xml')}"
                              f" in {path}")
        return read_logs(files).mapped(lc.get("map", VOLVE_MAP), keep_others=False)
    raise ConfigError(f"[log] format {fmt!r}: choose dsats, csv, las or witsml")


def build_problem(cfg: dict):
    """(problem, fit options, log) from a loaded config."""
    from calibration import dynamic as dyn
    from calibration.losses import ChannelSpec
    from calibration.params import ConfigError, ParamSet
    from jaxdrill.scenario import load_scenario

    base = cfg["_base"]
    sc = load_scenario(os.path.join(base, cfg["scenario"]))
    lc = cfg["log"]
    log = _read_log(lc, base)
    if log.index_kind != "time":
        raise ConfigError("[log] must be a time log")
    if "bit_depth" not in log and "bit_depth_m" in lc:
        t_ref = float(lc.get("bit_depth_at_s", log.index[0]))
        h = log["block_position"]
        ok = np.isfinite(h)
        h_ref = float(np.interp(t_ref, log.index[ok], h[ok]))
        sign = 1.0 if lc.get("block_up", True) else -1.0
        log.channels["bit_depth"] = float(lc["bit_depth_m"]) + sign * (h_ref - h)
    chans = []
    for c in cfg["channel"]:
        unknown = set(c) - {"name", "scale", "huber", "shift_s", "weight", "spike_k"}
        if unknown:
            raise ConfigError(f"[[channel]] unknown key(s) {sorted(unknown)}")
        chans.append(ChannelSpec(c["name"], scale=c.get("scale"), weight=c.get("weight", 1.0),
                                 shift=c.get("shift_s", 0.0), huber=c.get("huber", 3.0),
                                 spike_k=c.get("spike_k", 8.0)))
    if "window" in cfg:
        wins = [dyn.Window(float(w["start_s"]), float(w["end_s"]), w.get("name", f"w{i}"),
                           w.get("state", ""), w.get("bit_depth_m"), w.get("hole_depth_m"),
                           bool(w.get("on_bottom", False)), w.get("wob0_N"))
                for i, w in enumerate(cfg["window"])]
    elif "windows_by_state" in cfg:
        from calibration.segmentation import rig_states

        ws = cfg["windows_by_state"]
        wins = dyn.windows_from_states(log, rig_states(log), ws["states"],
                                       ws.get("min_duration_s", 60.0),
                                       ws.get("max_duration_s", 600.0),
                                       ws.get("max_windows", 4))
        if not wins:
            raise ConfigError(f"[windows_by_state] no run of {ws['states']} long enough")
    else:
        raise ConfigError("give [[window]] entries or [windows_by_state]")
    fc = cfg["fit"]
    if "parameters" not in fc:
        raise ConfigError("[fit] parameters: missing (e.g. ['mu.open_hole', 'block_weight'])")
    pset = ParamSet(fc["parameters"], sc.model, bounds=fc.get("bounds"))
    prepared = dyn.prepare(log, wins, chans, spinup=float(fc.get("spinup_s", 20.0)),
                           block_up=bool(lc.get("block_up", True)),
                           block_smooth=int(lc.get("block_smooth", 1)))
    unknown = set(fc) - {"parameters", "bounds", "prior", "optimiser", "max_iter", "n_starts",
                         "seed", "dt_s", "spinup_s"}
    if unknown:
        raise ConfigError(f"[fit] unknown key(s) {sorted(unknown)}")
    prob = dyn.Problem(sc.model, pset, prepared, chans, dt=float(fc.get("dt_s", 1e-2)),
                       prior=fc.get("prior"))
    opts = {"optimiser": fc.get("optimiser", "lm"), "n_starts": int(fc.get("n_starts", 1)),
            "seed": int(fc.get("seed", 0)), "max_iter": int(fc.get("max_iter", 20))}
    return prob, opts, log


def run(args) -> dict:
    from calibration import dynamic as dyn
    from calibration.report import write_report

    cfg = load_config(args.config)
    t0 = time.perf_counter()
    prob, opts, log = build_problem(cfg)
    if args.max_iter:
        opts["max_iter"] = args.max_iter
    res = dyn.fit(prob, progress=not args.no_progress, **opts)
    out = args.out or os.path.join(cfg["_base"], cfg.get("report", {}).get("out", "out"))
    rep = write_report(prob, res, out, cfg.get("report", {}).get("title", "Dynamic calibration"),
                       extra={"config": os.path.abspath(args.config),
                              "total_wall_s": time.perf_counter() - t0},
                       plots=not args.no_plots)
    print(res.table())
    print(f"loss {res.loss0:.4g} -> {res.loss:.4g}; report: {rep['markdown']}")
    return {"result": res, "report": rep}


def build_parser():
    p = argparse.ArgumentParser(prog="python -m calibration.cli_calibrate",
                                description="dynamic calibration to a time log")
    _args(p)
    return p


def main(argv=None):
    from calibration.channels import ChannelError
    from calibration.params import ConfigError

    args = build_parser().parse_args(argv)
    try:
        run(args)
    except (ConfigError, ChannelError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
