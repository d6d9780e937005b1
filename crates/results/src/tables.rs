//! Turning run records, summaries and traces into the tables of an output folder, with the
//! footer metadata and the `campaign.toml` copy that go with them.

use std::path::Path;

use eha_campaign::{
    Campaign, INTERVAL_METHOD, PERCENTILE_METHOD, RunRecord, SOBOL_INTERVALS, STOP_INTERVAL_METHOD,
    Shard, SummaryRow,
};
use eha_plant::FaultKind;
use eha_sim::{DetectorName, Trace};
use eha_store::{Metadata, Table};

use crate::schema::{runs as r, scores as s, summary as m, trace as t};

/// Program name and version, recorded with every result. The workspace shares one version,
/// so this crate's is the program's.
pub const VERSION: &str = concat!("eha-mc ", env!("CARGO_PKG_VERSION"));

/// Metadata key of the program version.
pub const VERSION_KEY: &str = "eha_mc.version";
/// Metadata key of the resolved campaign file.
pub const CAMPAIGN_KEY: &str = "eha_mc.campaign_toml";
/// Metadata key of a shard's `I/N` (absent in the results of a whole campaign).
pub const SHARD_KEY: &str = "eha_mc.shard";
/// Metadata key of a trace's run id.
pub const RUN_ID_KEY: &str = "eha_mc.run_id";
/// Metadata key of a trace's alarm threshold.
pub const ALARM_THRESHOLD_KEY: &str = "eha_mc.alarm_threshold";

/// Metadata key of a stopping rule's interval method (only a campaign with `[stop]`).
pub const STOP_METHOD_KEY: &str = "eha_mc.stop_interval_method";
/// Metadata keys of the summary's interval and percentile methods, and of what the intervals
/// are on a quasi-random campaign ([`SOBOL_INTERVALS`], only a campaign with `sampling =
/// "sobol"`).
pub const INTERVAL_METHOD_KEY: &str = "eha_mc.interval_method";
pub const PERCENTILE_METHOD_KEY: &str = "eha_mc.percentile_method";
pub const INTERVAL_CAVEAT_KEY: &str = "eha_mc.interval_caveat";

/// Key-value metadata of every result file: program version, methods, resolved campaign;
/// for a quasi-random campaign also what its intervals are, and for a campaign with a
/// stopping rule the rule's interval method.
pub fn metadata(campaign: &Campaign) -> Metadata {
    let mut meta: Metadata = vec![
        (VERSION_KEY.into(), VERSION.into()),
        ("eha_mc.campaign".into(), campaign.name.clone()),
        (INTERVAL_METHOD_KEY.into(), INTERVAL_METHOD.into()),
        (PERCENTILE_METHOD_KEY.into(), PERCENTILE_METHOD.into()),
    ];
    if !campaign.spec.sampling.is_random() {
        meta.push((INTERVAL_CAVEAT_KEY.into(), SOBOL_INTERVALS.into()));
    }
    if campaign.stop.is_some() {
        meta.push((STOP_METHOD_KEY.into(), STOP_INTERVAL_METHOD.into()));
    }
    meta.push((CAMPAIGN_KEY.into(), campaign.resolved_toml()));
    meta
}

/// The metadata of a study's files (`rare`, `sensitivity`, `worst-case`) on `campaign`: the
/// campaign's, less its summary's interval and percentile methods and their caveat, which
/// describe files the study does not write (each study adds its own methods).
pub fn study_metadata(campaign: &Campaign) -> Metadata {
    let mut meta = metadata(campaign);
    meta.retain(|(k, _)| {
        ![
            INTERVAL_METHOD_KEY,
            PERCENTILE_METHOD_KEY,
            INTERVAL_CAVEAT_KEY,
        ]
        .contains(&k.as_str())
    });
    meta
}

/// The metadata of a shard's files (or a whole campaign's, for `None`).
pub fn shard_metadata(campaign: &Campaign, shard: Option<Shard>) -> Metadata {
    let mut meta = metadata(campaign);
    if let Some(s) = shard {
        meta.push((SHARD_KEY.into(), s.to_string()));
    }
    meta
}

/// The text of `DIR/campaign.toml`: the resolved campaign, headed by the program version and,
/// for a shard, which share of the runs it holds. A resumed campaign must match it exactly.
pub fn campaign_copy(campaign: &Campaign, shard: Option<Shard>) -> String {
    let share = shard.map_or_else(String::new, |s| {
        let ids = s.runs(campaign.runs);
        format!(
            "# Shard {s} of the campaign: runs {} to {} (end excluded); \
             merge the shards with `eha-mc summary` on the folder above.\n",
            ids.start, ids.end
        )
    });
    format!(
        "# Resolved campaign (every default written out), written by {VERSION}.\n{share}\n{}",
        campaign.resolved_toml()
    )
}

/// Write `DIR/campaign.toml` (see [`campaign_copy`]).
pub fn write_campaign_copy(
    out: &Path,
    campaign: &Campaign,
    shard: Option<Shard>,
) -> Result<(), eha_store::StoreError> {
    let text = campaign_copy(campaign, shard);
    eha_store::write_file_atomic(&out.join("campaign.toml"), text.as_bytes())
}

/// Metadata of a trace: that of its campaign, the run id and the alarms' threshold.
pub fn trace_metadata(campaign: &Campaign, run_id: u64) -> Metadata {
    let (gamma, n_c) = campaign
        .grid
        .points()
        .next()
        .expect("a validated grid is not empty");
    let mut meta = metadata(campaign);
    meta.push((RUN_ID_KEY.into(), run_id.to_string()));
    meta.push((
        ALARM_THRESHOLD_KEY.into(),
        format!("gamma = {gamma}, n_c = {n_c}"),
    ));
    meta
}

/// The trace as `trace.parquet`'s columns.
pub fn trace_table(trace: &Trace) -> Table {
    let mut columns = vec![
        t::T.column(trace.t.clone()),
        t::X_C.column(trace.x_c.clone()),
        t::X_R.column(trace.x_r.clone()),
        t::X.column(trace.x.clone()),
        t::V.column(trace.v.clone()),
        t::P.column(trace.p.clone()),
        t::Y.column(trace.y.clone()),
        t::F_AERO.column(trace.f_aero.clone()),
    ];
    for (i, id) in trace.detectors.iter().enumerate() {
        columns.push(t::F_HAT.of(id.as_str()).column(trace.f_hat[i].clone()));
    }
    columns.push(t::BOUND.column(trace.bound.clone()));
    for (i, id) in trace.detectors.iter().enumerate() {
        columns.push(t::ALARM.of(id.as_str()).column(trace.alarm[i].clone()));
    }
    columns.push(t::JAMMED.column(trace.jammed.clone()));
    columns.push(t::FAULT_ACTIVE.column(trace.fault_active.clone()));
    Table { columns }
}

/// `runs.parquet`: one row per run, every sampled value under the spec's symbol.
pub fn runs_table(
    records: &[RunRecord],
    detectors: &[DetectorName],
    confirmations: &[u32],
) -> Table {
    let f = |get: &dyn Fn(&RunRecord) -> f64| records.iter().map(get).collect::<Vec<_>>();
    let opt = |get: &dyn Fn(&RunRecord) -> Option<f64>| records.iter().map(get).collect::<Vec<_>>();
    let kind = |r: &RunRecord| r.scenario.fault.map(|f| f.kind);
    let jam = |r: &RunRecord| match kind(r) {
        Some(FaultKind::Jam {
            position,
            vibration,
        }) => Some((position, vibration)),
        _ => None,
    };
    let mut columns = vec![
        r::RUN_ID.column(records.iter().map(|r| r.run_id).collect::<Vec<_>>()),
        r::PLANT.column(
            records
                .iter()
                .map(|r| r.scenario.plant.name().to_owned())
                .collect::<Vec<_>>(),
        ),
        r::K_AERO.column(f(&|r| r.scenario.load.k_aero)),
        r::ALPHA.column(f(&|r| r.scenario.load.alpha)),
        r::F_0.column(f(&|r| r.scenario.load.f_0)),
        r::SIGMA_Y.column(f(&|r| r.scenario.sigma_y)),
        r::A.column(f(&|r| r.scenario.command.amplitude)),
        r::P_C.column(f(&|r| r.scenario.command.period)),
        r::R.column(f(&|r| r.scenario.params.r)),
        r::K_I.column(f(&|r| r.scenario.params.k_i)),
        r::K_EMF.column(f(&|r| r.scenario.params.k_emf)),
        r::D.column(f(&|r| r.scenario.params.d)),
        r::M.column(f(&|r| r.scenario.params.m)),
        r::S.column(f(&|r| r.scenario.params.s)),
        r::F_V.column(f(&|r| r.scenario.params.f_v)),
        r::K_DP.column(f(&|r| r.scenario.params.k_dp)),
        r::B.column(f(&|r| r.scenario.params.b)),
        r::V_0.column(f(&|r| r.scenario.params.v_0)),
        r::J.column(f(&|r| r.scenario.params.j)),
        r::K_L.column(f(&|r| r.scenario.params.k_l)),
        r::FAULT_KIND.column(
            records
                .iter()
                .map(|r| kind(r).map_or("none", |k| k.name()).to_owned())
                .collect::<Vec<_>>(),
        ),
        r::ONSET_S.column(opt(&|r| r.scenario.fault.map(|f| f.onset))),
        r::DURATION_S.column(opt(&|r| r.scenario.fault.map(|f| f.duration))),
        r::JAM_LOCK.column(
            records
                .iter()
                .map(|r| {
                    jam(r).map(|(p, _)| if p.is_some() { "position" } else { "onset" }.to_owned())
                })
                .collect::<Vec<_>>(),
        ),
        r::X_J.column(opt(&|r| jam(r).and_then(|(p, _)| p))),
        r::A_V.column(opt(&|r| jam(r).map(|(_, v)| v))),
        r::M_F.column(opt(&|r| match kind(r) {
            Some(FaultKind::Friction { multiplier }) => Some(multiplier),
            _ => None,
        })),
        r::F_X.column(opt(&|r| match kind(r) {
            Some(FaultKind::Force { force }) => Some(force),
            _ => None,
        })),
        r::ENGAGED_S.column(opt(&|r| r.outcome.engaged)),
        r::RELEASED_S.column(opt(&|r| r.outcome.released)),
        r::DIVERGED.column(
            records
                .iter()
                .map(|r| r.outcome.diverged.is_some())
                .collect::<Vec<_>>(),
        ),
        r::DIVERGED_REASON.column(
            records
                .iter()
                .map(|r| r.outcome.diverged.map(|d| d.reason.to_string()))
                .collect::<Vec<_>>(),
        ),
        r::DIVERGED_AT_S.column(opt(&|r| r.outcome.diverged.map(|d| d.t))),
        r::SAMPLES.column(
            records
                .iter()
                .map(|r| r.outcome.samples)
                .collect::<Vec<_>>(),
        ),
        r::HEALTHY_TIME_S.column(f(&|r| r.outcome.healthy_time)),
        r::NOISE_SEED.column(
            records
                .iter()
                .map(|r| r.scenario.noise_seed)
                .collect::<Vec<_>>(),
        ),
    ];
    for (d, id) in detectors.iter().enumerate() {
        columns.push(
            r::PEAK_RATIO
                .of(id.as_str())
                .column(opt(&|r| r.outcome.detectors[d].peak_ratio)),
        );
    }
    for (d, id) in detectors.iter().enumerate() {
        for (c, &n_c) in confirmations.iter().enumerate() {
            columns.push(
                r::FA_GAMMA
                    .of(id.as_str(), n_c)
                    .column(opt(&|r| r.outcome.detectors[d].fa_gammas[c])),
            );
        }
    }
    Table { columns }
}

/// `scores.parquet`: one row per (run, detector, gamma, n_c).
pub fn scores_table(records: &[RunRecord]) -> Table {
    // One pass over the scores fills every column, with no table of row references first (a
    // chunk's scores are tens of MB on a fine grid).
    let rows: usize = records
        .iter()
        .flat_map(|r| &r.outcome.detectors)
        .map(|d| d.scores.len())
        .sum();
    let mut run_id = Vec::with_capacity(rows);
    let mut gamma = Vec::with_capacity(rows);
    let mut n_c = Vec::with_capacity(rows);
    let mut false_alarm = Vec::with_capacity(rows);
    let mut fa_episodes = Vec::with_capacity(rows);
    let mut fa_time = Vec::with_capacity(rows);
    let mut detected = Vec::with_capacity(rows);
    let mut latency = Vec::with_capacity(rows);
    let mut fall = Vec::with_capacity(rows);
    let mut clear = Vec::with_capacity(rows);
    for r in records {
        for d in &r.outcome.detectors {
            for score in &d.scores {
                run_id.push(r.run_id);
                gamma.push(score.gamma);
                n_c.push(score.n_c);
                false_alarm.push(score.false_alarm);
                fa_episodes.push(score.fa_episodes);
                fa_time.push(score.fa_time);
                detected.push(score.detected);
                latency.push(score.latency);
                fall.push(score.fall);
                clear.push(score.clear_after_release);
            }
        }
    }
    // A few names on many rows: no `String` per row.
    let detector = eha_store::Labels::from_texts(records.iter().flat_map(|r| {
        r.outcome
            .detectors
            .iter()
            .flat_map(|d| std::iter::repeat_n(d.id.as_str(), d.scores.len()))
    }));
    Table {
        columns: vec![
            s::RUN_ID.column(run_id),
            s::DETECTOR.column(detector),
            s::GAMMA.column(gamma),
            s::N_C.column(n_c),
            s::FALSE_ALARM.column(false_alarm),
            s::FA_EPISODES.column(fa_episodes),
            s::FA_TIME_S.column(fa_time),
            s::DETECTED.column(detected),
            s::LATENCY_S.column(latency),
            s::FALL_S.column(fall),
            s::OFF_AFTER_RELEASE_S.column(clear),
        ],
    }
}

/// `summary.parquet`: one row per (detector, gamma, n_c).
pub fn summary_table(rows: &[SummaryRow]) -> Table {
    let f = |get: &dyn Fn(&SummaryRow) -> f64| rows.iter().map(get).collect::<Vec<_>>();
    let opt = |get: &dyn Fn(&SummaryRow) -> Option<f64>| rows.iter().map(get).collect::<Vec<_>>();
    let count = |get: &dyn Fn(&SummaryRow) -> u64| rows.iter().map(get).collect::<Vec<_>>();
    Table {
        columns: vec![
            m::DETECTOR.column(
                rows.iter()
                    .map(|r| r.detector.as_str().to_owned())
                    .collect::<Vec<_>>(),
            ),
            m::GAMMA.column(f(&|r| r.gamma)),
            m::N_C.column(rows.iter().map(|r| r.n_c).collect::<Vec<_>>()),
            m::RUNS.column(count(&|r| r.runs)),
            m::FAULT_RUNS.column(count(&|r| r.fault_runs)),
            m::DIVERGED.column(count(&|r| r.diverged)),
            m::FA_RUNS.column(count(&|r| r.fa_runs)),
            m::FA_PROB.column(opt(&|r| r.fa.map(|i| i.0))),
            m::FA_LO.column(opt(&|r| r.fa.map(|i| i.1))),
            m::FA_HI.column(opt(&|r| r.fa.map(|i| i.2))),
            m::MISSED.column(count(&|r| r.missed)),
            m::MD_PROB.column(opt(&|r| r.md.map(|i| i.0))),
            m::MD_LO.column(opt(&|r| r.md.map(|i| i.1))),
            m::MD_HI.column(opt(&|r| r.md.map(|i| i.2))),
            m::LAT_P50.column(opt(&|r| r.latency.map(|l| l[0]))),
            m::LAT_P95.column(opt(&|r| r.latency.map(|l| l[1]))),
            m::LAT_P99.column(opt(&|r| r.latency.map(|l| l[2]))),
            m::LAT_MAX.column(opt(&|r| r.latency.map(|l| l[3]))),
            m::FA_EPISODES.column(count(&|r| r.fa_episodes)),
            m::HEALTHY_HOURS.column(f(&|r| r.healthy_hours)),
            m::FA_PER_HOUR.column(opt(&|r| r.fa_per_hour())),
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema;

    fn names(table: &Table) -> Vec<(&str, &str)> {
        table
            .columns
            .iter()
            .map(|c| (c.name.as_str(), c.data.type_name()))
            .collect()
    }

    fn listed(specs: &[schema::ColumnSpec]) -> Vec<(&str, &str)> {
        specs.iter().map(|c| (c.name(), c.data_kind())).collect()
    }

    /// The keys of `meta`.
    fn keys(meta: &Metadata) -> Vec<&str> {
        meta.iter().map(|(k, _)| k.as_str()).collect()
    }

    #[test]
    fn a_quasi_random_campaigns_footer_says_what_its_intervals_are_and_a_studys_does_not() {
        let random = crate::testing::campaign();
        let sobol = {
            let mut c = random.clone();
            c.spec.sampling = eha_campaign::Sampling::Sobol;
            c
        };
        let caveat = |meta: &Metadata| {
            meta.iter()
                .find(|(k, _)| k == INTERVAL_CAVEAT_KEY)
                .map(|(_, v)| v.clone())
        };
        assert_eq!(caveat(&metadata(&random)), None);
        assert_eq!(caveat(&metadata(&sobol)).as_deref(), Some(SOBOL_INTERVALS));
        // Beside the method it qualifies.
        let keys_of = keys(&metadata(&sobol)).join(" ");
        assert!(
            keys_of.contains(&format!(
                "{INTERVAL_METHOD_KEY} {PERCENTILE_METHOD_KEY} {INTERVAL_CAVEAT_KEY}"
            )),
            "{keys_of}"
        );
        // A study's files hold none of the summary's intervals: none of their keys.
        for campaign in [&random, &sobol] {
            let study = study_metadata(campaign);
            for key in [
                INTERVAL_METHOD_KEY,
                PERCENTILE_METHOD_KEY,
                INTERVAL_CAVEAT_KEY,
            ] {
                assert!(!keys(&study).contains(&key), "{key}");
            }
            assert!(keys(&study).contains(&CAMPAIGN_KEY));
        }
    }

    #[test]
    fn the_writers_write_the_schemas_columns_in_order() {
        let detectors = ["pi", "my_filter_2"].map(|n| DetectorName::new(n).unwrap());
        let names_of: Vec<&str> = detectors.iter().map(DetectorName::as_str).collect();
        assert_eq!(
            names(&runs_table(&[], &detectors, &[1, 10])),
            listed(&schema::runs_columns(&names_of, &[1, 10]))
        );
        assert_eq!(names(&scores_table(&[])), listed(&schema::scores_columns()));
        assert_eq!(
            names(&summary_table(&[])),
            listed(&schema::summary_columns())
        );
        let trace = Trace {
            detectors: detectors.to_vec(),
            f_hat: vec![Vec::new(), Vec::new()],
            alarm: vec![Vec::new(), Vec::new()],
            ..Trace::default()
        };
        assert_eq!(
            names(&trace_table(&trace)),
            listed(&schema::trace_columns(&names_of))
        );
    }
}
