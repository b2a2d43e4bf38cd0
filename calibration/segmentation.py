"""Rig-state detection from surface channels and trip segmentation into T&D points.

Rig state per sample, from hookload, block position, rotary speed and pump activity (all SI):

- ``slips``: hookload within ``slips_margin`` of the block weight (the string hangs in the slips;
  connections). The block weight is the given one, or a low percentile of the hookload.
- ``rotating``: rotary speed above ``rpm_min`` with the block still; ``rotating_moving``
  when the block moves as well (reaming, drilling);
- ``pickup`` / ``slackoff``: block moving up / down faster than ``v_min`` without rotation;
- ``circulating``: pumps on, block still, no rotation; ``static`` otherwise.

Steady intervals are runs of one state (``pickup``, ``slackoff``, ``rotating``) of at least
``min_duration`` (and ``min_travel`` of block travel for pick-up / slack-off); the first and last
``trim`` fraction of each run (acceleration, breakover, stick-slip at start) is dropped, and the
rest reduces to medians of bit depth, hookload and torque with a robust spread (1.4826 MAD).
The rig's own labels (DSATS sample, Volve RigActivityCode) are a check, not an input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibration.channels import Log
from calibration.tnd_fit import Points

__all__ = ["StateConfig", "rig_states", "steady_intervals", "Interval", "to_points",
           "STATES", "DSATS_CODES", "compare_with_dsats"]

STATES = ("static", "slips", "pickup", "slackoff", "rotating", "rotating_moving", "circulating")
# WITS rig-activity codes of the DSATS sample -> our coarser classes
# (drilling and reaming are one class "rotating": without bit and hole depth, as in the DSATS
# sample, on-bottom and off-bottom rotation cannot be told apart)
DSATS_CODES = {2: "rotating", 3: "slips", 4: "rotating", 7: "circulating", 8: "slackoff",
               9: "pickup"}


@dataclass(frozen=True)
class StateConfig:
    slips_margin: float = 50e3  # [N] hookload above block weight still counted as in slips
    block_weight: float | None = None  # [N]; None: estimated as a low percentile of hookload
    block_percentile: float = 2.0
    v_min: float = 0.05  # [m/s] block speed that counts as moving
    rpm_min: float = 5.0 * 2 * np.pi / 60  # [rad/s]
    flow_min: float = 2e-3  # [m³/s] (about 30 gpm); pump-rate channels in Hz use pump_min
    pump_min: float = 5.0 / 60.0  # [Hz] strokes
    smooth: float = 9.0  # [s] window for the block velocity


def _smooth_velocity(t, x, window):
    ok = np.isfinite(x) & np.isfinite(t)
    xi = np.interp(t, t[ok], x[ok]) if ok.any() else np.zeros_like(t)
    dt = np.median(np.diff(t)) if t.size > 1 else 1.0
    k = max(1, int(round(window / dt)))
    if k > 1:
        pad = np.pad(xi, (k // 2, k - 1 - k // 2), mode="edge")
        xi = np.convolve(pad, np.ones(k) / k, mode="valid")
    if t.size < 2:
        return np.zeros_like(t)
    dtg = np.maximum(np.gradient(t), 1e-3 * dt)  # repeated time stamps in field logs
    return np.gradient(xi) / dtg


def rig_states(log: Log, cfg: StateConfig = StateConfig()) -> np.ndarray:
    """State name per sample (see module doc). Needs hookload, block_position, rotary_speed;
    uses flow or pump strokes (``pump1``, ``pump2``) when present."""
    if log.index_kind != "time":
        raise ValueError("rig_states needs a time-indexed log")
    log.require("hookload", "block_position", "rotary_speed")
    t = log.index
    hl = log["hookload"]
    bw = cfg.block_weight
    if bw is None:
        bw = float(np.nanpercentile(hl, cfg.block_percentile))
    v = _smooth_velocity(t, log["block_position"], cfg.smooth)
    rpm = np.nan_to_num(log["rotary_speed"])
    pumping = np.zeros(t.size, bool)
    if "flow" in log:
        pumping |= np.nan_to_num(log["flow"]) > cfg.flow_min
    for p in ("pump1", "pump2", "pump3"):
        if p in log:
            pumping |= np.nan_to_num(log[p]) > cfg.pump_min
    rot = rpm > cfg.rpm_min
    moving = np.abs(v) > cfg.v_min
    slips = np.nan_to_num(hl, nan=bw) < bw + cfg.slips_margin
    out = np.full(t.size, "static", dtype=object)
    out[pumping & ~rot & ~moving] = "circulating"
    out[~rot & moving & (v > 0)] = "pickup"
    out[~rot & moving & (v < 0)] = "slackoff"
    out[rot & ~moving] = "rotating"
    out[rot & moving] = "rotating_moving"
    out[slips & ~rot] = "slips"
    return out.astype(str)


@dataclass
class Interval:
    state: str
    i0: int
    i1: int  # exclusive
    t: float  # centre time [s]
    bit_depth: float  # [m]
    hookload: float  # [N]
    hookload_spread: float
    torque: float  # [N m]
    torque_spread: float
    travel: float  # block travel [m]


def _mad(x):
    x = x[np.isfinite(x)]
    return float(1.4826 * np.median(np.abs(x - np.median(x)))) if x.size else np.nan


def steady_intervals(log: Log, states=None, cfg: StateConfig = StateConfig(),
                     min_duration: float = 20.0, min_travel: float = 3.0, trim: float = 0.2,
                     kinds=("pickup", "slackoff", "rotating")) -> list[Interval]:
    """Runs of one state in ``kinds`` reduced to points (connections and slips are dropped by
    construction: they are separate states)."""
    log.require("bit_depth", "hookload")
    if states is None:
        states = rig_states(log, cfg)
    t = log.index
    change = np.flatnonzero(states[1:] != states[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [states.size]])
    tq = log["torque"] if "torque" in log else np.full(t.size, np.nan)
    bp = log["block_position"] if "block_position" in log else np.full(t.size, np.nan)
    out = []
    for a, b in zip(starts, ends):
        s = states[a]
        if s not in kinds or t[b - 1] - t[a] < min_duration:
            continue
        travel = float(np.nanmax(bp[a:b]) - np.nanmin(bp[a:b])) if np.isfinite(bp[a:b]).any() \
            else np.nan
        if s in ("pickup", "slackoff") and not travel >= min_travel:
            continue
        k = int(round(trim * (b - a)))
        sl = slice(a + k, b - k) if b - a - 2 * k >= 3 else slice(a, b)
        bd, h = log["bit_depth"][sl], log["hookload"][sl]
        if not (np.isfinite(bd).any() and np.isfinite(h).any()):
            continue
        out.append(Interval(s, int(a), int(b), float(np.mean(t[sl])), float(np.nanmedian(bd)),
                            float(np.nanmedian(h)), _mad(h),
                            float(np.nanmedian(tq[sl])) if np.isfinite(tq[sl]).any()
                            else np.nan, _mad(tq[sl]), travel))
    return out


def to_points(intervals: list[Interval], torque: bool = True, min_depth: float = 0.0) -> Points:
    """Hookload points of each interval (mode = its state) and, for rotating intervals, a
    torque point."""
    d, m, v, s, t = [], [], [], [], []
    for iv in intervals:
        if iv.bit_depth < min_depth:
            continue
        d.append(iv.bit_depth), m.append(iv.state), v.append(iv.hookload)
        s.append(iv.hookload_spread), t.append(iv.t)
        if torque and iv.state == "rotating" and np.isfinite(iv.torque):
            d.append(iv.bit_depth), m.append("torque"), v.append(iv.torque)
            s.append(iv.torque_spread), t.append(iv.t)
    return Points(np.array(d), np.array(m, dtype=str), np.array(v), np.array(s), np.array(t))


def compare_with_dsats(states: np.ndarray, codes: np.ndarray) -> dict:
    """Agreement of detected states with WITS rig-activity codes on the rows the codes label
    (0 = undefined is left out): overall accuracy, recall per class, confusion counts."""
    codes = np.asarray(codes).astype(int)
    lab = np.array([DSATS_CODES.get(int(c), "") for c in codes])
    m = lab != ""
    det = np.where(np.asarray(states) == "rotating_moving", "rotating", np.asarray(states))[m]
    lab = lab[m]
    recall = {c: float(np.mean(det[lab == c] == c)) for c in sorted(set(lab))}
    conf = {c: {d: int(np.sum((lab == c) & (det == d))) for d in STATES} for c in sorted(set(lab))}
    return {"accuracy": float(np.mean(det == lab)), "recall": recall, "confusion": conf,
            "n": int(m.sum())}
