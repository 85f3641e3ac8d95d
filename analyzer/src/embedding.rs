//! Live embeddings: every overhead image through the trained models of
//! `pwf eval` ([`LiveModels`]), on a [`Worker`](crate::worker::Worker)
//! thread of its own so that the analyzer's loop never waits on a forward
//! pass.
//!
//! The worker decodes the sample and its JPEG, runs the trunk once and every
//! head on its features, and asks every classifier for its answer; the
//! analyzer publishes the embeddings at once and the answers when the image
//! is paired with its trial (see [`crate::captures`]).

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

/// Decodes one received image and runs every model on it: the embedding
/// worker's job, which gives each embedding with every classifier's answer,
/// or why the image could not be embedded.
pub fn embed(models: &LiveModels, image: &EncodedImage) -> Result<Embedded, String> {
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
