#!/usr/bin/env python3
"""A Foxglove client from PyPI watches a live run: `websockets` speaks Foxglove's WebSocket
protocol to `tandem-scenarios run --live`, and rosbags, an independent CDR reader, decodes what
it receives.

Starts the run (on loopback; with --tls over wss://, trusting only the given CA), reads the
address it prints, connects with the `foxglove.sdk.v1` subprotocol, checks that the server
offers no capability (read-only), subscribes to every advertised channel and reads until the run
closes the connection. Then checks, against the run's MCAP file, that the channels are the log's
(topics, schema names and text, `cdr`), that every message received is the log's byte for byte
at its log time, and that rosbags decodes each one from the advertised schema text and
re-serializes it to the same bytes. Exits 1 on any failure.

Run by .ci/run (`pip install websockets mcap rosbags`):

    python3 tests/python/live_client.py target/debug/tandem-scenarios \
        scenarios/cases/human-robot-carry.toml OUT [--tls CA.pem CERT.pem KEY.pem]
"""
import json
import ssl
import struct
import subprocess
import sys
from collections import defaultdict

from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect


def watch(url, ca):
    """Connects, subscribes to everything, returns (server info, channels, messages)."""
    context = None
    if ca:
        context = ssl.create_default_context(cafile=ca)  # verifies the name: 127.0.0.1
    with connect(url, subprotocols=["foxglove.sdk.v1"], ssl=context, max_size=None) as socket:
        info = json.loads(socket.recv())
        # Every channel exists before the run waits for its viewer and is advertised on
        # connecting, in one message or several: read until the server falls quiet.
        channels = {}
        try:
            while True:
                message = json.loads(socket.recv(timeout=0.5))
                if message["op"] == "advertise":
                    channels.update({c["id"]: c for c in message["channels"]})
        except TimeoutError:
            pass
        socket.send(json.dumps({
            "op": "subscribe",
            "subscriptions": [{"id": i, "channelId": i} for i in channels],
        }))
        received = []
        try:
            while True:
                frame = socket.recv()
                if isinstance(frame, bytes) and frame[0] == 1:
                    subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                    received.append((subscription, log_time, frame[13:]))
        except ConnectionClosed:
            pass
    return info, channels, received


def read_log(path):
    """Per topic: (schema name, schema text, encoding, {log time: bytes})."""
    topics = {}
    with open(path, "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            entry = topics.setdefault(
                channel.topic, (schema.name, schema.data.decode(), channel.message_encoding, {}))
            entry[3][message.log_time] = bytes(message.data)
    return topics


def main(runner, scenario, out, tls):
    command = [runner, "run", scenario, "--set", "duration_s=2.0", "--set", "metrics.settle_s=0.5",
               "--set", "metrics.tracking_after_s=0.5", "--out", out,
               "--live", "127.0.0.1:0"]
    if tls:
        command += ["--live-cert", tls[1], "--live-key", tls[2]]
    run = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = run.stdout.readline().strip()
    if not line.startswith("live: "):
        print(f"FAIL the run printed {line!r}, not its address", file=sys.stderr)
        return 1
    url = line[len("live: "):]
    info, channels, received = watch(url, tls[0] if tls else None)
    _, stderr = run.communicate(timeout=120)
    problems = []
    if run.returncode not in (0, 1):
        problems.append(f"the run exited {run.returncode}: {stderr}")
    if info.get("op") != "serverInfo" or info.get("capabilities") != []:
        problems.append(f"server info {info}: expected no capability (read-only)")

    log = read_log(f"{out}/run.mcap")
    served = {c["topic"]: c for c in channels.values()}
    if sorted(served) != sorted(log):
        problems.append(f"topics served {sorted(served)} != logged {sorted(log)}")
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    for topic, channel in served.items():
        if topic not in log:
            continue
        name, text, encoding, _ = log[topic]
        if (channel["schemaName"], channel["schema"], channel["encoding"]) != (name, text, encoding):
            problems.append(f"{topic}: served schema or encoding differs from the log's")
        if channel.get("schemaEncoding") != "ros2msg":
            problems.append(f"{topic}: schema encoding {channel.get('schemaEncoding')!r}")
        types = get_types_from_msg(channel["schema"], channel["schemaName"])
        typestore.register({k: v for k, v in types.items() if k not in typestore.fielddefs})

    counts = defaultdict(int)
    for subscription, log_time, data in received:
        channel = channels[subscription]
        topic, type_name = channel["topic"], channel["schemaName"]
        if log[topic][3].get(log_time) != data:
            problems.append(f"{topic} at {log_time} ns: not the log's bytes")
            continue
        again = bytes(typestore.serialize_cdr(typestore.deserialize_cdr(data, type_name), type_name))
        if again != data:
            problems.append(f"{topic} at {log_time} ns: rosbags re-serializes other bytes")
        counts[topic] += 1
    total = sum(len(entry[3]) for entry in log.values())
    if len(received) < 0.95 * total:
        problems.append(f"received {len(received)} of the log's {total} messages")
    for topic in sorted(set(log) - set(counts)):
        problems.append(f"nothing received on {topic}")

    for problem in problems[:20]:
        print(f"FAIL {problem}", file=sys.stderr)
    if problems:
        return 1
    print(f"ok: {url}: {len(received)} of {total} messages on {len(counts)} topics received, "
          f"each the log's bytes, decoded and re-serialized by rosbags; no capability offered")
    return 0


if __name__ == "__main__":
    args = sys.argv[1:]
    tls = None
    if len(args) == 7 and args[3] == "--tls":
        tls, args = args[4:7], args[:3]
    if len(args) != 3:
        print("usage: live_client.py RUNNER SCENARIO OUT [--tls CA CERT KEY]", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(*args, tls))
