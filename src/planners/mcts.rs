//! `mcts`: Monte Carlo tree search (UCT) over the control lattice (MODEL.md §8),
//! on the same problem and true objective as every backend (paper eq. 8–13).
//!
//! ## Tree
//! As in `exhaustive` and `bnb` (paper eq. 1: `p_{k+1} = p_k + δt·v_k`), a node
//! at depth `d` holds the state `x_d`, the posteriors `P_{d+1}` (whose position
//! `x_d` already fixes) and the cost `g = Σ_{k ≤ d+1} Σ_j tr(P_k)`; depth
//! `K − 1` is complete for J (the last control only has to be feasible, the
//! zero control first, then lattice order, as [`Lattice::last_step_index`]).
//! When a node is created its feasible children are *scored*: one covariance
//! step each ([`Evaluator::step_covs`], the evaluator's own code, so costs are
//! bit-identical to [`Evaluator::evaluate`]), and kept as candidates sorted by
//! the greedy rule (the cost of the first step the control moves, then the
//! pursuit distance there, then lattice order, as `greedy`).
//!
//! ## One iteration (UCT)
//! 1. *Selection* from the root: while the node may not widen, descend to the
//!    child of largest `Q + c·√(ln N / n)`, where `N`, `n` are the visits of
//!    the node and the child, `c` is `exploration` and `Q ∈ [0, 1]` is the
//!    child's best complete J found so far, normalised between its siblings'
//!    best and worst (a deterministic problem: the best value, not the mean,
//!    is what a search for the optimum backs up). Solved children (below) are
//!    skipped.
//! 2. *Expansion* (progressive widening): a node with `N` visits may hold
//!    `⌈widening·√N⌉` children; the next candidate in greedy order becomes a
//!    node (one covariance step, plus the scoring of its children).
//! 3. *Rollout* from the new node by the greedy rule to depth `K − 1`; with
//!    probability `rollout_epsilon` a step takes a uniformly drawn feasible
//!    control instead (one covariance step instead of a scoring).
//! 4. *Backup*: visits and best J along the path; the complete plan (tree path
//!    plus rollout plus last control) replaces the incumbent if it is better
//!    by [`Evaluator::better`].
//!
//! A node is *solved* when it is complete or all its candidates are solved
//! children; its best J is then exact. When the root is solved every lattice
//! sequence has been accounted for and the plan is the lattice optimum
//! ([`PlanStatus::Optimal`]); when `iterations` run out first it is
//! [`PlanStatus::Heuristic`].
//!
//! ## Budget and determinism
//! `evaluations` counts covariance steps, one per scored candidate, created
//! node and rollout step, the unit of `exhaustive`. The budget is checked before
//! every covariance step; at `max_evaluations` or the deadline the incumbent is
//! returned with [`PlanStatus::TimeLimit`] (an unfinished rollout is dropped).
//! The only random draws (the rollouts' ε steps) come from a ChaCha8 generator
//! seeded per solve from the scenario's `planner` stream ([`Planner::set_seed`])
//! and the problem's step and agent, so a mission plans the same on any thread
//! count and machine as long as the budget is a work budget.

use nalgebra::Matrix4;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::lattice::{Lattice, LatticeSettings};
use super::{Budget, Plan, PlanError, PlanStatus, Planner, SolveStats};
use crate::model::uav::{Control, UavState};
use crate::problem::{Evaluator, Problem};
use crate::rng::{splitmix64, stream_rng};
use crate::scenario::{ScenarioError, Validator};

/// Covariance steps between two looks at the clock.
const CLOCK_EVERY: u64 = 256;
/// No child index.
const NONE: u32 = u32::MAX;

/// Settings of the `mcts` backend (`[backend.mcts]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MctsSettings {
    /// Acceleration levels per axis (2..=9), as in `exhaustive`.
    pub levels: i64,
    /// Iterations per solve without a budget (1..=10⁷): the search stops
    /// earlier when the root is solved.
    pub iterations: i64,
    /// UCT exploration constant `c` [0, 100].
    pub exploration: f64,
    /// Progressive widening: a node with `N` visits holds up to
    /// `⌈widening·√N⌉` children (0, 1000].
    pub widening: f64,
    /// Probability that a rollout step draws a random feasible control
    /// instead of the greedy one [0, 1].
    pub rollout_epsilon: f64,
}

impl Default for MctsSettings {
    fn default() -> Self {
        MctsSettings {
            levels: 3,
            iterations: 20_000,
            exploration: 0.3,
            widening: 1.0,
            rollout_epsilon: 0.1,
        }
    }
}

impl MctsSettings {
    /// Checks every value.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the field.
    pub fn validate(&self, v: &Validator, table: &str) -> Result<(), ScenarioError> {
        LatticeSettings {
            levels: self.levels,
        }
        .validate(v, table)?;
        if !(1..=10_000_000).contains(&self.iterations) {
            return Err(v.err(
                &format!("{table}.iterations"),
                format!("{} is outside 1..=10000000", self.iterations),
            ));
        }
        v.range(
            &format!("{table}.exploration"),
            self.exploration,
            0.0,
            100.0,
        )?;
        v.range_open_closed(&format!("{table}.widening"), self.widening, 0.0, 1000.0)?;
        v.range(
            &format!("{table}.rollout_epsilon"),
            self.rollout_epsilon,
            0.0,
            1.0,
        )
    }
}

/// A scored child of a node.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    /// Lattice index of the control.
    u: u32,
    /// Cost through the child's determined step.
    g: f64,
    /// Pursuit distance at that step (the greedy rule's tie-break).
    pursuit: f64,
    /// The child node, once expanded.
    child: u32,
}

#[derive(Debug, Clone)]
struct Node {
    depth: usize,
    x: UavState,
    g: f64,
    /// Offset of its `C` posteriors in the covariance arena.
    covs: usize,
    /// Its candidates: `cands[first..first + count]`, in greedy order.
    first: usize,
    count: usize,
    /// Candidates expanded into nodes (a prefix of them).
    open: usize,
    visits: u64,
    /// Best complete J found below (and its pursuit distance).
    best_j: f64,
    best_pursuit: f64,
    solved: bool,
}

/// The budget ran out mid-iteration.
struct OutOfBudget;

pub struct Mcts {
    settings: MctsSettings,
    seed: u64,
    nodes: Vec<Node>,
    cands: Vec<Candidate>,
    covs: Vec<Matrix4<f64>>,
    scratch: Vec<Matrix4<f64>>,
    rollout_covs: Vec<Matrix4<f64>>,
    rollout_cands: Vec<Candidate>,
    path: Vec<u32>,
}

struct Search<'a, 'p> {
    ev: &'a Evaluator<'p>,
    lattice: &'a Lattice,
    budget: &'a Budget,
    rng: ChaCha8Rng,
    evaluations: u64,
    stopped: bool,
    best: Vec<Control>,
    best_j: f64,
    best_pursuit: f64,
    zero: Option<usize>,
}

impl Search<'_, '_> {
    /// Accounts one covariance step, or reports that the budget is spent.
    #[inline]
    fn charge(&mut self) -> Result<(), OutOfBudget> {
        if self.stopped
            || self.budget.spent(self.evaluations)
            || (self.evaluations.is_multiple_of(CLOCK_EVERY) && self.budget.expired())
        {
            self.stopped = true;
            return Err(OutOfBudget);
        }
        self.evaluations += 1;
        Ok(())
    }

    /// The last control of a plan ending in state `x` at depth `K − 1`: the
    /// zero control first, then lattice order.
    fn last_control(&self, x: &UavState) -> Option<u32> {
        let k = self.ev.horizon();
        (0..self.lattice.len())
            .map(|r| Lattice::last_step_index(r, self.zero))
            .find(|&i| self.ev.advance(k - 1, x, &self.lattice.controls[i]).is_ok())
            .map(|i| i as u32)
    }

    /// The state, next position and feasibility of child `u` of a node at `depth`.
    fn child_state(&self, depth: usize, x: &UavState, u: usize) -> Option<(UavState, [f64; 3])> {
        let next = self.ev.advance(depth, x, &self.lattice.controls[u]).ok()?;
        let dt = self.ev.problem.uav.dt;
        let pos = [
            next[0] + dt * next[3],
            next[1] + dt * next[4],
            next[2] + dt * next[5],
        ];
        self.ev.check_position(depth + 2, pos).ok()?;
        if depth + 2 == self.ev.horizon() && self.last_control(&next).is_none() {
            return None;
        }
        Some((next, pos))
    }

    /// Scores every feasible child of the node at `depth` (state `x`,
    /// posteriors `covs`, cost `g`) into `out`, in greedy order. With `keep`,
    /// the posteriors of the first in that order are left in `kept`.
    #[allow(clippy::too_many_arguments)]
    fn score(
        &mut self,
        depth: usize,
        x: &UavState,
        covs: &[Matrix4<f64>],
        g: f64,
        out: &mut Vec<Candidate>,
        scratch: &mut [Matrix4<f64>],
        mut kept: Option<&mut [Matrix4<f64>]>,
    ) -> Result<(), OutOfBudget> {
        let start = out.len();
        let mut best: Option<(f64, f64)> = None;
        for u in 0..self.lattice.len() {
            let Some((_, pos)) = self.child_state(depth, x, u) else {
                continue;
            };
            self.charge()?;
            let cost = g + self.ev.step_covs(depth + 2, pos, covs, scratch);
            let pursuit = self.ev.pursuit(pos);
            if let Some(k) = kept.as_deref_mut() {
                if best.is_none_or(|(bg, bp)| Evaluator::better(cost, pursuit, bg, bp)) {
                    best = Some((cost, pursuit));
                    k.copy_from_slice(scratch);
                }
            }
            out.push(Candidate {
                u: u as u32,
                g: cost,
                pursuit,
                child: NONE,
            });
        }
        // Stable: equal (g, pursuit) keep lattice order.
        out[start..].sort_by(|a, b| a.g.total_cmp(&b.g).then(a.pursuit.total_cmp(&b.pursuit)));
        Ok(())
    }
}

impl Mcts {
    pub fn new(settings: MctsSettings) -> Mcts {
        Mcts {
            settings,
            seed: 0,
            nodes: Vec::new(),
            cands: Vec::new(),
            covs: Vec::new(),
            scratch: Vec::new(),
            rollout_covs: Vec::new(),
            rollout_cands: Vec::new(),
            path: Vec::new(),
        }
    }

    /// Creates a node (its posteriors already at the end of the arena) and
    /// scores its children.
    fn push_node(
        &mut self,
        s: &mut Search,
        depth: usize,
        x: UavState,
        g: f64,
    ) -> Result<u32, OutOfBudget> {
        let c = s.ev.n_targets();
        let k = s.ev.horizon();
        let covs = self.covs.len() - c;
        let first = self.cands.len();
        let complete = depth + 1 == k;
        if !complete {
            let (arena, scratch) = (&self.covs, &mut self.scratch);
            if let Err(e) = s.score(depth, &x, &arena[covs..], g, &mut self.cands, scratch, None) {
                self.cands.truncate(first);
                return Err(e);
            }
        }
        let count = self.cands.len() - first;
        let dt = s.ev.problem.uav.dt;
        let (best_j, best_pursuit) = if complete {
            (
                g,
                s.ev.pursuit([x[0] + dt * x[3], x[1] + dt * x[4], x[2] + dt * x[5]]),
            )
        } else {
            (f64::INFINITY, f64::INFINITY)
        };
        self.nodes.push(Node {
            depth,
            x,
            g,
            covs,
            first,
            count,
            open: 0,
            visits: 0,
            best_j,
            best_pursuit,
            // A node without feasible children is a dead end: solved, no plan.
            solved: complete || count == 0,
        });
        Ok((self.nodes.len() - 1) as u32)
    }

    /// Expands candidate `r` of node `id` into a node.
    fn expand(&mut self, s: &mut Search, id: u32, r: usize) -> Result<u32, OutOfBudget> {
        let c = s.ev.n_targets();
        let node = self.nodes[id as usize].clone();
        let cand = self.cands[node.first + r];
        let (next, pos) = s
            .child_state(node.depth, &node.x, cand.u as usize)
            .expect("a scored candidate is feasible");
        s.charge()?;
        let start = self.covs.len();
        self.covs.resize(start + c, Matrix4::zeros());
        let (head, tail) = self.covs.split_at_mut(start);
        s.ev.step_covs(node.depth + 2, pos, &head[node.covs..node.covs + c], tail);
        match self.push_node(s, node.depth + 1, next, cand.g) {
            Ok(child) => {
                self.cands[node.first + r].child = child;
                self.nodes[id as usize].open += 1;
                Ok(child)
            }
            Err(e) => {
                self.covs.truncate(start);
                Err(e)
            }
        }
    }

    /// Whether node `id` may (or must) expand its next candidate.
    fn may_widen(&self, id: u32) -> bool {
        let n = &self.nodes[id as usize];
        if n.open >= n.count {
            return false;
        }
        let all_solved = self.cands[n.first..n.first + n.open]
            .iter()
            .all(|c| self.nodes[c.child as usize].solved);
        let limit = (self.settings.widening * ((n.visits + 1) as f64).sqrt()).ceil() as usize;
        all_solved || n.open < limit.max(1)
    }

    /// The open child of `id` to descend to (UCT), or `None` if every open child is solved.
    fn select(&self, id: u32) -> Option<usize> {
        let n = &self.nodes[id as usize];
        let open = &self.cands[n.first..n.first + n.open];
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for c in open {
            let j = self.nodes[c.child as usize].best_j;
            if j.is_finite() {
                lo = lo.min(j);
                hi = hi.max(j);
            }
        }
        let ln_n = ((n.visits.max(1)) as f64).ln();
        let mut pick: Option<(f64, usize)> = None;
        for (r, c) in open.iter().enumerate() {
            let child = &self.nodes[c.child as usize];
            if child.solved {
                continue;
            }
            let q = if !child.best_j.is_finite() {
                0.0
            } else if hi > lo {
                (hi - child.best_j) / (hi - lo)
            } else {
                1.0
            };
            let score =
                q + self.settings.exploration * (ln_n / (child.visits.max(1) as f64)).sqrt();
            if pick.is_none_or(|(b, _)| score > b) {
                pick = Some((score, r));
            }
        }
        pick.map(|(_, r)| r)
    }

    /// Greedy (ε-random) rollout from node `id`; returns the complete plan's
    /// `(J, pursuit)` with its controls after the tree path in `tail`.
    fn rollout(
        &mut self,
        s: &mut Search,
        id: u32,
        tail: &mut Vec<Control>,
    ) -> Result<Option<(f64, f64)>, OutOfBudget> {
        let c = s.ev.n_targets();
        let k = s.ev.horizon();
        let dt = s.ev.problem.uav.dt;
        let node = &self.nodes[id as usize];
        let (mut depth, mut x, mut g) = (node.depth, node.x, node.g);
        self.rollout_covs.clear();
        self.rollout_covs
            .extend_from_slice(&self.covs[node.covs..node.covs + c]);
        let mut here = self.rollout_covs.clone();
        let mut first = true;
        while depth + 1 < k {
            let eps = s.rng.random::<f64>() < self.settings.rollout_epsilon;
            let chosen = if eps {
                let feasible: Vec<usize> = (0..s.lattice.len())
                    .filter(|&u| s.child_state(depth, &x, u).is_some())
                    .collect();
                if feasible.is_empty() {
                    return Ok(None);
                }
                let u = feasible[s.rng.random_range(0..feasible.len())];
                let (_, pos) = s.child_state(depth, &x, u).expect("feasible");
                s.charge()?;
                let cost = g + s
                    .ev
                    .step_covs(depth + 2, pos, &self.rollout_covs, &mut here);
                std::mem::swap(&mut self.rollout_covs, &mut here);
                (u, cost)
            } else if first {
                // The node's candidates are already scored: the greedy child is the first.
                let n = &self.nodes[id as usize];
                let Some(cand) = self.cands[n.first..n.first + n.count].first().copied() else {
                    return Ok(None);
                };
                let (_, pos) = s.child_state(depth, &x, cand.u as usize).expect("feasible");
                s.charge()?;
                s.ev.step_covs(depth + 2, pos, &self.rollout_covs, &mut here);
                std::mem::swap(&mut self.rollout_covs, &mut here);
                (cand.u as usize, cand.g)
            } else {
                self.rollout_cands.clear();
                let mut cands = std::mem::take(&mut self.rollout_cands);
                let r = s.score(
                    depth,
                    &x,
                    &self.rollout_covs,
                    g,
                    &mut cands,
                    &mut self.scratch,
                    Some(&mut here),
                );
                let best = cands.first().copied();
                self.rollout_cands = cands;
                r?;
                let Some(cand) = best else {
                    return Ok(None);
                };
                std::mem::swap(&mut self.rollout_covs, &mut here);
                (cand.u as usize, cand.g)
            };
            first = false;
            let (u, cost) = chosen;
            x =
                s.ev.advance(depth, &x, &s.lattice.controls[u])
                    .expect("feasible");
            tail.push(s.lattice.controls[u]);
            g = cost;
            depth += 1;
        }
        let Some(last) = s.last_control(&x) else {
            return Ok(None);
        };
        tail.push(s.lattice.controls[last as usize]);
        let pos = [x[0] + dt * x[3], x[1] + dt * x[4], x[2] + dt * x[5]];
        Ok(Some((g, s.ev.pursuit(pos))))
    }

    /// One UCT iteration. `Ok(false)` when the root is solved.
    fn iterate(&mut self, s: &mut Search, plan: &mut Vec<Control>) -> Result<bool, OutOfBudget> {
        if self.nodes[0].solved {
            return Ok(false);
        }
        self.path.clear();
        self.path.push(0);
        let mut id = 0u32;
        let leaf = loop {
            if self.nodes[id as usize].solved {
                break id;
            }
            if self.may_widen(id) {
                let r = self.nodes[id as usize].open;
                let child = self.expand(s, id, r)?;
                self.path.push(child);
                break child;
            }
            match self.select(id) {
                Some(r) => {
                    let n = &self.nodes[id as usize];
                    id = self.cands[n.first + r].child;
                    self.path.push(id);
                }
                None => {
                    // Every child solved and none left to open: solve it.
                    break id;
                }
            }
        };
        // Controls along the tree path.
        plan.clear();
        for w in self.path.windows(2) {
            let n = &self.nodes[w[0] as usize];
            let cand = self.cands[n.first..n.first + n.open]
                .iter()
                .find(|c| c.child == w[1])
                .expect("a child of its parent");
            plan.push(s.lattice.controls[cand.u as usize]);
        }
        let leaf_node = &self.nodes[leaf as usize];
        let result = if leaf_node.depth + 1 == s.ev.horizon() {
            let last = s
                .last_control(&leaf_node.x)
                .expect("complete nodes are feasible");
            plan.push(s.lattice.controls[last as usize]);
            Some((leaf_node.best_j, leaf_node.best_pursuit))
        } else if leaf_node.solved {
            // A solved inner node (dead end or fully searched): nothing new.
            None
        } else {
            let mut tail = std::mem::take(plan);
            let r = self.rollout(s, leaf, &mut tail);
            *plan = tail;
            r?
        };
        if let Some((j, p)) = result {
            if Evaluator::better(j, p, s.best_j, s.best_pursuit) {
                s.best_j = j;
                s.best_pursuit = p;
                s.best.clear();
                s.best.extend_from_slice(plan);
            }
        }
        // Backup, leaf to root: visits, best J, solved flags.
        for &nid in self.path.iter().rev() {
            let (first, open, count) = {
                let n = &self.nodes[nid as usize];
                (n.first, n.open, n.count)
            };
            let mut best = (
                self.nodes[nid as usize].best_j,
                self.nodes[nid as usize].best_pursuit,
            );
            if let Some((j, p)) = result {
                if Evaluator::better(j, p, best.0, best.1) {
                    best = (j, p);
                }
            }
            let mut all_solved = open == count;
            for c in &self.cands[first..first + open] {
                let ch = &self.nodes[c.child as usize];
                all_solved &= ch.solved;
                if Evaluator::better(ch.best_j, ch.best_pursuit, best.0, best.1) {
                    best = (ch.best_j, ch.best_pursuit);
                }
            }
            let n = &mut self.nodes[nid as usize];
            n.visits += 1;
            (n.best_j, n.best_pursuit) = best;
            if n.depth + 1 < s.ev.horizon() && all_solved {
                n.solved = true;
            }
        }
        Ok(true)
    }
}

impl Planner for Mcts {
    fn name(&self) -> &str {
        "mcts"
    }

    fn set_seed(&mut self, seed: u64) {
        self.seed = seed;
    }

    fn plan(&mut self, problem: &Problem, budget: &Budget) -> Result<Plan, PlanError> {
        self.plan_with(&Evaluator::new(problem)?, budget)
    }

    fn plan_with(&mut self, ev: &Evaluator<'_>, budget: &Budget) -> Result<Plan, PlanError> {
        let problem = ev.problem;
        let lattice = Lattice::of_setting(self.settings.levels, &problem.uav);
        let k = ev.horizon();
        let c = ev.n_targets();
        let solve_seed = splitmix64(
            self.seed ^ splitmix64(((problem.step as u64) << 20) ^ problem.agent as u64),
        );
        let mut s = Search {
            ev,
            lattice: &lattice,
            budget,
            rng: stream_rng(solve_seed),
            evaluations: 0,
            stopped: false,
            best: Vec::with_capacity(k),
            best_j: f64::INFINITY,
            best_pursuit: f64::INFINITY,
            zero: lattice.zero_index(),
        };
        self.nodes.clear();
        self.cands.clear();
        self.covs.clear();
        self.scratch.resize(c, Matrix4::zeros());
        let x0 = problem.state;
        let dt = problem.uav.dt;
        let p1 = [x0[0] + dt * x0[3], x0[1] + dt * x0[4], x0[2] + dt * x0[5]];
        let mut iterations = 0u64;
        let mut solved = false;
        let root_ok = ev.check_position(1, p1).is_ok() && (k > 1 || s.last_control(&x0).is_some());
        if root_ok && s.charge().is_ok() {
            self.covs.resize(2 * c, Matrix4::zeros());
            self.covs[..c].copy_from_slice(ev.prior_covs());
            let (head, tail) = self.covs.split_at_mut(c);
            let g = ev.step_covs(1, p1, head, tail);
            // The root's posteriors sit after the priors.
            self.covs.drain(..c);
            if self.push_node(&mut s, 0, x0, g).is_ok() {
                if k == 1 {
                    let last = s.last_control(&x0).expect("checked");
                    s.best = vec![lattice.controls[last as usize]];
                    s.best_j = g;
                    solved = true;
                } else {
                    let mut plan = Vec::with_capacity(k);
                    while iterations < self.settings.iterations as u64 {
                        match self.iterate(&mut s, &mut plan) {
                            Ok(true) => iterations += 1,
                            Ok(false) => {
                                solved = true;
                                break;
                            }
                            Err(OutOfBudget) => break,
                        }
                    }
                    solved |= self.nodes[0].solved;
                }
            }
        }
        let found = s.best_j.is_finite();
        let status = match (root_ok, solved, found, s.stopped) {
            (false, ..) | (true, true, false, _) => PlanStatus::Infeasible,
            (true, true, true, _) => PlanStatus::Optimal,
            (true, false, _, true) => PlanStatus::TimeLimit,
            (true, false, _, false) => PlanStatus::Heuristic,
        };
        Ok(Plan {
            controls: if found {
                s.best.clone()
            } else {
                vec![[0.0; 3]; k]
            },
            status,
            objective: found.then_some(s.best_j),
            stats: SolveStats {
                nodes: self.nodes.len() as u64,
                evaluations: s.evaluations,
                surrogate_objective: None,
                bound: (solved && found).then_some(s.best_j),
                ..SolveStats::default()
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planners::exhaustive::Exhaustive;
    use crate::problem::tests::sample_problem;

    fn mcts() -> Mcts {
        Mcts::new(MctsSettings::default())
    }

    #[test]
    fn solves_the_sample_to_the_exhaustive_optimum() {
        let p = sample_problem();
        let e = Exhaustive::new(LatticeSettings::default())
            .plan(&p, &Budget::unlimited())
            .unwrap();
        let m = mcts().plan(&p, &Budget::unlimited()).unwrap();
        assert_eq!(m.status, PlanStatus::Optimal);
        assert_eq!(m.objective, e.objective);
        let ev = p.evaluator().unwrap();
        let j = ev.evaluate(&m.controls);
        assert!(j.feasible);
        assert_eq!(Some(j.objective), m.objective);
    }

    #[test]
    fn a_work_budget_stops_it_with_a_verified_incumbent() {
        let p = sample_problem();
        let ev = p.evaluator().unwrap();
        for max in [1u64, 5, 40, 120, 400] {
            let budget = Budget::unlimited().with_max_evaluations(Some(max));
            let m = mcts().plan(&p, &budget).unwrap();
            assert_eq!(m.status, PlanStatus::TimeLimit, "{max}");
            assert!(m.stats.evaluations <= max, "{max}: {}", m.stats.evaluations);
            if let Some(j) = m.objective {
                let e = ev.evaluate(&m.controls);
                assert!(e.feasible);
                assert_eq!(e.objective, j);
            }
        }
        // A budget past the greedy descent holds an incumbent.
        let budget = Budget::unlimited().with_max_evaluations(Some(120));
        assert!(mcts().plan(&p, &budget).unwrap().objective.is_some());
    }

    #[test]
    fn the_same_seed_gives_the_same_plan_and_work() {
        let mut p = sample_problem();
        p.horizon = 4;
        let settings = MctsSettings {
            iterations: 60,
            rollout_epsilon: 0.5,
            ..MctsSettings::default()
        };
        let run = |seed: u64| {
            let mut m = Mcts::new(settings.clone());
            m.set_seed(seed);
            m.plan(&p, &Budget::unlimited()).unwrap()
        };
        let (a, b) = (run(3), run(3));
        assert_eq!(a.controls, b.controls);
        assert_eq!(a.stats, b.stats);
        assert_eq!(a.status, PlanStatus::Heuristic);
    }
}
