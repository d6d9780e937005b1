//! The crate's one error type: every variant names the file or folder at fault, and the
//! messages of a refused folder say what to do instead.

use std::io;
use std::path::PathBuf;

use eha_campaign::{ConfigError, ShardError};
use eha_store::StoreError;

#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    #[error(transparent)]
    Store(#[from] StoreError),

    #[error(transparent)]
    Config(#[from] ConfigError),

    #[error(transparent)]
    Shard(#[from] ShardError),

    #[error(transparent)]
    Detectors(#[from] eha_detect::DetectError),

    /// A file system operation on `path` failed; the cause follows in the chain.
    #[error("cannot {action} {}", path.display())]
    Io {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: io::Error,
    },

    /// A result file lacks a column, or holds it with another kind or with nulls.
    #[error("{file}: {problem}")]
    Column {
        file: String,
        column: String,
        problem: String,
    },

    /// What a folder holds does not allow what was asked (another campaign's results, an
    /// interrupted campaign, a simulation, missing or foreign shards); the message says what
    /// to do.
    #[error("{message}")]
    Folder { folder: PathBuf, message: String },

    /// The parts being assembled do not fit together (a run missing, overlapping or outside
    /// the campaign, a score off the grid).
    #[error("{message}")]
    Parts { file: PathBuf, message: String },

    /// Another process holds the folder's lock.
    #[error(
        "{} is locked: another campaign is writing it (or a merge is reading it); wait for it \
         to finish, or choose another --out",
        folder.display()
    )]
    Locked { folder: PathBuf },

    /// `context`, caused by `source`.
    #[error("{context}")]
    Context {
        context: String,
        #[source]
        source: Box<ResultsError>,
    },
}

impl ResultsError {
    pub(crate) fn io(
        action: &'static str,
        path: impl Into<PathBuf>,
    ) -> impl FnOnce(io::Error) -> Self {
        let path = path.into();
        move |source| Self::Io {
            action,
            path,
            source,
        }
    }

    pub(crate) fn folder(folder: impl Into<PathBuf>, message: String) -> Self {
        Self::Folder {
            folder: folder.into(),
            message,
        }
    }

    pub(crate) fn parts(file: impl Into<PathBuf>, message: String) -> Self {
        Self::Parts {
            file: file.into(),
            message,
        }
    }

    pub(crate) fn context(self, context: impl Into<String>) -> Self {
        Self::Context {
            context: context.into(),
            source: Box::new(self),
        }
    }
}

pub type Result<T, E = ResultsError> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_crosses_threads() {
        fn assert_send_sync_static<T: Send + Sync + 'static>() {}
        assert_send_sync_static::<ResultsError>();
    }
}
