//! Writing Parquet files: whole tables and streams of batches, both atomic.

use std::fmt;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use polars_core::prelude::{
    Column as PlColumn, DataFrame, IntoColumn, NewChunkedArray, PolarsError, PolarsResult, Schema,
    StringChunked,
};
use polars_io::prelude::{
    BatchedWriter, KeyValueMetadata, ParquetCompression, ParquetWriter, StatisticsOptions,
};

use crate::atomic::TempFile;
use crate::{ARROW_SCHEMA_KEY, Column, ColumnData, Metadata, OPTIONAL_KEY, StoreError, Table};

/// What a file is for, which decides how it is encoded. Either is read by pyarrow, DuckDB and
/// polars alike, and holds the same rows: the kind changes the bytes, not what they decode to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FileKind {
    /// Results users open: zstd at its default level (compact), and each column chunk's
    /// statistics (min, max, null count), which readers use to skip row groups.
    #[default]
    Results,
    /// Files only this program reads back, and soon (a campaign's chunks, laid end to end into
    /// its results and then removed): LZ4 and no statistics, cheaper to encode and to decode,
    /// and smaller for small files, whose statistics are much of their bytes.
    Scratch,
}

impl FileKind {
    fn compression(self) -> ParquetCompression {
        match self {
            Self::Results => ParquetCompression::Zstd(None),
            Self::Scratch => ParquetCompression::Lz4Raw,
        }
    }

    fn statistics(self) -> StatisticsOptions {
        match self {
            Self::Results => StatisticsOptions::default(),
            Self::Scratch => StatisticsOptions::empty(),
        }
    }
}

/// Rows per row group at most. Small batches are gathered up to this, so that one-run batches
/// do not make one-run row groups. Close to DuckDB's own 122 880, a size its parallel scan
/// likes.
const ROW_GROUP_ROWS: usize = 128 * 1024;

/// What a stream gathers before it writes a row group, in bytes of decoded columns: bounds its
/// memory whatever the width of a row. A wide table (a campaign's `runs.parquet`, about 40
/// columns) gets row groups of fewer rows than [`ROW_GROUP_ROWS`]; a narrow one gets the full
/// count.
const ROW_GROUP_BYTES: usize = 16 << 20;

/// Rows per row group for rows of the columns `schema` (name and kind, [`schema_of`]):
/// [`ROW_GROUP_BYTES`] worth, between 4 096 and [`ROW_GROUP_ROWS`]. From the kinds alone (a
/// text as its 16-byte view in memory, whatever its length), not from a batch's measured size,
/// so that the groups, and with them the file's bytes, do not depend on how the rows came in
/// batches.
fn group_rows(schema: &[(String, &'static str)]) -> usize {
    let per_row: usize = schema
        .iter()
        .map(|(_, kind)| match *kind {
            "bool" | "Option<bool>" => 1,
            "u32" => 4,
            "String" | "Option<String>" => 16,
            _ => 8,
        })
        .sum();
    (ROW_GROUP_BYTES / per_row.max(1)).clamp(4096, ROW_GROUP_ROWS)
}

/// Writes a whole table to `path` atomically: into a temporary file in the same folder, which
/// is synced and then renamed onto `path`. On any error nothing is left at `path` (an older
/// file there stays untouched) and the temporary is removed. `metadata` goes into the
/// Parquet footer as key-value pairs.
pub fn write_parquet(path: &Path, table: &Table, metadata: &Metadata) -> Result<(), StoreError> {
    write_parquet_as(FileKind::Results, path, table, metadata)
}

/// [`write_parquet`] for a file of the kind `kind`.
pub fn write_parquet_as(
    kind: FileKind,
    path: &Path,
    table: &Table,
    metadata: &Metadata,
) -> Result<(), StoreError> {
    let mut stream = ParquetStream::create(path, metadata.clone())?.of_kind(kind);
    stream.write(table)?;
    stream.finish().map(drop)
}

/// Streaming writer for large results: batches are gathered into row groups of about
/// 131 072 rows and written as they fill, so memory does not grow with the number of rows.
///
/// The file is written under a temporary name; [`ParquetStream::finish`] writes the footer
/// (with the metadata), syncs and renames it onto the path. Dropping the stream without
/// `finish` removes the temporary, so no half-written file ever sits at the path.
///
/// The first batch fixes the schema (names, order and kinds of the columns).
pub struct ParquetStream {
    // Declared before `temp`, so the file is closed before the temporary is removed.
    writer: Option<BatchedWriter<BufWriter<File>>>,
    /// A second handle on the temporary, to sync it once polars is done with its own.
    file: File,
    temp: TempFile,
    path: PathBuf,
    metadata: Metadata,
    schema: Option<Vec<(String, &'static str)>>,
    /// Batches not yet written, fewer than `group_rows` rows.
    pending: Option<DataFrame>,
    /// Rows per row group, fixed by the columns ([`group_rows`]).
    group_rows: usize,
    rows: u64,
    failed: bool,
    kind: FileKind,
}

impl ParquetStream {
    /// Creates the temporary file beside `path`, so that a missing folder or a read-only one
    /// is reported now rather than after the first batch.
    pub fn create(path: &Path, metadata: Metadata) -> Result<Self, StoreError> {
        if let Some((key, _)) = metadata
            .iter()
            .find(|(key, _)| key == ARROW_SCHEMA_KEY || key == OPTIONAL_KEY)
        {
            return Err(StoreError::ReservedKey {
                path: path.to_path_buf(),
                key: key.clone(),
            });
        }
        let (temp, file) = TempFile::beside(path).map_err(|source| StoreError::Write {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self {
            writer: None,
            file,
            temp,
            path: path.to_path_buf(),
            metadata,
            schema: None,
            pending: None,
            group_rows: ROW_GROUP_ROWS,
            rows: 0,
            failed: false,
            kind: FileKind::Results,
        })
    }

    /// The stream, writing a file of the kind `kind` ([`FileKind::Results`] unless told).
    pub fn of_kind(mut self, kind: FileKind) -> Self {
        self.kind = kind;
        self
    }

    /// Adds a batch of rows. A batch whose schema differs from the first batch's is refused
    /// with [`StoreError::SchemaMismatch`] and leaves the stream usable; an I/O or encoding
    /// failure leaves it failed, and later calls return [`StoreError::StreamFailed`].
    pub fn write(&mut self, batch: &Table) -> Result<(), StoreError> {
        if self.failed {
            return Err(self.stream_failed());
        }
        batch.validate().map_err(|e| e.writing_to(&self.path))?;
        if batch.columns.is_empty() {
            return Err(StoreError::NoColumns {
                path: self.path.clone(),
            });
        }
        let first = self.schema.is_none();
        match &self.schema {
            Some(schema) => check_schema(schema, batch, &self.path)?,
            None => self.schema = Some(schema_of(batch)),
        }
        let frame = to_frame(batch).map_err(|e| self.encode_error(e))?;
        if first {
            self.group_rows = group_rows(self.schema.as_deref().unwrap_or_default());
        }
        match &mut self.pending {
            Some(pending) => {
                pending
                    .vstack_mut_owned(frame)
                    .map_err(|e| encode_error(&self.path, e))?;
            }
            None => self.pending = Some(frame),
        }
        self.rows += batch.num_rows() as u64;
        while let Some(pending) = self.pending.take_if(|p| p.height() >= self.group_rows) {
            // A group of exactly `group_rows` rows, the rest left pending: where the groups
            // end does not depend on how the rows came in batches.
            let rest = pending.height() - self.group_rows;
            let group = pending.slice(0, self.group_rows);
            self.pending = (rest > 0).then(|| pending.slice(self.group_rows as i64, rest));
            self.write_group(group)?;
        }
        Ok(())
    }

    /// Number of rows accepted so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Writes what is pending and the footer, syncs, and renames the file onto the path.
    /// Returns the number of rows written.
    pub fn finish(mut self) -> Result<u64, StoreError> {
        if self.failed {
            return Err(self.stream_failed());
        }
        self.flush()?;
        let Some(writer) = self.writer.take() else {
            return Err(StoreError::NoBatches { path: self.path });
        };
        // polars' footer writer flushes the `BufWriter` (polars-parquet 0.55 `end_file`), so
        // after this nothing is left in memory; the size check below would catch it if not.
        let size = writer.finish().map_err(|e| encode_error(&self.path, e))?;
        drop(writer);
        let write_error = |source| StoreError::Write {
            path: self.path.clone(),
            source,
        };
        let on_disk = self.file.metadata().map_err(write_error)?.len();
        if on_disk != size {
            return Err(StoreError::Encode {
                path: self.path,
                message: format!("polars wrote {size} bytes, but the file holds {on_disk}"),
            });
        }
        self.file.sync_all().map_err(write_error)?;
        self.temp.persist(&self.path).map_err(write_error)?;
        Ok(self.rows)
    }

    /// Writes what is pending (fewer than `group_rows` rows) as the last row group.
    fn flush(&mut self) -> Result<(), StoreError> {
        match self.pending.take() {
            Some(frame) => self.write_group(frame),
            None => Ok(()),
        }
    }

    /// Writes `frame` as one row group, opening the Parquet writer on first use.
    fn write_group(&mut self, frame: DataFrame) -> Result<(), StoreError> {
        let result = self.write_frame(frame);
        if result.is_err() {
            // The writer may have written part of a row group: nothing after it can be trusted.
            self.failed = true;
        }
        result.map_err(|e| self.encode_error(e))
    }

    fn write_frame(&mut self, mut frame: DataFrame) -> PolarsResult<()> {
        let mut writer = match self.writer.take() {
            Some(writer) => writer,
            None => self.open_writer(frame.schema())?,
        };
        // The writer makes a row group of each chunk: one chunk, one group. An empty frame
        // (a stream of empty batches) writes none.
        if frame.height() > 0 {
            frame.rechunk_mut_par();
            writer.write_batch(&frame)?;
        }
        self.writer = Some(writer);
        Ok(())
    }

    fn open_writer(&self, schema: &Schema) -> PolarsResult<BatchedWriter<BufWriter<File>>> {
        let mut metadata = self.metadata.clone();
        metadata.push((OPTIONAL_KEY.to_owned(), self.optional_columns()));
        let file = self.file.try_clone()?;
        ParquetWriter::new(BufWriter::new(file))
            .with_compression(self.kind.compression())
            .with_statistics(self.kind.statistics())
            .with_key_value_metadata(Some(KeyValueMetadata::from_static(metadata)))
            .batched(schema)
    }

    /// Indices of the nullable columns, as the footer records them (see [`OPTIONAL_KEY`]).
    fn optional_columns(&self) -> String {
        self.schema
            .iter()
            .flatten()
            .enumerate()
            .filter(|(_, (_, kind))| kind.starts_with("Option<"))
            .map(|(i, _)| i.to_string())
            .collect::<Vec<_>>()
            .join(",")
    }

    fn encode_error(&self, error: PolarsError) -> StoreError {
        encode_error(&self.path, error)
    }

    fn stream_failed(&self) -> StoreError {
        StoreError::StreamFailed {
            path: self.path.clone(),
        }
    }
}

impl fmt::Debug for ParquetStream {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ParquetStream")
            .field("path", &self.path)
            .field("rows", &self.rows)
            .field("failed", &self.failed)
            .finish_non_exhaustive()
    }
}

fn encode_error(path: &Path, error: PolarsError) -> StoreError {
    StoreError::Encode {
        path: path.to_path_buf(),
        message: error.to_string(),
    }
}

fn schema_of(table: &Table) -> Vec<(String, &'static str)> {
    table
        .columns
        .iter()
        .map(|c| (c.name.clone(), c.data.type_name()))
        .collect()
}

fn check_schema(
    schema: &[(String, &'static str)],
    batch: &Table,
    path: &Path,
) -> Result<(), StoreError> {
    let mismatch = |column: &str, expected: &str, found: String| StoreError::SchemaMismatch {
        path: path.to_path_buf(),
        column: column.to_owned(),
        expected: expected.to_owned(),
        found,
    };
    for (i, (name, kind)) in schema.iter().enumerate() {
        match batch.columns.get(i) {
            Some(c) if c.name == *name && c.data.type_name() == *kind => {}
            Some(c) if c.name == *name => {
                return Err(mismatch(name, kind, c.data.type_name().to_owned()));
            }
            Some(c) => {
                let found = format!("missing (`{}` is in its place)", c.name);
                return Err(mismatch(name, kind, found));
            }
            None => return Err(mismatch(name, kind, "missing".to_owned())),
        }
    }
    match batch.columns.get(schema.len()) {
        Some(extra) => Err(mismatch(
            &extra.name,
            "absent",
            extra.data.type_name().to_owned(),
        )),
        None => Ok(()),
    }
}

/// Copies a checked table into a polars frame (one chunk per column).
fn to_frame(table: &Table) -> PolarsResult<DataFrame> {
    let columns = table.columns.iter().map(to_polars).collect();
    DataFrame::new(table.num_rows(), columns)
}

fn to_polars(column: &Column) -> PlColumn {
    let name = column.name.as_str().into();
    match &column.data {
        ColumnData::F64(v) => PlColumn::new(name, v.as_slice()),
        ColumnData::OptF64(v) => PlColumn::new(name, v.as_slice()),
        ColumnData::Bool(v) => PlColumn::new(name, v.as_slice()),
        ColumnData::OptBool(v) => PlColumn::new(name, v.as_slice()),
        ColumnData::U32(v) => PlColumn::new(name, v.as_slice()),
        ColumnData::U64(v) => PlColumn::new(name, v.as_slice()),
        ColumnData::I64(v) => PlColumn::new(name, v.as_slice()),
        ColumnData::Str(v) => PlColumn::new(name, v.as_slice()),
        ColumnData::OptStr(v) => PlColumn::new(name, v.as_slice()),
        ColumnData::Labels(v) => StringChunked::from_iter_values(name, v.iter()).into_column(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::read_parquet;
    use crate::testing::{every_kind, names_in};

    fn concat(tables: &[Table]) -> Table {
        let mut out = tables[0].clone();
        for table in &tables[1..] {
            for (into, from) in out.columns.iter_mut().zip(&table.columns) {
                match (&mut into.data, &from.data) {
                    (ColumnData::F64(a), ColumnData::F64(b)) => a.extend_from_slice(b),
                    (ColumnData::OptF64(a), ColumnData::OptF64(b)) => a.extend_from_slice(b),
                    (ColumnData::Bool(a), ColumnData::Bool(b)) => a.extend_from_slice(b),
                    (ColumnData::OptBool(a), ColumnData::OptBool(b)) => a.extend_from_slice(b),
                    (ColumnData::U32(a), ColumnData::U32(b)) => a.extend_from_slice(b),
                    (ColumnData::U64(a), ColumnData::U64(b)) => a.extend_from_slice(b),
                    (ColumnData::I64(a), ColumnData::I64(b)) => a.extend_from_slice(b),
                    (ColumnData::Str(a), ColumnData::Str(b)) => a.extend_from_slice(b),
                    (ColumnData::OptStr(a), ColumnData::OptStr(b)) => a.extend_from_slice(b),
                    _ => panic!("kinds differ"),
                }
            }
        }
        out
    }

    fn row_groups(path: &Path) -> usize {
        group_sizes(path).len()
    }

    /// Rows of each row group of the file at `path`.
    fn group_sizes(path: &Path) -> Vec<usize> {
        use polars_io::prelude::{ParquetReader, SerReader};
        let mut reader = ParquetReader::new(File::open(path).unwrap());
        let metadata = reader.get_metadata().unwrap();
        metadata.row_groups.iter().map(|g| g.num_rows()).collect()
    }

    #[test]
    fn a_missing_folder_is_named_and_nothing_is_created() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x/y/trace.parquet");
        let err = write_parquet(&path, &every_kind(0, 3), &Metadata::new()).unwrap_err();
        let message = err.to_string();
        let expected = format!("cannot write {}: No such file or directory", path.display());
        assert!(message.starts_with(&expected), "{message}");
        assert!(names_in(dir.path()).is_empty(), "no folder may be created");
    }

    #[test]
    fn an_invalid_table_leaves_nothing_in_the_folder() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.parquet");
        let mut table = every_kind(0, 4);
        table.columns.push(Column::f64("short", vec![1.0]));
        let err = write_parquet(&path, &table, &Metadata::new()).unwrap_err();
        assert!(matches!(&err, StoreError::LengthMismatch { column, .. } if column == "short"));
        assert!(err.to_string().contains(&*path.to_string_lossy()), "{err}");
        assert!(
            names_in(dir.path()).is_empty(),
            "{:?}",
            names_in(dir.path())
        );
    }

    #[test]
    fn a_failed_rename_removes_the_temporary() {
        let dir = tempfile::tempdir().unwrap();
        // A non-empty folder at the path: the final rename must fail.
        let path = dir.path().join("taken.parquet");
        std::fs::create_dir(&path).unwrap();
        std::fs::write(path.join("keep"), "x").unwrap();
        let err = write_parquet(&path, &every_kind(0, 4), &Metadata::new()).unwrap_err();
        assert!(matches!(err, StoreError::Write { .. }), "{err:?}");
        assert_eq!(names_in(dir.path()), vec!["taken.parquet"]);
        assert_eq!(names_in(&path), vec!["keep"]);
    }

    #[test]
    fn a_failed_write_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("summary.parquet");
        let old = every_kind(0, 5);
        write_parquet(&path, &old, &Metadata::new()).unwrap();
        let bad = Table {
            columns: vec![Column::u32("a", vec![1]), Column::u32("a", vec![2])],
        };
        let err = write_parquet(&path, &bad, &Metadata::new()).unwrap_err();
        assert!(matches!(err, StoreError::DuplicateColumn { .. }));
        assert_eq!(read_parquet(&path).unwrap().0, old);
        assert_eq!(names_in(dir.path()), vec!["summary.parquet"]);
    }

    #[test]
    fn reserved_metadata_keys_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.parquet");
        let metadata = vec![(ARROW_SCHEMA_KEY.to_owned(), String::new())];
        let err = write_parquet(&path, &every_kind(0, 1), &metadata).unwrap_err();
        assert!(matches!(err, StoreError::ReservedKey { key, .. } if key == ARROW_SCHEMA_KEY));
        assert!(names_in(dir.path()).is_empty());
    }

    #[test]
    fn stream_reads_back_as_the_concatenation_of_its_batches() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trace.parquet");
        let batches = [
            every_kind(0, 7),
            every_kind(7, 0),
            every_kind(7, 30),
            every_kind(37, 1),
        ];
        let metadata = vec![("campaign".to_owned(), "paper".to_owned())];
        let mut stream = ParquetStream::create(&path, metadata.clone()).unwrap();
        for batch in &batches {
            stream.write(batch).unwrap();
        }
        assert!(
            !path.exists(),
            "nothing may appear at the path before finish"
        );
        assert_eq!(stream.finish().unwrap(), 38);
        let (table, read_metadata) = read_parquet(&path).unwrap();
        assert_eq!(table, concat(&batches));
        assert_eq!(read_metadata, metadata);
        assert_eq!(names_in(dir.path()), vec!["trace.parquet"]);
    }

    #[test]
    fn small_batches_are_gathered_into_row_groups() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.parquet");
        let batch_rows = 1000;
        let batches = 300;
        let mut stream = ParquetStream::create(&path, Metadata::new()).unwrap();
        for b in 0..batches {
            let first = b * batch_rows;
            let batch = Table::new()
                .with(Column::u64("row", (first..first + batch_rows).collect()))
                .unwrap();
            stream.write(&batch).unwrap();
            let pending = stream.pending.as_ref().map_or(0, DataFrame::height);
            assert!(pending < ROW_GROUP_ROWS, "memory must stay bounded");
        }
        assert_eq!(stream.finish().unwrap(), batch_rows * batches);
        // 300 000 rows: two full groups, then the rest.
        assert_eq!(
            group_sizes(&path),
            [ROW_GROUP_ROWS, ROW_GROUP_ROWS, 300_000 - 2 * ROW_GROUP_ROWS]
        );
        let (table, _) = read_parquet(&path).unwrap();
        let expected: Vec<u64> = (0..batch_rows * batches).collect();
        assert_eq!(table.columns[0].data, ColumnData::U64(expected));
    }

    #[test]
    fn the_bytes_do_not_depend_on_how_the_rows_came_in_batches() {
        // 300 000 rows of every kind (texts and nulls among them), written in batches of
        // three different sizes: the same row groups, the same file.
        let dir = tempfile::tempdir().unwrap();
        let rows = 300_000;
        let write = |name: &str, batch: u32| {
            let path = dir.path().join(name);
            let mut stream = ParquetStream::create(&path, Metadata::new()).unwrap();
            for first in (0..rows).step_by(batch as usize) {
                stream
                    .write(&every_kind(first, batch.min(rows - first)))
                    .unwrap();
            }
            stream.finish().unwrap();
            (std::fs::read(&path).unwrap(), group_sizes(&path))
        };
        let (one, groups) = write("one.parquet", rows);
        assert!(groups.len() > 1, "{groups:?}");
        assert!(
            groups[..groups.len() - 1].iter().all(|&g| g == groups[0]),
            "{groups:?}"
        );
        for (name, batch) in [("small.parquet", 999), ("odd.parquet", 70_001)] {
            let (bytes, sizes) = write(name, batch);
            assert_eq!(sizes, groups, "batches of {batch}");
            assert!(bytes == one, "batches of {batch}: other bytes");
        }
    }

    #[test]
    fn wide_rows_make_smaller_row_groups() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("wide.parquet");
        let rows = 20_000u64;
        // 200 float columns: 1 600 bytes a row, so 16 MiB hold about 10 000 rows.
        let columns = (0..200)
            .map(|c| Column::f64(format!("c{c}"), (0..rows).map(|r| (r + c) as f64).collect()))
            .collect();
        let table = Table::from_columns(columns).unwrap();
        let mut stream = ParquetStream::create(&path, Metadata::new()).unwrap();
        for piece in 0..4 {
            let slice = |d: &ColumnData| match d {
                ColumnData::F64(v) => ColumnData::F64(v[piece * 5000..(piece + 1) * 5000].to_vec()),
                _ => unreachable!(),
            };
            let batch = Table::from_columns(
                table
                    .columns
                    .iter()
                    .map(|c| Column::new(c.name.clone(), slice(&c.data)))
                    .collect(),
            )
            .unwrap();
            stream.write(&batch).unwrap();
            let pending = stream.pending.as_ref().map_or(0, DataFrame::height);
            assert!(pending < 11_000, "{pending} rows pending: bounded by bytes");
        }
        stream.finish().unwrap();
        assert_eq!(row_groups(&path), 2, "10 485 rows a group");
        assert_eq!(read_parquet(&path).unwrap().0, table);
    }

    #[test]
    fn a_dropped_stream_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trace.parquet");
        let mut stream = ParquetStream::create(&path, Metadata::new()).unwrap();
        stream.write(&every_kind(0, 10)).unwrap();
        assert_eq!(
            names_in(dir.path()).len(),
            1,
            "the temporary exists while writing"
        );
        drop(stream);
        assert!(
            names_in(dir.path()).is_empty(),
            "{:?}",
            names_in(dir.path())
        );
    }

    #[test]
    fn a_stream_without_batches_fails_and_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("none.parquet");
        let stream = ParquetStream::create(&path, Metadata::new()).unwrap();
        let err = stream.finish().unwrap_err();
        assert!(matches!(err, StoreError::NoBatches { .. }));
        assert!(names_in(dir.path()).is_empty());
    }

    #[test]
    fn a_batch_with_another_schema_is_refused_by_column() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trace.parquet");
        let mut stream = ParquetStream::create(&path, Metadata::new()).unwrap();
        let first = every_kind(0, 3);
        stream.write(&first).unwrap();

        let mut retyped = every_kind(3, 3);
        retyped.columns[4] = Column::u64("run", vec![3, 4, 5]);
        let mut renamed = every_kind(3, 3);
        renamed.columns[2].name = "stuck".into();
        let mut shorter = every_kind(3, 3);
        shorter.columns.pop();
        let mut longer = every_kind(3, 3);
        longer.push(Column::bool("extra", vec![true; 3])).unwrap();

        for (batch, column) in [
            (retyped, "run"),
            (renamed, "jammed"),
            (shorter, "reason"),
            (longer, "extra"),
        ] {
            let err = stream.write(&batch).unwrap_err();
            assert!(
                matches!(&err, StoreError::SchemaMismatch { column: c, .. } if c == column),
                "{err:?}"
            );
            assert!(err.to_string().contains(&format!("`{column}`")), "{err}");
        }
        // A refused batch writes nothing and the stream goes on.
        stream.write(&every_kind(3, 2)).unwrap();
        assert_eq!(stream.finish().unwrap(), 5);
        assert_eq!(read_parquet(&path).unwrap().0.num_rows(), 5);
    }

    #[test]
    fn a_stream_can_move_to_another_thread() {
        fn assert_send<T: Send + 'static>() {}
        assert_send::<ParquetStream>();
    }
}
