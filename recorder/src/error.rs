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
