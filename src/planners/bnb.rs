//! `bnb`: branch-and-bound over the control lattice, exact (MODEL.md §7, §8;
//! paper eq. 7–13).
//!
//! The search space is the one of `exhaustive`: every sequence of lattice
//! controls `u_0 … u_{K−1}`, scored by the true objective
//! `J = Σ_{k=1..K} Σ_j tr(P_k)` of [`crate::problem::Evaluator`]. The optimum is
//! found by depth-first search with child ordering and pruning by an admissible
//! lower bound, and the plan is exhaustive's very plan, ties included (see
//! "Ties" below).
//!
//! ## Tree
//! Paper eq. 1 (MODEL.md §3): `p_{k+1} = p_k + δt·v_k`, so `p_1` is fixed by the
//! initial state and `u_k` first moves `p_{k+2}`. A node at depth `t` holds the
//! state `x_t` and the posteriors up to step `t + 1` (whose position is already
//! determined); its cost `g` is `Σ_{k ≤ t+1} Σ_j tr(P_k)`. Its children apply the
//! `levels³` lattice controls; a child's cost adds step `t + 2`. Depth `K − 1`
//! is complete for J: the last control only has to be feasible (its velocity and
//! the position `p_K`, which it does not move). The zero control is tried first
//! there; it always keeps a feasible velocity when `|ρ| ≤ 1`, but every control
//! is tried in lattice order if it fails, so the returned plan is feasible per
//! [`Evaluator::evaluate`] whatever the model. So the tree has `K − 1` decision
//! levels and a feasibility-only last one. `stats.nodes` counts every child
//! prefix tried (feasible or not), as `exhaustive`'s does; children pruned as a
//! group before they are generated (below) are not counted.
//!
//! The children of one node share the prediction `P⁻_{t+2}` (with the other
//! agents' pseudo-updates) and, per target, the own update at each altitude (the
//! altitude of `p_{t+2}` depends only on the vertical control), so a node's
//! `levels³` children cost `C` predictions and at most `levels·C` updates. These
//! are the operations of [`Evaluator::step_covs`] in its order, and a child's
//! feasibility is [`Evaluator::advance`]'s (the control limit checked once per
//! solve, the node's next position once per node), so path costs are
//! bit-identical to the evaluator's. The children's states, positions and
//! footprint tests come from a per-node `Geometry` (a child differs from its
//! siblings only in its per-axis velocity levels), and a node's `P⁻` is the
//! prediction its parent already made for its bound.
//!
//! ## Lower bound
//! *Reachable positions.* The lattice is a product of per-axis levels and the
//! dynamics and the velocity, altitude and world limits act per axis, so the
//! positions that the feasible continuations of a node reach at step `s` are (up
//! to the separation constraint, which the bound ignores) the product of three
//! per-axis sets, each depending only on that axis's control levels. `Axis`
//! enumerates, per axis, the (position, velocity) pairs of the feasible per-axis
//! paths with the float operations of [`crate::model::uav::UavModel::step`];
//! beyond `AXIS_CAP` pairs it keeps their hull intervals, propagated through
//! the union over the levels of `ρ·V + γu`, clipped to the limits. An empty set
//! proves the subtree infeasible (bound `+∞`). For the children of a node the
//! sets depend on one level per axis, so `Tables` builds them once per level.
//!
//! *Best case per target.* Target `j` can be seen at `s` only from a reachable
//! position whose footprint holds its predicted mean: with `d_x`, `d_y` the
//! distances from the mean to the x and y sets, only at a reachable altitude
//! `z ≥ z_need = max(d_x/tan(θ/2), d_y/tan(φ/2))`. The smallest noise over those
//! altitudes, `r²_min`, is a suffix minimum over the sorted altitude set (on an
//! interval: `σ(z) = ζz/p(z)` is monotone between the breakpoints of `p(z)` and 0,
//! so the minimum is at an end or a breakpoint). The bound covariance is
//! `L_s = A_c L_{s−1} A_cᵀ + Q`, then the other agents' pseudo-updates exactly as
//! in the evaluator, then `U(L_s, r²_min)` if `j` can be seen; `h = Σ_s Σ_j tr(L_s)`.
//! The last step needs only `tr U(P, r²)`, a closed form (`TraceUpd`), and the
//! first step's prediction is shared by the children holding the same posterior.
//!
//! *Admissibility.* Let `P_s` be the posteriors of any feasible completion. The
//! prediction `P ↦ A P Aᵀ + Q` and the update
//! `U(P, r²) = P − P Cᵀ(C P Cᵀ + r²I)⁻¹ C P = (P⁻¹ + CᵀC/r²)⁻¹` are monotone in
//! `P` (Loewner order), `U` is monotone in `r²`, and `U(P, r²) ⪯ P`. By induction
//! `L_s ⪯ P_s`: the other agents' updates preserve the order; when the completion
//! sees `j` at altitude `z`, its position is reachable, so `z ≥ z_need`,
//! `r²_min ≤ R(z)` and `U(L⁻, r²_min) ⪯ U(L⁻, R(z)) ⪯ U(P⁻, R(z))`; when it does
//! not, `L_s ⪯ L⁻_s ⪯ P⁻_s = P_s`. The trace is monotone, so `g + h ≤ J` of every
//! completion, and a subtree whose `g + h` reaches the incumbent holds no strictly
//! better sequence. Floating-point rounding of `h` can only cost a few ulps of J;
//! the footprint and altitude tests carry a relative slack of `1e-12` so that
//! rounding never turns "can see" into "cannot".
//!
//! *Complete children.* At depth `K − 2` the children are complete. Grouped by
//! (x level, vertical level), a group's step-K cost is at least `g` plus, per
//! target, `tr U(P⁻, R(z))` if some position of the group may see it (per-axis
//! footprint test) and `tr P⁻` otherwise; groups are scored in increasing bound
//! and the rest is skipped once a bound exceeds the incumbent.
//!
//! ## The objective under clutter
//! With `planning.objective = "irf"` ([`crate::estimate::irf`]) every
//! pseudo-update is `P − w·K C P` with `w = q₂(p(z), λ·V_gate(P⁻, R(z)))` (times
//! the footprint mass with `expected` visibility). With `mean` visibility the
//! own update of a seen target still depends only on the altitude, so the
//! children share it per vertical level as before (the evaluator's
//! operations); with `expected` each child's weight is the evaluator's own
//! ([`Evaluator::irf_weight`]). *Bound:* `f(P) = P − q(P)·(P − U(P))` is
//! monotone in `P` when `0 ≤ q ≤ 1` and `q` does not increase with `P` (a
//! larger `P` has a larger `det S`, a larger gate and a smaller `q₂`): for
//! `L ⪯ P`, `f(L) = (1 − q(L))L + q(L)U(L) ⪯ (1 − q(L))P + q(L)U(P) ⪯ f(P)`
//! since `q(L) ≥ q(P)` and `U(P) ⪯ P`. `q₂` increases in `P_D` and decreases in
//! `λV`, which increases in `R`, so the bound observation takes `R` at its
//! least (as above), `P_D = p` at the lowest reachable altitude (p does not
//! increase in `z`) and `μ` from the bound's own prediction `L⁻ ⪯ P⁻`, padded
//! up by `IRF_PAD` against rounding; the other agents' updates are the
//! evaluator's on `L⁻` (monotone by the same argument). The complete-children
//! groups share one altitude, so they take the children's exact `q₂`.
//!
//! ## Incumbent, order, pruning
//! The incumbent can be seeded from the shifted previous plan
//! ([`Problem::warm_start`], if every control is a lattice control and the
//! evaluator's primitives accept it; setting `warm_start`) and from the greedy
//! plan ([`greedy_controls`]; `greedy_incumbent`). Both are off by default:
//! the first dive finds the optimum so often that scoring a seed costs more
//! than it prunes (see [`BnbSettings`]). Children are visited depth-first in increasing `g + h`
//! (ties by the pursuit bound, then lattice index), so the first dive is a greedy
//! descent with a look-ahead; a child is dropped when `g` or `g + h` exceeds the
//! incumbent. The next child is selected, not sorted: once the least one is
//! pruned so are the rest, which usually happens after one or two. Memory stays at `K·levels³`
//! children. Dominance between distinct nodes (same state, smaller covariances)
//! is not used: distinct lattice prefixes almost never reach the same state
//! (velocities are sums of `ρ^i`-weighted controls), so the test would cost more
//! than it prunes.
//!
//! ## Ties: the same plan as `exhaustive`
//! The problem orders plans by J, then by the pursuit distance
//! ([`Evaluator::pursuit`]), and `exhaustive` keeps the first of equal plans in
//! lattice order, with the last control (which moves nothing within the horizon)
//! the zero control when it is feasible ([`Lattice::last_step_index`]). `bnb`
//! returns that very plan, so closed-loop missions are identical whichever of the
//! two plans them. A subtree is kept while `(g + h, pursuit bound, prefix)` is
//! lexicographically at most the incumbent's `(J, pursuit, prefix)`, and children
//! are sorted by the same key (`Workspace::improves`). The pursuit bound is the
//! distance from the pursuit point to the product of the per-axis sets at step K.
//! Exact ties arise when no target can be seen, where the bound is exact: it adds
//! the step sums to `g` one step at a time with the evaluator's operations, so it
//! is then bit-identical to the J of every completion, and a closed-form trace
//! (`TraceUpd`) is lowered by a few ulps so that it never rounds above the
//! filter's. Both the library (`tests/exact_backends.rs`, every stored plan) and
//! the property test check plan equality, not only J.
//!
//! **Anytime.** The first dive, children in increasing `g + h`, reaches a leaf
//! after about `K·levels³` scored children, and the incumbent only improves
//! from there. The budget is checked before every child is scored: on an expired
//! [`Budget`] (the clock, or `max_evaluations` scored children and bounds) the
//! best incumbent is returned with
//! [`PlanStatus::TimeLimit`] and the proven bound `min(incumbent, open nodes' g + h)`
//! (the root's own bound if its expansion was cut). All buffers live in the planner
//! and are reused: the search allocates nothing.

use nalgebra::Matrix4;
use serde::{Deserialize, Serialize};

use super::greedy::greedy_controls;
use super::lattice::{Lattice, LatticeSettings};
use super::{Budget, Plan, PlanError, PlanStatus, Planner, SolveStats};
use crate::estimate::kalman::{apply_gain, apply_gain_trace};
use crate::model::gaussian::{interval_mass, MASS_TOLERANCE};
use crate::model::uav::{Control, UavState, LIMIT_TOL};
use crate::problem::{Evaluator, Problem};
use crate::scenario::{ScenarioError, Validator};

/// Nodes between two looks at the clock.
const CLOCK_EVERY: u64 = 1024;
/// Relative padding of the reachable boxes (guards the bound against rounding).
const BOX_PAD: f64 = 1e-12;
/// Relative slack of a closed-form update trace ([`TraceUpd::eval_below`]).
const TRACE_SLACK: f64 = 1e-13;

/// Settings of the `bnb` backend (`[backend.bnb]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BnbSettings {
    /// Acceleration levels per axis (2..=9), as in `exhaustive`.
    pub levels: i64,
    /// Seed the incumbent with the shifted previous plan when it is on the
    /// lattice. Off by default: scoring the seed costs `K − 1` covariance steps,
    /// and in closed loop it saved half a node per solve on average (the first
    /// dive already finds the optimum), so it slowed solves down by about 10 %.
    pub warm_start: bool,
    /// Seed the incumbent with the greedy plan ([`greedy_controls`]). Off by
    /// default: greedy scores `K·levels³` candidates, more work than the whole
    /// `K = 3` search, and the first depth-first dive (children by `g + h`) is a
    /// greedy descent with a look-ahead anyway.
    pub greedy_incumbent: bool,
}

impl Default for BnbSettings {
    fn default() -> Self {
        BnbSettings {
            levels: 3,
            warm_start: false,
            greedy_incumbent: false,
        }
    }
}

impl BnbSettings {
    /// Checks every value.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the field.
    pub fn validate(&self, v: &Validator, table: &str) -> Result<(), ScenarioError> {
        LatticeSettings {
            levels: self.levels,
        }
        .validate(v, table)
    }
}

/// One generated child of the node at some depth.
#[derive(Debug, Clone, Copy)]
struct Child {
    /// Lattice index of the control.
    u: u32,
    /// State after the control.
    x: UavState,
    /// Vertical level of the control (selects the cached own update).
    zl: u32,
    /// Cost through the child's determined step.
    g: f64,
    /// `g` + lower bound of the remaining steps.
    f: f64,
    /// Distances from the pursuit point to the x and y sets the child's
    /// completions reach at step K; see [`Child::pursuit_bound`].
    pd: [f64; 2],
    /// `hypot(pd)` once computed, negative before.
    plb: f64,
}

impl Child {
    /// Lower bound of the pursuit distance of the child's completions (only
    /// needed, so only computed, when its `f` ties another's).
    #[inline]
    fn pursuit_bound(&mut self) -> f64 {
        if self.plb.is_nan() || self.plb < 0.0 {
            self.plb = self.pd[0].hypot(self.pd[1]);
        }
        self.plb
    }
}

const NO_CHILD: Child = Child {
    u: 0,
    x: [0.0; 6],
    zl: 0,
    g: 0.0,
    f: 0.0,
    pd: [0.0; 2],
    plb: -1.0,
};

/// The branch-and-bound planner; its buffers are reused across solves.
pub struct BranchAndBound {
    settings: BnbSettings,
    ws: Workspace,
    /// The lattice of the last solve and the largest force it was built for.
    lattice: Option<(f64, Lattice)>,
    /// Pairs per axis before the reachable sets fall back to intervals
    /// ([`AXIS_CAP`]; smaller in tests, to exercise the fallback).
    axis_cap: usize,
}

/// The children's geometry of one node (the node being expanded; see
/// [`Workspace::geometry`]). A child's state differs from its siblings' only in
/// the velocity, per axis a function of that axis's control level.
#[derive(Default)]
struct Geometry {
    /// The node's next position (every child's position part) and whether it
    /// passes the state limits that do not involve the velocity.
    p: [f64; 3],
    p_ok: bool,
    /// Per axis and level: the child's velocity, whether it keeps its limit,
    /// and the child's next position on that axis.
    v: [[f64; MAX_LEVELS]; 3],
    v_ok: [[bool; MAX_LEVELS]; 3],
    q: [[f64; MAX_LEVELS]; 3],
    /// Per vertical level: footprint half extents and own noise variance.
    ext: [(f64, f64); MAX_LEVELS],
    r2: [f64; MAX_LEVELS],
    /// `|m_a − q_a|` per axis `a ∈ {x, y}`, level and target: `(a·L_max + l)·C + j`.
    d: Vec<f64>,
    /// With `expected` visibility: the mass of target `j`'s predicted Gaussian
    /// inside the footprint along axis `a`, for the child's level `l` on that
    /// axis and vertical level `lz`, at `((a·L + l)·L + lz)·C + j`, and
    /// the detection probability per vertical level.
    mass: Vec<f64>,
    pz: [f64; MAX_LEVELS],
    /// `mass` entries are computed on first use (a target far from the
    /// footprints along x needs no y mass) and valid while their stamp is the
    /// node's `epoch`.
    mass_stamp: Vec<u32>,
    epoch: u32,
    /// The step the masses are for, and the lattice's levels (their stride).
    s: usize,
    levels: usize,
}

impl Geometry {
    /// The footprint mass of target `j` along axis `a` for axis level `l` and
    /// vertical level `lz` (see `mass`), computed on first use.
    #[inline]
    fn mass(&mut self, ev: &Evaluator, c: usize, a: usize, l: usize, lz: usize, j: usize) -> f64 {
        let key = ((a * self.levels + l) * self.levels + lz) * c + j;
        if self.mass_stamp[key] != self.epoch {
            let half = if a == 0 {
                self.ext[lz].0
            } else {
                self.ext[lz].1
            };
            let d = self.d[(a * MAX_LEVELS + l) * c + j];
            self.mass[key] = interval_mass(d, half, ev.spread(self.s, j)[a]);
            self.mass_stamp[key] = self.epoch;
        }
        self.mass[key]
    }
}

/// Flat, reusable search buffers (`K` depths, `C` targets, `n` controls, `L` levels).
#[derive(Default)]
struct Workspace {
    /// Posteriors of the current path: `(K + 1)·C`, step-major.
    covs: Vec<Matrix4<f64>>,
    /// State of the node at each depth.
    states: Vec<UavState>,
    /// Cost of the node at each depth.
    g: Vec<f64>,
    /// Control indices of the current path.
    path: Vec<u32>,
    /// Control indices of the incumbent.
    best: Vec<u32>,
    /// Per depth: the children's shared prediction `P⁻` (`K·C`).
    pminus: Vec<Matrix4<f64>>,
    /// Per depth: traces of `P⁻`.
    pminus_tr: Vec<f64>,
    /// Per depth, vertical level and target: the own update (`K·L·C`).
    upd: Vec<Matrix4<f64>>,
    upd_tr: Vec<f64>,
    /// Whether the cached update is computed.
    upd_ok: Vec<bool>,
    /// Per depth, posterior choice (`P⁻` or one of the `L` updates) and target:
    /// the first step of the children's bound, predicted (`K·(L + 1)·C`).
    first: Vec<Matrix4<f64>>,
    first_tu: Vec<TraceUpd>,
    first_ok: Vec<bool>,
    /// Per depth: generated children (`K·n`).
    kids: Vec<Child>,
    n_kids: Vec<usize>,
    /// Per depth and child: which targets the child observes (`K·n·C`).
    obs: Vec<bool>,
    /// Per depth: children sorted by `f`.
    order: Vec<u32>,
    cursor: Vec<usize>,
    /// Bound scratch (`C`).
    lb: Vec<Matrix4<f64>>,
    /// Reachable sets of the children being bounded.
    tables: Tables,
    /// Lattice indices tried for the last control (zero first).
    last_order: Vec<u32>,
    /// Whether each lattice control passes the control limit.
    u_ok: Vec<bool>,
    /// Per depth: `TraceUpd` of `P⁻` (`K·C`).
    pm_tu: Vec<TraceUpd>,
    /// Per depth: where in `first` the parent cached this node's `P⁻` (`K·C`).
    pm_src: Vec<u32>,
    /// Leaf-group scratch (`C`): the seen-by-y cost.
    pm_seen: Vec<f64>,
    /// Geometry of the children of the node being expanded.
    geo: Geometry,
    /// `expected` visibility: per depth, vertical level and target, the gain
    /// term `K C P⁻` of the own update (`K·L·C`).
    dmat: Vec<Matrix4<f64>>,
    dmat_ok: Vec<bool>,
    /// `expected` visibility: per depth and child, the weight γ of each
    /// target's own update (`K·n·C`; replaces `obs`).
    gam: Vec<f64>,
    /// `expected` visibility: per depth and child, each target's prediction
    /// to the child's first bound step (the node's `P⁻` once it is expanded).
    kid_pred: Vec<Matrix4<f64>>,
    kid_pred_tu: Vec<TraceUpd>,
}

impl BranchAndBound {
    pub fn new(settings: BnbSettings) -> BranchAndBound {
        BranchAndBound {
            settings,
            ws: Workspace::default(),
            lattice: None,
            axis_cap: AXIS_CAP,
        }
    }
}

/// Per-solve constants.
struct Ctx<'a, 'p> {
    ev: &'a Evaluator<'p>,
    lattice: &'a Lattice,
    budget: &'a Budget,
    k: usize,
    c: usize,
    n: usize,
    levels: usize,
    /// The distinct `γ·u` of the lattice per axis (`levels` of them).
    gu: [[f64; MAX_LEVELS]; 3],
    /// Velocity limits per axis (with the evaluator's tolerance).
    v_max: [f64; 3],
    /// Position limits per axis: world box, altitude floor and ceiling.
    p_lo: [f64; 3],
    p_hi: [f64; 3],
    /// Pairs per axis before [`Axis`] falls back to intervals.
    axis_cap: usize,
    /// `expected` visibility (see "Expected visibility" in the module docs).
    expected: bool,
    /// The `irf` objective (see "The objective under clutter" in the module docs).
    irf: bool,
}

impl<'a, 'p> Ctx<'a, 'p> {
    fn new(ev: &'a Evaluator<'p>, lattice: &'a Lattice, budget: &'a Budget, levels: usize) -> Self {
        let uav = &ev.problem.uav;
        let gamma = uav.gamma();
        // Lattice index = (ix·L + iy)·L + iz (lexicographic), so the levels of
        // axis a are read at strides L², L and 1.
        let mut gu = [[0.0; MAX_LEVELS]; 3];
        let strides = [levels * levels, levels, 1];
        for (a, row) in gu.iter_mut().enumerate() {
            for (l, g) in row.iter_mut().enumerate().take(levels) {
                *g = gamma * lattice.controls[l * strides[a]][a];
            }
        }
        let (vxy, vz) = (uav.max_speed_xy + LIMIT_TOL, uav.max_speed_z + LIMIT_TOL);
        let w = uav.world_half_width;
        Ctx {
            ev,
            lattice,
            budget,
            k: ev.horizon(),
            c: ev.n_targets(),
            n: lattice.len(),
            levels,
            gu,
            v_max: [vxy, vxy, vz],
            p_lo: [-w, -w, uav.min_altitude - LIMIT_TOL],
            p_hi: [w, w, uav.max_altitude + LIMIT_TOL],
            axis_cap: AXIS_CAP,
            expected: ev.expected_visibility(),
            irf: ev.irf_table().is_some(),
        }
    }
}

/// Search counters and incumbent.
struct Tally {
    best_cost: f64,
    /// Pursuit distance of the incumbent (the tie-break of equal J).
    best_pursuit: f64,
    nodes: u64,
    evaluations: u64,
    out_of_time: bool,
}

impl Tally {
    #[inline]
    fn tick(&mut self, budget: &Budget) {
        self.nodes += 1;
        if self.nodes.is_multiple_of(CLOCK_EVERY) && budget.expired() {
            self.out_of_time = true;
        }
    }

    /// Before a child is scored: whether the work budget allows it (else the
    /// search stops).
    #[inline]
    fn affords(&mut self, budget: &Budget) -> bool {
        if budget.spent(self.evaluations) {
            self.out_of_time = true;
        }
        !self.out_of_time
    }
}

/// `a < b`; false if either is NaN (a NaN cost never improves, a NaN bound
/// never prunes).
#[inline]
fn below(a: f64, b: f64) -> bool {
    a < b
}

/// `a ≤ b`; false if either is NaN.
#[inline]
fn within(a: f64, b: f64) -> bool {
    a <= b
}

#[inline]
fn next_position(x: &UavState, dt: f64) -> [f64; 3] {
    [x[0] + dt * x[3], x[1] + dt * x[4], x[2] + dt * x[5]]
}

/// Smallest planning noise variance `R(z)` over `z ∈ [a, b]`: `σ(z)` is monotone
/// between the breakpoints of `p(z)` and zero, so the minimum is at one of them.
#[inline]
fn min_r2(problem: &Problem, a: f64, b: f64) -> f64 {
    let s = &problem.sensor;
    let mut best = problem.r2(a).min(problem.r2(b));
    for z in [s.alpha1, s.alpha2, 0.0] {
        if z > a && z < b {
            best = best.min(problem.r2(z));
        }
    }
    best
}

/// Relative padding of the bound's `q₂` (guards the bound against rounding).
const IRF_PAD: f64 = 1e-9;

/// With the `irf` objective, an upper bound of the `q₂` of an observation of
/// the prediction `p` (or of any prediction above it) at any altitude at or
/// above `z_lo` with noise at least `r2`: `q₂` increases in `P_D = p(z)`,
/// which does not increase in `z`, and decreases in `λ·V_gate`, which
/// increases in `r²` and in `P` (Loewner order).
#[inline]
fn irf_bound(ev: &Evaluator, z_lo: f64, r2: f64, p: &Matrix4<f64>) -> f64 {
    (ev.irf_reduction(z_lo, r2, p) * (1.0 + IRF_PAD)).min(1.0)
}

/// With the `irf` objective, the bound covariance of an observation of `p`
/// with noise `r2` and weight `q` (`P − q·K C P`), or `U(P, r²)` with `known`.
#[inline]
fn bound_update(cx: &Ctx, p: &Matrix4<f64>, r2: f64, q: f64) -> Matrix4<f64> {
    let kf = &cx.ev.problem.kalman;
    if cx.irf {
        apply_gain(p, &kf.gain_term(p, r2), q)
    } else {
        kf.update_cov(p, r2)
    }
}

/// With `expected` visibility, a lower bound of `tr(P − γ'·K C P)` over every
/// `γ' ≤ gamma` and noise `r'² ≥ r2`: `tr P − γ·(tr P − tr U(P, r²))`, lowered
/// by a few ulps of `tr P` (exact `tr P` when `gamma` is 0).
#[inline]
fn expected_trace_bound(tu: &TraceUpd, gamma: f64, r2: f64) -> f64 {
    if gamma > 0.0 {
        let g = gamma.min(1.0);
        (tu.tr - g * (tu.tr - tu.eval(r2)) - TRACE_SLACK * tu.tr).min(tu.tr)
    } else {
        tu.tr
    }
}

/// `tr U(P, r²)` as a function of `r²` for a fixed `P`:
/// `tr P − tr((P_pp + r²I)⁻¹ (P²)_pp)` (`P_pp` the 2×2 position block), since
/// `tr(P Cᵀ S⁻¹ C P) = tr(S⁻¹ C P² Cᵀ)`.
#[derive(Debug, Clone, Copy, Default)]
struct TraceUpd {
    tr: f64,
    a: [f64; 3],
    m: [f64; 3],
}

impl TraceUpd {
    #[inline]
    fn new(p: &Matrix4<f64>) -> TraceUpd {
        let (mut m00, mut m01, mut m11) = (0.0, 0.0, 0.0);
        for i in 0..4 {
            m00 += p[(0, i)] * p[(i, 0)];
            m01 += p[(0, i)] * p[(i, 1)];
            m11 += p[(1, i)] * p[(i, 1)];
        }
        TraceUpd {
            tr: p.trace(),
            a: [p[(0, 0)], 0.5 * (p[(0, 1)] + p[(1, 0)]), p[(1, 1)]],
            m: [m00, m01, m11],
        }
    }

    /// [`TraceUpd::eval`] lowered by a few ulps of `tr P`: the closed form and
    /// the trace of the filter's updated matrix round differently, and a bound
    /// must not exceed the latter.
    #[inline]
    fn eval_below(&self, r2: f64) -> f64 {
        self.eval(r2) - TRACE_SLACK * self.tr
    }

    #[inline]
    fn eval(&self, r2: f64) -> f64 {
        let (s00, s01, s11) = (self.a[0] + r2, self.a[1], self.a[2] + r2);
        let det = s00 * s11 - s01 * s01;
        self.tr - (s11 * self.m[0] - 2.0 * s01 * self.m[1] + s00 * self.m[2]) / det
    }
}

/// Most (position, velocity) pairs one axis of [`Reach`] enumerates before it
/// falls back to intervals.
const AXIS_CAP: usize = 81;

/// What one axis of the agent can reach: while small, the exact set of
/// (position at the next step, velocity) pairs of the feasible per-axis lattice
/// paths; past [`AXIS_CAP`] pairs, the hull intervals of both. Two buffers, so a
/// step writes the new pairs without copying the old ones.
#[derive(Clone)]
struct Axis {
    n: usize,
    cur: usize,
    p: [[f64; AXIS_CAP]; 2],
    v: [[f64; AXIS_CAP]; 2],
    hull: bool,
    plo: f64,
    phi: f64,
    vlo: f64,
    vhi: f64,
}

impl Default for Axis {
    fn default() -> Self {
        Axis {
            n: 0,
            cur: 0,
            p: [[0.0; AXIS_CAP]; 2],
            v: [[0.0; AXIS_CAP]; 2],
            hull: false,
            plo: 0.0,
            phi: 0.0,
            vlo: 0.0,
            vhi: 0.0,
        }
    }
}

impl Axis {
    #[inline]
    fn reset(&mut self, p: f64, v: f64) {
        self.n = 1;
        self.cur = 0;
        self.p[0][0] = p;
        self.v[0][0] = v;
        self.hull = false;
    }

    #[inline]
    fn positions(&self) -> &[f64] {
        &self.p[self.cur][..self.n]
    }

    /// One step of `v' = ρv + γu`, `p' = p + δt·v'` for every lattice level `γu`,
    /// dropping what breaks `|v'| ≤ v_max` or `p' ∈ [p_lo, p_hi]`; `false` if
    /// nothing is left. The float operations are those of
    /// [`crate::model::uav::UavModel::step`], so the pairs are the very values a
    /// lattice path produces.
    fn step(&mut self, cx: &Ctx, a: usize) -> bool {
        let uav = &cx.ev.problem.uav;
        let (rho, dt) = (uav.drag, uav.dt);
        let gu = &cx.gu[a][..cx.levels];
        let (vmax, p_lo, p_hi, cap) = (cx.v_max[a], cx.p_lo[a], cx.p_hi[a], cx.axis_cap);
        if !self.hull && self.n * gu.len() > cap {
            self.hull = true;
            let (ps, vs) = (&self.p[self.cur][..self.n], &self.v[self.cur][..self.n]);
            self.plo = ps.iter().fold(f64::INFINITY, |a, &b| a.min(b));
            self.phi = ps.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b));
            self.vlo = vs.iter().fold(f64::INFINITY, |a, &b| a.min(b));
            self.vhi = vs.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b));
        }
        if self.hull {
            // Union over the levels of [ρ·V + γu] ∩ [−v_max, v_max], then its hull.
            let (r0, r1) = (rho * self.vlo, rho * self.vhi);
            let (r0, r1) = (r0.min(r1), r0.max(r1));
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for &g in gu {
                let (a, b) = ((r0 + g).max(-vmax), (r1 + g).min(vmax));
                if a <= b {
                    lo = lo.min(a);
                    hi = hi.max(b);
                }
            }
            self.vlo = lo;
            self.vhi = hi;
            let (d0, d1) = (dt * lo, dt * hi);
            self.plo = (self.plo + d0.min(d1)).max(p_lo);
            self.phi = (self.phi + d0.max(d1)).min(p_hi);
            // NaN-safe emptiness test.
            return lo <= hi && self.plo <= self.phi;
        }
        let (from, to) = (self.cur, 1 - self.cur);
        let [p0, p1] = &mut self.p;
        let [v0, v1] = &mut self.v;
        let (old_p, new_p) = if from == 0 { (&*p0, p1) } else { (&*p1, p0) };
        let (old_v, new_v) = if from == 0 { (&*v0, v1) } else { (&*v1, v0) };
        let mut n = 0;
        for i in 0..self.n {
            for &g in gu {
                let v = rho * old_v[i] + g;
                if !within(v.abs(), vmax) {
                    continue;
                }
                let p = old_p[i] + dt * v;
                if !(p >= p_lo && p <= p_hi) {
                    continue;
                }
                new_p[n] = p;
                new_v[n] = v;
                n += 1;
            }
        }
        self.n = n;
        self.cur = to;
        n > 0
    }

    /// Smallest distance from `m` to a reachable position.
    #[inline]
    fn distance(&self, m: f64) -> f64 {
        if self.hull {
            (self.plo - m).max(m - self.phi).max(0.0)
        } else {
            self.positions()
                .iter()
                .fold(f64::INFINITY, |d, &p| d.min((m - p).abs()))
        }
    }
}

/// Most lattice levels per axis (see [`LatticeSettings::validate`]).
const MAX_LEVELS: usize = 9;

/// What the children of one node can reach at each bound step, per axis and per
/// level of that axis's control. The lattice is a product of per-axis levels,
/// and the dynamics and the velocity, altitude and world limits are per axis
/// (MODEL.md §3, §8), so the positions a child's feasible continuations reach
/// at step `s` are the product of three per-axis sets that depend only on the
/// child's level on that axis (only the separation constraint is ignored). The
/// tables keep, per step, the distance from every target's predicted mean to the
/// x and y sets, and the z set sorted with the suffix minima of `R(z)`.
#[derive(Default)]
struct Tables {
    /// First bound step and number of steps.
    first: usize,
    steps: usize,
    built: [bool; 3 * MAX_LEVELS],
    feasible: [bool; 3 * MAX_LEVELS],
    /// Least altitude at which a camera over the axis set can hold the mean of
    /// target `j` in view along that axis (distance / tan of the half angle), at
    /// `((a·MAX_LEVELS + l)·K + i)·C + j`, `a ∈ {x, y}`.
    need: Vec<f64>,
    /// The distance itself (same index), for `expected` visibility.
    dist: Vec<f64>,
    /// `(l·K + i)·AXIS_CAP + r`: sorted reachable altitudes and suffix minima of `R`.
    zs: Vec<f64>,
    zr2: Vec<f64>,
    /// `l·K + i`: number of altitudes, or `None` for an interval (hull) step.
    zn: Vec<Option<usize>>,
    zh: Vec<(f64, f64)>,
    /// Per axis `a ∈ {x, y}` and level: distance from the pursuit point to the
    /// axis set at step K ([`Evaluator::pursuit`]).
    pursuit: [f64; 2 * MAX_LEVELS],
    axis: Axis,
    /// `expected` visibility: the bound's per-axis footprint masses, cached per
    /// (axis, axis level, vertical level, bound step, target) and valid while
    /// their stamp is the current `epoch` (one per [`Tables::start`]).
    bmass: Vec<f64>,
    bmass_stamp: Vec<u32>,
    epoch: u32,
}

impl Tables {
    fn prepare(&mut self, k: usize, c: usize, levels: usize, expected: bool) {
        self.need.resize(2 * MAX_LEVELS * k * c, 0.0);
        // Vertical sets are indexed `l·K + i` with `l < levels`.
        self.zs.resize(levels * k * AXIS_CAP, 0.0);
        self.zr2.resize(levels * k * AXIS_CAP, 0.0);
        self.zn.resize(levels * k, None);
        self.zh.resize(levels * k, (0.0, 0.0));
        if expected {
            self.dist.resize(2 * MAX_LEVELS * k * c, 0.0);
            self.bmass.resize(2 * levels * levels * k * c, 0.0);
            self.bmass_stamp.resize(2 * levels * levels * k * c, 0);
        }
    }

    /// Forgets every axis set; the next bound steps are `first … K`.
    fn start(&mut self, first: usize, k: usize) {
        self.first = first;
        self.steps = (k + 1).saturating_sub(first);
        self.built = [false; 3 * MAX_LEVELS];
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            // Wrapped: forget every stamp rather than trust an old one.
            self.bmass_stamp.fill(0);
            self.epoch = 1;
        }
    }

    /// Builds the sets of axis `a`, level `l`, from the per-axis position at step
    /// `first − 1` and velocity at `first − 2`.
    fn build(&mut self, cx: &Ctx, a: usize, l: usize, p: f64, v: f64) {
        let (ev, c, k) = (cx.ev, cx.c, cx.k);
        let problem = ev.problem;
        self.built[a * MAX_LEVELS + l] = true;
        self.feasible[a * MAX_LEVELS + l] = false;
        self.axis.reset(p, v);
        for i in 0..self.steps {
            if !self.axis.step(cx, a) {
                return;
            }
            let s = self.first + i;
            if a < 2 {
                let tan = if a == 0 {
                    problem.sensor.tan_half_x
                } else {
                    problem.sensor.tan_half_y
                };
                if s == k {
                    self.pursuit[a * MAX_LEVELS + l] =
                        ev.pursuit_point().map_or(0.0, |q| self.axis.distance(q[a]));
                }
                for j in 0..c {
                    let d = self.axis.distance(ev.predicted_mean(s, j)[a]);
                    if cx.expected {
                        self.dist[((a * MAX_LEVELS + l) * k + i) * c + j] = d;
                    }
                    // In view at altitude z only if d ≤ z·tan: z ≥ d/tan.
                    self.need[((a * MAX_LEVELS + l) * k + i) * c + j] = if tan > 0.0 {
                        d / tan
                    } else {
                        f64::NEG_INFINITY
                    };
                }
            } else if self.axis.hull {
                let pad = |v: f64| BOX_PAD * (1.0 + v.abs());
                let (lo, hi) = (self.axis.plo, self.axis.phi);
                self.zn[l * k + i] = None;
                self.zh[l * k + i] = (lo - pad(lo), hi + pad(hi));
            } else {
                let n = self.axis.n;
                let base = (l * k + i) * AXIS_CAP;
                let zs = &mut self.zs[base..base + n];
                zs.copy_from_slice(self.axis.positions());
                zs.sort_unstable_by(f64::total_cmp);
                let mut m = f64::INFINITY;
                for r in (0..n).rev() {
                    m = m.min(problem.r2(zs[r]));
                    self.zr2[base + r] = m;
                }
                self.zn[l * k + i] = Some(n);
            }
        }
        self.feasible[a * MAX_LEVELS + l] = true;
    }

    #[inline]
    fn feasible(&self, lv: [usize; 3]) -> bool {
        (0..3).all(|a| self.feasible[a * MAX_LEVELS + lv[a]])
    }

    /// The per-axis distances from the pursuit point to what the continuations
    /// by levels `lv` reach at step K. They are the exact `|p − q|` of an
    /// enumerated position or an interval end (rounding is monotone), so their
    /// `hypot` never exceeds a plan's computed pursuit distance.
    #[inline]
    fn pursuit_distances(&self, lv: [usize; 3]) -> [f64; 2] {
        [self.pursuit[lv[0]], self.pursuit[MAX_LEVELS + lv[1]]]
    }

    /// The smallest noise variance with which a camera at a position reachable at
    /// bound step `i` by levels `lv` observes target `j`, or `None` if none does.
    #[inline]
    fn best_r2(&self, cx: &Ctx, lv: [usize; 3], i: usize, j: usize) -> Option<f64> {
        let (c, k) = (cx.c, cx.k);
        let problem = cx.ev.problem;
        // A hair of slack so that rounding can only weaken the bound.
        let need = self.need[(lv[0] * k + i) * c + j]
            .max(self.need[((MAX_LEVELS + lv[1]) * k + i) * c + j])
            * (1.0 - BOX_PAD);
        let q = lv[2] * k + i;
        match self.zn[q] {
            Some(n) => {
                let zs = &self.zs[q * AXIS_CAP..q * AXIS_CAP + n];
                let r = zs.iter().position(|&z| !below(z, need)).unwrap_or(n);
                (r < n).then(|| self.zr2[q * AXIS_CAP + r])
            }
            None => {
                let (lo, hi) = self.zh[q];
                let a = lo.max(need);
                (a <= hi).then(|| min_r2(problem, a, hi))
            }
        }
    }
}

impl Tables {
    /// The lowest altitude the continuations by levels `lv` reach at bound
    /// step `i` (where `p(z)` is largest).
    #[inline]
    fn z_low(&self, cx: &Ctx, lv: [usize; 3], i: usize) -> f64 {
        let q = lv[2] * cx.k + i;
        match self.zn[q] {
            Some(_) => self.zs[q * AXIS_CAP],
            None => self.zh[q].0,
        }
    }

    /// The bound's weight of an observation of target `j` at bound step `i`
    /// of the bound prediction `p` with least noise `r2`: 1 with `known`,
    /// an upper bound of `q₂` with `irf` ([`irf_bound`]).
    #[inline]
    fn seen_weight(&self, cx: &Ctx, lv: [usize; 3], i: usize, r2: f64, p: &Matrix4<f64>) -> f64 {
        if cx.irf {
            irf_bound(cx.ev, self.z_low(cx, lv, i), r2, p)
        } else {
            1.0
        }
    }

    /// With `expected` visibility: an upper bound of the weight γ of target
    /// `j`'s own update at bound step `i` from any position the continuations
    /// by levels `lv` reach, and the least noise variance there. `γ = p(z)·mass`,
    /// with `p` non-increasing in `z` and the footprint mass non-increasing in
    /// the distance and non-decreasing in the footprint (so in `z`): the bound
    /// takes `p` at the lowest altitude, the footprint at the highest and the
    /// nearest position per axis (padded against rounding). With a correlated
    /// position block the rectangle mass is bounded by the smaller marginal.
    fn expected_bound(
        &mut self,
        cx: &Ctx,
        lv: [usize; 3],
        i: usize,
        j: usize,
        lp: &Matrix4<f64>,
    ) -> (f64, f64) {
        let (c, k) = (cx.c, cx.k);
        let ev = cx.ev;
        let problem = ev.problem;
        let q = lv[2] * k + i;
        let (z_lo, z_hi, r2) = match self.zn[q] {
            Some(n) => {
                let zs = &self.zs[q * AXIS_CAP..q * AXIS_CAP + n];
                (zs[0], zs[n - 1], self.zr2[q * AXIS_CAP])
            }
            None => {
                let (lo, hi) = self.zh[q];
                (lo, hi, min_r2(problem, lo, hi))
            }
        };
        let s = self.first + i;
        let sp = ev.spread(s, j);
        let (lx, ly) = problem.sensor.half_extent(z_hi);
        let grow = |l: f64| l + BOX_PAD * (1.0 + l.abs());
        let shrink = |d: f64| (d * (1.0 - BOX_PAD)).max(0.0);
        let mut axis_mass = |a: usize, half: f64| {
            let key = (((a * cx.levels + lv[a]) * cx.levels + lv[2]) * k + i) * c + j;
            if self.bmass_stamp[key] != self.epoch {
                let d = self.dist[((a * MAX_LEVELS + lv[a]) * k + i) * c + j];
                self.bmass[key] = interval_mass(shrink(d), grow(half), sp[a]);
                self.bmass_stamp[key] = self.epoch;
            }
            self.bmass[key]
        };
        let mx = axis_mass(0, lx);
        let my = axis_mass(1, ly);
        let mass = if sp[2] == 0.0 { mx * my } else { mx.min(my) };
        // Padded for rounding: relative, and absolute for the tails
        // `interval_mass` drops (each factor may be MASS_TOLERANCE low).
        // `p(z)` with `known`; with `irf` the weight is `mass·q₂` and
        // `q₂ ≤ irf_bound` at the lowest altitude and least noise.
        let factor = if cx.irf {
            irf_bound(ev, z_lo, r2, lp)
        } else {
            problem.sensor.p_detect(z_lo)
        };
        let gamma = (factor * (mass + 3.0 * MASS_TOLERANCE) * (1.0 + BOX_PAD)).min(1.0);
        (if mass > 0.0 { gamma } else { 0.0 }, r2)
    }
}

impl Workspace {
    /// With `expected` visibility, the weight γ of target `j`'s own update for
    /// the child of levels `lv` at `pos` (step `s`): the operations of
    /// [`crate::problem::expected_detection`] from the node's per-axis masses,
    /// so that it is the evaluator's γ bit for bit.
    #[inline]
    fn child_gamma(&mut self, cx: &Ctx, s: usize, lv: [usize; 3], pos: [f64; 3], j: usize) -> f64 {
        let (ev, c) = (cx.ev, cx.c);
        if cx.irf {
            // The evaluator's weight itself (`mass·q₂` of the node's prediction).
            let t = s - 2;
            return ev.irf_weight(s, j, pos, self.geo.r2[lv[2]], &self.pminus[t * c + j]);
        }
        if ev.spread(s, j)[2] != 0.0 {
            return ev.gamma(s, j, pos);
        }
        let geo = &mut self.geo;
        let [lx, ly, lz] = lv;
        let mx = geo.mass(ev, c, 0, lx, lz, j);
        if mx == 0.0 {
            // As `expected_detection`: no y mass is needed.
            return 0.0;
        }
        let my = geo.mass(ev, c, 1, ly, lz, j);
        geo.pz[lz] * (mx * my)
    }

    fn prepare(&mut self, k: usize, c: usize, n: usize, levels: usize, expected: bool) {
        self.covs.resize((k + 1) * c, Matrix4::zeros());
        self.states.resize(k, [0.0; 6]);
        self.g.resize(k, 0.0);
        self.path.resize(k, 0);
        self.best.resize(k, 0);
        self.pminus.resize(k * c, Matrix4::zeros());
        self.pminus_tr.resize(k * c, 0.0);
        self.upd.resize(k * levels * c, Matrix4::zeros());
        self.upd_tr.resize(k * levels * c, 0.0);
        self.upd_ok.resize(k * levels * c, false);
        self.first.resize(k * (levels + 1) * c, Matrix4::zeros());
        self.first_tu
            .resize(k * (levels + 1) * c, TraceUpd::default());
        self.first_ok.resize(k * (levels + 1) * c, false);
        self.kids.resize(k * n, NO_CHILD);
        self.n_kids.resize(k, 0);
        self.obs.resize(k * n * c, false);
        self.order.resize(k * n, 0);
        self.cursor.resize(k, 0);
        self.lb.resize(c, Matrix4::zeros());
        self.tables.prepare(k, c, levels, expected);
        self.pm_tu.resize(k * c, TraceUpd::default());
        self.pm_src.resize(k * c, 0);
        self.pm_seen.resize(c, 0.0);
        if expected {
            self.dmat.resize(k * levels * c, Matrix4::zeros());
            self.dmat_ok.resize(k * levels * c, false);
            // γ for the children of depths 0 … K − 2; predictions for the
            // children that get a bound (depths 0 … K − 3).
            self.gam.resize(k.saturating_sub(1) * n * c, 0.0);
            self.kid_pred
                .resize(k.saturating_sub(2) * n * c, Matrix4::zeros());
            self.kid_pred_tu
                .resize(k.saturating_sub(2) * n * c, TraceUpd::default());
        }
    }

    /// Scores a seed plan exactly as [`Evaluator::evaluate`] does (its
    /// primitives in its order, without its allocations) and makes it the
    /// incumbent if it is a feasible lattice sequence better than the current one.
    /// Needs the root ([`Workspace::root`]); overwrites the path buffers.
    fn try_seed(&mut self, cx: &Ctx, seed: &[Control], tally: &mut Tally) {
        let (ev, c, k) = (cx.ev, cx.c, cx.k);
        if seed.len() != k {
            return;
        }
        for (slot, u) in self.path.iter_mut().zip(seed) {
            let on_lattice = cx
                .lattice
                .controls
                .iter()
                .position(|l| (0..3).all(|a| (l[a] - u[a]).abs() <= 1e-9));
            let Some(i) = on_lattice else { return };
            *slot = i as u32;
        }
        // Step 1 does not depend on the controls: the root's, already scored.
        let mut x = self.states[0];
        let mut cost = self.g[0];
        for d in 0..k - 1 {
            let Ok(next) = ev.advance(d, &x, &cx.lattice.controls[self.path[d] as usize]) else {
                return;
            };
            x = next;
            let (head, tail) = self.covs.split_at_mut((d + 2) * c);
            let pos = next_position(&x, ev.problem.uav.dt);
            cost += ev.step_covs(d + 2, pos, &head[(d + 1) * c..], &mut tail[..c]);
            tally.evaluations += 1;
        }
        // The last control moves nothing within the horizon: the search's
        // choice for it (zero first), whatever the seed flew. Part of scoring
        // the seed, so an evaluation rather than search nodes.
        let nodes = tally.nodes;
        let last = self.last_control(cx, &x, tally);
        tally.nodes = nodes;
        tally.evaluations += 1;
        let Some(last) = last else {
            return;
        };
        self.path[k - 1] = last;
        let pursuit = ev.pursuit(next_position(&x, ev.problem.uav.dt));
        if cost.is_finite() && self.improves(tally, k - 1, last, cost, || pursuit, true) {
            tally.best_cost = cost;
            tally.best_pursuit = pursuit;
            self.best.copy_from_slice(&self.path);
        }
    }

    /// Whether a subtree or plan with objective (bound) `f`, pursuit distance
    /// (bound) `plb` and control prefix `path[..t] ++ [u]` may hold a plan
    /// preferred to the incumbent in the problem's order: J, then pursuit, then
    /// the lattice indices of the controls (the order `exhaustive` visits
    /// them in). With `strict`, `(f, plb)` are a complete plan's own values and
    /// an equal prefix is the incumbent itself, not an improvement. NaN never
    /// improves.
    #[inline]
    fn improves(
        &self,
        tally: &Tally,
        t: usize,
        u: u32,
        f: f64,
        plb: impl FnOnce() -> f64,
        strict: bool,
    ) -> bool {
        use std::cmp::Ordering::{Equal, Greater, Less};
        if f < tally.best_cost {
            return true;
        }
        // Only an exact tie of J can still be preferred (NaN and +∞ never are).
        if f != tally.best_cost || f == f64::INFINITY {
            return false;
        }
        match plb().partial_cmp(&tally.best_pursuit) {
            Some(Less) => true,
            Some(Equal) => match self.path[..t].cmp(&self.best[..t]) {
                Less => true,
                Greater => false,
                Equal if strict => u < self.best[t],
                Equal => u <= self.best[t],
            },
            _ => false,
        }
    }

    /// Tries the last control (depth `K − 1`) from `x`; returns its lattice index.
    fn last_control(&self, cx: &Ctx, x: &UavState, tally: &mut Tally) -> Option<u32> {
        let d = cx.k - 1;
        for &i in &self.last_order {
            tally.tick(cx.budget);
            if cx
                .ev
                .advance(d, x, &cx.lattice.controls[i as usize])
                .is_ok()
            {
                return Some(i);
            }
        }
        None
    }

    /// Lower bounds below child `slot` (control levels `lv`, state `x`, cost `g`)
    /// of the node at depth `t`: of the objective, `g` plus the steps `t + 3 … K`,
    /// and of the pursuit distance. The first bound step's prediction depends only
    /// on which of the node's shared posteriors the child holds, so it is cached
    /// per (posterior, target); the last step needs only the trace of the update,
    /// see [`TraceUpd`]. The step sums are added to `g` one step at a time, in
    /// the evaluator's order, so that where the bound is tight (no target can be
    /// seen) it is bit-identical to the objective and ties stay ties.
    fn child_bound(
        &mut self,
        cx: &Ctx,
        t: usize,
        slot: usize,
        lv: [usize; 3],
        x: &UavState,
        g: f64,
    ) -> (f64, [f64; 2]) {
        let (ev, c, k, levels) = (cx.ev, cx.c, cx.k, cx.levels);
        let problem = ev.problem;
        let kf = &problem.kalman;
        let p = next_position(x, problem.uav.dt);
        for a in 0..3 {
            if !self.tables.built[a * MAX_LEVELS + lv[a]] {
                self.tables.build(cx, a, lv[a], p[a], x[3 + a]);
            }
        }
        if !self.tables.feasible(lv) {
            return (f64::INFINITY, [f64::INFINITY; 2]);
        }
        let s = t + 3;
        let zl = lv[2];
        let mut h = 0.0;
        if cx.expected {
            for j in 0..c {
                let r = slot * c + j;
                let gamma = self.gam[r];
                let (p, tu) = if gamma > 0.0 {
                    let post = apply_gain(
                        &self.pminus[t * c + j],
                        &self.dmat[(t * levels + zl) * c + j],
                        gamma,
                    );
                    let p = ev.apply_other_updates(s, j, kf.predict_cov(&post));
                    (p, TraceUpd::new(&p))
                } else {
                    // Unobserved: the node's `P⁻` predicted, shared by such children.
                    let q = (t * (levels + 1)) * c + j;
                    if !self.first_ok[q] {
                        let p =
                            ev.apply_other_updates(s, j, kf.predict_cov(&self.pminus[t * c + j]));
                        self.first_tu[q] = TraceUpd::new(&p);
                        self.first[q] = p;
                        self.first_ok[q] = true;
                    }
                    (self.first[q], self.first_tu[q])
                };
                self.kid_pred[r] = p;
                self.kid_pred_tu[r] = tu;
                let (gmax, r2) = self.tables.expected_bound(cx, lv, 0, j, &p);
                if s == k {
                    h += expected_trace_bound(&tu, gmax, r2);
                } else {
                    self.lb[j] = if gmax > 0.0 {
                        apply_gain(&p, &kf.gain_term(&p, r2), gmax)
                    } else {
                        p
                    };
                    h += self.lb[j].trace();
                }
            }
            let mut f = g + h;
            if s < k {
                f = self.chain(cx, lv, 1, f);
            }
            return (f, self.tables.pursuit_distances(lv));
        }
        for j in 0..c {
            let o = if self.obs[slot * c + j] { 1 + zl } else { 0 };
            let q = (t * (levels + 1) + o) * c + j;
            if !self.first_ok[q] {
                let start = if o == 0 {
                    &self.pminus[t * c + j]
                } else {
                    &self.upd[(t * levels + zl) * c + j]
                };
                let p = ev.apply_other_updates(s, j, kf.predict_cov(start));
                self.first_tu[q] = TraceUpd::new(&p);
                self.first[q] = p;
                self.first_ok[q] = true;
            }
            let r2 = self.tables.best_r2(cx, lv, 0, j);
            let w = r2.map(|r| self.tables.seen_weight(cx, lv, 0, r, &self.first[q]));
            if s == k {
                h += match (r2, w) {
                    (Some(r), Some(w)) if cx.irf => expected_trace_bound(&self.first_tu[q], w, r),
                    (Some(r), _) => self.first_tu[q].eval_below(r),
                    _ => self.first_tu[q].tr,
                };
            } else {
                let p = match (r2, w) {
                    (Some(r), Some(w)) => bound_update(cx, &self.first[q], r, w),
                    _ => self.first[q],
                };
                h += p.trace();
                self.lb[j] = p;
            }
        }
        let mut f = g + h;
        if s < k {
            f = self.chain(cx, lv, 1, f);
        }
        (f, self.tables.pursuit_distances(lv))
    }

    /// `f` plus the lower bounds of the bound steps `from …` of the tables for
    /// levels `lv`, from the bound covariances in `lb` (the steps before done),
    /// added one step sum at a time.
    fn chain(&mut self, cx: &Ctx, lv: [usize; 3], from: usize, mut f: f64) -> f64 {
        let (ev, c, k) = (cx.ev, cx.c, cx.k);
        let kf = &ev.problem.kalman;
        for i in from..self.tables.steps {
            let s = self.tables.first + i;
            let mut h = 0.0;
            for j in 0..c {
                let mut p = ev.apply_other_updates(s, j, kf.predict_cov(&self.lb[j]));
                if cx.expected {
                    let (gamma, r2) = self.tables.expected_bound(cx, lv, i, j, &p);
                    if s == k {
                        h += expected_trace_bound(&TraceUpd::new(&p), gamma, r2);
                    } else {
                        if gamma > 0.0 {
                            p = apply_gain(&p, &kf.gain_term(&p, r2), gamma);
                        }
                        h += p.trace();
                        self.lb[j] = p;
                    }
                    continue;
                }
                let r2 = self.tables.best_r2(cx, lv, i, j);
                let w = r2.map(|r| self.tables.seen_weight(cx, lv, i, r, &p));
                if s == k {
                    h += match (r2, w) {
                        (Some(r), Some(w)) if cx.irf => {
                            expected_trace_bound(&TraceUpd::new(&p), w, r)
                        }
                        (Some(r), _) => TraceUpd::new(&p).eval_below(r),
                        _ => p.trace(),
                    };
                } else {
                    if let (Some(r), Some(w)) = (r2, w) {
                        p = bound_update(cx, &p, r, w);
                    }
                    h += p.trace();
                    self.lb[j] = p;
                }
            }
            f += h;
        }
        f
    }

    /// The children of a node at depth `K − 2` are complete, so they are scored
    /// by groups, best group first, and a group whose lower bound reaches the
    /// incumbent is never generated. For the children sharing an x level and a
    /// vertical level, the step-K cost is at least `g` plus, per target, the
    /// trace of the update at that altitude if some child of the group might see
    /// it (per-axis footprint test on the children's positions) and of the
    /// prediction otherwise. Returns the bounds by (x level, z level).
    fn leaf_bounds(
        &mut self,
        cx: &Ctx,
        t: usize,
        v_ok: &[[bool; MAX_LEVELS]; 3],
    ) -> [[f64; MAX_LEVELS]; MAX_LEVELS] {
        let (ev, c, levels) = (cx.ev, cx.c, cx.levels);
        let problem = ev.problem;
        let s = t + 2;
        let g0 = self.g[t];
        let mut bounds = [[f64::INFINITY; MAX_LEVELS]; MAX_LEVELS];
        // The children's next positions per axis and level.
        let q = self.geo.q;
        let widen = |l: f64| l + BOX_PAD * (1.0 + l.abs());
        if cx.expected {
            let geo = &mut self.geo;
            // Per target, the largest y mass over the y levels, on first need.
            let my_max = &mut self.pm_seen;
            for iz in (0..levels).filter(|&l| v_ok[2][l]) {
                let r2 = geo.r2[iz];
                my_max.fill(f64::NAN);
                for ix in (0..levels).filter(|&l| v_ok[0][l]) {
                    let mut step = 0.0;
                    #[allow(clippy::needless_range_loop)] // j indexes the masses and pm_tu too
                    for j in 0..c {
                        let mx = geo.mass(ev, c, 0, ix, iz, j);
                        let gamma = if mx == 0.0 {
                            0.0
                        } else {
                            if my_max[j].is_nan() {
                                // The largest y mass of the group's children is at
                                // the nearest y level (the mass falls with the
                                // distance): one mass, padded for rounding.
                                let d = (0..levels)
                                    .filter(|&l| v_ok[1][l])
                                    .map(|l| geo.d[(MAX_LEVELS + l) * c + j])
                                    .fold(f64::INFINITY, f64::min);
                                let m = interval_mass(d, geo.ext[iz].1, ev.spread(s, j)[1]);
                                my_max[j] = if m > 0.0 {
                                    ((m + MASS_TOLERANCE) * (1.0 + BOX_PAD)).min(1.0)
                                } else {
                                    0.0
                                };
                            }
                            let my = my_max[j];
                            // The children's γ is `p·(m_x·m_y)`; the same operations on
                            // an upper bound of `m_y` bound it (rounding is monotone).
                            // With `irf` the weight is `mass·q₂`, `q₂` exact
                            // at the group's altitude.
                            let f = if cx.irf {
                                ev.irf_reduction(geo.q[2][iz], r2, &self.pminus[t * c + j])
                            } else {
                                geo.pz[iz]
                            };
                            if ev.spread(s, j)[2] == 0.0 {
                                f * (mx * my)
                            } else {
                                f * mx.min(my)
                            }
                        };
                        step += expected_trace_bound(&self.pm_tu[t * c + j], gamma, r2);
                    }
                    bounds[ix][iz] = g0 + step;
                }
            }
            return bounds;
        }
        for iz in (0..levels).filter(|&l| v_ok[2][l]) {
            let z = q[2][iz];
            let (lx, ly) = problem.sensor.half_extent(z);
            let (lx, ly) = (widen(lx), widen(ly));
            let r2 = problem.r2(z);
            for j in 0..c {
                let m = ev.predicted_mean(s, j);
                let tr = self.pminus_tr[t * c + j];
                let seen_y = (0..levels).any(|l| v_ok[1][l] && (m[1] - q[1][l]).abs() <= ly);
                self.pm_seen[j] = if seen_y && cx.irf {
                    // The children's weight `q₂` at this altitude, exactly.
                    let w = ev.irf_reduction(z, r2, &self.pminus[t * c + j]);
                    expected_trace_bound(&self.pm_tu[t * c + j], w, r2).min(tr)
                } else if seen_y {
                    self.pm_tu[t * c + j].eval_below(r2).min(tr)
                } else {
                    tr
                };
            }
            for ix in (0..levels).filter(|&l| v_ok[0][l]) {
                // Summed as a child's cost is (`g0 + Σ_j`), so that a group
                // that sees nothing is bounded by exactly its cost.
                let mut step = 0.0;
                for j in 0..c {
                    let m = ev.predicted_mean(s, j);
                    step += if (m[0] - q[0][ix]).abs() <= lx {
                        self.pm_seen[j]
                    } else {
                        self.pminus_tr[t * c + j]
                    };
                }
                bounds[ix][iz] = g0 + step;
            }
        }
        bounds
    }

    /// Scores the complete children of the node at depth `t = K − 2` group by
    /// group ([`Workspace::leaf_bounds`]); the cheapest one with a feasible last
    /// control becomes the incumbent.
    fn expand_leaves(
        &mut self,
        cx: &Ctx,
        t: usize,
        v_ok: &[[bool; MAX_LEVELS]; 3],
        tally: &mut Tally,
    ) {
        let levels = cx.levels;
        self.n_kids[t] = 0;
        self.cursor[t] = 0;
        let bounds = self.leaf_bounds(cx, t, v_ok);
        let mut groups = [(0.0, 0, 0); MAX_LEVELS * MAX_LEVELS];
        let mut n_groups = 0;
        for (ix, row) in bounds.iter().enumerate().take(levels) {
            for (iz, &b) in row.iter().enumerate().take(levels) {
                if v_ok[0][ix] && v_ok[2][iz] {
                    groups[n_groups] = (b, ix, iz);
                    n_groups += 1;
                }
            }
        }
        let groups = &mut groups[..n_groups];
        groups.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then((a.1, a.2).cmp(&(b.1, b.2))));
        for &(b, ix, iz) in groups.iter() {
            if !within(b, tally.best_cost) {
                break;
            }
            for (iy, &y_ok) in v_ok[1].iter().enumerate().take(levels) {
                let i = (ix * levels + iy) * levels + iz;
                tally.tick(cx.budget);
                if tally.out_of_time {
                    return;
                }
                if !(y_ok && self.u_ok[i]) {
                    continue;
                }
                if !tally.affords(cx.budget) {
                    return;
                }
                let Some((next, g)) = self.score_child(cx, t, t * cx.n, [ix, iy, iz]) else {
                    continue;
                };
                tally.evaluations += 1;
                if !within(g, tally.best_cost) {
                    continue;
                }
                let pursuit = || cx.ev.pursuit(next_position(&next, cx.ev.problem.uav.dt));
                if self.improves(tally, t, i as u32, g, pursuit, true) {
                    if let Some(last) = self.last_control(cx, &next, tally) {
                        tally.best_cost = g;
                        tally.best_pursuit = pursuit();
                        self.best[..t].copy_from_slice(&self.path[..t]);
                        self.best[t] = i as u32;
                        self.best[t + 1] = last;
                    }
                }
            }
        }
    }

    /// The children's geometry of the node at depth `t` ([`Geometry`]), with the
    /// float operations of [`crate::model::uav::UavModel::step`], its position
    /// update and [`crate::model::camera::Sensor::in_view`], so that
    /// [`Workspace::score_child`] decides exactly what [`Evaluator::advance`]
    /// and [`Evaluator::observes`] decide.
    fn geometry(&mut self, cx: &Ctx, t: usize) {
        let (ev, c, levels) = (cx.ev, cx.c, cx.levels);
        let problem = ev.problem;
        let uav = &problem.uav;
        let s = t + 2;
        let x = self.states[t];
        let geo = &mut self.geo;
        for a in 0..3 {
            geo.p[a] = x[a] + uav.dt * x[3 + a];
            for l in 0..levels {
                let v = uav.drag * x[3 + a] + cx.gu[a][l];
                geo.v[a][l] = v;
                geo.v_ok[a][l] = within(v.abs(), cx.v_max[a]);
                geo.q[a][l] = geo.p[a] + uav.dt * v;
            }
        }
        // `check_state`'s tests that do not involve the new velocity.
        geo.p_ok = geo.p.iter().all(|p| p.is_finite())
            && geo.p[2] >= uav.min_altitude - LIMIT_TOL
            && geo.p[2] <= uav.max_altitude + LIMIT_TOL;
        for l in 0..levels {
            geo.ext[l] = problem.sensor.half_extent(geo.q[2][l]);
            geo.r2[l] = problem.r2(geo.q[2][l]);
        }
        geo.d.resize(2 * MAX_LEVELS * c, 0.0);
        for j in 0..c {
            let m = ev.predicted_mean(s, j);
            for (a, (&ma, qa)) in m.iter().zip(&geo.q).enumerate() {
                for (l, &q) in qa.iter().enumerate().take(levels) {
                    geo.d[(a * MAX_LEVELS + l) * c + j] = (ma - q).abs();
                }
            }
        }
        if cx.expected {
            // The footprint mass factors per axis (the operations of
            // `expected_detection`), computed on first use: a new epoch.
            geo.levels = levels;
            let n = 2 * levels * levels * c;
            if geo.mass.len() < n {
                geo.mass.resize(n, 0.0);
                geo.mass_stamp.resize(n, 0);
            }
            geo.epoch = geo.epoch.wrapping_add(1);
            if geo.epoch == 0 {
                geo.mass_stamp.fill(0);
                geo.epoch = 1;
            }
            geo.s = s;
            for lz in 0..levels {
                geo.pz[lz] = problem.sensor.p_detect(geo.q[2][lz]);
            }
        }
    }

    /// Applies the control of levels `lv` to the node at depth `t`:
    /// [`Evaluator::advance`] from the node's [`Geometry`] (the control limit is
    /// checked once per solve, `u_ok`, and the velocity limits by the caller
    /// from `Geometry::v_ok`), then the check of the child's next position and
    /// the cost of that step, the operations of [`Evaluator::step_covs`] on the
    /// node's shared prediction and per-altitude updates. Writes which targets
    /// it sees to `obs[slot]`; returns the child's state and cost, or `None` if
    /// it is infeasible.
    fn score_child(
        &mut self,
        cx: &Ctx,
        t: usize,
        slot: usize,
        lv: [usize; 3],
    ) -> Option<(UavState, f64)> {
        let (ev, c, levels) = (cx.ev, cx.c, cx.levels);
        let problem = ev.problem;
        let s = t + 2;
        let geo = &self.geo;
        if !geo.p_ok {
            return None;
        }
        let [lx, ly, lz] = lv;
        let next = [
            geo.p[0],
            geo.p[1],
            geo.p[2],
            geo.v[0][lx],
            geo.v[1][ly],
            geo.v[2][lz],
        ];
        let pos = [geo.q[0][lx], geo.q[1][ly], geo.q[2][lz]];
        ev.check_position(s, pos).ok()?;
        if cx.expected {
            let r2 = geo.r2[lz];
            let mut total = 0.0;
            for j in 0..c {
                let gamma = self.child_gamma(cx, s, lv, pos, j);
                self.gam[slot * c + j] = gamma;
                total += if gamma > 0.0 {
                    let q = (t * levels + lz) * c + j;
                    if !self.dmat_ok[q] {
                        self.dmat[q] = problem.kalman.gain_term(&self.pminus[t * c + j], r2);
                        self.dmat_ok[q] = true;
                    }
                    apply_gain_trace(&self.pminus[t * c + j], &self.dmat[q], gamma)
                } else {
                    self.pminus_tr[t * c + j]
                };
            }
            return Some((next, self.g[t] + total));
        }
        let (hx, hy) = geo.ext[lz];
        let mut total = 0.0;
        for j in 0..c {
            let seen = geo.d[lx * c + j] <= hx && geo.d[(MAX_LEVELS + ly) * c + j] <= hy;
            self.obs[slot * c + j] = seen;
            total += if seen {
                let q = (t * levels + lz) * c + j;
                // The vertical control alone fixes pos[2] (the same float
                // operations for every child), so the update is shared.
                if !self.upd_ok[q] {
                    let pm = &self.pminus[t * c + j];
                    let p = if cx.irf {
                        // The evaluator's own update with `irf` (`mean`
                        // visibility: weight `q₂`, shared by the altitude).
                        let r2 = geo.r2[lz];
                        let w = ev.irf_reduction(geo.q[2][lz], r2, pm);
                        if w > 0.0 {
                            apply_gain(pm, &problem.kalman.gain_term(pm, r2), w)
                        } else {
                            *pm
                        }
                    } else {
                        problem.kalman.update_cov(pm, geo.r2[lz])
                    };
                    self.upd_tr[q] = p.trace();
                    self.upd[q] = p;
                    self.upd_ok[q] = true;
                }
                self.upd_tr[q]
            } else {
                self.pminus_tr[t * c + j]
            };
        }
        Some((next, self.g[t] + total))
    }

    /// Generates, scores and sorts the children of the node at depth `t`
    /// (`t ≤ K − 2`). Children at depth `K − 1` are complete and go to
    /// [`Workspace::expand_leaves`]; none is kept.
    fn expand(&mut self, cx: &Ctx, t: usize, tally: &mut Tally) {
        let (ev, c, n, levels) = (cx.ev, cx.c, cx.n, cx.levels);
        let problem = ev.problem;
        let kf = &problem.kalman;
        let s = t + 2;
        for j in 0..c {
            if t > 0 {
                // The parent bounded this node with the very same prediction
                // (`child_bound`'s first step): reuse it.
                let q = self.pm_src[t * c + j] as usize;
                let (p, tu) = if cx.expected {
                    (self.kid_pred[q], self.kid_pred_tu[q])
                } else {
                    (self.first[q], self.first_tu[q])
                };
                self.pminus_tr[t * c + j] = tu.tr;
                self.pminus[t * c + j] = p;
                self.pm_tu[t * c + j] = tu;
                continue;
            }
            let p = ev.apply_other_updates(s, j, kf.predict_cov(&self.covs[(t + 1) * c + j]));
            self.pminus_tr[t * c + j] = p.trace();
            if t + 2 == cx.k {
                self.pm_tu[t * c + j] = TraceUpd::new(&p);
            }
            self.pminus[t * c + j] = p;
        }
        self.upd_ok[t * levels * c..(t + 1) * levels * c].fill(false);
        if cx.expected {
            self.dmat_ok[t * levels * c..(t + 1) * levels * c].fill(false);
        }
        self.first_ok[t * (levels + 1) * c..(t + 1) * (levels + 1) * c].fill(false);
        let leaves = t + 2 == cx.k;
        // Per axis and level: does the new velocity keep its limit? The same
        // float operations and test as `UavModel::step` and `check_state`, so a
        // child skipped here is one `advance` rejects.
        self.geometry(cx, t);
        let v_ok = self.geo.v_ok;
        if leaves {
            self.expand_leaves(cx, t, &v_ok, tally);
            return;
        }
        self.tables.start(t + 3, cx.k);
        let mut count = 0;
        // Lattice index i = (ix·L + iy)·L + iz, counted along.
        let mut lv = [0, 0, usize::MAX];
        for i in 0..n {
            lv[2] = lv[2].wrapping_add(1);
            if lv[2] == levels {
                lv[2] = 0;
                lv[1] += 1;
                if lv[1] == levels {
                    lv[1] = 0;
                    lv[0] += 1;
                }
            }
            tally.tick(cx.budget);
            if tally.out_of_time {
                break;
            }
            if !(v_ok[0][lv[0]] && v_ok[1][lv[1]] && v_ok[2][lv[2]] && self.u_ok[i]) {
                continue;
            }
            if !tally.affords(cx.budget) {
                break;
            }
            let slot = t * n + count;
            let Some((next, g)) = self.score_child(cx, t, slot, lv) else {
                continue;
            };
            tally.evaluations += 1;
            // A bound equal to the incumbent's J may still hold a tie that the
            // pursuit distance or the lattice order prefers.
            if !within(g, tally.best_cost) {
                continue;
            }
            let (f, pd) = self.child_bound(cx, t, slot, lv, &next, g);
            tally.evaluations += 1;
            let plb = || pd[0].hypot(pd[1]);
            if !self.improves(tally, t, i as u32, f, plb, false) {
                continue;
            }
            self.kids[slot] = Child {
                u: i as u32,
                x: next,
                zl: lv[2] as u32,
                g,
                f,
                pd,
                plb: -1.0,
            };
            count += 1;
        }
        self.cursor[t] = 0;
        for (o, i) in self.order[t * n..t * n + count].iter_mut().zip(0u32..) {
            *o = i;
        }
        self.n_kids[t] = count;
    }

    /// Moves the best unexplored child of the node at depth `t` (least
    /// `(f, pursuit bound, u)`, the order [`Workspace::improves`] tests) to the
    /// cursor and returns it. A selection, not a sort: most siblings are pruned
    /// after the first one or two, so sorting them all would cost more.
    fn select_child(&mut self, t: usize, n: usize) -> usize {
        let (from, to) = (t * n + self.cursor[t], t * n + self.n_kids[t]);
        let mut best = from;
        for r in from + 1..to {
            let (a, b) = (self.order[r] as usize, self.order[best] as usize);
            if self.child_precedes(t * n + a, t * n + b) {
                best = r;
            }
        }
        self.order.swap(from, best);
        self.order[from] as usize
    }

    /// Whether child slot `a` comes before slot `b` in `(f, pursuit bound, u)`.
    #[inline]
    fn child_precedes(&mut self, a: usize, b: usize) -> bool {
        use std::cmp::Ordering::{Equal, Less};
        match self.kids[a].f.total_cmp(&self.kids[b].f) {
            Less => true,
            Equal => match self.kids[a]
                .pursuit_bound()
                .total_cmp(&self.kids[b].pursuit_bound())
            {
                Less => true,
                Equal => self.kids[a].u < self.kids[b].u,
                _ => false,
            },
            _ => false,
        }
    }

    /// Makes child `ci` of the node at depth `t` the node at depth `t + 1`.
    fn descend(&mut self, cx: &Ctx, t: usize, ci: usize) {
        let (c, n, levels) = (cx.c, cx.n, cx.levels);
        let kid = self.kids[t * n + ci];
        self.path[t] = kid.u;
        self.states[t + 1] = kid.x;
        self.g[t + 1] = kid.g;
        if cx.expected {
            for j in 0..c {
                let slot = (t * n + ci) * c + j;
                let gamma = self.gam[slot];
                self.covs[(t + 2) * c + j] = if gamma > 0.0 {
                    let q = (t * levels + kid.zl as usize) * c + j;
                    apply_gain(&self.pminus[t * c + j], &self.dmat[q], gamma)
                } else {
                    self.pminus[t * c + j]
                };
                // Where `child_bound` kept this posterior's next prediction.
                self.pm_src[(t + 1) * c + j] = slot as u32;
            }
            return;
        }
        for j in 0..c {
            let seen = self.obs[(t * n + ci) * c + j];
            self.covs[(t + 2) * c + j] = if seen {
                self.upd[(t * levels + kid.zl as usize) * c + j]
            } else {
                self.pminus[t * c + j]
            };
            // Where `child_bound` cached this posterior's next prediction.
            let o = if seen { 1 + kid.zl as usize } else { 0 };
            self.pm_src[(t + 1) * c + j] = ((t * (levels + 1) + o) * c + j) as u32;
        }
    }

    /// Scores the root: its state and the posteriors at step 1, whose position
    /// the initial state fixes. `false` if that position is infeasible (then no
    /// sequence is feasible).
    fn root(&mut self, cx: &Ctx, tally: &mut Tally) -> bool {
        let (ev, c) = (cx.ev, cx.c);
        let x0 = ev.problem.state;
        let p1 = next_position(&x0, ev.problem.uav.dt);
        if ev.check_position(1, p1).is_err() {
            return false;
        }
        self.covs[..c].copy_from_slice(ev.prior_covs());
        let (head, tail) = self.covs.split_at_mut(c);
        self.g[0] = ev.step_covs(1, p1, head, &mut tail[..c]);
        tally.evaluations += 1;
        self.states[0] = x0;
        true
    }

    /// Runs the search from the scored root; returns the proven lower bound.
    fn search(&mut self, cx: &Ctx, tally: &mut Tally) -> f64 {
        let k = cx.k;
        let x0 = self.states[0];
        if k == 1 {
            if self.g[0] < tally.best_cost {
                if let Some(last) = self.last_control(cx, &x0, tally) {
                    tally.best_cost = self.g[0];
                    tally.best_pursuit = cx.ev.pursuit(next_position(&x0, cx.ev.problem.uav.dt));
                    self.best[0] = last;
                }
            }
            return if tally.out_of_time {
                self.g[0].min(tally.best_cost)
            } else {
                tally.best_cost
            };
        }
        if cx.budget.expired() {
            tally.out_of_time = true;
            tally.evaluations += 1;
            return tally.best_cost.min(self.root_bound(cx));
        }
        self.expand(cx, 0, tally);
        let mut t = 0;
        while !tally.out_of_time {
            let n = cx.n;
            let mut pick = None;
            while self.cursor[t] < self.n_kids[t] {
                let ci = self.select_child(t, n);
                let kid = &mut self.kids[t * n + ci];
                let (u, f) = (kid.u, kid.f);
                // `improves` reads the pursuit bound only on a tie of J.
                let plb = if f == tally.best_cost {
                    kid.pursuit_bound()
                } else {
                    f64::NAN
                };
                if self.improves(tally, t, u, f, || plb, false) {
                    pick = Some(ci);
                    self.cursor[t] += 1;
                    break;
                }
                // The least child in the order `improves` tests is pruned, so
                // every other sibling is too.
                self.cursor[t] = self.n_kids[t];
            }
            match pick {
                Some(ci) => {
                    self.descend(cx, t, ci);
                    t += 1;
                    self.expand(cx, t, tally);
                }
                None if t == 0 => break,
                None => t -= 1,
            }
        }
        if !tally.out_of_time {
            return tally.best_cost;
        }
        // Open nodes: the node being expanded at depth t (its f sits at depth t − 1,
        // cursor − 1) and every unexplored sibling along the path.
        let mut lb = tally.best_cost;
        if t == 0 {
            // The root's expansion was cut: only the root's own bound is proven.
            lb = lb.min(self.root_bound(cx));
            tally.evaluations += 1;
        }
        for d in 0..t.min(k) {
            let n = cx.n;
            let from = self.cursor[d].saturating_sub(1);
            for r in from..self.n_kids[d] {
                let kid = &self.kids[d * n + self.order[d * n + r] as usize];
                lb = lb.min(kid.f);
            }
        }
        lb
    }

    /// Lower bound of the whole problem: the root's cost plus the bound of steps 2 … K.
    fn root_bound(&mut self, cx: &Ctx) -> f64 {
        let c = cx.c;
        self.lb[..c].copy_from_slice(&self.covs[c..2 * c]);
        let x0 = self.states[0];
        let p1 = next_position(&x0, cx.ev.problem.uav.dt);
        self.tables.start(2, cx.k);
        for a in 0..3 {
            self.tables.build(cx, a, 0, p1[a], x0[3 + a]);
        }
        if !self.tables.feasible([0; 3]) {
            return f64::INFINITY;
        }
        self.chain(cx, [0; 3], 0, self.g[0])
    }
}

impl Planner for BranchAndBound {
    fn name(&self) -> &str {
        "bnb"
    }

    fn plan(&mut self, problem: &Problem, budget: &Budget) -> Result<Plan, PlanError> {
        self.plan_with(&Evaluator::new(problem)?, budget)
    }

    fn plan_with(&mut self, ev: &Evaluator<'_>, budget: &Budget) -> Result<Plan, PlanError> {
        let problem = ev.problem;
        let levels = super::lattice::levels_of(self.settings.levels);
        let force = problem.uav.max_force();
        let ws = &mut self.ws;
        if !matches!(&self.lattice, Some((f, l)) if f.to_bits() == force.to_bits() && l.len() == levels.pow(3))
        {
            let lattice = Lattice::new(levels, &problem.uav);
            let n = lattice.len();
            // Both depend only on the lattice and the force limit (the key).
            ws.u_ok.clear();
            ws.u_ok.extend(
                lattice
                    .controls
                    .iter()
                    .map(|u| problem.uav.check_control(u).is_ok()),
            );
            ws.last_order.clear();
            let zero = lattice.zero_index();
            ws.last_order
                .extend((0..n).map(|r| Lattice::last_step_index(r, zero) as u32));
            self.lattice = Some((force, lattice));
        }
        let Some((_, lattice)) = &self.lattice else {
            return Err(PlanError::Backend {
                backend: "bnb",
                reason: "no lattice".into(),
            });
        };
        let k = ev.horizon();
        let c = ev.n_targets();
        let n = lattice.len();
        ws.prepare(k, c, n, levels, ev.expected_visibility());

        let mut cx = Ctx::new(ev, lattice, budget, levels);
        cx.axis_cap = self.axis_cap.clamp(1, AXIS_CAP);
        let mut tally = Tally {
            best_cost: f64::INFINITY,
            best_pursuit: f64::INFINITY,
            nodes: 0,
            evaluations: 0,
            out_of_time: false,
        };
        if !ws.root(&cx, &mut tally) {
            return Ok(Plan {
                controls: vec![[0.0; 3]; k],
                status: PlanStatus::Infeasible,
                objective: None,
                stats: SolveStats {
                    nodes: 0,
                    evaluations: 0,
                    surrogate_objective: None,
                    bound: None,
                    ..SolveStats::default()
                },
            });
        }
        // Incumbents: the shifted previous plan (if on the lattice) and greedy.
        if self.settings.warm_start {
            if let Some(seed) = &problem.warm_start {
                ws.try_seed(&cx, seed, &mut tally);
            }
        }
        if self.settings.greedy_incumbent {
            let (g, g_nodes) = greedy_controls(ev, lattice);
            tally.evaluations += g_nodes;
            if let Some(seed) = g {
                ws.try_seed(&cx, &seed, &mut tally);
            }
        }
        let lb = ws.search(&cx, &mut tally);
        let found = tally.best_cost.is_finite();
        let status = match (found, tally.out_of_time) {
            (_, true) => PlanStatus::TimeLimit,
            (true, false) => PlanStatus::Optimal,
            (false, false) => PlanStatus::Infeasible,
        };
        let controls = if found {
            ws.best
                .iter()
                .map(|&i| lattice.controls[i as usize])
                .collect()
        } else {
            vec![[0.0; 3]; k]
        };
        Ok(Plan {
            controls,
            status,
            objective: found.then_some(tally.best_cost),
            stats: SolveStats {
                nodes: tally.nodes,
                evaluations: tally.evaluations,
                surrogate_objective: None,
                bound: lb.is_finite().then_some(lb),
                ..SolveStats::default()
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planners::exhaustive::Exhaustive;
    use crate::problem::tests::{identity4, sample_problem};
    use crate::problem::{objectives_agree, Objective, OtherPlan, TargetPrior, Visibility};

    fn bnb() -> BranchAndBound {
        BranchAndBound::new(BnbSettings::default())
    }

    fn exhaustive(p: &Problem) -> Plan {
        Exhaustive::new(LatticeSettings::default())
            .plan(p, &Budget::unlimited())
            .unwrap()
    }

    /// Solves with both backends, checks that they agree and that the bnb plan is
    /// what it claims; returns (bnb, exhaustive).
    fn agree(p: &Problem) -> (Plan, Plan) {
        let b = bnb().plan(p, &Budget::unlimited()).unwrap();
        let e = exhaustive(p);
        // With the greedy incumbent too: same optimum.
        let g = BranchAndBound::new(BnbSettings {
            greedy_incumbent: true,
            ..BnbSettings::default()
        })
        .plan(p, &Budget::unlimited())
        .unwrap();
        assert_eq!(g.status, e.status);
        assert!(objectives_agree(
            g.objective.unwrap_or(0.0),
            e.objective.unwrap_or(0.0),
            1e-9
        ));
        assert_eq!(b.status, e.status, "statuses differ");
        let ev = p.evaluator().unwrap();
        match e.status {
            PlanStatus::Optimal => {
                let (jb, je) = (b.objective.unwrap(), e.objective.unwrap());
                assert!(
                    objectives_agree(jb, je, 1e-9),
                    "bnb {jb} vs exhaustive {je}"
                );
                let check = ev.evaluate(&b.controls);
                assert!(check.feasible, "{:?}", check.violation);
                assert!(objectives_agree(check.objective, jb, 1e-12));
                assert_eq!(b.stats.bound, b.objective);
            }
            PlanStatus::Infeasible => {
                assert_eq!(b.objective, None);
                assert_eq!(b.stats.bound, None);
            }
            s => panic!("unexpected status {s:?}"),
        }
        (b, e)
    }

    fn cov(diag: [f64; 4], xy: f64, pv: f64) -> [[f64; 4]; 4] {
        let mut m = [[0.0; 4]; 4];
        for i in 0..4 {
            m[i][i] = diag[i];
        }
        m[0][1] = xy;
        m[1][0] = xy;
        m[0][2] = pv;
        m[2][0] = pv;
        m
    }

    /// `p` with horizon `k`, the other agents holding their last planned position.
    fn with_horizon(mut p: Problem, k: usize) -> Problem {
        p.horizon = k;
        for o in &mut p.others {
            o.positions.resize(k, *o.positions.last().unwrap());
        }
        p
    }

    fn with_others() -> Problem {
        let mut p = sample_problem();
        p.others = vec![
            OtherPlan {
                agent: 1,
                positions: vec![[1.0, 1.0, 40.0], [1.5, 1.0, 40.0], [2.0, 1.0, 40.0]],
            },
            OtherPlan {
                agent: 2,
                positions: vec![[6.0, -3.0, 30.0], [6.0, -1.0, 30.0], [6.0, 1.0, 30.0]],
            },
        ];
        p
    }

    fn many_targets() -> Problem {
        let mut p = sample_problem();
        p.state = [2.0, -1.0, 32.0, 1.5, -0.5, 0.0];
        p.targets = [
            ([1.0, 1.0, 0.2, 0.0], cov([0.3, 0.3, 0.5, 0.5], 0.05, 0.1)),
            ([9.0, -4.0, -0.3, 0.1], cov([2.0, 1.0, 1.0, 1.0], -0.3, 0.4)),
            ([-6.0, 5.0, 0.0, -0.2], identity4()),
            ([12.0, 6.0, 0.1, 0.1], cov([4.0, 4.0, 2.0, 2.0], 1.0, 1.0)),
            ([-3.0, -7.0, 0.3, 0.3], cov([0.1, 0.1, 0.2, 0.2], 0.0, 0.0)),
        ]
        .into_iter()
        .enumerate()
        .map(|(target, (mean, cov))| TargetPrior {
            target,
            mean,
            cov,
            drift: None,
        })
        .collect();
        p
    }

    fn tight_altitude() -> Problem {
        let mut p = many_targets();
        p.state[2] = 26.0;
        p.state[5] = -0.8;
        p.uav.max_altitude = 35.0;
        p
    }

    #[test]
    fn matches_exhaustive_on_sample_variants() {
        for (name, p) in [
            ("sample", sample_problem()),
            ("others", with_others()),
            ("many targets", many_targets()),
            ("tight altitude", tight_altitude()),
        ] {
            let (b, e) = agree(&p);
            assert_eq!(b.status, PlanStatus::Optimal, "{name}");
            assert!(
                b.stats.nodes * 10 < e.stats.nodes,
                "{name}: {} vs {}",
                b.stats.nodes,
                e.stats.nodes
            );
        }
    }

    #[test]
    fn matches_exhaustive_on_other_horizons_and_lattices() {
        for k in [1, 2, 4] {
            let mut p = many_targets();
            p.horizon = k;
            agree(&p);
            agree(&with_horizon(with_others(), k));
        }
        for levels in [2, 4] {
            let p = many_targets();
            let b = BranchAndBound::new(BnbSettings {
                levels,
                ..BnbSettings::default()
            })
            .plan(&p, &Budget::unlimited())
            .unwrap();
            let e = Exhaustive::new(LatticeSettings { levels })
                .plan(&p, &Budget::unlimited())
                .unwrap();
            assert_eq!(b.status, PlanStatus::Optimal);
            assert!(objectives_agree(
                b.objective.unwrap(),
                e.objective.unwrap(),
                1e-9
            ));
        }
    }

    #[test]
    fn infeasible_when_exhaustive_is() {
        let mut p = many_targets();
        // Falling at 7 m/s from 30 m: p_1 is below the floor.
        p.state[2] = 30.0;
        p.state[5] = -7.0;
        let (b, _) = agree(&p);
        assert_eq!(b.status, PlanStatus::Infeasible);
        // Falling at 6 m/s from 38 m: p_1 = 32, then at best 32 − 6·0.9 + 7·… — the
        // floor is reached at step 2 or 3 for every sequence but braking hard.
        p.state[2] = 38.0;
        p.state[5] = -6.0;
        agree(&p);
        // Another agent sits on p_1.
        let mut p = sample_problem();
        p.others = vec![OtherPlan {
            agent: 1,
            positions: vec![[0.0, 0.0, 30.5]; 3],
        }];
        let (b, _) = agree(&p);
        assert_eq!(b.status, PlanStatus::Infeasible);
    }

    #[test]
    fn works_fifty_times_less_than_exhaustive() {
        let p = many_targets();
        let b = bnb().plan(&p, &Budget::unlimited()).unwrap();
        let e = exhaustive(&p);
        assert!(
            b.stats.nodes * 50 < e.stats.nodes,
            "bnb {} vs exhaustive {} nodes",
            b.stats.nodes,
            e.stats.nodes
        );
    }

    /// Every child of the root (and the root) has `g + h` no larger than the best
    /// completion below it, by brute force over all completions.
    /// `p` with the `irf` objective, clutter density `lambda` and `visibility`.
    fn with_irf(mut p: Problem, lambda: f64, visibility: Visibility) -> Problem {
        p.objective = Objective::Irf;
        p.clutter_density = lambda;
        p.visibility = visibility;
        p
    }

    /// The sample variants under clutter, both visibilities.
    fn irf_variants() -> Vec<(String, Problem)> {
        let mut out = Vec::new();
        for (name, p) in [
            ("sample", sample_problem()),
            ("others", with_others()),
            ("many targets", many_targets()),
            ("tight altitude", tight_altitude()),
        ] {
            for lambda in [0.0, 1e-3, 3e-2] {
                for vis in [Visibility::Mean, Visibility::Expected] {
                    out.push((
                        format!("{name} λ={lambda} {vis:?}"),
                        with_irf(p.clone(), lambda, vis),
                    ));
                }
            }
        }
        out
    }

    #[test]
    fn matches_exhaustive_plan_with_the_irf_objective() {
        for (name, p) in irf_variants() {
            let (b, e) = agree(&p);
            assert_eq!(b.status, PlanStatus::Optimal, "{name}");
            assert_eq!(b.controls, e.controls, "{name}");
            assert_eq!(
                b.objective.unwrap().to_bits(),
                e.objective.unwrap().to_bits(),
                "{name}"
            );
        }
    }

    #[test]
    fn bound_is_admissible_below_every_root_child() {
        let mut problems = vec![with_others(), many_targets(), tight_altitude()];
        problems.extend(irf_variants().into_iter().map(|(_, p)| p));
        for p in problems {
            let ev = p.evaluator().unwrap();
            let lattice = Lattice::new(3, &p.uav);
            let mut planner = bnb();
            let budget = Budget::unlimited();
            let (k, c, n) = (3, ev.n_targets(), lattice.len());
            let ws = &mut planner.ws;
            ws.prepare(k, c, n, 3, ev.expected_visibility());
            let cx = Ctx::new(&ev, &lattice, &budget, 3);
            let mut tally = Tally {
                best_cost: f64::INFINITY,
                best_pursuit: f64::INFINITY,
                nodes: 0,
                evaluations: 0,
                out_of_time: false,
            };
            ws.u_ok = vec![true; n];
            assert!(ws.root(&cx, &mut tally));
            let root = ws.root_bound(&cx);
            ws.expand(&cx, 0, &mut tally);
            let mut optimum = f64::INFINITY;
            let mut checked = 0;
            for r in 0..ws.n_kids[0] {
                let mut kid = ws.kids[r];
                let (mut best, mut closest) = (f64::INFINITY, f64::INFINITY);
                for a in &lattice.controls {
                    for b in &lattice.controls {
                        let e = ev.evaluate(&[lattice.controls[kid.u as usize], *a, *b]);
                        if e.feasible {
                            best = best.min(e.objective);
                            closest = closest.min(e.pursuit);
                        }
                    }
                }
                let plb = kid.pursuit_bound();
                assert!(
                    plb <= closest,
                    "child {}: pursuit bound {plb} > {closest}",
                    kid.u
                );
                // Exact in floats too: no slack.
                assert!(kid.f <= best, "child {}: {} > {best}", kid.u, kid.f);
                assert!(kid.g <= kid.f);
                optimum = optimum.min(best);
                checked += 1;
            }
            assert!(checked > 5);
            assert!(root <= optimum * (1.0 + 1e-12), "root {root} > {optimum}");
            let e = exhaustive(&p);
            assert!(objectives_agree(optimum, e.objective.unwrap(), 1e-12));
        }
    }

    #[test]
    fn trace_of_update_matches_the_filter() {
        let p = many_targets();
        for t in &p.targets {
            let m = p.kalman.predict_cov(&t.cov_matrix());
            for r2 in [1e-4, 0.02, 1.0, 30.0] {
                let want = p.kalman.update_cov(&m, r2).trace();
                let got = TraceUpd::new(&m).eval(r2);
                assert!((want - got).abs() <= 1e-12 * want, "{want} vs {got}");
            }
        }
    }

    #[test]
    fn expired_budget_returns_the_incumbent_and_a_valid_bound() {
        let mut p = many_targets();
        p.horizon = 4;
        let e = exhaustive(&p);
        let budget = Budget {
            max_evaluations: u64::MAX,
            deadline: Some(std::time::Instant::now()),
        };
        let b = BranchAndBound::new(BnbSettings {
            greedy_incumbent: true,
            ..BnbSettings::default()
        })
        .plan(&p, &budget)
        .unwrap();
        assert_eq!(b.status, PlanStatus::TimeLimit);
        let ev = p.evaluator().unwrap();
        let j = ev.evaluate(&b.controls);
        assert!(j.feasible);
        assert_eq!(b.objective, Some(j.objective));
        let lb = b.stats.bound.unwrap();
        assert!(lb <= e.objective.unwrap() && lb > 0.0, "{lb}");
        // Without any incumbent the status is still a time limit, not an error,
        // and the bound is the root's.
        let b = bnb().plan(&p, &budget).unwrap();
        assert_eq!(b.status, PlanStatus::TimeLimit);
        assert_eq!(b.objective, None);
        assert_eq!(b.controls.len(), 4);
        assert!(b.stats.bound.unwrap() <= lb);
    }

    #[test]
    fn warm_start_on_the_lattice_seeds_the_incumbent() {
        let mut p = many_targets();
        let e = exhaustive(&p);
        let cold = BranchAndBound::new(BnbSettings {
            greedy_incumbent: false,
            ..BnbSettings::default()
        })
        .plan(&p, &Budget::unlimited())
        .unwrap();
        p.warm_start = Some(e.controls.clone());
        let mut warm_planner = BranchAndBound::new(BnbSettings {
            warm_start: true,
            greedy_incumbent: false,
            ..BnbSettings::default()
        });
        let warm = warm_planner.plan(&p, &Budget::unlimited()).unwrap();
        assert_eq!(warm.objective, e.objective);
        assert!(
            warm.stats.nodes < cold.stats.nodes,
            "{} vs {}",
            warm.stats.nodes,
            cold.stats.nodes
        );
        // An off-lattice warm start is not a lattice sequence: ignored.
        p.warm_start = Some(vec![[0.5, 0.0, 0.0]; 3]);
        let off = warm_planner.plan(&p, &Budget::unlimited()).unwrap();
        assert_eq!(off.stats.nodes, cold.stats.nodes);
        // A warm start of the wrong length is ignored too.
        p.warm_start = Some(vec![[0.0; 3]; 2]);
        assert_eq!(warm_planner.plan(&p, &Budget::unlimited()).unwrap(), cold);
    }

    /// With tiny per-axis sets the reachable sets fall back to intervals at once;
    /// the bound is weaker but still admissible.
    #[test]
    fn interval_fallback_of_the_reachable_sets_stays_exact() {
        for k in [3, 4] {
            for p in [many_targets(), with_others(), tight_altitude()] {
                let p = with_horizon(p, k);
                let e = exhaustive(&p);
                let mut coarse = bnb();
                coarse.axis_cap = 2;
                let b = coarse.plan(&p, &Budget::unlimited()).unwrap();
                assert_eq!(b.status, e.status);
                assert!(objectives_agree(
                    b.objective.unwrap(),
                    e.objective.unwrap(),
                    1e-9
                ));
                let fine = bnb().plan(&p, &Budget::unlimited()).unwrap();
                assert!(fine.stats.nodes <= b.stats.nodes);
            }
        }
    }

    /// Targets far out of reach: every plan has the same J, and the pursuit
    /// distance and then the lattice order pick the plan, as in `exhaustive`.
    #[test]
    fn equal_j_plans_are_ordered_like_exhaustive() {
        for k in [2, 3, 4] {
            for p in [with_others(), many_targets()] {
                let mut p = with_horizon(p, k);
                for t in &mut p.targets {
                    t.mean[0] += 400.0;
                    t.mean[1] -= 250.0;
                }
                let e = exhaustive(&p);
                let b = bnb().plan(&p, &Budget::unlimited()).unwrap();
                assert_eq!(b.controls, e.controls, "K = {k}");
                assert_eq!(b.objective, e.objective);
                let ev = p.evaluator().unwrap();
                let first = ev.evaluate(&vec![[0.0; 3]; k]);
                assert_eq!(ev.evaluate(&b.controls).objective, first.objective);
                assert!(ev.evaluate(&b.controls).pursuit < first.pursuit);
            }
        }
    }

    #[test]
    fn no_targets_is_a_tie_of_every_feasible_plan() {
        let mut p = sample_problem();
        p.targets.clear();
        let (b, e) = agree(&p);
        assert_eq!(b.objective, Some(0.0));
        assert_eq!(e.objective, Some(0.0));
        assert_eq!(b.controls, e.controls);
    }

    #[test]
    fn reused_buffers_give_the_same_plans() {
        let problems = [
            many_targets(),
            sample_problem(),
            tight_altitude(),
            with_others(),
        ];
        let mut shared = bnb();
        for p in problems.iter().chain(problems.iter()) {
            let fresh = bnb().plan(p, &Budget::unlimited()).unwrap();
            assert_eq!(shared.plan(p, &Budget::unlimited()).unwrap(), fresh);
        }
    }
}
