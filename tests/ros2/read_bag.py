"""ROS tools' side of `pwf ros2-bag`: reads a bag with rosbags and with
mcap-ros2-support, as a ROS lab's scripts would.

    read_bag.py BAG.mcap

Prints one JSON object: per topic, its type and message count as each
library reads them, the first JointState's positions and stamp, and the
first event's text.
"""

import json
import sys
from collections import Counter
from pathlib import Path

from mcap_ros2.reader import read_ros2_messages
from rosbags.highlevel import AnyReader


def main():
    path = Path(sys.argv[1])
    out = {"rosbags": {}, "mcap_ros2": {}}
    with AnyReader([path]) as reader:
        counts = Counter()
        for connection, _t, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] += 1
            if connection.topic.endswith("/state/joint_states") and "joint_position" not in out:
                out["joint_position"] = [float(p) for p in message.position]
                out["joint_stamp"] = [message.header.stamp.sec, message.header.stamp.nanosec]
            if connection.topic.endswith("/events") and "event" not in out:
                out["event"] = message.data
        types = {c.topic: c.msgtype for c in reader.connections}
        out["rosbags"] = {t: {"type": types[t], "count": n} for t, n in counts.items()}
    mcap_counts = Counter(m.channel.topic for m in read_ros2_messages(str(path)))
    out["mcap_ros2"] = dict(mcap_counts)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
