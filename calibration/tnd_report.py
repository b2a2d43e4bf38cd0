"""Broomstick charts and tables for torque-and-drag calibration (matplotlib, Agg backend).

Figures and tables are in field-friendly units converted once on exit (kN, kN m, m).
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import jax  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxdrill import tnd  # noqa: E402

__all__ = ["broomstick_table", "broomstick_figure", "write_report"]

_COLORS = {"pickup": "tab:red", "slackoff": "tab:blue", "rotating": "tab:green",
           "torque": "tab:purple"}


def broomstick_table(params, string, well, depths, mus) -> dict:
    """Hookload [N] / torque [N m] vs depth for each friction factor in ``mus`` (used for both
    cased and open hole): arrays (n_mu, n_depth) under "pickup", "slackoff", "rotating",
    "torque"."""
    mus = np.asarray(mus, float)
    out = jax.jit(tnd.sweep)(params, string, well, np.asarray(depths, float), mus, mus)
    return {k: np.asarray(v) for k, v in out.items()}


def broomstick_figure(path, depths, table, mus, points=None, fitted=None, title=""):
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 6), sharey=True)
    for k, mu in enumerate(mus):
        a = 0.25 + 0.75 * k / max(len(mus) - 1, 1)
        for mode in ("pickup", "slackoff", "rotating"):
            ax1.plot(table[mode][k] / 1e3, depths, color=_COLORS[mode], alpha=a, lw=1,
                     label=f"{mode}" if k == len(mus) - 1 else None)
        ax2.plot(table["torque"][k] / 1e3, depths, color=_COLORS["torque"], alpha=a, lw=1)
        ax1.annotate(f"μ={mu:g}", (table["pickup"][k][-1] / 1e3, depths[-1]), fontsize=7)
    if fitted is not None:
        for mode in ("pickup", "slackoff", "rotating"):
            ax1.plot(fitted[mode] / 1e3, depths, color=_COLORS[mode], lw=2.5, ls="--")
        ax2.plot(fitted["torque"] / 1e3, depths, color=_COLORS["torque"], lw=2.5, ls="--",
                 label="fitted")
    if points is not None:
        for mode in _COLORS:
            m = points.mode == mode
            if not m.any():
                continue
            ax = ax2 if mode == "torque" else ax1
            ax.errorbar(points.value[m] / 1e3, points.depth[m], xerr=points.spread[m] / 1e3,
                        fmt="o", ms=4, color=_COLORS[mode], mec="k", mew=0.5,
                        label=f"measured {mode}")
    ax1.set_xlabel("hookload [kN]")
    ax2.set_xlabel("surface torque [kN m]")
    ax1.set_ylabel("bit depth MD [m]")
    ax1.invert_yaxis()
    ax1.legend(fontsize=7)
    ax2.legend(fontsize=7)
    fig.suptitle(title or "broomstick (dashed: fitted)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _residual_figure(path, points, fit):
    fig, ax = plt.subplots(figsize=(6, 5))
    for mode in _COLORS:
        m = points.mode == mode
        if m.any():
            scale = 1e3
            ax.plot(fit.residual[m] / scale, points.depth[m], "o", color=_COLORS[mode],
                    label=f"{mode} [{'kN m' if mode == 'torque' else 'kN'}]")
    ax.axvline(0, color="k", lw=0.5)
    ax.invert_yaxis()
    ax.set_xlabel("measured - model")
    ax.set_ylabel("bit depth MD [m]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _profile_figure(path, fit):
    prs = list(fit.profiles.values())
    fig, axs = plt.subplots(1, len(prs), figsize=(4 * len(prs), 3.5), squeeze=False)
    for ax, pr in zip(axs[0], prs):
        ax.plot(pr.grid, pr.delta_loss, "o-", ms=3, label="profile")
        s = fit.std[pr.name]
        if np.isfinite(s):
            ax.plot(pr.grid, 0.5 * ((pr.grid - pr.best) / s) ** 2, "k--", lw=1,
                    label="Gauss-Newton")
        ax.axhline(pr.threshold, color="tab:red", lw=0.8, label=f"{pr.level:.0%}")
        ax.set_xlabel(pr.name)
        ax.set_ylabel("Δ loss / s²")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(out_dir, points, fit, string, well, depths, mus=(0.0, 0.1, 0.2, 0.3, 0.4),
                 title="", extra=None) -> dict:
    """Broomstick figure, residual figure, CSV tables and summary.json into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    depths = np.asarray(depths, float)
    table = broomstick_table(fit.params, string, well, depths, mus)
    fitted = {k: np.asarray(v) for k, v in jax.jit(tnd.broomstick)(fit.params, string, well,
                                                                   depths).items()}
    broomstick_figure(out / "broomstick.png", depths, table, list(mus), points, fitted, title)
    _residual_figure(out / "residuals.png", points, fit)
    with open(out / "broomstick.csv", "w") as f:
        cols = ["depth_m"] + [f"{m}_kN_mu{mu:g}" for m in ("pickup", "slackoff", "rotating")
                              for mu in mus] + [f"torque_kNm_mu{mu:g}" for mu in mus]
        f.write(",".join(cols) + "\n")
        for i, d in enumerate(depths):
            vals = [d] + [table[m][k][i] / 1e3 for m in ("pickup", "slackoff", "rotating")
                          for k in range(len(mus))] + [table["torque"][k][i] / 1e3
                                                        for k in range(len(mus))]
            f.write(",".join(f"{v:.4f}" for v in vals) + "\n")
    with open(out / "points.csv", "w") as f:
        f.write("time_s,bit_depth_m,mode,measured,spread,model,residual  # N or N m\n")
        t = points.time if points.time is not None else np.full(len(points), np.nan)
        for i in range(len(points)):
            f.write(f"{t[i]:.0f},{points.depth[i]:.2f},{points.mode[i]},{points.value[i]:.1f},"
                    f"{points.spread[i]:.1f},{points.value[i] - fit.residual[i]:.1f},"
                    f"{fit.residual[i]:.1f}\n")
    summary = {"fitted": fit.value,
               "std": {k: (v if np.isfinite(v) else None) for k, v in fit.std.items()},
               "residual_rms": fit.rms, "n_points": len(points),
               "points_by_mode": {m: int(np.sum(points.mode == m)) for m in set(points.mode)},
               "condition_number": fit.cond, "success": fit.success, "message": fit.message,
               **(extra or {})}
    if fit.profiles:
        summary["profile"] = {n: pr.as_dict() for n, pr in fit.profiles.items()}
        _profile_figure(out / "profile.png", fit)
    with open(out / "summary.json", "w") as f:
        json.dump(summary, f, indent=2, default=float)
    with open(out / "fit.txt", "w") as f:
        f.write(fit.table() + "\n")
    return summary
