"""Operating-point optimisation on the 5-element Hebron-like model (``examples.hebron_like``):
choose top-drive RPM and ROP set-point (block velocity) to maximise ROP subject to a stick-slip
severity limit and a peak surface-torque limit; gradient (augmented Lagrangian + Adam, forward
mode through ``jaxdrill.simulate``) vs the best feasible point of a coarse grid (jaxdrill.sweep).

python experiments/optimise/run_hebron.py [--grid-only]   -> table; figures/opt_map_hebron.png

Model: hebron_like() with the velocity-weakening string friction of benchmarks/core.py but a
smaller static-kinetic gap (open hole 0.25/0.20, cased 0.20/0.16, Stribeck 0.3 m/s, borehole
damping 1000 N s/m, Rayleigh 1e-3), so that stick-slip fades with RPM. 40 s per run (10 s ramp),
metrics on t >= 20 s, dt 5 ms.
"""

import os
import sys
import time

import matplotlib

matplotlib.use("Agg")
import diffrax  # noqa: E402
import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxdrill as jd  # noqa: E402
from jaxdrill import metrics as mt  # noqa: E402
from jaxdrill import optimise as jo  # noqa: E402
from jaxdrill.examples import hebron_like  # noqa: E402
from jaxdrill.sweep import grid_design, heatmap, sweep  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
T1, T_WIN, SAVE, DT = 40.0, 20.0, 0.1, 5e-3
SEV, TQ = 0.5, 21.0e3  # severity limit [-], peak surface torque limit [N m]
BOUNDS = {"rpm": (60.0, 200.0), "rop": (5.0, 40.0)}  # [rpm], [m/h] (equipment box)
FRICTION = dict(mu_s_open=0.25, mu_k_open=0.20, mu_s_cased=0.20, mu_k_cased=0.16,
                v_stribeck=0.3, c_bh_total=1000.0, rayleigh_beta=1e-3)

MODEL, Y0 = jd.place(hebron_like(**FRICTION))
D0 = jd.drive_from_phases([jd.Phase("drill", 1e4, 1.0, 1.0, ramp=10.0)])
TS = jnp.linspace(0.0, T1, int(round(T1 / SAVE)) + 1)
N0 = int(round(T_WIN / SAVE))


def fn(row, severity_width=0.5, torque_width=100.0):
    """(rpm [rpm], rop [m/h]) -> mean ROP [m/h], severities, peak surface torque [N m]."""
    d = eqx.tree_at(lambda d: (d.block_velocity.value, d.rotary_speed.value), D0,
                    (D0.block_velocity.value * row["rop"] / 3600.0,
                     D0.rotary_speed.value * row["rpm"] * 2 * jnp.pi / 60.0))
    r = jd.simulate(MODEL, d, T1, dt=DT, y0=Y0, ts=TS, throw=False,
                    adjoint=diffrax.ForwardMode())
    w = r.channels["bit_speed"][N0:]
    tq = r.channels["surface_torque"][N0:]
    return {
        "rop_mean": mt.mean_rop(r.channels["rop"][N0:]) * 3600.0,
        "smooth_severity": mt.smooth_severity(w, severity_width),
        "severity": mt.severity(w),
        "stuck_fraction": mt.stuck_fraction(w),
        "max_torque_soft": torque_width * jax.scipy.special.logsumexp(tq / torque_width),
        "max_torque": jnp.max(tq),
        "ok": (r.result._value == 0).astype(float),
    }


def main():
    rpm, rop = np.linspace(60, 200, 15), np.linspace(5, 40, 15)  # 10 rpm x 2.5 m/h
    t0 = time.time()
    df = sweep(fn, grid_design(rpm=rpm, rop=rop), chunk_size=225,
               out_path=os.path.join(HERE, "out", "grid_hebron"), progress=False)
    t_grid = time.time() - t0
    lim = {"severity": SEV, "max_torque": TQ}
    best = jo.best_feasible(df, "rop_mean", lim)
    print(f"grid: {len(df)} runs in {t_grid:.1f} s; severity {df.severity.min():.2f}.."
          f"{df.severity.max():.2f}, max torque {df.max_torque.min() / 1e3:.1f}.."
          f"{df.max_torque.max() / 1e3:.1f} kN m; {int((df.ok < 0.5).sum())} failed")
    if best is None or "--grid-only" in sys.argv:
        print("best feasible:", None if best is None else best.to_dict())
        return
    print("| method | start (RPM, m/h) | RPM | ROP set-point [m/h] | mean ROP [m/h] | "
          "severity | stuck fraction | max surface torque [kN m] | evaluations, wall |")
    print("|---|---|---|---|---|---|---|---|---|")
    print(f"| grid best feasible ({len(df)} runs, {t_grid:.0f} s) | - | {best.rpm:.0f} | "
          f"{best.rop:.1f} | {best.rop_mean:.2f} | {best.severity:.3f} | "
          f"{best.stuck_fraction:.2f} | {best.max_torque / 1e3:.3f} | - |")
    runs = []
    for start in ((170.0, 10.0), (120.0, 10.0)):
        t0 = time.time()
        res = jo.optimise_operating_point(fn, BOUNDS, {"rpm": start[0], "rop": start[1]},
                                          "rop_mean",
                                          {"smooth_severity": SEV, "max_torque_soft": TQ},
                                          objective_scale=float(best.rop_mean), outer=5,
                                          inner=20)
        t_opt = time.time() - t0
        x, m = res["x"], res["metrics"]
        print(f"| augmented Lagrangian | {start[0]:.0f}, {start[1]:.0f} | {x['rpm']:.1f} | "
              f"{x['rop']:.2f} | {m['rop_mean']:.2f} | {m['severity']:.3f} | "
              f"{m['stuck_fraction']:.2f} | {m['max_torque'] / 1e3:.3f} | "
              f"{len(res['history'])}, {t_opt:.0f} s |", flush=True)
        print("  multipliers:", res["multipliers"], flush=True)
        runs.append(res)
    res = runs[0]
    x = res["x"]
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.5))
    heatmap(df, "rpm", "rop", "severity", ax=axs[0], contour=SEV)
    heatmap(df, "rpm", "rop", "max_torque", ax=axs[1], contour=TQ)
    for ax in axs:
        for r, c in zip(runs, ("r", "m")):
            path = np.array([h[0] for h in r["history"]])
            ax.plot(path[:, 0], path[:, 1], c + ".-", lw=0.8, ms=2, label="optimiser path")
        ax.plot(best.rpm, best.rop, "ws", ms=8, label="grid best")
        ax.plot(x["rpm"], x["rop"], "r*", ms=12, label="optimum")
    axs[0].legend(fontsize=7)
    fig.tight_layout()
    os.makedirs(os.path.join(HERE, "figures"), exist_ok=True)
    fig.savefig(os.path.join(HERE, "figures", "opt_map_hebron.png"), dpi=110)


if __name__ == "__main__":
    main()
