//! Reading result files back: the summary as rows, and typed columns of any table.

use std::path::Path;

use anyhow::{Context, Result, bail};
use eha_campaign::SummaryRow;
use eha_sim::DetectorId;
use eha_store::{ColumnData, Metadata, Table};

/// A result file read back, with its name for messages.
pub struct Loaded {
    pub table: Table,
    pub metadata: Metadata,
    name: String,
}

impl Loaded {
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

    fn data(&self, name: &str) -> Result<&ColumnData> {
        self.table
            .column(name)
            .map(|c| &c.data)
            .with_context(|| format!("{}: no column `{name}`", self.name))
    }

    /// A float column, nulls as `None`.
    pub fn f64s(&self, name: &str) -> Result<Vec<Option<f64>>> {
        match self.data(name)? {
            ColumnData::F64(v) => Ok(v.iter().copied().map(Some).collect()),
            ColumnData::OptF64(v) => Ok(v.clone()),
            other => bail!(
                "{}: column `{name}` holds {}, not f64",
                self.name,
                other.type_name()
            ),
        }
    }

    /// A float column without nulls.
    pub fn f64s_full(&self, name: &str) -> Result<Vec<f64>> {
        self.f64s(name)?
            .into_iter()
            .collect::<Option<_>>()
            .with_context(|| format!("{}: column `{name}` has nulls", self.name))
    }

    pub fn bools(&self, name: &str) -> Result<Vec<Option<bool>>> {
        match self.data(name)? {
            ColumnData::Bool(v) => Ok(v.iter().copied().map(Some).collect()),
            ColumnData::OptBool(v) => Ok(v.clone()),
            other => bail!(
                "{}: column `{name}` holds {}, not bool",
                self.name,
                other.type_name()
            ),
        }
    }

    pub fn strs(&self, name: &str) -> Result<Vec<Option<String>>> {
        match self.data(name)? {
            ColumnData::Str(v) => Ok(v.iter().cloned().map(Some).collect()),
            ColumnData::OptStr(v) => Ok(v.clone()),
            other => bail!(
                "{}: column `{name}` holds {}, not text",
                self.name,
                other.type_name()
            ),
        }
    }

    pub fn u64s(&self, name: &str) -> Result<Vec<u64>> {
        match self.data(name)? {
            ColumnData::U64(v) => Ok(v.clone()),
            ColumnData::U32(v) => Ok(v.iter().map(|&x| u64::from(x)).collect()),
            other => bail!(
                "{}: column `{name}` holds {}, not an integer",
                self.name,
                other.type_name()
            ),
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
    let file = Loaded::read(path)?;
    let detector = file.strs("detector")?;
    let (gamma, n_c) = (file.f64s_full("gamma")?, file.u64s("n_c")?);
    let (runs, fault_runs, diverged) = (
        file.u64s("runs")?,
        file.u64s("fault_runs")?,
        file.u64s("diverged")?,
    );
    let (fa_runs, missed, episodes) = (
        file.u64s("fa_runs")?,
        file.u64s("missed")?,
        file.u64s("fa_episodes")?,
    );
    let interval = |p: &str, lo: &str, hi: &str| -> Result<Vec<Option<(f64, f64, f64)>>> {
        let (p, lo, hi) = (file.f64s(p)?, file.f64s(lo)?, file.f64s(hi)?);
        Ok((0..p.len())
            .map(|i| Some((p[i]?, lo[i]?, hi[i]?)))
            .collect())
    };
    let (fa, md) = (
        interval("fa_prob", "fa_lo", "fa_hi")?,
        interval("md_prob", "md_lo", "md_hi")?,
    );
    let lat: Vec<Vec<Option<f64>>> = ["lat_p50", "lat_p95", "lat_p99", "lat_max"]
        .iter()
        .map(|c| file.f64s(c))
        .collect::<Result<_>>()?;
    let hours = file.f64s_full("healthy_hours")?;
    (0..gamma.len())
        .map(|i| {
            let name = detector[i].as_deref().unwrap_or("");
            let detector = DetectorId::from_name(name)
                .with_context(|| format!("{}: unknown detector `{name}`", path.display()))?;
            Ok(SummaryRow {
                detector,
                gamma: gamma[i],
                n_c: u32::try_from(n_c[i]).context("n_c out of range")?,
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
