"""The message paths of a Foxglove layout (docs/foxglove/amb.json) and whether a recorded bag has them.

A path is Foxglove's message-path syntax (its grammar: a topic name, ids joined by ``/`` with an optional
leading slash, then ``.field`` elements): ``amb/displacement.x_sa_m``.  The bag is read as Foxglove reads
it, not with the toolkit's bag_io: the MCAP reader (``mcap``) gives each channel's schema, the ros2msg
text the recorder stored, whose top-level fields are what a path may name (a channel without messages
still has its schema); where the channel has messages, the first is decoded (``mcap_ros2``) and the field
read from it as well.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

LAYOUT = Path(__file__).resolve().parent.parent / 'docs' / 'foxglove' / 'amb.json'
_PATH = re.compile(r'^(?P<topic>/?[A-Za-z0-9_]+(?:/[A-Za-z0-9_]*)*)(?P<fields>(?:\.[A-Za-z0-9_]+)*)$')


def load(path: Path = LAYOUT) -> dict:
    return json.loads(Path(path).read_text(encoding='utf-8'))


def message_paths(layout: dict) -> list[str]:
    """Every message path the panels read: plot series and custom x axes, state transitions, table topics."""
    found = []
    for config in layout['configById'].values():
        found += [p['value'] for p in config.get('paths', [])]
        if config.get('xAxisVal') in ('custom', 'currentCustom'):
            found.append(config['xAxisPath']['value'])
        if 'topicPath' in config:
            found.append(config['topicPath'])
    return found


def split(path: str) -> tuple[str, list[str]]:
    """(topic, [field, ...]) of a message path; ValueError if it is not one this layout may use."""
    match = _PATH.match(path)
    if not match:
        raise ValueError(f'{path!r} is not a topic.field message path')
    return match['topic'], [f for f in match['fields'].split('.') if f]


def schema_fields(ros2msg: str) -> set[str]:
    """The top-level field names of a ros2msg schema (its first section; constants excluded)."""
    names = set()
    for line in ros2msg.split('\n=====', 1)[0].splitlines():
        words = line.split('#', 1)[0].split()
        if len(words) >= 2 and '=' not in ''.join(words[1:]):
            names.add(words[1])
    return names


def missing_in_bag(layout: dict, bag: Path) -> list[str]:
    """The layout's paths the bag cannot show: no channel of the topic, or a field its schema (and, if it has
    messages, its first decoded message) lacks."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    wanted: dict[str, list[tuple[str, list[str]]]] = {}
    for path in message_paths(layout):
        topic, fields = split(path)
        wanted.setdefault(topic, []).append((path, fields))
    schemas: dict[str, tuple[str, set[str]]] = {}
    first: dict[str, object] = {}
    for mcap_file in sorted(Path(bag).glob('*.mcap')):
        with open(mcap_file, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            for channel in summary.channels.values():
                schema = summary.schemas[channel.schema_id]
                schemas.setdefault(channel.topic, (schema.name, schema_fields(schema.data.decode())))
            counts = summary.statistics.channel_message_counts if summary.statistics else {}
            with_messages = {c.topic for cid, c in summary.channels.items() if counts.get(cid)} & set(wanted)
            for _, channel, _, message in reader.iter_decoded_messages(topics=sorted(with_messages)):
                first.setdefault(channel.topic, message)
                if len(first) == len(with_messages):
                    break
    problems = []
    for topic, paths in sorted(wanted.items()):
        if topic not in schemas:
            problems += [f'{path}: no channel {topic} in {bag}' for path, _ in paths]
            continue
        name, fields_of_schema = schemas[topic]
        for path, fields in paths:
            if fields and fields[0] not in fields_of_schema:
                problems.append(f'{path}: {name} has no field {fields[0]!r}')
                continue
            value = first.get(topic)
            for field in fields if value is not None else ():
                if not hasattr(value, field):
                    problems.append(f'{path}: the decoded {name} has no field {field!r}')
                    break
                value = getattr(value, field)
    return problems
