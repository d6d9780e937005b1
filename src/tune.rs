//! `tune`: the smallest threshold per detector that meets a false-alarm target.

use std::path::Path;

use anyhow::{Context, Result, bail};
use eha_campaign::{SummaryRow, choose_threshold, runs_to_show_zero, wilson95};
use eha_sim::DetectorId;

use eha_results::read_summary;

pub fn tune(dir: &Path, max_false_alarm: f64) -> Result<()> {
    if !(0.0..=1.0).contains(&max_false_alarm) {
        bail!("--max-false-alarm {max_false_alarm}: a probability, allowed 0 to 1");
    }
    let path = crate::results_folder(dir)?.join("summary.parquet");
    let rows = read_summary(&path)
        .with_context(|| format!("{} is not a campaign output folder", dir.display()))?;
    println!("target: upper 95 % bound of P(false alarm) <= {max_false_alarm}");
    for det in DetectorId::ALL {
        let of_det: Vec<&SummaryRow> = rows.iter().filter(|r| r.detector == det).collect();
        if of_det.is_empty() {
            continue;
        }
        match choose_threshold(&rows, det, max_false_alarm) {
            Some(best) => println!("{}: {}", det.name(), describe(best)),
            None => no_threshold(det, &of_det, max_false_alarm),
        }
    }
    Ok(())
}

/// One line about a threshold: where it is, what it costs.
pub fn describe(row: &SummaryRow) -> String {
    format!("gamma = {}, n_c = {} ({})", row.gamma, row.n_c, costs(row))
}

/// What a threshold costs: its false-alarm bound, missed detections and latency.
pub fn costs(row: &SummaryRow) -> String {
    let ms = |v: f64| format!("{:.0} ms", v * 1e3);
    let md = row.md.map_or_else(
        || "- (no fault runs)".into(),
        |(p, lo, hi)| format!("{p:.4} [{lo:.4}, {hi:.4}]"),
    );
    let latency = row.latency.map_or_else(
        || "no detection".into(),
        |l| {
            format!(
                "latency p50 {}, p95 {}, p99 {}",
                ms(l[0]),
                ms(l[1]),
                ms(l[2])
            )
        },
    );
    let fa_hi = row.fa.map_or(f64::NAN, |f| f.2);
    format!("P(false alarm) <= {fa_hi:.4}; P(missed) = {md}; {latency}")
}

fn no_threshold(det: DetectorId, rows: &[&SummaryRow], max_false_alarm: f64) {
    let closest = rows
        .iter()
        .filter_map(|r| r.fa.map(|f| (f.2, r)))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    let hint = closest.map_or_else(String::new, |(h, r)| {
        format!(
            "; the lowest bound is {h:.4} at gamma = {}, n_c = {}",
            r.gamma, r.n_c
        )
    });
    println!(
        "{}: no threshold on the grid meets the target{hint}",
        det.name()
    );
    let runs = rows[0].runs;
    let floor = wilson95(0, runs).map_or(1.0, |w| w.2);
    if floor > max_false_alarm {
        let needed = runs_to_show_zero(max_false_alarm);
        println!(
            "{}: with {runs} runs even zero false alarms only show P <= {floor:.4}; \
             about {needed} runs could show P <= {max_false_alarm}",
            det.name()
        );
    }
}
