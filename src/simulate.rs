//! `simulate`: one run of a campaign, with its trace.

use std::path::Path;

use anyhow::{Context, Result};
use eha_campaign::{Campaign, RunRecord};
use eha_sim::{Outcome, Trace, run};

use eha_results::tables;

pub fn simulate(path: &Path, out: &Path, run_id: u64) -> Result<()> {
    let campaign = Campaign::load(path)?;
    anyhow::ensure!(
        run_id < campaign.runs,
        "--run {run_id}: campaign {} has runs 0 to {}",
        path.display(),
        campaign.runs - 1
    );
    let detectors = campaign
        .detectors()
        .with_context(|| format!("{}: detectors", path.display()))?;
    let scenario = campaign.scenario(run_id);
    let mut trace = Trace::default();
    let started = std::time::Instant::now();
    let outcome = run(&scenario, &detectors, &campaign.grid, Some(&mut trace));
    let elapsed = started.elapsed();

    let trace_path = out.join("trace.parquet");
    crate::with_output_folder(out, || {
        let record = RunRecord {
            run_id,
            scenario,
            outcome: outcome.clone(),
        };
        eha_store::write_parquet(
            &trace_path,
            &tables::trace_table(&trace),
            &tables::trace_metadata(&campaign, run_id),
        )?;
        eha_store::write_parquet(
            &out.join("scores.parquet"),
            &tables::scores_table(std::slice::from_ref(&record)),
            &tables::trace_metadata(&campaign, run_id),
        )?;
        tables::write_campaign_copy(out, &campaign, None)?;
        Ok(())
    })?;

    print_scores(&campaign, run_id, &outcome);
    println!(
        "simulated {:.1} s in {:.1} ms; wrote {}",
        outcome.samples as f64 * scenario.t_s,
        elapsed.as_secs_f64() * 1e3,
        trace_path.display()
    );
    Ok(())
}

fn print_scores(campaign: &Campaign, run_id: u64, outcome: &Outcome) {
    let opt = |v: Option<f64>, scale: f64, unit: &str| {
        v.map_or_else(|| "-".to_string(), |v| format!("{:.3}{unit}", v * scale))
    };
    println!(
        "campaign {} run {run_id}: {} plant",
        campaign.name,
        campaign.plant.name()
    );
    match (outcome.engaged, outcome.released) {
        (Some(on), Some(off)) => println!("fault engaged {on:.3} s, released {off:.3} s"),
        (Some(on), None) => println!("fault engaged {on:.3} s, not released in the run"),
        _ => println!("no fault engaged"),
    }
    if let Some(div) = outcome.diverged {
        println!("DIVERGED: {div}");
    }
    println!(
        "{:<4} {:>6} {:>4} {:>9} {:>11} {:>10} {:>10} {:>9} {:>13}",
        "det", "gamma", "n_c", "detected", "latency", "fa_epis", "fa_time", "fall", "off_after_rel"
    );
    for det in &outcome.detectors {
        for s in &det.scores {
            let detected = s.detected.map_or("-", |d| if d { "yes" } else { "NO" });
            println!(
                "{:<4} {:>6.2} {:>4} {:>9} {:>11} {:>10} {:>10} {:>9} {:>13}",
                det.id.as_str(),
                s.gamma,
                s.n_c,
                detected,
                opt(s.latency, 1e3, " ms"),
                s.fa_episodes,
                format!("{:.3} s", s.fa_time),
                opt(s.fall, 1.0, " s"),
                opt(s.clear_after_release, 1e3, " ms"),
            );
        }
        println!(
            "{:<4} fault-free peak ratio {} (smallest gamma free of false alarms at n_c = 1)",
            det.id.as_str(),
            opt(det.peak_ratio, 1.0, "")
        );
    }
}
