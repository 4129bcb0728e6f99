//! `bnb-continuous`: branch-and-bound on the NMIP itself (paper eq. 10–13, MODEL.md §7).
//!
//! The controls are continuous inside their box `|u/m| ≤ a_max` per axis (paper
//! eq. 13, `u ∈ 𝒰`), so the search space contains the lattice of MODEL.md §8.
//! The tree branches on the visibility binaries `b_jk` of paper eq. 10 (target
//! `j` in the planning agent's footprint at step `k`). The position at step 1 is
//! fixed by the current velocity (paper eq. 1, MODEL.md §3), so `b_j1` is
//! already determined and only `k = 2..K` is branched on.
//!
//! ## Node semantics
//! A node fixes some binaries: `In` (`b = 1`, the plan must hold the predicted
//! mean `m_jk` in its footprint) and `Out` (`b = 0`, the plan does *not* observe
//! `(j, k)`); the rest are free. The node's region is the set of feasible plans
//! with exactly that pattern on the fixed pairs, so the two children of a node
//! partition it. `Out` is never written as a constraint (its exact form is a
//! disjunction of four half-planes, the paper's `κ` binaries): the convex
//! subproblems of an `Out` child are its parent's, a relaxation of its region.
//!
//! ## Convex subproblems
//! Every position and velocity is affine in the controls `u_0 … u_{K−1}`
//! (paper eq. 8), so the limits of MODEL.md §3 (acceleration box, velocity
//! bounds, altitude band, world box) are linear, and so is footprint containment
//! for `b_jk = 1` (paper eq. 10–11 with `l = z·tan`):
//! `|m_kx − x_k| ≤ z_k·tan(θ/2)`, `|m_ky − y_k| ≤ z_k·tan(φ/2)`.
//! Two kinds of linear programs are solved per node with new constraints:
//! - the *relaxation*: limits and footprints slightly loosened, no collision
//!   constraint; `min z_k` over it is a lower bound `ẑ_k` on the altitude of
//!   every plan in the region (used by the bound), and its infeasibility proves
//!   the region empty. An `In` child solves it only for the step of its new
//!   pair and keeps its parent's `ẑ` elsewhere (valid: its region is a subset);
//!   a leaf that is not pruned completes the other steps;
//! - the *plan LP*: limits tightened by `limit_margin`, footprints shrunk by
//!   `footprint_margin_rel·z·tan + footprint_margin_abs` (so the evaluator, which
//!   tests the exact inequality, agrees), and collision avoidance (paper eq. 12)
//!   as separating half-spaces `n·(p_k − p_i,k) ≥ d_t`, `n` the unit direction
//!   from the other agent's planned position to a reference position of ours
//!   (the relaxation's solution, then the incumbent's trajectory as a retry).
//!   Each half-space lies outside the ball, so its plans are feasible. The
//!   objective `Σ_k w_k z_k + ε Σ (u/F)²` puts the lowest altitude where the
//!   required observations happen: `w_k ≥ 0` is the sensitivity of the node's
//!   covariance cost to `z_k` (through `R(z)`, normalised), `ε` a tiny
//!   regulariser.
//!
//! A limit row that the reachable box (interval arithmetic over the dynamics
//! and the earlier steps' limits) already satisfies is left out of both LPs.
//! The footprint rows of a step share their left-hand side per axis and sign,
//! so each LP holds one pair per step and axis (the extreme required means);
//! a step without a required target, or without an altitude split, keeps its
//! rows with a right-hand side that the reachable box clears by
//! `INACTIVE_SLACK`. Every node's LP of one kind therefore has the same
//! sparsity pattern (unless collision cones add rows), and one clarabel solver
//! per kind is set up once and then updated in place (`update_A`, `update_b`,
//! `update_q`): its KKT structure, AMD ordering and symbolic factorisation are
//! reused from node to node.
//!
//! ## Warm starts from the parent
//! A child inherits its parent's altitude bounds `ẑ` (valid: its region is a
//! subset), the minimisers of the relaxation LPs and the parent's plan. An
//! inherited minimiser of `z_k` that satisfies the child's relaxation rows is
//! the child's minimiser as well, so that LP is not solved; an inherited plan
//! that observes every required pair and keeps the altitude splits lies in the
//! child's region and was scored already, so the child solves no plan LP.
//!
//! Every plan-LP solution is scored by [`Evaluator::evaluate`]; the incumbent
//! is the best feasible true J, seeded with `bnb`'s exact optimum on the
//! `seed_levels` lattice (setting `seed = "bnb"`, the default: an upper bound
//! that is exact on the lattice, which the continuous controls contain) or the
//! greedy lattice plan ([`greedy_controls`], `seed = "greedy"`), and with
//! `problem.warm_start` when it is feasible.
//!
//! ## LP solvers (setting `lp`, [`LpMethod`])
//! `dense_simplex` (the default) solves the LPs with the dense bounded dual
//! simplex of [`super::dense_lp`] (at most `3K ≤ 36` variables, the control
//! box as variable bounds, a few dozen rows): a relaxation's altitude bound is
//! `ẑ_k = c_k + L(y)`, `L(y) = −yᵀh + Σ_i min_{|u_i| ≤ F} (g_k + Gᵀy)_i u_i`
//! the weak-duality bound of its multipliers `y ≥ 0` evaluated from the rows
//! (valid for any `y ≥ 0`, so it does not rest on the simplex's accuracy), and
//! a region is empty only when a Farkas certificate checks on the rows. The
//! plan LP replaces the quadratic regulariser by `ε Σ |u|/F` (the vertex of
//! least control effort among the optimal ones). An LP the simplex does not
//! settle (pivot cap, an infeasibility whose certificate does not check) goes
//! to clarabel. So does one more LP per relaxation of a node with collision
//! cones: the cone subdivision steers by the direction of a relaxation
//! minimiser that breaks the separation (and the plan LP's half-spaces by its
//! trajectory). clarabel's interior-point minimiser lies in the middle of the
//! optimal face and the subdivision converges. A simplex vertex lies on a face
//! of the cone, and on the hardest library instance
//! (`k5-c08-n06-sparse-t0030-a03`), steered by vertices, the search stayed
//! unresolved after 58,637 nodes. Steered by clarabel's minimiser of the
//! node's last step (its altitude bounds still the simplex's), it is proven
//! optimal at 8,204 nodes (8,369 with `lp = "clarabel"`).
//! `clarabel` solves every LP with clarabel, as before the setting existed.
//! clarabel factors its KKT systems with QDLDL or faer (setting `kkt`,
//! [`KktMethod`]; faer needs the cargo feature `faer`).
//!
//! Cost (callgrind instructions of `plan`, cold solves by `castaway solve
//! --repeats 1` under `valgrind --tool=callgrind --toggle-collect` and
//! `--dump-after` on the backend's `plan_with`, the 68 `mean` library
//! instances per horizon, every figure from one build and one session):
//! median K = 3 1.31 M with `dense_simplex` against 6.50 M with `clarabel`
//! (bnb 68 k: 19× instead of 95×); K = 5 9.46 M against 34.6 M (bnb 452 k:
//! 21× instead of 77×); per instance, `dense_simplex` / `clarabel` has median
//! 0.19 at K = 3 and 0.26 at K = 5. `clarabel` gives the same plans, bounds,
//! nodes and LP counts as before the setting existed. Every one of these
//! instances is proven optimal within the
//! gap with both settings (`tests/bnb_continuous.rs`).
//!
//! ## The bound
//! The Kalman covariance recursion is monotone (Loewner order) in the prior, in
//! the noise and in the set of updates: an extra update or a smaller `R` never
//! increases any later `P`, and `σ(z)` grows with `z`. Hence for every plan of
//! a node's region, `J ≥` the recursion in which every `(j, k)` that is `In`, or
//! free and possibly visible (its mean lies within the footprint of some point
//! of a conservative reachable box at the highest reachable altitude, and lies
//! within one footprint of the targets required at that step), is
//! updated with `R(ẑ_k)`, and every other pair (`Out`, or not possibly visible)
//! is only predicted. The other agents' pseudo-updates are fixed data.
//! As in `bnb`'s Riccati bound, the noise of an update of `(j, k)` is taken at
//! `max(ẑ_k, z_need_jk)`, `z_need_jk` the lowest altitude from which a point of
//! the reachable box holds `m_jk` in its footprint (`σ(z)` grows with `z`). The
//! altitude floor of a node before its LPs also holds the altitude from which
//! one footprint can cover every target the node requires at that step; the
//! bound of those floors is tried first, and a node it prunes solves no LP. A
//! node is pruned when its relaxation is infeasible or its bound is within the
//! gap tolerance of the incumbent.
//!
//! A leaf (every pair fixed) whose bound stays below the incumbent is split on
//! one step's altitude (`z_k ≤ c` / `z_k ≥ c`, a spatial branch), at most
//! `max_altitude_splits` times along a branch; then it stays *unresolved*.
//!
//! ## Result
//! `SolveStats::bound` is the proven global lower bound at termination: the
//! minimum of the incumbent and of the bounds of all open, unresolved and
//! tolerance-pruned nodes ("proven" up to the LP solver's accuracy; every
//! altitude bound `ẑ_k` is lowered by `1e-7·(1 + |ẑ_k|)` m to cover it).
//! With `lp = "dense_simplex"` the relaxations it solves are proven by weak
//! duality (above), and only the `ZMIN_SLACK` loosening remains.
//! Status: `optimal` when `J − bound ≤ gap_abs + gap_rel·|J|` (the plan is
//! optimal over the continuous controls within that tolerance); `time_limit`
//! when the budget ran out first; `heuristic` otherwise (node cap reached or
//! unresolved leaves left; the bound is still reported); `infeasible` when no
//! feasible plan was found. `nodes` counts explored B&B nodes, `evaluations`
//! LP solves (a simplex solve handed to clarabel counts twice),
//! `surrogate_objective` the plan-LP objective of the LP that gave the
//! returned plan (none if a seed won).

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use super::bnb::{BnbSettings, BranchAndBound};
use super::dense_lp::{self, DenseLp};
use super::greedy::greedy_controls;
use super::lattice::Lattice;
use super::{Budget, Plan, PlanError, PlanStatus, Planner, SolveStats};
use crate::model::uav::Control;
use crate::problem::{Evaluator, Problem};
use crate::scenario::{ScenarioError, Validator};

/// Settings of `bnb-continuous`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContinuousBnbSettings {
    /// Lattice levels per axis of the incumbent seed (2..=9).
    pub seed_levels: i64,
    /// The lattice search that seeds the incumbent ([`SeedSearch`]).
    pub seed: SeedSearch,
    /// Most B&B nodes explored per solve (1..=10⁷).
    pub max_nodes: i64,
    /// Relative optimality gap under which the plan is reported `optimal`.
    pub gap_rel: f64,
    /// Absolute optimality gap (objective units, m²) added to the relative one.
    pub gap_abs: f64,
    /// Relative shrink of the footprint in the plan LP.
    pub footprint_margin_rel: f64,
    /// Absolute shrink of the footprint in the plan LP (m).
    pub footprint_margin_abs: f64,
    /// Tightening of the velocity, altitude, world and separation limits in the
    /// plan LP (SI units).
    pub limit_margin: f64,
    /// Weight ε of the control regulariser `ε Σ (u/F)²` of the plan LP, relative
    /// to the normalised altitude weights.
    pub regularization: f64,
    /// Most altitude splits along one branch (0 disables spatial branching).
    pub max_altitude_splits: i64,
    /// Most subdivisions of the direction cone kept from one other agent at one
    /// step (octants, then cone splits) along a branch (0: the bound ignores
    /// collision avoidance).
    pub max_collision_splits: i64,
    /// How clarabel factors its KKT systems ([`KktMethod`]).
    pub kkt: KktMethod,
    /// The solver of the relaxation and plan LPs ([`LpMethod`]).
    pub lp: LpMethod,
}

/// The solver of the node LPs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LpMethod {
    /// The dense bounded dual simplex of [`super::dense_lp`]: the relaxation
    /// bounds by weak duality from its multipliers, emptiness by a checked
    /// Farkas certificate, the plan LP's ties broken by least L1 control
    /// effort; an LP it does not settle goes to clarabel.
    DenseSimplex,
    /// clarabel's interior-point method on every LP (the plan LP with the
    /// quadratic regulariser).
    Clarabel,
}

/// The lattice search whose plan seeds the incumbent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SeedSearch {
    /// `bnb`'s exact lattice optimum: an upper bound that is exact on the
    /// lattice, which the continuous optimum undercuts only by the price of
    /// discretisation.
    Bnb,
    /// The myopic greedy plan ([`greedy_controls`]).
    Greedy,
}

/// The sparse LDLᵀ factorisation of clarabel's KKT systems
/// (`direct_solve_method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KktMethod {
    /// clarabel's built-in QDLDL (always compiled in).
    Qdldl,
    /// faer's sparse LDLᵀ (cargo feature `faer`).
    Faer,
    /// clarabel's choice per LP: QDLDL without the `faer` feature; with it, faer
    /// when the factorisation's flops per nonzero of `L` reach 40, else QDLDL.
    Auto,
}

impl KktMethod {
    /// clarabel's name of the method.
    pub fn as_str(self) -> &'static str {
        match self {
            KktMethod::Qdldl => "qdldl",
            KktMethod::Faer => "faer",
            KktMethod::Auto => "auto",
        }
    }

    /// The cargo feature the method needs, if any.
    pub fn feature(self) -> Option<&'static str> {
        match self {
            KktMethod::Faer => Some("faer"),
            KktMethod::Qdldl | KktMethod::Auto => None,
        }
    }

    /// Whether this build has the method.
    pub fn is_compiled(self) -> bool {
        match self {
            KktMethod::Faer => cfg!(feature = "faer"),
            KktMethod::Qdldl | KktMethod::Auto => true,
        }
    }
}

impl Default for ContinuousBnbSettings {
    fn default() -> Self {
        ContinuousBnbSettings {
            seed_levels: 3,
            seed: SeedSearch::Bnb,
            max_nodes: 5000,
            gap_rel: 1e-5,
            gap_abs: 1e-9,
            footprint_margin_rel: 1e-6,
            footprint_margin_abs: 1e-6,
            limit_margin: 1e-6,
            regularization: 1e-8,
            max_altitude_splits: 32,
            max_collision_splits: 24,
            kkt: KktMethod::Qdldl,
            lp: LpMethod::DenseSimplex,
        }
    }
}

impl ContinuousBnbSettings {
    /// Checks every value.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the field.
    pub fn validate(&self, v: &Validator, table: &str) -> Result<(), ScenarioError> {
        super::lattice::check_levels(v, &format!("{table}.seed_levels"), self.seed_levels)?;
        if !(1..=10_000_000).contains(&self.max_nodes) {
            return Err(v.err(
                &format!("{table}.max_nodes"),
                format!("{} is outside 1..=10000000", self.max_nodes),
            ));
        }
        v.range(&format!("{table}.gap_rel"), self.gap_rel, 0.0, 1.0)?;
        v.range(&format!("{table}.gap_abs"), self.gap_abs, 0.0, 1e6)?;
        v.range(
            &format!("{table}.footprint_margin_rel"),
            self.footprint_margin_rel,
            0.0,
            0.5,
        )?;
        v.range(
            &format!("{table}.footprint_margin_abs"),
            self.footprint_margin_abs,
            0.0,
            10.0,
        )?;
        v.range(
            &format!("{table}.limit_margin"),
            self.limit_margin,
            0.0,
            1.0,
        )?;
        v.range(
            &format!("{table}.regularization"),
            self.regularization,
            0.0,
            1.0,
        )?;
        if !(0..=64).contains(&self.max_altitude_splits) {
            return Err(v.err(
                &format!("{table}.max_altitude_splits"),
                format!("{} is outside 0..=64", self.max_altitude_splits),
            ));
        }
        if !(0..=64).contains(&self.max_collision_splits) {
            return Err(v.err(
                &format!("{table}.max_collision_splits"),
                format!("{} is outside 0..=64", self.max_collision_splits),
            ));
        }
        Ok(())
    }
}

/// The `bnb-continuous` planner.
pub struct ContinuousBnb {
    settings: ContinuousBnbSettings,
}

impl ContinuousBnb {
    /// The planner with `settings`.
    ///
    /// # Errors
    /// [`PlanError::NotCompiled`] when `settings.kkt` needs a cargo feature this
    /// build lacks.
    pub fn new(settings: ContinuousBnbSettings) -> Result<ContinuousBnb, PlanError> {
        if let Some(feature) = settings
            .kkt
            .feature()
            .filter(|_| !settings.kkt.is_compiled())
        {
            return Err(PlanError::NotCompiled(
                "bnb-continuous (kkt = faer)",
                feature,
            ));
        }
        Ok(ContinuousBnb { settings })
    }
}

/// Loosening of the relaxation's limits and footprints (absolute, SI units).
const RELAX_ABS: f64 = 1e-7;
/// Relative loosening of the relaxation's footprints.
const RELAX_REL: f64 = 1e-9;
/// Safety subtracted from LP altitude minima before they enter the bound.
const ZMIN_SLACK: f64 = 1e-7;
/// Relative step of the finite-difference altitude sensitivities.
const SENS_STEP: f64 = 1e-4;
/// Margin by which a row kept only for a fixed sparsity pattern (a footprint
/// row without a required target, an altitude row without a split) clears the
/// reachable box (m).
const INACTIVE_SLACK: f64 = 1.0;

/// An affine function `c + g·u` of the stacked controls.
#[derive(Debug, Clone)]
struct Affine {
    c: f64,
    g: Vec<f64>,
}

/// Rows `g·u ≤ h`, dense (the problems have at most `3K ≤ 36` variables).
#[derive(Debug, Clone)]
struct Rows {
    n: usize,
    g: Vec<f64>,
    h: Vec<f64>,
    /// `Some(F)` when the first `2n` rows are the control box `|u_i| ≤ F`.
    control: Option<f64>,
}

impl Rows {
    fn new(n: usize) -> Rows {
        Rows {
            n,
            g: Vec::new(),
            h: Vec::new(),
            control: None,
        }
    }
    fn len(&self) -> usize {
        self.h.len()
    }
    /// `Σ s_i·a_i(u) ≤ bound`.
    fn le(&mut self, terms: &[(f64, &Affine)], bound: f64) {
        let start = self.g.len();
        self.g.resize(start + self.n, 0.0);
        let mut c = 0.0;
        for (s, a) in terms {
            c += s * a.c;
            for (dst, src) in self.g[start..].iter_mut().zip(&a.g) {
                *dst += s * src;
            }
        }
        self.h.push(bound - c);
    }
    /// `Σ s_i·a_i(u) ≥ bound`.
    fn ge(&mut self, terms: &[(f64, &Affine)], bound: f64) {
        let neg: Vec<(f64, &Affine)> = terms.iter().map(|(s, a)| (-s, *a)).collect();
        self.le(&neg, -bound);
    }
    fn extend(&mut self, other: &Rows) {
        self.g.extend_from_slice(&other.g);
        self.h.extend_from_slice(&other.h);
    }
    /// Whether `u` satisfies every row within `tol·(1 + |h|)`.
    fn satisfied_by(&self, u: &[f64], tol: f64) -> bool {
        self.h.iter().enumerate().all(|(r, &h)| {
            let lhs: f64 = self.g[r * self.n..(r + 1) * self.n]
                .iter()
                .zip(u)
                .map(|(g, x)| g * x)
                .sum();
            lhs <= h + tol * (1.0 + h.abs())
        })
    }
}

/// Relative tolerance of the rows an inherited relaxation minimiser must
/// satisfy (its altitude bound stays valid either way: the node's region is a
/// subset of the ancestor's).
const INHERIT_TOL: f64 = 1e-9;

/// Separation below which a relaxation solution counts as violating it (m).
const SEPARATION_TOL: f64 = 1e-4;

/// A simplicial cone of directions `p_a,k − p_i,k` (unit generators `g`) that
/// a node's plans keep from another agent's planned position at step `k`.
#[derive(Debug, Clone)]
struct Piece {
    other: usize,
    k: usize,
    gens: [[f64; 3]; 3],
    /// Subdivisions that led to this cone (the octant is the first).
    splits: u32,
}

impl Piece {
    /// The eight octants: they cover every direction.
    fn octants(other: usize, k: usize) -> Vec<Piece> {
        let mut out = Vec::with_capacity(8);
        for sx in [1.0, -1.0] {
            for sy in [1.0, -1.0] {
                for sz in [1.0, -1.0] {
                    out.push(Piece {
                        other,
                        k,
                        gens: [[sx, 0.0, 0.0], [0.0, sy, 0.0], [0.0, 0.0, sz]],
                        splits: 1,
                    });
                }
            }
        }
        out
    }

    /// Sub-cones covering this one that all cut off the direction `u` (inside
    /// the cone) at distances below `d_t`: the stellar subdivision through `u`,
    /// or the bisection of the widest edge when `u` lies near a generator.
    fn subdivide(&self, u: [f64; 3]) -> Vec<Piece> {
        if let Some(inv) = self.inverse() {
            let lam: Vec<f64> = inv
                .iter()
                .map(|r| r[0] * u[0] + r[1] * u[1] + r[2] * u[2])
                .collect();
            let total: f64 = lam.iter().sum();
            if total > 0.0 {
                let kids: Vec<Piece> = (0..3)
                    .filter(|&i| lam[i] > 1e-3 * total)
                    .map(|i| {
                        let mut p = self.clone();
                        p.gens[i] = u;
                        p.splits += 1;
                        p
                    })
                    .collect();
                if kids.len() >= 2 {
                    return kids;
                }
            }
        }
        self.bisect().to_vec()
    }

    /// The two halves of the cone split through the middle of its widest edge.
    fn bisect(&self) -> [Piece; 2] {
        let g = &self.gens;
        let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let (a, b) = [(0, 1), (0, 2), (1, 2)]
            .into_iter()
            .min_by(|x, y| dot(&g[x.0], &g[x.1]).total_cmp(&dot(&g[y.0], &g[y.1])))
            .unwrap_or((0, 1));
        let mut m = [g[a][0] + g[b][0], g[a][1] + g[b][1], g[a][2] + g[b][2]];
        let len = dot(&m, &m).sqrt().max(1e-300);
        m.iter_mut().for_each(|x| *x /= len);
        let mut first = self.clone();
        first.gens[a] = m;
        first.splits += 1;
        let mut second = self.clone();
        second.gens[b] = m;
        second.splits += 1;
        [first, second]
    }

    /// `G⁻¹` (rows), `G` holding the generators as columns: `λ = G⁻¹x`.
    fn inverse(&self) -> Option<[[f64; 3]; 3]> {
        let g = &self.gens;
        let m = Matrix3::new(
            g[0][0], g[1][0], g[2][0], g[0][1], g[1][1], g[2][1], g[0][2], g[1][2], g[2][2],
        );
        let inv = m.try_inverse()?;
        Some([
            [inv[(0, 0)], inv[(0, 1)], inv[(0, 2)]],
            [inv[(1, 0)], inv[(1, 1)], inv[(1, 2)]],
            [inv[(2, 0)], inv[(2, 1)], inv[(2, 2)]],
        ])
    }
}

/// State of one visibility binary `b_jk`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pair {
    Free,
    In,
    Out,
}

/// One B&B node.
#[derive(Debug, Clone)]
struct Node {
    /// `b_jk` for `k = 2..=K` at index `(k − 2)·C + j`.
    pairs: Vec<Pair>,
    /// Altitude interval of the spatial branches per step (index `k − 1`).
    zlo: Vec<f64>,
    zhi: Vec<f64>,
    /// Lower bounds on the altitude per step (index `k − 1`), once solved.
    zmin: Option<Vec<f64>>,
    /// Whether `zmin` holds the relaxation minimum of every step in the bound
    /// (otherwise some steps hold the parent's values, still valid bounds).
    zmin_full: bool,
    /// The parent's altitude bounds (valid here: the region is a subset) and
    /// the step of the `In` pair that made this node, if any, for a lazy
    /// relaxation of that step only.
    zmin_hint: Option<(Vec<f64>, Option<usize>)>,
    /// The collision pair `(other, k)` whose separation a relaxation solution
    /// of this node breaks most (among those still allowed to split), with the
    /// unit direction of that solution from the other agent.
    violation: Option<(usize, usize, [f64; 3])>,
    /// Direction cones kept from other agents (at most one per pair).
    pieces: Vec<Piece>,
    /// Positions (steps `1..=K`) of a feasible plan in this node's region:
    /// its plan LP's, or its parent's when that one lies in the region.
    plan_pos: Option<Vec<[f64; 3]>>,
    /// The controls minimising `z_k` (index `k − 1`) over the relaxation of
    /// this node or of its nearest ancestor that solved it.
    relax_sols: Vec<Option<Vec<f64>>>,
    bound: f64,
    splits: u32,
    depth: u32,
}

struct Queued {
    bound: f64,
    depth: u32,
    seq: u64,
    node: Node,
}

impl PartialEq for Queued {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Queued {
    /// Best first: smallest bound, then deepest, then oldest (max-heap order).
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .bound
            .total_cmp(&self.bound)
            .then(self.depth.cmp(&other.depth))
            .then(other.seq.cmp(&self.seq))
    }
}

/// Queues `node` for the best-first search under the next sequence number.
fn enqueue(heap: &mut BinaryHeap<Queued>, seq: &mut u64, node: Node) {
    *seq += 1;
    heap.push(Queued {
        bound: node.bound,
        depth: node.depth,
        seq: *seq,
        node,
    });
}

/// Outcome of one LP.
enum Lp {
    /// A minimiser and, when the solver proved one, a lower bound of the LP's
    /// linear objective `qᵀu` over its rows.
    Solved(Vec<f64>, Option<f64>),
    Infeasible,
    Failed,
}

/// What a node's relaxation proves: altitude lower bounds per step (index
/// `k − 1`) and the positions of one relaxation solution, if one was solved.
struct Relaxation {
    zmin: Vec<f64>,
    /// The minimiser of `z_k` per step (index `k − 1`), solved here or inherited.
    sols: Vec<Option<Vec<f64>>>,
    reference: Option<Vec<[f64; 3]>>,
    violation: Option<(usize, usize, [f64; 3])>,
}

/// The prepared NMIP of one problem.
struct Nmip<'a, 'p> {
    ev: &'a Evaluator<'p>,
    s: &'a ContinuousBnbSettings,
    budget: &'a Budget,
    k_max: usize,
    c: usize,
    n: usize,
    force: f64,
    /// Positions and velocities at steps `1..=K` (index `k − 1`), per axis.
    pos: Vec<[Affine; 3]>,
    /// Conservative reachable box per step (index `k − 1`) and axis.
    reach_lo: Vec<[f64; 3]>,
    reach_hi: Vec<[f64; 3]>,
    /// Limits without and with the plan-LP margin.
    relax_base: Rows,
    plan_base: Rows,
    /// Own noise variance at step 1 per target, if it is observed there.
    own1: Vec<Option<f64>>,
    /// Lowest altitude from which the reachable box can see target `j` at step
    /// `k` (`[k − 1][j]`): bnb's `z_need`, the horizontal distance from the
    /// predicted mean to the box over `tan` per axis (loosened like the
    /// relaxation). `σ(z)` grows with `z`, so an update of `(j, k)` has noise at
    /// least `R(max(ẑ_k, z_need))`.
    z_need: Vec<Vec<f64>>,
    lp_solves: u64,
    /// The last clarabel solver of each [`Slot`], reused while its sparsity
    /// pattern fits.
    cache: [Option<CachedLp>; 2],
}

/// The two kinds of LP, each with its own cached solver.
#[derive(Debug, Clone, Copy)]
enum Slot {
    Relaxation = 0,
    Plan = 1,
}

/// A set-up clarabel solver and the problem structure it was set up for.
struct CachedLp {
    solver: DefaultSolver<f64>,
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    reg: f64,
}

impl<'a, 'p> Nmip<'a, 'p> {
    fn new(ev: &'a Evaluator<'p>, s: &'a ContinuousBnbSettings, budget: &'a Budget) -> Self {
        let pr = ev.problem;
        let uav = &pr.uav;
        let k_max = ev.horizon();
        let c = ev.n_targets();
        let n = 3 * k_max;
        let (dt, rho, gamma) = (uav.dt, uav.drag, uav.gamma());
        let force = uav.max_force();
        let vmax = [uav.max_speed_xy, uav.max_speed_xy, uav.max_speed_z];
        let zero = || Affine {
            c: 0.0,
            g: vec![0.0; n],
        };
        let mut p: [Affine; 3] = [zero(), zero(), zero()];
        let mut v: [Affine; 3] = [zero(), zero(), zero()];
        for a in 0..3 {
            p[a].c = pr.state[a];
            v[a].c = pr.state[3 + a];
        }
        let mut pos = Vec::with_capacity(k_max);
        let mut vel = Vec::with_capacity(k_max);
        for k in 0..k_max {
            for a in 0..3 {
                p[a].c += dt * v[a].c;
                for i in 0..n {
                    p[a].g[i] += dt * v[a].g[i];
                }
                v[a].c *= rho;
                for gi in v[a].g.iter_mut() {
                    *gi *= rho;
                }
                v[a].g[3 * k + a] += gamma;
            }
            pos.push(p.clone());
            vel.push(v.clone());
        }
        // Interval over-approximation of the reachable positions.
        let band = |a: usize| {
            if a == 2 {
                (uav.min_altitude, uav.max_altitude)
            } else {
                (-uav.world_half_width, uav.world_half_width)
            }
        };
        let mut reach_lo = Vec::with_capacity(k_max);
        let mut reach_hi = Vec::with_capacity(k_max);
        let mut plo = [pr.state[0], pr.state[1], pr.state[2]];
        let mut phi = plo;
        let mut vlo = [pr.state[3], pr.state[4], pr.state[5]];
        let mut vhi = vlo;
        // Intervals before the clamp of their own step: a limit they satisfy
        // is implied by the earlier ones and its row is left out.
        let mut pos_pre = vec![[(0.0, 0.0); 3]; k_max];
        let mut vel_pre = vec![[(0.0, 0.0); 3]; k_max];
        for k in 0..k_max {
            let mut lo = [0.0; 3];
            let mut hi = [0.0; 3];
            for a in 0..3 {
                plo[a] += dt * vlo[a];
                phi[a] += dt * vhi[a];
                pos_pre[k][a] = (plo[a], phi[a]);
                let (l, h) = band(a);
                if k > 0 {
                    plo[a] = plo[a].max(l - RELAX_ABS);
                    phi[a] = phi[a].min(h + RELAX_ABS);
                }
                lo[a] = plo[a];
                hi[a] = phi[a].max(plo[a]);
                let (x1, x2) = (rho * vlo[a], rho * vhi[a]);
                vlo[a] = x1.min(x2) - gamma * force * (1.0 + RELAX_REL) - RELAX_ABS;
                vhi[a] = x1.max(x2) + gamma * force * (1.0 + RELAX_REL) + RELAX_ABS;
                vel_pre[k][a] = (vlo[a], vhi[a]);
                vlo[a] = vlo[a].max(-vmax[a] - RELAX_ABS);
                vhi[a] = vhi[a].min(vmax[a] + RELAX_ABS);
                vhi[a] = vhi[a].max(vlo[a]);
            }
            reach_lo.push(lo);
            reach_hi.push(hi);
        }
        let build = |margin: f64, ctrl: f64| {
            let mut rows = Rows::new(n);
            rows.control = Some(ctrl);
            let mut e = zero();
            for i in 0..n {
                e.g.iter_mut().for_each(|x| *x = 0.0);
                e.g[i] = 1.0;
                rows.le(&[(1.0, &e)], ctrl);
                rows.ge(&[(1.0, &e)], -ctrl);
            }
            for k in 0..k_max {
                for a in 0..3 {
                    let (vl, vh) = vel_pre[k][a];
                    if vh > vmax[a] - margin {
                        rows.le(&[(1.0, &vel[k][a])], vmax[a] - margin);
                    }
                    if vl < -vmax[a] + margin {
                        rows.ge(&[(1.0, &vel[k][a])], -vmax[a] + margin);
                    }
                    if k > 0 {
                        let (l, h) = band(a);
                        let (pl, ph) = pos_pre[k][a];
                        if ph > h - margin {
                            rows.le(&[(1.0, &pos[k][a])], h - margin);
                        }
                        if pl < l + margin {
                            rows.ge(&[(1.0, &pos[k][a])], l + margin);
                        }
                    }
                }
            }
            rows
        };
        let relax_base = build(-RELAX_ABS, force * (1.0 + RELAX_REL) + RELAX_ABS);
        let plan_base = build(s.limit_margin, force);
        let p1 = Self::position(&pos, 1, &[]);
        let own1 = (0..c)
            .map(|j| (k_max >= 1 && ev.observes(1, j, p1)).then(|| pr.r2(p1[2])))
            .collect();
        let sensor = &pr.sensor;
        let z_need = (1..=k_max)
            .map(|k| {
                (0..c)
                    .map(|j| {
                        if k < 2 {
                            return f64::NEG_INFINITY;
                        }
                        let m = ev.predicted_mean(k, j);
                        let (lo, hi) = (reach_lo[k - 1], reach_hi[k - 1]);
                        let dist = |x: f64, l: f64, h: f64| (l - x).max(x - h).max(0.0);
                        let need =
                            |d: f64, t: f64| (d - RELAX_ABS).max(0.0) / (t * (1.0 + RELAX_REL));
                        let z = need(dist(m[0], lo[0], hi[0]), sensor.tan_half_x)
                            .max(need(dist(m[1], lo[1], hi[1]), sensor.tan_half_y));
                        z - ZMIN_SLACK * (1.0 + z.abs())
                    })
                    .collect()
            })
            .collect();
        Nmip {
            ev,
            s,
            budget,
            k_max,
            c,
            n,
            force,
            pos,
            reach_lo,
            reach_hi,
            relax_base,
            plan_base,
            own1,
            z_need,
            lp_solves: 0,
            cache: [None, None],
        }
    }

    /// Position at step `k` (1-based) for controls `u` (empty = the constant part).
    fn position(pos: &[[Affine; 3]], k: usize, u: &[f64]) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (a, o) in out.iter_mut().enumerate() {
            let f = &pos[k - 1][a];
            *o = f.c + f.g.iter().zip(u).map(|(g, x)| g * x).sum::<f64>();
        }
        out
    }

    fn n_pairs(&self) -> usize {
        self.k_max.saturating_sub(1) * self.c
    }

    /// Whether target `j` could be in the footprint at step `k ≥ 2` under the
    /// node's altitude ceiling, together with the node's required targets of
    /// that step (conservative: a necessary condition).
    fn possible(&self, node: &Node, k: usize, j: usize) -> bool {
        let sensor = &self.ev.problem.sensor;
        let m = self.ev.predicted_mean(k, j);
        let (lo, hi) = (self.reach_lo[k - 1], self.reach_hi[k - 1]);
        let zup = hi[2].min(node.zhi[k - 1]);
        let (lx, ly) = sensor.half_extent(zup.max(0.0));
        let (lx, ly) = (
            lx * (1.0 + RELAX_REL) + RELAX_ABS,
            ly * (1.0 + RELAX_REL) + RELAX_ABS,
        );
        let dist = |x: f64, l: f64, h: f64| (l - x).max(x - h).max(0.0);
        if dist(m[0], lo[0], hi[0]) > lx || dist(m[1], lo[1], hi[1]) > ly {
            return false;
        }
        // One footprint must also hold the targets required at this step.
        (0..self.c).all(|i| {
            if node.pairs[(k - 2) * self.c + i] != Pair::In {
                return true;
            }
            let q = self.ev.predicted_mean(k, i);
            (q[0] - m[0]).abs() <= 2.0 * lx && (q[1] - m[1]).abs() <= 2.0 * ly
        })
    }

    /// Covariance cost `Σ_k tr(P_k)` of target `j` with own updates `own[k − 1]`.
    fn target_cost(&self, j: usize, own: &[Option<f64>]) -> f64 {
        let kf = &self.ev.problem.kalman;
        let mut p = self.ev.prior_covs()[j];
        let mut total = 0.0;
        for k in 1..=self.k_max {
            p = kf.predict_cov(&p);
            for &r2 in self.ev.other_updates(k, j) {
                p = kf.update_cov(&p, r2);
            }
            if let Some(r2) = own[k - 1] {
                p = kf.update_cov(&p, r2);
            }
            total += p.trace();
        }
        total
    }

    /// The own-update pattern of target `j` in the bound of `node` with altitude
    /// lower bounds `zmin`.
    fn bound_pattern(&self, node: &Node, zmin: &[f64], j: usize, out: &mut Vec<Option<f64>>) {
        out.clear();
        out.push(self.own1.get(j).copied().flatten());
        for k in 2..=self.k_max {
            let st = node.pairs[(k - 2) * self.c + j];
            let upd = match st {
                Pair::In => true,
                Pair::Out => false,
                Pair::Free => self.possible(node, k, j),
            };
            out.push(upd.then(|| self.ev.problem.r2(zmin[k - 1].max(self.z_need[k - 1][j]))));
        }
    }

    /// Per-target bounds of `node`.
    fn target_bounds(&self, node: &Node, zmin: &[f64]) -> Vec<f64> {
        let mut pat = Vec::with_capacity(self.k_max);
        (0..self.c)
            .map(|j| {
                self.bound_pattern(node, zmin, j, &mut pat);
                self.target_cost(j, &pat)
            })
            .collect()
    }

    /// The static lower bound on each step's altitude (index `k − 1`): the
    /// reachable floor, the node's altitude split, and the altitude from which
    /// one footprint can hold every target the node requires at that step (each
    /// one's `z_need`, and half their spread per axis over `tan`), loosened
    /// like the relaxation.
    fn fallback_zmin(&self, node: &Node) -> Vec<f64> {
        let sensor = &self.ev.problem.sensor;
        let tans = [sensor.tan_half_x, sensor.tan_half_y];
        (0..self.k_max)
            .map(|i| {
                let mut z = self.reach_lo[i][2].max(node.zlo[i]);
                let k = i + 1;
                if k < 2 {
                    return z;
                }
                let mut lo = [f64::INFINITY; 2];
                let mut hi = [f64::NEG_INFINITY; 2];
                for j in 0..self.c {
                    if node.pairs[(k - 2) * self.c + j] != Pair::In {
                        continue;
                    }
                    z = z.max(self.z_need[i][j]);
                    let m = self.ev.predicted_mean(k, j);
                    for a in 0..2 {
                        lo[a] = lo[a].min(m[a]);
                        hi[a] = hi[a].max(m[a]);
                    }
                }
                for a in 0..2 {
                    if hi[a] > lo[a] {
                        let w = (0.5 * (hi[a] - lo[a]) - RELAX_ABS).max(0.0)
                            / (tans[a] * (1.0 + RELAX_REL));
                        z = z.max(w - ZMIN_SLACK * (1.0 + w.abs()));
                    }
                }
                z
            })
            .collect()
    }

    /// Rows of the node's footprint and altitude-split constraints.
    fn node_rows(&self, node: &Node, plan: bool) -> Rows {
        let sensor = &self.ev.problem.sensor;
        let mut rows = Rows::new(self.n);
        let (scale, shrink) = if plan {
            (
                1.0 - self.s.footprint_margin_rel,
                self.s.footprint_margin_abs,
            )
        } else {
            (1.0 + RELAX_REL, -RELAX_ABS)
        };
        let tans = [sensor.tan_half_x, sensor.tan_half_y];
        for k in 2..=self.k_max {
            let p = &self.pos[k - 1];
            let (lo, hi) = (self.reach_lo[k - 1], self.reach_hi[k - 1]);
            // The footprint rows of every required target of step k share
            // their left-hand side per axis and sign, so only the tightest
            // right-hand side counts: the smallest and the largest mean.
            let mut m_lo = [f64::INFINITY; 2];
            let mut m_hi = [f64::NEG_INFINITY; 2];
            for j in 0..self.c {
                if node.pairs[(k - 2) * self.c + j] != Pair::In {
                    continue;
                }
                let m = self.ev.predicted_mean(k, j);
                for a in 0..2 {
                    m_lo[a] = m_lo[a].min(m[a]);
                    m_hi[a] = m_hi[a].max(m[a]);
                }
            }
            for a in 0..2 {
                let t = tans[a] * scale;
                // x − t z ≤ min m − shrink and −x − t z ≤ −max m − shrink. Without
                // a required target the rows stay, redundant over the reachable
                // box by INACTIVE_SLACK, so every node's LP has one sparsity
                // pattern and the cached solver is updated in place.
                let (upper, lower) = if m_lo[a] <= m_hi[a] {
                    (m_lo[a] - shrink, -m_hi[a] - shrink)
                } else {
                    (
                        hi[a] - t * lo[2] + INACTIVE_SLACK,
                        -lo[a] - t * lo[2] + INACTIVE_SLACK,
                    )
                };
                rows.le(&[(1.0, &p[a]), (-t, &p[2])], upper);
                rows.le(&[(-1.0, &p[a]), (-t, &p[2])], lower);
            }
            let zhi = if node.zhi[k - 1].is_finite() {
                node.zhi[k - 1]
            } else {
                hi[2] + INACTIVE_SLACK
            };
            let zlo = if node.zlo[k - 1].is_finite() {
                node.zlo[k - 1]
            } else {
                lo[2] - INACTIVE_SLACK
            };
            rows.le(&[(1.0, &p[2])], zhi);
            rows.ge(&[(1.0, &p[2])], zlo);
        }
        if !plan {
            let d = self.ev.problem.collision_distance;
            for piece in &node.pieces {
                let (Some(o), Some(inv)) =
                    (self.ev.problem.others.get(piece.other), piece.inverse())
                else {
                    continue;
                };
                let Some(p) = self.pos.get(piece.k - 1) else {
                    continue;
                };
                let q = o.positions[piece.k - 1];
                let mut h = [0.0; 3];
                for row in &inv {
                    // λ_i = row·(p − q) ≥ 0.
                    let rq = row[0] * q[0] + row[1] * q[1] + row[2] * q[2];
                    rows.ge(
                        &[(row[0], &p[0]), (row[1], &p[1]), (row[2], &p[2])],
                        rq - RELAX_ABS,
                    );
                    for a in 0..3 {
                        h[a] += row[a];
                    }
                }
                // Σλ ≥ ‖p − q‖ ≥ d_t (unit generators).
                let hq = h[0] * q[0] + h[1] * q[1] + h[2] * q[2];
                rows.ge(
                    &[(h[0], &p[0]), (h[1], &p[1]), (h[2], &p[2])],
                    hq + d * (1.0 - RELAX_REL) - RELAX_ABS,
                );
            }
        }
        rows
    }

    /// Separating half-spaces from the other agents' planned positions through
    /// the reference positions `reference[k − 1]`.
    fn collision_rows(&self, reference: &[[f64; 3]]) -> Rows {
        let pr = self.ev.problem;
        let d = pr.collision_distance + self.s.limit_margin;
        let mut rows = Rows::new(self.n);
        for k in 2..=self.k_max {
            let (lo, hi) = (self.reach_lo[k - 1], self.reach_hi[k - 1]);
            for o in &pr.others {
                let q = o.positions[k - 1];
                // Skip an agent the reachable box keeps farther than d_t.
                let gap2: f64 = (0..3)
                    .map(|a| (lo[a] - q[a]).max(q[a] - hi[a]).max(0.0).powi(2))
                    .sum();
                if gap2 > (d + 1e-3) * (d + 1e-3) {
                    continue;
                }
                let r = reference.get(k - 1).copied().unwrap_or(q);
                let mut nrm = [r[0] - q[0], r[1] - q[1], r[2] - q[2]];
                let len = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt();
                if len > 1e-9 {
                    nrm.iter_mut().for_each(|x| *x /= len);
                } else {
                    let mid = 0.5 * (pr.uav.min_altitude + pr.uav.max_altitude);
                    nrm = [0.0, 0.0, if q[2] < mid { 1.0 } else { -1.0 }];
                }
                let p = &self.pos[k - 1];
                let bound = nrm[0] * q[0] + nrm[1] * q[1] + nrm[2] * q[2] + d;
                rows.ge(&[(nrm[0], &p[0]), (nrm[1], &p[1]), (nrm[2], &p[2])], bound);
            }
        }
        rows
    }

    /// Solves `min qᵀu + reg·Σ(u/F)²` over `rows` (in the solver slot `slot`).
    fn solve(&mut self, slot: Slot, rows: &Rows, q: &[f64], reg: f64) -> Lp {
        self.solve_each(slot, rows, std::slice::from_ref(&q.to_vec()), reg)
            .pop()
            .unwrap_or(Lp::Failed)
    }

    /// Solves `min qᵀu + reg·Σ(u/F)²` over `rows` for each `q` of `qs` with
    /// the configured [`LpMethod`]. The dense simplex replaces the quadratic
    /// regulariser by `reg·Σ|u|/F` (a tie-break of least control effort) and
    /// proves each solved LP's lower bound from its multipliers; an LP it
    /// leaves unsettled (pivot cap, an unchecked infeasibility) is handed to
    /// clarabel.
    fn solve_each(&mut self, slot: Slot, rows: &Rows, qs: &[Vec<f64>], reg: f64) -> Vec<Lp> {
        let Some(ctrl) = rows.control.filter(|_| self.s.lp == LpMethod::DenseSimplex) else {
            return self.solve_each_clarabel(slot, rows, qs, reg);
        };
        let n = self.n;
        let skip = 2 * n;
        let (a, b) = (&rows.g[skip * n..], &rows.h[skip..]);
        let lo = vec![-ctrl; n];
        let hi = vec![ctrl; n];
        let l1 = vec![reg / self.force.max(1e-300); n];
        let mut out = Vec::with_capacity(qs.len());
        for q in qs {
            if self.budget.expired() {
                out.push(Lp::Failed);
                continue;
            }
            self.lp_solves += 1;
            let settled = match dense_lp::solve(a, b, &lo, &hi, q, &l1) {
                DenseLp::Optimal { x, y } => {
                    let bound = (reg == 0.0).then(|| dense_lp::dual_bound(a, b, &lo, &hi, q, &y));
                    Some(Lp::Solved(x, bound))
                }
                DenseLp::Infeasible { y } if dense_lp::certifies_infeasible(a, b, &lo, &hi, &y) => {
                    Some(Lp::Infeasible)
                }
                DenseLp::Infeasible { .. } | DenseLp::Failed => None,
            };
            out.push(match settled {
                Some(lp) => lp,
                None => self
                    .solve_each_clarabel(slot, rows, std::slice::from_ref(q), reg)
                    .pop()
                    .unwrap_or(Lp::Failed),
            });
        }
        out
    }

    /// Solves `min qᵀu + reg·Σ(u/F)²` over `rows` for each `q` of `qs`.
    ///
    /// The solver of `slot` is reused whenever the constraint matrix has its
    /// sparsity pattern and the regulariser is unchanged: clarabel's data
    /// updates (`update_A`, `update_b`, `update_q`) overwrite the values under
    /// the equilibration of its first problem, and its KKT structure, ordering
    /// and symbolic factorisation are kept. Otherwise a new solver is set up.
    fn solve_each_clarabel(
        &mut self,
        slot: Slot,
        rows: &Rows,
        qs: &[Vec<f64>],
        reg: f64,
    ) -> Vec<Lp> {
        let mut out = Vec::with_capacity(qs.len());
        let (m, n) = (rows.len(), self.n);
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for col in 0..n {
            for r in 0..m {
                let v = rows.g[r * n + col];
                if v != 0.0 {
                    rowval.push(r);
                    nzval.push(v);
                }
            }
            colptr.push(rowval.len());
        }
        let mut cached = self.cache[slot as usize].take().filter(|c| {
            c.reg.to_bits() == reg.to_bits() && c.colptr == colptr && c.rowval == rowval
        });
        let mut stale = cached.is_some();
        let a = CscMatrix::new(m, n, colptr, rowval, nzval);
        for q in qs {
            let remaining = match self.budget.deadline {
                Some(d) => {
                    let now = Instant::now();
                    if now >= d {
                        out.push(Lp::Failed);
                        continue;
                    }
                    (d - now).as_secs_f64()
                }
                None => f64::INFINITY,
            };
            self.lp_solves += 1;
            let run = catch_unwind(AssertUnwindSafe(|| {
                let reuse = match cached.as_mut() {
                    Some(c) => {
                        let sv = &mut c.solver;
                        let settings = DefaultSettings {
                            time_limit: remaining,
                            ..sv.settings().clone()
                        };
                        sv.update_settings(settings).is_ok()
                            && sv.update_q(q).is_ok()
                            && (!stale
                                || (sv.update_A(&a.nzval).is_ok() && sv.update_b(&rows.h).is_ok()))
                    }
                    None => false,
                };
                stale = false;
                if !reuse {
                    let p = if reg > 0.0 {
                        let d = 2.0 * reg / (self.force * self.force).max(1e-300);
                        CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), vec![d; n])
                    } else {
                        CscMatrix::zeros((n, n))
                    };
                    let cones: [SupportedConeT<f64>; 1] = [NonnegativeConeT(m)];
                    let settings = self.clarabel_settings(remaining);
                    cached = DefaultSolver::new(&p, q, &a, &rows.h, &cones, settings)
                        .ok()
                        .map(|solver| CachedLp {
                            solver,
                            colptr: a.colptr.clone(),
                            rowval: a.rowval.clone(),
                            reg,
                        });
                }
                let sv = &mut cached.as_mut()?.solver;
                sv.solve();
                Some((sv.solution.status, sv.solution.x.clone()))
            }));
            out.push(match run {
                Ok(Some((SolverStatus::Solved, x))) if x.iter().all(|v| v.is_finite()) => {
                    Lp::Solved(x, None)
                }
                Ok(Some((SolverStatus::PrimalInfeasible, _))) => Lp::Infeasible,
                Ok(_) => Lp::Failed,
                Err(_) => {
                    cached = None;
                    Lp::Failed
                }
            });
        }
        self.cache[slot as usize] = cached;
        out
    }

    /// clarabel's settings of every LP: no presolve (it would forbid the data
    /// updates), no equilibration and no iterative refinement. The LPs are
    /// small and in SI units (metres, newtons: coefficients of order one), so
    /// both cost instructions without changing a result on the instance
    /// library (results/solve/README.md); the convergence tolerances stay
    /// clarabel's defaults, far inside `ZMIN_SLACK` and the gap.
    fn clarabel_settings(&self, time_limit: f64) -> DefaultSettings<f64> {
        DefaultSettings {
            verbose: false,
            presolve_enable: false,
            equilibrate_enable: false,
            iterative_refinement_enable: false,
            time_limit,
            direct_solve_method: self.s.kkt.as_str().to_string(),
            ..DefaultSettings::default()
        }
    }

    /// Whether the plan with positions `pos` (steps `1..=K`) lies in the
    /// node's region as far as its plan LP would constrain it: every required
    /// pair observed (the evaluator's test) and every altitude split kept.
    fn holds(&self, node: &Node, pos: &[[f64; 3]]) -> bool {
        (2..=self.k_max).all(|k| {
            let p = pos[k - 1];
            p[2] >= node.zlo[k - 1]
                && p[2] <= node.zhi[k - 1]
                && (0..self.c).all(|j| {
                    node.pairs[(k - 2) * self.c + j] != Pair::In || self.ev.observes(k, j, p)
                })
        })
    }

    /// Steps (1-based) whose altitude enters the node's bound.
    fn bound_steps(&self, node: &Node) -> Vec<usize> {
        (2..=self.k_max)
            .filter(|&k| {
                (0..self.c).any(|j| match node.pairs[(k - 2) * self.c + j] {
                    Pair::In => true,
                    Pair::Out => false,
                    Pair::Free => self.possible(node, k, j),
                })
            })
            .collect()
    }

    /// Altitude lower bounds from the relaxation, and a relaxation solution's
    /// positions; `None` when the relaxation is infeasible (the region is empty).
    /// Only `steps` are solved; the other entries of `zmin` are kept.
    fn relax(&mut self, node: &Node, steps: Vec<usize>, mut zmin: Vec<f64>) -> Option<Relaxation> {
        let mut rows = self.relax_base.clone();
        rows.extend(&self.node_rows(node, false));
        let mut reference = None;
        let mut violation: Option<(f64, usize, usize, [f64; 3])> = None;
        let cap = self.s.max_collision_splits.max(0) as u32;
        // An ancestor's minimiser of z_k that satisfies this node's rows is
        // this node's minimiser too (its region is a subset): no LP for k.
        let (inherited, to_solve): (Vec<usize>, Vec<usize>) = steps.iter().partition(|&&k| {
            node.relax_sols[k - 1]
                .as_deref()
                .is_some_and(|x| rows.satisfied_by(x, INHERIT_TOL))
        });
        let qs: Vec<Vec<f64>> = to_solve
            .iter()
            .map(|&k| self.pos[k - 1][2].g.clone())
            .collect();
        let solved = self.solve_each(Slot::Relaxation, &rows, &qs, 0.0);
        let last_q = qs.last().cloned();
        let mut sols = node.relax_sols.clone();
        let mut solved = to_solve.into_iter().zip(solved);
        let mut results = Vec::with_capacity(steps.len());
        for &k in &steps {
            if inherited.contains(&k) {
                let x = node.relax_sols[k - 1].clone().unwrap_or_default();
                // Its bound is in `zmin` already: the ancestor that solved
                // this LP raised its own, and every descendant inherits it.
                results.push((k, Lp::Solved(x, Some(f64::NEG_INFINITY))));
            } else if let Some(r) = solved.next() {
                results.push(r);
            }
        }
        let mut steer = Vec::with_capacity(results.len());
        for (k, lp) in results {
            match lp {
                Lp::Solved(x, proven) => {
                    sols[k - 1] = Some(x.clone());
                    // The proven bound of the LP when the solver gave one,
                    // else its minimiser's altitude (both loosened).
                    let z = match proven {
                        Some(b) => self.pos[k - 1][2].c + b,
                        None => Self::position(&self.pos, k, &x)[2],
                    };
                    let lb = z - ZMIN_SLACK * (1.0 + z.abs());
                    zmin[k - 1] = zmin[k - 1].max(lb);
                    steer.push(x);
                }
                Lp::Infeasible => return None,
                Lp::Failed => {}
            }
        }
        // With collision cones the cone subdivision steers by the violating
        // direction of a relaxation minimiser: clarabel's interior-point
        // minimiser lies central on the optimal face and the subdivision
        // converges, where a simplex vertex (on a cone face) can stall until
        // `max_collision_splits` (module docs). So such a node steers by one
        // clarabel minimiser (of its last step's LP); its bounds stay the
        // simplex's.
        if !node.pieces.is_empty() && self.s.lp == LpMethod::DenseSimplex {
            if let Some(q) = last_q {
                if let Some(Lp::Solved(x, _)) = self
                    .solve_each_clarabel(Slot::Relaxation, &rows, &[q], 0.0)
                    .pop()
                {
                    steer = vec![x];
                }
            }
        }
        for x in steer {
            let traj: Vec<[f64; 3]> = (1..=self.k_max)
                .map(|kk| Self::position(&self.pos, kk, &x))
                .collect();
            let d = self.ev.problem.collision_distance;
            for (kk, pk) in traj.iter().enumerate().skip(1) {
                for (i, o) in self.ev.problem.others.iter().enumerate() {
                    let q = o.positions[kk];
                    let dist =
                        ((pk[0] - q[0]).powi(2) + (pk[1] - q[1]).powi(2) + (pk[2] - q[2]).powi(2))
                            .sqrt();
                    let v = d - dist;
                    let capped = node
                        .pieces
                        .iter()
                        .any(|p| p.other == i && p.k == kk + 1 && p.splits >= cap)
                        || cap == 0;
                    if v > SEPARATION_TOL
                        && !capped
                        && dist > 1e-9
                        && violation.is_none_or(|(w, ..)| v > w)
                    {
                        let u = [
                            (pk[0] - q[0]) / dist,
                            (pk[1] - q[1]) / dist,
                            (pk[2] - q[2]) / dist,
                        ];
                        violation = Some((v, i, kk + 1, u));
                    }
                }
            }
            reference = Some(traj);
        }
        Some(Relaxation {
            zmin,
            sols,
            reference,
            violation: violation.map(|(_, i, k, u)| (i, k, u)),
        })
    }

    /// Normalised altitude weights of the plan LP: the sensitivity of the cost of
    /// the node's required observations to each step's altitude at `z`.
    fn weights(&self, node: &Node, z: &[f64]) -> Vec<f64> {
        let pr = self.ev.problem;
        let mut w = vec![0.0; self.k_max];
        let mut own = Vec::with_capacity(self.k_max);
        for j in 0..self.c {
            own.clear();
            own.push(self.own1.get(j).copied().flatten());
            for k in 2..=self.k_max {
                let req = node.pairs[(k - 2) * self.c + j] == Pair::In;
                own.push(req.then(|| pr.r2(z[k - 1])));
            }
            let base = self.target_cost(j, &own);
            for k in 2..=self.k_max {
                if own[k - 1].is_none() {
                    continue;
                }
                let h = SENS_STEP * z[k - 1].abs().max(1.0);
                let keep = own[k - 1];
                own[k - 1] = Some(pr.r2(z[k - 1] + h));
                w[k - 1] += ((self.target_cost(j, &own) - base) / h).max(0.0);
                own[k - 1] = keep;
            }
        }
        let wmax = w.iter().copied().fold(0.0, f64::max);
        if wmax > 0.0 {
            w.iter_mut().for_each(|x| *x /= wmax);
        }
        w
    }

    /// Solves the node's plan LP with collision half-spaces through `reference`.
    fn plan_lp(
        &mut self,
        node: &Node,
        w: &[f64],
        reference: &[[f64; 3]],
    ) -> Option<(Vec<Control>, f64)> {
        let mut rows = self.plan_base.clone();
        rows.extend(&self.node_rows(node, true));
        rows.extend(&self.collision_rows(reference));
        let mut q = vec![0.0; self.n];
        for k in 2..=self.k_max {
            if w[k - 1] > 0.0 {
                for (qi, gi) in q.iter_mut().zip(&self.pos[k - 1][2].g) {
                    *qi += w[k - 1] * gi;
                }
            }
        }
        let any_w = w.iter().any(|&x| x > 0.0);
        let reg = if any_w { self.s.regularization } else { 1.0 };
        match self.solve(Slot::Plan, &rows, &q, reg) {
            Lp::Solved(x, _) => {
                let f = self.force;
                let obj: f64 = (2..=self.k_max)
                    .map(|k| w[k - 1] * Self::position(&self.pos, k, &x)[2])
                    .sum();
                let controls = (0..self.k_max)
                    .map(|k| {
                        [
                            x[3 * k].clamp(-f, f),
                            x[3 * k + 1].clamp(-f, f),
                            x[3 * k + 2].clamp(-f, f),
                        ]
                    })
                    .collect();
                Some((controls, obj))
            }
            _ => None,
        }
    }
}

/// The best feasible plan so far.
struct Incumbent {
    controls: Vec<Control>,
    objective: f64,
    surrogate: Option<f64>,
}

/// Scores `controls` and keeps them if they beat the incumbent; the positions
/// at steps `1..=K` when they are feasible.
fn consider(
    ev: &Evaluator,
    best: &mut Option<Incumbent>,
    controls: Vec<Control>,
    surrogate: Option<f64>,
) -> Option<Vec<[f64; 3]>> {
    let e = ev.evaluate(&controls);
    if !e.feasible || !e.objective.is_finite() {
        return None;
    }
    let pos: Vec<[f64; 3]> = e
        .states
        .iter()
        .skip(1)
        .map(|x| [x[0], x[1], x[2]])
        .collect();
    if best.as_ref().is_none_or(|b| e.objective < b.objective) {
        *best = Some(Incumbent {
            controls,
            objective: e.objective,
            surrogate,
        });
    }
    Some(pos)
}

impl Planner for ContinuousBnb {
    fn name(&self) -> &str {
        "bnb-continuous"
    }

    fn plan(&mut self, problem: &Problem, budget: &Budget) -> Result<Plan, PlanError> {
        self.plan_with(&Evaluator::new(problem)?, budget)
    }

    fn plan_with(&mut self, ev: &Evaluator<'_>, budget: &Budget) -> Result<Plan, PlanError> {
        let problem = ev.problem;
        if problem.visibility != crate::problem::Visibility::Mean
            || problem.objective != crate::problem::Objective::Known
        {
            // The model's visibility binaries test the predicted mean only,
            // and its updates are the known-origin ones (no q₂ of `irf`).
            return Ok(Plan::unsupported(problem));
        }
        let s = &self.settings;
        let k_max = ev.horizon();
        let uav = &problem.uav;
        let x0 = problem.state;
        let p1 = [
            x0[0] + uav.dt * x0[3],
            x0[1] + uav.dt * x0[4],
            x0[2] + uav.dt * x0[5],
        ];
        let fallback = || {
            let mut x = x0;
            (0..k_max)
                .map(|_| {
                    let u = uav.brake(&x);
                    x = uav.step(&x, &u);
                    u
                })
                .collect::<Vec<_>>()
        };
        if ev.check_position(1, p1).is_err() {
            // The position at step 1 is fixed: no plan is feasible.
            return Ok(Plan {
                controls: fallback(),
                status: PlanStatus::Infeasible,
                objective: None,
                stats: SolveStats::default(),
            });
        }

        let mut best: Option<Incumbent> = None;
        let levels = super::lattice::levels_of(s.seed_levels) as i64;
        let seed = match s.seed {
            SeedSearch::Bnb => {
                let mut lattice_bnb = BranchAndBound::new(BnbSettings {
                    levels,
                    ..BnbSettings::default()
                });
                lattice_bnb
                    .plan_with(ev, budget)
                    .ok()
                    .filter(|p| p.objective.is_some())
                    .map(|p| p.controls)
            }
            SeedSearch::Greedy => greedy_controls(ev, &Lattice::of_setting(levels, uav)).0,
        };
        if let Some(g) = seed {
            consider(ev, &mut best, g, None);
        }
        if let Some(ws) = &problem.warm_start {
            if ws.len() == k_max {
                consider(ev, &mut best, ws.clone(), None);
            }
        }

        let mut nmip = Nmip::new(ev, s, budget);
        let n_pairs = nmip.n_pairs();
        let c = nmip.c;
        let tol = |inc: f64| s.gap_abs + s.gap_rel * inc.abs();
        let mut heap = BinaryHeap::new();
        let mut seq = 0u64;
        let root = Node {
            pairs: vec![Pair::Free; n_pairs],
            zlo: vec![f64::NEG_INFINITY; k_max],
            zhi: vec![f64::INFINITY; k_max],
            zmin: None,
            zmin_full: false,
            zmin_hint: None,
            violation: None,
            pieces: Vec::new(),
            plan_pos: None,
            relax_sols: vec![None; k_max],
            bound: f64::NEG_INFINITY,
            splits: 0,
            depth: 0,
        };
        enqueue(&mut heap, &mut seq, root);
        let mut nodes = 0u64;
        let mut pruned_min = f64::INFINITY;
        let mut unresolved_min = f64::INFINITY;
        let mut out_of_time = false;
        let incumbent_value =
            |b: &Option<Incumbent>| b.as_ref().map_or(f64::INFINITY, |b| b.objective);

        while let Some(item) = heap.pop() {
            // `max_evaluations` counts the LP solves.
            if budget.expired() || budget.spent(nmip.lp_solves) {
                out_of_time = true;
                heap.push(item);
                break;
            }
            if nodes >= s.max_nodes as u64 {
                heap.push(item);
                break;
            }
            nodes += 1;
            let mut node = item.node;
            let inc = incumbent_value(&best);
            if node.bound >= inc - tol(inc) {
                pruned_min = pruned_min.min(node.bound);
                continue;
            }
            if node.zmin.is_none() {
                let all = nmip.bound_steps(&node);
                let mut base = nmip.fallback_zmin(&node);
                let steps = match node.zmin_hint.take() {
                    Some((hint, only)) => {
                        for (b, h) in base.iter_mut().zip(&hint) {
                            *b = b.max(*h);
                        }
                        match only {
                            Some(k) => all.iter().copied().filter(|&x| x == k).collect(),
                            None => all.clone(),
                        }
                    }
                    None => all.clone(),
                };
                node.zmin_full = steps.len() == all.len();
                // The bound of the static altitude floors first: a node it
                // prunes needs no LP.
                let inc = incumbent_value(&best);
                let cheap: f64 = nmip.target_bounds(&node, &base).iter().sum();
                if cheap >= inc - tol(inc) {
                    pruned_min = pruned_min.min(cheap);
                    continue;
                }
                let Some(Relaxation {
                    zmin,
                    sols,
                    reference: relax_ref,
                    violation,
                }) = nmip.relax(&node, steps, base)
                else {
                    continue; // proven empty
                };
                node.relax_sols = sols;
                node.violation = violation;
                node.bound = nmip.target_bounds(&node, &zmin).iter().sum();
                node.zmin = Some(zmin);
                let inc = incumbent_value(&best);
                if node.bound >= inc - tol(inc) {
                    pruned_min = pruned_min.min(node.bound);
                    continue;
                }
                let zmin = node.zmin.as_deref().unwrap_or(&[]);
                let w = nmip.weights(&node, zmin);
                let mut refs: Vec<Vec<[f64; 3]>> = Vec::new();
                if let Some(r) = relax_ref {
                    refs.push(r);
                }
                if !problem.others.is_empty() {
                    if let Some(b) = &best {
                        let e = ev.evaluate(&b.controls);
                        refs.push(
                            e.states
                                .iter()
                                .skip(1)
                                .map(|x| [x[0], x[1], x[2]])
                                .collect(),
                        );
                    }
                }
                if refs.is_empty() {
                    refs.push(Vec::new());
                }
                // A plan inherited from the parent that lies in this node's
                // region (it observes every required pair and keeps the
                // altitude splits) was scored already: no plan LP.
                let fits = node
                    .plan_pos
                    .as_deref()
                    .is_some_and(|pos| nmip.holds(&node, pos));
                if !fits {
                    node.plan_pos = None;
                    for r in &refs {
                        if let Some((controls, obj)) = nmip.plan_lp(&node, &w, r) {
                            if let Some(pos) = consider(ev, &mut best, controls, Some(obj)) {
                                node.plan_pos = Some(pos);
                                break;
                            }
                        }
                    }
                }
            }
            let Some(zmin) = node.zmin.clone() else {
                continue;
            };
            // Branch on the free, possibly visible pair whose observation is
            // worth most in the bound.
            let tb = nmip.target_bounds(&node, &zmin);
            let mut choice: Option<(f64, usize)> = None;
            let mut pat = Vec::with_capacity(k_max);
            for idx in 0..n_pairs {
                if node.pairs[idx] != Pair::Free {
                    continue;
                }
                let (k, j) = (idx / c + 2, idx % c);
                if !nmip.possible(&node, k, j) {
                    continue;
                }
                nmip.bound_pattern(&node, &zmin, j, &mut pat);
                pat[k - 1] = None;
                let delta = nmip.target_cost(j, &pat) - tb[j];
                if choice.is_none_or(|(d, _)| delta > d) {
                    choice = Some((delta, idx));
                }
            }
            let inc = incumbent_value(&best);
            if let Some((_, idx)) = choice {
                let mut out = node.clone();
                out.pairs[idx] = Pair::Out;
                out.depth += 1;
                out.bound = nmip.target_bounds(&out, &zmin).iter().sum();
                let mut inn = node;
                inn.pairs[idx] = Pair::In;
                inn.depth += 1;
                inn.zmin_hint = inn.zmin.take().map(|z| (z, Some(idx / c + 2)));
                for child in [inn, out] {
                    if child.bound >= inc - tol(inc) {
                        pruned_min = pruned_min.min(child.bound);
                    } else {
                        enqueue(&mut heap, &mut seq, child);
                    }
                }
                continue;
            }
            // A leaf whose bound stays below the incumbent: complete its altitude
            // bounds, then split an altitude.
            let mut zmin = zmin;
            if !node.zmin_full && node.bound < inc - tol(inc) {
                let all = nmip.bound_steps(&node);
                let Some(relaxed) = nmip.relax(&node, all, zmin) else {
                    continue; // proven empty
                };
                zmin = relaxed.zmin;
                node.relax_sols = relaxed.sols;
                node.violation = relaxed.violation;
                node.bound = nmip.target_bounds(&node, &zmin).iter().sum();
                node.zmin = Some(zmin.clone());
                node.zmin_full = true;
            }
            if node.bound >= inc - tol(inc) {
                pruned_min = pruned_min.min(node.bound);
                continue;
            }
            if let Some((other, k, u)) = node.violation {
                let at = node
                    .pieces
                    .iter()
                    .position(|p| p.other == other && p.k == k);
                let pieces = match at {
                    Some(i) => node.pieces[i].subdivide(u),
                    None => Piece::octants(other, k),
                };
                for piece in pieces {
                    let mut child = node.clone();
                    match at {
                        Some(i) => child.pieces[i] = piece,
                        None => child.pieces.push(piece),
                    }
                    child.zmin_hint = child.zmin.take().map(|z| (z, None));
                    child.violation = None;
                    child.plan_pos = None;
                    child.depth += 1;
                    enqueue(&mut heap, &mut seq, child);
                }
                continue;
            }
            let split = if (node.splits as i64) < s.max_altitude_splits && node.plan_pos.is_some() {
                choose_split(&nmip, &node, &zmin)
            } else {
                None
            };
            match split {
                Some((k, cut)) => {
                    for upper in [false, true] {
                        let mut child = node.clone();
                        if upper {
                            child.zlo[k - 1] = cut;
                        } else {
                            child.zhi[k - 1] = cut;
                        }
                        child.zmin_hint = child.zmin.take().map(|z| (z, None));
                        child.violation = None;
                        child.splits += 1;
                        child.depth += 1;
                        enqueue(&mut heap, &mut seq, child);
                    }
                }
                None => unresolved_min = unresolved_min.min(node.bound),
            }
        }

        let open_min = heap.iter().map(|q| q.bound).fold(f64::INFINITY, f64::min);
        let stats_base = |bound: Option<f64>, surrogate: Option<f64>| SolveStats {
            nodes,
            evaluations: nmip.lp_solves,
            surrogate_objective: surrogate,
            bound,
            ..SolveStats::default()
        };
        let Some(b) = best else {
            return Ok(Plan {
                controls: fallback(),
                status: if out_of_time {
                    PlanStatus::TimeLimit
                } else {
                    PlanStatus::Infeasible
                },
                objective: None,
                stats: stats_base(None, None),
            });
        };
        let bound = b
            .objective
            .min(open_min)
            .min(pruned_min)
            .min(unresolved_min);
        let closed = b.objective - bound <= tol(b.objective);
        let status = if closed {
            PlanStatus::Optimal
        } else if out_of_time {
            PlanStatus::TimeLimit
        } else {
            PlanStatus::Heuristic
        };
        Ok(Plan {
            controls: b.controls,
            status,
            objective: Some(b.objective),
            stats: stats_base(bound.is_finite().then_some(bound), b.surrogate),
        })
    }
}

/// The step and cut of an altitude split of a leaf: the step whose plan altitude
/// exceeds its lower bound most (weighted by the sensitivity), cut halfway.
fn choose_split(nmip: &Nmip, node: &Node, zmin: &[f64]) -> Option<(usize, f64)> {
    let w = nmip.weights(node, zmin);
    let mut best: Option<(f64, usize, f64)> = None;
    for k in 2..=nmip.k_max {
        if w[k - 1] <= 0.0 {
            continue;
        }
        let lo = zmin[k - 1];
        let hi = match &node.plan_pos {
            Some(pos) => pos[k - 1][2],
            None => nmip.reach_hi[k - 1][2].min(node.zhi[k - 1]),
        };
        let score = w[k - 1] * (hi - lo);
        if hi - lo > 1e-6 && best.is_none_or(|(s, _, _)| score > s) {
            best = Some((score, k, 0.5 * (lo + hi)));
        }
    }
    best.map(|(_, k, cut)| (k, cut))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planners::exhaustive::Exhaustive;
    use crate::planners::lattice::LatticeSettings;
    use crate::problem::tests::sample_problem;
    use crate::problem::OtherPlan;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn solve(p: &Problem) -> Plan {
        ContinuousBnb::new(ContinuousBnbSettings::default())
            .unwrap()
            .plan(p, &Budget::unlimited())
            .unwrap()
    }

    /// The sample problem with a second agent hovering next to the first one's path.
    fn crowded_problem() -> Problem {
        let mut p = sample_problem();
        p.state[3] = 2.0;
        p.others.push(OtherPlan {
            agent: 1,
            positions: vec![[5.0, 1.0, 31.0], [6.0, 1.0, 30.0], [7.0, 1.0, 29.0]],
        });
        p
    }

    #[test]
    fn sample_problem_is_solved_to_optimality_and_beats_the_lattice() {
        let p = sample_problem();
        let plan = solve(&p);
        let ev = p.evaluator().unwrap();
        let e = ev.evaluate(&plan.controls);
        assert!(e.feasible);
        assert_eq!(plan.objective, Some(e.objective));
        let ex = Exhaustive::new(LatticeSettings::default())
            .plan(&p, &Budget::unlimited())
            .unwrap();
        let lattice = ex.objective.unwrap();
        assert!(e.objective <= lattice + 1e-9, "{} > {lattice}", e.objective);
        let bound = plan.stats.bound.unwrap();
        assert!(bound <= lattice + 1e-9 && bound <= e.objective + 1e-12);
        assert_eq!(plan.status, PlanStatus::Optimal);
        // Deterministic work: five explored nodes and nine LPs. The root solves
        // two altitude LPs and a plan LP; an `In` child the altitude LP of its
        // new step, and a plan LP unless its parent's plan already lies in its
        // region; a leaf below the incumbent its remaining altitude LPs, except
        // those whose inherited minimiser satisfies its rows.
        assert_eq!((plan.stats.nodes, plan.stats.evaluations), (5, 9));
    }

    #[test]
    fn no_sampled_continuous_plan_beats_the_bound() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for p in [sample_problem(), crowded_problem()] {
            let ev = p.evaluator().unwrap();
            let plan = solve(&p);
            let bound = plan.stats.bound.unwrap();
            assert!(ev.evaluate(&plan.controls).feasible);
            let f = p.uav.max_force();
            let mut feasible = 0;
            for _ in 0..3000 {
                let u: Vec<Control> = (0..p.horizon)
                    .map(|_| {
                        [
                            rng.random_range(-f..=f),
                            rng.random_range(-f..=f),
                            rng.random_range(-f..=f),
                        ]
                    })
                    .collect();
                let e = ev.evaluate(&u);
                if e.feasible {
                    feasible += 1;
                    assert!(e.objective >= bound, "{} < bound {bound}", e.objective);
                }
            }
            assert!(feasible > 1000, "{feasible}");
        }
    }

    #[test]
    fn separation_is_kept_with_an_agent_in_the_way() {
        let p = crowded_problem();
        let ev = p.evaluator().unwrap();
        let plan = solve(&p);
        let e = ev.evaluate(&plan.controls);
        assert!(e.feasible, "{:?}", e.violation);
        let ex = Exhaustive::new(LatticeSettings::default())
            .plan(&p, &Budget::unlimited())
            .unwrap();
        assert!(e.objective <= ex.objective.unwrap() * (1.0 + 1e-9));
    }

    #[test]
    fn an_expired_budget_returns_the_seed_with_time_limit() {
        let p = sample_problem();
        let budget = Budget {
            deadline: Some(Instant::now()),
            max_evaluations: u64::MAX,
        };
        let plan = ContinuousBnb::new(ContinuousBnbSettings::default())
            .unwrap()
            .plan(&p, &budget)
            .unwrap();
        assert_eq!(plan.status, PlanStatus::TimeLimit);
        assert_eq!(plan.stats.nodes, 0);
        assert_eq!(plan.stats.bound, None);
        assert!(p.evaluator().unwrap().evaluate(&plan.controls).feasible);
    }

    #[test]
    fn a_fixed_infeasible_first_position_is_reported_infeasible() {
        let mut p = sample_problem();
        p.state[5] = -6.0; // 30 m, falling at 6 m/s: p_1 is below the floor
        let plan = solve(&p);
        assert_eq!(plan.status, PlanStatus::Infeasible);
        assert_eq!(plan.objective, None);
        assert_eq!(plan.controls.len(), 3);
    }

    #[test]
    fn noise_grows_with_altitude_as_the_bound_assumes() {
        let p = sample_problem();
        let mut last = 0.0;
        let mut z = p.uav.min_altitude;
        while z <= p.uav.max_altitude {
            let r2 = p.r2(z);
            assert!(r2 > last, "R not increasing at {z}");
            last = r2;
            z += 0.25;
        }
    }

    #[test]
    fn settings_validate_and_round_trip() {
        let v = Validator { file: "t.toml" };
        let s = ContinuousBnbSettings::default();
        s.validate(&v, "backend.bnb-continuous").unwrap();
        let text = toml::to_string(&s).unwrap();
        let back: ContinuousBnbSettings = toml::from_str(&text).unwrap();
        assert_eq!(back, s);
        let bad = ContinuousBnbSettings {
            max_nodes: 0,
            ..s.clone()
        };
        let e = bad.validate(&v, "backend.bnb-continuous").unwrap_err();
        assert!(e.to_string().contains("max_nodes"), "{e}");
        let bad = ContinuousBnbSettings {
            gap_rel: -1.0,
            ..s.clone()
        };
        assert!(bad.validate(&v, "b").is_err());
        let bad = ContinuousBnbSettings {
            seed_levels: 1,
            ..s
        };
        let e = bad.validate(&v, "b").unwrap_err();
        assert!(e.to_string().contains("seed_levels"), "{e}");
        assert!(toml::from_str::<ContinuousBnbSettings>("levels = 3").is_err());
    }
}
