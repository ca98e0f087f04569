"""The plant with every imperfection on, under the real controller, in-process: one seed, one run; the
controller only ever holds the nominal profile."""
import os

import numpy as np
import pytest

from amb_balancing.closed_loop import run_closed_loop
from amb_common.profiles import load_profile
from amb_common.scenario import disturbances_from_mapping, load_scenario
from amb_controller.core import ControllerCore
from amb_plant.simulator import PlantSimulator

HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIO = os.path.join(HERE, os.pardir, os.pardir, 'amb_plant', 'scenarios', 'all_imperfections.yaml')


def run(seed=None, plant_parameters=None):
    sc = load_scenario(SCENARIO)
    profile = load_profile(sc.profile)
    params = sc.plant if plant_parameters is None else plant_parameters
    plant = PlantSimulator(profile, disturbances_from_mapping(sc.disturbances, profile),
                           seed=sc.seed if seed is None else seed, initial_state=sc.initial_state,
                           plant_parameters=params)
    core = ControllerCore(profile)
    record = run_closed_loop(plant, core, int(round(sc.duration_s * profile.control_rate_hz)))
    return profile, plant, core, record


def test_every_imperfection_on_one_seed_one_run():
    profile, plant, core, one = run()
    _, _, _, two = run()
    for field in ('displacement_m', 'true_displacement_m', 'currents_a', 'command_a', 'angle_rad', 'speed_hz'):
        np.testing.assert_array_equal(getattr(one, field), getattr(two, field))
    # PID lifts off and holds the rotor: well inside the clearance at 250 Hz
    late = one.true_displacement_m[-1000:, :4]
    assert np.all(np.isfinite(late)) and np.max(np.abs(late)) < 0.2 * profile.backup_clearance_m
    # the plant is not the profile, the controller's copy is
    assert plant.profile.mass_kg == pytest.approx(1.02 * profile.mass_kg)
    assert core.profile is profile and not any(k.startswith(('truth.', 'imperfections.', 'modes.'))
                                               for k in core.profile.extra)
    _, _, _, other = run(seed=12)
    assert not np.array_equal(one.displacement_m, other.displacement_m)
    _, _, _, ideal = run(plant_parameters={})
    assert not np.allclose(one.displacement_m, ideal.displacement_m, atol=1e-7)


def test_the_controller_only_ever_holds_the_nominal_profile(monkeypatch):
    """Runtime check: a --mismatch reaches the plant, while every ControllerCore built by the experiment
    gets the nominal RigProfile object (no truth, no imperfections in it)."""
    from amb_balancing import compare_suppression as cs
    received = []

    class Spy(ControllerCore):
        def __init__(self, profile, *args, **kwargs):
            received.append(profile)
            super().__init__(profile, *args, **kwargs)

    monkeypatch.setattr(cs, 'ControllerCore', Spy)
    scenario = cs.load_scenario().replace(duration_s=0.3)
    profile = load_profile(scenario.base.profile)
    from amb_plant.truth import plant_overrides
    mismatched = scenario.replace(plant=plant_overrides(None, ['k_i=-10%', 'k_x=+10%']))
    pid_true = cs.run_method('pid', profile, mismatched)
    pid_nominal = cs.run_method('pid', profile, scenario)
    assert received and all(p is profile for p in received)
    assert not any(k.startswith(('truth.', 'imperfections.')) for k in profile.extra)
    # the plant did change: the 1x current differs by more than rounding
    assert abs(pid_true['amplitude_db'][0] - pid_nominal['amplitude_db'][0]) > 0.1


def test_nothing_outside_the_plant_reads_the_truth():
    """Source check: only amb_plant builds a PlantTruth; other packages may only forward the CLI options
    (add_truth_arguments, plant_overrides, checked_plant_parameters) to the plant.  The one exception is
    the calibration (rig_calibration, behind calibrate_rig): it fits the truth, modelling what the rig
    would measure, and hands it to nobody but the plant's truth file."""
    import re
    from pathlib import Path
    src = Path(HERE).parents[1]
    forwarders = {'add_truth_arguments', 'plant_overrides', 'checked_plant_parameters', 'truth'}
    offenders = []
    for path in src.glob('amb_*/amb_*/*.py'):
        if path.parts[-3] == 'amb_plant' or path.name == 'rig_calibration.py':
            continue
        text = path.read_text(encoding='utf-8')
        for match in re.finditer(r'from amb_plant\.truth import ([\w, ]+)|amb_plant\.truth\.(\w+)', text):
            names = {n.strip() for n in (match.group(1) or match.group(2)).split(',')}
            if names - forwarders:
                offenders.append(f'{path.name}: {sorted(names - forwarders)}')
        if re.search(r'\bPlantTruth\b|\.truth\.profile\b|(?<!amb_)plant\.truth\b', text):
            offenders.append(f'{path.name}: reads the plant truth')
    assert offenders == []


# the plant's true motion in the compiled loop: the names drive_motion fills, and what may read them
TRUE_MOTION = {'now', 'mid', 'angle_mid', 'omega_mid', 'alpha_mid'}


def _true_motion_readers(source: str, function: str) -> list[str]:
    """The statements (or if/while tests) of ``function`` that read a TRUE_MOTION name, as source text."""
    import ast
    tree = ast.parse(source)
    fn = next(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == function)
    parents = {}
    for node in ast.walk(fn):
        for child in ast.iter_child_nodes(node):
            parents[child] = node
    found = set()
    for node in ast.walk(fn):
        if isinstance(node, ast.Name) and node.id in TRUE_MOTION and isinstance(node.ctx, ast.Load):
            up = node
            while not isinstance(parents[up], (ast.stmt,)) or (
                    isinstance(parents[up], (ast.If, ast.While)) and up is not parents[up].test):
                up = parents[up]
                if isinstance(up, ast.stmt):
                    break
            owner = parents[up] if not isinstance(up, ast.stmt) else up
            text = ast.unparse(owner.test if isinstance(owner, (ast.If, ast.While)) else owner)
            found.add(text.split('\n')[0])
    return sorted(found)


def test_nothing_but_the_plant_reads_the_true_angle():
    """Source check: the true angle and speed (kernels.drive_motion, PlantSimulator._speed) are read in amb_plant
    only, and in the compiled loop (which runs the plant's kernels) only by the plant's kernels -- the step,
    imperfection, advance kernels, the sensor kernel (amb_plant.angle_sensor) -- and the plant's choice of
    discretisation.  The controller's angle comes from the sensor's reading through its reader
    (amb_common.angle_sensing.decode_kernel)."""
    import re
    from pathlib import Path
    src = Path(HERE).parents[1]
    offenders = []
    for path in src.glob('amb_*/amb_*/*.py'):
        if path.parts[-3] == 'amb_plant':
            continue
        text = path.read_text(encoding='utf-8')
        if re.search(r'\bdrive_motion\b|\._speed\(|\bschedule_arrays\b|\.angle_sensor\.(st|out)\b', text) and \
                path.name != 'compiled_loop.py':
            offenders.append(path.name)
    assert offenders == []
    allowed = (r"^pk\.\w+\(", r"^\w+ = pk\.\w+\(", r"^flags \|?= pk\.\w+\(",
               r"^counters\[C_ANGLE\] \+= sensor_kernel\(",
               r'^(angle_mid|omega_mid|alpha_mid) = mid\[\d\]$', r'^motion\[\d\] = (angle|omega|alpha)_mid$',
               r'^ramping = alpha_mid != 0\.0$', r'^omega_mid != const_omega or omega_mid != sub_omega$',
               r'^cell = omega_mid / grid_rad_s$', r'^out_float\[0\] = omega_mid$',
               r'^rec_true_speed\[r\] = now\[1\] / TWO_PI$')       # the record's ground truth, for analysis only
    text = (src / 'amb_balancing' / 'amb_balancing' / 'compiled_loop.py').read_text(encoding='utf-8')
    readers = _true_motion_readers(text, 'loop_kernel')
    assert any(r.startswith('counters[C_ANGLE] += sensor_kernel(') for r in readers)    # the check sees them
    assert [r for r in readers if not any(re.match(a, r) for a in allowed)] == []


@pytest.mark.parametrize('compiled', [False, True])
def test_the_controller_sees_the_encoder_not_the_rotor(compiled):
    """An encoder of N counts: every angle the controller took is a whole count (θ_i + 2π·c/N) and lags the true
    angle by less than one count; its speed is a whole number of counts over the window."""
    from amb_common.angle_sensing import with_angle_sensor
    profile = with_angle_sensor(load_profile('thesis_compressor'), kind='encoder', counts_per_rev=500,
                                speed_window_s=0.002)
    from amb_common.disturbances import Disturbances, SpeedSchedule
    plant = PlantSimulator(profile, Disturbances(speed=SpeedSchedule.constant(233.3)), initial_state='centred')
    rec = run_closed_loop(plant, ControllerCore(profile), 3000, compiled=compiled)
    counts = rec.angle_rad * 500 / (2 * np.pi)
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-9)      # whole counts (to rounding)
    true = 2 * np.pi * 233.3 * rec.step * profile.control_period_s
    lag = true - rec.unwrapped_angle_rad
    assert np.all((lag >= -1e-9) & (lag < 2 * np.pi / 500)) and lag.max() > 0.5 * 2 * np.pi / 500
    window_counts = rec.speed_hz[25:] * 500 * 25 * profile.control_period_s
    np.testing.assert_allclose(window_counts, np.round(window_counts), atol=1e-9)
    assert np.any(rec.speed_hz[25:] != 233.3)


def test_no_angle_sensor_refuses_the_plugins_that_need_one():
    """kind none: CRC/ZORC on the angle timing, the notch and LMS refuse to start in one line naming the reason;
    ZORC on the set-speed timing needs no angle and runs."""
    from amb_controller.plugins import build_plugins
    from amb_common.angle_sensing import with_angle_sensor
    profile = with_angle_sensor(load_profile('thesis_compressor'), kind='none')
    for method in ('crc', 'zorc', 'notch', 'lms'):
        with pytest.raises(ValueError, match="needs a rotor angle and the profile's angle_sensor.kind is none"):
            build_plugins(profile, {'suppression.method': method})
    errors, _ = build_plugins(profile, {'suppression.method': 'zorc', 'suppression.timing': 'set_speed',
                                        'suppression.set_speed_hz': 250.0})
    assert errors[0].set_speed_hz == 250.0
    from amb_controller.cross_feedback import build_cross_feedback
    with pytest.raises(ValueError, match="angle_sensor.kind is none"):
        build_cross_feedback(profile)
    assert build_cross_feedback(profile, {'speed_source': 'estimator'}) is not None
    keyphasor = with_angle_sensor(load_profile('thesis_compressor'), kind='keyphasor', min_speed_hz=100.0)
    with pytest.raises(ValueError, match="below the keyphasor's stated minimum"):
        build_plugins(keyphasor, {'suppression.method': 'zorc', 'suppression.min_speed_hz': 50.0})
