//! Live embeddings: every overhead image through the trained models of
//! `pwf eval` ([`LiveModels`]), on a worker thread of its own so that the
//! features' loop never waits on a forward pass.
//!
//! The worker decodes the sample and its JPEG, runs the trunk once and every
//! head on its features, and asks every classifier for its answer; the
//! analyzer publishes the embeddings at once and the answers when the image
//! is paired with its trial (see [`crate::captures`]).

use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Instant;

use image::RgbImage;
use pwf_embed::live::{LiveModels, Predicted};
use pwf_protocol::codec::{self, AnySample};
use pwf_protocol::messages::{Image, ImageEncoding};

/// Decodes a colour frame of any of the protocol's colour encodings.
pub fn decode_color(image: &Image) -> Result<RgbImage, String> {
    match image.encoding {
        ImageEncoding::Jpeg | ImageEncoding::Png => image::load_from_memory(&image.data)
            .map(|decoded| decoded.to_rgb8())
            .map_err(|e| format!("undecodable frame: {e}")),
        ImageEncoding::Rgb8 => RgbImage::from_raw(image.width, image.height, image.data.clone())
            .ok_or_else(|| "an rgb8 frame of the wrong size".into()),
        ImageEncoding::Mono16 => Err("a depth image, not a colour frame".into()),
    }
}

/// What the worker made of one image.
#[derive(Debug, Clone)]
pub struct Embedded {
    /// The image's capture time, ns.
    pub t_ns: i64,
    /// The image's sequence number.
    pub seq: u64,
    /// One embedding per head, in the card's order.
    pub embeddings: Vec<Vec<f32>>,
    /// Every classifier's answer.
    pub predictions: Vec<Predicted>,
    /// Decode, preprocessing and forward passes, ms.
    pub inference_ms: f64,
}

/// A received image sample, still encoded.
pub struct EncodedImage {
    /// The Zenoh encoding, with the schema.
    pub encoding: String,
    /// The CBOR payload.
    pub payload: Vec<u8>,
}

/// The embedding worker: images go in, [`Embedded`] (or why an image could
/// not be embedded) comes out on the channel given to [`Worker::spawn`].
pub struct Worker {
    images: mpsc::Sender<EncodedImage>,
    thread: JoinHandle<()>,
}

impl Worker {
    /// Starts the worker thread with its models.
    pub fn spawn(
        models: LiveModels,
        results: tokio::sync::mpsc::UnboundedSender<Result<Embedded, String>>,
    ) -> Self {
        let (images, inbox) = mpsc::channel::<EncodedImage>();
        let thread = std::thread::Builder::new()
            .name("embedding".into())
            .spawn(move || {
                models.warm_up();
                for image in inbox {
                    if results.send(embed(&models, &image)).is_err() {
                        break;
                    }
                }
            })
            .expect("spawning the embedding thread");
        Self { images, thread }
    }

    /// Where images are queued (from a subscriber's callback): nothing is
    /// dropped, however far behind the worker is.
    pub fn inbox(&self) -> mpsc::Sender<EncodedImage> {
        self.images.clone()
    }

    /// Stops the worker once its queue is done; every inbox must be gone.
    pub fn finish(self) {
        drop(self.images);
        let _ = self.thread.join();
    }
}

fn embed(models: &LiveModels, image: &EncodedImage) -> Result<Embedded, String> {
    let started = Instant::now();
    let sample = codec::schema_of_encoding(&image.encoding)
        .and_then(|schema| AnySample::decode(schema, &image.payload))
        .map_err(|e| e.to_string())?;
    let AnySample::Image(sample) = sample else {
        return Err(format!("a {} sample, not an image", sample.type_name()));
    };
    let rgb = decode_color(&sample.body)?;
    let embeddings = models.embed(&rgb);
    let predictions = models.predict(&embeddings);
    Ok(Embedded {
        t_ns: sample.t_ns,
        seq: sample.seq,
        embeddings,
        predictions,
        inference_ms: started.elapsed().as_secs_f64() * 1e3,
    })
}
