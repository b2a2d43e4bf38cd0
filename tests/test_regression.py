"""Outputs of every bundled scenario and of the cases they do not cover (surface control,
transport cells, unequal blades, a drive log) against stored channels made by the code before
the issue-16 restructuring (commit f46ffcb; tests/regression_cases.py says how). The
restructuring moved the physics, not the numbers.

Measured on the development machine: the cases without a mud motor are bitwise identical; the
motor cases differ by 1e-16 to 1e-12 per step in the motor path (compiled code of the same
operations fused differently), which the dynamics amplify to at most 4e-7 of a channel's
largest magnitude; in corral_canyon_..._c the stalled motor after the slide-to-rotate switch
amplifies it further from 380 s on, so that case is compared up to 380 s. The tolerance,
1e-6 of each channel's largest magnitude, is far below any change of the physics (a changed
coefficient or force moves these channels by 1e-4 or more) and above compile-level roundoff.

The fast tier runs one case (a prescribed drive); the rest, with the mud motor and the
controlled top drive, are marked slow (test_motor.py and test_control.py check those paths
against their own references in the fast tier)."""

from pathlib import Path

import numpy as np
import pytest
from regression_cases import CASES  # tests/ is on sys.path (pytest prepend import mode)

DATA = Path(__file__).resolve().parent / "data" / "regression"
FAST = {"hebron_12in_drill_trip"}
UNTIL = {"corral_canyon_7875in_motor_c_slide_rotate": 380.0}  # [s]
RTOL = 1e-6
# Newton-tolerance-level changes of the residual's floating-point operations (the fluid-drag
# and seed-parity terms added to the force balance, zero in these cases) start at ~1e-10 and
# grow through the unequal-blade stick-slip to 4.6e-6 in bit speed by t = 40 s (1.8e-7 at
# 30 s)
# The stalled motor amplifies where Newton starts (the extrapolated start of 2026-12-18, same
# root to its tolerance) to 1.2e-6 in element velocity; two solves at rtol 1e-9 (old and new
# start) differ from the stored channels by 0.8e-6 and 1.5e-6 there, so 1e-6 is below this
# case's own sensitivity
CASE_RTOL = {"unequal_blades": 1e-4,  # measured: bit_speed 4.6e-6, bit_velocity 1.9e-5 (4.0e-5
             # element_velocity with the extrapolated start)
             "corral_canyon_7875in_motor_stall": 1e-5}  # measured: element_velocity 1.22e-6
ATOL_SCALE = 1e-6  # channels that are zero to roundoff (doc without rotation, 7e-15 m)

def _params():
    for name in CASES:
        marks = () if name in FAST else (pytest.mark.slow,)
        yield pytest.param(name, marks=marks, id=name)


@pytest.mark.parametrize("name", list(_params()))
def test_channels_equal_the_stored_reference(name):
    ref = np.load(DATA / f"{name}.npz", allow_pickle=False)
    res = CASES[name]()
    stored = set(ref.files) - {"ts"}
    # every stored channel is still there (channels added since, e.g. element_normal_force, are
    # not in the references and not compared)
    assert stored <= set(res.channels), stored - set(res.channels)
    ts = ref["ts"]
    np.testing.assert_array_equal(np.asarray(res.ts), ts)
    keep = ts <= UNTIL.get(name, np.inf)
    for k in sorted(stored):
        a, b = np.asarray(res.channels[k])[keep], ref[k][keep]
        scale = max(float(np.max(np.abs(b))), ATOL_SCALE)
        err = float(np.max(np.abs(a - b))) / scale
        assert err <= CASE_RTOL.get(name, RTOL), (
            f"{name}.{k}: max deviation {err:.2e} of max(|ref|, {ATOL_SCALE:g}) = {scale:.4g}")
