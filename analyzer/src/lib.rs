//! pwf's analyzer: the features of *Playing with Food*, computed the way
//! the references researchers trust compute them.
//!
//! - [`dsp`]: MFCC exactly as `librosa.feature.mfcc` with its defaults
//!   (periodic Hann, n_fft 2048, hop 512, centred zero padding, 128 Slaney
//!   mel bands with area normalisation, `power_to_db` with top_db 80 over
//!   the whole matrix, orthonormal DCT-II, 20 coefficients).
//!
//! - [`pca`]: PCA as scikit-learn fits it (sign convention included);
//! - [`wav`]: WAV files into signals, with an explicit channel choice;
//! - [`sources`]: which streams feed the features;
//! - [`trial`]: a trial's samples gathered between the conductor's events;
//! - [`proprio`] and [`audio_features`]: the paper's `P`, and its `A_play`
//!   and `A_cut`;
//! - [`features`]: one trial's features, missing parts marked with reasons;
//! - [`embedding`]: overhead images through the trained models;
//! - [`captures`]: which overhead image belongs to which trial;
//! - [`agent`]: the live analyzer, publishing them as each trial ends (and,
//!   given trained models, every overhead image's embeddings and each
//!   trial's predictions);
//! - [`worker`]: a thread for the live analyzer's long computations;
//! - [`offline`]: the same features from recordings.
//!
//! Like the recorder, the crate builds on the agent runtime of
//! `pwf-agents` (sessions, streams, `@cmd`); it uses nothing simulated.
//!
//! ```
//! use pwf_analyzer::dsp::mfcc::{mfcc, MfccParams};
//! let tone: Vec<f64> = (0..22_050).map(|n| (n as f64 * 0.1).sin()).collect();
//! let coefficients = mfcc(&tone, 22_050, &MfccParams::default()).unwrap();
//! assert_eq!(coefficients.n_mfcc, 20);
//! assert_eq!(coefficients.frames, 1 + 22_050 / 512);
//! ```

pub mod agent;
pub mod audio_features;
pub mod captures;
pub mod dsp;
pub mod embedding;
pub mod features;
pub mod offline;
pub mod pca;
pub mod proprio;
pub mod sources;
pub mod trial;
pub mod wav;
pub mod worker;
