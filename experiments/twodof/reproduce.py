"""Reproductions of seeds 002-004 with jaxdrill.twodof (figures in experiments/twodof/figures).

Usage: python experiments/twodof/reproduce.py [004|002|003|all]
Prints markdown tables (copied into experiments/twodof/RESULTS.md). A run counts as stick-slip
when the bit is stuck (|ω_b| < 0.1 rad/s) for some of the steady window (second half of the run).
"""

from __future__ import annotations

import os
import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from jaxdrill import metrics as mt  # noqa: E402
from jaxdrill.twodof import TwoDOFDrive, load_twodof_scenario, simulate_twodof  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
SC = os.path.join(HERE, "..", "..", "datasets", "scenarios")
FIG = os.path.join(HERE, "figures")
os.makedirs(FIG, exist_ok=True)


def batch_run(params, mode, t1, dt, set_name, save_every=0.05):
    """jit(vmap) over a batch of params (leading axis) and drive set-points ``set_name``."""
    def one(p, s):
        d = TwoDOFDrive(mode=mode, **{set_name: s})
        r = simulate_twodof(p, d, t1, dt=dt, save_every=save_every, throw=False)
        return r.ts, r.channels, r.result._value

    return jax.jit(jax.vmap(one))


def summarise(ts, w, t_from):
    sl = mt.window(np.asarray(ts), t_from)
    w = np.asarray(w)[sl]
    return dict(severity=float(mt.severity(w)), stuck=float(mt.stuck_fraction(w, 0.1)),
                peak=float(w.max()), period=float(mt.period(np.asarray(ts)[sl], w)),
                mean=float(w.mean()))


def _stack(p, n, **over):
    """Batch of ``n`` copies of params ``p`` with fields in ``over`` set per member."""
    b = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), p)
    for k, v in over.items():
        b = eqx.tree_at(lambda q, k=k: getattr(q, k), b, jnp.asarray(v, dtype=float))
    return b


def seed004():
    s = load_twodof_scenario(os.path.join(SC, "twodof_004_rocks.toml"))
    rocks = s.meta["rocks"]
    names = list(rocks)
    t1, dt = 100.0, s.dt
    out = {}
    studies = [("speed", "omega", s.meta["cases"]["top_drive_speed"], {}),
               ("torque", "torque", s.meta["cases"]["top_drive_torque"], {}),
               ("speed", "omega", [10.0], {"wob": s.meta["cases"]["wob"]})]
    for mode, set_name, values, extra in studies:
        rows = [(r, v, wb) for wb in extra.get("wob", [float(s.params.wob)])
                for v in values for r in names]
        n = len(rows)
        p = _stack(s.params, n, mu_s=[rocks[r][0] for r, _, _ in rows],
                   mu_c=[rocks[r][1] for r, _, _ in rows], wob=[w for _, _, w in rows])
        f = batch_run(p, mode, t1, dt, set_name)
        t0 = time.time()
        ts, ch, code = f(p, jnp.asarray([v for _, v, _ in rows]))
        jax.block_until_ready(ch)
        print(f"[{mode} {set_name}{' x wob' if extra else ''}] {n} runs in "
              f"{time.time() - t0:.1f} s (incl. compile)")
        key = "wob" if extra else set_name
        res = []
        for i, (r, v, wb) in enumerate(rows):
            m = summarise(ts[i], ch["bit_speed"][i], 50.0)
            m.update(rock=r, value=wb if extra else v, ok=int(code[i]) == 0)
            res.append(m)
        out[key] = (rows, res, ts, ch)
        vals = extra.get("wob", values)
        print("\n| rock | " + " | ".join(f"{key}={v:g}" for v in vals) + " |")
        print("|---" * (len(vals) + 1) + "|")
        for r in names:
            cells = []
            for v in vals:
                m = next(x for x in res if x["rock"] == r and x["value"] == v)
                tag = _tag(m)
                cells.append(f"{tag} sev {m['severity']:.2f}, peak {m['peak']:.2f}")
            print(f"| {r} | " + " | ".join(cells) + " |")
        fig, axs = plt.subplots(1, len(vals), figsize=(5 * len(vals), 3.6), squeeze=False)
        for j, v in enumerate(vals):
            for i, (r, vv, wb) in enumerate(rows):
                if (wb if extra else vv) == v:
                    axs[0, j].plot(ts[i], ch["bit_speed"][i], lw=0.8, label=r)
            axs[0, j].set_title(f"seed 004, {mode}: {key} = {v:g}")
            axs[0, j].set_xlabel("t [s]")
            axs[0, j].set_ylabel("bit speed [rad/s]")
        axs[0, 0].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(os.path.join(FIG, f"seed004_{key}.png"), dpi=110)
        plt.close(fig)
    return out


def _tag(m):
    if m["mean"] < 0.1:
        return "stall"
    return "**SS**" if m["stuck"] > 0 else "no"


def _sweep_002(params, rows, y0_fn, t1, dt, name, out_dir):
    """A resumable jaxdrill.sweep over design ``rows`` for the seed 002 (coupled) model."""
    from jaxdrill.sweep import sweep

    def fn(row):
        p = eqx.tree_at(lambda q: (q.wob, q.J_t, q.k_m, q.c_m, q.k, q.c, q.c_t), params,
                        (row["wob"], row.get("J_t", params.J_t), row.get("k_m", params.k_m),
                         row.get("c_m", params.c_m), row.get("k", params.k),
                         row.get("c", params.c), row.get("c_t", params.c_t)))
        d = TwoDOFDrive(mode="coupled", omega=row["omega"])
        r = simulate_twodof(p, d, t1, dt=dt, save_every=0.05, y0=y0_fn(p, d), throw=False)
        n0 = int(round(t1 / 2 / 0.05))
        out = mt.stick_slip_metrics(r.ts[n0:], r.channels["bit_speed"][n0:])
        out["ok"] = (r.result._value == 0).astype(float)
        return out

    return sweep(fn, rows, chunk_size=64, out_path=os.path.join(out_dir, name),
                 progress=False)


def _rest(p, d):
    return None


def _steady(p, d):
    """Steady rotation at the set speed (seed 002 A4: SS_K421_InitialCondition)."""
    from jaxdrill.twodof import bit_friction

    om = d.omega
    tb = p.c_b * om + bit_friction(p, om)
    return jnp.stack([(tb + p.c_t * om) / p.k_m, om, tb / p.k, om, 0.0 * om])


def seed002(out_dir=os.path.join(HERE, "..", "sweeps", "out")):
    from jaxdrill.sweep import grid_design, heatmap

    s = load_twodof_scenario(os.path.join(SC, "twodof_002_benchmark.toml"))
    c = s.meta["cases"]
    rpm = np.asarray(c["rpm"])  # already rad/s (key rpm__rpm)
    t0 = time.time()
    a = _sweep_002(s.params, grid_design(wob=c["wob"], omega=rpm), _rest, 100.0, s.dt,
                   "seed002_wob_rpm", out_dir)
    b = _sweep_002(s.params, grid_design(wob=c["wob"], J_t=c["J_d"],
                                         omega=[float(s.drive.omega)]),
                   _rest, 100.0, s.dt, "seed002_wob_jd", out_dir)
    print(f"seed 002 benchmark sweeps: {len(a) + len(b)} runs in {time.time() - t0:.1f} s")
    for df, col, lab, fac in ((a, "omega", "RPM", 60 / (2 * np.pi)), (b, "J_t", "Jd", 1.0)):
        print(f"\n| {lab} \\ WOB [kN] | " + " | ".join(f"{w / 1e3:g}" for w in c["wob"]) + " |")
        print("|---" * (len(c["wob"]) + 1) + "|")
        for v in sorted(set(df[col])):
            sub = df[df[col] == v].sort_values("wob")
            cells = ["SS" if st > 0 else "." for st in sub.stuck_fraction]
            print(f"| {v * fac:g} | " + " | ".join(cells) + " |")
        df = df.assign(**{lab: df[col] * fac, "WOB_kN": df.wob / 1e3})
        ax = heatmap(df, "WOB_kN", lab, "severity", contour=1.0)
        ax.set_title(f"seed 002 benchmark: severity over WOB and {lab}")
        ax.figure.savefig(os.path.join(FIG, f"seed002_wob_{lab.lower()}.png"), dpi=110)
        plt.close(ax.figure)
    # K421 case study, Tables 4.9-4.11: pipe length x WOB, from steady rotation at 50 rpm
    k = load_twodof_scenario(os.path.join(SC, "twodof_002_k421.toml"))
    st = k.meta["steel"]
    print("\n| section | pipe length [m] | onset WOB paper [kN] | onset WOB jaxdrill [kN] |")
    print("|---|---|---|---|")
    for name, g in k.meta["sections"].items():
        ip = np.pi / 32 * (g["Dpo"] ** 4 - g["Dpi"] ** 4)
        ib = np.pi / 32 * (g["Dbo"] ** 4 - g["Dbi"] ** 4)
        lp = np.asarray(g["pipe_lengths"])
        jd = st["rho"] * lp * ip  # A4 code
        kd = 2 * st["G"] * ip / lp  # A4 code (its factor 2 reproduces Table 4.6)
        cd = 2 * 1e-4 * np.sqrt(jd * kd)
        cd1 = 2 * np.pi / (g["Dbit"] / 2 - g["Dpo"] / 2) * st["mu_mud"] * (g["Dpo"] / 2) ** 3 * lp
        jb = st["rho"] * g["Lb"] * ib
        cb1 = (2 * np.pi / (g["Dbit"] / 2 - g["Dbo"] / 2) * st["mu_mud"] * (g["Dbo"] / 2) ** 3
               * g["Lb"] + np.pi * st["mu_mud"] * g["Dbo"] ** 2 * (g["Dbo"] - 0.003)
               / (2 * (g["Dbit"] - g["Dbo"])) + np.pi * st["mu_mud"] / (32 * 0.003)
               * g["Dbo"] ** 2)
        p = eqx.tree_at(lambda q: (q.J_b, q.c_b, q.R_b), k.params,
                        (jnp.asarray(jb), jnp.asarray(cb1), jnp.asarray(g["Dbit"] / 2)))
        wobs = np.arange(10e3, 100.1e3, 10e3)
        rows = {"wob": [], "J_t": [], "k_m": [], "c_m": [], "k": [], "c": [], "c_t": [],
                "omega": []}
        for i in range(len(lp)):
            for w in wobs:
                for key, val in (("wob", w), ("J_t", jd[i]), ("k_m", kd[i]), ("c_m", cd[i]),
                                 ("k", kd[i]), ("c", cd[i]), ("c_t", cd1[i]),
                                 ("omega", float(k.drive.omega))):
                    rows[key].append(val)
        df = _sweep_002(p, rows, _steady, 100.0, k.dt, f"seed002_k421_{name}", out_dir)
        for i, L in enumerate(lp):
            sub = df[np.isclose(df.J_t, jd[i])].sort_values("wob")
            ss = sub[sub.stuck_fraction > 0]
            onset = f"{ss.wob.min() / 1e3:g}" if len(ss) else "none <= 100"
            paper = g["onset_wob"][i]
            ptxt = f"{paper / 1e3:g}" if paper > 0 else "none"
            print(f"| {name} | {L:g} | {ptxt} | {onset} |")


def seed003():
    s = load_twodof_scenario(os.path.join(SC, "twodof_003_dcmotor.toml"))
    cases = s.meta["cases"]
    names = list(cases)
    g0 = 9.80665
    p = _stack(s.params, len(names), wob=[cases[n][1] * 1e3 * g0 for n in names],
               c_b=[cases[n][2] for n in names])
    f = batch_run(p, "dc", s.t1, s.dt, "voltage")
    ts, ch, code = f(p, jnp.asarray([cases[n][0] for n in names]))
    rpm = 60 / (2 * np.pi)
    print("\n| case | v [V] | WOB [t] | C_b | top drive steady [rpm] | bit min-max after 30 s "
          "[rpm] | stick-slip |")
    print("|---|---|---|---|---|---|---|")
    fig, axs = plt.subplots(1, len(names), figsize=(4 * len(names), 3.4))
    for i, n in enumerate(names):
        m = summarise(ts[i], ch["bit_speed"][i], 30.0)
        wt = float(ch["top_drive_speed"][i][-1]) * rpm
        sl = mt.window(np.asarray(ts[i]), 30.0)
        wb = np.asarray(ch["bit_speed"][i])[sl] * rpm
        print(f"| {n} | {cases[n][0]:g} | {cases[n][1]:g} | {cases[n][2]:g} | {wt:.1f} | "
              f"{wb.min():.1f}-{wb.max():.1f} | {_tag(m)} |")
        axs[i].plot(ts[i], ch["top_drive_speed"][i] * rpm, label="top drive")
        axs[i].plot(ts[i], ch["bit_speed"][i] * rpm, label="bit")
        axs[i].set_title(f"seed 003 {n}: {cases[n][0]:g} V, {cases[n][1]:g} t", fontsize=9)
        axs[i].set_xlabel("t [s]")
    axs[0].set_ylabel("speed [rpm]")
    axs[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(FIG, "seed003_cases.png"), dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    which = sys.argv[1] if len(sys.argv) > 1 else "all"
    if which in ("004", "all"):
        seed004()
    if which in ("002", "all"):
        seed002()
    if which in ("003", "all"):
        seed003()
