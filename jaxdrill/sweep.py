"""Sensitivity sweeps: a scenario function over a design, in jitted ``vmap`` chunks, resumable.

``fn`` maps one row of inputs (a dict of scalars: any model parameter or drive setting the
caller wires in) to a dict of metric scalars. Rows are cut into chunks of ``chunk_size``; each
chunk is one ``jit(vmap(fn))`` call (the last chunk is padded, so there is one compilation), so
memory is bounded by the chunk. A row that fails is recorded in the table (``ok`` False, the
reason in ``error``), whatever ``throw`` its simulation used, and never loses its chunk. With
``out_path`` every finished chunk is written as its own file (``chunk_00000.csv``, or
``.parquet`` when pyarrow is importable) next to a ``manifest.json`` that fingerprints the
design, the chunk size, the scenario function and the library versions; a restart with the
same fingerprint skips the chunks on disk (failed rows included) and computes only the rest, a
different one is refused with what changed (or, with ``fresh=True``, starts over). Files are
written to a temporary name and renamed, so a killed run never leaves a half chunk that counts
as done. ``jaxdrill sweep`` (:mod:`jaxdrill.scenario_sweep`) runs scenario files through the
same chunk loop (:func:`run_design`).

Scale-out: ``executor`` may be a ``dask.distributed.Client`` (``Client(LocalCluster(...))`` or
``Client("tcp://scheduler:8786")``): chunk jobs are submitted with ``executor.submit`` and the
driver writes each result as it arrives. Without one, the same job function runs in-process
through a trivial executor: one code path.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

__all__ = ["sweep", "grid_design", "random_design", "heatmap", "run_design", "run_chunk",
           "fingerprint_parts"]

_COMPILED: dict = {}  # token -> jitted vmapped fn (per process: reused by dask workers too)


def grid_design(**axes) -> pd.DataFrame:
    """Full-factorial design: one row per combination of the given 1-D value lists."""
    names = list(axes)
    rows = list(itertools.product(*[np.asarray(axes[k], dtype=float).ravel() for k in names]))
    return pd.DataFrame(rows, columns=names)


def random_design(bounds: Mapping[str, tuple], n: int, seed: int = 0, log=()) -> pd.DataFrame:
    """Latin-hypercube design (``scipy.stats.qmc``) of ``n`` rows in ``bounds`` {name: (lo, hi)};
    names in ``log`` are sampled uniformly in log space."""
    from scipy.stats import qmc

    names = list(bounds)
    u = qmc.LatinHypercube(d=len(names), seed=seed).random(n)
    cols = {}
    for j, k in enumerate(names):
        lo, hi = (float(b) for b in bounds[k])
        if k in log:
            cols[k] = np.exp(np.log(lo) + u[:, j] * (np.log(hi) - np.log(lo)))
        else:
            cols[k] = lo + u[:, j] * (hi - lo)
    return pd.DataFrame(cols)


def _sha(*parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p if isinstance(p, bytes) else json.dumps(p, sort_keys=True, default=str)
                 .encode())
    return h.hexdigest()


def _design_sha(design: pd.DataFrame) -> str:
    return _sha([list(design.columns), len(design)],
                np.ascontiguousarray(design.to_numpy(dtype=float)).tobytes())


def _fn_sha(fn) -> str:
    """What identifies the scenario function between runs: its pickle (by value for functions
    of ``__main__`` and closures), its source text where Python has it, and the source of the
    functions it calls (:func:`_called_sources`), so an edit of a helper it calls changes it
    too. Library code (jaxdrill included) is covered by the versions and the jaxdrill source
    hash of :func:`fingerprint_parts`."""
    parts = [getattr(fn, "__module__", ""), getattr(fn, "__qualname__", type(fn).__name__)]
    parts += _called_sources(fn)
    try:
        import cloudpickle

        parts.append(cloudpickle.dumps(fn))
    except Exception:
        parts.append(repr(fn))
    return _sha(*parts)


def _is_user_code(f) -> bool:
    """A Python function from the user's own files (not the standard library, an installed
    package or jaxdrill)."""
    import sysconfig

    path = getattr(getattr(f, "__code__", None), "co_filename", "")
    if not path or path.startswith("<"):  # typed in, exec'd or python -c: the user's
        return bool(path)
    roots = {sysconfig.get_paths()[k] for k in ("stdlib", "platstdlib", "purelib", "platlib")}
    here = str(Path(__file__).resolve().parent)
    real = str(Path(path).resolve())
    return not (real.startswith(here) or any(real.startswith(str(Path(r).resolve()))
                                            for r in roots))


def _called_sources(fn, limit: int = 200) -> list:
    """Source texts of ``fn`` and of the user functions it reaches through its globals and
    closure (followed recursively, each once; methods and attributes of objects are not)."""
    import inspect
    import types

    out, seen, todo = [], set(), [inspect.unwrap(fn) if callable(fn) else fn]
    while todo and len(seen) < limit:
        f = todo.pop()
        f = getattr(f, "__func__", f)  # bound methods
        if id(f) in seen:
            continue
        seen.add(id(f))
        if isinstance(f, functools.partial):
            todo.append(f.func)
            continue
        if not isinstance(f, types.FunctionType):  # a callable object: its class's __call__
            call = getattr(type(f), "__call__", None)
            if isinstance(call, types.FunctionType) and _is_user_code(call):
                todo.append(call)
            continue
        try:
            out.append(inspect.getsource(f))
        except (OSError, TypeError):
            out.append(f.__code__.co_code)
        names = set(f.__code__.co_names)
        for const in f.__code__.co_consts:  # nested functions and lambdas
            if isinstance(const, types.CodeType):
                names |= set(const.co_names)
        refs = [f.__globals__.get(n) for n in sorted(names)]
        refs += [c.cell_contents for c in (f.__closure__ or ())
                 if _cell_filled(c)]
        todo.extend(r for r in refs
                    if isinstance(r, (types.FunctionType, functools.partial))
                    and (not isinstance(r, types.FunctionType) or _is_user_code(r)))
    return out


def _cell_filled(cell) -> bool:
    try:
        cell.cell_contents
    except ValueError:
        return False
    return True


def _versions() -> dict:
    import diffrax
    import equinox

    from . import __version__

    return {"jaxdrill": __version__, "jax": jax.__version__, "diffrax": diffrax.__version__,
            "equinox": equinox.__version__}


def fingerprint_parts(design: pd.DataFrame, chunk_size: int, function: str,
                      extra=None) -> dict:
    """The parts of a sweep's fingerprint (manifest.json): design, chunk size, the scenario or
    metric function (a hash), library versions and ``extra`` (e.g. the scenario file's hash)."""
    from ._export import package_source_hash

    parts = {"design": _design_sha(design), "chunk_size": int(chunk_size),
             "function": function, "versions": _versions(),
             "jaxdrill_source": package_source_hash()}
    if extra is not None:
        parts["scenario"] = extra
    return parts


def _token(fn) -> str:
    try:
        import cloudpickle

        return hashlib.sha256(cloudpickle.dumps(fn)).hexdigest()
    except Exception:  # not picklable: only usable in-process
        return f"id-{id(fn)}"


def _batched(fn, token):
    f = _COMPILED.get(token)
    if f is None:
        keys = []

        def one(row):
            out = fn(row)
            keys[:] = list(out)  # the metric order of fn (pytrees would sort dict keys)
            return tuple(jnp.asarray(v, dtype=float) for v in out.values())

        jf = jax.jit(jax.vmap(one))
        js = jax.jit(one)

        def f(inputs, single=False):
            vals = (js if single else jf)(inputs)
            return dict(zip(keys, vals))

        def names(inputs):
            jax.eval_shape(one, {k: v[0] for k, v in inputs.items()})
            return list(keys)

        f.names = names
        _COMPILED[token] = f
    return f


def _error_line(e: BaseException) -> str:
    from ._messages import describe_error

    return describe_error(e)


def _flag_nonfinite(df: pd.DataFrame, metrics: list) -> None:
    """Rows without one finite metric are failed solves (a run with ``throw=False`` that did
    not return ``ok``): flag them."""
    if not metrics:
        return
    vals = df[metrics].to_numpy(dtype=float)
    bad = ~np.any(np.isfinite(vals), axis=1) & df["ok"].to_numpy(bool)
    df.loc[bad, "ok"] = False
    df.loc[bad, "error"] = ("no finite metric: the scenario's solve failed (return the "
                            "result's ok as metric 'ok' to record why)")


def run_chunk(fn, token, inputs: dict, n_valid: int) -> pd.DataFrame:
    """The chunk job (runs on a worker under dask): inputs {name: (chunk_size,) array}.

    One ``jit(vmap(fn))`` call; if it raises (a failed solve under ``throw=True``, a NaN
    input), the rows are evaluated one by one and each failing row is recorded with its error
    (``ok`` False, ``error`` the message) instead of losing the chunk. A metric named ``ok``
    (1/0, e.g. ``res.ok``) marks a row failed as well."""
    f = _batched(fn, token)
    arrays = {k: jnp.asarray(v) for k, v in inputs.items()}
    df = pd.DataFrame({k: np.asarray(v)[:n_valid] for k, v in inputs.items()})
    ok = np.ones(n_valid, bool)
    errors = [""] * n_valid
    try:
        out = {k: np.asarray(jax.device_get(v))[:n_valid] for k, v in f(arrays).items()}
    except Exception:
        names = f.names(arrays)
        out = {k: np.full(n_valid, np.nan) for k in names}
        for i in range(n_valid):
            row = {k: v[i] for k, v in arrays.items()}
            try:
                vals = f(row, single=True)
                for k, v in vals.items():
                    out[k][i] = float(np.asarray(v))
            except Exception as e:
                ok[i], errors[i] = False, _error_line(e)
    metrics = [k for k in out if k != "ok"]
    for k in metrics:
        df[k] = out[k]
    if "ok" in out:
        fn_ok = np.asarray(out["ok"], float) > 0.5
        errors = [e or ("" if g else "the scenario function returned ok = 0 (a failed solve)")
                  for e, g in zip(errors, fn_ok)]
        ok &= fn_ok
    df["ok"] = ok
    df["error"] = errors
    _flag_nonfinite(df, metrics)
    return df


class _Done:
    def __init__(self, value):
        self._value = value

    def result(self):
        return self._value


class _InProcess:
    """The default executor: ``submit`` runs the job lazily when its result is asked for."""

    class _Lazy:
        def __init__(self, f, args):
            self.f, self.args = f, args

        def result(self):
            return self.f(*self.args)

    def submit(self, f, *args, **kwargs):
        return self._Lazy(f, args)


def _has_parquet():
    try:
        import pyarrow  # noqa: F401

        return True
    except ImportError:
        return False


def _write(df: pd.DataFrame, path: str):
    tmp = f"{path}.tmp-{os.getpid()}"
    if path.endswith(".parquet"):
        df.to_parquet(tmp, index=False)
    else:
        df.to_csv(tmp, index=False, float_format="%.17g")
    os.replace(tmp, path)


def _read(path: str) -> pd.DataFrame:
    df = pd.read_parquet(path) if path.endswith(".parquet") else pd.read_csv(
        path, keep_default_na=False, na_values=["", "nan", "NaN", "-nan", "inf", "-inf"])
    for col in ("error", "warning"):
        if col in df:
            df[col] = ["" if isinstance(x, float) and np.isnan(x) else str(x) for x in df[col]]
    if "ok" in df:
        df["ok"] = df["ok"].astype(str).str.lower().isin(("true", "1", "1.0"))
    return df


_OWN = ("manifest.json", "design.csv", "design.parquet")


def _is_own(name: str) -> bool:
    return name in _OWN or (name.startswith("chunk_") and (
        name.endswith((".csv", ".parquet")) or ".tmp" in name))


def _changed(old: dict, new: dict) -> str:
    """Which parts of a fingerprint differ, in words."""
    words = {"design": "the design (fields, values or row count)", "chunk_size":
             "the chunk size", "function": "the scenario / metric function",
             "versions": "the library versions", "scenario": "the scenario",
             "jaxdrill_source": "jaxdrill's source code (an edited or other install)"}
    if "parts" not in old:
        return "it was written by an earlier jaxdrill without a full fingerprint"
    diff = [words.get(k, k) for k in sorted(set(old["parts"]) | set(new))
            if old["parts"].get(k) != new.get(k)]
    if "the library versions" in diff:
        o, n = old["parts"].get("versions", {}), new.get("versions", {})
        diff[diff.index("the library versions")] = "the library versions (" + ", ".join(
            f"{k} {o.get(k)} -> {n.get(k)}" for k in sorted(set(o) | set(n))
            if o.get(k) != n.get(k)) + ")"
    return ", ".join(diff) or "its manifest"


def prepare_sweep_folder(out_path, parts: dict, design: pd.DataFrame, chunk_size: int,
                         fmt: str, fresh: bool) -> tuple[str, set]:
    """Create or reopen a sweep folder: its manifest must carry the same fingerprint
    (:func:`fingerprint_parts`), else ``ValueError`` naming what changed (``fresh``: the
    folder's chunks are deleted and the sweep starts over). Returns (format, done chunks)."""
    from ._outputs import prepare_folder

    out = str(prepare_folder(out_path, "out_path"))
    n = len(design)
    fp = _sha(parts)
    man_path = os.path.join(out, "manifest.json")
    if os.path.exists(man_path):
        try:
            with open(man_path) as f:
                man = json.load(f)
        except (OSError, ValueError):
            man = {"fingerprint": None}
        if man.get("fingerprint") != fp:
            if not fresh:
                raise ValueError(f"{out} holds a different sweep ({_changed(man, parts)} "
                                 "changed); use another folder, delete this one, or start "
                                 "over in it with fresh=True (jaxdrill sweep --fresh)")
            for name in os.listdir(out):
                if _is_own(name):
                    os.remove(os.path.join(out, name))
        else:
            fmt = man["format"]
    if not os.path.exists(man_path):
        _write(design, os.path.join(out, "design." + fmt))
        _write_json(man_path, {"fingerprint": fp, "parts": parts, "n_rows": n,
                               "chunk_size": chunk_size, "n_chunks": -(-n // chunk_size),
                               "columns": list(design.columns), "format": fmt})
    n_chunks = -(-n // chunk_size)
    done = {i for i in range(n_chunks)
            if os.path.exists(os.path.join(out, f"chunk_{i:05d}.{fmt}"))}
    return fmt, done


def run_design(design: pd.DataFrame, submit, chunk_size: int, out_path=None, parts=None,
               progress: bool = True, executor=None, fmt: str | None = None,
               fresh: bool = False, desc: str = "sweep") -> pd.DataFrame:
    """The chunk loop shared by :func:`sweep` and ``jaxdrill sweep``: ``submit(executor,
    inputs, n_valid)`` returns a future of one chunk's table. Chunks on disk in ``out_path``
    (same fingerprint ``parts``) are read, not recomputed."""
    n = len(design)
    chunk_size = min(int(chunk_size), n)
    n_chunks = -(-n // chunk_size)
    fmt = fmt or ("parquet" if _has_parquet() else "csv")
    if fmt == "parquet" and not _has_parquet():
        raise ValueError("fmt='parquet' needs pyarrow; use fmt='csv'")
    paths = [None] * n_chunks
    done = set()
    if out_path is not None:
        fmt, done = prepare_sweep_folder(out_path, parts, design, chunk_size, fmt, fresh)
        out_path = os.fspath(out_path)
        paths = [os.path.join(out_path, f"chunk_{i:05d}.{fmt}") for i in range(n_chunks)]
    ex = _InProcess() if executor is None else executor
    data = design.to_numpy(dtype=float)
    futures = {}
    for i in range(n_chunks):
        if i in done:
            continue
        lo, hi = i * chunk_size, min((i + 1) * chunk_size, n)
        idx = np.arange(lo, lo + chunk_size).clip(max=hi - 1)  # pad with the last row
        inputs = {"scenario": idx.astype(float)}
        inputs.update({c: data[idx, j] for j, c in enumerate(design.columns)})
        futures[i] = submit(ex, inputs, hi - lo)

    bar = spinner = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n, initial=sum(min(chunk_size, n - i * chunk_size) for i in done),
                   unit="scenario", desc=desc)
        if executor is None and futures:
            from ._progress import Spinner

            spinner = Spinner(f"{desc}: compiling…")
    results = {}
    try:
        for i, fut in _in_completion_order(futures, executor):
            df = fut.result()
            if spinner is not None:
                spinner.close()
                spinner = None
            df["scenario"] = df["scenario"].astype(int)
            if paths[i] is not None:
                _write(df, paths[i])
            results[i] = df
            if bar is not None:
                bar.update(len(df))
    finally:
        if spinner is not None:
            spinner.close()
        if bar is not None:
            bar.close()
    for i in sorted(done):
        results[i] = _read(paths[i])
    out = pd.concat([results[i] for i in range(n_chunks)], ignore_index=True)
    out["scenario"] = out["scenario"].astype(int)
    out.attrs["computed_chunks"] = sorted(futures)
    out.attrs["skipped_chunks"] = sorted(done)
    out.attrs["failed_rows"] = int((~out["ok"].astype(bool)).sum()) if "ok" in out else 0
    return out


def sweep(fn: Callable[[dict], dict], design, chunk_size: int = 256, out_path=None,
          progress: bool = True, executor=None, fmt: str | None = None,
          fresh: bool = False) -> pd.DataFrame:
    """Evaluate ``fn`` on every row of ``design`` (DataFrame or dict of 1-D arrays).

    Returns a tidy DataFrame, one row per scenario: column ``scenario`` (row number), the
    inputs, the metrics, ``ok`` and ``error``. A row whose evaluation fails (a solve that fails
    under ``throw=True``, a NaN input) is recorded with ``ok`` False and the reason in
    ``error``; the rest of its chunk is kept (:func:`run_chunk`). With ``out_path`` (a folder)
    the sweep is resumable (see module docstring); the folder's ``manifest.json`` fingerprints
    the design, the chunk size, ``fn`` (its pickle and source) and the library versions, and a
    folder holding a different sweep raises ``ValueError`` naming what changed (``fresh=True``
    deletes its chunks and starts over). ``fmt`` is ``"csv"`` or ``"parquet"`` (default:
    parquet when pyarrow is importable, else CSV). ``df.attrs["computed_chunks"]`` /
    ``["skipped_chunks"]`` list what this call did, ``["failed_rows"]`` counts failed rows.
    """
    design = pd.DataFrame(design).reset_index(drop=True).astype(float)
    if len(design) == 0:
        raise ValueError("design has no rows")
    if chunk_size < 1:
        raise ValueError("chunk_size must be >= 1")
    token = _token(fn)
    parts = None
    if out_path is not None:
        parts = fingerprint_parts(design, min(int(chunk_size), len(design)), _fn_sha(fn))
    fn_ref = fn
    if executor is not None:
        try:  # ship the function once to every worker (dask)
            fn_ref = executor.scatter(fn, broadcast=True, hash=False)
        except Exception:
            fn_ref = fn

    def submit(ex, inputs, n_valid):
        return ex.submit(run_chunk, fn_ref, token, inputs, n_valid)

    return run_design(design, submit, chunk_size, out_path, parts, progress, executor, fmt,
                      fresh)


def _in_completion_order(futures: dict, executor):
    if executor is None or not futures:
        yield from futures.items()
        return
    try:
        from distributed import as_completed
    except ImportError:  # any executor with .result()
        yield from futures.items()
        return
    index = {id(f): i for i, f in futures.items()}
    for f in as_completed(list(futures.values())):
        yield index[id(f)], f


def _write_json(path, obj):
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1)
    os.replace(tmp, path)


def heatmap(df: pd.DataFrame, x: str, y: str, z: str, ax=None, contour=None, cmap="viridis",
            **kw):
    """Heat map of metric ``z`` over two swept inputs ``x`` and ``y`` of a grid sweep (mean over
    any other swept inputs). ``contour`` draws that level of ``z`` (e.g. a severity limit)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tab = df.pivot_table(index=y, columns=x, values=z, aggfunc="mean")
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4.5))
    xs, ys = tab.columns.to_numpy(), tab.index.to_numpy()
    m = ax.pcolormesh(xs, ys, tab.to_numpy(), shading="nearest", cmap=cmap, **kw)
    if contour is not None and len(xs) > 1 and len(ys) > 1:
        ax.contour(xs, ys, tab.to_numpy(), levels=[contour], colors="w", linewidths=1.5)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.figure.colorbar(m, ax=ax, label=z)
    return ax

