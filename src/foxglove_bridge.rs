//! `pwf foxglove`: the live rig in Foxglove.
//!
//! A Foxglove WebSocket server (the `foxglove` crate's) fed from the key
//! space: every sample Foxglove can show goes out, as it arrives, on its
//! view's channel, the same views the recorder writes
//! ([`pwf_recorder::foxglove`]), so a live rig and its recording look the
//! same. A channel is advertised when its first sample arrives. The bridge
//! is a viewer: it takes samples from a ring that drops the oldest when it
//! falls behind, so a slow Foxglove can never slow the rig.

use std::collections::HashMap;
use std::sync::Arc;

use anyhow::{anyhow, Result};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema};
use pwf_agent::connect::ConnectArgs;
use pwf_protocol::codec::{self, AnySample};
use pwf_recorder::foxglove::views;
use pwf_recorder::sink::VIEW_ENCODING;

/// Samples the bridge may fall behind by before it drops the oldest.
const RING: usize = 4096;

/// Options of `pwf foxglove`.
#[derive(Debug, clap::Args)]
pub struct FoxgloveArgs {
    /// Port of the WebSocket server (0: any free one).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// Address the server listens on; loopback unless you serve a network.
    #[arg(long, default_value = "127.0.0.1")]
    bind: String,
    /// Keys to show (default: all of the rig's data).
    #[arg(long)]
    keys: Option<String>,
    #[command(flatten)]
    connect: ConnectArgs,
}

/// Serves the rig to Foxglove until SIGINT/SIGTERM.
pub async fn run(args: FoxgloveArgs) -> Result<()> {
    let rig = &args.connect.rig;
    let keys = args.keys.clone().unwrap_or_else(|| rig.all_data());
    let session = zenoh::open(args.connect.zenoh_config()?)
        .await
        .map_err(|e| anyhow!("opening Zenoh session: {e}"))?;
    let context = Context::new();
    let server = foxglove::WebSocketServer::new()
        .name(format!("pwf rig {rig}"))
        .bind(args.bind.clone(), args.port)
        .context(&context)
        .start()
        .await
        .map_err(|e| {
            anyhow!(
                "starting the Foxglove server on {}:{}: {e}",
                args.bind,
                args.port
            )
        })?;
    println!(
        "Foxglove bridge for rig {rig} ({keys}) on ws://{}:{}",
        args.bind,
        server.port()
    );
    let subscriber = session
        .declare_subscriber(&keys)
        .with(zenoh::handlers::RingChannel::new(RING))
        .await
        .map_err(|e| anyhow!("subscribing to {keys}: {e}"))?;
    let mut channels: HashMap<String, Arc<RawChannel>> = HashMap::new();
    let shutdown = pwf_agent::runtime::shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        let sample = tokio::select! {
            _ = &mut shutdown => break,
            sample = subscriber.recv_async() => sample.map_err(|e| anyhow!("subscriber closed: {e}"))?,
        };
        let key = sample.key_expr().as_str();
        let encoding = sample.encoding().to_string();
        let Ok(schema) = codec::schema_of_encoding(&encoding) else {
            continue;
        };
        let Ok(decoded) = AnySample::decode(schema, &sample.payload().to_bytes()) else {
            tracing::debug!("{key}: not a pwf sample");
            continue;
        };
        for view in views(key, &decoded) {
            let channel = match channels.get(&view.topic) {
                Some(channel) => channel.clone(),
                None => {
                    let channel = ChannelBuilder::new(&view.topic)
                        .message_encoding(VIEW_ENCODING)
                        .schema(Schema::new(
                            view.schema_name.clone(),
                            VIEW_ENCODING,
                            view.schema.clone(),
                        ))
                        .context(&context)
                        .build_raw()
                        .map_err(|e| anyhow!("adding Foxglove channel {}: {e}", view.topic))?;
                    channels.insert(view.topic.clone(), channel.clone());
                    channel
                }
            };
            let log_time = u64::try_from(decoded.t_ns()).ok();
            channel.log_with_meta(&view.data, PartialMetadata { log_time });
        }
    }
    server.stop().wait().await;
    session
        .close()
        .await
        .map_err(|e| anyhow!("closing session: {e}"))
}
