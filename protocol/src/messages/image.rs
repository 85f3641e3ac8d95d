use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// How [`Image::data`] is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum ImageEncoding {
    /// A JPEG file.
    Jpeg,
    /// A PNG file (8-bit colour or 16-bit grey).
    Png,
    /// Raw 8-bit RGB, row-major, no padding.
    Rgb8,
    /// Raw 16-bit grey little-endian; for depth, millimetres.
    Mono16,
}

/// One camera frame: colour, or depth in millimetres for RGB-D cameras.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Image {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Layout of `data`.
    pub encoding: ImageEncoding,
    /// The optical frame the image is taken in, e.g. `cam-overhead_color`.
    pub frame_id: String,
    /// The encoded image, a CBOR byte string.
    #[serde(with = "serde_bytes")]
    #[schemars(with = "Vec<u8>")]
    pub data: Vec<u8>,
}
