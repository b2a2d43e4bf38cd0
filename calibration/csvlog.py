"""CSV logs with an explicit channel map, converted to a :class:`calibration.channels.Log` in SI.

A channel map says, for each standard channel, which column holds it and in which unit:
``{"hookload": ("HKLD", "klbf"), "bit_depth": (3, "ft")}`` (a column is a header name or a
0-based position for header-less files). The index column is given the same way; a time index
may be numeric seconds (with a unit) or ISO date-times (unit ``"iso"``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from calibration.channels import ChannelError, Log, convert_column

__all__ = ["read_csv", "DSATS_MAP", "parse_map"]

# DSATS SampleData1.csv (no header; README of ../shared/data/dsats_sample1)
DSATS_MAP = {
    "index": (0, "s"),
    "block_position": (1, "ft"),
    "flow_out_percent": (2, "percent"),
    "hookload": (3, "klbf"),
    "rotary_speed": (4, "rpm"),
    "pump1": (5, "spm"),
    "pump2": (6, "spm"),
    "spp": (7, "psi"),
    "torque": (8, "ft_lbf"),
    "inclination": (9, "deg"),
    "azimuth": (10, "deg"),
}


def parse_map(items) -> dict[str, tuple[str, str]]:
    """``["hookload=HKLD:klbf", ...]`` (CLI form) -> channel map."""
    out = {}
    for it in items:
        if "=" not in it or ":" not in it.split("=", 1)[1]:
            raise ValueError(f"channel map entry {it!r} must read name=COLUMN:unit, "
                             "e.g. hookload=HKLD:klbf")
        name, rest = it.split("=", 1)
        col, unit = rest.rsplit(":", 1)
        out[name.strip()] = (int(col) if col.strip().isdigit() else col.strip(), unit.strip())
    return out


def read_csv(path, channel_map: dict, index_kind: str = "time", header: bool = True,
             null_values=(-999.25, -9999.0), **read_kw) -> Log:
    """Read ``path`` with ``channel_map`` (must contain ``"index"``)."""
    if "index" not in channel_map:
        raise ChannelError("channel map needs an 'index' entry, e.g. index=TIME:s or "
                           "index=DEPTH:m")
    df = pd.read_csv(path, header=0 if header else None, **read_kw)

    def col(name, c):
        if isinstance(c, int) and not header:
            if c >= df.shape[1]:
                raise ChannelError(f"{path}: column {c} for {name!r} does not exist (file has "
                                   f"{df.shape[1]} columns)")
            return df.iloc[:, c]
        if c not in df.columns:
            raise ChannelError(f"{path}: no column {c!r} for channel {name!r}; columns: "
                               f"{list(df.columns)}")
        return df[c]

    icol, iunit = channel_map["index"]
    raw = col("index", icol)
    start = None
    if iunit == "iso":
        t = pd.to_datetime(raw, utc=True, errors="coerce")
        if t.isna().any():
            raise ValueError(f"{path}: unreadable date-time in index column {icol!r}")
        start = t.iloc[0].to_pydatetime()
        index = (t - t.iloc[0]).dt.total_seconds().to_numpy()
    else:
        index = convert_column(pd.to_numeric(raw, errors="coerce"), iunit, "index", null_values)
    ch, units = {}, {}
    for name, (c, unit) in channel_map.items():
        if name == "index":
            continue
        ch[name] = convert_column(pd.to_numeric(col(name, c), errors="coerce"), unit, name,
                                  null_values)
        units[name] = unit
    ok = np.isfinite(index)
    o = np.argsort(index[ok], kind="stable")
    return Log(index[ok][o], index_kind, {k: v[ok][o] for k, v in ch.items()}, units, start,
               str(path))
