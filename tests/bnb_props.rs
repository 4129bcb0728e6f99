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
            .map(|(target, (mean, cov))| TargetPrior { target, mean, cov })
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
