//! Which topics `pwf record` writes and `pwf play` publishes: globs that
//! select and globs that exclude, as `ros2 bag record` users expect.
//!
//! A topic is a whole key, `pwf/<rig>/<agent>/<stream>`. Globs are
//! [globset]'s, where `*` matches within a key and across its `/`, so
//! `pwf/*/cam-side/**` and `*/audio` both do what they look like. A topic is
//! taken when some `--topics` glob matches it (or none was given) and no
//! `--exclude` glob does.

use anyhow::{Context, Result};
use globset::{Glob, GlobSet, GlobSetBuilder};

/// The topic options of `pwf record` and `pwf play`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct TopicArgs {
    /// Only topics matching this glob, e.g. `pwf/*/arm/**` (repeatable;
    /// default: every topic).
    #[arg(long = "topics", value_name = "GLOB")]
    pub topics: Vec<String>,
    /// Leave out topics matching this glob, e.g. `pwf/*/cam-side/**`
    /// (repeatable).
    #[arg(long = "exclude", value_name = "GLOB")]
    pub exclude: Vec<String>,
}

/// The compiled globs of [`TopicArgs`].
#[derive(Debug, Clone)]
pub struct TopicFilter {
    select: Option<GlobSet>,
    exclude: Option<GlobSet>,
}

impl TopicArgs {
    /// Compiles the globs; a bad one is an error that names it.
    pub fn filter(&self) -> Result<TopicFilter> {
        Ok(TopicFilter {
            select: glob_set("--topics", &self.topics)?,
            exclude: glob_set("--exclude", &self.exclude)?,
        })
    }

    /// The globs as recording metadata: `topics` and `exclude`, each a
    /// JSON list (`topics` is `["**"]` when every topic was taken).
    pub fn metadata(&self) -> [(String, String); 2] {
        let list = |globs: &[String]| serde_json::to_string(globs).expect("strings serialise");
        let topics = if self.topics.is_empty() {
            vec!["**".to_owned()]
        } else {
            self.topics.clone()
        };
        [
            ("topics".to_owned(), list(&topics)),
            ("exclude".to_owned(), list(&self.exclude)),
        ]
    }
}

fn glob_set(flag: &str, globs: &[String]) -> Result<Option<GlobSet>> {
    if globs.is_empty() {
        return Ok(None);
    }
    let mut set = GlobSetBuilder::new();
    for glob in globs {
        set.add(Glob::new(glob).with_context(|| format!("{flag} {glob:?} is not a glob"))?);
    }
    Ok(Some(set.build()?))
}

impl TopicFilter {
    /// Whether `topic` is taken.
    pub fn takes(&self, topic: &str) -> bool {
        self.select.as_ref().is_none_or(|s| s.is_match(topic))
            && !self.exclude.as_ref().is_some_and(|s| s.is_match(topic))
    }

    /// Whether every topic is taken, so that nothing need be checked.
    pub fn takes_all(&self) -> bool {
        self.select.is_none() && self.exclude.is_none()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(topics: &[&str], exclude: &[&str]) -> TopicArgs {
        TopicArgs {
            topics: topics.iter().map(|g| g.to_string()).collect(),
            exclude: exclude.iter().map(|g| g.to_string()).collect(),
        }
    }

    #[test]
    fn selected_topics_are_taken_unless_excluded() {
        let all = args(&[], &[]).filter().unwrap();
        assert!(all.takes_all() && all.takes("pwf/lab1/arm/state"));

        let some = args(&["pwf/*/arm/**", "*/audio"], &["pwf/lab1/mic-knife/**"])
            .filter()
            .unwrap();
        assert!(!some.takes_all());
        assert!(some.takes("pwf/lab1/arm/state"));
        assert!(some.takes("pwf/lab2/mic-board/audio"));
        assert!(!some.takes("pwf/lab1/mic-knife/audio"), "excluded");
        assert!(!some.takes("pwf/lab1/cam-side/color"), "not selected");

        let but_side = args(&[], &["pwf/*/cam-side/**"]).filter().unwrap();
        assert!(but_side.takes("pwf/lab1/events"));
        assert!(!but_side.takes("pwf/lab1/cam-side/color"));
    }

    #[test]
    fn a_bad_glob_is_named_and_the_choice_is_metadata() {
        let err = args(&[], &["pwf/[lab"]).filter().unwrap_err().to_string();
        assert_eq!(err, "--exclude \"pwf/[lab\" is not a glob");
        assert_eq!(
            args(&[], &["*/audio"]).metadata(),
            [
                ("topics".to_owned(), r#"["**"]"#.to_owned()),
                ("exclude".to_owned(), r#"["*/audio"]"#.to_owned())
            ]
        );
    }
}
