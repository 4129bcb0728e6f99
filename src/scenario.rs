//! Scenario files: the mission a run simulates (MODEL.md §1–§8).
//!
//! A scenario is a TOML file whose tables mirror the structs below (the tables
//! of the physical models and of the estimator are defined with the models
//! that read them, in `crate::model` and `crate::estimate`, and re-exported
//! here). Every
//! field has the default that MODEL.md gives, so an empty file is the paper's
//! default mission with three castaways and two drones. Unknown fields are
//! refused (`deny_unknown_fields`), every value is checked by
//! [`Scenario::validate`], and `Scenario::resolve` fills in what a seeded
//! generator decides (castaway starts, drone starts) so that the resolved
//! scenario written to `summary.json` reproduces the run on its own.

use std::path::{Path, PathBuf};

use rand::Rng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::rng::{stream_rng, Stream};

pub use crate::error::ScenarioError;
// The tables of the physical models and of the estimator are defined with
// the models that read them (lower layers); a scenario file is made of them.
pub use crate::estimate::{Association, EstimatorConfig, FusionMode, MotionModel};
pub use crate::model::camera::{CameraConfig, DetectionConfig, Identity};
pub use crate::model::drift::{Replay, SeaConfig, WaveSource, WindConfig};
pub use crate::model::forecast::ForecastConfig;
pub use crate::model::uav::UavConfig;

/// The whole mission definition.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scenario {
    /// Short name used in reports (defaults to the file stem).
    pub name: String,
    pub description: String,
    pub time: TimeConfig,
    pub sea: SeaConfig,
    /// The sea the trackers believe (the scenario's own by default; written
    /// only when set, so scenarios without it serialise as before).
    #[serde(skip_serializing_if = "ForecastConfig::is_default")]
    pub forecast: ForecastConfig,
    pub castaways: CastawayConfig,
    pub fleet: FleetConfig,
    pub uav: UavConfig,
    pub camera: CameraConfig,
    pub detection: DetectionConfig,
    pub estimator: EstimatorConfig,
    pub clustering: ClusteringConfig,
    pub planning: PlanningConfig,
    /// Drone dropout and communication loss (none by default; written only when set).
    #[serde(skip_serializing_if = "FaultConfig::is_none")]
    pub faults: FaultConfig,
    pub seeds: SeedConfig,
}

/// A drone that leaves the mission for good at `step`: its last plan and
/// control are those of `step − 1`, which bring it to its position of
/// `step`, where its detections still reach the fusion and it still counts
/// in the separation; from `step` on it is neither clustered, planned for
/// nor flown, and from `step + 1` on it neither measures nor counts in the
/// separation (README, `faults.dropouts`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dropout {
    pub agent: usize,
    pub step: i64,
}

/// A drone whose measurements do not reach the fusion over steps `from..to`
/// (it still flies, plans and receives the fused estimates).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommLoss {
    pub agent: usize,
    pub from: i64,
    pub to: i64,
}

/// Faults of the fleet (`[faults]`); the remaining drones re-cluster and
/// re-plan every step as usual.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultConfig {
    /// Scheduled dropouts.
    pub dropouts: Vec<Dropout>,
    /// Each step, each remaining drone drops out with this probability
    /// (stream `faults`: one uniform per step and drone, drawn whether or not
    /// the drone is still flying).
    pub dropout_probability: f64,
    /// Spans of lost communication.
    pub comm_loss: Vec<CommLoss>,
}

impl FaultConfig {
    /// No fault configured.
    pub fn is_none(&self) -> bool {
        self.dropouts.is_empty() && self.dropout_probability == 0.0 && self.comm_loss.is_empty()
    }
}

/// MODEL.md §1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TimeConfig {
    /// Sampling interval δt in seconds.
    pub dt: f64,
    /// Mission length in steps.
    pub steps: i64,
}

impl Default for TimeConfig {
    fn default() -> Self {
        TimeConfig {
            dt: 1.0,
            steps: 600,
        }
    }
}

/// Where the castaways start, or a replay of recorded trajectories.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CastawayConfig {
    /// Explicit initial (x, y) positions; when empty, `count` castaways are drawn
    /// uniformly in the square `centre ± spread` (stream `castaways`).
    pub positions: Vec<[f64; 2]>,
    pub count: i64,
    pub centre: [f64; 2],
    pub spread: f64,
    /// CSV file `step,target,x,y[,z]` (path relative to the scenario file)
    /// whose trajectories replace the drift model.
    pub replay: Option<PathBuf>,
}

impl Default for CastawayConfig {
    fn default() -> Self {
        CastawayConfig {
            positions: Vec::new(),
            count: 3,
            centre: [20.0, 20.0],
            spread: 5.0,
            replay: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FleetConfig {
    pub count: i64,
    /// Explicit initial (x, y, z) positions; when empty, drones are placed uniformly
    /// within `placement_radius` of the castaways' centroid (stream `fleet`).
    pub starts: Vec<[f64; 3]>,
    pub placement_radius: f64,
    /// Altitude range `[lo, hi]` for generated starts (m).
    pub altitude_range: [f64; 2],
    /// Order in which agents plan each step (a permutation of 0..count); empty = 0, 1, ….
    pub planning_order: Vec<usize>,
}

impl Default for FleetConfig {
    fn default() -> Self {
        FleetConfig {
            count: 2,
            starts: Vec::new(),
            placement_radius: 10.0,
            altitude_range: [25.0, 40.0],
            planning_order: Vec::new(),
        }
    }
}

/// Target clustering (MODEL.md §6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClusteringConfig {
    /// Group distance threshold d_g (m).
    pub distance: f64,
    /// Largest difference of mean travel angles for a merge, Δ_g (degrees).
    pub angle_deg: f64,
    /// Leave no group without a drone (see [`crate::cluster::assign_groups`]).
    pub cover_all: bool,
}

impl Default for ClusteringConfig {
    fn default() -> Self {
        ClusteringConfig {
            distance: 10.0,
            angle_deg: 45.0,
            cover_all: false,
        }
    }
}

/// Where the MPC believes a target is seen (`planning.visibility`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Visibility {
    /// Seen with certainty when the predicted mean is in the footprint (the paper).
    #[default]
    Mean,
    /// Seen with the expected detection probability γ = p(z)·(mass of the
    /// predicted Gaussian inside the footprint); the pseudo-update is `P − γ·K C P`.
    Expected,
}

/// What the MPC's pseudo-update of a planned observation assumes about the
/// measurement's origin (`planning.objective`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Objective {
    /// The detection is known to be the target's (the paper).
    #[default]
    Known,
    /// Under clutter, a PDA update: the covariance reduction is scaled by the
    /// information reduction factor q₂(P_D, λ·V_gate) of Kershaw and Evans.
    Irf,
}

impl Objective {
    pub fn is_known(&self) -> bool {
        *self == Objective::Known
    }
    pub fn name(self) -> &'static str {
        match self {
            Objective::Known => "known",
            Objective::Irf => "irf",
        }
    }
}

impl Visibility {
    pub fn is_mean(&self) -> bool {
        *self == Visibility::Mean
    }
    pub fn name(self) -> &'static str {
        match self {
            Visibility::Mean => "mean",
            Visibility::Expected => "expected",
        }
    }
}

/// The MPC problem's settings (MODEL.md §7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlanningConfig {
    /// Horizon K (steps).
    pub horizon: i64,
    /// Minimum inter-agent distance d_t (m).
    pub collision_distance: f64,
    /// λ in the planning noise R(z) = (λ·σ(z))² I.
    pub noise_scale: f64,
    /// How the MPC models visibility.
    pub visibility: Visibility,
    /// Per-step work budget of every drone's solve, in evaluations (the
    /// solver's `max_evaluations`; the smaller of the two applies). Written
    /// only when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_evaluations: Option<i64>,
    /// The measurement-origin model of the pseudo-updates (written only when
    /// not `known`).
    #[serde(skip_serializing_if = "Objective::is_known")]
    pub objective: Objective,
}

impl Default for PlanningConfig {
    fn default() -> Self {
        PlanningConfig {
            horizon: 3,
            collision_distance: 2.5,
            noise_scale: 1.0,
            visibility: Visibility::Mean,
            max_evaluations: None,
            objective: Objective::Known,
        }
    }
}

/// Seeds of the named random streams. `master` derives every stream that has
/// no seed of its own (see [`crate::rng`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SeedConfig {
    pub master: u64,
    pub castaways: Option<u64>,
    pub fleet: Option<u64>,
    pub cue: Option<u64>,
    pub measurement: Option<u64>,
    pub drift: Option<u64>,
    pub wind: Option<u64>,
    /// Written only when set (missions before it existed stay byte-identical).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub planner: Option<u64>,
    /// Written only when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub faults: Option<u64>,
    /// Written only when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clutter: Option<u64>,
}

impl SeedConfig {
    /// The seed of one named stream: its own if given, else derived from `master`.
    pub fn seed_of(&self, stream: Stream) -> u64 {
        self.own(stream)
            .unwrap_or_else(|| crate::rng::derive_seed(self.master, stream.name()))
    }

    /// The seed the file sets for one stream, if any.
    pub fn own(&self, stream: Stream) -> Option<u64> {
        match stream {
            Stream::Castaways => self.castaways,
            Stream::Fleet => self.fleet,
            Stream::Cue => self.cue,
            Stream::Measurement => self.measurement,
            Stream::Drift => self.drift,
            Stream::Wind => self.wind,
            Stream::Planner => self.planner,
            Stream::Faults => self.faults,
            Stream::Clutter => self.clutter,
        }
    }
}

/// The fields of `v` (tables only, not inside arrays) that are `null`, as
/// (dotted table path, key).
fn null_fields(v: &serde_json::Value, table: &str, out: &mut Vec<(String, String)>) {
    let serde_json::Value::Object(map) = v else {
        return;
    };
    for (key, value) in map {
        match value {
            serde_json::Value::Null => out.push((table.to_string(), key.clone())),
            serde_json::Value::Object(_) => {
                let path = if table.is_empty() {
                    key.clone()
                } else {
                    format!("{table}.{key}")
                };
                null_fields(value, &path, out);
            }
            _ => {}
        }
    }
}

/// The tables of a [`Scenario`] in file order, `[faults]` always: what [`Scenario::resolved_toml`] serialises.
#[derive(Serialize)]
struct CheckView<'a> {
    name: &'a str,
    description: &'a str,
    time: &'a TimeConfig,
    sea: &'a SeaConfig,
    #[serde(skip_serializing_if = "ForecastConfig::is_default")]
    forecast: &'a ForecastConfig,
    castaways: &'a CastawayConfig,
    fleet: &'a FleetConfig,
    uav: &'a UavConfig,
    camera: &'a CameraConfig,
    detection: &'a DetectionConfig,
    estimator: &'a EstimatorConfig,
    clustering: &'a ClusteringConfig,
    planning: &'a PlanningConfig,
    faults: &'a FaultConfig,
    seeds: &'a SeedConfig,
}

/// A loaded scenario with the file it came from and, when the scenario replays
/// trajectories, the replay table.
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    pub scenario: Scenario,
    pub source: String,
    pub replay: Option<Replay>,
}

impl Scenario {
    /// Parses TOML text; `file` is used in messages only.
    ///
    /// # Errors
    /// A parse error (unknown field, wrong type) names the file and the field.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Scenario, ScenarioError> {
        toml::from_str::<Scenario>(text).map_err(|e| ScenarioError::Parse {
            file: file.to_string(),
            message: e.to_string().trim_end().to_string(),
        })
    }

    /// Loads, validates and resolves a scenario file (including its replay CSV).
    ///
    /// # Errors
    /// Any unreadable file, parse error or out-of-range value, naming file and field.
    pub fn load(path: &Path) -> Result<LoadedScenario, ScenarioError> {
        Scenario::load_with_overrides(path, &[])
    }

    /// Like [`Scenario::load`], with values replaced before validation: each
    /// override is a dotted field path (`fleet.count`, `seeds.master`) and a TOML
    /// value. Generated starts are resolved after the overrides, so overriding
    /// `seeds.master` or `castaways.count` draws new ones.
    ///
    /// # Errors
    /// As [`Scenario::load`]; an override of an unknown field is refused like an
    /// unknown field in the file.
    pub fn load_with_overrides(
        path: &Path,
        overrides: &[(String, toml::Value)],
    ) -> Result<LoadedScenario, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            file: file.clone(),
            source,
        })?;
        Scenario::load_text_with_overrides(&text, path, overrides)
    }

    /// [`Scenario::load_with_overrides`] of a scenario whose text is given:
    /// `path` names it in messages and in the default name (its stem), and
    /// its folder is where a replay is looked for.
    ///
    /// # Errors
    /// As [`Scenario::load_with_overrides`].
    pub fn load_text_with_overrides(
        text: &str,
        path: &Path,
        overrides: &[(String, toml::Value)],
    ) -> Result<LoadedScenario, ScenarioError> {
        let file = path.display().to_string();
        let mut scenario = Scenario::from_toml_with_overrides(text, &file, overrides)?;
        if scenario.name.is_empty() {
            scenario.name = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
        }
        let base = path.parent().unwrap_or_else(|| Path::new("."));
        scenario.prepare(&file, base)
    }

    /// Parses TOML text after applying dotted-path overrides to its table.
    ///
    /// # Errors
    /// Parse errors, naming the file (and the override's path when it caused them).
    pub fn from_toml_with_overrides(
        text: &str,
        file: &str,
        overrides: &[(String, toml::Value)],
    ) -> Result<Scenario, ScenarioError> {
        if overrides.is_empty() {
            return Scenario::from_toml_str(text, file);
        }
        let mut table: toml::Table =
            text.parse()
                .map_err(|e: toml::de::Error| ScenarioError::Parse {
                    file: file.to_string(),
                    message: e.to_string().trim_end().to_string(),
                })?;
        for (key, value) in overrides {
            set_dotted(&mut table, key, value.clone())
                .map_err(|m| ScenarioError::invalid(file, key, m))?;
        }
        Scenario::deserialize(table).map_err(|e| ScenarioError::Parse {
            file: file.to_string(),
            message: format!(
                "after overrides {}: {}",
                override_list(overrides),
                e.to_string().trim_end()
            ),
        })
    }

    /// What the drift model reads from this scenario (the resolved castaway
    /// starts, the sea, the time step and the `wind` and `drift` streams).
    pub fn drift_setup(&self) -> crate::model::drift::DriftSetup<'_> {
        crate::model::drift::DriftSetup {
            sea: &self.sea,
            dt: self.time.dt,
            steps: self.steps(),
            starts: &self.castaways.positions,
            wind_seed: self.seeds.seed_of(Stream::Wind),
            drift_seed: self.seeds.seed_of(Stream::Drift),
        }
    }

    /// The datum: the centroid of the castaways' initial positions (what the
    /// mission-initiating system reports; the cues scatter around it).
    pub fn datum(&self) -> [f64; 2] {
        let p = &self.castaways.positions;
        let n = p.len().max(1) as f64;
        let s = p.iter().fold([0.0, 0.0], |a, q| [a[0] + q[0], a[1] + q[1]]);
        [s[0] / n, s[1] / n]
    }

    /// The forecast's drift field (`[forecast]`, [`ForecastConfig::drift_field`]).
    pub fn forecast_field(&self) -> crate::model::forecast::DriftField {
        self.forecast
            .drift_field(&self.sea, self.datum(), self.seeds.master)
    }

    /// The filter's prediction (`estimator.motion`; `drift-aware` with the
    /// forecast's field and the noise its stated error implies along the
    /// forecast drift of the datum,
    /// [`crate::estimate::motion`]) and the initial velocity variance it asks for.
    pub fn motion(&self) -> (crate::estimate::motion::Motion, Option<f64>) {
        use crate::estimate::motion::{mission_moments, residual_noise, Motion};
        Motion::from_config(self.time.dt, &self.estimator, || {
            let field = self.forecast_field();
            let stated = self.forecast.stated_error(&self.sea);
            let moments = mission_moments(&field, self.datum(), self.time.dt, self.steps());
            let noise = residual_noise(&field, &stated, moments, self.estimator.cue_std);
            (field, noise, self.forecast.error_time)
        })
    }

    /// Ground-truth castaway positions `truth[step][target] = (x, y, z)` for
    /// steps `0..=steps`: the replay's when given, else the drift model's
    /// ([`crate::model::drift::truth_trajectories`]).
    pub fn truth_trajectories(&self, replay: Option<&Replay>) -> Vec<Vec<[f64; 3]>> {
        crate::model::drift::truth_trajectories(&self.drift_setup(), replay)
    }

    /// Validates, loads the replay (relative to `base`) and resolves generated values.
    ///
    /// # Errors
    /// See [`Scenario::validate`] and [`crate::model::drift::load_replay`].
    pub fn prepare(mut self, file: &str, base: &Path) -> Result<LoadedScenario, ScenarioError> {
        self.validate(file)?;
        let replay = match &self.castaways.replay {
            Some(rel) => {
                let path = base.join(rel);
                Some(crate::model::drift::load_replay(
                    &path,
                    file,
                    self.time.steps as usize,
                    MAX_CASTAWAYS as usize,
                )?)
            }
            None => None,
        };
        if let Some(r) = &replay {
            let first = &r.positions[0];
            self.castaways.positions = first.iter().map(|p| [p[0], p[1]]).collect();
            self.castaways.count = first.len() as i64;
        }
        self.resolve(file)?;
        Ok(LoadedScenario {
            scenario: self,
            source: file.to_string(),
            replay,
        })
    }

    /// Checks every value against its allowed range.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the first offending field and its range.
    pub fn validate(&self, file: &str) -> Result<(), ScenarioError> {
        let v = Validator { file };
        v.label("name", &self.name, MAX_NAME_CHARS)?;
        v.label("description", &self.description, MAX_DESCRIPTION_CHARS)?;
        let t = &self.time;
        v.range_open_closed("time.dt", t.dt, 0.0, 3600.0)?;
        v.count("time.steps", t.steps, 1, MAX_STEPS)?;
        validate_sea(&v, "sea", &self.sea)?;
        validate_forecast(&v, &self.forecast, &self.sea)?;

        let c = &self.castaways;
        if c.positions.is_empty() && c.replay.is_none() {
            v.count("castaways.count", c.count, 1, MAX_CASTAWAYS)?;
        }
        if c.positions.len() > MAX_CASTAWAYS as usize {
            return Err(v.err(
                "castaways.positions",
                format!("{} castaways, at most {MAX_CASTAWAYS}", c.positions.len()),
            ));
        }
        for (i, p) in c.positions.iter().enumerate() {
            v.finite2(&format!("castaways.positions[{i}]"), *p)?;
        }
        v.finite2("castaways.centre", c.centre)?;
        v.range("castaways.spread", c.spread, 0.0, 1e4)?;

        let u = &self.uav;
        validate_uav(
            &v,
            "uav",
            "time.dt",
            &crate::model::uav::UavModel::new(u, t.dt),
        )?;

        let f = &self.fleet;
        v.count("fleet.count", f.count, 1, MAX_AGENTS)?;
        let n = f.count as usize;
        if !f.starts.is_empty() && f.starts.len() != n {
            return Err(v.err(
                "fleet.starts",
                format!("has {} entries but fleet.count is {}", f.starts.len(), n),
            ));
        }
        for (i, p) in f.starts.iter().enumerate() {
            for (axis, x) in p.iter().enumerate() {
                v.finite(&format!("fleet.starts[{i}][{axis}]"), *x)?;
            }
            if p[2] < u.min_altitude || p[2] > u.max_altitude {
                return Err(v.err(
                    &format!("fleet.starts[{i}]"),
                    format!(
                        "altitude {} is outside [uav.min_altitude, uav.max_altitude] = [{}, {}]",
                        p[2], u.min_altitude, u.max_altitude
                    ),
                ));
            }
            if p[0].abs() > u.world_half_width || p[1].abs() > u.world_half_width {
                return Err(v.err(
                    &format!("fleet.starts[{i}]"),
                    format!("lies outside the world box ±{}", u.world_half_width),
                ));
            }
        }
        v.range("fleet.placement_radius", f.placement_radius, 0.0, 1e5)?;
        let [lo, hi] = f.altitude_range;
        if !(lo.is_finite()
            && hi.is_finite()
            && lo <= hi
            && lo >= u.min_altitude
            && hi <= u.max_altitude)
        {
            return Err(v.err(
                "fleet.altitude_range",
                format!(
                    "[{lo}, {hi}] must satisfy uav.min_altitude ({}) <= lo <= hi <= uav.max_altitude ({})",
                    u.min_altitude, u.max_altitude
                ),
            ));
        }
        if !f.planning_order.is_empty() {
            let mut seen = vec![false; n];
            let ok = f.planning_order.len() == n
                && f.planning_order
                    .iter()
                    .all(|&i| i < n && !std::mem::replace(&mut seen[i], true));
            if !ok {
                return Err(v.err(
                    "fleet.planning_order",
                    format!("must be a permutation of 0..{n}"),
                ));
            }
        }

        let fl = &self.faults;
        let dropped: Vec<i64> = fl.dropouts.iter().map(|d| d.agent as i64).collect();
        if let Some(j) = (0..dropped.len()).find(|&j| dropped[..j].contains(&dropped[j])) {
            let i = dropped[..j]
                .iter()
                .position(|a| *a == dropped[j])
                .unwrap_or(0);
            return Err(v.err(
                &format!("faults.dropouts[{j}].agent"),
                format!(
                    "drone {} already drops out at faults.dropouts[{i}]: a drone leaves once",
                    dropped[j]
                ),
            ));
        }
        for (i, d) in fl.dropouts.iter().enumerate() {
            if d.agent >= n {
                return Err(v.err(
                    &format!("faults.dropouts[{i}].agent"),
                    format!("{} is outside 0..{n} (fleet.count)", d.agent),
                ));
            }
            if !(0..=t.steps).contains(&d.step) {
                return Err(v.err(
                    &format!("faults.dropouts[{i}].step"),
                    format!("{} is outside 0..={} (time.steps)", d.step, t.steps),
                ));
            }
        }
        v.range(
            "faults.dropout_probability",
            fl.dropout_probability,
            0.0,
            1.0,
        )?;
        for (i, c) in fl.comm_loss.iter().enumerate() {
            if c.agent >= n {
                return Err(v.err(
                    &format!("faults.comm_loss[{i}].agent"),
                    format!("{} is outside 0..{n} (fleet.count)", c.agent),
                ));
            }
            if !(0 <= c.from && c.from < c.to && c.to <= t.steps) {
                return Err(v.err(
                    &format!("faults.comm_loss[{i}]"),
                    format!(
                        "from = {}, to = {} must satisfy 0 <= from < to <= {} (time.steps)",
                        c.from, c.to, t.steps
                    ),
                ));
            }
        }

        let cam = &self.camera;
        v.range_open_open("camera.fov_x_deg", cam.fov_x_deg, 0.0, 180.0)?;
        v.range_open_open("camera.fov_y_deg", cam.fov_y_deg, 0.0, 180.0)?;

        let d = &self.detection;
        validate_detection(&v, "detection", d.alpha1, d.alpha2, d.p_min, d.zeta)?;
        v.range(
            "detection.clutter_density",
            d.clutter_density,
            0.0,
            crate::model::camera::MAX_CLUTTER_DENSITY,
        )?;
        if d.clutter_density > 0.0 && d.identity.is_known() {
            return Err(v.err(
                "detection.clutter_density",
                format!(
                    "{} needs detection.identity = \"unknown\" (with known identities there are no false alarms)",
                    d.clutter_density
                ),
            ));
        }

        let e = &self.estimator;
        v.range("estimator.accel_std", e.accel_std, 0.0, 1e3)?;
        v.range_open_closed("estimator.rw_std", e.rw_std, 0.0, 1e3)?;
        v.range_open_closed("estimator.velocity_tau", e.velocity_tau, 0.0, 1e6)?;
        v.range_open_closed("estimator.velocity_std", e.velocity_std, 0.0, 1e3)?;
        v.range("estimator.cue_std", e.cue_std, 0.0, 1e4)?;
        for (i, x) in e.initial_cov.iter().enumerate() {
            v.range_open_closed(&format!("estimator.initial_cov[{i}]"), *x, 0.0, 1e8)?;
        }
        v.range(
            "estimator.gate_probability",
            e.gate_probability,
            0.5,
            0.999_999,
        )?;
        v.count(
            "estimator.max_hypotheses",
            e.max_hypotheses,
            1,
            crate::estimate::MAX_HYPOTHESES_LIMIT,
        )?;
        let cl = &self.clustering;
        v.range_open_closed("clustering.distance", cl.distance, 0.0, 1e6)?;
        v.range("clustering.angle_deg", cl.angle_deg, 0.0, 180.0)?;

        let p = &self.planning;
        v.count("planning.horizon", p.horizon, 1, MAX_HORIZON)?;
        validate_planning(&v, "planning", p.collision_distance, p.noise_scale)?;
        if let Some(m) = p.max_evaluations {
            let hi = MAX_EVALUATIONS_LIMIT;
            if !(1..=hi).contains(&m) {
                return Err(v.err(
                    "planning.max_evaluations",
                    format!("{m} is outside 1..={hi}"),
                ));
            }
        }
        Ok(())
    }

    /// Fills in generated castaway and drone starts from their seeded streams.
    fn resolve(&mut self, file: &str) -> Result<(), ScenarioError> {
        if self.castaways.positions.is_empty() {
            let mut rng = stream_rng(self.seeds.seed_of(Stream::Castaways));
            let c = &self.castaways;
            let s = c.spread;
            self.castaways.positions = (0..c.count)
                .map(|_| {
                    [
                        c.centre[0] + rng.random_range(-1.0..=1.0) * s,
                        c.centre[1] + rng.random_range(-1.0..=1.0) * s,
                    ]
                })
                .collect();
        }
        self.castaways.count = self.castaways.positions.len() as i64;
        let n = self.fleet.count as usize;
        if self.fleet.planning_order.is_empty() {
            self.fleet.planning_order = (0..n).collect();
        }
        if self.fleet.starts.is_empty() {
            let m = self.castaways.positions.len() as f64;
            let cx = self.castaways.positions.iter().map(|p| p[0]).sum::<f64>() / m;
            let cy = self.castaways.positions.iter().map(|p| p[1]).sum::<f64>() / m;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seeds.seed_of(Stream::Fleet));
            let r = self.fleet.placement_radius;
            let [zlo, zhi] = self.fleet.altitude_range;
            let dmin = self.planning.collision_distance;
            let mut starts: Vec<[f64; 3]> = Vec::with_capacity(n);
            let mut attempts = 0usize;
            while starts.len() < n {
                attempts += 1;
                if attempts > 100_000 {
                    return Err(ScenarioError::invalid(
                        file,
                        "fleet.placement_radius",
                        format!(
                            "cannot place {n} drones at least planning.collision_distance = {dmin} m apart within {r} m"
                        ),
                    ));
                }
                // Uniform in the disc: radius ∝ sqrt(u).
                let rho = r * rng.random_range(0.0f64..=1.0).sqrt();
                let ang = rng.random_range(0.0..std::f64::consts::TAU);
                let z = if zhi > zlo {
                    rng.random_range(zlo..=zhi)
                } else {
                    zlo
                };
                let p = [cx + rho * ang.cos(), cy + rho * ang.sin(), z];
                if starts.iter().all(|q| dist3(&p, q) >= dmin) {
                    starts.push(p);
                }
            }
            self.fleet.starts = starts;
        } else {
            let s = &self.fleet.starts;
            for i in 0..s.len() {
                for j in 0..i {
                    if dist3(&s[i], &s[j]) < self.planning.collision_distance {
                        return Err(ScenarioError::invalid(
                            file,
                            &format!("fleet.starts[{i}]"),
                            format!(
                                "is {:.3} m from fleet.starts[{j}], closer than planning.collision_distance = {}",
                                dist3(&s[i], &s[j]),
                                self.planning.collision_distance
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The resolved scenario as TOML (what `castaway check` prints).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# cannot serialise: {e}"))
    }

    /// What `castaway check` prints: the resolved scenario with every table
    /// (`[faults]` too when it holds no fault), arrays on one line, and the
    /// seed of every named stream: a seed the file sets as a field, a seed
    /// derived from `master` as a comment line `# name = seed (derived)`
    /// (a derived seed may exceed TOML's `i64`, and a comment leaves the
    /// scenario as it was). It parses back to the same scenario.
    pub fn resolved_toml(&self) -> String {
        let view = CheckView {
            name: &self.name,
            description: &self.description,
            time: &self.time,
            sea: &self.sea,
            forecast: &self.forecast,
            castaways: &self.castaways,
            fleet: &self.fleet,
            uav: &self.uav,
            camera: &self.camera,
            detection: &self.detection,
            estimator: &self.estimator,
            clustering: &self.clustering,
            planning: &self.planning,
            faults: &self.faults,
            seeds: &self.seeds,
        };
        let body = toml::to_string(&view).unwrap_or_else(|e| format!("# cannot serialise: {e}\n"));
        // Optional fields left unset have no TOML value: each is a comment
        // `# key = none` at the end of its table.
        let mut unset: Vec<(String, String)> = Vec::new();
        if let Ok(json) = serde_json::to_value(&view) {
            null_fields(&json, "", &mut unset);
        }
        unset.retain(|(table, _)| table != "seeds");
        // Skipped by serde when unset (so that summary.json of older runs stays as it was).
        if self.planning.max_evaluations.is_none() {
            unset.push(("planning".into(), "max_evaluations".into()));
        }
        let mut out = String::from(
            "# The resolved scenario: every default and generated value filled in, and the\n\
             # seed of every named random stream (a comment where it is derived from master).\n",
        );
        let mut table = String::new();
        let flush = |out: &mut String, table: &str| {
            for (_, key) in unset.iter().filter(|(t, _)| t == table) {
                out.push_str(&format!("# {key} = none\n"));
            }
        };
        for line in body.lines() {
            if let Some(header) = line.strip_prefix('[') {
                // The comments go before the blank line that ends the table.
                let blank = out.ends_with("\n\n");
                if blank {
                    out.pop();
                }
                flush(&mut out, &table);
                if blank {
                    out.push('\n');
                }
                table = header
                    .trim_start_matches('[')
                    .trim_end_matches(']')
                    .to_string();
            }
            out.push_str(line);
            out.push('\n');
        }
        flush(&mut out, &table);
        for s in Stream::ALL.iter().filter(|s| self.seeds.own(**s).is_none()) {
            out.push_str(&format!(
                "# {} = {} (derived)\n",
                s.name(),
                self.seeds.seed_of(*s)
            ));
        }
        out
    }

    pub fn horizon(&self) -> usize {
        self.planning.horizon as usize
    }
    pub fn steps(&self) -> usize {
        self.time.steps as usize
    }
}

/// Largest mission length `time.steps` (also `--steps` and replay steps).
pub const MAX_STEPS: i64 = 1_000_000;
/// Largest number of castaways (`castaways.count`, replay target ids `0..MAX`).
pub const MAX_CASTAWAYS: i64 = 10_000;
/// Largest fleet (`fleet.count`).
pub const MAX_AGENTS: i64 = 100;
/// Largest MPC horizon K (`planning.horizon`, a solver's `horizon`, an instance's).
pub const MAX_HORIZON: i64 = 12;
/// The largest `max_evaluations` a solver file or `planning.max_evaluations` may set.
pub const MAX_EVALUATIONS_LIMIT: i64 = 1_000_000_000_000;

/// The ranges of a `[sea]` table (MODEL.md §2), fields named `{prefix}.{field}`.
///
/// # Errors
/// The first field outside its range.
pub fn validate_sea(v: &Validator, prefix: &str, s: &SeaConfig) -> Result<(), ScenarioError> {
    let f = |name: &str| format!("{prefix}.{name}");
    for (i, w) in s.waves.iter().enumerate() {
        v.finite2(&f(&format!("waves[{i}].origin")), w.origin)?;
        v.range(&f(&format!("waves[{i}].height")), w.height, 0.0, 50.0)?;
        v.range(&f(&format!("waves[{i}].decay")), w.decay, 0.0, 10.0)?;
        v.range_open_closed(
            &f(&format!("waves[{i}].wavelength")),
            w.wavelength,
            0.0,
            1e5,
        )?;
    }
    v.range_open_closed(&f("depth"), s.depth, 0.0, 1e5)?;
    v.range_open_closed(&f("gravity"), s.gravity, 0.0, 100.0)?;
    v.finite2(&f("current"), s.current)?;
    v.range(&f("drift_noise_std"), s.drift_noise_std, 0.0, 100.0)?;
    v.range(&f("wind.speed"), s.wind.speed, 0.0, 100.0)?;
    v.finite(&f("wind.direction_deg"), s.wind.direction_deg)?;
    v.range(&f("wind.downwind_slope"), s.wind.downwind_slope, 0.0, 1.0)?;
    v.range(&f("wind.crosswind_slope"), s.wind.crosswind_slope, 0.0, 1.0)
}

/// The ranges of the `[forecast]` table ([`ForecastConfig`]); `truth` is the
/// scenario's `[sea]`, the base of the forecast unless `forecast.sea` is set.
///
/// # Errors
/// The first field outside its range, naming the file and the field.
pub fn validate_forecast(
    v: &Validator,
    fc: &ForecastConfig,
    truth: &SeaConfig,
) -> Result<(), ScenarioError> {
    if let Some(sea) = &fc.sea {
        validate_sea(v, "forecast.sea", sea)?;
    }
    let n_waves = fc.sea.as_ref().unwrap_or(truth).waves.len();
    for (i, &k) in fc.omit_waves.iter().enumerate() {
        if k >= n_waves {
            return Err(v.err(
                &format!("forecast.omit_waves[{i}]"),
                format!(
                    "{k} is outside the allowed range 0..{n_waves} (the forecast's base sea has {n_waves} wave sources)"
                ),
            ));
        }
    }
    v.range("forecast.amplitude_error", fc.amplitude_error, 0.0, 1.0)?;
    v.range(
        "forecast.direction_error_deg",
        fc.direction_error_deg,
        0.0,
        90.0,
    )?;
    v.range("forecast.current_bias", fc.current_bias, 0.0, 10.0)?;
    v.range("forecast.wind_speed_error", fc.wind_speed_error, 0.0, 1.0)?;
    v.range(
        "forecast.wind_direction_error_deg",
        fc.wind_direction_error_deg,
        0.0,
        180.0,
    )?;
    if let Some(x) = fc.stated_drift_std {
        v.range("forecast.stated_drift_std", x, 0.0, 10.0)?;
    }
    v.range_open_closed("forecast.error_time", fc.error_time, 0.0, 1e6)
}

/// The ranges of the UAV model (MODEL.md §3), shared by scenarios (`uav.*`,
/// `time.dt`) and frozen instances (`problem.uav.*`): one validation path.
///
/// # Errors
/// The first field outside its range, named `{prefix}.{field}` (`dt_field` for dt).
pub fn validate_uav(
    v: &Validator,
    prefix: &str,
    dt_field: &str,
    u: &crate::model::uav::UavModel,
) -> Result<(), ScenarioError> {
    let f = |name: &str| format!("{prefix}.{name}");
    v.range_open_closed(dt_field, u.dt, 0.0, 3600.0)?;
    v.range_open_closed(&f("mass"), u.mass, 0.0, 1e4)?;
    v.range(&f("drag"), u.drag, 0.0, 1.0)?;
    v.range_open_closed(&f("max_speed_xy"), u.max_speed_xy, 0.0, 1e3)?;
    v.range_open_closed(&f("max_speed_z"), u.max_speed_z, 0.0, 1e3)?;
    v.range_open_closed(&f("max_accel"), u.max_accel, 0.0, 1e3)?;
    v.range_open_closed(&f("min_altitude"), u.min_altitude, 0.0, 1e4)?;
    if !(u.max_altitude.is_finite() && u.max_altitude > u.min_altitude && u.max_altitude <= 1e4) {
        return Err(v.err(
            &f("max_altitude"),
            format!(
                "{} must be finite, above {prefix}.min_altitude ({}) and at most 10000",
                u.max_altitude, u.min_altitude
            ),
        ));
    }
    v.range_open_closed(&f("world_half_width"), u.world_half_width, 0.0, 1e7)
}

/// The ranges of the detection model p(z), σ(z) (MODEL.md §4), shared by
/// scenarios (`detection.*`) and instances (`problem.sensor.*`).
///
/// # Errors
/// The first field outside its range.
pub fn validate_detection(
    v: &Validator,
    prefix: &str,
    alpha1: f64,
    alpha2: f64,
    p_min: f64,
    zeta: f64,
) -> Result<(), ScenarioError> {
    let f = |name: &str| format!("{prefix}.{name}");
    v.range_open_closed(&f("p_min"), p_min, 0.0, 1.0)?;
    v.range(&f("alpha1"), alpha1, 0.0, 1e4)?;
    if !(alpha2.is_finite() && alpha2 > alpha1 && alpha2 <= 1e4) {
        return Err(v.err(
            &f("alpha2"),
            format!(
                "{alpha2} must be finite, greater than {prefix}.alpha1 ({alpha1}) (α1 < α2) and at most 10000"
            ),
        ));
    }
    v.range_open_closed(&f("zeta"), zeta, 0.0, 100.0)
}

/// The ranges of d_t and λ, shared by scenarios (`planning.*`) and instances
/// (`problem.*`; `prefix` empty for the instance's top level).
///
/// # Errors
/// The first field outside its range.
pub fn validate_planning(
    v: &Validator,
    prefix: &str,
    collision_distance: f64,
    noise_scale: f64,
) -> Result<(), ScenarioError> {
    let f = |name: &str| format!("{prefix}.{name}");
    v.range(&f("collision_distance"), collision_distance, 0.0, 1e3)?;
    v.range_open_closed(&f("noise_scale"), noise_scale, 0.0, 1e3)
}

/// Scenario overrides from `--seed` and `--steps`.
pub fn seed_steps_overrides(seed: Option<u64>, steps: Option<u64>) -> Vec<(String, toml::Value)> {
    let mut o = Vec::new();
    if let Some(s) = seed {
        // TOML integers are i64; `--seed` is parsed as i64 ≥ 0 by clap (see the command line's `--seed`).
        o.push((
            "seeds.master".to_string(),
            toml::Value::Integer(s.min(i64::MAX as u64) as i64),
        ));
    }
    if let Some(s) = steps {
        o.push((
            "time.steps".to_string(),
            toml::Value::Integer(s.min(i64::MAX as u64) as i64),
        ));
    }
    o
}

fn override_list(overrides: &[(String, toml::Value)]) -> String {
    overrides
        .iter()
        .map(|(k, v)| format!("{k} = {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Sets `a.b.c = value` in a TOML table, creating intermediate tables.
pub fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("`{key}` is not a dotted field path"));
    }
    let mut cur = table;
    for part in &parts[..parts.len() - 1] {
        let entry = cur
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => return Err(format!("`{part}` in `{key}` is not a table")),
        };
    }
    cur.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

fn dist3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Range checks producing errors that name the file and the field.
pub struct Validator<'a> {
    pub file: &'a str,
}

/// The longest name (a scenario's or a solver's `name`) in characters.
pub const MAX_NAME_CHARS: usize = 128;
/// The longest description in characters.
pub const MAX_DESCRIPTION_CHARS: usize = 4000;

impl Validator<'_> {
    /// A label shown in tables, plots and file contents (a name or a
    /// description): at most `max_chars` characters and no control
    /// characters (no line breaks, tabs, escapes), so that it reads the same
    /// in every format it reaches; markup characters are allowed and escaped
    /// by each renderer.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the field and the first offending
    /// character (as a code point) or the length.
    pub fn label(&self, field: &str, text: &str, max_chars: usize) -> Result<(), ScenarioError> {
        if let Some((i, c)) = text.chars().enumerate().find(|(_, c)| c.is_control()) {
            return Err(self.err(
                field,
                format!(
                    "holds the control character U+{:04X} at character {i}: a label is one line of printable text",
                    c as u32
                ),
            ));
        }
        let n = text.chars().count();
        if n > max_chars {
            return Err(self.err(
                field,
                format!("has {n} characters; at most {max_chars} are allowed"),
            ));
        }
        Ok(())
    }

    pub fn err(&self, field: &str, message: impl Into<String>) -> ScenarioError {
        ScenarioError::invalid(self.file, field, message)
    }
    pub fn finite(&self, field: &str, x: f64) -> Result<(), ScenarioError> {
        if x.is_finite() {
            Ok(())
        } else {
            Err(self.err(field, format!("{x} is not a finite number")))
        }
    }
    /// An integer count or size in `lo..=hi`, checked before anything is
    /// allocated from it.
    pub fn count(&self, field: &str, x: i64, lo: i64, hi: i64) -> Result<(), ScenarioError> {
        if (lo..=hi).contains(&x) {
            Ok(())
        } else {
            Err(self.err(
                field,
                format!("{x} is outside the allowed range {lo}..={hi}"),
            ))
        }
    }
    /// Like [`Validator::count`] for an unsigned value read from a flag or JSON.
    pub fn count_u64(&self, field: &str, x: u64, lo: i64, hi: i64) -> Result<(), ScenarioError> {
        match i64::try_from(x) {
            Ok(x) => self.count(field, x, lo, hi),
            Err(_) => Err(self.err(
                field,
                format!("{x} is outside the allowed range {lo}..={hi}"),
            )),
        }
    }
    pub fn finite2(&self, field: &str, x: [f64; 2]) -> Result<(), ScenarioError> {
        self.finite(field, x[0])?;
        self.finite(field, x[1])
    }
    /// lo ≤ x ≤ hi.
    pub fn range(&self, field: &str, x: f64, lo: f64, hi: f64) -> Result<(), ScenarioError> {
        if x.is_finite() && x >= lo && x <= hi {
            Ok(())
        } else {
            Err(self.err(
                field,
                if x.is_finite() {
                    format!("{x} is outside the allowed range [{lo}, {hi}]")
                } else {
                    format!("{x} is not a finite number (allowed range [{lo}, {hi}])")
                },
            ))
        }
    }
    /// lo < x ≤ hi.
    pub fn range_open_closed(
        &self,
        field: &str,
        x: f64,
        lo: f64,
        hi: f64,
    ) -> Result<(), ScenarioError> {
        if x.is_finite() && x > lo && x <= hi {
            Ok(())
        } else {
            Err(self.err(
                field,
                if x.is_finite() {
                    format!("{x} is outside the allowed range ({lo}, {hi}]")
                } else {
                    format!("{x} is not a finite number (allowed range ({lo}, {hi}])")
                },
            ))
        }
    }
    /// lo < x < hi.
    pub fn range_open_open(
        &self,
        field: &str,
        x: f64,
        lo: f64,
        hi: f64,
    ) -> Result<(), ScenarioError> {
        if x.is_finite() && x > lo && x < hi {
            Ok(())
        } else {
            Err(self.err(
                field,
                if x.is_finite() {
                    format!("{x} is outside the allowed range ({lo}, {hi})")
                } else {
                    format!("{x} is not a finite number (allowed range ({lo}, {hi}))")
                },
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_default_mission() {
        let s = Scenario::from_toml_str("", "empty.toml").unwrap();
        assert_eq!(s, Scenario::default());
        assert_eq!(s.time.steps, 600);
        assert_eq!(s.sea.waves.len(), 3);
    }

    #[test]
    fn resolved_scenario_round_trips_through_toml() {
        let loaded = Scenario::default()
            .prepare("x.toml", Path::new("."))
            .unwrap();
        let text = loaded.scenario.to_toml();
        let back = Scenario::from_toml_str(&text, "back.toml").unwrap();
        assert_eq!(back, loaded.scenario);
    }

    #[test]
    fn generated_starts_respect_the_collision_distance() {
        let mut s = Scenario::default();
        s.fleet.count = 10;
        let loaded = s.prepare("x.toml", Path::new(".")).unwrap();
        let st = &loaded.scenario.fleet.starts;
        assert_eq!(st.len(), 10);
        for i in 0..10 {
            assert!(st[i][2] >= 25.0 && st[i][2] <= 40.0);
            for j in 0..i {
                assert!(dist3(&st[i], &st[j]) >= 2.5);
            }
        }
    }

    #[test]
    fn default_sea_keeps_elevation_bounded() {
        let s = Scenario::default();
        let mut sc = s.clone();
        sc.castaways.positions = vec![[20.0, 20.0]];
        let truth = sc.truth_trajectories(None);
        assert_eq!(truth.len(), 601);
        let max_z = truth.iter().map(|r| r[0][2].abs()).fold(0.0, f64::max);
        assert!(max_z < 6.0, "elevation {max_z}");
    }
}
