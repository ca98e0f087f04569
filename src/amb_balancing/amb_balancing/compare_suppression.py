"""Compare harmonic-suppression methods on one rig: the thesis' 250 Hz experiment (§3.3, Fig 3.10, Table 3.1).

    ros2 run amb_controller compare_suppression [--profile P] [--speed-hz F] [--scenario YAML]
        [--in-process | --graph DIR] [--json out.json] [--plots dir] [--methods pid,crc,zorc,notch]
        [--calibrate OUT_YAML]

In-process (default): run_closed_loop with the very core classes the nodes wrap.  ``--graph DIR``: each
method through the graph harness (amb_common.harness: plant_node, controller_node with the method's
``suppression.*`` parameters, recorder) into a bag ``DIR/<scenario>_<method>_bag``, read back aligned by
step (amb_common.bag_io.read_by_step) and analysed by the same ``metrics_from_arrays``.

One run per method (``run_method(method, profile, scenario) -> metrics``); the metrics come from
recorded arrays only (``metrics_from_arrays(time_s, angle_rad, currents_a, displacement_m, ...)``) so a
bag's arrays give the same numbers.  Prints one markdown table with the thesis' figures beside ours.

Scenario YAML (``config/compare_250hz.yaml``): an amb_common.scenario file (:class:`CompareScenario` holds
the parsed ``Scenario`` as ``base``) plus the ``compare:`` section (:class:`CompareSection`, validated)::

    scenario:
      name: str
      profile: thesis_compressor          # a profile name or path
      duration_s: 1.0                     # simulated time per method
      seed: 0
      initial_state: centred              # or resting
      disturbances:
        masses: [{plane: A|B, mass_kg, angle_deg, radius_m (default: profile correction radius)}]
        runout: [{plane: A|B, order, amplitude_m, phase_deg}]
        speed: {times_s: [...], speeds_hz: [...]}
      compare:
        enable_after_s: 0.3               # plug-in switched on here (PID alone before)
        window_s: 0.2                     # metrics over the whole revolutions of the last window_s
        harmonics: [1, 3, 5, 7]
        channel: xb                       # the current whose spectrum is tabulated (i_xB)
        methods:                          # method → ROS parameters (plugins.SUPPRESSION_PARAMETER_DEFAULTS)
          pid: {suppression.method: none}
          zorc: {suppression.method: zorc, suppression.zorc.gain: 0.3}
      thesis: {...}                       # reference figures printed beside ours

Metrics (all over the whole revolutions of the analysis window that end before the last sample, i.e.
after convergence; amb_balancing.harmonics): harmonic amplitude |I_h| of the least-squares fit
(``fit_harmonics``, constant + the tabulated orders) in dB re 1 A (docs/CONVENTIONS.md); attenuation =
PID dB − method dB; peak AC current = max|i − mean i|; coil-loss proxy = Σ_radial R·mean((i − mean i)²)
[W] with R = coil_resistance_ohm (``ac_loss_proxy``); orbit radius = max over the window of the distance
of the measured (sensor) displacement from its mean at ends A and B (``orbit``); convergence time = time
after the plug-in starts until the per-revolution AC rms of the tabulated current stays within 5 % of
the way from its final value to its value at switch-on (``ac_rms_convergence_time``).
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field, fields
from typing import Any, Mapping

import numpy as np

from amb_common.channels import CHANNELS, CURRENT_FIELDS, DISPLACEMENT_FIELDS
from amb_common.profiles import ProfileError, RigProfile, profile_parameter_names
from amb_common.disturbances import Disturbances
from amb_common.node_parameters import PLANT_FAMILY_PREFIXES
from amb_common.scenario import Scenario, disturbances_from_mapping
from amb_common import scenario as plant_scenario
from amb_plant.simulator import PlantSimulator
from amb_plant.truth import checked_plant_parameters
from amb_balancing import harmonics as hm
from amb_balancing.closed_loop import run_closed_loop
from amb_controller.core import ControllerCore
from amb_controller.plugins import build_plugins

TWO_PI = 2.0 * math.pi
DEFAULT_SCENARIO = 'compare_250hz.yaml'
THESIS_FIG_3_10 = {
    'pid': [2.8, -12.5, -15.8, -14.7],
    'crc': [-12.7, -16.1, -15.8, -15.1],
    'zorc': [-40.0, -56.7, -48.4, -48.8],
}
THESIS_PEAK_A = {'pid': 0.7, 'crc': 0.4, 'zorc': 0.2}
THESIS_POWER_W = {'pid': 142.3, 'crc': 95.3, 'zorc': 58.2}
THESIS_ORBIT_UM = {'pid': (60.0, 32.0), 'crc': (40.0, 20.0), 'zorc': (40.0, 20.0)}


def config_directory() -> str:
    here = os.path.join(os.path.dirname(os.path.realpath(__file__)), os.pardir, 'config')
    if os.path.isdir(here):
        return os.path.normpath(here)
    try:
        from ament_index_python.packages import get_package_share_directory
        return os.path.join(get_package_share_directory('amb_balancing'), 'config')
    except Exception:
        return here


@dataclass(frozen=True)
class CompareSection:
    """The scenario's ``compare:`` section (module docstring)."""

    enable_after_s: float = 0.3
    window_s: float = 0.2
    harmonics: tuple[int, ...] = (1, 3, 5, 7)
    channel: str = 'xb'
    methods: Mapping[str, Mapping[str, Any]] = field(
        default_factory=lambda: {'pid': {'suppression.method': 'none'}})

    @classmethod
    def from_mapping(cls, section: Any, source: str = '') -> 'CompareSection':
        """Validate ``compare:``; a bad key or value raises ProfileError naming it."""
        section = section or {}
        if not isinstance(section, Mapping):
            raise ProfileError('scenario.compare', 'must be a mapping', source)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(section) - known)
        if unknown:
            raise ProfileError(f'scenario.compare.{unknown[0]}', f'unknown key (known: {sorted(known)})', source)
        out = {}
        for key in ('enable_after_s', 'window_s'):
            if key in section:
                value = section[key]
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                        or value < 0.0 or (key == 'window_s' and value == 0.0):
                    raise ProfileError(f'scenario.compare.{key}', f'must be a number >= 0 (window > 0), got {value!r}',
                                       source)
                out[key] = float(value)
        if 'harmonics' in section:
            orders = section['harmonics']
            if not isinstance(orders, list) or not orders or any(
                    isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in orders):
                raise ProfileError('scenario.compare.harmonics', f'must be a list of orders >= 1, got {orders!r}',
                                   source)
            out['harmonics'] = tuple(orders)
        if 'channel' in section:
            if section['channel'] not in CHANNELS:
                raise ProfileError('scenario.compare.channel', f"must be one of {', '.join(CHANNELS)}, "
                                   f"got {section['channel']!r}", source)
            out['channel'] = section['channel']
        if 'methods' in section:
            methods = section['methods']
            if not isinstance(methods, Mapping) or not methods or not all(
                    isinstance(v, Mapping) or v is None for v in methods.values()):
                raise ProfileError('scenario.compare.methods', 'must map method names to parameter mappings', source)
            out['methods'] = {str(k): dict(v or {}) for k, v in methods.items()}
        return cls(**out)


@dataclass(frozen=True)
class CompareScenario:
    """A compare scenario: the plant scenario (amb_common.scenario) plus its ``compare`` and ``thesis``."""

    base: Scenario
    compare: CompareSection
    thesis: Mapping[str, Any] = field(default_factory=dict)

    @property
    def speed(self) -> Mapping[str, Any]:
        return self.base.disturbances['speed']

    def disturbances(self, profile: RigProfile) -> Disturbances:
        """The same parser (and validation) as the plant's, so both modes see one disturbance."""
        return disturbances_from_mapping(self.base.disturbances, profile, self.base.name)

    def replace(self, **changes) -> 'CompareScenario':
        """A copy with fields of the scenario, of its disturbances (masses, runout, speed) or of the compare
        section replaced, by name."""
        groups = {'base': {}, 'disturbances': {}, 'compare': {}}
        names = {'base': {f.name for f in fields(Scenario)} - {'disturbances'},
                 'disturbances': {'masses', 'runout', 'speed'},
                 'compare': {f.name for f in fields(CompareSection)}}
        for key, value in changes.items():
            group = next((g for g, known in names.items() if key in known), None)
            if group is None:
                raise TypeError(f'CompareScenario has no field {key!r}')
            groups[group][key] = value
        base = dataclasses.replace(self.base, disturbances={**self.base.disturbances,
                                                                **groups['disturbances']},
                                   **groups['base'])
        return dataclasses.replace(self, base=base, compare=dataclasses.replace(self.compare, **groups['compare']))

    def with_speed(self, speed_hz: float) -> 'CompareScenario':
        return self.replace(speed={'times_s': [0.0], 'speeds_hz': [float(speed_hz)]})


def profile_scenario(profile_name: str | None) -> str | None:
    """A rig's own calibrated 250 Hz scenario (config/compare_250hz_<profile>.yaml, calibrate_rig), if any."""
    if not profile_name or os.path.sep in profile_name:
        return None
    path = os.path.join(config_directory(), f'compare_250hz_{profile_name}.yaml')
    return path if os.path.exists(path) else None


def load_scenario(path: str | None = None) -> CompareScenario:
    """The compare scenario: amb_common.scenario's schema and validation, plus ``compare`` and ``thesis``.

    Without ``disturbances.speed`` the rotor runs at the thesis experiment's 250 Hz.
    """
    path = path or os.path.join(config_directory(), DEFAULT_SCENARIO)
    base = plant_scenario.load_scenario(path, extensions=('compare', 'thesis'))
    _refuse_unused_sections(base, path)
    if 'speed' not in base.disturbances:
        base = dataclasses.replace(base, disturbances={**base.disturbances,
                                                       'speed': {'times_s': [0.0], 'speeds_hz': [250.0]}})
    thesis = base.extensions.get('thesis', {}) or {}
    if not isinstance(thesis, Mapping):
        raise ProfileError('scenario.thesis', 'must be a mapping', path)
    return CompareScenario(base, CompareSection.from_mapping(base.extensions.get('compare'), path), dict(thesis))


def _refuse_unused_sections(base: Scenario, source: str) -> None:
    """A section this tool would not apply is refused, never dropped: the per-method controller parameters
    are ``compare.methods``; of ``plant:`` the simulated rig's parameters apply (in-process and in the graph
    alike, to the rig only: the controllers keep the nominal profile)."""
    default_nodes = [f.default_factory() for f in fields(Scenario) if f.name == 'nodes'][0]
    unused = {'controller': bool(base.controller), 'extra_nodes': bool(base.extra_nodes), 'report': bool(base.report),
              'expect': bool(base.expect), 'nodes': base.nodes != default_nodes}
    for key, given in unused.items():
        if given:
            raise ProfileError(f'scenario.{key}', 'compare_suppression does not use this section (per-method '
                                                  'controller parameters go under compare.methods); remove it', source)
    profile_names = profile_parameter_names()
    for key in base.plant:
        if key not in profile_names and not key.startswith(PLANT_FAMILY_PREFIXES):
            raise ProfileError(f'scenario.plant.{key}', 'compare_suppression applies only the simulated rig\'s '
                                                        'parameters from plant: (profile values, truth.*, '
                                                        'imperfections.*, modes.*); remove it', source)


# ------------------------------------------------------------------------------------ metrics
def metrics_from_arrays(time_s, angle_rad, currents_a, displacement_m, *, revolutions=None,
                        harmonics=(1, 3, 5, 7), channel: str = 'xb', window_s: float = 0.2,
                        enable_time_s: float | None = None, coil_resistance_ohm: float = 1.0) -> dict:
    """All compare metrics from recorded arrays (time (n,), angle (n,), currents (n,5), displacement (n,5)).

    ``angle_rad`` is unwrapped, or wrapped with ``revolutions`` (the RotorAngle message's fields).
    """
    t = np.asarray(time_s, float)
    theta = np.asarray(angle_rad, float)
    if revolutions is not None:
        theta = theta + TWO_PI * np.asarray(revolutions, float)
    i_all = np.asarray(currents_a, float)
    y_all = np.asarray(displacement_m, float)
    ch = CHANNELS.index(channel)
    start = int(np.searchsorted(t, t[-1] - window_s, side='left'))
    # whole revolutions inside the window that end before the record's last sample
    win = hm.whole_revolutions(theta, start, theta.size - 1)
    if win.stop - win.start < 2:
        raise ValueError('analysis window holds less than one revolution')
    i = i_all[win, ch]
    ph = hm.fit_harmonics(i, theta[win], harmonics).phasor
    amp_db = hm.db(ph, floor=1e-12)
    loss = hm.ac_loss_proxy(i_all[win, :4], coil_resistance_ohm)
    peak = float(np.max(np.abs(i - i.mean())))
    y = y_all[win]
    orbit = []
    for cx, cy in ((0, 2), (1, 3)):
        orbit.append(hm.orbit(y[:, cx], y[:, cy])[2])
    result = {
        'harmonics': list(harmonics), 'amplitude_db': [float(v) for v in amp_db],
        'phasor_a': [[float(p.real), float(p.imag)] for p in ph],
        'peak_ac_a': peak, 'loss_proxy_w': loss, 'orbit_a_m': orbit[0], 'orbit_b_m': orbit[1],
        'window_revolutions': float((theta[win.stop - 1] - theta[win.start]) / TWO_PI), 'convergence_s': None,
    }
    if enable_time_s is not None:
        result['convergence_s'] = hm.ac_rms_convergence_time(i_all[:, ch], theta, t, enable_time_s)
    return result


def harmonic_track(time_s, angle_rad, signal, harmonic: int, window_s: float, step_s: float,
                   start_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Harmonic amplitude [dB re 1] over sliding windows of whole revolutions (for ramps): (t_end, dB)."""
    t = np.asarray(time_s, float)
    theta = np.asarray(angle_rad, float)
    x = np.asarray(signal, float)
    ends, values = [], []
    for t_end in np.arange(start_s + window_s, t[-1] + 1e-12, step_s):
        lo = int(np.searchsorted(t, t_end - window_s))
        hi = int(np.searchsorted(t, t_end, side='right'))
        win = hm.whole_revolutions(theta, lo, hi - 1)
        if win.stop - win.start < 2:
            continue
        ends.append(float(t_end))
        values.append(float(hm.db(hm.fit_harmonics(x[win], theta[win], (harmonic,)).phasor[0], floor=1e-12)))
    return np.array(ends), np.array(values)


# --------------------------------------------------------------------------------------- runs
def method_parameters(scenario: CompareScenario, method: str) -> dict:
    methods = scenario.compare.methods
    if method not in methods:
        raise ValueError(f"method {method!r} is not in the scenario's compare.methods ({', '.join(methods)})")
    params = dict(methods[method])
    if params.get('suppression.method', 'none') != 'none':
        params.setdefault('suppression.enable_after_s', scenario.compare.enable_after_s)
        speeds = scenario.speed['speeds_hz']
        params.setdefault('suppression.design_speeds_hz',
                          sorted({float(min(s for s in speeds if s > 0)), float(max(speeds))}))
    return params


def simulate(profile: RigProfile, scenario: CompareScenario, params: Mapping[str, Any], record_decimate: int = 1):
    """In-process closed loop of one method; returns the ClosedLoopRecord.  The scenario's ``plant:`` changes
    the simulated rig only (its rig-profile values, truth and imperfections); the controller keeps ``profile``."""
    names = profile_parameter_names()
    rig_values = {k: v for k, v in scenario.base.plant.items() if k in names}
    rig = profile.replace(**rig_values) if rig_values else profile
    plant = PlantSimulator(rig, scenario.disturbances(rig), seed=scenario.base.seed,
                           initial_state=scenario.base.initial_state,
                           plant_parameters={k: v for k, v in scenario.base.plant.items() if k not in names})
    core = ControllerCore(profile)
    core.error_plugins, core.command_plugins = build_plugins(profile, params)
    n = int(round(scenario.base.duration_s * profile.control_rate_hz))
    return run_closed_loop(plant, core, n, decimate=record_decimate)


def run_method(method: str, profile: RigProfile, scenario: CompareScenario, keep_record: bool = False) -> dict:
    """One method on one scenario (in-process) → metrics (and the record under 'record' if asked)."""
    params = method_parameters(scenario, method)
    rec = simulate(profile, scenario, params)
    t = rec.step * profile.control_period_s
    suppressing = params.get('suppression.method', 'none') != 'none'
    metrics = metrics_from_arrays(t, rec.angle_rad, rec.currents_a, rec.displacement_m,
                                  revolutions=rec.revolutions, harmonics=scenario.compare.harmonics,
                                  channel=scenario.compare.channel, window_s=scenario.compare.window_s,
                                  enable_time_s=scenario.compare.enable_after_s if suppressing else None,
                                  coil_resistance_ohm=profile.coil_resistance_ohm)
    metrics['method'] = method
    metrics['max_abs_current_a'] = float(np.max(np.abs(rec.currents_a[:, :4])))
    metrics['finite'] = bool(np.all(np.isfinite(rec.currents_a)))
    if keep_record:
        metrics['record'] = rec
    return metrics


def bag_arrays(bag: str, control_rate_hz: float, profile: RigProfile | None = None) -> dict[str, np.ndarray]:
    """time, unwrapped angle (as the rig's angle sensor gives it, decoded with ``profile``'s sensor:
    amb_common.angle_sensing), coil currents (n,5) and measured displacement (n,5) of a bag, by step."""
    from amb_common.angle_sensing import angle_sensor_of, sensed_from_columns
    from amb_common.bag_io import read_by_step

    aligned = read_by_step(bag, ('amb/rotor_angle', 'amb/coil_currents', 'amb/displacement'))
    ra = aligned['amb/rotor_angle']
    theta, _ = sensed_from_columns(ra, np.arange(len(ra)), control_rate_hz,
                                   angle_sensor_of(profile) if profile is not None else None)
    return {'time_s': aligned.steps / control_rate_hz,
            'angle_rad': theta,
            'currents_a': aligned['amb/coil_currents'].columns(CURRENT_FIELDS),
            'displacement_m': aligned['amb/displacement'].columns(DISPLACEMENT_FIELDS)}


def run_method_graph(method: str, profile: RigProfile, scenario: CompareScenario, out_dir: str,
                     timeout_s: float | None = None) -> dict:
    """One method as separate processes (plant_node, controller_node, recorder) → bag → the same metrics.

    A run that does not end levitated with a complete bag raises (amb_common.harness.GraphRunError;
    GraphInterrupted on SIGINT/SIGTERM).
    """
    from pathlib import Path

    from amb_common import harness
    from amb_common.scenario import scenario_from_mapping

    params = method_parameters(scenario, method)
    base = scenario.base
    doc = {'scenario': {'name': f'{base.name}_{method}', 'profile': profile.source_path or profile.name,
                        'duration_s': base.duration_s, 'seed': base.seed,
                        'initial_state': base.initial_state, 'disturbances': dict(base.disturbances),
                        'plant': checked_plant_parameters(profile, base.plant), 'controller': params}}
    graph_scenario = scenario_from_mapping(doc, source=f'{base.name}:{method}')
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bag = str(out / f'{base.name}_{method}_bag')
    harness.run(graph_scenario, out / f'{base.name}_{method}.run', bag=bag, timeout_s=timeout_s).check()
    arrays = bag_arrays(bag, profile.control_rate_hz, profile)
    suppressing = params.get('suppression.method', 'none') != 'none'
    metrics = metrics_from_arrays(**arrays, harmonics=scenario.compare.harmonics, channel=scenario.compare.channel,
                                  window_s=scenario.compare.window_s,
                                  enable_time_s=scenario.compare.enable_after_s if suppressing else None,
                                  coil_resistance_ohm=profile.coil_resistance_ohm)
    metrics.update({'method': method, 'bag': bag,
                    'max_abs_current_a': float(np.max(np.abs(arrays['currents_a'][:, :4]))),
                    'finite': bool(np.all(np.isfinite(arrays['currents_a'])))})
    return metrics


def compare(profile: RigProfile, scenario: CompareScenario, methods=None, graph_dir: str | None = None,
            timeout_s: float | None = None) -> dict[str, dict]:
    """Every method (PID first, the reference): in-process, or as a ROS graph with bags in ``graph_dir``."""
    methods = list(methods or scenario.compare.methods)
    if 'pid' not in methods:
        methods = ['pid'] + methods
    if graph_dir is None:
        results = {m: run_method(m, profile, scenario) for m in methods}
    else:
        results = {m: run_method_graph(m, profile, scenario, graph_dir, timeout_s) for m in methods}
    ref = results['pid']['amplitude_db']
    for r in results.values():
        r['attenuation_db'] = [a - b for a, b in zip(ref, r['amplitude_db'])]
        r['peak_reduction'] = 1.0 - r['peak_ac_a'] / results['pid']['peak_ac_a']
        r['loss_reduction'] = 1.0 - r['loss_proxy_w'] / results['pid']['loss_proxy_w']
    return results


# ----------------------------------------------------------------------------------- calibration
def calibrate(profile: RigProfile, scenario: CompareScenario, targets_db=None, runout_1x_m: float | None = None):
    """Scale the scenario's masses and runout so PID alone gives the target i harmonics (Fig 3.10a).

    Superposition (the loop is linear away from saturation): one PID run with the masses only, one with
    the runout only, read the phasors at each harmonic, scale runout order h (h ≥ 3) to the target and
    the masses so that masses + the order-1 runout reach the 1× target.  Returns a new Scenario.
    """
    targets = targets_db or THESIS_FIG_3_10['pid']
    pid = {'suppression.method': 'none'}
    h = list(scenario.compare.harmonics)

    def phasors(sc):
        rec = simulate(profile, sc, pid)
        t = rec.step * profile.control_period_s
        m = metrics_from_arrays(t, rec.angle_rad, rec.currents_a, rec.displacement_m,
                                revolutions=rec.revolutions, harmonics=h, channel=scenario.compare.channel,
                                window_s=scenario.compare.window_s)
        return [complex(*p) for p in m['phasor_a']]

    u = phasors(scenario.replace(runout=[]))
    r = phasors(scenario.replace(masses=[]))
    runout = [dict(x) for x in scenario.base.disturbances.get('runout', []) or []]
    for k, order in enumerate(h):
        if order == 1:
            continue
        target = 10.0 ** (targets[k] / 20.0)
        # masses contribute only at 1× (u[k] ~ 0 here)
        scale = target / abs(r[k] + u[k])
        for x in runout:
            if int(x['order']) == order:
                x['amplitude_m'] = float(x['amplitude_m']) * scale
    k1 = h.index(1)
    target = 10.0 ** (targets[k1] / 20.0)
    a, b = u[k1], r[k1]
    # |s·a + b| = target  →  s²|a|² + 2s·Re(a·conj b) + |b|² − target² = 0
    qa, qb, qc = abs(a) ** 2, 2.0 * (a * b.conjugate()).real, abs(b) ** 2 - target ** 2
    s = (-qb + math.sqrt(max(qb * qb - 4 * qa * qc, 0.0))) / (2 * qa)
    masses = [dict(m, mass_kg=float(m['mass_kg']) * s) for m in scenario.base.disturbances.get('masses', []) or []]
    return scenario.replace(masses=masses, runout=runout)
