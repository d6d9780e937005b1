//! `report`: Markdown pages with SVG figures from a simulation's or a campaign's output.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Result, bail};

mod campaign;
mod trace;

pub fn report(
    dir: &Path,
    out: Option<&Path>,
    max_false_alarm: f64,
    rare: &[std::path::PathBuf],
    worst: &[std::path::PathBuf],
    sensitivity: &[std::path::PathBuf],
) -> Result<()> {
    let out = out.map_or_else(|| dir.join("report"), Path::to_owned);
    let merged;
    let dir = if eha_results::holds_parts(dir) {
        merged = crate::results_folder(dir)?;
        &merged
    } else {
        dir
    };
    let kind = if dir.join("summary.parquet").exists() {
        Kind::Campaign
    } else if dir.join("trace.parquet").exists() {
        Kind::Trace
    } else {
        bail!(
            "{} holds neither summary.parquet (a campaign) nor trace.parquet (a simulation)",
            dir.display()
        );
    };
    if matches!(kind, Kind::Trace) && !rare.is_empty() {
        bail!(
            "--rare draws rare-event estimates in a campaign's report; {} is a simulation",
            dir.display()
        );
    }
    if matches!(kind, Kind::Trace) && !worst.is_empty() {
        bail!(
            "--worst shows worst-case searches in a campaign's report; {} is a simulation",
            dir.display()
        );
    }
    if matches!(kind, Kind::Trace) && !sensitivity.is_empty() {
        bail!(
            "--sensitivity shows Sobol indices in a campaign's report; {} is a simulation",
            dir.display()
        );
    }
    // Read before anything is drawn, so that a bad folder is refused first.
    let rare = rare
        .iter()
        .map(|d| Ok((d.clone(), eha_results::rare::read_rare_summary(d)?)))
        .collect::<Result<Vec<_>>>()?;
    let worst = worst
        .iter()
        .map(|d| Ok((d.clone(), eha_results::worst::read_worst(d)?)))
        .collect::<Result<Vec<_>>>()?;
    let sensitivity = sensitivity
        .iter()
        .map(|d| Ok((d.clone(), eha_results::sobol::read_sobol(d)?)))
        .collect::<Result<Vec<_>>>()?;
    // Everything is drawn into a fresh folder beside the target, then swapped in, so a
    // failure leaves the previous report (or none) and never half of one.
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent)?;
    let staging = tempfile::Builder::new()
        .prefix(".report-")
        .tempdir_in(parent)?;
    let regenerate = match kind {
        Kind::Campaign => format!(
            "cargo run --release -- report {} --out {} --max-false-alarm {max_false_alarm}{}",
            dir.display(),
            out.display(),
            rare.iter()
                .map(|(d, _)| format!(" --rare {}", d.display()))
                .chain(
                    worst
                        .iter()
                        .map(|(d, _)| format!(" --worst {}", d.display()))
                )
                .chain(
                    sensitivity
                        .iter()
                        .map(|(d, _)| format!(" --sensitivity {}", d.display()))
                )
                .collect::<String>()
        ),
        Kind::Trace => format!(
            "cargo run --release -- report {} --out {}",
            dir.display(),
            out.display()
        ),
    };
    let page = match kind {
        Kind::Campaign => campaign::write(
            dir,
            staging.path(),
            max_false_alarm,
            &rare,
            &worst,
            &sensitivity,
            &regenerate,
        )?,
        Kind::Trace => trace::write(dir, staging.path(), &regenerate)?,
    };
    eha_store::write_file_atomic(&staging.path().join("report.md"), page.as_bytes())?;
    if out.exists() {
        std::fs::remove_dir_all(&out)?;
    }
    std::fs::rename(staging.keep(), &out)?;
    println!("wrote {}", out.join("report.md").display());
    Ok(())
}

enum Kind {
    Campaign,
    Trace,
}

/// A Markdown page under construction.
#[derive(Default)]
pub struct Page(String);

impl Page {
    pub fn line(&mut self, text: impl AsRef<str>) {
        self.0.push_str(text.as_ref());
        self.0.push('\n');
    }

    pub fn figure(&mut self, file: &str, caption: &str) {
        let _ = writeln!(self.0, "![{caption}]({file})\n\n*{caption}*\n");
    }

    pub fn table(&mut self, header: &[&str], rows: &[Vec<String>]) {
        let _ = writeln!(self.0, "| {} |", header.join(" | "));
        let _ = writeln!(
            self.0,
            "|{}|",
            header.iter().map(|_| "---").collect::<Vec<_>>().join("|")
        );
        for row in rows {
            let _ = writeln!(self.0, "| {} |", row.join(" | "));
        }
        self.0.push('\n');
    }

    pub fn finish(self) -> String {
        self.0
    }
}

/// `value` with `digits` decimals, or `-`.
pub fn fmt(value: Option<f64>, digits: usize) -> String {
    value.map_or_else(|| "-".into(), |v| format!("{v:.digits$}"))
}

/// How a report calls a detector: a built-in's label (`PI observer`), or a user detector's
/// name as the campaign file gives it.
pub fn label(name: &str) -> &str {
    eha_sim::Builtin::find(name).map_or(name, |b| b.label)
}
