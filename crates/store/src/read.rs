//! Reading Parquet files back into plain columns.

use std::collections::HashSet;
use std::fs::File;
use std::path::Path;

use polars::prelude::{Column as PlColumn, DataType, ParquetReader, SerReader};

use crate::{ARROW_SCHEMA_KEY, Column, ColumnData, Metadata, OPTIONAL_KEY, StoreError, Table};

/// Reads a whole file: the table and the footer's key-value metadata, in file order.
///
/// A `Float64` or `String` column is read as an `Opt*` kind when the writer recorded it as
/// one, or when it holds nulls (files from other writers); other columns must be null-free.
/// The footer keys this crate and Arrow use for themselves are not returned.
pub fn read_parquet(path: &Path) -> Result<(Table, Metadata), StoreError> {
    let decode_error = |e: polars::prelude::PolarsError| StoreError::Decode {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let file = File::open(path).map_err(|source| StoreError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mut reader = ParquetReader::new(file);
    let pairs = reader
        .get_metadata()
        .map_err(decode_error)?
        .key_value_metadata()
        .clone()
        .unwrap_or_default();
    let frame = reader.finish().map_err(decode_error)?;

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

    let columns = frame
        .columns()
        .iter()
        .enumerate()
        .map(|(i, column)| {
            let data = from_polars(column, optional.contains(&i)).map_err(|error| match error {
                Unreadable::Type(dtype) => StoreError::UnsupportedType {
                    path: path.to_path_buf(),
                    column: column.name().to_string(),
                    dtype,
                },
                Unreadable::Polars(e) => decode_error(e),
            })?;
            Ok(Column::new(column.name().as_str(), data))
        })
        .collect::<Result<_, StoreError>>()?;
    Ok((Table { columns }, metadata))
}

enum Unreadable {
    Type(String),
    Polars(polars::prelude::PolarsError),
}

impl From<polars::prelude::PolarsError> for Unreadable {
    fn from(e: polars::prelude::PolarsError) -> Self {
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
        use polars::prelude::{DataFrame, ParquetWriter};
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
