"""amb_balancing's nodes as the graph harness sees them (amb_common.harness.NodeSpec), registered in the
ament index (resource type ``amb_graph_nodes``, resource/amb_graph_nodes/amb_balancing names this module).

recorder_node is the run's recorder (started first, stopped last, so that it drains and closes the bag);
it and balancing_node acknowledge the steps they have taken, so the plant does not outrun them.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from amb_common.harness import RECORDED_TOPICS, RECORDER, NodeSpec, summary_path
from amb_common.scenario import Scenario


def recorder_subscriptions(params: Mapping[str, Any]) -> tuple[str, ...]:
    return tuple(str(t).partition(':')[0] for t in params.get('topics', RECORDED_TOPICS))


def recorder_publications(params: Mapping[str, Any]) -> tuple[str, ...]:
    return ('amb/recorder_progress',)


def recorder_parameters(scenario: Scenario, run_dir: Path, bag: str | None) -> dict:
    return {'output_dir': bag or '', 'summary_file': str(summary_path(run_dir, RECORDER))}


def balancing_subscriptions(params: Mapping[str, Any]) -> tuple[str, ...]:
    if params.get('bag'):
        return ()
    return ('amb/displacement', str(params.get('rotor_angle_topic', 'amb/rotor_angle')),
            'amb/coil_currents', 'amb/plant_events')


def balancing_publications(params: Mapping[str, Any]) -> tuple[str, ...]:
    return ('amb/balancing_result',) + (() if params.get('bag') else ('amb/balancing_progress',))


GRAPH_NODES = (
    NodeSpec('recorder_node', 'amb_balancing', 'recorder', 'amb/recorder_progress', role=RECORDER,
             subscriptions=recorder_subscriptions, publications=recorder_publications,
             scenario_parameters=recorder_parameters),
    NodeSpec('balancing_node', 'amb_balancing', 'balancing_node', 'amb/balancing_progress',
             subscriptions=balancing_subscriptions, publications=balancing_publications),
)
