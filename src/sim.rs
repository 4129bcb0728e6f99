//! The closed loop of the paper's Fig. 3 (MODEL.md §5–§7), one mission at a time.
//!
//! Each step `τ`:
//! 1. cluster the targets from the fused estimates and their `K`-step
//!    predictions, and assign a group to every agent in planning order (§6);
//! 2. agents plan in order: agent `a` gets the newest plans of the agents before
//!    it and the previous plans, shifted one step and held at their last
//!    velocity, of the agents after it (§7); every plan is re-scored by the
//!    evaluator, and a plan that is infeasible, or a backend that fails, is
//!    replaced by the fallback: the previous plan shifted, if still feasible,
//!    else braking toward hover within the limits;
//! 3. every agent applies its first control; castaways follow their
//!    ground-truth tracks (precomputed, independent of the planner);
//! 4. every agent predicts its filters, detects the targets in its footprint
//!    with probability `p(z)` and updates with `σ(z)` noise (§4);
//! 5. estimates are fused, by covariance intersection or centrally (§5).
//!
//! The measurement stream draws a detection uniform and two noise normals for
//! every (step, agent, target), seen or not, so that two planners on the same
//! seed face the same noise (common random numbers).

use std::time::Duration;

use nalgebra::{Matrix4, Vector4};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use crate::cluster::{assign_cover_all, assign_groups, cluster_targets, ClusterInput};
use crate::estimate::fusion::covariance_intersection;
use crate::estimate::kalman::{missed_detection, Estimate, KalmanModel};
use crate::metrics::{MetricsAccumulator, MissionMetrics, SolveRecord};
use crate::model::camera::Sensor;
use crate::model::uav::{Control, UavModel, UavState};
use crate::planners::{Limits, PlanError, Planner, SolverConfig};
use crate::problem::{Evaluator, OtherPlan, Problem, TargetPrior};
use crate::rng::{stream_rng, Stream};
use crate::scenario::{FusionMode, LoadedScenario, Scenario};
use crate::verdict::{Fallback, PlannerHandle};

/// How to run a mission.
#[derive(Default)]
pub struct MissionOptions {
    /// Keep the per-step rows for the CSV files and plots.
    pub record: bool,
    /// Override of `time.steps`.
    pub steps: Option<usize>,
    /// Capture the MPC problems met at steps that are multiples of this.
    pub capture_every: Option<usize>,
    /// Called after every step with (step, total) — drives progress bars.
    pub on_step: Option<Box<dyn FnMut(usize, usize)>>,
    /// Replaces the configured planner of every agent (tests inject faulty backends).
    pub planner_override: Option<Box<dyn Fn() -> Box<dyn Planner>>>,
}

/// Why a mission could not run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error("{0}")]
    Setup(String),
}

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

/// What a mission returns.
pub struct MissionOutput {
    pub metrics: MissionMetrics,
    pub log: Option<MissionLog>,
    pub problems: Vec<Problem>,
    /// The scenario as run (resolved, with the step override applied).
    pub scenario: Scenario,
}

struct Agent {
    state: UavState,
    /// The plan applied last step: controls and predicted states (0..=K).
    plan: Option<(Vec<Control>, Vec<UavState>)>,
    planner: PlannerHandle,
}

/// Positions at steps `1..=K` that agent `i` is assumed to fly when it has not
/// planned yet this step: its previous plan shifted one step and held at its
/// last velocity, or, with no plan, constant velocity from its state.
fn shifted_positions(agent: &Agent, k_max: usize, dt: f64) -> Vec<[f64; 3]> {
    let mut out = Vec::with_capacity(k_max);
    match &agent.plan {
        Some((_, states)) => {
            // states[s] is the predicted state at (τ − 1) + s; step k of τ is s = k + 1.
            let last = states[states.len() - 1];
            for k in 1..=k_max {
                let s = k + 1;
                if s < states.len() {
                    let st = states[s];
                    out.push([st[0], st[1], st[2]]);
                } else {
                    let extra = (s - (states.len() - 1)) as f64 * dt;
                    out.push([
                        last[0] + extra * last[3],
                        last[1] + extra * last[4],
                        last[2] + extra * last[5],
                    ]);
                }
            }
        }
        None => {
            let x = agent.state;
            for k in 1..=k_max {
                let t = k as f64 * dt;
                out.push([x[0] + t * x[3], x[1] + t * x[4], x[2] + t * x[5]]);
            }
        }
    }
    out
}

/// Outcome of asking one agent's backend for a plan.
struct Decision {
    controls: Vec<Control>,
    states: Vec<UavState>,
    record: SolveRecord,
}

/// Asks the backend through the one verified solve ([`crate::verdict`]) and
/// applies the fallback when its plan is not accepted. Never fails: errors
/// become a status.
fn decide(agent: &mut Agent, problem: &Problem, solver: &str, limits: &Limits) -> Decision {
    let solve = agent.planner.solve(problem, limits);
    let mut record = SolveRecord::of_solve(problem, solver, &solve);
    if let Some((controls, states)) = solve.accepted() {
        return Decision {
            controls: controls.to_vec(),
            states: states.to_vec(),
            record,
        };
    }
    let uav = &problem.uav;
    let ev = match Evaluator::new(problem) {
        Ok(ev) => ev,
        Err(_) => {
            // Cannot happen for problems built here (the solve recorded the
            // reason): brake.
            let controls = vec![uav.brake(&problem.state); problem.horizon];
            let mut states = vec![problem.state];
            for u in &controls {
                let last = states[states.len() - 1];
                states.push(uav.step(&last, u));
            }
            record.fallback = Fallback::Brake;
            return Decision {
                controls,
                states,
                record,
            };
        }
    };
    // Fallback 1: the previous plan shifted by one step (last control zero).
    if let Some((prev, _)) = &agent.plan {
        let mut shifted: Vec<Control> = prev.iter().skip(1).copied().collect();
        shifted.resize(problem.horizon, [0.0; 3]);
        let e = ev.evaluate(&shifted);
        if e.feasible {
            record.fallback = Fallback::Shifted;
            record.applied_objective = Some(e.objective);
            return Decision {
                controls: shifted,
                states: e.states,
                record,
            };
        }
    }
    // Fallback 2: brake toward hover along the horizon.
    let controls = brake_plan(uav, &problem.state, problem.horizon, None);
    let e = ev.evaluate(&controls);
    if e.feasible {
        record.fallback = Fallback::Brake;
        record.applied_objective = Some(e.objective).filter(|j| j.is_finite());
        return Decision {
            controls,
            states: e.states,
            record,
        };
    }
    // Fallback 3: the safest lattice action (see [`safest_lattice_plan`]).
    let (controls, e, safety) = safest_lattice_plan(&ev, uav);
    record.fallback = match safety {
        Safety::Plan => Fallback::SafeLattice,
        Safety::FirstStep => Fallback::SafeFirstStep,
        Safety::None => Fallback::NoSafeAction,
    };
    if safety == Safety::None {
        record.error = Some(format!(
            "no safe action: every lattice control breaks a limit or comes closer than d_t = {} m at the next step",
            problem.collision_distance
        ));
    }
    record.applied_objective = Some(e.objective).filter(|j| j.is_finite());
    Decision {
        controls,
        states: e.states,
        record,
    }
}

/// How safe the chosen fallback is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Safety {
    /// Even the next step breaks a limit or d_t.
    None,
    /// The applied first step is safe; a later step of the plan is not.
    FirstStep,
    /// The whole plan is feasible.
    Plan,
}

/// `first` (if any), then braking toward hover for the rest of the horizon.
fn brake_plan(
    uav: &UavModel,
    state: &UavState,
    horizon: usize,
    first: Option<Control>,
) -> Vec<Control> {
    let mut controls = Vec::with_capacity(horizon);
    let mut x = *state;
    for k in 0..horizon {
        let u = match first {
            Some(u) if k == 0 => u,
            _ => uav.brake(&x),
        };
        x = uav.step(&x, &u);
        controls.push(u);
    }
    controls
}

/// The last-resort fallback when neither the backend's plan, nor the shifted
/// previous plan, nor braking is feasible: every control of the 3-level
/// lattice (MODEL.md §8) as the first step, then braking, vertical-only
/// controls tried first (changing altitude separates drones without crossing
/// paths). The chosen plan is the feasible one that keeps the largest minimum
/// distance to the other agents' planned positions; if none is feasible, the
/// one whose applied first step is safe with the largest distance; if no
/// first step is safe either, the one with the largest distance (recorded as
/// [`Fallback::NoSafeAction`]). Ties keep the earlier candidate, so it is deterministic.
fn safest_lattice_plan(
    ev: &Evaluator,
    uav: &UavModel,
) -> (Vec<Control>, crate::problem::Evaluation, Safety) {
    let problem = ev.problem;
    let lattice = crate::planners::lattice::Lattice::new(3, uav);
    let (vertical, rest): (Vec<Control>, Vec<Control>) = lattice
        .controls
        .iter()
        .partition(|u| u[0] == 0.0 && u[1] == 0.0);
    let mut best: Option<(Safety, f64, Vec<Control>, crate::problem::Evaluation)> = None;
    for u in vertical.into_iter().chain(rest) {
        let controls = brake_plan(uav, &problem.state, problem.horizon, Some(u));
        let e = ev.evaluate(&controls);
        let first_safe = ev.advance(0, &problem.state, &u).is_ok();
        let safety = if e.feasible {
            Safety::Plan
        } else if first_safe {
            Safety::FirstStep
        } else {
            Safety::None
        };
        let sep = plan_separation(problem, &e.states);
        let better = match &best {
            None => true,
            Some((s, d, _, _)) => safety > *s || (safety == *s && sep > *d),
        };
        if better {
            best = Some((safety, sep, controls, e));
        }
    }
    match best {
        Some((safety, _, controls, e)) => (controls, e, safety),
        None => {
            let controls = brake_plan(uav, &problem.state, problem.horizon, None);
            let e = ev.evaluate(&controls);
            (controls, e, Safety::None)
        }
    }
}

/// The smallest distance between the planned states at steps `1..=K` and the
/// other agents' planned positions at the same steps (∞ without others).
fn plan_separation(problem: &Problem, states: &[UavState]) -> f64 {
    let mut d = f64::INFINITY;
    for o in &problem.others {
        for (k, q) in o.positions.iter().enumerate() {
            if let Some(x) = states.get(k + 1) {
                let dist =
                    ((x[0] - q[0]).powi(2) + (x[1] - q[1]).powi(2) + (x[2] - q[2]).powi(2)).sqrt();
                d = d.min(dist);
            }
        }
    }
    if d.is_nan() {
        f64::NEG_INFINITY
    } else {
        d
    }
}

/// Runs one closed-loop mission.
///
/// # Errors
/// [`SimError`] if the configured backend cannot be built (e.g. its cargo
/// feature is off). Solver failures during the mission are recorded, not raised.
pub fn run_mission(
    loaded: &LoadedScenario,
    solver: &SolverConfig,
    mut opts: MissionOptions,
) -> Result<MissionOutput, SimError> {
    let mut scenario = loaded.scenario.clone();
    if let Some(steps) = opts.steps {
        scenario.time.steps = steps as i64;
    }
    let steps = scenario.steps();
    if let Some(r) = &loaded.replay {
        if r.positions.len() < steps + 1 {
            return Err(SimError::Setup(format!(
                "{}: field `castaways.replay`: has {} steps, the run needs {}",
                loaded.source,
                r.positions.len() - 1,
                steps
            )));
        }
    }
    let dt = scenario.time.dt;
    let k_max = solver.horizon_for(scenario.horizon());
    let uav = UavModel::new(&scenario.uav, dt);
    let sensor = Sensor::new(&scenario.camera, &scenario.detection);
    let kalman = KalmanModel::from_config(dt, &scenario.estimator);
    let truth = scenario.truth_trajectories(loaded.replay.as_ref());
    let n_targets = scenario.castaways.positions.len();
    let n_agents = scenario.fleet.count as usize;
    let order = scenario.fleet.planning_order.clone();
    // The scenario's per-step work budget caps the solver's own.
    let limits = Limits::of(solver).capped_at(
        scenario
            .planning
            .max_evaluations
            .and_then(|m| u64::try_from(m).ok()),
    );

    let mut agents = Vec::with_capacity(n_agents);
    for i in 0..n_agents {
        let s = scenario.fleet.starts[i];
        let mut planner = match &opts.planner_override {
            Some(make) => PlannerHandle::fixed(make()),
            None => PlannerHandle::built(solver, solver.build()?),
        };
        planner.set_seed(scenario.seeds.seed_of(Stream::Planner));
        agents.push(Agent {
            state: [s[0], s[1], s[2], 0.0, 0.0, 0.0],
            plan: None,
            planner,
        });
    }

    // The initial cue: true position plus N(0, cue_std²) per axis, zero velocity.
    let mut cue_rng = stream_rng(scenario.seeds.seed_of(Stream::Cue));
    let p0 = Matrix4::from_diagonal(&Vector4::from_row_slice(&scenario.estimator.initial_cov));
    let mut fused: Vec<Estimate> = (0..n_targets)
        .map(|j| {
            let nx: f64 = StandardNormal.sample(&mut cue_rng);
            let ny: f64 = StandardNormal.sample(&mut cue_rng);
            let cs = scenario.estimator.cue_std;
            Estimate {
                mean: Vector4::new(truth[0][j][0] + cs * nx, truth[0][j][1] + cs * ny, 0.0, 0.0),
                cov: p0,
            }
        })
        .collect();
    let mut meas_rng = stream_rng(scenario.seeds.seed_of(Stream::Measurement));
    let faults = &scenario.faults;
    let mut fault_rng = stream_rng(scenario.seeds.seed_of(Stream::Faults));
    // Drones still flying; a dropped drone stays where it left and takes no part.
    let mut active = vec![true; n_agents];

    let floor_r2 = sensor.sigma(scenario.uav.min_altitude).powi(2);
    let mut metrics = MetricsAccumulator::new(n_targets, kalman.riccati_floor(floor_r2), dt);
    let mut log = opts.record.then(MissionLog::default);
    let mut problems = Vec::new();

    let record_targets =
        |log: &mut MissionLog, step: usize, fused: &[Estimate], detections: &[usize]| {
            for (j, e) in fused.iter().enumerate() {
                let t = truth[step][j];
                log.targets.push(TargetRow {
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
                });
            }
        };
    if let Some(l) = log.as_mut() {
        record_targets(l, 0, &fused, &vec![0; n_targets]);
    }
    metrics.record_separation(&agents.iter().map(|a| a.state).collect::<Vec<_>>());

    for step in 0..steps {
        // 0. Faults: scheduled dropouts, then one draw per drone (flying or not,
        // so every mission on a seed sees the same draws).
        for d in &faults.dropouts {
            if d.step as usize == step {
                active[d.agent] = false;
            }
        }
        if faults.dropout_probability > 0.0 {
            for flying in active.iter_mut() {
                let draw: f64 = fault_rng.random();
                if draw < faults.dropout_probability {
                    *flying = false;
                }
            }
        }
        // `fleet[r]`: the r-th drone still flying; `rank[a]`: its r.
        let fleet: Vec<usize> = (0..n_agents).filter(|&a| active[a]).collect();
        let sub_order: Vec<usize> = order
            .iter()
            .filter(|&&a| active[a])
            .map(|&a| fleet.iter().position(|&f| f == a).unwrap_or(0))
            .collect();
        let reports = |i: usize| {
            active[i]
                && !faults
                    .comm_loss
                    .iter()
                    .any(|c| c.agent == i && (c.from as usize..c.to as usize).contains(&(step + 1)))
        };
        // 1. Clustering and assignment (every agent holds the same fused estimates).
        let inputs: Vec<ClusterInput> = fused
            .iter()
            .map(|e| {
                let mut m = e.mean;
                for _ in 0..k_max {
                    m = kalman.predict_mean(&m);
                }
                ClusterInput {
                    current: [e.mean[0], e.mean[1]],
                    predicted: [m[0], m[1]],
                }
            })
            .collect();
        let groups = cluster_targets(
            &inputs,
            scenario.clustering.distance,
            scenario.clustering.angle_deg,
        );
        let agent_xy: Vec<[f64; 2]> = fleet
            .iter()
            .map(|&a| [agents[a].state[0], agents[a].state[1]])
            .collect();
        // clusters[a]: the groups in agent a's cluster, its own first (none
        // for a drone that dropped out: the others re-cluster without it).
        let sub_clusters: Vec<Vec<usize>> = if fleet.is_empty() {
            Vec::new()
        } else if scenario.clustering.cover_all {
            let traces: Vec<f64> = fused.iter().map(|e| e.cov.trace()).collect();
            assign_cover_all(&groups, &inputs, &traces, &agent_xy, &sub_order)
        } else {
            assign_groups(&groups, &inputs, &agent_xy, &sub_order)
                .into_iter()
                .map(|g| vec![g])
                .collect()
        };
        let mut clusters: Vec<Vec<usize>> = vec![Vec::new(); n_agents];
        for (r, c) in sub_clusters.into_iter().enumerate() {
            clusters[fleet[r]] = c;
        }

        // 2. Sequential planning.
        let mut planned: Vec<Option<Vec<[f64; 3]>>> = vec![None; n_agents];
        let mut decisions: Vec<Option<Vec<Control>>> = vec![None; n_agents];
        for &a in order.iter().filter(|&&a| active[a]) {
            let others: Vec<OtherPlan> = (0..n_agents)
                .filter(|&i| i != a && active[i])
                .map(|i| OtherPlan {
                    agent: i,
                    positions: planned[i]
                        .clone()
                        .unwrap_or_else(|| shifted_positions(&agents[i], k_max, dt)),
                })
                .collect();
            let mut members: Vec<usize> = clusters[a]
                .iter()
                .filter_map(|&g| groups.get(g))
                .flatten()
                .copied()
                .collect();
            if clusters[a].len() > 1 {
                members.sort_unstable();
            }
            let targets: Vec<TargetPrior> = members
                .iter()
                .map(|&j| TargetPrior {
                    target: j,
                    mean: [
                        fused[j].mean[0],
                        fused[j].mean[1],
                        fused[j].mean[2],
                        fused[j].mean[3],
                    ],
                    cov: std::array::from_fn(|r| std::array::from_fn(|c| fused[j].cov[(r, c)])),
                })
                .collect();
            let warm_start = agents[a].plan.as_ref().map(|(c, _)| {
                let mut w: Vec<Control> = c.iter().skip(1).copied().collect();
                w.resize(k_max, [0.0; 3]);
                w
            });
            let problem = Problem {
                agent: a,
                step,
                horizon: k_max,
                uav,
                sensor,
                kalman,
                noise_scale: scenario.planning.noise_scale,
                collision_distance: scenario.planning.collision_distance,
                state: agents[a].state,
                targets,
                others,
                warm_start,
                visibility: scenario.planning.visibility,
            };
            let d = decide(&mut agents[a], &problem, &solver.name, &limits);
            if opts
                .capture_every
                .is_some_and(|every| every > 0 && step % every == 0)
            {
                problems.push(problem);
            }
            planned[a] = Some(d.states[1..].iter().map(|s| [s[0], s[1], s[2]]).collect());
            metrics.record_solve(&d.record);
            if let Some(l) = log.as_mut() {
                l.solves.push(d.record);
            }
            decisions[a] = Some(d.controls.clone());
            agents[a].plan = Some((d.controls, d.states));
        }

        // 3. Apply the first controls.
        for (i, agent) in agents.iter_mut().enumerate() {
            if !active[i] {
                continue;
            }
            let u = decisions[i].as_ref().map(|c| c[0]).unwrap_or([0.0; 3]);
            if let Some(l) = log.as_mut() {
                let s = agent.state;
                l.agents.push(AgentRow {
                    step,
                    agent: i,
                    x: s[0],
                    y: s[1],
                    z: s[2],
                    vx: s[3],
                    vy: s[4],
                    vz: s[5],
                    ux: Some(u[0]),
                    uy: Some(u[1]),
                    uz: Some(u[2]),
                    cluster: clusters[i].first().copied(),
                });
            }
            agent.state = uav.step(&agent.state, &u);
        }
        metrics.record_separation(&fleet.iter().map(|&a| agents[a].state).collect::<Vec<_>>());
        if let Some(l) = log.as_mut() {
            l.groups.push(groups.clone());
        }

        // 4. Predict, detect, update.
        let t_next = step + 1;
        let priors: Vec<Estimate> = fused.iter().map(|e| kalman.predict(e)).collect();
        let mut detections = vec![0usize; n_targets];
        // measurements[j] = list of (agent, y, σ).
        let mut measurements: Vec<Vec<(usize, [f64; 2], f64)>> = vec![Vec::new(); n_targets];
        for (i, agent) in agents.iter().enumerate() {
            let pos = [agent.state[0], agent.state[1], agent.state[2]];
            let sigma = sensor.sigma(pos[2]);
            let p_det = sensor.p_detect(pos[2]);
            for j in 0..n_targets {
                let draw: f64 = meas_rng.random();
                let n1: f64 = StandardNormal.sample(&mut meas_rng);
                let n2: f64 = StandardNormal.sample(&mut meas_rng);
                let tp = truth[t_next][j];
                // The draws are made for every drone (common random numbers);
                // a dropped or cut-off drone's detections never reach the fusion.
                if reports(i) && sensor.in_view(pos, [tp[0], tp[1]]) && draw < p_det {
                    let y = [tp[0] + sigma * n1, tp[1] + sigma * n2];
                    detections[j] += 1;
                    measurements[j].push((i, y, sigma));
                    if let Some(l) = log.as_mut() {
                        l.measurements.push(MeasurementRow {
                            step: t_next,
                            agent: i,
                            target: j,
                            y_x: y[0],
                            y_y: y[1],
                            sigma,
                        });
                    }
                }
            }
        }

        // 5. Fuse.
        let negative = scenario.estimator.negative_information;
        // The estimate of target j after agent i's missed detection.
        let missed = |i: usize, e: &Estimate| {
            let pos = [agents[i].state[0], agents[i].state[1], agents[i].state[2]];
            missed_detection(e, pos, sensor.half_extent(pos[2]), sensor.p_detect(pos[2]))
        };
        for j in 0..n_targets {
            let mut seen = vec![false; n_agents];
            for &(i, _, _) in &measurements[j] {
                seen[i] = true;
            }
            fused[j] = match scenario.estimator.fusion {
                FusionMode::Ci => {
                    // Agents that saw nothing hold the prior (or, with negative
                    // information, the prior after their miss); those that saw,
                    // their update.
                    let mut locals: Vec<Estimate> = Vec::with_capacity(n_agents);
                    for &(_, y, s) in &measurements[j] {
                        locals.push(kalman.update(&priors[j], y, s * s));
                    }
                    if negative {
                        for i in (0..n_agents).filter(|&i| !seen[i] && reports(i)) {
                            locals.push(missed(i, &priors[j]));
                        }
                    } else if (0..n_agents).any(|i| !seen[i] && reports(i)) {
                        locals.push(priors[j]);
                    }
                    if locals.is_empty() {
                        // No drone reports: the prediction stands.
                        locals.push(priors[j]);
                    }
                    covariance_intersection(&locals)
                }
                FusionMode::Centralized => {
                    let mut e = priors[j];
                    if negative {
                        for i in (0..n_agents).filter(|&i| !seen[i] && reports(i)) {
                            e = missed(i, &e);
                        }
                    }
                    measurements[j]
                        .iter()
                        .fold(e, |e, &(_, y, s)| kalman.update(&e, y, s * s))
                }
            };
        }
        metrics.record_estimates(&fused, &truth[t_next], &detections);
        if let Some(l) = log.as_mut() {
            record_targets(l, t_next, &fused, &detections);
        }
        if let Some(cb) = opts.on_step.as_mut() {
            cb(t_next, steps);
        }
    }
    if let Some(l) = log.as_mut() {
        for (i, a) in agents.iter().enumerate().filter(|&(i, _)| active[i]) {
            let s = a.state;
            l.agents.push(AgentRow {
                step: steps,
                agent: i,
                x: s[0],
                y: s[1],
                z: s[2],
                vx: s[3],
                vy: s[4],
                vz: s[5],
                ux: None,
                uy: None,
                uz: None,
                cluster: None,
            });
        }
    }
    Ok(MissionOutput {
        metrics: metrics.finish(),
        log,
        problems,
        scenario,
    })
}

/// Time since `start` in microseconds.
pub fn micros(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}
