"""Friction-factor calibration on Volve 15/9-F-9 A (2016), reproducing the README numbers.

    python experiments/tnd_volve/run.py --out experiments/tnd_volve/out

Uses the 5 1/2 in drill-pipe phase of the log (from 16 h after the log start: tubing recovery
before that has a different string) and pick-up / slack-off hookloads only: the rotating
intervals are casing-cutting / set-down operations (hookload at block weight, torque from the
cutter), not off-bottom rotation. Fitted: cased-hole friction factor, block weight and a factor
on the drill-pipe weight (the WITSML tubular gives no weight per length). The open-hole factor is
not fitted: no point reaches the open hole (shoe 941 m, deepest bit depth about 200 m).
Extra arguments go to the CLI, e.g. ``--profile`` (profile-likelihood intervals).
"""

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from calibration import cli_tnd  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "experiments" / "tnd_volve" / "out"))
    a, rest = ap.parse_known_args()  # anything else goes to the CLI (e.g. --profile)
    argv = ["calibrate", "--witsml", str(ROOT / "datasets" / "volve_f9a_2016"),
            "--tubular", "tubular_1.xml", "--fit", "mu_cased,block_weight,weight_factor",
            "--modes", "pickup,slackoff", "--t-start", "16", "--mud-density", "1000",
            "--out", a.out, *rest]
    return cli_tnd.main(argv)


if __name__ == "__main__":
    sys.exit(main())
