"""docs/foxglove/amb.json, the Foxglove layout for a recorded bag: every message path it reads is a real
topic and field (docs/CONVENTIONS.md's topic table, src/amb_interfaces/msg), and it has the views an AMB
engineer reads: the orbit of each bearing plane, the coil currents, the speed and the plant events.
(That a recorded bag has every path, read with Foxglove's kind of readers: test_harness's signal test.)"""
import re
from pathlib import Path

import foxglove_layout as fx
import pytest

ROOT = Path(__file__).resolve().parent.parent


def _topic_types() -> dict[str, str]:
    text = (ROOT / 'docs' / 'CONVENTIONS.md').read_text(encoding='utf-8')
    return dict(re.findall(r'^\| `([\w/]+)` \| amb_interfaces/(\w+) \|', text, flags=re.M))


def _fields(msg_type: str) -> set[str]:
    names = set()
    for line in (ROOT / 'src' / 'amb_interfaces' / 'msg' / f'{msg_type}.msg').read_text().splitlines():
        words = line.split('#', 1)[0].split()
        if len(words) >= 2 and '=' not in line.split('#', 1)[0]:
            names.add(words[1])
    return names


def test_every_path_is_a_documented_topic_and_a_field_of_its_message():
    types = _topic_types()
    assert types['amb/displacement'] == 'Displacement' and 'x_sa_m' in _fields('Displacement')   # the oracles
    paths = fx.message_paths(fx.load())
    assert len(paths) >= 20
    for path in paths:
        topic, fields = fx.split(path)
        assert topic in types, f'{path}: {topic} is not a topic of docs/CONVENTIONS.md'
        assert len(fields) <= 1 and (not fields or fields[0] in _fields(types[topic])), path


def test_a_misspelt_path_is_not_a_message_path():
    with pytest.raises(ValueError):
        fx.split('amb/displacement.x_sa_m[0')
    assert fx.split('amb/displacement.x_sa_m') == ('amb/displacement', ['x_sa_m'])
    assert fx.split('/clock.clock') == ('/clock', ['clock'])


def _plots():
    return {pid: c for pid, c in fx.load()['configById'].items() if pid.startswith('Plot!')}


def test_an_orbit_per_bearing_plane_y_against_x_of_the_same_message():
    orbits = {}
    for config in _plots().values():
        if config['xAxisVal'] != 'custom':
            continue
        x_topic, (x_field,) = fx.split(config['xAxisPath']['value'])
        for series in config['paths']:
            y_topic, (y_field,) = fx.split(series['value'])
            assert y_topic == x_topic, 'a custom x axis pairs values of one message'
            if x_field.startswith('x_s'):
                assert y_field == 'y' + x_field[1:], (x_field, y_field)        # x_sa_m with y_sa_m
                orbits.setdefault(x_topic, set()).add(x_field[3])
    assert orbits == {'amb/displacement': {'a', 'b'}, 'amb/true_displacement': {'a', 'b'}}


def test_currents_speed_and_events_are_shown():
    series = {p['value'] for c in fx.load()['configById'].values() for p in c.get('paths', [])}
    assert {f'amb/coil_currents.i_{c}_a' for c in ('xa', 'ya', 'xb', 'yb', 'z')} <= series
    assert 'amb/rotor_angle.speed_hz' in series
    assert 'amb/plant_events.kind' in series
    tables = [c['topicPath'] for c in fx.load()['configById'].values() if 'topicPath' in c]
    assert tables == ['amb/plant_events']


def test_every_panel_is_placed_in_the_layout():
    layout = fx.load()

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node['first']) + leaves(node['second'])

    assert sorted(leaves(layout['layout'])) == sorted(layout['configById'])
