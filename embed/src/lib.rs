//! Visual embeddings of the overhead images, as in *Playing with Food*.
//!
//! A pretrained [`trunk`] turns an image into features; an embedding head of
//! three linear layers, trained with a triplet margin loss, maps them to the
//! embedding that classifiers score.

pub mod classify;
pub mod fine_tune;
pub mod live;
pub mod mlp;
pub mod net;
pub mod preprocess;
pub mod train;
pub mod triplets;
pub mod trunk;
pub mod weights;
