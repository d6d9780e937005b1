//! The table of a worst-case search (`eha-mc worst-case`): every evaluation with its
//! coordinates, values and value. Column definitions are in [`crate::schema::worst`].

use eha_store::{Metadata, Table};
use eha_worst::Outcome;
use eha_worst::eha::{RunFacts, WorstCase};

use crate::schema::worst as c;
use crate::tables::metadata;

/// The footer of the files: the campaign's, with the method, the objective, the noise and
/// the box.
pub fn worst_metadata(problem: &WorstCase, method: &str) -> Metadata {
    let mut meta = metadata(problem.campaign());
    meta.retain(|(k, _)| k != "eha_mc.interval_method" && k != "eha_mc.percentile_method");
    meta.push(("eha_mc.method".into(), method.into()));
    meta.push(("eha_mc.objective".into(), objective(problem)));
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
    let names: Vec<&str> = problem
        .domain
        .quantities
        .iter()
        .map(|q| q.name.as_str())
        .collect();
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
