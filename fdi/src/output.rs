//! Atomic output directories: everything is written under a temporary name and renamed into place
//! at the end, so a failed run leaves no half-written file and no output directory behind.
//!
//! Every output set carries a manifest, [`MANIFEST`] (`{"format": "fdi-outputs", "version": 1,
//! "files": [...]}`), listing its files. Committing into a folder that holds a manifest replaces
//! the set as a unit: files the old manifest lists and the new set does not write are removed
//! (nothing else is touched). A non-empty folder without a manifest is refused unless `force` is
//! given; then the new files are added (replacing files of the same name) and the others kept.
//!
//! Before any work, [`preflight`] refuses (exit code 2) an `--out` that names a file, a folder that
//! cannot be written, or a folder that holds one of the command's inputs (`fdi merge s0 s1 --out
//! s0`, `fdi estimate --data rec/x.csv --out rec`): placing the set would replace the input.
//!
//! Staging folders are `<parent>/.<name>.tmp-<pid>`. Every live one is listed in a process-wide
//! registry, so that an interrupt (SIGINT, SIGTERM; [`interrupted`]) removes it before the process
//! exits with 130; and [`Staged::new`] sweeps staging folders of the same target whose process is
//! no longer alive (a `kill -9`, a power cut).

use std::collections::BTreeSet;
use std::fs;
use std::io::Write;
use std::path::{Component, Path, PathBuf};
use std::sync::Mutex;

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
    /// The folders above `target` that this set created (outermost first), removed again if it
    /// is dropped and they are empty.
    created: Vec<PathBuf>,
}

/// The ancestors of `dir` (itself included) that do not exist yet, outermost first.
fn missing_ancestors(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = dir
        .ancestors()
        .take_while(|a| !a.as_os_str().is_empty() && !a.exists())
        .map(Path::to_path_buf)
        .collect();
    v.reverse();
    v
}

/// Removes the folders of `created` (outermost first) that are empty, innermost first.
fn remove_created(created: &[PathBuf]) {
    for d in created.iter().rev() {
        if fs::remove_dir(d).is_err() {
            break;
        }
    }
}

/// Staging folders alive in this process (removed by [`interrupted`]). Held during a commit, so an
/// interrupt never removes a folder halfway through its placement.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn live() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    // A panic while holding the lock leaves the list itself intact.
    LIVE.lock().unwrap_or_else(|p| p.into_inner())
}

/// Removes a folder, retrying while another thread of this process still adds files to it.
fn remove_tree(dir: &Path) {
    for _ in 0..50 {
        match fs::remove_dir_all(dir) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                std::thread::sleep(std::time::Duration::from_millis(10))
            }
            _ => return,
        }
    }
}

/// Removes every staging folder of this process (what an interrupt handler calls before it exits
/// with code 130). Waits for a commit in progress to finish.
pub fn interrupted() {
    let mut l = live();
    for dir in l.drain(..) {
        remove_tree(&dir);
    }
}

/// Whether process `pid` is alive (`kill(pid, 0)`; a process of another user counts as alive).
fn alive(pid: u32) -> bool {
    #[cfg(unix)]
    {
        use nix::errno::Errno;
        let Ok(raw) = i32::try_from(pid) else {
            return true;
        };
        !matches!(
            nix::sys::signal::kill(nix::unistd::Pid::from_raw(raw), None),
            Err(Errno::ESRCH)
        )
    }
    #[cfg(not(unix))]
    {
        // No portable liveness test here: never sweep.
        let _ = pid;
        true
    }
}

/// Removes `<parent>/.<name>.tmp-<pid>` folders whose process is gone (other than ours).
fn sweep_stale(parent: &Path, name: &str) {
    let prefix = format!(".{name}.tmp-");
    let Ok(entries) = fs::read_dir(parent) else {
        return;
    };
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = file
            .strip_prefix(&prefix)
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id() && !alive(pid) && e.path().is_dir() {
            remove_tree(&e.path());
        }
    }
}

/// An error that a user can fix (permissions, a full or read-only disk) is exit code 2 with what
/// to do; anything else stays an I/O failure.
fn writable_error(dir: &Path, e: std::io::Error) -> AppError {
    use std::io::ErrorKind as K;
    match e.kind() {
        K::PermissionDenied
        | K::ReadOnlyFilesystem
        | K::StorageFull
        | K::NotADirectory
        | K::InvalidFilename => AppError::Usage(format!(
            "cannot write into {}: {e}; choose another --out",
            dir.display()
        )),
        _ => AppError::io(dir, e),
    }
}

/// Checks, before any work, that `target` can take an output set: it is not a file, it and its
/// parent can be written, a non-empty folder holds fdi outputs (or `force`), and no input of the
/// command is `target` itself or lies inside it. Every refusal is exit code 2.
pub fn preflight(target: &Path, force: bool, inputs: &[&Path]) -> Result<(), AppError> {
    if target.exists() && !target.is_dir() {
        return Err(AppError::Usage(format!(
            "--out {} is a file, not a folder; choose another --out",
            target.display()
        )));
    }
    if let Ok(out) = target.canonicalize() {
        for input in inputs {
            if let Ok(i) = input.canonicalize()
                && i.starts_with(&out)
            {
                return Err(AppError::Usage(format!(
                    "--out {} holds the input {}: writing the outputs there would replace it; choose another --out",
                    target.display(),
                    input.display()
                )));
            }
        }
    }
    previous(target, force)?;
    let probe_dir = if target.is_dir() {
        target.to_path_buf()
    } else {
        let mut p = target.parent();
        // The nearest existing ancestor is where the folders will be created.
        while let Some(d) = p {
            if d.as_os_str().is_empty() {
                p = Some(Path::new("."));
                break;
            }
            if d.exists() {
                break;
            }
            p = d.parent();
        }
        p.unwrap_or(Path::new(".")).to_path_buf()
    };
    if !probe_dir.is_dir() {
        return Err(AppError::Usage(format!(
            "--out {}: {} is not a folder; choose another --out",
            target.display(),
            probe_dir.display()
        )));
    }
    let probe = probe_dir.join(format!(".fdi-probe-{}", std::process::id()));
    fs::File::create(&probe).map_err(|e| writable_error(&probe_dir, e))?;
    let _ = fs::remove_file(&probe);
    Ok(())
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
    /// Creates `<parent>/.<name>.tmp-<pid>` next to `target`. Refuses at once (exit code 2) what
    /// [`preflight`] refuses (a file, an unwritable folder, a non-empty `target` without a
    /// manifest unless `force`); removes staging folders of `target` left by dead processes.
    pub fn new(target: &Path, force: bool) -> Result<Staged, AppError> {
        preflight(target, force, &[])?;
        let parent = target
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let created = missing_ancestors(parent);
        fs::create_dir_all(parent).map_err(|e| {
            remove_created(&created);
            writable_error(parent, e)
        })?;
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".into());
        sweep_stale(parent, &name);
        let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
        let mut l = live();
        if tmp.exists() {
            fs::remove_dir_all(&tmp).map_err(|e| AppError::io(&tmp, e))?;
        }
        if let Err(e) = fs::create_dir_all(&tmp) {
            remove_created(&created);
            return Err(writable_error(parent, e));
        }
        l.push(tmp.clone());
        drop(l);
        Ok(Staged {
            target: target.to_path_buf(),
            tmp,
            force,
            committed: false,
            created,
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
        // An interrupt waits for the placement to finish (and then finds nothing to remove).
        let mut l = live();
        if !l.contains(&self.tmp) {
            return Err(AppError::Internal(format!(
                "staging folder {} was removed before its commit",
                self.tmp.display()
            )));
        }
        let r = self.place();
        l.retain(|d| d != &self.tmp);
        r
    }

    fn place(&mut self) -> Result<PathBuf, AppError> {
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
            let mut l = live();
            remove_tree(&self.tmp);
            l.retain(|d| d != &self.tmp);
            remove_created(&self.created);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_target_leaves_no_folder_it_created() {
        // The final name is too long for the file system (ENAMETOOLONG); the two folders above it
        // did not exist and must not be left behind.
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("a").join("b").join("9".repeat(400));
        assert!(Staged::new(&target, false).is_err());
        assert!(
            !d.path().join("a").exists(),
            "a folder created for the refused set is left"
        );
        // A set dropped without commit removes them too.
        let target = d.path().join("c").join("out");
        drop(Staged::new(&target, false).unwrap());
        assert!(!d.path().join("c").exists());
    }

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
