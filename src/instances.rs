//! Frozen instances: MPC problems (paper eq. 8–13, MODEL.md §7) met in closed
//! loop, saved as versioned JSON so that every backend can be compared on the
//! very same problems, with the exact lattice optimum (MODEL.md §8) stored
//! alongside as ground truth.
//!
//! An instance file is one JSON object:
//!
//! ```text
//! { "schema_version": PROBLEM_SCHEMA_VERSION, "castaway_version": "…", "id": "…",
//!   "source":  { "scenario", "step", "agent", "seed", "planner" },
//!   "tags":    { "castaways", "agents", "horizon", "layout", "target_spread_m",
//!                "footprint_m", "overlapping_agents" },
//!   "problem": { … crate::problem::Problem … },
//!   "optimum": { "objective", "controls", "solver", "nodes", "observations" } | null }
//! ```
//!
//! **Tags.** `castaways` is the number `C` of targets in the problem (the
//! agent's cluster), `agents` the fleet size `N` (the planning agent and its
//! `N − 1` others), `horizon` the `K` of the problem. `layout` is `dense` when a
//! single camera footprint at the agent's current altitude (`2·l_x × 2·l_y`,
//! MODEL.md §4) can hold the predicted positions of all `C` targets at step `K`
//! (their bounding box fits), `sparse` otherwise; a single target is therefore
//! always `dense`. `target_spread_m` is the largest pairwise distance of those
//! predicted positions, `footprint_m` the footprint's full extents, and
//! `overlapping_agents` the number of other agents whose footprint at step 1
//! overlaps the planning agent's (they compete for the same targets).
//!
//! **Extraction** ([`extract`]) flies a closed-loop mission ([`run_mission`])
//! and captures the problems met at steps that are multiples of `every`. By
//! default it keeps one problem per captured step, from agent `order[i mod N]`
//! at the `i`-th captured step (so a large fleet does not crowd the library),
//! and drops problems without targets. Everything is seeded and the planners
//! used are deterministic, so two extractions write byte-identical files.
//!
//! **Loading** ([`Instance::from_json_str`]) refuses a newer schema version,
//! broken JSON, unknown fields and inconsistent tags, naming the file and the
//! field ([`ScenarioError`]).

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::files::{write_atomic, OutputError};
use crate::model::uav::Control;
use crate::planners::exhaustive::Exhaustive;
use crate::planners::lattice::LatticeSettings;
use crate::planners::{Limits, Planner, SolverConfig};
use crate::problem::{Evaluator, Problem, PROBLEM_SCHEMA_VERSION};
use crate::scenario::{LoadedScenario, ScenarioError};
use crate::sim::{run_mission, MissionOptions, SimError};
use crate::verdict::{verified_solve, VerifiedStatus};

/// Where an instance came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InstanceSource {
    /// Scenario name.
    pub scenario: String,
    /// Mission step τ.
    pub step: usize,
    /// Planning agent.
    pub agent: usize,
    /// The scenario's master seed.
    pub seed: u64,
    /// The solver configuration that flew the mission.
    pub planner: String,
}

/// How the targets of a problem lie relative to one camera footprint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// One footprint at the current altitude cannot hold every target at step K.
    Sparse,
    /// One footprint at the current altitude can hold every target at step K.
    Dense,
}

impl Layout {
    pub fn as_str(self) -> &'static str {
        match self {
            Layout::Sparse => "sparse",
            Layout::Dense => "dense",
        }
    }
}

/// Descriptive tags of an instance (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InstanceTags {
    /// Targets in the problem, C.
    pub castaways: usize,
    /// Agents in the fleet, N.
    pub agents: usize,
    /// Horizon K.
    pub horizon: usize,
    pub layout: Layout,
    /// Largest pairwise distance of the predicted target positions at step K (m).
    pub target_spread_m: f64,
    /// Full extents `[2·l_x, 2·l_y]` of the footprint at the agent's altitude (m).
    pub footprint_m: [f64; 2],
    /// Other agents whose footprint at step 1 overlaps the agent's.
    pub overlapping_agents: usize,
}

/// The stored optimum of an instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Optimum {
    /// True objective J of `controls` (by the evaluator).
    pub objective: f64,
    pub controls: Vec<Control>,
    /// The exact backend that proved it (`exhaustive`, or `bnb`).
    pub solver: String,
    /// Nodes that backend evaluated.
    pub nodes: u64,
    /// (target, step) pairs the optimal plan observes; 0 means every plan ties.
    pub observations: usize,
}

/// One frozen instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Instance {
    pub schema_version: u32,
    pub castaway_version: String,
    /// The code fingerprint of the build that extracted the instance and
    /// computed its optimum ([`crate::fingerprint`]); absent in instances
    /// extracted before fingerprints were recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub code_hash: Option<String>,
    pub id: String,
    pub source: InstanceSource,
    pub tags: InstanceTags,
    pub problem: Problem,
    pub optimum: Option<Optimum>,
}

const TOP_FIELDS: &[&str] = &[
    "schema_version",
    "castaway_version",
    "code_hash",
    "id",
    "source",
    "tags",
    "problem",
    "optimum",
];

impl Instance {
    /// Parses an instance; `file` is used in messages only.
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] for text that is not JSON;
    /// [`ScenarioError::Invalid`] naming the field for a missing, unknown or
    /// mistyped field, a schema version this castaway does not read, or tags
    /// that contradict the problem.
    pub fn from_json_str(text: &str, file: &str) -> Result<Instance, ScenarioError> {
        let value: Value = serde_json::from_str(text).map_err(|e| ScenarioError::Parse {
            file: file.to_string(),
            message: format!("not valid JSON: {e}"),
        })?;
        let Value::Object(obj) = value else {
            return Err(ScenarioError::invalid(
                file,
                "(top level)",
                "an instance must be a JSON object",
            ));
        };
        let version = obj.get("schema_version").ok_or_else(|| {
            ScenarioError::invalid(file, "schema_version", "missing (every instance has one)")
        })?;
        let v = version.as_u64().ok_or_else(|| {
            ScenarioError::invalid(
                file,
                "schema_version",
                format!("{version} is not a non-negative integer"),
            )
        })?;
        if v > u64::from(PROBLEM_SCHEMA_VERSION) {
            return Err(ScenarioError::invalid(
                file,
                "schema_version",
                format!(
                    "version {v} is newer than castaway {} reads (schema version {}); \
                     upgrade castaway or regenerate the instance",
                    env!("CARGO_PKG_VERSION"),
                    PROBLEM_SCHEMA_VERSION
                ),
            ));
        }
        if v == 0 {
            return Err(ScenarioError::invalid(
                file,
                "schema_version",
                "version 0 does not exist (versions start at 1)",
            ));
        }
        if let Some(k) = obj.keys().find(|k| !TOP_FIELDS.contains(&k.as_str())) {
            return Err(ScenarioError::invalid(
                file,
                k,
                format!("unknown field (expected one of {})", TOP_FIELDS.join(", ")),
            ));
        }
        let instance = Instance {
            schema_version: v as u32,
            castaway_version: field(&obj, "castaway_version", "", file)?,
            code_hash: match obj.get("code_hash") {
                None | Some(Value::Null) => None,
                Some(_) => Some(field(&obj, "code_hash", "", file)?),
            },
            id: field(&obj, "id", "", file)?,
            source: field(&obj, "source", "", file)?,
            tags: field(&obj, "tags", "", file)?,
            problem: problem_field(&obj, file)?,
            optimum: match obj.get("optimum") {
                None | Some(Value::Null) => None,
                Some(_) => Some(field(&obj, "optimum", "", file)?),
            },
        };
        instance.check(file)?;
        Ok(instance)
    }

    /// Checks the problem and that the tags and optimum agree with it.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the first inconsistent field.
    pub fn check(&self, file: &str) -> Result<(), ScenarioError> {
        let p = &self.problem;
        p.check(file)?;
        p.validate()
            .map_err(|e| ScenarioError::invalid(file, "problem", e.to_string()))?;
        if self.id.is_empty() {
            return Err(ScenarioError::invalid(file, "id", "must not be empty"));
        }
        let t = &self.tags;
        let mismatch = |field: &str, tag: usize, actual: usize| {
            ScenarioError::invalid(
                file,
                field,
                format!("is {tag} but the problem has {actual}"),
            )
        };
        if t.horizon != p.horizon {
            return Err(mismatch("tags.horizon", t.horizon, p.horizon));
        }
        if t.castaways != p.targets.len() {
            return Err(mismatch("tags.castaways", t.castaways, p.targets.len()));
        }
        if t.agents != p.others.len() + 1 {
            return Err(mismatch("tags.agents", t.agents, p.others.len() + 1));
        }
        if let Some(o) = &self.optimum {
            if o.controls.len() != p.horizon {
                return Err(mismatch("optimum.controls", o.controls.len(), p.horizon));
            }
            if !o.objective.is_finite() {
                return Err(ScenarioError::invalid(
                    file,
                    "optimum.objective",
                    format!("{} is not a finite number", o.objective),
                ));
            }
        }
        Ok(())
    }

    /// Loads an instance file.
    ///
    /// # Errors
    /// An unreadable file, or see [`Instance::from_json_str`].
    pub fn load(path: &Path) -> Result<Instance, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            file: file.clone(),
            source,
        })?;
        Instance::from_json_str(&text, &file)
    }

    /// The instance as pretty-printed JSON with a final newline.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self)
            .unwrap_or_else(|e| format!("{{\"error\": \"cannot serialise: {e}\"}}"));
        s.push('\n');
        s
    }

    /// Writes the instance to `path` atomically.
    ///
    /// # Errors
    /// I/O errors, naming the file.
    pub fn save(&self, path: &Path) -> Result<(), OutputError> {
        write_atomic(path, self.to_json().as_bytes())
    }

    /// The file name of this instance in a library folder.
    pub fn file_name(&self) -> String {
        format!("{}.json", self.id)
    }
}

fn field<T: DeserializeOwned>(
    obj: &Map<String, Value>,
    key: &str,
    prefix: &str,
    file: &str,
) -> Result<T, ScenarioError> {
    let name = format!("{prefix}{key}");
    let v = obj
        .get(key)
        .ok_or_else(|| ScenarioError::invalid(file, &name, "missing"))?;
    T::deserialize(v).map_err(|e| ScenarioError::invalid(file, &name, e.to_string()))
}

/// Deserialises `problem`, naming the sub-field at fault when it does not parse.
fn problem_field(obj: &Map<String, Value>, file: &str) -> Result<Problem, ScenarioError> {
    let v = obj
        .get("problem")
        .ok_or_else(|| ScenarioError::invalid(file, "problem", "missing"))?;
    match Problem::deserialize(v) {
        Ok(p) => {
            if let Value::Object(m) = v {
                if let Some(k) = m.keys().find(|k| !PROBLEM_FIELDS.contains(&k.as_str())) {
                    return Err(ScenarioError::invalid(
                        file,
                        &format!("problem.{k}"),
                        format!(
                            "unknown field (expected one of {})",
                            PROBLEM_FIELDS.join(", ")
                        ),
                    ));
                }
            }
            Ok(p)
        }
        Err(whole) => {
            let Value::Object(m) = v else {
                return Err(ScenarioError::invalid(file, "problem", whole.to_string()));
            };
            for key in PROBLEM_FIELDS {
                if let Some(e) = problem_subfield_error(m, key, file) {
                    return Err(e);
                }
            }
            Err(ScenarioError::invalid(file, "problem", whole.to_string()))
        }
    }
}

/// The fields of [`Problem`], in declaration order.
const PROBLEM_FIELDS: &[&str] = &[
    "agent",
    "step",
    "horizon",
    "uav",
    "sensor",
    "kalman",
    "noise_scale",
    "collision_distance",
    "state",
    "targets",
    "others",
    "warm_start",
    "visibility",
    "objective",
    "clutter_density",
    "gate_probability",
];

fn problem_subfield_error(m: &Map<String, Value>, key: &str, file: &str) -> Option<ScenarioError> {
    use crate::estimate::kalman::KalmanModel;
    use crate::model::camera::Sensor;
    use crate::model::uav::{UavModel, UavState};
    use crate::problem::{OtherPlan, TargetPrior};
    fn check<T: DeserializeOwned>(
        m: &Map<String, Value>,
        key: &str,
        file: &str,
    ) -> Option<ScenarioError> {
        field::<T>(m, key, "problem.", file).err()
    }
    /// Arrays of records: name the element at fault.
    fn check_items<T: DeserializeOwned>(
        m: &Map<String, Value>,
        key: &str,
        file: &str,
    ) -> Option<ScenarioError> {
        match m.get(key) {
            Some(Value::Array(items)) => items.iter().enumerate().find_map(|(i, item)| {
                T::deserialize(item).err().map(|e| {
                    ScenarioError::invalid(file, &format!("problem.{key}[{i}]"), e.to_string())
                })
            }),
            _ => check::<Vec<T>>(m, key, file),
        }
    }
    match key {
        "agent" | "step" | "horizon" => check::<usize>(m, key, file),
        "uav" => check::<UavModel>(m, key, file),
        "sensor" => check::<Sensor>(m, key, file),
        "kalman" => check::<KalmanModel>(m, key, file),
        "noise_scale" | "collision_distance" => check::<f64>(m, key, file),
        "state" => check::<UavState>(m, key, file),
        "targets" => check_items::<TargetPrior>(m, key, file),
        "others" => check_items::<OtherPlan>(m, key, file),
        "warm_start" => match m.get(key) {
            None | Some(Value::Null) => None,
            Some(_) => check::<Vec<Control>>(m, key, file),
        },
        "visibility" => match m.get(key) {
            None => None,
            Some(_) => check::<crate::problem::Visibility>(m, key, file),
        },
        "objective" => match m.get(key) {
            None => None,
            Some(_) => check::<crate::problem::Objective>(m, key, file),
        },
        "clutter_density" | "gate_probability" => match m.get(key) {
            None => None,
            Some(_) => check::<f64>(m, key, file),
        },
        _ => None,
    }
}

/// Relative tolerance of "J equals the stored optimum".
pub const CORRECT_TOL: f64 = 1e-9;

/// The seed of a planner's draws on an instance: the `planner` stream of the
/// mission it was frozen from (its master seed), as in closed loop.
pub fn instance_planner_seed(instance: &Instance) -> u64 {
    crate::rng::derive_seed(instance.source.seed, crate::rng::Stream::Planner.name())
}

/// Computes the descriptive tags of a problem (see the module docs).
///
/// # Errors
/// A structurally invalid problem.
pub fn tags(problem: &Problem) -> Result<InstanceTags, crate::problem::ProblemError> {
    let ev = Evaluator::new(problem)?;
    let k = problem.horizon;
    let c = problem.targets.len();
    let pts: Vec<[f64; 2]> = (0..c).map(|j| ev.predicted_mean(k, j)).collect();
    let mut spread: f64 = 0.0;
    for (i, a) in pts.iter().enumerate() {
        for b in &pts[..i] {
            spread = spread.max((a[0] - b[0]).hypot(a[1] - b[1]));
        }
    }
    let z = problem.state[2];
    let (lx, ly) = problem.sensor.half_extent(z);
    let (bx, by) = if pts.is_empty() {
        (0.0, 0.0)
    } else {
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in &pts {
            x0 = x0.min(p[0]);
            x1 = x1.max(p[0]);
            y0 = y0.min(p[1]);
            y1 = y1.max(p[1]);
        }
        (x1 - x0, y1 - y0)
    };
    let layout = if bx <= 2.0 * lx && by <= 2.0 * ly {
        Layout::Dense
    } else {
        Layout::Sparse
    };
    let dt = problem.uav.dt;
    let s = problem.state;
    let own = [s[0] + dt * s[3], s[1] + dt * s[4], s[2] + dt * s[5]];
    let (olx, oly) = problem.sensor.half_extent(own[2]);
    let overlapping_agents = problem
        .others
        .iter()
        .filter(|o| {
            let q = o.positions[0];
            let (qlx, qly) = problem.sensor.half_extent(q[2]);
            (q[0] - own[0]).abs() <= olx + qlx && (q[1] - own[1]).abs() <= oly + qly
        })
        .count();
    Ok(InstanceTags {
        castaways: c,
        agents: problem.others.len() + 1,
        horizon: k,
        layout,
        target_spread_m: spread,
        footprint_m: [2.0 * lx, 2.0 * ly],
        overlapping_agents,
    })
}

/// The exact lattice optimum of a problem by exhaustive enumeration (3 levels,
/// no time limit), re-scored by the evaluator.
///
/// # Errors
/// A structurally invalid problem, or a problem without a feasible lattice plan.
pub fn exhaustive_optimum(problem: &Problem) -> Result<Optimum, String> {
    let mut ex = Exhaustive::new(LatticeSettings::default());
    optimum_by(&mut ex, "exhaustive", problem)
}

/// The optimum claimed by an exact `planner`, accepted only if its verified
/// status ([`crate::verdict::verified_solve`]) is `optimal`.
///
/// # Errors
/// The backend fails, does not claim optimality, or its plan is infeasible.
pub fn optimum_by(
    planner: &mut dyn Planner,
    solver: &str,
    problem: &Problem,
) -> Result<Optimum, String> {
    let solve = verified_solve(planner, problem, &Limits::unlimited());
    let (Some(plan), Some(e)) = (&solve.plan, &solve.evaluation) else {
        return Err(format!(
            "{solver} returned no plan: {}",
            solve.error.as_deref().unwrap_or("no reason given")
        ));
    };
    match solve.status {
        VerifiedStatus::Optimal => Ok(Optimum {
            objective: e.objective,
            controls: plan.controls.clone(),
            solver: solver.to_string(),
            nodes: plan.stats.nodes,
            observations: e.observations,
        }),
        VerifiedStatus::ClaimedOptimalInfeasible => Err(format!(
            "{solver} claimed optimal but the plan is infeasible"
        )),
        other => Err(format!("{solver} returned status {other}")),
    }
}

/// How to extract instances from one mission.
#[derive(Debug, Clone)]
pub struct ExtractOptions {
    /// Capture the problems met at steps that are multiples of this.
    pub every: usize,
    /// Override of the scenario's `time.steps`.
    pub steps: Option<usize>,
    /// Keep every agent's problem at a captured step (default: one, rotating).
    pub all_agents: bool,
    /// Compute the exhaustive optimum for horizons up to this.
    pub exhaustive_max_horizon: usize,
    /// An exact solver that proves the optimum of longer horizons, if any.
    pub prover: Option<SolverConfig>,
}

impl Default for ExtractOptions {
    fn default() -> Self {
        ExtractOptions {
            every: 10,
            steps: None,
            all_agents: false,
            exhaustive_max_horizon: 5,
            prover: None,
        }
    }
}

/// Why extraction failed.
#[derive(Debug, thiserror::Error)]
pub enum ExtractError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error("{scenario}: step {step}, agent {agent}: {message}")]
    Optimum {
        scenario: String,
        step: usize,
        agent: usize,
        message: String,
    },
}

/// Flies `loaded` with `solver` and returns the captured instances (see the
/// module docs for the selection rule).
///
/// # Errors
/// [`ExtractError`] when the mission cannot run or an optimum cannot be proven.
pub fn extract(
    loaded: &LoadedScenario,
    solver: &SolverConfig,
    opts: &ExtractOptions,
) -> Result<Vec<Instance>, ExtractError> {
    let every = opts.every.max(1);
    let out = run_mission(
        loaded,
        solver,
        MissionOptions {
            capture_every: Some(every),
            steps: opts.steps,
            ..MissionOptions::default()
        },
    )?;
    let scenario = &out.scenario;
    let n_agents = scenario.fleet.count as usize;
    let order = &scenario.fleet.planning_order;
    let mut instances = Vec::new();
    for problem in out.problems {
        let capture = problem.step / every;
        if !opts.all_agents && order.get(capture % n_agents.max(1)) != Some(&problem.agent) {
            continue;
        }
        if problem.targets.is_empty() {
            continue;
        }
        let fail = |message: String| ExtractError::Optimum {
            scenario: scenario.name.clone(),
            step: problem.step,
            agent: problem.agent,
            message,
        };
        let tags = tags(&problem).map_err(|e| fail(e.to_string()))?;
        let optimum = if problem.horizon <= opts.exhaustive_max_horizon {
            Some(exhaustive_optimum(&problem).map_err(fail)?)
        } else if let Some(prover) = &opts.prover {
            let mut planner = prover.build().map_err(|e| fail(e.to_string()))?;
            optimum_by(planner.as_mut(), &prover.name, &problem).ok()
        } else {
            None
        };
        instances.push(Instance {
            schema_version: PROBLEM_SCHEMA_VERSION,
            castaway_version: env!("CARGO_PKG_VERSION").to_string(),
            code_hash: Some(crate::fingerprint::code_hash()),
            id: format!(
                "{}-t{:04}-a{:02}",
                scenario.name, problem.step, problem.agent
            ),
            source: InstanceSource {
                scenario: scenario.name.clone(),
                step: problem.step,
                agent: problem.agent,
                seed: scenario.seeds.master,
                planner: solver.name.clone(),
            },
            tags,
            problem,
            optimum,
        });
    }
    Ok(instances)
}

/// The instance files (`*.json`) of a folder, sorted by name.
///
/// # Errors
/// An unreadable folder.
pub fn instance_files(dir: &Path) -> Result<Vec<PathBuf>, ScenarioError> {
    let io = |source| ScenarioError::Io {
        file: dir.display().to_string(),
        source,
    };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path.is_file() && path.extension().is_some_and(|e| e == "json") {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// Loads every instance of a folder, sorted by file name.
///
/// # Errors
/// The first file that does not load, or two files with the same id.
pub fn load_dir(dir: &Path) -> Result<Vec<Instance>, ScenarioError> {
    let mut out: Vec<Instance> = Vec::new();
    let mut seen = std::collections::BTreeMap::new();
    for path in instance_files(dir)? {
        let inst = Instance::load(&path)?;
        let file = path.display().to_string();
        if let Some(prev) = seen.insert(inst.id.clone(), file.clone()) {
            return Err(ScenarioError::invalid(
                &file,
                "id",
                format!("`{}` is also the id of {prev}", inst.id),
            ));
        }
        out.push(inst);
    }
    Ok(out)
}

/// `castaway instances …`.
#[derive(Debug, clap::Args)]
pub struct InstancesArgs {
    #[command(subcommand)]
    pub command: InstancesCommand,
}

#[derive(Debug, clap::Subcommand)]
pub enum InstancesCommand {
    /// Fly closed-loop missions and freeze the MPC problems met as JSON instances.
    Extract(ExtractArgs),
}

#[derive(Debug, clap::Args)]
pub struct ExtractArgs {
    /// A folder of scenario files (*.toml, in name order) or one scenario file.
    #[arg(long)]
    pub scenarios: PathBuf,
    /// Capture the problems met at steps that are multiples of this.
    #[arg(long)]
    pub every: usize,
    /// Output folder of the instance files.
    #[arg(long)]
    pub out: PathBuf,
    /// The solver that flies the missions.
    #[arg(long, default_value = "greedy")]
    pub solver: String,
    /// Folder of named solver configurations.
    #[arg(long, default_value = "solvers")]
    pub solvers_dir: PathBuf,
    /// Overrides every scenario's `time.steps`.
    #[arg(long)]
    pub steps: Option<usize>,
    /// Keep every agent's problem at a captured step (default: one agent, rotating).
    #[arg(long)]
    pub all_agents: bool,
    /// Store the exhaustive optimum of instances with horizons up to this.
    #[arg(long, default_value_t = 5)]
    pub exhaustive_max_horizon: usize,
    /// An exact solver whose proven optimum is stored for longer horizons.
    #[arg(long)]
    pub prove_with: Option<String>,
    /// Delete the folder's existing *.json files first.
    #[arg(long)]
    pub clean: bool,
}

fn scenario_files(path: &Path) -> Result<Vec<PathBuf>, ScenarioError> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let io = |source| ScenarioError::Io {
        file: path.display().to_string(),
        source,
    };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(path).map_err(io)? {
        let p = entry.map_err(io)?.path();
        if p.is_file() && p.extension().is_some_and(|e| e == "toml") {
            files.push(p);
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(ScenarioError::invalid(
            &path.display().to_string(),
            "--scenarios",
            "holds no scenario files (*.toml)",
        ));
    }
    Ok(files)
}

/// Runs `castaway instances extract`.
///
/// # Errors
/// Bad scenarios, solvers or arguments are [`crate::error::Error::Input`]; a mission that
/// cannot run or a file that cannot be written, [`crate::error::Error::Runtime`].
pub fn extract_command(args: &ExtractArgs) -> Result<(), crate::error::Error> {
    use crate::error::Error;
    use crate::scenario::{Scenario, Validator, MAX_STEPS};
    let flags = Validator {
        file: "command line",
    };
    if args.every == 0 {
        return Err(flags
            .err("--every", "0 is outside the allowed range 1..")
            .into());
    }
    if let Some(steps) = args.steps {
        flags.count_u64("--steps", steps as u64, 1, MAX_STEPS)?;
    }
    let files = scenario_files(&args.scenarios)?;
    let solver = SolverConfig::resolve(&args.solver, &args.solvers_dir)?;
    let prover = args
        .prove_with
        .as_deref()
        .map(|p| SolverConfig::resolve_option(p, &args.solvers_dir, "--prove-with"))
        .transpose()?;
    // Every scenario (and its replay, which must cover `--steps`) is loaded
    // and validated before the output folder is touched.
    let overrides = crate::scenario::seed_steps_overrides(None, args.steps.map(|s| s as u64));
    let loaded: Vec<_> = files
        .iter()
        .map(|f| Scenario::load_with_overrides(f, &overrides))
        .collect::<Result<_, _>>()?;
    let opts = ExtractOptions {
        every: args.every,
        steps: None,
        all_agents: args.all_agents,
        exhaustive_max_horizon: args.exhaustive_max_horizon,
        prover,
    };
    let folder = crate::files::OutputFolder::create(&args.out)?;
    let mut written: std::collections::BTreeMap<String, String> = Default::default();
    let mut all: Vec<InstanceTags> = Vec::new();
    let result = (|| -> Result<(), Error> {
        for (file, loaded) in files.iter().zip(&loaded) {
            let instances =
                extract(loaded, &solver, &opts).map_err(|e| Error::Runtime(e.into()))?;
            for inst in &instances {
                let path = args.out.join(inst.file_name());
                if let Some(prev) = written.insert(inst.id.clone(), file.display().to_string()) {
                    return Err(ScenarioError::invalid(
                        &file.display().to_string(),
                        "name",
                        format!("instance id `{}` was already written from {prev}", inst.id),
                    )
                    .into());
                }
                folder.track(&path);
                inst.save(&path).map_err(|e| Error::Runtime(e.into()))?;
                all.push(inst.tags.clone());
            }
            eprintln!("{}: {} instance(s)", file.display(), instances.len());
        }
        if all.is_empty() {
            return Err(flags
                .err(
                    "--every",
                    format!(
                        "no instance was captured (every {} steps{}); lower --every or raise --steps",
                        args.every,
                        args.steps.map(|s| format!(" of {s}")).unwrap_or_default()
                    ),
                )
                .into());
        }
        // `--clean`: the folder's other instance files go only once the new
        // ones are all written, so a failure leaves the old library in place.
        if args.clean {
            for old in instance_files(&args.out)? {
                let keep = old
                    .file_stem()
                    .is_some_and(|s| written.contains_key(&*s.to_string_lossy()));
                if !keep {
                    std::fs::remove_file(&old)
                        .map_err(|e| Error::Runtime(OutputError::io(&old, e).into()))?;
                }
            }
        }
        Ok(())
    })();
    folder.finish(result.is_ok());
    result?;
    print!("{}", composition_table(&all));
    eprintln!("{} instance(s) → {}", all.len(), args.out.display());
    Ok(())
}

/// Counts of instances per C, N, K and layout, as text.
pub fn composition_table(tags: &[InstanceTags]) -> String {
    use std::collections::BTreeMap;
    use std::fmt::Write as _;
    let mut s = String::new();
    let count = |key: &dyn Fn(&InstanceTags) -> String| {
        let mut m: BTreeMap<String, usize> = BTreeMap::new();
        for t in tags {
            *m.entry(key(t)).or_insert(0) += 1;
        }
        m.iter()
            .map(|(k, v)| format!("{k}: {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let _ = writeln!(s, "instances: {}", tags.len());
    let _ = writeln!(
        s,
        "C (castaways): {}",
        count(&|t| format!("{:02}", t.castaways))
    );
    let _ = writeln!(
        s,
        "N (agents):    {}",
        count(&|t| format!("{:02}", t.agents))
    );
    let _ = writeln!(s, "K (horizon):   {}", count(&|t| t.horizon.to_string()));
    let _ = writeln!(
        s,
        "layout:        {}",
        count(&|t| t.layout.as_str().to_string())
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::tests::sample_problem;

    fn sample() -> Instance {
        let problem = sample_problem();
        Instance {
            schema_version: PROBLEM_SCHEMA_VERSION,
            castaway_version: "0.0.0".into(),
            code_hash: None,
            id: "sample".into(),
            source: InstanceSource {
                scenario: "hand-made".into(),
                step: 0,
                agent: 0,
                seed: 0,
                planner: "none".into(),
            },
            tags: tags(&problem).unwrap(),
            optimum: Some(exhaustive_optimum(&problem).unwrap()),
            problem,
        }
    }

    #[test]
    fn tags_describe_the_sample_problem() {
        let t = tags(&sample_problem()).unwrap();
        assert_eq!((t.castaways, t.agents, t.horizon), (2, 1, 3));
        // Targets ~20 m apart, footprint at 30 m is 16.1 × 10.6 m: sparse.
        assert_eq!(t.layout, Layout::Sparse);
        assert!(t.target_spread_m > 18.0 && t.target_spread_m < 22.0);
        assert!((t.footprint_m[0] - 60.0 * 15f64.to_radians().tan()).abs() < 1e-12);
        let mut p = sample_problem();
        p.targets.truncate(1);
        assert_eq!(tags(&p).unwrap().layout, Layout::Dense);
    }

    #[test]
    fn problem_subfield_errors_name_the_element() {
        let inst = sample();
        let mut v: Value = serde_json::to_value(&inst).unwrap();
        v["problem"]["targets"][1]["mean"] = Value::String("x".into());
        let e = Instance::from_json_str(&v.to_string(), "f.json").unwrap_err();
        assert!(e.to_string().contains("field `problem.targets[1]`"), "{e}");
        let mut v: Value = serde_json::to_value(&inst).unwrap();
        v["problem"]["extra"] = Value::Bool(true);
        let e = Instance::from_json_str(&v.to_string(), "f.json").unwrap_err();
        assert!(e.to_string().contains("field `problem.extra`"), "{e}");
        let mut v: Value = serde_json::to_value(&inst).unwrap();
        v["tags"]["horizon"] = Value::from(5);
        let e = Instance::from_json_str(&v.to_string(), "f.json").unwrap_err();
        assert!(e.to_string().contains("field `tags.horizon`"), "{e}");
    }
}
