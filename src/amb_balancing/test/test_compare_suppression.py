"""compare_suppression: metrics from arrays, the table, the CLI and the calibration."""
import json
import math

import numpy as np
import pytest

from amb_common.profiles import load_profile
from amb_balancing import compare_suppression as cs
from amb_balancing import compare_suppression_cli as cs_cli


def _synthetic(n=12500, fs=12500.0, speed=250.0):
    t = np.arange(n) / fs
    theta = 2 * math.pi * speed * t
    i = 0.5 + 1.2 * np.cos(theta + 0.3) + 0.1 * np.cos(3 * theta - 1.0)
    currents = np.zeros((n, 5))
    currents[:, 1] = i
    disp = np.zeros((n, 5))
    disp[:, 0], disp[:, 2] = 1e-5 * np.cos(theta), 1e-5 * np.sin(theta)
    disp[:, 1], disp[:, 3] = 2e-5 * np.cos(theta), 2e-5 * np.sin(theta)
    return t, theta, currents, disp


def test_metrics_from_arrays_closed_form():
    t, theta, currents, disp = _synthetic()
    m = cs.metrics_from_arrays(t, theta, currents, disp, harmonics=(1, 3, 5), window_s=0.2)
    np.testing.assert_allclose(m['amplitude_db'][:2], [20 * math.log10(1.2), 20 * math.log10(0.1)], atol=1e-6)
    assert m['amplitude_db'][2] < -150
    assert m['orbit_a_m'] == pytest.approx(1e-5, rel=1e-6) and m['orbit_b_m'] == pytest.approx(2e-5, rel=1e-6)
    assert m['loss_proxy_w'] == pytest.approx((1.2 ** 2 + 0.1 ** 2) / 2, rel=1e-6)
    # wrapped angle + revolutions (the RotorAngle message) gives the same numbers
    revs = np.floor(theta / (2 * math.pi))
    m2 = cs.metrics_from_arrays(t, theta - 2 * math.pi * revs, currents, disp, revolutions=revs,
                                harmonics=(1, 3, 5), window_s=0.2)
    np.testing.assert_allclose(m2['amplitude_db'][:2], m['amplitude_db'][:2], atol=1e-9)


def test_main_prints_the_table_with_the_thesis_figures(tmp_path, capsys):
    out = tmp_path / 'out.json'
    plots = tmp_path / 'plots'
    assert cs_cli.main(['--in-process', '--methods', 'pid,zorc', '--json', str(out), '--plots', str(plots)]) == 0
    text = capsys.readouterr().out
    assert '| zorc |' in text and '| pid |' in text
    assert '(2.8)' in text and '(-40.0)' in text and '(142' not in text    # thesis figures beside ours
    data = json.loads(out.read_text())
    assert set(data['results']) == {'pid', 'zorc'} and data['speed_hz'] == 250.0
    assert (plots / 'fig3_6_L0_L1_L2.png').exists() and (plots / 'harmonics_ixb.png').exists()


def test_main_rejects_an_unknown_method(capsys):
    # a bad argument stops the tool with one line naming it and exit code 2, returned by main (amb_common.cli)
    assert cs_cli.main(['--methods', 'pid,foo']) == 2
    err = capsys.readouterr().err
    assert 'foo' in err and len(err.strip().splitlines()) == 1


def test_calibration_reaches_fig_3_10a_from_other_start_values():
    sc = cs.load_scenario()
    dist = sc.base.disturbances
    start = sc.replace(masses=[dict(m, mass_kg=m['mass_kg'] * 0.5) for m in dist['masses']],
                       runout=[dict(r, amplitude_m=r['amplitude_m'] * (1.0 if r['order'] == 1 else 2.0))
                               for r in dist['runout']], duration_s=0.5, window_s=0.15)
    profile = load_profile('thesis_compressor')
    cal = cs.calibrate(profile, start)
    got = cs.run_method('pid', profile, cal)['amplitude_db']
    np.testing.assert_allclose(got, cs.THESIS_FIG_3_10['pid'], atol=0.5)


@pytest.mark.ros
@pytest.mark.slow
def test_graph_mode_gives_the_in_process_metrics(ros_env, tmp_path):
    """plant_node + controller_node (suppression.method = zorc) + recorder → bag → the same numbers."""
    sc = cs.load_scenario().replace(duration_s=0.5, enable_after_s=0.25, window_s=0.15)
    profile = load_profile('thesis_compressor')
    graph = cs.run_method_graph('zorc', profile, sc, str(tmp_path), timeout_s=240.0)
    local = cs.run_method('zorc', profile, sc)
    np.testing.assert_allclose(graph['amplitude_db'], local['amplitude_db'], atol=1e-6)
    assert graph['peak_ac_a'] == pytest.approx(local['peak_ac_a'], rel=1e-9)


def test_scenario_is_the_plant_scenario_plus_its_compare_section():
    from amb_common.scenario import Scenario
    sc = cs.load_scenario()
    assert isinstance(sc.base, Scenario) and sc.compare.channel == 'xb' and sc.compare.harmonics == (1, 3, 5, 7)
    other = sc.replace(runout=[], duration_s=0.5, window_s=0.1).with_speed(200.0)
    assert other.base.disturbances['runout'] == [] and other.base.duration_s == 0.5
    assert other.compare.window_s == 0.1 and other.speed['speeds_hz'] == [200.0]
    assert sc.base.disturbances['runout'] and sc.compare.window_s == 0.2          # the original is untouched
    with pytest.raises(TypeError):
        sc.replace(windw_s=0.1)


@pytest.mark.parametrize('section, key', [({'windw_s': 0.2}, 'scenario.compare.windw_s'),
                                          ({'channel': 'q'}, 'scenario.compare.channel'),
                                          ({'harmonics': [1, 0]}, 'scenario.compare.harmonics'),
                                          ({'window_s': -1.0}, 'scenario.compare.window_s')])
def test_a_bad_compare_key_stops_the_tool_with_one_line(tmp_path, capsys, section, key):
    import yaml
    doc = yaml.safe_load(open(cs.os.path.join(cs.config_directory(), cs.DEFAULT_SCENARIO), encoding='utf-8'))
    doc['scenario']['compare'] = section
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(doc), encoding='utf-8')
    assert cs_cli.main(['--scenario', str(path)]) == 2
    err = capsys.readouterr().err
    assert key in err and len(err.strip().splitlines()) == 1
