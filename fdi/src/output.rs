//! Atomic output directories: everything is written under a temporary name and renamed into place
//! at the end, so a failed run leaves no half-written file and no output directory behind.
//!
//! Every output set carries a manifest, [`MANIFEST`] (`{"format": "fdi-outputs", "version": 1,
//! "files": [...]}`), listing its files. Committing into a folder that holds a manifest replaces
//! the set as a unit: files the old manifest lists and the new set does not write are removed
//! (nothing else is touched). A non-empty folder without a manifest is refused unless `force` is
//! given; then the new files are added (replacing files of the same name) and the others kept.

use std::collections::BTreeSet;
use std::fs;
use std::io::Write;
use std::path::{Component, Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::AppError;

/// File name of the manifest inside every output set.
pub const MANIFEST: &str = ".fdi-outputs.json";
/// `format` of the manifest.
pub const MANIFEST_FORMAT: &str = "fdi-outputs";
/// `version` of the manifest.
pub const MANIFEST_VERSION: u32 = 1;

/// The manifest of an output set.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    /// Always [`MANIFEST_FORMAT`].
    pub format: String,
    /// [`MANIFEST_VERSION`].
    pub version: u32,
    /// The files of the set (names relative to the folder, sorted; without the manifest).
    pub files: Vec<String>,
}

/// A staging directory that becomes `target` on [`Staged::commit`]; dropped uncommitted, it is
/// removed.
#[derive(Debug)]
pub struct Staged {
    target: PathBuf,
    tmp: PathBuf,
    force: bool,
    committed: bool,
}

/// The files of an existing `target` that fdi wrote before (from its manifest), or `None` when
/// `target` does not exist or is empty, or `force` is given and it has no readable manifest.
/// A non-empty folder without a manifest is refused unless `force`.
fn previous(target: &Path, force: bool) -> Result<Option<Vec<String>>, AppError> {
    if !target.exists() {
        return Ok(None);
    }
    let manifest = target.join(MANIFEST);
    if manifest.is_file() {
        let text = fs::read_to_string(&manifest).map_err(|e| AppError::io(&manifest, e))?;
        return match serde_json::from_str::<Manifest>(&text) {
            Ok(m) if m.format == MANIFEST_FORMAT => Ok(Some(m.files)),
            _ if force => Ok(None),
            Ok(m) => Err(AppError::Usage(format!(
                "{}: not an fdi output manifest (format `{}`); pass --force to write into {} anyway",
                manifest.display(),
                m.format,
                target.display()
            ))),
            Err(e) => Err(AppError::Usage(format!(
                "{}: unreadable fdi output manifest ({e}); pass --force to write into {} anyway",
                manifest.display(),
                target.display()
            ))),
        };
    }
    let non_empty = fs::read_dir(target)
        .map_err(|e| AppError::io(target, e))?
        .next()
        .is_some();
    if non_empty && !force {
        return Err(AppError::Usage(format!(
            "output folder {} is not empty and holds no fdi outputs (no {MANIFEST}); \
             choose another --out or pass --force to add the outputs to it (other files are kept)",
            target.display()
        )));
    }
    Ok(None)
}

/// A manifest entry that names a file directly inside the folder (no `..`, no absolute path).
fn plain(name: &str) -> bool {
    let mut c = Path::new(name).components();
    matches!((c.next(), c.next()), (Some(Component::Normal(_)), None)) && name != MANIFEST
}

impl Staged {
    /// Creates `<parent>/.<name>.tmp-<pid>` next to `target`. Refuses at once (exit code 2) a
    /// non-empty existing `target` without a manifest unless `force`.
    pub fn new(target: &Path, force: bool) -> Result<Staged, AppError> {
        previous(target, force)?;
        let parent = target
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        fs::create_dir_all(parent).map_err(|e| AppError::io(parent, e))?;
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".into());
        let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
        if tmp.exists() {
            fs::remove_dir_all(&tmp).map_err(|e| AppError::io(&tmp, e))?;
        }
        fs::create_dir_all(&tmp).map_err(|e| AppError::io(&tmp, e))?;
        Ok(Staged {
            target: target.to_path_buf(),
            tmp,
            force,
            committed: false,
        })
    }

    /// Path of `name` inside the staging directory.
    pub fn path(&self, name: &str) -> PathBuf {
        self.tmp.join(name)
    }

    /// Writes a whole file into the staging directory.
    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<(), AppError> {
        let p = self.path(name);
        let mut f = fs::File::create(&p).map_err(|e| AppError::io(&p, e))?;
        f.write_all(bytes).map_err(|e| AppError::io(&p, e))?;
        Ok(())
    }

    /// Writes `value` as pretty JSON into the staging directory, streamed (no copy of the text in
    /// memory).
    pub fn write_json<T: serde::Serialize>(&self, name: &str, value: &T) -> Result<(), AppError> {
        let p = self.path(name);
        let f = fs::File::create(&p).map_err(|e| AppError::io(&p, e))?;
        let mut w = std::io::BufWriter::new(f);
        serde_json::to_writer_pretty(&mut w, value)
            .map_err(|e| AppError::Internal(format!("{name}: {e}")))?;
        w.flush().map_err(|e| AppError::io(&p, e))?;
        Ok(())
    }

    /// Writes the manifest and places the set in `target`: a new folder is renamed into place; in
    /// an existing one the files of the previous set (its manifest) that this set does not write
    /// are removed, then the new files and last the new manifest are moved in.
    pub fn commit(mut self) -> Result<PathBuf, AppError> {
        let mut files = BTreeSet::new();
        for entry in fs::read_dir(&self.tmp).map_err(|e| AppError::io(&self.tmp, e))? {
            let entry = entry.map_err(|e| AppError::io(&self.tmp, e))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if name != MANIFEST {
                files.insert(name);
            }
        }
        let manifest = Manifest {
            format: MANIFEST_FORMAT.into(),
            version: MANIFEST_VERSION,
            files: files.iter().cloned().collect(),
        };
        let mut text = serde_json::to_vec_pretty(&manifest)
            .map_err(|e| AppError::Internal(format!("{MANIFEST}: {e}")))?;
        text.push(b'\n');
        self.write(MANIFEST, &text)?;
        if self.target.exists() {
            let old = previous(&self.target, self.force)?.unwrap_or_default();
            for name in old.iter().filter(|n| plain(n) && !files.contains(*n)) {
                let p = self.target.join(name);
                match fs::remove_file(&p) {
                    Ok(()) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                    Err(e) => return Err(AppError::io(&p, e)),
                }
            }
            for name in files.iter().map(String::as_str).chain([MANIFEST]) {
                let dest = self.target.join(name);
                fs::rename(self.tmp.join(name), &dest).map_err(|e| AppError::io(&dest, e))?;
            }
            fs::remove_dir_all(&self.tmp).map_err(|e| AppError::io(&self.tmp, e))?;
        } else {
            fs::rename(&self.tmp, &self.target).map_err(|e| AppError::io(&self.target, e))?;
        }
        self.committed = true;
        Ok(self.target.clone())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn uncommitted_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out");
        {
            let s = Staged::new(&target, false).unwrap();
            s.write("a.txt", b"x").unwrap();
        }
        assert!(!target.exists());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn commit_creates_or_replaces_the_set() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out");
        let s = Staged::new(&target, false).unwrap();
        s.write("a.txt", b"1").unwrap();
        s.write("old.txt", b"o").unwrap();
        s.commit().unwrap();
        assert_eq!(fs::read(target.join("a.txt")).unwrap(), b"1");
        assert_eq!(names(&target), [MANIFEST, "a.txt", "old.txt"]);
        let m: Manifest =
            serde_json::from_slice(&fs::read(target.join(MANIFEST)).unwrap()).unwrap();
        assert_eq!(m.format, "fdi-outputs");
        assert_eq!(m.version, 1);
        assert_eq!(m.files, ["a.txt", "old.txt"]);
        // A file the user put there is kept; a file of the earlier set not written now is removed.
        fs::write(target.join("keep.txt"), b"k").unwrap();
        let s = Staged::new(&target, false).unwrap();
        s.write("a.txt", b"2").unwrap();
        s.write("b.txt", b"b").unwrap();
        s.commit().unwrap();
        assert_eq!(fs::read(target.join("a.txt")).unwrap(), b"2");
        assert_eq!(fs::read(target.join("keep.txt")).unwrap(), b"k");
        assert_eq!(names(&target), [MANIFEST, "a.txt", "b.txt", "keep.txt"]);
        assert_eq!(names(dir.path()), ["out"]);
    }

    #[test]
    fn empty_folder_is_fine() {
        let dir = tempfile::tempdir().unwrap();
        let s = Staged::new(dir.path(), false).unwrap();
        s.write("a.txt", b"1").unwrap();
        s.commit().unwrap();
        assert_eq!(names(dir.path()), [MANIFEST, "a.txt"]);
    }

    #[test]
    fn foreign_folder_is_refused_unless_forced() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out");
        fs::create_dir(&target).unwrap();
        fs::write(target.join("notes.txt"), b"n").unwrap();
        let e = Staged::new(&target, false).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains(&target.display().to_string()), "{e}");
        assert_eq!(names(dir.path()), ["out"]);
        let s = Staged::new(&target, true).unwrap();
        s.write("notes.txt.bak", b"x").unwrap();
        s.commit().unwrap();
        assert_eq!(names(&target), [MANIFEST, "notes.txt", "notes.txt.bak"]);
        // Now it holds a manifest: no --force needed, and notes.txt (not fdi's) stays.
        let s = Staged::new(&target, false).unwrap();
        s.write("c.txt", b"c").unwrap();
        s.commit().unwrap();
        assert_eq!(names(&target), [MANIFEST, "c.txt", "notes.txt"]);
    }

    #[test]
    fn manifest_entries_outside_the_folder_are_ignored() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out");
        fs::create_dir(&target).unwrap();
        fs::write(dir.path().join("precious"), b"p").unwrap();
        let m = Manifest {
            format: MANIFEST_FORMAT.into(),
            version: 1,
            files: vec!["../precious".into(), "/etc/passwd".into()],
        };
        fs::write(target.join(MANIFEST), serde_json::to_vec(&m).unwrap()).unwrap();
        let s = Staged::new(&target, false).unwrap();
        s.write("a.txt", b"1").unwrap();
        s.commit().unwrap();
        assert!(dir.path().join("precious").exists());
        assert_eq!(names(&target), [MANIFEST, "a.txt"]);
    }
}
