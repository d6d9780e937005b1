//! Plain Rust columns: what the other crates hand to the store and get back from it.

use crate::StoreError;

/// The values of one column. `Opt*` kinds hold real nulls (Parquet nulls, `None` in pandas,
/// `NULL` in DuckDB); the other kinds never do.
#[derive(Debug, Clone, PartialEq)]
pub enum ColumnData {
    F64(Vec<f64>),
    OptF64(Vec<Option<f64>>),
    Bool(Vec<bool>),
    OptBool(Vec<Option<bool>>),
    U32(Vec<u32>),
    U64(Vec<u64>),
    I64(Vec<i64>),
    Str(Vec<String>),
    OptStr(Vec<Option<String>>),
    /// Text from a short list, without a `String` per row ([`Labels`]). A text column in the
    /// file, the same bytes as [`ColumnData::Str`] of the same texts; files read back as
    /// `Str`.
    Labels(Labels),
}

/// Texts of a column that takes few values (a detector's name on each score row): the
/// distinct texts once, and per row the index of its own.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Labels {
    names: Vec<String>,
    codes: Vec<u32>,
}

impl Labels {
    /// The column of `texts`, row by row. Each row's text is looked up among those seen
    /// before it, one after another: for the few distinct texts this is for.
    pub fn from_texts<'a>(texts: impl IntoIterator<Item = &'a str>) -> Self {
        let mut labels = Self::default();
        let mut last = None;
        for text in texts {
            // Rows come in runs of one text: try the last one's first.
            let code = match last {
                Some(code) if labels.names[code as usize] == text => code,
                _ => match labels.names.iter().position(|n| n == text) {
                    Some(i) => i as u32,
                    None => {
                        labels.names.push(text.to_owned());
                        (labels.names.len() - 1) as u32
                    }
                },
            };
            labels.codes.push(code);
            last = Some(code);
        }
        labels
    }

    pub fn len(&self) -> usize {
        self.codes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.codes.is_empty()
    }

    /// Row `i`'s text.
    pub fn get(&self, i: usize) -> Option<&str> {
        self.codes.get(i).map(|&c| self.names[c as usize].as_str())
    }

    /// The texts, row by row.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = &str> + '_ {
        self.codes.iter().map(|&c| self.names[c as usize].as_str())
    }

    fn truncate(&mut self, rows: usize) {
        self.codes.truncate(rows);
    }
}

impl ColumnData {
    /// Number of rows.
    pub fn len(&self) -> usize {
        match self {
            Self::F64(v) => v.len(),
            Self::OptF64(v) => v.len(),
            Self::Bool(v) => v.len(),
            Self::OptBool(v) => v.len(),
            Self::U32(v) => v.len(),
            Self::U64(v) => v.len(),
            Self::I64(v) => v.len(),
            Self::Str(v) => v.len(),
            Self::OptStr(v) => v.len(),
            Self::Labels(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The Rust element type, as error messages show it.
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::F64(_) => "f64",
            Self::OptF64(_) => "Option<f64>",
            Self::Bool(_) => "bool",
            Self::OptBool(_) => "Option<bool>",
            Self::U32(_) => "u32",
            Self::U64(_) => "u64",
            Self::I64(_) => "i64",
            Self::Str(_) => "String",
            Self::OptStr(_) => "Option<String>",
            // A text column like `Str`: the same in the file and in a stream's schema.
            Self::Labels(_) => "String",
        }
    }

    /// Keep the first `rows` rows (all of them when there are fewer).
    pub fn truncate(&mut self, rows: usize) {
        match self {
            Self::F64(v) => v.truncate(rows),
            Self::OptF64(v) => v.truncate(rows),
            Self::Bool(v) => v.truncate(rows),
            Self::OptBool(v) => v.truncate(rows),
            Self::U32(v) => v.truncate(rows),
            Self::U64(v) => v.truncate(rows),
            Self::I64(v) => v.truncate(rows),
            Self::Str(v) => v.truncate(rows),
            Self::OptStr(v) => v.truncate(rows),
            Self::Labels(v) => v.truncate(rows),
        }
    }

    /// Whether this kind can hold nulls.
    pub fn is_optional(&self) -> bool {
        matches!(self, Self::OptF64(_) | Self::OptBool(_) | Self::OptStr(_))
    }
}

macro_rules! from_vec {
    ($($ty:ty => $variant:ident),* $(,)?) => {
        $(impl From<Vec<$ty>> for ColumnData {
            fn from(values: Vec<$ty>) -> Self {
                Self::$variant(values)
            }
        })*
    };
}

from_vec!(
    f64 => F64,
    Option<f64> => OptF64,
    bool => Bool,
    Option<bool> => OptBool,
    u32 => U32,
    u64 => U64,
    i64 => I64,
    String => Str,
    Option<String> => OptStr,
);

impl From<Labels> for ColumnData {
    fn from(labels: Labels) -> Self {
        Self::Labels(labels)
    }
}

/// A named column.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    pub name: String,
    pub data: ColumnData,
}

impl Column {
    /// A column from any vector [`ColumnData`] converts from: `Column::new("t", vec![0.0, 0.1])`.
    pub fn new(name: impl Into<String>, data: impl Into<ColumnData>) -> Self {
        Self {
            name: name.into(),
            data: data.into(),
        }
    }

    pub fn f64(name: impl Into<String>, values: Vec<f64>) -> Self {
        Self::new(name, values)
    }

    pub fn opt_f64(name: impl Into<String>, values: Vec<Option<f64>>) -> Self {
        Self::new(name, values)
    }

    pub fn bool(name: impl Into<String>, values: Vec<bool>) -> Self {
        Self::new(name, values)
    }

    pub fn opt_bool(name: impl Into<String>, values: Vec<Option<bool>>) -> Self {
        Self::new(name, values)
    }

    pub fn u32(name: impl Into<String>, values: Vec<u32>) -> Self {
        Self::new(name, values)
    }

    pub fn u64(name: impl Into<String>, values: Vec<u64>) -> Self {
        Self::new(name, values)
    }

    pub fn i64(name: impl Into<String>, values: Vec<i64>) -> Self {
        Self::new(name, values)
    }

    pub fn str(name: impl Into<String>, values: Vec<String>) -> Self {
        Self::new(name, values)
    }

    pub fn opt_str(name: impl Into<String>, values: Vec<Option<String>>) -> Self {
        Self::new(name, values)
    }

    pub fn len(&self) -> usize {
        self.data.len()
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

/// Columns of equal length with distinct names, in file order.
///
/// `columns` is public for reading; [`Table::push`] and [`Table::with`] check each column as it
/// comes in, and the writers check the whole table again, so a table assembled by hand
/// cannot reach a file unchecked.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    pub columns: Vec<Column>,
}

impl Table {
    pub fn new() -> Self {
        Self::default()
    }

    /// A table from columns, checked as by [`Table::push`].
    pub fn from_columns(columns: Vec<Column>) -> Result<Self, StoreError> {
        columns.into_iter().try_fold(Self::new(), Self::with)
    }

    /// Adds a column; it must be as long as the ones already there and have a new name.
    pub fn push(&mut self, column: Column) -> Result<(), StoreError> {
        check_fits(&self.columns, &column)?;
        self.columns.push(column);
        Ok(())
    }

    /// [`Table::push`] for chaining: `Table::new().with(a)?.with(b)?`.
    pub fn with(mut self, column: Column) -> Result<Self, StoreError> {
        self.push(column)?;
        Ok(self)
    }

    /// Number of rows (0 for a table without columns).
    pub fn num_rows(&self) -> usize {
        self.columns.first().map_or(0, Column::len)
    }

    /// Keep the first `rows` rows of every column (all of them when there are fewer).
    pub fn truncate(&mut self, rows: usize) {
        for column in &mut self.columns {
            column.data.truncate(rows);
        }
    }

    pub fn column(&self, name: &str) -> Option<&Column> {
        self.columns.iter().find(|c| c.name == name)
    }

    /// Checks what [`Table::push`] checks, for a table whose `columns` were set directly.
    pub fn validate(&self) -> Result<(), StoreError> {
        for (i, column) in self.columns.iter().enumerate() {
            check_fits(&self.columns[..i], column)?;
        }
        Ok(())
    }
}

fn check_fits(existing: &[Column], column: &Column) -> Result<(), StoreError> {
    if existing.iter().any(|c| c.name == column.name) {
        return Err(StoreError::DuplicateColumn {
            path: None,
            column: column.name.clone(),
        });
    }
    match existing.first() {
        Some(first) if first.len() != column.len() => Err(StoreError::LengthMismatch {
            path: None,
            column: column.name.clone(),
            found: column.len(),
            first: first.name.clone(),
            expected: first.len(),
        }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncate_keeps_the_first_rows_of_every_column() {
        let mut table = Table::from_columns(vec![
            Column::u64("run_id", vec![0, 1, 2]),
            Column::opt_str("why", vec![None, Some("x".into()), None]),
        ])
        .unwrap();
        table.truncate(5);
        assert_eq!(table.num_rows(), 3);
        table.truncate(2);
        assert_eq!(table.columns[0].data, ColumnData::U64(vec![0, 1]));
        assert_eq!(
            table.columns[1].data,
            ColumnData::OptStr(vec![None, Some("x".into())])
        );
        table.validate().unwrap();
    }

    #[test]
    fn labels_keep_each_text_once_and_every_row() {
        let rows = ["pi", "pi", "fo", "pi", "eq10_full", "fo"];
        let mut labels = Labels::from_texts(rows);
        assert_eq!(labels.names, ["pi", "fo", "eq10_full"]);
        assert_eq!(labels.iter().collect::<Vec<_>>(), rows);
        assert_eq!((labels.get(4), labels.get(6)), (Some("eq10_full"), None));
        let mut data = ColumnData::from(labels.clone());
        assert_eq!((data.len(), data.type_name()), (6, "String"));
        data.truncate(3);
        labels.truncate(3);
        assert_eq!(data, ColumnData::Labels(labels.clone()));
        assert_eq!(labels.iter().collect::<Vec<_>>(), ["pi", "pi", "fo"]);
        assert!(Labels::from_texts([]).is_empty());
    }

    #[test]
    fn push_rejects_a_shorter_column_and_names_it() {
        let mut table = Table::new();
        table.push(Column::f64("t", vec![0.0, 0.1, 0.2])).unwrap();
        let err = table.push(Column::bool("jammed", vec![false])).unwrap_err();
        assert!(matches!(
            &err,
            StoreError::LengthMismatch { column, expected: 3, found: 1, .. } if column == "jammed"
        ));
        let message = err.to_string();
        assert!(
            message.contains("`jammed`") && message.contains("`t`"),
            "{message}"
        );
        assert_eq!(
            table.columns.len(),
            1,
            "the rejected column must not be added"
        );
    }

    #[test]
    fn duplicate_names_are_rejected() {
        let err = Table::from_columns(vec![
            Column::u32("run", vec![1]),
            Column::u32("run", vec![2]),
        ])
        .unwrap_err();
        assert!(matches!(err, StoreError::DuplicateColumn { column, .. } if column == "run"));
    }

    #[test]
    fn validate_catches_a_table_built_by_hand() {
        let table = Table {
            columns: vec![
                Column::i64("a", vec![1, 2]),
                Column::opt_str("b", vec![None, None, None]),
            ],
        };
        let err = table.validate().unwrap_err();
        assert!(matches!(err, StoreError::LengthMismatch { column, .. } if column == "b"));
    }

    #[test]
    fn num_rows_and_lookup() {
        let table = Table::new()
            .with(Column::new("x", vec![Some(1.0), None]))
            .unwrap();
        assert_eq!(table.num_rows(), 2);
        assert_eq!(table.column("x").unwrap().data.type_name(), "Option<f64>");
        assert!(table.column("y").is_none());
        assert_eq!(Table::new().num_rows(), 0);
    }
}
