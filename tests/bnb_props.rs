//! `bnb` is exact on the control lattice (MODEL.md §8): on random small problems
//! its plan is the exhaustive optimum (ties included) and both agree on feasibility; on a
//! fixed problem it expands far fewer lattice prefixes (deterministic counts),
//! and its search allocates nothing per node.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use castaway::estimate::kalman::KalmanModel;
use castaway::model::camera::Sensor;
use castaway::model::uav::UavModel;
use castaway::planners::bnb::{BnbSettings, BranchAndBound};
use castaway::planners::exhaustive::Exhaustive;
use castaway::planners::lattice::LatticeSettings;
use castaway::planners::{Budget, PlanStatus, Planner};
use castaway::problem::{objectives_agree, OtherPlan, Problem, TargetPrior};
use castaway::scenario::{CameraConfig, DetectionConfig, UavConfig};
use proptest::prelude::*;
use proptest::strategy::ValueTree;

/// Counts the allocations of the current thread (tests run in parallel threads).
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator, only counting calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

/// A random SPD covariance `B Bᵀ + diag(d)` and a mean near the agent.
fn target() -> impl Strategy<Value = ([f64; 4], [[f64; 4]; 4])> {
    (
        -14.0..14.0f64,
        -14.0..14.0f64,
        -1.0..1.0f64,
        -1.0..1.0f64,
        prop::array::uniform16(-1.0..1.0f64),
        prop::array::uniform4(0.01..3.0f64),
    )
        .prop_map(|(x, y, vx, vy, b, d)| {
            let mut cov = [[0.0; 4]; 4];
            for (i, row) in cov.iter_mut().enumerate() {
                for (j, c) in row.iter_mut().enumerate() {
                    *c = (0..4).map(|k| b[4 * i + k] * b[4 * j + k]).sum::<f64>();
                }
                row[i] += d[i];
            }
            ([x, y, vx, vy], cov)
        })
}

/// Another agent flying straight at constant velocity from near the agent.
fn other() -> impl Strategy<Value = ([f64; 3], [f64; 3])> {
    (
        prop::array::uniform3(-8.0..8.0f64),
        prop::array::uniform3(-3.0..3.0f64),
    )
        .prop_map(|(p, v)| ([p[0], p[1], 32.0 + 3.0 * p[2]], v))
}

fn problem(
    horizon: usize,
    state: [f64; 6],
    targets: Vec<([f64; 4], [[f64; 4]; 4])>,
    others: Vec<([f64; 3], [f64; 3])>,
) -> Problem {
    Problem {
        agent: 0,
        step: 0,
        horizon,
        uav: UavModel::new(&UavConfig::default(), 1.0),
        sensor: Sensor::new(&CameraConfig::default(), &DetectionConfig::default()),
        kalman: KalmanModel::new(1.0, 1.0),
        noise_scale: 1.0,
        collision_distance: 2.5,
        state,
        targets: targets
            .into_iter()
            .enumerate()
            .map(|(target, (mean, cov))| TargetPrior {
                target,
                mean,
                cov,
                drift: None,
            })
            .collect(),
        others: others
            .into_iter()
            .enumerate()
            .map(|(i, (p, v))| OtherPlan {
                agent: i + 1,
                positions: (1..=horizon)
                    .map(|k| {
                        let k = k as f64;
                        [p[0] + k * v[0], p[1] + k * v[1], p[2] + k * v[2]]
                    })
                    .collect(),
            })
            .collect(),
        warm_start: None,
        visibility: castaway::problem::Visibility::Mean,
        objective: castaway::problem::Objective::Known,
        clutter_density: 0.0,
        gate_probability: castaway::problem::DEFAULT_GATE_PROBABILITY,
    }
}

/// A state within the limits of `UavConfig::default()`: |v_xy| ≤ 12, |v_z| ≤ 7,
/// altitude in [25, 120] (near the floor half of the time, so some problems
/// are infeasible).
fn state() -> impl Strategy<Value = [f64; 6]> {
    (
        prop::array::uniform2(-6.0..6.0f64),
        prop_oneof![25.0..32.0f64, 25.0..120.0f64],
        prop::array::uniform2(-12.0..12.0f64),
        -7.0..7.0f64,
    )
        .prop_map(|(p, z, v, vz)| [p[0], p[1], z, v[0], v[1], vz])
}

fn solve(p: &Problem) -> (castaway::planners::Plan, castaway::planners::Plan) {
    let b = BranchAndBound::new(BnbSettings::default())
        .plan(p, &Budget::unlimited())
        .unwrap();
    let e = Exhaustive::new(LatticeSettings::default())
        .plan(p, &Budget::unlimited())
        .unwrap();
    (b, e)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1024))]

    #[test]
    fn bnb_objective_is_the_exhaustive_optimum(
        horizon in 2..=3usize,
        state in state(),
        targets in prop::collection::vec(target(), 1..=4),
        others in prop::collection::vec(other(), 0..=2),
    ) {
        let p = problem(horizon, state, targets, others);
        let (b, e) = solve(&p);
        prop_assert!(matches!(e.status, PlanStatus::Optimal | PlanStatus::Infeasible));
        prop_assert_eq!(b.status, e.status);
        if e.status == PlanStatus::Optimal {
            let (jb, je) = (b.objective.unwrap(), e.objective.unwrap());
            prop_assert!(objectives_agree(jb, je, 1e-9), "bnb {} vs exhaustive {}", jb, je);
            // Ties are ordered (J, pursuit, lattice order), so the plans are equal.
            prop_assert_eq!(&b.controls, &e.controls);
            let check = p.evaluator().unwrap().evaluate(&b.controls);
            prop_assert!(check.feasible, "{:?}", check.violation);
            prop_assert!(objectives_agree(check.objective, jb, 1e-12));
            prop_assert_eq!(b.stats.bound, b.objective);
        } else {
            prop_assert_eq!(b.objective, None);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(384))]

    /// With `expected` visibility (bnb's own bound) the plan is still the
    /// exhaustive plan: diagonal position blocks (the product of interval
    /// masses, the fast path) at K = 2–3, correlated ones (the bivariate
    /// normal path, bounded by the marginals) at K = 2.
    #[test]
    fn bnb_plan_is_exhaustive_plan_with_expected_visibility(
        horizon in 2..=3usize,
        diagonal in any::<bool>(),
        state in state(),
        targets in prop::collection::vec(target(), 1..=4),
        others in prop::collection::vec(other(), 0..=2),
    ) {
        let mut p = problem(if diagonal { horizon } else { 2 }, state, targets, others);
        p.visibility = castaway::problem::Visibility::Expected;
        if diagonal {
            for t in &mut p.targets {
                t.cov[0][1] = 0.0;
                t.cov[1][0] = 0.0;
            }
        }
        let (b, e) = solve(&p);
        prop_assert_eq!(b.status, e.status);
        prop_assert_eq!(&b.controls, &e.controls);
        prop_assert_eq!(b.objective, e.objective);
    }
}

proptest! {
    // K = 4 reaches the tie rules below a non-root decision level (exhaustive
    // takes milliseconds here, so fewer cases).
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn bnb_plan_is_exhaustive_plan_at_k4(
        state in state(),
        targets in prop::collection::vec(target(), 1..=3),
        others in prop::collection::vec(other(), 0..=1),
    ) {
        let p = problem(4, state, targets, others);
        let (b, e) = solve(&p);
        prop_assert_eq!(b.status, e.status);
        prop_assert_eq!(&b.controls, &e.controls);
        prop_assert_eq!(b.objective, e.objective);
    }
}

/// Work counts are deterministic, so this is a regression check, not a timing.
#[test]
fn bnb_expands_fifty_times_fewer_prefixes_than_exhaustive() {
    let state = [1.0, -2.0, 30.0, 1.5, -0.5, 0.0];
    let targets = vec![
        ([0.0, 0.0, 0.2, 0.1], diag(0.5)),
        ([8.0, -3.0, -0.3, 0.0], diag(2.0)),
        ([-5.0, 6.0, 0.0, -0.2], diag(1.0)),
        ([3.0, 9.0, 0.1, 0.1], diag(4.0)),
    ];
    let p = problem(3, state, targets, vec![([6.0, 0.0, 30.0], [0.0, 1.0, 0.0])]);
    let (b, e) = solve(&p);
    assert_eq!(b.status, PlanStatus::Optimal);
    assert!(objectives_agree(
        b.objective.unwrap(),
        e.objective.unwrap(),
        1e-9
    ));
    assert!(
        b.stats.nodes * 50 < e.stats.nodes,
        "bnb {} vs exhaustive {} nodes",
        b.stats.nodes,
        e.stats.nodes
    );
}

/// A warm planner's solve allocates only the evaluator's tables and the returned
/// plan, however many nodes it expands.
#[test]
fn bnb_search_allocates_nothing_per_node() {
    let state = [1.0, -2.0, 40.0, 1.5, -0.5, 0.0];
    let targets = vec![
        ([0.0, 0.0, 0.2, 0.1], diag(0.5)),
        ([14.0, -3.0, -0.3, 0.0], diag(2.0)),
        ([-9.0, 6.0, 0.0, -0.2], diag(1.0)),
        ([3.0, 12.0, 0.1, 0.1], diag(4.0)),
    ];
    let others = vec![([6.0, 0.0, 30.0], [0.0, 1.0, 0.0])];
    let small = problem(2, state, targets.clone(), others.clone());
    let large = problem(5, state, targets, others);
    let mut bnb = BranchAndBound::new(BnbSettings::default());
    bnb.plan(&large, &Budget::unlimited()).unwrap();
    let mut counts = Vec::new();
    for p in [&small, &large] {
        let before = allocations();
        let plan = bnb.plan(p, &Budget::unlimited()).unwrap();
        counts.push((allocations() - before, plan.stats.nodes));
        assert_eq!(plan.status, PlanStatus::Optimal);
    }
    let (small_allocs, small_nodes) = counts[0];
    let (large_allocs, large_nodes) = counts[1];
    assert!(large_nodes > 10 * small_nodes.max(1), "{counts:?}");
    assert!(large_allocs <= 12 && small_allocs <= 12, "{counts:?}");
}

fn diag(d: f64) -> [[f64; 4]; 4] {
    let mut m = [[0.0; 4]; 4];
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = d;
    }
    m
}

/// A value log-uniform in `[lo, hi]`.
fn log_uniform(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    (lo.ln()..hi.ln()).prop_map(f64::exp)
}

/// The filter's motion model (`estimator.motion`) and its parameters.
#[derive(Debug, Clone, Copy)]
enum Motion {
    Cv { accel_std: f64 },
    RandomWalk { rw_std: f64 },
    Damped { tau: f64, velocity_std: f64 },
}

impl Motion {
    fn kalman(self, dt: f64) -> KalmanModel {
        match self {
            Motion::Cv { accel_std } => KalmanModel::new(dt, accel_std),
            Motion::RandomWalk { rw_std } => KalmanModel::random_walk(dt, rw_std),
            Motion::Damped { tau, velocity_std } => KalmanModel::damped(dt, tau, velocity_std),
        }
    }
}

/// Every motion model over the whole range a scenario allows (its
/// parameters log-uniform over their ranges, `accel_std` 0 included).
fn motion() -> impl Strategy<Value = Motion> {
    prop_oneof![
        prop_oneof![Just(0.0), log_uniform(1e-3, 1e3)]
            .prop_map(|accel_std| Motion::Cv { accel_std }),
        log_uniform(1e-3, 1e3).prop_map(|rw_std| Motion::RandomWalk { rw_std }),
        (log_uniform(1e-3, 1e6), log_uniform(1e-3, 1e3))
            .prop_map(|(tau, velocity_std)| Motion::Damped { tau, velocity_std }),
    ]
}

/// A drone over the whole range of `[uav]` a scenario allows: mass and the
/// noise scale λ log-uniform over their ranges, drag uniform in [0, 1], and
/// `dt` log-uniform over [0.05, 5] s four times in five, else over the whole
/// range [0.01, 3600] s.
fn drone() -> impl Strategy<Value = (f64, f64, f64, f64)> {
    (
        prop_oneof![4 => log_uniform(0.05, 5.0), 1 => log_uniform(1e-2, 3600.0)],
        log_uniform(1e-2, 1e4),
        0.0..=1.0f64,
        log_uniform(1e-2, 1e3),
    )
}

/// One case of the exactness property: a problem and its lattice size.
fn exactness_case() -> impl Strategy<Value = (Problem, i64, Motion, f64)> {
    (
        drone(),
        2..=9i64,
        any::<bool>(),
        state(),
        prop::collection::vec(target(), 1..=3),
        prop::collection::vec(other(), 0..=1),
        motion(),
    )
        .prop_map(
            |((dt, mass, drag, lambda), levels, long, state, targets, others, motion)| {
                let horizon = match (levels <= 5, long) {
                    (true, true) => 3,
                    (true, false) | (false, true) => 2,
                    (false, false) => 1,
                };
                // Velocities a drone can hold over one step of this length.
                let mut state = state;
                let scale = (1.0 / dt).min(1.0);
                for v in &mut state[3..] {
                    *v *= scale;
                }
                let mut p = problem(horizon, state, targets, others);
                let cfg = UavConfig {
                    mass,
                    drag,
                    ..UavConfig::default()
                };
                p.uav = UavModel::new(&cfg, dt);
                p.noise_scale = lambda;
                p.kalman = motion.kalman(dt);
                (p, levels, motion, dt)
            },
        )
}

/// bnb returns exhaustive's very plan (controls, status and objective, bit for
/// bit) whatever the motion model, `dt`, mass, drag and λ within their
/// ranges, on every lattice size 2–9 (K = 1–3 below 6 levels, 1–2 from 6,
/// where exhaustive enumerates up to 729² sequences). The cases must be
/// telling: most of them have a feasible optimum, at every lattice size, and
/// every motion model appears.
#[test]
fn bnb_plan_is_exhaustive_plan_over_models_dynamics_and_lattices() {
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = exactness_case();
    let mut optimal_by_levels = [0usize; 10];
    let mut models = [0usize; 3];
    let cases = 320;
    for case in 0..cases {
        let (p, levels, motion, dt) = strategy.new_tree(&mut runner).unwrap().current();
        p.check("generated")
            .unwrap_or_else(|e| panic!("case {case}: {e}"));
        let b = BranchAndBound::new(BnbSettings {
            levels,
            ..BnbSettings::default()
        })
        .plan(&p, &Budget::unlimited())
        .unwrap();
        let e = Exhaustive::new(LatticeSettings { levels })
            .plan(&p, &Budget::unlimited())
            .unwrap();
        let what = format!(
            "case {case}: {levels} levels, K = {}, {motion:?}, dt {dt}",
            p.horizon
        );
        assert_eq!(b.status, e.status, "{what}");
        assert_eq!(b.controls, e.controls, "{what}");
        assert_eq!(
            b.objective.map(f64::to_bits),
            e.objective.map(f64::to_bits),
            "{what}"
        );
        if e.status == PlanStatus::Optimal {
            optimal_by_levels[levels as usize] += 1;
        }
        models[match motion {
            Motion::Cv { .. } => 0,
            Motion::RandomWalk { .. } => 1,
            Motion::Damped { .. } => 2,
        }] += 1;
    }
    let optimal: usize = optimal_by_levels.iter().sum();
    eprintln!(
        "feasible optima by lattice size {optimal_by_levels:?}, cases by motion model {models:?}"
    );
    assert!(
        optimal * 2 >= cases,
        "only {optimal} of {cases} cases are feasible: {optimal_by_levels:?}"
    );
    assert!(
        optimal_by_levels[2..].iter().all(|&n| n >= 5),
        "every lattice size needs feasible cases: {optimal_by_levels:?}"
    );
    assert!(models.iter().all(|&n| n >= 40), "{models:?}");
}
