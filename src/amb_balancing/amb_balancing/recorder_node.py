"""recorder_node: record every AMB topic, raw CDR, to a rosbag2 MCAP bag without losing messages.

Run::

    ros2 run amb_balancing recorder_node --ros-args -p output_dir:=runs/run1
    # or, with env.sh sourced:  recorder_node --ros-args -p output_dir:=runs/run1

Parameters
----------
``topics`` (string[], default: every topic of docs/CONVENTIONS.md, see
:data:`amb_common.bag_io.DEFAULT_TOPICS`; an entry may be ``name:pkg/msg/Type`` for other topics),
``output_dir`` (string, default ``amb_bag_<YYYYmmdd_HHMMSS>``; must not exist),
``split_size_bytes`` (int, 0 = one file; else roll over to a new bag part, see bag_io),
``flush_period_s`` (float, 0.25: pending MCAP chunk written at least this often -- a SIGKILL loses
at most this much), ``progress_every`` (int, 50: steps between acknowledgements, see below),
``qos_depth`` (int, 0 = KEEP_ALL, else KEEP_LAST(depth)), ``burst`` (int, 200: messages taken
directly from a ready subscription per executor callback -- the rclpy executor alone manages only
~10k msg/s), ``summary_file`` (string: a JSON summary written at close -- counts, first and last step
per topic, gaps, ``complete``), ``run_id`` (string, the run recorded; also in metadata.yaml's
custom_data as ``amb.run_id``), ``master_timeout_s`` (float, 5: stop and close the bag this long after
the plant -- the publisher of amb/displacement -- has gone; 0 = never).

Subscriptions are raw (``raw=True``: the CDR bytes are written, never deserialised), reliable,
volatile, KEEP_ALL. Publishers must be reliable (a reliable subscription does not match a
best-effort publisher). The offered QoS stored in the bag is the publisher's (from the graph) when
known, else the subscription's. Bag log time = receive time on the node clock. On SIGINT/SIGTERM
the node stops, drains every message still queued (until 0.3 s without one, at most 5 s), writes the bag's
summary and metadata.yaml, logs the message count per topic and exits 0. A gap or repeat in the
``step`` index of a step-indexed topic (:data:`amb_common.bag_io.STEP_TOPICS`), and a topic whose
first message is not step 0, is logged as an ERROR at once and in the summary; metadata.yaml's
custom_data then says ``amb.complete: 'false'`` (and ``amb.step_gaps``).

After a SIGKILL the bag has no metadata.yaml/summary: run
``python -m amb_common.bag_io recover <bag> [<out>]`` (or ``bag_io.recover()``); everything up to
the last completed chunk (≤ ``flush_period_s`` before the kill) comes back as a valid bag.

Recorder ↔ plant flow-control protocol (topic ``amb/recorder_progress``, std_msgs/UInt64)
---------------------------------------------------------------------------------------
* QoS of ``amb/recorder_progress``: reliable, KEEP_LAST(1), TRANSIENT_LOCAL (a late plant gets the
  latest value at once).
* Value ``READY = 2**64 − 1``: published once all subscriptions exist, before any data -- "recorder
  up, nothing written yet".
* Value ``k`` (< 2**64 − 1): every message of every step-indexed topic (amb/displacement, ...) with step ≤ k
  has been handed to the bag writer. Published when the written step advances by ``progress_every`` steps, on
  a 20 ms timer whenever it advanced at all, and after the final drain.
* Plant side (to implement, parameter e.g. ``recorder_window`` W steps, 0 = off):
  1. before step 0, wait until a progress message (READY or a number) has been received **and**
     every recorded publisher reports ``get_subscription_count() >= 1`` (the recorder's reader is
     matched, so nothing published from now on is missed on a volatile topic);
  2. before publishing step k, wait (spinning) until ack ≥ k − W, treating READY as "−1"
     (so steps 0 … W−1 go out freely). Use W ≥ 2·progress_every; measured (bench/bench_recorder.py,
     5 topics): W = 2000 gives ~29k msg/s, W = 500 only ~3–10k msg/s (ack round trips stall the
     plant). Larger W = more throughput, more memory in the DDS queues.
  3. optional timeout: if no ack progress for several seconds, log an error and stop waiting.
* Nothing is lost even without the window (reliable KEEP_ALL), but the window keeps the DDS
  history bounded so the publisher never blocks/drops on resource limits when the recorder is
  slower than the lock-step simulation.
"""

from __future__ import annotations

import datetime
import importlib
import json
import time
from pathlib import Path
from typing import Any

from amb_common import bag_io, ros_common
from amb_common.profiles import ProfileError
from amb_common.reporting import write_json
from amb_common.ros_common import INT64_MAX, ParameterSpec, fail

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt64

READY = 2 ** 64 - 1
PROGRESS_TOPIC = 'amb/recorder_progress'


def _msg_class(msgtype: str) -> Any:
    pkg, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def raw_step(raw: bytes) -> int | None:
    """``step`` of a raw CDR Header-first AMB message (uint64 right after the header), or None."""
    if len(raw) < 24 or raw[1] != 1:
        return None
    off = 12 + int.from_bytes(raw[12:16], 'little')
    off = (off + 7) & ~7
    if off + 12 > len(raw):
        return None
    return int.from_bytes(raw[off + 4:off + 12], 'little')


def qos_to_rosbags(q: Any) -> Any:
    """rclpy QoSProfile -> rosbags Qos (same enum numbering as rmw)."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    def dur(d: Any) -> QosTime:
        ns = int(d.nanoseconds)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    def enum(cls: Any, v: Any) -> Any:
        try:
            return cls(int(v))
        except ValueError:
            return cls.UNKNOWN

    return Qos(history=enum(QosHistory, q.history), depth=int(q.depth),
               reliability=enum(QosReliability, q.reliability),
               durability=enum(QosDurability, q.durability), deadline=dur(q.deadline),
               lifespan=dur(q.lifespan), liveliness=enum(QosLiveliness, q.liveliness),
               liveliness_lease_duration=dur(q.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions))


RECORDER_PARAMETERS = {
    'topics': ParameterSpec(list(bag_io.DEFAULT_TOPICS), "topics to record; 'name:pkg/msg/Type' for a topic "
                                                         'not in docs/CONVENTIONS.md', read_only=True),
    'output_dir': ParameterSpec('', "bag directory (must not exist; '' = amb_bag_<YYYYmmdd_HHMMSS>)",
                                read_only=True),
    'split_size_bytes': ParameterSpec(0, 'roll over to a new bag part at this size (0 = one file)',
                                      (0, INT64_MAX), read_only=True),
    'flush_period_s': ParameterSpec(0.25, 'the pending MCAP chunk is written at least this often [s]',
                                    (0.0, 3600.0), read_only=True),
    'progress_every': ParameterSpec(50, 'steps between acknowledgements on amb/recorder_progress',
                                    (1, INT64_MAX), read_only=True),
    'qos_depth': ParameterSpec(0, 'subscription history: 0 = KEEP_ALL, else KEEP_LAST(depth)', (0, INT64_MAX),
                               read_only=True),
    'burst': ParameterSpec(200, 'messages taken directly from a ready subscription per executor callback',
                           (0, INT64_MAX), read_only=True),
    'summary_file': ParameterSpec('', 'JSON summary written at close (counts, first and last step, gaps)',
                                  read_only=True),
    'run_id': ros_common.RUN_ID_PARAMETER,
    'master_timeout_s': ros_common.MASTER_TIMEOUT_PARAMETER,
}


class RecorderNode(Node):
    def __init__(self, stop) -> None:
        super().__init__('recorder', automatically_declare_parameters_from_overrides=True)
        self.stop = stop
        self.exit_code = 0
        try:
            params = ros_common.declare_parameters(self, RECORDER_PARAMETERS)
            topics = self._topic_types(params['topics'])
        except ProfileError as error:
            fail(self, str(error))
        self.summary_file = params['summary_file']
        self.run_id = params['run_id']
        out = params['output_dir'] or datetime.datetime.now().strftime('amb_bag_%Y%m%d_%H%M%S')
        self.output = Path(out)
        if self.output.exists():
            fail(self, str(ProfileError('output_dir', f'{self.output} exists already')))
        self.progress_every = params['progress_every']
        self.burst = params['burst']
        depth = params['qos_depth']
        self.sub_qos = QoSProfile(
            history=HistoryPolicy.KEEP_ALL if depth == 0 else HistoryPolicy.KEEP_LAST,
            depth=max(depth, 1), reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE)
        self.writer = bag_io.BagWriter(self.output, split_size_bytes=params['split_size_bytes'],
                                       flush_period_s=params['flush_period_s'],
                                       custom_data={'recorder': 'amb_balancing.recorder_node',
                                                    'amb.run_id': self.run_id})
        self.writer.open()
        self.counts: dict[str, int] = {}
        self.last_step: dict[str, int] = {}
        self.gaps: dict[str, int] = {}
        self.gap_list: list[dict[str, Any]] = []     # the first 100, for the summary
        self.first_step: dict[str, int] = {}
        self.types: dict[str, str] = {}
        self.subs = []
        for name, msgtype in topics:
            # the bag stores the topic name as given (relative names as in CONVENTIONS.md)
            self.types[name] = msgtype
            self.counts[name] = 0
            cb = self._make_cb(name, msgtype, name in bag_io.STEP_TOPICS)
            sub = self.create_subscription(_msg_class(msgtype), name, cb, self.sub_qos, raw=True)
            cb.holder['sub'] = sub
            self.subs.append(sub)
        self.progress_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                       reliability=ReliabilityPolicy.RELIABLE,
                                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.progress_pub = self.create_publisher(UInt64, PROGRESS_TOPIC, self.progress_qos)
        self.acked = -1
        self.written = -1
        self._pub_progress(READY)
        self.create_timer(0.02, self._on_timer)
        self.last_msg_time = time.monotonic()
        self.master = ros_common.TimeMasterWatch(self, params['master_timeout_s'])
        self.get_logger().info(f'recording {len(self.types)} topics to {self.output}')

    @staticmethod
    def _topic_types(entries) -> list[tuple[str, str]]:
        topics = []
        for entry in entries:
            name, _, msgtype = entry.partition(':')
            msgtype = msgtype or bag_io.DEFAULT_TOPICS.get(name, '')
            if not msgtype:
                raise ProfileError('topics', f'no type known for topic {name!r}; use name:pkg/msg/Type')
            try:
                _msg_class(msgtype)
            except (ImportError, AttributeError, ValueError) as error:
                raise ProfileError('topics', f'{entry!r}: no message type {msgtype!r} ({error})') from None
            topics.append((name, msgtype))
        return topics

    def _offered_qos(self, topic: str) -> list:
        try:
            # the name as remapped for this node (the harness remaps /clock into the run's namespace)
            infos = self.get_publishers_info_by_topic(self.resolve_topic_name(topic))
        except Exception:
            infos = []
        if infos:
            return [qos_to_rosbags(i.qos_profile) for i in infos]
        return [qos_to_rosbags(self.sub_qos)]

    def _make_cb(self, topic: str, msgtype: str, stepped: bool):
        writer = self.writer
        clock = self.get_clock()
        holder: dict[str, Any] = {}

        def handle(raw: bytes) -> None:
            if topic not in writer.counts:
                writer.add_topic(topic, msgtype, self._offered_qos(topic))
            writer.write_raw(topic, raw, clock.now().nanoseconds)
            self.counts[topic] += 1
            if stepped:
                k = raw_step(raw)
                if k is not None:
                    last = self.last_step.get(topic)
                    if last is None:
                        self.first_step[topic] = k
                    if (last is None and k != 0) or (last is not None and k != last + 1):
                        # a recording that does not start at step 0 misses the steps before it
                        what = (f'starts at step {k} (missing 0..{k - 1})' if last is None else
                                f'step {k} after {last} ' +
                                (f'(missing {k - last - 1})' if k > last else '(repeat/out of order)'))
                        self.gaps[topic] = self.gaps.get(topic, 0) + 1
                        if len(self.gap_list) < 100:
                            self.gap_list.append({'topic': topic, 'step': k, 'after': last, 'description': what})
                        self.get_logger().error(f'STEP GAP on {topic}: {what}')
                    self.last_step[topic] = k
                    if 'amb/displacement' in self.last_step:
                        # acknowledge a step only once every step-indexed topic seen has it written
                        # (an ack that followed amb/displacement alone let the other topics' tail be
                        # lost when the graph stopped right after the last ack)
                        written = min(self.last_step.values())
                        self.written = written
                        if written - self.acked >= self.progress_every:
                            self._pub_progress(written)

        def cb(raw: bytes) -> None:
            handle(raw)
            # burst: take what is already queued on this subscription directly (the executor
            # rebuilds its wait set per message, which caps rclpy at ~10k msg/s)
            sub = holder.get('sub')
            if sub is not None:
                for _ in range(self.burst):
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, True)
                    if got is None:
                        break
                    handle(got[0])
            self.last_msg_time = time.monotonic()

        cb.holder = holder  # type: ignore[attr-defined]
        return cb

    def _pub_progress(self, v: int) -> None:
        m = UInt64()
        m.data = v
        self.progress_pub.publish(m)
        if v != READY:
            self.acked = v

    def _on_timer(self) -> None:
        if self.written > self.acked:
            self._pub_progress(self.written)
        self.writer.maybe_flush()

    def finish(self) -> None:
        if self.written > self.acked:
            self._pub_progress(self.written)
        complete = not self.gaps
        self.writer.set_custom_data('amb.complete', 'true' if complete else 'false')
        if self.gaps:
            self.writer.set_custom_data('amb.step_gaps', json.dumps(self.gaps, sort_keys=True))
        self.writer.close()
        if self.summary_file:
            write_json(self.summary_file, {'bag': str(self.output), 'run_id': self.run_id, 'complete': complete,
                                           'messages': sum(self.counts.values()), 'counts': self.counts,
                                           'first_step': self.first_step, 'last_step': self.last_step,
                                           'gap_count': self.gaps, 'gaps': self.gap_list})
        log = self.get_logger()
        total = sum(self.counts.values())
        lines = [f'{t}: {n}' + (f' (last step {self.last_step[t]})' if t in self.last_step else '')
                 for t, n in self.counts.items()]
        log.info(f'bag {self.output} closed: {total} messages\n  ' + '\n  '.join(lines))
        for t, g in self.gaps.items():
            log.error(f'{t}: {g} step-index gap(s) -- see errors above')

    def run(self) -> int:
        executor = SingleThreadedExecutor()
        executor.add_node(self)
        try:
            while not self.stop:
                executor.spin_once(timeout_sec=0.1)
                try:
                    gone = self.master.poll()
                except ProfileError as clash:
                    self.get_logger().error(f'{clash}: closing the bag')
                    self.exit_code = 4
                    break
                if gone:
                    self.get_logger().warning(f'{gone}: closing the bag')
                    break
            # drain: everything already delivered to our readers goes into the bag
            # (until 0.3 s without a message, at most 5 s if the publishers keep going)
            self.last_msg_time = t_stop = time.monotonic()
            while time.monotonic() - self.last_msg_time < 0.3 and time.monotonic() - t_stop < 5.0:
                executor.spin_once(timeout_sec=0.05)
        finally:
            executor.shutdown()
        return self.exit_code

    def close(self) -> None:
        self.finish()


def main(args: list[str] | None = None) -> int:
    return ros_common.run_node(RecorderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
