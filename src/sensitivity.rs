//! `sensitivity`: first-order and total Sobol indices of a detector's fault-free peak ratio
//! (or of its detection latency for a fault kind) over a campaign's randomised quantities,
//! by a Saltelli design on a scrambled Sobol sequence ([`eha_sens`]).
//!
//! The design's runs go through the SIMD lanes a few thousand at a time, spread over rayon's
//! threads; every result is a function of (campaign, options, seeds) only. The files are
//! written into a temporary folder inside `OUT` and moved into place, the indices last.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use eha_campaign::Campaign;
use eha_results::sobol::{METHOD, indices_table, objective, runs_table, sobol_metadata};
use eha_sens::eha::{Noise, Study, StudyOutcome};

use crate::worst::{ObjectiveOptions, target};

/// The files of a study, the indices (what a report reads) last.
const FILES: [&str; 3] = [
    "campaign.toml",
    "sobol_runs.parquet",
    "sobol_indices.parquet",
];

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum NoiseArg {
    /// The sensor-noise realisation is a factor of its own (`sensor.noise`).
    Factor,
    /// Every evaluation gets run 0's sensor-noise realisation.
    Fixed,
    /// No sensor noise (sigma_y = 0, not a factor).
    Off,
}

/// The `sensitivity` command's options.
#[derive(clap::Args)]
pub struct Options {
    /// A detector, by the name the results use (`pi`, `fo`, ...); repeat for several. Default:
    /// every detector of the campaign (one design serves them all).
    #[arg(long)]
    pub detector: Vec<String>,
    #[command(flatten)]
    pub objective: ObjectiveOptions,
    /// Base rows n of the design (a power of two): n (d + 2) runs for d factors.
    #[arg(long, default_value_t = 1024)]
    pub base: usize,
    /// Bootstrap resamples of the intervals.
    #[arg(long, default_value_t = 1000)]
    pub bootstrap: usize,
    /// Seed of the Sobol scramble and of the bootstrap; default the campaign's.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Sensor noise: `factor` (the default), `fixed` or `off`.
    #[arg(long, value_enum, default_value = "factor")]
    pub noise: NoiseArg,
    /// Replace an earlier study in OUT.
    #[arg(long)]
    pub force: bool,
}

pub fn sensitivity(path: &Path, out: &Path, opts: &Options) -> Result<()> {
    let campaign = Campaign::load(path)?;
    let seed = opts.seed.unwrap_or(campaign.seed);
    let target = target(&opts.objective)?;
    let noise = match opts.noise {
        NoiseArg::Factor => Noise::Factor,
        NoiseArg::Fixed => Noise::Fixed,
        NoiseArg::Off => Noise::Off,
    };
    anyhow::ensure!(
        opts.bootstrap >= 100,
        "--bootstrap {}: the 95 % percentile interval needs at least 100 resamples",
        opts.bootstrap
    );
    let study = Study::new(campaign, &opts.detector, target, noise, opts.base, seed)
        .with_context(|| format!("{}", path.display()))?;
    crate::check_output_folder(out, opts.force, &FILES, "study", "a sensitivity study")?;
    eprintln!(
        "splitting the variance of {} over {} factors: {} runs ({} base rows)",
        objective(&study),
        study.design.d,
        study.design.evaluations(),
        study.design.n
    );
    let started = Instant::now();
    let total = study.design.evaluations();
    let progress = crate::campaign::progress_bar(total as u64);
    let outcome = study.run(opts.bootstrap, seed, |done| {
        progress.set_position(done as u64)
    });
    progress.finish_and_clear();
    let outcome = outcome?;
    let wall = started.elapsed().as_secs_f64();
    crate::with_output_folder(out, || write(out, &study, &outcome, opts.bootstrap, seed))?;
    print(&study, &outcome, wall, out);
    Ok(())
}

fn write(
    out: &Path,
    study: &Study,
    outcome: &StudyOutcome,
    bootstrap: usize,
    seed: u64,
) -> Result<()> {
    let tmp = tempfile::Builder::new()
        .prefix(".sensitivity-")
        .tempdir_in(out)
        .with_context(|| format!("cannot write into {}", out.display()))?;
    let t = tmp.path();
    let meta = sobol_metadata(study, bootstrap, seed);
    eha_results::tables::write_campaign_copy(t, study.campaign(), None)?;
    eha_store::write_parquet(&t.join(FILES[1]), &runs_table(study, outcome), &meta)?;
    eha_store::write_parquet(&t.join(FILES[2]), &indices_table(study, outcome), &meta)?;
    // An earlier study's indices go first, so that the folder never shows a complete study
    // of mixed files.
    let _ = std::fs::remove_file(out.join(FILES[2]));
    for name in FILES {
        std::fs::rename(t.join(name), out.join(name))
            .with_context(|| format!("cannot move {name} into {}", out.display()))?;
    }
    Ok(())
}

fn print(study: &Study, outcome: &StudyOutcome, wall: f64, out: &Path) {
    let n = outcome.evaluations.len();
    println!(
        "Sobol indices of {} ({}): {}",
        study.campaign().source.display(),
        study.campaign().name,
        objective(study)
    );
    println!("method: {METHOD}");
    println!("noise: {}", study.noise.describe());
    println!(
        "{n} runs ({} base rows, {} factors) in {wall:.1} s ({:.0} per second)",
        study.design.n,
        study.design.d,
        n as f64 / wall.max(1e-9)
    );
    let factors = study.factors();
    for ((name, _), ix) in study.detectors.iter().zip(&outcome.indices) {
        println!(
            "\n{name}: mean {:.4}, variance {:.4e}, {} of {} base rows",
            ix.mean, ix.variance, ix.rows, study.design.n
        );
        println!(
            "  {:<28} {:>7} {:>18} {:>7} {:>18}",
            "factor", "S_i", "95 % interval", "ST_i", "95 % interval"
        );
        let mut order: Vec<usize> = (0..factors.len()).collect();
        order.sort_by(|a, b| {
            ix.factors[*b]
                .total
                .value
                .total_cmp(&ix.factors[*a].total.value)
        });
        for i in order {
            let (s, t) = (ix.factors[i].first, ix.factors[i].total);
            println!(
                "  {:<28} {:>7.3} {:>18} {:>7.3} {:>18}",
                factors[i],
                s.value,
                format!("[{:.3}, {:.3}]", s.lo, s.hi),
                t.value,
                format!("[{:.3}, {:.3}]", t.lo, t.hi)
            );
        }
        let sum: f64 = ix.factors.iter().map(|f| f.first.value).sum();
        println!("  sum of S_i {sum:.3} (1 - sum: the share of interactions)");
    }
    let diverged = outcome
        .evaluations
        .iter()
        .filter(|e| e.diverged.is_some())
        .count();
    if diverged > 0 {
        println!("warning: {diverged} of {n} runs diverged");
    }
    println!("\nindices in {}", out.join(FILES[2]).display());
    println!("every run in {}", out.join(FILES[1]).display());
}
