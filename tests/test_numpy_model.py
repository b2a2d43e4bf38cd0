"""The numpy baseline model (tests/references/numpy_model.py, the benchmarks' baseline) is the JAX
vector field."""


import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from references.numpy_model import NumpyModel, flatten_state  # tests/ is on sys.path

import jaxdrill as jd
from jaxdrill.channels import surface_channels
from jaxdrill.forces import vector_field
from jaxdrill.model import State
from jaxdrill.trajectory import build_hold_survey
from jaxdrill.units import to_si as si


def _model(n_target):
    length = 1200.0
    dp = jd.DrillPipe(length - 250.0, si(5.875, "in"), si(5.045, "in"), si(7.0, "in"),
                      si(23.4, "lb_per_ft"))
    hw = jd.HWDP(140.0, si(5.875, "in"), si(4.0, "in"), si(7.0, "in"), si(57.0, "lb_per_ft"))
    dc = jd.Collar(110.0, si(8.0, "in"), si(2.8125, "in"), si(150.0, "lb_per_ft"))
    string = jd.DrillString([dp, hw, dc], jd.Bit(si(12.25, "in")))
    surv = build_hold_survey(300.0, np.radians(3) / 30, np.radians(50), 1500.0)
    well = jd.Well(surv, si(12.25, "in"), casing_shoe_md=600.0)
    model = jd.build_model(string, well, ccs=si(20, "ksi"), element_length=length / n_target)
    drive = jd.drive_from_phases([
        jd.Phase("drill", 30, si(27, "m_per_h"), si(60, "rpm"), ramp=10,
                 rocking_amplitude=0.5, rocking_period=7.0),
        jd.Phase("pooh_rotate", 20, -si(200, "m_per_h"), si(80, "rpm"), ramp=5)])
    return jd.place(model) + (drive,)


def _random_state(rng, model, y0, on_bottom):
    n = model.n
    u = np.asarray(y0.u) + rng.normal(0, 0.05, n)
    phi = rng.normal(0, 3.0, n)
    v = rng.normal(0, 0.02, n)
    w = rng.normal(5.0, 4.0, n)
    w[rng.integers(0, n, 2)] = 1e-4 * rng.normal()  # near sticking
    xb = float(model.bit_depth(0.0, jnp.asarray(u)))
    s = xb - 2e-3 if on_bottom else xb + 0.5
    return State(jnp.asarray(u), jnp.asarray(phi), jnp.asarray(v), jnp.asarray(w),
                 jnp.asarray(s, float))


@pytest.mark.parametrize("n_target", [5, 12])
@pytest.mark.parametrize("on_bottom", [True, False])
def test_numpy_rhs_equals_jax_vector_field(n_target, on_bottom):
    model, y0, drive = _model(n_target)
    assert abs(model.n - n_target) <= 1
    nm = NumpyModel(model, drive)
    vf = jax.jit(lambda t, y: vector_field(t, y, (model, drive)))
    rng = np.random.default_rng(n_target + 100 * on_bottom)
    for t in [0.0, 3.7, 12.0, 31.3, 44.0, 60.0]:
        y = _random_state(rng, model, y0, on_bottom)
        ref = flatten_state(vf(t, y))
        got = nm.rhs(t, flatten_state(y))
        n = model.n
        # compare each block relative to its own scale
        blocks = [slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n), slice(3 * n, 4 * n)]
        if on_bottom:
            blocks.append(slice(4 * n, 4 * n + 1))
        for sl in blocks:
            scale = max(np.max(np.abs(ref[sl])), 1e-300)
            np.testing.assert_allclose(got[sl], ref[sl], rtol=0, atol=1e-10 * scale)
        if on_bottom:
            assert ref[-1] > 0  # the bit is cutting
        else:
            # off bottom ds/dt is only the O(doc_width²) rounding of the relu: ~1e-16 m/s
            assert abs(ref[-1]) < 1e-12 and abs(got[-1]) < 1e-12


def test_numpy_surface_channels():
    model, y0, drive = _model(5)
    nm = NumpyModel(model, drive)
    rng = np.random.default_rng(0)
    y = _random_state(rng, model, y0, True)
    ch = eqx.filter_jit(surface_channels)(20.0, y, (model, drive))  # (op by op: ~5 s)
    tq, wb = nm.surface(20.0, flatten_state(y))
    np.testing.assert_allclose(tq, float(ch["surface_torque"]), rtol=1e-12)
    np.testing.assert_allclose(wb, float(ch["bit_speed"]), rtol=1e-12)
