//! Reading Parquet files back into plain columns.

use std::collections::HashSet;
use std::fs::File;
use std::path::{Path, PathBuf};

use polars_core::prelude::{Column as PlColumn, DataFrame, DataType, PolarsError};
use polars_io::prelude::{ParquetReader, SerReader};

use crate::{ARROW_SCHEMA_KEY, Column, ColumnData, Metadata, OPTIONAL_KEY, StoreError, Table};

/// Reads a whole file: the table and the footer's key-value metadata, in file order.
///
/// A `Float64` or `String` column is read as an `Opt*` kind when the writer recorded it as
/// one, or when it holds nulls (files from other writers); other columns must be null-free.
/// The footer keys this crate and Arrow use for themselves are not returned.
pub fn read_parquet(path: &Path) -> Result<(Table, Metadata), StoreError> {
    let mut reader = open(path)?;
    let footer = Footer::of(&mut reader, path)?;
    let frame = reader.finish().map_err(|e| decode_error(path, e))?;
    let table = footer.decode(&frame, path)?;
    Ok((table, footer.metadata))
}

/// Reads a file piece by piece, in file order, so that a file larger than memory can be
/// copied or merged: each item is a table of at most `rows` rows (the last may be shorter;
/// a file without rows gives one empty table, which still carries the schema).
///
/// ```
/// # fn main() -> Result<(), eha_store::StoreError> {
/// # use eha_store::{Column, Table, read_parquet_pieces, write_parquet};
/// # let folder = tempfile::tempdir().unwrap();
/// # let path = folder.path().join("runs.parquet");
/// # let table = Table::from_columns(vec![Column::u64("run_id", (0..10).collect())])?;
/// # write_parquet(&path, &table, &Vec::new())?;
/// let pieces = read_parquet_pieces(&path, 4)?;
/// assert_eq!(pieces.rows(), 10);
/// let sizes: Vec<usize> = pieces.map(|p| p.map(|t| t.num_rows())).collect::<Result<_, _>>()?;
/// assert_eq!(sizes, [4, 4, 2]);
/// # Ok(())
/// # }
/// ```
pub fn read_parquet_pieces(path: &Path, rows: usize) -> Result<ParquetPieces, StoreError> {
    let mut reader = open(path)?;
    let footer = Footer::of(&mut reader, path)?;
    let total = reader.num_rows().map_err(|e| decode_error(path, e))?;
    Ok(ParquetPieces {
        path: path.to_path_buf(),
        footer,
        total,
        next: 0,
        rows: rows.max(1),
        done: false,
    })
}

/// The pieces of one file; see [`read_parquet_pieces`].
#[derive(Debug)]
pub struct ParquetPieces {
    path: PathBuf,
    footer: Footer,
    total: usize,
    next: usize,
    rows: usize,
    done: bool,
}

impl ParquetPieces {
    /// Rows in the whole file.
    pub fn rows(&self) -> u64 {
        self.total as u64
    }

    /// The footer's key-value metadata, as [`read_parquet`] returns it.
    pub fn metadata(&self) -> &Metadata {
        &self.footer.metadata
    }

    fn read(&self, offset: usize, len: usize) -> Result<Table, StoreError> {
        let frame = open(&self.path)?
            .with_slice(Some((offset, len)))
            .finish()
            .map_err(|e| decode_error(&self.path, e))?;
        if frame.height() != len {
            return Err(StoreError::Decode {
                path: self.path.clone(),
                message: format!(
                    "asked for rows {offset}..{} but got {}",
                    offset + len,
                    frame.height()
                ),
            });
        }
        self.footer.decode(&frame, &self.path)
    }
}

impl Iterator for ParquetPieces {
    type Item = Result<Table, StoreError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let len = self.rows.min(self.total - self.next);
        let piece = self.read(self.next, len);
        self.next += len;
        // An empty file gives its one empty piece; an error ends the pieces.
        self.done = self.next >= self.total || piece.is_err();
        Some(piece)
    }
}

fn open(path: &Path) -> Result<ParquetReader<File>, StoreError> {
    let file = File::open(path).map_err(|source| StoreError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(ParquetReader::new(file))
}

fn decode_error(path: &Path, e: PolarsError) -> StoreError {
    StoreError::Decode {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// What the footer says: the caller's metadata and which columns are optional.
#[derive(Debug)]
struct Footer {
    metadata: Metadata,
    optional: HashSet<usize>,
}

impl Footer {
    fn of(reader: &mut ParquetReader<File>, path: &Path) -> Result<Self, StoreError> {
        let pairs = reader
            .get_metadata()
            .map_err(|e| decode_error(path, e))?
            .key_value_metadata()
            .clone()
            .unwrap_or_default();
        let mut optional = HashSet::new();
        let mut metadata = Metadata::new();
        for pair in pairs {
            match pair.key.as_str() {
                OPTIONAL_KEY => {
                    let value = pair.value.unwrap_or_default();
                    optional.extend(value.split(',').filter_map(|i| i.parse::<usize>().ok()));
                }
                ARROW_SCHEMA_KEY => {}
                _ => metadata.push((pair.key, pair.value.unwrap_or_default())),
            }
        }
        Ok(Self { metadata, optional })
    }

    fn decode(&self, frame: &DataFrame, path: &Path) -> Result<Table, StoreError> {
        let columns = frame
            .columns()
            .iter()
            .enumerate()
            .map(|(i, column)| {
                let data =
                    from_polars(column, self.optional.contains(&i)).map_err(
                        |error| match error {
                            Unreadable::Type(dtype) => StoreError::UnsupportedType {
                                path: path.to_path_buf(),
                                column: column.name().to_string(),
                                dtype,
                            },
                            Unreadable::Polars(e) => decode_error(path, e),
                        },
                    )?;
                Ok(Column::new(column.name().as_str(), data))
            })
            .collect::<Result<_, StoreError>>()?;
        Ok(Table { columns })
    }
}

enum Unreadable {
    Type(String),
    Polars(PolarsError),
}

impl From<PolarsError> for Unreadable {
    fn from(e: PolarsError) -> Self {
        Self::Polars(e)
    }
}

fn from_polars(column: &PlColumn, optional: bool) -> Result<ColumnData, Unreadable> {
    let dtype = column.dtype();
    let has_nulls = column.null_count() > 0;
    // Kinds without an `Opt*` twin: `None` here means the file has a null we cannot hold.
    let with_nulls = || Unreadable::Type(format!("{dtype} with nulls"));
    Ok(match dtype {
        DataType::Float64 if optional || has_nulls => {
            ColumnData::OptF64(column.f64()?.iter().collect())
        }
        DataType::Float64 => ColumnData::F64(column.f64()?.into_no_null_iter().collect()),
        DataType::String if optional || has_nulls => {
            ColumnData::OptStr(column.str()?.iter().map(|s| s.map(str::to_owned)).collect())
        }
        DataType::String => ColumnData::Str(
            column
                .str()?
                .iter()
                .map(|s| s.map(str::to_owned))
                .collect::<Option<_>>()
                .ok_or_else(with_nulls)?,
        ),
        DataType::Boolean if optional || has_nulls => {
            ColumnData::OptBool(column.bool()?.iter().collect())
        }
        DataType::Boolean => ColumnData::Bool(
            column
                .bool()?
                .iter()
                .collect::<Option<_>>()
                .ok_or_else(with_nulls)?,
        ),
        DataType::UInt32 => ColumnData::U32(
            column
                .u32()?
                .iter()
                .collect::<Option<_>>()
                .ok_or_else(with_nulls)?,
        ),
        DataType::UInt64 => ColumnData::U64(
            column
                .u64()?
                .iter()
                .collect::<Option<_>>()
                .ok_or_else(with_nulls)?,
        ),
        DataType::Int64 => ColumnData::I64(
            column
                .i64()?
                .iter()
                .collect::<Option<_>>()
                .ok_or_else(with_nulls)?,
        ),
        other => return Err(Unreadable::Type(other.to_string())),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::every_kind;
    use crate::write_parquet;

    #[test]
    fn every_kind_and_the_metadata_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("all.parquet");
        let table = every_kind(0, 10);
        let metadata = vec![
            (
                "campaign_seed".to_owned(),
                "18446744073709551615".to_owned(),
            ),
            ("git".to_owned(), "3f2a1c0".to_owned()),
            ("note".to_owned(), "ünïcode, = and \n newline".to_owned()),
            ("empty".to_owned(), String::new()),
        ];
        write_parquet(&path, &table, &metadata).unwrap();
        let (read_back, read_metadata) = read_parquet(&path).unwrap();
        assert_eq!(read_back, table);
        assert_eq!(read_metadata, metadata);
    }

    #[test]
    fn every_kind_round_trips_in_every_kind_of_file() {
        let dir = tempfile::tempdir().unwrap();
        // Rows `first..first + n`, with columns all null and never null besides.
        let table = |first: u32, n: u32| {
            let n_rows = n as usize;
            every_kind(first, n)
                .with(Column::opt_f64("never", vec![None; n_rows]))
                .unwrap()
                .with(Column::opt_f64("always", vec![Some(0.5); n_rows]))
                .unwrap()
        };
        for kind in [crate::FileKind::Results, crate::FileKind::Scratch] {
            // Few rows (polars then tries a dictionary whatever the values) and many.
            let path = dir.path().join(format!("{kind:?}-64.parquet"));
            crate::write_parquet_as(kind, &path, &table(0, 64), &Metadata::new()).unwrap();
            assert_eq!(
                read_parquet(&path).unwrap().0,
                table(0, 64),
                "{kind:?}, 64 rows"
            );
            let path = dir.path().join(format!("{kind:?}.parquet"));
            crate::write_parquet_as(kind, &path, &table(0, 5000), &Metadata::new()).unwrap();
            assert_eq!(read_parquet(&path).unwrap().0, table(0, 5000), "{kind:?}");
            let mut first = 0;
            for piece in read_parquet_pieces(&path, 1234).unwrap() {
                let piece = piece.unwrap();
                let n = piece.num_rows() as u32;
                assert_eq!(piece, table(first, n), "{kind:?}, rows from {first}");
                first += n;
            }
            assert_eq!(first, 5000, "{kind:?}");
        }
    }

    #[test]
    fn labels_are_written_as_the_texts_they_stand_for() {
        let dir = tempfile::tempdir().unwrap();
        let texts: Vec<String> = (0..3000)
            .map(|i| ["pi", "fo", "eq10_reduced", "pi"][i / 7 % 4].to_owned())
            .collect();
        let with = |column: Column| {
            Table::new()
                .with(Column::u64("run_id", (0..3000).collect()))
                .unwrap()
                .with(column)
                .unwrap()
        };
        let labels = crate::Labels::from_texts(texts.iter().map(String::as_str));
        let (plain, coded) = (
            dir.path().join("plain.parquet"),
            dir.path().join("coded.parquet"),
        );
        write_parquet(
            &plain,
            &with(Column::str("detector", texts.clone())),
            &Metadata::new(),
        )
        .unwrap();
        write_parquet(
            &coded,
            &with(Column::new("detector", labels)),
            &Metadata::new(),
        )
        .unwrap();
        assert_eq!(
            std::fs::read(&plain).unwrap(),
            std::fs::read(&coded).unwrap()
        );
        let (read_back, _) = read_parquet(&coded).unwrap();
        assert_eq!(read_back, with(Column::str("detector", texts)));
    }

    #[test]
    fn an_optional_column_without_nulls_stays_optional() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("opt.parquet");
        let table = Table::new()
            .with(Column::f64("plain", vec![1.0, 2.0]))
            .unwrap()
            .with(Column::opt_f64("x", vec![Some(1.0), Some(2.0)]))
            .unwrap()
            .with(Column::opt_str(
                "s",
                vec![Some("a".into()), Some("b".into())],
            ))
            .unwrap();
        write_parquet(&path, &table, &Metadata::new()).unwrap();
        assert_eq!(read_parquet(&path).unwrap().0, table);
    }

    #[test]
    fn a_table_without_rows_keeps_its_schema() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("empty.parquet");
        let table = every_kind(0, 0);
        write_parquet(&path, &table, &Metadata::new()).unwrap();
        let (read_back, _) = read_parquet(&path).unwrap();
        assert_eq!(read_back, table);
    }

    #[test]
    fn nulls_in_a_file_from_another_writer_read_as_optional() {
        use polars_io::prelude::ParquetWriter;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("foreign.parquet");
        let mut frame = DataFrame::new(
            2,
            vec![
                PlColumn::new("x".into(), [Some(1.5), None]),
                PlColumn::new("y".into(), [3.0, 4.0]),
            ],
        )
        .unwrap();
        ParquetWriter::new(File::create(&path).unwrap())
            .finish(&mut frame)
            .unwrap();
        let (table, metadata) = read_parquet(&path).unwrap();
        assert_eq!(
            table.columns[0].data,
            ColumnData::OptF64(vec![Some(1.5), None])
        );
        assert_eq!(table.columns[1].data, ColumnData::F64(vec![3.0, 4.0]));
        assert!(metadata.is_empty(), "{metadata:?}");
    }

    #[test]
    fn pieces_read_back_the_whole_file_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.parquet");
        // More rows than a row group, so pieces cross row-group boundaries.
        let table = every_kind(0, 140_000);
        // Pieces of 50 000 rows: two whole ones and a last of 40 000.
        let metadata = vec![("k".to_owned(), "v".to_owned())];
        write_parquet(&path, &table, &metadata).unwrap();
        let pieces = read_parquet_pieces(&path, 50_000).unwrap();
        assert_eq!(pieces.rows(), 140_000);
        assert_eq!(pieces.metadata(), &metadata);
        let mut first = 0;
        for piece in pieces {
            let piece = piece.unwrap();
            assert_eq!(
                piece,
                every_kind(first, piece.num_rows() as u32),
                "rows from {first}"
            );
            first += piece.num_rows() as u32;
        }
        assert_eq!(first, 140_000);
    }

    #[test]
    fn an_empty_file_gives_one_empty_piece_with_its_schema() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("empty.parquet");
        write_parquet(&path, &every_kind(0, 0), &Metadata::new()).unwrap();
        let pieces: Vec<_> = read_parquet_pieces(&path, 10).unwrap().collect();
        assert_eq!(pieces.len(), 1);
        assert_eq!(pieces[0].as_ref().unwrap(), &every_kind(0, 0));
    }

    #[test]
    fn a_missing_file_is_named() {
        let err = read_parquet(Path::new("/nonexistent/eha/trace.parquet")).unwrap_err();
        assert!(matches!(err, StoreError::Read { .. }));
        assert!(
            err.to_string()
                .starts_with("cannot read /nonexistent/eha/trace.parquet: "),
            "{err}"
        );
    }

    #[test]
    fn a_file_that_is_not_parquet_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("notes.parquet");
        std::fs::write(&path, "not parquet at all").unwrap();
        let err = read_parquet(&path).unwrap_err();
        assert!(matches!(err, StoreError::Decode { .. }), "{err:?}");
        assert!(err.to_string().contains(&*path.to_string_lossy()), "{err}");
    }
}
