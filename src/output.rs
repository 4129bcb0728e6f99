//! Writing a mission's files: `agents.csv`, `targets.csv`, `measurements.csv`,
//! `solves.csv`, `summary.json` and the SVG plots (see the README for columns).
//!
//! Durability: atomic renames, no fsync (see [`crate::files`]).

use std::fs;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::files::rows::write_rows;
use crate::files::{is_atomic_temp, write_atomic, write_csv, FolderLock, LockError, OutputError};
use crate::metrics::MissionMetrics;
use crate::planners::SolverConfig;
use crate::scenario::Scenario;
use crate::sim::MissionOutput;

mod rows;

/// `summary.json`.
#[derive(Debug, Serialize)]
pub struct Summary<'a> {
    pub castaway_version: &'static str,
    /// The code fingerprint of the build ([`crate::fingerprint`]).
    pub code_hash: &'static str,
    pub scenario: &'a Scenario,
    pub solver: &'a SolverConfig,
    pub seed: u64,
    pub horizon: usize,
    pub metrics: &'a MissionMetrics,
}

/// The files `castaway run` writes: an existing folder holding only these
/// (and the mission's SVG plots) is replaced as a whole.
pub const MISSION_FILES: &[&str] = &[
    "agents.csv",
    "targets.csv",
    "measurements.csv",
    "solves.csv",
    "summary.json",
];

/// Writes a recorded mission into `dir` so that a kill at any time leaves
/// either the old folder or the new one, never a mix: the files go to a
/// temporary sibling folder (`.NAME.tmp-PID`), which then replaces `dir`
/// (the old folder is moved to `.NAME.old-PID` first and removed last). A
/// sibling lock (`.NAME.lock`) keeps a second writer out, and leftovers of a
/// killed writer are cleaned up (an orphaned old folder is put back). An
/// existing `dir` holding anything but a mission's files is refused.
///
/// # Errors
/// [`LockError::Held`] for a second writer, [`OutputError::Format`] for a
/// folder that is not a mission folder, I/O errors.
pub fn write_mission_replacing(
    dir: &Path,
    out: &MissionOutput,
    solver: &SolverConfig,
) -> Result<(), LockError> {
    let dir: PathBuf = if dir.file_name().is_none() {
        fs::canonicalize(dir).map_err(|e| OutputError::io(dir, e))?
    } else {
        dir.to_path_buf()
    };
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| OutputError::format(&dir, "is not a folder name"))?;
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&parent).map_err(|e| OutputError::io(&parent, e))?;
    let _lock = FolderLock::acquire(&parent.join(format!(".{name}.lock")), &dir)?;
    // Leftovers of a killed writer: its temporary folder goes; its moved-away
    // old folder comes back if no new one replaced it.
    let tmp_prefix = format!(".{name}.tmp-");
    let old_prefix = format!(".{name}.old-");
    if let Ok(entries) = fs::read_dir(&parent) {
        for entry in entries.flatten() {
            let entry_name = entry.file_name().to_string_lossy().into_owned();
            let path = entry.path();
            if entry_name.starts_with(&tmp_prefix) {
                let _ = fs::remove_dir_all(&path);
            } else if entry_name.starts_with(&old_prefix) {
                if dir.exists() {
                    let _ = fs::remove_dir_all(&path);
                } else {
                    fs::rename(&path, &dir).map_err(|e| OutputError::io(&path, e))?;
                }
            }
        }
    }
    if dir.exists() {
        let entries = fs::read_dir(&dir).map_err(|e| OutputError::io(&dir, e))?;
        for entry in entries {
            let entry = entry.map_err(|e| OutputError::io(&dir, e))?;
            let n = entry.file_name().to_string_lossy().into_owned();
            let ours =
                MISSION_FILES.contains(&n.as_str()) || n.ends_with(".svg") || is_atomic_temp(&n);
            if !ours || !entry.path().is_file() {
                return Err(LockError::Refused {
                    folder: dir.display().to_string(),
                    message: format!(
                        "holds `{n}`, which castaway run does not write: refusing to replace the folder (choose a new or empty --out)"
                    ),
                });
            }
        }
    }
    let pid = std::process::id();
    let tmp = parent.join(format!("{tmp_prefix}{pid}"));
    if let Err(e) = write_mission(&tmp, out, solver) {
        let _ = fs::remove_dir_all(&tmp);
        return Err(e.into());
    }
    let old = parent.join(format!("{old_prefix}{pid}"));
    if dir.exists() {
        fs::rename(&dir, &old).map_err(|e| OutputError::io(&dir, e))?;
    }
    if let Err(e) = fs::rename(&tmp, &dir) {
        let _ = fs::rename(&old, &dir);
        let _ = fs::remove_dir_all(&tmp);
        return Err(OutputError::io(&dir, e).into());
    }
    let _ = fs::remove_dir_all(&old);
    Ok(())
}

/// Writes every file of a recorded mission into `dir` (created if missing).
///
/// # Errors
/// I/O errors, naming the file.
pub fn write_mission(
    dir: &Path,
    out: &MissionOutput,
    solver: &SolverConfig,
) -> Result<(), OutputError> {
    fs::create_dir_all(dir).map_err(|e| OutputError::io(dir, e))?;
    if let Some(log) = &out.log {
        write_rows(&dir.join("agents.csv"), &log.agents)?;
        write_rows(&dir.join("targets.csv"), &log.targets)?;
        write_rows(&dir.join("measurements.csv"), &log.measurements)?;
        write_csv(&dir.join("solves.csv"), &log.solves)?;
        crate::report::plots::write_mission_plots(dir, &out.scenario, log)?;
    }
    let summary = Summary {
        castaway_version: env!("CARGO_PKG_VERSION"),
        code_hash: crate::fingerprint::CODE_HASH,
        scenario: &out.scenario,
        solver,
        seed: out.scenario.seeds.master,
        horizon: solver.horizon_for(out.scenario.horizon()),
        metrics: &out.metrics,
    };
    let path = dir.join("summary.json");
    let json = serde_json::to_vec_pretty(&summary).map_err(|e| OutputError::format(&path, e))?;
    write_atomic(&path, &json)
}
