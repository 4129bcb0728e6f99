//! `exhaustive`: every lattice sequence, by prefix-sharing depth-first search.
//!
//! Returns the exact lattice optimum of the true objective (equal-J plans are
//! ordered by the pursuit distance, see [`crate::problem`]; remaining ties go to
//! the first sequence in lattice order, except that the last control, which moves
//! nothing within the horizon, is the zero control whenever it is feasible, see
//! [`Lattice::last_step_index`]) and the number of evaluated nodes (lattice
//! prefixes, leaves included). A prefix that breaks a constraint is not
//! extended, since every constraint is per step. The covariance step for
//! `k + 1` depends only on the state at `k` (paper eq. 1: the position moves
//! with the current velocity), so it is computed once per node and shared by
//! all `levels³` children; its first half, the prediction with the other
//! agents' pseudo-updates ([`Evaluator::predict_step`]), depends only on the
//! posteriors at `k`, which siblings share, so it is made once per parent and
//! each child adds only its own update ([`Evaluator::update_step`]): the
//! operations of [`Evaluator::step_covs`] in its order, bit for bit. A child's
//! feasibility is [`Evaluator::advance`]'s: the acceleration limit of each
//! lattice control is checked once per solve and the child's position (its
//! parent's velocity step) once per parent, so only its velocity is checked
//! per child. The search allocates nothing: its buffers live in the
//! planner and are reused across solves.
//!
//! **Anytime.** The search is depth-first, so its first dive reaches a leaf
//! after `K` evaluations and the incumbent only improves from there. On an
//! expired [`Budget`] (the clock, or `max_evaluations` covariance steps: one per
//! node, checked before each) it returns that incumbent with
//! [`PlanStatus::TimeLimit`].

use nalgebra::Matrix4;

use super::lattice::{Lattice, LatticeSettings};
use super::{Budget, Plan, PlanError, PlanStatus, Planner, SolveStats};
use crate::model::uav::{Control, UavState};
use crate::problem::{Evaluator, Problem};

/// Nodes between two looks at the clock.
const CLOCK_EVERY: u64 = 4096;

pub struct Exhaustive {
    settings: LatticeSettings,
    /// Covariances per depth: `(K + 1)·C` matrices.
    covs: Vec<Matrix4<f64>>,
    /// Predictions per depth: at `d·C`, the children's shared `P⁻_{d+1}` from
    /// the posteriors at depth `d` (with the other agents' pseudo-updates).
    pminus: Vec<Matrix4<f64>>,
    /// Whether `pminus` at depth `d` is up to date with `covs` at depth `d`.
    pminus_ready: Vec<bool>,
    /// Whether each lattice control passes the acceleration limit.
    control_ok: Vec<bool>,
    current: Vec<Control>,
    best: Vec<Control>,
}

struct Search<'a, 'p> {
    ev: &'a Evaluator<'p>,
    lattice: &'a Lattice,
    control_ok: &'a [bool],
    budget: &'a Budget,
    covs: &'a mut [Matrix4<f64>],
    pminus: &'a mut [Matrix4<f64>],
    pminus_ready: &'a mut [bool],
    current: &'a mut [Control],
    best: &'a mut [Control],
    best_cost: f64,
    best_pursuit: f64,
    /// The lattice's zero control, tried first at the last step.
    zero: Option<usize>,
    nodes: u64,
    evaluations: u64,
    out_of_time: bool,
}

impl Search<'_, '_> {
    fn visit(&mut self, depth: usize, x: &UavState, cost: f64) {
        let k_max = self.ev.horizon();
        if depth == k_max {
            // By cost first: the tie-break geometry only for a candidate.
            if cost > self.best_cost {
                return;
            }
            let pursuit = self.ev.pursuit([x[0], x[1], x[2]]);
            if Evaluator::better(cost, pursuit, self.best_cost, self.best_pursuit) {
                self.best_cost = cost;
                self.best_pursuit = pursuit;
                self.best.copy_from_slice(self.current);
            }
            return;
        }
        let c = self.ev.n_targets();
        // The position at depth + 1 does not depend on this node's control.
        let uav = &self.ev.problem.uav;
        let dt = uav.dt;
        let pos = [x[0] + dt * x[3], x[1] + dt * x[4], x[2] + dt * x[5]];
        if self.ev.check_position(depth + 1, pos).is_err() {
            return;
        }
        if self.budget.spent(self.evaluations) {
            self.out_of_time = true;
            return;
        }
        // The prediction from depth to depth + 1 is shared by this node's
        // siblings (they hold the same posteriors at depth): made once.
        let at = depth * c;
        if !self.pminus_ready[depth] {
            self.ev.predict_step(
                depth + 1,
                &self.covs[at..at + c],
                &mut self.pminus[at..at + c],
            );
            self.pminus_ready[depth] = true;
        }
        let step_cost = self.ev.update_step(
            depth + 1,
            pos,
            &self.pminus[at..at + c],
            &mut self.covs[at + c..at + 2 * c],
        );
        self.pminus_ready[depth + 1] = false;
        self.evaluations += 1;
        let last = depth + 1 == k_max;
        let zero = if last { self.zero } else { None };
        // The leaves of a last-step node share their position (it moves with
        // this node's velocity) and so their cost and tie-break: only the
        // first feasible one can be strictly better. The others are counted
        // as nodes, unevaluated.
        let mut leaf_done = false;
        for r in 0..self.lattice.len() {
            let index = Lattice::last_step_index(r, zero);
            self.nodes += 1;
            if self.nodes.is_multiple_of(CLOCK_EVERY) && self.budget.expired() {
                self.out_of_time = true;
            }
            if self.out_of_time {
                return;
            }
            if leaf_done || !self.control_ok[index] {
                continue;
            }
            // Evaluator::advance for a child: its control limit is checked
            // once per solve and its position, `pos`, above (the altitude and
            // world tests of the state check included), so its velocity is
            // what remains.
            let u = &self.lattice.controls[index];
            let next = uav.step(x, u);
            if uav.velocity_ok(&next) {
                self.current[depth] = *u;
                self.visit(depth + 1, &next, cost + step_cost);
                leaf_done = last;
            }
        }
    }
}

impl Exhaustive {
    pub fn new(settings: LatticeSettings) -> Exhaustive {
        Exhaustive {
            settings,
            covs: Vec::new(),
            pminus: Vec::new(),
            pminus_ready: Vec::new(),
            control_ok: Vec::new(),
            current: Vec::new(),
            best: Vec::new(),
        }
    }
}

impl Planner for Exhaustive {
    fn name(&self) -> &str {
        "exhaustive"
    }

    fn plan(&mut self, problem: &Problem, budget: &Budget) -> Result<Plan, PlanError> {
        self.plan_with(&Evaluator::new(problem)?, budget)
    }

    fn plan_with(&mut self, ev: &Evaluator<'_>, budget: &Budget) -> Result<Plan, PlanError> {
        let problem = ev.problem;
        let lattice = Lattice::of_setting(self.settings.levels, &problem.uav);
        let k = ev.horizon();
        let c = ev.n_targets();
        self.covs.resize((k + 1) * c, Matrix4::zeros());
        self.covs[..c].copy_from_slice(ev.prior_covs());
        self.pminus.resize((k + 1) * c, Matrix4::zeros());
        self.pminus_ready.clear();
        self.pminus_ready.resize(k + 1, false);
        self.control_ok.clear();
        self.control_ok.extend(
            lattice
                .controls
                .iter()
                .map(|u| problem.uav.check_control(u).is_ok()),
        );
        self.current.resize(k, [0.0; 3]);
        self.best.resize(k, [0.0; 3]);
        let mut search = Search {
            ev,
            lattice: &lattice,
            control_ok: &self.control_ok,
            budget,
            covs: &mut self.covs,
            pminus: &mut self.pminus,
            pminus_ready: &mut self.pminus_ready,
            current: &mut self.current,
            best: &mut self.best,
            best_cost: f64::INFINITY,
            best_pursuit: f64::INFINITY,
            zero: lattice.zero_index(),
            nodes: 0,
            evaluations: 0,
            out_of_time: false,
        };
        search.visit(0, &problem.state, 0.0);
        let found = search.best_cost.is_finite();
        let status = match (found, search.out_of_time) {
            (_, true) => PlanStatus::TimeLimit,
            (true, false) => PlanStatus::Optimal,
            (false, false) => PlanStatus::Infeasible,
        };
        Ok(Plan {
            controls: if found {
                search.best.to_vec()
            } else {
                vec![[0.0; 3]; k]
            },
            status,
            objective: found.then_some(search.best_cost),
            stats: SolveStats {
                nodes: search.nodes,
                evaluations: search.evaluations,
                surrogate_objective: None,
                bound: (found && !search.out_of_time).then_some(search.best_cost),
                ..SolveStats::default()
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::tests::sample_problem;

    #[test]
    fn exhaustive_visits_every_sequence_and_beats_hovering() {
        let p = sample_problem();
        let mut ex = Exhaustive::new(LatticeSettings::default());
        let plan = ex.plan(&p, &Budget::unlimited()).unwrap();
        assert_eq!(plan.status, PlanStatus::Optimal);
        // Nodes are the prefixes tried: the children of every feasible prefix whose
        // next position (fixed by its velocity) is feasible. Count them by brute force.
        let ev = p.evaluator().unwrap();
        let lattice = Lattice::new(3, &p.uav);
        let mut expected = 0u64;
        let mut frontier = vec![p.state];
        for depth in 0..3 {
            let mut next_frontier = Vec::new();
            for x in &frontier {
                let pos = [x[0] + x[3], x[1] + x[4], x[2] + x[5]];
                if ev.check_position(depth + 1, pos).is_err() {
                    continue;
                }
                expected += 27;
                for u in &lattice.controls {
                    if let Ok(n) = ev.advance(depth, x, u) {
                        next_frontier.push(n);
                    }
                }
            }
            frontier = next_frontier;
        }
        assert_eq!(plan.stats.nodes, expected);
        assert!(expected > 27 + 729 && expected < 20_439, "{expected}");
        let j = ev.evaluate(&plan.controls);
        assert!(j.feasible);
        assert_eq!(Some(j.objective), plan.objective);
        assert!(j.objective <= ev.evaluate(&[[0.0; 3]; 3]).objective);
    }
}
