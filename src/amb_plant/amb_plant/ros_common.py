"""Shared wiring for the toolkit's node shells: QoS, parameters, stamps, clean shutdown.

Only the node modules import this (it needs rclpy); the numerical cores never do.
"""
from __future__ import annotations

import array
import os
import signal
import sys
import threading
from typing import Any

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402

from amb_plant.profiles import ProfileError, RigProfile, profile_from_parameters  # noqa: E402

# Lock-step traffic: reliable, deep enough that a slow subscriber (the recorder) is never overrun
# before the plant's flow control holds the graph back.
STEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
EVENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)

CHANNELS = ('xa', 'xb', 'ya', 'yb', 'z')


class StopFlag:
    """Set by SIGINT/SIGTERM; the node loops poll it and shut down cleanly."""

    def __init__(self):
        self.event = threading.Event()
        self.signal_name = ''

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handler)

    def _handler(self, signum, _frame) -> None:
        self.signal_name = signal.Signals(signum).name
        self.event.set()

    def __bool__(self) -> bool:
        return self.event.is_set()


def init_ros(args=None) -> StopFlag:
    """rclpy.init without rclpy's own signal handlers, and ours installed instead."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopFlag()
    stop.install()
    return stop


def plain_value(value: Any) -> Any:
    """A parameter value as plain Python (rclpy hands arrays over as array.array)."""
    return list(value) if isinstance(value, array.array) else value


def all_parameters(node: Node) -> dict[str, Any]:
    """Every parameter the node was given (declared from overrides), flat dotted names -> values."""
    return {name: plain_value(param.value) for name, param in node.get_parameters_by_prefix('').items()}


def declare_defaults(node: Node, defaults: dict[str, Any]) -> None:
    """Declare parameters that the params file may leave out."""
    for name, value in defaults.items():
        if not node.has_parameter(name):
            node.declare_parameter(name, value)


def profile_from_node(node: Node) -> RigProfile:
    """Validate the node's parameters as a rig profile (raises ProfileError naming the parameter)."""
    return profile_from_parameters(all_parameters(node), source=f'parameters of {node.get_name()}')


def stamp(msg_header, step: int, period_ns: int, rate_hz: float) -> None:
    """Header stamp = simulated time of the step (exact in integer nanoseconds)."""
    ns = step * period_ns if period_ns else round(step * 1e9 / rate_hz)
    msg_header.stamp.sec = ns // 1_000_000_000
    msg_header.stamp.nanosec = ns % 1_000_000_000


def exact_period_ns(rate_hz: float) -> int:
    """The control period in ns when it is a whole number of ns, else 0 (then stamps are rounded)."""
    period = 1e9 / rate_hz
    return int(round(period)) if abs(period - round(period)) < 1e-6 else 0


def fail(node: Node | None, message: str, code: int = 2) -> 'NoReturn':  # noqa: F821
    """Stop the process with a message naming the problem."""
    if node is not None:
        node.get_logger().fatal(message)
    print(f'error: {message}', file=sys.stderr, flush=True)
    try:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    finally:
        sys.exit(code)


def shutdown(node: Node) -> None:
    node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()


__all__ = ['STEP_QOS', 'EVENT_QOS', 'CHANNELS', 'StopFlag', 'init_ros', 'all_parameters', 'declare_defaults',
           'plain_value', 'profile_from_node', 'stamp', 'exact_period_ns', 'fail', 'shutdown', 'ProfileError']
