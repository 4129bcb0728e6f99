//! The fixed benchmark subset shared by `benches/solvers.rs` (criterion),
//! `benches/instructions.rs` (gungraun) and the gate's work-count tool
//! (`benches/support/bench_gate.rs`).
//!
//! Each case is one frozen MPC problem (MODEL.md §7, paper eq. 8–13) of the
//! instance library `scenarios/instances/` (`castaway::instances`), with a
//! descriptive id `k<K>-c<C>-<label>`: horizon `K`, `C` targets in the agent's
//! cluster, and the instance's layout or size. Each backend is a built-in solver configuration
//! (`solvers/*.toml`), solved with an unlimited budget so that the work
//! counts (`SolveStats::nodes`, `evaluations`) are deterministic.
//!
//! `CASTAWAY_GATE_SLOWDOWN=<backend>` makes the benches and the work-count tool
//! run that backend twice per solve and add up its work: a deliberately slower
//! backend for the gate's self-test (`benches/gate --self-test`). Nothing else
//! reads it.

#![allow(dead_code)] // each bench target uses a different part of this module

use std::path::Path;

use castaway::instances::Instance;
use castaway::planners::{Budget, Plan, PlanError, Planner, SolverConfig, BUILTIN_SOLVERS};
use castaway::problem::{Objective, Problem, Visibility};
use castaway::scenario::Scenario;

/// The environment variable that slows one backend down (self-test only).
pub const SLOWDOWN_ENV: &str = "CASTAWAY_GATE_SLOWDOWN";

/// One frozen problem of the subset.
pub struct Case {
    pub id: &'static str,
    pub problem: Problem,
}

/// A benchmark case: its id, the frozen instance it loads and, if set, the
/// visibility mode its problem is switched to.
struct CaseSpec {
    id: &'static str,
    instance: &'static str,
    visibility: Option<Visibility>,
    /// A longer horizon for an instance without other drones (whose plans
    /// would have the instance's length).
    horizon: Option<usize>,
    /// The instance folder ([`INSTANCE_DIR`] unless set).
    folder: Option<&'static str>,
    /// If set, the objective its problem is switched to.
    objective: Option<Objective>,
}

/// The ids of the subset, in order.
pub const CASE_IDS: &[&str] = &[
    "k3-c1-small",
    "k3-c5-medium",
    "k3-c9-dense",
    "k5-c3-sparse",
    "k3-c5-expected",
    "k3-c5-expected-as-mean",
    "k3-c9-expected",
    "k3-c9-expected-as-mean",
    "k8-c1-small",
    "k3-c5-clutter-irf",
    "k3-c5-clutter-as-known",
];

/// The frozen instances (`scenarios/instances/<instance>.json`) behind the ids:
/// one drone and one castaway; five castaways up to 40 m apart with three other
/// drones; nine castaways close together under four other, overlapping drones;
/// and horizon 5 with three castaways spread apart. The `expected` cases are
/// problems of the robust configuration (`*-robust` sources: expected
/// visibility), each also switched to `mean` visibility: the reference of the
/// cost of bnb's expected-visibility bound on the very same problem.
const SPECS: &[CaseSpec] = &[
    CaseSpec {
        id: "k3-c1-small",
        instance: "k3-c01-n01-dense-t0010-a00",
        visibility: None,
        horizon: None,
        folder: None,
        objective: None,
    },
    CaseSpec {
        id: "k3-c5-medium",
        instance: "k3-c05-n04-sparse-t0010-a01",
        visibility: None,
        horizon: None,
        folder: None,
        objective: None,
    },
    CaseSpec {
        id: "k3-c9-dense",
        instance: "k3-c09-n05-dense-t0010-a01",
        visibility: None,
        horizon: None,
        folder: None,
        objective: None,
    },
    CaseSpec {
        id: "k5-c3-sparse",
        instance: "k5-c03-n04-sparse-t0010-a01",
        visibility: None,
        horizon: None,
        folder: None,
        objective: None,
    },
    CaseSpec {
        id: "k3-c5-expected",
        instance: "k3-c05-n04-sparse-robust-t0010-a01",
        visibility: None,
        horizon: None,
        folder: None,
        objective: None,
    },
    CaseSpec {
        id: "k3-c5-expected-as-mean",
        instance: "k3-c05-n04-sparse-robust-t0010-a01",
        visibility: Some(Visibility::Mean),
        horizon: None,
        folder: None,
        objective: None,
    },
    CaseSpec {
        id: "k3-c9-expected",
        instance: "k3-c09-n05-dense-robust-t0010-a01",
        visibility: None,
        horizon: None,
        folder: None,
        objective: None,
    },
    CaseSpec {
        id: "k3-c9-expected-as-mean",
        instance: "k3-c09-n05-dense-robust-t0010-a01",
        visibility: Some(Visibility::Mean),
        horizon: None,
        folder: None,
        objective: None,
    },
    CaseSpec {
        id: "k8-c1-small",
        instance: "k3-c01-n01-dense-t0010-a00",
        visibility: None,
        horizon: Some(8),
        folder: None,
        objective: None,
    },
    CaseSpec {
        id: "k3-c5-clutter-irf",
        instance: "k3-c05-n02-sparse-clutter-t0010-a01",
        visibility: None,
        horizon: None,
        folder: Some(CLUTTER_DIR),
        objective: None,
    },
    CaseSpec {
        id: "k3-c5-clutter-as-known",
        instance: "k3-c05-n02-sparse-clutter-t0010-a01",
        visibility: None,
        horizon: None,
        folder: Some(CLUTTER_DIR),
        objective: Some(Objective::Known),
    },
];

/// The frozen clutter instances (issue 24: `irf` objective, clutter density
/// 10⁻³ per m²), relative to the package root. The `clutter` cases are one of
/// them (five castaways spread wider than a footprint, one other drone, `mean`
/// visibility) with its `irf` objective and switched to `known`: the cost of
/// bnb's `irf` objective and bound against the very same problem.
pub const CLUTTER_DIR: &str = "scenarios/instances-clutter";

/// The backends of the subset: built-in solver names. Exhaustive is skipped
/// on `K = 5` (27⁵ sequences); the native MILP backends only with their feature.
pub fn backend_names() -> Vec<&'static str> {
    #[allow(unused_mut)]
    let mut names = vec![
        "exhaustive",
        "greedy",
        "centroid",
        "bnb",
        "bnb-continuous",
        "milp-microlp",
    ];
    #[cfg(feature = "cbc")]
    names.push("milp-cbc");
    #[cfg(feature = "highs")]
    names.push("milp-highs");
    names
}

/// Whether `backend` is benchmarked on `case`: beyond `K = 5` (the `K = 8`
/// case guards bnb's deeper horizons) only the lattice searches that stay fast.
pub fn runs_on(backend: &str, case: &Case) -> bool {
    if case.problem.horizon > 5 {
        return matches!(backend, "bnb" | "greedy" | "centroid");
    }
    !(backend == "exhaustive" && case.problem.horizon > 3)
}

/// Whether `benches/instructions.rs` measures `backend` on `case`: every
/// backend on the four literal cases; on the `expected` cases and their twins,
/// `bnb` (the ratio the gate guards) and `exhaustive` on `k3-c5-expected`;
/// on the `clutter` pair, `bnb` only.
/// Work counts cover every [`runs_on`] pair.
pub fn instruction_benched(backend: &str, case: &Case) -> bool {
    if !runs_on(backend, case) {
        return false;
    }
    if case.problem.horizon > 5 {
        return backend == "bnb";
    }
    if case.id.contains("clutter") {
        return backend == "bnb";
    }
    if !case.id.contains("expected") {
        return true;
    }
    backend == "bnb" || (backend == "exhaustive" && case.id == "k3-c5-expected")
}

/// The built-in configuration of `name`.
///
/// # Errors
/// An unknown name or an invalid built-in file.
pub fn solver(name: &str) -> Result<SolverConfig, String> {
    let (_, text) = BUILTIN_SOLVERS
        .iter()
        .find(|(n, _)| *n == name)
        .ok_or_else(|| format!("no built-in solver `{name}`"))?;
    SolverConfig::from_toml_str(text, name).map_err(|e| e.to_string())
}

/// A planner that solves twice and adds up the work (the self-test's slow backend).
struct Twice(Box<dyn Planner>);

impl Planner for Twice {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn plan(&mut self, problem: &Problem, budget: &Budget) -> Result<Plan, PlanError> {
        let first = self.0.plan(problem, budget)?;
        let mut second = self.0.plan(problem, budget)?;
        second.stats.nodes += first.stats.nodes;
        second.stats.evaluations += first.stats.evaluations;
        Ok(second)
    }
}

/// Whether `CASTAWAY_GATE_SLOWDOWN` names `backend`.
pub fn slowed(backend: &str) -> bool {
    std::env::var(SLOWDOWN_ENV).is_ok_and(|v| v.split(',').any(|b| b.trim() == backend))
}

/// Builds the planner of `name`, doubled if `CASTAWAY_GATE_SLOWDOWN` names it.
///
/// # Errors
/// As [`solver`]; a backend that is not compiled in.
pub fn planner(name: &str) -> Result<Box<dyn Planner>, String> {
    planner_with(name, slowed(name))
}

/// Builds the planner of `name`, doubled (solving twice) if `slow`.
///
/// # Errors
/// As [`planner`].
pub fn planner_with(name: &str, slow: bool) -> Result<Box<dyn Planner>, String> {
    let p = solver(name)?.build().map_err(|e| e.to_string())?;
    Ok(if slow { Box::new(Twice(p)) } else { p })
}

/// Header of the work-count table.
pub const WORKCOUNT_HEADER: &str = "backend,case,status,nodes,evaluations";

/// The work-count table (CSV): one solve per backend and case, unlimited
/// budget; a backend that fails has status `error` and zero work. `slow`
/// says which backends to double.
///
/// # Errors
/// A case or a backend that cannot be built.
pub fn workcounts_with(slow: &dyn Fn(&str) -> bool) -> Result<String, String> {
    use std::fmt::Write as _;
    let all = cases()?;
    let mut out = String::from(WORKCOUNT_HEADER);
    out.push('\n');
    for backend in backend_names() {
        for case in all.iter().filter(|c| runs_on(backend, c)) {
            let mut planner = planner_with(backend, slow(backend))?;
            let (status, nodes, evaluations) =
                match planner.plan(&case.problem, &Budget::unlimited()) {
                    Ok(plan) => (
                        plan.status.as_str(),
                        plan.stats.nodes,
                        plan.stats.evaluations,
                    ),
                    Err(_) => ("error", 0, 0),
                };
            let _ = writeln!(out, "{backend},{},{status},{nodes},{evaluations}", case.id);
        }
    }
    Ok(out)
}

/// The scenario of the mission bench, relative to the package root.
pub const BASE_SCENARIO: &str = "scenarios/paper-showcase.toml";

/// The frozen instance library, relative to the package root.
pub const INSTANCE_DIR: &str = "scenarios/instances";

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn build(spec: &CaseSpec) -> Result<Case, String> {
    let path = root()
        .join(spec.folder.unwrap_or(INSTANCE_DIR))
        .join(format!("{}.json", spec.instance));
    let mut problem = Instance::load(&path).map_err(|e| e.to_string())?.problem;
    if let Some(v) = spec.visibility {
        problem.visibility = v;
    }
    if let Some(o) = spec.objective {
        problem.objective = o;
    }
    if let Some(k) = spec.horizon {
        if !problem.others.is_empty() {
            return Err(format!(
                "case {}: a longer horizon needs an instance without other drones",
                spec.id
            ));
        }
        problem.horizon = k;
    }
    Ok(Case {
        id: spec.id,
        problem,
    })
}

/// Every case of the subset, in [`CASE_IDS`] order.
///
/// # Errors
/// A case that cannot be built (missing scenario file, …).
pub fn cases() -> Result<Vec<Case>, String> {
    SPECS.iter().map(build).collect()
}

/// One case by id.
///
/// # Errors
/// An unknown id or a case that cannot be built.
pub fn case(id: &str) -> Result<Case, String> {
    let spec = SPECS
        .iter()
        .find(|s| s.id == id)
        .ok_or_else(|| format!("no case `{id}`"))?;
    build(spec)
}

/// The closed-loop mission of the mission bench: the base scenario, `steps` steps.
///
/// # Errors
/// The scenario cannot be loaded.
pub fn mission_scenario() -> Result<castaway::scenario::LoadedScenario, String> {
    Scenario::load(&root().join(BASE_SCENARIO)).map_err(|e| e.to_string())
}

/// `n` estimates of one castaway to fuse by covariance intersection (paper
/// eq. 7): a common prior, updated by drones at `n` different altitudes
/// (noise variances `0.5, 1, 1.5, …`) that saw it at slightly different
/// places, as the fusion step of a mission meets them. Per-axis separable,
/// as every filter here makes them.
pub fn fusion_inputs(n: usize) -> Vec<castaway::estimate::kalman::Estimate> {
    use castaway::estimate::kalman::{Estimate, KalmanModel};
    use nalgebra::{Matrix4, Vector4};
    let kf = KalmanModel::new(1.0, 1.0);
    let prior = kf.predict(&Estimate {
        mean: Vector4::new(20.0, 20.0, 0.1, -0.05),
        cov: Matrix4::from_diagonal(&Vector4::new(2.0, 3.0, 1.0, 1.5)),
    });
    (0..n)
        .map(|i| {
            let i = i as f64;
            kf.update(&prior, [20.0 + 0.3 * i, 19.8 - 0.2 * i], 0.5 * (i + 1.0))
        })
        .collect()
}

/// `n` estimates of one castaway none of which dominates: each is sure of
/// a different mix of the two axes (position variances `1 + 3s` on x and
/// `4 − 3s` on y for `s` spread over [0, 1], velocity variances alike, with a
/// position–velocity correlation), so the CI optimum mixes several of them and
/// the weight search iterates (the active-set Newton path for `n ≥ 3`).
pub fn fusion_inputs_interior(n: usize) -> Vec<castaway::estimate::kalman::Estimate> {
    use castaway::estimate::kalman::Estimate;
    use nalgebra::{Matrix4, Vector4};
    (0..n)
        .map(|i| {
            let s = if n > 1 {
                i as f64 / (n - 1) as f64
            } else {
                0.0
            };
            let (vx, vy) = (1.0 + 3.0 * s, 4.0 - 3.0 * s);
            let mut cov = Matrix4::from_diagonal(&Vector4::new(vx, vy, 0.5 * vx, 0.5 * vy));
            // (x, v_x) = (0, 2) and (y, v_y) = (1, 3): correlated per axis.
            for (p, v, var) in [(0, 2, vx), (1, 3, vy)] {
                cov[(p, v)] = 0.3 * var;
                cov[(v, p)] = 0.3 * var;
            }
            Estimate {
                mean: Vector4::new(20.0 + 0.2 * i as f64, 20.0 - 0.1 * i as f64, 0.1, 0.0),
                cov,
            }
        })
        .collect()
}

/// A one-step closed-loop mission of the default scenario with `castaways`
/// castaways spread over ±`spread` m and `drones` drones (the gate's guards
/// of the cost in C and in N: clustering, fusion, planning).
///
/// # Errors
/// The scenario does not validate.
pub fn scaled_mission(
    castaways: usize,
    spread: f64,
    drones: usize,
) -> Result<castaway::scenario::LoadedScenario, String> {
    let text = format!(
        "[time]\nsteps = 1\n[castaways]\ncount = {castaways}\nspread = {spread:?}\n[fleet]\ncount = {drones}\nplacement_radius = {spread:?}\n"
    );
    let file = format!("scaled-c{castaways}-n{drones}.toml");
    Scenario::from_toml_str(&text, &file)
        .and_then(|s| s.prepare(&file, root()))
        .map_err(|e| e.to_string())
}

/// A dense crowd's GOSPA inputs (issue 28): `c` true positions uniform in a
/// square of `14.4·c` m² (the density of `scenarios/scale/dense-*`), and as
/// many estimates: two of three within about 1 m of their castaway, the
/// others left up to 8 m away (stale tracks that the crowd drifts through),
/// so every point has a score of neighbours within the cut-off of 10 m and
/// the crowd is one large component ([`castaway::gospa`]). Drawn by a
/// SplitMix64 stream of seed 28, so the bench needs no random generator.
pub fn dense_gospa_inputs(c: usize) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let mut state: u64 = 28;
    let mut unit = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let side = (14.4 * c as f64).sqrt();
    let truths: Vec<[f64; 2]> = (0..c)
        .map(|_| [side * (unit() - 0.5), side * (unit() - 0.5)])
        .collect();
    let estimates = truths
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let r = if k % 3 == 2 { 8.0 } else { 1.0 };
            [
                t[0] + r * (2.0 * unit() - 1.0),
                t[1] + r * (2.0 * unit() - 1.0),
            ]
        })
        .collect();
    (estimates, truths)
}

/// The recorded `steps`-step mission of `scenarios/scale/dense-c1000-n10.toml`
/// with `bnb`, and the solver (the output bench writes its run folder).
///
/// # Errors
/// The scenario cannot be loaded or the mission fails.
pub fn dense_crowd_mission(
    steps: usize,
) -> Result<(castaway::sim::MissionOutput, SolverConfig), String> {
    let loaded = Scenario::load(&root().join("scenarios/scale/dense-c1000-n10.toml"))
        .map_err(|e| e.to_string())?;
    let solver = solver("bnb")?;
    let opts = castaway::sim::MissionOptions {
        record: true,
        steps: Some(steps),
        ..Default::default()
    };
    let mut out = castaway::sim::run_mission(&loaded, &solver, opts).map_err(|e| e.to_string())?;
    fix_solve_times(&mut out);
    Ok((out, solver))
}

/// One anonymous frame for the association benches: `n` tracks of
/// castaways `spacing` m apart on a line under a drone at 40 m, each
/// detected 0.3 m off, among `clutter` false alarms spread over the
/// footprint; the settings of the robust clutter scenarios (JPDA unless
/// `method` says otherwise, P_G = 0.99, λ = 10⁻³, negative information).
/// With `spacing` 1 m every gate holds every detection: one cluster whose
/// joint hypotheses JPDA enumerates (the crowded case).
pub struct AssociationFrame {
    pub tracks: Vec<castaway::estimate::kalman::Estimate>,
    pub measurements: Vec<castaway::estimate::association::Measurement>,
    pub kalman: castaway::estimate::kalman::KalmanModel,
    pub settings: castaway::estimate::association::AssociationSettings,
    pub camera: [f64; 3],
    pub sigma: f64,
}

pub fn association_frame(
    n: usize,
    spacing: f64,
    clutter: usize,
    method: castaway::estimate::Association,
) -> AssociationFrame {
    use castaway::estimate::association::{AssociationSettings, Measurement};
    use castaway::estimate::kalman::{Estimate, KalmanModel};
    use nalgebra::{Matrix4, Vector4};
    let x0 = -(n as f64 - 1.0) * spacing / 2.0;
    let tracks = (0..n)
        .map(|i| Estimate {
            mean: Vector4::new(x0 + i as f64 * spacing, 0.0, 0.0, 0.0),
            cov: Matrix4::from_diagonal(&Vector4::new(1.2, 1.0, 0.5, 0.5)),
        })
        .collect();
    let mut measurements: Vec<Measurement> = (0..n)
        .map(|i| Measurement {
            y: [x0 + i as f64 * spacing + 0.3, -0.2 + 0.1 * (i % 3) as f64],
            origin: Some(i),
        })
        .collect();
    measurements.extend((0..clutter).map(|m| {
        let u = (m as f64 + 0.5) / clutter.max(1) as f64;
        Measurement {
            y: [-10.0 + 20.0 * u, 6.0 * (7.0 * u).sin()],
            origin: None,
        }
    }));
    measurements.sort_by(|a, b| a.y[0].total_cmp(&b.y[0]).then(a.y[1].total_cmp(&b.y[1])));
    AssociationFrame {
        tracks,
        measurements,
        kalman: KalmanModel::random_walk(1.0, 0.71),
        settings: AssociationSettings {
            method,
            gate_probability: 0.99,
            clutter_density: 1e-3,
            max_hypotheses: 10_000_000,
            negative_information: true,
        },
        camera: [0.0, 0.0, 40.0],
        sigma: 0.4,
    }
}

/// Every measured solve time of `out` set to 1 ms (wall and CPU), so that
/// writing its run folder formats the same digits on every run (the
/// recorded times vary from run to run, and with them the instructions of
/// formatting `solves.csv` and `summary.json`).
pub fn fix_solve_times(out: &mut castaway::sim::MissionOutput) {
    const FIXED_US: f64 = 1000.0;
    let mut wall = Vec::new();
    let mut cpu = Vec::new();
    for r in out.log.iter_mut().flat_map(|log| log.solves.iter_mut()) {
        r.wall_us = FIXED_US;
        wall.push(FIXED_US);
        if let Some(c) = r.cpu_us.as_mut() {
            *c = FIXED_US;
            cpu.push(FIXED_US);
        }
    }
    let m = &mut out.metrics;
    m.solve_time_us = castaway::metrics::Distribution::of(&wall);
    m.solve_cpu_us = castaway::metrics::Distribution::of(&cpu);
    m.deadline_misses = 0;
}
