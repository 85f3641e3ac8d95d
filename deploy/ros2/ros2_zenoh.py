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

import threading
import time
from pathlib import Path

import xxhash
import zenoh
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.base import Nodetype
from zenoh.ext import Int64, z_deserialize, z_serialize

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


#: pwf's own interface package: the services and topic by which pwf's
#: playing protocol drives a ROS 2 arm.
PWF_MSGS = Path(__file__).resolve().parent / "pwf_msgs"


def _fields(text: str):
    """The fields and constants of a ``.msg`` text, as rosbags holds them."""
    ((_, fielddef),) = get_types_from_msg(text, "pwf_msgs/msg/Parsed").items()
    return fielddef


def _register_service(store, name: str, text: str):
    """Registers service ``pkg/srv/Name`` from its ``.srv`` text: its
    request, response and event messages, and the service itself, whose
    RIHS01 hash is that of a struct of the three (REP 2011)."""
    request, response = text.split("\n---\n")
    name_type = lambda suffix: (Nodetype.NAME, f"{name}{suffix}")  # noqa: E731
    at_most_one = lambda suffix: (Nodetype.SEQUENCE, (name_type(suffix), 1))  # noqa: E731
    store.register(
        {
            f"{name}_Request": _fields(request),
            f"{name}_Response": _fields(response),
            f"{name}_Event": (
                [],
                [
                    ("info", (Nodetype.NAME, "service_msgs/msg/ServiceEventInfo")),
                    ("request", at_most_one("_Request")),
                    ("response", at_most_one("_Response")),
                ],
            ),
            name: (
                [],
                [
                    ("request_message", name_type("_Request")),
                    ("response_message", name_type("_Response")),
                    ("event_message", name_type("_Event")),
                ],
            ),
        }
    )


def typestore():
    """ROS 2 Jazzy's standard types, audio_common's, and pwf_msgs."""
    store = get_typestore(Stores.ROS2_JAZZY)
    # rosidl turns a .msg's `char` into uint8, and the type hashes of every
    # service (through its event message) are computed on that form.
    constants, fields = store.fielddefs["service_msgs/msg/ServiceEventInfo"]
    store.fielddefs["service_msgs/msg/ServiceEventInfo"] = (
        constants,
        [
            (n, (Nodetype.ARRAY, ((Nodetype.BASE, ("uint8", 0)), 16))) if n == "client_gid" else (n, d)
            for n, d in fields
        ],
    )
    types = {}
    for name, text in AUDIO_COMMON.items():
        types.update(get_types_from_msg(text, name))
    for path in sorted((PWF_MSGS / "msg").glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"pwf_msgs/msg/{path.stem}"))
    store.register(types)
    for path in sorted((PWF_MSGS / "srv").glob("*.srv")):
        _register_service(store, f"pwf_msgs/srv/{path.stem}", path.read_text())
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

    def service(self, name: str, srv_type: str, handler) -> "Service":
        """A server of service ``name`` of type ``srv_type``: ``handler``
        takes each request (a rosbags message) and returns the response."""
        return Service(self, name, srv_type, handler, qos_chunk())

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


class Service:
    """Answers the calls of a service as rmw_zenoh's server does: a complete
    queryable on the service's key, the request and response as CDR, and on
    each reply the call's sequence number and the client's GID, from the
    call's attachment. Calls are answered in order, on a thread of its own,
    so that a handler may wait (a cancel answers once the arm is at rest)."""

    def __init__(self, node: Node, name: str, srv_type: str, handler, qos: str):
        self.node = node
        self.srv_type = srv_type
        self.key = node.key(name, srv_type)
        node.entity_token("SS", name, srv_type, qos)
        self._handler = handler
        self._queryable = node.session.declare_queryable(self.key, complete=True)
        self._thread = threading.Thread(target=self._serve, name=f"service {name}", daemon=True)
        self._thread.start()

    def _serve(self):
        store = self.node.store
        for query in self._queryable:
            try:
                request = store.deserialize_cdr(bytes(query.payload), f"{self.srv_type}_Request")
            except Exception as e:  # noqa: BLE001 - the caller is told
                query.reply_err(f"not a {self.srv_type} request: {e}")
                continue
            response = self._handler(request)
            payload = bytes(store.serialize_cdr(response, f"{self.srv_type}_Response"))
            attachment = None
            if query.attachment is not None:
                sequence, _, gid = z_deserialize(tuple[Int64, Int64, bytes], query.attachment)
                attachment = z_serialize((Int64(sequence), Int64(time.time_ns()), gid))
            query.reply(self.key, payload, attachment=attachment)
