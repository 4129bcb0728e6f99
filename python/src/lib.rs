//! `castaway._core`: the Python bindings of the castaway crate.
//!
//! Everything here wraps the crate; nothing is re-implemented: scenarios load
//! and resolve through `castaway::scenario`, problems are `castaway::problem`
//! problems scored by its `Evaluator`, solves build `castaway::planners`
//! backends and verify their plans with `castaway::verdict`, and missions are
//! `castaway::sim::Mission`s written by `castaway::output`. Errors become
//! Python exceptions carrying the crate's messages (the CLI's); no panic
//! crosses the boundary (every fallible call returns a `PyResult`).

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyKeyboardInterrupt, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use castaway::instances::Instance as CInstance;
use castaway::model::uav::Control;
use castaway::planners::lattice::Lattice;
use castaway::planners::{Budget, Plan, PlanError, PlanStatus, Planner, SolveStats, SolverConfig};
use castaway::problem::{Evaluation as CEvaluation, Evaluator as CEvaluator, Problem as CProblem};
use castaway::scenario::{LoadedScenario, Scenario as CScenario};
use castaway::sim::{
    complete_with_braking, AgentPlan, Mission as CMission, MissionOptions, MissionOutput, Pilot,
};

create_exception!(
    castaway,
    CastawayError,
    PyException,
    "Base class of castaway's errors."
);
create_exception!(
    castaway,
    InputError,
    PyValueError,
    "Bad input: a scenario, solver, instance or argument that does not parse or holds an impossible value (the CLI's exit 2). The message names the file, the field and the allowed range."
);
create_exception!(
    castaway,
    SimulationError,
    CastawayError,
    "A mission or solve could not run (e.g. a backend that is not compiled in)."
);

fn input_err(e: impl ToString) -> PyErr {
    InputError::new_err(e.to_string())
}

fn sim_err(e: impl ToString) -> PyErr {
    SimulationError::new_err(e.to_string())
}

/// A JSON value as a Python object (through the `json` module).
fn json_to_py(py: Python<'_>, value: &impl serde::Serialize) -> PyResult<PyObject> {
    let text = serde_json::to_string(value).map_err(sim_err)?;
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}

/// A Python object as JSON text (numpy arrays and scalars as lists and numbers).
fn py_to_json(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    let py = obj.py();
    let default = py.import("castaway._util")?.getattr("json_default")?;
    let kwargs = PyDict::new(py);
    kwargs.set_item("default", default)?;
    obj.py()
        .import("json")?
        .call_method("dumps", (obj,), Some(&kwargs))?
        .extract()
}

/// A Python value as a TOML value (bool, int, float, str, list, dict).
fn py_to_toml(obj: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if let Ok(b) = obj.downcast::<pyo3::types::PyBool>() {
        return Ok(toml::Value::Boolean(b.is_true()));
    }
    if obj.is_instance_of::<pyo3::types::PyInt>() {
        return Ok(toml::Value::Integer(obj.extract::<i64>()?));
    }
    if obj.is_instance_of::<pyo3::types::PyFloat>() {
        return Ok(toml::Value::Float(obj.extract::<f64>()?));
    }
    if let Ok(s) = obj.extract::<String>() {
        return Ok(toml::Value::String(s));
    }
    if let Ok(d) = obj.downcast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, v) in d.iter() {
            t.insert(k.extract::<String>()?, py_to_toml(&v)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if let Ok(items) = obj.try_iter() {
        let mut out = Vec::new();
        for item in items {
            out.push(py_to_toml(&item?)?);
        }
        return Ok(toml::Value::Array(out));
    }
    // numpy scalars and other numbers.
    if let Ok(i) = obj.extract::<i64>() {
        return Ok(toml::Value::Integer(i));
    }
    if let Ok(x) = obj.extract::<f64>() {
        return Ok(toml::Value::Float(x));
    }
    Err(PyTypeError::new_err(format!(
        "cannot use {} as a scenario value",
        obj.repr()?
    )))
}

/// Controls from an array-like of shape (k, 3) or (3,).
fn controls_of(obj: &Bound<'_, PyAny>) -> PyResult<Vec<Control>> {
    let controls: Vec<Control> = if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, f64>>() {
        let v = a.as_array();
        if v.ncols() != 3 {
            return Err(PyValueError::new_err(format!(
                "controls must have shape (k, 3), not {:?}",
                v.shape()
            )));
        }
        v.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect()
    } else if let Ok(a) = obj.extract::<PyReadonlyArray1<'_, f64>>() {
        let v = a.as_array();
        if v.len() != 3 {
            return Err(PyValueError::new_err(format!(
                "a single control must have shape (3,), not {:?}",
                v.shape()
            )));
        }
        vec![[v[0], v[1], v[2]]]
    } else if let Ok(v) = obj.extract::<Vec<[f64; 3]>>() {
        v
    } else if let Ok(u) = obj.extract::<[f64; 3]>() {
        vec![u]
    } else {
        return Err(PyTypeError::new_err(
            "controls must be an array-like of shape (k, 3) (accelerations per axis, m/s²) or (3,)",
        ));
    };
    if !controls.iter().flatten().all(|x| x.is_finite()) {
        return Err(PyValueError::new_err("controls hold a non-finite number"));
    }
    Ok(controls)
}

fn controls_array<'py>(py: Python<'py>, c: &[Control]) -> Bound<'py, PyArray2<f64>> {
    let mut a = Array2::<f64>::zeros((c.len(), 3));
    for (i, u) in c.iter().enumerate() {
        for (j, x) in u.iter().enumerate() {
            a[(i, j)] = *x;
        }
    }
    a.into_pyarray(py)
}

fn rows_array<'py, const N: usize>(
    py: Python<'py>,
    rows: &[[f64; N]],
) -> Bound<'py, PyArray2<f64>> {
    let mut a = Array2::<f64>::zeros((rows.len(), N));
    for (i, r) in rows.iter().enumerate() {
        for (j, x) in r.iter().enumerate() {
            a[(i, j)] = *x;
        }
    }
    a.into_pyarray(py)
}

// ---------------------------------------------------------------- scenarios

/// A validated, fully resolved scenario (a `castaway run` scenario file).
#[pyclass(module = "castaway", frozen)]
#[derive(Clone)]
pub struct Scenario {
    loaded: LoadedScenario,
    text: String,
    path: PathBuf,
    overrides: Vec<(String, toml::Value)>,
}

impl Scenario {
    fn build(
        text: String,
        path: PathBuf,
        overrides: Vec<(String, toml::Value)>,
    ) -> PyResult<Scenario> {
        let loaded =
            CScenario::load_text_with_overrides(&text, &path, &overrides).map_err(input_err)?;
        Ok(Scenario {
            loaded,
            text,
            path,
            overrides,
        })
    }

    /// This scenario with more overrides (dotted field paths).
    fn overridden(&self, more: Vec<(String, toml::Value)>) -> PyResult<Scenario> {
        if more.is_empty() {
            return Ok(self.clone());
        }
        let mut overrides = self.overrides.clone();
        overrides.extend(more);
        Scenario::build(self.text.clone(), self.path.clone(), overrides)
    }
}

#[pymethods]
impl Scenario {
    /// Loads, validates and resolves a scenario file (as `castaway check`).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Scenario> {
        let text = std::fs::read_to_string(&path).map_err(|source| {
            input_err(castaway::error::ScenarioError::Io {
                file: path.display().to_string(),
                source,
            })
        })?;
        Scenario::build(text, path, Vec::new())
    }

    /// Parses a scenario from TOML text; `name` defaults to "scenario" and a
    /// replay file is looked for relative to `base_dir` (default: the
    /// working directory).
    #[staticmethod]
    #[pyo3(signature = (text, name = None, base_dir = None))]
    fn from_toml(
        text: String,
        name: Option<String>,
        base_dir: Option<PathBuf>,
    ) -> PyResult<Scenario> {
        let file = format!("{}.toml", name.as_deref().unwrap_or("scenario"));
        let path = base_dir.unwrap_or_else(|| PathBuf::from(".")).join(file);
        Scenario::build(text, path, Vec::new())
    }

    /// The fully resolved scenario as a dict: what `castaway check` prints.
    fn resolved(&self, py: Python<'_>) -> PyResult<PyObject> {
        let value: toml::Value =
            toml::from_str(&self.loaded.scenario.to_toml()).map_err(sim_err)?;
        json_to_py(py, &value)
    }

    /// The fully resolved scenario as TOML text (`castaway check`).
    fn to_toml(&self) -> String {
        self.loaded.scenario.resolved_toml()
    }

    /// The scenario with fields replaced before validation: keys are dotted
    /// field paths (`"fleet.count"`, `"seeds.master"`), values TOML values
    /// (bool, int, float, str, list, dict). Generated starts are drawn after
    /// the overrides.
    fn with_overrides(&self, overrides: &Bound<'_, PyDict>) -> PyResult<Scenario> {
        let mut more = Vec::new();
        for (k, v) in overrides.iter() {
            more.push((k.extract::<String>()?, py_to_toml(&v)?));
        }
        self.overridden(more)
    }

    #[getter]
    fn name(&self) -> String {
        self.loaded.scenario.name.clone()
    }
    #[getter]
    fn source(&self) -> String {
        self.loaded.source.clone()
    }
    #[getter]
    fn steps(&self) -> usize {
        self.loaded.scenario.steps()
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.loaded.scenario.seeds.master
    }
    #[getter]
    fn agents(&self) -> usize {
        self.loaded.scenario.fleet.count as usize
    }
    #[getter]
    fn targets(&self) -> usize {
        self.loaded.scenario.castaways.positions.len()
    }
    fn __repr__(&self) -> String {
        format!(
            "Scenario({:?}, agents={}, targets={}, steps={}, seed={})",
            self.loaded.scenario.name,
            self.agents(),
            self.targets(),
            self.steps(),
            self.seed()
        )
    }
}

fn scenario_of(obj: &Bound<'_, PyAny>) -> PyResult<Scenario> {
    if let Ok(s) = obj.extract::<Scenario>() {
        return Ok(s);
    }
    if let Ok(p) = obj.extract::<PathBuf>() {
        return Scenario::load(p);
    }
    Err(PyTypeError::new_err(
        "scenario must be a castaway.Scenario or a path to a scenario file",
    ))
}

/// The scenario with `--seed` and `--steps` applied as `castaway run` does.
fn with_seed_steps(s: &Scenario, seed: Option<u64>, steps: Option<u64>) -> PyResult<Scenario> {
    if seed.is_some_and(|x| x > i64::MAX as u64) {
        return Err(input_err(format!(
            "seed {} is outside 0..={}",
            seed.unwrap_or(0),
            i64::MAX
        )));
    }
    s.overridden(castaway::scenario::seed_steps_overrides(seed, steps))
}

// ---------------------------------------------------------------- problems

/// One MPC problem: one agent at one step (`castaway::problem::Problem`).
#[pyclass(module = "castaway", frozen)]
#[derive(Clone)]
pub struct Problem {
    inner: Arc<CProblem>,
}

#[pymethods]
impl Problem {
    /// A problem from a dict (the `problem` object of an instance file).
    #[staticmethod]
    fn from_dict(d: &Bound<'_, PyAny>) -> PyResult<Problem> {
        Problem::from_json(&py_to_json(d)?)
    }
    /// A problem from JSON text.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Problem> {
        let p: CProblem =
            serde_json::from_str(text).map_err(|e| input_err(format!("problem: {e}")))?;
        p.validate()
            .map_err(|e| input_err(format!("problem: {e}")))?;
        Ok(Problem { inner: Arc::new(p) })
    }
    /// The problem as a dict (the instance files' `problem` object).
    fn to_dict(&self, py: Python<'_>) -> PyResult<PyObject> {
        json_to_py(py, &*self.inner)
    }
    #[getter]
    fn agent(&self) -> usize {
        self.inner.agent
    }
    #[getter]
    fn step(&self) -> usize {
        self.inner.step
    }
    #[getter]
    fn horizon(&self) -> usize {
        self.inner.horizon
    }
    /// The agent's state `[x, y, z, vx, vy, vz]`.
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.state.to_vec().into_pyarray(py)
    }
    /// Indices of the targets of the agent's cluster.
    #[getter]
    fn target_ids(&self) -> Vec<usize> {
        self.inner.targets.iter().map(|t| t.target).collect()
    }
    /// Fused means `[x, y, vx, vy]` of those targets, shape (C, 4).
    #[getter]
    fn target_means<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let rows: Vec<[f64; 4]> = self.inner.targets.iter().map(|t| t.mean).collect();
        rows_array(py, &rows)
    }
    /// Their covariances, shape (C, 4, 4).
    #[getter]
    fn target_covs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let n = self.inner.targets.len();
        let flat: Vec<f64> = self
            .inner
            .targets
            .iter()
            .flat_map(|t| t.cov.iter().flatten().copied())
            .collect();
        flat.into_pyarray(py).reshape([n, 4, 4])
    }
    /// Indices of the other agents.
    #[getter]
    fn other_ids(&self) -> Vec<usize> {
        self.inner.others.iter().map(|o| o.agent).collect()
    }
    /// Their planned positions at steps 1..=K, shape (M, K, 3).
    #[getter]
    fn other_positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let (m, k) = (self.inner.others.len(), self.inner.horizon);
        let flat: Vec<f64> = self
            .inner
            .others
            .iter()
            .flat_map(|o| o.positions.iter().flatten().copied())
            .collect();
        flat.into_pyarray(py).reshape([m, k, 3])
    }
    /// The previous plan shifted one step (K, 3), or None.
    #[getter]
    fn warm_start<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f64>>> {
        self.inner
            .warm_start
            .as_ref()
            .map(|w| controls_array(py, w))
    }
    #[getter]
    fn collision_distance(&self) -> f64 {
        self.inner.collision_distance
    }
    /// The per-axis acceleration limit (m/s²).
    #[getter]
    fn max_accel(&self) -> f64 {
        self.inner.uav.max_force() / self.inner.uav.mass
    }
    /// The controls of the `levels`-level lattice (MODEL.md §8), shape (levels³, 3).
    #[pyo3(signature = (levels = 3))]
    fn lattice<'py>(&self, py: Python<'py>, levels: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
        if !(2..=9).contains(&levels) {
            return Err(input_err(format!("levels {levels} is outside 2..=9")));
        }
        Ok(controls_array(
            py,
            &Lattice::new(levels, &self.inner.uav).controls,
        ))
    }
    /// `controls` (k ≤ K rows) completed by braking toward hover to K rows:
    /// the plan the harness flies for fewer than K given controls.
    fn complete(&self, py: Python<'_>, controls: &Bound<'_, PyAny>) -> PyResult<Py<PyArray2<f64>>> {
        let c = controls_of(controls)?;
        let p = &self.inner;
        Ok(controls_array(py, &complete_with_braking(&p.uav, &p.state, &c, p.horizon)).unbind())
    }
    fn __eq__(&self, other: &Problem) -> bool {
        self.inner == other.inner
    }
    fn __repr__(&self) -> String {
        format!(
            "Problem(agent={}, step={}, horizon={}, targets={}, others={})",
            self.inner.agent,
            self.inner.step,
            self.inner.horizon,
            self.inner.targets.len(),
            self.inner.others.len()
        )
    }
}

fn problem_of(obj: &Bound<'_, PyAny>) -> PyResult<Problem> {
    if let Ok(p) = obj.extract::<Problem>() {
        return Ok(p);
    }
    if let Ok(i) = obj.extract::<Instance>() {
        return Ok(i.problem());
    }
    if obj.is_instance_of::<PyDict>() {
        return Problem::from_dict(obj);
    }
    Err(PyTypeError::new_err(
        "problem must be a castaway.Problem, a castaway.Instance or a dict",
    ))
}

self_cell::self_cell!(
    struct EvalCell {
        owner: Arc<CProblem>,
        #[covariant]
        dependent: CEvaluator,
    }
);

/// The true-objective evaluator of one problem (prepared once).
#[pyclass(module = "castaway", frozen)]
pub struct Evaluator {
    cell: EvalCell,
}

/// The evaluator's verdict on one control sequence.
#[pyclass(module = "castaway", frozen, get_all)]
pub struct Evaluation {
    /// True objective J = Σ_k Σ_j tr(P_k) along the trajectory (even if infeasible).
    objective: f64,
    feasible: bool,
    /// The first violated limit, `"Kind@step"` as in solves.csv, or None.
    violation: Option<String>,
    /// (target, step) pairs the agent observes.
    observations: usize,
    /// The tie-break of equal-J plans (distance to the pursuit point at K).
    pursuit: f64,
    states_: Vec<[f64; 6]>,
}

fn violation_text(e: &CEvaluation) -> Option<String> {
    e.violation.map(|v| format!("{:?}@{}", v.kind, v.step))
}

#[pymethods]
impl Evaluation {
    /// States at steps 0..=K, shape (K + 1, 6).
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        rows_array(py, &self.states_)
    }
    fn __repr__(&self) -> String {
        format!(
            "Evaluation(objective={}, feasible={}, violation={:?})",
            self.objective, self.feasible, self.violation
        )
    }
}

const CHUNK: usize = 8192;

/// `evaluate_many`'s result: objectives and feasibility per plan.
type Scores<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<bool>>);

/// One proposal as Python sees it: agent, controls (K, 3), problem.
type Proposal<'py> = (usize, Bound<'py, PyArray2<f64>>, Problem);

#[pymethods]
impl Evaluator {
    #[new]
    fn new(problem: &Bound<'_, PyAny>) -> PyResult<Evaluator> {
        let p = problem_of(problem)?;
        let cell = EvalCell::try_new(p.inner.clone(), |p| CEvaluator::new(p))
            .map_err(|e| input_err(format!("problem: {e}")))?;
        Ok(Evaluator { cell })
    }
    /// Scores one control sequence of shape (K, 3).
    fn evaluate(&self, controls: &Bound<'_, PyAny>) -> PyResult<Evaluation> {
        let c = controls_of(controls)?;
        let ev = self.cell.borrow_dependent();
        if c.len() != ev.horizon() {
            return Err(PyValueError::new_err(format!(
                "{} controls for a horizon of {}",
                c.len(),
                ev.horizon()
            )));
        }
        let e = ev.evaluate(&c);
        Ok(Evaluation {
            objective: e.objective,
            feasible: e.feasible,
            violation: violation_text(&e),
            observations: e.observations,
            pursuit: e.pursuit,
            states_: e.states,
        })
    }
    /// Scores a batch of plans of shape (M, K, 3) without the GIL; returns
    /// (objectives (M,), feasible (M,)).
    fn evaluate_many<'py>(
        &self,
        py: Python<'py>,
        plans: PyReadonlyArray3<'py, f64>,
    ) -> PyResult<Scores<'py>> {
        let ev = self.cell.borrow_dependent();
        let k = ev.horizon();
        let shape = plans.shape().to_vec();
        if shape[1] != k || shape[2] != 3 {
            return Err(PyValueError::new_err(format!(
                "plans must have shape (M, {k}, 3), not {shape:?}"
            )));
        }
        let owned;
        let data: &[f64] = match plans.as_slice() {
            Ok(s) => s,
            Err(_) => {
                owned = plans.as_array().iter().copied().collect::<Vec<f64>>();
                &owned
            }
        };
        let m = shape[0];
        let mut objectives = vec![0.0; m];
        let mut feasible = vec![false; m];
        for start in (0..m).step_by(CHUNK) {
            let end = (start + CHUNK).min(m);
            let (jo, fe) = (&mut objectives[start..end], &mut feasible[start..end]);
            let block = &data[start * k * 3..end * k * 3];
            py.allow_threads(|| evaluate_block(ev, block, k, jo, fe));
            py.check_signals()?;
        }
        Ok((objectives.into_pyarray(py), feasible.into_pyarray(py)))
    }
    #[getter]
    fn horizon(&self) -> usize {
        self.cell.borrow_dependent().horizon()
    }
    #[getter]
    fn problem(&self) -> Problem {
        Problem {
            inner: self.cell.borrow_owner().clone(),
        }
    }
}

fn evaluate_block(ev: &CEvaluator<'_>, block: &[f64], k: usize, jo: &mut [f64], fe: &mut [bool]) {
    let mut buf: Vec<Control> = vec![[0.0; 3]; k];
    for (i, plan) in block.chunks_exact(k * 3).enumerate() {
        for (s, u) in buf.iter_mut().enumerate() {
            *u = [plan[3 * s], plan[3 * s + 1], plan[3 * s + 2]];
        }
        let e = ev.evaluate(&buf);
        jo[i] = e.objective;
        fe[i] = e.feasible;
    }
}

/// The reference of the `evaluate_many` benchmark: the Rust evaluator on the
/// same plans (converted beforehand), timed in Rust; returns seconds.
#[pyfunction]
fn _rust_evaluate_seconds(
    py: Python<'_>,
    ev: PyRef<'_, Evaluator>,
    plans: PyReadonlyArray3<'_, f64>,
) -> f64 {
    let k = ev.horizon();
    let plans: Vec<Vec<Control>> = plans
        .as_array()
        .outer_iter()
        .map(|p| p.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect())
        .collect();
    let e = ev.cell.borrow_dependent();
    py.allow_threads(|| {
        let start = Instant::now();
        let mut sink = 0.0;
        let mut feasible = 0usize;
        for p in &plans {
            let r = e.evaluate(std::hint::black_box(&p[..k.min(p.len())]));
            sink += r.objective;
            feasible += usize::from(r.feasible);
        }
        std::hint::black_box((sink, feasible));
        start.elapsed().as_secs_f64()
    })
}

// ---------------------------------------------------------------- instances

/// One frozen instance (`scenarios/instances/*.json`).
#[pyclass(module = "castaway", frozen)]
#[derive(Clone)]
pub struct Instance {
    inner: Arc<CInstance>,
    problem: Arc<CProblem>,
}

impl Instance {
    fn wrap(i: CInstance) -> Instance {
        let problem = Arc::new(i.problem.clone());
        Instance {
            inner: Arc::new(i),
            problem,
        }
    }
}

#[pymethods]
impl Instance {
    /// Loads and checks one instance file.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Instance> {
        CInstance::load(&path)
            .map(Instance::wrap)
            .map_err(input_err)
    }
    #[getter]
    fn id(&self) -> String {
        self.inner.id.clone()
    }
    #[getter]
    fn problem(&self) -> Problem {
        Problem {
            inner: self.problem.clone(),
        }
    }
    /// The stored optimum: dict with `objective`, `controls` (K, 3),
    /// `solver`, `nodes`, `observations`; None when absent.
    #[getter]
    fn optimum(&self, py: Python<'_>) -> PyResult<Option<PyObject>> {
        let Some(o) = &self.inner.optimum else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("objective", o.objective)?;
        d.set_item("controls", controls_array(py, &o.controls))?;
        d.set_item("solver", &o.solver)?;
        d.set_item("nodes", o.nodes)?;
        d.set_item("observations", o.observations)?;
        Ok(Some(d.into_any().unbind()))
    }
    /// The instance's tags (layout, targets, spread, footprint, …) as a dict.
    #[getter]
    fn tags(&self, py: Python<'_>) -> PyResult<PyObject> {
        json_to_py(py, &self.inner.tags)
    }
    /// Where it was extracted (scenario, seed, step, agent) as a dict.
    #[getter]
    fn source(&self, py: Python<'_>) -> PyResult<PyObject> {
        json_to_py(py, &self.inner.source)
    }
    fn __repr__(&self) -> String {
        format!("Instance({:?})", self.inner.id)
    }
}

/// Every instance of a folder, in file-name order.
#[pyfunction]
fn load_instances(folder: PathBuf) -> PyResult<Vec<Instance>> {
    castaway::instances::load_dir(&folder)
        .map(|v| v.into_iter().map(Instance::wrap).collect())
        .map_err(input_err)
}

// ---------------------------------------------------------------- solves

fn resolve_solver(spec: &str, solvers_dir: &Path) -> PyResult<SolverConfig> {
    SolverConfig::resolve(spec, solvers_dir).map_err(input_err)
}

/// One verified solve.
#[pyclass(module = "castaway", frozen, get_all)]
pub struct SolveResult {
    /// The verified status (`castaway::verdict`): `optimal`, `heuristic`,
    /// `time_limit`, …, `claimed_optimal_infeasible`, `failed`, `unsupported`.
    status: String,
    /// What the backend claimed.
    claimed: String,
    /// True J of the plan (by the evaluator); None when not finite or no plan.
    objective: Option<f64>,
    feasible: bool,
    violation: Option<String>,
    nodes: u64,
    evaluations: u64,
    bound: Option<f64>,
    surrogate: Option<f64>,
    wall_us: f64,
    error: Option<String>,
    controls_: Vec<Control>,
}

#[pymethods]
impl SolveResult {
    /// The plan, shape (K, 3).
    #[getter]
    fn controls<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        controls_array(py, &self.controls_)
    }
    fn __repr__(&self) -> String {
        format!(
            "SolveResult(status={:?}, objective={:?}, nodes={}, evaluations={})",
            self.status, self.objective, self.nodes, self.evaluations
        )
    }
}

/// The Python view of the crate's one verified solve ([`castaway::verdict`]).
fn solve_result(v: castaway::verdict::VerifiedSolve) -> SolveResult {
    let stats = v.stats();
    SolveResult {
        status: v.status.as_str().to_string(),
        claimed: v
            .claimed
            .map_or_else(|| v.status.as_str().to_string(), |c| c.as_str().to_string()),
        objective: v.objective(),
        feasible: v.feasible(),
        violation: v.evaluation.as_ref().and_then(violation_text),
        nodes: stats.nodes,
        evaluations: stats.evaluations,
        bound: stats.bound,
        surrogate: stats.surrogate_objective,
        wall_us: v.wall.as_secs_f64() * 1e6,
        error: if v.plan.is_none() {
            v.error.clone()
        } else {
            None
        },
        controls_: v.plan.map(|p| p.controls).unwrap_or_default(),
    }
}

/// Solves one problem with a named solver (or a solver file) and verifies
/// the plan with the evaluator. Ctrl-C raises `KeyboardInterrupt` at once
/// (the solve runs on its own thread and is abandoned).
#[pyfunction]
#[pyo3(signature = (problem, solver = "bnb", budget = None, time_limit_ms = None, seed = 0, solvers_dir = "solvers"))]
fn solve(
    py: Python<'_>,
    problem: &Bound<'_, PyAny>,
    solver: &str,
    budget: Option<u64>,
    time_limit_ms: Option<f64>,
    seed: u64,
    solvers_dir: &str,
) -> PyResult<SolveResult> {
    let p = problem_of(problem)?;
    let mut cfg = resolve_solver(solver, Path::new(solvers_dir))?;
    if let Some(t) = time_limit_ms {
        cfg.time_limit_ms = Some(t);
    }
    if budget == Some(0) {
        return Err(input_err("budget 0 is outside 1..=1e12 evaluations"));
    }
    cfg.validate(solver).map_err(input_err)?;
    let limits = castaway::planners::Limits::of(&cfg).capped_at(budget);
    let inner = p.inner.clone();
    let (done, result) = std::sync::mpsc::channel();
    // The planner is built on the solve's thread too: an external planner's
    // start (its `hello`) is part of what Ctrl-C must interrupt.
    std::thread::Builder::new()
        .name("castaway-solve".into())
        .spawn(move || {
            let solved = cfg.build().map(|mut planner| {
                planner.set_seed(seed);
                solve_result(castaway::verdict::verified_solve(
                    planner.as_mut(),
                    &inner,
                    &limits,
                ))
            });
            let _ = done.send(solved.map_err(|e| e.to_string()));
        })
        .map_err(sim_err)?;
    wait_interruptibly(py, result)?.map_err(sim_err)
}

/// Waits for a solve running on its own thread, checking Python's signals
/// every 20 ms, so that Ctrl-C raises `KeyboardInterrupt` at once. The
/// interrupted solve's thread is left to end at its own limits (an external
/// planner's at its startup or solve timeout); its result and its planner,
/// an external child included, are then dropped.
fn wait_interruptibly<T: Send>(
    py: Python<'_>,
    mut result: std::sync::mpsc::Receiver<T>,
) -> PyResult<T> {
    use std::sync::mpsc::RecvTimeoutError;
    loop {
        // The receiver is not `Sync`: it moves into the GIL-free wait and back.
        let (back, got) = py.allow_threads(move || {
            let got = result.recv_timeout(std::time::Duration::from_millis(20));
            (result, got)
        });
        result = back;
        match got {
            Ok(r) => return Ok(r),
            Err(RecvTimeoutError::Timeout) => py.check_signals()?,
            Err(RecvTimeoutError::Disconnected) => {
                return Err(sim_err("the solve's thread ended without a result"))
            }
        }
    }
}

// ---------------------------------------------------------------- missions

/// A Python callable as a backend: `planner(problem) -> controls` (k ≤ K
/// rows, completed by braking toward hover). An exception is a failed solve
/// with its traceback as the row's error; KeyboardInterrupt stops the mission.
struct PyPlanner {
    callable: Arc<Py<PyAny>>,
    interrupt: Arc<Mutex<Option<PyErr>>>,
}

fn traceback_text(py: Python<'_>, e: &PyErr) -> String {
    let formatted = py.import("traceback").and_then(|tb| {
        tb.call_method1(
            "format_exception",
            (e.get_type(py), e.value(py), e.traceback(py)),
        )?
        .extract::<Vec<String>>()
    });
    match formatted {
        Ok(lines) => lines.concat().trim_end().to_string(),
        Err(_) => e.to_string(),
    }
}

impl Planner for PyPlanner {
    fn name(&self) -> &str {
        "python"
    }
    fn plan(&mut self, problem: &CProblem, _budget: &Budget) -> Result<Plan, PlanError> {
        Python::with_gil(|py| {
            let arg = Problem {
                inner: Arc::new(problem.clone()),
            };
            let fail = |reason: String| PlanError::Backend {
                backend: "python",
                reason,
            };
            let ret = match self.callable.bind(py).call1((arg,)) {
                Ok(r) => r,
                Err(e) => {
                    let text = traceback_text(py, &e);
                    if e.is_instance_of::<PyKeyboardInterrupt>(py) {
                        if let Ok(mut slot) = self.interrupt.lock() {
                            *slot = Some(e);
                        }
                    }
                    return Err(fail(text));
                }
            };
            let controls = controls_of(&ret).map_err(|e| fail(traceback_text(py, &e)))?;
            if controls.len() > problem.horizon {
                return Err(fail(format!(
                    "the planner returned {} controls for a horizon of {}",
                    controls.len(),
                    problem.horizon
                )));
            }
            Ok(Plan {
                controls: complete_with_braking(
                    &problem.uav,
                    &problem.state,
                    &controls,
                    problem.horizon,
                ),
                status: PlanStatus::Heuristic,
                objective: None,
                stats: SolveStats::default(),
            })
        })
    }
}

/// What `summary.json` records of a Python planner.
#[derive(serde::Serialize)]
struct PythonPlannerLabel {
    name: String,
    description: String,
    backend: PythonBackend,
}

#[derive(serde::Serialize)]
struct PythonBackend {
    python: PythonCallable,
}

#[derive(serde::Serialize)]
struct PythonCallable {
    callable: String,
}

impl castaway::output::PlannerLabel for PythonPlannerLabel {
    fn horizon_for(&self, scenario_horizon: usize) -> usize {
        scenario_horizon
    }
}

/// What flies a mission: a solver configuration or a Python callable.
enum Flyer {
    Solver(SolverConfig),
    Python {
        config: SolverConfig,
        label: PythonPlannerLabel,
        callable: Arc<Py<PyAny>>,
    },
}

fn flyer(
    py: Python<'_>,
    solver: &str,
    planner: Option<Py<PyAny>>,
    name: Option<String>,
    solvers_dir: &str,
) -> PyResult<Flyer> {
    let Some(callable) = planner else {
        return Ok(Flyer::Solver(resolve_solver(
            solver,
            Path::new(solvers_dir),
        )?));
    };
    if !callable.bind(py).is_callable() {
        return Err(PyTypeError::new_err("planner must be callable"));
    }
    let qualname = callable
        .bind(py)
        .getattr("__qualname__")
        .or_else(|_| {
            callable
                .bind(py)
                .getattr("__class__")?
                .getattr("__qualname__")
        })
        .and_then(|q| q.extract::<String>())
        .unwrap_or_else(|_| "planner".into());
    let name = name.unwrap_or_else(|| format!("python:{qualname}"));
    // The configuration of the rows: its name, no horizon override, no budget.
    let mut config = resolve_solver("greedy", Path::new(solvers_dir))?;
    config.name = name.clone();
    config.description = format!("Python callable {qualname}");
    config.horizon = None;
    config.time_limit_ms = None;
    config.max_evaluations = None;
    Ok(Flyer::Python {
        config,
        label: PythonPlannerLabel {
            name,
            description: format!(
                "the Python callable {qualname} given to castaway.run_mission; its plans are verified like any backend's"
            ),
            backend: PythonBackend {
                python: PythonCallable {
                    callable: qualname,
                },
            },
        },
        callable: Arc::new(callable),
    })
}

/// A finished mission: metrics, the scenario as run, and its tables.
#[pyclass(module = "castaway", frozen)]
pub struct MissionResult {
    output: MissionOutput,
    solver: String,
}

fn tables_of(py: Python<'_>, out: &MissionOutput) -> PyResult<PyObject> {
    let d = PyDict::new(py);
    if let Some(log) = &out.log {
        let csv = |name: &str, bytes: Result<Vec<u8>, castaway::files::OutputError>| {
            bytes
                .map(|b| (name.to_string(), String::from_utf8_lossy(&b).into_owned()))
                .map_err(sim_err)
        };
        for (name, text) in [
            csv(
                "agents",
                castaway::files::csv_bytes(Path::new("agents.csv"), &log.agents),
            )?,
            csv(
                "targets",
                castaway::files::csv_bytes(Path::new("targets.csv"), &log.targets),
            )?,
            csv(
                "measurements",
                castaway::files::csv_bytes(Path::new("measurements.csv"), &log.measurements),
            )?,
            csv(
                "solves",
                castaway::files::csv_bytes(Path::new("solves.csv"), &log.solves),
            )?,
            csv(
                "plans",
                castaway::files::csv_bytes(Path::new("plans.csv"), &log.plans),
            )?,
        ] {
            d.set_item(name, text)?;
        }
    }
    Ok(d.into_any().unbind())
}

#[pymethods]
impl MissionResult {
    /// The mission metrics (summary.json's `metrics`).
    #[getter]
    fn metrics(&self, py: Python<'_>) -> PyResult<PyObject> {
        json_to_py(py, &self.output.metrics)
    }
    /// The fully resolved scenario as run (a dict).
    #[getter]
    fn scenario(&self, py: Python<'_>) -> PyResult<PyObject> {
        let value: toml::Value =
            toml::from_str(&self.output.scenario.to_toml()).map_err(sim_err)?;
        json_to_py(py, &value)
    }
    #[getter]
    fn solver(&self) -> String {
        self.solver.clone()
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.output.scenario.seeds.master
    }
    /// The CSV text of every table (`agents`, `targets`, `measurements`,
    /// `solves`), the bytes `castaway run` writes.
    fn _csv(&self, py: Python<'_>) -> PyResult<PyObject> {
        tables_of(py, &self.output)
    }
}

/// Runs one mission step by step without the GIL, checking for Ctrl-C
/// between batches of steps (at most ~50 ms apart).
fn fly_mission(
    py: Python<'_>,
    mission: &mut CMission,
    interrupt: Option<&Arc<Mutex<Option<PyErr>>>>,
) -> PyResult<()> {
    let interrupted = |i: Option<&Arc<Mutex<Option<PyErr>>>>| {
        i.and_then(|m| m.lock().ok().and_then(|mut s| s.take()))
    };
    while !mission.is_done() {
        py.allow_threads(|| {
            let start = Instant::now();
            while !mission.is_done() && start.elapsed() < Duration::from_millis(50) {
                mission.step();
                if interrupt.is_some_and(|m| m.lock().is_ok_and(|s| s.is_some())) {
                    break;
                }
            }
        });
        if let Some(e) = interrupted(interrupt) {
            return Err(e);
        }
        py.check_signals()?;
    }
    Ok(())
}

/// Runs one closed-loop mission (`castaway run`): with a named solver (or a
/// solver file), or with `planner`, a Python callable `planner(problem) ->
/// controls` flying every drone. Writes the run folder when `out` is given.
#[pyfunction]
#[pyo3(signature = (scenario, solver = "bnb", planner = None, seed = None, steps = None, out = None, record = true, name = None, solvers_dir = "solvers"))]
#[allow(clippy::too_many_arguments)]
fn run_mission(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    solver: &str,
    planner: Option<Py<PyAny>>,
    seed: Option<u64>,
    steps: Option<u64>,
    out: Option<PathBuf>,
    record: bool,
    name: Option<String>,
    solvers_dir: &str,
) -> PyResult<MissionResult> {
    let s = with_seed_steps(&scenario_of(scenario)?, seed, steps)?;
    let flyer = flyer(py, solver, planner, name, solvers_dir)?;
    let interrupt = Arc::new(Mutex::new(None));
    let record = record || out.is_some();
    let (config, opts) = match &flyer {
        Flyer::Solver(cfg) => (
            cfg,
            MissionOptions {
                record,
                ..Default::default()
            },
        ),
        Flyer::Python {
            config, callable, ..
        } => {
            let (callable, interrupt) = (callable.clone(), interrupt.clone());
            let make = move || -> Box<dyn Planner> {
                Box::new(PyPlanner {
                    callable: callable.clone(),
                    interrupt: interrupt.clone(),
                })
            };
            (
                config,
                MissionOptions {
                    record,
                    planner_override: Some(Box::new(make)),
                    ..Default::default()
                },
            )
        }
    };
    let mut mission = CMission::new(&s.loaded, config, &opts).map_err(sim_err)?;
    drop(opts);
    fly_mission(py, &mut mission, Some(&interrupt))?;
    let output = mission.finish();
    if let Some(dir) = &out {
        let written = match &flyer {
            Flyer::Solver(cfg) => castaway::output::write_mission_replacing(dir, &output, cfg),
            Flyer::Python { label, .. } => {
                castaway::output::write_mission_replacing(dir, &output, label)
            }
        };
        written.map_err(sim_err)?;
    }
    Ok(MissionResult {
        output,
        solver: config.name.clone(),
    })
}

// ---------------------------------------------------------------- steppable missions

/// A mission in progress, stepped from Python (the environments' core).
/// Its planners are `Send` but not `Sync`, so the object stays on the thread
/// that made it (`unsendable`).
#[pyclass(module = "castaway", unsendable)]
pub struct Mission {
    inner: Option<CMission>,
    proposals: Vec<AgentPlan>,
    output: Option<MissionOutput>,
    solver: String,
}

impl Mission {
    fn live(&self) -> PyResult<&CMission> {
        self.inner
            .as_ref()
            .ok_or_else(|| sim_err("the mission is finished"))
    }
    fn live_mut(&mut self) -> PyResult<&mut CMission> {
        self.inner
            .as_mut()
            .ok_or_else(|| sim_err("the mission is finished"))
    }
}

#[pymethods]
impl Mission {
    /// A mission of `scenario` (with `seed` and `steps` applied as `castaway
    /// run --seed --steps`) whose drones the configured `solver` flies unless
    /// a step gives their controls.
    #[new]
    #[pyo3(signature = (scenario, solver = "bnb", seed = None, steps = None, record = false, solvers_dir = "solvers"))]
    fn new(
        scenario: &Bound<'_, PyAny>,
        solver: &str,
        seed: Option<u64>,
        steps: Option<u64>,
        record: bool,
        solvers_dir: &str,
    ) -> PyResult<Mission> {
        let s = with_seed_steps(&scenario_of(scenario)?, seed, steps)?;
        let cfg = resolve_solver(solver, Path::new(solvers_dir))?;
        let opts = MissionOptions {
            record,
            ..Default::default()
        };
        let inner = CMission::new(&s.loaded, &cfg, &opts).map_err(sim_err)?;
        Ok(Mission {
            inner: Some(inner),
            proposals: Vec::new(),
            output: None,
            solver: cfg.name,
        })
    }
    #[getter]
    fn step_index(&self) -> PyResult<usize> {
        Ok(self.live()?.step_index())
    }
    #[getter]
    fn steps(&self) -> PyResult<usize> {
        Ok(self.live()?.steps())
    }
    #[getter]
    fn done(&self) -> bool {
        self.inner.as_ref().is_none_or(|m| m.is_done())
    }
    #[getter]
    fn n_agents(&self) -> PyResult<usize> {
        Ok(self.live()?.active().len())
    }
    #[getter]
    fn n_targets(&self) -> PyResult<usize> {
        Ok(self.live()?.fused().len())
    }
    #[getter]
    fn horizon(&self) -> PyResult<usize> {
        Ok(self.live()?.models().horizon)
    }
    #[getter]
    fn max_accel(&self) -> PyResult<f64> {
        let uav = self.live()?.models().uav;
        Ok(uav.max_force() / uav.mass)
    }
    /// Limits used to scale observations: (world half-width, min and max altitude, max speeds xy and z).
    fn limits(&self) -> PyResult<(f64, f64, f64, f64, f64)> {
        let u = &self.live()?.scenario().uav;
        Ok((
            u.world_half_width,
            u.min_altitude,
            u.max_altitude,
            u.max_speed_xy,
            u.max_speed_z,
        ))
    }
    /// The lattice controls, shape (levels³, 3).
    #[pyo3(signature = (levels = 3))]
    fn lattice<'py>(&self, py: Python<'py>, levels: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
        if !(2..=9).contains(&levels) {
            return Err(input_err(format!("levels {levels} is outside 2..=9")));
        }
        Ok(controls_array(
            py,
            &Lattice::new(levels, &self.live()?.models().uav).controls,
        ))
    }
    /// Draws the current step's faults and clusters the targets (once per
    /// step); returns, per agent, the targets it is assigned (None once done).
    fn begin_step(&mut self) -> PyResult<Option<Vec<Vec<usize>>>> {
        let m = self.live_mut()?;
        let n = m.active().len();
        Ok(m.begin_step()
            .map(|a| (0..n).map(|i| a.targets_of(i)).collect()))
    }
    /// Per drone: still flying.
    fn active(&self) -> PyResult<Vec<bool>> {
        Ok(self.live()?.active().to_vec())
    }
    /// The drones' states, shape (N, 6).
    fn agent_states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(rows_array(py, &self.live()?.agent_states()))
    }
    /// The fused estimates: means (C, 4) and covariances (C, 4, 4).
    #[allow(clippy::type_complexity)]
    fn fused<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray3<f64>>)> {
        let f = self.live()?.fused();
        let means: Vec<[f64; 4]> = f
            .iter()
            .map(|e| [e.mean[0], e.mean[1], e.mean[2], e.mean[3]])
            .collect();
        let covs: Vec<f64> = f
            .iter()
            .flat_map(|e| (0..4).flat_map(move |r| (0..4).map(move |c| e.cov[(r, c)])))
            .collect();
        Ok((
            rows_array(py, &means),
            covs.into_pyarray(py).reshape([f.len(), 4, 4])?,
        ))
    }
    /// The true target positions now, shape (C, 3).
    fn truth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let m = self.live()?;
        let t = m.truth(m.step_index()).unwrap_or(&[]);
        Ok(rows_array(py, t))
    }
    /// The configured solver's plans at this step, per flying agent in
    /// planning order: (agent, controls (K, 3), problem). A step that gives
    /// an agent its proposal's controls flies the proposal as decided.
    fn propose<'py>(&mut self, py: Python<'py>) -> PyResult<Vec<Proposal<'py>>> {
        let m = self.live_mut()?;
        let proposals = py.allow_threads(|| m.propose());
        let out = proposals
            .iter()
            .map(|p| {
                (
                    p.agent,
                    controls_array(py, &p.controls),
                    Problem {
                        inner: Arc::new(p.problem.clone()),
                    },
                )
            })
            .collect();
        self.proposals = proposals;
        Ok(out)
    }
    /// Runs one step. `controls` maps an agent to its controls ((k, 3) or
    /// (3,), completed by braking); an agent not in it (or None) is flown by
    /// the configured solver. Controls equal to the first control (or all
    /// controls) of this step's proposal fly that proposal.
    #[pyo3(signature = (controls = None))]
    fn step(&mut self, py: Python<'_>, controls: Option<&Bound<'_, PyDict>>) -> PyResult<()> {
        let mut given: Vec<Option<Vec<Control>>> = vec![None; self.n_agents()?];
        if let Some(d) = controls {
            for (k, v) in d.iter() {
                let a: usize = k.extract()?;
                if a >= given.len() {
                    return Err(PyValueError::new_err(format!(
                        "agent {a} is outside 0..{}",
                        given.len()
                    )));
                }
                if !v.is_none() {
                    given[a] = Some(controls_of(&v)?);
                }
            }
        }
        let mut proposals: Vec<Option<AgentPlan>> = vec![None; given.len()];
        for p in std::mem::take(&mut self.proposals) {
            let a = p.agent;
            proposals[a] = Some(p);
        }
        let m = self.live_mut()?;
        py.allow_threads(|| {
            m.step_with(|a, _| match (&given[a], proposals[a].take()) {
                (None, _) => Pilot::Planner,
                (Some(c), Some(p))
                    if (c.len() == 1 && c[0] == p.controls[0]) || *c == p.controls =>
                {
                    Pilot::Proposal(Box::new(p))
                }
                (Some(c), _) => Pilot::Controls(c.clone()),
            })
        });
        py.check_signals()
    }
    /// Runs the remaining steps with the configured solver.
    fn run(&mut self, py: Python<'_>) -> PyResult<()> {
        self.proposals.clear();
        let m = self.live_mut()?;
        fly_mission(py, m, None)
    }
    /// The last step's figures: sum of tr(P) and of tr(P_xy) over the
    /// targets, GOSPA, the smallest separation, detections per target, the
    /// number of lost targets and the step's `solves.csv` rows (`solves`,
    /// recorded or not).
    fn step_metrics(&self, py: Python<'_>) -> PyResult<PyObject> {
        let m = self.live()?;
        let f = m.fused();
        let truth = m.truth(m.step_index()).unwrap_or(&[]);
        let d = PyDict::new(py);
        d.set_item("trace_sum", f.iter().map(|e| e.cov.trace()).sum::<f64>())?;
        d.set_item(
            "trace_pos_sum",
            f.iter().map(|e| e.cov[(0, 0)] + e.cov[(1, 1)]).sum::<f64>(),
        )?;
        let lost = f
            .iter()
            .zip(truth)
            .filter(|(e, t)| {
                let err = ((e.mean[0] - t[0]).powi(2) + (e.mean[1] - t[1]).powi(2)).sqrt();
                castaway::metrics::is_lost(e.cov[(0, 0)] + e.cov[(1, 1)], err)
            })
            .count();
        d.set_item("lost", lost)?;
        d.set_item("gospa", m.metrics().last_gospa())?;
        d.set_item("min_separation", m.metrics().last_separation())?;
        d.set_item("solves", json_to_py(py, &m.last_solves())?)?;
        Ok(d.into_any().unbind())
    }
    /// Ends the mission (its final rows and metrics); later calls return the same result.
    fn finish(&mut self) -> PyResult<MissionResult> {
        if let Some(m) = self.inner.take() {
            self.output = Some(m.finish());
        }
        let Some(out) = self.output.take() else {
            return Err(sim_err("the mission is finished"));
        };
        // Keep a copy for later calls.
        self.output = Some(MissionOutput {
            metrics: out.metrics.clone(),
            log: out.log.clone(),
            problems: out.problems.clone(),
            scenario: out.scenario.clone(),
        });
        Ok(MissionResult {
            output: out,
            solver: self.solver.clone(),
        })
    }
}

/// The Rust closed loop of a mission with its configured solver, timed in
/// Rust (the reference of the environments' step overhead); returns seconds.
#[pyfunction]
#[pyo3(signature = (scenario, solver = "bnb", seed = None, steps = None, solvers_dir = "solvers"))]
fn _rust_mission_seconds(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    solver: &str,
    seed: Option<u64>,
    steps: Option<u64>,
    solvers_dir: &str,
) -> PyResult<f64> {
    let s = with_seed_steps(&scenario_of(scenario)?, seed, steps)?;
    let cfg = resolve_solver(solver, Path::new(solvers_dir))?;
    py.allow_threads(|| {
        let start = Instant::now();
        castaway::sim::run_mission(&s.loaded, &cfg, MissionOptions::default())
            .map(|_| start.elapsed().as_secs_f64())
            .map_err(|e| e.to_string())
    })
    .map_err(sim_err)
}

/// The names of the built-in solvers.
#[pyfunction]
fn builtin_solvers() -> Vec<&'static str> {
    castaway::planners::BUILTIN_SOLVERS
        .iter()
        .map(|(n, _)| *n)
        .collect()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("CastawayError", py.get_type::<CastawayError>())?;
    m.add("InputError", py.get_type::<InputError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("CODE_HASH", castaway::fingerprint::CODE_HASH)?;
    m.add_class::<Scenario>()?;
    m.add_class::<Problem>()?;
    m.add_class::<Evaluator>()?;
    m.add_class::<Evaluation>()?;
    m.add_class::<Instance>()?;
    m.add_class::<SolveResult>()?;
    m.add_class::<MissionResult>()?;
    m.add_class::<Mission>()?;
    m.add_function(wrap_pyfunction!(load_instances, m)?)?;
    m.add_function(wrap_pyfunction!(solve, m)?)?;
    m.add_function(wrap_pyfunction!(run_mission, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_solvers, m)?)?;
    m.add_function(wrap_pyfunction!(_rust_evaluate_seconds, m)?)?;
    m.add_function(wrap_pyfunction!(_rust_mission_seconds, m)?)?;
    Ok(())
}
