//! Writing a mission's files: `agents.csv`, `targets.csv`, `measurements.csv`,
//! `solves.csv`, `plans.csv`, `summary.json`, the SVG plots
//! ([`crate::report::plots::write_mission_plots`]) and `index.html` (see the
//! README for columns): the run as a page ([`page`]: title, description,
//! summary metrics, the plots embedded) with the mission replay under it
//! ([`crate::report::replay`]). The plots and the page are written only for a
//! recorded mission (one with a [`crate::sim::MissionLog`]); the page holds
//! nothing that differs between runs of the same scenario, solver and seed.
//!
//! Durability: atomic renames, no fsync (see [`crate::files`]).

use std::fs;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::files::rows::write_rows;
use crate::files::{is_atomic_temp, write_atomic, FolderLock, LockError, OutputError};
use crate::metrics::MissionMetrics;
use crate::planners::SolverConfig;
use crate::report::html::{write_index, Extras};
use crate::scenario::Scenario;
use crate::sim::MissionOutput;

mod page;
mod rows;

/// What `summary.json` records of the planner that flew: a solver
/// configuration, or the description of a planner given in-process (the
/// Python bindings' callables).
pub trait PlannerLabel: Serialize {
    /// The horizon it plans with under a scenario horizon.
    fn horizon_for(&self, scenario_horizon: usize) -> usize;
    /// Its name on the run's page: the `name` field it serialises, if any.
    fn label_name(&self) -> String {
        serde_json::to_value(self)
            .ok()
            .and_then(|v| v.get("name").and_then(|n| n.as_str()).map(String::from))
            .unwrap_or_default()
    }
}

impl PlannerLabel for SolverConfig {
    fn horizon_for(&self, scenario_horizon: usize) -> usize {
        SolverConfig::horizon_for(self, scenario_horizon)
    }
    fn label_name(&self) -> String {
        self.name.clone()
    }
}

/// `summary.json`.
#[derive(Debug, Serialize)]
pub struct Summary<'a, S: PlannerLabel = SolverConfig> {
    pub castaway_version: &'static str,
    /// The code fingerprint of the build ([`crate::fingerprint`]).
    pub code_hash: &'static str,
    pub scenario: &'a Scenario,
    pub solver: &'a S,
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
    "plans.csv",
    "summary.json",
    "index.html",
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
pub fn write_mission_replacing<S: PlannerLabel>(
    dir: &Path,
    out: &MissionOutput,
    solver: &S,
) -> Result<(), LockError> {
    write_mission_replacing_with_logs(dir, out, solver, None)
}

/// The folder and parent of a mission folder `dir` (an `--out` without a
/// file name, `.` say, is made absolute first).
fn mission_parent(dir: &Path) -> Result<(PathBuf, String, PathBuf), OutputError> {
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
    Ok((dir, name, parent))
}

/// Where the logs of a mission's external planners go while it flies
/// (`.NAME.logs-PID` beside the mission folder): they join the folder when
/// it is written ([`write_mission_replacing_with_logs`]).
///
/// # Errors
/// An `--out` that names no folder.
pub fn mission_log_staging(dir: &Path) -> Result<PathBuf, OutputError> {
    let (_, name, parent) = mission_parent(dir)?;
    Ok(parent.join(format!(".{name}.logs-{}", std::process::id())))
}

/// [`write_mission_replacing`], moving the `*.log` files of `logs` (the
/// external planners' stderr, [`mission_log_staging`]) into the new folder
/// before it replaces the old one; `logs` is removed.
///
/// # Errors
/// As [`write_mission_replacing`].
pub fn write_mission_replacing_with_logs<S: PlannerLabel>(
    dir: &Path,
    out: &MissionOutput,
    solver: &S,
    logs: Option<&Path>,
) -> Result<(), LockError> {
    let (dir, name, parent) = mission_parent(dir)?;
    fs::create_dir_all(&parent)
        .map_err(|e| OutputError::format(&dir, crate::files::explain_folder_error(&dir, &e)))?;
    let _lock = FolderLock::acquire(&parent.join(format!(".{name}.lock")), &dir)?;
    // Leftovers of a killed writer: its temporary folder goes; its moved-away
    // old folder comes back if no new one replaced it.
    let tmp_prefix = format!(".{name}.tmp-");
    let old_prefix = format!(".{name}.old-");
    if let Ok(entries) = fs::read_dir(&parent) {
        for entry in entries.flatten() {
            let entry_name = entry.file_name().to_string_lossy().into_owned();
            let path = entry.path();
            let stale_logs = entry_name.starts_with(&format!(".{name}.logs-"))
                && logs.is_none_or(|l| l.file_name() != Some(entry.file_name().as_os_str()));
            if entry_name.starts_with(&tmp_prefix) || stale_logs {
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
            let ours = MISSION_FILES.contains(&n.as_str())
                || n.ends_with(".svg")
                || n.ends_with(".log")
                || is_atomic_temp(&n);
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
    if let Some(logs) = logs {
        move_logs(logs, &tmp);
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

/// Moves the `*.log` files of `from` into `to` and removes `from` (best
/// effort: a log that cannot move stays behind, which never fails the run).
fn move_logs(from: &Path, to: &Path) {
    if let Ok(entries) = fs::read_dir(from) {
        for e in entries.flatten() {
            let n = e.file_name();
            if n.to_string_lossy().ends_with(".log") {
                let _ = fs::rename(e.path(), to.join(&n));
            }
        }
    }
    let _ = fs::remove_dir(from);
}

/// Writes every file of a recorded mission into `dir` (created if missing).
///
/// # Errors
/// I/O errors, naming the file.
pub fn write_mission<S: PlannerLabel>(
    dir: &Path,
    out: &MissionOutput,
    solver: &S,
) -> Result<(), OutputError> {
    crate::files::create_folder(dir)?;
    if let Some(log) = &out.log {
        write_rows(&dir.join("agents.csv"), &log.agents)?;
        write_rows(&dir.join("targets.csv"), &log.targets)?;
        write_rows(&dir.join("measurements.csv"), &log.measurements)?;
        write_rows(&dir.join("solves.csv"), &log.solves)?;
        write_rows(&dir.join("plans.csv"), &log.plans)?;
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
    write_atomic(&path, &json)?;
    if let Some(log) = &out.log {
        // Last: the page links the folder's data files and embeds its plots.
        let doc = page::run_document(
            dir,
            &out.scenario,
            &solver.label_name(),
            summary.seed,
            &out.metrics,
        );
        let extras = Extras {
            sections: vec![crate::report::replay::section(&out.scenario, log)],
        };
        write_index(&doc, dir, &extras)?;
    }
    Ok(())
}
