"""Reads a pwf recording with the Python mcap library and decodes every
pwf message with cbor2 (the Foxglove views, protobuf, are
read_foxglove.py's); prints the message count per topic as JSON."""
import json
import sys

import cbor2
from mcap.reader import make_reader

counts = {}
with open(sys.argv[1], "rb") as f:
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
print(json.dumps(counts, sort_keys=True))
