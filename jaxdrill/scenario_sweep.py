"""``jaxdrill sweep SWEEP.toml --out DIR``: a scenario file run over a design of its fields.

A sweep file names a scenario, the fields to vary (any numeric field of the scenario by its TOML
path with its unit suffix, e.g. ``phase[0].rotary_speed_rpm``, ``friction.mu_k_open``,
``string.component[2].length_m``) and the metrics to compute; a full-factorial grid or a Latin
hypercube gives the rows. Read with :mod:`jaxdrill.config` (the one TOML reader)::

    [sweep]
    scenario = "hebron_12in_drill_trip.toml"   # relative to this file
    design = "grid"                            # or "lhs" (samples, seed)
    metrics = ["stick_slip_severity", "mean_surface_torque", "max_hookload"]
    window_start_s = 120                       # metrics over t >= 120 s (default: second half)
    chunk_size = 16

    [[sweep.field]]
    path = "phase[0].rotary_speed_rpm"
    values = [60, 90, 120]                     # or min/max/n (grid), min/max (lhs), log

Each row's scenario is parsed and checked on the host (:func:`jaxdrill.scenario.parse_scenario`,
:mod:`jaxdrill.sanity`); rows whose models share array shapes are stacked and solved in one
``jit(vmap(simulate))`` call per chunk (one compilation for the sweep; a field that changes
shapes, e.g. an element count, compiles once per shape). A row that cannot be built (its error)
or whose solve fails (the result code's message) is recorded in the table with ``ok`` False and
``error``, never losing its chunk. The chunk loop, resume and fingerprint are
:func:`jaxdrill.sweep.run_design`: the fingerprint covers the sweep file, the scenario file and
the files it reads, the design, the metrics and the library versions.

Outputs in DIR: ``sweep.csv`` (or ``.parquet``; one row per scenario: ``scenario``, the swept
fields, the metrics with SI unit suffixes, ``ok``, ``error``, ``warning``), ``summary.json``,
and heat maps ``heatmap_<metric>.png`` (:func:`jaxdrill.plots.sweep_figures`), written to
temporary names and renamed when complete; the chunks and ``manifest.json`` make a rerun resume.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import re
import time
import warnings
from pathlib import Path

import numpy as np

from . import config
from .config import ConfigError, Field

__all__ = ["SweepError", "SweepSpec", "load_sweep", "run_sweep", "run_cli", "METRIC_STATS",
           "SPECIAL_METRICS", "SCHEMA"]


class SweepError(ConfigError):
    """A sweep file that cannot be used; the message names the field and the fix."""


METRIC_STATS = ("mean", "max", "min", "std", "final")
# name -> (channels it needs, doc)
SPECIAL_METRICS = {
    "stick_slip_severity": ("bit_speed", "(max - min) / (2 mean) of bit speed"),
    "stuck_fraction": ("bit_speed", "time share with |bit speed| < stuck_threshold"),
    "bit_speed_period": ("bit_speed", "period of the bit-speed oscillation [s]"),
}
_SCALAR = ("hookload", "surface_torque", "top_drive_speed", "block_velocity", "block_position",
           "bit_depth", "hole_depth", "wob", "tob", "doc", "bit_speed", "bit_velocity", "rop",
           "flow_rate", "motor_torque", "motor_speed", "motor_dp", "standpipe_pressure",
           "stator_speed")

SCHEMA = {
    "sweep": (
        Field("scenario", "str", "scenario TOML file, relative to the sweep file"),
        Field("design", "str", "full-factorial grid or Latin hypercube", "grid",
              choices=("grid", "lhs")),
        Field("samples", "int", "rows of a Latin hypercube (design = \"lhs\")", check=">0"),
        Field("seed", "int", "random seed of the Latin hypercube", 0, ">=0"),
        Field("chunk_size", "int", "scenarios per compiled batch (memory is bounded by it)", 16,
              ">0"),
        Field("metrics", "str", "metric names (a list or a comma-separated string): "
              "stick_slip_severity, stuck_fraction, bit_speed_period, or <stat>_<channel> with "
              "stat mean/max/min/std/final and a scalar channel (mean_surface_torque)",
              "stick_slip_severity, mean_surface_torque, mean_hookload, mean_rop"),
        Field("window_start", "time", "metrics over t >= window_start; default: the second "
              "half of the run", check=">=0"),
        Field("stuck_threshold", "angular_velocity", "bit speed below which the bit counts as "
              "stuck", 0.1, ">0"),
    ),
    "sweep.field": (
        Field("path", "str", "the scenario field by its TOML path with its unit suffix, e.g. "
              "phase[0].rotary_speed_rpm, friction.mu_k_open, string.component[2].length_m"),
        Field("values", "number", "the values of a grid axis (in the path's unit)", array=True),
        Field("min", "number", "lower end (grid with n, or the Latin hypercube's bound)"),
        Field("max", "number", "upper end"),
        Field("n", "int", "grid points from min to max", check=">0"),
        Field("log", "bool", "log spacing (grid) / log-uniform sampling (lhs)", False),
    ),
}


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep file (picklable: it travels to Dask workers)."""

    path: str
    scenario_path: str
    scenario_raw: dict
    fields: tuple  # (path, section, key, field dim)
    design_kind: str
    metrics: tuple
    window_start: float | None
    stuck_threshold: float
    chunk_size: int
    design_rows: tuple  # of tuples, one value per field

    def design(self):
        import pandas as pd

        return pd.DataFrame(list(self.design_rows), columns=[f[0] for f in self.fields])


_TOKEN = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(\[(\d+)\])?$")


def _split(path: str, where: str):
    out = []
    for tok in path.split("."):
        m = _TOKEN.match(tok)
        if not m:
            raise SweepError(f"{where}: {path!r} is not a TOML path like phase[0].rpm or "
                             "friction.mu_k_open")
        out.append((m.group(1), None if m.group(3) is None else int(m.group(3))))
    return out


def _locate(raw: dict, path: str, where: str, create: bool = False):
    """(table, key) of ``path`` in the scenario dict ``raw``."""
    toks = _split(path, where)
    node = raw
    for name, idx in toks[:-1]:
        if name not in node:
            if not create or idx is not None:
                raise SweepError(f"{where}: the scenario has no [{name}] for {path!r}")
            node[name] = {}
        node = node[name]
        if idx is not None:
            if not isinstance(node, list) or idx >= len(node):
                n = len(node) if isinstance(node, list) else 0
                raise SweepError(f"{where}: {path!r}: the scenario has {n} [[{name}]] tables "
                                 f"(index 0..{n - 1})")
            node = node[idx]
        if not isinstance(node, dict):
            raise SweepError(f"{where}: {path!r}: {name} is not a table")
    name, idx = toks[-1]
    if idx is not None:
        raise SweepError(f"{where}: {path!r}: the last part must be a key with its unit suffix")
    return node, name


def _section_of(path: str) -> str:
    return ".".join(re.sub(r"\[\d+\]", "", t) for t in path.split(".")[:-1])


def _check_field(raw, path, where):
    from .scenario import SCHEMA as SC

    section = _section_of(path)
    if section not in SC:
        raise SweepError(f"{where}: {path!r}: [{section}] is not a scenario section; sections: "
                         f"{', '.join(SC)}")
    key = path.split(".")[-1]
    f, unit = config.match_key(key, SC[section])
    if f is None:
        raise SweepError(f"{where}: {path!r}: {key!r} is not a field of [{section}]; its "
                         f"fields: {', '.join(config.describe(g) for g in SC[section])}")
    if f.dim in ("str", "bool") or f.array:
        raise SweepError(f"{where}: {path!r}: only single numbers can be swept ({f.name} is "
                         f"{'a list' if f.array else 'a ' + f.dim})")
    if f.dim not in config.PLAIN and unit == "":
        raise SweepError(f"{where}: {path!r} needs a unit suffix: one of "
                         f"{', '.join(config.field_keys(f))}")
    _locate(copy.deepcopy(raw), path, where, create=True)
    return section, key, f.dim


def _metrics(text, where):
    names = [m.strip() for m in re.split(r"[,\s]+", text) if m.strip()]
    if not names:
        raise SweepError(f"{where}: give at least one metric")
    for m in names:
        if m in SPECIAL_METRICS:
            continue
        stat, _, ch = m.partition("_")
        if stat not in METRIC_STATS or ch not in _SCALAR:
            raise SweepError(f"{where}: unknown metric {m!r}; use {', '.join(SPECIAL_METRICS)} "
                             f"or <stat>_<channel> with stat one of {', '.join(METRIC_STATS)} "
                             f"and channel one of {', '.join(_SCALAR)}")
    return tuple(dict.fromkeys(names))


def load_sweep(path) -> SweepSpec:
    """Read and check a sweep file (module docstring); errors raise :class:`SweepError`."""
    from .sweep import grid_design, random_design

    path = Path(path)
    data = config.read_toml(path, "sweep file", error=SweepError)
    config.check_sections(data, ("sweep",), error=SweepError)
    if "sweep" not in data:
        raise SweepError(f"{path}: [sweep]: missing; give [sweep] with scenario = \"...\" and "
                         "[[sweep.field]] tables")
    tbl = dict(data["sweep"])
    if isinstance(tbl.get("metrics"), list):
        tbl["metrics"] = ", ".join(str(m) for m in tbl["metrics"])
    sw = config.parse_table(tbl, SCHEMA["sweep"], "sweep", ("field",), error=SweepError)
    if sw["scenario"] is None:
        raise SweepError("sweep.scenario: missing; give the scenario file, e.g. scenario = "
                         "\"hebron_12in_drill_trip.toml\" (relative to the sweep file)")
    scen = (path.parent / sw["scenario"]).resolve()
    from .scenario import ScenarioError

    raw = config.read_toml(scen, "scenario file (sweep.scenario)", error=ScenarioError)
    fl = data["sweep"].get("field")
    if not isinstance(fl, list) or not fl:
        raise SweepError("sweep.field: missing; give one [[sweep.field]] table per swept field "
                         "(path = \"...\", values = [...] or min/max/n)")
    fields, axes, bounds, logs = [], {}, {}, []
    for i, t in enumerate(fl):
        where = f"sweep.field[{i}]"
        p = config.parse_table(t, SCHEMA["sweep.field"], where, error=SweepError)
        if not p["path"]:
            raise SweepError(f"{where}.path: missing; give the scenario field, e.g. path = "
                             "\"friction.mu_k_open\"")
        if p["path"] in axes or p["path"] in bounds:
            raise SweepError(f"{where}.path: {p['path']!r} is swept twice")
        section, key, dim = _check_field(raw, p["path"], f"{where}.path")
        fields.append((p["path"], section, key, dim))
        if p["log"]:
            logs.append(p["path"])
        if sw["design"] == "grid":
            if p["values"] is not None:
                if p["min"] is not None or p["max"] is not None:
                    raise SweepError(f"{where}: give values or min/max/n, not both")
                vals = np.asarray(p["values"], float)
            else:
                if p["min"] is None or p["max"] is None or p["n"] is None:
                    raise SweepError(f"{where}: a grid axis needs values = [...] or min, max and "
                                     "n")
                lo, hi = float(p["min"]), float(p["max"])
                if p["log"] and not (lo > 0 and hi > 0):
                    raise SweepError(f"{where}: log spacing needs min > 0 and max > 0")
                vals = (np.geomspace(lo, hi, p["n"]) if p["log"]
                        else np.linspace(lo, hi, p["n"]))
            axes[p["path"]] = vals
        else:
            if p["values"] is not None or p["min"] is None or p["max"] is None:
                raise SweepError(f"{where}: a Latin-hypercube field needs min and max (not "
                                 "values)")
            if not p["min"] < p["max"]:
                raise SweepError(f"{where}: min must be smaller than max")
            if p["log"] and not p["min"] > 0:
                raise SweepError(f"{where}: log sampling needs min > 0")
            bounds[p["path"]] = (p["min"], p["max"])
    if sw["design"] == "grid":
        design = grid_design(**axes)
    else:
        if sw["samples"] is None:
            raise SweepError("sweep.samples: a Latin hypercube (design = \"lhs\") needs the "
                             "number of rows, e.g. samples = 64")
        design = random_design(bounds, sw["samples"], seed=sw["seed"], log=tuple(logs))
    for path_, _, _, dim in fields:
        if dim == "int":
            design[path_] = np.round(design[path_])
    return SweepSpec(
        path=str(path.resolve()), scenario_path=str(scen), scenario_raw=raw,
        fields=tuple(fields), design_kind=sw["design"],
        metrics=_metrics(sw["metrics"], "sweep.metrics"), window_start=sw["window_start"],
        stuck_threshold=float(sw["stuck_threshold"]), chunk_size=int(sw["chunk_size"]),
        design_rows=tuple(tuple(float(x) for x in r) for r in design.to_numpy()))


# -- one chunk ---------------------------------------------------------------------------------
def _row_scenario(spec: SweepSpec, values):
    """The row's scenario: the raw scenario with the swept keys set (other spellings of the
    same field removed), parsed and checked; (scenario, warning text)."""
    from .scenario import SCHEMA as SC
    from .scenario import parse_scenario

    raw = copy.deepcopy(spec.scenario_raw)
    for (path, section, key, dim), v in zip(spec.fields, values):
        tbl, key = _locate(raw, path, path, create=True)
        f, _ = config.match_key(key, SC[section])
        for k in list(tbl):
            g, _ = config.match_key(k, SC[section])
            if g is not None and g.name == f.name:
                del tbl[k]
        tbl[key] = int(round(v)) if dim == "int" else float(v)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        sc = parse_scenario(raw, base=Path(spec.scenario_path).parent, path=spec.scenario_path)
    text = "; ".join(dict.fromkeys(str(x.message) for x in w))
    return sc, text


def _needed_channels(metrics):
    out = []
    for m in metrics:
        ch = SPECIAL_METRICS[m][0] if m in SPECIAL_METRICS else m.partition("_")[2]
        if ch not in out:
            out.append(ch)
    return tuple(out)


def metric_columns(metrics) -> list[str]:
    """Table columns of the metrics, with SI unit suffixes (``mean_surface_torque_N_m``)."""
    from .channels import unit_of

    cols = []
    for m in metrics:
        if m == "bit_speed_period":
            cols.append("bit_speed_period_s")
        elif m in SPECIAL_METRICS:
            cols.append(m)
        else:
            unit = unit_of(m.partition("_")[2])
            cols.append(f"{m}_{unit}" if unit and unit != "1" else m)
    return cols


def _metric_values(metrics, ts, ch, sl, stuck):
    import jax.numpy as jnp

    from . import metrics as mt

    stats = {"mean": jnp.mean, "max": jnp.max, "min": jnp.min, "std": jnp.std,
             "final": lambda x: x[-1]}
    out = []
    for m in metrics:
        if m == "stick_slip_severity":
            out.append(mt.severity(ch["bit_speed"][sl]))
        elif m == "stuck_fraction":
            out.append(mt.stuck_fraction(ch["bit_speed"][sl], stuck))
        elif m == "bit_speed_period":
            out.append(mt.period(jnp.asarray(ts)[sl], ch["bit_speed"][sl]))
        else:
            stat, _, name = m.partition("_")
            out.append(stats[stat](ch[name][sl]))
    return jnp.stack([jnp.asarray(v, float) for v in out])


_BATCHED: dict = {}


def _batched(key, metrics, t1, dt, ts, window, stuck, channels, max_steps):
    """``jit(vmap(one run -> (metrics, result code)))`` for one model structure (cached)."""
    f = _BATCHED.get(key)
    if f is not None:
        return f
    import jax

    from . import metrics as mt
    from .simulate import simulate

    sl = mt.window(ts, window)

    def one(model, drive, y0):
        r = simulate(model, drive, t1, dt=dt, ts=ts, y0=y0, throw=False, check=False,
                     max_steps=max_steps, channels=channels)
        return _metric_values(metrics, ts, r.channels, sl, stuck), r.result._value

    f = jax.jit(jax.vmap(one))
    _BATCHED[key] = f
    return f


def _structure(sc):
    import jax

    leaves, treedef = jax.tree.flatten((sc.model, sc.drive.unlabelled()))
    return (str(treedef), tuple(tuple(np.shape(x)) for x in leaves), sc.run.duration, sc.run.dt,
            sc.run.save_every, sc.run.hole_depth is None)


def _code_message(code: int) -> str:
    import diffrax

    from .simulate import _MESSAGES

    for name, text in _MESSAGES.items():
        if code == int(getattr(diffrax.RESULTS, name)._value):
            return f"the solve failed: {text}"
    return f"the solve failed (diffrax result code {code})"


def run_chunk(spec: SweepSpec, inputs: dict, n_valid: int):
    """One chunk (the Dask job): build each row's scenario on the host, solve the valid rows
    of each model structure in one batched call, and return the chunk's table."""
    import jax
    import jax.numpy as jnp
    import pandas as pd

    from ._messages import describe_error
    from .sanity import check_run
    from .simulate import _checked_on_host, _place, _pow2

    names = [f[0] for f in spec.fields]
    cols = metric_columns(spec.metrics)
    rows = [[float(inputs[n][i]) for n in names] for i in range(n_valid)]
    df = pd.DataFrame({"scenario": np.asarray(inputs["scenario"][:n_valid], int)})
    for j, n in enumerate(names):
        df[n] = [r[j] for r in rows]
    vals = np.full((n_valid, len(cols)), np.nan)
    ok = np.zeros(n_valid, bool)
    err, warn = [""] * n_valid, [""] * n_valid
    groups: dict = {}
    for i, r in enumerate(rows):
        try:
            sc, warn[i] = _row_scenario(spec, r)
            groups.setdefault(_structure(sc), []).append((i, sc))
        except Exception as e:  # a bad scenario is one failed row
            err[i] = describe_error(e)
    for key, members in groups.items():
        sc0 = members[0][1]
        t1, dt, se = sc0.run.duration, sc0.run.dt, sc0.run.save_every
        n_out = int(math.floor(t1 / se + 1e-9)) + 1
        ts = np.linspace(0.0, se * (n_out - 1), n_out)
        window = spec.window_start if spec.window_start is not None else 0.5 * ts[-1]
        models, drives, y0s, idx = [], [], [], []
        for i, sc in members:
            try:
                hole = None if sc.run.hole_depth is None else jnp.asarray(sc.run.hole_depth)
                with warnings.catch_warnings(record=True) as w:
                    warnings.simplefilter("always")
                    m, y0 = _place(sc.model, hole, jnp.asarray(sc.run.wob0, float))
                    check_run(sc.model, t1, dt, n_out, n_per_element=0)
                if w:
                    warn[i] = "; ".join(filter(None, [warn[i]] + [str(x.message) for x in w]))
            except Exception as e:
                err[i] = describe_error(e)
                continue
            models.append(m)
            drives.append(sc.drive.unlabelled())
            y0s.append(y0)
            idx.append(i)
        if not idx:
            continue
        pad = spec.chunk_size - len(idx)  # one batch size: one compilation
        stack = [x + [x[-1]] * max(pad, 0) for x in (models, drives, y0s)]
        batch = [jax.tree.map(lambda *xs: jnp.stack(xs), *x) for x in stack]
        f = _batched(key + (spec.metrics, window, spec.chunk_size), spec.metrics, t1, dt, ts,
                     window, spec.stuck_threshold, _needed_channels(spec.metrics),
                     _pow2(int(math.ceil(t1 / dt)) + 16))
        try:
            with _checked_on_host():
                m_vals, codes = f(*batch)
            m_vals, codes = np.asarray(m_vals), np.asarray(codes)
        except Exception as e:
            for i in idx:
                err[i] = describe_error(e)
            continue
        for k, i in enumerate(idx):
            if int(codes[k]) == 0:
                vals[i], ok[i] = m_vals[k], True
            else:
                err[i] = _code_message(int(codes[k]))
    for j, c in enumerate(cols):
        df[c] = vals[:, j]
    df["ok"], df["error"], df["warning"] = ok, err, warn
    return df


# -- the command -------------------------------------------------------------------------------
def _files_sha(spec: SweepSpec) -> str:
    """The sweep file, the scenario file and every file the scenario names (drive log, survey
    CSV), by content."""
    h = hashlib.sha256()
    base = Path(spec.scenario_path).parent
    for p in (spec.path, spec.scenario_path):
        h.update(Path(p).read_bytes())
    refs = []

    def walk(x):
        if isinstance(x, dict):
            for k, v in x.items():
                if k in ("file", "log") and isinstance(v, str):
                    refs.append(v)
                else:
                    walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)

    walk(spec.scenario_raw)
    for r in sorted(refs):
        p = base / r
        h.update(r.encode())
        h.update(p.read_bytes() if p.is_file() else b"<missing>")
    return h.hexdigest()


def run_sweep(spec: SweepSpec, out, *, fresh=False, executor=None, progress=True, fmt=None,
              plots=True):
    """Run ``spec`` into folder ``out`` (resuming what is there); returns (table, summary,
    written paths)."""
    from ._outputs import OutputFolder
    from .sweep import _fn_sha, fingerprint_parts, run_design

    design = spec.design()
    chunk = min(spec.chunk_size, len(design))
    spec = dataclasses.replace(spec, chunk_size=chunk)
    parts = fingerprint_parts(design, chunk, _fn_sha(run_chunk),
                              extra={"files": _files_sha(spec), "metrics": list(spec.metrics),
                                     "window_start": spec.window_start,
                                     "stuck_threshold": spec.stuck_threshold})
    from ._outputs import prepare_folder
    from .sweep import _has_parquet, prepare_sweep_folder

    # a folder holding another sweep is refused before anything in it changes
    fmt = fmt or ("parquet" if _has_parquet() else "csv")
    prepare_sweep_folder(prepare_folder(out) / "chunks", parts, design, chunk, fmt, fresh)
    outf = OutputFolder(out)
    t0 = time.perf_counter()

    def submit(ex, inputs, n_valid):
        return ex.submit(run_chunk, spec, inputs, n_valid)

    try:
        df = run_design(design, submit, chunk, outf.path / "chunks", parts, progress, executor,
                        fmt, fresh, desc="jaxdrill sweep")
        fmt_ = "parquet" if any((outf.path / "chunks").glob("chunk_*.parquet")) else "csv"
        table = outf.file(f"sweep.{fmt_}")
        if fmt_ == "parquet":
            df.to_parquet(table, index=False)
        else:
            df.to_csv(table, index=False, float_format="%.17g")
        cols = metric_columns(spec.metrics)
        if plots:
            from .plots import sweep_figures

            sweep_figures(df, [f[0] for f in spec.fields], cols, outf.partial,
                          grid=spec.design_kind == "grid")
        n_bad = int((~df["ok"].astype(bool)).sum())
        summary = {"sweep": spec.path, "scenario": spec.scenario_path, "rows": len(df),
                   "failed_rows": n_bad, "fields": [f[0] for f in spec.fields],
                   "metrics": cols, "design": spec.design_kind,
                   "computed_chunks": len(df.attrs["computed_chunks"]),
                   "skipped_chunks": len(df.attrs["skipped_chunks"]),
                   "wall_time_s": time.perf_counter() - t0}
        if n_bad:
            first = df.loc[~df["ok"].astype(bool)].iloc[0]
            summary["first_failure"] = {"scenario": int(first["scenario"]),
                                        "error": str(first["error"])}
        written = outf.commit(summary)
    except BaseException as e:
        from ._messages import describe_error

        outf.fail(describe_error(e), {"sweep": spec.path})
        raise
    return df, summary, written


def run_cli(args) -> int:
    """``jaxdrill sweep`` (:mod:`jaxdrill.cli`)."""
    from ._outputs import prepare_folder
    from .cli import _limits

    spec = load_sweep(args.sweep)
    if args.chunk_size is not None:
        if args.chunk_size < 1:
            raise SweepError("--chunk-size must be >= 1")
        spec = dataclasses.replace(spec, chunk_size=args.chunk_size)
    prepare_folder(args.out)
    if args.format == "parquet":
        from .cli import _check_format

        _check_format("parquet")
    executor = None
    if args.dask:
        try:
            from distributed import Client
        except ImportError:
            raise SweepError("--dask needs the distributed package (pip install "
                             "'dask[distributed]')") from None
        executor = Client(args.dask)
    try:
        with _limits(args):
            df, summary, written = run_sweep(spec, args.out, fresh=args.fresh, executor=executor,
                                             progress=not args.no_progress, fmt=args.format,
                                             plots=not args.no_plots)
    finally:
        if executor is not None:
            executor.close()
    bad = summary["failed_rows"]
    print(f"jaxdrill: sweep of {summary['rows']} scenarios ({summary['computed_chunks']} chunks "
          f"computed, {summary['skipped_chunks']} read from {args.out}); "
          f"{bad} failed{' (ok = False, reason in the error column)' if bad else ''}; "
          f"wrote {', '.join(str(p) for p in written)}")
    return 0
