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
