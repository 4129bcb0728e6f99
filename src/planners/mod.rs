//! Interchangeable planner backends behind one small trait.
//!
//! A backend receives a [`Problem`] and a [`Budget`] and returns a [`Plan`]: the
//! controls, a [`PlanStatus`] and one flat [`SolveStats`] record. Status is not
//! an error: a plan that hit its time limit is a result. `Err` is for a real
//! failure, which the harness turns into a recorded status and a fallback.
//! Whatever a backend optimised internally, the harness re-scores its plan with
//! the one evaluator of [`crate::problem`]. One solve prepares that
//! [`Evaluator`] once: the harness builds it, hands it to
//! [`Planner::plan_with`] and scores the plan by it ([`Planner::plan`] is the
//! convenience entry point that builds it itself).
//!
//! Named configurations live as TOML files in `solvers/` and deserialize into
//! [`SolverConfig`]; [`SolverConfig::build`] is the factory (a `match` on a
//! serde-tagged enum, never on strings).
//!
//! ## Adding a backend
//! 1. Write `src/planners/<name>.rs` with a settings struct
//!    (`#[serde(default, deny_unknown_fields)]`, `Default`, `validate`) and a type
//!    implementing [`Planner`].
//! 2. Add a variant to [`Backend`] and its arms in `Backend::validate` and
//!    [`SolverConfig::build`].
//! 3. Add `solvers/<name>.toml` and, for the built-in list, [`BUILTIN_SOLVERS`].
//! 4. If it is exact on the lattice, add it to the exact-backend loop in
//!    `tests/exact_backends.rs`.

use std::path::Path;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::model::uav::Control;
use crate::problem::{Evaluator, Problem};
use crate::scenario::{ScenarioError, Validator};

pub mod bnb;
pub mod bnb_continuous;
pub mod centroid;
pub mod chaos;
pub mod dense_lp;
pub mod exhaustive;
// Planners in another process, any language (protocol v1, docs/EXTERNAL-PLANNERS.md).
pub mod external;
pub mod greedy;
pub mod lattice;
pub mod mcts;
pub mod milp;

pub use external::PlannerEnv;

/// What a backend claims about its plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanStatus {
    /// Proven optimal over the backend's search space.
    Optimal,
    /// A heuristic plan, no optimality claim.
    Heuristic,
    /// The budget ran out; the best incumbent is returned.
    TimeLimit,
    /// The backend found no feasible plan (its controls are a best effort).
    Infeasible,
    /// The backend failed; the harness applies the fallback.
    Failed,
    /// The backend does not model this problem (e.g. `expected` visibility for
    /// a backend built on the `mean` visibility binaries); no plan, the
    /// harness applies the fallback. Never a silent wrong answer.
    Unsupported,
}

impl PlanStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            PlanStatus::Optimal => "optimal",
            PlanStatus::Heuristic => "heuristic",
            PlanStatus::TimeLimit => "time_limit",
            PlanStatus::Infeasible => "infeasible",
            PlanStatus::Failed => "failed",
            PlanStatus::Unsupported => "unsupported",
        }
    }
}

/// One flat record of solver work, ready to be a CSV row.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SolveStats {
    /// Search nodes (lattice prefixes, B&B nodes, MIP nodes) evaluated.
    pub nodes: u64,
    /// Calls of the covariance step or of a subproblem solver.
    pub evaluations: u64,
    /// The objective the backend optimised internally, if not the true J.
    pub surrogate_objective: Option<f64>,
    /// A proven lower bound on the optimum, if the backend has one.
    pub bound: Option<f64>,
    /// Time the backend spent waiting for a shared resource rather than
    /// working (the process-wide CBC lock): not solve time, so the verified
    /// solve ([`crate::verdict`]) takes it off the wall time.
    #[serde(skip)]
    pub wait: Duration,
    /// What the backend says about a plan it returned despite a fault (an
    /// external planner stopped at its time limit: its best evaluated plan
    /// flies). It goes to the row's `error`.
    #[serde(skip)]
    pub note: Option<String>,
    /// External planners only ([`external`]): the child process's own CPU
    /// time over the solve (µs), where the OS reports it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub child_cpu_us: Option<f64>,
    /// External planners only: the protocol's estimated share of the wall
    /// time (µs), from the run's null round trips ([`external::Overhead`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pipe_us: Option<f64>,
}

/// A backend's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub controls: Vec<Control>,
    pub status: PlanStatus,
    /// The backend's own value of the true objective, if it computed one.
    pub objective: Option<f64>,
    pub stats: SolveStats,
}

impl Plan {
    /// The answer of a backend that does not model `problem` ([`PlanStatus::Unsupported`]).
    pub fn unsupported(problem: &Problem) -> Plan {
        Plan {
            controls: vec![[0.0; 3]; problem.horizon],
            status: PlanStatus::Unsupported,
            objective: None,
            stats: SolveStats::default(),
        }
    }
}

/// A real failure of a backend.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("invalid problem: {0}")]
    Problem(#[from] crate::problem::ProblemError),
    #[error("backend `{backend}` failed: {reason}")]
    Backend {
        backend: &'static str,
        reason: String,
    },
    #[error("backend `{0}` is not compiled in (enable cargo feature `{1}`)")]
    NotCompiled(&'static str, &'static str),
}

/// Budget of one solve: a wall-clock deadline and a deterministic work limit.
///
/// The work limit counts evaluations as [`SolveStats::evaluations`] does (for
/// the lattice backends: the evaluator's covariance steps, one per
/// [`crate::problem::Evaluator::step_covs`] or per child a tree search scores
/// with its operations), so a plan cut by it is the same plan on every machine
/// and thread count. A backend checks it between evaluations and stops once
/// its count reaches the limit (the step in progress may add one or two), then
/// returns its best incumbent with [`PlanStatus::TimeLimit`].
#[derive(Debug, Clone, Copy)]
pub struct Budget {
    pub deadline: Option<Instant>,
    /// Evaluations allowed; `u64::MAX` when unlimited (one compare per check).
    pub max_evaluations: u64,
}

impl Budget {
    pub fn unlimited() -> Budget {
        Budget {
            deadline: None,
            max_evaluations: u64::MAX,
        }
    }
    pub fn from_limit(limit: Option<Duration>) -> Budget {
        Budget {
            deadline: limit.map(|d| Instant::now() + d),
            max_evaluations: u64::MAX,
        }
    }
    /// The budget of one solve under `cfg`: its time limit, from now, and its
    /// `max_evaluations`.
    pub fn for_solver(cfg: &SolverConfig) -> Budget {
        Budget::from_limit(cfg.time_limit()).with_max_evaluations(cfg.work_limit())
    }
    /// The same budget with a work limit (`None`: unlimited).
    pub fn with_max_evaluations(mut self, max_evaluations: Option<u64>) -> Budget {
        self.max_evaluations = max_evaluations.unwrap_or(u64::MAX);
        self
    }
    #[inline]
    pub fn expired(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() >= d)
    }
    /// Whether `evaluations` have used up the work limit.
    #[inline]
    pub fn spent(&self, evaluations: u64) -> bool {
        evaluations >= self.max_evaluations
    }
    /// Whether a work limit is set.
    #[inline]
    pub fn limits_work(&self) -> bool {
        self.max_evaluations != u64::MAX
    }
}

/// The limits of one solve, from which its [`Budget`] starts when the
/// planner is called ([`Limits::start`]): a solver's `time_limit_ms` and
/// `max_evaluations`, capped by a scenario's per-step work budget.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Limits {
    pub time: Option<Duration>,
    pub evaluations: Option<u64>,
}

impl Limits {
    /// No limit.
    pub fn unlimited() -> Limits {
        Limits::default()
    }
    /// The limits of a solver configuration.
    pub fn of(cfg: &SolverConfig) -> Limits {
        Limits {
            time: cfg.time_limit(),
            evaluations: cfg.work_limit(),
        }
    }
    /// The same limits with the work limit lowered to `evaluations`, if that is smaller.
    pub fn capped_at(mut self, evaluations: Option<u64>) -> Limits {
        self.evaluations = match (self.evaluations, evaluations) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        self
    }
    /// The same limits with exactly this work limit (`None`: unlimited).
    pub fn with_evaluations(mut self, evaluations: Option<u64>) -> Limits {
        self.evaluations = evaluations;
        self
    }
    /// The budget of a solve starting now.
    pub fn start(&self) -> Budget {
        Budget::from_limit(self.time).with_max_evaluations(self.evaluations)
    }
}

/// A planner backend.
pub trait Planner: Send {
    fn name(&self) -> &str;
    /// Plans for `problem` within `budget`: a convenience entry point that
    /// prepares the problem's [`Evaluator`] and calls [`Planner::plan_with`]
    /// (the built-in backends).
    ///
    /// # Errors
    /// [`PlanError`] on a real failure (not on a time limit or infeasibility).
    fn plan(&mut self, problem: &Problem, budget: &Budget) -> Result<Plan, PlanError>;
    /// Plans for `ev.problem` within `budget` with an evaluator the caller has
    /// already prepared, so that one solve builds it once: the harness scores
    /// the plan with the same evaluator. The default calls [`Planner::plan`]
    /// (a backend that prepares its own); every built-in backend overrides it.
    ///
    /// # Errors
    /// As [`Planner::plan`].
    fn plan_with(&mut self, ev: &Evaluator<'_>, budget: &Budget) -> Result<Plan, PlanError> {
        self.plan(ev.problem, budget)
    }
    /// Seeds the planner's random draws from the scenario's `planner` stream
    /// ([`crate::rng::Stream::Planner`]); deterministic backends ignore it.
    /// A backend that draws derives each solve's generator from this seed and
    /// the problem's step and agent, so plans do not depend on solve order.
    fn set_seed(&mut self, _seed: u64) {}
}

/// Settings of every backend, tagged by the table name under `[backend]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Backend {
    Exhaustive(lattice::LatticeSettings),
    Greedy(lattice::LatticeSettings),
    Centroid(centroid::CentroidSettings),
    Bnb(bnb::BnbSettings),
    BnbContinuous(bnb_continuous::ContinuousBnbSettings),
    Milp(milp::MilpSettings),
    Mcts(mcts::MctsSettings),
    Chaos(chaos::ChaosSettings),
    /// A planner in another process (`[backend.external]`).
    External(external::ExternalSettings),
}

impl Backend {
    pub fn kind(&self) -> &'static str {
        match self {
            Backend::Exhaustive(_) => "exhaustive",
            Backend::Greedy(_) => "greedy",
            Backend::Centroid(_) => "centroid",
            Backend::Bnb(_) => "bnb",
            Backend::BnbContinuous(_) => "bnb-continuous",
            Backend::Milp(_) => "milp",
            Backend::Mcts(_) => "mcts",
            Backend::Chaos(_) => "chaos",
            Backend::External(_) => "external",
        }
    }

    fn validate(&self, v: &Validator) -> Result<(), ScenarioError> {
        match self {
            Backend::Exhaustive(s) => s.validate(v, "backend.exhaustive"),
            Backend::Greedy(s) => s.validate(v, "backend.greedy"),
            Backend::Centroid(s) => s.validate(v, "backend.centroid"),
            Backend::Bnb(s) => s.validate(v, "backend.bnb"),
            Backend::BnbContinuous(s) => s.validate(v, "backend.bnb-continuous"),
            Backend::Milp(s) => s.validate(v, "backend.milp"),
            Backend::Mcts(s) => s.validate(v, "backend.mcts"),
            Backend::Chaos(s) => s.validate(v, "backend.chaos"),
            Backend::External(s) => s.validate(v, "backend.external"),
        }
    }
}

/// A named solver configuration (one file in `solvers/`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    /// The name used in tables and on the command line.
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Overrides the scenario's `planning.horizon` when set.
    #[serde(default)]
    pub horizon: Option<i64>,
    /// Wall-time budget per solve (ms); none = unlimited.
    #[serde(default)]
    pub time_limit_ms: Option<f64>,
    /// Deterministic work budget per solve, in evaluations ([`Budget`]); none =
    /// unlimited. Written only when set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_evaluations: Option<i64>,
    pub backend: Backend,
}

/// The largest `max_evaluations` a solver file may set (defined with the
/// scenario limits, which `planning.max_evaluations` shares).
pub use crate::scenario::MAX_EVALUATIONS_LIMIT;

/// The solver configurations shipped with castaway, by name.
pub const BUILTIN_SOLVERS: &[(&str, &str)] = &[
    ("exhaustive", include_str!("../../solvers/exhaustive.toml")),
    ("greedy", include_str!("../../solvers/greedy.toml")),
    ("centroid", include_str!("../../solvers/centroid.toml")),
    ("bnb", include_str!("../../solvers/bnb.toml")),
    ("bnb-k5", include_str!("../../solvers/bnb-k5.toml")),
    ("bnb-5", include_str!("../../solvers/bnb-5.toml")),
    (
        "bnb-continuous",
        include_str!("../../solvers/bnb-continuous.toml"),
    ),
    (
        "bnb-continuous-loop",
        include_str!("../../solvers/bnb-continuous-loop.toml"),
    ),
    (
        "milp-microlp",
        include_str!("../../solvers/milp-microlp.toml"),
    ),
    ("milp-cbc", include_str!("../../solvers/milp-cbc.toml")),
    ("milp-highs", include_str!("../../solvers/milp-highs.toml")),
    ("mcts", include_str!("../../solvers/mcts.toml")),
    ("chaos", include_str!("../../solvers/chaos.toml")),
];

/// A parse message without the fields castaway computes itself (serde lists
/// every field it would accept; `fingerprint_hash` is read back from
/// manifests but never written by hand).
fn without_computed_fields(message: &str) -> String {
    message
        .replace(", `fingerprint_hash`", "")
        .replace("`fingerprint_hash`, ", "")
}

impl SolverConfig {
    /// Parses and validates a solver configuration.
    ///
    /// # Errors
    /// Parse errors and out-of-range values, naming `file` and the field.
    pub fn from_toml_str(text: &str, file: &str) -> Result<SolverConfig, ScenarioError> {
        let cfg: SolverConfig = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            file: file.to_string(),
            message: without_computed_fields(e.to_string().trim_end()),
        })?;
        cfg.validate(file)?;
        if let Backend::External(e) = &cfg.backend {
            if e.fingerprint_hash.is_some() {
                return Err(ScenarioError::invalid(
                    file,
                    "backend.external.fingerprint_hash",
                    "is computed by castaway from `fingerprint` when the file is read: remove it",
                ));
            }
        }
        Ok(cfg)
    }

    /// [`SolverConfig::from_toml_str`] of the file at `path`: an external
    /// planner's relative paths resolve against its folder, and its
    /// `fingerprint` files are hashed ([`external::ExternalSettings::attach_folder`]).
    ///
    /// # Errors
    /// As [`SolverConfig::from_toml_str`]; an unreadable file or fingerprint file.
    pub fn from_file(path: &Path) -> Result<SolverConfig, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            file: file.clone(),
            source,
        })?;
        let mut cfg = SolverConfig::from_toml_str(&text, &file)?;
        if let Backend::External(e) = &mut cfg.backend {
            let folder = match path.parent() {
                Some(p) if !p.as_os_str().is_empty() => p,
                _ => Path::new("."),
            };
            e.attach_folder(folder, &file)?;
        }
        Ok(cfg)
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the field.
    pub fn validate(&self, file: &str) -> Result<(), ScenarioError> {
        let v = Validator { file };
        if self.name.is_empty() {
            return Err(v.err("name", "must not be empty"));
        }
        v.label("name", &self.name, crate::scenario::MAX_NAME_CHARS)?;
        v.label(
            "description",
            &self.description,
            crate::scenario::MAX_DESCRIPTION_CHARS,
        )?;
        if let Some(h) = self.horizon {
            v.count("horizon", h, 1, crate::scenario::MAX_HORIZON)?;
        }
        if let Some(t) = self.time_limit_ms {
            v.range_open_closed("time_limit_ms", t, 0.0, 3.6e6)?;
        }
        if let Some(m) = self.max_evaluations {
            if !(1..=MAX_EVALUATIONS_LIMIT).contains(&m) {
                return Err(v.err(
                    "max_evaluations",
                    format!("{m} is outside 1..={MAX_EVALUATIONS_LIMIT}"),
                ));
            }
        }
        self.backend.validate(&v)
    }

    /// Whether this build has the backend: a solver whose cargo feature is off
    /// is refused before any work, naming the feature.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] for `backend.milp.solver` and
    /// `backend.bnb-continuous.kkt`.
    pub fn check_compiled(&self, file: &str) -> Result<(), ScenarioError> {
        if let Backend::BnbContinuous(b) = &self.backend {
            if !b.kkt.is_compiled() {
                return Err(ScenarioError::invalid(
                    file,
                    "backend.bnb-continuous.kkt",
                    format!(
                        "`{}` is not compiled into this build: rebuild with `cargo build --release --features {}`",
                        b.kkt.as_str(),
                        b.kkt.feature().unwrap_or("")
                    ),
                ));
            }
        }
        if matches!(self.backend, Backend::External(_)) && !cfg!(unix) {
            return Err(ScenarioError::invalid(
                file,
                "backend.external",
                "external planners need a Unix system (pipes, process groups)",
            ));
        }
        if let Backend::Milp(m) = &self.backend {
            if !m.solver.is_compiled() {
                return Err(ScenarioError::invalid(
                    file,
                    "backend.milp.solver",
                    format!(
                        "`{}` is not compiled into this build: rebuild with `cargo build --release --features {}`",
                        m.solver.backend_name(),
                        m.solver.feature().unwrap_or("")
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Resolves `--solver NAME|FILE`: an existing file path, else
    /// `<solvers_dir>/NAME.toml`, else the built-in configuration of that name.
    /// A backend that is not compiled in is refused ([`SolverConfig::check_compiled`]).
    ///
    /// # Errors
    /// Unknown name, unreadable or invalid file, backend not compiled in.
    pub fn resolve(spec: &str, solvers_dir: &Path) -> Result<SolverConfig, ScenarioError> {
        SolverConfig::resolve_option(spec, solvers_dir, "--solver")
    }

    /// [`SolverConfig::resolve`] for a solver given to the command-line
    /// option `option` (`--solvers`, `--prove-with`, …), which an unknown
    /// name's error names.
    ///
    /// # Errors
    /// As [`SolverConfig::resolve`].
    pub fn resolve_option(
        spec: &str,
        solvers_dir: &Path,
        option: &str,
    ) -> Result<SolverConfig, ScenarioError> {
        let cfg = SolverConfig::resolve_any_option(spec, solvers_dir, option)?;
        cfg.check_compiled(spec)?;
        Ok(cfg)
    }

    /// [`SolverConfig::resolve`] without the compiled-in check.
    ///
    /// # Errors
    /// Unknown name, unreadable or invalid file.
    pub fn resolve_any(spec: &str, solvers_dir: &Path) -> Result<SolverConfig, ScenarioError> {
        SolverConfig::resolve_any_option(spec, solvers_dir, "--solver")
    }

    fn resolve_any_option(
        spec: &str,
        solvers_dir: &Path,
        option: &str,
    ) -> Result<SolverConfig, ScenarioError> {
        let as_path = Path::new(spec);
        let candidates = [
            as_path.to_path_buf(),
            solvers_dir.join(format!("{spec}.toml")),
        ];
        for path in candidates.iter() {
            if path.is_file() {
                return SolverConfig::from_file(path);
            }
        }
        if let Some((name, text)) = BUILTIN_SOLVERS.iter().find(|(n, _)| *n == spec) {
            return SolverConfig::from_toml_str(text, &format!("built-in solver `{name}`"));
        }
        let known: Vec<&str> = BUILTIN_SOLVERS.iter().map(|(n, _)| *n).collect();
        Err(ScenarioError::invalid(
            spec,
            option,
            format!(
                "no file `{spec}`, no `{}`, and no built-in solver of that name (built-in: {})",
                solvers_dir.join(format!("{spec}.toml")).display(),
                known.join(", ")
            ),
        ))
    }

    /// Whether this is an external planner whose solver file's folder is not
    /// known (a configuration read back from a manifest): it cannot start.
    pub fn needs_folder(&self) -> bool {
        matches!(&self.backend, Backend::External(e) if e.folder.0.is_none())
    }

    /// The validated `max_evaluations` (a value outside `1..=MAX_EVALUATIONS_LIMIT`
    /// never passes [`SolverConfig::validate`]; here it would mean unlimited).
    pub fn work_limit(&self) -> Option<u64> {
        self.max_evaluations.and_then(|m| u64::try_from(m).ok())
    }

    pub fn time_limit(&self) -> Option<Duration> {
        self.time_limit_ms
            .map(|ms| Duration::from_secs_f64(ms / 1000.0))
    }

    /// The horizon to plan with under a scenario horizon.
    pub fn horizon_for(&self, scenario_horizon: usize) -> usize {
        self.horizon.map(|h| h as usize).unwrap_or(scenario_horizon)
    }

    /// Builds the planner in a fresh [`PlannerEnv`] (an external planner
    /// then gets a child of its own, its stderr discarded): see
    /// [`SolverConfig::build_in`].
    ///
    /// # Errors
    /// [`PlanError::NotCompiled`] for a backend whose cargo feature is off.
    pub fn build(&self) -> Result<Box<dyn Planner>, PlanError> {
        self.build_in(&PlannerEnv::default())
    }

    /// Builds the planner within a run's [`PlannerEnv`] (the log folder and
    /// the process pools of external planners; the built-in backends ignore it).
    ///
    /// # Errors
    /// [`PlanError::NotCompiled`] for a backend whose cargo feature is off.
    pub fn build_in(&self, env: &PlannerEnv) -> Result<Box<dyn Planner>, PlanError> {
        Ok(match &self.backend {
            Backend::Exhaustive(s) => Box::new(exhaustive::Exhaustive::new(s.clone())),
            Backend::Greedy(s) => Box::new(greedy::Greedy::new(s.clone())),
            Backend::Centroid(s) => Box::new(centroid::Centroid::new(s.clone())),
            Backend::Bnb(s) => Box::new(bnb::BranchAndBound::new(s.clone())),
            Backend::BnbContinuous(s) => Box::new(bnb_continuous::ContinuousBnb::new(s.clone())?),
            Backend::Milp(s) => milp::build(s)?,
            Backend::Mcts(s) => Box::new(mcts::Mcts::new(s.clone())),
            Backend::Chaos(s) => Box::new(chaos::Chaos::new(s.clone())),
            Backend::External(s) => Box::new(external::External::new(&self.name, s, env)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_solvers_parse_and_build() {
        for (name, text) in BUILTIN_SOLVERS {
            let cfg = SolverConfig::from_toml_str(text, name).unwrap();
            assert_eq!(&cfg.name, name);
            match cfg.build() {
                Ok(_) | Err(PlanError::NotCompiled(..)) => {}
                Err(e) => panic!("{name}: {e}"),
            }
        }
    }

    #[test]
    fn an_unknown_external_field_lists_only_the_fields_one_may_write() {
        let text =
            "name = \"x\"\n[backend.external]\ncommand = [\"p\"]\nfingerprint = []\ncomand = 1\n";
        let message = SolverConfig::from_toml_str(text, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(message.contains("unknown field `comand`"), "{message}");
        assert!(message.contains("`trace`"), "{message}");
        assert!(!message.contains("fingerprint_hash"), "{message}");
    }
}
