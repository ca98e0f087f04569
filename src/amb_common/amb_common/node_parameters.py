"""The parameters every node shell declares, ROS-free: what a scenario may set, checked before anything starts.

One table per node (and per controller plug-in family); the node shells declare exactly these (their own
parameters as :class:`ParameterSpec` with a description and the range rclpy enforces,
``ros_common.declare_parameters``; the plug-in families with ``ros_common.declare_defaults``), the plug-in
builders read their defaults from them, and
:func:`check_node_parameters` checks a scenario's ``plant:`` / ``controller:`` overrides against them: an
unknown name is refused with the nearest declared one (difflib), a value of the wrong type is refused.
Besides its own table every node takes the rig-profile parameters (amb_common.profiles); plant_node also
the disturbances as flat arrays (:data:`DISTURBANCE_PARAMETER_DEFAULTS`).
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from amb_common.profiles import ProfileError, profile_parameter_names

MASTER_TIMEOUT_S = 5.0      # a graph node stops this long after the time master has gone [s] (0: never)
INT64_MAX = 2 ** 63 - 1     # the top of an integer parameter's range (ROS integers are int64)


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter of a node shell: its default (and so its type), what it means, its closed range.

    The node declares it with a ``ParameterDescriptor`` (``ros2 param describe`` shows the description and
    the range; rclpy refuses a value outside the range, at start-up and at run time; ros_common.descriptor);
    :func:`check_node_parameters` refuses the same before anything starts.  What a range cannot say (a
    choice of words, a strict inequality, two parameters together) the node's on-set callback checks.
    ``read_only``: read once at start-up, so a later set would change nothing.
    """

    default: Any
    description: str
    range: tuple[float, float] | None = None
    read_only: bool = False

    def check_range(self, name: str, value: Any, source: str = '') -> None:
        if self.range is not None and not (self.range[0] <= value <= self.range[1]):
            raise ProfileError(name, f'out of range: Min: {self.range[0]}, Max: {self.range[1]}, value: {value!r}',
                               source)


def defaults_of(specs: Mapping[str, ParameterSpec]) -> dict[str, Any]:
    return {name: spec.default for name, spec in specs.items()}


# parameters of every node of a run (amb_common.harness gives them)
RUN_ID_PARAMETER = ParameterSpec('', 'the run this node belongs to (amb_common.harness)', read_only=True)
MASTER_TIMEOUT_PARAMETER = ParameterSpec(MASTER_TIMEOUT_S, 'stop this long (wall) after the time master (the '
                                                           'plant, publisher of amb/displacement) has gone [s]; '
                                                           '0: never', (0.0, 1e6), read_only=True)

# plant_node (amb_plant.plant_node docstring)
PLANT_PARAMETERS: dict[str, ParameterSpec] = {
    'duration_s': ParameterSpec(1.0, 'simulated time to run [s] (> 0); the node exits when done', (0.0, 1e6),
                                read_only=True),
    'seed': ParameterSpec(0, 'seed of the sensor noise', (0, INT64_MAX), read_only=True),
    'initial_state': ParameterSpec('resting', 'rotor state at step 0: resting (on the backup bearings) | centred',
                                   read_only=True),
    'realtime': ParameterSpec(False, 'pace the steps by the wall clock instead of lock-step', read_only=True),
    'command_timeout_s': ParameterSpec(20.0, 'lock-step: give up if the controller is silent this long (wall) [s]',
                                       (1e-3, 1e6), read_only=True),
    'trip_after_periods': ParameterSpec(1000, 'real-time mode: hold the last command at most this many control '
                                              'periods without a new one, then trip (coil currents to zero, the '
                                              'rotor lands on the backup bearings; >= 1)', (1, INT64_MAX),
                                        read_only=True),
    'startup_timeout_s': ParameterSpec(30.0, 'wait this long (wall) for the controller to appear [s]', (1e-3, 1e6),
                                       read_only=True),
    'clock_decimation': ParameterSpec(125, 'publish /clock every this many steps (0 = never)', (0, INT64_MAX),
                                      read_only=True),
    'publish_truth': ParameterSpec(True, 'publish amb/true_displacement', read_only=True),
    'recorder_window_steps': ParameterSpec(0, '> 0: publish step k only once every flow-controlled reader '
                                              '(progress_topics) has acknowledged step k - W', (0, INT64_MAX),
                                           read_only=True),
    'progress_topics': ParameterSpec(['amb/recorder_progress'], 'the acknowledgement topics (std_msgs/UInt64) of '
                                     'the readers the window waits for: the recorder, balancing_node',
                                     read_only=True),
    'summary_file': ParameterSpec('', 'JSON summary written at exit', read_only=True),
    'trace_file': ParameterSpec('', '.npz of every published sample and received command', read_only=True),
    'settle_tolerance_m': ParameterSpec(5.0e-6, 'settled when every radial displacement stays within this [m]',
                                        (0.0, 1.0), read_only=True),
    'displacement_subscribers': ParameterSpec(1, 'start stepping once this many nodes subscribe amb/displacement',
                                              (0, INT64_MAX), read_only=True),
    'speed.command_hz': ParameterSpec(-1.0, 'set while running: ramp the motor to this speed [Hz] (below the '
                                            'Nyquist rate); -1: the scenario speed schedule only', (-1.0, 1e6)),
    'speed.command_rate_hz_s': ParameterSpec(100.0, 'ramp rate of a speed command [Hz/s] (> 0)', (0.0, 1e6)),
    'speed.command_at_step': ParameterSpec(-1, '>= 0: the next speed command starts exactly at this step '
                                               '(deterministic); -1: at the next step', (-1, INT64_MAX)),
    'end_at_step': ParameterSpec(-1, 'set while running, >= 0: the run ends after this step (or, if it has '
                                     'passed, after the next one) instead of at duration_s; -1: at duration_s',
                                 (-1, INT64_MAX)),
    'run_id': RUN_ID_PARAMETER,
}
PLANT_DEFAULTS: dict[str, Any] = defaults_of(PLANT_PARAMETERS)

# controller_node (amb_controller.controller_node docstring)
CONTROLLER_PARAMETERS: dict[str, ParameterSpec] = {
    'stale_timeout_s': ParameterSpec(0.5, 'wall time without a new displacement before zero current [s]',
                                     (1e-3, 3600.0)),
    'status_period_steps': ParameterSpec(1250, 'publish amb/controller_status at least every this many steps',
                                         (1, INT64_MAX)),
    'speed_source': ParameterSpec('encoder', 'rotor speed from: encoder (amb/rotor_angle) | estimator '
                                             '(amb/speed_estimate of the previous step)', read_only=True),
    'setpoint_m': ParameterSpec([0.0, 0.0, 0.0, 0.0, 0.0], 'position setpoint xa, xb, ya, yb, z [m], each within '
                                                          '0.5 x its backup clearance; set while running: it '
                                                          'moves at switch_at_step, over setpoint_ramp_s'),
    'setpoint_ramp_s': ParameterSpec(0.0, 'a setpoint set while running ramps there over this long, in stages of '
                                          '25 steps (amb_controller.core.SetpointRamp) [s]; 0: one stage',
                                     (0.0, 60.0)),
    'reset_fault': ParameterSpec(False, 'set true to clear a latched fault (zero current) and reset the core'),
    'switch_at_step': ParameterSpec(-1, '>= 0: a plug-in change set while running takes effect at this step '
                                        '(-1: at the next step)', (-1, INT64_MAX)),
    'master_timeout_s': MASTER_TIMEOUT_PARAMETER,
    'run_id': RUN_ID_PARAMETER,
}
CONTROLLER_DEFAULTS: dict[str, Any] = defaults_of(CONTROLLER_PARAMETERS)

# controller_node's harmonic-suppression plug-ins (amb_controller.plugins docstring: the meaning of each)
SUPPRESSION_PARAMETER_DEFAULTS: dict[str, Any] = {
    'suppression.method': 'none',
    'suppression.channels': 'xa,xb,ya,yb',
    'suppression.enable_after_s': 0.0,
    'suppression.min_speed_hz': 0.0,
    'suppression.max_speed_hz': 0.0,
    'suppression.design_speeds_hz': [250.0],
    'suppression.check_stability': True,
    'suppression.timing': 'angle',
    'suppression.set_speed_hz': 0.0,
    'suppression.crc.gain': 0.2,
    'suppression.crc.cutoff_hz': 2250.0,
    'suppression.crc.lead_samples': 0,
    'suppression.crc.interp_taps': 6,
    'suppression.zorc.gain': 0.3,
    'suppression.zorc.q_a': 0.25,
    'suppression.zorc.q_b': 0.5,
    'suppression.zorc.lead_samples': 0,
    'suppression.zorc.interp_taps': 6,
    'suppression.notch.gain': 60.0,
    'suppression.notch.auto_phase': True,
    'suppression.notch.phase_deg': 0.0,
    'suppression.lms.harmonic': 1,
    'suppression.lms.mu1': 2.0e-5,
    'suppression.lms.variant': 'eq18',
    'suppression.lms.gamma': 25.0,
    'suppression.lms.error_ref_m': 0.0,
    'suppression.lms.phase_compensation': True,
}

# controller_node's filtered cross-feedback (amb_controller.cross_feedback, seed 002)
CROSS_FEEDBACK_PARAMETER_DEFAULTS: dict[str, Any] = {
    'cross_feedback.enabled': False,
    'cross_feedback.speed_source': 'encoder',     # encoder | estimator
    'cross_feedback.xi': 0.707,                   # ξ (Table 2)
    'cross_feedback.omega_l_hz': 80.0,            # ω_l (Table 1)
    'cross_feedback.k_l': 0.0075,                 # K_L (Table 1), K_LΩ = K_L·Ω̃[Hz]
    'cross_feedback.gain_scale_a_per_m': 0.0,     # k_s·A_a; 0: profile pid.kp / seed002.kp
    'cross_feedback.schedule': 'table1',          # table1 (only)
}

# controller_node's sensitivity excitation (amb_controller.excitation docstring)
EXCITATION_PARAMETER_DEFAULTS: dict[str, Any] = {
    'excitation.channel': 'none',
    'excitation.amplitude_m': 2.0e-6,
    'excitation.frequency_hz': [100.0],
    'excitation.start_s': 0.0,
    'excitation.mode': 'channel',                 # channel | forward_circle (x and y of a plane, y 90° behind)
}

# speed_estimator_node's estimator (amb_controller.speed_estimation: the meaning of each, their checks); the
# seed's notch (seed 002 eq 11-15, Table 2) or the type-2 FLL after it (fll.*); the controller's SpeedHold
# reads max_speed_hz, max_accel_hz_s and hold_extrapolation_s
SPEED_ESTIMATOR_PARAMETER_DEFAULTS: dict[str, Any] = {
    'speed_estimator.method': 'fll',         # fll (type-2 FLL after the notch) | notch (seed eq 11-15)
    'speed_estimator.epsilon': 2.0,          # ε [rad/s] (Table 2), notch
    'speed_estimator.theta_rad': 0.0,        # θ (Table 2), notch
    'speed_estimator.k_e': 4.0,              # k_e [1/s] (Table 2), notch
    'speed_estimator.initial_speed_hz': 0.0,
    'speed_estimator.max_speed_hz': 0.0,     # 0: 1.5 × rated_speed_hz of the profile
    'speed_estimator.snr_lock': 0.1,
    'speed_estimator.snr_unlock': 0.05,
    'speed_estimator.max_accel_hz_s': 50.0,   # above any run-up to be tracked (fll: â clamp, unlocks beyond)
    'speed_estimator.average_s': 0.25,
    'speed_estimator.hold_s': 0.5,           # notch
    'speed_estimator.fll.bandwidth_min_hz': 1.0,
    'speed_estimator.fll.bandwidth_max_hz': 15.0,
    'speed_estimator.fll.acquisition_bandwidth_hz': 8.0,
    'speed_estimator.fll.noise_margin': 3.0,
    'speed_estimator.fll.phase_error_max_rad': 0.3,
    'speed_estimator.fll.phase_average_s': 0.01,
    'speed_estimator.fll.hold_s': 0.1,
    'speed_estimator.fll.min_lock_speed_hz': 5.0,
    'speed_estimator.fll.noise_inband_max': 3.0,
    'speed_estimator.hold_extrapolation_s': 1.0,   # SpeedHold: extrapolate at most this long, then hold
}

# speed_estimator_node itself
ESTIMATOR_NODE_PARAMETERS: dict[str, ParameterSpec] = {
    'profile': ParameterSpec('', 'profile name or path, used when the parameters are not a profile themselves '
                                 "('' = molecular_pump)", read_only=True),
    'trace_file': ParameterSpec('', '.npz of every estimate, written at exit', read_only=True),
    'master_timeout_s': MASTER_TIMEOUT_PARAMETER,
    'run_id': RUN_ID_PARAMETER,
}
ESTIMATOR_NODE_DEFAULTS: dict[str, Any] = defaults_of(ESTIMATOR_NODE_PARAMETERS)

# plant_node's disturbances, as amb_common.scenario.disturbances_to_parameters writes them (parallel arrays)
DISTURBANCE_PARAMETER_DEFAULTS: dict[str, Any] = {
    'unbalance.planes': [''], 'unbalance.masses_kg': [0.0], 'unbalance.angles_deg': [0.0], 'unbalance.radii_m': [0.0],
    'runout.planes': [''], 'runout.orders': [0], 'runout.amplitudes_m': [0.0], 'runout.phases_deg': [0.0],
    'speed.times_s': [0.0], 'speed.speeds_hz': [0.0], 'axial_force_n': 0.0,
}

# the controller's plug-in families, in the order controller_node installs them
CONTROLLER_PLUGIN_FAMILIES = (SUPPRESSION_PARAMETER_DEFAULTS, CROSS_FEEDBACK_PARAMETER_DEFAULTS,
                              EXCITATION_PARAMETER_DEFAULTS)

# plant_node's families (amb_plant.truth, .imperfections, .modal): their key tables live here, so that every
# tool and the scenario schema refuse a misspelt name up front; their values need the profile and are
# checked by amb_plant (truth.checked_plant_parameters), which reads these same tables
TRUTH_SCALAR_KEYS = ('mass_kg', 'inertia_radial_kgm2', 'inertia_polar_kgm2', 'amplifier_bandwidth_hz',
                     'axial_position_stiffness_n_per_m', 'axial_current_stiffness_n_per_a')
TRUTH_PER_BEARING_KEYS = ('position_stiffness_n_per_m', 'current_stiffness_n_per_a', 'bias_current_a')
# the axial magnet's bias current (not a profile field: it sets the axial k_x and k_i together)
TRUTH_MAGNET_SCALAR_KEYS = ('axial_bias_current_a',)
TRUTH_PER_CHANNEL_KEYS = ('sensor_gain', 'sensor_offset_m')
IMPERFECTION_KEYS = (
    'sensor.noise_rms_m', 'sensor.pink_noise_rms_m', 'sensor.pink_band_hz', 'sensor.lowpass_order',
    'sensor.lowpass_corner_hz', 'amplifier.inductance_h', 'amplifier.supply_voltage_v',
    'amplifier.eddy_time_constant_s', 'amplifier.command_delay_s', 'amplifier.back_emf', 'amplifier.hysteresis_band_a',
    'bearing_force.nonlinear', 'bearing_force.axial_nonlinear',
    'speed.ripple_fraction', 'speed.ripple_hz', 'speed.ripple_phase_deg', 'speed.jitter_fraction_rms',
    'speed.jitter_correlation_s', 'speed.steady_error_fraction', 'forces.frequencies_hz', 'forces.amplitudes_n',
    'forces.phases_deg', 'forces.channels', 'forces.broadband_rms_n', 'current_sensor.shunt_ohm', 'current_sensor.gain',
    'current_sensor.adc_range_v', 'current_sensor.noise_rms_a', 'current_sensor.lowpass_corner_hz',
)
# the profile's rotor-angle sensor (amb_common.angle_sensing: the meaning of each, their checks); the plant
# simulates it and every reader of amb/rotor_angle decodes its readings with it, so it is the profile's, not a plant
# override
ANGLE_SENSOR_KEYS = ('kind', 'counts_per_rev', 'index_angle_deg', 'speed_window_s', 'edge_jitter_s',
                     'pulse_angle_deg', 'pulse_jitter_s', 'average_revolutions', 'min_speed_hz')
MODAL_PLANES = ('bearing_a', 'bearing_b', 'sensor_a', 'sensor_b', 'correction_a', 'correction_b')
MODAL_KEYS = ('frequencies_hz', 'damping_ratios', *MODAL_PLANES)
PLANT_FAMILY_KEYS: dict[str, tuple[str, ...]] = {
    'truth.': TRUTH_SCALAR_KEYS + TRUTH_PER_BEARING_KEYS + TRUTH_PER_CHANNEL_KEYS + TRUTH_MAGNET_SCALAR_KEYS,
    'imperfections.': IMPERFECTION_KEYS,
    'modes.': MODAL_KEYS,
}
PLANT_FAMILY_WHAT = {'truth.': 'plant-truth key', 'imperfections.': 'imperfection', 'modes.': 'modal parameter'}
PLANT_FAMILY_PREFIXES = tuple(PLANT_FAMILY_KEYS)
NODE_FAMILY_PREFIXES: dict[str, tuple[str, ...]] = {'plant_node': PLANT_FAMILY_PREFIXES}

# the parameters each node declares with a descriptor (the others of NODE_TABLES are plug-in families)
NODE_SPECS: dict[str, Mapping[str, ParameterSpec]] = {
    'plant_node': PLANT_PARAMETERS, 'controller_node': CONTROLLER_PARAMETERS,
    'speed_estimator_node': ESTIMATOR_NODE_PARAMETERS,
}

NODE_TABLES: dict[str, tuple[Mapping[str, Any], ...]] = {
    'plant_node': (PLANT_DEFAULTS, DISTURBANCE_PARAMETER_DEFAULTS),
    'controller_node': (CONTROLLER_DEFAULTS, *CONTROLLER_PLUGIN_FAMILIES),
    'speed_estimator_node': (ESTIMATOR_NODE_DEFAULTS, SPEED_ESTIMATOR_PARAMETER_DEFAULTS),
}


def node_defaults(node: str) -> dict[str, Any]:
    """Every parameter ``node`` declares besides the profile's, with its default."""
    merged: dict[str, Any] = {}
    for table in NODE_TABLES[node]:
        merged.update(table)
    return merged


def nearest_hint(name: str, known: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` with the known name nearest to ``name`` (or its last dotted part), or ''."""
    known = sorted(set(known))
    leaf = name.rsplit('.', 1)[-1]
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.6) or difflib.get_close_matches(
        leaf, known, n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else ''


def unknown_name(name: str, known: Iterable[str], where: str, what: str, source: str = '') -> ProfileError:
    """The refusal of an unknown key: names it, suggests the nearest known one."""
    known = sorted(set(known))
    hint = nearest_hint(name, known)
    listing = f'known: {", ".join(known)}' if len(known) <= 12 else f'{len(known)} declared names'
    return ProfileError(f'{where}{name}', f'unknown {what}{hint} ({listing})', source)


def check_family_names(params: Mapping[str, Any], where: str = '', source: str = '') -> None:
    """Refuse a name under a plant family (``truth.``, ``imperfections.``, ``modes.``) that its table does not
    hold, naming it and the nearest valid one (with its prefix).  Other names pass."""
    for name in params:
        for prefix, keys in PLANT_FAMILY_KEYS.items():
            if name.startswith(prefix) and name[len(prefix):] not in keys:
                raise unknown_name(name, [prefix + key for key in keys], where, PLANT_FAMILY_WHAT[prefix], source)


def check_type(name: str, value: Any, default: Any, source: str = '') -> None:
    """``value`` must have its default's type (an int is fine for a float; lists alike); ProfileError names it.

    ``automatically_declare_parameters_from_overrides`` declares a parameter with whatever type the file
    gives, so ROS itself cannot catch ``seed: abc``.
    """
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, list):
        ok = isinstance(value, list)
    else:
        ok = isinstance(value, type(default))
    if not ok:
        raise ProfileError(name, f'must be of type {type(default).__name__} like its default {default!r}, '
                                 f'got {value!r}', source)


def check_node_parameters(params: Mapping[str, Any], node: str, where: str = '', source: str = '') -> None:
    """Refuse a name ``node`` does not declare (with the nearest declared one) or a value of the wrong type.

    ``params`` are flat dotted names; rig-profile parameters are accepted here and validated as a profile
    (amb_common.profiles) by whoever builds it, and so are the names under :data:`NODE_FAMILY_PREFIXES`.
    ``where`` prefixes the names in messages (``scenario.plant.``).
    """
    defaults = node_defaults(node)
    profile_names = profile_parameter_names()
    families = NODE_FAMILY_PREFIXES.get(node, ())
    for name, value in params.items():
        if name in profile_names:
            continue
        if name.startswith(families):
            check_family_names({name: value}, where, source)
            continue
        if name not in defaults:
            raise unknown_name(name, set(defaults) | profile_names, where, f'parameter of {node}', source)
        check_type(f'{where}{name}', value, defaults[name], source)
        spec = NODE_SPECS.get(node, {}).get(name)
        if spec is not None:
            spec.check_range(f'{where}{name}', value, source)
