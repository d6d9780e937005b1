//! Chunk files: a campaign's runs saved as they finish, `chunks/runs-A-B.parquet` and
//! `chunks/scores-A-B.parquet` for runs `A..B`.
//!
//! Each file is renamed into place whole, scores first, so a chunk counts once its runs file
//! exists beside its scores. A filesystem that does not keep renames atomic, or a disk error,
//! can still leave a chunk that does not read back or holds other rows; [`check`] finds
//! those, and a resume sets them aside into `damaged/` (beside `chunks/`, so that they
//! outlive the assembly) and runs them again.

use std::ops::Range;
use std::path::{Path, PathBuf};

use eha_campaign::{Campaign, Shard};
use eha_sim::DetectorName;
use eha_store::Metadata;

use crate::error::{Result, ResultsError};
use crate::read::ResultFile;
use crate::schema::{self, runs as r, scores as s};

/// The chunk folder inside a campaign's (or shard's) output folder.
pub const CHUNKS: &str = "chunks";

/// Where damaged chunk files are set aside, inside the output folder.
pub const DAMAGED: &str = "damaged";

/// The two files of the chunk of runs `ids`: `(runs, scores)`.
pub fn chunk_files(chunks: &Path, ids: Range<u64>) -> (PathBuf, PathBuf) {
    let name =
        |kind: &str| chunks.join(format!("{kind}-{:012}-{:012}.parquet", ids.start, ids.end));
    (name("runs"), name("scores"))
}

/// The chunks in `chunks` with both files, in run-id order; each must lie inside `ids` and
/// none may overlap another (both only happen when the folder was changed by hand).
pub fn completed_chunks(chunks: &Path, ids: &Range<u64>) -> Result<Vec<Range<u64>>> {
    let mut done = Vec::new();
    let entries = std::fs::read_dir(chunks).map_err(ResultsError::io("list", chunks))?;
    for entry in entries {
        let name = entry
            .map_err(ResultsError::io("list", chunks))?
            .file_name()
            .to_string_lossy()
            .into_owned();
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
            return Err(ResultsError::folder(
                chunks,
                format!(
                    "{}: chunk of runs {}..{} lies outside this campaign's runs {}..{}",
                    chunks.display(),
                    r.start,
                    r.end,
                    ids.start,
                    ids.end
                ),
            ));
        }
    }
    if let Some(w) = done.windows(2).find(|w| w[0].end > w[1].start) {
        return Err(ResultsError::folder(
            chunks,
            format!(
                "{}: chunks {}..{} and {}..{} overlap; the folder was changed by hand",
                chunks.display(),
                w[0].start,
                w[0].end,
                w[1].start,
                w[1].end
            ),
        ));
    }
    Ok(done)
}

/// The runs of `ids` not in `done` (sorted, disjoint), as ranges.
pub fn missing(ids: &Range<u64>, done: &[Range<u64>]) -> Vec<Range<u64>> {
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

/// What a chunk of this campaign holds: its footer, its detectors' names and how many score
/// rows each run has (detectors times threshold points).
#[derive(Clone, Debug)]
pub struct Expected {
    pub metadata: Metadata,
    pub detectors: Vec<String>,
    pub confirmations: Vec<u32>,
    pub scores_per_run: usize,
}

impl Expected {
    /// What the chunks of `campaign` (or of its `shard`) hold.
    pub fn of(campaign: &Campaign, detectors: &[DetectorName], shard: Option<Shard>) -> Self {
        Self {
            metadata: crate::tables::shard_metadata(campaign, shard),
            detectors: detectors.iter().map(|d| d.as_str().to_owned()).collect(),
            confirmations: campaign.grid.confirmations.clone(),
            scores_per_run: detectors.len() * campaign.grid.points().count(),
        }
    }
}

/// A chunk file that does not hold what it should: which file, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Damage {
    pub file: PathBuf,
    pub reason: String,
}

/// `None` when both files of the chunk of runs `ids` read back whole with this campaign's
/// footer, the schema's columns, and exactly the chunk's runs and their scores in order.
pub fn check(chunks: &Path, ids: &Range<u64>, expected: &Expected) -> Option<Damage> {
    let (runs, scores) = chunk_files(chunks, ids.clone());
    let damage = |file: &Path, reason: String| {
        Some(Damage {
            file: file.to_path_buf(),
            reason,
        })
    };
    let names: Vec<&str> = expected.detectors.iter().map(String::as_str).collect();
    let read = |path: &Path, columns: &[schema::ColumnSpec]| -> Result<ResultFile, String> {
        let file = ResultFile::read(path).map_err(|e| match e {
            // The store's message names the file already; the reason is what follows.
            ResultsError::Store(e) => {
                let text = e.to_string();
                let prefix = format!("cannot read {}: ", path.display());
                text.strip_prefix(&prefix)
                    .map_or(text.clone(), str::to_owned)
            }
            other => other.to_string(),
        })?;
        if file.metadata != expected.metadata {
            return Err("its footer is not this campaign's (another campaign's rows)".into());
        }
        if let Some(why) = schema::mismatch(columns, &file.table) {
            return Err(why);
        }
        Ok(file)
    };
    let file = match read(
        &runs,
        &schema::runs_columns(&names, &expected.confirmations),
    ) {
        Ok(file) => file,
        Err(why) => return damage(&runs, why),
    };
    let run_ids = file.u64s(&r::RUN_ID).unwrap_or_default();
    if !run_ids.iter().copied().eq(ids.clone()) {
        let first = run_ids.first().copied().unwrap_or(ids.start);
        return damage(
            &runs,
            format!(
                "it holds {} runs from run {first}, not runs {}..{}",
                run_ids.len(),
                ids.start,
                ids.end
            ),
        );
    }
    let file = match read(&scores, &schema::scores_columns()) {
        Ok(file) => file,
        Err(why) => return damage(&scores, why),
    };
    let run_ids = file.u64s(&s::RUN_ID).unwrap_or_default();
    let per_run = expected.scores_per_run.max(1) as u64;
    let wanted = (ids.end - ids.start) * per_run;
    if run_ids.len() as u64 != wanted {
        return damage(
            &scores,
            format!(
                "it holds {} score rows, not the {wanted} of runs {}..{}",
                run_ids.len(),
                ids.start,
                ids.end
            ),
        );
    }
    let stray = (0u64..)
        .zip(&run_ids)
        .find(|&(i, &id)| id != ids.start + i / per_run);
    if let Some((i, &id)) = stray {
        return damage(
            &scores,
            format!(
                "it holds scores of run {id} where run {} belongs",
                ids.start + i / per_run
            ),
        );
    }
    None
}

/// A damaged chunk, moved out of the way.
#[derive(Clone, Debug, PartialEq)]
pub struct SetAside {
    pub runs: Range<u64>,
    pub damage: Damage,
    /// Where the chunk's files went.
    pub moved_to: PathBuf,
}

/// Move both files of the chunk of runs `ids` into `damaged`, keeping their names (with a
/// `.1`, `.2`, ... suffix where an earlier damaged file has the name).
pub fn set_aside(chunks: &Path, damaged: &Path, ids: &Range<u64>) -> Result<()> {
    std::fs::create_dir_all(damaged).map_err(ResultsError::io("create", damaged))?;
    let (runs, scores) = chunk_files(chunks, ids.clone());
    for file in [scores, runs] {
        let name = file.file_name().expect("a chunk file has a name");
        let mut target = damaged.join(name);
        for n in 1.. {
            if !target.exists() {
                break;
            }
            target = damaged.join(format!("{}.{n}", name.to_string_lossy()));
        }
        std::fs::rename(&file, &target).map_err(ResultsError::io("move", &file))?;
    }
    Ok(())
}

/// Check every chunk of `done`, set the damaged ones aside into `damaged`, and return the
/// chunks that remain, with what was set aside.
pub fn heal(
    chunks: &Path,
    damaged: &Path,
    done: Vec<Range<u64>>,
    expected: &Expected,
) -> Result<(Vec<Range<u64>>, Vec<SetAside>)> {
    let mut kept = Vec::with_capacity(done.len());
    let mut aside = Vec::new();
    for ids in done {
        match check(chunks, &ids, expected) {
            None => kept.push(ids),
            Some(damage) => {
                set_aside(chunks, damaged, &ids)?;
                aside.push(SetAside {
                    runs: ids,
                    damage,
                    moved_to: damaged.to_path_buf(),
                });
            }
        }
    }
    Ok((kept, aside))
}

#[cfg(test)]
#[allow(clippy::single_range_in_vec_init)] // lists of ranges, some of one
mod tests {
    use super::*;
    use crate::testing::{Fixture, fixture};

    #[test]
    fn missing_runs_are_the_gaps_between_done_chunks() {
        assert_eq!(missing(&(0..10), &[]), vec![0..10]);
        assert_eq!(missing(&(0..10), &[0..4, 6..8]), vec![4..6, 8..10]);
        assert_eq!(missing(&(5..10), &[5..10]), Vec::<Range<u64>>::new());
        assert_eq!(missing(&(5..10), &[7..10]), vec![5..7]);
    }

    #[test]
    fn a_chunk_counts_once_both_files_exist_and_listing_refuses_strays() {
        let dir = tempfile::tempdir().unwrap();
        let chunks = dir.path();
        let touch = |p: PathBuf| std::fs::write(p, b"").unwrap();
        let (runs, scores) = chunk_files(chunks, 0..4);
        touch(runs);
        touch(scores);
        touch(chunk_files(chunks, 8..12).1); // scores only: not complete
        touch(chunks.join("notes.txt"));
        let (runs, scores) = chunk_files(chunks, 4..8);
        touch(runs);
        touch(scores);
        assert_eq!(
            completed_chunks(chunks, &(0..12)).unwrap(),
            vec![0..4, 4..8]
        );
        let err = completed_chunks(chunks, &(0..6)).unwrap_err().to_string();
        assert!(err.contains("chunk of runs 4..8 lies outside"), "{err}");
        let (runs, scores) = chunk_files(chunks, 2..6);
        touch(runs);
        touch(scores);
        let err = completed_chunks(chunks, &(0..12)).unwrap_err().to_string();
        assert!(err.contains("overlap"), "{err}");
    }

    #[test]
    fn whole_chunks_pass_and_damaged_ones_are_named_with_the_reason() {
        let Fixture {
            dir,
            chunks,
            expected,
        } = fixture(&[0..4, 4..8, 8..12, 12..16]);
        for ids in [0..4, 4..8] {
            assert_eq!(check(&chunks, &ids, &expected), None);
        }
        // A runs file cut short, as a non-atomic filesystem leaves one after a kill.
        let (runs, _) = chunk_files(&chunks, 0..4);
        let bytes = std::fs::read(&runs).unwrap();
        std::fs::write(&runs, &bytes[..bytes.len() / 2]).unwrap();
        let damage = check(&chunks, &(0..4), &expected).unwrap();
        assert_eq!(damage.file, runs);
        assert!(damage.reason.contains("PAR1"), "{}", damage.reason);
        // Another chunk's rows under this chunk's name.
        let (_, scores) = chunk_files(&chunks, 4..8);
        std::fs::copy(chunk_files(&chunks, 8..12).1, &scores).unwrap();
        let damage = check(&chunks, &(4..8), &expected).unwrap();
        assert_eq!(damage.file, scores);
        assert!(
            damage.reason.contains("scores of run 8 where run 4"),
            "{}",
            damage.reason
        );
        let (runs, _) = chunk_files(&chunks, 8..12);
        std::fs::copy(chunk_files(&chunks, 12..16).0, &runs).unwrap();
        let damage = check(&chunks, &(8..12), &expected).unwrap();
        assert!(
            damage.reason.contains("not runs 8..12"),
            "{}",
            damage.reason
        );
        // A column missing.
        let (runs, _) = chunk_files(&chunks, 12..16);
        let (mut table, meta) = eha_store::read_parquet(&runs).unwrap();
        table.columns.retain(|c| c.name != "a_v");
        eha_store::write_parquet(&runs, &table, &meta).unwrap();
        let damage = check(&chunks, &(12..16), &expected).unwrap();
        assert_eq!(damage.reason, "column `a_v` is missing");

        let damaged = dir.path().join(DAMAGED);
        let (kept, aside) = heal(
            &chunks,
            &damaged,
            vec![0..4, 4..8, 8..12, 12..16],
            &expected,
        )
        .unwrap();
        assert!(kept.is_empty(), "{kept:?}");
        assert_eq!(aside.len(), 4);
        assert_eq!(
            completed_chunks(&chunks, &(0..16)).unwrap(),
            Vec::<Range<u64>>::new()
        );
        assert_eq!(
            std::fs::read_dir(&damaged).unwrap().count(),
            8,
            "kept, not deleted"
        );
    }

    #[test]
    fn another_campaigns_chunk_is_damaged() {
        // `_dir` keeps the folder until the end of the test.
        let Fixture {
            dir: _dir,
            chunks,
            mut expected,
        } = fixture(&[0..4]);
        expected
            .metadata
            .push(("eha_mc.shard".into(), "0/2".into()));
        let damage = check(&chunks, &(0..4), &expected).unwrap();
        assert!(damage.reason.contains("footer"), "{}", damage.reason);
    }

    #[test]
    fn setting_aside_twice_keeps_both() {
        let Fixture { dir, chunks, .. } = fixture(&[0..4]);
        let damaged = dir.path().join(DAMAGED);
        let (runs, _) = chunk_files(&chunks, 0..4);
        let copy = dir.path().join("copy");
        std::fs::copy(&runs, &copy).unwrap();
        std::fs::copy(chunk_files(&chunks, 0..4).1, dir.path().join("copy-scores")).unwrap();
        set_aside(&chunks, &damaged, &(0..4)).unwrap();
        std::fs::rename(&copy, &runs).unwrap();
        std::fs::rename(dir.path().join("copy-scores"), chunk_files(&chunks, 0..4).1).unwrap();
        set_aside(&chunks, &damaged, &(0..4)).unwrap();
        let name = runs.file_name().unwrap().to_string_lossy().into_owned();
        assert!(damaged.join(&name).exists() && damaged.join(format!("{name}.1")).exists());
    }
}
