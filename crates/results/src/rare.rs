//! The tables of a rare-event estimate (`eha-mc rare`): every run with its coordinates,
//! values, score and weight; every stage with its proposal; the estimate. Column definitions
//! are in [`crate::schema::rare`].

use eha_rare::ce::{self, Outcome, Settings};
use eha_rare::eha::{FalseAlarm, RunFacts};
use eha_store::{Metadata, Table};

use crate::schema::rare as c;
use crate::tables::{INTERVAL_METHOD_KEY, study_metadata};

/// The footer of the files: the campaign's, with the method and the event.
pub fn rare_metadata(problem: &FalseAlarm, settings: &Settings) -> Metadata {
    let mut meta = study_metadata(problem.campaign());
    meta.push((
        "eha_mc.method".into(),
        ce::method(1 + settings.starts.len(), settings.defensive),
    ));
    meta.push(("eha_mc.assumptions".into(), ce::ASSUMPTIONS.into()));
    meta.push((INTERVAL_METHOD_KEY.into(), ce::INTERVAL_METHOD.into()));
    meta.push((
        "eha_mc.event".into(),
        format!(
            "a fault-free run false-alarms: detector {}, gamma {}, n_c {}",
            problem.detector_name, problem.gamma, problem.n_c
        ),
    ));
    meta
}

/// `rare_runs.parquet`: one row per run, in run-id order.
pub fn rare_runs_table(problem: &FalseAlarm, outcome: &Outcome<RunFacts>) -> Table {
    let points = &outcome.points;
    let last = outcome.levels.len() as u32;
    let gamma = problem.gamma;
    let mut columns = vec![
        c::RUN_ID.column(points.iter().map(|p| p.run_id).collect::<Vec<_>>()),
        c::STAGE.column(points.iter().map(|p| p.stage).collect::<Vec<_>>()),
        c::FINAL.column(points.iter().map(|p| p.stage == last).collect::<Vec<_>>()),
        c::LOG_WEIGHT.column(points.iter().map(|p| p.log_weight).collect::<Vec<_>>()),
        c::WEIGHT.column(points.iter().map(|p| p.weight()).collect::<Vec<_>>()),
        c::SCORE.column(
            points
                .iter()
                .map(|p| p.score.is_finite().then_some(p.score))
                .collect::<Vec<_>>(),
        ),
        c::FALSE_ALARM.column(points.iter().map(|p| p.score >= gamma).collect::<Vec<_>>()),
    ];
    for (j, key) in problem.keys(true).iter().enumerate() {
        columns.push(
            c::Z.of(key)
                .column(points.iter().map(|p| p.z[j]).collect::<Vec<_>>()),
        );
    }
    for (i, key) in problem.keys(false).iter().enumerate() {
        columns.push(
            c::X.of(key)
                .column(points.iter().map(|p| p.extra.values[i]).collect::<Vec<_>>()),
        );
    }
    columns.extend([
        c::NOISE_SEED.column(
            points
                .iter()
                .map(|p| p.extra.noise_seed)
                .collect::<Vec<_>>(),
        ),
        c::DIVERGED.column(
            points
                .iter()
                .map(|p| p.extra.diverged.is_some())
                .collect::<Vec<_>>(),
        ),
        c::DIVERGED_REASON.column(
            points
                .iter()
                .map(|p| p.extra.diverged.clone())
                .collect::<Vec<_>>(),
        ),
        c::HEALTHY_TIME_S.column(
            points
                .iter()
                .map(|p| p.extra.healthy_time)
                .collect::<Vec<_>>(),
        ),
    ]);
    Table { columns }
}

/// `rare_levels.parquet`: one row per adaptive level (every chain's, in order) with the
/// proposal its runs were drawn from, then one row per component of the final mixture.
pub fn rare_levels_table(
    problem: &FalseAlarm,
    outcome: &Outcome<RunFacts>,
    settings: &Settings,
) -> Table {
    let levels = &outcome.levels;
    let mixture = &outcome.mixture;
    let last = levels.len() as u32;
    let chains = 1 + settings.starts.len();
    // Hits of the final stage, per component.
    let mut hits = vec![0u64; mixture.components.len()];
    for p in outcome.points.iter().filter(|p| p.stage == last) {
        if p.score >= problem.gamma {
            hits[mixture.component_of(p.run_id)] += 1;
        }
    }
    let finals = mixture.components.iter().enumerate();
    let proposals: Vec<&eha_rare::ce::Proposal> = levels
        .iter()
        .map(|l| &l.drawn_from)
        .chain(mixture.components.iter().map(|(_, p)| p))
        .collect();
    let final_runs = mixture.runs() as f64;
    let mut columns = vec![
        c::STAGE.column(
            levels
                .iter()
                .enumerate()
                .map(|(i, _)| i as u32)
                .chain(mixture.components.iter().map(|_| last))
                .collect::<Vec<_>>(),
        ),
        c::CHAIN.column(
            levels
                .iter()
                .map(|l| l.chain)
                .chain(finals.clone().map(|(k, _)| k.min(chains) as u32))
                .collect::<Vec<_>>(),
        ),
        c::SHARE.column(
            levels
                .iter()
                .map(|_| None)
                .chain(
                    finals
                        .clone()
                        .map(|(_, (n, _))| Some(*n as f64 / final_runs)),
                )
                .collect::<Vec<_>>(),
        ),
        c::THRESHOLD.column(
            levels
                .iter()
                .map(|l| l.threshold)
                .chain(finals.clone().map(|_| problem.gamma))
                .collect::<Vec<_>>(),
        ),
        c::RUNS.column(
            levels
                .iter()
                .map(|_| settings.runs_per_level)
                .chain(finals.clone().map(|(_, (n, _))| *n))
                .collect::<Vec<_>>(),
        ),
        c::ELITE.column(
            levels
                .iter()
                .map(|l| l.elite)
                .chain(hits.iter().copied())
                .collect::<Vec<_>>(),
        ),
        c::RHO.column(
            levels
                .iter()
                .map(|l| l.rho)
                .chain(finals.map(|(k, (n, _))| hits[k] as f64 / (*n).max(1) as f64))
                .collect::<Vec<_>>(),
        ),
    ];
    let tilted = problem.keys(true);
    for (j, key) in tilted.iter().enumerate() {
        columns.push(
            c::MEAN
                .of(key)
                .column(proposals.iter().map(|p| p.mean[j]).collect::<Vec<_>>()),
        );
    }
    for (j, key) in tilted.iter().enumerate() {
        columns.push(
            c::SD
                .of(key)
                .column(proposals.iter().map(|p| p.sd[j]).collect::<Vec<_>>()),
        );
    }
    Table { columns }
}

/// Final-stage runs that diverged.
pub fn diverged_final_runs(outcome: &Outcome<RunFacts>) -> u64 {
    let last = outcome.levels.len() as u32;
    outcome
        .points
        .iter()
        .filter(|p| p.stage == last && p.extra.diverged.is_some())
        .count() as u64
}

/// `rare_summary.parquet`: the estimate and the final proposal it was drawn from, in one row.
pub fn rare_summary_table(
    problem: &FalseAlarm,
    outcome: &Outcome<RunFacts>,
    settings: &Settings,
) -> Table {
    let e = &outcome.estimate;
    let mut columns = vec![
        c::DETECTOR.column(vec![problem.detector_name.clone()]),
        c::GAMMA.column(vec![problem.gamma]),
        c::N_C.column(vec![problem.n_c]),
        c::P.column(vec![e.p]),
        c::STD_ERROR.column(vec![e.std_error]),
        c::LO.column(vec![e.interval.map(|i| i.0)]),
        c::HI.column(vec![e.interval.map(|i| i.1)]),
        c::HITS.column(vec![e.hits]),
        c::FINAL_RUNS.column(vec![e.runs]),
        c::TOTAL_RUNS.column(vec![outcome.total_runs()]),
        c::LEVELS.column(vec![outcome.levels.len() as u32]),
        c::REACHED.column(vec![outcome.reached]),
        c::ESS.column(vec![e.ess]),
        c::HIT_ESS.column(vec![e.hit_ess]),
        c::DIVERGED_RUNS.column(vec![diverged_final_runs(outcome)]),
        c::SCORE_FLOOR.column(vec![problem.floor]),
        c::SEED.column(vec![settings.seed]),
        c::RHO.column(vec![settings.rho]),
        c::RUNS_PER_LEVEL.column(vec![settings.runs_per_level]),
        c::ADAPT_SCALE.column(vec![settings.adapt_scale]),
        c::CHAINS.column(vec![1 + settings.starts.len() as u32]),
        c::DEFENSIVE.column(vec![settings.defensive]),
        c::METHOD.column(vec![ce::method(
            1 + settings.starts.len(),
            settings.defensive,
        )]),
        c::INTERVAL_METHOD.column(vec![ce::INTERVAL_METHOD.to_owned()]),
    ];
    let tilted = problem.keys(true);
    let proposal = &outcome.proposal;
    for (j, key) in tilted.iter().enumerate() {
        columns.push(c::MEAN.of(key).column(vec![proposal.mean[j]]));
    }
    for (j, key) in tilted.iter().enumerate() {
        columns.push(c::SD.of(key).column(vec![proposal.sd[j]]));
    }
    Table { columns }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::{mismatch, rare_levels_columns, rare_runs_columns, rare_summary_columns};
    use eha_campaign::Campaign;
    use eha_rare::ce::cross_entropy;

    const SMALL: &str = r#"
        name = "small"
        seed = 3
        runs = 10
        duration_s = 4.0
        [simulation]
        plant = "reduced"
        [load]
        f_0 = { dist = "uniform", min = -60.0, max = 60.0 }
        [command]
        amplitude = { dist = "uniform", min = 0.05, max = 0.2 }
        period = { dist = "choice", values = [2.0, 4.0] }
        [fault.mix]
        none = 1.0
        jam = 1.0
    "#;

    #[test]
    fn the_writers_columns_are_the_schemas() {
        let campaign = Campaign::parse(SMALL, std::path::Path::new("small.toml")).unwrap();
        let problem = FalseAlarm::new(campaign, "pi", 0.9, 1, 0.3).unwrap();
        let settings = Settings {
            runs_per_level: 32,
            final_runs: 32,
            seed: 1,
            ..Settings::default()
        };
        let outcome = cross_entropy(&settings, problem.dim(), problem.gamma, &|d| {
            problem.score(d)
        })
        .unwrap();
        let all = problem.keys(false);
        let tilted = problem.keys(true);
        assert_eq!(all, ["load.f_0", "command.amplitude", "command.period"]);
        let runs = rare_runs_table(&problem, &outcome);
        assert_eq!(mismatch(&rare_runs_columns(&all, &tilted), &runs), None);
        assert_eq!(runs.num_rows() as u64, outcome.total_runs());
        let levels = rare_levels_table(&problem, &outcome, &settings);
        assert_eq!(mismatch(&rare_levels_columns(&tilted), &levels), None);
        assert_eq!(levels.num_rows(), outcome.levels.len() + 1);
        let summary = rare_summary_table(&problem, &outcome, &settings);
        assert_eq!(mismatch(&rare_summary_columns(&tilted), &summary), None);
        runs.validate().unwrap();
        levels.validate().unwrap();
        summary.validate().unwrap();
    }
}

/// A rare-event estimate read back from a folder of `eha-mc rare`, as a report draws it.
#[derive(Debug, Clone, PartialEq)]
pub struct RareSummary {
    pub detector: String,
    pub gamma: f64,
    pub n_c: u32,
    /// P(false alarm) per fault-free run.
    pub p: f64,
    /// Its 95 % interval; `None` without a hit.
    pub interval: Option<(f64, f64)>,
    pub hit_ess: f64,
    pub reached: bool,
    pub total_runs: u64,
    /// The campaign's name (footer `eha_mc.campaign`), to say which box it is of.
    pub campaign: String,
}

/// Read `DIR/rare_summary.parquet`.
pub fn read_rare_summary(dir: &std::path::Path) -> crate::error::Result<RareSummary> {
    let path = dir.join("rare_summary.parquet");
    if !path.exists() {
        return Err(crate::ResultsError::Folder {
            folder: dir.to_owned(),
            message: format!(
                "{} holds no rare_summary.parquet: give the output folder of `eha-mc rare`",
                dir.display()
            ),
        });
    }
    let file = crate::ResultFile::read(&path)?;
    let one = |name: &str, n: usize| {
        if n == 1 {
            Ok(())
        } else {
            Err(crate::ResultsError::Column {
                file: path.display().to_string(),
                column: name.to_owned(),
                problem: format!("{n} rows, not the one row of an estimate"),
            })
        }
    };
    let detector = file.strs(&c::DETECTOR)?;
    one(c::DETECTOR.name(), detector.len())?;
    let first = |v: Vec<Option<f64>>| v[0];
    let (lo, hi) = (first(file.f64s(&c::LO)?), first(file.f64s(&c::HI)?));
    Ok(RareSummary {
        detector: detector[0].clone().unwrap_or_default(),
        gamma: file.f64s_full(&c::GAMMA)?[0],
        n_c: file.u64s(&c::N_C)?[0] as u32,
        p: file.f64s_full(&c::P)?[0],
        interval: lo.zip(hi),
        hit_ess: file.f64s_full(&c::HIT_ESS)?[0],
        reached: file.bools(&c::REACHED)?[0].unwrap_or(false),
        total_runs: file.u64s(&c::TOTAL_RUNS)?[0],
        campaign: file.meta("eha_mc.campaign").unwrap_or("").to_owned(),
    })
}
