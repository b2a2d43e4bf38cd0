"""Sweeps: designs, chunked vmap equals per-row calls, resume after a kill, dask executor."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

from jaxdrill.sweep import grid_design, heatmap, random_design, sweep


def toy(row):
    """A cheap scenario: metrics of a damped oscillation with frequency a and damping b."""
    t = jnp.linspace(0.0, 10.0, 201)
    x = jnp.exp(-row["b"] * t) * jnp.sin(row["a"] * t)
    return {"peak": jnp.max(x), "energy": jnp.sum(x**2) * 0.05}


def test_designs():
    g = grid_design(a=[1, 2, 3], b=[0.1, 0.2])
    assert len(g) == 6 and set(g.columns) == {"a", "b"}
    assert sorted(set(g.a)) == [1, 2, 3]
    r = random_design({"a": (1, 3), "b": (0.01, 1.0)}, 64, seed=1, log=("b",))
    assert len(r) == 64 and r.a.between(1, 3).all() and r.b.between(0.01, 1.0).all()
    # Latin hypercube: one sample per stratum in each dimension
    assert sorted(np.floor((r.a - 1) / 2 * 64).astype(int)) == list(range(64))
    assert sorted(np.floor(np.log(r.b / 0.01) / np.log(100) * 64).astype(int)) == list(range(64))


def test_chunked_sweep_equals_rows_and_writes_tidy_table(tmp_path):
    design = grid_design(a=np.linspace(1, 3, 5), b=[0.1, 0.3, 0.5])
    out = sweep(toy, design, chunk_size=4, out_path=tmp_path / "s", progress=False)
    assert list(out.columns) == ["scenario", "a", "b", "peak", "energy", "ok", "error"]
    assert out.ok.all() and (out.error == "").all()
    assert len(out) == 15 and out.scenario.tolist() == list(range(15))
    for i, row in design.iterrows():
        alone = toy({k: jnp.asarray(v) for k, v in row.items()})
        assert out.loc[i, "peak"] == pytest.approx(float(alone["peak"]), rel=1e-12)
        assert out.loc[i, "energy"] == pytest.approx(float(alone["energy"]), rel=1e-12)
    files = sorted(os.listdir(tmp_path / "s"))
    assert "manifest.json" in files and sum(f.startswith("chunk_") for f in files) == 4
    # a second call reads everything from disk and gives the same table
    again = sweep(toy, design, chunk_size=4, out_path=tmp_path / "s", progress=False)
    assert again.attrs["computed_chunks"] == [] and again.attrs["skipped_chunks"] == [0, 1, 2, 3]
    pd.testing.assert_frame_equal(out, again, check_exact=False, rtol=1e-14)
    with pytest.raises(ValueError, match="different sweep.*the design"):
        sweep(toy, design.iloc[:7], chunk_size=4, out_path=tmp_path / "s", progress=False)


def toy_changed(row):
    """toy with another metric definition (what a user edits between two runs)."""
    t = jnp.linspace(0.0, 10.0, 201)
    x = jnp.exp(-row["b"] * t) * jnp.sin(row["a"] * t)
    return {"peak": jnp.max(jnp.abs(x)), "energy": jnp.sum(x**2) * 0.05}


def test_fingerprint_refuses_another_function_or_version_and_fresh_starts_over(tmp_path,
                                                                                monkeypatch):
    """The manifest fingerprints design, chunk size, the function and the library versions: a
    changed metric function into the same folder is refused (the old chunks are not reused),
    fresh=True recomputes everything; a changed library version is refused too."""
    design = grid_design(a=[1.0, 2.0, 3.0], b=[0.1, 0.2])
    folder = tmp_path / "f"
    sweep(toy, design, chunk_size=2, out_path=folder, progress=False)
    with pytest.raises(ValueError, match="different sweep.*function.*fresh=True"):
        sweep(toy_changed, design, chunk_size=2, out_path=folder, progress=False)
    new = sweep(toy_changed, design, chunk_size=2, out_path=folder, progress=False, fresh=True)
    assert new.attrs["computed_chunks"] == [0, 1, 2] and new.attrs["skipped_chunks"] == []
    alone = toy_changed({"a": jnp.asarray(1.0), "b": jnp.asarray(0.1)})
    assert new.loc[0, "peak"] == pytest.approx(float(alone["peak"]), rel=1e-12)
    import jaxdrill.sweep as sw

    monkeypatch.setattr(sw, "_versions", lambda: {"jaxdrill": "9.9"})
    with pytest.raises(ValueError, match="library versions"):
        sweep(toy_changed, design, chunk_size=2, out_path=folder, progress=False)
    monkeypatch.undo()
    import jaxdrill._export as ex

    monkeypatch.setattr(ex, "package_source_hash", lambda: "edited")
    with pytest.raises(ValueError, match="jaxdrill's source code"):
        sweep(toy_changed, design, chunk_size=2, out_path=folder, progress=False)


def _peak_of(x):
    return jnp.max(x)


def uses_a_helper(row):
    """A scenario function whose metric lives in a helper (the helper is what a user edits)."""
    t = jnp.linspace(0.0, 10.0, 201)
    return {"peak": _peak_of(jnp.exp(-row["b"] * t) * jnp.sin(row["a"] * t))}


def test_fingerprint_follows_the_helpers_the_function_calls(monkeypatch):
    """An edit of a function the scenario function calls (here: the helper replaced by another
    definition) changes the fingerprint; library functions are covered by the versions and
    the jaxdrill source hash, not followed."""
    import jaxdrill.sweep as sw

    before = sw._fn_sha(uses_a_helper)
    assert sw._fn_sha(uses_a_helper) == before
    sources = sw._called_sources(uses_a_helper)
    assert any("def _peak_of" in src for src in sources if isinstance(src, str))
    assert not any("def max" in src for src in sources if isinstance(src, str))
    monkeypatch.setitem(globals(), "_peak_of", lambda x: jnp.max(jnp.abs(x)))
    assert sw._fn_sha(uses_a_helper) != before


def failing(row):
    """A scenario function whose row b = 0.3 fails: simulate-like throw=True under jit (an
    equinox runtime error), as a failed solve does."""
    import equinox as eqx

    out = toy(row)
    peak = eqx.error_if(out["peak"], row["b"] == 0.3, "jaxdrill.simulate failed: the state "
                        "became non-finite (NaN/inf)")
    return {"peak": peak, "energy": out["energy"]}


def test_a_failing_row_is_recorded_and_a_resume_does_not_stop_on_it(tmp_path):
    """One row raises inside the batched call: its chunk is evaluated row by row, the row is
    flagged (ok False, the error's message) and the others keep their values; the chunk file
    holds the failure, so a rerun reads it instead of failing again."""
    design = grid_design(a=[1.0, 2.0], b=[0.1, 0.3, 0.5])
    out = sweep(failing, design, chunk_size=3, out_path=tmp_path / "x", progress=False)
    bad = out[~out.ok]
    assert list(bad.b) == [0.3, 0.3] and out.attrs["failed_rows"] == 2
    assert all("non-finite" in e for e in bad.error) and (out[out.ok].error == "").all()
    good = out[out.ok]
    ref = sweep(toy, design, chunk_size=6, progress=False)
    np.testing.assert_allclose(good.peak, ref.peak[out.ok.to_numpy()], rtol=1e-12)
    assert np.isnan(bad.peak).all()
    again = sweep(failing, design, chunk_size=3, out_path=tmp_path / "x", progress=False)
    assert again.attrs["computed_chunks"] == [] and list(again[~again.ok].b) == [0.3, 0.3]
    assert (again.error == out.error).all()


def slow_for_resume(row):
    """toy with one host sleep per chunk (time.sleep(SLEEP)), so a parent can kill the sweep
    mid-way; the same function (module-level, so its fingerprint is the same) resumes it."""
    import jax

    out = toy(row)
    s = jax.pure_callback(lambda x: (time.sleep(SLEEP), x)[1],
                          jax.ShapeDtypeStruct((), jnp.float64), row["a"],
                          vmap_method="expand_dims")
    out["peak"] = out["peak"] + 0.0 * s
    return out


SLEEP = 0.0  # the killed child sets it to 0.4 s

_SCRIPT = textwrap.dedent("""
    import sys, numpy as np
    sys.path.insert(0, {tests!r})
    import test_sweep
    from jaxdrill.sweep import grid_design, sweep

    test_sweep.SLEEP = 0.4
    design = grid_design(a=np.linspace(1, 3, 10), b=[0.1, 0.3, 0.5, 0.7])
    sweep(test_sweep.slow_for_resume, design, chunk_size=4, out_path={out!r}, progress=False)
""")


def _finished_chunk(name):
    """A written chunk file; a kill can leave the ``.tmp-<pid>`` of the chunk being written."""
    return name.startswith("chunk_") and ".tmp" not in name


def test_resume_after_kill(tmp_path):
    out = str(tmp_path / "r")
    script = tmp_path / "run.py"
    script.write_text(_SCRIPT.format(tests=os.path.dirname(__file__), out=out))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            n = len([f for f in os.listdir(out) if _finished_chunk(f)]) \
                if os.path.isdir(out) else 0
            if n >= 3 or proc.poll() is not None:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the sweep finished before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    chunks = sorted(f for f in os.listdir(out) if _finished_chunk(f))
    n_done = len(chunks)
    assert 3 <= n_done < 10  # killed midway: 10 chunks in all
    # atomic writes: every finished chunk file is complete (4 rows), whatever the kill hit
    assert all(len(pd.read_csv(os.path.join(out, f))) == 4 for f in chunks)
    design = grid_design(a=np.linspace(1, 3, 10), b=[0.1, 0.3, 0.5, 0.7])
    # the killed run's function was `slow`: another function into its folder is refused
    with pytest.raises(ValueError, match="different sweep"):
        sweep(toy, design, chunk_size=4, out_path=out, progress=False)
    res = sweep(slow_for_resume, design, chunk_size=4, out_path=out, progress=False)
    assert res.attrs["skipped_chunks"] == list(range(n_done))
    assert res.attrs["computed_chunks"] == list(range(n_done, 10))
    full = sweep(toy, design, chunk_size=4, progress=False)
    np.testing.assert_allclose(res[["peak", "energy"]], full[["peak", "energy"]], rtol=1e-13)
    assert res.ok.all()
    assert res.scenario.tolist() == list(range(40))


def test_dask_local_cluster_same_result(tmp_path):
    distributed = pytest.importorskip("distributed")
    design = grid_design(a=np.linspace(1, 3, 6), b=[0.1, 0.5])
    local = sweep(toy, design, chunk_size=5, progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        dist = sweep(toy, design, chunk_size=5, out_path=tmp_path / "d", progress=False,
                     executor=client)
    pd.testing.assert_frame_equal(local, dist, check_exact=False, rtol=1e-14)
    assert len([f for f in os.listdir(tmp_path / "d") if f.startswith("chunk_")]) == 3


def test_heatmap_draws(tmp_path):
    design = grid_design(a=np.linspace(1, 3, 4), b=[0.1, 0.3, 0.5])
    out = sweep(toy, design, chunk_size=12, progress=False)
    ax = heatmap(out, "a", "b", "peak", contour=0.5)
    ax.figure.savefig(tmp_path / "h.png")
    assert (tmp_path / "h.png").stat().st_size > 1000
