//! `eha-mc`: Monte Carlo robustness harness for jamming detectors of electro-hydrostatic
//! actuators. See the README for the commands.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};

mod campaign;
mod rare;
mod report;
mod sensitivity;
mod simulate;
mod tune;
mod worst;

#[derive(Parser)]
#[command(name = "eha-mc", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate one run of a campaign (by default its run 0) and write its trace.
    Simulate {
        #[command(flatten)]
        source: Source,
        /// Output folder; receives trace.parquet, scores.parquet and campaign.toml.
        #[arg(long)]
        out: PathBuf,
        /// Which run of the campaign to simulate.
        #[arg(long, default_value_t = 0)]
        run: u64,
    },
    /// Run a Monte Carlo campaign (or one shard of it) and write runs, scores and summary as
    /// Parquet.
    Campaign {
        /// Campaign file, e.g. campaigns/robustness.toml.
        campaign: PathBuf,
        /// Output folder; receives runs.parquet, scores.parquet, summary.parquet, campaign.toml
        /// (a shard writes them into OUT/shard=I).
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        opts: campaign::Options,
    },
    /// Print a campaign's summary table; a folder of shards is merged first.
    Summary {
        /// A campaign's output folder, or a folder of its shards (shard=0, shard=1, ...).
        dir: PathBuf,
    },
    /// Write a Markdown report with SVG figures for a simulation's or a campaign's output.
    Report {
        /// An output folder of `simulate` or `campaign`, or a folder of a campaign's shards
        /// (merged first).
        dir: PathBuf,
        /// Report folder (default DIR/report); replaced whole.
        #[arg(long)]
        out: Option<PathBuf>,
        /// False-alarm target for the tuned thresholds of a campaign report.
        #[arg(long, default_value_t = 0.01)]
        max_false_alarm: f64,
        /// An output folder of `eha-mc rare` whose estimate a campaign report draws beside
        /// the plain ones (fa_reach.svg); repeat for several.
        #[arg(long, value_name = "RARE_DIR")]
        rare: Vec<PathBuf>,
        /// An output folder of `eha-mc worst-case` whose worst case a campaign report shows
        /// against the campaign's own runs; repeat for several.
        #[arg(long, value_name = "WORST_DIR")]
        worst: Vec<PathBuf>,
        /// An output folder of `eha-mc sensitivity` whose Sobol indices a campaign report
        /// shows beside the Spearman ranking; repeat for several.
        #[arg(long, value_name = "SENSITIVITY_DIR")]
        sensitivity: Vec<PathBuf>,
    },
    /// Estimate a false-alarm probability per fault-free run far below plain Monte Carlo's
    /// reach: importance sampling with a cross-entropy-adapted proposal.
    Rare {
        /// Campaign file: the box of the fault-free runs, e.g. campaigns/bench.toml.
        campaign: PathBuf,
        /// Output folder; receives rare_runs.parquet, rare_levels.parquet,
        /// rare_summary.parquet and campaign.toml.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        opts: rare::Options,
    },
    /// Search a campaign's box for the scenario that maximises a detector's fault-free peak
    /// ratio (or its detection latency for a fault kind), and write it so that `simulate`
    /// replays it.
    WorstCase {
        /// Campaign file: the box searched is the support of its randomised quantities.
        campaign: PathBuf,
        /// Output folder; receives worst_history.parquet, worst.toml (the worst case as a
        /// one-run campaign) and campaign.toml.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        opts: worst::Options,
    },
    /// First-order and total Sobol indices of detectors' fault-free peak ratio (or detection
    /// latency) over a campaign's randomised quantities: Saltelli design on a scrambled Sobol
    /// sequence, bootstrap intervals.
    Sensitivity {
        /// Campaign file: the factors are its randomised quantities, drawn by their laws.
        campaign: PathBuf,
        /// Output folder; receives sobol_indices.parquet, sobol_runs.parquet and
        /// campaign.toml.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        opts: sensitivity::Options,
    },
    /// Pick, per detector, the smallest threshold that meets a false-alarm target.
    Tune {
        /// A campaign's output folder, or a folder of its shards (merged first).
        dir: PathBuf,
        #[command(flatten)]
        target: TuneTarget,
        /// Only this detector (its name in the results, e.g. `pi`); default every detector.
        #[arg(long)]
        detector: Option<String>,
    },
}

/// The false-alarm target of `tune`: per run, or per fault-free flight hour.
#[derive(Args)]
#[group(required = true, multiple = false)]
struct TuneTarget {
    /// Largest acceptable false-alarm probability per run, judged on the upper end of its
    /// 95 % interval.
    #[arg(long)]
    max_false_alarm: Option<f64>,
    /// Largest acceptable false-alarm rate per fault-free flight hour, converted to a
    /// per-run probability with the campaign's fault-free time per run (the conversion and
    /// its assumption are printed).
    #[arg(long)]
    max_false_alarm_per_hour: Option<f64>,
}

/// Where the run comes from: a campaign file, or a campaign's output folder.
#[derive(Args)]
#[group(required = true, multiple = false)]
struct Source {
    /// Campaign file, e.g. campaigns/paper.toml.
    campaign: Option<PathBuf>,
    /// A campaign's output folder: replay one of its runs, with the same noise.
    #[arg(long)]
    from: Option<PathBuf>,
}

impl Source {
    /// The campaign file: given, or the resolved copy in the output folder.
    fn file(&self) -> PathBuf {
        match (&self.campaign, &self.from) {
            (Some(file), _) => file.clone(),
            (None, Some(dir)) => dir.join("campaign.toml"),
            (None, None) => unreachable!("clap requires one of them"),
        }
    }
}

fn main() -> ExitCode {
    // A closed stdout (`eha-mc summary DIR | head`) ends the program by SIGPIPE, as it ends
    // `cat`, instead of a panic in println!. Results are never written to stdout, so nothing
    // is lost: a campaign's files are complete before it prints its table.
    #[cfg(unix)]
    // SAFETY: called first in main, before any thread exists; SIG_DFL is a valid action.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    // A cap on the lanes' instruction set that cannot be honoured is refused before any
    // work, rather than ignored.
    if let Err(why) = eha_simd::Isa::from_env() {
        eprintln!("error: {why}");
        return ExitCode::FAILURE;
    }
    match try_main(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) if err.is::<campaign::Interrupted>() => {
            eprintln!("{}", message(&err));
            ExitCode::from(130)
        }
        Err(err) => {
            eprintln!("error: {}", message(&err));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, `: `-separated, each cause left out when the message before it
/// already ends with it (eha-store's messages quote their I/O cause).
fn message(err: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in err.chain() {
        let cause = cause.to_string();
        if !text.ends_with(&cause) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&cause);
        }
    }
    text
}

fn try_main(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate { source, out, run } => simulate::simulate(&source.file(), &out, run),
        Command::Campaign {
            campaign,
            out,
            opts,
        } => campaign::campaign(&campaign, &out, &opts),
        Command::Rare {
            campaign,
            out,
            opts,
        } => rare::rare(&campaign, &out, &opts),
        Command::WorstCase {
            campaign,
            out,
            opts,
        } => worst::worst_case(&campaign, &out, &opts),
        Command::Sensitivity {
            campaign,
            out,
            opts,
        } => sensitivity::sensitivity(&campaign, &out, &opts),
        Command::Summary { dir } => summary(&dir),
        Command::Tune {
            dir,
            target,
            detector,
        } => {
            let target = match (target.max_false_alarm, target.max_false_alarm_per_hour) {
                (Some(p), _) => tune::Target::PerRun(p),
                (None, Some(r)) => tune::Target::PerHour(r),
                (None, None) => unreachable!("clap requires one"),
            };
            tune::tune(&dir, target, detector.as_deref())
        }
        Command::Report {
            dir,
            out,
            max_false_alarm,
            rare,
            worst,
            sensitivity,
        } => report::report(
            &dir,
            out.as_deref(),
            max_false_alarm,
            &rare,
            &worst,
            &sensitivity,
        ),
    }
}

/// `summary DIR`: the summary table of a campaign's results, merging its shards first.
fn summary(dir: &Path) -> Result<()> {
    use anyhow::Context;
    let folder = results_folder(dir)?;
    let campaign = eha_campaign::Campaign::load(&folder.join("campaign.toml"))
        .with_context(|| format!("{} is not a campaign output folder", dir.display()))?;
    let rows = eha_results::read_summary(&folder.join("summary.parquet"))?;
    campaign::print_summary(&campaign, &rows);
    campaign::print_decision_of(&folder)
}

/// The folder of a campaign's results (see [`eha_results::results_folder`]), saying on stderr
/// when a folder of shards was merged into it.
fn results_folder(dir: &Path) -> Result<PathBuf> {
    let (folder, merged) = eha_results::results_folder(dir)?;
    if let Some(m) = merged {
        let again = if m.again {
            " again: a shard changed since the last merge"
        } else {
            ""
        };
        eprintln!("merged {} shards into {}{again}", m.shards, dir.display());
    }
    Ok(folder)
}

/// OUT must be absent, empty, or hold only `files` (an earlier `thing`, for instance "search")
/// and `--force` be given; `needs` names what is written (for instance "a worst-case search").
fn check_output_folder(
    out: &Path,
    force: bool,
    files: &[&str],
    thing: &str,
    needs: &str,
) -> Result<()> {
    use anyhow::{Context, bail};
    if !out.exists() {
        return Ok(());
    }
    let entries: Vec<String> = std::fs::read_dir(out)
        .with_context(|| format!("cannot read output folder {}", out.display()))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    if entries.is_empty() {
        return Ok(());
    }
    match entries.iter().find(|e| !files.contains(&e.as_str())) {
        Some(other) => bail!(
            "{} holds other files (e.g. `{other}`); {needs} needs an empty folder",
            out.display()
        ),
        None if force => Ok(()),
        None => bail!(
            "{} holds an earlier {thing}; pass --force to replace it, or choose another --out",
            out.display()
        ),
    }
}

/// Create `out` if needed, run `write` into it, and if that fails remove the folder again
/// when it was ours (results are written atomically, so it holds nothing of this run).
fn with_output_folder(out: &Path, write: impl FnOnce() -> Result<()>) -> Result<()> {
    use anyhow::Context;
    let created = !out.exists();
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    let written = write();
    if written.is_err() && created {
        let _ = std::fs::remove_dir(out);
    }
    written
}
