"""Reads a pwf recording twice: with the plain Python mcap library and
cbor2, checking the file's layout (CBOR channels, JSON Schemas, capture time
as publish time), and with pwf's own reader; prints the message count per
topic as JSON, after checking that both readers agree."""
import json
import sys

import cbor2
from mcap.reader import make_reader

import pwf

counts = {}
for file in pwf.recording_files(sys.argv[1]):
    with open(file, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.topic.startswith("/foxglove/"):
                assert channel.message_encoding == "protobuf", channel.topic
                continue
            assert channel.message_encoding == "cbor", channel.message_encoding
            assert schema.encoding == "jsonschema", schema.encoding
            json.loads(schema.data)
            sample = cbor2.loads(message.data)
            assert set(sample) >= {"seq", "t_ns", "body"}, sample.keys()
            assert sample["t_ns"] == message.publish_time, (channel.topic, sample["t_ns"])
            counts[channel.topic] = counts.get(channel.topic, 0) + 1

recording = pwf.Recording(sys.argv[1])
by_pwf = {}
for message in recording.messages():
    by_pwf[message.topic] = by_pwf.get(message.topic, 0) + 1
assert by_pwf == counts, (by_pwf, counts)
assert {t: e["messages"] for t, e in recording.topics.items()} == counts
print(json.dumps(counts, sort_keys=True))
