#!/usr/bin/env python3
"""Second opinion on tandem's wire format: rosbags decodes every message of an MCAP file.

Opens the file with the `mcap` package and checks that it follows MCAP's ros2 profile
(`ros2msg` schemas, `cdr` messages); parses every schema with rosbags; checks that each standard
type's definition in the file has the same constants and fields as rosbags' ROS 2 Humble type
store, and registers the types the store lacks (tandem_msgs) from the file's own schema text;
then decodes every message with rosbags and re-serializes it, which must give back exactly the
bytes in the file. Prints a summary per topic; exits 1 on any failure.

Run by .ci/run as an optional suite (`pip install mcap rosbags`):

    cargo run -p tandem-shared --example write_sample_mcap -- /tmp/sample.mcap
    python3 tests/python/check_cdr.py /tmp/sample.mcap
"""
import sys
from collections import defaultdict

from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg


def check_schema(typestore, schema, problems, registered):
    """Compares the schema's standard types with the Humble store; registers the others."""
    if schema.encoding != "ros2msg":
        problems.append(f"schema {schema.name}: encoding {schema.encoding!r}, expected 'ros2msg'")
        return
    try:
        types = get_types_from_msg(schema.data.decode(), schema.name)
    except Exception as error:  # rosbags raises several kinds of parse errors
        problems.append(f"schema {schema.name}: rosbags cannot parse it: {error}")
        return
    unknown = {}
    for name, definition in types.items():
        known = typestore.fielddefs.get(name)
        if known is None:
            unknown[name] = definition
        elif tuple(map(list, known)) != tuple(map(list, definition)):
            problems.append(
                f"schema {schema.name}: {name} differs from ROS 2 Humble:\n"
                f"  file:   {definition}\n  humble: {known}"
            )
    if unknown:
        typestore.register(unknown)
        registered.update(unknown)


def main(path):
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    problems = []
    checked_schemas = set()
    registered = set()
    counts = defaultdict(int)
    sizes = defaultdict(int)
    types = {}
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        profile = reader.get_header().profile
        if profile != "ros2":
            problems.append(f"profile {profile!r}, expected 'ros2'")
        for schema, channel, message in reader.iter_messages():
            if schema is None:
                problems.append(f"{channel.topic}: no schema")
                continue
            if schema.id not in checked_schemas:
                checked_schemas.add(schema.id)
                check_schema(typestore, schema, problems, registered)
            if channel.message_encoding != "cdr":
                problems.append(f"{channel.topic}: message encoding {channel.message_encoding!r}")
                continue
            where = f"{channel.topic} ({schema.name}) message {message.sequence}"
            try:
                decoded = typestore.deserialize_cdr(message.data, schema.name)
                again = bytes(typestore.serialize_cdr(decoded, schema.name))
            except Exception as error:  # any decode failure is a finding, whatever its type
                problems.append(f"{where}: rosbags cannot decode it: {error!r}")
                continue
            if again != message.data:
                problems.append(
                    f"{where}: re-serialized bytes differ\n"
                    f"  file:    {message.data.hex()}\n  rosbags: {again.hex()}"
                )
            counts[channel.topic] += 1
            sizes[channel.topic] += len(message.data)
            types[channel.topic] = schema.name

    for topic in sorted(counts):
        print(f"{topic:28} {types[topic]:40} {counts[topic]:5} messages {sizes[topic]:8} bytes")
    if not counts:
        problems.append("no messages")
    for problem in problems:
        print(f"FAIL {problem}", file=sys.stderr)
    if problems:
        return 1
    print(f"ok: {sum(counts.values())} messages on {len(counts)} topics decoded and re-serialized "
          f"byte for byte by rosbags; {len(checked_schemas)} schemas parsed, standard types equal "
          f"to ROS 2 Humble's, {len(registered)} types registered from the file: "
          f"{', '.join(sorted(registered))}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: check_cdr.py FILE.mcap", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
