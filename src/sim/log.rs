//! The rows a recorded mission keeps for its CSV files and plots (README,
//! "Output of `castaway run`").

use serde::Serialize;

use super::phases::Detections;
use crate::estimate::kalman::Estimate;
use crate::metrics::SolveRecord;
use crate::model::uav::{Control, UavState};

/// One row of `agents.csv`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgentRow {
    pub step: usize,
    pub agent: usize,
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub vx: f64,
    pub vy: f64,
    pub vz: f64,
    pub ux: Option<f64>,
    pub uy: Option<f64>,
    pub uz: Option<f64>,
    pub cluster: Option<usize>,
}

/// One row of `targets.csv`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TargetRow {
    pub step: usize,
    pub target: usize,
    pub x_true: f64,
    pub y_true: f64,
    pub z_true: f64,
    pub x_est: f64,
    pub y_est: f64,
    pub vx_est: f64,
    pub vy_est: f64,
    pub p_xx: f64,
    pub p_xy: f64,
    pub p_yy: f64,
    pub trace_p: f64,
    pub detections: usize,
}

/// One row of `measurements.csv`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeasurementRow {
    pub step: usize,
    pub agent: usize,
    pub target: usize,
    pub y_x: f64,
    pub y_y: f64,
    pub sigma: f64,
}

/// One row of `plans.csv`: one step of a plan a solve produced or saw, so
/// that anyone can recompute a solve's objective from the run folder.
/// `kind` is `applied` (the plan that flew: the backend's, or the fallback),
/// `rejected` (the backend's plan when the fallback flew instead) or `seen`
/// (another drone's planned positions that the solve had to keep clear of,
/// `other` naming it). For `applied` and `rejected`, `k` is the control's
/// index 0..K−1 and x, y, z the position it leads to one step later
/// (step k + 1 of the horizon); for `seen`, `k` is the horizon step 1..K and
/// the controls are empty.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanRow {
    pub step: usize,
    pub agent: usize,
    pub kind: &'static str,
    pub other: Option<usize>,
    pub k: usize,
    pub ux: Option<f64>,
    pub uy: Option<f64>,
    pub uz: Option<f64>,
    pub x: Option<f64>,
    pub y: Option<f64>,
    pub z: Option<f64>,
}

/// The rows of `plans.csv` of one solve at `step`: the applied plan
/// (`controls`, and the `states` they lead to, `states[0]` the start), the
/// backend's plan when it was rejected, and the other drones' positions the
/// problem held.
pub(super) fn plan_rows(
    step: usize,
    problem: &crate::problem::Problem,
    controls: &[Control],
    states: &[UavState],
    rejected: Option<&[Control]>,
) -> Vec<PlanRow> {
    let agent = problem.agent;
    let control_row = |kind, k: usize, u: &Control, s: Option<&UavState>| PlanRow {
        step,
        agent,
        kind,
        other: None,
        k,
        ux: Some(u[0]),
        uy: Some(u[1]),
        uz: Some(u[2]),
        x: s.map(|s| s[0]),
        y: s.map(|s| s[1]),
        z: s.map(|s| s[2]),
    };
    let mut rows: Vec<PlanRow> = controls
        .iter()
        .enumerate()
        .map(|(k, u)| control_row("applied", k, u, states.get(k + 1)))
        .collect();
    if let Some(r) = rejected {
        rows.extend(
            r.iter()
                .enumerate()
                .map(|(k, u)| control_row("rejected", k, u, None)),
        );
    }
    for o in &problem.others {
        rows.extend(o.positions.iter().enumerate().map(|(k, p)| PlanRow {
            step,
            agent,
            kind: "seen",
            other: Some(o.agent),
            k: k + 1,
            ux: None,
            uy: None,
            uz: None,
            x: Some(p[0]),
            y: Some(p[1]),
            z: Some(p[2]),
        }));
    }
    rows
}

/// Everything recorded of a mission for its CSV files and plots.
#[derive(Debug, Clone, Default)]
pub struct MissionLog {
    pub agents: Vec<AgentRow>,
    pub targets: Vec<TargetRow>,
    pub measurements: Vec<MeasurementRow>,
    pub solves: Vec<SolveRecord>,
    /// `plans.csv`: every solve's full plan and the plans it saw.
    pub plans: Vec<PlanRow>,
}

/// The rows of `targets.csv` at `step`: the fused estimate of every target
/// beside its true position and the step's detection count.
pub(super) fn target_rows<'a>(
    step: usize,
    fused: &'a [Estimate],
    truth: &'a [[f64; 3]],
    detections: &'a [usize],
) -> impl Iterator<Item = TargetRow> + 'a {
    fused.iter().enumerate().map(move |(j, e)| {
        let t = truth[j];
        TargetRow {
            step,
            target: j,
            x_true: t[0],
            y_true: t[1],
            z_true: t[2],
            x_est: e.mean[0],
            y_est: e.mean[1],
            vx_est: e.mean[2],
            vy_est: e.mean[3],
            p_xx: e.cov[(0, 0)],
            p_xy: e.cov[(0, 1)],
            p_yy: e.cov[(1, 1)],
            trace_p: e.cov.trace(),
            detections: detections[j],
        }
    })
}

/// A row of `agents.csv`: the state at `step`, the control applied then
/// (none on the final row) and the group assigned.
pub(super) fn agent_row(
    step: usize,
    agent: usize,
    s: &UavState,
    u: Option<Control>,
    cluster: Option<usize>,
) -> AgentRow {
    AgentRow {
        step,
        agent,
        x: s[0],
        y: s[1],
        z: s[2],
        vx: s[3],
        vy: s[4],
        vz: s[5],
        ux: u.map(|u| u[0]),
        uy: u.map(|u| u[1]),
        uz: u.map(|u| u[2]),
        cluster,
    }
}

/// The rows of `measurements.csv` of the detections made at `step`, by agent
/// then target (the order of the measurement stream's draws).
pub(super) fn measurement_rows(step: usize, detections: &Detections) -> Vec<MeasurementRow> {
    let mut rows: Vec<MeasurementRow> = detections
        .per_target
        .iter()
        .enumerate()
        .flat_map(|(j, list)| {
            list.iter().map(move |&(i, y, sigma)| MeasurementRow {
                step,
                agent: i,
                target: j,
                y_x: y[0],
                y_y: y[1],
                sigma,
            })
        })
        .collect();
    rows.sort_by_key(|r| (r.agent, r.target));
    rows
}
