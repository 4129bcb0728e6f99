//! Protocol overhead of external planners (criterion; issue 26): the null
//! round trip of a solve and of an evaluation callback with the child already
//! running (its start excluded), on the reference K = 5 problem of the
//! runtime measurement (`k5-c05-n03-dense-t0010-a01`, 5 castaways, 3 drones,
//! a 2.8 kB `solve` line).
//!
//! The planners do no work: `examples/planners/null.c` (compiled here with
//! `cc -O2`) and `examples/planners/null.py` (`$CASTAWAY_PYTHON`, else
//! `python3`), each answering the zero plan, or first making 100 `evaluate`
//! callbacks of it. Ids: `external/solve/<planner>` (one solve: the whole
//! `plan_with`, the harness's side included: serialising the problem, the
//! child's CPU-time reads, parsing the plan), `external/callbacks100/<planner>`
//! (a solve with 100 callbacks) and `external/evaluator-k5` (the evaluator
//! alone on the zero plan, which a callback also runs). After the run it prints
//! the medians and the per-callback overhead, (callbacks100 − solve)/100 −
//! evaluator.
//!
//! The reference in the same run, `external/pipe-reference/null-c`, is the
//! bare pipe: the bench itself writes a line as long as the `solve` line to
//! the compiled null planner (a `ping` padded to that length) and reads its
//! `pong`, with no JSON built or parsed. What `solve/null-c` costs beyond it is
//! the harness's side and the planner's parsing; on a virtual machine whose
//! idle cores are slow to wake, the reference itself dominates (see
//! docs/benchmarks.md). `cargo bench --bench external`.

use std::hint::black_box;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use castaway::instances::Instance;
use castaway::planners::external::protocol::{self, WireBudget};
use castaway::planners::{Budget, Planner, PlannerEnv, SolverConfig};
use castaway::problem::Evaluator;
use criterion::{Criterion, Throughput};

const CALLBACKS: u64 = 100;
const REFERENCE: &str = "k5-c05-n03-dense-t0010-a01";

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The null planners' commands: (label, argv), the C one compiled first.
fn planners() -> Vec<(&'static str, Vec<String>)> {
    let exe = Path::new(env!("CARGO_TARGET_TMPDIR")).join("null-planner-c");
    let built = Command::new("cc")
        .args(["-O2", "-o"])
        .arg(&exe)
        .arg(repo().join("examples/planners/null.c"))
        .status()
        .is_ok_and(|s| s.success());
    assert!(built, "cc could not compile examples/planners/null.c");
    let py = std::env::var("CASTAWAY_PYTHON").unwrap_or_else(|_| "python3".into());
    vec![
        ("null-c", vec![exe.display().to_string()]),
        (
            "null-py",
            vec![
                py,
                repo()
                    .join("examples/planners/null.py")
                    .display()
                    .to_string(),
            ],
        ),
    ]
}

fn planner(env: &PlannerEnv, name: &str, argv: &[String], callbacks: u64) -> Box<dyn Planner> {
    let mut argv = argv.to_vec();
    if callbacks > 0 {
        if name == "null-py" {
            argv.push("--evaluate".into());
        }
        argv.push(callbacks.to_string());
    }
    let text = format!(
        "name = \"{name}-{callbacks}\"\n[backend.external]\ncommand = {argv:?}\nfingerprint = []\n"
    );
    let cfg = SolverConfig::from_toml_str(&text, "bench").unwrap();
    cfg.build_in(env).unwrap()
}

/// The bare pipe round trip: a `ping` line padded to `len` bytes to the
/// compiled null planner and its `pong` back, timed by criterion.
fn pipe_reference(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    exe: &str,
    len: usize,
) {
    let mut child = Command::new(exe)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("the null planner starts");
    let mut to_child = child.stdin.take().expect("piped stdin");
    let mut from_child = BufReader::new(child.stdout.take().expect("piped stdout"));
    let envelope = "{\"type\":\"ping\",\"id\":1,\"pad\":\"\"}\n".len();
    let line = format!(
        "{{\"type\":\"ping\",\"id\":1,\"pad\":\"{}\"}}\n",
        "x".repeat(len.saturating_sub(envelope))
    );
    let mut reply = String::new();
    g.throughput(Throughput::Elements(1));
    g.bench_function("pipe-reference/null-c", |b| {
        b.iter(|| {
            to_child.write_all(line.as_bytes()).unwrap();
            to_child.flush().unwrap();
            reply.clear();
            from_child.read_line(&mut reply).unwrap();
            assert!(
                reply.starts_with("{\"type\":\"pong\""),
                "null-c answers a ping"
            );
        })
    });
    drop(to_child);
    let _ = child.wait();
}

/// The length of the harness's `solve` line for `inst`, written by the
/// protocol's own writer (unlimited budget, as in the bench).
fn solve_line_len(inst: &Instance) -> usize {
    let mut line = Vec::new();
    let budget = WireBudget {
        time_limit_ms: None,
        max_evaluations: None,
    };
    protocol::solve(&mut line, 1, &inst.problem, budget, 0);
    line.len()
}

fn benches(c: &mut Criterion) {
    let inst =
        Instance::load(&repo().join(format!("scenarios/instances/{REFERENCE}.json"))).unwrap();
    let ev = Evaluator::new(&inst.problem).unwrap();
    let env = PlannerEnv::new(None);
    let mut g = c.benchmark_group("external");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    let zero = vec![[0.0; 3]; inst.problem.horizon];
    g.bench_function("evaluator-k5", |b| b.iter(|| ev.evaluate(black_box(&zero))));
    let planners = planners();
    pipe_reference(&mut g, &planners[0].1[0], solve_line_len(&inst));
    for (name, argv) in planners {
        let mut p = planner(&env, name, &argv, 0);
        let budget = Budget::unlimited();
        assert!(p.plan_with(&ev, &budget).is_ok(), "{name} answers");
        g.throughput(Throughput::Elements(1));
        g.bench_function(format!("solve/{name}"), |b| {
            b.iter(|| p.plan_with(black_box(&ev), &budget))
        });
        let mut p = planner(&env, name, &argv, CALLBACKS);
        let plan = p.plan_with(&ev, &budget).unwrap();
        assert_eq!(
            plan.stats.evaluations,
            CALLBACKS * 5,
            "{name}: 100 callbacks of K = 5"
        );
        g.throughput(Throughput::Elements(CALLBACKS));
        g.bench_function(format!("callbacks100/{name}"), |b| {
            b.iter(|| p.plan_with(black_box(&ev), &budget))
        });
    }
    g.finish();
    for (name, o) in env.overheads() {
        println!(
            "runtime measurement ({name}): {:.1} µs per solve round trip, {:.1} µs per empty ping",
            o.solve_us, o.message_us
        );
    }
}

/// Criterion's median estimate of `id` (ns), from `target/criterion`.
fn median_ns(id: &str) -> Option<f64> {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()?
        .join("criterion")
        .join(id)
        .join("new/estimates.json");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir).ok()?).ok()?;
    v["median"]["point_estimate"].as_f64()
}

fn summary() {
    let Some(eval) = median_ns("external/evaluator-k5") else {
        return;
    };
    println!("\nprotocol overhead (criterion medians, K = 5 reference problem):");
    println!("  evaluator alone on the zero plan: {:.2} µs", eval / 1e3);
    let pipe = median_ns("external/pipe-reference_null-c");
    if let Some(pipe) = pipe {
        println!(
            "  bare pipe round trip of a solve-sized line to null-c: {:.1} µs",
            pipe / 1e3
        );
    }
    for name in ["null-c", "null-py"] {
        let (Some(solve), Some(cb)) = (
            median_ns(&format!("external/solve_{name}")),
            median_ns(&format!("external/callbacks100_{name}")),
        ) else {
            continue;
        };
        let per_callback = (cb - solve) / CALLBACKS as f64 - eval;
        println!(
            "  {name}: {:.1} µs per solve, {:.1} µs per evaluation callback (round trip minus the evaluator)",
            solve / 1e3,
            per_callback / 1e3
        );
        if let (Some(pipe), "null-c") = (pipe, name) {
            println!(
                "    beyond the bare pipe: {:.1} µs per solve ({:.2}× the pipe)",
                (solve - pipe) / 1e3,
                solve / pipe
            );
        }
    }
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    benches(&mut c);
    c.final_summary();
    summary();
}
