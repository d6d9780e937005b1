//! Turning results into the tables and files of an output folder.

use eha_campaign::Campaign;
use eha_sim::Trace;
use eha_store::{Column, Metadata, Table};

/// Program name and version, recorded with every result.
pub const VERSION: &str = concat!(env!("CARGO_PKG_NAME"), " ", env!("CARGO_PKG_VERSION"));

/// Key-value metadata of a result file: program version and the resolved campaign.
pub fn metadata(campaign: &Campaign, run_id: u64) -> Metadata {
    let (gamma, n_c) = campaign
        .grid
        .points()
        .next()
        .expect("a validated grid is not empty");
    vec![
        ("eha_mc.version".into(), VERSION.into()),
        ("eha_mc.campaign".into(), campaign.name.clone()),
        ("eha_mc.run_id".into(), run_id.to_string()),
        (
            "eha_mc.alarm_threshold".into(),
            format!("gamma = {gamma}, n_c = {n_c}"),
        ),
        ("eha_mc.campaign_toml".into(), campaign.resolved_toml()),
    ]
}

/// The trace as `trace.parquet`'s columns (issue 2 names them exactly).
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
