//! `campaign`: run a campaign's runs (or one shard's) in parallel and write their results.
//!
//! Runs are written in chunks as they finish: `DIR/chunks/runs-A-B.parquet` and
//! `scores-A-B.parquet` hold runs `A..B`, each a complete file renamed into place, so a kill
//! at any moment leaves only whole chunks. A chunk counts once both of its files exist.
//! `--resume` runs only the chunks that are missing. When every chunk is there, the chunks
//! are laid end to end into `runs.parquet`, `scores.parquet` and `summary.parquet`
//! (written last: its presence means the folder is complete) and the chunk folder goes.
//!
//! SIGINT (Ctrl-C) and SIGTERM (what Slurm and Kubernetes send before they kill) stop the
//! campaign after the chunk in progress, which is written, and print how to resume; a second
//! signal ends the process at once, which also leaves only whole files.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use eha_campaign::{Campaign, Shard, ShardSource, SummaryRow, execute};
use indicatif::{ProgressBar, ProgressStyle};

use crate::assemble::{Part, assemble};
use crate::output;

/// The chunk folder inside a campaign's (or shard's) output folder.
pub const CHUNKS: &str = "chunks";

/// Result files a finished campaign folder holds.
const RESULTS: [&str; 3] = ["runs.parquet", "scores.parquet", "summary.parquet"];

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
    /// Runs per chunk file: a kill loses at most the chunk in progress.
    #[arg(long, default_value_t = 512)]
    pub chunk_runs: u64,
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
    if opts.chunk_runs == 0 {
        bail!("--chunk-runs 0: a chunk holds at least 1 run");
    }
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
    let copy = output::campaign_copy(&campaign, shard);
    let mut meta = output::metadata(&campaign);
    if let Some(s) = shard {
        meta.push((output::SHARD_KEY.into(), s.to_string()));
    }

    let created = !folder.exists();
    match prepare(&folder, shard.is_none(), &copy, opts)? {
        Prepared::Complete => {
            eprintln!(
                "{} already holds this campaign's finished results",
                folder.display()
            );
            let rows = crate::results::read_summary(&folder.join("summary.parquet"))?;
            print_summary(&campaign, &rows);
            return Ok(());
        }
        Prepared::Go => {}
    }
    let chunks = folder.join(CHUNKS);
    std::fs::create_dir_all(&chunks)
        .with_context(|| format!("cannot create {}", chunks.display()))?;
    remove_temporaries(&folder);
    remove_temporaries(&chunks);

    let done = completed_chunks(&chunks, &ids)?;
    let saved_before: u64 = done.iter().map(|r| r.end - r.start).sum();
    if saved_before > 0 {
        eprintln!(
            "resuming: {saved_before} of {} runs are already done, in {} chunks",
            ids.end - ids.start,
            done.len()
        );
    }
    let stop = stop_on_signals()?;
    let progress = progress_bar(ids.end - ids.start);
    progress.set_position(saved_before);
    let started = Instant::now();
    let mut ran = 0u64;
    let det_ids = detectors.ids();
    let result = missing(&ids, &done).into_iter().try_for_each(|gap| {
        execute(
            &campaign,
            &detectors,
            gap,
            opts.chunk_runs,
            |chunk| -> Result<()> {
                let (first, last) = (chunk[0].run_id, chunk[chunk.len() - 1].run_id + 1);
                // Scores first: the runs file completes the chunk.
                let (runs_file, scores_file) = chunk_files(&chunks, first..last);
                eha_store::write_parquet(&scores_file, &output::scores_table(chunk), &meta)?;
                eha_store::write_parquet(&runs_file, &output::runs_table(chunk, &det_ids), &meta)?;
                progress.inc(chunk.len() as u64);
                ran += chunk.len() as u64;
                if stop.load(Ordering::SeqCst) {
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
    });
    progress.finish_and_clear();
    if let Err(err) = result {
        let saved = saved_before + ran;
        if saved == 0 && created {
            // Nothing of value in a folder we made: leave no trace.
            let _ = std::fs::remove_dir_all(&folder);
        }
        if err.is::<Interrupted>() || saved == 0 {
            return Err(err);
        }
        return Err(err.context(format!(
            "{saved} of {} runs are saved in {}; once the cause is fixed, continue with `{resume_command}`",
            ids.end - ids.start,
            chunks.display()
        )));
    }

    let parts: Vec<Part> = completed_chunks(&chunks, &ids)?
        .into_iter()
        .map(|r| {
            let (runs, scores) = chunk_files(&chunks, r);
            Part { runs, scores }
        })
        .collect();
    eprintln!(
        "assembling the results of {} chunks in {}",
        parts.len(),
        folder.display()
    );
    let rows =
        assemble(&parts, ids.clone(), &folder, &campaign, &det_ids, &meta).with_context(|| {
            format!(
                "every run is saved in {}, but assembling them failed; once the cause is \
                 fixed, `{resume_command}` assembles them again",
                chunks.display()
            )
        })?;
    std::fs::remove_dir_all(&chunks).with_context(|| {
        format!(
            "results are complete, but {} could not be removed",
            chunks.display()
        )
    })?;
    // End to end: the runs, their chunk files and the assembled results.
    let wall = started.elapsed().as_secs_f64();

    print_summary(&campaign, &rows);
    let first = &rows[0];
    println!(
        "{} runs ({} diverged) in {wall:.1} s: {:.0} runs/s on {} threads; results in {}",
        first.runs + first.diverged,
        first.diverged,
        ran as f64 / wall,
        rayon::current_num_threads(),
        folder.display()
    );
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

enum Prepared {
    /// Run the missing chunks (all of them in a fresh folder).
    Go,
    /// `--resume` on a folder that already holds this campaign's finished results.
    Complete,
}

/// Check what `folder` holds against what was asked, and make it ready: refuse another
/// campaign's results or an interrupted campaign unless `--force` or `--resume` says what to
/// do with them, and write `campaign.toml` when starting afresh.
fn prepare(folder: &Path, whole: bool, copy: &str, opts: &Options) -> Result<Prepared> {
    let complete = folder.join("summary.parquet").exists();
    let chunks = folder.join(CHUNKS);
    let shards: Vec<PathBuf> = if whole {
        crate::assemble::shard_folders(folder)?
            .into_iter()
            .map(|(_, path)| path)
            .collect()
    } else {
        Vec::new()
    };
    let simulation = folder.join("trace.parquet");
    let taken = RESULTS.iter().any(|f| folder.join(f).exists()) || chunks.exists();
    if (taken || !shards.is_empty()) && opts.force {
        clear(folder, &shards)?;
    } else if opts.resume && simulation.exists() {
        bail!(
            "{} holds a simulation ({}), not a campaign to resume; choose another --out",
            folder.display(),
            simulation.display()
        );
    } else if taken && opts.resume {
        let theirs = std::fs::read_to_string(folder.join("campaign.toml")).with_context(|| {
            format!(
                "{} holds results but no campaign.toml, so they cannot be resumed; choose \
                 another --out, or pass --force to replace them",
                folder.display()
            )
        })?;
        if let Some(diff) = first_difference(&theirs, copy) {
            bail!(
                "{} holds another campaign (or the same with another --runs, --shard or \
                 eha-mc version), so it cannot be resumed: {diff}; choose another --out, or \
                 pass --force to replace it",
                folder.display()
            );
        }
        if complete {
            let _ = std::fs::remove_dir_all(&chunks);
            return Ok(Prepared::Complete);
        }
        return Ok(Prepared::Go);
    } else if taken && !complete {
        bail!(
            "{} holds an interrupted campaign (its chunks are in {}); pass --resume to \
             continue it, or --force to discard it",
            folder.display(),
            chunks.display()
        );
    } else if taken || !shards.is_empty() {
        let what = RESULTS
            .iter()
            .map(|f| folder.join(f))
            .find(|f| f.exists())
            .or_else(|| shards.first().cloned())
            .unwrap_or_else(|| chunks.clone());
        bail!(
            "{} already holds results ({}); choose another --out, or pass --force to replace them",
            folder.display(),
            what.display()
        );
    }
    std::fs::create_dir_all(folder)
        .with_context(|| format!("cannot create output folder {}", folder.display()))?;
    eha_store::write_file_atomic(&folder.join("campaign.toml"), copy.as_bytes())?;
    Ok(Prepared::Go)
}

/// Remove what a campaign writes into `folder`, and nothing else.
fn clear(folder: &Path, shards: &[PathBuf]) -> Result<()> {
    let remove = |p: &Path| -> Result<()> {
        let gone = if p.is_dir() {
            std::fs::remove_dir_all(p)
        } else {
            std::fs::remove_file(p)
        };
        match gone {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                Err(e).with_context(|| format!("--force: cannot remove {}", p.display()))
            }
            _ => Ok(()),
        }
    };
    for f in RESULTS.iter().chain(&["campaign.toml", CHUNKS]) {
        remove(&folder.join(f))?;
    }
    shards.iter().try_for_each(|s| remove(s))
}

/// The first line where two texts differ, for a message.
fn first_difference(a: &str, b: &str) -> Option<String> {
    let (mut la, mut lb) = (a.lines(), b.lines());
    for n in 1.. {
        match (la.next(), lb.next()) {
            (None, None) => return None,
            (x, y) if x == y => {}
            (x, y) => {
                return Some(format!(
                    "its campaign.toml has `{}` at line {n} where this one has `{}`",
                    x.unwrap_or("(end of file)"),
                    y.unwrap_or("(end of file)")
                ));
            }
        }
    }
    None
}

/// A killed writer's temporaries (`.name.pid-n.tmp`): never results, safe to remove.
fn remove_temporaries(folder: &Path) {
    let Ok(entries) = std::fs::read_dir(folder) else {
        return;
    };
    for entry in entries.filter_map(Result::ok) {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.ends_with(".tmp") {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// The two files of the chunk of runs `ids`.
fn chunk_files(chunks: &Path, ids: Range<u64>) -> (PathBuf, PathBuf) {
    let name =
        |kind: &str| chunks.join(format!("{kind}-{:012}-{:012}.parquet", ids.start, ids.end));
    (name("runs"), name("scores"))
}

/// The chunks in `chunks` with both files, in run-id order; each must lie inside `ids` and
/// none may overlap another.
fn completed_chunks(chunks: &Path, ids: &Range<u64>) -> Result<Vec<Range<u64>>> {
    let mut done = Vec::new();
    let entries =
        std::fs::read_dir(chunks).with_context(|| format!("cannot list {}", chunks.display()))?;
    for entry in entries {
        let name = entry?.file_name().to_string_lossy().into_owned();
        let Some(range) = name
            .strip_prefix("runs-")
            .and_then(|r| r.strip_suffix(".parquet"))
            .and_then(|r| r.split_once('-'))
            .and_then(|(a, b)| Some(a.parse::<u64>().ok()?..b.parse::<u64>().ok()?))
        else {
            continue;
        };
        if chunk_files(chunks, range.clone()).1.exists() {
            done.push(range);
        }
    }
    done.sort_by_key(|r| r.start);
    for r in &done {
        if r.start >= r.end || r.start < ids.start || r.end > ids.end {
            bail!(
                "{}: chunk of runs {}..{} lies outside this campaign's runs {}..{}",
                chunks.display(),
                r.start,
                r.end,
                ids.start,
                ids.end
            );
        }
    }
    if let Some(w) = done.windows(2).find(|w| w[0].end > w[1].start) {
        bail!(
            "{}: chunks {}..{} and {}..{} overlap; the folder was changed by hand",
            chunks.display(),
            w[0].start,
            w[0].end,
            w[1].start,
            w[1].end
        );
    }
    Ok(done)
}

/// The runs of `ids` not in `done` (sorted, disjoint), as ranges.
fn missing(ids: &Range<u64>, done: &[Range<u64>]) -> Vec<Range<u64>> {
    let mut gaps = Vec::new();
    let mut at = ids.start;
    for r in done {
        if r.start > at {
            gaps.push(at..r.start);
        }
        at = at.max(r.end);
    }
    if at < ids.end {
        gaps.push(at..ids.end);
    }
    gaps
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::single_range_in_vec_init)] // lists of ranges, some of one
    fn missing_runs_are_the_gaps_between_done_chunks() {
        assert_eq!(missing(&(0..10), &[]), vec![0..10]);
        assert_eq!(missing(&(0..10), &[0..4, 6..8]), vec![4..6, 8..10]);
        assert_eq!(missing(&(5..10), &[5..10]), Vec::<Range<u64>>::new());
        assert_eq!(missing(&(5..10), &[7..10]), vec![5..7]);
    }

    #[test]
    fn the_first_difference_names_the_line() {
        assert_eq!(first_difference("a\nb\n", "a\nb\n"), None);
        let d = first_difference("a\nruns = 4\n", "a\nruns = 5\n").unwrap();
        assert!(
            d.contains("`runs = 4` at line 2") && d.contains("`runs = 5`"),
            "{d}"
        );
        let d = first_difference("a\n", "a\nb\n").unwrap();
        assert!(d.contains("(end of file)"), "{d}");
    }
}
