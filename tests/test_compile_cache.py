"""Compilations: runs that differ only in values share one compiled program (in a process, by
counting XLA compilations with jax.monitoring), and a second process reads it from the
persistent cache (jaxdrill.cache). Also: the lazy package (float64 in a fresh process whatever
is imported first) and the segmented solve behind the progress bar (same steps as one solve)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np
import pytest

import jaxdrill as jd
from jaxdrill.examples import straight_well, uniform_string
from jaxdrill.simulate import _segments

ROOT = Path(__file__).resolve().parents[1]
RPM = 2 * np.pi / 60


class Compiles:
    """Counts XLA compilations of the solve (``jit(diffeqsolve)``) and of anything else."""

    def __init__(self):
        self.events = []

    def __call__(self, event, duration, **kw):
        if event == "/jax/core/compile/backend_compile_duration":
            self.events.append(kw.get("fun_name", ""))

    def solves(self):
        # an eager solve runs as a stored traced program (jaxdrill._export): "call_exported"
        return sum("diffeqsolve" in f or "call_exported" in f for f in self.events)

    def __enter__(self):
        jax.monitoring.register_event_duration_secs_listener(self)
        return self

    def __exit__(self, *exc):
        unregister = getattr(jax.monitoring, "unregister_event_duration_listener", None)
        if unregister is not None:
            unregister(self)


@pytest.fixture(scope="module")
def small():
    return jd.build_model(uniform_string(500.0, 3), straight_well(0.0, 1000.0))


def _drive(d1, d2, rpm, rop):
    return jd.drive_from_phases([jd.Phase("drill", d1, rop, rpm * RPM, ramp=0.1),
                                 jd.Phase("rotate_off_bottom", d2, 0.0, rpm * RPM)])


def test_dt_t1_drive_and_channels_share_one_compilation(small):
    """Runs with other dt, t1, phase durations, drive values and the same channel selection:
    one compilation of the solve; each run follows its own inputs. (t1 / dt within one power
    of two shares max_steps, the output count within 1/8 shares the padded grid.)"""
    with Compiles() as c:
        a = jd.simulate(small, _drive(0.5, 0.5, 60, 0.005), 1.0, dt=0.005,
                        channels=("hookload", "bit_speed"))
        n = c.solves()
        b = jd.simulate(small, _drive(0.7, 0.4, 90, 0.003), 1.1, dt=0.005,
                        channels=("hookload", "bit_speed"))
        d = jd.simulate(small, _drive(0.2, 0.9, 30, 0.001), 0.9, dt=0.00625,
                        channels=["hookload", "bit_speed"])
        assert n <= 1 and c.solves() == n, c.events
        # another selection is another output structure: one more compilation, once
        e = jd.simulate(small, _drive(0.5, 0.5, 60, 0.005), 1.0, dt=0.005, channels="wob")
        jd.simulate(small, _drive(0.5, 0.6, 70, 0.005), 1.05, dt=0.005, channels="wob")
        assert c.solves() == n + 1, c.events
    assert set(a.channels) == {"hookload", "bit_speed"} and set(e.channels) == {"wob"}
    # each run has its own grid and its own drive: top drive at 90 rpm in b at the end
    assert a.ts.shape == (11,) and b.ts.shape == (12,) and d.ts.shape == (10,)
    assert float(b.ts[-1]) == pytest.approx(1.1)
    assert not np.allclose(np.asarray(a.hookload)[-1], np.asarray(b.hookload)[-1])
    assert a.stats["num_steps"] == 200 and b.stats["num_steps"] == 220
    assert d.stats["num_steps"] == 144


@pytest.mark.slow
def test_segmented_solve_takes_the_steps_of_one_solve(small):
    """progress=True solves in pieces between which the bar moves; the pieces start and end on
    the whole solve's step times, so outputs agree to rounding and the step count is equal."""
    drive = _drive(0.6, 0.6, 60, 0.005)
    one = jd.simulate(small, drive, 1.2, dt=0.005)
    seg = jd.simulate(small, drive, 1.2, dt=0.005, progress=True)
    assert int(seg.stats["num_steps"]) == int(one.stats["num_steps"]) == 240
    for k in ("hookload", "surface_torque", "bit_speed", "element_tension"):
        np.testing.assert_allclose(seg.channels[k], one.channels[k], rtol=1e-9, atol=1e-9)
    pieces = _segments(1.2, 0.005, np.asarray(one.ts), 50)
    assert len(pieces) == 50 and pieces[0][0] == 0.0 and pieces[-1][1] == 1.2
    assert sum(p[4] for p in pieces) == 13  # every output in exactly one piece
    assert len({p[3].size for p in pieces}) == 1  # one padded size: one compiled program


_CHILD = textwrap.dedent("""
    import json, sys, time
    import jax, numpy as np
    import jaxdrill as jd
    from jaxdrill.examples import straight_well, uniform_string
    ev = {"compile_s": 0.0, "solve_compile_s": 0.0, "hits": 0, "solve_traces": 0}
    def dur(event, d, **kw):
        name = kw.get("fun_name", "")
        if event == "/jax/core/compile/backend_compile_duration":
            ev["compile_s"] += d
            if "diffeqsolve" in name or "call_exported" in name:
                ev["solve_compile_s"] += d
        if event == "/jax/core/compile/jaxpr_trace_duration" and (
                "diffeqsolve" in name or "traced_simulate_solve" in name):
            ev["solve_traces"] += 1
    jax.monitoring.register_event_duration_secs_listener(dur)
    jax.monitoring.register_event_listener(
        lambda e, **kw: ev.__setitem__("hits", ev["hits"] + (e.endswith("cache_hits"))))
    m = jd.build_model(uniform_string(300.0, 2), straight_well(0.0, 1000.0))
    d = jd.drive_from_phases([jd.Phase("rotate_off_bottom", 0.3, 0.0, 6.0, ramp=0.1)])
    r = jd.simulate(m, d, 0.3, dt=0.004, save_every=0.1)
    ev["hookload"] = np.asarray(r.hookload).tolist()
    ev["x64"] = str(np.asarray(r.hookload).dtype)
    print(json.dumps(ev))
""")


def _child(cache_dir, env_extra=None):
    env = dict(os.environ, JAXDRILL_CACHE_DIR=str(cache_dir), PYTHONPATH=str(ROOT))
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    env.update(env_extra or {})
    out = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True,
                         env=env, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow  # three fresh processes, two compilations (~30 s idle, ~100 s under load)
def test_a_second_process_reads_the_compiled_solve_from_the_cache(tmp_path):
    """First process: the solve is traced, compiled and written to the cache folder (the
    executable, and the traced program under jaxdrill-exports); second process: the solve is
    not traced at all, the compile is the read-back (a small fraction), same numbers.
    JAXDRILL_CACHE=0: nothing is written. JAXDRILL_EXPORTS=0: traced again, same numbers."""
    first = _child(tmp_path / "c")
    assert any((tmp_path / "c").iterdir()), "nothing written to the cache folder"
    assert list((tmp_path / "c" / "jaxdrill-exports").glob("*.bin")), "no traced program kept"
    second = _child(tmp_path / "c")
    assert second["hits"] >= 2 and first["hits"] == 0
    assert first["solve_traces"] >= 1 and second["solve_traces"] == 0, (first, second)
    assert second["solve_compile_s"] < 0.25 * first["solve_compile_s"], (first, second)
    assert second["hookload"] == first["hookload"] and first["x64"] == "float64"
    retraced = _child(tmp_path / "c", {"JAXDRILL_EXPORTS": "0"})
    assert retraced["solve_traces"] >= 1
    np.testing.assert_allclose(retraced["hookload"], first["hookload"], rtol=1e-12)
    off = _child(tmp_path / "off", {"JAXDRILL_CACHE": "0"})
    assert not (tmp_path / "off").exists() and off["hits"] == 0


@pytest.mark.parametrize("first", ["jaxdrill.units", "jaxdrill.sweep", "jax"])
def test_float64_in_a_fresh_process_whatever_is_imported_first(first):
    """``import jaxdrill.<module>`` (one without JAX, one with) or JAX before jaxdrill: every
    JAX array is float64, and the lazy package exports resolve."""
    code = (f"import {first}\nimport jaxdrill as jd\nimport jax.numpy as jnp\n"
            "assert jnp.zeros(2).dtype == jnp.float64, jnp.zeros(2).dtype\n"
            "assert callable(jd.simulate) and jd.Model.__name__ == 'Model'\n"
            "import jaxdrill.simulate\nassert callable(jd.simulate)\nprint('ok')")
    env = dict(os.environ, PYTHONPATH=str(ROOT), JAXDRILL_CACHE="0")
    env.pop("JAX_ENABLE_X64", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


def test_import_jaxdrill_and_help_do_not_import_jax():
    """The package and the CLI's parser load without JAX (``--help`` answers at once)."""
    code = ("import sys, jaxdrill, jaxdrill.cli\n"
            "p = jaxdrill.cli.build_parser('simulate')\n"
            "print('jax' in sys.modules, 'numpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False"]
