"""Registry of the harmonic-suppression plug-ins: ROS parameters → ErrorPlugin / CommandPlugin lists.

``build_plugins(profile, params)`` takes a flat dict of ROS parameters (missing names take
``SUPPRESSION_PARAMETER_DEFAULTS``, which the controller node declares) and returns
``(error_plugins, command_plugins)`` for ControllerCore.  Parameters:

| name | default | meaning |
| --- | --- | --- |
| suppression.method | none | none, crc, zorc, notch, lms |
| suppression.channels | xa,xb,ya,yb | comma list (or string array) of channels the plug-in acts on |
| suppression.enable_after_s | 0.0 | plug-in passes nothing for this long (counted in control steps) |
| suppression.design_speeds_hz | [250.0] | speeds at which the gain is checked against the exact bound |
| suppression.min_speed_hz | 0.0 | plug-in active from this speed; 0 → 0.9 × min(design speeds) |
| suppression.max_speed_hz | 0.0 | … up to this speed; 0 → 1.1 × max(design speeds) |
| suppression.check_stability | true | refuse a gain outside the bound (closed-loop eigenvalues) |
| suppression.timing | angle | CRC/ZORC line: angle (the sensed one) or set_speed (N = f_s/f_set, thesis ~475) |
| suppression.set_speed_hz | 0.0 | f_set of the set_speed timing; 0 → the one design speed (band, bound at f_set) |

``suppression.timing`` and ``suppression.set_speed_hz`` may be declared by the profile (the rig's timing: thesis_rig);
the parameters win.  The set-speed timing is CRC's and ZORC's; the notch and LMS keep the sensed angle.
| suppression.crc.{gain,cutoff_hz,lead_samples,interp_taps} | 0.2 / 2250 / 0 / 6 | ε, Q corner, C = z^m, interp. |
| suppression.zorc.{gain,q_a,q_b,lead_samples,interp_taps} | 0.3 / 0.25 / 0.5 / 0 / 6 | ε, Q = az + b + az⁻¹, C = z^m |
| suppression.notch.gain | 60.0 | k_f [1/s] (time constant 2/(k_f·\\|S0\\|)) |
| suppression.notch.auto_phase / phase_deg | true / 0.0 | θ_f = −arg S0(jΩ) per channel, or a fixed θ_f |
| suppression.lms.harmonic | 1 | h: the LMS reference is at h × rotor frequency |
| suppression.lms.mu1 | 2.0e-5 | μ1' of eq 18 (μ = f_r·μ1'/(1 − \\|e\\|/e_ref)) |
| suppression.lms.variant | eq18 | eq18, eq17 or fixed (μ = mu1) |
| suppression.lms.gamma | 25.0 | γ of eq 17 |
| suppression.lms.error_ref_m | 0.0 | e_ref; 0 → the profile's backup clearance |
| suppression.lms.phase_compensation | true | advance the reference by −arg S0(jhΩ) |

A bad value raises ValueError naming the parameter; a gain outside its stability bound raises
ValueError giving the bound (suppression_analysis.exact_gain_bound, the exact closed-loop eigenvalue
bound; the thesis' sufficient eq 3.17/3.27 is reported alongside when it applies).

The angle the plug-ins get is the profile's angle sensor's (amb_common.angle_sensing): a plug-in that needs an angle
(CRC and ZORC on the angle timing, the notch, LMS) is refused when the profile declares none, and one acting below a
keyphasor's stated minimum speed is refused (the reader gives no speed there).
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Mapping

import numpy as np

from amb_common.angle_sensing import angle_sensor_of
from amb_common.jit import njit
from amb_common.channels import CHANNELS
from amb_common.profiles import RigProfile
from amb_common.node_parameters import SUPPRESSION_PARAMETER_DEFAULTS
from amb_controller.excitation import SineExcitation, excitation_kernel
from amb_controller.lms import VariableStepLms, lms_kernel
from amb_controller.notch import GeneralisedNotch, PhaseSchedule, default_speed_grid, notch_kernel
from amb_controller.repetitive import ConventionalRepetitive, ZeroPhaseOddRepetitive, crc_kernel, zorc_kernel
from amb_controller import suppression_analysis as sa
from amb_controller.loop_model import FilterSpec, LoopModel

METHODS = ('none', 'crc', 'zorc', 'notch', 'lms')


class StabilityBoundError(ValueError):
    """A gain outside the closed-loop stability bound; ``bound`` holds the limit."""

    def __init__(self, parameter: str, value: float, bound: float, detail: str):
        self.parameter = parameter
        self.value = value
        self.bound = bound
        if bound > 0.0:
            text = f'0 < {parameter} < {bound:.4g}'
        else:
            text = (f'no {parameter} > 0 is stable (bound 0): S0 is out of phase at the harmonics there; '
                    'raise suppression.min_speed_hz / the design speed, or add a phase lead')
        super().__init__(f"parameter '{parameter}' = {value:g} is outside its stability bound: {text} ({detail})")


# ------------------------------------------------------------------------------ the compiled error plug-ins
# Every error plug-in below keeps its state in the arrays of its ``compiled_pack()`` = (kind, fp, ip, st, v1, v2,
# v3, v4, m1, m2) (float / int64 / int64 / 4 × float vectors / 2 × float matrices) and steps with one numba
# kernel of that signature; amb_balancing.compiled_loop calls the same kernels through error_plugin_kernel.
COMPILED_ERROR_PLUGINS = (ZeroPhaseOddRepetitive, ConventionalRepetitive, GeneralisedNotch, VariableStepLms,
                          SineExcitation)


@njit
def error_plugin_kernel(kind, fp, ip, st, v1, v2, v3, v4, m1, m2, error, angle, speed, out):
    """One step of the error plug-in of ``kind`` (1 ZORC, 2 CRC, 3 notch, 4 LMS, 5 excitation; 0: none).

    Its on-disk cache holds the kernels it calls (repetitive, notch, …) as they were when it compiled; it is keyed
    on the source of every module this file imports (amb_common.jit), so an edit of a called kernel recompiles it."""
    if kind == 1:
        zorc_kernel(fp, ip, st, v1, v2, v3, v4, m1, m2, error, angle, speed, out)
    elif kind == 2:
        crc_kernel(fp, ip, st, v1, v2, v3, v4, m1, m2, error, angle, speed, out)
    elif kind == 3:
        notch_kernel(fp, ip, st, v1, v2, v3, v4, m1, m2, error, angle, speed, out)
    elif kind == 4:
        lms_kernel(fp, ip, st, v1, v2, v3, v4, m1, m2, error, angle, speed, out)
    elif kind == 5:
        excitation_kernel(fp, ip, st, v1, v2, v3, v4, m1, m2, error, angle, speed, out)
    else:
        for ch in range(5):
            out[ch] = 0.0


def empty_pack():
    """The pack of an empty plug-in slot (kind 0)."""
    return (0, np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0),
            np.zeros(0), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)))


class DelayedStart:
    """Wraps a plug-in: zero correction (and the plug-in is not fed) for the first ``n_steps`` steps."""

    def __init__(self, plugin, n_steps: int):
        self.plugin = plugin
        self.n_steps = int(n_steps)
        self.name = plugin.name
        self.counter = np.array([0, self.n_steps], dtype=np.int64)   # [steps passed, n_steps] (compiled loop)

    def update(self, error_m, angle_rad, speed_hz):
        if self.counter[0] < self.n_steps:
            self.counter[0] += 1
            return np.zeros(5)
        return self.plugin.update(error_m, angle_rad, speed_hz)

    def reset(self) -> None:
        self.counter[0] = 0
        self.plugin.reset()

    def __getattr__(self, item):
        if item == 'plugin':
            raise AttributeError(item)
        return getattr(self.plugin, item)


# ---------------------------------------------------------------------------------- helpers
def _get(params: Mapping[str, Any], name: str):
    return params[name] if name in params else SUPPRESSION_PARAMETER_DEFAULTS[name]


def _number(params, name, kind=float, minimum=None, maximum=None, strict_min=False):
    raw = _get(params, name)
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise ValueError(f"parameter '{name}': must be a number, got {raw!r}")
    if kind is int and not float(raw).is_integer():
        raise ValueError(f"parameter '{name}': must be a whole number, got {raw!r}")
    value = kind(raw)
    if not math.isfinite(value):
        raise ValueError(f"parameter '{name}': must be finite, got {raw!r}")
    if minimum is not None and (value < minimum or (strict_min and value == minimum)):
        raise ValueError(f"parameter '{name}': must be {'>' if strict_min else '>='} {minimum}, got {raw!r}")
    if maximum is not None and value > maximum:
        raise ValueError(f"parameter '{name}': must be <= {maximum}, got {raw!r}")
    return value


def _bool(params, name):
    raw = _get(params, name)
    if not isinstance(raw, bool):
        raise ValueError(f"parameter '{name}': must be true or false, got {raw!r}")
    return raw


def _choice(params, name, choices):
    raw = _get(params, name)
    if not isinstance(raw, str) or raw.strip().lower() not in choices:
        raise ValueError(f"parameter '{name}': must be one of {', '.join(choices)}, got {raw!r}")
    return raw.strip().lower()


def channel_mask(raw, name: str = 'suppression.channels') -> np.ndarray:
    """'xa,xb' or ['xa', 'xb'] → boolean mask over (xa, xb, ya, yb, z)."""
    if isinstance(raw, str):
        items = [s.strip().lower() for s in raw.split(',') if s.strip()]
    elif isinstance(raw, (list, tuple)) and all(isinstance(s, str) for s in raw):
        items = [s.strip().lower() for s in raw]
    else:
        raise ValueError(f"parameter '{name}': must be a comma list of channel names, got {raw!r}")
    if not items:
        raise ValueError(f"parameter '{name}': names no channel")
    mask = np.zeros(5, dtype=bool)
    for item in items:
        if item not in CHANNELS:
            raise ValueError(f"parameter '{name}': unknown channel {item!r}; channels are {', '.join(CHANNELS)}")
        mask[CHANNELS.index(item)] = True
    return mask


def _speeds(params, name='suppression.design_speeds_hz') -> list[float]:
    raw = _get(params, name)
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        raw = [raw]
    if (not isinstance(raw, (list, tuple)) or not raw
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0
                   for v in raw)):
        raise ValueError(f"parameter '{name}': must be a non-empty list of speeds > 0 Hz, got {raw!r}")
    return [float(v) for v in raw]


def check_gain(profile: RigProfile, spec: FilterSpec, parameter: str, speeds_hz, channels) -> None:
    """Raise StabilityBoundError if ``spec.gain`` destabilises the loop at any of ``speeds_hz``."""
    radial = tuple(int(c) for c in np.flatnonzero(channels[:4]))
    for speed in speeds_hz:
        loop = LoopModel(profile, speed)
        s = replace(spec, speed_hz=speed)
        if loop.spectral_radius(s, radial) < 1.0 - 1e-9:
            continue
        bound = sa.exact_gain_bound(loop, s, radial)
        raise StabilityBoundError(parameter, spec.gain, bound,
                                  f'closed-loop eigenvalues of {profile.name} at {speed:g} Hz')


# ------------------------------------------------------------------------------------ build
def build_plugins(profile: RigProfile, params: Mapping[str, Any]):
    """(error_plugins, command_plugins) for ``suppression.method`` (see module docstring)."""
    unknown = [k for k in params if k.startswith('suppression.') and k not in SUPPRESSION_PARAMETER_DEFAULTS]
    if unknown:
        raise ValueError(f"parameter '{unknown[0]}': unknown suppression parameter")
    method = _choice(params, 'suppression.method', METHODS)
    if method == 'none':
        return [], []
    mask = channel_mask(_get(params, 'suppression.channels'))
    fs = profile.control_rate_hz
    delay_s = _number(params, 'suppression.enable_after_s', minimum=0.0)
    # the timing is the rig's (a profile may declare it, as thesis_rig does); the parameters win
    timing_params = {name: params[name] if name in params else profile.extra[name]
                     for name in ('suppression.timing', 'suppression.set_speed_hz')
                     if name in params or name in profile.extra}
    timing = _choice(timing_params, 'suppression.timing', ('angle', 'set_speed'))
    if timing == 'set_speed' and method in ('notch', 'lms'):
        timing = 'angle'        # the set-speed timing is CRC's and ZORC's; the others take the sensed angle
    if timing == 'set_speed':
        set_speed = _number(timing_params, 'suppression.set_speed_hz', minimum=0.0, maximum=0.5 * fs)
        if set_speed == 0.0:    # the speed the run sets: its one design speed
            design = _speeds(params)
            if len(design) != 1:
                raise ValueError("parameter 'suppression.set_speed_hz': the set_speed timing fixes N = f_s/f_set; "
                                 f"with set_speed_hz 0 it needs one design speed, got {design}")
            set_speed = design[0]
        # the fixed line N = f_s/f_set: its band and its bound are the set speed's
        design = [set_speed]
        min_speed, max_speed = set_speed, 1.0 + set_speed
    else:
        design = _speeds(params)
        # the plug-in acts only inside [min, max]; the band's ends are checked with the design speeds
        min_speed = _number(params, 'suppression.min_speed_hz', minimum=0.0) or 0.9 * min(design)
        max_speed = _number(params, 'suppression.max_speed_hz', minimum=0.0) or 1.1 * max(design)
        sensor = angle_sensor_of(profile)
        if not sensor.has_angle:
            raise ValueError(f"parameter 'suppression.method': {method} needs a rotor angle and the profile's "
                             "angle_sensor.kind is none (use suppression.timing: set_speed for crc/zorc)")
        if sensor.kind == 'keyphasor' and min_speed < sensor.min_speed_hz:
            raise ValueError(f"parameter 'suppression.min_speed_hz': {min_speed:g} Hz is below the keyphasor's "
                             f"stated minimum angle_sensor.min_speed_hz = {sensor.min_speed_hz:g} Hz")
    if max_speed <= min_speed:
        raise ValueError(f"parameter 'suppression.max_speed_hz': must exceed suppression.min_speed_hz "
                         f"({min_speed:g} Hz), got {max_speed:g}")
    if max_speed >= 0.5 * fs:
        raise ValueError(f"parameter 'suppression.max_speed_hz': must be below Nyquist ({0.5 * fs:g} Hz)")
    speeds = sorted(set(design) | {min_speed, max_speed}) if timing == 'angle' else design
    check = _bool(params, 'suppression.check_stability')
    if method in ('notch', 'lms') and mask[4]:
        raise ValueError("parameter 'suppression.channels': the notch and LMS act on radial channels only")
    if mask[4] and check:
        raise ValueError("parameter 'suppression.channels': the stability check covers the radial loop only; "
                         "drop 'z' or set suppression.check_stability false")

    if method in ('crc', 'zorc'):
        pre = f'suppression.{method}.'
        gain = _number(params, pre + 'gain', minimum=0.0, strict_min=True)
        lead = _number(params, pre + 'lead_samples', int, minimum=0)
        taps = _number(params, pre + 'interp_taps', int, minimum=2, maximum=16)
        if taps % 2:
            raise ValueError(f"parameter '{pre}interp_taps': must be even, got {taps}")
        top = max(speeds)
        half = fs / top / (1.0 if method == 'crc' else 2.0)
        if half - lead - taps // 2 - 2 < 1:
            raise ValueError(f"parameter '{pre}lead_samples': with {taps} interpolation taps the delay of "
                             f"{half:.2f} samples at {top:g} Hz leaves no causal margin")
        if method == 'crc':
            cutoff = _number(params, pre + 'cutoff_hz', minimum=0.0, strict_min=True, maximum=0.5 * fs)
            plugin = ConventionalRepetitive(fs, gain, mask, min_speed, lead, taps, cutoff)
            spec = FilterSpec('crc', gain, speeds[0], fs, lead, crc_cutoff_hz=cutoff, interp_taps=taps)
        else:
            q_a = _number(params, pre + 'q_a', minimum=0.0)
            q_b = _number(params, pre + 'q_b', minimum=0.0, strict_min=True)
            if 2.0 * q_a > q_b + 1e-12:
                raise ValueError(f"parameter '{pre}q_a': Q(z) needs 2a <= b (eq 3.22), got a={q_a}, b={q_b}")
            plugin = ZeroPhaseOddRepetitive(fs, gain, mask, min_speed, lead, taps, q_a, q_b)
            spec = FilterSpec('zorc', gain, speeds[0], fs, lead, zorc_a=q_a, zorc_b=q_b, interp_taps=taps)
        if check:
            check_gain(profile, spec, pre + 'gain', speeds, mask)
    elif method == 'notch':
        gain = _number(params, 'suppression.notch.gain', minimum=0.0, strict_min=True)
        grid = default_speed_grid(profile, min_speed, max_speed_hz=max_speed)
        if _bool(params, 'suppression.notch.auto_phase'):
            phase = PhaseSchedule.from_profile(profile, grid, 1)
        else:
            fixed = math.radians(_number(params, 'suppression.notch.phase_deg'))
            phase = PhaseSchedule([1.0], np.full((1, 4), fixed))
        plugin = GeneralisedNotch(fs, gain, mask, phase, min_speed)
        if check:
            _check_modulated(profile, 'notch', gain, 1, phase, speeds, mask, 'suppression.notch.gain')
    else:
        harmonic = _number(params, 'suppression.lms.harmonic', int, minimum=1)
        mu1 = _number(params, 'suppression.lms.mu1', minimum=0.0, strict_min=True)
        variant = _choice(params, 'suppression.lms.variant', ('eq18', 'eq17', 'fixed'))
        gamma = _number(params, 'suppression.lms.gamma', minimum=0.0)
        e_ref = _number(params, 'suppression.lms.error_ref_m', minimum=0.0) or profile.backup_clearance_m
        grid = default_speed_grid(profile, min_speed, max_speed_hz=max_speed)
        for speed in speeds:
            if harmonic * speed >= 0.5 * fs:
                raise ValueError(f"parameter 'suppression.lms.harmonic': {harmonic} x {speed:g} Hz is above Nyquist")
        phase = (PhaseSchedule.from_profile(profile, grid, harmonic)
                 if _bool(params, 'suppression.lms.phase_compensation') else None)
        plugin = VariableStepLms(fs, harmonic, mu1, mask, phase, e_ref, variant, gamma, min_speed)
        if check:
            # nominal step (|e| → 0): μ = f_r·μ1' (eq 17/18) or μ1 (fixed); eq 18 may grow it up to 10×
            _check_modulated(profile, 'lms', mu1, harmonic, phase, speeds, mask, 'suppression.lms.mu1',
                             per_speed=(variant != 'fixed'))
    plugin.max_speed_hz = max_speed
    if timing == 'set_speed':
        plugin.set_speed_hz = design[0]
    if delay_s > 0.0:
        plugin = DelayedStart(plugin, int(round(delay_s * fs)))
    return [plugin], []


def _check_modulated(profile, method, gain, harmonic, phase, speeds, mask, parameter, per_speed=False):
    radial = tuple(int(c) for c in np.flatnonzero(mask[:4]))
    for speed in speeds:
        theta = float(np.mean(phase(speed)[list(radial)])) if phase is not None else 0.0
        effective = gain * speed if per_speed else gain
        spec = FilterSpec(method, effective, speed, profile.control_rate_hz, harmonic=harmonic,
                             phase_rad=theta)
        loop = LoopModel(profile, speed)
        if loop.spectral_radius(spec, radial) < 1.0 - 1e-9:
            continue
        bound = sa.exact_gain_bound(loop, spec, radial, upper=effective)
        if per_speed:
            bound /= speed
        raise StabilityBoundError(parameter, gain, bound,
                                  f'closed-loop eigenvalues of {profile.name} at {speed:g} Hz, harmonic {harmonic}')
