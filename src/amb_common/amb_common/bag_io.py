"""rosbag2 (MCAP) input/output for AMB recordings: typestore, writer, fast reader, recovery.

ROS-free (no rclpy): only ``rosbags``, ``mcap`` and numpy.

Conventions
-----------
* Bags are rosbag2 version 9 directories (``metadata.yaml`` + one ``.mcap`` file) written with
  ``rosbags.rosbag2.Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)``: profile ``ros2``,
  schema encoding ``ros2msg``, message encoding ``cdr``, a ``rosbag2`` metadata record, a Statistics
  record, per-channel ``offered_qos_profiles`` metadata -- what ``rosbag2_storage_mcap`` expects.
* Message log time: the recorder uses its receive time; :meth:`BagWriter.write` defaults to the
  message's header stamp. Analysis never relies on log time: it uses the ``step`` index and the
  header stamp (``stamp`` in seconds, ``stamp_ns`` in integer ns).
* Channel order and units follow docs/CONVENTIONS.md (xa, xb, ya, yb, z; SI units).

Chunking and crash safety
-------------------------
The rosbags MCAP writer buffers messages into an in-memory chunk and writes it out at 1 MiB. The
:class:`BagWriter` additionally closes the pending chunk every ``flush_period_s`` (default 0.25 s)
and flushes the file, so a SIGKILL loses at most the messages of the last ``flush_period_s`` (plus
the OS never loses what was handed to it). A killed recording has no summary section, no footer and
no ``metadata.yaml``; :func:`recover` scans the MCAP data section sequentially
(``mcap.stream_reader.StreamReader``), keeps every complete chunk, stops at the first truncated or
corrupt record and rewrites the messages into a new, valid bag. :func:`read_bag` refuses a bag without
``metadata.yaml`` and names :func:`recover` in the error.

Splitting
---------
rosbags' Writer cannot split a bag into several files. With ``split_size_bytes > 0`` the
:class:`BagWriter` therefore rolls over to a new *bag*: ``path`` becomes a directory of complete
bags ``path/<name>_0000``, ``path/<name>_0001``, ... (each with its own ``metadata.yaml``); a part is
closed once its MCAP file reaches ``split_size_bytes``. :func:`bag_parts` / :func:`read_bag` accept
such a directory and read the parts in order as one recording.
"""

from __future__ import annotations

import functools
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

__all__ = [
    'AMB_PACKAGE', 'DEFAULT_TOPICS', 'STEP_TOPICS', 'BagError', 'BagNotFoundError', 'NotABagError',
    'CorruptBagError', 'TopicMissingError', 'NotAmbBagError', 'amb_typestore', 'msg_dir',
    'reliable_qos', 'BagWriter', 'TopicData', 'StepAligned', 'bag_parts', 'read_bag', 'read_by_step', 'recover',
    'iter_mcap_tolerant',
]

AMB_PACKAGE = 'amb_interfaces'

#: Every AMB topic of docs/CONVENTIONS.md with its type (rosbags type names).
DEFAULT_TOPICS: dict[str, str] = {
    'amb/rotor_angle': 'amb_interfaces/msg/RotorAngle',
    'amb/displacement': 'amb_interfaces/msg/Displacement',
    'amb/coil_currents': 'amb_interfaces/msg/CoilCurrents',
    'amb/true_displacement': 'amb_interfaces/msg/Displacement',
    'amb/current_command': 'amb_interfaces/msg/CurrentCommand',
    'amb/plant_events': 'amb_interfaces/msg/PlantEvent',
    'amb/controller_status': 'amb_interfaces/msg/ControllerStatus',
    'amb/speed_estimate': 'amb_interfaces/msg/SpeedEstimate',
    'amb/balancing_result': 'amb_interfaces/msg/BalancingResult',
    '/clock': 'rosgraph_msgs/msg/Clock',
}

#: Topics published exactly once per control step (gap-free ``step`` sequence expected).
STEP_TOPICS: tuple[str, ...] = (
    'amb/rotor_angle', 'amb/displacement', 'amb/coil_currents', 'amb/true_displacement',
    'amb/current_command',
)


class BagError(Exception):
    """Any problem opening or reading an AMB bag; the message names the path and the problem."""


class BagNotFoundError(BagError, FileNotFoundError):
    """The bag path does not exist."""


class NotABagError(BagError):
    """The path exists but is not a rosbag2 bag (no / unparseable metadata.yaml, no storage file)."""


class CorruptBagError(BagError):
    """The storage file is truncated or corrupt (e.g. the recorder was killed)."""


class TopicMissingError(BagError):
    """A required topic is not in the bag."""

    def __init__(self, msg: str, topic: str) -> None:
        super().__init__(msg)
        self.topic = topic


class NotAmbBagError(BagError):
    """The bag holds no amb_interfaces messages."""


# ----------------------------------------------------------------------------------------- types
def msg_dir() -> Path:
    """Directory with the amb_interfaces .msg files: installed share dir, else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory(AMB_PACKAGE)) / 'msg'
        if any(share.glob('*.msg')):
            return share
    except Exception:
        pass
    here = Path(__file__).resolve()
    for parent in here.parents:
        cand = parent / 'src' / AMB_PACKAGE / 'msg'
        if cand.is_dir():
            return cand
        cand = parent / AMB_PACKAGE / 'msg'
        if cand.is_dir():
            return cand
    raise BagError(f'cannot find the {AMB_PACKAGE} .msg definitions (no ament index entry, no '
                   f'source tree above {here})')


@functools.lru_cache(maxsize=None)
def amb_typestore(directory: str | None = None) -> Any:
    """ROS 2 Jazzy typestore with the amb_interfaces messages registered (cached)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    d = Path(directory) if directory else msg_dir()
    types: dict[str, Any] = {}
    for f in sorted(d.glob('*.msg')):
        types.update(get_types_from_msg(f.read_text(), f'{AMB_PACKAGE}/msg/{f.stem}'))
    store.register(types)
    return store


def reliable_qos(depth: int = 0, transient_local: bool = False) -> Qos:
    """rosbags Qos: reliable, KEEP_ALL (``depth=0``) or KEEP_LAST(depth), volatile by default."""
    zero = QosTime(0, 0)
    return Qos(
        history=QosHistory.KEEP_ALL if depth == 0 else QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero, avoid_ros_namespace_conventions=False,
    )


def _stamp_ns(msg: Any) -> int | None:
    hdr = getattr(msg, 'header', None)
    st = getattr(hdr, 'stamp', None) if hdr is not None else getattr(msg, 'clock', None)
    if st is None:
        return None
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


# ---------------------------------------------------------------------------------------- writer
class BagWriter:
    """Write raw CDR or typed messages to a rosbag2 v9 MCAP bag (optionally split, see module doc).

    Usage::

        with BagWriter('run1') as w:
            w.write_raw('amb/displacement', cdr, t_ns, 'amb_interfaces/msg/Displacement', qos)
            w.write('amb/rotor_angle', msg)          # typed; log time = header stamp
    """

    def __init__(self, path: str | Path, *, typestore: Any = None, split_size_bytes: int = 0,
                 flush_period_s: float = 0.25, custom_data: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path}: exists already, not overwriting')
        self.typestore = typestore if typestore is not None else amb_typestore()
        self.split_size_bytes = int(split_size_bytes)
        self.flush_period_s = float(flush_period_s)
        self.custom_data = dict(custom_data or {})
        self._topics: dict[str, tuple[str, tuple[Qos, ...], str | None, str | None]] = {}
        self._conns: dict[str, Any] = {}
        self._writer: Writer | None = None
        self._part = 0
        self._last_flush = time.monotonic()
        self.counts: dict[str, int] = {}
        self.parts: list[Path] = []

    # -- lifecycle
    def open(self) -> 'BagWriter':
        if self.split_size_bytes > 0:
            self.path.mkdir(parents=True)
        self._open_part()
        return self

    def _open_part(self) -> None:
        p = self.path if self.split_size_bytes <= 0 else self.path / f'{self.path.name}_{self._part:04d}'
        w = Writer(p, version=9, storage_plugin=StoragePlugin.MCAP)
        for k, v in self.custom_data.items():
            w.set_custom_data(k, v)
        w.open()
        self._writer = w
        self.parts.append(p)
        self._conns = {}
        for topic, (msgtype, qos, msgdef, rihs) in self._topics.items():
            self._conns[topic] = self._add(topic, msgtype, qos, msgdef, rihs)
        self._last_flush = time.monotonic()

    def _add(self, topic: str, msgtype: str, qos: Sequence[Qos], msgdef: str | None,
             rihs: str | None) -> Any:
        assert self._writer is not None
        if msgdef is not None and rihs is not None:
            return self._writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=rihs,
                                               offered_qos_profiles=list(qos))
        return self._writer.add_connection(topic, msgtype, typestore=self.typestore,
                                           offered_qos_profiles=list(qos))

    def set_custom_data(self, key: str, value: str) -> None:
        """A ``custom_data`` entry of metadata.yaml (written at close; later parts get it too)."""
        self.custom_data[key] = str(value)
        if self._writer is not None:
            self._writer.set_custom_data(key, str(value))

    def close(self) -> None:
        """Write the last chunk, the MCAP summary/footer and metadata.yaml."""
        if self._writer is not None:
            w, self._writer = self._writer, None
            w.close()

    def __enter__(self) -> 'BagWriter':
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- topics
    def add_topic(self, topic: str, msgtype: str, qos: Qos | Sequence[Qos] | None = None, *,
                  msgdef: str | None = None, rihs01: str | None = None) -> None:
        """Declare a topic (done implicitly on first write). ``qos``: offered QoS profile(s)."""
        if topic in self._topics:
            return
        if self._writer is None:
            raise BagError(f'{self.path}: writer not open')
        if qos is None:
            qos = (reliable_qos(),)
        elif isinstance(qos, Qos):
            qos = (qos,)
        if msgdef is None and msgtype not in self.typestore.fielddefs:
            raise BagError(f'{self.path}: unknown message type {msgtype!r} for topic {topic!r}')
        self._topics[topic] = (msgtype, tuple(qos), msgdef, rihs01)
        self._conns[topic] = self._add(topic, msgtype, tuple(qos), msgdef, rihs01)
        self.counts[topic] = 0

    # -- writing
    def write_raw(self, topic: str, data: bytes | memoryview, timestamp_ns: int,
                  msgtype: str | None = None, qos: Qos | Sequence[Qos] | None = None) -> None:
        """Write one CDR-serialised message (bytes as received from the middleware)."""
        conn = self._conns.get(topic)
        if conn is None:
            if msgtype is None:
                msgtype = DEFAULT_TOPICS.get(topic)
                if msgtype is None:
                    raise BagError(f'{self.path}: no message type given for new topic {topic!r}')
            self.add_topic(topic, msgtype, qos)
            conn = self._conns[topic]
        assert self._writer is not None
        self._writer.write(conn, int(timestamp_ns), data)
        self.counts[topic] += 1
        self.maybe_flush()

    def write(self, topic: str, msg: Any, timestamp_ns: int | None = None,
              qos: Qos | Sequence[Qos] | None = None) -> None:
        """Serialise a typestore message and write it; log time defaults to its header stamp."""
        msgtype = msg.__msgtype__
        if timestamp_ns is None:
            timestamp_ns = _stamp_ns(msg)
            if timestamp_ns is None:
                timestamp_ns = time.time_ns()
        self.write_raw(topic, self.typestore.serialize_cdr(msg, msgtype), timestamp_ns, msgtype, qos)

    def maybe_flush(self) -> None:
        now = time.monotonic()
        if now - self._last_flush >= self.flush_period_s:
            self.flush()
        if self.split_size_bytes > 0 and self.file_size() >= self.split_size_bytes:
            self.close()
            self._part += 1
            self._open_part()

    def flush(self) -> None:
        """Close the pending MCAP chunk and hand it to the OS (bounds what a SIGKILL loses)."""
        self._last_flush = time.monotonic()
        st = getattr(self._writer, 'storage', None)
        if st is None:
            return
        if st.chunk.bio.tell():
            st.close_chunk()
        st.bio.flush()

    def file_size(self) -> int:
        """Bytes of the current MCAP file including the pending (unwritten) chunk."""
        st = getattr(self._writer, 'storage', None)
        return st.bio.tell() + st.chunk.bio.tell() if st is not None else 0

    def message(self, msgtype: str, **fields: Any) -> Any:
        """Construct a typestore message (convenience for tests and tools)."""
        return self.typestore.types[msgtype](**fields)


# ---------------------------------------------------------------------------------------- reader
@dataclass
class TopicData:
    """Arrays of one topic: ``data[name]`` per field (1-D numpy arrays, one entry per message).

    Header messages give ``stamp`` [s] (float64) and ``stamp_ns`` (int64); ``log_time_ns`` is the
    bag's log time. Numeric fields are float64/uint64/bool arrays, strings object arrays.
    """

    topic: str
    msgtype: str
    log_time_ns: np.ndarray
    data: dict[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key]

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def __len__(self) -> int:
        return int(self.log_time_ns.shape[0])

    def keys(self) -> Iterable[str]:
        return self.data.keys()

    def columns(self, names: Sequence[str]) -> np.ndarray:
        """Stack fields into an (n, len(names)) float64 array."""
        return np.column_stack([np.asarray(self.data[n], dtype=float) for n in names])


def _check_bag_dir(p: Path) -> None:
    meta = p / 'metadata.yaml'
    if not meta.is_file():
        mcaps = list(p.glob('*.mcap'))
        hint = (f'; it holds {mcaps[0].name} -- an unfinished/killed recording? run '
                f'amb_common.bag_io.recover({str(p)!r}, <new path>)') if mcaps else ''
        raise NotABagError(f'{p}: not a rosbag2 bag (no metadata.yaml){hint}')
    try:
        import yaml

        info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
        files = info['relative_file_paths']
        storage = info.get('storage_identifier', '')
    except Exception as exc:
        raise NotABagError(f'{p}: not a rosbag2 bag (metadata.yaml not parseable: {exc})') from exc
    for f in files:
        if not (p / f).is_file():
            raise NotABagError(f'{p}: storage file {f} listed in metadata.yaml is missing')
    if storage == 'mcap':
        for f in files:
            _check_mcap_intact(p / f)


MCAP_MAGIC = b'\x89MCAP0\r\n'      # the first (and last) 8 bytes of every MCAP file


def _check_mcap_intact(f: Path) -> None:
    """Cheap structural check: both magics and a footer that points inside the file."""
    magic = MCAP_MAGIC
    size = f.stat().st_size
    with f.open('rb') as fh:
        head = fh.read(8)
        if size < 8 + 9 + 20 + 8:
            raise CorruptBagError(f'{f}: MCAP file truncated ({size} bytes)')
        fh.seek(size - 8 - 29)
        tail = fh.read(37)
    if head != magic:
        raise CorruptBagError(f'{f}: not an MCAP file (bad magic {head!r})')
    if tail[-8:] != magic or tail[0] != 0x02:
        raise CorruptBagError(f'{f}: MCAP file truncated or corrupt (no footer at end; '
                              f'{size} bytes) -- try amb_common.bag_io.recover()')
    summary_start = int.from_bytes(tail[9:17], 'little')
    if summary_start >= size:
        raise CorruptBagError(f'{f}: MCAP footer points past the end of the file (corrupt)')


def bag_parts(path: str | Path) -> list[Path]:
    """Validate ``path`` and return its bag directories (one, or the parts of a split recording)."""
    p = Path(path)
    if not p.exists():
        raise BagNotFoundError(f'{p}: no such bag (path does not exist)')
    if p.is_file():
        if p.suffix == '.mcap' and (p.parent / 'metadata.yaml').exists():
            p = p.parent
        else:
            raise NotABagError(f'{p}: not a rosbag2 bag (a file; give the bag directory)')
    if (p / 'metadata.yaml').exists() or any(p.glob('*.mcap')):
        _check_bag_dir(p)
        return [p]
    parts = sorted(d for d in p.iterdir() if d.is_dir() and d.name.startswith(f'{p.name}_')
                   and ((d / 'metadata.yaml').exists() or any(d.glob('*.mcap'))))
    if not parts:
        raise NotABagError(f'{p}: not a rosbag2 bag (no metadata.yaml, no split parts)')
    for d in parts:
        _check_bag_dir(d)
    return parts


def _progress(done: int, total: int, t0: float, label: str, final: bool = False) -> None:
    if not sys.stderr.isatty() and not final and os.environ.get('AMB_PROGRESS') != '1':
        return
    rate = done / max(time.monotonic() - t0, 1e-9)
    end = '\n' if final else '\r'
    sys.stderr.write(f'{label}: {done}/{total} messages ({100.0 * done / max(total, 1):5.1f} %, '
                     f'{rate:,.0f} msg/s){end}')
    sys.stderr.flush()


_NP_BASE = {
    'bool': '?', 'byte': 'u1', 'char': 'u1', 'int8': 'i1', 'uint8': 'u1', 'int16': '<i2',
    'uint16': '<u2', 'int32': '<i4', 'uint32': '<u4', 'int64': '<i8', 'uint64': '<u8',
    'float32': '<f4', 'float64': '<f8',
}


def _fixed_fields(store: Any, msgtype: str) -> list[tuple[str, str]] | None:
    """Fields after the header if the message is Header + fixed-size primitives, else None."""
    _, fields = store.fielddefs[msgtype]
    if not fields or fields[0][1][1] != 'std_msgs/msg/Header':
        return None
    out = []
    for name, (node, detail) in fields[1:]:
        if getattr(node, 'name', '') != 'BASE' or detail[0] not in _NP_BASE:
            return None
        out.append((name, _NP_BASE[detail[0]]))
    return out


def _decode_fixed(raws: list[bytes], fixed: list[tuple[str, str]]) -> dict[str, np.ndarray] | None:
    """Vectorised CDR decode of Header + fixed primitives (little-endian XCDR1).

    Layout (offsets after the 4-byte encapsulation header): int32 sec @0, uint32 nanosec @4,
    uint32 strlen @8, frame_id chars @12 (strlen incl. NUL), then each field aligned to its size.
    Messages are grouped by (length, strlen) -- frame_id is variable length.
    """
    n = len(raws)
    lens = np.fromiter(map(len, raws), dtype=np.int64, count=n)
    if n == 0 or lens.min() < 16:
        return None
    out: dict[str, np.ndarray] = {
        'stamp_ns': np.empty(n, np.int64), **{k: np.empty(n, np.dtype(t)) for k, t in fixed}}
    for L in np.unique(lens):
        idx = np.nonzero(lens == L)[0]
        buf = np.frombuffer(b''.join([raws[i] for i in idx]), dtype=np.uint8).reshape(len(idx), int(L))
        if not np.all(buf[:, 1] == 1):  # encapsulation CDR_LE (0x0001) / PL_CDR_LE not handled
            return None
        strlen = buf[:, 12:16].copy().view('<u4')[:, 0]
        for s in np.unique(strlen):
            sel = strlen == s
            off = 12 + int(s)
            names, formats, offsets = ['sec', 'nsec'], ['<i4', '<u4'], [4, 8]
            for k, t in fixed:
                size = np.dtype(t).itemsize
                off = (off + size - 1) // size * size
                names.append(k), formats.append(t), offsets.append(off + 4)
                off += size
            if off + 4 > L:
                return None
            dt = np.dtype({'names': names, 'formats': formats, 'offsets': offsets, 'itemsize': int(L)})
            rec = np.ascontiguousarray(buf[sel]).view(dt)[:, 0]
            dst = idx[sel]
            out['stamp_ns'][dst] = rec['sec'].astype(np.int64) * 1_000_000_000 + rec['nsec']
            for k, _ in fixed:
                out[k][dst] = rec[k]
    out['stamp'] = out['stamp_ns'] * 1e-9
    return out


def _flatten(msg: Any, prefix: str, row: dict[str, Any]) -> None:
    for name in msg.__dataclass_fields__:
        if name == '__msgtype__':
            continue
        v = getattr(msg, name)
        key = f'{prefix}{name}'
        if hasattr(v, 'sec') and hasattr(v, 'nanosec'):
            ns = int(v.sec) * 1_000_000_000 + int(v.nanosec)
            if key in ('header.stamp', 'clock'):
                row['stamp_ns'] = ns
                row['stamp'] = ns * 1e-9
            else:
                row[key] = ns * 1e-9
        elif hasattr(v, '__dataclass_fields__'):
            _flatten(v, f'{key}.', row)
        else:
            row[key] = v


def _decode_generic(store: Any, raws: list[bytes], msgtype: str) -> dict[str, np.ndarray]:
    rows = []
    for raw in raws:
        row: dict[str, Any] = {}
        _flatten(store.deserialize_cdr(raw, msgtype), '', row)
        if 'header.stamp' in row:
            row.pop('header.stamp')
        rows.append(row)
    cols: dict[str, np.ndarray] = {}
    if rows:
        for k in rows[0]:
            vals = [r[k] for r in rows]
            if k.endswith('frame_id'):
                continue
            cols[k] = np.array(vals, dtype=object) if isinstance(vals[0], str) else np.asarray(vals)
    return cols


def read_bag(path: str | Path, topics: Sequence[str] | None = None, *,
             required: Sequence[str] = (), progress: bool = True,
             allow_non_amb: bool = False) -> dict[str, TopicData]:
    """Load a bag (or split recording) into :class:`TopicData` per topic.

    ``topics``: which topics to load (default: all). ``required``: topics that must be present
    (:class:`TopicMissingError` names the first one missing). Raises :class:`NotAmbBagError` if
    the bag has no amb_interfaces messages (unless ``allow_non_amb``). Progress goes to stderr
    (when it is a terminal or ``AMB_PROGRESS=1``) for reads of more than 200k messages.
    """
    from rosbags.highlevel import AnyReader

    parts = bag_parts(path)
    store = amb_typestore()
    want = set(topics) if topics is not None else None
    if want is not None:
        want |= set(required)
    per_topic: dict[str, tuple[str, list[bytes], list[int]]] = {}
    present: dict[str, str] = {}
    # each topic is decoded with the definitions the bag itself holds (a bag recorded before a message gained a
    # field, e.g. RotorAngle's sensor fields, decodes as recorded); the current ones for a bag without them
    stores: dict[str, Any] = {}
    t0 = time.monotonic()
    for part in parts:
        try:
            reader = AnyReader([part], default_typestore=store)
            reader.open()
        except Exception as exc:
            raise CorruptBagError(f'{part}: cannot open bag ({type(exc).__name__}: {exc})') from exc
        try:
            for c in reader.connections:
                present[c.topic] = c.msgtype
                if c.msgtype in reader.typestore.fielddefs:
                    stores.setdefault(c.topic, reader.typestore)
            conns = [c for c in reader.connections if want is None or c.topic in want]
            total = sum(c.msgcount for c in conns)
            show = progress and total > 200_000
            done = 0
            try:
                for conn, ts, raw in reader.messages(connections=conns):
                    ent = per_topic.get(conn.topic)
                    if ent is None:
                        ent = per_topic[conn.topic] = (conn.msgtype, [], [])
                    ent[1].append(raw)
                    ent[2].append(ts)
                    done += 1
                    if show and done % 100_000 == 0:
                        _progress(done, total, t0, f'reading {part.name}')
            except Exception as exc:
                raise CorruptBagError(f'{part}: truncated or corrupt storage file while reading '
                                      f'({type(exc).__name__}: {exc})') from exc
            if show:
                _progress(done, total, t0, f'reading {part.name}', final=True)
        finally:
            reader.close()
    for r in required:
        if r not in present:
            raise TopicMissingError(f'{path}: required topic {r!r} missing (bag has: '
                                    f'{", ".join(sorted(present)) or "no topics"})', r)
    if not allow_non_amb and not any(t.startswith(f'{AMB_PACKAGE}/') for t in present.values()):
        raise NotAmbBagError(f'{path}: not an AMB bag (no {AMB_PACKAGE} message types; types: '
                             f'{", ".join(sorted(set(present.values()))) or "none"})')
    out: dict[str, TopicData] = {}
    for topic, (msgtype, raws, tss) in per_topic.items():
        cols = None
        own = stores.get(topic, store)
        if msgtype in own.fielddefs:
            fixed = _fixed_fields(own, msgtype)
            if fixed is not None:
                cols = _decode_fixed(raws, fixed)
            if cols is None:
                cols = _decode_generic(own, raws, msgtype)
        else:
            cols = {}
        out[topic] = TopicData(topic, msgtype, np.asarray(tss, dtype=np.int64), cols)
    return out


@dataclass
class StepAligned:
    """Topics of a bag aligned by control step: ``aligned[topic]`` holds that topic's rows at ``steps``."""

    steps: np.ndarray                       # ascending, the steps every requested topic has
    topics: dict[str, TopicData]

    def __getitem__(self, topic: str) -> TopicData:
        return self.topics[topic]

    def __len__(self) -> int:
        return int(self.steps.size)


def read_by_step(path: str | Path, topics: Sequence[str], *, progress: bool = False) -> StepAligned:
    """Read step-indexed ``topics`` of a bag, each sorted by ``step`` and cut to the steps all of them have.

    A topic that repeats a step is refused (:class:`CorruptBagError`): its rows could not be aligned.
    """
    data = read_bag(path, topics, required=topics, progress=progress)
    sorted_rows: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for topic in topics:
        steps = np.asarray(data[topic]['step'], dtype=np.int64)
        order = np.argsort(steps, kind='stable')
        steps = steps[order]
        if steps.size > 1 and np.any(np.diff(steps) == 0):
            repeated = int(steps[np.flatnonzero(np.diff(steps) == 0)[0]])
            raise CorruptBagError(f'{path}: {topic} repeats step {repeated}; the topics cannot be aligned by step')
        sorted_rows[topic] = (steps, order)
    common = functools.reduce(np.intersect1d, [steps for steps, _ in sorted_rows.values()])
    if common.size == 0:
        raise TopicMissingError(f'{path}: no control step present on every one of {list(topics)}', topics[0])
    out = {}
    for topic in topics:
        steps, order = sorted_rows[topic]
        rows = order[np.searchsorted(steps, common)]
        td = data[topic]
        out[topic] = TopicData(topic, td.msgtype, td.log_time_ns[rows], {k: v[rows] for k, v in td.data.items()})
    return StepAligned(common, out)


# -------------------------------------------------------------------------------------- recovery
def iter_mcap_tolerant(mcap_file: str | Path) -> Iterable[tuple[str, Any]]:
    """Yield ('schema'|'channel'|'message', record) from complete chunks of a possibly truncated MCAP.

    Reads the data section sequentially with ``mcap.stream_reader.StreamReader`` (no summary or
    footer needed) and stops silently at the first incomplete or corrupt record.
    """
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    with open(mcap_file, 'rb') as fh:
        rd = StreamReader(fh, emit_chunks=True, record_size_limit=1 << 31)
        it = iter(rd.records)
        while True:
            try:
                rec = next(it)
            except StopIteration:
                return
            except Exception:
                return
            if isinstance(rec, Chunk):
                if rec.compression == '' and len(rec.data) != rec.uncompressed_size:
                    return
                try:
                    inner = breakup_chunk(rec)
                except Exception:
                    return
            else:
                inner = [rec]
            for r in inner:
                if isinstance(r, Schema):
                    yield 'schema', r
                elif isinstance(r, Channel):
                    yield 'channel', r
                elif isinstance(r, Message):
                    yield 'message', r


def recover(path: str | Path, out: str | Path | None = None) -> Path:
    """Rewrite the readable prefix of a killed recording into a valid bag; returns its path.

    ``path``: the bag directory (or its .mcap file, or a split-recording directory: the last part
    without metadata.yaml is recovered). ``out`` defaults to ``<path>_recovered``.
    """
    p = Path(path)
    if not p.exists():
        raise BagNotFoundError(f'{p}: no such bag (path does not exist)')
    if p.is_dir() and not any(p.glob('*.mcap')):
        subs = sorted(d for d in p.iterdir() if d.is_dir() and any(d.glob('*.mcap')))
        bad = [d for d in subs if not (d / 'metadata.yaml').exists()]
        if not bad:
            raise NotABagError(f'{p}: nothing to recover (no .mcap without metadata.yaml)')
        p = bad[-1]
    files = [p] if p.is_file() else sorted(p.glob('*.mcap'))
    if not files:
        raise NotABagError(f'{p}: no .mcap file to recover')
    for f in files:
        with f.open('rb') as fh:
            head = fh.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise NotABagError(f'{f}: not an MCAP file (it does not start with the MCAP magic); nothing recovered')
    dst = Path(out) if out is not None else p.with_name(p.stem + '_recovered')
    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    written = 0
    with BagWriter(dst) as w:
        for f in files:
            for kind, rec in iter_mcap_tolerant(f):
                if kind == 'schema':
                    schemas[rec.id] = rec
                elif kind == 'channel':
                    channels[rec.id] = rec
                else:
                    ch = channels[rec.channel_id]
                    if ch.topic not in w._topics:
                        sch = schemas[ch.schema_id]
                        qos = _parse_qos(ch.metadata.get('offered_qos_profiles', ''))
                        rihs = ch.metadata.get('topic_type_hash') or _rihs(sch.name, sch.data.decode())
                        w.add_topic(ch.topic, sch.name, qos or None, msgdef=sch.data.decode(),
                                    rihs01=rihs)
                    w.write_raw(ch.topic, rec.data, rec.log_time)
                    written += 1
    if written == 0:
        shutil.rmtree(dst, ignore_errors=True)
        raise NotABagError(f'{p}: no complete message in the recording; nothing recovered')
    return dst


def _rihs(msgtype: str, msgdef: str) -> str:
    try:
        return amb_typestore().hash_rihs01(msgtype)
    except Exception:
        return 'RIHS01_' + '0' * 64


def _parse_qos(text: str) -> tuple[Qos, ...]:
    import yaml

    if not text:
        return ()
    try:
        items = yaml.safe_load(text) or []
        out = []
        for d in items:
            out.append(Qos(
                history=QosHistory[str(d['history']).upper()], depth=int(d['depth']),
                reliability=QosReliability[str(d['reliability']).upper()],
                durability=QosDurability[str(d['durability']).upper()],
                deadline=QosTime(d['deadline']['sec'], d['deadline']['nsec']),
                lifespan=QosTime(d['lifespan']['sec'], d['lifespan']['nsec']),
                liveliness=QosLiveliness[str(d['liveliness']).upper()],
                liveliness_lease_duration=QosTime(d['liveliness_lease_duration']['sec'],
                                                  d['liveliness_lease_duration']['nsec']),
                avoid_ros_namespace_conventions=bool(d['avoid_ros_namespace_conventions'])))
        return tuple(out)
    except Exception:
        return ()


def _main(argv: Sequence[str] | None = None) -> int:
    """``python -m amb_common.bag_io recover <bag> [<out>]`` | ``info <bag>``."""
    from amb_common import cli

    @cli.command('python -m amb_common.bag_io', BagError)
    def main(argv: Sequence[str] | None) -> int:
        ap = cli.ArgumentParser(prog='python -m amb_common.bag_io')
        sub = ap.add_subparsers(dest='cmd', required=True)
        r = sub.add_parser('recover', help='rewrite a killed recording into a valid bag')
        r.add_argument('bag')
        r.add_argument('out', nargs='?')
        i = sub.add_parser('info', help='topics and message counts')
        i.add_argument('bag')
        a = ap.parse_args(argv)
        if a.cmd == 'recover':
            dst = recover(a.bag, a.out)
            d = read_bag(dst, allow_non_amb=True, progress=False)
            print(f'recovered {sum(len(v) for v in d.values())} messages into {dst}')
        else:
            d = read_bag(a.bag, allow_non_amb=True)
            for t, v in d.items():
                print(f'{t:28s} {v.msgtype:36s} {len(v):10d}')
        return 0

    return main(argv)


if __name__ == '__main__':
    sys.exit(_main())
