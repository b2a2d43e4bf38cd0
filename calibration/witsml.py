"""Readers for WITSML 1.4.1.1 data objects: ``log``, ``trajectory``, ``tubular``, ``wbGeometry``.

Parsing uses ``xml.etree.ElementTree`` on documents that carry no DTD: a document with a
``<!DOCTYPE`` or ``<!ENTITY`` declaration is refused (entity-expansion attacks; WITSML never needs
them). Nothing is evaluated or unpickled. Namespaces are ignored (1.4.1.1 uses
``http://www.witsml.org/schemas/1series``). Every value is converted to SI on entry from its
``uom`` attribute or ``logCurveInfo/unit``; an unknown unit raises
:class:`jaxdrill.units.UnitError` naming the element.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pandas as pd

from calibration.channels import Log, convert_column
from jaxdrill.string import Bit, Component, DrillString
from jaxdrill.trajectory import Survey
from jaxdrill.units import UnitError, to_si

__all__ = ["WitsmlError", "parse", "read_log", "read_logs", "read_trajectory", "read_tubular",
           "read_wb_geometry", "Tubular", "WellboreGeometry", "Section", "find_objects"]


class WitsmlError(ValueError):
    """Malformed or unsupported WITSML content."""


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def parse(source) -> ET.Element:
    """Root element of a WITSML document given as a path or an XML string."""
    if isinstance(source, (str, os.PathLike)) and os.path.exists(str(source)):
        name = str(source)
        with open(source, "rb") as f:
            data = f.read()
    elif isinstance(source, (bytes, str)):
        name, data = "<string>", source.encode() if isinstance(source, str) else source
    else:
        raise WitsmlError(f"not a file or XML text: {source!r}")
    head = data[:4096].upper()
    if b"<!DOCTYPE" in head or b"<!ENTITY" in data.upper():
        raise WitsmlError(f"{name}: DTD / entity declarations are not allowed in WITSML input")
    try:
        return ET.fromstring(data)
    except ET.ParseError as e:
        raise WitsmlError(f"{name}: malformed XML ({e}); check that the file is complete "
                          "WITSML 1.4.1.1 (not truncated, not HTML from a failed download)")
    finally:
        pass


def _child(el, name):
    for c in el:
        if _local(c.tag) == name:
            return c
    return None


def _children(el, name):
    return [c for c in el if _local(c.tag) == name]


def _text(el, name, default=None):
    c = _child(el, name)
    return c.text.strip() if c is not None and c.text is not None else default


def _measure(el, name, expect=None, required=False, where=""):
    """Value of child ``name`` converted from its ``uom`` to SI (None if absent)."""
    c = _child(el, name)
    if c is None or c.text is None or not c.text.strip():
        if required:
            raise WitsmlError(f"{where}: missing <{name}>")
        return None
    uom = c.get("uom")
    if uom is None:
        raise UnitError(f"{where}/<{name}> has no uom attribute; add one (e.g. uom=\"m\")")
    try:
        return float(to_si(float(c.text), uom, expect))
    except UnitError as e:
        raise UnitError(f"{where}/<{name}>: {e}") from None


def find_objects(root, kind: str):
    """All data objects of ``kind`` ("log", "trajectory", ...) in a plural container."""
    if _local(root.tag) == kind:
        return [root]
    objs = _children(root, kind)
    if not objs:
        raise WitsmlError(f"no <{kind}> object found (root is <{_local(root.tag)}>); is this a "
                          f"WITSML {kind} file?")
    return objs


# -- log -------------------------------------------------------------------------------------
def read_log(source, channels=None) -> Log:
    """A WITSML 1.4.1.1 ``log`` (time or depth indexed) as a :class:`Log` in SI.

    ``channels``: mnemonics to keep (default all). Units come from ``logCurveInfo/unit`` (or the
    ``unitList`` of ``logData``); nulls from ``nullValue`` of the curve or the log, and empty
    cells, become NaN.
    """
    root = parse(source)
    name = str(source) if not str(source).lstrip().startswith("<") else "<string>"
    log = find_objects(root, "log")[0]
    index_type = (_text(log, "indexType") or "").lower()
    index_curve = _text(log, "indexCurve")
    log_null = _text(log, "nullValue")
    infos = {}
    order = []
    for ci in _children(log, "logCurveInfo"):
        m = _text(ci, "mnemonic")
        if m is None:
            raise WitsmlError(f"{name}: a logCurveInfo has no <mnemonic>")
        infos[m] = {"unit": _text(ci, "unit"), "null": _text(ci, "nullValue")}
        order.append(m)
    ld = _child(log, "logData")
    if ld is None:
        raise WitsmlError(f"{name}: log has no <logData>")
    ml = _text(ld, "mnemonicList")
    cols = [c.strip() for c in ml.split(",")] if ml else order
    ul = _text(ld, "unitList")
    units = [u.strip() for u in ul.split(",")] if ul else [infos.get(c, {}).get("unit")
                                                           for c in cols]
    if len(units) != len(cols):
        raise WitsmlError(f"{name}: unitList has {len(units)} entries, mnemonicList {len(cols)}")
    rows = [d.text.split(",") if d.text else [] for d in _children(ld, "data")]
    if not rows:
        raise WitsmlError(f"{name}: logData has no <data> rows")
    bad = [i for i, r in enumerate(rows) if len(r) != len(cols)]
    if bad:
        raise WitsmlError(f"{name}: data row {bad[0]} has {len(rows[bad[0]])} values, "
                          f"mnemonicList has {len(cols)}")
    table = np.array(rows, dtype=object)
    if index_curve is None:
        index_curve = cols[0]
    if index_curve not in cols:
        raise WitsmlError(f"{name}: indexCurve {index_curve!r} is not in the mnemonicList")
    ii = cols.index(index_curve)
    is_time = "time" in index_type and "elapsed" not in index_type
    start_time = None
    if is_time:
        t = pd.to_datetime(pd.Series(table[:, ii]), utc=True, errors="coerce")
        if t.isna().any():
            raise WitsmlError(f"{name}: index {index_curve!r} has unreadable date-times "
                              f"(row {int(np.flatnonzero(t.isna())[0])})")
        start_time = t.iloc[0].to_pydatetime()
        index = (t - t.iloc[0]).dt.total_seconds().to_numpy()
        kind = "time"
    else:
        index = convert_column(_numeric(table[:, ii]), units[ii] or "m", index_curve)
        kind = "time" if "elapsed" in index_type else "depth"
    want = list(cols) if channels is None else list(channels)
    missing = [c for c in want if c not in cols]
    if missing:
        raise WitsmlError(f"{name}: curve(s) {missing} not in the log; available: {cols}")
    out, out_units = {}, {}
    for c in want:
        if c == index_curve:
            continue
        j = cols.index(c)
        unit = units[j] or infos.get(c, {}).get("unit")
        if unit is None:
            raise UnitError(f"{name}: curve {c!r} has no unit in logCurveInfo or unitList")
        nulls = [log_null, infos.get(c, {}).get("null")]
        out[c] = convert_column(_numeric(table[:, j]), unit, c, nulls)
        out_units[c] = unit
    o = np.argsort(index, kind="stable")
    return Log(index[o], kind, {k: v[o] for k, v in out.items()}, out_units, start_time, name)


def _numeric(col) -> np.ndarray:
    s = pd.to_numeric(pd.Series(col).astype(str).str.strip().replace("", np.nan),
                      errors="coerce")
    return s.to_numpy(dtype=float)


def read_logs(paths, channels=None) -> Log:
    """Several log files (e.g. consecutive GenTime parts) joined in time order."""
    return Log.concat([read_log(p, channels) for p in paths])


# -- trajectory ------------------------------------------------------------------------------
def read_trajectory(source) -> Survey:
    """Stations (md, incl, azi) of the first ``trajectory`` as a :class:`Survey` (SI).

    Stations without md or inclination are dropped; a missing azimuth is 0. An unsorted or
    duplicated station list is an error (from :class:`Survey`), not silently reordered.
    """
    root = parse(source)
    traj = find_objects(root, "trajectory")[0]
    md, inc, azi = [], [], []
    for k, st in enumerate(_children(traj, "trajectoryStation")):
        where = f"trajectoryStation[{k}] uid={st.get('uid')!r}"
        m = _measure(st, "md", "length", where=where)
        i = _measure(st, "incl", "angle", where=where)
        if m is None or i is None:
            continue
        a = _measure(st, "azi", "angle", where=where)
        md.append(m)
        inc.append(i)
        azi.append(0.0 if a is None else a)
    if not md:
        raise WitsmlError("trajectory has no station with md and incl")
    return Survey(np.array(md), np.array(inc), np.array(azi))


# -- tubular ---------------------------------------------------------------------------------
_KIND = {"drill pipe": "drill_pipe", "heavy weight drill pipe": "hwdp", "hwdp": "hwdp",
         "drill collar": "collar", "stabilizer": "stabiliser", "stabiliser": "stabiliser",
         "mud motor": "motor", "tubing": "other", "casing": "other"}


@dataclass
class Tubular:
    """Components of a WITSML tubular, listed top (surface) to bottom (bit)."""

    name: str
    components: list[Component]

    def drill_string(self, bit_diameter: float, bit_mass: float = 0.0) -> DrillString:
        return DrillString(self.components, Bit(bit_diameter, mass=bit_mass))


def read_tubular(source) -> Tubular:
    """A ``tubular``: components with od, id, len [m], and wtPerLen [kg/m] if given (else the
    steel body weight is used). WITSML ``sequence`` 1 is the component that entered the hole
    first (the bottom), so components are returned in decreasing sequence."""
    root = parse(source)
    tub = find_objects(root, "tubular")[0]
    rows = []
    for k, c in enumerate(_children(tub, "tubularComponent")):
        where = f"tubularComponent[{k}] uid={c.get('uid')!r}"
        typ = (_text(c, "typeTubularComp") or "").lower()
        seq = int(_text(c, "sequence") or k + 1)
        od = _measure(c, "od", "length", True, where)
        idd = _measure(c, "id", "length", True, where)
        length = _measure(c, "len", "length", True, where)
        wpl = _measure(c, "wtPerLen", None, where=where)
        tj = _measure(c, "odFishneck", "length", where=where) if typ == "drill pipe" else None
        kind = _KIND.get(typ, "other")
        comp = Component(kind, length, od, idd, tool_joint_od=tj if tj and tj > od else None,
                         mass_per_length=wpl, name=f"{typ or kind} #{seq}")
        rows.append((seq, comp))
    if not rows:
        raise WitsmlError("tubular has no tubularComponent")
    rows.sort(key=lambda r: -r[0])
    return Tubular(_text(tub, "name") or "", [c for _, c in rows])


# -- wbGeometry ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Section:
    kind: str  # typeHoleCasing: "casing", "liner", "riser", "open hole", ...
    md_top: float  # [m]
    md_bottom: float  # [m]
    id: float | None  # inner diameter [m]


@dataclass
class WellboreGeometry:
    sections: list[Section]

    @property
    def shoe_md(self) -> float:
        """Deepest bottom of a casing or liner section [m] (0 if none)."""
        d = [s.md_bottom for s in self.sections if s.kind in ("casing", "liner")]
        return max(d) if d else 0.0

    def diameter_at(self, md: float) -> float | None:
        for s in sorted(self.sections, key=lambda s: s.md_top):
            if s.md_top <= md <= s.md_bottom:
                return s.id
        return None


def read_wb_geometry(source) -> WellboreGeometry:
    """``wbGeometry`` sections (sorted by top md); the casing shoe is ``.shoe_md``."""
    root = parse(source)
    g = find_objects(root, "wbGeometry")[0]
    out = []
    for k, s in enumerate(_children(g, "wbGeometrySection")):
        where = f"wbGeometrySection[{k}] uid={s.get('uid')!r}"
        out.append(Section((_text(s, "typeHoleCasing") or "").lower(),
                           _measure(s, "mdTop", "length", True, where),
                           _measure(s, "mdBottom", "length", True, where),
                           _measure(s, "idSection", "length", where=where)))
    if not out:
        raise WitsmlError("wbGeometry has no wbGeometrySection")
    return WellboreGeometry(sorted(out, key=lambda s: s.md_top))
