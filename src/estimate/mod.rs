//! Target state estimation: one Kalman filter per castaway (paper eq. 6, 9) and
//! fusion across agents by covariance intersection (paper eq. 7) or a
//! centralized sequential update (MODEL.md §5).
//!
//! The scenario's `[estimator]` table ([`EstimatorConfig`]) is defined here,
//! with the filter that reads it; `crate::scenario` re-exports it.

pub mod assign;
pub mod association;
pub mod fusion;
pub mod irf;
pub mod kalman;
pub mod motion;
pub mod recovery;

use serde::{Deserialize, Serialize};

/// How the agents' estimates are combined (`estimator.fusion`, MODEL.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FusionMode {
    /// Covariance intersection of every agent's estimate (the paper).
    Ci,
    /// Sequential Kalman update with every agent's measurements.
    Centralized,
}

/// The filter's motion model (`estimator.motion`; see [`crate::estimate::kalman`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotionModel {
    /// Constant velocity with white acceleration `σ_a` (the paper).
    #[default]
    Cv,
    /// Position random walk with diffusion `rw_std`.
    RandomWalk,
    /// Integrated Ornstein–Uhlenbeck velocity (`velocity_tau`, `velocity_std`).
    Damped,
    /// The forecast's drift at the estimate plus a residual model
    /// (`estimator.residual`) whose noise follows from the forecast's stated
    /// error ([`crate::estimate::motion`]).
    DriftAware,
}

impl MotionModel {
    pub fn name(self) -> &'static str {
        match self {
            MotionModel::Cv => "cv",
            MotionModel::RandomWalk => "random-walk",
            MotionModel::Damped => "damped",
            MotionModel::DriftAware => "drift-aware",
        }
    }
}

/// The residual model of `drift-aware` prediction (`estimator.residual`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Residual {
    /// The position diffuses around the forecast drift.
    #[default]
    RandomWalk,
    /// A damped velocity state learns the drift the forecast does not model.
    Damped,
}

impl Residual {
    pub fn is_default(&self) -> bool {
        *self == Residual::RandomWalk
    }
    pub fn name(self) -> &'static str {
        match self {
            Residual::RandomWalk => "random-walk",
            Residual::Damped => "damped",
        }
    }
}

/// Per-target Kalman filter and fusion (MODEL.md §5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorConfig {
    /// Motion model of the filter and of the MPC's prediction.
    pub motion: MotionModel,
    /// White-acceleration standard deviation σ_a (m/s²) in Q (`cv`).
    pub accel_std: f64,
    /// Position diffusion of the `random-walk` model (m/√s): Q = rw_std²·δt per axis.
    pub rw_std: f64,
    /// Velocity time constant τ of the `damped` model (s).
    pub velocity_tau: f64,
    /// Stationary velocity standard deviation σ_v of the `damped` model (m/s).
    pub velocity_std: f64,
    /// Standard deviation of the initial cue's position error per axis (m), stream `cue`.
    pub cue_std: f64,
    /// Diagonal of the initial covariance P0 (x, y, vx, vy).
    pub initial_cov: [f64; 4],
    pub fusion: FusionMode,
    /// Use the negative information of a missed detection (moment-matched,
    /// [`crate::estimate::kalman::missed_detection`]); the paper does not.
    pub negative_information: bool,
    /// The residual model of `drift-aware` (written only when not the default).
    #[serde(skip_serializing_if = "Residual::is_default")]
    pub residual: Residual,
    /// How a drone's tracker assigns anonymous detections to its tracks
    /// (`detection.identity = "unknown"` only; written only when not the default).
    #[serde(skip_serializing_if = "Association::is_default")]
    pub association: Association,
    /// Probability P_G that the gate holds the target's own detection: the
    /// chi-square gate of 2 degrees of freedom, `d² ≤ −2 ln(1 − P_G)`
    /// (written only when not the default).
    #[serde(skip_serializing_if = "is_default_gate")]
    pub gate_probability: f64,
    /// JPDA's cap on the joint hypotheses of one cluster of gated tracks; a
    /// larger cluster falls back to PDA per track and is counted (written
    /// only when not the default).
    #[serde(skip_serializing_if = "is_default_hypotheses")]
    pub max_hypotheses: i64,
}

/// Default `estimator.gate_probability`.
pub const DEFAULT_GATE_PROBABILITY: f64 = 0.99;
/// Default `estimator.max_hypotheses`.
pub const DEFAULT_MAX_HYPOTHESES: i64 = 10_000;
/// Largest `estimator.max_hypotheses`.
pub const MAX_HYPOTHESES_LIMIT: i64 = 10_000_000;

fn is_default_gate(p: &f64) -> bool {
    *p == DEFAULT_GATE_PROBABILITY
}

fn is_default_hypotheses(n: &i64) -> bool {
    *n == DEFAULT_MAX_HYPOTHESES
}

/// Data association of anonymous detections (`estimator.association`;
/// [`crate::estimate::association`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Association {
    /// Nearest neighbour: each track, in index order, takes the gated
    /// detection of least Mahalanobis distance not yet taken.
    Nn,
    /// Global nearest neighbour: the assignment of detections to tracks of
    /// least total cost (an exact optimal assignment), a missed detection
    /// allowed at the gate's cost.
    Gnn,
    /// Probabilistic data association: each track alone, a mixture over its
    /// gated detections and "none is mine".
    Pda,
    /// Joint probabilistic data association: the joint hypotheses of each
    /// cluster of tracks that share gated detections, enumerated exactly.
    #[default]
    Jpda,
}

impl Association {
    pub fn is_default(&self) -> bool {
        *self == Association::Jpda
    }
    pub fn name(self) -> &'static str {
        match self {
            Association::Nn => "nn",
            Association::Gnn => "gnn",
            Association::Pda => "pda",
            Association::Jpda => "jpda",
        }
    }
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            motion: MotionModel::Cv,
            accel_std: 1.0,
            rw_std: 0.7,
            velocity_tau: 0.5,
            velocity_std: 0.7,
            cue_std: 1.0,
            initial_cov: [1.0; 4],
            fusion: FusionMode::Ci,
            negative_information: false,
            residual: Residual::RandomWalk,
            association: Association::Jpda,
            gate_probability: DEFAULT_GATE_PROBABILITY,
            max_hypotheses: DEFAULT_MAX_HYPOTHESES,
        }
    }
}
