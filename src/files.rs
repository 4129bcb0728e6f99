//! Files on disk, below every layer that writes them: atomic writes (a
//! temporary file, then a rename), CSV bytes, the exclusive lock on an output
//! folder and the clean-up of a failed write. Mission files ([`crate::output`]),
//! plots ([`crate::report`]), instances, solve results and experiment folders
//! are all written through it.
//!
//! Durability: no file is fsynced. Every file goes through [`write_atomic`]
//! (a temporary in the same folder, then a rename), and a mission folder is
//! replaced by renaming a complete temporary folder
//! ([`crate::output::write_mission_replacing`]), so a reader or a killed
//! writer only ever sees the old artefact or the new one, whole. That
//! atomicity is all the commands rely on: a resumable folder recomputes
//! whatever rows it lacks, and every artefact is regenerated bit for bit by
//! its command (same scenario, solver and seed), so an fsync per file
//! (formerly eight per mission, more wall time than the mission's CPU) bought
//! only protection against a power loss between a write and the kernel's
//! writeback — and on ext4 (the default `auto_da_alloc`) a rename over an
//! existing file already flushes the new file's data before the rename
//! commits.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, ScenarioError};

pub mod rows;

/// An error writing output, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{file}: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: {message}")]
    Format { file: String, message: String },
}

impl OutputError {
    pub fn io(path: &Path, source: std::io::Error) -> OutputError {
        OutputError::Io {
            file: path.display().to_string(),
            source,
        }
    }
    pub fn format(path: &Path, message: impl ToString) -> OutputError {
        OutputError::Format {
            file: path.display().to_string(),
            message: message.to_string(),
        }
    }
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder,
/// then a rename, so a reader never sees half a file.
///
/// # Errors
/// Any I/O error, naming the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// [`write_atomic`] of what `write` writes into the temporary file, in as
/// many pieces as it likes (a large file streamed without holding it whole).
///
/// # Errors
/// Any I/O error, naming the file.
pub fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut fs::File) -> std::io::Result<()>,
) -> Result<(), OutputError> {
    let tmp: PathBuf = {
        let mut name = path
            .file_name()
            .map(|n| n.to_os_string())
            .unwrap_or_default();
        name.push(format!(".{}.tmp", std::process::id()));
        path.with_file_name(name)
    };
    let written = (|| {
        let mut f = fs::File::create(&tmp)?;
        write(&mut f)?;
        f.flush()
    })();
    if let Err(e) = written {
        // A full disk or a vanished folder: leave no half-written temporary behind.
        let _ = fs::remove_file(&tmp);
        return Err(OutputError::io(&tmp, e));
    }
    fs::rename(&tmp, path).map_err(|e| {
        let _ = fs::remove_file(&tmp);
        OutputError::io(path, e)
    })
}

/// Creates the folder `dir` and its missing ancestors. A failure names the
/// path given and says why in its terms: `dir` exists and is a file, an
/// ancestor is a file, or an existing ancestor is not writable.
///
/// # Errors
/// [`OutputError::Format`] naming `dir`.
pub fn create_folder(dir: &Path) -> Result<(), OutputError> {
    fs::create_dir_all(dir).map_err(|e| OutputError::format(dir, explain_folder_error(dir, &e)))
}

/// Why the folder `dir` cannot be made or written, in terms of `dir`.
pub fn explain_folder_error(dir: &Path, e: &std::io::Error) -> String {
    if dir.exists() && !dir.is_dir() {
        return "exists and is a file, not a folder".into();
    }
    let existing = dir
        .ancestors()
        .skip(1)
        .find(|a| !a.as_os_str().is_empty() && fs::symlink_metadata(a).is_ok());
    match existing {
        Some(a) if !a.is_dir() => format!(
            "cannot be created: `{}` is a file, not a folder",
            a.display()
        ),
        Some(a) if e.kind() == std::io::ErrorKind::PermissionDenied => format!(
            "cannot be created or written: no permission to write in `{}`",
            if dir.is_dir() { dir } else { a }.display()
        ),
        _ if e.kind() == std::io::ErrorKind::PermissionDenied => {
            "cannot be written: permission denied".into()
        }
        _ => format!("cannot be created: {e}"),
    }
}

/// Whether `name` is a temporary file of [`write_atomic`] (`NAME.<pid>.tmp`).
pub fn is_atomic_temp(name: &str) -> bool {
    name.strip_suffix(".tmp")
        .and_then(|rest| rest.rsplit_once('.'))
        .is_some_and(|(stem, pid)| {
            !stem.is_empty() && !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())
        })
}

/// Removes the temporaries of [`write_atomic`] left in `dir` and its direct
/// subfolders by a killed writer. Call it only while holding the folder's
/// [`FolderLock`], so no live writer owns them. Returns how many went.
pub fn remove_stray_temps(dir: &Path) -> usize {
    let mut removed = 0;
    let mut folders = vec![dir.to_path_buf()];
    if let Ok(entries) = fs::read_dir(dir) {
        folders.extend(entries.flatten().map(|e| e.path()).filter(|p| p.is_dir()));
    }
    for folder in folders {
        let Ok(entries) = fs::read_dir(&folder) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            let temp = path
                .file_name()
                .and_then(|n| n.to_str())
                .is_some_and(is_atomic_temp);
            if temp && path.is_file() && fs::remove_file(&path).is_ok() {
                removed += 1;
            }
        }
    }
    removed
}

/// Name of the lock file a command holds in its output folder.
pub const LOCK_FILE: &str = ".castaway.lock";

/// An exclusive advisory lock (`flock`) on an output folder, held while a
/// command writes it. The lock file holds the holder's pid, so a second
/// writer can name it; it is removed, still locked, when the lock is dropped.
#[derive(Debug)]
pub struct FolderLock {
    file: fs::File,
    path: PathBuf,
}

/// Why a folder could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process writes the folder: bad input (exit 2).
    #[error("{folder}: field `--out`: the folder is being written by another castaway process (pid {holder}); wait for it to finish or choose another --out")]
    Held { folder: String, holder: String },
    /// The folder holds something the command would destroy: bad input (exit 2).
    #[error("{folder}: field `--out`: {message}")]
    Refused { folder: String, message: String },
    #[error(transparent)]
    Io(#[from] OutputError),
}

impl FolderLock {
    /// Takes the lock `lock_path` for `folder` without waiting.
    ///
    /// # Errors
    /// [`LockError::Held`] naming the folder and the holder's pid; I/O errors.
    pub fn acquire(lock_path: &Path, folder: &Path) -> Result<FolderLock, LockError> {
        use std::io::{Read, Seek};
        loop {
            let mut file = fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(lock_path)
                .map_err(|e| OutputError::format(folder, explain_folder_error(folder, &e)))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(fs::TryLockError::WouldBlock) => {
                    let mut holder = String::new();
                    let _ = file.read_to_string(&mut holder);
                    let holder = holder.trim();
                    return Err(LockError::Held {
                        folder: folder.display().to_string(),
                        holder: if holder.is_empty() {
                            "unknown".into()
                        } else {
                            holder.to_string()
                        },
                    });
                }
                Err(fs::TryLockError::Error(e)) => {
                    return Err(OutputError::io(lock_path, e).into());
                }
            }
            // The previous holder removes the file before it unlocks: if the
            // path no longer names the file locked here, lock the new one.
            if !same_file(&file, lock_path) {
                continue;
            }
            file.set_len(0).map_err(|e| OutputError::io(lock_path, e))?;
            file.rewind().map_err(|e| OutputError::io(lock_path, e))?;
            writeln!(file, "{}", std::process::id())
                .and_then(|_| file.flush())
                .map_err(|e| OutputError::io(lock_path, e))?;
            return Ok(FolderLock {
                file,
                path: lock_path.to_path_buf(),
            });
        }
    }

    /// Locks `dir/.castaway.lock` (creating `dir`) and removes the stray
    /// temporaries of earlier, killed writers.
    ///
    /// # Errors
    /// As [`FolderLock::acquire`]; a folder that cannot be created.
    pub fn folder(dir: &Path) -> Result<FolderLock, LockError> {
        create_folder(dir)?;
        let lock = FolderLock::acquire(&dir.join(LOCK_FILE), dir)?;
        remove_stray_temps(dir);
        Ok(lock)
    }
}

#[cfg(unix)]
fn same_file(file: &fs::File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_file: &fs::File, path: &Path) -> bool {
    path.exists()
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        // Remove first, unlock second (on close): a waiting writer then finds
        // a new file (see `acquire`).
        let _ = fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

/// An output folder being written by one command: locked, and on failure
/// cleaned of the files this command created (and of the folder itself if
/// the command created it and nothing else is in it).
#[derive(Debug)]
pub struct OutputFolder {
    dir: PathBuf,
    /// The folders this command created, innermost first (`dir` and the
    /// missing ancestors `create_dir_all` made).
    created: Vec<PathBuf>,
    new_files: std::sync::Mutex<Vec<PathBuf>>,
    lock: Option<FolderLock>,
}

impl OutputFolder {
    /// Creates (if needed) and locks `dir`.
    ///
    /// # Errors
    /// See [`FolderLock::folder`].
    pub fn create(dir: &Path) -> Result<OutputFolder, LockError> {
        let created: Vec<PathBuf> = dir
            .ancestors()
            .take_while(|a| !a.as_os_str().is_empty() && !a.exists())
            .map(Path::to_path_buf)
            .collect();
        let lock = match FolderLock::folder(dir) {
            Ok(l) => l,
            Err(e) => {
                remove_empty(&created);
                return Err(e);
            }
        };
        Ok(OutputFolder {
            dir: dir.to_path_buf(),
            created,
            new_files: std::sync::Mutex::new(Vec::new()),
            lock: Some(lock),
        })
    }

    /// Notes a file about to be written: removed on failure if it is new.
    pub fn track(&self, path: &Path) {
        if !path.exists() {
            if let Ok(mut files) = self.new_files.lock() {
                files.push(path.to_path_buf());
            }
        }
    }

    /// Ends the write: on failure removes the new files (and the folder if
    /// this command created it and it is empty); then unlocks.
    pub fn finish(mut self, ok: bool) {
        if !ok {
            if let Ok(files) = self.new_files.lock() {
                for f in files.iter() {
                    let _ = fs::remove_file(f);
                }
            }
            remove_stray_temps(&self.dir);
        }
        drop(self.lock.take());
        if !ok {
            remove_empty(&self.created);
        }
    }
}

/// Removes the folders, innermost first, while they are empty.
fn remove_empty(folders: &[PathBuf]) {
    for f in folders {
        if fs::remove_dir(f).is_err() {
            break;
        }
    }
}

/// Serialises rows as CSV (header from the row type).
///
/// # Errors
/// A serialisation error, naming the file.
pub fn csv_bytes<T: Serialize>(path: &Path, rows: &[T]) -> Result<Vec<u8>, OutputError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).map_err(|e| OutputError::format(path, e))?;
    }
    w.into_inner().map_err(|e| OutputError::format(path, e))
}

/// Writes rows as a CSV file.
///
/// # Errors
/// I/O or serialisation errors, naming the file.
pub fn write_csv<T: Serialize>(path: &Path, rows: &[T]) -> Result<(), OutputError> {
    let bytes = csv_bytes(path, rows)?;
    write_atomic(path, &bytes)
}

/// Runs `write` with `dir` locked ([`OutputFolder`]); on failure the folder is
/// cleaned of stray temporaries (and removed if this call created it and it
/// stayed empty). Completed rows of a resumable folder are never removed.
///
/// # Errors
/// The lock's error (a second writer: [`LockError::Held`]) or `write`'s.
pub fn with_locked_folder<T, E: From<LockError>>(
    dir: &Path,
    write: impl FnOnce() -> Result<T, E>,
) -> Result<T, E> {
    let folder = OutputFolder::create(dir)?;
    let result = write();
    folder.finish(result.is_ok());
    result
}

impl From<LockError> for Error {
    /// A folder held by another writer, or refused, is bad input (`--out`);
    /// any other lock failure is a runtime failure.
    fn from(e: LockError) -> Error {
        match e {
            LockError::Held { folder, holder } => Error::Input(ScenarioError::invalid(
                &folder,
                "--out",
                format!("the folder is being written by another castaway process (pid {holder}); wait for it to finish or choose another --out"),
            )),
            LockError::Refused { folder, message } => {
                Error::Input(ScenarioError::invalid(&folder, "--out", message))
            }
            other => Error::Runtime(other.into()),
        }
    }
}
