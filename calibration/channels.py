"""A log of surface channels in SI, with channel mapping, null handling and quality checks.

Readers (:mod:`calibration.witsml`, :mod:`calibration.las`, :mod:`calibration.csvlog`) return a
:class:`Log`: one index (time [s] or measured depth [m]) and named channels, every value already
in SI (converted once on entry with :func:`jaxdrill.units.to_si`). Nulls are NaN. The standard
names below are what the segmentation and calibration steps ask for; a channel map renames
vendor mnemonics to them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime

import numpy as np

from jaxdrill.units import UNITS, canonical, to_si

__all__ = ["Log", "STANDARD", "ChannelError", "convert_column", "VOLVE_MAP", "QualityReport"]

# standard channel name -> SI dimension
STANDARD = {
    "bit_depth": "length",  # [m]
    "hole_depth": "length",  # [m]
    "block_position": "length",  # [m]
    "hookload": "force",  # [N]
    "torque": "torque",  # surface torque [N m]
    "rotary_speed": "angular_velocity",  # surface rotary speed [rad/s]
    "flow": "flow_rate",  # pump flow in [m³/s]
    "spp": "pressure",  # standpipe pressure [Pa]
    "wob": "force",  # [N]
    "rig_state": "dimensionless",  # rig-activity code from the rig's system
}

# Volve (Baker Hughes WITSML 1.4.1.1 GenTime logs) mnemonics for the standard channels.
VOLVE_MAP = {"bit_depth": "BITDEP", "hole_depth": "Depth", "block_position": "BLOCKCOMP",
             "hookload": "HKLD_AVG", "torque": "TORQUE_AVG", "rotary_speed": "SURF_RPM",
             "flow": "FLOWIN", "spp": "PUMP", "wob": "WOB_AVG", "rig_state": "RigActivityCode"}


class ChannelError(KeyError):
    """A channel that a step needs is missing from the log."""

    def __str__(self):  # KeyError quotes its message; show it plainly
        return str(self.args[0])


def convert_column(values, unit: str, name: str, null_values=()) -> np.ndarray:
    """Column to float SI, nulls (and non-numeric cells) to NaN. Unknown unit: UnitError that
    names the channel."""
    a = np.asarray(values, dtype=float).copy()
    for nv in null_values:
        if nv is not None:
            a[np.isclose(a, float(nv), rtol=0, atol=1e-9 * max(1.0, abs(float(nv))))] = np.nan
    try:
        return np.asarray(to_si(a, unit), dtype=float)
    except Exception as e:  # re-raise naming the channel
        raise type(e)(f"channel {name!r}: {e}") from None


@dataclass
class QualityReport:
    n: int
    null_fraction: dict[str, float]
    flat: list[str]  # channels with no variation at all
    index_monotonic: bool
    gaps: list[tuple[float, float]]  # index intervals longer than 10 x the median step

    def __str__(self):
        nulls = ", ".join(f"{k} {v:.0%}" for k, v in self.null_fraction.items() if v > 0)
        return (f"{self.n} samples; nulls: {nulls or 'none'}; flat: {self.flat or 'none'}; "
                f"monotonic index: {self.index_monotonic}; gaps: {len(self.gaps)}")


@dataclass
class Log:
    """Index and channels in SI.

    Attributes:
        index: time since ``start_time`` [s] or measured depth [m], increasing.
        index_kind: "time" or "depth".
        channels: name -> values (SI, NaN for null).
        units: name -> the unit the source gave (for the record; values are SI).
        start_time: absolute time of index 0 for time logs (UTC), else None.
        source: file(s) it was read from.
    """

    index: np.ndarray
    index_kind: str
    channels: dict[str, np.ndarray]
    units: dict[str, str] = field(default_factory=dict)
    start_time: datetime | None = None
    source: str = ""

    def __post_init__(self):
        if self.index_kind not in ("time", "depth"):
            raise ValueError(f"index_kind must be 'time' or 'depth' (got {self.index_kind!r})")
        self.index = np.asarray(self.index, dtype=float)
        for k, v in self.channels.items():
            v = np.asarray(v, dtype=float)
            if v.shape != self.index.shape:
                raise ValueError(f"channel {k!r} has {v.shape} values, index has "
                                 f"{self.index.shape}")
            self.channels[k] = v

    def __len__(self):
        return int(self.index.size)

    def __contains__(self, name):
        return name in self.channels

    def __getitem__(self, name) -> np.ndarray:
        if name not in self.channels:
            raise ChannelError(
                f"log{(' ' + self.source) if self.source else ''} has no channel {name!r}; "
                f"available: {sorted(self.channels)}. Map the vendor mnemonic to it with a "
                f"channel map (e.g. --map {name}=MNEMONIC)")
        return self.channels[name]

    def require(self, *names) -> None:
        missing = [n for n in names if n not in self.channels]
        if missing:
            raise ChannelError(
                f"log{(' ' + self.source) if self.source else ''} is missing channel(s) "
                f"{missing} needed here; available: {sorted(self.channels)}. Map the vendor "
                "mnemonics with a channel map (name=MNEMONIC)")

    def mapped(self, channel_map: dict[str, str], keep_others: bool = False) -> Log:
        """A log whose channels are renamed by ``channel_map`` (standard name -> mnemonic)."""
        self.require(*channel_map.values())
        ch = {std: self.channels[m] for std, m in channel_map.items()}
        un = {std: self.units.get(m, "") for std, m in channel_map.items()}
        if keep_others:
            for k, v in self.channels.items():
                if k not in channel_map.values():
                    ch.setdefault(k, v)
                    un.setdefault(k, self.units.get(k, ""))
        return Log(self.index.copy(), self.index_kind, ch, un, self.start_time, self.source)

    def select(self, mask) -> Log:
        mask = np.asarray(mask, dtype=bool)
        return Log(self.index[mask], self.index_kind,
                   {k: v[mask] for k, v in self.channels.items()}, dict(self.units),
                   self.start_time, self.source)

    @staticmethod
    def concat(logs: list[Log]) -> Log:
        """Logs of the same kind, one after another, sorted by absolute index; channels missing
        from one part are NaN there."""
        if not logs:
            raise ValueError("concat: no logs given")
        kind = logs[0].index_kind
        if any(lg.index_kind != kind for lg in logs):
            raise ValueError("concat: cannot mix time- and depth-indexed logs")
        t0 = None
        if kind == "time":
            t0 = min(lg.start_time for lg in logs)
        idx = []
        for lg in logs:
            off = (lg.start_time - t0).total_seconds() if kind == "time" else 0.0
            idx.append(lg.index + off)
        names = list(dict.fromkeys(k for lg in logs for k in lg.channels))
        ch = {k: np.concatenate([lg.channels.get(k, np.full(len(lg), np.nan)) for lg in logs])
              for k in names}
        units = {}
        for lg in logs:
            units.update(lg.units)
        index = np.concatenate(idx)
        order = np.argsort(index, kind="stable")
        keep = np.concatenate([[True], np.diff(index[order]) > 0])  # drop repeated samples
        order = order[keep]
        return Log(index[order], kind, {k: v[order] for k, v in ch.items()}, units, t0,
                   "+".join(lg.source for lg in logs))

    def quality(self, channels=None) -> QualityReport:
        names = list(channels or self.channels)
        nullf = {k: float(np.mean(~np.isfinite(self[k]))) if len(self) else 1.0 for k in names}
        flat = [k for k in names if np.nanstd(self[k]) == 0] if len(self) else []
        d = np.diff(self.index)
        mono = bool(np.all(d > 0))
        gaps = []
        if d.size:
            step = np.median(d)
            for i in np.flatnonzero(d > 10 * step):
                gaps.append((float(self.index[i]), float(self.index[i + 1])))
        return QualityReport(len(self), nullf, flat, mono, gaps)


def si_unit_name(dimension: str) -> str:
    """The SI table unit of a dimension (for writing CSV headers)."""
    for name, (dim, f, off) in UNITS.items():
        if dim == dimension and f == 1.0 and off == 0.0:
            return name
    raise KeyError(dimension)


def check_unit(unit: str, name: str) -> str:
    try:
        return canonical(unit)
    except Exception as e:
        raise type(e)(f"channel {name!r}: {e}") from None
