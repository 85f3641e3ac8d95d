import json

import cbor2
import pytest

import pwf
from pwf.envelope import (
    check_agent_name,
    encoding_of,
    liveliness_key,
    sample_json_schema,
    schema_of_encoding,
    stream_key,
)


def test_a_sample_survives_the_envelope_with_its_bytes():
    data = pwf.encode_sample(7, -3, {"data": b"\x00\x01", "x": [1.5]})
    assert pwf.decode_sample(data) == pwf.Sample(7, -3, {"data": b"\x00\x01", "x": [1.5]})
    # The same CBOR map pwf's Rust side writes: field names, bytes as bytes.
    assert cbor2.loads(data) == {"seq": 7, "t_ns": -3, "body": {"data": b"\x00\x01", "x": [1.5]}}


@pytest.mark.parametrize(
    "data, why",
    [
        (b"\xff\xff", "not CBOR"),
        (cbor2.dumps([1, 2]), "a CBOR map with seq, t_ns and body is expected"),
        (cbor2.dumps({"seq": -1, "t_ns": 0, "body": None}), "must be integers"),
    ],
)
def test_bytes_that_are_no_sample_are_refused_with_one_line(data, why):
    with pytest.raises(pwf.PwfError, match=why) as refused:
        pwf.decode_sample(data)
    assert "\n" not in str(refused.value)


def test_encodings_carry_the_schema_name():
    assert encoding_of("pwf.Wrench/1") == "application/cbor;pwf.Wrench/1"
    assert schema_of_encoding("application/cbor;pwf.Wrench/1") == "pwf.Wrench/1"
    with pytest.raises(pwf.PwfError, match="is not application/cbor;"):
        schema_of_encoding("application/json")
    with pytest.raises(pwf.PwfError, match="not a pwf schema name"):
        pwf.schema_name("Wrench", -1)


def test_keys_are_validated_as_pwf_validates_them():
    assert stream_key("lab1", "ft", "wrench") == "pwf/lab1/ft/wrench"
    assert liveliness_key("lab1", "ft") == "pwf/lab1/@live/ft"
    with pytest.raises(pwf.PwfError, match="invalid agent name 'FT'"):
        stream_key("lab1", "FT", "wrench")
    with pytest.raises(pwf.PwfError, match="reserved"):
        check_agent_name("events")


def test_a_sample_schema_wraps_the_body_schema_in_the_envelope():
    body = {"type": "object", "properties": {"force_n": {"type": "array"}}}
    schema = json.loads(sample_json_schema("pwf.Wrench/1", body))
    assert schema["required"] == ["seq", "t_ns", "body"]
    assert schema["properties"]["body"] == body
    assert schema["title"] == "Sample<Wrench>"
