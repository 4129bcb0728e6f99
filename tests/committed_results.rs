//! The committed results under `results/` are what their commands produce:
//! a sample of every committed folder's rows is made again by this build and
//! must equal the committed rows in every deterministic column. Results are
//! checked by what they hold, not by the code fingerprint of the build that
//! made them: a change that leaves every committed row as it is (a new
//! planner, Rust or external, a new command) keeps this test green, and a
//! change that moves one committed row fails it until the results are
//! regenerated (`scripts/regenerate-results.sh`). The fingerprint stays in the
//! manifests and solve rows for provenance and for resume and merge, which
//! refuse rows of other code.
//!
//! Every check also counts what it compared: a rerun that yields no rows, or
//! fewer than it should, fails.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn castaway(args: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_castaway"))
        .current_dir(root())
        .args(args)
        .output()
        .expect("the castaway binary runs");
    assert!(
        o.status.success(),
        "castaway {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn hint(folder: &str) -> String {
    format!("{folder} is not what this build makes: run scripts/regenerate-results.sh and commit")
}

/// A CSV file: its header and rows.
struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

fn read_csv(path: &Path) -> Csv {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows = r
        .records()
        .map(|rec| rec.unwrap().iter().map(str::to_string).collect())
        .collect();
    Csv { header, rows }
}

impl Csv {
    fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column `{name}` in {:?}", self.header))
    }
    /// Rows by the cells of the columns before `first_value` (the key).
    fn keyed(&self, first_value: &str) -> BTreeMap<Vec<String>, &Vec<String>> {
        let k = self.col(first_value);
        self.rows.iter().map(|r| (r[..k].to_vec(), r)).collect()
    }
}

/// Every rerun row of `file` equals the committed row of its key in every
/// column but `skip`; returns how many rows were compared.
fn rows_reproduce(
    committed: &Path,
    rerun: &Path,
    file: &str,
    first_value: &str,
    skip: &[&str],
    folder: &str,
) -> usize {
    let old = read_csv(&committed.join(file));
    let new = read_csv(&rerun.join(file));
    assert_eq!(old.header, new.header, "{file}: {}", hint(folder));
    let skipped: Vec<usize> = skip.iter().map(|c| new.col(c)).collect();
    let old_rows = old.keyed(first_value);
    let mut compared = 0;
    for (key, row) in new.keyed(first_value) {
        let stored = old_rows
            .get(&key)
            .unwrap_or_else(|| panic!("{folder}/{file} has no row {key:?}: {}", hint(folder)));
        for (c, name) in new.header.iter().enumerate() {
            if skipped.contains(&c) {
                continue;
            }
            assert_eq!(
                stored[c],
                row[c],
                "{folder}/{file}, row {key:?}, column `{name}`: {}",
                hint(folder)
            );
        }
        compared += 1;
    }
    compared
}

fn manifest(folder: &str) -> serde_json::Value {
    let text = fs::read_to_string(root().join(folder).join("manifest.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// Reruns seed indices 0..2 of the first grid cell (every variant) of a
/// committed sweep and compares `runs.csv` and `separations.csv`.
fn sweep_rows_reproduce(experiment: &str, folder: &str) {
    let m = manifest(folder);
    let c = m["castaways"][0].as_u64().unwrap().to_string();
    let n = m["agents"][0].as_u64().unwrap().to_string();
    let variants: usize = m["fields"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f[1].as_array().unwrap().len())
        .product();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sweep");
    castaway(&[
        "sweep",
        experiment,
        "--castaways",
        &c,
        "--agents",
        &n,
        "--seeds",
        "0..2",
        "--out",
        out.to_str().unwrap(),
    ]);
    let committed = root().join(folder);
    let runs = rows_reproduce(&committed, &out, "runs.csv", "steps", &[], folder);
    let seps = rows_reproduce(&committed, &out, "separations.csv", "counted", &[], folder);
    assert_eq!((runs, seps), (2 * variants, 2 * variants), "{folder}");
}

#[test]
fn paper_study_rows_reproduce() {
    sweep_rows_reproduce("experiments/paper.toml", "results/paper");
}

#[test]
fn paper_robust_study_rows_reproduce() {
    sweep_rows_reproduce("experiments/paper-robust.toml", "results/paper-robust");
}

#[test]
fn clutter_study_rows_reproduce() {
    sweep_rows_reproduce(
        "experiments/clutter-headline.toml",
        "results/clutter/study/headline",
    );
    sweep_rows_reproduce("experiments/clutter.toml", "results/clutter/study/grid");
    sweep_rows_reproduce(
        "experiments/clutter-none.toml",
        "results/clutter/study/none",
    );
}

#[test]
fn deadline_study_rows_reproduce() {
    for s in ["bnb", "greedy", "mcts"] {
        sweep_rows_reproduce(
            &format!("experiments/deadline-{s}.toml"),
            &format!("results/deadline/{s}"),
        );
    }
}

/// The committed missions of `castaway run`: the same mission files, and
/// the same solves but for their times.
#[test]
fn committed_missions_reproduce() {
    for (scenario, folder) in [
        ("scenarios/paper-showcase.toml", "results/paper/showcase"),
        (
            "scenarios/paper-showcase-robust.toml",
            "results/paper-robust/showcase",
        ),
        (
            "scenarios/faults/paper-showcase-robust-dropout.toml",
            "results/faults/showcase",
        ),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("run");
        castaway(&[
            "run",
            scenario,
            "--solver",
            "bnb",
            "--out",
            out.to_str().unwrap(),
        ]);
        for f in ["agents.csv", "targets.csv", "measurements.csv", "plans.csv"] {
            assert!(
                fs::read(out.join(f)).unwrap() == fs::read(root().join(folder).join(f)).unwrap(),
                "{folder}/{f}: {}",
                hint(folder)
            );
        }
        let committed = root().join(folder);
        let solves = read_csv(&committed.join("solves.csv")).rows.len();
        assert!(solves > 0, "{folder}/solves.csv is empty");
        let n = rows_reproduce(
            &committed,
            &out,
            "solves.csv",
            "solver",
            &["wall_us", "cpu_us"],
            folder,
        );
        assert_eq!(n, solves, "{folder}/solves.csv");
    }
}

/// Reruns the first seed of a committed comparison (every scenario and solver
/// of its manifest) and compares `runs.csv`.
fn compare_rows_reproduce(folder: &str) {
    let m = manifest(folder);
    let scenarios: Vec<String> = m["scenarios"]
        .as_object()
        .unwrap()
        .values()
        .map(|s| s["file"].as_str().unwrap().to_string())
        .collect();
    let solvers: Vec<&str> = m["solvers"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    let runs = read_csv(&root().join(folder).join("runs.csv"));
    let seed = runs.rows[0][runs.col("seed")].clone();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("compare");
    let mut args = vec![
        "compare".to_string(),
        "--scenarios".into(),
        scenarios.join(","),
        "--solvers".into(),
        solvers.join(","),
        "--seeds".into(),
        seed,
        "--out".into(),
        out.display().to_string(),
    ];
    if let Some(steps) = m["steps"].as_u64() {
        args.extend(["--steps".into(), steps.to_string()]);
    }
    castaway(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let n = rows_reproduce(
        &root().join(folder),
        &out,
        "runs.csv",
        "castaways",
        &[],
        folder,
    );
    assert_eq!(n, scenarios.len() * solvers.len(), "{folder}");
}

#[test]
fn fault_comparison_rows_reproduce() {
    compare_rows_reproduce("results/faults/compare");
}

#[test]
fn lattice_comparison_rows_reproduce() {
    compare_rows_reproduce("results/lattice");
}

/// A sample of a library's instances (every `stride`-th file) copied to a folder.
fn instance_sample(horizon: usize, stride: usize, into: &Path) -> usize {
    fs::create_dir_all(into).unwrap();
    let mut files: Vec<PathBuf> = fs::read_dir(root().join("scenarios/instances"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.extension().is_some_and(|x| x == "json")
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with(&format!("k{horizon}-")))
        })
        .collect();
    files.sort();
    let picked: Vec<&PathBuf> = files.iter().step_by(stride).collect();
    for f in &picked {
        fs::copy(f, into.join(f.file_name().unwrap())).unwrap();
    }
    picked.len()
}

/// Solvers of a committed solve folder that this build has and whose rows
/// are machine-independent (no solve near its wall-time limit).
fn deterministic_solvers(rows: &Csv) -> Vec<String> {
    let (s, wall, limit) = (
        rows.col("solver"),
        rows.col("wall_us"),
        rows.col("time_limit_ms"),
    );
    let compiled = |name: &str| {
        let missing = (name == "milp-cbc" && !cfg!(feature = "cbc"))
            || (name == "milp-highs" && !cfg!(feature = "highs"));
        !missing
    };
    let mut out: Vec<String> = Vec::new();
    for r in &rows.rows {
        if compiled(&r[s]) && !out.contains(&r[s]) {
            out.push(r[s].clone());
        }
    }
    // A solver any of whose solves came within half of its time limit could
    // have been cut there: its rows depend on the machine.
    out.retain(|name| {
        rows.rows.iter().filter(|r| &r[s] == name).all(|r| {
            let w: f64 = r[wall].parse().unwrap_or(0.0);
            let l: f64 = r[limit].parse().unwrap_or(f64::INFINITY);
            w < 0.5 * l * 1e3
        })
    });
    out
}

/// Columns of `instances.csv` that are timings or carry the build.
const SOLVE_TIMING: &[&str] = &[
    "wall_us", "cold_us", "repeats", "timed", "stable", "settings", "env",
];

#[test]
fn solver_comparison_rows_reproduce() {
    for k in [3usize, 5] {
        let folder = format!("results/solve/k{k}");
        let committed = read_csv(&root().join(&folder).join("instances.csv"));
        let solvers = deterministic_solvers(&committed);
        assert!(solvers.len() >= 4, "{folder}: {solvers:?}");
        let tmp = tempfile::tempdir().unwrap();
        let sample = tmp.path().join("instances");
        let picked = instance_sample(k, 17, &sample);
        let out = tmp.path().join("solve");
        castaway(&[
            "solve",
            "--instances",
            sample.to_str().unwrap(),
            "--solvers",
            &solvers.join(","),
            "--repeats",
            "1",
            "--out",
            out.to_str().unwrap(),
        ]);
        let n = rows_reproduce(
            &root().join(&folder),
            &out,
            "instances.csv",
            "status",
            SOLVE_TIMING,
            &folder,
        );
        assert_eq!(n, picked * solvers.len(), "{folder}");
    }
}

#[test]
fn budget_study_rows_reproduce() {
    for k in [3usize, 5] {
        let folder = format!("results/budget/k{k}");
        let report = fs::read_to_string(root().join(&folder).join("report.md")).unwrap();
        // The study's own command, as its report records it.
        let command = report
            .split("Made by `")
            .nth(1)
            .and_then(|r| r.split('`').next())
            .unwrap_or_else(|| panic!("{folder}/report.md names no command"));
        let arg = |name: &str| -> String {
            let words: Vec<&str> = command.split_whitespace().collect();
            let i = words.iter().position(|w| *w == name).unwrap();
            words[i + 1].to_string()
        };
        let committed = read_csv(&root().join(&folder).join("budgets.csv"));
        let solvers: Vec<String> = arg("--solvers")
            .split(',')
            // MILP solvers are bounded by wall time only, so their rows may
            // depend on the machine; the others are cut by work, exactly.
            .filter(|s| !s.starts_with("milp-"))
            .map(str::to_string)
            .collect();
        assert!(solvers.len() >= 3, "{folder}: {solvers:?}");
        let tmp = tempfile::tempdir().unwrap();
        let sample = tmp.path().join("instances");
        let picked = instance_sample(k, 23, &sample);
        let out = tmp.path().join("budget");
        castaway(&[
            "solve",
            "--instances",
            sample.to_str().unwrap(),
            "--solvers",
            &solvers.join(","),
            "--budgets",
            &arg("--budgets"),
            "--out",
            out.to_str().unwrap(),
        ]);
        let budgets = arg("--budgets").split(',').count();
        let n = rows_reproduce(
            &root().join(&folder),
            &out,
            "budgets.csv",
            "max_evaluations",
            &[],
            &folder,
        );
        assert_eq!(n, picked * solvers.len() * budgets, "{folder}");
        assert!(!committed.rows.is_empty());
    }
}
