//! `rare`: estimate a false-alarm probability per fault-free run far below plain Monte
//! Carlo's reach, by importance sampling with a cross-entropy-adapted proposal
//! ([`eha_rare::ce`]; the event and its score in [`eha_rare::eha`]).
//!
//! The runs go through the SIMD lanes in batches like a campaign's, spread over rayon's
//! threads; every result is a function of (campaign, detector, threshold, settings, seed)
//! only. All runs are kept in memory and the files are written at the end into a temporary
//! folder inside `OUT`, then moved into place, `rare_summary.parquet` last: its presence means
//! the folder is complete. A killed estimate leaves no result file (there is no resume: the
//! adaptive levels are short, and an estimate is rerun whole).

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use eha_campaign::Campaign;
use eha_rare::ce::{self, Level, Outcome, Settings};
use eha_rare::eha::{FalseAlarm, RunFacts};
use eha_results::ResultFile;
use eha_results::rare::{rare_levels_table, rare_metadata, rare_runs_table, rare_summary_table};
use eha_results::schema::runs as r;
use eha_sim::BATCH;

/// The files of an estimate, `rare_summary.parquet` last.
const FILES: [&str; 4] = [
    "rare_runs.parquet",
    "rare_levels.parquet",
    "campaign.toml",
    "rare_summary.parquet",
];

/// The `rare` command's options.
#[derive(clap::Args)]
pub struct Options {
    /// The detector, by the name the results use (a built-in such as `pi`, or a user detector).
    #[arg(long)]
    pub detector: String,
    /// The threshold: a false alarm is `|F_hat| > gamma * bound` confirmed over n_c samples.
    #[arg(long)]
    pub gamma: f64,
    /// Confirmation count, samples.
    #[arg(long, default_value_t = 1)]
    pub n_c: u32,
    /// Runs per adaptive level of the cross-entropy method.
    #[arg(long, default_value_t = 1000)]
    pub runs_per_level: u64,
    /// Runs of the final importance-sampling stage (default: --runs-per-level).
    #[arg(long)]
    pub final_runs: Option<u64>,
    /// Seed of the draws, the sensor noise and the untilted quantities (default: the
    /// campaign's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Share of a level's runs the proposal is refitted on.
    #[arg(long, default_value_t = 0.1)]
    pub rho: f64,
    /// Lowest score resolved (default gamma / 4): the levels' quantiles must lie above it.
    #[arg(long)]
    pub score_floor: Option<f64>,
    /// Adapt only the proposal's mean (by default its per-dimension scales too).
    #[arg(long)]
    pub mean_only: bool,
    /// An output folder of `eha-mc worst-case` on the same box: one more chain of levels
    /// starts at its worst scenario (each coordinate at most 3 sd from the nominal), and the
    /// final stage draws from the mixture of the chains' proposals. Repeat for several.
    #[arg(long, value_name = "WORST_DIR")]
    pub start: Vec<std::path::PathBuf>,
    /// The nominal distribution's share of the final mixture (defensive importance sampling:
    /// every weight at most 1 / SHARE). Default 0.1 with --start, 0 without.
    #[arg(long, value_name = "SHARE")]
    pub defensive: Option<f64>,
    /// Compare with a plain campaign's results folder (`eha-mc campaign` on the same box):
    /// its fault-free runs' false alarms, with a Clopper-Pearson interval.
    #[arg(long, value_name = "DIR")]
    pub plain: Option<std::path::PathBuf>,
    /// Replace an earlier estimate in OUT.
    #[arg(long)]
    pub force: bool,
}

pub fn rare(path: &Path, out: &Path, opts: &Options) -> Result<()> {
    let mut campaign = Campaign::load(path)?;
    let seed = opts.seed.unwrap_or(campaign.seed);
    campaign.seed = seed;
    campaign.spec.seed = seed;
    let floor = opts.score_floor.unwrap_or(opts.gamma / 4.0);
    let problem = FalseAlarm::new(campaign, &opts.detector, opts.gamma, opts.n_c, floor)
        .with_context(|| format!("{}", path.display()))?;
    let starts = opts
        .start
        .iter()
        .enumerate()
        .map(|(i, dir)| start_of(dir, &problem, i + 1))
        .collect::<Result<Vec<_>>>()?;
    let defensive = opts
        .defensive
        .unwrap_or(if starts.is_empty() { 0.0 } else { 0.1 });
    let settings = Settings {
        runs_per_level: opts.runs_per_level,
        final_runs: opts.final_runs.unwrap_or(opts.runs_per_level),
        rho: opts.rho,
        adapt_scale: !opts.mean_only,
        seed,
        batch: BATCH,
        starts,
        defensive,
        ..Settings::default()
    };
    // Refuse what can be refused before any run.
    let plain = opts
        .plain
        .as_deref()
        .map(|dir| plain_estimate(dir, &problem))
        .transpose()?;
    crate::check_output_folder(out, opts.force, &FILES, "estimate", "a rare-event estimate")?;
    settings.check()?;

    eprintln!(
        "estimating P(false alarm) per fault-free run of {}: detector {}, gamma {}, n_c {}; \
         {} tilted quantities, {} runs per level",
        path.display(),
        problem.detector_name,
        problem.gamma,
        problem.n_c,
        problem.dim(),
        settings.runs_per_level
    );
    let started = Instant::now();
    let done = AtomicU64::new(0);
    let score = |draws: &[ce::Draw]| {
        let scored = problem.score(draws);
        done.fetch_add(draws.len() as u64, Ordering::Relaxed);
        scored
    };
    let mut number = 0;
    let mut observe = |level: &Level| {
        number += 1;
        eprintln!(
            "level {}: threshold {:.6} ({} runs at or above it), {:.0} s",
            number - 1,
            level.threshold,
            level.elite,
            started.elapsed().as_secs_f64()
        );
    };
    let outcome = ce::cross_entropy_observed(
        &settings,
        problem.dim(),
        problem.gamma,
        &score,
        &mut observe,
    )?;
    let wall = started.elapsed().as_secs_f64();

    crate::with_output_folder(out, || write(out, &problem, &outcome, &settings))?;
    print(&problem, &outcome, &settings, wall, path);
    if let Some(plain) = plain {
        print_plain(&plain, &outcome);
    }
    println!("results in {}", out.display());
    Ok(())
}

/// How far a chain's start may lie from the nominal, in standard deviations of the
/// standard-normal space: a worst case on a range's end maps to an infinite `z`.
const START_REACH: f64 = 3.0;

/// The start of a chain at the worst scenario of a `worst-case` folder.
fn start_of(dir: &Path, problem: &FalseAlarm, chain: usize) -> Result<Vec<f64>> {
    let worst = eha_results::worst::read_worst(dir)
        .with_context(|| format!("--start {}", dir.display()))?;
    let campaign = Campaign::load(&dir.join("campaign.toml"))
        .with_context(|| format!("--start {}: no campaign.toml", dir.display()))?;
    if campaign.name != problem.campaign().name {
        eprintln!(
            "warning: --start {} searched campaign `{}`, not `{}`: its worst case is a start \
             on another box",
            dir.display(),
            campaign.name,
            problem.campaign().name
        );
    }
    let (start, missing) = problem.start_at(&worst.scenario, START_REACH);
    if !missing.is_empty() {
        eprintln!(
            "note: --start {}: its worst case does not set {}; the chain starts at their \
             nominal (z = 0)",
            dir.display(),
            missing.join(", ")
        );
    }
    if start.iter().any(|z| !z.is_finite()) {
        bail!(
            "--start {}: its worst case lies outside this campaign's distributions",
            dir.display()
        );
    }
    eprintln!(
        "chain {chain} starts at the worst case of {} ({} {} of detector {})",
        dir.display(),
        worst.objective_kind,
        worst.value,
        worst.detector
    );
    Ok(start)
}

/// Write the files into a temporary folder inside `out`, then move them into place,
/// `rare_summary.parquet` last.
fn write(
    out: &Path,
    problem: &FalseAlarm,
    outcome: &Outcome<RunFacts>,
    settings: &Settings,
) -> Result<()> {
    let tmp = tempfile::Builder::new()
        .prefix(".rare-")
        .tempdir_in(out)
        .with_context(|| format!("cannot write into {}", out.display()))?;
    let meta = rare_metadata(problem, settings);
    let t = tmp.path();
    eha_store::write_parquet(&t.join(FILES[0]), &rare_runs_table(problem, outcome), &meta)?;
    eha_store::write_parquet(
        &t.join(FILES[1]),
        &rare_levels_table(problem, outcome, settings),
        &meta,
    )?;
    eha_results::tables::write_campaign_copy(t, problem.campaign(), None)?;
    eha_store::write_parquet(
        &t.join(FILES[3]),
        &rare_summary_table(problem, outcome, settings),
        &meta,
    )?;
    // An earlier estimate's summary goes first, so that the folder never shows a complete
    // estimate of mixed files.
    let _ = std::fs::remove_file(out.join(FILES[3]));
    for name in FILES {
        std::fs::rename(t.join(name), out.join(name))
            .with_context(|| format!("cannot move {name} into {}", out.display()))?;
    }
    Ok(())
}

fn print(
    problem: &FalseAlarm,
    outcome: &Outcome<RunFacts>,
    settings: &Settings,
    wall: f64,
    path: &Path,
) {
    let e = &outcome.estimate;
    println!(
        "rare-event estimate of P(false alarm) per fault-free run of {} ({}): detector {}, \
         gamma {}, n_c {}",
        path.display(),
        problem.campaign().name,
        problem.detector_name,
        problem.gamma,
        problem.n_c
    );
    println!(
        "method: {}",
        ce::method(1 + settings.starts.len(), settings.defensive)
    );
    println!("assumptions: {}", ce::ASSUMPTIONS);
    for (i, level) in outcome.levels.iter().enumerate() {
        println!(
            "  level {i}: {} runs, threshold {:.6}, {} at or above (rho {})",
            settings.runs_per_level, level.threshold, level.elite, level.rho
        );
    }
    if !outcome.reached {
        println!(
            "warning: the levels stalled below gamma (the score's top quantile stopped rising: \
             noise, or the box's edge); the final stage ran from the last proposal, so the \
             estimate is unbiased but may rest on few hits"
        );
    }
    if outcome.mixture.components.len() == 1 {
        println!(
            "  final stage: {} runs from the adapted proposal, {} false alarms",
            e.runs, e.hits
        );
    } else {
        let last = outcome.levels.len() as u32;
        let chains = 1 + settings.starts.len();
        println!(
            "  final stage: {} runs, {} false alarms, from a mixture of:",
            e.runs, e.hits
        );
        for (k, (n, _)) in outcome.mixture.components.iter().enumerate() {
            let hits = outcome
                .points
                .iter()
                .filter(|p| {
                    p.stage == last
                        && p.score >= problem.gamma
                        && outcome.mixture.component_of(p.run_id) == k
                })
                .count();
            let what = if k < chains {
                format!("chain {k}'s proposal")
            } else {
                "the nominal distribution (defensive)".to_owned()
            };
            println!("    {n} runs from {what}: {hits} false alarms");
        }
    }
    match e.interval {
        Some((lo, hi)) => println!(
            "P(false alarm) = {:.4e}  [95 %: {lo:.4e}, {hi:.4e}], standard error {:.3e} ({:.1} %)",
            e.p,
            e.std_error,
            100.0 * e.std_error / e.p
        ),
        None => println!(
            "P(false alarm): no false alarm among the final stage's runs, so no estimate and no \
             interval (0 proves nothing here)"
        ),
    }
    println!(
        "effective sample size (Kish): {:.0} of {} runs over all weights, {:.1} over the {} \
         hits",
        e.ess, e.runs, e.hit_ess, e.hits
    );
    if e.hits > 0 && e.hit_ess < eha_rare::ce::HIT_ESS_WARNING {
        println!(
            "warning: the hits' effective sample size is {:.1}: a few heavy weights carry the \
             estimate and its interval is likely too narrow; rerun with more --runs-per-level \
             or --final-runs",
            e.hit_ess
        );
    }
    let diverged = eha_results::rare::diverged_final_runs(outcome);
    if diverged > 0 {
        println!(
            "note: {diverged} final-stage runs diverged; they are scored on their samples \
             before divergence"
        );
    }
    let names = problem.keys(true);
    println!(
        "{}final proposal in the standard-normal space (mean, sd):",
        if settings.starts.is_empty() {
            ""
        } else {
            "chain 0's "
        }
    );
    for (j, name) in names.iter().enumerate() {
        println!(
            "  {name:<22} {:+.3}  {:.3}",
            outcome.proposal.mean[j], outcome.proposal.sd[j]
        );
    }
    println!(
        "{} runs in all ({} levels of {}, final {}) in {wall:.1} s: {:.0} runs/s on {} threads",
        outcome.total_runs(),
        outcome.levels.len(),
        settings.runs_per_level,
        e.runs,
        outcome.total_runs() as f64 / wall,
        rayon::current_num_threads()
    );
    println!("interval: {}", ce::INTERVAL_METHOD);
}

/// A plain campaign's false alarms over its fault-free runs.
struct Plain {
    dir: std::path::PathBuf,
    runs: u64,
    hits: u64,
    /// Fault-free runs that diverged, left out of `runs` as the campaign's summary leaves
    /// them out.
    diverged: u64,
}

/// Count the fault-free, not diverged runs of the campaign results in `dir` and those that
/// false-alarm at the problem's threshold (`fa_gamma >= gamma`).
fn plain_estimate(dir: &Path, problem: &FalseAlarm) -> Result<Plain> {
    let campaign = Campaign::load(&dir.join("campaign.toml"))
        .with_context(|| format!("--plain {}: not a campaign output folder", dir.display()))?;
    let top = campaign
        .grid
        .gammas
        .iter()
        .copied()
        .fold(f64::MIN, f64::max);
    if problem.gamma > top {
        bail!(
            "--plain {}: its grid's highest gamma is {top}, below --gamma {} (a run's fa_gamma \
             is capped there, so its false alarms at {} are not known)",
            dir.display(),
            problem.gamma,
            problem.gamma
        );
    }
    if !campaign.grid.confirmations.contains(&problem.n_c) {
        bail!(
            "--plain {}: its grid has no n_c = {} (it has {:?})",
            dir.display(),
            problem.n_c,
            campaign.grid.confirmations
        );
    }
    if campaign.seed == problem.campaign().seed {
        eprintln!(
            "warning: --plain {} has the seed of this estimate ({}): a rare-event run and the \
             plain run of the same id share their sensor noise and their untilted draws, so the \
             two estimates are not independent; pass another --seed",
            dir.display(),
            campaign.seed
        );
    }
    if campaign.name != problem.campaign().name {
        eprintln!(
            "warning: --plain {} holds campaign `{}`, not `{}`: the comparison is only \
             meaningful on the same box",
            dir.display(),
            campaign.name,
            problem.campaign().name
        );
    }
    let file = ResultFile::read(&dir.join("runs.parquet"))?;
    let kind = file.strs(&r::FAULT_KIND)?;
    let diverged = file.bools(&r::DIVERGED)?;
    let fa = file.f64s(&r::FA_GAMMA.of(&problem.detector_name, problem.n_c))?;
    let (mut runs, mut hits, mut lost) = (0, 0, 0);
    for i in 0..kind.len() {
        if kind[i].as_deref() != Some("none") {
            continue;
        }
        if diverged[i] == Some(false) {
            runs += 1;
            hits += u64::from(fa[i].is_some_and(|g| g >= problem.gamma));
        } else {
            lost += 1;
        }
    }
    if runs == 0 {
        bail!("--plain {}: no fault-free run", dir.display());
    }
    Ok(Plain {
        dir: dir.to_owned(),
        runs,
        hits,
        diverged: lost,
    })
}

fn print_plain(plain: &Plain, outcome: &Outcome<RunFacts>) {
    let (_, lo, hi) = eha_campaign::clopper_pearson(plain.hits, plain.runs, 0.95)
        .expect("a plain campaign with counted runs");
    let p = plain.hits as f64 / plain.runs as f64;
    println!(
        "plain Monte Carlo ({}): {} of {} fault-free runs false-alarm: {p:.4e} \
         [Clopper-Pearson 95 %: {lo:.4e}, {hi:.4e}]",
        plain.dir.display(),
        plain.hits,
        plain.runs
    );
    if plain.diverged > 0 {
        println!(
            "note: {} plain fault-free runs diverged and are left out, as the campaign's \
             summary leaves them out; the rare-event estimate scores its diverged runs on their \
             samples before divergence",
            plain.diverged
        );
    }
    let e = &outcome.estimate;
    let verdict = match e.interval {
        Some((_, b)) if plain.hits == 0 && b <= hi => {
            "lies within the plain interval (zero plain events: an upper bound only)"
        }
        Some(_) if plain.hits == 0 => "reaches above the plain upper bound (zero plain events)",
        Some((a, b)) if a <= p && p <= b => "covers the plain estimate",
        Some((a, b)) if b < lo || a > hi => "misses the plain estimate and its interval",
        Some(_) => "misses the plain estimate but overlaps its interval",
        None => "does not exist (no hit)",
    };
    println!(
        "the rare-event interval {verdict}; runs: {} rare-event against {} plain fault-free \
         ({:.1}x fewer)",
        outcome.total_runs(),
        plain.runs,
        plain.runs as f64 / outcome.total_runs() as f64
    );
}
