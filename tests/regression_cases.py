"""Cases of the regression check against stored channels (tests/test_regression.py).

Every bundled lumped-string scenario (datasets/scenarios, full duration) and cases the scenarios
do not cover: surface control (PI top drive with an autodriller in WOB mode, a SoftTorque top
drive), rock-surface transport cells (equal and unequal blades) and a drive from a log. Only the
public API is used, so the same cases run on every version: the stored references were made with
the code before the issue-16 restructuring (commit f46ffcb), by
``python tests/data/make_regression_reference.py``. They were made by the first-order scheme,
so every case passes ``solver=FIRST_ORDER`` (this is the first-order regression; the default
second-order step is tested against scipy Radau in tests/test_solver.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import jaxdrill as jd
from jaxdrill import control as C
from jaxdrill.examples import hebron_like
from jaxdrill.scenario import load_scenario
from jaxdrill.units import to_si as si

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted(p for p in (ROOT / "datasets" / "scenarios").glob("*.toml")
                   if not p.name.startswith("twodof_"))
SAVE_EVERY = 0.5  # [s] output interval of every case
FIRST_ORDER = jd.SemiImplicit(order=1)


def _scenario(path):
    def run():
        sc = load_scenario(path)
        o = sc.run
        return jd.simulate(sc.model, sc.drive, o.duration, dt=o.dt, save_every=SAVE_EVERY,
                           hole_depth=o.hole_depth, wob0=o.wob0, solver=FIRST_ORDER)
    return run


def _drilling_drive():
    return jd.drive_from_phases([
        jd.Phase("drill", 40.0, si(27, "m_per_h"), si(120, "rpm"), ramp=10.0),
        jd.Phase("stop_axial", 10.0, 0.0, si(120, "rpm"))])


def control_pi_autodriller():
    model = hebron_like()
    ctl = C.Control(top_drive=C.plain_pi(), autodriller=C.Autodriller(
        ((0.0, "rop"), (25.0, "wob")), wob_set=si(10.0, "klbf")))
    return jd.simulate(model, _drilling_drive(), 50.0, save_every=SAVE_EVERY, control=ctl,
                       solver=FIRST_ORDER)


def control_soft_torque():
    model = hebron_like()
    ctl = C.Control(top_drive=C.soft_torque(model))
    return jd.simulate(model, _drilling_drive(), 50.0, save_every=SAVE_EVERY, control=ctl,
                       solver=FIRST_ORDER)


def surface_cells():
    model = hebron_like(surface_cells=6)
    return jd.simulate(model, _drilling_drive(), 50.0, save_every=SAVE_EVERY,
                       solver=FIRST_ORDER)


def unequal_blades():
    from jaxdrill.examples import hebron_string, hebron_well
    string = hebron_string()
    string = jd.DrillString(string.components, jd.Bit(string.bit.diameter, blades=3))
    model = jd.build_model(string, hebron_well(), ccs=si(20.0, "ksi"), surface_cells=24,
                           blade_angles=np.radians([0.0, 110.0, 240.0]))
    return jd.simulate(model, _drilling_drive(), 50.0, save_every=SAVE_EVERY,
                       solver=FIRST_ORDER)


def drive_log():
    t = np.linspace(0.0, 30.0, 61)
    rpm = 80.0 + 40.0 * np.clip(t / 10.0, 0.0, 1.0) + 5.0 * np.sin(t)
    v = np.where(t > 5.0, si(20, "m_per_h"), 0.0)
    drive = jd.drive_from_log(t, si(rpm, "rpm"), block_velocity=v)
    return jd.simulate(hebron_like(), drive, 30.0, save_every=SAVE_EVERY,
                       solver=FIRST_ORDER)


CASES = {p.stem: _scenario(p) for p in SCENARIOS}
CASES.update(control_pi_autodriller=control_pi_autodriller,
             control_soft_torque=control_soft_torque, surface_cells=surface_cells,
             unequal_blades=unequal_blades, drive_log=drive_log)
