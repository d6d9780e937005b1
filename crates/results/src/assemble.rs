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
use std::ops::Range;
use std::path::{Path, PathBuf};

use eha_campaign::{Campaign, ScoreFacts, Summary, SummaryRow};
use eha_sim::DetectorName;
use eha_store::{Metadata, ParquetStream, read_parquet_pieces};

use crate::error::{Result, ResultsError};
use crate::read::ResultFile;
use crate::schema::{runs as r, scores as s};
use crate::tables;

/// Rows read from a part at a time.
const PIECE_ROWS: usize = 64 * 1024;

/// One part of a campaign's results: a chunk, or a shard.
#[derive(Clone, Debug)]
pub struct Part {
    pub runs: PathBuf,
    pub scores: PathBuf,
}

/// Copy `parts` (in run-id order, together covering `ids`) into `out`'s `runs.parquet` and
/// `scores.parquet` up to run `end` (excluded; `ids.end` for every run), and write
/// `summary.parquet` last, so that its presence means the folder is complete. Returns the
/// summary. A campaign that a stopping rule stopped at `end` has parts that may run past it
/// (a merge's shards run their whole share): what lies past `end` is left out, and the
/// result is that of a campaign of `end` runs.
pub fn assemble(
    parts: &[Part],
    ids: Range<u64>,
    end: u64,
    out: &Path,
    campaign: &Campaign,
    detectors: &[DetectorName],
    meta: &Metadata,
) -> Result<Vec<SummaryRow>> {
    assert!(
        ids.start < end && end <= ids.end,
        "cut {end} outside {ids:?}"
    );
    let mut summary = Summary::new(detectors, &campaign.grid);
    let mut diverged = HashSet::new();

    let mut runs_out = ParquetStream::create(&out.join("runs.parquet"), meta.clone())?;
    let mut next = ids.start;
    'parts: for part in parts {
        for piece in read_parquet_pieces(&part.runs, PIECE_ROWS)? {
            if next == end {
                break 'parts;
            }
            let piece = ResultFile::from_table(piece?, &part.runs);
            let run_id = piece.u64s(&r::RUN_ID)?;
            let failed = piece.bools(&r::DIVERGED)?;
            let engaged = piece.f64s(&r::ENGAGED_S)?;
            let healthy = piece.f64s_full(&r::HEALTHY_TIME_S)?;
            let keep = run_id.len().min((end - next) as usize);
            for (i, &id) in run_id[..keep].iter().enumerate() {
                if id != next {
                    return Err(ResultsError::parts(
                        &part.runs,
                        format!(
                            "{}: run {id} where run {next} was expected; a part is missing or \
                             overlaps another",
                            part.runs.display()
                        ),
                    ));
                }
                next += 1;
                let failed = failed[i] == Some(true);
                if failed {
                    diverged.insert(id);
                }
                summary.add_run(failed, engaged[i].is_some(), healthy[i]);
            }
            let mut table = piece.table;
            table.truncate(keep);
            runs_out.write(&table)?;
        }
    }
    if next != end {
        return Err(ResultsError::parts(
            out,
            format!(
                "the parts end at run {next}, but the campaign runs to {end}; a part is missing"
            ),
        ));
    }

    // The scores are most of the rows: a thread of its own encodes and writes them while
    // this one decodes the next piece and adds it to the summary (the cores are otherwise
    // idle here, after the runs), in the same order, so the file is the same.
    let scores_out = ParquetStream::create(&out.join("scores.parquet"), meta.clone())?;
    let (written, read) = std::thread::scope(|scope| {
        let (to_writer, pieces) = std::sync::mpsc::sync_channel::<eha_store::Table>(1);
        let writer = scope.spawn(move || -> Result<ParquetStream> {
            let mut scores_out = scores_out;
            for table in pieces {
                scores_out.write(&table)?;
            }
            Ok(scores_out)
        });
        let read = add_scores(parts, ids.clone(), end, &diverged, &mut summary, &to_writer);
        drop(to_writer);
        let written = writer
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        (written, read)
    });
    // A failed read drops the stream unfinished, so no half-written file is left.
    read?;
    let scores_out = written?;
    runs_out.finish()?;
    scores_out.finish()?;
    let rows = summary.rows();
    eha_store::write_parquet(
        &out.join("summary.parquet"),
        &tables::summary_table(&rows),
        meta,
    )?;
    Ok(rows)
}

/// Read the scores of `parts` piece by piece, add each kept row (of a run in `ids` before
/// `end`, not diverged) to `summary`, and hand each piece, cut at `end`, to the writer
/// thread. Stops quietly when the writer has hung up: it failed, and says why itself.
fn add_scores(
    parts: &[Part],
    ids: Range<u64>,
    end: u64,
    diverged: &HashSet<u64>,
    summary: &mut Summary,
    to_writer: &std::sync::mpsc::SyncSender<eha_store::Table>,
) -> Result<()> {
    // The grid point of the last row: rows come in grid order, so the next is most
    // often the one after it.
    let mut last = None;
    for part in parts {
        for piece in read_parquet_pieces(&part.scores, PIECE_ROWS)? {
            let piece = ResultFile::from_table(piece?, &part.scores);
            let run_id = piece.u64s(&s::RUN_ID)?;
            let detector = piece.texts(&s::DETECTOR)?;
            let (gamma, n_c) = (piece.f64s_full(&s::GAMMA)?, piece.u64s(&s::N_C)?);
            let false_alarm = piece.bools(&s::FALSE_ALARM)?;
            let episodes = piece.u64s(&s::FA_EPISODES)?;
            let detected = piece.bools(&s::DETECTED)?;
            let latency = piece.f64s(&s::LATENCY_S)?;
            // Scores come in run-id order: those past the cut are the piece's tail.
            let keep = run_id
                .iter()
                .position(|&id| id >= end)
                .unwrap_or(run_id.len());
            if let Some(&late) = run_id[keep..].iter().find(|&&id| id < end) {
                return Err(ResultsError::parts(
                    &part.scores,
                    format!(
                        "{}: scores of run {late} after those of run {}; a part's scores are \
                         out of run-id order",
                        part.scores.display(),
                        run_id[keep]
                    ),
                ));
            }
            for i in 0..run_id.len() {
                if !ids.contains(&run_id[i]) {
                    return Err(ResultsError::parts(
                        &part.scores,
                        format!(
                            "{}: scores of run {}, outside the campaign's runs {}..{}",
                            part.scores.display(),
                            run_id[i],
                            ids.start,
                            ids.end
                        ),
                    ));
                }
                if i >= keep || diverged.contains(&run_id[i]) {
                    continue;
                }
                let name = detector.get(i).unwrap_or("");
                let index = u32::try_from(n_c[i])
                    .ok()
                    .and_then(|n_c| summary.index_after(last, name, gamma[i], n_c))
                    .ok_or_else(|| {
                        ResultsError::parts(
                            &part.scores,
                            format!(
                                "{}: detector `{name}` at gamma = {}, n_c = {} is not in the \
                                 campaign's grid",
                                part.scores.display(),
                                gamma[i],
                                n_c[i]
                            ),
                        )
                    })?;
                last = Some(index);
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
            if keep > 0 || run_id.is_empty() {
                let mut table = piece.table;
                table.truncate(keep);
                if to_writer.send(table).is_err() {
                    return Ok(()); // the writer failed; its error is returned below
                }
            }
        }
    }
    Ok(())
}
