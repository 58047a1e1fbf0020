//! Files written whole. Each file is written to a fresh temporary file in
//! its own directory (created exclusively, so nothing planted there is
//! followed) and renamed into place once every file of the set is
//! written: a reader sees the old file or the new one, never a part, and
//! a failure part-way leaves the old files as they were.

use crate::error::Error;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Writes `bytes` to `path` whole (see the module doc).
///
/// ```
/// let path = std::env::temp_dir().join("adrift-doc-atomic.txt");
/// adrift_vehicle::output::write_atomic(&path, b"whole\n").unwrap();
/// assert_eq!(std::fs::read(&path).unwrap(), b"whole\n");
/// ```
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let mut s = Staging::default();
    s.add(path, bytes)?;
    s.commit().map(|_| ())
}

/// A set of files written to temporaries, renamed into place by
/// [`Staging::commit`]; dropped uncommitted, it removes its temporaries.
///
/// ```
/// use adrift_vehicle::output::Staging;
/// let dir = std::env::temp_dir().join("adrift-doc-staging");
/// std::fs::create_dir_all(&dir).unwrap();
/// let mut s = Staging::default();
/// s.add(&dir.join("a.txt"), b"a").unwrap();
/// s.add(&dir.join("b.txt"), b"b").unwrap();
/// assert!(!dir.join("b.txt").exists() || std::fs::read(dir.join("b.txt")).unwrap() == b"b");
/// let files = s.commit().unwrap();
/// assert_eq!(std::fs::read(&files[1]).unwrap(), b"b");
/// ```
#[derive(Debug, Default)]
pub struct Staging {
    /// `(temporary, final)` paths.
    files: Vec<(PathBuf, PathBuf)>,
}

impl Staging {
    /// Writes `bytes` to a new temporary file beside `path`.
    pub fn add(&mut self, path: &Path, bytes: &[u8]) -> Result<(), Error> {
        let io = |e: std::io::Error| Error::Io {
            path: path.to_path_buf(),
            reason: e.to_string(),
        };
        let name = path.file_name().ok_or_else(|| Error::Io {
            path: path.to_path_buf(),
            reason: "not a file name".into(),
        })?;
        // A device, a FIFO or a directory at the name is not a file to
        // replace (renaming over /dev/full would turn the device into a
        // file); a planted link is replaced, never followed.
        if let Ok(meta) = std::fs::symlink_metadata(path)
            && !(meta.file_type().is_file() || meta.file_type().is_symlink())
        {
            return Err(Error::Io {
                path: path.to_path_buf(),
                reason: "not a regular file (a device, a FIFO or a directory): nothing was written"
                    .into(),
            });
        }
        let dir = path.parent().unwrap_or(Path::new(""));
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let (tmp, mut file) = loop {
            let n = COUNTER.fetch_add(1, Ordering::Relaxed);
            let tmp = dir.join(format!(
                ".{}.{}.{n}.tmp",
                name.to_string_lossy(),
                std::process::id()
            ));
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&tmp)
            {
                Ok(f) => break (tmp, f),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(io(e)),
            }
        };
        self.files.push((tmp, path.to_path_buf()));
        file.write_all(bytes)
            .and_then(|()| file.flush())
            .map_err(io)?;
        file.sync_all().map_err(io)?;
        Ok(())
    }

    /// Renames every temporary into place, in the order added; returns the
    /// final paths.
    pub fn commit(mut self) -> Result<Vec<PathBuf>, Error> {
        // Every target must be replaceable before any is replaced, so a
        // directory in the way fails the set, not its second half.
        for (_, path) in &self.files {
            if std::fs::symlink_metadata(path).is_ok_and(|m| m.is_dir()) {
                return Err(Error::Io {
                    path: path.clone(),
                    reason: "is a directory; nothing was written".into(),
                });
            }
        }
        let files = std::mem::take(&mut self.files);
        let mut done = Vec::with_capacity(files.len());
        let mut left = files.into_iter();
        for (tmp, path) in left.by_ref() {
            if let Err(e) = std::fs::rename(&tmp, &path) {
                let _ = std::fs::remove_file(&tmp);
                // The ones not yet renamed go too.
                self.files = left.collect();
                return Err(Error::Io {
                    path,
                    reason: e.to_string(),
                });
            }
            done.push(path);
        }
        Ok(done)
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        for (tmp, _) in &self.files {
            let _ = std::fs::remove_file(tmp);
        }
    }
}
