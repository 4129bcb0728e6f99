//! `castaway sweep EXPERIMENT.toml`: one solver over a grid of castaway counts
//! `C`, fleet sizes `N` and optional scenario fields, many seeds per cell — the
//! paper's Monte Carlo study (paper §IV-B, MODEL.md §10) — with the report of
//! its figures: average covariance vs fleet size with 95 % bands, the ECDF of
//! the per-step minimum inter-agent separation against `d_t`, the reductions
//! N=1→2 and N=2→3, the count of separations below `d_t` and the throughput,
//! written as `report.md` and as `index.html` (the same document,
//! [`super::write_document`]).
//!
//! ## The experiment file
//! ```toml
//! name = "paper"
//! scenario = "paper-base.toml"   # relative to this file
//! solver = "bnb"                 # a solver name or file (as `castaway run --solver`)
//! master_seed = 1
//! seeds = 300                    # seed indices 0..300 in every cell
//! steps = 600                    # optional: overrides time.steps
//! [grid]
//! castaways = [3, 4, 5]          # → castaways.count (optional: the scenario's)
//! agents = [1, 2, 3]             # → fleet.count (optional: the scenario's)
//! [grid.fields]                  # optional: any dotted scenario field → values
//! "fleet.placement_radius" = [5.0, 10.0]
//! ```
//!
//! ## Seeds
//! Seed index `i` runs with `seeds.master = derive_seed(master_seed, "i={i}")`
//! ([`crate::rng::derive_seed`]) with the top bit cleared (a TOML integer) in *every* cell: common random numbers, so
//! cells are paired by seed index (the N=1→2 reduction compares missions with
//! the same castaways, sea and cue) and any one mission can be rerun alone,
//! either with `castaway run OUT/cells/<cell>.toml --seed <seed>` (the `seed`
//! column of `runs.csv`; the cell files are the base scenario with the cell's
//! overrides) or with `castaway sweep EXP --castaways C --agents N --seeds i..i+1`.
//!
//! ## Sharding
//! The missions of the full grid are numbered in canonical order (cell by
//! cell in the order of the lists, seed index fastest); `--shard I/N` runs
//! those with number `r mod N = I − 1`, so every shard gets a mix of small
//! and large fleets. `castaway merge` combines shard folders.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::stats::{self, Ci};
use super::{
    arg_error, columns, fmt_ci, int_value, other, read_manifest, resolve_jobs, row_cells,
    run_parallel, sig, write_manifest, BaseScenario, EnvCell, FileSpec, KeyPart, RowKey,
    RunFigures, RunSeparations, RunTiming, SeedRange, Shard, Store, SEPARATION_BIN_M,
    SEPARATION_MAX_M,
};
use crate::error::Error;
use crate::files::write_atomic;
use crate::metrics::{GOSPA_C_M, GOSPA_P, LOST_ERROR_M, LOST_TRACE_XY_M2};
use crate::planners::SolverConfig;
use crate::report::chart::Chart;
use crate::report::claims::{self, CellLosses, ReductionFigures};
use crate::report::document::{Document, Table};
use crate::report::markdown::{md_code, md_text};
use crate::report::plots::{ecdf_svg, line_band_svg, BandSeries};
use crate::rng::derive_seed;
use crate::scenario::{Scenario, ScenarioError, Validator};

/// `castaway sweep` arguments.
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// Experiment file (TOML).
    pub experiment: PathBuf,
    /// Output folder (default: `out/<experiment name>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run only these castaway counts of the grid (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub castaways: Vec<u64>,
    /// Run only these fleet sizes of the grid (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub agents: Vec<u64>,
    /// Run only these seed indices, `A..B` (B excluded), `A..=B` or `A`.
    #[arg(long)]
    pub seeds: Option<String>,
    /// Run the share `I/N` of the grid (missions numbered r with r mod N = I−1).
    #[arg(long)]
    pub shard: Option<String>,
    /// Recompute missions already present in the output folder.
    #[arg(long)]
    pub rerun: bool,
    /// Worker threads (default: available cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Folder of named solver configurations.
    #[arg(long, default_value = "solvers")]
    pub solvers_dir: PathBuf,
}

/// The experiment file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Base scenario, relative to the experiment file.
    pub scenario: PathBuf,
    pub solver: String,
    pub master_seed: i64,
    /// Seeds per cell.
    pub seeds: i64,
    #[serde(default)]
    pub steps: Option<i64>,
    pub grid: GridFile,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridFile {
    #[serde(default)]
    pub castaways: Option<Vec<i64>>,
    #[serde(default)]
    pub agents: Option<Vec<i64>>,
    #[serde(default)]
    pub fields: BTreeMap<String, Vec<toml::Value>>,
}

/// A validated experiment: what `manifest.json` of a sweep holds. Two runs
/// write to one folder only if their [`SweepManifest::compat`] parts agree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepManifest {
    pub kind: String,
    pub castaway_version: String,
    /// The code fingerprint of the build that wrote the rows
    /// ([`crate::fingerprint`]; empty in folders written before it existed).
    #[serde(default)]
    pub code_hash: String,
    pub name: String,
    pub description: String,
    /// The base scenario as named in the experiment file.
    pub scenario_file: String,
    pub scenario_text: String,
    pub solver: SolverConfig,
    pub master_seed: u64,
    pub seeds: u64,
    pub steps: Option<u64>,
    /// Whether `castaways.count` / `fleet.count` are overridden (else the scenario's).
    pub castaways_from_grid: bool,
    pub agents_from_grid: bool,
    pub castaways: Vec<u64>,
    pub agents: Vec<u64>,
    /// Extra grid axes: dotted scenario field → values.
    pub fields: Vec<(String, Vec<toml::Value>)>,
}

/// The text of a field value in CSV cells and file names.
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Seeds are kept below 2^63 (TOML integers are signed 64-bit).
pub const SEED_MASK: u64 = i64::MAX as u64;

/// One cell of the grid.
#[derive(Debug, Clone)]
pub struct Cell {
    pub index: usize,
    pub c: u64,
    pub n: u64,
    pub ci: usize,
    pub ni: usize,
    /// Index into each field's value list.
    pub fi: Vec<usize>,
}

impl SweepManifest {
    /// Everything that changes a mission's result: folders whose manifests
    /// differ here cannot share rows.
    pub fn compat(&self) -> impl PartialEq + std::fmt::Debug + '_ {
        (
            &self.kind,
            &self.castaway_version,
            &self.code_hash,
            &self.scenario_text,
            &self.solver,
            self.master_seed,
            self.steps,
            (self.castaways_from_grid, self.agents_from_grid),
            self.fields.iter().map(|(k, _)| k).collect::<Vec<_>>(),
        )
    }

    /// The first part of [`SweepManifest::compat`] in which `other` differs,
    /// named for a message (with both values where they are short).
    pub fn first_difference(&self, other: &SweepManifest) -> Option<String> {
        let two = |what: &str, a: &str, b: &str| Some(format!("{what} ({a} here, {b} there)"));
        if self.kind != other.kind {
            return two("kind", &self.kind, &other.kind);
        }
        if self.castaway_version != other.castaway_version {
            return two(
                "castaway version",
                &self.castaway_version,
                &other.castaway_version,
            );
        }
        if self.code_hash != other.code_hash {
            let shown = |h: &str| {
                if h.is_empty() {
                    "none".to_string()
                } else {
                    h.to_string()
                }
            };
            return two(
                "code fingerprint",
                &shown(&self.code_hash),
                &shown(&other.code_hash),
            );
        }
        if self.scenario_text != other.scenario_text {
            return Some("base scenario".into());
        }
        if self.solver != other.solver {
            return Some("solver configuration".into());
        }
        if self.master_seed != other.master_seed {
            return two(
                "master_seed",
                &self.master_seed.to_string(),
                &other.master_seed.to_string(),
            );
        }
        if self.steps != other.steps {
            return Some("steps".into());
        }
        if (self.castaways_from_grid, self.agents_from_grid)
            != (other.castaways_from_grid, other.agents_from_grid)
            || self
                .fields
                .iter()
                .map(|(k, _)| k)
                .ne(other.fields.iter().map(|(k, _)| k))
        {
            return Some("grid axes".into());
        }
        None
    }

    /// The seed of seed index `i` (the same in every cell): [`derive_seed`] of
    /// the master seed and `"i={i}"` with its top bit cleared, so that it fits a
    /// TOML integer (`seeds.master`, `castaway run --seed`).
    pub fn seed(&self, i: u64) -> u64 {
        derive_seed(self.master_seed, &format!("i={i}")) & SEED_MASK
    }

    /// Cells in canonical order: castaways, then agents, then fields (in key order).
    pub fn cells(&self) -> Vec<Cell> {
        let mut combos: Vec<Vec<usize>> = vec![Vec::new()];
        for (_, values) in &self.fields {
            combos = combos
                .into_iter()
                .flat_map(|c| {
                    (0..values.len()).map(move |i| {
                        let mut c = c.clone();
                        c.push(i);
                        c
                    })
                })
                .collect();
        }
        let mut out = Vec::new();
        for (ci, &c) in self.castaways.iter().enumerate() {
            for (ni, &n) in self.agents.iter().enumerate() {
                for fi in &combos {
                    out.push(Cell {
                        index: out.len(),
                        c,
                        n,
                        ci,
                        ni,
                        fi: fi.clone(),
                    });
                }
            }
        }
        out
    }

    /// Scenario overrides of a cell (without the seed).
    pub fn cell_overrides(&self, cell: &Cell) -> Vec<(String, toml::Value)> {
        let mut o = Vec::new();
        if self.castaways_from_grid {
            o.push(("castaways.count".to_string(), int_value(cell.c)));
        }
        if self.agents_from_grid {
            o.push(("fleet.count".to_string(), int_value(cell.n)));
        }
        for ((k, values), &i) in self.fields.iter().zip(&cell.fi) {
            o.push((k.clone(), values[i].clone()));
        }
        if let Some(s) = self.steps {
            o.push(("time.steps".to_string(), int_value(s)));
        }
        o
    }

    /// The key columns: castaways, agents, one per field, seed_index, solver.
    pub fn key_columns(&self) -> Vec<String> {
        let mut k = vec!["castaways".to_string(), "agents".to_string()];
        k.extend(self.fields.iter().map(|(f, _)| f.clone()));
        k.push("seed_index".into());
        k.push("solver".into());
        k
    }

    pub fn key_cells(&self, cell: &Cell, i: u64) -> Vec<String> {
        let mut k = vec![cell.c.to_string(), cell.n.to_string()];
        for ((_, values), &j) in self.fields.iter().zip(&cell.fi) {
            k.push(value_text(&values[j]));
        }
        k.push(i.to_string());
        k.push(self.solver.name.clone());
        k
    }

    pub fn row_key(&self, cell: &Cell, i: u64) -> RowKey {
        let mut k = vec![KeyPart::N(cell.ci as u64), KeyPart::N(cell.ni as u64)];
        k.extend(cell.fi.iter().map(|&j| KeyPart::N(j as u64)));
        k.push(KeyPart::N(i));
        k.push(KeyPart::S(self.solver.name.clone()));
        k
    }

    /// The sort key of a row's key cells, `None` if outside this grid.
    pub fn parse_key(&self, cells: &[String]) -> Option<RowKey> {
        let nf = self.fields.len();
        if cells.len() != 4 + nf {
            return None;
        }
        let c: u64 = cells[0].parse().ok()?;
        let n: u64 = cells[1].parse().ok()?;
        let mut k = vec![
            KeyPart::N(self.castaways.iter().position(|&x| x == c)? as u64),
            KeyPart::N(self.agents.iter().position(|&x| x == n)? as u64),
        ];
        for (j, (_, values)) in self.fields.iter().enumerate() {
            let p = values.iter().position(|v| value_text(v) == cells[2 + j])?;
            k.push(KeyPart::N(p as u64));
        }
        let i: u64 = cells[2 + nf].parse().ok()?;
        if i >= self.seeds || cells[3 + nf] != self.solver.name {
            return None;
        }
        k.push(KeyPart::N(i));
        k.push(KeyPart::S(cells[3 + nf].clone()));
        Some(k)
    }

    /// The files of a sweep folder, in append order (`runs.csv` last).
    pub fn file_specs(&self) -> Vec<FileSpec> {
        let key = self.key_columns();
        let with = |extra: Vec<String>, seed: bool| {
            let mut h = key.clone();
            if seed {
                h.push("seed".into());
            }
            h.extend(extra);
            h
        };
        vec![
            FileSpec::new(
                super::TIMING_FILE,
                with(
                    [columns::<RunTiming>(), columns::<EnvCell>()].concat(),
                    true,
                ),
            ),
            FileSpec::new("separations.csv", with(columns::<RunSeparations>(), false)),
            FileSpec::new("runs.csv", with(self.run_columns(), true)),
        ]
    }

    /// Whether some mission has anonymous detections: the base scenario's
    /// `detection.identity` or a grid value of it is `"unknown"`.
    pub fn anonymous(&self) -> bool {
        super::anonymous_scenario(&self.scenario_text)
            || self.fields.iter().any(|(k, values)| {
                k == "detection.identity" && values.iter().any(|v| v.as_str() == Some("unknown"))
            })
    }

    /// The figure columns of `runs.csv`: [`RunFigures`], then
    /// [`super::RunAssociation`] when [`SweepManifest::anonymous`].
    fn run_columns(&self) -> Vec<String> {
        let mut c = columns::<RunFigures>();
        if self.anonymous() {
            c.extend(columns::<super::RunAssociation>());
        }
        c
    }

    /// The file name stem of a cell's scenario (`C3-N2`, `C3-N2-v0-1` with fields).
    pub fn cell_stem(&self, cell: &Cell) -> String {
        let mut s = format!("C{}-N{}", cell.c, cell.n);
        if !cell.fi.is_empty() {
            s.push_str("-v");
            s.push_str(
                &cell
                    .fi
                    .iter()
                    .map(|i| i.to_string())
                    .collect::<Vec<_>>()
                    .join("-"),
            );
        }
        s
    }

    pub fn base(&self) -> BaseScenario {
        BaseScenario {
            file: self.scenario_file.clone(),
            text: self.scenario_text.clone(),
            dir: PathBuf::from("."),
            stem: Path::new(&self.scenario_file)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
        }
    }

    /// Opens a folder's store with this experiment's key.
    ///
    /// # Errors
    /// See [`Store::load`].
    pub fn open_store(&self, dir: &Path, fresh: bool) -> Result<(Store, super::LoadReport), Error> {
        let key_len = self.key_columns().len();
        Store::load(
            dir,
            self.file_specs(),
            key_len,
            &|k| self.parse_key(k),
            fresh,
        )
    }
}

fn check_list(
    v: &Validator,
    field: &str,
    list: &[i64],
    lo: i64,
    hi: i64,
) -> Result<Vec<u64>, ScenarioError> {
    if list.is_empty() {
        return Err(v.err(field, "must list at least one value"));
    }
    let mut seen = BTreeSet::new();
    for &x in list {
        if x < lo || x > hi {
            return Err(v.err(field, format!("{x} is outside {lo}..={hi}")));
        }
        if !seen.insert(x) {
            return Err(v.err(field, format!("{x} is listed twice")));
        }
    }
    Ok(list.iter().map(|&x| x as u64).collect())
}

/// Reads and validates an experiment file; every error names the file and field.
///
/// # Errors
/// [`ScenarioError`] for an unreadable or malformed experiment, base scenario
/// or solver, or a grid cell whose scenario is invalid.
pub fn load_experiment(
    path: &Path,
    solvers_dir: &Path,
) -> Result<(SweepManifest, BaseScenario), ScenarioError> {
    let file = path.display().to_string();
    let text = fs::read_to_string(path).map_err(|source| ScenarioError::Io {
        file: file.clone(),
        source,
    })?;
    let e: ExperimentFile = toml::from_str(&text).map_err(|e| ScenarioError::Parse {
        file: file.clone(),
        message: e.to_string().trim_end().to_string(),
    })?;
    let v = Validator { file: &file };
    v.label(
        "description",
        &e.description,
        crate::scenario::MAX_DESCRIPTION_CHARS,
    )?;
    if e.name.is_empty()
        || !e
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
    {
        return Err(v.err(
            "name",
            format!(
                "`{}` must be non-empty and use only A-Z, a-z, 0-9, `-`, `_`, `.`",
                e.name
            ),
        ));
    }
    if e.master_seed < 0 {
        return Err(v.err("master_seed", format!("{} is negative", e.master_seed)));
    }
    v.count("seeds", e.seeds, 1, 1_000_000)?;
    if let Some(s) = e.steps {
        v.count("steps", s, 1, crate::scenario::MAX_STEPS)?;
    }
    let solver = SolverConfig::resolve(&e.solver, solvers_dir)
        .map_err(|err| v.err("solver", err.to_string()))?;
    let castaways_list = e
        .grid
        .castaways
        .as_deref()
        .map(|l| check_list(&v, "grid.castaways", l, 1, 1000))
        .transpose()?;
    let agents_list = e
        .grid
        .agents
        .as_deref()
        .map(|l| check_list(&v, "grid.agents", l, 1, 100))
        .transpose()?;
    if castaways_list.is_none() && agents_list.is_none() && e.grid.fields.is_empty() {
        return Err(v.err("grid", "lists no axis: give castaways, agents or fields"));
    }
    const RESERVED: &[&str] = &[
        "castaways.count",
        "fleet.count",
        "seeds.master",
        "time.steps",
    ];
    let mut fields = Vec::new();
    for (k, values) in &e.grid.fields {
        let field = format!("grid.fields.\"{k}\"");
        if RESERVED.contains(&k.as_str()) || k.starts_with("seeds.") {
            return Err(v.err(
                &field,
                "is set by the experiment itself (use grid.castaways, grid.agents, master_seed, steps)",
            ));
        }
        if ["castaways", "agents", "seed_index", "solver", "seed"].contains(&k.as_str())
            || columns::<RunFigures>().contains(k)
            || columns::<super::RunAssociation>().contains(k)
        {
            return Err(v.err(&field, "clashes with a result column name"));
        }
        if values.is_empty() {
            return Err(v.err(&field, "must list at least one value"));
        }
        let mut seen = BTreeSet::new();
        for x in values {
            if !seen.insert(value_text(x)) {
                return Err(v.err(&field, format!("{x} is listed twice")));
            }
        }
        fields.push((k.clone(), values.clone()));
    }

    let scenario_path = path
        .parent()
        .unwrap_or_else(|| Path::new("."))
        .join(&e.scenario);
    let base =
        BaseScenario::read(&scenario_path).map_err(|err| v.err("scenario", err.to_string()))?;
    let plain = base
        .unresolved(&[])
        .map_err(|err| v.err("scenario", err.to_string()))?;
    if castaways_list.is_some()
        && (!plain.castaways.positions.is_empty() || plain.castaways.replay.is_some())
    {
        return Err(v.err(
            "grid.castaways",
            "the scenario fixes its castaways (castaways.positions or castaways.replay), so their count cannot vary",
        ));
    }
    if agents_list.is_some() && !plain.fleet.starts.is_empty() {
        return Err(v.err(
            "grid.agents",
            "the scenario fixes its drone starts (fleet.starts), so the fleet size cannot vary",
        ));
    }
    let base_loaded = base
        .load(&[])
        .map_err(|err| v.err("scenario", err.to_string()))?;
    let manifest = SweepManifest {
        kind: "sweep".into(),
        castaway_version: env!("CARGO_PKG_VERSION").into(),
        code_hash: crate::fingerprint::code_hash(),
        name: e.name.clone(),
        description: e.description.clone(),
        scenario_file: e.scenario.display().to_string(),
        scenario_text: base.text.clone(),
        solver,
        master_seed: e.master_seed as u64,
        seeds: e.seeds as u64,
        steps: e.steps.map(|s| s as u64),
        castaways_from_grid: castaways_list.is_some(),
        agents_from_grid: agents_list.is_some(),
        castaways: castaways_list
            .unwrap_or_else(|| vec![base_loaded.scenario.castaways.positions.len() as u64]),
        agents: agents_list.unwrap_or_else(|| vec![base_loaded.scenario.fleet.count as u64]),
        fields,
    };
    // Every cell must load (seed index 0), so bad values fail before any mission runs.
    for cell in manifest.cells() {
        let mut o = manifest.cell_overrides(&cell);
        o.push(("seeds.master".into(), int_value(manifest.seed(0))));
        base.load(&o).map_err(|err| {
            v.err(
                if manifest.fields.is_empty() {
                    "grid"
                } else {
                    "grid.fields"
                },
                format!("cell {}: {err}", manifest.cell_stem(&cell)),
            )
        })?;
    }
    Ok((manifest, base))
}

/// A mission to run.
struct Task {
    cell: Cell,
    seed_index: u64,
    seed: u64,
    key: RowKey,
    overrides: Vec<(String, toml::Value)>,
}

/// The part of the grid one invocation selected (`--castaways`, `--agents`,
/// `--seeds`, `--shard`): the missions it runs and the only ones its report
/// covers. The default selects the whole grid (`castaway merge`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Selection {
    /// Castaway counts (empty: all of the grid's).
    pub castaways: Vec<u64>,
    /// Fleet sizes (empty: all of the grid's).
    pub agents: Vec<u64>,
    /// Seed indices (none: all).
    pub seeds: Option<SeedRange>,
    pub shard: Option<Shard>,
}

impl Selection {
    /// Whether anything is left out.
    pub fn is_filtered(&self) -> bool {
        !self.castaways.is_empty()
            || !self.agents.is_empty()
            || self.seeds.is_some()
            || self.shard.is_some()
    }

    /// Whether the cell is among the selected castaway counts and fleet sizes.
    pub fn keeps_cell(&self, cell: &Cell) -> bool {
        (self.castaways.is_empty() || self.castaways.contains(&cell.c))
            && (self.agents.is_empty() || self.agents.contains(&cell.n))
    }

    /// Whether seed index `i` of `cell` (a cell of `manifest`'s full grid) is selected.
    pub fn keeps(&self, manifest: &SweepManifest, cell: &Cell, i: u64) -> bool {
        self.keeps_cell(cell)
            && self.seeds.is_none_or(|r| r.start <= i && i < r.end)
            && self
                .shard
                .is_none_or(|s| s.owns(cell.index as u64 * manifest.seeds + i))
    }

    /// The filters as command-line options.
    pub fn options(&self) -> String {
        let list = |v: &[u64]| {
            v.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(",")
        };
        let mut o = Vec::new();
        if !self.castaways.is_empty() {
            o.push(format!("--castaways {}", list(&self.castaways)));
        }
        if !self.agents.is_empty() {
            o.push(format!("--agents {}", list(&self.agents)));
        }
        if let Some(r) = self.seeds {
            o.push(format!("--seeds {}..{}", r.start, r.end));
        }
        if let Some(s) = self.shard {
            o.push(format!("--shard {}/{}", s.index, s.count));
        }
        o.join(" ")
    }

    /// The manifest with only the selected castaway counts and fleet sizes
    /// (in the grid's order): the grid the report's tables show.
    pub fn view(&self, manifest: &SweepManifest) -> SweepManifest {
        let mut v = manifest.clone();
        if !self.castaways.is_empty() {
            v.castaways.retain(|c| self.castaways.contains(c));
        }
        if !self.agents.is_empty() {
            v.agents.retain(|n| self.agents.contains(n));
        }
        v
    }

    /// Missions of the full grid the selection holds.
    pub fn missions(&self, manifest: &SweepManifest) -> u64 {
        manifest
            .cells()
            .iter()
            .filter(|c| self.keeps_cell(c))
            .map(|c| {
                (0..manifest.seeds)
                    .filter(|&i| self.keeps(manifest, c, i))
                    .count() as u64
            })
            .sum()
    }
}

fn incompatible(dir: &Path, what: &str) -> Error {
    Error::Input(ScenarioError::invalid(
        &dir.join("manifest.json").display().to_string(),
        what,
        "holds results that this build would not reproduce (another castaway version or code fingerprint, scenario, solver, master seed, steps or grid axes): use another --out, or --rerun to discard them",
    ))
}

/// `castaway sweep`.
///
/// # Errors
/// Input errors (exit 2) for a bad experiment or argument; I/O and backend errors.
pub fn run(args: &SweepArgs) -> Result<(), Error> {
    let (manifest, base) = load_experiment(&args.experiment, &args.solvers_dir)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&manifest.name));
    crate::files::with_locked_folder(&out, || run_locked(args, manifest, base, out.clone()))
}

/// [`run`] with the output folder locked.
fn run_locked(
    args: &SweepArgs,
    manifest: SweepManifest,
    base: BaseScenario,
    out: PathBuf,
) -> Result<(), Error> {
    let jobs = resolve_jobs(args.jobs)?;
    crate::error::check_distinct("command line", "--castaways", &args.castaways)?;
    crate::error::check_distinct("command line", "--agents", &args.agents)?;
    for c in &args.castaways {
        if !manifest.castaways.contains(c) {
            return Err(arg_error(
                "--castaways",
                format!(
                    "{c} is not in the grid's castaways {:?}",
                    manifest.castaways
                ),
            ));
        }
    }
    for n in &args.agents {
        if !manifest.agents.contains(n) {
            return Err(arg_error(
                "--agents",
                format!("{n} is not in the grid's agents {:?}", manifest.agents),
            ));
        }
    }
    let seeds = match &args.seeds {
        Some(s) => {
            let r = SeedRange::parse(s, "--seeds")?;
            if r.end > manifest.seeds {
                return Err(arg_error(
                    "--seeds",
                    format!(
                        "{s} goes beyond the experiment's {} seeds (indices 0..{})",
                        manifest.seeds, manifest.seeds
                    ),
                ));
            }
            r
        }
        None => SeedRange {
            start: 0,
            end: manifest.seeds,
        },
    };
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    let selection = Selection {
        castaways: args.castaways.clone(),
        agents: args.agents.clone(),
        seeds: args.seeds.as_ref().map(|_| seeds),
        shard,
    };

    let old: Option<SweepManifest> = read_manifest(&out)?;
    let fresh = match &old {
        Some(m) if m.compat() != manifest.compat() => {
            if args.rerun {
                true
            } else {
                let what = manifest
                    .first_difference(m)
                    .unwrap_or_else(|| "manifest".into());
                return Err(incompatible(&out, &what));
            }
        }
        // Files written with other columns (an older castaway) cannot be
        // resumed: refused by the store, or discarded with --rerun.
        _ => args.rerun && !Store::stale_files(&out, &manifest.file_specs())?.is_empty(),
    };
    let (mut store, loaded) = manifest.open_store(&out, fresh)?;

    let mut tasks = Vec::new();
    for cell in manifest.cells() {
        if !selection.keeps_cell(&cell) {
            continue;
        }
        let overrides = manifest.cell_overrides(&cell);
        for i in seeds.start..seeds.end {
            if !selection.keeps(&manifest, &cell, i) {
                continue;
            }
            let seed = manifest.seed(i);
            let mut o = overrides.clone();
            o.push(("seeds.master".into(), int_value(seed)));
            tasks.push(Task {
                key: manifest.row_key(&cell, i),
                cell: cell.clone(),
                seed_index: i,
                seed,
                overrides: o,
            });
        }
    }
    if args.rerun {
        for t in &tasks {
            store.forget(&t.key);
        }
    }
    let planned = tasks.len();
    tasks.retain(|t| !store.contains(&t.key));
    let skipped = planned - tasks.len();

    write_manifest(&out, &manifest)?;
    write_cells(&out, &manifest, &base)?;
    let current = crate::environment::Current::collect();
    let env_cell = EnvCell {
        env: current.id.clone(),
    };
    if !tasks.is_empty() {
        super::register_environment(&out, &current)?;
    }
    store.begin()?;
    let start = Instant::now();
    let mut ran = 0usize;
    let solver = &manifest.solver;
    let anonymous = manifest.anonymous();
    // External planners log to <out>/logs; their children serve every mission.
    let planners = crate::planners::PlannerEnv::new(Some(out.join("logs")));
    let result = run_parallel(
        &tasks,
        jobs,
        &format!("sweep {}", manifest.name),
        |t: &Task| base.run_in(&t.overrides, solver, &planners),
        |t: &Task, run| {
            let key = manifest.key_cells(&t.cell, t.seed_index);
            let mut with_seed = key.clone();
            with_seed.push(t.seed.to_string());
            let timing = row_cells(&with_seed, &[&run.timing(), &env_cell])?;
            let seps = row_cells(&key, &[&run.separations()])?;
            let row = if anonymous {
                row_cells(&with_seed, &[&run.figures(), &run.association()])?
            } else {
                row_cells(&with_seed, &[&run.figures()])?
            };
            store.append(t.key.clone(), vec![timing, seps, row])?;
            ran += 1;
            Ok(())
        },
    );
    let elapsed = start.elapsed().as_secs_f64();
    for (name, o) in planners.overheads() {
        eprintln!(
            "sweep: external planner `{name}`: protocol overhead {:.1} µs per solve, {:.1} µs per evaluation callback (null round trips)",
            o.solve_us, o.message_us
        );
    }
    drop(planners); // shuts the external planners down
    store.write_canonical()?;
    if ran > 0 {
        super::prune_environments(&out, &store)?;
    }
    result?;
    write_report(&out, &manifest, &store, &selection)?;
    println!(
        "sweep {}: ran {ran} missions, skipped {skipped} already present{} in {elapsed:.1} s on {jobs} threads ({:.2} missions/s); {} missions in {}",
        manifest.name,
        if loaded.dropped > 0 {
            format!(" (dropped {} incomplete rows)", loaded.dropped)
        } else {
            String::new()
        },
        if elapsed > 0.0 { ran as f64 / elapsed } else { 0.0 },
        store.len(),
        out.join("runs.csv").display()
    );
    Ok(())
}

/// Writes `cells/<cell>.toml`: the base scenario with each cell's overrides
/// (not resolved, so `castaway run <cell>.toml --seed S` redraws the starts
/// from seed S exactly as the sweep did).
///
/// # Errors
/// Invalid cells (input errors), I/O errors.
pub fn write_cells(out: &Path, manifest: &SweepManifest, base: &BaseScenario) -> Result<(), Error> {
    let dir = out.join("cells");
    crate::files::create_folder(&dir).map_err(other)?;
    for cell in manifest.cells() {
        let mut s: Scenario = base.unresolved(&manifest.cell_overrides(&cell))?;
        if let Some(p) = &s.castaways.replay {
            if p.is_relative() {
                let full = base.dir.join(p);
                s.castaways.replay = Some(fs::canonicalize(&full).unwrap_or(full));
            }
        }
        let mut text = format!(
            "# Sweep `{}`, cell {}: {} with the cell's overrides.\n# Rerun one mission: castaway run <this file> --seed <seed column of runs.csv> --solver {}\n",
            manifest.name,
            manifest.cell_stem(&cell),
            manifest.scenario_file,
            manifest.solver.name
        );
        text.push_str(&s.to_toml());
        write_atomic(
            &dir.join(format!("{}.toml", manifest.cell_stem(&cell))),
            text.as_bytes(),
        )
        .map_err(other)?;
    }
    Ok(())
}

/// Per-mission figures read back from the tables.
#[derive(Debug, Clone, Default)]
struct Obs {
    avg_trace: f64,
    rmse: f64,
    nees: f64,
    floor_ratio: f64,
    min_sep: Option<f64>,
    violations: u64,
    steps_counted: u64,
    bins: Vec<(usize, u64)>,
    overflow: u64,
    median_us: f64,
    p99_us: f64,
    max_us: f64,
    deadline_misses: u64,
    wall_s: f64,
    solves: u64,
    fallbacks: u64,
    lost_final: u64,
    lost_fraction: f64,
    gospa: f64,
    /// The association columns (folders with anonymous detections).
    association: Option<super::RunAssociation>,
}

/// `(variant (field value indices), ci, ni)` → seed index → observation.
type Grouped = BTreeMap<(Vec<usize>, usize, usize), BTreeMap<u64, Obs>>;

/// A mission in the view's grid: field value indices, castaway and fleet
/// index, seed index.
type ViewKey = (Vec<usize>, usize, usize, u64);

/// A row key of `manifest`'s grid as `(field value indices, ci, ni, seed
/// index)` of the view's grid ([`Selection::view`]), `None` when the
/// selection leaves the mission out.
struct KeyMap<'a> {
    manifest: &'a SweepManifest,
    view: &'a SweepManifest,
    selection: &'a Selection,
    cells: BTreeMap<(usize, usize, Vec<usize>), Cell>,
}

impl<'a> KeyMap<'a> {
    fn new(manifest: &'a SweepManifest, view: &'a SweepManifest, selection: &'a Selection) -> Self {
        let cells = manifest
            .cells()
            .into_iter()
            .map(|c| ((c.ci, c.ni, c.fi.clone()), c))
            .collect();
        KeyMap {
            manifest,
            view,
            selection,
            cells,
        }
    }

    /// # Errors
    /// A key that is not (castaways, agents, fields…, seed index, solver) of indices.
    fn map(&self, key: &RowKey) -> Result<Option<ViewKey>, Error> {
        let nf = self.manifest.fields.len();
        let index = |k: &KeyPart| match k {
            KeyPart::N(x) => Ok(*x as usize),
            KeyPart::S(_) => Err(other(anyhow::anyhow!(
                "internal: a sweep key holds indices, found {key:?}"
            ))),
        };
        // (castaways, agents, fields…, seed index, solver): see `parse_key`.
        if key.len() != 4 + nf {
            return Err(other(anyhow::anyhow!(
                "internal: a sweep key has {} parts, found {key:?}",
                4 + nf
            )));
        }
        let ci = index(&key[0])?;
        let ni = index(&key[1])?;
        let fi: Vec<usize> = key[2..2 + nf].iter().map(index).collect::<Result<_, _>>()?;
        let i = index(&key[2 + nf])? as u64;
        let Some(cell) = self.cells.get(&(ci, ni, fi.clone())) else {
            return Ok(None);
        };
        if !self.selection.keeps(self.manifest, cell, i) {
            return Ok(None);
        }
        let vci = self.view.castaways.iter().position(|&c| c == cell.c);
        let vni = self.view.agents.iter().position(|&n| n == cell.n);
        Ok(vci.zip(vni).map(|(vci, vni)| (fi, vci, vni, i)))
    }
}

/// Every selected mission of the folder, by cell of the view's grid and seed
/// index, its three rows joined by key.
///
/// # Errors
/// A row that does not parse as its type, or a mission missing from one file.
fn group(keys: &KeyMap, store: &Store, anonymous: bool) -> Result<Grouped, Error> {
    let runs: BTreeMap<RowKey, RunFigures> = store.read("runs.csv")?;
    let mut association: BTreeMap<RowKey, super::RunAssociation> = if anonymous {
        store.read("runs.csv")?
    } else {
        BTreeMap::new()
    };
    let mut seps: BTreeMap<RowKey, RunSeparations> = store.read("separations.csv")?;
    let mut timing: BTreeMap<RowKey, RunTiming> = store.read(super::TIMING_FILE)?;
    let mut g: Grouped = BTreeMap::new();
    for (key, r) in runs {
        let missing = |file: &str| {
            other(anyhow::anyhow!(
                "{file} has no row for the mission {key:?} of runs.csv"
            ))
        };
        let s = seps
            .remove(&key)
            .ok_or_else(|| missing("separations.csv"))?;
        let t = timing.remove(&key).ok_or_else(|| missing("timing.csv"))?;
        let Some((fi, ci, ni, i)) = keys.map(&key)? else {
            continue;
        };
        let o = Obs {
            avg_trace: r.avg_trace,
            rmse: r.rmse,
            nees: r.nees,
            floor_ratio: r.floor_ratio,
            min_sep: r.min_separation,
            violations: r.separation_violations,
            solves: r.solves,
            fallbacks: r.fallbacks,
            steps_counted: s.counted,
            overflow: s.overflow,
            bins: s.bins.0,
            median_us: t.solve_median_us,
            p99_us: t.solve_p99_us,
            max_us: t.solve_max_us,
            deadline_misses: t.deadline_misses,
            wall_s: t.wall_s,
            lost_final: r.lost_final,
            lost_fraction: r.lost_fraction,
            gospa: r.gospa,
            association: association.remove(&key),
        };
        g.entry((fi, ci, ni)).or_default().insert(i, o);
    }
    Ok(g)
}

/// Largest number of points per separation ECDF curve.
const ECDF_POINTS: usize = 1000;

/// Median of the finite values (`NaN` when none).
fn median(mut x: Vec<f64>) -> f64 {
    x.retain(|v| v.is_finite());
    x.sort_by(f64::total_cmp);
    crate::metrics::quantile_sorted(&x, 0.5)
}

/// Paired reduction `1 − mean(to)/mean(from)` over the seed indices both hold, in %.
fn reduction(pairs: &[(f64, f64)], label: &str) -> Ci {
    let from: Vec<f64> = pairs.iter().map(|p| p.0).collect();
    let to: Vec<f64> = pairs.iter().map(|p| p.1).collect();
    let r = stats::ratio_of_means_ci(&to, &from, label);
    Ci {
        estimate: 100.0 * (1.0 - r.estimate),
        lo: 100.0 * (1.0 - r.hi),
        hi: 100.0 * (1.0 - r.lo),
    }
}

/// The paired comparison of two fleet sizes over the seed indices both hold:
/// reductions of the mean and of the median average covariance (in %), and the
/// share of lost target-steps at each size (in %) with its change in
/// percentage points (positive: fewer lost with more drones).
struct PairedReduction {
    mean: Ci,
    median: Ci,
    lost_from: f64,
    lost_to: f64,
    lost_change: Ci,
}

impl PairedReduction {
    fn of(pairs: &[(&Obs, &Obs)], label: &str) -> PairedReduction {
        let cov: Vec<(f64, f64)> = pairs
            .iter()
            .map(|(a, b)| (a.avg_trace, b.avg_trace))
            .collect();
        let from: Vec<f64> = cov.iter().map(|p| p.0).collect();
        let to: Vec<f64> = cov.iter().map(|p| p.1).collect();
        let m = stats::median_reduction_ci(&from, &to, &format!("{label} median"));
        let lost_a: Vec<f64> = pairs
            .iter()
            .map(|p| 100.0 * finite_or_zero(p.0.lost_fraction))
            .collect();
        let lost_b: Vec<f64> = pairs
            .iter()
            .map(|p| 100.0 * finite_or_zero(p.1.lost_fraction))
            .collect();
        PairedReduction {
            mean: reduction(&cov, label),
            median: Ci {
                estimate: 100.0 * m.estimate,
                lo: 100.0 * m.lo,
                hi: 100.0 * m.hi,
            },
            lost_from: stats::mean(&lost_a),
            lost_to: stats::mean(&lost_b),
            lost_change: stats::mean_difference_ci(&lost_a, &lost_b, &format!("{label} lost")),
        }
    }
}

fn finite_or_zero(x: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        0.0
    }
}

/// What a sweep report shows: the selected grid (`view`, of the full grid
/// `full`) and its missions, grouped.
struct View<'a> {
    out: &'a Path,
    full: &'a SweepManifest,
    /// The selected grid: the castaway counts and fleet sizes of the tables.
    grid: &'a SweepManifest,
    store: &'a Store,
    selection: &'a Selection,
    g: Grouped,
    /// Missions present, of `expected` in the selection.
    present: usize,
    expected: u64,
    /// The scenario's collision distance `d_t` (m).
    collision: f64,
}

impl View<'_> {
    /// The missions of one cell (field value indices, castaway and fleet index).
    fn cell(&self, fi: &[usize], ci: usize, ni: usize) -> Vec<&Obs> {
        self.g
            .get(&(fi.to_vec(), ci, ni))
            .map(|m| m.values().collect())
            .unwrap_or_default()
    }

    /// The missions of one combination of field values and castaway and fleet index, by seed index.
    fn seeds(&self, fi: &[usize], ci: usize, ni: usize) -> Option<&BTreeMap<u64, Obs>> {
        self.g.get(&(fi.to_vec(), ci, ni))
    }

    /// A table with one column per castaway count and one row per fleet
    /// size, the cells from `cell(castaway index, agent index)`.
    fn grid_table(&self, mut cell: impl FnMut(usize, usize) -> String) -> Table {
        let mut header = vec!["N".to_string()];
        header.extend(self.grid.castaways.iter().map(|c| format!("C = {c}")));
        let mut t = Table::new(header);
        for (ni, n) in self.grid.agents.iter().enumerate() {
            let mut row = vec![n.to_string()];
            row.extend((0..self.grid.castaways.len()).map(|ci| cell(ci, ni)));
            t.row(row);
        }
        t
    }
}

/// One combination of the grid's field values: the sections written for it.
struct Combo {
    fi: Vec<usize>,
    /// File name suffix of its plots (`-v0-1`; empty without fields).
    suffix: String,
    /// ` (field = value, …)` of plot titles (empty without fields).
    plot_title: String,
    /// The same words escaped for markdown (field values may hold markup).
    title: String,
    /// The title in "What this shows" sentences: empty when there are
    /// several combinations (each gets its own bullet).
    prose_title: String,
}

impl Combo {
    fn new(grid: &SweepManifest, fi: &[usize], several: bool) -> Combo {
        let (suffix, plot_title) = if fi.is_empty() {
            (String::new(), String::new())
        } else {
            let parts: Vec<String> = grid
                .fields
                .iter()
                .zip(fi)
                .map(|((k, v), &i)| format!("{k} = {}", value_text(&v[i])))
                .collect();
            (
                format!(
                    "-v{}",
                    fi.iter()
                        .map(|i| i.to_string())
                        .collect::<Vec<_>>()
                        .join("-")
                ),
                format!(" ({})", parts.join(", ")),
            )
        };
        let title = md_text(&plot_title);
        Combo {
            fi: fi.to_vec(),
            suffix,
            plot_title,
            prose_title: if several {
                String::new()
            } else {
                title.clone()
            },
            title,
        }
    }

    /// Its bullet's name in "What this shows".
    fn name(&self) -> String {
        self.title
            .trim()
            .trim_start_matches('(')
            .trim_end_matches(')')
            .to_string()
    }
}

/// Writes `report.md` and `index.html` (one [`Document`], rendered twice)
/// with `covariance*.svg` and `separation*.svg` into `out`, on the missions
/// `selection` holds (the whole grid by default).
///
/// # Errors
/// I/O and drawing errors.
pub fn write_report(
    out: &Path,
    manifest: &SweepManifest,
    store: &Store,
    selection: &Selection,
) -> Result<(), Error> {
    let grid = selection.view(manifest);
    let keys = KeyMap::new(manifest, &grid, selection);
    let g = group(&keys, store, manifest.anonymous())?;
    let v = View {
        out,
        full: manifest,
        present: g.values().map(|m| m.len()).sum(),
        expected: selection.missions(manifest),
        collision: Scenario::from_toml_str(&grid.scenario_text, &grid.scenario_file)
            .map(|s| s.planning.collision_distance)
            .unwrap_or(2.5),
        grid: &grid,
        store,
        selection,
        g,
    };
    let mut combos: BTreeSet<Vec<usize>> = v.grid.cells().iter().map(|c| c.fi.clone()).collect();
    if combos.is_empty() {
        combos.insert(Vec::new());
    }
    // Sentences of the opening "What this shows", gathered while the
    // sections are written.
    let mut shows_by_combo: Vec<(String, Vec<String>)> = Vec::new();
    let mut body = Document::new();
    for fi in &combos {
        let combo = Combo::new(v.grid, fi, combos.len() > 1);
        let mut shows = Vec::new();
        body.extend(covariance_section(&v, &combo, &mut shows)?);
        body.extend(reductions_section(&v, &combo, &mut shows));
        body.extend(tracking_section(&v, &combo));
        body.extend(losses_section(&v, &combo, &mut shows));
        if v.full.anonymous() {
            body.extend(association_section(&v, &combo));
        }
        body.extend(separation_section(&v, &combo, &mut shows)?);
        body.extend(solve_time_section(&v, &combo));
        shows_by_combo.push((combo.name(), shows));
    }
    let mut doc = overview(&v);
    doc.extend(what_this_shows(&v, &shows_by_combo));
    doc.extend(super::environment_section(out, store)?);
    doc.extend(body);
    doc.extend(throughput(&v, &keys)?);
    doc.extend(files_section());
    super::write_document(out, &doc)
}

/// The title, the description, what ran and how to rerun one mission.
fn overview(v: &View) -> Document {
    let m = &v.grid;
    let list = |x: &[u64]| {
        x.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut doc = Document::new();
    doc.heading(1, format!("Sweep {}", md_code(&m.name)));
    if !m.description.is_empty() {
        doc.paragraph(md_text(&m.description));
    }
    let mut p = format!(
        "Solver {} ({}), base scenario {}, {} steps, {} seeds per cell (master seed {}), grid C ∈ {{{}}}, N ∈ {{{}}}",
        md_code(&m.solver.name),
        md_text(&m.solver.description),
        md_code(&m.scenario_file),
        m.steps
            .map(|s| s.to_string())
            .unwrap_or_else(|| "scenario's".into()),
        m.seeds,
        m.master_seed,
        list(&v.full.castaways),
        list(&v.full.agents),
    );
    for (k, values) in &m.fields {
        p.push_str(&format!(
            ", {} ∈ {{{}}}",
            md_code(k),
            md_text(&values.iter().map(value_text).collect::<Vec<_>>().join(", "))
        ));
    }
    p.push('.');
    if v.selection.is_filtered() {
        p.push_str(&format!(
            "\n**Filtered**: this invocation selected {} of the grid, and this report covers only those {} missions \
             (C ∈ {{{}}}, N ∈ {{{}}}); the folder holds {} missions in all, and a run without filters (or `castaway merge`) reports every one.",
            md_code(&v.selection.options()),
            v.expected,
            list(&m.castaways),
            list(&m.agents),
            v.store.len()
        ));
    }
    p.push_str(&format!(
        "\nMissions present: **{} of {}**.",
        v.present, v.expected
    ));
    doc.paragraph(p).paragraph(format!(
        "Seed index `i` runs with `seeds.master = derive_seed({}, \"i={{i}}\") & (2^63 − 1)` in every cell (common random numbers: cells are paired by seed index). \
         Rerun one mission alone: {} (the `seed` column of `runs.csv`), or \
         `castaway sweep <experiment> --castaways C --agents N --seeds i..i+1 --out <dir>`.",
        m.master_seed,
        md_code(&format!(
            "castaway run cells/<C..-N..>.toml --seed <seed> --solver {}",
            m.solver.name
        ))
    ));
    doc
}

/// The opening: the missions present, and the sentences of the sections
/// (one paragraph, or one bullet per combination of field values).
fn what_this_shows(v: &View, shows_by_combo: &[(String, Vec<String>)]) -> Document {
    let mut p = format!("{} of {} missions present.", v.present, v.expected);
    if v.selection.is_filtered() {
        p.push_str(&format!(
            " Filtered by {}: these sentences cover the selected missions only.",
            md_code(&v.selection.options())
        ));
    }
    let mut doc = Document::new();
    doc.heading(2, "What this shows");
    if let [(_, shows)] = shows_by_combo {
        p.push(' ');
        p.push_str(&shows.join(" "));
        doc.paragraph(p);
    } else {
        doc.paragraph(p).list(
            shows_by_combo
                .iter()
                .map(|(combo, shows)| format!("**{combo}**: {}", shows.join(" "))),
        );
    }
    doc
}

/// The hover text of each point of the covariance plot: the cell's mission
/// count and median (`counts[ni][ci]`, `medians[ni][ci]`; series `ci` holds
/// a point for each fleet size with missions, in order).
fn point_labels(
    series: &[BandSeries],
    counts: &[Vec<usize>],
    medians: &[Vec<f64>],
    agents: &[u64],
) -> Vec<Vec<String>> {
    series
        .iter()
        .enumerate()
        .map(|(ci, s)| {
            s.points
                .iter()
                .map(|p| {
                    let ni = agents.iter().position(|&n| n as f64 == p.0);
                    ni.map(|ni| {
                        format!(
                            "{} missions, median {}",
                            counts[ni][ci],
                            sig(medians[ni][ci])
                        )
                    })
                    .unwrap_or_default()
                })
                .collect()
        })
        .collect()
}

/// Average covariance vs fleet size: the plot, the mean and median per
/// cell, and the share of each cell's mean that missions with lost
/// target-steps make (a sentence when that share dominates).
fn covariance_section(v: &View, combo: &Combo, shows: &mut Vec<String>) -> Result<Document, Error> {
    let m = &v.grid;
    let fi = &combo.fi;
    let (suffix, title) = (&combo.suffix, &combo.title);
    let mut series = Vec::new();
    let mut table: Vec<Vec<Ci>> = vec![Vec::new(); m.agents.len()];
    let mut counts: Vec<Vec<usize>> = vec![Vec::new(); m.agents.len()];
    let mut medians: Vec<Vec<f64>> = vec![Vec::new(); m.agents.len()];
    for (ci, &c) in m.castaways.iter().enumerate() {
        let mut points = Vec::new();
        for (ni, &n) in m.agents.iter().enumerate() {
            let xs: Vec<f64> = v.cell(fi, ci, ni).iter().map(|o| o.avg_trace).collect();
            let ci_ = stats::mean_ci(&xs, &format!("avg_trace C={c} N={n} {fi:?}"));
            if !xs.is_empty() {
                points.push((n as f64, ci_.estimate, ci_.lo, ci_.hi));
            }
            table[ni].push(ci_);
            counts[ni].push(xs.len());
            medians[ni].push(median(xs));
        }
        series.push(BandSeries {
            name: format!("C = {c}"),
            points,
        });
    }
    let plot_title = format!("Average covariance vs fleet size{}", combo.plot_title);
    let y_label = "mean avg tr(P) (m² + m²/s², log scale)";
    line_band_svg(
        &v.out.join(format!("covariance{suffix}.svg")),
        &plot_title,
        "fleet size N",
        y_label,
        &series,
        true,
    )
    .map_err(other)?;
    let labels = point_labels(&series, &counts, &medians, &m.agents);
    let mut doc = Document::new();
    doc.heading(2, format!("Average covariance vs fleet size{title}"))
        .paragraph(format!(
            "Mean over missions of the average fused tr(P) (MODEL.md §9) with 95 % percentile-bootstrap intervals ({} resamples, seeded), and the median over missions beside it.",
            stats::RESAMPLES
        ))
        .chart(
            "covariance vs fleet size",
            format!("covariance{suffix}.svg"),
            Chart::bands(&plot_title, "fleet size N", y_label, &series, true, Some(&labels)),
        )
        .table(v.grid_table(|ci, ni| {
            format!(
                "{}; median {} (n={})",
                fmt_ci(&table[ni][ci]),
                sig(medians[ni][ci]),
                counts[ni][ci]
            )
        }))
        .paragraph(
            "Median avg tr(P) per cell (robust to the few missions whose fleet lost a target, which dominate the mean):",
        )
        .table(v.grid_table(|ci, ni| sig(medians[ni][ci])));
    doc.extend(lost_share_of_mean(v, combo, shows));
    Ok(doc)
}

/// The share of each cell's summed avg tr(P) from missions with lost
/// target-steps, and the sentence naming the cells where it exceeds half.
fn lost_share_of_mean(v: &View, combo: &Combo, shows: &mut Vec<String>) -> Document {
    let m = &v.grid;
    let mut dominated = Vec::new();
    let mut with_data = 0usize;
    let mut shares = vec![vec![f64::NAN; m.castaways.len()]; m.agents.len()];
    for (ci, &c) in m.castaways.iter().enumerate() {
        for (ni, &n) in m.agents.iter().enumerate() {
            let cell = v.cell(&combo.fi, ci, ni);
            let finite_sum = |lost_only: bool| -> f64 {
                cell.iter()
                    .filter(|o| !lost_only || o.lost_fraction > 0.0)
                    .map(|o| o.avg_trace)
                    .filter(|x| x.is_finite())
                    .sum()
            };
            let (total, lost) = (finite_sum(false), finite_sum(true));
            if total > 0.0 {
                with_data += 1;
                shares[ni][ci] = 100.0 * lost / total;
                if lost > 0.5 * total {
                    dominated.push((c, n));
                }
            }
        }
    }
    shows.push(claims::dominance_sentence(
        &dominated,
        with_data,
        &m.agents,
        &combo.prose_title,
    ));
    let mut doc = Document::new();
    doc.paragraph(
        "Share of each cell's summed avg tr(P) that comes from missions with lost target-steps (above 50 %: the mean measures losses, read the median):",
    )
    .table(v.grid_table(|ci, ni| {
        if shares[ni][ci].is_finite() {
            format!("{} %", sig(shares[ni][ci]))
        } else {
            "–".to_string()
        }
    }));
    doc
}

/// Reductions N=1→2 and 2→3 (paired by seed index), per castaway count and
/// pooled, with their sentences.
fn reductions_section(v: &View, combo: &Combo, shows: &mut Vec<String>) -> Document {
    let m = &v.grid;
    let fi = &combo.fi;
    let mut doc = Document::new();
    let steps: Vec<(u64, u64)> = [(1u64, 2u64), (2, 3)]
        .into_iter()
        .filter(|(a, b)| m.agents.contains(a) && m.agents.contains(b))
        .collect();
    if steps.is_empty() {
        return doc;
    }
    let mut header = vec!["C".to_string()];
    for (a, b) in &steps {
        header.extend([
            format!("N={a}→{b}: mean"),
            "median".into(),
            "lost share".into(),
        ]);
    }
    let mut t = Table::new(header);
    let mut pooled: Vec<Vec<(&Obs, &Obs)>> = vec![Vec::new(); steps.len()];
    for (ci, &c) in m.castaways.iter().enumerate() {
        let mut row = vec![c.to_string()];
        for (s, (a, b)) in steps.iter().enumerate() {
            let ia = m.agents.iter().position(|x| x == a).unwrap_or(0);
            let ib = m.agents.iter().position(|x| x == b).unwrap_or(0);
            let pairs: Vec<(&Obs, &Obs)> = match (v.seeds(fi, ci, ia), v.seeds(fi, ci, ib)) {
                (Some(ma), Some(mb)) => ma
                    .iter()
                    .filter_map(|(i, oa)| mb.get(i).map(|ob| (oa, ob)))
                    .collect(),
                _ => Vec::new(),
            };
            pooled[s].extend(&pairs);
            let label = format!("reduction C={c} {a}->{b} {fi:?}");
            row.extend(reduction_cells(
                &PairedReduction::of(&pairs, &label),
                pairs.len(),
            ));
        }
        t.row(row);
    }
    let mut all = vec!["all".to_string()];
    for (s, (a, b)) in steps.iter().enumerate() {
        let pairs = &pooled[s];
        let r = PairedReduction::of(pairs, &format!("reduction all {a}->{b} {fi:?}"));
        all.extend(reduction_cells(&r, pairs.len()));
        if pairs.is_empty() {
            continue;
        }
        shows.push(claims::reduction_sentence(
            &ReductionFigures {
                from: *a,
                to: *b,
                pairs: pairs.len(),
                mean: r.mean,
                median: r.median,
                lost_from: r.lost_from,
                lost_to: r.lost_to,
            },
            &combo.prose_title,
            if *a == 1 {
                "about 87 %"
            } else {
                "a further 10 %"
            },
        ));
    }
    t.row(all);
    doc.paragraph(format!(
        "Reductions from N to N+1 drones{}, paired by seed index, each with its 95 % paired-bootstrap interval: of the mean average covariance, `1 − mean(N+1)/mean(N)` \
         (paper: about 87 % for N=1→2, a further 10 % for N=2→3); of the median, `1 − median(N+1)/median(N)`; and the share of target-steps lost at N and at N+1 \
         with the change in percentage points. A mean reduction far from the median one means the mean is dominated by a few missions that lost a castaway.",
        combo.title
    ))
    .table(t);
    doc
}

/// The three cells of one reduction: mean, median, lost share (`–` without pairs).
fn reduction_cells(r: &PairedReduction, pairs: usize) -> [String; 3] {
    if pairs == 0 {
        return ["–".into(), "–".into(), "–".into()];
    }
    [
        format!("{} %", fmt_ci(&r.mean)),
        format!("{} %", fmt_ci(&r.median)),
        format!(
            "{} % → {} % ({} pp) (pairs {pairs})",
            sig(r.lost_from),
            sig(r.lost_to),
            fmt_ci(&r.lost_change),
        ),
    ]
}

/// RMSE, NEES and floor ratio per cell.
fn tracking_section(v: &View, combo: &Combo) -> Document {
    let mut doc = Document::new();
    doc.heading(3, format!("RMSE, NEES and floor ratio{}", combo.title))
        .paragraph(
            "Mean fused 2-D position RMSE (m) / median RMSE (m) / mean position NEES (ideal 2) / mean `avg tr(P) / Riccati floor`, per cell.",
        )
        .table(v.grid_table(|ci, ni| {
            let cell = v.cell(&combo.fi, ci, ni);
            let avg = |f: &dyn Fn(&Obs) -> f64| {
                stats::mean(
                    &cell
                        .iter()
                        .map(|o| f(o))
                        .filter(|x| x.is_finite())
                        .collect::<Vec<_>>(),
                )
            };
            format!(
                "{} / {} / {} / {}",
                sig(avg(&|o| o.rmse)),
                sig(median(cell.iter().map(|o| o.rmse).collect())),
                sig(avg(&|o| o.nees)),
                sig(avg(&|o| o.floor_ratio))
            )
        }));
    doc
}

/// Anonymous detections: identity switches, wrong associations and losses
/// with and without labels, per cell.
fn association_section(v: &View, combo: &Combo) -> Document {
    let mut doc = Document::new();
    doc.heading(3, format!("Data association{}", combo.title))
        .paragraph(
            "Missions with anonymous detections (`detection.identity = \"unknown\"`, README \"Clutter and data association\"): \
             mean identity switches per mission with a 95 % percentile-bootstrap interval / mean share of the track updates' \
             detection weight on a wrong detection / missions ending with a lost castaway by label (`lost_final`) and \
             whatever the label (`lost_final_unlabelled`) / mean false alarms per mission, per cell.",
        )
        .table(v.grid_table(|ci, ni| {
            let cell = v.cell(&combo.fi, ci, ni);
            let rows: Vec<(u64, Option<&super::RunAssociation>)> = cell
                .iter()
                .map(|o| (o.lost_final, o.association.as_ref()))
                .collect();
            let label = format!("association switches {}{ci}{ni}", combo.name());
            let Some(a) = super::AssociationSummary::of(&rows, &label) else {
                return "known identities".to_string();
            };
            format!(
                "{} [{}, {}] / {} / {} and {} of {} / {}",
                sig(a.switches.estimate),
                sig(a.switches.lo),
                sig(a.switches.hi),
                sig(a.wrong_share),
                a.lost_by_label,
                a.lost_unlabelled,
                a.missions,
                sig(a.false_alarms),
            )
        }));
    doc
}

/// Track loss and GOSPA per cell, with the sentences on losses and on the
/// solver's own plans.
fn losses_section(v: &View, combo: &Combo, shows: &mut Vec<String>) -> Document {
    let m = &v.grid;
    let mut lost_cells = Vec::new();
    for (ci, &c) in m.castaways.iter().enumerate() {
        for (ni, &n) in m.agents.iter().enumerate() {
            let cell = v.cell(&combo.fi, ci, ni);
            lost_cells.push(CellLosses {
                castaways: c,
                agents: n,
                lost: cell.iter().filter(|o| o.lost_final > 0).count(),
                missions: cell.len(),
            });
        }
    }
    shows.push(claims::losses_sentence(&lost_cells, &combo.prose_title));
    let every: Vec<&Obs> =
        v.g.iter()
            .filter(|((f, _, _), _)| *f == combo.fi)
            .flat_map(|(_, m)| m.values())
            .collect();
    shows.push(claims::own_plans_sentence(
        &m.solver.name,
        every.iter().map(|o| o.solves).sum(),
        every.iter().map(|o| o.fallbacks).sum(),
        &combo.prose_title,
    ));
    let mut doc = Document::new();
    doc.heading(3, format!("Track loss and GOSPA{}", combo.title))
        .paragraph(format!(
            "Per cell: missions whose final step has a lost castaway (fused tr(P_xy) > {} m² or position error > {} m) of the missions; \
             the mean share of target-steps lost; the mean / median over missions of the mission's mean GOSPA (m; c = {} m, p = {}, α = 2) between estimated and true positions.",
            LOST_TRACE_XY_M2, LOST_ERROR_M, GOSPA_C_M, GOSPA_P,
        ))
        .table(v.grid_table(|ci, ni| losses_cell(&v.cell(&combo.fi, ci, ni))));
    doc
}

/// A cell of the track-loss table.
fn losses_cell(cell: &[&Obs]) -> String {
    if cell.is_empty() {
        return "–".to_string();
    }
    let finite = |f: &dyn Fn(&Obs) -> f64| {
        cell.iter()
            .map(|o| f(o))
            .filter(|x| x.is_finite())
            .collect::<Vec<_>>()
    };
    format!(
        "lost at end {} of {}; {} % lost; GOSPA {} / {}",
        cell.iter().filter(|o| o.lost_final > 0).count(),
        cell.len(),
        sig(100.0 * stats::mean(&finite(&|o| o.lost_fraction))),
        sig(stats::mean(&finite(&|o| o.gospa))),
        sig(median(finite(&|o| o.gospa))),
    )
}

/// One fleet size's pooled separations (all castaway counts).
#[derive(Default)]
struct Separations {
    bins: BTreeMap<usize, u64>,
    counted: u64,
    below: u64,
    missions_below: u64,
    fallbacks: u64,
    smallest: Option<f64>,
}

impl Separations {
    fn of(missions: &[&Obs]) -> Separations {
        let mut s = Separations::default();
        for o in missions {
            s.counted += o.steps_counted;
            s.below += o.violations;
            s.fallbacks += o.fallbacks;
            if o.violations > 0 {
                s.missions_below += 1;
            }
            if let Some(d) = o.min_sep {
                s.smallest = Some(s.smallest.map_or(d, |x: f64| x.min(d)));
            }
            for &(b, c) in &o.bins {
                *s.bins.entry(b).or_insert(0) += c;
            }
            if o.overflow > 0 {
                let b = (SEPARATION_MAX_M / SEPARATION_BIN_M).round() as usize;
                *s.bins.entry(b).or_insert(0) += o.overflow;
            }
        }
        s
    }

    /// The ECDF curve: small samples exactly (bin centres), large ones by
    /// [`ECDF_POINTS`] quantiles.
    fn ecdf(&self, n: u64) -> (String, Vec<f64>) {
        let b: Vec<(usize, u64)> = self.bins.iter().map(|(&k, &c)| (k, c)).collect();
        let total: u64 = b.iter().map(|x| x.1).sum();
        let m = total.min(ECDF_POINTS as u64) as usize;
        let name = if m as u64 == total {
            format!("N = {n}")
        } else {
            format!("N = {n}, {total} steps as {m} quantiles")
        };
        (name, stats::histogram_quantiles(&b, SEPARATION_BIN_M, m))
    }
}

/// Inter-agent separation: the ECDF plot, counts per fleet size and the
/// total below `d_t`, with its sentence.
fn separation_section(v: &View, combo: &Combo, shows: &mut Vec<String>) -> Result<Document, Error> {
    let collision = v.collision;
    let mut t = Table::new([
        "N".to_string(),
        "step minima".into(),
        format!("below {collision} m"),
        "missions with any below".into(),
        "smallest (m)".into(),
        "fallbacks".into(),
    ]);
    let mut ecdf = Vec::new();
    let (mut total_below, mut total_counted) = (0u64, 0u64);
    for (ni, &n) in v.grid.agents.iter().enumerate() {
        let missions: Vec<&Obs> = (0..v.grid.castaways.len())
            .flat_map(|ci| v.cell(&combo.fi, ci, ni))
            .collect();
        if n < 2 || missions.is_empty() {
            continue;
        }
        let s = Separations::of(&missions);
        total_below += s.below;
        total_counted += s.counted;
        t.row([
            n.to_string(),
            s.counted.to_string(),
            s.below.to_string(),
            s.missions_below.to_string(),
            sig(s.smallest.unwrap_or(f64::INFINITY)),
            s.fallbacks.to_string(),
        ]);
        ecdf.push(s.ecdf(n));
    }
    if total_counted > 0 {
        shows.push(claims::separation_sentence(
            total_below,
            total_counted,
            collision,
            &combo.prose_title,
        ));
    }
    let plot_title = format!(
        "Minimum inter-agent separation per step{}",
        combo.plot_title
    );
    ecdf_svg(
        &v.out.join(format!("separation{}.svg", combo.suffix)),
        &plot_title,
        "separation (m)",
        &ecdf,
        Some(collision),
    )
    .map_err(other)?;
    let mut doc = Document::new();
    doc.heading(2, format!("Inter-agent separation{}", combo.title))
        .paragraph(format!(
            "Empirical CDF of the per-step minimum inter-agent distance (steps 0..=T, all C pooled; from the 0.1 m histograms of `separations.csv`), with d_t = {collision} m."
        ))
        .chart(
            "separation ECDF",
            format!("separation{}.svg", combo.suffix),
            Chart::ecdf(&plot_title, "separation (m)", &ecdf, Some(collision)),
        )
        .table(t)
        .paragraph(format!(
            "**{total_below}** of {total_counted} per-step minimum separations are below {collision} m (paper: none)."
        ));
    Ok(doc)
}

/// Solve times per fleet size (wall clock, from `timing.csv`).
fn solve_time_section(v: &View, combo: &Combo) -> Document {
    let mut t = Table::new([
        "N",
        "missions",
        "median of mission medians (µs)",
        "median p99 (µs)",
        "max (µs)",
        "deadline misses (> dt)",
        "mean mission wall (s)",
    ]);
    for (ni, &n) in v.grid.agents.iter().enumerate() {
        let missions: Vec<&Obs> = (0..v.grid.castaways.len())
            .flat_map(|ci| v.cell(&combo.fi, ci, ni))
            .collect();
        if missions.is_empty() {
            continue;
        }
        let med = |f: &dyn Fn(&Obs) -> f64| median(missions.iter().map(|o| f(o)).collect());
        let max = missions.iter().map(|o| o.max_us).fold(f64::NAN, f64::max);
        t.row([
            n.to_string(),
            missions.len().to_string(),
            sig(med(&|o| o.median_us)),
            sig(med(&|o| o.p99_us)),
            sig(max),
            missions
                .iter()
                .map(|o| o.deadline_misses)
                .sum::<u64>()
                .to_string(),
            sig(stats::mean(
                &missions.iter().map(|o| o.wall_s).collect::<Vec<_>>(),
            )),
        ]);
    }
    let mut doc = Document::new();
    doc.heading(
        3,
        format!(
            "Solve time per fleet size{} (from `timing.csv`, wall clock)",
            combo.title
        ),
    )
    .table(t);
    doc
}

/// Missions per core-second and per CPU-second over every mission of the
/// report (an empty list when no mission has a wall time, as report.md
/// always had).
fn throughput(v: &View, keys: &KeyMap) -> Result<Document, Error> {
    let timing: BTreeMap<RowKey, RunTiming> = v.store.read(super::TIMING_FILE)?;
    let mut kept = Vec::new();
    for (k, t) in timing {
        if keys.map(&k)?.is_some() {
            kept.push(t);
        }
    }
    let walls: Vec<f64> = kept
        .iter()
        .map(|t| t.wall_s)
        .filter(|x| x.is_finite())
        .collect();
    let total_wall: f64 = walls.iter().sum();
    let mut items = Vec::new();
    if total_wall > 0.0 {
        items.push(format!(
            "per core: {} missions / {} s of mission wall time = **{} missions per core-second** (every mission of this report, whichever machine ran it)",
            walls.len(),
            sig(total_wall),
            sig(walls.len() as f64 / total_wall)
        ));
    }
    let cpus: Vec<f64> = kept
        .iter()
        .filter_map(|t| t.cpu_s)
        .filter(|x| x.is_finite())
        .collect();
    let total_cpu: f64 = cpus.iter().sum();
    if total_cpu > 0.0 {
        items.push(format!(
            "CPU: {} missions / {} s of mission thread CPU time = **{} missions per CPU-second**; CPU over wall time of the missions {} (below 1 when the machine was shared)",
            cpus.len(),
            sig(total_cpu),
            sig(cpus.len() as f64 / total_cpu),
            sig(total_cpu / total_wall)
        ));
    }
    let mut doc = Document::new();
    doc.heading(2, "Throughput").list(items);
    Ok(doc)
}

/// The list of the folder's files.
fn files_section() -> Document {
    let mut doc = Document::new();
    doc.heading(2, "Files").list([
        "`runs.csv`: one row per mission, deterministic figures only (byte-identical however the sweep was split)",
        "`timing.csv`: wall-clock figures of the same missions (solve wall-time distribution and solve thread-CPU median and p99 in µs, deadline misses against dt, mission wall and thread CPU time)",
        "`separations.csv`: per mission, the histogram of per-step minimum separations (`bin:count`, bin b = [0.1·b, 0.1·(b+1)) m; `overflow` ≥ 50 m)",
        "`manifest.json`: the experiment (base scenario text, solver configuration, seeds, grid)",
        "`environments.json`: every environment (build and machine) that made rows here, by the id in the `env` column of `timing.csv`",
        "`cells/*.toml`: each cell's scenario, for `castaway run --seed`",
        "`index.html`: this report as a page (sortable, filterable tables; plots embedded)",
    ]);
    doc
}

/// Regenerates the report of a sweep folder from its files (used by `merge`).
///
/// # Errors
/// As [`write_report`].
pub fn report_from_store(out: &Path, manifest: &SweepManifest, store: &Store) -> Result<(), Error> {
    write_cells(out, manifest, &manifest.base())?;
    write_report(out, manifest, store, &Selection::default())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(fields: Vec<(String, Vec<toml::Value>)>) -> SweepManifest {
        SweepManifest {
            kind: "sweep".into(),
            castaway_version: "0".into(),
            code_hash: String::new(),
            name: "t".into(),
            description: String::new(),
            scenario_file: "b.toml".into(),
            scenario_text: String::new(),
            solver: SolverConfig::resolve("greedy", Path::new("nonexistent")).unwrap(),
            master_seed: 7,
            seeds: 3,
            steps: Some(20),
            castaways_from_grid: true,
            agents_from_grid: true,
            castaways: vec![3, 4],
            agents: vec![1, 2],
            fields,
        }
    }

    #[test]
    fn cells_and_keys_round_trip() {
        let m = manifest(vec![(
            "fleet.placement_radius".into(),
            vec![toml::Value::Float(5.0), toml::Value::Float(10.0)],
        )]);
        let cells = m.cells();
        assert_eq!(cells.len(), 8);
        assert_eq!(m.cell_stem(&cells[1]), "C3-N1-v1");
        for cell in &cells {
            for i in 0..m.seeds {
                let k = m.key_cells(cell, i);
                assert_eq!(m.parse_key(&k), Some(m.row_key(cell, i)));
            }
        }
        // Outside the grid.
        let mut k = m.key_cells(&cells[0], 0);
        k[0] = "9".into();
        assert_eq!(m.parse_key(&k), None);
        let mut k = m.key_cells(&cells[0], 3);
        k[3] = "3".into();
        assert_eq!(m.parse_key(&k), None);
    }

    #[test]
    fn seeds_are_shared_by_cells_and_distinct_by_index() {
        let m = manifest(Vec::new());
        assert_ne!(m.seed(0), m.seed(1));
        assert_eq!(m.seed(2), derive_seed(7, "i=2") & SEED_MASK);
        assert!((0..100).all(|i| m.seed(i) <= i64::MAX as u64));
    }

    #[test]
    fn reduction_of_paired_medians() {
        // Medians 20 → 2 (the outlier 1000 → 900 moves the mean, not the median).
        let (from, to) = (vec![10.0, 20.0, 1000.0], vec![1.0, 2.0, 900.0]);
        let r = stats::median_reduction_ci(&from, &to, "t");
        assert!((r.estimate - 0.9).abs() < 1e-9);
        assert!(r.lo <= r.estimate && r.estimate <= r.hi);
        assert!(stats::median_reduction_ci(&[], &[], "t").estimate.is_nan());
    }

    #[test]
    fn reduction_of_paired_means() {
        let pairs = vec![(10.0, 1.0), (20.0, 3.0)];
        let r = reduction(&pairs, "x");
        assert!((r.estimate - (100.0 * (1.0 - 4.0 / 30.0))).abs() < 1e-9);
        assert!(r.lo <= r.estimate && r.estimate <= r.hi);
    }
}
