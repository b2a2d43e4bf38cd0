"""Plain PI vs SoftTorque-rule vs gradient-tuned SoftTorque top-drive control (issue 7).

Two scenarios (both drilling, prescribed ROP, top drive dynamic with J = 1000 kg m²):
- ``hebron``: the seed 000 Hebron-like model (5 elements), 120 rpm, 20 m/h.
- ``prone``: the same string at 60 rpm with a strong Stribeck drop in open hole
  (μ_s 0.45, μ_k 0.20): stick-slip prone.
Loss: the mean over both of the smooth stick-slip severity of the bit speed after 15 s.
Tuned: scale factors (log) on the SoftTorque K_p and K_i, Adam, reverse-mode gradients
through ``simulate``. Run: ``python experiments/control/study.py`` (writes results.json).
"""

import json
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

import jaxdrill as jd
from jaxdrill import control as C
from jaxdrill import metrics
from jaxdrill.examples import hebron_like
from jaxdrill.units import to_si as si

T1, T_WIN, J_TD = 40.0, 15.0, 1000.0
WIN = slice(int(round(T_WIN / 0.05)), None)
STEPS = int(sys.argv[1]) if len(sys.argv) > 1 else 8


def case(rpm, **kw):
    m, y0 = jd.place(hebron_like(**kw), hole_depth=2600.0, wob=50e3)
    drive = jd.drive_from_phases([jd.Phase("drill", T1, si(20.0, "m_per_h"), si(rpm, "rpm"),
                                           ramp=5.0)])
    return m, y0, drive


CASES = {"hebron": case(120.0), "prone": case(60.0, mu_s_open=0.45, mu_k_open=0.20)}


def run(name, td):
    m, y0, drive = CASES[name]
    return jd.simulate(m, drive, T1, save_every=0.05, y0=y0, control=C.Control(top_drive=td))


def report(name, td):
    r = run(name, td)
    w = WIN
    bs = r.bit_speed[w]
    return {"severity": float(metrics.severity(bs)),
            "stuck_fraction": float(metrics.stuck_fraction(bs)),
            "rop_m_per_h": float(jnp.mean(r.rop[w])) * 3600.0,
            "max_motor_torque_kNm": float(jnp.max(r.top_drive_torque)) / 1e3}


m0 = CASES["hebron"][0]
base = C.soft_torque(m0, J_TD)
plain = C.plain_pi(J_TD, bandwidth=5.0)


def tuned(p):
    return C.TopDrive(inertia=J_TD, kp=base.kp * jnp.exp(p[0]), ki=base.ki * jnp.exp(p[1]))


def loss(p):
    tot = 0.0
    for name in CASES:
        r = run(name, tuned(p))
        tot = tot + metrics.smooth_severity(r.bit_speed[WIN])
    return tot / len(CASES)


out = {"omega0_rad_s": C.first_torsional_mode(m0), "zeta_Nms": C.pipe_impedance(m0),
       "plain_pi": {"kp": float(plain.kp), "ki": float(plain.ki)},
       "soft_torque_rule": {"kp": float(base.kp), "ki": float(base.ki)}}
vg = jax.jit(jax.value_and_grad(loss))
p = jnp.zeros(2)
opt = optax.adam(0.3)
st = opt.init(p)
hist = []
for k in range(STEPS):
    t = time.time()
    val, g = vg(p)
    hist.append({"step": k, "loss": float(val), "log_scales": np.asarray(p).tolist(),
                 "grad": np.asarray(g).tolist(), "s": time.time() - t})
    print(hist[-1], flush=True)
    upd, st = opt.update(g, st)
    p = optax.apply_updates(p, upd)
best = min(hist, key=lambda h: h["loss"])
pb = jnp.asarray(best["log_scales"])
out["history"] = hist
out["tuned"] = {"kp": float(tuned(pb).kp), "ki": float(tuned(pb).ki), "loss": best["loss"]}
out["results"] = {name: {"plain_pi": report(name, plain), "soft_torque_rule": report(name, base),
                         "tuned": report(name, tuned(pb))} for name in CASES}
print(json.dumps(out["results"], indent=1))
with open("experiments/control/results.json", "w") as f:
    json.dump(out, f, indent=1)
