"""amb_controller's nodes as the graph harness sees them (amb_common.harness.NodeSpec), registered in the
ament index (resource type ``amb_graph_nodes``, resource/amb_graph_nodes/amb_controller names this module).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from amb_common.harness import NodeSpec, profile_parameters
from amb_common.scenario import Scenario


def controller_subscriptions(params: Mapping[str, Any]) -> tuple[str, ...]:
    sensorless = params.get('speed_source', 'encoder') == 'estimator'
    return ('amb/displacement', 'amb/rotor_angle') + (('amb/speed_estimate',) if sensorless else ())


def controller_publications(params: Mapping[str, Any]) -> tuple[str, ...]:
    return ('amb/current_command', 'amb/controller_status')


def controller_parameters(scenario: Scenario, run_dir: Path, bag: str | None) -> dict:
    params = profile_parameters(scenario)
    # In lock-step the plant may pause (CPU contention on a loaded 2-core machine: 13 s was seen, a
    # slow recorder) without the sensor being stale in any physical sense; the node's 0.5 s default
    # suits the real-time mode. A plant that really dies is seen by the harness (its process exits).
    lock_step = not scenario.plant.get('realtime', False)
    params['stale_timeout_s'] = 60.0 if lock_step else 0.5
    params.update(scenario.controller)
    return params


def estimator_subscriptions(params: Mapping[str, Any]) -> tuple[str, ...]:
    return ('amb/displacement',)


def estimator_publications(params: Mapping[str, Any]) -> tuple[str, ...]:
    return ('amb/speed_estimate',)


GRAPH_NODES = (
    NodeSpec('controller_node', 'amb_controller', 'controller_node', subscriptions=controller_subscriptions,
             publications=controller_publications, scenario_parameters=controller_parameters),
    NodeSpec('speed_estimator_node', 'amb_controller', 'speed_estimator', subscriptions=estimator_subscriptions,
             publications=estimator_publications),
)
