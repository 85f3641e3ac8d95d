//! A ROS 2 service client on Zenoh, as rmw_zenoh's: a call is a query on
//! the service's key with the request's CDR, to the complete queryable that
//! is the server; it carries rmw_zenoh's attachment (sequence number, time,
//! the client's GID), which the server's reply echoes. On the ros2dds
//! bridge the key is the service's name, with no attachment.

use std::time::Duration;

use pwf_ros2::pwf_msgs::RosService;
use pwf_ros2::{cdr, Attachment, Endianness, Gid, KeyFormat, RosMessage};
use zenoh::query::{ConsolidationMode, QueryTarget};

/// A client of one service of type `S`.
pub struct ServiceClient<S: RosService> {
    session: zenoh::Session,
    name: String,
    key: String,
    /// The client's GID on rmw_zenoh: its graph token's.
    gid: Option<Gid>,
    sequence: i64,
    _type: std::marker::PhantomData<fn() -> S>,
}

impl<S: RosService> ServiceClient<S> {
    /// A client of service `name` (fully qualified) in `format`; `gid` is
    /// its graph token's on rmw_zenoh.
    pub fn new(session: &zenoh::Session, format: KeyFormat, name: &str, gid: Option<Gid>) -> Self {
        Self {
            session: session.clone(),
            name: name.to_owned(),
            key: format.topic_key(name, S::TYPE, S::HASH),
            gid,
            sequence: 0,
            _type: std::marker::PhantomData,
        }
    }

    /// The service's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Calls the service once; the error says why there is no response.
    pub async fn call(
        &mut self,
        request: &S::Request,
        within: Duration,
    ) -> Result<S::Response, String> {
        self.sequence += 1;
        let mut get = self
            .session
            .get(&self.key)
            .payload(cdr::encode(request, Endianness::Little))
            .target(QueryTarget::AllComplete)
            .consolidation(ConsolidationMode::None)
            .timeout(within);
        if let Some(gid) = self.gid {
            get = get.attachment(
                Attachment {
                    sequence: self.sequence,
                    source_ns: pwf_protocol::time::now_ns(),
                    gid,
                }
                .to_bytes(),
            );
        }
        let replies = get
            .await
            .map_err(|e| format!("calling {}: {e}", self.name))?;
        let reply = replies.recv_async().await.map_err(|_| {
            format!(
                "the robot's service {} did not answer within {} ms: is its robot side up?",
                self.name,
                within.as_millis()
            )
        })?;
        match reply.result() {
            Ok(sample) => cdr::decode(&sample.payload().to_bytes(), S::Response::TYPE)
                .map_err(|e| format!("{} answered what is not a response: {e}", self.name)),
            Err(error) => Err(format!(
                "{} answered with an error: {}",
                self.name,
                String::from_utf8_lossy(&error.payload().to_bytes())
            )),
        }
    }
}
