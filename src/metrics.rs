//! Mission metrics (MODEL.md §9) and the per-solve record.
//!
//! - average covariance: mean over steps `1..=T` and targets of the fused
//!   `tr(P)` (4×4) and of the 2×2 position block, and the medians over the
//!   same target-steps;
//! - RMSE of the fused position, 2-D `sqrt(mean(e_x² + e_y²))`, overall, per
//!   axis and per target, over steps `1..=T`, and the median position error;
//! - track loss: a target-step is lost when the fused `tr(P_xy)` exceeds
//!   [`LOST_TRACE_XY_M2`] or the position error exceeds [`LOST_ERROR_M`]; the
//!   targets lost at the final step, the share of target-steps lost and the
//!   reacquisitions (lost → not lost);
//! - GOSPA ([`crate::gospa`], c = [`GOSPA_C_M`], p = [`GOSPA_P`], α = 2)
//!   between the fused position estimates and the true positions, per step,
//!   with its mean and median over steps `1..=T`;
//! - mean position NEES (ideal 2);
//! - minimum inter-agent separation per step (steps `0..=T`) and overall;
//! - detections per target and the share of steps each target was seen;
//! - per solve: wall time, thread CPU time, nodes, true objective, status, fallback;
//! - the Riccati floor (steady-state `tr(P)` observed every step at the
//!   altitude floor) and `avg covariance / floor`.

use nalgebra::Matrix2;
use serde::{Deserialize, Serialize};

use crate::estimate::association::AssociationStats;
use crate::estimate::kalman::Estimate;
use crate::gospa;
use crate::model::uav::UavState;
use crate::mot::IdentityTracker;
use crate::problem::Problem;
use crate::verdict::{Fallback, StatusCounts, VerifiedSolve, VerifiedStatus};

/// One solve: a row of `solves.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveRecord {
    pub step: usize,
    pub agent: usize,
    pub solver: String,
    /// The verified status ([`crate::verdict`]).
    pub status: VerifiedStatus,
    pub wall_us: f64,
    /// Thread CPU time of the same span ([`crate::clock`]); empty where the
    /// platform has no thread clock.
    pub cpu_us: Option<f64>,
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
    /// What flew instead of the backend's plan, if anything.
    pub fallback: Fallback,
    /// True objective of the applied fallback plan.
    pub applied_objective: Option<f64>,
    /// The first limit the backend's plan breaks, `Kind@step`.
    pub violation: Option<String>,
    pub error: Option<String>,
    pub targets: usize,
    /// External planners: the child process's CPU time over the solve (µs;
    /// `SolveStats::child_cpu_us`), which `cpu_us` (this thread's) leaves out.
    pub child_cpu_us: Option<f64>,
    /// External planners: the protocol's estimated share of `wall_us` (µs;
    /// `SolveStats::pipe_us`).
    pub pipe_us: Option<f64>,
}

impl SolveRecord {
    /// The record of one verified solve of `problem` (no fallback yet).
    pub fn of_solve(problem: &Problem, solver: &str, solve: &VerifiedSolve) -> SolveRecord {
        let stats = solve.stats();
        let rejected = solve.evaluation.as_ref().and_then(|e| e.violation);
        SolveRecord {
            step: problem.step,
            agent: problem.agent,
            solver: solver.to_string(),
            status: solve.status,
            wall_us: solve.wall.as_secs_f64() * 1e6,
            cpu_us: solve.cpu.map(|c| c.as_secs_f64() * 1e6),
            nodes: stats.nodes,
            evaluations: stats.evaluations,
            objective: solve.objective(),
            bound: stats.bound,
            surrogate: stats.surrogate_objective,
            feasible: solve.feasible(),
            fallback: Fallback::None,
            applied_objective: None,
            violation: rejected.map(|v| v.describe()),
            // A rejected plan is described by its violation; the error is
            // why the backend gave none, or its note on the plan it gave.
            error: if solve.plan.is_none() {
                solve.error.clone()
            } else {
                stats.note.clone()
            },
            targets: problem.targets.len(),
            child_cpu_us: stats.child_cpu_us,
            pipe_us: stats.pipe_us,
        }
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
    /// Whether the sample was empty.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }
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

/// A target-step is lost when the fused position-block trace
/// `P[0,0] + P[1,1]` exceeds this (m²): a 1-σ ellipse of about 7 m per axis,
/// wider than a camera footprint at low altitude.
pub const LOST_TRACE_XY_M2: f64 = 100.0;

/// A target-step is lost when the fused position error `‖x̂ − x‖` exceeds
/// this (m), whatever the filter believes.
pub const LOST_ERROR_M: f64 = 10.0;

/// GOSPA cut-off c (m): an estimate farther than this from every truth is a
/// false target and the truth a missed one. Equal to [`LOST_ERROR_M`].
pub const GOSPA_C_M: f64 = 10.0;

/// GOSPA order p.
pub const GOSPA_P: f64 = 2.0;

/// Whether a fused estimate with position-block trace `trace_xy` (m²) and
/// position error `error` (m) is lost; NaN in either counts as lost.
pub fn is_lost(trace_xy: f64, error: f64) -> bool {
    is_lost_with(trace_xy, || error)
}

/// [`is_lost`] with the error computed only when the trace does not
/// already decide (a root per castaway and step saved in crowds).
pub fn is_lost_with(trace_xy: f64, error: impl FnOnce() -> f64) -> bool {
    !(trace_xy <= LOST_TRACE_XY_M2 && error() <= LOST_ERROR_M)
}

/// Median of the non-NaN values (`NaN` when none): the mean of the two middle
/// values for an even count, as [`quantile_sorted`] at 0.5. Reorders `values`.
pub fn median_in_place(values: &mut Vec<f64>) -> f64 {
    values.retain(|v| !v.is_nan());
    let n = values.len();
    if n == 0 {
        return f64::NAN;
    }
    let (lower, &mut mid, _) = values.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        mid
    } else {
        let below = lower.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (below + mid)
    }
}

/// The metrics of one mission (`summary.json`, one row of `runs.csv`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MissionMetrics {
    pub steps: usize,
    pub targets: usize,
    /// Mean fused tr(P) (4×4) over steps 1..=T and targets.
    pub avg_trace: f64,
    /// Median fused tr(P) (4×4) over the same target-steps.
    pub median_trace: f64,
    /// Mean trace of the 2×2 position block.
    pub avg_trace_pos: f64,
    /// Median trace of the 2×2 position block.
    pub median_trace_pos: f64,
    pub rmse: f64,
    /// Median fused 2-D position error (m) over the target-steps.
    pub median_error: f64,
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
    /// Solve thread CPU times (µs; [`crate::clock`]): the figure to compare on
    /// a loaded machine. Empty (count 0) where the platform has no thread clock.
    /// An external planner's solve adds its child's CPU time (`child_cpu_us`).
    pub solve_cpu_us: Distribution,
    /// External planners: the protocol's share of each solve's wall time
    /// (µs; [`SolveRecord::pipe_us`]). Absent for a compiled planner.
    #[serde(default, skip_serializing_if = "Distribution::is_empty")]
    pub solve_pipe_us: Distribution,
    pub solves: usize,
    pub fallbacks: usize,
    /// Solves whose wall time exceeded the control period dt.
    pub deadline_misses: usize,
    pub status_counts: StatusCounts,
    pub riccati_floor: f64,
    /// avg_trace / riccati_floor.
    pub floor_ratio: f64,
    /// Targets lost ([`is_lost`]) at the final step.
    pub lost_final: usize,
    /// Their indices, ascending.
    pub lost_final_targets: Vec<usize>,
    /// Share of target-steps (steps 1..=T) lost.
    pub lost_fraction: f64,
    /// Transitions lost → not lost between consecutive steps, summed over targets.
    pub reacquisitions: usize,
    /// Mean over steps 1..=T of the GOSPA distance (m) between the fused
    /// position estimates and the true positions.
    pub gospa: f64,
    /// Median over steps of the same.
    pub gospa_median: f64,
    /// GOSPA (m) at each step 1..=T.
    pub gospa_per_step: Vec<f64>,
    /// Anonymous detections (`detection.identity = "unknown"`): the
    /// association's and the tracks' identity figures (absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub association: Option<AssociationMetrics>,
}

/// The figures of a mission with anonymous detections and clutter.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AssociationMetrics {
    /// Identity switches, fragmentations and false-track steps of the tracks
    /// against the castaways ([`crate::mot`], CLEAR MOT).
    pub identity_switches: u64,
    pub fragmentations: u64,
    pub false_track_steps: u64,
    /// Share of the track updates' detection weight given to a detection of
    /// another castaway or to a false alarm (0 to 1; NaN with no update).
    pub wrong_association_share: f64,
    /// Track updates made (a drone's scan giving a track some detection weight).
    pub track_updates: u64,
    /// False alarms reported by the drones.
    pub false_alarms: u64,
    /// Lost tracks re-initiated on a castaway no track was on
    /// ([`crate::estimate::recovery`]).
    pub track_reinitiations: u64,
    /// Castaways at the final step that no track covers whatever its label
    /// ([`crate::mot::lost_unlabelled`] at [`LOST_ERROR_M`] and
    /// [`LOST_TRACE_XY_M2`]): `lost_final` counts a castaway whose own track
    /// swapped onto another as lost, this does not.
    pub lost_final_unlabelled: u64,
    /// JPDA: clusters enumerated, joint hypotheses, clusters over the cap
    /// that fell back to PDA.
    pub jpda_clusters: u64,
    pub jpda_hypotheses: u64,
    pub jpda_fallbacks: u64,
}

/// Accumulates [`MissionMetrics`] step by step.
pub struct MetricsAccumulator {
    n_targets: usize,
    floor: f64,
    dt_us: f64,
    steps: usize,
    trace_sum: f64,
    trace_pos_sum: f64,
    /// Per target-step tr(P), tr(P_xy) and position error, for the medians.
    traces: Vec<f64>,
    traces_pos: Vec<f64>,
    errors: Vec<f64>,
    /// Whether each target was lost at the last step recorded (none before step 1).
    lost: Vec<bool>,
    lost_steps: usize,
    reacquisitions: usize,
    gospa: Vec<f64>,
    /// Scratch: the step's estimated and true positions, GOSPA's buffers.
    est_xy: Vec<[f64; 2]>,
    true_xy: Vec<[f64; 2]>,
    gospa_workspace: gospa::Workspace,
    err_x: f64,
    err_y: f64,
    err_target: Vec<f64>,
    nees_sum: f64,
    nees_count: usize,
    separations: Vec<f64>,
    detections: Vec<usize>,
    seen_steps: Vec<usize>,
    wall: Vec<f64>,
    cpu: Vec<f64>,
    pipe: Vec<f64>,
    fallbacks: usize,
    deadline_misses: usize,
    status_counts: StatusCounts,
    /// With anonymous detections: CLEAR MOT's matching and the association counters.
    identities: Option<IdentityTracker>,
    association: AssociationStats,
    false_alarms: u64,
    reinitiations: u64,
    /// The position-block traces of the last step (with identity tracking).
    last_traces_pos: Vec<f64>,
}

impl MetricsAccumulator {
    /// Tracks the identities of the tracks ([`crate::mot`]) and reports
    /// [`AssociationMetrics`] (anonymous detections).
    pub fn track_identities(&mut self) {
        self.identities = Some(IdentityTracker::new(self.n_targets));
    }

    /// The castaway each track is on ([`IdentityTracker::owners`]; track `t`
    /// on castaway `t` without identity tracking).
    pub fn track_owners(&self) -> Vec<usize> {
        match &self.identities {
            Some(ids) => ids.owners(),
            None => (0..self.n_targets).collect(),
        }
    }

    /// Adds one step's association counters and false-alarm count.
    pub fn record_association(
        &mut self,
        stats: &AssociationStats,
        false_alarms: usize,
        reinitiations: usize,
    ) {
        self.association.add(stats);
        self.false_alarms += false_alarms as u64;
        self.reinitiations += reinitiations as u64;
    }

    fn association_metrics(&self) -> Option<AssociationMetrics> {
        let ids = self.identities.as_ref()?;
        let a = &self.association;
        Some(AssociationMetrics {
            identity_switches: ids.counts.switches,
            fragmentations: ids.counts.fragmentations,
            false_track_steps: ids.counts.false_track_steps,
            wrong_association_share: if a.update_weight > 0.0 {
                a.wrong_weight / a.update_weight
            } else {
                f64::NAN
            },
            track_updates: a.updates,
            false_alarms: self.false_alarms,
            track_reinitiations: self.reinitiations,
            lost_final_unlabelled: if self.steps > 0 {
                crate::mot::lost_unlabelled(
                    &self.est_xy,
                    &self.last_traces_pos,
                    &self.true_xy,
                    LOST_ERROR_M,
                    LOST_TRACE_XY_M2,
                ) as u64
            } else {
                0
            },
            jpda_clusters: a.clusters,
            jpda_hypotheses: a.hypotheses,
            jpda_fallbacks: a.fallbacks,
        })
    }

    pub fn new(n_targets: usize, riccati_floor: f64, dt: f64) -> MetricsAccumulator {
        MetricsAccumulator {
            n_targets,
            floor: riccati_floor,
            dt_us: dt * 1e6,
            steps: 0,
            trace_sum: 0.0,
            trace_pos_sum: 0.0,
            traces: Vec::new(),
            traces_pos: Vec::new(),
            errors: Vec::new(),
            lost: vec![false; n_targets],
            lost_steps: 0,
            reacquisitions: 0,
            gospa: Vec::new(),
            est_xy: Vec::with_capacity(n_targets),
            true_xy: Vec::with_capacity(n_targets),
            gospa_workspace: gospa::Workspace::default(),
            err_x: 0.0,
            err_y: 0.0,
            err_target: vec![0.0; n_targets],
            nees_sum: 0.0,
            nees_count: 0,
            separations: Vec::new(),
            detections: vec![0; n_targets],
            seen_steps: vec![0; n_targets],
            wall: Vec::new(),
            cpu: Vec::new(),
            pipe: Vec::new(),
            fallbacks: 0,
            deadline_misses: 0,
            status_counts: StatusCounts::default(),
            identities: None,
            association: AssociationStats::default(),
            false_alarms: 0,
            reinitiations: 0,
            last_traces_pos: Vec::new(),
        }
    }

    /// The GOSPA distance of the last step recorded (none before step 1).
    pub fn last_gospa(&self) -> Option<f64> {
        self.gospa.last().copied()
    }

    /// The smallest inter-agent distance of the last step recorded with at
    /// least two drones flying.
    pub fn last_separation(&self) -> Option<f64> {
        self.separations.last().copied()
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
        if let Some(cpu) = r.cpu_us {
            // An external planner works in its own process: its CPU counts too.
            self.cpu.push(cpu + r.child_cpu_us.unwrap_or(0.0));
        }
        if let Some(pipe) = r.pipe_us {
            self.pipe.push(pipe);
        }
        if r.fallback.applied() {
            self.fallbacks += 1;
        }
        if r.wall_us > self.dt_us {
            self.deadline_misses += 1;
        }
        self.status_counts.add(r.status);
    }

    pub fn record_estimates(
        &mut self,
        fused: &[Estimate],
        truth: &[[f64; 3]],
        detections: &[usize],
    ) {
        self.steps += 1;
        self.est_xy.clear();
        self.true_xy.clear();
        for (j, e) in fused.iter().enumerate() {
            let trace = e.cov.trace();
            let trace_pos = e.cov[(0, 0)] + e.cov[(1, 1)];
            self.trace_sum += trace;
            self.trace_pos_sum += trace_pos;
            let ex = e.mean[0] - truth[j][0];
            let ey = e.mean[1] - truth[j][1];
            self.err_x += ex * ex;
            self.err_y += ey * ey;
            self.err_target[j] += ex * ex + ey * ey;
            let error = ex.hypot(ey);
            self.traces.push(trace);
            self.traces_pos.push(trace_pos);
            self.errors.push(error);
            let lost = is_lost(trace_pos, error);
            if lost {
                self.lost_steps += 1;
            } else if self.lost[j] {
                self.reacquisitions += 1;
            }
            self.lost[j] = lost;
            self.est_xy.push([e.mean[0], e.mean[1]]);
            self.true_xy.push([truth[j][0], truth[j][1]]);
            let nees = position_nees(e, [truth[j][0], truth[j][1]]);
            if nees.is_finite() {
                self.nees_sum += nees;
                self.nees_count += 1;
            }
            self.detections[j] += detections[j];
            if detections[j] > 0 {
                self.seen_steps[j] += 1;
            }
        }
        let g = self
            .gospa_workspace
            .gospa(&self.est_xy, &self.true_xy, GOSPA_C_M, GOSPA_P);
        self.gospa.push(g);
        if let Some(ids) = self.identities.as_mut() {
            ids.record(&self.est_xy, &self.true_xy);
            self.last_traces_pos.clear();
            self.last_traces_pos
                .extend(fused.iter().map(|e| e.cov[(0, 0)] + e.cov[(1, 1)]));
        }
    }

    pub fn finish(mut self) -> MissionMetrics {
        let n = (self.steps * self.n_targets).max(1) as f64;
        let steps = self.steps.max(1) as f64;
        let avg_trace = self.trace_sum / n;
        let lost_final_targets: Vec<usize> = if self.steps > 0 {
            (0..self.n_targets).filter(|&j| self.lost[j]).collect()
        } else {
            Vec::new()
        };
        let gospa_mean = if self.gospa.is_empty() {
            f64::NAN
        } else {
            self.gospa.iter().sum::<f64>() / self.gospa.len() as f64
        };
        let gospa_median = median_in_place(&mut self.gospa.clone());
        let association = self.association_metrics();
        MissionMetrics {
            association,
            steps: self.steps,
            targets: self.n_targets,
            avg_trace,
            median_trace: median_in_place(&mut self.traces),
            avg_trace_pos: self.trace_pos_sum / n,
            median_trace_pos: median_in_place(&mut self.traces_pos),
            rmse: ((self.err_x + self.err_y) / n).sqrt(),
            median_error: median_in_place(&mut self.errors),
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
            solve_cpu_us: Distribution::of(&self.cpu),
            solve_pipe_us: Distribution::of(&self.pipe),
            solves: self.wall.len(),
            fallbacks: self.fallbacks,
            deadline_misses: self.deadline_misses,
            status_counts: self.status_counts,
            riccati_floor: self.floor,
            floor_ratio: avg_trace / self.floor,
            lost_final: lost_final_targets.len(),
            lost_final_targets,
            lost_fraction: self.lost_steps as f64 / n,
            reacquisitions: self.reacquisitions,
            gospa: gospa_mean,
            gospa_median,
            gospa_per_step: self.gospa,
        }
    }
}

/// Position-error NEES helper: `eᵀ P⁻¹ e` for the 2×2 position block.
pub fn position_nees(e: &Estimate, truth: [f64; 2]) -> f64 {
    let p = Matrix2::new(e.cov[(0, 0)], e.cov[(0, 1)], e.cov[(1, 0)], e.cov[(1, 1)]);
    let d = nalgebra::Vector2::new(e.mean[0] - truth[0], e.mean[1] - truth[1]);
    match p.try_inverse() {
        Some(inv) => (d.transpose() * inv * d)[(0, 0)],
        None => f64::NAN,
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

    #[test]
    fn median_in_place_is_the_interpolated_median() {
        for v in [
            vec![4.0, 1.0, 3.0, 2.0, 5.0],
            vec![4.0, 1.0, 3.0, 2.0],
            vec![7.0],
            vec![2.0, f64::NAN, 1.0, f64::INFINITY],
            vec![3.0, 3.0, -1.0, 8.0, 0.5, 2.0],
        ] {
            let mut sorted: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
            sorted.sort_by(f64::total_cmp);
            assert_eq!(
                median_in_place(&mut v.clone()),
                quantile_sorted(&sorted, 0.5),
                "{v:?}"
            );
        }
        assert_eq!(median_in_place(&mut vec![4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median_in_place(&mut vec![f64::NAN]).is_nan());
        assert!(median_in_place(&mut Vec::new()).is_nan());
    }

    #[test]
    fn lost_thresholds_are_strict_and_nan_is_lost() {
        assert!(!is_lost(LOST_TRACE_XY_M2, LOST_ERROR_M));
        assert!(is_lost(LOST_TRACE_XY_M2 + 1e-9, 0.0));
        assert!(is_lost(0.0, LOST_ERROR_M + 1e-9));
        assert!(is_lost(f64::NAN, 0.0));
        assert!(is_lost(0.0, f64::NAN));
    }

    /// A fused estimate `offset` from `truth` with covariance `diag(pxx, pxx, 1, 1)`.
    fn estimate(truth: [f64; 3], offset: [f64; 2], pxx: f64) -> Estimate {
        Estimate {
            mean: nalgebra::Vector4::new(truth[0] + offset[0], truth[1] + offset[1], 0.0, 0.0),
            cov: nalgebra::Matrix4::from_diagonal(&nalgebra::Vector4::new(pxx, pxx, 1.0, 1.0)),
        }
    }

    #[test]
    fn track_loss_and_gospa_over_a_hand_made_mission() {
        // Two targets 100 m apart. Target 0: tracked, lost (tr(P_xy) = 120),
        // reacquired (5 m off), tracked, lost again at the end (11 m off).
        // Target 1 sits exactly on both thresholds once each, never lost.
        let truth = [[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]];
        let steps: [[([f64; 2], f64); 2]; 5] = [
            [([1.0, 0.0], 1.0), ([0.0, 0.0], 1.0)],
            [([0.0, 0.0], 60.0), ([0.0, 0.0], 1.0)],
            [([3.0, 4.0], 1.0), ([0.0, 0.0], 50.0)],
            [([0.0, 0.0], 1.0), ([6.0, 8.0], 1.0)],
            [([11.0, 0.0], 1.0), ([0.0, 0.0], 1.0)],
        ];
        let mut acc = MetricsAccumulator::new(2, 1.0, 1.0);
        for step in &steps {
            let fused: Vec<Estimate> = step
                .iter()
                .zip(&truth)
                .map(|(&(off, pxx), &t)| estimate(t, off, pxx))
                .collect();
            acc.record_estimates(&fused, &truth, &[0, 0]);
        }
        let m = acc.finish();
        assert_eq!(m.steps, 5);
        assert_eq!(m.lost_final, 1);
        assert_eq!(m.lost_final_targets, vec![0]);
        assert_eq!(m.lost_fraction, 2.0 / 10.0);
        assert_eq!(m.reacquisitions, 1);
        // Per step: sqrt(1² + 0²), 0, 5, target 1 at exactly c (a miss and a
        // false target, 50 + 50), target 0 beyond c (50 + 50).
        let expected = [1.0, 0.0, 5.0, 10.0, 10.0];
        assert_eq!(m.gospa_per_step.len(), 5);
        for (g, e) in m.gospa_per_step.iter().zip(expected) {
            assert!((g - e).abs() < 1e-12, "{:?}", m.gospa_per_step);
        }
        assert!((m.gospa - expected.iter().sum::<f64>() / 5.0).abs() < 1e-12);
        assert_eq!(m.gospa_median, 5.0);
        // tr(P): eight 4s, 122 and 102; tr(P_xy): eight 2s, 120 and 100.
        assert_eq!(m.median_trace, 4.0);
        assert_eq!(m.median_trace_pos, 2.0);
        assert!((m.avg_trace - (8.0 * 4.0 + 122.0 + 102.0) / 10.0).abs() < 1e-12);
        // Errors 1, 0, 5, 0, 11 and 0, 0, 0, 10, 0: the middle two are 0 and 0.
        assert_eq!(m.median_error, 0.0);
    }

    #[test]
    fn a_target_lost_from_the_start_and_never_found_is_no_reacquisition() {
        let truth = [[0.0, 0.0, 0.0]];
        let mut acc = MetricsAccumulator::new(1, 1.0, 1.0);
        for k in 0..4 {
            let e = estimate(truth[0], [20.0 + k as f64, 0.0], 1.0);
            acc.record_estimates(&[e], &truth, &[0]);
        }
        let m = acc.finish();
        assert_eq!((m.lost_final, m.reacquisitions), (1, 0));
        assert_eq!(m.lost_fraction, 1.0);
        assert_eq!(m.median_error, 21.5);
        // A miss and a false target every step.
        assert_eq!(m.gospa_per_step, vec![10.0; 4]);
        // No step recorded: nothing lost.
        let m = MetricsAccumulator::new(3, 1.0, 1.0).finish();
        assert_eq!((m.lost_final, m.lost_fraction), (0, 0.0));
        assert!(m.lost_final_targets.is_empty() && m.gospa_per_step.is_empty());
        assert!(m.gospa.is_nan() && m.median_trace.is_nan());
    }
}
