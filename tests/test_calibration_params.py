"""Named parameters, transforms, partition/combine; Huber and masks (no simulation)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdrill as jd
from calibration.losses import ChannelSpec, clean_mask, hampel_mask, huber, huber_residual
from calibration.params import ConfigError, ParamSet
from jaxdrill.trajectory import build_hold_survey
from jaxdrill.units import to_si as si


@pytest.fixture(scope="module")
def base():
    dp = jd.DrillPipe(2350, si(5.875, "in"), si(5.045, "in"), si(7.0, "in"),
                      si(23.4, "lb_per_ft"), n_elements=3)
    dc = jd.Collar(110, si(8.0, "in"), si(2.8125, "in"), si(150.0, "lb_per_ft"), n_elements=1)
    well = jd.Well(build_hold_survey(500.0, np.radians(3) / 30, np.radians(60), 2700.0),
                   si(12.25, "in"), casing_shoe_md=1500.0)
    return jd.build_model(jd.DrillString([dp, dc], jd.Bit(si(12.25, "in"))), well)


def test_names_map_to_leaves(base):
    ps = ParamSet(["mu_k.open_hole", "mu_s", "c_t.borehole", "k_wob", "block_weight",
                   "mu.elements[1:3]"], base)
    m = ps.apply(base, jnp.array([0.4, 0.5, 2.0, 3.0, 1e5, 0.33]))
    assert float(m.mu_k_open) == pytest.approx(0.4)
    assert float(m.mu_s_open) == float(m.mu_s_cased) == pytest.approx(0.5)
    np.testing.assert_allclose(m.c_bh_tangential, 2.0 * base.c_bh_tangential)
    np.testing.assert_allclose(m.k_wob, 3.0 * base.k_wob)
    np.testing.assert_allclose(m.override_mask, [0, 1, 1, 0])
    np.testing.assert_allclose(m.mu_k_override[1:3], 0.33)
    assert np.all(np.asarray(m.mu_s_override[1:3]) >= 0.33)
    # untouched leaves are the same objects' values
    np.testing.assert_array_equal(m.mass, base.mass)


def test_transforms_round_trip_and_bounds(base):
    ps = ParamSet(["mu_k.open_hole", "k_tq", "v_stribeck"], base,
                  bounds={"mu_k.open_hole": (0.1, 0.6)})
    x = np.array([0.35, 2.5, 0.02])
    np.testing.assert_allclose(ps.to_natural(ps.to_free(x)), x, rtol=1e-10)
    big = ps.to_natural(jnp.array([50.0, 3.0, -3.0]))
    assert 0.1 <= float(big[0]) <= 0.6
    d = ps.dnatural_dfree(ps.to_free(x))
    assert d[1] == pytest.approx(2.5) and d[2] == pytest.approx(0.02)


def test_partition_combine(base):
    ps = ParamSet(["mu_k.open_hole", "c_t.borehole"], base)
    fitted, frozen = ps.partition()
    assert fitted.mu_k_open is not None and fitted.c_bh_tangential is not None
    assert fitted.mass is None and frozen.mu_k_open is None
    again = eqx.combine(fitted, frozen)
    assert jax.tree_util.tree_all(jax.tree_util.tree_map(
        lambda a, b: bool(jnp.all(a == b)), again, base))


@pytest.mark.parametrize("names, match", [
    (["mu_k.openhole"], "unknown parameter name 'mu_k.openhole'"),
    (["mu.elements[3:9]"], "outside the string"),
    (["k_wob", "k_wob"], "repeated"),
    ([], "no parameters"),
])
def test_bad_names(base, names, match):
    with pytest.raises(ConfigError, match=match):
        ParamSet(names, base)


def test_bad_bounds(base):
    with pytest.raises(ConfigError, match="not fitted"):
        ParamSet(["k_wob"], base, bounds={"k_tq": (1, 2)})
    with pytest.raises(ConfigError, match="low < high"):
        ParamSet(["k_wob"], base, bounds={"k_wob": (2, 1)})


def test_huber_residual_is_huber_and_smooth():
    r = jnp.linspace(-10, 10, 201)
    np.testing.assert_allclose(0.5 * huber_residual(r, 2.0) ** 2, huber(r, 2.0), atol=1e-12)
    g = jax.vmap(jax.grad(lambda x: huber_residual(x, 2.0)))(r)
    assert np.all(np.isfinite(g)) and float(g[100]) == 1.0


def test_masks_nulls_gap_spike():
    t = np.concatenate([np.arange(0, 30.0), np.arange(40, 60.0)])  # 10 s gap
    rng = np.random.default_rng(1)
    x = 1e5 + 1e3 * rng.normal(size=t.size) + 100 * t
    x[5] = np.nan
    x[20] += 5e4  # spike
    m, cnt = clean_mask(t, x, ChannelSpec("hookload"))
    assert not m[5] and not m[20] and not m[29] and not m[30]
    assert cnt == {"n": t.size, "null": 1, "gap": 2, "spike": 1, "used": t.size - 4}
    assert hampel_mask(100 * t).all()  # a ramp is not a spike
