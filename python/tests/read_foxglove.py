"""Decodes a pwf recording's Foxglove views as Foxglove would: with
mcap-protobuf-support, from the schemas in the file, and again with the
classes of foxglove-schemas-protobuf, which must agree. Each view is
checked against the CBOR sample it shows. Prints a JSON report: per view
topic, its schema and count, one decoded example of each kind, and the
problems found."""
import json
import sys

import cbor2
import numpy as np
from foxglove_schemas_protobuf import (
    CompressedImage_pb2,
    FrameTransform_pb2,
    JointStates_pb2,
    Log_pb2,
    RawAudio_pb2,
    RawImage_pb2,
)
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

FOXGLOVE_CLASSES = {
    "foxglove.CompressedImage": CompressedImage_pb2.CompressedImage,
    "foxglove.RawImage": RawImage_pb2.RawImage,
    "foxglove.RawAudio": RawAudio_pb2.RawAudio,
    "foxglove.FrameTransform": FrameTransform_pb2.FrameTransform,
    "foxglove.JointStates": JointStates_pb2.JointStates,
    "foxglove.Log": Log_pb2.Log,
}

path = sys.argv[1]
# The CBOR samples, by (topic, capture time), to check the views against.
samples, view_topics = {}, set()
with open(path, "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        if channel.message_encoding == "cbor":
            samples[(channel.topic, message.publish_time)] = cbor2.loads(message.data)["body"]
        else:
            view_topics.add(channel.topic)

views, examples, problems = {}, {}, []


def check(ok, what):
    if not ok and len(problems) < 20:
        problems.append(what)


with open(path, "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    for schema, channel, message, decoded in reader.iter_decoded_messages(topics=sorted(view_topics)):
        check(channel.message_encoding == "protobuf", f"{channel.topic}: {channel.message_encoding}")
        topic = channel.topic
        entry = views.setdefault(topic, {"schema": schema.name, "count": 0})
        entry["count"] += 1
        theirs = FOXGLOVE_CLASSES[schema.name]()
        theirs.ParseFromString(message.data)
        check(theirs.SerializeToString(deterministic=True)
              == decoded.SerializeToString(deterministic=True), f"{topic}: classes disagree")
        stamp = decoded.timestamp.seconds * 1_000_000_000 + decoded.timestamp.nanos
        check(stamp == message.publish_time, f"{topic}: timestamp {stamp} != {message.publish_time}")
        key = topic[len("/foxglove/"):]
        for suffix in ("/tf", "/joints"):
            key = key[: -len(suffix)] if key.endswith(suffix) else key
        body = samples.get((key, message.publish_time))
        check(body is not None, f"{topic}: no CBOR sample at {message.publish_time}")
        if body is None:
            continue
        kind = schema.name.split(".")[1]
        if kind == "CompressedImage":
            check(decoded.data == body["data"], f"{topic}: image bytes differ")
            example = {"format": decoded.format, "frame_id": decoded.frame_id,
                       "bytes": len(decoded.data), "magic": decoded.data[:4].hex()}
        elif kind == "RawImage":
            check(len(decoded.data) == decoded.step * decoded.height, f"{topic}: raw size")
            depth = np.frombuffer(decoded.data, dtype="<u2")
            example = {"encoding": decoded.encoding, "width": decoded.width,
                       "height": decoded.height, "step": decoded.step,
                       "depth_mm_min": int(depth.min()), "depth_mm_max": int(depth.max())}
        elif kind == "RawAudio":
            pcm = np.frombuffer(decoded.data, dtype="<i2").astype(np.float64) / 32767
            if body["format"] == "f32le":
                source = np.frombuffer(body["data"], dtype="<f4").astype(np.float64)
            else:
                source = np.frombuffer(body["data"], dtype="<i2").astype(np.float64) / 32768
            check(pcm.shape == source.shape and np.abs(pcm - source).max() < 1e-4,
                  f"{topic}: audio differs from the CBOR chunk")
            example = {"format": decoded.format, "sample_rate": decoded.sample_rate,
                       "channels": decoded.number_of_channels, "frames": len(pcm),
                       "rms": float(np.sqrt((pcm ** 2).mean()))}
        elif kind == "FrameTransform":
            t = decoded.translation
            check([t.x, t.y, t.z] == list(body["ee_position_m"]), f"{topic}: translation")
            example = {"parent": decoded.parent_frame_id, "child": decoded.child_frame_id,
                       "translation": [t.x, t.y, t.z]}
        elif kind == "JointStates":
            check([j.position for j in decoded.joints] == list(body["joint_position_rad"]),
                  f"{topic}: joint positions")
            example = {"joints": [j.name for j in decoded.joints]}
        else:
            example = {"message": decoded.message, "name": decoded.name}
        examples.setdefault(kind, {"topic": topic, **example})

print(json.dumps({"views": views, "examples": examples, "problems": problems}, sort_keys=True))
