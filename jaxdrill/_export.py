"""Traced programs kept on disk: a later process skips the tracing, not only the compilation.

JAX's persistent cache (:mod:`jaxdrill.cache`) stores compiled executables, but a new process
still traces the Python program to find the cache key: about 4 s for a simulation, most of
what a second CLI run waits for. This module keeps the traced program itself, serialised with
:func:`jax.export` (StableHLO in a flatbuffer: reading it back executes no Python), next to
JAX's cache, under ``<cache dir>/jaxdrill-exports``. :func:`call` looks a program up by a key
made of

- the function's name and everything static about its arguments: the tree structure, the
  values of static fields and non-array leaves, and the shape and dtype of every array;
- the source of the jaxdrill package (a hash of its .py files) and the versions of JAX,
  jaxlib, diffrax and equinox, the backend and the float64 setting,

and on a hit calls the stored program (JAX then compiles it, or reads the executable from its
persistent cache). Anything it cannot key safely (a function from outside the known packages,
a lambda, an object without a stable value) makes :func:`call` run the function as usual; so do
a failed export (a host callback in the program) and an unreadable file. Off with the compile
cache (``JAXDRILL_CACHE=0``) or with ``JAXDRILL_EXPORTS=0``. The folder is bounded to
``JAXDRILL_EXPORTS_MAX_BYTES`` (default 256 MiB): after each write the least recently used
programs go (a read marks a program used).

Only eager calls use it (concrete arrays, nothing to differentiate or batch): exported programs
are not differentiated here.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import functools
import hashlib
import json
import os
import types
from pathlib import Path

import jax
import numpy as np

from . import cache

__all__ = ["call", "directory", "package_source_hash", "Uncacheable"]

_KNOWN = ("jaxdrill", "diffrax", "equinox", "jax", "jaxlib", "lineax", "optimistix", "numpy",
          "builtins", "math", "operator")
_PRIMITIVE = (type(None), bool, int, float, complex, str, bytes)
_memory: dict = {}  # key -> loaded program, for repeated calls in one process
MAX_BYTES = 256 * 1024**2  # default bound on the folder (max_bytes)


class Uncacheable(Exception):
    """An argument has no stable, process-independent value to key a stored program on."""


def enabled() -> bool:
    return (cache.settings()["enabled"]
            and os.environ.get("JAXDRILL_EXPORTS", "").strip().lower() not in cache.OFF_VALUES)


def directory() -> Path | None:
    d = cache.settings()["directory"]
    return None if d is None else Path(d) / "jaxdrill-exports"


@functools.lru_cache(maxsize=1)
def package_source_hash() -> str:
    """SHA-256 of the jaxdrill package's .py files (names and contents): changes with any edit
    of an editable install, where the version number does not."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def _environment() -> str:
    """Hash of what a stored program depends on besides its arguments."""
    import diffrax
    import equinox
    import jaxlib

    h = hashlib.sha256(package_source_hash().encode())
    for v in (jax.__version__, jaxlib.__version__, diffrax.__version__, equinox.__version__,
              jax.default_backend(), str(jax.config.jax_enable_x64)):
        h.update(v.encode())
    return h.hexdigest()


def _name(obj) -> str:
    """module.qualname of a function or class from a known package, else Uncacheable."""
    mod = getattr(obj, "__module__", None) or ""
    qual = getattr(obj, "__qualname__", None) or ""
    if mod.split(".")[0] not in _KNOWN or not qual or "<" in qual:
        raise Uncacheable(f"{obj!r}")
    return f"{mod}.{qual}"


def _token(x) -> str:
    """A process-independent text of a static value (Uncacheable where there is none)."""
    if isinstance(x, _PRIMITIVE):
        return f"{type(x).__name__}:{x!r}"
    if isinstance(x, (tuple, list)):
        return f"{type(x).__name__}(" + ",".join(_token(v) for v in x) + ")"
    if isinstance(x, (frozenset, set)):
        return "set(" + ",".join(sorted(_token(v) for v in x)) + ")"
    if isinstance(x, dict):
        return "dict(" + ",".join(f"{_token(k)}={_token(v)}" for k, v in
                                  sorted(x.items(), key=lambda kv: _token(kv[0]))) + ")"
    if isinstance(x, type):
        return "type:" + _name(x)
    if isinstance(x, enum.Enum):
        return f"enum:{_name(type(x))}.{x.name}"
    if isinstance(x, (np.ndarray, np.generic)):
        a = np.asarray(x)
        if a.dtype == object:
            raise Uncacheable("object array")
        return f"nd:{a.dtype}{a.shape}:{hashlib.sha256(a.tobytes()).hexdigest()}"
    if isinstance(x, jax.Array):
        return _token(np.asarray(x))
    if isinstance(x, functools.partial):
        return f"partial({_token(x.func)},{_token(x.args)},{_token(x.keywords)})"
    if isinstance(x, (types.FunctionType, types.BuiltinFunctionType, types.MethodType)):
        return "fn:" + _name(x)
    wrapped = getattr(x, "__wrapped__", None)
    if wrapped is not None and callable(x):  # jax.jit / eqx.filter_jit wrappers
        return f"wrapped:{_name(type(x))}({_token(wrapped)})"
    if dataclasses.is_dataclass(x):  # equinox modules and plain dataclasses
        fields = [f.name for f in dataclasses.fields(x)]
        return f"dc:{_name(type(x))}(" + ",".join(
            f"{n}={_token(getattr(x, n, None))}" for n in fields) + ")"
    # equinox's sentinels and enumerations: a known type whose text has no address
    text = repr(x)
    if " at 0x" in text:
        raise Uncacheable(text)
    return f"obj:{_name(type(x))}:{text}"


def _structure(treedef) -> str:
    data = treedef.node_data()
    if data is None:  # a leaf
        return "*"
    node_type, aux = data
    kids = ",".join(_structure(c) for c in treedef.children())
    return f"{_token(node_type)}[{_token(aux)}]({kids})"


def _split(args):
    """Array leaves (the program's inputs) and the key text of everything else."""
    leaves, treedef = jax.tree.flatten(args)
    arrays, parts = [], [_structure(treedef)]
    for leaf in leaves:
        if isinstance(leaf, (jax.Array, np.ndarray)):
            a = leaf
            arrays.append(a)
            weak = getattr(a, "weak_type", False)
            parts.append(f"A{a.dtype}{tuple(a.shape)}{'w' if weak else ''}")
        else:
            arrays.append(None)
            parts.append(_token(leaf))
    return leaves, treedef, arrays, "|".join(parts)


def call(name: str, fn, *args):
    """``fn(*args)`` through a stored program where one exists (see the module docstring).

    ``fn`` returns ``(dict of arrays, tuple of arrays)``; so does this (on a hit, the dict's
    keys come from the file stored beside the program). ``name`` is part of the key: give each
    function its own."""
    if not enabled():
        return fn(*args)
    try:
        leaves, treedef, arrays, text = _split(args)
    except Uncacheable:
        return fn(*args)
    key = hashlib.sha256(f"{name}|{_environment()}|{text}".encode()).hexdigest()[:40]
    dyn = [a for a in arrays if a is not None]
    if key in _memory and _memory[key] is None:  # could not be exported: the plain call
        return fn(*args)
    program = _memory.get(key) or _load(key)
    if program is None:
        names = []

        def flat(*d):
            it = iter(d)
            full = [next(it) if a is not None else leaf for a, leaf in zip(arrays, leaves)]
            out = fn(*jax.tree.unflatten(treedef, full))
            if (not isinstance(out, tuple) or len(out) != 2 or not isinstance(out[0], dict)
                    or not isinstance(out[1], tuple)):
                raise TypeError("jaxdrill._export.call: fn must return (dict, tuple)")
            names[:] = list(out[0])
            return tuple(out[0][n] for n in names) + tuple(out[1])

        flat.__name__ = "traced_" + name.split("/")[0].replace(".", "_")  # in JAX's events
        try:
            exported = jax.export.export(jax.jit(flat))(
                *[jax.ShapeDtypeStruct(a.shape, a.dtype) for a in dyn])
        except Exception:  # a host callback, an unsupported primitive: no stored program
            _memory[key] = None  # (not tried again in this process)
            return fn(*args)
        program = (exported, list(names))
        _save(key, exported, program[1])
    _memory[key] = program
    exported, names = program
    # committed and uncommitted inputs lower (and compile) as two programs: commit them all
    out = exported.call(*jax.device_put(dyn, jax.devices()[0]))
    return dict(zip(names, out[:len(names)])), tuple(out[len(names):])


def _load(key):
    d = directory()
    if d is None:
        return None
    blob, meta = d / f"{key}.bin", d / f"{key}.json"
    try:
        names = json.loads(meta.read_text())["outputs"]
        program = jax.export.deserialize(bytearray(blob.read_bytes()))
    except Exception:  # missing, truncated, from an incompatible JAX: trace again, overwrite
        return None
    with contextlib.suppress(OSError):
        os.utime(blob)  # last use, for the folder's bound (_bound)
    return program, names


def max_bytes() -> int:
    """The bound on the stored programs' size: ``JAXDRILL_EXPORTS_MAX_BYTES``, default 256 MiB."""
    return int(float(os.environ.get("JAXDRILL_EXPORTS_MAX_BYTES", MAX_BYTES)))


def _bound(d: Path) -> None:
    """Delete the least recently used programs until the folder is within :func:`max_bytes`."""
    entries = []
    for blob in d.glob("*.bin"):
        try:
            st = blob.stat()
        except OSError:
            continue
        meta = blob.with_suffix(".json")
        size = st.st_size + (meta.stat().st_size if meta.exists() else 0)
        entries.append((st.st_mtime, size, blob, meta))
    total, limit = sum(e[1] for e in entries), max_bytes()
    for _, size, blob, meta in sorted(entries, key=lambda e: e[0]):
        if total <= limit:
            break
        for f in (blob, meta):
            with contextlib.suppress(OSError):
                f.unlink()
        total -= size


def _save(key, exported, names) -> None:
    d = directory()
    if d is None:
        return
    try:
        d.mkdir(parents=True, exist_ok=True)
        for suffix, data in ((".bin", bytes(exported.serialize())),
                             (".json", json.dumps({"outputs": names}).encode())):
            tmp = d / f"{key}{suffix}.tmp{os.getpid()}"
            tmp.write_bytes(data)
            tmp.replace(d / f"{key}{suffix}")
        _bound(d)
    except (OSError, ImportError):  # a read-only cache folder, no flatbuffers: not stored
        pass
