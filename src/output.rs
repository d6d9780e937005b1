//! Turning results into the tables and files of an output folder.

use eha_campaign::{Campaign, INTERVAL_METHOD, PERCENTILE_METHOD, RunRecord, Shard, SummaryRow};
use eha_plant::FaultKind;
use eha_sim::{DetectorId, Trace};
use std::path::Path;

use eha_store::{Column, Metadata, StoreError, Table};

/// Program name and version, recorded with every result.
pub const VERSION: &str = concat!(env!("CARGO_PKG_NAME"), " ", env!("CARGO_PKG_VERSION"));

/// Metadata key of the resolved campaign file.
pub const CAMPAIGN_KEY: &str = "eha_mc.campaign_toml";
/// Metadata key of a shard's `I/N` (absent in the results of a whole campaign).
pub const SHARD_KEY: &str = "eha_mc.shard";

/// Key-value metadata of every result file: program version, methods, resolved campaign.
pub fn metadata(campaign: &Campaign) -> Metadata {
    vec![
        ("eha_mc.version".into(), VERSION.into()),
        ("eha_mc.campaign".into(), campaign.name.clone()),
        ("eha_mc.interval_method".into(), INTERVAL_METHOD.into()),
        ("eha_mc.percentile_method".into(), PERCENTILE_METHOD.into()),
        (CAMPAIGN_KEY.into(), campaign.resolved_toml()),
    ]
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
) -> Result<(), StoreError> {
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
    meta.push(("eha_mc.run_id".into(), run_id.to_string()));
    meta.push((
        "eha_mc.alarm_threshold".into(),
        format!("gamma = {gamma}, n_c = {n_c}"),
    ));
    meta
}

/// The trace as `trace.parquet`'s columns.
pub fn trace_table(trace: &Trace) -> Table {
    let mut columns = vec![
        Column::f64("t", trace.t.clone()),
        Column::f64("x_c", trace.x_c.clone()),
        Column::f64("x_r", trace.x_r.clone()),
        Column::f64("x", trace.x.clone()),
        Column::f64("v", trace.v.clone()),
        Column::opt_f64("p", trace.p.clone()),
        Column::f64("y", trace.y.clone()),
        Column::f64("f_aero", trace.f_aero.clone()),
    ];
    for (i, id) in trace.detectors.iter().enumerate() {
        columns.push(Column::f64(
            format!("f_hat_{}", id.name()),
            trace.f_hat[i].clone(),
        ));
    }
    columns.push(Column::f64("bound", trace.bound.clone()));
    for (i, id) in trace.detectors.iter().enumerate() {
        columns.push(Column::bool(
            format!("alarm_{}", id.name()),
            trace.alarm[i].clone(),
        ));
    }
    columns.push(Column::bool("jammed", trace.jammed.clone()));
    columns.push(Column::bool("fault_active", trace.fault_active.clone()));
    Table { columns }
}

/// `runs.parquet`: one row per run, every sampled value under the spec's symbol.
pub fn runs_table(records: &[RunRecord], detectors: &[DetectorId]) -> Table {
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
        Column::u64("run_id", records.iter().map(|r| r.run_id).collect()),
        Column::str(
            "plant",
            records
                .iter()
                .map(|r| r.scenario.plant.name().to_owned())
                .collect(),
        ),
        Column::f64("K_aero", f(&|r| r.scenario.load.k_aero)),
        Column::f64("alpha", f(&|r| r.scenario.load.alpha)),
        Column::f64("F_0", f(&|r| r.scenario.load.f_0)),
        Column::f64("sigma_y", f(&|r| r.scenario.sigma_y)),
        Column::f64("A", f(&|r| r.scenario.command.amplitude)),
        Column::f64("P_c", f(&|r| r.scenario.command.period)),
        Column::f64("R", f(&|r| r.scenario.params.r)),
        Column::f64("K_i", f(&|r| r.scenario.params.k_i)),
        Column::f64("K_emf", f(&|r| r.scenario.params.k_emf)),
        Column::f64("D", f(&|r| r.scenario.params.d)),
        Column::f64("M", f(&|r| r.scenario.params.m)),
        Column::f64("S", f(&|r| r.scenario.params.s)),
        Column::f64("F_V", f(&|r| r.scenario.params.f_v)),
        Column::f64("K_dP", f(&|r| r.scenario.params.k_dp)),
        Column::f64("B", f(&|r| r.scenario.params.b)),
        Column::f64("V_0", f(&|r| r.scenario.params.v_0)),
        Column::f64("J", f(&|r| r.scenario.params.j)),
        Column::f64("K_L", f(&|r| r.scenario.params.k_l)),
        Column::str(
            "fault_kind",
            records
                .iter()
                .map(|r| kind(r).map_or("none", |k| k.name()).to_owned())
                .collect(),
        ),
        Column::opt_f64("onset_s", opt(&|r| r.scenario.fault.map(|f| f.onset))),
        Column::opt_f64("duration_s", opt(&|r| r.scenario.fault.map(|f| f.duration))),
        Column::opt_str(
            "jam_lock",
            records
                .iter()
                .map(|r| {
                    jam(r).map(|(p, _)| if p.is_some() { "position" } else { "onset" }.to_owned())
                })
                .collect(),
        ),
        Column::opt_f64("x_j", opt(&|r| jam(r).and_then(|(p, _)| p))),
        Column::opt_f64("a_v", opt(&|r| jam(r).map(|(_, v)| v))),
        Column::opt_f64(
            "m_F",
            opt(&|r| match kind(r) {
                Some(FaultKind::Friction { multiplier }) => Some(multiplier),
                _ => None,
            }),
        ),
        Column::opt_f64(
            "F_x",
            opt(&|r| match kind(r) {
                Some(FaultKind::Force { force }) => Some(force),
                _ => None,
            }),
        ),
        Column::opt_f64("engaged_s", opt(&|r| r.outcome.engaged)),
        Column::opt_f64("released_s", opt(&|r| r.outcome.released)),
        Column::bool(
            "diverged",
            records
                .iter()
                .map(|r| r.outcome.diverged.is_some())
                .collect(),
        ),
        Column::opt_str(
            "diverged_reason",
            records
                .iter()
                .map(|r| r.outcome.diverged.map(|d| d.reason.to_string()))
                .collect(),
        ),
        Column::opt_f64("diverged_at_s", opt(&|r| r.outcome.diverged.map(|d| d.t))),
        Column::u64(
            "samples",
            records.iter().map(|r| r.outcome.samples).collect(),
        ),
        Column::f64("healthy_time_s", f(&|r| r.outcome.healthy_time)),
        Column::u64(
            "noise_seed",
            records.iter().map(|r| r.scenario.noise_seed).collect(),
        ),
    ];
    for (d, id) in detectors.iter().enumerate() {
        columns.push(Column::opt_f64(
            format!("peak_ratio_{}", id.name()),
            opt(&|r| r.outcome.detectors[d].peak_ratio),
        ));
    }
    Table { columns }
}

/// `scores.parquet`: one row per (run, detector, gamma, n_c).
pub fn scores_table(records: &[RunRecord]) -> Table {
    let rows = records.iter().flat_map(|r| {
        r.outcome
            .detectors
            .iter()
            .flat_map(move |d| d.scores.iter().map(move |s| (r.run_id, d.id, s)))
    });
    let rows: Vec<_> = rows.collect();
    let col = |get: &dyn Fn(&eha_sim::Score) -> f64| {
        rows.iter().map(|(_, _, s)| get(s)).collect::<Vec<_>>()
    };
    let opt = |get: &dyn Fn(&eha_sim::Score) -> Option<f64>| {
        rows.iter().map(|(_, _, s)| get(s)).collect::<Vec<_>>()
    };
    Table {
        columns: vec![
            Column::u64("run_id", rows.iter().map(|(id, _, _)| *id).collect()),
            Column::str(
                "detector",
                rows.iter().map(|(_, d, _)| d.name().to_owned()).collect(),
            ),
            Column::f64("gamma", col(&|s| s.gamma)),
            Column::u32("n_c", rows.iter().map(|(_, _, s)| s.n_c).collect()),
            Column::bool(
                "false_alarm",
                rows.iter().map(|(_, _, s)| s.false_alarm).collect(),
            ),
            Column::u32(
                "fa_episodes",
                rows.iter().map(|(_, _, s)| s.fa_episodes).collect(),
            ),
            Column::f64("fa_time_s", col(&|s| s.fa_time)),
            Column::opt_bool(
                "detected",
                rows.iter().map(|(_, _, s)| s.detected).collect(),
            ),
            Column::opt_f64("latency_s", opt(&|s| s.latency)),
            Column::opt_f64("fall_s", opt(&|s| s.fall)),
            Column::opt_f64("off_after_release_s", opt(&|s| s.clear_after_release)),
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
            Column::str(
                "detector",
                rows.iter().map(|r| r.detector.name().to_owned()).collect(),
            ),
            Column::f64("gamma", f(&|r| r.gamma)),
            Column::u32("n_c", rows.iter().map(|r| r.n_c).collect()),
            Column::u64("runs", count(&|r| r.runs)),
            Column::u64("fault_runs", count(&|r| r.fault_runs)),
            Column::u64("diverged", count(&|r| r.diverged)),
            Column::u64("fa_runs", count(&|r| r.fa_runs)),
            Column::opt_f64("fa_prob", opt(&|r| r.fa.map(|i| i.0))),
            Column::opt_f64("fa_lo", opt(&|r| r.fa.map(|i| i.1))),
            Column::opt_f64("fa_hi", opt(&|r| r.fa.map(|i| i.2))),
            Column::u64("missed", count(&|r| r.missed)),
            Column::opt_f64("md_prob", opt(&|r| r.md.map(|i| i.0))),
            Column::opt_f64("md_lo", opt(&|r| r.md.map(|i| i.1))),
            Column::opt_f64("md_hi", opt(&|r| r.md.map(|i| i.2))),
            Column::opt_f64("lat_p50", opt(&|r| r.latency.map(|l| l[0]))),
            Column::opt_f64("lat_p95", opt(&|r| r.latency.map(|l| l[1]))),
            Column::opt_f64("lat_p99", opt(&|r| r.latency.map(|l| l[2]))),
            Column::opt_f64("lat_max", opt(&|r| r.latency.map(|l| l[3]))),
            Column::u64("fa_episodes", count(&|r| r.fa_episodes)),
            Column::f64("healthy_hours", f(&|r| r.healthy_hours)),
            Column::opt_f64("fa_per_hour", opt(&|r| r.fa_per_hour())),
        ],
    }
}
