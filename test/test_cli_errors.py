"""Every CLI refuses a bad argument in one line naming it, exit code 2, never a traceback.

Before: ``speed_ramp --rate-hz-s 0`` raised ZeroDivisionError, ``balance_scenario --mass-a garbage``
showed an ArgumentTypeError traceback (so did ``--sweep garbage``, ``--slow-roll-hz 0``,
``sensitivity_sweep --tones-per-run 0``, ``speed_ramp --profile nosuch``), argparse printed its usage
before the error, several zero or negative values were accepted, and ``python -m amb_common.bag_io recover``
on random bytes wrote an empty bag and exited 0.  The CLIs are called in-process (their ``main``).
"""
import importlib
import os

import pytest

CLIS = {
    'run_scenario': 'amb_balancing.run_scenario_cli:main',
    'speed_ramp': 'amb_balancing.speed_ramp_cli:main',
    'compare_suppression': 'amb_balancing.compare_suppression_cli:main',
    'balance_scenario': 'amb_balancing.balance_scenario:main',
    'sensitivity_sweep': 'amb_balancing.sensitivity_sweep:main',
    'analyze': 'amb_balancing.analyze:main',
    'stiffness_identification': 'amb_balancing.stiffness_identification:main',
    'root_locus_design': 'amb_controller.root_locus:main',
    'bag_io': 'amb_common.bag_io:_main',
    'calibrate_rig': 'amb_balancing.calibrate_rig:main',
    'modal': 'amb_plant.modal:main',
}
DEFAULT = os.path.join(os.path.dirname(__file__), os.pardir, 'src', 'amb_plant', 'scenarios', 'default.yaml')

CASES = [
    ('run_scenario', [], 'the following arguments are required: scenario'),
    ('run_scenario', [DEFAULT, '--timeout-s', '0'], '--timeout-s: must be a finite number > 0'),
    ('run_scenario', [DEFAULT, '--bogus'], 'unrecognized arguments: --bogus'),
    ('run_scenario', ['no_such_scenario.yaml'], 'no such file'),
    ('speed_ramp', ['--in-process', '--rate-hz-s', '0'], '--rate-hz-s: must be a finite number > 0'),
    ('speed_ramp', ['--in-process', '--from-hz', '-5'], '--from-hz: must be a finite number >= 0'),
    ('speed_ramp', ['--in-process', '--hold-s', '-1'], '--hold-s'),
    ('speed_ramp', ['--in-process', '--decimate', '0'], '--decimate: must be a whole number > 0'),
    ('speed_ramp', ['--in-process', '--window-s', '0'], '--window-s'),
    ('speed_ramp', ['--in-process', '--window-s', '1000'], '--window-s 1000 is longer than the run'),
    ('speed_ramp', ['--in-process', '--profile', 'nosuch'], "unknown profile 'nosuch'"),
    ('speed_ramp', ['--in-process', '--estimator', 'garbage'], '--estimator takes NAME=VALUE'),
    ('compare_suppression', ['--speed-hz', '0'], '--speed-hz: must be a finite number > 0'),
    ('compare_suppression', ['--methods', 'nosuch'], "--methods: nosuch not in the scenario's compare.methods"),
    ('compare_suppression', ['--timeout-s', '-1'], '--timeout-s'),
    ('compare_suppression', ['--profile', 'nosuch'], "unknown profile 'nosuch'"),
    ('balance_scenario', ['--mass-a', 'garbage'], "--mass-a: mass must look like '596mg@-140'"),
    ('balance_scenario', ['--mass-b=-5mg@10'], '--mass-b: mass must be >= 0'),
    ('balance_scenario', ['--sweep', '100,garbage'], '--sweep: must be a finite number > 0'),
    ('balance_scenario', ['--slow-roll-hz', '0'], '--slow-roll-hz'),
    ('balance_scenario', ['--trial-mg', '-5'], '--trial-mg'),
    ('balance_scenario', ['--revolutions', '0'], '--revolutions: must be a whole number > 0'),
    # issue #24: refused before the run (the default calibration, measured, injects at speed and at the slow roll)
    ('balance_scenario', ['--injection-current-a', '6', '--sweep', ''],
     'the injection of 6 A at 250 Hz would saturate the amplifier: with the weight'),
    ('balance_scenario', ['--profile', 'thesis_rig', '--injection-current-a', '4', '--sweep', ''],
     'V of the 50 V supply (coil 9.4 mH)'),
    ('balance_scenario', ['--injection-current-a', '0.5', '--sweep', ''],
     'the slow-roll injection of 0.5 A at 30 Hz would move the rotor by'),
    ('balance_scenario', ['--injection-current-a', '-1'], '--injection-current-a: must be a finite number > 0'),
    ('balance_scenario', ['--speed-hz', '80', '--sweep', ''], 'within 20% of the rigid-body resonance at 73.8 Hz'),
    ('balance_scenario', ['--slow-roll-hz', '95', '--sweep', ''],
     'slow-roll speed 95.0 Hz is within 20% of the loop mode at'),
    ('balance_scenario', ['--compensation', 'multi_speed', '--sweep', ''],
     'the multi-speed runout fit needs at least 2 distinct speeds'),
    ('balance_scenario', ['--compensation', 'multi_speed', '--runout-speeds-hz', '250', '--sweep', ''],
     'needs at least 2 distinct speeds (the balancing speed 250 Hz and 1 more'),
    ('sensitivity_sweep', ['--profile', 'thesis_compressor', '--in-process', '--speed-hz', '-1'], '--speed-hz'),
    ('sensitivity_sweep', ['--profile', 'thesis_compressor', '--tones-per-run', '0'], '--tones-per-run'),
    ('sensitivity_sweep', ['--profile', 'thesis_compressor', '--in-process', '--channels', 'qq'],
     "unknown channel 'qq'"),
    ('analyze', ['no_such_bag'], 'no such bag'),
    ('analyze', ['no_such_bag', '--window', 'garbage'], "--window: window 'garbage': expected t0:t1"),
    ('analyze', ['no_such_bag', '--harmonics', 'x'], '--harmonics: expected positive integers'),
    ('analyze', ['no_such_bag', '--resistance', '-1'], '--resistance'),
    ('stiffness_identification', ['--mass-kg', '0'], '--mass-kg: must be a finite number > 0'),
    ('stiffness_identification', ['--noise-a', '-1'], '--noise-a'),
    ('stiffness_identification', ['--csv', 'no_such.csv'], 'No such file'),
    ('root_locus_design', ['--overshoot', '2'], '--overshoot: must be a number between 0 and 1'),
    ('root_locus_design', ['--delay-samples', '-1'], '--delay-samples'),
    # misspelt plant overrides are refused up front by every tool that takes them, with the nearest valid key
    ('speed_ramp', ['--in-process', '--mismatch', 'mas=+5%'], "unknown key 'mas'; did you mean 'mass'?"),
    ('compare_suppression', ['--mismatch', 'k_xa=2.5e5'], "unknown key 'k_xa'; did you mean 'k_x'?"),
    ('balance_scenario', ['--mismatch', 'k_ii=-10%'], "unknown key 'k_ii'; did you mean 'k_i'?"),
    ('sensitivity_sweep', ['--profile', 'thesis_compressor', '--in-process', '--mismatch', 'mass_kgg=1%'],
     "did you mean 'mass_kg'?"),
    # calibrate_rig printed argparse's usage, took a margin <= 0, and read --scenario only after its S0 fit
    ('calibrate_rig', ['--gain-margin', 'abc'], '--gain-margin: must be a finite number > 0'),
    ('calibrate_rig', ['--gain-margin', '0'], '--gain-margin: must be a finite number > 0'),
    ('calibrate_rig', ['--scenario', 'no_such.yaml'], 'no such file: no_such.yaml'),
    ('calibrate_rig', ['--profile', 'nosuch'], "unknown profile 'nosuch'"),
    ('calibrate_rig', ['--free', ''], "'--free': declares nothing to fit"),     # was a quiet exit 0
    ('modal', ['no_such_shaft.yaml', 'thesis_compressor', '--count', '0'], '--count: must be a whole number > 0'),
    ('modal', ['no_such_shaft.yaml', 'thesis_compressor'], 'no_such_shaft.yaml'),
    ('bag_io', [], 'the following arguments are required: cmd'),
    ('bag_io', ['info', 'no_such_bag'], 'no such bag'),
]


def call(cli: str, argv) -> int:
    module, func = CLIS[cli].split(':')
    main = getattr(importlib.import_module(module), func)
    try:
        return main(list(argv))
    except SystemExit as stop:
        return stop.code


@pytest.mark.parametrize('cli, argv, message', CASES, ids=[f'{c} {" ".join(a)}' for c, a, _ in CASES])
def test_a_bad_argument_is_one_line_and_exit_2(cli, argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = call(cli, argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count('\n') == 1 and err.endswith('\n'), err
    assert message in err


def test_recover_refuses_what_is_not_mcap(tmp_path, capsys):
    """Random bytes named .mcap: refused, nothing written (it wrote an empty bag and exited 0)."""
    bag = tmp_path / 'killed'
    bag.mkdir()
    (bag / 'killed_0.mcap').write_bytes(os.urandom(4096))
    assert call('bag_io', ['recover', str(bag)]) == 2
    err = capsys.readouterr().err
    assert 'not an MCAP file' in err and err.count('\n') == 1
    assert not (tmp_path / 'killed_recovered').exists()
    # an MCAP file cut inside its header holds no message: refused as well
    (bag / 'killed_0.mcap').write_bytes(b'\x89MCAP0\r\n' + os.urandom(40))
    assert call('bag_io', ['recover', str(bag)]) == 2
    assert 'no complete message' in capsys.readouterr().err
    assert not (tmp_path / 'killed_recovered').exists()


TRUTH_CASES = [
    # (tool, argv with {scenario} / {truth}, the file's content, what the line says)
    ('run_scenario', ['{scenario}', '--run-dir', '{run}'], {'truth': {'masss_kg': 4.0}},
     "'scenario.plant.truth.masss_kg'", "did you mean 'truth.mass_kg'?"),
    ('run_scenario', ['{scenario}', '--run-dir', '{run}'], {'imperfections': {'sensor': {'lowpass_ordr': 2}}},
     "'scenario.plant.imperfections.sensor.lowpass_ordr'", "did you mean 'imperfections.sensor.lowpass_order'?"),
    # a value needs the profile: refused by run_scenario before any node starts (the plant refused it later)
    ('run_scenario', ['{scenario}', '--run-dir', '{run}'], {'truth': {'mass_kg': -4.0}},
     "'scenario.plant.truth.mass_kg'", '> 0'),
    ('run_scenario', ['{scenario}', '--run-dir', '{run}'], {'imperfections': {'amplifier': {'inductance_h': 0.01}}},
     "'scenario.plant.imperfections.amplifier.supply_voltage_v'", 'must be a finite number'),
    ('speed_ramp', ['--in-process', '--truth', '{truth}'], {'plant_truth': {'inertia_radial_kgm': 1.0}},
     "'truth.inertia_radial_kgm'", "did you mean 'truth.inertia_radial_kgm2'?"),
    ('compare_suppression', ['--truth', '{truth}'], {'imperfections': {'speed': {'ripple_fractin': 0.01}}},
     "'imperfections.speed.ripple_fractin'", "did you mean 'imperfections.speed.ripple_fraction'?"),
    ('balance_scenario', ['--truth', '{truth}'], {'plant_truth': {'sensor_gains': [1.0] * 5}},
     "'truth.sensor_gains'", "did you mean 'truth.sensor_gain'?"),
]


@pytest.mark.parametrize('cli, argv, content, name, message', TRUTH_CASES,
                         ids=[f'{c} {m}' for c, _, _, _, m in TRUTH_CASES])
def test_a_bad_plant_override_is_refused_up_front(cli, argv, content, name, message, capsys, tmp_path,
                                                  monkeypatch):
    """``truth.*``, ``imperfections.*`` and ``modes.*`` were checked only when the plant started: a misspelt
    one in a scenario reached the graph, and a bad value failed a node, not the tool, with exit 3."""
    import yaml
    monkeypatch.chdir(tmp_path)
    scenario = tmp_path / 'scenario.yaml'
    scenario.write_text(yaml.safe_dump({'scenario': {'name': 'bad_plant', 'profile': 'thesis_compressor',
                                                     'duration_s': 0.1, 'plant': content}}))
    truth = tmp_path / 'truth.yaml'
    truth.write_text(yaml.safe_dump(content))
    code = call(cli, [a.format(scenario=scenario, truth=truth, run=tmp_path / 'run') for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count('\n') == 1 and err.endswith('\n'), err
    assert name in err and message in err, err
    assert not (tmp_path / 'run').exists()          # nothing started


SENSOR_CASES = [
    # (the profile's angle_sensor section, what the line says)
    ({'kind': 'resolver'}, "'angle_sensor.kind'", "unknown sensor kind 'resolver'"),
    ({'kind': 'encoder', 'counts_per_rev': 0, 'speed_window_s': 0.01}, "'angle_sensor.counts_per_rev'",
     'must be > 0'),
    ({'kind': 'keyphasor', 'min_speed_hz': 1000.0}, "'angle_sensor.min_speed_hz'",
     'the keyphasor is slower than its stated minimum'),
]


@pytest.mark.parametrize('cli', ['compare_suppression', 'speed_ramp', 'balance_scenario'])
@pytest.mark.parametrize('sensor, name, message', SENSOR_CASES, ids=[m for _, _, m in SENSOR_CASES])
def test_a_bad_angle_sensor_is_one_line_and_exit_2(cli, sensor, name, message, capsys, tmp_path, monkeypatch):
    """The profile's declared angle sensor (amb_common.angle_sensing) is checked when the profile loads."""
    import yaml
    from amb_common.profiles import read_parameter_file, resolve_profile_path
    monkeypatch.chdir(tmp_path)
    params = read_parameter_file(resolve_profile_path('thesis_compressor'))
    params = {k: v for k, v in params.items() if not k.startswith('angle_sensor.')}
    params.update({f'angle_sensor.{k}': v for k, v in sensor.items()})
    path = tmp_path / 'bad_sensor.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
    argv = ['--profile', str(path)] + (['--in-process'] if cli == 'speed_ramp' else [])
    code = call(cli, argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count('\n') == 1 and err.endswith('\n'), err
    assert name in err and message in err, err
