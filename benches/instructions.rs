//! Instruction counts (callgrind, through gungraun) of one solve per backend
//! and case of the fixed subset (`benches/support/cases.rs`: frozen MPC
//! problems of MODEL.md §7 from `scenarios/instances/`), plus one short
//! closed-loop mission (MODEL.md §5–§7), and the two costs of a crowd
//! (issue 28): one dense GOSPA step and the writing of a large run folder.
//!
//! Run with `cargo bench --bench instructions` (valgrind and a
//! `gungraun-runner` of exactly the gungraun crate's version on PATH). The
//! problem and the planner are built in the argument expression, which
//! gungraun runs outside the measured region; only `plan` is counted.
//! `benches/gate` compares the counts with `benches/baseline/instructions.csv`.

use std::hint::black_box;

use castaway::estimate::Association;
use castaway::planners::{Budget, Plan, PlanError, Planner, SolverConfig};
use castaway::problem::Problem;
use castaway::scenario::LoadedScenario;
use castaway::sim::{run_mission, MissionOptions};
use gungraun::prelude::*;

#[path = "support/cases.rs"]
mod cases;

/// A planner and the problem it will solve.
struct Prepared {
    planner: Box<dyn Planner>,
    problem: Problem,
}

fn prepare(backend: &str, case: &str) -> Prepared {
    let problem = cases::case(case)
        .unwrap_or_else(|e| panic!("case {case}: {e}"))
        .problem;
    let planner = cases::planner(backend).unwrap_or_else(|e| panic!("backend {backend}: {e}"));
    // The `irf` objective's q₂ table is computed once per process and gate
    // probability: here, outside the measured region.
    if problem.objective == castaway::problem::Objective::Irf {
        castaway::estimate::irf::table(problem.gate_probability);
    }
    Prepared { planner, problem }
}

fn solve(mut p: Prepared) -> Result<Plan, PlanError> {
    p.planner
        .plan(black_box(&p.problem), black_box(&Budget::unlimited()))
}

#[library_benchmark]
#[bench::k3_c1_small(prepare("exhaustive", "k3-c1-small"))]
#[bench::k3_c5_medium(prepare("exhaustive", "k3-c5-medium"))]
#[bench::k3_c9_dense(prepare("exhaustive", "k3-c9-dense"))]
#[bench::k3_c5_expected(prepare("exhaustive", "k3-c5-expected"))]
fn exhaustive(p: Prepared) -> Result<Plan, PlanError> {
    black_box(solve(p))
}

#[library_benchmark]
#[bench::k3_c1_small(prepare("greedy", "k3-c1-small"))]
#[bench::k3_c5_medium(prepare("greedy", "k3-c5-medium"))]
#[bench::k3_c9_dense(prepare("greedy", "k3-c9-dense"))]
#[bench::k5_c3_sparse(prepare("greedy", "k5-c3-sparse"))]
fn greedy(p: Prepared) -> Result<Plan, PlanError> {
    black_box(solve(p))
}

#[library_benchmark]
#[bench::k3_c1_small(prepare("centroid", "k3-c1-small"))]
#[bench::k3_c5_medium(prepare("centroid", "k3-c5-medium"))]
#[bench::k3_c9_dense(prepare("centroid", "k3-c9-dense"))]
#[bench::k5_c3_sparse(prepare("centroid", "k5-c3-sparse"))]
fn centroid(p: Prepared) -> Result<Plan, PlanError> {
    black_box(solve(p))
}

#[library_benchmark]
#[bench::k3_c1_small(prepare("bnb", "k3-c1-small"))]
#[bench::k3_c5_medium(prepare("bnb", "k3-c5-medium"))]
#[bench::k3_c9_dense(prepare("bnb", "k3-c9-dense"))]
#[bench::k5_c3_sparse(prepare("bnb", "k5-c3-sparse"))]
#[bench::k3_c5_expected(prepare("bnb", "k3-c5-expected"))]
#[bench::k3_c5_expected_as_mean(prepare("bnb", "k3-c5-expected-as-mean"))]
#[bench::k3_c9_expected(prepare("bnb", "k3-c9-expected"))]
#[bench::k3_c9_expected_as_mean(prepare("bnb", "k3-c9-expected-as-mean"))]
#[bench::k8_c1_small(prepare("bnb", "k8-c1-small"))]
#[bench::k3_c5_clutter_irf(prepare("bnb", "k3-c5-clutter-irf"))]
#[bench::k3_c5_clutter_as_known(prepare("bnb", "k3-c5-clutter-as-known"))]
fn bnb(p: Prepared) -> Result<Plan, PlanError> {
    black_box(solve(p))
}

#[library_benchmark]
#[bench::k3_c1_small(prepare("bnb-continuous", "k3-c1-small"))]
#[bench::k3_c5_medium(prepare("bnb-continuous", "k3-c5-medium"))]
#[bench::k3_c9_dense(prepare("bnb-continuous", "k3-c9-dense"))]
#[bench::k5_c3_sparse(prepare("bnb-continuous", "k5-c3-sparse"))]
fn bnb_continuous(p: Prepared) -> Result<Plan, PlanError> {
    black_box(solve(p))
}

#[library_benchmark]
#[bench::k3_c1_small(prepare("milp-microlp", "k3-c1-small"))]
#[bench::k3_c5_medium(prepare("milp-microlp", "k3-c5-medium"))]
#[bench::k3_c9_dense(prepare("milp-microlp", "k3-c9-dense"))]
#[bench::k5_c3_sparse(prepare("milp-microlp", "k5-c3-sparse"))]
fn milp_microlp(p: Prepared) -> Result<Plan, PlanError> {
    black_box(solve(p))
}

/// The input of a 10-step closed-loop mission of the paper-showcase scenario
/// with `bnb` (solving twice under `CASTAWAY_GATE_SLOWDOWN=bnb`, see `cases`).
fn prepare_mission() -> (LoadedScenario, SolverConfig) {
    let loaded = cases::mission_scenario().unwrap_or_else(|e| panic!("mission: {e}"));
    let solver = cases::solver("bnb").unwrap_or_else(|e| panic!("mission: {e}"));
    (loaded, solver)
}

#[library_benchmark]
#[bench::paper_showcase_10steps(prepare_mission())]
fn mission_bnb(input: (LoadedScenario, SolverConfig)) -> usize {
    let (loaded, solver) = input;
    let slowed = cases::slowed("bnb");
    let opts = MissionOptions {
        steps: Some(10),
        planner_override: slowed.then(|| {
            Box::new(|| cases::planner("bnb").unwrap_or_else(|e| panic!("mission: {e}")))
                as Box<dyn Fn() -> Box<dyn Planner>>
        }),
        ..Default::default()
    };
    let out = run_mission(black_box(&loaded), black_box(&solver), opts);
    black_box(out.map(|o| o.metrics.solves).unwrap_or(0))
}

library_benchmark_group!(
    name = solve,
    benchmarks = [
        exhaustive,
        greedy,
        centroid,
        bnb,
        bnb_continuous,
        milp_microlp
    ]
);

/// A one-step mission with many castaways or many drones (see
/// `cases::scaled_mission`), with `bnb`.
fn prepare_scaled(castaways: usize, spread: f64, drones: usize) -> (LoadedScenario, SolverConfig) {
    let loaded = cases::scaled_mission(castaways, spread, drones)
        .unwrap_or_else(|e| panic!("scaled mission: {e}"));
    let solver = cases::solver("bnb").unwrap_or_else(|e| panic!("scaled mission: {e}"));
    (loaded, solver)
}

#[library_benchmark]
#[bench::c300_step(prepare_scaled(300, 100.0, 2))]
#[bench::n20_step(prepare_scaled(10, 20.0, 20))]
fn mission_step(input: (LoadedScenario, SolverConfig)) -> usize {
    let (loaded, solver) = input;
    let out = run_mission(
        black_box(&loaded),
        black_box(&solver),
        MissionOptions::default(),
    );
    black_box(out.map(|o| o.metrics.solves).unwrap_or(0))
}

// Covariance intersection of `n` estimates (`cases::fusion_inputs`).
#[library_benchmark]
#[bench::two_inputs(cases::fusion_inputs(2))]
#[bench::four_inputs(cases::fusion_inputs(4))]
#[bench::four_inputs_interior(cases::fusion_inputs_interior(4))]
fn covariance_intersection(
    inputs: Vec<castaway::estimate::kalman::Estimate>,
) -> castaway::estimate::kalman::Estimate {
    black_box(castaway::estimate::fusion::covariance_intersection(
        black_box(&inputs),
    ))
}

// GOSPA of one step of a dense crowd of 1,000 castaways
// (`cases::dense_gospa_inputs`; c = 10 m, p = 2, the mission metric's).
#[library_benchmark]
#[bench::dense_c1000(cases::dense_gospa_inputs(1000))]
fn crowd_gospa(inputs: (Vec<[f64; 2]>, Vec<[f64; 2]>)) -> f64 {
    let (estimates, truths) = inputs;
    black_box(castaway::gospa::gospa(
        black_box(&estimates),
        black_box(&truths),
        10.0,
        2.0,
    ))
}

/// The run folder of a recorded 5-step mission of 1,000 castaways (CSV
/// files, the density-view plots, summary and page); the mission flies
/// outside the measured region, into a fresh temporary folder.
fn prepare_crowd_output() -> (
    tempfile::TempDir,
    castaway::sim::MissionOutput,
    SolverConfig,
) {
    let (out, solver) =
        cases::dense_crowd_mission(5).unwrap_or_else(|e| panic!("crowd mission: {e}"));
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("temporary folder: {e}"));
    (dir, out, solver)
}

#[library_benchmark]
#[bench::dense_c1000_5steps(prepare_crowd_output())]
fn crowd_output(
    input: (
        tempfile::TempDir,
        castaway::sim::MissionOutput,
        SolverConfig,
    ),
) -> bool {
    let (dir, out, solver) = input;
    let written = castaway::output::write_mission(&dir.path().join("run"), &out, &solver);
    black_box(written.is_ok())
}

// One drone's association of one anonymous frame (`cases::association_frame`):
// a typical frame of the clutter study (5 castaways 4 m apart, 1 false
// alarm) and a crowded cluster (7 castaways 1 m apart, every gate holding
// every detection, 2 false alarms), by JPDA, and the crowded one by PDA and GNN.
#[library_benchmark]
#[bench::jpda_c5_typical(cases::association_frame(5, 4.0, 1, Association::Jpda))]
#[bench::jpda_c7_crowded(cases::association_frame(7, 1.0, 2, Association::Jpda))]
#[bench::pda_c7_crowded(cases::association_frame(7, 1.0, 2, Association::Pda))]
#[bench::gnn_c7_crowded(cases::association_frame(7, 1.0, 2, Association::Gnn))]
fn frame(f: cases::AssociationFrame) -> usize {
    use castaway::estimate::association::{associate, Scan};
    let scan = Scan {
        camera: f.camera,
        half: (10.7, 7.05),
        p_detect: 0.9,
        sigma: f.sigma,
        measurements: &f.measurements,
    };
    let owners: Vec<usize> = (0..f.tracks.len()).collect();
    let out = associate(
        black_box(&f.tracks),
        black_box(&scan),
        &f.kalman,
        &f.settings,
        &owners,
    );
    black_box(out.stats.hypotheses as usize)
}

library_benchmark_group!(name = association, benchmarks = [frame]);

library_benchmark_group!(name = mission, benchmarks = [mission_bnb, mission_step]);

library_benchmark_group!(name = crowd, benchmarks = [crowd_gospa, crowd_output]);

library_benchmark_group!(name = fusion, benchmarks = [covariance_intersection]);

main!(
    config = LibraryBenchmarkConfig::default().pass_through_env(cases::SLOWDOWN_ENV);
    library_benchmark_groups = solve,
    mission,
    crowd,
    fusion,
    association
);
