"""The thesis' measurement chain: how the figures the simulation is compared with were computed on the rig.

Seed 000 §5 (~lines 1066, 1142–1148): the controller board samples at 12.5 kHz and the spectra of Fig 3.10 and
Fig 4.7 are of 1000 samples (80 ms; at 250 Hz exactly 20 revolutions, so the harmonics of the set speed fall on
bins 20, 60, 100, 140 of the 12.5 Hz grid).  The currents are the current-sensor chain's (31 mΩ shunt × 8.2 × 10
into a 16-bit ±10 V ADC, 0.12 mA per count), i.e. the plant's measured currents.

The dB scale (seeds README, "the dB scale of Fig 3.10 and Fig 4.7"): the thesis gives PID's 1× as 2.8 dB beside
a waveform amplitude of about 0.7 A for the same current, so its dB are not re 1 A amplitude; they are
20·log10(2·A / 1 A), A the harmonic's amplitude (a peak-to-peak scale, or an FFT scaled by 2/N twice).  Here:

* :func:`tone_amplitudes`: the complex amplitude A_h (i(t) ≈ Re(A_h·e^{j2πf_h t})) of each tone over the last
  N samples, the DFT at f_h scaled by 2/N (on-bin it is the FFT bin exactly);
* :func:`thesis_db`: 20·log10(2·|A|);
* :func:`waveform_amplitude`: the time-domain amplitude of Fig 3.9 and Fig 4.6, half the peak-to-peak of the
  last N samples.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

THESIS_SAMPLES = 1000
THESIS_RATE_HZ = 12500.0


def last_samples(signal: np.ndarray, n: int = THESIS_SAMPLES) -> np.ndarray:
    signal = np.asarray(signal, dtype=float)
    if signal.shape[0] < n:
        raise ValueError(f'the thesis chain needs {n} samples, the record has {signal.shape[0]}')
    return signal[-n:]


def tone_amplitudes(signal: np.ndarray, sample_rate_hz: float, freqs_hz: Sequence[float],
                    n: int = THESIS_SAMPLES) -> np.ndarray:
    """Complex amplitudes A_h = (2/N)·Σ_k y_k·e^{−j2πf_h·k/f_s} of the last ``n`` samples (module docstring); the
    phase is relative to the window's first sample."""
    y = last_samples(signal, n)
    k = np.arange(n)
    f = np.asarray(freqs_hz, dtype=float)
    return (2.0 / n) * (np.exp(-2j * math.pi * np.outer(f, k) / sample_rate_hz) @ (y - y.mean()))


def thesis_db(amplitude) -> np.ndarray:
    """The thesis' dB of a tone of amplitude |A| [A]: 20·log10(2·|A| / 1 A)."""
    return 20.0 * np.log10(2.0 * np.maximum(np.abs(amplitude), 1e-300))


def amplitude_of_thesis_db(value_db: float) -> float:
    """|A| [A] of a figure on the thesis' dB scale (inverse of :func:`thesis_db`)."""
    return 0.5 * 10.0 ** (float(value_db) / 20.0)


def waveform_amplitude(signal: np.ndarray, n: int = THESIS_SAMPLES) -> float:
    """Half the peak-to-peak of the last ``n`` samples (the amplitude read off a waveform plot)."""
    y = last_samples(signal, n)
    return 0.5 * float(y.max() - y.min())
