"""CLI: `python -m calibration.cli_tnd calibrate` end to end on a synthetic CSV log.

The CSV is made from the model itself (μ = 0.25 cased and open, no noise) on the Volve survey
and tubular, as stands of pick-up and slack-off in field units (ft, klbf); the CLI must read it
through the channel map, segment it and recover μ within 0.02 (the segmentation medians carry
the block-speed smoothing, so not exactly), and write the report files.
"""

import argparse
import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from calibration import cli_tnd, tnd_fit, witsml
from jaxdrill import tnd
from jaxdrill.string import Bit, DrillString

DATA = Path(__file__).resolve().parents[1] / "datasets" / "volve_f9a_2016"


def test_cli_calibrate_csv(tmp_path):
    survey = witsml.read_trajectory(DATA / "trajectory.xml")
    comps = witsml.read_tubular(DATA / "tubular_1.xml").components
    string = tnd.TnDString.from_drill_string(DrillString(comps, Bit(0.2159)), 30.0)
    well = tnd.Wellbore.from_survey(survey, shoe_md=941.0)
    p = tnd.TnDParams(0.25, 0.25, 1000.0, block_weight=3e5)
    t, blk, bd, codes = [], [], [], []
    time, depth, pos = 0.0, 400.0, 5.0
    for k in range(6):  # stands: slips 30 s, pick-up 25 m at 0.5 m/s, slips, slack-off 25 m
        for mode, v in (("slips", 0.0), ("pickup", 0.5), ("slips", 0.0), ("slackoff", -0.5)):
            for _ in range(30 if mode == "slips" else 50):
                time += 1.0
                depth -= v
                pos += v
                t.append(time), blk.append(pos), bd.append(depth)
                codes.append(tnd_fit.MODE_CODES.get(mode, -1))
        depth += 60.0
    codes = np.array(codes)
    hl = np.asarray(tnd_fit.predict(p, string, well, jnp.array(bd), np.maximum(codes, 0)))
    hl = np.where(codes < 0, 3e5, hl)
    rpm = np.zeros(len(t))
    csv = tmp_path / "log.csv"
    with open(csv, "w") as f:
        f.write("TIME,BPOS,HKLD,BITD,RPM\n")
        for row in zip(t, blk, hl, bd, rpm):
            f.write(f"{row[0]},{row[1] / 0.3048},{row[2] / 4448.2216152605},"
                    f"{row[3] / 0.3048},{row[4]}\n")
    out = tmp_path / "rep"
    rc = cli_tnd.main(["calibrate", "--csv", str(csv), "--map", "index=TIME:s",
                       "block_position=BPOS:ft", "hookload=HKLD:klbf", "bit_depth=BITD:ft",
                       "rotary_speed=RPM:rpm", "--survey", str(DATA / "trajectory.xml"),
                       "--string", str(DATA / "tubular_1.xml"), "--shoe-md", "941",
                       "--block-weight", "3e5", "--fit", "mu_cased,mu_open",
                       "--element-length", "30",
                       "--out", str(out)])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert abs(s["fitted"]["mu_cased"] - 0.25) < 0.02
    assert abs(s["fitted"]["mu_open"] - 0.25) < 0.02
    for f in ("broomstick.png", "residuals.png", "broomstick.csv", "points.csv"):
        assert (out / f).stat().st_size > 0


def test_add_parser_registers_tnd():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="command")
    cli_tnd.add_parser(sub)
    a = ap.parse_args(["tnd", "calibrate", "--witsml", "x", "--fit", "mu_cased"])
    assert a.func is cli_tnd.run and a.fit == "mu_cased"
    with pytest.raises(SystemExit):
        cli_tnd.run(ap.parse_args(["tnd", "calibrate"]))  # neither --witsml nor --csv
