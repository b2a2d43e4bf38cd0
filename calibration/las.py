"""LAS 2.0 logs through lasio, converted to a :class:`calibration.channels.Log` in SI.

The index is the first curve (DEPT/DEPTH -> depth log, TIME/ETIM -> time log in seconds). Units
come from each curve's unit field; lasio already turns the ~Well NULL value into NaN.
"""

from __future__ import annotations

import lasio
import numpy as np

from calibration.channels import Log, convert_column
from jaxdrill.units import UnitError

__all__ = ["read_las", "write_las"]

_TIME = ("TIME", "ETIM", "ETIME", "T")


def read_las(path, channels=None, unit_overrides: dict[str, str] | None = None) -> Log:
    """Read ``path``; ``channels`` keeps a subset of mnemonics; ``unit_overrides`` gives units
    for curves whose header lacks one (mnemonic -> unit)."""
    try:
        las = lasio.read(str(path))
    except Exception as e:
        raise ValueError(f"{path}: cannot read LAS file ({e})") from None
    unit_overrides = unit_overrides or {}
    curves = las.curves
    if not curves:
        raise ValueError(f"{path}: LAS file has no curves")
    idx = curves[0]
    kind = "time" if idx.mnemonic.upper() in _TIME else "depth"

    def unit_of(c):
        u = unit_overrides.get(c.mnemonic, c.unit)
        if not u:
            raise UnitError(f"{path}: curve {c.mnemonic!r} has no unit; give one with "
                            "unit_overrides={'%s': 'm'}" % c.mnemonic)
        return u

    null = las.well["NULL"].value if "NULL" in las.well else None
    index = convert_column(idx.data, unit_of(idx), idx.mnemonic, [null])
    names = [c.mnemonic for c in curves[1:]]
    want = names if channels is None else list(channels)
    missing = [c for c in want if c not in names]
    if missing:
        raise KeyError(f"{path}: curve(s) {missing} not in the LAS file; available: {names}")
    out, units = {}, {}
    for c in curves[1:]:
        if c.mnemonic in want:
            out[c.mnemonic] = convert_column(c.data, unit_of(c), c.mnemonic, [null])
            units[c.mnemonic] = unit_of(c)
    o = np.argsort(index, kind="stable")
    return Log(index[o], kind, {k: v[o] for k, v in out.items()}, units, None, str(path))


def write_las(log: Log, path, units: dict[str, str] | None = None) -> None:
    """Write ``log`` as LAS 2.0 in SI units (or ``units``: name -> unit, converted on exit)."""
    from jaxdrill.units import from_si

    units = units or {}
    las = lasio.LASFile()
    las.well["NULL"].value = -999.25
    if log.index_kind == "depth":
        las.append_curve("DEPT", log.index, unit="m")
    else:
        las.append_curve("TIME", log.index, unit="s")
    for k, v in log.channels.items():
        u = units.get(k)
        if u is None:
            las.append_curve(k, v, unit=log.units.get(k) and _si_name(log.units[k]) or "1")
        else:
            las.append_curve(k, from_si(v, u), unit=u)
    with open(path, "w") as f:
        las.write(f, version=2.0, fmt="%.12g")


def _si_name(unit):
    from jaxdrill.units import UNITS, canonical

    dim = UNITS[canonical(unit)][0]
    for n, (d, f, o) in UNITS.items():
        if d == dim and f == 1.0 and o == 0.0:
            return n
    return "1"
