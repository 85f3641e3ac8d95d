//! Every message type survives encode → decode unchanged, binary fields go
//! on the wire as CBOR byte strings, and readers skip fields they do not know.

#[allow(dead_code)] // shared with decode_fuzz.rs, which mutates them
mod examples;

use pwf_protocol::codec::{self, AnySample};
use pwf_protocol::messages::*;
use pwf_protocol::Sample;

fn round_trip<T: Message + PartialEq + std::fmt::Debug + Clone>(sample: Sample<T>) {
    let bytes = codec::encode(&sample);
    let back: Sample<T> = codec::decode(&bytes).unwrap();
    assert_eq!(back, sample);
    let any = AnySample::decode(&T::wire_schema(), &bytes).unwrap();
    assert_eq!(any.seq(), sample.seq);
    assert_eq!(any.t_ns(), sample.t_ns);
}

#[test]
fn every_sample_type_round_trips() {
    round_trip(examples::arm_state());
    round_trip(examples::image());
    round_trip(examples::audio());
    round_trip(examples::event());
    round_trip(examples::agent_info());
    round_trip(examples::sim_tick());
    round_trip(examples::trial_features());
    round_trip(examples::embedding());
    round_trip(examples::trial_predictions());
    round_trip(examples::clock_offset());
}

#[test]
fn commands_and_replies_round_trip() {
    for command in examples::commands() {
        let back: Command = codec::decode_message(&codec::encode(&command)).unwrap();
        assert_eq!(back, command);
    }
    let mut reply = CommandReply::done(99);
    reply.counts.insert("pwf/lab1/arm/state".into(), 1000);
    let back: CommandReply = codec::decode_message(&codec::encode(&reply)).unwrap();
    assert_eq!(back, reply);
}

#[test]
fn binary_fields_are_cbor_byte_strings() {
    let sample = examples::image();
    let value: ciborium::Value = ciborium::from_reader(&codec::encode(&sample)[..]).unwrap();
    let body = value
        .as_map()
        .unwrap()
        .iter()
        .find(|(k, _)| k.as_text() == Some("body"));
    let body = body.unwrap().1.as_map().unwrap();
    let data = body
        .iter()
        .find(|(k, _)| k.as_text() == Some("data"))
        .unwrap();
    assert_eq!(data.1.as_bytes(), Some(&sample.body.data));
}

#[test]
fn unknown_fields_are_ignored_by_readers() {
    let sample = examples::event();
    let mut value: ciborium::Value = ciborium::from_reader(&codec::encode(&sample)[..]).unwrap();
    value.as_map_mut().unwrap().push((
        "added_in_a_later_minor".into(),
        ciborium::Value::Integer(1.into()),
    ));
    let mut bytes = Vec::new();
    ciborium::into_writer(&value, &mut bytes).unwrap();
    let back: Sample<Event> = codec::decode(&bytes).unwrap();
    assert_eq!(back, sample);
}

#[test]
fn decoding_as_the_wrong_type_is_an_error_not_garbage() {
    let bytes = codec::encode(&examples::arm_state());
    let err = codec::decode::<Image>(&bytes).unwrap_err().to_string();
    assert!(err.starts_with("cannot decode Image sample"), "{err}");
}
