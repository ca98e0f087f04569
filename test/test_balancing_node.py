"""Integration: balancing_node on a running graph (run_scenario) and its bag-mode refusal.

The graph test runs the thesis compressor centred at a constant 250 Hz with the thesis' masses
(A 596 mg∠−140°, B 559 mg∠−125°) and a small 1× runout; balancing_node starts once at 0.1 s of simulated
time, switches the controller to ZORC zero-current control, settles 0.15 s, captures 20 revolutions,
identifies (no runout compensation: the graph cannot do a slow roll; the in-process tests cover it) and
attaches the correction through amb/attach_mass.
"""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.ros

TRUTH = {'A': (596.0, -140.0), 'B': (559.0, -125.0)}   # mg, deg


def _scenario(tmp_path: Path, result_file: Path, method: str = 'zorc', duration_s: float = 0.9,
              **node_params) -> Path:
    from amb_common.profiles import load_profile, profile_to_parameters, resolve_profile_path

    params = profile_to_parameters(load_profile(resolve_profile_path('thesis_compressor')))
    # the nominal model: these runs test the node's mechanics in a short graph (the default, measured,
    # calibrates first: test_balance_scenario_graph_mode)
    params.update({'method': method, 'revolutions': 20, 'settle_s': 0.15, 'attach': True, 'calibration': 'nominal',
                   'auto_start_s': 0.1, 'result_file': str(result_file), 'timeout_s': 60.0})
    params.update(node_params)
    doc = {'scenario': {
        'name': 'balancing_node_test', 'profile': 'thesis_compressor', 'duration_s': duration_s, 'seed': 0,
        'initial_state': 'centred',
        'disturbances': {
            'masses': [{'plane': p, 'mass_kg': m * 1e-6, 'angle_deg': a} for p, (m, a) in TRUTH.items()],
            'runout': [{'plane': 'A', 'order': 1, 'amplitude_m': 0.2e-6, 'phase_deg': 30.0},
                       {'plane': 'B', 'order': 1, 'amplitude_m': 0.2e-6, 'phase_deg': -60.0}],
            'speed': {'times_s': [0.0], 'speeds_hz': [250.0]}},
        # lock-step: a loaded machine can pause the graph for seconds; that is not a stale sensor
        'controller': {'stale_timeout_s': 60.0},
        'plant': {'command_timeout_s': 60.0},
        'extra_nodes': [{'package': 'amb_balancing', 'executable': 'balancing_node', 'parameters': params}]}}
    path = tmp_path / 'scenario.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def _angle_err_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_graph_identifies_and_attaches(ros_env, tmp_path, ros_exe):
    result_file = tmp_path / 'result.json'
    run_dir = tmp_path / 'run'
    scenario = _scenario(tmp_path, result_file)
    bag = tmp_path / 'bag'
    proc = subprocess.run([sys.executable, '-m', 'amb_plant.run_scenario', str(scenario), '--run-dir', str(run_dir),
                           '--bag', str(bag), '--no-analysis', '--timeout-s', '240'],
                          env=ros_env, capture_output=True, text=True, timeout=300)
    logs = {p.name: p.read_text(errors='replace') for p in run_dir.glob('*.log')}
    context = proc.stdout[-2000:] + proc.stderr[-2000:] + ''.join(f'\n--- {k}\n{v[-3000:]}' for k, v in logs.items())
    assert proc.returncode == 0, context
    assert result_file.exists(), context
    res = json.loads(result_file.read_text())
    assert res['ok'], res.get('reason', '') + context
    assert abs(res['speed_hz'] - 250.0) < 0.01
    for plane, (mass_mg, angle_deg) in TRUTH.items():
        ident = res['identified'][plane]
        assert abs(ident['mass_mg'] / mass_mg - 1.0) < 0.05, (plane, ident)
        assert _angle_err_deg(ident['angle_deg'], angle_deg) < 5.0, (plane, ident)
        corr = res['correction']['resultant'][plane]
        assert abs(corr['mass_mg'] / mass_mg - 1.0) < 0.05, (plane, corr)
        assert _angle_err_deg(corr['angle_deg'], angle_deg + 180.0) < 5.0, (plane, corr)
    # zero-current control really was on during the capture: the residual 1x coil current is small
    assert max(res['capture']['current_1x_a'].values()) < 0.02, res['capture']
    attached = res['attached']
    assert [a['plane'] for a in attached] == ['A', 'B'] and all(a['success'] for a in attached), attached
    plant_log = logs['plant_node.log']
    assert plant_log.count('attached ') == 2, plant_log[-3000:]
    for a in attached:
        assert f"attached {a['mass_mg']:.1f} mg at {a['angle_deg']:.1f} deg on plane {a['plane']}" in plant_log
    # the controller went to ZORC and back
    ctrl_log = logs['controller_node.log']
    assert 'mode now pid+zorc' in ctrl_log and re.search(r'mode now pid\s*$', ctrl_log, re.M), ctrl_log[-2000:]
    summary = json.loads((run_dir / 'plant_summary.json').read_text())
    assert not summary['interrupted'] and summary['steps'] == round(0.9 * 12500)

    # bag mode on the recording of the same run, over the capture window: the same identification
    t0, t1 = res['captures'][0]['window_s']
    bag_result = tmp_path / 'bag_result.json'
    bp = subprocess.run([ros_exe('amb_balancing', 'balancing_node'), '--ros-args', '-p', 'profile:=thesis_compressor',
                         '-p', f'bag:={bag}', '-p', f'bag_window_s:={t0}:{t1}', '-p', 'method:=zorc',
                         '-p', f'result_file:={bag_result}'], env=ros_env, capture_output=True, text=True, timeout=120)
    assert bp.returncode == 0, bp.stdout + bp.stderr
    from_bag = json.loads(bag_result.read_text())
    assert from_bag['ok'] and from_bag['captures'][0]['first_step'] == res['captures'][0]['first_step'], from_bag
    for plane in TRUTH:
        assert math.isclose(from_bag['identified'][plane]['mass_mg'], res['identified'][plane]['mass_mg'],
                            rel_tol=1e-6), (from_bag['identified'], res['identified'])
        assert abs(from_bag['identified'][plane]['angle_deg'] - res['identified'][plane]['angle_deg']) < 1e-4


def test_the_service_starts_a_run_and_answers_with_its_result(ros_env, tmp_path):
    """amb/start_balancing (amb_interfaces/StartBalancing): refused at once for a bad method or while a run
    is in progress; otherwise a run, answered with the result that is also published and written."""
    import rclpy
    from amb_common.ros_common import EVENT_QOS
    from amb_interfaces.msg import BalancingResult
    from amb_interfaces.srv import StartBalancing

    result_file = tmp_path / 'result.json'
    run_dir = tmp_path / 'run'
    # no auto start: only the service starts the run; the graph runs long enough for the request to land
    scenario = _scenario(tmp_path, result_file, duration_s=2.5, auto_start_s=-1.0, attach=False)
    run_id = f'svc_{os.getpid()}'       # the run's nodes live in its namespace /<run id>
    graph = subprocess.Popen([sys.executable, '-m', 'amb_plant.run_scenario', str(scenario), '--run-dir',
                              str(run_dir), '--run-id', run_id, '--no-analysis', '--timeout-s', '240'], env=ros_env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    rclpy.init()
    node = rclpy.create_node('balancing_client')
    try:
        published = []
        node.create_subscription(BalancingResult, f'/{run_id}/amb/balancing_result', published.append, EVENT_QOS)
        client = node.create_client(StartBalancing, f'/{run_id}/amb/start_balancing')
        assert client.wait_for_service(timeout_sec=60.0), 'no amb/start_balancing'

        def call(method):
            future = client.call_async(StartBalancing.Request(method=method))
            rclpy.spin_until_future_complete(node, future, timeout_sec=180.0)
            assert future.done(), f'no answer to {method!r}'
            return future.result()

        bad = call('magic')
        assert not bad.ok and bad.code == 'method' and "'magic'" in bad.reason
        future = client.call_async(StartBalancing.Request(method=''))     # '' = the node's method (zorc)
        busy = call('notch')
        assert not busy.ok and busy.code == 'busy', (busy.code, busy.reason)
        rclpy.spin_until_future_complete(node, future, timeout_sec=180.0)
        answer = future.result()
        deadline = time.monotonic() + 10.0
        while not published and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        out, _ = graph.communicate(timeout=240)
    logs = {p.name: p.read_text(errors='replace') for p in run_dir.glob('*.log')}
    context = out[-2000:] + ''.join(f'\n--- {k}\n{v[-3000:]}' for k, v in logs.items())
    assert answer is not None and answer.ok, (answer and answer.reason) + context
    summary = json.loads(answer.summary_json)
    assert summary == json.loads(result_file.read_text())
    assert summary['method'] == 'zorc' and summary['capture']['revolutions'] == 20
    for plane, (mass_mg, angle_deg) in TRUTH.items():
        ident = summary['identified'][plane]
        assert abs(ident['mass_mg'] / mass_mg - 1.0) < 0.05, (plane, ident)
        assert _angle_err_deg(ident['angle_deg'], angle_deg) < 5.0, (plane, ident)
    r = answer.result
    assert r.method == 'zorc' and abs(r.speed_hz - 250.0) < 0.01
    ua = complex(summary['identified_kgm'][0]['re'], summary['identified_kgm'][0]['im'])
    assert math.isclose(r.unbalance_a_kgm, abs(ua), rel_tol=1e-12)
    assert math.isclose(r.correction_a_kg * 1e6, summary['correction']['resultant']['A']['mass_mg'], rel_tol=1e-9)
    assert [(m.unbalance_a_kgm, m.correction_b_kg) for m in published] == [(r.unbalance_a_kgm, r.correction_b_kg)]
    ctrl_log = logs['controller_node.log']
    assert 'mode now pid+zorc' in ctrl_log and re.search(r'mode now pid\s*$', ctrl_log, re.M), ctrl_log[-2000:]


def test_the_graph_rig_satisfies_the_protocol():
    from amb_balancing import procedure
    from amb_balancing.balancing_node import GraphRig

    rig = GraphRig(node=None)
    assert isinstance(rig, procedure.BalancingRig) and isinstance(rig, procedure.SessionRig)


def test_bag_mode_refuses_missing_bag(ros_env, tmp_path, ros_exe):
    result_file = tmp_path / 'result.json'
    proc = subprocess.run([ros_exe('amb_balancing', 'balancing_node'), '--ros-args', '-p', 'profile:=thesis_compressor',
                           '-p', f'bag:={tmp_path / "no_such_bag"}', '-p', f'result_file:={result_file}'],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    res = json.loads(result_file.read_text())
    assert not res['ok'] and res['refused'] and 'no_such_bag' in res['reason'], res


# ------------------------------------------------------------------------------------------ refusals
def test_check_graph_ready_refusals_with_reasons():
    """The node's pre-run decision (ROS-free): no angle, touchdown, no speed, both kinds of resonance."""
    from amb_balancing import balancing as bal
    from amb_balancing.balancing_node import check_graph_ready
    from amb_common.profiles import load_profile

    p = load_profile('thesis_compressor')
    ok = dict(last_step=1000, last_angle_step=1000, in_contact=False, speed_hz=250.0)
    assert check_graph_ready(p, **ok) == 250.0
    cases = [
        (dict(ok, last_step=-1, last_angle_step=-1, speed_hz=None), 'no_displacement', 'amb/displacement'),
        (dict(ok, last_angle_step=-1, speed_hz=None), 'no_angle', 'no rotor angle'),
        (dict(ok, last_step=5000, last_angle_step=2000), 'no_angle', 'not arriving'),   # stopped 3000 steps ago
        (dict(ok, in_contact=True), 'touchdown', 'backup bearings'),
        (dict(ok, speed_hz=0.0), 'no_speed', 'must spin'),
        (dict(ok, speed_hz=bal.rigid_body_modes(p)[0][0]), 'resonance', 'rigid-body resonance'),
    ]
    for kwargs, code, words in cases:
        with pytest.raises(bal.BalancingRefused) as exc:
            check_graph_ready(p, **kwargs)
        assert exc.value.code == code and words in exc.value.reason, (kwargs, exc.value.reason)
    # a disc rotor (I_z > I_r) has a conical resonance of the *zero-current* rotor: refused there
    disc = p.replace(inertia_polar_kgm2=0.05)
    g = bal.Geometry.from_profile(disc)
    f_res = math.sqrt(g.k_x * (g.z_bearing[0] ** 2 + g.z_bearing[1] ** 2)
                      / (g.inertia_polar_kgm2 - g.inertia_radial_kgm2)) / (2 * math.pi)
    with pytest.raises(bal.BalancingRefused) as exc:
        check_graph_ready(disc, **dict(ok, speed_hz=f_res), margin=0.0)
    assert exc.value.code == 'resonance' and 'zero-current rotor' in exc.value.reason


def _refusal_scenario(tmp_path: Path, result_file: Path, *, speed_hz=250.0, masses=(), duration_s=0.12,
                      node_params=None) -> Path:
    from amb_common.profiles import load_profile, profile_to_parameters, resolve_profile_path

    params = profile_to_parameters(load_profile(resolve_profile_path('thesis_compressor')))
    params.update({'method': 'zorc', 'revolutions': 20, 'settle_s': 0.02, 'auto_start_s': 0.02,
                   'calibration': 'nominal', 'switch_lead_steps': 100, 'result_file': str(result_file),
                   'timeout_s': 60.0})
    params.update(node_params or {})
    doc = {'scenario': {
        'name': 'balancing_refusal_test', 'profile': 'thesis_compressor', 'duration_s': duration_s, 'seed': 0,
        'initial_state': 'centred',
        'disturbances': {'masses': [{'plane': p, 'mass_kg': m, 'angle_deg': a} for p, m, a in masses],
                         'speed': {'times_s': [0.0], 'speeds_hz': [speed_hz]}},
        'controller': {'stale_timeout_s': 60.0},
        'plant': {'command_timeout_s': 60.0},
        'extra_nodes': [{'package': 'amb_balancing', 'executable': 'balancing_node', 'parameters': params}]}}
    path = tmp_path / 'scenario.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


# (id, scenario keywords, expected code, words in the reason). ~1500 lock-step steps each.
LIVE_REFUSALS = [
    # the node is told to listen for the angle on a topic nobody publishes (a remap gone wrong)
    ('no_angle', dict(node_params={'rotor_angle_topic': 'amb/no_such_rotor_angle'}), 'no_angle',
     'amb/no_such_rotor_angle is not arriving'),
    # 250 Hz with 40 g on plane A: the rotor rubs from the start
    ('touchdown', dict(masses=[('A', 40e-3, 0.0)]), 'touchdown', 'backup bearings'),
    # a steady speed at the first rigid-body mode of the PID-levitated rotor (73.8 Hz)
    ('resonance', dict(speed_hz=74.0), 'resonance', 'rigid-body resonance'),
    # the plant stops at 0.12 s, 0.06 s into a 20-revolution (0.08 s) capture
    ('too_few_revolutions', dict(), 'too_few_revolutions', 'whole revolutions captured, at least 20 needed'),
]


@pytest.mark.parametrize('case', LIVE_REFUSALS, ids=[c[0] for c in LIVE_REFUSALS])
def test_graph_refusals_with_reasons(ros_env, tmp_path, case):
    name, kwargs, code, words = case
    result_file = tmp_path / 'result.json'
    run_dir = tmp_path / 'run'
    scenario = _refusal_scenario(tmp_path, result_file, **kwargs)
    proc = subprocess.run([sys.executable, '-m', 'amb_plant.run_scenario', str(scenario), '--run-dir', str(run_dir),
                           '--no-analysis', '--timeout-s', '120'], env=ros_env, capture_output=True, text=True,
                          timeout=180)
    logs = {p.name: p.read_text(errors='replace') for p in run_dir.glob('*.log')}
    context = proc.stdout[-2000:] + proc.stderr[-2000:] + ''.join(f'\n--- {k}\n{v[-3000:]}' for k, v in logs.items())
    assert result_file.exists(), context
    res = json.loads(result_file.read_text())
    assert not res['ok'] and res['refused'], res
    print(name, '->', res['code'], ':', res['reason'])
    assert res['code'] == code and words in res['reason'], (res, context)
    node_log = logs['balancing_node.log']
    assert 'balancing refused: ' in node_log and words in node_log, node_log[-3000:]
    assert 'suppression.method = ' not in node_log or name == 'too_few_revolutions', node_log[-3000:]


def test_balance_scenario_graph_mode(ros_env, tmp_path):
    """balance_scenario --graph: the same procedure through the graph harness + balancing_node, the same report.
    On the nominal calibration, whose graph runs repeat exactly: with the measured calibration (the default now, many
    more scheduled switches) a repeat differed by 0.08 % once under the suite's load (a late parameter reply
    suspected, not diagnosed; alone it repeats)."""
    from amb_balancing import balance_scenario as bs

    out_json = tmp_path / 'out.json'
    rc = bs.main(['--graph', '--method', 'zorc', '--calibration', 'nominal', '--json', str(out_json),
                  '--run-dir', str(tmp_path / 'g')])
    assert rc == 0
    data = json.loads(out_json.read_text())
    assert data['mode'] == 'graph' and data['graph_result']['ok']
    # the graph run itself: levitated throughout and every node exited cleanly
    assert (data['graph_result']['graph_outcome'], data['graph_result']['graph_exit_code']) == ('levitated', 0)
    for plane, (mass_mg, angle_deg) in TRUTH.items():
        ident = data['identified'][plane]
        # slow-roll runout compensation on the graph: balancing_node takes the rotor down to 30 Hz and back
        assert abs(ident['mass_mg'] / mass_mg - 1.0) < 0.02 and _angle_err_deg(ident['angle_deg'], angle_deg) < 2.0
    assert data['graph_result']['compensation'] == 'slow_roll'
    assert max(data['residual_ratio'].values()) < 0.05
    assert [a['plane'] for a in data['graph_result']['attached']] == ['A', 'B']
    # every change the node makes (controller switches, speed commands) is scheduled on a simulated-time
    # step, so the lock-step graph repeats exactly however long the service calls take
    again = tmp_path / 'again.json'
    assert bs.main(['--graph', '--method', 'zorc', '--calibration', 'nominal', '--json', str(again),
                    '--run-dir', str(tmp_path / 'g2')]) == 0
    repeat = json.loads(again.read_text())
    assert (repeat['graph_result']['graph_outcome'], repeat['graph_result']['graph_exit_code']) == ('levitated', 0)
    assert repeat['graph_result']['identified_kgm'] == data['graph_result']['identified_kgm']
    assert repeat['graph_result']['capture'] == data['graph_result']['capture']


def test_a_capture_with_samples_that_never_arrived_is_refused():
    """The graph ran on without some samples of the window (a node that fell behind): the capture is refused
    with how many are missing, never identified from the rest."""
    import logging
    import math as m
    from amb_balancing import balancing as bal
    from amb_balancing.balancing_node import GraphRig
    from amb_common.angle_sensing import AngleReader, angle_sensor_of
    from amb_common.profiles import load_profile

    class Node:                  # the parts of BalancingNode a capture uses, fed 'by the graph' below
        profile = load_profile('thesis_compressor')
        angle_reader = AngleReader(angle_sensor_of(profile))
        speed_hz = 250.0
        params = {'speed_tolerance': 0.01, 'settle_s': 0.0}
        schedule_base = 0
        in_contact = False
        record_window = None

        def __init__(self, lost):
            self.lost = set(lost)
            self.clear_recording()

        def clear_recording(self):
            self.rec_disp, self.rec_curr, self.rec_angle = {}, {}, {}

        def get_logger(self):
            return logging.getLogger('fake_balancing_node')

        def restore_controller(self):
            return 100

        def touched_between(self, first, last):
            return False

        def spin_until(self, condition, what, timeout_s=None):
            first, last = self.record_window
            for k in range(first, last + 1):
                if k not in self.lost:
                    theta = 2 * m.pi * 250.0 * k / 12500.0
                    self.rec_disp[k] = [1e-6 * m.cos(theta)] * 5
                    self.rec_curr[k] = [0.1 * m.cos(theta)] * 5
                    self.rec_angle[k] = (theta, 250.0)        # unwrapped, as the node keeps it
            self.last_step = self.last_angle_step = self.last_current_step = last

    assert GraphRig(Node(lost=())).capture(250.0, 'pid', revolutions=5).revolutions == 5
    with pytest.raises(bal.BalancingRefused) as refused:
        GraphRig(Node(lost=range(150, 160))).capture(250.0, 'pid', revolutions=5)
    assert refused.value.code == 'samples_lost' and refused.value.reason.startswith('10 of the ')


def test_balance_scenario_graph_self_calibration_as_in_process(ros_env, tmp_path):
    """--calibration response (issue #13 item 1) with the default 3 µm 3×/5×/7× sensor runout and the capture
    rule's lengths (the default): balancing_node slows the rotor to the slow-roll speed, holds the static
    offsets through the controller's setpoint_m and averages them over whole revolutions, injects the forward
    circles through excitation.mode and identifies within 2 % / 2° of the truth where the nominal model misses
    by > 3 %, as in-process does.  (Held at rest, the runout at the stop angle put +4.2 % into plane A's k_i
    and +3.3 % into Û_A here: notes/gcal.md.)  The graph ends when the node's run is done (end_at_step).

    Not bit-identical to in-process: InProcessRig runs every capture (and the static offsets) on a fresh
    plant from the centred state with its own noise seed, the graph one plant throughout.  No 1× runout: it
    needs the slow-roll compensation, which test_balance_scenario_graph_mode covers."""
    from amb_balancing import balance_scenario as bs

    case = ['--method', 'zorc', '--compensation', 'none', '--sweep', '', '--calibration', 'response',
            '--mismatch', 'k_i=-10%', '--mismatch', 'k_x=+10%', '--mismatch', 'sensor_gain=+5%',
            '--runout-1x-um', '0']
    runs = {}
    for mode, extra in (('in_process', []), ('graph', ['--graph', '--run-dir', str(tmp_path / 'g')])):
        out = tmp_path / f'{mode}.json'
        assert bs.main(case + extra + ['--json', str(out)]) == 0, mode
        runs[mode] = json.loads(out.read_text())
    graph = runs['graph']
    assert (graph['graph_result']['graph_outcome'], graph['graph_result']['graph_exit_code']) == ('levitated', 0)
    scenario = yaml.safe_load((tmp_path / 'g' / 'scenario.yaml').read_text())['scenario']
    # the duration only bounds the adaptive captures: the node ended the graph when its run was done
    run_dir = tmp_path / 'g' / 'run'
    ended = int(re.findall(r'the run ends after step (\d+)', (run_dir / 'balancing_node.log').read_text())[-1])
    steps = json.loads((run_dir / 'plant_summary.json').read_text())['steps']
    print(f'graph: {steps} steps of a {scenario["duration_s"]:.1f} s bound')
    rate = bs.load_profile_for_graph('thesis_compressor').control_rate_hz
    assert steps == ended + 1 < 0.2 * scenario['duration_s'] * rate
    assert sorted(h['order'] for h in scenario['disturbances']['runout']) == [3, 3, 5, 5, 7, 7]
    assert sorted(h['order'] for h in runs['in_process']['runout']) == [3, 3, 5, 5, 7, 7]
    for mode, data in runs.items():        # the capture rule chose every zero-current length, in both rigs
        lengths = data['calibration_report']['capture_lengths']
        assert len(lengths) >= 3 and all(e['met'] for e in lengths), (mode, lengths)
        print(mode, 'capture lengths', [(e['label'], e['revolutions']) for e in lengths])
    assert graph['graph_result']['captures'][0]['label'].startswith('static offsets')
    nominal_ki = bs.load_profile_for_graph('thesis_compressor').current_stiffness_n_per_a
    for mode, data in runs.items():
        assert data['calibration'] == 'response', mode
        err = [(abs(e['mag_err']), abs(e['deg_err'])) for e in data['error'].values()]
        nominal = [abs(e['mag_err']) for e in data['error_variants']['nominal'].values()]
        print(mode, 'response', err, 'nominal', nominal)
        assert max(m for m, _ in err) <= 0.02 and max(d for _, d in err) <= 2.0, (mode, data['error'])
        assert min(nominal) >= 0.03, (mode, data['error_variants'])
        rep = data['calibration_report']
        for channel, k_i in rep['stiffness']['current_stiffness_n_per_a'].items():     # the truth: k_i −10 %
            assert k_i == pytest.approx(0.9 * nominal_ki, rel=0.01 if channel[0] == 'y' else 0.03), (mode, channel)
        for plane in 'AB':
            assert rep['response']['sensor_gain'][plane] == pytest.approx(1.05, abs=0.015), (mode, rep['response'])
    # the controller was put back: its own setpoint, PID alone, no excitation
    ctrl_log = (tmp_path / 'g' / 'run' / 'controller_node.log').read_text()
    assert re.findall(r'setpoint (\[.*?\]) m over', ctrl_log)[-1] == '[0.0, 0.0, 0.0, 0.0, 0.0]', ctrl_log[-3000:]
    modes = re.findall(r'mode now (\S+)', ctrl_log)
    assert 'pid+zorc+excitation+excitation' in modes and modes[-1] == 'pid', modes
