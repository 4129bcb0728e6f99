//! `chaos`: a backend that misbehaves on purpose, for testing that nothing
//! one planner does can take down a run ([`crate::verdict`]).
//!
//! It plans as `greedy` on the 3-level lattice, except at the solves its
//! settings pick, where it panics, returns an error, returns NaN controls,
//! returns the wrong number of controls, or claims `optimal` for a plan that
//! breaks the acceleration limit. A solve is picked by its mission step and
//! agent (`(step + agent) mod every == phase`), so a mission misbehaves at the
//! same solves on every run, thread count and machine, and the harness's
//! answer to each fault (a `failed` or `*_infeasible` status with its reason,
//! the fallback flown) is reproducible. No setting is on by default: an empty
//! `[backend.chaos]` table is `greedy`.
//!
//! Settings (each `0` = never, else 1..=10⁶): `panic_every`, `error_every`,
//! `nan_every`, `short_every`, `false_optimal_every`; `phase` (0..=10⁶).

use serde::{Deserialize, Serialize};

use super::greedy::Greedy;
use super::lattice::LatticeSettings;
use super::{Budget, Plan, PlanError, PlanStatus, Planner};
use crate::problem::{Evaluator, Problem};
use crate::scenario::{ScenarioError, Validator};

/// When the `chaos` backend misbehaves (see the module docs).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChaosSettings {
    /// Panic inside `plan`.
    pub panic_every: i64,
    /// Return `Err`.
    pub error_every: i64,
    /// Return NaN controls claimed `heuristic`.
    pub nan_every: i64,
    /// Return one control fewer than the horizon, claimed `heuristic`.
    pub short_every: i64,
    /// Claim `optimal` for a plan that breaks the acceleration limit.
    pub false_optimal_every: i64,
    /// Offset of the picked solves.
    pub phase: i64,
}

impl ChaosSettings {
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the field.
    pub fn validate(&self, v: &Validator, table: &str) -> Result<(), ScenarioError> {
        for (name, x) in [
            ("panic_every", self.panic_every),
            ("error_every", self.error_every),
            ("nan_every", self.nan_every),
            ("short_every", self.short_every),
            ("false_optimal_every", self.false_optimal_every),
            ("phase", self.phase),
        ] {
            v.count(&format!("{table}.{name}"), x, 0, 1_000_000)?;
        }
        Ok(())
    }
}

/// The fault a solve gets, if any.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fault {
    Panic,
    Error,
    Nan,
    Short,
    FalseOptimal,
}

pub struct Chaos {
    settings: ChaosSettings,
    greedy: Greedy,
}

impl Chaos {
    pub fn new(settings: ChaosSettings) -> Chaos {
        Chaos {
            settings,
            greedy: Greedy::new(LatticeSettings::default()),
        }
    }

    fn fault(&self, problem: &Problem) -> Option<Fault> {
        let s = &self.settings;
        let at = (problem.step + problem.agent) as i64;
        let picked = |every: i64| every > 0 && at.rem_euclid(every) == s.phase.rem_euclid(every);
        [
            (s.panic_every, Fault::Panic),
            (s.error_every, Fault::Error),
            (s.nan_every, Fault::Nan),
            (s.short_every, Fault::Short),
            (s.false_optimal_every, Fault::FalseOptimal),
        ]
        .into_iter()
        .find(|&(every, _)| picked(every))
        .map(|(_, f)| f)
    }
}

impl Planner for Chaos {
    fn name(&self) -> &str {
        "chaos"
    }

    fn plan(&mut self, problem: &Problem, budget: &Budget) -> Result<Plan, PlanError> {
        self.plan_with(&Evaluator::new(problem)?, budget)
    }

    fn plan_with(&mut self, ev: &Evaluator<'_>, budget: &Budget) -> Result<Plan, PlanError> {
        let problem = ev.problem;
        let fault = self.fault(problem);
        match fault {
            Some(Fault::Panic) => panic!(
                "chaos: planted panic at step {}, agent {}",
                problem.step, problem.agent
            ),
            Some(Fault::Error) => {
                return Err(PlanError::Backend {
                    backend: "chaos",
                    reason: format!(
                        "planted error at step {}, agent {}",
                        problem.step, problem.agent
                    ),
                })
            }
            _ => {}
        }
        let mut plan = self.greedy.plan_with(ev, budget)?;
        match fault {
            Some(Fault::Nan) => {
                plan.controls[0] = [f64::NAN; 3];
                plan.status = PlanStatus::Heuristic;
            }
            Some(Fault::Short) => {
                plan.controls.pop();
                plan.status = PlanStatus::Heuristic;
            }
            Some(Fault::FalseOptimal) => {
                let too_hard = 10.0 * problem.uav.max_force().max(1.0);
                plan.controls[0] = [too_hard, 0.0, 0.0];
                plan.status = PlanStatus::Optimal;
            }
            _ => {}
        }
        Ok(plan)
    }
}
