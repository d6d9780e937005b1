//! Result storage for eha-mc: Parquet files that polars, pandas and DuckDB read directly.
//!
//! This is the only crate of the workspace that depends on polars, and none of polars' types
//! appear in its API: the other crates hand it plain Rust columns ([`Column`], gathered in a
//! [`Table`]) and get plain columns back. Files are written atomically (temporary file in the
//! same folder, synced, renamed), so a results folder only ever holds whole files, with the
//! plain types `Float64`, `Boolean` (nullable too), `UInt32`, `UInt64`, `Int64` and `String`,
//! and real nulls for the `Opt*` kinds; results zstd-compressed with column statistics,
//! scratch files that only this program reads back LZ4-compressed without ([`FileKind`]).
//! Key-value pairs ([`Metadata`]: the campaign seed, the code version) go into the Parquet
//! footer. A text column that takes few values can be handed over as [`Labels`], without a
//! `String` per row.
//!
//! - [`write_parquet`] writes a whole table at once ([`write_parquet_as`] a scratch file);
//! - [`ParquetStream`] writes batch after batch, in bounded memory;
//! - [`read_parquet`] reads a file back, for tests, replay and threshold tuning;
//! - [`read_parquet_pieces`] reads it back piece by piece, for files larger than memory.
//!
//! ```
//! use eha_store::{Column, Table, read_parquet, write_parquet};
//!
//! # fn main() -> Result<(), eha_store::StoreError> {
//! let table = Table::new()
//!     .with(Column::u32("run", vec![0, 1, 2]))?
//!     .with(Column::opt_f64("detection_time_s", vec![Some(0.42), None, Some(0.39)]))?;
//! let metadata = vec![("campaign_seed".to_owned(), "7".to_owned())];
//!
//! let folder = std::env::temp_dir().join(format!("eha-store-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&folder).unwrap();
//! let path = folder.join("summary.parquet");
//! write_parquet(&path, &table, &metadata)?;
//!
//! let (read_back, read_metadata) = read_parquet(&path)?;
//! assert_eq!(read_back, table);
//! assert_eq!(read_metadata, metadata);
//! # std::fs::remove_dir_all(&folder).unwrap();
//! # Ok(())
//! # }
//! ```

mod atomic;
mod error;
mod read;
mod table;
mod write;

pub use atomic::write_file_atomic;
pub use error::StoreError;
pub use read::{ParquetPieces, read_parquet, read_parquet_pieces};
pub use table::{Column, ColumnData, Labels, Table};
pub use write::{FileKind, ParquetStream, write_parquet, write_parquet_as};

/// Parquet footer key-value metadata, in order. Keys may repeat; the keys `ARROW:schema`
/// and `eha_store:optional_columns` are reserved.
pub type Metadata = Vec<(String, String)>;

/// Where Arrow writers (polars, pyarrow) keep the Arrow schema; readers rely on it.
const ARROW_SCHEMA_KEY: &str = "ARROW:schema";

/// Comma-separated indices of the `Opt*` columns. Parquet marks every polars column nullable,
/// so without this an `OptF64` column that happens to hold no null would read back as `F64`.
const OPTIONAL_KEY: &str = "eha_store:optional_columns";

/// Helpers the unit tests of several modules share.
#[cfg(test)]
mod testing {
    use std::path::Path;

    use crate::{Column, Table};

    /// File names in `folder`, sorted.
    pub(crate) fn names_in(folder: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(folder)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    /// Every column kind, nulls included where the kind allows them; rows start at `first`.
    pub(crate) fn every_kind(first: u32, rows: u32) -> Table {
        let ids: Vec<u32> = (first..first + rows).collect();
        let maybe = |i: &u32| i % 3 != 1;
        Table::from_columns(vec![
            Column::f64("t_s", ids.iter().map(|&i| f64::from(i) * 1e-3).collect()),
            Column::opt_f64(
                "detection_s",
                ids.iter()
                    .map(|i| maybe(i).then(|| f64::from(*i) + 0.25))
                    .collect(),
            ),
            Column::bool("jammed", ids.iter().map(|i| i % 2 == 0).collect()),
            Column::opt_bool(
                "detected",
                ids.iter().map(|i| maybe(i).then_some(i % 4 == 0)).collect(),
            ),
            Column::u32("run", ids.clone()),
            Column::u64(
                "seed",
                ids.iter().map(|&i| u64::MAX - u64::from(i)).collect(),
            ),
            Column::i64("offset", ids.iter().map(|&i| -i64::from(i)).collect()),
            Column::str(
                "scenario",
                ids.iter().map(|i| format!("step-{i}")).collect(),
            ),
            Column::opt_str(
                "reason",
                ids.iter()
                    .map(|i| maybe(i).then(|| format!("réason {i}")))
                    .collect(),
            ),
        ])
        .unwrap()
    }
}
