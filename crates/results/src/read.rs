//! Reading result files back: typed columns of any of them, looked up by their
//! [`ColumnSpec`](crate::schema::ColumnSpec), and the summary as the rows the campaign wrote.

use std::path::Path;

use eha_campaign::SummaryRow;
use eha_sim::DetectorName;
use eha_store::{ColumnData, Metadata, Table};

use crate::error::{Result, ResultsError};
use crate::schema::{ColumnSpec, summary as m};

/// A result file (or a piece of one) read back, with its name for messages.
#[derive(Debug)]
pub struct ResultFile {
    pub table: Table,
    pub metadata: Metadata,
    name: String,
}

/// A text column of a [`ResultFile`], borrowed ([`ResultFile::texts`]).
#[derive(Clone, Copy, Debug)]
pub enum Texts<'a> {
    Full(&'a [String]),
    Opt(&'a [Option<String>]),
    Labels(&'a eha_store::Labels),
}

impl<'a> Texts<'a> {
    /// Row `i`'s text, `None` for a null.
    ///
    /// # Panics
    /// With `i` past the column's end.
    pub fn get(&self, i: usize) -> Option<&'a str> {
        match self {
            Texts::Full(v) => Some(v[i].as_str()),
            Texts::Opt(v) => v[i].as_deref(),
            Texts::Labels(v) => Some(v.get(i).expect("a row of the column")),
        }
    }
}

impl ResultFile {
    pub fn read(path: &Path) -> Result<Self> {
        let (table, metadata) = eha_store::read_parquet(path)?;
        Ok(Self {
            table,
            metadata,
            name: path.display().to_string(),
        })
    }

    /// A piece of the file at `path`, read with [`eha_store::read_parquet_pieces`].
    pub fn from_table(table: Table, path: &Path) -> Self {
        Self {
            table,
            metadata: Metadata::new(),
            name: path.display().to_string(),
        }
    }

    fn problem(&self, column: &ColumnSpec, problem: String) -> ResultsError {
        ResultsError::Column {
            file: self.name.clone(),
            column: column.name().to_owned(),
            problem,
        }
    }

    fn data(&self, column: &ColumnSpec) -> Result<&ColumnData> {
        self.table
            .column(column.name())
            .map(|c| &c.data)
            .ok_or_else(|| self.problem(column, format!("no column `{}`", column.name())))
    }

    fn wrong_kind(&self, column: &ColumnSpec, found: &ColumnData, wanted: &str) -> ResultsError {
        self.problem(
            column,
            format!(
                "column `{}` holds {}, not {wanted}",
                column.name(),
                found.type_name()
            ),
        )
    }

    /// A float column, nulls as `None`.
    pub fn f64s(&self, column: &ColumnSpec) -> Result<Vec<Option<f64>>> {
        match self.data(column)? {
            ColumnData::F64(v) => Ok(v.iter().copied().map(Some).collect()),
            ColumnData::OptF64(v) => Ok(v.clone()),
            other => Err(self.wrong_kind(column, other, "f64")),
        }
    }

    /// A float column without nulls.
    pub fn f64s_full(&self, column: &ColumnSpec) -> Result<Vec<f64>> {
        self.f64s(column)?
            .into_iter()
            .collect::<Option<_>>()
            .ok_or_else(|| self.problem(column, format!("column `{}` has nulls", column.name())))
    }

    pub fn bools(&self, column: &ColumnSpec) -> Result<Vec<Option<bool>>> {
        match self.data(column)? {
            ColumnData::Bool(v) => Ok(v.iter().copied().map(Some).collect()),
            ColumnData::OptBool(v) => Ok(v.clone()),
            other => Err(self.wrong_kind(column, other, "bool")),
        }
    }

    /// A text column, borrowed: [`Texts::get`] reads a row without copying it (the
    /// assembly reads a detector name per score row).
    pub fn texts(&self, column: &ColumnSpec) -> Result<Texts<'_>> {
        match self.data(column)? {
            ColumnData::Str(v) => Ok(Texts::Full(v)),
            ColumnData::OptStr(v) => Ok(Texts::Opt(v)),
            ColumnData::Labels(v) => Ok(Texts::Labels(v)),
            other => Err(self.wrong_kind(column, other, "text")),
        }
    }

    pub fn strs(&self, column: &ColumnSpec) -> Result<Vec<Option<String>>> {
        match self.data(column)? {
            ColumnData::Str(v) => Ok(v.iter().cloned().map(Some).collect()),
            ColumnData::OptStr(v) => Ok(v.clone()),
            ColumnData::Labels(v) => Ok(v.iter().map(|t| Some(t.to_owned())).collect()),
            other => Err(self.wrong_kind(column, other, "text")),
        }
    }

    pub fn u64s(&self, column: &ColumnSpec) -> Result<Vec<u64>> {
        match self.data(column)? {
            ColumnData::U64(v) => Ok(v.clone()),
            ColumnData::U32(v) => Ok(v.iter().map(|&x| u64::from(x)).collect()),
            other => Err(self.wrong_kind(column, other, "an integer")),
        }
    }

    /// A footer key-value entry.
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

/// `summary.parquet` read back into the rows the campaign wrote.
pub fn read_summary(path: &Path) -> Result<Vec<SummaryRow>> {
    let file = ResultFile::read(path)?;
    let detector = file.strs(&m::DETECTOR)?;
    let (gamma, n_c) = (file.f64s_full(&m::GAMMA)?, file.u64s(&m::N_C)?);
    let (runs, fault_runs, diverged) = (
        file.u64s(&m::RUNS)?,
        file.u64s(&m::FAULT_RUNS)?,
        file.u64s(&m::DIVERGED)?,
    );
    let (fa_runs, missed, episodes) = (
        file.u64s(&m::FA_RUNS)?,
        file.u64s(&m::MISSED)?,
        file.u64s(&m::FA_EPISODES)?,
    );
    let interval = |p: &ColumnSpec,
                    lo: &ColumnSpec,
                    hi: &ColumnSpec|
     -> Result<Vec<Option<(f64, f64, f64)>>> {
        let (p, lo, hi) = (file.f64s(p)?, file.f64s(lo)?, file.f64s(hi)?);
        Ok((0..p.len())
            .map(|i| Some((p[i]?, lo[i]?, hi[i]?)))
            .collect())
    };
    let (fa, md) = (
        interval(&m::FA_PROB, &m::FA_LO, &m::FA_HI)?,
        interval(&m::MD_PROB, &m::MD_LO, &m::MD_HI)?,
    );
    let lat: Vec<Vec<Option<f64>>> = [m::LAT_P50, m::LAT_P95, m::LAT_P99, m::LAT_MAX]
        .iter()
        .map(|c| file.f64s(c))
        .collect::<Result<_>>()?;
    let hours = file.f64s_full(&m::HEALTHY_HOURS)?;
    (0..gamma.len())
        .map(|i| {
            let name = detector[i].as_deref().unwrap_or("");
            let detector = DetectorName::new(name).map_err(|why| ResultsError::Column {
                file: path.display().to_string(),
                column: m::DETECTOR.name().to_owned(),
                problem: why,
            })?;
            let n_c = u32::try_from(n_c[i]).map_err(|_| ResultsError::Column {
                file: path.display().to_string(),
                column: m::N_C.name().to_owned(),
                problem: "n_c out of range".into(),
            })?;
            Ok(SummaryRow {
                detector,
                gamma: gamma[i],
                n_c,
                runs: runs[i],
                fault_runs: fault_runs[i],
                diverged: diverged[i],
                fa_runs: fa_runs[i],
                fa: fa[i],
                missed: missed[i],
                md: md[i],
                latency: (|| Some([lat[0][i]?, lat[1][i]?, lat[2][i]?, lat[3][i]?]))(),
                fa_episodes: episodes[i],
                healthy_hours: hours[i],
            })
        })
        .collect()
}
