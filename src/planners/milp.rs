//! `milp-*`: the paper's MIQP (eq. 7–13), linearised into a MILP and solved
//! through good_lp by microlp (pure Rust, always built), CBC (feature `cbc`) or
//! HiGHS (feature `highs`).
//!
//! ## The model
//! Decision variables (MODEL.md §3, §7):
//! - continuous controls `u_k ∈ [−m·a_max, m·a_max]³`, `k = 0..K−1`;
//! - positions and velocities are affine expressions of `u` (the dynamics of
//!   paper eq. 1, obtained by running [`UavModel::step`] on unit controls, so
//!   they are the simulator's own arithmetic). `p_1` is fixed by the current
//!   velocity; `u_k` first moves `p_{k+2}`;
//! - a binary `b_jk` for every target `j` of the cluster and step `k = 2..K`
//!   that the reachable box can observe at all (the observation at step 1 is
//!   fixed by `p_1` and is part of the reference below).
//!
//! Constraints:
//! - the four big-M half-planes of the footprint (paper eq. 10–12):
//!   `b_jk = 1 ⇒ |m_x − x_k| ≤ z_k·tan(θ/2) − ε` and the same along y, with the
//!   predicted target mean `m = m_jk` (pseudo-measurements do not move it). Each
//!   `M` is the largest violation of that half-plane over the *reachable box*
//!   of `p_k` (control box ∩ velocity limits ∩ altitude limits), not a fixed
//!   huge number; a half-plane that holds over the whole box gets no row, and a
//!   target the box cannot see gets no binary;
//! - velocity `|v_xy| ≤ v_max,xy − ε`, `|v_z| ≤ v_max,z − ε` at steps `1..K`,
//!   altitude `z_min + ε ≤ z_k ≤ z_max − ε` and the world box at steps `2..K`
//!   (rows the reachable box cannot violate are dropped);
//! - collision avoidance by linear separating half-spaces from each other
//!   agent's planned position `q = p_i,k` (only for pairs whose reachable box
//!   comes within `d_t` of `q`), in one of two forms ([`CollisionModel`]):
//!   - `half_space`: `n·(p_k − q) ≥ d_t + ε`, `n` the unit vector from `q` to
//!     this agent's *zero-control* position at `k` (`+e_z` if they coincide);
//!   - `disjunctive` (default): at least one face of the cube of half-width
//!     `d_t + ε` around `q` holds, `±(p_k,a − q_a) ≥ d_t + ε − M_f(1 − δ_f)`,
//!     `Σ_f δ_f ≥ 1` (the big-M avoidance of Richards & How, the paper's
//!     reference for sequential planning), `M_f` again from the reachable box.
//!
//!   Both imply `‖p_k − q‖ ≥ d_t` (conservative inner approximations of
//!   MODEL.md §7's ball constraint). The single half-space fixes on which side
//!   of another agent the plan passes, by the zero-control trajectory; on 200
//!   generated problems (`tests/milp.rs`, `survey`) that cost up to 4.2× the
//!   lattice optimum's J, while the disjunctive form was never worse than the
//!   lattice optimum (median J ratio 0.991 against 0.996), for a few more
//!   binaries.
//!
//! `ε = MARGIN = 1e-5` (m, m/s) keeps a plan that sits on a bound within the
//! evaluator's `LIMIT_TOL = 1e-9` despite the solvers' primal tolerances
//! (1e-6…1e-7).
//!
//! ## The objective
//! The true cost of target `j`, `f_j = Σ_k tr(P_jk)`, depends on the
//! observation pattern `b_j = (b_j2..b_jK)` and the altitudes. With a
//! *reference altitude* `z̄_k` it is expanded as
//!
//! ```text
//! f_j ≈ f_j(∅) − Σ_k Δ_jk b_jk + Σ_{|S|≥2} c_j(S) Π_{k∈S} b_jk + Σ_k b_jk · s_jk (z_k − z̄_k)
//! ```
//!
//! - `f_j(S)`: the cost when `j` is observed (from `z̄_k`) at the steps of `S`
//!   only; `f_j(∅)` is the reference covariance sequence: prediction from the
//!   fused prior with the other agents' pseudo-updates and the (fixed) own
//!   update at step 1, no own observation at steps 2..K. All of them are the
//!   evaluator's recursion ([`Evaluator::step_covs`]).
//! - `Δ_jk = f_j(∅) − f_j({k})`: the reduction of the *whole-horizon* trace sum
//!   when `j` is observed at step `k` only (so it includes the smaller
//!   covariances after `k`).
//! - `c_j(S) = Σ_{T⊆S} (−1)^{|S|−|T|} f_j(T)` (Möbius inversion; `c({k}) = −Δ_jk`):
//!   the interactions of observations, which have diminishing returns. Any
//!   function of binaries is multilinear, so with every order kept the
//!   expansion is *exact* at `z̄`. `interaction_order` (default 4: exact for
//!   K ≤ 5) caps `|S|`; 1 is the paper's plain sum of reductions. Each product
//!   is a continuous `w ∈ [0, 1]` with the one McCormick side its sign needs
//!   (`w ≥ Σ b − (|S| − 1)` if `c > 0`, `w ≤ b_k` if `c < 0`), exact at binary
//!   points. Truncation matters: at K = 5 a pairwise-only surrogate priced the
//!   lattice optimum of a frozen instance at 204 against its true J of 21, and
//!   the plan it chose was 25 % worse than that optimum.
//! - The first-order altitude cost `s_jk = ∂f_j(e_k)/∂z_k` at `z̄_k` (central
//!   difference, `h = 0.01 m`), counted only when `b_jk = 1`: a continuous
//!   `a_jk = b_jk·s_jk(z_k − z̄_k)` by the two McCormick rows that a
//!   minimisation needs, `a ≥ L·b` and `a ≥ s(z − z̄) − U(1 − b)`, with `L, U`
//!   the range of `s(z − z̄)` over the reachable altitudes (exact at binary `b`).
//! - `z̄_k` ([`ReferenceAltitude`]): `floor` (default) = the lowest reachable
//!   altitude at step `k`, where an observation is worth most, or
//!   `zero_control` = the zero-control trajectory's altitude clamped to the
//!   reachable range. On the survey below both gave the same median J ratio
//!   (0.991 with microlp and disjunctive separation).
//! - A tie-break `control_weight·Σ|u|` (default 1e-6 per newton; 0 disables it)
//!   makes controls that do not change the surrogate (e.g. `u_{K−1}`) zero
//!   instead of an arbitrary vertex of the box.
//!
//! A constant column fixed at 1 carries `Σ_j f_j(∅)`, so the solver's objective
//! and bound are the surrogate itself and relative gaps are relative to it.
//!
//! With `warm_start` (default on) microlp and HiGHS start from the better, in
//! the surrogate, of the greedy lattice plan ([`greedy_controls`]) and the
//! problem's own warm start (the previous plan, shifted), when it satisfies the
//! model; under a time limit that gives them an incumbent from the start. Its
//! cost (81 candidate steps at K = 3) is not counted in [`SolveStats`].
//!
//! ## Solver settings and what is reported
//! Relative and absolute MIP gaps are 0 unless `mip_gap_rel` / `mip_gap_abs`
//! say otherwise (microlp has no absolute gap: a non-zero `mip_gap_abs` is
//! rejected for it). The time limit is the [`Budget`] deadline, converted to
//! the remaining seconds right before the solve (an already expired budget is a
//! failure, since no incumbent exists). microlp honours it inside its branch
//! and bound; CBC as `seconds` (fractional), HiGHS as `time_limit`. All solvers run on one
//! thread: microlp is serial, CBC gets its serial default explicitly
//! (`threads 0`; `threads 1` would start its threaded search), HiGHS gets
//! `threads = 1` and `parallel = off`. Our `cbc` feature does *not* enable
//! good_lp's `singlethread-cbc`, but Debian's libCbc 2.10.8 is not thread-safe
//! (it parses options through shared static state): concurrent solves return
//! wrong "optimal" plans (seen in `tests/milp.rs` with the lock removed: a
//! surrogate of 68.1 claimed optimal where the optimum is 11.8). So this module
//! serialises its own CBC solves behind one mutex; with several harness jobs a
//! CBC solve's wall time then includes waiting for another CBC solve (the
//! remaining budget is computed after the wait).
//!
//! Status: a solver's `Optimal` claim is passed on as [`PlanStatus::Optimal`]
//! (it is a claim about the surrogate, and the harness re-scores every plan), a
//! gap stop as [`PlanStatus::Heuristic`] (as `Optimal` when both gaps are 0:
//! then it is the solver's own optimality test; good_lp labels HiGHS's
//! `Optimal` with a tiny positive gap so), a time stop as
//! [`PlanStatus::TimeLimit`]. The solver's claim is *not* trusted otherwise:
//! every returned assignment is checked against the model's rows, bounds and
//! integrality by this module ([`MilpModel::max_violation`], scaled violation
//! ≤ 1e-5), and one that breaks them is a [`PlanError::Backend`] failure, not a
//! plan: a time-stopped CBC hands back whatever point it holds; CBC given a
//! MIP start once returned every control at −7 N, far outside the velocity
//! rows, as "optimal" (so CBC gets no MIP start); and CBC's presolve and
//! integer preprocessing returned "optimal" points with a binary at 1 and its
//! big-M row broken (so both are off for CBC). A
//! proven-infeasible model yields [`PlanStatus::Infeasible`] with braking
//! controls; any other solver error is [`PlanError::Backend`] with the
//! solver's text. A start whose fixed `p_1` already breaks a constraint is
//! [`PlanStatus::Infeasible`] whatever the solver says. Controls are clamped to
//! the box, and [`Plan::objective`] is the true J of the evaluator.
//! [`SolveStats`]: `surrogate_objective` = the MILP objective of the returned
//! assignment, `bound` = the solver's MIP bound (microlp, CBC; not exposed by
//! good_lp for HiGHS), `nodes` = branch-and-bound nodes (microlp; 0 where
//! good_lp does not expose them), `evaluations` = 1 per MILP solve.

use std::time::{Duration, Instant};

use good_lp::{variable, Expression, ProblemVariables, Solution, SolverModel, Variable};
use serde::{Deserialize, Serialize};

use super::greedy::greedy_controls;
use super::lattice::Lattice;
use super::{Budget, Plan, PlanError, PlanStatus, Planner, SolveStats};
use crate::model::uav::{Control, UavModel, UavState};
use crate::problem::{Evaluator, Problem};
use crate::scenario::{ScenarioError, Validator};

/// Slack (m, m/s) by which the MILP stays inside every limit and footprint.
pub const MARGIN: f64 = 1e-5;
/// Finite-difference step (m) of the altitude slope.
const SLOPE_STEP: f64 = 0.01;
/// Largest row violation accepted in a returned assignment (scaled by the row's size).
const ACCEPT_VIOLATION: f64 = 1e-5;

/// Which solver good_lp drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MilpSolver {
    Microlp,
    Cbc,
    Highs,
}

impl MilpSolver {
    /// The backend's name in tables and errors.
    pub fn backend_name(self) -> &'static str {
        match self {
            MilpSolver::Microlp => "milp-microlp",
            MilpSolver::Cbc => "milp-cbc",
            MilpSolver::Highs => "milp-highs",
        }
    }

    /// The cargo feature that compiles the solver in (microlp is always built).
    pub fn feature(self) -> Option<&'static str> {
        match self {
            MilpSolver::Microlp => None,
            MilpSolver::Cbc => Some("cbc"),
            MilpSolver::Highs => Some("highs"),
        }
    }

    /// Whether this build has the solver.
    pub fn is_compiled(self) -> bool {
        match self {
            MilpSolver::Microlp => true,
            MilpSolver::Cbc => cfg!(feature = "cbc"),
            MilpSolver::Highs => cfg!(feature = "highs"),
        }
    }
}

/// Where the observation reductions and altitude slopes are linearised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceAltitude {
    /// The lowest reachable altitude at each step.
    Floor,
    /// The zero-control trajectory's altitude, clamped to the reachable range.
    ZeroControl,
}

/// How the separation `‖p_k − p_i,k‖ ≥ d_t` is linearised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CollisionModel {
    /// One half-space per other agent and step, facing the zero-control position.
    HalfSpace,
    /// One of the six faces of a cube around the other agent, chosen by binaries.
    Disjunctive,
}

/// Settings of the `milp` backend (`[backend.milp]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MilpSettings {
    pub solver: MilpSolver,
    /// Relative MIP gap at which the solver may stop (0 = prove optimality).
    pub mip_gap_rel: f64,
    /// Absolute MIP gap (surrogate units, m²); not supported by microlp.
    pub mip_gap_abs: f64,
    pub reference_altitude: ReferenceAltitude,
    pub collision: CollisionModel,
    /// Highest order of the observation interactions kept in the objective
    /// (1 = the plain sum of reductions, 2 = pairwise, ≥ K − 1 = exact at the
    /// reference altitudes).
    pub interaction_order: i64,
    /// Tie-break weight on Σ|u| (per newton).
    pub control_weight: f64,
    /// Start the solver from the better (in the surrogate) of the greedy
    /// lattice plan and the problem's warm start, when MILP-feasible.
    pub warm_start: bool,
}

impl Default for MilpSettings {
    fn default() -> Self {
        MilpSettings {
            solver: MilpSolver::Microlp,
            mip_gap_rel: 0.0,
            mip_gap_abs: 0.0,
            reference_altitude: ReferenceAltitude::Floor,
            collision: CollisionModel::Disjunctive,
            interaction_order: 4,
            control_weight: 1e-6,
            warm_start: true,
        }
    }
}

impl MilpSettings {
    /// Checks every value.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the field.
    pub fn validate(&self, v: &Validator, table: &str) -> Result<(), ScenarioError> {
        v.range(&format!("{table}.mip_gap_rel"), self.mip_gap_rel, 0.0, 1.0)?;
        v.range(&format!("{table}.mip_gap_abs"), self.mip_gap_abs, 0.0, 1e9)?;
        if !(1..=11).contains(&self.interaction_order) {
            return Err(v.err(
                &format!("{table}.interaction_order"),
                format!("{} is outside 1..=11", self.interaction_order),
            ));
        }
        v.range(
            &format!("{table}.control_weight"),
            self.control_weight,
            0.0,
            1.0,
        )?;
        if self.solver == MilpSolver::Microlp && self.mip_gap_abs > 0.0 {
            return Err(v.err(
                &format!("{table}.mip_gap_abs"),
                "microlp has no absolute MIP gap; use mip_gap_rel or another solver",
            ));
        }
        Ok(())
    }
}

/// Builds the planner.
///
/// # Errors
/// [`PlanError::NotCompiled`] when the solver's cargo feature is off.
pub fn build(s: &MilpSettings) -> Result<Box<dyn Planner>, PlanError> {
    if !s.solver.is_compiled() {
        return Err(PlanError::NotCompiled(
            s.solver.backend_name(),
            s.solver.feature().unwrap_or(""),
        ));
    }
    Ok(Box::new(Milp::new(s.clone())))
}

/// One row `Σ c·x ≤ rhs` of the MILP.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub terms: Vec<(usize, f64)>,
    pub rhs: f64,
}

/// One column.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Column {
    pub lo: f64,
    pub hi: f64,
    pub integer: bool,
}

/// An affine function of the columns.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Affine {
    pub constant: f64,
    pub terms: Vec<(usize, f64)>,
}

impl Affine {
    fn eval(&self, x: &[f64]) -> f64 {
        self.constant + self.terms.iter().map(|&(i, c)| c * x[i]).sum::<f64>()
    }
    /// Range over the box of the columns.
    fn range(&self, cols: &[Column]) -> (f64, f64) {
        let mut lo = self.constant;
        let mut hi = self.constant;
        for &(i, c) in &self.terms {
            let (a, b) = (c * cols[i].lo, c * cols[i].hi);
            lo += a.min(b);
            hi += a.max(b);
        }
        (lo, hi)
    }
    fn scaled(&self, s: f64) -> Affine {
        Affine {
            constant: self.constant * s,
            terms: self.terms.iter().map(|&(i, c)| (i, c * s)).collect(),
        }
    }
    fn plus(&self, other: &Affine, s: f64) -> Affine {
        let mut out = self.clone();
        out.constant += s * other.constant;
        for &(i, c) in &other.terms {
            match out.terms.iter_mut().find(|(j, _)| *j == i) {
                Some(t) => t.1 += s * c,
                None => out.terms.push((i, s * c)),
            }
        }
        out
    }
}

/// One observation binary and its objective pieces.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationVar {
    /// Index of the target in the problem.
    pub target: usize,
    /// Step (1-based, ≥ 2).
    pub step: usize,
    pub binary: usize,
    /// The altitude-cost column `a_jk`, if the slope is non-zero.
    pub altitude_cost: Option<usize>,
    pub reference_altitude: f64,
    pub slope: f64,
    pub delta: f64,
    /// Indices of its footprint rows.
    pub footprint_rows: Vec<usize>,
}

/// One product of observation binaries in the objective.
#[derive(Debug, Clone, PartialEq)]
pub struct Interaction {
    /// Indices into [`MilpModel::observations`] (one target, ≥ 2 steps).
    pub members: Vec<usize>,
    pub column: usize,
    pub coefficient: f64,
}

/// The linearised MPC problem of one agent, solver independent.
#[derive(Debug, Clone, PartialEq)]
pub struct MilpModel {
    pub columns: Vec<Column>,
    pub rows: Vec<Row>,
    /// Objective coefficients (minimised); the constant rides on `offset`.
    pub objective: Vec<(usize, f64)>,
    /// The column fixed at 1 that carries `Σ_j f_j(0)`.
    pub offset: usize,
    /// Control columns `u_k` per axis.
    pub controls: Vec<[usize; 3]>,
    /// Positions `p_1..p_K` as affine functions of the columns.
    pub positions: Vec<[Affine; 3]>,
    pub observations: Vec<ObservationVar>,
    pub interactions: Vec<Interaction>,
    /// `|u|` tie-break columns, if any.
    pub control_abs: Vec<[usize; 3]>,
    /// Disjunctive separations: per (other agent, step), the face binaries
    /// and their rows.
    pub separations: Vec<Vec<(usize, usize)>>,
    /// The fixed `p_1` (or the start) breaks a constraint.
    pub start_infeasible: bool,
}

impl MilpModel {
    /// Formulates the MILP of `ev`'s problem.
    pub fn new(ev: &Evaluator, s: &MilpSettings) -> MilpModel {
        Builder::new(ev, s).build()
    }

    /// The objective value of an assignment.
    pub fn objective_value(&self, x: &[f64]) -> f64 {
        self.objective.iter().map(|&(i, c)| c * x[i]).sum()
    }

    /// Largest violation of a row, bound or integrality by an assignment, each
    /// row's violation divided by `max(1, |rhs|, max |coefficient|)`.
    pub fn max_violation(&self, x: &[f64]) -> f64 {
        if x.len() != self.columns.len() || x.iter().any(|v| !v.is_finite()) {
            return f64::INFINITY;
        }
        let mut worst: f64 = 0.0;
        for (c, &v) in self.columns.iter().zip(x) {
            worst = worst.max(c.lo - v).max(v - c.hi);
            if c.integer {
                worst = worst.max((v - v.round()).abs());
            }
        }
        for r in &self.rows {
            let lhs: f64 = r.terms.iter().map(|&(i, c)| c * x[i]).sum();
            let scale = r
                .terms
                .iter()
                .map(|t| t.1.abs())
                .fold(r.rhs.abs().max(1.0), f64::max);
            worst = worst.max((lhs - r.rhs) / scale);
        }
        worst
    }

    /// The assignment of every column implied by a control sequence: binaries
    /// set where the target is inside the footprint by the margin (and the
    /// binary exists), auxiliary columns at their tightest values. Used as a
    /// warm start and to check the formulation.
    pub fn assignment(&self, controls: &[Control]) -> Vec<f64> {
        let mut x = vec![0.0; self.columns.len()];
        x[self.offset] = 1.0;
        for (k, cols) in self.controls.iter().enumerate() {
            for a in 0..3 {
                x[cols[a]] = controls.get(k).map_or(0.0, |u| u[a]);
            }
        }
        for (k, cols) in self.control_abs.iter().enumerate() {
            for a in 0..3 {
                x[cols[a]] = x[self.controls[k][a]].abs();
            }
        }
        // Binaries: 1 iff every footprint row of the binary holds with it set.
        for o in &self.observations {
            x[o.binary] = 1.0;
            let inside = o.footprint_rows.iter().all(|&r| {
                let r = &self.rows[r];
                r.terms.iter().map(|&(i, c)| c * x[i]).sum::<f64>() <= r.rhs
            });
            x[o.binary] = if inside { 1.0 } else { 0.0 };
        }
        for group in &self.separations {
            for &(delta, row) in group {
                x[delta] = 1.0;
                let r = &self.rows[row];
                let holds = r.terms.iter().map(|&(i, c)| c * x[i]).sum::<f64>() <= r.rhs;
                x[delta] = if holds { 1.0 } else { 0.0 };
            }
        }
        for o in &self.observations {
            if let Some(col) = o.altitude_cost {
                let z = self.positions[o.step - 1][2].eval(&x);
                x[col] = x[o.binary] * o.slope * (z - o.reference_altitude);
            }
        }
        for t in &self.interactions {
            x[t.column] = t
                .members
                .iter()
                .map(|&o| x[self.observations[o].binary])
                .product();
        }
        x
    }

    /// Extracts the controls of an assignment, clamped to `[−f, f]` (solver
    /// tolerance; a non-finite value becomes 0).
    pub fn controls_of(&self, x: &[f64], max_force: f64) -> Vec<Control> {
        self.controls
            .iter()
            .map(|cols| {
                let mut u = [0.0; 3];
                for a in 0..3 {
                    let v = x.get(cols[a]).copied().unwrap_or(0.0);
                    u[a] = if v.is_finite() {
                        v.clamp(-max_force, max_force)
                    } else {
                        0.0
                    };
                }
                u
            })
            .collect()
    }
}

struct Builder<'a, 'p> {
    ev: &'a Evaluator<'p>,
    s: &'a MilpSettings,
    m: MilpModel,
}

impl<'a, 'p> Builder<'a, 'p> {
    fn new(ev: &'a Evaluator<'p>, s: &'a MilpSettings) -> Self {
        Builder {
            ev,
            s,
            m: MilpModel {
                columns: Vec::new(),
                rows: Vec::new(),
                objective: Vec::new(),
                offset: 0,
                controls: Vec::new(),
                positions: Vec::new(),
                observations: Vec::new(),
                interactions: Vec::new(),
                control_abs: Vec::new(),
                separations: Vec::new(),
                start_infeasible: false,
            },
        }
    }

    fn column(&mut self, lo: f64, hi: f64, integer: bool) -> usize {
        self.m.columns.push(Column { lo, hi, integer });
        self.m.columns.len() - 1
    }

    /// Adds `e ≤ rhs` unless the box of the columns already implies it.
    fn row_le(&mut self, e: &Affine, rhs: f64) {
        let (_, hi) = e.range(&self.m.columns);
        if hi <= rhs {
            return;
        }
        self.m.rows.push(Row {
            terms: e.terms.clone(),
            rhs: rhs - e.constant,
        });
    }

    fn build(mut self) -> MilpModel {
        let ev = self.ev;
        let p = ev.problem;
        let uav = &p.uav;
        let k_max = ev.horizon();
        let f = uav.max_force();
        self.m.offset = self.column(1.0, 1.0, false);
        for _ in 0..k_max {
            let c = [
                self.column(-f, f, false),
                self.column(-f, f, false),
                self.column(-f, f, false),
            ];
            self.m.controls.push(c);
        }
        // States as affine functions of the controls, by the simulator's own step.
        let (pos, vel) = affine_states(uav, &p.state, &self.m.controls);
        self.m.positions = pos.clone();
        let p1 = [pos[0][0].constant, pos[0][1].constant, pos[0][2].constant];
        self.m.start_infeasible = ev.check_position(1, p1).is_err();

        // Velocity limits at steps 1..K.
        for v in &vel {
            for (a, e) in v.iter().enumerate() {
                let lim = if a < 2 {
                    uav.max_speed_xy
                } else {
                    uav.max_speed_z
                } - MARGIN;
                self.row_le(e, lim);
                self.row_le(&e.scaled(-1.0), lim);
            }
        }
        // Reachable box of p_k: control box ∩ velocity limits ∩ altitude limits.
        let mut boxes: Vec<[(f64, f64); 3]> = Vec::with_capacity(k_max);
        for (k0, pk) in pos.iter().enumerate() {
            let mut b = [(0.0, 0.0); 3];
            for a in 0..3 {
                let (mut lo, mut hi) = pk[a].range(&self.m.columns);
                if k0 > 0 {
                    let vmax = if a < 2 {
                        uav.max_speed_xy
                    } else {
                        uav.max_speed_z
                    };
                    let reach = uav.dt * vmax * k0 as f64;
                    lo = lo.max(p1[a] - reach);
                    hi = hi.min(p1[a] + reach);
                    if a == 2 {
                        lo = lo.max(uav.min_altitude + MARGIN);
                        hi = hi.min(uav.max_altitude - MARGIN);
                    }
                }
                if lo > hi {
                    // Infeasible step: keep the control-box range (the solver will say so).
                    let r = pk[a].range(&self.m.columns);
                    lo = r.0;
                    hi = r.1;
                }
                b[a] = (lo, hi);
            }
            boxes.push(b);
        }
        // Altitude and world limits at steps 2..K (p_1 is fixed).
        for pk in pos.iter().skip(1) {
            self.row_le(&pk[2], uav.max_altitude - MARGIN);
            self.row_le(&pk[2].scaled(-1.0), -(uav.min_altitude + MARGIN));
            for e in &pk[..2] {
                self.row_le(e, uav.world_half_width - MARGIN);
                self.row_le(&e.scaled(-1.0), uav.world_half_width - MARGIN);
            }
        }
        // Collision avoidance.
        for (k0, pk) in pos.iter().enumerate().skip(1) {
            for o in &p.others {
                let q = o.positions[k0];
                if box_distance(&boxes[k0], q) >= p.collision_distance + MARGIN {
                    continue;
                }
                let disjunctive = self.s.collision == CollisionModel::Disjunctive
                    && self.disjunctive_separation(pk, &boxes[k0], q);
                if !disjunctive {
                    self.half_space_separation(pk, q);
                }
            }
        }
        self.observations(&pos, &boxes);
        if self.s.control_weight > 0.0 {
            for k in 0..k_max {
                let mut cols = [0; 3];
                for (a, col) in cols.iter_mut().enumerate() {
                    let t = self.column(0.0, f, false);
                    let u = self.m.controls[k][a];
                    self.m.rows.push(Row {
                        terms: vec![(u, 1.0), (t, -1.0)],
                        rhs: 0.0,
                    });
                    self.m.rows.push(Row {
                        terms: vec![(u, -1.0), (t, -1.0)],
                        rhs: 0.0,
                    });
                    self.m.objective.push((t, self.s.control_weight));
                    *col = t;
                }
                self.m.control_abs.push(cols);
            }
        }
        self.m
    }

    /// `n·(p_k − q) ≥ d_t + ε`, `n` the unit vector from `q` to the
    /// zero-control position (`+e_z` if they coincide).
    fn half_space_separation(&mut self, pk: &[Affine; 3], q: [f64; 3]) {
        let reference = [pk[0].constant, pk[1].constant, pk[2].constant];
        let d = [
            reference[0] - q[0],
            reference[1] - q[1],
            reference[2] - q[2],
        ];
        let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let n = if norm > 1e-9 {
            [d[0] / norm, d[1] / norm, d[2] / norm]
        } else {
            [0.0, 0.0, 1.0]
        };
        // −n·p ≤ −(d_t + ε + n·q)
        let mut e = Affine::default();
        for a in 0..3 {
            e = e.plus(&pk[a], -n[a]);
        }
        let rhs = -(self.ev.problem.collision_distance
            + MARGIN
            + n[0] * q[0]
            + n[1] * q[1]
            + n[2] * q[2]);
        self.row_le(&e, rhs);
    }

    /// At least one face of the cube of half-width `d_t + ε` around `q` holds:
    /// `±(p_k,a − q_a) ≥ d_t + ε − M_f(1 − δ_f)`, `Σ δ_f ≥ 1`, with `M_f` the
    /// largest violation of face `f` over the reachable box (Richards & How's
    /// big-M avoidance; `‖·‖₂ ≥ ‖·‖_∞` makes it conservative). Faces the box
    /// cannot reach get no binary. Returns false (nothing added) if no face
    /// can be reached.
    fn disjunctive_separation(
        &mut self,
        pk: &[Affine; 3],
        bx: &[(f64, f64); 3],
        q: [f64; 3],
    ) -> bool {
        let need = self.ev.problem.collision_distance + MARGIN;
        // Face (axis, sign): sign·(p_a − q_a) ≥ need.
        let mut faces = Vec::with_capacity(6);
        for a in 0..3 {
            for sign in [1.0, -1.0] {
                let (lo, hi) = bx[a];
                let (gmin, gmax) = if sign > 0.0 {
                    (lo - q[a], hi - q[a])
                } else {
                    (q[a] - hi, q[a] - lo)
                };
                if gmax < need {
                    continue;
                }
                if gmin >= need {
                    // This face always holds: no constraint is needed at all.
                    return true;
                }
                faces.push((a, sign, need - gmin));
            }
        }
        if faces.is_empty() {
            return false;
        }
        let mut group = Vec::with_capacity(faces.len());
        let mut cover = Vec::with_capacity(faces.len());
        for (a, sign, big_m) in faces {
            let delta = self.column(0.0, 1.0, true);
            // −sign·p_a + M δ ≤ M − need − sign·q_a
            let mut terms: Vec<(usize, f64)> =
                pk[a].terms.iter().map(|&(i, c)| (i, -sign * c)).collect();
            terms.push((delta, big_m));
            let row = self.m.rows.len();
            self.m.rows.push(Row {
                terms,
                rhs: big_m - need - sign * q[a] + sign * pk[a].constant,
            });
            group.push((delta, row));
            cover.push((delta, -1.0));
        }
        // Σ δ ≥ 1
        self.m.rows.push(Row {
            terms: cover,
            rhs: -1.0,
        });
        self.m.separations.push(group);
        true
    }

    fn observations(&mut self, pos: &[[Affine; 3]], boxes: &[[(f64, f64); 3]]) {
        let ev = self.ev;
        let p = ev.problem;
        let k_max = ev.horizon();
        let sensor = &p.sensor;
        let (tx, ty) = (sensor.tan_half_x, sensor.tan_half_y);
        let p1 = [pos[0][0].constant, pos[0][1].constant, pos[0][2].constant];
        let mut constant = 0.0;
        for j in 0..ev.n_targets() {
            let step1 = ev.observes(1, j, p1).then(|| p.r2(p1[2]));
            let mut pattern: Vec<Option<f64>> = vec![None; k_max];
            pattern[0] = step1;
            let f0 = target_cost(ev, j, &pattern);
            constant += f0;
            let first = self.m.observations.len();
            for k in 2..=k_max {
                let bx = boxes[k - 1];
                let m = ev.predicted_mean(k, j);
                let (xl, xh) = bx[0];
                let (yl, yh) = bx[1];
                let (zl, zh) = bx[2];
                // Impossible if some half-plane fails over the whole box.
                let impossible = m[0] - xh - tx * zh > -MARGIN
                    || xl - m[0] - tx * zh > -MARGIN
                    || m[1] - yh - ty * zh > -MARGIN
                    || yl - m[1] - ty * zh > -MARGIN;
                if impossible {
                    continue;
                }
                let zref = match self.s.reference_altitude {
                    ReferenceAltitude::Floor => zl,
                    ReferenceAltitude::ZeroControl => pos[k - 1][2].constant.clamp(zl, zh),
                };
                pattern[k - 1] = Some(p.r2(zref));
                let fk = target_cost(ev, j, &pattern);
                pattern[k - 1] = Some(p.r2(zref + SLOPE_STEP));
                let fp = target_cost(ev, j, &pattern);
                pattern[k - 1] = Some(p.r2((zref - SLOPE_STEP).max(1e-6)));
                let fm = target_cost(ev, j, &pattern);
                pattern[k - 1] = None;
                let slope = (fp - fm) / (zref + SLOPE_STEP - (zref - SLOPE_STEP).max(1e-6));
                let delta = f0 - fk;
                let b = self.column(0.0, 1.0, true);
                self.m.objective.push((b, -delta));
                // Footprint half-planes: g(p) ≤ −ε + M(1 − b), g over the box ≤ M − ε.
                let halfplanes: [(Affine, f64); 4] = [
                    // m_x − x − tx z
                    (pos[k - 1][0].scaled(-1.0).plus(&pos[k - 1][2], -tx), m[0]),
                    // x − m_x − tx z
                    (pos[k - 1][0].plus(&pos[k - 1][2], -tx), -m[0]),
                    (pos[k - 1][1].scaled(-1.0).plus(&pos[k - 1][2], -ty), m[1]),
                    (pos[k - 1][1].plus(&pos[k - 1][2], -ty), -m[1]),
                ];
                let gmax = [
                    m[0] - xl - tx * zl,
                    xh - m[0] - tx * zl,
                    m[1] - yl - ty * zl,
                    yh - m[1] - ty * zl,
                ];
                let mut footprint_rows = Vec::with_capacity(4);
                for ((e, c), g) in halfplanes.iter().zip(gmax) {
                    if g <= -MARGIN {
                        continue;
                    }
                    let big_m = g + MARGIN;
                    // e + c + M b ≤ M − ε
                    let mut terms = e.terms.clone();
                    terms.push((b, big_m));
                    footprint_rows.push(self.m.rows.len());
                    self.m.rows.push(Row {
                        terms,
                        rhs: big_m - MARGIN - c - e.constant,
                    });
                }
                // Altitude cost a = b·s(z − z̄).
                let (lo, hi) = (slope * (zl - zref), slope * (zh - zref));
                let (l, u) = (lo.min(hi), lo.max(hi));
                let altitude_cost = if slope != 0.0 && u > l {
                    let a = self.column(l.min(0.0), u.max(0.0), false);
                    // L b − a ≤ 0
                    self.m.rows.push(Row {
                        terms: vec![(b, l), (a, -1.0)],
                        rhs: 0.0,
                    });
                    // s z − U (1 − b) − a ≤ s z̄  →  s z + U b − a ≤ s z̄ + U
                    let z = &pos[k - 1][2];
                    let mut terms: Vec<(usize, f64)> =
                        z.terms.iter().map(|&(i, c)| (i, slope * c)).collect();
                    terms.push((b, u));
                    terms.push((a, -1.0));
                    self.m.rows.push(Row {
                        terms,
                        rhs: slope * zref + u - slope * z.constant,
                    });
                    self.m.objective.push((a, 1.0));
                    Some(a)
                } else {
                    None
                };
                self.m.observations.push(ObservationVar {
                    target: j,
                    step: k,
                    binary: b,
                    altitude_cost,
                    reference_altitude: zref,
                    slope,
                    delta,
                    footprint_rows,
                });
            }
            self.interactions(j, first, f0, &mut pattern);
        }
        let offset = self.m.offset;
        self.m.objective.push((offset, constant));
    }

    /// The multilinear terms of order 2..=`interaction_order` of target `j`'s
    /// cost over its binaries `observations[first..]`, by Möbius inversion of
    /// the costs of every observation subset at the reference altitudes:
    /// `c(S) = Σ_{T⊆S} (−1)^{|S|−|T|} f_j(T)`, so that
    /// `f_j(b) = Σ_S c(S) Π_{k∈S} b_k` exactly when the order covers every subset.
    /// Each product is a continuous `w ∈ [0, 1]` with the McCormick side that
    /// the sign of `c` needs: `w ≥ Σ b − (|S| − 1)` for `c > 0`, `w ≤ b_k` for
    /// `c < 0` (exact at binary points).
    fn interactions(&mut self, j: usize, first: usize, f0: f64, pattern: &mut [Option<f64>]) {
        let order = self.s.interaction_order.max(1) as usize;
        let members: Vec<usize> = (first..self.m.observations.len()).collect();
        let n = members.len();
        if order < 2 || n < 2 {
            return;
        }
        let p = self.ev.problem;
        // f_j of every subset of size ≤ order, by bitmask over `members`.
        let mut cost = vec![f64::NAN; 1 << n];
        for (mask, slot) in cost.iter_mut().enumerate() {
            if mask.count_ones() as usize > order {
                continue;
            }
            for (bit, &o) in members.iter().enumerate() {
                let ob = &self.m.observations[o];
                pattern[ob.step - 1] = (mask >> bit & 1 == 1).then(|| p.r2(ob.reference_altitude));
            }
            *slot = target_cost(self.ev, j, pattern);
        }
        for &o in &members {
            pattern[self.m.observations[o].step - 1] = None;
        }
        for mask in 0usize..1 << n {
            let size = mask.count_ones() as usize;
            if size < 2 || size > order {
                continue;
            }
            // Σ over the subsets of mask.
            let mut c = 0.0;
            let mut sub = mask;
            loop {
                let sign = if (size - sub.count_ones() as usize).is_multiple_of(2) {
                    1.0
                } else {
                    -1.0
                };
                c += sign * cost[sub];
                if sub == 0 {
                    break;
                }
                sub = (sub - 1) & mask;
            }
            if c.abs() <= 1e-12 * f0.abs().max(1.0) {
                continue;
            }
            let group: Vec<usize> = (0..n)
                .filter(|bit| mask >> bit & 1 == 1)
                .map(|bit| members[bit])
                .collect();
            let w = self.column(0.0, 1.0, false);
            if c > 0.0 {
                let mut terms: Vec<(usize, f64)> = group
                    .iter()
                    .map(|&o| (self.m.observations[o].binary, 1.0))
                    .collect();
                terms.push((w, -1.0));
                self.m.rows.push(Row {
                    terms,
                    rhs: (size - 1) as f64,
                });
            } else {
                for &o in &group {
                    let b = self.m.observations[o].binary;
                    self.m.rows.push(Row {
                        terms: vec![(w, 1.0), (b, -1.0)],
                        rhs: 0.0,
                    });
                }
            }
            self.m.objective.push((w, c));
            self.m.interactions.push(Interaction {
                members: group,
                column: w,
                coefficient: c,
            });
        }
    }
}

/// Positions and velocities at steps 1..K as affine functions of the control
/// columns, computed with [`UavModel::step`] (linear dynamics: zero-control
/// trajectory plus the response to each unit control).
fn affine_states(
    uav: &UavModel,
    x0: &UavState,
    controls: &[[usize; 3]],
) -> (Vec<[Affine; 3]>, Vec<[Affine; 3]>) {
    let k_max = controls.len();
    let mut free = Vec::with_capacity(k_max);
    let mut x = *x0;
    for _ in 0..k_max {
        x = uav.step(&x, &[0.0; 3]);
        free.push(x);
    }
    let mut pos: Vec<[Affine; 3]> = free
        .iter()
        .map(|s| {
            std::array::from_fn(|a| Affine {
                constant: s[a],
                terms: Vec::new(),
            })
        })
        .collect();
    let mut vel: Vec<[Affine; 3]> = free
        .iter()
        .map(|s| {
            std::array::from_fn(|a| Affine {
                constant: s[a + 3],
                terms: Vec::new(),
            })
        })
        .collect();
    // Response to a unit control on axis a at step i (the same for every axis
    // by symmetry of A and B, but computed per axis for clarity).
    for (i, cols) in controls.iter().enumerate() {
        for a in 0..3 {
            let mut e = [0.0; 3];
            e[a] = 1.0;
            let mut s = uav.step(&[0.0; 6], &e);
            for k in i + 1..=k_max {
                // s is the state at step k.
                if s[a] != 0.0 {
                    pos[k - 1][a].terms.push((cols[a], s[a]));
                }
                if s[a + 3] != 0.0 {
                    vel[k - 1][a].terms.push((cols[a], s[a + 3]));
                }
                s = uav.step(&s, &[0.0; 3]);
            }
        }
    }
    (pos, vel)
}

/// Euclidean distance from `q` to a box.
fn box_distance(b: &[(f64, f64); 3], q: [f64; 3]) -> f64 {
    let mut d2 = 0.0;
    for a in 0..3 {
        let (lo, hi) = b[a];
        let d = if q[a] < lo {
            lo - q[a]
        } else if q[a] > hi {
            q[a] - hi
        } else {
            0.0
        };
        d2 += d * d;
    }
    d2.sqrt()
}

/// `Σ_k tr(P_jk)` of target `j` with own updates of noise variance
/// `pattern[k−1]` (None = not observed), by the evaluator's recursion.
pub fn target_cost(ev: &Evaluator, j: usize, pattern: &[Option<f64>]) -> f64 {
    let kf = &ev.problem.kalman;
    let mut p = ev.prior_covs()[j];
    let mut total = 0.0;
    for k in 1..=ev.horizon() {
        p = kf.predict_cov(&p);
        for &r2 in ev.other_updates(k, j) {
            p = kf.update_cov(&p, r2);
        }
        if let Some(r2) = pattern.get(k - 1).copied().flatten() {
            p = kf.update_cov(&p, r2);
        }
        total += p.trace();
    }
    total
}

/// What a solver claimed about the assignment it returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Claim {
    Optimal,
    GapLimit,
    TimeLimit,
}

struct RawSolution {
    values: Vec<f64>,
    claim: Claim,
    bound: Option<f64>,
    nodes: u64,
}

enum Outcome {
    Solved(RawSolution),
    Infeasible,
}

struct SolveOptions {
    deadline: Option<Instant>,
    /// Time spent waiting for the process-wide CBC lock (not solve time:
    /// [`SolveStats::wait`]); the deadline is extended by it.
    waited: std::cell::Cell<Duration>,
    /// A MILP-feasible assignment to start from.
    hint: Option<Vec<f64>>,
    gap_rel: f64,
    gap_abs: f64,
}

impl SolveOptions {
    /// Seconds left before the deadline, computed now.
    ///
    /// # Errors
    /// The deadline has passed (there is no incumbent to return).
    fn seconds_left(&self, solver: MilpSolver) -> Result<Option<f64>, PlanError> {
        match self.deadline {
            None => Ok(None),
            Some(d) => {
                let left = (d + self.waited.get())
                    .saturating_duration_since(Instant::now())
                    .as_secs_f64();
                if left > 0.0 {
                    Ok(Some(left))
                } else {
                    Err(backend_error(
                        solver,
                        "the time budget expired before the solve",
                    ))
                }
            }
        }
    }
}

/// The model in good_lp's terms: variables, objective and `≤` constraints.
fn to_good_lp(
    m: &MilpModel,
) -> (
    ProblemVariables,
    Vec<Variable>,
    Expression,
    Vec<good_lp::Constraint>,
) {
    let mut pv = ProblemVariables::new();
    let vars: Vec<Variable> = m
        .columns
        .iter()
        .map(|c| {
            let d = variable().min(c.lo).max(c.hi);
            pv.add(if c.integer { d.integer() } else { d })
        })
        .collect();
    let mut objective = Expression::with_capacity(m.objective.len());
    for &(i, c) in &m.objective {
        objective.add_mul(c, vars[i]);
    }
    let constraints = m
        .rows
        .iter()
        .map(|r| {
            let mut e = Expression::with_capacity(r.terms.len());
            for &(i, c) in &r.terms {
                e.add_mul(c, vars[i]);
            }
            e.leq(r.rhs)
        })
        .collect();
    (pv, vars, objective, constraints)
}

fn backend_error(solver: MilpSolver, reason: impl std::fmt::Display) -> PlanError {
    PlanError::Backend {
        backend: solver.backend_name(),
        reason: reason.to_string(),
    }
}

fn map_resolution(solver: MilpSolver, e: good_lp::ResolutionError) -> Result<Outcome, PlanError> {
    match e {
        good_lp::ResolutionError::Infeasible => Ok(Outcome::Infeasible),
        other => Err(backend_error(solver, other)),
    }
}

fn claim_of(status: good_lp::SolutionStatus) -> Claim {
    match status {
        good_lp::SolutionStatus::Optimal => Claim::Optimal,
        good_lp::SolutionStatus::GapLimit => Claim::GapLimit,
        good_lp::SolutionStatus::TimeLimit => Claim::TimeLimit,
    }
}

fn hint_pairs<'a>(vars: &'a [Variable], o: &'a SolveOptions) -> Option<Vec<(Variable, f64)>> {
    o.hint
        .as_ref()
        .map(|h| vars.iter().copied().zip(h.iter().copied()).collect())
}

fn solve_microlp(m: &MilpModel, o: &SolveOptions) -> Result<Outcome, PlanError> {
    use good_lp::{WithInitialSolution, WithMipGap, WithTimeLimit};
    let solver = MilpSolver::Microlp;
    if o.gap_abs > 0.0 {
        return Err(backend_error(solver, "microlp has no absolute MIP gap"));
    }
    let (pv, vars, objective, constraints) = to_good_lp(m);
    let mut model = pv.minimise(objective).using(good_lp::microlp);
    for c in constraints {
        model.add_constraint(c);
    }
    if let Some(h) = hint_pairs(&vars, o) {
        model = model.with_initial_solution(h);
    }
    model = model
        .with_mip_gap(o.gap_rel as f32)
        .map_err(|e| backend_error(solver, e))?;
    if let Some(s) = o.seconds_left(solver)? {
        model = model.with_time_limit(s);
    }
    let sol = match model.solve() {
        Ok(sol) => sol,
        Err(e) => return map_resolution(solver, e),
    };
    let claim = claim_of(sol.status());
    let values: Vec<f64> = vars.iter().map(|&v| sol.value(v)).collect();
    let stats = sol.into_inner().stats();
    Ok(Outcome::Solved(RawSolution {
        values,
        claim,
        bound: stats.best_bound,
        nodes: stats.nodes_solved,
    }))
}

#[cfg(feature = "cbc")]
static CBC_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[cfg(feature = "cbc")]
fn solve_cbc(m: &MilpModel, o: &SolveOptions) -> Result<Outcome, PlanError> {
    let solver = MilpSolver::Cbc;
    let (pv, vars, objective, constraints) = to_good_lp(m);
    let mut model = pv.minimise(objective).using(good_lp::coin_cbc);
    for c in constraints {
        model.add_constraint(c);
    }
    // No MIP start for CBC: with one, CBC 2.10.8 returned a point with every
    // control at −7 N (far outside the velocity rows) and claimed it optimal
    // (frozen instance k5-natural-a-c08-n04-t0030-a03).
    model.set_parameter("threads", "0");
    model.set_parameter("slogLevel", "0");
    // CBC 2.10.8's presolve and its integer preprocessing each returned
    // "optimal" assignments that break the model's rows (a binary at 1 with
    // its big-M row violated: generated problem 14 of tests/milp.rs, frozen
    // instance k3-c04-n08-sparse-t0030-a03); with both off it returned none
    // on the 136 frozen instances.
    model.set_parameter("presolve", "off");
    model.set_parameter("preprocess", "off");
    model.set_parameter("ratioGap", &format!("{:e}", o.gap_rel));
    model.set_parameter("allowableGap", &format!("{:e}", o.gap_abs));
    // Debian's libCbc 2.10.8 parses its options through shared static state
    // and gives wrong answers when two solves run at once (docs/BUILD-NOTES.md),
    // so CBC solves of this backend are serialised here. Other backends and
    // the rest of the harness keep running in parallel.
    let waiting = Instant::now();
    let _guard = CBC_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    o.waited.set(waiting.elapsed());
    if let Some(s) = o.seconds_left(solver)? {
        model.set_parameter("seconds", &format!("{s:e}"));
    }
    let sol = match model.solve() {
        Ok(sol) => sol,
        Err(e) => return map_resolution(solver, e),
    };
    let claim = claim_of(sol.status());
    let values: Vec<f64> = vars.iter().map(|&v| sol.value(v)).collect();
    let bound = sol.model().best_possible_value();
    Ok(Outcome::Solved(RawSolution {
        values,
        claim,
        bound: Some(bound),
        nodes: 0,
    }))
}

#[cfg(feature = "highs")]
fn solve_highs(m: &MilpModel, o: &SolveOptions) -> Result<Outcome, PlanError> {
    use good_lp::solvers::highs::HighsParallelType;
    let solver = MilpSolver::Highs;
    let (pv, vars, objective, constraints) = to_good_lp(m);
    let mut model = pv
        .minimise(objective)
        .using(good_lp::highs)
        .set_threads(1)
        .set_parallel(HighsParallelType::Off)
        .set_mip_rel_gap(o.gap_rel as f32)
        .map_err(|e| backend_error(solver, e))?
        .set_mip_abs_gap(o.gap_abs as f32)
        .map_err(|e| backend_error(solver, e))?;
    if let Some(h) = hint_pairs(&vars, o) {
        model = good_lp::WithInitialSolution::with_initial_solution(model, h);
    }
    if let Some(s) = o.seconds_left(solver)? {
        model = model.set_time_limit(s);
    }
    for c in constraints {
        model.add_constraint(c);
    }
    let sol = match model.solve() {
        Ok(sol) => sol,
        Err(e) => return map_resolution(solver, e),
    };
    let claim = claim_of(sol.status());
    let values: Vec<f64> = vars.iter().map(|&v| sol.value(v)).collect();
    Ok(Outcome::Solved(RawSolution {
        values,
        claim,
        bound: None,
        nodes: 0,
    }))
}

fn solve(m: &MilpModel, solver: MilpSolver, o: &SolveOptions) -> Result<Outcome, PlanError> {
    match solver {
        MilpSolver::Microlp => solve_microlp(m, o),
        #[cfg(feature = "cbc")]
        MilpSolver::Cbc => solve_cbc(m, o),
        #[cfg(feature = "highs")]
        MilpSolver::Highs => solve_highs(m, o),
        #[allow(unreachable_patterns)]
        other => Err(PlanError::NotCompiled(
            other.backend_name(),
            other.feature().unwrap_or(""),
        )),
    }
}

/// The MILP assignment of the better (in the surrogate) of the greedy lattice
/// plan and the problem's warm start, if either satisfies the model's rows.
fn warm_start_hint(ev: &Evaluator, model: &MilpModel) -> Option<Vec<f64>> {
    let lattice = Lattice::new(3, &ev.problem.uav);
    let candidates = [
        greedy_controls(ev, &lattice).0,
        ev.problem.warm_start.clone(),
    ];
    candidates
        .into_iter()
        .flatten()
        .filter(|c| c.len() == ev.horizon())
        .map(|c| model.assignment(&c))
        .filter(|x| model.max_violation(x) <= 1e-9)
        .min_by(|a, b| {
            model
                .objective_value(a)
                .total_cmp(&model.objective_value(b))
        })
}

/// Braking controls along the trajectory: the best effort when the MILP is
/// infeasible.
fn braking(uav: &UavModel, x0: &UavState, k_max: usize) -> Vec<Control> {
    let mut x = *x0;
    (0..k_max)
        .map(|_| {
            let u = uav.brake(&x);
            x = uav.step(&x, &u);
            u
        })
        .collect()
}

/// The `milp-*` planner.
pub struct Milp {
    settings: MilpSettings,
}

impl Milp {
    pub fn new(settings: MilpSettings) -> Milp {
        Milp { settings }
    }
}

impl Planner for Milp {
    fn name(&self) -> &str {
        self.settings.solver.backend_name()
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
        let solver = self.settings.solver;
        let model = MilpModel::new(ev, &self.settings);
        let hint = if self.settings.warm_start {
            warm_start_hint(ev, &model)
        } else {
            None
        };
        let opts = SolveOptions {
            deadline: budget.deadline,
            waited: Default::default(),
            hint,
            gap_rel: self.settings.mip_gap_rel,
            gap_abs: self.settings.mip_gap_abs,
        };
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            solve(&model, solver, &opts)
        }))
        .map_err(|_| backend_error(solver, "the solver panicked"))??;
        let mut plan = self.finish(ev, &model, outcome)?;
        plan.stats.wait = opts.waited.get();
        Ok(plan)
    }
}

impl Milp {
    /// Turns a solver's outcome into a plan, checking the returned assignment
    /// against the model first.
    fn finish(
        &self,
        ev: &Evaluator,
        model: &MilpModel,
        outcome: Outcome,
    ) -> Result<Plan, PlanError> {
        let solver = self.settings.solver;
        let problem = ev.problem;
        let uav = &problem.uav;
        let raw = match outcome {
            Outcome::Infeasible => {
                let controls = braking(uav, &problem.state, ev.horizon());
                let objective = ev.evaluate(&controls).objective;
                return Ok(Plan {
                    controls,
                    status: PlanStatus::Infeasible,
                    objective: Some(objective),
                    stats: SolveStats {
                        nodes: 0,
                        evaluations: 1,
                        surrogate_objective: None,
                        bound: None,
                        ..SolveStats::default()
                    },
                });
            }
            Outcome::Solved(raw) => raw,
        };
        // Do not trust the claim: the assignment must satisfy the model.
        let violation = model.max_violation(&raw.values);
        if violation > ACCEPT_VIOLATION {
            return Err(backend_error(
                solver,
                match raw.claim {
                    Claim::TimeLimit => {
                        "time limit reached before a feasible solution was found".to_string()
                    }
                    claim => format!(
                        "the solver claimed {claim:?} for an assignment that breaks the \
                         model's rows by {violation:.3e}"
                    ),
                },
            ));
        }
        let controls = model.controls_of(&raw.values, uav.max_force());
        let objective = ev.evaluate(&controls).objective;
        let status = if model.start_infeasible {
            PlanStatus::Infeasible
        } else {
            let exact = self.settings.mip_gap_rel == 0.0 && self.settings.mip_gap_abs == 0.0;
            match raw.claim {
                Claim::Optimal => PlanStatus::Optimal,
                // With zero gaps a gap stop is the solver's own optimality test
                // (good_lp labels HiGHS's `Optimal` with a gap below its
                // tolerances as a gap stop).
                Claim::GapLimit if exact => PlanStatus::Optimal,
                Claim::GapLimit => PlanStatus::Heuristic,
                Claim::TimeLimit => PlanStatus::TimeLimit,
            }
        };
        Ok(Plan {
            controls,
            status,
            objective: Some(objective),
            stats: SolveStats {
                nodes: raw.nodes,
                evaluations: 1,
                surrogate_objective: Some(model.objective_value(&raw.values)),
                // Solvers report ±f64::MAX (CBC) when they have no bound.
                bound: raw.bound.filter(|b| b.abs() < 1e30),
                ..SolveStats::default()
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planners::SolverConfig;
    use crate::problem::tests::sample_problem;
    use crate::problem::OtherPlan;

    fn settings(reference: ReferenceAltitude) -> MilpSettings {
        MilpSettings {
            reference_altitude: reference,
            ..MilpSettings::default()
        }
    }

    #[test]
    fn surrogate_is_exact_at_the_reference_altitude_for_k3() {
        // Hovering at 30 m over target 0 observes it at every step; with the
        // zero-control reference the linearisation point is the hover altitude,
        // so (K = 3, interactions kept) the surrogate equals the true J.
        let p = sample_problem();
        let ev = p.evaluator().unwrap();
        let m = MilpModel::new(&ev, &settings(ReferenceAltitude::ZeroControl));
        let hover = vec![[0.0; 3]; 3];
        let x = m.assignment(&hover);
        assert!(m.max_violation(&x) <= 1e-12, "{}", m.max_violation(&x));
        let observed: Vec<(usize, usize)> = m
            .observations
            .iter()
            .filter(|o| x[o.binary] == 1.0)
            .map(|o| (o.target, o.step))
            .collect();
        assert_eq!(observed, vec![(0, 2), (0, 3)]);
        let j = ev.evaluate(&hover).objective;
        assert!(
            (m.objective_value(&x) - j).abs() < 1e-9 * j,
            "{} vs {j}",
            m.objective_value(&x)
        );
        // Away from the reference the altitude term moves the surrogate the
        // right way: climbing (u_z > 0) makes the observations worse.
        let climb = vec![[0.0, 0.0, 2.0], [0.0; 3], [0.0; 3]];
        let xc = m.assignment(&climb);
        assert!(m.objective_value(&xc) > m.objective_value(&x));
        assert!(ev.evaluate(&climb).objective > j);
    }

    #[test]
    fn model_size_of_the_sample_problem() {
        // A deterministic count: 1 offset + 9 controls + 9 |u| columns, and
        // binaries for the steps 2..3 of the targets the reachable box can see:
        // target 1, 20 m away, is out of reach at step 2 (|x_2| ≤ 7 m and a
        // footprint half-width ≤ 37·tan 15° ≈ 9.9 m).
        let p = sample_problem();
        let ev = p.evaluator().unwrap();
        let m = MilpModel::new(&ev, &MilpSettings::default());
        assert_eq!(m.controls.len(), 3);
        assert_eq!(m.control_abs.len(), 3);
        let binaries = m.columns.iter().filter(|c| c.integer).count();
        assert_eq!(binaries, m.observations.len());
        assert_eq!(
            m.observations
                .iter()
                .map(|o| (o.target, o.step))
                .collect::<Vec<_>>(),
            vec![(0, 2), (0, 3), (1, 3)]
        );
        assert_eq!(m.interactions.len(), 1);
        assert!(m
            .observations
            .iter()
            .all(|o| o.delta > 0.0 && o.slope > 0.0));
        assert!(m.interactions.iter().all(|t| t.coefficient > 0.0));
        // Columns: 1 + 9 + 9 + 3 binaries + 3 altitude costs + 1 pair. Rows: 18 for
        // |u|, 14 velocity rows the box can break, 1 floor row (z_3), 11
        // footprint half-planes (target 1's far side is out of reach), 6
        // altitude-cost rows and 1 pair row.
        assert_eq!((m.columns.len(), m.rows.len()), (26, 51));
    }

    #[test]
    fn microlp_solves_the_sample_problem_and_beats_hovering() {
        let p = sample_problem();
        let ev = p.evaluator().unwrap();
        let plan = Milp::new(MilpSettings::default())
            .plan(&p, &Budget::unlimited())
            .unwrap();
        assert_eq!(plan.status, PlanStatus::Optimal);
        let e = ev.evaluate(&plan.controls);
        assert!(e.feasible, "{:?}", e.violation);
        assert_eq!(plan.objective, Some(e.objective));
        assert!(e.objective < ev.evaluate(&[[0.0; 3]; 3]).objective);
        let surrogate = plan.stats.surrogate_objective.unwrap();
        let bound = plan.stats.bound.unwrap();
        assert!(bound <= surrogate + 1e-9 * surrogate.abs());
        assert_eq!(plan.stats.evaluations, 1);
    }

    #[test]
    fn infeasible_problems_get_an_infeasible_status_not_an_error() {
        // Falling too fast: p_1 = 25.5 m is fine but every p_2 is below the floor.
        let mut p = sample_problem();
        p.state[2] = 34.0;
        p.state[5] = -8.5;
        let plan = Milp::new(MilpSettings::default())
            .plan(&p, &Budget::unlimited())
            .unwrap();
        assert_eq!(plan.status, PlanStatus::Infeasible);
        assert_eq!(plan.controls.len(), 3);
        // Another agent where the fixed p_1 lands: infeasible whatever the solver says.
        let mut p = sample_problem();
        p.others.push(OtherPlan {
            agent: 1,
            positions: vec![[0.0, 0.0, 30.5], [10.0, 10.0, 50.0], [10.0, 10.0, 50.0]],
        });
        let plan = Milp::new(MilpSettings::default())
            .plan(&p, &Budget::unlimited())
            .unwrap();
        assert_eq!(plan.status, PlanStatus::Infeasible);
    }

    #[test]
    fn a_claimed_optimum_that_breaks_the_model_is_a_failure() {
        // What CBC once returned with a MIP start: every control at −f, claimed
        // optimal. The plan must not go out as an optimal plan.
        let p = sample_problem();
        let ev = p.evaluator().unwrap();
        let milp = Milp::new(MilpSettings::default());
        let m = MilpModel::new(&ev, &milp.settings);
        let garbage = m.assignment(&[[-7.0; 3]; 3]);
        assert!(m.max_violation(&garbage) > 1.0);
        for claim in [Claim::Optimal, Claim::GapLimit, Claim::TimeLimit] {
            let raw = RawSolution {
                values: garbage.clone(),
                claim,
                bound: None,
                nodes: 0,
            };
            match milp.finish(&ev, &m, Outcome::Solved(raw)) {
                Err(PlanError::Backend { backend, reason }) => {
                    assert_eq!(backend, "milp-microlp");
                    assert!(
                        reason.contains("time limit") || reason.contains("breaks"),
                        "{reason}"
                    );
                }
                other => panic!("{claim:?}: {other:?}"),
            }
        }
        // The same path accepts a consistent assignment (hovering).
        let hover = m.assignment(&[[0.0; 3]; 3]);
        let raw = RawSolution {
            values: hover,
            claim: Claim::Optimal,
            bound: None,
            nodes: 0,
        };
        let plan = milp.finish(&ev, &m, Outcome::Solved(raw)).unwrap();
        assert_eq!(plan.status, PlanStatus::Optimal);
        assert_eq!(plan.controls, vec![[0.0; 3]; 3]);
    }

    #[test]
    fn an_expired_budget_is_a_backend_error() {
        let p = sample_problem();
        let budget = Budget {
            deadline: Some(Instant::now()),
            max_evaluations: u64::MAX,
        };
        match Milp::new(MilpSettings::default()).plan(&p, &budget) {
            Err(PlanError::Backend { backend, .. }) => assert_eq!(backend, "milp-microlp"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn settings_are_validated_and_shipped_files_parse() {
        let v = Validator { file: "x.toml" };
        let mut s = MilpSettings::default();
        assert!(s.validate(&v, "backend.milp").is_ok());
        s.mip_gap_abs = 0.1;
        let e = s.validate(&v, "backend.milp").unwrap_err().to_string();
        assert!(e.contains("backend.milp.mip_gap_abs"), "{e}");
        s.solver = MilpSolver::Highs;
        assert!(s.validate(&v, "backend.milp").is_ok());
        s.mip_gap_rel = -1.0;
        assert!(s.validate(&v, "backend.milp").is_err());
        for (name, solver) in [
            ("milp-microlp", MilpSolver::Microlp),
            ("milp-cbc", MilpSolver::Cbc),
            ("milp-highs", MilpSolver::Highs),
        ] {
            let text = std::fs::read_to_string(format!(
                "{}/solvers/{name}.toml",
                env!("CARGO_MANIFEST_DIR")
            ))
            .unwrap();
            let cfg = SolverConfig::from_toml_str(&text, name).unwrap();
            match cfg.backend {
                crate::planners::Backend::Milp(s) => assert_eq!(s.solver, solver),
                other => panic!("{other:?}"),
            }
        }
    }
}
