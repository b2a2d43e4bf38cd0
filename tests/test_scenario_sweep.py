"""``jaxdrill sweep``: a scenario over a grid of its TOML fields, end to end (jaxdrill.
scenario_sweep). References: each row's metrics equal those of the same scenario built and
simulated on its own (jaxdrill.simulate, no batching); a row whose scenario is invalid is
flagged with the scenario error and loses nothing else; resume, fingerprint and a kill."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_cli import _toml  # tests/ is on sys.path (pytest prepend import mode)
from test_scenario import TINY_SI

from jaxdrill.cli import main
from jaxdrill.scenario_sweep import SweepError, load_sweep

ROOT = Path(__file__).resolve().parents[1]

SWEEP = """
[sweep]
scenario = "tiny.toml"
metrics = ["stick_slip_severity", "mean_surface_torque", "max_hookload", "final_bit_depth"]
window_start_s = 2.5
chunk_size = 4

[[sweep.field]]
path = "phase[0].rotary_speed_rad_per_s"
values = [8.0, 12.0]

[[sweep.field]]
path = "friction.mu_k_open"
values = [0.2, 0.25, 0.35]   # 0.35 > mu_s_open (0.30): those scenarios are invalid
"""


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("sw")
    (d / "tiny.toml").write_text(_toml(TINY_SI))
    (d / "sweep.toml").write_text(SWEEP)
    return d


@pytest.fixture(scope="module")
def first_run(files):
    out = files / "out"
    rc = main(["sweep", str(files / "sweep.toml"), "--out", str(out), "--no-progress",
               "--format", "csv"])
    assert rc == 0
    return out, pd.read_csv(out / "sweep.csv", keep_default_na=False, na_values=["nan", ""])


def test_table_rows_flags_and_metrics_against_single_runs(files, first_run):
    out, df = first_run
    assert len(df) == 6 and df.scenario.tolist() == list(range(6))
    assert list(df.columns[:3]) == ["scenario", "phase[0].rotary_speed_rad_per_s",
                                    "friction.mu_k_open"]
    assert {"stick_slip_severity", "mean_surface_torque_N_m", "max_hookload_N",
            "final_bit_depth_m", "ok", "error"} <= set(df.columns)
    bad = df[df["friction.mu_k_open"] == 0.35]
    assert (~bad.ok.astype(bool)).all() and bad.error.str.contains("mu_k_open").all()
    assert bad.mean_surface_torque_N_m.isna().all()
    good = df[df.ok.astype(bool)]
    assert len(good) == 4 and (good.error.fillna("") == "").all()
    # reference: the row (12 rad/s, mu_k 0.25) simulated on its own
    import copy

    from jaxdrill.scenario import parse_scenario

    raw = copy.deepcopy(TINY_SI)
    raw["phase"][0]["rotary_speed_rad_per_s"] = 12.0
    raw["friction"] = {"mu_k_open": 0.25}
    sc = parse_scenario(raw)
    r = sc.run_simulation()
    t = np.asarray(r.ts)
    sel = t >= 2.5 - 1e-12
    row = good[(good["phase[0].rotary_speed_rad_per_s"] == 12.0)
               & (good["friction.mu_k_open"] == 0.25)].iloc[0]
    assert row.mean_surface_torque_N_m == pytest.approx(
        float(np.mean(np.asarray(r.surface_torque)[sel])), rel=1e-9)
    assert row.max_hookload_N == pytest.approx(float(np.max(np.asarray(r.hookload)[sel])),
                                               rel=1e-9)
    assert row.final_bit_depth_m == pytest.approx(float(np.asarray(r.bit_depth)[-1]), rel=1e-12)
    w = np.asarray(r.bit_speed)[sel]
    assert row.stick_slip_severity == pytest.approx((w.max() - w.min()) / (2 * w.mean()),
                                                    rel=1e-6, abs=1e-9)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["rows"] == 6 and s["failed_rows"] == 2
    assert "mu_k_open" in s["first_failure"]["error"]
    figs = sorted(p.name for p in out.glob("heatmap_*.png"))
    assert "heatmap_mean_surface_torque_N_m.png" in figs
    assert (out / "heatmap_mean_surface_torque_N_m.png").stat().st_size > 5000


def test_rerun_resumes_and_a_changed_sweep_is_refused_or_fresh(files, first_run, capsys):
    out, df = first_run
    assert main(["sweep", str(files / "sweep.toml"), "--out", str(out), "--no-progress",
                 "--no-plots"]) == 0
    assert "0 chunks computed, 2 read" in capsys.readouterr().out
    assert not list(out.glob("heatmap_*.png"))  # stale figures of the first run removed
    again = pd.read_csv(out / "sweep.csv", keep_default_na=False, na_values=["nan", ""])
    pd.testing.assert_frame_equal(again, df)
    changed = files / "sweep2.toml"
    changed.write_text(SWEEP.replace("[0.2, 0.25, 0.35]", "[0.2, 0.22, 0.35]"))
    assert main(["sweep", str(changed), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "holds a different sweep" in err and "--fresh" in err
    # refused before anything changed: the folder still holds the first sweep, complete
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"
    assert (out / "sweep.csv").exists() and not list(out.glob(".partial-*"))
    assert main(["sweep", str(changed), "--out", str(out), "--no-progress", "--fresh"]) == 0
    new = pd.read_csv(out / "sweep.csv", keep_default_na=False, na_values=["nan", ""])
    assert sorted(set(new["friction.mu_k_open"])) == [0.2, 0.22, 0.35] and len(new) == 6
    assert "2 chunks computed, 0 read" in capsys.readouterr().out


def test_dask_option_runs_the_chunks_on_a_cluster_with_the_same_table(files, first_run):
    """``--dask ADDRESS``: the chunks run on a Dask cluster (here an in-process one) and the
    table equals the local run's."""
    distributed = pytest.importorskip("distributed")
    out, df = first_run
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        assert main(["sweep", str(files / "sweep.toml"), "--out", str(files / "on_dask"),
                     "--no-progress", "--no-plots", "--format", "csv",
                     "--dask", cluster.scheduler_address]) == 0
    dist = pd.read_csv(files / "on_dask" / "sweep.csv", keep_default_na=False,
                       na_values=["nan", ""])
    pd.testing.assert_frame_equal(dist, df, check_exact=False, rtol=1e-12)


def test_sweep_file_errors_name_the_field(files):
    cases = {
        'path = "friction.mu_k_opn"': "is not a field of [friction]",
        'path = "phase[5].rotary_speed_rad_per_s"': "has 2 [[phase]] tables",
        'path = "scenario.name"': "only single numbers can be swept",
        'path = "friction.mu_k_open"\nvalues = [0.2]\nmin = 0.1': "not both",
    }
    for i, (text, words) in enumerate(cases.items()):
        p = files / f"bad{i}.toml"
        p.write_text(f'[sweep]\nscenario = "tiny.toml"\n[[sweep.field]]\n{text}\n'
                     + ("values = [1]\n" if "values" not in text and "min" not in text else ""))
        with pytest.raises(SweepError, match=words.replace("[", r"\[").replace("]", r"\]")):
            load_sweep(p)
    p = files / "badm.toml"
    p.write_text('[sweep]\nscenario = "tiny.toml"\nmetrics = "mean_nothing"\n'
                 '[[sweep.field]]\npath = "friction.mu_k_open"\nvalues = [0.2]\n')
    with pytest.raises(SweepError, match="unknown metric 'mean_nothing'"):
        load_sweep(p)
    p = files / "lhs.toml"
    p.write_text('[sweep]\nscenario = "tiny.toml"\ndesign = "lhs"\nsamples = 8\n'
                 '[[sweep.field]]\npath = "friction.mu_k_open"\nmin = 0.1\nmax = 0.3\n'
                 '[[sweep.field]]\npath = "rock.ccs_MPa"\nmin = 50\nmax = 200\nlog = true\n')
    d = load_sweep(p).design()
    assert len(d) == 8 and d["rock.ccs_MPa"].between(50, 200).all()


@pytest.mark.slow  # two fresh processes with a compilation each (~1 min)
def test_kill_and_resume_end_to_end(files, tmp_path):
    """A `jaxdrill sweep` process killed after its first chunks: the folder holds complete
    chunk files only (no table, no summary that looks current); the rerun resumes (reads the
    finished chunks, computes the rest) and its table equals an uninterrupted run's."""
    big = tmp_path / "big.toml"
    big.write_text(SWEEP.replace("chunk_size = 4", "chunk_size = 1").replace(
        "values = [8.0, 12.0]", "values = [6.0, 8.0, 10.0, 12.0]"))
    (tmp_path / "tiny.toml").write_text(_toml(TINY_SI))
    out = tmp_path / "o"
    env = dict(os.environ, PYTHONPATH=str(ROOT))

    def command(folder):
        return [sys.executable, "-m", "jaxdrill.cli", "sweep", str(big), "--out", str(folder),
                "--no-progress", "--no-plots", "--format", "csv"]

    cmd = command(out)
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 400
        chunks = out / "chunks"
        while time.time() < deadline:
            n = len([f for f in os.listdir(chunks) if f.startswith("chunk_")
                     and ".tmp" not in f]) if chunks.is_dir() else 0
            if n >= 2 or proc.poll() is not None:
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the sweep finished before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    done = sorted(f for f in os.listdir(out / "chunks") if f.startswith("chunk_")
                  and ".tmp" not in f)
    assert 2 <= len(done) < 12
    assert not (out / "sweep.csv").exists() and not (out / "summary.json").exists()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"{len(done)} read" in r.stdout
    df = pd.read_csv(out / "sweep.csv", keep_default_na=False, na_values=["nan", ""])
    assert len(df) == 12 and (~df.ok.astype(bool)).sum() == 4
    assert not list(out.glob(".partial-*"))
    r2 = subprocess.run(command(tmp_path / "o2"), env=env, capture_output=True, text=True,
                        timeout=600)
    assert r2.returncode == 0, r2.stderr[-2000:]
    ref = pd.read_csv(tmp_path / "o2" / "sweep.csv", keep_default_na=False,
                      na_values=["nan", ""])
    pd.testing.assert_frame_equal(df, ref)
