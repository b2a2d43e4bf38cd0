"""Profile-likelihood vs Gauss-Newton, and optax vs least squares, on the synthetic case of
tests/test_tnd_fit.py (60° build-hold to 3000 m, shoe 1500 m, truth μ_cased 0.22, μ_open 0.31,
block 400 kN, noise 5 kN / 150 N m, seed 42).

    python experiments/tnd_volve/synthetic_profile.py
"""

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from test_tnd_fit import case  # noqa: E402

from calibration import tnd_fit  # noqa: E402
from jaxdrill import tnd  # noqa: E402


def main():
    string, well, pts = case.__wrapped__()
    init = tnd.TnDParams(mu_cased=0.4, mu_open=0.1, mud_density=1300.0, block_weight=2e5)
    names = ("mu_cased", "mu_open", "block_weight")
    t = time.perf_counter()
    ls = tnd_fit.fit(pts, string, well, init, names, profile=names)
    t_ls = time.perf_counter() - t
    t = time.perf_counter()
    ad = tnd_fit.fit(pts, string, well, init, names, optimizer="optax")
    t_ad = time.perf_counter() - t
    print(f"least squares + 3 profiles (17 points each): {t_ls:.1f} s, nfev {ls.nfev}, "
          f"loss {ls.extra['loss']:.10g}")
    print(f"optax adam: {t_ad:.1f} s, {ad.message}, loss {ad.extra['loss']:.10g}")
    print(f"{'parameter':<13}{'lsq value':>12}{'σ_GN':>10}{'profile 95 %':>26}{'σ_prof':>10}"
          f"{'ratio':>7}{'optax - lsq [σ]':>17}")
    for n in names:
        pr = ls.profiles[n]
        print(f"{n:<13}{ls.value[n]:>12.6g}{ls.std[n]:>10.3g}"
              f"{f'[{pr.interval[0]:.6g}, {pr.interval[1]:.6g}]':>26}{pr.sigma_equivalent:>10.3g}"
              f"{pr.sigma_equivalent / ls.std[n]:>7.3f}"
              f"{(ad.value[n] - ls.value[n]) / ls.std[n]:>17.1e}")


if __name__ == "__main__":
    main()
