"""The rotor-angle sensor a profile declares (``angle_sensor.*``), and the reader's side of it (ROS-free).

What the rig senses of the rotor angle is hardware: an incremental encoder with an index pulse, a once-per-revolution
keyphasor, or nothing.  The plant (amb_plant.angle_sensor) turns the true angle into what that sensor gives and
publishes it on ``amb/rotor_angle``; every reader -- the controller core, balancing, the synchronous fits of the
analyses -- takes its angle and speed from that reading through :func:`decode_kernel` here, never from the truth.
The true angle stays inside the plant (unbalance forces, runout) and in nothing else.

Parameters (profile, flat ROS names; every one checked by :func:`angle_sensor_of`, one line naming it)::

    angle_sensor.kind: ideal          ideal | encoder | keyphasor | none (ideal, the default: the exact angle and
                                      speed, the ideal rig the closed-form tests use)
    angle_sensor.counts_per_rev       encoder: counts per revolution N (> 0, whole)
    angle_sensor.index_angle_deg: 0   encoder: rotor angle of the index pulse (the count's zero)
    angle_sensor.speed_window_s       encoder: the speed is the count difference over this window [s] (>= 1 step)
    angle_sensor.edge_jitter_s: 0     encoder: rms timing jitter of the edges [s]
    angle_sensor.pulse_angle_deg: 0   keyphasor: rotor angle at which the pulse fires
    angle_sensor.pulse_jitter_s: 0    keyphasor: rms timing jitter of the pulse [s]
    angle_sensor.average_revolutions: 1   keyphasor: the reader's period estimate T̂ averages this many intervals
    angle_sensor.min_speed_hz         keyphasor: the slowest rotor the reader interpolates for (> 0): below it
                                      the reader reports no speed, and a controller plug-in acting below it is
                                      refused at load

Conventions.  Angles in rad, wrapped to [0, 2π) with ``revolutions`` the completed turns (unwrapped =
angle + 2π·revolutions), speeds in Hz, steps on the control clock (t_k = k·T).  ``amb/rotor_angle`` carries the
reading: ``sensor_kind`` (KIND_*), ``angle_rad``/``revolutions``/``speed_hz`` as the sensor gives them (an encoder:
the counted angle; a keyphasor or none: NaN angle and speed, the revolutions counted by the pulse), and
``pulse_count``/``last_pulse_step`` (the index or keyphasor pulses seen, and the step of the last one).

Encoder (the plant's side): count c_k = ⌊N·(θ(t_k − j_k) − θ_i)/2π⌋, j_k the edge jitter; angle
θ̂ = θ_i + 2π·c/N, so the quantisation error θ − θ̂ is uniform on [0, 2π/N): mean π/N, rms 2π/(√3·N), standard
deviation 2π/(√12·N).  Speed f̂_k = (c_k − c_{k−W})/(N·W·T), W = round(speed_window_s/T) (the count difference,
within one count 1/(N·W·T) of the mean speed over the window; the counts before the run's first step are those of
the speed it begins with).

Keyphasor (the reader's side, :func:`decode_kernel`): the pulses are seen at steps p_1 < p_2 < …; with M =
min(average_revolutions, pulses − 1) intervals, T̂ = (p_n − p_{n−M})·T/M and the angle between pulses is
θ̂(t) = θ_p + 2π·min((t − t_{p_n})/T̂, 1⁻) (the angle does not pass the next pulse before it is seen).  During a
run-up at constant angular acceleration α, 2π/T̂ (M = 1) is the mean speed over the last revolution,
Ω(t_n) − α·T_1/2 (T_1 the last interval), so θ − θ̂ = ½·α·T_1·τ + ½·α·τ² at τ = t − t_n (plus the pulse's
control-clock quantisation, at most Ω·T): the error grows within a revolution, to α·T_1² at its end.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from amb_common.jit import njit
from amb_common.node_parameters import ANGLE_SENSOR_KEYS, unknown_name
from amb_common.profiles import ProfileError, RigProfile

TWO_PI = 2.0 * math.pi
PREFIX = 'angle_sensor.'
KIND_IDEAL, KIND_ENCODER, KIND_KEYPHASOR, KIND_NONE = 0, 1, 2, 3
KINDS = {'ideal': KIND_IDEAL, 'encoder': KIND_ENCODER, 'keyphasor': KIND_KEYPHASOR, 'none': KIND_NONE}
KIND_NAMES = {code: name for name, code in KINDS.items()}
MAX_AVERAGE_REVOLUTIONS = 64
# the reader's parameters (AngleSensor.reader_params): [kind, pulse angle, period T, min speed, M]
RP_KIND, RP_PULSE_ANGLE, RP_PERIOD, RP_MIN_SPEED, RP_AVERAGE = range(5)
# the reader's state: [pulse count of the last reading, consecutive pulses stored, ring of the last
# MAX_AVERAGE_REVOLUTIONS + 1 pulse steps]
RS_SEEN, RS_VALID = 0, 1


@dataclass(frozen=True)
class AngleSensor:
    """The declared sensor (module docstring); ``kind`` one of KINDS."""

    kind: str = 'ideal'
    counts_per_rev: int = 0
    index_angle_rad: float = 0.0
    speed_window_s: float = 0.0
    edge_jitter_s: float = 0.0
    pulse_angle_rad: float = 0.0
    pulse_jitter_s: float = 0.0
    average_revolutions: int = 1
    min_speed_hz: float = 0.0
    control_period_s: float = 0.0

    @property
    def code(self) -> int:
        return KINDS[self.kind]

    @property
    def has_angle(self) -> bool:
        """Whether a reader gets a rotor angle from it (not ``none``)."""
        return self.kind != 'none'

    @property
    def jitter_s(self) -> float:
        return self.edge_jitter_s if self.kind == 'encoder' else self.pulse_jitter_s if self.kind == 'keyphasor' \
            else 0.0

    @property
    def window_steps(self) -> int:
        return max(1, int(round(self.speed_window_s / self.control_period_s))) if self.kind == 'encoder' else 1

    def speed_resolution_hz(self, speed_hz: float) -> float:
        """The step of the sensed speed near ``speed_hz``: an encoder's one count over its window, 1/(N·W·T); a
        keyphasor's one control step over its M revolutions, f²·T/M; 0 for the ideal sensor, inf for none."""
        if self.kind == 'encoder':
            return 1.0 / (self.counts_per_rev * self.window_steps * self.control_period_s)
        if self.kind == 'keyphasor':
            return speed_hz ** 2 * self.control_period_s / self.average_revolutions
        return 0.0 if self.kind == 'ideal' else math.inf

    def reader_params(self) -> np.ndarray:
        return np.array([float(self.code), self.pulse_angle_rad, self.control_period_s, self.min_speed_hz,
                         float(self.average_revolutions)])

    def describe(self) -> str:
        if self.kind == 'encoder':
            return (f'encoder of {self.counts_per_rev} counts/rev, speed over {self.speed_window_s:g} s, edge jitter '
                    f'{self.edge_jitter_s:g} s')
        if self.kind == 'keyphasor':
            return (f'keyphasor at {math.degrees(self.pulse_angle_rad):g} deg, T̂ over {self.average_revolutions} '
                    f'rev, pulse jitter {self.pulse_jitter_s:g} s, from {self.min_speed_hz:g} Hz')
        return self.kind


def _number(name: str, raw: Any, source: str, minimum: float | None = None, strict: bool = False,
            whole: bool = False) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
        raise ProfileError(name, f'must be a finite number, got {raw!r}', source)
    if whole and not float(raw).is_integer():
        raise ProfileError(name, f'must be a whole number, got {raw!r}', source)
    if minimum is not None and (raw < minimum or (strict and raw == minimum)):
        raise ProfileError(name, f'must be {">" if strict else ">="} {minimum:g}, got {raw!r}', source)
    return float(raw)


def angle_sensor_of(profile: RigProfile, params: Mapping[str, Any] | None = None) -> AngleSensor:
    """The profile's ``angle_sensor.*`` (module docstring), validated; ProfileError names a bad one."""
    source = profile.source_path
    flat = dict(profile.extra)
    flat.update(params or {})
    raw = {k[len(PREFIX):]: v for k, v in flat.items() if k.startswith(PREFIX)}
    for key in raw:
        if key not in ANGLE_SENSOR_KEYS:
            raise unknown_name(PREFIX + key, [PREFIX + k for k in ANGLE_SENSOR_KEYS], '', 'angle-sensor key', source)
    kind = raw.get('kind', 'ideal')
    if not isinstance(kind, str) or kind.strip().lower() not in KINDS:
        raise ProfileError(PREFIX + 'kind', f'unknown sensor kind {kind!r}; kinds are {", ".join(KINDS)}', source)
    kind = kind.strip().lower()
    period = profile.control_period_s
    allowed = {'ideal': (), 'none': (),
               'encoder': ('counts_per_rev', 'index_angle_deg', 'speed_window_s', 'edge_jitter_s'),
               'keyphasor': ('pulse_angle_deg', 'pulse_jitter_s', 'average_revolutions', 'min_speed_hz')}[kind]
    for key in raw:
        if key != 'kind' and key not in allowed:
            raise ProfileError(PREFIX + key, f'is not a parameter of a {kind} sensor', source)

    def get(key, default=None, **checks):
        if key not in raw:
            if default is None:
                raise ProfileError(PREFIX + key, f'is missing (a {kind} sensor needs it)', source)
            return float(default)
        return _number(PREFIX + key, raw[key], source, **checks)

    if kind == 'encoder':
        counts = get('counts_per_rev', minimum=0.0, strict=True, whole=True)
        window = get('speed_window_s', minimum=0.0, strict=True)
        if window < 0.5 * period:
            raise ProfileError(PREFIX + 'speed_window_s', f'must be at least one control step ({period:g} s), got '
                                                         f'{window!r}', source)
        jitter = get('edge_jitter_s', 0.0, minimum=0.0)
        return AngleSensor('encoder', int(counts), math.radians(get('index_angle_deg', 0.0)), window, jitter,
                           control_period_s=period)
    if kind == 'keyphasor':
        average = get('average_revolutions', 1.0, minimum=1.0, whole=True)
        if average > MAX_AVERAGE_REVOLUTIONS:
            raise ProfileError(PREFIX + 'average_revolutions', f'must be <= {MAX_AVERAGE_REVOLUTIONS}, got '
                                                               f'{raw["average_revolutions"]!r}', source)
        min_speed = get('min_speed_hz', minimum=0.0, strict=True)
        if min_speed >= 0.5 * profile.control_rate_hz:
            raise ProfileError(PREFIX + 'min_speed_hz', f'must be below Nyquist ({0.5 * profile.control_rate_hz:g} '
                                                       f'Hz), got {min_speed!r}', source)
        if profile.rated_speed_hz < min_speed:
            raise ProfileError(PREFIX + 'min_speed_hz', f'the keyphasor is slower than its stated minimum: the rated '
                                                       f'speed {profile.rated_speed_hz:g} Hz is below {min_speed:g} '
                                                       'Hz', source)
        return AngleSensor('keyphasor', pulse_angle_rad=math.radians(get('pulse_angle_deg', 0.0)) % TWO_PI,
                           pulse_jitter_s=get('pulse_jitter_s', 0.0, minimum=0.0), average_revolutions=int(average),
                           min_speed_hz=min_speed, control_period_s=period)
    return AngleSensor(kind, control_period_s=period)


# ------------------------------------------------------------------------------------------- the reader
def new_reader_state() -> np.ndarray:
    """The reader's state vector (RS_*)."""
    return np.zeros(3 + MAX_AVERAGE_REVOLUTIONS, dtype=np.int64)


@njit
def decode_kernel(params, state, angle, revolutions, speed, step, pulse_count, last_pulse_step, out):
    """out ← (angle [rad, wrapped], revolutions, speed [Hz]) a reader takes from one reading (module docstring).

    Ideal and encoder: the reading's own values.  None: (0, 0, 0).  Keyphasor: the interpolation between pulses,
    (0, 0, 0) before two pulses have been seen, speed 0 while T̂ is longer than 1/min_speed_hz (the angle is still
    interpolated)."""
    kind = int(params[RP_KIND])
    if kind == KIND_IDEAL or kind == KIND_ENCODER:
        out[0] = angle
        out[1] = revolutions
        out[2] = speed
        return
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0
    if kind != KIND_KEYPHASOR:
        return
    ring = state.shape[0] - 2
    if pulse_count != state[RS_SEEN]:       # a new pulse (one per control step at most; a jump restarts T̂)
        state[RS_VALID] = state[RS_VALID] + 1 if pulse_count == state[RS_SEEN] + 1 else 1
        state[RS_SEEN] = pulse_count
        state[2 + (pulse_count - 1) % ring] = last_pulse_step
    seen = state[RS_SEEN]
    valid = state[RS_VALID]
    if valid < 2:
        return
    intervals = min(int(params[RP_AVERAGE]), valid - 1)
    newest = state[2 + (seen - 1) % ring]
    oldest = state[2 + (seen - 1 - intervals) % ring]
    period_s = params[RP_PERIOD]
    t_hat = (newest - oldest) * period_s / intervals
    fraction = (step - newest) * period_s / t_hat
    if fraction >= 1.0:
        fraction = 1.0 - 2.0 ** -40
    if fraction < 0.0:
        fraction = 0.0
    unwrapped = params[RP_PULSE_ANGLE] + TWO_PI * (seen - 1 + fraction)
    turns = math.floor(unwrapped / TWO_PI)
    out[0] = unwrapped - turns * TWO_PI
    out[1] = turns
    f_hat = 1.0 / t_hat
    out[2] = f_hat if f_hat >= params[RP_MIN_SPEED] else 0.0


@njit
def decode_record_kernel(params, state, angle, revolutions, speed, steps, pulse_count, last_pulse_step, out):
    """:func:`decode_kernel` over a record of consecutive readings: out[i] ← (angle, revolutions, speed)."""
    row = np.empty(3)
    for i in range(steps.shape[0]):
        decode_kernel(params, state, angle[i], revolutions[i], speed[i], steps[i], pulse_count[i],
                      last_pulse_step[i], row)
        out[i, 0] = row[0]
        out[i, 1] = row[1]
        out[i, 2] = row[2]


class AngleReader:
    """The reader's side of a declared sensor (one per consumer: the controller core, balancing, an analysis)."""

    def __init__(self, sensor: AngleSensor):
        self.sensor = sensor
        self.params = sensor.reader_params()
        self.state = new_reader_state()
        self.out = np.zeros(3)      # the last (angle, revolutions, speed)

    def reset(self) -> None:
        self.state[:] = 0

    def __call__(self, angle_rad: float, revolutions: int, speed_hz: float, step: int = 0, pulse_count: int = 0,
                 last_pulse_step: int = 0) -> tuple[float, int, float]:
        decode_kernel(self.params, self.state, float(angle_rad), float(revolutions), float(speed_hz), int(step),
                      int(pulse_count), int(last_pulse_step), self.out)
        return float(self.out[0]), int(self.out[1]), float(self.out[2])

    def record(self, angle_rad, revolutions, speed_hz, steps, pulse_count=None, last_pulse_step=None):
        """(angle, revolutions, speed) arrays of a record of readings (every step, in order; a keyphasor's pulses
        must all be in it).  The reader starts afresh."""
        steps = np.asarray(steps, dtype=np.int64)
        n = steps.shape[0]
        if self.sensor.kind == 'keyphasor' and n > 1 and np.any(np.diff(steps) != 1):
            raise ValueError('a keyphasor record needs every step (the reader sees each pulse)')
        zeros = np.zeros(n, dtype=np.int64)
        out = np.zeros((n, 3))
        self.reset()
        decode_record_kernel(self.params, self.state, np.asarray(angle_rad, dtype=float),
                             np.asarray(revolutions, dtype=float), np.asarray(speed_hz, dtype=float), steps,
                             zeros if pulse_count is None else np.asarray(pulse_count, dtype=np.int64),
                             zeros if last_pulse_step is None else np.asarray(last_pulse_step, dtype=np.int64), out)
        return out[:, 0], out[:, 1].astype(np.int64), out[:, 2]


def sensed_from_columns(columns, order: np.ndarray, control_rate_hz: float,
                        sensor: AngleSensor | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(unwrapped angle [rad], speed [Hz]) a reader takes from recorded ``amb/rotor_angle`` columns (a bag's:
    bag_io.TopicData), rows in ``order``.  ``sensor``: the declared one (the profile's); without it, the kind the bag
    recorded with the defaults of that kind (a keyphasor at 0°, T̂ over one revolution).  A bag recorded before the
    sensor fields existed holds the plant's exact angle (the ideal sensor)."""
    angle = np.asarray(columns['angle_rad'], dtype=float)[order]
    revolutions = np.asarray(columns['revolutions'], dtype=float)[order]
    speed = np.asarray(columns['speed_hz'], dtype=float)[order]
    if 'sensor_kind' not in columns or len(angle) == 0:
        return angle + TWO_PI * revolutions, speed
    kinds = np.unique(np.asarray(columns['sensor_kind']))
    if len(kinds) != 1:
        raise ValueError(f'amb/rotor_angle: the sensor kind changes within the record ({kinds.tolist()})')
    kind = KIND_NAMES.get(int(kinds[0]), '')
    if sensor is None or sensor.kind != kind:
        if kind == 'keyphasor':
            sensor = AngleSensor('keyphasor', min_speed_hz=1e-9, control_period_s=1.0 / control_rate_hz)
        else:
            sensor = AngleSensor(kind or 'ideal', control_period_s=1.0 / control_rate_hz)
    if sensor.kind == 'none':
        raise ValueError('amb/rotor_angle: the rig has no angle sensor (angle_sensor.kind none): no synchronous '
                         'fit can be made from this record')
    steps = np.asarray(columns['step'], dtype=np.int64)[order]
    pulses = np.asarray(columns['pulse_count'], dtype=np.int64)[order]
    last = np.asarray(columns['last_pulse_step'], dtype=np.int64)[order]
    theta, turns, speed_hz = AngleReader(sensor).record(angle, revolutions, speed, steps, pulses, last)
    return theta + TWO_PI * turns, speed_hz


def with_angle_sensor(profile: RigProfile, **keys) -> RigProfile:
    """``profile`` with its ``angle_sensor.*`` section replaced by ``keys`` (``kind='encoder', counts_per_rev=…``);
    no keys: the ideal sensor.  Validated as at load."""
    from amb_common.profiles import profile_from_parameters, profile_to_parameters

    flat = {k: v for k, v in profile_to_parameters(profile).items() if not k.startswith(PREFIX)}
    flat.update({PREFIX + k: v for k, v in keys.items()})
    return profile_from_parameters(flat, source=profile.source_path)
