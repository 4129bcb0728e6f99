//! A mission as a value that steps: [`Mission::new`] sets it up (drone starts,
//! the initial cue, the random streams), [`Mission::step`] runs one step of
//! the closed loop through the named phases of [`super::phases`], and
//! [`Mission::finish`] returns the metrics and the log.
//!
//! An outside caller (the Python environments) can drive the agents itself:
//! [`Mission::step_with`] asks, for each flying agent in planning order, who
//! flies it ([`Pilot`]): the configured planner, given controls, or a plan
//! the configured planner proposed ([`Mission::propose`]). Proposals and
//! planning are sequential as in `castaway run`: agent `a`'s problem holds
//! the newest plans of the agents before it, so stepping with every
//! proposal reproduces [`Mission::step`] exactly.

use nalgebra::{Matrix4, Vector4};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::decide::decide;
use super::log::{agent_row, measurement_rows, plan_rows, target_rows, MissionLog};
use super::phases::{
    apply_faults, association_settings, cluster_and_assign, clutter, detect, fly, fuse,
    fuse_anonymous, predict, problem_for, reporting, scans, AnonymousScans, Assignment, Detections,
    Flight, Models, PlanningState,
};
use super::{Agent, MissionOptions, MissionOutput, SimError};
use crate::estimate::association::AssociationSettings;
use crate::estimate::kalman::Estimate;
use crate::estimate::recovery::TrackRecovery;
use crate::metrics::{MetricsAccumulator, SolveRecord};
use crate::model::camera::Sensor;
use crate::model::uav::{Control, UavModel, UavState};
use crate::planners::{
    Budget, Limits, Plan, PlanError, PlanStatus, Planner, SolveStats, SolverConfig,
};
use crate::problem::Problem;
use crate::rng::{stream_rng, Stream};
use crate::scenario::{LoadedScenario, Scenario};
use crate::verdict::PlannerHandle;

/// The `solver` of the `solves.csv` rows of agents flown by given controls.
pub const GIVEN_SOLVER: &str = "given";

/// Who flies one agent at one step ([`Mission::step_with`]).
#[derive(Debug, Clone)]
pub enum Pilot {
    /// The configured planner plans (the closed loop of `castaway run`).
    Planner,
    /// These controls: the first `K` of them, completed by braking toward
    /// hover when fewer ([`complete_with_braking`]). They are verified like
    /// any plan (status `heuristic`, solver [`GIVEN_SOLVER`]): infeasible
    /// controls are replaced by the fallback, recorded in the row.
    Controls(Vec<Control>),
    /// A plan of [`Mission::propose`] made at this step: when its problem is
    /// the one the agent faces now, it flies as it was decided (its row as
    /// well); otherwise its controls fly as [`Pilot::Controls`].
    Proposal(Box<AgentPlan>),
}

/// One agent's decision at one step.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentPlan {
    pub agent: usize,
    /// The problem it faced.
    pub problem: Problem,
    /// The `K` controls it flies (the first is applied this step).
    pub controls: Vec<Control>,
    /// Its predicted states at steps `0..=K`.
    pub states: Vec<UavState>,
    /// Its row of `solves.csv`.
    pub record: SolveRecord,
    /// The backend's plan when it was not accepted (the fallback flies).
    pub rejected: Option<Vec<Control>>,
}

/// `given` controls (at most `horizon` of them) followed by braking toward
/// hover ([`UavModel::brake`]) from the state they reach, `horizon` in all.
pub fn complete_with_braking(
    uav: &UavModel,
    state: &UavState,
    given: &[Control],
    horizon: usize,
) -> Vec<Control> {
    let mut controls = Vec::with_capacity(horizon);
    let mut x = *state;
    for k in 0..horizon {
        let u = given.get(k).copied().unwrap_or_else(|| uav.brake(&x));
        x = uav.step(&x, &u);
        controls.push(u);
    }
    controls
}

/// The backend of given controls: returns them, claiming `heuristic`.
struct GivenControls(Vec<Control>);

impl Planner for GivenControls {
    fn name(&self) -> &str {
        GIVEN_SOLVER
    }
    fn plan(&mut self, _problem: &Problem, _budget: &Budget) -> Result<Plan, PlanError> {
        Ok(Plan {
            controls: self.0.clone(),
            status: PlanStatus::Heuristic,
            objective: None,
            stats: SolveStats::default(),
        })
    }
}

/// One agent's decision without its problem.
struct Decided {
    agent: usize,
    controls: Vec<Control>,
    states: Vec<UavState>,
    record: SolveRecord,
    /// The backend's plan when it was not accepted (the fallback flies).
    rejected: Option<Vec<Control>>,
}

/// One closed-loop mission in progress (module docs).
pub struct Mission {
    scenario: Scenario,
    solver: SolverConfig,
    /// `solver` renamed [`GIVEN_SOLVER`]: the configuration of given controls' rows.
    given: SolverConfig,
    truth: Vec<Vec<[f64; 3]>>,
    models: Models,
    order: Vec<usize>,
    /// The solver's limits, its work limit capped by `planning.max_evaluations`
    /// (the per-step work budget of every solve).
    limits: Limits,
    capture_every: Option<usize>,
    agents: Vec<Agent>,
    /// Drones still flying.
    active: Vec<bool>,
    fused: Vec<Estimate>,
    meas_rng: ChaCha8Rng,
    fault_rng: ChaCha8Rng,
    /// With `detection.identity = "unknown"`: the association's state.
    anonymous: Option<Anonymous>,
    metrics: MetricsAccumulator,
    log: Option<MissionLog>,
    problems: Vec<Problem>,
    /// The step about to run (`0..=steps`).
    step: usize,
    /// The faults and clusters of `step`, once drawn.
    assignment: Option<Assignment>,
    /// The `solves.csv` rows of the last step, recorded or not.
    last_solves: Vec<SolveRecord>,
}

impl Mission {
    /// Sets up a mission: the scenario with the step override applied, one
    /// planner per drone (`opts.planner_override` or the configured one),
    /// the initial cue (true position plus N(0, cue_std²) per axis, zero
    /// velocity, P0) and the seeded streams.
    ///
    /// # Errors
    /// [`SimError`] if the configured backend cannot be built (e.g. its cargo
    /// feature is off) or a replay is shorter than the mission.
    pub fn new(
        loaded: &LoadedScenario,
        solver: &SolverConfig,
        opts: &MissionOptions,
    ) -> Result<Mission, SimError> {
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
        let (motion, velocity_var) = scenario.motion();
        let models = Models {
            uav: UavModel::new(&scenario.uav, dt),
            sensor: Sensor::new(&scenario.camera, &scenario.detection),
            kalman: motion.kalman,
            motion,
            horizon: solver.horizon_for(scenario.horizon()),
            dt,
        };
        let truth = scenario.truth_trajectories(loaded.replay.as_ref());
        let n_targets = scenario.castaways.positions.len();
        let n_agents = scenario.fleet.count as usize;
        let mut agents = Vec::with_capacity(n_agents);
        for i in 0..n_agents {
            let s = scenario.fleet.starts[i];
            let mut planner = match &opts.planner_override {
                Some(make) => PlannerHandle::fixed(make()),
                None => {
                    PlannerHandle::built(solver, &opts.planners, solver.build_in(&opts.planners)?)
                }
            };
            planner.set_seed(scenario.seeds.seed_of(Stream::Planner));
            agents.push(Agent {
                state: [s[0], s[1], s[2], 0.0, 0.0, 0.0],
                plan: None,
                planner,
            });
        }
        let mut fused = initial_cue(&scenario, &truth[0]);
        if let Some(v0) = velocity_var {
            // The `damped` residual of drift-aware: the velocity is the drift
            // the forecast misses, of prior variance σ_p² (estimate::motion).
            for e in fused.iter_mut() {
                for i in 2..4 {
                    for j in 0..4 {
                        e.cov[(i, j)] = 0.0;
                        e.cov[(j, i)] = 0.0;
                    }
                    e.cov[(i, i)] = v0;
                }
            }
        }
        let floor_r2 = models.sensor.sigma(scenario.uav.min_altitude).powi(2);
        let mut metrics =
            MetricsAccumulator::new(n_targets, models.kalman.riccati_floor(floor_r2), dt);
        let anonymous = (!scenario.detection.identity.is_known()).then(|| Anonymous {
            settings: association_settings(&scenario.estimator, scenario.detection.clutter_density),
            clutter_seed: scenario.seeds.seed_of(Stream::Clutter),
            recovery: TrackRecovery::new(n_targets),
            initial_cov: initial_covariance(&scenario),
        });
        if anonymous.is_some() {
            metrics.track_identities();
        }
        let mut log = opts.record.then(MissionLog::default);
        if let Some(l) = log.as_mut() {
            // Every step's rows, reserved once: a crowd's log is the largest
            // buffer of the run (0.67 GB for 10,000 castaways over 600 steps),
            // and growing it by doubling would copy and touch twice as much.
            l.targets
                .reserve_exact(truth.len().saturating_mul(n_targets));
            l.targets
                .extend(target_rows(0, &fused, &truth[0], &vec![0; n_targets]));
        }
        metrics.record_separation(&agents.iter().map(|a| a.state).collect::<Vec<_>>());
        let mut given = solver.clone();
        given.name = GIVEN_SOLVER.into();
        Ok(Mission {
            order: scenario.fleet.planning_order.clone(),
            limits: Limits::of(solver).capped_at(
                scenario
                    .planning
                    .max_evaluations
                    .and_then(|m| u64::try_from(m).ok()),
            ),
            capture_every: opts.capture_every,
            meas_rng: stream_rng(scenario.seeds.seed_of(Stream::Measurement)),
            fault_rng: stream_rng(scenario.seeds.seed_of(Stream::Faults)),
            anonymous,
            active: vec![true; n_agents],
            solver: solver.clone(),
            given,
            truth,
            models,
            agents,
            fused,
            metrics,
            log,
            problems: Vec::new(),
            step: 0,
            assignment: None,
            last_solves: Vec::new(),
            scenario,
        })
    }

    /// The scenario as run (resolved, with the step override applied).
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }
    /// The configured solver.
    pub fn solver(&self) -> &SolverConfig {
        &self.solver
    }
    /// The step about to run: `0` after [`Mission::new`], [`Mission::steps`] at the end.
    pub fn step_index(&self) -> usize {
        self.step
    }
    /// The mission's length in steps.
    pub fn steps(&self) -> usize {
        self.scenario.steps()
    }
    /// Whether every step has run.
    pub fn is_done(&self) -> bool {
        self.step >= self.steps()
    }
    /// The models of the mission (UAV, sensor, filter, horizon K, δt).
    pub fn models(&self) -> &Models {
        &self.models
    }
    /// The drones' states now (a drone that dropped out keeps its last state).
    pub fn agent_states(&self) -> Vec<UavState> {
        self.agents.iter().map(|a| a.state).collect()
    }
    /// Per drone: whether it is still flying (after the faults of the
    /// current step once [`Mission::begin_step`] has drawn them).
    pub fn active(&self) -> &[bool] {
        &self.active
    }
    /// The fused estimates of the targets now.
    pub fn fused(&self) -> &[Estimate] {
        &self.fused
    }
    /// The true target positions at `step` (`0..=steps`).
    pub fn truth(&self, step: usize) -> Option<&[[f64; 3]]> {
        self.truth.get(step).map(|t| t.as_slice())
    }
    /// The metrics accumulated so far.
    pub fn metrics(&self) -> &MetricsAccumulator {
        &self.metrics
    }
    /// The `solves.csv` rows of the last step (one per agent that decided),
    /// kept whether or not the mission records its log.
    pub fn last_solves(&self) -> &[SolveRecord] {
        &self.last_solves
    }
    /// The log so far (when recording).
    pub fn log(&self) -> Option<&MissionLog> {
        self.log.as_ref()
    }

    /// Draws the faults of the current step and clusters and assigns the
    /// targets (once per step: later calls return the same assignment). None
    /// once the mission is done.
    pub fn begin_step(&mut self) -> Option<&Assignment> {
        if self.is_done() {
            return None;
        }
        if self.assignment.is_none() {
            let faults = &self.scenario.faults;
            apply_faults(faults, self.step, &mut self.fault_rng, &mut self.active);
            let states = self.agent_states();
            self.assignment = Some(cluster_and_assign(
                self.step,
                &self.fused,
                &self.models,
                &self.scenario.clustering,
                &states,
                &self.active,
                &self.order,
            ));
        }
        self.assignment.as_ref()
    }

    /// Runs one step of the closed loop with the configured planners (nothing
    /// once the mission is done).
    pub fn step(&mut self) {
        self.step_with(|_, _| Pilot::Planner);
    }

    /// Runs one step, asking `pilot(agent, problem)` who flies each flying
    /// agent, in planning order, given the problem it faces.
    pub fn step_with(&mut self, mut pilot: impl FnMut(usize, &Problem) -> Pilot) {
        if self.begin_step().is_none() {
            return;
        }
        let (decisions, _) = self.plan(&mut pilot, false);
        self.commit(decisions);
    }

    /// What the configured planners decide at this step, agent by agent in
    /// planning order, each against the plans before it; nothing flies and
    /// nothing is recorded. [`Pilot::Proposal`] flies one of them.
    pub fn propose(&mut self) -> Vec<AgentPlan> {
        if self.begin_step().is_none() {
            return Vec::new();
        }
        let (decisions, problems) = self.plan(&mut |_, _| Pilot::Planner, true);
        decisions
            .into_iter()
            .zip(problems)
            .map(|(d, problem)| AgentPlan {
                agent: d.agent,
                problem,
                controls: d.controls,
                states: d.states,
                record: d.record,
                rejected: d.rejected,
            })
            .collect()
    }

    /// Phase "plan": the agents' decisions in planning order, and their
    /// problems when `propose` (otherwise each problem is dropped once
    /// decided, or kept as a capture).
    fn plan(
        &mut self,
        pilot: &mut dyn FnMut(usize, &Problem) -> Pilot,
        propose: bool,
    ) -> (Vec<Decided>, Vec<Problem>) {
        let Some(assignment) = self.assignment.take() else {
            return (Vec::new(), Vec::new());
        };
        let n_agents = self.agents.len();
        let capture = !propose
            && self
                .capture_every
                .is_some_and(|every| every > 0 && self.step.is_multiple_of(every));
        let mut planned: Vec<Option<Vec<[f64; 3]>>> = vec![None; n_agents];
        let mut decisions = Vec::with_capacity(n_agents);
        let mut problems = Vec::new();
        for i in 0..self.order.len() {
            let a = self.order[i];
            if !self.active[a] {
                continue;
            }
            let seen = PlanningState {
                agents: &self.agents,
                active: &self.active,
                planned: &planned,
            };
            let problem = problem_for(
                a,
                self.step,
                &seen,
                &assignment,
                &self.fused,
                &self.models,
                &self.scenario,
            );
            let d = match pilot(a, &problem) {
                Pilot::Planner => self.decide_planned(&problem),
                Pilot::Controls(c) => self.decide_given(&problem, &c),
                Pilot::Proposal(p) if p.problem == problem => Decided {
                    agent: p.agent,
                    controls: p.controls,
                    states: p.states,
                    record: p.record,
                    rejected: p.rejected,
                },
                Pilot::Proposal(p) => self.decide_given(&problem, &p.controls),
            };
            planned[a] = Some(d.states[1..].iter().map(|s| [s[0], s[1], s[2]]).collect());
            if let (false, Some(l)) = (propose, self.log.as_mut()) {
                l.plans.extend(plan_rows(
                    self.step,
                    &problem,
                    &d.controls,
                    &d.states,
                    d.rejected.as_deref(),
                ));
            }
            decisions.push(d);
            if propose {
                problems.push(problem);
            } else if capture {
                self.problems.push(problem);
            }
        }
        self.assignment = Some(assignment);
        (decisions, problems)
    }

    /// The configured planner's decision ([`decide`]).
    fn decide_planned(&mut self, problem: &Problem) -> Decided {
        let a = problem.agent;
        let d = decide(
            &mut self.agents[a],
            problem,
            &self.solver.name,
            &self.limits,
        );
        Decided {
            agent: a,
            controls: d.controls,
            states: d.states,
            record: d.record,
            rejected: d.rejected,
        }
    }

    /// The decision on given controls: [`decide`] with them as the backend.
    fn decide_given(&mut self, problem: &Problem, given: &[Control]) -> Decided {
        let a = problem.agent;
        let controls =
            complete_with_braking(&self.models.uav, &problem.state, given, problem.horizon);
        let own = std::mem::replace(
            &mut self.agents[a].planner,
            PlannerHandle::fixed(Box::new(GivenControls(controls))),
        );
        let d = decide(
            &mut self.agents[a],
            problem,
            &self.given.name,
            &Limits::unlimited(),
        );
        self.agents[a].planner = own;
        Decided {
            agent: a,
            controls: d.controls,
            states: d.states,
            record: d.record,
            rejected: d.rejected,
        }
    }

    /// The rest of the step once every flying agent has decided: record the
    /// solves, fly, sense, fuse, record the estimates.
    fn commit(&mut self, decisions: Vec<Decided>) {
        let Some(assignment) = self.assignment.take() else {
            return;
        };
        let step = self.step;
        let n_agents = self.agents.len();
        let mut controls: Vec<Option<Control>> = vec![None; n_agents];
        self.last_solves.clear();
        for d in decisions {
            self.metrics.record_solve(&d.record);
            self.last_solves.push(d.record.clone());
            if let Some(l) = self.log.as_mut() {
                l.solves.push(d.record);
            }
            controls[d.agent] = Some(d.controls[0]);
            self.agents[d.agent].plan = Some((d.controls, d.states));
        }
        let flights = fly(&mut self.agents, &self.active, &controls, &self.models.uav);
        let flying: Vec<UavState> = flights.iter().map(|f| self.agents[f.agent].state).collect();
        self.metrics.record_separation(&flying);
        self.record_flights(&flights, &assignment);
        let t_next = step + 1;
        let reporting = reporting(&self.scenario.faults, &self.active, step);
        let positions: Vec<[f64; 3]> = self
            .agents
            .iter()
            .map(|a| [a.state[0], a.state[1], a.state[2]])
            .collect();
        let priors = predict(&self.fused, &self.models.motion, step);
        let detections = detect(
            &positions,
            &reporting,
            &self.truth[t_next],
            &self.models.sensor,
            &mut self.meas_rng,
        );
        self.fused = match &mut self.anonymous {
            None => fuse(
                &priors,
                &detections,
                &positions,
                &reporting,
                &self.scenario.estimator,
                &self.models,
            ),
            Some(a) => {
                let false_alarms = clutter(
                    &positions,
                    &reporting,
                    &self.models.sensor,
                    a.settings.clutter_density,
                    a.clutter_seed,
                    t_next,
                );
                let scans = scans(&detections, &false_alarms);
                let owners = self.metrics.track_owners();
                let anonymous = AnonymousScans {
                    scans: &scans,
                    settings: &a.settings,
                    owners: &owners,
                };
                let outcome = fuse_anonymous(
                    &priors,
                    &anonymous,
                    &positions,
                    &reporting,
                    &self.scenario.estimator,
                    &self.models,
                );
                let mut fused = outcome.fused;
                for evidence in &outcome.evidence {
                    a.recovery.update_existence(evidence);
                }
                let restarted =
                    a.recovery
                        .reinitiate(&mut fused, outcome.unexplained, &a.initial_cov);
                let n_false: usize = false_alarms.iter().map(Vec::len).sum();
                self.metrics
                    .record_association(&outcome.stats, n_false, restarted.len());
                fused
            }
        };
        self.record_estimates(t_next, &detections);
        self.step = t_next;
    }

    /// Phase "record" of the flights: the agents' rows (each with its
    /// cluster's first group).
    fn record_flights(&mut self, flights: &[Flight], assignment: &Assignment) {
        if let Some(l) = self.log.as_mut() {
            for f in flights {
                let cluster = assignment.clusters[f.agent].first().copied();
                l.agents.push(agent_row(
                    self.step,
                    f.agent,
                    &f.from,
                    Some(f.control),
                    cluster,
                ));
            }
        }
    }

    /// Phase "record" of the estimates at `t_next`.
    fn record_estimates(&mut self, t_next: usize, detections: &Detections) {
        let truth = &self.truth[t_next];
        self.metrics
            .record_estimates(&self.fused, truth, &detections.counts);
        if let Some(l) = self.log.as_mut() {
            l.measurements.extend(measurement_rows(t_next, detections));
            l.targets
                .extend(target_rows(t_next, &self.fused, truth, &detections.counts));
        }
    }

    /// Ends the mission: the final rows of the flying drones (no control),
    /// the metrics, the log and the captured problems.
    pub fn finish(mut self) -> MissionOutput {
        if let Some(l) = self.log.as_mut() {
            for (i, a) in self.agents.iter().enumerate() {
                if self.active[i] {
                    l.agents.push(agent_row(self.step, i, &a.state, None, None));
                }
            }
        }
        MissionOutput {
            metrics: self.metrics.finish(),
            log: self.log,
            problems: self.problems,
            scenario: self.scenario,
        }
    }
}

/// P0, the covariance of the cue (`estimator.initial_cov`).
fn initial_covariance(scenario: &Scenario) -> Matrix4<f64> {
    Matrix4::from_diagonal(&Vector4::from_row_slice(&scenario.estimator.initial_cov))
}

/// The state of the association (`detection.identity = "unknown"`).
#[derive(Debug, Clone)]
struct Anonymous {
    settings: AssociationSettings,
    /// The `clutter` stream's seed.
    clutter_seed: u64,
    /// The tracks' existence and the last unexplained detections.
    recovery: TrackRecovery,
    /// P0, given to a re-initiated track.
    initial_cov: Matrix4<f64>,
}

/// The initial cue of every target: its true position plus N(0, cue_std²)
/// per axis (stream `cue`), zero velocity, covariance P0.
fn initial_cue(scenario: &Scenario, truth0: &[[f64; 3]]) -> Vec<Estimate> {
    let mut cue_rng = stream_rng(scenario.seeds.seed_of(Stream::Cue));
    let p0 = initial_covariance(scenario);
    let cs = scenario.estimator.cue_std;
    truth0
        .iter()
        .map(|t| {
            let nx: f64 = StandardNormal.sample(&mut cue_rng);
            let ny: f64 = StandardNormal.sample(&mut cue_rng);
            Estimate {
                mean: Vector4::new(t[0] + cs * nx, t[1] + cs * ny, 0.0, 0.0),
                cov: p0,
            }
        })
        .collect()
}
