"""jaxdrill._xla: the XLA:CPU loop-hoisting limit added to XLA_FLAGS at import, and when it is
left alone (the user's own XLA options, an opt-out, or a backend already started)."""

import pytest

from jaxdrill import _xla

FLAG = f"--xla_backend_extra_options={_xla.KEY}={_xla.THRESHOLD}"


@pytest.fixture
def env(monkeypatch):
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.delenv("JAXDRILL_KEEP_XLA_FLAGS", raising=False)
    monkeypatch.setattr(_xla, "_backend_started", lambda: False)
    monkeypatch.setattr(_xla, "_state", {"applied": False, "reason": ""})
    return monkeypatch


def test_added_to_empty_and_to_other_flags(env):
    import os

    _xla.configure()
    assert os.environ["XLA_FLAGS"] == FLAG and _xla.status()["applied"]
    env.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=false")
    _xla.configure()
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_enable_fast_math=false " + FLAG


@pytest.mark.parametrize("setting", ["user_options", "opt_out", "started"])
def test_left_alone(env, setting):
    import os

    user = "--xla_backend_extra_options=some_key=1"
    if setting == "user_options":
        env.setenv("XLA_FLAGS", user)
    elif setting == "opt_out":
        env.setenv("XLA_FLAGS", user.replace("backend_extra_options=some_key=1", "dump_to=x"))
        env.setenv("JAXDRILL_KEEP_XLA_FLAGS", "1")
    else:
        env.setattr(_xla, "_backend_started", lambda: True)
    before = os.environ.get("XLA_FLAGS")
    if setting == "started":
        with pytest.warns(RuntimeWarning, match="Import jaxdrill first"):
            _xla.configure()
    else:
        _xla.configure()
    assert os.environ.get("XLA_FLAGS") == before
    assert not _xla.status()["applied"] and _xla.status()["reason"]


def test_in_effect_for_this_test_process():
    """conftest imports JAX but runs nothing before jaxdrill is imported: the flag applies."""
    import os

    import jaxdrill  # noqa: F401

    assert _xla.KEY in os.environ.get("XLA_FLAGS", "")
