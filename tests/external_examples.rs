//! The example external planners of `examples/planners/` (issue 26) in the
//! harness: the Python greedy and random-search planners and the C planner on
//! frozen instances, every plan re-scored by the evaluator; the random
//! search's share of instances solved to the optimum under three work budgets
//! equal in `castaway solve` and in its `--budgets` study; the same rows with
//! one and two worker threads, on instances and in closed loop; and (ignored
//! unless asked for, see below) the Stone Soup planner and a cross-check of
//! the JSON Schemas with the reference `jsonschema` package.
//!
//! Interpreters: `$CASTAWAY_PYTHON` (else `python3` on `PATH`) for the
//! standard-library planners, `cc` for the C one; a missing one fails the
//! test. The Stone Soup tests need `$CASTAWAY_STONESOUP_PYTHON`, a Python
//! with `stonesoup` and `jsonschema` installed, which `.ci/run` makes in a
//! venv; they are `#[ignore]`d so that `cargo test` needs no such venv, and
//! `.ci/run` runs them by name with `--ignored` (run there without the
//! variable, they fail and say so).

use std::path::{Path, PathBuf};
use std::process::Command;

use castaway::budget_study::{run_study_in, StudyBudget};
use castaway::instances::{load_dir, Instance};
use castaway::planners::{PlannerEnv, SolverConfig};
use castaway::solve::{run, SolveOptions, SolveRow};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn python() -> String {
    let py = std::env::var("CASTAWAY_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&py)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok,
        "no Python interpreter `{py}`: set CASTAWAY_PYTHON to a Python 3 (.ci/run does)"
    );
    py
}

/// A copy of solver file `solvers/NAME.toml` in `dir` whose interpreter is
/// `py` (for the Python planners) and whose paths are absolute.
fn solver_copy(dir: &Path, name: &str, py: Option<&str>) -> PathBuf {
    let text = std::fs::read_to_string(repo().join(format!("solvers/{name}.toml"))).unwrap();
    let examples = repo().join("examples/planners").display().to_string();
    let mut text = text.replace("../examples/planners", &examples);
    if let Some(py) = py {
        text = text.replace("[\"python3\",", &format!("[{py:?},"));
    }
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// The C planner, compiled, and its solver file.
fn lattice_c(dir: &Path) -> PathBuf {
    let exe = dir.join("lattice-c");
    let ok = Command::new("cc")
        .args(["-O2", "-Wall", "-o"])
        .arg(&exe)
        .arg(repo().join("examples/planners/lattice.c"))
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "cc cannot compile examples/planners/lattice.c");
    let path = solver_copy(dir, "external-lattice-c", None);
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text.replace(
        &format!("{}/lattice-c", repo().join("examples/planners").display()),
        &exe.display().to_string(),
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// Every fourth K = 3 instance (34 of 136) in a folder of its own.
fn some_instances(dir: &Path) -> PathBuf {
    let d = dir.join("instances");
    std::fs::create_dir_all(&d).unwrap();
    let mut names: Vec<String> = std::fs::read_dir(repo().join("scenarios/instances"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("k3-") && n.ends_with(".json"))
        .collect();
    names.sort();
    for n in names.iter().step_by(4) {
        std::fs::copy(repo().join("scenarios/instances").join(n), d.join(n)).unwrap();
    }
    d
}

fn solve(instances: &Path, solvers: &[PathBuf], out: &Path, jobs: usize) -> Vec<SolveRow> {
    let mut names = vec!["bnb".to_string()];
    names.extend(solvers.iter().map(|p| p.display().to_string()));
    let opts = SolveOptions {
        instances: instances.to_path_buf(),
        solvers: names,
        solvers_dir: repo().join("solvers"),
        out: out.to_path_buf(),
        jobs,
        shift_ms: 1.0,
        rerun: false,
        horizon: None,
        repeats: 1,
    };
    run(&opts).expect("the run completes").rows
}

/// Checks that every external row is a plan the evaluator scored: the row's
/// objective is the evaluator's J of a feasible plan.
fn all_scored(rows: &[SolveRow], solver: &str, instances: usize) {
    let mine: Vec<&SolveRow> = rows.iter().filter(|r| r.solver == solver).collect();
    assert_eq!(mine.len(), instances, "{solver}: a row per instance");
    for r in mine {
        assert!(r.error.is_none(), "{solver}: {r:?}");
        assert_eq!(r.feasible, Some(true), "{solver}: {r:?}");
        assert!(
            r.objective.is_some() && r.gap.is_some_and(|g| g >= -1e-9),
            "{r:?}"
        );
        assert!(r.pipe_us.is_some(), "{r:?}");
    }
}

#[test]
fn the_python_and_c_examples_plan_every_instance() {
    let py = python();
    let dir = tempfile::tempdir().unwrap();
    let inst = some_instances(dir.path());
    let greedy = solver_copy(dir.path(), "external-greedy-py", Some(&py));
    let random = solver_copy(dir.path(), "external-random-py", Some(&py));
    let c = lattice_c(dir.path());
    let rows = solve(&inst, &[greedy, random, c], &dir.path().join("out"), 1);
    for s in [
        "external-greedy-py",
        "external-random-py",
        "external-lattice-c",
    ] {
        all_scored(&rows, s, 34);
    }
    // Greedy through the callback: K · 27 callbacks of K evaluations each.
    assert!(rows
        .iter()
        .filter(|r| r.solver == "external-greedy-py")
        .all(|r| r.evaluations == Some(3 * 27 * 3)));
    // Random search spends its budget (1000, the last call may pass it by K − 1).
    assert!(rows
        .iter()
        .filter(|r| r.solver == "external-random-py")
        .all(|r| r.status == castaway::verdict::VerifiedStatus::TimeLimit
            && (1000..1003).contains(&r.evaluations.unwrap())));
    // The C planner scores the 27 first-step controls.
    assert!(rows
        .iter()
        .filter(|r| r.solver == "external-lattice-c")
        .all(|r| r.evaluations == Some(27 * 3)));
    let report = std::fs::read_to_string(dir.path().join("out/report.md")).unwrap();
    assert!(report.contains(
        "external planner `external-lattice-c`: the protocol's share of a solve's wall time"
    ));
}

#[test]
fn random_search_solves_the_same_instances_in_solve_and_in_its_budget_study() {
    // Every K = 3 instance of the library (136), two worker threads.
    let py = python();
    let dir = tempfile::tempdir().unwrap();
    let library = repo().join("scenarios/instances");
    let mut instances: Vec<Instance> = load_dir(&library).unwrap();
    instances.retain(|i| i.problem.horizon == 3);
    let budgets = [100u64, 1000, 10000];
    let names = [
        "external-random-py-100",
        "external-random-py",
        "external-random-py-10000",
    ];
    // `castaway solve` with the three solver files of the budgets.
    let files: Vec<PathBuf> = names
        .iter()
        .map(|n| solver_copy(dir.path(), n, Some(&py)))
        .collect();
    let opts = SolveOptions {
        instances: library,
        solvers: files.iter().map(|p| p.display().to_string()).collect(),
        solvers_dir: repo().join("solvers"),
        out: dir.path().join("out"),
        jobs: 2,
        shift_ms: 1.0,
        rerun: false,
        horizon: Some(3),
        repeats: 1,
    };
    let rows = run(&opts).unwrap().rows;
    // The study of the 1000-evaluation configuration at the three budgets.
    let cfg = SolverConfig::from_file(&files[1]).unwrap();
    let env = PlannerEnv::new(None);
    let study: Vec<StudyBudget> = budgets
        .iter()
        .map(|&b| StudyBudget::Evaluations(b))
        .collect();
    let study_rows = run_study_in(&instances, &[cfg], &study, 2, &env).unwrap();
    let mut shares = Vec::new();
    for (b, name) in budgets.iter().zip(names) {
        let mut in_solve: Vec<(&str, bool)> = rows
            .iter()
            .filter(|r| r.solver == name)
            .map(|r| (r.instance.as_str(), r.gap.is_some_and(|g| g <= 1e-9)))
            .collect();
        let mut in_study: Vec<(&str, bool)> = study_rows
            .iter()
            .filter(|c| c.max_evaluations == Some(*b))
            .map(|c| (c.instance.as_str(), c.solved))
            .collect();
        in_solve.sort();
        in_study.sort();
        assert_eq!(in_solve.len(), 136);
        assert_eq!(
            in_solve, in_study,
            "budget {b}: the same instances at the optimum"
        );
        shares.push(in_solve.iter().filter(|(_, s)| *s).count());
    }
    // More budget never solves fewer here, and the largest solves most.
    assert!(
        shares[0] <= shares[1] && shares[1] <= shares[2] && shares[2] > 100,
        "{shares:?}"
    );
}

/// Rows without the columns that differ between runs (times).
fn deterministic(rows: &[SolveRow]) -> Vec<SolveRow> {
    rows.iter()
        .map(|r| {
            let mut r = r.clone();
            (r.wall_us, r.cold_us, r.child_cpu_us, r.pipe_us) = (None, None, None, None);
            r
        })
        .collect()
}

#[test]
fn rows_do_not_depend_on_the_number_of_worker_threads() {
    let py = python();
    let dir = tempfile::tempdir().unwrap();
    let inst = some_instances(dir.path());
    let random = solver_copy(dir.path(), "external-random-py", Some(&py));
    let one = solve(
        &inst,
        std::slice::from_ref(&random),
        &dir.path().join("one"),
        1,
    );
    let two = solve(&inst, &[random], &dir.path().join("two"), 2);
    assert_eq!(deterministic(&one), deterministic(&two));
    // Two workers, two children.
    assert!(dir
        .path()
        .join("two/logs/external-random-py-1.log")
        .exists());
}

#[test]
fn closed_loop_missions_do_not_depend_on_the_number_of_jobs() {
    use castaway::experiment::compare::{run as compare, CompareArgs};
    let py = python();
    let dir = tempfile::tempdir().unwrap();
    let random = solver_copy(dir.path(), "external-random-py", Some(&py));
    let runs = |jobs: usize| {
        let out = dir.path().join(format!("jobs{jobs}"));
        compare(&CompareArgs {
            scenarios: vec![repo().join("scenarios/paper-showcase-robust.toml")],
            solvers: vec!["greedy".into(), random.display().to_string()],
            seeds: "1..=3".into(),
            steps: Some(15),
            reference: None,
            out: out.clone(),
            jobs: Some(jobs),
            rerun: false,
            solvers_dir: repo().join("solvers"),
        })
        .unwrap();
        std::fs::read_to_string(out.join("runs.csv")).unwrap()
    };
    let (a, b) = (runs(1), runs(2));
    assert_eq!(a, b);
    assert_eq!(
        a.lines()
            .filter(|l| l.contains("external-random-py"))
            .count(),
        3
    );
    let report = std::fs::read_to_string(dir.path().join("jobs2/report.md")).unwrap();
    assert!(report.contains("## External planners"), "{report}");
}

fn stonesoup_python() -> String {
    let py = std::env::var("CASTAWAY_STONESOUP_PYTHON").unwrap_or_else(|_| {
        panic!("set CASTAWAY_STONESOUP_PYTHON to a Python with stonesoup and jsonschema (.ci/run makes one)")
    });
    let ok = Command::new(&py)
        .args(["-c", "import stonesoup, jsonschema"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "`{py}` cannot import stonesoup and jsonschema");
    py
}

#[test]
#[ignore = "needs CASTAWAY_STONESOUP_PYTHON (a Python with stonesoup); .ci/run runs it"]
fn the_stone_soup_planner_plans_every_instance() {
    let py = stonesoup_python();
    let dir = tempfile::tempdir().unwrap();
    let inst = some_instances(dir.path());
    let ss = solver_copy(dir.path(), "external-stonesoup-py", Some(&py));
    let rows = solve(&inst, &[ss], &dir.path().join("out"), 1);
    all_scored(&rows, "external-stonesoup-py", 34);
    // It scores the 27 first-step controls with its own filter, then checks
    // its best few with the callback.
    assert!(rows
        .iter()
        .filter(|r| r.solver == "external-stonesoup-py")
        .all(|r| r.nodes == Some(27) && r.evaluations.is_some_and(|e| e >= 3)));
}

#[test]
#[ignore = "needs CASTAWAY_STONESOUP_PYTHON (a Python with jsonschema); .ci/run runs it"]
fn the_schemas_and_a_real_transcript_pass_the_reference_validator() {
    let py = stonesoup_python();
    // A real conversation: greedy under a budget small enough for refusals.
    let dir = tempfile::tempdir().unwrap();
    let inst = some_instances(dir.path());
    let solver = dir.path().join("traced.toml");
    std::fs::write(
        &solver,
        format!(
            "name = \"traced\"\nmax_evaluations = 30\n[backend.external]\ncommand = [{:?}, {:?}]\nfingerprint = []\ntrace = true\n",
            py,
            repo().join("examples/planners/greedy.py").display().to_string()
        ),
    )
    .unwrap();
    solve(&inst, &[solver], &dir.path().join("out"), 1);
    let log = std::fs::read_to_string(dir.path().join("out/logs/traced-0.log")).unwrap();
    let transcript: String = log
        .lines()
        .filter_map(|l| {
            l.strip_prefix("castaway: ")
                .filter(|m| m.starts_with("> ") || m.starts_with("< "))
        })
        .map(|m| format!("{m}\n"))
        .collect();
    assert!(transcript.lines().count() > 100);
    let file = dir.path().join("transcript.txt");
    std::fs::write(&file, transcript).unwrap();
    let out = Command::new(&py)
        .arg(repo().join("tests/planners/check_schemas.py"))
        .arg(repo().join("docs/schema"))
        .arg(repo().join("scenarios/instances"))
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
