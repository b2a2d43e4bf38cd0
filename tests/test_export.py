"""Traced programs kept on disk (jaxdrill._export): the key, a round trip through the file, and
every way back to a plain call (no key, failed export, unreadable file, switched off).

Small functions only; the simulation's own use (a second process does not trace the solve,
same numbers as without) is tests/test_compile_cache.py's cross-process test (slow tier)."""

from __future__ import annotations

import textwrap

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdrill import _export, cache
from jaxdrill.channels import surface_channels


class Box(eqx.Module):
    a: jax.Array
    fn: object = eqx.field(static=True)
    scale: float = eqx.field(static=True)


def f(box, x):
    return {"y": box.a * x * box.scale, "z": jnp.cumsum(x)}, (jnp.sum(x), box.a[0])


@pytest.fixture(autouse=True)
def known(monkeypatch):
    """Box and f (this module) keyed as if they came from a known package."""
    monkeypatch.setattr(_export, "_KNOWN", _export._KNOWN + (__name__.split(".")[0],))


@pytest.fixture
def store(tmp_path, monkeypatch):
    """A cache folder of the test's own, exports on, nothing kept in memory."""
    monkeypatch.setitem(cache._state, "enabled", True)
    monkeypatch.setitem(cache._state, "directory", str(tmp_path))
    monkeypatch.delenv("JAXDRILL_EXPORTS", raising=False)
    monkeypatch.setattr(_export, "_memory", {})
    return tmp_path / "jaxdrill-exports"


def _key_text(*args):
    return _export._split(args)[3]


def test_key_follows_static_values_and_shapes_not_array_values():
    a = Box(jnp.ones(3), surface_channels, 2.0)
    same = Box(jnp.arange(3.0), surface_channels, 2.0)
    assert _key_text(a, jnp.ones(3)) == _key_text(same, jnp.zeros(3))
    assert _key_text(a, jnp.ones(3)) != _key_text(Box(jnp.ones(3), surface_channels, 3.0),
                                                  jnp.ones(3))
    assert _key_text(a, jnp.ones(3)) != _key_text(a, jnp.ones(4))
    assert _key_text(a, jnp.ones(3)) != _key_text(a, jnp.ones(3, jnp.int32))
    # a function is keyed by module and name; one from a known package only
    assert "jaxdrill.channels.surface_channels" in _key_text(a)
    text = _key_text(Box(jnp.ones(3), jnp.sin, 2.0))
    assert "jax" in text and " at 0x" not in text


@pytest.mark.parametrize("fn", [lambda t: t, textwrap.dedent], ids=["lambda", "textwrap"])
def test_no_stable_key_for_a_lambda_or_a_function_from_elsewhere(fn):
    with pytest.raises(_export.Uncacheable):
        _key_text(Box(jnp.ones(2), fn, 1.0))


def test_round_trip_through_the_file_skips_tracing_and_gives_the_same_numbers(store,
                                                                             monkeypatch):
    box, x = Box(jnp.array([1.0, 2.0, 3.0]), surface_channels, 2.0), jnp.array([0.5, 1.5, 2.5])
    out, rest = _export.call("test.f", f, box, x)
    assert len(list(store.glob("*.bin"))) == 1 and len(list(store.glob("*.json"))) == 1
    ref_out, ref_rest = f(box, x)
    for k in ref_out:
        np.testing.assert_array_equal(out[k], ref_out[k])
    np.testing.assert_array_equal(rest, ref_rest)
    # a new process: nothing in memory, no tracing allowed (f would fail if traced)
    monkeypatch.setattr(_export, "_memory", {})

    def not_traced(*a):
        raise AssertionError("traced again")

    box2, x2 = Box(jnp.array([4.0, 5.0, 6.0]), surface_channels, 2.0), jnp.array([1.0, 0.0, 2.0])
    out2, rest2 = _export.call("test.f", not_traced, box2, x2)
    assert set(out2) == {"y", "z"}
    np.testing.assert_array_equal(out2["y"], np.array([8.0, 0.0, 24.0]))
    np.testing.assert_array_equal(rest2[0], 3.0)
    # another static value is another program: traced and stored beside the first
    _export.call("test.f", f, Box(box.a, surface_channels, 3.0), x)
    assert len(list(store.glob("*.bin"))) == 2


def test_unreadable_file_is_traced_again_and_replaced(store, monkeypatch):
    box, x = Box(jnp.ones(2), surface_channels, 1.0), jnp.ones(2)
    _export.call("test.f", f, box, x)
    (blob,) = store.glob("*.bin")
    blob.write_bytes(b"not a flatbuffer")
    monkeypatch.setattr(_export, "_memory", {})
    out, _ = _export.call("test.f", f, box, 2 * x)
    np.testing.assert_array_equal(out["y"], [2.0, 2.0])
    monkeypatch.setattr(_export, "_memory", {})
    assert _export._load(blob.stem) is not None  # rewritten, readable


def test_plain_call_when_the_program_cannot_be_exported_or_exports_are_off(store,
                                                                           monkeypatch):
    def with_callback(box, x):
        jax.debug.callback(lambda v: None, x)
        return {"y": 2 * x}, ()

    box, x = Box(jnp.ones(2), surface_channels, 1.0), jnp.array([1.0, 3.0])
    out, rest = _export.call("test.callback", with_callback, box, x)
    np.testing.assert_array_equal(out["y"], [2.0, 6.0])
    assert rest == () and not list(store.glob("*.bin"))
    # not tried again in this process: the second call goes straight to the function
    with monkeypatch.context() as m:
        m.setattr(jax.export, "export", lambda *a, **k: pytest.fail("export retried"))
        out, _ = _export.call("test.callback", with_callback, box, 2 * x)
    np.testing.assert_array_equal(out["y"], [4.0, 12.0])
    monkeypatch.setenv("JAXDRILL_EXPORTS", "0")
    out, _ = _export.call("test.f", f, box, x)
    np.testing.assert_array_equal(out["z"], [1.0, 4.0])
    assert not list(store.glob("*.bin"))


def test_folder_is_bounded_least_recently_used_first(tmp_path, monkeypatch):
    """Above JAXDRILL_EXPORTS_MAX_BYTES the programs used longest ago go (a read counts as a
    use), the newest stays, and the pairs of files go together."""
    import os

    d = tmp_path / "jaxdrill-exports"
    d.mkdir()
    for i, key in enumerate(["old", "mid", "new"]):
        (d / f"{key}.bin").write_bytes(b"x" * 1000)
        (d / f"{key}.json").write_bytes(b"{}")
        os.utime(d / f"{key}.bin", (1000.0 + i, 1000.0 + i))
    os.utime(d / "old.bin")  # read just now: the most recent use
    monkeypatch.setenv("JAXDRILL_EXPORTS_MAX_BYTES", "2100")
    _export._bound(d)
    assert sorted(p.name for p in d.iterdir()) == ["new.bin", "new.json", "old.bin", "old.json"]
    monkeypatch.setenv("JAXDRILL_EXPORTS_MAX_BYTES", "10")
    _export._bound(d)
    assert list(d.iterdir()) == []
