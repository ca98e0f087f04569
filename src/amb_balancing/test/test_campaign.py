"""campaign: tolerance draws, determinism across workers and clusters, failures kept, bad input, Ctrl-C.

The campaigns here are tiny (a few cases of short captures): they check the runner, not the figures.
"""
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from amb_common.profiles import load_profile
from amb_balancing import campaign as cp
from amb_balancing import campaign_cli

THESIS_TOLERANCES = ('k_i=10%', 'k_x=10%', 'sensor_gain=5%')


def _spec(kind='balancing', cases=2, tolerances=THESIS_TOLERANCES, **changes):
    # the nominal model: these test the runner (the default, measured, calibrates first: test_campaign_thesis_rig)
    options = dict(noise_m=1e-6, seed=7, revolutions=4, calibration='nominal')
    options.update(changes)
    return cp.CampaignSpec(kind, 'thesis_compressor', cases, tuple(cp.parse_tolerance(t) for t in tolerances),
                           **options)


def _comparable(result):
    """The records without what may differ between runs of the same campaign (nothing may)."""
    return sorted(result.records, key=lambda r: r['index'])


# ------------------------------------------------------------------------------------ tolerances
@pytest.mark.parametrize('text, key, spread, draws', [
    ('k_i=10%', 'current_stiffness_n_per_a', 0.10, 2),
    ('k_x = 2.5 %', 'position_stiffness_n_per_m', 0.025, 2),
    ('k_x_b=10%', 'position_stiffness_n_per_m', 0.10, 1),
    ('sensor_gain=5%', 'sensor_gain', 0.05, 5),
    ('mass=1e-1%', 'mass_kg', 0.001, 1),
    ('amplifier_bandwidth_hz=0%', 'amplifier_bandwidth_hz', 0.0, 1),
])
def test_tolerance_parses(text, key, spread, draws):
    t = cp.parse_tolerance(text)
    assert (t.key, t.draws) == (key, draws)
    assert t.spread == pytest.approx(spread)


@pytest.mark.parametrize('text, words', [
    ('k_q=10%', "unknown parameter 'k_q'"),
    ('k_i=10', 'expects KEY=SPREAD%'),
    ('k_i=', 'expects KEY=SPREAD%'),
    ('k_i', 'expects KEY=SPREAD%'),
    ('k_i=-5%', 'spread must be >= 0'),
    ('k_i=100%', 'must be < 100'),
    ('sensor_offset_m=5%', 'nominal 0'),
])
def test_bad_tolerance_is_refused_by_name(text, words):
    with pytest.raises(cp.CampaignError, match='--tolerance') as error:
        cp.parse_tolerance(text)
    assert words in str(error.value)


def test_draws_are_uniform_per_bearing_and_channel_and_reach_the_plant():
    profile = load_profile('thesis_compressor')
    spec = _spec(cases=400)
    cases = cp.draw_cases(spec)
    again = cp.draw_cases(spec)
    assert [c.drawn for c in cases] == [c.drawn for c in again]
    assert [c.seed for c in cases] == [c.seed for c in again]
    ki = np.array([c.drawn['k_i'] for c in cases])
    gain = np.array([c.drawn['sensor_gain'] for c in cases])
    assert ki.shape == (400, 2) and gain.shape == (400, 5)
    assert np.all(np.abs(ki) <= 0.10) and np.all(np.abs(gain) <= 0.05)
    # uniform on ±S: mean 0, variance S²/3; the two bearings independent
    assert abs(ki.mean()) < 0.01 and ki.std() == pytest.approx(0.10 / np.sqrt(3), rel=0.1)
    assert abs(np.corrcoef(ki[:, 0], ki[:, 1])[0, 1]) < 0.15
    c = cases[3]
    k0 = profile.current_stiffness_n_per_a
    want = [k0 * (1 + c.drawn['k_i'][j % 2]) for j in range(4)]        # xa, xb, ya, yb
    np.testing.assert_allclose(c.plant_parameters['truth.current_stiffness_n_per_a'], want, rtol=1e-12)
    np.testing.assert_allclose(c.plant_parameters['truth.position_stiffness_n_per_m'],
                               [profile.position_stiffness_n_per_m * (1 + c.drawn['k_x'][j % 2]) for j in range(4)],
                               rtol=1e-12)
    np.testing.assert_allclose(c.plant_parameters['truth.sensor_gain'], [1 + d for d in c.drawn['sensor_gain']],
                               rtol=1e-12)
    assert c.plant_parameters['imperfections.sensor.noise_rms_m'] == [1e-6] * 5
    # a case's draws depend on its index only, not on how many cases the campaign has
    assert cp.draw_cases(_spec(cases=5))[3].drawn == c.drawn


def test_draws_spread_around_the_rigs_own_truth():
    """thesis_rig's truth file is the plant without tolerances; the tolerance spreads around it."""
    from amb_plant.truth import plant_parameters_of, plant_truth

    profile = load_profile('thesis_rig')
    base = plant_truth(profile, plant_parameters_of(profile, {}))
    spec = cp.CampaignSpec('balancing', 'thesis_rig', 3, (cp.parse_tolerance('k_i_a=10%'),))
    for c in cp.draw_cases(spec):
        got = c.plant_parameters['truth.current_stiffness_n_per_a']
        d = c.drawn['k_i_a'][0]
        want = [base.current_stiffness_n_per_a[0] * (1 + d), base.current_stiffness_n_per_a[1],
                base.current_stiffness_n_per_a[2] * (1 + d), base.current_stiffness_n_per_a[3]]
        np.testing.assert_allclose(got, want, rtol=1e-12)


def test_summary_percentiles_attenuation_p5_and_text_counts():
    records = [{'figures': {'error_pct': float(v), 'attenuation_zorc_1x_db': 40.0 + v, 'zone_xa': 'AB'[v % 2]}}
               for v in range(101)]
    s = cp.summarise(records)
    assert s['error_pct'] == {'n': 101, 'p50': 50.0, 'p95': 95.0, 'max': 100.0}
    assert s['attenuation_zorc_1x_db']['p5'] == pytest.approx(45.0)
    assert 'p5' not in s['error_pct']
    assert s['zone_xa'] == {'A': 51, 'B': 50}


# ------------------------------------------------------------------------------ runs on clusters
@pytest.fixture(scope='module')
def one_worker():
    return cp.run_campaign(_spec(), workers=1)


@pytest.mark.slow
def test_a_balancing_case_reports_its_figures(one_worker):
    doc = one_worker.as_dict()
    assert doc['failed'] == 0 and doc['complete'] and doc['cases_finished'] == 2
    for rec in doc['cases']:
        assert rec['status'] == 'ok', rec['reason']
        f = rec['figures']
        # a ±10 % plant identified on the nominal model: off by some per cent, not by orders of magnitude
        assert 0.0 < f['error_pct'] < 30.0 and 0.0 <= f['error_deg'] < 20.0
        assert f['residual_pct'] == pytest.approx(f['error_pct'], rel=1e-9)    # exact correction: |U + C| = |U − Û|
    for name in ('error_pct', 'error_deg', 'residual_pct', 'residual_rounded_pct'):
        assert set(doc['summary'][name]) == {'n', 'p50', 'p95', 'max'}


def test_a_self_calibrated_case_reports_only_finite_figures():
    """Every numeric figure of a stiffness-calibrated case is a number: the force-balance residual is taken
    over the weight-loaded channels (an unloaded x channel has none), so records compare equal across
    workers and the JSON is strict."""
    spec = _spec(cases=1, calibration='stiffness')
    rec = cp.run_case(spec, cp.draw_cases(spec)[0])
    assert rec['status'] == 'ok', rec['reason']
    numbers = {k: v for k, v in rec['figures'].items() if isinstance(v, float)}
    assert 'stiffness_residual_rms_n' in numbers and 'nominal_error_pct' in numbers
    assert all(math.isfinite(v) for v in numbers.values()), numbers
    assert numbers['stiffness_residual_rms_n'] > 0.0


@pytest.mark.slow
def test_one_worker_and_two_workers_give_identical_cases(one_worker):
    two = cp.run_campaign(_spec(), workers=2)
    assert two.workers == 2 and one_worker.workers == 1
    assert _comparable(two) == _comparable(one_worker)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_a_separate_scheduler_and_worker_give_the_local_clusters_cases(one_worker, tmp_path):
    dask = shutil.which('dask') or str(Path(sys.executable).parent / 'dask')
    port = _free_port()
    address = f'tcp://127.0.0.1:{port}'
    env = dict(os.environ, **cp.worker_environment())
    logs = [open(tmp_path / name, 'w') for name in ('scheduler.log', 'worker.log')]
    procs = [subprocess.Popen([dask, 'scheduler', '--host', '127.0.0.1', '--port', str(port),
                               '--dashboard-address', ':0', '--no-show'], env=env, stdout=logs[0],
                              stderr=subprocess.STDOUT, start_new_session=True)]
    try:
        procs.append(subprocess.Popen([dask, 'worker', address, '--nthreads', '1', '--nworkers', '1',
                                       '--no-dashboard'], env=env, stdout=logs[1], stderr=subprocess.STDOUT,
                                      start_new_session=True))
        from distributed import Client
        with Client(address, timeout='60s', set_as_default=False) as client:
            client.wait_for_workers(1, timeout=120)
        remote = cp.run_campaign(_spec(), scheduler=address)
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for log in logs:
            log.close()
    assert remote.scheduler == address and remote.workers == 1
    assert _comparable(remote) == _comparable(one_worker)


@pytest.mark.slow
def test_failing_cases_are_counted_with_their_reason_never_dropped(tmp_path):
    """k_i ±60 %: the CRC's nominal gain exceeds the bound of a weak plant (spectral radius ≥ 1); seed 10 draws
    one such plant (k_i −57 % on bearing A) and one that is not."""
    out = tmp_path / 'fail.json'
    code = campaign_cli.main(['suppression', '--profile', 'thesis_compressor', '--cases', '2', '--tolerance',
                              'k_i=60%', '--methods', 'crc', '--duration-s', '0.5', '--seed', '10', '--workers', '2',
                              '--json', str(out)])
    doc = json.loads(out.read_text())
    assert doc['cases_finished'] == 2 and len(doc['cases']) == 2
    failed = [r for r in doc['cases'] if r['status'] == 'failed']
    assert code == 1 and doc['failed'] == len(failed) == doc['unstable'] == 1, [r['drawn'] for r in doc['cases']]
    for r in failed:
        assert r['reason'].startswith('unstable: crc (spectral radius')
        assert r['figures']['spectral_radius_crc'] >= 1.0
        assert min(r['drawn']['k_i']) < -0.3          # the weak plants
    for r in doc['cases']:
        if r['status'] == 'ok':
            assert r['figures']['spectral_radius_crc'] < 1.0
    # the summary is over the cases that ran ok; a failed case keeps its figures in its own record
    assert doc['summary']['attenuation_crc_1x_db']['n'] == 1


# ---------------------------------------------------------------------------------- the command line
def _cli(*argv, timeout=60, **kwargs):
    env = dict(os.environ)
    return subprocess.run([sys.executable, '-m', 'amb_balancing.campaign_cli', *argv], capture_output=True, text=True,
                          timeout=timeout, env=env, **kwargs)


@pytest.mark.parametrize('argv, words', [
    (['--cases', '0'], '--cases: must be a whole number > 0'),
    (['--cases', '-3'], '--cases: must be a whole number > 0'),
    (['--cases', '2', '--tolerance', 'k_q=10%'], "--tolerance: unknown parameter 'k_q'"),
    (['--cases', '2', '--tolerance', 'k_i=10'], '--tolerance: expects KEY=SPREAD%'),
    (['--cases', '2', '--tolerance', 'k_i=-10%'], '--tolerance: k_i spread must be >= 0'),
    (['--cases', '2', '--noise-m', '-1'], '--noise-m'),
])
def test_bad_input_is_one_line_and_exit_2(argv, words, capsys):
    try:
        code = campaign_cli.main(['balancing', '--profile', 'thesis_compressor', *argv])
    except SystemExit as stop:      # argparse's own checks exit from parse_args
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2
    assert words in err and len(err.strip().splitlines()) == 1 and 'Traceback' not in err


def test_bad_input_exit_code_of_the_process():
    done = _cli('balancing', '--profile', 'thesis_compressor', '--cases', '0')
    assert done.returncode == 2 and done.stderr.strip().count('\n') == 0 and '--cases' in done.stderr


def test_an_unreachable_scheduler_is_a_clear_error_within_10_s(capsys):
    address = f'tcp://127.0.0.1:{_free_port()}'         # nothing listens there
    start = time.monotonic()
    code = campaign_cli.main(['balancing', '--profile', 'thesis_compressor', '--cases', '1', '--scheduler', address])
    wall = time.monotonic() - start
    err = capsys.readouterr().err
    assert code == 2 and wall < 10.0, (code, wall)
    assert err.startswith(f'campaign: error: --scheduler: cannot reach {address}') and err.count('\n') == 1
    done = _cli('balancing', '--profile', 'thesis_compressor', '--cases', '1', '--scheduler', 'tcp://127.0.0.1')
    assert done.returncode == 2 and 'tcp://HOST:PORT' in done.stderr and done.stderr.count('\n') == 1, done.stderr


@pytest.mark.slow
def test_sigint_stops_the_workers_and_keeps_the_finished_cases(tmp_path):
    out = tmp_path / 'run.json'
    proc = subprocess.Popen([sys.executable, '-m', 'amb_balancing.campaign_cli', 'balancing', '--profile',
                             'thesis_compressor', '--cases', '40', '--revolutions', '4', '--workers', '2',
                             '--seed', '5', '--json', str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 240
        finished = 0
        while time.monotonic() < deadline and proc.poll() is None:
            if out.exists():
                finished = json.loads(out.read_text())['cases_finished']
                if finished >= 2:
                    break
            time.sleep(0.5)
        assert finished >= 2, 'no case finished in time'
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    doc = json.loads(out.read_text())
    assert doc['interrupted'] and not doc['complete']
    assert finished <= doc['cases_finished'] < 40
    assert len(doc['cases']) == doc['cases_finished']
    assert all(r['status'] == 'ok' and 'error_pct' in r['figures'] for r in doc['cases'])
    assert 'INTERRUPTED' in stdout and 'interrupted after' in stderr
    # the finished cases are the campaign's own: the same index gives the same record in a fresh run
    first = min(doc['cases'], key=lambda r: r['index'])
    again = cp.run_case(cp.CampaignSpec('balancing', 'thesis_compressor', 40, (), revolutions=4, seed=5),
                        cp.draw_cases(cp.CampaignSpec('balancing', 'thesis_compressor', 40, (), revolutions=4,
                                                      seed=5))[first['index']])
    assert json.loads(json.dumps(again)) == first


# ------------------------------------------------------------------------------ the other kinds, one case
@pytest.mark.slow
def test_a_sensitivity_case_measures_the_drawn_plants_peak():
    """The S0 peak of a drawn plant (k_i −, sensor gain +: a stiffer loop) is the simulated plant's own, not the
    nominal model's."""
    from amb_balancing.rig_calibration import true_s0
    from amb_balancing import sensitivity as sens

    spec = cp.CampaignSpec('sensitivity', 'thesis_compressor', 1, (cp.parse_tolerance('sensor_gain=30%'),),
                           seed=2, points=3, channels=('xa',))
    case = cp.draw_cases(spec)[0]
    rec = cp.run_case(spec, case)
    assert rec['status'] == 'ok', rec['reason']
    profile = load_profile('thesis_compressor')
    freqs = sens.sweep_frequencies(profile, 3, 10.0, 0.0)
    want = float(np.max(20 * np.log10(np.abs(true_s0(profile, case.plant_parameters, freqs)[:, 0]))))
    nominal = float(np.max(sens.db(sens.analytic_s0(profile, freqs)[:, 0])))
    assert abs(case.drawn['sensor_gain'][0]) > 0.1          # a plant that differs
    assert rec['figures']['s0_peak_db_xa'] == pytest.approx(want, abs=0.1)
    assert abs(rec['figures']['s0_peak_db_xa'] - nominal) > 0.3
    assert rec['figures']['zone_xa'] == sens.zone(rec['figures']['s0_peak_db_xa'])


@pytest.mark.slow
def test_a_speed_case_reports_the_estimators_error():
    spec = cp.CampaignSpec('speed', 'molecular_pump', 1, (cp.parse_tolerance('k_i=10%'),), seed=1, speed_hz=105.0,
                           from_hz=100.0, rate_hz_s=20.0, hold_s=0.1, lead_s=1.0)
    rec = cp.run_case(spec, cp.draw_cases(spec)[0])
    assert rec['status'] == 'ok', rec['reason']
    f = rec['figures']
    assert 0.0 < f['first_lock_s'] < 1.0 and f['touchdowns'] == 0
    assert 0.0 < f['max_locked_error_hz'] < 2.0
    assert f['max_error_hz'] >= f['max_locked_error_hz']


def test_the_default_calibration_is_measured():
    assert cp.CampaignSpec('balancing', 'thesis_compressor', 1).calibration == 'measured'


def test_summary_of_the_thesis_kinds_signed_errors_has_p5_and_min():
    records = [{'figures': {'zero_current_thesis_mag_A_pct': float(v) - 50.0}} for v in range(101)]
    s = cp.summarise(records)['zero_current_thesis_mag_A_pct']
    assert s['min'] == -50.0 and s['p5'] == pytest.approx(-45.0) and s['max'] == 50.0


@pytest.mark.slow
def test_a_thesis_case_reports_the_thesis_comparison():
    """kind thesis (the §4.3 experiment): the residual is scaled to a third of the displacement with the masses
    (measured on the case's rig, as the thesis' Fig 4.5), the identification is compared with the added masses,
    and the correction on 36 holes lowers the 1× current at the speed."""
    spec = cp.CampaignSpec('thesis', 'thesis_rig', 1, speed_hz=250.0, revolutions=20)
    rec = cp.run_case(spec, cp.draw_cases(spec)[0])
    assert rec['status'] == 'ok', rec['reason']
    f = rec['figures']
    assert f['residual_mg'] > 0.0 and f['before_displacement_250hz_um'] > 0.0
    for p in 'AB':
        assert abs(f[f'zero_current_thesis_mag_{p}_pct']) < 100.0 and abs(f[f'zero_current_thesis_deg_{p}']) < 90.0
    assert f['after_current_250hz_a'] < 0.3 * f['before_current_250hz_a']
