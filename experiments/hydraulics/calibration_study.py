"""Friction and fluid drag from trips at two speeds: more draws of the study in
tests/references/drag_study.py (its docstring says what is made and fitted).

Run: python experiments/hydraulics/calibration_study.py [--fluid obm|viscous] [--noise 1000]
     [--seeds 3] [--speeds 30 150]   (speeds in ft/min)
"""

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from references.drag_study import study  # noqa: E402

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--fluid", choices=("obm", "viscous"), default="obm")
    ap.add_argument("--noise", type=float, default=1000.0)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--speeds", type=float, nargs=2, default=(30.0, 150.0))
    a = ap.parse_args()
    print(json.dumps(study(a.fluid, a.noise, a.seeds, tuple(a.speeds)), indent=2))
