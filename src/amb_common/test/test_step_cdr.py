"""amb_common.step_cdr against rclpy's own serialisation of the lock-step messages (in-process, no graph)."""
import math
import struct

import pytest

rclpy_serialization = pytest.importorskip('rclpy.serialization')
msgs = pytest.importorskip('amb_interfaces.msg')

from amb_common.step_cdr import FixedLayout, layout_of  # noqa: E402

VALUES = (1.25e-6, -3.5e-7, math.pi, -0.0, 5e-324)


def _message(cls, step, stamp_ns):
    msg = cls()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.step = step
    return msg


@pytest.mark.parametrize('cls, fields, extra', [
    ('Displacement', ('x_sa_m', 'x_sb_m', 'y_sa_m', 'y_sb_m', 'z_m'), ()),
    ('CoilCurrents', ('i_xa_a', 'i_xb_a', 'i_ya_a', 'i_yb_a', 'i_z_a'), ()),
    ('CurrentCommand', ('i_xa_a', 'i_xb_a', 'i_ya_a', 'i_yb_a', 'i_z_a', 'fault'), (True,)),
    ('RotorAngle', ('angle_rad', 'revolutions', 'speed_hz', 'sensor_kind', 'pulse_count', 'last_pulse_step'), None),
])
def test_encode_and_decode_agree_with_rclpy(cls, fields, extra):
    cls = getattr(msgs, cls)
    layout = layout_of(cls)
    assert layout.names == ('step', *fields)
    values = ((2**64 - 2, 6.0, 2**40 + 3, 249.99999999999997, 2, 2**40 + 5, 2**63 + 7) if extra is None
              else (12345, *VALUES, *extra))
    stamp_ns = 1_234_567_890_123
    raw = layout.encode(stamp_ns, values)
    back = rclpy_serialization.deserialize_message(raw, cls)
    assert (back.header.stamp.sec, back.header.stamp.nanosec, back.header.frame_id) == (1234, 567_890_123, '')
    assert tuple(getattr(back, name) for name in layout.names) == values
    # rclpy's bytes (and a message with a frame_id) decode to the same values, bit for bit
    for frame_id in ('', 'a', 'rotor_frame'):
        msg = _message(cls, values[0], stamp_ns)
        msg.header.frame_id = frame_id
        for name, value in zip(layout.names[1:], values[1:]):
            setattr(msg, name, value)
        theirs = rclpy_serialization.serialize_message(msg)
        if not frame_id:
            assert len(theirs) == len(raw)
        decoded = layout.decode(theirs)
        assert [v.hex() if isinstance(v, float) else v for v in decoded] == \
            [v.hex() if isinstance(v, float) else v for v in values]
        assert layout.stamp_ns(theirs) == stamp_ns


def test_bytes_of_another_layout_are_refused():
    layout = layout_of(msgs.Displacement)
    raw = layout.encode(0, (1, *VALUES))
    with pytest.raises(ValueError, match='bytes are not a header and the fields step, x_sa_m'):
        layout.decode(raw[:-8])
    with pytest.raises(ValueError, match='bytes are not a header and the fields step, x_sa_m'):
        layout.decode(raw + bytes(4))
    # a payload padded to a multiple of 4 bytes (between processes) decodes to the same values
    command = layout_of(msgs.CurrentCommand)
    values = (3, *VALUES, True)
    assert command.decode(command.encode(0, values) + bytes(3)) == values
    with pytest.raises(ValueError, match='not little-endian CDR'):
        layout.decode(b'\x00\x00' + raw[2:])
    with pytest.raises(TypeError, match='fixed-size primitive'):
        layout_of(msgs.PlantEvent)
    # each field aligned to its own size, counted after the encapsulation header
    raw = FixedLayout([('a', 'boolean'), ('b', 'double')]).encode(0, (True, 1.0))
    assert len(raw) == 4 + 24 and raw[4 + 13] == 1 and raw[4 + 16:] == struct.pack('<d', 1.0)
