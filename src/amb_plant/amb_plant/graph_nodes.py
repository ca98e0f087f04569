"""amb_plant's nodes as the graph harness sees them (amb_common.harness.NodeSpec), registered in the ament
index (resource type ``amb_graph_nodes``, resource/amb_graph_nodes/amb_plant names this module).

plant_node is the run's time master: it steps the simulation, so it starts last, stops first, and its exit
(with its summary, ``summary_file``) is the end of the run.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from amb_common.harness import TIME_MASTER, NodeSpec, profile_parameters, summary_path
from amb_common.scenario import Scenario, disturbances_to_parameters


def plant_subscriptions(params: Mapping[str, Any]) -> tuple[str, ...]:
    window = int(params.get('recorder_window_steps', 0)) > 0
    return ('amb/current_command',) + (tuple(params.get('progress_topics', ())) if window else ())


def plant_publications(params: Mapping[str, Any]) -> tuple[str, ...]:
    truth = bool(params.get('publish_truth', True))
    return ('amb/rotor_angle', 'amb/displacement', 'amb/coil_currents') + (
        ('amb/true_displacement',) if truth else ()) + ('amb/plant_events',)


def plant_parameters(scenario: Scenario, run_dir: Path, bag: str | None) -> dict:
    params = profile_parameters(scenario)
    params.update(disturbances_to_parameters(scenario.disturbances))
    params.update({'duration_s': scenario.duration_s, 'seed': scenario.seed, 'command_timeout_s': 120.0,
                   'initial_state': scenario.initial_state,
                   'summary_file': str(summary_path(run_dir, TIME_MASTER))})
    params.update(scenario.plant)
    return params


GRAPH_NODES = (
    NodeSpec('plant_node', 'amb_plant', 'plant_node', role=TIME_MASTER, subscriptions=plant_subscriptions,
             publications=plant_publications, scenario_parameters=plant_parameters),
)
