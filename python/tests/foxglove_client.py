"""A Foxglove WebSocket client (protocol foxglove.sdk.v1, with the
websockets package): connects to `pwf foxglove`, subscribes to every
channel advertised in the schemas asked for, and decodes what arrives with
foxglove-schemas-protobuf. Prints "connected", then a JSON report once it
has `want` messages of each schema (or after 60 s).

usage: foxglove_client.py URL WANT SCHEMA..."""
import asyncio
import json
import struct
import sys
import time

import websockets
from foxglove_schemas_protobuf import CompressedImage_pb2, RawAudio_pb2

CLASSES = {
    "foxglove.CompressedImage": CompressedImage_pb2.CompressedImage,
    "foxglove.RawAudio": RawAudio_pb2.RawAudio,
}


async def main(url, want, schemas):
    report = {"counts": {s: 0 for s in schemas}, "topics": {}, "examples": {}, "problems": []}
    subscriptions = {}
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        print("connected", flush=True)
        deadline = time.monotonic() + 60
        while min(report["counts"].values()) < want and time.monotonic() < deadline:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=1)
            except asyncio.TimeoutError:
                continue
            if isinstance(frame, str):
                message = json.loads(frame)
                if message.get("op") != "advertise":
                    continue
                wanted = [c for c in message["channels"] if c["schemaName"] in schemas]
                for channel in wanted:
                    sub_id = len(subscriptions) + 1
                    subscriptions[sub_id] = channel
                if wanted:
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": sub_id, "channelId": c["id"]}
                        for sub_id, c in subscriptions.items() if c in wanted]}))
                continue
            if frame[0] != 1:  # only message data
                continue
            sub_id, _receive_ns = struct.unpack_from("<IQ", frame, 1)
            channel = subscriptions.get(sub_id)
            if channel is None:
                report["problems"].append(f"data for unknown subscription {sub_id}")
                continue
            schema = channel["schemaName"]
            decoded = CLASSES[schema]()
            decoded.ParseFromString(frame[13:])
            report["counts"][schema] += 1
            report["topics"][channel["topic"]] = report["topics"].get(channel["topic"], 0) + 1
            if schema == "foxglove.CompressedImage":
                example = {"format": decoded.format, "bytes": len(decoded.data),
                           "magic": decoded.data[:3].hex()}
            else:
                example = {"format": decoded.format, "sample_rate": decoded.sample_rate,
                           "channels": decoded.number_of_channels,
                           "frames": len(decoded.data) // (2 * decoded.number_of_channels)}
            report["examples"].setdefault(schema, {"topic": channel["topic"], **example})
    print(json.dumps(report, sort_keys=True), flush=True)


asyncio.run(main(sys.argv[1], int(sys.argv[2]), sys.argv[3:]))
