//! `worst-case`: search a campaign's box for the scenario that maximises an objective (a
//! detector's fault-free peak ratio, or its detection latency for a fault kind), with a
//! particle swarm ([`eha_worst::search`]) or, as the yardstick, random search of the same box.
//!
//! The evaluations go through the SIMD lanes a generation at a time, the batches spread over
//! rayon's threads; every result is a function of (campaign, options, seed) only. The files
//! are written into a temporary folder inside `OUT` and moved into place, `worst.toml` last.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result, bail, ensure};
use eha_campaign::Campaign;
use eha_results::worst::{noise, objective, worst_history_table, worst_metadata};
use eha_worst::eha::{Noise, RunFacts, Target, WorstCase};
use eha_worst::{Outcome, Settings, random_search, search};

/// The files of a search, `worst.toml` (the replayable worst case) last.
const FILES: [&str; 3] = ["campaign.toml", "worst_history.parquet", "worst.toml"];

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ObjectiveArg {
    /// A fault-free run's peak ratio: the smallest gamma free of false alarms at n_c = 1.
    PeakRatio,
    /// The detection latency of a fault of --fault's kind at --gamma, --n-c; a miss counts as
    /// the run's duration.
    Latency,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FaultArg {
    Jam,
    Friction,
    Force,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum NoiseArg {
    /// Common random numbers: every candidate gets run 0's sensor-noise realisation.
    Fixed,
    /// No sensor noise (sigma_y = 0, not searched).
    Off,
}

/// The objective of `worst-case` and `sensitivity`: a fault-free peak ratio, or a latency.
#[derive(Clone, Copy, clap::Args)]
pub struct ObjectiveOptions {
    /// The objective: `peak-ratio` (fault-free) or `latency` (of --fault at --gamma, --n-c).
    #[arg(long, value_enum, default_value = "peak-ratio")]
    pub objective: ObjectiveArg,
    /// The fault kind of a latency objective.
    #[arg(long, value_enum)]
    pub fault: Option<FaultArg>,
    /// The threshold of a latency objective.
    #[arg(long)]
    pub gamma: Option<f64>,
    /// The confirmation count of a latency objective, samples.
    #[arg(long)]
    pub n_c: Option<u32>,
}

/// The `worst-case` command's options.
#[derive(clap::Args)]
pub struct Options {
    /// The detector, by the name the results use (`pi`, `fo`, `eq10_reduced`, ...).
    #[arg(long)]
    pub detector: String,
    #[command(flatten)]
    pub objective: ObjectiveOptions,
    /// Most evaluations of the search (it uses the largest multiple of --particles).
    #[arg(long, default_value_t = Settings::default().evaluations)]
    pub evaluations: u64,
    /// Particles of the swarm: evaluations per generation.
    #[arg(long, default_value_t = Settings::default().particles)]
    pub particles: usize,
    /// Instead of searching, evaluate N points drawn uniformly from the same box (same
    /// objective, same noise): the yardstick a search must beat.
    #[arg(long, value_name = "N")]
    pub random: Option<u64>,
    /// Seed of the swarm (or of the random points); default the campaign's. The fixed noise
    /// realisation is the campaign's run 0's whatever this seed, so searches and random
    /// points of any seed see the same noise.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Sensor noise: `fixed` (common random numbers, the default) or `off`.
    #[arg(long, value_enum, default_value = "fixed")]
    pub noise: NoiseArg,
    /// Replace an earlier search in OUT.
    #[arg(long)]
    pub force: bool,
}

pub fn worst_case(path: &Path, out: &Path, opts: &Options) -> Result<()> {
    let campaign = Campaign::load(path)?;
    let seed = opts.seed.unwrap_or(campaign.seed);
    let target = target(&opts.objective)?;
    let noise_mode = match opts.noise {
        NoiseArg::Fixed => Noise::Fixed,
        NoiseArg::Off => Noise::Off,
    };
    let problem = WorstCase::new(campaign, &opts.detector, target, noise_mode)
        .with_context(|| format!("{}", path.display()))?;
    let settings = Settings {
        evaluations: opts.evaluations,
        particles: opts.particles,
        seed,
    };
    if opts.random.is_none() {
        settings.check()?;
    }
    ensure!(
        problem.domain.dim() > 0,
        "{}: every quantity of the box is fixed; there is nothing to search",
        path.display()
    );
    crate::check_output_folder(out, opts.force, &FILES, "search", "a worst-case search")?;

    let method = match opts.random {
        Some(n) => {
            format!("random search: {n} points uniform in the box, Xoshiro256++ seed {seed}")
        }
        None => format!(
            "particle swarm (argmin ParticleSwarm, SPSO 2011 weights, positions clamped to the \
             box): {} particles, {} generations, Xoshiro256++ seed {seed}",
            settings.particles,
            settings.evaluations / settings.particles as u64
        ),
    };
    eprintln!(
        "searching {} for the scenario that maximises {}; {} coordinates",
        path.display(),
        objective(&problem),
        problem.domain.dim()
    );
    let started = Instant::now();
    let outcome = match opts.random {
        Some(n) => random_search(&problem, n, seed)?,
        None => search(&problem, &settings)?,
    };
    let wall = started.elapsed().as_secs_f64();

    let worst = outcome.worst();
    let replay = problem.replay(&worst.facts.values)?;
    // The replay file's run 0 must be the worst scenario itself, bit for bit.
    ensure!(
        replay.scenario(0) == problem.scenario(&worst.facts.values),
        "internal error: the replay campaign does not reproduce the worst scenario"
    );
    crate::with_output_folder(out, || write(out, &problem, &outcome, &replay, &method))?;
    print(&problem, &outcome, &method, wall, out);
    Ok(())
}

/// The objective the options ask for, refusing options that do not belong to it.
pub fn target(opts: &ObjectiveOptions) -> Result<Target> {
    let ObjectiveOptions {
        objective,
        fault,
        gamma,
        n_c,
    } = *opts;
    match objective {
        ObjectiveArg::PeakRatio => {
            if fault.is_some() || gamma.is_some() || n_c.is_some() {
                bail!(
                    "--fault, --gamma and --n-c belong to `--objective latency`; the peak ratio \
                     is a fault-free run's, at no threshold"
                );
            }
            Ok(Target::PeakRatio)
        }
        ObjectiveArg::Latency => {
            let (Some(fault), Some(gamma)) = (fault, gamma) else {
                bail!("`--objective latency` needs --fault (jam, friction or force) and --gamma");
            };
            let kind = match fault {
                FaultArg::Jam => "jam",
                FaultArg::Friction => "friction",
                FaultArg::Force => "force",
            };
            Ok(Target::Latency {
                kind,
                gamma,
                n_c: n_c.unwrap_or(1),
            })
        }
    }
}

/// Write the files into a temporary folder inside `out`, then move them into place,
/// `worst.toml` last.
fn write(
    out: &Path,
    problem: &WorstCase,
    outcome: &Outcome<RunFacts>,
    replay: &Campaign,
    method: &str,
) -> Result<()> {
    let tmp = tempfile::Builder::new()
        .prefix(".worst-")
        .tempdir_in(out)
        .with_context(|| format!("cannot write into {}", out.display()))?;
    let t = tmp.path();
    eha_results::tables::write_campaign_copy(t, problem.campaign(), None)?;
    eha_store::write_parquet(
        &t.join(FILES[1]),
        &worst_history_table(problem, outcome),
        &worst_metadata(problem, method),
    )?;
    let text = format!(
        "# The worst case of a search: every randomised quantity fixed; its run 0 is the \
         worst scenario.\n# Replay: eha-mc simulate {} --out DIR\n{}",
        out.join(FILES[2]).display(),
        replay.resolved_toml()
    );
    eha_store::write_file_atomic(&t.join(FILES[2]), text.as_bytes())?;
    // An earlier search's replay file goes first, so that the folder never shows a complete
    // search of mixed files.
    let _ = std::fs::remove_file(out.join(FILES[2]));
    for name in FILES {
        std::fs::rename(t.join(name), out.join(name))
            .with_context(|| format!("cannot move {name} into {}", out.display()))?;
    }
    Ok(())
}

fn print(problem: &WorstCase, outcome: &Outcome<RunFacts>, method: &str, wall: f64, out: &Path) {
    let worst = outcome.worst();
    let n = outcome.history.len();
    println!(
        "worst case of {} ({}): {}",
        problem.campaign().source.display(),
        problem.campaign().name,
        objective(problem)
    );
    println!("method: {method}");
    println!("noise: {}", noise(problem));
    println!(
        "{n} evaluations in {wall:.1} s ({:.0} per second)",
        n as f64 / wall.max(1e-9)
    );
    println!(
        "worst value {} at evaluation {} (generation {})",
        worst.value, worst.index, worst.generation
    );
    for (q, (u, x)) in problem
        .domain
        .quantities
        .iter()
        .zip(worst.point.iter().zip(&worst.facts.values))
    {
        let (lo, hi) = q.axis.range();
        println!(
            "  {:<28} {x:<24e} (u = {u:.4}; box {lo:e} .. {hi:e})",
            q.name
        );
    }
    if let Some(why) = &worst.facts.diverged {
        println!(
            "warning: the worst run diverged ({why}); its value is that of its samples before"
        );
    }
    let diverged = outcome
        .history
        .iter()
        .filter(|e| e.facts.diverged.is_some())
        .count();
    if diverged > 0 {
        println!("warning: {diverged} of {n} evaluated runs diverged");
    }
    println!(
        "replay: eha-mc simulate {} --out DIR",
        out.join(FILES[2]).display()
    );
    println!("history in {}", out.join(FILES[1]).display());
}
