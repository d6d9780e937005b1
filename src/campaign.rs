//! `campaign`: run a campaign's runs (or one shard's) in parallel into its results folder.
//!
//! The folder's protocol (the lock, chunks saved as runs finish, `--resume` and `--force`,
//! damaged chunks set aside, the assembly with `summary.parquet` last, done as the chunks are
//! saved in a fresh start) is eha-results' [`CampaignFolder`]; this module adds what a
//! terminal needs: the progress bar, the messages, and the signals.
//!
//! A campaign with a stopping rule (`[stop]`) runs look by look: the runs up to each look,
//! then the look, judged from the chunks on disk (so a resumed campaign judges exactly what
//! an uninterrupted one does), until one decides; its folder is then assembled as a
//! fixed-count campaign of that many runs, with the decision in `stop.toml`. A shard of such
//! a campaign runs its whole share; the merge decides.
//!
//! SIGINT (Ctrl-C) and SIGTERM (what Slurm and Kubernetes send before they kill) stop the
//! campaign after the chunk in progress, which is written, and print how to resume; a second
//! signal ends the process at once, which also leaves only whole files.

use std::fmt;
use std::ops::Range;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use eha_campaign::{
    Campaign, Decision, Look, Outcome, Shard, ShardSource, StopRule, SummaryRow, execute,
};
use eha_results::{CampaignFolder, Existing, Opened, StopCounts};
use indicatif::{ProgressBar, ProgressStyle};

/// How the `campaign` command was asked to run (its command-line options).
#[derive(clap::Args)]
pub struct Options {
    /// Override the file's `runs`.
    #[arg(long)]
    pub runs: Option<u64>,
    /// Replace results (finished or interrupted) already in the output folder.
    #[arg(long, conflicts_with = "resume")]
    pub force: bool,
    /// Continue an interrupted campaign from its finished chunks (or start it, if the
    /// folder holds nothing yet).
    #[arg(long)]
    pub resume: bool,
    /// Run only shard I of N (contiguous share of the run ids). Without it, a Slurm job
    /// array or a Kubernetes indexed job gives the shard through its environment.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Shard count of a Kubernetes indexed job (its `completions`), whose pods are only
    /// told their index (JOB_COMPLETION_INDEX).
    #[arg(long, value_name = "N")]
    pub shards: Option<u64>,
    /// Runs per chunk file: a kill loses at most the chunk in progress. Default 512, or
    /// fewer (not below 64) where a run has many score rows, so that a chunk holds at most
    /// 262 144 of them.
    #[arg(long)]
    pub chunk_runs: Option<u64>,
}

/// Score rows a chunk holds at most by default ([`default_chunk_runs`]).
const CHUNK_SCORE_ROWS: u64 = 1 << 18;

/// Runs per chunk without `--chunk-runs`: 512, or fewer for runs of `rows` score rows each
/// (detectors times grid points), so that a chunk holds at most [`CHUNK_SCORE_ROWS`], but at
/// least 64 (two batches of lanes per thread on two cores). A chunk's runs are in memory
/// up to three times over while they run, wait and are written (`eha_campaign::execute`),
/// and a chunk's scores again when the results are assembled: with chunks of 512 runs a
/// 1 000-gamma grid at three confirmation counts and two detectors (6 000 score rows a run)
/// needed 1.2 GB, with 64 runs 0.24 GB (`benches/README.md`). The files written do not depend
/// on the chunks (tested, byte for byte).
pub fn default_chunk_runs(rows: u64) -> u64 {
    (CHUNK_SCORE_ROWS / rows.max(1)).clamp(64, 512)
}

/// The campaign stopped on SIGINT or SIGTERM; its finished chunks are saved. `main` exits
/// with status 130 for it.
#[derive(Debug)]
pub struct Interrupted {
    saved: u64,
    total: u64,
    resume: String,
}

impl fmt::Display for Interrupted {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "interrupted: {} of {} runs are saved; continue with `{}`",
            self.saved, self.total, self.resume
        )
    }
}

impl std::error::Error for Interrupted {}

pub fn campaign(path: &Path, out: &Path, opts: &Options) -> Result<()> {
    let mut campaign = Campaign::load(path)?;
    if let Some(runs) = opts.runs {
        campaign = campaign.with_runs(runs)?;
    }
    let detectors = campaign
        .detectors()
        .with_context(|| format!("{}: detectors", path.display()))?;
    let chunk_runs = match opts.chunk_runs {
        Some(0) => bail!("--chunk-runs 0: a chunk holds at least 1 run"),
        Some(n) => n,
        None => default_chunk_runs((detectors.names().len() * campaign.grid.len()) as u64),
    };
    let shard = shard_of(opts)?;
    let (folder, ids) = match shard {
        Some((s, source)) => {
            let ids = s.runs(campaign.runs);
            eprintln!(
                "shard {s} (from {source}): runs {} to {} of {}",
                ids.start, ids.end, campaign.runs
            );
            (out.join(s.folder_name()), ids)
        }
        None => (out.to_path_buf(), 0..campaign.runs),
    };
    let shard = shard.map(|(s, _)| s);
    let resume_command = resume_command(path, out, opts.runs, shard);
    let existing = match (opts.force, opts.resume) {
        (true, _) => Existing::Replace,
        (false, true) => Existing::Resume,
        (false, false) => Existing::Refuse,
    };
    let folder = match CampaignFolder::open(&folder, &campaign, shard, ids.clone(), existing)? {
        Opened::Complete(rows) => {
            eprintln!(
                "{} already holds this campaign's finished results",
                folder.display()
            );
            print_summary(&campaign, &rows);
            print_decision_of(&folder)?;
            return Ok(());
        }
        Opened::Ready(folder) => folder,
    };
    for aside in folder.set_aside() {
        eprintln!(
            "damaged chunk {}: {}; set aside in {}, its runs {}..{} are run again",
            aside.damage.file.display(),
            aside.damage.reason,
            aside.moved_to.display(),
            aside.runs.start,
            aside.runs.end
        );
    }
    let chunks = folder.chunks().to_path_buf();
    let saved_before: u64 = folder.done().iter().map(|r| r.end - r.start).sum();
    if saved_before > 0 {
        eprintln!(
            "resuming: {saved_before} of {} runs are already done, in {} chunks",
            ids.end - ids.start,
            folder.done().len()
        );
    }
    // A shard runs its whole share: the merge judges the looks over every shard's runs.
    let rule = campaign.stop.as_ref().filter(|_| shard.is_none());
    if let (Some(rule), Some(s)) = (&campaign.stop, shard) {
        eprintln!(
            "stopping rule on `{}`: shard {s} runs its whole share (shards do not stop on \
             their own); merging the shards with `eha-mc summary {}` finds the run count it \
             stops at",
            rule.detector,
            out.display()
        );
    }
    // A fresh start with no stopping rule assembles the results as the chunks are saved; a
    // resume, or a campaign a rule may cut short, lays the saved chunks end to end at the end.
    let mut assembly = match rule.map_or_else(|| folder.assembly(&campaign), |_| Ok(None)) {
        Ok(assembly) => assembly,
        Err(err) => {
            if folder.created() {
                // Nothing run yet in a folder we made: leave no trace.
                folder.discard();
            }
            return Err(err.into());
        }
    };
    let signalled = stop_on_signals()?;
    let progress = progress_bar(ids.end - ids.start);
    progress.set_position(saved_before);
    let started = Instant::now();
    let mut ran = 0u64;
    let mut run = |gaps: Vec<Range<u64>>| -> Result<()> {
        gaps.into_iter().try_for_each(|gap| {
            execute(
                &campaign,
                &detectors,
                gap,
                chunk_runs,
                |chunk| -> Result<()> {
                    let saved = folder.save_chunk(chunk)?;
                    progress.inc(chunk.len() as u64);
                    ran += chunk.len() as u64;
                    if let (Some(assembly), Some(saved)) = (assembly.as_mut(), saved) {
                        assembly.add(saved)?;
                    }
                    if signalled.load(Ordering::SeqCst) {
                        return Err(Interrupted {
                            saved: saved_before + ran,
                            total: ids.end - ids.start,
                            resume: resume_command.clone(),
                        }
                        .into());
                    }
                    Ok(())
                },
            )
        })
    };
    let result = match rule {
        None => run(folder.missing()).map(|()| None),
        Some(rule) => run_to_decision(&campaign, rule, &folder, &progress, &mut run),
    };
    progress.finish_and_clear();
    let decision = match result {
        Ok(decision) => decision,
        Err(err) => {
            let saved = saved_before + ran;
            if saved == 0 && folder.created() {
                // Nothing of value in a folder we made: leave no trace.
                folder.discard();
            }
            if err.is::<Interrupted>() || saved == 0 {
                return Err(err);
            }
            return Err(err.context(format!(
                "{saved} of {} runs are saved in {}; once the cause is fixed, continue with \
                 `{resume_command}`",
                ids.end - ids.start,
                chunks.display()
            )));
        }
    };

    if assembly.is_some() {
        eprintln!("finishing the results in {}", folder.path().display());
    } else {
        eprintln!(
            "assembling the results of {} chunks in {}",
            folder.saved_chunks()?.len(),
            folder.path().display()
        );
    }
    let assembled = match (&decision, assembly) {
        (None, Some(assembly)) => assembly.finish(),
        (None, None) => folder.assemble(&campaign),
        (Some(decision), _) => folder.assemble_decided(&campaign, decision),
    };
    let rows = assembled.with_context(|| {
        format!(
            "every run is saved in {}, but assembling them failed; once the cause is \
             fixed, `{resume_command}` assembles them again",
            chunks.display()
        )
    })?;
    folder.remove_chunks().with_context(|| {
        format!(
            "results are complete, but {} could not be removed",
            chunks.display()
        )
    })?;
    // End to end: the runs, their chunk files and the assembled results.
    let wall = started.elapsed().as_secs_f64();

    print_summary(&campaign, &rows);
    if let Some(decision) = &decision {
        print_decision(decision, folder.path());
    }
    let first = &rows[0];
    println!(
        "{} runs ({} diverged) in {wall:.1} s: {:.0} runs/s on {} threads with {} lanes; results \
         in {}",
        first.runs + first.diverged,
        first.diverged,
        ran as f64 / wall,
        rayon::current_num_threads(),
        eha_simd::Isa::detect(),
        folder.path().display()
    );
    Ok(())
}

/// Run a campaign with a stopping rule look by look: the runs up to each look (those not
/// saved yet), then the look, judged from the chunks on disk, until one decides or the last
/// is made. Chunks end at the looks, so no run past the deciding look is made.
fn run_to_decision(
    campaign: &Campaign,
    rule: &StopRule,
    folder: &CampaignFolder,
    progress: &ProgressBar,
    run: &mut impl FnMut(Vec<Range<u64>>) -> Result<()>,
) -> Result<Option<Decision>> {
    let missing = folder.missing();
    let looks = rule.looks(campaign.runs);
    let mut counts = StopCounts::new();
    let mut from = 0;
    for &at in &looks {
        let gaps = missing
            .iter()
            .map(|g| g.start.max(from)..g.end.min(at))
            .filter(|g| g.start < g.end)
            .collect();
        run(gaps)?;
        folder.read_counts(rule, &mut counts, at)?;
        let made = rule.looks_made(campaign.runs, counts.end(), |n| counts.tally(n));
        if let Some(look) = made.last() {
            let verdict = match looks.get(made.len()) {
                Some(next) if look.outcome == Outcome::Undecided => {
                    format!("not decided, going on to {next} runs")
                }
                _ => look.outcome.to_string(),
            };
            progress.suspend(|| {
                eprintln!(
                    "look {} of {} at {} runs: {}: {verdict}",
                    made.len(),
                    looks.len(),
                    look.runs,
                    look_counts(look),
                );
            });
        }
        if let Some(decision) = rule.decision(campaign.runs, made) {
            return Ok(Some(decision));
        }
        from = at;
    }
    unreachable!("the last look always decides")
}

/// A look's counts and interval, for a message.
fn look_counts(look: &Look) -> String {
    let interval = match (look.estimate, look.lo, look.hi) {
        (Some(p), Some(lo), Some(hi)) => format!(", P = {p:.4} [{lo:.4}, {hi:.4}]"),
        _ => String::new(),
    };
    format!(
        "{} false alarms in {} counted runs{interval}",
        look.false_alarms, look.counted
    )
}

/// Print a stopping rule's decision (see [`eha_campaign::Decision`]).
pub fn print_decision(d: &Decision, folder: &Path) {
    let question = match d.question.as_str() {
        "false_alarm_target" => format!("is P(false alarm) at most {}?", d.target),
        _ => format!(
            "is P(false alarm) known to a relative width of {}?",
            d.target
        ),
    };
    let looks: Vec<String> = d.planned_looks.iter().map(u64::to_string).collect();
    println!(
        "stopping rule on {} at gamma = {}, n_c = {}: {question} {} at {} runs ({}, {} diverged)",
        d.detector,
        d.gamma,
        d.n_c,
        d.outcome,
        d.runs,
        d.looks.last().map_or_else(String::new, look_counts),
        d.diverged
    );
    println!(
        "interval: {:.2} % Clopper-Pearson at each of the {} planned looks ({}), Bonferroni: 95 % \
         over all of them; the decision is in {}",
        d.confidence * 100.0,
        d.planned_looks.len(),
        looks.join(", "),
        folder.join(eha_results::STOP_FILE).display()
    );
}

/// Print the decision in `folder/stop.toml`, if it holds one.
pub fn print_decision_of(folder: &Path) -> Result<()> {
    if let Some(decision) = eha_results::read_decision(folder)? {
        print_decision(&decision, folder);
    }
    Ok(())
}

/// The shard to run: `--shard I/N`, else the scheduler's environment, else none.
fn shard_of(opts: &Options) -> Result<Option<(Shard, ShardSource)>> {
    if let Some(text) = &opts.shard {
        let shard = Shard::parse(text)?;
        if let Some(n) = opts.shards.filter(|&n| n != shard.count) {
            bail!("--shards {n} disagrees with --shard {text}");
        }
        return Ok(Some((shard, ShardSource::Flag)));
    }
    let found = Shard::from_env(|name| std::env::var(name).ok(), opts.shards)?;
    if found.is_none() && opts.shards.is_some() {
        bail!(
            "--shards N is the count of a Kubernetes indexed job, but JOB_COMPLETION_INDEX is \
             not set; give the shard with --shard I/N"
        );
    }
    Ok(found)
}

/// The command that continues this campaign.
fn resume_command(path: &Path, out: &Path, runs: Option<u64>, shard: Option<Shard>) -> String {
    let mut cmd = format!("eha-mc campaign {} --out {}", path.display(), out.display());
    if let Some(runs) = runs {
        cmd.push_str(&format!(" --runs {runs}"));
    }
    if let Some(s) = shard {
        cmd.push_str(&format!(" --shard {s}"));
    }
    cmd + " --resume"
}

/// A flag raised by the first SIGINT or SIGTERM; the second ends the process with status 130.
fn stop_on_signals() -> Result<Arc<AtomicBool>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let flag = Arc::new(AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM] {
        // In this order: the shutdown checks the flag before the second handler raises it.
        signal_hook::flag::register_conditional_shutdown(signal, 130, Arc::clone(&flag))?;
        signal_hook::flag::register(signal, Arc::clone(&flag))?;
    }
    Ok(flag)
}

/// Runs done, rate and time left on stderr; indicatif hides it when stderr is not a terminal,
/// so a log or a pipe gets no control characters. Also `sensitivity`'s.
pub(crate) fn progress_bar(runs: u64) -> ProgressBar {
    let bar = ProgressBar::new(runs);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar}] {pos}/{len} runs  {per_sec}  {eta} left",
        )
        .expect("static template"),
    );
    bar
}

pub fn print_summary(campaign: &Campaign, rows: &[SummaryRow]) {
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
    let width = rows
        .iter()
        .map(|r| r.detector.as_str().len())
        .max()
        .unwrap_or(0)
        .max(3);
    // The per-hour column converts the upper bound per run with the campaign's mean
    // fault-free time per counted run (`PER_HOUR_ASSUMPTION`, printed below).
    let hours = (first.runs > 0).then(|| first.healthy_hours / first.runs as f64);
    println!(
        "{:<width$} {:>7} {:>4} {:>26} {:>26} {:>6} {:>6} {:>6} {:>9} {:>10}",
        "det",
        "gamma",
        "n_c",
        "P(false alarm) [95 %]",
        "P(missed) [95 %]",
        "p50ms",
        "p95ms",
        "p99ms",
        "FA/h",
        "P/h <="
    );
    let shown = printed_rows(rows);
    for r in shown.iter().map(|&i| &rows[i]) {
        let per_hour = match (r.fa, hours) {
            (Some((_, _, hi)), Some(t)) if t > 0.0 => {
                format!("{:.2e}", eha_campaign::per_hour_from_per_run(hi, t))
            }
            _ => "-".into(),
        };
        println!(
            "{:<width$} {:>7.3} {:>4} {:>26} {:>26} {:>6} {:>6} {:>6} {:>9} {:>10}",
            r.detector.as_str(),
            r.gamma,
            r.n_c,
            interval(r.fa),
            interval(r.md),
            ms(r.latency.map(|l| l[0])),
            ms(r.latency.map(|l| l[1])),
            ms(r.latency.map(|l| l[2])),
            r.fa_per_hour()
                .map_or_else(|| "-".into(), |v| format!("{v:.2}")),
            per_hour,
        );
    }
    println!(
        "FA/h: false-alarm episodes per fault-free hour; P/h <=: the upper bound of P(false \
         alarm) per run as a rate per fault-free hour, -ln(1 - P) / t, assuming {}",
        eha_campaign::PER_HOUR_ASSUMPTION
    );
    println!("intervals: {}", eha_campaign::INTERVAL_METHOD);
    if !campaign.spec.sampling.is_random() {
        println!("note: {}", eha_campaign::SOBOL_INTERVALS);
    }
    if shown.len() < rows.len() {
        println!(
            "{} of {} rows shown (at most {PRINTED_PER_GROUP} gammas per detector and n_c, the \
             lowest and the highest among them); every row is in summary.parquet",
            shown.len(),
            rows.len()
        );
    }
}

/// Rows of the summary printed in full: every one up to this many.
const PRINTED_ROWS: usize = 200;
/// Beyond [`PRINTED_ROWS`], gammas printed per detector and confirmation count.
const PRINTED_PER_GROUP: usize = 12;

/// The indices of the summary rows the console shows, in order: all of a summary of up to
/// [`PRINTED_ROWS`] rows; of a larger one (a fine threshold grid: 6 000 rows for 1 000
/// gammas at three confirmation counts and two detectors), per detector and confirmation
/// count [`PRINTED_PER_GROUP`] gammas evenly spread over its rows, the first and the last
/// among them. `summary.parquet` has every row.
fn printed_rows(rows: &[SummaryRow]) -> Vec<usize> {
    if rows.len() <= PRINTED_ROWS {
        return (0..rows.len()).collect();
    }
    let mut groups: Vec<((&str, u32), Vec<usize>)> = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let key = (r.detector.as_str(), r.n_c);
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, members)) => members.push(i),
            None => groups.push((key, vec![i])),
        }
    }
    let mut shown: Vec<usize> = groups
        .iter()
        .flat_map(|(_, members)| {
            let n = members.len();
            let picks = PRINTED_PER_GROUP.min(n);
            // Evenly spread ranks, from the first to the last.
            (0..picks).map(move |j| {
                let rank = if picks == 1 {
                    0
                } else {
                    j * (n - 1) / (picks - 1)
                };
                members[rank]
            })
        })
        .collect();
    shown.sort_unstable();
    shown.dedup();
    shown
}

#[cfg(test)]
mod print_tests {
    use super::{PRINTED_PER_GROUP, PRINTED_ROWS, printed_rows};
    use eha_campaign::SummaryRow;
    use eha_sim::DetectorName;

    fn row(detector: &str, gamma: f64, n_c: u32) -> SummaryRow {
        SummaryRow {
            detector: DetectorName::new(detector).unwrap(),
            gamma,
            n_c,
            runs: 10,
            fault_runs: 5,
            diverged: 0,
            fa_runs: 0,
            fa: None,
            missed: 0,
            md: None,
            latency: None,
            fa_episodes: 0,
            healthy_hours: 0.1,
        }
    }

    #[test]
    fn a_long_summary_prints_a_spread_of_gammas_per_detector_and_n_c() {
        // Grid order: per detector, gamma by gamma, each at every n_c.
        let grid = |gammas: usize| -> Vec<SummaryRow> {
            ["pi", "fo"]
                .iter()
                .flat_map(|d| {
                    (0..gammas).flat_map(move |g| [1, 10].map(|n| row(d, 0.5 + g as f64, n)))
                })
                .collect()
        };
        let short = grid(PRINTED_ROWS / 4);
        assert_eq!(printed_rows(&short), (0..short.len()).collect::<Vec<_>>());
        let long = grid(1_000);
        let shown = printed_rows(&long);
        assert_eq!(shown.len(), 4 * PRINTED_PER_GROUP);
        assert!(
            shown.windows(2).all(|w| w[0] < w[1]),
            "in the summary's order"
        );
        for d in ["pi", "fo"] {
            for n in [1, 10] {
                let gammas: Vec<f64> = shown
                    .iter()
                    .map(|&i| &long[i])
                    .filter(|r| r.detector.as_str() == d && r.n_c == n)
                    .map(|r| r.gamma)
                    .collect();
                assert_eq!(gammas.len(), PRINTED_PER_GROUP, "{d} {n}");
                assert_eq!(gammas[0], 0.5, "the lowest");
                assert_eq!(*gammas.last().unwrap(), 999.5, "the highest");
            }
        }
    }
}

#[cfg(test)]
mod chunk_tests {
    use super::default_chunk_runs;

    #[test]
    fn chunks_hold_512_runs_or_at_most_262_144_score_rows_and_never_below_64() {
        // bench.toml (2 detectors, 8 points), tune.toml (2 x 225), a 1 000-gamma grid at three
        // confirmation counts (2 x 3 000), and one wider still.
        assert_eq!(default_chunk_runs(16), 512);
        assert_eq!(default_chunk_runs(450), 512);
        assert_eq!(default_chunk_runs(600), 436);
        assert_eq!(default_chunk_runs(1_000), 262);
        assert_eq!(default_chunk_runs(6_000), 64);
        assert_eq!(default_chunk_runs(1_000_000), 64);
        assert_eq!(default_chunk_runs(0), 512);
    }
}
