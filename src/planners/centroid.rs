//! `centroid`: fly toward the assigned cluster's centroid at the lowest altitude
//! whose footprint covers the cluster's predicted targets, within the limits.
//!
//! At each horizon step the goal is the centroid of the targets' predicted
//! positions two steps ahead (when the control first moves the position) and
//! the altitude `max(z_min, max_j |dx_j|/tan(θ/2), |dy_j|/tan(φ/2))·(1 + margin)`,
//! clamped to the ceiling. Per axis, the desired next velocity closes a share
//! `gain` of the remaining gap, limited to the speed limits and, vertically, to
//! what keeps the altitude within its band; the control is the force that
//! reaches it, clamped to the acceleration limit. No collision avoidance: a plan
//! that collides is rejected by the evaluator and the harness's fallback flies.

use serde::{Deserialize, Serialize};

use super::{Budget, Plan, PlanError, PlanStatus, Planner, SolveStats};
use crate::problem::{Evaluator, Problem};
use crate::scenario::{ScenarioError, Validator};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CentroidSettings {
    /// Share of the remaining gap closed per step, in (0, 1].
    pub gain: f64,
    /// Relative footprint margin around the farthest target.
    pub margin: f64,
}

impl Default for CentroidSettings {
    fn default() -> Self {
        CentroidSettings {
            gain: 0.5,
            margin: 0.1,
        }
    }
}

impl CentroidSettings {
    pub fn validate(&self, v: &Validator, table: &str) -> Result<(), ScenarioError> {
        v.range_open_closed(&format!("{table}.gain"), self.gain, 0.0, 1.0)?;
        v.range(&format!("{table}.margin"), self.margin, 0.0, 10.0)
    }
}

pub struct Centroid {
    settings: CentroidSettings,
}

impl Centroid {
    pub fn new(settings: CentroidSettings) -> Centroid {
        Centroid { settings }
    }
}

impl Planner for Centroid {
    fn name(&self) -> &str {
        "centroid"
    }

    fn plan(&mut self, problem: &Problem, budget: &Budget) -> Result<Plan, PlanError> {
        self.plan_with(&Evaluator::new(problem)?, budget)
    }

    fn plan_with(&mut self, ev: &Evaluator<'_>, _budget: &Budget) -> Result<Plan, PlanError> {
        let problem = ev.problem;
        let uav = &problem.uav;
        let sensor = &problem.sensor;
        let k_max = ev.horizon();
        let c = ev.n_targets();
        let g = uav.gamma();
        let dt = uav.dt;
        let fmax = uav.max_force();
        let mut x = problem.state;
        let mut controls = Vec::with_capacity(k_max);
        for k in 0..k_max {
            // The control at k moves the position at k + 2; aim at the targets there
            // (or at the horizon's last prediction).
            let kk = (k + 2).min(k_max);
            let goal = if c == 0 {
                [x[0], x[1], uav.min_altitude]
            } else {
                let pts: Vec<[f64; 2]> = (0..c).map(|j| ev.predicted_mean(kk, j)).collect();
                let cx = pts.iter().map(|p| p[0]).sum::<f64>() / c as f64;
                let cy = pts.iter().map(|p| p[1]).sum::<f64>() / c as f64;
                let need = pts
                    .iter()
                    .map(|p| {
                        ((p[0] - cx).abs() / sensor.tan_half_x)
                            .max((p[1] - cy).abs() / sensor.tan_half_y)
                    })
                    .fold(0.0, f64::max)
                    * (1.0 + self.settings.margin);
                [cx, cy, need.clamp(uav.min_altitude, uav.max_altitude)]
            };
            // Position at k + 1 is fixed by the current velocity.
            let p1 = [x[0] + dt * x[3], x[1] + dt * x[4], x[2] + dt * x[5]];
            let mut u = [0.0; 3];
            for axis in 0..3 {
                let vmax = if axis == 2 {
                    uav.max_speed_z
                } else {
                    uav.max_speed_xy
                };
                let mut v_des =
                    (self.settings.gain * (goal[axis] - p1[axis]) / dt).clamp(-vmax, vmax);
                if axis == 2 {
                    // Keep z(k + 2) = z(k + 1) + dt·v inside the altitude band.
                    let lo = (uav.min_altitude - p1[2]) / dt;
                    let hi = (uav.max_altitude - p1[2]) / dt;
                    v_des = v_des.clamp(lo.min(hi), hi.max(lo));
                }
                u[axis] = ((v_des - uav.drag * x[3 + axis]) / g).clamp(-fmax, fmax);
            }
            x = uav.step(&x, &u);
            controls.push(u);
        }
        let e = ev.evaluate(&controls);
        Ok(Plan {
            controls,
            status: PlanStatus::Heuristic,
            objective: Some(e.objective),
            stats: SolveStats {
                nodes: k_max as u64,
                evaluations: 1,
                ..SolveStats::default()
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::tests::sample_problem;

    #[test]
    fn centroid_heads_for_the_cluster_and_stays_feasible() {
        let mut p = sample_problem();
        p.targets.truncate(1);
        p.targets[0].mean = [30.0, 0.0, 0.0, 0.0];
        let plan = Centroid::new(CentroidSettings::default())
            .plan(&p, &Budget::unlimited())
            .unwrap();
        let e = p.evaluator().unwrap().evaluate(&plan.controls);
        assert!(e.feasible, "{:?}", e.violation);
        assert!(plan.controls[0][0] > 0.0);
        // Descends toward the 25 m floor, never below it.
        assert!(e.states.iter().all(|s| s[2] >= 25.0 - 1e-9));
        assert!(e.states[3][2] < 30.0);
    }
}
