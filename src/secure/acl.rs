//! The router's `access_control` for a secured rig, generated from the rig
//! file so that rules and identities cannot drift apart.
//!
//! Each identity is one certificate common name and the same user name; the
//! router's subject for it requires both. Everything is denied unless a
//! rule allows it. The rules bound what each identity may *inject* into the
//! router (ingress): an agent publishes, serves and announces only under its
//! own name; the conductor also publishes the rig's events and clock and
//! may query `@cmd` and `@tick`; the recorder and analyzer may subscribe to
//! everything; a viewer may only read. What the router sends out (egress)
//! is granted broadly, since it can only carry what some identity was
//! allowed to inject to someone allowed to ask for it. Zenoh 1.x needs that:
//! a publisher only sends once the router has told it of a matching
//! subscriber, and that message is egress.
//!
//! zenoh-ext's advanced publishers and subscribers use keys under `@adv`
//! (history caches, heartbeats, publisher and subscriber detection), which
//! `**` does not match: each rule names them.

use pwf_protocol::keys::RigName;
use serde_json::{json, Value};

/// What an identity of the rig is allowed to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// An arm, camera or microphone: publishes and serves under its name.
    Sensor,
    /// Publishes under its name and subscribes to everything.
    Recorder,
    /// Publishes under `analyzer/` and subscribes to everything.
    Analyzer,
    /// Publishes events and the rig clock, commands agents and ticks them.
    Conductor,
    /// Reads: subscribes, lists agents, reads clocks; injects nothing.
    Viewer,
}

/// One identity: a certificate's common name and its user name.
#[derive(Debug, Clone)]
pub struct Identity {
    /// The name, the agent's own for agents.
    pub name: String,
    /// What it may do.
    pub role: Role,
}

/// Every message kind zenoh's ACL knows.
const ALL_MESSAGES: [&str; 9] = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
];

/// The control queryables every agent serves.
const CONTROLS: [&str; 4] = ["@info", "@cmd", "@tick", "@time"];

fn rule(id: &str, flow: &str, messages: &[&str], key_exprs: &[String]) -> Value {
    json!({
        "id": id,
        "permission": "allow",
        "flows": [flow],
        "messages": messages,
        "key_exprs": key_exprs,
    })
}

/// The data keys an identity publishes on (without their `@adv` keys).
fn data_keys(rig: &RigName, identity: &Identity) -> Vec<String> {
    match identity.role {
        Role::Conductor => vec![format!("pwf/{rig}/events"), format!("pwf/{rig}/clock")],
        Role::Viewer => Vec::new(),
        _ => vec![format!("pwf/{rig}/{}/**", identity.name)],
    }
}

/// The `@adv/pub` keys of a data key: its cache, heartbeats and tokens.
fn advanced_publisher_keys(data: &[String]) -> Vec<String> {
    data.iter()
        .map(|key| format!("{key}/@adv/pub/**"))
        .collect()
}

/// What `identity` may inject, as rules named after it.
fn own_rules(rig: &RigName, identity: &Identity) -> Vec<Value> {
    let name = &identity.name;
    let data = data_keys(rig, identity);
    if data.is_empty() {
        return Vec::new();
    }
    let adv = advanced_publisher_keys(&data);
    let controls: Vec<String> = CONTROLS
        .iter()
        .map(|c| format!("pwf/{rig}/{name}/{c}"))
        .collect();
    let publish: Vec<String> = data.iter().chain(&adv).cloned().collect();
    let serve: Vec<String> = controls.iter().chain(&adv).cloned().collect();
    let replies: Vec<String> = controls.iter().chain(&adv).chain(&data).cloned().collect();
    let mut live = vec![format!("pwf/{rig}/@live/{name}")];
    live.extend(adv.iter().cloned());
    vec![
        rule(
            &format!("{name}-publish"),
            "ingress",
            &["put", "delete"],
            &publish,
        ),
        rule(
            &format!("{name}-serve"),
            "ingress",
            &["declare_queryable"],
            &serve,
        ),
        // Cache replies carry the data key, control replies their own.
        rule(&format!("{name}-reply"), "ingress", &["reply"], &replies),
        rule(
            &format!("{name}-live"),
            "ingress",
            &["liveliness_token"],
            &live,
        ),
    ]
}

/// The `access_control` section of the secured router's config.
pub fn access_control(rig: &RigName, identities: &[Identity]) -> Value {
    let all = |suffix: &str| format!("pwf/{rig}/{suffix}");
    let mut rules = vec![
        rule(
            "egress",
            "egress",
            &ALL_MESSAGES,
            &[
                all("**"),
                all("**/@adv/**"),
                all("@live/*"),
                all("*/@info"),
                all("*/@cmd"),
                all("*/@tick"),
                all("*/@time"),
            ],
        ),
        rule(
            "ask",
            "ingress",
            &["query"],
            &[all("*/@info"), all("*/@time")],
        ),
        rule(
            "liveliness",
            "ingress",
            &["liveliness_query", "declare_liveliness_subscriber"],
            &[all("@live/*")],
        ),
        rule(
            "read",
            "ingress",
            &["declare_subscriber"],
            &[all("**"), all("**/@adv/pub/**")],
        ),
        rule("read-history", "ingress", &["query"], &[all("**/@adv/**")]),
        rule(
            "read-publishers",
            "ingress",
            &["declare_liveliness_subscriber"],
            &[all("**/@adv/pub/**")],
        ),
        rule(
            "read-announce",
            "ingress",
            &["liveliness_token"],
            &[all("**/@adv/sub/**")],
        ),
        rule(
            "command",
            "ingress",
            &["query"],
            &[all("*/@cmd"), all("*/@tick")],
        ),
        rule(
            "watch",
            "ingress",
            &["declare_subscriber"],
            &[all("events"), all("analyzer/**")],
        ),
    ];
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for identity in identities {
        let own = own_rules(rig, identity);
        let mut granted: Vec<String> = vec!["egress".into(), "ask".into(), "liveliness".into()];
        granted.extend(
            match identity.role {
                Role::Sensor => &[][..],
                Role::Recorder | Role::Analyzer => {
                    &["read", "read-history", "read-publishers", "read-announce"][..]
                }
                Role::Conductor => &["command", "watch"][..],
                Role::Viewer => &["read", "read-history", "read-publishers"][..],
            }
            .iter()
            .map(|s| (*s).to_owned()),
        );
        granted.extend(own.iter().map(|r| r["id"].as_str().expect("id").to_owned()));
        rules.extend(own);
        subjects.push(json!({
            "id": identity.name,
            "cert_common_names": [identity.name],
            "usernames": [identity.name],
        }));
        policies.push(json!({ "rules": granted, "subjects": [identity.name] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn acl() -> Value {
        let rig = RigName::new("lab1").unwrap();
        let identity = |name: &str, role| Identity {
            name: name.into(),
            role,
        };
        access_control(
            &rig,
            &[
                identity("arm", Role::Sensor),
                identity("conductor", Role::Conductor),
                identity("laptop", Role::Viewer),
            ],
        )
    }

    fn granted(acl: &Value, subject: &str) -> Vec<String> {
        let policy = acl["policies"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["subjects"][0] == subject)
            .unwrap();
        let ids: Vec<&str> = policy["rules"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r.as_str().unwrap())
            .collect();
        acl["rules"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| ids.contains(&r["id"].as_str().unwrap()) && r["flows"][0] == "ingress")
            .flat_map(|r| {
                let messages: Vec<String> = r["messages"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|m| m.as_str().unwrap().to_owned())
                    .collect();
                let keys: Vec<String> = r["key_exprs"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|k| k.as_str().unwrap().to_owned())
                    .collect();
                messages
                    .into_iter()
                    .flat_map(move |m| keys.clone().into_iter().map(move |k| format!("{m} {k}")))
            })
            .collect()
    }

    #[test]
    fn an_agent_injects_only_under_its_own_name() {
        let acl = acl();
        let arm = granted(&acl, "arm");
        assert!(arm.contains(&"put pwf/lab1/arm/**".to_owned()));
        assert!(arm.contains(&"liveliness_token pwf/lab1/@live/arm".to_owned()));
        assert!(arm.contains(&"declare_queryable pwf/lab1/arm/@cmd".to_owned()));
        for line in &arm {
            let injects = [
                "put",
                "delete",
                "declare_queryable",
                "reply",
                "liveliness_token",
            ]
            .iter()
            .any(|m| line.starts_with(&format!("{m} ")));
            if injects {
                let key = line.split_once(' ').unwrap().1;
                assert!(
                    key.starts_with("pwf/lab1/arm/") || key == "pwf/lab1/@live/arm",
                    "{line}"
                );
            }
        }
        assert!(!arm.iter().any(|l| l.starts_with("declare_subscriber ")));
    }

    #[test]
    fn a_viewer_reads_and_injects_nothing_and_only_the_conductor_commands() {
        let acl = acl();
        let viewer = granted(&acl, "laptop");
        assert!(viewer.contains(&"declare_subscriber pwf/lab1/**".to_owned()));
        for message in [
            "put ",
            "delete ",
            "declare_queryable ",
            "reply ",
            "liveliness_token ",
        ] {
            assert!(!viewer.iter().any(|l| l.starts_with(message)), "{message}");
        }
        let conductor = granted(&acl, "conductor");
        assert!(conductor.contains(&"query pwf/lab1/*/@cmd".to_owned()));
        assert!(conductor.contains(&"put pwf/lab1/events".to_owned()));
        for other in [&viewer, &granted(&acl, "arm")] {
            assert!(!other
                .iter()
                .any(|l| l.ends_with("/@cmd") && l.starts_with("query")));
        }
    }
}
