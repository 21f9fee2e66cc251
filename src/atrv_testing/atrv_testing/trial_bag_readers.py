"""Read trial bags back with the two independent readers the acceptance names.

- rosbags (its MCAP storage reader + a typestore built only from the bag's own ros2msg schemas),
- mcap-ros2-support (mcap's reader + the ros2msg dynamic decoder).
Neither shares code with our writer, so a wrong schema, QoS or framing shows up here.
"""

from __future__ import annotations

from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.interfaces import ConnectionExtRosbag2


def read_with_rosbags(path: Path) -> dict[str, dict]:
    """topic -> {'type', 'qos', 'messages': [(log_time_ns, msg), ...]}."""
    out: dict[str, dict] = {}
    with AnyReader([Path(path)]) as reader:
        for conn in reader.connections:
            ext = conn.ext
            qos = ext.offered_qos_profiles if isinstance(ext, ConnectionExtRosbag2) else []
            out[conn.topic] = {'type': conn.msgtype, 'qos': qos, 'messages': []}
        for conn, t_ns, raw in reader.messages():
            out[conn.topic]['messages'].append((t_ns, reader.deserialize(raw, conn.msgtype)))
    return out


def read_with_mcap_ros2(path: Path) -> tuple[dict[str, dict], dict[str, dict[str, str]], str]:
    """(topic -> {'type', 'metadata', 'messages'}, metadata records by name, header profile)."""
    topics: dict[str, dict] = {}
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        profile = reader.get_header().profile
        summary = reader.get_summary()
        schemas = summary.schemas
        for channel in summary.channels.values():
            topics[channel.topic] = {'type': schemas[channel.schema_id].name,
                                     'encoding': schemas[channel.schema_id].encoding,
                                     'metadata': dict(channel.metadata), 'messages': []}
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            topics[channel.topic]['messages'].append((message.log_time, decoded))
        metadata: dict[str, dict[str, str]] = {}
        for record in reader.iter_metadata():
            metadata.setdefault(record.name, {}).update(record.metadata)
    return topics, metadata, profile
