//! One agent's solve at one step (MODEL.md §7): ask the backend through the
//! one verified solve ([`crate::verdict`]), and apply the fallback when the plan is infeasible
//! or the backend fails (the previous plan shifted, braking toward hover, and
//! as the last resort the safest lattice action). [`decide`] never fails: an
//! error becomes a recorded status.

use super::Agent;
use crate::metrics::SolveRecord;
use crate::model::uav::{Control, UavModel, UavState};
use crate::planners::Limits;
use crate::problem::{Evaluator, Problem};
use crate::verdict::Fallback;

/// Outcome of asking one agent's backend for a plan.
pub(super) struct Decision {
    pub(super) controls: Vec<Control>,
    pub(super) states: Vec<UavState>,
    pub(super) record: SolveRecord,
    /// The backend's plan when it was not accepted (the fallback flew).
    pub(super) rejected: Option<Vec<Control>>,
}

/// Asks the backend through the one verified solve ([`crate::verdict`]) and
/// applies the fallback when its plan is not accepted. Never fails: errors
/// become a status.
pub(super) fn decide(
    agent: &mut Agent,
    problem: &Problem,
    solver: &str,
    limits: &Limits,
) -> Decision {
    let solve = agent.planner.solve(problem, limits);
    let record = SolveRecord::of_solve(problem, solver, &solve);
    if let Some((controls, states)) = solve.accepted() {
        return Decision {
            controls: controls.to_vec(),
            states: states.to_vec(),
            record,
            rejected: None,
        };
    }
    let rejected = solve.plan.as_ref().map(|p| p.controls.clone());
    let mut d = fall_back(agent, problem, record);
    d.rejected = rejected;
    d
}

/// The fallback of a plan that was not accepted (module docs).
fn fall_back(agent: &Agent, problem: &Problem, mut record: SolveRecord) -> Decision {
    let uav = &problem.uav;
    let ev = match Evaluator::new(problem) {
        Ok(ev) => ev,
        Err(_) => {
            // Cannot happen for problems built here (the solve recorded the
            // reason): brake.
            let controls = vec![uav.brake(&problem.state); problem.horizon];
            let mut states = vec![problem.state];
            for u in &controls {
                let last = states[states.len() - 1];
                states.push(uav.step(&last, u));
            }
            record.fallback = Fallback::Brake;
            return Decision {
                controls,
                states,
                record,
                rejected: None,
            };
        }
    };
    // Fallback 1: the previous plan shifted by one step (last control zero).
    if let Some((prev, _)) = &agent.plan {
        let mut shifted: Vec<Control> = prev.iter().skip(1).copied().collect();
        shifted.resize(problem.horizon, [0.0; 3]);
        let e = ev.evaluate(&shifted);
        if e.feasible {
            record.fallback = Fallback::Shifted;
            record.applied_objective = Some(e.objective);
            return Decision {
                controls: shifted,
                states: e.states,
                record,
                rejected: None,
            };
        }
    }
    // Fallback 2: brake toward hover along the horizon.
    let controls = brake_plan(uav, &problem.state, problem.horizon, None);
    let e = ev.evaluate(&controls);
    if e.feasible {
        record.fallback = Fallback::Brake;
        record.applied_objective = Some(e.objective).filter(|j| j.is_finite());
        return Decision {
            controls,
            states: e.states,
            record,
            rejected: None,
        };
    }
    // Fallback 3: the safest lattice action (see [`safest_lattice_plan`]).
    let (controls, e, safety) = safest_lattice_plan(&ev, uav);
    record.fallback = match safety {
        Safety::Plan => Fallback::SafeLattice,
        Safety::FirstStep => Fallback::SafeFirstStep,
        Safety::None => Fallback::NoSafeAction,
    };
    if safety == Safety::None {
        record.error = Some(format!(
            "no safe action: every lattice control breaks a limit or comes closer than d_t = {} m at the next step",
            problem.collision_distance
        ));
    }
    record.applied_objective = Some(e.objective).filter(|j| j.is_finite());
    Decision {
        controls,
        states: e.states,
        record,
        rejected: None,
    }
}

/// How safe the chosen fallback is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Safety {
    /// Even the next step breaks a limit or d_t.
    None,
    /// The applied first step is safe; a later step of the plan is not.
    FirstStep,
    /// The whole plan is feasible.
    Plan,
}

/// `first` (if any), then braking toward hover for the rest of the horizon.
fn brake_plan(
    uav: &UavModel,
    state: &UavState,
    horizon: usize,
    first: Option<Control>,
) -> Vec<Control> {
    let mut controls = Vec::with_capacity(horizon);
    let mut x = *state;
    for k in 0..horizon {
        let u = match first {
            Some(u) if k == 0 => u,
            _ => uav.brake(&x),
        };
        x = uav.step(&x, &u);
        controls.push(u);
    }
    controls
}

/// The last-resort fallback when neither the backend's plan, nor the shifted
/// previous plan, nor braking is feasible: every control of the 3-level
/// lattice (MODEL.md §8) as the first step, then braking, vertical-only
/// controls tried first (changing altitude separates drones without crossing
/// paths). The chosen plan is the feasible one that keeps the largest minimum
/// distance to the other agents' planned positions; if none is feasible, the
/// one whose applied first step is safe with the largest distance; if no
/// first step is safe either, the one with the largest distance (recorded as
/// [`Fallback::NoSafeAction`]). Ties keep the earlier candidate, so it is deterministic.
fn safest_lattice_plan(
    ev: &Evaluator,
    uav: &UavModel,
) -> (Vec<Control>, crate::problem::Evaluation, Safety) {
    let problem = ev.problem;
    let lattice = crate::planners::lattice::Lattice::new(3, uav);
    let (vertical, rest): (Vec<Control>, Vec<Control>) = lattice
        .controls
        .iter()
        .partition(|u| u[0] == 0.0 && u[1] == 0.0);
    let mut best: Option<(Safety, f64, Vec<Control>, crate::problem::Evaluation)> = None;
    for u in vertical.into_iter().chain(rest) {
        let controls = brake_plan(uav, &problem.state, problem.horizon, Some(u));
        let e = ev.evaluate(&controls);
        let first_safe = ev.advance(0, &problem.state, &u).is_ok();
        let safety = if e.feasible {
            Safety::Plan
        } else if first_safe {
            Safety::FirstStep
        } else {
            Safety::None
        };
        let sep = plan_separation(problem, &e.states);
        let better = match &best {
            None => true,
            Some((s, d, _, _)) => safety > *s || (safety == *s && sep > *d),
        };
        if better {
            best = Some((safety, sep, controls, e));
        }
    }
    match best {
        Some((safety, _, controls, e)) => (controls, e, safety),
        None => {
            let controls = brake_plan(uav, &problem.state, problem.horizon, None);
            let e = ev.evaluate(&controls);
            (controls, e, Safety::None)
        }
    }
}

/// The smallest distance between the planned states at steps `1..=K` and the
/// other agents' planned positions at the same steps (∞ without others).
fn plan_separation(problem: &Problem, states: &[UavState]) -> f64 {
    let mut d = f64::INFINITY;
    for o in &problem.others {
        for (k, q) in o.positions.iter().enumerate() {
            if let Some(x) = states.get(k + 1) {
                let dist =
                    ((x[0] - q[0]).powi(2) + (x[1] - q[1]).powi(2) + (x[2] - q[2]).powi(2)).sqrt();
                d = d.min(dist);
            }
        }
    }
    if d.is_nan() {
        f64::NEG_INFINITY
    } else {
        d
    }
}
