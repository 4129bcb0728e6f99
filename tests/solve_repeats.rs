//! The repeated-timing protocol of `castaway solve`: one cold solve by a fresh
//! planner, then warm repeats with the same planner, the median reported; the
//! stability check, the 200 ms cap, `--repeats` validation and the cache key.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use castaway::instances::{instance_files, load_dir, Instance};
use castaway::planners::{
    Budget, Limits, Plan, PlanError, PlanStatus, Planner, SolveStats, SolverConfig,
};
use castaway::problem::Problem;
use castaway::solve::{run, solve_one, solve_repeated, solve_with, SolveOptions, SolveRow};

fn library_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/instances")
}

fn solvers_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("solvers")
}

/// The first `n` K = 3 library instances.
fn k3_instances(n: usize) -> Vec<Instance> {
    let lib = load_dir(&library_dir()).unwrap();
    let out: Vec<Instance> = lib
        .into_iter()
        .filter(|i| i.problem.horizon == 3 && i.optimum.is_some())
        .take(n)
        .collect();
    assert_eq!(out.len(), n);
    out
}

fn build(name: &str) -> Box<dyn Planner> {
    SolverConfig::resolve(name, &solvers_dir())
        .unwrap()
        .build()
        .unwrap()
}

/// The verdict columns, which the repeats must not change.
fn verdict(r: &SolveRow) -> impl PartialEq + std::fmt::Debug {
    (
        r.status,
        r.objective,
        r.gap,
        r.feasible,
        r.correct,
        r.claimed,
        r.nodes,
        r.evaluations,
        r.bound,
    )
}

#[test]
fn fast_exact_solvers_are_timed_every_time_and_stable() {
    for inst in k3_instances(2) {
        for name in ["exhaustive", "bnb"] {
            let row = solve_repeated(
                &inst,
                name,
                name,
                build(name).as_mut(),
                &Limits::unlimited(),
                3,
            );
            assert_eq!(row.repeats, Some(3), "{name} on {}", inst.id);
            assert_eq!(row.timed, Some(3), "{name} on {}", inst.id);
            assert_eq!(row.stable, Some(true), "{name} on {}", inst.id);
            let (cold, wall) = (row.cold_us.unwrap(), row.wall_us.unwrap());
            assert!(cold > 0.0 && wall > 0.0, "{cold} {wall}");
            assert_eq!(row.status.as_str(), "optimal", "{name} on {}", inst.id);
            assert_eq!(row.correct, Some(true), "{name} on {}", inst.id);
            // The first solve is solve_one's: same verdict as a fresh single solve.
            let once = solve_one(
                &inst,
                name,
                name,
                build(name).as_mut(),
                &Limits::unlimited(),
            );
            assert_eq!(verdict(&row), verdict(&once), "{name} on {}", inst.id);
            assert_eq!(
                (once.cold_us, once.repeats, once.timed, once.stable),
                (None, None, None, None)
            );
        }
    }
}

#[test]
fn one_repeat_is_the_cold_solve_alone() {
    let inst = &k3_instances(1)[0];
    let row = solve_repeated(
        inst,
        "bnb",
        "bnb",
        build("bnb").as_mut(),
        &Limits::unlimited(),
        1,
    );
    assert_eq!((row.repeats, row.timed), (Some(1), Some(1)));
    assert_eq!(row.stable, None, "no repeat, nothing compared");
    assert_eq!(row.wall_us, row.cold_us);
}

/// A planner whose plan alternates between two (feasible) controls on
/// successive calls.
/// A heuristic plan with the control `[ux, 0, 0]` at every step.
fn fixed_plan(problem: &Problem, ux: f64) -> Plan {
    Plan {
        controls: vec![[ux, 0.0, 0.0]; problem.horizon],
        status: PlanStatus::Heuristic,
        objective: None,
        stats: SolveStats::default(),
    }
}

struct Flipper {
    calls: usize,
}

impl Planner for Flipper {
    fn name(&self) -> &str {
        "flipper"
    }
    fn plan(&mut self, problem: &Problem, _budget: &Budget) -> Result<Plan, PlanError> {
        let a = if self.calls.is_multiple_of(2) {
            0.0
        } else {
            0.01
        };
        self.calls += 1;
        Ok(fixed_plan(problem, a))
    }
}

/// A planner that fails on the calls listed in `fail_on` and hovers otherwise.
struct Flaky {
    calls: usize,
    fail_on: fn(usize) -> bool,
}

impl Planner for Flaky {
    fn name(&self) -> &str {
        "flaky"
    }
    fn plan(&mut self, problem: &Problem, _budget: &Budget) -> Result<Plan, PlanError> {
        let call = self.calls;
        self.calls += 1;
        if (self.fail_on)(call) {
            return Err(PlanError::Backend {
                backend: "flaky",
                reason: format!("call {call}"),
            });
        }
        Ok(fixed_plan(problem, 0.0))
    }
}

#[test]
fn a_plan_that_changes_on_repeat_is_unstable() {
    let inst = &k3_instances(1)[0];
    let mut flipper = Flipper { calls: 0 };
    let row = solve_repeated(
        inst,
        "flipper",
        "test",
        &mut flipper,
        &Limits::unlimited(),
        3,
    );
    assert_eq!(flipper.calls, 3);
    assert_eq!((row.timed, row.stable), (Some(3), Some(false)));
    // The verdict is the first plan's.
    assert_eq!(row.status.as_str(), "heuristic");
    assert_eq!(row.feasible, Some(true));

    // A planner that answers the same every time is stable.
    let mut same = Flaky {
        calls: 0,
        fail_on: |_| false,
    };
    let row = solve_repeated(inst, "same", "test", &mut same, &Limits::unlimited(), 3);
    assert_eq!((row.timed, row.stable), (Some(3), Some(true)));

    // Failing every time is stable; failing only once is not.
    let mut always = Flaky {
        calls: 0,
        fail_on: |_| true,
    };
    let row = solve_repeated(inst, "always", "test", &mut always, &Limits::unlimited(), 3);
    assert_eq!(row.status.as_str(), "failed");
    assert_eq!((row.timed, row.stable), (Some(3), Some(true)));
    let mut first = Flaky {
        calls: 0,
        fail_on: |c| c == 0,
    };
    let row = solve_repeated(inst, "first", "test", &mut first, &Limits::unlimited(), 3);
    assert_eq!(row.status.as_str(), "failed");
    assert_eq!(row.stable, Some(false));
    let mut later = Flaky {
        calls: 0,
        fail_on: |c| c == 2,
    };
    let row = solve_repeated(inst, "later", "test", &mut later, &Limits::unlimited(), 3);
    assert_eq!(row.status.as_str(), "heuristic");
    assert_eq!(row.stable, Some(false));
}

/// A planner that sleeps `naps[call]` on each call (the last nap once they run out).
struct Sleepy {
    naps: Vec<Duration>,
    calls: usize,
}

impl Sleepy {
    fn new(naps_ms: &[u64]) -> Sleepy {
        Sleepy {
            naps: naps_ms
                .iter()
                .map(|&ms| Duration::from_millis(ms))
                .collect(),
            calls: 0,
        }
    }
}

impl Planner for Sleepy {
    fn name(&self) -> &str {
        "sleepy"
    }
    fn plan(&mut self, problem: &Problem, _budget: &Budget) -> Result<Plan, PlanError> {
        let nap = self.naps[self.calls.min(self.naps.len() - 1)];
        self.calls += 1;
        std::thread::sleep(nap);
        Ok(fixed_plan(problem, 0.0))
    }
}

#[test]
fn wall_time_is_the_median_and_cold_time_the_first() {
    let inst = &k3_instances(1)[0];
    // A slow cold solve, then fast warm ones: the median is a warm time.
    let mut p = Sleepy::new(&[60, 1]);
    let row = solve_repeated(inst, "sleepy", "test", &mut p, &Limits::unlimited(), 5);
    assert_eq!((row.timed, p.calls), (Some(5), 5));
    let (cold, wall) = (row.cold_us.unwrap(), row.wall_us.unwrap());
    assert!(cold >= 60e3, "cold {cold} µs");
    // (The mean would be 12.8 ms.)
    assert!((1e3..10e3).contains(&wall), "median {wall} µs");
    // Three solves of 1, 90 and 20 ms: the median is the 20 ms one (the mean 37 ms).
    let row = solve_repeated(
        inst,
        "sleepy",
        "test",
        &mut Sleepy::new(&[1, 90, 20]),
        &Limits::unlimited(),
        3,
    );
    let wall = row.wall_us.unwrap();
    assert!((20e3..35e3).contains(&wall), "median {wall} µs");
    assert!(row.cold_us.unwrap() < 20e3);
}

/// A planner that records how much of its budget is left when it is called,
/// then sleeps 30 ms.
struct BudgetProbe(Vec<Option<Duration>>);

impl Planner for BudgetProbe {
    fn name(&self) -> &str {
        "probe"
    }
    fn plan(&mut self, problem: &Problem, budget: &Budget) -> Result<Plan, PlanError> {
        let now = std::time::Instant::now();
        self.0
            .push(budget.deadline.map(|d| d.saturating_duration_since(now)));
        std::thread::sleep(Duration::from_millis(30));
        Ok(fixed_plan(problem, 0.0))
    }
}

#[test]
fn every_solve_gets_a_fresh_budget_from_the_limit() {
    let inst = &k3_instances(1)[0];
    let limit = Duration::from_secs(1);
    let mut probe = BudgetProbe(Vec::new());
    let row = solve_repeated(
        inst,
        "probe",
        "test",
        &mut probe,
        &Limits {
            time: Some(limit),
            evaluations: None,
        },
        3,
    );
    assert_eq!(row.timed, Some(3));
    assert_eq!(probe.0.len(), 3);
    for (k, left) in probe.0.iter().enumerate() {
        // A budget carried over would have lost 30 ms per earlier solve.
        let left = left.expect("a deadline");
        assert!(
            left <= limit && limit - left < Duration::from_millis(10),
            "solve {k}: {left:?} left"
        );
    }
    let mut probe = BudgetProbe(Vec::new());
    solve_repeated(inst, "probe", "test", &mut probe, &Limits::unlimited(), 2);
    assert_eq!(probe.0, [None, None]);
}

#[test]
fn repeats_stop_once_the_pair_has_spent_200_ms() {
    let inst = &k3_instances(1)[0];
    // 110 ms a solve: a repeat starts after the first (110 ms ≤ 200 ms), none
    // after the second (220 ms).
    let row = solve_repeated(
        inst,
        "slow",
        "test",
        &mut Sleepy::new(&[110]),
        &Limits::unlimited(),
        5,
    );
    assert_eq!((row.repeats, row.timed), (Some(5), Some(2)));
    assert_eq!(row.stable, Some(true));
    assert!(row.wall_us.unwrap() >= 110e3, "{:?}", row.wall_us);
}

#[test]
fn skipped_pairs_leave_the_timing_columns_empty() {
    let inst = &k3_instances(1)[0];
    let cfg = SolverConfig::resolve("bnb-k5", &solvers_dir()).unwrap();
    let row = solve_with(inst, &cfg, 3);
    assert_eq!(row.status.as_str(), "horizon_mismatch");
    assert_eq!(
        (row.wall_us, row.cold_us, row.repeats, row.timed, row.stable),
        (None, None, None, None, None)
    );
    let cfg = SolverConfig::resolve("greedy", &solvers_dir()).unwrap();
    let row = solve_with(inst, &cfg, 4);
    assert_eq!((row.repeats, row.timed), (Some(4), Some(4)));
    assert_eq!(row.stable, Some(true));
}

#[test]
fn a_bad_repeats_value_is_refused_with_exit_code_2() {
    let inst = instances_folder(1);
    for bad in ["0", "1001"] {
        let out = Command::new(env!("CARGO_BIN_EXE_castaway"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args([
                "solve",
                "--solvers",
                "greedy",
                "--repeats",
                bad,
                "--instances",
            ])
            .arg(inst.path())
            .arg("--out")
            .arg(inst.path().join("out"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "--repeats {bad}: {stderr}");
        assert!(stderr.contains("--repeats"), "{stderr}");
        assert!(stderr.contains("1..=1000"), "{stderr}");
        assert!(!inst.path().join("out/instances.csv").exists());
    }
}

/// The first `n` K = 3 library instances, copied into a fresh folder.
fn instances_folder(n: usize) -> tempfile::TempDir {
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

fn options(instances: &Path, out: &Path, repeats: usize) -> SolveOptions {
    SolveOptions {
        instances: instances.to_path_buf(),
        solvers: vec!["bnb".into(), "greedy".into(), "bnb-k5".into()],
        solvers_dir: solvers_dir(),
        out: out.to_path_buf(),
        jobs: 1,
        shift_ms: 1.0,
        rerun: false,
        horizon: None,
        repeats,
    }
}

fn report(out: &Path) -> String {
    std::fs::read_to_string(out.join("report.md")).unwrap()
}

#[test]
fn the_cache_reuses_rows_of_the_same_repeats_only() {
    let inst = instances_folder(2);
    let out = tempfile::tempdir().unwrap();
    let first = run(&options(inst.path(), out.path(), 2)).unwrap();
    assert_eq!(first.reused, 0);
    assert_eq!(first.rows.len(), 6);
    let attempted: Vec<&SolveRow> = first.rows.iter().filter(|r| r.attempted()).collect();
    assert_eq!(attempted.len(), 4, "bnb-k5 is skipped on K = 3");
    for r in &attempted {
        assert_eq!(
            (r.repeats, r.timed, r.stable),
            (Some(2), Some(2), Some(true))
        );
    }
    let text = report(out.path());
    assert!(!text.contains("row(s) reused"), "{text}");
    assert!(
        text.contains("then up to 1 warm repeat(s) with the same planner"),
        "{text}"
    );
    assert!(text.contains("median cold (µs)") && text.contains("plan changed on repeat"));
    let cells = |solver: &str| -> Vec<String> {
        let table = text
            .split("## Wall time and work per solve")
            .nth(1)
            .unwrap();
        let line = table
            .lines()
            .find(|l| l.starts_with(&format!("| {solver} |")))
            .unwrap();
        line.split('|').map(|c| c.trim().to_string()).collect()
    };
    for solver in ["bnb", "greedy"] {
        // | solver | min | median | p95 | p99 | max | median cold | misses | changed | …
        let c = cells(solver);
        assert_ne!(c[7], "–", "{solver} has a median cold time");
        assert_eq!(c[9], "0.0 % (0/2)", "{solver}: no plan changed: {text}");
    }

    // The same protocol: every attempted row is reused, unchanged, and the
    // report too (how many rows an invocation reused goes to stderr only).
    let before = report(out.path());
    let again = run(&options(inst.path(), out.path(), 2)).unwrap();
    assert_eq!(again.reused, 4);
    assert_eq!(again.rows, first.rows);
    assert_eq!(report(out.path()), before);

    // Another protocol: everything is recomputed.
    let three = run(&options(inst.path(), out.path(), 3)).unwrap();
    assert_eq!(three.reused, 0);
    assert!(!report(out.path()).contains("row(s) reused"));
    for r in three.rows.iter().filter(|r| r.attempted()) {
        assert_eq!((r.repeats, r.timed), (Some(3), Some(3)), "{}", r.solver);
    }
    assert_eq!(run(&options(inst.path(), out.path(), 3)).unwrap().reused, 4);
}

#[test]
fn an_old_csv_without_the_timing_columns_is_recomputed() {
    let inst = instances_folder(2);
    let out = tempfile::tempdir().unwrap();
    run(&options(inst.path(), out.path(), 2)).unwrap();
    // Rewrite instances.csv as the previous version wrote it: no timing columns.
    let csv_path = out.path().join("instances.csv");
    let mut r = csv::Reader::from_path(&csv_path).unwrap();
    let header = r.headers().unwrap().clone();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !["cold_us", "repeats", "timed", "stable"].contains(&&header[i]))
        .collect();
    assert_eq!(keep.len() + 4, header.len());
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(keep.iter().map(|&i| &header[i])).unwrap();
    for rec in r.records() {
        let rec = rec.unwrap();
        w.write_record(keep.iter().map(|&i| &rec[i])).unwrap();
    }
    std::fs::write(&csv_path, w.into_inner().unwrap()).unwrap();

    let outcome = run(&options(inst.path(), out.path(), 2)).unwrap();
    assert_eq!(outcome.reused, 0);
    for r in outcome.rows.iter().filter(|r| r.attempted()) {
        assert_eq!((r.repeats, r.timed), (Some(2), Some(2)));
        assert!(r.cold_us.is_some());
    }
    // And the rewritten file has the columns again, after wall_us.
    let mut r = csv::Reader::from_path(&csv_path).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let at = h.iter().position(|c| c == "wall_us").unwrap();
    assert_eq!(
        &h[at..at + 5],
        ["wall_us", "cold_us", "repeats", "timed", "stable"]
    );

    // A garbled file is not overwritten: it is refused (bad input), untouched, no panic.
    std::fs::write(&csv_path, "not,a\ncsv \"file").unwrap();
    let err = run(&options(inst.path(), out.path(), 2)).unwrap_err();
    assert!(
        matches!(err, castaway::solve::SolveError::Input(_)),
        "{err}"
    );
    assert!(err.to_string().contains("instances.csv"), "{err}");
    assert_eq!(
        std::fs::read_to_string(&csv_path).unwrap(),
        "not,a\ncsv \"file"
    );
}

#[test]
fn rows_of_another_build_or_configuration_make_the_resume_refuse() {
    let inst = instances_folder(2);
    let out = tempfile::tempdir().unwrap();
    run(&options(inst.path(), out.path(), 2)).unwrap();
    let csv_path = out.path().join("instances.csv");
    let text = std::fs::read_to_string(&csv_path).unwrap();
    let code = castaway::fingerprint::CODE_HASH;
    assert!(
        text.contains(&format!("code={code}")),
        "rows carry the fingerprint"
    );

    // Another build: the code fingerprint is named, and --rerun recomputes.
    std::fs::write(
        &csv_path,
        text.replace(&format!("code={code}"), "code=0000"),
    )
    .unwrap();
    let err = run(&options(inst.path(), out.path(), 2))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("code fingerprint") && err.contains("--rerun"),
        "{err}"
    );
    assert!(err.contains("instances.csv"), "{err}");
    let mut rerun = options(inst.path(), out.path(), 2);
    rerun.rerun = true;
    assert_eq!(run(&rerun).unwrap().reused, 0);
    assert_eq!(run(&options(inst.path(), out.path(), 2)).unwrap().reused, 4);

    // Another solver setting: the setting is named.
    let text = std::fs::read_to_string(&csv_path).unwrap();
    let setting = "\"\"warm_start\"\":false";
    assert!(text.contains(setting), "settings are stored as JSON");
    let tampered = text.replacen(setting, "\"\"warm_start\"\":true", 1);
    std::fs::write(&csv_path, tampered).unwrap();
    let err = run(&options(inst.path(), out.path(), 2))
        .unwrap_err()
        .to_string();
    assert!(err.contains("`backend.bnb.warm_start` of `bnb`"), "{err}");
}
