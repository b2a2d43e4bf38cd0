"""Real data (DSATS sample 1, 1 Hz): the loss gradient agrees with finite differences; the
CLI config errors are clear. Assumed string and depth: datasets/calibration/."""

import os

import numpy as np
import pytest

from calibration import cli_calibrate as cli
from calibration.params import ConfigError

HERE = os.path.dirname(__file__)
CFG = os.path.join(HERE, "..", "datasets", "calibration", "dsats_rotating.toml")


@pytest.fixture(scope="module")
def problem():
    cfg = cli.load_config(CFG)
    cfg["window"] = [cli.window_entry({"name": "short", "start_s": 44900, "end_s": 44930,
                                       "hole_depth_m": 560})]
    cfg["fit"]["spinup"] = 10.0
    prob, _, _ = cli.build_problem(cfg)
    return prob


@pytest.mark.slow
def test_gradient_matches_finite_differences(problem):
    ps = problem.pset
    z = ps.to_free(np.array([1.5e5, 0.2, 0.5]))
    v, g = problem.value_and_grad(z)
    assert np.isfinite(v) and np.all(np.isfinite(g))
    for i in range(ps.p):
        h = 1e-4
        e = np.zeros(ps.p)
        e[i] = h
        fd = (problem.loss(z + e) - problem.loss(z - e)) / (2 * h)
        assert g[i] == pytest.approx(fd, rel=1e-3, abs=1e-6 * max(1.0, abs(v)))
    # forward-mode Jacobian gives the same gradient (J^T r / n)
    r = problem.residual(z)
    J = problem.jacobian(z)
    np.testing.assert_allclose(J.T @ r / problem.n_used, g, rtol=1e-6, atol=1e-9)


@pytest.mark.slow
def test_jacobian_columns_match_central_differences(problem):
    """Block weight (an output offset: its column skips the simulation), friction and damping
    columns, each against a central difference of the residual."""
    ps = problem.pset
    assert "block_weight" in ps.names
    z = ps.to_free(np.array([1.5e5, 0.2, 0.5]))
    r, J = problem.residual_and_jacobian(z)
    np.testing.assert_allclose(r, problem.residual(z), rtol=1e-12, atol=1e-12)
    for i in range(ps.p):
        e = np.zeros(ps.p)
        e[i] = 1e-5
        fd = (problem.residual(z + e) - problem.residual(z - e)) / 2e-5
        scale = np.linalg.norm(fd)
        assert scale > 0
        assert np.linalg.norm(J[:, i] - fd) <= 1e-4 * scale, ps.names[i]


def _cfg(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text.replace("DATA", os.path.abspath(os.path.join(HERE, "..", "datasets"))))
    return str(p)


BASE = """scenario = "DATA/calibration/dsats_assumed_string.toml"
[log]
format = "dsats"
path = "DATA/dsats_sample1/SampleData1.csv"
bit_depth_m = 550
[[window]]
start_s = {t0}
end_s = {t1}
[[channel]]
name = "{ch}"
[fit]
parameters = ["{par}"]
"""


@pytest.mark.parametrize("kw, err, match", [
    (dict(t0=44900, t1=44930, ch="hookload", par="mu_k.bogus"), ConfigError,
     "unknown parameter name 'mu_k.bogus'"),
    (dict(t0=44900, t1=99999, ch="hookload", par="mu_k"), ConfigError, "outside the log"),
    (dict(t0=44900, t1=44930, ch="bit_rpm", par="mu_k"), KeyError, "bit_rpm"),
])
def test_bad_config(tmp_path, kw, err, match):
    cfg = cli.load_config(_cfg(tmp_path, BASE.format(**kw)))
    with pytest.raises(err, match=match):
        cli.build_problem(cfg)


def test_cli_main_reports_error(tmp_path, capsys):
    path = _cfg(tmp_path, BASE.format(t0=1, t1=2, ch="hookload", par="nope"))
    assert cli.main([path, "--no-progress"]) == 2
    assert "unknown parameter name" in capsys.readouterr().err


def test_prior_from_config(tmp_path):
    head = BASE.format(t0=44900, t1=44930, ch="hookload", par="mu_k")
    prob, _, _ = cli.build_problem(cli.load_config(
        _cfg(tmp_path, head + "prior = { mu_k = [0.2, 0.05] }\n")))
    assert prob.prior == {"mu_k": (0.2, 0.05)}
    with pytest.raises(ConfigError, match=r"fit.priors: unknown field"):
        cli.build_problem(cli.load_config(_cfg(tmp_path, head + "priors = {}\n")))
    with pytest.raises(ConfigError, match="sd > 0"):
        cli.build_problem(cli.load_config(_cfg(tmp_path, head + "prior = { mu_k = [0.2, 0] }\n")))


@pytest.mark.slow
def test_cli_run_writes_report(tmp_path, problem):
    """``jaxdrill calibrate`` end to end on the fixture's window (its compiled functions are
    reused): the report, result JSON and a figure are written and agree with the fit."""
    import json

    ds = os.path.abspath(os.path.join(HERE, "..", "datasets"))
    text = f"""scenario = "{ds}/calibration/dsats_assumed_string.toml"
[log]
format = "dsats"
path = "{ds}/dsats_sample1/SampleData1.csv"
bit_depth_m = 550
bit_depth_at_s = 44900
[[window]]
name = "short"
start_s = 44900
end_s = 44930
hole_depth_m = 560
[[channel]]
name = "hookload"
huber = 3
[[channel]]
name = "torque"
huber = 3
[fit]
parameters = {problem.pset.names!r}
optimiser = "lm"
max_iter = 2
spinup_s = 10
"""
    p = tmp_path / "c.toml"
    p.write_text(text.replace("'", '"'))
    out = tmp_path / "report"
    args = cli.build_parser().parse_args([str(p), "--out", str(out), "--no-progress"])
    res = cli.run(args)["result"]
    md = (out / "report.md").read_text()
    for name in problem.pset.names:
        assert f"| {name} |" in md
    saved = json.loads((out / "result.json").read_text())
    assert saved["names"] == problem.pset.names
    np.testing.assert_allclose(saved["value"], res.x)
    assert saved["loss"] < saved["loss0"]
    assert list(out.glob("window_*.png"))
