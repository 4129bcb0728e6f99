//! The closed loop of the paper's Fig. 3 (MODEL.md §5–§7), one mission at a time.
//!
//! A [`Mission`] holds the state of a mission in progress (the drones, their
//! planners and last plans, the fused estimates, the random streams, the
//! metrics and the log) and advances it one step at a time. Each step `τ`
//! runs these phases ([`phases`]), in this order:
//! 1. **faults**: the scheduled dropouts of `τ` and the random ones; a
//!    dropped drone takes no further part ([`phases::apply_faults`]);
//! 2. **cluster and assign**: cluster the targets from the fused estimates
//!    and their `K`-step predictions, and assign a group to every flying
//!    agent in planning order (§6, [`phases::cluster_and_assign`]);
//! 3. **plan**: agents plan in order: agent `a` gets the newest plans of the
//!    agents before it and the previous plans, shifted one step and held at
//!    their last velocity, of the agents after it (§7,
//!    [`phases::problem_for`]); every plan is re-scored by the evaluator, and
//!    a plan that is infeasible, or a backend that fails, is replaced by the
//!    fallback: the previous plan shifted, if still feasible, else braking
//!    toward hover within the limits (`decide`);
//! 4. **fly**: every agent applies its first control; castaways follow their
//!    ground-truth tracks (precomputed, independent of the planner,
//!    [`phases::fly`]);
//! 5. **sense**: every agent predicts its filters, detects the targets in its
//!    footprint with probability `p(z)` and measures them with `σ(z)` noise
//!    (§4, [`phases::predict`], [`phases::detect`]);
//! 6. **fuse**: estimates are fused, by covariance intersection or centrally
//!    (§5, [`phases::fuse`]);
//! 7. **record**: the metrics and, when recording, the rows of the CSV files.
//!
//! The measurement stream draws a detection uniform and two noise normals for
//! every (step, agent, target), seen or not, so that two planners on the same
//! seed face the same noise (common random numbers).
//!
//! [`run_mission`] is the loop of `castaway run`; [`Mission::step_with`] lets
//! an outside caller fly some agents itself (module [`mission`]).

use std::time::Duration;

use crate::metrics::MissionMetrics;
use crate::model::uav::{Control, UavState};
use crate::planners::{PlanError, Planner, SolverConfig};
use crate::problem::Problem;
use crate::scenario::{LoadedScenario, Scenario};
use crate::verdict::PlannerHandle;

mod decide;
pub mod log;
pub mod mission;
pub mod phases;

pub use log::{AgentRow, MeasurementRow, MissionLog, PlanRow, TargetRow};
pub use mission::{complete_with_braking, AgentPlan, Mission, Pilot, GIVEN_SOLVER};

/// How to run a mission.
#[derive(Default)]
pub struct MissionOptions {
    /// Keep the per-step rows for the CSV files and plots.
    pub record: bool,
    /// Override of `time.steps`.
    pub steps: Option<usize>,
    /// Capture the MPC problems met at steps that are multiples of this.
    pub capture_every: Option<usize>,
    /// Called after every step with (step, total) — drives progress bars.
    pub on_step: Option<Box<dyn FnMut(usize, usize)>>,
    /// Replaces the configured planner of every agent (tests inject faulty backends).
    pub planner_override: Option<Box<dyn Fn() -> Box<dyn Planner>>>,
    /// Where the planners are built: the log folder and process pools of
    /// external planners (`planners::external`); the built-ins ignore it.
    pub planners: crate::planners::PlannerEnv,
}

/// Why a mission could not run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error("{0}")]
    Setup(String),
}

/// What a mission returns.
pub struct MissionOutput {
    pub metrics: MissionMetrics,
    pub log: Option<MissionLog>,
    pub problems: Vec<Problem>,
    /// The scenario as run (resolved, with the step override applied).
    pub scenario: Scenario,
}

/// One drone of a mission in progress.
struct Agent {
    state: UavState,
    /// The plan applied last step: controls and predicted states (0..=K).
    plan: Option<(Vec<Control>, Vec<UavState>)>,
    planner: PlannerHandle,
}

/// Runs one closed-loop mission.
///
/// # Errors
/// [`SimError`] if the configured backend cannot be built (e.g. its cargo
/// feature is off). Solver failures during the mission are recorded, not raised.
pub fn run_mission(
    loaded: &LoadedScenario,
    solver: &SolverConfig,
    mut opts: MissionOptions,
) -> Result<MissionOutput, SimError> {
    let mut mission = Mission::new(loaded, solver, &opts)?;
    let steps = mission.steps();
    while !mission.is_done() {
        mission.step();
        if let Some(cb) = opts.on_step.as_mut() {
            cb(mission.step_index(), steps);
        }
    }
    Ok(mission.finish())
}

/// Time since `start` in microseconds.
pub fn micros(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}
