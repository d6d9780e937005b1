//! The tables of a sensitivity study (`eha-mc sensitivity`): the Sobol indices, and every
//! evaluation of the Saltelli design. Column definitions are in [`crate::schema::sobol`].

use eha_sens::Matrix;
use eha_sens::eha::{Study, StudyOutcome};
use eha_store::{Metadata, Table};

use crate::schema::sobol as c;
use crate::tables::study_metadata;

/// The method, as the files and the printout name it.
pub const METHOD: &str = "Sobol indices: Saltelli design (A, B and A_B^i from one \
    Owen-scrambled Sobol sequence, sobol_burley), first order by Saltelli et al. 2010, total \
    by Jansen 1999, 95 % bootstrap percentile intervals over the base rows (rows resampled as \
    if independent: conservative under a Sobol design); factors independent, drawn by their \
    campaign distributions";

/// The footer of the files: the campaign's, with the method, the objective, the design.
pub fn sobol_metadata(study: &Study, bootstrap: usize, seed: u64) -> Metadata {
    let problem = study.problem();
    let mut meta = study_metadata(study.campaign());
    meta.push(("eha_mc.method".into(), METHOD.into()));
    meta.push(("eha_mc.objective".into(), objective(study)));
    meta.push((
        "eha_mc.objective_kind".into(),
        crate::worst::objective_kind(problem).into(),
    ));
    meta.push(("eha_mc.noise".into(), study.noise.describe().into()));
    meta.push(("eha_mc.base_rows".into(), study.design.n.to_string()));
    meta.push(("eha_mc.design_seed".into(), study.design.seed.to_string()));
    meta.push(("eha_mc.bootstrap".into(), bootstrap.to_string()));
    meta.push(("eha_mc.bootstrap_seed".into(), seed.to_string()));
    meta.push(("eha_mc.factors".into(), study.factors().join("; ")));
    meta
}

/// What the indices split the variance of, as a sentence.
pub fn objective(study: &Study) -> String {
    use eha_worst::eha::Target;
    let names: Vec<&str> = study.detectors.iter().map(|(n, _)| n.as_str()).collect();
    match &study.problem().target {
        Target::PeakRatio => format!(
            "the fault-free peak ratio (the smallest gamma free of false alarms at n_c = 1) of \
             {}",
            names.join(", ")
        ),
        Target::Latency { kind, gamma, n_c } => format!(
            "the detection latency of a {kind} fault at gamma {gamma}, n_c {n_c} (a miss counts \
             as the run's duration) of {}",
            names.join(", ")
        ),
    }
}

/// One row of `sobol_indices.parquet`: detector, factor, its indices, the detector's.
type IndexRow<'a> = (
    String,
    String,
    eha_sens::FactorIndices,
    &'a eha_sens::Indices,
);

/// `sobol_indices.parquet`: one row per (detector, factor), detectors in the study's order.
pub fn indices_table(study: &Study, outcome: &StudyOutcome) -> Table {
    let factors = study.factors();
    let mut rows: Vec<IndexRow> = Vec::new();
    for ((name, _), ix) in study.detectors.iter().zip(&outcome.indices) {
        for (factor, f) in factors.iter().zip(&ix.factors) {
            rows.push((name.clone(), factor.clone(), *f, ix));
        }
    }
    let f64s = |get: &dyn Fn(&IndexRow) -> f64| rows.iter().map(get).collect::<Vec<f64>>();
    Table {
        columns: vec![
            c::DETECTOR.column(rows.iter().map(|r| r.0.clone()).collect::<Vec<_>>()),
            c::FACTOR.column(rows.iter().map(|r| r.1.clone()).collect::<Vec<_>>()),
            c::FIRST.column(f64s(&|r| r.2.first.value)),
            c::FIRST_LO.column(f64s(&|r| r.2.first.lo)),
            c::FIRST_HI.column(f64s(&|r| r.2.first.hi)),
            c::TOTAL.column(f64s(&|r| r.2.total.value)),
            c::TOTAL_LO.column(f64s(&|r| r.2.total.lo)),
            c::TOTAL_HI.column(f64s(&|r| r.2.total.hi)),
            c::MEAN.column(f64s(&|r| r.3.mean)),
            c::VARIANCE.column(f64s(&|r| r.3.variance)),
            c::ROWS.column(rows.iter().map(|r| r.3.rows as u64).collect::<Vec<_>>()),
        ],
    }
}

/// `sobol_runs.parquet`: one row per evaluation, in the design's order.
pub fn runs_table(study: &Study, outcome: &StudyOutcome) -> Table {
    let e = &outcome.evaluations;
    let factors = study.factors();
    let mut columns = vec![
        c::EVALUATION.column((0..e.len() as u64).collect::<Vec<_>>()),
        c::MATRIX.column(
            e.iter()
                .map(|e| e.point.matrix.name().to_owned())
                .collect::<Vec<_>>(),
        ),
        c::ROW.column(e.iter().map(|e| e.point.row as u64).collect::<Vec<_>>()),
        c::SWAPPED.column(
            e.iter()
                .map(|e| match e.point.matrix {
                    Matrix::AB(i) => Some(factors[i].clone()),
                    _ => None,
                })
                .collect::<Vec<_>>(),
        ),
    ];
    let names = study.problem().domain.names();
    for (j, name) in names.iter().enumerate() {
        columns.push(
            c::U.of(name)
                .column(e.iter().map(|e| e.point.u[j]).collect::<Vec<_>>()),
        );
    }
    for (j, name) in names.iter().enumerate() {
        columns.push(
            c::X.of(name)
                .column(e.iter().map(|e| e.values[j]).collect::<Vec<_>>()),
        );
    }
    columns.extend([
        c::NOISE_SEED.column(e.iter().map(|e| e.noise_seed).collect::<Vec<_>>()),
        c::DIVERGED.column(e.iter().map(|e| e.diverged.is_some()).collect::<Vec<_>>()),
        c::DIVERGED_REASON.column(e.iter().map(|e| e.diverged.clone()).collect::<Vec<_>>()),
    ]);
    for (k, (name, _)) in study.detectors.iter().enumerate() {
        columns.push(
            c::VALUE
                .of(name)
                .column(e.iter().map(|e| e.objective[k]).collect::<Vec<_>>()),
        );
    }
    Table { columns }
}

/// One factor's indices as a file holds them.
#[derive(Debug, Clone, PartialEq)]
pub struct FactorRow {
    pub factor: String,
    /// (value, low, high).
    pub first: (f64, f64, f64),
    pub total: (f64, f64, f64),
}

/// A sensitivity study read back from its folder, as a report shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct SobolSummary {
    /// `peak-ratio` or `latency`.
    pub objective_kind: String,
    pub objective: String,
    pub noise: String,
    pub base_rows: u64,
    /// Per detector, in the file's order: its factors' indices.
    pub detectors: Vec<(String, Vec<FactorRow>)>,
}

/// Read `DIR/sobol_indices.parquet`.
pub fn read_sobol(dir: &std::path::Path) -> crate::error::Result<SobolSummary> {
    let path = dir.join("sobol_indices.parquet");
    let not_ours = |what: &str| crate::ResultsError::Folder {
        folder: dir.to_owned(),
        message: format!(
            "{}: {what}; give the output folder of `eha-mc sensitivity`",
            dir.display()
        ),
    };
    if !path.exists() {
        return Err(not_ours("no sobol_indices.parquet"));
    }
    let file = crate::ResultFile::read(&path)?;
    let meta = |key: &str| {
        file.meta(key)
            .map(str::to_owned)
            .ok_or_else(|| not_ours(&format!("no `{key}` in its footer")))
    };
    let detector = file.strs(&c::DETECTOR)?;
    let factor = file.strs(&c::FACTOR)?;
    let col = |spec: &crate::schema::ColumnSpec| file.f64s_full(spec);
    let (s, s_lo, s_hi) = (col(&c::FIRST)?, col(&c::FIRST_LO)?, col(&c::FIRST_HI)?);
    let (t, t_lo, t_hi) = (col(&c::TOTAL)?, col(&c::TOTAL_LO)?, col(&c::TOTAL_HI)?);
    let mut detectors: Vec<(String, Vec<FactorRow>)> = Vec::new();
    for i in 0..detector.len() {
        let name = detector[i].clone().unwrap_or_default();
        let row = FactorRow {
            factor: factor[i].clone().unwrap_or_default(),
            first: (s[i], s_lo[i], s_hi[i]),
            total: (t[i], t_lo[i], t_hi[i]),
        };
        match detectors.last_mut() {
            Some((last, rows)) if *last == name => rows.push(row),
            _ => detectors.push((name, vec![row])),
        }
    }
    if detectors.is_empty() {
        return Err(not_ours("its sobol_indices.parquet holds no indices"));
    }
    Ok(SobolSummary {
        objective_kind: meta("eha_mc.objective_kind")?,
        objective: meta("eha_mc.objective")?,
        noise: meta("eha_mc.noise")?,
        base_rows: meta("eha_mc.base_rows")?
            .parse()
            .map_err(|_| not_ours("its footer's base_rows is not a number"))?,
        detectors,
    })
}
