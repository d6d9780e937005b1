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
            let detector = piece.texts(&s::DETECTOR)?;
            let (gamma, n_c) = (piece.f64s_full(&s::GAMMA)?, piece.u64s(&s::N_C)?);
            let false_alarm = piece.bools(&s::FALSE_ALARM)?;
            for i in 0..run_id.len() {
                let at_rule = detector.get(i) == Some(rule.detector.as_str())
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

#[cfg(test)]
mod tests {
    #![allow(clippy::single_range_in_vec_init)] // lists of ranges, some of one
    use super::*;
    use crate::assemble::assemble;
    use crate::chunks::chunk_files;
    use crate::read::read_summary;
    use crate::testing::{Fixture, campaign, fixture};
    use eha_campaign::Question;
    use eha_sim::DetectorName;
    use eha_store::ColumnData;

    /// The fixture's chunks as parts.
    fn parts(chunks: &Path, ranges: &[std::ops::Range<u64>]) -> Vec<Part> {
        ranges
            .iter()
            .map(|r| {
                let (runs, scores) = chunk_files(chunks, r.clone());
                Part { runs, scores }
            })
            .collect()
    }

    #[test]
    fn counts_are_the_summarys_runs_and_false_alarms_at_every_cut_with_a_diverged_run() {
        let ranges = [0..4, 4..8, 8..12, 12..16];
        let Fixture {
            dir,
            chunks,
            expected,
        } = fixture(&ranges);
        let c = campaign();
        // The rule's threshold: the first score with a false alarm; its run is made to have
        // diverged, so counting it would show.
        let (scores, _) = eha_store::read_parquet(&chunk_files(&chunks, 4..8).1).unwrap();
        let file = ResultFile::from_table(scores, Path::new("scores"));
        let alarms = file.bools(&s::FALSE_ALARM).unwrap();
        let i = alarms
            .iter()
            .position(|&a| a == Some(true))
            .expect("the fixture has false alarms in runs 4..8");
        let run = file.u64s(&s::RUN_ID).unwrap()[i];
        let rule = StopRule {
            detector: DetectorName::new(file.strs(&s::DETECTOR).unwrap()[i].as_deref().unwrap())
                .unwrap(),
            gamma: file.f64s_full(&s::GAMMA).unwrap()[i],
            n_c: file.u64s(&s::N_C).unwrap()[i] as u32,
            question: Question::FalseAlarmTarget(0.5),
            first_look: 4,
        };
        let runs_file = chunk_files(&chunks, 4..8).0;
        let (mut table, meta) = eha_store::read_parquet(&runs_file).unwrap();
        let diverged = table
            .columns
            .iter_mut()
            .find(|c| c.name == "diverged")
            .unwrap();
        let ColumnData::Bool(flags) = &mut diverged.data else {
            panic!("diverged is bool")
        };
        flags[(run - 4) as usize] = true;
        eha_store::write_parquet(&runs_file, &table, &meta).unwrap();

        let all = parts(&chunks, &ranges);
        let mut counts = StopCounts::new();
        for part in &all {
            counts.read(part, &rule).unwrap();
        }
        assert_eq!(counts.end(), 16);
        let detectors = c.detectors().unwrap().names();
        let mut seen_alarms = 0;
        // Cuts inside chunks and at their ends.
        for end in [3, 6, 8, 11, 16] {
            let out = dir.path().join(format!("cut{end}"));
            std::fs::create_dir(&out).unwrap();
            assemble(&all, 0..16, end, &out, &c, &detectors, &expected.metadata).unwrap();
            let rows = read_summary(&out.join("summary.parquet")).unwrap();
            let row = rows
                .iter()
                .find(|r| {
                    r.detector == rule.detector
                        && r.gamma.to_bits() == rule.gamma.to_bits()
                        && r.n_c == rule.n_c
                })
                .unwrap();
            let tally = counts.tally(end);
            assert_eq!(
                (tally.runs, tally.counted, tally.false_alarms),
                (end, row.runs, row.fa_runs),
                "cut at {end}"
            );
            assert_eq!(row.runs + row.diverged, end);
            seen_alarms = seen_alarms.max(row.fa_runs);
            // The cut gives the files of a campaign of `end` runs.
            let (a, b) = (0..end, end..16);
            let fresh = fixture(&[a, b]);
            let alone = dir.path().join(format!("alone{end}"));
            std::fs::create_dir(&alone).unwrap();
            let mut first = parts(&fresh.chunks, &[0..end]);
            // Runs file with the same diverged run, so both sides hold the same rows.
            if end > run {
                let (t, m) = eha_store::read_parquet(&first[0].runs).unwrap();
                let mut t = t;
                let ColumnData::Bool(flags) = &mut t
                    .columns
                    .iter_mut()
                    .find(|c| c.name == "diverged")
                    .unwrap()
                    .data
                else {
                    panic!()
                };
                flags[run as usize] = true;
                let edited = dir.path().join(format!("edited{end}.parquet"));
                eha_store::write_parquet(&edited, &t, &m).unwrap();
                first[0].runs = edited;
            }
            assemble(
                &first,
                0..end,
                end,
                &alone,
                &c,
                &detectors,
                &expected.metadata,
            )
            .unwrap();
            for file in crate::folder::RESULTS {
                let read = |d: &Path| eha_store::read_parquet(&d.join(file)).unwrap();
                assert_eq!(read(&out), read(&alone), "{file} cut at {end}");
            }
        }
        assert!(
            seen_alarms > 0,
            "some counted false alarm at the rule's threshold"
        );
        let d = counts.decision(&rule, 16).unwrap();
        assert_eq!(d.runs, d.looks.last().unwrap().runs);
        assert_eq!(d.diverged, u64::from(d.runs > run), "run {run} diverged");
        assert_eq!(d.counted + d.diverged, d.runs);
    }

    #[test]
    fn a_part_that_does_not_continue_the_counts_or_lacks_the_rules_scores_is_refused() {
        // `_dir` keeps the folder until the end of the test.
        let Fixture {
            dir: _dir, chunks, ..
        } = fixture(&[0..4, 4..8]);
        let rule = |gamma: f64| StopRule {
            detector: DetectorName::new("pi").unwrap(),
            gamma,
            n_c: 1,
            question: Question::FalseAlarmTarget(0.5),
            first_look: 4,
        };
        let mut counts = StopCounts::new();
        let err = counts
            .read(&parts(&chunks, &[4..8])[0], &rule(1.0))
            .unwrap_err()
            .to_string();
        assert!(err.contains("run 4 where run 0 was expected"), "{err}");
        let mut counts = StopCounts::new();
        let err = counts
            .read(&parts(&chunks, &[0..4])[0], &rule(3.0))
            .unwrap_err()
            .to_string();
        assert!(err.contains("has 0 scores of `pi` at gamma = 3"), "{err}");
    }

    #[test]
    fn the_decision_reads_back_from_stop_toml() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(read_decision(dir.path()).unwrap(), None);
        let rule = StopRule {
            detector: DetectorName::new("pi").unwrap(),
            gamma: 1.0,
            n_c: 1,
            question: Question::RelativeWidth(0.5),
            first_look: 4,
        };
        let tally = |runs| Tally {
            runs,
            counted: runs - 1,
            false_alarms: runs / 2,
        };
        let d = rule
            .decision(64, rule.looks_made(64, 64, tally))
            .expect("the last look is reached");
        write_decision(dir.path(), &d).unwrap();
        assert_eq!(read_decision(dir.path()).unwrap(), Some(d));
        std::fs::write(dir.path().join(STOP_FILE), "outcome = 3").unwrap();
        let err = read_decision(dir.path()).unwrap_err().to_string();
        assert!(err.contains("stop.toml"), "{err}");
    }
}
