//! A campaign's output folder while the campaign writes it: opened (locked, checked against
//! what was asked, healed), filled chunk by chunk, then assembled.
//!
//! What a folder may hold when a campaign starts, and what happens to it:
//!
//! - nothing: the campaign starts, and writes `campaign.toml` first;
//! - another campaign's results, or this one's interrupted: refused, unless `--force`
//!   (cleared: only what a campaign writes goes) or `--resume` (continued, after checking
//!   that its `campaign.toml` is this campaign's, line for line);
//! - this campaign's finished results, with `--resume`: nothing to do.
//!
//! On `--resume` every saved chunk is read back before anything runs: one that does not read
//! or holds other rows is set aside into `damaged/` and run again (see [`crate::chunks`]).
//! The folder is locked for the whole time ([`FolderLock`]), so a second campaign on it is
//! refused instead of interleaving its chunks with the first's.

use std::ops::Range;
use std::path::{Path, PathBuf};

use eha_campaign::{Campaign, Decision, RunRecord, Shard, StopRule, SummaryRow};
use eha_sim::DetectorName;
use eha_store::Metadata;

use crate::assemble::{Assembly, Part, SavedChunk, assemble};
use crate::chunks::{self, CHUNKS, DAMAGED, Expected, SetAside, chunk_files};
use crate::error::{Result, ResultsError};
use crate::lock::FolderLock;
use crate::read::read_summary;
use crate::shards::shard_folders;
use crate::stopping::{STOP_FILE, StopCounts, write_decision};
use crate::tables;

/// Result files a finished campaign folder holds; `summary.parquet` is written last.
pub const RESULTS: [&str; 3] = ["runs.parquet", "scores.parquet", "summary.parquet"];

/// What to do with results already in the folder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Existing {
    /// Refuse a folder that holds any.
    Refuse,
    /// Replace them (`--force`).
    Replace,
    /// Continue them (`--resume`).
    Resume,
}

/// An opened folder: finished already, or ready for the missing chunks.
#[derive(Debug)]
pub enum Opened {
    /// `--resume` on a folder that already holds this campaign's finished results.
    Complete(Vec<SummaryRow>),
    /// Ready to run the missing chunks (all of them in a fresh folder).
    Ready(CampaignFolder),
}

/// A campaign's (or shard's) folder, locked while this value lives.
#[derive(Debug)]
pub struct CampaignFolder {
    folder: PathBuf,
    chunks: PathBuf,
    ids: Range<u64>,
    meta: Metadata,
    detectors: Vec<DetectorName>,
    confirmations: Vec<u32>,
    created: bool,
    done: Vec<Range<u64>>,
    set_aside: Vec<SetAside>,
    _lock: FolderLock,
}

impl CampaignFolder {
    /// Open `folder` for the runs `ids` of `campaign` (its `shard`, if one): create and lock
    /// it, check what it holds against `existing`, and on a resume set damaged chunks aside.
    pub fn open(
        folder: &Path,
        campaign: &Campaign,
        shard: Option<Shard>,
        ids: Range<u64>,
        existing: Existing,
    ) -> Result<Opened> {
        let created = !folder.exists();
        std::fs::create_dir_all(folder)
            .map_err(ResultsError::io("create output folder", folder))?;
        let opened = Self::open_created(folder, campaign, shard, ids, existing, created);
        if opened.is_err() && created {
            let _ = std::fs::remove_dir_all(folder);
        }
        opened
    }

    fn open_created(
        folder: &Path,
        campaign: &Campaign,
        shard: Option<Shard>,
        ids: Range<u64>,
        existing: Existing,
        created: bool,
    ) -> Result<Opened> {
        let lock = FolderLock::exclusive(folder)?;
        let copy = tables::campaign_copy(campaign, shard);
        if prepare(folder, shard.is_none(), &copy, existing)? == Prepared::Complete {
            return Ok(Opened::Complete(read_summary(
                &folder.join("summary.parquet"),
            )?));
        }
        let chunks = folder.join(CHUNKS);
        std::fs::create_dir_all(&chunks).map_err(ResultsError::io("create", &chunks))?;
        remove_temporaries(folder);
        remove_temporaries(&chunks);
        let detectors = campaign.detectors()?.names();
        let expected = Expected::of(campaign, &detectors, shard);
        let done = chunks::completed_chunks(&chunks, &ids)?;
        let (done, set_aside) = chunks::heal(&chunks, &folder.join(DAMAGED), done, &expected)?;
        Ok(Opened::Ready(Self {
            folder: folder.to_path_buf(),
            chunks,
            ids,
            meta: expected.metadata,
            detectors,
            confirmations: campaign.grid.confirmations.clone(),
            created,
            done,
            set_aside,
            _lock: lock,
        }))
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.folder
    }

    /// The chunk folder inside it.
    pub fn chunks(&self) -> &Path {
        &self.chunks
    }

    /// The folder did not exist before [`CampaignFolder::open`].
    pub fn created(&self) -> bool {
        self.created
    }

    /// The chunks saved before this campaign started, in run-id order.
    pub fn done(&self) -> &[Range<u64>] {
        &self.done
    }

    /// Damaged chunks that opening set aside, to be run again.
    pub fn set_aside(&self) -> &[SetAside] {
        &self.set_aside
    }

    /// The runs still to do, as ranges.
    pub fn missing(&self) -> Vec<Range<u64>> {
        chunks::missing(&self.ids, &self.done)
    }

    /// Save a chunk of consecutive runs, scores first: the runs file completes the chunk.
    pub fn write_chunk(&self, records: &[RunRecord]) -> Result<()> {
        self.save_chunk(records).map(drop)
    }

    /// Save a chunk as [`CampaignFolder::write_chunk`] does, and keep its tables for an
    /// [`Assembly`] (`None` for no records).
    pub fn save_chunk(&self, records: &[RunRecord]) -> Result<Option<SavedChunk>> {
        let (Some(first), Some(last)) = (records.first(), records.last()) else {
            return Ok(None);
        };
        let (runs_file, scores_file) = chunk_files(&self.chunks, first.run_id..last.run_id + 1);
        // Scratch files: only this program reads them (the assembly, a resume, a stopping
        // rule's looks), and the assembly removes them.
        let kind = eha_store::FileKind::Scratch;
        let scores = tables::scores_table(records);
        eha_store::write_parquet_as(kind, &scores_file, &scores, &self.meta)?;
        let runs = tables::runs_table(records, &self.detectors, &self.confirmations);
        eha_store::write_parquet_as(kind, &runs_file, &runs, &self.meta)?;
        Ok(Some(SavedChunk {
            runs,
            scores,
            files: (runs_file, scores_file),
        }))
    }

    /// The results assembled as the chunks are saved ([`Assembly::add`] each
    /// [`CampaignFolder::save_chunk`] returns, in run-id order), for a folder that holds
    /// no saved chunk (a fresh start): `None` for one that resumes, whose saved chunks
    /// [`CampaignFolder::assemble`] lays end to end at the end. Finish it with
    /// [`Assembly::finish`] once every run is saved.
    pub fn assembly(&self, campaign: &Campaign) -> Result<Option<Assembly>> {
        if !self.done.is_empty() {
            return Ok(None);
        }
        Assembly::new(
            self.ids.clone(),
            &self.folder,
            campaign,
            &self.detectors,
            &self.meta,
        )
        .map(Some)
    }

    /// The saved chunks now, in run-id order.
    pub fn saved_chunks(&self) -> Result<Vec<Range<u64>>> {
        chunks::completed_chunks(&self.chunks, &self.ids)
    }

    /// Lay the saved chunks end to end into the folder's results (`summary.parquet` last).
    pub fn assemble(&self, campaign: &Campaign) -> Result<Vec<SummaryRow>> {
        self.assemble_to(campaign, self.ids.end)
    }

    /// Read the saved chunks that continue `counts` (from its end, without a gap) and begin
    /// before run `before`, for a stopping rule's looks.
    pub fn read_counts(&self, rule: &StopRule, counts: &mut StopCounts, before: u64) -> Result<()> {
        for r in self.saved_chunks()? {
            if r.start == counts.end() && r.start < before {
                let (runs, scores) = chunk_files(&self.chunks, r);
                counts.read(&Part { runs, scores }, rule)?;
            }
        }
        Ok(())
    }

    /// The results of a campaign its stopping rule stopped: `stop.toml` (the decision), then
    /// the saved chunks' runs `0..decision.runs` laid end to end as [`CampaignFolder::assemble`]
    /// lays a fixed-count campaign's, `summary.parquet` last.
    pub fn assemble_decided(
        &self,
        campaign: &Campaign,
        decision: &Decision,
    ) -> Result<Vec<SummaryRow>> {
        write_decision(&self.folder, decision)?;
        self.assemble_to(campaign, decision.runs)
    }

    fn assemble_to(&self, campaign: &Campaign, end: u64) -> Result<Vec<SummaryRow>> {
        let parts: Vec<Part> = self
            .saved_chunks()?
            .into_iter()
            .filter(|r| r.start < end)
            .map(|r| {
                let (runs, scores) = chunk_files(&self.chunks, r);
                Part { runs, scores }
            })
            .collect();
        assemble(
            &parts,
            self.ids.clone(),
            end,
            &self.folder,
            campaign,
            &self.detectors,
            &self.meta,
        )
    }

    /// Remove the chunk folder once the results are assembled.
    pub fn remove_chunks(&self) -> std::io::Result<()> {
        std::fs::remove_dir_all(&self.chunks)
    }

    /// Remove the folder: for a campaign that saved nothing in a folder it created.
    pub fn discard(self) {
        let _ = std::fs::remove_dir_all(&self.folder);
    }
}

#[derive(Debug, PartialEq, Eq)]
enum Prepared {
    Go,
    Complete,
}

/// Check what `folder` holds against what was asked, and make it ready: refuse another
/// campaign's results or an interrupted campaign unless `existing` says what to do with
/// them, and write `campaign.toml` (`copy`) when starting afresh.
fn prepare(folder: &Path, whole: bool, copy: &str, existing: Existing) -> Result<Prepared> {
    let complete = folder.join("summary.parquet").exists();
    let chunks = folder.join(CHUNKS);
    let shards: Vec<PathBuf> = if whole {
        shard_folders(folder)?
            .into_iter()
            .map(|(_, path)| path)
            .collect()
    } else {
        Vec::new()
    };
    let simulation = folder.join("trace.parquet");
    let taken = RESULTS.iter().any(|f| folder.join(f).exists()) || chunks.exists();
    let refuse = |message: String| Err(ResultsError::folder(folder, message));
    if (taken || !shards.is_empty()) && existing == Existing::Replace {
        clear(folder, &shards)?;
    } else if existing == Existing::Resume && simulation.exists() {
        return refuse(format!(
            "{} holds a simulation ({}), not a campaign to resume; choose another --out",
            folder.display(),
            simulation.display()
        ));
    } else if taken && existing == Existing::Resume {
        let Ok(theirs) = std::fs::read_to_string(folder.join("campaign.toml")) else {
            return refuse(format!(
                "{} holds results but no campaign.toml, so they cannot be resumed; choose \
                 another --out, or pass --force to replace them",
                folder.display()
            ));
        };
        if let Some(diff) = first_difference(&theirs, copy) {
            return refuse(format!(
                "{} holds another campaign (or the same with another --runs, --shard or \
                 eha-mc version), so it cannot be resumed: {diff}; choose another --out, or \
                 pass --force to replace it",
                folder.display()
            ));
        }
        if complete {
            let _ = std::fs::remove_dir_all(&chunks);
            return Ok(Prepared::Complete);
        }
        return Ok(Prepared::Go);
    } else if taken && !complete {
        return refuse(format!(
            "{} holds an interrupted campaign (its chunks are in {}); pass --resume to \
             continue it, or --force to discard it",
            folder.display(),
            chunks.display()
        ));
    } else if taken || !shards.is_empty() {
        let what = RESULTS
            .iter()
            .map(|f| folder.join(f))
            .find(|f| f.exists())
            .or_else(|| shards.first().cloned())
            .unwrap_or_else(|| chunks.clone());
        return refuse(format!(
            "{} already holds results ({}); choose another --out, or pass --force to replace them",
            folder.display(),
            what.display()
        ));
    }
    eha_store::write_file_atomic(&folder.join("campaign.toml"), copy.as_bytes())?;
    Ok(Prepared::Go)
}

/// Remove what a campaign writes into `folder`, and nothing else (set-aside damaged chunks
/// stay for the user to look at).
fn clear(folder: &Path, shards: &[PathBuf]) -> Result<()> {
    let remove = |p: &Path| -> Result<()> {
        let gone = if p.is_dir() {
            std::fs::remove_dir_all(p)
        } else {
            std::fs::remove_file(p)
        };
        match gone {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                Err(ResultsError::io("remove (--force)", p)(e))
            }
            _ => Ok(()),
        }
    };
    for f in RESULTS.iter().chain(&["campaign.toml", STOP_FILE, CHUNKS]) {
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

/// A killed writer's temporaries (`.name.pid-n.tmp`): never results, safe to remove (the
/// folder's lock says no other writer is at work).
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{campaign, records};

    fn open(folder: &Path, c: &Campaign, existing: Existing) -> Result<Opened> {
        CampaignFolder::open(folder, c, None, 0..c.runs, existing)
    }

    fn ready(opened: Result<Opened>) -> CampaignFolder {
        match opened.unwrap() {
            Opened::Ready(f) => f,
            Opened::Complete(_) => panic!("complete"),
        }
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

    #[test]
    fn a_campaign_runs_resumes_and_completes_without_the_binary() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let c = campaign();
        let all = records(&c, 0..c.runs);
        let folder = ready(open(&out, &c, Existing::Refuse));
        assert!(folder.created() && out.join("campaign.toml").exists());
        assert_eq!(folder.missing(), vec![0..c.runs]);
        folder.write_chunk(&all[0..4]).unwrap();
        folder.write_chunk(&all[4..8]).unwrap();
        // While it is open, nobody else may write the folder.
        let err = open(&out, &c, Existing::Resume).unwrap_err();
        assert!(matches!(err, ResultsError::Locked { .. }), "{err}");
        drop(folder);

        let err = open(&out, &c, Existing::Refuse).unwrap_err().to_string();
        assert!(err.contains("holds an interrupted campaign"), "{err}");
        let folder = ready(open(&out, &c, Existing::Resume));
        assert!(!folder.created());
        assert_eq!(folder.done(), &[0..4, 4..8]);
        assert_eq!(folder.missing(), vec![8..c.runs]);
        folder.write_chunk(&all[8..]).unwrap();
        let rows = folder.assemble(&c).unwrap();
        folder.remove_chunks().unwrap();
        assert_eq!(rows[0].runs + rows[0].diverged, c.runs);
        drop(folder);

        match open(&out, &c, Existing::Resume).unwrap() {
            Opened::Complete(again) => assert_eq!(again, rows),
            Opened::Ready(_) => panic!("the folder is complete"),
        }
        let err = open(&out, &c, Existing::Refuse).unwrap_err().to_string();
        assert!(err.contains("already holds results"), "{err}");
        let other = c.clone().with_runs(c.runs - 1).unwrap();
        let err = open(&out, &other, Existing::Resume)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("holds another campaign") && err.contains("runs = "),
            "{err}"
        );
        let folder = ready(open(&out, &other, Existing::Replace));
        assert!(!out.join("summary.parquet").exists(), "cleared");
        assert_eq!(folder.missing(), vec![0..other.runs]);
    }

    #[test]
    fn resume_sets_a_damaged_chunk_aside_and_runs_it_again() {
        let dir = tempfile::tempdir().unwrap();
        let (whole, out) = (dir.path().join("whole"), dir.path().join("out"));
        let c = campaign();
        let all = records(&c, 0..c.runs);
        let folder = ready(open(&whole, &c, Existing::Refuse));
        folder.write_chunk(&all).unwrap();
        folder.assemble(&c).unwrap();

        let folder = ready(open(&out, &c, Existing::Refuse));
        for range in [0..4, 4..8, 8..12] {
            folder.write_chunk(&all[range]).unwrap();
        }
        drop(folder);
        let (runs, _) = chunk_files(&out.join(CHUNKS), 4..8);
        let bytes = std::fs::read(&runs).unwrap();
        std::fs::write(&runs, &bytes[..100]).unwrap();

        let folder = ready(open(&out, &c, Existing::Resume));
        assert_eq!(folder.done(), &[0..4, 8..12]);
        assert_eq!(folder.set_aside().len(), 1);
        assert_eq!(folder.set_aside()[0].damage.file, runs);
        assert!(out.join(DAMAGED).join(runs.file_name().unwrap()).exists());
        for gap in folder.missing() {
            let (a, b) = (gap.start as usize, gap.end as usize);
            folder.write_chunk(&all[a..b]).unwrap();
        }
        folder.assemble(&c).unwrap();
        for file in RESULTS {
            let read = |d: &Path| eha_store::read_parquet(&d.join(file)).unwrap();
            assert_eq!(read(&whole), read(&out), "{file}");
        }
    }

    /// A campaign assembled as its chunks are saved writes the files that its saved chunks
    /// laid end to end make, byte for byte, whatever the chunks; until it is finished, and
    /// when it is dropped unfinished, no result file is there. A folder that resumes has no
    /// such assembly: its saved chunks are laid end to end at the end.
    #[test]
    fn an_assembly_as_the_chunks_come_is_the_saved_chunks_laid_end_to_end() {
        let dir = tempfile::tempdir().unwrap();
        let c = campaign();
        let all = records(&c, 0..c.runs);
        let n = all.len();
        let whole = dir.path().join("whole");
        let folder = ready(open(&whole, &c, Existing::Refuse));
        for range in [0..5, 5..n] {
            folder.write_chunk(&all[range]).unwrap();
        }
        let want = folder.assemble(&c).unwrap();

        let results_there = |out: &Path| {
            std::fs::read_dir(out)
                .unwrap()
                .map(|e| e.unwrap().file_name().into_string().unwrap())
                .filter(|name| name != "campaign.toml" && name != CHUNKS)
                .collect::<Vec<_>>()
        };
        let out = dir.path().join("streamed");
        let folder = ready(open(&out, &c, Existing::Refuse));
        let mut assembly = folder.assembly(&c).unwrap().expect("a fresh folder");
        for range in [0..3, 3..4, 4..n] {
            let saved = folder.save_chunk(&all[range]).unwrap().unwrap();
            assembly.add(saved).unwrap();
            assert!(!out.join("summary.parquet").exists(), "not before the end");
        }
        assert!(
            folder.save_chunk(&[]).unwrap().is_none(),
            "no records, no chunk"
        );
        assert_eq!(assembly.finish().unwrap(), want);
        for file in RESULTS {
            let bytes = |d: &Path| std::fs::read(d.join(file)).unwrap();
            assert!(bytes(&whole) == bytes(&out), "{file}: other bytes");
        }
        folder.remove_chunks().unwrap();

        // Dropped part-way: its temporaries go, the saved chunks stay, and the folder resumes
        // from them (with no assembly of its own).
        let out = dir.path().join("dropped");
        let folder = ready(open(&out, &c, Existing::Refuse));
        let mut assembly = folder.assembly(&c).unwrap().unwrap();
        assembly
            .add(folder.save_chunk(&all[0..6]).unwrap().unwrap())
            .unwrap();
        drop(assembly);
        assert_eq!(results_there(&out), Vec::<String>::new());
        drop(folder);
        let folder = ready(open(&out, &c, Existing::Resume));
        assert!(
            folder.assembly(&c).unwrap().is_none(),
            "a resume has saved chunks"
        );
        folder.write_chunk(&all[6..]).unwrap();
        assert_eq!(folder.assemble(&c).unwrap(), want);

        // Finished before every run came, or given a chunk out of order: an error that says
        // so, and no result file.
        let out = dir.path().join("short");
        let folder = ready(open(&out, &c, Existing::Refuse));
        let mut assembly = folder.assembly(&c).unwrap().unwrap();
        assembly
            .add(folder.save_chunk(&all[0..6]).unwrap().unwrap())
            .unwrap();
        let err = assembly.finish().unwrap_err().to_string();
        assert!(err.contains("the parts end at run 6"), "{err}");
        assert_eq!(results_there(&out), Vec::<String>::new());
        let mut assembly = folder.assembly(&c).unwrap().unwrap();
        let late = folder.save_chunk(&all[6..8]).unwrap().unwrap();
        let err = assembly.add(late).unwrap_err().to_string();
        assert!(err.contains("run 6 where run 0 was expected"), "{err}");
    }
}
