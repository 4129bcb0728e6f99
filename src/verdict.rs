//! One verified solve: a backend's claim checked by the evaluator (MODEL.md
//! §7: "every backend's plan is scored by that evaluator").
//!
//! Every plan that castaway scores — a closed-loop step ([`crate::sim`]), a
//! frozen instance ([`crate::solve`]), a work-budget study
//! ([`crate::budget_study`]) or the proof of a stored optimum
//! ([`crate::instances`]) — goes through [`verified_solve`]: prepare the
//! problem's one [`Evaluator`], start the budget, call the planner inside a
//! panic boundary, re-score its controls with the evaluator, and map the
//! backend's claim and the evaluator's verdict to one [`VerifiedStatus`]:
//!
//! | claim        | evaluator accepts | verified status              |
//! |--------------|-------------------|------------------------------|
//! | any `s`      | yes               | `s` (`optimal`, `heuristic`, …) |
//! | `optimal`    | no                | `claimed_optimal_infeasible` |
//! | `heuristic`  | no                | `heuristic_infeasible`       |
//! | `time_limit` | no                | `time_limit_infeasible`      |
//! | `infeasible` | no                | `infeasible`                 |
//! | `failed`     | no                | `failed`                     |
//! | `unsupported`| (not evaluated)   | `unsupported`                |
//!
//! A backend that returns `Err`, panics, or cannot be built is `failed` with
//! its message (`not_compiled` when its cargo feature is off). The statuses
//! are one enum in memory and one spelling on disk ([`VerifiedStatus::as_str`]);
//! [`StatusCounts`] is the `status:count;…` cell of `runs.csv`, read back by
//! its type. The clock runs around the evaluator's preparation and the
//! planner's call only, less any time the backend reports waiting for a shared
//! resource ([`SolveStats::wait`], e.g. the process-wide CBC lock).

use std::collections::BTreeMap;
use std::fmt;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::str::FromStr;
use std::time::{Duration, Instant};

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::clock::CpuStopwatch;
use crate::model::uav::{Control, UavState};
use crate::planners::{
    Limits, Plan, PlanError, PlanStatus, Planner, PlannerEnv, SolveStats, SolverConfig,
};
use crate::problem::{Evaluation, Evaluator, Problem};

/// The verified status of one solve (see the module docs). The on-disk
/// spelling is [`VerifiedStatus::as_str`]; statuses order by it, so maps of
/// statuses list them alphabetically, as the files always have.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VerifiedStatus {
    /// Proven optimal over the backend's search space; the evaluator accepts the plan.
    Optimal,
    /// A heuristic plan the evaluator accepts.
    Heuristic,
    /// The budget ran out; the evaluator accepts the incumbent.
    TimeLimit,
    /// The backend found no feasible plan.
    Infeasible,
    /// The backend failed (an error, a panic, a planner that cannot be built,
    /// a problem the evaluator refuses).
    Failed,
    /// The backend does not model the problem; no plan (not an attempt).
    Unsupported,
    /// The backend claimed optimality for a plan the evaluator rejects.
    ClaimedOptimalInfeasible,
    /// A heuristic plan the evaluator rejects.
    HeuristicInfeasible,
    /// A time-limited incumbent the evaluator rejects.
    TimeLimitInfeasible,
    /// (`castaway solve`) the solver's `horizon` differs from the instance's; not an attempt.
    HorizonMismatch,
    /// The backend's cargo feature is off in this build; not an attempt.
    NotCompiled,
}

/// What a verified status counts as in a report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum StatusClass {
    /// `optimal` or `heuristic`: a plan the backend stands behind and the evaluator accepts.
    Solved,
    /// `time_limit`: the budget cut the search; its incumbent was accepted.
    TimeLimit,
    /// Every other attempted solve: no accepted plan from the backend.
    Failed,
    /// `unsupported`, `horizon_mismatch`, `not_compiled`: the backend did not try.
    NotAttempted,
}

impl VerifiedStatus {
    /// Every status, in on-disk (alphabetical) order.
    pub const ALL: [VerifiedStatus; 11] = [
        VerifiedStatus::ClaimedOptimalInfeasible,
        VerifiedStatus::Failed,
        VerifiedStatus::Heuristic,
        VerifiedStatus::HeuristicInfeasible,
        VerifiedStatus::HorizonMismatch,
        VerifiedStatus::Infeasible,
        VerifiedStatus::NotCompiled,
        VerifiedStatus::Optimal,
        VerifiedStatus::TimeLimit,
        VerifiedStatus::TimeLimitInfeasible,
        VerifiedStatus::Unsupported,
    ];

    /// The verified status of a plan whose backend claims `claim` and whose
    /// controls the evaluator found `feasible` (or not).
    pub fn of(claim: PlanStatus, feasible: bool) -> VerifiedStatus {
        use VerifiedStatus as V;
        match (claim, feasible) {
            (PlanStatus::Unsupported, _) => V::Unsupported,
            (PlanStatus::Optimal, true) => V::Optimal,
            (PlanStatus::Heuristic, true) => V::Heuristic,
            (PlanStatus::TimeLimit, true) => V::TimeLimit,
            (PlanStatus::Infeasible, _) => V::Infeasible,
            (PlanStatus::Failed, _) => V::Failed,
            (PlanStatus::Optimal, false) => V::ClaimedOptimalInfeasible,
            (PlanStatus::Heuristic, false) => V::HeuristicInfeasible,
            (PlanStatus::TimeLimit, false) => V::TimeLimitInfeasible,
        }
    }

    /// The one spelling of the status in every file.
    pub fn as_str(self) -> &'static str {
        use VerifiedStatus as V;
        match self {
            V::Optimal => "optimal",
            V::Heuristic => "heuristic",
            V::TimeLimit => "time_limit",
            V::Infeasible => "infeasible",
            V::Failed => "failed",
            V::Unsupported => "unsupported",
            V::ClaimedOptimalInfeasible => "claimed_optimal_infeasible",
            V::HeuristicInfeasible => "heuristic_infeasible",
            V::TimeLimitInfeasible => "time_limit_infeasible",
            V::HorizonMismatch => "horizon_mismatch",
            V::NotCompiled => "not_compiled",
        }
    }

    /// What the status counts as in a report.
    pub fn class(self) -> StatusClass {
        use VerifiedStatus as V;
        match self {
            V::Optimal | V::Heuristic => StatusClass::Solved,
            V::TimeLimit => StatusClass::TimeLimit,
            V::Unsupported | V::HorizonMismatch | V::NotCompiled => StatusClass::NotAttempted,
            V::Infeasible
            | V::Failed
            | V::ClaimedOptimalInfeasible
            | V::HeuristicInfeasible
            | V::TimeLimitInfeasible => StatusClass::Failed,
        }
    }

    /// Whether the status means "solved": the backend returned a plan it
    /// stands behind (`optimal` or `heuristic`) and the evaluator accepted it.
    pub fn is_solved(self) -> bool {
        self.class() == StatusClass::Solved
    }

    /// Whether the backend tried the problem (see [`StatusClass::NotAttempted`]).
    pub fn is_attempt(self) -> bool {
        self.class() != StatusClass::NotAttempted
    }
}

impl fmt::Display for VerifiedStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A status spelling that is not one of [`VerifiedStatus::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a status (expected one of {list})", list = status_list())]
pub struct UnknownStatus(pub String);

fn status_list() -> String {
    VerifiedStatus::ALL
        .iter()
        .map(|s| s.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

impl FromStr for VerifiedStatus {
    type Err = UnknownStatus;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        VerifiedStatus::ALL
            .iter()
            .copied()
            .find(|v| v.as_str() == s)
            .ok_or_else(|| UnknownStatus(s.to_string()))
    }
}

impl PartialOrd for VerifiedStatus {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for VerifiedStatus {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.as_str().cmp(other.as_str())
    }
}

impl Serialize for VerifiedStatus {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for VerifiedStatus {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// The action the closed loop flew instead of the backend's plan (`solves.csv`
/// column `fallback`), or [`Fallback::None`] when the plan flew.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fallback {
    /// The backend's plan flew.
    None,
    /// The previous plan shifted by one step.
    Shifted,
    /// Braking toward hover along the horizon.
    Brake,
    /// The safest feasible first-step lattice plan.
    SafeLattice,
    /// Only the applied first step is safe.
    SafeFirstStep,
    /// No lattice action was safe (the row's `error` says why).
    NoSafeAction,
}

impl Fallback {
    pub fn as_str(self) -> &'static str {
        match self {
            Fallback::None => "none",
            Fallback::Shifted => "shifted",
            Fallback::Brake => "brake",
            Fallback::SafeLattice => "safe_lattice",
            Fallback::SafeFirstStep => "safe_first_step",
            Fallback::NoSafeAction => "no_safe_action",
        }
    }

    /// Whether a fallback flew instead of the backend's plan.
    pub fn applied(self) -> bool {
        self != Fallback::None
    }
}

impl fmt::Display for Fallback {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Solves by verified status: the `statuses` cell of `runs.csv`
/// (`status:count;…` in status order, empty for none) and the
/// `status_counts` object of `summary.json`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StatusCounts(pub BTreeMap<VerifiedStatus, u64>);

impl StatusCounts {
    pub fn add(&mut self, status: VerifiedStatus) {
        *self.0.entry(status).or_insert(0) += 1;
    }
    pub fn get(&self, status: VerifiedStatus) -> u64 {
        self.0.get(&status).copied().unwrap_or(0)
    }
    /// Solves counted in `class`.
    pub fn in_class(&self, class: StatusClass) -> u64 {
        self.0
            .iter()
            .filter(|(s, _)| s.class() == class)
            .map(|(_, n)| n)
            .sum()
    }
    /// Every solve counted.
    pub fn total(&self) -> u64 {
        self.0.values().sum()
    }
    /// Adds every count of `other`.
    pub fn merge(&mut self, other: &StatusCounts) {
        for (&s, &n) in &other.0 {
            *self.0.entry(s).or_insert(0) += n;
        }
    }
}

impl fmt::Display for StatusCounts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, (s, n)) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(";")?;
            }
            write!(f, "{s}:{n}")?;
        }
        Ok(())
    }
}

/// A `statuses` cell that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BadStatusCounts {
    #[error("`{0}` is not `status:count`")]
    Shape(String),
    #[error(transparent)]
    Status(#[from] UnknownStatus),
    #[error("`{0}` is not a count")]
    Count(String),
    #[error("status `{0}` is counted twice")]
    Twice(String),
}

impl FromStr for StatusCounts {
    type Err = BadStatusCounts;
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let mut counts = StatusCounts::default();
        for part in text.split(';').filter(|p| !p.is_empty()) {
            let (k, v) = part
                .split_once(':')
                .ok_or_else(|| BadStatusCounts::Shape(part.to_string()))?;
            let status: VerifiedStatus = k.parse()?;
            let n: u64 = v.parse().map_err(|_| BadStatusCounts::Count(v.into()))?;
            if counts.0.insert(status, n).is_some() {
                return Err(BadStatusCounts::Twice(k.to_string()));
            }
        }
        Ok(counts)
    }
}

/// In JSON, an object `{status: count}`; in CSV, use [`StatusCounts`]'s
/// `Display`/`FromStr` through [`as_cell`].
impl Serialize for StatusCounts {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(s)
    }
}

impl<'de> Deserialize<'de> for StatusCounts {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(StatusCounts(BTreeMap::deserialize(d)?))
    }
}

/// Serde helpers for a [`StatusCounts`] held in one CSV cell (`status:count;…`).
pub mod as_cell {
    use super::StatusCounts;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(c: &StatusCounts, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(c)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<StatusCounts, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// The outcome of one verified solve.
#[derive(Debug, Clone)]
pub struct VerifiedSolve {
    pub status: VerifiedStatus,
    /// The backend's own claim (`None` when it returned no plan).
    pub claimed: Option<PlanStatus>,
    /// The backend's plan as returned (`None`: an error, a panic, a planner
    /// that could not be built, or a problem the evaluator refused).
    pub plan: Option<Plan>,
    /// The evaluator's verdict on the plan's controls (`None` without a plan
    /// or for an `unsupported` answer).
    pub evaluation: Option<Evaluation>,
    /// Wall time of the evaluator's preparation and the planner's call, less
    /// the time the backend reported waiting ([`SolveStats::wait`]).
    pub wall: Duration,
    /// Thread CPU time of the same span (`None` without a thread clock).
    pub cpu: Option<Duration>,
    /// Why the backend produced no plan, or what its plan broke.
    pub error: Option<String>,
    /// Whether the planner was called (not for a planner that cannot be
    /// built or a problem the evaluator refuses): only then are the times set.
    pub ran: bool,
}

impl VerifiedSolve {
    fn without_plan(status: VerifiedStatus, error: String) -> VerifiedSolve {
        VerifiedSolve {
            status,
            claimed: None,
            plan: None,
            evaluation: None,
            wall: Duration::ZERO,
            cpu: None,
            error: Some(error),
            ran: false,
        }
    }

    /// The backend's work record (empty without a plan).
    pub fn stats(&self) -> SolveStats {
        self.plan
            .as_ref()
            .map(|p| p.stats.clone())
            .unwrap_or_default()
    }

    /// The true objective J of the backend's plan, when finite.
    pub fn objective(&self) -> Option<f64> {
        self.evaluation
            .as_ref()
            .map(|e| e.objective)
            .filter(|j| j.is_finite())
    }

    /// Whether the evaluator accepted the backend's plan.
    pub fn feasible(&self) -> bool {
        self.evaluation.as_ref().is_some_and(|e| e.feasible)
    }

    /// The controls and predicted states (steps 0..=K) of a plan the evaluator
    /// accepted, `None` when the fallback must fly.
    pub fn accepted(&self) -> Option<(&[Control], &[UavState])> {
        match (&self.plan, &self.evaluation) {
            (Some(p), Some(e)) if e.feasible => Some((&p.controls, &e.states)),
            _ => None,
        }
    }
}

thread_local! {
    /// Whether this thread is inside a planner's panic boundary.
    static IN_PLANNER: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Installs a panic hook that stays silent for a panic inside a planner's
/// boundary (the solve records it as `failed` with its message) and reports
/// every other panic as the default hook does. Called once by the binary.
pub fn install_panic_hook() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !IN_PLANNER.with(|f| f.get()) {
            default(info);
        }
    }));
}

/// Runs `f` with this thread marked as inside a planner's panic boundary.
fn contained<R>(f: impl FnOnce() -> R) -> std::thread::Result<R> {
    let outer = IN_PLANNER.with(|flag| flag.replace(true));
    let out = catch_unwind(AssertUnwindSafe(f));
    IN_PLANNER.with(|flag| flag.set(outer));
    out
}

/// The message of a caught panic.
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".to_string()
    }
}

/// Solves `problem` with `planner` under `limits` (the budget starts right
/// before the planner is called) and verifies the plan (see the module docs).
/// Never fails and never unwinds: every failure is a status with a message.
pub fn verified_solve(
    planner: &mut dyn Planner,
    problem: &Problem,
    limits: &Limits,
) -> VerifiedSolve {
    solve_contained(planner, problem, limits).0
}

/// [`verified_solve`], and whether the planner panicked.
fn solve_contained(
    planner: &mut dyn Planner,
    problem: &Problem,
    limits: &Limits,
) -> (VerifiedSolve, bool) {
    let start = Instant::now();
    let cpu = CpuStopwatch::start();
    let ev = match Evaluator::new(problem) {
        Ok(ev) => ev,
        Err(e) => {
            let out = VerifiedSolve::without_plan(
                VerifiedStatus::Failed,
                format!("invalid problem: {e}"),
            );
            return (out, false);
        }
    };
    let budget = limits.start();
    let answer = contained(|| planner.plan_with(&ev, &budget));
    let elapsed = start.elapsed();
    let cpu = cpu.elapsed();
    let panicked = answer.is_err();
    let mut out = match answer {
        Err(payload) => VerifiedSolve::without_plan(
            VerifiedStatus::Failed,
            format!(
                "backend `{}` panicked: {}",
                planner.name(),
                panic_message(payload.as_ref())
            ),
        ),
        Ok(Err(e)) => VerifiedSolve::without_plan(VerifiedStatus::Failed, e.to_string()),
        Ok(Ok(plan)) => verify(&ev, plan),
    };
    let wait = out.plan.as_ref().map_or(Duration::ZERO, |p| p.stats.wait);
    out.wall = elapsed.saturating_sub(wait);
    out.cpu = cpu;
    out.ran = true;
    (out, panicked)
}

/// Scores `plan` with the evaluator and maps its claim to a verified status.
fn verify(ev: &Evaluator, plan: Plan) -> VerifiedSolve {
    if plan.status == PlanStatus::Unsupported {
        return VerifiedSolve {
            status: VerifiedStatus::Unsupported,
            claimed: Some(plan.status),
            plan: Some(plan),
            evaluation: None,
            wall: Duration::ZERO,
            cpu: None,
            error: None,
            ran: true,
        };
    }
    let e = ev.evaluate(&plan.controls);
    let error = e
        .violation
        .map(|v| format!("the evaluator rejects the plan: {}", v.describe()))
        .or_else(|| plan.stats.note.clone());
    VerifiedSolve {
        status: VerifiedStatus::of(plan.status, e.feasible),
        claimed: Some(plan.status),
        plan: Some(plan),
        evaluation: Some(e),
        wall: Duration::ZERO,
        cpu: None,
        error,
        ran: true,
    }
}

/// One planner of a run, built on first use and reused across solves (warm
/// buffers, as in closed loop), rebuilt from its configuration after it
/// panicked (its state may be broken), or holding the reason it cannot be
/// built.
pub struct PlannerHandle {
    /// What to rebuild from (`None`: a planner given ready-made, kept after a panic).
    config: Option<Box<SolverConfig>>,
    /// Where the planner is built (external planners' logs and processes).
    env: PlannerEnv,
    seed: Option<u64>,
    planner: Option<Box<dyn Planner>>,
    /// Why the planner cannot be built: every solve gets this status.
    unbuildable: Option<(VerifiedStatus, String)>,
}

impl PlannerHandle {
    /// A handle that builds `config`'s backend on first use.
    pub fn new(config: &SolverConfig) -> PlannerHandle {
        PlannerHandle::new_in(config, &PlannerEnv::default())
    }

    /// A handle that builds `config`'s backend on first use within a run's
    /// `env` (the log folder and process pools of external planners).
    pub fn new_in(config: &SolverConfig, env: &PlannerEnv) -> PlannerHandle {
        PlannerHandle {
            config: Some(Box::new(config.clone())),
            env: env.clone(),
            seed: None,
            planner: None,
            unbuildable: None,
        }
    }

    /// A handle holding `planner`, already built from `config` within `env`.
    pub fn built(
        config: &SolverConfig,
        env: &PlannerEnv,
        planner: Box<dyn Planner>,
    ) -> PlannerHandle {
        PlannerHandle {
            planner: Some(planner),
            ..PlannerHandle::new_in(config, env)
        }
    }

    /// A handle holding a ready-made `planner` (tests plant backends this
    /// way); it is kept, not rebuilt, after a panic.
    pub fn fixed(planner: Box<dyn Planner>) -> PlannerHandle {
        PlannerHandle {
            config: None,
            env: PlannerEnv::default(),
            seed: None,
            planner: Some(planner),
            unbuildable: None,
        }
    }

    /// Seeds the planner's draws ([`Planner::set_seed`]), now and after every rebuild.
    pub fn set_seed(&mut self, seed: u64) {
        self.seed = Some(seed);
        if let Some(p) = self.planner.as_mut() {
            p.set_seed(seed);
        }
    }

    /// Builds the planner unless it is built.
    ///
    /// # Errors
    /// The status and message every solve gets when it cannot be built.
    pub fn ensure_built(&mut self) -> Result<&mut Box<dyn Planner>, (VerifiedStatus, String)> {
        if self.planner.is_none() {
            if let Some(u) = &self.unbuildable {
                return Err(u.clone());
            }
            let Some(cfg) = self.config.as_ref() else {
                return Err((VerifiedStatus::Failed, "no planner to rebuild".into()));
            };
            match build_contained(cfg, &self.env) {
                Ok(mut p) => {
                    if let Some(s) = self.seed {
                        p.set_seed(s);
                    }
                    self.planner = Some(p);
                }
                Err(failure) => {
                    self.unbuildable = Some(failure.clone());
                    return Err(failure);
                }
            }
        }
        self.planner
            .as_mut()
            .ok_or_else(|| (VerifiedStatus::Failed, "no planner".into()))
    }

    /// One verified solve ([`verified_solve`]); a planner that panicked is
    /// dropped and rebuilt for the next solve (unless it was given ready-made).
    pub fn solve(&mut self, problem: &Problem, limits: &Limits) -> VerifiedSolve {
        let planner = match self.ensure_built() {
            Ok(p) => p,
            Err((status, message)) => return VerifiedSolve::without_plan(status, message),
        };
        let (out, panicked) = solve_contained(planner.as_mut(), problem, limits);
        if panicked && self.config.is_some() {
            self.planner = None;
        }
        out
    }
}

/// Builds `cfg`'s planner inside a panic boundary.
fn build_contained(
    cfg: &SolverConfig,
    env: &PlannerEnv,
) -> Result<Box<dyn Planner>, (VerifiedStatus, String)> {
    match contained(|| cfg.build_in(env)) {
        Ok(Ok(p)) => Ok(p),
        Ok(Err(e @ PlanError::NotCompiled(..))) => {
            Err((VerifiedStatus::NotCompiled, e.to_string()))
        }
        Ok(Err(e)) => Err((
            VerifiedStatus::Failed,
            format!("cannot build the planner: {e}"),
        )),
        Err(payload) => Err((
            VerifiedStatus::Failed,
            format!(
                "building the planner panicked: {}",
                panic_message(payload.as_ref())
            ),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rejected_claim_is_named_after_the_claim() {
        use VerifiedStatus as V;
        assert_eq!(V::of(PlanStatus::Optimal, true), V::Optimal);
        assert_eq!(
            V::of(PlanStatus::Optimal, false),
            V::ClaimedOptimalInfeasible
        );
        assert_eq!(V::of(PlanStatus::Heuristic, false), V::HeuristicInfeasible);
        assert_eq!(V::of(PlanStatus::TimeLimit, false), V::TimeLimitInfeasible);
        assert_eq!(V::of(PlanStatus::Infeasible, false), V::Infeasible);
        assert!(V::Heuristic.is_solved());
        assert!(!V::TimeLimit.is_solved());
        assert!(!V::ClaimedOptimalInfeasible.is_solved());
        assert!(!V::Unsupported.is_attempt());
        assert_eq!(V::Unsupported.class(), StatusClass::NotAttempted);
    }

    #[test]
    fn every_status_round_trips_its_spelling_in_alphabetical_order() {
        let spelled: Vec<&str> = VerifiedStatus::ALL.iter().map(|s| s.as_str()).collect();
        let mut sorted = spelled.clone();
        sorted.sort_unstable();
        assert_eq!(spelled, sorted);
        for s in VerifiedStatus::ALL {
            assert_eq!(s.as_str().parse::<VerifiedStatus>(), Ok(s));
        }
        assert!("solved".parse::<VerifiedStatus>().is_err());
    }

    #[test]
    fn status_counts_read_back_what_they_wrote_and_refuse_the_rest() {
        let mut c = StatusCounts::default();
        c.add(VerifiedStatus::TimeLimit);
        c.add(VerifiedStatus::Optimal);
        c.add(VerifiedStatus::Optimal);
        c.add(VerifiedStatus::Unsupported);
        let text = c.to_string();
        assert_eq!(text, "optimal:2;time_limit:1;unsupported:1");
        assert_eq!(text.parse::<StatusCounts>().unwrap(), c);
        assert_eq!(c.in_class(StatusClass::Solved), 2);
        assert_eq!(c.in_class(StatusClass::Failed), 0);
        assert_eq!(c.in_class(StatusClass::NotAttempted), 1);
        assert_eq!("".parse::<StatusCounts>().unwrap().total(), 0);
        for bad in ["optimal", "optimal:x", "solved:3", "optimal:1;optimal:2"] {
            assert!(bad.parse::<StatusCounts>().is_err(), "{bad}");
        }
    }
}
