"""The thesis' measurement chain against closed forms: tones of a known signal, the dB scale, the waveform amplitude."""
import math

import numpy as np
import pytest

from amb_balancing import thesis_chain as chain


def test_tones_of_a_known_signal_on_and_off_bin():
    fs, n = 12500.0, 1000
    t = np.arange(3000) / fs
    a1, p1, a3, p3 = 0.69, 0.4, 0.12, -1.1
    y = 0.3 + a1 * np.cos(2 * math.pi * 250 * t + p1) + a3 * np.cos(2 * math.pi * 750 * t + p3)
    amps = chain.tone_amplitudes(y, fs, [250.0, 750.0, 1250.0], n)
    t0 = t[-n]          # phases are relative to the window's first sample
    assert amps[0] == pytest.approx(a1 * np.exp(1j * (2 * math.pi * 250 * t0 + p1)), abs=1e-12)
    assert amps[1] == pytest.approx(a3 * np.exp(1j * (2 * math.pi * 750 * t0 + p3)), abs=1e-12)
    assert abs(amps[2]) < 1e-12
    # on-bin it is numpy's FFT bin scaled by 2/N
    fft = np.fft.rfft(y[-n:]) * 2 / n
    assert amps[0] == pytest.approx(fft[20], abs=1e-12) and amps[1] == pytest.approx(fft[60], abs=1e-12)


def test_the_thesis_db_scale_agrees_with_the_waveform_amplitude():
    """Fig 3.10a's 2.8 dB for PID's 1× is an amplitude of 0.69 A on the scale 20·log10(2A), beside Fig 3.9's
    waveform of about 0.7 A (seeds README)."""
    assert chain.amplitude_of_thesis_db(2.8) == pytest.approx(0.690, abs=1e-3)
    assert chain.thesis_db(chain.amplitude_of_thesis_db(-40.0)) == pytest.approx(-40.0, abs=1e-12)
    fs = 12500.0
    t = np.arange(1000) / fs
    y = 0.69 * np.sin(2 * math.pi * 250 * t)
    # 50 samples a period, the crest half a sample from the nearest: the sampled crest is A·cos(2π·0.5/50)
    assert chain.waveform_amplitude(y) == pytest.approx(0.69 * math.cos(math.pi / 50), rel=1e-12)
    assert chain.thesis_db(chain.tone_amplitudes(y, fs, [250.0])[0]) == pytest.approx(2.8, abs=0.01)


def test_too_short_a_record_is_refused():
    with pytest.raises(ValueError, match='1000 samples'):
        chain.tone_amplitudes(np.zeros(999), 12500.0, [250.0])
