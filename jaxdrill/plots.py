"""Standard figures of a :class:`jaxdrill.Result`: surface, downhole and per-element channels.

Plots are in field units for readability (klbf, kft·lbf, rpm, m/h), converted once here with
:func:`jaxdrill.units.from_si`; the result table itself stays SI. matplotlib's Agg backend is
used, so no display is needed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .units import from_si

__all__ = ["surface_figure", "downhole_figure", "elements_figure", "motor_figure",
           "save_standard_plots", "twodof_figure", "save_twodof_plot", "hydraulics_figure",
           "surge_swab_figure", "tnd_tension_figure", "tnd_torque_figure",
           "tnd_broomstick_figure", "tnd_margin_figure", "tnd_lockup_figure",
           "save_tnd_plan_plots", "modes_depth_figure", "campbell_figure",
           "critical_rpm_figure", "mode_shapes_figure", "save_modes_plots", "estimate_figure",
           "stability_maps_figure", "sweep_figure", "sweep_figures"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _phases(ax, phase_starts, phase_names):
    """Dotted lines at phase starts (labels on the top axis only)."""
    for t0 in phase_starts:
        ax.axvline(t0, color="0.6", ls=":", lw=0.8)


def _label_phases(ax, phase_starts, phase_names):
    for t0, name in zip(phase_starts, phase_names):
        ax.text(t0, 1.02, name, transform=ax.get_xaxis_transform(), fontsize=7, color="0.3")


def _grid(panels, title, res, drive):
    plt = _plt()
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 1.9 * len(panels) + 0.6), sharex=True)
    t = np.asarray(res.ts)
    starts = getattr(drive, "phase_starts", ()) if drive is not None else ()
    names = getattr(drive, "phase_names", ()) if drive is not None else ()
    for ax, (ylabel, curves) in zip(axes, panels):
        for label, y in curves:
            ax.plot(t, y, lw=1.0, label=label)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(alpha=0.3)
        if len(curves) > 1:
            ax.legend(fontsize=7, loc="best", ncol=min(len(curves), 6))
        _phases(ax, starts, names)
    _label_phases(axes[0], starts, names)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def surface_figure(res, drive=None, title="surface"):
    """Hookload, surface torque, top-drive speed, block position."""
    c = res.channels
    panels = [
        ("hookload [klbf]", [("", from_si(np.asarray(c["hookload"]), "klbf"))]),
        ("surface torque [kft·lbf]", [("", from_si(np.asarray(c["surface_torque"]), "kft_lbf"))]),
        ("top-drive speed [rpm]", [("", from_si(np.asarray(c["top_drive_speed"]), "rpm"))]),
        ("block position [m, down +]", [("", np.asarray(c["block_position"]))]),
    ]
    return _grid(panels, title, res, drive)


def downhole_figure(res, drive=None, title="downhole"):
    """WOB, TOB, depth of cut, bit speed, ROP, bit and hole depth."""
    c = res.channels
    panels = [
        ("WOB [klbf]", [("", from_si(np.asarray(c["wob"]), "klbf"))]),
        ("TOB [kft·lbf]", [("", from_si(np.asarray(c["tob"]), "kft_lbf"))]),
        ("depth of cut [in]", [("", from_si(np.asarray(c["doc"]), "in"))]),
        ("bit speed [rpm]", [("", from_si(np.asarray(c["bit_speed"]), "rpm"))]),
        ("ROP [m/h]", [("", from_si(np.asarray(c["rop"]), "m_per_h"))]),
        ("depth [m MD]", [("bit", np.asarray(c["bit_depth"])),
                          ("hole", np.asarray(c["hole_depth"]))]),
    ]
    return _grid(panels, title, res, drive)


def elements_figure(res, drive=None, title="elements", labels=None):
    """Axial velocity [m/h] and rotary speed [rpm] of every element (top to bottom)."""
    c = res.channels
    v = from_si(np.asarray(c["element_velocity"]), "m_per_h")
    w = from_si(np.asarray(c["element_speed"]), "rpm")
    n = v.shape[1]
    labels = labels or [f"el {i + 1}" for i in range(n)]
    panels = [
        ("axial velocity [m/h, down +]", [(labels[i], v[:, i]) for i in range(n)]
         + [("block", from_si(np.asarray(c["block_velocity"]), "m_per_h"))]),
        ("rotary speed [rpm]", [(labels[i], w[:, i]) for i in range(n)]
         + [("top drive", from_si(np.asarray(c["top_drive_speed"]), "rpm"))]),
    ]
    fig = _grid(panels, title, res, drive)
    for ax in fig.axes:  # the surface reference dashed, so the elements stand out
        ax.lines[n].set_linestyle("--")
        ax.lines[n].set_color("k")
        ax.legend(fontsize=7, loc="best", ncol=min(n + 1, 6))
    return fig


def motor_figure(res, drive=None, title="mud motor"):
    """Pump flow [gpm], motor differential pressure and standpipe pressure [psi], motor torque
    [kft·lbf], and rotor (relative to the stator), stator, bit and top-drive speeds [rpm]; the
    stall flag shades the stalled intervals."""
    c = res.channels
    rpm = lambda k: from_si(np.asarray(c[k]), "rpm")  # noqa: E731
    panels = [
        ("flow [gpm]", [("", from_si(np.asarray(c["flow_rate"]), "gpm"))]),
        ("pressure [psi]", [("motor ΔP", from_si(np.asarray(c["motor_dp"]), "psi")),
                            ("SPP", from_si(np.asarray(c["standpipe_pressure"]), "psi"))]),
        ("motor torque [kft·lbf]", [("", from_si(np.asarray(c["motor_torque"]), "kft_lbf"))]),
        ("speed [rpm]", [("rotor (rel. stator)", rpm("motor_speed")),
                         ("stator", rpm("stator_speed")), ("bit", rpm("bit_speed")),
                         ("top drive", rpm("top_drive_speed"))]),
    ]
    fig = _grid(panels, title, res, drive)
    t = np.asarray(res.ts)
    st = np.asarray(c["motor_stalled"]) > 0.5
    if st.any():
        for ax in fig.axes:
            ax.fill_between(t, 0, 1, where=st, color="r", alpha=0.12,
                            transform=ax.get_xaxis_transform(), label="_stall")
    return fig


def element_labels(string, element_length=None) -> list[str]:
    """'DP 1/3', 'HWDP', ... for the elements of a :class:`jaxdrill.DrillString`."""
    el = string.elements(element_length)
    out = []
    for ci in el.component:
        comp = string.components[ci]
        k = int(np.sum(el.component == ci))
        j = sum(1 for x in out if x[0] == ci) + 1
        out.append((ci, (comp.name or comp.kind) + (f" {j}/{k}" if k > 1 else "")))
    return [s for _, s in out]


def save_standard_plots(res, out_dir, drive=None, name="", labels=None) -> list[Path]:
    """Write surface.png, downhole.png and elements.png (and motor.png when the result has motor
    channels) to ``out_dir``; returns the paths."""
    plt = _plt()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    prefix = f"{name}: " if name else ""
    paths = []
    for fname, fn, title in (("surface.png", surface_figure, "surface channels"),
                             ("downhole.png", downhole_figure, "downhole channels"),
                             ("elements.png", elements_figure, "element speeds")):
        kw = {"labels": labels} if fn is elements_figure else {}
        fig = fn(res, drive, title=prefix + title, **kw)
        p = out_dir / fname
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    if "motor_dp" in res.channels:
        fig = motor_figure(res, drive, title=prefix + "mud motor")
        p = out_dir / "motor.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def twodof_figure(res, title="2-DOF torsional"):
    """A 2-DOF result (:func:`jaxdrill.twodof.simulate_twodof`): bit and top-drive speed [rpm],
    torque on bit and drive torque [kN·m]."""
    c = res.channels
    panels = [
        ("speed [rpm]", [("bit", from_si(np.asarray(c["bit_speed"]), "rpm")),
                         ("top drive", from_si(np.asarray(c["top_drive_speed"]), "rpm"))]),
        ("torque [kN·m]", [("TOB", np.asarray(c["tob"]) / 1e3),
                           ("drive", np.asarray(c["surface_torque"]) / 1e3)]),
    ]
    return _grid(panels, title, res, None)


def save_twodof_plot(res, out_dir, name="") -> list[Path]:
    """Write ``twodof.png`` (:func:`twodof_figure`) to ``out_dir``; returns the paths."""
    plt = _plt()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig = twodof_figure(res, title=(f"{name}: " if name else "") + "2-DOF torsional")
    p = out_dir / "twodof.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return [p]


def hydraulics_figure(parts, profile, pore=None, fracture=None, title="hydraulics"):
    """Standpipe-pressure breakdown (bars, psi) and equivalent density vs TVD (ppg): static,
    circulating and the trip profiles given. ``parts``: list of (label, pressure [Pa]);
    ``profile``: dict with "tvd" [m] and curves label -> equivalent density [kg/m³]."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 5.5), gridspec_kw={"width_ratios": [1, 1]})
    labels = [p[0] for p in parts]
    vals = [float(from_si(p[1], "psi")) for p in parts]
    y = np.arange(len(labels))
    a1.barh(y, vals, color="tab:blue")
    a1.set_yticks(y, labels, fontsize=7)
    a1.invert_yaxis()
    for yi, v in zip(y, vals):
        a1.text(v, yi, f" {v:.0f}", va="center", fontsize=7)
    a1.set_xlabel("pressure [psi]")
    a1.set_title("standpipe pressure", fontsize=9)
    a1.grid(alpha=0.3, axis="x")
    tvd = np.asarray(profile["tvd"])
    for label, rho in profile["curves"].items():
        a2.plot(from_si(np.asarray(rho), "ppg"), tvd, lw=1.2, label=label)
    for lim, name, c in ((pore, "pore", "tab:green"), (fracture, "fracture", "tab:red")):
        if lim is not None:
            a2.axvline(float(from_si(lim, "ppg")), color=c, ls="--", lw=1.0, label=name)
    a2.invert_yaxis()
    a2.set_xlabel("equivalent density [ppg]")
    a2.set_ylabel("TVD [m]")
    a2.grid(alpha=0.3)
    a2.legend(fontsize=7, loc="best")
    a2.set_title("ECD vs depth", fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def surge_swab_figure(speed, curves, ecd_curves=None, pore=None, fracture=None, title="surge"):
    """Surge (+) / swab (−) pressure at the bit [psi] against trip speed [ft/min], and the
    extreme open-hole ECD [ppg] against the pore and fracture limits. ``curves``/``ecd_curves``:
    label -> values [Pa] / [kg/m³] at ``speed`` [m/s]."""
    plt = _plt()
    n = 2 if ecd_curves else 1
    fig, axes = plt.subplots(1, n, figsize=(5.5 * n, 4.5), squeeze=False)
    v = from_si(np.asarray(speed), "ft_per_min")
    ax = axes[0, 0]
    for label, p in curves.items():
        ax.plot(v, from_si(np.asarray(p), "psi"), lw=1.2, label=label)
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("trip speed [ft/min]")
    ax.set_ylabel("pressure change at the bit [psi]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    if ecd_curves:
        ax = axes[0, 1]
        for label, rho in ecd_curves.items():
            ax.plot(v, from_si(np.asarray(rho), "ppg"), lw=1.2, label=label)
        for lim, name, c in ((pore, "pore", "tab:green"), (fracture, "fracture", "tab:red")):
            if lim is not None:
                ax.axhline(float(from_si(lim, "ppg")), color=c, ls="--", lw=1.0, label=name)
        ax.set_xlabel("trip speed [ft/min]")
        ax.set_ylabel("open-hole ECD [ppg]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


# -- torque-and-drag plan (jaxdrill.tnd_plan) -------------------------------------------------
_CASE_COLORS = {"trip_out": "C3", "trip_in": "C0", "rotating_off": "C2", "drilling": "C1",
                "sliding": "C4", "back_reaming": "C5"}


def _nodes(a, k, key_top, key_bit):
    """md and value at the bit and at each element top in the hole (bit upward)."""
    inh = a["in_hole"][k]
    md = np.concatenate([[a["bit_depth"][k]], a["md_top"][k][inh]])
    y = np.concatenate([[a[key_bit][k]], a[key_top][k][inh]])
    return md, y


def _steps(a, k, values):
    """Element-wise constant values as a step line over md (bit upward)."""
    inh = a["in_hole"][k]
    md = np.stack([a["md_bot"][k][inh], a["md_top"][k][inh]], axis=-1).ravel()
    return md, np.repeat(np.asarray(values)[inh], 2)


def tnd_tension_figure(pl, title="effective tension"):
    """Effective tension vs MD for every load case, with the critical sinusoidal and helical
    loads (as compression) and the tension limit."""
    plt = _plt()
    a = pl["along"]
    fig, ax = plt.subplots(figsize=(7.5, 8))
    for k, c in enumerate(pl["cases"]):
        md, y = _nodes(a, k, "tension_top", "bit_tension")
        ax.plot(from_si(y, "klbf"), md, color=_CASE_COLORS.get(c.name), lw=1.4,
                label=c.label or c.name)
    md, fs = _steps(a, 0, a["f_sin"][0])
    ax.plot(-from_si(fs, "klbf"), md, "k--", lw=0.9, label="sinusoidal buckling (−F_sin)")
    md, fh = _steps(a, 0, a["f_hel"][0])
    ax.plot(-from_si(fh, "klbf"), md, "k:", lw=1.2, label="helical buckling (−F_hel)")
    md, tl = _steps(a, 0, pl["limits"]["tension_limit"])
    ax.plot(from_si(tl, "klbf"), md, color="firebrick", ls="-.", lw=1.0,
            label="tension limit 0.9 Y A / DF")
    # the loads set the range; limits and critical loads far beyond them are cut at the frame
    t = from_si(np.where(a["in_hole"], a["tension_top"], np.nan), "klbf")
    tmax, tmin = np.nanmax(t), np.nanmin(t)
    right = max(1.15 * tmax, min(1.05 * np.nanmin(from_si(tl, "klbf")), 4.0 * tmax))
    ax.set_xlim(min(1.3 * tmin, -0.25 * right), right)
    ax.axvline(0.0, color="0.5", lw=0.6)
    ax.invert_yaxis()
    ax.set_xlabel("effective tension [klbf] (compression < 0)")
    ax.set_ylabel("MD [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def tnd_torque_figure(pl, title="torque"):
    """Torque vs MD for the rotating load cases, with the tool-joint make-up torque and the
    tube's torsional yield."""
    plt = _plt()
    a = pl["along"]
    fig, ax = plt.subplots(figsize=(7.5, 8))
    for k, c in enumerate(pl["cases"]):
        if c.rpm == 0 and c.tob == 0:
            continue
        md, y = _nodes(a, k, "torque_top", "bit_torque")
        ax.plot(from_si(y, "kft_lbf"), md, color=_CASE_COLORS.get(c.name), lw=1.4,
                label=c.label or c.name)
    lim = pl["limits"]
    md, mu = _steps(a, 0, lim["makeup"])
    est = " (estimated where not given)" if np.any(lim["makeup_estimated"]) else ""
    ax.plot(from_si(mu, "kft_lbf"), md, color="firebrick", ls="--", lw=1.0,
            label="make-up torque" + est)
    md, qy = _steps(a, 0, lim["torsional_yield"])
    ax.plot(from_si(qy, "kft_lbf"), md, color="k", ls=":", lw=1.0, label="torsional yield")
    ax.invert_yaxis()
    tq = from_si(np.nanmax(np.abs(np.where(a["in_hole"], a["torque_top"], np.nan))), "kft_lbf")
    mu_max = from_si(np.nanmax(mu), "kft_lbf") if np.any(np.isfinite(mu)) else tq
    ax.set_xlim(0.0, max(1.3 * tq, 1.6 * mu_max))  # collars' torsional yield is far off
    ax.set_xlabel("torque [kft·lbf]")
    ax.set_ylabel("MD [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def tnd_broomstick_figure(pl, title="broomsticks"):
    """Hookload and surface torque vs bit depth for every load case and friction factor."""
    plt = _plt()
    sw, d = pl["sweep"], pl["depths"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 7.5), sharey=True)
    styles = ["-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1))]
    for k, c in enumerate(pl["cases"]):
        for i, mu in enumerate(pl["mus"]):
            kw = dict(color=_CASE_COLORS.get(c.name), ls=styles[i % len(styles)], lw=1.1)
            lab = (c.label or c.name) if i == 0 else None
            hl = np.where(sw["hookload"][i, :, k] >= 0, sw["hookload"][i, :, k], np.nan)
            axes[0].plot(from_si(hl, "klbf"), d, label=lab, **kw)  # (< 0: WOB not reachable)
            if c.rpm > 0 or c.tob != 0:
                axes[1].plot(from_si(sw["torque"][i, :, k], "kft_lbf"), d, label=lab, **kw)
    for i, mu in enumerate(pl["mus"]):
        axes[1].plot([], [], color="0.4", ls=styles[i % len(styles)], label=f"μ = {mu:g}")
    axes[0].invert_yaxis()
    axes[0].set_xlabel("hookload [klbf]")
    axes[1].set_xlabel("surface torque [kft·lbf]")
    axes[0].set_ylabel("bit depth [m MD]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def tnd_margin_figure(pl, title="stress and margins"):
    """Left: von Mises stress over the allowable (yield / DF) along the string per load case.
    Right: the smallest margin of overpull along the string vs bit depth (trip out), per
    friction factor."""
    plt = _plt()
    a = pl["along"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 7.5))
    for k, c in enumerate(pl["cases"]):
        md, y = _steps(a, k, a["stress_ratio"][k])
        axes[0].plot(y, md, color=_CASE_COLORS.get(c.name), lw=1.2, label=c.label or c.name)
    axes[0].axvline(1.0, color="firebrick", ls="--", lw=1.0, label="yield / DF")
    axes[0].invert_yaxis()
    axes[0].set_xlabel("von Mises stress / allowable [-]")
    axes[0].set_ylabel("MD [m]")
    names = [c.name for c in pl["cases"]]
    k = names.index("trip_out") if "trip_out" in names else 0
    mop = from_si(pl["sweep"]["mop"][:, :, k], "klbf")
    for i, mu in enumerate(pl["mus"]):
        axes[1].plot(mop[i], pl["depths"], label=f"μ = {mu:g}")
    axes[1].axvline(0.0, color="firebrick", ls="--", lw=1.0)
    if np.all(np.isfinite(mop[:, -1])):  # shallow depths (BHA only) are off to the right
        axes[1].set_xlim(min(0.0, np.nanmin(mop)) - 0.05 * np.nanmax(mop[:, -1]),
                         2.0 * np.nanmax(mop[:, -1]))
    axes[1].invert_yaxis()
    axes[1].set_xlabel(f"margin of overpull, {pl['cases'][k].label or 'trip out'} [klbf]")
    axes[1].set_ylabel("bit depth [m MD]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def tnd_lockup_figure(pl, title="lock-up"):
    """WOB vs surface slack-off while sliding and while rotating, with the maximum WOB."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    for mode, color in (("sliding", "C4"), ("drilling", "C1")):
        if mode not in pl["lockup"]:
            continue
        r = pl["lockup"][mode]
        cur = r["curve"]
        # up to lock-up (the curve runs away beyond it) and to twice the weight available
        top = float(r["lockup_wob"]) if bool(r["lockup_found"]) else np.inf
        ok = (np.isfinite(cur["slackoff"]) & (cur["slackoff"] >= 0) & (cur["wob"] <= top)
              & (cur["slackoff"] <= 2.0 * float(cur["tension_off_bottom"])))
        name = "sliding" if mode == "sliding" else "rotating"
        ax.axvline(from_si(float(cur["tension_off_bottom"]), "klbf"), color=color, ls=":",
                   lw=0.8, label=f"all weight set down ({name})")
        ax.plot(from_si(cur["slackoff"][ok], "klbf"), from_si(cur["wob"][ok], "klbf"),
                color=color, lw=1.5, label=name)
        ax.axhline(from_si(float(r["max_wob"]), "klbf"), color=color, ls="--", lw=0.9,
                   label=f"max WOB {name} {from_si(float(r['max_wob']), 'klbf'):.1f} klbf")
    lim = max(ax.get_xlim()[1], ax.get_ylim()[1])
    ax.plot([0, lim], [0, lim], color="0.6", lw=0.7, ls=":", label="full transfer")
    ax.set_xlim(0, lim)
    ax.set_ylim(0, None)
    ax.set_xlabel("slack-off at surface [klbf]")
    ax.set_ylabel("WOB [klbf]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title + f" (bit at {pl['bit_depth']:.0f} m)", fontsize=10)
    fig.tight_layout()
    return fig


def save_tnd_plan_plots(pl, out_dir, title="") -> list[Path]:
    """Write tension.png, torque.png, broomstick.png, margins.png and lockup.png of a
    :func:`jaxdrill.tnd_plan.plan` to ``out_dir``; returns the paths."""
    plt = _plt()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    prefix = f"{title}: " if title else ""
    paths = []
    for fname, fn, t in (("tension.png", tnd_tension_figure, "effective tension"),
                         ("torque.png", tnd_torque_figure, "torque"),
                         ("broomstick.png", tnd_broomstick_figure, "hookload and torque "
                          "broomsticks"),
                         ("margins.png", tnd_margin_figure, "stress and margin of overpull"),
                         ("lockup.png", tnd_lockup_figure, "WOB transfer and lock-up")):
        fig = fn(pl, title=prefix + t)
        p = out_dir / fname
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


# -- modes and critical speeds (jaxdrill.modes) ---------------------------------------------------
_KIND_STYLE = {"torsional": "-", "axial": "--"}


def modes_depth_figure(table, title="natural frequencies along bit depth"):
    """Frequency [Hz] of each mode against bit depth [m MD] (a :func:`jaxdrill.modes.mode_table`
    DataFrame), torsional and axial side by side; damped modes annotated with their damping."""
    plt = _plt()
    kinds = [k for k in ("torsional", "axial") if k in set(table["kind"])]
    fig, axes = plt.subplots(1, len(kinds), figsize=(5.2 * len(kinds), 4.4), squeeze=False)
    for ax, kind in zip(axes[0], kinds):
        tk = table[table["kind"] == kind]
        for mode, g in tk.groupby("mode"):
            ax.plot(g["frequency_hz"], g["bit_depth_m"], "o-", ms=3, lw=1.0, label=f"mode {mode}")
        ax.invert_yaxis()
        ax.set_xlabel("natural frequency [Hz]")
        ax.set_ylabel("bit depth [m MD]")
        ax.set_title(f"{kind} (top: {tk['top'].iloc[0]}, bit: {tk['bit'].iloc[0]})", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def campbell_figure(mode_set, n_blades=1, rpm_range=(0.0, 250.0), margin=0.1, title="",
                    roller_cone=False):
    """Campbell diagram at one bit depth: natural frequencies (horizontal, solid torsional,
    dashed axial) against surface RPM with the excitation lines f = order x RPM / 60; each
    crossing marked and its band (± ``margin``) shaded."""
    from .modes import campbell

    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5))
    rpm = np.linspace(rpm_range[0], rpm_range[1], 200)
    fmax = 0.0
    for kind, md in mode_set.items():
        for i, f in enumerate(md.frequency_hz):
            ax.axhline(f, ls=_KIND_STYLE[kind], lw=0.8, color=f"C{i}",
                       label=f"{kind} {i + 1}: {f:.3f} Hz")
            fmax = max(fmax, f)
    rows = campbell(mode_set, n_blades, roller_cone)
    orders = sorted({(r["excitation"], r["order"]) for r in rows}, key=lambda x: x[1])
    for name, o in orders:
        ax.plot(rpm, o * rpm / 60.0, color="k", lw=0.8, alpha=0.6)
        x = rpm_range[1] if o * rpm_range[1] / 60.0 < 1.05 * fmax else 60.0 * fmax / o
        ax.text(x, o * x / 60.0, f" {name}", fontsize=7, va="bottom", ha="right")
    for r in rows:
        c = r["critical_rpm"]
        if rpm_range[0] <= c <= rpm_range[1]:
            ax.plot(c, r["frequency_hz"], "o", ms=4, color="r")
            ax.axvspan(c * (1 - margin), c * (1 + margin), color="r", alpha=0.06)
    ax.set_xlim(*rpm_range)
    ax.set_ylim(0, 1.1 * fmax)
    ax.set_xlabel("surface rotary speed [rpm]")
    ax.set_ylabel("frequency [Hz]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, loc="upper left", ncol=2)
    depth = next(iter(mode_set.values())).bit_depth
    ax.set_title((f"{title}: " if title else "") + f"Campbell diagram, bit at {depth:.0f} m",
                 fontsize=10)
    fig.tight_layout()
    return fig


def critical_rpm_figure(bands, rpm_range=(0.0, 250.0), title=""):
    """RPM bands to avoid (shaded) at each bit depth: ``bands`` from
    :func:`jaxdrill.modes.critical_bands`."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 5))
    depths = np.array(sorted(bands))
    dz = np.min(np.diff(depths)) if depths.size > 1 else 100.0
    for d in depths:
        for lo, hi, _ in bands[d]:
            ax.fill_betweenx([d - 0.4 * dz, d + 0.4 * dz], lo, hi, color="r", alpha=0.35, lw=0)
    ax.set_xlim(*rpm_range)
    if depths.size:
        ax.set_ylim(depths.max() + dz, depths.min() - dz)
    ax.set_xlabel("surface rotary speed [rpm]")
    ax.set_ylabel("bit depth [m MD]")
    ax.grid(alpha=0.3)
    ax.set_title((f"{title}: " if title else "") + "critical RPM bands to avoid (red)",
                 fontsize=10)
    fig.tight_layout()
    return fig


def mode_shapes_figure(mode_set, title=""):
    """Mode shapes along the string (element centres, top at 0) for each chain."""
    plt = _plt()
    kinds = list(mode_set)
    fig, axes = plt.subplots(1, len(kinds), figsize=(4.5 * len(kinds), 5), squeeze=False,
                             sharey=True)
    for ax, kind in zip(axes[0], kinds):
        md = mode_set[kind]
        for i in range(md.omega.size):
            ax.plot(md.shapes[i], md.position, lw=1.0,
                    label=f"{i + 1}: {md.frequency_hz[i]:.3f} Hz")
        ax.axvline(0, color="0.5", lw=0.6)
        ax.set_xlabel(f"{kind} mode shape [-]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0][0].invert_yaxis()
    axes[0][0].set_ylabel("distance below the string top [m]")
    depth = next(iter(mode_set.values())).bit_depth
    fig.suptitle((f"{title}: " if title else "") + f"mode shapes, bit at {depth:.0f} m",
                 fontsize=10)
    fig.tight_layout()
    return fig


def save_modes_plots(table, mode_set, bands, n_blades, out_dir, rpm_range=(0.0, 250.0),
                     margin=0.1, title="", roller_cone=False) -> list[Path]:
    """modes_vs_depth.png, campbell.png, critical_rpm.png and mode_shapes.png in ``out_dir``."""
    plt = _plt()
    out_dir = Path(out_dir)
    figs = (("modes_vs_depth.png", modes_depth_figure(table, title or "natural frequencies")),
            ("campbell.png", campbell_figure(mode_set, n_blades, rpm_range, margin, title,
                                             roller_cone)),
            ("critical_rpm.png", critical_rpm_figure(bands, rpm_range, title)),
            ("mode_shapes.png", mode_shapes_figure(mode_set, title)))
    paths = []
    for name, fig in figs:
        p = out_dir / name
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


# -- virtual sensor (jaxdrill.estimate) ---------------------------------------------------------
def estimate_figure(est, title="virtual sensor"):
    """Estimated bit speed [rpm], WOB [klbf], TOB [kft·lbf] and depth of cut [in] with their
    95 % bands (truth in black where known), the stuck probability and the trailing
    severity, measured and predicted surface torque, and the friction scale and process-noise
    inflation (an :class:`jaxdrill.estimate.Estimate`)."""
    plt = _plt()
    t = np.asarray(est.t)
    conv = {"bit_speed": ("bit speed [rpm]", "rpm"), "wob": ("WOB [klbf]", "klbf"),
            "tob": ("TOB [kft·lbf]", "kft_lbf"), "doc": ("depth of cut [in/rev]", "in")}
    fig, axes = plt.subplots(7, 1, figsize=(10, 15), sharex=True)
    for ax, (k, (label, unit)) in zip(axes, conv.items()):
        m = from_si(np.asarray(est.mean[k]), unit)
        lo, hi = (from_si(np.asarray(b), unit) for b in est.band(k))
        ax.fill_between(t, lo, hi, color="C0", alpha=0.25, lw=0, label="95 % band")
        ax.plot(t, m, "C0", lw=1.0, label="estimate")
        if k in est.truth:
            ax.plot(t, from_si(np.asarray(est.truth[k]), unit), "k", lw=0.8, label="truth")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper right", ncol=3)
    ax = axes[4]
    ax.plot(t, est.p_stuck, "C3", lw=0.8, label="P(stuck)")
    ax.plot(t, est.stuck.astype(float), "C3", lw=0.6, ls=":", label="stuck (estimate)")
    if "bit_speed" in est.truth:
        ax.plot(t, (np.abs(est.truth["bit_speed"]) < est.stuck_threshold).astype(float) * 1.05,
                "k", lw=0.6, label="stuck (truth)")
    ax2 = ax.twinx()
    ax2.plot(t, est.severity, "C2", lw=1.0, label="severity")
    ax2.fill_between(t, est.severity_low, est.severity_high, color="C2", alpha=0.15, lw=0)
    ax2.set_ylabel("severity [-]", fontsize=8)
    ax.set_ylabel("stuck", fontsize=8)
    ax.legend(fontsize=7, loc="upper left", ncol=3)
    ax = axes[5]
    ax.plot(t, from_si(np.asarray(est.mean["surface_torque"]), "kft_lbf"), "C0", lw=1.0,
            label="predicted")
    if "surface_torque" in est.measured:
        ax.plot(t, from_si(np.asarray(est.measured["surface_torque"]), "kft_lbf"), "k.",
                ms=1.5, label="measured")
    ax.set_ylabel("surface torque [kft·lbf]", fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax = axes[6]
    f = np.asarray(est.mean["friction_scale"])
    fs = np.asarray(est.std["friction_scale"])
    ax.plot(t, f, "C4", lw=1.0, label="friction scale")
    ax.fill_between(t, f - 1.96 * fs, f + 1.96 * fs, color="C4", alpha=0.2, lw=0)
    ax.set_ylabel("friction scale [-]", fontsize=8)
    ax2 = ax.twinx()
    ax2.semilogy(t, est.inflation, "C1", lw=0.8, label="inflation λ")
    ax2.set_ylabel("inflation λ", fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    ax2.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    import textwrap

    fig.suptitle(title + "\n" + "\n".join(textwrap.wrap(est.message, 150)), fontsize=8)
    fig.tight_layout()
    return fig


# -- stability maps (jaxdrill.stability) ----------------------------------------------------------
def stability_maps_figure(df, title="linear stability vs simulated stick-slip"):
    """Three maps over rpm x WOB (a DataFrame with rpm, wob [N], growth_rate and, where
    present, growth_from_sliding and stuck_from_rest): the linear growth rate σ with its zero
    contour, the growth of a kicked sliding state, and the stuck fraction reached from rest;
    the linear σ = 0 contour is drawn on all three."""
    plt = _plt()
    panels = [("growth_rate", "linear growth rate σ [1/s]", "RdBu_r")]
    if "growth_from_sliding" in df:
        panels.append(("growth_from_sliding", "kicked sliding state: log10(end amplitude / "
                       "kick)", "RdBu_r"))
    if "stuck_from_rest" in df:
        panels.append(("stuck_from_rest", "from rest: stuck fraction of the bit", "viridis"))
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.4), squeeze=False)
    sig = df.pivot_table(index="wob", columns="rpm", values="growth_rate")
    xs, ys = sig.columns.to_numpy(), sig.index.to_numpy() / 1e3
    for ax, (col, label, cmap) in zip(axes[0], panels):
        tab = df.pivot_table(index="wob", columns="rpm", values=col).to_numpy()
        if col == "growth_from_sliding":
            tab = np.log10(np.maximum(tab, 1e-6))
        if cmap == "RdBu_r":  # signed, spanning decades: symmetric log scale around 0
            from matplotlib.colors import SymLogNorm

            v = float(np.nanmax(np.abs(tab)))
            kw = dict(norm=SymLogNorm(linthresh=max(1e-3 * v, 1e-4), vmin=-v, vmax=v))
        else:
            kw = {}
        m = ax.pcolormesh(xs, ys, tab, shading="nearest", cmap=cmap, **kw)
        fig.colorbar(m, ax=ax, label=label)
        if len(xs) > 1 and len(ys) > 1:
            ax.contour(xs, ys, sig.to_numpy(), levels=[0.0], colors="k", linewidths=1.5)
        ax.set_xlabel("surface rotary speed [rpm]")
        ax.set_ylabel("WOB [kN]")
        ax.set_title(label.split(":")[0], fontsize=9)
    fig.suptitle(title + " (black: linear σ = 0)", fontsize=10)
    fig.tight_layout()
    return fig


# -- sweeps (jaxdrill.sweep, jaxdrill.scenario_sweep) -----------------------------------------
def sweep_figure(df, fields, metric, title="", grid=True):
    """One metric of a sweep table: a heat map over the first two swept fields (mean over any
    others, :func:`jaxdrill.sweep.heatmap`) for a grid, a scatter coloured by the metric for a
    Latin hypercube, a line for one field. Failed rows (``ok`` False) are left out (blank)."""
    plt = _plt()
    d = df[df["ok"].astype(bool)] if "ok" in df else df
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    if len(fields) == 1:
        g = d.groupby(fields[0])[metric].mean()
        ax.plot(g.index, g.to_numpy(), "o-")
        ax.set_xlabel(fields[0])
        ax.set_ylabel(metric)
    elif grid:
        from .sweep import heatmap

        heatmap(d, fields[0], fields[1], metric, ax=ax)
    else:
        sc = ax.scatter(d[fields[0]], d[fields[1]], c=d[metric], cmap="viridis", s=30)
        ax.set_xlabel(fields[0])
        ax.set_ylabel(fields[1])
        fig.colorbar(sc, ax=ax, label=metric)
    n_bad = len(df) - len(d)
    ax.set_title(title or metric + (f" ({n_bad} failed runs blank)" if n_bad else ""))
    fig.tight_layout()
    return fig


def sweep_figures(df, fields, metrics, out_dir, grid=True) -> list[Path]:
    """Write ``heatmap_<metric>.png`` for each metric column (:func:`sweep_figure`)."""
    plt = _plt()
    out_dir = Path(out_dir)
    out = []
    for m in metrics:
        if m not in df or not np.any(np.isfinite(df[m].to_numpy(dtype=float))):
            continue
        fig = sweep_figure(df, fields, m, grid=grid)
        p = out_dir / f"heatmap_{m}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        out.append(p)
    return out
