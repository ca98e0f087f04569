"""analyze says which window it used, in words or resolved numbers, never 'None:None' (the message of a
window without a whole revolution printed the unresolved default as 'window None:None s')."""
import numpy as np
import pytest

from amb_common import bag_io
from amb_balancing import analyze

FS = 12_500.0


def standstill_bag(path, n=2000):
    """A bag of a rotor that never turns: not one revolution to analyse."""
    types = bag_io.amb_typestore().types
    header, stamp = types['std_msgs/msg/Header'], types['builtin_interfaces/msg/Time']
    with bag_io.BagWriter(path) as writer:
        for k in range(n):
            ns = int(round(k * 1e9 / FS))
            h = header(stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9), frame_id='rotor')
            writer.write('amb/rotor_angle', types['amb_interfaces/msg/RotorAngle'](
                header=h, step=k, angle_rad=0.0, revolutions=0, speed_hz=0.0, sensor_kind=0, pulse_count=0,
                last_pulse_step=0))
            writer.write('amb/displacement', types['amb_interfaces/msg/Displacement'](
                header=h, step=k, x_sa_m=0.0, x_sb_m=0.0, y_sa_m=0.0, y_sb_m=0.0, z_m=0.0))


@pytest.mark.parametrize('t0, t1, words', [(None, None, 'the whole bag'), (1.5, None, 'the window from 1.5 s on'),
                                           (None, 2.0, 'the window up to 2 s'), (1.5, 2.0, 'the window 1.5-2 s')])
def test_a_window_in_words(t0, t1, words):
    assert analyze.describe_window(t0, t1) == words


def test_a_window_without_a_revolution_is_refused_in_words(tmp_path, capsys):
    bag = tmp_path / 'standstill'
    standstill_bag(bag)
    assert analyze.main([str(bag), '--window', 'all']) == 2
    err = capsys.readouterr().err
    assert 'the whole bag holds less than one whole revolution' in err and 'None' not in err
    assert analyze.main([str(bag)]) == 2          # the default window
    err = capsys.readouterr().err
    assert 'holds less than one whole revolution' in err and 'None' not in err and err.count('\n') == 1
    np.testing.assert_equal(analyze.parse_window('all'), None)
