//! The one MPC problem and its true-objective evaluator (paper eq. 8–13, MODEL.md §7).
//!
//! A [`Problem`] holds everything a backend needs to plan for agent `a` at step
//! `τ`: its own state, the other agents' planned positions, the fused estimates
//! of the targets in its cluster, the limits, the noise model and the horizon
//! `K`. It is plain serialisable data, so problems met in closed loop can be
//! frozen as instances.
//!
//! The [`Evaluator`] computes the *true objective*
//!
//! ```text
//! for k = 1..K:
//!     m_k = A_c m_{k−1};   P⁻_k = A_c P_{k−1} A_cᵀ + Q
//!     for each other agent i (in order) whose footprint at k holds m_k: P⁻_k ← update(P⁻_k, R(z_i,k))
//!     P_k = update(P⁻_k, R(z_a,k)) if m_k is in a's footprint, else P⁻_k
//! J = Σ_k Σ_j tr(P_k)
//! ```
//!
//! with `R(z) = (λ·σ(z))²·I₂` (with `drift-aware` prediction the mean step is
//! `m_k = A_c m_{k−1} + [d_k; 0]`, the target's forecast drift displacements
//! [`TargetPrior::drift`], as the filter predicts: `crate::estimate::motion`),
//! and the feasibility of a control sequence: the
//! acceleration, velocity, altitude and world limits at every step and
//! `‖p_a,k − p_i,k‖ ≥ d_t` to every other agent's planned position. Every
//! backend's plan is scored by this evaluator, whatever it optimised internally.
//! **Ties.** When no control can bring a target into view within the horizon,
//! every plan has the same J and an arbitrary tie-break (the first lattice
//! control, say) flies the agent away for good. The problem therefore orders
//! plans lexicographically: J first, then the *pursuit distance*, the horizontal
//! distance from the agent's position at step K to the centroid of its
//! cluster's predicted positions at K ([`Evaluator::pursuit`]). J ties are exact
//! (equal floating-point values arise exactly when two plans observe the same
//! targets at the same altitudes), so the tie-break never trades any J. Exact
//! backends break the remaining ties alike (first in lattice order, coasting
//! last control), so `exhaustive` and `bnb` return the same plan.
//!
//! The step primitives ([`Evaluator::advance`], [`Evaluator::step_covs`]) are the
//! same code [`Evaluator::evaluate`] runs, so a tree search built on them
//! computes bit-identical objectives.

use std::sync::Arc;

use nalgebra::{Matrix4, Vector4};
use serde::{Deserialize, Serialize};

use crate::estimate::irf::Q2Table;
use crate::estimate::kalman::{apply_gain, KalmanModel};
pub use crate::estimate::DEFAULT_GATE_PROBABILITY;
use crate::model::camera::Sensor;
use crate::model::gaussian::{interval_mass, rect_mass};
use crate::model::uav::{Control, LimitViolation, UavModel, UavState, LIMIT_TOL};
pub use crate::scenario::{Objective, Visibility};
use crate::scenario::{ScenarioError, Validator};

/// Version of the serialised problem schema (frozen instances).
pub const PROBLEM_SCHEMA_VERSION: u32 = 1;

/// The fused estimate of one target of the agent's cluster.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetPrior {
    /// Index of the target in the mission.
    pub target: usize,
    /// `[x, y, vx, vy]`.
    pub mean: [f64; 4],
    /// Row-major 4×4 covariance.
    pub cov: [[f64; 4]; 4],
    /// The forecast drift displacements `d_1 … d_K` of the predicted mean
    /// (`drift-aware`: `m_k = F m_{k−1} + [d_k; 0]`, `crate::estimate::motion`);
    /// none for the linear models (written only when set).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drift: Option<Vec<[f64; 2]>>,
}

impl TargetPrior {
    pub fn cov_matrix(&self) -> Matrix4<f64> {
        Matrix4::from_fn(|i, j| self.cov[i][j])
    }
    pub fn mean_vector(&self) -> Vector4<f64> {
        Vector4::from_row_slice(&self.mean)
    }
}

/// Another agent's planned positions at steps `1..=K`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OtherPlan {
    pub agent: usize,
    pub positions: Vec<[f64; 3]>,
}

/// The MPC problem of one agent at one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Problem {
    /// The planning agent's index.
    pub agent: usize,
    /// Mission step τ at which the problem arose.
    pub step: usize,
    /// Horizon K.
    pub horizon: usize,
    pub uav: UavModel,
    pub sensor: Sensor,
    pub kalman: KalmanModel,
    /// λ in R(z) = (λσ(z))² I.
    pub noise_scale: f64,
    /// d_t (m).
    pub collision_distance: f64,
    /// The agent's state at τ.
    pub state: UavState,
    pub targets: Vec<TargetPrior>,
    pub others: Vec<OtherPlan>,
    /// The agent's previous plan shifted by one step (last control repeated as
    /// zero), a warm start for backends that want one.
    pub warm_start: Option<Vec<Control>>,
    /// How visibility enters the pseudo-updates (`mean` in instances written
    /// before the setting existed; written only when not `mean`).
    #[serde(default, skip_serializing_if = "Visibility::is_mean")]
    pub visibility: Visibility,
    /// The measurement-origin model of the pseudo-updates (`known` in
    /// instances written before the setting existed; written only when `irf`).
    #[serde(default, skip_serializing_if = "Objective::is_known")]
    pub objective: Objective,
    /// λ, false alarms per m² per frame (`detection.clutter_density`; read
    /// by the `irf` objective; written only when not 0).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub clutter_density: f64,
    /// P_G, the gate probability of the `irf` objective's PDA
    /// (`estimator.gate_probability`; written only when not the default).
    #[serde(
        default = "default_gate_probability",
        skip_serializing_if = "is_default_gate_probability"
    )]
    pub gate_probability: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

fn default_gate_probability() -> f64 {
    DEFAULT_GATE_PROBABILITY
}

fn is_default_gate_probability(p: &f64) -> bool {
    *p == DEFAULT_GATE_PROBABILITY
}

/// A structural problem error (wrong lengths, non-finite numbers).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProblemError {
    #[error("horizon must be at least 1")]
    ZeroHorizon,
    #[error("other agent {agent} has {got} planned positions, the horizon is {want}")]
    OtherPlanLength {
        agent: usize,
        got: usize,
        want: usize,
    },
    #[error("field `{0}` holds a non-finite number")]
    NotFinite(&'static str),
    #[error("target {target} has {got} drift displacements, the horizon is {want}")]
    DriftLength {
        target: usize,
        got: usize,
        want: usize,
    },
}

/// Where and why a control sequence is infeasible.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Violation {
    /// Step `k` (1-based) whose state breaks a limit, or the control index + 1.
    pub step: usize,
    pub kind: LimitViolation,
}

impl Violation {
    /// `Kind@step`, the spelling of the `violation` columns.
    pub fn describe(&self) -> String {
        format!("{:?}@{}", self.kind, self.step)
    }
}

/// The evaluator's verdict on a control sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// True objective J (computed along the trajectory even if infeasible).
    pub objective: f64,
    pub feasible: bool,
    pub violation: Option<Violation>,
    /// States at steps 0..=K.
    pub states: Vec<UavState>,
    /// Number of (target, step) pairs the planning agent observes.
    pub observations: usize,
    /// The tie-break of equal-J plans ([`Evaluator::pursuit`]).
    pub pursuit: f64,
}

/// The prepared evaluator of one problem: predicted means and the other agents'
/// pseudo-updates do not depend on the planning agent's controls, so they are
/// computed once here.
#[derive(Debug, Clone)]
pub struct Evaluator<'p> {
    pub problem: &'p Problem,
    horizon: usize,
    n_targets: usize,
    /// Predicted mean position of target j at step k: index `(k−1)·C + j`.
    means: Vec<[f64; 2]>,
    /// Noise variances of the other agents' pseudo-updates at `(k−1)·C + j`, in order.
    other_r2: Vec<f64>,
    /// Their detection weights γ, parallel to `other_r2` (empty with `mean`
    /// visibility, whose weights are all 1).
    other_gamma: Vec<f64>,
    other_ranges: Vec<(u32, u32)>,
    /// With `expected` visibility: the open-loop predicted position spread of
    /// target j at step k, `(σ_x, σ_y, P_xy)` at `(k−1)·C + j`.
    spreads: Vec<[f64; 3]>,
    expected: bool,
    /// With the `irf` objective: the table of `q₂` of the problem's gate.
    irf: Option<Arc<Q2Table>>,
    /// With `irf`: the detection probability `p(z)` of each of the other
    /// agents' pseudo-updates, parallel to `other_r2`.
    other_pd: Vec<f64>,
    prior_covs: Vec<Matrix4<f64>>,
    /// Centroid of the cluster's predicted positions at step K (the pursuit point).
    pursuit_point: Option<[f64; 2]>,
}

impl Problem {
    /// Checks lengths and finiteness.
    ///
    /// # Errors
    /// [`ProblemError`] for the first structural fault.
    pub fn validate(&self) -> Result<(), ProblemError> {
        if self.horizon == 0 {
            return Err(ProblemError::ZeroHorizon);
        }
        if !self.state.iter().all(|x| x.is_finite()) {
            return Err(ProblemError::NotFinite("state"));
        }
        for o in &self.others {
            if o.positions.len() != self.horizon {
                return Err(ProblemError::OtherPlanLength {
                    agent: o.agent,
                    got: o.positions.len(),
                    want: self.horizon,
                });
            }
            if !o.positions.iter().flatten().all(|x| x.is_finite()) {
                return Err(ProblemError::NotFinite("others.positions"));
            }
        }
        for t in &self.targets {
            if !t
                .mean
                .iter()
                .chain(t.cov.iter().flatten())
                .all(|x| x.is_finite())
            {
                return Err(ProblemError::NotFinite("targets"));
            }
            if let Some(d) = &t.drift {
                if d.len() != self.horizon {
                    return Err(ProblemError::DriftLength {
                        target: t.target,
                        got: d.len(),
                        want: self.horizon,
                    });
                }
                if !d.iter().flatten().all(|x| x.is_finite()) {
                    return Err(ProblemError::NotFinite("targets.drift"));
                }
            }
        }
        Ok(())
    }

    /// Planning noise variance per axis at altitude `z`: (λσ(z))².
    #[inline]
    pub fn r2(&self, z: f64) -> f64 {
        let s = self.noise_scale * self.sensor.sigma(z);
        s * s
    }

    pub fn evaluator(&self) -> Result<Evaluator<'_>, ProblemError> {
        Evaluator::new(self)
    }

    /// Checks a problem that came from outside the closed loop (a frozen
    /// instance, a Python dict, an external planner's copy) once, for every
    /// backend: every number within the range a scenario's field has, then
    /// the structure every backend assumes: symmetric positive semi-definite
    /// covariances (prior and process noise, within [`SPD_TOL`]), one `dt`
    /// for the UAV and the filter, and a filter transition `(pv, vv)` that is
    /// one of the exact discretisations of `crate::estimate::kalman` (constant
    /// velocity `(dt, 1)`, random walk `(0, 0)`, or damped
    /// `(τ(1 − φ), φ)` with `φ = e^{−dt/τ}`).
    ///
    /// # Errors
    /// The first field that breaks a check, named `problem.…`.
    pub fn check(&self, file: &str) -> Result<(), ScenarioError> {
        check_ranges(file, self)?;
        let v = Validator { file };
        let k = &self.kalman;
        if !same_value(k.dt, self.uav.dt) {
            return Err(v.err(
                "problem.kalman.dt",
                format!(
                    "{} differs from problem.uav.dt = {} (one control period for the drone and the filter)",
                    k.dt, self.uav.dt
                ),
            ));
        }
        check_transition(&v, k)?;
        check_covariance(&v, "problem.kalman.q", &k.q)?;
        for (i, t) in self.targets.iter().enumerate() {
            check_covariance(&v, &format!("problem.targets[{i}].cov"), &t.cov_matrix())?;
        }
        self.validate()
            .map_err(|e| ScenarioError::invalid(file, "problem", e.to_string()))
    }
}

/// The largest covariance entry a problem may hold: far beyond what a
/// scenario's ranges produce over a mission (`Q_pp = σ_a²δt⁴/4` reaches 4e19
/// at δt = 3600 s and σ_a = 1000 m/s²; `random-walk`'s `Q_vv = q²/δt` grows
/// without bound as δt → 0), yet finite with room for the filter's algebra.
pub const MAX_COVARIANCE: f64 = 1e30;

/// The range of `problem.gate_probability`, that of `estimator.gate_probability`.
pub const MIN_GATE_PROBABILITY: f64 = 0.5;
/// See [`MIN_GATE_PROBABILITY`].
pub const MAX_GATE_PROBABILITY: f64 = 0.999_999;

/// Relative tolerance of the covariance checks of [`Problem::check`]:
/// `|P_ij − P_ji| ≤ SPD_TOL·max_i P_ii` and `λ_min(P) ≥ −SPD_TOL·tr(P)`.
pub const SPD_TOL: f64 = 1e-9;

fn same_value(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
}

/// A symmetric positive semi-definite 4×4 covariance, within [`SPD_TOL`].
fn check_covariance(v: &Validator, field: &str, p: &Matrix4<f64>) -> Result<(), ScenarioError> {
    let scale = (0..4).map(|i| p[(i, i)].abs()).fold(0.0, f64::max);
    for i in 0..4 {
        for j in 0..i {
            if (p[(i, j)] - p[(j, i)]).abs() > SPD_TOL * scale {
                return Err(v.err(
                    &format!("{field}[{i}][{j}]"),
                    format!(
                        "{} differs from {field}[{j}][{i}] = {}: a covariance is symmetric (tolerance {SPD_TOL:e} of the largest variance)",
                        p[(i, j)],
                        p[(j, i)]
                    ),
                ));
            }
        }
    }
    let symmetric = (p + p.transpose()) * 0.5;
    let smallest = symmetric.symmetric_eigenvalues().min();
    if smallest < -SPD_TOL * p.trace().abs() {
        return Err(v.err(
            field,
            format!(
                "is not positive semi-definite (smallest eigenvalue {smallest:e}, trace {:e}; tolerance {SPD_TOL:e} of the trace)",
                p.trace()
            ),
        ));
    }
    Ok(())
}

/// The filter's per-axis transition `(pv, vv)` is one of its exact discretisations.
fn check_transition(v: &Validator, k: &KalmanModel) -> Result<(), ScenarioError> {
    let (dt, a, b) = (k.dt, k.pv, k.vv);
    let ok = if b == 1.0 {
        same_value(a, dt)
    } else if b == 0.0 {
        // Random walk (0), or damped with φ = e^{−δt/τ} below the smallest
        // double: τ(1 − φ) = τ < δt/745.
        (0.0..=dt / 700.0).contains(&a)
    } else if b > 0.0 && b < 1.0 {
        let tau = -dt / b.ln();
        (a - tau * (1.0 - b)).abs() <= 1e-9 * dt
    } else {
        false
    };
    if ok {
        return Ok(());
    }
    Err(v.err(
        "problem.kalman.pv",
        format!(
            "(pv, vv) = ({a}, {b}) is not a transition of the filter's motion models at dt = {dt}: \
             constant velocity (dt, 1), random walk (0, 0), or damped (τ(1 − φ), φ) with φ = exp(−dt/τ) in (0, 1)"
        ),
    ))
}

/// Every number of a problem against the ranges a scenario's
/// fields have ([`crate::scenario::validate_uav`], `validate_detection`,
/// `validate_planning` and the size limits), so an instance holds nothing a
/// scenario could not have produced: sizes before anything is allocated from
/// them, then limits, then finiteness of the state, priors and plans.
///
/// # Errors
/// The first field outside its range, named `problem.…`.
fn check_ranges(file: &str, p: &Problem) -> Result<(), ScenarioError> {
    use crate::scenario::{
        validate_detection, validate_planning, validate_uav, Validator, MAX_AGENTS, MAX_CASTAWAYS,
        MAX_HORIZON, MAX_STEPS,
    };
    let v = Validator { file };
    v.count_u64("problem.horizon", p.horizon as u64, 1, MAX_HORIZON)?;
    v.count_u64("problem.step", p.step as u64, 0, MAX_STEPS)?;
    v.count_u64("problem.agent", p.agent as u64, 0, MAX_AGENTS - 1)?;
    v.count_u64("problem.targets", p.targets.len() as u64, 0, MAX_CASTAWAYS)?;
    v.count_u64("problem.others", p.others.len() as u64, 0, MAX_AGENTS - 1)?;
    validate_uav(&v, "problem.uav", "problem.uav.dt", &p.uav)?;
    let s = &p.sensor;
    validate_detection(&v, "problem.sensor", s.alpha1, s.alpha2, s.p_min, s.zeta)?;
    // tan(θ/2) for a field of view θ in (0°, 180°).
    v.range_open_closed("problem.sensor.tan_half_x", s.tan_half_x, 0.0, 1e6)?;
    v.range_open_closed("problem.sensor.tan_half_y", s.tan_half_y, 0.0, 1e6)?;
    validate_planning(&v, "problem", p.collision_distance, p.noise_scale)?;
    v.range(
        "problem.clutter_density",
        p.clutter_density,
        0.0,
        crate::model::camera::MAX_CLUTTER_DENSITY,
    )?;
    v.range(
        "problem.gate_probability",
        p.gate_probability,
        MIN_GATE_PROBABILITY,
        MAX_GATE_PROBABILITY,
    )?;
    let k = &p.kalman;
    v.range_open_closed("problem.kalman.dt", k.dt, 0.0, 3600.0)?;
    v.range("problem.kalman.pv", k.pv, 0.0, 1e6)?;
    v.range("problem.kalman.vv", k.vv, 0.0, 1.0)?;
    for i in 0..4 {
        v.range(
            &format!("problem.kalman.q[{i}][{i}]"),
            k.q[(i, i)],
            0.0,
            MAX_COVARIANCE,
        )?;
        for j in 0..4 {
            v.range(
                &format!("problem.kalman.q[{i}][{j}]"),
                k.q[(i, j)],
                -MAX_COVARIANCE,
                MAX_COVARIANCE,
            )?;
        }
    }
    let box_half = p.uav.world_half_width;
    for (axis, x) in p.state.iter().enumerate() {
        v.range(&format!("problem.state[{axis}]"), *x, -1e7, 1e7)?;
    }
    if p.state[0].abs() > box_half || p.state[1].abs() > box_half {
        return Err(v.err(
            "problem.state",
            format!("lies outside the world box ±{box_half} (problem.uav.world_half_width)"),
        ));
    }
    for (i, t) in p.targets.iter().enumerate() {
        v.count_u64(
            &format!("problem.targets[{i}].target"),
            t.target as u64,
            0,
            MAX_CASTAWAYS - 1,
        )?;
        for (a, x) in t.mean.iter().enumerate() {
            v.range(&format!("problem.targets[{i}].mean[{a}]"), *x, -1e9, 1e9)?;
        }
        for (k, d) in t.drift.iter().flatten().enumerate() {
            for (a, x) in d.iter().enumerate() {
                v.range(
                    &format!("problem.targets[{i}].drift[{k}][{a}]"),
                    *x,
                    -1e6,
                    1e6,
                )?;
            }
        }
        for r in 0..4 {
            v.range(
                &format!("problem.targets[{i}].cov[{r}][{r}]"),
                t.cov[r][r],
                0.0,
                MAX_COVARIANCE,
            )?;
            for c in 0..4 {
                v.range(
                    &format!("problem.targets[{i}].cov[{r}][{c}]"),
                    t.cov[r][c],
                    -MAX_COVARIANCE,
                    MAX_COVARIANCE,
                )?;
            }
        }
    }
    for (i, o) in p.others.iter().enumerate() {
        v.count_u64(
            &format!("problem.others[{i}].agent"),
            o.agent as u64,
            0,
            MAX_AGENTS - 1,
        )?;
        if o.positions.len() != p.horizon {
            return Err(v.err(
                &format!("problem.others[{i}].positions"),
                format!(
                    "has {} planned positions, problem.horizon is {}",
                    o.positions.len(),
                    p.horizon
                ),
            ));
        }
        for (k, q) in o.positions.iter().enumerate() {
            for (a, x) in q.iter().enumerate() {
                v.range(
                    &format!("problem.others[{i}].positions[{k}][{a}]"),
                    *x,
                    -1e7,
                    1e7,
                )?;
            }
        }
    }
    if let Some(w) = &p.warm_start {
        if w.len() != p.horizon {
            return Err(v.err(
                "problem.warm_start",
                format!("has {} controls, problem.horizon is {}", w.len(), p.horizon),
            ));
        }
        for (k, u) in w.iter().enumerate() {
            for (a, x) in u.iter().enumerate() {
                v.range(&format!("problem.warm_start[{k}][{a}]"), *x, -1e7, 1e7)?;
            }
        }
    }
    Ok(())
}

impl<'p> Evaluator<'p> {
    /// Prepares the evaluator.
    ///
    /// # Errors
    /// See [`Problem::validate`].
    pub fn new(problem: &'p Problem) -> Result<Evaluator<'p>, ProblemError> {
        problem.validate()?;
        let k_max = problem.horizon;
        let c = problem.targets.len();
        let mut means = Vec::with_capacity(k_max * c);
        let mut current: Vec<Vector4<f64>> =
            problem.targets.iter().map(|t| t.mean_vector()).collect();
        for k in 0..k_max {
            for (m, t) in current.iter_mut().zip(&problem.targets) {
                *m = problem.kalman.predict_mean(m);
                if let Some(d) = &t.drift {
                    m[0] += d[k][0];
                    m[1] += d[k][1];
                }
                means.push([m[0], m[1]]);
            }
        }
        let expected = problem.visibility == Visibility::Expected;
        // The open-loop prediction of each target's covariance: where the
        // target will be at step k given what is known now, whatever the
        // (future) measurements; expected visibility weighs the footprint by it.
        let mut spreads = Vec::new();
        if expected {
            spreads.reserve(k_max * c);
            let mut covs: Vec<Matrix4<f64>> =
                problem.targets.iter().map(|t| t.cov_matrix()).collect();
            for _ in 0..k_max {
                for p in covs.iter_mut() {
                    *p = problem.kalman.predict_cov(p);
                    spreads.push([
                        p[(0, 0)].max(0.0).sqrt(),
                        p[(1, 1)].max(0.0).sqrt(),
                        p[(0, 1)],
                    ]);
                }
            }
        }
        // Sized for the worst case (every other agent sees every target at
        // every step), so that it never reallocates.
        let mut other_r2 = Vec::with_capacity(k_max * c * problem.others.len());
        // Weights only with `expected` visibility (with `mean` they are all 1).
        let mut other_gamma = Vec::with_capacity(if expected {
            k_max * c * problem.others.len()
        } else {
            0
        });
        let irf = (problem.objective == Objective::Irf)
            .then(|| crate::estimate::irf::table(problem.gate_probability));
        let mut other_pd = Vec::new();
        let mut other_ranges = Vec::with_capacity(k_max * c);
        for k in 1..=k_max {
            for j in 0..c {
                let m = means[(k - 1) * c + j];
                let start = other_r2.len() as u32;
                for o in &problem.others {
                    let p = o.positions[k - 1];
                    let gamma = if expected && irf.is_some() {
                        footprint_mass(&problem.sensor, p, m, spreads[(k - 1) * c + j])
                    } else if expected {
                        expected_detection(&problem.sensor, p, m, spreads[(k - 1) * c + j])
                    } else if problem.sensor.in_view(p, m) {
                        1.0
                    } else {
                        0.0
                    };
                    if gamma > 0.0 {
                        other_r2.push(problem.r2(p[2]));
                        if expected {
                            other_gamma.push(gamma);
                        }
                        if irf.is_some() {
                            other_pd.push(problem.sensor.p_detect(p[2]));
                        }
                    }
                }
                other_ranges.push((start, other_r2.len() as u32));
            }
        }
        let pursuit_point = (c > 0).then(|| {
            let last = &means[(k_max - 1) * c..];
            let n = c as f64;
            [
                last.iter().map(|m| m[0]).sum::<f64>() / n,
                last.iter().map(|m| m[1]).sum::<f64>() / n,
            ]
        });
        Ok(Evaluator {
            pursuit_point,
            problem,
            horizon: k_max,
            n_targets: c,
            means,
            other_r2,
            other_gamma,
            other_ranges,
            spreads,
            expected,
            irf,
            other_pd,
            prior_covs: problem.targets.iter().map(|t| t.cov_matrix()).collect(),
        })
    }

    pub fn horizon(&self) -> usize {
        self.horizon
    }
    pub fn n_targets(&self) -> usize {
        self.n_targets
    }
    /// Posterior covariances at step 0 (the fused estimates).
    pub fn prior_covs(&self) -> &[Matrix4<f64>] {
        &self.prior_covs
    }
    /// Predicted mean position of target `j` at step `k` (1-based).
    #[inline]
    pub fn predicted_mean(&self, k: usize, j: usize) -> [f64; 2] {
        self.means[(k - 1) * self.n_targets + j]
    }
    /// The other agents' pseudo-update noise variances for target `j` at step `k`.
    #[inline]
    pub fn other_updates(&self, k: usize, j: usize) -> &[f64] {
        let (a, b) = self.other_ranges[(k - 1) * self.n_targets + j];
        &self.other_r2[a as usize..b as usize]
    }

    /// Their detection weights γ, parallel to [`Evaluator::other_updates`]
    /// with `expected` visibility (empty with `mean`, whose weights are all 1).
    #[inline]
    pub fn other_gammas(&self, k: usize, j: usize) -> &[f64] {
        if !self.expected {
            return &[];
        }
        let (a, b) = self.other_ranges[(k - 1) * self.n_targets + j];
        &self.other_gamma[a as usize..b as usize]
    }

    /// Applies the other agents' pseudo-updates of target `j` at step `k` to the
    /// prediction `p`, in order.
    #[inline]
    pub fn apply_other_updates(&self, k: usize, j: usize, mut p: Matrix4<f64>) -> Matrix4<f64> {
        if let Some(table) = &self.irf {
            return self.apply_other_updates_irf(table, k, j, p);
        }
        let kf = &self.problem.kalman;
        if self.expected {
            for (&r2, &g) in self.other_updates(k, j).iter().zip(self.other_gammas(k, j)) {
                p = kf.update_cov_weighted(&p, r2, g);
            }
        } else {
            for &r2 in self.other_updates(k, j) {
                p = kf.update_cov(&p, r2);
            }
        }
        p
    }

    /// [`Evaluator::apply_other_updates`] with the `irf` objective: each
    /// update weighted by its `q₂` (kept out of line so that the `known`
    /// path stays as small as it was).
    #[inline(never)]
    fn apply_other_updates_irf(
        &self,
        table: &Q2Table,
        k: usize,
        j: usize,
        mut p: Matrix4<f64>,
    ) -> Matrix4<f64> {
        let kf = &self.problem.kalman;
        let (a, b) = self.other_ranges[(k - 1) * self.n_targets + j];
        for i in a as usize..b as usize {
            let r2 = self.other_r2[i];
            let base = if self.expected {
                self.other_gamma[i]
            } else {
                1.0
            };
            let q = table.reduction(self.other_pd[i], self.problem.clutter_density, &p, r2);
            p = kf.update_cov_weighted(&p, r2, base * q);
        }
        p
    }

    /// Whether the problem uses `expected` visibility.
    #[inline]
    pub fn expected_visibility(&self) -> bool {
        self.expected
    }

    /// The `q₂` table with the `irf` objective (`None` with `known`).
    #[inline]
    pub fn irf_table(&self) -> Option<&Q2Table> {
        self.irf.as_deref()
    }

    /// With the `irf` objective: `q₂(p(z), λ·V_gate)` of an observation
    /// from altitude `z` (noise `r2`) of the prediction `p`; 0 with `known`.
    #[inline]
    pub fn irf_reduction(&self, z: f64, r2: f64, p: &Matrix4<f64>) -> f64 {
        match &self.irf {
            Some(t) => t.reduction(
                self.problem.sensor.p_detect(z),
                self.problem.clutter_density,
                p,
                r2,
            ),
            None => 0.0,
        }
    }

    /// With the `irf` objective, the weight of the planning agent's own
    /// pseudo-update of target `j` at step `k` from `pos` (noise `r2`) on the
    /// prediction `p`: `q₂` if the predicted mean is in the footprint (`mean`
    /// visibility) or `mass·q₂` with the footprint mass of the predicted
    /// spread (`expected`); 0 when it is not seen.
    #[inline]
    pub fn irf_weight(&self, k: usize, j: usize, pos: [f64; 3], r2: f64, p: &Matrix4<f64>) -> f64 {
        let base = if self.expected {
            footprint_mass(
                &self.problem.sensor,
                pos,
                self.predicted_mean(k, j),
                self.spread(k, j),
            )
        } else if self.observes(k, j, pos) {
            1.0
        } else {
            0.0
        };
        if base > 0.0 {
            base * self.irf_reduction(pos[2], r2, p)
        } else {
            0.0
        }
    }

    /// With `expected` visibility, the open-loop predicted spread of target `j`
    /// at step `k`: `(σ_x, σ_y, P_xy)`.
    #[inline]
    pub fn spread(&self, k: usize, j: usize) -> [f64; 3] {
        self.spreads[(k - 1) * self.n_targets + j]
    }

    /// The weight γ of the planning agent's own pseudo-update of target `j` at
    /// step `k` from `pos`: 1 or 0 (mean in the footprint or not) with `mean`
    /// visibility, `p(z)·mass` with `expected`.
    #[inline]
    pub fn gamma(&self, k: usize, j: usize, pos: [f64; 3]) -> f64 {
        if self.expected {
            expected_detection(
                &self.problem.sensor,
                pos,
                self.predicted_mean(k, j),
                self.spread(k, j),
            )
        } else if self.observes(k, j, pos) {
            1.0
        } else {
            0.0
        }
    }

    /// The tie-break of plans with equal J: horizontal distance from the
    /// position at step K to the cluster's predicted centroid at K (0 without targets).
    #[inline]
    pub fn pursuit(&self, pos_at_horizon: [f64; 3]) -> f64 {
        match self.pursuit_point {
            Some(c) => (pos_at_horizon[0] - c[0]).hypot(pos_at_horizon[1] - c[1]),
            None => 0.0,
        }
    }

    /// The point [`Evaluator::pursuit`] measures from (`None` without targets).
    #[inline]
    pub fn pursuit_point(&self) -> Option<[f64; 2]> {
        self.pursuit_point
    }

    /// Whether plan `(j_a, pursuit_a)` is strictly preferred to `(j_b, pursuit_b)`.
    #[inline]
    pub fn better(j_a: f64, pursuit_a: f64, j_b: f64, pursuit_b: f64) -> bool {
        j_a < j_b || (j_a == j_b && pursuit_a < pursuit_b)
    }

    /// Whether the agent at `pos` (step `k`) observes target `j`.
    #[inline]
    pub fn observes(&self, k: usize, j: usize, pos: [f64; 3]) -> bool {
        self.problem.sensor.in_view(pos, self.predicted_mean(k, j))
    }

    /// Checks the constraints on a position at step `k` (1-based): altitude,
    /// world box and separation from every other agent's planned position.
    #[inline]
    pub fn check_position(&self, k: usize, pos: [f64; 3]) -> Result<(), LimitViolation> {
        let u = &self.problem.uav;
        if !(pos[0].is_finite() && pos[1].is_finite() && pos[2].is_finite()) {
            return Err(LimitViolation::NotFinite);
        }
        if pos[2] < u.min_altitude - LIMIT_TOL {
            return Err(LimitViolation::AltitudeFloor);
        }
        if pos[2] > u.max_altitude + LIMIT_TOL {
            return Err(LimitViolation::AltitudeCeiling);
        }
        if pos[0].abs() > u.world_half_width || pos[1].abs() > u.world_half_width {
            return Err(LimitViolation::WorldBox);
        }
        let d2 = self.problem.collision_distance * self.problem.collision_distance;
        for o in &self.problem.others {
            let q = o.positions[k - 1];
            let dd = (pos[0] - q[0]).powi(2) + (pos[1] - q[1]).powi(2) + (pos[2] - q[2]).powi(2);
            if dd < d2 - LIMIT_TOL {
                return Err(LimitViolation::Collision);
            }
        }
        Ok(())
    }

    /// Applies control `u` (index `k`, 0-based) to the state at step `k` and checks
    /// the control and the resulting state at step `k + 1`.
    ///
    /// # Errors
    /// The first limit the control or the new state breaks.
    #[inline]
    pub fn advance(&self, k: usize, x: &UavState, u: &Control) -> Result<UavState, LimitViolation> {
        let uav = &self.problem.uav;
        uav.check_control(u)?;
        let next = uav.step(x, u);
        uav.check_state(&next)?;
        self.check_position(k + 1, [next[0], next[1], next[2]])?;
        Ok(next)
    }

    /// Propagates every target's covariance from step `k − 1` to step `k` with the
    /// planning agent at `pos`; writes the posteriors to `next` and returns
    /// `Σ_j tr(P_k)`.
    #[inline]
    pub fn step_covs(
        &self,
        k: usize,
        pos: [f64; 3],
        prev: &[Matrix4<f64>],
        next: &mut [Matrix4<f64>],
    ) -> f64 {
        let kf = &self.problem.kalman;
        let own_r2 = self.problem.r2(pos[2]);
        let mut total = 0.0;
        for j in 0..self.n_targets {
            let p = self.own_update(
                k,
                j,
                pos,
                own_r2,
                self.apply_other_updates(k, j, kf.predict_cov(&prev[j])),
            );
            total += p.trace();
            next[j] = p;
        }
        total
    }

    /// [`Evaluator::own_update`] with the `irf` objective (out of line, as
    /// [`Evaluator::apply_other_updates_irf`]).
    #[inline(never)]
    fn own_update_irf(
        &self,
        k: usize,
        j: usize,
        pos: [f64; 3],
        own_r2: f64,
        p: Matrix4<f64>,
    ) -> Matrix4<f64> {
        let w = self.irf_weight(k, j, pos, own_r2, &p);
        if w > 0.0 {
            let kf = &self.problem.kalman;
            return apply_gain(&p, &kf.gain_term(&p, own_r2), w);
        }
        p
    }

    /// The planning agent's own pseudo-update of target `j` at step `k` from
    /// `pos` (expected or mean visibility), applied to the prediction `p`.
    #[inline(always)]
    fn own_update(
        &self,
        k: usize,
        j: usize,
        pos: [f64; 3],
        own_r2: f64,
        p: Matrix4<f64>,
    ) -> Matrix4<f64> {
        if self.irf.is_some() {
            return self.own_update_irf(k, j, pos, own_r2, p);
        }
        let kf = &self.problem.kalman;
        if self.expected {
            let g = self.gamma(k, j, pos);
            if g > 0.0 {
                return kf.update_cov_weighted(&p, own_r2, g);
            }
        } else if self.observes(k, j, pos) {
            return kf.update_cov(&p, own_r2);
        }
        p
    }

    /// The first half of [`Evaluator::step_covs`]: every target's prediction
    /// `P⁻_k` from the posteriors `prev` at step `k − 1`, with the other agents'
    /// pseudo-updates, written to `pminus`. It does not depend on the planning
    /// agent's position at `k`, so a tree search computes it once for all the
    /// children of a node (which share `prev`).
    #[inline]
    pub fn predict_step(&self, k: usize, prev: &[Matrix4<f64>], pminus: &mut [Matrix4<f64>]) {
        let kf = &self.problem.kalman;
        for j in 0..self.n_targets {
            pminus[j] = self.apply_other_updates(k, j, kf.predict_cov(&prev[j]));
        }
    }

    /// The second half of [`Evaluator::step_covs`]: the planning agent's own
    /// pseudo-updates from `pos` applied to the predictions `pminus` of
    /// [`Evaluator::predict_step`]; writes the posteriors to `next` and returns
    /// `Σ_j tr(P_k)`. Together the two halves run `step_covs`'s operations in
    /// its order, so the result is bit-identical.
    #[inline]
    pub fn update_step(
        &self,
        k: usize,
        pos: [f64; 3],
        pminus: &[Matrix4<f64>],
        next: &mut [Matrix4<f64>],
    ) -> f64 {
        let own_r2 = self.problem.r2(pos[2]);
        let mut total = 0.0;
        for j in 0..self.n_targets {
            let p = self.own_update(k, j, pos, own_r2, pminus[j]);
            total += p.trace();
            next[j] = p;
        }
        total
    }

    /// The true objective and feasibility of `controls` (length K).
    pub fn evaluate(&self, controls: &[Control]) -> Evaluation {
        let k_max = self.horizon;
        let mut states = Vec::with_capacity(k_max + 1);
        states.push(self.problem.state);
        let mut violation = None;
        if controls.len() != k_max {
            violation = Some(Violation {
                step: controls.len().min(k_max),
                kind: LimitViolation::PlanLength,
            });
        }
        let mut x = self.problem.state;
        let mut prev = self.prior_covs.clone();
        let mut next = prev.clone();
        let mut objective = 0.0;
        let mut observations = 0;
        for k in 0..k_max {
            let u = controls.get(k).copied().unwrap_or([0.0; 3]);
            let stepped = match self.advance(k, &x, &u) {
                Ok(s) => s,
                Err(kind) => {
                    violation.get_or_insert(Violation { step: k + 1, kind });
                    self.problem.uav.step(&x, &u)
                }
            };
            x = stepped;
            states.push(x);
            let pos = [x[0], x[1], x[2]];
            observations += (0..self.n_targets)
                .filter(|&j| self.observes(k + 1, j, pos))
                .count();
            objective += self.step_covs(k + 1, pos, &prev, &mut next);
            std::mem::swap(&mut prev, &mut next);
        }
        if !objective.is_finite() {
            violation.get_or_insert(Violation {
                step: k_max,
                kind: LimitViolation::NotFinite,
            });
        }
        let last = states[states.len() - 1];
        Evaluation {
            pursuit: self.pursuit([last[0], last[1], last[2]]),
            objective,
            feasible: violation.is_none(),
            violation,
            states,
            observations,
        }
    }
}

/// Expected detection `γ = p(z)·mass`: the probability that a camera at `camera`
/// detects a target whose position is `N(mean, spread)` (`spread = (σ_x, σ_y,
/// P_xy)`): the detection probability at the altitude times the mass of the
/// Gaussian inside the footprint, a product of two interval masses when the
/// position block is diagonal (always, with this project's filters) and a
/// bivariate-normal rectangle probability otherwise.
#[inline]
pub fn expected_detection(
    sensor: &Sensor,
    camera: [f64; 3],
    mean: [f64; 2],
    spread: [f64; 3],
) -> f64 {
    let mass = footprint_mass(sensor, camera, mean, spread);
    if mass == 0.0 {
        return 0.0;
    }
    sensor.p_detect(camera[2]) * mass
}

/// The mass of `N(mean, spread)` inside the footprint of a camera at
/// `camera`: the factor of [`expected_detection`] beside `p(z)`.
#[inline]
pub fn footprint_mass(sensor: &Sensor, camera: [f64; 3], mean: [f64; 2], spread: [f64; 3]) -> f64 {
    let (lx, ly) = sensor.half_extent(camera[2]);
    let (dx, dy) = (mean[0] - camera[0], mean[1] - camera[1]);
    let [sx, sy, sxy] = spread;
    if sxy == 0.0 {
        let mx = interval_mass(dx, lx, sx);
        if mx == 0.0 {
            // Far along x: no need for the y mass (`0·m_y` is 0).
            return 0.0;
        }
        mx * interval_mass(dy, ly, sy)
    } else {
        rect_mass(dx, dy, lx, ly, sx, sy, sxy)
    }
}

/// Relative agreement of two objectives, `|a − b| ≤ tol·max(|a|, |b|, 1e-300)`.
pub fn objectives_agree(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(1e-300)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::scenario::{CameraConfig, DetectionConfig, UavConfig};

    /// A small hand-made problem: one agent at 30 m above target 0.
    pub fn sample_problem() -> Problem {
        Problem {
            agent: 0,
            step: 0,
            horizon: 3,
            uav: UavModel::new(&UavConfig::default(), 1.0),
            sensor: Sensor::new(&CameraConfig::default(), &DetectionConfig::default()),
            kalman: KalmanModel::new(1.0, 1.0),
            noise_scale: 1.0,
            collision_distance: 2.5,
            state: [0.0, 0.0, 30.0, 0.0, 0.0, 0.0],
            targets: vec![
                TargetPrior {
                    target: 0,
                    drift: None,
                    mean: [1.0, 1.0, 0.2, 0.0],
                    cov: identity4(),
                },
                TargetPrior {
                    target: 1,
                    drift: None,
                    mean: [20.0, 0.0, 0.0, 0.0],
                    cov: identity4(),
                },
            ],
            others: vec![],
            warm_start: None,
            visibility: Visibility::Mean,
            objective: Objective::Known,
            clutter_density: 0.0,
            gate_probability: DEFAULT_GATE_PROBABILITY,
        }
    }

    pub fn identity4() -> [[f64; 4]; 4] {
        let mut m = [[0.0; 4]; 4];
        for (i, row) in m.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        m
    }

    #[test]
    fn hovering_over_a_target_observes_it_every_step() {
        let p = sample_problem();
        let ev = p.evaluator().unwrap();
        let e = ev.evaluate(&[[0.0; 3]; 3]);
        assert!(e.feasible);
        assert_eq!(e.observations, 3);
        // By hand: target 1 is never seen, so its traces are those of pure prediction
        // from P0 = I: tr = 4 + k(2 + ...) — compare with the filter directly.
        let kf = p.kalman;
        let mut p0 = Matrix4::identity();
        let mut p1 = Matrix4::identity();
        let mut j = 0.0;
        for _ in 0..3 {
            p0 = kf.update_cov(&kf.predict_cov(&p0), p.r2(30.0));
            p1 = kf.predict_cov(&p1);
            j += p0.trace() + p1.trace();
        }
        assert!((e.objective - j).abs() < 1e-12);
    }

    #[test]
    fn split_step_is_step_covs_bit_for_bit() {
        // Another agent over target 0 (its pseudo-updates in the prediction)
        // and the planning agent at several positions, both visibilities.
        for visibility in [Visibility::Mean, Visibility::Expected] {
            let mut p = sample_problem();
            p.visibility = visibility;
            p.others.push(OtherPlan {
                agent: 1,
                positions: vec![[1.0, 1.0, 40.0]; 3],
            });
            let ev = p.evaluator().unwrap();
            let prev: Vec<Matrix4<f64>> = ev.prior_covs().to_vec();
            for pos in [[0.0, 0.0, 30.0], [20.0, 0.0, 12.0], [60.0, 60.0, 30.0]] {
                let mut whole = prev.clone();
                let mut pminus = prev.clone();
                let mut split = prev.clone();
                let j_whole = ev.step_covs(1, pos, &prev, &mut whole);
                ev.predict_step(1, &prev, &mut pminus);
                let j_split = ev.update_step(1, pos, &pminus, &mut split);
                assert_eq!(
                    j_whole.to_bits(),
                    j_split.to_bits(),
                    "{visibility:?} {pos:?}"
                );
                for (a, b) in whole.iter().zip(&split) {
                    assert!(a
                        .iter()
                        .zip(b.iter())
                        .all(|(x, y)| x.to_bits() == y.to_bits()));
                }
            }
        }
    }

    #[test]
    fn violations_are_reported_with_their_step() {
        let mut p = sample_problem();
        p.state[5] = -6.0; // falling at 6 m/s from 30 m
        let ev = p.evaluator().unwrap();
        let e = ev.evaluate(&[[0.0; 3]; 3]);
        assert!(!e.feasible);
        assert_eq!(e.violation.unwrap().kind, LimitViolation::AltitudeFloor);
        p.state[5] = 0.0;
        p.others.push(OtherPlan {
            agent: 1,
            positions: vec![[0.0, 0.0, 31.0]; 3],
        });
        let ev = p.evaluator().unwrap();
        assert_eq!(
            ev.evaluate(&[[0.0; 3]; 3]).violation.unwrap().kind,
            LimitViolation::Collision
        );
    }
}
