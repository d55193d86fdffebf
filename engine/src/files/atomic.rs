//! Outputs that appear whole or not at all: each is written to a hidden temporary file in the
//! destination's own folder (so the rename stays on one filesystem and is atomic), flushed to
//! disk, then renamed over the destination. On any failure — a full disk, a crash in between —
//! the temporary file is removed and the destination keeps what it had before.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};

/// A temporary file that becomes `dest` on [`commit`](Self::commit) and disappears when dropped
/// uncommitted. For writers that want a path of their own (the NIfTI writer picks gzip from the
/// name, so the temporary name keeps the destination's whole file name as its suffix).
pub struct AtomicFile {
    dest: PathBuf,
    temp: PathBuf,
    committed: bool,
}

impl AtomicFile {
    /// Reserves a temporary path beside `dest`; nothing is created yet.
    pub fn new(dest: &Path) -> Result<Self> {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let name = dest
            .file_name()
            .ok_or_else(|| Error::input(dest, "an output path must name a file"))?;
        let dir = match dest.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let temp = dir.join(format!(
            ".{}-{}-tmp-{}",
            std::process::id(),
            n,
            name.to_string_lossy()
        ));
        Ok(AtomicFile {
            dest: dest.to_path_buf(),
            temp,
            committed: false,
        })
    }

    /// Where to write before committing.
    pub fn temp_path(&self) -> &Path {
        &self.temp
    }

    /// Flushes the written temporary file to disk and renames it to the destination.
    pub fn commit(mut self) -> Result<()> {
        let sync = std::fs::File::open(&self.temp).and_then(|f| f.sync_all());
        sync.map_err(|e| Error::io(&self.dest, e))?;
        std::fs::rename(&self.temp, &self.dest).map_err(|e| Error::io(&self.dest, e))?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.committed {
            // Nothing partial remains; a temporary that was never created is not an error.
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, |w| w.write_all(bytes).map_err(|e| Error::io(path, e)))
}

/// Writes `path` atomically through `fill`, which gets a buffered writer on the temporary file.
/// Errors from `fill`, the flush or the rename leave no file behind.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> Result<()>,
) -> Result<()> {
    let file = AtomicFile::new(path)?;
    {
        let f = std::fs::File::create(file.temp_path()).map_err(|e| Error::io(path, e))?;
        let mut w = std::io::BufWriter::new(f);
        fill(&mut w)?;
        w.flush().map_err(|e| Error::io(path, e))?;
    }
    file.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("glyphmarch-atomic-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_failed_write_keeps_the_old_file_and_leaves_no_temporary() {
        let d = dir("fail");
        let p = d.join("summary.json");
        write_atomic(&p, b"old").unwrap();
        let r = write_atomic_with(&p, |w| {
            w.write_all(b"half of the new").unwrap();
            Err(Error::Internal("interrupted".into()))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(names(&d), ["summary.json"]);
        write_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        assert_eq!(names(&d), ["summary.json"]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_temporary_keeps_the_destination_suffix() {
        let f = AtomicFile::new(Path::new("out/P_evals.nii.gz")).unwrap();
        let t = f.temp_path().to_string_lossy().into_owned();
        assert!(
            t.starts_with("out/.") && t.ends_with("-tmp-P_evals.nii.gz"),
            "{t}"
        );
        assert!(AtomicFile::new(Path::new("/")).is_err());
    }
}
