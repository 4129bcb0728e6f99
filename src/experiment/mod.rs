//! Experiments: many missions, resumable results, reports (REPORTING.md; MODEL.md §9–§10).
//!
//! - [`compare`]: `castaway compare`, scenarios × solvers × seeds, every solver
//!   on the same scenarios and seeds (common random numbers, paired ratios);
//! - [`sweep`]: `castaway sweep EXPERIMENT.toml`, one solver over a grid of
//!   castaway counts, fleet sizes and optional scenario fields (the paper's
//!   Monte Carlo study, MODEL.md §10), shardable over a cluster;
//! - [`merge`]: `castaway merge`, shard outputs into what one run writes;
//! - [`stats`]: bootstrap intervals, shifted geometric mean, profile ratios.
//!
//! ## Result files and the resumable cache
//! An output folder holds `manifest.json` (what was run: scenario text, solver
//! configuration, seeds, grid), `runs.csv` (one row per mission, only
//! deterministic figures), `timing.csv` (the wall-clock figures of the same
//! missions: solve-time distribution, deadline misses against `dt`, mission
//! wall time), for sweeps `separations.csv`, and `report.md` with its SVG plots
//! and `index.html`: one [`crate::report::document::Document`] built from the
//! rows and rendered twice, to markdown and to a self-contained page
//! ([`write_document`]; `merge` re-renders both from the merged rows).
//! Wall-clock figures are kept out of `runs.csv` so that `runs.csv` is
//! byte-identical however a run was split: interrupted and resumed, sharded
//! and merged, on 1 or many threads.
//!
//! Rows are appended and flushed as missions finish (file order = finish
//! order), so an interrupted run loses only the missions in flight. A rerun
//! in the same folder reads the files back, drops an incomplete last line and
//! any mission missing from one of the files, skips the missions present
//! (unless `--rerun`) and, when done, rewrites every file in canonical key
//! order atomically (temporary file + rename). Missions are deterministic
//! functions of (scenario, solver, seed), so the final bytes do not depend on
//! the order or the number of threads in which missions ran. The exception is
//! a solver with a wall-time limit that it actually hits: its plans then
//! depend on the machine.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use rayon::prelude::*;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::cells::{display_float, from_cells, header_of};
use crate::clock::CpuStopwatch;
use crate::error::Error;
use crate::files::{write_atomic, OutputError};
use crate::metrics::MissionMetrics;
use crate::planners::SolverConfig;
use crate::progress::LazyProgress;
use crate::report::document::{Document, Table};
use crate::scenario::{LoadedScenario, Scenario, ScenarioError};
use crate::sim::{run_mission, MissionOptions};
use crate::verdict::StatusCounts;

pub mod compare;
pub mod merge;
pub mod stats;
pub mod sweep;

/// Width of the separation histogram bins of `separations.csv` (m).
pub const SEPARATION_BIN_M: f64 = 0.1;
/// Separations at or beyond this distance (m) are counted in `overflow`.
pub const SEPARATION_MAX_M: f64 = 50.0;

/// A bad command-line value: exit code 2, naming the option.
pub fn arg_error(option: &str, message: impl Into<String>) -> Error {
    Error::Input(ScenarioError::invalid("command line", option, message))
}

/// Any other failure (I/O, a backend that cannot be built): exit code 1.
pub fn other(e: impl Into<anyhow::Error>) -> Error {
    Error::Runtime(e.into())
}

fn out_err(e: OutputError) -> Error {
    other(e)
}

/// A half-open range of seeds or seed indices, `A..B`, `A..=B` or `A`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SeedRange {
    pub start: u64,
    /// Exclusive end.
    pub end: u64,
}

impl SeedRange {
    /// Parses `A..B` (B excluded), `A..=B` or a single `A`.
    ///
    /// # Errors
    /// An input error naming `option` for anything else or an empty range.
    pub fn parse(text: &str, option: &str) -> Result<SeedRange, Error> {
        let num = |s: &str| {
            s.trim().parse::<u64>().map_err(|_| {
                arg_error(
                    option,
                    format!(
                        "`{text}`: `{s}` is not a non-negative integer (expected A..B, A..=B or A)"
                    ),
                )
            })
        };
        let (start, end) = if let Some((a, b)) = text.split_once("..=") {
            let b = num(b)?;
            (
                num(a)?,
                b.checked_add(1)
                    .ok_or_else(|| arg_error(option, "end too large"))?,
            )
        } else if let Some((a, b)) = text.split_once("..") {
            (num(a)?, num(b)?)
        } else {
            let a = num(text)?;
            (
                a,
                a.checked_add(1)
                    .ok_or_else(|| arg_error(option, "too large"))?,
            )
        };
        if start >= end {
            return Err(arg_error(
                option,
                format!("`{text}` is an empty range (A..B excludes B)"),
            ));
        }
        Ok(SeedRange { start, end })
    }

    pub fn len(&self) -> u64 {
        self.end - self.start
    }
    pub fn is_empty(&self) -> bool {
        self.end <= self.start
    }
    pub fn contains(&self, x: u64) -> bool {
        (self.start..self.end).contains(&x)
    }
}

/// `--shard I/N`: this process runs the missions whose index `r` in the full
/// canonical list has `r mod N == I − 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    /// # Errors
    /// An input error unless the text is `I/N` with `1 ≤ I ≤ N`.
    pub fn parse(text: &str) -> Result<Shard, Error> {
        let bad = || arg_error("--shard", format!("`{text}` is not I/N with 1 <= I <= N"));
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let i: u64 = i.trim().parse().map_err(|_| bad())?;
        let n: u64 = n.trim().parse().map_err(|_| bad())?;
        if n == 0 || i == 0 || i > n {
            return Err(bad());
        }
        Ok(Shard { index: i, count: n })
    }

    pub fn owns(&self, run_index: u64) -> bool {
        run_index % self.count == self.index - 1
    }
}

/// `--jobs` above this many threads per available core is capped: missions and
/// solves are CPU-bound, so more threads only add memory and scheduling cost
/// (100 000 threads hang the machine).
pub const MAX_JOBS_PER_CORE: usize = 4;

/// The thread-pool size: `--jobs`, else the available cores; a request above
/// [`MAX_JOBS_PER_CORE`] × cores is capped there, with a message on stderr.
///
/// # Errors
/// `--jobs 0`.
pub fn resolve_jobs(jobs: Option<usize>) -> Result<usize, Error> {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let cap = cores.saturating_mul(MAX_JOBS_PER_CORE);
    match jobs {
        Some(0) => Err(arg_error(
            "--jobs",
            format!(
                "0 is outside the allowed range 1..={cap} ({MAX_JOBS_PER_CORE} × {cores} cores)"
            ),
        )),
        Some(j) if j > cap => {
            eprintln!(
                "--jobs {j} is capped at {cap} ({MAX_JOBS_PER_CORE} × {cores} available cores)"
            );
            Ok(cap)
        }
        Some(j) => Ok(j),
        None => Ok(cores),
    }
}

/// The deterministic figures of one mission: the columns of `runs.csv` after
/// its key (and, in a comparison, after `castaways` and `agents`). New
/// columns are appended; a folder written with other columns is refused (or,
/// with `--rerun`, recomputed) by the header check of [`Store::load`].
/// `lost_final`, `lost_fraction` and `reacquisitions` are the track-loss
/// figures and `gospa`, `gospa_median` the mean and median GOSPA over steps
/// of [`crate::metrics`]; `statuses` counts the solves by verified status
/// ([`StatusCounts`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunFigures {
    pub steps: u64,
    #[serde(with = "display_float")]
    pub avg_trace: f64,
    #[serde(with = "display_float")]
    pub avg_trace_pos: f64,
    #[serde(with = "display_float")]
    pub rmse: f64,
    #[serde(with = "display_float")]
    pub nees: f64,
    #[serde(with = "display_float::opt")]
    pub min_separation: Option<f64>,
    pub separation_violations: u64,
    pub detections: u64,
    pub solves: u64,
    pub fallbacks: u64,
    #[serde(with = "crate::verdict::as_cell")]
    pub statuses: StatusCounts,
    #[serde(with = "display_float")]
    pub floor_ratio: f64,
    #[serde(with = "display_float")]
    pub median_trace: f64,
    pub lost_final: u64,
    #[serde(with = "display_float")]
    pub lost_fraction: f64,
    pub reacquisitions: u64,
    #[serde(with = "display_float")]
    pub gospa: f64,
    #[serde(with = "display_float")]
    pub gospa_median: f64,
}

/// The association figures of one mission with anonymous detections
/// (`detection.identity = "unknown"`; [`crate::metrics::AssociationMetrics`]):
/// columns of `runs.csv` after [`RunFigures`] only in folders whose
/// scenarios have anonymous detections (so other folders keep their
/// columns), empty for a mission with known identities.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunAssociation {
    pub identity_switches: Option<u64>,
    pub fragmentations: Option<u64>,
    pub false_track_steps: Option<u64>,
    #[serde(with = "display_float::opt")]
    pub wrong_association_share: Option<f64>,
    pub false_alarms: Option<u64>,
    pub jpda_fallbacks: Option<u64>,
    pub track_reinitiations: Option<u64>,
    pub lost_final_unlabelled: Option<u64>,
}

/// The data-association figures of a group of missions (a compare
/// scenario and solver, a sweep cell), as the reports print them.
#[derive(Debug, Clone)]
pub(crate) struct AssociationSummary {
    /// Mean identity switches per mission, 95 % percentile bootstrap.
    pub switches: stats::Ci,
    pub fragmentations: f64,
    pub wrong_share: f64,
    pub false_alarms: f64,
    /// Missions ending with a castaway lost by its own track (`lost_final > 0`).
    pub lost_by_label: usize,
    /// Missions ending with a castaway no confident track covers.
    pub lost_unlabelled: usize,
    pub missions: usize,
}

impl AssociationSummary {
    /// The summary of missions given as (`lost_final`, association columns);
    /// `None` when no mission has association figures (known identities).
    pub(crate) fn of(missions: &[(u64, Option<&RunAssociation>)], label: &str) -> Option<Self> {
        let a: Vec<&RunAssociation> = missions
            .iter()
            .filter_map(|(_, r)| *r)
            .filter(|r| r.identity_switches.is_some())
            .collect();
        if a.is_empty() {
            return None;
        }
        let of = |f: &dyn Fn(&RunAssociation) -> Option<f64>| -> Vec<f64> {
            a.iter()
                .filter_map(|r| f(r))
                .filter(|x| x.is_finite())
                .collect()
        };
        let count = |x: Option<u64>| x.map(|v| v as f64);
        Some(Self {
            switches: stats::mean_ci(&of(&|r| count(r.identity_switches)), label),
            fragmentations: stats::mean(&of(&|r| count(r.fragmentations))),
            wrong_share: stats::mean(&of(&|r| r.wrong_association_share)),
            false_alarms: stats::mean(&of(&|r| count(r.false_alarms))),
            lost_by_label: missions.iter().filter(|(lost, _)| *lost > 0).count(),
            lost_unlabelled: a
                .iter()
                .filter(|r| r.lost_final_unlabelled.is_some_and(|x| x > 0))
                .count(),
            missions: missions.len(),
        })
    }
}

/// Whether a scenario file's text sets `detection.identity = "unknown"`
/// (unparsable text: no; the run reports the error).
pub fn anonymous_scenario(text: &str) -> bool {
    text.parse::<toml::Table>().is_ok_and(|t| {
        t.get("detection")
            .and_then(|d| d.get("identity"))
            .and_then(|v| v.as_str())
            == Some("unknown")
    })
}

/// The size of a comparison's mission (`runs.csv` of `compare`, before [`RunFigures`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MissionSize {
    pub castaways: u64,
    pub agents: u64,
}

/// The file of wall-clock figures, which differ between runs of the same missions.
pub const TIMING_FILE: &str = "timing.csv";

/// The wall-clock figures of one mission (`timing.csv` after its key); times
/// in µs except `wall_s` and `cpu_s`. The `solve_*` columns are wall times,
/// `solve_cpu_*` thread CPU times ([`crate::clock`]; empty where the platform
/// has none), `deadline_misses` counts solves whose wall time exceeded `dt`,
/// and `wall_s` / `cpu_s` are the whole mission's wall and thread CPU time
/// (their sums over a run's missions against its elapsed time give the
/// parallel speed-up, `scripts/measure-parallel.sh`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunTiming {
    #[serde(with = "display_float")]
    pub solve_min_us: f64,
    #[serde(with = "display_float")]
    pub solve_median_us: f64,
    #[serde(with = "display_float")]
    pub solve_p95_us: f64,
    #[serde(with = "display_float")]
    pub solve_p99_us: f64,
    #[serde(with = "display_float")]
    pub solve_max_us: f64,
    #[serde(with = "display_float")]
    pub solve_mean_us: f64,
    #[serde(with = "display_float::opt")]
    pub solve_cpu_median_us: Option<f64>,
    #[serde(with = "display_float::opt")]
    pub solve_cpu_p99_us: Option<f64>,
    /// External planners: the median of the protocol's share of a solve's
    /// wall time (`pipe_us`; empty for compiled planners and in files made
    /// before the column).
    #[serde(default, with = "display_float::opt")]
    pub solve_pipe_median_us: Option<f64>,
    pub deadline_misses: u64,
    #[serde(with = "display_float")]
    pub wall_s: f64,
    #[serde(with = "display_float::opt")]
    pub cpu_s: Option<f64>,
}

/// The per-step minimum separations of one mission (`separations.csv` after
/// its key): those counted, those at or beyond [`SEPARATION_MAX_M`], and the
/// sparse histogram `bin:count …` with bin `b` = `[b·0.1, (b+1)·0.1)` m.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunSeparations {
    pub counted: u64,
    pub overflow: u64,
    pub bins: SeparationBins,
}

/// The histogram cell of [`RunSeparations`]: `(bin, count)` in bin order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SeparationBins(pub Vec<(usize, u64)>);

impl std::fmt::Display for SeparationBins {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, (b, c)) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(" ")?;
            }
            write!(f, "{b}:{c}")?;
        }
        Ok(())
    }
}

impl std::str::FromStr for SeparationBins {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        text.split_whitespace()
            .map(|p| {
                let bad = || format!("`{p}` is not `bin:count`");
                let (b, c) = p.split_once(':').ok_or_else(bad)?;
                Ok((b.parse().map_err(|_| bad())?, c.parse().map_err(|_| bad())?))
            })
            .collect::<Result<Vec<_>, String>>()
            .map(SeparationBins)
    }
}

impl Serialize for SeparationBins {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for SeparationBins {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// One finished mission.
#[derive(Debug, Clone)]
pub struct MissionRun {
    pub metrics: MissionMetrics,
    pub wall_s: f64,
    /// Thread CPU time of the mission (s; `None` without a thread clock).
    pub cpu_s: Option<f64>,
    /// The scenario's `planning.collision_distance` (m).
    pub collision_distance: f64,
    pub castaways: usize,
    pub agents: usize,
}

impl MissionRun {
    /// Steps whose minimum inter-agent separation is below the collision distance.
    pub fn separation_violations(&self) -> usize {
        self.metrics
            .separation_per_step
            .iter()
            .filter(|&&d| d < self.collision_distance)
            .count()
    }

    /// The row of `runs.csv`.
    pub fn figures(&self) -> RunFigures {
        let m = &self.metrics;
        RunFigures {
            steps: m.steps as u64,
            avg_trace: m.avg_trace,
            avg_trace_pos: m.avg_trace_pos,
            rmse: m.rmse,
            nees: m.nees_pos,
            min_separation: m.min_separation,
            separation_violations: self.separation_violations() as u64,
            detections: m.detections as u64,
            solves: m.solves as u64,
            fallbacks: m.fallbacks as u64,
            statuses: m.status_counts.clone(),
            floor_ratio: m.floor_ratio,
            median_trace: m.median_trace,
            lost_final: m.lost_final as u64,
            lost_fraction: m.lost_fraction,
            reacquisitions: m.reacquisitions as u64,
            gospa: m.gospa,
            gospa_median: m.gospa_median,
        }
    }

    /// The association columns of `runs.csv` ([`RunAssociation`]).
    pub fn association(&self) -> RunAssociation {
        match &self.metrics.association {
            None => RunAssociation::default(),
            Some(a) => RunAssociation {
                identity_switches: Some(a.identity_switches),
                fragmentations: Some(a.fragmentations),
                false_track_steps: Some(a.false_track_steps),
                wrong_association_share: Some(a.wrong_association_share),
                false_alarms: Some(a.false_alarms),
                jpda_fallbacks: Some(a.jpda_fallbacks),
                track_reinitiations: Some(a.track_reinitiations),
                lost_final_unlabelled: Some(a.lost_final_unlabelled),
            },
        }
    }

    /// The mission's size (`runs.csv` of a comparison).
    pub fn size(&self) -> MissionSize {
        MissionSize {
            castaways: self.castaways as u64,
            agents: self.agents as u64,
        }
    }

    /// The row of `timing.csv`.
    pub fn timing(&self) -> RunTiming {
        let t = &self.metrics.solve_time_us;
        let c = &self.metrics.solve_cpu_us;
        RunTiming {
            solve_min_us: t.min,
            solve_median_us: t.median,
            solve_p95_us: t.p95,
            solve_p99_us: t.p99,
            solve_max_us: t.max,
            solve_mean_us: t.mean,
            solve_cpu_median_us: Some(c.median).filter(|_| c.count > 0),
            solve_cpu_p99_us: Some(c.p99).filter(|_| c.count > 0),
            solve_pipe_median_us: Some(self.metrics.solve_pipe_us.median)
                .filter(|_| !self.metrics.solve_pipe_us.is_empty()),
            deadline_misses: self.metrics.deadline_misses as u64,
            wall_s: self.wall_s,
            cpu_s: self.cpu_s,
        }
    }

    /// The row of `separations.csv`.
    pub fn separations(&self) -> RunSeparations {
        let mut bins: BTreeMap<usize, u64> = BTreeMap::new();
        let mut overflow = 0u64;
        let seps = &self.metrics.separation_per_step;
        for &d in seps {
            if d >= SEPARATION_MAX_M || d.is_nan() {
                overflow += 1;
            } else {
                let b = (d.max(0.0) / SEPARATION_BIN_M).floor() as usize;
                *bins.entry(b).or_insert(0) += 1;
            }
        }
        RunSeparations {
            counted: seps.len() as u64,
            overflow,
            bins: SeparationBins(bins.into_iter().collect()),
        }
    }
}

/// The cells of a mission's row: its key cells, then each typed part's.
///
/// # Errors
/// A part the CSV serialiser refuses (never for the types here).
pub fn row_cells(key: &[String], parts: &[&dyn ErasedRow]) -> Result<Vec<String>, Error> {
    let mut cells = key.to_vec();
    for p in parts {
        cells.extend(p.cells().map_err(other)?);
    }
    Ok(cells)
}

/// A typed row part whose cells [`row_cells`] joins.
pub trait ErasedRow {
    /// # Errors
    /// See [`crate::cells::to_cells`].
    fn cells(&self) -> Result<Vec<String>, crate::cells::CellError>;
}

impl<T: Serialize> ErasedRow for T {
    fn cells(&self) -> Result<Vec<String>, crate::cells::CellError> {
        crate::cells::to_cells(self)
    }
}

/// The column names of the typed row `T`.
pub fn columns<T: Serialize + Default>() -> Vec<String> {
    header_of::<T>()
}

/// A scenario file read once, loaded many times with different overrides.
#[derive(Debug, Clone)]
pub struct BaseScenario {
    /// The file as named in messages.
    pub file: String,
    pub text: String,
    /// Folder against which the scenario's relative paths resolve.
    pub dir: PathBuf,
    /// File stem, the default scenario name.
    pub stem: String,
}

impl BaseScenario {
    /// # Errors
    /// An unreadable file.
    pub fn read(path: &Path) -> Result<BaseScenario, ScenarioError> {
        let file = path.display().to_string();
        let text = fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            file: file.clone(),
            source,
        })?;
        Ok(BaseScenario {
            file,
            text,
            dir: path
                .parent()
                .unwrap_or_else(|| Path::new("."))
                .to_path_buf(),
            stem: path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
        })
    }

    /// The scenario with overrides applied, validated but not resolved.
    ///
    /// # Errors
    /// Parse errors and invalid values, naming the scenario file and field.
    pub fn unresolved(
        &self,
        overrides: &[(String, toml::Value)],
    ) -> Result<Scenario, ScenarioError> {
        let mut s = Scenario::from_toml_with_overrides(&self.text, &self.file, overrides)?;
        if s.name.is_empty() {
            s.name = self.stem.clone();
        }
        s.validate(&self.file)?;
        Ok(s)
    }

    /// Like [`Scenario::load_with_overrides`] on the text read once.
    ///
    /// # Errors
    /// As [`Scenario::load_with_overrides`].
    pub fn load(
        &self,
        overrides: &[(String, toml::Value)],
    ) -> Result<LoadedScenario, ScenarioError> {
        self.unresolved(overrides)?.prepare(&self.file, &self.dir)
    }

    /// Runs one mission (`record: false`).
    ///
    /// # Errors
    /// Input errors of the overridden scenario; a backend that cannot be built.
    pub fn run(
        &self,
        overrides: &[(String, toml::Value)],
        solver: &SolverConfig,
    ) -> Result<MissionRun, Error> {
        self.run_in(overrides, solver, &crate::planners::PlannerEnv::default())
    }

    /// [`BaseScenario::run`] with the planners built in the run's `env`
    /// (external planners: its log folder and the pool whose children serve
    /// every mission).
    ///
    /// # Errors
    /// As [`BaseScenario::run`].
    pub fn run_in(
        &self,
        overrides: &[(String, toml::Value)],
        solver: &SolverConfig,
        env: &crate::planners::PlannerEnv,
    ) -> Result<MissionRun, Error> {
        let loaded = self.load(overrides)?;
        let start = Instant::now();
        let cpu = CpuStopwatch::start();
        let out = run_mission(
            &loaded,
            solver,
            MissionOptions {
                record: false,
                planners: env.clone(),
                ..Default::default()
            },
        )
        .map_err(other)?;
        Ok(MissionRun {
            metrics: out.metrics,
            wall_s: start.elapsed().as_secs_f64(),
            cpu_s: cpu.elapsed().map(|c| c.as_secs_f64()),
            collision_distance: out.scenario.planning.collision_distance,
            castaways: out.scenario.castaways.positions.len(),
            agents: out.scenario.fleet.count as usize,
        })
    }
}

/// A TOML integer value; callers keep `x ≤ i64::MAX` (seeds are masked,
/// counts and steps are bounded), larger values saturate.
pub fn int_value(x: u64) -> toml::Value {
    toml::Value::Integer(i64::try_from(x).unwrap_or(i64::MAX))
}

/// One component of a row key; keys sort component-wise.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum KeyPart {
    N(u64),
    S(String),
}

pub type RowKey = Vec<KeyPart>;

/// One CSV file of a [`Store`]: its name and header.
#[derive(Debug, Clone)]
pub struct FileSpec {
    pub name: &'static str,
    pub header: Vec<String>,
}

impl FileSpec {
    pub fn new(name: &'static str, columns: impl IntoIterator<Item = String>) -> FileSpec {
        FileSpec {
            name,
            header: columns.into_iter().collect(),
        }
    }
}

/// Maps the key columns of a row (its first `key_len` cells) to its sort key,
/// or `None` for a row that does not belong to the experiment.
pub type KeyFn<'a> = dyn Fn(&[String]) -> Option<RowKey> + 'a;

/// The result files of an output folder: rows keyed by mission, appended as
/// missions finish, rewritten in canonical order at the end.
pub struct Store {
    dir: PathBuf,
    specs: Vec<FileSpec>,
    key_len: usize,
    rows: Vec<BTreeMap<RowKey, Vec<String>>>,
    appenders: Vec<Option<File>>,
}

/// What [`Store::load`] found.
#[derive(Debug, Clone, Copy, Default)]
pub struct LoadReport {
    /// Complete missions read back.
    pub kept: usize,
    /// Rows dropped: incomplete, outside the experiment, or missing from a sibling file.
    pub dropped: usize,
}

fn csv_line(fields: &[String]) -> Result<Vec<u8>, Error> {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    w.write_record(fields).map_err(other)?;
    w.into_inner().map_err(|e| other(anyhow::anyhow!("{e}")))
}

/// Rows read back from a CSV file and the number of lines dropped.
type ReadRows = (Vec<Vec<String>>, usize);

/// The header of a CSV file: its first complete line, `None` if the file is
/// missing or has no complete line.
fn read_header(path: &Path) -> Result<Option<Vec<String>>, Error> {
    let bytes = match fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(other(OutputError::io(path, e))),
    };
    let Some(end) = bytes.iter().position(|&b| b == b'\n') else {
        return Ok(None);
    };
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(&bytes[..=end]);
    match r.records().next() {
        Some(Ok(h)) => Ok(Some(h.iter().map(str::to_string).collect())),
        Some(Err(e)) => Err(other(anyhow::anyhow!("{}: {e}", path.display()))),
        None => Ok(None),
    }
}

/// Reads the rows of a CSV file written by a [`Store`], dropping an
/// unterminated last line and rows of the wrong length. `None` if the file is missing.
fn read_csv_rows(path: &Path, header: &[String]) -> Result<Option<ReadRows>, Error> {
    let bytes = match fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(other(OutputError::io(path, e))),
    };
    let mut dropped = 0;
    let complete = match bytes.iter().rposition(|&b| b == b'\n') {
        Some(p) => {
            if p + 1 < bytes.len() {
                dropped += 1;
            }
            &bytes[..=p]
        }
        None => {
            if !bytes.is_empty() {
                dropped += 1;
            }
            &bytes[..0]
        }
    };
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(complete);
    let mut records = r.records();
    match records.next() {
        None => return Ok(Some((Vec::new(), dropped))),
        Some(Ok(h)) => {
            if h.iter().ne(header.iter().map(|s| s.as_str())) {
                return Err(Error::Input(ScenarioError::invalid(
                    &path.display().to_string(),
                    "header",
                    format!(
                        "columns `{}` differ from this experiment's `{}` (another experiment, or an older version of castaway): use another --out, or --rerun to discard the folder's results and recompute them",
                        h.iter().collect::<Vec<_>>().join(","),
                        header.join(",")
                    ),
                )));
            }
        }
        Some(Err(e)) => return Err(other(anyhow::anyhow!("{}: {e}", path.display()))),
    }
    let mut rows = Vec::new();
    for rec in records {
        match rec {
            Ok(rec) if rec.len() == header.len() => {
                rows.push(rec.iter().map(str::to_string).collect())
            }
            _ => dropped += 1,
        }
    }
    Ok(Some((rows, dropped)))
}

impl Store {
    /// The files of `dir` among `specs` whose header differs from the
    /// spec's (another experiment's, or an older castaway's with other
    /// columns), which [`Store::load`] refuses. Missing files and files
    /// without a complete first line are not stale.
    ///
    /// # Errors
    /// Unreadable files.
    pub fn stale_files(dir: &Path, specs: &[FileSpec]) -> Result<Vec<&'static str>, Error> {
        let mut stale = Vec::new();
        for spec in specs {
            if read_header(&dir.join(spec.name))?.is_some_and(|h| h != spec.header) {
                stale.push(spec.name);
            }
        }
        Ok(stale)
    }

    /// Reads the files of `dir` back. A mission counts as present only if it
    /// has a row in every file; later rows of a key replace earlier ones.
    /// With `fresh`, existing files are ignored (they are overwritten by [`Store::begin`]).
    ///
    /// # Errors
    /// Unreadable files; a header that differs from `specs` (input error).
    pub fn load(
        dir: &Path,
        specs: Vec<FileSpec>,
        key_len: usize,
        key_fn: &KeyFn,
        fresh: bool,
    ) -> Result<(Store, LoadReport), Error> {
        let mut report = LoadReport::default();
        let mut rows: Vec<BTreeMap<RowKey, Vec<String>>> = vec![BTreeMap::new(); specs.len()];
        if !fresh {
            for (f, spec) in specs.iter().enumerate() {
                let path = dir.join(spec.name);
                if let Some((list, dropped)) = read_csv_rows(&path, &spec.header)? {
                    report.dropped += dropped;
                    for row in list {
                        match key_fn(&row[..key_len.min(row.len())]) {
                            Some(k) => {
                                if rows[f].insert(k, row).is_some() {
                                    report.dropped += 1;
                                }
                            }
                            None => report.dropped += 1,
                        }
                    }
                }
            }
            // Keep only keys present in every file.
            let common: BTreeSet<RowKey> = match rows.first() {
                Some(first) => first
                    .keys()
                    .filter(|k| rows.iter().all(|m| m.contains_key(*k)))
                    .cloned()
                    .collect(),
                None => BTreeSet::new(),
            };
            for m in rows.iter_mut() {
                let before = m.len();
                m.retain(|k, _| common.contains(k));
                report.dropped += before - m.len();
            }
            report.kept = common.len();
        }
        Ok((
            Store {
                dir: dir.to_path_buf(),
                appenders: (0..specs.len()).map(|_| None).collect(),
                specs,
                key_len,
                rows,
            },
            report,
        ))
    }

    /// Whether the mission `key` is present.
    pub fn contains(&self, key: &RowKey) -> bool {
        self.rows.first().is_some_and(|m| m.contains_key(key))
    }

    /// Forgets a mission (`--rerun`).
    pub fn forget(&mut self, key: &RowKey) {
        for m in self.rows.iter_mut() {
            m.remove(key);
        }
    }

    /// Number of missions held.
    pub fn len(&self) -> usize {
        self.rows.first().map_or(0, |m| m.len())
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Adds a mission's rows from another store (merge). The same key with
    /// different bytes in a deterministic file is an error; the wall-clock
    /// figures of `timing.csv` differ between any two runs, so for a mission
    /// present in both inputs the first input's timing row is kept.
    ///
    /// # Errors
    /// Conflicting rows.
    pub fn insert_checked(&mut self, key: RowKey, records: Vec<Vec<String>>) -> Result<(), Error> {
        if self.contains(&key) {
            let same = self
                .rows
                .iter()
                .zip(&records)
                .zip(&self.specs)
                .filter(|(_, spec)| spec.name != TIMING_FILE)
                .all(|((m, r), _)| m.get(&key) == Some(r));
            if !same {
                return Err(other(anyhow::anyhow!(
                    "two inputs hold different results for the mission {}",
                    records
                        .first()
                        .map(|r| r[..self.key_len.min(r.len())].join(","))
                        .unwrap_or_default()
                )));
            }
            return Ok(());
        }
        for (m, r) in self.rows.iter_mut().zip(records) {
            m.insert(key.clone(), r);
        }
        Ok(())
    }

    /// Every mission's rows, one per file, in canonical order.
    pub fn missions(&self) -> Vec<(RowKey, Vec<Vec<String>>)> {
        let Some(first) = self.rows.first() else {
            return Vec::new();
        };
        first
            .keys()
            .map(|k| (k.clone(), self.rows.iter().map(|m| m[k].clone()).collect()))
            .collect()
    }

    /// Every mission's row of file `name` as a `T` (by column name), by key.
    ///
    /// # Errors
    /// A file the store does not hold, a column `T` needs that the file lacks,
    /// or a cell that does not parse (naming the file, the mission and the column).
    pub fn read<T: DeserializeOwned>(&self, name: &str) -> Result<BTreeMap<RowKey, T>, Error> {
        let f = self
            .specs
            .iter()
            .position(|s| s.name == name)
            .ok_or_else(|| other(anyhow::anyhow!("internal: no file {name} in this store")))?;
        let header = &self.specs[f].header;
        self.rows[f]
            .iter()
            .map(|(k, row)| {
                from_cells(header, row)
                    .map(|t| (k.clone(), t))
                    .map_err(|e| {
                        other(anyhow::anyhow!(
                            "{}: mission {}: {e}",
                            self.dir.join(name).display(),
                            row[..self.key_len.min(row.len())].join(",")
                        ))
                    })
            })
            .collect()
    }

    fn canonical_bytes(&self, f: usize) -> Result<Vec<u8>, Error> {
        let mut bytes = csv_line(&self.specs[f].header)?;
        for row in self.rows[f].values() {
            bytes.extend(csv_line(row)?);
        }
        Ok(bytes)
    }

    /// Writes every file in canonical order (atomically), closing appenders.
    ///
    /// # Errors
    /// I/O errors.
    pub fn write_canonical(&mut self) -> Result<(), Error> {
        for a in self.appenders.iter_mut() {
            *a = None;
        }
        crate::files::create_folder(&self.dir).map_err(other)?;
        for f in 0..self.specs.len() {
            let bytes = self.canonical_bytes(f)?;
            write_atomic(&self.dir.join(self.specs[f].name), &bytes).map_err(out_err)?;
        }
        Ok(())
    }

    /// Rewrites the files with the rows kept (dropping incomplete lines) and
    /// opens them for appending.
    ///
    /// # Errors
    /// I/O errors.
    pub fn begin(&mut self) -> Result<(), Error> {
        self.write_canonical()?;
        for f in 0..self.specs.len() {
            let path = self.dir.join(self.specs[f].name);
            let file = OpenOptions::new()
                .append(true)
                .open(&path)
                .map_err(|e| other(OutputError::io(&path, e)))?;
            self.appenders[f] = Some(file);
        }
        Ok(())
    }

    /// Appends one mission: one record per file, in file order (put `runs.csv`
    /// last so that its row means the mission is complete), each flushed.
    ///
    /// # Errors
    /// I/O errors; a record count that does not match the files.
    pub fn append(&mut self, key: RowKey, records: Vec<Vec<String>>) -> Result<(), Error> {
        if records.len() != self.specs.len() {
            return Err(other(anyhow::anyhow!("internal: record count mismatch")));
        }
        for (f, rec) in records.iter().enumerate() {
            if let Some(file) = self.appenders[f].as_mut() {
                let path = self.dir.join(self.specs[f].name);
                let line = csv_line(rec)?;
                file.write_all(&line)
                    .and_then(|_| file.flush())
                    .map_err(|e| other(OutputError::io(&path, e)))?;
            }
        }
        for (m, r) in self.rows.iter_mut().zip(records) {
            m.insert(key.clone(), r);
        }
        Ok(())
    }
}

/// Writes a JSON manifest atomically.
///
/// # Errors
/// I/O and serialisation errors.
pub fn write_manifest<T: Serialize>(dir: &Path, manifest: &T) -> Result<(), Error> {
    crate::files::create_folder(dir).map_err(other)?;
    let path = dir.join("manifest.json");
    let mut bytes = serde_json::to_vec_pretty(manifest).map_err(other)?;
    bytes.push(b'\n');
    write_atomic(&path, &bytes).map_err(out_err)
}

/// Reads `dir/manifest.json`; `None` if missing.
///
/// # Errors
/// Unreadable or malformed manifests (input error naming the file).
pub fn read_manifest<T: DeserializeOwned>(dir: &Path) -> Result<Option<T>, Error> {
    let path = dir.join("manifest.json");
    let text = match fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(other(OutputError::io(&path, e))),
    };
    serde_json::from_str(&text).map(Some).map_err(|e| {
        Error::Input(ScenarioError::Parse {
            file: path.display().to_string(),
            message: e.to_string(),
        })
    })
}

/// Runs `work` on every task in a rayon pool of `jobs` threads, handing each
/// result to `sink` on the calling thread as it arrives (with a progress bar
/// on a terminal). The first error stops new tasks from starting; results
/// already finished still reach `sink`.
///
/// # Errors
/// The first error of `work` or `sink`; a pool that cannot be built.
pub fn run_parallel<T, R, F, S>(
    tasks: &[T],
    jobs: usize,
    label: &str,
    work: F,
    mut sink: S,
) -> Result<(), Error>
where
    T: Sync,
    R: Send,
    F: Fn(&T) -> Result<R, Error> + Sync,
    S: FnMut(&T, R) -> Result<(), Error>,
{
    if tasks.is_empty() {
        return Ok(());
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(other)?;
    let cancel = AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel::<(usize, Result<R, Error>)>();
    let mut first_err: Option<Error> = None;
    let mut progress = LazyProgress::new(tasks.len() as u64, label);
    std::thread::scope(|s| {
        let cancel = &cancel;
        let work = &work;
        s.spawn(move || {
            pool.install(|| {
                // One task per rayon job: rayon otherwise runs a contiguous
                // share of the tasks as one unstealable piece, so a share full of
                // long missions (a ten-drone scenario of a compare) kept one
                // thread busy while the other idled (compare on 2 jobs: 1.53×).
                tasks
                    .par_iter()
                    .with_max_len(1)
                    .enumerate()
                    .for_each_with(tx, |tx, (i, t)| {
                        if cancel.load(Ordering::Relaxed) {
                            return;
                        }
                        let r = work(t);
                        // The receiver lives until every sender is gone.
                        let _ = tx.send((i, r));
                    })
            })
        });
        let mut done = 0u64;
        for (i, r) in rx {
            if let Err(e) = r.and_then(|r| sink(&tasks[i], r)) {
                cancel.store(true, Ordering::Relaxed);
                first_err.get_or_insert(e);
            }
            done += 1;
            progress.set(done);
        }
    });
    progress.finish();
    match first_err {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// The `seeds.master` that seed index `index` of `castaway compare` flies on
/// a scenario whose own `seeds.master` is `own`: index 0 is the scenario's
/// own seed, index i ≥ 1 is `derive_seed(own, "i={i}") & (2^63 − 1)`. Every
/// solver flies the same seed on one scenario and index (common random
/// numbers), and two scenarios that differ only in their own seed fly
/// different missions at every index ([`crate::rng::derive_seed`] is a
/// bijection of the master for a fixed label, up to the mask).
pub fn indexed_seed(own: u64, index: u64) -> u64 {
    if index == 0 {
        own
    } else {
        crate::rng::derive_seed(own, &format!("i={index}")) & (i64::MAX as u64)
    }
}

/// The master seed of a comparison's mission (`runs.csv` of `compare`, after its key).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MissionSeed {
    pub master_seed: u64,
}

/// The environment column of a `timing.csv` row ([`crate::environment`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EnvCell {
    pub env: String,
}

/// Row counts by environment of a store's `timing.csv`.
///
/// # Errors
/// As [`Store::read`].
pub fn env_counts(store: &Store) -> Result<BTreeMap<String, usize>, Error> {
    let cells: BTreeMap<RowKey, EnvCell> = store.read(TIMING_FILE)?;
    Ok(crate::environment::count(
        cells.values().map(|c| c.env.as_str()),
    ))
}

/// The `## Environment` section of a folder's report: every environment its
/// rows came from (`environments.json`), never the renderer's.
///
/// # Errors
/// A malformed `environments.json` (input error naming it); as [`Store::read`].
pub fn environment_section(dir: &Path, store: &Store) -> Result<Document, Error> {
    let envs = crate::environment::Environments::read(dir).map_err(|m| {
        Error::Input(ScenarioError::Parse {
            file: dir
                .join(crate::environment::ENVIRONMENTS_FILE)
                .display()
                .to_string(),
            message: m,
        })
    })?;
    let t = envs.table(&env_counts(store)?, "missions");
    let mut table = Table::new(t.header);
    for r in t.rows {
        table.row(r);
    }
    let mut doc = Document::new();
    doc.heading(2, "Environment")
        .paragraph(t.intro)
        .table(table);
    Ok(doc)
}

/// Writes a report twice, in `out`: `report.md` ([`Document::markdown`]) and
/// `index.html` ([`crate::report::html::write_index`], after `report.md` so
/// that the page links it).
///
/// # Errors
/// I/O errors.
pub fn write_document(out: &Path, doc: &Document) -> Result<(), Error> {
    write_atomic(&out.join("report.md"), doc.markdown().as_bytes()).map_err(other)?;
    crate::report::html::write_index(doc, out, &crate::report::html::Extras::default())
        .map_err(other)
}

/// Drops from `dir/environments.json` the environments no row of `store`
/// names (rows recomputed by `--rerun`); called only after rows were written.
///
/// # Errors
/// As [`register_environment`].
pub fn prune_environments(dir: &Path, store: &Store) -> Result<(), Error> {
    let envs =
        crate::environment::Environments::read(dir).map_err(|m| other(anyhow::anyhow!("{m}")))?;
    let used = env_counts(store)?;
    envs.restricted(used.keys().map(String::as_str))
        .write(dir)
        .map_err(out_err)
}

/// Records in `dir/environments.json` that `current` wrote rows there
/// (called only by an invocation that ran at least one mission).
///
/// # Errors
/// As [`environment_section`]; I/O errors.
pub fn register_environment(
    dir: &Path,
    current: &crate::environment::Current,
) -> Result<(), Error> {
    let mut envs =
        crate::environment::Environments::read(dir).map_err(|m| other(anyhow::anyhow!("{m}")))?;
    envs.register(current);
    envs.write(dir).map_err(out_err)
}

/// Number formats of the tables (shared with the claims, [`crate::report`]).
pub use crate::report::claims::fmt_ci;
pub use crate::report::markdown::sig;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_ranges() {
        assert_eq!(
            SeedRange::parse("3..7", "--seeds").unwrap(),
            SeedRange { start: 3, end: 7 }
        );
        assert_eq!(SeedRange::parse("3..=7", "--seeds").unwrap().end, 8);
        assert_eq!(SeedRange::parse("5", "--seeds").unwrap().len(), 1);
        assert!(SeedRange::parse("7..3", "--seeds").is_err());
        assert!(SeedRange::parse("3..3", "--seeds").is_err());
        assert!(SeedRange::parse("a..3", "--seeds").is_err());
        assert!(SeedRange::parse("-1..3", "--seeds").is_err());
    }

    #[test]
    fn shards_partition_the_runs() {
        let shards: Vec<Shard> = (1..=3)
            .map(|i| Shard::parse(&format!("{i}/3")).unwrap())
            .collect();
        for r in 0..20u64 {
            assert_eq!(shards.iter().filter(|s| s.owns(r)).count(), 1);
        }
        assert!(Shard::parse("0/3").is_err());
        assert!(Shard::parse("4/3").is_err());
        assert!(Shard::parse("1/0").is_err());
        assert!(Shard::parse("x").is_err());
    }

    #[test]
    fn separation_histogram_bins() {
        let m = MissionMetrics {
            separation_per_step: vec![2.55, 2.45, 2.55, 60.0],
            ..Default::default()
        };
        let run = MissionRun {
            metrics: m,
            wall_s: 0.0,
            cpu_s: None,
            collision_distance: 2.5,
            castaways: 3,
            agents: 2,
        };
        assert_eq!(run.separation_violations(), 1);
        let f = crate::cells::to_cells(&run.separations()).unwrap();
        assert_eq!(f, vec!["4", "1", "24:1 25:2"]);
        let back: RunSeparations = from_cells(&columns::<RunSeparations>(), &f).unwrap();
        assert_eq!(back.bins.0, vec![(24, 1), (25, 2)]);
        assert!("24:1 x".parse::<SeparationBins>().is_err());
    }

    #[test]
    fn quality_fields_match_the_columns() {
        let run = MissionRun {
            metrics: MissionMetrics {
                lost_final: 2,
                lost_final_targets: vec![0, 4],
                lost_fraction: 0.25,
                reacquisitions: 3,
                gospa: 1.5,
                gospa_median: 0.5,
                median_trace: 0.75,
                ..Default::default()
            },
            wall_s: 0.0,
            cpu_s: None,
            collision_distance: 2.5,
            castaways: 5,
            agents: 2,
        };
        let f = crate::cells::to_cells(&run.figures()).unwrap();
        let cols = columns::<RunFigures>();
        assert_eq!(f.len(), cols.len());
        let get = |name: &str| &f[cols.iter().position(|c| *c == name).unwrap()];
        assert_eq!(get("median_trace"), "0.75");
        assert_eq!(get("lost_final"), "2");
        assert_eq!(get("lost_fraction"), "0.25");
        assert_eq!(get("reacquisitions"), "3");
        assert_eq!(get("gospa"), "1.5");
        assert_eq!(get("gospa_median"), "0.5");
        // Appended: the columns of earlier versions keep their places.
        assert_eq!(cols[..12].last().map(String::as_str), Some("floor_ratio"));
        let back: RunFigures = from_cells(&cols, &f).unwrap();
        assert_eq!(back, run.figures());
    }

    #[test]
    fn an_older_header_is_refused_not_misread() {
        let dir = tempfile::tempdir().unwrap();
        let cols = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let specs = || vec![FileSpec::new("runs.csv", cols(&["k", "v", "new"]))];
        let key = |r: &[String]| r[0].parse().ok().map(|n| vec![KeyPart::N(n)]);
        // An older version wrote two columns: its header is a prefix of the new one.
        fs::write(dir.path().join("runs.csv"), "k,v\n1,x\n2,y\n").unwrap();
        assert_eq!(
            Store::stale_files(dir.path(), &specs()).unwrap(),
            vec!["runs.csv"]
        );
        let err = Store::load(dir.path(), specs(), 1, &key, false)
            .err()
            .expect("an older header is refused");
        assert!(matches!(err, Error::Input(_)));
        assert!(err.to_string().contains("--rerun"), "{err}");
        // Fresh (--rerun): the old rows are ignored, then overwritten.
        let (mut store, report) = Store::load(dir.path(), specs(), 1, &key, true).unwrap();
        assert_eq!((report.kept, store.len()), (0, 0));
        store.begin().unwrap();
        assert_eq!(
            fs::read_to_string(dir.path().join("runs.csv")).unwrap(),
            "k,v,new\n"
        );
        assert!(Store::stale_files(dir.path(), &specs()).unwrap().is_empty());
        // A missing file or a header line not yet complete is not stale.
        fs::write(dir.path().join("runs.csv"), "k,v").unwrap();
        assert!(Store::stale_files(dir.path(), &specs()).unwrap().is_empty());
        fs::remove_file(dir.path().join("runs.csv")).unwrap();
        assert!(Store::stale_files(dir.path(), &specs()).unwrap().is_empty());
    }

    #[test]
    fn store_drops_partial_lines_and_orphans() {
        let dir = tempfile::tempdir().unwrap();
        let specs = || {
            vec![
                FileSpec::new("a.csv", ["k".to_string(), "v".to_string()]),
                FileSpec::new("b.csv", ["k".to_string(), "w".to_string()]),
            ]
        };
        let key = |r: &[String]| r[0].parse().ok().map(|n| vec![KeyPart::N(n)]);
        fs::write(dir.path().join("a.csv"), "k,v\n2,x\n1,y\n3,z\n4,partial").unwrap();
        fs::write(dir.path().join("b.csv"), "k,w\n1,p\n2,q\n").unwrap();
        let (mut store, report) = Store::load(dir.path(), specs(), 1, &key, false).unwrap();
        assert_eq!(report.kept, 2);
        assert_eq!(report.dropped, 2); // the partial line and key 3 (no b row)
        assert!(store.contains(&vec![KeyPart::N(1)]));
        assert!(!store.contains(&vec![KeyPart::N(3)]));
        store.begin().unwrap();
        store
            .append(
                vec![KeyPart::N(0)],
                vec![
                    vec!["0".into(), "first".into()],
                    vec!["0".into(), "r".into()],
                ],
            )
            .unwrap();
        // Appended in finish order …
        assert_eq!(
            fs::read_to_string(dir.path().join("a.csv")).unwrap(),
            "k,v\n1,y\n2,x\n0,first\n"
        );
        store.write_canonical().unwrap();
        // … canonical at the end.
        assert_eq!(
            fs::read_to_string(dir.path().join("a.csv")).unwrap(),
            "k,v\n0,first\n1,y\n2,x\n"
        );
    }
}
