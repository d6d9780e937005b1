//! A folder of shards (`DIR/shard=0`, `DIR/shard=1`, ...): found, checked (all there,
//! finished, of one campaign, none being written) and merged into `DIR`'s own results, which
//! equal the unsharded campaign's row for row.

use std::path::{Path, PathBuf};

use eha_campaign::{Campaign, Shard};
use eha_store::read_parquet_pieces;

use crate::assemble::{Part, assemble};
use crate::chunks::CHUNKS;
use crate::error::{Result, ResultsError};
use crate::lock::FolderLock;
use crate::stopping::{STOP_FILE, StopCounts, write_decision};
use crate::tables::{self, CAMPAIGN_KEY, SHARD_KEY};

/// A merge that [`results_folder`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Merged {
    /// Shards merged.
    pub shards: u64,
    /// The folder held a merge already, but a shard changed since.
    pub again: bool,
}

/// The folder of a campaign's results, for `summary`, `tune` and `report`: `dir` itself once
/// it holds `summary.parquet`; a folder of complete shards is merged into it first (and again
/// when a shard changed since the last merge).
pub fn results_folder(dir: &Path) -> Result<(PathBuf, Option<Merged>)> {
    let shards = shard_folders(dir)?;
    let merged = dir.join("summary.parquet");
    if merged.exists() && !changed_since(&shards, &merged) {
        return Ok((dir.to_path_buf(), None));
    }
    if !shards.is_empty() {
        let again = merged.exists();
        let count = merge_shards(dir)?;
        return Ok((
            dir.to_path_buf(),
            Some(Merged {
                shards: count,
                again,
            }),
        ));
    }
    if dir.join(CHUNKS).exists() {
        return Err(ResultsError::folder(
            dir,
            format!(
                "{} holds an interrupted campaign; finish it with \
                 `eha-mc campaign <its file> --out {} --resume`",
                dir.display(),
                dir.display()
            ),
        ));
    }
    Err(ResultsError::folder(
        dir,
        format!(
            "{} is not a campaign output folder: it holds no summary.parquet and no shard=I folders",
            dir.display()
        ),
    ))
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
        dir.join(CHUNKS).exists() || !shards.is_empty()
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
        let entry = entry.map_err(ResultsError::io("list", dir))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(index) = name.strip_prefix("shard=")
            && entry.path().is_dir()
        {
            let index = index.parse().map_err(|_| {
                ResultsError::folder(dir, format!("{}: `{name}` is not shard=I", dir.display()))
            })?;
            shards.push((index, entry.path()));
        }
    }
    shards.sort();
    Ok(shards)
}

/// Merge the shards in `dir` into `dir`'s own results, after checking that they are all
/// there, complete, of one campaign, and that none is being written. Returns the number of
/// shards.
pub fn merge_shards(dir: &Path) -> Result<u64> {
    let _writing = FolderLock::exclusive(dir)?;
    let shards = shard_folders(dir)?;
    let _reading: Vec<FolderLock> = shards
        .iter()
        .map(|(_, folder)| FolderLock::shared(folder))
        .collect::<Result<_>>()?;
    let mut first: Option<(String, u64)> = None;
    for (index, folder) in &shards {
        let summary = folder.join("summary.parquet");
        if !summary.exists() {
            return Err(ResultsError::folder(
                folder,
                format!(
                    "{} is not complete (no summary.parquet): run or resume that shard with \
                     `eha-mc campaign <file> --out {} --shard {index}/N --resume`",
                    folder.display(),
                    dir.display()
                ),
            ));
        }
        let meta = read_parquet_pieces(&summary, 1)?.metadata().clone();
        let get = |key: &str| {
            meta.iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v.clone())
                .ok_or_else(|| {
                    ResultsError::parts(
                        &summary,
                        format!("{}: no `{key}` in its metadata", summary.display()),
                    )
                })
        };
        let shard = Shard::parse(&get(SHARD_KEY)?).map_err(|e| {
            ResultsError::from(e).context(format!("{}: metadata `{SHARD_KEY}`", summary.display()))
        })?;
        if shard.index != *index {
            return Err(ResultsError::folder(
                folder,
                format!(
                    "{} holds shard {shard}, not shard {index}",
                    folder.display()
                ),
            ));
        }
        let toml = get(CAMPAIGN_KEY)?;
        match &first {
            None => first = Some((toml, shard.count)),
            Some((t, n)) if *t != toml || *n != shard.count => {
                return Err(ResultsError::folder(
                    folder,
                    format!(
                        "{} is shard {shard} of another campaign than {}/shard=0 \
                         (campaign file or shard count differ); shards of one campaign only",
                        folder.display(),
                        dir.display()
                    ),
                ));
            }
            Some(_) => {}
        }
    }
    let Some((toml, count)) = first else {
        return Err(ResultsError::folder(
            dir,
            format!("{} holds no shard=I folders", dir.display()),
        ));
    };
    let present: Vec<u64> = shards.iter().map(|(i, _)| *i).collect();
    let missing: Vec<String> = (0..count)
        .filter(|i| !present.contains(i))
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(ResultsError::folder(
            dir,
            format!(
                "{}: shards {} of {count} are missing; run them with --shard I/{count}",
                dir.display(),
                missing.join(", ")
            ),
        ));
    }
    let campaign = Campaign::parse(&toml, &dir.join("shard=0").join("campaign.toml"))
        .map_err(|e| ResultsError::from(e).context("the shards' campaign"))?;
    let detectors = campaign.detectors()?.names();
    let parts: Vec<Part> = shards
        .iter()
        .map(|(_, folder)| Part {
            runs: folder.join("runs.parquet"),
            scores: folder.join("scores.parquet"),
        })
        .collect();
    tables::write_campaign_copy(dir, &campaign, None)?;
    // Shards do not stop on their own: each runs its whole share, and the merge finds the
    // first look that decides, over all shards' runs in run-id order.
    let end = match &campaign.stop {
        Some(rule) => {
            let mut counts = StopCounts::new();
            for part in &parts {
                counts.read(part, rule)?;
            }
            let decision = counts.decision(rule, campaign.runs).ok_or_else(|| {
                ResultsError::folder(
                    dir,
                    format!(
                        "{}: the shards hold runs 0..{}, not the campaign's 0..{}",
                        dir.display(),
                        counts.end(),
                        campaign.runs
                    ),
                )
            })?;
            write_decision(dir, &decision)?;
            decision.runs
        }
        None => {
            let stale = dir.join(STOP_FILE);
            std::fs::remove_file(&stale)
                .or_else(|e| match e.kind() {
                    std::io::ErrorKind::NotFound => Ok(()),
                    _ => Err(e),
                })
                .map_err(ResultsError::io("remove", &stale))?;
            campaign.runs
        }
    };
    assemble(
        &parts,
        0..campaign.runs,
        end,
        dir,
        &campaign,
        &detectors,
        &tables::metadata(&campaign),
    )?;
    Ok(count)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::folder::{CampaignFolder, Existing, Opened};
    use crate::testing::{campaign, records};

    /// Run shard `index` of `count` of the test campaign into `dir`.
    fn run_shard(dir: &Path, index: u64, count: u64) -> Option<CampaignFolder> {
        let c = campaign();
        let shard = Shard::new(index, count).unwrap();
        let ids = shard.runs(c.runs);
        let folder = dir.join(shard.folder_name());
        let Opened::Ready(f) =
            CampaignFolder::open(&folder, &c, Some(shard), ids.clone(), Existing::Refuse).unwrap()
        else {
            panic!("a fresh folder")
        };
        f.write_chunk(&records(&c, ids)).unwrap();
        f.assemble(&c).unwrap();
        f.remove_chunks().unwrap();
        Some(f)
    }

    #[test]
    fn shards_merge_only_when_all_are_there_and_none_is_being_written() {
        let dir = tempfile::tempdir().unwrap();
        drop(run_shard(dir.path(), 0, 3));
        let err = results_folder(dir.path()).unwrap_err().to_string();
        assert!(err.contains("shards 1, 2 of 3 are missing"), "{err}");
        drop(run_shard(dir.path(), 2, 3));
        // Shard 1 still open for writing: the merge must not read it.
        let writing = run_shard(dir.path(), 1, 3);
        let err = results_folder(dir.path()).unwrap_err();
        assert!(matches!(err, ResultsError::Locked { .. }), "{err}");
        drop(writing);
        let (folder, merged) = results_folder(dir.path()).unwrap();
        assert_eq!(
            merged,
            Some(Merged {
                shards: 3,
                again: false
            })
        );
        assert!(folder.join("summary.parquet").exists());
        assert!(!holds_parts(dir.path()));
        assert_eq!(results_folder(dir.path()).unwrap().1, None, "merged once");

        // The same runs unsharded give the same files.
        let whole = tempfile::tempdir().unwrap();
        let c = campaign();
        let Opened::Ready(f) =
            CampaignFolder::open(whole.path(), &c, None, 0..c.runs, Existing::Refuse).unwrap()
        else {
            panic!()
        };
        f.write_chunk(&records(&c, 0..c.runs)).unwrap();
        f.assemble(&c).unwrap();
        for file in crate::folder::RESULTS {
            let read = |d: &Path| eha_store::read_parquet(&d.join(file)).unwrap();
            assert_eq!(read(whole.path()), read(dir.path()), "{file}");
        }
    }

    #[test]
    fn a_folder_without_results_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let err = results_folder(dir.path()).unwrap_err().to_string();
        assert!(err.contains("is not a campaign output folder"), "{err}");
        std::fs::create_dir(dir.path().join(CHUNKS)).unwrap();
        assert!(holds_parts(dir.path()));
        let err = results_folder(dir.path()).unwrap_err().to_string();
        assert!(err.contains("holds an interrupted campaign"), "{err}");
        std::fs::create_dir(dir.path().join("shard=x")).unwrap();
        let err = shard_folders(dir.path()).unwrap_err().to_string();
        assert!(err.contains("`shard=x` is not shard=I"), "{err}");
    }
}
