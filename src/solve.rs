//! `castaway solve`: every solver on every frozen instance ([`crate::instances`]),
//! every plan re-scored by the one evaluator (MODEL.md §7), reported per
//! `REPORTING.md`.
//!
//! **Protocol.** Each (instance, solver) pair is solved single-threaded by a
//! freshly built planner (no state carried between instances) within the
//! solver's own time budget: one cold solve, verified and scored, then up to
//! R − 1 warm repeats (R = `--repeats`, 5 by default) with the same planner
//! object (warm buffers, as in closed loop, where a planner is reused every
//! step), each with a fresh budget and timed alone. No repeat starts once the
//! pair has spent more than [`REPEAT_BUDGET`] (200 ms, counted from the start
//! of its cold solve), so slow solves are timed fewer than R times. The pair's wall time is the median of its timed solves, the cold one
//! included; the cold time is kept beside it, and a repeat whose controls or
//! status differ from the first solve's marks the pair unstable (only the
//! first plan is verified and scored). Instances run in parallel only with
//! `--jobs > 1` (a rayon pool of that many threads), which changes wall times
//! but no other column. The instance's horizon is never overridden: a solver
//! configuration whose `horizon` differs from the instance's `K` is recorded
//! as `horizon_mismatch`, one whose backend is not compiled in as
//! `not_compiled`, and neither counts as attempted. `--horizon K` keeps only the instances of
//! that horizon. Every other status is the verified status
//! of [`crate::verdict`], the vocabulary of the closed loop's `solves.csv`.
//!
//! **Metrics** (per solver, over attempted pairs):
//! - *success rate*: verified status `optimal` or `heuristic` (so the evaluator
//!   accepted the plan); the failure rate is its complement;
//! - *correct rate*: of the plans that claim `optimal` on an instance with a
//!   stored optimum, the share that are feasible with `J ≤ J* + 1e-9·|J*|`
//!   (equal for a lattice backend; a backend with continuous controls may beat
//!   the lattice optimum, which shows as a negative gap, but a claimed optimum
//!   above J* is wrong since the lattice lies inside the continuous controls);
//! - *optimality gap* `(J − J*)/|J*|` of every feasible plan with a stored optimum;
//! - *shifted geometric mean* of wall times `exp(mean ln(t + sh)) − sh` (shift
//!   `--shift-ms`, 1 ms by default), as a ratio to the best solver; a failure
//!   counts at the solver's time limit, or, for a solver without one, at the
//!   largest wall time measured in the run;
//! - wall times (each the pair's median) min/median/p95/p99/max, the
//!   deadline-miss rate against the control period `dt`, the median cold
//!   time, and the rate of pairs whose plan changed on a repeat;
//! - paired per-instance ratios of wall time and nodes against the first solver
//!   listed, median with a 95 % bootstrap interval (2000 resamples, fixed seed);
//! - a Dolan–Moré performance profile over the instances every profiled solver
//!   attempted (`performance_profile.svg`) and the wall-time distribution
//!   (`time_distribution.svg`).
//!
//! **Files.** `instances.csv` (one row per pair; rewritten atomically after every
//! instance, so it doubles as a resumable cache: a row whose instance, solver and
//! settings match and that was timed with the same `--repeats` is reused unless
//! `--rerun`; rows of an older file without the timing columns are recomputed;
//! a row of the same pair made by another build or solver configuration makes
//! the run refuse, exit 2, naming the field, unless `--rerun`),
//! `report.md`, `index.html` and the two SVGs. Timing columns of `instances.csv`: `wall_us`
//! (median of the timed solves), `cold_us` (the first solve), `repeats` (the
//! requested R), `timed` (solves made, ≤ R), `stable` (every repeat returned the
//! first solve's controls and status, or failed like it; empty when no repeat
//! was made); all empty for a skipped pair.
//!
//! **Report.** `report.md` and `index.html` render one
//! [`crate::report::document::Document`] built from the rows, section by
//! section ([`report_document`]): the markdown for terminals and diffs, the
//! page (one self-contained file, [`crate::report::html`]) with the same
//! tables sortable and filterable, the two plots embedded and the folder's
//! data files linked; solver names reach it only escaped.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::environment::Environments;
use crate::files::{csv_bytes, write_atomic, OutputError};
pub use crate::instances::{instance_planner_seed, CORRECT_TOL};
use crate::instances::{load_dir, Instance};
use crate::metrics::{quantile_sorted, Distribution};
use crate::planners::{Limits, Plan, PlanStatus, Planner, SolverConfig};
use crate::problem::objectives_agree;
use crate::report::chart::Chart;
use crate::report::document::{Document, Table};
use crate::report::html::Extras;
use crate::report::markdown::md_code;
use crate::report::sections::cell_text;
use crate::scenario::ScenarioError;
use crate::verdict::{
    verified_solve, PlannerHandle, StatusClass, StatusCounts, VerifiedSolve, VerifiedStatus,
};

/// Time one (instance, solver) pair may spend before its warm repeats stop
/// (checked before each repeat, so the last repeat may overrun it): slow
/// solves (MILP, K = 5) are timed fewer than `--repeats` times.
pub const REPEAT_BUDGET: Duration = Duration::from_millis(200);
/// The largest `--repeats`.
pub const MAX_REPEATS: usize = 1000;
/// The default `--repeats`.
pub const DEFAULT_REPEATS: usize = 5;

/// One row of `instances.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveRow {
    pub instance: String,
    pub solver: String,
    /// Verified status ([`crate::verdict`]), `horizon_mismatch` or `not_compiled`.
    pub status: VerifiedStatus,
    /// Median wall time of the timed solves (µs).
    pub wall_us: Option<f64>,
    /// Wall time of the first (cold) solve by the fresh planner (µs).
    pub cold_us: Option<f64>,
    /// Requested number of timed solves (`--repeats`).
    pub repeats: Option<u32>,
    /// Timed solves made (fewer than `repeats` once [`REPEAT_BUDGET`] ran out).
    pub timed: Option<u32>,
    /// Whether every warm repeat returned the first solve's controls and status
    /// (or, after a failed first solve, failed too); `None` without a repeat.
    pub stable: Option<bool>,
    pub nodes: Option<u64>,
    pub evaluations: Option<u64>,
    /// True objective J of the plan (by the evaluator).
    pub objective: Option<f64>,
    /// The stored optimum J*, where known.
    pub optimum: Option<f64>,
    /// `(J − J*)/|J*|` for a feasible plan with a known optimum.
    pub gap: Option<f64>,
    pub feasible: Option<bool>,
    /// For plans claiming `optimal` with a known optimum: feasible and J no
    /// worse than J* beyond [`CORRECT_TOL`] (relative).
    pub correct: Option<bool>,
    pub castaways: usize,
    pub agents: usize,
    pub horizon: usize,
    pub layout: String,
    /// The backend's own status claim.
    pub claimed: Option<PlanStatus>,
    /// The backend's proven lower bound, if any.
    pub bound: Option<f64>,
    /// Which exact solver proved the stored optimum.
    pub optimum_solver: Option<String>,
    pub time_limit_ms: Option<f64>,
    /// The control period dt (µs), the deadline of a closed-loop solve.
    pub deadline_us: f64,
    pub backend: String,
    /// The solver configuration as JSON (the resumable cache's key).
    pub settings: String,
    pub error: Option<String>,
    /// External planners: the child process's CPU time over the first solve
    /// (µs; `SolveStats::child_cpu_us`; an older file has no column).
    #[serde(default)]
    pub child_cpu_us: Option<f64>,
    /// External planners: the protocol's estimated share of the first solve's
    /// wall time (µs; `SolveStats::pipe_us`).
    #[serde(default)]
    pub pipe_us: Option<f64>,
    /// The environment (build and machine) that made the row: its id in the
    /// folder's `environments.json` ([`crate::environment`]; empty in a file
    /// written before environments were recorded).
    #[serde(default)]
    pub env: String,
}

impl SolveRow {
    /// Whether the solver was run on the instance (not skipped).
    pub fn attempted(&self) -> bool {
        self.status.is_attempt()
    }
    pub fn solved(&self) -> bool {
        self.status.is_solved()
    }
}

fn blank_row(instance: &Instance, solver: &str, backend: &str, settings: &str) -> SolveRow {
    SolveRow {
        instance: instance.id.clone(),
        solver: solver.to_string(),
        status: VerifiedStatus::Failed,
        wall_us: None,
        cold_us: None,
        repeats: None,
        timed: None,
        stable: None,
        nodes: None,
        evaluations: None,
        objective: None,
        optimum: instance.optimum.as_ref().map(|o| o.objective),
        gap: None,
        feasible: None,
        correct: None,
        castaways: instance.tags.castaways,
        agents: instance.tags.agents,
        horizon: instance.tags.horizon,
        layout: instance.tags.layout.as_str().to_string(),
        claimed: None,
        bound: None,
        optimum_solver: instance.optimum.as_ref().map(|o| o.solver.clone()),
        time_limit_ms: None,
        deadline_us: instance.problem.uav.dt * 1e6,
        backend: backend.to_string(),
        settings: settings.to_string(),
        error: None,
        child_cpu_us: None,
        pipe_us: None,
        env: String::new(),
    }
}

/// Solves one instance with one planner and verifies the plan
/// ([`crate::verdict::verified_solve`]). Never fails: a backend error becomes
/// status `failed`. One solve, so `wall_us` is its time and the repeat
/// columns stay empty; see [`solve_repeated`].
pub fn solve_one(
    instance: &Instance,
    solver: &str,
    backend: &str,
    planner: &mut dyn Planner,
    limits: &Limits,
) -> SolveRow {
    let solve = verified_solve(planner, &instance.problem, limits);
    scored_row(instance, solver, backend, &solve)
}

/// The row of one verified solve of `instance`, scored against its stored optimum.
fn scored_row(instance: &Instance, solver: &str, backend: &str, solve: &VerifiedSolve) -> SolveRow {
    let mut row = blank_row(instance, solver, backend, "");
    row.status = solve.status;
    row.claimed = solve.claimed;
    row.wall_us = solve.ran.then_some(solve.wall.as_secs_f64() * 1e6);
    if solve.plan.is_none() {
        row.error.clone_from(&solve.error);
    } else {
        row.error = solve.stats().note;
    }
    let Some(e) = &solve.evaluation else {
        return row;
    };
    let stats = solve.stats();
    row.nodes = Some(stats.nodes);
    row.evaluations = Some(stats.evaluations);
    row.bound = stats.bound;
    row.child_cpu_us = stats.child_cpu_us;
    row.pipe_us = stats.pipe_us;
    row.feasible = Some(e.feasible);
    row.objective = solve.objective();
    if let (Some(opt), Some(j), true) = (row.optimum, row.objective, e.feasible) {
        row.gap = Some((j - opt) / opt.abs().max(1e-300));
    }
    if solve.claimed == Some(PlanStatus::Optimal) {
        if let Some(opt) = row.optimum {
            row.correct = Some(
                e.feasible
                    && row
                        .objective
                        .is_some_and(|j| j <= opt || objectives_agree(j, opt, CORRECT_TOL)),
            );
        }
    }
    row
}

/// Whether a repeat's answer equals the first: the same status and controls
/// (NaN equal to NaN), or both without a plan.
fn same_answer(first: Option<&Plan>, again: Option<&Plan>) -> bool {
    match (first, again) {
        (Some(a), Some(b)) => {
            a.status == b.status
                && a.controls.len() == b.controls.len()
                && a.controls.iter().zip(&b.controls).all(|(u, v)| {
                    u.iter()
                        .zip(v)
                        .all(|(x, y)| x == y || (x.is_nan() && y.is_nan()))
                })
        }
        (None, None) => true,
        _ => false,
    }
}

/// The median of `times` (the mean of the two middle values for an even
/// count), `None` for no times.
pub fn median_time(times: &[f64]) -> Option<f64> {
    if times.is_empty() {
        return None;
    }
    let mut v = times.to_vec();
    v.sort_by(f64::total_cmp);
    Some(quantile_sorted(&v, 0.5))
}

/// Solves one instance `repeats` times with the same planner: the first solve
/// is [`solve_one`]'s (verified and scored, with a fresh budget from `limits`;
/// its time is `cold_us`), then up to `repeats` − 1 warm repeats, each a
/// verified solve with a fresh budget and timed alone, until the pair has
/// spent [`REPEAT_BUDGET`]. `wall_us` is the median of the timed solves,
/// `timed` their number, `stable` whether every repeat answered as the first.
pub fn solve_repeated(
    instance: &Instance,
    solver: &str,
    backend: &str,
    planner: &mut dyn Planner,
    limits: &Limits,
    repeats: usize,
) -> SolveRow {
    let pair_start = Instant::now();
    let first = verified_solve(planner, &instance.problem, limits);
    let mut row = scored_row(instance, solver, backend, &first);
    row.repeats = Some(u32::try_from(repeats).unwrap_or(u32::MAX));
    if !first.ran {
        // Not built, not compiled, or the problem was refused: nothing timed.
        row.wall_us = None;
        row.timed = Some(0);
        return row;
    }
    let cold = first.wall.as_secs_f64() * 1e6;
    let mut times = vec![cold];
    let mut stable = true;
    while times.len() < repeats && pair_start.elapsed() <= REPEAT_BUDGET {
        let again = verified_solve(planner, &instance.problem, limits);
        times.push(again.wall.as_secs_f64() * 1e6);
        stable &= same_answer(first.plan.as_ref(), again.plan.as_ref());
    }
    row.cold_us = Some(cold);
    row.wall_us = median_time(&times);
    row.timed = Some(u32::try_from(times.len()).unwrap_or(u32::MAX));
    row.stable = (times.len() > 1).then_some(stable);
    row
}

/// Solves one instance with one configuration (building a fresh planner),
/// timed by [`solve_repeated`] with `repeats` solves under the configuration's
/// limits.
pub fn solve_with(instance: &Instance, cfg: &SolverConfig, repeats: usize) -> SolveRow {
    solve_with_env(
        instance,
        cfg,
        repeats,
        &crate::planners::PlannerEnv::default(),
    )
}

/// [`solve_with`], the planner built in the run's `env` (external planners:
/// its log folder and the pool whose children serve every instance).
pub fn solve_with_env(
    instance: &Instance,
    cfg: &SolverConfig,
    repeats: usize,
    env: &crate::planners::PlannerEnv,
) -> SolveRow {
    let settings = settings_key(cfg);
    let kind = cfg.backend.kind();
    if let Some(h) = cfg.horizon {
        if h as usize != instance.problem.horizon {
            let mut row = blank_row(instance, &cfg.name, kind, &settings);
            row.status = VerifiedStatus::HorizonMismatch;
            row.error = Some(format!(
                "solver horizon {h} differs from the instance's K = {}",
                instance.problem.horizon
            ));
            return row;
        }
    }
    let mut handle = PlannerHandle::new_in(cfg, env);
    handle.set_seed(instance_planner_seed(instance));
    let mut row = match handle.ensure_built() {
        Ok(planner) => solve_repeated(
            instance,
            &cfg.name,
            kind,
            planner.as_mut(),
            &Limits::of(cfg),
            repeats,
        ),
        Err((status, message)) => {
            let mut row = blank_row(instance, &cfg.name, kind, &settings);
            row.status = status;
            row.error = Some(message);
            row
        }
    };
    row.settings = settings;
    row.time_limit_ms = cfg.time_limit_ms;
    row
}

/// [`solve_with`] behind a panic boundary: a panic outside the planner's own
/// call (which [`crate::verdict`] already contains) is this pair's `failed`
/// row, not the end of the run.
fn solve_contained(
    instance: &Instance,
    cfg: &SolverConfig,
    repeats: usize,
    env: &crate::planners::PlannerEnv,
) -> SolveRow {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        solve_with_env(instance, cfg, repeats, env)
    }))
    .unwrap_or_else(|payload| {
        let mut row = blank_row(instance, &cfg.name, cfg.backend.kind(), &settings_key(cfg));
        row.status = VerifiedStatus::Failed;
        row.error = Some(format!(
            "the solve panicked: {}",
            crate::verdict::panic_message(payload.as_ref())
        ));
        row
    })
}

/// The cache key of a row: the code fingerprint of the build
/// ([`crate::fingerprint`]) and the solver configuration as JSON, so that a
/// row of another build or configuration is never reused (the resume refuses it).
fn settings_key(cfg: &SolverConfig) -> String {
    format!(
        "code={} {}",
        crate::fingerprint::CODE_HASH,
        serde_json::to_string(cfg).unwrap_or_default()
    )
}

/// What `castaway solve` does.
#[derive(Debug, Clone)]
pub struct SolveOptions {
    pub instances: PathBuf,
    pub solvers: Vec<String>,
    pub solvers_dir: PathBuf,
    pub out: PathBuf,
    pub jobs: usize,
    pub shift_ms: f64,
    pub rerun: bool,
    /// Only the instances of this horizon.
    pub horizon: Option<usize>,
    /// Timed solves per pair (1..=[`MAX_REPEATS`]): one cold, the rest warm.
    pub repeats: usize,
}

/// Why `castaway solve` failed.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    #[error(transparent)]
    Input(#[from] ScenarioError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("cannot start {jobs} worker threads: {message}")]
    Pool { jobs: usize, message: String },
}

/// The result of a run: every row (instance order, then solver order) and the
/// per-solver summaries.
#[derive(Debug, Clone)]
pub struct SolveOutcome {
    pub rows: Vec<SolveRow>,
    pub summaries: Vec<SolverSummary>,
    pub reused: usize,
    pub instances: usize,
}

/// Runs `castaway solve`.
///
/// # Errors
/// [`SolveError::Input`] for an unloadable instance or solver, or an empty
/// folder; [`SolveError::Output`] for a file that cannot be written.
pub fn run(opts: &SolveOptions) -> Result<SolveOutcome, SolveError> {
    let mut instances = load_dir(&opts.instances)?;
    if let Some(k) = opts.horizon {
        instances.retain(|i| i.problem.horizon == k);
    }
    if instances.is_empty() {
        return Err(ScenarioError::invalid(
            &opts.instances.display().to_string(),
            "--instances",
            match opts.horizon {
                Some(k) => format!("holds no instance files (*.json) of horizon {k}"),
                None => "holds no instance files (*.json)".to_string(),
            },
        )
        .into());
    }
    if opts.solvers.is_empty() {
        return Err(ScenarioError::invalid("command line", "--solvers", "is empty").into());
    }
    let mut solvers: Vec<SolverConfig> = Vec::new();
    for spec in &opts.solvers {
        let cfg = SolverConfig::resolve_option(spec, &opts.solvers_dir, "--solvers")?;
        if solvers.iter().any(|s| s.name == cfg.name) {
            return Err(ScenarioError::invalid(
                spec,
                "--solvers",
                format!("solver name `{}` is listed twice", cfg.name),
            )
            .into());
        }
        solvers.push(cfg);
    }
    if !(opts.shift_ms.is_finite() && opts.shift_ms >= 0.0) {
        return Err(ScenarioError::invalid(
            "command line",
            "--shift-ms",
            format!("{} must be a finite number ≥ 0", opts.shift_ms),
        )
        .into());
    }
    if !(1..=MAX_REPEATS).contains(&opts.repeats) {
        return Err(ScenarioError::invalid(
            "command line",
            "--repeats",
            format!(
                "{} is outside the allowed range 1..={MAX_REPEATS}",
                opts.repeats
            ),
        )
        .into());
    }
    let repeats_tag = u32::try_from(opts.repeats).ok();
    crate::files::create_folder(&opts.out)?;
    let csv_path = opts.out.join("instances.csv");
    let earlier = read_earlier_rows(&csv_path)?;
    // Rows of other (instance, solver) pairs stay in instances.csv, after this
    // run's rows in their earlier order, like compare keeps other missions.
    let pairs: std::collections::HashSet<(&str, &str)> = instances
        .iter()
        .flat_map(|i| {
            solvers
                .iter()
                .map(move |s| (i.id.as_str(), s.name.as_str()))
        })
        .collect();
    let kept: Vec<SolveRow> = earlier
        .iter()
        .filter(|r| !pairs.contains(&(r.instance.as_str(), r.solver.as_str())))
        .cloned()
        .collect();
    let cache = if opts.rerun {
        HashMap::new()
    } else {
        cache_of(&earlier)
    };
    check_cached_fingerprints(&cache, &instances, &solvers, &csv_path)?;
    // External planners log to <out>/logs and their children serve every instance.
    let env = crate::planners::PlannerEnv::new(Some(opts.out.join("logs")));
    let current = crate::environment::Current::collect();
    let cached = |inst: &Instance, cfg: &SolverConfig| {
        let key = (inst.id.clone(), cfg.name.clone(), settings_key(cfg));
        cache.get(&key).filter(|r| r.repeats == repeats_tag)
    };
    // Only an invocation that makes rows adds its environment.
    if instances
        .iter()
        .any(|i| solvers.iter().any(|c| cached(i, c).is_none()))
    {
        let mut envs = crate::environment::Environments::read(&opts.out).map_err(|m| {
            ScenarioError::Parse {
                file: opts
                    .out
                    .join(crate::environment::ENVIRONMENTS_FILE)
                    .display()
                    .to_string(),
                message: m,
            }
        })?;
        envs.register(&current);
        envs.write(&opts.out)?;
    }

    let n = instances.len();
    let poisoned = std::sync::atomic::AtomicBool::new(false);
    let done = Mutex::new(Progress {
        rows: vec![None; n],
        error: None,
        reused: 0,
        finished: 0,
        bar: crate::progress::LazyProgress::new(n as u64, "solve"),
    });
    let work = |i: usize| {
        let inst = &instances[i];
        let mut rows = Vec::with_capacity(solvers.len());
        let mut reused = 0;
        for cfg in &solvers {
            // A row timed under another protocol (or an old file without
            // the column) is recomputed.
            match cached(inst, cfg) {
                Some(r) => {
                    reused += 1;
                    rows.push(r.clone());
                }
                None => {
                    let mut row = solve_contained(inst, cfg, opts.repeats, &env);
                    row.env = current.id.clone();
                    rows.push(row);
                }
            }
        }
        // A poisoned lock (a thread that panicked while holding it) still
        // holds every row recorded so far: keep them and say so at the end.
        let mut guard = done.lock().unwrap_or_else(|p| {
            poisoned.store(true, std::sync::atomic::Ordering::Relaxed);
            p.into_inner()
        });
        guard.rows[i] = Some(rows);
        guard.reused += reused;
        guard.finished += 1;
        let finished = guard.finished as u64;
        guard.bar.set(finished);
        let partial: Vec<SolveRow> = guard
            .rows
            .iter()
            .flatten()
            .flatten()
            .chain(&kept)
            .cloned()
            .collect();
        if let Err(e) = csv_bytes(&csv_path, &partial).and_then(|b| write_atomic(&csv_path, &b)) {
            guard.error.get_or_insert(e);
        }
    };
    if opts.jobs > 1 {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(opts.jobs)
            .build()
            .map_err(|e| SolveError::Pool {
                jobs: opts.jobs,
                message: e.to_string(),
            })?;
        pool.install(|| {
            use rayon::prelude::*;
            (0..n).into_par_iter().for_each(work);
        });
    } else {
        (0..n).for_each(work);
    }
    let mut progress = done.into_inner().unwrap_or_else(|p| {
        poisoned.store(true, std::sync::atomic::Ordering::Relaxed);
        p.into_inner()
    });
    progress.bar.finish();
    if poisoned.load(std::sync::atomic::Ordering::Relaxed) {
        eprintln!(
            "solve: a worker thread panicked while recording rows (a castaway bug; the rows recorded are kept, please report it)"
        );
    }
    if let Some(e) = progress.error {
        return Err(e.into());
    }
    let reused = progress.reused;
    if reused > 0 {
        eprintln!(
            "solve: {reused} row(s) reused from an earlier {} (same instance, solver, settings and --repeats; --rerun recomputes)",
            csv_path.display()
        );
    }
    let rows: Vec<SolveRow> = progress.rows.into_iter().flatten().flatten().collect();
    let all: Vec<SolveRow> = rows.iter().chain(&kept).cloned().collect();
    let bytes = csv_bytes(&csv_path, &all)?;
    write_atomic(&csv_path, &bytes)?;
    if !kept.is_empty() {
        eprintln!(
            "solve: kept {} row(s) of other instances or solvers in {}",
            kept.len(),
            csv_path.display()
        );
    }

    let summaries = summarise(&rows, &solvers, opts.shift_ms);
    print_overheads(&env.overheads());
    drop(env); // shuts the external planners down
    write_report(opts, &instances, &solvers, &rows, &summaries)?;
    Ok(SolveOutcome {
        rows,
        summaries,
        reused,
        instances: n,
    })
}

/// Rows of the instances finished so far (by instance index).
struct Progress {
    rows: Vec<Option<Vec<SolveRow>>>,
    error: Option<OutputError>,
    reused: usize,
    /// Instances done, and the progress bar (with ETA) that shows them.
    finished: usize,
    bar: crate::progress::LazyProgress,
}

/// Refuses to resume over rows of the same (instance, solver) that another
/// build or solver configuration made: the first mismatching field (the code
/// fingerprint or a solver setting) is named, with `--rerun` offered.
/// A resume reuses a row only when its whole fingerprint matches.
fn check_cached_fingerprints(
    cache: &HashMap<(String, String, String), SolveRow>,
    instances: &[Instance],
    solvers: &[SolverConfig],
    csv_path: &Path,
) -> Result<(), ScenarioError> {
    let wanted: HashMap<(&str, &str), (&SolverConfig, String)> = instances
        .iter()
        .flat_map(|i| {
            solvers
                .iter()
                .map(move |c| ((i.id.as_str(), c.name.as_str()), (c, settings_key(c))))
        })
        .collect();
    let mut stored: Vec<&SolveRow> = cache.values().collect();
    stored.sort_by(|a, b| (&a.instance, &a.solver).cmp(&(&b.instance, &b.solver)));
    for row in stored {
        let Some((cfg, key)) = wanted.get(&(row.instance.as_str(), row.solver.as_str())) else {
            continue;
        };
        // Another `--repeats` is another timing protocol, not another result:
        // such rows are recomputed (see the module docs).
        let field = if row.settings != *key {
            first_settings_difference(&row.settings, key, cfg)
        } else {
            None
        };
        if let Some(field) = field {
            return Err(ScenarioError::invalid(
                &csv_path.display().to_string(),
                &field,
                format!(
                    "the row of instance `{}`, solver `{}` was made with another {field}: \
                     use another --out, or --rerun to recompute",
                    row.instance, row.solver
                ),
            ));
        }
    }
    Ok(())
}

/// The first field in which a stored settings key differs from this run's:
/// `code` (the build's fingerprint) or `solver.<setting>`.
fn first_settings_difference(stored: &str, current: &str, cfg: &SolverConfig) -> Option<String> {
    let split = |s: &str| -> (String, String) {
        let (code, json) = s.split_once(' ').unwrap_or((s, ""));
        (
            code.trim_start_matches("code=").to_string(),
            json.to_string(),
        )
    };
    let ((code_a, json_a), (code_b, json_b)) = (split(stored), split(current));
    if code_a != code_b {
        return Some(format!("code fingerprint ({code_a} there, {code_b} here)"));
    }
    let parse = |j: &str| serde_json::from_str::<serde_json::Value>(j).ok();
    let path = match (parse(&json_a), parse(&json_b)) {
        (Some(a), Some(b)) => {
            crate::diff::first_value_difference(&a, &b, String::new()).map(|d| d.path)
        }
        _ => Some(String::new()),
    };
    path.map(|p| {
        if p.is_empty() {
            format!("solver configuration of `{}`", cfg.name)
        } else {
            format!("solver setting `{p}` of `{}`", cfg.name)
        }
    })
}

/// The rows of an earlier `instances.csv` in the output folder (none if the
/// file is missing).
///
/// # Errors
/// A file that is not an `instances.csv` of `castaway solve` (another header
/// or a row that does not parse): refused rather than overwritten.
fn read_earlier_rows(path: &Path) -> Result<Vec<SolveRow>, ScenarioError> {
    let file = path.display().to_string();
    let mut r = match csv::Reader::from_path(path) {
        Ok(r) => r,
        Err(e) => {
            return match e.kind() {
                csv::ErrorKind::Io(io) if io.kind() == std::io::ErrorKind::NotFound => {
                    Ok(Vec::new())
                }
                _ => Err(ScenarioError::invalid(
                    &file,
                    "--out",
                    format!("cannot read: {e}"),
                )),
            }
        }
    };
    let foreign = |message: String| {
        ScenarioError::invalid(
            &file,
            "--out",
            format!(
                "{message}: not an instances.csv of castaway solve; refusing to overwrite it (choose another --out)"
            ),
        )
    };
    let header = r
        .headers()
        .map_err(|e| foreign(format!("bad header ({e})")))?
        .clone();
    if header.get(0) != Some("instance") || header.get(1) != Some("solver") {
        return Err(foreign(format!(
            "header `{}`",
            header.iter().collect::<Vec<_>>().join(",")
        )));
    }
    let mut rows = Vec::new();
    for (i, row) in r.deserialize::<SolveRow>().enumerate() {
        rows.push(row.map_err(|e| foreign(format!("line {}: {e}", i + 2)))?);
    }
    Ok(rows)
}

/// The resumable cache: attempted rows by (instance, solver, settings).
fn cache_of(rows: &[SolveRow]) -> HashMap<(String, String, String), SolveRow> {
    rows.iter()
        .filter(|r| r.attempted())
        .map(|r| {
            (
                (r.instance.clone(), r.solver.clone(), r.settings.clone()),
                r.clone(),
            )
        })
        .collect()
}

/// Per-solver figures of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SolverSummary {
    pub solver: String,
    pub backend: String,
    pub attempted: usize,
    pub skipped: usize,
    pub solved: usize,
    pub success_rate: f64,
    /// Plans claiming optimal on instances with a stored optimum.
    pub claimed_optimal: usize,
    pub correct: usize,
    pub claimed_optimal_infeasible: usize,
    /// Optimality gaps of feasible plans with a stored optimum.
    pub gap: Distribution,
    /// Plans whose gap exceeds [`CORRECT_TOL`].
    pub gap_positive: usize,
    /// Plans below the lattice optimum by more than [`CORRECT_TOL`] (off-lattice controls).
    pub gap_negative: usize,
    /// Attempted pairs whose instance has a stored optimum.
    pub with_optimum: usize,
    /// Of those, the feasible plans within [`CORRECT_TOL`] of it (the budget
    /// study's "solved", `crate::budget_study`).
    pub at_optimum: usize,
    /// Shifted geometric mean of wall times, failures at the limit (µs).
    pub sgm_us: f64,
    /// `sgm_us` over the best solver's.
    pub sgm_ratio: f64,
    /// The time a failure was charged (µs).
    pub fail_time_us: f64,
    /// Wall times of attempted pairs, each the median of its timed solves (µs).
    pub wall_us: Distribution,
    /// Cold (first-solve) wall times of attempted pairs (µs).
    pub cold_us: Distribution,
    pub deadline_misses: usize,
    /// Attempted pairs with at least one warm repeat (`stable` known).
    pub repeated: usize,
    /// Of those, the pairs whose plan changed on a repeat (`stable == false`).
    pub unstable: usize,
    pub nodes: Distribution,
    pub evaluations: Distribution,
    pub status_counts: StatusCounts,
}

/// Shifted geometric mean `exp(mean ln(t + sh)) − sh`.
pub fn shifted_geometric_mean(times: &[f64], shift: f64) -> f64 {
    if times.is_empty() {
        return f64::NAN;
    }
    let m = times.iter().map(|t| (t + shift).ln()).sum::<f64>() / times.len() as f64;
    m.exp() - shift
}

/// The time charged to `row` in time metrics: its wall time if solved, else `fail_us`.
fn charged(row: &SolveRow, fail_us: f64) -> f64 {
    match (row.solved(), row.wall_us) {
        (true, Some(w)) => w,
        _ => fail_us,
    }
}

fn fail_time_us(cfg: Option<&SolverConfig>, run_max_us: f64) -> f64 {
    cfg.and_then(|c| c.time_limit_ms)
        .map(|ms| ms * 1e3)
        .unwrap_or(run_max_us)
}

/// Computes every solver's summary (see the module docs).
pub fn summarise(rows: &[SolveRow], solvers: &[SolverConfig], shift_ms: f64) -> Vec<SolverSummary> {
    let shift = shift_ms * 1e3;
    let run_max = rows
        .iter()
        .filter(|r| r.attempted())
        .filter_map(|r| r.wall_us)
        .fold(0.0f64, f64::max);
    let mut out: Vec<SolverSummary> = solvers
        .iter()
        .map(|cfg| {
            let mine: Vec<&SolveRow> = rows.iter().filter(|r| r.solver == cfg.name).collect();
            let att: Vec<&SolveRow> = mine.iter().copied().filter(|r| r.attempted()).collect();
            let fail_us = fail_time_us(Some(cfg), run_max);
            let solved = att.iter().filter(|r| r.solved()).count();
            let claimed: Vec<&&SolveRow> = att.iter().filter(|r| r.correct.is_some()).collect();
            let gaps: Vec<f64> = att.iter().filter_map(|r| r.gap).collect();
            let walls: Vec<f64> = att.iter().filter_map(|r| r.wall_us).collect();
            let times: Vec<f64> = att.iter().map(|r| charged(r, fail_us)).collect();
            let mut status_counts = StatusCounts::default();
            for r in &mine {
                status_counts.add(r.status);
            }
            SolverSummary {
                solver: cfg.name.clone(),
                backend: cfg.backend.kind().to_string(),
                attempted: att.len(),
                skipped: mine.len() - att.len(),
                solved,
                success_rate: ratio(solved, att.len()),
                claimed_optimal: claimed.len(),
                correct: claimed.iter().filter(|r| r.correct == Some(true)).count(),
                claimed_optimal_infeasible: att
                    .iter()
                    .filter(|r| r.status == VerifiedStatus::ClaimedOptimalInfeasible)
                    .count(),
                gap_positive: gaps.iter().filter(|g| **g > CORRECT_TOL).count(),
                gap_negative: gaps.iter().filter(|g| **g < -CORRECT_TOL).count(),
                with_optimum: att.iter().filter(|r| r.optimum.is_some()).count(),
                at_optimum: gaps.iter().filter(|g| **g <= CORRECT_TOL).count(),
                gap: Distribution::of(&gaps),
                sgm_us: shifted_geometric_mean(&times, shift),
                sgm_ratio: f64::NAN,
                fail_time_us: fail_us,
                deadline_misses: att
                    .iter()
                    .filter(|r| r.wall_us.is_some_and(|w| w > r.deadline_us))
                    .count(),
                wall_us: Distribution::of(&walls),
                cold_us: Distribution::of(
                    &att.iter().filter_map(|r| r.cold_us).collect::<Vec<_>>(),
                ),
                repeated: att.iter().filter(|r| r.stable.is_some()).count(),
                unstable: att.iter().filter(|r| r.stable == Some(false)).count(),
                nodes: Distribution::of(
                    &att.iter()
                        .filter_map(|r| r.nodes.map(|n| n as f64))
                        .collect::<Vec<_>>(),
                ),
                evaluations: Distribution::of(
                    &att.iter()
                        .filter_map(|r| r.evaluations.map(|n| n as f64))
                        .collect::<Vec<_>>(),
                ),
                status_counts,
            }
        })
        .collect();
    let best = out
        .iter()
        .map(|s| s.sgm_us)
        .filter(|t| t.is_finite())
        .fold(f64::INFINITY, f64::min);
    for s in &mut out {
        s.sgm_ratio = s.sgm_us / best;
    }
    out
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        f64::NAN
    } else {
        a as f64 / b as f64
    }
}

/// A median with its 95 % bootstrap interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairedRatio {
    pub pairs: usize,
    pub median: f64,
    pub lo: f64,
    pub hi: f64,
}

/// Median of `values` with a percentile bootstrap interval (2000 resamples,
/// fixed seed, so the report is reproducible).
pub fn bootstrap_median(values: &[f64]) -> Option<PairedRatio> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let median = quantile_sorted(&v, 0.5);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed);
    let mut meds = Vec::with_capacity(2000);
    let mut sample = vec![0.0; v.len()];
    for _ in 0..2000 {
        for s in sample.iter_mut() {
            *s = v[rng.random_range(0..v.len())];
        }
        sample.sort_by(f64::total_cmp);
        meds.push(quantile_sorted(&sample, 0.5));
    }
    meds.sort_by(f64::total_cmp);
    Some(PairedRatio {
        pairs: v.len(),
        median,
        lo: quantile_sorted(&meds, 0.025),
        hi: quantile_sorted(&meds, 0.975),
    })
}

/// Paired per-instance ratios of `solver` against `reference`:
/// (wall time, failures charged at the limit; nodes, where both are positive).
pub fn paired_ratios(
    rows: &[SolveRow],
    solver: &str,
    reference: &str,
    summaries: &[SolverSummary],
) -> (Option<PairedRatio>, Option<PairedRatio>) {
    let fail = |name: &str| {
        summaries
            .iter()
            .find(|s| s.solver == name)
            .map(|s| s.fail_time_us)
            .unwrap_or(f64::NAN)
    };
    let (fs, fr) = (fail(solver), fail(reference));
    let refs: HashMap<&str, &SolveRow> = rows
        .iter()
        .filter(|r| r.solver == reference && r.attempted())
        .map(|r| (r.instance.as_str(), r))
        .collect();
    let mut times = Vec::new();
    let mut nodes = Vec::new();
    for r in rows.iter().filter(|r| r.solver == solver && r.attempted()) {
        let Some(b) = refs.get(r.instance.as_str()) else {
            continue;
        };
        let (ta, tb) = (charged(r, fs), charged(b, fr));
        if ta > 0.0 && tb > 0.0 {
            times.push(ta / tb);
        }
        if let (Some(na), Some(nb)) = (r.nodes, b.nodes) {
            if na > 0 && nb > 0 {
                nodes.push(na as f64 / nb as f64);
            }
        }
    }
    (bootstrap_median(&times), bootstrap_median(&nodes))
}

/// Dolan–Moré ratios `r = t / min_s t` per solver over the instances every
/// listed solver attempted (failures ∞). Returns the series and the instance count.
pub fn profile_ratios(rows: &[SolveRow], solvers: &[&str]) -> (Vec<(String, Vec<f64>)>, usize) {
    let mut by_inst: BTreeMap<&str, Vec<Option<&SolveRow>>> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.attempted()) {
        if let Some(k) = solvers.iter().position(|s| *s == r.solver) {
            by_inst
                .entry(r.instance.as_str())
                .or_insert_with(|| vec![None; solvers.len()])[k] = Some(r);
        }
    }
    let mut series: Vec<(String, Vec<f64>)> = solvers
        .iter()
        .map(|s| (s.to_string(), Vec::new()))
        .collect();
    let mut count = 0;
    for rs in by_inst.values() {
        if rs.iter().any(|r| r.is_none()) {
            continue;
        }
        count += 1;
        let t: Vec<f64> = rs
            .iter()
            .map(|r| match r {
                Some(r) if r.solved() => r.wall_us.unwrap_or(f64::INFINITY).max(1e-3),
                _ => f64::INFINITY,
            })
            .collect();
        let best = t.iter().copied().fold(f64::INFINITY, f64::min);
        for (k, tk) in t.iter().enumerate() {
            series[k].1.push(if best.is_finite() {
                tk / best
            } else {
                f64::INFINITY
            });
        }
    }
    (series, count)
}

pub use crate::environment::{locked_version, utc_from_unix, utc_now};

/// `x` (a statistic of `d`), or NaN when `d` is empty.
fn known(d: &Distribution, x: f64) -> f64 {
    if d.count == 0 {
        f64::NAN
    } else {
        x
    }
}

fn median(v: &[f64]) -> f64 {
    let d = Distribution::of(v);
    known(&d, d.median)
}

fn fmt_opt(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "–".into()
    }
}

fn fmt_rate(a: usize, b: usize) -> String {
    if b == 0 {
        "–".into()
    } else {
        format!("{:.1} % ({a}/{b})", 100.0 * a as f64 / b as f64)
    }
}

fn fmt_ratio(r: &Option<PairedRatio>) -> String {
    match r {
        Some(p) => format!(
            "{} [{}, {}] (n = {})",
            fmt_sig(p.median),
            fmt_sig(p.lo),
            fmt_sig(p.hi),
            p.pairs
        ),
        None => "–".into(),
    }
}

/// Three significant digits.
fn fmt_sig(x: f64) -> String {
    if !x.is_finite() {
        return "–".into();
    }
    if x == 0.0 {
        return "0".into();
    }
    let mag = x.abs().log10().floor() as i32;
    let digits = (2 - mag).max(0) as usize;
    format!("{x:.digits$}")
}

/// The report's lines on external planners, from their rows (so a resumed
/// run reports every row it holds, whichever run made it): the median of
/// `pipe_us`, each first solve's protocol share of its wall time, and of
/// `child_cpu_us`, the planner process's own CPU time. The null round trips
/// each run measures to estimate `pipe_us` are printed on the terminal only
/// ([`print_overheads`]).
fn external_overhead_items(rows: &[SolveRow]) -> Vec<String> {
    let mut solvers: Vec<&str> = rows
        .iter()
        .filter(|r| r.pipe_us.is_some())
        .map(|r| r.solver.as_str())
        .collect();
    solvers.sort_unstable();
    solvers.dedup();
    let item = |solver: &str| {
        let of = |f: fn(&SolveRow) -> Option<f64>| -> Vec<f64> {
            rows.iter()
                .filter(|r| r.solver == solver)
                .filter_map(f)
                .collect()
        };
        let pipe = of(|r| r.pipe_us);
        let child = of(|r| r.child_cpu_us);
        format!(
            "external planner {}: the protocol's share of a solve's wall time (`pipe_us`, \
             estimated per row from null round trips measured in the run that made it) has \
             median {} µs over {} rows; the planner process's own CPU time (`child_cpu_us`) \
             median {} µs",
            md_code(solver),
            fmt_opt(median_time(&pipe).unwrap_or(f64::NAN), 1),
            pipe.len(),
            fmt_opt(median_time(&child).unwrap_or(f64::NAN), 1)
        )
    };
    solvers.into_iter().map(item).collect()
}

/// The protocol overhead this run measured for each external planner (null
/// round trips), on the terminal: a property of this invocation's machine,
/// not of the rows.
fn print_overheads(overheads: &[(String, crate::planners::external::Overhead)]) {
    for (solver, o) in overheads {
        eprintln!(
            "solve: external planner {solver}: null round trips in this run: {} µs per solve \
             (a {} B K = 5 problem), {} µs per evaluation callback",
            fmt_sig(o.solve_us),
            o.problem_bytes,
            fmt_sig(o.message_us)
        );
    }
}

/// The report line on where the instances came from: a fingerprint of their
/// content (id, problem, tags and optimum as JSON, in id order), which names
/// the library exactly whatever its files are called, and the code
/// fingerprints of the builds that extracted them where the files record one.
fn instance_provenance(instances: &[Instance]) -> String {
    let mut ids: Vec<(&str, String)> = instances
        .iter()
        .map(|i| (i.id.as_str(), serde_json::to_string(i).unwrap_or_default()))
        .collect();
    ids.sort();
    let text: String = ids.iter().map(|(_, j)| format!("{j}\n")).collect();
    let mut by_code: BTreeMap<&str, usize> = BTreeMap::new();
    for i in instances {
        if let Some(c) = i.code_hash.as_deref() {
            *by_code.entry(c).or_insert(0) += 1;
        }
    }
    let unrecorded = instances.len() - by_code.values().sum::<usize>();
    let mut extracted: Vec<String> = by_code
        .iter()
        .map(|(c, n)| format!("{} ({n})", md_code(c)))
        .collect();
    if unrecorded > 0 {
        extracted.push(format!(
            "extracted before the files recorded it ({unrecorded})"
        ));
    }
    format!(
        "instance content fingerprint (every instance's JSON, in id order): `{:016x}`; code fingerprint of the extracting build: {}",
        crate::rng::fnv1a(&text),
        extracted.join(", ")
    )
}

/// The summaries as the claims of "What this shows" read them.
fn claim_figures(summaries: &[SolverSummary]) -> Vec<crate::report::claims::SolveFigures> {
    summaries
        .iter()
        .map(|s| crate::report::claims::SolveFigures {
            name: s.solver.clone(),
            attempted: s.attempted,
            skipped: s.skipped,
            solved: s.solved,
            sgm_ratio: s.sgm_ratio,
            claimed_optimal: s.claimed_optimal,
            correct: s.correct,
        })
        .collect()
}

/// What the report of a run is built from.
struct ReportInput<'a> {
    opts: &'a SolveOptions,
    instances: &'a [Instance],
    solvers: &'a [SolverConfig],
    rows: &'a [SolveRow],
    summaries: &'a [SolverSummary],
    /// Instances, and those with a stored optimum, by horizon K.
    by_k: BTreeMap<usize, (usize, usize)>,
}

/// Writes the run's figures, then `report.md` and `index.html`, both from one
/// [`Document`] ([`report_document`]), so the two never disagree.
fn write_report(
    opts: &SolveOptions,
    instances: &[Instance],
    solvers: &[SolverConfig],
    rows: &[SolveRow],
    summaries: &[SolverSummary],
) -> Result<(), SolveError> {
    let envs = read_environments(&opts.out)?;
    let input = ReportInput {
        opts,
        instances,
        solvers,
        rows,
        summaries,
        by_k: horizon_counts(instances),
    };
    let figures = write_figures(&input)?;
    let doc = report_document(&input, &envs, figures);
    write_atomic(&opts.out.join("report.md"), doc.markdown().as_bytes())?;
    crate::report::html::write_index(&doc, &opts.out, &Extras::default())?;
    Ok(())
}

/// The folder's `environments.json`.
fn read_environments(out: &Path) -> Result<Environments, SolveError> {
    Environments::read(out).map_err(|m| {
        ScenarioError::Parse {
            file: out
                .join(crate::environment::ENVIRONMENTS_FILE)
                .display()
                .to_string(),
            message: m,
        }
        .into()
    })
}

/// Instances, and those with a stored optimum, by horizon K.
fn horizon_counts(instances: &[Instance]) -> BTreeMap<usize, (usize, usize)> {
    let mut by_k: BTreeMap<usize, (usize, usize)> = BTreeMap::new();
    for i in instances {
        let e = by_k.entry(i.problem.horizon).or_insert((0, 0));
        e.0 += 1;
        e.1 += usize::from(i.optimum.is_some());
    }
    by_k
}

/// The report of a run, section by section.
fn report_document(r: &ReportInput, envs: &Environments, figures: Figures) -> Document {
    let mut doc = Document::new();
    doc.heading(1, "Solver comparison on frozen instances");
    doc.list(setup_items(r));
    doc.heading(2, "What this shows");
    doc.list(crate::report::claims::solve_sentences(&claim_figures(
        r.summaries,
    )));
    doc.heading(2, "Environment");
    let counts = crate::environment::count(r.rows.iter().map(|row| row.env.as_str()));
    crate::report::sections::environment(&mut doc, envs, &counts, "rows");
    summary_section(&mut doc, r.summaries);
    wall_time_section(&mut doc, r.summaries, r.opts.repeats);
    gap_section(&mut doc, r.summaries);
    horizon_section(&mut doc, r);
    paired_section(&mut doc, r);
    status_section(&mut doc, r.summaries);
    figures_section(&mut doc, figures);
    doc
}

/// The list under the title: the instances and their provenance, the
/// solvers, the protocol, the time metrics, the correctness rule and the
/// external planners' overheads.
fn setup_items(r: &ReportInput) -> Vec<String> {
    let mut items = vec![
        instances_item(r),
        instance_provenance(r.instances),
        solvers_item(r.solvers),
        protocol_item(r.opts),
        time_metrics_item(r.opts.shift_ms, r.rows),
        format!(
            "correct: claims `optimal`, feasible, and J ≤ J* + {CORRECT_TOL:e}·|J*| for the \
             stored lattice optimum J* (a backend with off-lattice controls may beat J*: \
             negative gap)"
        ),
    ];
    items.extend(external_overhead_items(r.rows));
    items
}

fn instances_item(r: &ReportInput) -> String {
    format!(
        "instances: {} from {}{} ({})",
        r.instances.len(),
        md_code(&r.opts.instances.display().to_string()),
        r.opts
            .horizon
            .map(|k| format!(" (only K = {k})"))
            .unwrap_or_default(),
        r.by_k
            .iter()
            .map(|(k, (n, o))| format!("K = {k}: {n}, {o} with a stored optimum"))
            .collect::<Vec<_>>()
            .join("; ")
    )
}

fn solvers_item(solvers: &[SolverConfig]) -> String {
    let each = solvers.iter().map(|s| {
        format!(
            "{} ({}{}{})",
            md_code(&s.name),
            s.backend.kind(),
            s.horizon
                .map(|h| format!(", horizon {h}"))
                .unwrap_or_default(),
            s.time_limit_ms
                .map(|t| format!(", limit {t} ms"))
                .unwrap_or_default()
        )
    });
    format!("solvers: {}", each.collect::<Vec<_>>().join(", "))
}

fn protocol_item(opts: &SolveOptions) -> String {
    format!(
        "protocol: each (instance, solver) pair: one cold solve by a fresh planner, then up to \
         {} warm repeat(s) with the same planner, each with a fresh budget (R = {} timed solves; \
         no repeat starts after {} ms on the pair); wall time = median of the timed solves; \
         single-threaded; {} worker thread(s) over instances; the first plan re-scored by the \
         evaluator, the repeats' controls and status compared with it",
        opts.repeats - 1,
        opts.repeats,
        REPEAT_BUDGET.as_millis(),
        opts.jobs.max(1)
    )
}

fn time_metrics_item(shift_ms: f64, rows: &[SolveRow]) -> String {
    let run_max = rows
        .iter()
        .filter(|r| r.attempted())
        .filter_map(|r| r.wall_us)
        .fold(0.0, f64::max);
    format!(
        "time metrics: shifted geometric mean with shift {shift_ms} ms; failures counted at the \
         solver's time limit, or at the run's largest wall time ({} µs) for a solver without one",
        fmt_opt(run_max, 0)
    )
}

fn summary_section(doc: &mut Document, summaries: &[SolverSummary]) {
    doc.heading(2, "Summary");
    let mut t = Table::new([
        "solver",
        "attempted",
        "skipped",
        "success",
        "failures",
        "correct",
        "claimed optimal but infeasible",
        "gap > 1e-9",
        "gap < −1e-9",
        "max gap",
        "SGM time (µs)",
        "SGM ratio",
    ]);
    for s in summaries {
        t.row([
            cell_text(&s.solver),
            s.attempted.to_string(),
            s.skipped.to_string(),
            fmt_rate(s.solved, s.attempted),
            fmt_rate(s.attempted - s.solved, s.attempted),
            fmt_rate(s.correct, s.claimed_optimal),
            s.claimed_optimal_infeasible.to_string(),
            fmt_rate(s.gap_positive, s.gap.count),
            fmt_rate(s.gap_negative, s.gap.count),
            if s.gap.count > 0 {
                format!("{:.3e}", s.gap.max)
            } else {
                "–".into()
            },
            fmt_sig(s.sgm_us),
            fmt_opt(s.sgm_ratio, 2),
        ]);
    }
    doc.table(t);
}

fn wall_time_section(doc: &mut Document, summaries: &[SolverSummary], repeats: usize) {
    doc.heading(2, "Wall time and work per solve");
    doc.paragraph(format!(
        "Wall times (µs) of attempted pairs, each the median of the pair's timed solves (up to \
         {repeats} per pair), failed pairs included at the time they took to fail (the failed \
         column counts them; the shifted geometric mean above charges them the time limit); \
         deadline = control period dt. Median cold: the first solve by the fresh planner. Plan \
         changed on repeat: pairs whose warm repeats returned other controls or status than the \
         first solve, of the pairs repeated at least once."
    ));
    let mut t = Table::new([
        "solver",
        "min",
        "median",
        "p95",
        "p99",
        "max",
        "failed",
        "median cold (µs)",
        "deadline misses",
        "plan changed on repeat",
        "median nodes",
        "max nodes",
        "median evaluations",
    ]);
    for s in summaries {
        let d = &s.wall_us;
        let failed = s.status_counts.in_class(StatusClass::Failed) as usize;
        t.row([
            cell_text(&s.solver),
            fmt_sig(known(d, d.min)),
            fmt_sig(known(d, d.median)),
            fmt_sig(known(d, d.p95)),
            fmt_sig(known(d, d.p99)),
            fmt_sig(known(d, d.max)),
            fmt_rate(failed, s.attempted),
            fmt_sig(known(&s.cold_us, s.cold_us.median)),
            fmt_rate(s.deadline_misses, d.count),
            fmt_rate(s.unstable, s.repeated),
            fmt_opt(known(&s.nodes, s.nodes.median), 0),
            fmt_opt(known(&s.nodes, s.nodes.max), 0),
            fmt_opt(known(&s.evaluations, s.evaluations.median), 0),
        ]);
    }
    doc.table(t);
}

fn gap_section(doc: &mut Document, summaries: &[SolverSummary]) {
    doc.heading(2, "Optimality gap");
    doc.paragraph(format!(
        "`(J − J*)/|J*|` of feasible plans on instances with a stored optimum; at J*: the \
         share of attempted instances with a stored optimum whose plan is feasible with gap ≤ \
         {CORRECT_TOL:e} (the budget study's \"solved\")."
    ));
    let mut t = Table::new(["solver", "plans", "at J*", "mean", "median", "p95", "max"]);
    for s in summaries {
        let g = &s.gap;
        let e = |x: f64| {
            if g.count > 0 {
                format!("{x:.3e}")
            } else {
                "–".into()
            }
        };
        t.row([
            cell_text(&s.solver),
            g.count.to_string(),
            fmt_rate(s.at_optimum, s.with_optimum),
            e(g.mean),
            e(g.median),
            e(g.p95),
            e(g.max),
        ]);
    }
    doc.table(t);
}

fn horizon_section(doc: &mut Document, r: &ReportInput) {
    doc.heading(2, "By horizon");
    let mut t = Table::new([
        "solver",
        "K",
        "attempted",
        "success",
        "correct",
        "median wall (µs)",
        "median nodes",
    ]);
    for s in r.solvers {
        for k in r.by_k.keys() {
            let rs: Vec<&SolveRow> = r
                .rows
                .iter()
                .filter(|row| row.solver == s.name && row.horizon == *k && row.attempted())
                .collect();
            if rs.is_empty() {
                continue;
            }
            let walls: Vec<f64> = rs.iter().filter_map(|row| row.wall_us).collect();
            let nodes: Vec<f64> = rs
                .iter()
                .filter_map(|row| row.nodes.map(|n| n as f64))
                .collect();
            let claimed = rs.iter().filter(|row| row.correct.is_some()).count();
            let correct = rs.iter().filter(|row| row.correct == Some(true)).count();
            let solved = rs.iter().filter(|row| row.solved()).count();
            t.row([
                cell_text(&s.name),
                k.to_string(),
                rs.len().to_string(),
                fmt_rate(solved, rs.len()),
                fmt_rate(correct, claimed),
                fmt_sig(median(&walls)),
                fmt_opt(median(&nodes), 0),
            ]);
        }
    }
    doc.table(t);
}

/// Paired ratios against the first solver listed (only with two or more).
fn paired_section(doc: &mut Document, r: &ReportInput) {
    let [reference, others @ ..] = r.solvers else {
        return;
    };
    if others.is_empty() {
        return;
    }
    let name = md_code(&reference.name);
    doc.heading(2, format!("Paired ratios against {name}"));
    doc.paragraph(format!(
        "Per-instance ratio solver / {name} (failures at the limit for time; nodes where both \
         count nodes), median [95 % bootstrap interval]."
    ));
    let mut t = Table::new(["solver", "wall-time ratio", "node ratio"]);
    for s in others {
        let (time, nodes) = paired_ratios(r.rows, &s.name, &reference.name, r.summaries);
        t.row([cell_text(&s.name), fmt_ratio(&time), fmt_ratio(&nodes)]);
    }
    doc.table(t);
}

/// Verified status counts per solver, one column per status that occurred.
fn status_section(doc: &mut Document, summaries: &[SolverSummary]) {
    doc.heading(2, "Statuses");
    let mut all: Vec<VerifiedStatus> = summaries
        .iter()
        .flat_map(|s| s.status_counts.0.keys().copied())
        .collect();
    all.sort();
    all.dedup();
    let mut t = Table::new(std::iter::once("solver").chain(all.iter().map(|s| s.as_str())));
    for s in summaries {
        let counts = all.iter().map(|&k| s.status_counts.get(k).to_string());
        t.row(std::iter::once(cell_text(&s.solver)).chain(counts));
    }
    doc.table(t);
}

/// The performance profile (over the instances profiled, none when 0) and
/// the wall-time distribution ([`write_figures`] drew them).
fn figures_section(doc: &mut Document, figures: Figures) {
    doc.heading(2, "Figures");
    let profiled = figures.profiled;
    match figures.profile {
        Some(chart) if profiled > 0 => {
            doc.chart("performance profile", "performance_profile.svg", chart);
            doc.paragraph(format!(
                "Dolan–Moré profile over the {profiled} instances every solver attempted: ρ(τ) = \
                 share of instances solved within τ × the fastest solver's time; failures never \
                 count."
            ));
        }
        _ => {
            doc.paragraph("No instance was attempted by every solver: no performance profile.");
        }
    }
    doc.chart(
        "wall-time distribution",
        "time_distribution.svg",
        figures.distribution,
    );
}

/// The figures of a solve report: the instances profiled and the charts of
/// the plots [`write_figures`] drew.
struct Figures {
    profiled: usize,
    profile: Option<Chart>,
    distribution: Chart,
}

/// Draws `performance_profile.svg` (when some instance was attempted by
/// every solver that attempted any) and `time_distribution.svg`, and returns
/// their data as charts for the page (each point of the distribution named
/// by its instance).
fn write_figures(r: &ReportInput) -> Result<Figures, SolveError> {
    let profiled: Vec<&str> = r
        .summaries
        .iter()
        .filter(|s| s.attempted > 0)
        .map(|s| s.solver.as_str())
        .collect();
    let (series, count) = profile_ratios(r.rows, &profiled);
    let mut profile = None;
    if count > 0 {
        let title = format!("Performance profile (wall time, {count} instances)");
        crate::report::plots::performance_profile_svg(
            &r.opts.out.join("performance_profile.svg"),
            &title,
            &series,
        )?;
        profile = Some(Chart::profile(&title, &series));
    }
    let labelled: Vec<(String, Vec<crate::report::chart::Labelled>)> = r
        .summaries
        .iter()
        .filter(|s| s.attempted > 0)
        .map(|s| {
            let walls = r
                .rows
                .iter()
                .filter(|row| row.solver == s.solver && row.attempted())
                .filter_map(|row| Some((row.wall_us?, format!("instance {}", row.instance))));
            (s.solver.clone(), walls.collect())
        })
        .collect();
    let dist: Vec<(String, Vec<f64>)> = labelled
        .iter()
        .map(|(s, pts)| (s.clone(), pts.iter().map(|p| p.0).collect()))
        .collect();
    let (title, y_label) = ("Wall time per solve", "wall time (µs)");
    crate::report::plots::distribution_svg(
        &r.opts.out.join("time_distribution.svg"),
        title,
        y_label,
        &dist,
        true,
    )?;
    Ok(Figures {
        profiled: count,
        profile,
        distribution: Chart::distribution(title, y_label, &labelled, true),
    })
}

/// The short table `castaway solve` prints.
pub fn stdout_table(outcome: &SolveOutcome) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<18} {:>9} {:>8} {:>8} {:>10} {:>9} {:>11} {:>12}",
        "solver",
        "attempted",
        "success",
        "correct",
        "max gap",
        "SGM ratio",
        "median µs",
        "median nodes"
    );
    for m in &outcome.summaries {
        let pct = |a: usize, b: usize| {
            if b == 0 {
                "–".to_string()
            } else {
                format!("{:.1}%", 100.0 * a as f64 / b as f64)
            }
        };
        let _ = writeln!(
            s,
            "{:<18} {:>9} {:>8} {:>8} {:>10} {:>9} {:>11} {:>12}",
            m.solver,
            m.attempted,
            pct(m.solved, m.attempted),
            pct(m.correct, m.claimed_optimal),
            if m.gap.count == 0 {
                "–".into()
            } else if m.gap.max.abs() <= 1e-9 {
                // Rounding of the objective, not a gap: "0".
                "0".into()
            } else {
                format!("{:+.2}%", 100.0 * m.gap.max)
            },
            fmt_opt(m.sgm_ratio, 2),
            fmt_sig(known(&m.wall_us, m.wall_us.median)),
            fmt_opt(known(&m.nodes, m.nodes.median), 0)
        );
    }
    let _ = writeln!(
        s,
        "(attempted: instances the solver ran on; success: plans the evaluator accepted with status optimal or heuristic; \
         correct: optimality claims that reach the exhaustive optimum; max gap: largest relative gap (J − J*)/J* of a feasible plan \
         to the exhaustive optimum, 0 within 1e-9, negative when a plan beats the 3-level lattice; SGM ratio: shifted geometric \
         mean of the solve times over the fastest solver's, 1 = fastest, in which every failure (an attempted instance without success) counts at the solver's time limit \
         (at the run's largest wall time for a solver without one); medians over the attempted instances)"
    );
    s
}

/// `castaway solve`.
#[derive(Debug, clap::Args)]
pub struct SolveArgs {
    /// Folder of instance files (*.json).
    #[arg(long)]
    pub instances: PathBuf,
    /// Comma-separated solver names or TOML files.
    #[arg(long, value_delimiter = ',', required = true)]
    pub solvers: Vec<String>,
    /// Output folder.
    #[arg(long, default_value = "out/solve")]
    pub out: PathBuf,
    /// Worker threads over instances (each solve stays single-threaded).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Shift of the shifted geometric mean of times (ms).
    #[arg(long, default_value_t = 1.0)]
    pub shift_ms: f64,
    /// Recompute rows already present in the output's instances.csv.
    #[arg(long)]
    pub rerun: bool,
    /// Only the instances of this horizon K.
    #[arg(long)]
    pub horizon: Option<usize>,
    /// Timed solves per (instance, solver), 1..=1000: one cold solve by a fresh
    /// planner, then warm repeats with the same planner (at most 200 ms per
    /// pair); the reported wall time is their median.
    #[arg(long, default_value_t = DEFAULT_REPEATS)]
    pub repeats: usize,
    /// Folder of named solver configurations.
    #[arg(long, default_value = "solvers")]
    pub solvers_dir: PathBuf,
    /// The gap-versus-budget study instead of the timed solve: comma-separated
    /// work budgets (evaluations, `P%` of each backend's own unlimited work,
    /// or `unlimited`); writes budgets.csv, report.md, index.html, gap-k<K>.svg
    /// and solved-k<K>.svg
    /// (src/budget_study.rs).
    #[arg(long, value_delimiter = ',')]
    pub budgets: Option<Vec<String>>,
}

/// Runs `castaway solve --budgets` (see [`crate::budget_study`]).
fn budget_command(args: &SolveArgs, budgets: &[String]) -> Result<(), crate::error::Error> {
    use crate::budget_study::{run_study_in, write_study, StudyBudget};
    use crate::error::Error;
    let parsed = budgets
        .iter()
        .map(|b| StudyBudget::parse(b))
        .collect::<Result<Vec<_>, _>>()
        .map_err(Error::Input)?;
    if parsed.is_empty() {
        return Err(Error::Input(ScenarioError::invalid(
            "command line",
            "--budgets",
            "is empty",
        )));
    }
    crate::error::check_distinct("command line", "--budgets", &parsed)?;
    crate::experiment::resolve_jobs(Some(args.jobs))?;
    let mut instances = load_dir(&args.instances).map_err(Error::Input)?;
    if let Some(k) = args.horizon {
        instances.retain(|i| i.problem.horizon == k);
    }
    if instances.is_empty() {
        return Err(Error::Input(ScenarioError::invalid(
            &args.instances.display().to_string(),
            "--instances",
            "holds no instance files (*.json) of the requested horizon",
        )));
    }
    let mut solvers = Vec::new();
    for spec in &args.solvers {
        solvers.push(
            SolverConfig::resolve_option(spec, &args.solvers_dir, "--solvers")
                .map_err(Error::Input)?,
        );
    }
    let names: Vec<&str> = solvers.iter().map(|c| c.name.as_str()).collect();
    crate::error::check_distinct("command line", "--solvers", &names)?;
    // External planners log to <out>/logs; their children serve every solve.
    let env = crate::planners::PlannerEnv::new(Some(args.out.join("logs")));
    let rows = run_study_in(&instances, &solvers, &parsed, args.jobs, &env)
        .map_err(|m| Error::Runtime(anyhow::anyhow!(m)))?;
    drop(env);
    let command = format!(
        "castaway solve --instances {}{} --solvers {} --budgets {}",
        args.instances.display(),
        args.horizon
            .map(|k| format!(" --horizon {k}"))
            .unwrap_or_default(),
        args.solvers.join(","),
        budgets.join(",")
    );
    let cells =
        write_study(&args.out, &rows, &parsed, &command).map_err(|e| Error::Runtime(e.into()))?;
    for c in &cells {
        println!(
            "K={} {:<14} {:>10}  solved {:>3}/{:<3}  median gap {:.2e}  p95 gap {:.2e}",
            c.horizon, c.solver, c.budget, c.solved, c.instances, c.median_gap, c.p95_gap
        );
    }
    eprintln!("{} rows → {}", rows.len(), args.out.display());
    Ok(())
}

/// Runs `castaway solve` and prints the short table.
///
/// # Errors
/// Bad instances, solvers or arguments are [`crate::error::Error::Input`];
/// anything else [`crate::error::Error::Runtime`].
pub fn solve_command(args: &SolveArgs) -> Result<(), crate::error::Error> {
    use crate::error::Error;
    if let Some(budgets) = &args.budgets {
        return budget_command(args, budgets);
    }
    let opts = SolveOptions {
        instances: args.instances.clone(),
        solvers: args.solvers.clone(),
        solvers_dir: args.solvers_dir.clone(),
        out: args.out.clone(),
        jobs: crate::experiment::resolve_jobs(Some(args.jobs))?,
        shift_ms: args.shift_ms,
        rerun: args.rerun,
        horizon: args.horizon,
        repeats: args.repeats,
    };
    let outcome = match run(&opts) {
        Ok(o) => o,
        Err(SolveError::Input(e)) => return Err(Error::Input(e)),
        Err(e) => return Err(Error::Runtime(e.into())),
    };
    print!("{}", stdout_table(&outcome));
    eprintln!(
        "{} instances × {} solvers → {}",
        outcome.instances,
        outcome.summaries.len(),
        args.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shifted_geometric_mean_matches_hand_values() {
        // exp(mean(ln 2, ln 8)) − 1 = 4 − 1.
        assert!((shifted_geometric_mean(&[1.0, 7.0], 1.0) - 3.0).abs() < 1e-12);
        assert!((shifted_geometric_mean(&[5.0, 5.0, 5.0], 0.0) - 5.0).abs() < 1e-12);
        assert!(shifted_geometric_mean(&[], 1.0).is_nan());
    }

    #[test]
    fn median_time_is_the_middle_of_the_sorted_times() {
        assert_eq!(median_time(&[]), None);
        assert_eq!(median_time(&[7.0]), Some(7.0));
        // Unsorted, odd count: the cold outlier does not move the median.
        assert_eq!(median_time(&[20.0, 5.0, 6.0, 4.0, 5.5]), Some(5.5));
        // Even count: the mean of the two middle values.
        assert_eq!(median_time(&[9.0, 1.0, 3.0, 4.0]), Some(3.5));
        assert_eq!(median_time(&[2.0, 2.0, 2.0]), Some(2.0));
    }

    #[test]
    fn answers_are_compared_by_status_and_controls() {
        let plan = |u: f64, status| Plan {
            controls: vec![[u, 0.0, f64::NAN]; 2],
            status,
            objective: None,
            stats: Default::default(),
        };
        let a = plan(1.0, PlanStatus::Optimal);
        assert!(same_answer(Some(&a), Some(&plan(1.0, PlanStatus::Optimal))));
        assert!(!same_answer(
            Some(&a),
            Some(&plan(1.5, PlanStatus::Optimal))
        ));
        assert!(!same_answer(
            Some(&a),
            Some(&plan(1.0, PlanStatus::Heuristic))
        ));
        assert!(!same_answer(Some(&a), None));
        assert!(!same_answer(None, Some(&a)));
        assert!(same_answer(None, None));
    }

    #[test]
    fn utc_dates_are_civil() {
        assert_eq!(utc_from_unix(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc_from_unix(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc_from_unix(1_700_000_000), "2023-11-14T22:13:20Z");
    }

    #[test]
    fn cargo_lock_versions_are_found() {
        assert!(locked_version("clarabel").is_some());
        assert!(locked_version("good_lp").is_some());
        assert_eq!(locked_version("no-such-crate-here"), None);
    }

    #[test]
    fn bootstrap_interval_brackets_the_median() {
        let v: Vec<f64> = (1..=101).map(f64::from).collect();
        let r = bootstrap_median(&v).unwrap();
        assert_eq!(r.median, 51.0);
        assert!(
            r.lo < 51.0 && r.hi > 51.0 && r.lo > 35.0 && r.hi < 67.0,
            "{r:?}"
        );
        assert_eq!(bootstrap_median(&v), Some(r));
    }
}
