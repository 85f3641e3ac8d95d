//! Which streams the features come from, and how a key maps to one.
//!
//! The live analyzer subscribes to exactly these keys, and `pwf features`
//! picks exactly these channels out of a recording, so both feed the
//! [`crate::trial::Collector`] the same samples.

use anyhow::Result;
use pwf_protocol::keys::{AgentName, StreamKey};
use pwf_protocol::messages::TrialKind;

/// Options naming the arm and microphones, shared by the live analyzer and
/// `pwf features`.
#[derive(Debug, Clone, clap::Args)]
pub struct SourceArgs {
    /// The arm agent whose state gives `P`.
    #[arg(long, default_value = "arm")]
    pub arm: String,
    /// Microphone agents whose audio gives `A_play`, comma-separated, in
    /// the order of the `A_play` vector.
    #[arg(long, default_value = "mic-board,mic-hand")]
    pub mics: String,
    /// Microphone agents whose audio over a cut gives `A_cut`,
    /// comma-separated, in the order of the `A_cut` vector. A rig that
    /// does not cut has none of them, and its trials simply have no `A_cut`.
    #[arg(long, default_value = "mic-board,mic-knife,mic-tongs")]
    pub cut_mics: String,
}

/// What a sample feeds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// The conductor's events.
    Events,
    /// The arm's state.
    Arm,
    /// One microphone's audio.
    Mic(String),
}

/// The validated sources.
#[derive(Debug, Clone)]
pub struct Sources {
    /// The arm agent.
    pub arm: AgentName,
    /// Microphone agents, in `A_play` order.
    pub mics: Vec<String>,
    /// Microphone agents, in `A_cut` order.
    pub cut_mics: Vec<String>,
}

/// Agent names from a comma-separated list (a command-line option), validated.
pub fn agent_list(list: &str) -> Result<Vec<String>> {
    list.split(',')
        .filter(|m| !m.trim().is_empty())
        .map(|m| Ok(AgentName::new(m.trim())?.to_string()))
        .collect()
}

impl SourceArgs {
    /// Validates the names.
    pub fn sources(&self) -> Result<Sources> {
        Ok(Sources {
            arm: AgentName::new(&self.arm)?,
            mics: agent_list(&self.mics)?,
            cut_mics: agent_list(&self.cut_mics)?,
        })
    }
}

impl Sources {
    /// Every microphone, playing and cutting, each once.
    pub fn all_mics(&self) -> Vec<String> {
        let mut all = self.mics.clone();
        for mic in &self.cut_mics {
            if !all.contains(mic) {
                all.push(mic.clone());
            }
        }
        all
    }

    /// The microphones whose audio a trial of `kind` is summarised from.
    pub fn mics_of(&self, kind: TrialKind) -> &[String] {
        match kind {
            TrialKind::Play => &self.mics,
            TrialKind::Cut => &self.cut_mics,
        }
    }

    /// The keys to subscribe to on `rig`, with what each feeds.
    pub fn keys(&self, rig: &pwf_protocol::keys::RigName) -> Vec<(String, Source)> {
        let mut keys = vec![
            (rig.events_key(), Source::Events),
            (format!("pwf/{rig}/{}/state", self.arm), Source::Arm),
        ];
        keys.extend(
            self.all_mics()
                .into_iter()
                .map(|m| (format!("pwf/{rig}/{m}/audio"), Source::Mic(m))),
        );
        keys
    }

    /// What the sample on `key` feeds, on any rig; `None` for other keys.
    pub fn route(&self, key: &str) -> Option<Source> {
        let key = StreamKey::parse(key).ok()?;
        match (key.agent.as_str(), key.stream.as_str()) {
            ("", "events") => Some(Source::Events),
            (agent, "state") if agent == self.arm.as_str() => Some(Source::Arm),
            (agent, "audio") if self.mics.iter().chain(&self.cut_mics).any(|m| m == agent) => {
                Some(Source::Mic(agent.to_owned()))
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_route_back_to_their_sources() {
        let sources = SourceArgs {
            arm: "arm".into(),
            mics: "mic-board, mic-hand".into(),
            cut_mics: "mic-board,mic-knife".into(),
        }
        .sources()
        .unwrap();
        let rig = pwf_protocol::keys::RigName::new("lab1").unwrap();
        for (key, source) in sources.keys(&rig) {
            assert_eq!(sources.route(&key), Some(source), "{key}");
        }
        assert_eq!(sources.keys(&rig).len(), 5, "mic-board once");
        assert_eq!(
            sources.route("pwf/lab1/mic-knife/audio"),
            Some(Source::Mic("mic-knife".into()))
        );
        assert_eq!(sources.route("pwf/lab1/cam-side/color"), None);
        assert_eq!(sources.route("pwf/lab1/mic-other/audio"), None);
        assert!(SourceArgs {
            arm: "Arm!".into(),
            mics: String::new(),
            cut_mics: String::new(),
        }
        .sources()
        .is_err());
    }
}
