"""The ``jaxdrill`` CLI end to end, in-process (shares the JIT cache with test_scenario.py)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from test_scenario import TINY_SI  # tests/ is on sys.path (pytest prepend import mode)

from jaxdrill.cli import build_parser, main


def _toml(d, prefix=""):
    """A minimal TOML writer for the tiny scenario dict (tables, arrays of tables, scalars)."""
    lines, subs = [], []
    for k, v in d.items():
        if isinstance(v, dict):
            subs.append((k, v))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                subs.append((k, [item]))
        else:
            lines.append(f"{k} = {json.dumps(v)}")
    out = "\n".join(lines) + "\n"
    for k, v in subs:
        name = f"{prefix}{k}"
        if isinstance(v, list):
            out += f"\n[[{name}]]\n" + _toml(v[0], name + ".")
        else:
            out += f"\n[{name}]\n" + _toml(v, name + ".")
    return out


@pytest.fixture(scope="module")
def tiny_toml(tmp_path_factory):
    p = tmp_path_factory.mktemp("scen") / "tiny.toml"
    p.write_text(_toml(TINY_SI))
    return p


def test_simulate_writes_table_summary_plots(tiny_toml, tmp_path):
    out = tmp_path / "out"
    rc = main(["simulate", str(tiny_toml), "--out", str(out), "--no-progress"])
    assert rc == 0
    df = pd.read_csv(out / "result.csv", index_col=0)
    assert df.index.name == "time_s" and df.index[-1] == pytest.approx(5.0)
    assert {"hookload_N", "wob_N", "element_speed_rad_per_s_3"} <= set(df.columns)
    # SI in the table: top-drive speed 10 rad/s after the ramp
    assert df["top_drive_speed_rad_per_s"].iloc[-1] == pytest.approx(10.0)
    s = json.loads((out / "summary.json").read_text())
    assert s["scenario"] == "tiny" and s["n_elements"] == 3
    assert [p["name"] for p in s["phases"]] == ["drill", "stop_axial"]
    assert np.isfinite(s["last_phase"]["mean_wob_N"])
    for f in ("surface.png", "downhole.png", "elements.png"):
        assert (out / f).stat().st_size > 10_000


def test_bad_scenario_exits_2_with_message(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(_toml(TINY_SI).replace("id_m = 0.0714", "id_m = 0.3"))
    rc = main(["simulate", str(bad), "--out", str(tmp_path / "o"), "--no-plots"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "string.component[1]" in err and "smaller than od" in err
    assert "Traceback" not in err


def test_parquet_without_pyarrow_is_a_clear_error(tiny_toml, tmp_path, capsys):
    pytest.importorskip("pandas")
    try:
        import pyarrow  # noqa: F401
        pytest.skip("pyarrow is installed here; this test checks the message shown without it")
    except ImportError:
        pass
    rc = main(["simulate", str(tiny_toml), "--out", str(tmp_path), "--format", "parquet"])
    assert rc == 2 and "pyarrow" in capsys.readouterr().err


def test_parser_has_simulate():
    ap = build_parser()
    args = ap.parse_args(["simulate", "x.toml", "--out", "o", "--dt", "0.01"])
    assert args.dt == 0.01 and args.format == "csv"


def test_simulate_twodof_scenario_dispatches(tmp_path):
    """A twodof_*.toml file goes to jaxdrill.twodof (seed 004: the bit stick-slips)."""
    from pathlib import Path

    scen = Path(__file__).resolve().parents[1] / "datasets/scenarios/twodof_004_rocks.toml"
    out = tmp_path / "td"
    rc = main(["simulate", str(scen), "--out", str(out), "--duration", "20", "--dt", "1e-2",
               "--no-progress"])
    assert rc == 0
    df = pd.read_csv(out / "result.csv", index_col=0)
    assert df.index.name == "time_s" and df.index[-1] == pytest.approx(20.0)
    assert {"bit_speed_rad_per_s", "top_drive_speed_rad_per_s", "tob_N_m",
            "surface_torque_N_m"} <= set(df.columns)
    assert df["top_drive_speed_rad_per_s"].iloc[-1] == pytest.approx(5.0)  # [drive] omega
    s = json.loads((out / "summary.json").read_text())
    assert s["model"] == "twodof" and s["scenario"] == "seed004_rocks"
    assert s["steady_window_s"] == pytest.approx([10.0, 20.0])
    # seed 004 base case: full stick-slip, bit stuck for a good part of the cycle
    assert s["stick_slip_severity"] > 1.0 and 0.2 < s["stuck_fraction"] < 0.8
    assert s["peak_bit_speed_rad_per_s"] > 2 * 5.0
    assert (out / "twodof.png").stat().st_size > 10_000


def test_simulate_bad_duration_exits_2(tiny_toml, tmp_path, capsys):
    rc = main(["simulate", str(tiny_toml), "--out", str(tmp_path), "--duration", "0"])
    assert rc == 2 and "--duration" in capsys.readouterr().err


# -- failures end in one line and exit 2; outputs are never stale (issue 19) ---------------------
def _one_line(err):
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("jaxdrill: "), err
    assert "Traceback" not in err
    return lines[0]


def test_second_run_removes_stale_figures_and_a_failed_run_keeps_nothing_current(
        tiny_toml, tmp_path, monkeypatch, capsys):
    """Run 1 writes figures; run 2 with --no-plots removes them (they belong to run 1); run 3
    fails: its summary says so and run 2's table moves to previous/, so nothing in the folder
    looks like a current result; run 4 succeeds and clears previous/."""
    from jaxdrill.scenario import Scenario
    from jaxdrill.simulate import SolveError

    out = tmp_path / "o"
    assert main(["simulate", str(tiny_toml), "--out", str(out), "--no-progress"]) == 0
    assert (out / "surface.png").exists()
    assert main(["simulate", str(tiny_toml), "--out", str(out), "--no-progress",
                 "--no-plots"]) == 0
    assert not any(out.glob("*.png")) and (out / "result.csv").exists()
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["files"] == ["result.csv", "summary.json"]
    capsys.readouterr()

    def fails(self, **kw):
        raise SolveError("jaxdrill.simulate failed: the semi-implicit Newton iteration did not "
                         "converge in a step: reduce dt")

    monkeypatch.setattr(Scenario, "run_simulation", fails)
    assert main(["simulate", str(tiny_toml), "--out", str(out), "--no-progress"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith("jaxdrill: the simulation failed: ") and "reduce dt" in line
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and "reduce dt" in s["error"]
    assert not (out / "result.csv").exists() and (out / "previous" / "result.csv").exists()
    assert not list(out.glob(".partial-*"))
    monkeypatch.undo()
    assert main(["simulate", str(tiny_toml), "--out", str(out), "--no-progress",
                 "--no-plots"]) == 0
    assert not (out / "previous").exists()
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"


@pytest.mark.parametrize("error, words", [
    (RuntimeError("boom"), "unexpected error (RuntimeError): boom (rerun with "
                           "JAXDRILL_TRACEBACK=1"),
    (MemoryError(), "out of memory (use fewer elements"),
    (KeyboardInterrupt(), "interrupted"),
])
def test_any_failure_is_one_line(tiny_toml, tmp_path, monkeypatch, capsys, error, words):
    from jaxdrill.scenario import Scenario

    def raises(self, **kw):
        raise error

    monkeypatch.setattr(Scenario, "run_simulation", raises)
    rc = main(["simulate", str(tiny_toml), "--out", str(tmp_path / "o"), "--no-progress"])
    assert rc == (130 if isinstance(error, KeyboardInterrupt) else 2)
    assert words in _one_line(capsys.readouterr().err)
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["status"] == "failed"


def test_bad_paths_and_options_are_one_line(tiny_toml, tmp_path, capsys):
    afile = tmp_path / "a.txt"
    afile.write_text("x")
    cases = [
        (["simulate", str(tiny_toml), "--out", str(afile)], "is a file; give a folder"),
        (["simulate", str(tiny_toml), "--out", str(afile / "sub")], "as a parent"),
        (["simulate", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")],
         "scenario file not found"),
        (["simulate", str(tiny_toml), "--out", str(tmp_path / "o"), "--dt", "0.5"],
         "larger than the output interval"),
        (["calibrate", str(tmp_path / "none.toml")], "none.toml"),
        (["tnd", "calibrate", "--csv", str(tmp_path / "no.csv"), "--survey", "s.csv",
          "--string", str(tmp_path / "no_string.csv"), "--shoe-md", "100"], "no.csv: no such file"),
        (["sweep", str(tmp_path / "none.toml"), "--out", str(tmp_path / "s")],
         "sweep file not found"),
    ]
    for argv, words in cases:
        rc = main(argv)
        line = _one_line(capsys.readouterr().err)
        assert rc == 2 and words in line, (argv, line)


def test_stubs_list_every_command_without_loading_them(capsys):
    """`jaxdrill --help` registers the commands as stubs: their names and help are listed."""
    ap = build_parser("")
    text = ap.format_help()
    for name in ("simulate", "sweep", "hydraulics", "import-seed", "tnd", "calibrate", "cache"):
        assert name in text
    assert main(["cache"]) == 0
    assert "compilation cache" in capsys.readouterr().out
