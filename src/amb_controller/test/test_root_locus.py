"""Seed 003 root-locus design: computed values against the paper's §4.5 numbers (tolerances in the brief)."""
import math

import numpy as np
import pytest

from amb_controller import root_locus as rl

PAPER = rl.PAPER_RESULTS


@pytest.fixture
def plant():
    t = rl.PAPER_TABLE1
    return rl.AxisPlant(t['mass_kg'], t['position_stiffness_n_per_m'], t['current_stiffness_n_per_a'])


def _rel(a, b):
    return abs(a - b) / abs(b)


def test_dominant_poles_match_paper_with_rounded_zeta():
    dp = rl.dominant_poles(0.05, 0.002, zeta_decimals=1)  # the paper rounds ζ = 0.690 to 0.7
    assert dp['zeta'] == pytest.approx(0.7)
    assert _rel(dp['p_a'].real, PAPER['p_a'].real) < 0.01
    assert _rel(dp['p_a'].imag, PAPER['p_a'].imag) < 0.01


def test_dominant_poles_exact_zeta_realise_the_specs():
    dp = rl.dominant_poles(0.05, 0.002)
    zeta = dp['zeta']
    assert math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)) == pytest.approx(0.05, rel=1e-12)  # eq 4
    assert 3.0 / (zeta * dp['wn_rad_s']) == pytest.approx(0.002, rel=1e-12)


def test_bisector_lead_places_poles_and_matches_paper(plant):
    p_a = rl.dominant_poles(0.05, 0.002, zeta_decimals=1)['p_a']
    lead = rl.bisector_lead(plant, p_a)
    poles = rl.continuous_poles(rl.closed_loop(plant, lead, with_amplifier=False))
    assert min(abs(poles - p_a)) / abs(p_a) < 0.01
    assert _rel(lead.zero_rad_s, PAPER['lead_zero_rad_s']) < 0.05
    assert _rel(lead.pole_rad_s, PAPER['lead_pole_rad_s']) < 0.05
    assert _rel(lead.gain_a_per_m, PAPER['lead_gain_a_per_m']) < 0.05


def test_ross_warren_origin_meets_static_error_and_poles(plant):
    p_a = rl.dominant_poles(0.05, 0.002, zeta_decimals=1)['p_a']
    rw = rl.ross_warren_lead(plant, p_a, 5.0)
    assert rw.gain_a_per_m * plant.current_stiffness_n_per_a / plant.position_stiffness_n_per_m == \
        pytest.approx(5.0)  # e_p = A_c k_i / k_x (eq 10)
    poles = rl.continuous_poles(rl.closed_loop(plant, rw, with_amplifier=False))
    assert min(abs(poles - p_a)) / abs(p_a) < 1e-6
    # eq 12's λ and the §4.5 intermediate numbers do not depend on the vertex choice
    assert rw.info['lambda_deg'] == pytest.approx(PAPER['rw_lambda_deg'], abs=0.5)
    assert _rel(rw.info['kr_target'], PAPER['rw_kr']) < 0.01
    assert _rel(rw.info['kr_pa_plant'], PAPER['rw_kr_pa']) < 0.01


def test_ross_warren_paper_construction_reproduces_gd(plant):
    p_a = rl.dominant_poles(0.05, 0.002, zeta_decimals=1)['p_a']
    rw = rl.ross_warren_lead(plant, p_a, 5.0, construction='paper')
    assert rw.info['lambda_deg'] == pytest.approx(PAPER['rw_lambda_deg'], abs=0.5)
    assert _rel(rw.zero_rad_s, PAPER['rw_zero_rad_s']) < 0.05
    assert _rel(rw.pole_rad_s, PAPER['rw_pole_rad_s']) < 0.05
    assert _rel(rw.gain_a_per_m, PAPER['rw_gain_a_per_m']) < 0.05
    poles = rl.continuous_poles(rl.closed_loop(plant, rw, with_amplifier=False))
    assert min(abs(poles - p_a)) / abs(p_a) < 0.01
    # ... but the printed G_D does not deliver e_p = 5 (it gives ≈ 3.4): documented discrepancy
    assert 3.0 < rw.info['static_error'] < 3.8


def test_paper_gc_overshoots_and_prefilter_meets_specs(plant):
    paper = rl.LeadCompensator(PAPER['lead_gain_a_per_m'], PAPER['lead_zero_rad_s'], PAPER['lead_pole_rad_s'])
    s = rl.step_metrics(rl.closed_loop(plant, paper, with_amplifier=False), settling_band=0.02)
    assert 0.11 < s['overshoot'] < 0.15 and 2.7e-3 < s['settling_s'] < 3.3e-3  # "~13 %, ~3 ms"
    dp = rl.dominant_poles(0.05, 0.002)
    for comp in (rl.bisector_lead(plant, dp['p_a']), rl.ross_warren_lead(plant, dp['p_a'], 5.0)):
        t = rl.closed_loop(plant, comp, with_amplifier=False)
        assert rl.step_metrics(t)['overshoot'] > 0.05  # the lead zero raises the overshoot
        m = rl.step_metrics(rl.prefilter(plant, comp) * t)
        assert m['overshoot'] <= 0.05 and m['settling_s'] <= 0.002
        assert m['final_value'] == pytest.approx(1.0)


def test_design_with_amplifier_and_delay_places_digital_poles():
    f_ctrl = 20000.0
    plant = rl.AxisPlant(4.5, 4.21e6, 1579.0, amplifier_bandwidth_hz=5000.0, loop_delay_s=1.5 / f_ctrl)
    p_a = rl.dominant_poles(0.05, 0.002)['p_a']
    lead = rl.bisector_lead(plant, p_a, with_amplifier=True)
    t = rl.closed_loop(plant, lead, control_rate_hz=f_ctrl, delay_samples=1)
    poles = rl.continuous_poles(t)
    assert min(abs(poles - p_a)) / abs(p_a) < 0.01
    m = rl.step_metrics(rl.prefilter(plant, lead, loop=t, with_amplifier=True).sample(1 / f_ctrl, 'tustin') * t)
    assert m['overshoot'] <= 0.052 and m['settling_s'] <= 0.002


def test_other_plant_design_hits_requested_poles():
    plant = rl.AxisPlant(2.0, 8.0e5, 120.0)
    dp = rl.dominant_poles(0.10, 0.005)
    for comp in (rl.bisector_lead(plant, dp['p_a']), rl.ross_warren_lead(plant, dp['p_a'], 2.0)):
        poles = rl.continuous_poles(rl.closed_loop(plant, comp, with_amplifier=False))
        assert min(abs(poles - dp['p_a'])) / abs(dp['p_a']) < 1e-3
        assert np.all(poles.real < 0)


def test_discrete_controller_matches_continuous_at_low_frequency(plant):
    p_a = rl.dominant_poles(0.05, 0.002)['p_a']
    lead = rl.bisector_lead(plant, p_a)
    cd = rl.discrete_controller(lead, 10000.0, prewarp_rad_s=abs(p_a))
    w = abs(p_a)
    zc = np.exp(1j * w / 10000.0)
    assert abs(cd(zc) - lead.tf()(1j * w)) / abs(lead.tf()(1j * w)) < 1e-6  # exact at the prewarp frequency
    co = rl.discrete_coefficients(cd)
    assert co['a'][0] == 1.0 and len(co['b']) == 2
    assert sum(co['b']) / sum(co['a']) == pytest.approx(lead.gain_a_per_m)  # DC gain preserved


def test_lag_network_multiplies_static_error(plant):
    p_a = rl.dominant_poles(0.05, 0.002)['p_a']
    rw = rl.ross_warren_lead(plant, p_a, 5.0).with_lag(10.0, 3.0)  # paper: (1 + 10 s)/(1 + 30 s), α = 3
    dc = abs(rw.tf()(0.0) * plant.tf()(0.0))
    assert dc == pytest.approx(15.0)  # e_p → α e_p; finite (no integrator)
    poles = rl.continuous_poles(rl.closed_loop(plant, rw, with_amplifier=False))
    assert min(abs(poles - p_a)) / abs(p_a) < 0.01  # lag barely moves the dominant poles


@pytest.mark.parametrize('kwargs, name', [
    (dict(mass_kg=-1.0), 'mass_kg'),
    (dict(position_stiffness_n_per_m=0.0), 'position_stiffness_n_per_m'),
    (dict(current_stiffness_n_per_a=float('nan')), 'current_stiffness_n_per_a'),
])
def test_bad_plant_raises(kwargs, name):
    args = dict(mass_kg=4.5, position_stiffness_n_per_m=4.21e6, current_stiffness_n_per_a=1579.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        rl.AxisPlant(**args)


@pytest.mark.parametrize('overshoot, settling, name', [(1.0, 0.002, 'overshoot'), (1.5, 0.002, 'overshoot'),
                                                       (0.0, 0.002, 'overshoot'), (0.05, 0.0, 'settling_s'),
                                                       (0.05, -1e-3, 'settling_s')])
def test_bad_specs_raise(overshoot, settling, name):
    with pytest.raises(ValueError, match=name):
        rl.dominant_poles(overshoot, settling)


def test_cli_runs_and_writes(tmp_path, capsys):
    out = tmp_path / 'r.json'
    rc = rl.main(['--mass-kg', '4.5', '--position-stiffness', '4.21e6', '--current-stiffness', '1579',
                  '--overshoot', '0.05', '--settling-s', '0.002', '--static-error', '5',
                  '--amplifier-bandwidth-hz', '5000', '--json', str(out), '--plots', str(tmp_path)])
    assert rc == 0
    text = capsys.readouterr().out
    assert 'paper' in text and '| P_A' in text
    assert out.exists() and (tmp_path / 'root_locus_lead.png').exists() and (tmp_path / 'step_lead.png').exists()
    assert rl.main(['--mass-kg', '-4.5']) == 2
