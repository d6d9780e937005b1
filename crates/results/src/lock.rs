//! One writer per results folder: an OS lock on the folder itself.
//!
//! The lock is the kernel's (`flock` on Unix, through [`std::fs::File::try_lock`]), held on
//! an open handle of the folder, so it goes when the process does, however it ends: a
//! SIGKILL or a crash leaves no stale lock behind, as a lock *file* would. A campaign holds
//! its folder exclusively while it writes; a merge holds its own folder exclusively and each
//! shard's shared, so it neither races a shard being written nor another merge.
//!
//! Some cluster filesystems refuse locks altogether (Lustre mounted without `flock`, some NFS
//! set-ups: `ENOSYS`, `EOPNOTSUPP`, `ENOLCK`). There a campaign must still run, so the folder
//! is used unlocked with a warning on stderr rather than refused: the lock guards against a
//! user's mistake, and its absence loses nothing a campaign already wrote.

use std::fs::{File, TryLockError};
use std::path::{Path, PathBuf};

use crate::error::{Result, ResultsError};

/// A held lock on a folder; released when dropped (or when the process ends).
#[derive(Debug)]
pub struct FolderLock {
    _handle: File,
    folder: PathBuf,
}

impl FolderLock {
    /// Lock `folder` (which must exist) for writing, or fail with
    /// [`ResultsError::Locked`] at once if another handle holds it.
    pub fn exclusive(folder: &Path) -> Result<Self> {
        Self::take(folder, true)
    }

    /// Lock `folder` for reading: others may read it too, but no writer may hold it.
    pub fn shared(folder: &Path) -> Result<Self> {
        Self::take(folder, false)
    }

    fn take(folder: &Path, exclusive: bool) -> Result<Self> {
        let handle = File::open(folder).map_err(ResultsError::io("open", folder))?;
        let taken = if exclusive {
            handle.try_lock()
        } else {
            handle.try_lock_shared()
        };
        match taken {
            Ok(()) => Ok(Self {
                _handle: handle,
                folder: folder.to_path_buf(),
            }),
            Err(TryLockError::WouldBlock) => Err(ResultsError::Locked {
                folder: folder.to_path_buf(),
            }),
            Err(TryLockError::Error(e)) if locks_unsupported(&e) => {
                eprintln!(
                    "warning: {} cannot be locked ({e}); going on without the lock, so make \
                     sure no other campaign writes this folder at the same time",
                    folder.display()
                );
                Ok(Self {
                    _handle: handle,
                    folder: folder.to_path_buf(),
                })
            }
            Err(TryLockError::Error(e)) => Err(ResultsError::io("lock", folder)(e)),
        }
    }

    /// The locked folder.
    pub fn folder(&self) -> &Path {
        &self.folder
    }
}

/// The filesystem has no locks at all (as opposed to a lock held by someone else).
fn locks_unsupported(e: &std::io::Error) -> bool {
    // ENOLCK 37, ENOSYS 38, EOPNOTSUPP 95 on Linux.
    e.kind() == std::io::ErrorKind::Unsupported || matches!(e.raw_os_error(), Some(37 | 38 | 95))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_filesystem_without_locks_is_told_from_other_failures() {
        use std::io::{Error, ErrorKind};
        assert!(locks_unsupported(&Error::from_raw_os_error(38)));
        assert!(locks_unsupported(&Error::from_raw_os_error(95)));
        assert!(locks_unsupported(&Error::from(ErrorKind::Unsupported)));
        assert!(
            !locks_unsupported(&Error::from_raw_os_error(13)),
            "EACCES is an error"
        );
        assert!(!locks_unsupported(&Error::from(
            ErrorKind::PermissionDenied
        )));
    }

    #[test]
    fn a_second_writer_is_refused_until_the_first_lets_go() {
        let dir = tempfile::tempdir().unwrap();
        let first = FolderLock::exclusive(dir.path()).unwrap();
        let err = FolderLock::exclusive(dir.path()).unwrap_err();
        assert!(matches!(err, ResultsError::Locked { .. }), "{err:?}");
        let message = err.to_string();
        assert!(
            message.contains(&*dir.path().to_string_lossy())
                && message.contains("another campaign is writing it"),
            "{message}"
        );
        assert!(
            FolderLock::shared(dir.path()).is_err(),
            "no reader beside a writer"
        );
        drop(first);
        let _second = FolderLock::exclusive(dir.path()).unwrap();
    }

    #[test]
    fn readers_share_and_keep_writers_out() {
        let dir = tempfile::tempdir().unwrap();
        let a = FolderLock::shared(dir.path()).unwrap();
        let _b = FolderLock::shared(dir.path()).unwrap();
        assert!(FolderLock::exclusive(dir.path()).is_err());
        assert_eq!(a.folder(), dir.path());
    }

    #[test]
    fn a_missing_folder_is_named() {
        let err = FolderLock::exclusive(Path::new("/nonexistent/eha/out")).unwrap_err();
        assert!(err.to_string().contains("/nonexistent/eha/out"), "{err}");
    }
}
