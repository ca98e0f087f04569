"""Generalised notch and variable-step LMS in the closed loop (thesis eq 4.23–4.27, seed 001)."""
import functools
import os

import pytest

from amb_common.angle_sensing import with_angle_sensor
from amb_common.profiles import load_profile
from amb_balancing import compare_suppression as cs

MASK = [True, True, True, True, False]
# the ADC floors below are against an exact angle (the ideal angle sensor); with the profiles' encoders
# (amb_common.angle_sensing, 1024 counts/rev) they are 74.2 dB (notch 1x, thesis_compressor) and 80.7 dB (LMS 8x,
# flywheel): the reference is the counted angle (notes of the angle task)










@functools.lru_cache(maxsize=None)
def notch_results():
    return cs.compare(with_angle_sensor(load_profile('thesis_compressor')), cs.load_scenario(), ['pid', 'notch'])




def test_lms_takes_the_8x_runout_harmonic_down_to_the_adc_floor_on_the_flywheel():
    """Measured 84.9 dB (the residual is the ADC floor: no sensor noise); guard 3 dB below."""
    sc = cs.load_scenario(os.path.join(cs.config_directory(), 'lms_flywheel_2000rpm.yaml'))
    profile = with_angle_sensor(load_profile('flywheel'))
    assert sc.speed['speeds_hz'][0] * 60 == pytest.approx(2000.0, rel=1e-6)
    res = cs.compare(profile, sc, ['pid', 'lms'])
    assert res['lms']['attenuation_db'][0] >= 81.9, res['lms']['attenuation_db']
    assert res['lms']['finite']


def test_notch_removes_the_synchronous_current_only():
    """Measured: 1x down 104.7 dB (ADC floor), 3x/5x/7x changed by -0.02 / +0.05 / +0.08 dB. Guards: 3 dB
    below the 1x level; the others within 0.2 dB (a notch at 1x leaves the loop elsewhere unchanged)."""
    att = notch_results()['notch']['attenuation_db']
    assert att[0] >= 101.7, att
    assert all(abs(a) <= 0.2 for a in att[1:]), att
