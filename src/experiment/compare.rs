//! `castaway compare`: scenarios × solvers × seeds, every solver on the same
//! scenarios and seeds (REPORTING.md "Paired comparisons").
//!
//! Seed index 0 of a scenario flies its own `seeds.master` and index i ≥ 1
//! a seed derived from it ([`super::indexed_seed`]), so two solvers on one
//! scenario and index meet the same castaways, drones, sea and measurement
//! noise draws (common random numbers, see [`crate::rng`]), and two scenarios
//! that differ only in their seed never fly the same mission. The report gives,
//! per scenario and solver, the tracking quality of MODEL.md §9, paired ratios
//! to a reference solver with seeded bootstrap intervals, the solve-time
//! distribution (min/median/p95/p99/max, deadline misses against `dt`), the
//! shifted geometric mean of the mean per-solve time as a ratio to the best
//! solver, and plots (quality per solver, solve-time distribution, performance
//! profile over missions on the median solve time), written as `report.md`
//! and as `index.html` (the same document, [`super::write_document`]).

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::stats;
use super::{
    arg_error, columns, fmt_ci, other, read_manifest, resolve_jobs, row_cells, run_parallel, sig,
    write_manifest, BaseScenario, EnvCell, FileSpec, KeyPart, LoadReport, MissionSeed, MissionSize,
    RowKey, RunFigures, RunTiming, SeedRange, Store,
};
use crate::error::Error;
use crate::metrics::{GOSPA_C_M, GOSPA_P, LOST_ERROR_M, LOST_TRACE_XY_M2};
use crate::planners::SolverConfig;
use crate::report::chart::{Chart, LabelledGroup};
use crate::report::claims::{self, PairedFigures, SolverFigures, MIN_PAIRS};
use crate::report::document::{Document, Table};
use crate::report::markdown::{md_code, md_text};
use crate::report::plots::{
    covariance_by_solver, draw_covariance_by_solver, write_paths_side_by_side,
    COVARIANCE_BY_SOLVER_Y,
};
use crate::scenario::ScenarioError;
use crate::verdict::StatusClass;

/// `castaway compare` arguments.
#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Scenario files, or folders whose `*.toml` files are all taken (comma-separated or repeated).
    #[arg(long, required = true, num_args = 1.., value_delimiter = ',')]
    pub scenarios: Vec<PathBuf>,
    /// Solvers (names or files, comma-separated), e.g. `bnb,greedy,centroid`.
    #[arg(long, required = true, value_delimiter = ',')]
    pub solvers: Vec<String>,
    /// Seed indices: `A..B` (B excluded), `A..=B` or `A`. Index 0 flies each
    /// scenario's own `seeds.master`, index i ≥ 1 a seed derived from it and i.
    #[arg(long, default_value = "0..10")]
    pub seeds: String,
    /// Overrides every scenario's `time.steps`.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Reference solver of the paired ratios (default: the first of --solvers).
    #[arg(long)]
    pub reference: Option<String>,
    /// Output folder.
    #[arg(long, default_value = "out/compare")]
    pub out: PathBuf,
    /// Worker threads (default: available cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Recompute missions already present in the output folder.
    #[arg(long)]
    pub rerun: bool,
    /// Folder of named solver configurations.
    #[arg(long, default_value = "solvers")]
    pub solvers_dir: PathBuf,
}

/// A scenario of a comparison, by name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioEntry {
    pub file: String,
    pub text: String,
}

/// `manifest.json` of a comparison folder: every scenario and solver whose
/// missions it holds (a later run in the same folder may add more).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompareManifest {
    pub kind: String,
    pub castaway_version: String,
    /// The code fingerprint of the build that wrote the rows
    /// ([`crate::fingerprint`]; empty in folders written before it existed).
    #[serde(default)]
    pub code_hash: String,
    pub steps: Option<u64>,
    pub reference: String,
    pub scenarios: BTreeMap<String, ScenarioEntry>,
    pub solvers: BTreeMap<String, SolverConfig>,
}

impl CompareManifest {
    /// Whether `other`'s rows can live in the same folder: same version and
    /// steps, and the same text or configuration for every shared name.
    pub fn compatible(&self, other: &CompareManifest) -> Result<(), String> {
        if self.kind != other.kind || self.castaway_version != other.castaway_version {
            return Err(format!(
                "castaway version ({} here, {} there)",
                self.castaway_version, other.castaway_version
            ));
        }
        if self.code_hash != other.code_hash {
            let shown = |h: &str| {
                if h.is_empty() {
                    "none".to_string()
                } else {
                    h.to_string()
                }
            };
            return Err(format!(
                "code fingerprint ({} here, {} there)",
                shown(&self.code_hash),
                shown(&other.code_hash)
            ));
        }
        if self.steps != other.steps {
            return Err("--steps".into());
        }
        for (k, v) in &self.scenarios {
            if other.scenarios.get(k).is_some_and(|o| o.text != v.text) {
                return Err(format!("scenario `{k}`"));
            }
        }
        for (k, v) in &self.solvers {
            if other.solvers.get(k).is_some_and(|o| o != v) {
                return Err(format!("solver `{k}`"));
            }
        }
        Ok(())
    }

    /// The union of two compatible manifests (`self` wins the reference).
    pub fn union(&self, other: &CompareManifest) -> CompareManifest {
        let mut m = self.clone();
        for (k, v) in &other.scenarios {
            m.scenarios.entry(k.clone()).or_insert_with(|| v.clone());
        }
        for (k, v) in &other.solvers {
            m.solvers.entry(k.clone()).or_insert_with(|| v.clone());
        }
        m
    }

    pub fn key_columns() -> Vec<String> {
        vec!["scenario".into(), "solver".into(), "seed".into()]
    }

    /// Whether some scenario has anonymous detections (`runs.csv` then has
    /// the [`super::RunAssociation`] columns).
    pub fn anonymous(&self) -> bool {
        self.scenarios
            .values()
            .any(|s| super::anonymous_scenario(&s.text))
    }

    pub fn file_specs(&self) -> Vec<FileSpec> {
        let key = Self::key_columns();
        let mut timing = key.clone();
        timing.extend(columns::<RunTiming>());
        timing.extend(columns::<EnvCell>());
        let mut runs = key;
        runs.extend(columns::<MissionSeed>());
        runs.extend(columns::<MissionSize>());
        runs.extend(columns::<RunFigures>());
        if self.anonymous() {
            runs.extend(columns::<super::RunAssociation>());
        }
        vec![
            FileSpec::new(super::TIMING_FILE, timing),
            FileSpec::new("runs.csv", runs),
        ]
    }

    pub fn parse_key(&self, cells: &[String]) -> Option<RowKey> {
        if cells.len() != 3
            || !self.scenarios.contains_key(&cells[0])
            || !self.solvers.contains_key(&cells[1])
        {
            return None;
        }
        let seed: u64 = cells[2].parse().ok()?;
        Some(vec![
            KeyPart::S(cells[0].clone()),
            KeyPart::S(cells[1].clone()),
            KeyPart::N(seed),
        ])
    }

    /// Opens a folder's store with this comparison's key.
    ///
    /// # Errors
    /// See [`Store::load`].
    pub fn open_store(&self, dir: &Path, fresh: bool) -> Result<(Store, LoadReport), Error> {
        Store::load(dir, self.file_specs(), 3, &|k| self.parse_key(k), fresh)
    }
}

/// Expands `--scenarios`: files as given, folders to their `*.toml` files in name order.
fn scenario_files(specs: &[PathBuf]) -> Result<Vec<PathBuf>, Error> {
    let mut out = Vec::new();
    for p in specs {
        if p.is_dir() {
            let mut files: Vec<PathBuf> = fs::read_dir(p)
                .map_err(|e| arg_error("--scenarios", format!("{}: {e}", p.display())))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.is_file() && f.extension().is_some_and(|x| x == "toml"))
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(arg_error(
                    "--scenarios",
                    format!("folder {} holds no *.toml file", p.display()),
                ));
            }
            out.extend(files);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

struct Task<'a> {
    scenario: &'a str,
    base: &'a BaseScenario,
    solver: &'a SolverConfig,
    seed: u64,
    master_seed: u64,
    overrides: Vec<(String, toml::Value)>,
}

impl Task<'_> {
    fn key(&self) -> RowKey {
        vec![
            KeyPart::S(self.scenario.to_string()),
            KeyPart::S(self.solver.name.clone()),
            KeyPart::N(self.seed),
        ]
    }
}

/// `castaway compare`.
///
/// # Errors
/// Input errors (exit 2) for bad scenarios, solvers or arguments; I/O and backend errors.
pub fn run(args: &CompareArgs) -> Result<(), Error> {
    let seeds = SeedRange::parse(&args.seeds, "--seeds")?;
    if seeds.end - 1 > i64::MAX as u64 {
        return Err(arg_error(
            "--seeds",
            "seeds must be at most 2^63 − 1 (a TOML integer)",
        ));
    }
    let jobs = resolve_jobs(args.jobs)?;
    if let Some(s) = args.steps {
        crate::scenario::Validator {
            file: "command line",
        }
        .count_u64("--steps", s, 1, crate::scenario::MAX_STEPS)?;
    }
    let files = scenario_files(&args.scenarios)?;
    let mut scenarios: Vec<(String, BaseScenario)> = Vec::new();
    let mut own_seeds: BTreeMap<String, u64> = BTreeMap::new();
    for f in &files {
        let base = BaseScenario::read(f)?;
        let loaded = base.load(&[])?;
        let name = loaded.scenario.name.clone();
        own_seeds.insert(name.clone(), loaded.scenario.seeds.master);
        if scenarios.iter().any(|(n, _)| *n == name) {
            return Err(arg_error(
                "--scenarios",
                format!("two scenarios are named `{name}` (set `name` in one of them)"),
            ));
        }
        scenarios.push((name, base));
    }
    let mut solvers: Vec<SolverConfig> = Vec::new();
    for s in &args.solvers {
        let cfg = SolverConfig::resolve_option(s, &args.solvers_dir, "--solvers")?;
        if solvers.iter().any(|c| c.name == cfg.name) {
            return Err(arg_error(
                "--solvers",
                format!("solver `{}` is listed twice", cfg.name),
            ));
        }
        solvers.push(cfg);
    }
    let reference = match &args.reference {
        Some(r) => {
            if !solvers.iter().any(|c| &c.name == r) {
                return Err(arg_error(
                    "--reference",
                    format!("`{r}` is not one of --solvers"),
                ));
            }
            r.clone()
        }
        None => solvers[0].name.clone(),
    };
    let step_override: Vec<(String, toml::Value)> = args
        .steps
        .map(|s| vec![("time.steps".to_string(), super::int_value(s))])
        .unwrap_or_default();
    // Every scenario must load on every seed's first draw before anything runs.
    for (name, base) in &scenarios {
        let mut o = step_override.clone();
        let seed = super::indexed_seed(own_seeds[name], seeds.start);
        o.push(("seeds.master".into(), super::int_value(seed)));
        base.load(&o)?;
    }

    let manifest = CompareManifest {
        kind: "compare".into(),
        castaway_version: env!("CARGO_PKG_VERSION").into(),
        code_hash: crate::fingerprint::code_hash(),
        steps: args.steps,
        reference,
        scenarios: scenarios
            .iter()
            .map(|(n, b)| {
                (
                    n.clone(),
                    ScenarioEntry {
                        file: b.file.clone(),
                        text: b.text.clone(),
                    },
                )
            })
            .collect(),
        solvers: solvers
            .iter()
            .map(|s| (s.name.clone(), s.clone()))
            .collect(),
    };
    let old: Option<CompareManifest> = read_manifest(&args.out)?;
    // Files written with other columns (an older castaway) cannot be resumed:
    // refused by the store, or discarded with --rerun.
    let stale = args.rerun && !Store::stale_files(&args.out, &manifest.file_specs())?.is_empty();
    let (manifest, fresh) = match &old {
        Some(_) if stale => (manifest, true),
        Some(m) => match manifest.compatible(m) {
            Ok(()) => (manifest.union(m), false),
            Err(what) if args.rerun => {
                let _ = what;
                (manifest, true)
            }
            Err(what) => {
                return Err(Error::Input(ScenarioError::invalid(
                    &args.out.join("manifest.json").display().to_string(),
                    &what,
                    "differs from the results already in this folder: use another --out, or --rerun to discard them",
                )))
            }
        },
        None => (manifest, false),
    };
    let (mut store, loaded) = manifest.open_store(&args.out, fresh)?;

    let mut tasks = Vec::new();
    for (name, base) in &scenarios {
        for solver in &solvers {
            for seed in seeds.start..seeds.end {
                let mut o = step_override.clone();
                let master_seed = super::indexed_seed(own_seeds[name], seed);
                o.push(("seeds.master".into(), super::int_value(master_seed)));
                tasks.push(Task {
                    scenario: name,
                    base,
                    solver,
                    seed,
                    master_seed,
                    overrides: o,
                });
            }
        }
    }
    if args.rerun {
        for t in &tasks {
            store.forget(&t.key());
        }
    }
    let planned = tasks.len();
    tasks.retain(|t| !store.contains(&t.key()));
    let skipped = planned - tasks.len();

    write_manifest(&args.out, &manifest)?;
    let current = crate::environment::Current::collect();
    let env_cell = EnvCell {
        env: current.id.clone(),
    };
    if !tasks.is_empty() {
        super::register_environment(&args.out, &current)?;
    }
    store.begin()?;
    let start = Instant::now();
    let mut ran = 0usize;
    let anonymous = manifest.anonymous();
    // External planners log to <out>/logs; their children serve every mission.
    let planners = crate::planners::PlannerEnv::new(Some(args.out.join("logs")));
    let result = run_parallel(
        &tasks,
        jobs,
        "compare",
        |t: &Task| t.base.run_in(&t.overrides, t.solver, &planners),
        |t: &Task, run| {
            let key = vec![
                t.scenario.to_string(),
                t.solver.name.clone(),
                t.seed.to_string(),
            ];
            let timing = row_cells(&key, &[&run.timing(), &env_cell])?;
            let seed = MissionSeed {
                master_seed: t.master_seed,
            };
            let row = if anonymous {
                row_cells(
                    &key,
                    &[&seed, &run.size(), &run.figures(), &run.association()],
                )?
            } else {
                row_cells(&key, &[&seed, &run.size(), &run.figures()])?
            };
            store.append(t.key(), vec![timing, row])?;
            ran += 1;
            Ok(())
        },
    );
    let elapsed = start.elapsed().as_secs_f64();
    store.write_canonical()?;
    if ran > 0 {
        super::prune_environments(&args.out, &store)?;
    }
    result?;
    let order: Vec<String> = solvers.iter().map(|s| s.name.clone()).collect();
    // The report's mission view flies missions again: external planners need
    // the folders their solver files were read from, which manifest.json
    // does not hold (the configurations compare equal).
    let mut manifest = manifest;
    for s in &solvers {
        manifest.solvers.insert(s.name.clone(), s.clone());
    }
    write_report(&args.out, &manifest, &store, &order, jobs, &planners)?;
    drop(planners); // shuts the external planners down
    println!(
        "compare: ran {ran} missions, skipped {skipped} already present{} in {elapsed:.1} s on {jobs} threads; {} missions in {}",
        if loaded.dropped > 0 {
            format!(" (dropped {} incomplete rows)", loaded.dropped)
        } else {
            String::new()
        },
        store.len(),
        args.out.join("report.md").display()
    );
    Ok(())
}

/// The "External planners" section, from the rows: for each solver whose
/// missions recorded the protocol's share of their solves
/// (`solve_pipe_median_us` of `timing.csv`), the median over its missions of
/// that per-mission median beside the median solve wall time. The null
/// round trips each run measures to estimate it are printed on the terminal
/// only (they are this invocation's, not the rows').
fn external_section(v: &View) -> Document {
    let mut doc = Document::new();
    let mut t = Table::new([
        "solver",
        "missions",
        "protocol µs per solve (median)",
        "solve wall µs (median)",
        "protocol share",
    ]);
    for s in &v.solvers {
        let obs: Vec<&Obs> = v
            .scenarios
            .iter()
            .filter_map(|sc| v.missions(sc, s))
            .flat_map(|m| m.values())
            .collect();
        let pipe: Vec<f64> = obs
            .iter()
            .filter_map(|o| o.timing.solve_pipe_median_us)
            .collect();
        if pipe.is_empty() {
            continue;
        }
        let wall: Vec<f64> = obs.iter().map(|o| o.timing.solve_median_us).collect();
        let (p, w) = (median(pipe.clone()), median(wall));
        t.row([
            md_code(s),
            pipe.len().to_string(),
            sig(p),
            sig(w),
            format!("{:.0} %", 100.0 * p / w),
        ]);
    }
    if t.rows.is_empty() {
        return doc;
    }
    doc.heading(2, "External planners").paragraph(
        "The protocol's share of a solve's wall time, from `timing.csv` (`solve_pipe_median_us`: each \
         mission's median of its solves' `pipe_us`, estimated from null round trips measured when the \
         mission flew; docs/EXTERNAL-PLANNERS.md). The planner process's own CPU time \
         (`child_cpu_us` in a run's `solves.csv`) is in the solve CPU figures above.",
    );
    doc.table(t);
    doc
}

/// One mission read back: its figures and timing, joined by key.
#[derive(Debug, Clone)]
struct Obs {
    figures: RunFigures,
    timing: RunTiming,
    /// The association columns (folders with anonymous detections).
    association: Option<super::RunAssociation>,
}

impl Obs {
    /// Solves whose backend's plan was accepted (`optimal`, `heuristic`).
    fn success(&self) -> u64 {
        self.figures.statuses.in_class(StatusClass::Solved)
    }
    fn time_limit(&self) -> u64 {
        self.figures.statuses.in_class(StatusClass::TimeLimit)
    }
    /// Attempted solves without an accepted plan from the backend.
    fn failures(&self) -> u64 {
        self.figures.statuses.in_class(StatusClass::Failed)
    }
    /// Solves the backend did not attempt (`unsupported`).
    fn not_attempted(&self) -> u64 {
        self.figures.statuses.in_class(StatusClass::NotAttempted)
    }
}

/// `(scenario, solver)` → missions by seed.
type Grouped = BTreeMap<(String, String), BTreeMap<u64, Obs>>;

/// Every mission of the folder by (scenario, solver) and seed.
///
/// # Errors
/// A row that does not parse as its type, or a mission missing from `timing.csv`.
fn group(store: &Store, anonymous: bool) -> Result<Grouped, Error> {
    let runs: BTreeMap<RowKey, RunFigures> = store.read("runs.csv")?;
    let mut association: BTreeMap<RowKey, super::RunAssociation> = if anonymous {
        store.read("runs.csv")?
    } else {
        BTreeMap::new()
    };
    let mut timing: BTreeMap<RowKey, RunTiming> = store.read(super::TIMING_FILE)?;
    let mut g: Grouped = BTreeMap::new();
    for (key, figures) in runs {
        let (Some(KeyPart::S(scenario)), Some(KeyPart::S(solver)), Some(KeyPart::N(seed))) =
            (key.first(), key.get(1), key.get(2))
        else {
            return Err(other(anyhow::anyhow!(
                "internal: a comparison key is (scenario, solver, seed), found {key:?}"
            )));
        };
        let t = timing.remove(&key).ok_or_else(|| {
            other(anyhow::anyhow!(
                "timing.csv has no row for the mission {scenario},{solver},{seed} of runs.csv"
            ))
        })?;
        let association = association.remove(&key);
        g.entry((scenario.clone(), solver.clone()))
            .or_default()
            .insert(
                *seed,
                Obs {
                    figures,
                    timing: t,
                    association,
                },
            );
    }
    Ok(g)
}

/// A share as a percentage, 4 significant digits (`–` for NaN).
fn percent(x: f64) -> String {
    if x.is_finite() {
        format!("{} %", sig(100.0 * x))
    } else {
        "–".into()
    }
}

fn median(mut x: Vec<f64>) -> f64 {
    x.retain(|v| v.is_finite());
    x.sort_by(f64::total_cmp);
    crate::metrics::quantile_sorted(&x, 0.5)
}

/// A solver's figures on one scenario, as the claims read them.
fn solver_figures(name: &str, m: &BTreeMap<u64, Obs>) -> SolverFigures {
    SolverFigures {
        name: name.to_string(),
        missions: m.len(),
        median_avg_trace: median(m.values().map(|o| o.figures.avg_trace).collect()),
        lost_missions: m.values().filter(|o| o.figures.lost_final > 0).count(),
        lost_share: stats::mean(
            &m.values()
                .map(|o| o.figures.lost_fraction)
                .filter(|x| x.is_finite())
                .collect::<Vec<_>>(),
        ),
        solves: m.values().map(|o| o.figures.solves).sum(),
        fallbacks: m.values().map(|o| o.figures.fallbacks).sum(),
    }
}

/// The paired avg tr(P) comparison of `m` with the reference's missions `rm`.
fn paired_figures(
    sc: &str,
    s: &SolverFigures,
    r: &SolverFigures,
    m: &BTreeMap<u64, Obs>,
    rm: &BTreeMap<u64, Obs>,
    reference: &str,
) -> PairedFigures {
    let (a, b): (Vec<f64>, Vec<f64>) = m
        .iter()
        .filter_map(|(seed, o)| {
            rm.get(seed)
                .map(|r| (o.figures.avg_trace, r.figures.avg_trace))
        })
        .unzip();
    let ratio = if a.len() >= MIN_PAIRS {
        stats::geomean_ratio_ci(
            &a,
            &b,
            &format!("ratio {sc} {} {reference} avg_trace", s.name),
        )
    } else {
        stats::Ci::none()
    };
    PairedFigures {
        name: s.name.clone(),
        pairs: a.len(),
        ratio,
        loss_dominated: s.loss_dominated(),
        reference_loss_dominated: r.loss_dominated(),
        plans_flew: s.plans_flew(),
    }
}

/// The report's opening section, generated from the numbers of its tables
/// by the rules of [`crate::report::claims`] (docs/REPORTING.md, "Claims"):
/// per scenario the best solver (or why none is), the missions that ended
/// with a lost castaway, and the paired differences to the reference.
fn what_this_shows(
    g: &Grouped,
    scenarios: &[String],
    solvers: &[String],
    reference: &str,
) -> Document {
    let mut items = Vec::new();
    let mut lost_total = 0usize;
    let mut missions = 0usize;
    for sc in scenarios {
        let here: Vec<(SolverFigures, &BTreeMap<u64, Obs>)> = solvers
            .iter()
            .filter_map(|s| {
                g.get(&(sc.clone(), s.clone()))
                    .map(|m| (solver_figures(s, m), m))
            })
            .collect();
        let figures: Vec<SolverFigures> = here.iter().map(|(f, _)| f.clone()).collect();
        missions += figures.iter().map(|f| f.missions).sum::<usize>();
        lost_total += figures.iter().map(|f| f.lost_missions).sum::<usize>();
        let Some(best) = claims::best_clause(&figures) else {
            continue;
        };
        let paired = match here.iter().find(|(f, _)| f.name == reference) {
            Some((r, rm)) => {
                let others: Vec<PairedFigures> = here
                    .iter()
                    .filter(|(f, _)| f.name != reference)
                    .map(|(f, m)| paired_figures(sc, f, r, m, rm, reference))
                    .collect();
                claims::paired_clause(reference, r.plans_flew(), &others)
            }
            None => format!("the reference {} flew no mission here", md_code(reference)),
        };
        items.push(format!(
            "{}: {best}; {}; {paired}.",
            md_code(sc),
            claims::lost_clause(&figures),
        ));
    }
    let mut doc = Document::new();
    doc.heading(2, "What this shows")
        .list(items)
        .paragraph(claims::lost_total_sentence(
            lost_total,
            missions,
            LOST_TRACE_XY_M2,
            LOST_ERROR_M,
        ));
    doc
}

/// What a comparison report shows: the folder's missions grouped, and the
/// scenarios and solvers that flew any (the reference first, then `order`,
/// then the rest by name).
struct View<'a> {
    out: &'a Path,
    manifest: &'a CompareManifest,
    store: &'a Store,
    g: Grouped,
    scenarios: Vec<String>,
    solvers: Vec<String>,
}

impl<'a> View<'a> {
    fn new(
        out: &'a Path,
        manifest: &'a CompareManifest,
        store: &'a Store,
        order: &[String],
    ) -> Result<View<'a>, Error> {
        let g = group(store, manifest.anonymous())?;
        let mut solvers: Vec<String> = Vec::new();
        for s in std::iter::once(&manifest.reference)
            .chain(order)
            .chain(manifest.solvers.keys())
        {
            if !solvers.contains(s) && g.keys().any(|(_, v)| v == s) {
                solvers.push(s.clone());
            }
        }
        let scenarios: Vec<String> = manifest
            .scenarios
            .keys()
            .filter(|s| g.keys().any(|(k, _)| k == *s))
            .cloned()
            .collect();
        Ok(View {
            out,
            manifest,
            store,
            g,
            scenarios,
            solvers,
        })
    }

    fn reference(&self) -> &str {
        &self.manifest.reference
    }

    /// The missions of one scenario and solver, by seed.
    fn missions(&self, sc: &str, s: &str) -> Option<&BTreeMap<u64, Obs>> {
        self.g.get(&(sc.to_string(), s.to_string()))
    }
}

/// Writes `report.md` and `index.html` (one [`Document`], rendered twice)
/// with `quality.svg`, `solve_time.svg`, `profile.svg` and the mission view's
/// plots. `order` lists solvers first in this order (the rest follow by name).
///
/// # Errors
/// I/O and drawing errors.
pub fn write_report(
    out: &Path,
    manifest: &CompareManifest,
    store: &Store,
    order: &[String],
    jobs: usize,
    planners: &crate::planners::PlannerEnv,
) -> Result<(), Error> {
    let v = View::new(out, manifest, store, order)?;
    let mut doc = overview(&v);
    doc.extend(what_this_shows(
        &v.g,
        &v.scenarios,
        &v.solvers,
        v.reference(),
    ));
    doc.extend(environment(&v)?);
    doc.extend(tracking_quality(&v));
    if manifest.anonymous() {
        doc.extend(association_section(&v));
    }
    doc.extend(paired_ratios(&v));
    doc.extend(solve_times(&v));
    doc.extend(plots(&v)?);
    doc.extend(mission_view(
        out,
        manifest,
        &v.g,
        &v.scenarios,
        &v.solvers,
        jobs,
        planners,
    )?);
    doc.extend(external_section(&v));
    doc.extend(files_section());
    super::write_document(out, &doc)
}

/// The title and the paragraph saying what ran.
fn overview(v: &View) -> Document {
    let seeds: std::collections::BTreeSet<u64> =
        v.g.values().flat_map(|m| m.keys().copied()).collect();
    let names = |x: &[String]| x.iter().map(|s| md_code(s)).collect::<Vec<_>>().join(", ");
    let mut doc = Document::new();
    doc.heading(1, "Solver comparison").paragraph(format!(
        "{} missions: scenarios {}; solvers {}; {} seeds ({}); steps {}. Reference solver of the paired ratios: {}. \
         Every solver runs the same scenarios and seed indices (common random numbers): seed index 0 flies each scenario's own `seeds.master`, index i ≥ 1 `derive_seed(master, \"i={{i}}\") & (2^63 − 1)` of it, so scenarios that differ only in their seed fly different missions; `master_seed` in `runs.csv` is each mission's (`castaway run <scenario> --seed <master_seed>` flies it again).",
        v.store.len(),
        names(&v.scenarios),
        names(&v.solvers),
        seeds.len(),
        match (seeds.first(), seeds.last()) {
            (Some(a), Some(b)) => format!("{a}..={b}"),
            _ => "none".into(),
        },
        v.manifest
            .steps
            .map(|s| s.to_string())
            .unwrap_or_else(|| "as in each scenario".into()),
        md_code(v.reference()),
    ));
    doc
}

/// Where the rows were made, and each solver's configuration.
fn environment(v: &View) -> Result<Document, Error> {
    let mut doc = super::environment_section(v.out, v.store)?;
    let configs: Vec<String> = v
        .solvers
        .iter()
        .filter_map(|s| v.manifest.solvers.get(s).map(|cfg| (s, cfg)))
        .map(|(s, cfg)| {
            format!(
                "{}: {} (backend `{}`, horizon {}, time limit {})",
                md_code(s),
                md_text(&cfg.description),
                cfg.backend.kind(),
                cfg.horizon
                    .map(|h| h.to_string())
                    .unwrap_or_else(|| "scenario's".into()),
                cfg.time_limit_ms
                    .map(|t| format!("{t} ms"))
                    .unwrap_or_else(|| "none".into())
            )
        })
        .collect();
    doc.paragraph("Solver configurations:").list(configs);
    Ok(doc)
}

/// Columns of a tracking-quality table.
const QUALITY_COLUMNS: [&str; 20] = [
    "solver",
    "missions",
    "avg tr(P)",
    "median avg tr(P)",
    "avg tr(P) pos",
    "RMSE (m)",
    "median RMSE (m)",
    "lost at end",
    "lost share",
    "GOSPA mean / median (m)",
    "NEES",
    "floor ratio",
    "min separation (m)",
    "steps below d_t",
    "detections",
    "success",
    "time limits",
    "failures",
    "not attempted",
    "fallbacks",
];

/// Tracking quality (MODEL.md §9): one table per scenario, one row per solver.
fn tracking_quality(v: &View) -> Document {
    let mut doc = Document::new();
    doc.heading(2, "Tracking quality (MODEL.md §9)").paragraph(format!(
        "Means over seeds with 95 % percentile-bootstrap intervals (seeded), and medians over seeds \
         (robust to the few missions that lose a castaway, which dominate the means). \
         Lost at end: missions whose final step has a lost castaway (fused tr(P_xy) > {LOST_TRACE_XY_M2} m² or position error > {LOST_ERROR_M} m), of the missions; \
         lost share: mean over missions of the share of target-steps lost; \
         GOSPA: mean / median over missions of the mission's mean GOSPA (c = {GOSPA_C_M} m, p = {GOSPA_P}, α = 2) between estimated and true positions. \
         Success, time limits, failures and not attempted are shares of the solves, by verified status: \
         success: `optimal` or `heuristic` (a plan the backend stands behind, accepted by the evaluator); \
         time limits: `time_limit` (the budget cut the search and the evaluator accepted its incumbent, which flew); \
         failures: `infeasible`, `failed`, or a claim the evaluator rejected (`claimed_optimal_infeasible`, `heuristic_infeasible`, `time_limit_infeasible`); \
         not attempted: `unsupported` or `not_compiled` (the backend did not try). \
         Fallbacks: the count, summed over missions, of solves after which the fallback flew (the previous plan shifted, braking, or the safest lattice action) \
         because the backend returned no plan (an error, a panic, `unsupported`) or a plan the evaluator rejected. \
         A backend that reports `infeasible` may still return controls (the MILP backends return braking on a model they prove infeasible), and when the evaluator accepts them they fly: \
         such a solve counts as a failure without a fallback, so failures can exceed fallbacks.",
    ));
    for sc in &v.scenarios {
        let mut t = Table::new(QUALITY_COLUMNS);
        for s in &v.solvers {
            if let Some(m) = v.missions(sc, s) {
                t.row(quality_row(sc, s, m));
            }
        }
        doc.heading(3, md_code(sc)).table(t);
    }
    doc
}

/// Anonymous detections: per scenario and solver, the identity figures.
fn association_section(v: &View) -> Document {
    let mut doc = Document::new();
    doc.heading(2, "Data association").paragraph(
        "Scenarios with anonymous detections (`detection.identity = \"unknown\"`, README \"Clutter and data association\"). \
         Identity switches: mean per mission with a 95 % percentile-bootstrap interval (CLEAR MOT matching within 3 m); \
         wrong share: mean share of the track updates' detection weight on a false alarm or another castaway; \
         lost by label / whatever the label: missions whose final step has a castaway lost by its own track, or covered by no confident track.",
    );
    let mut t = Table::new([
        "scenario",
        "solver",
        "missions",
        "identity switches",
        "fragmentations (mean)",
        "wrong share",
        "lost by label",
        "lost whatever the label",
        "false alarms (mean)",
    ]);
    for sc in &v.scenarios {
        for s in &v.solvers {
            let Some(m) = v.missions(sc, s) else {
                continue;
            };
            let rows: Vec<(u64, Option<&super::RunAssociation>)> = m
                .values()
                .map(|o| (o.figures.lost_final, o.association.as_ref()))
                .collect();
            let Some(a) = super::AssociationSummary::of(
                &rows,
                &format!("compare {sc} {s} identity switches"),
            ) else {
                continue;
            };
            let sw = &a.switches;
            t.row([
                md_code(sc),
                md_code(s),
                a.missions.to_string(),
                format!("{} [{}, {}]", sig(sw.estimate), sig(sw.lo), sig(sw.hi)),
                sig(a.fragmentations),
                sig(a.wrong_share),
                format!("{} of {}", a.lost_by_label, a.missions),
                format!("{} of {}", a.lost_unlabelled, a.missions),
                sig(a.false_alarms),
            ]);
        }
    }
    doc.table(t);
    doc
}

/// One solver's row of a scenario's tracking-quality table.
fn quality_row(sc: &str, s: &str, m: &BTreeMap<u64, Obs>) -> Vec<String> {
    let v: Vec<&Obs> = m.values().collect();
    let col = |f: &dyn Fn(&Obs) -> f64| v.iter().map(|o| f(o)).collect::<Vec<f64>>();
    let lbl = |q: &str| format!("compare {sc} {s} {q}");
    let solves: u64 = v.iter().map(|o| o.figures.solves).sum();
    let rate = |x: u64| {
        if solves > 0 {
            format!("{:.2} %", 100.0 * x as f64 / solves as f64)
        } else {
            "–".into()
        }
    };
    let min_sep = v
        .iter()
        .filter_map(|o| o.figures.min_separation)
        .fold(f64::INFINITY, f64::min);
    vec![
        md_code(s),
        v.len().to_string(),
        fmt_ci(&stats::mean_ci(
            &col(&|o| o.figures.avg_trace),
            &lbl("avg_trace"),
        )),
        sig(median(col(&|o| o.figures.avg_trace))),
        sig(stats::mean(&col(&|o| o.figures.avg_trace_pos))),
        fmt_ci(&stats::mean_ci(&col(&|o| o.figures.rmse), &lbl("rmse"))),
        sig(median(col(&|o| o.figures.rmse))),
        format!(
            "{} of {}",
            v.iter().filter(|o| o.figures.lost_final > 0).count(),
            v.len()
        ),
        percent(stats::mean(&col(&|o| o.figures.lost_fraction))),
        format!(
            "{} / {}",
            sig(stats::mean(&col(&|o| o.figures.gospa))),
            sig(median(col(&|o| o.figures.gospa)))
        ),
        sig(stats::mean(&col(&|o| o.figures.nees))),
        sig(stats::mean(&col(&|o| o.figures.floor_ratio))),
        if min_sep.is_finite() {
            sig(min_sep)
        } else {
            "–".into()
        },
        v.iter()
            .map(|o| o.figures.separation_violations)
            .sum::<u64>()
            .to_string(),
        sig(stats::mean(&col(&|o| o.figures.detections as f64))),
        rate(v.iter().map(|o| o.success()).sum()),
        rate(v.iter().map(|o| o.time_limit()).sum()),
        rate(v.iter().map(|o| o.failures()).sum()),
        rate(v.iter().map(|o| o.not_attempted()).sum()),
        v.iter()
            .map(|o| o.figures.fallbacks)
            .sum::<u64>()
            .to_string(),
    ]
}

/// Per seed, each solver's figures divided by the reference's.
fn paired_ratios(v: &View) -> Document {
    let reference = v.reference();
    let mut doc = Document::new();
    doc.heading(2, format!("Paired ratios to {}", md_code(reference)))
        .paragraph(
            "Per seed, the solver's figure divided by the reference's on the same scenario and seed; \
             geometric mean of the ratios with a 95 % bootstrap interval over seeds (< 1: lower than the reference). \
             Lower / equal / higher: the seeds where the solver's avg tr(P) is below, equal to or above the reference's \
             (a count of seeds, not a test; where either lost castaways it counts the losses).",
        );
    let mut t = Table::new([
        "scenario",
        "solver",
        "pairs",
        "avg tr(P) ratio",
        "RMSE ratio",
        "mean solve time ratio",
        "seeds lower / equal / higher avg tr(P)",
    ]);
    for sc in &v.scenarios {
        let Some(rm) = v.missions(sc, reference) else {
            continue;
        };
        for s in v.solvers.iter().filter(|s| *s != reference) {
            if let Some(m) = v.missions(sc, s) {
                t.row(paired_row(sc, s, reference, m, rm));
            }
        }
    }
    doc.table(t);
    doc
}

/// One row of the paired ratios: solver `s` against the reference's missions `rm`.
fn paired_row(
    sc: &str,
    s: &str,
    reference: &str,
    m: &BTreeMap<u64, Obs>,
    rm: &BTreeMap<u64, Obs>,
) -> Vec<String> {
    let pairs: Vec<(&Obs, &Obs)> = m
        .iter()
        .filter_map(|(seed, o)| rm.get(seed).map(|r| (o, r)))
        .collect();
    let ratio = |f: &dyn Fn(&Obs) -> f64, q: &str| {
        let a: Vec<f64> = pairs.iter().map(|p| f(p.0)).collect();
        let b: Vec<f64> = pairs.iter().map(|p| f(p.1)).collect();
        fmt_ci(&stats::geomean_ratio_ci(
            &a,
            &b,
            &format!("ratio {sc} {s} {reference} {q}"),
        ))
    };
    let wins = pairs
        .iter()
        .filter(|p| p.0.figures.avg_trace < p.1.figures.avg_trace)
        .count();
    let ties = pairs
        .iter()
        .filter(|p| p.0.figures.avg_trace == p.1.figures.avg_trace)
        .count();
    vec![
        md_code(sc),
        md_code(s),
        pairs.len().to_string(),
        ratio(&|o| o.figures.avg_trace, "avg_trace"),
        ratio(&|o| o.figures.rmse, "rmse"),
        ratio(&|o| o.timing.solve_mean_us, "mean_us"),
        format!("{wins} / {ties} / {}", pairs.len() - wins - ties),
    ]
}

/// The solve-time distribution per scenario and solver, and each solver's
/// shifted geometric mean of the mean per-solve time.
fn solve_times(v: &View) -> Document {
    let mut doc = Document::new();
    doc.heading(2, "Solve time (`timing.csv`)").paragraph(
        "Per mission the distribution of its solves; the table gives the median over missions \
         of each mission's min/median/p95/p99 wall time and the largest max, then the median over missions of each mission's median and p99 \
         thread CPU time (the figure to compare on a shared machine: it leaves out the time spent waiting for a core). \
         Deadline misses: solves whose wall time exceeded the control period dt. Solves that hit a time limit count at the time they took.",
    );
    let mut t = Table::new([
        "scenario",
        "solver",
        "missions",
        "min (µs)",
        "median (µs)",
        "p95 (µs)",
        "p99 (µs)",
        "max (µs)",
        "CPU median (µs)",
        "CPU p99 (µs)",
        "deadline misses",
    ]);
    for sc in &v.scenarios {
        for s in &v.solvers {
            if let Some(m) = v.missions(sc, s) {
                t.row(solve_time_row(sc, s, m));
            }
        }
    }
    doc.table(t);
    doc.extend(shifted_geomeans(v));
    doc
}

/// One row of the solve-time table.
fn solve_time_row(sc: &str, s: &str, m: &BTreeMap<u64, Obs>) -> Vec<String> {
    let v: Vec<&Obs> = m.values().collect();
    let col = |f: &dyn Fn(&Obs) -> f64| v.iter().map(|o| f(o)).collect::<Vec<f64>>();
    let solves: u64 = v.iter().map(|o| o.figures.solves).sum();
    let misses: u64 = v.iter().map(|o| o.timing.deadline_misses).sum();
    vec![
        md_code(sc),
        md_code(s),
        v.len().to_string(),
        sig(median(col(&|o| o.timing.solve_min_us))),
        sig(median(col(&|o| o.timing.solve_median_us))),
        sig(median(col(&|o| o.timing.solve_p95_us))),
        sig(median(col(&|o| o.timing.solve_p99_us))),
        sig(col(&|o| o.timing.solve_max_us)
            .into_iter()
            .fold(f64::NAN, f64::max)),
        sig(median(col(&|o| {
            o.timing.solve_cpu_median_us.unwrap_or(f64::NAN)
        }))),
        sig(median(col(&|o| {
            o.timing.solve_cpu_p99_us.unwrap_or(f64::NAN)
        }))),
        format!("{misses} of {solves}"),
    ]
}

/// Shifted geometric mean over all missions of each solver, and its ratio to the best.
fn shifted_geomeans(v: &View) -> Document {
    let shift = stats::DEFAULT_SHIFT_US;
    let sgm: Vec<(String, f64)> = v
        .solvers
        .iter()
        .map(|s| {
            let t: Vec<f64> =
                v.g.iter()
                    .filter(|((_, x), _)| x == s)
                    .flat_map(|(_, m)| m.values().map(|o| o.timing.solve_mean_us))
                    .filter(|x| x.is_finite())
                    .collect();
            (s.clone(), stats::shifted_geomean(&t, shift))
        })
        .collect();
    let best = sgm
        .iter()
        .map(|x| x.1)
        .filter(|x| x.is_finite())
        .fold(f64::INFINITY, f64::min);
    let mut t = Table::new(["solver", "shifted geomean (µs)", "ratio to best"]);
    for (s, x) in &sgm {
        t.row([md_code(s), sig(*x), sig(x / best)]);
    }
    let mut doc = Document::new();
    doc.paragraph(format!(
        "Shifted geometric mean (shift {} ms) over all missions of the mean per-solve time, and its ratio to the best solver (1.0 = best):",
        shift / 1000.0
    ))
    .table(t);
    doc
}

/// Draws `quality.svg`, `solve_time.svg` and `profile.svg`: one group of
/// boxes per scenario, one colour per solver (legend); the performance
/// profile over missions (scenario, seed) on the median solve time.
fn plots(v: &View) -> Result<Document, Error> {
    use crate::report::plots::{grouped_distribution_svg, performance_profile_svg};
    // Per scenario, per solver: (value, "seed index i") of every mission.
    let per_scenario = |f: &dyn Fn(&Obs) -> f64| -> Vec<LabelledGroup> {
        v.scenarios
            .iter()
            .map(|sc| {
                let boxes = v
                    .solvers
                    .iter()
                    .map(|s| {
                        v.missions(sc, s)
                            .map(|m| {
                                m.iter()
                                    .map(|(seed, o)| (f(o), format!("seed index {seed}")))
                                    .collect()
                            })
                            .unwrap_or_default()
                    })
                    .collect();
                (sc.clone(), boxes)
            })
            .collect()
    };
    let values = |labelled: &[LabelledGroup]| -> Vec<(String, Vec<Vec<f64>>)> {
        labelled
            .iter()
            .map(|(g, per)| {
                let per = per
                    .iter()
                    .map(|pts| pts.iter().map(|p| p.0).collect())
                    .collect();
                (g.clone(), per)
            })
            .collect()
    };
    let mut doc = Document::new();
    doc.heading(2, "Plots");
    for (file, title, y_label, alt, f) in [
        (
            "quality.svg",
            "Average covariance per mission",
            "avg tr(P) (m² + m²/s², log scale)",
            "quality per solver",
            &(|o: &Obs| o.figures.avg_trace) as &dyn Fn(&Obs) -> f64,
        ),
        (
            "solve_time.svg",
            "Median solve time per mission",
            "median solve time (µs)",
            "solve-time distribution",
            &|o: &Obs| o.timing.solve_median_us,
        ),
    ] {
        let labelled = per_scenario(f);
        grouped_distribution_svg(
            &v.out.join(file),
            title,
            y_label,
            &values(&labelled),
            &v.solvers,
            true,
        )
        .map_err(other)?;
        doc.chart(
            alt,
            file,
            Chart::boxes(title, y_label, &labelled, &v.solvers, true),
        );
    }
    let ratios = stats::profile_ratios(&profile_problems(v), v.solvers.len());
    let profile: Vec<(String, Vec<f64>)> = v.solvers.iter().cloned().zip(ratios).collect();
    let profile_title = "Performance profile (median solve time per mission)";
    performance_profile_svg(&v.out.join("profile.svg"), profile_title, &profile).map_err(other)?;
    doc.paragraph(
        "Performance profile over missions (scenario, seed): r = median solve time / the best solver's on that mission; \
         a mission with failed solves counts as a failure (r = ∞).",
    )
    .chart(
        "performance profile",
        "profile.svg",
        Chart::profile(profile_title, &profile),
    );
    Ok(doc)
}

/// The performance profile's problems: per mission (scenario, seed) each
/// solver's median solve time, `None` where it failed a solve or did not fly.
fn profile_problems(v: &View) -> Vec<Vec<Option<f64>>> {
    let mut problems = Vec::new();
    for sc in &v.scenarios {
        let seeds: std::collections::BTreeSet<u64> = v
            .solvers
            .iter()
            .filter_map(|s| v.missions(sc, s))
            .flat_map(|m| m.keys().copied())
            .collect();
        for seed in seeds {
            problems.push(
                v.solvers
                    .iter()
                    .map(|s| {
                        v.missions(sc, s)
                            .and_then(|m| m.get(&seed))
                            .filter(|o| o.failures() == 0)
                            .map(|o| o.timing.solve_median_us)
                    })
                    .collect(),
            );
        }
    }
    problems
}

/// The list of the folder's files.
fn files_section() -> Document {
    let mut doc = Document::new();
    doc.heading(2, "Files").list([
        "`runs.csv`: one row per mission, deterministic figures (resumable cache; byte-identical whatever the thread count)",
        "`timing.csv`: the wall-clock figures of the same missions",
        "`manifest.json`: scenario texts and solver configurations",
        "`index.html`: this report as a page (sortable, filterable tables; plots embedded)",
    ]);
    doc
}

/// Solvers drawn in the mission view's covariance plot (the plot's palette).
const MISSION_VIEW_SOLVERS: usize = 8;

/// A mission flown again for the mission view, or why it could not be.
type Flown = Vec<(String, Result<crate::sim::MissionOutput, String>)>;

/// The "Mission view" section: one mission (the first scenario, its smallest
/// seed that every drawn solver ran) flown again by each solver with its rows
/// recorded (missions are deterministic, so it is the mission of `runs.csv`),
/// drawn as the covariance over time per solver (`covariance_time.svg`) and
/// the flown paths of the first two solvers side by side (`paths.svg`).
/// A mission that cannot be flown again here (a backend not compiled into this
/// build, say) is named in the text instead.
fn mission_view(
    out: &Path,
    manifest: &CompareManifest,
    g: &Grouped,
    scenarios: &[String],
    solvers: &[String],
    jobs: usize,
    planners: &crate::planners::PlannerEnv,
) -> Result<Document, Error> {
    let mut doc = Document::new();
    let Some(scenario) = scenarios.first() else {
        return Ok(doc);
    };
    let Some(entry) = manifest.scenarios.get(scenario) else {
        return Ok(doc);
    };
    let drawn: Vec<&String> = solvers.iter().take(MISSION_VIEW_SOLVERS).collect();
    let seed = drawn
        .iter()
        .filter_map(|s| g.get(&(scenario.clone(), (*s).clone())))
        .map(|m| {
            m.keys()
                .copied()
                .collect::<std::collections::BTreeSet<u64>>()
        })
        .reduce(|a, b| a.intersection(&b).copied().collect());
    let Some(seed) = seed.and_then(|s| s.first().copied()) else {
        return Ok(doc);
    };
    let base = BaseScenario {
        file: entry.file.clone(),
        text: entry.text.clone(),
        dir: Path::new(&entry.file)
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from(".")),
        stem: Path::new(&entry.file)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
    };
    let mut overrides: Vec<(String, toml::Value)> = manifest
        .steps
        .map(|s| vec![("time.steps".to_string(), super::int_value(s))])
        .unwrap_or_default();
    let own = base.load(&[])?.scenario.seeds.master;
    let master_seed = super::indexed_seed(own, seed);
    overrides.push(("seeds.master".into(), super::int_value(master_seed)));
    let flown = fly_again(
        manifest,
        &base,
        &entry.file,
        &overrides,
        &drawn,
        jobs,
        planners,
    )?;
    doc.heading(2, "Mission view").paragraph(format!(
        "Scenario {}, seed index {seed} (`seeds.master = {master_seed}`), flown again by each solver (the same mission as its row of `runs.csv`).",
        md_code(scenario)
    ));
    let mut runs: Vec<(String, &crate::sim::MissionLog)> = Vec::new();
    let mut run_scenario = None;
    let mut not_drawn = Vec::new();
    for (name, r) in &flown {
        match r {
            Ok(o) => {
                if let Some(log) = &o.log {
                    runs.push((name.clone(), log));
                    run_scenario.get_or_insert(&o.scenario);
                }
            }
            Err(e) => not_drawn.push(format!("{} not drawn: {}", md_code(name), md_text(e))),
        }
    }
    // Always a list (empty when every solver flew), as report.md always had.
    doc.list(not_drawn);
    let Some(sc) = run_scenario else {
        return Ok(doc);
    };
    let c = covariance_by_solver(sc, &runs);
    draw_covariance_by_solver(&out.join("covariance_time.svg"), &c).map_err(other)?;
    doc.paragraph(
        "Mean fused tr(P) over the castaways at each step, one line per solver: where a line climbs and stays up, that solver's fleet lost a castaway.",
    )
    .chart(
        "covariance over time per solver",
        "covariance_time.svg",
        Chart::lines(&c.title, c.x_label, COVARIANCE_BY_SOLVER_Y, &c.series, true),
    );
    if runs.len() >= 2 {
        let (paths, second) = paths_side_by_side(out, sc, &runs)?;
        doc.extend(paths);
        let pair = [runs[0].clone(), runs[second].clone()];
        doc.page_only(crate::report::replay::side_by_side(sc, &pair));
    }
    Ok(doc)
}

/// Flies the mission again with each drawn solver, on `jobs` threads (as the
/// missions of the comparison itself), its rows recorded.
fn fly_again(
    manifest: &CompareManifest,
    base: &BaseScenario,
    file: &str,
    overrides: &[(String, toml::Value)],
    drawn: &[&String],
    jobs: usize,
    planners: &crate::planners::PlannerEnv,
) -> Result<Flown, Error> {
    use crate::sim::{run_mission, MissionOptions};
    use rayon::prelude::*;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(other)?;
    Ok(pool.install(|| {
        drawn
            .par_iter()
            .map(|s| {
                let result = match manifest.solvers.get(*s) {
                    None => Err("no configuration in manifest.json".to_string()),
                    // A configuration read back from manifest.json (merge) does
                    // not know where its external planner lives.
                    Some(cfg) if cfg.needs_folder() => Err(
                        "an external planner whose solver file's folder is not known here (a report rebuilt by merge)"
                            .to_string(),
                    ),
                    Some(cfg) => {
                        base.load(overrides)
                            .map_err(|e| e.to_string())
                            .and_then(|loaded| {
                                cfg.check_compiled(file).map_err(|e| e.to_string())?;
                                run_mission(
                                    &loaded,
                                    cfg,
                                    MissionOptions {
                                        record: true,
                                        planners: planners.clone(),
                                        ..Default::default()
                                    },
                                )
                                .map_err(|e| e.to_string())
                            })
                    }
                };
                ((*s).clone(), result)
            })
            .collect()
    }))
}

/// `paths.svg`: the first solver beside the first one that flew other paths
/// (two exact solvers fly the same mission; drawing both shows nothing), and
/// the index of that other run.
fn paths_side_by_side(
    out: &Path,
    sc: &crate::scenario::Scenario,
    runs: &[(String, &crate::sim::MissionLog)],
) -> Result<(Document, usize), Error> {
    let flew = |l: &crate::sim::MissionLog| -> Vec<[u64; 3]> {
        l.agents
            .iter()
            .map(|r| [r.x.to_bits(), r.y.to_bits(), r.z.to_bits()])
            .collect()
    };
    let first = flew(runs[0].1);
    let second = (1..runs.len())
        .find(|&k| flew(runs[k].1) != first)
        .unwrap_or(1);
    let same: Vec<&str> = runs[1..second].iter().map(|(n, _)| n.as_str()).collect();
    let pair: Vec<(String, &crate::sim::MissionLog)> = [0, second]
        .iter()
        .map(|&k| (format!("solver {}: full mission", runs[k].0), runs[k].1))
        .collect();
    write_paths_side_by_side(&out.join("paths.svg"), sc, &pair).map_err(other)?;
    let note = if same.is_empty() {
        String::new()
    } else {
        format!(
            " ({} flew exactly the paths of {} and {} not drawn)",
            same.iter()
                .map(|n| md_code(n))
                .collect::<Vec<_>>()
                .join(", "),
            md_code(&runs[0].0),
            if same.len() > 1 { "are" } else { "is" }
        )
    };
    let mut doc = Document::new();
    doc.paragraph(format!(
        "Flown paths of {} and {} on this mission, with the castaways' true and estimated tracks{note}.",
        md_code(&runs[0].0),
        md_code(&runs[second].0)
    ))
    .figure("flown paths side by side", "paths.svg");
    Ok((doc, second))
}

/// Regenerates a comparison report from a folder's files (used by `merge`).
///
/// # Errors
/// As [`write_report`].
pub fn report_from_store(
    out: &Path,
    manifest: &CompareManifest,
    store: &Store,
) -> Result<(), Error> {
    let order: Vec<String> = manifest.solvers.keys().cloned().collect();
    let planners = crate::planners::PlannerEnv::new(Some(out.join("logs")));
    write_report(out, manifest, store, &order, resolve_jobs(None)?, &planners)
}
