//! A temporary file beside the target, renamed into place only once it is complete.
//!
//! The rename is atomic on one filesystem, which is why the temporary lives in the target's
//! folder: readers (and a crashed campaign's leftovers) only ever see a whole file or none.

use std::fs::{self, File, OpenOptions};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Tells apart the temporaries of several writers in one process.
static NEXT_ID: AtomicU64 = AtomicU64::new(0);

/// Removes the temporary when dropped, unless it was persisted.
#[derive(Debug)]
pub(crate) struct TempFile {
    path: PathBuf,
    persisted: bool,
}

impl TempFile {
    /// Creates `.{name}.{pid}-{n}.tmp` beside `target`. The leading dot and the `.tmp` ending
    /// keep it out of globs like `results/*.parquet`.
    pub(crate) fn beside(target: &Path) -> io::Result<(Self, File)> {
        let name = target.file_name().ok_or_else(|| {
            io::Error::new(io::ErrorKind::InvalidInput, "the path has no file name")
        })?;
        let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
        let mut temp_name = std::ffi::OsString::from(".");
        temp_name.push(name);
        temp_name.push(format!(".{}-{id}.tmp", std::process::id()));
        let path = folder_of(target).join(temp_name);
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)?;
        let temp = Self {
            path,
            persisted: false,
        };
        Ok((temp, file))
    }

    /// Renames the temporary to `target`, replacing any file there. The caller has synced
    /// the file's contents; the folder is synced here so that the rename survives a crash.
    pub(crate) fn persist(mut self, target: &Path) -> io::Result<()> {
        fs::rename(&self.path, target)?;
        self.persisted = true;
        // Best effort: the file is already in place, and some filesystems refuse to sync a
        // folder; failing now would report an error for a file that exists.
        if let Ok(folder) = File::open(folder_of(target)) {
            let _ = folder.sync_all();
        }
        Ok(())
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if !self.persisted {
            let _ = fs::remove_file(&self.path);
        }
    }
}

/// Write `bytes` to `path` atomically (a temporary beside it, synced, then renamed), for the
/// small text files that accompany the Parquet results.
pub fn write_file_atomic(path: &Path, bytes: &[u8]) -> Result<(), crate::StoreError> {
    use std::io::Write;
    let fail = |source| crate::StoreError::Write {
        path: path.to_owned(),
        source,
    };
    let (temp, mut file) = TempFile::beside(path).map_err(fail)?;
    file.write_all(bytes)
        .and_then(|()| file.sync_all())
        .map_err(fail)?;
    temp.persist(path).map_err(fail)
}

fn folder_of(target: &Path) -> &Path {
    match target.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(folder: &Path) -> Vec<PathBuf> {
        fs::read_dir(folder)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect()
    }

    #[test]
    fn whole_file_write_replaces_the_target_or_names_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("campaign.toml");
        write_file_atomic(&target, b"name = \"a\"").unwrap();
        write_file_atomic(&target, b"name = \"b\"").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"name = \"b\"");
        assert_eq!(
            entries(dir.path()),
            vec![target.clone()],
            "no temporary left"
        );
        let missing = dir.path().join("no/such/folder/campaign.toml");
        let err = write_file_atomic(&missing, b"x").unwrap_err().to_string();
        assert!(err.contains("no/such/folder/campaign.toml"), "{err}");
    }

    #[test]
    fn dropped_temporary_is_removed() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("a.parquet");
        let (temp, _file) = TempFile::beside(&target).unwrap();
        assert_eq!(entries(dir.path()).len(), 1);
        drop(temp);
        assert!(entries(dir.path()).is_empty());
    }

    #[test]
    fn persisted_temporary_becomes_the_target() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("a.parquet");
        fs::write(&target, b"old").unwrap();
        let (temp, file) = TempFile::beside(&target).unwrap();
        drop(file);
        fs::write(&temp.path, b"new").unwrap();
        temp.persist(&target).unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"new");
        assert_eq!(entries(dir.path()), vec![target]);
    }

    #[test]
    fn two_temporaries_for_one_target_do_not_collide() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("a.parquet");
        let (first, _f1) = TempFile::beside(&target).unwrap();
        let (second, _f2) = TempFile::beside(&target).unwrap();
        assert_ne!(first.path, second.path);
        let name = first
            .path
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        assert!(
            name.starts_with(".a.parquet.") && name.ends_with(".tmp"),
            "{name}"
        );
    }
}
