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

/// Everything recorded of a mission for its CSV files and plots.
#[derive(Debug, Clone, Default)]
pub struct MissionLog {
    pub agents: Vec<AgentRow>,
    pub targets: Vec<TargetRow>,
    pub measurements: Vec<MeasurementRow>,
    pub solves: Vec<SolveRecord>,
    /// Target groups per step (indices of targets).
    pub groups: Vec<Vec<Vec<usize>>>,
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
