use std::path::PathBuf;

/// What can go wrong reading or writing recordings. The cause is the
/// error's source, so `{:#}` prints it once, after the path.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file could not be opened, read or written.
    #[error("{path}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The output exists already: recordings are never overwritten.
    #[error("{path} exists already: pwf never overwrites a recording (choose another output, or move the old one away)")]
    Exists { path: PathBuf },
    /// The input is no MCAP recording at all.
    #[error("{path} is not an MCAP recording: {why}")]
    NotMcap { path: PathBuf, why: String },
    /// The MCAP library rejected the file or a record.
    #[error("{path}: not a readable MCAP file")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
}

impl Error {
    pub(crate) fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Error::Io {
            path: path.to_owned(),
            source,
        }
    }

    pub(crate) fn mcap(path: &std::path::Path) -> impl FnOnce(mcap::McapError) -> Self + '_ {
        move |source| Error::Mcap {
            path: path.to_owned(),
            source,
        }
    }
}
