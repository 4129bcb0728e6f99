//! Writing a mission's files: `agents.csv`, `targets.csv`, `measurements.csv`,
//! `solves.csv`, `summary.json` and the SVG plots (see the README for columns).

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::metrics::MissionMetrics;
use crate::planners::SolverConfig;
use crate::scenario::Scenario;
use crate::sim::MissionOutput;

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
    let tmp: PathBuf = {
        let mut name = path
            .file_name()
            .map(|n| n.to_os_string())
            .unwrap_or_default();
        name.push(format!(".{}.tmp", std::process::id()));
        path.with_file_name(name)
    };
    let mut f = fs::File::create(&tmp).map_err(|e| OutputError::io(&tmp, e))?;
    f.write_all(bytes).map_err(|e| OutputError::io(&tmp, e))?;
    f.sync_all().map_err(|e| OutputError::io(&tmp, e))?;
    drop(f);
    fs::rename(&tmp, path).map_err(|e| OutputError::io(path, e))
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
        write_csv(&dir.join("agents.csv"), &log.agents)?;
        write_csv(&dir.join("targets.csv"), &log.targets)?;
        write_csv(&dir.join("measurements.csv"), &log.measurements)?;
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
