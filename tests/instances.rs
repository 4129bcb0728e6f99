//! Frozen instances and the `castaway solve` harness: file format, refusal of
//! bad files, deterministic extraction, the CSV, and the verification of a
//! backend's claims (in the harness and in closed loop).

use std::path::{Path, PathBuf};
use std::process::Command;

use castaway::instances::{instance_files, load_dir, Instance};
use castaway::planners::{
    Budget, Limits, Plan, PlanError, PlanStatus, Planner, SolveStats, SolverConfig,
};
use castaway::problem::{Problem, PROBLEM_SCHEMA_VERSION};
use castaway::scenario::{Scenario, ScenarioError};
use castaway::sim::{run_mission, MissionOptions};
use castaway::solve::solve_one;
use castaway::verdict::VerifiedStatus;

fn library_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/instances")
}

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_castaway"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn first_instance() -> (PathBuf, Instance) {
    let files = instance_files(&library_dir()).unwrap();
    let path = files[0].clone();
    let inst = Instance::load(&path).unwrap();
    (path, inst)
}

#[test]
fn every_library_file_round_trips_byte_for_byte() {
    let files = instance_files(&library_dir()).unwrap();
    assert!(files.len() >= 100, "library has {} instances", files.len());
    let mut bytes = 0;
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        bytes += text.len();
        let inst = Instance::from_json_str(&text, &f.display().to_string()).unwrap();
        assert_eq!(
            inst.to_json(),
            text,
            "{} does not re-serialise identically",
            f.display()
        );
        assert_eq!(
            Some(inst.file_name().as_str()),
            f.file_name().and_then(|n| n.to_str())
        );
    }
    assert!(bytes < 4_000_000, "library is {bytes} bytes");
}

#[test]
fn save_and_load_round_trip() {
    let (_, inst) = first_instance();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.json");
    inst.save(&path).unwrap();
    let back = Instance::load(&path).unwrap();
    assert_eq!(back, inst);
    // A changed value survives the trip too (the test would not notice a loader
    // that returned a cached instance).
    let mut changed = inst.clone();
    changed.problem.state[0] += 0.1;
    changed.save(&path).unwrap();
    assert_eq!(
        Instance::load(&path).unwrap().problem.state[0],
        inst.problem.state[0] + 0.1
    );
}

#[test]
fn a_newer_schema_version_is_refused_naming_the_field() {
    let (_, inst) = first_instance();
    let mut v: serde_json::Value = serde_json::to_value(&inst).unwrap();
    v["schema_version"] = serde_json::Value::from(PROBLEM_SCHEMA_VERSION + 1);
    let err = Instance::from_json_str(&v.to_string(), "future.json").unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ScenarioError::Invalid { ref field, .. } if field == "schema_version"));
    assert!(
        msg.starts_with("future.json: field `schema_version`"),
        "{msg}"
    );
    assert!(msg.contains("newer"), "{msg}");
    // The current version loads.
    v["schema_version"] = serde_json::Value::from(PROBLEM_SCHEMA_VERSION);
    assert!(Instance::from_json_str(&v.to_string(), "now.json").is_ok());
}

#[test]
fn broken_json_and_bad_fields_are_refused_naming_file_and_field() {
    let (_, inst) = first_instance();
    let text = inst.to_json();
    let err = Instance::from_json_str(&text[..text.len() / 2], "half.json").unwrap_err();
    assert!(matches!(err, ScenarioError::Parse { .. }), "{err}");
    assert!(
        err.to_string().starts_with("half.json: not valid JSON"),
        "{err}"
    );

    let mut v: serde_json::Value = serde_json::to_value(&inst).unwrap();
    v["problem"]["horizon"] = serde_json::Value::from("three");
    let err = Instance::from_json_str(&v.to_string(), "typo.json").unwrap_err();
    assert!(
        err.to_string()
            .starts_with("typo.json: field `problem.horizon`"),
        "{err}"
    );

    let mut v: serde_json::Value = serde_json::to_value(&inst).unwrap();
    v.as_object_mut().unwrap().remove("tags");
    let err = Instance::from_json_str(&v.to_string(), "notags.json").unwrap_err();
    assert!(
        err.to_string()
            .starts_with("notags.json: field `tags`: missing"),
        "{err}"
    );

    // The binary: a broken file in the folder is bad input (exit code 2), named.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("broken.json"), &text[..100]).unwrap();
    let out = bin()
        .args(["solve", "--solvers", "greedy", "--instances"])
        .arg(dir.path())
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("broken.json"));
}

const TINY: &str = r#"
name = "tiny"
[time]
steps = 7
[castaways]
count = 2
spread = 3.0
[fleet]
count = 2
[clustering]
distance = 1000.0
[seeds]
master = 7
"#;

fn extract_into(scenario: &Path, out: &Path) {
    let status = bin()
        .args(["instances", "extract", "--every", "3", "--scenarios"])
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
}

#[test]
fn extraction_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("tiny.toml");
    std::fs::write(&scenario, TINY).unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    extract_into(&scenario, &a);
    extract_into(&scenario, &b);
    let fa = instance_files(&a).unwrap();
    let fb = instance_files(&b).unwrap();
    // Steps 0, 3, 6, one agent each (rotating 0, 1, 0).
    let names: Vec<String> = fa
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "tiny-t0000-a00.json",
            "tiny-t0003-a01.json",
            "tiny-t0006-a00.json"
        ]
    );
    assert_eq!(fa.len(), fb.len());
    for (x, y) in fa.iter().zip(&fb) {
        assert_eq!(
            std::fs::read(x).unwrap(),
            std::fs::read(y).unwrap(),
            "{}",
            x.display()
        );
    }
    let inst = Instance::load(&fa[1]).unwrap();
    assert_eq!(
        (inst.tags.castaways, inst.tags.agents, inst.tags.horizon),
        (2, 2, 3)
    );
    assert_eq!(
        inst.optimum.as_ref().map(|o| o.solver.as_str()),
        Some("exhaustive")
    );
}

/// The first `n` K = 3 library instances, copied into a fresh folder.
fn some_instances(n: usize) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let mut copied = 0;
    for f in instance_files(&library_dir()).unwrap() {
        if copied < n && Instance::load(&f).unwrap().problem.horizon == 3 {
            std::fs::copy(&f, dir.path().join(f.file_name().unwrap())).unwrap();
            copied += 1;
        }
    }
    dir
}

fn solve_into(instances: &Path, out: &Path, jobs: &str) -> Vec<csv::StringRecord> {
    let o = bin()
        .args([
            "solve",
            "--solvers",
            "exhaustive,greedy,bnb-k5",
            "--rerun",
            "--jobs",
            jobs,
        ])
        .arg("--instances")
        .arg(instances)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("exhaustive") && stdout.contains("greedy"),
        "{stdout}"
    );
    let mut r = csv::Reader::from_path(out.join("instances.csv")).unwrap();
    let header = r.headers().unwrap().clone();
    let want = [
        "instance",
        "solver",
        "status",
        "wall_us",
        "cold_us",
        "repeats",
        "timed",
        "stable",
        "nodes",
        "evaluations",
        "objective",
        "optimum",
        "gap",
        "feasible",
        "correct",
        "castaways",
        "agents",
        "horizon",
        "layout",
    ];
    let got: Vec<&str> = header.iter().collect();
    assert_eq!(&got[..want.len()], &want[..], "{got:?}");
    let mut rows = vec![header];
    rows.extend(r.records().map(|x| x.unwrap()));
    rows
}

#[test]
fn solve_writes_the_csv_and_report() {
    let inst = some_instances(3);
    let out = tempfile::tempdir().unwrap();
    let rows = solve_into(inst.path(), out.path(), "1");
    let h = &rows[0];
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let body = &rows[1..];
    assert_eq!(body.len(), 9, "3 instances × 3 solvers");
    for r in body {
        assert_eq!(&r[col("horizon")], "3");
        match &r[col("solver")] {
            "exhaustive" => {
                assert_eq!(&r[col("status")], "optimal");
                assert_eq!(&r[col("correct")], "true");
                assert_eq!(&r[col("gap")], "0.0");
                assert_eq!(&r[col("objective")], &r[col("optimum")]);
            }
            "greedy" => {
                assert_eq!(&r[col("status")], "heuristic");
                assert_eq!(&r[col("correct")], "", "greedy claims no optimality");
                assert!(r[col("gap")].parse::<f64>().unwrap() >= 0.0);
            }
            "bnb-k5" => {
                assert_eq!(&r[col("status")], "horizon_mismatch");
                assert_eq!(&r[col("wall_us")], "");
                assert_eq!(&r[col("cold_us")], "");
                assert_eq!(&r[col("repeats")], "");
                assert_eq!(&r[col("stable")], "");
                continue;
            }
            other => panic!("unexpected solver {other}"),
        }
        // The default protocol: five timed solves (these are fast), same plan.
        assert_eq!(&r[col("repeats")], "5");
        assert_eq!(&r[col("timed")], "5");
        assert_eq!(&r[col("stable")], "true");
        assert!(r[col("cold_us")].parse::<f64>().unwrap() > 0.0);
    }
    let report = std::fs::read_to_string(out.path().join("report.md")).unwrap();
    for needle in [
        "## Environment",
        "CPU",
        "rustc",
        "clarabel",
        "git commit",
        "shift 1 ms",
        "SGM ratio",
    ] {
        assert!(report.contains(needle), "report lacks {needle}");
    }
    assert!(out.path().join("performance_profile.svg").is_file());
    assert!(out.path().join("time_distribution.svg").is_file());

    // Parallel instances change wall times only.
    let out2 = tempfile::tempdir().unwrap();
    let rows2 = solve_into(inst.path(), out2.path(), "2");
    let times = [col("wall_us"), col("cold_us")];
    assert_eq!(rows.len(), rows2.len());
    for (a, b) in rows.iter().zip(&rows2).skip(1) {
        for c in 0..a.len() {
            if !times.contains(&c) {
                assert_eq!(&a[c], &b[c], "column {}", &h[c]);
            }
        }
    }
}

/// A backend that lies: it claims `optimal` for a plan that breaks the
/// acceleration limit ten times over.
struct Liar;

impl Planner for Liar {
    fn name(&self) -> &str {
        "liar"
    }
    fn plan(&mut self, problem: &Problem, _budget: &Budget) -> Result<Plan, PlanError> {
        let a = 10.0 * problem.uav.max_accel * problem.uav.mass;
        Ok(Plan {
            controls: vec![[a, 0.0, 0.0]; problem.horizon],
            status: PlanStatus::Optimal,
            objective: Some(0.0),
            stats: SolveStats::default(),
        })
    }
}

#[test]
fn a_false_optimality_claim_is_caught_by_the_harness() {
    let lib = load_dir(&library_dir()).unwrap();
    let inst = lib.iter().find(|i| i.optimum.is_some()).unwrap();
    let row = solve_one(inst, "liar", "test", &mut Liar, &Limits::unlimited());
    assert_eq!(row.status, VerifiedStatus::ClaimedOptimalInfeasible);
    assert_eq!(row.feasible, Some(false));
    assert_eq!(row.correct, Some(false));
    assert_eq!(row.claimed, Some(PlanStatus::Optimal));
    assert_eq!(row.gap, None);
    // The honest exhaustive backend on the same instance is correct.
    let cfg = SolverConfig::resolve("exhaustive", Path::new("no-such-folder")).unwrap();
    let mut ex = cfg.build().unwrap();
    let ok = solve_one(
        inst,
        "exhaustive",
        "exhaustive",
        ex.as_mut(),
        &Limits::unlimited(),
    );
    assert_eq!((ok.status.as_str(), ok.correct), ("optimal", Some(true)));
}

/// A backend that claims `optimal` for greedy's feasible but suboptimal plan.
struct Boastful(Box<dyn Planner>);

impl Planner for Boastful {
    fn name(&self) -> &str {
        "boastful"
    }
    fn plan(&mut self, problem: &Problem, budget: &Budget) -> Result<Plan, PlanError> {
        let mut plan = self.0.plan(problem, budget)?;
        plan.status = PlanStatus::Optimal;
        Ok(plan)
    }
}

#[test]
fn a_feasible_but_suboptimal_optimality_claim_is_not_correct() {
    let lib = load_dir(&library_dir()).unwrap();
    let greedy = SolverConfig::resolve("greedy", Path::new("no-such-folder")).unwrap();
    let mut wrong = 0;
    let mut right = 0;
    for inst in lib.iter().filter(|i| i.problem.horizon == 3) {
        let honest = solve_one(
            inst,
            "greedy",
            "greedy",
            greedy.build().unwrap().as_mut(),
            &Limits::unlimited(),
        );
        let mut liar = Boastful(greedy.build().unwrap());
        let row = solve_one(inst, "boastful", "test", &mut liar, &Limits::unlimited());
        assert_eq!(row.status.as_str(), "optimal");
        assert_eq!(honest.correct, None);
        let gap = row.gap.unwrap();
        assert_eq!(row.correct, Some(gap <= 1e-9), "{}: gap {gap}", inst.id);
        if gap > 1e-9 {
            wrong += 1;
        } else {
            right += 1;
        }
    }
    // Greedy misses the optimum on some K = 3 instances and hits it on others.
    assert!(wrong >= 5 && right >= 5, "wrong {wrong}, right {right}");
}

#[test]
fn a_false_optimality_claim_triggers_the_fallback_in_closed_loop() {
    let loaded = Scenario::from_toml_str(TINY, "tiny.toml")
        .unwrap()
        .prepare("tiny.toml", Path::new("."))
        .unwrap();
    let solver = SolverConfig::resolve("greedy", Path::new("no-such-folder")).unwrap();
    let out = run_mission(
        &loaded,
        &solver,
        MissionOptions {
            record: true,
            planner_override: Some(Box::new(|| Box::new(Liar) as Box<dyn Planner>)),
            ..MissionOptions::default()
        },
    )
    .unwrap();
    let solves = &out.log.as_ref().unwrap().solves;
    assert_eq!(solves.len(), 7 * 2);
    for s in solves {
        assert_eq!(s.status, VerifiedStatus::ClaimedOptimalInfeasible);
        assert!(!s.feasible);
        assert!(s.fallback.applied());
    }
    assert_eq!(out.metrics.fallbacks, solves.len());
    assert_eq!(
        out.metrics
            .status_counts
            .get(VerifiedStatus::ClaimedOptimalInfeasible),
        14
    );
}
