"""How long a balancing capture must be: from the harmonic fit's own standard error (issue #13 item 3). ROS-free.

The zero-current identification and its self-calibrations (:mod:`amb_balancing.procedure`,
:mod:`amb_balancing.self_calibration`) turn 1× phasors into unbalance.  Sensor noise puts an error into
every phasor, and a fixed capture length gives a noise error that depends on the rig's noise, speed and
unbalance: 20 revolutions leave p95 3.5 % on thesis_compressor at 250 Hz with 1 µm noise, 80 give 1.9 %
(README, campaigns).  So by default every capture is extended until the phasors it feeds the
identification are known to a declared relative standard error.

The measure (:func:`relative_stderr`)
-------------------------------------
The harmonic fit (:func:`amb_balancing.harmonics.fit_harmonics`, the one fit of every capture) gives the
standard error σ_c of Re and Im of each channel's 1× phasor from its own residual (white noise of rms σ on
N samples: σ·sqrt(2/N)).  A capture's relative standard error is

    r = sqrt(mean_c σ_c²) / sqrt(mean_c |v_c|²)        over the four radial channels xa, xb, ya, yb,

v the phasor vector the identification takes from it:

* the zero-current capture: its own 1× displacement (the synchronous response s; the orbit's x/y gain
  ratio ρ = |Y/X| comes from it too);
* an injection capture: its displacement difference against the zero-current capture (ΔS, a column of
  M), against its own standard error (the reference's is the rule above);
* the slow-roll (PID) capture: the runout it estimates, R = H_r⁻¹·(S − G·U), corrects the zero-current
  phasor, so its error counts against that: |v| = |s|/g with g = ‖H_r⁻¹‖_F/√2, the rms gain of H_r⁻¹ for
  noise alike on both planes (H_r the loop's runout map; −I, g = 1, for a second zero-current speed).

Displacement only: the sensor noise is white where it is measured, so σ_c = σ·sqrt(2/N) holds (16
captures of 20 revolutions, 1 µm: scatter 0.03–0.07 µm per component, fit 0.036–0.047 µm).  The coil
current's residual is the PID's shaping of that noise, mostly above 1× (derivative action), so its
white-noise σ_c overstates its 1× error about sevenfold (scatter 0.5–0.6 mA, fit 4.3 mA at 250 Hz); its
true error relative to ΔI (≈ 0.15 % at 20 revolutions) is a few % of the displacement's variance, left out.

The target, and why it gives about 1 % identification error (p95)
----------------------------------------------------------------
Û_P ∝ K_i·M⁻¹·s with M = ΔS·ΔI⁻¹ (self_calibration).  To first order, with the maps nearly diagonal per
plane, the relative error of Û_P is
    δs/s + δs/ΔS − δS_inj/ΔS + ½·δρ/ρ + δR/s,
each term a complex Gaussian.  A channel phasor with relative standard error r per component becomes a
forward phasor (X + jY)/2 with r/√2 per component (variance ½·r²).  With every capture at r = t the
variance per component of Û_P/U_P, in units of t², is
    s and its share of ΔS: 2·½ (their relative phase is arbitrary: |1/s + 1/ΔS|² averages 1/|s|² + 1/|ΔS|²)
  + the injection's ΔS: ½
  + ρ (relative error √2·t on the magnitude only, half of it into the bearing's k_i): ¼ per component
  + the slow roll's runout: ½                                                    = 2.25,
so σ_U = 1.5·t per component, and the worst of two planes (a Rayleigh magnitude, P(|z| > x) =
exp(−x²/2σ²)) has p95 σ_U·sqrt(2·ln 40) = 2.72·σ_U = 4.1·t.  :data:`TARGET_RELATIVE_STDERR` t = 0.2 % gives
a noise part of p95 ≈ 0.8 %, well inside the issue's 2 % beside the model's own floor (p95 0.73 % without
noise).  Checks on measured captures (1 µm, 20 revolutions; r = 0.64 % zero-current, 0.75 % injection, 0.55 %
slow roll at 250 Hz): the count predicts rms |δU|/|U| 1.26 % per plane without runout, 8 seeds gave 1.35 %;
at 150 Hz (r ≈ 0.5 %) 0.94 % predicted, 0.83 % measured; the campaign's noise part at 20 revolutions,
sqrt(3.50² − 0.73²) = 3.4 % p95, against 2.6 % predicted: the count is within a factor 1.3, so t = 0.2 %
leaves a noise part of 0.8–1.1 % p95.

The length
----------
σ_c falls as 1/sqrt(N) and the signal does not, so after a capture of n revolutions with r > t the next
one takes ceil(n·(r/t)²·:data:`LENGTH_MARGIN`) revolutions (a fresh capture, replacing the short one), until
r ≤ t.  The first is :data:`PILOT_REVOLUTIONS` (the slow roll's: its own default); the longest
:data:`MAX_CAPTURE_S` of rotation.  At the maximum the capture is used and the entry in the result's
``calibration_report['capture_lengths']`` says ``met: false`` with a warning (``calibration_report['warnings']``),
which the tools print.  A ``revolutions`` given by the user fixes every capture's length (the rule is off).
The rule applies to every calibration: under 'nominal' it bounds the noise part in the same way, but the
nominal model's own error (several %, the rig's k_i, k_x and sensor gain) stays.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

TARGET_RELATIVE_STDERR = 0.002   # r of every capture (module docstring: p95 ≈ 4.1·r ≈ 0.8 % identification error)
PILOT_REVOLUTIONS = 20           # the first capture of an adaptive length
MAX_CAPTURE_S = 10.0             # the longest capture [s of rotation]
LENGTH_MARGIN = 1.1              # the next length: n·(r/t)² times this (r itself is estimated)


def relative_stderr(capture, what: str = 'displacement', reference=None, magnitude: float | None = None) -> float:
    """r of the module docstring for ``capture``'s 1× ``what`` ('displacement' or 'current'): its standard
    error over the rms magnitude of its own phasors, of their difference against ``reference`` (a capture),
    or ``magnitude`` (an rms per channel in the signal's unit).  inf for a zero magnitude; nan if the
    capture carries no standard error."""
    table = capture.displacement_stderr if what == 'displacement' else capture.current_stderr
    if table is None:
        return float('nan')
    se = np.asarray(table, dtype=float)[capture.orders.index(1), :4]
    if magnitude is None:
        v = capture.of(1, what)[:4]
        if reference is not None:
            v = v - reference.of(1, what)[:4]
        magnitude = float(np.sqrt(np.mean(np.abs(v) ** 2)))
    if not magnitude > 0.0:
        return float('inf')
    return float(np.sqrt(np.mean(se ** 2)) / magnitude)


def next_revolutions(revolutions: int, r: float, target: float, margin: float = LENGTH_MARGIN) -> int:
    """Revolutions that bring r to ``target`` (r ∝ 1/sqrt(N)): ceil(n·(r/target)²·margin)."""
    return int(math.ceil(revolutions * (r / target) ** 2 * margin))


@dataclass(frozen=True)
class CaptureLength:
    """Fixed ``revolutions`` (the user's), or None: the adaptive rule with ``target``, ``pilot`` and ``max_s``."""

    revolutions: int | None = None
    target: float = TARGET_RELATIVE_STDERR
    pilot: int = PILOT_REVOLUTIONS
    max_s: float = MAX_CAPTURE_S

    def __post_init__(self):
        if self.revolutions is not None and (isinstance(self.revolutions, bool) or int(self.revolutions) < 1):
            raise ValueError(f'revolutions must be a whole number >= 1 or None (adaptive), got {self.revolutions!r}')
        if not (math.isfinite(self.target) and self.target > 0.0):
            raise ValueError(f'the capture target must be a finite fraction > 0, got {self.target!r}')
        if not (math.isfinite(self.max_s) and self.max_s > 0.0) or int(self.pilot) < 1:
            raise ValueError(f'the capture maximum must be > 0 s and the pilot >= 1 revolution, got '
                             f'{self.max_s!r} s, {self.pilot!r}')

    @property
    def adaptive(self) -> bool:
        return self.revolutions is None

    def max_revolutions(self, speed_hz: float, pilot: int | None = None) -> int:
        return max(int(pilot or self.pilot), int(math.floor(self.max_s * speed_hz)))


def capture(rig, length: CaptureLength, speed_hz: float, control: str, label: str,
            error_of: Callable, log: list | None = None, pilot: int | None = None, fixed: int | None = None,
            **kwargs):
    """One capture of ``rig`` (BalancingRig.capture; ``kwargs`` go to it, e.g. ``injection``).

    Fixed length: ``length.revolutions`` (or ``fixed`` if given, e.g. the slow roll's own).  Adaptive:
    ``pilot`` (default ``length.pilot``) revolutions, then longer captures until ``error_of(capture)`` (r of
    the module docstring) ≤ ``length.target`` or the maximum is reached; each adaptive capture appends
    {label, speed_hz, revolutions, relative_stderr, target, met, attempts[, warning]} to ``log``."""
    if not length.adaptive:
        n = length.revolutions if fixed is None else fixed
        return rig.capture(speed_hz, control, int(n), label=label, **kwargs)
    n = int(pilot or length.pilot)
    n_max = length.max_revolutions(speed_hz, pilot)
    attempts = 0
    while True:
        cap = rig.capture(speed_hz, control, n, label=label, **kwargs)
        attempts += 1
        r = float(error_of(cap))
        exhausted = cap.revolutions < n          # the rig gave fewer than asked (a recording's end): no more
        if not r > length.target or n >= n_max or exhausted:      # met (or no standard error: nan), or no more
            break
        n = min(n_max, max(n + 1, next_revolutions(cap.revolutions, r, length.target)))
    met = bool(r <= length.target)
    entry = {'label': label, 'speed_hz': float(speed_hz), 'revolutions': int(cap.revolutions),
             'relative_stderr': r, 'target': length.target, 'met': met, 'attempts': attempts}
    if math.isnan(r):
        entry['warning'] = f'{label}: the capture carries no standard error: its length is not checked'
    elif not met and exhausted:
        entry['warning'] = (f'{label}: 1× standard error {100 * r:.3g} % of its magnitude with the {cap.revolutions} '
                            f'revolutions the rig has, above the target {100 * length.target:.3g} %: the noise part '
                            f'of the identification error may exceed ~{4.1 * 100 * length.target:.2g} % (p95)')
    elif not met:
        entry['warning'] = (f'{label}: 1× standard error {100 * r:.3g} % of its magnitude after {cap.revolutions} '
                            f'revolutions (the maximum, {length.max_s:g} s), above the target '
                            f'{100 * length.target:.3g} %: the noise part of the identification error may exceed '
                            f'~{4.1 * 100 * length.target:.2g} % (p95)')
    if log is not None:
        log.append(entry)
    return cap
