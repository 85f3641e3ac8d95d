"""pwf's sample envelope and key space, as Python values.

Every pwf payload is CBOR. A sample is the map ``{seq, t_ns, body}``: ``seq``
counts from 0 without gaps per stream, ``t_ns`` is the capture time in ns
since the UNIX epoch on the publisher's clock, and ``body`` is the message.
The Zenoh encoding names the type: ``application/cbor;pwf.<Type>/<major>``,
which is also the MCAP schema name in recordings. The Rust side of the same
rules lives in ``protocol/src/codec.rs`` and ``protocol/src/keys.rs``.
"""

from __future__ import annotations

import json
import re
from typing import Any, NamedTuple

import cbor2

#: The Zenoh encoding of every pwf payload; the schema name is its suffix.
ENCODING = "application/cbor"

#: Root chunk of every pwf key.
ROOT = "pwf"

_SCHEMA_NAME = re.compile(r"^pwf\.([A-Za-z][A-Za-z0-9]*)/([0-9]+)$")
_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")


class PwfError(Exception):
    """What pwf's Python side raises for bad input: one clear line."""


class Sample(NamedTuple):
    """One sample: its stream's sequence number, capture time and body."""

    seq: int
    t_ns: int
    body: Any


def schema_name(type_name: str, major: int) -> str:
    """``pwf.<Type>/<major>``: the schema a type's samples carry."""
    name = f"pwf.{type_name}/{major}"
    parse_schema_name(name)
    return name


def parse_schema_name(schema: str) -> tuple[str, int]:
    """Splits ``pwf.<Type>/<major>`` into the type and its major version."""
    match = _SCHEMA_NAME.match(schema)
    if not match:
        raise PwfError(f"{schema!r} is not a pwf schema name (pwf.<Type>/<major>)")
    return match.group(1), int(match.group(2))


def encoding_of(schema: str) -> str:
    """The Zenoh encoding of samples of ``schema``."""
    parse_schema_name(schema)
    return f"{ENCODING};{schema}"


def schema_of_encoding(encoding: str) -> str:
    """The schema name inside a Zenoh encoding ``application/cbor;pwf.<T>/<m>``."""
    prefix = ENCODING + ";"
    if not encoding.startswith(prefix):
        raise PwfError(f"encoding {encoding!r} is not {prefix}pwf.<Type>/<major>")
    schema = encoding[len(prefix):]
    parse_schema_name(schema)
    return schema


def encode_sample(seq: int, t_ns: int, body: Any) -> bytes:
    """A sample's CBOR bytes. Bytes in ``body`` become CBOR byte strings."""
    return cbor2.dumps({"seq": seq, "t_ns": t_ns, "body": body})


def decode_sample(data: bytes) -> Sample:
    """Decodes a sample of any type; raises :class:`PwfError` if the bytes
    are not pwf's envelope."""
    try:
        value = cbor2.loads(data)
    except Exception as e:  # cbor2 raises several types for bad input
        raise PwfError(f"not CBOR: {e}") from None
    if not isinstance(value, dict) or not {"seq", "t_ns", "body"} <= value.keys():
        raise PwfError("not a pwf sample: a CBOR map with seq, t_ns and body is expected")
    seq, t_ns = value["seq"], value["t_ns"]
    if not isinstance(seq, int) or seq < 0 or not isinstance(t_ns, int):
        raise PwfError(f"not a pwf sample: seq {seq!r} and t_ns {t_ns!r} must be integers")
    return Sample(seq, t_ns, value["body"])


def sample_json_schema(schema: str, body_schema: dict | None) -> str:
    """The JSON Schema of a whole sample (envelope and body) whose body is
    described by ``body_schema``: what a manifest gives for a type pwf does
    not know, and what the recorder writes into the MCAP file."""
    type_name, _ = parse_schema_name(schema)
    body = body_schema if body_schema is not None else {}
    return json.dumps(
        {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": f"Sample<{type_name}>",
            "type": "object",
            "required": ["seq", "t_ns", "body"],
            "properties": {
                "seq": {"type": "integer", "minimum": 0, "description": "Per-stream sequence number."},
                "t_ns": {"type": "integer", "description": "Capture time, ns since the UNIX epoch."},
                "body": body,
            },
        },
        indent=2,
    )


def check_name(what: str, name: str) -> str:
    """Validates a rig, agent or stream name (one key chunk), so that a typo
    fails at start-up instead of publishing where nobody listens."""
    if not _NAME.match(name):
        raise PwfError(
            f"invalid {what} name {name!r}: 1 to 64 of lowercase letters, digits, "
            "'-' and '_', starting with a letter or digit"
        )
    return name


#: Agent names that would collide with rig-level keys.
RESERVED_AGENT_NAMES = ("events", "clock", "analyzer")


def check_agent_name(name: str) -> str:
    """Validates an agent's name: a key chunk not taken by the rig itself."""
    check_name("agent", name)
    if name in RESERVED_AGENT_NAMES:
        raise PwfError(f"invalid agent name {name!r}: it is reserved for the rig's own keys")
    return name


def stream_key(rig: str, agent: str, stream: str) -> str:
    """``pwf/<rig>/<agent>/<stream>``, where a stream's samples are published."""
    return f"{ROOT}/{check_name('rig', rig)}/{check_name('agent', agent)}/{check_name('stream', stream)}"


def control_key(rig: str, agent: str, control: str) -> str:
    """``pwf/<rig>/<agent>/@<control>``: ``info``, ``cmd``, ``time`` or ``tick``."""
    return f"{ROOT}/{rig}/{agent}/@{control}"


def liveliness_key(rig: str, agent: str) -> str:
    """``pwf/<rig>/@live/<agent>``: the token an agent holds while it serves."""
    return f"{ROOT}/{rig}/@live/{agent}"


def agent_of_key(key: str) -> str | None:
    """The agent chunk of ``pwf/<rig>/<agent>/…``, if the key has one."""
    chunks = key.split("/")
    return chunks[2] if len(chunks) >= 4 and chunks[0] == ROOT else None
