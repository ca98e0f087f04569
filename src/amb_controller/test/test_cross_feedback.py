"""Filtered cross-feedback (seed 002 eq 16-27, Table 1) and the complex-coefficient analysis."""
import math

import numpy as np
import pytest

from amb_plant.profiles import load_profile
from amb_controller.cross_feedback import (CROSS_FEEDBACK_PARAMETER_DEFAULTS, RotationModel,
                                           build_cross_feedback, design_cross_feedback, discrete_stability,
                                           double_frequency_bode, g_cr, rhp_count, table1_schedule)


@pytest.fixture(scope='module')
def pump():
    return load_profile('molecular_pump')


@pytest.fixture(scope='module')
def model(pump):
    return RotationModel.from_profile(pump)


def test_symmetric_equivalent_reproduces_eq10_coefficients(pump, model):
    """The profile's 4-DOF rotor has the rotation coefficients of Table 2 (eq 7-10)."""
    own = RotationModel.from_profile(pump.replace(**{k: None for k in ()}))
    p = pump
    k_n = p.position_stiffness_n_per_m * (p.bearing_a_m ** 2 + p.bearing_b_m ** 2)
    k_c = p.current_stiffness_n_per_a * (p.bearing_a_m * p.sensor_a_m + p.bearing_b_m * p.sensor_b_m)
    scale = p.radial_pid.kp / p.extra['seed002.kp']
    assert k_n == pytest.approx(model.k_n, rel=2e-3)
    assert k_c * scale == pytest.approx(model.k_c * model.a_a, rel=2e-3)
    assert own.j_z / own.j_r == pytest.approx(0.0558 / 0.0795)


def test_350hz_crossovers_match_the_paper(model):
    """§4.2: f_n1 = 249 Hz, margin 1.6°; f_p1 = 1.99 Hz, margin -6° (with l_s = l_sb - l_sa)."""
    d = design_cross_feedback(model, 350.0)
    print(d)
    assert d['f_n1_hz'] == pytest.approx(249.0, abs=2.0)
    assert d['gamma_n1_deg'] == pytest.approx(1.6, abs=0.5)
    assert d['f_p1_hz'] == pytest.approx(1.99, abs=0.1)
    assert d['gamma_p1_deg'] == pytest.approx(-6.0, abs=0.5)


def test_other_ls_reading_disagrees_with_the_paper(pump):
    d = design_cross_feedback(RotationModel.from_profile(pump, l_s_reading='sum'), 350.0)
    assert abs(d['f_p1_hz'] - 1.99) > 0.5


def test_z_without_and_with_cross_feedback_at_350hz(model):
    """Eq 20: Z = 0 - (0 + 0 - 0.5 - 0.5) = 1 without; Z = 0 with the Table 1 gains; roots agree."""
    off = double_frequency_bode(model, 350.0)
    assert (off['N_p-'], off['N_n-'], off['N_p+'], off['N_n+'], off['P']) == (0.5, 0.5, 0.0, 0.0, 0)
    assert off['Z'] == 1 and rhp_count(model, 350.0) == 1
    cf = table1_schedule(350.0)
    on = double_frequency_bode(model, 350.0, cf)
    assert on['Z'] == 0 and rhp_count(model, 350.0, cf) == 0


@pytest.mark.parametrize('speed', [50.0, 150.0, 212.0, 250.0, 300.0, 350.0])
def test_bode_criterion_agrees_with_roots(model, speed):
    for cf in (None, table1_schedule(speed)):
        assert double_frequency_bode(model, speed, cf, n=40000)['Z'] == rhp_count(model, speed, cf)


def test_design_reaches_its_margins(model):
    """Eq 22-26 at 350 Hz: the designed gains give the target margins and Z = 0; close to Table 1."""
    d = design_cross_feedback(model, 350.0, gamma_n_deg=20.0, gamma_p_deg=10.0)
    cf = {'k_h_omega': d['k_h_omega'], 'omega_h_hz': d['omega_h_hz'], 'omega_l_hz': 80.0,
          'k_l_omega': d['k_l_omega']}
    assert rhp_count(model, 350.0, cf) == 0
    # nutation: corrected loop at the old crossover sits at the target point e^{j(π+20°)} (low-pass ignored)
    s = 2j * math.pi * d['f_n1_hz']
    g_hf_only = dict(cf, k_l_omega=0.0)
    value = model.open_loop(s, 350.0, g_hf_only)
    assert abs(value - np.exp(1j * math.radians(200.0))) < 0.02
    t1 = table1_schedule(350.0)
    print(f"design at 350 Hz: K_H*W {d['k_h_omega']:.3f} (Table 1 {t1['k_h_omega']:.3f}), "
          f"w_h {d['omega_h_hz']:.1f} Hz ({t1['omega_h_hz']:.1f}), f_p11 {d['f_p11_hz']:.2f} Hz (paper 2.24), "
          f"K_L*W {d['k_l_omega']:.3f} ({t1['k_l_omega']:.3f})")
    assert d['k_h_omega'] == pytest.approx(t1['k_h_omega'], rel=0.1)
    assert d['omega_h_hz'] == pytest.approx(t1['omega_h_hz'], rel=0.05)


def test_discrete_4dof_loop_unstable_without_stable_with(pump):
    off = discrete_stability(pump, 350.0, False)
    assert not off['stable']
    for speed in (20.0, 100.0, 200.0, 212.0, 213.0, 250.0, 300.0, 350.0):
        assert discrete_stability(pump, speed, True)['stable'], speed


def test_plugin_matches_g_cr_in_steady_state(pump):
    plug = build_cross_feedback(pump)
    T = pump.control_period_s
    f = 240.0
    speed = 350.0
    n = int(0.5 / T)
    k = np.arange(n)
    alpha = 1e-6 * np.cos(2 * np.pi * f * k * T)
    span = pump.sensor_a_m + pump.sensor_b_m
    out = np.zeros((n, 5))
    for i in range(n):
        d = np.array([0.0, 0.0, 0.5 * span * alpha[i], -0.5 * span * alpha[i], 0.0])
        out[i] = plug.update(d, 0.0, speed)
    tail = slice(n // 2, n)
    ref = np.exp(2j * np.pi * f * k[tail] * T)
    measured = 2 * np.mean(out[tail, 0] * ref.conj())           # Δi_xa = l_sA K g_cr[α], one sample late
    s = 2j * np.pi * f
    expected = pump.sensor_a_m * plug.scale * g_cr(s, table1_schedule(speed)) * 1e-6 * np.exp(-s * T)
    assert abs(measured - expected) < 0.02 * abs(expected)
    assert np.allclose(out[:, 2:], 0.0)


def test_parameters_and_nan_speed(pump):
    assert CROSS_FEEDBACK_PARAMETER_DEFAULTS['cross_feedback.speed_source'] == 'encoder'
    with pytest.raises(ValueError):
        build_cross_feedback(pump, {'speed_source': 'hall'})
    plug = build_cross_feedback(pump)
    d = np.array([1e-6, -1e-6, 2e-6, -2e-6, 0.0])
    for _ in range(5):
        assert np.allclose(plug.update(d, 0.0, math.nan), 0.0)
