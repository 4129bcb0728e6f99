//! External planners that misbehave (issue 26, item 3): one test per fault
//! class, each a complete `castaway solve` run over four frozen instances
//! with `bnb` beside the faulty planner (`tests/planners/faulty.py`), ending
//! with the fault's recorded status and reason, every other row present, and
//! every process the planner started gone (its pids, which it records itself,
//! have no `/proc` entry: neither alive nor a zombie). Also: the restart
//! limit, the closed loop's fallback, and Ctrl-C, SIGTERM and SIGKILL of
//! castaway.
//!
//! The planner is Python: the interpreter is `$CASTAWAY_PYTHON`, else
//! `python3` on `PATH`; without either the tests fail, naming the variable.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use castaway::planners::SolverConfig;
use castaway::solve::{run, SolveOptions, SolveRow};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The Python interpreter of the tests (see the module docs).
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

/// Four K = 3 instances in a folder of their own.
fn instances(dir: &Path) -> PathBuf {
    let d = dir.join("instances");
    std::fs::create_dir_all(&d).unwrap();
    for id in [
        "k3-c01-n01-dense-t0010-a00",
        "k3-c03-n01-sparse-t0010-a00",
        "k3-c05-n04-sparse-t0010-a01",
        "k3-c09-n05-dense-t0010-a01",
    ] {
        let f = format!("{id}.json");
        std::fs::copy(repo().join("scenarios/instances").join(&f), d.join(&f)).unwrap();
    }
    d
}

/// A solver file for the faulty planner in `dir`: `args` after the script.
fn faulty_solver(dir: &Path, name: &str, args: &[&str], extra: &str) -> PathBuf {
    let state = dir.join("state");
    std::fs::create_dir_all(&state).unwrap();
    let mut command = vec![
        python(),
        repo()
            .join("tests/planners/faulty.py")
            .display()
            .to_string(),
        state.display().to_string(),
    ];
    command.extend(args.iter().map(|s| s.to_string()));
    let path = dir.join(format!("{name}.toml"));
    let text = format!(
        "name = \"{name}\"\n{extra}\n[backend.external]\ncommand = {command:?}\nfingerprint = []\n"
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// `castaway solve` of bnb and `solver` on the four instances, one solve per pair.
fn solve(dir: &Path, solver: &Path) -> Vec<SolveRow> {
    solve_jobs(dir, solver, 1, "out")
}

/// [`solve`] with `jobs` threads into `dir/out`.
fn solve_jobs(dir: &Path, solver: &Path, jobs: usize, out: &str) -> Vec<SolveRow> {
    let opts = SolveOptions {
        instances: instances(dir),
        solvers: vec!["bnb".into(), solver.display().to_string()],
        solvers_dir: repo().join("solvers"),
        out: dir.join(out),
        jobs,
        shift_ms: 1.0,
        rerun: false,
        horizon: None,
        repeats: 1,
    };
    let outcome = run(&opts).expect("the run completes");
    assert_eq!(outcome.rows.len(), 8, "a row per instance and solver");
    for r in outcome.rows.iter().filter(|r| r.solver == "bnb") {
        assert_eq!(
            r.status.as_str(),
            "optimal",
            "bnb's rows are untouched: {r:?}"
        );
    }
    outcome.rows
}

/// The faulty planner's rows, in instance order.
fn rows_of<'a>(rows: &'a [SolveRow], name: &str) -> Vec<&'a SolveRow> {
    rows.iter().filter(|r| r.solver == name).collect()
}

/// The pids the planner recorded, checked gone (waiting a moment for the
/// kernel to finish tearing down a killed process group).
fn all_gone(dir: &Path) -> usize {
    let text = std::fs::read_to_string(dir.join("state/pids")).unwrap_or_default();
    let pids: Vec<u32> = text.lines().filter_map(|l| l.parse().ok()).collect();
    let until = Instant::now() + Duration::from_secs(5);
    for &pid in &pids {
        while !castaway::planners::external::process::is_gone(pid) {
            assert!(
                Instant::now() < until,
                "planner process {pid} is left behind: {}",
                std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    pids.len()
}

/// The showcase (seed 1) flown `steps` steps by `solver` in a run whose
/// external planners log to `dir/logs`; its solve rows, once the run's
/// planners are shut down.
fn fly_showcase(dir: &Path, solver: &Path, steps: u64) -> Vec<castaway::metrics::SolveRecord> {
    use castaway::planners::PlannerEnv;
    use castaway::scenario::Scenario;
    use castaway::sim::{run_mission, MissionOptions};
    let cfg = SolverConfig::from_file(solver).unwrap();
    let loaded = Scenario::load_with_overrides(
        &repo().join("scenarios/paper-showcase.toml"),
        &castaway::scenario::seed_steps_overrides(Some(1), Some(steps)),
    )
    .unwrap();
    let env = PlannerEnv::new(Some(dir.join("logs")));
    let out = run_mission(
        &loaded,
        &cfg,
        MissionOptions {
            record: true,
            planners: env.clone(),
            ..Default::default()
        },
    )
    .expect("the mission completes");
    out.log.unwrap().solves
}

fn error(r: &SolveRow) -> &str {
    r.error.as_deref().unwrap_or("")
}

/// The second solve fails with `reason` and the others answer; returns the
/// number of processes started.
fn one_fault(mode: &str, extra: &str, reason: &str) -> (Vec<SolveRow>, usize) {
    one_fault_at(mode, "2", extra, reason)
}

/// [`one_fault`], the fault picked by `at` (faulty.py's AT: the second
/// solve, or `targets=3`, the second instance's problem in any process).
fn one_fault_at(mode: &str, at: &str, extra: &str, reason: &str) -> (Vec<SolveRow>, usize) {
    let dir = tempfile::tempdir().unwrap();
    let solver = faulty_solver(dir.path(), "faulty", &[mode, at], extra);
    let rows = solve(dir.path(), &solver);
    let mine = rows_of(&rows, "faulty");
    for (i, r) in mine.iter().enumerate() {
        if i == 1 {
            assert_eq!(r.status.as_str(), "failed", "{r:?}");
            assert!(
                error(r).contains(reason),
                "reason `{}` lacks `{reason}`",
                error(r)
            );
            assert!(error(r).contains("log: faulty-0.log"), "{}", error(r));
        } else {
            assert_ne!(
                r.status.as_str(),
                "failed",
                "solve {i} must not fail: {r:?}"
            );
            assert_eq!(r.error, None);
        }
    }
    let log = std::fs::read_to_string(dir.path().join("out/logs/faulty-0.log")).unwrap();
    assert!(log.contains("castaway: started pid"), "{log}");
    let started = all_gone(dir.path());
    (rows, started)
}

#[test]
fn a_planner_that_exits_fails_its_solve_and_is_restarted() {
    // It exits on the second instance's problem, in any process: the child
    // inherited from the first instance is retried once on a fresh child
    // (which exits too), and the third instance starts another.
    let (_, started) = one_fault_at(
        "exit",
        "targets=3",
        "",
        "closed its pipe (exited, exit status: 3)",
    );
    assert_eq!(started, 3, "the retry and one restart");
}

#[test]
fn a_planner_that_exits_between_solves_costs_no_instance_its_row() {
    // It answers the first instance, then exits: the second instance's
    // planner finds the child gone before its first answer and retries on a
    // fresh one; no row fails.
    let dir = tempfile::tempdir().unwrap();
    let solver = faulty_solver(dir.path(), "quitter", &["exit_after", "1"], "");
    let rows = solve(dir.path(), &solver);
    for r in rows_of(&rows, "quitter") {
        assert_eq!(r.status.as_str(), "heuristic", "{r:?}");
        assert_eq!(r.error, None);
    }
    let log = std::fs::read_to_string(dir.path().join("out/logs/quitter-0.log")).unwrap();
    assert!(log.contains("a fresh child retries it"), "{log}");
    assert_eq!(all_gone(dir.path()), 2);
}

#[test]
fn restarts_are_counted_per_planner_so_rows_do_not_depend_on_jobs() {
    // No restarts allowed, and the second instance's problem kills the child:
    // only that instance fails, at any --jobs (the restart account belongs
    // to the instance's planner, not to the process slot that served it).
    let dir = tempfile::tempdir().unwrap();
    let solver = faulty_solver(dir.path(), "fragile", &["wrong_id", "targets=3"], "");
    let text = std::fs::read_to_string(&solver).unwrap();
    std::fs::write(&solver, format!("{text}max_restarts = 0\n")).unwrap();
    let outcome = |jobs: usize| -> Vec<(String, String, String)> {
        let rows = solve_jobs(dir.path(), &solver, jobs, &format!("out-{jobs}"));
        rows_of(&rows, "fragile")
            .iter()
            .map(|r| {
                (
                    r.instance.clone(),
                    r.status.as_str().to_string(),
                    error(r).to_string(),
                )
            })
            .collect()
    };
    let one = outcome(1);
    let failed: Vec<_> = one.iter().filter(|r| r.1 == "failed").collect();
    assert_eq!(failed.len(), 1, "{one:?}");
    assert!(failed[0].0.starts_with("k3-c03-"), "{one:?}");
    assert!(
        failed[0].2.contains("an id that is not the solve"),
        "{one:?}"
    );
    let two: Vec<_> = outcome(2)
        .into_iter()
        .map(|(i, s, e)| (i, s, e.replace("fragile-1.log", "fragile-0.log")))
        .collect();
    assert_eq!(one, two);
    all_gone(dir.path());
}

#[test]
fn a_planner_that_hangs_is_stopped_at_its_time_limit() {
    let extra = "time_limit_ms = 300\n";
    let t = Instant::now();
    let (rows, started) = one_fault(
        "hang",
        extra,
        "time limit: no plan 200 ms after the time limit",
    );
    assert_eq!(started, 2);
    let hung = rows_of(&rows, "faulty")[1];
    assert!(
        hung.wall_us.unwrap() >= 500e3,
        "waited the limit and the grace: {hung:?}"
    );
    assert!(t.elapsed() < Duration::from_secs(20));
}

#[test]
fn a_planner_that_hangs_after_evaluating_flies_its_best_evaluated_plan() {
    let dir = tempfile::tempdir().unwrap();
    let solver = faulty_solver(
        dir.path(),
        "faulty",
        &["evaluate_then_hang", "1"],
        "time_limit_ms = 200\n",
    );
    let rows = solve(dir.path(), &solver);
    let cut = rows_of(&rows, "faulty")[0];
    // The zero plan it evaluated is feasible on this instance: the solve is cut, not failed.
    assert_eq!(cut.status.as_str(), "time_limit", "{cut:?}");
    assert_eq!(
        cut.evaluations,
        Some(3),
        "one callback of K = 3 evaluations"
    );
    assert!(cut.objective.is_some());
    assert_eq!(all_gone(dir.path()), 2);
}

#[test]
fn a_line_that_is_not_json_fails_the_solve_escaped() {
    let (rows, started) = one_fault("nonjson", "", "not a protocol message");
    assert_eq!(started, 2);
    let e = error(rows_of(&rows, "faulty")[1]);
    assert!(e.contains("\\u{1b}[31m<script>"), "quoted and escaped: {e}");
    assert!(!e.contains('\u{1b}') && !e.contains('\n'), "{e:?}");
}

#[test]
fn a_huge_line_fails_the_solve() {
    let (_, started) = one_fault("huge", "", "a line longer than 16 MiB");
    assert_eq!(started, 2);
}

#[test]
fn an_answer_to_another_id_fails_the_solve() {
    // The faulty planner answers id + 1000.
    let (_, started) = one_fault("wrong_id", "", "an id that is not the solve");
    assert_eq!(started, 2);
}

#[test]
fn a_plan_with_the_wrong_number_of_controls_fails_but_keeps_the_child() {
    let (_, started) = one_fault(
        "wrong_count",
        "",
        "the plan has 2 control(s), the horizon K is 3",
    );
    assert_eq!(started, 1, "the conversation is in step: no restart");
}

#[test]
fn a_plan_with_nan_fails_the_solve() {
    let (_, started) = one_fault("nan", "", "NaN and Infinity are not JSON numbers");
    assert_eq!(started, 2);
}

#[test]
fn an_unknown_status_fails_the_solve_but_keeps_the_child() {
    let (_, started) = one_fault("unknown_status", "", "unknown status \"splendid\\n\"");
    assert_eq!(started, 1);
}

#[test]
fn a_planner_that_fails_to_start_fails_every_solve() {
    // A program that does not exist: no restart can help.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("missing.toml");
    std::fs::write(
        &path,
        "name = \"missing\"\n[backend.external]\ncommand = [\"./no-such-planner\"]\nfingerprint = []\n",
    )
    .unwrap();
    let rows = solve(dir.path(), &path);
    let mine = rows_of(&rows, "missing");
    assert!(
        error(mine[0]).contains("no-such-planner` does not exist"),
        "{}",
        error(mine[0])
    );
    for r in &mine[1..] {
        assert_eq!(r.status.as_str(), "failed");
        assert!(error(r).contains("not restarted"), "{}", error(r));
    }
    // One that never says hello: a transient fault, so every instance's
    // planner tries once (its restart account is its own).
    let dir = tempfile::tempdir().unwrap();
    let solver = faulty_solver(dir.path(), "mute", &["slow_start", "1"], "");
    let text = std::fs::read_to_string(&solver).unwrap();
    std::fs::write(
        &solver,
        format!("{text}startup_timeout_ms = 2000\nmax_restarts = 2\n"),
    )
    .unwrap();
    let rows = solve(dir.path(), &solver);
    for r in rows_of(&rows, "mute") {
        assert!(
            error(r).contains("no hello within startup_timeout_ms = 2000 ms"),
            "{}",
            error(r)
        );
    }
    assert_eq!(all_gone(dir.path()), 4, "one start per instance");
}

#[test]
fn a_protocol_version_mismatch_is_refused_once() {
    let dir = tempfile::tempdir().unwrap();
    let solver = faulty_solver(dir.path(), "v2", &["version", "1"], "");
    let rows = solve(dir.path(), &solver);
    let mine = rows_of(&rows, "v2");
    assert!(
        error(mine[0])
            .contains("protocol version mismatch: the planner speaks 2, castaway speaks 1"),
        "{}",
        error(mine[0])
    );
    for r in &mine {
        assert_eq!(r.status.as_str(), "failed");
    }
    assert_eq!(all_gone(dir.path()), 1, "never restarted");
}

#[test]
fn after_max_restarts_the_remaining_solves_fail_without_a_restart() {
    // One planner per drone of a mission: each gets its own max_restarts.
    let dir = tempfile::tempdir().unwrap();
    let solver = faulty_solver(dir.path(), "crashy", &["exit", "1", "every"], "");
    let text = std::fs::read_to_string(&solver).unwrap();
    std::fs::write(&solver, format!("{text}max_restarts = 2\n")).unwrap();
    let solves = fly_showcase(dir.path(), &solver, 5);
    for agent in 0..2 {
        let mine: Vec<_> = solves.iter().filter(|s| s.agent == agent).collect();
        assert_eq!(mine.len(), 5);
        for s in &mine[..3] {
            assert!(
                s.error.as_deref().unwrap().contains("closed its pipe"),
                "{s:?}"
            );
        }
        for s in &mine[3..] {
            let e = s.error.as_deref().unwrap();
            assert!(
                e.contains("not restarted: its max_restarts = 2 restarts are spent"),
                "{e}"
            );
            assert!(e.contains("last fault: the planner closed its pipe"), "{e}");
            assert!(e.contains("raise max_restarts"), "{e}");
            assert_ne!(s.fallback.as_str(), "none");
        }
    }
    assert_eq!(all_gone(dir.path()), 6, "three children per drone");
}

#[test]
fn the_closed_loop_flies_the_fallback_when_the_planner_fails() {
    let dir = tempfile::tempdir().unwrap();
    let solver = faulty_solver(dir.path(), "faulty", &["exit", "3"], "");
    let solves = fly_showcase(dir.path(), &solver, 4);
    assert_eq!(solves.len(), 8, "two drones, four steps");
    let failed: Vec<_> = solves
        .iter()
        .filter(|s| s.status.as_str() == "failed")
        .collect();
    assert_eq!(failed.len(), 1, "{solves:?}");
    assert_ne!(failed[0].fallback.as_str(), "none", "the fallback flew");
    assert!(failed[0]
        .error
        .as_deref()
        .unwrap()
        .contains("closed its pipe"));
    assert!(solves
        .iter()
        .filter(|s| s.status.as_str() != "failed")
        .all(|s| s.pipe_us.is_some()));
    // One child per drone, the failed one restarted once.
    assert_eq!(all_gone(dir.path()), 3);
}

/// `castaway solve` as a process, with a planner that hangs in its first
/// solve; returns it once the planner has started.
fn castaway_with_hung_planner(dir: &Path, mode: &str) -> std::process::Child {
    let solver = faulty_solver(dir, "hung", &[mode, "1"], "");
    let child = Command::new(env!("CARGO_BIN_EXE_castaway"))
        .args(["solve", "--instances"])
        .arg(instances(dir))
        .arg("--solvers")
        .arg(&solver)
        .arg("--out")
        .arg(dir.join("out"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let until = Instant::now() + Duration::from_secs(20);
    while !dir.join("state/count").exists() {
        assert!(Instant::now() < until, "the planner never got a solve");
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

fn signal(child: &std::process::Child, sig: rustix::process::Signal) {
    let pid = rustix::process::Pid::from_raw(child.id() as i32).unwrap();
    rustix::process::kill_process(pid, sig).unwrap();
}

#[test]
fn ctrl_c_and_sigterm_kill_the_planners_and_exit() {
    use rustix::process::Signal;
    for (sig, code) in [(Signal::INT, 130), (Signal::TERM, 143)] {
        let dir = tempfile::tempdir().unwrap();
        let mut castaway = castaway_with_hung_planner(dir.path(), "hang");
        signal(&castaway, sig);
        let status = castaway.wait().unwrap();
        assert_eq!(status.code(), Some(code), "{sig:?}");
        assert_eq!(all_gone(dir.path()), 1);
    }
}

#[test]
fn sigkill_of_castaway_leaves_no_planner_behind() {
    use rustix::process::Signal;
    // Busy (never reading: only the parent-death signal reaches it) and
    // blocked on stdin (end of file reaches it too).
    for mode in ["hang", "block"] {
        let dir = tempfile::tempdir().unwrap();
        let mut castaway = castaway_with_hung_planner(dir.path(), mode);
        signal(&castaway, Signal::KILL);
        let _ = castaway.wait();
        assert_eq!(all_gone(dir.path()), 1, "{mode}");
    }
}
