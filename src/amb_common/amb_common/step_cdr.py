"""CDR bytes of the fixed-layout lock-step messages, without the ROS message classes (ROS-free).

The node shells publish and take the step topics serialised (``Publisher.publish(bytes)``,
``create_subscription(..., raw=True)``): rclpy's conversion of a message object to and from its C struct
costs more than the rest of a step's transport.  The bytes are exactly what rmw_fastrtps writes for the
message object (``test_step_cdr.py`` checks them against rclpy.serialization), so every other reader --
the recorder, ``ros2 topic echo``, a bag -- sees the same messages as before.

Layout (little-endian XCDR1, ``bag_io._decode_fixed`` reads the same): the 4-byte encapsulation header
``00 01 00 00``, then, counted from its end, ``std_msgs/Header`` (int32 sec @0, uint32 nanosec @4,
uint32 frame_id length @8 including the NUL, the characters @12), then each field aligned to its own
size, with no padding after the last one (rclpy.serialization); between processes Fast DDS pads the payload
to a multiple of 4 bytes (a CurrentCommand arrives as 72 bytes, not 69).  Padding bytes are not part of the
value (rmw leaves them uninitialised).  The nodes write an empty frame_id; a message with any frame_id decodes.
"""
from __future__ import annotations

import struct

ENCAPSULATION_CDR_LE = b'\x00\x01\x00\x00'
_STRUCT_CODE = {'bool': '?', 'uint8': 'B', 'int8': 'b', 'uint16': 'H', 'int16': 'h', 'uint32': 'I',
                'int32': 'i', 'uint64': 'Q', 'int64': 'q', 'float': 'f', 'float32': 'f', 'double': 'd',
                'float64': 'd'}


class FixedLayout:
    """Header + fixed-size primitive fields, in the message's field order.

    ``field_types``: (name, type) after the header, with rosidl type names (``'uint64'``, ``'double'``,
    ``'boolean'`` ...), as ``MsgClass.get_fields_and_field_types()`` lists them.
    """

    def __init__(self, field_types):
        self.names = tuple(name for name, _ in field_types)
        self.codes = tuple(_STRUCT_CODE[_base_type(kind)] for _, kind in field_types)
        self._structs: dict[int, tuple[struct.Struct, int]] = {}
        self._encoder = self._struct_for(1)[0]

    def _struct_for(self, frame_id_length: int) -> tuple[struct.Struct, int]:
        """(struct of the fields after frame_id, its offset in the bytes) for a frame_id of that length."""
        cached = self._structs.get(frame_id_length)
        if cached is not None:
            return cached
        offset = 12 + frame_id_length
        start = offset
        fmt = '<'
        for code in self.codes:
            size = struct.calcsize('<' + code)
            padding = -offset % size
            fmt += 'x' * padding + code
            offset += padding + size
        cached = (struct.Struct(fmt), 4 + start)
        self._structs[frame_id_length] = cached
        return cached

    def encode(self, stamp_ns: int, values) -> bytes:
        """The message with header stamp ``stamp_ns`` (simulated time), empty frame_id, fields ``values``."""
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        return (ENCAPSULATION_CDR_LE + _HEADER_EMPTY_FRAME.pack(sec, nanosec, 1)
                + self._encoder.pack(*values))

    def decode(self, raw: bytes) -> tuple:
        """The fields' values (the header skipped); ValueError if the bytes are not this layout."""
        if len(raw) < 16 or raw[1] != 1:
            raise ValueError(f'not little-endian CDR ({raw[:4].hex()}, {len(raw)} bytes)')
        frame_id_length = int.from_bytes(raw[12:16], 'little')
        fields, offset = self._struct_for(frame_id_length)
        if not 0 <= len(raw) - (offset + fields.size) <= 3:     # the transport pads a payload to 4 bytes
            raise ValueError(f'{len(raw)} bytes are not a header and the fields {", ".join(self.names)}')
        return fields.unpack_from(raw, offset)

    def stamp_ns(self, raw: bytes) -> int:
        sec, nanosec = struct.unpack_from('<iI', raw, 4)
        return sec * 1_000_000_000 + nanosec


_HEADER_EMPTY_FRAME = struct.Struct('<iII' + 'x')   # sec, nanosec, frame_id length 1, its NUL


def _base_type(kind: str) -> str:
    kind = kind.split('/')[-1]
    return 'bool' if kind == 'boolean' else kind


def layout_of(msg_class) -> FixedLayout:
    """The FixedLayout of a Header-first message class of fixed-size primitives (TypeError otherwise)."""
    fields = list(msg_class.get_fields_and_field_types().items())
    if not fields or fields[0][1] != 'std_msgs/Header':
        raise TypeError(f'{msg_class.__name__} does not start with a std_msgs/Header')
    for name, kind in fields[1:]:
        if _base_type(kind) not in _STRUCT_CODE:
            raise TypeError(f'{msg_class.__name__}.{name} ({kind}) is not a fixed-size primitive')
    return FixedLayout(fields[1:])
