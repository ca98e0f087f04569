"""The adaptive capture length (amb_balancing.capture_rule, issue #13 item 3): the fit's standard error against
the closed form σ·sqrt(2/N), the length the rule picks against n* = 2σ²/(t²·|A|²·samples per revolution), and
on simulated rigs: a noisier rig gets longer captures and meets 2 % / 2° where 20 revolutions miss."""
import math

import numpy as np
import pytest

from amb_balancing import balancing as bal
from amb_balancing import capture_rule as cr
from amb_balancing import procedure, rigs
from amb_common.disturbances import RunoutHarmonic, UnbalanceMass
from amb_common.profiles import load_profile

PHASORS = np.array([3e-6 * np.exp(0.4j), 2.5e-6 * np.exp(-1.1j), 3e-6 * np.exp(0.4j - 0.5j * np.pi),
                    2.5e-6 * np.exp(-1.1j - 0.5j * np.pi)])      # xa, xb, ya, yb [m]: a forward orbit


def _signals(n, samples_per_rev, sigma, rng, phasors=PHASORS):
    """n samples of 1× ``phasors`` + a 3× + white noise σ on each channel, against the unwrapped angle."""
    theta = 2.0 * np.pi * np.arange(n) / samples_per_rev + 0.3
    y = np.real(np.outer(np.exp(1j * theta), phasors)) + 0.4e-6 * np.cos(3 * theta)[:, None]
    return theta, y + sigma * rng.standard_normal(y.shape)


class SyntheticRig:
    """A BalancingRig whose captures are synthetic: known phasors, white noise σ, ``samples_per_rev``."""

    def __init__(self, sigma, samples_per_rev, seed=0):
        self.sigma, self.spr, self.rng = sigma, samples_per_rev, np.random.default_rng(seed)
        self.touched_down, self.captures = False, []

    def capture(self, speed_hz, control='pid', revolutions=20, label='', min_revolutions=None, settle_s=None):
        theta, y = _signals(int(math.ceil(revolutions * self.spr)) + 2, self.spr, self.sigma, self.rng)
        self.captures.append(revolutions)
        return bal.capture_from_arrays(np.column_stack([y, y[:, :1]]), 0.1 * y, theta, control='zero_current',
                                       min_revolutions=revolutions, max_revolutions=revolutions,
                                       speed_hz=speed_hz, label=label)

    def attach(self, plane, mass_kg, angle_rad, radius_m=0.0):
        raise NotImplementedError


def test_the_fit_standard_error_is_sigma_sqrt_2_over_n_and_the_phasor_scatters_by_it():
    rng = np.random.default_rng(4)
    sigma, spr, revs = 1e-6, 37.3, 40
    caps = []
    for _ in range(300):
        theta, y = _signals(int(revs * spr) + 2, spr, sigma, rng)
        caps.append(bal.capture_from_arrays(y, y, theta, min_revolutions=revs, max_revolutions=revs))
    n = caps[0].n_samples
    closed = sigma * math.sqrt(2.0 / n)
    se = np.array([c.displacement_stderr[0] for c in caps])               # the fit's, from its residual
    assert np.mean(se) == pytest.approx(closed, rel=0.01)
    err = np.array([c.of(1) - PHASORS for c in caps])                     # the scatter it stands for
    assert np.std(err.real) == pytest.approx(closed, rel=0.1)
    assert np.std(err.imag) == pytest.approx(closed, rel=0.1)
    r = cr.relative_stderr(caps[0])
    rms_a = math.sqrt(np.mean(np.abs(PHASORS) ** 2))
    assert r == pytest.approx(closed / rms_a, rel=0.05)
    # against a reference capture: the difference's magnitude; a given magnitude: that one
    assert cr.relative_stderr(caps[0], reference=caps[1]) > 10 * r
    assert cr.relative_stderr(caps[0], magnitude=2 * rms_a) == pytest.approx(r / 2, rel=0.05)


@pytest.mark.parametrize('sigma, spr', [(1e-6, 50.0), (2e-6, 50.0), (1e-6, 83.3), (0.5e-6, 20.0), (0.05e-6, 50.0)])
def test_the_adaptive_length_is_the_closed_form_one(sigma, spr):
    """n* = 2σ²/(t²·|A|²·spr) revolutions make σ·sqrt(2/N)/|A| = t; the rule lands between n* and
    1.1·n*·(1 + the pilot's estimation error), and twice the noise takes four times the revolutions."""
    length = cr.CaptureLength(target=0.004)
    rig = SyntheticRig(sigma, spr, seed=int(sigma * 1e7 + spr))
    log = []
    cap = cr.capture(rig, length, 400.0, 'zorc', 'zc', cr.relative_stderr, log)     # maximum 4000 revolutions
    rms_a = math.sqrt(np.mean(np.abs(PHASORS) ** 2))
    n_star = 2.0 * sigma ** 2 / (length.target ** 2 * rms_a ** 2 * spr)
    assert log[0]['met'] and log[0]['relative_stderr'] <= length.target
    assert rig.captures[0] == cr.PILOT_REVOLUTIONS
    if n_star > cr.PILOT_REVOLUTIONS:
        assert n_star <= cap.revolutions <= 1.25 * n_star, (cap.revolutions, n_star)
        assert log[0]['attempts'] == 2
    else:                                           # the pilot already meets it
        assert cap.revolutions == cr.PILOT_REVOLUTIONS and log[0]['attempts'] == 1


def test_the_maximum_is_declared_and_warned_about():
    length = cr.CaptureLength(target=1e-4, max_s=3.0)
    rig = SyntheticRig(1e-6, 50.0)
    log = []
    cap = cr.capture(rig, length, 100.0, 'zorc', 'zc', cr.relative_stderr, log)
    assert cap.revolutions == 300 == length.max_revolutions(100.0)
    assert not log[0]['met'] and 'the maximum, 3 s' in log[0]['warning']


def test_a_rig_with_no_more_revolutions_stops_with_a_warning():
    """A recording (BagRig) gives what it has: asking for more ends the extension instead of looping."""
    class Recording(SyntheticRig):
        asked: list = []

        def capture(self, speed_hz, control='pid', revolutions=20, label='', min_revolutions=None, settle_s=None):
            self.asked.append(revolutions)
            return super().capture(speed_hz, control, min(revolutions, 30), label)

    rig = Recording(1e-6, 50.0)
    log = []
    cap = cr.capture(rig, cr.CaptureLength(target=0.004), 100.0, 'zorc', 'zc', cr.relative_stderr, log)
    assert cap.revolutions == 30 and rig.asked[0] == 20 and rig.asked[1] > 30 and len(rig.asked) == 2
    assert not log[0]['met'] and 'the 30 revolutions the rig has' in log[0]['warning']


def test_given_revolutions_are_honoured():
    rig = SyntheticRig(5e-6, 50.0)
    log = []
    cap = cr.capture(rig, cr.CaptureLength(37), 100.0, 'zorc', 'zc', cr.relative_stderr, log)
    assert rig.captures == [37] and cap.revolutions == 37 and log == []
    cr.capture(rig, cr.CaptureLength(37), 30.0, 'pid', 'slow', cr.relative_stderr, log, fixed=10)
    assert rig.captures[-1] == 10
    with pytest.raises(ValueError, match='revolutions'):
        cr.CaptureLength(0)


# ------------------------------------------------------------------------------- on simulated rigs
MASSES = (('A', 596e-6, -140.0), ('B', 559e-6, -125.0))
# not the campaign's draws: unequal bearings and channels; 250 Hz with 1.5 µm noise, runout and the slow roll,
# 150 Hz with 2.5 µm and no runout
TRUTH = {'truth.current_stiffness_n_per_a': ['+7%', '-4%'], 'truth.position_stiffness_n_per_m': ['-6%', '+3%'],
         'truth.sensor_gain': [1.03, 0.97, 1.01, 1.04, 1.0]}
CASES = [(250.0, 1.5e-6, 'slow_roll', 11), (150.0, 2.5e-6, 'none', 12)]


def _worst(err):
    return max(v['vec_err'] for v in err.values()), max(abs(v['deg_err']) for v in err.values())


@pytest.mark.parametrize('speed, noise, comp, seed', CASES, ids=[f'{c[0]:g}Hz-{c[1] * 1e6:g}um-{c[2]}' for c in CASES])
def test_a_noisier_rig_gets_longer_captures_and_meets_2_percent_where_20_revolutions_miss(speed, noise, comp, seed):
    profile = load_profile('thesis_compressor')
    r = profile.correction_radius_m
    masses = [UnbalanceMass(p, m, math.radians(a), r) for p, m, a in MASSES]
    truth = bal.Unbalance.from_masses(masses)
    runout = [RunoutHarmonic('A', 1, 0.5e-6, 0.7), RunoutHarmonic('B', 1, 0.5e-6, -2.0),
              RunoutHarmonic('A', 3, 3e-6, 0.3), RunoutHarmonic('B', 3, 3e-6, 1.1)] if comp == 'slow_roll' else []
    def run(revolutions, sigma, run_seed):
        rig = rigs.InProcessRig(profile, masses, runout, seed=run_seed, settle_s=0.15,
                                plant_parameters={**TRUTH, 'imperfections.sensor.noise_rms_m': sigma})
        res = procedure.balance_without_trial_weights(rig, profile, speed, 'zorc', compensation=comp,
                                                      revolutions=revolutions, calibration='response')
        rep = res.calibration_report
        err = _worst(bal.compare(res.identified, truth))
        print(revolutions, sigma, run_seed, err, [(e['label'], e['revolutions'], round(100 * e['relative_stderr'], 3))
                                                  for e in rep.get('capture_lengths', [])])
        return err, rep

    # 20 revolutions on three seeds of this rig: the noise's error is a draw, so the worst of three must miss
    fixed = [run(20, noise, seed + k) for k in range(3)]
    assert all('capture_lengths' not in rep for _, rep in fixed)     # given revolutions: the rule is off
    assert max(err[0] for err, _ in fixed) > 0.02
    adaptive, rep = run(None, noise, seed)
    assert adaptive[0] <= 0.02 and adaptive[1] <= 2.0                # the rule meets 2 % / 2°
    assert all(e['met'] and e['relative_stderr'] <= cr.TARGET_RELATIVE_STDERR for e in rep['capture_lengths'])
    assert rep['warnings'] == []
    # the noise sets the length: half the noise, about a quarter of the revolutions (r ∝ σ/sqrt(N))
    _, quiet_rep = run(None, noise / 2, seed)
    for loud, quiet in zip(rep['capture_lengths'], quiet_rep['capture_lengths']):
        assert loud['label'] == quiet['label']
        if quiet['revolutions'] > 2 * cr.PILOT_REVOLUTIONS:
            assert 3.0 <= loud['revolutions'] / quiet['revolutions'] <= 5.3, (loud, quiet)


def test_the_procedure_extends_captures_through_the_protocol_only():
    """Any BalancingRig: the rule asks capture(speed, control, revolutions, label) only, the pilot first, then
    one longer capture; the slow roll's error is counted through the runout map against the zero-current 1×."""
    profile = load_profile('thesis_compressor')
    r = profile.correction_radius_m
    masses = [UnbalanceMass(p, m, math.radians(a), r) for p, m, a in MASSES]
    inner = rigs.InProcessRig(profile, masses, [RunoutHarmonic('A', 1, 0.5e-6, 0.7)], seed=21,
                              plant_parameters={'imperfections.sensor.noise_rms_m': 1e-6})
    calls = []

    class ProtocolOnly:
        touched_down = property(lambda self: inner.touched_down)
        captures = property(lambda self: inner.captures)

        def capture(self, speed_hz, control='pid', revolutions=20, label='', min_revolutions=None, settle_s=None):
            calls.append((speed_hz, control, revolutions))
            return inner.capture(speed_hz, control, revolutions, label, min_revolutions, settle_s)

        def attach(self, plane, mass_kg, angle_rad, radius_m=0.0):
            inner.attach(plane, mass_kg, angle_rad, radius_m)

    rig = ProtocolOnly()
    assert isinstance(rig, procedure.BalancingRig)
    res = procedure.balance_without_trial_weights(rig, profile, 250.0, 'zorc', 'slow_roll')
    lengths = res.calibration_report['capture_lengths']
    assert [c[:2] for c in calls] == [(250.0, 'zorc')] * 2 + [(30.0, 'pid')] * 2
    assert calls[0][2] == cr.PILOT_REVOLUTIONS and calls[2][2] == 10            # the pilots (the slow roll's own)
    assert [e['revolutions'] for e in lengths] == [calls[1][2], calls[3][2]]
    assert all(e['met'] for e in lengths) and res.capture.revolutions == calls[1][2]
    # the slow roll's r: its standard error through H_r⁻¹ (rms gain ‖H_r⁻¹‖_F/√2) against the zero-current 1×
    slow = res.slow_roll
    h = bal.pid_loop_response(profile, 30.0).runout_to_sensor
    gain = np.linalg.norm(np.linalg.inv(h)) / math.sqrt(2.0)
    zc = math.sqrt(np.mean(np.abs(res.capture.of(1)[:4]) ** 2))
    se = math.sqrt(np.mean(slow.displacement_stderr[0, :4] ** 2))
    assert lengths[1]['relative_stderr'] == pytest.approx(se * gain / zc, rel=1e-9)
