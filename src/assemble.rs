//! Laying result files end to end: a campaign's chunk files into its `runs.parquet`,
//! `scores.parquet` and `summary.parquet`, and a folder of shards into the results of the
//! whole campaign.
//!
//! Both go through [`assemble`], which streams the parts piece by piece (memory does not grow
//! with the number of runs) and rebuilds the summary from the rows it copies. So a campaign
//! run in one go, one resumed after a kill, and one run as shards and merged all end in the
//! same rows and the same summary, bit for bit: the parts hold the same rows in the same
//! run-id order, and the summary adds them up in that order.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use eha_campaign::{Campaign, ScoreFacts, Shard, Summary, SummaryRow};
use eha_sim::DetectorId;
use eha_store::{Metadata, ParquetStream, read_parquet_pieces};

use crate::output;
use crate::results::Loaded;

/// Rows read from a part at a time.
const PIECE_ROWS: usize = 64 * 1024;

/// One part of a campaign's results: a chunk, or a shard.
#[derive(Clone, Debug)]
pub struct Part {
    pub runs: PathBuf,
    pub scores: PathBuf,
}

/// Copy `parts` (in run-id order, together covering `ids`) into `out`'s `runs.parquet` and
/// `scores.parquet`, and write `summary.parquet` last, so that its presence means the folder
/// is complete. Returns the summary.
pub fn assemble(
    parts: &[Part],
    ids: std::ops::Range<u64>,
    out: &Path,
    campaign: &Campaign,
    detectors: &[DetectorId],
    meta: &Metadata,
) -> Result<Vec<SummaryRow>> {
    let mut summary = Summary::new(detectors, &campaign.grid);
    let mut diverged = HashSet::new();

    let mut runs_out = ParquetStream::create(&out.join("runs.parquet"), meta.clone())?;
    let mut next = ids.start;
    for part in parts {
        for piece in read_parquet_pieces(&part.runs, PIECE_ROWS)? {
            let piece = Loaded::from_table(piece?, &part.runs);
            let run_id = piece.u64s("run_id")?;
            let failed = piece.bools("diverged")?;
            let engaged = piece.f64s("engaged_s")?;
            let healthy = piece.f64s_full("healthy_time_s")?;
            for (i, &id) in run_id.iter().enumerate() {
                if id != next {
                    bail!(
                        "{}: run {id} where run {next} was expected; a part is missing or \
                         overlaps another",
                        part.runs.display()
                    );
                }
                next += 1;
                let failed = failed[i] == Some(true);
                if failed {
                    diverged.insert(id);
                }
                summary.add_run(failed, engaged[i].is_some(), healthy[i]);
            }
            runs_out.write(&piece.table)?;
        }
    }
    if next != ids.end {
        bail!(
            "the parts end at run {next}, but the campaign runs to {}; a part is missing",
            ids.end
        );
    }

    let mut scores_out = ParquetStream::create(&out.join("scores.parquet"), meta.clone())?;
    for part in parts {
        for piece in read_parquet_pieces(&part.scores, PIECE_ROWS)? {
            let piece = Loaded::from_table(piece?, &part.scores);
            let run_id = piece.u64s("run_id")?;
            let detector = piece.strs("detector")?;
            let (gamma, n_c) = (piece.f64s_full("gamma")?, piece.u64s("n_c")?);
            let false_alarm = piece.bools("false_alarm")?;
            let episodes = piece.u64s("fa_episodes")?;
            let detected = piece.bools("detected")?;
            let latency = piece.f64s("latency_s")?;
            for i in 0..run_id.len() {
                if !ids.contains(&run_id[i]) {
                    bail!(
                        "{}: scores of run {}, outside the campaign's runs {}..{}",
                        part.scores.display(),
                        run_id[i],
                        ids.start,
                        ids.end
                    );
                }
                if diverged.contains(&run_id[i]) {
                    continue;
                }
                let name = detector[i].as_deref().unwrap_or("");
                let index = DetectorId::from_name(name)
                    .and_then(|d| summary.index_of(d, gamma[i], u32::try_from(n_c[i]).ok()?))
                    .with_context(|| {
                        format!(
                            "{}: detector `{name}` at gamma = {}, n_c = {} is not in the \
                             campaign's grid",
                            part.scores.display(),
                            gamma[i],
                            n_c[i]
                        )
                    })?;
                summary.add_score(
                    index,
                    &ScoreFacts {
                        false_alarm: false_alarm[i] == Some(true),
                        fa_episodes: u32::try_from(episodes[i]).unwrap_or(u32::MAX),
                        detected: detected[i],
                        latency: latency[i],
                    },
                );
            }
            scores_out.write(&piece.table)?;
        }
    }
    runs_out.finish()?;
    scores_out.finish()?;
    let rows = summary.rows();
    eha_store::write_parquet(
        &out.join("summary.parquet"),
        &output::summary_table(&rows),
        meta,
    )?;
    Ok(rows)
}

/// The folder of a campaign's results, for `summary`, `tune` and `report`: `dir` itself once
/// it holds `summary.parquet`; a folder of complete shards is merged into it first.
pub fn results_folder(dir: &Path) -> Result<PathBuf> {
    let shards = shard_folders(dir)?;
    let merged = dir.join("summary.parquet");
    if merged.exists() && !changed_since(&shards, &merged) {
        return Ok(dir.to_path_buf());
    }
    if !shards.is_empty() {
        let again = if merged.exists() {
            " again: a shard changed since the last merge"
        } else {
            ""
        };
        let count = merge_shards(dir)?;
        eprintln!("merged {count} shards into {}{again}", dir.display());
        return Ok(dir.to_path_buf());
    }
    if dir.join(crate::campaign::CHUNKS).exists() {
        bail!(
            "{} holds an interrupted campaign; finish it with \
             `eha-mc campaign <its file> --out {} --resume`",
            dir.display(),
            dir.display()
        );
    }
    bail!(
        "{} is not a campaign output folder: it holds no summary.parquet and no shard=I folders",
        dir.display()
    )
}

/// Some shard was run again (or is being run) after `merged` was written.
fn changed_since(shards: &[(u64, PathBuf)], merged: &Path) -> bool {
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let Some(at) = modified(merged) else {
        return true;
    };
    shards
        .iter()
        .any(|(_, folder)| modified(&folder.join("summary.parquet")).is_none_or(|t| t > at))
}

/// `dir` holds the parts of a campaign (shards, or the chunks of an interrupted run) but not
/// its results.
pub fn holds_parts(dir: &Path) -> bool {
    let shards = shard_folders(dir).unwrap_or_default();
    let merged = dir.join("summary.parquet");
    if merged.exists() {
        !shards.is_empty() && changed_since(&shards, &merged)
    } else {
        dir.join(crate::campaign::CHUNKS).exists() || !shards.is_empty()
    }
}

/// `shard=I` folders in `dir`, by index (none when `dir` does not exist); a `shard=` folder
/// whose index is not a number is an error that names it.
pub fn shard_folders(dir: &Path) -> Result<Vec<(u64, PathBuf)>> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(Vec::new());
    };
    let mut shards = Vec::new();
    for entry in entries {
        let entry = entry.with_context(|| format!("cannot list {}", dir.display()))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(index) = name.strip_prefix("shard=")
            && entry.path().is_dir()
        {
            let index = index
                .parse()
                .with_context(|| format!("{}: `{name}` is not shard=I", dir.display()))?;
            shards.push((index, entry.path()));
        }
    }
    shards.sort();
    Ok(shards)
}

/// Merge the shards in `dir` into `dir`'s own results, after checking that they are all
/// there, complete, and of one campaign. Returns the number of shards.
pub fn merge_shards(dir: &Path) -> Result<u64> {
    let shards = shard_folders(dir)?;
    let mut first: Option<(String, u64)> = None;
    for (index, folder) in &shards {
        let summary = folder.join("summary.parquet");
        if !summary.exists() {
            bail!(
                "{} is not complete (no summary.parquet): run or resume that shard with \
                 `eha-mc campaign <file> --out {} --shard {index}/N --resume`",
                folder.display(),
                dir.display()
            );
        }
        let meta = read_parquet_pieces(&summary, 1)?.metadata().clone();
        let get = |key: &str| {
            meta.iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v.clone())
                .with_context(|| format!("{}: no `{key}` in its metadata", summary.display()))
        };
        let shard = Shard::parse(&get(output::SHARD_KEY)?)
            .with_context(|| format!("{}: metadata `{}`", summary.display(), output::SHARD_KEY))?;
        if shard.index != *index {
            bail!(
                "{} holds shard {shard}, not shard {index}",
                folder.display()
            );
        }
        let toml = get(output::CAMPAIGN_KEY)?;
        match &first {
            None => first = Some((toml, shard.count)),
            Some((t, n)) if *t != toml || *n != shard.count => bail!(
                "{} is shard {shard} of another campaign than {}/shard=0 \
                 (campaign file or shard count differ); shards of one campaign only",
                folder.display(),
                dir.display()
            ),
            Some(_) => {}
        }
    }
    let Some((toml, count)) = first else {
        bail!("{} holds no shard=I folders", dir.display());
    };
    let present: Vec<u64> = shards.iter().map(|(i, _)| *i).collect();
    let missing: Vec<String> = (0..count)
        .filter(|i| !present.contains(i))
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        bail!(
            "{}: shards {} of {count} are missing; run them with --shard I/{count}",
            dir.display(),
            missing.join(", ")
        );
    }
    let campaign = Campaign::parse(&toml, &dir.join("shard=0").join("campaign.toml"))
        .context("the shards' campaign")?;
    let detectors = campaign.detectors()?.ids();
    let parts: Vec<Part> = shards
        .iter()
        .map(|(_, folder)| Part {
            runs: folder.join("runs.parquet"),
            scores: folder.join("scores.parquet"),
        })
        .collect();
    output::write_campaign_copy(dir, &campaign, None)?;
    assemble(
        &parts,
        0..campaign.runs,
        dir,
        &campaign,
        &detectors,
        &output::metadata(&campaign),
    )?;
    Ok(count)
}
