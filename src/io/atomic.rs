//! Atomic file output: every file a run leaves behind is either complete or absent.
//!
//! A run that is killed (or fails validation half-way) must never leave a truncated CSV
//! that a later analysis would silently read. Everything is written under a temporary
//! name in the same directory and renamed into place only once it is complete; a rename
//! within one directory is atomic on POSIX file systems.

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Fault injection for the kill/resume tests: with `GRANSHEAR_FAULT=NAME:K` in the
/// environment, the K-th time (1-based) the process reaches the point `NAME` it aborts on
/// the spot (SIGABRT: no destructors, no flush, like `kill -9`). Points: `checkpoint-write`
/// (half of a checkpoint written, before its rename) and `finish-output` (between two
/// outputs of a run's final write-out). Without the variable this is one relaxed load.
pub fn fault_point(name: &str) {
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::OnceLock;
    static SPEC: OnceLock<Option<(String, u64)>> = OnceLock::new();
    static HITS: AtomicU64 = AtomicU64::new(0);
    let spec = SPEC.get_or_init(|| {
        let v = std::env::var("GRANSHEAR_FAULT").ok()?;
        let (n, k) = v.split_once(':')?;
        Some((n.to_string(), k.parse().ok()?))
    });
    if let Some((n, k)) = spec {
        if n == name && HITS.fetch_add(1, Ordering::Relaxed) + 1 == *k {
            std::process::abort();
        }
    }
}

/// The temporary name used while `path` is being written: `name.partial.ext`, so that
/// format detection by extension (plotters, OVITO) still works on the temporary file.
pub fn partial_path(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!("{stem}.partial.{}", ext.to_string_lossy()),
        None => format!("{stem}.partial"),
    };
    path.with_file_name(name)
}

/// A buffered writer to a temporary file that becomes `path` on [`AtomicFile::commit`].
/// Dropping it without committing removes the temporary file, unless a checkpoint has
/// recorded its length ([`AtomicFile::sync_len`]): then the temporary file is part of a
/// resumable run and stays.
pub struct AtomicFile {
    target: PathBuf,
    tmp: PathBuf,
    writer: Option<BufWriter<File>>,
    keep: bool,
}

impl AtomicFile {
    pub fn create(path: impl AsRef<Path>) -> io::Result<Self> {
        let target = path.as_ref().to_path_buf();
        let tmp = partial_path(&target);
        let file = File::create(&tmp)?;
        Ok(Self {
            target,
            tmp,
            writer: Some(BufWriter::new(file)),
            keep: false,
        })
    }

    /// Continue a file a killed run left behind at the length a checkpoint recorded: the
    /// temporary file is cut back to `len` bytes (whatever was written after the
    /// checkpoint goes), or, if the run had already renamed it into place, it is moved back
    /// first. Errors if neither exists or either is shorter than `len`.
    pub fn reopen(path: impl AsRef<Path>, len: u64) -> io::Result<Self> {
        let target = path.as_ref().to_path_buf();
        let tmp = partial_path(&target);
        if !tmp.exists() && target.exists() {
            fs::rename(&target, &tmp)?;
        }
        let mut file = fs::OpenOptions::new().write(true).open(&tmp)?;
        let have = file.metadata()?.len();
        if have < len {
            return Err(io::Error::new(
                io::ErrorKind::UnexpectedEof,
                format!(
                    "{} holds {have} bytes, the checkpoint recorded {len}",
                    tmp.display()
                ),
            ));
        }
        file.set_len(len)?;
        use std::io::Seek;
        file.seek(io::SeekFrom::End(0))?;
        Ok(Self {
            target,
            tmp,
            writer: Some(BufWriter::new(file)),
            keep: false,
        })
    }

    /// Flush and sync what was written so far; returns the file's length (for a checkpoint).
    pub fn sync_len(&mut self) -> io::Result<u64> {
        let w = self.writer.as_mut().expect("open");
        w.flush()?;
        w.get_ref().sync_data()?;
        self.keep = true;
        w.get_ref().metadata().map(|m| m.len())
    }

    /// Flush, sync and rename into place.
    pub fn commit(mut self) -> io::Result<()> {
        let mut w = self.writer.take().expect("writer present until commit");
        w.flush()?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        drop(file);
        fs::rename(&self.tmp, &self.target)?;
        sync_dir(&self.target);
        Ok(())
    }
}

/// Make a rename in `path`'s directory durable (best effort: not every file system lets a
/// directory be opened for sync).
pub fn sync_dir(path: &Path) {
    if let Some(dir) = path.parent() {
        let dir = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.writer.as_mut().expect("open").write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.writer.as_mut().expect("open").flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if let Some(mut w) = self.writer.take() {
            if self.keep {
                let _ = w.flush();
            } else {
                let _ = fs::remove_file(&self.tmp);
            }
        }
    }
}

/// Write a whole file atomically from a closure that fills a writer.
pub fn write_atomic<F>(path: impl AsRef<Path>, fill: F) -> io::Result<()>
where
    F: FnOnce(&mut dyn Write) -> io::Result<()>,
{
    let mut f = AtomicFile::create(path)?;
    fill(&mut f)?;
    f.commit()
}

/// Write a string atomically.
pub fn write_string_atomic(path: impl AsRef<Path>, text: &str) -> io::Result<()> {
    write_atomic(path, |w| w.write_all(text.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uncommitted_file_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.csv");
        {
            let mut f = AtomicFile::create(&p).unwrap();
            writeln!(f, "half").unwrap();
        }
        assert!(!p.exists());
        assert!(!partial_path(&p).exists());
        write_string_atomic(&p, "whole\n").unwrap();
        assert_eq!(fs::read_to_string(&p).unwrap(), "whole\n");
        assert!(!partial_path(&p).exists());
    }

    #[test]
    fn reopen_cuts_back_to_the_checkpoint_even_after_the_final_rename() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.csv");
        let mut f = AtomicFile::create(&p).unwrap();
        write!(f, "abc").unwrap();
        let len = f.sync_len().unwrap();
        write!(f, "def").unwrap();
        f.commit().unwrap();
        let mut f = AtomicFile::reopen(&p, len).unwrap();
        assert!(!p.exists());
        write!(f, "XY").unwrap();
        f.commit().unwrap();
        assert_eq!(fs::read_to_string(&p).unwrap(), "abcXY");
        assert!(AtomicFile::reopen(dir.path().join("none.csv"), 0).is_err());
    }
}
