//! Signal processing, matched to librosa: the short-time power spectrum
//! ([`stft`]), the Slaney mel filterbank ([`mel`]) and the MFCC pipeline on
//! top of them ([`mfcc`]).

pub mod mel;
pub mod mfcc;
pub mod stft;
