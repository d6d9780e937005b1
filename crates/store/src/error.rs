//! The crate's one error type.

use std::io;
use std::path::{Path, PathBuf};

/// Everything that can go wrong in this crate. Every variant raised while touching a file
/// carries its path, and the message names it; variants about a column name the column.
///
/// Polars' own errors are carried as text, so that no polars type leaks into the API.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// Columns of a table differ in length. `path` is `None` when raised by [`crate::Table::push`].
    #[error(
        "{}column `{column}` has {found} rows, but column `{first}` has {expected}",
        writing(path)
    )]
    LengthMismatch {
        path: Option<PathBuf>,
        column: String,
        found: usize,
        first: String,
        expected: usize,
    },

    /// Two columns of a table share a name.
    #[error("{}column `{column}` appears more than once", writing(path))]
    DuplicateColumn {
        path: Option<PathBuf>,
        column: String,
    },

    #[error("cannot write {}: the table has no columns", path.display())]
    NoColumns { path: PathBuf },

    /// The caller's metadata uses a key that the file format or this crate relies on.
    #[error("cannot write {}: metadata key `{key}` is reserved", path.display())]
    ReservedKey { path: PathBuf, key: String },

    /// A streamed batch does not have the schema the first batch fixed. Nothing of the
    /// batch was written and the stream can go on.
    #[error(
        "cannot write {}: column `{column}` is {found} in this batch but {expected} in the first batch",
        path.display()
    )]
    SchemaMismatch {
        path: PathBuf,
        column: String,
        expected: String,
        found: String,
    },

    #[error("cannot write {}: no batch was written, so the file would have no schema", path.display())]
    NoBatches { path: PathBuf },

    /// An earlier write of the stream failed part way; its row groups cannot be trusted.
    #[error("cannot write {}: an earlier write to this stream failed", path.display())]
    StreamFailed { path: PathBuf },

    #[error("cannot write {}: {source}", path.display())]
    Write { path: PathBuf, source: io::Error },

    /// Polars failed to encode or write the Parquet data.
    #[error("cannot write {}: {message}", path.display())]
    Encode { path: PathBuf, message: String },

    #[error("cannot read {}: {source}", path.display())]
    Read { path: PathBuf, source: io::Error },

    /// Polars failed to read or decode the file.
    #[error("cannot read {}: {message}", path.display())]
    Decode { path: PathBuf, message: String },

    /// The file holds a column this crate has no [`crate::ColumnData`] kind for.
    #[error("cannot read {}: column `{column}` is {dtype}, which eha-store does not read", path.display())]
    UnsupportedType {
        path: PathBuf,
        column: String,
        dtype: String,
    },
}

impl StoreError {
    /// Attaches the file path to the table checks, which are raised before any file is known.
    pub(crate) fn writing_to(self, target: &Path) -> Self {
        match self {
            Self::LengthMismatch {
                path: None,
                column,
                found,
                first,
                expected,
            } => Self::LengthMismatch {
                path: Some(target.to_path_buf()),
                column,
                found,
                first,
                expected,
            },
            Self::DuplicateColumn { path: None, column } => Self::DuplicateColumn {
                path: Some(target.to_path_buf()),
                column,
            },
            other => other,
        }
    }
}

fn writing(path: &Option<PathBuf>) -> String {
    path.as_ref()
        .map(|p| format!("cannot write {}: ", p.display()))
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_crosses_threads() {
        fn assert_send_sync_static<T: Send + Sync + 'static>() {}
        assert_send_sync_static::<StoreError>();
    }

    #[test]
    fn table_errors_gain_the_path_when_writing() {
        let err = StoreError::DuplicateColumn {
            path: None,
            column: "t".into(),
        };
        assert_eq!(err.to_string(), "column `t` appears more than once");
        let err = err.writing_to(Path::new("/x/trace.parquet"));
        assert_eq!(
            err.to_string(),
            "cannot write /x/trace.parquet: column `t` appears more than once"
        );
    }

    #[test]
    fn io_errors_name_the_path_and_keep_the_cause() {
        let err = StoreError::Write {
            path: "/x/y/trace.parquet".into(),
            source: io::Error::from(io::ErrorKind::NotFound),
        };
        assert!(
            err.to_string()
                .starts_with("cannot write /x/y/trace.parquet: ")
        );
        assert!(std::error::Error::source(&err).is_some());
    }
}
