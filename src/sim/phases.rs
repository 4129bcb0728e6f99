//! The phases of one closed-loop step (the paper's Fig. 3), each a function
//! whose inputs and outputs are its arguments and result:
//!
//! | phase | function | MODEL.md |
//! |---|---|---|
//! | faults | [`apply_faults`], [`reporting`] | README `[faults]` |
//! | cluster and assign | [`cluster_and_assign`] | §6 |
//! | plan (one agent's problem) | [`problem_for`] | §7 |
//! | fly | [`fly`] | §2 |
//! | sense: predict, detect | [`predict`], [`detect`] | §3–§4 |
//! | sense: clutter, scans | [`clutter`], [`scans`] | README "Clutter and data association" |
//! | associate and fuse | [`fuse_anonymous`] | `crate::estimate::association`, §5 |
//! | fuse | [`fuse`] | §5 |
//!
//! The solve of one agent ([`super::decide`]) and the bookkeeping of a step
//! ([`super::Mission`]) call them in this order.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Poisson, StandardNormal};

use super::Agent;
use crate::cluster::{assign_cover_all, assign_groups, cluster_targets, ClusterInput};
use crate::estimate::association::{
    associate, AssociationSettings, AssociationStats, Measurement, Scan, ScanOutcome,
};
use crate::estimate::fusion::covariance_intersection;
use crate::estimate::kalman::{missed_detection, Estimate, KalmanModel};
use crate::estimate::motion::Motion;
use crate::estimate::EstimatorConfig;
use crate::model::camera::Sensor;
use crate::model::uav::{Control, UavModel, UavState};
use crate::problem::{OtherPlan, Problem, TargetPrior};
use crate::rng::{splitmix64, stream_rng};
use crate::scenario::{ClusteringConfig, FaultConfig, FusionMode, Scenario};

/// The models every phase shares, fixed for a mission.
#[derive(Debug, Clone)]
pub struct Models {
    pub uav: UavModel,
    pub sensor: Sensor,
    /// The filter's linear model (`motion.kalman`): the covariance recursion
    /// and the update.
    pub kalman: KalmanModel,
    /// The prediction of the means: `kalman`, plus the forecast drift with
    /// `drift-aware` ([`crate::estimate::motion`]).
    pub motion: Motion,
    /// Planning horizon K.
    pub horizon: usize,
    /// δt (s).
    pub dt: f64,
}

/// Faults at the start of step `step`: the scheduled dropouts of that step,
/// then one draw per drone from the `faults` stream (flying or not, so every
/// mission on a seed sees the same draws). A dropped drone stays where it
/// left and takes no further part.
pub fn apply_faults(faults: &FaultConfig, step: usize, rng: &mut ChaCha8Rng, active: &mut [bool]) {
    for d in &faults.dropouts {
        if d.step as usize == step {
            active[d.agent] = false;
        }
    }
    if faults.dropout_probability > 0.0 {
        for flying in active.iter_mut() {
            let draw: f64 = rng.random();
            if draw < faults.dropout_probability {
                *flying = false;
            }
        }
    }
}

/// Per drone: whether its detections (and misses) of step `step + 1` reach
/// the fusion: it is flying and no `comm_loss` span covers that step.
pub fn reporting(faults: &FaultConfig, active: &[bool], step: usize) -> Vec<bool> {
    (0..active.len())
        .map(|i| {
            active[i]
                && !faults
                    .comm_loss
                    .iter()
                    .any(|c| c.agent == i && (c.from as usize..c.to as usize).contains(&(step + 1)))
        })
        .collect()
}

/// The outcome of clustering and assignment at one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// Target groups (indices of targets).
    pub groups: Vec<Vec<usize>>,
    /// Per agent: the groups of its cluster, its own first (none for a drone
    /// that dropped out: the others re-cluster without it).
    pub clusters: Vec<Vec<usize>>,
}

impl Assignment {
    /// The targets agent `a` plans for: the members of its cluster's groups
    /// (ascending when the cluster holds more than one group).
    pub fn targets_of(&self, a: usize) -> Vec<usize> {
        let mut members: Vec<usize> = self.clusters[a]
            .iter()
            .filter_map(|&g| self.groups.get(g))
            .flatten()
            .copied()
            .collect();
        if self.clusters[a].len() > 1 {
            members.sort_unstable();
        }
        members
    }
}

/// Clusters the targets from the fused estimates and their `K`-step
/// predictions from step `step`, and assigns groups to the flying drones in
/// planning order (MODEL.md §6; every agent holds the same fused estimates).
pub fn cluster_and_assign(
    step: usize,
    fused: &[Estimate],
    models: &Models,
    clustering: &ClusteringConfig,
    positions: &[UavState],
    active: &[bool],
    order: &[usize],
) -> Assignment {
    let n_agents = active.len();
    let inputs: Vec<ClusterInput> = fused
        .iter()
        .map(|e| {
            let mut m = e.mean;
            for k in 0..models.horizon {
                m = models.motion.predict_mean(&m, step + k);
            }
            ClusterInput {
                current: [e.mean[0], e.mean[1]],
                predicted: [m[0], m[1]],
            }
        })
        .collect();
    let groups = cluster_targets(&inputs, clustering.distance, clustering.angle_deg);
    // `fleet[r]`: the r-th drone still flying; `sub_order`: the planning order by r.
    let fleet: Vec<usize> = (0..n_agents).filter(|&a| active[a]).collect();
    let sub_order: Vec<usize> = order
        .iter()
        .filter(|&&a| active[a])
        .map(|&a| fleet.iter().position(|&f| f == a).unwrap_or(0))
        .collect();
    let agent_xy: Vec<[f64; 2]> = fleet
        .iter()
        .map(|&a| [positions[a][0], positions[a][1]])
        .collect();
    let sub_clusters: Vec<Vec<usize>> = if fleet.is_empty() {
        Vec::new()
    } else if clustering.cover_all {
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
    Assignment { groups, clusters }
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

/// What the agents before `a` in the planning order have decided this step.
pub(super) struct PlanningState<'s> {
    pub(super) agents: &'s [Agent],
    pub(super) active: &'s [bool],
    /// `planned[i]`: agent i's new positions at steps `1..=K`, once it planned.
    pub(super) planned: &'s [Option<Vec<[f64; 3]>>],
}

/// The MPC problem agent `a` faces at `step` (MODEL.md §7): its state, the
/// fused estimates of its cluster's targets, and the other flying agents'
/// positions: the newest plans of the agents before it in the planning
/// order, the previous plans shifted one step of the agents after it; the
/// objective's measurement-origin model from `planning.objective`,
/// `detection.clutter_density` and `estimator.gate_probability`.
pub(super) fn problem_for(
    a: usize,
    step: usize,
    seen: &PlanningState<'_>,
    assignment: &Assignment,
    fused: &[Estimate],
    models: &Models,
    scenario: &Scenario,
) -> Problem {
    let planning = &scenario.planning;
    let k_max = models.horizon;
    let others: Vec<OtherPlan> = (0..seen.agents.len())
        .filter(|&i| i != a && seen.active[i])
        .map(|i| OtherPlan {
            agent: i,
            positions: seen.planned[i]
                .clone()
                .unwrap_or_else(|| shifted_positions(&seen.agents[i], k_max, models.dt)),
        })
        .collect();
    let targets: Vec<TargetPrior> = assignment
        .targets_of(a)
        .iter()
        .map(|&j| TargetPrior {
            drift: models.motion.displacements(&fused[j].mean, step, k_max),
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
    let agent = &seen.agents[a];
    let warm_start = agent.plan.as_ref().map(|(c, _)| {
        let mut w: Vec<Control> = c.iter().skip(1).copied().collect();
        w.resize(k_max, [0.0; 3]);
        w
    });
    Problem {
        agent: a,
        step,
        horizon: k_max,
        uav: models.uav,
        sensor: models.sensor,
        kalman: models.kalman,
        noise_scale: planning.noise_scale,
        collision_distance: planning.collision_distance,
        state: agent.state,
        targets,
        others,
        warm_start,
        visibility: planning.visibility,
        objective: planning.objective,
        clutter_density: scenario.detection.clutter_density,
        gate_probability: scenario.estimator.gate_probability,
    }
}

/// One drone's flight of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flight {
    pub agent: usize,
    /// The state before the step.
    pub from: UavState,
    /// The control applied.
    pub control: Control,
}

/// Every flying drone applies its first control (`controls[i]`; none holds
/// zero acceleration), in agent order.
pub(super) fn fly(
    agents: &mut [Agent],
    active: &[bool],
    controls: &[Option<Control>],
    uav: &UavModel,
) -> Vec<Flight> {
    let mut flights = Vec::with_capacity(agents.len());
    for (i, agent) in agents.iter_mut().enumerate() {
        if !active[i] {
            continue;
        }
        let u = controls[i].unwrap_or([0.0; 3]);
        flights.push(Flight {
            agent: i,
            from: agent.state,
            control: u,
        });
        agent.state = uav.step(&agent.state, &u);
    }
    flights
}

/// The one-step predictions of the fused estimates from step `step`
/// (MODEL.md §5; with the forecast drift for `drift-aware`).
pub fn predict(fused: &[Estimate], motion: &Motion, step: usize) -> Vec<Estimate> {
    fused.iter().map(|e| motion.predict(e, step)).collect()
}

/// One detection: agent, measured position, noise σ.
pub type Detection = (usize, [f64; 2], f64);

/// What the cameras report at one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Detections {
    /// Per target: its detections, in agent order.
    pub per_target: Vec<Vec<Detection>>,
    /// Per target: the number of agents that detected it.
    pub counts: Vec<usize>,
}

/// Every drone looks at every target at its new position (MODEL.md §4): a
/// detection with probability `p(z)` inside the footprint, measured with
/// `σ(z)` noise. The measurement stream draws a detection uniform and two
/// noise normals for every (agent, target), seen or not, so that two
/// planners on the same seed face the same noise (common random numbers); a
/// drone that does not report (`reporting`) never delivers a detection.
pub fn detect(
    positions: &[[f64; 3]],
    reporting: &[bool],
    truth: &[[f64; 3]],
    sensor: &Sensor,
    rng: &mut ChaCha8Rng,
) -> Detections {
    let n_targets = truth.len();
    let mut counts = vec![0usize; n_targets];
    let mut per_target: Vec<Vec<Detection>> = vec![Vec::new(); n_targets];
    for (i, &pos) in positions.iter().enumerate() {
        let sigma = sensor.sigma(pos[2]);
        let p_det = sensor.p_detect(pos[2]);
        for j in 0..n_targets {
            let draw: f64 = rng.random();
            let n1: f64 = StandardNormal.sample(rng);
            let n2: f64 = StandardNormal.sample(rng);
            let tp = truth[j];
            if reporting[i] && sensor.in_view(pos, [tp[0], tp[1]]) && draw < p_det {
                let y = [tp[0] + sigma * n1, tp[1] + sigma * n2];
                counts[j] += 1;
                per_target[j].push((i, y, sigma));
            }
        }
    }
    Detections { per_target, counts }
}

/// The fused estimate of every target after the step's detections (MODEL.md
/// §5): covariance intersection of the agents' local updates, or a central
/// sequential update; with negative information, a reporting agent that did
/// not see a target contributes its missed-detection update.
pub fn fuse(
    priors: &[Estimate],
    detections: &Detections,
    positions: &[[f64; 3]],
    reporting: &[bool],
    estimator: &EstimatorConfig,
    models: &Models,
) -> Vec<Estimate> {
    let n_agents = positions.len();
    let kalman = &models.kalman;
    let negative = estimator.negative_information;
    let missed = |i: usize, e: &Estimate| missed_by(i, e, positions, &models.sensor);
    let mut fused = Vec::with_capacity(priors.len());
    for (j, prior) in priors.iter().enumerate() {
        let measurements = &detections.per_target[j];
        let mut seen = vec![false; n_agents];
        for &(i, _, _) in measurements {
            seen[i] = true;
        }
        fused.push(match estimator.fusion {
            FusionMode::Ci => {
                let updates = measurements
                    .iter()
                    .map(|&(_, y, s)| kalman.update(prior, y, s * s))
                    .collect();
                intersect_locals(prior, updates, &seen, reporting, negative, &missed)
            }
            FusionMode::Centralized => {
                let mut e = *prior;
                if negative {
                    for i in (0..n_agents).filter(|&i| !seen[i] && reporting[i]) {
                        e = missed(i, &e);
                    }
                }
                measurements
                    .iter()
                    .fold(e, |e, &(_, y, s)| kalman.update(&e, y, s * s))
            }
        });
    }
    fused
}

/// The estimate of a target after agent `i`'s missed detection
/// ([`missed_detection`] from its camera).
fn missed_by(i: usize, e: &Estimate, positions: &[[f64; 3]], sensor: &Sensor) -> Estimate {
    let pos = positions[i];
    missed_detection(e, pos, sensor.half_extent(pos[2]), sensor.p_detect(pos[2]))
}

/// Covariance intersection of one target's local estimates: the updates of
/// the agents that saw it (`updates`, in agent order), then, for the
/// reporting agents that did not, the prior after each one's miss (negative
/// information) or the prior once; the prediction alone when no drone reports.
fn intersect_locals(
    prior: &Estimate,
    mut locals: Vec<Estimate>,
    seen: &[bool],
    reporting: &[bool],
    negative: bool,
    missed: &dyn Fn(usize, &Estimate) -> Estimate,
) -> Estimate {
    let unseen = (0..seen.len()).filter(|&i| !seen[i] && reporting[i]);
    if negative {
        for i in unseen {
            locals.push(missed(i, prior));
        }
    } else if unseen.count() > 0 {
        locals.push(*prior);
    }
    if locals.is_empty() {
        locals.push(*prior);
    }
    covariance_intersection(&locals)
}

/// The false alarms of one step (`detection.clutter_density` λ): for each
/// reporting drone, a Poisson number with mean `λ·(2l_x)(2l_y)` (at most
/// [`MAX_CLUTTER_POINTS`]) of points uniform in its footprint. Each drone's
/// draws come from a generator of their own, seeded by the `clutter`
/// stream's seed, the step and the drone: one drone's altitude changes no
/// other drone's clutter, and clutter moves no draw of another stream.
pub fn clutter(
    positions: &[[f64; 3]],
    reporting: &[bool],
    sensor: &Sensor,
    density: f64,
    seed: u64,
    step: usize,
) -> Vec<Vec<[f64; 2]>> {
    positions
        .iter()
        .enumerate()
        .map(|(i, pos)| {
            if !reporting[i] || density <= 0.0 {
                return Vec::new();
            }
            let (lx, ly) = sensor.half_extent(pos[2]);
            let mean = density * 4.0 * lx * ly;
            let mut rng = stream_rng(splitmix64(
                seed ^ splitmix64(((step as u64) << 20) ^ i as u64),
            ));
            let count = match Poisson::new(mean) {
                Ok(p) => (p.sample(&mut rng) as usize).min(MAX_CLUTTER_POINTS),
                Err(_) => 0,
            };
            (0..count)
                .map(|_| {
                    let (u, v): (f64, f64) = (rng.random(), rng.random());
                    [pos[0] + lx * (2.0 * u - 1.0), pos[1] + ly * (2.0 * v - 1.0)]
                })
                .collect()
        })
        .collect()
}

/// The most false alarms one drone reports in one frame (a cap on the
/// Poisson draw, met only by extreme densities at high altitude).
pub const MAX_CLUTTER_POINTS: usize = 10_000;

/// Each drone's anonymous scan: its detections of castaways and its false
/// alarms, ordered by position (x, then y), which carries no identity.
pub fn scans(detections: &Detections, clutter: &[Vec<[f64; 2]>]) -> Vec<Vec<Measurement>> {
    let mut out: Vec<Vec<Measurement>> = clutter
        .iter()
        .map(|points| {
            points
                .iter()
                .map(|&y| Measurement { y, origin: None })
                .collect()
        })
        .collect();
    for (j, dets) in detections.per_target.iter().enumerate() {
        for &(i, y, _) in dets {
            out[i].push(Measurement { y, origin: Some(j) });
        }
    }
    for scan in &mut out {
        scan.sort_by(|a, b| a.y[0].total_cmp(&b.y[0]).then(a.y[1].total_cmp(&b.y[1])));
    }
    out
}

/// The association settings of a mission.
pub fn association_settings(
    estimator: &EstimatorConfig,
    clutter_density: f64,
) -> AssociationSettings {
    AssociationSettings {
        method: estimator.association,
        gate_probability: estimator.gate_probability,
        clutter_density,
        max_hypotheses: estimator.max_hypotheses.max(1) as u64,
        negative_information: estimator.negative_information,
    }
}

/// What [`fuse_anonymous`] associates: each drone's scan, the settings,
/// and the castaway each track is on ([`crate::mot::IdentityTracker::owners`],
/// for the wrong-association share only).
#[derive(Debug, Clone, Copy)]
pub struct AnonymousScans<'a> {
    pub scans: &'a [Vec<Measurement>],
    pub settings: &'a AssociationSettings,
    pub owners: &'a [usize],
}

/// The outcome of [`fuse_anonymous`].
#[derive(Debug, Clone)]
pub struct AnonymousFusion {
    /// The fused estimates.
    pub fused: Vec<Estimate>,
    /// The association counters of every scan.
    pub stats: AssociationStats,
    /// Per reporting drone (in agent order), IPDA's existence evidence of
    /// each track ([`crate::estimate::recovery`]).
    pub evidence: Vec<Vec<f64>>,
    /// The detections in no track's gate, drone by drone in scan order.
    pub unexplained: Vec<[f64; 2]>,
}

/// The fused estimates after anonymous scans (`detection.identity =
/// "unknown"`): each reporting drone associates its scan with the tracks
/// ([`crate::estimate::association`]), then the fusion runs as with known
/// identities. With covariance intersection every drone associates against
/// the predicted tracks and a drone with no update of a track counts as not
/// having seen it; with the central filter the drones' scans are associated
/// and applied one after the other, in agent order, each against the tracks
/// the previous left (with negative information, a drone with no update of
/// a track applies its miss).
pub fn fuse_anonymous(
    priors: &[Estimate],
    anonymous: &AnonymousScans,
    positions: &[[f64; 3]],
    reporting: &[bool],
    estimator: &EstimatorConfig,
    models: &Models,
) -> AnonymousFusion {
    let AnonymousScans {
        scans,
        settings,
        owners,
    } = *anonymous;
    let sensor = &models.sensor;
    let scan_of = |i: usize| {
        let pos = positions[i];
        Scan {
            camera: pos,
            half: sensor.half_extent(pos[2]),
            p_detect: sensor.p_detect(pos[2]),
            sigma: sensor.sigma(pos[2]),
            measurements: &scans[i],
        }
    };
    let missed = |i: usize, e: &Estimate| missed_by(i, e, positions, sensor);
    let negative = estimator.negative_information;
    let mut stats = AssociationStats::default();
    let mut evidence = Vec::new();
    let mut unexplained = Vec::new();
    let mut keep = |i: usize, o: &ScanOutcome| {
        stats.add(&o.stats);
        evidence.push(o.existence_evidence.clone());
        unexplained.extend(o.unexplained.iter().map(|&m| scans[i][m].y));
    };
    let reporters: Vec<usize> = (0..positions.len()).filter(|&i| reporting[i]).collect();
    match estimator.fusion {
        FusionMode::Ci => {
            let outcomes: Vec<(usize, ScanOutcome)> = reporters
                .iter()
                .map(|&i| {
                    (
                        i,
                        associate(priors, &scan_of(i), &models.kalman, settings, owners),
                    )
                })
                .collect();
            for (i, o) in &outcomes {
                keep(*i, o);
            }
            let fused = priors
                .iter()
                .enumerate()
                .map(|(j, prior)| {
                    let mut seen = vec![false; positions.len()];
                    let mut updates = Vec::new();
                    for (i, o) in &outcomes {
                        if let Some(e) = o.tracks[j] {
                            seen[*i] = true;
                            updates.push(e);
                        }
                    }
                    intersect_locals(prior, updates, &seen, reporting, negative, &missed)
                })
                .collect();
            AnonymousFusion {
                fused,
                stats,
                evidence,
                unexplained,
            }
        }
        FusionMode::Centralized => {
            let mut tracks = priors.to_vec();
            for &i in &reporters {
                let o = associate(&tracks, &scan_of(i), &models.kalman, settings, owners);
                keep(i, &o);
                for (j, updated) in o.tracks.into_iter().enumerate() {
                    match updated {
                        Some(e) => tracks[j] = e,
                        None if negative => tracks[j] = missed(i, &tracks[j]),
                        None => {}
                    }
                }
            }
            AnonymousFusion {
                fused: tracks,
                stats,
                evidence,
                unexplained,
            }
        }
    }
}
