"""Dynamic-fit report: tables (fitted values, std, correlation, residuals per channel and
window, masked samples) as Markdown and JSON, and figures of measured vs simulated before and
after the fit. Units on exit: kN for forces, kN m for torque, rpm for speeds (SI inside)."""

from __future__ import annotations

import json
import os

import numpy as np

__all__ = ["write_report", "markdown"]

_OUT_UNIT = {"hookload": (1e-3, "kN"), "torque": (1e-3, "kN m"), "wob": (1e-3, "kN"),
             "bit_rpm": (60 / (2 * np.pi), "rpm"), "downhole_rpm": (60 / (2 * np.pi), "rpm"),
             "bit_speed": (60 / (2 * np.pi), "rpm")}


def _fmt(v, s=None):
    if s is None:
        return f"{v:.5g}"
    return f"{v:.5g} ± {s:.2g}" if np.isfinite(s) else f"{v:.5g} (not resolved)"


def markdown(res, title="Dynamic calibration") -> str:
    lines = [f"# {title}", "", f"optimiser `{res.optimiser}`: {res.message}; "
             f"{res.n_iter} iterations, {res.n_fev} residual, {res.n_jev} Jacobian, "
             f"{res.n_gev} gradient evaluations; {res.wall_s:.1f} s wall.",
             f"loss {res.loss0:.4g} -> {res.loss:.4g} (0.5 mean squared scaled Huber residual"
             + (", with the prior rows)" if res.prior else ")"),
             "", "| parameter | start | fitted ± 1 std | 95 % interval | "
             + ("prior mean ± sd | " if res.prior else "") + "unit |",
             "|---|---|---|---|" + ("---|" if res.prior else "") + "---|"]
    ci = res.interval(0.95)
    for i, n in enumerate(res.names):
        pr = ""
        if res.prior:
            pr = (f"{res.prior[n][0]:.5g} ± {res.prior[n][1]:.2g} | " if n in res.prior
                  else "- | ")
        lines.append(f"| {n} | {res.x0[i]:.5g} | {_fmt(res.x[i], res.std[i])} | "
                     f"{ci[i, 0]:.5g} .. {ci[i, 1]:.5g} | {pr}{res.units[i]} |")
    lines += ["", f"Correlation (condition number of the scaled Gauss-Newton matrix "
              f"{res.cond:.3g}):", "", "| | " + " | ".join(res.names) + " |",
              "|---" * (len(res.names) + 1) + "|"]
    for i, n in enumerate(res.names):
        lines.append(f"| {n} | " + " | ".join(f"{c:+.2f}" for c in res.corr[i]) + " |")
    for label, stats in (("before", res.stats_before), ("after", res.stats_after)):
        if not stats:
            continue
        lines += ["", f"Residuals (measured - simulated) {label} the fit:", "",
                  "| window | channel | used/n | null | gap | spike | bias | RMS | MAD | "
                  "lag-1 ac | unit |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for s in stats:
            f, u = _OUT_UNIT.get(s["channel"], (1.0, "SI"))
            lines.append(f"| {s['window']} | {s['channel']} | {s['used']}/{s['n']} | "
                         f"{s['null']} | {s['gap']} | {s['spike']} | {f * s['bias']:.4g} | "
                         f"{f * s['rms']:.4g} | {f * s['mad']:.4g} | "
                         f"{s['lag1_autocorr']:.2f} | {u} |")
    if len(res.starts) > 1:
        lines += ["", "Starts:", "", "| start | fitted | loss |", "|---|---|---|"]
        for s in res.starts:
            lines.append(f"| {np.round(s['start'], 4).tolist()} | "
                         f"{np.round(s['fitted'], 4).tolist()} | {s['loss']:.4g} |")
    return "\n".join(lines) + "\n"


def figures(prob, res, out_dir) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sim0 = prob.simulate(res.x0)
    sim1 = prob.simulate(res.x)
    paths = []
    for i, w in enumerate(prob.wins):
        n = w.ts.size
        fig, axes = plt.subplots(len(prob.channels), 1, figsize=(9, 2.6 * len(prob.channels)),
                                 sharex=True, squeeze=False)
        for c, spec in enumerate(prob.channels):
            f, u = _OUT_UNIT.get(spec.name, (1.0, "SI"))
            ax = axes[c, 0]
            t = w.t_log
            ax.plot(t, f * w.meas[c], ".", ms=2, color="0.5", label="measured")
            ax.plot(t[~w.mask[c]], f * np.nan_to_num(w.meas[c][~w.mask[c]]), "x", color="r",
                    ms=4, label="masked")
            ax.plot(t, f * np.interp(w.ts - spec.shift, w.ts, sim0[spec.sim][i, :n]), "--",
                    label="before")
            ax.plot(t, f * np.interp(w.ts - spec.shift, w.ts, sim1[spec.sim][i, :n]),
                    label="after")
            ax.set_ylabel(f"{spec.name} [{u}]")
        axes[0, 0].legend(fontsize=7, ncol=4)
        axes[-1, 0].set_xlabel("log time [s]")
        axes[0, 0].set_title(f"window {w.window.name or i}")
        fig.tight_layout()
        p = os.path.join(out_dir, f"window_{i}.png")
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def write_report(prob, res, out_dir, title="Dynamic calibration", extra: dict | None = None,
                 plots: bool = True) -> dict:
    """Write ``report.md``, ``result.json`` and ``window_*.png`` into ``out_dir``."""
    os.makedirs(out_dir, exist_ok=True)
    md = markdown(res, title)
    paths = figures(prob, res, out_dir) if plots else []
    md += "".join(f"\n![{os.path.basename(p)}]({os.path.basename(p)})\n" for p in paths)
    with open(os.path.join(out_dir, "report.md"), "w") as fh:
        fh.write(md)
    d = res.to_dict() | {"extra": extra or {},
                         "windows": [{"name": w.window.name, "t0": w.window.t0,
                                      "t1": w.window.t1, "bit_depth0": w.bit0,
                                      "hole_depth0": w.hole0, "drive_filled": w.filled_drive}
                                     for w in prob.wins]}
    with open(os.path.join(out_dir, "result.json"), "w") as fh:
        json.dump(d, fh, indent=1, default=float)
    return {"markdown": os.path.join(out_dir, "report.md"), "figures": paths}
