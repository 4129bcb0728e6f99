//! `external`: a planner in another process, in any language, speaking
//! protocol v1 (one JSON object per line on its stdin and stdout;
//! `docs/EXTERNAL-PLANNERS.md`, schemas in `docs/schema/`).
//!
//! The harness treats it like every built-in backend (MODEL.md §7): the
//! planner receives exactly the `problem` object of a frozen instance, may
//! ask castaway's one [`Evaluator`] for the true objective J (paper eq. 7)
//! and the feasibility of candidate controls (`evaluate` callbacks, each
//! costing the K covariance steps the evaluator runs, the unit of
//! `max_evaluations` for every backend), and answers a `plan`, which the
//! harness re-scores with the same evaluator like any other plan.
//!
//! **Processes.** One child per planner instance (an agent of a mission, a
//! worker of `castaway solve`), kept alive across solves: instances are
//! checked out of a pool of the run ([`PlannerEnv`]), so a child serves the
//! next mission or instance once its planner is dropped and a run starts at
//! most as many children as planners exist at once. A planner must answer
//! from the `solve` message alone (state carried between solves must not
//! change a plan), so rows do not depend on which child served them. The
//! child's stderr goes to `<log folder>/<solver>-<n>.log`.
//!
//! **Faults are results.** A child that fails to start, exits, hangs past the
//! time limit (plus `grace_ms`), writes a line that is not a protocol message
//! or is longer than 16 MiB, or answers another id gets that solve `failed`
//! (or `time_limit` with the best feasible plan it evaluated, when it hung
//! after evaluating one) with the reason in the row, is killed with its
//! process group, and is restarted for the next solve, at most `max_restarts`
//! times; after that, and at once for a missing program or a protocol version
//! mismatch, the rest of its solves are `failed` without a restart. A
//! well-formed plan with the wrong number of controls or an unknown status is
//! `failed` too, but the child stays. Text of the child reaches a row only
//! quoted and escaped ([`protocol::quote`]).
//!
//! **Time.** The row's wall time is the harness's; `child_cpu_us` is the
//! child's own CPU time over the solve (Linux `/proc`, else empty); and
//! `pipe_us` the protocol's share of the wall time, estimated from null round
//! trips measured once per run at the first start (a `ping` carrying a
//! reference K = 5 problem, and an empty `ping`, the cost of one callback):
//! one problem round trip plus one empty round trip per callback.

mod pool;
pub mod protocol;

#[cfg(unix)]
pub mod process;
#[cfg(not(unix))]
pub mod process {
    //! External planners need a Unix system (pipes, process groups, `poll`).
    #[derive(Debug, Clone, PartialEq)]
    pub struct SpawnSpec {
        pub program: std::path::PathBuf,
        pub args: Vec<String>,
        pub cwd: Option<std::path::PathBuf>,
        pub env: Vec<(String, String)>,
        pub log: Option<std::path::PathBuf>,
    }
}

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Budget, Plan, PlanError, Planner};
use crate::problem::{Evaluator, Problem};
use crate::scenario::{ScenarioError, Validator};

pub use pool::{Overhead, PlannerEnv};

/// The folder a solver file was read from (absolute), where its relative
/// paths resolve. Known only in memory: never serialised (no machine path
/// reaches an output) and never compared (a configuration read back from a
/// manifest has none, and is the same configuration).
#[derive(Debug, Clone, Default)]
pub struct SolverFolder(pub Option<PathBuf>);

impl PartialEq for SolverFolder {
    fn eq(&self, _: &SolverFolder) -> bool {
        true
    }
}

/// `[backend.external]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalSettings {
    /// The program and its arguments. A program holding a `/` is a path
    /// relative to the solver file's folder (or absolute), a bare name is
    /// looked up on `PATH`; the child runs in the solver file's folder, so
    /// relative arguments resolve there too.
    pub command: Vec<String>,
    /// Environment variables set for the child (on top of castaway's).
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    /// Longest wait for the child's `hello` after it starts (ms).
    #[serde(default = "default_startup_timeout_ms")]
    pub startup_timeout_ms: i64,
    /// Restarts after a fault; once spent, the remaining solves are `failed`.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: i64,
    /// Files or folders of the planner's own code (relative to the solver
    /// file's folder), hashed into [`ExternalSettings::fingerprint_hash`] so
    /// that resume and merge refuse rows of another version of the planner.
    pub fingerprint: Vec<String>,
    /// How long after the time limit the harness still waits for a plan, and
    /// how long a child may take to exit after `shutdown` (ms).
    #[serde(default = "default_grace_ms")]
    pub grace_ms: i64,
    /// Longest wait for a plan when the solve has no time limit (ms).
    #[serde(default = "default_solve_timeout_ms")]
    pub solve_timeout_ms: i64,
    /// Writes every message of the conversation to the log (`castaway: > …`
    /// sent, `castaway: < …` received): for writing a planner, slow.
    #[serde(default)]
    pub trace: bool,
    /// The hash of the `fingerprint` files, computed when the solver file is
    /// read (written to manifests and settings keys; never set by hand).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fingerprint_hash: Option<String>,
    #[serde(skip)]
    pub folder: SolverFolder,
}

fn default_startup_timeout_ms() -> i64 {
    20_000
}
fn default_max_restarts() -> i64 {
    3
}
fn default_grace_ms() -> i64 {
    200
}
fn default_solve_timeout_ms() -> i64 {
    600_000
}

/// The most restarts a solver file may allow.
pub const MAX_RESTARTS_LIMIT: i64 = 1_000_000;

impl ExternalSettings {
    /// Checks every value that does not need the file system.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the field.
    pub fn validate(&self, v: &Validator, table: &str) -> Result<(), ScenarioError> {
        let field = |f: &str| format!("{table}.{f}");
        match self.command.first() {
            None => return Err(v.err(&field("command"), "must name a program")),
            Some(p) if p.is_empty() => {
                return Err(v.err(&field("command"), "the program must not be empty"))
            }
            _ => {}
        }
        if self.command.iter().any(|a| a.contains('\0')) {
            return Err(v.err(&field("command"), "must not hold a NUL character"));
        }
        for (k, val) in &self.env {
            if k.is_empty() || k.contains('=') || k.contains('\0') || val.contains('\0') {
                return Err(v.err(
                    &field("env"),
                    format!(
                        "{} is not a valid variable (a name without `=` or NUL, a value without NUL)",
                        protocol::quote(k)
                    ),
                ));
            }
        }
        v.count(
            &field("startup_timeout_ms"),
            self.startup_timeout_ms,
            1,
            3_600_000,
        )?;
        v.count(
            &field("max_restarts"),
            self.max_restarts,
            0,
            MAX_RESTARTS_LIMIT,
        )?;
        v.count(&field("grace_ms"), self.grace_ms, 0, 600_000)?;
        v.count(
            &field("solve_timeout_ms"),
            self.solve_timeout_ms,
            1,
            86_400_000,
        )?;
        if self.fingerprint.iter().any(|f| f.is_empty()) {
            return Err(v.err(&field("fingerprint"), "holds an empty path"));
        }
        Ok(())
    }

    /// Records the folder of the solver file and hashes the `fingerprint`
    /// files.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming `fingerprint` for a file that cannot be read.
    pub fn attach_folder(&mut self, folder: &Path, file: &str) -> Result<(), ScenarioError> {
        let abs = std::fs::canonicalize(folder).unwrap_or_else(|_| folder.to_path_buf());
        let hash = crate::fingerprint::hash_paths(&abs, &self.fingerprint)
            .map_err(|e| ScenarioError::invalid(file, "backend.external.fingerprint", e))?;
        self.fingerprint_hash = Some(hash);
        self.folder = SolverFolder(Some(abs));
        Ok(())
    }

    /// What starts the child (the log file is set per child by the pool).
    pub fn spawn_spec(&self) -> process::SpawnSpec {
        let folder = self.folder.0.clone();
        let program = self.command.first().cloned().unwrap_or_default();
        let program = PathBuf::from(program);
        let program = match &folder {
            Some(f) if program.components().count() > 1 && program.is_relative() => f.join(program),
            _ => program,
        };
        process::SpawnSpec {
            program,
            args: self.command.iter().skip(1).cloned().collect(),
            cwd: folder,
            env: self
                .env
                .iter()
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
            log: None,
        }
    }
}

/// A planner in another process (see the module docs).
pub struct External {
    name: String,
    checkout: pool::Checkout,
    seed: u64,
}

impl External {
    /// A planner of solver `name`, its child checked out of `env`'s pool
    /// (started now if none is idle; a failed start is reported by the first
    /// solve, never here).
    pub fn new(name: &str, settings: &ExternalSettings, env: &PlannerEnv) -> External {
        External {
            name: name.to_string(),
            checkout: env.checkout(name, settings),
            seed: 0,
        }
    }

    /// The seed of one solve: the planner's seed mixed with the problem's
    /// step and agent (as `mcts` does), so plans do not depend on solve order.
    fn solve_seed(&self, problem: &Problem) -> u64 {
        use crate::rng::splitmix64;
        splitmix64(self.seed ^ splitmix64(((problem.step as u64) << 20) ^ problem.agent as u64))
    }
}

impl Planner for External {
    fn name(&self) -> &str {
        &self.name
    }

    fn plan(&mut self, problem: &Problem, budget: &Budget) -> Result<Plan, PlanError> {
        self.plan_with(&Evaluator::new(problem)?, budget)
    }

    fn plan_with(&mut self, ev: &Evaluator<'_>, budget: &Budget) -> Result<Plan, PlanError> {
        let seed = self.solve_seed(ev.problem);
        self.checkout
            .solve(ev, budget, seed)
            .map_err(|reason| PlanError::Backend {
                backend: "external",
                reason,
            })
    }

    fn set_seed(&mut self, seed: u64) {
        self.seed = seed;
    }
}
