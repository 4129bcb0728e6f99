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
//! evaluator. `cargo bench --bench external`; see docs/benchmarks.md.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use castaway::instances::Instance;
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
    for (name, argv) in planners() {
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
    }
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    benches(&mut c);
    c.final_summary();
    summary();
}
