//! Wall-time benchmarks (criterion) of one solve per backend and case of the
//! fixed subset (`benches/support/cases.rs`: frozen MPC problems of MODEL.md
//! §7, paper eq. 8–13), and of a short closed-loop mission (MODEL.md §5–§7)
//! measured per step.
//!
//! For humans, not for the CI gate (criterion exits 0 on a regression; see
//! `docs/benchmarks.md`). Run `cargo bench --bench solvers`, or one id with
//! `cargo bench --bench solvers -- 'solve/bnb/'`. Ids are
//! `solve/<backend>/<case>` and `mission/<backend>/<scenario>-<steps>steps`.

use std::hint::black_box;
use std::time::Duration;

use castaway::planners::{Budget, Planner};
use castaway::sim::{run_mission, MissionOptions};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

#[path = "support/cases.rs"]
mod cases;

/// Steps of the mission bench.
const MISSION_STEPS: usize = 10;

fn solve_benches(c: &mut Criterion) {
    let all = cases::cases().unwrap_or_else(|e| panic!("building the cases: {e}"));
    let mut group = c.benchmark_group("solve");
    for backend in cases::backend_names() {
        for case in all.iter().filter(|case| cases::runs_on(backend, case)) {
            let mut planner: Box<dyn Planner> = match cases::planner(backend) {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("skipping solve/{backend}/{}: {e}", case.id);
                    continue;
                }
            };
            if let Err(e) = planner.plan(&case.problem, &Budget::unlimited()) {
                eprintln!("skipping solve/{backend}/{}: {e}", case.id);
                continue;
            }
            group.bench_function(BenchmarkId::new(backend, case.id), |b| {
                b.iter(|| planner.plan(black_box(&case.problem), black_box(&Budget::unlimited())))
            });
        }
    }
    group.finish();
}

fn mission_benches(c: &mut Criterion) {
    let loaded = cases::mission_scenario().unwrap_or_else(|e| panic!("mission: {e}"));
    let mut group = c.benchmark_group("mission");
    group.throughput(Throughput::Elements(MISSION_STEPS as u64));
    for backend in ["bnb", "greedy"] {
        let solver = cases::solver(backend).unwrap_or_else(|e| panic!("mission: {e}"));
        let id = format!("{}-{MISSION_STEPS}steps", loaded.scenario.name);
        group.bench_function(BenchmarkId::new(backend, id), |b| {
            b.iter(|| {
                let opts = MissionOptions {
                    steps: Some(MISSION_STEPS),
                    ..Default::default()
                };
                run_mission(black_box(&loaded), black_box(&solver), opts).map(|o| o.metrics.solves)
            })
        });
    }
    group.finish();
}

/// The defaults of the solve benches: 20 samples in about 1 s each. They are
/// the `config` of the group, so criterion's own command-line flags
/// (`--sample-size`, `--warm-up-time`, `--measurement-time`, read by
/// `configure_from_args` after it) override them; a setting on the
/// benchmark group would override the flags instead.
fn solve_config() -> Criterion {
    Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1))
}

/// The defaults of the mission bench (10 samples in about 2 s), overridable alike.
fn mission_config() -> Criterion {
    Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2))
}

criterion_group! {
    name = solve;
    config = solve_config();
    targets = solve_benches
}
criterion_group! {
    name = mission;
    config = mission_config();
    targets = mission_benches
}
criterion_main!(solve, mission);
