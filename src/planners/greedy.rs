//! `greedy`: the myopic baseline over the same lattice.
//!
//! Plans one control at a time (a horizon of one per decision): `u_k` is the
//! lattice control that minimises the covariance cost of the first step it
//! affects, `k + 2` (paper eq. 1: a control moves the position one step later),
//! subject to the constraints of steps `k + 1` and `k + 2`. Controls whose
//! effect falls beyond the horizon (the last one) are chosen to keep the
//! velocity feasible, preferring zero. Ties go to the first control in lattice
//! order, after the pursuit distance at the affected step (the same tie-break as
//! the problem's, see [`crate::problem`]). The full sequence is scored over the problem's horizon by the
//! evaluator, so greedy's J is comparable with every other backend's.
//!
//! Each control costs `levels³` evaluations. Under a work budget
//! (`max_evaluations`) smaller than `K·levels³`, the controls it pays for are
//! planned greedily, the rest coast (zero control), and the plan has status
//! `time_limit` (with no objective if coasting breaks a limit: the harness's
//! fallback flies).

use nalgebra::Matrix4;

use super::lattice::{Lattice, LatticeSettings};
use super::{Budget, Plan, PlanError, PlanStatus, Planner, SolveStats};
use crate::problem::{Evaluator, Problem};

pub struct Greedy {
    settings: LatticeSettings,
}

impl Greedy {
    pub fn new(settings: LatticeSettings) -> Greedy {
        Greedy { settings }
    }
}

/// Greedy plan for a prepared evaluator; shared with backends that want a
/// cheap incumbent. Returns the plan and the number of evaluated candidates.
pub fn greedy_controls(ev: &Evaluator, lattice: &Lattice) -> (Option<Vec<[f64; 3]>>, u64) {
    greedy_prefix(ev, lattice, ev.horizon())
}

/// The first `steps` controls of the greedy plan (at most the horizon) and the
/// number of evaluated candidates (`levels³` per control).
pub fn greedy_prefix(
    ev: &Evaluator,
    lattice: &Lattice,
    steps: usize,
) -> (Option<Vec<[f64; 3]>>, u64) {
    let k_max = ev.horizon();
    let steps = steps.min(k_max);
    let c = ev.n_targets();
    let dt = ev.problem.uav.dt;
    let mut x = ev.problem.state;
    let mut prev: Vec<Matrix4<f64>> = ev.prior_covs().to_vec();
    let mut here = prev.clone();
    let mut scratch = prev.clone();
    let mut controls = Vec::with_capacity(k_max);
    let mut nodes = 0;
    let zero = lattice.controls.iter().position(|u| *u == [0.0; 3]);
    for k in 0..steps {
        // Covariances at step k + 1 (fixed by the state at k).
        let pos1 = [x[0] + dt * x[3], x[1] + dt * x[4], x[2] + dt * x[5]];
        ev.step_covs(k + 1, pos1, &prev, &mut here[..c]);
        let mut best: Option<(f64, f64, usize)> = None;
        for (i, u) in lattice.controls.iter().enumerate() {
            nodes += 1;
            let Ok(next) = ev.advance(k, &x, u) else {
                continue;
            };
            let (score, pursuit) = if k + 2 <= k_max {
                let pos2 = [
                    next[0] + dt * next[3],
                    next[1] + dt * next[4],
                    next[2] + dt * next[5],
                ];
                if ev.check_position(k + 2, pos2).is_err() {
                    continue;
                }
                (
                    ev.step_covs(k + 2, pos2, &here, &mut scratch),
                    ev.pursuit(pos2),
                )
            } else if Some(i) == zero {
                (-1.0, 0.0)
            } else {
                (0.0, 0.0)
            };
            if best.is_none_or(|(b, bp, _)| Evaluator::better(score, pursuit, b, bp)) {
                best = Some((score, pursuit, i));
            }
        }
        let Some((_, _, i)) = best else {
            return (None, nodes);
        };
        let u = lattice.controls[i];
        x = ev.problem.uav.step(&x, &u);
        controls.push(u);
        std::mem::swap(&mut prev, &mut here);
    }
    (Some(controls), nodes)
}

impl Planner for Greedy {
    fn name(&self) -> &str {
        "greedy"
    }

    fn plan(&mut self, problem: &Problem, budget: &Budget) -> Result<Plan, PlanError> {
        self.plan_with(&Evaluator::new(problem)?, budget)
    }

    fn plan_with(&mut self, ev: &Evaluator<'_>, budget: &Budget) -> Result<Plan, PlanError> {
        let problem = ev.problem;
        let lattice = Lattice::of_setting(self.settings.levels, &problem.uav);
        // Each control costs `levels³` evaluations: under a work budget, plan
        // the controls it pays for and coast (zero control) for the rest.
        let per_control = lattice.len().max(1) as u64;
        let affordable = budget.max_evaluations / per_control;
        let steps = usize::try_from(affordable).map_or(problem.horizon, |s| s.min(problem.horizon));
        let (controls, nodes) = greedy_prefix(ev, &lattice, steps);
        let stats = SolveStats {
            nodes,
            evaluations: nodes,
            ..SolveStats::default()
        };
        let cut = steps < problem.horizon;
        Ok(match controls {
            Some(mut controls) => {
                controls.resize(problem.horizon, [0.0; 3]);
                let e = ev.evaluate(&controls);
                Plan {
                    // A cut plan whose coasting breaks a limit is no incumbent.
                    objective: (e.feasible || !cut).then_some(e.objective),
                    controls,
                    status: if cut {
                        PlanStatus::TimeLimit
                    } else {
                        PlanStatus::Heuristic
                    },
                    stats,
                }
            }
            None => Plan {
                controls: vec![[0.0; 3]; problem.horizon],
                status: PlanStatus::Infeasible,
                objective: None,
                stats,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planners::exhaustive::Exhaustive;
    use crate::problem::tests::sample_problem;

    #[test]
    fn greedy_is_feasible_and_no_better_than_exhaustive() {
        let p = sample_problem();
        let g = Greedy::new(LatticeSettings::default())
            .plan(&p, &Budget::unlimited())
            .unwrap();
        let e = Exhaustive::new(LatticeSettings::default())
            .plan(&p, &Budget::unlimited())
            .unwrap();
        let ev = p.evaluator().unwrap();
        let jg = ev.evaluate(&g.controls);
        assert!(jg.feasible);
        assert!(jg.objective >= e.objective.unwrap());
        assert_eq!(g.stats.nodes, 3 * 27);
    }
}
