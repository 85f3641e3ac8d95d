"""The ROS side of pwf -> ROS 2: what `ros2 topic echo` would see.

    ros_echo.py ENDPOINT KEY_FORMAT SECONDS TOPIC=TYPE...

Subscribes, as an rmw_zenoh node (or a ros2dds client) would, to each
topic for SECONDS, decodes every message with rosbags, and prints one JSON
object: per topic, the decoded messages (numbers, strings; byte arrays as
their length) and, on rmw_zenoh, the attachments' sequence numbers and
GIDs; and the liveliness tokens under ``@ros2_lv/0/**`` at the end.
"""

import json
import sys
import threading
import time
from pathlib import Path

import numpy as np
import zenoh
from zenoh.ext import Int64, z_deserialize

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "deploy/ros2"))
from ros2_zenoh import Node, session_config  # noqa: E402


def plain(value):
    """A rosbags message as JSON-able values."""
    if isinstance(value, np.ndarray):
        return {"bytes": int(value.size)} if value.dtype == np.uint8 else value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if hasattr(value, "__dataclass_fields__"):
        return {k: plain(getattr(value, k)) for k in value.__dataclass_fields__ if k != "__msgtype__"}
    return value


def main():
    endpoint, key_format, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
    topics = [arg.split("=", 1) for arg in sys.argv[4:]]
    session = zenoh.open(session_config(endpoint))
    node = Node(session, "echo", key_format=key_format)
    seen = {topic: {"messages": [], "sequences": [], "gids": set()} for topic, _ in topics}
    lock = threading.Lock()
    subscribers = []
    for topic, ros_type in topics:
        key = node.key(topic, ros_type)
        if key_format == "rmw_zenoh":
            # Any hash: the publisher's is what the test checks.
            key = key.rsplit("/", 1)[0] + "/*"

        def on_sample(sample, topic=topic, ros_type=ros_type):
            message = node.store.deserialize_cdr(bytes(sample.payload), ros_type)
            with lock:
                entry = seen[topic]
                entry["messages"].append(plain(message))
                entry["key"] = str(sample.key_expr)
                if sample.attachment is not None:
                    seq, _ts, gid = z_deserialize(tuple[Int64, Int64, bytes], sample.attachment)
                    entry["sequences"].append(int(seq))
                    entry["gids"].add(bytes(gid).hex())

        subscribers.append(session.declare_subscriber(key, on_sample))
    print("listening", file=sys.stderr, flush=True)
    time.sleep(seconds)
    tokens = [str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/0/**", timeout=2.0) if r.ok]
    with lock:
        out = {
            "topics": {t: {**e, "gids": sorted(e["gids"])} for t, e in seen.items()},
            "tokens": tokens,
        }
    for s in subscribers:
        s.undeclare()
    node.close()
    session.close()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
