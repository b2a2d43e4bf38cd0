"""Multi-blade bit: the rock-surface transport state against the regenerative delay equation
(Richard, Germay & Detournay 2007), solved by the method of steps in scipy."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jaxdrill as jd
from jaxdrill.examples import straight_well
from jaxdrill.model import place
from jaxdrill.units import to_si as si

NB, OMEGA, V, K_WOB = 2, 8.0, si(30.0, "m_per_h"), 2e6
T0, T_END = 1.0, 12.0  # rotate 1 s off the (touching) bottom, then push at V


def _model(cells, blade_angles=None):
    """A 100 m collar on a vertical hole (one axial degree of freedom): no wall friction and no
    bit torque, so the bit turns exactly at the top-drive speed and only the axial delay law
    acts."""
    string = jd.DrillString([jd.Collar(100.0, si(8.0, "in"), si(2.8125, "in"), n_elements=1)],
                            jd.Bit(si(8.5, "in"), blades=NB))
    m = jd.build_model(string, straight_well(0.0, 3000.0), k_wob=K_WOB, k_tq=0.0, mu_s_open=0.0,
                       mu_k_open=0.0, mu_s_cased=0.0, mu_k_cased=0.0, c_bh_total=0.0,
                       rayleigh_beta=0.02, surface_cells=cells, blade_angles=blade_angles)
    return place(m)


def _delay_reference(model, y0, ts, gaps=None):
    """m z'' = −k (z − B(t) + u0) − c (z' − B') + W − k_WOB Σ_b (z(t) − z(t − τ_b)),
    τ_b = (angle from the previous blade to blade b) / Ω (all 2π / (n_b Ω) for equal blades);
    z = 0 before the block moves; method of steps, rtol 1e-10."""
    m, k = float(model.mass[0]), float(model.k_axial[0])
    c, w, u0 = float(model.c_axial[0]), float(model.weight[0]), float(y0.u[0])
    taus = [g / OMEGA for g in (gaps or [2 * np.pi / NB] * NB)]
    tau = min(taus)
    segments = []

    def z_at(t):
        for s in segments:
            if s.t_min <= t <= s.t_max:
                return s(t)[0]
        return 0.0

    def cut(t, z, tb):
        return max(z - (z_at(t - tb) if t - tb > T0 else 0.0), 0.0)

    def rhs(t, y):
        z, v = y
        d = sum(cut(t, z, tb) for tb in taus)
        tension = k * (z - V * (t - T0) + u0) + c * (v - V)
        return [v, (-tension + w - K_WOB * d) / m]

    t0, y = T0, [0.0, 0.0]
    while t0 < T_END:
        t1 = min(t0 + tau, T_END)
        sol = solve_ivp(rhs, (t0, t1), y, rtol=1e-10, atol=1e-12, dense_output=True,
                        max_step=tau / 50)
        segments.append(sol.sol)
        t0, y = t1, sol.y[:, -1]
    return K_WOB * np.array([sum(cut(t, z_at(t), tb) for tb in taus) for t in ts])


@pytest.mark.slow
def test_transport_cells_converge_to_the_delay_equation():
    """WOB error (max over 12 s, relative to the peak) falls monotonically as the number of
    transport cells grows: measured 0.35 (1 cell, the core first-order law), 0.099 (16), 0.030
    (256); upwind transport of the kink where cutting starts converges like M^-1/2."""
    ts = np.arange(0.0, T_END, 0.01)
    drive = jd.drive_from_phases([jd.Phase("rotate_off_bottom", T0, 0.0, OMEGA),
                                  jd.Phase("drill", T_END - T0, V, OMEGA)])
    ref = None
    errs = []
    for cells in (1, 16, 256):
        model, y0 = _model(cells)
        if ref is None:
            ref = _delay_reference(model, y0, ts)
        r = jd.simulate(model, drive, T_END, dt=1e-3, y0=y0, ts=ts)
        errs.append(float(np.max(np.abs(np.asarray(r.wob) - ref)) / np.max(ref)))
        # steady drilling: DOC per revolution = ROP / (rev/s) and WOB = k_WOB DOC, any cells
        assert float(r.doc[-1]) == pytest.approx(V / (OMEGA / (2 * np.pi)), rel=1e-3)
        assert float(r.wob[-1]) == pytest.approx(K_WOB * float(r.doc[-1]), rel=1e-3)
    assert errs[0] > errs[1] > errs[2], errs
    assert errs[-1] < 0.04, errs


@pytest.mark.slow
def test_unequal_blades_converge_to_the_two_delay_equation():
    """Two blades 0.8π apart: each cuts the surface the other left 0.8π or 1.2π earlier
    (Richard, Germay & Detournay 2007). Measured WOB error falls with the cells of the
    full-revolution chain: 0.050 (40 cells), 0.020 (320); steady DOC per revolution = ROP / RPS
    still holds."""
    ts = np.arange(0.0, T_END, 0.01)
    drive = jd.drive_from_phases([jd.Phase("rotate_off_bottom", T0, 0.0, OMEGA),
                                  jd.Phase("drill", T_END - T0, V, OMEGA)])
    angles = [0.0, 0.8 * np.pi]
    ref, errs = None, []
    for cells in (40, 320):
        model, y0 = _model(cells, angles)
        if ref is None:
            ref = _delay_reference(model, y0, ts, gaps=[1.2 * np.pi, 0.8 * np.pi])
        r = jd.simulate(model, drive, T_END, dt=1e-3, y0=y0, ts=ts)
        errs.append(float(np.max(np.abs(np.asarray(r.wob) - ref)) / np.max(ref)))
        assert float(r.doc[-1]) == pytest.approx(V / (OMEGA / (2 * np.pi)), rel=1e-3)
    assert errs[0] > errs[1], errs
    assert errs[-1] < 0.03, errs
    with pytest.raises(ValueError, match="blade_angles"):
        _model(4, angles)


def test_bad_surface_cells():
    with pytest.raises(ValueError, match="surface_cells"):
        _model(0)


def test_scenario_file_takes_unequal_blades(tmp_path):
    """[bit] blade_angles_deg / surface_cells reach the model (144° of 40 cells: cell 16)."""
    import re
    from pathlib import Path

    from jaxdrill.scenario import load_scenario

    src = (Path(__file__).parents[1] / "datasets/scenarios/hebron_12in_drill_trip.toml").read_text()
    head, rest = src.split("[bit]", 1)
    bit, tail = rest.split("\n[", 1)
    bit = re.sub(r"\nblades\s*=.*", "", bit)
    src = (head + "[bit]" + bit + "\nblades = 2\nsurface_cells = 40\n"
           "blade_angles_deg = [0.0, 144.0]\n\n[" + tail)
    (tmp_path / "s.toml").write_text(src)
    model = load_scenario(tmp_path / "s.toml").model
    assert model.blade_cells == (0, 16) and model.surface_cells == 40 and model.n_blades == 2
