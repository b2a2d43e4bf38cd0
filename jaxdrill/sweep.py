"""Sensitivity sweeps: a scenario function over a design, in jitted ``vmap`` chunks, resumable.

``fn`` maps one row of inputs (a dict of scalars: any model parameter or drive setting the
caller wires in) to a dict of metric scalars. Rows are cut into chunks of ``chunk_size``; each
chunk is one ``jit(vmap(fn))`` call (the last chunk is padded, so there is one compilation), so
memory is bounded by the chunk. With ``out_path`` every finished chunk is written as its own
file (``chunk_00000.csv``, or ``.parquet`` when pyarrow is importable) next to a
``manifest.json`` that fingerprints the design; a restart with the same design skips the chunks
on disk and computes only the rest. Files are written to a temporary name and renamed, so a
killed run never leaves a half chunk that counts as done.

Scale-out: ``executor`` may be a ``dask.distributed.Client`` (``Client(LocalCluster(...))`` or
``Client("tcp://scheduler:8786")``): chunk jobs are submitted with ``executor.submit`` and the
driver writes each result as it arrives. Without one, the same job function runs in-process
through a trivial executor: one code path.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
from collections.abc import Callable, Mapping

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

__all__ = ["sweep", "grid_design", "random_design", "heatmap"]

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


def _fingerprint(design: pd.DataFrame, chunk_size: int) -> str:
    h = hashlib.sha256()
    h.update(json.dumps([list(design.columns), int(chunk_size), len(design)]).encode())
    h.update(np.ascontiguousarray(design.to_numpy(dtype=float)).tobytes())
    return h.hexdigest()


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

        def f(inputs):
            vals = jf(inputs)
            return dict(zip(keys, vals))

        _COMPILED[token] = f
    return f


def run_chunk(fn, token, inputs: dict, n_valid: int) -> pd.DataFrame:
    """The chunk job (runs on a worker under dask): inputs {name: (chunk_size,) array}."""
    out = _batched(fn, token)({k: jnp.asarray(v) for k, v in inputs.items()})
    out = {k: jax.device_get(v) for k, v in out.items()}  # keeps fn's key order
    df = pd.DataFrame({k: np.asarray(v)[:n_valid] for k, v in inputs.items()})
    for k, v in out.items():
        df[k] = np.asarray(v)[:n_valid]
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
    tmp = path + ".tmp"
    if path.endswith(".parquet"):
        df.to_parquet(tmp, index=False)
    else:
        df.to_csv(tmp, index=False, float_format="%.17g")
    os.replace(tmp, path)


def _read(path: str) -> pd.DataFrame:
    return pd.read_parquet(path) if path.endswith(".parquet") else pd.read_csv(path)


def sweep(fn: Callable[[dict], dict], design, chunk_size: int = 256, out_path=None,
          progress: bool = True, executor=None, fmt: str | None = None) -> pd.DataFrame:
    """Evaluate ``fn`` on every row of ``design`` (DataFrame or dict of 1-D arrays).

    Returns a tidy DataFrame, one row per scenario: column ``scenario`` (row number), the
    inputs, then the metrics. With ``out_path`` (a folder) the sweep is resumable (see module
    docstring); a folder that holds a different design raises ``ValueError``. ``fmt`` is
    ``"csv"`` or ``"parquet"`` (default: parquet when pyarrow is importable, else CSV).
    ``df.attrs["computed_chunks"]`` / ``["skipped_chunks"]`` list what this call did.
    """
    design = pd.DataFrame(design).reset_index(drop=True).astype(float)
    if len(design) == 0:
        raise ValueError("design has no rows")
    if chunk_size < 1:
        raise ValueError("chunk_size must be >= 1")
    n = len(design)
    chunk_size = min(int(chunk_size), n)
    n_chunks = -(-n // chunk_size)
    fmt = fmt or ("parquet" if _has_parquet() else "csv")
    if fmt == "parquet" and not _has_parquet():
        raise ValueError("fmt='parquet' needs pyarrow; use fmt='csv'")

    paths = [None] * n_chunks
    done = set()
    if out_path is not None:
        out_path = os.fspath(out_path)
        os.makedirs(out_path, exist_ok=True)
        fp = _fingerprint(design, chunk_size)
        man_path = os.path.join(out_path, "manifest.json")
        if os.path.exists(man_path):
            with open(man_path) as f:
                man = json.load(f)
            if man["fingerprint"] != fp:
                raise ValueError(f"{out_path} holds a different sweep (design or chunk_size "
                                 "changed): use a new out_path or delete the folder")
            fmt = man["format"]
        else:
            man = {"fingerprint": fp, "n_rows": n, "chunk_size": chunk_size,
                   "n_chunks": n_chunks, "columns": list(design.columns), "format": fmt}
            _write_json(man_path, man)
            _write(design, os.path.join(out_path, "design." + fmt))
        paths = [os.path.join(out_path, f"chunk_{i:05d}.{fmt}") for i in range(n_chunks)]
        done = {i for i, p in enumerate(paths) if os.path.exists(p)}

    token = _token(fn)
    ex = _InProcess() if executor is None else executor
    if executor is not None:
        try:  # ship the function once to every worker (dask)
            fn_ref = executor.scatter(fn, broadcast=True, hash=False)
        except Exception:
            fn_ref = fn
    else:
        fn_ref = fn
    data = design.to_numpy(dtype=float)
    futures = {}
    for i in range(n_chunks):
        if i in done:
            continue
        lo, hi = i * chunk_size, min((i + 1) * chunk_size, n)
        idx = np.arange(lo, lo + chunk_size).clip(max=hi - 1)  # pad with the last row
        inputs = {"scenario": idx.astype(float)}
        inputs.update({c: data[idx, j] for j, c in enumerate(design.columns)})
        futures[i] = ex.submit(run_chunk, fn_ref, token, inputs, hi - lo)

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n, initial=sum(min(chunk_size, n - i * chunk_size) for i in done),
                   unit="scenario", desc="sweep")
    results = {}
    for i, fut in _in_completion_order(futures, executor):
        df = fut.result()
        df["scenario"] = df["scenario"].astype(int)
        if paths[i] is not None:
            _write(df, paths[i])
        results[i] = df
        if bar is not None:
            bar.update(len(df))
    if bar is not None:
        bar.close()
    for i in sorted(done):
        results[i] = _read(paths[i])
    out = pd.concat([results[i] for i in range(n_chunks)], ignore_index=True)
    out["scenario"] = out["scenario"].astype(int)
    out.attrs["computed_chunks"] = sorted(futures)
    out.attrs["skipped_chunks"] = sorted(done)
    return out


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
    tmp = path + ".tmp"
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

