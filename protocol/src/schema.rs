//! JSON Schemas of every sample type, as the recorder stores them in MCAP
//! (schema encoding `jsonschema`), so a file explains its own CBOR.

use crate::messages::{
    AgentInfo, ArmState, AudioChunk, ClockOffset, Embedding, Event, Image, Message, SimTick,
    TrialFeatures, TrialPredictions,
};
use crate::Sample;

/// The MCAP schema encoding of the documents returned here.
pub const ENCODING: &str = "jsonschema";

/// The JSON Schema of `Sample<T>`, pretty-printed.
pub fn json_schema<T: Message>() -> String {
    let schema = schemars::schema_for!(Sample<T>);
    serde_json::to_string_pretty(&schema).expect("a schema serialises")
}

/// The JSON Schema of the sample type a schema name refers to, if known.
pub fn json_schema_by_name(schema_name: &str) -> Option<String> {
    let (type_name, _) = crate::codec::parse_schema_name(schema_name).ok()?;
    all()
        .into_iter()
        .find(|(name, _)| {
            crate::codec::parse_schema_name(name).ok().map(|p| p.0) == Some(type_name)
        })
        .map(|(_, schema)| schema)
}

/// Every data type's schema name and JSON Schema.
pub fn all() -> Vec<(String, String)> {
    fn entry<T: Message>() -> (String, String) {
        (T::wire_schema(), json_schema::<T>())
    }
    vec![
        entry::<ArmState>(),
        entry::<Image>(),
        entry::<AudioChunk>(),
        entry::<Event>(),
        entry::<AgentInfo>(),
        entry::<SimTick>(),
        entry::<TrialFeatures>(),
        entry::<Embedding>(),
        entry::<TrialPredictions>(),
        entry::<ClockOffset>(),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_schema_is_json_describing_the_envelope() {
        for (name, text) in all() {
            let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
            let props = &doc["properties"];
            for field in ["seq", "t_ns", "body"] {
                assert!(props.get(field).is_some(), "{name} lacks {field}");
            }
        }
        let image = json_schema::<Image>();
        assert!(image.contains("\"data\""));
        assert_eq!(
            json_schema_by_name("pwf.Image/1").as_deref(),
            Some(image.as_str())
        );
    }
}
