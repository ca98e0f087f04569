"""Closed-loop sensorless ramp (seed 002 §5.2) in-process, on a 10x faster ramp to keep the test short.

The full 20 -> 350 Hz ramp at 1 Hz/s is ``speed_ramp --in-process --speed-source estimator`` (≈2 min);
its figures are in the issue report.  Here 20 -> 350 Hz at 5 Hz/s.  With the seed's ε = 2, k_e = 4 the
estimator's phase detector can follow at most Ω̇ = k_e·ε = 8 rad/s² = 1.27 Hz/s (sin δ = Ω̇/(k_e ε)), so the
fast test uses ε = 8 rad/s, k_e = 8 1/s (limit 10 Hz/s); the steady lag is then Ω̇/k_e = 0.625 Hz and the
0.5 Hz bound is checked on the hold.
"""
import math

import numpy as np
import pytest

from amb_controller.speed_ramp import speed_ramp

RATE = 5.0
K_E = 8.0


@pytest.fixture(scope='module')
def fast_ramp():
    return speed_ramp('molecular_pump', 20.0, 350.0, RATE, hold_s=4.0, window_s=2.0,
                      speed_source='estimator', cross_feedback=True,
                      estimator_params={'epsilon': 8.0, 'k_e': K_E}, log=None)


def test_sensorless_ramp_stays_levitated(fast_ramp):
    assert fast_ramp['touchdowns'] == []


def test_estimate_tracks_with_the_theoretical_lag(fast_ramp):
    rec = fast_ramp['_record']
    t, true, est = rec['time_s'], rec['true_hz'], rec['estimate_hz']
    assert np.all(np.isfinite(est[true > 50.0]))        # locked before 50 Hz
    ramp = (true > 50.0) & (true < 350.0)
    lag = 2 * math.pi * RATE / K_E / (2 * math.pi)
    assert np.max(np.abs(est[ramp] - true[ramp])) <= lag + 0.5
    hold_end = t > t[-1] - 1.0
    assert np.max(np.abs(est[hold_end] - true[hold_end])) <= 0.5


def test_cross_feedback_suppresses_nutation_and_precession(fast_ramp):
    drop = fast_ramp['drop_db']
    print(fast_ramp['peaks_with'], fast_ramp['peaks_without'], drop)
    assert drop['nutation'] >= 15.0
    assert drop['precession'] >= 20.0
    assert fast_ramp['stability_at_end']['with']['stable']
    assert not fast_ramp['stability_at_end']['without']['stable']
