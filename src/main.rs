//! `eha-mc`: Monte Carlo robustness harness for jamming detectors of electro-hydrostatic
//! actuators. See the README for the commands.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use eha_campaign::Campaign;
use eha_sim::{Outcome, Trace, run};

mod output;

#[derive(Parser)]
#[command(name = "eha-mc", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate one run of a campaign file (by default its run 0) and write its trace.
    Simulate {
        /// Campaign file, e.g. campaigns/paper.toml.
        campaign: PathBuf,
        /// Output folder; receives trace.parquet and campaign.toml.
        #[arg(long)]
        out: PathBuf,
        /// Which run of the campaign to simulate.
        #[arg(long, default_value_t = 0)]
        run: u64,
    },
}

fn main() -> ExitCode {
    match try_main(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

fn try_main(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate { campaign, out, run } => simulate(&campaign, &out, run),
    }
}

fn simulate(path: &Path, out: &Path, run_id: u64) -> Result<()> {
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

    let created = !out.exists();
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    let trace_path = out.join("trace.parquet");
    let written = write_simulation(&campaign, run_id, &trace, out, &trace_path);
    if written.is_err() && created {
        // Leave nothing behind: the folder is ours and (files being atomic) still empty.
        let _ = std::fs::remove_dir(out);
    }
    written?;

    print_scores(&campaign, run_id, &outcome);
    println!(
        "simulated {:.1} s in {:.1} ms; wrote {}",
        outcome.samples as f64 * scenario.t_s,
        elapsed.as_secs_f64() * 1e3,
        trace_path.display()
    );
    Ok(())
}

fn write_simulation(
    campaign: &Campaign,
    run_id: u64,
    trace: &Trace,
    out: &Path,
    trace_path: &Path,
) -> Result<()> {
    let metadata = output::metadata(campaign, run_id);
    eha_store::write_parquet(trace_path, &output::trace_table(trace), &metadata)?;
    eha_store::write_file_atomic(
        &out.join("campaign.toml"),
        campaign.resolved_toml().as_bytes(),
    )?;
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
                det.id.name(),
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
            det.id.name(),
            opt(det.peak_ratio, 1.0, "")
        );
    }
}
