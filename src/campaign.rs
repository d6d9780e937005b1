//! `campaign`: run every run of a campaign file in parallel and write its results.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use eha_campaign::{Campaign, Summary, SummaryRow, execute};
use eha_store::ParquetStream;
use indicatif::{ProgressBar, ProgressStyle};

use crate::output;

/// Runs handed to the writers at a time: enough to keep both cores busy between writes, few
/// enough that memory stays flat and the progress bar moves.
const CHUNK: u64 = 256;

/// Result files a campaign folder holds; their presence means the folder is taken.
const RESULTS: [&str; 3] = ["runs.parquet", "scores.parquet", "summary.parquet"];

pub fn campaign(path: &Path, out: &Path, runs: Option<u64>, force: bool) -> Result<()> {
    let mut campaign = Campaign::load(path)?;
    if let Some(runs) = runs {
        campaign = campaign.with_runs(runs)?;
    }
    let detectors = campaign
        .detectors()
        .with_context(|| format!("{}: detectors", path.display()))?;
    if !force && let Some(taken) = RESULTS.iter().map(|f| out.join(f)).find(|f| f.exists()) {
        anyhow::bail!(
            "{} already holds results ({}); choose another --out, or pass --force to replace them",
            out.display(),
            taken.display()
        );
    }

    let started = Instant::now();
    let mut summary = Summary::new(&detectors.ids(), &campaign.grid);
    crate::with_output_folder(out, || {
        let meta = output::metadata(&campaign);
        let mut runs_out = ParquetStream::create(&out.join("runs.parquet"), meta.clone())?;
        let mut scores_out = ParquetStream::create(&out.join("scores.parquet"), meta.clone())?;
        let progress = progress_bar(campaign.runs);
        let ids = detectors.ids();
        execute(
            &campaign,
            &detectors,
            0..campaign.runs,
            CHUNK,
            |chunk| -> Result<()> {
                runs_out.write(&output::runs_table(chunk, &ids))?;
                scores_out.write(&output::scores_table(chunk))?;
                chunk.iter().for_each(|r| summary.add(r));
                progress.inc(chunk.len() as u64);
                Ok(())
            },
        )?;
        progress.finish_and_clear();
        runs_out.finish()?;
        scores_out.finish()?;
        eha_store::write_parquet(
            &out.join("summary.parquet"),
            &output::summary_table(&summary.rows()),
            &meta,
        )?;
        output::write_campaign_copy(out, &campaign)?;
        Ok(())
    })?;
    let wall = started.elapsed().as_secs_f64();

    print_summary(&campaign, &summary.rows());
    println!(
        "{} runs ({} diverged) in {wall:.1} s: {:.0} runs/s on {} threads; results in {}",
        campaign.runs,
        summary.diverged(),
        campaign.runs as f64 / wall,
        rayon::current_num_threads(),
        out.display()
    );
    Ok(())
}

/// Rate and time left on stderr; indicatif hides it when stderr is not a terminal.
fn progress_bar(runs: u64) -> ProgressBar {
    let bar = ProgressBar::new(runs);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar}] {pos}/{len} runs  {per_sec}  {eta} left",
        )
        .expect("static template"),
    );
    bar
}

fn print_summary(campaign: &Campaign, rows: &[SummaryRow]) {
    let interval = |i: Option<(f64, f64, f64)>| {
        i.map_or_else(
            || "-".into(),
            |(p, lo, hi)| format!("{p:.4} [{lo:.4}, {hi:.4}]"),
        )
    };
    let ms = |v: Option<f64>| v.map_or_else(|| "-".into(), |v| format!("{:.0}", v * 1e3));
    let first = &rows[0];
    println!(
        "campaign {}: {} runs counted, {} with a fault engaged, {} diverged; \
         {:.1} h of fault-free operation",
        campaign.name, first.runs, first.fault_runs, first.diverged, first.healthy_hours
    );
    println!(
        "{:<4} {:>7} {:>4} {:>26} {:>26} {:>6} {:>6} {:>6} {:>9}",
        "det",
        "gamma",
        "n_c",
        "P(false alarm) [95 %]",
        "P(missed) [95 %]",
        "p50ms",
        "p95ms",
        "p99ms",
        "FA/h"
    );
    for r in rows {
        println!(
            "{:<4} {:>7.3} {:>4} {:>26} {:>26} {:>6} {:>6} {:>6} {:>9}",
            r.detector.name(),
            r.gamma,
            r.n_c,
            interval(r.fa),
            interval(r.md),
            ms(r.latency.map(|l| l[0])),
            ms(r.latency.map(|l| l[1])),
            ms(r.latency.map(|l| l[2])),
            r.fa_per_hour()
                .map_or_else(|| "-".into(), |v| format!("{v:.2}")),
        );
    }
    println!("intervals: {}", eha_campaign::INTERVAL_METHOD);
}
