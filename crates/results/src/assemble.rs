//! Laying result files end to end: a campaign's chunk files into its `runs.parquet`,
//! `scores.parquet` and `summary.parquet`, and a folder of shards into the results of the
//! whole campaign.
//!
//! Both go through [`assemble`], which streams the parts piece by piece (memory does not grow
//! with the number of runs) and rebuilds the summary from the rows it copies. A campaign that
//! starts afresh does the same as it goes ([`Assembly`]): each chunk's tables, once saved, are
//! taken in by the same checks and summary (`Intake`) and written to the same streams, so
//! that no serial pass decodes every chunk again after the last run. So a campaign run in one
//! go, one resumed after a kill, and one run as shards and merged all end in the same rows and
//! the same summary, bit for bit: the parts hold the same rows in the same run-id order, the
//! summary adds them up in that order, and the streams cut row groups where the rows fall,
//! not where the batches do.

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
    let mut intake = Intake::new(ids, end, campaign, detectors);
    let mut runs_out = ParquetStream::create(&out.join("runs.parquet"), meta.clone())?;
    'parts: for part in parts {
        for piece in read_parquet_pieces(&part.runs, PIECE_ROWS)? {
            match intake.runs(piece?, &part.runs)? {
                Some(table) => runs_out.write(&table)?,
                None => break 'parts,
            }
        }
    }
    intake.check_complete(out)?;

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
        let read = (|| -> Result<()> {
            for part in parts {
                for piece in read_parquet_pieces(&part.scores, PIECE_ROWS)? {
                    if let Some(table) = intake.scores(piece?, &part.scores)?
                        && to_writer.send(table).is_err()
                    {
                        return Ok(()); // the writer failed; its error is returned below
                    }
                }
            }
            Ok(())
        })();
        drop(to_writer);
        let written = writer
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        (written, read)
    });
    // A failed read drops the stream unfinished, so no half-written file is left.
    read?;
    finish(runs_out, written?, intake, out, meta)
}

/// A campaign's results assembled as its chunks come, in run-id order, from the chunks'
/// tables in memory: what [`assemble`] makes of the same chunks saved and read back, the same
/// bytes, without reading back and decoding every chunk once every run is done. That
/// assembly was serial, after the runs; this one is done by the thread that saves the chunks,
/// while the next chunk runs. For a campaign that starts afresh (`CampaignFolder::assembly`);
/// one that resumes, or that a stopping rule may cut, assembles its saved chunks at the end.
///
/// Dropped unfinished (a failure, an interruption), it leaves no result file: the streams'
/// temporaries go, and the saved chunks are what a resume starts from.
pub struct Assembly {
    intake: Intake,
    runs_out: ParquetStream,
    scores_out: ParquetStream,
    out: PathBuf,
    meta: Metadata,
}

impl Assembly {
    /// An assembly into `out` of the runs `ids` of `campaign`.
    pub fn new(
        ids: Range<u64>,
        out: &Path,
        campaign: &Campaign,
        detectors: &[DetectorName],
        meta: &Metadata,
    ) -> Result<Self> {
        Ok(Self {
            intake: Intake::new(ids.clone(), ids.end, campaign, detectors),
            runs_out: ParquetStream::create(&out.join("runs.parquet"), meta.clone())?,
            scores_out: ParquetStream::create(&out.join("scores.parquet"), meta.clone())?,
            out: out.to_path_buf(),
            meta: meta.clone(),
        })
    }

    /// Take in the next chunk, saved (a failure here loses none of its runs): the chunks come
    /// in run-id order, from the first run on.
    pub fn add(&mut self, chunk: SavedChunk) -> Result<()> {
        let (runs_file, scores_file) = &chunk.files;
        if let Some(table) = self.intake.runs(chunk.runs, runs_file)? {
            self.runs_out.write(&table)?;
        }
        if let Some(table) = self.intake.scores(chunk.scores, scores_file)? {
            self.scores_out.write(&table)?;
        }
        Ok(())
    }

    /// Write the files' footers and `summary.parquet` last, once every run came: the summary.
    pub fn finish(self) -> Result<Vec<SummaryRow>> {
        self.intake.check_complete(&self.out)?;
        finish(
            self.runs_out,
            self.scores_out,
            self.intake,
            &self.out,
            &self.meta,
        )
    }
}

/// A chunk's tables as `CampaignFolder::save_chunk` saved them, and its files (runs,
/// scores; named in errors), for an [`Assembly`].
pub struct SavedChunk {
    pub(crate) runs: eha_store::Table,
    pub(crate) scores: eha_store::Table,
    pub(crate) files: (PathBuf, PathBuf),
}

/// Complete the runs and scores files, then write `summary.parquet`.
fn finish(
    runs_out: ParquetStream,
    scores_out: ParquetStream,
    intake: Intake,
    out: &Path,
    meta: &Metadata,
) -> Result<Vec<SummaryRow>> {
    runs_out.finish()?;
    scores_out.finish()?;
    let rows = intake.summary.rows();
    eha_store::write_parquet(
        &out.join("summary.parquet"),
        &tables::summary_table(&rows),
        meta,
    )?;
    Ok(rows)
}

/// What an assembly has taken in: the summary so far, the diverged runs (their scores are
/// not counted), the next run expected; and the checks every piece of a part passes, the
/// same whether it was read back from a file or is a chunk's table in memory.
struct Intake {
    ids: Range<u64>,
    end: u64,
    summary: Summary,
    diverged: HashSet<u64>,
    next: u64,
    /// The grid point of the last score row: rows come in grid order, so the next is most
    /// often the one after it.
    last: Option<usize>,
}

impl Intake {
    fn new(ids: Range<u64>, end: u64, campaign: &Campaign, detectors: &[DetectorName]) -> Self {
        assert!(
            ids.start < end && end <= ids.end,
            "cut {end} outside {ids:?}"
        );
        Self {
            next: ids.start,
            ids,
            end,
            summary: Summary::new(detectors, &campaign.grid),
            diverged: HashSet::new(),
            last: None,
        }
    }

    /// Take in a piece of a part's runs (from `file`): the piece cut at `end`, to be written;
    /// `None` once the runs reached `end` (no later piece is taken in either).
    fn runs(&mut self, piece: eha_store::Table, file: &Path) -> Result<Option<eha_store::Table>> {
        if self.next == self.end {
            return Ok(None);
        }
        let piece = ResultFile::from_table(piece, file);
        let run_id = piece.u64s(&r::RUN_ID)?;
        let failed = piece.bools(&r::DIVERGED)?;
        let engaged = piece.f64s(&r::ENGAGED_S)?;
        let healthy = piece.f64s_full(&r::HEALTHY_TIME_S)?;
        let keep = run_id.len().min((self.end - self.next) as usize);
        for (i, &id) in run_id[..keep].iter().enumerate() {
            if id != self.next {
                return Err(ResultsError::parts(
                    file,
                    format!(
                        "{}: run {id} where run {} was expected; a part is missing or \
                         overlaps another",
                        file.display(),
                        self.next
                    ),
                ));
            }
            self.next += 1;
            let failed = failed[i] == Some(true);
            if failed {
                self.diverged.insert(id);
            }
            self.summary
                .add_run(failed, engaged[i].is_some(), healthy[i]);
        }
        let mut table = piece.table;
        table.truncate(keep);
        Ok(Some(table))
    }

    /// Every run up to `end` came.
    fn check_complete(&self, out: &Path) -> Result<()> {
        if self.next == self.end {
            return Ok(());
        }
        Err(ResultsError::parts(
            out,
            format!(
                "the parts end at run {}, but the campaign runs to {}; a part is missing",
                self.next, self.end
            ),
        ))
    }

    /// Take in a piece of a part's scores (from `file`): add each kept row (of a run in `ids`
    /// before `end`, not diverged) to the summary; the piece cut at `end`, to be written, or
    /// `None` when none of it is kept. The runs are taken in first (the diverged ones known).
    fn scores(&mut self, piece: eha_store::Table, file: &Path) -> Result<Option<eha_store::Table>> {
        let (ids, end) = (&self.ids, self.end);
        let piece = ResultFile::from_table(piece, file);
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
                file,
                format!(
                    "{}: scores of run {late} after those of run {}; a part's scores are out \
                     of run-id order",
                    file.display(),
                    run_id[keep]
                ),
            ));
        }
        for i in 0..run_id.len() {
            if !ids.contains(&run_id[i]) {
                return Err(ResultsError::parts(
                    file,
                    format!(
                        "{}: scores of run {}, outside the campaign's runs {}..{}",
                        file.display(),
                        run_id[i],
                        ids.start,
                        ids.end
                    ),
                ));
            }
            if i >= keep || self.diverged.contains(&run_id[i]) {
                continue;
            }
            let name = detector.get(i).unwrap_or("");
            let index = u32::try_from(n_c[i])
                .ok()
                .and_then(|n_c| self.summary.index_after(self.last, name, gamma[i], n_c))
                .ok_or_else(|| {
                    ResultsError::parts(
                        file,
                        format!(
                            "{}: detector `{name}` at gamma = {}, n_c = {} is not in the \
                             campaign's grid",
                            file.display(),
                            gamma[i],
                            n_c[i]
                        ),
                    )
                })?;
            self.last = Some(index);
            self.summary.add_score(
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
            return Ok(Some(table));
        }
        Ok(None)
    }
}
