//! Mission metrics (MODEL.md §9) and the per-solve record.
//!
//! - average covariance: mean over steps `1..=T` and targets of the fused
//!   `tr(P)` (4×4) and of the 2×2 position block;
//! - RMSE of the fused position, 2-D `sqrt(mean(e_x² + e_y²))`, overall, per
//!   axis and per target, over steps `1..=T`;
//! - mean position NEES (ideal 2);
//! - minimum inter-agent separation per step (steps `0..=T`) and overall;
//! - detections per target and the share of steps each target was seen;
//! - per solve: wall time, nodes, true objective, status, fallback;
//! - the Riccati floor (steady-state `tr(P)` observed every step at the
//!   altitude floor) and `avg covariance / floor`.

use std::collections::BTreeMap;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::estimate::kalman::Estimate;
use crate::model::uav::UavState;
use crate::problem::Problem;

/// One solve: a row of `solves.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveRecord {
    pub step: usize,
    pub agent: usize,
    pub solver: String,
    /// Backend status as verified: `optimal`, `heuristic`, `time_limit`,
    /// `infeasible`, `failed`, or `<claim>_infeasible` when the evaluator
    /// rejected a plan (`claimed_optimal_infeasible` for a wrong optimality claim).
    pub status: String,
    pub wall_us: f64,
    pub nodes: u64,
    pub evaluations: u64,
    /// True objective J of the backend's plan (by the evaluator).
    pub objective: Option<f64>,
    /// The backend's proven lower bound, if any.
    pub bound: Option<f64>,
    /// The backend's internal objective, if not J.
    pub surrogate: Option<f64>,
    /// Whether the evaluator accepted the backend's plan.
    pub feasible: bool,
    /// `none`, `shifted`, `brake` or `brake_infeasible`.
    pub fallback: String,
    /// True objective of the applied fallback plan.
    pub applied_objective: Option<f64>,
    pub violation: Option<String>,
    pub error: Option<String>,
    pub targets: usize,
}

impl SolveRecord {
    pub fn new(problem: &Problem, solver: &str, wall: Duration) -> SolveRecord {
        SolveRecord {
            step: problem.step,
            agent: problem.agent,
            solver: solver.to_string(),
            status: String::new(),
            wall_us: wall.as_secs_f64() * 1e6,
            nodes: 0,
            evaluations: 0,
            objective: None,
            bound: None,
            surrogate: None,
            feasible: false,
            fallback: "none".into(),
            applied_objective: None,
            violation: None,
            error: None,
            targets: problem.targets.len(),
        }
    }

    pub fn failed(problem: &Problem, solver: &str, error: &str) -> SolveRecord {
        let mut r = SolveRecord::new(problem, solver, Duration::ZERO);
        r.status = "failed".into();
        r.error = Some(error.to_string());
        r.fallback = "brake".into();
        r
    }
}

/// min / median / p95 / p99 / max of a sample.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Distribution {
    pub count: usize,
    pub min: f64,
    pub median: f64,
    pub p95: f64,
    pub p99: f64,
    pub max: f64,
    pub mean: f64,
}

/// The `q`-quantile (0 ≤ q ≤ 1) of sorted data, by linear interpolation.
pub fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let w = pos - lo as f64;
    sorted[lo] * (1.0 - w) + sorted[hi] * w
}

impl Distribution {
    pub fn of(values: &[f64]) -> Distribution {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Distribution::default();
        }
        v.sort_by(f64::total_cmp);
        Distribution {
            count: v.len(),
            min: v[0],
            median: quantile_sorted(&v, 0.5),
            p95: quantile_sorted(&v, 0.95),
            p99: quantile_sorted(&v, 0.99),
            max: v[v.len() - 1],
            mean: v.iter().sum::<f64>() / v.len() as f64,
        }
    }
}

/// The metrics of one mission (`summary.json`, one row of `runs.csv`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MissionMetrics {
    pub steps: usize,
    pub targets: usize,
    /// Mean fused tr(P) (4×4) over steps 1..=T and targets.
    pub avg_trace: f64,
    /// Mean trace of the 2×2 position block.
    pub avg_trace_pos: f64,
    pub rmse: f64,
    pub rmse_x: f64,
    pub rmse_y: f64,
    pub rmse_per_target: Vec<f64>,
    /// Mean position NEES (ideal 2).
    pub nees_pos: f64,
    /// Smallest inter-agent distance over the mission (none for one agent).
    pub min_separation: Option<f64>,
    /// Smallest inter-agent distance at each step 0..=T.
    pub separation_per_step: Vec<f64>,
    pub detections_per_target: Vec<usize>,
    pub seen_fraction_per_target: Vec<f64>,
    pub detections: usize,
    /// Solve wall times (µs).
    pub solve_time_us: Distribution,
    pub solves: usize,
    pub fallbacks: usize,
    /// Solves whose wall time exceeded the control period dt.
    pub deadline_misses: usize,
    pub status_counts: BTreeMap<String, usize>,
    pub riccati_floor: f64,
    /// avg_trace / riccati_floor.
    pub floor_ratio: f64,
}

/// Accumulates [`MissionMetrics`] step by step.
pub struct MetricsAccumulator {
    n_targets: usize,
    floor: f64,
    dt_us: f64,
    steps: usize,
    trace_sum: f64,
    trace_pos_sum: f64,
    err_x: f64,
    err_y: f64,
    err_target: Vec<f64>,
    nees_sum: f64,
    nees_count: usize,
    separations: Vec<f64>,
    detections: Vec<usize>,
    seen_steps: Vec<usize>,
    wall: Vec<f64>,
    fallbacks: usize,
    deadline_misses: usize,
    status_counts: BTreeMap<String, usize>,
}

impl MetricsAccumulator {
    pub fn new(n_targets: usize, riccati_floor: f64, dt: f64) -> MetricsAccumulator {
        MetricsAccumulator {
            n_targets,
            floor: riccati_floor,
            dt_us: dt * 1e6,
            steps: 0,
            trace_sum: 0.0,
            trace_pos_sum: 0.0,
            err_x: 0.0,
            err_y: 0.0,
            err_target: vec![0.0; n_targets],
            nees_sum: 0.0,
            nees_count: 0,
            separations: Vec::new(),
            detections: vec![0; n_targets],
            seen_steps: vec![0; n_targets],
            wall: Vec::new(),
            fallbacks: 0,
            deadline_misses: 0,
            status_counts: BTreeMap::new(),
        }
    }

    pub fn record_separation(&mut self, states: &[UavState]) {
        let mut min = f64::INFINITY;
        for i in 0..states.len() {
            for j in 0..i {
                let d = ((states[i][0] - states[j][0]).powi(2)
                    + (states[i][1] - states[j][1]).powi(2)
                    + (states[i][2] - states[j][2]).powi(2))
                .sqrt();
                min = min.min(d);
            }
        }
        if min.is_finite() {
            self.separations.push(min);
        }
    }

    pub fn record_solve(&mut self, r: &SolveRecord) {
        self.wall.push(r.wall_us);
        if r.fallback != "none" {
            self.fallbacks += 1;
        }
        if r.wall_us > self.dt_us {
            self.deadline_misses += 1;
        }
        *self.status_counts.entry(r.status.clone()).or_insert(0) += 1;
    }

    pub fn record_estimates(
        &mut self,
        fused: &[Estimate],
        truth: &[[f64; 3]],
        detections: &[usize],
    ) {
        self.steps += 1;
        for (j, e) in fused.iter().enumerate() {
            self.trace_sum += e.cov.trace();
            self.trace_pos_sum += e.cov[(0, 0)] + e.cov[(1, 1)];
            let ex = e.mean[0] - truth[j][0];
            let ey = e.mean[1] - truth[j][1];
            self.err_x += ex * ex;
            self.err_y += ey * ey;
            self.err_target[j] += ex * ex + ey * ey;
            let nees = crate::sim::position_nees(e, [truth[j][0], truth[j][1]]);
            if nees.is_finite() {
                self.nees_sum += nees;
                self.nees_count += 1;
            }
            self.detections[j] += detections[j];
            if detections[j] > 0 {
                self.seen_steps[j] += 1;
            }
        }
    }

    pub fn finish(self) -> MissionMetrics {
        let n = (self.steps * self.n_targets).max(1) as f64;
        let steps = self.steps.max(1) as f64;
        let avg_trace = self.trace_sum / n;
        MissionMetrics {
            steps: self.steps,
            targets: self.n_targets,
            avg_trace,
            avg_trace_pos: self.trace_pos_sum / n,
            rmse: ((self.err_x + self.err_y) / n).sqrt(),
            rmse_x: (self.err_x / n).sqrt(),
            rmse_y: (self.err_y / n).sqrt(),
            rmse_per_target: self.err_target.iter().map(|e| (e / steps).sqrt()).collect(),
            nees_pos: if self.nees_count > 0 {
                self.nees_sum / self.nees_count as f64
            } else {
                f64::NAN
            },
            min_separation: self.separations.iter().copied().reduce(f64::min),
            separation_per_step: self.separations,
            detections: self.detections.iter().sum(),
            seen_fraction_per_target: self.seen_steps.iter().map(|&s| s as f64 / steps).collect(),
            detections_per_target: self.detections,
            solve_time_us: Distribution::of(&self.wall),
            solves: self.wall.len(),
            fallbacks: self.fallbacks,
            deadline_misses: self.deadline_misses,
            status_counts: self.status_counts,
            riccati_floor: self.floor,
            floor_ratio: avg_trace / self.floor,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate() {
        let d = Distribution::of(&[4.0, 1.0, 3.0, 2.0, 5.0]);
        assert_eq!(d.min, 1.0);
        assert_eq!(d.median, 3.0);
        assert_eq!(d.max, 5.0);
        assert!((d.p95 - 4.8).abs() < 1e-12);
    }
}
