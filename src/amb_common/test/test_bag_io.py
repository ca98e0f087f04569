"""Tests of amb_common.bag_io: write/read round trip, MCAP compatibility, errors, SIGKILL recovery.

ROS-free except the optional recorder_node variant of the SIGKILL test (needs the built workspace).
"""

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

try:
    from amb_common import bag_io
except ImportError:  # running from the source tree without the install space
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from amb_common import bag_io

PKG_DIR = Path(bag_io.__file__).resolve().parents[1]
N_STEPS = 4000  # x 5 topics = 20k messages (+ events / status)
FS = 12_500.0


def write_synthetic(path, n=N_STEPS, **kw):
    """A synthetic AMB bag: 5 step topics at 12.5 kHz plus PlantEvent / ControllerStatus."""
    ts = bag_io.amb_typestore()
    T = ts.types
    Hdr, Time = T['std_msgs/msg/Header'], T['builtin_interfaces/msg/Time']
    rng = np.random.default_rng(0)
    vals = rng.normal(size=(n, 5)) * 1e-5
    with bag_io.BagWriter(path, **kw) as w:
        for k in range(n):
            ns = int(round(k * 1e9 / FS))
            h = Hdr(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id='rotor' if k % 3 else 'r')
            th = 2 * np.pi * 247.3 * k / FS
            w.write('amb/rotor_angle', T['amb_interfaces/msg/RotorAngle'](
                header=h, step=k, angle_rad=th % (2 * np.pi), revolutions=int(th // (2 * np.pi)),
                speed_hz=247.3, sensor_kind=0, pulse_count=0, last_pulse_step=0))
            w.write('amb/displacement', T['amb_interfaces/msg/Displacement'](
                header=h, step=k, x_sa_m=vals[k, 0], x_sb_m=vals[k, 1], y_sa_m=vals[k, 2],
                y_sb_m=vals[k, 3], z_m=vals[k, 4]))
            w.write('amb/true_displacement', T['amb_interfaces/msg/Displacement'](
                header=h, step=k, x_sa_m=-vals[k, 0], x_sb_m=0.0, y_sa_m=0.0, y_sb_m=0.0, z_m=0.0))
            w.write('amb/coil_currents', T['amb_interfaces/msg/CoilCurrents'](
                header=h, step=k, i_xa_a=vals[k, 0] * 1e4, i_xb_a=1.0, i_ya_a=2.0, i_yb_a=3.0,
                i_z_a=4.0))
            w.write('amb/current_command', T['amb_interfaces/msg/CurrentCommand'](
                header=h, step=k, i_xa_a=vals[k, 1] * 1e4, i_xb_a=1.0, i_ya_a=2.0, i_yb_a=3.0,
                i_z_a=4.0, fault=bool(k % 7 == 0)))
            if k % 500 == 0:
                w.write('amb/plant_events', T['amb_interfaces/msg/PlantEvent'](
                    header=h, step=k, kind=3, channel='xa', value=float(k),
                    description=f'saturation at {k}'))
                w.write('amb/controller_status', T['amb_interfaces/msg/ControllerStatus'](
                    header=h, step=k, fault=False, reason='', mode='pid'))
    return vals


@pytest.fixture(scope='module')
def synth_bag(tmp_path_factory):
    p = tmp_path_factory.mktemp('bags') / 'synth'
    vals = write_synthetic(p)
    return p, vals


def test_roundtrip_rosbags(synth_bag):
    p, vals = synth_bag
    d = bag_io.read_bag(p)
    for t in ('amb/rotor_angle', 'amb/displacement', 'amb/true_displacement', 'amb/coil_currents',
              'amb/current_command'):
        assert len(d[t]) == N_STEPS
        np.testing.assert_array_equal(d[t]['step'], np.arange(N_STEPS))
        np.testing.assert_allclose(d[t]['stamp'], np.arange(N_STEPS) / FS, atol=1e-9)
    disp = d['amb/displacement'].columns(['x_sa_m', 'x_sb_m', 'y_sa_m', 'y_sb_m', 'z_m'])
    np.testing.assert_array_equal(disp, vals)
    np.testing.assert_array_equal(d['amb/current_command']['fault'], np.arange(N_STEPS) % 7 == 0)
    ev = d['amb/plant_events']
    assert list(ev['description'][:2]) == ['saturation at 0', 'saturation at 500']
    assert d['amb/controller_status']['mode'][0] == 'pid'


def test_fast_decode_matches_rosbags_deserialize(synth_bag):
    """The numpy CDR decoder gives the same values as rosbags' deserialize_cdr."""
    from rosbags.highlevel import AnyReader

    p, _ = synth_bag
    d = bag_io.read_bag(p, topics=['amb/current_command', 'amb/rotor_angle'])
    ts = bag_io.amb_typestore()
    with AnyReader([p], default_typestore=ts) as r:
        conns = [c for c in r.connections if c.topic in ('amb/current_command', 'amb/rotor_angle')]
        seen = {c.topic: 0 for c in conns}
        for c, _, raw in r.messages(connections=conns):
            m = ts.deserialize_cdr(raw, c.msgtype)
            i = seen[c.topic]
            seen[c.topic] += 1
            td = d[c.topic]
            assert td['step'][i] == m.step
            assert td['stamp_ns'][i] == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
            if c.topic == 'amb/current_command':
                assert td['i_xa_a'][i] == m.i_xa_a and td['fault'][i] == m.fault
            else:
                assert td['angle_rad'][i] == m.angle_rad and td['revolutions'][i] == m.revolutions


def test_mcap_ros2_decoder_reads_same_values(synth_bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    p, vals = synth_bag
    d = bag_io.read_bag(p)
    counts = {}
    disp = []
    with open(p / 'synth.mcap', 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, ros_msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == 'amb/displacement':
                disp.append([ros_msg.x_sa_m, ros_msg.x_sb_m, ros_msg.y_sa_m, ros_msg.y_sb_m,
                             ros_msg.z_m])
                assert ros_msg.step == len(disp) - 1
            elif channel.topic == 'amb/plant_events':
                i = counts[channel.topic] - 1
                assert ros_msg.description == d['amb/plant_events']['description'][i]
    assert counts == {t: len(v) for t, v in d.items()}
    np.testing.assert_array_equal(np.array(disp), vals)


def test_rosbag2_storage_mcap_requirements(synth_bag):
    """What rosbag2_storage_mcap (ros2 bag info/play) needs from the file and metadata.yaml."""
    from mcap.reader import make_reader

    p, _ = synth_bag
    meta = yaml.safe_load((p / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['relative_file_paths'] == ['synth.mcap']
    assert (p / 'synth.mcap').is_file()
    by_topic = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert by_topic['amb/displacement']['message_count'] == N_STEPS
    tm = by_topic['amb/displacement']['topic_metadata']
    assert tm['type'] == 'amb_interfaces/msg/Displacement' and tm['serialization_format'] == 'cdr'
    assert tm['type_description_hash'].startswith('RIHS01_')
    q = tm['offered_qos_profiles'][0]
    assert q['reliability'] == 'reliable' and q['history'] == 'keep_all'
    with open(p / 'synth.mcap', 'rb') as fh:
        r = make_reader(fh)
        header = r.get_header()
        assert header.profile == 'ros2'
        summary = r.get_summary()
        assert summary is not None and summary.statistics is not None
        st = summary.statistics
        assert st.message_count == meta['message_count'] == sum(
            t['message_count'] for t in meta['topics_with_message_count'])
        assert st.channel_count == len(summary.channels) == len(by_topic)
        for sch in summary.schemas.values():
            assert sch.encoding == 'ros2msg'
            text = sch.data.decode()
            assert 'std_msgs/Header header' in text          # the .msg text, not IDL
            assert '=' * 80 + '\nMSG: std_msgs/Header' in text  # with its dependencies appended
            assert sch.name.count('/') == 2 and '/msg/' in sch.name
        for ch in summary.channels.values():
            assert ch.message_encoding == 'cdr'
            assert 'offered_qos_profiles' in ch.metadata
            assert yaml.safe_load(ch.metadata['offered_qos_profiles'])[0]['reliability'] == 'reliable'
            assert st.channel_message_counts[ch.id] == by_topic[ch.topic]['message_count']
        assert summary.chunk_indexes, 'indexed chunks expected'
        mds = list(r.iter_metadata())
        assert [m.name for m in mds] == ['rosbag2']
        assert 'serialized_metadata' in mds[0].metadata


def test_split_bag(tmp_path):
    p = tmp_path / 'split'
    vals = write_synthetic(p, n=3000, split_size_bytes=300_000)
    parts = bag_io.bag_parts(p)
    assert len(parts) >= 3
    d = bag_io.read_bag(p)
    np.testing.assert_array_equal(d['amb/displacement']['step'], np.arange(3000))
    np.testing.assert_array_equal(d['amb/displacement'].columns(
        ['x_sa_m', 'x_sb_m', 'y_sa_m', 'y_sb_m', 'z_m']), vals)


# ------------------------------------------------------------------------------------ bad inputs
def test_error_missing_path(tmp_path):
    with pytest.raises(bag_io.BagNotFoundError, match='does not exist'):
        bag_io.read_bag(tmp_path / 'nope')


def test_error_not_a_bag(tmp_path):
    (tmp_path / 'plain').mkdir()
    (tmp_path / 'plain' / 'notes.txt').write_text('hello')
    with pytest.raises(bag_io.NotABagError, match='no metadata.yaml'):
        bag_io.read_bag(tmp_path / 'plain')
    (tmp_path / 'badmeta').mkdir()
    (tmp_path / 'badmeta' / 'metadata.yaml').write_text(': : [unbalanced')
    with pytest.raises(bag_io.NotABagError, match='not parseable'):
        bag_io.read_bag(tmp_path / 'badmeta')


def test_error_truncated_mcap(synth_bag, tmp_path):
    p, _ = synth_bag
    q = tmp_path / 'trunc'
    shutil.copytree(p, q)
    f = q / 'synth.mcap'
    os.truncate(f, f.stat().st_size // 2)
    with pytest.raises(bag_io.CorruptBagError, match='truncated'):
        bag_io.read_bag(q)
    # and recover() gets the complete chunks back as a gap-free prefix
    shutil.move(q / 'metadata.yaml', tmp_path / 'meta.bak')
    with pytest.raises(bag_io.NotABagError, match='recover'):
        bag_io.read_bag(q)
    r = bag_io.recover(q, tmp_path / 'rec')
    d = bag_io.read_bag(r)
    steps = d['amb/displacement']['step']
    assert 0 < len(steps) < N_STEPS
    np.testing.assert_array_equal(steps, np.arange(len(steps)))


def test_error_missing_topic(synth_bag):
    p, _ = synth_bag
    with pytest.raises(bag_io.TopicMissingError, match="'amb/speed_estimate'") as ei:
        bag_io.read_bag(p, required=['amb/displacement', 'amb/speed_estimate'])
    assert ei.value.topic == 'amb/speed_estimate'


def test_error_not_amb_bag(tmp_path):
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    with bag_io.BagWriter(tmp_path / 'strings', typestore=ts) as w:
        for i in range(10):
            w.write('chatter', ts.types['std_msgs/msg/String'](data=f'hi {i}'), i)
    with pytest.raises(bag_io.NotAmbBagError, match='not an AMB bag'):
        bag_io.read_bag(tmp_path / 'strings')
    assert all(isinstance(e, bag_io.BagError) for e in (
        bag_io.NotAmbBagError('x'), bag_io.CorruptBagError('x'), bag_io.NotABagError('x'),
        bag_io.BagNotFoundError('x'), bag_io.TopicMissingError('x', 't')))


# -------------------------------------------------------------------------------- SIGKILL recovery
WRITER_SCRIPT = textwrap.dedent('''
    import sys, time
    sys.path.insert(0, {pkg!r})
    from amb_common import bag_io
    ts = bag_io.amb_typestore(); T = ts.types
    Hdr, Time = T['std_msgs/msg/Header'], T['builtin_interfaces/msg/Time']
    w = bag_io.BagWriter(sys.argv[1]).open()
    k = 0
    t_end = time.monotonic() + 30
    while time.monotonic() < t_end:
        ns = k * 80_000
        h = Hdr(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id='')
        w.write('amb/displacement', T['amb_interfaces/msg/Displacement'](
            header=h, step=k, x_sa_m=float(k), x_sb_m=0.0, y_sa_m=0.0, y_sb_m=0.0, z_m=0.0))
        k += 1
        if k % 500 == 0:
            print(k, flush=True)
        time.sleep(0.00005)
''')


def test_sigkill_recovery_bagwriter(tmp_path):
    """kill -9 a process writing with BagWriter; recover() yields a gap-free prefix losing ≤ ~1 s."""
    bag = tmp_path / 'killed'
    proc = subprocess.Popen([sys.executable, '-c', WRITER_SCRIPT.format(pkg=str(PKG_DIR)), str(bag)],
                            stdout=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    last = 0
    try:
        while time.monotonic() - t0 < 20:
            line = proc.stdout.readline()
            if not line:
                break
            last = int(line)
            if time.monotonic() - t0 > 2.5 and last > 5000:
                break
        # steps per second the writer achieved
        rate = last / (time.monotonic() - t0)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(10)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(bag_io.NotABagError, match='recover'):
        bag_io.read_bag(bag)
    rec = bag_io.recover(bag)
    assert rec == tmp_path / 'killed_recovered'
    d = bag_io.read_bag(rec)
    steps = d['amb/displacement']['step']
    np.testing.assert_array_equal(steps, np.arange(len(steps)))          # gap-free prefix
    np.testing.assert_array_equal(d['amb/displacement']['x_sa_m'], steps.astype(float))
    lost_s = (last - len(steps)) / max(rate, 1.0)
    assert lost_s < 1.0, (last, len(steps), rate)
    # the recovered bag also passes the MCAP reader with its summary
    from mcap.reader import make_reader

    with open(next(rec.glob('*.mcap')), 'rb') as fh:
        assert make_reader(fh).get_summary().statistics.message_count == len(steps)


# ------------------------------------------------------------------------------ analyze end to end






OLD_ROTOR_ANGLE = """std_msgs/Header header
uint64 step
float64 angle_rad
uint64 revolutions
float64 speed_hz
"""


def test_a_bag_recorded_before_the_sensor_fields_reads_as_recorded(tmp_path):
    """RotorAngle gained sensor_kind, pulse_count, last_pulse_step: a bag with the old definition embedded decodes
    with that definition (the reader takes the bag's own), and its angle reads as the ideal sensor's."""
    import shutil
    from amb_common.angle_sensing import sensed_from_columns
    old_dir = tmp_path / 'msg'
    shutil.copytree(bag_io.msg_dir(), old_dir)
    (old_dir / 'RotorAngle.msg').write_text(OLD_ROTOR_ANGLE)
    old = bag_io.amb_typestore(str(old_dir))
    T = old.types
    path = tmp_path / 'old_bag'
    with bag_io.BagWriter(path, typestore=old) as w:
        for k in range(50):
            ns = int(round(k * 1e9 / FS))
            h = T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=0, nanosec=ns), frame_id='')
            th = 2 * np.pi * 247.3 * k / FS
            w.write('amb/rotor_angle', T['amb_interfaces/msg/RotorAngle'](
                header=h, step=k, angle_rad=th % (2 * np.pi), revolutions=int(th // (2 * np.pi)), speed_hz=247.3))
    ra = bag_io.read_bag(path)['amb/rotor_angle']
    assert 'sensor_kind' not in ra and len(ra) == 50
    theta, speed = sensed_from_columns(ra, np.argsort(ra['step']), FS)
    np.testing.assert_allclose(theta, 2 * np.pi * 247.3 * np.arange(50) / FS, rtol=0, atol=1e-12)
    assert np.all(speed == 247.3)
