"""ROS 2 on Zenoh without ROS: a node that speaks rmw_zenoh's wire format.

What rmw_zenoh (ROS 2's Zenoh middleware, Jazzy 0.2.4 and later) puts on
Zenoh, made with eclipse-zenoh and rosbags' CDR:

- data keys ``<domain>/<topic>/<pkg>::msg::dds_::<Name>_/<RIHS01 hash>``,
  the message's CDR (with its 4-byte header) as the payload, and on every
  put the attachment ``(seq i64, source time ns i64, gid [u8; 16])`` in
  zenoh-ext's serialization, ``seq`` from 1 per publisher;
- liveliness tokens ``@ros2_lv/<domain>/<zid>/<node>/<entity>/<NN|MP|MS>/...``
  by which ``ros2 node list`` and ``ros2 topic list`` see the node, and the
  GID of an entity, the XXH3-128 of its token.

With ``key_format="ros2dds"`` it speaks zenoh-bridge-ros2dds's instead:
the topic name alone as the key, no attachment, no tokens.

It is what pwf's interop tests stand a ROS 2 robot up with, and what the
reference robot side (``robot_side.py``) is built on.
"""

from __future__ import annotations

import time

import xxhash
import zenoh
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from zenoh.ext import Int64, z_serialize

#: The message types of ``audio_common_msgs`` (ros-drivers/audio_common),
#: which are not in rosbags' stores.
AUDIO_COMMON = {
    "audio_common_msgs/msg/AudioData": "uint8[] data\n",
    "audio_common_msgs/msg/AudioDataStamped": "std_msgs/Header header\naudio_common_msgs/AudioData audio\n",
    "audio_common_msgs/msg/AudioInfo": (
        "uint8 channels\nuint32 sample_rate\nstring sample_format\n"
        "uint32 bitrate\nstring coding_format\n"
    ),
}


def typestore():
    """ROS 2 Jazzy's standard types, and audio_common's."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in AUDIO_COMMON.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def dds_type_name(ros_type: str) -> str:
    """``sensor_msgs/msg/JointState`` -> ``sensor_msgs::msg::dds_::JointState_``."""
    namespace, name = ros_type.rsplit("/", 1)
    return f"{namespace.replace('/', '::')}::dds_::{name}_"


def qos_chunk(reliable=True, transient_local=False, depth=10) -> str:
    """A token's QoS: each field empty at rmw_zenoh's default."""
    return (
        f"{'' if reliable else '2'}:{'1' if transient_local else ''}:"
        f",{'' if depth == 42 else depth}:,:,:,,"
    )


def gid_of(token: str) -> bytes:
    """The GID rmw_zenoh gives the entity of ``token``."""
    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(16, "little")


def session_config(endpoint: str) -> zenoh.Config:
    """A client of the router at ``endpoint``, as a node on another host
    is (rmw_zenoh's router forwards only to and from clients)."""
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", f'["{endpoint}"]')
    config.insert_json5("scouting/multicast/enabled", "false")
    return config


class Node:
    """A ROS 2 node: its token, and its publishers' and subscriptions'."""

    def __init__(self, session, name, namespace="/", domain=0, key_format="rmw_zenoh", store=None):
        if key_format not in ("rmw_zenoh", "ros2dds"):
            raise ValueError(f"key format {key_format!r} is not rmw_zenoh or ros2dds")
        self.session = session
        self.name = name
        self.namespace = namespace
        self.domain = domain
        self.key_format = key_format
        self.store = store or typestore()
        self._next_entity = 1
        self._tokens = []
        if key_format == "rmw_zenoh":
            self._declare(self._prefix(0, "NN"))

    def _prefix(self, entity: int, kind: str) -> str:
        zid = str(self.session.zid())
        namespace = self.namespace.replace("/", "%") if self.namespace != "/" else "%"
        return f"@ros2_lv/{self.domain}/{zid}/0/{entity}/{kind}/%/{namespace}/{self.name}"

    def _declare(self, token: str) -> str:
        self._tokens.append(self.session.liveliness().declare_token(token))
        return token

    def key(self, topic: str, ros_type: str) -> str:
        """The data key of ``topic`` (fully qualified) in this node's format."""
        bare = topic.strip("/")
        if self.key_format == "ros2dds":
            return bare
        return f"{self.domain}/{bare}/{dds_type_name(ros_type)}/{self.store.hash_rihs01(ros_type)}"

    def entity_token(self, kind: str, topic: str, ros_type: str, qos: str) -> str | None:
        """Declares an entity's token (rmw_zenoh only); returns it."""
        if self.key_format != "rmw_zenoh":
            return None
        entity = self._next_entity
        self._next_entity += 1
        token = (
            f"{self._prefix(entity, kind)}/{topic.replace('/', '%')}/"
            f"{dds_type_name(ros_type)}/{self.store.hash_rihs01(ros_type)}/{qos}"
        )
        return self._declare(token)

    def publisher(self, topic: str, ros_type: str, **qos) -> "Publisher":
        """A publisher of ``ros_type`` on ``topic``."""
        return Publisher(self, topic, ros_type, qos_chunk(**qos))

    def close(self):
        for token in self._tokens:
            token.undeclare()
        self._tokens.clear()


class Publisher:
    """Puts messages on a topic's key, numbered and stamped as rmw_zenoh does."""

    def __init__(self, node: Node, topic: str, ros_type: str, qos: str):
        self.node = node
        self.ros_type = ros_type
        self.key = node.key(topic, ros_type)
        token = node.entity_token("MP", topic, ros_type, qos)
        self.gid = gid_of(token) if token else None
        self.sequence = 0
        self._publisher = node.session.declare_publisher(self.key)

    def skip(self):
        """Uses up a sequence number without publishing: a lost message."""
        self.sequence += 1

    def put_bytes(self, payload: bytes):
        """Publishes ``payload`` as it is (the next sequence number)."""
        self.sequence += 1
        if self.gid is None:
            self._publisher.put(payload)
            return
        attachment = z_serialize((Int64(self.sequence), Int64(time.time_ns()), self.gid))
        self._publisher.put(payload, attachment=attachment)

    def publish(self, message, little_endian=True):
        """Serializes ``message`` (a rosbags message) and publishes it."""
        payload = self.node.store.serialize_cdr(message, self.ros_type, little_endian=little_endian)
        self.put_bytes(bytes(payload))
