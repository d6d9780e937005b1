//! A stopping rule's looks, from the result files on disk: each run's part in the rule's
//! question (did it count, did it false-alarm at the rule's threshold), read from chunks or
//! shards in run-id order, and `stop.toml`, the decision.
//!
//! The looks are judged from what the files hold, never from runs in memory, so a campaign
//! run in one go, one resumed after a kill and a merge of shards read the same counts and
//! reach the same decision. The counts are those of `summary.parquet`: a run counts unless it
//! diverged, and a counted run's false alarm is its score's `false_alarm` at the rule's
//! (detector, `gamma`, `n_c`), so the decision's `counted` and `false_alarms` are the
//! summary's `runs` and `fa_runs` of that row at the count it stopped at.

use std::path::Path;

use eha_campaign::{Decision, StopRule, Tally};
use eha_store::read_parquet_pieces;

use crate::assemble::Part;
use crate::error::{Result, ResultsError};
use crate::read::ResultFile;
use crate::schema::{runs as r, scores as s};

/// The decision's file in a campaign folder, written before `summary.parquet`.
pub const STOP_FILE: &str = "stop.toml";

/// Rows read from a file at a time.
const PIECE_ROWS: usize = 64 * 1024;

const COUNTED: u8 = 1;
const FALSE_ALARM: u8 = 2;

/// Each run's part in a stopping rule's question, for the runs `0..end()` read so far.
#[derive(Clone, Debug, Default)]
pub struct StopCounts {
    /// Per run id: [`COUNTED`] and [`FALSE_ALARM`] bits.
    flags: Vec<u8>,
}

impl StopCounts {
    pub fn new() -> Self {
        Self::default()
    }

    /// The first run not read yet: runs `0..end()` are.
    pub fn end(&self) -> u64 {
        self.flags.len() as u64
    }

    /// The counts of runs `0..runs` (at most [`StopCounts::end`]).
    pub fn tally(&self, runs: u64) -> Tally {
        let flags = &self.flags[..runs.min(self.end()) as usize];
        let count = |bit: u8| flags.iter().filter(|&&f| f & bit != 0).count() as u64;
        Tally {
            runs: flags.len() as u64,
            counted: count(COUNTED),
            false_alarms: count(FALSE_ALARM),
        }
    }

    /// Read the runs of `part`, which must begin at [`StopCounts::end`]: whether each
    /// diverged, and its score at the rule's threshold.
    pub fn read(&mut self, part: &Part, rule: &StopRule) -> Result<()> {
        let first = self.end();
        for piece in read_parquet_pieces(&part.runs, PIECE_ROWS)? {
            let piece = ResultFile::from_table(piece?, &part.runs);
            let diverged = piece.bools(&r::DIVERGED)?;
            for (i, id) in piece.u64s(&r::RUN_ID)?.into_iter().enumerate() {
                if id != self.end() {
                    return Err(ResultsError::parts(
                        &part.runs,
                        format!(
                            "{}: run {id} where run {} was expected; a part is missing or \
                             overlaps another",
                            part.runs.display(),
                            self.end()
                        ),
                    ));
                }
                let counted = diverged[i] != Some(true);
                self.flags.push(if counted { COUNTED } else { 0 });
            }
        }
        let mut scored = vec![0u32; (self.end() - first) as usize];
        for piece in read_parquet_pieces(&part.scores, PIECE_ROWS)? {
            let piece = ResultFile::from_table(piece?, &part.scores);
            let run_id = piece.u64s(&s::RUN_ID)?;
            let detector = piece.strs(&s::DETECTOR)?;
            let (gamma, n_c) = (piece.f64s_full(&s::GAMMA)?, piece.u64s(&s::N_C)?);
            let false_alarm = piece.bools(&s::FALSE_ALARM)?;
            for i in 0..run_id.len() {
                let at_rule = detector[i].as_deref() == Some(rule.detector.as_str())
                    && gamma[i].to_bits() == rule.gamma.to_bits()
                    && n_c[i] == u64::from(rule.n_c);
                if !at_rule {
                    continue;
                }
                let Some(k) = run_id[i]
                    .checked_sub(first)
                    .filter(|&k| k < scored.len() as u64)
                else {
                    return Err(ResultsError::parts(
                        &part.scores,
                        format!(
                            "{}: scores of run {}, outside its runs {first}..{}",
                            part.scores.display(),
                            run_id[i],
                            self.end()
                        ),
                    ));
                };
                scored[k as usize] += 1;
                let flag = &mut self.flags[(first + k) as usize];
                if false_alarm[i] == Some(true) && *flag & COUNTED != 0 {
                    *flag |= FALSE_ALARM;
                }
            }
        }
        if let Some(k) = scored.iter().position(|&n| n != 1) {
            return Err(ResultsError::parts(
                &part.scores,
                format!(
                    "{}: run {} has {} scores of `{}` at gamma = {}, n_c = {}, not one",
                    part.scores.display(),
                    first + k as u64,
                    scored[k],
                    rule.detector,
                    rule.gamma,
                    rule.n_c
                ),
            ));
        }
        Ok(())
    }

    /// The rule's decision for a campaign of at most `runs` runs from the runs read so far:
    /// the first look that decides, or the last one; `None` while more runs are needed.
    pub fn decision(&self, rule: &StopRule, runs: u64) -> Option<Decision> {
        rule.decision(runs, rule.looks_made(runs, self.end(), |n| self.tally(n)))
    }
}

/// Write `folder/stop.toml` (atomically).
pub fn write_decision(folder: &Path, decision: &Decision) -> Result<()> {
    let path = folder.join(STOP_FILE);
    eha_store::write_file_atomic(&path, decision.to_toml().as_bytes())?;
    Ok(())
}

/// The decision in `folder/stop.toml`, `None` when the folder has none (a fixed-count
/// campaign's).
pub fn read_decision(folder: &Path) -> Result<Option<Decision>> {
    let path = folder.join(STOP_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(ResultsError::io("read", &path)(e)),
    };
    Decision::from_toml(&text)
        .map(Some)
        .map_err(|why| ResultsError::folder(&path, format!("{}: {why}", path.display())))
}
