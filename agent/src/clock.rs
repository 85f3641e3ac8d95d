//! Clock offsets between machines: every agent answers `@time`, and whoever
//! needs to align streams measures it with NTP-style exchanges.
//!
//! Agents on different machines stamp capture times with clocks that
//! disagree by milliseconds (or, misconfigured, by seconds). The asker sends
//! a query at `t1` on its clock; the agent notes its arrival `t2` and the
//! reply's departure `t3` on its own clock; the reply comes back at `t4`.
//! Assuming the two legs take equally long, the agent's clock is ahead by
//! `((t2 − t1) + (t3 − t4)) / 2`, exact to within half the round trip
//! `(t4 − t1) − (t3 − t2)`. Of several exchanges the one with the shortest
//! round trip wins: it is the one least delayed by queues.
//!
//! [`keep_measuring`] is what the recorder runs: every agent of the rig,
//! measured on arrival and then every [`MEASURE_EVERY`], published as
//! `pwf.ClockOffset/1` samples so that the recording carries them.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use pwf_protocol::codec;
use pwf_protocol::keys::{AgentName, ControlKey, RigName};
use pwf_protocol::messages::{ClockOffset, ClockReading};
use pwf_protocol::time::now_ns;
use zenoh::Session;

use crate::ask::{ask, live_agents};
use crate::error::{Error, Result};
use crate::runtime::{encoding_of, Stream};

/// How often each agent's offset is measured again.
pub const MEASURE_EVERY: Duration = Duration::from_secs(2);
/// Exchanges per measurement; the shortest round trip is kept.
pub const EXCHANGES: u32 = 8;
/// How long one exchange may take before the agent counts as not answering.
const EXCHANGE_TIMEOUT: Duration = Duration::from_secs(2);
/// How often the rig is checked for agents that joined.
const ROSTER_EVERY: Duration = Duration::from_millis(500);

/// One exchange's four timestamps, reduced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exchange {
    /// Agent clock minus asker clock, ns.
    pub offset_ns: i64,
    /// Time on the wire both ways, excluding the agent's own delay, ns.
    pub rtt_ns: i64,
}

impl Exchange {
    /// The NTP estimate from send `t1` and receive `t4` (asker's clock)
    /// and the agent's arrival `t2` and departure `t3` (its clock).
    /// Computed in 128 bits and saturated, so that a nonsensical answer
    /// gives a nonsensical (and visible) offset, not an overflow.
    pub fn new(t1: i64, t2: i64, t3: i64, t4: i64) -> Self {
        let [t1, t2, t3, t4] = [t1, t2, t3, t4].map(i128::from);
        let saturate = |v: i128| v.clamp(i64::MIN.into(), i64::MAX.into()) as i64;
        Self {
            offset_ns: saturate(((t2 - t1) + (t3 - t4)) / 2),
            rtt_ns: saturate((t4 - t1) - (t3 - t2)),
        }
    }
}

/// Declares the agent's `@time` queryable, answering on a clock `skew_ns`
/// ahead of the system clock (0 except in tests of this very measurement).
pub async fn serve(session: &Session, key: String, skew_ns: i64) -> Result<()> {
    let reply_key = key.clone();
    session
        .declare_queryable(&key)
        .callback(move |query| {
            let received_ns = now_ns() + skew_ns;
            let key = reply_key.clone();
            let Ok(runtime) = tokio::runtime::Handle::try_current() else {
                tracing::warn!("no runtime to answer {key} on");
                return;
            };
            runtime.spawn(async move {
                let reading = ClockReading {
                    received_ns,
                    sent_ns: now_ns() + skew_ns,
                };
                let reply = query
                    .reply(key, codec::encode(&reading))
                    .encoding(encoding_of::<ClockReading>());
                if let Err(e) = reply.await {
                    tracing::warn!("answering @time failed: {e}");
                }
            });
        })
        .background()
        .await
        .map_err(Error::zenoh(format!("declaring {key}")))
}

/// Measures `agent`'s clock against this process's by `exchanges` NTP
/// exchanges over its `@time`, keeping the shortest round trip.
pub async fn measure(
    session: &Session,
    rig: &RigName,
    agent: &AgentName,
    exchanges: u32,
) -> Result<ClockOffset> {
    if exchanges == 0 {
        return Err(Error::Options(
            "a clock measurement needs at least one exchange".into(),
        ));
    }
    let key = ControlKey::Time.key(rig, agent);
    let mut best: Option<Exchange> = None;
    for _ in 0..exchanges {
        let t1 = now_ns();
        let sample = ask(session, agent, &key, None, EXCHANGE_TIMEOUT).await?;
        let t4 = now_ns();
        let reading: ClockReading = codec::decode_message(&sample.payload().to_bytes())?;
        let exchange = Exchange::new(t1, reading.received_ns, reading.sent_ns, t4);
        if best.is_none_or(|b| exchange.rtt_ns < b.rtt_ns) {
            best = Some(exchange);
        }
    }
    let best = best.expect("at least one exchange was made");
    Ok(ClockOffset {
        agent: agent.to_string(),
        offset_ns: best.offset_ns,
        rtt_ns: best.rtt_ns,
        exchanges,
    })
}

/// Measures every agent of `rig` but `own` when it joins and every
/// [`MEASURE_EVERY`] after, publishing each result on `offsets`. Runs until
/// dropped (the recorder aborts it at shutdown). An agent that does not
/// answer is logged and tried again at the next round.
pub async fn keep_measuring(
    session: Session,
    rig: RigName,
    own: AgentName,
    offsets: Stream<ClockOffset>,
) {
    let mut last: BTreeMap<String, Instant> = BTreeMap::new();
    loop {
        match live_agents(&session, &rig).await {
            Ok(alive) => {
                last.retain(|name, _| alive.contains(name));
                for name in alive {
                    let due = last.get(&name).is_none_or(|t| t.elapsed() >= MEASURE_EVERY);
                    if name == own.as_str() || !due {
                        continue;
                    }
                    last.insert(name.clone(), Instant::now());
                    if let Err(e) = measure_and_publish(&session, &rig, &name, &offsets).await {
                        tracing::warn!("clock of {name}: {e}");
                    }
                }
            }
            Err(e) => tracing::warn!("listing the rig's agents: {e}"),
        }
        tokio::time::sleep(ROSTER_EVERY).await;
    }
}

async fn measure_and_publish(
    session: &Session,
    rig: &RigName,
    name: &str,
    offsets: &Stream<ClockOffset>,
) -> Result<()> {
    let agent = AgentName::lookup(name)?;
    let offset = measure(session, rig, &agent, EXCHANGES).await?;
    offsets.publish(now_ns(), &offset).await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symmetric_legs_give_the_exact_offset() {
        // The agent is 250 ms ahead; each leg takes 100 µs; it holds the
        // query 30 µs before answering.
        let ahead = 250_000_000;
        let t1 = 1_000_000_000;
        let t2 = t1 + 100_000 + ahead;
        let t3 = t2 + 30_000;
        let t4 = t3 - ahead + 100_000;
        assert_eq!(
            Exchange::new(t1, t2, t3, t4),
            Exchange {
                offset_ns: ahead,
                rtt_ns: 200_000
            }
        );
    }

    #[test]
    fn asymmetric_legs_err_by_at_most_half_the_round_trip() {
        let t1 = 0;
        let t2 = 900_000 - 5_000_000; // outbound 900 µs, agent 5 ms behind
        let t3 = t2;
        let t4 = t3 + 5_000_000 + 100_000; // return 100 µs
        let exchange = Exchange::new(t1, t2, t3, t4);
        assert_eq!(exchange.rtt_ns, 1_000_000);
        assert!((exchange.offset_ns + 5_000_000).abs() <= exchange.rtt_ns / 2);
    }
}
