//! The table of a worst-case search (`eha-mc worst-case`): every evaluation with its
//! coordinates, values and value. Column definitions are in [`crate::schema::worst`].

use eha_store::{Metadata, Table};
use eha_worst::Outcome;
use eha_worst::eha::{RunFacts, WorstCase};

use crate::schema::worst as c;
use crate::tables::study_metadata;

/// The footer of the files: the campaign's, with the method, the objective, the noise and
/// the box.
pub fn worst_metadata(problem: &WorstCase, method: &str) -> Metadata {
    let mut meta = study_metadata(problem.campaign());
    meta.push(("eha_mc.method".into(), method.into()));
    meta.push(("eha_mc.objective".into(), objective(problem)));
    meta.push(("eha_mc.detector".into(), problem.detector_name.clone()));
    meta.push((
        "eha_mc.objective_kind".into(),
        objective_kind(problem).into(),
    ));
    meta.push(("eha_mc.noise".into(), noise(problem).into()));
    let axes: Vec<String> = problem
        .domain
        .quantities
        .iter()
        .map(|q| format!("{}: {}", q.name, q.axis.describe()))
        .collect();
    meta.push(("eha_mc.box".into(), axes.join("; ")));
    meta
}

/// What was maximised, as a sentence.
pub fn objective(problem: &WorstCase) -> String {
    use eha_worst::eha::Target;
    match &problem.target {
        Target::PeakRatio => format!(
            "the fault-free peak ratio of detector {} (the smallest gamma free of false alarms \
             at n_c = 1)",
            problem.detector_name
        ),
        Target::Latency { kind, gamma, n_c } => format!(
            "the detection latency of a {kind} fault by detector {} at gamma {gamma}, n_c \
             {n_c} (a miss counts as the run's duration)",
            problem.detector_name
        ),
    }
}

/// What was maximised, as the option names it: `peak-ratio` or `latency`.
pub fn objective_kind(problem: &WorstCase) -> &'static str {
    match problem.target {
        eha_worst::eha::Target::PeakRatio => "peak-ratio",
        eha_worst::eha::Target::Latency { .. } => "latency",
    }
}

/// The noise treatment, as a sentence.
pub fn noise(problem: &WorstCase) -> &'static str {
    match problem.noise {
        eha_worst::eha::Noise::Fixed => {
            "common random numbers: every candidate has the sensor-noise realisation of the \
             campaign's run 0 (its noise seed from the campaign's seed), sigma_y a coordinate"
        }
        eha_worst::eha::Noise::Off => "off: sigma_y = 0",
    }
}

/// `worst_history.parquet`: one row per evaluation, in evaluation order.
pub fn worst_history_table(problem: &WorstCase, outcome: &Outcome<RunFacts>) -> Table {
    let h = &outcome.history;
    let mut best = f64::NEG_INFINITY;
    let best_so_far: Vec<f64> = h
        .iter()
        .map(|e| {
            best = best.max(e.value);
            best
        })
        .collect();
    let mut columns = vec![
        c::EVALUATION.column(h.iter().map(|e| e.index).collect::<Vec<_>>()),
        c::GENERATION.column(h.iter().map(|e| e.generation).collect::<Vec<_>>()),
        c::VALUE.column(h.iter().map(|e| e.value).collect::<Vec<_>>()),
        c::BEST_SO_FAR.column(best_so_far),
        c::WORST.column((0..h.len()).map(|i| i == outcome.best).collect::<Vec<_>>()),
    ];
    let names = problem.domain.names();
    for (j, name) in names.iter().enumerate() {
        columns.push(
            c::U.of(name)
                .column(h.iter().map(|e| e.point[j]).collect::<Vec<_>>()),
        );
    }
    for (j, name) in names.iter().enumerate() {
        columns.push(
            c::X.of(name)
                .column(h.iter().map(|e| e.facts.values[j]).collect::<Vec<_>>()),
        );
    }
    columns.extend([
        c::NOISE_SEED.column(h.iter().map(|e| e.facts.noise_seed).collect::<Vec<_>>()),
        c::DIVERGED.column(
            h.iter()
                .map(|e| e.facts.diverged.is_some())
                .collect::<Vec<_>>(),
        ),
        c::DIVERGED_REASON.column(
            h.iter()
                .map(|e| e.facts.diverged.clone())
                .collect::<Vec<_>>(),
        ),
        c::ENGAGED.column(h.iter().map(|e| e.facts.engaged).collect::<Vec<_>>()),
        c::DETECTED.column(h.iter().map(|e| e.facts.detected).collect::<Vec<_>>()),
    ]);
    Table { columns }
}

/// A worst-case search read back from its folder, as a report shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct WorstSummary {
    pub detector: String,
    /// `peak-ratio` or `latency`.
    pub objective_kind: String,
    /// The objective as a sentence.
    pub objective: String,
    pub method: String,
    pub noise: String,
    pub evaluations: u64,
    /// The worst value found, and the evaluation that found it.
    pub value: f64,
    pub at: u64,
    /// The worst scenario: each searched quantity (campaign key) with its value.
    pub scenario: Vec<(String, f64)>,
}

/// Read `DIR/worst_history.parquet`.
pub fn read_worst(dir: &std::path::Path) -> crate::error::Result<WorstSummary> {
    let path = dir.join("worst_history.parquet");
    let not_ours = |what: &str| crate::ResultsError::Folder {
        folder: dir.to_owned(),
        message: format!(
            "{}: {what}; give the output folder of `eha-mc worst-case`",
            dir.display()
        ),
    };
    if !path.exists() {
        return Err(not_ours("no worst_history.parquet"));
    }
    let file = crate::ResultFile::read(&path)?;
    let meta = |key: &str| {
        file.meta(key)
            .map(str::to_owned)
            .ok_or_else(|| not_ours(&format!("no `{key}` in its footer (an older search?)")))
    };
    let worst = file.bools(&c::WORST)?;
    let Some(i) = worst.iter().position(|w| *w == Some(true)) else {
        return Err(not_ours("no evaluation is marked as the worst"));
    };
    let scenario = file
        .table
        .columns
        .iter()
        .filter_map(|col| {
            let name = col.name.strip_prefix(c::X.prefix)?;
            let eha_store::ColumnData::F64(v) = &col.data else {
                return None;
            };
            // The column names the quantity with `_` for `.` once (`x_load_f_0`); the
            // footer's box says which, in order.
            Some((name.to_owned(), v[i]))
        })
        .collect::<Vec<_>>();
    let keys: Vec<String> = meta("eha_mc.box")?
        .split("; ")
        .filter_map(|axis| axis.split(':').next().map(str::to_owned))
        .collect();
    let scenario = if keys.len() == scenario.len() {
        keys.into_iter()
            .zip(scenario)
            .map(|(k, (_, v))| (k, v))
            .collect()
    } else {
        scenario
    };
    Ok(WorstSummary {
        detector: meta("eha_mc.detector")?,
        objective_kind: meta("eha_mc.objective_kind")?,
        objective: meta("eha_mc.objective")?,
        method: meta("eha_mc.method")?,
        noise: meta("eha_mc.noise")?,
        evaluations: worst.len() as u64,
        value: file.f64s_full(&c::VALUE)?[i],
        at: file.u64s(&c::EVALUATION)?[i],
        scenario,
    })
}
